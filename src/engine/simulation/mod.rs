//! The simulation state and the one authoritative step order.
//!
//! Velocity Verlet with rotations, in this order and nowhere else (`step()` runs one step,
//! `step_many(n)` runs n with the same arithmetic):
//!
//! 0. servo: with a force-controlled wall in the stage, its speed is set from the machine
//!    force of the previous step (such runs go one step at a time);
//! 1. first half-kick `v += ½Δt F/m`, `ω += ½Δt T/I`, then drift `x += Δt v`; the travel
//!    guard stops on NaN or a too fast particle, and the travel bound becomes the largest
//!    distance of a particle from where the last rebuild saw it (plus grain growth);
//! 2. time advances by `Δt`; with rigid bodies in the model rapier advances them one
//!    step, serially (`engine/bodies.rs`), each under the load the last force evaluation
//!    put on the walls it carries (`Simulation::body_loads`, see 6.); each wall is put on
//!    its motion (a servo moves at its speed,
//!    a wall carried by a body takes the body's new pose, rotation included),
//!    grain radii and membrane pressures follow their stage ramps, and clamped rings ride
//!    with their platens;
//! 3. the neighbour lists are rebuilt when the travel bound exceeds half the skin (or a
//!    particle and a wall together the skin); contact histories carry over;
//! 4. pair forces, by fixed blocks of rows: a pair's force and torque go to its first
//!    member's row sum, its reaction to the second member's row sum when that member lies in
//!    the same block, else to the pair's slot;
//! 5. sphere–wall forces (one slot per listed sphere–wall pair, in the same pass as 4), then
//!    membrane forces (edge springs and dashpots, follower pressure, hinges), each node
//!    summing its own in the fixed order of its incidence lists;
//! 6. gather: each particle adds to its row sum the slot reactions of its cross-block pairs
//!    (ascending pair order), its wall slots and its membrane force; then the second
//!    half-kick (fused with the next step's 1. between outputs, in `step_many`); around
//!    the gather each body's load is summed in a fixed order (the contacts on its walls
//!    and the vacuum on the sealed ends before, the clamped rings' gathered forces after);
//!    the step's energy flows go to the ledger and the overlap guard stops on the lowest
//!    offender.
//!
//! Between steps the run driver (`src/run/`) checks the stage's end condition, writes the
//! outputs whose schedule fires, and checkpoints. Every sum in 4–6 has an order fixed by the
//! particle storage order (a Morton sort of the initial positions with the membrane
//! nodes after the grains in lattice order, fixed at build), so
//! results are bitwise identical for any number of threads.
//!
//! How the passes are made fast without changing a bit of the result (packed records,
//! touch windows, the lane kernel, the fused kick–drift, the team): ARCHITECTURE.md,
//! "Performance mechanics".

/// In a pass's dispatcher: return the AVX2 build's result (`$call`, an `unsafe fn` with
/// `#[target_feature(enable = "avx2")]`) where the CPU has AVX2; elsewhere fall through
/// to the portable build that follows.
macro_rules! return_avx2_build {
    ($call:expr) => {
        #[cfg(target_arch = "x86_64")]
        {
            if $crate::engine::contact::lanes::has_avx2() {
                // SAFETY: the CPU has AVX2 (checked just above).
                return unsafe { $call };
            }
        }
    };
}

mod gather_pass;
mod guards;
mod observe;
mod pair_pass;
mod stage;
mod state;

pub use crate::engine::neighbor::WallList;
pub use crate::engine::ramp::Ramp;
pub use observe::{ContactCount, GrainSliding};
pub use stage::{CurrentStage, Entry, StageSettings};
pub use state::{
    DynamicState, Ledger, Limits, PhaseTimes, SlotOut, SlotState, Unstable, WallState,
};

use crate::engine::bodies::{Bodies, Load};
pub use crate::engine::contact::hertz_mindlin::PairOverride;
use crate::engine::contact::hertz_mindlin::{pair_table, PairConstants};
use crate::engine::contact::lanes::Sums;
use crate::engine::contact::ContactOptions;
use crate::engine::material::Material;
use crate::engine::neighbor::VerletList;
use crate::engine::particles::{ParticleId, ParticleKind, Particles};
use crate::engine::sleeve::{carry_clamped_rings, MembraneScratch, Sleeve};
use crate::engine::team::Team;
use crate::engine::walls::{Motion, Wall, WallMaterial};
use crate::engine::Vec3;
use gather_pass::Records;
use pair_pass::BlockOut;
use std::sync::Arc;

/// Rows of the pair list processed together as one block of the team. Fixed, so the blocks
/// (and the result) do not depend on the thread count.
const ROW_BLOCK: usize = 512;

/// Everything needed to advance the system by one step, in eleven parts: the particles and
/// what they meet (the model), what the run was set up with (settings), where it stands
/// (clock), the contacts, the running totals, and the engine's own bookkeeping (guards,
/// status, per-particle constants, growth, passes). Each part is a plain field, so the
/// passes reach what they read by field access.
pub struct Simulation {
    /// Particles.
    pub particles: Particles,
    /// What the particles meet: the material table, the walls and the membranes.
    pub model: Model,
    /// What the run was set up with: the time step, gravity and the contact law options.
    pub settings: Settings,
    /// Where the run stands: the step count, the simulated time and the stage in progress.
    pub clock: Clock,
    /// The neighbour lists with their contact histories, the contact constants, and the
    /// slots of the last force evaluation.
    pub contacts: Contacts,
    /// What the run has summed: the energy flows and the time spent in each phase.
    pub totals: Totals,
    /// The instability guards, their settings and their last finding.
    guards: Guards,
    /// What the next step must redo or write.
    status: StepStatus,
    /// What holds each particle: the prescribed ones, and what is derived per particle
    /// for the kick and the wall list.
    per_particle: PerParticle,
    /// The grains' radius scale, its stage ramp and their full-size radii.
    growth: Growth,
    /// How the passes run: packed records, row blocks, work arrays and threads.
    passes: Passes,
}

