//! The run driver: stages and their end conditions, output schedules, checkpoints,
//! progress, timing and `summary.json`. The physics lives in [`crate::engine::simulation`].

use crate::engine::simulation::{DynamicState, Simulation, Unstable};
use crate::experiments::vpp::{Reference, Sample};
use crate::output::{hdf5, vtk::VtkSeries, Frame};
use crate::scene::{Scene, SceneError, StepChoice};
use crate::Vec3;
use serde::{Deserialize, Serialize};
use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Most steps run between two looks at the clock and the progress bar.
const PROGRESS_BATCH: u64 = 500;

/// Format version of `checkpoint.bin`.
const CHECKPOINT_VERSION: u32 = 5;

/// What the user asked for.
#[derive(Clone, Debug, Default)]
pub struct RunConfig {
    /// Scene file (ignored with `resume`).
    pub scene: PathBuf,
    /// Run folder; default `runs/<scene name>`.
    pub out: Option<PathBuf>,
    /// `--set KEY=VALUE` overrides.
    pub overrides: Vec<String>,
    /// Threads; `None` lets rayon decide.
    pub threads: Option<usize>,
    /// Continue the run in this folder from its last checkpoint.
    pub resume: Option<PathBuf>,
    /// Show a progress bar (only drawn on a terminal).
    pub progress: bool,
    /// Stop after this global step, leaving a checkpoint (as if the run were interrupted).
    pub halt_at_step: Option<u64>,
    /// Print the log lines to stderr.
    pub verbose: bool,
    /// Start from a state saved at the end of a stage (`save_state = true`), e.g. a
    /// prepared sample, and run the scene's stages after that one.
    pub start_from: Option<PathBuf>,
}

/// Why a run failed.
#[derive(Debug)]
pub enum RunError {
    /// The scene is invalid.
    Scene(SceneError),
    /// The run became unstable; the last checkpoint stays readable.
    Unstable(Unstable, PathBuf),
    /// An output or checkpoint could not be written or read.
    Io(String),
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunError::Scene(e) => write!(f, "{e}"),
            RunError::Unstable(u, dir) => write!(
                f,
                "{u}\nthe run folder {} keeps the outputs so far and the last checkpoint",
                dir.display()
            ),
            RunError::Io(s) => write!(f, "{s}"),
        }
    }
}

impl std::error::Error for RunError {}

impl From<SceneError> for RunError {
    fn from(e: SceneError) -> Self {
        RunError::Scene(e)
    }
}

fn io_err(what: &str, path: &Path) -> impl FnOnce(io::Error) -> RunError {
    let what = what.to_string();
    let path = path.display().to_string();
    move |e| RunError::Io(format!("{what} {path}: {e}"))
}

/// Timing of one stage, as written to `summary.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StageReport {
    /// Stage name.
    pub name: String,
    /// Steps run in this stage.
    pub steps: u64,
    /// Wall-clock time \[s\].
    pub wall_seconds: f64,
    /// `particles × steps / wall_seconds`.
    pub particle_steps_per_second: f64,
    /// How the stage ended.
    pub end: String,
}

/// `summary.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    /// Scene file.
    pub scene: String,
    /// Scene name.
    pub name: String,
    /// jamdem version.
    pub jamdem_version: String,
    /// Time step \[s\].
    pub time_step: f64,
    /// Why this step.
    pub time_step_reason: String,
    /// Rayleigh time \[s\].
    pub rayleigh_time: f64,
    /// Rayon threads.
    pub threads: usize,
    /// Number of particles.
    pub particles: usize,
    /// Steps in all.
    pub steps: u64,
    /// Simulated time at the end \[s\].
    pub time: f64,
    /// Neighbour-list rebuilds.
    pub neighbor_rebuilds: u64,
    /// Per-stage figures.
    pub stages: Vec<StageReport>,
    /// Mass scaling factor (`time.mass_scale`; 1 = real inertia).
    pub mass_scale: f64,
}

/// What `checkpoint.bin` holds.
#[derive(Serialize, Deserialize)]
struct Checkpoint {
    version: u32,
    /// Stage being run and steps done in it.
    stage: usize,
    stage_steps: u64,
    /// Reports of finished stages (and the partial one).
    reports: Vec<StageReport>,
    state: DynamicState,
    /// Strain reference of the sample (gap, volume) and whether loading has begun.
    sample_ref: Option<(Reference, bool)>,
}

