//! The paper's continuum model JC-p (docs/PHYSICS.md §6, eq. 2–3): the yield stress of
//! each branch as a function of strain, strain rate and vacuum, the yield function, and
//! Table 1 (`calibration/table1.toml`).
//!
//! Units are the paper's inside this module: the vacuum `p` and the stress `σ` in MPa,
//! strain rates in 1/s. The `_pa` functions convert at the edges for curves in Pa.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::Path;

/// Pa per MPa.
pub const PA_PER_MPA: f64 = 1e6;

/// The two branches of the yield surface.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Branch {
    /// `σ_y−`, where the first stress invariant `I_σ < 0`.
    Compression,
    /// `σ_y+`, where `I_σ > 0`.
    Tension,
}

impl Branch {
    /// Both branches, compression first.
    pub const ALL: [Branch; 2] = [Branch::Compression, Branch::Tension];

    /// The name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Branch::Compression => "compression",
            Branch::Tension => "tension",
        }
    }
}

impl fmt::Display for Branch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The strain `ε` of eq. 3. The paper does not say (docs/PHYSICS.md §6); its Fig. 13
/// compares with engineering stress–strain curves, hence the default.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StrainMeasure {
    /// The engineering (total) axial strain `ΔL/L_ref`, as `stress_strain.csv`'s
    /// `strain_axial` (default).
    #[default]
    EngineeringTotal,
}

impl StrainMeasure {
    /// The name used in files.
    pub fn name(self) -> &'static str {
        match self {
            StrainMeasure::EngineeringTotal => "engineering_total",
        }
    }
}

/// The model's settings that the paper leaves open; every report states them.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Settings {
    /// Reference strain rate `ε̇₀` \[1/s\]. Default 1 /s: the loading rate of the shipped
    /// VPP scenes (100 mm/s on the 100 mm sample), so the rate factor is 1 on them.
    pub rate_ref_per_s: f64,
    /// What `ε` is (default: engineering total strain).
    pub strain: StrainMeasure,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            rate_ref_per_s: 1.0,
            strain: StrainMeasure::EngineeringTotal,
        }
    }
}

/// The eight constants of one branch, in the paper's units: `α`, `Ψ` \[MPa\]; `β`, `γ`,
/// `Υ`, `Ξ` \[-\]; `χ`, `μ` \[1/MPa\].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Constants {
    /// `α` \[MPa\]: the yield stress at zero strain and vacuum.
    pub alpha: f64,
    /// `β` \[-\]: its growth with the vacuum.
    pub beta: f64,
    /// `Ψ` \[MPa\]: the hardening modulus at zero vacuum.
    pub psi: f64,
    /// `γ` \[-\]: its growth with the vacuum.
    pub gamma: f64,
    /// `Υ` \[-\]: the hardening exponent at zero vacuum.
    pub upsilon: f64,
    /// `χ` \[1/MPa\]: the fall of the exponent with the vacuum.
    pub chi: f64,
    /// `Ξ` \[-\]: the rate sensitivity at zero vacuum.
    pub xi: f64,
    /// `μ` \[1/MPa\]: the fall of the rate sensitivity with the vacuum.
    pub mu: f64,
}

/// The constants' names in the order of [`Constants::to_array`] (file keys and `--fix`
/// names).
pub const NAMES: [&str; 8] = [
    "alpha", "beta", "psi", "gamma", "upsilon", "chi", "xi", "mu",
];

/// The constants' symbols, in the order of [`NAMES`].
pub const SYMBOLS: [&str; 8] = ["α", "β", "Ψ", "γ", "Υ", "χ", "Ξ", "μ"];

