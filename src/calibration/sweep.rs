//! `jamdem sweep`: the cross product of a sweep file's axes over a base scene, each run a
//! child `jamdem run` started from a sample prepared once per group of runs that share
//! their preparation, `N` at a time, recorded in `index.csv`; shards of it for several
//! machines, a Slurm job array that runs those shards, and the parameter table that
//! GrainLearning reads.
//!
//! The sweep file (TOML, unknown keys refused):
//!
//! ```toml
//! scene = "../scenes/vpp_compression.toml"  # base scene, relative to this file
//! prepare = "settle"                         # the stage whose state_settle.bin is the sample
//! out = "../runs/vacuum_sweep"               # output root (default runs/<name>)
//! [keys]                                     # optional: what the shortcuts set
//! vacuum = "stages.vacuum.membranes.sleeve.pressure"
//! [[axes]]
//! name = "vacuum"                            # a shortcut: vacuum, rate, seed, scene
//! values = [1.0e4, 5.0e4, 9.0e4]
//! [[axes]]
//! name = "friction"
//! key = "materials.0.friction"               # any key `jamdem run --set` takes
//! values = [0.3, 0.4]
//! ```
//!
//! Which runs share a sample is decided by [`Scene::differences`] over the stages up to
//! the prepare stage: a vacuum level or a loading direction leaves the sample as it is, a
//! seed or a friction makes another one.

use crate::scene::{Role, Scene};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::str::FromStr;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// A sweep error: which file and key, what is wrong and what is allowed.
#[derive(Debug, Clone)]
pub struct SweepError(pub String);

impl std::fmt::Display for SweepError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for SweepError {}

fn fail<T>(msg: impl Into<String>) -> Result<T, SweepError> {
    Err(SweepError(msg.into()))
}

/// The shortcut axis names and what each sets.
pub const SHORTCUTS: &[(&str, &str)] = &[
    ("vacuum", "the sleeve pressure [Pa] of the first stage after the prepare stage that sets one"),
    ("rate", "the strain rate [1/s] of the first load stage: its platen velocity becomes rate × sample length along the scene's direction"),
    ("seed", "the seed of the first random [[particles]] entry (else the scene's seed)"),
    ("scene", "another scene file (path relative to the sweep file), e.g. the tension variant of the same sample"),
];

/// The sweep file as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    name: Option<String>,
    scene: String,
    prepare: String,
    out: Option<String>,
    threads: Option<usize>,
    rate_length: Option<f64>,
    table: Option<String>,
    #[serde(default)]
    keys: Keys,
    #[serde(default)]
    axes: Vec<AxisSpec>,
}

/// `[keys]`: the scene keys the shortcuts set, where the scene's own are not wanted.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct Keys {
    vacuum: Option<String>,
    rate: Option<String>,
    seed: Option<String>,
}

/// One `[[axes]]` entry.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct AxisSpec {
    name: String,
    key: Option<String>,
    #[serde(default)]
    values: Vec<toml::Value>,
    scenes: Option<Vec<String>>,
    labels: Option<Vec<String>>,
}

/// What an axis sets.
#[derive(Clone, Debug, PartialEq)]
pub enum AxisKind {
    /// A scene key, set as `--set KEY=VALUE`.
    Key(String),
    /// The vacuum shortcut (a key resolved per scene unless `[keys] vacuum` names it).
    Vacuum,
    /// The strain-rate shortcut.
    Rate,
    /// The seed shortcut.
    Seed,
    /// Another scene file per value.
    Scene,
}

/// One axis: its name (the column of `index.csv`), what it sets, its values and labels.
#[derive(Clone, Debug)]
pub struct Axis {
    /// Name, as in the sweep file.
    pub name: String,
    /// What it sets.
    pub kind: AxisKind,
    /// Its values as written.
    pub values: Vec<toml::Value>,
    /// One label per value (folder names): given, or made from the value.
    pub labels: Vec<String>,
}

/// One run of the sweep.
#[derive(Clone, Debug)]
pub struct PlannedRun {
    /// Stable id (`r000`, …): its place in the cross product, first axis slowest.
    pub id: String,
    /// Index of the value of each axis.
    pub values: Vec<usize>,
    /// The scene file it runs.
    pub scene: PathBuf,
    /// Its `--set` overrides, in axis order.
    pub overrides: Vec<String>,
    /// Folder under the output root (`runs/<id>_<axis>-<label>…`).
    pub folder: String,
    /// Index of its preparation group.
    pub group: usize,
}

/// The runs that share one prepared sample, and the preparation run that makes it.
#[derive(Clone, Debug)]
pub struct Group {
    /// Indices of its runs, ascending.
    pub runs: Vec<usize>,
    /// The scene of the preparation (its first run's).
    pub scene: PathBuf,
    /// The preparation's overrides: the first run's, then the stages cut after the
    /// prepare stage.
    pub overrides: Vec<String>,
}

/// A sweep resolved: every run's scene loaded and checked, the groups formed.
#[derive(Clone, Debug)]
pub struct Sweep {
    /// The sweep file.
    pub file: PathBuf,
    /// Name (`name` or the file stem).
    pub name: String,
    /// Output root.
    pub root: PathBuf,
    /// The prepare stage's name.
    pub prepare: String,
    /// Its index in the scenes' stage lists.
    pub prepare_stage: usize,
    /// Threads per run (`threads`, default 1).
    pub threads: usize,
    /// The axes, in file order.
    pub axes: Vec<Axis>,
    /// Every run, in id order.
    pub runs: Vec<PlannedRun>,
    /// The preparation groups, in order of their first run.
    pub groups: Vec<Group>,
}

/// `--shard I/N`: the I-th (0-based) of N parts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// Which part, `0..count`.
    pub index: usize,
    /// How many parts.
    pub count: usize,
}

