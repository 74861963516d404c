//! The scene file's schema: every `*Spec` table and entry as serde reads it
//! (`deny_unknown_fields`), with the defaults and their reasons, units on every field.

use crate::engine::contact::ContactOptions;
use crate::engine::simulation::Limits;
use crate::engine::sleeve::{ClampRadial, SleeveParams, SpringLaw};
use crate::engine::walls::CylinderSide;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The time step: a number of seconds, or `"auto"`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum StepSpec {
    /// Fixed step \[s\].
    Fixed(f64),
    /// `"auto"`: `safety × ` the smallest Rayleigh time.
    Auto(String),
}

/// `[time]` table.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimeSpec {
    /// Step \[s\] or `"auto"`. Default `"auto"`.
    pub step: StepSpec,
    /// Fraction of the Rayleigh time used by `"auto"`. Default 0.2 (docs/PHYSICS.md §2; the
    /// Rayleigh wave carries ~all contact energy, 0.2 keeps ≥ 20 steps per contact).
    pub safety: f64,
    /// Mass scaling factor `f` for quasi-static runs: every mass and moment of inertia is
    /// multiplied by `f`, so the automatic step grows by `√f`. Default 1 (off): inertia is
    /// real. With `f > 1` inertial forces are `f` times too large; keep the inertial
    /// number (reported in `stress_strain.csv`, computed with the scaled density) ≲ 1e-3.
    pub mass_scale: f64,
}

impl Default for TimeSpec {
    fn default() -> Self {
        TimeSpec {
            step: StepSpec::Auto("auto".into()),
            safety: 0.2,
            mass_scale: 1.0,
        }
    }
}

/// `[neighbor]` table.
#[derive(Clone, Debug, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct NeighborSpec {
    /// Verlet skin \[m\]. Default 0.1 × the mean diameter: a dense bed then lists ~7
    /// partners a sphere and rebuilds rarely; see `benches/README.md` for the trade-off.
    pub skin: Option<f64>,
}

/// A `[[materials]]` entry.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    /// Name referred to by particles and walls.
    pub name: String,
    /// Young's modulus \[Pa\].
    pub young: f64,
    /// Poisson ratio [-].
    pub poisson: f64,
    /// Density [kg/m³].
    pub density: f64,
    /// Friction coefficient [-]. Default 0.3 (dry POM–POM, docs/PHYSICS.md §1).
    #[serde(default = "default_friction")]
    pub friction: f64,
    /// Restitution [-]. Default 0.5 (docs/PHYSICS.md §1).
    #[serde(default = "default_restitution")]
    pub restitution: f64,
    /// Rolling friction [-]. Default 0 (smooth spheres).
    #[serde(default)]
    pub rolling_friction: f64,
}

fn default_friction() -> f64 {
    0.3
}
fn default_restitution() -> f64 {
    0.5
}
fn default_one() -> f64 {
    1.0
}
fn default_rigid() -> String {
    "rigid".into()
}

/// An `[[interactions]]` entry: pair values instead of the mean of the two materials.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InteractionSpec {
    /// The two material names (a list, so that any other count gets the scene's error
    /// rather than serde's silent truncation).
    pub materials: Vec<String>,
    /// Friction [-].
    pub friction: f64,
    /// Restitution [-].
    pub restitution: f64,
    /// Rolling friction [-].
    #[serde(default)]
    pub rolling_friction: f64,
}

/// One explicit sphere.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereSpec {
    /// Centre \[m\].
    pub pos: [f64; 3],
    /// Radius \[m\].
    pub radius: f64,
    /// Velocity [m/s].
    #[serde(default)]
    pub vel: [f64; 3],
    /// Angular velocity [rad/s].
    #[serde(default)]
    pub omega: [f64; 3],
    /// Keep `vel` and `omega` for the whole run (a prescribed motion): the contacts act on
    /// the sphere (probes read their force and torque) but do not move it. Default `false`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub prescribed: bool,
}

/// Radii of generated spheres: one value, or uniform between `min` and `max`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(untagged)]
pub enum RadiusSpec {
    /// Every sphere the same \[m\].
    Fixed(f64),
    /// Uniform in `[min, max]` \[m\].
    Uniform {
        /// Smallest radius \[m\].
        min: f64,
        /// Largest radius \[m\].
        max: f64,
    },
}

