//! The simulation state and the one authoritative step order.
//!
//! One step (velocity Verlet with rotations), in this order and nowhere else:
//!
//! 1. first half-kick `v += ½Δt F/m`, `ω += ½Δt T/I`, then drift `x += Δt v`
//!    (with the instability guard and the largest speed, which bounds the travel since
//!    the last rebuild);
//! 2. time advances; walls move to their prescribed positions;
//! 3. neighbour lists are rebuilt if a particle may have moved more than half the skin
//!    (or a particle and a wall together more than the skin);
//! 4. pair forces, by fixed blocks of rows: each pair's force on its first member `i` is
//!    summed into `i`'s row total in row order; the reaction on `j` is summed into the
//!    block's totals when `j` is in the same block, else written to the pair's slot;
//! 5. wall forces (one slot per listed sphere–wall pair);
//! 6. gather: each particle adds the slot reactions of its cross-block pairs, then its
//!    walls, in a fixed order; then the second half-kick (fused with the next step's
//!    first half-kick and drift inside [`Simulation::step_many`]).
//!
//! Every sum in 4–6 runs in an order fixed by the particle ids, so the result is bitwise
//! the same on any number of threads.

use crate::engine::contact::hertz_mindlin::{evaluate, Kinematics, PairConstants};
use crate::engine::contact::lanes::{
    add4, contact_group, has_avx2, pad3, sub4, unpad, GroupConsts, GroupRefs, Packed, Sums,
    TouchWindow, LANES,
};
use crate::engine::contact::{ContactOptions, WallGeometry};
use crate::engine::material::{effective_modulus, Material};
use crate::engine::neighbor::VerletList;
use crate::engine::particles::{ParticleKind, Particles};
use crate::engine::sleeve::Sleeve;
use crate::engine::team::Team;
use crate::engine::walls::{Motion, Wall, WallMaterial};
use crate::engine::Vec3;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Particles in one block of the first half-kick pass (run on the team).
const PARTICLE_CHUNK: usize = 1024;

/// Rows of the pair list processed together as one block of the team. Fixed, so the blocks
/// (and the result) do not depend on the thread count.
const ROW_BLOCK: usize = 512;
/// Candidate pairs the pair loop tests for touch before collecting the touching ones.
const WINDOW: usize = 256;

/// What one contact slot hands to the gather step.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
pub struct SlotOut {
    /// Pairs: force on the first particle `i` (the second gets `−force`); walls: force on
    /// the particle \[N\].
    pub force: Vec3,
    /// Pairs: torque on the second particle `j`; walls: torque on the particle [N·m].
    pub torque: Vec3,
}

/// Contact state of a slot: 0 apart, 1 touching, 2 touching and sliding.
pub type SlotState = u8;

/// Sphere–wall candidate list with history, rebuilt with the pair list.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct WallList {
    /// Particle of each entry, ascending.
    pub particle: Vec<u32>,
    /// Wall of each entry.
    pub wall: Vec<u16>,
    /// Per-particle offsets into the entries (`n + 1` values).
    pub start: Vec<u32>,
    /// Tangential history of each entry.
    pub hist_t: Vec<Vec3>,
    /// Rolling history of each entry.
    pub hist_r: Vec<Vec3>,
    /// Wall offsets at the last rebuild \[m\].
    pub ref_offset: Vec<Vec3>,
}

/// Wall-clock seconds spent in each phase of the step (the CLI's timing report).
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
pub struct PhaseTimes {
    /// Half-kick and drift.
    pub integrate: f64,
    /// Neighbour-list rebuilds.
    pub neighbors: f64,
    /// Pair and sphere–wall forces (one pass).
    pub pairs: f64,
    /// Membrane forces (sleeve edges, pressure, hinges).
    pub membranes: f64,
    /// Force gather and second half-kick.
    pub gather: f64,
}

/// Guards that stop a run that has gone unstable.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Limits {
    /// Largest allowed overlap as a fraction of the smaller radius [-]. Default 0.05: a
    /// Hertz contact of POM at 5 % of R carries ~50 N, orders above any jamming load.
    pub max_overlap_ratio: f64,
    /// The same bound for contacts of a membrane's material (its nodes against grains
    /// and walls) [-]. Default 0.5: a soft sleeve (PE, 10 MPa) on stiff grains indents
    /// by a quarter to a third of the node radius at 0.05–0.09 MPa; half the radius stops
    /// a run whose sleeve gives way, before a grain can slip between nodes.
    pub max_overlap_ratio_membrane: f64,
    /// Largest allowed travel in one step as a fraction of the radius [-]. Default 0.1:
    /// beyond it a contact is crossed in a few steps and the integration is meaningless.
    pub max_step_travel_ratio: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_overlap_ratio: 0.05,
            max_overlap_ratio_membrane: 0.5,
            max_step_travel_ratio: 0.1,
        }
    }
}

/// Why a run stopped before its end.
#[derive(Debug, Clone)]
pub struct Unstable {
    /// Step at which it was detected.
    pub step: u64,
    /// Particle concerned.
    pub particle: u32,
    /// A sentence for the user: what happened and what to change.
    pub message: String,
}

impl std::fmt::Display for Unstable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "run unstable at step {} (particle {}): {}",
            self.step, self.particle, self.message
        )
    }
}

/// The time-varying state of walls, saved in checkpoints.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct WallState {
    /// Offset of each wall \[m\].
    pub offset: Vec<Vec3>,
    /// Velocity of each wall [m/s].
    pub velocity: Vec<Vec3>,
    /// Offset of each wall when the current stage began \[m\].
    pub stage_origin: Vec<Vec3>,
}

/// Energy flows summed over every step since the run began \[J\] (PHYSICS.md §5's
/// ledger): each step adds the power of the forces of its evaluation (at the new
/// positions, with the half-step velocities) times the step. The pair contacts' losses
/// are summed only in scenes with a membrane (the sample's `stress_strain.csv` reads
/// them), so other runs do not pay for them.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
pub struct Ledger {
    /// Work of the walls on the particles: contact forces times the wall's velocity, and
    /// the clamps' reactions on the rings riding on them.
    pub platen: f64,
    /// Work of the membranes' follower pressure on their nodes.
    pub vacuum: f64,
    /// Dissipated by the contact dashpots (normal and tangential) and the sleeve's edge
    /// dashpots.
    pub damping: f64,
    /// Dissipated by Coulomb sliding and by the rolling-resistance cap.
    pub friction: f64,
    /// Of `platen`, the part done through the clamped rings.
    pub clamp: f64,
}

/// The whole state that a checkpoint stores; with the scene it restores a run exactly.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DynamicState {
    /// Particle arrays.
    pub particles: Particles,
    /// Pair list with histories.
    pub verlet: VerletList,
    /// Pair outputs of the last force evaluation.
    pub pair_out: Vec<SlotOut>,
    /// Pair states of the last force evaluation.
    pub pair_state: Vec<SlotState>,
    /// Wall list with histories.
    pub wall_list: WallList,
    /// Wall forces on particles of the last evaluation.
    pub wall_out: Vec<SlotOut>,
    /// Wall contact states of the last evaluation.
    pub wall_state: Vec<SlotState>,
    /// Conservative bound on the travel of any particle since the last rebuild \[m\].
    pub travel: f64,
    /// Wall positions and velocities.
    pub walls: WallState,
    /// Steps since the run started.
    pub step: u64,
    /// Simulated time \[s\].
    pub time: f64,
    /// Time at which the current stage started \[s\].
    pub stage_start_time: f64,
    /// Whether the forces of the current state have been computed.
    pub forces_ready: bool,
    /// Each membrane's pressure and its stage ramp (start, target, duration).
    pub membranes: Vec<(f64, (f64, f64, f64))>,
    /// Grain radius scale and its stage ramp (start, target, duration).
    pub growth: (f64, (f64, f64, f64)),
    /// Energy flows since the run began.
    pub ledger: Ledger,
}

/// Everything needed to advance the system by one step.
pub struct Simulation {
    /// Particles.
    pub particles: Particles,
    /// Material table.
    pub materials: Vec<Material>,
    /// Walls.
    pub walls: Vec<Wall>,
    /// Gravity [m/s²].
    pub gravity: Vec3,
    /// Time step \[s\].
    pub dt: f64,
    /// Contact law options.
    pub opts: ContactOptions,
    /// Instability guards ([`Simulation::set_limits`]).
    limits: Limits,
    /// Materials of membrane nodes, by material index: their contacts get
    /// `limits.max_overlap_ratio_membrane`.
    membrane_material: Vec<bool>,
    /// Pair list.
    pub verlet: VerletList,
    /// Sphere–wall list.
    pub wall_list: WallList,
    /// Motion of each wall in the current stage.
    pub motions: Vec<Motion>,
    /// Steps since the start of the run.
    pub step: u64,
    /// Simulated time \[s\].
    pub time: f64,
    /// Time at which the current stage started \[s\].
    pub stage_start_time: f64,
    /// Wall offsets at the stage start \[m\].
    pub stage_origin: Vec<Vec3>,
    /// Time spent in each phase since the simulation was built.
    pub phase_times: PhaseTimes,
    pair_consts: Vec<PairConstants>,
    wall_consts: Vec<PairConstants>,
    n_mat: usize,
    /// `½Δt/m` and `½Δt/I` of every particle.
    half_inv: Vec<(f64, f64)>,
    /// Smallest radius \[m\] (the travel guard uses it).
    r_min: f64,
    /// First member `i` of each pair.
    pair_first: Vec<u32>,
    /// The particles' numbers packed for the pair loop: written by a fused drift, else
    /// refreshed by the pair pass.
    packed: Vec<Packed>,
    /// `packed` holds the current positions, velocities and spins (set by a fused drift
    /// or a refresh, cleared by whatever else moves particles).
    packed_fresh: bool,
    /// The particle arrays' positions, velocities and spins are behind `packed`: in a
    /// scene without membranes the fused drift writes only the records, and the last
    /// step of a batch (or a rebuild, or an error) copies them back ([`Self::sync_soa`]).
    soa_stale: bool,
    /// Particle boundaries of the row blocks.
    row_blocks: Vec<usize>,
    /// Pair-list boundaries of the row blocks (fixed between rebuilds).
    pair_block_bounds: Vec<usize>,
    /// Wall-list boundaries of the row blocks (fixed between rebuilds).
    wall_block_bounds: Vec<usize>,
    pair_out: Vec<SlotOut>,
    pair_state: Vec<SlotState>,
    row_total: Vec<Sums>,
    wall_out: Vec<SlotOut>,
    wall_state: Vec<SlotState>,
    travel: f64,
    forces_ready: bool,
    /// Write every touching pair's force to its slot in the next pair pass (outputs read them).
    record_slots: bool,
    /// Transposed index restricted to pairs whose first member lies in an earlier row
    /// block than the second (the only reactions the gather still has to add).
    xcol_start: Vec<u32>,
    /// Pair indices of those cross-block pairs, by second member, ascending.
    xcol_pair: Vec<u32>,
    /// Lowest index of a particle whose overlap broke the limit in the last evaluation.
    overlap_breach: u32,
    /// Membranes (edge springs, dashpots and follower pressure on node particles).
    pub membranes: Vec<Sleeve>,
    /// Membrane forces on each particle this step (empty without membranes).
    ext_force: Vec<Vec3>,
    /// Particles held by a membrane clamp (they move with their platen, touch no wall).
    clamped: Vec<bool>,
    /// Full-size radius of every particle \[m\]; grains have `radius_scale ×` this.
    full_radius: Vec<f64>,
    /// Current grain radius scale [-] (1 outside a growth stage).
    radius_scale: f64,
    /// Radius scale at the stage start, target and duration [-, -, s].
    growth: (f64, f64, f64),
    /// The scene's sliding and rolling friction of each pair then each wall table entry
    /// (a stage may override them).
    base_friction: Vec<(f64, f64)>,
    /// Membrane work arrays ([`MembraneScratch`]).
    membrane_scratch: MembraneScratch,
    /// Energy flows since the run began.
    pub ledger: Ledger,
    /// This step's energy flows, summed by the force passes.
    step_energy: Ledger,
    /// Per-block breach, dissipation and wall work of the pair pass (work array).
    block_energy: Vec<BlockOut>,
    /// The threads that run the step's passes ([`crate::engine::team`]).
    team: Arc<Team>,
    /// Per-block largest speed and travel offender of the gather pass (work array).
    gather_parts: Vec<(f64, u32)>,
}

