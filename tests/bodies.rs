//! Rigid bodies on rapier3d (`engine/bodies.rs`) and their coupling to the DEM, against
//! closed forms: a plate on a spring oscillates at `√(k/m)`, a torsion spring on a ball
//! joint at `√(k/I)`; a free plate struck by a sphere takes the momentum of a 1-D elastic
//! collision, and takes each step's contact force as `Δv = F Δt / M`; an off-centre
//! strike keeps the angular momentum; a damped torsion spring's kinetic energy goes into
//! the spring and the damper the ledger counts; a joint holds its anchors together; a bed
//! on a sprung plate deflects it by its weight over `k`; the same state gives the same
//! bits on 1 and 2 threads and after a restore, and through the run driver after
//! `--resume`; a world restored into a build of another time step goes on at that step.

mod common;
use common::{first_difference, read_bytes, resume_run, run_scene, temp_dir, test_scene};
use jamdem::engine::bodies::{Bodies, BodySpec, Drive, JointKind, JointSpec, JointSpring, Load};
use jamdem::engine::contact::ContactOptions;
use jamdem::engine::material::Material;
use jamdem::engine::particles::{MaterialId, Particles};
use jamdem::engine::simulation::Simulation;
use jamdem::engine::walls::{Motion, Shape, Wall};
use jamdem::Vec3;
use std::f64::consts::PI;

fn body(name: &str, mass: f64, inertia: f64, centre: Vec3, drive: Drive) -> BodySpec {
    BodySpec {
        name: name.into(),
        mass,
        inertia: Vec3::repeat(inertia),
        centre,
        drive,
    }
}

fn joint(kind: JointKind, anchor: Vec3, spring: Option<JointSpring>) -> JointSpec {
    JointSpec {
        name: "j".into(),
        a: 0,
        b: 1,
        kind,
        anchor_a: anchor,
        anchor_b: anchor,
        spring,
    }
}

/// Times at which `x` crosses zero upwards, interpolated between steps.
fn upward_crossings(xs: &[f64], dt: f64) -> Vec<f64> {
    let mut t = Vec::new();
    for k in 1..xs.len() {
        if xs[k - 1] < 0.0 && xs[k] >= 0.0 {
            let f = -xs[k - 1] / (xs[k] - xs[k - 1]);
            t.push((k as f64 - 1.0 + f) * dt);
        }
    }
    t
}

/// `steps` unloaded steps of `b`, recording `what` after each.
fn trace(b: &mut Bodies, steps: usize, what: impl Fn(&Bodies) -> f64) -> Vec<f64> {
    let loads = vec![Default::default(); b.len()];
    (0..steps)
        .map(|_| {
            b.advance(&loads);
            what(b)
        })
        .collect()
}

fn mean_period(xs: &[f64], dt: f64) -> f64 {
    let c = upward_crossings(xs, dt);
    assert!(c.len() >= 3, "fewer than three periods");
    (c[c.len() - 1] - c[0]) / (c.len() - 1) as f64
}

#[test]
fn plate_on_a_linear_spring_oscillates_at_sqrt_k_over_m() {
    // A 2 kg plate on a 5 kN/m slider spring: T = 2π √(m/k) = 0.1257 s.
    let (m, k, dt) = (2.0, 5.0e3, 1.0e-5);
    let mut b = Bodies::new(
        vec![
            body("base", 1.0, 1.0, Vec3::zeros(), Drive::Fixed),
            body("plate", m, 0.01, Vec3::new(0.0, 0.0, 0.1), Drive::Free),
        ],
        vec![joint(
            JointKind::Prismatic { axis: Vec3::z() },
            Vec3::new(0.0, 0.0, 0.05),
            Some(JointSpring {
                stiffness: k,
                damping: 0.0,
            }),
        )],
        dt,
        Vec3::zeros(),
    )
    .unwrap();
    b.set_velocity(1, Vec3::new(0.0, 0.0, 0.1), Vec3::zeros());
    let xs = trace(&mut b, 60_000, |b| b.frame(1).translation.z);
    let expected = 2.0 * PI * (m / k).sqrt();
    let got = mean_period(&xs, dt);
    assert!(
        (got / expected - 1.0).abs() < 0.01,
        "period {got} s, closed form {expected} s"
    );
    // Undamped: the amplitude stays v/ω within 1 %.
    let amp = xs.iter().cloned().fold(0.0, f64::max);
    let closed = 0.1 / (k / m).sqrt();
    assert!(
        (amp / closed - 1.0).abs() < 0.01,
        "amplitude {amp}, {closed}"
    );
}