/// A `[[particles]]` entry.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ParticleSpec {
    /// Explicit spheres.
    List {
        /// Material name.
        material: String,
        /// The spheres.
        spheres: Vec<SphereSpec>,
    },
    /// A simple cubic lattice of `count[0] × count[1] × count[2]` spheres.
    Lattice {
        /// Material name.
        material: String,
        /// Centre of the first sphere \[m\].
        origin: [f64; 3],
        /// Centre-to-centre spacing along x, y, z \[m\].
        spacing: [f64; 3],
        /// Number along x, y, z.
        count: [u32; 3],
        /// Radius \[m\].
        radius: f64,
        /// Initial velocity of all [m/s].
        #[serde(default)]
        vel: [f64; 3],
    },
    /// Seeded random, non-overlapping fill of an axis-aligned box.
    RandomBox {
        /// Material name.
        material: String,
        /// Number of spheres (or give `packing`).
        count: Option<u32>,
        /// Packing fraction of the full-size spheres in the region, instead of `count`:
        /// `count = round(packing × V / mean sphere volume)`.
        packing: Option<f64>,
        /// Insert the spheres at this fraction of their radius (default 1); a stage with
        /// `radius_scale = 1` grows them to full size (dense preparation).
        #[serde(default = "default_one")]
        insert_scale: f64,
        /// Lower corner \[m\].
        min: [f64; 3],
        /// Upper corner \[m\].
        max: [f64; 3],
        /// Radii.
        radius: RadiusSpec,
        /// Seed (default: the scene seed).
        seed: Option<u64>,
    },
    /// Seeded random, non-overlapping fill of a cylinder along z.
    RandomCylinder {
        /// Material name.
        material: String,
        /// Number of spheres (or give `packing`).
        count: Option<u32>,
        /// Packing fraction of the full-size spheres in the cylinder, instead of `count`:
        /// `count = round(packing × V / mean sphere volume)`.
        packing: Option<f64>,
        /// Insert the spheres at this fraction of their radius (default 1); a stage with
        /// `radius_scale = 1` grows them to full size (dense preparation).
        #[serde(default = "default_one")]
        insert_scale: f64,
        /// Centre of the bottom face \[m\].
        base: [f64; 3],
        /// Cylinder radius \[m\].
        cylinder_radius: f64,
        /// Cylinder length along z \[m\].
        length: f64,
        /// Radii.
        radius: RadiusSpec,
        /// Seed (default: the scene seed).
        seed: Option<u64>,
    },
    /// A text file of `x y z radius` rows (spaces or commas; `#` starts a comment).
    File {
        /// Material name.
        material: String,
        /// Path, relative to the scene file.
        path: String,
    },
}

/// A `[[walls]]` entry.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum WallSpec {
    /// Infinite plane.
    Plane {
        /// Name (output columns, stage motions).
        name: String,
        /// A point of the plane \[m\].
        point: [f64; 3],
        /// Normal towards the particles (normalised on load).
        normal: [f64; 3],
        /// `"rigid"` (default) or a material name.
        #[serde(default = "default_rigid")]
        material: String,
        /// Friction override [-].
        friction: Option<f64>,
        /// Restitution override [-].
        restitution: Option<f64>,
    },
    /// Finite cylinder, lateral surface only.
    Cylinder {
        /// Name.
        name: String,
        /// Centre of the first end \[m\].
        base: [f64; 3],
        /// Axis direction (normalised on load).
        axis: [f64; 3],
        /// Radius \[m\].
        radius: f64,
        /// Length \[m\].
        length: f64,
        /// `inside` (default) or `outside`.
        #[serde(default = "default_inside")]
        contact: CylinderSide,
        /// `"rigid"` or a material name.
        #[serde(default = "default_rigid")]
        material: String,
        /// Friction override [-].
        friction: Option<f64>,
        /// Restitution override [-].
        restitution: Option<f64>,
    },
    /// Closed axis-aligned box: six inward-facing planes named `NAME_xlo`, `NAME_xhi`,
    /// `NAME_ylo`, `NAME_yhi`, `NAME_zlo`, `NAME_zhi` (each moves on its own in stages).
    Box {
        /// Name prefix of the six planes.
        name: String,
        /// Lower corner \[m\].
        min: [f64; 3],
        /// Upper corner \[m\].
        max: [f64; 3],
        /// Faces to leave out, e.g. `["zhi"]` for an open top.
        #[serde(default)]
        open: Vec<String>,
        /// `"rigid"` or a material name.
        #[serde(default = "default_rigid")]
        material: String,
        /// Friction override [-].
        friction: Option<f64>,
        /// Restitution override [-].
        restitution: Option<f64>,
    },
    /// Triangle mesh from an STL file.
    Mesh {
        /// Name.
        name: String,
        /// STL path, relative to the scene file.
        path: String,
        /// Factor applied to the STL coordinates (e.g. 0.001 for millimetres). Default 1.
        #[serde(default = "default_one")]
        scale: f64,
        /// `"rigid"` or a material name.
        #[serde(default = "default_rigid")]
        material: String,
        /// Friction override [-].
        friction: Option<f64>,
        /// Restitution override [-].
        restitution: Option<f64>,
    },
}

