//! Bitwise reproducibility: the same final state on 1 and 2 threads, and after an
//! interruption and `--resume`, as an uninterrupted run.

mod common;
use common::*;
use jamdem::run::{run, RunConfig};
use std::path::PathBuf;

/// tests/scenes/settle_small.toml: 300 POM spheres settle in a box (stage "fall", 100000
/// steps), then the lid presses down (stage "press", 10000 steps).
fn scene_file() -> PathBuf {
    test_scene("settle_small.toml")
}

/// tests/scenes/settled_press.toml: the settled 8000-sphere bed of bench_settle8k pressed
/// by its lid (~13,000 contacts, enough rows and pairs for several parallel blocks).
fn big_scene_file() -> PathBuf {
    test_scene("settled_press.toml")
}

/// The reference uninterrupted run on 2 threads, shared by the tests of this file.
fn reference() -> &'static (tempfile::TempDir, Vec<u8>, Vec<u8>) {
    static REF: std::sync::OnceLock<(tempfile::TempDir, Vec<u8>, Vec<u8>)> =
        std::sync::OnceLock::new();
    REF.get_or_init(|| {
        let dir = temp_dir("det-ref");
        let scene = scene_file();
        let out = dir.path().join("run");
        let o = run_scene(&scene, &out, 2, None);
        // The scene must actually exercise contacts.
        let (touching, _) = o.sim.contact_counts();
        assert!(touching > 100, "only {touching} contacts at the end");
        let fin = read_bytes(out.join("final.csv"));
        let series = read_bytes(out.join("series.csv"));
        (dir, fin, series)
    })
}

#[test]
fn one_and_two_threads_give_identical_final_state() {
    let (_, fin2, series2) = reference();
    let dir = temp_dir("det-1t");
    let scene = scene_file();
    let out = dir.path().join("run");
    run_scene(&scene, &out, 1, None);
    let fin1 = read_bytes(out.join("final.csv"));
    assert!(
        fin1 == *fin2,
        "final.csv differs between 1 and 2 threads at {}",
        first_difference(&fin1, fin2)
    );
    let series1 = read_bytes(out.join("series.csv"));
    assert!(
        series1 == *series2,
        "series.csv differs between 1 and 2 threads at {}",
        first_difference(&series1, series2)
    );
}

fn interrupted_then_resumed(halt: u64) {
    let (_, fin_ref, series_ref) = reference();
    let dir = temp_dir("det-halt");
    let scene = scene_file();
    let out = dir.path().join("run");
    let h = run_scene(&scene, &out, 2, Some(halt));
    assert!(h.halted, "the run did not halt");
    assert_eq!(h.sim.clock.step, halt);
    assert!(
        !out.join("final.csv").exists(),
        "an interrupted run must not write final.csv"
    );
    let r = resume_run(&out, 2);
    assert!(!r.halted);
    assert_eq!(r.summary.steps, 110000);
    let fin = read_bytes(out.join("final.csv"));
    assert!(
        fin == *fin_ref,
        "halt at {halt} + resume: final.csv differs from the uninterrupted run at {}",
        first_difference(&fin, fin_ref)
    );
    let series = read_bytes(out.join("series.csv"));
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
        let scene = big_scene_file();
        let out = dir.path().join("run");
        let o = run_scene(&scene, &out, 2, None);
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
            read_bytes(out.join("final.csv")),
            read_bytes(out.join("series.csv")),
        )
    })
}

#[test]
fn big_bed_one_and_two_threads_give_identical_final_state() {
    let (_, fin2, series2) = big_reference();
    let dir = temp_dir("det-big-1t");
    let scene = big_scene_file();
    let out = dir.path().join("run");
    run_scene(&scene, &out, 1, None);
    let fin1 = read_bytes(out.join("final.csv"));
    assert!(
        fin1 == *fin2,
        "big bed: final.csv differs between 1 and 2 threads at {}",
        first_difference(&fin1, fin2)
    );
    let series1 = read_bytes(out.join("series.csv"));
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
    let scene = big_scene_file();
    let out = dir.path().join("run");
    let h = run_scene(&scene, &out, 2, Some(2700));
    assert!(h.halted && h.sim.clock.step == 2700);
    resume_run(&out, 2);
    let fin = read_bytes(out.join("final.csv"));
    assert!(
        fin == *fin_ref,
        "big bed, halt at 2700 + resume: final.csv differs at {}",
        first_difference(&fin, fin_ref)
    );
    let series = read_bytes(out.join("series.csv"));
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
    let scene = scene_file();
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
    let fin = read_bytes(out.join("final.csv"));
    assert!(
        fin == *fin_ref,
        "series_every 333 vs 500: final.csv differs at {}",
        first_difference(&fin, fin_ref)
    );
}

#[test]
fn step_and_step_many_are_bitwise_the_same() {
    let path = big_scene_file();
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
    let scene = big_scene_file();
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
            read_bytes(out.join("final.csv"))
        })
        .collect();
    assert!(
        finals[0] == finals[1],
        "rolling: final.csv differs between 1 and 2 threads at {}",
        first_difference(&finals[0], &finals[1])
    );
}

/// tests/scenes/settle_membrane.toml: the settling bed inside a pressurised sleeve clamped
/// to the floor and the lid (grains, nodes, springs and the follower pressure together).
fn membrane_scene() -> PathBuf {
    test_scene("settle_membrane.toml")
}

#[test]
fn membrane_runs_are_identical_on_one_and_two_threads_and_after_resume() {
    let dir = temp_dir("det_membrane");
    let scene = membrane_scene();
    let a = run_scene(&scene, &dir.path().join("t1"), 1, None);
    assert!(a.sim.model.membranes.len() == 1 && a.sim.particles.len() > 1000);
    run_scene(&scene, &dir.path().join("t2"), 2, None);
    // Interrupted mid-stage and resumed on the other thread count.
    run_scene(&scene, &dir.path().join("r"), 1, Some(3500));
    resume_run(&dir.path().join("r"), 2);
    let f1 = read_bytes(dir.path().join("t1/final.csv"));
    assert_eq!(
        f1,
        read_bytes(dir.path().join("t2/final.csv")),
        "1 vs 2 threads"
    );
    assert_eq!(f1, read_bytes(dir.path().join("r/final.csv")), "resumed");
    assert_eq!(
        read_bytes(dir.path().join("t1/series.csv")),
        read_bytes(dir.path().join("t2/series.csv"))
    );
}