#[test]
fn torsion_spring_on_a_ball_joint_oscillates_at_sqrt_k_over_i() {
    // A post of inertia I = 0.02 kg m² about its centre of mass, on a ball joint at that
    // centre, with a torsion spring of 40 N m/rad: T = 2π √(I/k).
    let (inertia, k, dt) = (0.02, 40.0, 1.0e-5);
    let c = Vec3::new(0.0, 0.0, 0.2);
    let mut b = Bodies::new(
        vec![
            body("base", 1.0, 1.0, Vec3::zeros(), Drive::Fixed),
            body("post", 3.0, inertia, c, Drive::Free),
        ],
        vec![joint(
            JointKind::Spherical,
            c,
            Some(JointSpring {
                stiffness: k,
                damping: 0.0,
            }),
        )],
        dt,
        Vec3::zeros(),
    )
    .unwrap();
    b.set_velocity(1, Vec3::zeros(), Vec3::new(0.5, 0.0, 0.0));
    let xs = trace(&mut b, 80_000, |b| b.frame(1).rotation.scaled_axis().x);
    let expected = 2.0 * PI * (inertia / k).sqrt();
    let got = mean_period(&xs, dt);
    assert!(
        (got / expected - 1.0).abs() < 0.01,
        "period {got} s, closed form {expected} s"
    );
    // The ball joint keeps its anchors together (the bound: a micrometre, against
    // a post 0.2 m long).
    assert!(
        b.joint_gap(0) < 1e-6,
        "joint opened by {} m",
        b.joint_gap(0)
    );
}

#[test]
fn a_damped_torsion_spring_keeps_its_energy_ledger() {
    // The absorber's head (scenes/absorber.toml) on its ball joint: 182 g, its centre
    // 53.8 mm above the joint, I = 1.133e-3 kg m² about that centre, so 1.661e-3 kg m²
    // about the joint; the spring 5 N m/rad damped with 0.13 N m s/rad (0.7 of critical),
    // at the device's step. Spun at 1.8 rad/s (the arm's speed at 450 mm/s), its kinetic
    // energy ½ I ω² must turn into the spring's ½ k θ² and the damper's ∫ c ω² dt the
    // ledger counts beside rapier's implicit motor: their sum stays ½ I ω² within 0.1 %
    // over 50 ms (two fifths of a period; measured 0.01 %).
    let (dt, pivot) = (1.1334e-6, Vec3::new(0.0, 0.0, 0.05));
    let centre = Vec3::new(0.0, 0.0, 0.1038);
    let mut head = body("head", 0.1824, 1.133e-3, centre, Drive::Free);
    head.inertia.z = 1.39e-4;
    let mut b = Bodies::new(
        vec![
            body(
                "base",
                1.0,
                1.0e-3,
                Vec3::new(0.0, 0.0, -0.005),
                Drive::Fixed,
            ),
            head,
        ],
        vec![joint(
            JointKind::Spherical,
            pivot,
            Some(JointSpring {
                stiffness: 5.0,
                damping: 0.13,
            }),
        )],
        dt,
        Vec3::zeros(),
    )
    .unwrap();
    let w = Vec3::new(0.0, 1.8, 0.0);
    b.set_velocity(1, w.cross(&(centre - pivot)), w);
    let i_joint = 1.133e-3 + 0.1824 * (centre - pivot).norm_squared();
    let e0 = 0.5 * i_joint * w.norm_squared();
    let sums = trace(&mut b, (0.05 / dt) as usize, |b| {
        let s = b.stored();
        s.kinetic + s.springs + b.flows().joint_damping
    });
    let worst = sums
        .iter()
        .map(|e| (e / e0 - 1.0).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-3, "the ledger strays {worst} of ½ I ω² = {e0} J");
    // The damper took most of it: the motor damps.
    let lost = b.flows().joint_damping;
    assert!(lost > 0.5 * e0, "the damper took {lost} J of {e0} J");
}