impl FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Shard, String> {
        let bad = || {
            format!("`{s}`: a shard is I/N with whole numbers, 0 ≤ I < N (0-based: 0/2 and 1/2 are the two halves)")
        };
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (
            i.trim().parse::<usize>().map_err(|_| bad())?,
            n.trim().parse::<usize>().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// What `jamdem sweep` was asked to do.
#[derive(Clone, Debug, Default)]
pub struct SweepOptions {
    /// The sweep file.
    pub file: PathBuf,
    /// Output root instead of the file's `out`.
    pub out: Option<PathBuf>,
    /// Runs at a time (default [`default_jobs`]).
    pub jobs: Option<usize>,
    /// Run only this part.
    pub shard: Option<Shard>,
    /// Write the Slurm scripts for this many array tasks instead of running.
    pub slurm: Option<usize>,
    /// Merge the shard indexes into `index.csv` instead of running.
    pub collect: bool,
    /// Print the runs and their preparations instead of running (nothing is written).
    pub plan_only: bool,
    /// A GrainLearning parameter table whose rows are the runs (instead of the file's
    /// `table`, or of the cross product).
    pub table: Option<PathBuf>,
    /// The jamdem binary the runs use (default: this process's executable).
    pub exe: Option<PathBuf>,
}

/// What a sweep did.
#[derive(Clone, Debug, Default)]
pub struct SweepReport {
    /// The index written.
    pub index: PathBuf,
    /// Runs in the index.
    pub runs: usize,
    /// Finished in an earlier call and skipped.
    pub skipped: usize,
    /// Finished now.
    pub done: usize,
    /// Failed now.
    pub failed: usize,
    /// Preparations run now.
    pub prepared: usize,
    /// Runs still pending (collect: not in any shard's index as done or failed).
    pub pending: usize,
    /// Lines to print (the Slurm scripts and how to submit them, collect notes).
    pub notes: Vec<String>,
}

/// Runs at a time by default: the cores this process may use divided by the threads of
/// one run. Runs are independent, so one single-threaded run per core gives the most
/// runs per hour; more runs than cores would make their spinning thread teams wait for
/// each other.
pub fn default_jobs(threads: usize) -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    (cores / threads.max(1)).max(1)
}

// ----------------------------------------------------------------------------------
// Planning

/// Read the sweep file, resolve every run's scene and check it, form the groups. With a
/// `table` (here or the file's key), the runs are its rows instead of the cross product.
pub fn plan(file: &Path, out: Option<&Path>, table: Option<&Path>) -> Result<Sweep, SweepError> {
    let f = file.display();
    let text = fs::read_to_string(file)
        .map_err(|e| SweepError(format!("{f}: cannot read the sweep file: {e}")))?;
    let de = toml::Deserializer::new(&text);
    let spec: SweepFile = serde_path_to_error::deserialize(de).map_err(|e| {
        let key = e.path().to_string().replace('[', ".").replace(']', "");
        let msg = e.inner().message().trim().to_string();
        if key == "." || key.is_empty() {
            SweepError(format!("{f}: {msg} (a sweep file has scene, prepare, out, name, threads, rate_length, table, [keys] and [[axes]])"))
        } else {
            SweepError(format!("{f}: key `{key}`: {msg}"))
        }
    })?;
    let dir = file.parent().unwrap_or(Path::new("."));
    let rel = |p: &str| join(dir, p);
    let name = spec.name.clone().unwrap_or_else(|| {
        file.file_stem()
            .map_or("sweep".into(), |s| s.to_string_lossy().into_owned())
    });
    if name.is_empty()
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c))
    {
        return fail(format!(
            "{f}: key `name` = \"{name}\": letters, digits, `_`, `-` and `.` only (it names files)"
        ));
    }
    let threads = spec.threads.unwrap_or(1);
    if threads == 0 {
        return fail(format!("{f}: key `threads` = 0: at least 1 thread per run"));
    }
    if let Some(l) = spec.rate_length {
        if !(l.is_finite() && l > 0.0) {
            return fail(format!(
                "{f}: key `rate_length` = {l}: a sample length > 0 [m]"
            ));
        }
    }
    let root = match out {
        Some(o) => o.to_path_buf(),
        None => spec
            .out
            .as_deref()
            .map_or_else(|| PathBuf::from("runs").join(&name), rel),
    };
    let table = table
        .map(Path::to_path_buf)
        .or_else(|| spec.table.as_deref().map(rel));
    if let Some(t) = &table {
        return finish_plan(
            file,
            dir,
            &spec,
            name,
            root,
            threads,
            table_axes(file, &spec, t)?,
        );
    }
    if spec.axes.is_empty() {
        return fail(format!("{f}: key `axes`: no axis; give at least one [[axes]] entry (name, values, and key unless the name is a shortcut: {})", shortcut_names()));
    }
    let mut axes = Vec::new();
    for (i, a) in spec.axes.iter().enumerate() {
        if axes.iter().any(|b: &Axis| b.name == a.name) {
            return fail(format!("{f}: key `axes.{i}.name` = \"{}\": two axes of one name; each axis names a column of index.csv", a.name));
        }
        axes.push(check_axis(&f.to_string(), i, a)?);
    }
    // The cross product, first axis slowest.
    let total: usize = axes.iter().map(|a| a.values.len()).product();
    let combos = (0..total)
        .map(|n| {
            let mut values = vec![0; axes.len()];
            let mut rest = n;
            for (k, a) in axes.iter().enumerate().rev() {
                values[k] = rest % a.values.len();
                rest /= a.values.len();
            }
            (values, None)
        })
        .collect();
    finish_plan(file, dir, &spec, name, root, threads, (axes, combos))
}

/// One `[[axes]]` entry (the `i`-th of sweep file `f`) checked and resolved: its name, its
/// kind (a shortcut, a scene key or scene files), its values of that kind and their
/// distinct folder labels.
fn check_axis(f: &str, i: usize, a: &AxisSpec) -> Result<Axis, SweepError> {
    if a.name.is_empty()
        || !a
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c))
    {
        return fail(format!(
            "{f}: key `axes.{i}.name` = \"{}\": letters, digits, `_`, `-` and `.` only",
            a.name
        ));
    }
    let mut a = a.clone();
    let scenes = a.scenes.take();
    if let Some(sc) = &scenes {
        if !a.values.is_empty() || a.key.is_some() {
            return fail(format!("{f}: key `axes.{i}.scenes`: axis `{}` gives scene files, so it takes no `values` or `key`", a.name));
        }
        a.values = sc.iter().map(|p| toml::Value::String(p.clone())).collect();
    }
    if a.values.is_empty() {
        return fail(format!(
            "{f}: key `axes.{i}.{}`: axis `{}` has no value; give at least one",
            if scenes.is_some() { "scenes" } else { "values" },
            a.name
        ));
    }
    let kind = match (&a.key, a.name.as_str()) {
        _ if scenes.is_some() => AxisKind::Scene,
        (Some(k), _) => {
            if k.is_empty() || k.split('.').any(str::is_empty) {
                return fail(format!("{f}: key `axes.{i}.key` = \"{k}\": a dotted scene key such as materials.0.friction"));
            }
            AxisKind::Key(k.clone())
        }
        (None, "vacuum") => AxisKind::Vacuum,
        (None, "rate") => AxisKind::Rate,
        (None, "seed") => AxisKind::Seed,
        (None, "scene") => AxisKind::Scene,
        (None, other) => {
            return fail(format!("{f}: key `axes.{i}`: axis `{other}` has no `key` and is no shortcut; give key = \"a.scene.key\", scenes = [\"scene files\"], or name it one of {}", shortcut_names()))
        }
    };
    for (j, v) in a.values.iter().enumerate() {
        let ok = match kind {
            AxisKind::Scene => v.is_str(),
            AxisKind::Vacuum | AxisKind::Rate => v
                .as_float()
                .or(v.as_integer().map(|x| x as f64))
                .is_some_and(f64::is_finite),
            AxisKind::Seed => v.as_integer().is_some_and(|x| x >= 0),
            AxisKind::Key(_) => true,
        };
        if !ok {
            let want = match kind {
                AxisKind::Scene => "a scene file path (a string)",
                AxisKind::Vacuum => "a pressure in Pa (a number)",
                AxisKind::Rate => "a strain rate in 1/s (a number)",
                _ => "a whole number ≥ 0",
            };
            return fail(format!(
                "{f}: key `axes.{i}.values.{j}` = {v}: axis `{}` takes {want}",
                a.name
            ));
        }
    }
    let labels = match &a.labels {
        Some(l) if l.len() != a.values.len() => {
            return fail(format!(
                "{f}: key `axes.{i}.labels`: {} labels for {} values; give one per value",
                l.len(),
                a.values.len()
            ))
        }
        Some(l) => l.iter().map(|s| sanitize(s)).collect(),
        None => a.values.iter().map(|v| label(&kind, v)).collect::<Vec<_>>(),
    };
    let mut seen = labels.clone();
    seen.sort();
    seen.dedup();
    if seen.len() != labels.len() {
        return fail(format!("{f}: key `axes.{i}`: two values of axis `{}` give the same folder label ({labels:?}); give distinct `labels`", a.name));
    }
    Ok(Axis {
        name: a.name.clone(),
        kind,
        values: a.values.clone(),
        labels,
    })
}

