//! The sleeve alone (issue 4, §2): an empty closed membrane cylinder with clamped ends,
//! inflated by an internal pressure, against thin-wall theory.

mod common;
use common::*;

#[test]
fn inflated_cylinder_follows_thin_wall_theory() {
    // Scene values (scenes/membrane_inflate.toml), restated.
    let (r, l, young, t, p) = (0.0255, 0.1, 1.0e7, 1.5e-4, 500.0);
    let nu = 1.0 / 3.0; // the triangular spring lattice's Poisson ratio
    let scene = load("scenes/membrane_inflate.toml", &["stages.0.duration=0.04"]);
    let mut sim = build(&scene);
    let dt = sim.settings.dt;
    let v0 = sim.model.membranes[0].volume(&sim.particles.pos);
    // The sudden pressure rings the sleeve's breathing mode (period ≈ 1.6 ms), which the
    // edge dashpots damp slowly: average the hoop strain over the last 10 ms (≈ 6 periods).
    let mid_ring = |sim: &jamdem::engine::simulation::Simulation| {
        let ps = &sim.particles;
        let mid: Vec<f64> = (0..ps.len())
            .filter(|&i| (ps.pos[i].z - l / 2.0).abs() < 2e-3)
            .map(|i| (ps.pos[i].x.hypot(ps.pos[i].y)) / r - 1.0)
            .collect();
        mid.iter().sum::<f64>() / mid.len() as f64
    };
    sim.step_many(steps_for(0.03, dt)).unwrap();
    let mut samples = Vec::new();
    for _ in 0..100 {
        sim.step_many(steps_for(1e-4, dt)).unwrap();
        samples.push(mid_ring(&sim));
    }
    let hoop = samples.iter().sum::<f64>() / samples.len() as f64;
    let ps = &sim.particles;
    // Ends held: no axial strain, so ε_θ = (1 − ν²) p R / (E t).
    let theory = (1.0 - nu * nu) * p * r / (young * t);
    let v = sim.model.membranes[0].volume(&ps.pos);
    println!(
        "hoop strain {hoop:.5e} (theory {theory:.5e}, {:+.2} %), volume strain {:.5e}",
        100.0 * (hoop / theory - 1.0),
        v / v0 - 1.0
    );
    assert!(rel(hoop, theory) < 0.05, "hoop strain {hoop} vs {theory}");
    // The volume grows by about twice the hoop strain (less near the clamped ends).
    let vol = v / v0 - 1.0;
    assert!(
        vol > 1.6 * theory && vol < 2.1 * theory,
        "volume strain {vol}"
    );
    // The clamped end rings have not moved.
    let m = &sim.model.membranes[0];
    for &c in &m.clamped {
        let i = m.slots[c as usize] as usize;
        let rr = ps.pos[i].x.hypot(ps.pos[i].y);
        assert!((rr - r).abs() < 1e-12 && (ps.pos[i].z.min((ps.pos[i].z - l).abs())) < 1e-12);
    }
}

#[test]
fn pressure_ramps_per_stage_and_clamped_rings_ride_on_their_platens() {
    // A small sleeve (R 10 mm, L 20 mm) between two platens; stage 1 ramps the vacuum to
    // 2 kPa over 2 ms while the top platen rises at 0.1 m/s; stage 2 holds.
    let text = r#"
version = 1
[time]
step = "auto"
[[materials]]
name = "pe"
young = 1.0e7
poisson = 0.45
density = 950.0
[[particles]]
kind = "list"
material = "pe"
spheres = []
[[walls]]
kind = "plane"
name = "bottom"
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
[[walls]]
kind = "plane"
name = "top"
point = [0.0, 0.0, 0.02]
normal = [0.0, 0.0, -1.0]
[[membranes]]
name = "sleeve"
base = [0.0, 0.0, 0.0]
radius = 0.01
length = 0.02
spacing = 0.0015
thickness = 1.5e-4
young = 1.0e7
density = 950.0
material = "pe"
clamp_to = ["bottom", "top"]
[[stages]]
name = "ramp"
duration = 4e-3
walls.top = { velocity = [0.0, 0.0, 0.1] }
membranes.sleeve = { pressure = 2000.0, ramp = 2e-3 }
[[stages]]
name = "hold"
duration = 1e-3
"#;
    let scene = jamdem::scene::Scene::from_str(text, std::path::Path::new("inline.toml"), &[])
        .unwrap_or_else(|e| panic!("{e}"));
    let mut sim = build(&scene);
    let dt = sim.settings.dt;
    sim.begin_stage(scene.stage_motions(0));
    sim.begin_stage_membranes(&scene.stage_membranes(0));
    let half = steps_for(1e-3, dt);
    sim.step_many(half).unwrap();
    let tau = sim.clock.time - sim.clock.stage.start_time;
    let p_half = sim.model.membranes[0].pressure;
    assert!(
        rel(p_half, 2000.0 * tau / 2e-3) < 1e-9,
        "pressure {p_half} at {tau} s"
    );
    sim.step_many(steps_for(4e-3, dt) - half).unwrap();
    assert_eq!(sim.model.membranes[0].pressure, 2000.0);
    // The top ring rose with the platen: 0.1 m/s × the stage's time.
    let m = &sim.model.membranes[0];
    let rise = 0.1 * (sim.clock.time - sim.clock.stage.start_time);
    let n = m.clamped.len() / 2;
    for (q, &c) in m.clamped.iter().enumerate() {
        let z = sim.particles.pos[m.slots[c as usize] as usize].z;
        let want = if q < n { 0.0 } else { 0.02 + rise };
        assert!((z - want).abs() < 1e-12, "ring node {q}: z {z} vs {want}");
    }
    // The vacuum pulls the sleeve in: the enclosed volume is below that of the cylinder
    // between the platens.
    let v = m.volume(&sim.particles.pos);
    let cyl = std::f64::consts::PI * 0.01 * 0.01 * (0.02 + rise);
    assert!(v < cyl, "volume {v} vs {cyl}");
    sim.begin_stage(scene.stage_motions(1));
    sim.begin_stage_membranes(&scene.stage_membranes(1));
    sim.step_many(10).unwrap();
    assert_eq!(
        sim.model.membranes[0].pressure, 2000.0,
        "held in the next stage"
    );
}

