//! The run folder and the saved states (issue 16, items 2–4): a fresh run refuses a
//! folder holding another run's outputs unless `--force`, which deletes only those; a
//! second run into a folder being written is refused and a killed run's lock is taken
//! over; `--resume` and `--start-from` refuse a state of another scene (naming the keys
//! that differ; `--start-from` takes a changed time step) and a damaged file (by its
//! checksum), never panic; `particles.pvd` lists
//! every frame after a resume. Each case is a reproducer that the d9cbbbb binary got
//! wrong (it panicked, exited 0 with a mixed folder, or dropped frames).

mod common;
use common::*;
use std::path::Path;
use std::process::Output;

/// Run `jamdem ARGS` to its end.
fn call(args: &[&str]) -> Output {
    jamdem().args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A refusal: a non-zero exit that is not a panic (Rust's 101), with a message that
/// contains every one of `words`.
fn assert_refused(o: &Output, words: &[&str]) {
    let err = stderr(o);
    assert!(!o.status.success(), "accepted:\n{err}");
    assert_ne!(o.status.code(), Some(101), "panicked:\n{err}");
    assert!(!err.contains("panicked"), "panicked:\n{err}");
    for w in words {
        assert!(err.contains(w), "no `{w}` in:\n{err}");
    }
}

fn assert_ok(o: &Output) {
    assert!(o.status.success(), "failed:\n{}", stderr(o));
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// two_sphere (1,038 steps) halted at step 500 into `dir`, frames every 200 steps.
fn halted_two_sphere(dir: &Path) {
    assert_ok(&call(&[
        "run",
        "scenes/two_sphere.toml",
        "-q",
        "--out",
        s(dir),
        "--set",
        "output.vtk_every=200",
        "--halt-at-step",
        "500",
    ]));
}

#[test]
fn a_fresh_run_over_another_runs_outputs_is_refused_and_force_deletes_only_those() {
    let dir = temp_dir("folder-mix");
    let d = dir.path();
    halted_two_sphere(d);
    // What another run (with probes and snapshots) would have left, and a user's file.
    std::fs::write(d.join("probes.csv"), "step\n1\n").unwrap();
    std::fs::create_dir_all(d.join("snapshots")).unwrap();
    std::fs::write(d.join("notes.txt"), "mine").unwrap();
    let before = std::fs::read(d.join("checkpoint.bin")).unwrap();

    let o = call(&["run", "scenes/box_stress.toml", "-q", "--out", s(d)]);
    assert_refused(
        &o,
        &[
            "holds the outputs of another run",
            "--force",
            "checkpoint.bin",
        ],
    );
    assert_eq!(std::fs::read(d.join("checkpoint.bin")).unwrap(), before);

    let o = call(&[
        "run",
        "scenes/two_sphere.toml",
        "-q",
        "--force",
        "--out",
        s(d),
    ]);
    assert_ok(&o);
    assert!(
        !d.join("probes.csv").exists(),
        "the old probes.csv survived --force"
    );
    assert!(
        !d.join("snapshots").exists(),
        "the old snapshots/ survived --force"
    );
    assert!(!d.join("vtk").exists(), "the old frames survived --force");
    assert!(
        d.join("notes.txt").exists(),
        "--force deleted a file no run wrote"
    );
    assert!(
        !d.join(".jamdem.lock").exists(),
        "the lock outlived the run"
    );
    // The folder now holds the one finished run: final.csv of its last step.
    let fin = std::fs::read_to_string(d.join("summary.json")).unwrap();
    assert!(fin.contains("\"steps\": 1038"), "{fin}");
}

#[test]
fn a_run_into_a_folder_being_written_is_refused_and_a_killed_runs_lock_is_taken_over() {
    let dir = temp_dir("folder-lock");
    let d = dir.path();
    // A long run (the box compression, about a minute), killed once it has its lock.
    let mut first = jamdem()
        .args(["run", "scenes/box_stress.toml", "-q", "--out", s(d)])
        .args(["--set", "output.checkpoint_every=200"])
        .spawn()
        .unwrap();
    let lock = d.join(".jamdem.lock");
    let t0 = std::time::Instant::now();
    while !(lock.exists() && d.join("checkpoint.bin").exists()) {
        assert!(
            t0.elapsed().as_secs() < 120,
            "no lock and checkpoint in 120 s"
        );
        assert!(
            first.try_wait().unwrap().is_none(),
            "the first run ended early"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let o = call(&[
        "run",
        "scenes/box_stress.toml",
        "-q",
        "--force",
        "--out",
        s(d),
    ]);
    assert_refused(&o, &["is in use", &first.id().to_string()]);
    let o = call(&["run", "-q", "--resume", s(d), "--halt-at-step", "400"]);
    assert_refused(&o, &["is in use"]);

    first.kill().unwrap(); // SIGKILL: the lock stays behind
    first.wait().unwrap();
    assert!(lock.exists());
    let o = call(&["run", "--resume", s(d), "--halt-at-step", "400"]);
    assert_ok(&o);
    assert!(stderr(&o).contains("no longer runs"), "{}", stderr(&o));
    assert!(!lock.exists());
}

#[test]
fn resume_refuses_a_checkpoint_of_another_scene_in_both_directions() {
    let (a, b) = (temp_dir("ck-two"), temp_dir("ck-box"));
    halted_two_sphere(a.path());
    assert_ok(&call(&[
        "run",
        "scenes/box_stress.toml",
        "-q",
        "--out",
        s(b.path()),
        "--halt-at-step",
        "100",
    ]));
    let (ca, cb) = (
        a.path().join("checkpoint.bin"),
        b.path().join("checkpoint.bin"),
    );
    let (ka, kb) = (std::fs::read(&ca).unwrap(), std::fs::read(&cb).unwrap());
    // The two-sphere state in the box folder (panicked in Simulation::restore) and the
    // reverse (exited 0 with 250 particles in a two-sphere folder).
    std::fs::write(&cb, &ka).unwrap();
    let o = call(&["run", "-q", "--resume", s(b.path())]);
    assert_refused(&o, &["written by another scene", "materials.0"]);
    std::fs::write(&ca, &kb).unwrap();
    let o = call(&["run", "-q", "--resume", s(a.path())]);
    assert_refused(&o, &["written by another scene", "materials.0.restitution"]);
}

#[test]
fn a_damaged_checkpoint_is_refused_by_its_checksum() {
    let dir = temp_dir("ck-damage");
    let d = dir.path();
    halted_two_sphere(d);
    let ck = d.join("checkpoint.bin");
    let good = std::fs::read(&ck).unwrap();
    // One flipped bit anywhere (header, scene text, state), and a truncated file.
    for at in [9, 40, good.len() / 2, good.len() - 1] {
        let mut bad = good.clone();
        bad[at] ^= 0x10;
        std::fs::write(&ck, &bad).unwrap();
        let o = call(&["run", "-q", "--resume", s(d)]);
        assert_refused(&o, &["checkpoint.bin is not a usable checkpoint"]);
    }
    std::fs::write(&ck, &good[..good.len() - 7]).unwrap();
    assert_refused(
        &call(&["run", "-q", "--resume", s(d)]),
        &["truncated or damaged"],
    );
    // The intact file resumes and finishes.
    std::fs::write(&ck, &good).unwrap();
    assert_ok(&call(&["run", "-q", "--resume", s(d)]));
}

/// A two-stage scene whose first stage saves its state.
const TWO_STAGES: &str = r#"version = 1
[[materials]]
name = "pom"
young = 2.9e9
poisson = 0.35
density = 1410.0
[[particles]]
kind = "list"
material = "pom"
spheres = [{ pos = [0.0, 0.0, 0.01], radius = 0.0015, vel = [0.0, 0.0, -0.1] }]
[[stages]]
name = "first"
steps = 50
save_state = true
[[stages]]
name = "second"
steps = 50
"#;

#[test]
fn start_from_refuses_a_state_whose_stages_ran_with_other_values() {
    let dir = temp_dir("start-from");
    let scene = dir.path().join("two.toml");
    std::fs::write(&scene, TWO_STAGES).unwrap();
    let prep = dir.path().join("prep");
    assert_ok(&call(&["run", s(&scene), "-q", "--out", s(&prep)]));
    let state = prep.join("state_first.bin");
    let from = |out: &str, set: &str| {
        call(&[
            "run",
            s(&scene),
            "-q",
            "--out",
            s(&dir.path().join(out)),
            "--start-from",
            s(&state),
            "--set",
            set,
        ])
    };
    // A later stage, the outputs and the guards may differ …
    assert_ok(&from("later", "stages.1.steps=80"));
    assert_ok(&from("guards", "limits.max_overlap_ratio=0.1"));
    // … and the time step: the saved state goes on at the new one (half the automatic
    // step here, within the rounding of the summary's number).
    assert_ok(&from("restep", "time.safety=0.1"));
    let dt = |run: &Path| {
        let j: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap())
                .unwrap();
        j["time_step"].as_f64().unwrap()
    };
    let (before, after) = (dt(&prep), dt(&dir.path().join("restep")));
    assert!(
        (after / before - 0.5).abs() < 1e-12,
        "time step {after} s after {before} s"
    );
    // … what ran before the state was saved may not, nor the mass scale (the saved
    // masses carry it).
    assert_refused(
        &from("young", "materials.0.young=3e9"),
        &[
            "written by another scene",
            "materials.0.young: 2900000000.0 there, 3000000000.0 here",
        ],
    );
    assert_refused(
        &from("steps", "stages.0.steps=60"),
        &["stages.0.steps: 50 there, 60 here"],
    );
    assert_refused(
        &from("mass", "time.mass_scale=4.0"),
        &["time.mass_scale: 1.0 there, 4.0 here"],
    );
}

#[test]
fn resume_keeps_every_frame_in_the_vtk_index() {
    let (a, b) = (temp_dir("pvd-halt"), temp_dir("pvd-whole"));
    halted_two_sphere(a.path());
    assert_ok(&call(&["run", "-q", "--resume", s(a.path())]));
    assert_ok(&call(&[
        "run",
        "scenes/two_sphere.toml",
        "-q",
        "--out",
        s(b.path()),
        "--set",
        "output.vtk_every=200",
    ]));
    let pvd = |d: &Path| std::fs::read_to_string(d.join("particles.pvd")).unwrap();
    let (resumed, whole) = (pvd(a.path()), pvd(b.path()));
    // Steps 0, 200, …, 1000 at the same times as in an uninterrupted run (the halted run
    // had written 0, 200 and 400; the index used to restart at 600).
    assert_eq!(resumed.matches("<DataSet").count(), 6, "{resumed}");
    assert_eq!(resumed, whole);
}

/// `--force` deletes the names of `RUN_FILES`: a run with every output on (the VPP
/// sample's stress–strain files and plot, probes, snapshots, frames, checkpoints, a saved
/// state) writes nothing else, so none of its files would survive.
#[test]
fn a_run_writes_only_files_that_force_knows() {
    let dir = temp_dir("run-files");
    let d = dir.path();
    let mut args: Vec<String> = ["run", "scenes/vpp_small.toml", "-q", "--out", s(d)]
        .map(String::from)
        .to_vec();
    // The fill (the grains grown to size, 0.02 s) as shipped; every later stage a few steps.
    let sets = [
        "stages.1.duration=1e-5",
        "stages.2.duration=1e-5",
        "stages.3.until.max_duration=1e-5",
        "stages.4.duration=1e-5",
        "stages.5.duration=1e-5",
        "stages.6.duration=1e-5",
        "output.series_every=500",
        "output.vtk_every=8000",
        "output.snapshot_every=8000",
        "output.checkpoint_every=8000",
        "output.probes=[\"0.x\", \"top.fz\"]",
        "output.stress_box={min = [-0.01, -0.01, 0.0], max = [0.01, 0.01, 0.05]}",
    ];
    for set in sets {
        args.extend(["--set".to_string(), set.to_string()]);
    }
    let o = jamdem().args(&args).output().unwrap();
    assert_ok(&o);
    let names: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    for must in [
        "stress_strain.csv",
        "probes.csv",
        "snapshots",
        "vtk",
        "state_settle.bin",
    ] {
        assert!(names.iter().any(|n| n == must), "no {must} in {names:?}");
    }
    let unknown: Vec<&String> = names
        .iter()
        .filter(|n| !jamdem::run::is_run_file(n))
        .collect();
    assert!(
        unknown.is_empty(),
        "the run wrote {unknown:?}, which --force would not delete (run::RUN_FILES: {:?})",
        jamdem::run::RUN_FILES
    );
}
