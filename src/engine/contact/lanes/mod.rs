//! The Hertz–Mindlin law of [`super::hertz_mindlin`] evaluated for [`LANES`] contacts at
//! once, for the pair loop.
//!
//! Why it exists: the scalar law costs about 280 instructions per contact, with four
//! square roots, three divisions and a few data-dependent branches, and it was the whole
//! of the pair loop's time on the settled 8,000-sphere bed (benches/README.md). Here every
//! quantity holds [`LANES`] numbers, one per contact, and branches become selects. A group
//! goes from the particles' records to the rows the pair loop adds up in one function,
//! [`contact_group`]: the lane columns are made by shuffles, evaluated and turned back into
//! rows without a round trip through memory.
//!
//! The operations are the scalar parts' operations in the same order (no fused
//! multiply–add, no reassociation), so each lane's result is bitwise equal to
//! [`super::hertz_mindlin::evaluate`] on the same contact, on either build (AVX2 where the
//! CPU has it, chosen once at run time; portable arrays otherwise); the test at the bottom
//! checks it on random contacts in every option combination. The scalar parts stay the
//! documented reference and serve the walls.

// Lane loops are written as plain index loops over `0..LANES`.
#![allow(clippy::needless_range_loop)]

mod records;
mod simd;

pub use records::{add4, pad3, prefetch, sub4, unpad, Packed, Sums, TouchWindow};
pub use simd::has_avx2;

use super::hertz_mindlin::PairConstants;
use super::{ContactOptions, RollingHistory, RollingStiffness, TangentialHistory};
use crate::engine::Vec3;
#[cfg(target_arch = "x86_64")]
pub(crate) use simd::Ly;
use simd::{select, V3};
pub(crate) use simd::{Lane, Lx};

/// Contacts evaluated together.
pub const LANES: usize = 4;

/// The overlap `r_i + r_j − |x_i − x_j|` \[m\] of one pair from its two records, bit for
/// bit as [`contact_group`] computes it (the same operations in the same order), so a
/// breach it flags can be measured again on the same records (the guard's message).
#[inline]
pub fn pair_overlap(pi: &Packed, pj: &Packed) -> f64 {
    let (a, b) = (&pi.xr, &pj.xr);
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let dist2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    (a[3] + b[3]) - dist2.sqrt()
}

/// The pair constants of a group's contacts, one lane per contact: `E*`, `G*`, `μ`,
/// damping factor, `√(S_t/S_n)`, `μ_r`, overlap bound ratio.
#[derive(Clone, Copy, Debug, Default)]
pub struct GroupConsts {
    k: [[f64; LANES]; 7],
}

impl GroupConsts {
    /// Store the constants of contact `l`.
    #[inline(always)]
    pub fn set(&mut self, l: usize, c: &PairConstants) {
        let k = &mut self.k;
        k[0][l] = c.e_star;
        k[1][l] = c.g_star;
        k[2][l] = c.friction;
        k[3][l] = c.damp;
        k[4][l] = c.st_over_sn_sqrt;
        k[5][l] = c.rolling_friction;
        k[6][l] = c.overlap_ratio;
    }

    /// The same constants in every lane.
    pub fn uniform(c: &PairConstants) -> GroupConsts {
        let mut g = GroupConsts::default();
        for l in 0..LANES {
            g.set(l, c);
        }
        g
    }
}

/// The results of one group of [`LANES`] contacts, one padded row per contact (the
/// transpose of the lane columns): `rows[q][l]` is quantity `q` of contact `l`, with `q`
/// = force on `i` \[N\], `(n × F_t) l_i` (subtracted from the torque on `i`) [N·m],
/// torque on `j` (tangential, minus the rolling torque when on) [N·m], the new tangential
/// history, the new rolling history (the rolling torque on `i`; zero without rolling).
pub type GroupRows = [[[f64; 4]; LANES]; 5];

