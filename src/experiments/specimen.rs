//! What any specimen of one membrane clamped to two plane platens measures, whatever the
//! test run on it: the platen gap, the machine force, the enclosed volume and the energy
//! balance (docs/PHYSICS.md §4–5). The uniaxial test ([`super::vpp`]) and the planned
//! absorber build on these.

use crate::engine::particles::ParticleKind;
use crate::engine::simulation::Simulation;
use crate::engine::walls::Shape;
use crate::Vec3;

/// A membrane clamped to two plane walls: the platens.
#[derive(Clone, Copy, Debug)]
pub struct Specimen {
    /// Membrane index.
    pub membrane: usize,
    /// Bottom and top platen (wall indices).
    pub platens: [usize; 2],
}

impl Specimen {
    /// The specimen of `sim`: its first membrane clamped to walls, when both are planes.
    pub fn find(sim: &Simulation) -> Option<Specimen> {
        let (membrane, m) = sim
            .model
            .membranes
            .iter()
            .enumerate()
            .find(|(_, m)| m.clamp_walls.is_some())?;
        let platens = m.clamp_walls?;
        if !platens
            .iter()
            .all(|&w| matches!(sim.model.walls[w].shape, Shape::Plane { .. }))
        {
            return None;
        }
        Some(Specimen { membrane, platens })
    }

    /// Point \[m\] of platen `w` and its unit normal (towards the specimen).
    pub fn plane(sim: &Simulation, w: usize) -> (Vec3, Vec3) {
        sim.model.walls[w]
            .plane()
            .expect("platens are planes (checked by Specimen::find)")
    }

    /// Platen gap \[m\]: the top platen's distance from the bottom one along the bottom
    /// one's normal.
    pub fn gap(&self, sim: &Simulation) -> f64 {
        let (x0, n0) = Self::plane(sim, self.platens[0]);
        let (x1, _) = Self::plane(sim, self.platens[1]);
        (x1 - x0).dot(&n0)
    }

    /// Enclosed volume \[m³\]: sleeve plus the two end caps, through the node centres.
    pub fn volume(&self, sim: &Simulation) -> f64 {
        sim.model.membranes[self.membrane].volume(&sim.particles.pos)
    }

    /// Machine force \[N\]: the mean over the two platens of
    /// [`Simulation::machine_force`], compression positive.
    pub fn machine_force(&self, sim: &Simulation) -> f64 {
        0.5 * (sim.machine_force(self.platens[0]) + sim.machine_force(self.platens[1]))
    }

    /// Axial strain rate \[1/s\]: the platens' relative speed along the bottom normal over
    /// `gap` \[m\].
    pub fn axial_rate(&self, sim: &Simulation, gap: f64) -> f64 {
        let (_, n0) = Self::plane(sim, self.platens[0]);
        (sim.model.walls[self.platens[0]].velocity - sim.model.walls[self.platens[1]].velocity)
            .dot(&n0)
            .abs()
            / gap
    }

    /// Grains that have left the sample: centre beyond a platen, or farther from the axis
    /// than the sleeve there: than the four nodes around its azimuth on the two rings
    /// that bracket its height (the lattice keeps its ring order and its nodes' angular
    /// order).
    pub fn grains_outside(&self, sim: &Simulation) -> usize {
        let m = &sim.model.membranes[self.membrane];
        let p = &sim.particles;
        let (x0, n0) = Self::plane(sim, self.platens[0]);
        let (x1, n1) = Self::plane(sim, self.platens[1]);
        let per_ring = m.caps[0].len();
        let rings = m.slots.len() / per_ring;
        let node = |q: usize, k: usize| p.pos[m.slots[q * per_ring + k % per_ring] as usize];
        // Each ring: centre, height above the bottom platen, and a reference direction.
        let centre: Vec<Vec3> = (0..rings)
            .map(|q| (0..per_ring).map(|k| node(q, k)).sum::<Vec3>() / per_ring as f64)
            .collect();
        let height: Vec<f64> = centre.iter().map(|c| (c - x0).dot(&n0)).collect();
        let e1 = {
            let d = node(0, 0) - centre[0];
            (d - n0 * d.dot(&n0)).normalize()
        };
        let e2 = n0.cross(&e1);
        let tau = std::f64::consts::TAU;
        let mut out = 0;
        for i in 0..p.len() {
            if p.kind[i] != ParticleKind::Grain {
                continue;
            }
            let x = p.pos[i];
            if (x - x0).dot(&n0) < 0.0 || (x - x1).dot(&n1) < 0.0 {
                out += 1;
                continue;
            }
            let h = (x - x0).dot(&n0);
            let above = height.partition_point(|&z| z < h).min(rings - 1);
            let below = above.saturating_sub(1);
            let mut reach = 0.0f64;
            let mut rho = 0.0;
            for q in [below, above] {
                let d = x - centre[q];
                let d = d - n0 * d.dot(&n0);
                rho = d.norm();
                let theta = d.dot(&e2).atan2(d.dot(&e1)).rem_euclid(tau);
                // Odd rings are turned by half a spacing.
                let shift = if q % 2 == 1 { 0.5 } else { 0.0 };
                let k0 = ((theta / tau * per_ring as f64 - shift).floor() as i64)
                    .rem_euclid(per_ring as i64) as usize;
                for k in [k0, k0 + 1] {
                    let r = node(q, k) - centre[q];
                    reach = reach.max((r - n0 * r.dot(&n0)).norm());
                }
            }
            if rho > reach {
                out += 1;
            }
        }
        out
    }
}