/// The runs: for each combination (value indices, and a folder tag in table mode) its
/// scene resolved and checked; then the groups.
#[allow(clippy::too_many_arguments)]
fn finish_plan(
    file: &Path,
    dir: &Path,
    spec: &SweepFile,
    name: String,
    root: PathBuf,
    threads: usize,
    (axes, combos): (Vec<Axis>, Vec<Combo>),
) -> Result<Sweep, SweepError> {
    let f = file.display();
    let base = join(dir, &spec.scene);
    let ctx = Ctx {
        file,
        dir,
        spec,
        base: &base,
    };
    let total = combos.len();
    let width = total.saturating_sub(1).to_string().len().max(3);
    let mut runs = Vec::with_capacity(total);
    let mut scenes: Vec<Scene> = Vec::with_capacity(total);
    let mut cache: BTreeMap<PathBuf, Scene> = BTreeMap::new();
    let mut prepare_index = None;
    for (n, (values, tag)) in combos.iter().enumerate() {
        let id = format!("r{n:0width$}");
        let (run, scene, k) = resolve_run(&ctx, &axes, values, &id, tag.as_deref(), &mut cache)?;
        match prepare_index {
            None => prepare_index = Some(k),
            Some(p) if p != k => {
                return fail(format!("{f}: key `prepare` = \"{}\": the stage is number {p} in one scene and {k} in another ({}): the scenes of one sweep prepare their sample by the same stages", spec.prepare, run.scene.display()))
            }
            _ => {}
        }
        runs.push(run);
        scenes.push(scene);
    }
    let Some(k) = prepare_index else {
        return fail(format!("{f}: no run: the table has no row"));
    };
    // Groups: runs whose scenes agree in everything that shapes the state up to the
    // prepare stage share a sample.
    let mut groups: Vec<Group> = Vec::new();
    let mut reps: Vec<usize> = Vec::new();
    for r in 0..runs.len() {
        let g = reps
            .iter()
            .position(|&p| scenes[p].differences(&scenes[r], Some(k + 1)).is_empty());
        let g = match g {
            Some(g) => g,
            None => {
                reps.push(r);
                let mut overrides = runs[r].overrides.clone();
                overrides.push(cut_stages(&scenes[r], k + 1, &runs[r].scene)?);
                groups.push(Group {
                    runs: Vec::new(),
                    scene: runs[r].scene.clone(),
                    overrides,
                });
                groups.len() - 1
            }
        };
        groups[g].runs.push(r);
        runs[r].group = g;
    }
    Ok(Sweep {
        file: file.to_path_buf(),
        name,
        root,
        prepare: spec.prepare.clone(),
        prepare_stage: k,
        threads,
        axes,
        runs,
        groups,
    })
}

/// One run's value index per axis, and its folder tag (table mode).
type Combo = (Vec<usize>, Option<String>);

/// Table mode: the axes are the parameter columns of a GrainLearning table (each an
/// `[[axes]]` entry of that name without values, a shortcut, or a scene key), each row
/// one run.
fn table_axes(
    file: &Path,
    spec: &SweepFile,
    path: &Path,
) -> Result<(Vec<Axis>, Vec<Combo>), SweepError> {
    let (f, t) = (file.display(), path.display());
    let text = fs::read_to_string(path)
        .map_err(|e| SweepError(format!("{f}: key `table`: cannot read {t}: {e}")))?;
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let head: Vec<&str> = lines
        .next()
        .map(|h| {
            h.trim_start_matches(['!', '#'])
                .split_whitespace()
                .collect()
        })
        .unwrap_or_default();
    if head.len() < 4 || head[..3] != ["OMP_NUM_THREADS", "description", "key"] {
        return fail(format!("{t}: the first line must be `!OMP_NUM_THREADS description key NAME…` (GrainLearning's parameter table), one name per parameter"));
    }
    let names = &head[3..];
    let mut columns: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    let mut tags = Vec::new();
    for (n, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split_whitespace().collect();
        if cells.len() != 3 + names.len() {
            return fail(format!("{t}: row {n} has {} fields; the header gives {} (threads, description, key and {} parameters)", cells.len(), 3 + names.len(), names.len()));
        }
        for (c, x) in cells[3..].iter().enumerate() {
            let v: f64 = x
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| {
                    SweepError(format!(
                        "{t}: row {n}, parameter `{}` = {x}: a finite number",
                        names[c]
                    ))
                })?;
            columns[c].push(v);
        }
        tags.push(sanitize(cells[1]));
    }
    for (i, a) in spec.axes.iter().enumerate() {
        if !names.contains(&a.name.as_str()) {
            return fail(format!(
                "{f}: key `axes.{i}`: axis `{}` is no column of the table {t} (columns: {})",
                a.name,
                names.join(", ")
            ));
        }
        if !a.values.is_empty() || a.labels.is_some() || a.scenes.is_some() {
            return fail(format!("{f}: key `axes.{i}.values`: with a table the values of axis `{}` come from its column (numbers); leave values, scenes and labels out", a.name));
        }
    }
    let mut axes = Vec::new();
    for (name, col) in names.iter().zip(&columns) {
        let declared = spec.axes.iter().find(|a| a.name == *name);
        let kind = match (declared.and_then(|a| a.key.clone()), *name) {
            (Some(k), _) => AxisKind::Key(k),
            (None, "vacuum") => AxisKind::Vacuum,
            (None, "rate") => AxisKind::Rate,
            (None, "seed") => AxisKind::Seed,
            (None, "scene") => return fail(format!("{t}: column `scene`: a table holds numbers; cross scene files in a sweep without a table")),
            (None, key) => AxisKind::Key(key.to_string()),
        };
        let values: Vec<toml::Value> = col
            .iter()
            .map(|&v| match kind {
                AxisKind::Seed if v.fract() == 0.0 && v >= 0.0 => toml::Value::Integer(v as i64),
                _ => toml::Value::Float(v),
            })
            .collect();
        if kind == AxisKind::Seed && values.iter().any(|v| !v.is_integer()) {
            return fail(format!("{t}: column `seed`: whole numbers ≥ 0"));
        }
        let labels = values.iter().map(|v| label(&kind, v)).collect();
        axes.push(Axis {
            name: name.to_string(),
            kind,
            values,
            labels,
        });
    }
    let combos = tags
        .into_iter()
        .enumerate()
        .map(|(j, tag)| (vec![j; axes.len()], Some(tag)))
        .collect();
    Ok((axes, combos))
}

/// What resolving a run needs from the sweep file.
struct Ctx<'a> {
    file: &'a Path,
    dir: &'a Path,
    spec: &'a SweepFile,
    base: &'a Path,
}

/// `p` relative to `dir` (unless absolute), with `a/../` folded away where `a` is a
/// plain folder name (so that `calibration/../scenes/x.toml` reads `scenes/x.toml`).
fn join(dir: &Path, p: &str) -> PathBuf {
    use std::path::Component;
    let full = if Path::new(p).is_absolute() {
        PathBuf::from(p)
    } else {
        dir.join(p)
    };
    let mut out: Vec<Component> = Vec::new();
    for c in full.components() {
        match (c, out.last()) {
            (Component::CurDir, _) if !out.is_empty() => {}
            (Component::ParentDir, Some(Component::Normal(_))) => {
                out.pop();
            }
            (c, _) => out.push(c),
        }
    }
    if out.is_empty() {
        PathBuf::from(".")
    } else {
        out.iter().collect()
    }
}

fn shortcut_names() -> String {
    SHORTCUTS
        .iter()
        .map(|(n, _)| *n)
        .collect::<Vec<_>>()
        .join(", ")
}

