//! Stage-wise scene features: walls removed between stages (the mould of a VPP sample).

mod common;
use common::*;

#[test]
fn a_removed_wall_stops_holding_the_particles() {
    // A sphere rests on a plate 10 mm above the floor; stage 2 removes the plate and the
    // sphere falls onto the floor.
    let text = r#"
version = 1
gravity = [0.0, 0.0, -9.81]
[time]
step = "auto"
[[materials]]
name = "pom"
young = 2.9e9
poisson = 0.35
density = 1410.0
restitution = 0.2
[[particles]]
kind = "list"
material = "pom"
spheres = [{ pos = [0.0, 0.0, 0.0115], radius = 0.0015 }]
[[walls]]
kind = "plane"
name = "floor"
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
[[walls]]
kind = "plane"
name = "plate"
point = [0.0, 0.0, 0.01]
normal = [0.0, 0.0, 1.0]
[[stages]]
name = "rest"
duration = 0.01
[[stages]]
name = "drop"
duration = 0.1
remove_walls = ["plate"]
"#;
    let dir = temp_dir("stages");
    let scene_path = dir.path().join("plate.toml");
    std::fs::write(&scene_path, text).unwrap();
    let out = jamdem()
        .args(["run", "-q", "--out"])
        .arg(dir.path().join("run"))
        .arg(&scene_path)
        .args([
            "--set",
            "output.probes=[\"0.z\", \"plate.fz\"]",
            "--set",
            "output.probe_every=100",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let probes = std::fs::read_to_string(dir.path().join("run/probes.csv")).unwrap();
    let (_, rows) = csv_rows(&probes);
    let last_of = |stage: &str| rows.iter().rev().find(|r| r[2] == stage).unwrap().clone();
    let num = |s: &str| s.parse::<f64>().unwrap();
    let rest = last_of("rest");
    let drop = last_of("drop");
    // On the plate: the centre one radius above it, the plate carrying the weight.
    let weight = 1410.0 * 4.0 / 3.0 * std::f64::consts::PI * 0.0015f64.powi(3) * 9.81;
    assert!(
        (num(&rest[3]) - 0.0115).abs() < 1e-5,
        "rests at {}",
        rest[3]
    );
    assert!(
        rel(-num(&rest[4]), weight) < 0.05,
        "plate load {} vs weight {weight}",
        rest[4]
    );
    // Plate gone: the sphere lies on the floor and the plate carries nothing.
    assert!((num(&drop[3]) - 0.0015).abs() < 1e-5, "ends at {}", drop[3]);
    assert_eq!(num(&drop[4]), 0.0);
}
