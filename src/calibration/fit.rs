//! Fitting JC-p (eq. 3) to stress–strain curves by Levenberg–Marquardt (`jamdem fit`):
//! the curves of run folders and plain CSV files, the free and the fixed constants, the
//! fit with its standard errors, and the reports `fit.toml`, `fit.md` and `fit.png`.
//!
//! Choices, stated in every report (README "Calibration"):
//!
//! - **Residuals**: relative, `r = (σ_model − σ_data)/σ_data`, on the points at or beyond
//!   a strain floor (`strain_min`, default 0.5 %). This is the paper's eq. 4 at every
//!   point, and it weighs a 1 % deviation at 0.03 MPa as much as one at 0.09 MPa (with
//!   multiplicative noise it is the maximum-likelihood weighting). Near `ε = 0` the DEM's
//!   stress passes through 0 while eq. 3 starts at `α + βp`, so the floor cuts the elastic
//!   start that JC-p does not describe. The objective is `½ Σ r²`; the reports also give
//!   eq. 4 at 2, 5 and 10 % and its maximum beyond 3 %.
//! - **Bounds by reparametrisation**: the exponent `n(p) = Υ − χp` must stay positive
//!   over the data's vacuums `[p_lo, p_hi]`. With `Υ` and `χ` both free, the fit moves
//!   `θ₁ = ln n(p_lo)` and `θ₂ = ln n(p_hi)` (then `χ = (n(p_lo) − n(p_hi))/(p_hi − p_lo)`,
//!   `Υ = n(p_lo) + χ p_lo`), so `n > 0` at both ends and hence between; with `χ` fixed
//!   it moves `ln n` at the end where `n` is smallest. The other constants are moved as
//!   they are: they may take either sign (Table 1's tension has `χ, μ < 0`).
//! - **What the data cannot determine is fixed** at the start's value (Table 1 unless
//!   `--fix` says otherwise) and named: with one distinct strain rate `Ξ` and `μ` (the
//!   rate factor is then one constant scale), with one distinct vacuum `β`, `γ`, `χ` and
//!   `μ` (they merge with `α`, `Ψ`, `Υ`, `Ξ`). A rank check of the final Jacobian
//!   (columns scaled to unit length; condition number above 1e10 refused) catches any
//!   other degeneracy and names the constants involved.
//! - **Standard errors** from the final Jacobian with respect to the constants:
//!   `cov = s² (JᵀJ)⁻¹`, `s² = SSR/(n − k)` (`n` points, `k` free constants).

use super::jcp::{Branch, Constants, Settings, Table1, NAMES, PA_PER_MPA, SYMBOLS};
use crate::output::table::Table;
use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::storage::Owned;
use nalgebra::{DMatrix, DVector, Dyn};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The default strain floor: points with `|ε|` below 0.5 % are left out of the fit.
pub const STRAIN_MIN: f64 = 0.005;

/// The relative residual per point of a trial step outside the model's domain.
const OUTSIDE: f64 = 1e3;

/// Condition number (Jacobian columns scaled to unit length) above which the fit is
/// refused as unable to determine its free constants.
pub const MAX_CONDITION: f64 = 1e10;

/// One loading curve: its origin, branch, vacuum and rate, and its points as magnitudes.
#[derive(Clone, Debug)]
pub struct Curve {
    /// The file or run folder it came from (and, for a CSV of several curves, which one).
    pub source: String,
    /// Compression or tension (from the sign of the strain).
    pub branch: Branch,
    /// The vacuum \[Pa\].
    pub vacuum_pa: f64,
    /// The loading strain rate \[1/s\].
    pub rate_per_s: f64,
    /// Strain magnitudes \[-\], in loading order.
    pub strain: Vec<f64>,
    /// Stress magnitudes \[Pa\] (negative where the stress has the opposite sign of the
    /// strain: such points are left out of the fit).
    pub stress_pa: Vec<f64>,
}

impl Curve {
    /// The indices of the points the fit uses: strain at or beyond `strain_min` and a
    /// stress of the strain's sign.
    pub fn fitted(&self, strain_min: f64) -> Vec<usize> {
        (0..self.strain.len())
            .filter(|&i| self.strain[i] >= strain_min && self.stress_pa[i] > 0.0)
            .collect()
    }

    /// Points beyond the floor left out because their stress has the wrong sign or is 0.
    pub fn dropped(&self, strain_min: f64) -> usize {
        (0..self.strain.len())
            .filter(|&i| self.strain[i] >= strain_min && self.stress_pa[i] <= 0.0)
            .count()
    }

    /// The data's stress \[Pa\] at strain `eps`, linear between points; `None` outside the
    /// curve's strain range.
    pub fn stress_at(&self, eps: f64) -> Option<f64> {
        let s = &self.strain;
        (1..s.len()).find_map(|i| {
            let (a, b) = (s[i - 1], s[i]);
            (a <= eps && eps <= b && b > a).then(|| {
                let w = (eps - a) / (b - a);
                self.stress_pa[i - 1] * (1.0 - w) + self.stress_pa[i] * w
            })
        })
    }
}

/// Finite numbers, or an error naming the file, column and (1-based) data row; `rows[i]`
/// is the 0-based data row of `v[i]`.
fn finite(v: &[f64], file: &Path, col: &str, rows: &[usize]) -> Result<(), String> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(format!(
            "{}: column `{col}`, data row {}: {} (a curve must hold finite numbers)",
            file.display(),
            rows[i] + 1,
            v[i]
        )),
        None => Ok(()),
    }
}