/// One run: its scene file, overrides, folder; its scene loaded; the prepare stage's index.
fn resolve_run(
    ctx: &Ctx,
    axes: &[Axis],
    values: &[usize],
    id: &str,
    tag: Option<&str>,
    cache: &mut BTreeMap<PathBuf, Scene>,
) -> Result<(PlannedRun, Scene, usize), SweepError> {
    let f = ctx.file.display();
    let mut scene_path = ctx.base.to_path_buf();
    for (a, &v) in axes.iter().zip(values) {
        if a.kind == AxisKind::Scene {
            scene_path = join(ctx.dir, a.values[v].as_str().expect("checked"));
        }
    }
    if !cache.contains_key(&scene_path) {
        let s = Scene::load(&scene_path, &[])
            .map_err(|e| SweepError(format!("{f}: the scene of run {id} does not load: {e}")))?;
        cache.insert(scene_path.clone(), s);
    }
    let plain = &cache[&scene_path];
    let mut overrides = Vec::new();
    let mut keys = Vec::new();
    for (i, (a, &v)) in axes.iter().zip(values).enumerate() {
        let value = &a.values[v];
        let (key, val) = match &a.kind {
            AxisKind::Scene => continue,
            AxisKind::Key(k) => (k.clone(), value.clone()),
            AxisKind::Vacuum => (vacuum_key(ctx, plain)?, value.clone()),
            AxisKind::Seed => (seed_key(ctx, plain), value.clone()),
            AxisKind::Rate => {
                let rate = value
                    .as_float()
                    .or(value.as_integer().map(|x| x as f64))
                    .expect("checked");
                rate_override(ctx, plain, rate)?
            }
        };
        overrides.push(format!("{key}={val}"));
        keys.push((i, key));
    }
    let scene = Scene::load(&scene_path, &overrides).map_err(|e| {
        // Name the axis whose key the error is about, where one is.
        let axis = keys
            .iter()
            .find(|(_, k)| {
                !e.key.is_empty() && (e.key.starts_with(k.as_str()) || k.starts_with(&e.key))
            })
            .map(|(i, k)| format!("axis `{}` (key `{k}`)", axes[*i].name));
        SweepError(match axis {
            Some(a) => format!("{f}: {a} of run {id}: {e}"),
            None => format!("{f}: run {id} ({}): {e}", overrides.join(" ")),
        })
    })?;
    // Every key must name a key of the scene as read (not one serde passed over).
    let tree = toml::Value::try_from(&scene.file).unwrap_or(toml::Value::Table(Default::default()));
    for (i, key) in &keys {
        if let Err(parent) = lookup(&tree, key) {
            return fail(format!(
                "{f}: axis `{}`: key `{key}` names no scene key of {}; the keys at `{}` are: {}",
                axes[*i].name,
                scene_path.display(),
                if parent.0.is_empty() {
                    "the top"
                } else {
                    &parent.0
                },
                parent.1
            ));
        }
    }
    let stages = &scene.file.stages;
    let names: Vec<&str> = stages
        .iter()
        .filter(|s| s.save_state)
        .map(|s| s.name.as_str())
        .collect();
    let k = match stages.iter().position(|s| s.name == ctx.spec.prepare) {
        Some(k) if stages[k].save_state => k,
        Some(_) => {
            return fail(format!("{f}: key `prepare` = \"{}\": stage `{}` of {} has no `save_state = true`, so it saves no sample; stages that save one: {names:?}", ctx.spec.prepare, ctx.spec.prepare, scene_path.display()))
        }
        None => {
            return fail(format!("{f}: key `prepare` = \"{}\": {} has no stage of that name; stages that save a sample (save_state = true): {names:?}", ctx.spec.prepare, scene_path.display()))
        }
    };
    if k + 1 == stages.len() {
        return fail(format!("{f}: key `prepare` = \"{}\": it is the last stage of {}, so no run would be left to start from the sample", ctx.spec.prepare, scene_path.display()));
    }
    let mut folder = id.to_string();
    match tag {
        Some(t) => {
            let _ = write!(folder, "_{t}");
        }
        None => {
            for (a, &v) in axes.iter().zip(values) {
                let _ = write!(folder, "_{}-{}", sanitize(&a.name), a.labels[v]);
            }
        }
    }
    let run = PlannedRun {
        id: id.to_string(),
        values: values.to_vec(),
        scene: scene_path,
        overrides,
        folder: format!("runs/{folder}"),
        group: 0,
    };
    Ok((run, scene, k))
}

/// The vacuum key: `[keys] vacuum`, else the first stage after the prepare stage that
/// sets a sleeve pressure.
fn vacuum_key(ctx: &Ctx, s: &Scene) -> Result<String, SweepError> {
    if let Some(k) = &ctx.spec.keys.vacuum {
        return Ok(k.clone());
    }
    let stages = &s.file.stages;
    let after = stages
        .iter()
        .position(|st| st.name == ctx.spec.prepare)
        .map_or(0, |k| k + 1);
    for st in &stages[after.min(stages.len())..] {
        if let Some((m, _)) = st
            .membranes
            .iter()
            .find(|(_, m)| m.pressure.is_some_and(|p| p > 0.0))
        {
            return Ok(format!("stages.{}.membranes.{m}.pressure", st.name));
        }
    }
    fail(format!("{}: axis `vacuum`: no stage of {} after `{}` sets a membrane pressure; name the key in [keys] vacuum = \"stages.NAME.membranes.NAME.pressure\"", ctx.file.display(), s.path.display(), ctx.spec.prepare))
}

/// The seed key: `[keys] seed`, else the first random particle entry's seed, else the
/// scene's.
fn seed_key(ctx: &Ctx, s: &Scene) -> String {
    if let Some(k) = &ctx.spec.keys.seed {
        return k.clone();
    }
    let tree = toml::Value::try_from(&s.file).unwrap_or(toml::Value::Table(Default::default()));
    let random = tree
        .get("particles")
        .and_then(|p| p.as_array())
        .and_then(|a| {
            a.iter().position(|p| {
                p.get("kind")
                    .and_then(|k| k.as_str())
                    .is_some_and(|k| k.starts_with("random"))
            })
        });
    match random {
        Some(i) => format!("particles.{i}.seed"),
        None => "seed".into(),
    }
}

/// The rate override: the first load stage's (or `[keys] rate`'s) platen velocity, its
/// direction kept and its speed `rate × length`.
fn rate_override(ctx: &Ctx, s: &Scene, rate: f64) -> Result<(String, toml::Value), SweepError> {
    let f = ctx.file.display();
    let key = match &ctx.spec.keys.rate {
        Some(k) => k.clone(),
        None => {
            let plan = s.stage_plan();
            let load = plan
                .stages
                .iter()
                .position(|st| st.role == Role::Load)
                .ok_or_else(|| SweepError(format!("{f}: axis `rate`: {} has no load stage; name the platen velocity in [keys] rate = \"stages.NAME.walls.NAME.velocity\"", s.path.display())))?;
            let st = &s.file.stages[load];
            let moving: Vec<&String> = st
                .walls
                .iter()
                .filter(|(_, m)| m.velocity.is_some())
                .map(|(n, _)| n)
                .collect();
            if moving.len() != 1 {
                return fail(format!("{f}: axis `rate`: load stage `{}` of {} moves {} walls at a velocity ({moving:?}); name the platen in [keys] rate = \"stages.{}.walls.NAME.velocity\"", st.name, s.path.display(), moving.len(), st.name));
            }
            format!("stages.{}.walls.{}.velocity", st.name, moving[0])
        }
    };
    let tree = toml::Value::try_from(&s.file).unwrap_or(toml::Value::Table(Default::default()));
    let v: Vec<f64> = lookup(&tree, &key)
        .ok()
        .and_then(|v| v.as_array().cloned())
        .map(|a| a.iter().filter_map(|x| x.as_float()).collect())
        .unwrap_or_default();
    let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if v.len() != 3 || norm == 0.0 {
        return fail(format!("{f}: axis `rate`: key `{key}` of {} is no non-zero velocity [x, y, z]; the rate keeps its direction and sets its speed", s.path.display()));
    }
    let length = match ctx.spec.rate_length {
        Some(l) => l,
        None => s.file.membranes.first().map(|m| m.length).ok_or_else(|| {
            SweepError(format!("{f}: axis `rate`: {} has no membrane to take the sample length from; give rate_length = L [m]", s.path.display()))
        })?,
    };
    let speed = rate * length;
    let vel = toml::Value::Array(
        v.iter()
            .map(|x| toml::Value::Float(x / norm * speed))
            .collect(),
    );
    Ok((key, vel))
}