/// Result of a finished run.
pub struct RunOutcome {
    /// Run folder.
    pub dir: PathBuf,
    /// The summary written.
    pub summary: Summary,
    /// The simulation at the end.
    pub sim: Simulation,
    /// True when stopped by `halt_at_step`.
    pub halted: bool,
}

struct Outputs {
    dir: PathBuf,
    series: BufWriter<File>,
    vtk: Option<VtkSeries>,
    /// `probes.csv` and its sampler, when the scene lists probes.
    probes: Option<(BufWriter<File>, crate::output::probes::Sampler)>,
    /// `stress_strain.csv`, when the scene has a sample (a membrane clamped to platens).
    sample: Option<SampleOut>,
}

/// The sample's output: writer, measures, strain reference.
struct SampleOut {
    file: BufWriter<File>,
    sample: Sample,
    /// Strain reference and whether it is the start of loading (else the sample as built).
    reference: (Reference, bool),
    /// Inertial number above 1e-3 already reported in this stage.
    warned: bool,
    /// Last row written.
    last: Option<crate::experiments::vpp::Row>,
}

fn series_header(sim: &Simulation, with_stress: bool) -> String {
    let mut h = String::from(
        "step,time_s,stage,kinetic_j,contacts,coordination,sliding_fraction,unbalanced",
    );
    for w in &sim.walls {
        for c in ["fx_n", "fy_n", "fz_n", "tx_nm", "ty_nm", "tz_nm"] {
            h.push_str(&format!(",{}_{c}", w.name));
        }
    }
    if with_stress {
        h.push_str(",sxx_pa,syy_pa,szz_pa,sxy_pa,sxz_pa,syz_pa");
    }
    for m in &sim.membranes {
        h.push_str(&format!(",{}_volume_m3", m.name));
    }
    h
}

fn series_row(sim: &Simulation, stage: &str, stress_box: Option<(Vec3, Vec3)>) -> String {
    let (nc, ns) = sim.contact_counts();
    let mut r = format!(
        "{},{:e},{},{:e},{},{:e},{:e},{:e}",
        sim.step,
        sim.time,
        stage,
        sim.particles.kinetic_energy(),
        nc,
        sim.coordination(),
        if nc > 0 { ns as f64 / nc as f64 } else { 0.0 },
        sim.unbalanced_force()
    );
    for (f, t) in sim.wall_loads() {
        for v in [f.x, f.y, f.z, t.x, t.y, t.z] {
            r.push_str(&format!(",{v:e}"));
        }
    }
    if let Some((lo, hi)) = stress_box {
        let s = sim.love_weber(lo, hi);
        for (a, b) in [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)] {
            r.push_str(&format!(",{:e}", s[a][b]));
        }
    }
    for m in &sim.membranes {
        r.push_str(&format!(",{:e}", m.volume(&sim.particles.pos)));
    }
    r
}

/// Write `final.csv`: one row a particle, full round-trip precision.
pub fn write_final(path: &Path, sim: &Simulation) -> io::Result<()> {
    let tmp = path.with_extension("csv.tmp");
    {
        let mut w = BufWriter::new(File::create(&tmp)?);
        writeln!(w, "id,x,y,z,vx,vy,vz,wx,wy,wz,radius,material")?;
        let p = &sim.particles;
        for (id, i) in p.index_of_ids().into_iter().enumerate() {
            let (x, v, o) = (p.pos[i], p.vel[i], p.omega[i]);
            writeln!(
                w,
                "{id},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{}",
                x.x,
                x.y,
                x.z,
                v.x,
                v.y,
                v.z,
                o.x,
                o.y,
                o.z,
                p.radius[i],
                sim.materials[p.material[i].0 as usize].name
            )?;
        }
        w.flush()?;
    }
    fs::rename(tmp, path)
}