/// Faces of a `box` wall, in the order they are built.
pub const BOX_FACES: [&str; 6] = ["xlo", "xhi", "ylo", "yhi", "zlo", "zhi"];

fn default_inside() -> CylinderSide {
    CylinderSide::Inside
}

/// What every `[[walls]]` entry has whatever its shape: name and surface values.
#[derive(Clone, Copy, Debug)]
pub struct WallSurface<'a> {
    /// Name (a box's name prefix).
    pub name: &'a str,
    /// `"rigid"` or a material name.
    pub material: &'a str,
    /// Friction override [-].
    pub friction: Option<f64>,
    /// Restitution override [-].
    pub restitution: Option<f64>,
}

impl WallSpec {
    /// The name and surface values of this entry, of any variant (serde's `flatten` does
    /// not work with `deny_unknown_fields`, so each variant repeats these fields).
    pub fn surface(&self) -> WallSurface<'_> {
        let (WallSpec::Plane {
            name,
            material,
            friction,
            restitution,
            ..
        }
        | WallSpec::Cylinder {
            name,
            material,
            friction,
            restitution,
            ..
        }
        | WallSpec::Box {
            name,
            material,
            friction,
            restitution,
            ..
        }
        | WallSpec::Mesh {
            name,
            material,
            friction,
            restitution,
            ..
        }) = self;
        WallSurface {
            name,
            material,
            friction: *friction,
            restitution: *restitution,
        }
    }

    /// Names of the walls this entry builds (one, or a box's faces).
    pub(super) fn names(&self) -> Vec<String> {
        match self {
            WallSpec::Plane { .. } | WallSpec::Cylinder { .. } | WallSpec::Mesh { .. } => {
                vec![self.surface().name.to_string()]
            }
            WallSpec::Box { name, open, .. } => BOX_FACES
                .iter()
                .filter(|f| !open.iter().any(|o| o == *f))
                .map(|f| format!("{name}_{f}"))
                .collect(),
        }
    }
}

/// A wall's motion in a stage: `velocity`, or a displacement program.
#[derive(Clone, Debug, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct MotionSpec {
    /// Constant velocity [m/s].
    pub velocity: Option<[f64; 3]>,
    /// Program times from the stage start \[s\].
    pub times: Option<Vec<f64>>,
    /// Program displacements at those times \[m\].
    pub displacements: Option<Vec<[f64; 3]>>,
    /// Force control instead of a prescribed path (planes only).
    pub servo: Option<ServoSpec>,
}

/// A force-controlled plane: speed `gain × (F − force)` along its normal, capped.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoSpec {
    /// Target machine force \[N\], compression positive. Default 0: the platen floats
    /// (the sample's equilibrium under vacuum).
    #[serde(default)]
    pub force: f64,
    /// Speed per newton of force error \[m/(s·N)\].
    pub gain: f64,
    /// Largest speed \[m/s\].
    pub max_speed: f64,
}