/// Work arrays of the membrane forces: each edge's force on its first node and its
/// dashpot loss this step, each triangle's load on each node and its work, each hinge's
/// forces on its four nodes, node totals.
type MembraneScratch = (
    Vec<(Vec3, f64)>,
    Vec<(Vec3, f64)>,
    Vec<[Vec3; 4]>,
    Vec<Vec3>,
);

/// Pair table entry for materials `a`, `b`, with optional overrides of `μ, e, μ_r`;
/// otherwise each is the mean of the two materials' values.
pub fn pair_constants(a: &Material, b: &Material, over: Option<(f64, f64, f64)>) -> PairConstants {
    let e = effective_modulus(a.normal_compliance(), b.normal_compliance());
    let g = effective_modulus(a.shear_compliance(), b.shear_compliance());
    let (mu, rest, mur) = over.unwrap_or((
        0.5 * (a.friction + b.friction),
        0.5 * (a.restitution + b.restitution),
        0.5 * (a.rolling_friction + b.rolling_friction),
    ));
    PairConstants::new(e, g, mu, rest, mur)
}

/// Friction, restitution and rolling friction `(μ, e, μ_r)` given for the material pair `(a, b)`.
pub type PairOverride = ((usize, usize), (f64, f64, f64));

/// Split `s` at the ascending `bounds` (first 0, last `s.len()`) into disjoint slices.
fn split_blocks<'a, T>(mut s: &'a mut [T], bounds: &[usize]) -> Vec<&'a mut [T]> {
    let mut out = Vec::with_capacity(bounds.len().saturating_sub(1));
    for w in bounds.windows(2) {
        let (a, b) = std::mem::take(&mut s).split_at_mut(w[1] - w[0]);
        out.push(a);
        s = b;
    }
    out
}

