//! The JC-p curve beside a run: for the loading leg of a run folder (its branch, vacuum,
//! rate and strain range, as [`fit::read_run_folder`] reads them), the model's stress
//! written to `jcp_table1.csv` in the run folder, in `stress_strain.csv`'s convention
//! (compression positive; a tension run has negative strain and stress). The VPP plot
//! (`stress_strain.png`) draws it as a black dashed line when it is there.

use super::fit::{self, Curve};
use super::jcp::Model;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The file name of the curve in the run folder.
pub const FILE: &str = "jcp_table1.csv";

/// Points on the model's curve.
const POINTS: usize = 101;

/// The model's curve for `curve`'s branch, vacuum and rate, from zero strain to the
/// curve's largest strain: `(strain, stress [Pa])` as magnitudes.
pub fn model_curve(model: &Model, curve: &Curve) -> Result<Vec<(f64, f64)>, String> {
    let k = model.branch(curve.branch);
    let top = curve.strain.iter().fold(0.0f64, |m, &e| m.max(e));
    (0..POINTS)
        .map(|i| {
            let eps = top * i as f64 / (POINTS - 1) as f64;
            let s = k
                .sigma_pa(
                    eps,
                    curve.rate_per_s,
                    curve.vacuum_pa,
                    model.settings.rate_ref_per_s,
                )
                .map_err(|e| {
                    format!(
                        "JC-p {} at strain {eps}, vacuum {} Pa: {e}",
                        curve.branch.name(),
                        curve.vacuum_pa
                    )
                })?;
            Ok((eps, s))
        })
        .collect()
}

/// Write `dir/jcp_table1.csv`: the curve of `model` (with the name `label`, e.g. "Table 1")
/// for the run's loading leg. Columns `strain_axial, stress_eng_pa`, signed as in
/// `stress_strain.csv`; a first comment line says what it is.
pub fn write(dir: &Path, model: &Model, label: &str) -> Result<PathBuf, String> {
    let curve = fit::read_run_folder(dir)?;
    let points = model_curve(model, &curve)?;
    let sign = match curve.branch {
        super::jcp::Branch::Compression => 1.0,
        super::jcp::Branch::Tension => -1.0,
    };
    let mut text = format!(
        "# JC-p ({label}), {} branch, vacuum {:e} Pa, rate {:e} /s, reference rate {:e} /s, strain measure {}\n",
        curve.branch.name(),
        curve.vacuum_pa,
        curve.rate_per_s,
        model.settings.rate_ref_per_s,
        model.settings.strain.name()
    );
    text.push_str("strain_axial,stress_eng_pa\n");
    for (e, s) in points {
        let _ = writeln!(text, "{:e},{:e}", sign * e, sign * s);
    }
    let path = dir.join(FILE);
    let tmp = dir.join(format!("{FILE}.tmp"));
    std::fs::write(&tmp, text)
        .and_then(|()| std::fs::rename(&tmp, &path))
        .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::jcp::{Branch, Table1};

    #[test]
    fn the_curve_is_eq3_at_the_runs_vacuum_and_rate() {
        let model = Table1::shipped().model();
        let curve = Curve {
            source: "test".into(),
            branch: Branch::Compression,
            vacuum_pa: 5e4,
            rate_per_s: 1.0,
            strain: vec![0.0, 0.05, 0.1],
            stress_pa: vec![0.0, 1e5, 2e5],
        };
        let pts = model_curve(&model, &curve).unwrap();
        assert_eq!(pts.len(), POINTS);
        assert_eq!(pts[0].0, 0.0);
        assert_eq!(pts[POINTS - 1].0, 0.1);
        // At 5 %, p = 0.05 MPa and the reference rate: 0.2238339 MPa (Table 1, eq. 3,
        // worked by hand in jcp.rs's tests).
        let (e, s) = pts[50];
        assert!((e - 0.05).abs() < 1e-15);
        assert!((s - 0.2238339e6).abs() < 1.0, "{s} Pa");
    }
}