/// End of a stage by a threshold, checked every `check_every` steps.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UntilSpec {
    /// End when the kinetic energy is below this \[J\].
    pub kinetic_energy_below: Option<f64>,
    /// End when the unbalanced-force ratio is below this [-].
    pub unbalanced_force_below: Option<f64>,
    /// End when every force-controlled wall's machine force is within this fraction of
    /// its target, relative to the vacuum load `p A` on its sealed end (in N where it
    /// seals no membrane) [-].
    pub servo_error_below: Option<f64>,
    /// Steps between checks. Default 1000 (checks cost a pass over all contacts).
    #[serde(default = "default_check_every")]
    pub check_every: u64,
    /// Give up after this much simulated time in the stage \[s\] (the run goes on to the
    /// next stage and says so).
    pub max_duration: f64,
}

fn default_check_every() -> u64 {
    1000
}

/// A `[[stages]]` entry: wall motions and one end condition.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageSpec {
    /// Name (summary, progress).
    pub name: String,
    /// End after this much simulated time \[s\].
    pub duration: Option<f64>,
    /// End after this many steps.
    pub steps: Option<u64>,
    /// End on a threshold.
    pub until: Option<UntilSpec>,
    /// Motion of named walls during the stage (others stay where they are).
    #[serde(default)]
    pub walls: BTreeMap<String, MotionSpec>,
    /// Pressure of named membranes during the stage (others keep theirs).
    #[serde(default)]
    pub membranes: BTreeMap<String, MembraneStageSpec>,
    /// How named rigid bodies move from this stage on (others keep their drive).
    #[serde(default)]
    pub bodies: BTreeMap<String, BodyStageSpec>,
    /// Walls removed from this stage on (e.g. the mould once the vacuum holds the sample).
    #[serde(default)]
    pub remove_walls: Vec<String>,
    /// Grain radius scale reached at the end of the stage, ramped linearly from the
    /// current one over the stage's `duration` (preparation by radius growth).
    pub radius_scale: Option<f64>,
    /// Friction coefficient of every contact during this stage (a preparation friction);
    /// default: the materials' and interactions' values.
    pub friction: Option<f64>,
    /// Rolling friction coefficient of every contact during this stage (with `friction`
    /// = 0, a frictionless preparation also frees rolling); default: the materials' and
    /// interactions' values. Acts only with `contact.rolling = true`.
    pub rolling_friction: Option<f64>,
    /// Save the state at the end of the stage as `state_NAME.bin` in the run folder, for
    /// `jamdem run SCENE --start-from FILE` (a prepared sample reused). Default false.
    #[serde(default)]
    pub save_state: bool,
    /// What the stage is for: `"prepare"` or `"load"` (the experiment's strains count from
    /// the first `load` stage). Default: `"load"` when the name starts with `load`, else
    /// `"prepare"` (the meaning scenes had before the key existed).
    pub role: Option<Role>,
}

/// What a stage is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Preparing the sample (filling, settling, applying the vacuum).
    Prepare,
    /// Loading it: the measured part of the test.
    Load,
}

/// `[experiment]` table: the test run on the specimen, named instead of found.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentSpec {
    /// The test: `"vpp"` (the uniaxial test of a vacuum-packed sample, `stress_strain.csv`)
    /// or `"absorber"` (the paper's device, `absorber.csv`).
    pub kind: ExperimentKind,
    /// The specimen's membrane (a `[[membranes]]` name).
    pub membrane: String,
    /// `vpp`: the bottom and top platens (names of plane walls).
    pub platens: Option<[String; 2]>,
    /// `absorber`: the actuator's loading element (a `[[pushers]]` name).
    pub actuator: Option<String>,
    /// `absorber`: the body whose tilt is the device's (a `[[bodies]]` name).
    pub plate: Option<String>,
    /// `absorber`: the joint whose reaction is reported (a `[[joints]]` name).
    pub joint: Option<String>,
}

/// The kinds of `[experiment]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExperimentKind {
    /// The VPP uniaxial test.
    Vpp,
    /// The paper's absorber device.
    Absorber,
}

