//! The vacuum-packed sample (issue 4): `scenes/vpp_small.toml` (≈ 1,030 grains in a
//! 25.5 × 50 mm sleeve) prepared once, then vacuum, equilibrium and loading at several
//! vacuum levels, read back from `stress_strain.csv`.
//!
//! To fit the default suite every run here scales masses by 10 (`time.mass_scale`, the
//! step grows by √10) and loads at 1 /s; the inertial number is then 1.2e-3 at 0.09 MPa
//! and 3.6e-3 at 0.01 MPa (the run warns). The checks below are statics (equilibrium
//! under vacuum, containment, ordering of strengths), which this does not change.

mod common;
use common::*;
use jamdem::run::{run, RunConfig, RunError};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

const SCENE: &str = "scenes/vpp_small.toml";
/// Overrides every run of this file shares.
const BASE: &[&str] = &["time.mass_scale=10", "output.series_every=200"];
/// The small sample's cross-section A0 = π R², R = 12.75 mm (the mould) [m²].
const AREA0: f64 = std::f64::consts::PI * 0.01275 * 0.01275;

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("jamdem_vpp_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Run the sample scene with `overrides` (after [`BASE`]), optionally from a saved state.
fn run_vpp(name: &str, overrides: &[String], from: Option<&Path>, threads: usize) -> PathBuf {
    let dir = out_dir(name);
    let mut ov: Vec<String> = BASE.iter().map(|s| s.to_string()).collect();
    ov.extend(overrides.iter().cloned());
    run(&RunConfig {
        scene: scene_path(SCENE),
        out: Some(dir.clone()),
        overrides: ov,
        threads: Some(threads),
        start_from: from.map(Path::to_path_buf),
        ..Default::default()
    })
    .unwrap_or_else(|e| panic!("{name}: {e}"));
    dir
}

/// `stress_strain.csv` as rows of column → text.
fn rows(dir: &Path) -> Vec<HashMap<String, String>> {
    let text = std::fs::read_to_string(dir.join("stress_strain.csv")).unwrap();
    let (head, rows) = csv_rows(&text);
    assert!(!head.is_empty(), "stress_strain.csv is empty");
    rows.into_iter()
        .map(|r| head.iter().cloned().zip(r).collect())
        .collect()
}

fn num(r: &HashMap<String, String>, k: &str) -> f64 {
    r[k].parse()
        .unwrap_or_else(|_| panic!("column {k}: {:?}", r.get(k)))
}

/// Stage durations that skip a stage (one step).
const SKIP: &str = "1e-5";

/// The prepared sample (grains grown to full size in the mould, sleeve held), shared by
/// the tests: the state after stage "settle".
fn prepared() -> &'static PathBuf {
    static PREP: OnceLock<PathBuf> = OnceLock::new();
    PREP.get_or_init(|| {
        let ov: Vec<String> = [
            format!("stages.2.duration={SKIP}"),
            "stages.3.until.max_duration=1e-5".into(),
            format!("stages.4.duration={SKIP}"),
            format!("stages.5.duration={SKIP}"),
            format!("stages.6.duration={SKIP}"),
        ]
        .into();
        let dir = run_vpp("prep", &ov, None, 1);
        dir.join("state_settle.bin")
    })
}

/// From the prepared sample: vacuum `p`, equilibrium, then the top platen at `speed`
/// (m/s along z, negative compresses) for `duration` seconds.
fn load_run(name: &str, p: f64, speed: f64, duration: f64) -> Vec<HashMap<String, String>> {
    load_run_with(name, p, speed, duration, &[])
}

/// [`load_run`] with further overrides.
fn load_run_with(
    name: &str,
    p: f64,
    speed: f64,
    duration: f64,
    extra: &[&str],
) -> Vec<HashMap<String, String>> {
    let mut ov: Vec<String> = vec![
        format!("stages.2.membranes.sleeve.pressure={p}"),
        format!("stages.4.walls.top.velocity=[0.0, 0.0, {speed}]"),
        format!("stages.4.duration={duration}"),
        format!("stages.5.duration={SKIP}"),
        format!("stages.6.duration={SKIP}"),
    ];
    ov.extend(extra.iter().map(|s| s.to_string()));
    rows(&run_vpp(name, &ov, Some(prepared()), 1))
}

