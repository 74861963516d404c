//! The guards that stop a run gone unstable: the overlap bound of each contact kind, and
//! the travel and overlap errors with their messages.

use super::state::Unstable;
use super::Simulation;
use crate::engine::contact::lanes::{pair_overlap, Packed};
use crate::engine::particles::ParticleKind;
use crate::engine::Vec3;

/// A contact whose overlap broke its bound, as the pair pass saw it: written where the
/// kernel flags the breach (a rare branch), from the records it read, so the message
/// reports the overlap that broke the bound and its partner, not a state moved on since.
#[derive(Clone, Copy, Debug)]
pub(super) struct Breach {
    /// The breaching particle (slot): a pair's first (lower) member, or the sphere of a
    /// sphere–wall contact.
    pub(super) particle: u32,
    /// The other member of the contact.
    pub(super) partner: Partner,
    /// Overlap over the smaller radius (a wall: over the sphere's radius).
    pub(super) ratio: f64,
    /// The bound ratio it exceeded (the contact constants' `overlap_ratio`).
    pub(super) bound: f64,
    /// The particle's position when the pass evaluated the contact \[m\].
    pub(super) pos: Vec3,
}

/// The other member of a breaching contact. Ordered: particles by slot, then walls by
/// index (the last tie-break of [`Breach::keep_worse`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(super) enum Partner {
    /// A particle slot (above the breaching one).
    Particle(u32),
    /// A wall index.
    Wall(u16),
}

impl Breach {
    /// The breach of pair `(i, j)` (`i < j`) with bound ratio `bound`, measured on the
    /// records the lane kernel read ([`pair_overlap`]: the overlap it compared).
    #[cold]
    #[inline(never)]
    pub(super) fn pair(i: usize, j: usize, pi: &Packed, pj: &Packed, bound: f64) -> Breach {
        Breach {
            particle: i as u32,
            partner: Partner::Particle(j as u32),
            ratio: pair_overlap(pi, pj) / pi.xr[3].min(pj.xr[3]),
            bound,
            pos: pi.motion().0,
        }
    }

    /// The breach of sphere `i` at `pos` on wall `w`: `overlap` over the radius `r`.
    #[cold]
    #[inline(never)]
    pub(super) fn wall(i: usize, w: usize, pos: Vec3, overlap: f64, r: f64, bound: f64) -> Breach {
        Breach {
            particle: i as u32,
            partner: Partner::Wall(w as u16),
            ratio: overlap / r,
            bound,
            pos,
        }
    }

    /// Keep in `acc` the worse of it and `b`: the lower particle (the guard stops on the
    /// lowest offender), then the larger ratio to its bound (that particle's worst
    /// contact), then the lower partner. A total order, so the breach kept does not
    /// depend on the order the breaches are met in, nor on the number of threads.
    pub(super) fn keep_worse(acc: &mut Option<Breach>, b: Breach) {
        let worse = match acc {
            None => true,
            Some(a) if b.particle != a.particle => b.particle < a.particle,
            Some(a) => {
                let (x, y) = (b.ratio / b.bound, a.ratio / a.bound);
                x > y || (x == y && b.partner < a.partner)
            }
        };
        if worse {
            *acc = Some(b);
        }
    }
}

