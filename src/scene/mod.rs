//! Scene files: TOML parsed with serde (`deny_unknown_fields`), command-line overrides,
//! validation with errors that name the file, key, value and what is allowed, and the
//! construction of a ready [`Simulation`].

//!
//! The module is cut by concern: `spec` holds the serde schema, `overrides` the
//! `--set` edits, `validate` the checks, `estimate` the memory a scene needs (refused
//! before anything is allocated when it cannot fit), `generate` the particles, lattices
//! and walls, `stages` what each stage asks of the engine; this file ties them together.

mod estimate;
mod generate;
mod identity;
mod overrides;
mod spec;
mod stages;
mod validate;

pub use crate::engine::timestep::StepChoice;
pub use estimate::{format_bytes, Estimate, Memory, Part, MAX_PARTICLES};
pub use generate::{random_fill, read_xyzr, Region};
pub use overrides::apply_override;
pub use spec::{
    BodyDrive, BodyStageSpec, BoxSpec, CompareSpec, CrosscheckSpec, ExperimentKind, ExperimentSpec,
    InteractionSpec, JointKindName, JointSpecToml, MaterialSpec, MembraneSpec, MembraneStageSpec,
    MotionSpec, NeighborSpec, OutputSpec, ParticleSpec, Peer, RadiusSpec, RigidBodySpec, Role,
    SceneFile, ServoSpec, SphereSpec, StageSpec, StepSpec, TimeSpec, UntilSpec, WallSpec,
    BOX_FACES,
};
pub use stages::{End, PlannedStage, StagePlan};

use crate::engine::material::Material;
use crate::engine::particles::Particles;
use crate::engine::simulation::Simulation;
use crate::engine::timestep::{self, StepRule};
use crate::Vec3;
use std::path::{Path, PathBuf};

/// The scene format version this build reads.
pub const SCENE_VERSION: u32 = 1;

/// A scene error: which file, which key, which value, and what is allowed.
#[derive(Debug, Clone)]
pub struct SceneError {
    /// The scene file.
    pub file: PathBuf,
    /// Dotted key path (`stages.1.duration`), or empty for whole-file errors.
    pub key: String,
    /// The offending value as written, if any.
    pub value: String,
    /// What is allowed or what went wrong.
    pub allowed: String,
}

impl std::fmt::Display for SceneError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.file.display())?;
        if !self.key.is_empty() {
            write!(f, ": key `{}`", self.key)?;
        }
        if !self.value.is_empty() {
            write!(f, " = {}", self.value)?;
        }
        write!(f, ": {}", self.allowed)
    }
}

impl std::error::Error for SceneError {}

/// A validated scene: the parsed file, where it came from, and its resolved TOML text.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The parsed content.
    pub file: SceneFile,
    /// Path it was read from.
    pub path: PathBuf,
    /// The TOML after overrides (stored in the run folder for `--resume`).
    pub resolved: String,
}

fn err(
    file: &Path,
    key: impl Into<String>,
    value: impl std::fmt::Display,
    allowed: impl Into<String>,
) -> SceneError {
    SceneError {
        file: file.to_path_buf(),
        key: key.into(),
        value: value.to_string(),
        allowed: allowed.into(),
    }
}

/// Largest scene file read \[bytes\]: far above any written by hand or by a script (the
/// largest shipped scene is a few kB; particle data goes in `file` entries).
const MAX_SCENE_BYTES: u64 = 16 << 20;

