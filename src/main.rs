//! The `jamdem` command line: parse, call the library, print.

use clap::{Parser, Subcommand};
use jamdem::run::{run, RunConfig};
use jamdem::scene::Scene;
use std::path::PathBuf;
use std::process::ExitCode;

const EXAMPLES: &str = "\
Examples:
  jamdem run scenes/bench_settle8k.toml --out runs/settle --threads 2
  jamdem run scenes/two_sphere.toml --set materials.0.restitution=0.5 --set stages.0.duration=5e-5
  jamdem run --resume runs/settle          # continue from the last checkpoint
  jamdem run scenes/vpp_small.toml --start-from runs/vpp_small/state_settle.bin \
      --set stages.2.membranes.sleeve.pressure=9e4 --out runs/vpp_90kPa   # reuse a prepared sample
  jamdem check scenes/two_sphere.toml      # validate and print derived quantities
  jamdem export --to liggghts scenes/two_sphere.toml --out peers/two_sphere
  jamdem crosscheck scenes/crosscheck/two_sphere_e05.toml --with both";

#[derive(Parser)]
#[command(name = "jamdem", version, about = "Discrete-element simulator of granular jamming", after_help = EXAMPLES)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene (or resume a run) and write its outputs to a run folder.
    #[command(after_help = EXAMPLES)]
    Run {
        /// Scene file (TOML); not needed with --resume.
        #[arg(required_unless_present = "resume")]
        scene: Option<PathBuf>,
        /// Run folder (default runs/<scene name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a scene value: KEY=VALUE with a dotted key, arrays by 0-based index or name.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Continue the run in DIR from its last checkpoint.
        #[arg(long, value_name = "DIR", conflicts_with_all = ["scene", "set", "out"])]
        resume: Option<PathBuf>,
        /// Stop after this step with a checkpoint, as if interrupted (for tests and batch queues).
        #[arg(long, value_name = "STEP")]
        halt_at_step: Option<u64>,
        /// Start from a state saved at the end of a stage (`save_state = true`, e.g. a
        /// prepared sample: runs/prep/state_settle.bin) and run the stages after it.
        #[arg(long, value_name = "FILE", conflicts_with = "resume")]
        start_from: Option<PathBuf>,
        /// No progress bar and no log.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Write a scene as a LIGGGHTS deck or a YADE script, with the particle data.
    #[command(after_help = EXAMPLES)]
    Export {
        /// Peer code: liggghts or yade.
        #[arg(long, value_parser = ["liggghts", "yade"])]
        to: String,
        /// Scene file (TOML).
        scene: PathBuf,
        /// Folder to write (default peers/<scene name>_<peer>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a scene value, as for `run`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Run a scene in jamdem and in LIGGGHTS and/or YADE, compare what the scene's
    /// [crosscheck] table declares, write report.md with plots; exit 1 if a tolerance fails.
    #[command(after_help = EXAMPLES)]
    Crosscheck {
        /// Scene file (TOML) with a [crosscheck] table.
        scene: PathBuf,
        /// Peer(s) to compare with.
        #[arg(long, value_parser = ["liggghts", "yade", "both"], default_value = "both")]
        with: String,
        /// Folder for the runs and the report (default runs/crosscheck/<scene name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a scene value, as for `run`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// jamdem worker threads (the peers run on one).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Validate a scene and print derived quantities (masses, E*, Rayleigh step, contact time).
    Check {
        /// Scene file (TOML).
        scene: PathBuf,
        /// Override a scene value, as for `run`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Run {
            scene,
            out,
            set,
            threads,
            resume,
            halt_at_step,
            quiet,
            start_from,
        } => {
            let cfg = RunConfig {
                scene: scene.unwrap_or_default(),
                out,
                overrides: set,
                threads,
                resume,
                progress: !quiet,
                halt_at_step,
                verbose: !quiet,
                start_from,
            };
            match run(&cfg) {
                Ok(o) => {
                    if !quiet {
                        let s = &o.summary;
                        eprintln!(
                            "{} {} steps, {:.4e} s simulated; outputs in {}",
                            if o.halted { "halted after" } else { "done:" },
                            s.steps,
                            s.time,
                            o.dir.display()
                        );
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(2)
                }
            }
        }
        Command::Export {
            to,
            scene,
            out,
            set,
        } => {
            let peer = jamdem::peers::Peer::parse(&to).expect("clap checked the value");
            let dir = out.unwrap_or_else(|| {
                let stem = scene.file_stem().unwrap_or_default().to_string_lossy();
                PathBuf::from("peers").join(format!("{stem}_{to}"))
            });
            match jamdem::peers::export_scene(&scene, &set, peer, &dir) {
                Ok(e) => {
                    for n in &e.notes {
                        eprintln!("note: {n}");
                    }
                    eprintln!(
                        "wrote {} in {}; run it there with: {}",
                        e.files.join(", "),
                        e.dir.display(),
                        e.command.join(" ")
                    );
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(2)
                }
            }
        }
        Command::Crosscheck {
            scene,
            with,
            out,
            set,
            threads,
        } => {
            let peers: Vec<jamdem::peers::Peer> = match with.as_str() {
                "both" => vec![jamdem::peers::Peer::Liggghts, jamdem::peers::Peer::Yade],
                p => vec![jamdem::peers::Peer::parse(p).expect("clap checked the value")],
            };
            match jamdem::peers::crosscheck::crosscheck(&scene, &set, &peers, out, threads) {
                Ok(r) => {
                    print!("{}", r.summary);
                    eprintln!("report: {}", r.report.display());
                    if r.passed {
                        ExitCode::SUCCESS
                    } else {
                        eprintln!("crosscheck FAILED: a tolerance is exceeded (see the report)");
                        ExitCode::from(1)
                    }
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(2)
                }
            }
        }
        Command::Check { scene, set } => match check(&scene, &set) {
            Ok(text) => {
                print!("{text}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        },
    }
}

fn check(path: &std::path::Path, set: &[String]) -> Result<String, jamdem::scene::SceneError> {
    let scene = Scene::load(path, set)?;
    let (mut sim, choice) = scene.build()?;
    // The start as the first stage sees it (a held sleeve, a mould already removed).
    sim.set_active_walls(&scene.stage_active_walls(0), false);
    sim.set_membrane_holds(&scene.stage_membrane_holds(0), false);
    Ok(jamdem::check::derived(&scene, &sim, &choice))
}
