//! What the pair loop reads and sums per particle: the packed [`Packed`] records, the
//! padded [`Sums`] and their element-wise helpers, the cache prefetch, and the branch-free
//! touch test of a window of candidate pairs ([`TouchWindow`]).

#[cfg(target_arch = "x86_64")]
use super::simd::columns;
use super::LANES;
use crate::engine::Vec3;

/// One particle's numbers as the pair loop reads them: three 32-byte records, so a
/// partner costs one or two cache lines and four partners are turned into lane columns by
/// a few shuffles ([`contact_group`](super::contact_group)). Written by the fused drift
/// (where, for every particle but membrane nodes, they are the only copy of the motion
/// until the batch of steps ends), else copied from the particle arrays at the start of a
/// pair pass.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(32))]
pub struct Packed {
    /// `[x, y, z, r]` \[m\].
    pub xr: [f64; 4],
    /// `[vx, vy, vz, m]` (m/s, kg).
    pub vm: [f64; 4],
    /// `[ωx, ωy, ωz, 0]` \[rad/s\].
    pub w: [f64; 4],
}

impl Packed {
    /// The record of one particle.
    #[inline(always)]
    pub fn new(x: &Vec3, r: f64, v: &Vec3, m: f64, w: &Vec3) -> Packed {
        Packed {
            xr: [x[0], x[1], x[2], r],
            vm: [v[0], v[1], v[2], m],
            w: [w[0], w[1], w[2], 0.0],
        }
    }

    /// Position, velocity and spin.
    #[inline(always)]
    pub fn motion(&self) -> (Vec3, Vec3, Vec3) {
        let [x, y, z, _] = self.xr;
        let [vx, vy, vz, _] = self.vm;
        let [wx, wy, wz, _] = self.w;
        (
            Vec3::new(x, y, z),
            Vec3::new(vx, vy, vz),
            Vec3::new(wx, wy, wz),
        )
    }

    /// Update position, velocity and spin; radius and mass stay (they are fixed while
    /// the records are kept fresh: growing radii mark them stale).
    #[inline(always)]
    pub fn set_motion(&mut self, x: &Vec3, v: &Vec3, w: &Vec3) {
        self.xr[..3].copy_from_slice(x.as_slice());
        self.vm[..3].copy_from_slice(v.as_slice());
        self.w[..3].copy_from_slice(w.as_slice());
    }
}

/// Force and torque sums of one particle, each padded to four numbers (the fourth stays 0),
/// so one contact adds to them with whole-vector operations.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(32))]
pub struct Sums {
    /// Force `[fx, fy, fz, 0]` \[N\].
    pub f: [f64; 4],
    /// Torque `[tx, ty, tz, 0]` [N·m].
    pub t: [f64; 4],
}

/// `a += b`, element by element.
#[inline(always)]
pub fn add4(a: &mut [f64; 4], b: &[f64; 4]) {
    for l in 0..4 {
        a[l] += b[l];
    }
}

/// `a -= b`, element by element.
#[inline(always)]
pub fn sub4(a: &mut [f64; 4], b: &[f64; 4]) {
    for l in 0..4 {
        a[l] -= b[l];
    }
}

/// A 3-vector padded with 0.
#[inline(always)]
pub fn pad3(v: &Vec3) -> [f64; 4] {
    [v[0], v[1], v[2], 0.0]
}

/// The first three numbers as a 3-vector.
#[inline(always)]
pub fn unpad(a: &[f64; 4]) -> Vec3 {
    Vec3::new(a[0], a[1], a[2])
}

/// Candidates ahead whose partner's record the touch test asks the cache for.
const PREFETCH: usize = 16;

/// Ask the cache for the lines of a record (a hint only: no effect on results).
#[inline(always)]
pub fn prefetch<T>(r: &T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch reads nothing and cannot fault; the address is a valid reference.
    unsafe {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let p: *const i8 = (r as *const T).cast();
        _mm_prefetch::<_MM_HINT_T0>(p);
        // The record's last byte: its second cache line when it spans two.
        _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(std::mem::size_of::<T>() - 1));
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = r;
}

/// For each 4-bit mask, the lanes whose bit is set, in ascending order (padded with 0).
const COMPACT: [[u32; LANES]; 16] = {
    let mut t = [[0u32; LANES]; 16];
    let mut m = 0;
    while m < 16 {
        let (mut l, mut c) = (0, 0);
        while l < LANES {
            if m >> l & 1 == 1 {
                t[m][c] = l as u32;
                c += 1;
            }
            l += 1;
        }
        m += 1;
    }
    t
};

/// For each 4-bit mask, the number of bits set: one load, where `count_ones` in the AVX2
/// build (which does not enable `popcnt`) becomes a dozen bit operations.
const COMPACT_COUNT: [u8; 16] = {
    let mut t = [0u8; 16];
    let mut m = 0;
    while m < 16 {
        t[m] = (m as u32).count_ones() as u8;
        m += 1;
    }
    t
};

