//! The `jamdem` command line: parse, call the library, print.

use clap::builder::PossibleValue;
use clap::{Args, Parser, Subcommand, ValueEnum};
use jamdem::peers::Peer;
use jamdem::run::{run, RunConfig};
use jamdem::scene::Scene;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::LazyLock;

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

const SWEEP_EXAMPLES: &str = "\
Examples:
  jamdem sweep calibration/vacuum_sweep.toml --plan          # list the runs and samples, run nothing
  jamdem sweep calibration/vacuum_sweep.toml --jobs 2        # all runs here, 2 at a time
  jamdem sweep calibration/vacuum_sweep.toml --shard 0/3     # the first of 3 parts
  jamdem sweep calibration/vacuum_sweep.toml --collect       # merge the parts' indexes
  jamdem sweep calibration/vacuum_sweep.toml --slurm 3       # write a Slurm job array of 3 shards";

const CALIBRATE_EXAMPLES: &str = "\
Examples:
  jamdem calibrate calibration/paper.toml --plan     # the first round's points, run nothing
  jamdem calibrate calibration/paper.toml --jobs 2   # the search; a rerun skips finished runs";

#[derive(Parser)]
#[command(name = "jamdem", version, about = "Discrete-element simulator of granular jamming", after_help = EXAMPLES)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// `--set`, which every subcommand takes (`run` gives it a longer help).
#[derive(Args)]
struct Overrides {
    /// Override a scene value, as for `run`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
}

/// `--out` and `--set`; each subcommand but `run` says what its `--out` holds.
#[derive(Args)]
struct OutArgs {
    /// Run folder (default runs/<scene name>).
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    overrides: Overrides,
}

/// `--out`, `--set` and `--threads`, for the subcommands that run jamdem.
#[derive(Args)]
struct SceneArgs {
    #[command(flatten)]
    output: OutArgs,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = thread_count)]
    threads: Option<u64>,
}

/// `crosscheck --with`: one peer, or every peer (`both`).
#[derive(Clone, Copy)]
enum With {
    One(Peer),
    Both,
}

/// The values of `--with`: each peer's name, then `both`.
static WITH: LazyLock<Vec<With>> = LazyLock::new(|| {
    Peer::ALL
        .into_iter()
        .map(With::One)
        .chain([With::Both])
        .collect()
});

impl ValueEnum for With {
    fn value_variants<'a>() -> &'a [Self] {
        &WITH
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        match self {
            With::One(p) => p.to_possible_value(),
            With::Both => Some(PossibleValue::new("both")),
        }
    }
}

