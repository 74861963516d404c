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

use super::hertz_mindlin::PairConstants;
use super::{ContactOptions, TangentialHistory};
use crate::engine::Vec3;

/// Contacts evaluated together.
pub const LANES: usize = 4;

/// The arithmetic the kernel does on [`LANES`] numbers at once. Two builds: [`Lx`], plain
/// arrays whose loops the compiler vectorizes as it can (portable), and, on x86_64, `Ly`,
/// one AVX register per quantity, written with the intrinsics themselves: the
/// auto-vectorized arrays left the AVX2 kernel at about 130 instructions a contact, a
/// third of them register moves and spills. Every operation is the IEEE operation of the
/// scalar law on each lane (no fused multiply–add), so both give the same bits.
trait Lane:
    Copy
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
    + std::ops::Neg<Output = Self>
{
    /// `LANES` booleans.
    type M: Copy;
    fn splat(x: f64) -> Self;
    fn load(a: &[f64; LANES]) -> Self;
    fn to_array(self) -> [f64; LANES];
    /// Four 4-number rows (records) as four lane columns.
    fn columns4(r: [&[f64; 4]; LANES]) -> [Self; 4];
    /// Four 3-vectors as three lane columns.
    fn columns3(v: [&Vec3; LANES]) -> [Self; 3];
    /// Three lane columns as four rows `[x, y, z, 0]`.
    fn rows3(x: Self, y: Self, z: Self) -> [[f64; 4]; LANES];
    fn sqrt(self) -> Self;
    fn abs(self) -> Self;
    /// Lane-wise `f64::min` for numbers that are not NaN (radii).
    fn min(self, o: Self) -> Self;
    fn gt(self, o: Self) -> Self::M;
    #[inline(always)]
    fn lt(self, o: Self) -> Self::M {
        o.gt(self)
    }
    fn eq(self, o: Self) -> Self::M;
    /// Lane-wise `if m { a } else { b }`.
    fn select(m: Self::M, a: Self, b: Self) -> Self;
    /// Whether any lane of `m` is set.
    fn any(m: Self::M) -> bool;
    /// Bit `l` set where lane `l` of `m` is.
    fn bits(m: Self::M) -> u32;
}

/// `LANES` numbers as a plain array (the portable build of [`Lane`]).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(align(32))]
struct Lx([f64; LANES]);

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

