//! Steps 4 and 5: the pair pass, by fixed blocks of rows, each block followed by the
//! wall entries of its particles; the hot pair loop and the sphere–wall slots.

use super::guards::Breach;
use super::state::{SlotOut, SlotState};
use super::Simulation;
use crate::engine::contact::hertz_mindlin::{evaluate, stiffness_work, Kinematics, PairConstants};
use crate::engine::contact::lanes::{
    add4, contact_group, pad3, sub4, unpad, GroupConsts, GroupRefs, Packed, Sums, TouchWindow,
    LANES,
};
use crate::engine::contact::{ContactOptions, WallGeometry};
use crate::engine::particles::Particles;
use crate::engine::walls::Wall;
use crate::engine::Vec3;

/// Candidate pairs the pair loop tests for touch before collecting the touching ones.
const WINDOW: usize = 256;

impl Simulation {
    /// Steps 4 and 5: pair and sphere–wall forces.
    pub(super) fn compute_pairs(&mut self) {
        let breach = if self.settings.opts.rolling {
            self.pair_pass::<true>()
        } else {
            self.pair_pass::<false>()
        };
        self.guards.overlap_breach = breach;
    }

    /// Pair forces by blocks of rows, each block followed by the wall entries of its
    /// particles; returns the breach of the overlap bound, if any ([`Breach::keep_worse`]:
    /// the lowest breaching particle's worst contact).
    pub(super) fn pair_pass<const ROLLING: bool>(&mut self) -> Option<Breach> {
        // The records are fresh after a fused drift; anything else that moved particles
        // since (a first half-kick, carried rings, growing radii) left them stale.
        if !self.passes.records.is_fresh() {
            self.refresh_packed();
        }
        let (contacts, passes) = (&mut self.contacts, &mut self.passes);
        let p = &self.particles;
        let n = p.len();
        let dt = self.settings.dt;
        let opts = self.settings.opts;
        let consts = &contacts.tables.pair;
        let n_mat = contacts.tables.n_mat;
        let g = self.settings.gravity;
        let vl = &mut contacts.lists.verlet;
        let first = &contacts.pairs.first;
        let partner = &vl.partner;
        let blocks = &passes.blocks.rows;
        let pair_bounds = &passes.blocks.pairs;
        passes.work.row_total.resize(n, Sums::default());
        let pair_slots = split_slots(
            ROLLING,
            (&mut contacts.pairs.out, &mut contacts.pairs.state),
            (&mut vl.hist_t, &mut vl.hist_r),
            pair_bounds,
        );
        let totals = split_blocks(&mut passes.work.row_total, blocks);
        // Wall entries are sorted by particle: split at the same particle blocks.
        let wl = &mut contacts.lists.wall_list;
        let wb = &passes.blocks.walls;
        let wall_slots = split_slots(
            ROLLING,
            (&mut contacts.walls.out, &mut contacts.walls.state),
            (&mut wl.hist_t, &mut wl.hist_r),
            wb,
        );
        assert_eq!(
            wall_slots.len(),
            pair_slots.len(),
            "wall entries split at the row blocks"
        );
        let wctx = WallCtx {
            p,
            pk: &passes.records.packed,
            walls: &self.model.walls,
            owner: &wl.particle,
            which: &wl.wall,
            consts: &contacts.tables.wall,
            n_mat,
            opts,
            dt,
        };
        let ctx = PairCtx {
            p,
            pk: &passes.records.packed,
            first,
            partner,
            consts,
            n_mat,
            opts,
            dt,
            gravity: g,
            record: self.status.record_slots,
            energy: !self.model.membranes.is_empty(),
        };
        let items: Vec<_> = pair_slots
            .into_iter()
            .zip(totals)
            .zip(wall_slots.into_iter().zip(wb.iter()))
            .map(|((slots, total), (w, &k0))| {
                (PairBlock { slots, total }, WallBlock { slots: w, k0 })
            })
            .collect();
        // Each thread's own blocks are cut by pair counts (the cost), the same cut for the
        // wall and gather passes.
        passes.team.map(
            items,
            Some(pair_bounds),
            |b, (pairs, w)| {
                let rows = blocks[b]..blocks[b + 1];
                let mut diss = ContactEnergy::default();
                let mut breach =
                    pair_block::<ROLLING>(&ctx, rows, pair_bounds[b], pairs, &mut diss);
                let (wall_breach, wall_energy) = wall_block::<ROLLING>(&wctx, w);
                if let Some(wb) = wall_breach {
                    Breach::keep_worse(&mut breach, wb);
                }
                BlockOut {
                    breach,
                    pairs: diss,
                    walls: wall_energy,
                }
            },
            &mut passes.work.block_energy,
        );
        // Block sums in block order, the pairs' then the walls': the same totals on any
        // number of threads.
        let mut breach = None;
        for b in &passes.work.block_energy {
            if let Some(bb) = b.breach {
                Breach::keep_worse(&mut breach, bb);
            }
            passes.work.step_energy.damping += b.pairs.damping;
            passes.work.step_energy.friction += b.pairs.friction;
            passes.work.step_energy.stiffness += b.pairs.stiffness;
        }
        for b in &passes.work.block_energy {
            passes.work.step_energy.platen += b.walls.work;
            passes.work.step_energy.damping += b.walls.damping;
            passes.work.step_energy.friction += b.walls.friction;
            passes.work.step_energy.stiffness += b.walls.stiffness;
        }
        breach
    }
}