#[test]
fn a_restored_world_goes_on_at_the_step_of_its_build() {
    // `--start-from` may change the time step: the bodies must then step at the new one,
    // as the grains do. A free 0.5 kg body under 2 N, 10 steps of 10 µs, saved; restored
    // into a build at 2.5 µs, 10 more steps add F/m · 10 · 2.5 µs = 1e-4 m/s, not 4e-4.
    let (m, f) = (0.5, 2.0);
    let make = |dt: f64| {
        Bodies::new(
            vec![
                body("base", 1.0, 1.0, Vec3::zeros(), Drive::Fixed),
                body("free", m, 0.01, Vec3::new(0.0, 0.0, 0.1), Drive::Free),
            ],
            vec![],
            dt,
            Vec3::zeros(),
        )
        .unwrap()
    };
    let loads = [
        Load::default(),
        Load {
            force: Vec3::new(f, 0.0, 0.0),
            torque: Vec3::zeros(),
        },
    ];
    let mut a = make(1.0e-5);
    for _ in 0..10 {
        a.advance(&loads);
    }
    let mut b = make(2.5e-6);
    b.restore(&a.save()).unwrap();
    let v0 = b.frame(1).velocity.x;
    assert!(
        (v0 / (f / m * 10.0 * 1.0e-5) - 1.0).abs() < 1e-9,
        "restored at {v0} m/s"
    );
    for _ in 0..10 {
        b.advance(&loads);
    }
    let dv = b.frame(1).velocity.x - v0;
    let closed = f / m * 10.0 * 2.5e-6;
    assert!(
        (dv / closed - 1.0).abs() < 1e-9,
        "gained {dv} m/s, F/m·t = {closed} m/s"
    );
}

#[test]
fn a_ball_joint_holds_a_swinging_pendulum() {
    // A 1 kg bob 0.3 m below a ball joint, under gravity, swinging at 1 rad/s: rapier
    // keeps the anchors within a micrometre over 2 s (2e5 steps).
    let anchor = Vec3::new(0.0, 0.0, 0.3);
    let mut b = Bodies::new(
        vec![
            body("base", 1.0, 1.0, Vec3::zeros(), Drive::Fixed),
            body("bob", 1.0, 1e-3, Vec3::zeros(), Drive::Free),
        ],
        vec![JointSpec {
            anchor_a: anchor,
            anchor_b: anchor,
            ..joint(JointKind::Spherical, anchor, None)
        }],
        1.0e-5,
        Vec3::new(0.0, 0.0, -9.81),
    )
    .unwrap();
    b.set_velocity(1, Vec3::new(0.3, 0.0, 0.0), Vec3::new(0.0, -1.0, 0.0));
    let loads = vec![Default::default(); 2];
    let mut worst = 0.0f64;
    for _ in 0..200_000 {
        b.advance(&loads);
        worst = worst.max(b.joint_gap(0));
    }
    assert!(worst < 1e-6, "the joint opened by {worst} m");
    // The small-swing period of a compound pendulum would need the swing's amplitude;
    // the bob must still hang at 0.3 m from the anchor (the joint's job).
    let f = b.frame(1);
    assert!(((f.centre - anchor).norm() - 0.3).abs() < 1e-6);
}

const POM: fn() -> Material = || Material {
    name: "pom".into(),
    young: 2.9e9,
    poisson: 0.35,
    density: 1410.0,
    friction: 0.3,
    restitution: 1.0,
    rolling_friction: 0.0,
};

fn plane(name: &str, point: Vec3, normal: Vec3) -> Wall {
    Wall::new(name, Shape::Plane { point, normal })
}

/// A 3 mm POM sphere at `x` moving at `v` towards a free plate of mass `plate_mass` (the
/// plane z = 0, facing +z, carried by body 0, centre of mass 5 mm below at `c`).
fn strike(x: Vec3, v: Vec3, plate_mass: f64, plate_inertia: f64) -> (Simulation, f64) {
    let mut p = Particles::default();
    p.push_sphere(x, v, Vec3::zeros(), 1.5e-3, 1410.0, MaterialId(0));
    let m = p.mass[0];
    let walls = vec![plane("plate", Vec3::zeros(), Vec3::z())];
    let dt = 2.0e-8;
    let mut sim = Simulation::new(
        p,
        vec![POM()],
        &[],
        walls,
        Vec3::zeros(),
        dt,
        ContactOptions::default(),
        2.0e-4,
    );
    let bodies = Bodies::new(
        vec![body(
            "plate",
            plate_mass,
            plate_inertia,
            Vec3::new(0.0, 0.0, -5.0e-3),
            Drive::Free,
        )],
        vec![],
        dt,
        Vec3::zeros(),
    )
    .unwrap();
    sim.add_bodies(bodies);
    sim.begin_stage(vec![Motion::Body(0)]);
    (sim, m)
}

