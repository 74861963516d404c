//! The run driver: stages and their end conditions, output schedules, checkpoints,
//! progress, timing and `summary.json`. The physics lives in [`crate::engine::simulation`].

mod checkpoint;
mod folder;
mod outputs;
mod schedule;
mod start;
mod summary;

pub use crate::output::series::write_final;
pub use folder::{is_run_file, RUN_FILES};
pub use summary::{StageReport, Summary};

use crate::engine::simulation::{Entry, Simulation, Unstable};
use crate::output::Stage;
use crate::scene::{PlannedStage, Role, SceneError};
use checkpoint::{write_checkpoint, write_state, Checkpoint};
use outputs::Outputs;
use schedule::{Ended, Schedule};
use start::Start;
use std::fs;
use std::io;
use std::path::{Path, PathBuf};
use std::time::Instant;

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
    /// Delete the outputs of an earlier run in the folder before a fresh run (without
    /// it, such a folder is refused).
    pub force: bool,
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
/// A planned stage as the outputs see it: its name, and whether it loads the specimen
/// (its role, declared in the scene or defaulted there).
fn stage_of(stage: &PlannedStage) -> Stage<'_> {
    Stage {
        name: &stage.name,
        loading: stage.role == Role::Load,
    }
}

/// Print a log line to stderr when the run is verbose.
fn log(cfg: &RunConfig, s: &str) {
    if cfg.verbose {
        eprintln!("{s}");
    }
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

/// The run: start → outputs → for each stage { enter; loop { batch; step; emit } } →
/// the final files.
fn run_in_pool(cfg: &RunConfig, threads: usize) -> Result<RunOutcome, RunError> {
    let s = start::start(cfg, threads)?;
    let out = Outputs::open(&s)?;
    let n = s.sim.particles.len() as f64;
    let mut run = Run { cfg, s, out, n };
    let mut halted = false;
    for k in run.s.stage0..run.s.plan.stages.len() {
        run.enter_stage(k)?;
        let st = &run.s.plan.stages[k];
        let schedule = Schedule::new(&st.end, run.s.sim.settings.dt);
        let bar = summary::progress_bar(cfg.progress, schedule.total(), &st.name);
        let clock = StageClock {
            t0: Instant::now(),
            steps_before: run.s.stage_steps,
            secs_before: run.s.reports.last().map_or(0.0, |r| r.wall_seconds),
        };
        let end;
        (end, halted) = run.run_steps(k, &schedule, &bar, &clock)?;
        bar.finish_and_clear();
        run.end_stage(k, end, &clock, halted)?;
        if halted {
            break;
        }
        if run.s.plan.stages[k].save_state {
            run.save_state(k)?;
        }
    }
    run.finish(threads, halted)
}

/// The run in progress: where it started, its outputs, and the particle count.
struct Run<'c> {
    cfg: &'c RunConfig,
    s: Start,
    out: Outputs,
    /// Number of particles (for the particle-steps rate).
    n: f64,
}

/// The clock of one stage: when this session entered it, and the steps and wall-clock
/// seconds \[s\] it had before (on resume).
struct StageClock {
    t0: Instant,
    steps_before: u64,
    secs_before: f64,
}

