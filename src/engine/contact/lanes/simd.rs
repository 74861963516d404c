//! The lane arithmetic of the contact kernel: the [`Lane`] operations on [`LANES`]
//! numbers (the portable array build [`Lx`] and the x86_64 AVX build `Ly`), lane-wise
//! select, the 3-vector of lanes [`V3`], and the AVX2 shuffles between records, vectors
//! and lane columns.

use super::LANES;
use crate::engine::Vec3;

/// The arithmetic the kernel does on [`LANES`] numbers at once. Two builds: [`Lx`], plain
/// arrays whose loops the compiler vectorizes as it can (portable), and, on x86_64, `Ly`,
/// one AVX register per quantity, written with the intrinsics themselves: the
/// auto-vectorized arrays left the AVX2 kernel at about 130 instructions a contact, a
/// third of them register moves and spills. Every operation is the IEEE operation of the
/// scalar law on each lane (no fused multiply–add), so both give the same bits.
pub(crate) trait Lane:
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
    /// Four lane columns as four rows `[x, y, z, w]`.
    fn rows4(x: Self, y: Self, z: Self, w: Self) -> [[f64; 4]; LANES];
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
pub(crate) struct Lx([f64; LANES]);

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
    fn rows4(x: Lx, y: Lx, z: Lx, w: Lx) -> [[f64; 4]; LANES] {
        std::array::from_fn(|l| [x.0[l], y.0[l], z.0[l], w.0[l]])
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
/// type exist only inside the AVX2 builds of [`contact_group`](super::contact_group) and
/// of the sleeve's edge and triangle passes, which run only on a CPU that has AVX2
/// (checked by the caller): that is what makes the intrinsics below sound. The
/// operations map one to one onto the scalar ones: add, sub, mul, div and sqrt are
/// IEEE-exact; `-x` and `|x|` flip or clear the sign bit as the scalar ones
/// do; the compares are ordered (false on NaN), as Rust's `>` and `==`. (The same code built with
/// AVX-512VL, for its 32 registers, ran a third slower here: 10.9 against 8.2 ns a
/// contact in isolation.)
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
pub(crate) struct Ly(std::arch::x86_64::__m256d);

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
        unsafe { rows4(x.0, y.0, z.0, std::arch::x86_64::_mm256_setzero_pd()) }
    }
    #[inline(always)]
    fn rows4(x: Ly, y: Ly, z: Ly, w: Ly) -> [[f64; 4]; LANES] {
        unsafe { rows4(x.0, y.0, z.0, w.0) }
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
pub(super) fn select<L: Lane>(m: L::M, a: L, b: L) -> L {
    L::select(m, a, b)
}

/// A vector of `LANES` 3-vectors, one lane value per component.
#[derive(Clone, Copy)]
pub(super) struct V3<L> {
    pub(super) x: L,
    pub(super) y: L,
    pub(super) z: L,
}

impl<L: Lane> V3<L> {
    /// The lane columns of four 3-vectors.
    #[inline(always)]
    pub(super) fn columns(v: [&Vec3; LANES]) -> Self {
        let [x, y, z] = L::columns3(v);
        V3 { x, y, z }
    }
    /// The four rows `[x, y, z, 0]`.
    #[inline(always)]
    pub(super) fn rows(self) -> [[f64; 4]; LANES] {
        L::rows3(self.x, self.y, self.z)
    }
    #[inline(always)]
    pub(super) fn zero() -> Self {
        let z = L::splat(0.0);
        V3 { x: z, y: z, z }
    }
    #[inline(always)]
    pub(super) fn add(self, o: Self) -> Self {
        V3 {
            x: self.x + o.x,
            y: self.y + o.y,
            z: self.z + o.z,
        }
    }
    #[inline(always)]
    pub(super) fn sub(self, o: Self) -> Self {
        V3 {
            x: self.x - o.x,
            y: self.y - o.y,
            z: self.z - o.z,
        }
    }
    #[inline(always)]
    pub(super) fn neg(self) -> Self {
        V3 {
            x: -self.x,
            y: -self.y,
            z: -self.z,
        }
    }
    #[inline(always)]
    pub(super) fn scale(self, s: L) -> Self {
        V3 {
            x: self.x * s,
            y: self.y * s,
            z: self.z * s,
        }
    }
    /// `(x·x + y·y) + z·z`, nalgebra's order.
    #[inline(always)]
    pub(super) fn dot(self, o: Self) -> L {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
    #[inline(always)]
    pub(super) fn norm2(self) -> L {
        self.dot(self)
    }
    #[inline(always)]
    pub(super) fn cross(self, o: Self) -> Self {
        V3 {
            x: self.y * o.z - self.z * o.y,
            y: self.z * o.x - self.x * o.z,
            z: self.x * o.y - self.y * o.x,
        }
    }
    #[inline(always)]
    pub(super) fn select(m: L::M, a: Self, b: Self) -> Self {
        V3 {
            x: select(m, a.x, b.x),
            y: select(m, a.y, b.y),
            z: select(m, a.z, b.z),
        }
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
pub(super) unsafe fn columns(r: [&[f64; 4]; LANES]) -> [std::arch::x86_64::__m256d; 4] {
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

/// Four lane columns as four rows `[x, y, z, w]` (the 4 × 4 transpose back; `w` zero
/// for a 3-vector's rows).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn rows4(
    x: std::arch::x86_64::__m256d,
    y: std::arch::x86_64::__m256d,
    z: std::arch::x86_64::__m256d,
    w: std::arch::x86_64::__m256d,
) -> [[f64; 4]; LANES] {
    use std::arch::x86_64::*;
    let xy_lo = _mm256_unpacklo_pd(x, y); // x0 y0 x2 y2
    let xy_hi = _mm256_unpackhi_pd(x, y); // x1 y1 x3 y3
    let zw_lo = _mm256_unpacklo_pd(z, w); // z0 w0 z2 w2
    let zw_hi = _mm256_unpackhi_pd(z, w); // z1 w1 z3 w3
    let rows = [
        _mm256_permute2f128_pd(xy_lo, zw_lo, 0x20),
        _mm256_permute2f128_pd(xy_hi, zw_hi, 0x20),
        _mm256_permute2f128_pd(xy_lo, zw_lo, 0x31),
        _mm256_permute2f128_pd(xy_hi, zw_hi, 0x31),
    ];
    // SAFETY: `__m256d` is four `f64`s, of the same size as `[f64; 4]`.
    std::mem::transmute::<[__m256d; LANES], [[f64; 4]; LANES]>(rows)
}
