//! The Hertz–Mindlin law of [`super::hertz_mindlin`] evaluated for [`LANES`] contacts at
//! once, for the pair loop.
//!
//! Why it exists: the scalar law costs about 280 instructions per contact, with four
//! square roots, three divisions and a few data-dependent branches, and it was the whole
//! of the pair loop's time on the settled 8,000-sphere bed (benches/README.md). Here every
//! quantity is an array of [`LANES`] numbers and every operation a loop over the lanes, so
//! the compiler emits packed SIMD instructions (AVX2 when the CPU has it, chosen once at
//! run time; SSE2 otherwise); branches become selects.
//!
//! The operations are the scalar parts' operations in the same order (no fused
//! multiply–add, no reassociation), so each lane's result is bitwise equal to
//! [`super::hertz_mindlin::evaluate`] on the same contact; the test at the bottom checks it on
//! random contacts in every option combination. The scalar parts stay the documented
//! reference and serve the walls.

// Lane loops are written as plain index loops over `0..LANES`, the form LLVM vectorizes.
#![allow(clippy::needless_range_loop)]

use super::hertz_mindlin::PairConstants;
use super::{ContactOptions, TangentialHistory};
use crate::Vec3;

/// Contacts evaluated together.
pub const LANES: usize = 4;
/// Contacts a [`ChunkBuf`] holds (a multiple of [`LANES`]).
pub const CHUNK: usize = 64;

/// `LANES` numbers.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(align(32))]
struct Lx([f64; LANES]);

/// `LANES` booleans.
type Mx = [bool; LANES];

macro_rules! lane_op {
    ($trait:ident, $f:ident, $op:tt) => {
        impl std::ops::$trait for Lx {
            type Output = Lx;
            #[inline(always)]
            fn $f(self, o: Lx) -> Lx {
                let mut r = [0.0; LANES];
                for l in 0..LANES {
                    r[l] = self.0[l] $op o.0[l];
                }
                Lx(r)
            }
        }
    };
}
lane_op!(Add, add, +);
lane_op!(Sub, sub, -);
lane_op!(Mul, mul, *);
lane_op!(Div, div, /);

impl std::ops::Neg for Lx {
    type Output = Lx;
    #[inline(always)]
    fn neg(self) -> Lx {
        Lx(self.0.map(|x| -x))
    }
}

impl Lx {
    #[inline(always)]
    fn splat(x: f64) -> Lx {
        Lx([x; LANES])
    }
    #[inline(always)]
    fn load(a: &[f64; CHUNK], g: usize) -> Lx {
        let mut r = [0.0; LANES];
        r.copy_from_slice(&a[g..g + LANES]);
        Lx(r)
    }
    #[inline(always)]
    fn store(self, a: &mut [f64; CHUNK], g: usize) {
        a[g..g + LANES].copy_from_slice(&self.0);
    }
    #[inline(always)]
    fn sqrt(self) -> Lx {
        Lx(self.0.map(f64::sqrt))
    }
    #[inline(always)]
    fn abs(self) -> Lx {
        Lx(self.0.map(f64::abs))
    }
    #[inline(always)]
    fn min(self, o: Lx) -> Lx {
        let mut r = [0.0; LANES];
        for l in 0..LANES {
            r[l] = self.0[l].min(o.0[l]);
        }
        Lx(r)
    }
    #[inline(always)]
    fn gt(self, o: Lx) -> Mx {
        let mut r = [false; LANES];
        for l in 0..LANES {
            r[l] = self.0[l] > o.0[l];
        }
        r
    }
    #[inline(always)]
    fn lt(self, o: Lx) -> Mx {
        o.gt(self)
    }
    #[inline(always)]
    fn eq(self, o: Lx) -> Mx {
        let mut r = [false; LANES];
        for l in 0..LANES {
            r[l] = self.0[l] == o.0[l];
        }
        r
    }
}

/// Lane-wise `if m { a } else { b }`.
#[inline(always)]
fn select(m: Mx, a: Lx, b: Lx) -> Lx {
    let mut r = [0.0; LANES];
    for l in 0..LANES {
        r[l] = if m[l] { a.0[l] } else { b.0[l] };
    }
    Lx(r)
}

/// A vector of `LANES` 3-vectors, one array per component.
#[derive(Clone, Copy, Debug)]
struct V3 {
    x: Lx,
    y: Lx,
    z: Lx,
}