/// [`split_blocks`], or one empty slice per block when `on` is false (an unused history).
fn split_blocks_if<'a, T>(on: bool, s: &'a mut [T], bounds: &[usize]) -> Vec<&'a mut [T]> {
    if on {
        split_blocks(s, bounds)
    } else {
        (1..bounds.len()).map(|_| <&mut [T]>::default()).collect()
    }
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
        let mut pair_consts = Vec::with_capacity(n_mat * n_mat);
        for a in 0..n_mat {
            for b in 0..n_mat {
                let over = pair_override
                    .iter()
                    .find(|((x, y), _)| (*x == a && *y == b) || (*x == b && *y == a))
                    .map(|(_, v)| *v);
                pair_consts.push(pair_constants(&materials[a], &materials[b], over));
            }
        }
        let mut wall_consts = Vec::with_capacity(walls.len() * n_mat);
        for w in &walls {
            for m in &materials {
                let (ce, cg, mu, e, mur) = match w.material {
                    WallMaterial::Rigid => {
                        (0.0, 0.0, m.friction, m.restitution, m.rolling_friction)
                    }
                    WallMaterial::Material(id) => {
                        let wm = &materials[id.0 as usize];
                        (
                            wm.normal_compliance(),
                            wm.shear_compliance(),
                            0.5 * (m.friction + wm.friction),
                            0.5 * (m.restitution + wm.restitution),
                            0.5 * (m.rolling_friction + wm.rolling_friction),
                        )
                    }
                };
                wall_consts.push(PairConstants::new(
                    effective_modulus(m.normal_compliance(), ce),
                    effective_modulus(m.shear_compliance(), cg),
                    w.friction.unwrap_or(mu),
                    w.restitution.unwrap_or(e),
                    mur,
                ));
            }
        }
        for c in pair_consts.iter_mut().chain(wall_consts.iter_mut()) {
            *c = c.with_damping(opts.damping);
        }
        let nw = walls.len();
        let mut sim = Simulation {
            particles,
            materials,
            motions: vec![Motion::Fixed; nw],
            stage_origin: walls.iter().map(|w| w.offset).collect(),
            walls,
            gravity,
            dt,
            opts,
            limits: Limits::default(),
            membrane_material: vec![false; n_mat],
            verlet: VerletList::new(skin),
            wall_list: WallList::default(),
            step: 0,
            time: 0.0,
            stage_start_time: 0.0,
            phase_times: PhaseTimes::default(),
            team: Arc::default(),
            gather_parts: Vec::new(),
            pair_consts,
            wall_consts,
            n_mat,
            half_inv: Vec::new(),
            r_min: 0.0,
            pair_first: Vec::new(),
            packed: Vec::new(),
            packed_fresh: false,
            soa_stale: false,
            row_blocks: Vec::new(),
            pair_block_bounds: Vec::new(),
            wall_block_bounds: Vec::new(),
            pair_out: Vec::new(),
            pair_state: Vec::new(),
            row_total: Vec::new(),
            wall_out: Vec::new(),
            wall_state: Vec::new(),
            travel: f64::INFINITY,
            forces_ready: false,
            record_slots: true,
            xcol_start: Vec::new(),
            xcol_pair: Vec::new(),
            membranes: Vec::new(),
            ext_force: Vec::new(),
            clamped: Vec::new(),
            overlap_breach: u32::MAX,
            full_radius: Vec::new(),
            radius_scale: 1.0,
            growth: (1.0, 1.0, 0.0),
            base_friction: Vec::new(),
            membrane_scratch: (Vec::new(), Vec::new(), Vec::new(), Vec::new()),
            ledger: Ledger::default(),
            step_energy: Ledger::default(),
            block_energy: Vec::new(),
        };
        sim.base_friction = sim
            .pair_consts
            .iter()
            .chain(&sim.wall_consts)
            .map(|c| (c.friction, c.rolling_friction))
            .collect();
        sim.full_radius = sim.particles.radius.clone();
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
        self.full_radius = full;
        self.radius_scale = scale;
        self.growth = (scale, scale, 0.0);
        self.derive_particle_constants();
        self.travel = f64::INFINITY;
        self.forces_ready = false;
    }

    /// The instability guards.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Set the instability guards (the overlap bound of every contact kind with them).
    pub fn set_limits(&mut self, limits: Limits) {
        self.limits = limits;
        self.apply_overlap_limits();
    }

    /// Overlap bound ratio of a contact between materials `a` and `b` (`None`: a wall)
    /// and the scene key it comes from.
    pub fn overlap_limit(&self, a: usize, b: Option<usize>) -> (f64, &'static str) {
        let mem = &self.membrane_material;
        if mem[a] || b.is_some_and(|b| mem[b]) {
            (
                self.limits.max_overlap_ratio_membrane,
                "limits.max_overlap_ratio_membrane",
            )
        } else {
            (self.limits.max_overlap_ratio, "limits.max_overlap_ratio")
        }
    }

    /// Write the overlap bounds into the pair and wall constants.
    fn apply_overlap_limits(&mut self) {
        let n = self.n_mat;
        for a in 0..n {
            for b in 0..n {
                self.pair_consts[a * n + b].overlap_ratio = self.overlap_limit(a, Some(b)).0;
            }
            for w in 0..self.walls.len() {
                self.wall_consts[w * n + a].overlap_ratio = self.overlap_limit(a, None).0;
            }
        }
    }

    /// Sliding (`mu`) and rolling (`mu_r`) friction of every contact (pairs and walls)
    /// for the stage just begun, e.g. a frictionless preparation; `None` restores the
    /// scene's values.
    pub fn set_stage_friction(&mut self, mu: Option<f64>, mu_r: Option<f64>) {
        let consts = self.pair_consts.iter_mut().chain(&mut self.wall_consts);
        for (c, &(b, b_r)) in consts.zip(&self.base_friction) {
            c.friction = mu.unwrap_or(b);
            c.rolling_friction = mu_r.unwrap_or(b_r);
        }
    }

    /// Full-size radius of every particle slot \[m\].
    pub fn full_radius(&self) -> &[f64] {
        &self.full_radius
    }

    /// Current grain radius scale [-] (1 unless grains are growing to full size).
    pub fn radius_scale(&self) -> f64 {
        self.radius_scale
    }

    /// Set the grain radius scale target of the stage just begun: ramped linearly from
    /// the current scale to `target` over `duration`; `None` keeps the current scale.
    pub fn begin_stage_growth(&mut self, target: Option<(f64, f64)>) {
        let (t, d) = target.unwrap_or((self.radius_scale, 0.0));
        self.growth = (self.radius_scale, t, d);
    }

    /// Hold (or release) every node of each membrane: `holds[m]`. Held nodes stop where
    /// they are and touch no wall (a sleeve lining its mould). After
    /// [`Simulation::restore`] pass `rebuild = false`.
    pub fn set_membrane_holds(&mut self, holds: &[bool], rebuild: bool) {
        let mut changed = false;
        for (m, &h) in self.membranes.iter_mut().zip(holds) {
            if m.held != h {
                m.held = h;
                changed = true;
            }
        }
        if !changed {
            return;
        }
        for m in &self.membranes {
            if m.held {
                for &s in &m.slots {
                    self.particles.vel[s as usize] = Vec3::zeros();
                }
            }
        }
        self.derive_particle_constants();
        if rebuild {
            self.travel = f64::INFINITY;
        }
    }

    /// Add this step's energy flows to the ledger, with the clamps' work on the rings
    /// riding on walls (reaction `−F` on a held ring, its normal part on a radially free
    /// one, times the ring's velocity).
    fn add_step_energy(&mut self) {
        let p = &self.particles;
        let mut clamp = 0.0;
        for m in &self.membranes {
            let Some(cw) = m.clamp_walls else { continue };
            if m.held {
                continue;
            }
            let half = m.clamped.len() / 2;
            for (q, &c) in m.clamped.iter().enumerate() {
                let i = m.slots[c as usize] as usize;
                let wall = &self.walls[cw[(q >= half) as usize]];
                // The ring moves with the wall (along its normal, for a radially free
                // ring) at the time of the forces; the arrays hold later velocities.
                let f = p.force[i];
                let v = wall.velocity;
                clamp -= match wall.plane().filter(|_| m.radial_free) {
                    Some((_, n)) => f.dot(&n) * v.dot(&n),
                    None => f.dot(&v),
                } * self.dt;
            }
        }
        let s = self.step_energy;
        let l = &mut self.ledger;
        l.platen += s.platen + clamp;
        l.clamp += clamp;
        l.vacuum += s.vacuum;
        l.damping += s.damping;
        l.friction += s.friction;
    }

    /// Elastic energy stored now \[J\]: in the contacts (Hertz `(2/5) k_n δ²`, the
    /// tangential spring `|F_t|² / (2 k_t)` and, with rolling resistance, the rolling
    /// spring `|M_r|² / (2 k_r)`; pairs and walls) and in the membranes' hinges and edge
    /// springs `½ k (l − l₀)²` (stretched ones only where springs carry tension only).
    /// Read after a step whose forces were stored.
    pub fn elastic_energy(&self) -> (f64, f64) {
        let p = &self.particles;
        let tangential = |c: &PairConstants, a: f64, h: Vec3| {
            let kt = 8.0 * c.g_star * a;
            if kt <= 0.0 {
                return 0.0;
            }
            match self.opts.tangential_history {
                crate::engine::contact::TangentialHistory::Incremental => {
                    h.norm_squared() / (2.0 * kt)
                }
                crate::engine::contact::TangentialHistory::Displacement => {
                    0.5 * kt * h.norm_squared()
                }
            }
        };
        let rolling = |c: &PairConstants, a: f64, r_star: f64, h: Option<&Vec3>| {
            let kr = crate::engine::contact::hertz_mindlin::rolling_stiffness(
                c.rolling_friction,
                (4.0 / 3.0) * c.e_star * a,
                r_star,
            );
            match h {
                Some(h) if self.opts.rolling && kr > 0.0 => h.norm_squared() / (2.0 * kr),
                _ => 0.0,
            }
        };
        let mut contacts = 0.0;
        for (k, &st) in self.pair_state.iter().enumerate() {
            if st == 0 {
                continue;
            }
            let (i, j) = (self.pair_first[k] as usize, self.verlet.partner[k] as usize);
            let overlap = p.radius[i] + p.radius[j] - (p.pos[i] - p.pos[j]).norm();
            if overlap <= 0.0 {
                continue;
            }
            let r_star = p.radius[i] * p.radius[j] / (p.radius[i] + p.radius[j]);
            let c = self.pair(p.material[i].0 as usize, p.material[j].0 as usize);
            let a = (r_star * overlap).sqrt();
            contacts += 0.4 * (4.0 / 3.0) * c.e_star * a * overlap * overlap;
            contacts += tangential(c, a, self.verlet.hist_t[k]);
            contacts += rolling(c, a, r_star, self.verlet.hist_r.get(k));
        }
        let wl = &self.wall_list;
        for k in 0..wl.particle.len() {
            if self.wall_state[k] == 0 {
                continue;
            }
            let (i, w) = (wl.particle[k] as usize, wl.wall[k] as usize);
            let Some(t) = self.walls[w].touch(&p.pos[i]) else {
                continue;
            };
            let overlap = p.radius[i] - t.dist;
            if overlap <= 0.0 {
                continue;
            }
            let r_star = match self.opts.wall_geometry {
                WallGeometry::Yade => 0.5 * p.radius[i],
                _ => p.radius[i],
            };
            let c = self.wall_pair(w, p.material[i].0 as usize);
            let a = (r_star * overlap).sqrt();
            contacts += 0.4 * (4.0 / 3.0) * c.e_star * a * overlap * overlap;
            contacts += tangential(c, a, wl.hist_t[k]);
            contacts += rolling(c, a, r_star, wl.hist_r.get(k));
        }
        let mut springs = 0.0;
        for m in &self.membranes {
            for e in 0..m.edges.len() {
                if let Some(s) = m.edge(e, &p.pos, &p.vel) {
                    springs += 0.5 * m.k * s.stretch * s.stretch;
                }
            }
            for h in 0..m.hinges.len() {
                springs += m.hinge(h, |i| p.pos[m.slots[i as usize] as usize]).0;
            }
        }
        (contacts, springs)
    }

    /// Potential energy of gravity, `−Σ m g · x` \[J\] (free particles).
    pub fn gravity_energy(&self) -> f64 {
        let p = &self.particles;
        (0..p.len())
            .filter(|&i| !self.is_clamped(i))
            .map(|i| -p.mass[i] * self.gravity.dot(&p.pos[i]))
            .sum()
    }

    /// Whether any wall is force-controlled in the current stage.
    fn has_servo(&self) -> bool {
        self.motions
            .iter()
            .any(|m| matches!(m, Motion::Servo { .. }))
    }

    /// Machine force on wall `w` \[N\]: the force the machine must add to keep the wall on
    /// its path, `−(F_particles + F_ring + p A_cap n)`, where `F_ring` is what the
    /// clamped membrane rings riding on the wall push on it and the last term is the
    /// vacuum on the sealed platen (cap area `A_cap`, normal `n` towards the sample).
    /// Read after a step whose forces were stored (outputs, servo steps).
    pub fn machine_force_vector(&self, w: usize) -> Vec3 {
        let wall = &self.walls[w];
        let mut f = -self.wall_load(w);
        let pos = &self.particles.pos;
        for m in &self.membranes {
            let Some(cw) = m.clamp_walls else { continue };
            let half = m.clamped.len() / 2;
            for (end, &wall_end) in cw.iter().enumerate() {
                if wall_end != w {
                    continue;
                }
                let ring = if end == 0 {
                    &m.clamped[..half]
                } else {
                    &m.clamped[half..]
                };
                let n = wall.plane().map(|(_, n)| n);
                for &c in ring {
                    let fc = self.particles.force[m.slots[c as usize] as usize];
                    // A radially free ring pushes on its platen only along the normal.
                    f -= match n.filter(|_| m.radial_free) {
                        Some(n) => n * fc.dot(&n),
                        None => fc,
                    };
                }
                // The cap's outward area vector points away from the sample: the outside
                // pressure pushes the platen along −A.
                f += m.pressure * m.cap_area(pos, end);
            }
        }
        f
    }

    /// Axial machine force on plane `w` \[N\], compression positive (along the plane's
    /// normal towards the particles); 0 for other shapes.
    pub fn machine_force(&self, w: usize) -> f64 {
        match &self.walls[w].shape {
            crate::engine::walls::Shape::Plane { normal, .. } => {
                self.machine_force_vector(w).dot(normal)
            }
            _ => 0.0,
        }
    }

    /// Force exerted by the particles on wall `w` \[N\], from the last force evaluation.
    pub fn wall_load(&self, w: usize) -> Vec3 {
        let wl = &self.wall_list;
        let mut f = Vec3::zeros();
        for k in 0..wl.particle.len() {
            if self.wall_state[k] != 0 && wl.wall[k] as usize == w {
                f -= self.wall_out[k].force;
            }
        }
        f
    }

    /// Largest relative force error of the force-controlled walls: `|F − target|` over
    /// the vacuum load `p A_cap` on the sealed end riding on that wall (over 1 N where
    /// none); 0 without servos.
    pub fn servo_error(&self) -> f64 {
        let mut worst = 0.0f64;
        for w in 0..self.walls.len() {
            let Motion::Servo { force, .. } = self.motions[w] else {
                continue;
            };
            let mut load = 0.0;
            for m in &self.membranes {
                if let Some(cw) = m.clamp_walls {
                    for (end, &we) in cw.iter().enumerate() {
                        if we == w {
                            load +=
                                (m.pressure * m.cap_area(&self.particles.pos, end).norm()).abs();
                        }
                    }
                }
            }
            let scale = if load > 0.0 { load } else { 1.0 };
            worst = worst.max((self.machine_force(w) - force).abs() / scale);
        }
        worst
    }

    /// Set the speed of every force-controlled wall from its machine force (before a step).
    fn servo_update(&mut self) {
        for w in 0..self.walls.len() {
            if let Motion::Servo {
                force,
                gain,
                max_speed,
            } = self.motions[w]
            {
                let crate::engine::walls::Shape::Plane { normal, .. } = self.walls[w].shape else {
                    continue;
                };
                let err = self.machine_force(w) - force;
                let speed = (gain * err).clamp(-max_speed, max_speed);
                self.walls[w].velocity = -normal * speed;
            }
        }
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
                    let w = &self.walls[if q < half { wa } else { wb }];
                    w.plane().map_or(0.0, |(x0, n)| {
                        (self.particles.pos[m.slots[c as usize] as usize] - x0).dot(&n)
                    })
                })
                .collect();
        }
        for &s in &m.slots {
            self.membrane_material[self.particles.material[s as usize].0 as usize] = true;
        }
        self.membranes.push(m);
        self.apply_overlap_limits();
        self.ext_force = vec![Vec3::zeros(); self.particles.len()];
        self.derive_particle_constants();
        self.travel = f64::INFINITY;
        self.forces_ready = false;
    }

    /// Recompute what is derived from the particle arrays (after building or restoring).
    fn derive_particle_constants(&mut self) {
        let p = &self.particles;
        let half = 0.5 * self.dt;
        self.half_inv = (0..p.len())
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
        self.clamped = vec![false; p.len()];
        for m in &self.membranes {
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
                    self.half_inv[i] = (0.0, 0.0);
                }
                self.clamped[i] = true;
            }
        }
        self.r_min = p.radius.iter().cloned().fold(f64::INFINITY, f64::min);
        let n = p.len();
        self.row_blocks = (0..n)
            .step_by(ROW_BLOCK)
            .chain(std::iter::once(n))
            .collect();
        if self.row_blocks.len() == 1 {
            self.row_blocks.insert(0, 0);
        }
        self.derive_pair_owners();
    }

    fn derive_pair_owners(&mut self) {
        let n = self.particles.len();
        let v = &self.verlet;
        self.pair_first = vec![0; v.len()];
        self.xcol_start = vec![0; n + 1];
        self.xcol_pair.clear();
        if v.row_start.len() != n + 1 {
            return;
        }
        for i in 0..n {
            for k in v.row_start[i]..v.row_start[i + 1] {
                self.pair_first[k as usize] = i as u32;
            }
        }
        let block_of = |i: usize| i / ROW_BLOCK;
        for j in 0..n {
            for c in v.col_start[j]..v.col_start[j + 1] {
                let k = v.col_pair[c as usize];
                if block_of(self.pair_first[k as usize] as usize) != block_of(j) {
                    self.xcol_pair.push(k);
                }
            }
            self.xcol_start[j + 1] = self.xcol_pair.len() as u32;
        }
    }

    /// Where the row blocks start in the pair and wall lists (after a rebuild or a restore).
    fn derive_block_bounds(&mut self) {
        let (rs, ws) = (&self.verlet.row_start, &self.wall_list.start);
        if rs.len() == self.particles.len() + 1 && ws.len() == rs.len() {
            self.pair_block_bounds = self.row_blocks.iter().map(|&b| rs[b] as usize).collect();
            self.wall_block_bounds = self.row_blocks.iter().map(|&b| ws[b] as usize).collect();
        }
    }

    /// Pair constants of two materials.
    pub fn pair(&self, a: usize, b: usize) -> &PairConstants {
        &self.pair_consts[a * self.n_mat + b]
    }

    /// Pair constants of wall `w` with material `m`.
    pub fn wall_pair(&self, w: usize, m: usize) -> &PairConstants {
        &self.wall_consts[w * self.n_mat + m]
    }

    /// Begin a stage: walls move by `motions` relative to where they are now.
    pub fn begin_stage(&mut self, motions: Vec<Motion>) {
        assert_eq!(motions.len(), self.walls.len());
        self.motions = motions;
        self.stage_start_time = self.time;
        self.stage_origin = self.walls.iter().map(|w| w.offset).collect();
    }

    /// Switch walls on or off (a removed mould); the wall list is rebuilt at the next step
    /// when a wall changed. After [`Simulation::restore`], pass `rebuild = false`: the
    /// restored lists were built with these flags.
    pub fn set_active_walls(&mut self, active: &[bool], rebuild: bool) {
        for (w, &a) in self.walls.iter_mut().zip(active) {
            if w.active != a {
                w.active = a;
                if rebuild {
                    self.travel = f64::INFINITY;
                }
            }
        }
    }

    /// Set the membranes' pressure targets for the stage just begun: `(target, ramp)` per
    /// membrane, ramped from the current pressure; `None` keeps the current one.
    pub fn begin_stage_membranes(&mut self, targets: &[Option<(f64, f64)>]) {
        for (m, t) in self.membranes.iter_mut().zip(targets) {
            let (target, ramp) = t.unwrap_or((m.pressure, 0.0));
            m.ramp = (m.pressure, target, ramp);
        }
        // Clamped rings take their platen's velocity before the stage's first drift.
        let motions = &self.motions;
        let walls = &self.walls;
        carry_clamped_rings(&self.membranes, &mut self.particles, None, |w| {
            let v = match motions[w] {
                Motion::Servo { .. } => walls[w].velocity,
                _ => motions[w].at(0.0).1,
            };
            (walls[w].plane(), v)
        });
    }

    /// Whether particle slot `i` is held by a membrane clamp.
    pub fn is_clamped(&self, i: usize) -> bool {
        self.clamped.get(i).copied().unwrap_or(false)
    }

    fn rebuild(&mut self) {
        // The rebuild's own rayon passes need the pool's threads.
        self.team.dismiss();
        self.sync_soa();
        let p = &self.particles;
        if self.membranes.is_empty() {
            self.verlet.rebuild(&p.pos, &p.radius, self.opts.rolling);
        } else {
            let bonded: Vec<bool> = p
                .kind
                .iter()
                .map(|k| *k == ParticleKind::MembraneNode)
                .collect();
            self.verlet
                .rebuild_excluding(&p.pos, &p.radius, self.opts.rolling, &bonded);
        }
        let n = p.len();
        self.derive_pair_owners();
        self.pair_out = vec![SlotOut::default(); self.verlet.len()];
        self.pair_state = vec![0; self.verlet.len()];
        // Sphere–wall candidates, carrying the history of entries that stay listed.
        let p = &self.particles;
        let skin = self.verlet.skin;
        let old = std::mem::take(&mut self.wall_list);
        let mut wl = WallList {
            start: vec![0; n + 1],
            ref_offset: self.walls.iter().map(|w| w.offset).collect(),
            ..Default::default()
        };
        let mut o = 0usize;
        for i in 0..n {
            // Clamped membrane nodes ride on their platens: no wall contacts.
            if self.clamped[i] {
                wl.start[i + 1] = wl.particle.len() as u32;
                continue;
            }
            for (w, wall) in self.walls.iter().enumerate() {
                let near = wall.active
                    && wall
                        .touch(&p.pos[i])
                        .is_some_and(|t| t.dist < p.radius[i] + skin);
                if !near {
                    continue;
                }
                wl.particle.push(i as u32);
                wl.wall.push(w as u16);
                while o < old.particle.len()
                    && (old.particle[o] as usize, old.wall[o] as usize) < (i, w)
                {
                    o += 1;
                }
                let keep = o < old.particle.len()
                    && old.particle[o] as usize == i
                    && old.wall[o] as usize == w;
                wl.hist_t
                    .push(if keep { old.hist_t[o] } else { Vec3::zeros() });
                if self.opts.rolling {
                    let h = if keep && !old.hist_r.is_empty() {
                        old.hist_r[o]
                    } else {
                        Vec3::zeros()
                    };
                    wl.hist_r.push(h);
                }
            }
            wl.start[i + 1] = wl.particle.len() as u32;
        }
        self.wall_out = vec![SlotOut::default(); wl.particle.len()];
        self.wall_state = vec![0; wl.particle.len()];
        self.wall_list = wl;
        self.travel = 0.0;
        self.derive_block_bounds();
    }

    fn needs_rebuild(&self) -> bool {
        if self.verlet.row_start.len() != self.particles.len() + 1 {
            return true;
        }
        let skin = self.verlet.skin;
        if self.travel > 0.5 * skin {
            return true;
        }
        self.walls
            .iter()
            .zip(&self.wall_list.ref_offset)
            .any(|(w, r)| self.travel + (w.offset - r).norm() > skin)
    }

    /// Place the walls at the current time.
    fn move_walls(&mut self) {
        let tau = self.time - self.stage_start_time;
        for (k, w) in self.walls.iter_mut().enumerate() {
            if let Motion::Servo { .. } = self.motions[k] {
                // Speed set by `servo_update` before the step.
                w.offset += w.velocity * self.dt;
                continue;
            }
            let (d, v) = self.motions[k].at(tau);
            w.offset = self.stage_origin[k] + d;
            w.velocity = v;
        }
        // Grain growth (preparation): radii follow the stage's scale ramp; the travel
        // bound grows by the largest radius change, so the lists stay valid.
        let (s0, s1, dur) = self.growth;
        let s = if dur > 0.0 && tau < dur {
            s0 + (s1 - s0) * (tau / dur)
        } else {
            s1
        };
        if s != self.radius_scale {
            self.stale_packed();
            let p = &mut self.particles;
            let mut grow = 0.0f64;
            for i in 0..p.len() {
                if p.kind[i] == ParticleKind::Grain {
                    let r = self.full_radius[i] * s;
                    grow = grow.max((r - p.radius[i]).abs());
                    p.radius[i] = r;
                }
            }
            self.radius_scale = s;
            self.travel += grow;
        }
        // Membranes: the pressure ramp, and the clamped rings carried by their platens.
        for m in &mut self.membranes {
            let (p0, p1, ramp) = m.ramp;
            m.pressure = if ramp > 0.0 && tau < ramp {
                p0 + (p1 - p0) * (tau / ramp)
            } else {
                p1
            };
        }
        let walls = &self.walls;
        // Fresh records follow the carried nodes (so a sleeve's rings do not cost a
        // refresh of every record each step).
        let pk = self.packed_fresh.then_some(&mut self.packed[..]);
        let moved = carry_clamped_rings(&self.membranes, &mut self.particles, pk, |w| {
            (walls[w].plane(), walls[w].velocity)
        });
        self.travel += moved;
    }

    /// Compute the forces of the current state if they are not yet known (first step).
    pub fn prepare(&mut self) -> Result<(), Unstable> {
        if !self.forces_ready {
            self.move_walls();
            if self.needs_rebuild() {
                self.rebuild();
            }
            self.record_slots = true;
            self.compute_forces();
            self.gather_pass(false, false);
            self.forces_ready = true;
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
            // A servo reads the stored forces of the previous step: no fusion.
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
        let t0 = std::time::Instant::now();
        // 1. half-kick and drift of the first step
        self.kick_drift()?;
        self.phase_times.integrate += t0.elapsed().as_secs_f64();
        for s in 1..=count {
            let t1 = std::time::Instant::now();
            // 2. time and walls
            self.step += 1;
            self.time += self.dt;
            self.move_walls();
            // 3. neighbours
            if self.needs_rebuild() {
                self.rebuild();
            }
            let t2 = std::time::Instant::now();
            self.phase_times.neighbors += (t2 - t1).as_secs_f64();
            // 4.–5. pair, wall and membrane forces (every slot on the last step, which
            // outputs may read)
            let last = s == count;
            self.record_slots = last;
            self.compute_forces();
            let t4 = std::time::Instant::now();
            // 6. gather and second half-kick (fused with 1. of the next step)
            let fused = self.gather_kick(!last);
            self.add_step_energy();
            self.phase_times.gather += t4.elapsed().as_secs_f64();
            self.check_overlap()?;
            if let Some((max_v2, bad)) = fused {
                self.finish_drift(max_v2, bad)?;
            }
        }
        Ok(())
    }

    /// Phase 1 alone: first half-kick and drift.
    fn kick_drift(&mut self) -> Result<(), Unstable> {
        self.stale_packed();
        let dt = self.dt;
        let travel_lim2 = (self.limits.max_step_travel_ratio * self.r_min / dt).powi(2);
        let p = &mut self.particles;
        let half_inv = &self.half_inv;
        let (force, torque) = (&p.force, &p.torque);
        let items: Vec<_> = p
            .pos
            .chunks_mut(PARTICLE_CHUNK)
            .zip(p.vel.chunks_mut(PARTICLE_CHUNK))
            .zip(p.omega.chunks_mut(PARTICLE_CHUNK))
            .collect();
        let mut parts = Vec::new();
        self.team.map(
            items,
            None,
            |b, ((xs, vs), ws)| {
                let mut acc = (0.0, u32::MAX);
                for (q, ((x, v), w)) in xs.iter_mut().zip(vs).zip(ws).enumerate() {
                    let i = b * PARTICLE_CHUNK + q;
                    let (hm, hi) = half_inv[i];
                    *v += force[i] * hm;
                    *w += torque[i] * hi;
                    *x += *v * dt;
                    acc = max_speed_first_bad(acc, travel_check(i, v.norm_squared(), travel_lim2));
                }
                acc
            },
            &mut parts,
        );
        let (max_v2, bad) = parts.into_iter().fold((0.0, u32::MAX), max_speed_first_bad);
        self.finish_drift(max_v2, bad)
    }

    /// After a drift: stop on the travel guard, else extend the travel bound.
    fn finish_drift(&mut self, max_v2: f64, bad: u32) -> Result<(), Unstable> {
        if bad != u32::MAX {
            self.sync_soa();
            return Err(self.travel_error(bad as usize));
        }
        self.travel += max_v2.sqrt() * self.dt;
        Ok(())
    }

    fn travel_error(&self, i: usize) -> Unstable {
        let p = &self.particles;
        let speed = p.vel[i].norm();
        let x = p.pos[i];
        let t_r = self.materials[p.material[i].0 as usize].rayleigh_time(p.radius[i]);
        Unstable {
            step: self.step + 1,
            particle: p.id[i].0,
            message: format!(
                "speed {speed:.3e} m/s at ({:.4e}, {:.4e}, {:.4e}) m moves it {:.3} of the smallest radius in one step \
                 (limits.max_step_travel_ratio = {}); the step {:.3e} s is {:.3} × its Rayleigh time. Use \
                 time.step = \"auto\" or a smaller time.step, check wall speeds and initial velocities, or raise \
                 limits.max_step_travel_ratio if such speeds are intended",
                x.x,
                x.y,
                x.z,
                speed * self.dt / self.r_min,
                self.limits.max_step_travel_ratio,
                self.dt,
                self.dt / t_r
            ),
        }
    }

    fn check_overlap(&mut self) -> Result<(), Unstable> {
        let i = self.overlap_breach;
        if i == u32::MAX {
            return Ok(());
        }
        self.sync_soa();
        let i = i as usize;
        let p = &self.particles;
        let x = p.pos[i];
        // Find the worst overlap of this particle against its bound, for the message.
        let mat = |j: usize| p.material[j].0 as usize;
        let kind = |j: usize| match p.kind[j] {
            ParticleKind::Grain => "grain",
            ParticleKind::MembraneNode => "membrane node",
        };
        let (mut worst, mut bound) = (0.0f64, self.overlap_limit(mat(i), None));
        let mut with = String::new();
        let mut consider = |ratio: f64, lim: (f64, &'static str), what: &dyn Fn() -> String| {
            if ratio / lim.0 > worst / bound.0 {
                (worst, bound, with) = (ratio, lim, what());
            }
        };
        for (k, s) in self.pair_state.iter().enumerate() {
            let (a, b) = (self.pair_first[k] as usize, self.verlet.partner[k] as usize);
            if *s > 0 && (a == i || b == i) {
                let d = (p.pos[a] - p.pos[b]).norm();
                let ratio = (p.radius[a] + p.radius[b] - d) / p.radius[a].min(p.radius[b]);
                let j = if a == i { b } else { a };
                consider(ratio, self.overlap_limit(mat(a), Some(mat(b))), &|| {
                    format!("{} {}", kind(j), p.id[j].0)
                });
            }
        }
        for k in self.wall_list.start[i]..self.wall_list.start[i + 1] {
            let wall = &self.walls[self.wall_list.wall[k as usize] as usize];
            if let Some(t) = wall.touch(&x) {
                consider(
                    (p.radius[i] - t.dist) / p.radius[i],
                    self.overlap_limit(mat(i), None),
                    &|| format!("wall \"{}\"", wall.name),
                );
            }
        }
        Err(Unstable {
            step: self.step,
            particle: p.id[i].0,
            message: format!(
                "{} {}: overlap {worst:.3} of the smaller radius with {with} at ({:.4e}, {:.4e}, {:.4e}) m exceeds {} = {}; \
                 the contacts are too soft for the load or the step too large: reduce time.step, slow the walls, \
                 or check that no particle starts inside another or behind a wall",
                kind(i), p.id[i].0, x.x, x.y, x.z, bound.1, bound.0
            ),
        })
    }

    /// Steps 4–5, the one place they run (for the first evaluation and every step), timed.
    fn compute_forces(&mut self) {
        self.step_energy = Ledger::default();
        let t0 = std::time::Instant::now();
        self.compute_pairs();
        let t1 = std::time::Instant::now();
        self.compute_membranes();
        self.phase_times.pairs += (t1 - t0).as_secs_f64();
        self.phase_times.membranes += t1.elapsed().as_secs_f64();
    }

    /// Membrane forces: edge springs and dashpots, then the follower pressure, summed in
    /// the fixed order of the edge and triangle lists (each list cut into blocks on the team).
    fn compute_membranes(&mut self) {
        if self.membranes.is_empty() {
            return;
        }
        let p = &self.particles;
        let dt = self.dt;
        let ext = &mut self.ext_force;
        let (edge_f, tri_f, hinge_f, node_f) = &mut self.membrane_scratch;
        for m in &self.membranes {
            let slot = |i: u32| m.slots[i as usize] as usize;
            // Each edge's force on its first node, each triangle's load on each of its
            // nodes, in parallel; then each node sums its own in the fixed order of its
            // incidence lists, so the result does not depend on the thread count.
            let team = &self.team;
            team.collect(
                m.edges.len(),
                1024,
                |e| match m.edge(e, &p.pos, &p.vel) {
                    Some(s) => (s.u * s.force, m.c * s.rate * s.rate * dt),
                    None => (Vec3::zeros(), 0.0),
                },
                edge_f,
            );
            let pressure = m.pressure;
            team.collect(
                m.triangles.len(),
                1024,
                |t| {
                    let [a, b, c] = m.triangles[t].map(slot);
                    // −p A n / 3 on each node, A n = area2 / 2.
                    let f = crate::engine::membrane::area2(p.pos[a], p.pos[b], p.pos[c])
                        * (-pressure / 6.0);
                    (f, f.dot(&(p.vel[a] + p.vel[b] + p.vel[c])) * dt)
                },
                tri_f,
            );
            team.collect(
                m.hinges.len(),
                1024,
                |h| m.hinge(h, |i| p.pos[slot(i)]).1,
                hinge_f,
            );
            let (edge_f, tri_f, hinge_f) = (&*edge_f, &*tri_f, &*hinge_f);
            team.collect(
                m.slots.len(),
                512,
                |q| {
                    let mut f = Vec3::zeros();
                    for &e in
                        &m.node_edges.1[m.node_edges.0[q] as usize..m.node_edges.0[q + 1] as usize]
                    {
                        let fe = edge_f[(e >> 1) as usize].0;
                        if e & 1 == 0 {
                            f += fe;
                        } else {
                            f -= fe;
                        }
                    }
                    if pressure != 0.0 {
                        for &t in
                            &m.node_tris.1[m.node_tris.0[q] as usize..m.node_tris.0[q + 1] as usize]
                        {
                            f += tri_f[t as usize].0;
                        }
                    }
                    let nh = &m.node_hinges;
                    for &e in &nh.1[nh.0[q] as usize..nh.0[q + 1] as usize] {
                        f += hinge_f[(e >> 2) as usize][(e & 3) as usize];
                    }
                    f
                },
                node_f,
            );
            for (q, &s) in m.slots.iter().enumerate() {
                ext[s as usize] = node_f[q];
            }
            // Energy flows, summed in list order.
            self.step_energy.damping += edge_f.iter().map(|e| e.1).sum::<f64>();
            if pressure != 0.0 {
                self.step_energy.vacuum += tri_f.iter().map(|t| t.1).sum::<f64>();
            }
        }
    }

    /// Steps 4 and 5: pair and sphere–wall forces.
    fn compute_pairs(&mut self) {
        let breach = if self.opts.rolling {
            self.pair_pass::<true>()
        } else {
            self.pair_pass::<false>()
        };
        self.overlap_breach = breach;
    }

    /// Pair forces by blocks of rows, each block followed by the wall entries of its
    /// particles; returns the lowest particle index whose overlap breaks the limit.
    fn pair_pass<const ROLLING: bool>(&mut self) -> u32 {
        // The records are fresh after a fused drift; anything else that moved particles
        // since (a first half-kick, carried rings, growing radii) left them stale.
        if !self.packed_fresh {
            self.refresh_packed();
        }
        let p = &self.particles;
        let n = p.len();
        let dt = self.dt;
        let opts = self.opts;
        let consts = &self.pair_consts;
        let n_mat = self.n_mat;
        let g = self.gravity;
        let vl = &mut self.verlet;
        let first = &self.pair_first;
        let partner = &vl.partner;
        let blocks = &self.row_blocks;
        let pair_bounds = &self.pair_block_bounds;
        self.row_total.resize(n, Sums::default());
        let pair_slots = split_slots(
            ROLLING,
            (&mut self.pair_out, &mut self.pair_state),
            (&mut vl.hist_t, &mut vl.hist_r),
            pair_bounds,
        );
        let totals = split_blocks(&mut self.row_total, blocks);
        // Wall entries are sorted by particle: split at the same particle blocks.
        let wl = &mut self.wall_list;
        let wb = &self.wall_block_bounds;
        let wall_slots = split_slots(
            ROLLING,
            (&mut self.wall_out, &mut self.wall_state),
            (&mut wl.hist_t, &mut wl.hist_r),
            wb,
        );
        assert_eq!(
            wall_slots.len(),
            pair_slots.len(),
            "wall entries split at the row blocks"
        );
        let wctx = WallCtx {
            p,
            pk: &self.packed,
            walls: &self.walls,
            owner: &wl.particle,
            which: &wl.wall,
            consts: &self.wall_consts,
            n_mat,
            opts,
            dt,
        };
        let ctx = PairCtx {
            p,
            pk: &self.packed,
            first,
            partner,
            consts,
            n_mat,
            opts,
            dt,
            gravity: g,
            record: self.record_slots,
            energy: !self.membranes.is_empty(),
        };
        let items: Vec<_> = pair_slots
            .into_iter()
            .zip(totals)
            .zip(wall_slots.into_iter().zip(wb.iter()))
            .map(|((slots, total), (w, &k0))| {
                (PairBlock { slots, total }, WallBlock { slots: w, k0 })
            })
            .collect();
        // Each thread's own blocks are cut by pair counts (the cost), the same cut for the
        // wall and gather passes.
        self.team.map(
            items,
            Some(pair_bounds),
            |b, (pairs, w)| {
                let rows = blocks[b]..blocks[b + 1];
                let mut diss = [0.0; 2];
                let breach = pair_block::<ROLLING>(&ctx, rows, pair_bounds[b], pairs, &mut diss);
                let (wall_breach, wall_energy) = wall_block::<ROLLING>(&wctx, w);
                BlockOut {
                    breach: breach.min(wall_breach),
                    pairs: diss,
                    walls: wall_energy,
                }
            },
            &mut self.block_energy,
        );
        // Block sums in block order, the pairs' then the walls': the same totals on any
        // number of threads.
        let mut breach = u32::MAX;
        for b in &self.block_energy {
            breach = breach.min(b.breach);
            self.step_energy.damping += b.pairs[0];
            self.step_energy.friction += b.pairs[1];
        }
        for b in &self.block_energy {
            self.step_energy.platen += b.walls[0];
            self.step_energy.damping += b.walls[1];
            self.step_energy.friction += b.walls[2];
        }
        breach
    }

    /// Mark the records stale (something moves particles through the particle arrays),
    /// first bringing the arrays up to date if only the records were.
    fn stale_packed(&mut self) {
        self.sync_soa();
        self.packed_fresh = false;
    }

    /// Copy the records' positions, velocities and spins back into the particle arrays
    /// when they are behind.
    fn sync_soa(&mut self) {
        if !self.soa_stale {
            return;
        }
        let p = &mut self.particles;
        let pk = &self.packed;
        let items: Vec<_> = p
            .pos
            .chunks_mut(ROW_BLOCK)
            .zip(p.vel.chunks_mut(ROW_BLOCK))
            .zip(p.omega.chunks_mut(ROW_BLOCK))
            .collect();
        self.team.map(
            items,
            None,
            |b, ((xs, vs), ws)| {
                for (q, ((x, v), w)) in xs.iter_mut().zip(vs).zip(ws).enumerate() {
                    (*x, *v, *w) = pk[b * ROW_BLOCK + q].motion();
                }
            },
            &mut Vec::new(),
        );
        self.soa_stale = false;
    }

    /// Copy the particle arrays into the records the pair loop reads.
    fn refresh_packed(&mut self) {
        debug_assert!(
            !self.soa_stale,
            "the particle arrays are current before a refresh"
        );
        let p = &self.particles;
        self.packed.resize(p.len(), Packed::default());
        let items: Vec<_> = self.packed.chunks_mut(ROW_BLOCK).collect();
        self.team.map(
            items,
            None,
            |b, chunk| {
                for (q, r) in chunk.iter_mut().enumerate() {
                    let i = b * ROW_BLOCK + q;
                    *r = Packed::new(&p.pos[i], p.radius[i], &p.vel[i], p.mass[i], &p.omega[i]);
                }
            },
            &mut Vec::new(),
        );
        self.packed_fresh = true;
    }

    /// Step 6 with the second half-kick; with `drift_next`, also the first half-kick and
    /// drift of the next step, returning its largest squared speed and travel offender.
    fn gather_kick(&mut self, drift_next: bool) -> Option<(f64, u32)> {
        let r = self.gather_pass(true, drift_next);
        drift_next.then_some(r)
    }

    /// Complete every particle's sums in a fixed order: row total, then the reactions of
    /// the pairs where it is second (ascending pair index), then its wall slots.
    fn gather_pass(&mut self, kick: bool, drift: bool) -> (f64, u32) {
        let dt = self.dt;
        let n = self.particles.len();
        let Particles {
            pos,
            vel,
            omega,
            force,
            torque,
            ..
        } = &mut self.particles;
        let ctx = GatherCtx {
            xs: &self.xcol_start,
            xp: &self.xcol_pair,
            po: &self.pair_out,
            wo: &self.wall_out,
            ws: &self.wall_list.start,
            rt: &self.row_total,
            ext: &self.ext_force,
            half_inv: &self.half_inv,
            clamped: &self.clamped,
            dt,
            travel_lim2: (self.limits.max_step_travel_ratio * self.r_min / dt).powi(2),
            kick,
            drift,
            soa: !self.membranes.is_empty(),
        };
        // A drift also writes the records the next pair pass reads.
        self.packed.resize(n, Packed::default());
        // Chunks of ROW_BLOCK particles, as the pair pass uses.
        let items: Vec<_> = force
            .chunks_mut(ROW_BLOCK)
            .zip(torque.chunks_mut(ROW_BLOCK))
            .zip(vel.chunks_mut(ROW_BLOCK))
            .zip(omega.chunks_mut(ROW_BLOCK))
            .zip(pos.chunks_mut(ROW_BLOCK))
            .zip(self.packed.chunks_mut(ROW_BLOCK))
            .map(|(((((f, t), v), w), x), pk)| GatherBlock { f, t, v, w, x, pk })
            .collect();
        // The pair pass's cut, so each thread gathers the particles whose pairs it just
        // computed.
        let pb = &self.pair_block_bounds;
        let weight = (pb.len() == items.len() + 1).then_some(&pb[..]);
        let mut parts = std::mem::take(&mut self.gather_parts);
        let ctx_soa = ctx.soa;
        self.team.map(
            items,
            weight,
            |b, blk| gather_block(&ctx, b * ROW_BLOCK, blk),
            &mut parts,
        );
        let r = parts
            .iter()
            .copied()
            .fold((0.0, u32::MAX), max_speed_first_bad);
        self.gather_parts = parts;
        if kick {
            // A drift leaves the records current (and the arrays too where membranes
            // read them); a kick alone writes the arrays.
            self.packed_fresh = drift;
            self.soa_stale = drift && !ctx_soa;
        }
        r
    }

    /// Snapshot of the dynamic state for a checkpoint.
    pub fn dynamic_state(&self) -> DynamicState {
        DynamicState {
            particles: self.particles.clone(),
            verlet: self.verlet.clone(),
            pair_out: self.pair_out.clone(),
            pair_state: self.pair_state.clone(),
            wall_list: self.wall_list.clone(),
            wall_out: self.wall_out.clone(),
            wall_state: self.wall_state.clone(),
            travel: self.travel,
            walls: WallState {
                offset: self.walls.iter().map(|w| w.offset).collect(),
                velocity: self.walls.iter().map(|w| w.velocity).collect(),
                stage_origin: self.stage_origin.clone(),
            },
            step: self.step,
            time: self.time,
            stage_start_time: self.stage_start_time,
            forces_ready: self.forces_ready,
            membranes: self
                .membranes
                .iter()
                .map(|m| (m.pressure, m.ramp))
                .collect(),
            growth: (self.radius_scale, self.growth),
            ledger: self.ledger,
        }
    }

    /// Restore a checkpointed state (the scene must be the one that produced it).
    pub fn restore(&mut self, s: DynamicState) {
        self.particles = s.particles;
        // The restored arrays are the state; the records are refreshed from them.
        self.soa_stale = false;
        self.packed_fresh = false;
        self.verlet = s.verlet;
        self.pair_out = s.pair_out;
        self.pair_state = s.pair_state;
        self.wall_list = s.wall_list;
        self.wall_out = s.wall_out;
        self.wall_state = s.wall_state;
        self.travel = s.travel;
        for (k, w) in self.walls.iter_mut().enumerate() {
            w.offset = s.walls.offset[k];
            w.velocity = s.walls.velocity[k];
        }
        self.stage_origin = s.walls.stage_origin;
        self.step = s.step;
        self.time = s.time;
        self.stage_start_time = s.stage_start_time;
        self.forces_ready = s.forces_ready;
        for (m, (p, ramp)) in self.membranes.iter_mut().zip(s.membranes) {
            m.pressure = p;
            m.ramp = ramp;
        }
        (self.radius_scale, self.growth) = s.growth;
        self.ledger = s.ledger;
        self.derive_particle_constants();
        self.derive_block_bounds();
    }

    /// Force exerted by the particles on each wall \[N\] and its torque about the wall's
    /// anchor [N·m], from the last force evaluation.
    pub fn wall_loads(&self) -> Vec<(Vec3, Vec3)> {
        let mut loads = vec![(Vec3::zeros(), Vec3::zeros()); self.walls.len()];
        let wl = &self.wall_list;
        for k in 0..wl.particle.len() {
            if self.wall_state[k] == 0 {
                continue;
            }
            let f = self.wall_out[k].force;
            let w = wl.wall[k] as usize;
            let i = wl.particle[k] as usize;
            let wall = &self.walls[w];
            let x = self.particles.pos[i];
            let contact = wall.touch(&x).map_or(x, |t| x - t.n * t.dist);
            loads[w].0 -= f;
            loads[w].1 -= (contact - wall.anchor()).cross(&f);
        }
        loads
    }

    /// Number of particle–particle contacts in touch, and of sliding ones.
    pub fn contact_counts(&self) -> (usize, usize) {
        let touching = self.pair_state.iter().filter(|&&s| s > 0).count();
        let sliding = self.pair_state.iter().filter(|&&s| s == 2).count();
        (touching, sliding)
    }

    /// Coordination number `2 N_c / N` of particle–particle contacts [-].
    pub fn coordination(&self) -> f64 {
        let n = self.particles.len().max(1);
        2.0 * self.contact_counts().0 as f64 / n as f64
    }

    /// Unbalanced-force ratio: mean net force on particles over mean contact force [-]
    /// (YADE's `unbalancedForce`); 0 when nothing touches.
    pub fn unbalanced_force(&self) -> f64 {
        let p = &self.particles;
        // Particles held by a clamp are not free: their net force is the clamp's reaction.
        let free = (0..p.len()).filter(|&i| !self.is_clamped(i));
        let n_free = free.clone().count().max(1);
        let net: f64 = free.map(|i| p.force[i].norm()).sum();
        let mut contact = 0.0;
        let mut count = 0usize;
        let slots = self
            .pair_out
            .iter()
            .zip(&self.pair_state)
            .chain(self.wall_out.iter().zip(&self.wall_state));
        for (o, s) in slots {
            if *s > 0 {
                contact += o.force.norm();
                count += 1;
            }
        }
        if count == 0 || contact == 0.0 {
            return 0.0;
        }
        (net / n_free as f64) / (contact / count as f64)
    }

    /// Contacts of the grains: coordination (contacts per grain, with grains, membrane
    /// nodes and walls), the same without rattlers (grains with fewer than 2 contacts),
    /// and the fraction of sliding contacts among all touching ones.
    pub fn grain_contact_stats(&self) -> (f64, f64, f64) {
        let p = &self.particles;
        let mut count = vec![0u32; p.len()];
        let (mut touching, mut sliding) = (0usize, 0usize);
        for (k, &st) in self.pair_state.iter().enumerate() {
            if st == 0 {
                continue;
            }
            touching += 1;
            sliding += (st == 2) as usize;
            count[self.pair_first[k] as usize] += 1;
            count[self.verlet.partner[k] as usize] += 1;
        }
        for (k, &st) in self.wall_state.iter().enumerate() {
            if st == 0 {
                continue;
            }
            touching += 1;
            sliding += (st == 2) as usize;
            count[self.wall_list.particle[k] as usize] += 1;
        }
        let (mut n, mut c, mut n2, mut c2) = (0usize, 0u64, 0usize, 0u64);
        for (i, &ci) in count.iter().enumerate() {
            if p.kind[i] != ParticleKind::Grain {
                continue;
            }
            n += 1;
            c += ci as u64;
            if ci >= 2 {
                n2 += 1;
                c2 += count[i] as u64;
            }
        }
        let z = if n > 0 { c as f64 / n as f64 } else { 0.0 };
        let zm = if n2 > 0 { c2 as f64 / n2 as f64 } else { 0.0 };
        let sf = if touching > 0 {
            sliding as f64 / touching as f64
        } else {
            0.0
        };
        (z, zm, sf)
    }

    /// Touching particle pairs as `(index i, index j, force on i, contact point)`
    /// (storage indices; map them to ids with `particles.id`).
    pub fn contacts(&self) -> Vec<(u32, u32, Vec3, Vec3)> {
        let p = &self.particles;
        let mut out = Vec::new();
        for (k, o) in self.pair_out.iter().enumerate() {
            if self.pair_state[k] == 0 {
                continue;
            }
            let i = self.pair_first[k] as usize;
            let j = self.verlet.partner[k] as usize;
            let d = p.pos[i] - p.pos[j];
            let dist = d.norm();
            let overlap = p.radius[i] + p.radius[j] - dist;
            let point = p.pos[i] - d / dist * (p.radius[i] - 0.5 * overlap);
            out.push((i as u32, j as u32, o.force, point));
        }
        out
    }

    /// Love–Weber stress over the axis-aligned box `[lo, hi]`, compression positive \[Pa\]:
    /// `σ = −(1/V)(Σ_c f ⊗ l − Σ_p m v ⊗ v)`, summed over particles whose centre lies in
    /// the box, `l` from the centre to the contact point, walls included.
    pub fn love_weber(&self, lo: Vec3, hi: Vec3) -> [[f64; 3]; 3] {
        let inside = |x: &Vec3| (0..3).all(|k| x[k] >= lo[k] && x[k] <= hi[k]);
        let vol: f64 = (0..3).map(|k| hi[k] - lo[k]).product();
        self.love_weber_of(inside, vol)
    }

    /// Love–Weber stress of every particle (grains and membrane nodes) over the volume
    /// `vol`, compression positive \[Pa\]: the grain skeleton with its boundary. Pairs
    /// enter with their whole branch vector, wall contacts from the centre to the contact
    /// point, kinetic term subtracted.
    pub fn love_weber_body(&self, vol: f64) -> [[f64; 3]; 3] {
        self.love_weber_of(|_| true, vol)
    }

    /// The part of the membranes' edge springs and dashpots in the stress of a sample
    /// over `vol` (tension negative) \[Pa\]: `−(1/V) Σ_e f_e l_e u_e ⊗ u_e`. Added to
    /// [`Simulation::love_weber_body`] it gives the stress of grains and sleeve as one
    /// body, which at rest equals the load on its boundary (the vacuum, the platens).
    pub fn membrane_stress(&self, vol: f64) -> [[f64; 3]; 3] {
        let p = &self.particles;
        let mut s = nalgebra::Matrix3::<f64>::zeros();
        for m in &self.membranes {
            let slot = |i: u32| m.slots[i as usize] as usize;
            for e in 0..m.edges.len() {
                if let Some(x) = m.edge(e, &p.pos, &p.vel) {
                    // Force on a is u f, branch from a to b is d.
                    s += (x.u * x.force) * x.d.transpose();
                }
            }
            // A hinge's four forces sum to zero: their moment −Σ f_q x_qᵀ, about the
            // hinge's centre for round-off.
            for h in 0..m.hinges.len() {
                let x = m.hinges[h].0.map(|i| p.pos[slot(i)]);
                let c = (x[0] + x[1] + x[2] + x[3]) / 4.0;
                let (_, f) = m.hinge(h, |i| p.pos[slot(i)]);
                for q in 0..4 {
                    s -= f[q] * (x[q] - c).transpose();
                }
            }
        }
        let s = -s / vol;
        [0, 1, 2].map(|a| [0, 1, 2].map(|b| s[(a, b)]))
    }

    fn love_weber_of(&self, inside: impl Fn(&Vec3) -> bool, vol: f64) -> [[f64; 3]; 3] {
        let p = &self.particles;
        let mut s = nalgebra::Matrix3::<f64>::zeros();
        for (k, o) in self.pair_out.iter().enumerate() {
            if self.pair_state[k] == 0 {
                continue;
            }
            let i = self.pair_first[k] as usize;
            let j = self.verlet.partner[k] as usize;
            let d = p.pos[i] - p.pos[j];
            let dist = d.norm();
            let n = d / dist;
            let overlap = p.radius[i] + p.radius[j] - dist;
            if inside(&p.pos[i]) {
                s += o.force * (-n * (p.radius[i] - 0.5 * overlap)).transpose();
            }
            if inside(&p.pos[j]) {
                s += (-o.force) * (n * (p.radius[j] - 0.5 * overlap)).transpose();
            }
        }
        let wl = &self.wall_list;
        for k in 0..wl.particle.len() {
            let i = wl.particle[k] as usize;
            if self.wall_state[k] == 0 || !inside(&p.pos[i]) {
                continue;
            }
            if let Some(t) = self.walls[wl.wall[k] as usize].touch(&p.pos[i]) {
                s += self.wall_out[k].force * (-t.n * t.dist).transpose();
            }
        }
        for i in 0..p.len() {
            if inside(&p.pos[i]) {
                s -= p.vel[i] * p.vel[i].transpose() * p.mass[i];
            }
        }
        let s = -s / vol;
        [0, 1, 2].map(|a| [0, 1, 2].map(|b| s[(a, b)]))
    }
}

