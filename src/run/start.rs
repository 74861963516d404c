//! The three ways into a run (fresh, `--resume`, `--start-from`), each producing one
//! [`Start`]: the scene, the run folder, the simulation in its first state, and where in
//! the stage list the run goes on.

use super::checkpoint::{read_checkpoint, truncate_series, Checkpoint};
use super::folder::{self, Claim};
use super::summary::StageReport;
use super::{io_err, log, RunConfig, RunError};
use crate::engine::simulation::Entry;
use crate::engine::simulation::Simulation;
use crate::output::series;
use crate::scene::{Scene, StagePlan, StepChoice};
use crate::Vec3;
use std::fs;
use std::path::{Path, PathBuf};

/// Where a run starts.
pub(super) struct Start {
    /// The scene (for `--resume`, the one resolved in the run folder).
    pub(super) scene: Scene,
    /// Run folder.
    pub(super) dir: PathBuf,
    /// True when continuing the run in `dir` from its checkpoint.
    pub(super) resume: bool,
    /// The simulation, restored where a saved state was read.
    pub(super) sim: Simulation,
    /// The time step and why.
    pub(super) choice: StepChoice,
    /// First stage to run.
    pub(super) stage0: usize,
    /// Steps already done in that stage (on resume).
    pub(super) stage_steps: u64,
    /// Reports of the stages run so far.
    pub(super) reports: Vec<StageReport>,
    /// The experiment's state read from the checkpoint or saved state (empty on a fresh
    /// run).
    pub(super) experiment: Vec<u8>,
    /// Every stage resolved once: name, end, role and engine settings.
    pub(super) plan: StagePlan,
    /// Box of the Love–Weber stress columns of `series.csv` (min, max corners \[m\]).
    pub(super) stress_box: Option<(Vec3, Vec3)>,
    /// The run folder's lock, held until the run returns.
    _claim: Claim,
}

/// Load the scene, make the run folder, build the simulation and bring it to where the
/// run starts; a fresh run folder gets its header files.
pub(super) fn start(cfg: &RunConfig, threads: usize) -> Result<Start, RunError> {
    let (scene, dir, resume) = scene_and_folder(cfg)?;
    // The saved state is read before the folder is claimed: `--force` may clear the
    // folder it lies in.
    let saved = match &cfg.start_from {
        Some(path) if !resume => Some((path.as_path(), read_checkpoint(path)?)),
        _ => None,
    };
    let claim = folder::claim(&dir, !resume, cfg.force, &|line| log(cfg, line))?;
    let (sim, choice): (Simulation, StepChoice) = scene.build()?;
    log(
        cfg,
        &format!(
            "jamdem {}: scene {} ({} particles, {} walls, {} threads)",
            env!("CARGO_PKG_VERSION"),
            scene.path.display(),
            sim.particles.len(),
            sim.model.walls.len(),
            threads
        ),
    );
    log(
        cfg,
        &format!("time step {:.6e} s — {}", choice.dt, choice.reason),
    );
    let f = scene.file.time.mass_scale;
    if f != 1.0 {
        log(cfg, &format!(
            "mass scaling: every mass × {f} (time.mass_scale); inertial forces are {f} × too large, so dynamics are not physical: check the inertial number in stress_strain.csv stays ≲ 1e-3"
        ));
    }
    if choice.dt > 0.3 * choice.rayleigh {
        log(cfg, &format!(
            "warning: the step is {:.2} × the Rayleigh time; above ~0.3 a Hertz contact gets too few steps \
             and the run may go unstable (time.step = \"auto\" uses 0.2)",
            choice.dt / choice.rayleigh
        ));
    }

    let stress_box = scene
        .file
        .output
        .stress_box
        .as_ref()
        .map(|b| (Vec3::from(b.min), Vec3::from(b.max)));
    let plan = scene.stage_plan();
    let mut start = Start {
        scene,
        dir,
        resume,
        sim,
        choice,
        stage0: 0,
        stage_steps: 0,
        reports: Vec::new(),
        experiment: Vec::new(),
        plan,
        stress_box,
        _claim: claim,
    };
    if resume {
        resume_from_checkpoint(cfg, &mut start)?;
    } else if let Some((path, ck)) = saved {
        start_from_state(cfg, &mut start, path, ck)?;
    }
    if !resume {
        write_run_header(&start)?;
    }
    Ok(start)
}

