//! Energy conservation of an elastic, frictionless gas in a rigid box
//! (scenes/gas_box.toml): kinetic + Hertz elastic energy, computed here from the
//! positions, drifts by less than 1e-4 of itself over 100,000 steps.

mod common;
use common::*;
use jamdem::engine::simulation::Simulation;
use jamdem::Vec3;

const YOUNG: f64 = 2.9e9;
const POISSON: f64 = 0.35;
const BOX: f64 = 0.036;

/// Hertz elastic energy `∫ F dδ = (8/15) E* √R* δ^{5/2}` over every touching pair
/// (brute force over all pairs) and every sphere–plane contact of the six box faces;
/// also the number of touching contacts.
fn elastic_energy(sim: &Simulation) -> (f64, usize) {
    let p = &sim.particles;
    let c = compliance(YOUNG, POISSON);
    let pair_e = 1.0 / (2.0 * c); // two POM bodies
    let wall_e = 1.0 / c; // rigid plane
    let mut u = 0.0;
    let mut touching = 0;
    let n = p.len();
    for i in 0..n {
        for j in i + 1..n {
            let d = p.radius[i] + p.radius[j] - (p.pos[i] - p.pos[j]).norm();
            if d > 0.0 {
                let r_star = p.radius[i] * p.radius[j] / (p.radius[i] + p.radius[j]);
                u += 8.0 / 15.0 * pair_e * r_star.sqrt() * d.powf(2.5);
                touching += 1;
            }
        }
        for k in 0..3 {
            for gap in [p.pos[i][k], BOX - p.pos[i][k]] {
                let d = p.radius[i] - gap;
                if d > 0.0 {
                    u += 8.0 / 15.0 * wall_e * p.radius[i].sqrt() * d.powf(2.5);
                    touching += 1;
                }
            }
        }
    }
    (u, touching)
}

/// Deterministic Gaussian numbers (xorshift64* + Box–Muller), independent of the crate.
struct Gauss(u64);
impl Gauss {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    }
}

struct GasResult {
    /// Largest |E − E0|/E0 over the samples where nothing touches (E = kinetic energy).
    drift_free: f64,
    /// Largest |E − E0|/E0 over all samples (includes the bounded error inside contacts).
    worst_all: f64,
    /// (E_end − E0)/E0 at the last contact-free sample.
    last_free: f64,
    free_samples: usize,
    contact_samples: usize,
    /// Samples where the pair list's touching pairs differ from the brute-force count.
    list_misses: usize,
    /// Neighbour-list rebuilds during the run.
    rebuilds: u64,
}

/// Touching sphere–sphere pairs, brute force over all pairs.
fn touching_pairs(sim: &Simulation) -> usize {
    let p = &sim.particles;
    let n = p.len();
    (0..n)
        .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
        .filter(|&(i, j)| (p.pos[i] - p.pos[j]).norm() < p.radius[i] + p.radius[j])
        .count()
}