#[test]
fn a_free_plate_struck_by_a_sphere_takes_the_elastic_collision_momentum() {
    // Head-on, no damping (e = 1): v_sphere' = (m − M)/(m + M) v, v_plate' = 2m/(m + M) v.
    let v = 0.5;
    let (mut sim, m) = strike(
        Vec3::new(0.0, 0.0, 1.6e-3),
        Vec3::new(0.0, 0.0, -v),
        4.0e-5,
        1e-8,
    );
    let big_m = 4.0e-5;
    sim.prepare().unwrap();
    // Step by step while in contact: the plate takes each step's force as F Δt / M.
    let mut checked = 0;
    for _ in 0..20_000 {
        let load = sim.body_loads()[0].force.z;
        let v0 = sim.model.bodies.as_ref().unwrap().frame(0).velocity.z;
        sim.step().unwrap();
        let v1 = sim.model.bodies.as_ref().unwrap().frame(0).velocity.z;
        if load.abs() > 1e-3 {
            let expected = load * sim.settings.dt / big_m;
            assert!(
                ((v1 - v0) - expected).abs() <= 1e-9 * expected.abs(),
                "Δv {} for F Δt / M {}",
                v1 - v0,
                expected
            );
            checked += 1;
        }
    }
    assert!(checked > 10, "only {checked} steps in contact");
    let vs = sim.particles.vel[0].z;
    let vp = sim.model.bodies.as_ref().unwrap().frame(0).velocity.z;
    let (s_exp, p_exp) = (-v * (m - big_m) / (m + big_m), -v * 2.0 * m / (m + big_m));
    assert!(
        (vs / s_exp - 1.0).abs() < 0.01,
        "sphere {vs} m/s, closed form {s_exp}"
    );
    assert!(
        (vp / p_exp - 1.0).abs() < 0.01,
        "plate {vp} m/s, closed form {p_exp}"
    );
    // Momentum passes exactly (round-off).
    let total = m * vs + big_m * vp;
    assert!((total + m * v).abs() < 1e-12 * m * v, "momentum {total}");
}

#[test]
fn an_off_centre_strike_turns_the_plate_and_keeps_the_angular_momentum() {
    // The sphere strikes 20 mm off the plate's centre line: the plate turns, and its
    // wall turns with it (the turned-wall contact and the torque on the body).
    let v = 0.5;
    let x = Vec3::new(0.02, 0.0, 1.6e-3);
    let (big_m, inertia) = (4.0e-5, 1.0e-7);
    let (mut sim, m) = strike(x, Vec3::new(0.0, 0.0, -v), big_m, inertia);
    let angular = |sim: &Simulation| {
        let p = &sim.particles;
        let spin = p.omega[0] * p.inertia[0];
        let sphere = p.pos[0].cross(&(p.vel[0] * p.mass[0])) + spin;
        sphere + sim.model.bodies.as_ref().unwrap().momentum(0).1
    };
    let l0 = angular(&sim);
    sim.prepare().unwrap();
    sim.step_many(20_000).unwrap();
    let bodies = sim.model.bodies.as_ref().unwrap();
    let spin = bodies.frame(0).spin;
    assert!(spin.y.abs() > 1.0, "the plate did not turn: {spin:?}");
    assert!(sim.model.walls[0].rotation.is_some());
    let l1 = angular(&sim);
    let scale = (x.cross(&Vec3::new(0.0, 0.0, -v * m))).norm();
    assert!(
        (l1 - l0).norm() < 1e-6 * scale,
        "angular momentum {l0:?} → {l1:?}"
    );
    // The plate meets the sphere with the effective mass 1 / (1/M + r²/I) of its point
    // at r = 20 mm from the centre line; a 1-D elastic collision with that mass gives the
    // rebound (within 2 %: the plate turns by a few milliradians during the contact).
    let m_eff = 1.0 / (1.0 / big_m + x.x * x.x / inertia);
    let rebound = v * (m_eff - m) / (m_eff + m);
    let vs = sim.particles.vel[0].z;
    assert!(
        (vs / rebound - 1.0).abs() < 0.02,
        "sphere rebounds at {vs} m/s, closed form {rebound}"
    );
}