impl With {
    /// The peers named.
    fn peers(self) -> Vec<Peer> {
        match self {
            With::One(p) => vec![p],
            With::Both => Peer::ALL.to_vec(),
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene (or resume a run) and write its outputs to a run folder.
    #[command(
        after_help = EXAMPLES,
        mut_arg("set", |a| a.help("Override a scene value: KEY=VALUE with a dotted key, arrays by 0-based index or name"))
    )]
    Run {
        /// Scene file (TOML); not needed with --resume.
        #[arg(required_unless_present = "resume")]
        scene: Option<PathBuf>,
        #[command(flatten)]
        args: SceneArgs,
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
        /// Delete the outputs of an earlier run in the run folder first (only the files a
        /// run writes; without --force such a folder is refused).
        #[arg(long, conflicts_with = "resume")]
        force: bool,
        /// No progress bar and no log.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Write a scene as a LIGGGHTS deck or a YADE script, with the particle data.
    #[command(
        after_help = EXAMPLES,
        mut_arg("out", |a| a.help("Folder to write (default peers/<scene name>_<peer>)"))
    )]
    Export {
        /// Peer code: liggghts or yade.
        #[arg(long, value_enum)]
        to: Peer,
        /// Scene file (TOML).
        scene: PathBuf,
        #[command(flatten)]
        args: OutArgs,
    },
    /// Run a scene in jamdem and in LIGGGHTS and/or YADE, compare what the scene's
    /// [crosscheck] table declares, write report.md with plots; exit 1 if a tolerance fails.
    #[command(
        after_help = EXAMPLES,
        mut_arg("out", |a| a.help("Folder for the runs and the report (default runs/crosscheck/<scene name>)")),
        mut_arg("threads", |a| a.help("jamdem worker threads (the peers run on one)"))
    )]
    Crosscheck {
        /// Scene file (TOML) with a [crosscheck] table.
        scene: PathBuf,
        /// Peer(s) to compare with.
        #[arg(long, value_enum, default_value = "both")]
        with: With,
        #[command(flatten)]
        args: SceneArgs,
    },
    /// Fit the JC-p model (docs/PHYSICS.md §6) to loading curves by Levenberg–Marquardt;
    /// write fit.toml, fit.md, fit_curves.csv and fit.png (README "Calibration").
    Fit {
        /// Run folders (stress_strain.csv + .json) and CSV files of curves (columns
        /// strain, stress_pa, vacuum_pa, rate; signed, compression positive).
        #[arg(required = true, value_name = "RUN_DIR_OR_CSV")]
        inputs: Vec<PathBuf>,
        /// Branch to fit (default: every branch the inputs have data for).
        #[arg(long, value_enum)]
        branch: Option<FitBranch>,
        /// Report folder (default: fit/ beside the first input).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Reference strain rate ε̇₀ [1/s] (default 1: calibration/table1.toml's setting).
        #[arg(long, value_name = "R")]
        rate_ref: Option<f64>,
        /// Hold a constant fixed: NAME=VALUE or BRANCH.NAME=VALUE, NAME one of alpha,
        /// beta, psi, gamma, upsilon, chi, xi, mu (Table 1's units).
        #[arg(long, value_name = "NAME=VALUE")]
        fix: Vec<String>,
        /// Strain floor: points at smaller strain magnitude are left out of the fit.
        #[arg(long, value_name = "EPS", default_value_t = jamdem::calibration::fit::STRAIN_MIN)]
        strain_min: f64,
    },
    /// Write the JC-p model at one vacuum as an LS-DYNA keyword file:
    /// *MAT_PLASTICITY_COMPRESSION_TENSION (MAT_124) with its *DEFINE_CURVEs, in mm, s,
    /// tonne, N, MPa (README "Calibration").
    Lsdyna(LsdynaArgs),
    /// Run a sweep file: the cross product of its axes over a base scene, each sample
    /// prepared once and every loading run started from it, recorded in index.csv.
    #[command(after_help = SWEEP_EXAMPLES)]
    Sweep {
        /// Sweep file (TOML; see the README, "Sweeps").
        file: PathBuf,
        /// Runs at a time (default: the cores / the sweep's threads per run).
        #[arg(long, value_parser = thread_count)]
        jobs: Option<u64>,
        /// Run only the I-th of N disjoint parts (0-based), with its own index file.
        #[arg(long, value_name = "I/N", conflicts_with_all = ["slurm", "collect"])]
        shard: Option<jamdem::calibration::sweep::Shard>,
        /// Write sweep.sbatch (a job array of TASKS shards) and collect.sbatch instead of running.
        #[arg(long, value_name = "TASKS", conflicts_with = "collect")]
        slurm: Option<usize>,
        /// Merge the shards' indexes into index.csv.
        #[arg(long)]
        collect: bool,
        /// Run the rows of a GrainLearning parameter table (its columns name axes,
        /// shortcuts or scene keys) instead of the cross product.
        #[arg(long, value_name = "FILE")]
        table: Option<PathBuf>,
        /// Print the runs and their preparations, and run nothing.
        #[arg(long = "plan", conflicts_with_all = ["slurm", "collect"])]
        plan_only: bool,
        /// Output root instead of the sweep file's `out`.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Search grain micro-parameters for the set whose DEM curves come closest to a JC-p
    /// target (calibration/paper.toml: Table 1 at 0.03-0.09 MPa); each point a sweep.
    #[command(after_help = CALIBRATE_EXAMPLES)]
    Calibrate {
        /// Calibration file (TOML; see calibration/README.md).
        file: PathBuf,
        /// Runs at a time within a point (default: one per core).
        #[arg(long, value_parser = thread_count)]
        jobs: Option<u64>,
        /// Print the first round's points, and run nothing.
        #[arg(long = "plan")]
        plan_only: bool,
        /// Run nothing: rewrite the reports from the points already run (up to the first
        /// point not finished), e.g. while or after a search was stopped.
        #[arg(long = "report", conflicts_with = "plan_only")]
        report_only: bool,
        /// Output folder instead of the calibration file's `out`.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Where JC-p fails: read a finished sweep of compression runs over vacuum x seed,
    /// fit JC-p at the higher vacuums, and measure p_c by three criteria (limit.md).
    Limit {
        /// The sweep's output root (holding index.csv), e.g. runs/low_vacuum.
        sweep: PathBuf,
        /// Fit JC-p to the vacuums at or above this [Pa].
        #[arg(
            long,
            value_name = "PA",
            default_value_t = 3.0e4,
            allow_negative_numbers = true
        )]
        fit_from: f64,
        /// The sample's diameter [m]; a quarter of it bounds the representative volume.
        #[arg(
            long,
            value_name = "M",
            default_value_t = 0.051,
            allow_negative_numbers = true
        )]
        diameter: f64,
        /// The grain diameter [m].
        #[arg(
            long,
            value_name = "M",
            default_value_t = 0.003,
            allow_negative_numbers = true
        )]
        grain: f64,
        /// Output folder (default: limit/ in the sweep root).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Validate a scene and print derived quantities (masses, E*, Rayleigh step, contact time).
    Check {
        /// Scene file (TOML).
        scene: PathBuf,
        #[command(flatten)]
        overrides: Overrides,
    },
}

