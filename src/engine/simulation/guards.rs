//! The guards that stop a run gone unstable: the overlap bound of each contact kind, and
//! the travel and overlap errors with their messages.

use super::state::Unstable;
use super::Simulation;
use crate::engine::particles::ParticleKind;

impl Simulation {
    /// Overlap bound ratio of a contact between materials `a` and `b` (`None`: a wall)
    /// and the scene key it comes from.
    pub fn overlap_limit(&self, a: usize, b: Option<usize>) -> (f64, &'static str) {
        let mem = &self.guards.membrane_material;
        if mem[a] || b.is_some_and(|b| mem[b]) {
            (
                self.guards.limits.max_overlap_ratio_membrane,
                "limits.max_overlap_ratio_membrane",
            )
        } else {
            (
                self.guards.limits.max_overlap_ratio,
                "limits.max_overlap_ratio",
            )
        }
    }

    /// Write the overlap bounds into the pair and wall constants.
    pub(super) fn apply_overlap_limits(&mut self) {
        let n = self.contacts.tables.n_mat;
        for a in 0..n {
            for b in 0..n {
                self.contacts.tables.pair[a * n + b].overlap_ratio =
                    self.overlap_limit(a, Some(b)).0;
            }
            for w in 0..self.walls.len() {
                self.contacts.tables.wall[w * n + a].overlap_ratio = self.overlap_limit(a, None).0;
            }
        }
    }

    pub(super) fn travel_error(&self, i: usize) -> Unstable {
        let p = &self.particles;
        let speed = p.vel[i].norm();
        let x = p.pos[i];
        let t_r = self.materials[p.material[i].0 as usize].rayleigh_time(p.radius[i]);
        Unstable {
            step: self.step + 1,
            particle: p.id[i].0,
            message: format!(
                "speed {speed:.3e} m/s at ({:.4e}, {:.4e}, {:.4e}) m moves it {:.3} of the smallest radius in one step \
                 (limits.max_step_travel_ratio = {}); the step {:.3e} s is {:.3} × its Rayleigh time. Use \
                 time.step = \"auto\" or a smaller time.step, check wall speeds and initial velocities, or raise \
                 limits.max_step_travel_ratio if such speeds are intended",
                x.x,
                x.y,
                x.z,
                speed * self.dt / self.guards.r_min,
                self.guards.limits.max_step_travel_ratio,
                self.dt,
                self.dt / t_r
            ),
        }
    }

    pub(super) fn check_overlap(&mut self) -> Result<(), Unstable> {
        let i = self.guards.overlap_breach;
        if i == u32::MAX {
            return Ok(());
        }
        self.sync_soa();
        let i = i as usize;
        let p = &self.particles;
        let x = p.pos[i];
        // Find the worst overlap of this particle against its bound, for the message.
        let mat = |j: usize| p.material[j].0 as usize;
        let kind = |j: usize| match p.kind[j] {
            ParticleKind::Grain => "grain",
            ParticleKind::MembraneNode => "membrane node",
        };
        let (mut worst, mut bound) = (0.0f64, self.overlap_limit(mat(i), None));
        let mut with = String::new();
        let mut consider = |ratio: f64, lim: (f64, &'static str), what: &dyn Fn() -> String| {
            if ratio / lim.0 > worst / bound.0 {
                (worst, bound, with) = (ratio, lim, what());
            }
        };
        for t in self.touching_pairs() {
            let (a, b) = (t.i, t.j);
            if a == i || b == i {
                let ratio = t.overlap / p.radius[a].min(p.radius[b]);
                let j = if a == i { b } else { a };
                consider(ratio, self.overlap_limit(mat(a), Some(mat(b))), &|| {
                    format!("{} {}", kind(j), p.id[j].0)
                });
            }
        }
        for k in self.lists.wall_list.start[i]..self.lists.wall_list.start[i + 1] {
            let wall = &self.walls[self.lists.wall_list.wall[k as usize] as usize];
            if let Some(t) = wall.touch(&x) {
                consider(
                    (p.radius[i] - t.dist) / p.radius[i],
                    self.overlap_limit(mat(i), None),
                    &|| format!("wall \"{}\"", wall.name),
                );
            }
        }
        Err(Unstable {
            step: self.step,
            particle: p.id[i].0,
            message: format!(
                "{} {}: overlap {worst:.3} of the smaller radius with {with} at ({:.4e}, {:.4e}, {:.4e}) m exceeds {} = {}; \
                 the contacts are too soft for the load or the step too large: reduce time.step, slow the walls, \
                 or check that no particle starts inside another or behind a wall",
                kind(i), p.id[i].0, x.x, x.y, x.z, bound.1, bound.0
            ),
        })
    }
}