/// 216 POM grains (3 mm) in a 24 mm square box, dropped on a free plate (the plane
/// z = 0, body 1, 10 g) that rides on a slider spring of `k` N/m from a fixed base
/// (body 0), with gravity.
fn sprung_bed(k: f64) -> Simulation {
    let mut p = Particles::default();
    let mut rng = 1u64;
    let mut jitter = || {
        rng = rng
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2.0e-4
    };
    for i in 0..6 {
        for j in 0..6 {
            for l in 0..6 {
                let x = Vec3::new(
                    -10.0e-3 + 4.0e-3 * i as f64 + jitter(),
                    -10.0e-3 + 4.0e-3 * j as f64 + jitter(),
                    2.0e-3 + 3.3e-3 * l as f64,
                );
                p.push_sphere(
                    x,
                    Vec3::zeros(),
                    Vec3::zeros(),
                    1.5e-3,
                    1410.0,
                    MaterialId(0),
                );
            }
        }
    }
    p.sort_spatially();
    let h = 12.0e-3;
    // Frictionless side walls: with friction they keep part of the bed's weight, up or
    // down by the history of the plate's bounce (5 % down in a first try), and the
    // closed form would not hold.
    let side = |name: &str, point: Vec3, normal: Vec3| Wall {
        friction: Some(0.0),
        ..plane(name, point, normal)
    };
    let walls = vec![
        plane("plate", Vec3::zeros(), Vec3::z()),
        side("x0", Vec3::new(-h, 0.0, 0.0), Vec3::x()),
        side("x1", Vec3::new(h, 0.0, 0.0), -Vec3::x()),
        side("y0", Vec3::new(0.0, -h, 0.0), Vec3::y()),
        side("y1", Vec3::new(0.0, h, 0.0), -Vec3::y()),
    ];
    let dt = 1.0e-6;
    let g = Vec3::new(0.0, 0.0, -9.81);
    let mut sim = Simulation::new(
        p,
        vec![Material {
            restitution: 0.3,
            ..POM()
        }],
        &[],
        walls,
        g,
        dt,
        ContactOptions::default(),
        3.0e-4,
    );
    let plate_centre = Vec3::new(0.0, 0.0, -2.0e-3);
    let bodies = Bodies::new(
        vec![
            body("base", 1.0, 1.0, Vec3::new(0.0, 0.0, -0.05), Drive::Fixed),
            body("plate", 0.01, 1e-6, plate_centre, Drive::Free),
        ],
        vec![JointSpec {
            name: "spring".into(),
            a: 0,
            b: 1,
            kind: JointKind::Prismatic { axis: Vec3::z() },
            anchor_a: plate_centre,
            anchor_b: plate_centre,
            spring: Some(JointSpring {
                stiffness: k,
                damping: 0.8 * 2.0 * (k * 0.013).sqrt(),
            }),
        }],
        dt,
        g,
    )
    .unwrap();
    sim.add_bodies(bodies);
    let mut motions = vec![Motion::Fixed; 5];
    motions[0] = Motion::Body(1);
    sim.begin_stage(motions);
    sim
}

#[test]
fn a_bed_on_a_sprung_plate_deflects_it_by_its_weight_over_k() {
    let k = 100.0;
    let mut sim = sprung_bed(k);
    let weight: f64 = sim.particles.mass.iter().sum::<f64>() * 9.81;
    sim.step_many(400_000).unwrap();
    let bodies = sim.model.bodies.as_ref().unwrap();
    let deflection = -bodies.frame(1).translation.z;
    // The spring holds the plate's own weight too.
    let closed = (weight + 0.01 * 9.81) / k;
    assert!(
        (deflection / closed - 1.0).abs() < 0.01,
        "deflection {deflection} m, closed form {closed} m"
    );
    // The slider keeps the plate level.
    assert!(bodies.tilt(1) < 1e-9, "tilt {}", bodies.tilt(1));
}