/// Carry every clamped ring with the wall it rides on. Held rings (no inverse mass) get
/// the wall's velocity, so the drift moves them with it; radially free rings on a plane
/// keep their in-plane motion and are put back at their distance from the plane, with
/// the plane's normal velocity; with `pk`, the nodes' packed records follow. Returns the
/// largest such correction \[m\] (it adds to the travel bound of the neighbour lists).
fn carry_clamped_rings(
    membranes: &[Sleeve],
    p: &mut Particles,
    mut pk: Option<&mut [Packed]>,
    wall: impl Fn(usize) -> (Option<(Vec3, Vec3)>, Vec3),
) -> f64 {
    let mut moved = 0.0f64;
    for m in membranes {
        let Some([wa, wb]) = m.clamp_walls else {
            continue;
        };
        if m.held {
            continue;
        }
        let half = m.clamped.len() / 2;
        let radial = m.radial_free && m.ring_offset.len() == m.clamped.len();
        for (q, &c) in m.clamped.iter().enumerate() {
            let i = m.slots[c as usize] as usize;
            let (plane, v) = wall(if q < half { wa } else { wb });
            match plane.filter(|_| radial) {
                Some((x0, n)) => {
                    let err = (p.pos[i] - x0).dot(&n) - m.ring_offset[q];
                    p.pos[i] -= n * err;
                    moved = moved.max(err.abs());
                    let vi = p.vel[i];
                    p.vel[i] = vi - n * vi.dot(&n) + n * v.dot(&n);
                }
                None => p.vel[i] = v,
            }
            if let Some(pk) = pk.as_deref_mut() {
                pk[i].set_motion(&p.pos[i], &p.vel[i], &p.omega[i]);
            }
        }
    }
    moved
}

