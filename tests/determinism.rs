//! Bitwise reproducibility: the same final state on 1 and 2 threads, and after an
//! interruption and `--resume`, as an uninterrupted run.

mod common;
use common::*;
use jamdem::run::{run, RunConfig};
use std::fs;
use std::path::{Path, PathBuf};

/// 300 POM spheres seeded at random in a 20 × 20 × 40 mm box settle under gravity
/// (stage "fall", 100000 steps = 92 ms); stage "press" then moves the lid down at 0.2 m/s for
/// 10000 steps (the lid's motion is part of the checkpointed state).
const SCENE: &str = r#"
version = 1
name = "settle_small"
seed = 11
gravity = [0.0, 0.0, -9.81]

[[materials]]
name = "pom"
young = 2.9e9
poisson = 0.35
density = 1410.0
friction = 0.3
restitution = 0.5

[[particles]]
kind = "random_box"
material = "pom"
count = 300
min = [0.0, 0.0, 0.0]
max = [0.02, 0.02, 0.04]
radius = { min = 0.0012, max = 0.0016 }

# One `box` entry: six inward planes box_xlo … box_zhi; box_zhi is the lid.
[[walls]]
kind = "box"
name = "box"
min = [0.0, 0.0, 0.0]
max = [0.02, 0.02, 0.04]

[[stages]]
name = "fall"
steps = 100000

[[stages]]
name = "press"
steps = 10000
[stages.walls.box_zhi]
velocity = [0.0, 0.0, -0.2]

[output]
series_every = 500
checkpoint_every = 1000
"#;

/// A settled bed of 8000 POM spheres (scenes/data/settled_8000.txt) in the 60 × 60 mm
/// box of bench_settle8k, with a lid just above it that presses 1.4 mm into the bed at
/// 0.5 m/s in stage "press": ~13,000 contacts, enough rows and pairs for the force
/// loops to split into several parallel blocks (300 spheres fit in one).
const BIG: &str = r#"
version = 1
name = "settled_press"
gravity = [0.0, 0.0, -9.81]

[[materials]]
name = "pom"
young = 2.9e9
poisson = 0.35
density = 1410.0
friction = 0.3
restitution = 0.5

[[particles]]
kind = "file"
material = "pom"
path = "@DATA@"

# One `box` entry: six inward planes box_xlo … box_zhi; box_zhi is the lid.
[[walls]]
kind = "box"
name = "box"
min = [0.0, 0.0, 0.0]
max = [0.06, 0.06, 0.0585]

[[stages]]
name = "rest"
steps = 1500

[[stages]]
name = "press"
steps = 2500
[stages.walls.box_zhi]
velocity = [0.0, 0.0, -0.5]

[output]
series_every = 500
checkpoint_every = 1000
"#;

fn scene_file(dir: &Path) -> PathBuf {
    let p = dir.join("settle_small.toml");
    fs::write(&p, SCENE).unwrap();
    p
}

fn big_scene_file(dir: &Path) -> PathBuf {
    let p = dir.join("settled_press.toml");
    let data = root().join("scenes/data/settled_8000.txt");
    fs::write(&p, BIG.replace("@DATA@", &data.display().to_string())).unwrap();
    p
}

fn go(scene: &Path, out: &Path, threads: usize, halt: Option<u64>) -> jamdem::run::RunOutcome {
    run(&RunConfig {
        scene: scene.to_path_buf(),
        out: Some(out.to_path_buf()),
        threads: Some(threads),
        halt_at_step: halt,
        ..Default::default()
    })
    .unwrap_or_else(|e| panic!("{e}"))
}

fn resume(out: &Path, threads: usize) -> jamdem::run::RunOutcome {
    run(&RunConfig {
        resume: Some(out.to_path_buf()),
        threads: Some(threads),
        ..Default::default()
    })
    .unwrap_or_else(|e| panic!("{e}"))
}

