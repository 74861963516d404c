//! A frictional sphere on an inclined rigid plane (scenes/incline.toml): rolling without
//! slipping below tan θ = 3.5 μ, sliding above (textbook rigid-body mechanics).

mod common;
use common::*;
use jamdem::engine::simulation::ContactCount;
use jamdem::Vec3;

const G: f64 = 9.81;
const R: f64 = 0.005;
const YOUNG: f64 = 2.9e9;
const POISSON: f64 = 0.35;
const DENSITY: f64 = 1410.0;

struct Run {
    /// Acceleration down the slope, from the velocity between t = 10 ms and the end [m/s²].
    accel: f64,
    /// Angular acceleration about the rolling axis over the same interval [rad/s²].
    alpha: f64,
    /// Final speed down the slope [m/s].
    v: f64,
    /// Final slip speed of the contact point [m/s].
    slip: f64,
    /// Final |ω| R [m/s].
    omega_r: f64,
    /// Largest slip speed over the measuring interval [m/s].
    max_slip: f64,
    /// The sphere's contact with the plane at the end, as the engine counts it.
    contact: ContactCount,
}

fn incline(theta_deg: f64, mu: f64) -> Run {
    let th = theta_deg.to_radians();
    let n = Vec3::new(-th.sin(), 0.0, th.cos());
    // Downhill unit vector: gravity's component in the plane, −(cos θ, 0, sin θ).
    let down = Vec3::new(-th.cos(), 0.0, -th.sin());
    // Rolling axis: ω points along n × down for rolling without slipping (v = ω × (R n)).
    let axis = n.cross(&down);
    let e_star = 1.0 / compliance(YOUNG, POISSON); // rigid plane
    let m = sphere_mass(DENSITY, R);
    let d0 = (3.0 * m * G * th.cos() / (4.0 * e_star * R.sqrt())).powf(2.0 / 3.0);
    let c = n * (R - d0);
    let o = [
        format!("walls.0.normal=[{:e}, 0.0, {:e}]", n.x, n.z),
        format!("particles.0.spheres.0.pos=[{:e}, 0.0, {:e}]", c.x, c.z),
        format!("materials.0.friction={mu}"),
    ];
    let o: Vec<&str> = o.iter().map(|s| s.as_str()).collect();
    let scene = load("scenes/incline.toml", &o);
    let mut sim = build(&scene);
    let total = steps_for(scene.file.stages[0].duration.unwrap(), sim.settings.dt);
    let t1 = 0.01;
    let (mut v1, mut w1, mut tt1) = (f64::NAN, f64::NAN, f64::NAN);
    let mut max_slip: f64 = 0.0;
    let slip_of = |sim: &jamdem::engine::simulation::Simulation| {
        let p = &sim.particles;
        // contact point velocity v + ω × (contact − centre); the contact point lies on
        // the plane, at the centre's distance `dist` along −n
        let dist = p.pos[0].dot(&n);
        (p.vel[0] + p.omega[0].cross(&(-n * dist))).norm()
    };
    for _ in 0..total {
        sim.step().unwrap_or_else(|e| panic!("{e}"));
        if sim.clock.time >= t1 {
            if v1.is_nan() {
                v1 = sim.particles.vel[0].dot(&down);
                w1 = sim.particles.omega[0].dot(&axis);
                tt1 = sim.clock.time;
            }
            max_slip = max_slip.max(slip_of(&sim));
        }
    }
    let p = &sim.particles;
    let v2 = p.vel[0].dot(&down);
    let w2 = p.omega[0].dot(&axis);
    let dt = sim.clock.time - tt1;
    // The sphere must stay on the plane (within 1 % of R) and not leave it.
    let gap = p.pos[0].dot(&n) - R;
    assert!(
        gap.abs() < 0.01 * R,
        "the sphere left the plane: gap {gap:e} m"
    );
    Run {
        accel: (v2 - v1) / dt,
        alpha: (w2 - w1) / dt,
        v: v2,
        slip: slip_of(&sim),
        omega_r: p.omega[0].norm() * R,
        max_slip,
        contact: sim.grain_sliding().walls[0],
    }
}

