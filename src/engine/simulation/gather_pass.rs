//! Steps 1 and 6: the first half-kick and drift, the gather of every particle's sums
//! with the second half-kick (fused with the next drift), and the packed records with
//! their staleness protocol.

use super::state::{SlotOut, Unstable};
use super::{Simulation, ROW_BLOCK};
use crate::engine::contact::lanes::{prefetch, unpad, Packed, Sums};
use crate::engine::particles::Particles;
use crate::engine::Vec3;

/// Particles in one block of the first half-kick pass (run on the team).
const PARTICLE_CHUNK: usize = 1024;

/// How many particles ahead the gather asks the cache for the reactions it will collect.
const GATHER_AHEAD: usize = 8;

/// The particles' numbers packed for the pair loop, and which copy of the motion is
/// current: the records, the particle arrays, or both. Each method below is one rule of
/// the protocol; nothing else writes the two flags.
#[derive(Default)]
pub(super) struct Records {
    /// One record per particle: written by a fused drift, else refreshed from the
    /// particle arrays by the pair pass.
    pub(super) packed: Vec<Packed>,
    /// The records hold the current positions, velocities and spins.
    fresh: bool,
    /// The particle arrays' positions, velocities and spins are behind the records.
    arrays_behind: bool,
}

impl Records {
    /// Whether the records hold the current motion: true after a fused drift or a
    /// refresh, until something moves particles through the particle arrays.
    pub(super) fn is_fresh(&self) -> bool {
        self.fresh
    }

    /// Whether the particle arrays are behind the records: only a fused drift writes the
    /// records alone (for the particles before `soa_from`: in a scene with no membrane,
    /// all of them); a sync of the arrays ends it.
    pub(super) fn arrays_behind(&self) -> bool {
        self.arrays_behind
    }

    /// The records while they are fresh, for a move that keeps them current itself (the
    /// carried rings write their nodes' records too); `None` when they are stale.
    pub(super) fn fresh_mut(&mut self) -> Option<&mut [Packed]> {
        self.fresh.then_some(&mut self.packed[..])
    }

    /// Rule: something moves particles through the particle arrays (a first half-kick,
    /// growing radii, anything between calls): the records are stale until a refresh.
    /// The caller has brought the arrays up to date first.
    pub(super) fn moved_through_arrays(&mut self) {
        self.fresh = false;
    }

    /// Rule: the arrays were copied back from the records: they are current again.
    pub(super) fn arrays_synced(&mut self) {
        self.arrays_behind = false;
    }

    /// Rule: the records were copied from the (current) arrays: they are fresh.
    pub(super) fn refreshed(&mut self) {
        self.fresh = true;
    }

    /// Rule after the gather's kick: with a fused `drift` the records hold the new motion
    /// and the arrays do too only where the drift wrote them (`arrays_written`); a kick
    /// alone writes the arrays only, leaving the records stale.
    pub(super) fn after_kick(&mut self, drift: bool, arrays_written: bool) {
        self.fresh = drift;
        self.arrays_behind = drift && !arrays_written;
    }

    /// Rule: the particle arrays were replaced (a restore): they are the state, and the
    /// records are stale.
    pub(super) fn arrays_replaced(&mut self) {
        self.arrays_behind = false;
        self.fresh = false;
    }
}

impl Simulation {
    /// Phase 1 alone: first half-kick and drift.
    pub(super) fn kick_drift(&mut self) -> Result<(), Unstable> {
        self.stale_packed();
        let dt = self.settings.dt;
        let travel_lim2 =
            (self.guards.limits.max_step_travel_ratio * self.guards.r_min / dt).powi(2);
        let p = &mut self.particles;
        let half_inv = &self.per_particle.half_inv;
        let x_ref = &self.status.travel_ref;
        let (force, torque) = (&p.force, &p.torque);
        let items = motion_chunks((&mut p.pos, &mut p.vel, &mut p.omega), PARTICLE_CHUNK);
        let mut parts = Vec::new();
        self.passes.team.map(
            items,
            None,
            |b, ((xs, vs), ws)| {
                let mut acc = (0.0, u32::MAX);
                for (q, ((x, v), w)) in xs.iter_mut().zip(vs).zip(ws).enumerate() {
                    let i = b * PARTICLE_CHUNK + q;
                    let (hm, hi) = half_inv[i];
                    *v += force[i] * hm;
                    *w += torque[i] * hi;
                    *x += *v * dt;
                    let d2 = moved2(x_ref, i, x);
                    acc =
                        farthest_first_bad(acc, travel_check(i, v.norm_squared(), travel_lim2, d2));
                }
                acc
            },
            &mut parts,
        );
        let (max_d2, bad) = parts.into_iter().fold((0.0, u32::MAX), farthest_first_bad);
        self.finish_drift(max_d2, bad)
    }

