//! `jamdem calibrate`: a search over grain micro-parameters for the set whose DEM curves
//! come closest to a JC-p target (Table 1 by default), each evaluated point a sweep of
//! loading runs (vacuums × compression and tension) from one prepared sample.
//!
//! The calibration file (TOML, unknown keys refused; `calibration/paper.toml` is the
//! paper's target):
//!
//! ```toml
//! name = "paper"
//! compression_scene = "../scenes/vpp_compression.toml"  # relative to this file
//! tension_scene = "../scenes/vpp_tension.toml"          # optional; same preparation
//! prepare = "settle"                # the stage whose saved state is each point's sample
//! vacuum_key = "stages.vacuum.membranes.sleeve.pressure"
//! vacuums = [3.0e4, 5.0e4, 7.0e4, 9.0e4]                # Pa
//! error_from = 0.03                 # eq. 4 counted at strains ≥ this (the paper: 3 mm)
//! out = "../runs/calibrate_paper"
//! [search]
//! points = 4      # Latin-hypercube points per round
//! rounds = 1      # each later round samples a box around the best so far
//! shrink = 0.5    # that box's half-width, per round, as a fraction of the full range
//! seed = 1
//! base = true     # also evaluate the scenes as shipped (point p00)
//! [[parameters]]
//! name = "friction"
//! key = "materials.0.friction"      # any key `jamdem run --set` takes
//! range = [0.2, 0.8]
//! base = 0.3                        # its value in the scenes as shipped
//! log = false                       # sample ln(value) uniformly instead
//! ```
//!
//! The search: round 0 is the shipped point (with `base = true`) and a Latin hypercube of
//! `points` points over the parameters' ranges; each later round is a Latin hypercube in
//! a box centred on the best point so far, `shrink^round` of the range wide on each side,
//! clipped to the range. It is deterministic (the seed), and a rerun skips the runs that
//! finished: every point is a sweep (`points/pNN/sweep.toml`) and its `index.csv`.
//!
//! The objective of a point is the root mean square of eq. 4, `(DEM − JC-p)/JC-p` with
//! JC-p as the reference here (the target is the model), over every curve's points at
//! strains ≥ `error_from`, each curve weighted alike. Written to the output folder:
//! `points.csv` (every point, its parameters, objective and per-curve maximum error),
//! `calibrate.md` (the search, the best point's errors per curve, the pressure-free part
//! of the stress of every point against JC-p's), `best.toml`, `best_curves.csv` and
//! `calibrate.png`.

use super::fit::{self, Curve};
use super::jcp::{Branch, Constants, Table1};
use super::sweep::{self, Status, SweepOptions};
use serde::Deserialize;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

/// The calibration file as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CalibrationFile {
    name: Option<String>,
    compression_scene: String,
    tension_scene: Option<String>,
    prepare: String,
    vacuum_key: Option<String>,
    vacuums: Vec<f64>,
    #[serde(default = "default_error_from")]
    error_from: f64,
    out: Option<String>,
    table: Option<String>,
    search: Search,
    parameters: Vec<Parameter>,
}

fn default_error_from() -> f64 {
    0.03
}

/// `[search]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Search {
    /// Latin-hypercube points per round.
    pub points: usize,
    /// Rounds (at least 1).
    #[serde(default = "one")]
    pub rounds: usize,
    /// The half-width of a later round's box per round, as a fraction of the range.
    #[serde(default = "half")]
    pub shrink: f64,
    /// Seed of the hypercubes.
    #[serde(default = "one_u64")]
    pub seed: u64,
    /// Evaluate the scenes as shipped too (point `p00`).
    #[serde(default = "yes")]
    pub base: bool,
}

fn one() -> usize {
    1
}
fn one_u64() -> u64 {
    1
}
fn half() -> f64 {
    0.5
}
fn yes() -> bool {
    true
}

/// One free micro-parameter.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Parameter {
    /// Its name (a column of `points.csv`, an axis of each point's sweep).
    pub name: String,
    /// The scene key it sets.
    pub key: String,
    /// The range searched.
    pub range: [f64; 2],
    /// Its value in the scenes as shipped.
    pub base: f64,
    /// Sample its logarithm uniformly.
    #[serde(default)]
    pub log: bool,
}

/// A calibration resolved from its file.
#[derive(Clone, Debug)]
pub struct Calibration {
    /// The calibration file.
    pub file: PathBuf,
    /// Name (`name` or the file stem).
    pub name: String,
    /// The two scenes (absolute).
    pub compression_scene: PathBuf,
    /// The tension scene (absolute), if the target has a tension branch.
    pub tension_scene: Option<PathBuf>,
    /// The prepare stage.
    pub prepare: String,
    /// The vacuum key of the point sweeps (or the sweep's shortcut).
    pub vacuum_key: Option<String>,
    /// The vacuums \[Pa\].
    pub vacuums: Vec<f64>,
    /// Eq. 4 counted from this strain.
    pub error_from: f64,
    /// Output folder.
    pub root: PathBuf,
    /// The JC-p target.
    pub table: Table1,
    /// Where the target came from.
    pub table_source: String,
    /// The search.
    pub search: Search,
    /// The free parameters.
    pub parameters: Vec<Parameter>,
}

