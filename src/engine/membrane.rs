//! The sleeve of a vacuum-packed sample: a triangulated lattice of node particles on a
//! cylinder's lateral surface, held together by edge springs and loaded by the vacuum as a
//! follower pressure (docs/PHYSICS.md §4).
//!
//! - Lattice: rings of `n_θ` nodes around the axis, every other ring turned by half a
//!   spacing, ring distance `(√3/2) a`: near-equilateral triangles of side `a ≤` the
//!   requested spacing. Rest lengths are the initial edge lengths, so the sleeve starts
//!   unstressed.
//! - Edge springs `k = (√3/2) E t` (the in-plane modulus `E t` of a triangular spring
//!   lattice, whose Poisson ratio is 1/3), with a dashpot `c = 2 ζ √(k m)` along the edge.
//! - Pressure: every step, each triangle of current area `A` and outward normal `n` adds
//!   `−p A n / 3` to each of its nodes; `p > 0` presses inwards (the vacuum), `p < 0`
//!   inflates.
//! - Enclosed volume `V = Σ (x_f · n_f) A_f / 3` over the triangles and the two end caps
//!   (the polygons of the end rings), the divergence theorem on the closed surface.
//! - The nodes of the two end rings can be clamped (held in place, as by the platens).
//! - Optional bending stiffness: a harmonic penalty `½ k_b (θ − θ₀)²` on the dihedral
//!   angle `θ` of every pair of triangles sharing an edge (a hinge), `θ₀` as built. For a
//!   triangular lattice this energy `k_b Σ (1 − cos Δθ)` at small angles has the
//!   continuum bending rigidity `κ = (√3/2) k_b` (Seung & Nelson, Phys. Rev. A 38, 1005,
//!   1988), so `k_b = 2κ/√3` with the plate's `κ = E t³ / (12 (1 − ν²))`, `ν = 1/3`.
//!
//! Nodes are particles of kind [`crate::engine::particles::ParticleKind::MembraneNode`]: grains
//! touch them through the contact law with the sleeve's material; node–node pairs are left
//! out of the contact list (the springs hold them).

use crate::engine::Vec3;

/// A cylindrical sleeve lattice in its reference state.
#[derive(Clone, Debug)]
pub struct Lattice {
    /// Node positions \[m\].
    pub nodes: Vec<Vec3>,
    /// Triangles (node indices), counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
    /// Edges (node indices, each once).
    pub edges: Vec<[u32; 2]>,
    /// Nodes per ring.
    pub per_ring: usize,
    /// Rings.
    pub rings: usize,
    /// Lattice side `a` \[m\] (the ring's node spacing).
    pub side: f64,
}

impl Lattice {
    /// Lattice on the lateral surface of the cylinder with bottom centre `base` (axis +z),
    /// radius `radius` and length `length`, node spacing at most `spacing`.
    pub fn cylinder(base: Vec3, radius: f64, length: f64, spacing: f64) -> Lattice {
        let tau = std::f64::consts::TAU;
        let (per_ring, rings) = Lattice::size(radius, length, spacing);
        let (per_ring, rings) = (per_ring as usize, rings as usize);
        let side = tau * radius / per_ring as f64;
        let dz = length / (rings - 1) as f64;
        let mut nodes = Vec::with_capacity(per_ring * rings);
        for r in 0..rings {
            let shift = if r % 2 == 1 { 0.5 } else { 0.0 };
            for k in 0..per_ring {
                let phi = tau * (k as f64 + shift) / per_ring as f64;
                nodes.push(base + Vec3::new(radius * phi.cos(), radius * phi.sin(), r as f64 * dz));
            }
        }
        let id = |r: usize, k: usize| (r * per_ring + k % per_ring) as u32;
        let mut triangles = Vec::new();
        let mut edges = Vec::new();
        for r in 0..rings {
            for k in 0..per_ring {
                edges.push([id(r, k), id(r, k + 1)]);
            }
        }
        for r in 0..rings - 1 {
            for k in 0..per_ring {
                // Even ring r: node k of ring r+1 sits between k and k+1 of ring r;
                // odd ring r: node k of ring r sits between k and k+1 of ring r+1.
                if r % 2 == 0 {
                    let (a, b, c, d) = (id(r, k), id(r, k + 1), id(r + 1, k), id(r + 1, k + 1));
                    triangles.push([a, b, c]);
                    triangles.push([b, d, c]);
                    edges.push([a, c]);
                    edges.push([b, c]);
                } else {
                    let (a, b, c, d) = (id(r, k), id(r, k + 1), id(r + 1, k), id(r + 1, k + 1));
                    triangles.push([a, d, c]);
                    triangles.push([a, b, d]);
                    edges.push([a, c]);
                    edges.push([a, d]);
                }
            }
        }
        Lattice {
            nodes,
            triangles,
            edges,
            per_ring,
            rings,
            side,
        }
    }