    /// After a drift: stop on the travel guard, else set the travel bound from the
    /// largest squared distance `max_d2` of a particle from its position at the last
    /// rebuild, plus the growth since then.
    ///
    /// The bound used to be the sum over steps of the largest speed times the step. The
    /// VPP sample's sleeve nodes vibrate at up to 0.8 m/s with amplitudes far below the
    /// skin, and that sum rebuilt the lists every 33 steps during loading; measured
    /// distances rebuild them when a particle has really moved half the skin (as LAMMPS's
    /// `neigh_modify check yes` does). README, "Speed".
    pub(super) fn finish_drift(&mut self, max_d2: f64, bad: u32) -> Result<(), Unstable> {
        if bad != u32::MAX {
            self.sync_soa();
            return Err(self.travel_error(bad as usize));
        }
        if self.status.travel.is_finite() {
            self.status.travel = max_d2.sqrt() + self.status.grown;
        }
        Ok(())
    }

    /// Mark the records stale (something moves particles through the particle arrays),
    /// first bringing the arrays up to date if only the records were.
    pub(super) fn stale_packed(&mut self) {
        self.sync_soa();
        self.passes.records.moved_through_arrays();
    }

    /// Copy the records' positions, velocities and spins back into the particle arrays
    /// when they are behind.
    pub(super) fn sync_soa(&mut self) {
        if !self.passes.records.arrays_behind() {
            return;
        }
        let p = &mut self.particles;
        let pk = &self.passes.records.packed;
        let items = motion_chunks((&mut p.pos, &mut p.vel, &mut p.omega), ROW_BLOCK);
        self.passes.team.map(
            items,
            None,
            |b, ((xs, vs), ws)| {
                for (q, ((x, v), w)) in xs.iter_mut().zip(vs).zip(ws).enumerate() {
                    (*x, *v, *w) = pk[b * ROW_BLOCK + q].motion();
                }
            },
            &mut Vec::new(),
        );
        self.passes.records.arrays_synced();
    }

    /// Copy the particle arrays into the records the pair loop reads.
    pub(super) fn refresh_packed(&mut self) {
        debug_assert!(
            !self.passes.records.arrays_behind(),
            "the particle arrays are current before a refresh"
        );
        let p = &self.particles;
        let passes = &mut self.passes;
        passes.records.packed.resize(p.len(), Packed::default());
        let items: Vec<_> = passes.records.packed.chunks_mut(ROW_BLOCK).collect();
        passes.team.map(
            items,
            None,
            |b, chunk| {
                for (q, r) in chunk.iter_mut().enumerate() {
                    let i = b * ROW_BLOCK + q;
                    *r = Packed::new(&p.pos[i], p.radius[i], &p.vel[i], p.mass[i], &p.omega[i]);
                }
            },
            &mut Vec::new(),
        );
        passes.records.refreshed();
    }

