//! What outputs read from the state: energies, wall loads and the machine force, contact
//! statistics, the contact list and the Love–Weber and membrane stresses.

use super::{RingArm, Simulation};
use crate::engine::bodies::Load;
use crate::engine::contact::hertz_mindlin::stored_energy;
use crate::engine::contact::WallGeometry;
use crate::engine::particles::ParticleKind;
use crate::engine::walls::Motion;
use crate::engine::Vec3;

/// A pair in touch in the last force evaluation, with its geometry at the current
/// positions.
pub(super) struct PairTouch {
    /// Pair slot.
    pub(super) k: usize,
    /// First particle.
    pub(super) i: usize,
    /// Second particle.
    pub(super) j: usize,
    /// Centre-to-centre vector `x_i − x_j` \[m\].
    pub(super) d: Vec3,
    /// Its length `|d|` \[m\].
    pub(super) dist: f64,
    /// Overlap `r_i + r_j − |d|` \[m\] (the positions may have moved since the
    /// evaluation: it may be ≤ 0).
    pub(super) overlap: f64,
}

/// Touching and sliding contacts of one kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ContactCount {
    /// Contacts in touch.
    pub touching: usize,
    /// Of them, those at the Coulomb cap.
    pub sliding: usize,
}

impl ContactCount {
    fn add(&mut self, sliding: bool) {
        self.touching += 1;
        self.sliding += sliding as usize;
    }

    /// Sliding over touching contacts; 0 when none touches [-].
    pub fn fraction(&self) -> f64 {
        if self.touching == 0 {
            0.0
        } else {
            self.sliding as f64 / self.touching as f64
        }
    }

    /// The sum of two counts.
    pub fn plus(self, other: ContactCount) -> ContactCount {
        ContactCount {
            touching: self.touching + other.touching,
            sliding: self.sliding + other.sliding,
        }
    }
}

/// The contacts of the grains by partner: [`Simulation::grain_sliding`].
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct GrainSliding {
    /// Grain–grain contacts.
    pub grains: ContactCount,
    /// Grain–membrane-node contacts.
    pub nodes: ContactCount,
    /// Grain–wall contacts, per wall.
    pub walls: Vec<ContactCount>,
}

/// A sphere–wall entry in touch in the last force evaluation.
pub(super) struct WallSlot {
    /// Entry of the wall list.
    pub(super) k: usize,
    /// Particle.
    pub(super) i: usize,
    /// Wall.
    pub(super) w: usize,
}