/// Read a run folder's loading curve from `stress_strain.csv` and `stress_strain.json`:
/// the rows of the stages `loading_stages` lists, up to the largest strain magnitude (the
/// first leg; an unloading stage after it is left out). The branch is the sign of the
/// strain there (`stress_strain.csv` counts compression positive: a tension run has
/// negative strain and stress). The rate is `|Δε|/Δt` over those rows, unless the JSON
/// gives `loading_rate_per_s`; the vacuum is the mean of `vacuum_pa` over them.
pub fn read_run_folder(dir: &Path) -> Result<Curve, String> {
    let csv = dir.join("stress_strain.csv");
    if !csv.is_file() {
        return Err(format!(
            "{}: no stress_strain.csv: not a run folder, or its scene has no VPP experiment (a membrane clamped to two platens)",
            dir.display()
        ));
    }
    let json_path = dir.join("stress_strain.json");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json_path).map_err(|e| {
            format!(
                "cannot read {} (written beside stress_strain.csv by every run): {e}",
                json_path.display()
            )
        })?)
        .map_err(|e| format!("{}: not JSON: {e}", json_path.display()))?;
    let stages: Vec<String> = json
        .get("loading_stages")
        .and_then(|v| v.as_array())
        .ok_or_else(|| {
            format!(
                "{}: no key `loading_stages` (a list of stage names)",
                json_path.display()
            )
        })?
        .iter()
        .map(|v| v.as_str().map(str::to_string))
        .collect::<Option<_>>()
        .ok_or_else(|| {
            format!(
                "{}: key `loading_stages`: a list of stage names",
                json_path.display()
            )
        })?;
    let t = Table::read(&csv)?;
    let on = |e: String| format!("{}: {e}", csv.display());
    let stage = t.text("stage").map_err(on)?;
    let rows: Vec<usize> = (0..t.rows.len())
        .filter(|&i| stages.contains(&stage[i]))
        .collect();
    if rows.len() < 2 {
        return Err(format!(
            "{}: {} rows in the loading stages {stages:?}: a curve needs at least 2 (did the run reach its loading stage?)",
            csv.display(),
            rows.len()
        ));
    }
    let pick = |name: &str| -> Result<Vec<f64>, String> {
        let all = t.col(name).map_err(on)?;
        let v: Vec<f64> = rows.iter().map(|&i| all[i]).collect();
        finite(&v, &csv, name, &rows)?;
        Ok(v)
    };
    let (time, strain, stress, vacuum) = (
        pick("time_s")?,
        pick("strain_axial")?,
        pick("stress_eng_pa")?,
        pick("vacuum_pa")?,
    );
    let end = (0..strain.len())
        .max_by(|&a, &b| strain[a].abs().total_cmp(&strain[b].abs()))
        .unwrap();
    let sign = strain[end].signum();
    if sign == 0.0 || end == 0 {
        return Err(format!(
            "{}: the loading rows do not strain the sample (strain_axial stays 0)",
            csv.display()
        ));
    }
    let branch = if sign > 0.0 {
        Branch::Compression
    } else {
        Branch::Tension
    };
    let rate = match json.get("loading_rate_per_s").and_then(|v| v.as_f64()) {
        Some(r) => r,
        None => ((strain[end] - strain[0]) / (time[end] - time[0])).abs(),
    };
    if !(rate.is_finite() && rate > 0.0) {
        return Err(format!(
            "{}: loading rate {rate} /s from strain_axial over time_s: must be > 0",
            csv.display()
        ));
    }
    let vacuum_pa = vacuum[..=end].iter().sum::<f64>() / (end + 1) as f64;
    Ok(Curve {
        source: dir.display().to_string(),
        branch,
        vacuum_pa,
        rate_per_s: rate,
        strain: strain[..=end].iter().map(|e| e * sign).collect(),
        stress_pa: stress[..=end].iter().map(|s| s * sign).collect(),
    })
}

/// Read a plain CSV of curves with header columns `strain`, `stress_pa`, `vacuum_pa`,
/// `rate` (others ignored): signed values in `stress_strain.csv`'s convention,
/// compression positive, so a file of positive values is compression and tension is
/// written with negative strain and stress. The rows form one curve per (vacuum, rate,
/// sign of the strain), in the order they first appear; rows at zero strain are left out.
pub fn read_csv_curves(path: &Path) -> Result<Vec<Curve>, String> {
    let t = Table::read(path)?;
    let col = |name: &str| -> Result<Vec<f64>, String> {
        let v = t.col(name).map_err(|e| {
            format!(
                "{}: {e}; a curve file has the columns strain, stress_pa, vacuum_pa, rate",
                path.display()
            )
        })?;
        finite(&v, path, name, &(0..v.len()).collect::<Vec<_>>())?;
        Ok(v)
    };
    let (strain, stress, vacuum, rate) = (
        col("strain")?,
        col("stress_pa")?,
        col("vacuum_pa")?,
        col("rate")?,
    );
    let mut curves: Vec<Curve> = Vec::new();
    for i in 0..strain.len() {
        if rate[i] <= 0.0 {
            return Err(format!(
                "{}: column `rate`, data row {}: {} /s: must be > 0",
                path.display(),
                i + 1,
                rate[i]
            ));
        }
        if vacuum[i] < 0.0 {
            return Err(format!(
                "{}: column `vacuum_pa`, data row {}: {} Pa: must be >= 0",
                path.display(),
                i + 1,
                vacuum[i]
            ));
        }
        if strain[i] == 0.0 {
            continue;
        }
        let sign = strain[i].signum();
        let branch = if sign > 0.0 {
            Branch::Compression
        } else {
            Branch::Tension
        };
        let c = match curves
            .iter_mut()
            .position(|c| c.branch == branch && c.vacuum_pa == vacuum[i] && c.rate_per_s == rate[i])
        {
            Some(k) => &mut curves[k],
            None => {
                curves.push(Curve {
                    source: format!(
                        "{} ({branch}, {} Pa, {} /s)",
                        path.display(),
                        vacuum[i],
                        rate[i]
                    ),
                    branch,
                    vacuum_pa: vacuum[i],
                    rate_per_s: rate[i],
                    strain: Vec::new(),
                    stress_pa: Vec::new(),
                });
                curves.last_mut().unwrap()
            }
        };
        c.strain.push(strain[i] * sign);
        c.stress_pa.push(stress[i] * sign);
    }
    if curves.is_empty() {
        return Err(format!(
            "{}: no data row with a non-zero strain",
            path.display()
        ));
    }
    Ok(curves)
}

