//! Struct-of-arrays storage for every particle of a simulation, with typed ids.

use crate::engine::Vec3;
use serde::{Deserialize, Serialize};

/// Stable identifier of a particle: its index in creation order [-].
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct ParticleId(pub u32);

/// Index into the simulation's material table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct MaterialId(pub u32);

/// What a particle stands for. Membrane nodes (spring-connected sleeve particles) will
/// join grains; the kind decides which force hooks apply to it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ParticleKind {
    /// A free granular sphere.
    Grain,
    /// A node of a spring-connected membrane (reserved for the membrane module).
    MembraneNode,
}

/// Every particle's state, one array per quantity (hot loops touch only what they need).
///
/// Index `i` of every array is the particle with id `ParticleId(i)`; the order never
/// changes during a run, which keeps results independent of the thread count.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Particles {
    /// Stable id of the particle stored at each index (storage is sorted in space for
    /// cache locality, so index and id differ; outputs are written by id).
    pub id: Vec<ParticleId>,
    /// Centre position \[m\].
    pub pos: Vec<Vec3>,
    /// Translational velocity [m/s].
    pub vel: Vec<Vec3>,
    /// Angular velocity [rad/s].
    pub omega: Vec<Vec3>,
    /// Total force of the current step \[N\].
    pub force: Vec<Vec3>,
    /// Total torque about the centre of the current step [N·m].
    pub torque: Vec<Vec3>,
    /// Radius \[m\].
    pub radius: Vec<f64>,
    /// Mass `ρ (4/3) π R³` \[kg\], possibly scaled.
    pub mass: Vec<f64>,
    /// Moment of inertia of a solid sphere `(2/5) m R²` [kg·m²].
    pub inertia: Vec<f64>,
    /// Material of each particle.
    pub material: Vec<MaterialId>,
    /// Grain or membrane node.
    pub kind: Vec<ParticleKind>,
}

impl Particles {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// True when there is no particle.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Append a solid sphere of density `density` [kg/m³]; returns its id.
    pub fn push_sphere(
        &mut self,
        pos: Vec3,
        vel: Vec3,
        omega: Vec3,
        radius: f64,
        density: f64,
        material: MaterialId,
    ) -> ParticleId {
        let mass = density * 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3);
        self.push(pos, vel, omega, radius, mass, material, ParticleKind::Grain)
    }

    /// Append one particle of any kind (inertia of a solid sphere).
    #[allow(clippy::too_many_arguments)]
    fn push(
        &mut self,
        pos: Vec3,
        vel: Vec3,
        omega: Vec3,
        radius: f64,
        mass: f64,
        material: MaterialId,
        kind: ParticleKind,
    ) -> ParticleId {
        let id = ParticleId(self.pos.len() as u32);
        self.id.push(id);
        self.pos.push(pos);
        self.vel.push(vel);
        self.omega.push(omega);
        self.force.push(Vec3::zeros());
        self.torque.push(Vec3::zeros());
        self.radius.push(radius);
        self.mass.push(mass);
        self.inertia.push(0.4 * mass * radius * radius);
        self.material.push(material);
        self.kind.push(kind);
        id
    }

    /// Append a membrane node of contact radius `radius` and mass `mass`, at rest; returns its id.
    pub fn push_node(
        &mut self,
        pos: Vec3,
        radius: f64,
        mass: f64,
        material: MaterialId,
    ) -> ParticleId {
        let z = Vec3::zeros();
        self.push(
            pos,
            z,
            z,
            radius,
            mass,
            material,
            ParticleKind::MembraneNode,
        )
    }

    /// Reorder storage so that index `k` holds what index `order[k]` held.
    pub fn permute(&mut self, order: &[usize]) {
        fn apply<T: Clone>(v: &mut Vec<T>, order: &[usize]) {
            *v = order.iter().map(|&k| v[k].clone()).collect();
        }
        apply(&mut self.id, order);
        apply(&mut self.pos, order);
        apply(&mut self.vel, order);
        apply(&mut self.omega, order);
        apply(&mut self.force, order);
        apply(&mut self.torque, order);
        apply(&mut self.radius, order);
        apply(&mut self.mass, order);
        apply(&mut self.inertia, order);
        apply(&mut self.material, order);
        apply(&mut self.kind, order);
    }

    /// Sort storage along a Morton (Z-order) curve of cells one mean diameter wide, so
    /// that particles close in space are close in memory. Deterministic in the positions.
    ///
    /// Membrane nodes go after every other particle, in the order they were generated
    /// (their lattice's order, itself close in space): the membrane passes then read and
    /// write their nodes as one contiguous run of slots. Interleaved among the grains,
    /// the full VPP sample's 8,580 nodes cost about 85 µs a step to gather from their
    /// slots (README, "Speed").
    pub fn sort_spatially(&mut self) {
        let n = self.len();
        if n < 2 {
            return;
        }
        let mut lo = Vec3::repeat(f64::INFINITY);
        for p in &self.pos {
            lo = lo.inf(p);
        }
        let cell = 2.0 * self.radius.iter().sum::<f64>() / n as f64;
        let spread = |mut v: u64| {
            v &= 0x1f_ffff;
            v = (v | v << 32) & 0x1f_0000_0000_ffff;
            v = (v | v << 16) & 0x1f_0000_ff00_00ff;
            v = (v | v << 8) & 0x100f_00f0_0f00_f00f;
            v = (v | v << 4) & 0x10c3_0c30_c30c_30c3;
            (v | v << 2) & 0x1249_2492_4924_9249
        };
        let key = |p: &Vec3| {
            let c = (p - lo) / cell;
            spread(c.x as u64) | spread(c.y as u64) << 1 | spread(c.z as u64) << 2
        };
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by_key(|&k| match self.kind[k] {
            ParticleKind::MembraneNode => (1, 0, k),
            _ => (0, key(&self.pos[k]), k),
        });
        self.permute(&order);
    }

    /// Storage index of every id: `index_of[id] = k`.
    pub fn index_of_ids(&self) -> Vec<usize> {
        let mut idx = vec![0; self.len()];
        for (k, id) in self.id.iter().enumerate() {
            idx[id.0 as usize] = k;
        }
        idx
    }

    /// Total kinetic energy, translational plus rotational \[J\].
    pub fn kinetic_energy(&self) -> f64 {
        let mut e = 0.0;
        for i in 0..self.len() {
            e += 0.5 * self.mass[i] * self.vel[i].norm_squared()
                + 0.5 * self.inertia[i] * self.omega[i].norm_squared();
        }
        e
    }

    /// Total volume of the spheres \[m³\].
    pub fn solid_volume(&self) -> f64 {
        self.radius
            .iter()
            .map(|r| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3))
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_mass_and_inertia_match_solid_sphere() {
        let mut p = Particles::default();
        p.push_sphere(
            Vec3::zeros(),
            Vec3::zeros(),
            Vec3::zeros(),
            1.5e-3,
            1410.0,
            MaterialId(0),
        );
        let m = 1410.0 * 4.0 / 3.0 * std::f64::consts::PI * 1.5e-3f64.powi(3);
        assert!((p.mass[0] - m).abs() < 1e-15 * m);
        assert!((p.inertia[0] - 0.4 * m * 2.25e-6).abs() < 1e-12 * p.inertia[0]);
    }
}
