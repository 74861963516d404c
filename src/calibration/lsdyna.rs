//! `jamdem lsdyna`: the JC-p model (docs/PHYSICS.md §6) at one vacuum as an LS-DYNA
//! material card, `*MAT_PLASTICITY_COMPRESSION_TENSION` (MAT_124), with its
//! `*DEFINE_CURVE`s: the yield stress of each branch against effective plastic strain,
//! and the rate-scaling factor of each branch against strain rate.
//!
//! Units of the file: mm, s, tonne, N, MPa (stress in MPa, density in t/mm³, strain rate
//! in 1/s), a consistent set. Fields are fixed width: 10 characters on the material and
//! curve header cards, 20 on the curve point cards (the keyword manual's standard format).
//!
//! How the curves are made (stated in the file's header too):
//! - JC-p's `ε` is the engineering total strain ([`StrainMeasure::EngineeringTotal`]).
//!   MAT_124 takes yield stress against effective plastic strain, so each point at total
//!   strain `ε` goes to plastic strain `ε_p = ε − σ(ε)/E` with the card's `E`. The first
//!   point is where the elastic line `Eε` meets the JC-p curve (`ε_p = 0`, a finite stress
//!   a little above `α + βp`), so a uniaxial test of the card follows `Eε` and then JC-p.
//! - The yield curves are at the reference rate `ε̇₀` (rate factor 1); LCSRC/LCSRT scale
//!   them by `1 + (Ξ − μp) ln(ε̇/ε̇₀)`, tabulated at the given rates, with a first point at
//!   rate 0 holding the factor of the lowest rate (LS-DYNA evaluates the curve from rate
//!   0 up; the log has no value there).

use crate::calibration::jcp::{Branch, Constants, Model, Settings, StrainMeasure, Table1};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The vacuum range the command accepts \[MPa\]: the paper's tests span 0.01–0.09 MPa and
/// a vacuum cannot exceed one atmosphere by much; 0.1 MPa is the bound.
pub const VACUUM_MAX_MPA: f64 = 0.1;

/// Grain density of POM \[kg/m³\] (docs/PHYSICS.md, the grains' table).
pub const GRAIN_DENSITY_KG_M3: f64 = 1410.0;

/// Packing fraction of the paper's vacuum-packed specimen (paper §3).
pub const PACKING_FRACTION: f64 = 0.57;

/// Default bulk density of the VPP continuum \[kg/m³\]: packing fraction × grain density
/// (the sleeve's and the air's mass neglected).
pub const DENSITY_KG_M3: f64 = PACKING_FRACTION * GRAIN_DENSITY_KG_M3;

/// Default Poisson ratio of the continuum's elastic part: 0.3, a common value for dense
/// frictional granular packings under confinement; JC-p says nothing about it.
pub const POISSON: f64 = 0.3;

/// Default elastic strain at first yield in compression: `E = σ_c(ε_y)/ε_y`. 0.1 % keeps
/// the elastic range well below the strains JC-p is fitted on (`jamdem fit` leaves out
/// points below 0.5 %), so the card's curve is JC-p's from 0.1 % on.
pub const YIELD_STRAIN: f64 = 0.001;

/// Default total strains of the yield curves' points (those at or below the strain where
/// the elastic line meets the curve are left out): dense where `ε^n` bends, to 30 %.
pub const STRAINS: [f64; 20] = [
    0.002, 0.003, 0.005, 0.0075, 0.01, 0.015, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.09, 0.10,
    0.12, 0.15, 0.20, 0.25, 0.30,
];

/// Default rates of the rate-scaling curves: `ε̇₀ · 10^(k/4)`, `k = −12 … 12` (10⁻³ to 10³
/// times `ε̇₀`, four points a decade: LS-DYNA's linear interpolation between them departs
/// from the log by at most 0.041 `|Ξ − μp|`, 0.004 for Table 1; the header states it), after
/// the point at rate 0.
pub fn default_rates(rate_ref: f64) -> Vec<f64> {
    (-12..=12)
        .map(|k| rate_ref * 10f64.powf(k as f64 / 4.0))
        .collect()
}

/// kg/m³ per t/mm³.
const KG_M3_PER_T_MM3: f64 = 1e12;

/// Where the branch a `fit.toml` lacks comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OtherBranch {
    /// Refuse a file with one branch (default).
    Refuse,
    /// Take the missing branch from Table 1 (`calibration/table1.toml`, built in).
    Table1,
}