/// Read-only inputs of the pair loop.
struct PairCtx<'a> {
    p: &'a Particles,
    pk: &'a [Packed],
    first: &'a [u32],
    partner: &'a [u32],
    consts: &'a [PairConstants],
    n_mat: usize,
    opts: ContactOptions,
    dt: f64,
    gravity: Vec3,
    /// Write every touching pair's force to its slot (for outputs), not only cross-block ones.
    record: bool,
    /// Sum the energy the contacts dissipate (the ledger).
    energy: bool,
}

/// One block's contact slots (pairs or wall entries), from the block's first: results,
/// states, tangential and rolling histories (the last empty without rolling resistance).
struct SlotBlock<'a> {
    out: &'a mut [SlotOut],
    state: &'a mut [SlotState],
    ht: &'a mut [Vec3],
    hr: &'a mut [Vec3],
}

/// Split slot arrays at the ascending `bounds` into [`SlotBlock`]s (the rolling history
/// only `with_rolling`).
fn split_slots<'a>(
    with_rolling: bool,
    (out, state): (&'a mut [SlotOut], &'a mut [SlotState]),
    (ht, hr): (&'a mut [Vec3], &'a mut [Vec3]),
    bounds: &[usize],
) -> Vec<SlotBlock<'a>> {
    split_blocks(out, bounds)
        .into_iter()
        .zip(split_blocks(state, bounds))
        .zip(split_blocks(ht, bounds))
        .zip(split_blocks_if(with_rolling, hr, bounds))
        .map(|(((out, state), ht), hr)| SlotBlock { out, state, ht, hr })
        .collect()
}