/// Read every input: a folder is a run folder ([`read_run_folder`]), a file a CSV of
/// curves ([`read_csv_curves`]).
pub fn read_inputs(inputs: &[PathBuf]) -> Result<Vec<Curve>, String> {
    if inputs.is_empty() {
        return Err(
            "no inputs: name run folders (with stress_strain.csv) or CSV files of curves".into(),
        );
    }
    let mut curves = Vec::new();
    for p in inputs {
        if p.is_dir() {
            curves.push(read_run_folder(p)?);
        } else if p.is_file() {
            curves.extend(read_csv_curves(p)?);
        } else {
            return Err(format!("{}: no such file or folder", p.display()));
        }
    }
    Ok(curves)
}

/// Why a constant was not fitted.
#[derive(Clone, Debug, PartialEq)]
pub enum Held {
    /// Free: fitted.
    Free,
    /// Fixed with `--fix`.
    User,
    /// Fixed: the data cannot determine it (the reason).
    Data(&'static str),
}

/// Rates within this relative distance of each other count as one rate when deciding what
/// the data determine. DEM runs loaded at the same platen speed measure rates that differ
/// by a few per mille (each sample's height after the vacuum differs), and that spread
/// cannot determine Ξ and μ: fitted, they wander off along a flat valley (seen on the
/// three-vacuum sweep before this tolerance). Experiments' rates are decades apart.
const SAME_RATE: f64 = 0.05;

/// Distinct values, within relative tolerance `tol`.
fn distinct(v: impl Iterator<Item = f64>, tol: f64) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::new();
    for x in v {
        if !out
            .iter()
            .any(|y| (x - y).abs() <= tol * x.abs().max(y.abs()))
        {
            out.push(x);
        }
    }
    out.sort_by(f64::total_cmp);
    out
}

/// Which constants the data determine: [`Held`] for each of [`NAMES`].
pub fn held(curves: &[&Curve], user: &[Option<f64>; 8]) -> [Held; 8] {
    let rates = distinct(curves.iter().map(|c| c.rate_per_s), SAME_RATE).len();
    let vacuums = distinct(curves.iter().map(|c| c.vacuum_pa), 1e-9).len();
    let mut h: [Held; 8] = std::array::from_fn(|_| Held::Free);
    if rates < 2 {
        for k in [6, 7] {
            h[k] = Held::Data("one distinct strain rate");
        }
    }
    if vacuums < 2 {
        for k in [1, 3, 5, 7] {
            h[k] = Held::Data("one distinct vacuum");
        }
    }
    for k in 0..8 {
        if user[k].is_some() {
            h[k] = Held::User;
        }
    }
    h
}

/// One branch's fit: the constants, their standard errors and how it went.
#[derive(Clone, Debug)]
pub struct BranchFit {
    /// The branch.
    pub branch: Branch,
    /// The fitted constants (fixed ones at their held value).
    pub constants: Constants,
    /// Standard errors of the free constants (`None` where fixed).
    pub stderr: [Option<f64>; 8],
    /// Free or why fixed, per constant.
    pub held: [Held; 8],
    /// `½ Σ r²` at the end.
    pub objective: f64,
    /// The number of points fitted.
    pub points: usize,
    /// Residual evaluations LM used.
    pub evaluations: usize,
    /// LM's termination reason.
    pub termination: String,
    /// Condition number of the final Jacobian with unit columns.
    pub condition: f64,
    /// Its numerical rank (singular values above 1e-10 of the largest).
    pub rank: usize,
    /// The curves fitted (indices into the input list).
    pub curves: Vec<usize>,
}

impl BranchFit {
    /// The root mean square of the relative residuals.
    pub fn rms_relative(&self) -> f64 {
        (2.0 * self.objective / self.points as f64).sqrt()
    }
}

/// One point of the fit in the model's units.
#[derive(Clone, Copy, Debug)]
struct Point {
    eps: f64,
    sigma: f64,
    p: f64,
    rate: f64,
}

/// The parametrisation: how the LM vector `θ` maps onto the constants.
#[derive(Clone, Debug)]
struct Map {
    /// The constants held fixed (values) and the start of the free ones.
    base: [f64; 8],
    /// Free constants other than the exponent pair, in `θ` order after the exponent.
    linear: Vec<usize>,
    /// The exponent's parametrisation.
    exponent: Exponent,
    /// The data's vacuum range \[MPa\].
    p_lo: f64,
    p_hi: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Exponent {
    /// Neither Υ nor χ free.
    Fixed,
    /// Υ free, χ fixed: `θ₀ = ln(Υ − χ p*)`, `p*` where the exponent is smallest.
    Upsilon,
    /// χ free, Υ fixed: `χ` as it is.
    Chi,
    /// Both: `θ₀ = ln n(p_lo)`, `θ₁ = ln n(p_hi)`.
    Both,
}

impl Map {
    fn new(
        start: &Constants,
        held: &[Held; 8],
        user: &[Option<f64>; 8],
        p_lo: f64,
        p_hi: f64,
    ) -> Map {
        let mut base = start.to_array();
        for k in 0..8 {
            if let Some(v) = user[k] {
                base[k] = v;
            }
        }
        let free = |k: usize| held[k] == Held::Free;
        let exponent = match (free(4), free(5)) {
            (false, false) => Exponent::Fixed,
            (true, false) => Exponent::Upsilon,
            (false, true) => Exponent::Chi,
            (true, true) => Exponent::Both,
        };
        let linear = [0, 1, 2, 3, 6, 7]
            .into_iter()
            .filter(|&k| free(k))
            .collect();
        Map {
            base,
            linear,
            exponent,
            p_lo,
            p_hi,
        }
    }

    /// The end of the vacuum range where `Υ − χp` is smallest for this `χ`.
    fn p_star(&self, chi: f64) -> f64 {
        if chi > 0.0 {
            self.p_hi
        } else {
            self.p_lo
        }
    }

    fn n_exponent(&self) -> usize {
        match self.exponent {
            Exponent::Fixed => 0,
            Exponent::Upsilon | Exponent::Chi => 1,
            Exponent::Both => 2,
        }
    }