/// With `bending = true` the sleeve's forces derive from its energy: a small sleeve
/// (R 10 mm, L 20 mm, about 600 nodes) ten times
/// thicker than the PE one (κ a thousand times larger, so the hinges carry a good share),
/// undamped and unloaded, its free nodes set moving, keeps kinetic + spring + hinge
/// energy. Velocity Verlet makes the total oscillate by about (ω Δt)²; its drift between
/// the means of the first and the last tenth of 20,000 steps stays below 1e-3 of it.
/// The built sleeve is the hinges' rest state: zero bending energy before it moves.
#[test]
fn bending_sleeve_conserves_its_energy() {
    let scene = load(
        "scenes/membrane_inflate.toml",
        &[
            "membranes.0.pressure=0",
            "membranes.0.damping=0",
            "membranes.0.thickness=1.5e-3",
            "membranes.0.bending=true",
            "membranes.0.radius=0.01",
            "membranes.0.length=0.02",
        ],
    );
    let mut sim = build(&scene);
    let hinge_energy = |sim: &jamdem::engine::simulation::Simulation| {
        let m = &sim.model.membranes[0];
        (0..m.hinges.len())
            .map(|h| {
                m.hinge(h, |i| sim.particles.pos[m.slots[i as usize] as usize])
                    .0
            })
            .sum::<f64>()
    };
    assert!(!sim.model.membranes[0].hinges.is_empty());
    assert_eq!(hinge_energy(&sim), 0.0, "the built sleeve should rest");
    let clamped: std::collections::HashSet<usize> = sim.model.membranes[0]
        .clamped
        .iter()
        .map(|&c| sim.model.membranes[0].slots[c as usize] as usize)
        .collect();
    for i in 0..sim.particles.len() {
        if !clamped.contains(&i) {
            let a = i as f64;
            sim.particles.vel[i] =
                jamdem::Vec3::new((17.0 * a).sin(), (23.0 * a).cos(), (5.0 * a).sin()) * 0.05;
        }
    }
    let total = |sim: &jamdem::engine::simulation::Simulation| {
        sim.particles.kinetic_energy() + sim.elastic_energy().1
    };
    // The mean over a window of 2,000 steps, sampled every 10.
    let (mut bend_max, mut e_max) = (0.0f64, 0.0f64);
    let mut window = |sim: &mut jamdem::engine::simulation::Simulation| {
        let mut mean = 0.0;
        for _ in 0..200 {
            sim.step_many(10).unwrap();
            let e = total(sim);
            mean += e / 200.0;
            e_max = e_max.max(e);
            bend_max = bend_max.max(hinge_energy(sim));
        }
        mean
    };
    let first = window(&mut sim);
    sim.step_many(16_000).unwrap();
    let last = window(&mut sim);
    println!(
        "bending sleeve: energy {first:.6e} J → {last:.6e} J ({:+.2e}), hinges up to {:.1} % of it",
        last / first - 1.0,
        100.0 * bend_max / e_max
    );
    assert!(
        bend_max > 0.05 * e_max,
        "the hinges carry too little to test"
    );
    assert!(rel(last, first) < 1e-3, "energy {first} → {last}");
}
