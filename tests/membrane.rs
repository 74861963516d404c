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
    let dt = sim.dt;
    let v0 = sim.membranes[0].volume(&sim.particles.pos);
    // The sudden pressure rings the sleeve's breathing mode (period ≈ 1.6 ms), which the
    // edge dashpots damp slowly: average the hoop strain over the last 10 ms (≈ 6 periods).
    let mid_ring = |sim: &jamdem::simulation::Simulation| {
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
    let v = sim.membranes[0].volume(&ps.pos);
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
    let m = &sim.membranes[0];
    for &c in &m.clamped {
        let i = m.slots[c as usize] as usize;
        let rr = ps.pos[i].x.hypot(ps.pos[i].y);
        assert!((rr - r).abs() < 1e-12 && (ps.pos[i].z.min((ps.pos[i].z - l).abs())) < 1e-12);
    }
}
