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
  jamdem check scenes/two_sphere.toml      # validate and print derived quantities";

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
        /// No progress bar and no log.
        #[arg(long, short)]
        quiet: bool,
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
    let (sim, choice) = scene.build()?;
    Ok(jamdem::report::derived(&scene, &sim, &choice))
}