/// Why eq. 3 cannot be evaluated.
#[derive(Clone, Debug, PartialEq)]
pub enum ModelError {
    /// A constant is NaN or infinite.
    Constant {
        /// Its name ([`NAMES`]).
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// An argument is outside its range.
    Argument {
        /// What it is (`strain`, `strain rate`, …).
        what: &'static str,
        /// Its value.
        value: f64,
        /// The range allowed.
        allowed: &'static str,
    },
    /// The hardening exponent `Υ − χp` is not positive at this vacuum.
    Exponent {
        /// The vacuum \[MPa\].
        p: f64,
        /// `Υ − χp`.
        value: f64,
    },
    /// The rate factor `1 + (Ξ − μp) ln(ε̇/ε̇₀)` is not positive.
    RateFactor {
        /// The vacuum \[MPa\].
        p: f64,
        /// The strain rate \[1/s\].
        rate: f64,
        /// The factor.
        value: f64,
    },
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ModelError::Constant { name, value } => {
                write!(f, "JC-p constant `{name}` = {value}: must be a finite number")
            }
            ModelError::Argument {
                what,
                value,
                allowed,
            } => write!(f, "JC-p {what} = {value:e}: allowed {allowed}"),
            ModelError::Exponent { p, value } => write!(
                f,
                "JC-p exponent upsilon - chi p = {value} at p = {p} MPa: must be > 0 (a power of the strain that grows with it)"
            ),
            ModelError::RateFactor { p, rate, value } => write!(
                f,
                "JC-p rate factor 1 + (xi - mu p) ln(rate/rate_ref) = {value} at p = {p} MPa, rate = {rate:e} /s: must be > 0"
            ),
        }
    }
}

impl std::error::Error for ModelError {}

/// The parts of eq. 3 at one point, shared by the value and its derivatives.
#[derive(Clone, Copy, Debug)]
pub struct Terms {
    /// `α + βp + (Ψ + γp) ε^n` \[MPa\].
    pub quasi_static: f64,
    /// `ε^n`, `n = Υ − χp`.
    pub power: f64,
    /// `ln ε` (0 where `ε = 0`: there the power's derivatives vanish).
    pub ln_strain: f64,
    /// `Ψ + γp` \[MPa\].
    pub modulus: f64,
    /// `ln(ε̇/ε̇₀)`.
    pub ln_rate: f64,
    /// `1 + (Ξ − μp) ln(ε̇/ε̇₀)`.
    pub rate_factor: f64,
}

impl Constants {
    /// The constants as an array in the order of [`NAMES`].
    pub fn to_array(&self) -> [f64; 8] {
        [
            self.alpha,
            self.beta,
            self.psi,
            self.gamma,
            self.upsilon,
            self.chi,
            self.xi,
            self.mu,
        ]
    }

    /// The constants from an array in the order of [`NAMES`].
    pub fn from_array(a: [f64; 8]) -> Constants {
        Constants {
            alpha: a[0],
            beta: a[1],
            psi: a[2],
            gamma: a[3],
            upsilon: a[4],
            chi: a[5],
            xi: a[6],
            mu: a[7],
        }
    }

    /// The index of a constant's name in [`NAMES`].
    pub fn index(name: &str) -> Option<usize> {
        NAMES.iter().position(|n| *n == name)
    }

    /// Refuse NaN or infinite constants, naming the first.
    pub fn check(&self) -> Result<(), ModelError> {
        for (name, value) in NAMES.iter().zip(self.to_array()) {
            if !value.is_finite() {
                return Err(ModelError::Constant { name, value });
            }
        }
        Ok(())
    }