/// Read and check a calibration file. Errors name the file, the key and what is allowed.
pub fn load(file: &Path, out: Option<&Path>) -> Result<Calibration, String> {
    let f = file.display().to_string();
    let text = fs::read_to_string(file).map_err(|e| format!("cannot read {f}: {e}"))?;
    let de = toml::Deserializer::new(&text);
    let spec: CalibrationFile = serde_path_to_error::deserialize(de).map_err(|e| {
        format!(
            "{f}: key `{}`: {} (a calibration file has name, compression_scene, tension_scene, prepare, vacuum_key, vacuums, error_from, out, table, [search] and [[parameters]])",
            e.path(),
            e.inner().message()
        )
    })?;
    let dir = file.parent().unwrap_or(Path::new("."));
    let rel = |p: &str| dir.join(p);
    let scene = |key: &str, p: &str| -> Result<PathBuf, String> {
        let path = rel(p);
        fs::canonicalize(&path)
            .map_err(|e| format!("{f}: key `{key}`: cannot open {}: {e}", path.display()))
    };
    let compression_scene = scene("compression_scene", &spec.compression_scene)?;
    let tension_scene = spec
        .tension_scene
        .as_deref()
        .map(|t| scene("tension_scene", t))
        .transpose()?;
    if spec.vacuums.is_empty() {
        return Err(format!(
            "{f}: key `vacuums`: empty; give the vacuum levels [Pa], e.g. [3.0e4, 5.0e4]"
        ));
    }
    for (i, v) in spec.vacuums.iter().enumerate() {
        if !(v.is_finite() && *v > 0.0 && *v <= 1.0e5) {
            return Err(format!(
                "{f}: key `vacuums.{i}` = {v}: allowed 0 < p ≤ 1e5 Pa"
            ));
        }
    }
    if !(spec.error_from.is_finite() && (0.0..0.5).contains(&spec.error_from)) {
        return Err(format!(
            "{f}: key `error_from` = {}: allowed a strain in [0, 0.5)",
            spec.error_from
        ));
    }
    let s = &spec.search;
    if s.points == 0 || s.points > 1000 {
        return Err(format!(
            "{f}: key `search.points` = {}: allowed 1 to 1000",
            s.points
        ));
    }
    if s.rounds == 0 || s.rounds > 100 {
        return Err(format!(
            "{f}: key `search.rounds` = {}: allowed 1 to 100",
            s.rounds
        ));
    }
    if !(s.shrink > 0.0 && s.shrink < 1.0) {
        return Err(format!(
            "{f}: key `search.shrink` = {}: allowed 0 < shrink < 1",
            s.shrink
        ));
    }
    if spec.parameters.is_empty() {
        return Err(format!(
            "{f}: no [[parameters]]: name at least one micro-parameter to search"
        ));
    }
    for (i, p) in spec.parameters.iter().enumerate() {
        let [lo, hi] = p.range;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) || (p.log && lo <= 0.0) {
            return Err(format!(
                "{f}: key `parameters.{i}.range` = [{lo}, {hi}]: allowed finite lo < hi{}",
                if p.log { ", lo > 0 (log = true)" } else { "" }
            ));
        }
        if !(p.base.is_finite() && lo <= p.base && p.base <= hi) {
            return Err(format!(
                "{f}: key `parameters.{i}.base` = {}: allowed inside the range [{lo}, {hi}]",
                p.base
            ));
        }
        if p.name.is_empty()
            || !p
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_')
            || ["vacuum", "direction"].contains(&p.name.as_str())
        {
            return Err(format!("{f}: key `parameters.{i}.name` = `{}`: allowed letters, digits and _, not `vacuum` or `direction`", p.name));
        }
        if spec.parameters[..i].iter().any(|q| q.name == p.name) {
            return Err(format!(
                "{f}: key `parameters.{i}.name`: `{}` twice",
                p.name
            ));
        }
    }
    let (table, table_source) = match &spec.table {
        Some(t) => (
            Table1::load(&rel(t)).map_err(|e| format!("{f}: key `table`: {e}"))?,
            rel(t).display().to_string(),
        ),
        None => (
            Table1::shipped(),
            "calibration/table1.toml (built in)".into(),
        ),
    };
    let name = spec.name.clone().unwrap_or_else(|| {
        file.file_stem()
            .map_or("calibration".into(), |s| s.to_string_lossy().into_owned())
    });
    let root = match (out, &spec.out) {
        (Some(o), _) => o.to_path_buf(),
        (None, Some(o)) => rel(o),
        (None, None) => PathBuf::from("runs").join(&name),
    };
    let cal = Calibration {
        file: file.to_path_buf(),
        name,
        compression_scene,
        tension_scene,
        prepare: spec.prepare,
        vacuum_key: spec.vacuum_key,
        vacuums: spec.vacuums,
        error_from: spec.error_from,
        root,
        table,
        table_source,
        search: spec.search,
        parameters: spec.parameters,
    };
    // Every scene key must be one the scenes take: plan the shipped point's sweep.
    let probe = std::env::temp_dir().join(format!(
        "jamdem-calibrate-{}-{}",
        std::process::id(),
        cal.name
    ));
    fs::create_dir_all(&probe).map_err(|e| format!("cannot create {}: {e}", probe.display()))?;
    let base: Vec<f64> = cal.parameters.iter().map(|p| p.base).collect();
    let sweep_file = probe.join("sweep.toml");
    let written = fs::write(&sweep_file, point_sweep(&cal, "probe", &base))
        .map_err(|e| format!("cannot write {}: {e}", sweep_file.display()));
    let planned =
        written.and_then(|_| sweep::plan(&sweep_file, None, None).map_err(|e| format!("{f}: {e}")));
    let _ = fs::remove_dir_all(&probe);
    planned?;
    Ok(cal)
}