/// The scene and the run folder: read back from the folder on `--resume`, else loaded
/// from the scene file (with the overrides) and its folder `--out` or `runs/<name>`.
fn scene_and_folder(cfg: &RunConfig) -> Result<(Scene, PathBuf, bool), RunError> {
    Ok(match &cfg.resume {
        Some(dir) => {
            let resolved = dir.join("scene.resolved.toml");
            let text = fs::read_to_string(&resolved).map_err(io_err("cannot read", &resolved))?;
            let original = fs::read_to_string(dir.join("scene.path")).unwrap_or_default();
            let scene_path = if original.trim().is_empty() {
                resolved.clone()
            } else {
                PathBuf::from(original.trim())
            };
            let scene = Scene::from_str(&text, &scene_path, &[])?;
            (scene, dir.clone(), true)
        }
        None => {
            let scene = Scene::load(&cfg.scene, &cfg.overrides)?;
            let dir = cfg
                .out
                .clone()
                .unwrap_or_else(|| PathBuf::from("runs").join(scene.name()));
            (scene, dir, false)
        }
    })
}

/// `--resume`: the state of `checkpoint.bin`, the settings of the stage it was in, and
/// `series.csv` cut back to its step.
fn resume_from_checkpoint(cfg: &RunConfig, s: &mut Start) -> Result<(), RunError> {
    let path = s.dir.join("checkpoint.bin");
    let ck = read_checkpoint(&path)?;
    belongs(&path, &ck, &s.scene, None)?;
    fits(&path, &ck, s)?;
    let sim = &mut s.sim;
    s.stage0 = ck.stage;
    s.stage_steps = ck.stage_steps;
    s.reports = ck.reports;
    s.experiment = ck.experiment;
    let stage0 = s.stage0;
    let step = ck.state.step;
    sim.restore(ck.state).map_err(|e| unfit(&path, e))?;
    let last = stage0.min(s.plan.stages.len() - 1);
    sim.enter_stage(&s.plan.stages[last].settings, Entry::Restored);
    truncate_series(&s.dir.join("series.csv"), step)?;
    log(
        cfg,
        &format!(
            "resuming {} at step {step}, stage {stage0} ({} steps into it)",
            s.dir.display(),
            s.stage_steps
        ),
    );
    Ok(())
}

/// `--start-from`: the state saved at the end of a stage of the same scene, checked to
/// fit it, and the wall and membrane settings of that stage.
fn start_from_state(
    cfg: &RunConfig,
    s: &mut Start,
    path: &Path,
    ck: Checkpoint,
) -> Result<(), RunError> {
    let (scene, sim) = (&s.scene, &s.sim);
    let n_stages = scene.file.stages.len();
    let saved = ck
        .reports
        .last()
        .map(|r| r.name.clone())
        .unwrap_or_default();
    if ck.stage == 0 || ck.stage > n_stages || scene.file.stages[ck.stage - 1].name != saved {
        return Err(RunError::Io(format!(
            "{} holds the state after stage \"{saved}\" (stage {} of its run), but stage {} of {} is \"{}\": start from a state saved by the same scene's stages",
            path.display(),
            ck.stage.saturating_sub(1),
            ck.stage.saturating_sub(1),
            scene.path.display(),
            scene.file.stages.get(ck.stage.saturating_sub(1)).map_or("none", |s| s.name.as_str())
        )));
    }
    if ck.state.particles.len() != sim.particles.len() {
        return Err(RunError::Io(format!(
            "{} holds {} particles but {} builds {}: the particles, membranes and seed must be those of the run that saved it",
            path.display(),
            ck.state.particles.len(),
            scene.path.display(),
            sim.particles.len()
        )));
    }
    belongs(path, &ck, scene, Some(ck.stage))?;
    fits(path, &ck, s)?;
    let sim = &mut s.sim;
    s.stage0 = ck.stage;
    s.reports = ck.reports;
    s.experiment = ck.experiment;
    let step = ck.state.step;
    sim.restore(ck.state).map_err(|e| unfit(path, e))?;
    // The settings of the stage that saved the state; the run then enters the next one.
    sim.enter_stage(&s.plan.stages[s.stage0 - 1].settings, Entry::Restored);
    log(
        cfg,
        &format!(
            "starting from {} (after stage \"{saved}\", step {step})",
            path.display()
        ),
    );
    Ok(())
}