/// `stages=[…]`: the scene's stages (after its overrides) up to `keep`, as one override,
/// so that the preparation run stops with the prepare stage.
fn cut_stages(s: &Scene, keep: usize, path: &Path) -> Result<String, SweepError> {
    let tree: toml::Table =
        toml::from_str(&s.resolved).map_err(|e| SweepError(format!("{}: {e}", path.display())))?;
    let mut stages = tree
        .get("stages")
        .and_then(|v| v.as_array())
        .cloned()
        .unwrap_or_default();
    stages.truncate(keep);
    Ok(format!("stages={}", toml::Value::Array(stages)))
}

/// The value at a dotted key (array items by index or `name`), or the deepest key found
/// and the keys there.
fn lookup<'a>(tree: &'a toml::Value, key: &str) -> Result<&'a toml::Value, (String, String)> {
    let mut node = tree;
    let mut here = String::new();
    for part in key.split('.') {
        let next = match node {
            toml::Value::Table(t) => t.get(part),
            toml::Value::Array(a) => match part.parse::<usize>() {
                Ok(i) => a.get(i),
                Err(_) => a
                    .iter()
                    .find(|v| v.get("name").and_then(|n| n.as_str()) == Some(part)),
            },
            _ => None,
        };
        match next {
            Some(n) => node = n,
            None => {
                let keys = match node {
                    toml::Value::Table(t) => t.keys().cloned().collect::<Vec<_>>().join(", "),
                    toml::Value::Array(a) => format!("0..{} or an item's name", a.len()),
                    _ => "none (a value, not a table)".into(),
                };
                return Err((here, keys));
            }
        }
        if !here.is_empty() {
            here.push('.');
        }
        here.push_str(part);
    }
    Ok(node)
}

/// A folder label made from a value.
fn label(kind: &AxisKind, v: &toml::Value) -> String {
    let num = |x: f64| {
        if x != 0.0 && (x.abs() >= 1e5 || x.abs() < 1e-3) {
            format!("{x:e}")
        } else {
            format!("{x}")
        }
    };
    let s = match v {
        toml::Value::String(s) if *kind == AxisKind::Scene => Path::new(s)
            .file_stem()
            .map_or(s.clone(), |x| x.to_string_lossy().into_owned()),
        toml::Value::String(s) => s.clone(),
        toml::Value::Float(x) => num(*x),
        toml::Value::Integer(i) => i.to_string(),
        toml::Value::Array(a) => a
            .iter()
            .map(|x| label(kind, x))
            .collect::<Vec<_>>()
            .join("_"),
        other => other.to_string(),
    };
    sanitize(&s)
}

/// Letters, digits and `.+-` kept; anything else becomes `-`.
fn sanitize(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || ".+-".contains(c) {
                c
            } else {
                '-'
            }
        })
        .collect()
}

/// A value as `index.csv` shows it: a string as written, else its TOML form.
fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

// ----------------------------------------------------------------------------------
// Shards

/// The runs of shard `shard` (indices into `sweep.runs`, ascending): the runs ordered by
/// preparation group, then id, cut into `count` contiguous parts of near-equal size, so
/// that a group is split between at most as many shards as its size requires.
pub fn shard_runs(sweep: &Sweep, shard: Shard) -> Vec<usize> {
    let order: Vec<usize> = sweep
        .groups
        .iter()
        .flat_map(|g| g.runs.iter().copied())
        .collect();
    let n = order.len();
    let (a, b) = (
        shard.index * n / shard.count,
        (shard.index + 1) * n / shard.count,
    );
    let mut part = order[a..b].to_vec();
    part.sort_unstable();
    part
}

/// The index file of a shard (or the whole sweep).
pub fn index_name(shard: Option<Shard>) -> String {
    match shard {
        None => "index.csv".into(),
        Some(s) => format!("index.shard-{}-of-{}.csv", s.index, s.count),
    }
}

// ----------------------------------------------------------------------------------
// The index

/// A run's status in the index.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// Finished.
    Done,
    /// Failed (unstable, crashed, refused); retried by the next call.
    Failed,
    /// Not run yet (or interrupted).
    Pending,
}

impl Status {
    /// As written in `index.csv`.
    pub fn name(self) -> &'static str {
        match self {
            Status::Done => "done",
            Status::Failed => "failed",
            Status::Pending => "pending",
        }
    }
}

/// One row of `index.csv`.
#[derive(Clone, Debug)]
pub struct Row {
    /// Index into `sweep.runs`.
    pub run: usize,
    /// Status.
    pub status: Status,
    /// Wall time of the run \[s\] (0 while pending).
    pub wall_s: f64,
    /// The failure's message (empty otherwise).
    pub message: String,
}

/// One CSV field, quoted where needed.
pub(crate) fn csv_field(s: &str) -> String {
    let s = s.replace(['\n', '\r'], " | ");
    if s.contains([',', '"']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s
    }
}

/// Split one CSV line (quoted fields with doubled quotes).
pub(crate) fn csv_split(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            ('"', true) => quoted = false,
            ('"', false) if cur.is_empty() => quoted = true,
            (',', false) => out.push(std::mem::take(&mut cur)),
            (c, _) => cur.push(c),
        }
    }
    out.push(cur);
    out
}

/// The header of `index.csv`.
fn header(sweep: &Sweep) -> Vec<String> {
    let mut h = vec!["id".to_string()];
    h.extend(sweep.axes.iter().map(|a| a.name.clone()));
    h.extend(["status", "wall_s", "folder", "sample", "message"].map(String::from));
    h
}

/// The preparation folder of a group (suffixed by the shard where the group is split
/// between shards, so that two machines never write one folder).
pub fn prep_folder(sweep: &Sweep, group: usize, shard: Option<Shard>) -> String {
    let base = format!("prep/p{group:02}");
    match shard {
        Some(s) => {
            let mine = shard_runs(sweep, s);
            if sweep.groups[group]
                .runs
                .iter()
                .all(|r| mine.binary_search(r).is_ok())
            {
                base
            } else {
                format!("{base}-shard-{}-of-{}", s.index, s.count)
            }
        }
        None => base,
    }
}

/// The text of an index.
fn index_text(sweep: &Sweep, rows: &[Row], shard: Option<Shard>) -> String {
    let mut s = header(sweep).join(",");
    s.push('\n');
    for r in rows {
        let run = &sweep.runs[r.run];
        let mut f = vec![run.id.clone()];
        for (a, &v) in sweep.axes.iter().zip(&run.values) {
            f.push(value_text(&a.values[v]));
        }
        f.push(r.status.name().into());
        f.push(format!("{:.3}", r.wall_s));
        f.push(run.folder.clone());
        f.push(prep_folder(sweep, run.group, shard));
        f.push(r.message.clone());
        s.push_str(&f.iter().map(|x| csv_field(x)).collect::<Vec<_>>().join(","));
        s.push('\n');
    }
    s
}

/// Write a file by a temporary file and a rename: a reader (or a killed sweep) never sees
/// half of it.
fn write_atomic(path: &Path, text: &str) -> Result<(), SweepError> {
    let tmp = path.with_extension("csv.tmp");
    let io = |e: std::io::Error, p: &Path| SweepError(format!("cannot write {}: {e}", p.display()));
    {
        let mut f = fs::File::create(&tmp).map_err(|e| io(e, &tmp))?;
        f.write_all(text.as_bytes()).map_err(|e| io(e, &tmp))?;
        f.sync_all().map_err(|e| io(e, &tmp))?;
    }
    fs::rename(&tmp, path).map_err(|e| io(e, path))
}