/// What the particles meet besides each other: the material table, the walls and the
/// membranes (their stage state, a wall's offset and velocity or a membrane's pressure,
/// included).
pub struct Model {
    /// Material table.
    pub materials: Vec<Material>,
    /// Walls.
    pub walls: Vec<Wall>,
    /// Membranes (edge springs, dashpots and follower pressure on node particles).
    pub membranes: Vec<Sleeve>,
    /// Rigid bodies and their joints (rapier), empty unless a device has them.
    pub bodies: Option<Bodies>,
}

/// What the run was set up with and keeps for its whole length.
pub struct Settings {
    /// Time step \[s\].
    pub dt: f64,
    /// Gravity [m/s²].
    pub gravity: Vec3,
    /// Contact law options.
    pub opts: ContactOptions,
}

/// Where the run stands.
pub struct Clock {
    /// Steps since the start of the run.
    pub step: u64,
    /// Simulated time \[s\].
    pub time: f64,
    /// The stage in progress: the walls' motions, when it started and where the walls
    /// stood then.
    pub stage: CurrentStage,
}

/// What the run has summed since it began.
#[derive(Default)]
pub struct Totals {
    /// Energy flows since the run began (checkpointed).
    pub ledger: Ledger,
    /// Wall-clock time spent in each phase since the simulation was built.
    pub phase_times: PhaseTimes,
}

/// The neighbour lists and, one slot per entry of them, what the last force evaluation
/// left (results, states, and for pairs the cross-block index), with the contact
/// constants.
pub struct Contacts {
    /// The neighbour lists: candidate pairs and sphere–wall entries, with their contact
    /// histories.
    pub lists: NeighborLists,
    /// The contact constants of every material pair and wall entry.
    tables: ContactTables,
    /// The pair list's slots: owners, results, states and the cross-block index.
    pairs: PairSlots,
    /// The sphere–wall list's results and states.
    walls: WallSlots,
}

/// What the passes run with besides the state they advance: the packed records, the row
/// blocks, the work arrays and the team of threads.
struct Passes {
    /// The particles' numbers packed for the pair loop and which copy of the motion is
    /// current ([`Records`]): the fused drift writes the grains' motion to the records
    /// only (membrane nodes' to the arrays too), and the last step of a batch (or a
    /// rebuild, or an error) copies them back ([`Simulation::sync_soa`]).
    records: Records,
    /// Where the fixed row blocks start in the particles, pairs and wall entries.
    blocks: RowBlocks,
    /// The passes' work arrays.
    work: Work,
    /// The threads that run the step's passes ([`crate::engine::team`]).
    team: Arc<Team>,
}

/// The neighbour lists, rebuilt together when the travel bound exceeds the skin (step 3);
/// the slots of their entries are the simulation's.
pub struct NeighborLists {
    /// Candidate pairs within the skin, with their tangential and rolling histories.
    pub verlet: VerletList,
    /// Candidate sphere–wall entries within the skin, with their histories.
    pub wall_list: WallList,
}

/// Grain growth to full size (a preparation stage): the grains' radii are `scale ×` their
/// full-size radii, the scale following the stage's ramp.
struct Growth {
    /// Full-size radius of every particle \[m\]; grains have `scale ×` this.
    full_radius: Vec<f64>,
    /// Current grain radius scale [-] (1 outside a growth stage).
    scale: f64,
    /// Radius scale ramp of the stage (from the scale at its start) [-].
    ramp: Ramp,
}

/// The contact constants, computed once from the materials and walls (a stage may
/// change their friction).
struct ContactTables {
    /// Pair constants of materials `a`, `b` at `a * n_mat + b`.
    pair: Vec<PairConstants>,
    /// Constants of wall `w` with material `m` at `w * n_mat + m`.
    wall: Vec<PairConstants>,
    /// Number of materials.
    n_mat: usize,
    /// The scene's sliding and rolling friction of each pair then each wall table entry
    /// (a stage may override them).
    base_friction: Vec<(f64, f64)>,
}

/// The fixed blocks of rows that the team's passes split the work into (so the blocks,
/// and the result, do not depend on the thread count).
#[derive(Default)]
struct RowBlocks {
    /// Particle boundaries of the row blocks.
    rows: Vec<usize>,
    /// Pair-list boundaries of the row blocks (fixed between rebuilds).
    pairs: Vec<usize>,
    /// Wall-list boundaries of the row blocks (fixed between rebuilds).
    walls: Vec<usize>,
}

/// The particles whose motion is prescribed, and what is derived per particle slot from
/// them, the particle arrays and the membranes (after building, restoring or changing
/// clamps).
#[derive(Default)]
struct PerParticle {
    /// `½Δt/m` and `½Δt/I` of every particle (0 for what does not move or spin).
    half_inv: Vec<(f64, f64)>,
    /// Particles held by a membrane clamp (they move with their platen, touch no wall).
    clamped: Vec<bool>,
    /// The first particle slot whose motion a fused drift also writes to the particle
    /// arrays ([`Simulation::gather_pass`]): the lowest membrane node, or the particle
    /// count without membranes.
    soa_from: usize,
    /// Particles whose motion is prescribed, by id ([`Simulation::prescribe`]).
    prescribed: Vec<ParticleId>,
}

/// The slots of the pair list ([`NeighborLists::verlet`]), one per pair, and the
/// cross-block index the gather reads.
#[derive(Default)]
struct PairSlots {
    /// First member `i` of each pair.
    first: Vec<u32>,
    /// Outputs of the last force evaluation.
    out: Vec<SlotOut>,
    /// States of the last force evaluation.
    state: Vec<SlotState>,
    /// Transposed index restricted to pairs whose first member lies in an earlier row
    /// block than the second (the only reactions the gather still has to add).
    xcol_start: Vec<u32>,
    /// Pair indices of those cross-block pairs, by second member, ascending.
    xcol_pair: Vec<u32>,
}

/// The slots of the sphere–wall list ([`NeighborLists::wall_list`]), one per entry.
#[derive(Default)]
struct WallSlots {
    /// Forces and torques on the particles of the last force evaluation.
    out: Vec<SlotOut>,
    /// States of the last force evaluation.
    state: Vec<SlotState>,
}