/// What `jamdem lsdyna` is asked for.
#[derive(Clone, Debug)]
pub struct Request {
    /// A `fit.toml` of `jamdem fit` or a constants file of Table 1's form.
    pub input: PathBuf,
    /// The vacuum `p` \[MPa\].
    pub vacuum_mpa: f64,
    /// Rates of the rate-scaling curves \[1/s\] (default [`default_rates`]).
    pub rates: Option<Vec<f64>>,
    /// Total strains of the yield curves (default [`STRAINS`]).
    pub strains: Option<Vec<f64>>,
    /// The keyword file to write.
    pub out: PathBuf,
    /// Where a branch missing from a `fit.toml` comes from.
    pub other_branch: OtherBranch,
    /// Bulk density \[kg/m³\] (default [`DENSITY_KG_M3`]).
    pub density_kg_m3: Option<f64>,
    /// Young's modulus \[MPa\] (default `σ_c(ε_y)/ε_y`).
    pub young_mpa: Option<f64>,
    /// `ε_y` for the default `E` (default [`YIELD_STRAIN`]).
    pub yield_strain: Option<f64>,
    /// Poisson ratio (default [`POISSON`]).
    pub poisson: Option<f64>,
    /// Material id; the curves are `1000·MID + 1 … 4`.
    pub mid: u32,
    /// PC \[MPa\] (default: a third of the compression curve's first stress).
    pub pc_mpa: Option<f64>,
    /// PT \[MPa\] (default: a third of the tension curve's first stress).
    pub pt_mpa: Option<f64>,
    /// The command line, for the header.
    pub command: String,
}

impl Request {
    /// A request with every default: `input`, `vacuum_mpa`, `out` as given.
    pub fn new(input: PathBuf, vacuum_mpa: f64, out: PathBuf) -> Request {
        Request {
            input,
            vacuum_mpa,
            rates: None,
            strains: None,
            out,
            other_branch: OtherBranch::Refuse,
            density_kg_m3: None,
            young_mpa: None,
            yield_strain: None,
            poisson: None,
            mid: 1,
            pc_mpa: None,
            pt_mpa: None,
            command: String::new(),
        }
    }
}

/// The constants the card is made from.
#[derive(Clone, Debug)]
pub struct Source {
    /// Both branches and the settings.
    pub model: Model,
    /// What the file was (for the header).
    pub kind: &'static str,
    /// A branch taken from Table 1 because the file lacked it.
    pub borrowed: Option<Branch>,
}

fn key_err(file: &str, key: &str, what: &str) -> String {
    format!("{file}: key `{key}`: {what}")
}

/// Read a `fit.toml` (from `jamdem fit`) or a constants file of Table 1's form
/// (`source`, `units`, `[settings]`, `[compression]`, `[tension]` with the eight
/// constants). A `fit.toml` with one branch is refused, naming the missing one, unless
/// `other` is [`OtherBranch::Table1`].
pub fn load_source(path: &Path, other: OtherBranch) -> Result<Source, String> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {file}: {e}"))?;
    let v: toml::Value = text
        .parse()
        .map_err(|e| format!("{file}: not a TOML file: {e}"))?;
    let top = v
        .as_table()
        .ok_or_else(|| format!("{file}: not a TOML table"))?;
    if top.contains_key("source") || top.contains_key("units") {
        let t = Table1::parse(&text, &file)?;
        return Ok(Source {
            model: t.model(),
            kind: "constants file in the form of calibration/table1.toml",
            borrowed: None,
        });
    }
    // A fit.toml: [settings] and [compression]/[tension] with [[BRANCH.constants]].
    let settings = top
        .get("settings")
        .and_then(|s| s.as_table())
        .ok_or_else(|| {
            key_err(
                &file,
                "settings",
                "missing: neither a fit.toml of `jamdem fit` (with [settings]) nor a Table 1 file (with `source`, `units`)",
            )
        })?;
    let rate_ref = settings
        .get("rate_ref_per_s")
        .and_then(|r| r.as_float())
        .ok_or_else(|| key_err(&file, "settings.rate_ref_per_s", "missing or not a number"))?;
    if !(rate_ref.is_finite() && rate_ref > 0.0) {
        return Err(key_err(
            &file,
            "settings.rate_ref_per_s",
            &format!("{rate_ref}: allowed a finite rate > 0 /s"),
        ));
    }
    let strain = settings
        .get("strain")
        .and_then(|s| s.as_str())
        .ok_or_else(|| key_err(&file, "settings.strain", "missing or not a string"))?;
    if strain != StrainMeasure::EngineeringTotal.name() {
        return Err(key_err(
            &file,
            "settings.strain",
            &format!(
                "\"{strain}\": this command knows \"{}\" only",
                StrainMeasure::EngineeringTotal.name()
            ),
        ));
    }
    let branch = |b: Branch| -> Result<Option<Constants>, String> {
        let Some(t) = top.get(b.name()) else {
            return Ok(None);
        };
        let list = t
            .get("constants")
            .and_then(|c| c.as_array())
            .ok_or_else(|| key_err(&file, &format!("{b}.constants"), "missing or not an array"))?;
        let mut vals = [None; 8];
        for (i, c) in list.iter().enumerate() {
            let key = format!("{b}.constants[{i}]");
            let name = c
                .get("name")
                .and_then(|n| n.as_str())
                .ok_or_else(|| key_err(&file, &format!("{key}.name"), "missing"))?;
            let k = Constants::index(name).ok_or_else(|| {
                key_err(
                    &file,
                    &format!("{key}.name"),
                    &format!("unknown constant \"{name}\""),
                )
            })?;
            let value = c
                .get("value")
                .and_then(|x| x.as_float().or_else(|| x.as_integer().map(|i| i as f64)));
            vals[k] = Some(value.ok_or_else(|| {
                key_err(&file, &format!("{key}.value"), "missing or not a number")
            })?);
        }
        let mut a = [0.0; 8];
        for (k, v) in vals.iter().enumerate() {
            a[k] = v.ok_or_else(|| {
                key_err(
                    &file,
                    &format!("{b}.constants"),
                    &format!(
                        "no constant named \"{}\"",
                        crate::calibration::jcp::NAMES[k]
                    ),
                )
            })?;
        }
        let c = Constants::from_array(a);
        c.check()
            .map_err(|e| key_err(&file, b.name(), &e.to_string()))?;
        Ok(Some(c))
    };
    let comp = branch(Branch::Compression)?;
    let tens = branch(Branch::Tension)?;
    let settings = Settings {
        rate_ref_per_s: rate_ref,
        strain: StrainMeasure::EngineeringTotal,
    };
    let (compression, tension, borrowed) = match (comp, tens) {
        (Some(c), Some(t)) => (c, t, None),
        (None, None) => {
            return Err(format!(
                "{file}: has neither [compression] nor [tension]: no constants to write"
            ))
        }
        (c, t) => {
            let missing = if c.is_none() {
                Branch::Compression
            } else {
                Branch::Tension
            };
            let have = if c.is_some() {
                "compression"
            } else {
                "tension"
            };
            if other == OtherBranch::Refuse {
                return Err(format!(
                    "{file}: key `{missing}` missing: this fit has the {have} branch only and MAT_124 needs both; fit both branches (`jamdem fit --branch both` on compression and tension curves) or pass `--other-branch table1` to take {missing} from Table 1"
                ));
            }
            let t1 = Table1::shipped();
            if t1.settings.rate_ref_per_s != rate_ref {
                return Err(format!(
                    "{file}: `settings.rate_ref_per_s` = {rate_ref} /s but Table 1's {missing} constants are for {} /s: cannot combine them",
                    t1.settings.rate_ref_per_s
                ));
            }
            let m = t1.model();
            (
                c.unwrap_or(m.compression),
                t.unwrap_or(m.tension),
                Some(missing),
            )
        }
    };
    Ok(Source {
        model: Model {
            compression,
            tension,
            settings,
        },
        kind: "fit.toml of `jamdem fit`",
        borrowed,
    })
}