impl V3 {
    #[inline(always)]
    fn load(a: &[[f64; CHUNK]; 3], g: usize) -> V3 {
        V3 {
            x: Lx::load(&a[0], g),
            y: Lx::load(&a[1], g),
            z: Lx::load(&a[2], g),
        }
    }
    #[inline(always)]
    fn store(self, a: &mut [[f64; CHUNK]; 3], g: usize) {
        self.x.store(&mut a[0], g);
        self.y.store(&mut a[1], g);
        self.z.store(&mut a[2], g);
    }
    #[inline(always)]
    fn zero() -> V3 {
        let z = Lx::splat(0.0);
        V3 { x: z, y: z, z }
    }
    #[inline(always)]
    fn add(self, o: V3) -> V3 {
        V3 {
            x: self.x + o.x,
            y: self.y + o.y,
            z: self.z + o.z,
        }
    }
    #[inline(always)]
    fn sub(self, o: V3) -> V3 {
        V3 {
            x: self.x - o.x,
            y: self.y - o.y,
            z: self.z - o.z,
        }
    }
    #[inline(always)]
    fn neg(self) -> V3 {
        V3 {
            x: -self.x,
            y: -self.y,
            z: -self.z,
        }
    }
    #[inline(always)]
    fn scale(self, s: Lx) -> V3 {
        V3 {
            x: self.x * s,
            y: self.y * s,
            z: self.z * s,
        }
    }
    /// `(x·x + y·y) + z·z`, nalgebra's order.
    #[inline(always)]
    fn dot(self, o: V3) -> Lx {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
    #[inline(always)]
    fn norm2(self) -> Lx {
        self.dot(self)
    }
    #[inline(always)]
    fn cross(self, o: V3) -> V3 {
        V3 {
            x: self.y * o.z - self.z * o.y,
            y: self.z * o.x - self.x * o.z,
            z: self.x * o.y - self.y * o.x,
        }
    }
    #[inline(always)]
    fn select(m: Mx, a: V3, b: V3) -> V3 {
        V3 {
            x: select(m, a.x, b.x),
            y: select(m, a.y, b.y),
            z: select(m, a.z, b.z),
        }
    }
}

/// Inputs and outputs of up to [`CHUNK`] sphere–sphere contacts in touch, one array per
/// quantity (structure of arrays). The pair loop fills the inputs, calls
/// [`evaluate_chunk`], and reads the outputs; the history arrays are read and rewritten.
#[derive(Clone, Debug)]
pub struct ChunkBuf {
    /// `x_i − x_j` \[m\].
    pub d: [[f64; CHUNK]; 3],
    /// `|x_i − x_j|²` \[m²\].
    pub dist2: [f64; CHUNK],
    /// Radii \[m\].
    pub ri: [f64; CHUNK],
    /// Radii \[m\].
    pub rj: [f64; CHUNK],
    /// Masses \[kg\].
    pub mi: [f64; CHUNK],
    /// Masses \[kg\].
    pub mj: [f64; CHUNK],
    /// `v_i − v_j` [m/s].
    pub dv: [[f64; CHUNK]; 3],
    /// Angular velocity of `i` [rad/s].
    pub wi: [[f64; CHUNK]; 3],
    /// Angular velocity of `j` [rad/s].
    pub wj: [[f64; CHUNK]; 3],
    /// Tangential history (in: last step's, out: this step's).
    pub ht: [[f64; CHUNK]; 3],
    /// Rolling history (in: last step's, out: the rolling torque on `i`, which is the new
    /// history); used only when rolling is on.
    pub hr: [[f64; CHUNK]; 3],
    /// Pair constants `E*`, `G*`, `μ`, damping factor, `√(S_t/S_n)`, `μ_r`, overlap
    /// bound ratio.
    pub k: [[f64; CHUNK]; 7],
    /// Out: total contact force on `i` \[N\].
    pub force: [[f64; CHUNK]; 3],
    /// Out: `(n × F_t) l_i`, subtracted from the torque on `i` [N·m].
    pub lever_i: [[f64; CHUNK]; 3],
    /// Out: torque on `j` [N·m] (tangential, minus the rolling torque when on).
    pub torque_j: [[f64; CHUNK]; 3],
    /// Out: energy dissipated this step by the dashpots \[J\] (the scalar law's
    /// `dissipated[0]`).
    pub d_damp: [f64; CHUNK],
    /// Out: energy dissipated this step by friction \[J\] (`dissipated[1]`).
    pub d_fric: [f64; CHUNK],
    /// Out: the contact slides.
    pub sliding: [bool; CHUNK],
    /// Out: the overlap exceeds the bound `overlap_ratio · min(r_i, r_j)`.
    pub breach: [bool; CHUNK],
}

impl Default for ChunkBuf {
    fn default() -> Self {
        let a = [0.0; CHUNK];
        let v = [a; 3];
        ChunkBuf {
            d: v,
            dist2: a,
            ri: a,
            rj: a,
            mi: a,
            mj: a,
            dv: v,
            wi: v,
            wj: v,
            ht: v,
            hr: v,
            k: [a; 7],
            force: v,
            lever_i: v,
            torque_j: v,
            d_damp: a,
            d_fric: a,
            sliding: [false; CHUNK],
            breach: [false; CHUNK],
        }
    }
}

impl ChunkBuf {
    /// Store the pair constants of contact slot `s`.
    #[inline(always)]
    pub fn set_constants(&mut self, s: usize, c: &PairConstants) {
        self.k[0][s] = c.e_star;
        self.k[1][s] = c.g_star;
        self.k[2][s] = c.friction;
        self.k[3][s] = c.damp;
        self.k[4][s] = c.st_over_sn_sqrt;
        self.k[5][s] = c.rolling_friction;
        self.k[6][s] = c.overlap_ratio;
    }
}

/// One particle's numbers as the pair loop reads them: three 32-byte records, so a
/// partner costs one or two cache lines and four partners are turned into lane columns by
/// a few shuffles ([`ChunkBuf::fill_group`]). Written by the fused drift (where, in scenes
/// without membranes, they are the only copy of the motion until the batch of steps ends),
/// else copied from the particle arrays at the start of a pair pass.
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

/// Whether the CPU has AVX2, which the pair and gather passes and the helpers here use
/// when it is there (asked once, then cached by std).
#[inline(always)]
pub fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

impl ChunkBuf {
    /// Fill the [`LANES`] slots from `g` with the inputs of contacts `(i, j)` given by their
    /// records and their stored histories (`hr` read only when `ROLLING`): `d = x_i − x_j`,
    /// `|d|²` in nalgebra's order, `v_i − v_j`, radii, masses, spins. The numbers are those
    /// of the scalar loop bit for bit; `simd` (from [`has_avx2`]) only chooses AVX2
    /// shuffles over element copies.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub fn fill_group<const ROLLING: bool>(
        &mut self,
        g: usize,
        simd: bool,
        pi: [&Packed; LANES],
        pj: [&Packed; LANES],
        ht: [&Vec3; LANES],
        hr: [&Vec3; LANES],
    ) {
        #[cfg(target_arch = "x86_64")]
        {
            if simd {
                // SAFETY: `simd` is true only when the CPU has AVX2 (`has_avx2`).
                unsafe { fill_group_avx2::<ROLLING>(self, g, pi, pj, ht, hr) };
                return;
            }
        }
        let _ = simd;
        for l in 0..LANES {
            let s = g + l;
            let (a, b) = (pi[l], pj[l]);
            let mut dist2 = 0.0;
            for c in 0..3 {
                let d = a.xr[c] - b.xr[c];
                self.d[c][s] = d;
                dist2 = if c == 0 { d * d } else { dist2 + d * d };
                self.dv[c][s] = a.vm[c] - b.vm[c];
                self.wi[c][s] = a.w[c];
                self.wj[c][s] = b.w[c];
                self.ht[c][s] = ht[l][c];
                if ROLLING {
                    self.hr[c][s] = hr[l][c];
                }
            }
            self.dist2[s] = dist2;
            (self.ri[s], self.rj[s]) = (a.xr[3], b.xr[3]);
            (self.mi[s], self.mj[s]) = (a.vm[3], b.vm[3]);
        }
    }
}

