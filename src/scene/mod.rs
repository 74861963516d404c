//! Scene files: TOML parsed with serde (`deny_unknown_fields`), command-line overrides,
//! validation with errors that name the file, key, value and what is allowed, and the
//! construction of a ready [`Simulation`].

use crate::engine::contact::ContactOptions;
use crate::engine::material::Material;
use crate::engine::particles::{MaterialId, Particles};
use crate::engine::rng::Rng;
use crate::engine::simulation::{Limits, Simulation};
use crate::engine::sleeve::{ClampRadial, SleeveParams, SpringLaw};
use crate::engine::walls::{make_mesh, read_stl, CylinderSide, Motion, Shape, Wall, WallMaterial};
use crate::Vec3;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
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
    /// Fraction of the Rayleigh time used by `"auto"`. Default 0.2 (PHYSICS.md §2; the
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
    /// Friction coefficient [-]. Default 0.3 (dry POM–POM, PHYSICS.md §1).
    #[serde(default = "default_friction")]
    pub friction: f64,
    /// Restitution [-]. Default 0.5 (PHYSICS.md §1).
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
    /// The two material names.
    pub materials: [String; 2],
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

impl WallSpec {
    /// Names of the walls this entry builds (one, or a box's faces).
    fn names(&self) -> Vec<String> {
        match self {
            WallSpec::Plane { name, .. }
            | WallSpec::Cylinder { name, .. }
            | WallSpec::Mesh { name, .. } => vec![name.clone()],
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
    /// Stages, run in order.
    pub stages: Vec<StageSpec>,
    /// Outputs.
    #[serde(default)]
    pub output: OutputSpec,
    /// What `jamdem crosscheck` compares with the peers (ignored by `jamdem run`).
    pub crosscheck: Option<CrosscheckSpec>,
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
    /// Peers the case is meant for (`liggghts`, `yade`); default both.
    #[serde(default = "default_peers")]
    pub peers: Vec<String>,
    /// The comparisons, each with its tolerance.
    pub compare: Vec<CompareSpec>,
}

fn default_peers() -> Vec<String> {
    vec!["liggghts".into(), "yade".into()]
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
    /// Curve `y(x)` of two probes (e.g. `top.dz`, `top.fz`) over the rows whose stage
    /// starts with `stage`: the largest gap between the curves, over the peer's largest
    /// `|y|`, within `tolerance`.
    Curve {
        /// Probe on the horizontal axis.
        x: String,
        /// Probe on the vertical axis.
        y: String,
        /// Stage-name prefix of the rows compared (default: all rows).
        #[serde(default)]
        stage: String,
        /// Relative tolerance [-].
        tolerance: f64,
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

/// How the time step was chosen, for the run log and `summary.json`.
#[derive(Clone, Debug, Serialize)]
pub struct StepChoice {
    /// The step \[s\].
    pub dt: f64,
    /// Smallest Rayleigh time over the particles \[s\].
    pub rayleigh: f64,
    /// A sentence saying why.
    pub reason: String,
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

/// Apply one `key=value` override (`stages.1.duration=0.2`, `stages.settle.steps=10`) to
/// a TOML tree. Array items are addressed by 0-based index or by their `name`.
pub fn apply_override(root: &mut toml::Value, file: &Path, kv: &str) -> Result<(), SceneError> {
    let (key, raw) = kv.split_once('=').ok_or_else(|| {
        err(
            file,
            kv,
            "",
            "--set needs KEY=VALUE, e.g. --set stages.1.duration=0.2",
        )
    })?;
    let value: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").unwrap(),
        Err(_) => toml::Value::String(raw.to_string()),
    };
    let parts: Vec<&str> = key.split('.').collect();
    let mut node = root;
    for (depth, part) in parts.iter().enumerate() {
        let last = depth + 1 == parts.len();
        let here = parts[..=depth].join(".");
        node = match node {
            toml::Value::Table(t) => {
                if last {
                    t.insert(part.to_string(), value);
                    return Ok(());
                }
                t.entry(part.to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            }
            toml::Value::Array(a) => {
                let len = a.len();
                let idx = match part.parse::<usize>() {
                    Ok(i) if i < len => i,
                    Ok(i) => {
                        return Err(err(file, here, i, format!("index out of range: the array has {len} items (0-based)")))
                    }
                    Err(_) => a
                        .iter()
                        .position(|v| v.get("name").and_then(|n| n.as_str()) == Some(part))
                        .ok_or_else(|| err(file, &here, part, "no item of that name in the array; use a 0-based index or an item's `name`"))?,
                };
                if last {
                    a[idx] = value;
                    return Ok(());
                }
                &mut a[idx]
            }
            _ => {
                return Err(err(
                    file,
                    here,
                    "",
                    "is not a table or an array, so it has no sub-keys",
                ))
            }
        };
    }
    Ok(())
}

impl Scene {
    /// Read, override and validate a scene file.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Scene, SceneError> {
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

    fn positive(&self, key: String, v: f64) -> Result<(), SceneError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.e(key, v, "must be a finite number > 0"))
        }
    }

    fn in_range(
        &self,
        key: String,
        v: f64,
        lo: f64,
        hi: f64,
        what: &str,
    ) -> Result<(), SceneError> {
        if v.is_finite() && v >= lo && v <= hi {
            Ok(())
        } else {
            Err(self.e(key, v, format!("must lie in [{lo}, {hi}] ({what})")))
        }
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

    fn validate(&self) -> Result<(), SceneError> {
        let f = &self.file;
        if f.version != SCENE_VERSION {
            return Err(self.e(
                "version",
                f.version,
                format!("this jamdem reads scene version {SCENE_VERSION}"),
            ));
        }
        match &f.time.step {
            StepSpec::Fixed(dt) => self.positive("time.step".into(), *dt)?,
            StepSpec::Auto(s) if s == "auto" => {}
            StepSpec::Auto(s) => {
                return Err(self.e(
                    "time.step",
                    format!("\"{s}\""),
                    "a number of seconds > 0 or \"auto\"",
                ))
            }
        }
        self.in_range(
            "time.safety".into(),
            f.time.safety,
            1e-3,
            1.0,
            "fraction of the Rayleigh time",
        )?;
        self.in_range(
            "time.mass_scale".into(),
            f.time.mass_scale,
            1.0,
            1e8,
            "mass scaling factor (1 = real inertia)",
        )?;
        if let Some(s) = f.neighbor.skin {
            self.positive("neighbor.skin".into(), s)?;
        }
        self.positive(
            "limits.max_overlap_ratio".into(),
            f.limits.max_overlap_ratio,
        )?;
        self.in_range(
            "limits.max_overlap_ratio_membrane".into(),
            f.limits.max_overlap_ratio_membrane,
            1e-6,
            1.0,
            "overlap bound of membrane contacts, a fraction of the node radius",
        )?;
        self.positive(
            "limits.max_step_travel_ratio".into(),
            f.limits.max_step_travel_ratio,
        )?;
        if f.materials.is_empty() {
            return Err(self.e(
                "materials",
                "[]",
                "at least one [[materials]] entry is needed",
            ));
        }
        for (k, m) in f.materials.iter().enumerate() {
            let key = |s: &str| format!("materials.{k}.{s}");
            self.positive(key("young"), m.young)?;
            self.in_range(
                key("poisson"),
                m.poisson,
                -0.99,
                0.5,
                "Poisson ratio of a stable isotropic solid",
            )?;
            self.positive(key("density"), m.density)?;
            self.in_range(
                key("friction"),
                m.friction,
                0.0,
                10.0,
                "Coulomb coefficient",
            )?;
            self.in_range(key("restitution"), m.restitution, 1e-6, 1.0, "0 < e ≤ 1")?;
            self.in_range(
                key("rolling_friction"),
                m.rolling_friction,
                0.0,
                1.0,
                "rolling coefficient",
            )?;
            if m.name == "rigid" {
                return Err(self.e(
                    key("name"),
                    "\"rigid\"",
                    "`rigid` is reserved for walls of infinite stiffness",
                ));
            }
            if f.materials[..k].iter().any(|o| o.name == m.name) {
                return Err(self.e(
                    key("name"),
                    format!("\"{}\"", m.name),
                    "material names must be unique",
                ));
            }
        }
        for (k, it) in f.interactions.iter().enumerate() {
            for (q, name) in it.materials.iter().enumerate() {
                self.material_index(format!("interactions.{k}.materials.{q}"), name)?;
            }
            self.in_range(
                format!("interactions.{k}.friction"),
                it.friction,
                0.0,
                10.0,
                "Coulomb coefficient",
            )?;
            self.in_range(
                format!("interactions.{k}.restitution"),
                it.restitution,
                1e-6,
                1.0,
                "0 < e ≤ 1",
            )?;
        }
        if f.particles.is_empty() {
            return Err(self.e(
                "particles",
                "[]",
                "at least one [[particles]] entry is needed",
            ));
        }
        for (k, p) in f.particles.iter().enumerate() {
            let key = |s: &str| format!("particles.{k}.{s}");
            let check_radius = |r: &RadiusSpec| -> Result<(), SceneError> {
                match r {
                    RadiusSpec::Fixed(v) => self.positive(key("radius"), *v),
                    RadiusSpec::Uniform { min, max } => {
                        self.positive(key("radius.min"), *min)?;
                        if max < min {
                            return Err(self.e(
                                key("radius.max"),
                                max,
                                format!("must be ≥ radius.min = {min}"),
                            ));
                        }
                        Ok(())
                    }
                }
            };
            let check_fill = |count: &Option<u32>,
                              packing: &Option<f64>,
                              scale: f64|
             -> Result<(), SceneError> {
                match (count, packing) {
                    (Some(_), None) => {}
                    (None, Some(phi)) => self.in_range(
                        key("packing"),
                        *phi,
                        1e-6,
                        0.74,
                        "packing fraction of the full-size spheres (below close packing, 0.74)",
                    )?,
                    _ => return Err(self.e(
                        key("count"),
                        "",
                        "give either `count` (spheres) or `packing` (target fraction), not both",
                    )),
                }
                self.in_range(
                    key("insert_scale"),
                    scale,
                    0.05,
                    1.0,
                    "fraction of the radius at insertion",
                )
            };
            match p {
                ParticleSpec::List { material, spheres } => {
                    self.material_index(key("material"), material)?;
                    for (q, s) in spheres.iter().enumerate() {
                        self.positive(key(&format!("spheres.{q}.radius")), s.radius)?;
                    }
                }
                ParticleSpec::Lattice {
                    material,
                    spacing,
                    radius,
                    ..
                } => {
                    self.material_index(key("material"), material)?;
                    self.positive(key("radius"), *radius)?;
                    for (q, s) in spacing.iter().enumerate() {
                        if *s < 2.0 * radius {
                            return Err(self.e(
                                key(&format!("spacing.{q}")),
                                s,
                                format!(
                                    "must be ≥ 2 × radius = {} so spheres do not overlap",
                                    2.0 * radius
                                ),
                            ));
                        }
                    }
                }
                ParticleSpec::RandomBox {
                    material,
                    min,
                    max,
                    radius,
                    count,
                    packing,
                    insert_scale,
                    ..
                } => {
                    self.material_index(key("material"), material)?;
                    check_radius(radius)?;
                    check_fill(count, packing, *insert_scale)?;
                    for q in 0..3 {
                        if max[q] <= min[q] {
                            return Err(self.e(
                                key(&format!("max.{q}")),
                                max[q],
                                format!("must exceed min.{q} = {}", min[q]),
                            ));
                        }
                    }
                }
                ParticleSpec::RandomCylinder {
                    material,
                    cylinder_radius,
                    length,
                    radius,
                    count,
                    packing,
                    insert_scale,
                    ..
                } => {
                    self.material_index(key("material"), material)?;
                    check_radius(radius)?;
                    check_fill(count, packing, *insert_scale)?;
                    self.positive(key("cylinder_radius"), *cylinder_radius)?;
                    self.positive(key("length"), *length)?;
                }
                ParticleSpec::File { material, .. } => {
                    self.material_index(key("material"), material)?;
                }
            }
        }
        for (k, w) in f.walls.iter().enumerate() {
            let key = |s: &str| format!("walls.{k}.{s}");
            let material = match w {
                WallSpec::Plane {
                    normal, material, ..
                } => {
                    if Vec3::from(*normal).norm() == 0.0 {
                        return Err(self.e(
                            key("normal"),
                            format!("{normal:?}"),
                            "must be a non-zero vector",
                        ));
                    }
                    material
                }
                WallSpec::Cylinder {
                    axis,
                    radius,
                    length,
                    material,
                    ..
                } => {
                    if Vec3::from(*axis).norm() == 0.0 {
                        return Err(self.e(
                            key("axis"),
                            format!("{axis:?}"),
                            "must be a non-zero vector",
                        ));
                    }
                    self.positive(key("radius"), *radius)?;
                    self.positive(key("length"), *length)?;
                    material
                }
                WallSpec::Mesh {
                    scale, material, ..
                } => {
                    self.positive(key("scale"), *scale)?;
                    material
                }
                WallSpec::Box {
                    min,
                    max,
                    open,
                    material,
                    ..
                } => {
                    for q in 0..3 {
                        if max[q] <= min[q] {
                            return Err(self.e(
                                key(&format!("max.{q}")),
                                max[q],
                                format!("must exceed min.{q} = {}", min[q]),
                            ));
                        }
                    }
                    for (q, o) in open.iter().enumerate() {
                        if !BOX_FACES.contains(&o.as_str()) {
                            return Err(self.e(
                                key(&format!("open.{q}")),
                                format!("\"{o}\""),
                                format!("a box face: one of {BOX_FACES:?}"),
                            ));
                        }
                    }
                    material
                }
            };
            if material != "rigid" {
                self.material_index(key("material"), material)?;
            }
            let earlier: Vec<String> = f.walls[..k].iter().flat_map(|o| o.names()).collect();
            if let Some(dup) = w.names().into_iter().find(|n| earlier.contains(n)) {
                return Err(self.e(
                    key("name"),
                    format!("\"{dup}\""),
                    "wall names must be unique (a box's faces are NAME_xlo … NAME_zhi)",
                ));
            }
        }
        if f.stages.is_empty() {
            return Err(self.e("stages", "[]", "at least one [[stages]] entry is needed"));
        }
        for (k, s) in f.stages.iter().enumerate() {
            let key = |x: &str| format!("stages.{k}.{x}");
            let ends =
                s.duration.is_some() as u8 + s.steps.is_some() as u8 + s.until.is_some() as u8;
            if ends != 1 {
                return Err(self.e(
                    format!("stages.{k}"),
                    format!("\"{}\"", s.name),
                    "needs exactly one end condition: `duration` [s], `steps`, or an `until` table",
                ));
            }
            if let Some(d) = s.duration {
                self.positive(key("duration"), d)?;
            }
            if let Some(mu) = s.friction {
                self.in_range(
                    key("friction"),
                    mu,
                    0.0,
                    10.0,
                    "friction coefficient of the stage",
                )?;
            }
            if let Some(mu_r) = s.rolling_friction {
                self.in_range(
                    key("rolling_friction"),
                    mu_r,
                    0.0,
                    1.0,
                    "rolling coefficient of the stage",
                )?;
            }
            if let Some(r) = s.radius_scale {
                self.in_range(
                    key("radius_scale"),
                    r,
                    1e-3,
                    1.0,
                    "grain radius scale at the stage end",
                )?;
                if s.duration.is_none() {
                    return Err(self.e(
                        key("radius_scale"),
                        r,
                        "grains grow over the stage's `duration`: give `duration` [s] as its end condition",
                    ));
                }
            }
            if s.steps == Some(0) {
                return Err(self.e(key("steps"), 0, "must be ≥ 1"));
            }
            if let Some(u) = &s.until {
                if u.kinetic_energy_below.is_none()
                    && u.unbalanced_force_below.is_none()
                    && u.servo_error_below.is_none()
                {
                    return Err(self.e(
                        key("until"),
                        "",
                        "needs `kinetic_energy_below` [J], `unbalanced_force_below` [-] and/or `servo_error_below` [-]",
                    ));
                }
                self.positive(key("until.max_duration"), u.max_duration)?;
                if u.check_every == 0 {
                    return Err(self.e(key("until.check_every"), 0, "must be ≥ 1 step"));
                }
            }
            for (wname, m) in &s.walls {
                let wkey = format!("stages.{k}.walls.{wname}");
                let names = self.wall_names();
                if !names.contains(wname) {
                    return Err(self.e(
                        wkey,
                        "",
                        format!("no wall of that name; walls: {names:?}"),
                    ));
                }
                if let Some(sv) = &m.servo {
                    let plane = self.file.walls.iter().any(|w| {
                        matches!(w, WallSpec::Plane { name, .. } if name == wname)
                            || matches!(w, WallSpec::Box { name, .. } if wname.starts_with(&format!("{name}_")))
                    });
                    if !plane || m.velocity.is_some() || m.times.is_some() {
                        return Err(self.e(
                            format!("{wkey}.servo"),
                            "",
                            "a servo drives a plane alone: no `velocity` or program beside it",
                        ));
                    }
                    self.positive(format!("{wkey}.servo.gain"), sv.gain)?;
                    self.positive(format!("{wkey}.servo.max_speed"), sv.max_speed)?;
                    if !sv.force.is_finite() {
                        return Err(self.e(
                            format!("{wkey}.servo.force"),
                            sv.force,
                            "a finite force in N",
                        ));
                    }
                    continue;
                }
                match (&m.velocity, &m.times, &m.displacements) {
                    (Some(_), None, None) => {}
                    (None, Some(t), Some(d)) => {
                        if t.len() < 2 || t.len() != d.len() {
                            return Err(self.e(
                                format!("{wkey}.times"),
                                format!("{t:?}"),
                                format!(
                                    "needs ≥ 2 times and as many displacements (got {})",
                                    d.len()
                                ),
                            ));
                        }
                        if t[0] != 0.0 || t.windows(2).any(|w| w[1] <= w[0]) {
                            return Err(self.e(
                                format!("{wkey}.times"),
                                format!("{t:?}"),
                                "must start at 0 and increase strictly",
                            ));
                        }
                    }
                    _ => return Err(self.e(
                        wkey,
                        "",
                        "give either `velocity = [vx, vy, vz]` or both `times` and `displacements`",
                    )),
                }
            }
        }
        let scales: Vec<f64> = f
            .particles
            .iter()
            .map(|p| match p {
                ParticleSpec::RandomBox { insert_scale, .. }
                | ParticleSpec::RandomCylinder { insert_scale, .. } => *insert_scale,
                _ => 1.0,
            })
            .collect();
        if let Some(k) = scales.iter().position(|s| *s != scales[0]) {
            return Err(self.e(
                format!("particles.{k}.insert_scale"),
                scales[k],
                format!(
                    "the same for every [[particles]] entry (grains grow together; particles.0 has {})",
                    scales[0]
                ),
            ));
        }
        let walls = self.wall_names();
        for (k, m) in f.membranes.iter().enumerate() {
            let key = |s: &str| format!("membranes.{k}.{s}");
            for (name, v) in [
                ("radius", m.radius),
                ("length", m.length),
                ("thickness", m.thickness),
                ("young", m.young),
                ("density", m.density),
            ] {
                self.positive(key(name), v)?;
            }
            if let Some(sp) = m.spacing {
                self.positive(key("spacing"), sp)?;
            }
            self.in_range(
                key("damping"),
                m.damping,
                0.0,
                1.0,
                "damping ratio of the edge dashpots",
            )?;
            if let Some(cl) = &m.clamp_to {
                for (i, w) in cl.iter().enumerate() {
                    if !walls.contains(w) {
                        return Err(self.e(
                            key(&format!("clamp_to.{i}")),
                            format!("\"{w}\""),
                            format!("a wall name ({})", walls.join(", ")),
                        ));
                    }
                }
            }
        }
        for (k, st) in f.stages.iter().enumerate() {
            for (i, w) in st.remove_walls.iter().enumerate() {
                if !walls.contains(w) {
                    return Err(self.e(
                        format!("stages.{k}.remove_walls.{i}"),
                        format!("\"{w}\""),
                        format!("a wall name ({})", walls.join(", ")),
                    ));
                }
            }
            for (name, t) in &st.membranes {
                let key = format!("stages.{k}.membranes.{name}");
                if !f.membranes.iter().any(|m| &m.name == name) {
                    let names: Vec<&str> = f.membranes.iter().map(|m| m.name.as_str()).collect();
                    return Err(self.e(
                        key,
                        format!("\"{name}\""),
                        format!(
                            "a membrane name ({})",
                            if names.is_empty() {
                                "the scene has none".to_string()
                            } else {
                                names.join(", ")
                            }
                        ),
                    ));
                }
                if !(t.ramp.is_finite() && t.ramp >= 0.0) {
                    return Err(self.e(format!("{key}.ramp"), t.ramp, "a duration ≥ 0 s"));
                }
                if let Some(p) = t.pressure.filter(|p| !p.is_finite()) {
                    return Err(self.e(format!("{key}.pressure"), p, "a finite pressure in Pa"));
                }
            }
        }
        for (k, p) in f.output.probes.iter().enumerate() {
            // Particle ids are checked against the count when the scene is built.
            crate::output::probes::parse(p, &walls, usize::MAX).map_err(|allowed| {
                self.e(format!("output.probes.{k}"), format!("\"{p}\""), allowed)
            })?;
        }
        if let Some(x) = &f.crosscheck {
            for (k, p) in x.peers.iter().enumerate() {
                if p != "liggghts" && p != "yade" {
                    return Err(self.e(
                        format!("crosscheck.peers.{k}"),
                        format!("\"{p}\""),
                        "\"liggghts\" or \"yade\"",
                    ));
                }
            }
            if x.compare.is_empty() {
                return Err(self.e(
                    "crosscheck.compare",
                    "[]",
                    "at least one [[crosscheck.compare]] entry",
                ));
            }
            for (k, c) in x.compare.iter().enumerate() {
                let key = |s: &str| format!("crosscheck.compare.{k}.{s}");
                let tol = |name: &str, v: f64| -> Result<(), SceneError> {
                    if v.is_finite() && v > 0.0 && v < 1.0 {
                        Ok(())
                    } else {
                        Err(self.e(key(name), v, "a fraction in (0, 1)"))
                    }
                };
                match c {
                    CompareSpec::Impact {
                        b, wall, tolerance, ..
                    } => {
                        tol("tolerance", *tolerance)?;
                        match (b, wall) {
                            (Some(_), None) => {}
                            (None, Some(w)) if walls.contains(w) => {}
                            (None, Some(w)) => {
                                return Err(self.e(
                                    key("wall"),
                                    format!("\"{w}\""),
                                    format!("a wall name ({})", walls.join(", ")),
                                ))
                            }
                            _ => return Err(self.e(
                                key("b"),
                                "",
                                "give exactly one of `b` (a particle id) and `wall` (a wall name)",
                            )),
                        }
                    }
                    CompareSpec::Rebound {
                        quantities,
                        tolerance,
                        ..
                    } => {
                        tol("tolerance", *tolerance)?;
                        for (i, q) in quantities.iter().enumerate() {
                            if !["vx", "vy", "vz", "wx", "wy", "wz"].contains(&q.as_str()) {
                                return Err(self.e(
                                    key(&format!("quantities.{i}")),
                                    format!("\"{q}\""),
                                    "one of vx vy vz wx wy wz",
                                ));
                            }
                        }
                    }
                    CompareSpec::Curve {
                        x: px,
                        y: py,
                        tolerance,
                        ..
                    } => {
                        tol("tolerance", *tolerance)?;
                        for (name, p) in [("x", px), ("y", py)] {
                            crate::output::probes::parse(p, &walls, usize::MAX).map_err(
                                |allowed| self.e(key(name), format!("\"{p}\""), allowed),
                            )?;
                        }
                    }
                    CompareSpec::Bed {
                        packing_tolerance,
                        coordination_tolerance,
                        region,
                    } => {
                        tol("packing_tolerance", *packing_tolerance)?;
                        tol("coordination_tolerance", *coordination_tolerance)?;
                        for q in 0..3 {
                            if region.max[q] <= region.min[q] {
                                return Err(self.e(
                                    key(&format!("box.max.{q}")),
                                    region.max[q],
                                    format!("must exceed min.{q} = {}", region.min[q]),
                                ));
                            }
                        }
                    }
                }
            }
        }
        if let Some(b) = &f.output.stress_box {
            for q in 0..3 {
                if b.max[q] <= b.min[q] {
                    return Err(self.e(
                        format!("output.stress_box.max.{q}"),
                        b.max[q],
                        format!("must exceed min.{q} = {}", b.min[q]),
                    ));
                }
            }
        }
        Ok(())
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

    /// Generate the particles of every `[[particles]]` entry, in order.
    pub fn particles(&self) -> Result<Particles, SceneError> {
        let mats = self.materials();
        let mut out = Particles::default();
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
                    min,
                    max,
                    radius,
                    seed,
                } => {
                    let region = Region::Box {
                        min: (*min).into(),
                        max: (*max).into(),
                    };
                    let n = fill_count(&region, *count, *packing, radius);
                    (
                        material,
                        self.fill(&region, n, radius, *insert_scale, *seed, &key("count"))?,
                    )
                }
                ParticleSpec::RandomCylinder {
                    material,
                    count,
                    packing,
                    insert_scale,
                    base,
                    cylinder_radius,
                    length,
                    radius,
                    seed,
                } => {
                    let region = Region::Cylinder {
                        base: (*base).into(),
                        radius: *cylinder_radius,
                        length: *length,
                    };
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
            for (p, v, w, r) in spheres {
                out.push_sphere(p, v, w, r, mats[mi].density, MaterialId(mi as u32));
            }
        }
        let r_grain = out.radius.iter().cloned().fold(f64::INFINITY, f64::min);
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
        }
        Ok(out)
    }

    /// The lattice of membrane `m` (spacing: its own, else the smallest grain radius `r_grain`).
    pub fn lattice(&self, m: &MembraneSpec, r_grain: f64) -> crate::engine::membrane::Lattice {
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
            if let WallSpec::Box {
                name,
                min,
                max,
                open,
                material,
                friction,
                restitution,
            } = spec
            {
                let (lo, hi) = (Vec3::from(*min), Vec3::from(*max));
                for (q, face) in BOX_FACES.iter().enumerate() {
                    if open.iter().any(|o| o == face) {
                        continue;
                    }
                    let axis = q / 2;
                    let upper = q % 2 == 1;
                    let mut normal = Vec3::zeros();
                    normal[axis] = if upper { -1.0 } else { 1.0 };
                    out.push(Wall {
                        name: format!("{name}_{face}"),
                        shape: Shape::Plane {
                            point: if upper { hi } else { lo },
                            normal,
                        },
                        material: wall_material(material)?,
                        friction: *friction,
                        restitution: *restitution,
                        offset: Vec3::zeros(),
                        velocity: Vec3::zeros(),
                        active: true,
                    });
                }
                continue;
            }
            let (name, shape, material, friction, restitution) = match spec {
                WallSpec::Plane {
                    name,
                    point,
                    normal,
                    material,
                    friction,
                    restitution,
                } => (
                    name,
                    Shape::Plane {
                        point: (*point).into(),
                        normal: Vec3::from(*normal).normalize(),
                    },
                    material,
                    friction,
                    restitution,
                ),
                WallSpec::Cylinder {
                    name,
                    base,
                    axis,
                    radius,
                    length,
                    contact,
                    material,
                    friction,
                    restitution,
                } => (
                    name,
                    Shape::Cylinder {
                        base: (*base).into(),
                        axis: Vec3::from(*axis).normalize(),
                        radius: *radius,
                        length: *length,
                        side: *contact,
                    },
                    material,
                    friction,
                    restitution,
                ),
                WallSpec::Mesh {
                    name,
                    path,
                    scale,
                    material,
                    friction,
                    restitution,
                } => {
                    let full = self.relative(path);
                    let (v, t) = read_stl(&full)
                        .map_err(|m| self.e(format!("walls.{k}.path"), format!("\"{path}\""), m))?;
                    let shape = make_mesh(v, t, *scale)
                        .map_err(|m| self.e(format!("walls.{k}.path"), format!("\"{path}\""), m))?;
                    (name, shape, material, friction, restitution)
                }
                WallSpec::Box { .. } => unreachable!("boxes are expanded above"),
            };
            out.push(Wall {
                name: name.clone(),
                shape,
                material: wall_material(material)?,
                friction: *friction,
                restitution: *restitution,
                offset: Vec3::zeros(),
                velocity: Vec3::zeros(),
                active: true,
            });
        }
        Ok(out)
    }

    /// Names of every wall, in build order (a box gives its faces).
    pub fn wall_names(&self) -> Vec<String> {
        self.file.walls.iter().flat_map(|w| w.names()).collect()
    }

    /// Wall motions of stage `k`, one per wall.
    pub fn stage_motions(&self, k: usize) -> Vec<Motion> {
        let stage = &self.file.stages[k];
        self.wall_names()
            .iter()
            .map(|w| match stage.walls.get(w) {
                None => Motion::Fixed,
                Some(m) => match (&m.velocity, &m.times, &m.displacements) {
                    _ if m.servo.is_some() => {
                        let s = m.servo.as_ref().unwrap();
                        Motion::Servo {
                            force: s.force,
                            gain: s.gain,
                            max_speed: s.max_speed,
                        }
                    }
                    (Some(v), _, _) => Motion::Velocity((*v).into()),
                    (None, Some(t), Some(d)) => Motion::Program {
                        times: t.clone(),
                        displacements: d.iter().map(|x| Vec3::from(*x)).collect(),
                    },
                    _ => Motion::Fixed,
                },
            })
            .collect()
    }

    /// Which walls take part in contacts during stage `k`: all but those removed by a
    /// stage up to `k`.
    pub fn stage_active_walls(&self, k: usize) -> Vec<bool> {
        let removed: Vec<&String> = self.file.stages[..=k]
            .iter()
            .flat_map(|s| s.remove_walls.iter())
            .collect();
        self.wall_names()
            .iter()
            .map(|w| !removed.contains(&w))
            .collect()
    }

    /// Membrane pressure targets of stage `k`: `(target, ramp)` per membrane, `None` to
    /// keep the pressure.
    pub fn stage_membranes(&self, k: usize) -> Vec<Option<(f64, f64)>> {
        let stage = &self.file.stages[k];
        self.file
            .membranes
            .iter()
            .map(|m| {
                stage
                    .membranes
                    .get(&m.name)
                    .and_then(|t| t.pressure.map(|p| (p, t.ramp)))
            })
            .collect()
    }

    /// Whether stage `k` holds each membrane's nodes in place.
    pub fn stage_membrane_holds(&self, k: usize) -> Vec<bool> {
        let stage = &self.file.stages[k];
        self.file
            .membranes
            .iter()
            .map(|m| stage.membranes.get(&m.name).is_some_and(|t| t.hold))
            .collect()
    }

    /// Grain growth of stage `k`: `(target scale, duration)`, if it grows grains.
    pub fn stage_growth(&self, k: usize) -> Option<(f64, f64)> {
        let st = &self.file.stages[k];
        st.radius_scale.map(|s| (s, st.duration.unwrap_or(0.0)))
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

    /// Choose the time step from the scene and the generated particles.
    pub fn time_step(&self, particles: &Particles, materials: &[Material]) -> StepChoice {
        let mut rayleigh = f64::INFINITY;
        let mut which = (0usize, 0.0f64);
        for i in 0..particles.len() {
            if particles.kind[i] != crate::engine::particles::ParticleKind::Grain {
                continue;
            }
            let m = particles.material[i].0 as usize;
            let t = materials[m].rayleigh_time(particles.radius[i]);
            if t < rayleigh {
                rayleigh = t;
                which = (m, particles.radius[i]);
            }
        }
        // Mass scaling: every time scale of the contacts and springs grows by √f.
        let f = self.file.time.mass_scale;
        rayleigh *= f.sqrt();
        let scaled = if f != 1.0 {
            format!(" (masses scaled by time.mass_scale = {f})")
        } else {
            String::new()
        };
        let choice = match &self.file.time.step {
            StepSpec::Fixed(dt) => StepChoice {
                dt: *dt,
                rayleigh,
                reason: format!("time.step = {dt:e} s given in the scene ({:.4} × the Rayleigh time {rayleigh:.4e} s)", dt / rayleigh),
            },
            StepSpec::Auto(_) => {
                let s = self.file.time.safety;
                // Springs: an interior membrane node sits on 6 edges; Δt ≤ s · 2√(m / 6k).
                let mut spring = (f64::INFINITY, String::new());
                let r_grain = (0..particles.len())
                    .filter(|&i| particles.kind[i] == crate::engine::particles::ParticleKind::Grain)
                    .map(|i| particles.radius[i])
                    .fold(f64::INFINITY, f64::min);
                for m in &self.file.membranes {
                    let lat = self.lattice(m, r_grain);
                    let k = 3f64.sqrt() / 2.0 * m.young * m.thickness;
                    let a = lat.node_areas().iter().cloned().fold(f64::INFINITY, f64::min);
                    let t = s * 2.0 * (f * m.density * m.thickness * a / (6.0 * k)).sqrt();
                    if t < spring.0 {
                        spring = (t, m.name.clone());
                    }
                }
                if spring.0 < s * rayleigh {
                    StepChoice {
                        dt: spring.0,
                        rayleigh,
                        reason: format!(
                            "auto: {s} × 2√(m/Σk) of the edge springs of membrane \"{}\" ({:.6e} s), stiffer than {s} × the Rayleigh time {rayleigh:.6e} s",
                            spring.1, spring.0
                        ),
                    }
                } else {
                    StepChoice {
                        dt: s * rayleigh,
                        rayleigh,
                        reason: format!(
                            "auto: {s} × Rayleigh time {rayleigh:.6e} s of material \"{}\" at radius {:.4e} m (no spring constraint is stiffer)",
                            materials[which.0].name, which.1
                        ),
                    }
                }
            }
        };
        StepChoice {
            reason: choice.reason + &scaled,
            ..choice
        }
    }

    /// Verlet skin: the scene value or 0.1 × the mean diameter.
    pub fn skin(&self, particles: &Particles) -> f64 {
        self.file.neighbor.skin.unwrap_or_else(|| {
            let mean = particles.radius.iter().sum::<f64>() / particles.len().max(1) as f64;
            0.2 * mean
        })
    }

    /// Build the simulation: particles, walls, pair table, time step.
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

    /// Build the simulation and report the step chosen.
    pub fn build(&self) -> Result<(Simulation, StepChoice), SceneError> {
        let mut particles = self.particles()?;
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
        let choice = self.time_step(&particles, &materials);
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
        let grains = sim
            .particles
            .kind
            .iter()
            .filter(|k| **k == crate::engine::particles::ParticleKind::Grain)
            .count();
        let r_grain = (0..sim.particles.len())
            .filter(|&i| sim.particles.kind[i] == crate::engine::particles::ParticleKind::Grain)
            .map(|i| sim.particles.radius[i])
            .fold(f64::INFINITY, f64::min);
        let slot = sim.particles.index_of_ids();
        let mut first = grains;
        for m in &self.file.membranes {
            let lat = self.lattice(m, r_grain);
            let n = lat.nodes.len();
            let slots: Vec<u32> = (first..first + n).map(|id| slot[id] as u32).collect();
            let mut ms = crate::engine::sleeve::Sleeve::new(&m.params(), &lat, slots);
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
        let scale = self.insert_scale();
        if scale != 1.0 {
            let full = sim.particles.radius.clone();
            sim.set_full_radii(full, scale);
        }
        Ok((sim, choice))
    }
}

/// Spheres of a random fill: `count`, or `packing × V / mean sphere volume` (mean of
/// `r³` over the uniform radius distribution).
fn fill_count(
    region: &Region,
    count: Option<u32>,
    packing: Option<f64>,
    radius: &RadiusSpec,
) -> u32 {
    if let Some(c) = count {
        return c;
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
    (phi * region.volume() / v).round() as u32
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
            Ok(v) if v.len() == 4 && v.iter().all(|x| x.is_finite()) && v[3] > 0.0 => {
                out.push((Vec3::new(v[0], v[1], v[2]), v[3]))
            }
            _ => {
                return Err(format!(
                "{} line {}: expected four numbers `x y z radius` with radius > 0, got '{line}'",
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

#[cfg(test)]
mod tests {
    use super::*;

    const BOX: &str = r#"
version = 1
[[materials]]
name = "pom"
young = 2.9e9
poisson = 0.35
density = 1410.0
[[particles]]
kind = "list"
material = "pom"
spheres = [{ pos = [0.01, 0.02, 0.03], radius = 0.001 }]
[[walls]]
kind = "box"
name = "b"
min = [0.0, 0.0, 0.0]
max = [0.02, 0.04, 0.06]
open = ["zhi"]
[[stages]]
name = "s"
steps = 1
[stages.walls.b_zlo]
velocity = [0.0, 0.0, 0.1]
"#;

    #[test]
    fn box_builds_inward_planes_named_by_face() {
        let scene = Scene::from_str(BOX, Path::new("box.toml"), &[]).unwrap();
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
        let bad = BOX.replace("open = [\"zhi\"]", "open = [\"top\"]");
        let e = Scene::from_str(&bad, Path::new("box.toml"), &[]).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("box.toml: key `walls.0.open.0` = \"top\""),
            "{msg}"
        );
        assert!(msg.contains("xlo"), "{msg}");
    }
}