/// A membrane's pressure in a stage: ramped linearly from its value at the stage start to
/// `pressure` over `ramp` seconds, then held.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MembraneStageSpec {
    /// Target pressure \[Pa\] (> 0 presses inwards); default: keep the current one.
    pub pressure: Option<f64>,
    /// Hold every node in place during the stage (the sleeve lining its mould while the
    /// sample is prepared). Default false.
    #[serde(default)]
    pub hold: bool,
    /// Ramp duration \[s\]; 0 (default) applies the target at once.
    #[serde(default)]
    pub ramp: f64,
}

/// Axis-aligned box for the Love–Weber stress.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxSpec {
    /// Lower corner \[m\].
    pub min: [f64; 3],
    /// Upper corner \[m\].
    pub max: [f64; 3],
}

/// `[output]` table; every interval counts steps, 0 switches that output off.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSpec {
    /// Steps between `series.csv` rows. Default 1000.
    pub series_every: u64,
    /// Steps between HDF5 snapshots. Default 0 (off; snapshots are large).
    pub snapshot_every: u64,
    /// Steps between VTK frames. Default 0 (off).
    pub vtk_every: u64,
    /// Steps between checkpoints. Default 100000 (about 2 s of work for 8k spheres:
    /// a crash loses little, and writing stays below 1 % of the run).
    pub checkpoint_every: u64,
    /// Box over which `series.csv` reports the Love–Weber stress (omit for none).
    pub stress_box: Option<BoxSpec>,
    /// Steps between `probes.csv` rows. Default 1 (probes follow fast events).
    pub probe_every: u64,
    /// Probes `ID.QUANTITY` or `WALL.QUANTITY` ([`crate::output::probes`]); default none, and no
    /// `probes.csv`.
    pub probes: Vec<String>,
}

impl Default for OutputSpec {
    fn default() -> Self {
        OutputSpec {
            series_every: 1000,
            snapshot_every: 0,
            vtk_every: 0,
            checkpoint_every: 100_000,
            stress_box: None,
            probe_every: 1,
            probes: Vec::new(),
        }
    }
}

/// A whole scene file.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// Format version; must be 1.
    pub version: u32,
    /// Scene name (defaults to the file stem).
    pub name: Option<String>,
    /// Seed of every random generator. Default 1.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Gravity [m/s²]. Default none.
    #[serde(default)]
    pub gravity: [f64; 3],
    /// Time step.
    #[serde(default)]
    pub time: TimeSpec,
    /// Contact law options.
    #[serde(default)]
    pub contact: ContactOptions,
    /// Neighbour search.
    #[serde(default)]
    pub neighbor: NeighborSpec,
    /// Instability guards.
    #[serde(default)]
    pub limits: Limits,
    /// Materials.
    pub materials: Vec<MaterialSpec>,
    /// Pair overrides.
    #[serde(default)]
    pub interactions: Vec<InteractionSpec>,
    /// Particle sets.
    pub particles: Vec<ParticleSpec>,
    /// Walls.
    #[serde(default)]
    pub walls: Vec<WallSpec>,
    /// Membranes (sleeves of spring-connected node particles).
    #[serde(default)]
    pub membranes: Vec<MembraneSpec>,
    /// Rigid bodies (rapier) that carry walls and move under what the sample pushes on
    /// them.
    #[serde(default)]
    pub bodies: Vec<RigidBodySpec>,
    /// Joints between rigid bodies, with their springs.
    #[serde(default)]
    pub joints: Vec<JointSpecToml>,
    /// One-sided penalty contacts between rigid bodies (a loading element's face on a
    /// point of the device).
    #[serde(default)]
    pub pushers: Vec<PusherSpecToml>,
    /// Stages, run in order.
    pub stages: Vec<StageSpec>,
    /// Outputs.
    #[serde(default)]
    pub output: OutputSpec,
    /// What `jamdem crosscheck` compares with the peers (ignored by `jamdem run`).
    pub crosscheck: Option<CrosscheckSpec>,
    /// The test run on the specimen; default: a VPP test on the first membrane clamped to
    /// two plane walls, when there is one (as before the table existed).
    pub experiment: Option<ExperimentSpec>,
}