    /// `θ` of the constants `c`, or an error where the exponent is not positive.
    fn theta(&self, c: &[f64; 8]) -> Result<DVector<f64>, String> {
        let (u, chi) = (c[4], c[5]);
        let ln = |n: f64, at: f64| {
            if n > 0.0 {
                Ok(n.ln())
            } else {
                Err(format!("the start has a non-positive exponent upsilon - chi p = {n} at p = {at} MPa; give a start that keeps it positive (--fix upsilon=…)"))
            }
        };
        let mut th = Vec::new();
        match self.exponent {
            Exponent::Fixed => {}
            Exponent::Upsilon => th.push(ln(u - chi * self.p_star(chi), self.p_star(chi))?),
            Exponent::Chi => th.push(chi),
            Exponent::Both => {
                th.push(ln(u - chi * self.p_lo, self.p_lo)?);
                th.push(ln(u - chi * self.p_hi, self.p_hi)?);
            }
        }
        th.extend(self.linear.iter().map(|&k| c[k]));
        Ok(DVector::from_vec(th))
    }

    /// The constants of `θ`, and `dc/dθ` (8 × len θ).
    fn constants(&self, th: &DVector<f64>) -> ([f64; 8], DMatrix<f64>) {
        let mut c = self.base;
        let mut d = DMatrix::zeros(8, th.len());
        match self.exponent {
            Exponent::Fixed => {}
            Exponent::Upsilon => {
                let n = th[0].exp();
                c[4] = n + c[5] * self.p_star(c[5]);
                d[(4, 0)] = n;
            }
            Exponent::Chi => {
                c[5] = th[0];
                d[(5, 0)] = 1.0;
            }
            Exponent::Both => {
                let (na, nb) = (th[0].exp(), th[1].exp());
                let w = self.p_hi - self.p_lo;
                c[5] = (na - nb) / w;
                c[4] = na + c[5] * self.p_lo;
                d[(5, 0)] = na / w;
                d[(5, 1)] = -nb / w;
                d[(4, 0)] = na * self.p_hi / w;
                d[(4, 1)] = -nb * self.p_lo / w;
            }
        }
        let off = self.n_exponent();
        for (j, &k) in self.linear.iter().enumerate() {
            c[k] = th[off + j];
            d[(k, off + j)] = 1.0;
        }
        (c, d)
    }
}

/// The least-squares problem LM sees.
struct Problem {
    points: Vec<Point>,
    map: Map,
    rate_ref: f64,
    theta: DVector<f64>,
}

impl Problem {
    /// Residuals and the Jacobian with respect to the constants (n × 8).
    fn eval(&self, c: &[f64; 8]) -> Option<(DVector<f64>, DMatrix<f64>)> {
        let k = Constants::from_array(*c);
        let mut r = DVector::zeros(self.points.len());
        let mut j = DMatrix::zeros(self.points.len(), 8);
        for (i, q) in self.points.iter().enumerate() {
            let s = k.sigma(q.eps, q.rate, q.p, self.rate_ref).ok()?;
            let g = k.gradient(q.eps, q.rate, q.p, self.rate_ref).ok()?;
            r[i] = (s - q.sigma) / q.sigma;
            for m in 0..8 {
                j[(i, m)] = g[m] / q.sigma;
            }
        }
        Some((r, j))
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for Problem {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.theta.copy_from(x);
    }

    fn params(&self) -> DVector<f64> {
        self.theta.clone()
    }

    /// Outside the model's domain (an exponent or rate factor at or below zero, an
    /// overflowing constant) a trial step gets a residual of [`OUTSIDE`] per point, so that
    /// LM rejects it and shortens its step instead of stopping.
    fn residuals(&self) -> Option<DVector<f64>> {
        let (c, _) = self.map.constants(&self.theta);
        Some(
            self.eval(&c)
                .map(|(r, _)| r)
                .unwrap_or_else(|| DVector::from_element(self.points.len(), OUTSIDE)),
        )
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let (c, d) = self.map.constants(&self.theta);
        self.eval(&c).map(|(_, j)| j * d)
    }
}

/// Parse `--fix NAME=VALUE` (or `BRANCH.NAME=VALUE`, for one branch only) into values per
/// branch; names are [`NAMES`], values in Table 1's units.
pub fn parse_fixes(fixes: &[String]) -> Result<[[Option<f64>; 8]; 2], String> {
    let mut out = [[None; 8]; 2];
    for f in fixes {
        let (key, value) = f.split_once('=').ok_or_else(|| {
            format!(
                "--fix {f}: write NAME=VALUE (NAME one of {})",
                NAMES.join(", ")
            )
        })?;
        let (branches, name) = match key.split_once('.') {
            Some(("compression", n)) => (vec![0], n),
            Some(("tension", n)) => (vec![1], n),
            Some((b, _)) => {
                return Err(format!(
                    "--fix {f}: unknown branch `{b}` (compression or tension)"
                ))
            }
            None => (vec![0, 1], key),
        };
        let k = Constants::index(name.trim()).ok_or_else(|| {
            format!(
                "--fix {f}: unknown constant `{name}` (one of {})",
                NAMES.join(", ")
            )
        })?;
        let v: f64 = value
            .trim()
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| format!("--fix {f}: `{value}` is not a finite number"))?;
        for b in branches {
            out[b][k] = Some(v);
        }
    }
    Ok(out)
}

/// Fit `branch` to those of `curves` on it, from `start`, with the constants `user` names
/// fixed at its values. Errors: no curve on the branch, too few points for the free
/// constants, a start outside the model's domain, LM failing, a rank-deficient Jacobian.
pub fn fit_branch(
    curves: &[Curve],
    branch: Branch,
    start: &Constants,
    user: &[Option<f64>; 8],
    settings: &Settings,
    strain_min: f64,
) -> Result<BranchFit, String> {
    let idx: Vec<usize> = (0..curves.len())
        .filter(|&i| curves[i].branch == branch)
        .collect();
    if idx.is_empty() {
        return Err(format!("no {branch} curve among the inputs (the branch comes from the sign of the strain: compression positive)"));
    }
    let mine: Vec<&Curve> = idx.iter().map(|&i| &curves[i]).collect();
    let held = held(&mine, user);
    let mut points = Vec::new();
    for c in &mine {
        for i in c.fitted(strain_min) {
            points.push(Point {
                eps: c.strain[i],
                sigma: c.stress_pa[i] / PA_PER_MPA,
                p: c.vacuum_pa / PA_PER_MPA,
                rate: c.rate_per_s,
            });
        }
    }
    let free = held.iter().filter(|h| **h == Held::Free).count();
    if points.len() <= free {
        let dropped: usize = mine.iter().map(|c| c.dropped(strain_min)).sum();
        let note = if dropped > 0 {
            format!("; {dropped} points beyond the floor were left out because their stress is 0 or of the opposite sign to the strain (signed data: compression positive)")
        } else {
            String::new()
        };
        return Err(format!(
            "{branch}: {} points at strains >= {strain_min} for {free} free constants: need more than {free} (more data, a lower strain floor, or --fix){note}",
            points.len()
        ));
    }
    let p_lo = points.iter().map(|q| q.p).fold(f64::INFINITY, f64::min);
    let p_hi = points.iter().map(|q| q.p).fold(f64::NEG_INFINITY, f64::max);
    let map = Map::new(start, &held, user, p_lo, p_hi);
    let theta = map.theta(&map.base).map_err(|e| format!("{branch}: {e}"))?;
    let problem = Problem {
        points,
        map,
        rate_ref: settings.rate_ref_per_s,
        theta,
    };
    if problem.residuals().is_none() {
        return Err(format!("{branch}: the start cannot be evaluated at the data (a rate factor or exponent <= 0); --fix a start inside the model's domain"));
    }
    let (problem, report) = LevenbergMarquardt::new()
        .with_ftol(1e-15)
        .with_xtol(1e-15)
        .with_gtol(1e-15)
        .with_patience(1000)
        .minimize(problem);
    if !report.termination.was_successful() {
        return Err(format!(
            "{branch}: Levenberg-Marquardt did not converge: {:?}",
            report.termination
        ));
    }
    let (c, _) = problem.map.constants(&problem.theta);
    let (r, j) = problem
        .eval(&c)
        .ok_or_else(|| format!("{branch}: the fit left the model's domain"))?;
    let cols: Vec<usize> = (0..8).filter(|&k| held[k] == Held::Free).collect();
    let jf = DMatrix::from_fn(r.len(), cols.len(), |i, m| j[(i, cols[m])]);
    let (condition, rank) = conditioning(&jf, &cols)?;
    let ssr = r.norm_squared();
    let s2 = ssr / (r.len() - cols.len()) as f64;
    let cov = (jf.transpose() * &jf)
        .try_inverse()
        .ok_or_else(|| format!("{branch}: JᵀJ is singular: the data cannot determine the free constants; fix some with --fix"))?
        * s2;
    let mut stderr = [None; 8];
    for (m, &k) in cols.iter().enumerate() {
        stderr[k] = Some(cov[(m, m)].max(0.0).sqrt());
    }
    Ok(BranchFit {
        branch,
        constants: Constants::from_array(c),
        stderr,
        held,
        objective: 0.5 * ssr,
        points: r.len(),
        evaluations: report.number_of_evaluations,
        termination: format!("{:?}", report.termination),
        condition,
        rank,
        curves: idx,
    })
}

/// The condition number and rank of `j` with its columns scaled to unit length; an error
/// naming the constants of the weakest direction when it exceeds [`MAX_CONDITION`].
fn conditioning(j: &DMatrix<f64>, cols: &[usize]) -> Result<(f64, usize), String> {
    if cols.is_empty() {
        return Ok((1.0, 0));
    }
    let mut a = j.clone();
    for (m, &k) in cols.iter().enumerate() {
        let n = a.column(m).norm();
        if n == 0.0 {
            return Err(format!(
                "the data do not depend on `{}`: fix it with --fix {}=VALUE",
                NAMES[k], NAMES[k]
            ));
        }
        a.column_mut(m).scale_mut(1.0 / n);
    }
    let svd = a.svd(false, true);
    let sv = &svd.singular_values;
    let (mut hi, mut lo, mut at) = (0.0f64, f64::INFINITY, 0);
    for (i, &s) in sv.iter().enumerate() {
        hi = hi.max(s);
        if s < lo {
            lo = s;
            at = i;
        }
    }
    let rank = sv.iter().filter(|&&s| s > 1e-10 * hi).count();
    let cond = hi / lo;
    if cond.is_nan() || cond > MAX_CONDITION {
        let v = svd.v_t.as_ref().unwrap().row(at).clone_owned();
        let names: Vec<&str> = (0..cols.len())
            .filter(|&m| v[m].abs() > 0.3)
            .map(|m| NAMES[cols[m]])
            .collect();
        return Err(format!(
            "the data cannot determine the free constants (condition number {cond:.3e} > {MAX_CONDITION:e}, rank {rank} of {}); the weak combination involves {}: fix one with --fix NAME=VALUE, or add curves at other vacuums, rates or strains",
            cols.len(),
            names.join(", ")
        ));
    }
    Ok((cond, rank))
}

/// The paper's eq. 4 for a curve: `(σ_model − σ_data)/σ_data` at strain `eps` (data
/// interpolated), or `None` outside the curve.
pub fn eq4_at(c: &Curve, k: &Constants, rate_ref: f64, eps: f64) -> Option<f64> {
    let d = c.stress_at(eps)?;
    let m = k.sigma_pa(eps, c.rate_per_s, c.vacuum_pa, rate_ref).ok()?;
    (d != 0.0).then(|| (m - d) / d)
}

/// The largest `|eq. 4|` over a curve's points at strains of at least `from` (and a
/// positive stress); `None` where there is none.
pub fn eq4_max_beyond(c: &Curve, k: &Constants, rate_ref: f64, from: f64) -> Option<f64> {
    (0..c.strain.len())
        .filter(|&i| c.strain[i] >= from && c.stress_pa[i] > 0.0)
        .filter_map(|i| {
            let m = k
                .sigma_pa(c.strain[i], c.rate_per_s, c.vacuum_pa, rate_ref)
                .ok()?;
            Some(((m - c.stress_pa[i]) / c.stress_pa[i]).abs())
        })
        .reduce(f64::max)
}

/// Which branches `jamdem fit` fits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BranchChoice {
    /// Every branch the inputs have data for.
    Present,
    /// This branch only (an error if the inputs have none).
    One(Branch),
    /// Both (an error if either has no data).
    Both,
}