/// A real number in `width` characters, right-aligned, with at least one blank column
/// before it: `0.0` for zero, otherwise the scientific form (`E`, a signed two- or
/// three-digit exponent) with as many mantissa decimals as fit in `width − 1`
/// characters (at most 15).
pub fn real(v: f64, width: usize) -> String {
    if v == 0.0 {
        return format!("{:>width$}", "0.0");
    }
    for d in (0..=15).rev() {
        let s = format!("{v:.d$e}");
        let (m, e) = s.split_once('e').expect("Rust's {:e} has an exponent");
        let e: i32 = e.parse().expect("an integer exponent");
        let m = if d == 0 {
            format!("{m}.")
        } else {
            m.to_string()
        };
        let out = format!("{m}E{}{:02}", if e < 0 { '-' } else { '+' }, e.abs());
        if out.len() < width {
            return format!("{out:>width$}");
        }
    }
    panic!("{v} does not fit in {width} characters")
}

/// A real on a 10-character material or curve-header field: 3 mantissa decimals for a
/// positive number with a two-digit exponent (4 significant digits, relative rounding
/// ≤ 5e-4), 2 for a negative one.
pub fn real10(v: f64) -> String {
    real(v, 10)
}

/// A real on a 20-character curve point field: 13 mantissa decimals for a positive
/// number (14 significant digits), 12 for a negative one: relative rounding ≤ 5e-13.
pub fn real20(v: f64) -> String {
    real(v, 20)
}

/// The value a 10-character field holds once written (what LS-DYNA reads back).
pub fn as_written10(v: f64) -> f64 {
    real10(v).trim().parse().expect("a written real parses")
}

/// One `*DEFINE_CURVE_TITLE`.
#[derive(Clone, Debug, PartialEq)]
pub struct CurveOut {
    /// LCID.
    pub lcid: u32,
    /// The title line (at most 80 characters, no comma: a comma makes a card line free
    /// format for LS-DYNA).
    pub title: String,
    /// What the abscissa and ordinate are, for the comment line.
    pub axes: (&'static str, &'static str),
    /// Abscissa values.
    pub a: Vec<f64>,
    /// Ordinate values.
    pub o: Vec<f64>,
    /// The total strain each yield-curve point came from (empty for rate curves).
    pub total_strain: Vec<f64>,
}

/// The card's values, before writing.
#[derive(Clone, Debug)]
pub struct Card {
    /// MID.
    pub mid: u32,
    /// RO \[t/mm³\].
    pub ro: f64,
    /// E \[MPa\] (as written).
    pub e: f64,
    /// PR.
    pub pr: f64,
    /// PC \[MPa\].
    pub pc: f64,
    /// PT \[MPa\].
    pub pt: f64,
    /// The compression and tension yield curves, then their rate-scaling curves.
    pub curves: [CurveOut; 4],
    /// The header's comment lines (without the `$`).
    pub header: Vec<String>,
}

