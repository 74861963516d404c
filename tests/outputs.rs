//! Run outputs: HDF5 snapshots and VTK frames pass tests/py/check_outputs.py; final.csv
//! and summary.json have the documented layout.

mod common;
use common::*;
use jamdem::run::{run, RunConfig};
use std::process::Command;

#[test]
fn snapshots_vtk_final_and_summary() {
    let dir = temp_dir("outputs");
    let out = dir.path().join("run");
    let cfg = RunConfig {
        scene: scene_path("scenes/two_sphere.toml"),
        out: Some(out.clone()),
        overrides: vec![
            "output.snapshot_every=200".into(),
            "output.vtk_every=200".into(),
        ],
        threads: Some(1),
        ..Default::default()
    };
    let o = run(&cfg).unwrap_or_else(|e| panic!("{e}"));
    let n_steps = o.summary.steps;
    // step 0 plus every 200 steps
    let expected_frames = 1 + n_steps / 200;
    let snaps = std::fs::read_dir(out.join("snapshots"))
        .map(|d| d.count() as u64)
        .unwrap_or(0);
    assert_eq!(snaps, expected_frames, "snapshots for {n_steps} steps");

    let py = Command::new("python3")
        .arg(root().join("tests/py/check_outputs.py"))
        .arg(&out)
        .output()
        .expect("python3 not runnable");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&py.stdout),
        String::from_utf8_lossy(&py.stderr)
    );
    println!("{text}");
    assert!(
        py.status.success(),
        "check_outputs.py failed ({:?}):\n{text}",
        py.status.code()
    );
    assert!(text.contains("vtu"), "{text}");

    let fin = std::fs::read_to_string(out.join("final.csv")).unwrap();
    let mut lines = fin.lines();
    assert_eq!(
        lines.next(),
        Some("id,x,y,z,vx,vy,vz,wx,wy,wz,radius,material")
    );
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 2, "one row per particle");
    for (k, r) in rows.iter().enumerate() {
        let f: Vec<&str> = r.split(',').collect();
        assert_eq!(f.len(), 12, "{r}");
        assert_eq!(f[0], k.to_string(), "rows in id order");
        assert_eq!(f[11], "pom");
        for v in &f[1..11] {
            assert!(v.parse::<f64>().is_ok_and(f64::is_finite), "{r}");
        }
        assert_eq!(f[10].parse::<f64>().unwrap(), 0.0015);
    }

    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let stages = s["stages"].as_array().expect("summary.json: stages array");
    assert_eq!(stages.len(), 1);
    let st = &stages[0];
    assert_eq!(st["name"], "impact");
    assert_eq!(st["steps"].as_u64(), Some(n_steps));
    assert!(
        st["wall_seconds"].as_f64().is_some_and(|x| x >= 0.0),
        "{st}"
    );
    assert!(
        st["particle_steps_per_second"]
            .as_f64()
            .is_some_and(|x| x > 0.0),
        "{st}"
    );
    assert_eq!(s["steps"].as_u64(), Some(n_steps));
    assert_eq!(s["particles"].as_u64(), Some(2));

    let series = std::fs::read_to_string(out.join("series.csv")).unwrap();
    assert!(
        series.starts_with("step,time_s,stage,kinetic_j"),
        "{}",
        series.lines().next().unwrap_or("")
    );
    // rows at step 0 and every 10 steps (series_every = 10)
    assert_eq!(series.lines().count() as u64, 1 + 1 + n_steps / 10);
}
