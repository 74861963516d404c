//! Rolling resistance (EPSD2): a sphere rolling on a plane slows down at the rate the
//! full resisting torque `μ_r R m g` gives, `a = −(5/7) μ_r g`, and without rolling
//! resistance it keeps its speed.

use jamdem::scene::Scene;

fn scene(rolling: bool) -> String {
    format!(
        r#"
version = 1
gravity = [0.0, 0.0, -9.81]
[contact]
rolling = {rolling}
[[materials]]
name = "pom"
young = 2.9e9
poisson = 0.35
density = 1410.0
friction = 0.3
restitution = 0.5
rolling_friction = 0.1
[[particles]]
kind = "list"
material = "pom"
spheres = [ {{ pos = [0.0, 0.0, 0.0015], radius = 0.0015, vel = [0.1, 0.0, 0.0], omega = [0.0, 66.666666666666667, 0.0] }} ]
[[walls]]
kind = "plane"
name = "floor"
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
[[stages]]
name = "roll"
duration = 0.05
"#
    )
}

/// x-velocity at 0.01 s and at 0.05 s.
fn speeds(rolling: bool) -> (f64, f64) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("roll.toml");
    std::fs::write(&path, scene(rolling)).unwrap();
    let (mut sim, _) = Scene::load(&path, &[]).unwrap().build().unwrap();
    let n1 = (0.01 / sim.dt).round() as u64;
    let n2 = (0.05 / sim.dt).round() as u64;
    sim.step_many(n1).unwrap();
    let v1 = sim.particles.vel[0].x;
    sim.step_many(n2 - n1).unwrap();
    (v1, sim.particles.vel[0].x)
}

#[test]
fn rolling_resistance_decelerates_at_five_sevenths_mu_r_g() {
    let (v1, v2) = speeds(true);
    let a = (v2 - v1) / 0.04;
    let expected = -5.0 / 7.0 * 0.1 * 9.81;
    println!("rolling: v(0.01 s) = {v1}, v(0.05 s) = {v2}, a = {a}, expected {expected}");
    // 0.5 %: the first milliseconds' normal bounce (the sphere starts just touching) is
    // over by 0.01 s; after it the EPSD2 torque sits on its cap (measured: 1e-5 off).
    assert!(
        ((a - expected) / expected).abs() < 0.005,
        "deceleration {a} m/s², expected {expected}"
    );
}

#[test]
fn without_rolling_resistance_the_sphere_keeps_rolling() {
    let (v1, v2) = speeds(false);
    assert!(
        v1 > 0.099 && (v2 - v1).abs() < 1e-4,
        "v(0.01 s) {v1}, v(0.05 s) {v2}"
    );
}