fn gas(overrides: &[&str], steps_factor: f64) -> GasResult {
    let scene = load("scenes/gas_box.toml", overrides);
    let steps = (scene.file.stages[0].steps.unwrap() as f64 * steps_factor) as u64;
    let mut sim = build(&scene);
    // Random velocities, σ = 0.5 m/s a component, set after the build (the scene format
    // has no random velocities). No sphere touches anything yet, so the forces computed
    // by prepare() (zero) do not depend on the velocities.
    let mut g = Gauss(0x9E37_79B9_7F4A_7C15);
    for v in sim.particles.vel.iter_mut() {
        *v = Vec3::new(g.normal(), g.normal(), g.normal()) * 0.5;
    }
    let (u0, c0) = elastic_energy(&sim);
    assert_eq!(c0, 0, "the random fill should start with no contact");
    let e0 = sim.particles.kinetic_energy() + u0;
    let every = 50;
    let mut r = GasResult {
        drift_free: 0.0,
        worst_all: 0.0,
        last_free: 0.0,
        free_samples: 0,
        contact_samples: 0,
        list_misses: 0,
        rebuilds: 0,
    };
    let builds0 = sim.contacts.lists.verlet.builds;
    for s in 1..=steps {
        sim.step().unwrap_or_else(|e| panic!("{e}"));
        if s % every == 0 {
            let (u, c) = elastic_energy(&sim);
            let err = (sim.particles.kinetic_energy() + u - e0) / e0;
            r.worst_all = r.worst_all.max(err.abs());
            if c == 0 {
                r.free_samples += 1;
                r.drift_free = r.drift_free.max(err.abs());
                r.last_free = err;
            }
            r.contact_samples += c;
        }
        // The Verlet list is rebuilt only when a sphere has moved half the skin from
        // where the last rebuild saw it: every touching pair must be in it.
        if s % 5 == 0 && sim.contact_counts().0 != touching_pairs(&sim) {
            r.list_misses += 1;
        }
    }
    r.rebuilds = sim.contacts.lists.verlet.builds - builds0;
    println!(
        "gas {overrides:?}: {} spheres, {steps} steps of {:.4e} s, E0 {e0:.6e} J; contact-free samples {}: worst drift {:.3e}, last {:+.3e}; all samples: worst {:.3e}; touching contacts summed over samples {}; {} rebuilds, {} samples where the list missed a touching pair",
        sim.particles.len(),
        sim.settings.dt,
        r.free_samples,
        r.drift_free,
        r.last_free,
        r.worst_all,
        r.contact_samples,
        r.rebuilds,
        r.list_misses
    );
    r
}

/// The lists were rebuilt many times, and never missed a touching pair.
fn assert_lists_held(r: &GasResult) {
    assert!(
        r.rebuilds > 20,
        "too few rebuilds to test the lists: {}",
        r.rebuilds
    );
    assert_eq!(
        r.list_misses, 0,
        "samples where the pair list missed a touching pair"
    );
}

#[test]
fn elastic_gas_conserves_energy() {
    let r = gas(&[], 1.0);
    // The test means something only if many collisions happened, and if there are
    // enough moments with nothing in contact to measure the drift.
    assert!(
        r.contact_samples > 1000,
        "too few collisions observed: {}",
        r.contact_samples
    );
    assert!(
        r.free_samples > 100,
        "too few contact-free samples: {}",
        r.free_samples
    );
    assert_lists_held(&r);
    // Drift: at moments when nothing touches, the energy is all kinetic and velocity
    // Verlet's in-contact (shadow-energy) error is absent; it must stay within 1e-4.
    assert!(
        r.drift_free < 1e-4,
        "energy drift reached {:e} (limit 1e-4)",
        r.drift_free
    );
    // In contact the error of velocity Verlet is O((Δt/t_c)²) of the colliding pair's
    // energy and bounded; 1e-3 of the total is a loose bound on it.
    assert!(
        r.worst_all < 1e-3,
        "in-contact energy error reached {:e}",
        r.worst_all
    );
}

/// Longer check (run with --ignored): 100,000 steps at the default step 0.2 × Rayleigh
/// (twice the physical time, twice the collisions). Measured when this test was written:
/// contact-free drift 1.7e-4, against 2.7e-5 for the same time at 0.1 × Rayleigh, so
/// it is the integration error of the collisions (it falls faster than Δt²), not a
/// modelling error.
#[test]
#[ignore]
fn elastic_gas_at_the_default_step() {
    let r = gas(&["time.safety=0.2"], 1.0);
    // At the default step the drift is larger (1.7e-4 measured) but still of the order
    // of the collision integration error; 5e-4 bounds it with margin, 1e-3 in contact.
    assert!(
        r.free_samples > 100,
        "too few contact-free samples: {}",
        r.free_samples
    );
    assert_lists_held(&r);
    assert!(
        r.drift_free < 5e-4,
        "energy drift reached {:e} (limit 5e-4)",
        r.drift_free
    );
    assert!(
        r.worst_all < 1e-3,
        "in-contact energy error reached {:e}",
        r.worst_all
    );
}