/// A `[[bodies]]` entry: a rigid body of rapier (`engine/bodies.rs`), with the walls it
/// carries. The body's mass sits at `centre`; its walls keep their scene geometry as
/// the body's pose at the start.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigidBodySpec {
    /// Name (joints, stage entries, outputs).
    pub name: String,
    /// Mass \[kg\].
    pub mass: f64,
    /// Principal moments of inertia about the centre of mass, along x, y, z \[kg·m²\].
    pub inertia: [f64; 3],
    /// Centre of mass at the start \[m\].
    pub centre: [f64; 3],
    /// `"free"` (default: under its loads, gravity and joints) or `"fixed"` (held) at
    /// the start; a stage's `bodies` table changes it.
    #[serde(default)]
    pub drive: BodyDrive,
    /// The walls it carries (each then moves with it in every stage).
    #[serde(default)]
    pub walls: Vec<String>,
}

/// How a body moves, by name.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BodyDrive {
    /// Under its loads, gravity and joints.
    #[default]
    Free,
    /// Held where it is.
    Fixed,
}

/// What a joint leaves free.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JointKindName {
    /// No relative motion.
    Fixed,
    /// Ball joint: rotations free.
    Spherical,
    /// Hinge about `axis`.
    Revolute,
    /// Slider along `axis`.
    Prismatic,
    /// A spring between two anchor points (`anchors`), rest length `rest`.
    Spring,
}

/// A `[[joints]]` entry: two bodies held together at a point, with an optional spring
/// on what the joint leaves free (a torsion spring on a ball joint or a hinge, a
/// linear one on a slider).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSpecToml {
    /// Name (outputs).
    pub name: String,
    /// The two bodies, by name.
    pub bodies: [String; 2],
    /// `fixed`, `spherical`, `revolute`, `prismatic` or `spring`.
    pub kind: JointKindName,
    /// The joint's point at the start \[m\] (all kinds but `spring`).
    pub anchor: Option<[f64; 3]>,
    /// A spring's two end points at the start, on the first and the second body \[m\].
    pub anchors: Option<[[f64; 3]; 2]>,
    /// Hinge or slide axis (`revolute`, `prismatic`; normalised on load).
    pub axis: Option<[f64; 3]>,
    /// A spring joint's rest length \[m\]; default: the anchors' distance at the start.
    pub rest: Option<f64>,
    /// Spring stiffness on the free axes \[N/m or N·m/rad\]; default none (no spring;
    /// required for `spring`).
    pub stiffness: Option<f64>,
    /// Spring damping \[N·s/m or N·m·s/rad\]. Default 0.
    #[serde(default)]
    pub damping: f64,
}

/// A `[[pushers]]` entry: a flat face on the first body pushes on a point of the second
/// with `k δ + c δ̇` along the face's normal while the point is behind it, and never
/// pulls (a penalty contact).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PusherSpecToml {
    /// Name (outputs).
    pub name: String,
    /// The body with the face, then the body pushed.
    pub bodies: [String; 2],
    /// A point of the face at the start \[m\].
    pub face: [f64; 3],
    /// The face's normal, towards the pushed point (normalised on load).
    pub normal: [f64; 3],
    /// The pushed point of the second body at the start \[m\].
    pub point: [f64; 3],
    /// Penalty stiffness \[N/m\].
    pub stiffness: f64,
    /// Penalty damping \[N·s/m\]. Default 0.
    #[serde(default)]
    pub damping: f64,
}

/// A body's drive in a stage: `drive = "free"` or `"fixed"`, or a prescribed path of its
/// centre from where the stage finds it: a `velocity`, a program (`times` and
/// `displacements`), or a triangle (`stroke` out and back at `speed`: an actuator's
/// there-and-back excitation); a program or a triangle may be `smooth`ed.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyStageSpec {
    /// `"free"` or `"fixed"`.
    pub drive: Option<BodyDrive>,
    /// Constant velocity of the centre [m/s].
    pub velocity: Option<[f64; 3]>,
    /// Program times from the stage start \[s\].
    pub times: Option<Vec<f64>>,
    /// Program displacements of the centre at those times \[m\].
    pub displacements: Option<Vec<[f64; 3]>>,
    /// Triangle: the displacement at the turning point \[m\], reached at `speed` and
    /// left back to the start at the same speed.
    pub stroke: Option<[f64; 3]>,
    /// Triangle: the speed out and back [m/s].
    pub speed: Option<f64>,
    /// The program's or triangle's moving-average window \[s\] (each change of speed
    /// spread over it at constant acceleration; `Motion::Program`). Default 0.
    pub smooth: Option<f64>,
}