/// The instability guards: their settings, what they derive from the particles, and the
/// last pair pass's finding.
struct Guards {
    /// Settings ([`Simulation::set_limits`]).
    limits: Limits,
    /// Materials of membrane nodes, by material index: their contacts get
    /// `limits.max_overlap_ratio_membrane`.
    membrane_material: Vec<bool>,
    /// Smallest radius \[m\] (the travel guard uses it).
    r_min: f64,
    /// The breach of the overlap bound the last evaluation found, if any: its lowest
    /// breaching particle's worst contact, as the pass saw it ([`guards::Breach`]).
    overlap_breach: Option<guards::Breach>,
}

/// What the next step must redo or write.
struct StepStatus {
    /// Bound on the travel of any particle since the last rebuild \[m\] (infinite: the
    /// next step rebuilds): the largest distance of a particle from its position at the
    /// rebuild, measured at each drift, plus the grain growth since the rebuild and any
    /// clamped-ring correction since the drift.
    travel: f64,
    /// Each particle's position at the last rebuild (the reference of `travel`).
    travel_ref: Vec<Vec3>,
    /// The largest radius change summed over the steps since the last rebuild \[m\].
    grown: f64,
    /// Whether the forces of the current state have been computed.
    forces_ready: bool,
    /// Whether the bodies' loads are those of the stored forces under the current
    /// stage (a restore or a stage entry sums them again before the next step).
    loads_ready: bool,
    /// Write every touching pair's force to its slot in the next pair pass (outputs read
    /// them).
    record_slots: bool,
}

/// Work arrays of the passes, kept between steps to spare their allocation.
#[derive(Default)]
struct Work {
    /// Each particle's sums from its row block of the pair pass.
    row_total: Vec<Sums>,
    /// Per-block breach, dissipation and wall work of the pair pass.
    block_energy: Vec<BlockOut>,
    /// Per-block largest speed and travel offender of the gather pass.
    gather_parts: Vec<(f64, u32)>,
    /// Membrane work arrays ([`MembraneScratch`]).
    membrane: MembraneScratch,
    /// Membrane forces on each particle this step (empty without membranes).
    ext_force: Vec<Vec3>,
    /// This step's energy flows, summed by the force passes.
    step_energy: Ledger,
    /// Each rigid body's load from the last force evaluation (empty without bodies).
    body_loads: Vec<Load>,
    /// The clamped ring nodes whose gathered forces complete the bodies' loads.
    ring_arms: Vec<RingArm>,
    /// The outside pressure's force on each sealed end riding on a body: the body, the
    /// force \[N\] and where it acts \[m\] (for the ledger's `caps`).
    cap_loads: Vec<(usize, Vec3, Vec3)>,
    /// Each rigid body's centre of mass at the force evaluation \[m\] (kept to spare the
    /// allocation).
    body_centres: Vec<Vec3>,
}

/// A clamped ring node riding on a body's wall, for the second part of the body loads.
#[derive(Clone, Copy, Debug)]
struct RingArm {
    /// The body carrying the node's wall.
    body: usize,
    /// The node's particle slot.
    node: usize,
    /// From the body's centre of mass to the node at the force evaluation \[m\].
    arm: Vec3,
    /// The wall's normal, for a radially free ring (it pushes along it only).
    normal: Option<Vec3>,
}

