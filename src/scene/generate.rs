//! What a scene generates: the particles (lists, lattices, random fills, files), the
//! membranes' node lattices, and the walls.

use super::{MembraneSpec, ParticleSpec, RadiusSpec, Scene, SceneError, WallSpec, BOX_FACES};
use crate::engine::membrane::Lattice;
use crate::engine::particles::{MaterialId, ParticleId, Particles};
use crate::engine::rng::Rng;
use crate::engine::walls::{make_mesh, read_stl, Shape, Wall, WallMaterial};
use crate::Vec3;
use std::path::Path;

impl Scene {
    /// Generate the particles of every `[[particles]]` entry, in order.
    pub fn particles(&self) -> Result<Particles, SceneError> {
        self.generate().map(|(particles, ..)| particles)
    }

    /// The particles of every `[[particles]]` entry, then the nodes of every membrane,
    /// with the membranes' lattices (built once: their spacing defaults to the smallest
    /// grain radius, which is known only here) and the ids of the listed spheres whose
    /// motion is prescribed (`prescribed = true`).
    pub(super) fn generate(
        &self,
    ) -> Result<(Particles, Vec<Lattice>, Vec<ParticleId>), SceneError> {
        let mats = self.materials();
        let mut out = Particles::default();
        let mut prescribed = Vec::new();
        for (k, spec) in self.file.particles.iter().enumerate() {
            let key = |s: &str| format!("particles.{k}.{s}");
            let (mat_name, spheres): (&String, Vec<(Vec3, Vec3, Vec3, f64)>) = match spec {
                ParticleSpec::List { material, spheres } => (
                    material,
                    spheres
                        .iter()
                        .map(|s| (s.pos.into(), s.vel.into(), s.omega.into(), s.radius))
                        .collect(),
                ),
                ParticleSpec::Lattice {
                    material,
                    origin,
                    spacing,
                    count,
                    radius,
                    vel,
                } => {
                    let mut v = Vec::new();
                    for z in 0..count[2] {
                        for y in 0..count[1] {
                            for x in 0..count[0] {
                                let p = Vec3::from(*origin)
                                    + Vec3::new(
                                        x as f64 * spacing[0],
                                        y as f64 * spacing[1],
                                        z as f64 * spacing[2],
                                    );
                                v.push((p, Vec3::from(*vel), Vec3::zeros(), *radius));
                            }
                        }
                    }
                    (material, v)
                }
                ParticleSpec::RandomBox {
                    material,
                    count,
                    packing,
                    insert_scale,
                    radius,
                    seed,
                    ..
                }
                | ParticleSpec::RandomCylinder {
                    material,
                    count,
                    packing,
                    insert_scale,
                    radius,
                    seed,
                    ..
                } => {
                    let region = spec.fill_region().expect("a random fill has a region");
                    let n = fill_count(&region, *count, *packing, radius);
                    (
                        material,
                        self.fill(&region, n, radius, *insert_scale, *seed, &key("count"))?,
                    )
                }
                ParticleSpec::File { material, path } => {
                    let full = self.relative(path);
                    let s = read_xyzr(&full)
                        .map_err(|m| self.e(key("path"), format!("\"{path}\""), m))?;
                    (
                        material,
                        s.into_iter()
                            .map(|(p, r)| (p, Vec3::zeros(), Vec3::zeros(), r))
                            .collect(),
                    )
                }
            };
            let mi = self.material_index(key("material"), mat_name)?;
            let first = out.len();
            for (p, v, w, r) in spheres {
                out.push_sphere(p, v, w, r, mats[mi].density, MaterialId(mi as u32));
            }
            if let ParticleSpec::List { spheres: list, .. } = spec {
                let held = list.iter().enumerate().filter(|(_, s)| s.prescribed);
                prescribed.extend(held.map(|(q, _)| ParticleId((first + q) as u32)));
            }
        }
        // Only grains are in `out` so far: this is the smallest grain radius.
        let r_grain = out.radius.iter().cloned().fold(f64::INFINITY, f64::min);
        let mut lattices = Vec::with_capacity(self.file.membranes.len());
        for (k, m) in self.file.membranes.iter().enumerate() {
            let lat = self.lattice(m, r_grain);
            let mi = self.material_index(format!("membranes.{k}.material"), &m.material)?;
            // The sleeve's contacts are told from the grains' by material (their overlap
            // bound, limits.max_overlap_ratio_membrane): a shared one would loosen the
            // grain–grain bound too.
            if out.material.iter().any(|g| g.0 as usize == mi) {
                return Err(self.e(
                    format!("membranes.{k}.material"),
                    format!("\"{}\"", m.material),
                    "a material of its own: grains use this one, and contacts of a membrane's material get limits.max_overlap_ratio_membrane",
                ));
            }
            for (x, a) in lat.nodes.iter().zip(lat.node_areas()) {
                out.push_node(
                    *x,
                    0.5 * lat.side,
                    m.density * m.thickness * a,
                    MaterialId(mi as u32),
                );
            }
            lattices.push(lat);
        }
        Ok((out, lattices, prescribed))
    }