/// The energy ledger's terms at one state \[J\]. The field order is that of the
/// checkpoints (bincode encodes it as the array of seven it replaces).
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct EnergyTerms {
    /// Work of the platens, since the run began.
    pub platen: f64,
    /// Work of the vacuum, since the run began.
    pub vacuum: f64,
    /// Dissipated by damping, since the run began.
    pub damping: f64,
    /// Dissipated by friction, since the run began.
    pub friction: f64,
    /// Elastic energy: contacts and sleeve.
    pub elastic: f64,
    /// Kinetic energy.
    pub kinetic: f64,
    /// Gravity's potential energy.
    pub gravity: f64,
    /// The contact springs' stiffness work, since the run began (`Ledger::stiffness`).
    pub stiffness: f64,
}

impl EnergyTerms {
    /// The terms of `sim` now.
    pub fn of(sim: &Simulation) -> EnergyTerms {
        let l = sim.totals.ledger;
        let (contacts, springs) = sim.elastic_energy();
        EnergyTerms {
            platen: l.platen,
            vacuum: l.vacuum,
            damping: l.damping,
            friction: l.friction,
            elastic: contacts + springs,
            kinetic: sim.particles.kinetic_energy(),
            gravity: sim.gravity_energy(),
            stiffness: l.stiffness,
        }
    }
}

/// The energy balance between two states \[J\].
#[derive(Clone, Copy, Debug, Default)]
pub struct EnergyBalance {
    /// Work of the platens.
    pub w_platen: f64,
    /// Work of the vacuum.
    pub w_vacuum: f64,
    /// The contact springs' stiffness work (`Ledger::stiffness`).
    pub w_stiffness: f64,
    /// Change of the elastic energy.
    pub elastic_change: f64,
    /// Dissipated by friction.
    pub friction: f64,
    /// Dissipated by damping.
    pub damping: f64,
    /// Work in less what is stored and what is lost: work of platens and vacuum and the
    /// springs' stiffness work − change of elastic, kinetic and gravity energy −
    /// dissipated by damping and friction.
    pub residual: f64,
}

impl EnergyBalance {
    /// The balance from `then` to `now`.
    pub fn since(now: &EnergyTerms, then: &EnergyTerms) -> EnergyBalance {
        let d = EnergyTerms {
            platen: now.platen - then.platen,
            vacuum: now.vacuum - then.vacuum,
            damping: now.damping - then.damping,
            friction: now.friction - then.friction,
            elastic: now.elastic - then.elastic,
            kinetic: now.kinetic - then.kinetic,
            gravity: now.gravity - then.gravity,
            stiffness: now.stiffness - then.stiffness,
        };
        // In = work of platens and vacuum, and what the springs' stiffness changes put in;
        // out = what is stored and what is lost.
        let residual = d.platen + d.vacuum + d.stiffness
            - (d.elastic + d.kinetic + d.gravity + d.damping + d.friction);
        EnergyBalance {
            w_platen: d.platen,
            w_vacuum: d.vacuum,
            w_stiffness: d.stiffness,
            elastic_change: d.elastic,
            friction: d.friction,
            damping: d.damping,
            residual,
        }
    }
}