    /// Nodes per ring and rings of [`Lattice::cylinder`] with these dimensions, as whole
    /// numbers in `f64` (so a spacing far too fine gives a huge count, not an overflow):
    /// the one place the lattice's size is worked out, which the scene's memory estimate
    /// reads before anything is built.
    pub fn size(radius: f64, length: f64, spacing: f64) -> (f64, f64) {
        let tau = std::f64::consts::TAU;
        let per_ring = (tau * radius / spacing).ceil().max(3.0);
        let side = tau * radius / per_ring;
        let h = side * 3f64.sqrt() / 2.0;
        let rings = (length / h).round().max(1.0) + 1.0;
        (per_ring, rings)
    }

    /// Indices of the nodes of the first and last rings.
    pub fn end_rings(&self) -> Vec<u32> {
        let n = self.per_ring;
        let last = (self.rings - 1) * n;
        (0..n).chain(last..last + n).map(|i| i as u32).collect()
    }

    /// The first and last rings, each as a polygon of node indices in order around z.
    pub fn caps(&self) -> [Vec<u32>; 2] {
        let n = self.per_ring;
        let last = (self.rings - 1) * n;
        [
            (0..n).map(|i| i as u32).collect(),
            (last..last + n).map(|i| i as u32).collect(),
        ]
    }

    /// Area each node carries (a third of each adjacent triangle) \[m²\].
    pub fn node_areas(&self) -> Vec<f64> {
        let mut a = vec![0.0; self.nodes.len()];
        for t in &self.triangles {
            let [p, q, r] = t.map(|i| self.nodes[i as usize]);
            let area = 0.5 * (q - p).cross(&(r - p)).norm();
            for &i in t {
                a[i as usize] += area / 3.0;
            }
        }
        a
    }
}

/// `2 × area vector` of a triangle: `(q − p) × (r − p)` (outward for counter-clockwise
/// nodes seen from outside).
#[inline]
pub fn area2(p: Vec3, q: Vec3, r: Vec3) -> Vec3 {
    (q - p).cross(&(r - p))
}

/// The hinges of a triangulated surface: for every edge that two triangles share,
/// `[w₁, u, v, w₂]` with `u → v` the edge in the first triangle's winding, `w₁` that
/// triangle's third node and `w₂` the other's. In order of the second triangle.
pub fn hinges(triangles: &[[u32; 3]]) -> Vec<[u32; 4]> {
    let mut open = std::collections::BTreeMap::new();
    let mut out = Vec::new();
    for t in triangles {
        for k in 0..3 {
            let (u, v, w) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            match open.remove(&(u.min(v), u.max(v))) {
                Some((u0, v0, w0)) => out.push([w0, u0, v0, w]),
                None => {
                    open.insert((u.min(v), u.max(v)), (u, v, w));
                }
            }
        }
    }
    out
}