fn positive(what: &str, v: f64) -> Result<f64, String> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{what} = {v}: must be a finite number > 0"))
    }
}

/// The total strain `ε* > 0` where the elastic line `Eε` meets the curve `σ(ε)`: the
/// first sign change of `Eε − σ(ε)` on a log grid from 1e-9 to 1, then bisection to the
/// last bit.
fn first_yield(c: &Constants, p: f64, rate_ref: f64, e: f64) -> Result<f64, String> {
    let g = |x: f64| -> Result<f64, String> {
        Ok(e * x
            - c.sigma(x, rate_ref, p, rate_ref)
                .map_err(|e| e.to_string())?)
    };
    let mut lo = 0.0;
    let mut hi = None;
    for k in 0..=360 {
        let x = 10f64.powf(-9.0 + k as f64 / 40.0);
        if g(x)? >= 0.0 {
            hi = Some(x);
            break;
        }
        lo = x;
    }
    let mut hi = hi.ok_or_else(|| {
        format!("E = {e} MPa: the elastic line E·eps stays below the yield curve up to eps = 1; give a larger --young")
    })?;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if g(mid)? >= 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Ok(hi)
}

/// Refuse constants whose yield stress at zero strain, `α + βp`, is not positive at `p`.
fn initial_yield(branch: Branch, c: &Constants, p: f64) -> Result<f64, String> {
    let s0 = c.alpha + c.beta * p;
    if s0 <= 0.0 {
        return Err(format!(
            "{branch}: the yield stress at zero strain alpha + beta p = {s0} MPa at p = {p} MPa is not positive; MAT_124 needs a positive initial yield stress (these constants do not give one at this vacuum)"
        ));
    }
    Ok(s0)
}

/// The yield curve of `branch` at vacuum `p`: `(ε_p, σ, ε)` per point, the first at
/// `ε_p = 0`.
#[allow(clippy::type_complexity)]
fn yield_curve(
    branch: Branch,
    c: &Constants,
    p: f64,
    rate_ref: f64,
    e: f64,
    strains: &[f64],
) -> Result<(Vec<f64>, Vec<f64>, Vec<f64>), String> {
    initial_yield(branch, c, p)?;
    let eps0 = first_yield(c, p, rate_ref, e).map_err(|m| format!("{branch}: {m}"))?;
    let sig = |x: f64| c.sigma(x, rate_ref, p, rate_ref).map_err(|e| e.to_string());
    let (mut ep, mut s, mut tot) = (vec![0.0], vec![sig(eps0)?], vec![eps0]);
    for &x in strains.iter().filter(|&&x| x > eps0) {
        let sx = sig(x)?;
        let px = x - sx / e;
        if px <= *ep.last().expect("one point") {
            return Err(format!(
                "{branch}: the plastic strain eps - sigma/E does not grow at eps = {x} (E = {e} MPa is below the curve's slope there); give a larger --young"
            ));
        }
        if sx <= 0.0 {
            return Err(format!(
                "{branch}: yield stress {sx} MPa at eps = {x} is not positive"
            ));
        }
        ep.push(px);
        s.push(sx);
        tot.push(x);
    }
    if ep.len() < 2 {
        return Err(format!(
            "{branch}: no strain of --strains lies above the first yield at eps = {eps0:.4e}: the curve would have one point"
        ));
    }
    Ok((ep, s, tot))
}

/// A curve title as a card takes it: commas out (they would make the line free format),
/// cut to 80 characters.
fn title(t: String) -> String {
    t.replace(',', ";").chars().take(80).collect()
}

/// The rates of the rate curves and the total strains of the yield curves, checked,
/// sorted and without repeats (the defaults where `req` gives none).
fn rates_and_strains(req: &Request, rate_ref: f64) -> Result<(Vec<f64>, Vec<f64>), String> {
    let mut rates = match &req.rates {
        Some(r) => r.clone(),
        None => default_rates(rate_ref),
    };
    if rates.is_empty() {
        return Err("--rates: give at least one rate".into());
    }
    for &r in &rates {
        if !(r.is_finite() && r > 0.0) {
            return Err(format!(
                "--rates: rate {r} /s: each rate must be a finite number > 0 /s (rate 0 is added by the command)"
            ));
        }
    }
    rates.sort_by(f64::total_cmp);
    rates.dedup();
    let mut strains = req.strains.clone().unwrap_or_else(|| STRAINS.to_vec());
    for &x in &strains {
        if !(x.is_finite() && x > 0.0 && x < 1.0) {
            return Err(format!(
                "--strains: strain {x}: each must be a total strain in (0, 1)"
            ));
        }
    }
    strains.sort_by(f64::total_cmp);
    strains.dedup();
    Ok((rates, strains))
}

