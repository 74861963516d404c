//! The value types of the simulation: contact slots, phase times, the
//! guards and their error, the energy ledger and the checkpointed dynamic state.

use crate::engine::neighbor::{VerletList, WallList};
use crate::engine::particles::Particles;
use crate::engine::ramp::Ramp;
use crate::engine::Vec3;
use serde::{Deserialize, Serialize};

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
    /// The rigid bodies: their loads summed and rapier's step (0 without bodies).
    pub bodies: f64,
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
    /// Rotation of each wall (`None`: never turned).
    pub rotation: Vec<Option<nalgebra::UnitQuaternion<f64>>>,
    /// Angular velocity of each wall \[rad/s\].
    pub spin: Vec<Vec3>,
    /// Offset of each wall when the current stage began \[m\].
    pub stage_origin: Vec<Vec3>,
}

/// Energy flows summed over every step since the run began \[J\] (docs/PHYSICS.md §5's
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
    /// Work of the outside pressure on the sealed ends riding on rigid bodies (`−p A`
    /// at the ring's centre, times the body's velocity there); 0 without bodies.
    pub caps: f64,
    /// What the contact springs' stiffness changes put into their stored energy at fixed
    /// history (`hertz_mindlin::stiffness_work`): no force's work, the incremental law's
    /// own; counted as an input so that the stored energy's change balances.
    pub stiffness: f64,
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
    /// Bound on the travel of any particle since the last rebuild \[m\].
    pub travel: f64,
    /// Each particle's position at the last rebuild, the reference of `travel` (empty
    /// before the first rebuild).
    pub travel_ref: Vec<Vec3>,
    /// The grain growth summed since the last rebuild \[m\] (part of `travel`).
    pub grown: f64,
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
    /// Each membrane's pressure \[Pa\] and its stage ramp.
    pub membranes: Vec<(f64, Ramp)>,
    /// Grain radius scale [-] and its stage ramp.
    pub growth: (f64, Ramp),
    /// Energy flows since the run began.
    pub ledger: Ledger,
    /// The rigid bodies' world (rapier's sets, drives and stage time), if any.
    pub bodies: Option<Vec<u8>>,
}

impl DynamicState {
    /// Whether this state fits a simulation of `n` particles, `materials` materials,
    /// `walls` walls and `membranes` membranes: every array of the right length and every
    /// index in range, so that restoring it cannot panic or read out of bounds. A state
    /// saved by another scene fails here (the run refuses it before this, naming the
    /// scene keys that differ; this is the last line).
    pub fn fits(
        &self,
        n: usize,
        materials: usize,
        walls: usize,
        membranes: usize,
    ) -> Result<(), String> {
        let p = &self.particles;
        let lens = [
            ("id", p.id.len()),
            ("pos", p.pos.len()),
            ("vel", p.vel.len()),
            ("omega", p.omega.len()),
            ("force", p.force.len()),
            ("torque", p.torque.len()),
            ("radius", p.radius.len()),
            ("mass", p.mass.len()),
            ("inertia", p.inertia.len()),
            ("material", p.material.len()),
            ("kind", p.kind.len()),
        ];
        if let Some((what, len)) = lens.iter().find(|(_, l)| *l != n) {
            return Err(format!("{len} particle {what} values for {n} particles"));
        }
        if !self.travel_ref.is_empty() && self.travel_ref.len() != n {
            return Err(format!(
                "{} travel reference positions for {n} particles",
                self.travel_ref.len()
            ));
        }
        if let Some(m) = p.material.iter().find(|m| m.0 as usize >= materials) {
            return Err(format!("material {} of {materials}", m.0));
        }
        let v = &self.verlet;
        let pairs = v.partner.len();
        let csr = |name: &str, start: &[u32], len: usize| -> Result<(), String> {
            let ok = start.is_empty()
                || (start.len() == n + 1
                    && start[n] as usize == len
                    && start.windows(2).all(|w| w[0] <= w[1]));
            if ok {
                Ok(())
            } else {
                Err(format!(
                    "a malformed {name} ({} offsets for {n} particles, {len} entries)",
                    start.len()
                ))
            }
        };
        csr("pair list", &v.row_start, pairs)?;
        if !v.col_start.is_empty() {
            csr("pair list transpose", &v.col_start, v.col_pair.len())?;
        }
        let counts = [
            ("pair tangential histories", v.hist_t.len(), pairs),
            // Without rolling resistance the rolling histories stay empty.
            (
                "pair rolling histories",
                v.hist_r.len(),
                if v.hist_r.is_empty() { 0 } else { pairs },
            ),
            (
                "transposed pairs",
                v.col_pair.len(),
                if v.col_start.is_empty() {
                    v.col_pair.len()
                } else {
                    pairs
                },
            ),
            (
                "pair forces",
                self.pair_out.len(),
                if self.pair_out.is_empty() { 0 } else { pairs },
            ),
            (
                "pair states",
                self.pair_state.len(),
                if self.pair_state.is_empty() { 0 } else { pairs },
            ),
        ];
        let w = &self.wall_list;
        let entries = w.particle.len();
        csr("wall list", &w.start, entries)?;
        let wall_counts = [
            ("wall entries' walls", w.wall.len(), entries),
            ("wall tangential histories", w.hist_t.len(), entries),
            (
                "wall rolling histories",
                w.hist_r.len(),
                if w.hist_r.is_empty() { 0 } else { entries },
            ),
            (
                "wall forces",
                self.wall_out.len(),
                if self.wall_out.is_empty() { 0 } else { entries },
            ),
            (
                "wall states",
                self.wall_state.len(),
                if self.wall_state.is_empty() {
                    0
                } else {
                    entries
                },
            ),
            ("wall offsets", self.walls.offset.len(), walls),
            ("wall velocities", self.walls.velocity.len(), walls),
            ("wall rotations", self.walls.rotation.len(), walls),
            ("wall spins", self.walls.spin.len(), walls),
            ("wall stage origins", self.walls.stage_origin.len(), walls),
            ("membrane pressures", self.membranes.len(), membranes),
        ];
        if let Some((what, got, want)) = counts.iter().chain(&wall_counts).find(|(_, g, w)| g != w)
        {
            return Err(format!("{got} {what} where {want} belong"));
        }
        if v.partner.iter().any(|&j| j as usize >= n) || w.particle.iter().any(|&i| i as usize >= n)
        {
            return Err(format!(
                "a contact with a particle beyond the {n} there are"
            ));
        }
        if v.col_pair.iter().any(|&k| k as usize >= pairs) {
            return Err("a transposed pair beyond the pair list".into());
        }
        if w.wall.iter().any(|&k| k as usize >= walls) {
            return Err(format!(
                "a wall contact with a wall beyond the {walls} there are"
            ));
        }
        if !w.ref_offset.is_empty() && w.ref_offset.len() != walls {
            return Err(format!(
                "{} wall reference offsets for {walls} walls",
                w.ref_offset.len()
            ));
        }
        Ok(())
    }
}