/// Four 32-byte records as four lane columns (a 4 × 4 transpose: two 128-bit loads per
/// pair of rows, then unpacks).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn columns(r: [&[f64; 4]; LANES]) -> [std::arch::x86_64::__m256d; 4] {
    use std::arch::x86_64::*;
    // Rows 0 and 2 side by side, rows 1 and 3 side by side, low then high halves.
    let lo02 = _mm256_insertf128_pd(
        _mm256_castpd128_pd256(_mm_loadu_pd(r[0].as_ptr())),
        _mm_loadu_pd(r[2].as_ptr()),
        1,
    );
    let lo13 = _mm256_insertf128_pd(
        _mm256_castpd128_pd256(_mm_loadu_pd(r[1].as_ptr())),
        _mm_loadu_pd(r[3].as_ptr()),
        1,
    );
    let hi02 = _mm256_insertf128_pd(
        _mm256_castpd128_pd256(_mm_loadu_pd(r[0].as_ptr().add(2))),
        _mm_loadu_pd(r[2].as_ptr().add(2)),
        1,
    );
    let hi13 = _mm256_insertf128_pd(
        _mm256_castpd128_pd256(_mm_loadu_pd(r[1].as_ptr().add(2))),
        _mm_loadu_pd(r[3].as_ptr().add(2)),
        1,
    );
    [
        _mm256_unpacklo_pd(lo02, lo13),
        _mm256_unpackhi_pd(lo02, lo13),
        _mm256_unpacklo_pd(hi02, hi13),
        _mm256_unpackhi_pd(hi02, hi13),
    ]
}