impl Simulation {
    /// A simulation of `particles` and `walls`; `pair_override` replaces the mixed
    /// `μ, e, μ_r` of material pairs `(a, b)`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        particles: Particles,
        materials: Vec<Material>,
        pair_override: &[PairOverride],
        walls: Vec<Wall>,
        gravity: Vec3,
        dt: f64,
        opts: ContactOptions,
        skin: f64,
    ) -> Simulation {
        let n_mat = materials.len();
        let mut pair_consts = pair_table(&materials, pair_override);
        let mut wall_consts = Vec::with_capacity(walls.len() * n_mat);
        for w in &walls {
            let wm = match w.material {
                WallMaterial::Rigid => None,
                WallMaterial::Material(id) => Some(&materials[id.0 as usize]),
            };
            for m in &materials {
                wall_consts.push(PairConstants::against_wall(
                    m,
                    wm,
                    w.friction,
                    w.restitution,
                ));
            }
        }
        for c in pair_consts.iter_mut().chain(wall_consts.iter_mut()) {
            *c = c.with_damping(opts.damping);
        }
        let nw = walls.len();
        let mut sim = Simulation {
            particles,
            clock: Clock {
                step: 0,
                time: 0.0,
                stage: CurrentStage {
                    motions: vec![Motion::Fixed; nw],
                    start_time: 0.0,
                    origin: walls.iter().map(|w| w.offset).collect(),
                },
            },
            model: Model {
                materials,
                walls,
                membranes: Vec::new(),
                bodies: None,
            },
            settings: Settings { dt, gravity, opts },
            totals: Totals::default(),
            contacts: Contacts {
                lists: NeighborLists {
                    verlet: VerletList::new(skin),
                    wall_list: WallList::default(),
                },
                tables: ContactTables {
                    pair: pair_consts,
                    wall: wall_consts,
                    n_mat,
                    base_friction: Vec::new(),
                },
                pairs: PairSlots::default(),
                walls: WallSlots::default(),
            },
            per_particle: PerParticle::default(),
            guards: Guards {
                limits: Limits::default(),
                membrane_material: vec![false; n_mat],
                r_min: 0.0,
                overlap_breach: None,
            },
            status: StepStatus {
                travel: f64::INFINITY, // no lists yet: the first step builds them
                travel_ref: Vec::new(),
                grown: 0.0,
                forces_ready: false,
                loads_ready: false,
                record_slots: true,
            },
            growth: Growth {
                full_radius: Vec::new(),
                scale: 1.0,
                ramp: Ramp::hold(1.0),
            },
            passes: Passes {
                records: Records::default(),
                blocks: RowBlocks::default(),
                work: Work::default(),
                team: Arc::default(),
            },
        };
        let tables = &mut sim.contacts.tables;
        tables.base_friction = tables
            .pair
            .iter()
            .chain(&tables.wall)
            .map(|c| (c.friction, c.rolling_friction))
            .collect();
        sim.growth.full_radius = sim.particles.radius.clone();
        sim.derive_particle_constants();
        sim.apply_overlap_limits();
        sim
    }

    /// Give the grains their full-size radii `full` (by slot) and start them at
    /// `scale × full` (a growth stage brings them to full size; masses stay those of the
    /// full size).
    pub fn set_full_radii(&mut self, full: Vec<f64>, scale: f64) {
        assert_eq!(full.len(), self.particles.len());
        let p = &mut self.particles;
        for ((r, k), f) in p.radius.iter_mut().zip(&p.kind).zip(&full) {
            if *k == ParticleKind::Grain {
                *r = f * scale;
            }
        }
        self.growth.full_radius = full;
        self.growth.scale = scale;
        self.growth.ramp = Ramp::hold(scale);
        self.derive_particle_constants();
        self.invalidate_lists();
        self.status.forces_ready = false;
    }

    /// The instability guards.
    pub fn limits(&self) -> &Limits {
        &self.guards.limits
    }

    /// Set the instability guards (the overlap bound of every contact kind with them).
    pub fn set_limits(&mut self, limits: Limits) {
        self.guards.limits = limits;
        self.apply_overlap_limits();
    }

    /// Sliding (`mu`) and rolling (`mu_r`) friction of every contact (pairs and walls)
    /// for the stage just begun, e.g. a frictionless preparation; `None` restores the
    /// scene's values.
    pub fn set_stage_friction(&mut self, mu: Option<f64>, mu_r: Option<f64>) {
        let tables = &mut self.contacts.tables;
        let consts = tables.pair.iter_mut().chain(&mut tables.wall);
        for (c, &(b, b_r)) in consts.zip(&tables.base_friction) {
            c.friction = mu.unwrap_or(b);
            c.rolling_friction = mu_r.unwrap_or(b_r);
        }
    }

    /// Full-size radius of every particle slot \[m\].
    pub fn full_radius(&self) -> &[f64] {
        &self.growth.full_radius
    }

    /// Current grain radius scale [-] (1 unless grains are growing to full size).
    pub fn radius_scale(&self) -> f64 {
        self.growth.scale
    }

    /// Set the grain radius scale target of the stage just begun: ramped linearly from
    /// the current scale to `target` over `duration`; `None` keeps the current scale.
    pub fn begin_stage_growth(&mut self, target: Option<(f64, f64)>) {
        let (t, d) = target.unwrap_or((self.growth.scale, 0.0));
        self.growth.ramp = Ramp {
            from: self.growth.scale,
            to: t,
            duration: d,
        };
    }

    /// Hold (or release) every node of each membrane: `holds[m]`. Held nodes stop where
    /// they are and touch no wall (a sleeve lining its mould). After
    /// [`Simulation::restore`] pass `rebuild = false`.
    pub fn set_membrane_holds(&mut self, holds: &[bool], rebuild: bool) {
        let mut changed = false;
        for (m, &h) in self.model.membranes.iter_mut().zip(holds) {
            if m.held != h {
                m.held = h;
                changed = true;
            }
        }
        if !changed {
            return;
        }
        for m in &self.model.membranes {
            if m.held {
                for &s in &m.slots {
                    self.particles.vel[s as usize] = Vec3::zeros();
                }
            }
        }
        self.derive_particle_constants();
        if rebuild {
            self.invalidate_lists();
        }
    }

    /// Add this step's energy flows to the ledger, with the clamps' work on the rings
    /// riding on walls (reaction `−F` on a held ring, its normal part on a radially free
    /// one, times the ring's velocity).
    fn add_step_energy(&mut self) {
        let p = &self.particles;
        let mut clamp = 0.0;
        for m in &self.model.membranes {
            let Some(cw) = m.clamp_walls else { continue };
            if m.held {
                continue;
            }
            let half = m.clamped.len() / 2;
            for (q, &c) in m.clamped.iter().enumerate() {
                let i = m.slots[c as usize] as usize;
                let wall = &self.model.walls[cw[(q >= half) as usize]];
                // The ring moves with the wall (along its normal, for a radially free
                // ring) at the time of the forces; the arrays hold later velocities.
                let f = p.force[i];
                let v = wall.velocity_at(&p.pos[i]);
                clamp -= match wall.plane().filter(|_| m.radial_free) {
                    Some((_, n)) => f.dot(&n) * v.dot(&n),
                    None => f.dot(&v),
                } * self.settings.dt;
            }
        }
        let s = self.passes.work.step_energy;
        let l = &mut self.totals.ledger;
        l.platen += s.platen + clamp;
        l.clamp += clamp;
        l.vacuum += s.vacuum;
        l.damping += s.damping;
        l.friction += s.friction;
        l.stiffness += s.stiffness;
    }

    /// Whether any wall is force-controlled in the current stage.
    fn has_servo(&self) -> bool {
        self.clock
            .stage
            .motions
            .iter()
            .any(|m| matches!(m, Motion::Servo { .. }))
    }

    /// Set the speed of every force-controlled wall from its machine force (before a step).
    fn servo_update(&mut self) {
        for w in 0..self.model.walls.len() {
            if let Motion::Servo {
                force,
                gain,
                max_speed,
            } = self.clock.stage.motions[w]
            {
                let crate::engine::walls::Shape::Plane { normal, .. } = self.model.walls[w].shape
                else {
                    continue;
                };
                let err = self.machine_force(w) - force;
                let speed = (gain * err).clamp(-max_speed, max_speed);
                self.model.walls[w].velocity = -normal * speed;
            }
        }
    }

    /// Advance the rigid bodies one step under the sample's loads of the last force
    /// evaluation (serial, in body order).
    fn advance_bodies(&mut self) {
        let Some(b) = self.model.bodies.as_mut() else {
            return;
        };
        let t0 = std::time::Instant::now();
        b.advance(&self.passes.work.body_loads);
        // The outside pressure's work on the sealed ends over the bodies' step.
        let dt = self.settings.dt;
        for &(body, f, at) in &self.passes.work.cap_loads {
            self.totals.ledger.caps += f.dot(&b.frame(body).velocity_at(&at)) * dt;
        }
        self.totals.phase_times.bodies += t0.elapsed().as_secs_f64();
    }

    /// The force passes and the gather (with the kick and drift asked for), and around
    /// the gather the two parts of the bodies' loads: the one place a force evaluation
    /// runs.
    fn evaluate(&mut self, kick: bool, drift: bool) -> (f64, u32) {
        self.compute_forces();
        let with_bodies = self.model.bodies.is_some();
        if with_bodies {
            let t0 = std::time::Instant::now();
            self.start_body_loads();
            self.totals.phase_times.bodies += t0.elapsed().as_secs_f64();
        }
        let t1 = std::time::Instant::now();
        let r = self.gather_pass(kick, drift);
        let t2 = std::time::Instant::now();
        self.totals.phase_times.gather += (t2 - t1).as_secs_f64();
        if with_bodies {
            self.finish_body_loads();
            self.totals.phase_times.bodies += t2.elapsed().as_secs_f64();
        }
        self.status.loads_ready = true;
        r
    }

    /// Sum the bodies' loads of the stored forces again if a restore or a stage entry
    /// left them behind (the particles stand where those forces were computed, and the
    /// arrays are current).
    fn ensure_body_loads(&mut self) {
        if self.status.loads_ready || self.model.bodies.is_none() {
            return;
        }
        self.start_body_loads();
        self.finish_body_loads();
        self.status.loads_ready = true;
    }

    /// Add the rigid bodies (after the walls they carry; a stage binds a wall to a body
    /// with [`Motion::Body`]).
    pub fn add_bodies(&mut self, bodies: Bodies) {
        self.model.bodies = Some(bodies);
        self.status.forces_ready = false;
    }

    /// Add a membrane: its nodes stop spinning, its clamped nodes stop moving, and its
    /// node pairs leave the contact list.
    pub fn add_membrane(&mut self, mut m: Sleeve) {
        // Distances of radially free rings to their platens, from the built geometry (so a
        // resumed run, rebuilt from the scene, has the same).
        if let (true, Some([wa, wb])) = (m.radial_free, m.clamp_walls) {
            let half = m.clamped.len() / 2;
            m.ring_offset = m
                .clamped
                .iter()
                .enumerate()
                .map(|(q, &c)| {
                    let w = &self.model.walls[if q < half { wa } else { wb }];
                    w.plane().map_or(0.0, |(x0, n)| {
                        (self.particles.pos[m.slots[c as usize] as usize] - x0).dot(&n)
                    })
                })
                .collect();
        }
        for &s in &m.slots {
            self.guards.membrane_material[self.particles.material[s as usize].0 as usize] = true;
        }
        self.model.membranes.push(m);
        self.apply_overlap_limits();
        self.passes.work.ext_force = vec![Vec3::zeros(); self.particles.len()];
        self.derive_particle_constants();
        self.invalidate_lists();
        self.status.forces_ready = false;
    }

    /// Recompute what is derived from the particle arrays (after building or restoring).
    fn derive_particle_constants(&mut self) {
        let p = &self.particles;
        let half = 0.5 * self.settings.dt;
        self.per_particle.half_inv = (0..p.len())
            .map(|i| {
                // A membrane node is a piece of sheet, not a ball: it does not spin.
                let rot = if p.kind[i] == ParticleKind::MembraneNode {
                    0.0
                } else {
                    half / p.inertia[i]
                };
                (half / p.mass[i], rot)
            })
            .collect();
        if !self.per_particle.prescribed.is_empty() {
            let slot = p.index_of_ids();
            for id in &self.per_particle.prescribed {
                self.per_particle.half_inv[slot[id.0 as usize]] = (0.0, 0.0);
            }
        }
        self.per_particle.clamped = vec![false; p.len()];
        for m in &self.model.membranes {
            let held = m.slots.iter().map(|&s| s as usize);
            let rings = m.clamped.iter().map(|&c| m.slots[c as usize] as usize);
            let fixed: Vec<usize> = if m.held {
                held.collect()
            } else {
                rings.collect()
            };
            for i in fixed {
                // Radially free rings keep their mass: the drift moves them in the plane
                // of their platen, and `carry_clamped_rings` ties their axial position.
                if m.held || !m.radial_free || m.clamp_walls.is_none() {
                    self.per_particle.half_inv[i] = (0.0, 0.0);
                }
                self.per_particle.clamped[i] = true;
            }
        }
        // Within a batch of steps the ring carrier reads the clamped nodes' motion in the
        // particle arrays (the sleeve's force passes read the records); the grains stay
        // in the packed records alone until the batch ends. Nodes are stored after the
        // grains, so one bound covers them, and the grains' 72 bytes of motion a step
        // are not written twice.
        self.per_particle.soa_from = self
            .model
            .membranes
            .iter()
            .filter_map(|m| m.slots.iter().min())
            .min()
            .map_or(p.len(), |&s| s as usize);
        self.guards.r_min = p.radius.iter().cloned().fold(f64::INFINITY, f64::min);
        let n = p.len();
        let blocks = &mut self.passes.blocks;
        blocks.rows = (0..n)
            .step_by(ROW_BLOCK)
            .chain(std::iter::once(n))
            .collect();
        if blocks.rows.len() == 1 {
            blocks.rows.insert(0, 0);
        }
        self.derive_pair_owners();
    }

    fn derive_pair_owners(&mut self) {
        let n = self.particles.len();
        let v = &self.contacts.lists.verlet;
        let pairs = &mut self.contacts.pairs;
        pairs.first = vec![0; v.len()];
        pairs.xcol_start = vec![0; n + 1];
        pairs.xcol_pair.clear();
        if v.row_start.len() != n + 1 {
            return;
        }
        for i in 0..n {
            for k in v.row_start[i]..v.row_start[i + 1] {
                pairs.first[k as usize] = i as u32;
            }
        }
        let block_of = |i: usize| i / ROW_BLOCK;
        for j in 0..n {
            for c in v.col_start[j]..v.col_start[j + 1] {
                let k = v.col_pair[c as usize];
                if block_of(pairs.first[k as usize] as usize) != block_of(j) {
                    pairs.xcol_pair.push(k);
                }
            }
            pairs.xcol_start[j + 1] = pairs.xcol_pair.len() as u32;
        }
    }

    /// Where the row blocks start in the pair and wall lists (after a rebuild or a restore).
    fn derive_block_bounds(&mut self) {
        let (rs, ws) = (
            &self.contacts.lists.verlet.row_start,
            &self.contacts.lists.wall_list.start,
        );
        if rs.len() == self.particles.len() + 1 && ws.len() == rs.len() {
            let blocks = &mut self.passes.blocks;
            blocks.pairs = blocks.rows.iter().map(|&b| rs[b] as usize).collect();
            blocks.walls = blocks.rows.iter().map(|&b| ws[b] as usize).collect();
        }
    }

    /// Pair constants of two materials.
    pub fn pair(&self, a: usize, b: usize) -> &PairConstants {
        let t = &self.contacts.tables;
        &t.pair[a * t.n_mat + b]
    }

    /// Pair constants of wall `w` with material `m`.
    pub fn wall_pair(&self, w: usize, m: usize) -> &PairConstants {
        let t = &self.contacts.tables;
        &t.wall[w * t.n_mat + m]
    }

    /// Begin a stage: walls move by `motions` relative to where they are now.
    pub fn begin_stage(&mut self, motions: Vec<Motion>) {
        assert_eq!(motions.len(), self.model.walls.len());
        self.clock.stage = CurrentStage {
            motions,
            start_time: self.clock.time,
            origin: self.model.walls.iter().map(|w| w.offset).collect(),
        };
    }

    /// Switch walls on or off (a removed mould); the wall list is rebuilt at the next step
    /// when a wall changed. After [`Simulation::restore`], pass `rebuild = false`: the
    /// restored lists were built with these flags.
    pub fn set_active_walls(&mut self, active: &[bool], rebuild: bool) {
        let mut changed = false;
        for (w, &a) in self.model.walls.iter_mut().zip(active) {
            if w.active != a {
                w.active = a;
                changed = true;
            }
        }
        if changed && rebuild {
            self.invalidate_lists();
        }
    }

    /// Set the membranes' pressure targets for the stage just begun: `(target, ramp)` per
    /// membrane, ramped from the current pressure; `None` keeps the current one.
    pub fn begin_stage_membranes(&mut self, targets: &[Option<(f64, f64)>]) {
        for (m, t) in self.model.membranes.iter_mut().zip(targets) {
            let (target, ramp) = t.unwrap_or((m.pressure, 0.0));
            m.ramp = Ramp {
                from: m.pressure,
                to: target,
                duration: ramp,
            };
        }
        // Clamped rings take their platen's velocity before the stage's first drift.
        let motions = &self.clock.stage.motions;
        let walls = &self.model.walls;
        let moving: Vec<Wall> = walls
            .iter()
            .zip(motions)
            .map(|(w, m)| {
                let mut w = w.clone();
                if !matches!(m, Motion::Servo { .. } | Motion::Body(_)) {
                    (w.velocity, w.spin) = (m.at(0.0).1, Vec3::zeros());
                }
                w
            })
            .collect();
        carry_clamped_rings(&self.model.membranes, &mut self.particles, None, |w| {
            &moving[w]
        });
    }

    /// Prescribe the motion of the particles `ids`: each keeps the velocity and spin it has
    /// now for the rest of the run. The forces and torques on them are still computed (and
    /// read by outputs), and their partners feel them as usual; they just do not move them.
    pub fn prescribe(&mut self, ids: Vec<ParticleId>) {
        self.per_particle.prescribed = ids;
        self.derive_particle_constants();
    }

    /// The particles whose motion is prescribed ([`Simulation::prescribe`]), by id.
    pub fn prescribed(&self) -> &[ParticleId] {
        &self.per_particle.prescribed
    }

    /// Whether particle slot `i` is held by a membrane clamp.
    pub fn is_clamped(&self, i: usize) -> bool {
        self.per_particle.clamped.get(i).copied().unwrap_or(false)
    }

    fn rebuild(&mut self) {
        // The rebuild's own rayon passes need the pool's threads.
        self.passes.team.dismiss();
        self.sync_soa();
        let p = &self.particles;
        let verlet = &mut self.contacts.lists.verlet;
        if self.model.membranes.is_empty() {
            verlet.rebuild(&p.pos, &p.radius, self.settings.opts.rolling);
        } else {
            let bonded: Vec<bool> = p
                .kind
                .iter()
                .map(|k| *k == ParticleKind::MembraneNode)
                .collect();
            verlet.rebuild_excluding(&p.pos, &p.radius, self.settings.opts.rolling, &bonded);
        }
        self.derive_pair_owners();
        self.contacts.pairs.out = vec![SlotOut::default(); self.contacts.lists.verlet.len()];
        self.contacts.pairs.state = vec![0; self.contacts.lists.verlet.len()];
        // Clamped membrane nodes ride on their platens: no wall contacts.
        let p = &self.particles;
        let wl = &mut self.contacts.lists.wall_list;
        wl.rebuild(
            &p.pos,
            &p.radius,
            &self.model.walls,
            &self.per_particle.clamped,
            self.contacts.lists.verlet.skin,
            self.settings.opts.rolling,
        );
        self.contacts.walls.out = vec![SlotOut::default(); wl.particle.len()];
        self.contacts.walls.state = vec![0; wl.particle.len()];
        self.status.travel = 0.0;
        self.status.grown = 0.0;
        self.status.travel_ref.clone_from(&self.particles.pos);
        self.derive_block_bounds();
    }

    /// Rule: something changed that the neighbour lists cannot follow (radii, walls
    /// switched, clamps, membranes added): the travel bound is set beyond any skin, so the
    /// next step rebuilds (a rebuild resets it to 0).
    fn invalidate_lists(&mut self) {
        self.status.travel = f64::INFINITY;
    }

    fn needs_rebuild(&self) -> bool {
        if self.contacts.lists.verlet.row_start.len() != self.particles.len() + 1 {
            return true;
        }
        let skin = self.contacts.lists.verlet.skin;
        if self.status.travel > 0.5 * skin {
            return true;
        }
        let wl = &self.contacts.lists.wall_list;
        let t = self.status.travel;
        self.model
            .walls
            .iter()
            .enumerate()
            .any(|(k, w)| t + wl.moved(k, w, t) > skin)
    }

    /// Step 2's drives at the current time, in this order: the walls on their paths, the
    /// grain growth ramp, the membranes' pressure ramps, and the clamped rings carried by
    /// their platens.
    fn advance_drives(&mut self) {
        let tau = self.clock.time - self.clock.stage.start_time;
        self.move_walls(tau);
        self.grow_grains(tau);
        self.ramp_pressures(tau);
        self.carry_rings();
    }

    /// Place the walls at `tau` into the stage \[s\].
    fn move_walls(&mut self, tau: f64) {
        for (k, w) in self.model.walls.iter_mut().enumerate() {
            match self.clock.stage.motions[k] {
                Motion::Servo { .. } => {
                    // Speed set by `servo_update` before the step.
                    w.offset += w.velocity * self.settings.dt;
                    continue;
                }
                Motion::Body(b) => {
                    // Advanced by `advance_bodies` before the step.
                    let bodies = self
                        .model
                        .bodies
                        .as_ref()
                        .expect("a wall carried by a body");
                    let f = bodies.frame(b);
                    w.rotation = Some(f.rotation);
                    w.offset = f.translation;
                    w.spin = f.spin;
                    w.velocity = f.velocity_at(&w.anchor());
                    continue;
                }
                _ => {}
            }
            let (d, v) = self.clock.stage.motions[k].at(tau);
            w.offset = self.clock.stage.origin[k] + d;
            w.velocity = v;
        }
    }

    /// Grain growth (preparation): radii follow the stage's scale ramp at `tau` \[s\]; the
    /// travel bound grows by the largest radius change, so the lists stay valid.
    fn grow_grains(&mut self, tau: f64) {
        let s = self.growth.ramp.at(tau);
        if s != self.growth.scale {
            self.stale_packed();
            let p = &mut self.particles;
            let mut grow = 0.0f64;
            for i in 0..p.len() {
                if p.kind[i] == ParticleKind::Grain {
                    let r = self.growth.full_radius[i] * s;
                    grow = grow.max((r - p.radius[i]).abs());
                    p.radius[i] = r;
                }
            }
            self.growth.scale = s;
            self.status.travel += grow;
            self.status.grown += grow;
        }
    }

    /// Each membrane's pressure from its stage ramp at `tau` \[s\].
    fn ramp_pressures(&mut self, tau: f64) {
        for m in &mut self.model.membranes {
            m.pressure = m.ramp.at(tau);
        }
    }

    /// The clamped rings carried by their platens ([`carry_clamped_rings`]); the travel
    /// bound grows by the largest correction.
    fn carry_rings(&mut self) {
        let walls = &self.model.walls;
        // Fresh records follow the carried nodes (so a sleeve's rings do not cost a
        // refresh of every record each step).
        let pk = self.passes.records.fresh_mut();
        let moved = carry_clamped_rings(&self.model.membranes, &mut self.particles, pk, |w| {
            &walls[w]
        });
        self.status.travel += moved;
    }

    /// Compute the forces of the current state if they are not yet known (first step).
    pub fn prepare(&mut self) -> Result<(), Unstable> {
        if !self.status.forces_ready {
            self.advance_drives();
            if self.needs_rebuild() {
                self.rebuild();
            }
            self.status.record_slots = true;
            // No time has passed at this evaluation: the contact histories keep what they
            // held (zero for a fresh build), as in LIGGGHTS's setup, which computes the
            // forces with the step's trial increment but stores none. The first step then
            // adds the first increment, so the history at step n holds n of them.
            let v = &self.contacts.lists.verlet;
            let w = &self.contacts.lists.wall_list;
            let kept = [
                v.hist_t.clone(),
                v.hist_r.clone(),
                w.hist_t.clone(),
                w.hist_r.clone(),
            ];
            self.evaluate(false, false);
            let [vt, vr, wt, wr] = kept;
            let v = &mut self.contacts.lists.verlet;
            (v.hist_t, v.hist_r) = (vt, vr);
            let w = &mut self.contacts.lists.wall_list;
            (w.hist_t, w.hist_r) = (wt, wr);
            self.status.forces_ready = true;
            self.check_overlap()?;
        }
        Ok(())
    }

    /// Advance by one step in the documented order.
    pub fn step(&mut self) -> Result<(), Unstable> {
        self.step_many(1)
    }

    /// Advance by `count` steps in the documented order. Between two of these steps the
    /// second half-kick of one and the first half-kick and drift of the next share one
    /// pass over the particles; the arithmetic is exactly that of `count` calls to
    /// [`Simulation::step`], so results do not depend on how a run is cut into calls.
    pub fn step_many(&mut self, count: u64) -> Result<(), Unstable> {
        if self.has_servo() {
            // A servo reads the machine force of the previous step through the particle
            // arrays: no fusion.
            for _ in 0..count {
                self.prepare()?;
                self.servo_update();
                self.step_block(1)?;
            }
            return Ok(());
        }
        self.step_block(count)
    }

    fn step_block(&mut self, count: u64) -> Result<(), Unstable> {
        if count == 0 {
            return Ok(());
        }
        // Whatever happened between calls may have moved particles.
        self.stale_packed();
        let r = self.step_batch(count);
        // Every exit leaves the particle arrays current (outputs and checkpoints read them).
        self.sync_soa();
        r
    }

    fn step_batch(&mut self, count: u64) -> Result<(), Unstable> {
        self.prepare()?;
        self.ensure_body_loads();
        let t0 = std::time::Instant::now();
        // 1. half-kick and drift of the first step
        self.kick_drift()?;
        self.totals.phase_times.integrate += t0.elapsed().as_secs_f64();
        for s in 1..=count {
            let t1 = std::time::Instant::now();
            // 2. time, bodies and walls
            self.clock.step += 1;
            self.clock.time += self.settings.dt;
            self.advance_bodies();
            self.advance_drives();
            // 3. neighbours
            if self.needs_rebuild() {
                self.rebuild();
            }
            let t2 = std::time::Instant::now();
            self.totals.phase_times.neighbors += (t2 - t1).as_secs_f64();
            // 4.–5. pair, wall and membrane forces (every slot on the last step, which
            // outputs may read)
            let last = s == count;
            self.status.record_slots = last;
            // 6. gather and second half-kick (fused with 1. of the next step), the
            // bodies' loads around the gather
            let r = self.evaluate(true, !last);
            let fused = (!last).then_some(r);
            let t4 = std::time::Instant::now();
            self.add_step_energy();
            self.totals.phase_times.gather += t4.elapsed().as_secs_f64();
            self.check_overlap()?;
            if let Some((max_d2, bad)) = fused {
                self.finish_drift(max_d2, bad)?;
            }
        }
        Ok(())
    }

    /// Steps 4–5, the one place they run (for the first evaluation and every step), timed.
    fn compute_forces(&mut self) {
        self.passes.work.step_energy = Ledger::default();
        let t0 = std::time::Instant::now();
        self.compute_pairs();
        let t1 = std::time::Instant::now();
        self.compute_membranes();
        self.totals.phase_times.pairs += (t1 - t0).as_secs_f64();
        self.totals.phase_times.membranes += t1.elapsed().as_secs_f64();
    }

    /// Membrane forces ([`Sleeve::forces`]) into `ext_force`, and their energy flows.
    fn compute_membranes(&mut self) {
        if self.model.membranes.is_empty() {
            return;
        }
        for m in &self.model.membranes {
            let (damping, vacuum) = m.forces(
                &self.passes.records.packed,
                self.settings.dt,
                &self.passes.team,
                &mut self.passes.work.membrane,
                &mut self.passes.work.ext_force,
            );
            self.passes.work.step_energy.damping += damping;
            if let Some(vacuum) = vacuum {
                self.passes.work.step_energy.vacuum += vacuum;
            }
        }
    }

    /// Snapshot of the dynamic state for a checkpoint.
    pub fn dynamic_state(&self) -> DynamicState {
        DynamicState {
            particles: self.particles.clone(),
            verlet: self.contacts.lists.verlet.clone(),
            pair_out: self.contacts.pairs.out.clone(),
            pair_state: self.contacts.pairs.state.clone(),
            wall_list: self.contacts.lists.wall_list.clone(),
            wall_out: self.contacts.walls.out.clone(),
            wall_state: self.contacts.walls.state.clone(),
            travel: self.status.travel,
            travel_ref: self.status.travel_ref.clone(),
            grown: self.status.grown,
            walls: WallState {
                offset: self.model.walls.iter().map(|w| w.offset).collect(),
                velocity: self.model.walls.iter().map(|w| w.velocity).collect(),
                rotation: self.model.walls.iter().map(|w| w.rotation).collect(),
                spin: self.model.walls.iter().map(|w| w.spin).collect(),
                stage_origin: self.clock.stage.origin.clone(),
            },
            bodies: self.model.bodies.as_ref().map(|b| b.save()),
            step: self.clock.step,
            time: self.clock.time,
            stage_start_time: self.clock.stage.start_time,
            forces_ready: self.status.forces_ready,
            membranes: self
                .model
                .membranes
                .iter()
                .map(|m| (m.pressure, m.ramp))
                .collect(),
            growth: (self.growth.scale, self.growth.ramp),
            ledger: self.totals.ledger,
        }
    }

    /// Restore a checkpointed state (the scene must be the one that produced it); a state
    /// that does not fit this simulation's arrays is refused (see [`DynamicState::fits`])
    /// and nothing is changed.
    pub fn restore(&mut self, s: DynamicState) -> Result<(), String> {
        s.fits(
            self.particles.len(),
            self.model.materials.len(),
            self.model.walls.len(),
            self.model.membranes.len(),
        )?;
        match (&mut self.model.bodies, &s.bodies) {
            (Some(b), Some(bytes)) => b.restore(bytes)?,
            (None, None) => {}
            (Some(_), None) => {
                return Err("the state holds no rigid bodies, the scene has some".into())
            }
            (None, Some(_)) => {
                return Err("the state holds rigid bodies, the scene has none".into())
            }
        }
        // Slot-indexed parts built from the scene (membrane slots, clamps) hold only if the
        // state keeps its particles in this build's storage order.
        if s.particles.id != self.particles.id {
            return Err("particles in another storage order than this build's (the state was written by a jamdem whose spatial sort differs)".into());
        }
        self.particles = s.particles;
        // The restored arrays are the state; the records are refreshed from them.
        self.passes.records.arrays_replaced();
        self.contacts.lists.verlet = s.verlet;
        self.contacts.pairs.out = s.pair_out;
        self.contacts.pairs.state = s.pair_state;
        self.contacts.lists.wall_list = s.wall_list;
        self.contacts.walls.out = s.wall_out;
        self.contacts.walls.state = s.wall_state;
        self.status.travel = s.travel;
        self.status.travel_ref = s.travel_ref;
        self.status.grown = s.grown;
        for (k, w) in self.model.walls.iter_mut().enumerate() {
            w.offset = s.walls.offset[k];
            w.velocity = s.walls.velocity[k];
            w.rotation = s.walls.rotation[k];
            w.spin = s.walls.spin[k];
        }
        self.clock.stage.origin = s.walls.stage_origin;
        self.clock.step = s.step;
        self.clock.time = s.time;
        self.clock.stage.start_time = s.stage_start_time;
        self.status.forces_ready = s.forces_ready;
        self.status.loads_ready = false;
        for (m, (p, ramp)) in self.model.membranes.iter_mut().zip(s.membranes) {
            m.pressure = p;
            m.ramp = ramp;
        }
        (self.growth.scale, self.growth.ramp) = s.growth;
        self.totals.ledger = s.ledger;
        self.derive_particle_constants();
        self.derive_block_bounds();
        Ok(())
    }
}