    /// The lattice of membrane `m` (spacing: its own, else the smallest grain radius `r_grain`).
    pub fn lattice(&self, m: &MembraneSpec, r_grain: f64) -> Lattice {
        let spacing = m
            .spacing
            .unwrap_or(if r_grain.is_finite() { r_grain } else { 1.5e-3 });
        crate::engine::membrane::Lattice::cylinder(Vec3::from(m.base), m.radius, m.length, spacing)
    }

    /// Random fill of `region` as resting spheres `(pos, vel, omega, full radius)`,
    /// inserted without overlap at `scale ×` their radius; errors name `key`.
    fn fill(
        &self,
        region: &Region,
        count: u32,
        radius: &RadiusSpec,
        scale: f64,
        seed: Option<u64>,
        key: &str,
    ) -> Result<Vec<(Vec3, Vec3, Vec3, f64)>, SceneError> {
        let scaled = match radius {
            RadiusSpec::Fixed(r) => RadiusSpec::Fixed(r * scale),
            RadiusSpec::Uniform { min, max } => RadiusSpec::Uniform {
                min: min * scale,
                max: max * scale,
            },
        };
        let spheres = random_fill(
            region,
            count as usize,
            &scaled,
            seed.unwrap_or(self.file.seed),
        )
        .map_err(|m| self.e(key, count, m))?;
        Ok(spheres
            .into_iter()
            .map(|(p, r)| (p, Vec3::zeros(), Vec3::zeros(), r / scale))
            .collect())
    }

    /// Build the walls.
    pub fn walls(&self) -> Result<Vec<Wall>, SceneError> {
        let mut out = Vec::new();
        for (k, spec) in self.file.walls.iter().enumerate() {
            let wall_material = |m: &str| -> Result<WallMaterial, SceneError> {
                if m == "rigid" {
                    Ok(WallMaterial::Rigid)
                } else {
                    Ok(WallMaterial::Material(MaterialId(
                        self.material_index(format!("walls.{k}.material"), m)? as u32,
                    )))
                }
            };
            let surface = spec.surface();
            let wall = |name: String, shape: Shape| -> Result<Wall, SceneError> {
                Ok(Wall {
                    material: wall_material(surface.material)?,
                    friction: surface.friction,
                    restitution: surface.restitution,
                    ..Wall::new(name, shape)
                })
            };
            let shape = match spec {
                WallSpec::Box { min, max, open, .. } => {
                    let (lo, hi) = (Vec3::from(*min), Vec3::from(*max));
                    for (q, face) in BOX_FACES.iter().enumerate() {
                        if open.iter().any(|o| o == face) {
                            continue;
                        }
                        let axis = q / 2;
                        let upper = q % 2 == 1;
                        let mut normal = Vec3::zeros();
                        normal[axis] = if upper { -1.0 } else { 1.0 };
                        let shape = Shape::Plane {
                            point: if upper { hi } else { lo },
                            normal,
                        };
                        out.push(wall(format!("{}_{face}", surface.name), shape)?);
                    }
                    continue;
                }
                WallSpec::Plane { point, normal, .. } => Shape::Plane {
                    point: (*point).into(),
                    normal: Vec3::from(*normal).normalize(),
                },
                WallSpec::Cylinder {
                    base,
                    axis,
                    radius,
                    length,
                    contact,
                    ..
                } => Shape::Cylinder {
                    base: (*base).into(),
                    axis: Vec3::from(*axis).normalize(),
                    radius: *radius,
                    length: *length,
                    side: *contact,
                },
                WallSpec::Mesh { path, scale, .. } => {
                    let full = self.relative(path);
                    let (v, t) = read_stl(&full)
                        .map_err(|m| self.e(format!("walls.{k}.path"), format!("\"{path}\""), m))?;
                    make_mesh(v, t, *scale)
                        .map_err(|m| self.e(format!("walls.{k}.path"), format!("\"{path}\""), m))?
                }
            };
            out.push(wall(surface.name.to_string(), shape)?);
        }
        Ok(out)
    }