    /// Complete every particle's sums in a fixed order: row total, then the reactions of
    /// the pairs where it is second (ascending pair index), then its wall slots.
    pub(super) fn gather_pass(&mut self, kick: bool, drift: bool) -> (f64, u32) {
        let dt = self.settings.dt;
        let n = self.particles.len();
        let Particles {
            pos,
            vel,
            omega,
            force,
            torque,
            ..
        } = &mut self.particles;
        let (contacts, passes) = (&self.contacts, &mut self.passes);
        let ctx = GatherCtx {
            xs: &contacts.pairs.xcol_start,
            xp: &contacts.pairs.xcol_pair,
            po: &contacts.pairs.out,
            wo: &contacts.walls.out,
            ws: &self.contacts.lists.wall_list.start,
            rt: &passes.work.row_total,
            x_ref: &self.status.travel_ref,
            ext: &passes.work.ext_force,
            half_inv: &self.per_particle.half_inv,
            clamped: &self.per_particle.clamped,
            dt,
            travel_lim2: (self.guards.limits.max_step_travel_ratio * self.guards.r_min / dt)
                .powi(2),
            kick,
            drift,
            soa_from: self.per_particle.soa_from,
        };
        // A drift also writes the records the next pair pass reads.
        passes.records.packed.resize(n, Packed::default());
        // Chunks of ROW_BLOCK particles, as the pair pass uses.
        let items: Vec<_> = force
            .chunks_mut(ROW_BLOCK)
            .zip(torque.chunks_mut(ROW_BLOCK))
            .zip(vel.chunks_mut(ROW_BLOCK))
            .zip(omega.chunks_mut(ROW_BLOCK))
            .zip(pos.chunks_mut(ROW_BLOCK))
            .zip(passes.records.packed.chunks_mut(ROW_BLOCK))
            .map(|(((((f, t), v), w), x), pk)| GatherBlock { f, t, v, w, x, pk })
            .collect();
        // The pair pass's cut, so each thread gathers the particles whose pairs it just
        // computed.
        let pb = &passes.blocks.pairs;
        let weight = (pb.len() == items.len() + 1).then_some(&pb[..]);
        let mut parts = std::mem::take(&mut passes.work.gather_parts);
        let all_written = ctx.soa_from == 0;
        passes.team.map(
            items,
            weight,
            |b, blk| gather_block(&ctx, b * ROW_BLOCK, blk),
            &mut parts,
        );
        let r = parts
            .iter()
            .copied()
            .fold((0.0, u32::MAX), farthest_first_bad);
        passes.work.gather_parts = parts;
        if kick {
            // A drift leaves the records current (and the arrays too from `soa_from`
            // on: all of them only when that is 0); a kick alone writes the arrays.
            passes.records.after_kick(drift, all_written);
        }
        r
    }
}

/// What every block of the gather pass reads.
pub(super) struct GatherCtx<'a> {
    xs: &'a [u32],
    xp: &'a [u32],
    po: &'a [SlotOut],
    wo: &'a [SlotOut],
    ws: &'a [u32],
    rt: &'a [Sums],
    /// Positions at the last rebuild (the travel bound's reference).
    x_ref: &'a [Vec3],
    ext: &'a [Vec3],
    half_inv: &'a [(f64, f64)],
    clamped: &'a [bool],
    dt: f64,
    travel_lim2: f64,
    kick: bool,
    drift: bool,
    /// First particle slot whose drifted motion is also written to the particle arrays
    /// (the membrane nodes, whose clamped rings the ring carrier reads there); the
    /// particle count for none.
    soa_from: usize,
}

/// One block's particle arrays for the gather pass: forces, torques, velocities, spins,
/// positions and packed records.
pub(super) struct GatherBlock<'a> {
    f: &'a mut [Vec3],
    t: &'a mut [Vec3],
    v: &'a mut [Vec3],
    w: &'a mut [Vec3],
    x: &'a mut [Vec3],
    pk: &'a mut [Packed],
}

