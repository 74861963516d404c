//! Walls: infinite planes, finite cylinders and triangle meshes (parry3d), each moved by
//! a prescribed translation or carried by a rigid body (`engine/bodies.rs`: translation
//! and rotation), either rigid or made of a material.

use crate::engine::particles::MaterialId;
use crate::engine::Vec3;
use nalgebra::UnitQuaternion;
use parry3d_f64::math::{Isometry, Point};
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape::TriMesh;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Which side of a cylinder the particles live on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CylinderSide {
    /// Particles inside the cylinder (a mould or a pipe).
    Inside,
    /// Particles outside (a rod or a pin).
    Outside,
}

/// A wall's geometry in its reference position (before any displacement).
#[derive(Clone)]
pub enum Shape {
    /// Infinite plane through `point` with unit `normal` pointing to the particles' side.
    Plane {
        /// A point of the plane \[m\].
        point: Vec3,
        /// Unit normal towards the particles.
        normal: Vec3,
    },
    /// Lateral surface of a finite cylinder (no end caps).
    Cylinder {
        /// Centre of the first end face \[m\].
        base: Vec3,
        /// Unit axis from the first end to the second.
        axis: Vec3,
        /// Radius \[m\].
        radius: f64,
        /// Length along the axis \[m\]; contacts exist only for `0 ≤ (x−base)·axis ≤ length`.
        length: f64,
        /// Inside or outside contact.
        side: CylinderSide,
    },
    /// A triangle mesh, two-sided; contact with the closest point of its surface.
    Mesh {
        /// The mesh, in wall coordinates \[m\].
        mesh: Arc<TriMesh>,
        /// Its vertices, kept for output \[m\].
        vertices: Vec<Vec3>,
        /// Its triangles, kept for output.
        triangles: Vec<[u32; 3]>,
    },
}

impl std::fmt::Debug for Shape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Shape::Plane { point, normal } => write!(f, "Plane({point:?}, {normal:?})"),
            Shape::Cylinder { radius, length, .. } => write!(f, "Cylinder(R={radius}, L={length})"),
            Shape::Mesh { triangles, .. } => write!(f, "Mesh({} triangles)", triangles.len()),
        }
    }
}

/// What a wall is made of.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum WallMaterial {
    /// Infinitely stiff: only the sphere's compliance enters `E*` and `G*`.
    Rigid,
    /// Made of a material of the material table.
    Material(MaterialId),
}

/// A prescribed translation of a wall during one stage, relative to where the stage found it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
pub enum Motion {
    /// At rest.
    #[default]
    Fixed,
    /// Constant velocity [m/s].
    Velocity(Vec3),
    /// Piecewise-linear displacement `d(t)` through the points `(t_k, d_k)`, time from the
    /// stage start \[s\], displacement \[m\]; held at the last point after the last time.
    /// With `smooth = s > 0` the motion is the program's moving average over the last
    /// `s` seconds (before the start it stands at `d_0`): each change of speed is spread
    /// over `s` at constant acceleration, so a velocity step (a machine starting, or a
    /// triangle turning back) costs a finite force; the motion lags the points by `s/2`,
    /// ends `s` after the last one, and cuts a triangle's peak short by `|Δv| s / 8`.
    Program {
        /// Increasing times \[s\], first one 0.
        times: Vec<f64>,
        /// Displacement at each time \[m\].
        displacements: Vec<Vec3>,
        /// Averaging window \[s\]; 0 follows the points exactly.
        smooth: f64,
    },
    /// Force-controlled plane (a servo): before every step the wall's speed along its
    /// normal is set to `gain × (F − force)`, capped at `max_speed`, where `F` is its
    /// machine force (compression positive, see `Simulation::machine_force`); it moves
    /// away from the particles while `F` exceeds the target.
    Servo {
        /// Target machine force \[N\], compression positive.
        force: f64,
        /// Speed per newton of force error \[m/(s·N)\].
        gain: f64,
        /// Largest speed \[m/s\].
        max_speed: f64,
    },
    /// Carried by rigid body `b` of the simulation's `Bodies` (its index): each step the
    /// wall takes the body's pose (translation and rotation since the body was built) and
    /// the body feels what the sample pushes on the wall.
    Body(usize),
}