/// What [`contact_group`] gives for its [`LANES`] contacts.
#[derive(Clone, Copy, Debug)]
pub struct GroupResult {
    /// Forces, torques and new histories, one row per contact ([`GroupRows`]).
    pub rows: GroupRows,
    /// Energy dissipated this step by the dashpots \[J\] (with `energy`; else 0).
    pub d_damp: [f64; LANES],
    /// Energy dissipated this step by friction \[J\] (with `energy`; else 0).
    pub d_fric: [f64; LANES],
    /// The springs' stiffness work this step \[J\] (with `energy`; else 0):
    /// [`super::hertz_mindlin::stiffness_work`], the overlap before from `d − Δt Δv`.
    pub d_stiff: [f64; LANES],
    /// Bit `l`: contact `l` slides.
    pub sliding: u32,
    /// Bit `l`: contact `l`'s overlap exceeds its bound `overlap_ratio · min(r_i, r_j)`.
    pub breach: u32,
}

/// The inputs of one group of contacts `(i, j)`: the two particles' records and the
/// contacts' stored histories (`hr` read only with rolling resistance).
pub struct GroupRefs<'a> {
    /// Records of the first members.
    pub pi: [&'a Packed; LANES],
    /// Records of the second members.
    pub pj: [&'a Packed; LANES],
    /// Tangential histories.
    pub ht: [&'a Vec3; LANES],
    /// Rolling histories.
    pub hr: [&'a Vec3; LANES],
}

/// Evaluate the law for [`LANES`] sphere–sphere contacts in touch: `d = x_i − x_j` and
/// `|d|²` (nalgebra's order) from the records, the relative velocity at the contact point,
/// then [`super::hertz_mindlin::evaluate`]'s operations; with `energy`, also the energies
/// dissipated. `simd` (from [`has_avx2`]) runs the AVX2 build; the results are the same
/// bits on either build.
#[inline(always)]
pub fn contact_group<const ROLLING: bool>(
    simd: bool,
    g: &GroupRefs,
    k: &GroupConsts,
    dt: f64,
    opts: &ContactOptions,
    energy: bool,
) -> GroupResult {
    #[cfg(target_arch = "x86_64")]
    {
        if simd {
            // SAFETY: `simd` is true only when the CPU has AVX2 (`has_avx2`).
            return unsafe { contact_group_avx2::<ROLLING>(g, k, dt, opts, energy) };
        }
    }
    let _ = simd;
    let inp = GroupIn::<Lx>::fill::<ROLLING>(g);
    evaluate_group::<ROLLING, Lx>(&inp, k, dt, opts, energy)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn contact_group_avx2<const ROLLING: bool>(
    g: &GroupRefs,
    k: &GroupConsts,
    dt: f64,
    opts: &ContactOptions,
    energy: bool,
) -> GroupResult {
    let inp = GroupIn::<Ly>::fill::<ROLLING>(g);
    evaluate_group::<ROLLING, Ly>(&inp, k, dt, opts, energy)
}

/// Rotate stored tangential vectors into the tangent planes, keeping their magnitudes
/// ([`super::hertz_mindlin::rotate_into_plane`], branches as selects).
#[inline(always)]
fn rotate_into_plane<L: Lane>(h: V3<L>, n: V3<L>) -> V3<L> {
    let zero = L::splat(0.0);
    let h2 = h.norm2();
    let p = h.sub(n.scale(h.dot(n)));
    let p2 = p.norm2();
    let rotated = p.scale((h2 / p2).sqrt());
    V3::select(h2.eq(zero), h, V3::select(p2.eq(zero), V3::zero(), rotated))
}

/// One group's inputs as lane columns.
struct GroupIn<L> {
    /// `x_i − x_j` \[m\].
    d: V3<L>,
    /// `|x_i − x_j|²` \[m²\].
    dist2: L,
    /// Radii \[m\].
    ri: L,
    rj: L,
    /// Masses \[kg\].
    mi: L,
    mj: L,
    /// `v_i − v_j` [m/s].
    dv: V3<L>,
    /// Angular velocities [rad/s].
    wi: V3<L>,
    wj: V3<L>,
    /// Tangential history (last step's).
    ht: V3<L>,
    /// Rolling history (last step's; zero without rolling).
    hr: V3<L>,
}

impl<L: Lane> GroupIn<L> {
    /// The columns of a group: the numbers of the scalar loop bit for bit.
    #[inline(always)]
    fn fill<const ROLLING: bool>(g: &GroupRefs) -> Self {
        // The first three columns of a record as a vector.
        let v3 = |c: [L; 4]| V3 {
            x: c[0],
            y: c[1],
            z: c[2],
        };
        let xi = L::columns4(g.pi.map(|p| &p.xr));
        let xj = L::columns4(g.pj.map(|p| &p.xr));
        let d = v3(xi).sub(v3(xj));
        let vi = L::columns4(g.pi.map(|p| &p.vm));
        let vj = L::columns4(g.pj.map(|p| &p.vm));
        let wi = L::columns4(g.pi.map(|p| &p.w));
        let wj = L::columns4(g.pj.map(|p| &p.w));
        GroupIn {
            d,
            dist2: d.norm2(),
            ri: xi[3],
            rj: xj[3],
            mi: vi[3],
            mj: vj[3],
            dv: v3(vi).sub(v3(vj)),
            wi: v3(wi),
            wj: v3(wj),
            ht: V3::columns(g.ht),
            hr: if ROLLING {
                V3::columns(g.hr)
            } else {
                V3::zero()
            },
        }
    }
}

/// One group of [`LANES`] contacts: the operations of the scalar pair loop +
/// [`super::hertz_mindlin::evaluate`], in their order.
#[inline(always)]
fn evaluate_group<const ROLLING: bool, L: Lane>(
    inp: &GroupIn<L>,
    k: &GroupConsts,
    dt: f64,
    opts: &ContactOptions,
    energy: bool,
) -> GroupResult {
    let zero = L::splat(0.0);
    let half = L::splat(0.5);
    let dt_l = L::splat(dt);
    let (d, dist2) = (inp.d, inp.dist2);
    let (ri, rj) = (inp.ri, inp.rj);
    let (mi, mj) = (inp.mi, inp.mj);
    let e_star = L::load(&k.k[0]);
    let g_star = L::load(&k.k[1]);
    let friction = L::load(&k.k[2]);
    let damp = L::load(&k.k[3]);
    let st_sn = L::load(&k.k[4]);

    // Geometry and kinematics (pair_block).
    let sum = ri + rj;
    let dist = dist2.sqrt();
    let n = d.scale(L::splat(1.0) / dist);
    let overlap = sum - dist;
    let li = ri - half * overlap;
    let lj = rj - half * overlap;
    let (wi, wj) = (inp.wi, inp.wj);
    let v_rel = inp.dv.sub(wi.scale(li).add(wj.scale(lj)).cross(n));
    let vn = v_rel.dot(n);
    let r_star = ri * rj / sum;
    let m_star = mi * mj / (mi + mj);
    let vt = v_rel.sub(n.scale(vn));

    // contact_size + normal_force.
    let a = (r_star * overlap).sqrt();
    let damp_root = (L::splat(2.0) * e_star * a * m_star).sqrt();
    let kn = L::splat(4.0 / 3.0) * e_star * a;
    let mut fn_ = kn * overlap - damp * damp_root * vn;
    if !opts.tension {
        fn_ = select(fn_.lt(zero), zero, fn_);
    }

    // rotate_into_plane + tangential_force.
    let rotated = rotate_into_plane(inp.ht, n);
    let kt = L::splat(8.0) * g_star * a;
    let (elastic, mut hist) = match opts.tangential_history {
        TangentialHistory::Incremental => {
            let f = rotated.sub(vt.scale(kt * dt_l));
            (f, f)
        }
        TangentialHistory::Displacement => {
            let xi = rotated.add(vt.scale(dt_l));
            (xi.neg().scale(kt), xi)
        }
    };
    let cap = friction * fn_.abs();
    let e2 = elastic.norm2();
    let sliding = e2.gt(cap * cap);
    // Most groups have no sliding lane: the square root and division of the cap are then
    // skipped (every select below would keep the stuck values anyway).
    let any_sliding = L::any(sliding);
    let scale = if any_sliding { cap / e2.sqrt() } else { zero };
    if any_sliding {
        hist = V3::select(sliding, hist.scale(scale), hist);
    }
    let stuck = if opts.tangential_damping {
        let gamma_t = damp * damp_root * st_sn;
        elastic.sub(vt.scale(gamma_t))
    } else {
        elastic
    };
    let (mut d_damp, mut d_fric, mut d_stiff) = (zero, zero, zero);
    if energy {
        // The normal force's non-elastic part against the normal speed; the tangential
        // dashpot while stuck; the Coulomb force over the slip while sliding.
        let damp_n = (kn * overlap - fn_) * vn * dt_l;
        let damp_t = if opts.tangential_damping {
            let gamma_t = damp * damp_root * st_sn;
            select(sliding, zero, gamma_t * vt.norm2() * dt_l)
        } else {
            zero
        };
        d_damp = damp_n + damp_t;
        let slip = if any_sliding {
            select(sliding, cap * (e2.sqrt() - cap) / kt, zero)
        } else {
            zero
        };
        d_fric = slip;
        // stiffness_work: the step before's overlap from the drift that led here.
        let d0 = d.sub(inp.dv.scale(dt_l));
        let ov = sum - d0.norm2().sqrt();
        let before = select(ov.gt(zero), ov, zero);
        let a0 = (r_star * before).sqrt();
        let kt0 = L::splat(8.0) * g_star * a0;
        let one = L::splat(1.0);
        let h2 = inp.ht.norm2();
        let w_t = match opts.tangential_history {
            TangentialHistory::Incremental => {
                select(kt0.gt(zero), half * h2 * (one / kt - one / kt0), zero)
            }
            TangentialHistory::Displacement => half * h2 * (kt - kt0),
        };
        let mut w_r = zero;
        if ROLLING {
            let mu_r = L::load(&k.k[5]);
            let kn0 = L::splat(4.0 / 3.0) * e_star * a0;
            let (kr, kr0) = match opts.rolling_stiffness {
                RollingStiffness::Epsd => (
                    L::splat(2.25) * kn * (mu_r * mu_r) * r_star * r_star,
                    L::splat(2.25) * kn0 * (mu_r * mu_r) * r_star * r_star,
                ),
                RollingStiffness::Epsd2 => (kt * r_star * r_star, kt0 * r_star * r_star),
            };
            let m2 = inp.hr.norm2();
            let w = half * m2 * (one / kr - one / kr0);
            w_r = select(kr.gt(zero), select(kr0.gt(zero), w, zero), zero);
        }
        d_stiff = w_t + w_r;
    }
    let ft = if any_sliding {
        V3::select(sliding, elastic.scale(scale), stuck)
    } else {
        stuck
    };

    let force = n.scale(fn_).add(ft);
    let nxf = n.cross(ft);
    let mut tj = nxf.neg().scale(lj);
    let mut roll_rows = [[0.0; 4]; LANES];

    if ROLLING {
        // rolling_torque.
        let mu_r = L::load(&k.k[5]);
        let w_rel = wi.sub(wj);
        let w_roll = w_rel.sub(n.scale(w_rel.dot(n)));
        let kr = match opts.rolling_stiffness {
            RollingStiffness::Epsd => L::splat(2.25) * kn * (mu_r * mu_r) * r_star * r_star,
            RollingStiffness::Epsd2 => kt * r_star * r_star,
        };
        let old = match opts.rolling_history {
            RollingHistory::Rotated => rotate_into_plane(inp.hr, n),
            RollingHistory::Unrotated => inp.hr,
        };
        let mut mr = old.sub(w_roll.scale(kr * dt_l));
        let cap_r = mu_r * r_star * fn_.abs();
        let m2 = mr.norm2();
        let rolls = m2.gt(cap_r * cap_r);
        if energy {
            // The rolling cap's loss, added after the Coulomb slip's (as the scalar law).
            let lost = cap_r * (m2.sqrt() - cap_r) / kr;
            let work = select(rolls, select(kr.gt(zero), lost, zero), zero);
            d_fric = d_fric + work;
        }
        mr = V3::select(rolls, mr.scale(cap_r / m2.sqrt()), mr);
        tj = tj.sub(mr);
        roll_rows = mr.rows();
    }

    let bound = L::load(&k.k[6]) * ri.min(rj);
    let breach = overlap.gt(bound);
    GroupResult {
        rows: [
            force.rows(),
            nxf.scale(li).rows(),
            tj.rows(),
            hist.rows(),
            roll_rows,
        ],
        d_damp: d_damp.to_array(),
        d_fric: d_fric.to_array(),
        d_stiff: d_stiff.to_array(),
        sliding: L::bits(sliding),
        breach: L::bits(breach),
    }
}

#[cfg(test)]
mod tests {
    use super::super::hertz_mindlin::{evaluate, stiffness_work, Kinematics};
    use super::*;
    use crate::engine::rng::Rng;
    use crate::engine::Vec3;

    fn v3(rng: &mut Rng, s: f64) -> Vec3 {
        Vec3::new(
            s * (2.0 * rng.uniform() - 1.0),
            s * (2.0 * rng.uniform() - 1.0),
            s * (2.0 * rng.uniform() - 1.0),
        )
    }

    /// Every lane equals the scalar law bit for bit, in every option combination, on random
    /// contacts that stick, slide, start fresh (zero history) or carry history.
    #[test]
    fn lanes_equal_the_scalar_law_bitwise() {
        let mut rng = Rng::new(7);
        for &rolling in &[false, true] {
            for &form in &[
                TangentialHistory::Incremental,
                TangentialHistory::Displacement,
            ] {
                for &tension in &[false, true] {
                    for &tdamp in &[false, true] {
                        // The rolling spring's options matter only with rolling on.
                        let rolling_opts: &[(RollingStiffness, RollingHistory)] = if rolling {
                            &[
                                (RollingStiffness::Epsd, RollingHistory::Rotated),
                                (RollingStiffness::Epsd2, RollingHistory::Rotated),
                                (RollingStiffness::Epsd, RollingHistory::Unrotated),
                                (RollingStiffness::Epsd2, RollingHistory::Unrotated),
                            ]
                        } else {
                            &[(RollingStiffness::Epsd, RollingHistory::Rotated)]
                        };
                        for &(rolling_stiffness, rolling_history) in rolling_opts {
                            let opts = ContactOptions {
                                tangential_history: form,
                                tension,
                                tangential_damping: tdamp,
                                rolling,
                                rolling_stiffness,
                                rolling_history,
                                ..Default::default()
                            };
                            check(&mut rng, &opts);
                        }
                    }
                }
            }
        }
    }

    /// The four-pair AVX2 touch test gives exactly what the element-by-element one gives,
    /// and both agree with a direct test of the distances. (On a CPU without AVX2 both
    /// calls take the element path and only the second check bites.)
    #[test]
    fn touch_test_matches_the_element_path_and_the_distances() {
        let mut rng = Rng::new(11);
        let n = 48;
        let pos: Vec<Vec3> = (0..n).map(|_| v3(&mut rng, 4e-3)).collect();
        let pk: Vec<Packed> = pos
            .iter()
            .map(|x| {
                let r = 1.5e-3 * (0.9 + 0.2 * rng.uniform());
                let m = 1e-5 * (1.0 + rng.uniform());
                Packed::new(x, r, &v3(&mut rng, 0.1), m, &v3(&mut rng, 5.0))
            })
            .collect();
        let simd = has_avx2();
        // The touch test: pairs at random distances around touching, some marked touching.
        let np = 203; // not a multiple of LANES: the element tail runs too
        let first: Vec<u32> = (0..np).map(|k| (k % n) as u32).collect();
        let partner: Vec<u32> = (0..np).map(|k| ((5 * k + 1) % n) as u32).collect();
        let state: Vec<u8> = (0..np).map(|k| (k % 3 == 0) as u8).collect();
        let base = 0;
        let w = TouchWindow {
            pk: &pk,
            first: &first,
            partner: &partner,
            state: &state,
            base,
        };
        let (mut t1, mut o1) = (vec![0u32; np + LANES], vec![0u32; np]);
        let (mut t2, mut o2) = (vec![0u32; np + LANES], vec![0u32; np]);
        let got = w.test(0..np, simd, &mut t1, 0, &mut o1);
        let want = w.test(0..np, false, &mut t2, 0, &mut o2);
        assert_eq!(got, want, "counts");
        assert_eq!(t1[..got.0], t2[..want.0], "touching pairs");
        assert_eq!(o1[..got.1], o2[..want.1], "opened slots");
        let (mut touching, mut opened) = (Vec::new(), Vec::new());
        for k in 0..np {
            let (i, j) = (first[k] as usize, partner[k] as usize);
            let sum = pk[i].xr[3] + pk[j].xr[3];
            if (pos[i] - pos[j]).norm_squared() < sum * sum {
                touching.push(k as u32);
            } else if state[k] != 0 {
                opened.push(k as u32);
            }
        }
        assert!(
            !touching.is_empty() && touching.len() < np,
            "a mix of touching and apart"
        );
        assert_eq!(
            t1[..got.0],
            touching[..],
            "touching pairs against the direct test"
        );
        assert_eq!(
            o1[..got.1],
            opened[..],
            "opened slots against the direct test"
        );
    }

    fn check(rng: &mut Rng, opts: &ContactOptions) {
        let dt = 1.1e-6;
        let ratio = 0.001;
        let count = 64;
        let (mut pi, mut pj, mut hts, mut hrs, mut cs) = (vec![], vec![], vec![], vec![], vec![]);
        let mut scalar = Vec::new();
        for _ in 0..count {
            let ri = 1.5e-3 * (0.8 + 0.4 * rng.uniform());
            let rj = 1.5e-3 * (0.8 + 0.4 * rng.uniform());
            let dir = v3(rng, 1.0).normalize();
            let xj = v3(rng, 0.05);
            let xi = xj + dir * ((ri + rj) * (1.0 - 2e-3 * rng.uniform()));
            let (mi, mj) = (1e-5 * (1.0 + rng.uniform()), 1e-5 * (1.0 + rng.uniform()));
            let (vi, vj) = (v3(rng, 0.01), v3(rng, 0.01));
            let (wi, wj) = (v3(rng, 5.0), v3(rng, 5.0));
            let fresh = rng.uniform() < 0.2;
            let ht = if fresh {
                Vec3::zeros()
            } else {
                // Below or above the Coulomb cap (~0.05 N, ~1e-7 m) about equally often.
                let small = rng.uniform() < 0.5;
                let size = match (opts.tangential_history, small) {
                    (TangentialHistory::Incremental, true) => 0.005,
                    (TangentialHistory::Incremental, false) => 1.0,
                    (TangentialHistory::Displacement, true) => 1e-8,
                    (TangentialHistory::Displacement, false) => 1e-6,
                };
                v3(rng, size)
            };
            let hr = if fresh { Vec3::zeros() } else { v3(rng, 1e-4) };
            let mut c = PairConstants::new(
                1.5e9 * (1.0 + rng.uniform()),
                0.6e9 * (1.0 + rng.uniform()),
                0.3 * rng.uniform(),
                0.3 + 0.7 * rng.uniform(),
                0.1 * rng.uniform(),
            );
            c.overlap_ratio = ratio;
            pi.push(Packed::new(&xi, ri, &vi, mi, &wi));
            pj.push(Packed::new(&xj, rj, &vj, mj, &wj));
            hts.push(ht);
            hrs.push(hr);
            cs.push(c);

            // The scalar path, as pair_block did it before the lanes.
            let d = xi - xj;
            let dv = vi - vj;
            let sum = ri + rj;
            let dist = d.norm_squared().sqrt();
            let n = d * (1.0 / dist);
            let overlap = sum - dist;
            let li = ri - 0.5 * overlap;
            let lj = rj - 0.5 * overlap;
            let v_rel = dv - (wi * li + wj * lj).cross(&n);
            let vn = v_rel.dot(&n);
            let kin = Kinematics {
                n,
                overlap,
                r_star: ri * rj / sum,
                m_star: mi * mj / (mi + mj),
                vn,
                vt: v_rel - n * vn,
                w_rel: wi - wj,
            };
            let (mut h, mut r) = (ht, hr);
            let res = if opts.rolling {
                evaluate::<true>(&c, &kin, dt, opts, &mut h, &mut r)
            } else {
                evaluate::<false>(&c, &kin, dt, opts, &mut h, &mut r)
            };
            let nxf = n.cross(&res.tangential);
            let tj = -nxf * lj - res.torque_roll;
            let breach = overlap > ratio * ri.min(rj);
            let again = pair_overlap(pi.last().unwrap(), pj.last().unwrap());
            assert_eq!(again.to_bits(), overlap.to_bits(), "pair_overlap");
            // The stiffness work, the overlap before from the drift that led here.
            let before = sum - (d - dv * dt).norm_squared().sqrt();
            let hr_before = if opts.rolling { Some(&hr) } else { None };
            let stiff = stiffness_work(&c, ri * rj / sum, overlap, before, opts, &ht, hr_before);
            scalar.push((res, h, r, nxf * li, tj, breach, stiff));
        }
        let mut slid = 0;
        let mut builds = vec![false];
        if has_avx2() {
            builds.push(true);
        }
        for simd in builds {
            slid = 0;
            for g in (0..count).step_by(LANES) {
                let mut k = GroupConsts::default();
                for l in 0..LANES {
                    k.set(l, &cs[g + l]);
                }
                let refs = GroupRefs {
                    pi: std::array::from_fn(|l| &pi[g + l]),
                    pj: std::array::from_fn(|l| &pj[g + l]),
                    ht: std::array::from_fn(|l| &hts[g + l]),
                    hr: std::array::from_fn(|l| &hrs[g + l]),
                };
                let got = if opts.rolling {
                    contact_group::<true>(simd, &refs, &k, dt, opts, true)
                } else {
                    contact_group::<false>(simd, &refs, &k, dt, opts, true)
                };
                for l in 0..LANES {
                    let s = g + l;
                    let (res, h, r, lever, tj, breach, stiff) = &scalar[s];
                    let row = |q: usize| got.rows[q][l];
                    let same = |a: [f64; 4], b: Vec3| {
                        a[3] == 0.0 && (0..3).all(|k| a[k].to_bits() == b[k].to_bits())
                    };
                    let what = format!("contact {s}, {opts:?}, AVX2 {simd}");
                    assert!(same(row(0), res.force), "force, {what}");
                    assert!(same(row(1), *lever), "lever, {what}");
                    assert!(same(row(2), *tj), "torque on j, {what}");
                    assert!(same(row(3), *h), "tangential history, {what}");
                    if opts.rolling {
                        assert!(same(row(4), *r), "rolling history, {what}");
                    }
                    assert_eq!((got.sliding >> l) & 1 != 0, res.sliding, "sliding, {what}");
                    assert_eq!((got.breach >> l) & 1 != 0, *breach, "breach, {what}");
                    // The dissipated energies: the same operations in the same order, bitwise.
                    assert_eq!(
                        got.d_damp[l].to_bits(),
                        res.dissipated[0].to_bits(),
                        "damping energy, {what}: {} vs {}",
                        got.d_damp[l],
                        res.dissipated[0]
                    );
                    assert_eq!(
                        got.d_fric[l].to_bits(),
                        res.dissipated[1].to_bits(),
                        "friction energy, {what}"
                    );
                    assert!(res.dissipated[1] >= 0.0, "friction gives energy back {s}");
                    assert_eq!(
                        got.d_stiff[l].to_bits(),
                        stiff.to_bits(),
                        "stiffness work, {what}: {} vs {stiff}",
                        got.d_stiff[l]
                    );
                    assert!(stiff.is_finite(), "stiffness work {stiff}, {what}");
                    slid += res.sliding as usize;
                }
            }
        }
        // The sample exercises both branches of the Coulomb cap.
        assert!(slid > 0 && slid < count, "{slid} of {count} slide");
    }
}