    /// The parts of eq. 3 at strain `eps` \[-\], rate `rate` \[1/s\], vacuum `p` \[MPa\], with
    /// reference rate `rate_ref` \[1/s\]. Refuses bad constants, `ε < 0` (a negative base
    /// of the power), `ε̇ ≤ 0`, `ε̇₀ ≤ 0`, `p < 0`, a non-positive exponent or rate factor.
    pub fn terms(&self, eps: f64, rate: f64, p: f64, rate_ref: f64) -> Result<Terms, ModelError> {
        self.check()?;
        let arg = |what, value: f64, ok: bool, allowed| {
            if ok {
                Ok(())
            } else {
                Err(ModelError::Argument {
                    what,
                    value,
                    allowed,
                })
            }
        };
        arg(
            "strain",
            eps,
            eps.is_finite() && eps >= 0.0,
            "a finite strain magnitude >= 0 (the base of eps^(upsilon - chi p))",
        )?;
        arg(
            "strain rate",
            rate,
            rate.is_finite() && rate > 0.0,
            "> 0 /s",
        )?;
        arg(
            "reference strain rate",
            rate_ref,
            rate_ref.is_finite() && rate_ref > 0.0,
            "> 0 /s",
        )?;
        arg("vacuum", p, p.is_finite() && p >= 0.0, ">= 0 MPa")?;
        let n = self.upsilon - self.chi * p;
        if n <= 0.0 {
            return Err(ModelError::Exponent { p, value: n });
        }
        let ln_rate = (rate / rate_ref).ln();
        let rate_factor = 1.0 + (self.xi - self.mu * p) * ln_rate;
        if rate_factor <= 0.0 {
            return Err(ModelError::RateFactor {
                p,
                rate,
                value: rate_factor,
            });
        }
        let power = eps.powf(n);
        let modulus = self.psi + self.gamma * p;
        Ok(Terms {
            quasi_static: self.alpha + self.beta * p + modulus * power,
            power,
            ln_strain: if eps > 0.0 { eps.ln() } else { 0.0 },
            modulus,
            ln_rate,
            rate_factor,
        })
    }

    /// Eq. 3: the yield stress `σ` \[MPa\] at strain `eps` \[-\], rate `rate` \[1/s\],
    /// vacuum `p` \[MPa\], reference rate `rate_ref` \[1/s\] (errors as [`Constants::terms`]).
    ///
    /// ```
    /// use jamdem::calibration::jcp::Table1;
    /// let t = Table1::shipped().compression;
    /// let s = t.sigma(0.05, 1.0, 0.05, 1.0).unwrap();
    /// assert!((s - 0.22383).abs() < 1e-5);
    /// ```
    pub fn sigma(&self, eps: f64, rate: f64, p: f64, rate_ref: f64) -> Result<f64, ModelError> {
        let t = self.terms(eps, rate, p, rate_ref)?;
        Ok(t.quasi_static * t.rate_factor)
    }

    /// The derivatives of eq. 3's `σ` with respect to the constants, in the order of
    /// [`NAMES`] \[MPa per unit of each constant\].
    pub fn gradient(
        &self,
        eps: f64,
        rate: f64,
        p: f64,
        rate_ref: f64,
    ) -> Result<[f64; 8], ModelError> {
        let t = self.terms(eps, rate, p, rate_ref)?;
        let r = t.rate_factor;
        let d_n = t.modulus * t.power * t.ln_strain * r;
        Ok([
            r,
            p * r,
            t.power * r,
            p * t.power * r,
            d_n,
            -p * d_n,
            t.quasi_static * t.ln_rate,
            -p * t.quasi_static * t.ln_rate,
        ])
    }

    /// Eq. 3 with the vacuum `p_pa` and the result in Pa.
    pub fn sigma_pa(
        &self,
        eps: f64,
        rate: f64,
        p_pa: f64,
        rate_ref: f64,
    ) -> Result<f64, ModelError> {
        Ok(self.sigma(eps, rate, p_pa / PA_PER_MPA, rate_ref)? * PA_PER_MPA)
    }
}

/// The JC-p model: both branches and the settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Model {
    /// `σ_y−` \[MPa\], where `I_σ < 0`.
    pub compression: Constants,
    /// `σ_y+` \[MPa\], where `I_σ > 0`.
    pub tension: Constants,
    /// `ε̇₀` and the strain measure.
    pub settings: Settings,
}

impl Model {
    /// The constants of `branch`.
    pub fn branch(&self, branch: Branch) -> &Constants {
        match branch {
            Branch::Compression => &self.compression,
            Branch::Tension => &self.tension,
        }
    }

