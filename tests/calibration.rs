//! `jamdem fit` and the JC-p fit (issue 17 §1–2): curves generated from Table 1 are
//! refitted from a perturbed start, with and without noise; SciPy's `least_squares`
//! fits the same noisy data (tests/py/fit_scipy.py); the CLI end to end and its errors.

mod common;
use common::{jamdem_output as jamdem, root};

use jamdem::calibration::fit::{self, Curve, Held, STRAIN_MIN};
use jamdem::calibration::jcp::{Branch, Constants, Settings, Table1, NAMES};
use jamdem::engine::rng::Rng;
use std::fmt::Write as _;
use std::path::Path;
use std::process::Command;

/// The design: four vacuums, three rates a decade apart around ε̇₀, ε from 0.5 % to 10 %
/// in 0.5 % steps. Two rates and two vacuums are the least that determine all eight
/// constants; three and four give the standard errors some redundancy.
const VACUUMS_PA: [f64; 4] = [3e4, 5e4, 7e4, 9e4];
const RATES: [f64; 3] = [0.1, 1.0, 10.0];

/// Curves of `branch` from Table 1, each stress × (1 + `noise` z), z standard normal
/// from a fixed-seed generator (Box–Muller on SplitMix64).
fn curves(branch: Branch, noise: f64, seed: u64) -> Vec<Curve> {
    let k = *Table1::shipped().model().branch(branch);
    let mut rng = Rng::new(seed);
    let mut out = Vec::new();
    for &p in &VACUUMS_PA {
        for &r in &RATES {
            let strain: Vec<f64> = (1..=20).map(|i| 0.005 * i as f64).collect();
            let stress_pa = strain
                .iter()
                .map(|&e| {
                    let z = (-2.0 * (1.0 - rng.uniform()).ln()).sqrt()
                        * (2.0 * std::f64::consts::PI * rng.uniform()).cos();
                    k.sigma_pa(e, r, p, 1.0).unwrap() * (1.0 + noise * z)
                })
                .collect();
            out.push(Curve {
                source: format!("{branch} {p} Pa {r} /s"),
                branch,
                vacuum_pa: p,
                rate_per_s: r,
                strain,
                stress_pa,
            });
        }
    }
    out
}

/// Table 1 moved by ±20 % (alternating signs): the start of every refit.
fn perturbed(c: &Constants) -> Constants {
    let mut a = c.to_array();
    for (k, v) in a.iter_mut().enumerate() {
        *v *= if k % 2 == 0 { 1.2 } else { 0.8 };
    }
    Constants::from_array(a)
}

fn table1(b: Branch) -> Constants {
    *Table1::shipped().model().branch(b)
}

#[test]
fn table1_curves_are_refitted_to_table1_without_noise() {
    for b in Branch::ALL {
        let c = curves(b, 0.0, 1);
        let f = fit::fit_branch(
            &c,
            b,
            &perturbed(&table1(b)),
            &[None; 8],
            &Settings::default(),
            STRAIN_MIN,
        )
        .unwrap();
        assert!(f.held.iter().all(|h| *h == Held::Free), "{b}: {:?}", f.held);
        let (got, want) = (f.constants.to_array(), table1(b).to_array());
        for k in 0..8 {
            let rel = (got[k] / want[k] - 1.0).abs();
            assert!(
                rel < 1e-6,
                "{b} {}: {} vs Table 1 {} (rel {rel:e})",
                NAMES[k],
                got[k],
                want[k]
            );
        }
        eprintln!(
            "{b}: noise-free refit, condition {:.3e}, {} evaluations, max rel {:.2e}",
            f.condition,
            f.evaluations,
            (0..8)
                .map(|k| (got[k] / want[k] - 1.0).abs())
                .fold(0.0, f64::max)
        );
    }
}