/// A loading stage declared by its role (`role = "load"` on a stage of any name) with the
/// specimen named in `[experiment]` gives the curve of the defaults (a stage named
/// `load*`, the first membrane clamped to two planes): every column but the stage name is
/// the same text. Without the role, a stage so renamed is not a loading stage, and its
/// strains count from the sample as built (a non-zero strain at its first row).
#[test]
fn a_declared_loading_stage_and_experiment_give_the_default_curve() {
    let (p, v, d) = (5e4, -0.02, 0.004);
    let default = load_run_with("role_default", p, v, d, &[]);
    let declared = load_run_with(
        "role_declared",
        p,
        v,
        d,
        &[
            "stages.4.name=compress",
            "stages.4.role=load",
            "stages.5.name=compress_back",
            "stages.5.role=load",
            "experiment.kind=vpp",
            "experiment.membrane=sleeve",
            "experiment.platens=[\"bottom\", \"top\"]",
        ],
    );
    assert_eq!(default.len(), declared.len());
    assert!(declared.iter().any(|r| r["stage"] == "compress"));
    for (a, b) in default.iter().zip(&declared) {
        for (k, x) in a {
            if k != "stage" {
                assert_eq!(x, &b[k], "column {k} at step {}", a["step"]);
            }
        }
    }
    let undeclared = load_run_with(
        "role_undeclared",
        p,
        v,
        d,
        &["stages.4.name=compress", "stages.5.name=compress_back"],
    );
    let first = |rs: &[HashMap<String, String>], stage: &str| {
        num(
            rs.iter().find(|r| r["stage"] == stage).unwrap(),
            "strain_axial",
        )
    };
    assert_eq!(first(&declared, "compress"), 0.0);
    let eps = first(&undeclared, "compress");
    assert!(
        eps.abs() > 1e-4,
        "without a role the strain reference stays the sample as built, {eps}"
    );
}

/// Engineering stress at axial strain `eps` (compression positive), interpolated
/// linearly between the two loading rows around it.
fn stress_at(rows: &[HashMap<String, String>], eps: f64) -> f64 {
    let load: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r["stage"] == "load")
        .map(|r| (num(r, "strain_axial"), num(r, "stress_eng_pa")))
        .collect();
    for w in load.windows(2) {
        let ((e0, s0), (e1, s1)) = (w[0], w[1]);
        if (e0 - eps) * (e1 - eps) <= 0.0 && e1 != e0 {
            return s0 + (s1 - s0) * (eps - e0) / (e1 - e0);
        }
    }
    panic!("the loading rows do not reach a strain of {eps}");
}

#[test]
fn preparation_reaches_the_target_packing_fraction() {
    let dir = prepared().parent().unwrap().to_path_buf();
    let rs = rows(&dir);
    let settled = rs.iter().rfind(|r| r["stage"] == "settle").unwrap();
    let phi = num(settled, "packing_fraction");
    println!("packing fraction after preparation {phi:.4} (target 0.57)");
    assert!((phi - 0.57).abs() <= 0.005, "packing fraction {phi}");
    // The grains are at full size and the mould holds them at rest (no stored stress to
    // burst the sleeve when the mould goes): mean stress well below the smallest vacuum.
    let p = num(settled, "p_mean_pa");
    assert!(p.abs() < 0.1 * 1e4, "prepared sample's mean stress {p} Pa");
}

/// Under vacuum alone at equilibrium (docs/PHYSICS.md §5): Love–Weber mean stress = p within
/// 5 %, deviator below 0.1 p, machine force below 1 % of p A0, no grain outside.
#[test]
fn vacuum_alone_loads_the_sample_isotropically() {
    for p in [1e4, 9e4] {
        let rs = load_run(&format!("vac{p}"), p, 0.0, SKIP.parse().unwrap());
        let eq = rs.iter().rfind(|r| r["stage"] == "equilibrate").unwrap();
        let (pm, q, f) = (
            num(eq, "p_mean_pa"),
            num(eq, "q_dev_pa"),
            num(eq, "force_machine_n"),
        );
        println!(
            "p = {p:e} Pa: mean stress {pm:.4e} ({:+.2} %), deviator {q:.3e} ({:.3} p), machine force {f:.3e} N ({:.3} % of p A0), unbalanced {}",
            100.0 * (pm / p - 1.0),
            q / p,
            100.0 * f.abs() / (p * AREA0),
            eq["unbalanced"]
        );
        assert!((pm - p).abs() < 0.05 * p, "mean stress {pm} at p = {p}");
        assert!(q < 0.1 * p, "deviator {q} at p = {p}");
        assert!(f.abs() < 0.01 * p * AREA0, "machine force {f} at p = {p}");
        // Grain-scale diagnostics at rest under vacuum: the stress scatters less over
        // larger cubes; the 8-diameter cube (24 mm) fits nowhere in this 25.5 mm sleeve.
        let (cv2, cv4) = (num(eq, "cv_axial_2d"), num(eq, "cv_axial_4d"));
        println!(
            "p = {p:e} Pa: axial-stress scatter over 2d cubes {cv2:.3}, over 4d cubes {cv4:.3}"
        );
        assert!(
            cv4 < cv2,
            "scatter over 4d cubes {cv4} not below 2d cubes' {cv2}"
        );
        assert_eq!(eq["cubes_8d"], "0");
        assert!(num(eq, "cv_axial_8d").is_nan());
        for r in &rs {
            assert_eq!(
                r["grains_outside"], "0",
                "stage {} time {}",
                r["stage"], r["time_s"]
            );
        }
    }
}