/// The touch test of a run of candidate pairs: pair `k` joins `first[k]` and `partner[k]`,
/// and its slot (state) is `k − base`.
pub struct TouchWindow<'a> {
    /// Packed records of all particles.
    pub pk: &'a [Packed],
    /// First member of each pair.
    pub first: &'a [u32],
    /// Second member of each pair.
    pub partner: &'a [u32],
    /// The block's slot states (0: apart at the last evaluation).
    pub state: &'a [u8],
    /// Index of the block's first pair.
    pub base: usize,
}

impl TouchWindow<'_> {
    /// Test pairs `ks` for touch (`|x_i − x_j|² < (r_i + r_j)²`, with the lane kernel's
    /// own `|d|²`): append the touching ones to `touch` from `n`, and list in `opened` the
    /// slots of pairs now apart whose state still says touching. Returns the new `n` and
    /// the number listed in `opened`. No branch depends on a test's outcome: every index is
    /// written and the counts advance by 0 or 1, so the partners' loads overlap. With
    /// `simd` (AVX2, from [`super::has_avx2`]) four pairs at a time; the same outcome either way.
    #[inline(always)]
    pub fn test(
        &self,
        ks: std::ops::Range<usize>,
        simd: bool,
        touch: &mut [u32],
        mut n: usize,
        opened: &mut [u32],
    ) -> (usize, usize) {
        let mut n_open = 0;
        let mut k = ks.start;
        #[cfg(target_arch = "x86_64")]
        {
            if simd {
                while k + LANES <= ks.end {
                    // SAFETY: `simd` is true only when the CPU has AVX2 (`has_avx2`).
                    let (apart, live) = unsafe { self.apart4_avx2(k) };
                    let q = k - self.base;
                    // Four indices are written whatever the outcome, the kept ones first (a
                    // table per mask), and the count moves by the number kept. The highest
                    // entry written is at most the one the element loop writes for the
                    // group's last pair, so the buffers need no more room.
                    let keep = |buf: &mut [u32], at: usize, from: usize, mask: u32| {
                        let lanes = &COMPACT[mask as usize];
                        let from = from as u32;
                        buf[at..at + LANES].copy_from_slice(&lanes.map(|l| from + l));
                        at + COMPACT_COUNT[mask as usize] as usize
                    };
                    n = keep(touch, n, k, !apart & 0xf);
                    n_open = keep(opened, n_open, q, apart & live);
                    k += LANES;
                }
            }
        }
        let _ = simd;
        for k in k..ks.end {
            let (a, b) = (
                &self.pk[self.first[k] as usize].xr,
                &self.pk[self.partner[k] as usize].xr,
            );
            let q = k - self.base;
            let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
            let sum = a[3] + b[3];
            let apart = d[0] * d[0] + d[1] * d[1] + d[2] * d[2] >= sum * sum;
            touch[n] = k as u32;
            n += !apart as usize;
            opened[n_open] = q as u32;
            n_open += (apart as usize) & (self.state[q] != 0) as usize;
        }
        (n, n_open)
    }

    /// Bit `l` set in the first: pair `k + l` is apart; in the second: its slot's state says
    /// touching (AVX2).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn apart4_avx2(&self, k: usize) -> (u32, u32) {
        use std::arch::x86_64::*;
        if let Some(&j) = self.partner.get(k + PREFETCH) {
            prefetch(&self.pk[j as usize]);
        }
        let (fi, pj) = (&self.first[k..k + LANES], &self.partner[k..k + LANES]);
        let xi = columns(std::array::from_fn(|l| &self.pk[fi[l] as usize].xr));
        let xj = columns(std::array::from_fn(|l| &self.pk[pj[l] as usize].xr));
        let dx = _mm256_sub_pd(xi[0], xj[0]);
        let dy = _mm256_sub_pd(xi[1], xj[1]);
        let dz = _mm256_sub_pd(xi[2], xj[2]);
        let dist2 = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
            _mm256_mul_pd(dz, dz),
        );
        let sum = _mm256_add_pd(xi[3], xj[3]);
        // `>=`, ordered: a NaN distance counts as touching, as in the scalar test.
        let apart = _mm256_cmp_pd::<_CMP_GE_OQ>(dist2, _mm256_mul_pd(sum, sum));
        // The four slot states as bytes: bit `l` of `live` is set where state `l` ≠ 0.
        let q = k - self.base;
        let st = &self.state[q..q + LANES];
        let st = _mm_cvtsi32_si128(i32::from_le_bytes([st[0], st[1], st[2], st[3]]));
        let zero = _mm_movemask_epi8(_mm_cmpeq_epi8(st, _mm_setzero_si128())) as u32;
        (_mm256_movemask_pd(apart) as u32, !zero & 0xf)
    }
}