/// `x` with 3 decimals, or with more where 3 would not read above `bound` (a ratio that
/// broke its bound by less than the rounding), so the message never shows a number
/// below the bound it says was exceeded.
fn above(x: f64, bound: f64) -> String {
    for d in 3..=17 {
        let s = format!("{x:.d$}");
        if s.parse::<f64>().is_ok_and(|v| v > bound) {
            return s;
        }
    }
    format!("{x}")
}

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
            for w in 0..self.model.walls.len() {
                self.contacts.tables.wall[w * n + a].overlap_ratio = self.overlap_limit(a, None).0;
            }
        }
    }

    /// The travel guard's stop on particle slot `i`, built right after the drift the guard
    /// checked (nothing moves in between, and the arrays are synced from the records): the
    /// speed and position are those the check saw.
    pub(super) fn travel_error(&self, i: usize) -> Unstable {
        let p = &self.particles;
        let speed = p.vel[i].norm();
        let x = p.pos[i];
        let t_r = self.model.materials[p.material[i].0 as usize].rayleigh_time(p.radius[i]);
        let bound = self.guards.limits.max_step_travel_ratio;
        Unstable {
            step: self.clock.step + 1,
            particle: p.id[i].0,
            message: format!(
                "speed {speed:.3e} m/s at ({:.4e}, {:.4e}, {:.4e}) m moves it {} of the smallest radius in one step \
                 (limits.max_step_travel_ratio = {bound}); the step {:.3e} s is {:.3} × its Rayleigh time. Use \
                 time.step = \"auto\" or a smaller time.step, check wall speeds and initial velocities, or raise \
                 limits.max_step_travel_ratio if such speeds are intended",
                x.x,
                x.y,
                x.z,
                above(speed * self.settings.dt / self.guards.r_min, bound),
                self.settings.dt,
                self.settings.dt / t_r
            ),
        }
    }

    /// Stop on the breach the last pair pass recorded ([`Breach`]): the lowest breaching
    /// particle, its worst contact, with the overlap and position the pass saw (the state
    /// has moved on since: the gather kicked, and maybe drifted, the particles).
    pub(super) fn check_overlap(&mut self) -> Result<(), Unstable> {
        let Some(b) = self.guards.overlap_breach else {
            return Ok(());
        };
        self.sync_soa();
        let p = &self.particles;
        let i = b.particle as usize;
        let mat = |j: usize| p.material[j].0 as usize;
        let kind = |j: usize| match p.kind[j] {
            ParticleKind::Grain => "grain",
            ParticleKind::MembraneNode => "membrane node",
        };
        let (with, key) = match b.partner {
            Partner::Particle(j) => {
                let j = j as usize;
                let key = self.overlap_limit(mat(i), Some(mat(j))).1;
                (format!("{} {}", kind(j), p.id[j].0), key)
            }
            Partner::Wall(w) => {
                let key = self.overlap_limit(mat(i), None).1;
                (
                    format!("wall \"{}\"", self.model.walls[w as usize].name),
                    key,
                )
            }
        };
        let x = b.pos;
        Err(Unstable {
            step: self.clock.step,
            particle: p.id[i].0,
            message: format!(
                "{} {}: overlap {} of the smaller radius with {with} at ({:.4e}, {:.4e}, {:.4e}) m exceeds {key} = {}; \
                 the contacts are too soft for the load or the step too large: reduce time.step, slow the walls, \
                 or check that no particle starts inside another or behind a wall",
                kind(i), p.id[i].0, above(b.ratio, b.bound), x.x, x.y, x.z, b.bound
            ),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn breach(particle: u32, partner: Partner, ratio: f64, bound: f64) -> Breach {
        Breach {
            particle,
            partner,
            ratio,
            bound,
            pos: Vec3::zeros(),
        }
    }

    /// The breach kept is the same whatever order the breaches come in: the lowest
    /// particle, then its largest ratio to the bound (not the largest ratio: wall 1's
    /// 0.6 is 1.2 × its bound), then the lowest partner (particle 4 ties with wall 0).
    #[test]
    fn the_breach_kept_does_not_depend_on_the_order() {
        let all = [
            breach(7, Partner::Particle(9), 0.2, 0.05),
            breach(3, Partner::Particle(8), 0.06, 0.05),
            breach(3, Partner::Wall(1), 0.6, 0.5),
            breach(3, Partner::Wall(0), 0.08, 0.05),
            breach(3, Partner::Particle(4), 0.08, 0.05),
            breach(5, Partner::Wall(2), 9.0, 0.05),
        ];
        let mut order: Vec<usize> = (0..all.len()).collect();
        let mut rng = crate::engine::rng::Rng::new(5);
        for _ in 0..50 {
            for k in (1..order.len()).rev() {
                order.swap(k, (rng.uniform() * (k + 1) as f64) as usize);
            }
            let mut acc = None;
            for &k in &order {
                Breach::keep_worse(&mut acc, all[k]);
            }
            let got = acc.unwrap();
            assert_eq!(
                (got.particle, got.partner),
                (3, Partner::Particle(4)),
                "{order:?}"
            );
        }
    }

    /// A ratio just above its bound never reads as the bound or below it.
    #[test]
    fn a_breaching_ratio_reads_above_its_bound() {
        for (x, bound) in [
            (0.0500004, 0.05),
            (0.10004, 0.1),
            (0.0731, 0.05),
            (3.2, 0.5),
        ] {
            let s = above(x, bound);
            assert!(
                s.parse::<f64>().unwrap() > bound,
                "{x} as {s} against {bound}"
            );
        }
        assert_eq!(above(0.0731, 0.05), "0.073");
    }
}