/// Each run's status and failure message as the sweep's `index.csv` records them, in run
/// order (pending where the index has no row for it).
pub fn run_statuses(sw: &Sweep) -> Vec<(Status, String)> {
    let rows = read_index(&sw.root.join(index_name(None)));
    sw.runs
        .iter()
        .map(|r| match rows.get(&r.id) {
            Some((_, s, _, m)) => (*s, m.clone()),
            None => (Status::Pending, String::new()),
        })
        .collect()
}

/// The rows of an earlier index, by run id: (folder, status, wall time, message).
fn read_index(path: &Path) -> IndexRows {
    let mut out = BTreeMap::new();
    let Ok(text) = fs::read_to_string(path) else {
        return out;
    };
    let mut lines = text.lines();
    let Some(head) = lines.next() else { return out };
    let head = csv_split(head);
    let col = |n: &str| head.iter().position(|h| h == n);
    let (Some(id), Some(st), Some(wall), Some(folder), Some(msg)) = (
        col("id"),
        col("status"),
        col("wall_s"),
        col("folder"),
        col("message"),
    ) else {
        return out;
    };
    for line in lines {
        let f = csv_split(line);
        let get = |i: usize| f.get(i).cloned().unwrap_or_default();
        let status = match get(st).as_str() {
            "done" => Status::Done,
            "failed" => Status::Failed,
            _ => Status::Pending,
        };
        out.insert(
            get(id),
            (
                get(folder),
                status,
                get(wall).parse().unwrap_or(0.0),
                get(msg),
            ),
        );
    }
    out
}

/// The GrainLearning parameter table (`NAME_Iter0_Samples.txt`), as GrainLearning's
/// `write_to_table` writes it and `IODynamicSystem.load_param_data` reads it: a header
/// line starting with `!` (a comment to `numpy.genfromtxt(…, comments='!')`) naming
/// `OMP_NUM_THREADS description key` and the parameters, then one row per sample whose
/// last columns are the parameter values. An axis whose values are not numbers (a scene
/// file) is written as the index of its value.
pub fn grainlearning_table(sweep: &Sweep) -> String {
    let mut s = String::from("!OMP_NUM_THREADS description key");
    for a in &sweep.axes {
        s.push(' ');
        s.push_str(&a.name);
    }
    s.push('\n');
    let n = sweep.runs.len();
    let mag = n.max(1).ilog10() as usize + 1;
    for (j, run) in sweep.runs.iter().enumerate() {
        let _ = write!(
            s,
            "{:2} {}_Iter0_Sample{j:0mag$} {j:9}",
            sweep.threads, sweep.name
        );
        for (a, &v) in sweep.axes.iter().zip(&run.values) {
            let x = match &a.values[v] {
                toml::Value::Float(x) => *x,
                toml::Value::Integer(i) => *i as f64,
                toml::Value::Boolean(b) => f64::from(u8::from(*b)),
                _ => v as f64,
            };
            let _ = write!(s, " {x:20.10e}");
        }
        s.push('\n');
    }
    s
}

/// The file name of the GrainLearning table.
pub fn grainlearning_name(sweep: &Sweep) -> String {
    format!("{}_Iter0_Samples.txt", sweep.name)
}

// ----------------------------------------------------------------------------------
// Running

/// A finished child run: its status, wall time, and the message of a failure.
fn child(
    exe: &Path,
    scene: &Path,
    dir: &Path,
    sets: &[String],
    start_from: Option<&Path>,
    threads: usize,
) -> (Status, f64, String) {
    let t = Instant::now();
    let mut c = Command::new(exe);
    c.arg("run")
        .arg(scene)
        .arg("--out")
        .arg(dir)
        .arg("--quiet")
        .arg("--force");
    c.arg("--threads").arg(threads.to_string());
    if let Some(s) = start_from {
        c.arg("--start-from").arg(s);
    }
    for s in sets {
        c.arg("--set").arg(s);
    }
    c.stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let out = c.output();
    let wall = t.elapsed().as_secs_f64();
    match out {
        Err(e) => (
            Status::Failed,
            wall,
            format!("cannot start {}: {e}", exe.display()),
        ),
        Ok(o) if o.status.success() => (Status::Done, wall, String::new()),
        Ok(o) => {
            let err = String::from_utf8_lossy(&o.stderr);
            let text = match err.find("error: ") {
                Some(at) => &err[at + "error: ".len()..],
                None => &err[..],
            };
            let mut msg: String = text.split_whitespace().collect::<Vec<_>>().join(" ");
            if msg.chars().count() > 600 {
                msg = msg.chars().take(597).collect::<String>() + "…";
            }
            let code = match o.status.code() {
                Some(c) => format!("exit {c}"),
                None => "killed by a signal".into(),
            };
            (
                Status::Failed,
                wall,
                if msg.is_empty() {
                    code
                } else {
                    format!("{code}: {msg}")
                },
            )
        }
    }
}

/// Run `tasks` on `jobs` threads, calling `each` on each (in any order).
fn pool<T: Sync>(tasks: &[T], jobs: usize, each: impl Fn(&T) + Sync) {
    let next = AtomicUsize::new(0);
    std::thread::scope(|s| {
        for _ in 0..jobs.max(1).min(tasks.len()) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                let Some(t) = tasks.get(i) else { break };
                each(t);
            });
        }
    });
}

/// Whether `dir` holds a finished preparation of group `g` (its saved sample, and a
/// scene that agrees with the group's up to the prepare stage: a sweep file changed since
/// gets a new one).
fn prepared(sw: &Sweep, g: usize, dir: &Path) -> bool {
    let grp = &sw.groups[g];
    if !(dir.join(format!("state_{}.bin", sw.prepare)).is_file() && finished(dir)) {
        return false;
    }
    let Ok(text) = fs::read_to_string(dir.join("scene.resolved.toml")) else {
        return false;
    };
    match (
        Scene::from_str(&text, &grp.scene, &[]),
        Scene::load(&grp.scene, &grp.overrides),
    ) {
        (Ok(there), Ok(here)) => here
            .differences(&there, Some(sw.prepare_stage + 1))
            .is_empty(),
        _ => false,
    }
}

/// Whether `dir` holds a finished run of `run` as planned now (its resolved scene the
/// same in every key: a sweep file or scene changed since makes it run again).
fn current(run: &PlannedRun, dir: &Path) -> bool {
    if !finished(dir) {
        return false;
    }
    let Ok(text) = fs::read_to_string(dir.join("scene.resolved.toml")) else {
        return false;
    };
    match (
        Scene::from_str(&text, &run.scene, &[]),
        Scene::load(&run.scene, &run.overrides),
    ) {
        (Ok(there), Ok(here)) => here.differences(&there, None).is_empty(),
        _ => false,
    }
}

/// Whether a folder holds a finished run.
fn finished(dir: &Path) -> bool {
    dir.join("summary.json").is_file()
}