/// What `jamdem fit` was asked.
#[derive(Clone, Debug)]
pub struct Request {
    /// Run folders and CSV files.
    pub inputs: Vec<PathBuf>,
    /// Which branches.
    pub branch: BranchChoice,
    /// The report folder (default: `fit/` beside the first input).
    pub out: Option<PathBuf>,
    /// `ε̇₀` \[1/s\] (default: Table 1 file's setting, 1 /s).
    pub rate_ref: Option<f64>,
    /// `--fix NAME=VALUE` strings.
    pub fix: Vec<String>,
    /// The strain floor of the fit (default [`STRAIN_MIN`]).
    pub strain_min: f64,
}

/// What `jamdem fit` did.
#[derive(Debug)]
pub struct Outcome {
    /// The report folder.
    pub dir: PathBuf,
    /// The branches fitted.
    pub fits: Vec<BranchFit>,
    /// The files written.
    pub files: Vec<PathBuf>,
    /// A short text summary for the terminal.
    pub summary: String,
    /// The plot's failure, if any (the reports are written regardless).
    pub plot_error: Option<String>,
}

/// The default report folder: `fit/` in the folder holding the first input.
pub fn default_out(first: &Path) -> PathBuf {
    let parent = first
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    parent.join("fit")
}

/// `jamdem fit`: read the inputs, fit the branches, write `fit.toml`, `fit.md`,
/// `fit_curves.csv` and (with python3 and matplotlib) `fit.png`.
pub fn run(req: &Request) -> Result<Outcome, String> {
    let curves = read_inputs(&req.inputs)?;
    if !(req.strain_min.is_finite() && req.strain_min >= 0.0) {
        return Err(format!(
            "--strain-min {}: allowed a finite strain >= 0",
            req.strain_min
        ));
    }
    let table1 = Table1::shipped();
    let mut settings = table1.settings;
    if let Some(r) = req.rate_ref {
        if !(r.is_finite() && r > 0.0) {
            return Err(format!("--rate-ref {r}: allowed a finite rate > 0 /s"));
        }
        settings.rate_ref_per_s = r;
    }
    let fixes = parse_fixes(&req.fix)?;
    let has = |b: Branch| curves.iter().any(|c| c.branch == b);
    let branches: Vec<Branch> = match req.branch {
        BranchChoice::Present => Branch::ALL.into_iter().filter(|&b| has(b)).collect(),
        BranchChoice::One(b) => vec![b],
        BranchChoice::Both => Branch::ALL.to_vec(),
    };
    let mut fits = Vec::new();
    for b in branches {
        let bi = b as usize;
        fits.push(fit_branch(
            &curves,
            b,
            table1.model().branch(b),
            &fixes[bi],
            &settings,
            req.strain_min,
        )?);
    }
    let dir = req
        .out
        .clone()
        .unwrap_or_else(|| default_out(&req.inputs[0]));
    std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let toml_text = fit_toml(&curves, &fits, &table1, &settings, req.strain_min);
    let md = fit_md(&curves, &fits, &table1, &settings, req.strain_min);
    let csv = fit_curves_csv(&curves, &fits, &settings, req.strain_min);
    let mut files = Vec::new();
    for (name, text) in [
        ("fit.toml", toml_text),
        ("fit.md", md),
        ("fit_curves.csv", csv),
    ] {
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(|e| format!("cannot write {}: {e}", p.display()))?;
        files.push(p);
    }
    let plot_error = match plot(&dir) {
        Ok(()) => {
            files.push(dir.join("fit.png"));
            None
        }
        Err(e) => Some(e),
    };
    let summary = summary(&fits, &settings);
    Ok(Outcome {
        dir,
        fits,
        files,
        summary,
        plot_error,
    })
}