    /// The branch of a stress tensor `stress` (tension positive, the continuum-mechanics
    /// convention, unlike `stress_strain.csv`): tension where `I_σ = tr σ > 0`, compression
    /// where `I_σ < 0`. At `I_σ = 0` (pure shear) the paper chooses neither; this takes
    /// the tensile radius, the smaller of Table 1's, so the surface errs on the safe side.
    pub fn branch_of(stress: &[[f64; 3]; 3]) -> Branch {
        let trace = stress[0][0] + stress[1][1] + stress[2][2];
        if trace < 0.0 {
            Branch::Compression
        } else {
            Branch::Tension
        }
    }

    /// Eq. 2: `Φ = ½ s:s − σ_y²/3` \[MPa²\] for a stress `stress` \[MPa, tension positive\],
    /// with `s` its deviatoric part and `σ_y` eq. 3 of the branch [`Model::branch_of`]
    /// picks, at strain `eps`, rate `rate` \[1/s\] and vacuum `p` \[MPa\]. Under uniaxial
    /// stress `Φ = 0` where `|σ| = σ_y`.
    pub fn yield_function(
        &self,
        stress: &[[f64; 3]; 3],
        eps: f64,
        rate: f64,
        p: f64,
    ) -> Result<f64, ModelError> {
        for row in stress {
            for &v in row {
                if !v.is_finite() {
                    return Err(ModelError::Argument {
                        what: "stress component",
                        value: v,
                        allowed: "a finite number of MPa",
                    });
                }
            }
        }
        let c = self.branch(Self::branch_of(stress));
        let sy = c.sigma(eps, rate, p, self.settings.rate_ref_per_s)?;
        let mean = (stress[0][0] + stress[1][1] + stress[2][2]) / 3.0;
        let mut ss = 0.0;
        for (i, row) in stress.iter().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                let s = v - if i == j { mean } else { 0.0 };
                ss += s * s;
            }
        }
        Ok(0.5 * ss - sy * sy / 3.0)
    }
}

/// Table 1 of the paper as `calibration/table1.toml` ships it: its source, units and
/// the model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Table1 {
    /// Where the constants come from.
    pub source: String,
    /// The units of the constants.
    pub units: String,
    /// `ε̇₀` and the strain measure.
    pub settings: Settings,
    /// `σ_y−`.
    pub compression: Constants,
    /// `σ_y+`.
    pub tension: Constants,
}

/// `calibration/table1.toml`, built in (so the CLI works from any folder).
pub const TABLE1_TOML: &str = include_str!("../../calibration/table1.toml");

impl Table1 {
    /// Parse a constants file's text; `file` names it in the errors, which give the key
    /// (unknown keys refused) and the allowed range.
    pub fn parse(text: &str, file: &str) -> Result<Table1, String> {
        let de = toml::Deserializer::new(text);
        let t: Table1 = serde_path_to_error::deserialize(de).map_err(|e| {
            let key = e.path().to_string();
            format!("{file}: key `{key}`: {}", e.inner().message())
        })?;
        for (branch, c) in [("compression", &t.compression), ("tension", &t.tension)] {
            c.check()
                .map_err(|e| format!("{file}: key `{branch}`: {e}"))?;
        }
        let r = t.settings.rate_ref_per_s;
        if !(r.is_finite() && r > 0.0) {
            return Err(format!(
                "{file}: key `settings.rate_ref_per_s` = {r}: allowed a finite rate > 0 /s"
            ));
        }
        Ok(t)
    }

