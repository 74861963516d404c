//! Chung & Ooi (2011), Granular Matter 13:643–656, benchmark tests 1–3 (scenes in
//! scenes/chung_ooi/), against the published values quoted in docs/PHYSICS.md §3.

mod common;
use common::*;
use jamdem::engine::simulation::Simulation;

/// What an impact produced.
struct Impact {
    log: ImpactLog,
    /// Final velocity of particle 0 [m/s].
    v_end: jamdem::Vec3,
}

/// Run the one stage of a Chung & Ooi scene; two spheres (pair contact) or one sphere on
/// the plane `floor` at z = 0 with normal +z.
fn impact(rel_path: &str, overrides: &[&str]) -> Impact {
    let scene = load(rel_path, overrides);
    let duration = scene.file.stages[0].duration.unwrap();
    let mut sim = build(&scene);
    let two = sim.particles.len() == 2;
    let a = slot(&sim, 0);
    let overlap = |sim: &Simulation| {
        let p = &sim.particles;
        if two {
            let b = 1 - a;
            p.radius[a] + p.radius[b] - (p.pos[a] - p.pos[b]).norm()
        } else {
            p.radius[a] - p.pos[a].z
        }
    };
    let force = |sim: &Simulation| {
        if two {
            sim.contacts()
                .iter()
                .map(|c| c.2.norm())
                .fold(0.0, f64::max)
        } else {
            sim.wall_loads()[0].0.norm()
        }
    };
    let mut log = ImpactLog::default();
    log.push(sim.clock.time, overlap(&sim), force(&sim));
    for _ in 0..steps_for(duration, sim.settings.dt) {
        sim.step().unwrap_or_else(|e| panic!("{rel_path}: {e}"));
        log.push(sim.clock.time, overlap(&sim), force(&sim));
    }
    Impact {
        log,
        v_end: sim.particles.vel[a],
    }
}

/// Test 1 for one material: two equal spheres R = 10 mm at ±10 m/s.
/// Tolerance 1 % on each of δ_max, F_max, t_c against the published values.
fn test1(path: &str, young: f64, poisson: f64, density: f64, published: (f64, f64, f64)) {
    let r = 0.01;
    let v = 20.0;
    let e_star = 1.0 / (2.0 * compliance(young, poisson));
    let m_star = sphere_mass(density, r) / 2.0;
    // Guard: our closed form agrees with the paper to its 4 digits (0.1 %).
    let (d, f, t) = hertz_closed_form(e_star, r / 2.0, m_star, v);
    assert!(
        rel(d, published.0) < 1e-3 && rel(f, published.1) < 1e-3 && rel(t, published.2) < 1e-3,
        "closed form {d:e} {f:e} {t:e} vs published {published:?}"
    );
    let out = impact(path, &[]);
    let tc = out.log.contact_time();
    println!(
        "{path}: δ_max {:.5e} m (pub {:.4e}, {:+.3} %), F_max {:.5e} N (pub {:.4e}, {:+.3} %), t_c {:.5e} s (pub {:.4e}, {:+.3} %)",
        out.log.max_overlap,
        published.0,
        100.0 * (out.log.max_overlap / published.0 - 1.0),
        out.log.max_force,
        published.1,
        100.0 * (out.log.max_force / published.1 - 1.0),
        tc,
        published.2,
        100.0 * (tc / published.2 - 1.0)
    );
    assert!(
        rel(out.log.max_overlap, published.0) < 0.01,
        "{path}: δ_max {:e} vs {:e}",
        out.log.max_overlap,
        published.0
    );
    assert!(
        rel(out.log.max_force, published.1) < 0.01,
        "{path}: F_max {:e} vs {:e}",
        out.log.max_force,
        published.1
    );
    assert!(
        rel(tc, published.2) < 0.01,
        "{path}: t_c {tc:e} vs {:e}",
        published.2
    );
    // elastic: sphere 0 leaves at −10 m/s (1 %)
    assert!(
        rel(out.v_end.x, -10.0) < 0.01,
        "{path}: rebound {}",
        out.v_end.x
    );
}

#[test]
fn test1_glass() {
    // Published: δ_max 274.1 µm, F_max 10.70 kN, t_c 40.34 µs.
    test1(
        "scenes/chung_ooi/test1_glass.toml",
        48e9,
        0.20,
        2800.0,
        (274.1e-6, 10.70e3, 40.34e-6),
    );
}

#[test]
fn test1_limestone() {
    // Published: δ_max 368.3 µm, F_max 7.108 kN, t_c 54.20 µs.
    test1(
        "scenes/chung_ooi/test1_limestone.toml",
        20e9,
        0.25,
        2500.0,
        (368.3e-6, 7.108e3, 54.20e-6),
    );
}

