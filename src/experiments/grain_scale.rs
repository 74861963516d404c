//! Grain-scale diagnostics of a specimen, for the question where a continuum description
//! of the sample holds: how much the stress scatters between sub-volumes of a given size
//! (the size of a representative volume), and how far the grains' motion departs from
//! one affine deformation of the whole sample (localisation).
//!
//! Both read the engine's state only. The sub-volumes are cubes in the specimen's own
//! frame (axis along the bottom platen's normal, origin on the axis at the bottom
//! platen), each holding the grains whose centres lie in it; their stress is the
//! Love–Weber sum of [`Simulation::stress_moments`] over those grains divided by the
//! cube's volume, so the cubes of one size partition the stress the whole sample reports.

use crate::engine::particles::ParticleKind;
use crate::engine::simulation::Simulation;
use crate::engine::Vec3;
use nalgebra::Matrix3;

/// The specimen's cylinder now: where its axis is, how wide and how long it is.
#[derive(Clone, Copy, Debug)]
pub struct Cylinder {
    /// A point on the axis in the bottom platen's plane \[m\].
    pub origin: Vec3,
    /// Unit axis, the bottom platen's normal (towards the sample).
    pub axis: Vec3,
    /// Two unit vectors across the axis, with `axis` a right-handed frame.
    pub across: [Vec3; 2],
    /// Inner radius of the sleeve (its nodes' mean distance from the axis, less a node
    /// radius) \[m\].
    pub radius: f64,
    /// Platen gap \[m\].
    pub length: f64,
}

impl Cylinder {
    /// Coordinates of `x` in the frame: across, across, along the axis \[m\].
    pub fn local(&self, x: &Vec3) -> [f64; 3] {
        let r = x - self.origin;
        [
            r.dot(&self.across[0]),
            r.dot(&self.across[1]),
            r.dot(&self.axis),
        ]
    }
}

/// Two unit vectors across `n` (a unit vector), so that `(a, b, n)` is right-handed.
pub fn across(n: &Vec3) -> [Vec3; 2] {
    let seed = if n.x.abs() < 0.9 {
        Vec3::x()
    } else {
        Vec3::y()
    };
    let a = (seed - n * seed.dot(n)).normalize();
    [a, n.cross(&a)]
}

/// The axial stress (along the cylinder's axis, compression positive) of every cube of
/// edge `edge` on a grid of spacing `edge / 2` that lies wholly inside the cylinder (its
/// four corners across within `radius`, its ends within the platens) \[Pa\]. `moments`
/// are [`Simulation::stress_moments`]; only grains count.
pub fn cube_stresses(
    sim: &Simulation,
    cyl: &Cylinder,
    moments: &[Matrix3<f64>],
    edge: f64,
) -> Vec<f64> {
    let h = 0.5 * edge;
    if h.is_nan() || h <= 0.0 || cyl.radius <= 0.0 || cyl.length <= edge {
        return Vec::new();
    }
    // Cube centres at (i h, j h, h + k h), |i|, |j| ≤ m, 0 ≤ k < nz.
    let m = (cyl.radius / h).floor() as i64;
    let nz = ((cyl.length - edge) / h).floor() as i64 + 1;
    let side = (2 * m + 1) as usize;
    let index =
        |i: i64, j: i64, k: i64| ((k * side as i64 + (j + m)) * side as i64 + (i + m)) as usize;
    let inside = |i: i64, j: i64| {
        let (x, y) = ((i as f64).abs() * h + h, (j as f64).abs() * h + h);
        x * x + y * y <= cyl.radius * cyl.radius
    };
    let mut sum = vec![0.0; side * side * nz as usize];
    let n = cyl.axis;
    let p = &sim.particles;
    for (q, moment) in moments.iter().enumerate() {
        if p.kind[q] != ParticleKind::Grain {
            continue;
        }
        let [u, v, w] = cyl.local(&p.pos[q]);
        let axial = -(n.transpose() * moment * n)[(0, 0)];
        // A grain lies in the cubes whose centre is less than h away on each axis: the
        // two grid values either side of it on each axis.
        let around = |c: f64, lo: i64, hi: i64| {
            let f = (c / h).floor() as i64;
            [f, f + 1]
                .into_iter()
                .filter(move |&g| g >= lo && g <= hi && (c - g as f64 * h).abs() < h)
        };
        for k in around(w - h, 0, nz - 1) {
            for j in around(v, -m, m) {
                for i in around(u, -m, m) {
                    sum[index(i, j, k)] += axial;
                }
            }
        }
    }
    let vol = edge * edge * edge;
    let mut out = Vec::new();
    for k in 0..nz {
        for j in -m..=m {
            for i in -m..=m {
                if inside(i, j) {
                    out.push(sum[index(i, j, k)] / vol);
                }
            }
        }
    }
    out
}