fn read(p: PathBuf) -> Vec<u8> {
    fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// First differing line of two files, for the failure message.
fn first_difference(a: &[u8], b: &[u8]) -> String {
    let (a, b) = (String::from_utf8_lossy(a), String::from_utf8_lossy(b));
    for (n, (x, y)) in a.lines().zip(b.lines()).enumerate() {
        if x != y {
            return format!("line {}:\n  {x}\n  {y}", n + 1);
        }
    }
    format!("lengths {} and {}", a.len(), b.len())
}

/// The reference uninterrupted run on 2 threads, shared by the tests of this file.
fn reference() -> &'static (tempfile::TempDir, Vec<u8>, Vec<u8>) {
    static REF: std::sync::OnceLock<(tempfile::TempDir, Vec<u8>, Vec<u8>)> =
        std::sync::OnceLock::new();
    REF.get_or_init(|| {
        let dir = temp_dir("det-ref");
        let scene = scene_file(dir.path());
        let out = dir.path().join("run");
        let o = go(&scene, &out, 2, None);
        // The scene must actually exercise contacts.
        let (touching, _) = o.sim.contact_counts();
        assert!(touching > 100, "only {touching} contacts at the end");
        let fin = read(out.join("final.csv"));
        let series = read(out.join("series.csv"));
        (dir, fin, series)
    })
}

#[test]
fn one_and_two_threads_give_identical_final_state() {
    let (_, fin2, series2) = reference();
    let dir = temp_dir("det-1t");
    let scene = scene_file(dir.path());
    let out = dir.path().join("run");
    go(&scene, &out, 1, None);
    let fin1 = read(out.join("final.csv"));
    assert!(
        fin1 == *fin2,
        "final.csv differs between 1 and 2 threads at {}",
        first_difference(&fin1, fin2)
    );
    let series1 = read(out.join("series.csv"));
    assert!(
        series1 == *series2,
        "series.csv differs between 1 and 2 threads at {}",
        first_difference(&series1, series2)
    );
}

fn interrupted_then_resumed(halt: u64) {
    let (_, fin_ref, series_ref) = reference();
    let dir = temp_dir("det-halt");
    let scene = scene_file(dir.path());
    let out = dir.path().join("run");
    let h = go(&scene, &out, 2, Some(halt));
    assert!(h.halted, "the run did not halt");
    assert_eq!(h.sim.clock.step, halt);
    assert!(
        !out.join("final.csv").exists(),
        "an interrupted run must not write final.csv"
    );
    let r = resume(&out, 2);
    assert!(!r.halted);
    assert_eq!(r.summary.steps, 110000);
    let fin = read(out.join("final.csv"));
    assert!(
        fin == *fin_ref,
        "halt at {halt} + resume: final.csv differs from the uninterrupted run at {}",
        first_difference(&fin, fin_ref)
    );
    let series = read(out.join("series.csv"));
    assert!(
        series == *series_ref,
        "halt at {halt} + resume: series.csv differs at {}",
        first_difference(&series, series_ref)
    );
    let steps: Vec<u64> = r.summary.stages.iter().map(|s| s.steps).collect();
    assert_eq!(steps, vec![100000, 10000], "stage step counts after resume");
}

#[test]
fn resume_inside_the_first_stage_is_bitwise_identical() {
    // 57500: not a multiple of checkpoint_every, so the halt writes its own checkpoint.
    interrupted_then_resumed(57500);
}

#[test]
fn resume_at_the_stage_boundary_is_bitwise_identical() {
    interrupted_then_resumed(100000);
}

#[test]
fn resume_inside_the_moving_wall_stage_is_bitwise_identical() {
    interrupted_then_resumed(105000);
}