/// After a VPP run: the JC-p curve of Table 1 at the run's vacuum and rate beside it
/// (`jcp_table1.csv`), and `stress_strain.png` drawn again with it. A failure is a
/// warning: the run's own outputs are complete.
fn jcp_overlay(dir: &std::path::Path, quiet: bool) {
    use jamdem::calibration::{jcp::Table1, overlay};
    match overlay::write(dir, &Table1::shipped().model(), "Table 1") {
        Ok(path) => {
            if let Err(e) = jamdem::experiments::vpp::plot_stress_strain(dir) {
                eprintln!("warning: stress_strain.png without the JC-p curve: {e}");
            } else if !quiet {
                eprintln!(
                    "JC-p (Table 1) at the run's vacuum and rate: {} (drawn in stress_strain.png)",
                    path.display()
                );
            }
        }
        Err(e) => eprintln!("warning: no JC-p curve beside the run: {e}"),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Run {
            scene,
            args,
            resume,
            halt_at_step,
            quiet,
            start_from,
            force,
        } => {
            let cfg = RunConfig {
                scene: scene.unwrap_or_default(),
                out: args.output.out,
                overrides: args.output.overrides.set,
                threads: threads_checked(args.threads),
                resume,
                progress: !quiet,
                halt_at_step,
                verbose: !quiet,
                start_from,
                force,
            };
            match run(&cfg) {
                Ok(o) => {
                    if !o.halted && o.dir.join("stress_strain.csv").is_file() {
                        jcp_overlay(&o.dir, quiet);
                    }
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
            to: peer,
            scene,
            args,
        } => {
            let dir = args.out.unwrap_or_else(|| {
                let stem = scene.file_stem().unwrap_or_default().to_string_lossy();
                PathBuf::from("peers").join(format!("{stem}_{}", peer.name()))
            });
            match jamdem::peers::export_scene(&scene, &args.overrides.set, peer, &dir) {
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
        Command::Crosscheck { scene, with, args } => {
            let SceneArgs { output, threads } = args;
            let peers = with.peers();
            match jamdem::peers::crosscheck::crosscheck(
                &scene,
                &output.overrides.set,
                &peers,
                output.out,
                threads_checked(threads),
            ) {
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
        Command::Fit {
            inputs,
            branch,
            out,
            rate_ref,
            fix,
            strain_min,
        } => fit(inputs, branch, out, rate_ref, fix, strain_min),
        Command::Lsdyna(args) => lsdyna(args),
        Command::Sweep {
            file,
            jobs,
            shard,
            slurm,
            collect,
            plan_only,
            table,
            out,
        } => sweep(jamdem::calibration::sweep::SweepOptions {
            file,
            out,
            jobs: jobs.map(|j| j as usize),
            shard,
            slurm,
            collect,
            plan_only,
            table,
            exe: None,
        }),
        Command::Limit {
            sweep,
            fit_from,
            diameter,
            grain,
            out,
        } => limit(jamdem::calibration::limit::Options {
            sweep,
            fit_from,
            diameter,
            grain,
            out,
        }),
        Command::Calibrate {
            file,
            jobs,
            plan_only,
            report_only,
            out,
        } => calibrate(jamdem::calibration::calibrate::Options {
            file,
            out,
            jobs: jobs.map(|j| j as usize),
            plan_only,
            report_only,
            exe: None,
        }),
        Command::Check { scene, overrides } => match check(&scene, &overrides.set) {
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

/// `jamdem lsdyna`'s arguments.
#[derive(Args)]
struct LsdynaArgs {
    /// A fit.toml of `jamdem fit` or a constants file like calibration/table1.toml.
    #[arg(value_name = "FIT_OR_TABLE")]
    input: PathBuf,
    /// The vacuum p [MPa], 0 to 0.1 (0.05 for 50 kPa).
    #[arg(long, value_name = "P", allow_negative_numbers = true)]
    vacuum: f64,
    /// Strain rates of the rate-scaling curves [1/s], comma-separated (default
    /// 1e-3 to 1e3 times the reference rate, four a decade; rate 0 is added).
    #[arg(
        long,
        value_name = "R1,R2,...",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    rates: Option<Vec<f64>>,
    /// Total strains of the yield curves' points, comma-separated (default 0.2 % to 30 %).
    #[arg(
        long,
        value_name = "E1,E2,...",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    strains: Option<Vec<f64>>,
    /// Keyword file to write.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Where a branch missing from a one-branch fit.toml comes from (default: refuse).
    #[arg(long, value_enum, value_name = "FROM")]
    other_branch: Option<OtherBranchArg>,
    /// Bulk density [kg/m³] (default 0.57 × 1410 = 803.7: the packing fraction of
    /// the paper's sample times POM's density).
    #[arg(long, value_name = "KG_M3")]
    density: Option<f64>,
    /// Young's modulus E [MPa] (default: the compression curve's stress at
    /// --yield-strain over that strain).
    #[arg(long, value_name = "MPA", allow_negative_numbers = true)]
    young: Option<f64>,
    /// Elastic strain at first yield in compression that sets the default E (0.001).
    #[arg(long, value_name = "EPS", conflicts_with = "young")]
    yield_strain: Option<f64>,
    /// Poisson ratio (default 0.3).
    #[arg(long, value_name = "NU")]
    poisson: Option<f64>,
    /// Material id MID; the curves get 1000·MID + 1 … 4.
    #[arg(long, value_name = "MID", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=999_999))]
    mid: u32,
    /// PC [MPa] (default: a third of the compression curve's first stress).
    #[arg(long, value_name = "MPA")]
    pc: Option<f64>,
    /// PT [MPa] (default: a third of the tension curve's first stress).
    #[arg(long, value_name = "MPA")]
    pt: Option<f64>,
}

/// `jamdem lsdyna`: exit 0 with the file written, 2 on an error.
fn lsdyna(a: LsdynaArgs) -> ExitCode {
    use jamdem::calibration::lsdyna::{self, OtherBranch, Request};
    let LsdynaArgs {
        input,
        vacuum,
        rates,
        strains,
        out,
        other_branch,
        density,
        young,
        yield_strain,
        poisson,
        mid,
        pc,
        pt,
    } = a;
    let mut req = Request::new(input, vacuum, out);
    req.rates = rates;
    req.strains = strains;
    req.other_branch = match other_branch {
        None => OtherBranch::Refuse,
        Some(OtherBranchArg::Table1) => OtherBranch::Table1,
    };
    req.density_kg_m3 = density;
    req.young_mpa = young;
    req.yield_strain = yield_strain;
    req.poisson = poisson;
    req.mid = mid;
    req.pc_mpa = pc;
    req.pt_mpa = pt;
    req.command = std::env::args().skip(1).collect::<Vec<_>>().join(" ");
    req.command.insert_str(0, "jamdem ");
    match lsdyna::run(&req) {
        Ok(o) => {
            print!("{}", o.summary);
            eprintln!("wrote {}", o.out.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

/// `lsdyna --other-branch`.
#[derive(Clone, Copy, ValueEnum)]
enum OtherBranchArg {
    /// Take the missing branch from Table 1 (calibration/table1.toml, built in).
    Table1,
}

/// `fit --branch`.
#[derive(Clone, Copy, ValueEnum)]
enum FitBranch {
    Compression,
    Tension,
    Both,
}

/// `jamdem fit`: exit 0 with the reports written (a missing plot is a warning), 2 on an
/// error.
/// `jamdem sweep`: run (or plan, shard, collect, script) a sweep file; exit 1 when a
/// run failed, 2 when the sweep itself was refused.
fn sweep(opts: jamdem::calibration::sweep::SweepOptions) -> ExitCode {
    let (slurm, plan_only, collect) = (opts.slurm, opts.plan_only, opts.collect);
    match jamdem::calibration::sweep::sweep(&opts) {
        Ok(r) => {
            for n in &r.notes {
                eprintln!("{n}");
            }
            if slurm.is_none() && !plan_only {
                eprintln!(
                    "{} runs: {} skipped (done before), {} done, {} failed, {} pending; {} samples prepared; index: {}",
                    r.runs, r.skipped, r.done, r.failed, r.pending, r.prepared, r.index.display()
                );
            }
            if r.failed > 0 && !collect {
                ExitCode::from(1)
            } else {
                ExitCode::SUCCESS
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

/// `jamdem limit`: exit 0 with limit.csv, limit.md and limit.png written, 2 on an error.
fn limit(opts: jamdem::calibration::limit::Options) -> ExitCode {
    for (name, v) in [
        ("--fit-from", opts.fit_from),
        ("--diameter", opts.diameter),
        ("--grain", opts.grain),
    ] {
        if !(v.is_finite() && v > 0.0) {
            eprintln!("error: {name} {v}: allowed a finite value > 0");
            return ExitCode::from(2);
        }
    }
    match jamdem::calibration::limit::run(&opts) {
        Ok(found) => {
            if let Some(e) = &found.plot_error {
                eprintln!("warning: no limit.png: {e}");
            }
            eprintln!("reports in {}", found.dir.display());
            for s in &found.studies {
                println!(
                    "{}: {} vacuums; p_c (a) fit within 10 %: {}, (b) seed scatter below 10 %: {}, (c) representative volume within a quarter of the diameter: {}",
                    if s.label.is_empty() { "all runs" } else { &s.label },
                    s.levels.len(),
                    s.pc_text(0),
                    s.pc_text(1),
                    s.pc_text(2)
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

/// `jamdem calibrate`: exit 0 with the reports written (a missing plot is a warning), 1
/// when no point could be evaluated, 2 when the calibration file was refused.
fn calibrate(opts: jamdem::calibration::calibrate::Options) -> ExitCode {
    let plan_only = opts.plan_only;
    match jamdem::calibration::calibrate::calibrate(&opts) {
        Ok(r) => {
            print!("{}", r.summary);
            if plan_only {
                return ExitCode::SUCCESS;
            }
            if let Some(e) = &r.plot_error {
                eprintln!("warning: no calibrate.png: {e}");
            }
            if r.best.is_some() {
                ExitCode::SUCCESS
            } else {
                eprintln!("calibrate: no point has all its runs finished (see points.csv)");
                ExitCode::from(1)
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

fn fit(
    inputs: Vec<PathBuf>,
    branch: Option<FitBranch>,
    out: Option<PathBuf>,
    rate_ref: Option<f64>,
    fix: Vec<String>,
    strain_min: f64,
) -> ExitCode {
    use jamdem::calibration::fit::{self, BranchChoice};
    use jamdem::calibration::jcp::Branch;
    let branch = match branch {
        None => BranchChoice::Present,
        Some(FitBranch::Compression) => BranchChoice::One(Branch::Compression),
        Some(FitBranch::Tension) => BranchChoice::One(Branch::Tension),
        Some(FitBranch::Both) => BranchChoice::Both,
    };
    let req = fit::Request {
        inputs,
        branch,
        out,
        rate_ref,
        fix,
        strain_min,
    };
    match fit::run(&req) {
        Ok(o) => {
            print!("{}", o.summary);
            if let Some(e) = &o.plot_error {
                eprintln!("warning: no fit.png: {e}");
            }
            eprintln!("reports in {}", o.dir.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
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

/// `--threads` as a count, with a warning when it exceeds the cores: the team's helpers
/// spin between passes, so threads beyond the cores only wait for one another.
fn threads_checked(threads: Option<u64>) -> Option<usize> {
    let t = threads? as usize;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    if t > cores {
        eprintln!(
            "warning: --threads {t} on {cores} cores: threads beyond the cores spin and wait for each other, so the run gets slower; use at most {cores}"
        );
    }
    Some(t)
}

/// Parse `--threads`: a whole number ≥ 1.
fn thread_count(s: &str) -> Result<u64, String> {
    match s.parse::<u64>() {
        Ok(0) => Err("at least 1 thread (leave --threads out to use every core)".into()),
        Ok(n) => Ok(n),
        Err(_) => Err("a whole number of threads ≥ 1".into()),
    }
}