/// The two rate-scaling curves (compression, tension) at vacuum `p` [MPa] over `rates`,
/// ids `base + 3` and `base + 4`, and how far LS-DYNA's linear interpolation between
/// the tabulated rates departs from the logarithm.
fn rate_curves(
    m: &Model,
    p: f64,
    rates: &[f64],
    base: u32,
) -> Result<(Vec<CurveOut>, f64), String> {
    let rate_ref = m.settings.rate_ref_per_s;
    let mut rate_curves = Vec::new();
    for (i, b) in Branch::ALL.into_iter().enumerate() {
        let c = m.branch(b);
        let mut a = vec![0.0];
        let mut o = vec![];
        for &r in rates {
            // The factor of jcp.rs's eq. 3 (its `Terms`, the strain is immaterial).
            let t = c
                .terms(0.05, r, p, rate_ref)
                .map_err(|e| format!("{b} rate factor: {e}"))?;
            o.push(t.rate_factor);
            a.push(r);
        }
        o.insert(0, o[0]);
        rate_curves.push(CurveOut {
            lcid: base + 3 + i as u32,
            title: title(format!(
                "jamdem JC-p {b} yield scale factor vs strain rate [1/s] at p {p} MPa"
            )),
            axes: ("strain rate [1/s]", "yield stress factor [-]"),
            a,
            o,
            total_strain: vec![],
        });
    }
    // How far LS-DYNA's linear interpolation between the tabulated rates departs from
    // the log (sampled at 64 points an interval; rates above the first).
    let mut interp_err: f64 = 0.0;
    for (b, rc) in Branch::ALL.into_iter().zip(&rate_curves) {
        let k = m.branch(b).xi - m.branch(b).mu * p;
        for i in 1..rc.a.len() - 1 {
            let (r0, r1, f0, f1) = (rc.a[i], rc.a[i + 1], rc.o[i], rc.o[i + 1]);
            for j in 1..64 {
                let t = j as f64 / 64.0;
                let exact = 1.0 + k * ((r0 + t * (r1 - r0)) / rate_ref).ln();
                interp_err = interp_err.max((f0 + t * (f1 - f0) - exact).abs());
            }
        }
    }
    Ok((rate_curves, interp_err))
}