impl Motion {
    /// Displacement and velocity `τ` seconds after the stage start.
    pub fn at(&self, tau: f64) -> (Vec3, Vec3) {
        match self {
            Motion::Fixed => (Vec3::zeros(), Vec3::zeros()),
            Motion::Velocity(v) => (v * tau, *v),
            // The servo's displacement is integrated by the simulation, a body's by the
            // bodies; neither is prescribed.
            Motion::Servo { .. } | Motion::Body(_) => (Vec3::zeros(), Vec3::zeros()),
            Motion::Program {
                times,
                displacements,
                smooth,
            } => {
                if *smooth > 0.0 {
                    // d(τ) = (D(τ) − D(τ − s)) / s with D the program's integral, and
                    // v(τ) = (d_lin(τ) − d_lin(τ − s)) / s.
                    let s = *smooth;
                    let d = (program_integral(times, displacements, tau)
                        - program_integral(times, displacements, tau - s))
                        / s;
                    let v = (program_at(times, displacements, tau).0
                        - program_at(times, displacements, tau - s).0)
                        / s;
                    return (d, v);
                }
                program_at(times, displacements, tau)
            }
        }
    }

    /// When a prescribed motion comes to rest for good \[s from the stage start\]: the last
    /// point of a program (plus its smoothing window); 0 at rest, infinite for a constant
    /// velocity, `None` for motions that are not prescribed.
    pub fn end_time(&self) -> Option<f64> {
        match self {
            Motion::Fixed => Some(0.0),
            Motion::Velocity(_) => Some(f64::INFINITY),
            Motion::Program { times, smooth, .. } => Some(times[times.len() - 1] + smooth),
            Motion::Servo { .. } | Motion::Body(_) => None,
        }
    }
}

/// The piecewise-linear program through `(times, displacements)` at `tau`: displacement
/// and velocity, at `d_0` before the start and at the last point after the last time.
fn program_at(times: &[f64], displacements: &[Vec3], tau: f64) -> (Vec3, Vec3) {
    let last = times.len() - 1;
    if tau >= times[last] {
        return (displacements[last], Vec3::zeros());
    }
    if tau < 0.0 {
        return (displacements[0], Vec3::zeros());
    }
    let k = times.partition_point(|&t| t <= tau).max(1) - 1;
    let span = times[k + 1] - times[k];
    let v = (displacements[k + 1] - displacements[k]) / span;
    (displacements[k] + v * (tau - times[k]), v)
}

/// `∫₀^τ d(t) dt` of the piecewise-linear program (`d_0` before the start, the last point
/// after the last time) \[m·s\]: trapezoids over the whole segments, then the part.
fn program_integral(times: &[f64], displacements: &[Vec3], tau: f64) -> Vec3 {
    if tau <= 0.0 {
        return displacements[0] * tau;
    }
    let mut sum = Vec3::zeros();
    for k in 0..times.len() - 1 {
        let (t0, t1) = (times[k], times[k + 1]);
        if tau <= t0 {
            return sum;
        }
        let end = tau.min(t1);
        let d_end = program_at(times, displacements, end).0;
        sum += (displacements[k] + d_end) * (0.5 * (end - t0));
        if tau <= t1 {
            return sum;
        }
    }
    let last = times.len() - 1;
    sum + displacements[last] * (tau - times[last])
}

/// Contact geometry of a sphere with a wall.
#[derive(Clone, Copy, Debug)]
pub struct WallTouch {
    /// Unit normal from the wall to the sphere centre.
    pub n: Vec3,
    /// Distance from the sphere centre to the wall surface \[m\] (overlap is `R − dist`).
    pub dist: f64,
}

/// A wall with its state.
#[derive(Clone, Debug)]
pub struct Wall {
    /// Name used in the scene and in output column names.
    pub name: String,
    /// Reference geometry.
    pub shape: Shape,
    /// Rigid or of a material.
    pub material: WallMaterial,
    /// Friction override for contacts with this wall (else the particle's material) [-].
    pub friction: Option<f64>,
    /// Restitution override for contacts with this wall (else the particle's material) [-].
    pub restitution: Option<f64>,
    /// Current displacement from the reference geometry \[m\]: a reference point `x`
    /// is now at `R x + offset` (`R` the rotation, identity where `None`).
    pub offset: Vec3,
    /// Current velocity of the anchor ([`Wall::anchor`]) [m/s].
    pub velocity: Vec3,
    /// Current rotation `R` from the reference geometry; `None` for a wall that has never
    /// turned (every wall but one carried by a rigid body), so the plane pass stays as
    /// cheap as it was.
    pub rotation: Option<UnitQuaternion<f64>>,
    /// Angular velocity about the anchor \[rad/s\] (zero unless carried by a body).
    pub spin: Vec3,
    /// Takes part in contacts (false once a stage has removed it, e.g. a mould).
    pub active: bool,
}

