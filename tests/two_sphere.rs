//! Head-on impact of two POM spheres (scenes/two_sphere.toml) against the Hertz closed
//! form of docs/PHYSICS.md §3 and the restitution law of §2.

mod common;
use common::*;

// Scene values (scenes/two_sphere.toml), restated here so the expected numbers do not
// come from the code under test.
const YOUNG: f64 = 2.9e9;
const POISSON: f64 = 0.35;
const DENSITY: f64 = 1410.0;
const RADIUS: f64 = 1.5e-3;
const V_REL: f64 = 1.0; // ±0.5 m/s

struct Outcome {
    log: ImpactLog,
    /// Relative speed along the line of centres after the stage [m/s], > 0 when apart.
    rebound: f64,
}

fn impact(overrides: &[&str]) -> Outcome {
    let scene = load("scenes/two_sphere.toml", overrides);
    let duration = scene.file.stages[0].duration.unwrap();
    let mut sim = build(&scene);
    let (a, b) = (slot(&sim, 0), slot(&sim, 1));
    let mut log = ImpactLog::default();
    let overlap = |sim: &jamdem::engine::simulation::Simulation| {
        let p = &sim.particles;
        p.radius[a] + p.radius[b] - (p.pos[a] - p.pos[b]).norm()
    };
    log.push(sim.clock.time, overlap(&sim), 0.0);
    for _ in 0..steps_for(duration, sim.settings.dt) {
        sim.step().unwrap_or_else(|e| panic!("{e}"));
        let f = sim
            .contacts()
            .iter()
            .map(|c| c.2.norm())
            .fold(0.0, f64::max);
        log.push(sim.clock.time, overlap(&sim), f);
    }
    let p = &sim.particles;
    // sphere 0 starts at −x moving +x, sphere 1 at +x moving −x
    let rebound = p.vel[b].x - p.vel[a].x;
    Outcome { log, rebound }
}

/// E*, R*, m* of two equal POM spheres (docs/PHYSICS.md §2).
fn pair() -> (f64, f64, f64) {
    let e_star = 1.0 / (2.0 * compliance(YOUNG, POISSON));
    let m = sphere_mass(DENSITY, RADIUS);
    (e_star, RADIUS / 2.0, m / 2.0)
}

#[test]
fn closed_form_matches_the_numbers_in_physics_md() {
    // Guard on the test's own formula: docs/PHYSICS.md §3 lists δ_max 8.4323 µm, F_max
    // 1.4775 N, t_c 24.82 µs for this pair at 1 m/s.
    let (e, r, m) = pair();
    let (d, f, t) = hertz_closed_form(e, r, m, V_REL);
    assert!(rel(d, 8.4323e-6) < 1e-4, "δ_max {d:e}");
    assert!(rel(f, 1.4775) < 1e-4, "F_max {f}");
    assert!(rel(t, 24.82e-6) < 2e-4, "t_c {t:e}");
}

#[test]
fn elastic_impact_matches_hertz_within_half_a_percent() {
    let out = impact(&[]);
    let (e, r, m) = pair();
    let (d, f, t) = hertz_closed_form(e, r, m, V_REL);
    let tc = out.log.contact_time();
    println!(
        "e=1: δ_max {:.6e} (closed {d:.6e}, {:+.4} %), F_max {:.6} (closed {f:.6}, {:+.4} %), t_c {:.6e} (closed {t:.6e}, {:+.4} %), rebound {:.6}",
        out.log.max_overlap,
        100.0 * (out.log.max_overlap / d - 1.0),
        out.log.max_force,
        100.0 * (out.log.max_force / f - 1.0),
        tc,
        100.0 * (tc / t - 1.0),
        out.rebound
    );
    assert!(
        rel(out.log.max_overlap, d) < 5e-3,
        "δ_max {:e} vs {d:e}",
        out.log.max_overlap
    );
    assert!(
        rel(out.log.max_force, f) < 5e-3,
        "F_max {} vs {f}",
        out.log.max_force
    );
    assert!(rel(tc, t) < 5e-3, "t_c {tc:e} vs {t:e}");
    // elastic: the spheres leave at the approach speed (same 0.5 % budget)
    assert!(rel(out.rebound, V_REL) < 5e-3, "rebound {}", out.rebound);
}

#[test]
fn damped_impact_restitution_is_the_input_one() {
    // docs/PHYSICS.md §2: with tension allowed (the default) the realised e equals the input.
    let out = impact(&["materials.0.restitution=0.5"]);
    let e = out.rebound / V_REL;
    let tc = out.log.contact_time();
    println!(
        "e=0.5 tension: realised e {e:.6}, t_c {tc:.6e}, δ_max {:.6e}, F_max {:.6}",
        out.log.max_overlap, out.log.max_force
    );
    assert!(rel(e, 0.5) < 0.01, "realised restitution {e} (input 0.5)");
    // docs/PHYSICS.md §3 lists for e = 0.5: t_c 27.14 µs, δ_max 6.640 µm, F_max 1.1165 N.
    // Tolerance 1 %: these are quoted to 4 digits.
    assert!(rel(tc, 27.14e-6) < 0.01, "t_c {tc:e} vs 27.14 µs");
    assert!(
        rel(out.log.max_overlap, 6.640e-6) < 0.01,
        "δ_max {:e} vs 6.640 µm",
        out.log.max_overlap
    );
    assert!(
        rel(out.log.max_force, 1.1165) < 0.01,
        "F_max {} vs 1.1165 N",
        out.log.max_force
    );
}

#[test]
fn clipping_tension_raises_the_restitution() {
    // docs/PHYSICS.md §2: clipping F_n ≥ 0 turns a target of 0.5 into 0.550.
    let out = impact(&["materials.0.restitution=0.5", "contact.tension=false"]);
    let e = out.rebound / V_REL;
    println!("e=0.5 clipped: realised e {e:.6}");
    assert!(
        e > 0.5 + 0.01,
        "clipped restitution {e} should exceed the target 0.5"
    );
    // 2 % of 0.550: the value is quoted to three digits.
    assert!(
        rel(e, 0.550) < 0.02,
        "clipped restitution {e}, docs/PHYSICS.md says 0.550"
    );
}

#[test]
fn thornton_damping_with_clipping_gives_the_input_restitution() {
    // Thornton et al. (2013) eq. B6 is fitted so that a clipped Hertz contact with damping
    // 2 β_T √(S_n m*) rebounds at e (YADE's formulation). 1 % over e = 0.2 … 0.9.
    for e_in in [0.2, 0.5, 0.9] {
        let out = impact(&[
            &format!("materials.0.restitution={e_in}"),
            "contact.tension=false",
            "contact.damping=\"thornton\"",
        ]);
        let e = out.rebound / V_REL;
        println!("thornton, clipped, e_in {e_in}: realised {e:.6}");
        assert!(rel(e, e_in) < 0.01, "realised {e} vs input {e_in}");
    }
}