/// Stress at 5 % compression and at 5 % extension at vacuum `p`; with `far`, the
/// compression goes on to 20 %. Asserts that no grain leaves the sleeve in any row.
fn strengths(p: f64, far: bool) -> (f64, f64) {
    // The small sample is 50 mm long: 1 /s is 50 mm/s.
    let c = load_run(&format!("c{p}"), p, -0.05, if far { 0.2 } else { 0.051 });
    let t = load_run(&format!("t{p}"), p, 0.05, 0.051);
    for (rs, what) in [(&c, "compression"), (&t, "tension")] {
        for r in rs.iter() {
            assert_eq!(
                r["grains_outside"], "0",
                "{what} at p = {p}: stage {} strain {}",
                r["stage"], r["strain_axial"]
            );
        }
    }
    let last = c.iter().rfind(|r| r["stage"] == "load").unwrap();
    // The non-affine displacement counts from the start of loading: nil in its first
    // row, grown by the end of the compression.
    let first = c.iter().find(|r| r["stage"] == "load").unwrap();
    let (na0, na) = (num(first, "nonaffine_rms_d"), num(last, "nonaffine_rms_d"));
    println!("p = {p:e} Pa: non-affine RMS displacement {na:.4} d at the end of the compression");
    assert!(
        na0.abs() < 1e-9,
        "non-affine displacement {na0} d at the start of loading"
    );
    assert!(
        na > 1e-3,
        "non-affine displacement {na} d after the compression"
    );
    if far {
        assert!(
            num(last, "strain_axial") > 0.199,
            "reached {}",
            last["strain_axial"]
        );
    }
    // The energy ledger over the compression: its residual below 2 % of the platen work.
    let (w, res) = (num(last, "w_platen_j"), num(last, "energy_residual_j"));
    println!(
        "p = {p:e} Pa: platen work {w:.4e} J, vacuum work {} J, friction {} J, damping {} J, residual {res:.3e} J ({:.3} % of the platen work)",
        last["w_vacuum_j"],
        last["d_friction_j"],
        last["d_damping_j"],
        100.0 * res / w
    );
    assert!(
        w > 0.0 && res.abs() < 0.02 * w,
        "ledger residual {res} J of platen work {w} J at p = {p}"
    );
    let (sc, st) = (stress_at(&c, 0.05), stress_at(&t, -0.05));
    println!(
        "p = {p:e} Pa: stress at 5 % compression {sc:.4e} Pa, at 5 % tension {st:.4e} Pa (ratio {:.3})",
        -st / sc
    );
    assert!(st < 0.0, "tension at 5 % should pull: {st} Pa at p = {p}");
    (sc, st)
}

/// Compression at 5 % strain rises with the vacuum over 0.01 … 0.09 MPa, and tension at
/// 5 % stays well below it (under half) at every level; no grain leaves the sleeve up to
/// 20 % compression and 5 % tension at 0.01 and 0.09 MPa; over each compression the
/// energy ledger closes within 2 % of the platen work.
///
/// Tension is bounded by physics: pulling can at most unload the grains axially, so the
/// machine then carries the vacuum's load on the sealed ends (p A0) plus the stretched
/// sleeve (about 12 kPa at 5 % on this small sample). Compression grows with the
/// grains' friction and rolling resistance (the scene's μ_r = 0.5; with smooth spheres
/// the ratio was 0.64–1.00).
#[test]
fn strength_grows_with_vacuum_and_tension_stays_below_compression() {
    let levels = [1e4, 3e4, 5e4, 7e4, 9e4];
    let res: Vec<(f64, f64)> = levels
        .iter()
        .map(|&p| strengths(p, p == 1e4 || p == 9e4))
        .collect();
    for (k, &p) in levels.iter().enumerate() {
        let (sc, st) = res[k];
        assert!(
            -st < 0.5 * sc,
            "tension {} Pa not well below (half of) compression {sc} Pa at {p} Pa vacuum",
            -st
        );
        if k > 0 {
            assert!(
                sc > res[k - 1].0,
                "compression at 5 %: {sc} Pa at {p} Pa vacuum, {} Pa at {} Pa",
                res[k - 1].0,
                levels[k - 1]
            );
        }
    }
}

