//! `jamdem limit`: where the continuum description fails (issue 17 §5). It reads a
//! finished sweep of compression runs over vacuum × seed (× any other axis, such as
//! gravity: one study per value) and measures, per vacuum:
//!
//! - (a) how far JC-p, fitted to the runs at `p ≥ fit_from` only, misses the seed-mean
//!   curve: the largest `|eq. 4|` over strains from 3 % to the curves' end;
//! - (b) the seed scatter: the largest coefficient of variation over the seeds of the
//!   stress at those strains;
//! - (c) the representative volume: the sub-volume size (in grain diameters) at which the
//!   coefficient of variation of the axial Love–Weber stress over cubes of that size
//!   (`cv_axial_2d`, `_4d`, `_8d` at 5 % strain, seed mean) falls below 10 %, by
//!   log-log interpolation between the three sizes, against a quarter of the sample's
//!   diameter;
//!
//! and the grain-scale diagnostics beside them (coordination without rattlers against
//! the isostatic 4 of frictional spheres, sliding fraction, inertial number, the
//! sleeve's and gravity's share, the non-affine displacement). `p_c` for each criterion is
//! the lowest vacuum from which it holds at every higher vacuum. Writes `limit.csv`,
//! `limit.md` and `limit.png` into the output folder.

use super::fit::{self, Curve, STRAIN_MIN};
use super::jcp::{Branch, Constants, Settings, Table1};
use super::sweep::{csv_field, csv_split};
use crate::output::table::Table;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

/// The threshold of every criterion: 10 %.
pub const LIMIT: f64 = 0.10;

/// The strain from which the extrapolation error and the seed scatter are measured (the
/// paper's 3 mm on 100 mm).
pub const FROM: f64 = 0.03;

/// The strain at which the sub-volume scatter is read.
pub const RVE_STRAIN: f64 = 0.05;

/// The sub-volume sizes of the `cv_axial_*` columns, in grain diameters.
pub const SIZES: [(f64, &str); 3] = [
    (2.0, "cv_axial_2d"),
    (4.0, "cv_axial_4d"),
    (8.0, "cv_axial_8d"),
];

/// What `jamdem limit` was asked to do.
#[derive(Clone, Debug)]
pub struct Options {
    /// The sweep's output root (holding `index.csv`).
    pub sweep: PathBuf,
    /// Fit JC-p to the vacuums at or above this \[Pa\].
    pub fit_from: f64,
    /// The sample's diameter \[m\] (a quarter of it is criterion (c)'s bound).
    pub diameter: f64,
    /// The grain diameter \[m\].
    pub grain: f64,
    /// Output folder (default `limit/` in the sweep root).
    pub out: Option<PathBuf>,
}

/// One vacuum of one study.
#[derive(Clone, Debug, Default)]
pub struct Level {
    /// Vacuum \[Pa\].
    pub vacuum_pa: f64,
    /// Seeds (runs) finished.
    pub seeds: usize,
    /// (a) the largest |eq. 4| of the fit against the seed mean from [`FROM`] on.
    pub fit_error: Option<f64>,
    /// (b) the largest seed CV of the stress from [`FROM`] on.
    pub seed_cv: Option<f64>,
    /// (c) the sub-volume size \[grain diameters\] where the stress CV falls to 10 %;
    /// `None` where it is still above at 8 d.
    pub rve_d: Option<f64>,
    /// Seed-mean stress at 5 % \[Pa\].
    pub stress_5: f64,
    /// Seed means at 5 % of the diagnostics (column name → value).
    pub diagnostics: BTreeMap<String, f64>,
}

/// One study: the runs sharing the values of the axes other than vacuum and seed.
#[derive(Clone, Debug)]
pub struct Study {
    /// Those values, as `axis=value` (empty: the only study).
    pub label: String,
    /// The JC-p fit to `p ≥ fit_from`, if it converged.
    pub fit: Result<Constants, String>,
    /// Per vacuum, ascending.
    pub levels: Vec<Level>,
    /// `p_c` \[Pa\] of (a), (b), (c): the lowest vacuum from which the criterion holds at
    /// every higher vacuum (`None` where it fails at the highest).
    pub pc: [Option<f64>; 3],
}