/// A TOML number that reads back as the same `f64`.
fn num(v: f64) -> String {
    let s = format!("{v:?}");
    if s.contains(['.', 'e', 'E']) || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    }
}

/// The sweep file of one point: the vacuums × the two scenes, each parameter an axis of
/// one value (so its value is a column of the point's `index.csv` and in the folders).
pub fn point_sweep(cal: &Calibration, id: &str, values: &[f64]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Written by jamdem calibrate: point {id} of {}.",
        cal.file.display()
    );
    let _ = writeln!(s, "name = \"{id}\"");
    let _ = writeln!(
        s,
        "scene = {:?}",
        cal.compression_scene.display().to_string()
    );
    let _ = writeln!(s, "prepare = {:?}", cal.prepare);
    let _ = writeln!(s, "out = \".\"");
    let _ = writeln!(s, "threads = 1");
    if let Some(k) = &cal.vacuum_key {
        let _ = writeln!(s, "\n[keys]\nvacuum = {k:?}");
    }
    let vac: Vec<String> = cal.vacuums.iter().map(|v| num(*v)).collect();
    let _ = writeln!(
        s,
        "\n[[axes]]\nname = \"vacuum\"\nvalues = [{}]",
        vac.join(", ")
    );
    if let Some(t) = &cal.tension_scene {
        let _ = writeln!(
            s,
            "\n[[axes]]\nname = \"direction\"\nscenes = [{:?}, {:?}]\nlabels = [\"compression\", \"tension\"]",
            cal.compression_scene.display().to_string(),
            t.display().to_string()
        );
    }
    for (p, v) in cal.parameters.iter().zip(values) {
        let _ = writeln!(
            s,
            "\n[[axes]]\nname = {:?}\nkey = {:?}\nvalues = [{}]",
            p.name,
            p.key,
            num(*v)
        );
    }
    s
}

/// A small deterministic generator (SplitMix64) for the hypercubes.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// `n` points of a Latin hypercube in `[0, 1)^dims`.
pub fn latin_hypercube(n: usize, dims: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = Rng(seed);
    let mut pts = vec![vec![0.0; dims]; n];
    for d in 0..dims {
        let mut perm: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            let j = (rng.next() % (i as u64 + 1)) as usize;
            perm.swap(i, j);
        }
        for (i, p) in pts.iter_mut().enumerate() {
            p[d] = (perm[i] as f64 + rng.uniform()) / n as f64;
        }
    }
    pts
}

impl Parameter {
    /// The unit coordinate of a value (logarithmic where `log`).
    fn unit(&self, v: f64) -> f64 {
        let [lo, hi] = self.range;
        if self.log {
            (v.ln() - lo.ln()) / (hi.ln() - lo.ln())
        } else {
            (v - lo) / (hi - lo)
        }
    }
    /// The value at a unit coordinate.
    fn value(&self, u: f64) -> f64 {
        let [lo, hi] = self.range;
        if self.log {
            (lo.ln() + u * (hi.ln() - lo.ln())).exp()
        } else {
            lo + u * (hi - lo)
        }
    }
}

/// The points of round `round`: the hypercube in the round's box around `centre` (unit
/// coordinates; the full range in round 0).
pub fn round_points(cal: &Calibration, round: usize, centre: Option<&[f64]>) -> Vec<Vec<f64>> {
    let dims = cal.parameters.len();
    let seed = cal.search.seed.wrapping_add(round as u64 * 0x1000_0001);
    let cube = latin_hypercube(cal.search.points, dims, seed);
    let half = cal.search.shrink.powi(round as i32);
    cube.into_iter()
        .map(|u| {
            (0..dims)
                .map(|d| {
                    let (lo, hi) = match (round, centre) {
                        (0, _) | (_, None) => (0.0, 1.0),
                        (_, Some(c)) => ((c[d] - half).max(0.0), (c[d] + half).min(1.0)),
                    };
                    cal.parameters[d].value(lo + u[d] * (hi - lo))
                })
                .collect()
        })
        .collect()
}

/// One curve of a point against the target.
#[derive(Clone, Debug)]
pub struct CurveError {
    /// The vacuum \[Pa\].
    pub vacuum_pa: f64,
    /// Its branch.
    pub branch: Branch,
    /// Eq. 4 at 2 % and 5 % (`None` where the curve does not reach it).
    pub at: [Option<f64>; 2],
    /// The curve's last strain, and eq. 4 there.
    pub end: (f64, Option<f64>),
    /// RMS and maximum |eq. 4| at strains ≥ `error_from`.
    pub rms: f64,
    /// See `rms`.
    pub max: f64,
    /// DEM stress at 5 % \[Pa\] (`None` where not reached).
    pub dem_5: Option<f64>,
    /// JC-p stress at 5 % \[Pa\].
    pub jcp_5: f64,
    /// The packing fraction at the start of loading (`packing_fraction` of the first
    /// loading row), where the run folder has it.
    pub packing: Option<f64>,
}

/// The packing fraction of a run folder's first loading row.
fn packing_at_load(dir: &Path) -> Option<f64> {
    super::limit::LoadingRows::read(dir)?.first("packing_fraction")
}