/// The overlap guard has a bound per kind of contact: the soft sleeve nodes sink into the
/// grains by about a quarter of their radius at 0.05 MPa, which the default membrane
/// bound (0.5) lets pass while grain–grain contacts keep 0.05 (every run above). With
/// the membrane bound lowered to 0.1, the vacuum stops the run, and the message names a
/// grain, the sleeve node it touches and the membrane key, not the grains' one.
#[test]
fn membrane_contacts_have_their_own_overlap_bound() {
    let mut ov: Vec<String> = BASE.iter().map(|s| s.to_string()).collect();
    ov.push("limits.max_overlap_ratio_membrane=0.1".into());
    ov.push(format!("stages.4.duration={SKIP}"));
    let err = run(&RunConfig {
        scene: scene_path(SCENE),
        out: Some(out_dir("guard")),
        overrides: ov,
        threads: Some(1),
        start_from: Some(prepared().clone()),
        ..Default::default()
    })
    .err()
    .expect("the sleeve's indentation should break a 0.1 bound");
    let RunError::Unstable(u, _) = &err else {
        panic!("expected an instability, got: {err}");
    };
    let msg = err.to_string();
    println!("{msg}");
    assert!(
        msg.contains("exceeds limits.max_overlap_ratio_membrane = 0.1"),
        "{msg}"
    );
    // The contact it names is a grain's with a sleeve node.
    assert!(
        msg.contains(&format!("grain {}: ", u.particle)) && msg.contains("with membrane node"),
        "{msg}"
    );
}

/// The same seed gives the same sample and the same curve on 1 and 2 threads.
#[test]
fn same_sample_and_curve_on_one_and_two_threads() {
    let ov: Vec<String> = vec![
        "stages.4.duration=0.005".into(),
        format!("stages.5.duration={SKIP}"),
        format!("stages.6.duration={SKIP}"),
    ];
    let a = run_vpp("det1", &ov, None, 1);
    let b = run_vpp("det2", &ov, None, 2);
    for f in ["stress_strain.csv", "final.csv"] {
        let (x, y) = (
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
        );
        assert!(x == y, "{f} differs between 1 and 2 threads");
    }
}

/// A run halted while loading and resumed ends with the same `stress_strain.csv` (strain
/// reference, energy ledger, every column) and `final.csv` as one run straight through.
#[test]
fn a_resumed_sample_run_writes_the_same_curve() {
    let ov: Vec<String> = [
        "stages.4.duration=0.01",
        "stages.5.duration=0.002",
        "stages.6.duration=0.002",
        "output.checkpoint_every=3000",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let straight = run_vpp("resume_a", &ov, None, 2);
    // Step 15000 lies in the loading stage (fill 5,580 + settle 2,790 + vacuum 4,185 +
    // equilibrium ≥ 500 steps at this step).
    let dir = out_dir("resume_b");
    let mut all: Vec<String> = BASE.iter().map(|s| s.to_string()).collect();
    all.extend(ov.iter().cloned());
    let halted = run(&RunConfig {
        scene: scene_path(SCENE),
        out: Some(dir.clone()),
        overrides: all,
        threads: Some(2),
        halt_at_step: Some(15000),
        ..Default::default()
    })
    .unwrap();
    assert!(halted.halted);
    run(&RunConfig {
        resume: Some(dir.clone()),
        threads: Some(2),
        ..Default::default()
    })
    .unwrap();
    for f in ["stress_strain.csv", "final.csv"] {
        let (x, y) = (
            std::fs::read_to_string(straight.join(f)).unwrap(),
            std::fs::read_to_string(dir.join(f)).unwrap(),
        );
        assert!(x == y, "{f} differs after resume");
    }
}
