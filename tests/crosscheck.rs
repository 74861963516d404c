//! Cross-checks against LIGGGHTS-PUBLIC 3.8 and YADE 2023.02a (Debian packages, installed
//! by scripts/test.sh): `jamdem crosscheck` runs jamdem with each peer's formulation and
//! the peer itself on the same scene and fails when a declared tolerance breaks. The
//! tolerances live in the scenes' `[crosscheck]` tables (1 % on impacts, 2 % on rebound
//! velocities, as issue 3 states). A missing peer is a failure, never a skip.
//!
//! The long cases (the 8,000-sphere settle, the oedometric compression) are `#[ignore]`:
//! `cargo test --release --test crosscheck -- --ignored` (CI runs them).

mod common;
use common::*;
use std::process::Command;

/// Run `jamdem crosscheck SCENE --with PEERS [--set …]`; assert it passes and wrote a
/// report with its plots; return the report.
fn crosscheck(scene: &str, with: &str, sets: &[&str]) -> String {
    let dir = temp_dir("crosscheck");
    let mut c = jamdem();
    c.args(["crosscheck", scene, "--with", with, "--out"])
        .arg(dir.path());
    for s in sets {
        c.args(["--set", s]);
    }
    let out = c.output().expect("jamdem runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("{stdout}{stderr}");
    assert!(
        out.status.success(),
        "crosscheck of {scene} {sets:?} failed:\n{stdout}{stderr}"
    );
    let report = std::fs::read_to_string(dir.path().join("report.md")).expect("report.md");
    assert!(report.contains("All tolerances hold."), "{report}");
    for line in report.lines().filter(|l| l.starts_with("![")) {
        let png = line.split('(').nth(1).unwrap().trim_end_matches(')');
        let bytes = std::fs::read(dir.path().join(png)).expect("plot written");
        assert_eq!(&bytes[1..4], b"PNG", "{png} is a PNG");
    }
    report
}

#[test]
fn two_spheres_elastic_match_both_peers() {
    crosscheck("scenes/crosscheck/two_sphere.toml", "both", &[]);
}

#[test]
fn two_spheres_damped_match_both_peers() {
    // LIGGGHTS lets the force go tensile, YADE clips it with Thornton's damping: jamdem
    // reproduces each with its options.
    let r = crosscheck(
        "scenes/crosscheck/two_sphere.toml",
        "both",
        &["materials.0.restitution=0.5"],
    );
    assert!(r.contains("contact.tension: true → false"), "{r}");
}

#[test]
fn chung_ooi_test1_two_spheres() {
    crosscheck("scenes/chung_ooi/test1_glass.toml", "both", &[]);
    crosscheck("scenes/chung_ooi/test1_limestone.toml", "both", &[]);
}

#[test]
fn chung_ooi_test2_sphere_on_a_rigid_plane() {
    crosscheck("scenes/chung_ooi/test2_al.toml", "both", &[]);
    crosscheck("scenes/chung_ooi/test2_mg.toml", "both", &[]);
}

#[test]
fn chung_ooi_test3_restitution_sweep() {
    for e in ["0.2", "0.5", "0.8"] {
        crosscheck(
            "scenes/chung_ooi/test3.toml",
            "both",
            &[&format!("materials.0.restitution={e}")],
        );
    }
}

#[test]
fn oblique_impact_rebound_and_spin() {
    // 30° from the normal (sticks, then slides) and 15° (mostly sticking).
    crosscheck("scenes/crosscheck/oblique_wall.toml", "both", &[]);
    crosscheck(
        "scenes/crosscheck/oblique_wall.toml",
        "both",
        &["particles.0.spheres.0.vel=[0.2588190451, 0.0, -0.9659258263]"],
    );
}

#[test]
fn programmed_lid_squeezing_a_sphere() {
    // A displacement program goes to the peers as constant-velocity runs.
    crosscheck("scenes/crosscheck/squeeze_program.toml", "both", &[]);
}

#[test]
fn a_sphere_rolling_to_rest_on_a_plane_matches_liggghts() {
    // μ_r 0.1 (0.143 s to rest) and 0.5 (0.029 s): speed and spin against time.
    let r = crosscheck("scenes/crosscheck/rolling_plane.toml", "liggghts", &[]);
    assert!(
        r.contains("contact.rolling_stiffness: epsd → epsd2"),
        "the report names the rolling spring switched: {r}"
    );
    crosscheck(
        "scenes/crosscheck/rolling_plane.toml",
        "liggghts",
        &["materials.0.rolling_friction=0.5"],
    );
}

#[test]
fn two_spheres_rolled_against_each_other_match_liggghts() {
    // The torque through the elastic branch and along the cap, μ_r 0.1 and 0.5.
    crosscheck("scenes/crosscheck/rolling_pair.toml", "liggghts", &[]);
    crosscheck(
        "scenes/crosscheck/rolling_pair.toml",
        "liggghts",
        &["materials.0.rolling_friction=0.5"],
    );
}

#[test]
fn rolling_resistance_goes_to_liggghts_as_epsd2_with_the_pair_table() {
    // Two materials of μ_r 0.2 and 0.6 and an [[interactions]] entry: LIGGGHTS gets
    // jamdem's pair table as its per-type-pair matrix, and its rolling law is named.
    let dir = temp_dir("export");
    let out = jamdem()
        .args([
            "export",
            "--to",
            "liggghts",
            "tests/scenes_export/rolling_two_materials.toml",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let deck = std::fs::read_to_string(dir.path().join("in.jamdem")).unwrap();
    // Types: 1 "a" (μ_r 0.2), 2 "b" (μ_r 0.6), 3 the rigid floor. a–a 0.2, a–b from
    // [[interactions]] 0.35, b–b 0.6; a rigid wall takes the sphere's.
    assert!(
        deck.contains(
            "coefficientRollingFriction peratomtypepair 3 2e-1 3.5e-1 2e-1 3.5e-1 6e-1 6e-1 2e-1 6e-1 0e0"
        ),
        "{deck}"
    );
    assert!(
        deck.contains("pair_style      gran model hertz tangential history rolling_friction epsd2"),
        "{deck}"
    );
    assert!(
        deck.contains("wall/gran model hertz tangential history rolling_friction epsd2 primitive"),
        "{deck}"
    );
    assert!(deck.contains("# note: rolling resistance: LIGGGHTS `rolling_friction epsd2`"));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        format!("{stdout}{stderr}").contains("k_r = k_t R*²"),
        "the export report states the convention: {stdout}{stderr}"
    );
    // LIGGGHTS accepts it and runs it to the end.
    let run = Command::new("liggghts")
        .args(["-in", "in.jamdem"])
        .current_dir(dir.path())
        .env("OMP_NUM_THREADS", "1")
        .output()
        .expect("liggghts is installed (scripts/test.sh installs it)");
    let log = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success() && !log.contains("ERROR"), "{log}");
}

#[test]
fn features_a_peer_lacks_are_refused_by_name() {
    let cases = [
        // YADE has no analytic cylinder wall.
        (
            "yade",
            "tests/scenes_export/cylinder_drop.toml",
            &[][..],
            "cylinder",
        ),
        // YADE's Mindlin law has no EPSD rolling spring (its moment law is another one).
        (
            "yade",
            "scenes/two_sphere.toml",
            &["contact.rolling=true"][..],
            "rolling",
        ),
        // An oblique plane (the incline) is not a LIGGGHTS primitive.
        ("liggghts", "scenes/incline.toml", &[][..], "oblique plane"),
    ];
    for (peer, scene, sets, word) in cases {
        let dir = temp_dir("export");
        let mut c = jamdem();
        c.args(["export", "--to", peer, scene, "--out"])
            .arg(dir.path());
        for s in sets {
            c.args(["--set", s]);
        }
        let out = c.output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        println!("{peer} {scene}: {err}");
        assert!(!out.status.success(), "{peer} {scene} should be refused");
        assert!(
            err.contains(word) && err.contains(peer),
            "the error should name `{word}` and {peer}: {err}"
        );
    }
}

#[test]
fn a_cylinder_goes_to_liggghts_as_a_primitive() {
    let dir = temp_dir("export");
    let out = jamdem()
        .args([
            "export",
            "--to",
            "liggghts",
            "tests/scenes_export/cylinder_drop.toml",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let deck = std::fs::read_to_string(dir.path().join("in.jamdem")).unwrap();
    assert!(deck.contains("zcylinder 1e-2 0e0 0e0"), "{deck}");
    // LIGGGHTS runs it to the end.
    let run = Command::new("liggghts")
        .args(["-in", "in.jamdem"])
        .current_dir(dir.path())
        .env("OMP_NUM_THREADS", "1")
        .output()
        .expect("liggghts is installed (scripts/test.sh installs it)");
    let log = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success() && !log.contains("ERROR"), "{log}");
    assert!(dir.path().join("final.dump").exists());
}

#[test]
#[ignore = "about 6 minutes: 250k steps of 8,000 spheres in jamdem and LIGGGHTS"]
fn settled_bed_packing_and_coordination_match_liggghts() {
    crosscheck("scenes/crosscheck/settle8k.toml", "liggghts", &[]);
}

#[test]
#[ignore = "about 5 minutes: 13,800 steps of 8,000 spheres in jamdem (twice), LIGGGHTS and YADE"]
fn oedometric_force_displacement_matches_both_peers() {
    // The lid's force against its displacement, and the sliding fraction at the end.
    crosscheck("scenes/crosscheck/oedometer8k.toml", "both", &[]);
}

#[test]
#[ignore = "about 1.5 minutes: 13,800 steps of 8,000 spheres in jamdem and LIGGGHTS, twice"]
fn oedometric_compression_with_rolling_resistance_matches_liggghts() {
    // μ_r 0.1 and 0.5 (EPSD2 in both codes). The rolling resistance stiffens the bed to
    // 2.7 and 3.4 kN at the end, where single grain–grain overlaps pass the default guard
    // of 5 % of the radius (LIGGGHTS has none): the guard is raised to 10 %.
    for mu_r in ["0.1", "0.5"] {
        let r = crosscheck(
            "scenes/crosscheck/oedometer8k.toml",
            "liggghts",
            &[
                "contact.rolling=true",
                &format!("materials.0.rolling_friction={mu_r}"),
                "limits.max_overlap_ratio=0.1",
            ],
        );
        assert!(r.contains("sliding fraction"), "{r}");
    }
}