    /// Names of every wall, in build order (a box gives its faces).
    pub fn wall_names(&self) -> Vec<String> {
        self.file.walls.iter().flat_map(|w| w.names()).collect()
    }

    /// Names of the plane walls (planes and box faces), in build order.
    pub fn plane_names(&self) -> Vec<String> {
        self.file
            .walls
            .iter()
            .filter(|w| matches!(w, WallSpec::Plane { .. } | WallSpec::Box { .. }))
            .flat_map(|w| w.names())
            .collect()
    }

    /// The `[experiment]` parts by index: the membrane and the bottom and top platens
    /// (wall indices); `None` without the table. Call on a validated scene.
    pub fn experiment_parts(&self) -> Option<(usize, [usize; 2])> {
        let x = self.file.experiment.as_ref()?;
        let platens = x.platens.as_ref()?;
        let walls = self.wall_names();
        let wall = |n: &String| walls.iter().position(|w| w == n).expect("validated");
        let membrane = self
            .file
            .membranes
            .iter()
            .position(|m| m.name == x.membrane)
            .expect("validated");
        Some((membrane, [wall(&platens[0]), wall(&platens[1])]))
    }

    /// The `[experiment]` parts of an absorber by index: the actuator's pusher, the
    /// plate's body, the joint if named, and the membrane; `None` unless the table names
    /// an absorber. Call on a validated scene.
    pub fn absorber_parts(&self) -> Option<(usize, usize, Option<usize>, usize)> {
        let x = self.file.experiment.as_ref()?;
        if x.kind != super::ExperimentKind::Absorber {
            return None;
        }
        let f = &self.file;
        let pusher = f
            .pushers
            .iter()
            .position(|p| Some(&p.name) == x.actuator.as_ref())
            .expect("validated");
        let plate = f
            .bodies
            .iter()
            .position(|b| Some(&b.name) == x.plate.as_ref())
            .expect("validated");
        let joint = x.joint.as_ref().map(|n| {
            f.joints
                .iter()
                .position(|j| &j.name == n)
                .expect("validated")
        });
        let membrane = f
            .membranes
            .iter()
            .position(|m| m.name == x.membrane)
            .expect("validated");
        Some((pusher, plate, joint, membrane))
    }

    /// The scale at which generated grains are inserted (1 unless a random fill asks for
    /// `insert_scale`; validation makes all generators agree).
    pub fn insert_scale(&self) -> f64 {
        self.file
            .particles
            .iter()
            .find_map(|p| match p {
                ParticleSpec::RandomBox { insert_scale, .. }
                | ParticleSpec::RandomCylinder { insert_scale, .. } => {
                    (*insert_scale != 1.0).then_some(*insert_scale)
                }
                _ => None,
            })
            .unwrap_or(1.0)
    }
}

/// Spheres of a random fill: `count`, or `packing × V / mean sphere volume` (mean of
/// `r³` over the uniform radius distribution), [`fill_target`] as a `u32`.
fn fill_count(
    region: &Region,
    count: Option<u32>,
    packing: Option<f64>,
    radius: &RadiusSpec,
) -> u32 {
    fill_target(region, count, packing, radius) as u32
}

/// The spheres a random fill asks for, as a whole number in `f64` (the memory estimate
/// reads it before the fill; a packing of tiny spheres in a large region may ask for more
/// than a `u32` holds).
impl ParticleSpec {
    /// The region a random fill fills (`None` for a list, a lattice or a file).
    pub fn fill_region(&self) -> Option<Region> {
        match self {
            ParticleSpec::RandomBox { min, max, .. } => Some(Region::Box {
                min: (*min).into(),
                max: (*max).into(),
            }),
            ParticleSpec::RandomCylinder {
                base,
                cylinder_radius,
                length,
                ..
            } => Some(Region::Cylinder {
                base: (*base).into(),
                radius: *cylinder_radius,
                length: *length,
            }),
            _ => None,
        }
    }
}

pub(super) fn fill_target(
    region: &Region,
    count: Option<u32>,
    packing: Option<f64>,
    radius: &RadiusSpec,
) -> f64 {
    if let Some(c) = count {
        return c as f64;
    }
    let phi = packing.unwrap_or(0.0);
    let mean_r3 = match radius {
        RadiusSpec::Fixed(r) => r.powi(3),
        RadiusSpec::Uniform { min, max } if max > min => {
            (max.powi(4) - min.powi(4)) / (4.0 * (max - min))
        }
        RadiusSpec::Uniform { min, .. } => min.powi(3),
    };
    let v = 4.0 / 3.0 * std::f64::consts::PI * mean_r3;
    (phi * region.volume() / v).round()
}