fn bits(sim: &Simulation) -> Vec<u64> {
    let b = sim.model.bodies.as_ref().unwrap().frame(1);
    sim.particles
        .pos
        .iter()
        .chain(&sim.particles.vel)
        .chain([&b.translation, &b.velocity])
        .flat_map(|v| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
        .collect()
}

#[test]
fn bodies_give_the_same_bits_on_one_and_two_threads_after_a_restore_and_in_short_calls() {
    // `split`: restored from a state taken at that step; `calls`: cut into calls of that
    // many steps (each call ends a fused block: the bodies' loads must not depend on
    // where).
    let run = |threads: usize, split: Option<u64>, calls: Option<u64>| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut sim = sprung_bed(100.0);
            match split {
                None => match calls {
                    None => sim.step_many(30_000).unwrap(),
                    Some(n) => {
                        for _ in 0..30_000 / n {
                            sim.step_many(n).unwrap();
                        }
                        sim.step_many(30_000 % n).unwrap();
                    }
                },
                Some(at) => {
                    sim.step_many(at).unwrap();
                    let state = sim.dynamic_state();
                    // A fresh build from the same inputs, restored mid-fall (the grains
                    // land on the plate after ~16,000 steps).
                    let mut again = sprung_bed(100.0);
                    again.restore(state).unwrap();
                    again.step_many(30_000 - at).unwrap();
                    sim = again;
                }
            }
            bits(&sim)
        })
    };
    let one = run(1, None, None);
    assert_eq!(one, run(2, None, None), "1 and 2 threads differ");
    assert_eq!(one, run(1, Some(21_000), None), "a restored run differs");
    assert_eq!(one, run(2, None, Some(7)), "calls of 7 steps differ");
}

/// tests/scenes/tilting_plate.toml through the run driver: a bed falls on a plate on a
/// sprung ball joint, then the joint's base is driven up. The same `final.csv` and
/// `series.csv` (the bodies' poses included) on 1 and 2 threads, and after a halt in the
/// driven stage and `--resume`.
#[test]
fn a_tilting_plate_run_is_identical_on_one_and_two_threads_and_after_resume() {
    let scene = test_scene("tilting_plate.toml");
    let dir = temp_dir("bodies-det");
    let files = |out: &std::path::Path| {
        (
            read_bytes(out.join("final.csv")),
            read_bytes(out.join("series.csv")),
        )
    };
    let one = dir.path().join("one");
    let o = run_scene(&scene, &one, 1, None);
    // The plate must have turned and been lifted, or the test shows nothing.
    let b = o.sim.model.bodies.as_ref().unwrap();
    assert!(b.tilt(1) > 1e-4, "the plate did not tilt: {}", b.tilt(1));
    assert!(
        b.frame(1).translation.z > 5e-4,
        "the plate was not lifted: {}",
        b.frame(1).translation.z
    );
    // series.csv carries each body's pose.
    let series = String::from_utf8(read_bytes(one.join("series.csv"))).unwrap();
    let header = series.lines().next().unwrap();
    for col in ["plate_z_m", "plate_ry_rad", "plate_tilt_rad", "base_x_m"] {
        assert!(
            header.split(',').any(|c| c == col),
            "no {col} in series.csv"
        );
    }
    let two = dir.path().join("two");
    run_scene(&scene, &two, 2, None);
    let halted = dir.path().join("halted");
    let h = run_scene(&scene, &halted, 2, Some(71_500));
    assert!(h.halted);
    resume_run(&halted, 1);
    let (f1, s1) = files(&one);
    for (what, out) in [("2 threads", &two), ("halt at 71500 + resume", &halted)] {
        let (f, s) = files(out);
        assert!(
            f == f1,
            "{what}: final.csv differs at {}",
            first_difference(&f, &f1)
        );
        assert!(
            s == s1,
            "{what}: series.csv differs at {}",
            first_difference(&s, &s1)
        );
    }
}