impl Lane for Lx {
    type M = [bool; LANES];
    #[inline(always)]
    fn splat(x: f64) -> Lx {
        Lx([x; LANES])
    }
    #[inline(always)]
    fn load(a: &[f64; LANES]) -> Lx {
        Lx(*a)
    }
    #[inline(always)]
    fn to_array(self) -> [f64; LANES] {
        self.0
    }
    #[inline(always)]
    fn columns4(r: [&[f64; 4]; LANES]) -> [Lx; 4] {
        std::array::from_fn(|c| Lx(std::array::from_fn(|l| r[l][c])))
    }
    #[inline(always)]
    fn columns3(v: [&Vec3; LANES]) -> [Lx; 3] {
        std::array::from_fn(|c| Lx(std::array::from_fn(|l| v[l][c])))
    }
    #[inline(always)]
    fn rows3(x: Lx, y: Lx, z: Lx) -> [[f64; 4]; LANES] {
        std::array::from_fn(|l| [x.0[l], y.0[l], z.0[l], 0.0])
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
    fn gt(self, o: Lx) -> Self::M {
        let mut r = [false; LANES];
        for l in 0..LANES {
            r[l] = self.0[l] > o.0[l];
        }
        r
    }
    #[inline(always)]
    fn eq(self, o: Lx) -> Self::M {
        let mut r = [false; LANES];
        for l in 0..LANES {
            r[l] = self.0[l] == o.0[l];
        }
        r
    }
    #[inline(always)]
    fn select(m: Self::M, a: Lx, b: Lx) -> Lx {
        let mut r = [0.0; LANES];
        for l in 0..LANES {
            r[l] = if m[l] { a.0[l] } else { b.0[l] };
        }
        Lx(r)
    }
    #[inline(always)]
    fn any(m: Self::M) -> bool {
        m.iter().any(|&s| s)
    }
    #[inline(always)]
    fn bits(m: Self::M) -> u32 {
        let mut b = 0;
        for l in 0..LANES {
            b |= (m[l] as u32) << l;
        }
        b
    }
}

/// `LANES` numbers in one AVX register (the x86_64 build of [`Lane`]). Values of this
/// type exist only inside [`contact_group`]'s AVX2 build, which runs only on a CPU that
/// has AVX2 (checked by the caller): that is what makes the intrinsics below sound. The
/// operations map one to one onto the scalar ones: add, sub, mul, div and sqrt are
/// IEEE-exact; `-x` and `|x|` flip or clear the sign bit as the scalar ones do; the
/// compares are ordered (false on NaN), as Rust's `>` and `==`. (The same code built with
/// AVX-512VL, for its 32 registers, ran a third slower here: 10.9 against 8.2 ns a
/// contact in isolation.)
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
struct Ly(std::arch::x86_64::__m256d);

#[cfg(target_arch = "x86_64")]
macro_rules! ly_op {
    ($trait:ident, $f:ident, $intr:ident) => {
        impl std::ops::$trait for Ly {
            type Output = Ly;
            #[inline(always)]
            fn $f(self, o: Ly) -> Ly {
                // SAFETY: see `Ly`: only built where the CPU has AVX2.
                Ly(unsafe { std::arch::x86_64::$intr(self.0, o.0) })
            }
        }
    };
}
#[cfg(target_arch = "x86_64")]
ly_op!(Add, add, _mm256_add_pd);
#[cfg(target_arch = "x86_64")]
ly_op!(Sub, sub, _mm256_sub_pd);
#[cfg(target_arch = "x86_64")]
ly_op!(Mul, mul, _mm256_mul_pd);
#[cfg(target_arch = "x86_64")]
ly_op!(Div, div, _mm256_div_pd);

// SAFETY (every `unsafe` block of the two impls below): see `Ly`: values of the type are
// only made and used where the CPU has AVX2; the loads and stores are of whole arrays of
// `LANES` numbers, and the shuffles read whole records and vectors.
#[cfg(target_arch = "x86_64")]
impl std::ops::Neg for Ly {
    type Output = Ly;
    #[inline(always)]
    fn neg(self) -> Ly {
        use std::arch::x86_64::*;
        Ly(unsafe { _mm256_xor_pd(self.0, _mm256_set1_pd(-0.0)) })
    }
}

#[cfg(target_arch = "x86_64")]
impl Lane for Ly {
    type M = std::arch::x86_64::__m256d;
    #[inline(always)]
    fn splat(x: f64) -> Ly {
        Ly(unsafe { std::arch::x86_64::_mm256_set1_pd(x) })
    }
    #[inline(always)]
    fn load(a: &[f64; LANES]) -> Ly {
        Ly(unsafe { std::arch::x86_64::_mm256_loadu_pd(a.as_ptr()) })
    }
    #[inline(always)]
    fn to_array(self) -> [f64; LANES] {
        let mut a = [0.0; LANES];
        unsafe { std::arch::x86_64::_mm256_storeu_pd(a.as_mut_ptr(), self.0) };
        a
    }
    #[inline(always)]
    fn columns4(r: [&[f64; 4]; LANES]) -> [Ly; 4] {
        unsafe { columns(r) }.map(Ly)
    }
    #[inline(always)]
    fn columns3(v: [&Vec3; LANES]) -> [Ly; 3] {
        unsafe { columns3(v) }.map(Ly)
    }
    #[inline(always)]
    fn rows3(x: Ly, y: Ly, z: Ly) -> [[f64; 4]; LANES] {
        unsafe { rows3(x.0, y.0, z.0) }
    }
    #[inline(always)]
    fn sqrt(self) -> Ly {
        Ly(unsafe { std::arch::x86_64::_mm256_sqrt_pd(self.0) })
    }
    #[inline(always)]
    fn abs(self) -> Ly {
        use std::arch::x86_64::*;
        Ly(unsafe { _mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0) })
    }
    #[inline(always)]
    fn min(self, o: Ly) -> Ly {
        // `a < b ? a : b`: `f64::min` wherever neither is NaN.
        Ly(unsafe { std::arch::x86_64::_mm256_min_pd(self.0, o.0) })
    }
    #[inline(always)]
    fn gt(self, o: Ly) -> Self::M {
        use std::arch::x86_64::*;
        unsafe { _mm256_cmp_pd::<_CMP_GT_OQ>(self.0, o.0) }
    }
    #[inline(always)]
    fn eq(self, o: Ly) -> Self::M {
        use std::arch::x86_64::*;
        unsafe { _mm256_cmp_pd::<_CMP_EQ_OQ>(self.0, o.0) }
    }
    #[inline(always)]
    fn select(m: Self::M, a: Ly, b: Ly) -> Ly {
        Ly(unsafe { std::arch::x86_64::_mm256_blendv_pd(b.0, a.0, m) })
    }
    #[inline(always)]
    fn any(m: Self::M) -> bool {
        unsafe { std::arch::x86_64::_mm256_movemask_pd(m) != 0 }
    }
    #[inline(always)]
    fn bits(m: Self::M) -> u32 {
        unsafe { std::arch::x86_64::_mm256_movemask_pd(m) as u32 }
    }
}