/// Build the card from `src` as `req` asks.
pub fn build(src: &Source, req: &Request) -> Result<Card, String> {
    let p = req.vacuum_mpa;
    if !(p.is_finite() && (0.0..=VACUUM_MAX_MPA).contains(&p)) {
        return Err(format!(
            "--vacuum {p} MPa: allowed 0 to {VACUUM_MAX_MPA} MPa (the vacuum, in MPa: 0.05 for 50 kPa)"
        ));
    }
    let m = &src.model;
    let rate_ref = m.settings.rate_ref_per_s;
    for b in Branch::ALL {
        let c = m.branch(b);
        let n = c.upsilon - c.chi * p;
        if n <= 0.0 {
            return Err(format!(
                "{b}: the exponent upsilon - chi p = {n} at p = {p} MPa is not positive: JC-p has no hardening curve at this vacuum"
            ));
        }
        initial_yield(b, c, p)?;
    }
    let (rates, strains) = rates_and_strains(req, rate_ref)?;
    let density = positive(
        "--density [kg/m^3]",
        req.density_kg_m3.unwrap_or(DENSITY_KG_M3),
    )?;
    let pr = req.poisson.unwrap_or(POISSON);
    if !(pr.is_finite() && (0.0..0.5).contains(&pr)) {
        return Err(format!("--poisson {pr}: allowed 0 <= nu < 0.5"));
    }
    let ey = positive("--yield-strain", req.yield_strain.unwrap_or(YIELD_STRAIN))?;
    let young_note;
    let e = match req.young_mpa {
        Some(e) => {
            young_note = "given (--young)".to_string();
            positive("--young [MPa]", e)?
        }
        None => {
            let s = m
                .compression
                .sigma(ey, rate_ref, p, rate_ref)
                .map_err(|e| format!("compression: {e}"))?;
            young_note = format!(
                "sigma_c(eps_y)/eps_y, eps_y = {ey}: the compression curve reached at {ey} elastic strain"
            );
            positive(
                "E = sigma_c(eps_y)/eps_y [MPa] (the compression curve falls below 0 there; give --young)",
                s / ey,
            )?
        }
    };
    let e = as_written10(e);
    let ro = as_written10(density / KG_M3_PER_T_MM3);
    let pr = as_written10(pr);
    let base = 1000 * req.mid;
    let mut yield_curves = Vec::new();
    for (i, b) in Branch::ALL.into_iter().enumerate() {
        let (a, o, tot) = yield_curve(b, m.branch(b), p, rate_ref, e, &strains)?;
        yield_curves.push(CurveOut {
            lcid: base + 1 + i as u32,
            title: title(format!(
                "jamdem JC-p {b} yield stress [MPa] vs eff. plastic strain at p {p} MPa"
            )),
            axes: ("eff. plastic strain", "yield stress [MPa]"),
            a,
            o,
            total_strain: tot,
        });
    }
    let (rate_curves, interp_err) = rate_curves(m, p, &rates, base)?;
    let pc = match req.pc_mpa {
        Some(v) => positive("--pc [MPa]", v)?,
        None => yield_curves[0].o[0] / 3.0,
    };
    let pt = match req.pt_mpa {
        Some(v) => positive("--pt [MPa]", v)?,
        None => yield_curves[1].o[0] / 3.0,
    };
    let (pc, pt) = (as_written10(pc), as_written10(pt));
    let [yc, yt] = <[CurveOut; 2]>::try_from(yield_curves).expect("two yield curves");
    let [rc, rt] = <[CurveOut; 2]>::try_from(rate_curves).expect("two rate curves");

    // The header: one paragraph per entry, wrapped to 80 columns by `render`.
    let mut h = Vec::new();
    let mut line = |s: String| h.push(s);
    line("Made by `jamdem lsdyna` (src/calibration/lsdyna.rs, README \"Calibration\"): the paper's JC-p model (docs/PHYSICS.md section 6, eq. 3) at one vacuum as LS-DYNA MAT_124 with its curves.".into());
    if !req.command.is_empty() {
        line(format!("Command: {}", req.command));
    }
    line(format!("Source: {} ({}).", req.input.display(), src.kind));
    if let Some(b) = src.borrowed {
        line(format!(
            "  Its {b} branch was missing: taken from Table 1 (calibration/table1.toml, --other-branch table1)."
        ));
    }
    line(format!(
        "Vacuum p = {p} MPa; reference rate eps0_dot = {rate_ref} /s; JC-p strain measure: {} (engineering total strain).",
        m.settings.strain.name()
    ));
    line("Units: mm, s, tonne, N, MPa (stress MPa, density t/mm^3, strain rate 1/s).".into());
    for (b, c) in [("compression", &m.compression), ("tension", &m.tension)] {
        let a = c.to_array();
        line(format!(
            "JC-p {b} [MPa, 1/MPa]: alpha {} beta {} psi {} gamma {} upsilon {} chi {} xi {} mu {}",
            a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7]
        ));
    }
    line(format!(
        "RO = {density:.1} kg/m^3{}: the VPP bulk; default {PACKING_FRACTION} x {GRAIN_DENSITY_KG_M3} kg/m^3 (the paper's packing fraction times POM's density).",
        if req.density_kg_m3.is_some() { " (--density)" } else { "" }
    ));
    line(format!("E = {e} MPa: {young_note}."));
    line(format!(
        "PR = {pr}{}: not given by JC-p; default 0.3, a dense granular packing's value.",
        if req.poisson.is_some() {
            " (--poisson)"
        } else {
            ""
        }
    ));
    line("Yield curves (LCIDC, LCIDT), at eps0_dot: a point at total strain eps has the abscissa eps_p = eps - sigma(eps)/E (JC-p's eps is total strain); the first point, eps_p = 0, is where E*eps meets sigma(eps), so a uniaxial test follows E*eps, then JC-p.".into());
    line(format!(
        "  First points at total strain: compression {:.6e}, tension {:.6e}. Beyond the last point LS-DYNA extrapolates; Table 1 was fitted to 10 % (compression) and 5 % (tension).",
        yc.total_strain[0], yt.total_strain[0]
    ));
    line("Stress and strain are JC-p's engineering measures, written as they are: no conversion to true stress and logarithmic strain (about 5 % apart at 10 % strain).".into());
    line(format!("Rate curves (LCSRC, LCSRT): the factor 1 + (xi - mu p) ln(rate/eps0_dot) against the effective strain rate [1/s]; the point at rate 0 holds the lowest rate's factor. Linear interpolation between the tabulated rates (LS-DYNA's) departs from the formula by at most {interp_err:.2e}. SRFLAG = 0: total strain rate (JC-p's rate is the test's total rate). C = P = 0: no Cowper-Symonds term, the rate effect is in LCSRC/LCSRT."));
    line(format!(
        "PC = {pc}, PT = {pt} MPa{}: by default the mean stress (pressure) of a uniaxial test at first yield, sigma/3, so uniaxial tests use one branch from first yield on, as JC-p picks the branch by the sign of I_sigma; between -PT and PC LS-DYNA interpolates the two curves.",
        if req.pc_mpa.is_some() || req.pt_mpa.is_some() {
            " (given)"
        } else {
            ""
        }
    ));
    line("FAIL = 0, TDEL = 0, LCFAIL = 0, PCUTF = 0, K = 0: no failure, no element deletion, no pressure cut-off, no viscoelastic part; EC = 0, RPCT = 0: one modulus E.".into());
    line("Fields: 10 characters (4 significant digits) on the material and curve header cards, 20 (14 significant digits, 13 if negative) on the curve points, each with a blank column before it; the curves are made with E as written here.".into());
    line("Use: *INCLUDE this file in a deck and give the PART this MID; no curve id may clash with the deck's (--mid moves them).".into());

    Ok(Card {
        mid: req.mid,
        ro,
        e,
        pr,
        pc,
        pt,
        curves: [yc, yt, rc, rt],
        header: h,
    })
}