/// Split `s` at the ascending `bounds` (first 0, last `s.len()`) into disjoint slices.
pub(super) fn split_blocks<'a, T>(mut s: &'a mut [T], bounds: &[usize]) -> Vec<&'a mut [T]> {
    let mut out = Vec::with_capacity(bounds.len().saturating_sub(1));
    for w in bounds.windows(2) {
        let (a, b) = std::mem::take(&mut s).split_at_mut(w[1] - w[0]);
        out.push(a);
        s = b;
    }
    out
}

/// [`split_blocks`], or one empty slice per block when `on` is false (an unused history).
pub(super) fn split_blocks_if<'a, T>(
    on: bool,
    s: &'a mut [T],
    bounds: &[usize],
) -> Vec<&'a mut [T]> {
    if on {
        split_blocks(s, bounds)
    } else {
        (1..bounds.len()).map(|_| <&mut [T]>::default()).collect()
    }
}

/// Read-only inputs of the pair loop.
pub(super) struct PairCtx<'a> {
    p: &'a Particles,
    pk: &'a [Packed],
    first: &'a [u32],
    partner: &'a [u32],
    consts: &'a [PairConstants],
    n_mat: usize,
    opts: ContactOptions,
    dt: f64,
    gravity: Vec3,
    /// Write every touching pair's force to its slot (for outputs), not only cross-block ones.
    record: bool,
    /// Sum the energy the contacts dissipate (the ledger).
    energy: bool,
}

/// One block's contact slots (pairs or wall entries), from the block's first: results,
/// states, tangential and rolling histories (the last empty without rolling resistance).
pub(super) struct SlotBlock<'a> {
    out: &'a mut [SlotOut],
    state: &'a mut [SlotState],
    ht: &'a mut [Vec3],
    hr: &'a mut [Vec3],
}

/// Split slot arrays at the ascending `bounds` into [`SlotBlock`]s (the rolling history
/// only `with_rolling`).
pub(super) fn split_slots<'a>(
    with_rolling: bool,
    (out, state): (&'a mut [SlotOut], &'a mut [SlotState]),
    (ht, hr): (&'a mut [Vec3], &'a mut [Vec3]),
    bounds: &[usize],
) -> Vec<SlotBlock<'a>> {
    split_blocks(out, bounds)
        .into_iter()
        .zip(split_blocks(state, bounds))
        .zip(split_blocks(ht, bounds))
        .zip(split_blocks_if(with_rolling, hr, bounds))
        .map(|(((out, state), ht), hr)| SlotBlock { out, state, ht, hr })
        .collect()
}

/// What the pair pass writes for one block: its pairs' slots and its rows' sums.
pub(super) struct PairBlock<'a> {
    slots: SlotBlock<'a>,
    total: &'a mut [Sums],
}