fn summary(fits: &[BranchFit], settings: &Settings) -> String {
    let mut s = format!(
        "settings: rate_ref = {} /s, strain = {}, residual = relative (eq. 4 per point)\n",
        settings.rate_ref_per_s,
        settings.strain.name()
    );
    for f in fits {
        let _ = writeln!(
            s,
            "{}: {} points, objective {:.4e}, rms relative error {:.3e}, condition {:.3e}, {} evaluations",
            f.branch,
            f.points,
            f.objective,
            f.rms_relative(),
            f.condition,
            f.evaluations
        );
        for (k, v) in f.constants.to_array().iter().enumerate() {
            let _ = match (&f.held[k], f.stderr[k]) {
                (Held::Free, Some(e)) => writeln!(s, "  {:8} = {v:.6e} ± {e:.2e}", NAMES[k]),
                (Held::User, _) => writeln!(s, "  {:8} = {v:.6e} fixed (--fix)", NAMES[k]),
                (Held::Data(why), _) => writeln!(s, "  {:8} = {v:.6e} fixed ({why})", NAMES[k]),
                (Held::Free, None) => writeln!(s, "  {:8} = {v:.6e}", NAMES[k]),
            };
        }
    }
    s
}

#[derive(Serialize)]
struct FileOut {
    settings: SettingsOut,
    inputs: Vec<InputOut>,
    #[serde(skip_serializing_if = "Option::is_none")]
    compression: Option<BranchOut>,
    #[serde(skip_serializing_if = "Option::is_none")]
    tension: Option<BranchOut>,
}

#[derive(Serialize)]
struct SettingsOut {
    rate_ref_per_s: f64,
    strain: &'static str,
    residual: &'static str,
    strain_min: f64,
    start: &'static str,
    exponent_bound: &'static str,
}

#[derive(Serialize)]
struct InputOut {
    source: String,
    branch: &'static str,
    vacuum_pa: f64,
    rate_per_s: f64,
    points: usize,
    fitted: usize,
    dropped: usize,
}

#[derive(Serialize)]
struct BranchOut {
    objective: f64,
    ssr: f64,
    rms_relative: f64,
    points: usize,
    free: usize,
    evaluations: usize,
    termination: String,
    condition_number: f64,
    rank: usize,
    constants: Vec<ConstOut>,
}