impl Scene {
    /// Read, override and validate a scene file.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Scene, SceneError> {
        let meta = std::fs::metadata(path)
            .map_err(|e| err(path, "", "", format!("cannot read the scene file: {e}")))?;
        if !meta.is_file() {
            return Err(err(
                path,
                "",
                "",
                "not a regular file: a scene is a TOML file",
            ));
        }
        if meta.len() > MAX_SCENE_BYTES {
            return Err(err(
                path,
                "",
                "",
                format!(
                    "{} bytes: a scene is a small TOML file (at most {MAX_SCENE_BYTES} bytes; particle lists go in a `file` entry)",
                    meta.len()
                ),
            ));
        }
        let text = std::fs::read_to_string(path)
            .map_err(|e| err(path, "", "", format!("cannot read the scene file: {e}")))?;
        Scene::from_str(&text, path, overrides)
    }

    /// Parse scene text (as if read from `path`), apply overrides, validate.
    pub fn from_str(text: &str, path: &Path, overrides: &[String]) -> Result<Scene, SceneError> {
        let mut root: toml::Value = toml::from_str::<toml::Table>(text)
            .map(toml::Value::Table)
            .map_err(|e| {
                err(
                    path,
                    "",
                    "",
                    format!("not valid TOML: {}", e.to_string().trim()),
                )
            })?;
        for kv in overrides {
            apply_override(&mut root, path, kv)?;
        }
        let resolved = toml::to_string(&root).map_err(|e| err(path, "", "", e.to_string()))?;
        let de = toml::Deserializer::new(&resolved);
        let file: SceneFile = serde_path_to_error::deserialize(de).map_err(|e| {
            // serde_path_to_error writes `materials[0].young`; keys here are `materials.0.young`.
            let key = e.path().to_string().replace('[', ".").replace(']', "");
            let msg = e.inner().message().to_string();
            err(path, if key == "." { String::new() } else { key }, "", msg)
        })?;
        let scene = Scene {
            file,
            path: path.to_path_buf(),
            resolved,
        };
        scene.validate()?;
        Ok(scene)
    }

    /// Scene name: the `name` key or the file stem.
    pub fn name(&self) -> String {
        self.file.name.clone().unwrap_or_else(|| {
            self.path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "scene".into())
        })
    }

    fn e(
        &self,
        key: impl Into<String>,
        value: impl std::fmt::Display,
        allowed: impl Into<String>,
    ) -> SceneError {
        err(&self.path, key, value, allowed)
    }

    fn material_index(&self, key: String, name: &str) -> Result<usize, SceneError> {
        self.file
            .materials
            .iter()
            .position(|m| m.name == name)
            .ok_or_else(|| {
                let names: Vec<&str> = self
                    .file
                    .materials
                    .iter()
                    .map(|m| m.name.as_str())
                    .collect();
                self.e(
                    key,
                    format!("\"{name}\""),
                    format!("unknown material; defined: {names:?}"),
                )
            })
    }

    /// The material table.
    pub fn materials(&self) -> Vec<Material> {
        self.file
            .materials
            .iter()
            .map(|m| Material {
                name: m.name.clone(),
                young: m.young,
                poisson: m.poisson,
                density: m.density,
                friction: m.friction,
                restitution: m.restitution,
                rolling_friction: m.rolling_friction,
            })
            .collect()
    }

    fn relative(&self, p: &str) -> PathBuf {
        let p = Path::new(p);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.path.parent().unwrap_or(Path::new(".")).join(p)
        }
    }

    /// The step rule of `[time]`.
    fn step_rule(&self) -> StepRule {
        match &self.file.time.step {
            StepSpec::Fixed(dt) => StepRule::Fixed(*dt),
            StepSpec::Auto(_) => StepRule::Auto {
                safety: self.file.time.safety,
            },
        }
    }

    /// Verlet skin: the scene value or 0.1 × the mean diameter.
    pub fn skin(&self, particles: &Particles) -> f64 {
        self.file.neighbor.skin.unwrap_or_else(|| {
            let mean = particles.radius.iter().sum::<f64>() / particles.len().max(1) as f64;
            0.2 * mean
        })
    }

    /// The `output.probes` of a scene of `particles` particles.
    pub fn probes(
        &self,
        particles: usize,
    ) -> Result<Vec<crate::output::probes::Probe>, SceneError> {
        let walls = self.wall_names();
        self.file
            .output
            .probes
            .iter()
            .enumerate()
            .map(|(k, p)| {
                crate::output::probes::parse(p, &walls, particles).map_err(|allowed| {
                    self.e(format!("output.probes.{k}"), format!("\"{p}\""), allowed)
                })
            })
            .collect()
    }

    /// Build the simulation and report the step chosen. A scene that cannot fit in memory
    /// ([`Scene::check_memory`]) is refused before anything is generated.
    pub fn build(&self) -> Result<(Simulation, StepChoice), SceneError> {
        self.check_memory()?;
        let (mut particles, lattices, prescribed) = self.generate()?;
        if particles.is_empty() {
            return Err(self.e(
                "particles",
                "0 spheres",
                "at least one sphere or membrane node: the [[particles]] entries generate none",
            ));
        }
        particles.sort_spatially();
        let materials = self.materials();
        let walls = self.walls()?;
        let f = self.file.time.mass_scale;
        if f != 1.0 {
            for i in 0..particles.len() {
                particles.mass[i] *= f;
                particles.inertia[i] *= f;
            }
        }
        let params: Vec<_> = self.file.membranes.iter().map(|m| m.params()).collect();
        let sleeves: Vec<_> = params.iter().zip(&lattices).collect();
        let choice = timestep::choose(&particles, &materials, f, self.step_rule(), &sleeves);
        self.check_step_counts(choice.dt)?;
        let mut overrides = Vec::new();
        for (k, it) in self.file.interactions.iter().enumerate() {
            let a =
                self.material_index(format!("interactions.{k}.materials.0"), &it.materials[0])?;
            let b =
                self.material_index(format!("interactions.{k}.materials.1"), &it.materials[1])?;
            overrides.push(((a, b), (it.friction, it.restitution, it.rolling_friction)));
        }
        self.probes(particles.len())?;
        let skin = self.skin(&particles);
        let mut sim = Simulation::new(
            particles,
            materials,
            &overrides,
            walls,
            Vec3::from(self.file.gravity),
            choice.dt,
            self.file.contact,
            skin,
        );
        sim.set_limits(self.file.limits);
        if !prescribed.is_empty() {
            sim.prescribe(prescribed);
        }
        let grains = sim
            .particles
            .kind
            .iter()
            .filter(|k| **k == crate::engine::particles::ParticleKind::Grain)
            .count();
        let slot = sim.particles.index_of_ids();
        let mut first = grains;
        for ((m, p), lat) in self.file.membranes.iter().zip(&params).zip(&lattices) {
            let n = lat.nodes.len();
            let slots: Vec<u32> = (first..first + n).map(|id| slot[id] as u32).collect();
            let mut ms = crate::engine::sleeve::Sleeve::new(p, lat, slots);
            if let Some([a, b]) = &m.clamp_to {
                let wall = |n: &String| {
                    self.wall_names()
                        .iter()
                        .position(|w| w == n)
                        .expect("validated")
                };
                ms.clamp_walls = Some([wall(a), wall(b)]);
            }
            sim.add_membrane(ms);
            first += n;
        }
        if !self.file.bodies.is_empty() {
            let bodies = crate::engine::bodies::Bodies::with_pushers(
                self.body_specs(),
                self.joint_specs(),
                self.pusher_specs(),
                choice.dt,
                Vec3::from(self.file.gravity),
            )
            .map_err(|e| self.e("bodies", "", e))?;
            sim.add_bodies(bodies);
        }
        let scale = self.insert_scale();
        if scale != 1.0 {
            let full = sim.particles.radius.clone();
            sim.set_full_radii(full, scale);
        }
        Ok((sim, choice))
    }
}