/// `text` in lines of at most `width` characters, broken at spaces (a longer word stays
/// whole); the continuation lines indented by two spaces more than the first.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let lead = &text[..text.len() - text.trim_start().len()];
    let mut out = Vec::new();
    let mut cur = lead.to_string();
    let mut empty = true;
    for word in text.split_whitespace() {
        if !empty && cur.chars().count() + 1 + word.chars().count() > width {
            out.push(std::mem::take(&mut cur));
            cur = format!("{lead}  ");
            empty = true;
        }
        if !empty {
            cur.push(' ');
        }
        cur.push_str(word);
        empty = false;
    }
    out.push(cur);
    out
}

fn fields10(cells: &[String]) -> String {
    cells.iter().map(|c| format!("{c:>10}")).collect()
}

fn names10(names: &[&str]) -> String {
    let mut s = String::from("$");
    for (i, n) in names.iter().enumerate() {
        let w = if i == 0 { 9 } else { 10 };
        let _ = write!(s, "{n:>w$}");
    }
    s
}

/// The keyword file's text.
pub fn render(card: &Card) -> String {
    let mut s = String::from("*KEYWORD\n");
    for l in &card.header {
        for w in wrap(l, 78) {
            let _ = writeln!(s, "$ {w}");
        }
    }
    let [yc, yt, rc, rt] = &card.curves;
    let i = |v: u32| v.to_string();
    s.push_str("*MAT_PLASTICITY_COMPRESSION_TENSION\n");
    s.push_str(&names10(&[
        "MID", "RO", "E", "PR", "C", "P", "FAIL", "TDEL",
    ]));
    s.push('\n');
    s.push_str(&fields10(&[
        i(card.mid),
        real10(card.ro),
        real10(card.e),
        real10(card.pr),
        real10(0.0),
        real10(0.0),
        real10(0.0),
        real10(0.0),
    ]));
    s.push('\n');
    s.push_str(&names10(&[
        "LCIDC", "LCIDT", "LCSRC", "LCSRT", "SRFLAG", "LCFAIL", "EC", "RPCT",
    ]));
    s.push('\n');
    s.push_str(&fields10(&[
        i(yc.lcid),
        i(yt.lcid),
        i(rc.lcid),
        i(rt.lcid),
        real10(0.0),
        i(0),
        real10(0.0),
        real10(0.0),
    ]));
    s.push('\n');
    s.push_str(&names10(&["PC", "PT", "PCUTC", "PCUTT", "PCUTF"]));
    s.push('\n');
    s.push_str(&fields10(&[
        real10(card.pc),
        real10(card.pt),
        real10(0.0),
        real10(0.0),
        real10(0.0),
    ]));
    s.push('\n');
    s.push_str(&names10(&["K"]));
    s.push('\n');
    s.push_str(&fields10(&[real10(0.0)]));
    s.push('\n');
    for c in &card.curves {
        s.push_str("*DEFINE_CURVE_TITLE\n");
        let _ = writeln!(s, "{}", c.title);
        s.push_str(&names10(&[
            "LCID", "SIDR", "SFA", "SFO", "OFFA", "OFFO", "DATTYP", "LCINT",
        ]));
        s.push('\n');
        s.push_str(&fields10(&[
            i(c.lcid),
            i(0),
            real10(1.0),
            real10(1.0),
            real10(0.0),
            real10(0.0),
            i(0),
            i(0),
        ]));
        s.push('\n');
        let _ = writeln!(s, "${:>19}{:>20}", c.axes.0, c.axes.1);
        for (a, o) in c.a.iter().zip(&c.o) {
            let _ = writeln!(s, "{}{}", real20(*a), real20(*o));
        }
    }
    s.push_str("*END\n");
    s
}

/// What `jamdem lsdyna` did.
#[derive(Debug)]
pub struct Outcome {
    /// The file written.
    pub out: PathBuf,
    /// The card.
    pub card: Card,
    /// A few lines for the terminal.
    pub summary: String,
}