/// Lane-wise `if m { a } else { b }`.
#[inline(always)]
fn select<L: Lane>(m: L::M, a: L, b: L) -> L {
    L::select(m, a, b)
}

/// A vector of `LANES` 3-vectors, one lane value per component.
#[derive(Clone, Copy)]
struct V3<L> {
    x: L,
    y: L,
    z: L,
}

impl<L: Lane> V3<L> {
    /// The lane columns of four 3-vectors.
    #[inline(always)]
    fn columns(v: [&Vec3; LANES]) -> Self {
        let [x, y, z] = L::columns3(v);
        V3 { x, y, z }
    }
    /// The four rows `[x, y, z, 0]`.
    #[inline(always)]
    fn rows(self) -> [[f64; 4]; LANES] {
        L::rows3(self.x, self.y, self.z)
    }
    #[inline(always)]
    fn zero() -> Self {
        let z = L::splat(0.0);
        V3 { x: z, y: z, z }
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        V3 {
            x: self.x + o.x,
            y: self.y + o.y,
            z: self.z + o.z,
        }
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        V3 {
            x: self.x - o.x,
            y: self.y - o.y,
            z: self.z - o.z,
        }
    }
    #[inline(always)]
    fn neg(self) -> Self {
        V3 {
            x: -self.x,
            y: -self.y,
            z: -self.z,
        }
    }
    #[inline(always)]
    fn scale(self, s: L) -> Self {
        V3 {
            x: self.x * s,
            y: self.y * s,
            z: self.z * s,
        }
    }
    /// `(x·x + y·y) + z·z`, nalgebra's order.
    #[inline(always)]
    fn dot(self, o: Self) -> L {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
    #[inline(always)]
    fn norm2(self) -> L {
        self.dot(self)
    }
    #[inline(always)]
    fn cross(self, o: Self) -> Self {
        V3 {
            x: self.y * o.z - self.z * o.y,
            y: self.z * o.x - self.x * o.z,
            z: self.x * o.y - self.y * o.x,
        }
    }
    #[inline(always)]
    fn select(m: L::M, a: Self, b: Self) -> Self {
        V3 {
            x: select(m, a.x, b.x),
            y: select(m, a.y, b.y),
            z: select(m, a.z, b.z),
        }
    }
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

/// One particle's numbers as the pair loop reads them: three 32-byte records, so a
/// partner costs one or two cache lines and four partners are turned into lane columns by
/// a few shuffles ([`contact_group`]). Written by the fused drift (where, in scenes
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

/// Three lane columns as four rows `[x, y, z, 0]`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn rows3(
    x: std::arch::x86_64::__m256d,
    y: std::arch::x86_64::__m256d,
    z: std::arch::x86_64::__m256d,
) -> [[f64; 4]; LANES] {
    use std::arch::x86_64::*;
    let zero = _mm256_setzero_pd();
    let xy_lo = _mm256_unpacklo_pd(x, y); // x0 y0 x2 y2
    let xy_hi = _mm256_unpackhi_pd(x, y); // x1 y1 x3 y3
    let z0_lo = _mm256_unpacklo_pd(z, zero); // z0 0 z2 0
    let z0_hi = _mm256_unpackhi_pd(z, zero); // z1 0 z3 0
    let rows = [
        _mm256_permute2f128_pd(xy_lo, z0_lo, 0x20),
        _mm256_permute2f128_pd(xy_hi, z0_hi, 0x20),
        _mm256_permute2f128_pd(xy_lo, z0_lo, 0x31),
        _mm256_permute2f128_pd(xy_hi, z0_hi, 0x31),
    ];
    // SAFETY: `__m256d` is four `f64`s, of the same size as `[f64; 4]`.
    std::mem::transmute::<[__m256d; LANES], [[f64; 4]; LANES]>(rows)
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
    let (mut d_damp, mut d_fric) = (zero, zero);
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
        let kr = L::splat(2.25) * kn * (mu_r * mu_r) * r_star * r_star;
        let mut mr = rotate_into_plane(inp.hr, n).sub(w_roll.scale(kr * dt_l));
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
        sliding: L::bits(sliding),
        breach: L::bits(breach),
    }
}

#[cfg(test)]
mod tests {
    use super::super::hertz_mindlin::{evaluate, Kinematics};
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
            scalar.push((res, h, r, nxf * li, tj, breach));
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
                    let (res, h, r, lever, tj, breach) = &scalar[s];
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
                    slid += res.sliding as usize;
                }
            }
        }
        // The sample exercises both branches of the Coulomb cap.
        assert!(slid > 0 && slid < count, "{slid} of {count} slide");
    }
}