fn rolls(theta_deg: f64, mu: f64) {
    let th = theta_deg.to_radians();
    assert!(th.tan() < 3.5 * mu, "test set-up: this case must roll");
    let r = incline(theta_deg, mu);
    // Rolling without slipping of a solid sphere (I = 2/5 m R²): a = g sin θ / (1 + 2/5).
    let expect = 5.0 / 7.0 * G * th.sin();
    println!(
        "roll θ {theta_deg}° μ {mu}: a {:.6} (expected {expect:.6}, {:+.4} %), v {:.5} m/s, ωR {:.5} m/s, slip {:.3e} m/s (max {:.3e})",
        r.accel,
        100.0 * (r.accel / expect - 1.0),
        r.v,
        r.omega_r,
        r.slip,
        r.max_slip
    );
    assert!(
        rel(r.accel, expect) < 0.01,
        "rolling acceleration {} vs 5/7 g sin θ = {expect}",
        r.accel
    );
    assert!(
        rel(r.alpha * R, expect) < 0.01,
        "angular acceleration × R {} vs {expect}",
        r.alpha * R
    );
    // No slip: contact-point speed below 0.1 % of the centre speed, over the whole
    // measuring interval (the elastic tangential spring allows only a constant offset).
    assert!(
        r.max_slip < 1e-3 * r.v,
        "slip speed {:e} vs centre speed {}",
        r.max_slip,
        r.v
    );
    assert!(rel(r.omega_r, r.v) < 1e-3, "ωR {} vs v {}", r.omega_r, r.v);
    // The engine's contact count agrees: one contact in touch, below the Coulomb cap.
    let stuck = ContactCount {
        touching: 1,
        sliding: 0,
    };
    assert_eq!(
        r.contact, stuck,
        "a rolling sphere's contact must not slide"
    );
}

fn slides(theta_deg: f64, mu: f64) {
    let th = theta_deg.to_radians();
    assert!(th.tan() > 3.5 * mu, "test set-up: this case must slide");
    let r = incline(theta_deg, mu);
    // Sliding: a = g (sin θ − μ cos θ); the friction torque μ m g cos θ R spins the sphere
    // up at α = μ m g cos θ R / (2/5 m R²) = 5 μ g cos θ / (2R).
    let expect = G * (th.sin() - mu * th.cos());
    let alpha = 2.5 * mu * G * th.cos() / R;
    println!(
        "slide θ {theta_deg}° μ {mu}: a {:.6} (expected {expect:.6}, {:+.4} %), α {:.4} (expected {alpha:.4}, {:+.4} %), slip {:.4} m/s",
        r.accel,
        100.0 * (r.accel / expect - 1.0),
        r.alpha,
        100.0 * (r.alpha / alpha - 1.0),
        r.slip
    );
    assert!(
        rel(r.accel, expect) < 0.01,
        "sliding acceleration {} vs g(sin θ − μ cos θ) = {expect}",
        r.accel
    );
    assert!(
        rel(r.alpha, alpha) < 0.01,
        "angular acceleration {} vs 5μg cos θ/(2R) = {alpha}",
        r.alpha
    );
    // It slides: the contact point moves at a good fraction of the centre speed,
    // v − ωR = (a − αR) t (here ≥ 37 % of v).
    assert!(
        r.slip > 0.3 * r.v,
        "slip speed {} vs centre speed {}",
        r.slip,
        r.v
    );
    let sliding = ContactCount {
        touching: 1,
        sliding: 1,
    };
    assert_eq!(
        r.contact, sliding,
        "a sliding sphere's contact is at the cap"
    );
}

#[test]
fn rolls_without_slipping_at_20_degrees_mu_0_3() {
    rolls(20.0, 0.3);
}

#[test]
fn rolls_without_slipping_at_15_degrees_mu_0_1() {
    rolls(15.0, 0.1);
}

#[test]
fn slides_at_30_degrees_mu_0_1() {
    slides(30.0, 0.1);
}

#[test]
fn slides_at_45_degrees_mu_0_2() {
    slides(45.0, 0.2);
}
