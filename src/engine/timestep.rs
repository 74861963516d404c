//! The time step: the smallest Rayleigh time of the grains (docs/PHYSICS.md §2) and, for an
//! automatic step, the edge springs of the sleeves, whichever is stiffer.

use crate::engine::material::Material;
use crate::engine::membrane::{edge_stiffness, Lattice};
use crate::engine::particles::{ParticleKind, Particles};
use crate::engine::sleeve::SleeveParams;
use serde::Serialize;

/// How the step is asked for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StepRule {
    /// A given step \[s\].
    Fixed(f64),
    /// `safety ×` the smallest Rayleigh time, or `safety × 2√(m/Σk)` of the stiffest
    /// sleeve edge springs where that is smaller.
    Auto {
        /// Fraction of the Rayleigh time [-].
        safety: f64,
    },
}

/// How the time step was chosen, for the run log and `summary.json`.
#[derive(Clone, Debug, Serialize)]
pub struct StepChoice {
    /// The step \[s\].
    pub dt: f64,
    /// Smallest Rayleigh time over the particles \[s\].
    pub rayleigh: f64,
    /// A sentence saying why.
    pub reason: String,
}

/// Choose the step for `particles` (grains only count for the Rayleigh time) of
/// `materials`, with every mass scaled by `mass_scale` (time scales grow by its square
/// root), and for the sleeves `(params, lattice)` as built.
pub fn choose(
    particles: &Particles,
    materials: &[Material],
    mass_scale: f64,
    rule: StepRule,
    sleeves: &[(&SleeveParams, &Lattice)],
) -> StepChoice {
    let mut rayleigh = f64::INFINITY;
    let mut which = (0usize, 0.0f64);
    for i in 0..particles.len() {
        if particles.kind[i] != ParticleKind::Grain {
            continue;
        }
        let m = particles.material[i].0 as usize;
        let t = materials[m].rayleigh_time(particles.radius[i]);
        if t < rayleigh {
            rayleigh = t;
            which = (m, particles.radius[i]);
        }
    }
    // Mass scaling: every time scale of the contacts and springs grows by √f.
    let f = mass_scale;
    rayleigh *= f.sqrt();
    let scaled = if f != 1.0 {
        format!(" (masses scaled by time.mass_scale = {f})")
    } else {
        String::new()
    };
    let choice = match rule {
        StepRule::Fixed(dt) => StepChoice {
            dt,
            rayleigh,
            reason: format!(
                "time.step = {dt:e} s given in the scene ({:.4} × the Rayleigh time {rayleigh:.4e} s)",
                dt / rayleigh
            ),
        },
        StepRule::Auto { safety: s } => {
            // Springs: an interior membrane node sits on 6 edges; Δt ≤ s · 2√(m / 6k).
            let mut spring = (f64::INFINITY, String::new());
            for (m, lat) in sleeves {
                let k = edge_stiffness(m.young, m.thickness);
                let a = lat
                    .node_areas()
                    .iter()
                    .cloned()
                    .fold(f64::INFINITY, f64::min);
                let t = s * 2.0 * (f * m.density * m.thickness * a / (6.0 * k)).sqrt();
                if t < spring.0 {
                    spring = (t, m.name.clone());
                }
            }
            if spring.0 < s * rayleigh {
                StepChoice {
                    dt: spring.0,
                    rayleigh,
                    reason: format!(
                        "auto: {s} × 2√(m/Σk) of the edge springs of membrane \"{}\" ({:.6e} s), stiffer than {s} × the Rayleigh time {rayleigh:.6e} s",
                        spring.1, spring.0
                    ),
                }
            } else {
                StepChoice {
                    dt: s * rayleigh,
                    rayleigh,
                    reason: format!(
                        "auto: {s} × Rayleigh time {rayleigh:.6e} s of material \"{}\" at radius {:.4e} m (no spring constraint is stiffer)",
                        materials[which.0].name, which.1
                    ),
                }
            }
        }
    };
    StepChoice {
        reason: choice.reason + &scaled,
        ..choice
    }
}