#[derive(Serialize)]
struct ConstOut {
    name: &'static str,
    value: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    stderr: Option<f64>,
    fixed: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    fixed_because: Option<String>,
    table1: f64,
}

fn fit_toml(
    curves: &[Curve],
    fits: &[BranchFit],
    t: &Table1,
    s: &Settings,
    strain_min: f64,
) -> String {
    let branch_out = |b: Branch| {
        fits.iter().find(|f| f.branch == b).map(|f| BranchOut {
            objective: f.objective,
            ssr: 2.0 * f.objective,
            rms_relative: f.rms_relative(),
            points: f.points,
            free: f.held.iter().filter(|h| **h == Held::Free).count(),
            evaluations: f.evaluations,
            termination: f.termination.clone(),
            condition_number: f.condition,
            rank: f.rank,
            constants: (0..8)
                .map(|k| ConstOut {
                    name: NAMES[k],
                    value: f.constants.to_array()[k],
                    stderr: f.stderr[k],
                    fixed: f.held[k] != Held::Free,
                    fixed_because: match &f.held[k] {
                        Held::Free => None,
                        Held::User => Some("--fix".into()),
                        Held::Data(w) => Some(format!("{w} (held at Table 1's value)")),
                    },
                    table1: t.model().branch(b).to_array()[k],
                })
                .collect(),
        })
    };
    let out = FileOut {
        settings: SettingsOut {
            rate_ref_per_s: s.rate_ref_per_s,
            strain: s.strain.name(),
            residual: "relative: (model - data)/data per point at strain >= strain_min; objective = 1/2 sum r^2",
            strain_min,
            start: "Table 1 (calibration/table1.toml), --fix values in place",
            exponent_bound: "upsilon - chi p > 0 over the data's vacuums, by fitting ln(upsilon - chi p) at the lowest and highest vacuum",
        },
        inputs: curves
            .iter()
            .map(|c| InputOut {
                source: c.source.clone(),
                branch: c.branch.name(),
                vacuum_pa: c.vacuum_pa,
                rate_per_s: c.rate_per_s,
                points: c.strain.len(),
                fitted: c.fitted(strain_min).len(),
                dropped: c.dropped(strain_min),
            })
            .collect(),
        compression: branch_out(Branch::Compression),
        tension: branch_out(Branch::Tension),
    };
    let mut text = String::from("# jamdem fit: JC-p (docs/PHYSICS.md §6, eq. 3) fitted by Levenberg-Marquardt; constants in Table 1's units (MPa, 1/MPa), stderr = one standard error\n");
    text.push_str(&toml::to_string(&out).expect("the fit report serialises"));
    text
}

fn pct(v: Option<f64>) -> String {
    v.map_or("–".into(), |e| format!("{:+.2} %", 100.0 * e))
}

fn fit_md(
    curves: &[Curve],
    fits: &[BranchFit],
    t: &Table1,
    s: &Settings,
    strain_min: f64,
) -> String {
    let mut md = String::from("# JC-p fit\n\n");
    let _ = writeln!(
        md,
        "Eq. 3 of the paper (docs/PHYSICS.md §6) fitted by Levenberg–Marquardt with relative residuals `(model − data)/data` at strains ≥ {strain_min}. Settings: ε̇₀ = {} /s, ε = {} strain.\n",
        s.rate_ref_per_s,
        s.strain.name()
    );
    for f in fits {
        let t1 = t.model().branch(f.branch).to_array();
        let _ = writeln!(
            md,
            "## {}\n\n{} points from {} curve(s); objective ½Σr² = {:.4e}, rms relative error {:.3e}; condition number {:.3e} (rank {}); {} evaluations ({}).\n",
            f.branch,
            f.points,
            f.curves.len(),
            f.objective,
            f.rms_relative(),
            f.condition,
            f.rank,
            f.evaluations,
            f.termination
        );
        md.push_str("| constant | fitted | std. error | Table 1 | |\n|---|---|---|---|---|\n");
        for k in 0..8 {
            let v = f.constants.to_array()[k];
            let (err, note) = match &f.held[k] {
                Held::Free => (
                    f.stderr[k].map_or("–".into(), |e| format!("{e:.3e}")),
                    String::from("fitted"),
                ),
                Held::User => ("–".into(), "fixed (--fix)".into()),
                Held::Data(w) => ("–".into(), format!("fixed: {w}")),
            };
            let _ = writeln!(
                md,
                "| {} `{}` | {v:.6e} | {err} | {} | {note} |",
                SYMBOLS[k], NAMES[k], t1[k]
            );
        }
        md.push_str("\nEq. 4, `(model − data)/data`, per curve:\n\n| input | vacuum [kPa] | rate [1/s] | at 2 % | at 5 % | at 10 % | max \\|error\\| beyond 3 % |\n|---|---|---|---|---|---|---|\n");
        for &i in &f.curves {
            let c = &curves[i];
            let at = |e| pct(eq4_at(c, &f.constants, s.rate_ref_per_s, e));
            let max = eq4_max_beyond(c, &f.constants, s.rate_ref_per_s, 0.03)
                .map_or("–".into(), |e| format!("{:.2} %", 100.0 * e));
            let _ = writeln!(
                md,
                "| {} | {:.4} | {:.4} | {} | {} | {} | {max} |",
                c.source,
                c.vacuum_pa / 1e3,
                c.rate_per_s,
                at(0.02),
                at(0.05),
                at(0.10)
            );
        }
        md.push('\n');
    }
    md.push_str("`fit.png`: data (points) and model (lines), one colour per vacuum, tension dashed; its data are in `fit_curves.csv`.\n");
    md
}