fn with_frame<R>(sim: &Simulation, f: impl FnOnce(&Frame) -> R) -> R {
    let p = &sim.particles;
    let arr = |v: &[Vec3]| v.iter().map(|x| [x.x, x.y, x.z]).collect::<Vec<_>>();
    let ids: Vec<u32> = p.id.iter().map(|i| i.0).collect();
    let (pos, vel, omega) = (arr(&p.pos), arr(&p.vel), arr(&p.omega));
    let material: Vec<u32> = p.material.iter().map(|m| m.0).collect();
    let kind: Vec<u32> = p
        .kind
        .iter()
        .map(|k| (*k == crate::engine::particles::ParticleKind::MembraneNode) as u32)
        .collect();
    let contacts = sim.contacts();
    let pairs: Vec<[u32; 2]> = contacts
        .iter()
        .map(|c| [ids[c.0 as usize], ids[c.1 as usize]])
        .collect();
    let force: Vec<[f64; 3]> = contacts.iter().map(|c| [c.2.x, c.2.y, c.2.z]).collect();
    let point: Vec<[f64; 3]> = contacts.iter().map(|c| [c.3.x, c.3.y, c.3.z]).collect();
    f(&Frame {
        step: sim.step,
        time: sim.time,
        ids: &ids,
        pos: &pos,
        vel: &vel,
        omega: &omega,
        radius: &p.radius,
        material: &material,
        kind: &kind,
        contact_pairs: &pairs,
        contact_force: &force,
        contact_point: &point,
    })
}

fn write_checkpoint(dir: &Path, ck: &Checkpoint) -> Result<(), RunError> {
    let path = dir.join("checkpoint.bin");
    let tmp = dir.join("checkpoint.bin.tmp");
    let bytes = bincode::serialize(ck)
        .map_err(|e| RunError::Io(format!("cannot encode the checkpoint: {e}")))?;
    {
        let mut f = File::create(&tmp).map_err(io_err("cannot create", &tmp))?;
        f.write_all(&bytes).map_err(io_err("cannot write", &tmp))?;
        f.sync_all().map_err(io_err("cannot sync", &tmp))?;
    }
    fs::rename(&tmp, &path).map_err(io_err("cannot rename onto", &path))
}

/// The files a fresh run folder starts with: the resolved scene, its path, and the
/// header of `series.csv`.
fn write_run_header(
    dir: &Path,
    scene: &Scene,
    series: &Path,
    header: &str,
) -> Result<(), RunError> {
    fs::write(dir.join("scene.resolved.toml"), &scene.resolved)
        .map_err(io_err("cannot write", dir))?;
    fs::write(dir.join("scene.path"), scene.path.display().to_string())
        .map_err(io_err("cannot write", dir))?;
    fs::write(series, format!("{header}\n")).map_err(io_err("cannot write", series))
}

/// The plotting script of `stress_strain.png` (matplotlib).
const SAMPLE_PLOT_PY: &str = include_str!("../experiments/sample_plot.py");

/// Draw `dir/stress_strain.png` with python3 and matplotlib.
fn plot_stress_strain(dir: &Path) -> Result<(), String> {
    use std::process::{Command, Stdio};
    let mut child = Command::new("python3")
        .arg("-")
        .arg(dir)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("python3 not found ({e}); install python3 and matplotlib (`pip install matplotlib`), or plot stress_strain.csv yourself"))?;
    child
        .stdin
        .take()
        .unwrap()
        .write_all(SAMPLE_PLOT_PY.as_bytes())
        .map_err(|e| e.to_string())?;
    let out = child.wait_with_output().map_err(|e| e.to_string())?;
    if out.status.success() {
        Ok(())
    } else {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err.lines().last().unwrap_or("").to_string();
        Err(format!(
            "the plot script failed ({last}); it needs matplotlib (`pip install matplotlib`)"
        ))
    }
}

fn read_checkpoint(path: &Path) -> Result<Checkpoint, RunError> {
    let bytes = fs::read(path).map_err(io_err("cannot read", path))?;
    let ck: Checkpoint = bincode::deserialize(&bytes).map_err(|e| {
        RunError::Io(format!(
            "{} is not a readable checkpoint: {e}",
            path.display()
        ))
    })?;
    if ck.version != CHECKPOINT_VERSION {
        return Err(RunError::Io(format!(
            "{} has checkpoint version {}, this jamdem reads {CHECKPOINT_VERSION}",
            path.display(),
            ck.version
        )));
    }
    Ok(ck)
}

