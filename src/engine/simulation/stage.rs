//! Entering a stage: [`StageSettings`] is what a stage asks of the engine, resolved once
//! from the scene, and [`Simulation::enter_stage`] the one place it is applied, on a fresh
//! entry and on a restored one alike; [`CurrentStage`] is what the engine keeps of the stage
//! in progress.

use super::Simulation;
use crate::engine::bodies::Drive;
use crate::engine::walls::Motion;
use crate::engine::Vec3;

/// The stage in progress as the step follows it: each wall moves by its motion from where
/// it stood when the stage began, at the time since then.
#[derive(Clone, Debug)]
pub struct CurrentStage {
    /// Motion of each wall in the stage.
    pub motions: Vec<Motion>,
    /// Simulated time at which the stage began \[s\].
    pub start_time: f64,
    /// Offset of each wall when the stage began \[m\] (a motion's displacement is added
    /// to it).
    pub origin: Vec<Vec3>,
}

/// What one stage sets in the engine, resolved from the scene before the run.
#[derive(Clone, Debug)]
pub struct StageSettings {
    /// Motion of each wall (fixed, a velocity, a displacement program, a servo).
    pub motions: Vec<Motion>,
    /// Which walls take part in contacts (all but the ones removed up to this stage).
    pub active_walls: Vec<bool>,
    /// Whether each membrane's nodes are held in place.
    pub membrane_holds: Vec<bool>,
    /// Pressure target and ramp duration `(Pa, s)` per membrane; `None` keeps the
    /// pressure the stage starts with.
    pub pressures: Vec<Option<(f64, f64)>>,
    /// Grain growth: target radius scale and duration `(-, s)`; `None` keeps the scale.
    pub growth: Option<(f64, f64)>,
    /// Friction coefficient of every contact during the stage; `None`: the materials'.
    pub friction: Option<f64>,
    /// Rolling friction coefficient of every contact; `None`: the materials'.
    pub rolling_friction: Option<f64>,
    /// Drive of each rigid body in the stage; `None` (or no entry) keeps its drive.
    pub bodies: Vec<Option<Drive>>,
}

/// How a stage is entered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Entry {
    /// The stage begins now: its motions start from the walls' present offsets, pressure
    /// and growth ramps start from the present values, changed walls or holds rebuild
    /// the lists.
    Fresh,
    /// The state was restored from a checkpoint or a saved state taken while this stage
    /// ran (or at its end): the ramps, stage origin and lists come with the state, so
    /// only what the state does not store is set (motions, active walls, holds,
    /// friction), and nothing is rebuilt.
    Restored,
}

impl Simulation {
    /// Apply a stage's settings; the one place they are applied.
    pub fn enter_stage(&mut self, s: &StageSettings, entry: Entry) {
        // The bodies' loads depend on which walls they carry and which sleeves are held.
        self.status.loads_ready = false;
        match entry {
            Entry::Fresh => {
                self.begin_stage(s.motions.clone());
                self.set_active_walls(&s.active_walls, true);
                self.set_membrane_holds(&s.membrane_holds, true);
                self.begin_stage_membranes(&s.pressures);
                self.begin_stage_growth(s.growth);
                if let Some(b) = self.model.bodies.as_mut() {
                    b.begin_stage(&s.bodies);
                }
            }
            Entry::Restored => {
                self.clock.stage.motions = s.motions.clone();
                self.set_active_walls(&s.active_walls, false);
                self.set_membrane_holds(&s.membrane_holds, false);
            }
        }
        self.set_stage_friction(s.friction, s.rolling_friction);
    }
}