/// Test 2 for one material: sphere R = 0.1 m at 0.2 m/s on a rigid plane.
/// Tolerance 1 % on F_max and t_c against the published values, 1 % on δ_max against the
/// closed form (the paper's δ_max is not quoted in docs/PHYSICS.md).
fn test2(path: &str, young: f64, poisson: f64, density: f64, published: (f64, f64)) {
    let r = 0.1;
    let v = 0.2;
    // rigid plane: 1/E* = (1 − ν²)/E + 0, R* = R, m* = m
    let e_star = 1.0 / compliance(young, poisson);
    let (d, f, t) = hertz_closed_form(e_star, r, sphere_mass(density, r), v);
    assert!(
        rel(f, published.0) < 1e-3 && rel(t, published.1) < 1e-3,
        "closed form {f:e} {t:e} vs published {published:?}"
    );
    let out = impact(path, &[]);
    let tc = out.log.contact_time();
    println!(
        "{path}: δ_max {:.5e} m (closed {d:.4e}, {:+.3} %), F_max {:.5e} N (pub {:.4e}, {:+.3} %), t_c {:.5e} s (pub {:.4e}, {:+.3} %)",
        out.log.max_overlap,
        100.0 * (out.log.max_overlap / d - 1.0),
        out.log.max_force,
        published.0,
        100.0 * (out.log.max_force / published.0 - 1.0),
        tc,
        published.1,
        100.0 * (tc / published.1 - 1.0)
    );
    assert!(
        rel(out.log.max_overlap, d) < 0.01,
        "{path}: δ_max {:e} vs closed form {d:e}",
        out.log.max_overlap
    );
    assert!(
        rel(out.log.max_force, published.0) < 0.01,
        "{path}: F_max {:e} vs {:e}",
        out.log.max_force,
        published.0
    );
    assert!(
        rel(tc, published.1) < 0.01,
        "{path}: t_c {tc:e} vs {:e}",
        published.1
    );
    assert!(
        rel(out.v_end.z, 0.2) < 0.01,
        "{path}: rebound {}",
        out.v_end.z
    );
}

#[test]
fn test2_al_alloy() {
    // Published: F_max 11.37 kN, t_c 731.7 µs.
    test2(
        "scenes/chung_ooi/test2_al.toml",
        70e9,
        0.30,
        2699.0,
        (11.37e3, 731.7e-6),
    );
}

#[test]
fn test2_mg_alloy() {
    // Published: F_max 7.233 kN, t_c 767.1 µs.
    test2(
        "scenes/chung_ooi/test2_mg.toml",
        40e9,
        0.35,
        1800.0,
        (7.233e3, 767.1e-6),
    );
}

/// Test 3: rebound restitution equals the input one, within 1 %, for e = 0.2 … 1.0.
fn test3(material: &[&str], label: &str) {
    let mut failures = Vec::new();
    for e in [0.2, 0.4, 0.6, 0.8, 1.0] {
        let set = format!("materials.0.restitution={e}");
        let mut o: Vec<&str> = material.to_vec();
        o.push(&set);
        let out = impact("scenes/chung_ooi/test3.toml", &o);
        let realised = out.v_end.z / 3.9;
        println!(
            "test3 {label}: input e {e}, realised {realised:.6} ({:+.3} %), t_c {:.4e} s",
            100.0 * (realised / e - 1.0),
            out.log.contact_time()
        );
        if rel(realised, e) >= 0.01 {
            failures.push(format!("e {e}: realised {realised:.5}"));
        }
    }
    assert!(failures.is_empty(), "test3 {label}: {failures:?}");
}

#[test]
fn test3_alumina() {
    test3(&[], "alumina");
}

#[test]
fn test3_cast_iron() {
    test3(
        &[
            "materials.0.young=1.0e11",
            "materials.0.poisson=0.25",
            "materials.0.density=7000.0",
        ],
        "cast iron",
    );
}

#[test]
fn yade_wall_geometry_halves_the_contact_radius() {
    // `contact.wall_geometry = "yade"` takes R* = R/2 for a sphere on a wall (YADE's
    // Wall–Sphere geometry): the impact then follows the Hertz closed form with R/2.
    let (young, poisson, density, r, v) = (70e9, 0.30, 2699.0, 0.1, 0.2);
    let e_star = 1.0 / compliance(young, poisson);
    let (d, f, t) = hertz_closed_form(e_star, r / 2.0, sphere_mass(density, r), v);
    let out = impact(
        "scenes/chung_ooi/test2_al.toml",
        &["contact.wall_geometry=\"yade\""],
    );
    let tc = out.log.contact_time();
    println!(
        "yade geometry: δ_max {:e} ({d:e}), F_max {:e} ({f:e}), t_c {tc:e} ({t:e})",
        out.log.max_overlap, out.log.max_force
    );
    assert!(rel(out.log.max_overlap, d) < 0.01);
    assert!(rel(out.log.max_force, f) < 0.01);
    assert!(rel(tc, t) < 0.01);
}