impl Simulation {
    /// The pairs in touch in the last force evaluation (state ≠ 0), by ascending slot,
    /// with their geometry at the current positions (read-only; outputs and guards).
    pub(super) fn touching_pairs(&self) -> impl Iterator<Item = PairTouch> + '_ {
        let p = &self.particles;
        let pairs = &self.contacts.pairs;
        let touching = pairs.state.iter().enumerate().filter(|(_, &s)| s != 0);
        touching.map(move |(k, _)| {
            let (i, j) = (
                pairs.first[k] as usize,
                self.contacts.lists.verlet.partner[k] as usize,
            );
            let d = p.pos[i] - p.pos[j];
            let dist = d.norm();
            let overlap = p.radius[i] + p.radius[j] - dist;
            PairTouch {
                k,
                i,
                j,
                d,
                dist,
                overlap,
            }
        })
    }

    /// The sphere–wall entries in touch in the last force evaluation (state ≠ 0), by
    /// ascending entry.
    pub(super) fn touching_walls(&self) -> impl Iterator<Item = WallSlot> + '_ {
        let wl = &self.contacts.lists.wall_list;
        let touching = self.contacts.walls.state.iter().enumerate();
        touching.filter(|(_, &s)| s != 0).map(|(k, _)| WallSlot {
            k,
            i: wl.particle[k] as usize,
            w: wl.wall[k] as usize,
        })
    }

    /// Elastic energy stored now \[J\]: in the contacts (Hertz `(2/5) k_n δ²`, the
    /// tangential spring `|F_t|² / (2 k_t)` and, with rolling resistance, the rolling
    /// spring `|M_r|² / (2 k_r)`; pairs and walls) and in the membranes' hinges and edge
    /// springs `½ k (l − l₀)²` (stretched ones only where springs carry tension only).
    /// Read after a step whose forces were stored.
    pub fn elastic_energy(&self) -> (f64, f64) {
        let p = &self.particles;
        let opts = &self.settings.opts;
        let mut contacts = 0.0;
        for PairTouch {
            k, i, j, overlap, ..
        } in self.touching_pairs()
        {
            if overlap <= 0.0 {
                continue;
            }
            let r_star = p.radius[i] * p.radius[j] / (p.radius[i] + p.radius[j]);
            let c = self.pair(p.material[i].0 as usize, p.material[j].0 as usize);
            let (ht, hr) = (
                self.contacts.lists.verlet.hist_t[k],
                self.contacts.lists.verlet.hist_r.get(k),
            );
            let e = stored_energy(c, r_star, overlap, opts, ht, hr);
            contacts += e.normal;
            contacts += e.tangential;
            contacts += e.rolling;
        }
        let wl = &self.contacts.lists.wall_list;
        for WallSlot { k, i, w } in self.touching_walls() {
            let Some(t) = self.model.walls[w].touch(&p.pos[i]) else {
                continue;
            };
            let overlap = p.radius[i] - t.dist;
            if overlap <= 0.0 {
                continue;
            }
            let r_star = match self.settings.opts.wall_geometry {
                WallGeometry::Yade => 0.5 * p.radius[i],
                _ => p.radius[i],
            };
            let c = self.wall_pair(w, p.material[i].0 as usize);
            let e = stored_energy(c, r_star, overlap, opts, wl.hist_t[k], wl.hist_r.get(k));
            contacts += e.normal;
            contacts += e.tangential;
            contacts += e.rolling;
        }
        let mut springs = 0.0;
        for m in &self.model.membranes {
            for e in 0..m.edges.len() {
                if let Some(s) = m.edge(e, &p.pos, &p.vel) {
                    springs += 0.5 * m.k * s.stretch * s.stretch;
                }
            }
            for h in 0..m.hinges.len() {
                springs += m.hinge(h, |i| p.pos[m.slots[i as usize] as usize]).0;
            }
        }
        (contacts, springs)
    }

    /// Potential energy of gravity, `−Σ m g · x` \[J\] (free particles).
    pub fn gravity_energy(&self) -> f64 {
        let p = &self.particles;
        (0..p.len())
            .filter(|&i| !self.is_clamped(i))
            .map(|i| -p.mass[i] * self.settings.gravity.dot(&p.pos[i]))
            .sum()
    }

    /// Machine force on wall `w` \[N\]: the force the machine must add to keep the wall on
    /// its path, `−(F_particles + F_ring + p A_cap n)`, where `F_ring` is what the
    /// clamped membrane rings riding on the wall push on it and the last term is the
    /// vacuum on the sealed platen (cap area `A_cap`, normal `n` towards the sample).
    /// Read after a step whose forces were stored (outputs, servo steps).
    pub fn machine_force_vector(&self, w: usize) -> Vec3 {
        let wall = &self.model.walls[w];
        let mut f = -self.wall_load(w);
        let pos = &self.particles.pos;
        for m in &self.model.membranes {
            let Some(cw) = m.clamp_walls else { continue };
            let half = m.clamped.len() / 2;
            for (end, &wall_end) in cw.iter().enumerate() {
                if wall_end != w {
                    continue;
                }
                let ring = if end == 0 {
                    &m.clamped[..half]
                } else {
                    &m.clamped[half..]
                };
                let n = wall.plane().map(|(_, n)| n);
                for &c in ring {
                    let fc = self.particles.force[m.slots[c as usize] as usize];
                    // A radially free ring pushes on its platen only along the normal.
                    f -= match n.filter(|_| m.radial_free) {
                        Some(n) => n * fc.dot(&n),
                        None => fc,
                    };
                }
                // The cap's outward area vector points away from the sample: the outside
                // pressure pushes the platen along −A.
                f += m.pressure * m.cap_area(pos, end);
            }
        }
        f
    }

    /// What the sample pushed on each rigid body at the last force evaluation, through
    /// the walls it carries in the current stage ([`Simulation::start_body_loads`]);
    /// empty without bodies.
    pub fn body_loads(&self) -> &[Load] {
        &self.passes.work.body_loads
    }

    /// The bodies' loads of this force evaluation, first part (after the force passes,
    /// before the gather, while the packed records hold the positions the forces were
    /// computed at): the contact forces and torques of the particles touching the walls
    /// a body carries, and the outside pressure on the sealed ends riding on them
    /// (`−p A_cap` at the ring's centre); torques about each body's centre of mass. The
    /// clamped rings' part needs their nodes' gathered forces: this records each node's
    /// lever arm, and [`Simulation::finish_body_loads`] adds it after the gather. Both
    /// parts run at the same point of every step, fused or not, and sum in a fixed order
    /// (walls, caps, then ring nodes, each ascending), so the bodies move alike on any
    /// thread count and however a run is cut into calls.
    pub(super) fn start_body_loads(&mut self) {
        let Some(bodies) = &self.model.bodies else {
            return;
        };
        let mut loads = std::mem::take(&mut self.passes.work.body_loads);
        let mut arms = std::mem::take(&mut self.passes.work.ring_arms);
        let mut caps = std::mem::take(&mut self.passes.work.cap_loads);
        let mut centre = std::mem::take(&mut self.passes.work.body_centres);
        loads.clear();
        loads.resize(bodies.len(), Load::default());
        arms.clear();
        caps.clear();
        centre.clear();
        centre.extend((0..bodies.len()).map(|b| bodies.frame(b).centre));
        let carrier = |w: usize| match self.clock.stage.motions[w] {
            Motion::Body(b) => Some(b),
            _ => None,
        };
        // Where the forces were computed: the packed records while they are fresh (a
        // fused drift wrote the grains there only), else the particle arrays.
        let (pk, p) = (&self.passes.records.packed, &self.particles);
        let fresh = self.passes.records.is_fresh();
        let pos_at = |i: usize| if fresh { pk[i].motion().0 } else { p.pos[i] };
        for WallSlot { k, i, w } in self.touching_walls() {
            let Some(b) = carrier(w) else { continue };
            let out = &self.contacts.walls.out[k];
            let x = pos_at(i);
            // The reaction of the contact's force and torque on the particle.
            loads[b].force -= out.force;
            loads[b].torque -= (x - centre[b]).cross(&out.force) + out.torque;
        }
        for m in &self.model.membranes {
            let Some(cw) = m.clamp_walls else { continue };
            if m.held {
                continue;
            }
            let half = m.clamped.len() / 2;
            for (end, &w) in cw.iter().enumerate() {
                let Some(b) = carrier(w) else { continue };
                // The sleeve's nodes are current in the particle arrays (the fused drift
                // writes them there as well).
                let (area, at) = m.cap(&p.pos, end);
                let f = -m.pressure * area;
                loads[b].force += f;
                loads[b].torque += (at - centre[b]).cross(&f);
                caps.push((b, f, at));
                let ring = if end == 0 {
                    &m.clamped[..half]
                } else {
                    &m.clamped[half..]
                };
                let normal = self.model.walls[w]
                    .plane()
                    .map(|(_, n)| n)
                    .filter(|_| m.radial_free);
                for &c in ring {
                    let i = m.slots[c as usize] as usize;
                    arms.push(RingArm {
                        body: b,
                        node: i,
                        arm: pos_at(i) - centre[b],
                        normal,
                    });
                }
            }
        }
        self.passes.work.body_loads = loads;
        self.passes.work.ring_arms = arms;
        self.passes.work.cap_loads = caps;
        self.passes.work.body_centres = centre;
    }

    /// The bodies' loads, second part (after the gather): what each clamped ring node
    /// pushes on the body carrying its wall (along the normal only, for a radially free
    /// ring), at the lever arm [`Simulation::start_body_loads`] recorded.
    pub(super) fn finish_body_loads(&mut self) {
        let work = &mut self.passes.work;
        for a in &work.ring_arms {
            let fc = self.particles.force[a.node];
            let f = match a.normal {
                Some(n) => n * fc.dot(&n),
                None => fc,
            };
            work.body_loads[a.body].force += f;
            work.body_loads[a.body].torque += a.arm.cross(&f);
        }
    }

    /// Axial machine force on plane `w` \[N\], compression positive (along the plane's
    /// normal towards the particles); 0 for other shapes.
    pub fn machine_force(&self, w: usize) -> f64 {
        match &self.model.walls[w].shape {
            crate::engine::walls::Shape::Plane { .. } => {
                let (_, normal) = self.model.walls[w].plane().expect("a plane");
                self.machine_force_vector(w).dot(&normal)
            }
            _ => 0.0,
        }
    }

    /// Force exerted by the particles on wall `w` \[N\], from the last force evaluation.
    pub fn wall_load(&self, w: usize) -> Vec3 {
        let mut f = Vec3::zeros();
        for s in self.touching_walls().filter(|s| s.w == w) {
            f -= self.contacts.walls.out[s.k].force;
        }
        f
    }

    /// Largest relative force error of the force-controlled walls: `|F − target|` over
    /// the vacuum load `p A_cap` on the sealed end riding on that wall (over 1 N where
    /// none); 0 without servos.
    pub fn servo_error(&self) -> f64 {
        let mut worst = 0.0f64;
        for w in 0..self.model.walls.len() {
            let Motion::Servo { force, .. } = self.clock.stage.motions[w] else {
                continue;
            };
            let mut load = 0.0;
            for m in &self.model.membranes {
                if let Some(cw) = m.clamp_walls {
                    for (end, &we) in cw.iter().enumerate() {
                        if we == w {
                            load +=
                                (m.pressure * m.cap_area(&self.particles.pos, end).norm()).abs();
                        }
                    }
                }
            }
            let scale = if load > 0.0 { load } else { 1.0 };
            worst = worst.max((self.machine_force(w) - force).abs() / scale);
        }
        worst
    }

    /// Force exerted by the particles on each wall \[N\] and its torque about the wall's
    /// anchor [N·m], from the last force evaluation.
    pub fn wall_loads(&self) -> Vec<(Vec3, Vec3)> {
        let mut loads = vec![(Vec3::zeros(), Vec3::zeros()); self.model.walls.len()];
        for WallSlot { k, i, w } in self.touching_walls() {
            let f = self.contacts.walls.out[k].force;
            let wall = &self.model.walls[w];
            let x = self.particles.pos[i];
            let contact = wall.touch(&x).map_or(x, |t| x - t.n * t.dist);
            loads[w].0 -= f;
            loads[w].1 -= (contact - wall.anchor()).cross(&f);
        }
        loads
    }

    /// Number of particle–particle contacts in touch, and of sliding ones.
    pub fn contact_counts(&self) -> (usize, usize) {
        let state = &self.contacts.pairs.state;
        let touching = state.iter().filter(|&&s| s > 0).count();
        let sliding = state.iter().filter(|&&s| s == 2).count();
        (touching, sliding)
    }

    /// Coordination number `2 N_c / N` of particle–particle contacts [-].
    pub fn coordination(&self) -> f64 {
        let n = self.particles.len().max(1);
        2.0 * self.contact_counts().0 as f64 / n as f64
    }

    /// Unbalanced-force ratio: mean net force on particles over mean contact force [-]
    /// (YADE's `unbalancedForce`); 0 when nothing touches.
    pub fn unbalanced_force(&self) -> f64 {
        let p = &self.particles;
        // Particles held by a clamp are not free: their net force is the clamp's reaction.
        let free = (0..p.len()).filter(|&i| !self.is_clamped(i));
        let n_free = free.clone().count().max(1);
        let net: f64 = free.map(|i| p.force[i].norm()).sum();
        let mut contact = 0.0;
        let mut count = 0usize;
        let c = &self.contacts;
        let slots = c
            .pairs
            .out
            .iter()
            .zip(&c.pairs.state)
            .chain(c.walls.out.iter().zip(&c.walls.state));
        for (o, s) in slots {
            if *s > 0 {
                contact += o.force.norm();
                count += 1;
            }
        }
        if count == 0 || contact == 0.0 {
            return 0.0;
        }
        (net / n_free as f64) / (contact / count as f64)
    }

    /// Contacts of the grains: coordination (contacts per grain, with grains, membrane
    /// nodes and walls), the same without rattlers (grains with fewer than 2 contacts),
    /// and the fraction of sliding contacts among all touching ones.
    pub fn grain_contact_stats(&self) -> (f64, f64, f64) {
        let p = &self.particles;
        let mut count = vec![0u32; p.len()];
        let (mut touching, mut sliding) = (0usize, 0usize);
        // Every slot, pairs then wall entries: its state and the particles it joins (a
        // wall entry one).
        let (slots, partner) = (&self.contacts.pairs, &self.contacts.lists.verlet.partner);
        let pairs = slots.state.iter().enumerate();
        let pairs = pairs.map(|(k, &st)| (st, slots.first[k], Some(partner[k])));
        let walls = self.contacts.walls.state.iter().enumerate();
        let walls = walls.map(|(k, &st)| (st, self.contacts.lists.wall_list.particle[k], None));
        for (st, a, b) in pairs.chain(walls) {
            if st == 0 {
                continue;
            }
            touching += 1;
            sliding += (st == 2) as usize;
            count[a as usize] += 1;
            if let Some(b) = b {
                count[b as usize] += 1;
            }
        }
        let (mut n, mut c, mut n2, mut c2) = (0usize, 0u64, 0usize, 0u64);
        for (i, &ci) in count.iter().enumerate() {
            if p.kind[i] != ParticleKind::Grain {
                continue;
            }
            n += 1;
            c += ci as u64;
            if ci >= 2 {
                n2 += 1;
                c2 += count[i] as u64;
            }
        }
        let z = if n > 0 { c as f64 / n as f64 } else { 0.0 };
        let zm = if n2 > 0 { c2 as f64 / n2 as f64 } else { 0.0 };
        let sf = if touching > 0 {
            sliding as f64 / touching as f64
        } else {
            0.0
        };
        (z, zm, sf)
    }

    /// Touching and sliding contacts of the grains by what they touch: other grains,
    /// membrane nodes, and each wall (indexed as `walls`). Node–node contacts are left
    /// out. A contact slides when the last force evaluation put its tangential force at
    /// the Coulomb cap (contact state 2).
    pub fn grain_sliding(&self) -> GrainSliding {
        let kind = &self.particles.kind;
        let grain = |i: u32| kind[i as usize] == ParticleKind::Grain;
        let mut out = GrainSliding {
            walls: vec![ContactCount::default(); self.model.walls.len()],
            ..GrainSliding::default()
        };
        let pairs = &self.contacts.pairs;
        for (k, &st) in pairs.state.iter().enumerate() {
            if st == 0 {
                continue;
            }
            let (a, b) = (
                grain(pairs.first[k]),
                grain(self.contacts.lists.verlet.partner[k]),
            );
            let count = match (a, b) {
                (true, true) => &mut out.grains,
                (true, false) | (false, true) => &mut out.nodes,
                (false, false) => continue,
            };
            count.add(st == 2);
        }
        let wl = &self.contacts.lists.wall_list;
        for (k, &st) in self.contacts.walls.state.iter().enumerate() {
            if st != 0 && grain(wl.particle[k]) {
                out.walls[wl.wall[k] as usize].add(st == 2);
            }
        }
        out
    }

    /// Touching particle pairs as `(index i, index j, force on i, contact point)`
    /// (storage indices; map them to ids with `particles.id`).
    pub fn contacts(&self) -> Vec<(u32, u32, Vec3, Vec3)> {
        let p = &self.particles;
        let slots = &self.contacts.pairs.out;
        let mut out = Vec::new();
        for t in self.touching_pairs() {
            let i = t.i;
            let point = p.pos[i] - t.d / t.dist * (p.radius[i] - 0.5 * t.overlap);
            out.push((i as u32, t.j as u32, slots[t.k].force, point));
        }
        out
    }

    /// Love–Weber stress over the axis-aligned box `[lo, hi]`, compression positive \[Pa\]:
    /// `σ = −(1/V)(Σ_c f ⊗ l − Σ_p m v ⊗ v)`, summed over particles whose centre lies in
    /// the box, `l` from the centre to the contact point, walls included.
    pub fn love_weber(&self, lo: Vec3, hi: Vec3) -> [[f64; 3]; 3] {
        let inside = |x: &Vec3| (0..3).all(|k| x[k] >= lo[k] && x[k] <= hi[k]);
        let vol: f64 = (0..3).map(|k| hi[k] - lo[k]).product();
        self.love_weber_of(inside, vol)
    }

    /// Love–Weber stress of every particle (grains and membrane nodes) over the volume
    /// `vol`, compression positive \[Pa\]: the grain skeleton with its boundary. Pairs
    /// enter with their whole branch vector, wall contacts from the centre to the contact
    /// point, kinetic term subtracted.
    pub fn love_weber_body(&self, vol: f64) -> [[f64; 3]; 3] {
        self.love_weber_of(|_| true, vol)
    }

    /// The part of the membranes' edge springs and dashpots in the stress of a sample
    /// over `vol` (tension negative) \[Pa\]: `−(1/V) Σ_e f_e l_e u_e ⊗ u_e`. Added to
    /// [`Simulation::love_weber_body`] it gives the stress of grains and sleeve as one
    /// body, which at rest equals the load on its boundary (the vacuum, the platens).
    pub fn membrane_stress(&self, vol: f64) -> [[f64; 3]; 3] {
        let p = &self.particles;
        let mut s = nalgebra::Matrix3::<f64>::zeros();
        for m in &self.model.membranes {
            let slot = |i: u32| m.slots[i as usize] as usize;
            for e in 0..m.edges.len() {
                if let Some(x) = m.edge(e, &p.pos, &p.vel) {
                    // Force on a is u f, branch from a to b is d.
                    s += (x.u * x.force) * x.d.transpose();
                }
            }
            // A hinge's four forces sum to zero: their moment −Σ f_q x_qᵀ, about the
            // hinge's centre for round-off.
            for h in 0..m.hinges.len() {
                let x = m.hinges[h].0.map(|i| p.pos[slot(i)]);
                let c = (x[0] + x[1] + x[2] + x[3]) / 4.0;
                let (_, f) = m.hinge(h, |i| p.pos[slot(i)]);
                for q in 0..4 {
                    s -= f[q] * (x[q] - c).transpose();
                }
            }
        }
        let s = -s / vol;
        [0, 1, 2].map(|a| [0, 1, 2].map(|b| s[(a, b)]))
    }

    /// Each particle's stress moment `Σ_c f_c ⊗ (x_c − x_p) − m v ⊗ v` over its contacts
    /// (pairs and walls; `f_c` the force on it, `x_c` the contact point) \[N m\]: the
    /// terms [`Simulation::love_weber_body`] sums, per particle and before the sign and
    /// the volume. Summed over the particles of a sub-volume `V` and scaled by `−1/V`
    /// it is that sub-volume's Love–Weber stress (compression positive).
    pub fn stress_moments(&self) -> Vec<nalgebra::Matrix3<f64>> {
        let p = &self.particles;
        let mut m = vec![nalgebra::Matrix3::<f64>::zeros(); p.len()];
        for t in self.touching_pairs() {
            let (i, j, f) = (t.i, t.j, self.contacts.pairs.out[t.k].force);
            let n = t.d / t.dist;
            m[i] += f * (-n * (p.radius[i] - 0.5 * t.overlap)).transpose();
            m[j] += (-f) * (n * (p.radius[j] - 0.5 * t.overlap)).transpose();
        }
        for WallSlot { k, i, w } in self.touching_walls() {
            if let Some(t) = self.model.walls[w].touch(&p.pos[i]) {
                m[i] += self.contacts.walls.out[k].force * (-t.n * t.dist).transpose();
            }
        }
        for (i, mi) in m.iter_mut().enumerate() {
            *mi -= p.vel[i] * p.vel[i].transpose() * p.mass[i];
        }
        m
    }

    pub(super) fn love_weber_of(&self, inside: impl Fn(&Vec3) -> bool, vol: f64) -> [[f64; 3]; 3] {
        let p = &self.particles;
        let mut s = nalgebra::Matrix3::<f64>::zeros();
        for t in self.touching_pairs() {
            let (i, j, f) = (t.i, t.j, self.contacts.pairs.out[t.k].force);
            let n = t.d / t.dist;
            if inside(&p.pos[i]) {
                s += f * (-n * (p.radius[i] - 0.5 * t.overlap)).transpose();
            }
            if inside(&p.pos[j]) {
                s += (-f) * (n * (p.radius[j] - 0.5 * t.overlap)).transpose();
            }
        }
        for WallSlot { k, i, w } in self.touching_walls() {
            if !inside(&p.pos[i]) {
                continue;
            }
            if let Some(t) = self.model.walls[w].touch(&p.pos[i]) {
                s += self.contacts.walls.out[k].force * (-t.n * t.dist).transpose();
            }
        }
        for i in 0..p.len() {
            if inside(&p.pos[i]) {
                s -= p.vel[i] * p.vel[i].transpose() * p.mass[i];
            }
        }
        let s = -s / vol;
        [0, 1, 2].map(|a| [0, 1, 2].map(|b| s[(a, b)]))
    }
}