/// Three stored 3-vectors as three lane columns (the fourth element is never read: each
/// vector is loaded as one full and one single element).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn columns3(v: [&Vec3; LANES]) -> [std::arch::x86_64::__m256d; 3] {
    use std::arch::x86_64::*;
    let p = v.map(|x| x.as_ptr());
    let lo02 = _mm256_insertf128_pd(
        _mm256_castpd128_pd256(_mm_loadu_pd(p[0])),
        _mm_loadu_pd(p[2]),
        1,
    );
    let lo13 = _mm256_insertf128_pd(
        _mm256_castpd128_pd256(_mm_loadu_pd(p[1])),
        _mm_loadu_pd(p[3]),
        1,
    );
    [
        _mm256_unpacklo_pd(lo02, lo13),
        _mm256_unpackhi_pd(lo02, lo13),
        _mm256_setr_pd(*p[0].add(2), *p[1].add(2), *p[2].add(2), *p[3].add(2)),
    ]
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn fill_group_avx2<const ROLLING: bool>(
    buf: &mut ChunkBuf,
    g: usize,
    pi: [&Packed; LANES],
    pj: [&Packed; LANES],
    ht: [&Vec3; LANES],
    hr: [&Vec3; LANES],
) {
    use std::arch::x86_64::*;
    let st = |a: &mut [f64; CHUNK], v: __m256d| {
        assert!(g + LANES <= CHUNK);
        _mm256_storeu_pd(a[g..].as_mut_ptr(), v)
    };
    let xi = columns(pi.map(|p| &p.xr));
    let xj = columns(pj.map(|p| &p.xr));
    let d = [
        _mm256_sub_pd(xi[0], xj[0]),
        _mm256_sub_pd(xi[1], xj[1]),
        _mm256_sub_pd(xi[2], xj[2]),
    ];
    let dist2 = _mm256_add_pd(
        _mm256_add_pd(_mm256_mul_pd(d[0], d[0]), _mm256_mul_pd(d[1], d[1])),
        _mm256_mul_pd(d[2], d[2]),
    );
    for c in 0..3 {
        st(&mut buf.d[c], d[c]);
    }
    st(&mut buf.dist2, dist2);
    st(&mut buf.ri, xi[3]);
    st(&mut buf.rj, xj[3]);
    let vi = columns(pi.map(|p| &p.vm));
    let vj = columns(pj.map(|p| &p.vm));
    for c in 0..3 {
        st(&mut buf.dv[c], _mm256_sub_pd(vi[c], vj[c]));
    }
    st(&mut buf.mi, vi[3]);
    st(&mut buf.mj, vj[3]);
    let wi = columns(pi.map(|p| &p.w));
    let wj = columns(pj.map(|p| &p.w));
    let h = columns3(ht);
    for c in 0..3 {
        st(&mut buf.wi[c], wi[c]);
        st(&mut buf.wj[c], wj[c]);
        st(&mut buf.ht[c], h[c]);
    }
    if ROLLING {
        let h = columns3(hr);
        for c in 0..3 {
            st(&mut buf.hr[c], h[c]);
        }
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

/// The results of one group of [`LANES`] contacts, one padded row per contact (the
/// transpose of the lane columns): `rows[q][l]` is quantity `q` of contact `l`, with `q`
/// = force on `i`, lever term of `i`, torque on `j`, tangential history, rolling history.
pub type GroupRows = [[[f64; 4]; LANES]; 5];

impl ChunkBuf {
    /// Write the outputs of the group at slot `g` as rows into `r` ([`GroupRows`]; the
    /// rolling row only when `ROLLING`); `simd` as in [`ChunkBuf::fill_group`].
    #[inline(always)]
    pub fn group_rows<const ROLLING: bool>(&self, g: usize, simd: bool, r: &mut GroupRows) {
        #[cfg(target_arch = "x86_64")]
        {
            if simd {
                // SAFETY: `simd` is true only when the CPU has AVX2 (`has_avx2`).
                unsafe { group_rows_avx2::<ROLLING>(self, g, r) };
                return;
            }
        }
        let _ = simd;
        let cols: [&[[f64; CHUNK]; 3]; 5] = [
            &self.force,
            &self.lever_i,
            &self.torque_j,
            &self.ht,
            &self.hr,
        ];
        for (q, c) in cols.iter().enumerate() {
            if q == 4 && !ROLLING {
                break;
            }
            for l in 0..LANES {
                r[q][l] = [c[0][g + l], c[1][g + l], c[2][g + l], 0.0];
            }
        }
    }
}

/// Three lane columns from slot `g` as four rows `[x, y, z, 0]`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn rows3(c: &[[f64; CHUNK]; 3], g: usize, out: &mut [[f64; 4]; LANES]) {
    use std::arch::x86_64::*;
    assert!(g + LANES <= CHUNK);
    let x = _mm256_loadu_pd(c[0][g..].as_ptr());
    let y = _mm256_loadu_pd(c[1][g..].as_ptr());
    let z = _mm256_loadu_pd(c[2][g..].as_ptr());
    let zero = _mm256_setzero_pd();
    let xy_lo = _mm256_unpacklo_pd(x, y); // x0 y0 x2 y2
    let xy_hi = _mm256_unpackhi_pd(x, y); // x1 y1 x3 y3
    let z0_lo = _mm256_unpacklo_pd(z, zero); // z0 0 z2 0
    let z0_hi = _mm256_unpackhi_pd(z, zero); // z1 0 z3 0
    _mm256_storeu_pd(
        out[0].as_mut_ptr(),
        _mm256_permute2f128_pd(xy_lo, z0_lo, 0x20),
    );
    _mm256_storeu_pd(
        out[1].as_mut_ptr(),
        _mm256_permute2f128_pd(xy_hi, z0_hi, 0x20),
    );
    _mm256_storeu_pd(
        out[2].as_mut_ptr(),
        _mm256_permute2f128_pd(xy_lo, z0_lo, 0x31),
    );
    _mm256_storeu_pd(
        out[3].as_mut_ptr(),
        _mm256_permute2f128_pd(xy_hi, z0_hi, 0x31),
    );
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn group_rows_avx2<const ROLLING: bool>(buf: &ChunkBuf, g: usize, r: &mut GroupRows) {
    rows3(&buf.force, g, &mut r[0]);
    rows3(&buf.lever_i, g, &mut r[1]);
    rows3(&buf.torque_j, g, &mut r[2]);
    rows3(&buf.ht, g, &mut r[3]);
    if ROLLING {
        rows3(&buf.hr, g, &mut r[4]);
    }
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
    /// `simd` (AVX2, from [`has_avx2`]) four pairs at a time; the same outcome either way.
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
                    let apart = unsafe { self.apart4_avx2(k) };
                    let q = k - self.base;
                    let st = &self.state[q..q + LANES];
                    for l in 0..LANES {
                        let a = ((apart >> l) & 1) as usize;
                        touch[n] = (k + l) as u32;
                        n += a ^ 1;
                        opened[n_open] = (q + l) as u32;
                        n_open += a & (st[l] != 0) as usize;
                    }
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

    /// Bit `l` set: pair `k + l` is apart (AVX2).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn apart4_avx2(&self, k: usize) -> u32 {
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
        _mm256_movemask_pd(apart) as u32
    }
}

/// Rotate stored tangential vectors into the tangent planes, keeping their magnitudes
/// ([`super::hertz_mindlin::rotate_into_plane`], branches as selects).
#[inline(always)]
fn rotate_into_plane(h: V3, n: V3) -> V3 {
    let zero = Lx::splat(0.0);
    let h2 = h.norm2();
    let p = h.sub(n.scale(h.dot(n)));
    let p2 = p.norm2();
    let rotated = p.scale((h2 / p2).sqrt());
    V3::select(h2.eq(zero), h, V3::select(p2.eq(zero), V3::zero(), rotated))
}

/// Evaluate the law for the first `m` contacts of `buf`, in whole groups of [`LANES`]
/// (the caller fills the slots up to the next multiple with valid contacts, whose
/// results it ignores); with `energy`, also the energies dissipated
/// (`d_damp`, `d_fric`). Uses AVX2 when the CPU has it: the results are the same either
/// way.
pub fn evaluate_chunk<const ROLLING: bool>(
    buf: &mut ChunkBuf,
    m: usize,
    dt: f64,
    opts: &ContactOptions,
    energy: bool,
) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { evaluate_chunk_avx2::<ROLLING>(buf, m, dt, opts, energy) };
            return;
        }
    }
    evaluate_chunk_generic::<ROLLING>(buf, m, dt, opts, energy);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn evaluate_chunk_avx2<const ROLLING: bool>(
    buf: &mut ChunkBuf,
    m: usize,
    dt: f64,
    opts: &ContactOptions,
    energy: bool,
) {
    evaluate_chunk_generic::<ROLLING>(buf, m, dt, opts, energy);
}

