//! `jamdem calibrate` through the binary: bad calibration files refused with the file,
//! the key and the allowed range; `--plan` lists the shipped point and a Latin hypercube
//! inside the ranges; and (ignored: about 5 minutes on 2 cores) a small calibration run
//! to the end whose objective this test recomputes from the run folders and eq. 3 of the
//! paper written out here, and whose rerun runs nothing again; `jamdem limit`'s refusals,
//! and (in the ignored test) its report on the small calibration's first point.

mod common;
use common::*;
use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `tests/calibrate/small.toml` in a fresh folder, its scene path made absolute and
/// `edit` applied to its text.
fn small(tag: &str, edit: impl Fn(String) -> String) -> (tempfile::TempDir, PathBuf) {
    let tmp = temp_dir(tag);
    let text = fs::read_to_string(root().join("tests/calibrate/small.toml")).unwrap();
    let scene = root().join("scenes/vpp_small.toml");
    let text = text.replace(
        "\"../../scenes/vpp_small.toml\"",
        &format!("{:?}", scene.display().to_string()),
    );
    let file = tmp.path().join("small.toml");
    fs::write(&file, edit(text)).unwrap();
    (tmp, file)
}

#[test]
fn bad_calibration_files_are_refused_with_the_key() {
    let cases: &[(&str, &str, &str, &[&str])] = &[
        (
            "name = \"small\"",
            "name = \"small\"\ncolour = 1",
            "colour",
            &["unknown field"],
        ),
        (
            "range = [0.3, 0.7]",
            "range = [0.7, 0.3]",
            "parameters.0.range",
            &["lo < hi"],
        ),
        (
            "base = 0.3\n",
            "base = 0.9\n",
            "parameters.0.base",
            &["inside the range"],
        ),
        ("vacuums = [5.0e4]", "vacuums = []", "vacuums", &["empty"]),
        (
            "vacuums = [5.0e4]",
            "vacuums = [2.0e5]",
            "vacuums.0",
            &["1e5 Pa"],
        ),
        ("points = 1", "points = 0", "search.points", &["1 to 1000"]),
        (
            "error_from = 0.03",
            "error_from = -1.0",
            "error_from",
            &["[0, 0.5)"],
        ),
        (
            "key = \"materials.0.friction\"",
            "key = \"materials.0.stickiness\"",
            "stickiness",
            &[],
        ),
        (
            "vpp_small.toml\"",
            "nowhere.toml\"",
            "compression_scene",
            &["cannot open"],
        ),
    ];
    for (from, to, key, words) in cases {
        let (_tmp, file) = small("cal-bad", |t| {
            assert!(t.contains(from), "{from}");
            t.replacen(from, to, 1)
        });
        let o = jamdem_output(&["calibrate", file.to_str().unwrap(), "--plan"]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{to}: {e}");
        assert!(e.contains("small.toml"), "{to}: names the file: {e}");
        assert!(e.contains(key), "{to}: names `{key}`: {e}");
        for w in *words {
            assert!(e.contains(w), "{to}: says `{w}`: {e}");
        }
    }
}

#[test]
fn the_plan_lists_the_shipped_point_and_a_hypercube_inside_the_ranges() {
    let file = root().join("calibration/paper.toml");
    let o = jamdem_output(&["calibrate", file.to_str().unwrap(), "--plan"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    // name → (range, base), as calibration/paper.toml states them.
    let ranges: BTreeMap<&str, ([f64; 2], f64)> = [
        ("friction", ([0.2, 0.9], 0.3)),
        ("rolling_friction", ([0.1, 1.0], 0.5)),
        ("sleeve_young", ([1.0e7, 1.0e8], 1.0e7)),
        ("packing", ([0.50, 0.57], 0.57)),
    ]
    .into();
    let mut points: Vec<BTreeMap<String, f64>> = Vec::new();
    for line in text.lines().filter(|l| l.trim_start().starts_with('p')) {
        let (_, rest) = line.trim().split_once(' ').unwrap();
        points.push(
            rest.split(", ")
                .map(|kv| {
                    let (k, v) = kv.split_once(" = ").unwrap();
                    (k.to_string(), v.parse().unwrap())
                })
                .collect(),
        );
    }
    assert_eq!(points.len(), 5, "p00 and four hypercube points:\n{text}");
    for (name, (range, base)) in &ranges {
        let rel = |a: f64, b: f64| (a - b).abs() <= 1e-4 * b.abs();
        assert!(rel(points[0][*name], *base), "p00 is the shipped {name}");
        // One hypercube point per quarter of each range (log for the sleeve's modulus).
        let mut quarters: Vec<usize> = points[1..]
            .iter()
            .map(|p| {
                let v = p[*name];
                assert!(
                    range[0] <= v && v <= range[1],
                    "{name} = {v} outside {range:?}"
                );
                let u = if *name == "sleeve_young" {
                    (v / range[0]).ln() / (range[1] / range[0]).ln()
                } else {
                    (v - range[0]) / (range[1] - range[0])
                };
                ((u * 4.0) as usize).min(3)
            })
            .collect();
        quarters.sort_unstable();
        assert_eq!(quarters, vec![0, 1, 2, 3], "{name}: one point per quarter");
    }
}

/// Eq. 3 of the paper with Table 1's compression constants (MPa), written out here.
fn jcp_compression(eps: f64, rate: f64, p: f64) -> f64 {
    let (alpha, beta, psi, gamma, upsilon, chi, xi, mu) =
        (0.0095, 0.6625, 2.28, 2.125, 0.923, 1.25, 0.0896, 0.33);
    (alpha + beta * p + (psi + gamma * p) * eps.powf(upsilon - chi * p))
        * (1.0 + (xi - mu * p) * rate.ln())
}

/// The RMS of (DEM − JC-p)/JC-p over a run folder's loading curve at strains ≥ `from`.
fn rms_against_table1(dir: &Path, from: f64) -> f64 {
    let json: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(dir.join("stress_strain.json")).unwrap()).unwrap();
    let stages: Vec<String> = json["loading_stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    let (h, rows) = csv_rows(&fs::read_to_string(dir.join("stress_strain.csv")).unwrap());
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    let (st, t, e, s, p) = (
        col("stage"),
        col("time_s"),
        col("strain_axial"),
        col("stress_eng_pa"),
        col("vacuum_pa"),
    );
    let load: Vec<&Vec<String>> = rows.iter().filter(|r| stages.contains(&r[st])).collect();
    let f = |r: &Vec<String>, k: usize| r[k].parse::<f64>().unwrap();
    let end = (0..load.len())
        .max_by(|&a, &b| f(load[a], e).total_cmp(&f(load[b], e)))
        .unwrap();
    let rate = (f(load[end], e) - f(load[0], e)) / (f(load[end], t) - f(load[0], t));
    let vac = load[..=end].iter().map(|r| f(r, p)).sum::<f64>() / (end + 1) as f64 / 1e6;
    let errs: Vec<f64> = load[..=end]
        .iter()
        .filter(|r| f(r, e) >= from && f(r, s) > 0.0)
        .map(|r| {
            let m = jcp_compression(f(r, e), rate, vac) * 1e6;
            (f(r, s) - m) / m
        })
        .collect();
    assert!(errs.len() > 10, "{}: {} points", dir.display(), errs.len());
    (errs.iter().map(|x| x * x).sum::<f64>() / errs.len() as f64).sqrt()
}

#[test]
#[ignore = "a small calibration run to the end: about 5 minutes on 2 cores (cargo test --release --test calibrate -- --ignored)"]
fn a_small_calibration_runs_to_the_end_and_its_objective_is_eq4() {
    let (tmp, file) = small("cal-run", |t| t);
    let run = || {
        let o = jamdem_output(&["calibrate", file.to_str().unwrap(), "--jobs", "2"]);
        assert!(o.status.success(), "{}", stderr(&o));
        stderr(&o)
    };
    run();
    let out = tmp.path().join("out");
    let points = fs::read_to_string(out.join("points.csv")).unwrap();
    let (h, rows) = csv_rows(&points);
    assert_eq!(rows.len(), 2, "{points}");
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    let mut objective = Vec::new();
    for (i, r) in rows.iter().enumerate() {
        let id = &r[col("id")];
        let o: f64 = r[col("objective_rms")].parse().unwrap();
        let friction: f64 = r[col("friction")].parse().unwrap();
        assert!((0.3..=0.7).contains(&friction));
        // The point's one run folder, recomputed here.
        let runs = out.join("points").join(id).join("runs");
        let dirs: Vec<PathBuf> = fs::read_dir(&runs)
            .unwrap()
            .map(|d| d.unwrap().path())
            .collect();
        assert_eq!(dirs.len(), 1, "{dirs:?}");
        let mine = rms_against_table1(&dirs[0], 0.03);
        assert!(
            (o - mine).abs() < 1e-3,
            "point {i}: objective {o} against {mine} recomputed (within 0.1 points: the rate factor)"
        );
        objective.push((o, id.clone()));
    }
    let best = objective
        .iter()
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .unwrap()
        .1
        .clone();
    let best_toml = fs::read_to_string(out.join("best.toml")).unwrap();
    assert!(
        best_toml.contains(&format!("id = \"{best}\"")),
        "{best_toml}"
    );
    for f in ["calibrate.md", "best_curves.csv", "calibrate.png"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    // `jamdem limit` reads a point's sweep: one vacuum, one seed.
    let p00 = out.join("points/p00");
    let o = jamdem_output(&["limit", p00.to_str().unwrap(), "--fit-from", "5e4"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let md = fs::read_to_string(p00.join("limit/limit.md")).unwrap();
    assert!(md.contains("(b) not measured"), "one seed: {md}");
    let (h, rows) = csv_rows(&fs::read_to_string(p00.join("limit/limit.csv")).unwrap());
    assert_eq!(rows.len(), 1);
    let fit_error: f64 = rows[0][h.iter().position(|c| c == "fit_error").unwrap()]
        .parse()
        .unwrap();
    assert!(
        fit_error < 0.2,
        "JC-p fitted to this one curve misses it by {fit_error}"
    );
    // A rerun finds every run done and writes the same points.
    let again = run();
    assert!(again.contains("0 done now"), "{again}");
    assert_eq!(fs::read_to_string(out.join("points.csv")).unwrap(), points);
}

#[test]
fn limit_refuses_a_folder_that_is_no_sweep() {
    let tmp = temp_dir("limit-bad");
    let o = jamdem_output(&["limit", tmp.path().to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("index.csv"), "{}", stderr(&o));
    fs::write(
        tmp.path().join("index.csv"),
        "id,seed,status,wall_s,folder\n",
    )
    .unwrap();
    let o = jamdem_output(&["limit", tmp.path().to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no `vacuum` column"), "{}", stderr(&o));
    let o = jamdem_output(&["limit", tmp.path().to_str().unwrap(), "--grain", "-1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--grain"), "{}", stderr(&o));
}

#[test]
fn report_only_runs_nothing() {
    // Nothing has run in a fresh output folder: --report evaluates no point, starts no
    // run, and says so with exit status 1.
    let (tmp, file) = small("cal-report", |t| t);
    let o = jamdem_output(&["calibrate", file.to_str().unwrap(), "--report"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("no point"), "{}", stderr(&o));
    assert!(!tmp.path().join("out/points/p00/index.csv").exists());
}