/// `jamdem lsdyna`: read the constants, build the card, write the file.
pub fn run(req: &Request) -> Result<Outcome, String> {
    let src = load_source(&req.input, req.other_branch)?;
    let card = build(&src, req)?;
    let text = render(&card);
    std::fs::write(&req.out, text)
        .map_err(|e| format!("cannot write {}: {e}", req.out.display()))?;
    let mut summary = String::new();
    let _ = writeln!(
        summary,
        "MAT_124 (MID {}) at p = {} MPa: E = {} MPa, RO = {} t/mm^3, PR = {}, PC = {} MPa, PT = {} MPa",
        card.mid, req.vacuum_mpa, card.e, card.ro, card.pr, card.pc, card.pt
    );
    for c in &card.curves {
        let _ = writeln!(
            summary,
            "  curve {}: {} points, {}",
            c.lcid,
            c.a.len(),
            c.title
        );
    }
    if let Some(b) = src.borrowed {
        let _ = writeln!(
            summary,
            "  {b} branch taken from Table 1 (--other-branch table1)"
        );
    }
    Ok(Outcome {
        out: req.out.clone(),
        card,
        summary,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table1_source() -> Source {
        Source {
            model: Table1::shipped().model(),
            kind: "test",
            borrowed: None,
        }
    }

    #[test]
    fn reals_fill_their_fields() {
        assert_eq!(real10(0.0), "       0.0");
        assert_eq!(real10(8.037e-10), " 8.037E-10");
        assert_eq!(real10(-8.037e-10), " -8.04E-10");
        assert_eq!(real10(1.0), " 1.000E+00");
        assert_eq!(real10(1e100), " 1.00E+100");
        assert_eq!(real20(0.0426), " 4.2600000000000E-02");
        assert_eq!(real20(-1.0 / 3.0), " -3.333333333333E-01");
        // Rounding that carries into the exponent.
        assert_eq!(real10(9.99996e-3), " 1.000E-02");
        for v in [1.0 / 3.0, 2.5e-7, 7.0e12, -0.125] {
            for w in [10, 20] {
                let s = real(v, w);
                assert_eq!(s.len(), w, "{s}");
                let back: f64 = s.trim().parse().unwrap();
                assert!(s.starts_with(' '), "{s}");
                let tol = if w == 10 { 5e-3 } else { 5e-13 };
                assert!((back - v).abs() <= tol * v.abs(), "{s} vs {v}");
            }
        }
    }

    #[test]
    fn the_curves_follow_jcp_and_start_at_zero_plastic_strain() {
        let src = table1_source();
        let req = Request::new("t.toml".into(), 0.05, "o.k".into());
        let card = build(&src, &req).unwrap();
        let m = &src.model;
        for (k, b) in Branch::ALL.into_iter().enumerate() {
            let c = &card.curves[k];
            assert_eq!(c.a[0], 0.0);
            // The first point lies on the elastic line and on the curve.
            let s0 = c.o[0];
            let e0 = c.total_strain[0];
            assert!((card.e * e0 - s0).abs() <= 1e-12 * s0, "{b}");
            let sj = m.branch(b).sigma(e0, 1.0, 0.05, 1.0).unwrap();
            assert!((sj - s0).abs() <= 1e-12 * s0);
            assert!(s0 > m.branch(b).alpha + m.branch(b).beta * 0.05);
            for w in c.a.windows(2) {
                assert!(w[1] > w[0], "{b}: abscissa not increasing");
            }
        }
        // Default E: the compression curve at 0.1 % strain over 0.1 %.
        let e = m.compression.sigma(0.001, 1.0, 0.05, 1.0).unwrap() / 0.001;
        assert!((card.e - e).abs() <= 5e-4 * e, "{} vs {e}", card.e);
        // Rate curves: 1 at the reference rate, the lowest rate's factor at rate 0.
        let rc = &card.curves[2];
        assert_eq!(rc.a[0], 0.0);
        assert_eq!(rc.o[0], rc.o[1]);
        let at_ref = rc.a.iter().position(|&r| (r - 1.0).abs() < 1e-12).unwrap();
        assert!((rc.o[at_ref] - 1.0).abs() < 1e-15);
        let f = 1.0 + (0.0896 - 0.33 * 0.05) * (1e3f64).ln();
        assert!((rc.o.last().unwrap() - f).abs() < 1e-12);
        // The interpolation error the header states: for four rates a decade the chord of
        // ln departs from it by at most 0.041232 (by hand: the maximum of
        // ln(1 + t(q − 1)) − t ln q, q = 10^0.25, at t = (q − 1 − ln q)/((q − 1) ln q)),
        // times the compression's 0.0731 = 3.014e-3.
        let hdr = card.header.join(" ");
        assert!(hdr.contains("by at most 3.01e-3"), "{hdr}");
    }

    #[test]
    fn bad_requests_are_refused() {
        let src = table1_source();
        let mut req = Request::new("t.toml".into(), 0.2, "o.k".into());
        let e = build(&src, &req).unwrap_err();
        assert!(e.contains("--vacuum") && e.contains("0.1"), "{e}");
        req.vacuum_mpa = -0.01;
        assert!(build(&src, &req).unwrap_err().contains("--vacuum"));
        req.vacuum_mpa = 0.05;
        req.rates = Some(vec![1.0, 0.0]);
        let e = build(&src, &req).unwrap_err();
        assert!(e.contains("--rates") && e.contains("> 0"), "{e}");
        req.rates = Some(vec![1e-9]);
        let e = build(&src, &req).unwrap_err();
        assert!(e.contains("rate factor"), "{e}");
        req.rates = None;
        // An exponent upsilon - chi p <= 0 inside the vacuum range.
        let mut s2 = src.clone();
        s2.model.compression.chi = 20.0;
        let e = build(&s2, &req).unwrap_err();
        assert!(e.contains("exponent") && e.contains("compression"), "{e}");
        // A negative initial yield stress (as a fit may give).
        let mut s3 = src.clone();
        s3.model.tension.alpha = -0.1;
        let e = build(&s3, &req).unwrap_err();
        assert!(e.contains("tension") && e.contains("alpha + beta p"), "{e}");
        // E below the curve's slope.
        req.young_mpa = Some(1.0);
        let e = build(&src, &req).unwrap_err();
        assert!(e.contains("--young"), "{e}");
    }
}