impl Region {
    /// Volume \[m³\].
    pub fn volume(&self) -> f64 {
        match self {
            Region::Box { min, max } => (max - min).product(),
            Region::Cylinder { radius, length, .. } => {
                std::f64::consts::PI * radius * radius * length
            }
        }
    }
}

/// A region for random fills.
pub enum Region {
    /// Axis-aligned box.
    Box {
        /// Lower corner \[m\].
        min: Vec3,
        /// Upper corner \[m\].
        max: Vec3,
    },
    /// Cylinder along z.
    Cylinder {
        /// Centre of the bottom face \[m\].
        base: Vec3,
        /// Radius \[m\].
        radius: f64,
        /// Length \[m\].
        length: f64,
    },
}

/// Seeded random sequential insertion of non-overlapping spheres, fully inside `region`.
/// Overlap checks use a kiddo kd-tree, which takes insertions as the fill grows.
pub fn random_fill(
    region: &Region,
    count: usize,
    radius: &RadiusSpec,
    seed: u64,
) -> Result<Vec<(Vec3, f64)>, String> {
    use kiddo::float::{distance::SquaredEuclidean, kdtree::KdTree};
    let mut rng = Rng::new(seed);
    let (rmin, rmax) = match radius {
        RadiusSpec::Fixed(r) => (*r, *r),
        RadiusSpec::Uniform { min, max } => (*min, *max),
    };
    let mut tree: KdTree<f64, u64, 3, 32, u32> = KdTree::with_capacity(count.max(1));
    let mut out: Vec<(Vec3, f64)> = Vec::with_capacity(count);
    let max_attempts = 1000 * count as u64 + 10_000;
    let mut attempts = 0u64;
    while out.len() < count {
        attempts += 1;
        if attempts > max_attempts {
            let vol = region.volume();
            let solid: f64 = out
                .iter()
                .map(|(_, r)| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3))
                .sum();
            return Err(format!(
                "only {} of {count} spheres fit after {max_attempts} random tries (packing {:.3}); random insertion \
                 stalls near 0.3–0.4: enlarge the region or insert fewer and compact in a stage",
                out.len(),
                solid / vol
            ));
        }
        let r = rng.range(rmin, rmax);
        let p = match region {
            Region::Box { min, max } => {
                if (0..3).any(|k| max[k] - min[k] < 2.0 * r) {
                    return Err(format!("the box is narrower than one sphere of radius {r}"));
                }
                Vec3::new(
                    rng.range(min.x + r, max.x - r),
                    rng.range(min.y + r, max.y - r),
                    rng.range(min.z + r, max.z - r),
                )
            }
            Region::Cylinder {
                base,
                radius,
                length,
            } => {
                let reach = radius - r;
                if reach <= 0.0 || *length < 2.0 * r {
                    return Err(format!(
                        "the cylinder is narrower than one sphere of radius {r}"
                    ));
                }
                let (x, y) = loop {
                    let x = rng.range(-reach, reach);
                    let y = rng.range(-reach, reach);
                    if x * x + y * y <= reach * reach {
                        break (x, y);
                    }
                };
                base + Vec3::new(x, y, rng.range(r, length - r))
            }
        };
        let reach = r + rmax;
        let clash = tree
            .within_unsorted::<SquaredEuclidean>(&[p.x, p.y, p.z], reach * reach)
            .iter()
            .any(|nb| {
                let (q, rq) = out[nb.item as usize];
                (p - q).norm_squared() < (r + rq) * (r + rq)
            });
        if !clash {
            tree.add(&[p.x, p.y, p.z], out.len() as u64);
            out.push((p, r));
        }
    }
    Ok(out)
}

/// Read `x y z radius` rows (spaces or commas, `#` comments) from a text file.
pub fn read_xyzr(path: &Path) -> Result<Vec<(Vec3, f64)>, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let v: Result<Vec<f64>, _> = line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|s| !s.is_empty())
            .map(str::parse)
            .collect();
        match v {
            // The radius in the range a scene's radii have (validate.rs `length`).
            Ok(v) if v.len() == 4 && v.iter().all(|x| x.is_finite()) && (1e-9..=1e3).contains(&v[3]) => {
                out.push((Vec3::new(v[0], v[1], v[2]), v[3]))
            }
            _ => {
                return Err(format!(
                "{} line {}: expected four numbers `x y z radius` with a radius in [1e-9, 1e3] m, got '{line}'",
                path.display(),
                n + 1
            ))
            }
        }
    }
    if out.is_empty() {
        return Err(format!("{}: no particle rows", path.display()));
    }
    Ok(out)
}