impl Wall {
    /// A rigid wall of `shape` named `name` where the scene put it: no offset, at rest,
    /// never turned, active, with the particles' friction and restitution.
    pub fn new(name: impl Into<String>, shape: Shape) -> Wall {
        Wall {
            name: name.into(),
            shape,
            material: WallMaterial::Rigid,
            friction: None,
            restitution: None,
            offset: Vec3::zeros(),
            velocity: Vec3::zeros(),
            rotation: None,
            spin: Vec3::zeros(),
            active: true,
        }
    }

    /// Current point and unit normal (towards the particles) of a plane wall; `None` for
    /// other shapes.
    pub fn plane(&self) -> Option<(Vec3, Vec3)> {
        match self.shape {
            Shape::Plane { point, normal } => Some(match &self.rotation {
                None => (point + self.offset, normal),
                Some(r) => (r * point + self.offset, r * normal),
            }),
            _ => None,
        }
    }

    /// Velocity of the wall's surface at the point `x` [m/s]: the anchor's velocity plus
    /// the spin's part.
    #[inline(always)]
    pub fn velocity_at(&self, x: &Vec3) -> Vec3 {
        if self.rotation.is_none() {
            return self.velocity;
        }
        self.velocity + self.spin.cross(&(x - self.anchor()))
    }

    /// Reference point about which the wall's torque is reported (moves with the wall) \[m\].
    pub fn anchor(&self) -> Vec3 {
        let p = match &self.shape {
            Shape::Plane { point, .. } => *point,
            Shape::Cylinder { base, .. } => *base,
            Shape::Mesh { .. } => Vec3::zeros(),
        };
        match &self.rotation {
            None => p + self.offset,
            Some(r) => r * p + self.offset,
        }
    }

    /// Distance from `x` to the wall surface and the unit normal towards `x`, or `None`
    /// when `x` is outside the wall's extent (beyond a cylinder's ends).
    #[inline(always)]
    pub fn touch(&self, x: &Vec3) -> Option<WallTouch> {
        // Planes, the common case, inline into the wall pass; the rest is a call.
        match (&self.shape, &self.rotation) {
            (Shape::Plane { point, normal }, None) => Some(WallTouch {
                n: *normal,
                dist: ((x - self.offset) - point).dot(normal),
            }),
            (_, None) => self.touch_local(&(x - self.offset)),
            (_, Some(r)) => self.touch_turned(x, r),
        }
    }

    /// [`Wall::touch`] of a turned wall: `x` taken back to the reference geometry, the
    /// normal turned forward.
    #[inline(never)]
    fn touch_turned(&self, x: &Vec3, r: &UnitQuaternion<f64>) -> Option<WallTouch> {
        let local = r.inverse_transform_vector(&(x - self.offset));
        self.touch_local(&local).map(|t| WallTouch {
            n: r * t.n,
            dist: t.dist,
        })
    }

    /// Touch in the reference geometry, `x` relative to the wall's offset.
    #[inline(never)]
    fn touch_local(&self, x: &Vec3) -> Option<WallTouch> {
        let x = *x;
        match &self.shape {
            Shape::Plane { point, normal } => Some(WallTouch {
                n: *normal,
                dist: (x - point).dot(normal),
            }),
            Shape::Cylinder {
                base,
                axis,
                radius,
                length,
                side,
            } => {
                let d = x - base;
                let h = d.dot(axis);
                if h < 0.0 || h > *length {
                    return None;
                }
                let radial = d - axis * h;
                let r = radial.norm();
                if r == 0.0 {
                    return None;
                }
                let out = radial / r;
                Some(match side {
                    CylinderSide::Inside => WallTouch {
                        n: -out,
                        dist: radius - r,
                    },
                    CylinderSide::Outside => WallTouch {
                        n: out,
                        dist: r - radius,
                    },
                })
            }
            Shape::Mesh { mesh, .. } => {
                let p = Point::new(x.x, x.y, x.z);
                let proj = mesh.project_point(&Isometry::identity(), &p, false);
                let d = p - proj.point;
                let dist = d.norm();
                if dist == 0.0 {
                    return None;
                }
                Some(WallTouch {
                    n: Vec3::new(d.x, d.y, d.z) / dist,
                    dist,
                })
            }
        }
    }
}