/// What the pair pass writes for one block: its pairs' slots and its rows' sums.
struct PairBlock<'a> {
    slots: SlotBlock<'a>,
    total: &'a mut [Sums],
}

/// The hot loop: every pair of the rows `rows`, whose first pair has index `base`.
/// Writes each pair's slot, state and history, and each row's total; returns the lowest
/// particle index whose overlap breaks the limit (or `u32::MAX`). Runs the AVX2 build of
/// [`pair_block_impl`] where the CPU has it: the same operations in the same order (AVX2
/// brings no fused multiply–add), so the same numbers, with the lane columns moved by
/// shuffles and the padded sums added four at a time.
#[inline(never)]
fn pair_block<const ROLLING: bool>(
    ctx: &PairCtx,
    rows: std::ops::Range<usize>,
    base: usize,
    blk: PairBlock,
    diss: &mut [f64; 2],
) -> u32 {
    #[cfg(target_arch = "x86_64")]
    {
        if has_avx2() {
            // SAFETY: the CPU has AVX2 (checked just above).
            return unsafe { pair_block_avx2::<ROLLING>(ctx, rows, base, blk, diss) };
        }
    }
    pair_block_impl::<ROLLING>(ctx, rows, base, blk, diss, false)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn pair_block_avx2<const ROLLING: bool>(
    ctx: &PairCtx,
    rows: std::ops::Range<usize>,
    base: usize,
    blk: PairBlock,
    diss: &mut [f64; 2],
) -> u32 {
    pair_block_impl::<ROLLING>(ctx, rows, base, blk, diss, true)
}

/// [`pair_block`]'s body; `simd` says the caller runs with AVX2.
#[inline(always)]
fn pair_block_impl<const ROLLING: bool>(
    ctx: &PairCtx,
    rows: std::ops::Range<usize>,
    base: usize,
    blk: PairBlock,
    diss: &mut [f64; 2],
    simd: bool,
) -> u32 {
    let PairBlock {
        slots: SlotBlock { out, state, ht, hr },
        total,
    } = blk;
    let PairCtx {
        p,
        pk,
        first,
        partner,
        consts,
        n_mat,
        opts,
        dt,
        gravity: g,
        record,
        energy,
    } = *ctx;
    let mut breach = u32::MAX;
    // `total` holds each row's sums: gravity first, then every pair of the block in pair
    // order, as first member (the pair's force) or as second (its reaction). Reactions on
    // particles of later blocks go to the pair slots and are added by the gather.
    let (r0, r1) = (rows.start, rows.end);
    let (mass, material) = (&p.mass[..], &p.material[..]);
    for (t, i) in total.iter_mut().zip(rows.clone()) {
        *t = Sums {
            f: pad3(&(g * mass[i])),
            t: [0.0; 4],
        };
    }
    // One material: the constants are the same for every contact, set once.
    let uniform = n_mat == 1;
    let mut kc = if uniform {
        GroupConsts::uniform(&consts[0])
    } else {
        GroupConsts::default()
    };
    // Two phases per window of candidates. First the touch test alone, with no branch on
    // its outcome: the touching candidates' indices are compacted (each index is written,
    // the count advances by 0 or 1), so the loads of partners overlap instead of waiting
    // behind a mispredicted branch. Then the touching ones are evaluated LANES at a time by
    // the lane kernel (contact/lanes/), which gives the scalar law's results bit for bit,
    // straight from the packed records (`Packed`: a partner is one or two cache lines, and
    // four of them become lane columns by shuffles) to rows, which are added here in
    // contact order. A partial last group repeats its last contact; the repeats are
    // computed and dropped.
    let mut touch = [0u32; WINDOW + LANES];
    let mut opened = [0u32; WINDOW];
    let mut n = 0;
    let mut n_open;
    let kend = base + out.len();
    let mut k0 = base;
    loop {
        let k1 = (k0 + WINDOW).min(kend);
        let w = TouchWindow {
            pk,
            first,
            partner,
            state,
            base,
        };
        (n, n_open) = w.test(k0..k1, simd, &mut touch, n, &mut opened);
        for &q in &opened[..n_open] {
            let q = q as usize;
            out[q] = SlotOut::default();
            state[q] = 0;
            ht[q] = Vec3::zeros();
            if ROLLING {
                hr[q] = Vec3::zeros();
            }
        }
        let last = k1 == kend;
        let real = n;
        if last {
            while n % LANES != 0 {
                touch[n] = touch[n - 1];
                n += 1;
            }
        }
        let full = n / LANES * LANES;
        for g in (0..full).step_by(LANES) {
            let ks: [usize; LANES] = std::array::from_fn(|l| touch[g + l] as usize);
            let ij = ks.map(|k| (first[k] as usize, partner[k] as usize));
            let qs = ks.map(|k| k - base);
            if !uniform {
                for (l, &(i, j)) in ij.iter().enumerate() {
                    let ci = material[i].0 as usize * n_mat;
                    kc.set(l, &consts[ci + material[j].0 as usize]);
                }
            }
            let refs = GroupRefs {
                pi: ij.map(|(i, _)| &pk[i]),
                pj: ij.map(|(_, j)| &pk[j]),
                ht: qs.map(|q| &ht[q]),
                hr: qs.map(|q| if ROLLING { &hr[q] } else { &ht[q] }),
            };
            let res = contact_group::<ROLLING>(simd, &refs, &kc, dt, &opts, energy);
            let rows = &res.rows;
            let count = LANES.min(real - g.min(real));
            for l in 0..count {
                let ((i, j), q) = (ij[l], qs[l]);
                let force = &rows[0][l];
                let acc = &mut total[i - r0];
                add4(&mut acc.f, force);
                sub4(&mut acc.t, &rows[1][l]);
                if ROLLING {
                    add4(&mut acc.t, &rows[4][l]);
                    hr[q] = unpad(&rows[4][l]);
                }
                if j < r1 {
                    let acc = &mut total[j - r0];
                    sub4(&mut acc.f, force);
                    add4(&mut acc.t, &rows[2][l]);
                    if record {
                        out[q].force = unpad(force);
                    }
                } else {
                    out[q] = SlotOut {
                        force: unpad(force),
                        torque: unpad(&rows[2][l]),
                    };
                }
                ht[q] = unpad(&rows[3][l]);
                state[q] = 1 + ((res.sliding >> l) & 1) as u8;
            }
            // The losses and the overlap bound per group (each loss still summed in
            // contact order).
            if energy {
                for l in 0..count {
                    diss[0] += res.d_damp[l];
                    diss[1] += res.d_fric[l];
                }
            }
            if res.breach & ((1 << count) - 1) != 0 {
                for (l, &(i, j)) in ij.iter().enumerate().take(count) {
                    if (res.breach >> l) & 1 != 0 {
                        breach = breach.min(i.min(j) as u32);
                    }
                }
            }
        }
        touch.copy_within(full..n, 0);
        n -= full;
        if last {
            break;
        }
        k0 = k1;
    }
    breach
}

/// What one block of the pair pass returns.
#[derive(Clone, Copy, Debug)]
struct BlockOut {
    /// Lowest particle whose overlap (with a partner or a wall) breaks its bound.
    breach: u32,
    /// Damping and friction losses of the block's pairs \[J\].
    pairs: [f64; 2],
    /// Work of the walls, damping and friction losses of the block's wall contacts \[J\].
    walls: [f64; 3],
}

/// What the sphere–wall contacts of every block read.
struct WallCtx<'a> {
    p: &'a Particles,
    pk: &'a [Packed],
    walls: &'a [Wall],
    owner: &'a [u32],
    which: &'a [u16],
    consts: &'a [PairConstants],
    n_mat: usize,
    opts: ContactOptions,
    dt: f64,
}