/// The mean packing fraction at the start of loading over a point's runs.
fn mean_packing(ev: &Evaluated) -> Option<f64> {
    let v: Vec<f64> = ev.curves.iter().filter_map(|c| c.packing).collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// A point evaluated.
#[derive(Clone, Debug)]
pub struct Evaluated {
    /// `pNN`.
    pub id: String,
    /// Its round (`base` for the shipped point: round 0).
    pub round: usize,
    /// Parameter values.
    pub values: Vec<f64>,
    /// The objective (`None` where a run failed or is missing).
    pub objective: Option<f64>,
    /// Per curve, vacuum-major then compression, tension.
    pub curves: Vec<CurveError>,
    /// Why the objective is missing.
    pub message: String,
    /// The ids of the runs that did not finish.
    pub failed: Vec<String>,
    /// The runs' folders (absolute), as `curves`.
    pub folders: Vec<PathBuf>,
}

/// Eq. 4 with the target as the reference: `(dem − model)/model` at strain `eps`.
fn rel_error(c: &Curve, k: &Constants, rate_ref: f64, eps: f64) -> Option<f64> {
    let d = c.stress_at(eps)?;
    let m = k.sigma_pa(eps, c.rate_per_s, c.vacuum_pa, rate_ref).ok()?;
    (m != 0.0).then(|| (d - m) / m)
}

/// The errors of one curve.
fn curve_error(cal: &Calibration, c: &Curve) -> CurveError {
    let k = *cal.table.model().branch(c.branch);
    let r = cal.table.settings.rate_ref_per_s;
    let errs: Vec<f64> = c
        .fitted(cal.error_from.max(1e-9))
        .into_iter()
        .filter_map(|i| {
            let m = k.sigma_pa(c.strain[i], c.rate_per_s, c.vacuum_pa, r).ok()?;
            Some((c.stress_pa[i] - m) / m)
        })
        .collect();
    let n = errs.len().max(1) as f64;
    let last = c.strain.last().copied().unwrap_or(0.0);
    CurveError {
        vacuum_pa: c.vacuum_pa,
        branch: c.branch,
        at: [rel_error(c, &k, r, 0.02), rel_error(c, &k, r, 0.05)],
        end: (last, rel_error(c, &k, r, last)),
        rms: (errs.iter().map(|e| e * e).sum::<f64>() / n).sqrt(),
        max: errs.iter().fold(0.0, |a, e| a.max(e.abs())),
        dem_5: c.stress_at(0.05),
        jcp_5: k
            .sigma_pa(0.05, c.rate_per_s, c.vacuum_pa, r)
            .unwrap_or(f64::NAN),
        packing: None,
    }
}

/// Evaluate the point whose sweep is in `dir`, once its runs have finished.
fn evaluate(
    cal: &Calibration,
    id: &str,
    round: usize,
    values: &[f64],
    dir: &Path,
) -> Result<Evaluated, String> {
    let sw = sweep::plan(&dir.join("sweep.toml"), None, None).map_err(|e| e.to_string())?;
    let statuses = sweep::run_statuses(&sw);
    let mut ev = Evaluated {
        id: id.into(),
        round,
        values: values.to_vec(),
        objective: None,
        curves: Vec::new(),
        message: String::new(),
        failed: Vec::new(),
        folders: Vec::new(),
    };
    let mut failed = Vec::new();
    for (run, (status, msg)) in sw.runs.iter().zip(&statuses) {
        let folder = sw.root.join(&run.folder);
        if *status != Status::Done {
            failed.push(format!("{} {}: {msg}", run.id, status.name()));
            ev.failed.push(run.id.clone());
            continue;
        }
        match fit::read_run_folder(&folder) {
            Ok(c) => {
                let mut e = curve_error(cal, &c);
                e.packing = packing_at_load(&folder);
                ev.curves.push(e);
                ev.folders.push(folder);
            }
            Err(e) => {
                failed.push(format!("{}: {e}", run.id));
                ev.failed.push(run.id.clone());
            }
        }
    }
    if failed.is_empty() {
        let n = ev.curves.len().max(1) as f64;
        ev.objective = Some((ev.curves.iter().map(|c| c.rms * c.rms).sum::<f64>() / n).sqrt());
    } else {
        ev.message = failed.join("; ");
    }
    Ok(ev)
}

/// What `jamdem calibrate` was asked to do.
#[derive(Clone, Debug, Default)]
pub struct Options {
    /// The calibration file.
    pub file: PathBuf,
    /// Output folder instead of the file's `out`.
    pub out: Option<PathBuf>,
    /// Runs at a time within a point (default: one per core).
    pub jobs: Option<usize>,
    /// Print the first round's points and write nothing.
    pub plan_only: bool,
    /// Run nothing: rewrite the reports from the points whose runs have all been tried,
    /// in search order, up to the first that has not.
    pub report_only: bool,
    /// The jamdem binary the runs use (default: this process's).
    pub exe: Option<PathBuf>,
}

/// What a calibration did.
#[derive(Clone, Debug)]
pub struct Report {
    /// Every point evaluated.
    pub points: Vec<Evaluated>,
    /// Index of the best into `points` (`None` if no point was complete).
    pub best: Option<usize>,
    /// The output folder.
    pub root: PathBuf,
    /// The plot's error, where `calibrate.png` could not be drawn.
    pub plot_error: Option<String>,
    /// Text to print.
    pub summary: String,
}

/// Run the search (or print its first round with `plan_only`).
pub fn calibrate(opts: &Options) -> Result<Report, String> {
    let cal = load(&opts.file, opts.out.as_deref())?;
    let names: Vec<&str> = cal.parameters.iter().map(|p| p.name.as_str()).collect();
    if opts.plan_only {
        let mut s = format!(
            "calibration {}: {} parameters ({}), {} vacuums × {} per point, {} round(s) of {} points{}\n",
            cal.name,
            names.len(),
            names.join(", "),
            cal.vacuums.len(),
            if cal.tension_scene.is_some() { "compression and tension" } else { "compression" },
            cal.search.rounds,
            cal.search.points,
            if cal.search.base { " after the shipped point p00" } else { "" }
        );
        if cal.search.base {
            let _ = writeln!(s, "  p00 {}", show(&cal, &base_values(&cal)));
        }
        for (i, v) in round_points(&cal, 0, None).iter().enumerate() {
            let _ = writeln!(s, "  p{:02} {}", i + 1, show(&cal, v));
        }
        return Ok(Report {
            points: Vec::new(),
            best: None,
            root: cal.root,
            plot_error: None,
            summary: s,
        });
    }
    fs::create_dir_all(cal.root.join("points"))
        .map_err(|e| format!("cannot create {}: {e}", cal.root.display()))?;
    let mut done: Vec<Evaluated> = Vec::new();
    let mut plot_error = None;
    let mut next_id = 0usize;
    'rounds: for round in 0..cal.search.rounds {
        let mut pts = Vec::new();
        if round == 0 && cal.search.base {
            pts.push(base_values(&cal));
        }
        let centre = best_of(&done).map(|b| {
            cal.parameters
                .iter()
                .zip(&done[b].values)
                .map(|(p, v)| p.unit(*v))
                .collect::<Vec<f64>>()
        });
        pts.extend(round_points(&cal, round, centre.as_deref()));
        for values in pts {
            let id = format!("p{next_id:02}");
            next_id += 1;
            let dir = cal.root.join("points").join(&id);
            if opts.report_only {
                // Only the points whose runs have all been tried, as their index says.
                let ran = fs::read_to_string(dir.join("index.csv"))
                    .map(|t| !t.contains(",pending,"))
                    .unwrap_or(false);
                if !ran {
                    break 'rounds;
                }
                let ev = evaluate(&cal, &id, round, &values, &dir)?;
                done.push(ev);
                write_reports(&cal, &done)?;
                continue;
            }
            fs::create_dir_all(&dir)
                .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
            let file = dir.join("sweep.toml");
            fs::write(&file, point_sweep(&cal, &id, &values))
                .map_err(|e| format!("cannot write {}: {e}", file.display()))?;
            eprintln!(
                "calibrate: round {round}, point {id}: {}",
                show(&cal, &values)
            );
            let r = sweep::sweep(&SweepOptions {
                file: file.clone(),
                jobs: opts.jobs,
                exe: opts.exe.clone(),
                ..Default::default()
            })
            .map_err(|e| e.to_string())?;
            eprintln!(
                "calibrate: {id}: {} runs ({} done before, {} done now, {} failed)",
                r.runs, r.skipped, r.done, r.failed
            );
            let ev = evaluate(&cal, &id, round, &values, &dir)?;
            match ev.objective {
                Some(o) => eprintln!("calibrate: {id}: rms eq. 4 = {:.1} %", 100.0 * o),
                None => eprintln!("calibrate: {id}: no objective: {}", ev.message),
            }
            done.push(ev);
            write_reports(&cal, &done)?;
            plot_error =
                crate::output::plot::draw(PLOT, &cal.root, "plot best_curves.csv yourself").err();
        }
    }
    if opts.report_only && !done.is_empty() {
        plot_error =
            crate::output::plot::draw(PLOT, &cal.root, "plot best_curves.csv yourself").err();
    }
    let best = best_of(&done);
    let summary = summary_text(&cal, &done, best);
    Ok(Report {
        points: done,
        best,
        root: cal.root,
        plot_error,
        summary,
    })
}