#[inline(always)]
fn evaluate_chunk_generic<const ROLLING: bool>(
    buf: &mut ChunkBuf,
    m: usize,
    dt: f64,
    opts: &ContactOptions,
    energy: bool,
) {
    let mut g = 0;
    while g < m {
        evaluate_group::<ROLLING>(buf, g, dt, opts, energy);
        g += LANES;
    }
}

/// One group of [`LANES`] contacts starting at slot `g`: the operations of
/// `pair_block` + [`super::hertz_mindlin::evaluate`], in their order.
#[inline(always)]
fn evaluate_group<const ROLLING: bool>(
    buf: &mut ChunkBuf,
    g: usize,
    dt: f64,
    opts: &ContactOptions,
    energy: bool,
) {
    let zero = Lx::splat(0.0);
    let half = Lx::splat(0.5);
    let dt_l = Lx::splat(dt);
    let d = V3::load(&buf.d, g);
    let dist2 = Lx::load(&buf.dist2, g);
    let (ri, rj) = (Lx::load(&buf.ri, g), Lx::load(&buf.rj, g));
    let (mi, mj) = (Lx::load(&buf.mi, g), Lx::load(&buf.mj, g));
    let e_star = Lx::load(&buf.k[0], g);
    let g_star = Lx::load(&buf.k[1], g);
    let friction = Lx::load(&buf.k[2], g);
    let damp = Lx::load(&buf.k[3], g);
    let st_sn = Lx::load(&buf.k[4], g);

    // Geometry and kinematics (pair_block).
    let sum = ri + rj;
    let dist = dist2.sqrt();
    let n = d.scale(Lx::splat(1.0) / dist);
    let overlap = sum - dist;
    let li = ri - half * overlap;
    let lj = rj - half * overlap;
    let (wi, wj) = (V3::load(&buf.wi, g), V3::load(&buf.wj, g));
    let v_rel = V3::load(&buf.dv, g).sub(wi.scale(li).add(wj.scale(lj)).cross(n));
    let vn = v_rel.dot(n);
    let r_star = ri * rj / sum;
    let m_star = mi * mj / (mi + mj);
    let vt = v_rel.sub(n.scale(vn));

    // contact_size + normal_force.
    let a = (r_star * overlap).sqrt();
    let damp_root = (Lx::splat(2.0) * e_star * a * m_star).sqrt();
    let kn = Lx::splat(4.0 / 3.0) * e_star * a;
    let mut fn_ = kn * overlap - damp * damp_root * vn;
    if !opts.tension {
        fn_ = select(fn_.lt(zero), zero, fn_);
    }

    // rotate_into_plane + tangential_force.
    let rotated = rotate_into_plane(V3::load(&buf.ht, g), n);
    let kt = Lx::splat(8.0) * g_star * a;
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
    let any_sliding = sliding.iter().any(|&s| s);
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
        (damp_n + damp_t).store(&mut buf.d_damp, g);
        let slip = if any_sliding {
            select(sliding, cap * (e2.sqrt() - cap) / kt, zero)
        } else {
            zero
        };
        slip.store(&mut buf.d_fric, g);
    }
    let ft = if any_sliding {
        V3::select(sliding, elastic.scale(scale), stuck)
    } else {
        stuck
    };
    hist.store(&mut buf.ht, g);

    let force = n.scale(fn_).add(ft);
    let nxf = n.cross(ft);
    force.store(&mut buf.force, g);
    nxf.scale(li).store(&mut buf.lever_i, g);
    let mut tj = nxf.neg().scale(lj);

    if ROLLING {
        // rolling_torque.
        let mu_r = Lx::load(&buf.k[5], g);
        let w_rel = wi.sub(wj);
        let w_roll = w_rel.sub(n.scale(w_rel.dot(n)));
        let kr = Lx::splat(2.25) * kn * (mu_r * mu_r) * r_star * r_star;
        let mut mr = rotate_into_plane(V3::load(&buf.hr, g), n).sub(w_roll.scale(kr * dt_l));
        let cap_r = mu_r * r_star * fn_.abs();
        let m2 = mr.norm2();
        let rolls = m2.gt(cap_r * cap_r);
        if energy {
            // The rolling cap's loss, added after the Coulomb slip's (as the scalar law).
            let lost = cap_r * (m2.sqrt() - cap_r) / kr;
            let work = select(rolls, select(kr.gt(zero), lost, zero), zero);
            (Lx::load(&buf.d_fric, g) + work).store(&mut buf.d_fric, g);
        }
        mr = V3::select(rolls, mr.scale(cap_r / m2.sqrt()), mr);
        mr.store(&mut buf.hr, g);
        tj = tj.sub(mr);
    }
    tj.store(&mut buf.torque_j, g);

    let bound = Lx::load(&buf.k[6], g) * ri.min(rj);
    let breach = overlap.gt(bound);
    buf.sliding[g..g + LANES].copy_from_slice(&sliding);
    buf.breach[g..g + LANES].copy_from_slice(&breach);
}