impl Study {
    /// `p_c` of criterion `i` (0: the fit, 1: the seed scatter, 2: the sub-volume) as
    /// the reports give it: a vacuum, "none" where it fails at the highest vacuum, or "not
    /// measured" where no vacuum has the measure.
    pub fn pc_text(&self, i: usize) -> String {
        let measured = match i {
            0 => self.levels.iter().any(|l| l.fit_error.is_some()),
            1 => self.levels.iter().any(|l| l.seed_cv.is_some()),
            _ => self
                .levels
                .iter()
                .any(|l| l.diagnostics.contains_key("cv_axial_8d")),
        };
        match (measured, self.pc[i]) {
            (false, _) => "not measured (one seed, no fit or no cv_axial columns)".to_string(),
            (true, None) => "none (it fails at the highest vacuum)".to_string(),
            (true, Some(v)) => format!("{:.0} kPa", v / 1e3),
        }
    }
}

/// The diagnostics averaged at 5 %.
const DIAGNOSTICS: &[&str] = &[
    "coordination_no_rattlers",
    "sliding_fraction",
    "inertial_number",
    "sleeve_axial_share",
    "weight_pa",
    "nonaffine_rms_d",
    "packing_fraction",
];

/// A run folder's `stress_strain.csv`, read once, with the indices of its rows in the
/// loading stages that `stress_strain.json` names.
pub struct LoadingRows {
    table: Table,
    rows: Vec<usize>,
}

impl LoadingRows {
    /// Read a run folder (`None` where either file is missing or malformed).
    pub fn read(dir: &Path) -> Option<LoadingRows> {
        let table = Table::read(&dir.join("stress_strain.csv")).ok()?;
        let json: serde_json::Value =
            serde_json::from_str(&fs::read_to_string(dir.join("stress_strain.json")).ok()?).ok()?;
        let stages: Vec<&str> = json
            .get("loading_stages")?
            .as_array()?
            .iter()
            .filter_map(|v| v.as_str())
            .collect();
        let stage = table.text("stage").ok()?;
        let rows = (0..stage.len())
            .filter(|&i| stages.contains(&stage[i].as_str()))
            .collect();
        Some(LoadingRows { table, rows })
    }

    /// Column `name` at the first loading row.
    pub fn first(&self, name: &str) -> Option<f64> {
        self.table.col(name).ok()?.get(*self.rows.first()?).copied()
    }

    /// Column `name` at strain `eps` of the loading rows (linear between rows; `None`
    /// outside).
    pub fn at(&self, name: &str, eps: f64) -> Option<f64> {
        let e = self.table.col("strain_axial").ok()?;
        let v = self.table.col(name).ok()?;
        self.rows.windows(2).find_map(|w| {
            let (a, b) = (e[w[0]], e[w[1]]);
            (a <= eps && eps <= b && b > a).then(|| {
                let f = (eps - a) / (b - a);
                v[w[0]] * (1.0 - f) + v[w[1]] * f
            })
        })
    }
}

/// The size (in the units of `sizes`) where `cv` falls to `limit`, by log-log
/// interpolation between neighbouring sizes; the smallest size if already below there;
/// `None` if still above at the largest.
pub fn size_at(sizes: &[f64], cv: &[f64], limit: f64) -> Option<f64> {
    if cv.first().is_some_and(|c| *c <= limit) {
        return sizes.first().copied();
    }
    (1..sizes.len()).find_map(|i| {
        let (c0, c1) = (cv[i - 1], cv[i]);
        (c1 <= limit && c0 > limit).then(|| {
            let f = (limit.ln() - c0.ln()) / (c1.ln() - c0.ln());
            (sizes[i - 1].ln() + f * (sizes[i].ln() - sizes[i - 1].ln())).exp()
        })
    })
}

/// The lowest of `levels` (ascending vacuum) from which `ok` holds at every higher one.
pub fn lowest_passing(vacuums: &[f64], ok: &[bool]) -> Option<f64> {
    let mut pc = None;
    for i in (0..vacuums.len()).rev() {
        if !ok[i] {
            break;
        }
        pc = Some(vacuums[i]);
    }
    pc
}

/// A finished run of a sweep: its axis values (name → value as written) and folder.
type IndexRun = (BTreeMap<String, String>, PathBuf);

