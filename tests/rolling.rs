//! Rolling resistance: a sphere rolling on a plane slows down at the rate the full
//! resisting torque `μ_r R m g` gives, `a = −(5/7) μ_r g`, with either rolling spring
//! (`contact.rolling_stiffness`), and without rolling resistance it keeps its speed; two
//! spheres pressed together and turned against each other at prescribed spins feel a
//! rolling torque that follows the spring `k_r θ` up to the cap `μ_r R* F_n` (docs/PHYSICS.md
//! §2, "Rolling resistance"). The closed forms are written out here from the formulas.

mod common;
use common::*;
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

/// x-velocity at `t1` and at `t2` [s] of the sphere of `scene`.
fn speeds_of(scene: &Scene, t1: f64, t2: f64) -> (f64, f64) {
    let (mut sim, _) = scene.build().unwrap();
    let n1 = (t1 / sim.settings.dt).round() as u64;
    let n2 = (t2 / sim.settings.dt).round() as u64;
    sim.step_many(n1).unwrap();
    let v1 = sim.particles.vel[0].x;
    sim.step_many(n2 - n1).unwrap();
    (v1, sim.particles.vel[0].x)
}

/// x-velocity at 0.01 s and at 0.05 s.
fn speeds(rolling: bool) -> (f64, f64) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("roll.toml");
    std::fs::write(&path, scene(rolling)).unwrap();
    speeds_of(&Scene::load(&path, &[]).unwrap(), 0.01, 0.05)
}

#[test]
fn rolling_resistance_decelerates_at_five_sevenths_mu_r_g() {
    let (v1, v2) = speeds(true);
    let a = (v2 - v1) / 0.04;
    let expected = -5.0 / 7.0 * 0.1 * 9.81;
    println!("rolling: v(0.01 s) = {v1}, v(0.05 s) = {v2}, a = {a}, expected {expected}");
    // 0.5 %: the first milliseconds' normal bounce (the sphere starts just touching) is
    // over by 0.01 s; after it the rolling torque sits on its cap (measured: 1e-5 off).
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

/// The cross-check scene of the rolling sphere, in jamdem alone, with each spring and
/// with the options that match LIGGGHTS: the same closed form, as the torque sits on its
/// cap whatever the spring.
#[test]
fn the_crosscheck_sphere_decelerates_at_five_sevenths_mu_r_g_with_either_spring() {
    let expected = -5.0 / 7.0 * 0.1 * 9.81;
    for sets in [
        &["contact.rolling_stiffness=\"epsd\""][..],
        &["contact.rolling_stiffness=\"epsd2\""][..],
        &[
            "contact.rolling_stiffness=\"epsd2\"",
            "contact.rolling_history=\"unrotated\"",
            "contact.wall_geometry=\"liggghts\"",
            "contact.tangential_history=\"displacement\"",
        ][..],
    ] {
        let s = load("scenes/crosscheck/rolling_plane.toml", sets);
        let (v1, v2) = speeds_of(&s, 0.01, 0.1);
        let a = (v2 - v1) / 0.09;
        println!("{sets:?}: a = {a}, expected {expected}");
        assert!(
            ((a - expected) / expected).abs() < 0.005,
            "{sets:?}: deceleration {a} m/s², expected {expected}"
        );
    }
}

/// Two POM spheres (R = 1.5 mm, E = 2.9 GPa, ν = 0.35) held at an overlap of 5 µm and
/// turned at ±1 rad/s about y: after n steps the relative rolling angle is θ = 2 n Δt and
/// the torque on sphere 0 is −min(k_r θ, μ_r R* F_n) about y, with
/// `F_n = (4/3) E* √R* δ^{3/2}`, `k_n = (4/3) E* a`, `k_t = 8 G* a`, `a = √(R* δ)` and
/// `k_r = 2.25 k_n μ_r² R*²` (epsd) or `k_t R*²` (epsd2).
#[test]
fn the_pair_torque_follows_the_rolling_spring_then_its_cap() {
    let (e, nu, r, delta, w, mu_r): (f64, f64, f64, f64, f64, f64) =
        (2.9e9, 0.35, 1.5e-3, 5e-6, 1.0, 0.1);
    let e_star = 1.0 / (2.0 * (1.0 - nu * nu) / e);
    let g_star = 1.0 / (2.0 * 2.0 * (2.0 - nu) * (1.0 + nu) / e);
    let r_star = 0.5 * r;
    let a = (r_star * delta).sqrt();
    let f_n = 4.0 / 3.0 * e_star * r_star.sqrt() * delta.powf(1.5);
    let cap = mu_r * r_star * f_n;
    for (spring, k_r) in [
        (
            "epsd",
            2.25 * (4.0 / 3.0 * e_star * a) * mu_r * mu_r * r_star * r_star,
        ),
        ("epsd2", 8.0 * g_star * a * r_star * r_star),
    ] {
        for history in ["rotated", "unrotated"] {
            let sets = [
                format!("contact.rolling_stiffness=\"{spring}\""),
                format!("contact.rolling_history=\"{history}\""),
            ];
            let sets: Vec<&str> = sets.iter().map(|s| s.as_str()).collect();
            let (mut sim, _) = load("scenes/crosscheck/rolling_pair.toml", &sets)
                .build()
                .unwrap();
            let slot = sim.particles.index_of_ids()[0];
            let n_cap = cap / (k_r * 2.0 * w * sim.settings.dt);
            let mut done = 0;
            // Samples on the spring, at the cap's onset and beyond.
            for n in [
                1u64,
                10,
                100,
                (0.5 * n_cap) as u64,
                (2.0 * n_cap) as u64,
                (5.0 * n_cap) as u64,
            ] {
                sim.step_many(n - done).unwrap();
                done = n;
                let theta = 2.0 * w * n as f64 * sim.settings.dt;
                let want = -(k_r * theta).min(cap);
                let got = sim.particles.torque[slot];
                println!("{spring}, {history}: n {n}, θ {theta:.3e}: torque {:.6e}, closed form {want:.6e}", got.y);
                assert!(
                    (got.y - want).abs() < 1e-9 * cap,
                    "{spring}, {history}, step {n}: torque {} N·m, closed form {want} N·m",
                    got.y
                );
                assert!(
                    got.x.abs() < 1e-12 * cap && got.z.abs() < 1e-12 * cap,
                    "{got:?}"
                );
                // The spins are prescribed: the torque does not change them.
                assert_eq!(sim.particles.omega[slot].y, 1.0);
            }
        }
    }
}