/// Dihedral angle `θ ∈ (−π, π]` of the chain `x₀ x₁ x₂ x₃` (the angle between the planes
/// `x₀x₁x₂` and `x₁x₂x₃` about the axis `x₁ → x₂`; `±π` when flat with `x₀` and `x₃` on
/// either side) and its gradient with respect to the four points (the classic
/// molecular-dynamics form). Degenerate (collinear) chains give a zero gradient.
pub fn dihedral(x: [Vec3; 4]) -> (f64, [Vec3; 4]) {
    let b1 = x[1] - x[0];
    let b2 = x[2] - x[1];
    let b3 = x[3] - x[2];
    let m = b1.cross(&b2);
    let n = b2.cross(&b3);
    let l2 = b2.norm();
    let theta = (l2 * b1.dot(&n)).atan2(m.dot(&n));
    let (m2, n2) = (m.norm_squared(), n.norm_squared());
    if m2 == 0.0 || n2 == 0.0 || l2 == 0.0 {
        return (theta, [Vec3::zeros(); 4]);
    }
    let g0 = -m * (l2 / m2);
    let g3 = n * (l2 / n2);
    let (s1, s3) = (b1.dot(&b2) / (l2 * l2), b3.dot(&b2) / (l2 * l2));
    let g1 = g3 * s3 - g0 * (1.0 + s1);
    let g2 = g0 * s1 - g3 * (1.0 + s3);
    (theta, [g0, g1, g2, g3])
}

/// `a` wrapped into `(−π, π]`.
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let w = a - tau * (a / tau).round();
    if w <= -std::f64::consts::PI {
        w + tau
    } else {
        w
    }
}

/// Hinge constant `k_b = 2κ/√3` [N·m] of a sleeve of modulus `young` and thickness
/// `thickness`, `κ = E t³ / (12 (1 − ν²))` with the lattice's `ν = 1/3`.
pub fn hinge_stiffness(young: f64, thickness: f64) -> f64 {
    let kappa = young * thickness.powi(3) / (12.0 * (1.0 - 1.0 / 9.0));
    2.0 * kappa / 3f64.sqrt()
}

/// Edge spring stiffness `k = (√3/2) E t` [N/m] of the triangular lattice that stands for a
/// sheet of Young's modulus `young` \[Pa\] and thickness `thickness` \[m\] (its in-plane
/// stiffness, independent of the edge length).
pub fn edge_stiffness(young: f64, thickness: f64) -> f64 {
    3f64.sqrt() / 2.0 * young * thickness
}