/// Keep only the `series.csv` rows up to `step` (used on resume).
fn truncate_series(path: &Path, step: u64) -> Result<(), RunError> {
    let text = fs::read_to_string(path).map_err(io_err("cannot read", path))?;
    let mut kept = String::new();
    for (n, line) in text.lines().enumerate() {
        let keep = n == 0
            || line
                .split(',')
                .next()
                .and_then(|s| s.parse::<u64>().ok())
                .is_some_and(|s| s <= step);
        if keep {
            kept.push_str(line);
            kept.push('\n');
        }
    }
    fs::write(path, kept).map_err(io_err("cannot write", path))
}

/// Run a scene (or resume one) to its end.
pub fn run(cfg: &RunConfig) -> Result<RunOutcome, RunError> {
    let pool = {
        let mut b = rayon::ThreadPoolBuilder::new();
        if let Some(n) = cfg.threads {
            b = b.num_threads(n);
        }
        b.build()
            .map_err(|e| RunError::Io(format!("cannot start threads: {e}")))?
    };
    pool.install(|| run_in_pool(cfg, pool.current_num_threads()))
}

fn run_in_pool(cfg: &RunConfig, threads: usize) -> Result<RunOutcome, RunError> {
    let log = |s: &str| {
        if cfg.verbose {
            eprintln!("{s}");
        }
    };
    // Scene and run folder.
    let (scene, dir, resume) = match &cfg.resume {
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
    };
    fs::create_dir_all(&dir).map_err(io_err("cannot create the run folder", &dir))?;
    let (mut sim, choice): (Simulation, StepChoice) = scene.build()?;
    log(&format!(
        "jamdem {}: scene {} ({} particles, {} walls, {} threads)",
        env!("CARGO_PKG_VERSION"),
        scene.path.display(),
        sim.particles.len(),
        sim.walls.len(),
        threads
    ));
    log(&format!(
        "time step {:.6e} s — {}",
        choice.dt, choice.reason
    ));
    let f = scene.file.time.mass_scale;
    if f != 1.0 {
        log(&format!(
            "mass scaling: every mass × {f} (time.mass_scale); inertial forces are {f} × too large, so dynamics are not physical: check the inertial number in stress_strain.csv stays ≲ 1e-3"
        ));
    }
    if choice.dt > 0.3 * choice.rayleigh {
        log(&format!(
            "warning: the step is {:.2} × the Rayleigh time; above ~0.3 a Hertz contact gets too few steps \
             and the run may go unstable (time.step = \"auto\" uses 0.2)",
            choice.dt / choice.rayleigh
        ));
    }

    let spec = &scene.file.output;
    let stress_box = spec
        .stress_box
        .as_ref()
        .map(|b| (Vec3::from(b.min), Vec3::from(b.max)));
    let series_path = dir.join("series.csv");
    let mut stage0 = 0usize;
    let mut stage_steps = 0u64;
    let mut reports: Vec<StageReport> = Vec::new();
    let mut sample_ref: Option<(Reference, bool)> = None;
    if resume {
        let ck = read_checkpoint(&dir.join("checkpoint.bin"))?;
        stage0 = ck.stage;
        stage_steps = ck.stage_steps;
        reports = ck.reports;
        sample_ref = ck.sample_ref;
        let step = ck.state.step;
        sim.restore(ck.state);
        sim.motions = scene.stage_motions(stage0.min(scene.file.stages.len() - 1));
        let last = stage0.min(scene.file.stages.len() - 1);
        sim.set_active_walls(&scene.stage_active_walls(last), false);
        sim.set_membrane_holds(&scene.stage_membrane_holds(last), false);
        {
            let st = &scene.file.stages[last];
            sim.set_stage_friction(st.friction, st.rolling_friction);
        }
        truncate_series(&series_path, step)?;
        log(&format!(
            "resuming {} at step {step}, stage {stage0} ({} steps into it)",
            dir.display(),
            stage_steps
        ));
    } else if let Some(path) = &cfg.start_from {
        let ck = read_checkpoint(path)?;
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
        stage0 = ck.stage;
        reports = ck.reports;
        sample_ref = ck.sample_ref;
        let step = ck.state.step;
        sim.restore(ck.state);
        let last = stage0 - 1;
        sim.set_active_walls(&scene.stage_active_walls(last), false);
        sim.set_membrane_holds(&scene.stage_membrane_holds(last), false);
        log(&format!(
            "starting from {} (after stage \"{saved}\", step {step})",
            path.display()
        ));
        write_run_header(
            &dir,
            &scene,
            &series_path,
            &series_header(&sim, stress_box.is_some()),
        )?;
    } else {
        write_run_header(
            &dir,
            &scene,
            &series_path,
            &series_header(&sim, stress_box.is_some()),
        )?;
    }
    let probes_path = dir.join("probes.csv");
    let sampler = {
        let list = scene.probes(sim.particles.len())?;
        (!list.is_empty()).then(|| crate::output::probes::Sampler::new(list, &sim))
    };
    if let Some(smp) = &sampler {
        if resume {
            truncate_series(&probes_path, sim.step)?;
        } else {
            fs::write(&probes_path, smp.header() + "\n")
                .map_err(io_err("cannot write", &probes_path))?;
        }
    }
    let probes = match sampler {
        Some(smp) => {
            let f = fs::OpenOptions::new()
                .append(true)
                .open(&probes_path)
                .map_err(io_err("cannot open", &probes_path))?;
            Some((BufWriter::new(f), smp))
        }
        None => None,
    };
    let series = fs::OpenOptions::new()
        .append(true)
        .open(&series_path)
        .map_err(io_err("cannot open", &series_path))?;
    let ss_path = dir.join("stress_strain.csv");
    let sample = match Sample::find(&sim) {
        Some(s) => {
            if resume {
                truncate_series(&ss_path, sim.step)?;
            } else {
                fs::write(&ss_path, crate::experiments::vpp::COLUMNS.join(",") + "\n")
                    .map_err(io_err("cannot write", &ss_path))?;
                let meta = dir.join("stress_strain.json");
                fs::write(&meta, crate::experiments::vpp::describe(&s) + "\n")
                    .map_err(io_err("cannot write", &meta))?;
            }
            let f = fs::OpenOptions::new()
                .append(true)
                .open(&ss_path)
                .map_err(io_err("cannot open", &ss_path))?;
            let reference = sample_ref.unwrap_or((s.reference(&sim), false));
            Some(SampleOut {
                file: BufWriter::new(f),
                sample: s,
                reference,
                warned: false,
                last: None,
            })
        }
        None => None,
    };
    let mut out = Outputs {
        dir: dir.clone(),
        series: BufWriter::new(series),
        vtk: if spec.vtk_every > 0 {
            Some(
                VtkSeries::new(&dir, "particles")
                    .map_err(io_err("cannot create VTK series in", &dir))?,
            )
        } else {
            None
        },
        probes,
        sample,
    };
    if spec.snapshot_every > 0 {
        fs::create_dir_all(dir.join("snapshots")).map_err(io_err("cannot create", &dir))?;
    }
    for w in &sim.walls {
        if let crate::engine::walls::Shape::Mesh {
            vertices,
            triangles,
            ..
        } = &w.shape
        {
            let v: Vec<[f64; 3]> = vertices.iter().map(|x| [x.x, x.y, x.z]).collect();
            let p = dir.join(format!("wall_{}.vtu", w.name));
            crate::output::vtk::write_triangles(&p, &v, triangles)
                .map_err(io_err("cannot write", &p))?;
        }
    }

    let n = sim.particles.len() as f64;
    let mut halted = false;
    let unstable = |u: Unstable, dir: &Path| RunError::Unstable(u, dir.to_path_buf());
    for k in stage0..scene.file.stages.len() {
        let st = &scene.file.stages[k];
        let fresh = !(resume && k == stage0);
        if fresh {
            sim.begin_stage(scene.stage_motions(k));
            sim.set_active_walls(&scene.stage_active_walls(k), true);
            sim.set_membrane_holds(&scene.stage_membrane_holds(k), true);
            sim.begin_stage_membranes(&scene.stage_membranes(k));
            sim.begin_stage_growth(scene.stage_growth(k));
            sim.set_stage_friction(st.friction, st.rolling_friction);
            stage_steps = 0;
            reports.push(StageReport {
                name: st.name.clone(),
                steps: 0,
                wall_seconds: 0.0,
                particle_steps_per_second: 0.0,
                end: String::new(),
            });
        }
        sim.prepare().map_err(|u| unstable(u, &dir))?;
        if let Some(s) = out.sample.as_mut() {
            if fresh {
                s.warned = false;
                // Strains count from the start of the first loading stage.
                if st.name.starts_with("load") && !s.reference.1 {
                    s.reference = (s.sample.reference(&sim), true);
                    if sim.step > 0 && spec.series_every > 0 {
                        // The reference row: the loading stage's first state.
                        emit(&mut out, &sim, &st.name, stress_box, spec, true)?;
                    }
                }
            }
        }
        if sim.step == 0 || (cfg.start_from.is_some() && k == stage0) {
            emit(&mut out, &sim, &st.name, stress_box, spec, true)?;
        }
        let target: Option<u64> = st
            .steps
            .or(st.duration.map(|d| (d / sim.dt).round().max(1.0) as u64));
        let max_steps = st
            .until
            .as_ref()
            .map(|u| (u.max_duration / sim.dt).round().max(1.0) as u64);
        let total = target.or(max_steps).unwrap_or(0);
        let bar = progress_bar(cfg.progress, total, &st.name);
        let t0 = Instant::now();
        let steps_before = stage_steps;
        let secs_before = reports.last().map_or(0.0, |r| r.wall_seconds);
        let mut end = String::from("steps");
        loop {
            if target.is_some_and(|t| stage_steps >= t) {
                end = format!("reached {} steps", stage_steps);
                break;
            }
            if let Some(u) = &st.until {
                if stage_steps > 0 && stage_steps.is_multiple_of(u.check_every) {
                    let ke = sim.particles.kinetic_energy();
                    let ub = sim.unbalanced_force();
                    let ok_ke = u.kinetic_energy_below.is_none_or(|x| ke < x);
                    let ok_ub = u.unbalanced_force_below.is_none_or(|x| ub < x);
                    let se = sim.servo_error();
                    let ok_se = u.servo_error_below.is_none_or(|x| se < x);
                    if ok_ke && ok_ub && ok_se {
                        end = format!("threshold met at step {stage_steps}: kinetic energy {ke:.3e} J, unbalanced force {ub:.3e}, servo error {se:.3e}");
                        break;
                    }
                }
                if stage_steps >= max_steps.unwrap_or(u64::MAX) {
                    end = format!("max_duration reached before the threshold (kinetic energy {:.3e} J, unbalanced force {:.3e}, servo error {:.3e})", sim.particles.kinetic_energy(), sim.unbalanced_force(), sim.servo_error());
                    bar.suspend(|| log(&format!("warning: stage \"{}\": {end}", st.name)));
                    break;
                }
            }
            // Steps until the next event (end, check, output, checkpoint, halt), so
            // the fused step loop runs uninterrupted in between.
            let until_every = |every: u64, now: u64| {
                if every > 0 {
                    every - now % every
                } else {
                    u64::MAX
                }
            };
            let mut batch = PROGRESS_BATCH;
            if let Some(t) = target {
                batch = batch.min(t - stage_steps);
            }
            if let Some(u) = &st.until {
                batch = batch.min(until_every(u.check_every, stage_steps));
                batch = batch.min(
                    max_steps
                        .unwrap_or(u64::MAX)
                        .saturating_sub(stage_steps)
                        .max(1),
                );
            }
            let probe_every = if out.probes.is_some() {
                spec.probe_every
            } else {
                0
            };
            for every in [
                probe_every,
                spec.series_every,
                spec.snapshot_every,
                spec.vtk_every,
                spec.checkpoint_every,
            ] {
                batch = batch.min(until_every(every, sim.step));
            }
            if let Some(h) = cfg.halt_at_step {
                batch = batch.min(h.saturating_sub(sim.step).max(1));
            }
            if let Err(u) = sim.step_many(batch) {
                bar.abandon();
                return Err(unstable(u, &dir));
            }
            stage_steps += batch;
            bar.set_position(stage_steps);
            let secs = t0.elapsed().as_secs_f64();
            if secs > 0.0 {
                let rate = n * (stage_steps - steps_before) as f64 / secs;
                bar.set_message(format!("{rate:.3e} particle-steps/s"));
            }
            emit(&mut out, &sim, &st.name, stress_box, spec, false)?;
            let halt = cfg.halt_at_step.is_some_and(|h| sim.step >= h);
            if spec.checkpoint_every > 0 && sim.step.is_multiple_of(spec.checkpoint_every) || halt {
                let r = reports.last_mut().unwrap();
                r.steps = stage_steps;
                r.wall_seconds = secs_before + t0.elapsed().as_secs_f64();
                write_checkpoint(
                    &dir,
                    &Checkpoint {
                        version: CHECKPOINT_VERSION,
                        stage: k,
                        stage_steps,
                        reports: reports.clone(),
                        state: sim.dynamic_state(),
                        sample_ref: out.sample.as_ref().map(|s| s.reference),
                    },
                )?;
            }
            if halt {
                halted = true;
                break;
            }
        }
        bar.finish_and_clear();
        // The probes also sample the stage's last step (when off their schedule), so the
        // last row of a stage is its final state.
        if !halted && spec.probe_every > 0 && !sim.step.is_multiple_of(spec.probe_every) {
            if let Some((w, smp)) = out.probes.as_mut() {
                writeln!(w, "{}", smp.row(&sim, &st.name))
                    .and_then(|_| w.flush())
                    .map_err(io_err("cannot write probes.csv in", &dir))?;
            }
        }
        let secs = t0.elapsed().as_secs_f64();
        let r = reports.last_mut().unwrap();
        r.steps = stage_steps;
        r.wall_seconds = secs_before + secs;
        let done = (stage_steps - steps_before) as f64;
        r.particle_steps_per_second = if r.wall_seconds > 0.0 {
            n * r.steps as f64 / r.wall_seconds
        } else {
            0.0
        };
        r.end = end;
        if let Some(s) = out.sample.as_ref() {
            let row = s.sample.row(&sim, s.reference.0);
            log(&format!(
                "sample after {}: packing fraction {:.4}, vacuum {:.4e} Pa, mean stress {:.4e} Pa, deviator {:.4e} Pa, machine force {:.4e} N, axial strain {:.4e}, grains outside {}",
                st.name, row.packing, row.vacuum, row.p_mean, row.q_dev, row.force, row.strain_axial, row.outside
            ));
        }
        log(&format!(
            "stage {:<12} {:>9} steps {:>8.2} s  {:.3e} particle-steps/s  ({})",
            st.name,
            r.steps,
            r.wall_seconds,
            if secs > 0.0 { n * done / secs } else { 0.0 },
            r.end
        ));
        if halted {
            break;
        }
        if st.save_state {
            let path = dir.join(format!("state_{}.bin", st.name));
            let ck = Checkpoint {
                version: CHECKPOINT_VERSION,
                stage: k + 1,
                stage_steps: 0,
                reports: reports.clone(),
                state: sim.dynamic_state(),
                sample_ref: out.sample.as_ref().map(|s| s.reference),
            };
            let bytes = bincode::serialize(&ck).expect("state encodes");
            let tmp = path.with_extension("bin.tmp");
            fs::write(&tmp, bytes)
                .and_then(|_| fs::rename(&tmp, &path))
                .map_err(io_err("cannot write", &path))?;
            log(&format!(
                "state after stage \"{}\" saved in {}",
                st.name,
                path.display()
            ));
        }
    }
    let pt = sim.phase_times;
    let tot = pt.integrate + pt.neighbors + pt.pairs + pt.membranes + pt.gather;
    if tot > 0.0 {
        log(&format!(
            "{} listed pairs, {} wall entries; phases: integrate {:.1} %, neighbours {:.1} %, pairs and walls {:.1} %, membranes {:.1} %, gather {:.1} % of {:.2} s in steps",
            sim.verlet.len(), sim.wall_list.particle.len(), 100.0 * pt.integrate / tot, 100.0 * pt.neighbors / tot, 100.0 * pt.pairs / tot, 100.0 * pt.membranes / tot, 100.0 * pt.gather / tot, tot
        ));
    }
    out.series
        .flush()
        .map_err(io_err("cannot write", &series_path))?;
    if !halted {
        write_checkpoint(
            &dir,
            &Checkpoint {
                version: CHECKPOINT_VERSION,
                stage: scene.file.stages.len(),
                stage_steps: 0,
                reports: reports.clone(),
                state: sim.dynamic_state(),
                sample_ref: out.sample.as_ref().map(|s| s.reference),
            },
        )?;
        let fp = dir.join("final.csv");
        write_final(&fp, &sim).map_err(io_err("cannot write", &fp))?;
        if let Some(s) = out.sample.as_mut() {
            s.file.flush().map_err(io_err("cannot write", &ss_path))?;
            match plot_stress_strain(&dir) {
                Ok(()) => log(&format!(
                    "stress–strain plot: {}",
                    dir.join("stress_strain.png").display()
                )),
                Err(e) => eprintln!("warning: no stress_strain.png: {e}"),
            }
        }
    }
    let summary = Summary {
        scene: scene.path.display().to_string(),
        name: scene.name(),
        jamdem_version: env!("CARGO_PKG_VERSION").into(),
        time_step: sim.dt,
        time_step_reason: choice.reason.clone(),
        rayleigh_time: choice.rayleigh,
        threads,
        particles: sim.particles.len(),
        steps: sim.step,
        time: sim.time,
        neighbor_rebuilds: sim.verlet.builds,
        stages: reports,
        mass_scale: scene.file.time.mass_scale,
    };
    let sp = dir.join("summary.json");
    fs::write(&sp, serde_json::to_string_pretty(&summary).unwrap() + "\n")
        .map_err(io_err("cannot write", &sp))?;
    Ok(RunOutcome {
        dir,
        summary,
        sim,
        halted,
    })
}