impl BodyStageSpec {
    /// The program this drive prescribes (points, or the triangle's three), if any.
    pub fn program(&self) -> Option<crate::engine::walls::Motion> {
        use crate::engine::Vec3;
        let smooth = self.smooth.unwrap_or(0.0);
        let (times, displacements) = match (&self.times, &self.displacements, self.stroke) {
            (Some(t), Some(d), None) => (t.clone(), d.iter().map(|x| Vec3::from(*x)).collect()),
            (None, None, Some(l)) => {
                let l = Vec3::from(l);
                let t = l.norm() / self.speed?;
                (vec![0.0, t, 2.0 * t], vec![Vec3::zeros(), l, Vec3::zeros()])
            }
            _ => return None,
        };
        Some(crate::engine::walls::Motion::Program {
            times,
            displacements,
            smooth,
        })
    }
}

/// A `[[membranes]]` entry: a sleeve on the lateral surface of a cylinder along +z
/// ([`crate::engine::membrane`]).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MembraneSpec {
    /// Name (output columns).
    pub name: String,
    /// Centre of the bottom end \[m\].
    pub base: [f64; 3],
    /// Radius \[m\].
    pub radius: f64,
    /// Length along +z \[m\].
    pub length: f64,
    /// Largest node spacing \[m\]; default the smallest grain radius (so no grain passes),
    /// or 1.5 mm without grains.
    pub spacing: Option<f64>,
    /// Sleeve thickness `t` \[m\].
    pub thickness: f64,
    /// Sleeve Young's modulus `E` \[Pa\] (edge springs `k = (√3/2) E t`).
    pub young: f64,
    /// Sleeve density [kg/m³] (node mass = density × t × the node's area).
    pub density: f64,
    /// Material of the nodes in contacts with grains and walls; no grain may use it (the
    /// sleeve's contacts get `limits.max_overlap_ratio_membrane` by their material).
    pub material: String,
    /// Follower pressure \[Pa\]: > 0 presses inwards (the vacuum), < 0 inflates. Default 0.
    #[serde(default)]
    pub pressure: f64,
    /// Damping ratio `ζ` of the edge dashpots `c = 2 ζ √(k m)`. Default 0.3: damps the
    /// node-scale oscillation within a few periods, and barely the slow sample modes.
    #[serde(default = "default_membrane_damping")]
    pub damping: f64,
    /// Hold the two end rings in place (clamped to the platens). Default true.
    #[serde(default = "default_true")]
    pub clamp_ends: bool,
    /// Walls the bottom and top rings move with (the platens), e.g. `["bottom", "top"]`;
    /// default none (the clamped rings stay where they are).
    pub clamp_to: Option<[String; 2]>,
    /// Edge spring law: `"tension_only"` (default: a thin sleeve wrinkles rather than
    /// carry in-plane compression; with linear springs a sleeve shrunk by the vacuum
    /// would carry part of it as hoop compression) or `"linear"`.
    #[serde(default)]
    pub springs: SpringLaw,
    /// Clamped rings on their platens: `"fixed"` (default: held at their radius, a
    /// sleeve sealed round a platen disk) or `"free"` (only the axial position follows
    /// the platen; the ring slides radially with the sample, a sealed end that does not
    /// restrain it).
    #[serde(default)]
    pub clamp_radial: ClampRadial,
    /// Bending stiffness of the sleeve: `true` adds a hinge on every inner edge,
    /// `½ k_b (θ − θ₀)²` on the dihedral angle with `k_b = 2κ/√3`, `κ = E t³/(12(1 − ν²))`
    /// (`ν = 1/3`), the rest angles as built. Default false: for the PE sleeve
    /// (0.15 mm, 10 MPa) `κ = 3.2e-6 N·m`, whose resistance to a fold over a grain is
    /// about `(t/s)²/8 ≈ 1e-3` of the edge springs'.
    #[serde(default)]
    pub bending: bool,
}