/// Reference run of the big bed on 2 threads.
fn big_reference() -> &'static (tempfile::TempDir, Vec<u8>, Vec<u8>) {
    static REF: std::sync::OnceLock<(tempfile::TempDir, Vec<u8>, Vec<u8>)> =
        std::sync::OnceLock::new();
    REF.get_or_init(|| {
        let dir = temp_dir("det-big-ref");
        let scene = big_scene_file(dir.path());
        let out = dir.path().join("run");
        let o = go(&scene, &out, 2, None);
        let (touching, _) = o.sim.contact_counts();
        assert!(touching > 5000, "only {touching} contacts at the end");
        let lid = o
            .sim
            .model
            .walls
            .iter()
            .position(|w| w.name == "box_zhi")
            .unwrap();
        assert!(
            o.sim.wall_loads()[lid].0.z > 0.1,
            "the lid does not press the bed"
        );
        (
            dir,
            read(out.join("final.csv")),
            read(out.join("series.csv")),
        )
    })
}

#[test]
fn big_bed_one_and_two_threads_give_identical_final_state() {
    let (_, fin2, series2) = big_reference();
    let dir = temp_dir("det-big-1t");
    let scene = big_scene_file(dir.path());
    let out = dir.path().join("run");
    go(&scene, &out, 1, None);
    let fin1 = read(out.join("final.csv"));
    assert!(
        fin1 == *fin2,
        "big bed: final.csv differs between 1 and 2 threads at {}",
        first_difference(&fin1, fin2)
    );
    let series1 = read(out.join("series.csv"));
    assert!(
        series1 == *series2,
        "big bed: series.csv differs between 1 and 2 threads at {}",
        first_difference(&series1, series2)
    );
}

#[test]
fn big_bed_resume_inside_the_press_is_bitwise_identical() {
    let (_, fin_ref, series_ref) = big_reference();
    let dir = temp_dir("det-big-halt");
    let scene = big_scene_file(dir.path());
    let out = dir.path().join("run");
    let h = go(&scene, &out, 2, Some(2700));
    assert!(h.halted && h.sim.clock.step == 2700);
    resume(&out, 2);
    let fin = read(out.join("final.csv"));
    assert!(
        fin == *fin_ref,
        "big bed, halt at 2700 + resume: final.csv differs at {}",
        first_difference(&fin, fin_ref)
    );
    let series = read(out.join("series.csv"));
    assert!(
        series == *series_ref,
        "big bed, halt at 2700 + resume: series.csv differs at {}",
        first_difference(&series, series_ref)
    );
}

#[test]
fn output_schedule_does_not_change_the_trajectory() {
    // The run driver advances in batches between output events; the results must not
    // depend on where those events fall.
    let (_, fin_ref, _) = reference();
    let dir = temp_dir("det-sched");
    let scene = scene_file(dir.path());
    let out = dir.path().join("run");
    run(&RunConfig {
        scene: scene.clone(),
        out: Some(out.clone()),
        threads: Some(2),
        overrides: vec![
            "output.series_every=333".into(),
            "output.checkpoint_every=0".into(),
        ],
        ..Default::default()
    })
    .unwrap_or_else(|e| panic!("{e}"));
    let fin = read(out.join("final.csv"));
    assert!(
        fin == *fin_ref,
        "series_every 333 vs 500: final.csv differs at {}",
        first_difference(&fin, fin_ref)
    );
}

#[test]
fn step_and_step_many_are_bitwise_the_same() {
    let dir = temp_dir("det-batch");
    let path = big_scene_file(dir.path());
    let scene = jamdem::scene::Scene::load(&path, &[]).unwrap_or_else(|e| panic!("{e}"));
    let state = |batches: &[u64]| {
        let mut sim = build(&scene);
        sim.begin_stage(scene.stage_motions(1)); // the lid moves
        for &b in batches {
            sim.step_many(b).unwrap_or_else(|e| panic!("{e}"));
        }
        assert_eq!(sim.clock.step, 300);
        let p = &sim.particles;
        (
            p.pos.clone(),
            p.vel.clone(),
            p.omega.clone(),
            sim.model.walls.iter().map(|w| w.offset).collect::<Vec<_>>(),
        )
    };
    let singles = state(&[1; 300]);
    let one_batch = state(&[300]);
    let mixed = state(&[7, 1, 100, 13, 179]);
    assert!(
        singles == one_batch,
        "300 × step_many(1) differs from step_many(300)"
    );
    assert!(
        singles == mixed,
        "300 × step_many(1) differs from batches 7+1+100+13+179"
    );
    // and step() is step_many(1)
    let mut sim = build(&scene);
    sim.begin_stage(scene.stage_motions(1));
    for _ in 0..300 {
        sim.step().unwrap_or_else(|e| panic!("{e}"));
    }
    assert!(
        sim.particles.pos == singles.0 && sim.particles.vel == singles.1,
        "300 × step() differs from 300 × step_many(1)"
    );
}