/// `fit_curves.csv`: each curve's data points and its model line, for the plot.
fn fit_curves_csv(curves: &[Curve], fits: &[BranchFit], s: &Settings, strain_min: f64) -> String {
    let mut out = String::from("curve,branch,vacuum_pa,rate_per_s,kind,strain,stress_pa\n");
    for f in fits {
        for &i in &f.curves {
            let c = &curves[i];
            let row = |out: &mut String, kind: &str, e: f64, v: f64| {
                let _ = writeln!(
                    out,
                    "{i},{},{:e},{:e},{kind},{e:e},{v:e}",
                    c.branch, c.vacuum_pa, c.rate_per_s
                );
            };
            for k in 0..c.strain.len() {
                if c.strain[k] > 0.0 {
                    row(&mut out, "data", c.strain[k], c.stress_pa[k]);
                }
            }
            let top = c.strain.iter().copied().fold(0.0, f64::max);
            let lo = strain_min.min(top);
            for k in 0..=100 {
                let e = lo + (top - lo) * k as f64 / 100.0;
                if let Ok(v) = f
                    .constants
                    .sigma_pa(e, c.rate_per_s, c.vacuum_pa, s.rate_ref_per_s)
                {
                    row(&mut out, "model", e, v);
                }
            }
        }
    }
    out
}

/// The plotting script of `fit.png` (matplotlib).
const FIT_PLOT_PY: &str = include_str!("fit_plot.py");

/// Draw `dir/fit.png` from `dir/fit_curves.csv` with python3 and matplotlib; the error
/// says what is missing and how to get it.
pub fn plot(dir: &Path) -> Result<(), String> {
    crate::output::plot::draw(FIT_PLOT_PY, dir, "plot fit_curves.csv yourself")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curve(branch: Branch, p_pa: f64, rate: f64) -> Curve {
        let k = *Table1::shipped().model().branch(branch);
        let strain: Vec<f64> = (1..=20).map(|i| 0.005 * i as f64).collect();
        let stress_pa = strain
            .iter()
            .map(|&e| k.sigma_pa(e, rate, p_pa, 1.0).unwrap())
            .collect();
        Curve {
            source: "t".into(),
            branch,
            vacuum_pa: p_pa,
            rate_per_s: rate,
            strain,
            stress_pa,
        }
    }

    #[test]
    fn rates_a_few_per_mille_apart_are_one_rate() {
        // As DEM runs at one platen speed measure them (1.0012, 1.0025, 1.0033 /s on the
        // vacuum sweep): Ξ and μ stay fixed; a decade apart they are fitted.
        let a = curve(Branch::Compression, 1e4, 1.0012);
        let b = curve(Branch::Compression, 9e4, 1.0033);
        let h = held(&[&a, &b], &[None; 8]);
        assert_eq!(h[6], Held::Data("one distinct strain rate"));
        assert_eq!(h[7], Held::Data("one distinct strain rate"));
        let c = curve(Branch::Compression, 9e4, 10.0);
        let h = held(&[&a, &b, &c], &[None; 8]);
        assert_eq!(h.iter().filter(|h| **h == Held::Free).count(), 8, "{h:?}");
    }

    #[test]
    fn one_rate_and_one_vacuum_fix_what_they_cannot_determine() {
        let a = curve(Branch::Compression, 5e4, 1.0);
        let h = held(&[&a], &[None; 8]);
        assert_eq!(h.iter().filter(|h| **h == Held::Free).count(), 3, "{h:?}");
        assert_eq!(h[6], Held::Data("one distinct strain rate"));
        assert_eq!(h[1], Held::Data("one distinct vacuum"));
        let f = fit_branch(
            &[a],
            Branch::Compression,
            &Table1::shipped().compression,
            &[None; 8],
            &Settings::default(),
            STRAIN_MIN,
        )
        .unwrap();
        let t = Table1::shipped().compression;
        for k in [0, 2, 4] {
            // One vacuum: α + βp and the exponent fold into α, Υ; at Table 1's fixed β, χ
            // the truth is exact, so the fit returns Table 1.
            assert!(
                (f.constants.to_array()[k] / t.to_array()[k] - 1.0).abs() < 1e-8,
                "{}",
                NAMES[k]
            );
        }
    }

    #[test]
    fn the_parametrisation_maps_back_and_its_derivative_is_right() {
        let t = Table1::shipped().tension;
        let map = Map::new(&t, &[const { Held::Free }; 8], &[None; 8], 0.03, 0.09);
        let th = map.theta(&t.to_array()).unwrap();
        let (c, d) = map.constants(&th);
        for k in 0..8 {
            assert!((c[k] - t.to_array()[k]).abs() < 1e-14, "{}", NAMES[k]);
        }
        for m in 0..th.len() {
            let mut a = th.clone();
            a[m] += 1e-7;
            let (up, _) = map.constants(&a);
            a[m] -= 2e-7;
            let (dn, _) = map.constants(&a);
            for k in 0..8 {
                assert!(
                    ((up[k] - dn[k]) / 2e-7 - d[(k, m)]).abs() < 1e-6,
                    "{} / θ{m}",
                    NAMES[k]
                );
            }
        }
    }

    #[test]
    fn fixes_are_parsed_and_unknown_names_refused() {
        let f = parse_fixes(&["xi=0.1".into(), "tension.mu=-0.5".into()]).unwrap();
        assert_eq!(f[0][6], Some(0.1));
        assert_eq!(f[1][6], Some(0.1));
        assert_eq!(f[1][7], Some(-0.5));
        assert_eq!(f[0][7], None);
        let e = parse_fixes(&["zeta=1".into()]).unwrap_err();
        assert!(e.contains("zeta") && e.contains("alpha"), "{e}");
        assert!(parse_fixes(&["xi=abc".into()]).unwrap_err().contains("abc"));
        assert!(parse_fixes(&["side.xi=1".into()])
            .unwrap_err()
            .contains("side"));
    }

    #[test]
    fn interpolation_and_eq4() {
        let c = curve(Branch::Tension, 3e4, 1.0);
        let k = Table1::shipped().tension;
        assert!(eq4_at(&c, &k, 1.0, 0.05).unwrap().abs() < 1e-12);
        assert!(eq4_at(&c, &k, 1.0, 0.2).is_none());
        assert!(eq4_max_beyond(&c, &k, 1.0, 0.03).unwrap() < 1e-12);
        let mut k2 = k;
        k2.alpha += 0.001;
        assert!(eq4_at(&c, &k2, 1.0, 0.05).unwrap() > 0.0);
    }
}