#[cfg(test)]
mod tests {
    use super::super::hertz_mindlin::{evaluate, Kinematics};
    use super::*;
    use crate::rng::Rng;
    use crate::Vec3;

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
                        let opts = ContactOptions {
                            tangential_history: form,
                            tension,
                            tangential_damping: tdamp,
                            rolling,
                            ..Default::default()
                        };
                        check(&mut rng, &opts);
                    }
                }
            }
        }
    }

    /// The AVX2 fill, the read-back of results and the four-pair touch test give exactly
    /// what their element-by-element versions give, and the fill's `d` and `|d|²` are the
    /// scalar `x_i − x_j` and nalgebra's `norm_squared` of it, bit for bit. (On a CPU
    /// without AVX2 both calls take the element path and only the second check bites.)
    #[test]
    fn has_avx2_rows_and_touch_match_the_element_paths() {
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
        let hist: Vec<Vec3> = (0..2 * CHUNK).map(|_| v3(&mut rng, 1.0)).collect();
        let simd = has_avx2();
        let pair = |s: usize| (s % n, (7 * s + 3) % n);
        let (mut a, mut b) = (ChunkBuf::default(), ChunkBuf::default());
        for g in (0..CHUNK).step_by(LANES) {
            let pi = std::array::from_fn(|l| &pk[pair(g + l).0]);
            let pj = std::array::from_fn(|l| &pk[pair(g + l).1]);
            let ht = std::array::from_fn(|l| &hist[g + l]);
            let hr = std::array::from_fn(|l| &hist[CHUNK + g + l]);
            a.fill_group::<true>(g, simd, pi, pj, ht, hr);
            b.fill_group::<true>(g, false, pi, pj, ht, hr);
        }
        let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        for c in 0..3 {
            for (x, y, what) in [
                (&a.d[c], &b.d[c], "d"),
                (&a.dv[c], &b.dv[c], "dv"),
                (&a.wi[c], &b.wi[c], "wi"),
                (&a.wj[c], &b.wj[c], "wj"),
                (&a.ht[c], &b.ht[c], "ht"),
                (&a.hr[c], &b.hr[c], "hr"),
            ] {
                assert_eq!(bits(x), bits(y), "{what}[{c}]");
            }
        }
        for (x, y, what) in [
            (&a.dist2, &b.dist2, "dist2"),
            (&a.ri, &b.ri, "ri"),
            (&a.rj, &b.rj, "rj"),
            (&a.mi, &b.mi, "mi"),
            (&a.mj, &b.mj, "mj"),
        ] {
            assert_eq!(bits(x), bits(y), "{what}");
        }
        for s in 0..CHUNK {
            let (i, j) = pair(s);
            let d = pos[i] - pos[j];
            for c in 0..3 {
                assert_eq!(a.d[c][s].to_bits(), d[c].to_bits(), "d of slot {s}");
            }
            assert_eq!(
                a.dist2[s].to_bits(),
                d.norm_squared().to_bits(),
                "|d|² of {s}"
            );
        }

        // Results back as rows.
        for c in 0..3 {
            for s in 0..CHUNK {
                a.force[c][s] = rng.uniform() - 0.5;
                a.lever_i[c][s] = rng.uniform() - 0.5;
                a.torque_j[c][s] = rng.uniform() - 0.5;
                a.ht[c][s] = rng.uniform() - 0.5;
                a.hr[c][s] = rng.uniform() - 0.5;
            }
        }
        let mut r1: GroupRows = [[[1.0; 4]; LANES]; 5];
        let mut r2: GroupRows = [[[2.0; 4]; LANES]; 5];
        for g in (0..CHUNK).step_by(LANES) {
            a.group_rows::<true>(g, simd, &mut r1);
            a.group_rows::<true>(g, false, &mut r2);
            assert_eq!(r1, r2, "rows of group {g}");
            for l in 0..LANES {
                assert_eq!(
                    r1[0][l],
                    [a.force[0][g + l], a.force[1][g + l], a.force[2][g + l], 0.0]
                );
                assert_eq!(r1[4][l][1], a.hr[1][g + l]);
            }
        }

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
        let mut buf = ChunkBuf::default();
        let mut scalar = Vec::new();
        // A partial last group: the kernel runs whole groups, so the slots after `m` hold
        // contacts too (as the pair loop's repeats do); only the first `m` are checked.
        let m = CHUNK - 3;
        for s in 0..CHUNK {
            let ri = 1.5e-3 * (0.8 + 0.4 * rng.uniform());
            let rj = 1.5e-3 * (0.8 + 0.4 * rng.uniform());
            let dir = v3(rng, 1.0).normalize();
            let d = dir * ((ri + rj) * (1.0 - 2e-3 * rng.uniform()));
            let (mi, mj) = (1e-5 * (1.0 + rng.uniform()), 1e-5 * (1.0 + rng.uniform()));
            let dv = v3(rng, 0.01);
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
            for k in 0..3 {
                buf.d[k][s] = d[k];
                buf.dv[k][s] = dv[k];
                buf.wi[k][s] = wi[k];
                buf.wj[k][s] = wj[k];
                buf.ht[k][s] = ht[k];
                buf.hr[k][s] = hr[k];
            }
            buf.dist2[s] = d.norm_squared();
            (buf.ri[s], buf.rj[s], buf.mi[s], buf.mj[s]) = (ri, rj, mi, mj);
            buf.set_constants(s, &c);

            // The scalar path, as pair_block did it before the lanes.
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
            scalar.push((res, h, r, nxf * li, tj, breach));
        }
        if opts.rolling {
            evaluate_chunk::<true>(&mut buf, m, dt, opts, true);
        } else {
            evaluate_chunk::<false>(&mut buf, m, dt, opts, true);
        }
        let mut slid = 0;
        for (s, (res, h, r, lever, tj, breach)) in scalar.iter().enumerate().take(m) {
            let col = |a: &[[f64; CHUNK]; 3]| Vec3::new(a[0][s], a[1][s], a[2][s]);
            let same = |a: Vec3, b: Vec3| (0..3).all(|k| a[k].to_bits() == b[k].to_bits());
            assert!(same(col(&buf.force), res.force), "force {s} {opts:?}");
            assert!(same(col(&buf.ht), *h), "tangential history {s} {opts:?}");
            assert!(same(col(&buf.lever_i), *lever), "lever {s} {opts:?}");
            assert!(same(col(&buf.torque_j), *tj), "torque j {s} {opts:?}");
            if opts.rolling {
                assert!(same(col(&buf.hr), *r), "rolling history {s} {opts:?}");
            }
            assert_eq!(buf.sliding[s], res.sliding, "sliding {s} {opts:?}");
            assert_eq!(buf.breach[s], *breach, "breach {s} {opts:?}");
            // The dissipated energies: the same operations in the same order, bitwise.
            assert_eq!(
                buf.d_damp[s].to_bits(),
                res.dissipated[0].to_bits(),
                "damping energy {s} {opts:?}: {} vs {}",
                buf.d_damp[s],
                res.dissipated[0]
            );
            assert_eq!(
                buf.d_fric[s].to_bits(),
                res.dissipated[1].to_bits(),
                "friction energy {s} {opts:?}"
            );
            assert!(res.dissipated[1] >= 0.0, "friction gives energy back {s}");
            slid += res.sliding as usize;
        }
        // The sample exercises both branches of the Coulomb cap.
        assert!(slid > 0 && slid < m, "{slid} of {m} slide");
    }
}