/// The hot loop: every pair of the rows `rows`, whose first pair has index `base`.
/// Writes each pair's slot, state and history, and each row's total; returns the breach
/// of the overlap bound, if any ([`Breach::keep_worse`]). Runs the AVX2 build of
/// [`pair_block_impl`] where the CPU has it: the same operations in the same order (AVX2
/// brings no fused multiply–add), so the same numbers, with the lane columns moved by
/// shuffles and the padded sums added four at a time.
#[inline(never)]
pub(super) fn pair_block<const ROLLING: bool>(
    ctx: &PairCtx,
    rows: std::ops::Range<usize>,
    base: usize,
    blk: PairBlock,
    diss: &mut ContactEnergy,
) -> Option<Breach> {
    return_avx2_build!(pair_block_avx2::<ROLLING>(ctx, rows, base, blk, diss));
    pair_block_impl::<ROLLING>(ctx, rows, base, blk, diss, false)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn pair_block_avx2<const ROLLING: bool>(
    ctx: &PairCtx,
    rows: std::ops::Range<usize>,
    base: usize,
    blk: PairBlock,
    diss: &mut ContactEnergy,
) -> Option<Breach> {
    pair_block_impl::<ROLLING>(ctx, rows, base, blk, diss, true)
}

/// [`pair_block`]'s body; `simd` says the caller runs with AVX2.
#[inline(always)]
pub(super) fn pair_block_impl<const ROLLING: bool>(
    ctx: &PairCtx,
    rows: std::ops::Range<usize>,
    base: usize,
    blk: PairBlock,
    diss: &mut ContactEnergy,
    simd: bool,
) -> Option<Breach> {
    let PairBlock {
        slots: SlotBlock { out, state, ht, hr },
        total,
    } = blk;
    let PairCtx {
        p,
        pk,
        first,
        partner,
        consts,
        n_mat,
        opts,
        dt,
        gravity: g,
        record,
        energy,
    } = *ctx;
    let mut breach = None;
    // `total` holds each row's sums: gravity first, then every pair of the block in pair
    // order, as first member (the pair's force) or as second (its reaction). Reactions on
    // particles of later blocks go to the pair slots and are added by the gather.
    let (r0, r1) = (rows.start, rows.end);
    let (mass, material) = (&p.mass[..], &p.material[..]);
    for (t, i) in total.iter_mut().zip(rows.clone()) {
        *t = Sums {
            f: pad3(&(g * mass[i])),
            t: [0.0; 4],
        };
    }
    // One material: the constants are the same for every contact, set once.
    let uniform = n_mat == 1;
    let mut kc = if uniform {
        GroupConsts::uniform(&consts[0])
    } else {
        GroupConsts::default()
    };
    // Two phases per window of candidates. First the touch test alone, with no branch on
    // its outcome: the touching candidates' indices are compacted (each index is written,
    // the count advances by 0 or 1), so the loads of partners overlap instead of waiting
    // behind a mispredicted branch. Then the touching ones are evaluated LANES at a time by
    // the lane kernel (contact/lanes/), which gives the scalar law's results bit for bit,
    // straight from the packed records (`Packed`: a partner is one or two cache lines, and
    // four of them become lane columns by shuffles) to rows, which are added here in
    // contact order. A partial last group repeats its last contact; the repeats are
    // computed and dropped.
    let mut touch = [0u32; WINDOW + LANES];
    let mut opened = [0u32; WINDOW];
    let mut n = 0;
    let mut n_open;
    let kend = base + out.len();
    let mut k0 = base;
    loop {
        let k1 = (k0 + WINDOW).min(kend);
        let w = TouchWindow {
            pk,
            first,
            partner,
            state,
            base,
        };
        (n, n_open) = w.test(k0..k1, simd, &mut touch, n, &mut opened);
        for &q in &opened[..n_open] {
            let q = q as usize;
            out[q] = SlotOut::default();
            state[q] = 0;
            ht[q] = Vec3::zeros();
            if ROLLING {
                hr[q] = Vec3::zeros();
            }
        }
        let last = k1 == kend;
        let real = n;
        if last {
            while n % LANES != 0 {
                touch[n] = touch[n - 1];
                n += 1;
            }
        }
        let full = n / LANES * LANES;
        for g in (0..full).step_by(LANES) {
            let ks: [usize; LANES] = std::array::from_fn(|l| touch[g + l] as usize);
            let ij = ks.map(|k| (first[k] as usize, partner[k] as usize));
            let qs = ks.map(|k| k - base);
            if !uniform {
                for (l, &(i, j)) in ij.iter().enumerate() {
                    let ci = material[i].0 as usize * n_mat;
                    kc.set(l, &consts[ci + material[j].0 as usize]);
                }
            }
            let refs = GroupRefs {
                pi: ij.map(|(i, _)| &pk[i]),
                pj: ij.map(|(_, j)| &pk[j]),
                ht: qs.map(|q| &ht[q]),
                hr: qs.map(|q| if ROLLING { &hr[q] } else { &ht[q] }),
            };
            let res = contact_group::<ROLLING>(simd, &refs, &kc, dt, &opts, energy);
            let rows = &res.rows;
            let count = LANES.min(real - g.min(real));
            for l in 0..count {
                let ((i, j), q) = (ij[l], qs[l]);
                let force = &rows[0][l];
                let acc = &mut total[i - r0];
                add4(&mut acc.f, force);
                sub4(&mut acc.t, &rows[1][l]);
                if ROLLING {
                    add4(&mut acc.t, &rows[4][l]);
                    hr[q] = unpad(&rows[4][l]);
                }
                if j < r1 {
                    let acc = &mut total[j - r0];
                    sub4(&mut acc.f, force);
                    add4(&mut acc.t, &rows[2][l]);
                    if record {
                        out[q].force = unpad(force);
                    }
                } else {
                    out[q] = SlotOut {
                        force: unpad(force),
                        torque: unpad(&rows[2][l]),
                    };
                }
                ht[q] = unpad(&rows[3][l]);
                state[q] = 1 + ((res.sliding >> l) & 1) as u8;
            }
            // The losses and the overlap bound per group (each loss still summed in
            // contact order).
            if energy {
                for l in 0..count {
                    diss.damping += res.d_damp[l];
                    diss.friction += res.d_fric[l];
                    diss.stiffness += res.d_stiff[l];
                }
            }
            // A breach (rare) is measured here, on the records the kernel just read.
            if res.breach & ((1 << count) - 1) != 0 {
                for (l, &(i, j)) in ij.iter().enumerate().take(count) {
                    if (res.breach >> l) & 1 != 0 {
                        let c = &consts[material[i].0 as usize * n_mat + material[j].0 as usize];
                        let b = Breach::pair(i, j, &pk[i], &pk[j], c.overlap_ratio);
                        Breach::keep_worse(&mut breach, b);
                    }
                }
            }
        }
        touch.copy_within(full..n, 0);
        n -= full;
        if last {
            break;
        }
        k0 = k1;
    }
    breach
}

/// What one block of the pair pass returns.
#[derive(Clone, Copy, Debug)]
pub(super) struct BlockOut {
    /// The block's breach of the overlap bound (with a partner or a wall), if any.
    breach: Option<Breach>,
    /// Damping and friction losses of the block's pairs.
    pairs: ContactEnergy,
    /// Work of the walls, damping and friction losses of the block's wall contacts.
    walls: ContactEnergy,
}

/// Energy flows of contacts over one step \[J\]: summed per block, then in block order.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct ContactEnergy {
    /// Work of the walls on the particles (wall force times the wall's velocity and `Δt`);
    /// 0 for pairs.
    pub(super) work: f64,
    /// Lost in the dashpots.
    pub(super) damping: f64,
    /// Lost in Coulomb slip and at the rolling cap.
    pub(super) friction: f64,
    /// The springs' stiffness work (`hertz_mindlin::stiffness_work`).
    pub(super) stiffness: f64,
}