/// `jamdem sweep`: plan the sweep, then run it (or its shard), write the Slurm scripts,
/// or collect the shards' indexes.
pub fn sweep(opts: &SweepOptions) -> Result<SweepReport, SweepError> {
    let sw = plan(&opts.file, opts.out.as_deref(), opts.table.as_deref())?;
    if opts.collect {
        return collect(&sw);
    }
    if opts.plan_only {
        return Ok(SweepReport {
            index: sw.root.join(index_name(opts.shard)),
            runs: sw.runs.len(),
            pending: sw.runs.len(),
            notes: plan_text(&sw, opts.shard)
                .lines()
                .map(String::from)
                .collect(),
            ..Default::default()
        });
    }
    if let Some(n) = opts.slurm {
        return write_slurm(&sw, opts, n);
    }
    let exe = match &opts.exe {
        Some(e) => e.clone(),
        None => std::env::current_exe()
            .map_err(|e| SweepError(format!("cannot find the jamdem binary: {e}")))?,
    };
    let jobs = opts.jobs.unwrap_or_else(|| default_jobs(sw.threads));
    fs::create_dir_all(&sw.root)
        .map_err(|e| SweepError(format!("cannot create {}: {e}", sw.root.display())))?;
    let mine: Vec<usize> = match opts.shard {
        Some(s) => shard_runs(&sw, s),
        None => (0..sw.runs.len()).collect(),
    };
    let index = sw.root.join(index_name(opts.shard));
    let (rows, skipped) = resume_rows(&sw, &mine, &read_index(&index));
    write_atomic(&index, &index_text(&sw, &rows, opts.shard))?;
    if opts.shard.is_none() {
        write_gl(&sw)?;
    }
    let todo: Vec<usize> = (0..rows.len())
        .filter(|&i| rows[i].status != Status::Done)
        .collect();
    // Preparations: one per group that a run to do needs, unless already made.
    let mut groups: Vec<usize> = todo.iter().map(|&i| sw.runs[rows[i].run].group).collect();
    groups.sort_unstable();
    groups.dedup();
    let state = |g: usize| {
        sw.root
            .join(prep_folder(&sw, g, opts.shard))
            .join(format!("state_{}.bin", sw.prepare))
    };
    let preps: Vec<usize> = groups
        .iter()
        .copied()
        .filter(|&g| !prepared(&sw, g, state(g).parent().unwrap()))
        .collect();
    let prep_fail: Mutex<BTreeMap<usize, String>> = Mutex::new(BTreeMap::new());
    pool(&preps, jobs, |&g| {
        let grp = &sw.groups[g];
        let dir = sw.root.join(prep_folder(&sw, g, opts.shard));
        let (status, _, msg) = child(&exe, &grp.scene, &dir, &grp.overrides, None, sw.threads);
        if status != Status::Done || !state(g).is_file() {
            let msg = if msg.is_empty() {
                format!("no {} written", state(g).display())
            } else {
                msg
            };
            prep_fail.lock().unwrap().insert(g, msg);
        }
    });
    let prep_fail = prep_fail.into_inner().unwrap();
    let rows = Mutex::new(rows);
    let counts = Mutex::new((0usize, 0usize));
    let finish = |i: usize, status: Status, wall: f64, msg: String| -> Result<(), SweepError> {
        let mut rows = rows.lock().unwrap();
        rows[i] = Row {
            run: rows[i].run,
            status,
            wall_s: wall,
            message: msg,
        };
        let mut c = counts.lock().unwrap();
        if status == Status::Done {
            c.0 += 1;
        } else {
            c.1 += 1;
        }
        write_atomic(&index, &index_text(&sw, &rows, opts.shard))
    };
    let write_err: Mutex<Option<SweepError>> = Mutex::new(None);
    let mut ready = Vec::new();
    for &i in &todo {
        let g = sw.runs[rows.lock().unwrap()[i].run].group;
        match prep_fail.get(&g) {
            Some(m) => {
                let msg = format!(
                    "the preparation {} failed: {m}",
                    prep_folder(&sw, g, opts.shard)
                );
                finish(i, Status::Failed, 0.0, msg)?;
            }
            None => ready.push(i),
        }
    }
    pool(&ready, jobs, |&i| {
        let r = rows.lock().unwrap()[i].run;
        let run = &sw.runs[r];
        let from = state(run.group);
        let (status, wall, msg) = child(
            &exe,
            &run.scene,
            &sw.root.join(&run.folder),
            &run.overrides,
            Some(&from),
            sw.threads,
        );
        if let Err(e) = finish(i, status, wall, msg) {
            *write_err.lock().unwrap() = Some(e);
        }
    });
    if let Some(e) = write_err.into_inner().unwrap() {
        return Err(e);
    }
    let (done, failed) = counts.into_inner().unwrap();
    let rows = rows.into_inner().unwrap();
    Ok(SweepReport {
        index,
        runs: rows.len(),
        skipped,
        done,
        failed,
        prepared: preps.len() - prep_fail.len(),
        pending: rows.iter().filter(|r| r.status == Status::Pending).count(),
        notes: Vec::new(),
    })
}

/// An index read back: by run id, its folder, status, wall time \[s\] and message.
type IndexRows = BTreeMap<String, (String, Status, f64, String)>;

/// The rows of the runs `mine` as a rerun finds them in the index `before`: a run done
/// into the same folder, whose scene there is still the planned one, stays done (and is
/// counted as skipped); a failed one keeps its message until it is retried; any other is
/// pending.
fn resume_rows(sw: &Sweep, mine: &[usize], before: &IndexRows) -> (Vec<Row>, usize) {
    let mut rows = Vec::new();
    let mut skipped = 0;
    for &r in mine {
        let run = &sw.runs[r];
        let row = match before.get(&run.id) {
            Some((folder, Status::Done, wall, _))
                if *folder == run.folder && current(run, &sw.root.join(folder)) =>
            {
                skipped += 1;
                Row {
                    run: r,
                    status: Status::Done,
                    wall_s: *wall,
                    message: String::new(),
                }
            }
            Some((folder, Status::Failed, wall, msg)) if *folder == run.folder => Row {
                run: r,
                status: Status::Failed,
                wall_s: *wall,
                message: msg.clone(),
            },
            _ => Row {
                run: r,
                status: Status::Pending,
                wall_s: 0.0,
                message: String::new(),
            },
        };
        rows.push(row);
    }
    (rows, skipped)
}

/// The plan as text: each preparation with its overrides, then each run (of the shard).
pub fn plan_text(sw: &Sweep, shard: Option<Shard>) -> String {
    let mine: Vec<usize> = match shard {
        Some(s) => shard_runs(sw, s),
        None => (0..sw.runs.len()).collect(),
    };
    let mut s = format!(
        "sweep {}: {} runs, {} samples (prepared through stage `{}`), output root {}\n",
        sw.name,
        sw.runs.len(),
        sw.groups.len(),
        sw.prepare,
        sw.root.display()
    );
    for (g, grp) in sw.groups.iter().enumerate() {
        let ids: Vec<&str> = grp.runs.iter().map(|&r| sw.runs[r].id.as_str()).collect();
        let sets: Vec<String> = grp.overrides[..grp.overrides.len() - 1].to_vec();
        let _ = writeln!(
            s,
            "  {}: {} {} (+ the stages after `{}` cut) for {}",
            prep_folder(sw, g, shard),
            grp.scene.display(),
            sets.iter()
                .map(|x| format!("--set {x}"))
                .collect::<Vec<_>>()
                .join(" "),
            sw.prepare,
            ids.join(" ")
        );
    }
    for &r in &mine {
        let run = &sw.runs[r];
        let _ = writeln!(
            s,
            "  {} {}: {} {}",
            run.id,
            run.folder,
            run.scene.display(),
            run.overrides
                .iter()
                .map(|x| format!("--set {x}"))
                .collect::<Vec<_>>()
                .join(" ")
        );
    }
    s
}

/// Write the GrainLearning table beside the index.
fn write_gl(sw: &Sweep) -> Result<(), SweepError> {
    let path = sw.root.join(grainlearning_name(sw));
    fs::write(&path, grainlearning_table(sw))
        .map_err(|e| SweepError(format!("cannot write {}: {e}", path.display())))
}