#[test]
fn with_one_percent_noise_each_constant_lies_within_three_standard_errors() {
    for (b, seed) in [(Branch::Compression, 17), (Branch::Tension, 18)] {
        let c = curves(b, 0.01, seed);
        let f = fit::fit_branch(
            &c,
            b,
            &perturbed(&table1(b)),
            &[None; 8],
            &Settings::default(),
            STRAIN_MIN,
        )
        .unwrap();
        // The residuals are relative, so their rms must be the noise level (240 points).
        let rms = f.rms_relative();
        assert!(
            (rms - 0.01).abs() < 0.0015,
            "{b}: rms relative residual {rms}, the noise is 1 %"
        );
        let (got, want) = (f.constants.to_array(), table1(b).to_array());
        for k in 0..8 {
            let se = f.stderr[k].unwrap();
            let z = (got[k] - want[k]) / se;
            eprintln!(
                "{b} {:8} fitted {:+.5e} ± {:.3e}, Table 1 {:+.5e}, {:+.2} s.e.",
                NAMES[k], got[k], se, want[k], z
            );
            assert!(
                z.abs() < 3.0,
                "{b} {}: {} ± {se} is {z:.2} standard errors from Table 1's {}",
                NAMES[k],
                got[k],
                want[k]
            );
        }
    }
}

/// Write curves as a plain CSV (signed, compression positive).
fn write_csv(path: &Path, cs: &[Curve]) {
    let mut s = String::from("strain,stress_pa,vacuum_pa,rate\n");
    for c in cs {
        let sign = if c.branch == Branch::Tension {
            -1.0
        } else {
            1.0
        };
        for i in 0..c.strain.len() {
            let _ = writeln!(
                s,
                "{:e},{:e},{:e},{:e}",
                sign * c.strain[i],
                sign * c.stress_pa[i],
                c.vacuum_pa,
                c.rate_per_s
            );
        }
    }
    std::fs::write(path, s).unwrap();
}

/// The agreement is limited by the flatness of the objective along its weakest direction,
/// not by the tolerances: on the compression data γ has a standard error of about 40 % of
/// its value, and the objective's rounding (1e-16 relative) lets γ drift by ~1e-7
/// relative before either code can see a change. Measured: 1e-7 (compression) and 1e-14
/// (tension), against the 1e-6 required.
#[test]
fn scipy_least_squares_finds_the_same_constants() {
    let py = Command::new("python3")
        .args(["-c", "import scipy, numpy"])
        .output();
    match py {
        Ok(o) if o.status.success() => {}
        _ => panic!("python3 with scipy and numpy is needed for this test: run `bash scripts/test.sh` (it installs them)"),
    }
    let dir = tempfile::tempdir().unwrap();
    for (b, seed) in [(Branch::Compression, 17), (Branch::Tension, 18)] {
        let c = curves(b, 0.01, seed);
        let start = perturbed(&table1(b));
        let f =
            fit::fit_branch(&c, b, &start, &[None; 8], &Settings::default(), STRAIN_MIN).unwrap();
        let csv = dir.path().join(format!("{b}.csv"));
        write_csv(&csv, &c);
        let cfg = dir.path().join(format!("{b}_start.json"));
        let out = dir.path().join(format!("{b}_scipy.json"));
        std::fs::write(&cfg, serde_json::json!({"start": start.to_array(), "rate_ref": 1.0, "strain_min": STRAIN_MIN}).to_string()).unwrap();
        let run = Command::new("python3")
            .arg(root().join("tests/py/fit_scipy.py"))
            .args([&csv, &cfg, &out])
            .output()
            .unwrap();
        assert!(
            run.status.success(),
            "fit_scipy.py failed: {}",
            String::from_utf8_lossy(&run.stderr)
        );
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
        let sp: Vec<f64> = v["constants"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let got = f.constants.to_array();
        let mut worst = 0.0f64;
        for k in 0..8 {
            let rel = (got[k] / sp[k] - 1.0).abs();
            worst = worst.max(rel);
            assert!(
                rel < 1e-6,
                "{b} {}: jamdem {} vs SciPy {} (rel {rel:e})",
                NAMES[k],
                got[k],
                sp[k]
            );
        }
        let cost = v["cost"].as_f64().unwrap();
        assert!(
            (cost / f.objective - 1.0).abs() < 1e-9,
            "{b}: objective {} vs SciPy {cost}",
            f.objective
        );
        eprintln!("{b}: jamdem and SciPy agree to {worst:.2e} relative (objective {:.6e} vs {cost:.6e}; {} vs {} evaluations)", f.objective, f.evaluations, v["nfev"]);
    }
}

fn constants_of(fit_toml: &toml::Value, branch: &str) -> Vec<(String, f64, bool)> {
    fit_toml[branch]["constants"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            (
                c["name"].as_str().unwrap().to_string(),
                c["value"].as_float().unwrap(),
                c["fixed"].as_bool().unwrap(),
            )
        })
        .collect()
}