/// The wall entries of one block, from entry `k0`.
struct WallBlock<'a> {
    slots: SlotBlock<'a>,
    k0: usize,
}

/// The sphere–wall contacts of one block (the AVX2 build where the CPU has it, as for
/// [`pair_block`]): returns the lowest breaching particle and the block's wall work,
/// damping and friction losses, summed in entry order.
fn wall_block<const ROLLING: bool>(c: &WallCtx, blk: WallBlock) -> (u32, [f64; 3]) {
    #[cfg(target_arch = "x86_64")]
    {
        if has_avx2() {
            // SAFETY: the CPU has AVX2 (checked just above).
            return unsafe { wall_block_avx2::<ROLLING>(c, blk) };
        }
    }
    wall_block_impl::<ROLLING>(c, blk)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn wall_block_avx2<const ROLLING: bool>(c: &WallCtx, blk: WallBlock) -> (u32, [f64; 3]) {
    wall_block_impl::<ROLLING>(c, blk)
}

#[inline(always)]
fn wall_block_impl<const ROLLING: bool>(c: &WallCtx, blk: WallBlock) -> (u32, [f64; 3]) {
    let WallBlock {
        slots: SlotBlock { out, state, ht, hr },
        k0,
    } = blk;
    let mut breach = u32::MAX;
    let mut sum = [0.0; 3];
    let mut no_roll = Vec3::zeros();
    for q in 0..out.len() {
        let hrq = if ROLLING { &mut hr[q] } else { &mut no_roll };
        let (b, e) = wall_slot::<ROLLING>(c, k0 + q, &mut out[q], &mut state[q], &mut ht[q], hrq);
        breach = breach.min(b);
        for (s, x) in sum.iter_mut().zip(e) {
            *s += x;
        }
    }
    (breach, sum)
}

/// One sphere–wall entry `k`: writes its slot, state and histories; returns the
/// breaching particle (or `u32::MAX`) and the wall's work, damping and friction losses.
#[inline(always)]
fn wall_slot<const ROLLING: bool>(
    c: &WallCtx,
    k: usize,
    out: &mut SlotOut,
    state: &mut SlotState,
    ht: &mut Vec3,
    hr: &mut Vec3,
) -> (u32, [f64; 3]) {
    let i = c.owner[k] as usize;
    let w = c.which[k] as usize;
    let wall = &c.walls[w];
    let r = c.p.radius[i];
    // The pair pass keeps the records current (the particle arrays may be behind).
    let (x, v, spin) = c.pk[i].motion();
    let touch = match wall.touch(&x) {
        Some(t) if t.dist < r && wall.active => t,
        _ => {
            *out = SlotOut::default();
            *state = 0;
            *ht = Vec3::zeros();
            *hr = Vec3::zeros();
            return (u32::MAX, [0.0; 3]);
        }
    };
    let n = touch.n;
    let overlap = r - touch.dist;
    let (r_star, lever) = match c.opts.wall_geometry {
        // A rigid (or harder) flat wall keeps its surface: the contact point is on it.
        WallGeometry::Flat => (r, touch.dist),
        WallGeometry::Liggghts => (r, r - 0.5 * overlap),
        WallGeometry::Yade => (0.5 * r, touch.dist),
    };
    let v_rel = v - wall.velocity - (spin * lever).cross(&n);
    let vn = v_rel.dot(&n);
    let kin = Kinematics {
        n,
        overlap,
        r_star,
        m_star: c.p.mass[i],
        vn,
        vt: v_rel - n * vn,
        w_rel: spin,
    };
    let pc = &c.consts[w * c.n_mat + c.p.material[i].0 as usize];
    let res = evaluate::<ROLLING>(pc, &kin, c.dt, &c.opts, ht, hr);
    *out = SlotOut {
        force: res.force,
        torque: -n.cross(&res.tangential) * lever + res.torque_roll,
    };
    *state = 1 + res.sliding as u8;
    let energy = [
        res.force.dot(&wall.velocity) * c.dt,
        res.dissipated[0],
        res.dissipated[1],
    ];
    let breach = if overlap > pc.overlap_ratio * r {
        i as u32
    } else {
        u32::MAX
    };
    (breach, energy)
}

/// What every block of the gather pass reads.
struct GatherCtx<'a> {
    xs: &'a [u32],
    xp: &'a [u32],
    po: &'a [SlotOut],
    wo: &'a [SlotOut],
    ws: &'a [u32],
    rt: &'a [Sums],
    ext: &'a [Vec3],
    half_inv: &'a [(f64, f64)],
    clamped: &'a [bool],
    dt: f64,
    travel_lim2: f64,
    kick: bool,
    drift: bool,
    /// Write the drifted motion to the particle arrays too (membrane scenes read them).
    soa: bool,
}