/// `--collect`: merge the shard indexes (all of one shard count) into `index.csv`.
pub fn collect(sw: &Sweep) -> Result<SweepReport, SweepError> {
    let mut found: BTreeMap<usize, Vec<(usize, PathBuf)>> = BTreeMap::new();
    if let Ok(dir) = fs::read_dir(&sw.root) {
        for e in dir.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let Some(mid) = name
                .strip_prefix("index.shard-")
                .and_then(|s| s.strip_suffix(".csv"))
            else {
                continue;
            };
            if let Some((i, n)) = mid.split_once("-of-") {
                if let (Ok(i), Ok(n)) = (i.parse::<usize>(), n.parse::<usize>()) {
                    found.entry(n).or_default().push((i, e.path()));
                }
            }
        }
    }
    let counts: Vec<usize> = found.keys().copied().collect();
    let n = match counts.as_slice() {
        [] => return fail(format!("{}: no shard index (index.shard-I-of-N.csv) to collect; run the shards first (jamdem sweep {} --shard I/N)", sw.root.display(), sw.file.display())),
        [n] => *n,
        _ => return fail(format!("{}: shard indexes of {counts:?} shards lie there; remove the stale ones so that one shard count is left", sw.root.display())),
    };
    let mut files = found.remove(&n).unwrap();
    files.sort();
    let mut rows: Vec<Row> = (0..sw.runs.len())
        .map(|r| Row {
            run: r,
            status: Status::Pending,
            wall_s: 0.0,
            message: String::new(),
        })
        .collect();
    let mut notes = Vec::new();
    let mut seen = vec![false; n];
    for (i, path) in &files {
        if *i < n {
            seen[*i] = true;
        }
        for (id, (folder, status, wall, msg)) in read_index(path) {
            if let Some(r) = sw
                .runs
                .iter()
                .position(|x| x.id == id && x.folder == folder)
            {
                if status != Status::Pending || rows[r].status == Status::Pending {
                    rows[r] = Row {
                        run: r,
                        status,
                        wall_s: wall,
                        message: msg,
                    };
                }
            }
        }
    }
    for (i, s) in seen.iter().enumerate() {
        if !s {
            notes.push(format!(
                "shard {i}/{n} wrote no index: its runs are pending"
            ));
        }
    }
    // The sample column of a collected index names each run's shard's preparation.
    let mut text = header(sw).join(",");
    text.push('\n');
    for r in &rows {
        let shard = (0..n)
            .map(|i| Shard { index: i, count: n })
            .find(|s| shard_runs(sw, *s).binary_search(&r.run).is_ok());
        let one = index_text(sw, std::slice::from_ref(r), shard);
        text.push_str(one.lines().nth(1).unwrap_or(""));
        text.push('\n');
    }
    let index = sw.root.join("index.csv");
    write_atomic(&index, &text)?;
    write_gl(sw)?;
    Ok(SweepReport {
        index,
        runs: rows.len(),
        done: rows.iter().filter(|r| r.status == Status::Done).count(),
        failed: rows.iter().filter(|r| r.status == Status::Failed).count(),
        pending: rows.iter().filter(|r| r.status == Status::Pending).count(),
        notes,
        ..Default::default()
    })
}

/// Single-quote a path for the shell.
fn sh(p: &Path) -> String {
    format!("'{}'", p.display().to_string().replace('\'', "'\\''"))
}

/// `--slurm N`: `sweep.sbatch` (a job array of N tasks, task I running shard I/N) and
/// `collect.sbatch` (the merge), in the output root; the notes say how to submit them.
pub fn write_slurm(sw: &Sweep, opts: &SweepOptions, n: usize) -> Result<SweepReport, SweepError> {
    if n == 0 {
        return fail("--slurm 0: at least one array task");
    }
    if n > sw.runs.len() {
        return fail(format!(
            "--slurm {n}: the sweep has {} runs; at most one task per run",
            sw.runs.len()
        ));
    }
    let abs = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    fs::create_dir_all(&sw.root)
        .map_err(|e| SweepError(format!("cannot create {}: {e}", sw.root.display())))?;
    let exe = match &opts.exe {
        Some(e) => e.clone(),
        None => std::env::current_exe()
            .map_err(|e| SweepError(format!("cannot find the jamdem binary: {e}")))?,
    };
    let jobs = opts.jobs.unwrap_or(1);
    let cpus = jobs * sw.threads;
    let (file, root, cwd) = (abs(&sw.file), abs(&sw.root), abs(Path::new(".")));
    let common = format!(
        "set -euo pipefail\n# The jamdem binary that wrote this script; set JAMDEM to use another.\nJAMDEM=${{JAMDEM:-{}}}\ncd {}\n",
        sh(&abs(&exe)),
        sh(&cwd)
    );
    let array = format!(
        "#!/bin/bash\n# jamdem sweep {name}: {runs} runs in {n} shards, one array task per shard.\n#SBATCH --job-name={name}\n#SBATCH --array=0-{last}\n#SBATCH --ntasks=1\n#SBATCH --cpus-per-task={cpus}\n#SBATCH --output={out}/slurm-%A_%a.out\n{common}\"$JAMDEM\" sweep {file} --out {rootq} --shard \"${{SLURM_ARRAY_TASK_ID}}/{n}\" --jobs {jobs}\n",
        name = sw.name,
        runs = sw.runs.len(),
        last = n - 1,
        out = root.display(),
        file = sh(&file),
        rootq = sh(&root),
    );
    let coll = format!(
        "#!/bin/bash\n# Merge the {n} shard indexes of sweep {name} into index.csv (after the array).\n#SBATCH --job-name={name}-collect\n#SBATCH --ntasks=1\n#SBATCH --cpus-per-task=1\n#SBATCH --output={out}/slurm-collect-%j.out\n{common}\"$JAMDEM\" sweep {file} --out {rootq} --collect\n",
        name = sw.name,
        out = root.display(),
        file = sh(&file),
        rootq = sh(&root),
    );
    let (a, c) = (sw.root.join("sweep.sbatch"), sw.root.join("collect.sbatch"));
    for (p, t) in [(&a, &array), (&c, &coll)] {
        fs::write(p, t).map_err(|e| SweepError(format!("cannot write {}: {e}", p.display())))?;
    }
    let notes = vec![
        format!(
            "wrote {} ({n} array tasks, {cpus} cpus each) and {}",
            a.display(),
            c.display()
        ),
        "submit them with:".into(),
        format!(
            "  jid=$(sbatch --parsable {}) && sbatch --dependency=afterany:$jid {}",
            sh(&a),
            sh(&c)
        ),
    ];
    Ok(SweepReport {
        index: sw.root.join("index.csv"),
        runs: sw.runs.len(),
        pending: sw.runs.len(),
        notes,
        ..Default::default()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_and_refuse() {
        assert_eq!("1/3".parse::<Shard>(), Ok(Shard { index: 1, count: 3 }));
        for bad in ["3/2", "2/2", "0/0", "a/2", "1"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }

    #[test]
    fn csv_fields_round_trip() {
        let f = ["a", "b,c", "say \"x\"", ""];
        let line: Vec<String> = f.iter().map(|s| csv_field(s)).collect();
        assert_eq!(csv_split(&line.join(",")), f);
    }

    #[test]
    fn labels_are_short_and_safe() {
        let k = AxisKind::Key("x".into());
        assert_eq!(label(&k, &toml::Value::Float(1.0e4)), "10000");
        assert_eq!(label(&k, &toml::Value::Float(1.0e5)), "1e5");
        assert_eq!(label(&k, &toml::Value::Float(0.3)), "0.3");
        assert_eq!(
            label(
                &AxisKind::Scene,
                &toml::Value::String("../a/vpp_t.toml".into())
            ),
            "vpp-t"
        );
    }
}