/// Coefficient of variation (population standard deviation over the mean) of `values`;
/// NaN for fewer than two values or a zero mean.
pub fn variation(values: &[f64]) -> f64 {
    let n = values.len();
    if n < 2 {
        return f64::NAN;
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if mean == 0.0 {
        return f64::NAN;
    }
    let var = values.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
    var.sqrt() / mean.abs()
}

/// The grains' positions by id, as a reference for [`nonaffine_rms`].
pub fn grain_positions(sim: &Simulation) -> Vec<(u32, [f64; 3])> {
    let p = &sim.particles;
    let mut out: Vec<(u32, [f64; 3])> = (0..p.len())
        .filter(|&i| p.kind[i] == ParticleKind::Grain)
        .map(|i| (p.id[i].0, [p.pos[i].x, p.pos[i].y, p.pos[i].z]))
        .collect();
    out.sort_by_key(|e| e.0);
    out
}

/// The root-mean-square non-affine displacement of the grains since `reference` \[m\]:
/// what is left of each grain's displacement once the one affine map `x = F X + c` that
/// fits all of them best (least squares) is taken out. 0 for a uniform deformation; it
/// grows where the deformation localises into bands or grains rearrange. NaN when the
/// reference does not hold the same grains, or they span no volume.
pub fn nonaffine_rms(sim: &Simulation, reference: &[(u32, [f64; 3])]) -> f64 {
    let now = grain_positions(sim);
    if now.len() != reference.len() || now.len() < 4 {
        return f64::NAN;
    }
    if now.iter().zip(reference).any(|(a, b)| a.0 != b.0) {
        return f64::NAN;
    }
    let v = |a: &[f64; 3]| Vec3::new(a[0], a[1], a[2]);
    let n = now.len() as f64;
    let c_ref = reference.iter().map(|e| v(&e.1)).sum::<Vec3>() / n;
    let c_now = now.iter().map(|e| v(&e.1)).sum::<Vec3>() / n;
    let (mut a, mut b) = (Matrix3::<f64>::zeros(), Matrix3::<f64>::zeros());
    for (x, x0) in now.iter().zip(reference) {
        let (dx, dx0) = (v(&x.1) - c_now, v(&x0.1) - c_ref);
        a += dx * dx0.transpose();
        b += dx0 * dx0.transpose();
    }
    let Some(b_inv) = b.try_inverse() else {
        return f64::NAN;
    };
    let f = a * b_inv;
    let sq: f64 = now
        .iter()
        .zip(reference)
        .map(|(x, x0)| ((v(&x.1) - c_now) - f * (v(&x0.1) - c_ref)).norm_squared())
        .sum();
    (sq / n).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn across_makes_a_right_handed_frame() {
        for n in [Vec3::z(), Vec3::x(), Vec3::new(1.0, 2.0, -3.0).normalize()] {
            let [a, b] = across(&n);
            assert!(a.dot(&n).abs() < 1e-15 && b.dot(&n).abs() < 1e-15);
            assert!((a.norm() - 1.0).abs() < 1e-15 && (b.norm() - 1.0).abs() < 1e-15);
            assert!((a.cross(&b) - n).norm() < 1e-15);
        }
    }

    #[test]
    fn variation_of_known_values() {
        // mean 2, population variance 2/3.
        let cv = variation(&[1.0, 2.0, 3.0]);
        assert!((cv - (2.0f64 / 3.0).sqrt() / 2.0).abs() < 1e-15);
        assert!(variation(&[5.0]).is_nan());
        assert_eq!(variation(&[4.0, 4.0, 4.0]), 0.0);
    }
}