/// What the sphere–wall contacts of every block read.
pub(super) struct WallCtx<'a> {
    p: &'a Particles,
    pk: &'a [Packed],
    walls: &'a [Wall],
    owner: &'a [u32],
    which: &'a [u16],
    consts: &'a [PairConstants],
    n_mat: usize,
    opts: ContactOptions,
    dt: f64,
}

/// The wall entries of one block, from entry `k0`.
pub(super) struct WallBlock<'a> {
    slots: SlotBlock<'a>,
    k0: usize,
}

/// The sphere–wall contacts of one block (the AVX2 build where the CPU has it, as for
/// [`pair_block`]): returns the block's breach of the overlap bound, if any, and its wall
/// work, damping and friction losses, summed in entry order.
pub(super) fn wall_block<const ROLLING: bool>(
    c: &WallCtx,
    blk: WallBlock,
) -> (Option<Breach>, ContactEnergy) {
    return_avx2_build!(wall_block_avx2::<ROLLING>(c, blk));
    wall_block_impl::<ROLLING>(c, blk)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn wall_block_avx2<const ROLLING: bool>(
    c: &WallCtx,
    blk: WallBlock,
) -> (Option<Breach>, ContactEnergy) {
    wall_block_impl::<ROLLING>(c, blk)
}

#[inline(always)]
pub(super) fn wall_block_impl<const ROLLING: bool>(
    c: &WallCtx,
    blk: WallBlock,
) -> (Option<Breach>, ContactEnergy) {
    let WallBlock {
        slots: SlotBlock { out, state, ht, hr },
        k0,
    } = blk;
    let mut breach = None;
    let mut sum = ContactEnergy::default();
    let mut no_roll = Vec3::zeros();
    for q in 0..out.len() {
        let hrq = if ROLLING { &mut hr[q] } else { &mut no_roll };
        let (b, e) = wall_slot::<ROLLING>(c, k0 + q, &mut out[q], &mut state[q], &mut ht[q], hrq);
        if let Some(b) = b {
            Breach::keep_worse(&mut breach, b);
        }
        sum.work += e.work;
        sum.damping += e.damping;
        sum.friction += e.friction;
        sum.stiffness += e.stiffness;
    }
    (breach, sum)
}

/// One sphere–wall entry `k`: writes its slot, state and histories; returns its breach
/// of the overlap bound, if any, and the wall's work, damping and friction losses.
#[inline(always)]
pub(super) fn wall_slot<const ROLLING: bool>(
    c: &WallCtx,
    k: usize,
    out: &mut SlotOut,
    state: &mut SlotState,
    ht: &mut Vec3,
    hr: &mut Vec3,
) -> (Option<Breach>, ContactEnergy) {
    let i = c.owner[k] as usize;
    let w = c.which[k] as usize;
    let wall = &c.walls[w];
    let r = c.p.radius[i];
    // The pair pass keeps the records current (the particle arrays may be behind).
    let (x, v, spin) = c.pk[i].motion();
    let touch = match wall.touch(&x) {
        Some(t) if t.dist < r && wall.active => t,
        _ => {
            *out = SlotOut::default();
            *state = 0;
            *ht = Vec3::zeros();
            *hr = Vec3::zeros();
            return (None, ContactEnergy::default());
        }
    };
    let n = touch.n;
    let overlap = r - touch.dist;
    let (r_star, lever) = match c.opts.wall_geometry {
        // A rigid (or harder) flat wall keeps its surface: the contact point is on it.
        WallGeometry::Flat => (r, touch.dist),
        WallGeometry::Liggghts => (r, r - 0.5 * overlap),
        WallGeometry::Yade => (0.5 * r, touch.dist),
    };
    // The wall's velocity where the sphere touches it (its anchor's, unless it turns).
    let v_wall = wall.velocity_at(&(x - n * touch.dist));
    let v_rel = v - v_wall - (spin * lever).cross(&n);
    let vn = v_rel.dot(&n);
    let kin = Kinematics {
        n,
        overlap,
        r_star,
        m_star: c.p.mass[i],
        vn,
        vt: v_rel - n * vn,
        w_rel: match c.opts.wall_geometry {
            // LIGGGHTS rolls a sphere on a wall at its spin times the contact radius over
            // the centre's distance to the wall.
            WallGeometry::Liggghts => spin * lever * (1.0 / touch.dist),
            _ => spin,
        },
    };
    let pc = &c.consts[w * c.n_mat + c.p.material[i].0 as usize];
    // The step before's overlap: the sphere and the wall where the drift found them.
    let before = r - (touch.dist - (v - v_wall).dot(&n) * c.dt);
    let stiffness = stiffness_work(
        pc,
        r_star,
        overlap,
        before,
        &c.opts,
        ht,
        if ROLLING { Some(&*hr) } else { None },
    );
    let res = evaluate::<ROLLING>(pc, &kin, c.dt, &c.opts, ht, hr);
    *out = SlotOut {
        force: res.force,
        torque: -n.cross(&res.tangential) * lever + res.torque_roll,
    };
    *state = 1 + res.sliding as u8;
    let energy = ContactEnergy {
        work: res.force.dot(&v_wall) * c.dt,
        damping: res.dissipated[0],
        friction: res.dissipated[1],
        stiffness,
    };
    let breach = if overlap > pc.overlap_ratio * r {
        Some(Breach::wall(i, w, x, overlap, r, pc.overlap_ratio))
    } else {
        None
    };
    (breach, energy)
}