#[test]
fn the_cli_fits_csv_curves_and_writes_its_reports() {
    let dir = tempfile::tempdir().unwrap();
    let mut all = curves(Branch::Compression, 0.0, 1);
    all.extend(curves(Branch::Tension, 0.0, 1));
    let csv = dir.path().join("curves.csv");
    write_csv(&csv, &all);
    let out = dir.path().join("report");
    let o = jamdem(&["fit", csv.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t: toml::Value =
        toml::from_str(&std::fs::read_to_string(out.join("fit.toml")).unwrap()).unwrap();
    assert_eq!(t["settings"]["rate_ref_per_s"].as_float(), Some(1.0));
    assert_eq!(t["settings"]["strain"].as_str(), Some("engineering_total"));
    assert_eq!(t["inputs"].as_array().unwrap().len(), 24);
    for b in Branch::ALL {
        let want = table1(b).to_array();
        for (k, (name, v, fixed)) in constants_of(&t, b.name()).into_iter().enumerate() {
            assert_eq!(name, NAMES[k]);
            assert!(!fixed, "{b} {name} fixed");
            assert!(
                (v / want[k] - 1.0).abs() < 1e-6,
                "{b} {name}: {v} vs {}",
                want[k]
            );
        }
    }
    // Without python3 the reports are still written, stderr says how to get the plot,
    // and the status is 0.
    let bare = dir.path().join("bare");
    let o = Command::new(env!("CARGO_BIN_EXE_jamdem"))
        .args([
            "fit",
            csv.to_str().unwrap(),
            "--out",
            bare.to_str().unwrap(),
        ])
        .env("PATH", "/nonexistent")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("no fit.png") && err.contains("pip install matplotlib"),
        "{err}"
    );
    assert!(bare.join("fit.toml").is_file() && bare.join("fit.md").is_file());
    assert!(!bare.join("fit.png").exists());
    let md = std::fs::read_to_string(out.join("fit.md")).unwrap();
    assert!(
        md.contains("| at 2 % | at 5 % | at 10 % |") && md.contains("## tension"),
        "{md}"
    );
    assert!(
        out.join("fit.png").is_file(),
        "no fit.png: {}",
        String::from_utf8_lossy(&o.stderr)
    );

    // One rate, one vacuum: Ξ, μ and β, γ, χ are named as fixed at Table 1's values.
    let one: Vec<Curve> = curves(Branch::Compression, 0.0, 1)
        .into_iter()
        .filter(|c| c.vacuum_pa == 5e4 && c.rate_per_s == 1.0)
        .collect();
    let csv1 = dir.path().join("one.csv");
    write_csv(&csv1, &one);
    let o = jamdem(&[
        "fit",
        csv1.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--fix",
        "alpha=0.0095",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t: toml::Value =
        toml::from_str(&std::fs::read_to_string(out.join("fit.toml")).unwrap()).unwrap();
    let cs = t["compression"]["constants"].as_array().unwrap();
    let why = |k: usize| {
        cs[k]
            .get("fixed_because")
            .and_then(|v| v.as_str())
            .unwrap_or("")
            .to_string()
    };
    assert_eq!(why(0), "--fix");
    for k in [1, 3, 5] {
        assert!(
            why(k).contains("one distinct vacuum"),
            "{}: {}",
            NAMES[k],
            why(k)
        );
    }
    assert!(why(6).contains("one distinct strain rate"), "{}", why(6));
    assert!(cs[2]["fixed"].as_bool() == Some(false) && cs[4]["fixed"].as_bool() == Some(false));
    assert!(t.get("tension").is_none());
}

/// A run folder as a VPP run writes it: a preparing stage, the loading stage, an
/// unloading stage (also a loading stage by role) that the fit must leave out.
fn run_folder(dir: &Path, sign: f64, rate: f64, p: f64) {
    let k = table1(if sign > 0.0 {
        Branch::Compression
    } else {
        Branch::Tension
    });
    let mut s = String::from("step,stage,time_s,vacuum_pa,strain_axial,stress_eng_pa\n");
    let _ = writeln!(s, "0,equilibrate,0e0,{p:e},0e0,0e0");
    let mut step = 1;
    for i in 0..=20 {
        let e = 0.005 * i as f64;
        let sigma = if i == 0 {
            0.0
        } else {
            k.sigma_pa(e, rate, p, 1.0).unwrap()
        };
        let _ = writeln!(
            s,
            "{step},load,{:e},{p:e},{:e},{:e}",
            e / rate,
            sign * e,
            sign * sigma
        );
        step += 1;
    }
    for i in 1..=10 {
        let e = 0.1 - 0.01 * i as f64;
        let _ = writeln!(
            s,
            "{step},load_return,{:e},{p:e},{:e},{:e}",
            (0.1 + 0.01 * i as f64) / rate,
            sign * e,
            0.0
        );
        step += 1;
    }
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("stress_strain.csv"), s).unwrap();
    std::fs::write(
        dir.join("stress_strain.json"),
        r#"{"loading_stages": ["load", "load_return"]}"#,
    )
    .unwrap();
}

#[test]
fn run_folders_give_their_loading_leg_branch_vacuum_and_rate() {
    let dir = tempfile::tempdir().unwrap();
    let mut paths = Vec::new();
    for (i, &p) in [3e4, 9e4].iter().enumerate() {
        for (j, &r) in [0.5, 2.0].iter().enumerate() {
            let d = dir.path().join(format!("t{i}{j}"));
            run_folder(&d, -1.0, r, p);
            paths.push(d);
        }
    }
    let c = fit::read_run_folder(&paths[1]).unwrap();
    assert_eq!(c.branch, Branch::Tension);
    assert_eq!(
        c.strain.len(),
        21,
        "the equilibrate and load_return rows are left out"
    );
    assert!((c.rate_per_s - 2.0).abs() < 1e-12 && c.vacuum_pa == 3e4);
    assert!(c.strain.iter().all(|&e| e >= 0.0) && c.stress_pa[20] > 0.0);
    let mut args = vec!["fit".to_string()];
    args.extend(paths.iter().map(|p| p.display().to_string()));
    let argv: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = jamdem(&argv);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Default --out: fit/ beside the first input.
    let t: toml::Value =
        toml::from_str(&std::fs::read_to_string(dir.path().join("fit/fit.toml")).unwrap()).unwrap();
    let want = table1(Branch::Tension).to_array();
    for (k, (name, v, fixed)) in constants_of(&t, "tension").into_iter().enumerate() {
        assert!(!fixed, "{name}");
        assert!(
            (v / want[k] - 1.0).abs() < 1e-6,
            "{name}: {v} vs {}",
            want[k]
        );
    }
}

/// `jamdem fit ARGS` fails (status 2) with a message holding every `needle`.
fn fails_with(args: &[&str], needles: &[&str]) {
    let o = jamdem(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{args:?} succeeded");
    for n in needles {
        assert!(err.contains(n), "{args:?}: no `{n}` in: {err}");
    }
}

#[test]
fn bad_inputs_are_refused_with_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n).display().to_string();
    fails_with(&["fit"], &["RUN_DIR_OR_CSV"]);
    std::fs::create_dir_all(dir.path().join("empty")).unwrap();
    fails_with(
        &["fit", &d("empty")],
        &["empty", "no stress_strain.csv", "not a run folder"],
    );
    fails_with(
        &["fit", &d("nothing_here")],
        &["nothing_here", "no such file"],
    );
    std::fs::write(
        dir.path().join("nan.csv"),
        "strain,stress_pa,vacuum_pa,rate\n0.01,1e5,5e4,1\n0.02,NaN,5e4,1\n",
    )
    .unwrap();
    fails_with(
        &["fit", &d("nan.csv")],
        &["nan.csv", "column `stress_pa`", "data row 2"],
    );
    std::fs::write(
        dir.path().join("cols.csv"),
        "strain,stress,vacuum_pa,rate\n0.01,1e5,5e4,1\n",
    )
    .unwrap();
    fails_with(
        &["fit", &d("cols.csv")],
        &["cols.csv", "no column `stress_pa`"],
    );
    std::fs::write(
        dir.path().join("few.csv"),
        "strain,stress_pa,vacuum_pa,rate\n0.01,1e5,5e4,1\n0.02,1.5e5,5e4,1\n0.03,1.9e5,5e4,1\n",
    )
    .unwrap();
    fails_with(
        &["fit", &d("few.csv")],
        &["compression", "3 points", "3 free constants"],
    );
    let mut cs = curves(Branch::Compression, 0.0, 1);
    cs.truncate(3);
    write_csv(&dir.path().join("ok.csv"), &cs);
    fails_with(
        &["fit", &d("ok.csv"), "--fix", "zeta=1"],
        &["unknown constant `zeta`", "alpha"],
    );
    fails_with(
        &["fit", &d("ok.csv"), "--branch", "tension"],
        &["no tension curve"],
    );
    fails_with(
        &["fit", &d("ok.csv"), "--branch", "both"],
        &["no tension curve"],
    );
    fails_with(
        &["fit", &d("ok.csv"), "--rate-ref", "0"],
        &["--rate-ref", "> 0"],
    );
    // Every curve at one strain only: Ψ ε^Υ cannot be told from Ψ' ε^Υ' (nor α from it
    // at one rate factor), which the rank check names.
    let mut one_strain = String::from("strain,stress_pa,vacuum_pa,rate\n");
    let k = table1(Branch::Compression);
    for &p in &VACUUMS_PA {
        for &r in &RATES {
            let _ = writeln!(
                one_strain,
                "0.05,{:e},{p:e},{r:e}",
                k.sigma_pa(0.05, r, p, 1.0).unwrap()
            );
        }
    }
    std::fs::write(dir.path().join("one_strain.csv"), one_strain).unwrap();
    fails_with(
        &["fit", &d("one_strain.csv")],
        &[
            "cannot determine",
            "condition number",
            "psi",
            "upsilon",
            "--fix",
        ],
    );
    // Tension written with a positive stress: the points are dropped, and the error says why.
    std::fs::write(dir.path().join("signs.csv"), "strain,stress_pa,vacuum_pa,rate\n-0.01,1e4,5e4,1\n-0.02,1.5e4,5e4,1\n-0.03,1.9e4,5e4,1\n-0.04,2.2e4,5e4,1\n").unwrap();
    fails_with(
        &["fit", &d("signs.csv")],
        &[
            "tension",
            "0 points",
            "4 points beyond the floor were left out",
            "opposite sign",
        ],
    );
    // A run folder whose loading rows hold a NaN.
    run_folder(&dir.path().join("run"), 1.0, 1.0, 5e4);
    let p = dir.path().join("run/stress_strain.csv");
    let text = std::fs::read_to_string(&p).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    lines[5] = lines[5].rsplit_once(',').unwrap().0.to_string() + ",NaN";
    std::fs::write(&p, lines.join("\n")).unwrap();
    fails_with(
        &["fit", &d("run")],
        &["stress_strain.csv", "column `stress_eng_pa`", "data row 5:"],
    );
}

/// The JC-p curve beside a run (`jcp_table1.csv`, which `jamdem run` writes after a VPP
/// run for its plot): eq. 3 of Table 1 at the folder's vacuum and rate over its loading
/// leg, signed as `stress_strain.csv` (a tension run: negative strain and stress).
#[test]
fn the_jcp_curve_beside_a_run_is_table1_at_its_vacuum_and_rate() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().join("t");
    run_folder(&d, -1.0, 2.0, 7e4);
    let model = jamdem::calibration::jcp::Table1::shipped().model();
    let path = jamdem::calibration::overlay::write(&d, &model, "Table 1").unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    let head = lines.next().unwrap();
    assert!(head.starts_with("# JC-p (Table 1), tension"), "{head}");
    assert_eq!(lines.next(), Some("strain_axial,stress_eng_pa"));
    let k = table1(Branch::Tension);
    let mut n = 0;
    for l in lines {
        let (e, s) = l.split_once(',').unwrap();
        let (e, s): (f64, f64) = (e.parse().unwrap(), s.parse().unwrap());
        assert!((-0.1 - 1e-15..=0.0).contains(&e), "strain {e}");
        let want = -k.sigma_pa(-e, 2.0, 7e4, 1.0).unwrap();
        assert!(
            (s - want).abs() <= 1e-12 * want.abs(),
            "{s} vs {want} at {e}"
        );
        n += 1;
    }
    assert_eq!(n, 101);
    // A folder without a loading curve is refused with the reason.
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let e = jamdem::calibration::overlay::write(&empty, &model, "Table 1").unwrap_err();
    assert!(e.contains("no stress_strain.csv"), "{e}");
}