/// Read a sweep's `index.csv`: per finished run, its axis values and folder.
fn index(root: &Path) -> Result<Vec<IndexRun>, String> {
    let path = root.join("index.csv");
    let text = fs::read_to_string(&path).map_err(|e| {
        format!(
            "cannot read {}: {e} (give the output root of a jamdem sweep)",
            path.display()
        )
    })?;
    let mut lines = text.lines();
    let head = csv_split(lines.next().unwrap_or(""));
    let col = |n: &str| head.iter().position(|h| h == n);
    let (Some(status), Some(folder)) = (col("status"), col("folder")) else {
        return Err(format!(
            "{}: no `status` and `folder` columns: not a sweep index",
            path.display()
        ));
    };
    if col("vacuum").is_none() {
        return Err(format!(
            "{}: no `vacuum` column: the sweep needs a vacuum axis",
            path.display()
        ));
    }
    let axes: Vec<usize> = (1..status).collect();
    Ok(lines
        .map(csv_split)
        .filter(|r| r.get(status).map(String::as_str) == Some("done"))
        .map(|r| {
            let values = axes
                .iter()
                .map(|&i| (head[i].clone(), r[i].clone()))
                .collect();
            (values, root.join(&r[folder]))
        })
        .collect())
}

/// What `jamdem limit` found.
#[derive(Clone, Debug)]
pub struct Limits {
    /// One study per value of the axes other than vacuum and seed.
    pub studies: Vec<Study>,
    /// The output folder.
    pub dir: PathBuf,
    /// Why `limit.png` is missing, if it is (the other files are written).
    pub plot_error: Option<String>,
}

/// Run the study.
pub fn run(opts: &Options) -> Result<Limits, String> {
    let runs = index(&opts.sweep)?;
    if runs.is_empty() {
        return Err(format!(
            "{}: no finished run in index.csv",
            opts.sweep.display()
        ));
    }
    // Studies: by the axes other than vacuum and seed.
    let mut studies: BTreeMap<String, Vec<(f64, Curve, PathBuf)>> = BTreeMap::new();
    for (values, folder) in &runs {
        let label: Vec<String> = values
            .iter()
            .filter(|(k, _)| k != &"vacuum" && k != &"seed")
            .map(|(k, v)| format!("{k}={v}"))
            .collect();
        let c = fit::read_run_folder(folder)?;
        if c.branch != Branch::Compression {
            continue;
        }
        studies
            .entry(label.join(" "))
            .or_default()
            .push((c.vacuum_pa, c, folder.clone()));
    }
    let rve_bound = opts.diameter / 4.0 / opts.grain;
    let settings = Settings::default();
    let start = Table1::shipped().compression;
    let mut out = Vec::new();
    for (label, mut curves) in studies {
        curves.sort_by(|a, b| a.0.total_cmp(&b.0));
        let above: Vec<Curve> = curves
            .iter()
            .filter(|c| c.0 >= opts.fit_from * (1.0 - 1e-9))
            .map(|c| c.1.clone())
            .collect();
        let fit = fit::fit_branch(
            &above,
            Branch::Compression,
            &start,
            &[None; 8],
            &settings,
            STRAIN_MIN,
        )
        .map(|f| f.constants);
        let mut vacuums: Vec<f64> = curves.iter().map(|c| c.0).collect();
        vacuums.dedup_by(|a, b| (*a - *b).abs() <= 1e-9 * b.abs());
        let mut levels = Vec::new();
        for &p in &vacuums {
            let mine: Vec<&(f64, Curve, PathBuf)> = curves
                .iter()
                .filter(|c| (c.0 - p).abs() <= 1e-9 * p)
                .collect();
            let end = mine
                .iter()
                .map(|c| c.1.strain.last().copied().unwrap_or(0.0))
                .fold(f64::INFINITY, f64::min);
            let grid: Vec<f64> = (0..=20)
                .map(|i| FROM + (end - FROM) * i as f64 / 20.0)
                .collect();
            let mut fit_error: Option<f64> = None;
            let mut seed_cv: Option<f64> = None;
            for &e in &grid {
                let s: Vec<f64> = mine.iter().filter_map(|c| c.1.stress_at(e)).collect();
                if s.len() != mine.len() || s.is_empty() {
                    continue;
                }
                let mean = s.iter().sum::<f64>() / s.len() as f64;
                if s.len() > 1 {
                    let var =
                        s.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (s.len() - 1) as f64;
                    let cv = var.sqrt() / mean;
                    seed_cv = Some(seed_cv.map_or(cv, |c: f64| c.max(cv)));
                }
                if let Ok(k) = &fit {
                    let rate = mine[0].1.rate_per_s;
                    if let Ok(m) = k.sigma_pa(e, rate, p, settings.rate_ref_per_s) {
                        let err = ((m - mean) / mean).abs();
                        fit_error = Some(fit_error.map_or(err, |c: f64| c.max(err)));
                    }
                }
            }
            // Each run's table read once for all the diagnostics.
            let tables: Vec<Option<LoadingRows>> =
                mine.iter().map(|c| LoadingRows::read(&c.2)).collect();
            let seed_mean = |name: &str| -> Option<f64> {
                let v: Vec<f64> = tables
                    .iter()
                    .filter_map(|t| t.as_ref()?.at(name, RVE_STRAIN))
                    .collect();
                (v.len() == mine.len()).then(|| v.iter().sum::<f64>() / v.len() as f64)
            };
            let cv: Option<Vec<f64>> = SIZES.iter().map(|(_, n)| seed_mean(n)).collect();
            let rve_d = cv.and_then(|cv| size_at(&SIZES.map(|s| s.0), &cv, LIMIT));
            let stress_5 = mine
                .iter()
                .filter_map(|c| c.1.stress_at(RVE_STRAIN))
                .sum::<f64>()
                / mine.len() as f64;
            let diagnostics = DIAGNOSTICS
                .iter()
                .filter_map(|n| Some((n.to_string(), seed_mean(n)?)))
                .chain(
                    SIZES
                        .iter()
                        .filter_map(|(_, n)| Some((n.to_string(), seed_mean(n)?))),
                )
                .collect();
            levels.push(Level {
                vacuum_pa: p,
                seeds: mine.len(),
                fit_error,
                seed_cv,
                rve_d,
                stress_5,
                diagnostics,
            });
        }
        let ok = |f: &dyn Fn(&Level) -> bool| -> Option<f64> {
            let v: Vec<f64> = levels.iter().map(|l| l.vacuum_pa).collect();
            let ok: Vec<bool> = levels.iter().map(f).collect();
            lowest_passing(&v, &ok)
        };
        let pc = [
            ok(&|l| l.fit_error.is_some_and(|e| e <= LIMIT)),
            ok(&|l| l.seed_cv.is_some_and(|e| e <= LIMIT)),
            ok(&|l| l.rve_d.is_some_and(|d| d <= rve_bound)),
        ];
        out.push(Study {
            label,
            fit: fit.map_err(|e| e.to_string()),
            levels,
            pc,
        });
    }
    let dir = opts.out.clone().unwrap_or_else(|| opts.sweep.join("limit"));
    fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let w = |name: &str, text: String| {
        fs::write(dir.join(name), text)
            .map_err(|e| format!("cannot write {}: {e}", dir.join(name).display()))
    };
    w("limit.csv", csv(&out, rve_bound))?;
    w("limit.md", markdown(opts, &out, rve_bound))?;
    let plot = crate::output::plot::draw(PLOT, &dir, "plot limit.csv yourself").err();
    Ok(Limits {
        studies: out,
        dir,
        plot_error: plot,
    })
}

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |v| format!("{v:e}"))
}