/// One block of the gather pass, from particle `i0`: the AVX2 build where the CPU has it
/// (the same numbers, as for [`pair_block`]).
pub(super) fn gather_block(ctx: &GatherCtx, i0: usize, blk: GatherBlock) -> (f64, u32) {
    return_avx2_build!(gather_block_avx2(ctx, i0, blk));
    gather_block_impl(ctx, i0, blk)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn gather_block_avx2(ctx: &GatherCtx, i0: usize, blk: GatherBlock) -> (f64, u32) {
    gather_block_impl(ctx, i0, blk)
}

/// Complete every particle's sums in a fixed order: row total (its own pairs and the
/// reactions of pairs in its block, in pair order), then the reactions of the pairs of
/// other blocks where it is second (ascending pair index), then its wall slots; then the
/// kick, and the drift with the packed records when asked.
#[inline(always)]
pub(super) fn gather_block_impl(ctx: &GatherCtx, i0: usize, blk: GatherBlock) -> (f64, u32) {
    let GatherBlock {
        f: fb,
        t: tb,
        v: vb,
        w: wb,
        x: xb,
        pk,
    } = blk;
    let GatherCtx {
        xs,
        xp,
        po,
        wo,
        ws,
        rt,
        x_ref,
        ext,
        half_inv,
        clamped,
        dt,
        travel_lim2,
        kick,
        drift,
        soa_from,
    } = *ctx;
    let has_ext = !ext.is_empty();
    let mut acc = (0.0, u32::MAX);
    let chunk = fb.iter_mut().zip(tb).zip(vb).zip(wb).zip(xb);
    for (q, ((((f, t), vel), w), x)) in chunk.enumerate() {
        let i = i0 + q;
        // The reactions a particle collects sit in other particles' rows (a sleeve
        // node's, in the rows of grains anywhere in the sample): ask for those of the
        // particle `GATHER_AHEAD` places on, so they are in cache when it comes.
        if let Some(w) = xs.get(i + GATHER_AHEAD..i + GATHER_AHEAD + 2) {
            for &c in &xp[w[0] as usize..w[1] as usize] {
                prefetch(&po[c as usize]);
            }
        }
        let (mut fs, mut ts) = (unpad(&rt[i].f), unpad(&rt[i].t));
        for c in xs[i]..xs[i + 1] {
            let o = &po[xp[c as usize] as usize];
            fs -= o.force;
            ts += o.torque;
        }
        for k in ws[i]..ws[i + 1] {
            let o = &wo[k as usize];
            fs += o.force;
            ts += o.torque;
        }
        if has_ext {
            fs += ext[i];
        }
        if !drift || (has_ext && clamped[i]) {
            // The stored totals are read only between batches (outputs, the next batch's
            // first half-kick) and, for clamped nodes, by the energy ledger; a fused step
            // skips the write.
            *f = fs;
            *t = ts;
        }
        if !kick {
            continue;
        }
        // The records are current here (the pair pass refreshed them, or the last drift
        // wrote them); the arrays may be behind.
        let (mut xi, mut vi, mut wi) = pk[q].motion();
        let (hm, hi) = half_inv[i];
        vi += fs * hm;
        wi += ts * hi;
        if !drift {
            (*x, *vel, *w) = (xi, vi, wi);
            continue;
        }
        vi += fs * hm;
        wi += ts * hi;
        xi += vi * dt;
        // Radius and mass stay as the last refresh wrote them (both are fixed within a
        // batch; growing radii mark the records stale).
        pk[q].set_motion(&xi, &vi, &wi);
        if i >= soa_from {
            (*x, *vel, *w) = (xi, vi, wi);
        }
        let d2 = moved2(x_ref, i, &xi);
        acc = farthest_first_bad(acc, travel_check(i, vi.norm_squared(), travel_lim2, d2));
    }
    acc
}

/// The positions, velocities and spins cut into blocks of `size` particles, as the team's
/// work items.
type MotionChunk<'a> = ((&'a mut [Vec3], &'a mut [Vec3]), &'a mut [Vec3]);

/// Cut `(pos, vel, omega)` into [`MotionChunk`]s of `size` particles (the last shorter).
fn motion_chunks<'a>(
    (pos, vel, omega): (&'a mut [Vec3], &'a mut [Vec3], &'a mut [Vec3]),
    size: usize,
) -> Vec<MotionChunk<'a>> {
    pos.chunks_mut(size)
        .zip(vel.chunks_mut(size))
        .zip(omega.chunks_mut(size))
        .collect()
}

/// Travel guard of one particle from its squared speed `v2`: its squared distance `d2`
/// from its position at the last rebuild, and its index if it is NaN or beyond the limit.
#[inline(always)]
pub(super) fn travel_check(i: usize, v2: f64, lim2: f64, d2: f64) -> (f64, u32) {
    let bad = if v2.is_nan() || v2 > lim2 {
        i as u32
    } else {
        u32::MAX
    };
    (d2, bad)
}

/// Squared distance of particle `i` at `x` from its position at the last rebuild
/// (infinite without a reference: the lists are rebuilt).
#[inline(always)]
fn moved2(x_ref: &[Vec3], i: usize, x: &Vec3) -> f64 {
    match x_ref.get(i) {
        Some(r) => (x - r).norm_squared(),
        None => f64::INFINITY,
    }
}

/// Reduction of travel checks: the largest distance and the lowest offender (deterministic).
pub(super) fn farthest_first_bad(a: (f64, u32), b: (f64, u32)) -> (f64, u32) {
    (a.0.max(b.0), a.1.min(b.1))
}