/// One block's particle arrays for the gather pass: forces, torques, velocities, spins,
/// positions and packed records.
struct GatherBlock<'a> {
    f: &'a mut [Vec3],
    t: &'a mut [Vec3],
    v: &'a mut [Vec3],
    w: &'a mut [Vec3],
    x: &'a mut [Vec3],
    pk: &'a mut [Packed],
}

/// One block of the gather pass, from particle `i0`: the AVX2 build where the CPU has it
/// (the same numbers, as for [`pair_block`]).
fn gather_block(ctx: &GatherCtx, i0: usize, blk: GatherBlock) -> (f64, u32) {
    #[cfg(target_arch = "x86_64")]
    {
        if has_avx2() {
            // SAFETY: the CPU has AVX2 (checked just above).
            return unsafe { gather_block_avx2(ctx, i0, blk) };
        }
    }
    gather_block_impl(ctx, i0, blk)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn gather_block_avx2(ctx: &GatherCtx, i0: usize, blk: GatherBlock) -> (f64, u32) {
    gather_block_impl(ctx, i0, blk)
}

/// Complete every particle's sums in a fixed order: row total (its own pairs and the
/// reactions of pairs in its block, in pair order), then the reactions of the pairs of
/// other blocks where it is second (ascending pair index), then its wall slots; then the
/// kick, and the drift with the packed records when asked.
#[inline(always)]
fn gather_block_impl(ctx: &GatherCtx, i0: usize, blk: GatherBlock) -> (f64, u32) {
    let GatherBlock {
        f: fb,
        t: tb,
        v: vb,
        w: wb,
        x: xb,
        pk,
    } = blk;
    let GatherCtx {
        xs,
        xp,
        po,
        wo,
        ws,
        rt,
        ext,
        half_inv,
        clamped,
        dt,
        travel_lim2,
        kick,
        drift,
        soa,
    } = *ctx;
    let has_ext = !ext.is_empty();
    let mut acc = (0.0, u32::MAX);
    let chunk = fb.iter_mut().zip(tb).zip(vb).zip(wb).zip(xb);
    for (q, ((((f, t), vel), w), x)) in chunk.enumerate() {
        let i = i0 + q;
        let (mut fs, mut ts) = (unpad(&rt[i].f), unpad(&rt[i].t));
        for c in xs[i]..xs[i + 1] {
            let o = &po[xp[c as usize] as usize];
            fs -= o.force;
            ts += o.torque;
        }
        for k in ws[i]..ws[i + 1] {
            let o = &wo[k as usize];
            fs += o.force;
            ts += o.torque;
        }
        if has_ext {
            fs += ext[i];
        }
        if !drift || (has_ext && clamped[i]) {
            // The stored totals are read only between batches (outputs, the next batch's
            // first half-kick) and, for clamped nodes, by the energy ledger; a fused step
            // skips the write.
            *f = fs;
            *t = ts;
        }
        if !kick {
            continue;
        }
        // The records are current here (the pair pass refreshed them, or the last drift
        // wrote them); the arrays may be behind.
        let (mut xi, mut vi, mut wi) = pk[q].motion();
        let (hm, hi) = half_inv[i];
        vi += fs * hm;
        wi += ts * hi;
        if !drift {
            (*x, *vel, *w) = (xi, vi, wi);
            continue;
        }
        vi += fs * hm;
        wi += ts * hi;
        xi += vi * dt;
        // Radius and mass stay as the last refresh wrote them (both are fixed within a
        // batch; growing radii mark the records stale).
        pk[q].set_motion(&xi, &vi, &wi);
        if soa {
            (*x, *vel, *w) = (xi, vi, wi);
        }
        acc = max_speed_first_bad(acc, travel_check(i, vi.norm_squared(), travel_lim2));
    }
    acc
}

/// Travel guard of one particle: its squared speed, and its index if it is NaN or beyond the limit.
#[inline(always)]
fn travel_check(i: usize, v2: f64, lim2: f64) -> (f64, u32) {
    let bad = if v2.is_nan() || v2 > lim2 {
        i as u32
    } else {
        u32::MAX
    };
    (v2, bad)
}

/// Reduction of travel checks: the largest speed and the lowest offender (deterministic).
fn max_speed_first_bad(a: (f64, u32), b: (f64, u32)) -> (f64, u32) {
    (a.0.max(b.0), a.1.min(b.1))
}