    /// Read a constants file (the format of `calibration/table1.toml`).
    pub fn load(path: &Path) -> Result<Table1, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        Self::parse(&text, &path.display().to_string())
    }

    /// The Table 1 built in from `calibration/table1.toml`.
    pub fn shipped() -> Table1 {
        Self::parse(TABLE1_TOML, "calibration/table1.toml").expect("the shipped Table 1 parses")
    }

    /// The model these constants and settings make.
    pub fn model(&self) -> Model {
        Model {
            compression: self.compression,
            tension: self.tension,
            settings: self.settings,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const REF: f64 = 1.0;

    #[test]
    fn compression_at_5_percent_and_50_kpa() {
        // By hand: n = 0.923 − 1.25·0.05 = 0.8605; 0.05^0.8605 = exp(0.8605 · ln 0.05)
        // = exp(0.8605 · −2.9957323) = exp(−2.5778277) = 0.0759388; α + βp = 0.0095 +
        // 0.6625·0.05 = 0.042625; Ψ + γp = 2.28 + 2.125·0.05 = 2.38625;
        // σ = 0.042625 + 2.38625 · 0.0759388 = 0.2238339 MPa.
        let c = Table1::shipped().compression;
        let s = c.sigma(0.05, REF, 0.05, REF).unwrap();
        assert!((s - 0.2238339).abs() < 1e-6, "{s}");
    }

    #[test]
    fn tension_at_5_percent_and_50_kpa() {
        // By hand: n = 0.603 + 1.81·0.05 = 0.6935; 0.05^0.6935 = exp(0.6935 · −2.9957323)
        // = exp(−2.0775403) = 0.1252379; α + βp = 0.0019 + 0.0358·0.05 = 0.00369;
        // Ψ + γp = 0.105 + 5.375·0.05 = 0.37375; σ = 0.00369 + 0.37375 · 0.1252379
        // = 0.0504977 MPa.
        let c = Table1::shipped().tension;
        let s = c.sigma(0.05, REF, 0.05, REF).unwrap();
        assert!((s - 0.0504977).abs() < 1e-6, "{s}");
    }

    #[test]
    fn ten_times_the_reference_rate_multiplies_by_the_rate_factor() {
        // Compression: 1 + (0.0896 − 0.33·0.05) ln 10 = 1 + 0.0731 · 2.3025851 = 1.1683190,
        // σ = 0.2238339 · 1.1683190 = 0.2615094 MPa. Tension: 1 + (0.0314 + 0.55·0.05)
        // ln 10 = 1 + 0.0589 · 2.3025851 = 1.1356223, σ = 0.0504977 · 1.1356223
        // = 0.0573463 MPa (docs/PHYSICS.md §6: 0.26151 and 0.05735).
        let t = Table1::shipped();
        let c = t.compression.sigma(0.05, 10.0 * REF, 0.05, REF).unwrap();
        let s = t.tension.sigma(0.05, 10.0 * REF, 0.05, REF).unwrap();
        assert!((c - 0.2615094).abs() < 1e-6, "{c}");
        assert!((s - 0.0573463).abs() < 1e-6, "{s}");
        // And the ratio is exactly the factor, at another reference rate too.
        let c1 = t.compression.sigma(0.05, 0.2, 0.05, 0.02).unwrap();
        let c0 = t.compression.sigma(0.05, 0.02, 0.05, 0.02).unwrap();
        assert!((c1 / c0 - (1.0 + 0.0731 * 10f64.ln())).abs() < 1e-12);
    }

    #[test]
    fn the_pa_edge_converts_both_ways() {
        let c = Table1::shipped().compression;
        let s = c.sigma_pa(0.05, REF, 5e4, REF).unwrap();
        assert!((s - 223_833.9).abs() < 1.0, "{s}");
    }

    #[test]
    fn the_gradient_matches_finite_differences() {
        let c = Table1::shipped().tension;
        let (e, r, p) = (0.03, 3.0, 0.07);
        let g = c.gradient(e, r, p, REF).unwrap();
        for k in 0..8 {
            let mut a = c.to_array();
            let h = 1e-6 * a[k].abs().max(1e-3);
            a[k] += h;
            let up = Constants::from_array(a).sigma(e, r, p, REF).unwrap();
            a[k] -= 2.0 * h;
            let dn = Constants::from_array(a).sigma(e, r, p, REF).unwrap();
            let fd = (up - dn) / (2.0 * h);
            assert!(
                (fd - g[k]).abs() <= 1e-6 * g[k].abs().max(1e-6),
                "{}: {fd} vs {}",
                NAMES[k],
                g[k]
            );
        }
    }

    #[test]
    fn uniaxial_stress_at_the_yield_stress_is_on_the_surface() {
        let m = Table1::shipped().model();
        for (sign, branch) in [(-1.0, Branch::Compression), (1.0, Branch::Tension)] {
            let sy = m.branch(branch).sigma(0.04, REF, 0.03, REF).unwrap();
            let at = |s: f64| {
                let mut t = [[0.0; 3]; 3];
                t[2][2] = sign * s;
                t
            };
            assert_eq!(Model::branch_of(&at(sy)), branch);
            let phi = m.yield_function(&at(sy), 0.04, REF, 0.03).unwrap();
            assert!(phi.abs() < 1e-12 * sy * sy, "{branch}: {phi}");
            assert!(m.yield_function(&at(0.9 * sy), 0.04, REF, 0.03).unwrap() < 0.0);
            assert!(m.yield_function(&at(1.1 * sy), 0.04, REF, 0.03).unwrap() > 0.0);
        }
    }

    #[test]
    fn bad_constants_and_arguments_are_refused() {
        let c = Table1::shipped().compression;
        let mut nan = c;
        nan.gamma = f64::NAN;
        let e = nan.sigma(0.05, REF, 0.05, REF).unwrap_err().to_string();
        assert!(e.contains("`gamma`") && e.contains("finite"), "{e}");
        let mut inf = c;
        inf.alpha = f64::INFINITY;
        assert!(inf
            .sigma(0.05, REF, 0.05, REF)
            .unwrap_err()
            .to_string()
            .contains("`alpha`"));
        let e = c.sigma(-0.01, REF, 0.05, REF).unwrap_err().to_string();
        assert!(e.contains("strain") && e.contains(">= 0"), "{e}");
        assert!(c
            .sigma(0.05, 0.0, 0.05, REF)
            .unwrap_err()
            .to_string()
            .contains("strain rate"));
        assert!(c
            .sigma(0.05, REF, -0.01, REF)
            .unwrap_err()
            .to_string()
            .contains("vacuum"));
        // Υ − χp ≤ 0: at p = 0.923/1.25 = 0.7384 MPa and above.
        let e = c.sigma(0.05, REF, 0.8, REF).unwrap_err();
        assert!(matches!(e, ModelError::Exponent { .. }), "{e}");
        // Rate factor 1 + 0.0731 ln(ε̇/ε̇₀) ≤ 0 below ε̇/ε̇₀ = exp(−1/0.0731) ≈ 1.1e-6.
        let e = c.sigma(0.05, 1e-7, 0.05, REF).unwrap_err();
        assert!(matches!(e, ModelError::RateFactor { .. }), "{e}");
    }

    #[test]
    fn the_constants_file_is_checked_by_key() {
        let bad = TABLE1_TOML.replace("alpha = 0.0095", "alfa = 0.0095");
        let e = Table1::parse(&bad, "x.toml").unwrap_err();
        assert!(e.contains("x.toml") && e.contains("alfa"), "{e}");
        let bad = TABLE1_TOML.replace("rate_ref_per_s = 1.0", "rate_ref_per_s = 0.0");
        let e = Table1::parse(&bad, "x.toml").unwrap_err();
        assert!(
            e.contains("settings.rate_ref_per_s") && e.contains("> 0"),
            "{e}"
        );
        let bad = TABLE1_TOML.replace("mu = 0.33", "mu = nan");
        let e = Table1::parse(&bad, "x.toml").unwrap_err();
        assert!(e.contains("compression") && e.contains("`mu`"), "{e}");
        let t = Table1::shipped();
        assert_eq!(t.settings, Settings::default());
        assert_eq!(t.tension.chi, -1.81);
    }
}