impl Scene {
    /// The `[[bodies]]` as the engine's [`crate::engine::bodies::BodySpec`]s.
    fn body_specs(&self) -> Vec<crate::engine::bodies::BodySpec> {
        use crate::engine::bodies::{BodySpec, Drive};
        self.file
            .bodies
            .iter()
            .map(|b| BodySpec {
                name: b.name.clone(),
                mass: b.mass,
                inertia: b.inertia.into(),
                centre: b.centre.into(),
                drive: match b.drive {
                    BodyDrive::Free => Drive::Free,
                    BodyDrive::Fixed => Drive::Fixed,
                },
            })
            .collect()
    }

    /// Index of the `[[bodies]]` entry named `name` (validated to exist).
    fn body_index(&self, name: &str) -> usize {
        self.file
            .bodies
            .iter()
            .position(|b| b.name == name)
            .expect("validated")
    }

    /// The `[[pushers]]` as the engine's [`crate::engine::bodies::PusherSpec`]s.
    fn pusher_specs(&self) -> Vec<crate::engine::bodies::PusherSpec> {
        let body = |n: &String| self.body_index(n);
        self.file
            .pushers
            .iter()
            .map(|p| crate::engine::bodies::PusherSpec {
                name: p.name.clone(),
                a: body(&p.bodies[0]),
                b: body(&p.bodies[1]),
                face: p.face.into(),
                normal: Vec3::from(p.normal).normalize(),
                point: p.point.into(),
                stiffness: p.stiffness,
                damping: p.damping,
            })
            .collect()
    }