fn base_values(cal: &Calibration) -> Vec<f64> {
    cal.parameters.iter().map(|p| p.base).collect()
}

fn show(cal: &Calibration, v: &[f64]) -> String {
    cal.parameters
        .iter()
        .zip(v)
        .map(|(p, x)| format!("{} = {x:.4e}", p.name))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The point with the least objective.
fn best_of(done: &[Evaluated]) -> Option<usize> {
    (0..done.len())
        .filter(|&i| done[i].objective.is_some())
        .min_by(|&a, &b| {
            done[a]
                .objective
                .unwrap()
                .total_cmp(&done[b].objective.unwrap())
        })
}

/// The intercept and slope of the least-squares line `y = a + b x`.
fn line(x: &[f64], y: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxx: f64 = x.iter().map(|v| (v - mx) * (v - mx)).sum();
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let b = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    (my - b * mx, b)
}

/// The compressive stress at 5 % against p of a point, as the line `a + b p`: (a, b) for
/// the DEM and for the target, in Pa and Pa/Pa; `None` without two vacuums reaching 5 %.
pub fn pressure_split(ev: &Evaluated) -> Option<((f64, f64), (f64, f64))> {
    let c: Vec<&CurveError> = ev
        .curves
        .iter()
        .filter(|c| c.branch == Branch::Compression && c.dem_5.is_some())
        .collect();
    if c.len() < 2 {
        return None;
    }
    let p: Vec<f64> = c.iter().map(|c| c.vacuum_pa).collect();
    let dem: Vec<f64> = c.iter().map(|c| c.dem_5.unwrap()).collect();
    let jcp: Vec<f64> = c.iter().map(|c| c.jcp_5).collect();
    Some((line(&p, &dem), line(&p, &jcp)))
}

/// The least error any strength proportional to the vacuum can reach against `k`: at each
/// strain of a grid of `n` from `from` to `to`, the best `σ = p·g(ε)` over the vacuums
/// `ps` \[Pa\] (least squares in relative error: `g = Σx/Σx²`, `x = p/σ_model`). Returns the
/// RMS relative error per vacuum over the grid, and over all of them (as the objective
/// weighs curves). A cohesionless packing's strength scales with its confinement, so this
/// is the floor such a packing meets without a term that does not scale with p.
pub fn proportional_floor(
    k: &Constants,
    ps: &[f64],
    from: f64,
    to: f64,
    rate: f64,
    rate_ref: f64,
    n: usize,
) -> Option<(Vec<f64>, f64)> {
    if ps.is_empty() || n < 2 || to.partial_cmp(&from) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let mut sq = vec![0.0; ps.len()];
    for i in 0..n {
        let eps = from + (to - from) * i as f64 / (n - 1) as f64;
        let x: Vec<f64> = ps
            .iter()
            .map(|&p| Some(p / k.sigma_pa(eps, rate, p, rate_ref).ok()?))
            .collect::<Option<_>>()?;
        let g = x.iter().sum::<f64>() / x.iter().map(|v| v * v).sum::<f64>();
        for (s, xv) in sq.iter_mut().zip(&x) {
            *s += (xv * g - 1.0).powi(2);
        }
    }
    let per: Vec<f64> = sq.iter().map(|s| (s / n as f64).sqrt()).collect();
    let all = (per.iter().map(|v| v * v).sum::<f64>() / per.len() as f64).sqrt();
    Some((per, all))
}

/// The floor of [`proportional_floor`] for each branch of a point's curves, over the
/// strains they reach: (branch, per-vacuum RMS, overall RMS, strain range).
fn floors(cal: &Calibration, ev: &Evaluated) -> Vec<(Branch, Vec<f64>, f64, f64)> {
    let mut out = Vec::new();
    for b in Branch::ALL {
        let c: Vec<&CurveError> = ev.curves.iter().filter(|c| c.branch == b).collect();
        if c.is_empty() {
            continue;
        }
        let to = c.iter().map(|c| c.end.0).fold(f64::INFINITY, f64::min);
        let ps: Vec<f64> = c.iter().map(|c| c.vacuum_pa).collect();
        let r = cal.table.settings.rate_ref_per_s;
        if let Some((per, all)) = proportional_floor(
            cal.table.model().branch(b),
            &ps,
            cal.error_from,
            to,
            r,
            r,
            50,
        ) {
            out.push((b, per, all, to));
        }
    }
    out
}

/// A parameter value for a table: four significant digits.
fn short(v: f64) -> String {
    if v != 0.0 && !(1e-3..1e4).contains(&v.abs()) {
        format!("{v:.3e}")
    } else {
        format!("{:.4}", v)
    }
}

fn pct(v: Option<f64>) -> String {
    v.map_or("–".into(), |e| format!("{:+.1} %", 100.0 * e))
}

/// Write `points.csv`, `calibrate.md`, `best.toml` and `best_curves.csv`.
fn write_reports(cal: &Calibration, done: &[Evaluated]) -> Result<(), String> {
    let w = |name: &str, text: String| {
        let path = cal.root.join(name);
        let tmp = cal.root.join(format!("{name}.tmp"));
        fs::write(&tmp, text)
            .and_then(|_| fs::rename(&tmp, &path))
            .map_err(|e| format!("cannot write {}: {e}", path.display()))
    };
    // points.csv
    let mut s = String::from("id,round");
    for p in &cal.parameters {
        let _ = write!(s, ",{}", p.name);
    }
    s.push_str(",objective_rms");
    for v in &cal.vacuums {
        for b in ["compression", "tension"] {
            let _ = write!(s, ",max_{b}_{:.0}kpa", v / 1e3);
        }
    }
    s.push_str(
        ",packing_loaded,dem_intercept_5pct_pa,dem_slope_5pct,jcp_intercept_5pct_pa,jcp_slope_5pct,message\n",
    );
    for e in done {
        let _ = write!(s, "{},{}", e.id, e.round);
        for v in &e.values {
            let _ = write!(s, ",{v:e}");
        }
        let _ = write!(
            s,
            ",{}",
            e.objective.map_or(String::new(), |o| format!("{o:e}"))
        );
        for v in &cal.vacuums {
            for b in [Branch::Compression, Branch::Tension] {
                let m = e
                    .curves
                    .iter()
                    .find(|c| c.branch == b && (c.vacuum_pa - v).abs() < 1e-6 * v);
                let _ = write!(
                    s,
                    ",{}",
                    m.map_or(String::new(), |c| format!("{:e}", c.max))
                );
            }
        }
        let _ = write!(
            s,
            ",{}",
            mean_packing(e).map_or(String::new(), |v| format!("{v:e}"))
        );
        match pressure_split(e) {
            Some(((a, b), (ja, jb))) => {
                let _ = write!(s, ",{a:e},{b:e},{ja:e},{jb:e}");
            }
            None => s.push_str(",,,,"),
        }
        let _ = writeln!(s, ",\"{}\"", e.message.replace('"', "'"));
    }
    w("points.csv", s)?;
    let best = best_of(done);
    w("calibrate.md", markdown(cal, done, best))?;
    if let Some(b) = best {
        let e = &done[b];
        let mut t = format!(
            "# The best point of jamdem calibrate {}\nid = {:?}\nobjective_rms = {:e}\n\n[parameters]\n",
            cal.file.display(),
            e.id,
            e.objective.unwrap()
        );
        for (p, v) in cal.parameters.iter().zip(&e.values) {
            let _ = writeln!(t, "{} = {v:e}  # {}", p.name, p.key);
        }
        t.push_str("\n# As --set options of jamdem run:\n# ");
        for (p, v) in cal.parameters.iter().zip(&e.values) {
            let _ = write!(t, "--set {}={v:e} ", p.key);
        }
        t.push('\n');
        w("best.toml", t)?;
        let mut c = String::from("vacuum_pa,branch,strain,dem_stress_pa,jcp_stress_pa\n");
        let r = cal.table.settings.rate_ref_per_s;
        for f in &e.folders {
            let curve = fit::read_run_folder(f)?;
            let k = *cal.table.model().branch(curve.branch);
            for (eps, sig) in curve.strain.iter().zip(&curve.stress_pa) {
                let m = k.sigma_pa(*eps, curve.rate_per_s, curve.vacuum_pa, r).ok();
                let _ = writeln!(
                    c,
                    "{},{},{eps:e},{sig:e},{}",
                    curve.vacuum_pa,
                    curve.branch.name(),
                    m.map_or(String::new(), |m| format!("{m:e}"))
                );
            }
        }
        w("best_curves.csv", c)?;
    }
    Ok(())
}

fn markdown(cal: &Calibration, done: &[Evaluated], best: Option<usize>) -> String {
    let mut s = format!(
        "# jamdem calibrate: {}\n\nTarget: JC-p with the constants of {} (ε̇₀ = {} /s, {} strain) at {} kPa, the DEM runs of `{}`{}. Objective: the root mean square over the curves of each curve's RMS of `(DEM − JC-p)/JC-p` at strains ≥ {}.\n\nSearch: {} round(s) of a {}-point Latin hypercube (seed {}){}; later rounds in a box around the best so far, {} of the range per side per round.\n\n",
        cal.name,
        cal.table_source,
        cal.table.settings.rate_ref_per_s,
        cal.table.settings.strain.name(),
        cal.vacuums.iter().map(|v| format!("{:.0}", v / 1e3)).collect::<Vec<_>>().join(", "),
        cal.compression_scene.display(),
        cal.tension_scene
            .as_ref()
            .map_or(" (compression only)".into(), |t| format!(" and `{}`", t.display())),
        cal.error_from,
        cal.search.rounds,
        cal.search.points,
        cal.search.seed,
        if cal.search.base { ", after the scenes as shipped (p00)" } else { "" },
        cal.search.shrink,
    );
    s.push_str("## Every point\n\n| point | round |");
    for p in &cal.parameters {
        let _ = write!(s, " {} |", p.name);
    }
    s.push_str(" packing when loaded | rms eq. 4 | σ(5 %) = a + b·p, DEM: a [kPa], b | JC-p: a [kPa], b |\n|---|---|");
    for _ in &cal.parameters {
        s.push_str("---|");
    }
    s.push_str("---|---|---|---|\n");
    for e in done {
        let _ = write!(s, "| {} | {} |", e.id, e.round);
        for v in &e.values {
            let _ = write!(s, " {} |", short(*v));
        }
        let _ = write!(
            s,
            " {} |",
            mean_packing(e).map_or("–".into(), |v| format!("{v:.3}"))
        );
        let cell = match e.objective {
            Some(o) => format!("{:.1} %", 100.0 * o),
            None => {
                // The runs that did not finish, by id; the finished curves' rms beside.
                let n = e.curves.len();
                let part = (n > 0).then(|| {
                    (e.curves.iter().map(|c| c.rms * c.rms).sum::<f64>() / n as f64).sqrt()
                });
                format!(
                    "no objective: {} did not finish (points.csv says why){}",
                    e.failed.join(", "),
                    part.map_or(String::new(), |v| format!(
                        "; {:.1} % over the {n} finished curves",
                        100.0 * v
                    ))
                )
            }
        };
        let _ = write!(s, " {cell} |");
        match pressure_split(e) {
            Some(((a, b), (ja, jb))) => {
                let _ = writeln!(s, " {:.1}, {b:.2} | {:.1}, {jb:.2} |", a / 1e3, ja / 1e3);
            }
            None => s.push_str(" – | – |\n"),
        }
    }
    s.push_str("\nThe last two columns split the compressive stress at 5 % over the vacuums into a part that does not scale with p (a) and one that does (b): a cohesionless packing's strength is proportional to its confinement, so the DEM's a is what the sleeve, gravity and inertia add.\n\n");
    if let Some(b) = best {
        let e = &done[b];
        let _ = writeln!(
            s,
            "## The best point: {} (rms {:.1} %)\n\n{}\n\n| vacuum [kPa] | branch | at 2 % | at 5 % | at the end (strain) | rms ≥ {} | max ≥ {} |\n|---|---|---|---|---|---|---|",
            e.id,
            100.0 * e.objective.unwrap(),
            show(cal, &e.values),
            cal.error_from,
            cal.error_from
        );
        for c in &e.curves {
            let _ = writeln!(
                s,
                "| {:.0} | {} | {} | {} | {} ({:.3}) | {:.1} % | {:.1} % |",
                c.vacuum_pa / 1e3,
                c.branch.name(),
                pct(c.at[0]),
                pct(c.at[1]),
                pct(c.end.1),
                c.end.0,
                100.0 * c.rms,
                100.0 * c.max
            );
        }
        s.push_str("\nThe least error a strength proportional to p can reach against the target, at each strain the best `σ = p·g(ε)` over these vacuums (no DEM involved):\n\n| branch | strains | rms per vacuum | rms |\n|---|---|---|---|\n");
        for (b, per, all, to) in floors(cal, e) {
            let per: Vec<String> = e
                .curves
                .iter()
                .filter(|c| c.branch == b)
                .zip(&per)
                .map(|(c, v)| format!("{:.0} kPa: {:.1} %", c.vacuum_pa / 1e3, 100.0 * v))
                .collect();
            let _ = writeln!(
                s,
                "| {} | {:.3}–{to:.3} | {} | {:.1} % |",
                b.name(),
                cal.error_from,
                per.join(", "),
                100.0 * all
            );
        }
        s.push_str("\n`calibrate.png`: the best point's DEM curves (solid) over JC-p (dotted), and σ(5 %) against p for every point; data in `best_curves.csv` and `points.csv`.\n");
    }
    s
}

fn summary_text(cal: &Calibration, done: &[Evaluated], best: Option<usize>) -> String {
    let mut s = format!(
        "calibration {}: {} points evaluated, reports in {}\n",
        cal.name,
        done.len(),
        cal.root.display()
    );
    if let Some(b) = best {
        let e = &done[b];
        let _ = writeln!(
            s,
            "best {}: rms eq. 4 = {:.1} % ({})",
            e.id,
            100.0 * e.objective.unwrap(),
            show(cal, &e.values)
        );
        for (b, _, all, _) in floors(cal, e) {
            let _ = writeln!(
                s,
                "  the least rms any strength proportional to p reaches in {b}: {:.1} %",
                100.0 * all
            );
        }
        for c in &e.curves {
            let _ = writeln!(
                s,
                "  {:>4.0} kPa {:11}: at 5 % {}, max beyond {} {:.1} %",
                c.vacuum_pa / 1e3,
                c.branch.name(),
                pct(c.at[1]),
                cal.error_from,
                100.0 * c.max
            );
        }
    }
    s
}

/// `calibrate.png`: the best point's curves over JC-p, and σ(5 %) against p.
const PLOT: &str = include_str!("calibrate_plot.py");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_latin_hypercube_has_one_point_per_stratum_in_every_dimension() {
        let n = 7;
        let pts = latin_hypercube(n, 3, 42);
        for d in 0..3 {
            let mut strata: Vec<usize> = pts.iter().map(|p| (p[d] * n as f64) as usize).collect();
            strata.sort_unstable();
            assert_eq!(strata, (0..n).collect::<Vec<_>>(), "dimension {d}");
        }
        assert_eq!(pts, latin_hypercube(n, 3, 42), "deterministic");
        assert_ne!(pts, latin_hypercube(n, 3, 43));
    }

    #[test]
    fn log_parameters_map_both_ways() {
        let p = Parameter {
            name: "e".into(),
            key: "membranes.0.young".into(),
            range: [1e7, 1e9],
            base: 1e7,
            log: true,
        };
        assert!((p.value(0.5) / 1e8 - 1.0).abs() < 1e-12);
        assert!((p.unit(1e8) - 0.5).abs() < 1e-12);
        assert!((p.unit(p.value(0.3)) - 0.3).abs() < 1e-12);
    }

    #[test]
    fn the_pressure_split_recovers_a_line() {
        let mk = |p: f64| CurveError {
            vacuum_pa: p,
            branch: Branch::Compression,
            at: [None; 2],
            end: (0.1, None),
            rms: 0.0,
            max: 0.0,
            dem_5: Some(4e3 + 2.5 * p),
            jcp_5: 1.5e5 + 1.4 * p,
            packing: None,
        };
        let ev = Evaluated {
            id: "p00".into(),
            round: 0,
            values: vec![],
            objective: None,
            curves: [3e4, 5e4, 9e4].map(mk).to_vec(),
            message: String::new(),
            failed: vec![],
            folders: vec![],
        };
        let ((a, b), (ja, jb)) = pressure_split(&ev).unwrap();
        assert!((a - 4e3).abs() < 1e-6 && (b - 2.5).abs() < 1e-12);
        assert!((ja - 1.5e5).abs() < 1e-6 && (jb - 1.4).abs() < 1e-12);
    }

    #[test]
    fn the_proportional_floor_is_zero_for_a_proportional_target_and_exact_for_a_flat_one() {
        // A target σ = 4 p ε^0.5 (α = β = Ψ = 0): some g(ε) matches it exactly.
        let prop = Constants::from_array([0.0, 0.0, 0.0, 4.0, 0.5, 0.0, 0.0, 0.0]);
        let (per, all) = proportional_floor(&prop, &[3e4, 9e4], 0.03, 0.1, 1.0, 1.0, 20).unwrap();
        assert!(all < 1e-12 && per.iter().all(|v| *v < 1e-12), "{per:?}");
        // A pressure-free target (σ = α): at p and 3p the best g leaves relative errors
        // 4/10 − 1 and 12/10 − 1 at every strain (x = p/α, g = Σx/Σx²).
        let flat = Constants::from_array([0.2, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
        let (per, all) = proportional_floor(&flat, &[3e4, 9e4], 0.03, 0.1, 1.0, 1.0, 20).unwrap();
        assert!(
            (per[0] - 0.6).abs() < 1e-12 && (per[1] - 0.2).abs() < 1e-12,
            "{per:?}"
        );
        assert!((all - (0.2f64).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn numbers_read_back_as_toml_floats() {
        for v in [0.3, 1.0e7, 0.57, 1e-7, 12345.678] {
            let t: toml::Value = toml::from_str(&format!("x = {}", num(v))).unwrap();
            assert_eq!(t["x"].as_float(), Some(v));
        }
    }
}