/// Read an STL file (binary or ASCII) into vertices (merged exactly) and triangles.
pub fn read_stl(path: &std::path::Path) -> Result<(Vec<Vec3>, Vec<[u32; 3]>), String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut raw: Vec<[Vec3; 3]> = Vec::new();
    let binary_len = |b: &[u8]| {
        (b.len() >= 84).then(|| u32::from_le_bytes([b[80], b[81], b[82], b[83]]) as usize)
    };
    match binary_len(&bytes) {
        Some(n) if bytes.len() == 84 + 50 * n => {
            for t in 0..n {
                let base = 84 + 50 * t + 12;
                let f = |k: usize| {
                    let o = base + 4 * k;
                    f32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]) as f64
                };
                raw.push([0, 1, 2].map(|v| Vec3::new(f(3 * v), f(3 * v + 1), f(3 * v + 2))));
            }
        }
        _ => {
            let text = String::from_utf8_lossy(&bytes);
            let mut verts = Vec::new();
            for line in text.lines() {
                let mut w = line.split_whitespace();
                if w.next() == Some("vertex") {
                    let c: Vec<f64> = w.filter_map(|s| s.parse().ok()).collect();
                    if c.len() != 3 {
                        return Err(format!("{}: bad vertex line '{line}'", path.display()));
                    }
                    verts.push(Vec3::new(c[0], c[1], c[2]));
                }
            }
            if verts.is_empty() || verts.len() % 3 != 0 {
                return Err(format!(
                    "{}: not a binary STL and no complete ASCII facets",
                    path.display()
                ));
            }
            for t in verts.chunks(3) {
                raw.push([t[0], t[1], t[2]]);
            }
        }
    }
    // parry3d's mesh build panics on a non-finite vertex: refuse it here, by facet.
    if let Some((t, v)) = raw.iter().enumerate().find_map(|(t, tri)| {
        tri.iter()
            .find(|v| !v.iter().all(|x| x.is_finite()))
            .map(|v| (t, *v))
    }) {
        return Err(format!(
            "{}: facet {t} has a vertex that is not a finite number ({}, {}, {})",
            path.display(),
            v.x,
            v.y,
            v.z
        ));
    }
    let mut vertices: Vec<Vec3> = Vec::new();
    let mut index = std::collections::HashMap::new();
    let mut triangles = Vec::with_capacity(raw.len());
    for tri in raw {
        let ids = tri.map(|v| {
            let key = [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()];
            *index.entry(key).or_insert_with(|| {
                vertices.push(v);
                (vertices.len() - 1) as u32
            })
        });
        triangles.push(ids);
    }
    Ok((vertices, triangles))
}

/// Farthest a mesh vertex may lie from the origin \[m\] (a thousand kilometres: far beyond
/// any granular sample, far within what parry3d's bounding volumes compute safely).
pub const MAX_MESH_EXTENT: f64 = 1e6;