#[test]
fn a_pusher_loads_a_sprung_plate_by_its_spring_and_lets_go_on_the_way_back() {
    // The actuator (driven, body 2) moves 3 mm up and back at 30 mm/s; its face starts
    // 1 mm below the plate's point, so it pushes the plate (on a 1 kN/m slider spring)
    // up by 2 mm, then follows it down and parts from it.
    use jamdem::engine::bodies::PusherSpec;
    let (k, dt) = (1.0e3, 1.0e-5);
    let program = Motion::Program {
        times: vec![0.0, 0.1, 0.2],
        displacements: vec![Vec3::zeros(), Vec3::new(0.0, 0.0, 3e-3), Vec3::zeros()],
        smooth: 0.0,
    };
    let mut b = Bodies::with_pushers(
        vec![
            body("base", 1.0, 1.0, Vec3::new(0.0, 0.0, -0.05), Drive::Fixed),
            body("plate", 0.05, 1e-5, Vec3::zeros(), Drive::Free),
            body(
                "actuator",
                1.0,
                1e-3,
                Vec3::new(0.0, 0.0, -0.01),
                Drive::Fixed,
            ),
        ],
        vec![joint(
            JointKind::Prismatic { axis: Vec3::z() },
            Vec3::zeros(),
            Some(JointSpring {
                stiffness: k,
                damping: 2.0,
            }),
        )],
        vec![PusherSpec {
            name: "ram".into(),
            a: 2,
            b: 1,
            face: Vec3::new(0.0, 0.0, -1e-3),
            normal: Vec3::z(),
            point: Vec3::zeros(),
            stiffness: 1e5,
            damping: 50.0,
        }],
        dt,
        Vec3::zeros(),
    )
    .unwrap();
    b.begin_stage(&[None, None, Some(Drive::Driven(program))]);
    let loads = vec![Default::default(); 3];
    let mut top = (0.0f64, 0.0f64);
    for step in 1..=20_000 {
        b.advance(&loads);
        if step == 10_000 {
            top = (b.push(0).0, b.frame(1).translation.z);
        }
    }
    // With the actuator at the top the plate stands 2 mm up (less the penalty's 20 µm),
    // held by the spring: the push is k x plus the dashpot's c v at 30 mm/s (3 %).
    let (f, x) = top;
    assert!((x - 2e-3).abs() < 5e-5, "plate lifted by {x} m");
    let expected = k * x + 2.0 * 0.03;
    assert!(
        (f / expected - 1.0).abs() < 0.02,
        "push {f} N at {x} m, k x + c v = {expected}"
    );
    // Back at the start, the face is 1 mm below the plate again: no force.
    let (f_end, depth) = b.push(0);
    assert_eq!(f_end, 0.0);
    assert!(depth < -5e-4, "still touching: {depth}");
    // A stage that does not name the actuator stops it where it is (it does not run its
    // path again).
    let at = b.frame(2).translation;
    b.begin_stage(&[]);
    for _ in 0..2_000 {
        b.advance(&loads);
    }
    assert_eq!(
        b.frame(2).translation,
        at,
        "the actuator moved in a later stage"
    );
}

#[test]
fn series_csv_names_every_body_and_pusher_column() {
    let scene = common::load("scenes/absorber_small.toml", &[]);
    let (sim, _) = scene.build().unwrap();
    let header = jamdem::output::series::header(&sim, false);
    for col in [
        "head_x_m",
        "head_rx_rad",
        "head_tilt_rad",
        "ram_z_m",
        "load_force_n",
        "load_depth_m",
    ] {
        assert!(header.split(',').any(|c| c == col), "no {col} in {header}");
    }
    let row = jamdem::output::series::row(&sim, "fill", None);
    assert_eq!(
        row.split(',').count(),
        header.split(',').count(),
        "a series row has as many fields as the header"
    );
}

#[test]
fn a_hanging_bob_feels_its_weight_back_from_the_joint() {
    // A 1 kg bob at rest 0.3 m below a ball joint: the joint pulls it up with m g.
    let anchor = Vec3::new(0.0, 0.0, 0.3);
    let mut b = Bodies::new(
        vec![
            body("base", 1.0, 1.0, Vec3::zeros(), Drive::Fixed),
            body("bob", 1.0, 1e-3, Vec3::zeros(), Drive::Free),
        ],
        vec![joint(JointKind::Spherical, anchor, None)],
        1.0e-5,
        Vec3::new(0.0, 0.0, -9.81),
    )
    .unwrap();
    let loads = vec![Default::default(); 2];
    for _ in 0..1000 {
        b.advance(&loads);
    }
    let f = b.joint_force(0);
    assert!(
        (f - Vec3::new(0.0, 0.0, 9.81)).norm() < 0.01 * 9.81,
        "joint force on the bob {f:?}"
    );
}