#[test]
fn big_bed_with_rolling_resistance_is_thread_count_independent() {
    // The rolling-resistance variant of the pair and wall kernels, on the 8k bed.
    let dir = temp_dir("det-big-rolling");
    let scene = big_scene_file(dir.path());
    let finals: Vec<Vec<u8>> = [1, 2]
        .iter()
        .map(|&threads| {
            let out = dir.path().join(format!("run{threads}"));
            run(&RunConfig {
                scene: scene.clone(),
                out: Some(out.clone()),
                threads: Some(threads),
                overrides: vec![
                    "contact.rolling=true".into(),
                    "materials.0.rolling_friction=0.05".into(),
                    "stages.0.steps=500".into(),
                    "stages.1.steps=500".into(),
                ],
                ..Default::default()
            })
            .unwrap_or_else(|e| panic!("{e}"));
            read(out.join("final.csv"))
        })
        .collect();
    assert!(
        finals[0] == finals[1],
        "rolling: final.csv differs between 1 and 2 threads at {}",
        first_difference(&finals[0], &finals[1])
    );
}

/// The settling bed of `SCENE` inside a pressurised sleeve clamped to the floor and the
/// lid and slightly inflated (an empty vacuum bag would collapse onto the falling grains):
/// grains, nodes, springs and the follower pressure together.
fn membrane_scene(dir: &Path) -> PathBuf {
    let text = SCENE
        .replace(
            r#"kind = "random_box"
material = "pom"
count = 300
min = [0.0, 0.0, 0.0]
max = [0.02, 0.02, 0.04]"#,
            r#"kind = "random_cylinder"
material = "pom"
count = 160
base = [0.01, 0.01, 0.0016]
cylinder_radius = 0.0080
length = 0.0368"#,
        )
        .replace("steps = 100000", "steps = 3000")
        .replace("steps = 10000", "steps = 2000")
        .replace(
            "[output]",
            r#"[[materials]]
name = "pe"
young = 1.0e7
poisson = 0.45
density = 950.0

[[membranes]]
name = "sleeve"
base = [0.01, 0.01, 0.0]
radius = 0.0090
length = 0.04
thickness = 1.5e-4
young = 1.0e7
density = 950.0
material = "pe"
pressure = -200.0
clamp_to = ["box_zlo", "box_zhi"]

[output]"#,
        );
    let p = dir.join("membrane.toml");
    fs::write(&p, text).unwrap();
    p
}

#[test]
fn membrane_runs_are_identical_on_one_and_two_threads_and_after_resume() {
    let dir = temp_dir("det_membrane");
    let scene = membrane_scene(dir.path());
    let a = go(&scene, &dir.path().join("t1"), 1, None);
    assert!(a.sim.model.membranes.len() == 1 && a.sim.particles.len() > 1000);
    go(&scene, &dir.path().join("t2"), 2, None);
    // Interrupted mid-stage and resumed on the other thread count.
    go(&scene, &dir.path().join("r"), 1, Some(3500));
    resume(&dir.path().join("r"), 2);
    let f1 = read(dir.path().join("t1/final.csv"));
    assert_eq!(f1, read(dir.path().join("t2/final.csv")), "1 vs 2 threads");
    assert_eq!(f1, read(dir.path().join("r/final.csv")), "resumed");
    assert_eq!(
        read(dir.path().join("t1/series.csv")),
        read(dir.path().join("t2/series.csv"))
    );
}