/// Append one CSV row and flush it (a crash keeps every complete row).
fn write_row(w: &mut BufWriter<File>, row: &str, name: &str, dir: &Path) -> Result<(), RunError> {
    writeln!(w, "{row}")
        .and_then(|_| w.flush())
        .map_err(|e| RunError::Io(format!("cannot write {name} in {}: {e}", dir.display())))
}

fn emit(
    out: &mut Outputs,
    sim: &Simulation,
    stage: &str,
    stress_box: Option<(Vec3, Vec3)>,
    spec: &crate::scene::OutputSpec,
    force: bool,
) -> Result<(), RunError> {
    let due = |every: u64| every > 0 && (force || sim.step.is_multiple_of(every));
    if due(spec.series_every) {
        let row = series_row(sim, stage, stress_box);
        write_row(&mut out.series, &row, "series.csv", &out.dir)?;
    }
    if let Some(s) = out.sample.as_mut() {
        if due(spec.series_every) {
            let row = s.sample.row(sim, s.reference.0);
            let line = row.csv(stage, sim.time, sim.step);
            write_row(&mut s.file, &line, "stress_strain.csv", &out.dir)?;
            if stage.starts_with("load") && row.inertial > 1e-3 && !s.warned {
                s.warned = true;
                eprintln!(
                    "warning: stage \"{stage}\": inertial number {:.2e} > 1e-3 (strain rate too high for a quasi-static test at this vacuum); slow the platen or report the curve as dynamic",
                    row.inertial
                );
            }
            s.last = Some(row);
        }
    }
    if let Some((w, smp)) = out.probes.as_mut() {
        if due(spec.probe_every) {
            write_row(w, &smp.row(sim, stage), "probes.csv", &out.dir)?;
        }
    }
    if due(spec.snapshot_every) {
        let p = out
            .dir
            .join("snapshots")
            .join(format!("snap_{:08}.h5", sim.step));
        with_frame(sim, |f| hdf5::write_snapshot(&p, f)).map_err(io_err("cannot write", &p))?;
    }
    if due(spec.vtk_every) {
        if let Some(v) = out.vtk.as_mut() {
            let dir = out.dir.clone();
            with_frame(sim, |f| v.write(f)).map_err(io_err("cannot write VTK in", &dir))?;
        }
    }
    Ok(())
}

fn progress_bar(enabled: bool, total: u64, name: &str) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if !enabled || !io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix:>12} [{bar:30}] {pos}/{len} steps  {msg}  ETA {eta}",
        )
        .unwrap()
        .progress_chars("=> "),
    );
    bar.set_prefix(name.to_string());
    bar
}