/// Build a parry3d mesh shape from vertices and triangles (at least one; every vertex
/// within [`MAX_MESH_EXTENT`] after scaling).
pub fn make_mesh(
    vertices: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
    scale: f64,
) -> Result<Shape, String> {
    if triangles.is_empty() {
        return Err("the mesh has no triangle".into());
    }
    let vertices: Vec<Vec3> = vertices.into_iter().map(|v| v * scale).collect();
    // parry3d's bounding volumes overflow (and its queries panic) on coordinates near the
    // float range: a wall is refused beyond this distance from the origin.
    if let Some(v) = vertices
        .iter()
        .find(|v| v.norm().is_nan() || v.norm() > MAX_MESH_EXTENT)
    {
        return Err(format!(
            "a vertex at ({:e}, {:e}, {:e}) m after scaling by {scale}, beyond {MAX_MESH_EXTENT:e} m from the origin",
            v.x, v.y, v.z
        ));
    }
    let pts = vertices.iter().map(|v| Point::new(v.x, v.y, v.z)).collect();
    let mesh = TriMesh::new(pts, triangles.clone());
    Ok(Shape::Mesh {
        mesh: Arc::new(mesh),
        vertices,
        triangles,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn program_motion_interpolates_and_holds() {
        let m = Motion::Program {
            times: vec![0.0, 1.0, 3.0],
            displacements: vec![Vec3::zeros(), Vec3::new(0.0, 0.0, 2.0), Vec3::zeros()],
            smooth: 0.0,
        };
        let (d, v) = m.at(0.5);
        assert_eq!((d.z, v.z), (1.0, 2.0));
        let (d, v) = m.at(2.0);
        assert_eq!((d.z, v.z), (1.0, -1.0));
        let (d, v) = m.at(5.0);
        assert_eq!((d.z, v.z), (0.0, 0.0));
    }

    #[test]
    fn a_smoothed_triangle_starts_turns_and_stops_at_constant_acceleration() {
        // Out 10 mm at 0.45 m/s and back, smoothed over 2 ms.
        let (l, v, s) = (0.01, 0.45, 0.002);
        let t1 = l / v;
        let m = Motion::Program {
            times: vec![0.0, t1, 2.0 * t1],
            displacements: vec![Vec3::zeros(), Vec3::new(l, 0.0, 0.0), Vec3::zeros()],
            smooth: s,
        };
        let at = |t: f64| {
            let (d, w) = m.at(t);
            (d.x, w.x)
        };
        let close = |a: f64, b: f64, what: &str| {
            assert!((a - b).abs() <= 1e-12, "{what}: {a} against {b}");
        };
        // Start: from rest at constant acceleration v/s, d = v t²/(2 s).
        close(at(0.0).0, 0.0, "d(0)");
        close(at(0.0).1, 0.0, "v(0)");
        let t = 0.3 * s;
        close(at(t).0, v * t * t / (2.0 * s), "d in the start");
        close(at(t).1, v * t / s, "v in the start");
        // Cruise: the program, s/2 late.
        let t = 0.5 * t1;
        close(at(t).0, v * (t - 0.5 * s), "d cruising");
        close(at(t).1, v, "v cruising");
        // The turn: the peak falls short by |Δv| s / 8 = v s / 4, halfway through it.
        let peak = at(t1 + 0.5 * s);
        close(peak.0, l - v * s / 4.0, "peak");
        close(peak.1, 0.0, "v at the peak");
        // The end: back at rest at the start, s after the last point, and held.
        close(at(2.0 * t1 + s).0, 0.0, "d at the end");
        close(at(2.0 * t1 + s).1, 0.0, "v at the end");
        close(at(2.0 * t1 + 3.0 * s).0, 0.0, "d held");
        assert_eq!(m.end_time(), Some(2.0 * t1 + s));
        // Continuous, with the velocity the rate of the displacement.
        let h = 1e-7;
        let mut tau = 0.0;
        while tau < 2.0 * t1 + s {
            let ((d0, v0), (d1, v1)) = (at(tau), at(tau + h));
            assert!((d1 - d0 - 0.5 * (v0 + v1) * h).abs() <= 1e-13, "at {tau} s");
            // At most the turn's acceleration, 2 v / s.
            assert!(
                (v1 - v0).abs() <= 2.0 * v / s * h * 1.000001 + 1e-12,
                "jump at {tau} s"
            );
            tau += 7.3e-5;
        }
    }

    #[test]
    fn cylinder_inside_distance_is_radius_minus_radial() {
        let w = Wall::new(
            "mould",
            Shape::Cylinder {
                base: Vec3::zeros(),
                axis: Vec3::z(),
                radius: 0.02,
                length: 0.1,
                side: CylinderSide::Inside,
            },
        );
        let t = w.touch(&Vec3::new(0.015, 0.0, 0.05)).unwrap();
        assert!((t.dist - 0.005).abs() < 1e-15);
        assert!((t.n - Vec3::new(-1.0, 0.0, 0.0)).norm() < 1e-15);
        assert!(w.touch(&Vec3::new(0.015, 0.0, 0.2)).is_none());
    }

    #[test]
    fn mesh_square_acts_like_a_plane_inside_its_extent() {
        let v = vec![
            Vec3::new(-1.0, -1.0, 0.0),
            Vec3::new(1.0, -1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(-1.0, 1.0, 0.0),
        ];
        let shape = make_mesh(v, vec![[0, 1, 2], [0, 2, 3]], 1.0).unwrap();
        let w = Wall {
            offset: Vec3::new(0.0, 0.0, 0.5),
            ..Wall::new("m", shape)
        };
        let t = w.touch(&Vec3::new(0.2, 0.3, 0.75)).unwrap();
        assert!((t.dist - 0.25).abs() < 1e-12);
        assert!((t.n - Vec3::z()).norm() < 1e-12);
    }
}