impl Run<'_> {
    /// Enter stage `k`: its settings (unless resuming into it), its report, the sample's
    /// strain reference, and the rows of its first state.
    fn enter_stage(&mut self, k: usize) -> Result<(), RunError> {
        let (cfg, s) = (self.cfg, &mut self.s);
        let (scene, sim) = (&s.scene, &mut s.sim);
        let st = &s.plan.stages[k];
        let spec = &scene.file.output;
        let fresh = !(s.resume && k == s.stage0);
        if fresh {
            sim.enter_stage(&st.settings, Entry::Fresh);
            s.stage_steps = 0;
            s.reports.push(StageReport {
                name: st.name.clone(),
                steps: 0,
                wall_seconds: 0.0,
                particle_steps_per_second: 0.0,
                end: String::new(),
            });
        }
        if let Err(u) = sim.prepare() {
            return Err(RunError::Unstable(u, s.dir.to_path_buf()));
        }
        let stage = stage_of(st);
        if let Some(e) = self.out.experiment() {
            if fresh
                && e.stage_begins(sim, stage.loading)
                && sim.clock.step > 0
                && spec.series_every > 0
            {
                // The reference row: the loading stage's first state.
                self.out.emit(sim, stage, true)?;
            }
        }
        if sim.clock.step == 0 || (cfg.start_from.is_some() && k == s.stage0) {
            self.out.emit(sim, stage, true)?;
        }
        Ok(())
    }

    /// Step stage `k` to its end, writing the outputs and checkpoints on their
    /// schedules; returns how it ended and whether `halt_at_step` stopped it.
    fn run_steps(
        &mut self,
        k: usize,
        schedule: &Schedule,
        bar: &indicatif::ProgressBar,
        clock: &StageClock,
    ) -> Result<(String, bool), RunError> {
        let (cfg, n) = (self.cfg, self.n);
        let s = &mut self.s;
        let (scene, sim) = (&s.scene, &mut s.sim);
        let st = &s.plan.stages[k];
        let spec = &scene.file.output;
        loop {
            match schedule.ended(sim, s.stage_steps) {
                Some(Ended::Done(end)) => return Ok((end, false)),
                Some(Ended::GaveUp(end)) => {
                    bar.suspend(|| log(cfg, &format!("warning: stage \"{}\": {end}", st.name)));
                    return Ok((end, false));
                }
                None => {}
            }
            let every = self.out.every().chain([spec.checkpoint_every]);
            let batch = schedule.next_batch(s.stage_steps, sim.clock.step, every, cfg.halt_at_step);
            if let Err(u) = sim.step_many(batch) {
                bar.abandon();
                return Err(RunError::Unstable(u, s.dir.to_path_buf()));
            }
            s.stage_steps += batch;
            bar.set_position(s.stage_steps);
            let secs = clock.t0.elapsed().as_secs_f64();
            if secs > 0.0 {
                let rate = n * (s.stage_steps - clock.steps_before) as f64 / secs;
                bar.set_message(format!("{rate:.3e} particle-steps/s"));
            }
            self.out.emit(sim, stage_of(st), false)?;
            let halt = cfg.halt_at_step.is_some_and(|h| sim.clock.step >= h);
            if spec.checkpoint_every > 0 && sim.clock.step.is_multiple_of(spec.checkpoint_every)
                || halt
            {
                let r = s.reports.last_mut().unwrap();
                r.steps = s.stage_steps;
                r.wall_seconds = clock.secs_before + clock.t0.elapsed().as_secs_f64();
                let state = self.out.experiment_state();
                let ck = Checkpoint::now(k, s.stage_steps, &s.reports, &scene.resolved, sim, state);
                write_checkpoint(&s.dir, &ck)?;
            }
            if halt {
                return Ok((String::from("steps"), true));
            }
        }
    }

    /// Close stage `k`: the probes' last row, the stage's report and its log lines.
    fn end_stage(
        &mut self,
        k: usize,
        end: String,
        clock: &StageClock,
        halted: bool,
    ) -> Result<(), RunError> {
        let (cfg, n) = (self.cfg, self.n);
        let s = &mut self.s;
        let sim = &s.sim;
        let st = &s.plan.stages[k];
        // The probes also sample the stage's last step (when off their schedule), so the
        // last row of a stage is its final state.
        if !halted {
            self.out.stage_ends(sim, stage_of(st))?;
        }
        let secs = clock.t0.elapsed().as_secs_f64();
        let r = s.reports.last_mut().unwrap();
        r.steps = s.stage_steps;
        r.wall_seconds = clock.secs_before + secs;
        let done = (s.stage_steps - clock.steps_before) as f64;
        r.particle_steps_per_second = if r.wall_seconds > 0.0 {
            n * r.steps as f64 / r.wall_seconds
        } else {
            0.0
        };
        r.end = end;
        if let Some(e) = self.out.experiment() {
            log(cfg, &e.stage_summary(sim, &st.name));
        }
        log(
            cfg,
            &format!(
                "stage {:<12} {:>9} steps {:>8.2} s  {:.3e} particle-steps/s  ({})",
                st.name,
                r.steps,
                r.wall_seconds,
                if secs > 0.0 { n * done / secs } else { 0.0 },
                r.end
            ),
        );
        Ok(())
    }

    /// `state_<stage>.bin`: the state after stage `k`, for `--start-from`.
    fn save_state(&self, k: usize) -> Result<(), RunError> {
        let s = &self.s;
        let st = &s.plan.stages[k];
        let path = s.dir.join(format!("state_{}.bin", st.name));
        let state = self.out.experiment_state();
        let ck = Checkpoint::now(k + 1, 0, &s.reports, &s.scene.resolved, &s.sim, state);
        write_state(&path, &ck)?;
        log(
            self.cfg,
            &format!(
                "state after stage \"{}\" saved in {}",
                st.name,
                path.display()
            ),
        );
        Ok(())
    }

    /// After the last stage (or the halt): the phase times, the last checkpoint,
    /// `final.csv`, the plot and `summary.json`.
    fn finish(mut self, threads: usize, halted: bool) -> Result<RunOutcome, RunError> {
        let cfg = self.cfg;
        let s = &mut self.s;
        let (sim, dir) = (&s.sim, &s.dir);
        let pt = sim.totals.phase_times;
        let tot = pt.integrate + pt.neighbors + pt.pairs + pt.membranes + pt.gather + pt.bodies;
        if tot > 0.0 {
            // The rigid bodies' share, where there are any (the coupling's cost).
            let bodies = if sim.model.bodies.is_some() {
                format!(", rigid bodies {:.1} %", 100.0 * pt.bodies / tot)
            } else {
                String::new()
            };
            log(cfg, &format!(
                "{} listed pairs, {} wall entries; phases: integrate {:.1} %, neighbours {:.1} %, pairs and walls {:.1} %, membranes {:.1} %, gather {:.1} %{bodies} of {:.2} s in steps",
                sim.contacts.lists.verlet.len(), sim.contacts.lists.wall_list.particle.len(), 100.0 * pt.integrate / tot, 100.0 * pt.neighbors / tot, 100.0 * pt.pairs / tot, 100.0 * pt.membranes / tot, 100.0 * pt.gather / tot, tot
            ));
        }
        self.out.finish()?;
        if !halted {
            let ck = Checkpoint::now(
                s.plan.stages.len(),
                0,
                &s.reports,
                &s.scene.resolved,
                sim,
                self.out.experiment_state(),
            );
            write_checkpoint(dir, &ck)?;
            let fp = dir.join("final.csv");
            write_final(&fp, sim).map_err(io_err("cannot write", &fp))?;
            if let Some(e) = self.out.experiment() {
                e.complete(sim, &|line| log(cfg, line))
                    .map_err(|e| RunError::Io(e.to_string()))?;
            }
        }
        let experiment = self.out.experiment().and_then(|e| e.figures());
        let Start {
            scene,
            dir,
            sim,
            choice,
            reports,
            ..
        } = self.s;
        let summary = Summary {
            scene: scene.path.display().to_string(),
            name: scene.name(),
            jamdem_version: env!("CARGO_PKG_VERSION").into(),
            time_step: sim.settings.dt,
            time_step_reason: choice.reason.clone(),
            rayleigh_time: choice.rayleigh,
            threads,
            particles: sim.particles.len(),
            steps: sim.clock.step,
            time: sim.clock.time,
            neighbor_rebuilds: sim.contacts.lists.verlet.builds,
            stages: reports,
            mass_scale: scene.file.time.mass_scale,
            experiment,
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
}