fn csv(studies: &[Study], rve_bound: f64) -> String {
    let mut s =
        String::from("study,vacuum_pa,seeds,fit_error,seed_cv,rve_d,rve_bound_d,stress_5pct_pa");
    for n in DIAGNOSTICS.iter().chain(SIZES.iter().map(|(_, n)| n)) {
        let _ = write!(s, ",{n}");
    }
    s.push('\n');
    for st in studies {
        for l in &st.levels {
            let _ = write!(
                s,
                "{},{},{},{},{},{},{rve_bound:e},{:e}",
                // A vector-valued axis (gravity) puts commas in the label.
                csv_field(if st.label.is_empty() {
                    "all"
                } else {
                    &st.label
                }),
                l.vacuum_pa,
                l.seeds,
                opt(l.fit_error),
                opt(l.seed_cv),
                opt(l.rve_d),
                l.stress_5
            );
            for n in DIAGNOSTICS.iter().chain(SIZES.iter().map(|(_, n)| n)) {
                let _ = write!(s, ",{}", opt(l.diagnostics.get(*n).copied()));
            }
            s.push('\n');
        }
    }
    s
}

fn markdown(opts: &Options, studies: &[Study], rve_bound: f64) -> String {
    let pct = |v: Option<f64>| v.map_or("–".into(), |v| format!("{:.1} %", 100.0 * v));
    let mut s = format!(
        "# Where JC-p fails: {}\n\nJC-p fitted to the runs at p ≥ {:.0} kPa; (a) its largest |eq. 4| against the seed-mean curve from {:.0} % strain on, (b) the largest seed coefficient of variation of the stress there, (c) the sub-volume size where the axial-stress scatter falls to 10 % at 5 % strain, against a quarter of the {:.1} mm sample ({rve_bound:.2} grain diameters of {:.1} mm). p_c: the lowest vacuum from which the criterion holds at every higher one.\n\n",
        opts.sweep.display(),
        opts.fit_from / 1e3,
        100.0 * FROM,
        opts.diameter * 1e3,
        opts.grain * 1e3,
    );
    for st in studies {
        let name = if st.label.is_empty() {
            "all runs"
        } else {
            &st.label
        };
        let _ = writeln!(s, "## {name}\n");
        match &st.fit {
            Ok(k) => {
                let _ = writeln!(
                    s,
                    "Fit (p ≥ {:.0} kPa): α {:.4e}, β {:.4e}, Ψ {:.4e}, γ {:.4e}, Υ {:.4e}, χ {:.4e} (Ξ, μ at Table 1's).\n",
                    opts.fit_from / 1e3,
                    k.alpha, k.beta, k.psi, k.gamma, k.upsilon, k.chi
                );
            }
            Err(e) => {
                let _ = writeln!(s, "Fit failed: {e}\n");
            }
        }
        s.push_str("| vacuum [kPa] | seeds | σ(5 %) [kPa] | (a) fit error | (b) seed CV | (c) 10 % size [d] | coordination (isostatic: 4) | sliding | inertial number | sleeve share | weight / p |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
        for l in &st.levels {
            let d = |n: &str, f: &dyn Fn(f64) -> String| {
                l.diagnostics.get(n).map_or("–".into(), |v| f(*v))
            };
            let _ = writeln!(
                s,
                "| {:.0} | {} | {:.1} | {} | {} | {} | {} | {} | {} | {} | {} |",
                l.vacuum_pa / 1e3,
                l.seeds,
                l.stress_5 / 1e3,
                pct(l.fit_error),
                pct(l.seed_cv),
                l.rve_d.map_or("> 8".into(), |v| format!("{v:.2}")),
                d("coordination_no_rattlers", &|v| format!("{v:.2}")),
                d("sliding_fraction", &|v| format!("{v:.2}")),
                d("inertial_number", &|v| format!("{v:.1e}")),
                d("sleeve_axial_share", &|v| format!("{v:.3}")),
                d("weight_pa", &|v| format!("{:.3}", v / l.vacuum_pa)),
            );
        }
        let kpa = |i: usize| st.pc_text(i);
        let _ = writeln!(
            s,
            "\np_c: (a) {}, (b) {}, (c) {}.\n",
            kpa(0),
            kpa(1),
            kpa(2)
        );
    }
    s.push_str("`limit.png`: each criterion against p, with its bound.\n");
    s
}

/// `limit.png`.
const PLOT: &str = include_str!("limit_plot.py");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_size_interpolates_in_log_log() {
        // CV ∝ size^-1.5 (between the 1 and 1.5 of uncorrelated cells): 0.4 at 2 d.
        let sizes = [2.0, 4.0, 8.0];
        let cv: Vec<f64> = sizes
            .iter()
            .map(|s: &f64| 0.4 * (s / 2.0).powf(-1.5))
            .collect();
        let want = 2.0 * (0.4f64 / 0.1).powf(1.0 / 1.5);
        let got = size_at(&sizes, &cv, 0.1).unwrap();
        assert!((got / want - 1.0).abs() < 1e-12, "{got} against {want}");
        assert_eq!(size_at(&sizes, &[0.05, 0.02, 0.01], 0.1), Some(2.0));
        assert_eq!(size_at(&sizes, &[0.5, 0.3, 0.2], 0.1), None);
    }

    #[test]
    fn a_study_label_with_commas_stays_one_csv_field() {
        let study = Study {
            label: "gravity=[0.0, 0.0, -9.81]".into(),
            fit: Err("none".into()),
            levels: vec![Level {
                vacuum_pa: 5e3,
                seeds: 1,
                ..Level::default()
            }],
            pc: [None; 3],
        };
        let text = csv(&[study], 4.25);
        let mut lines = text.lines();
        let head = csv_split(lines.next().unwrap());
        let row = csv_split(lines.next().unwrap());
        assert_eq!(row.len(), head.len(), "{text}");
        assert_eq!(row[0], "gravity=[0.0, 0.0, -9.81]");
        assert_eq!(row[1], "5000");
    }

    #[test]
    fn p_c_is_the_lowest_vacuum_of_the_passing_tail() {
        let p = [5.0, 10.0, 20.0, 30.0, 50.0];
        assert_eq!(
            lowest_passing(&p, &[false, true, false, true, true]),
            Some(30.0)
        );
        assert_eq!(lowest_passing(&p, &[true; 5]), Some(5.0));
        assert_eq!(lowest_passing(&p, &[true, true, true, true, false]), None);
    }
}