impl MembraneSpec {
    /// The engine's parameters of this sleeve.
    pub fn params(&self) -> SleeveParams {
        SleeveParams {
            name: self.name.clone(),
            radius: self.radius,
            thickness: self.thickness,
            young: self.young,
            density: self.density,
            pressure: self.pressure,
            damping: self.damping,
            clamp_ends: self.clamp_ends,
            springs: self.springs,
            clamp_radial: self.clamp_radial,
            bending: self.bending,
        }
    }
}

fn default_membrane_damping() -> f64 {
    0.3
}

fn default_true() -> bool {
    true
}

/// `[crosscheck]` table: the quantities `jamdem crosscheck` compares with the peers.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CrosscheckSpec {
    /// Peers the case is meant for (`liggghts`, `yade`); default both. The parser refuses
    /// any other name, listing these.
    #[serde(default = "default_peers")]
    pub peers: Vec<Peer>,
    /// The comparisons, each with its tolerance.
    pub compare: Vec<CompareSpec>,
}

fn default_peers() -> Vec<Peer> {
    Peer::ALL.to_vec()
}

/// A peer code that `jamdem export` writes for and `jamdem crosscheck` runs, as a scene's
/// `crosscheck.peers` names it (lower case). What is done with it lives in `src/peers/`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Peer {
    /// LIGGGHTS-PUBLIC 3.8 (Debian `liggghts`).
    Liggghts,
    /// YADE 2023.02a (Debian `yade`).
    Yade,
}

impl Peer {
    /// Every peer, in the order the CLI lists them.
    pub const ALL: [Peer; 2] = [Peer::Liggghts, Peer::Yade];

    /// Lower-case name (the scene's and the CLI's spelling).
    pub fn name(self) -> &'static str {
        match self {
            Peer::Liggghts => "liggghts",
            Peer::Yade => "yade",
        }
    }
}

/// One `[[crosscheck.compare]]` entry.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum CompareSpec {
    /// Impact of particle `a` on particle `b` or on wall `wall`: contact time, maximum
    /// overlap, maximum contact force and rebound restitution, each within `tolerance`
    /// (relative).
    Impact {
        /// Particle id.
        a: usize,
        /// Partner particle id (give this or `wall`).
        b: Option<usize>,
        /// Partner wall name.
        wall: Option<String>,
        /// Relative tolerance [-].
        tolerance: f64,
    },
    /// Final velocity and spin components of particle `a` (`vx` … `wz`), each within
    /// `tolerance` of the peer's, relative to the peer's speed (or spin) magnitude.
    Rebound {
        /// Particle id.
        a: usize,
        /// Components compared.
        quantities: Vec<String>,
        /// Relative tolerance [-].
        tolerance: f64,
    },
    /// Curve `y(x)` of two probes (e.g. `top.dz`, `top.fz`; `x = "time"` for the time)
    /// over the rows whose stage starts with `stage`: the largest gap between the curves,
    /// over the peer's largest `|y|`, within `tolerance`.
    Curve {
        /// Probe on the horizontal axis, or `"time"`.
        x: String,
        /// Probe on the vertical axis.
        y: String,
        /// Stage-name prefix of the rows compared (default: all rows).
        #[serde(default)]
        stage: String,
        /// Relative tolerance [-].
        tolerance: f64,
    },
    /// The final contacts: the fraction of sphere–sphere contacts at the Coulomb limit
    /// (`|F_t| ≥ (1 − 10⁻⁶) μ |F_n|`, from each code's final contact forces and positions,
    /// by the same function), within `sliding_tolerance` (absolute).
    Contacts {
        /// Absolute tolerance on the sliding fraction [-].
        sliding_tolerance: f64,
    },
    /// The final packing: packing fraction of the spheres whose centres lie in the box
    /// (absolute tolerance) and mean coordination number of sphere–sphere contacts
    /// (relative tolerance), both from the final positions of each code.
    Bed {
        /// Box over which the packing fraction is measured.
        #[serde(rename = "box")]
        region: BoxSpec,
        /// Absolute tolerance on the packing fraction [-].
        packing_tolerance: f64,
        /// Relative tolerance on the coordination number [-].
        coordination_tolerance: f64,
    },
}

fn default_seed() -> u64 {
    1
}