/// Volume enclosed by triangles plus end-cap polygons, positions by node index:
/// `Σ (x_c · A_f) / 3` with `x_c` the centroid and `A_f` the outward area vector. The
/// bottom cap's outward normal is −z: its polygon is taken in reverse order.
pub fn enclosed_volume(
    pos: impl Fn(u32) -> Vec3,
    triangles: &[[u32; 3]],
    caps: &[Vec<u32>; 2],
) -> f64 {
    let mut v = 0.0;
    for t in triangles {
        let [p, q, r] = t.map(&pos);
        v += ((p + q + r) / 3.0).dot(&area2(p, q, r)) / 6.0;
    }
    for (c, ring) in caps.iter().enumerate() {
        // Fan from the polygon's centroid; the top ring runs counter-clockwise seen from
        // above (outward +z), the bottom one is reversed (outward −z).
        let pts: Vec<Vec3> = ring.iter().map(|&i| pos(i)).collect();
        let centre = pts.iter().sum::<Vec3>() / pts.len() as f64;
        let n = pts.len();
        for k in 0..n {
            let (a, b) = (pts[k], pts[(k + 1) % n]);
            let (a, b) = if c == 0 { (b, a) } else { (a, b) };
            v += ((centre + a + b) / 3.0).dot(&area2(centre, a, b)) / 6.0;
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dihedral_gradient_is_the_derivative_and_exerts_no_net_force_or_torque() {
        let mut rng = crate::engine::rng::Rng::new(3);
        let mut v = || Vec3::new(rng.uniform(), rng.uniform(), rng.uniform()) - Vec3::repeat(0.5);
        for _ in 0..50 {
            let x = [v(), v(), v(), v()];
            let (theta, g) = dihedral(x);
            let h = 1e-7;
            for a in 0..4 {
                for c in 0..3 {
                    let (mut xp, mut xm) = (x, x);
                    xp[a][c] += h;
                    xm[a][c] -= h;
                    let d = wrap_angle(dihedral(xp).0 - dihedral(xm).0) / (2.0 * h);
                    assert!(
                        (d - g[a][c]).abs() < 1e-5 * (1.0 + d.abs()),
                        "{d} vs {}",
                        g[a][c]
                    );
                }
            }
            // Rigid translations and rotations leave θ alone: Σ g = 0, Σ x × g = 0.
            let f: Vec3 = g.iter().sum();
            let t: Vec3 = (0..4).map(|a| x[a].cross(&g[a])).sum();
            let scale = g.iter().map(|q| q.norm()).fold(0.0, f64::max);
            assert!(
                f.norm() < 1e-9 * scale && t.norm() < 1e-9 * scale,
                "{f} {t}"
            );
            assert!(theta.abs() <= std::f64::consts::PI);
        }
    }

    /// A flat sheet's lattice rolled onto a cylinder of radius R stores, with the flat
    /// sheet as rest state, the bending energy of a plate, `κ A / (2 R²)` (one principal
    /// curvature 1/R), for `k_b = 2κ/√3`: the discrete energy within 3 %.
    #[test]
    fn rolled_lattice_stores_the_plate_bending_energy() {
        let (r, l) = (0.0255, 0.1);
        let lat = Lattice::cylinder(Vec3::zeros(), r, l, 1.5e-3);
        let kb = hinge_stiffness(1e7, 1.5e-4);
        let kappa = 3f64.sqrt() / 2.0 * kb;
        let mut e = 0.0;
        for h in hinges(&lat.triangles) {
            let (theta, _) = dihedral(h.map(|i| lat.nodes[i as usize]));
            let d = wrap_angle(theta - std::f64::consts::PI);
            e += 0.5 * kb * d * d;
        }
        let area: f64 = lat
            .triangles
            .iter()
            .map(|t| {
                0.5 * area2(
                    lat.nodes[t[0] as usize],
                    lat.nodes[t[1] as usize],
                    lat.nodes[t[2] as usize],
                )
                .norm()
            })
            .sum();
        let plate = kappa * area / (2.0 * r * r);
        println!("rolled lattice: {e:.4e} J, plate {plate:.4e} J");
        assert!((e / plate - 1.0).abs() < 0.03, "{e} vs {plate}");
    }

    #[test]
    fn every_inner_edge_is_one_hinge() {
        let lat = Lattice::cylinder(Vec3::zeros(), 0.0255, 0.1, 1.5e-3);
        let h = hinges(&lat.triangles);
        // Edges on the two end rings border one triangle; the others two.
        let ring_edges = 2 * lat.per_ring;
        assert_eq!(h.len(), lat.edges.len() - ring_edges);
    }

    #[test]
    fn lattice_is_near_equilateral_and_closes_the_volume() {
        let (r, l) = (0.0255, 0.1);
        let lat = Lattice::cylinder(Vec3::zeros(), r, l, 1.5e-3);
        assert!(lat.side <= 1.5e-3);
        // Every edge within 2 % of the lattice side (chords and the fitted ring distance).
        for e in &lat.edges {
            let d = (lat.nodes[e[0] as usize] - lat.nodes[e[1] as usize]).norm();
            assert!(
                (d / lat.side - 1.0).abs() < 0.02,
                "edge {d} vs {}",
                lat.side
            );
        }
        // Euler: a closed-off tube has E = V + F − 0 for the lateral surface of genus 0
        // with two boundary loops: V − E + F = 0.
        let (v, e, f) = (lat.nodes.len(), lat.edges.len(), lat.triangles.len());
        assert_eq!(v as i64 - e as i64 + f as i64, 0);
        // The enclosed volume is that of the prism over the ring polygon (≈ π r² l).
        let vol = enclosed_volume(|i| lat.nodes[i as usize], &lat.triangles, &lat.caps());
        let n = lat.per_ring as f64;
        let polygon = 0.5 * n * r * r * (std::f64::consts::TAU / n).sin();
        // Odd rings are turned by half a step: the surface between rings is not a prism
        // face, so allow the sagitta's order (1e-3 here).
        assert!(
            (vol / (polygon * l) - 1.0).abs() < 2e-3,
            "{vol} vs {}",
            polygon * l
        );
        // Outward orientation: every triangle's area vector points away from the axis.
        for t in &lat.triangles {
            let [p, q, rr] = t.map(|i| lat.nodes[i as usize]);
            let c = (p + q + rr) / 3.0;
            let radial = Vec3::new(c.x, c.y, 0.0);
            assert!(area2(p, q, rr).dot(&radial) > 0.0);
        }
    }
}