    /// The `[[joints]]` as the engine's [`crate::engine::bodies::JointSpec`]s
    /// (validated: bodies named, anchors and axes given where the kind needs them).
    fn joint_specs(&self) -> Vec<crate::engine::bodies::JointSpec> {
        use crate::engine::bodies::{JointKind, JointSpec, JointSpring};
        let body = |n: &String| self.body_index(n);
        self.file
            .joints
            .iter()
            .map(|j| {
                let axis = || Vec3::from(j.axis.expect("validated")).normalize();
                let [a, b] = match (j.anchor, j.anchors) {
                    (_, Some([a, b])) => [Vec3::from(a), Vec3::from(b)],
                    (Some(a), None) => [Vec3::from(a); 2],
                    (None, None) => unreachable!("validated"),
                };
                JointSpec {
                    name: j.name.clone(),
                    a: body(&j.bodies[0]),
                    b: body(&j.bodies[1]),
                    kind: match j.kind {
                        JointKindName::Fixed => JointKind::Fixed,
                        JointKindName::Spherical => JointKind::Spherical,
                        JointKindName::Revolute => JointKind::Revolute { axis: axis() },
                        JointKindName::Prismatic => JointKind::Prismatic { axis: axis() },
                        JointKindName::Spring => JointKind::Spring {
                            rest: j.rest.unwrap_or((a - b).norm()),
                        },
                    },
                    anchor_a: a,
                    anchor_b: b,
                    spring: j.stiffness.map(|stiffness| JointSpring {
                        stiffness,
                        damping: j.damping,
                    }),
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::walls::Motion;

    /// The smallest valid scene of these tests: POM, a list of `spheres`, the `walls`
    /// entries, and one stage `s` of one step followed by `stage` (its sub-tables).
    fn minimal(spheres: &str, walls: &str, stage: &str) -> String {
        format!(
            r#"
version = 1
[[materials]]
name = "pom"
young = 2.9e9
poisson = 0.35
density = 1410.0
[[particles]]
kind = "list"
material = "pom"
spheres = {spheres}
{walls}
[[stages]]
name = "s"
steps = 1
{stage}"#
        )
    }

    /// One sphere in a 20 × 40 × 60 mm box `b` open at the top, whose floor rises.
    fn box_scene() -> String {
        minimal(
            "[{ pos = [0.01, 0.02, 0.03], radius = 0.001 }]",
            r#"[[walls]]
kind = "box"
name = "b"
min = [0.0, 0.0, 0.0]
max = [0.02, 0.04, 0.06]
open = ["zhi"]"#,
            "[stages.walls.b_zlo]\nvelocity = [0.0, 0.0, 0.1]\n",
        )
    }

    #[test]
    fn box_builds_inward_planes_named_by_face() {
        let scene = Scene::from_str(&box_scene(), Path::new("box.toml"), &[]).unwrap();
        let walls = scene.walls().unwrap();
        let names: Vec<&str> = walls.iter().map(|w| w.name.as_str()).collect();
        assert_eq!(names, ["b_xlo", "b_xhi", "b_ylo", "b_yhi", "b_zlo"]);
        // The sphere centre is 10 mm from both x faces, 20 mm from both y faces and
        // 30 mm from the floor: each plane's distance must say so, towards the inside.
        let x = Vec3::new(0.01, 0.02, 0.03);
        let d: Vec<f64> = walls.iter().map(|w| w.touch(&x).unwrap().dist).collect();
        for (got, want) in d.iter().zip([0.01, 0.01, 0.02, 0.02, 0.03]) {
            assert!((got - want).abs() < 1e-15, "{d:?}");
        }
        let motions = scene.stage_motions(0);
        assert_eq!(motions[4], Motion::Velocity(Vec3::new(0.0, 0.0, 0.1)));
        assert_eq!(motions[0], Motion::Fixed);
    }

    #[test]
    fn box_with_an_unknown_face_names_the_key() {
        let bad = box_scene().replace("open = [\"zhi\"]", "open = [\"top\"]");
        let e = Scene::from_str(&bad, Path::new("box.toml"), &[]).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("box.toml: key `walls.0.open.0` = \"top\""),
            "{msg}"
        );
        assert!(msg.contains("xlo"), "{msg}");
    }
}