/// Whether the saved state `ck` (read from `path`) was written by a run of `scene`: the
/// same scene for `--resume` (`stages_run = None`), or for `--start-from` the same scene
/// up to the stages it ran (`Some(k)`). Refused with the keys that differ.
fn belongs(
    path: &Path,
    ck: &Checkpoint,
    scene: &Scene,
    stages_run: Option<usize>,
) -> Result<(), RunError> {
    let theirs = Scene::from_str(&ck.scene, path, &[]).map_err(|e| {
        RunError::Io(format!(
            "{} holds a scene this jamdem does not accept, so it cannot be checked against {}: {e}",
            path.display(),
            scene.path.display()
        ))
    })?;
    let diff = match stages_run {
        None => scene.differences(&theirs, None),
        Some(k) => scene.start_differences(&theirs, k),
    };
    if diff.is_empty() {
        return Ok(());
    }
    let (what, fix) = match stages_run {
        None => (
            "the run in this folder",
            "a checkpoint resumes only the run that wrote it: rerun the scene (with --force) instead",
        ),
        Some(_) => (
            "the stages it ran",
            "start from a state saved by the same scene with the same values up to that stage",
        ),
    };
    Err(RunError::Io(format!(
        "{} was written by another scene than {}: for {what} they differ in\n  {}\n{fix}",
        path.display(),
        scene.path.display(),
        diff.join("\n  ")
    )))
}

/// The saved state's arrays fit the simulation the scene builds (the last check after
/// [`belongs`]: a particle file changed since, say).
fn fits(path: &Path, ck: &Checkpoint, s: &Start) -> Result<(), RunError> {
    let sim = &s.sim;
    ck.state
        .fits(
            sim.particles.len(),
            sim.model.materials.len(),
            sim.model.walls.len(),
            sim.model.membranes.len(),
        )
        .map_err(|e| unfit(path, e))?;
    if ck.stage > s.plan.stages.len() {
        return Err(unfit(
            path,
            format!("stage {} of a scene with {}", ck.stage, s.plan.stages.len()),
        ));
    }
    Ok(())
}

/// A saved state that does not fit the scene's simulation.
fn unfit(path: &Path, why: String) -> RunError {
    RunError::Io(format!(
        "{} does not fit the simulation this scene builds: it holds {why}; the particles, membranes and walls must be those of the run that saved it",
        path.display()
    ))
}

/// The files a fresh run folder starts with: the resolved scene, its path, and the
/// header of `series.csv`.
fn write_run_header(s: &Start) -> Result<(), RunError> {
    let (dir, scene) = (&s.dir, &s.scene);
    let series = dir.join("series.csv");
    let header = series::header(&s.sim, s.stress_box.is_some());
    fs::write(dir.join("scene.resolved.toml"), &scene.resolved)
        .map_err(io_err("cannot write", dir))?;
    fs::write(dir.join("scene.path"), scene.path.display().to_string())
        .map_err(io_err("cannot write", dir))?;
    fs::write(&series, format!("{header}\n")).map_err(io_err("cannot write", &series))
}
