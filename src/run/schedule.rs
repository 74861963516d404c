//! When a stage ends (steps, duration, or a threshold with its time limit) and how many
//! steps run between two events (end, check, output, checkpoint, halt), so the fused
//! step loop runs uninterrupted in between.

use crate::engine::simulation::Simulation;
use crate::scene::{End, UntilSpec};

/// Most steps run between two looks at the clock and the progress bar.
const PROGRESS_BATCH: u64 = 500;

/// A stage's step budget.
pub(super) struct Schedule {
    /// Steps the stage runs (`steps`, or `duration` in steps).
    target: Option<u64>,
    /// Most steps a threshold stage runs (`until.max_duration` in steps).
    max_steps: Option<u64>,
    /// The threshold of a threshold stage.
    until: Option<UntilSpec>,
}

/// How a stage ended.
pub(super) enum Ended {
    /// As planned: by its steps or its threshold.
    Done(String),
    /// At its time limit before the threshold was met (worth a warning).
    GaveUp(String),
}

impl Schedule {
    /// The budget of a stage that ends at `end`, at time step `dt` \[s\].
    pub(super) fn new(end: &End, dt: f64) -> Schedule {
        let until = match end {
            End::Until(u) => Some(u.clone()),
            _ => None,
        };
        Schedule {
            target: end.step_budget(dt),
            max_steps: until.as_ref().map(|_| end.max_steps(dt)),
            until,
        }
    }

    /// Length of the progress bar (0 when unknown).
    pub(super) fn total(&self) -> u64 {
        self.target.or(self.max_steps).unwrap_or(0)
    }

    /// Whether the stage has ended after `stage_steps` of its steps, and how.
    pub(super) fn ended(&self, sim: &Simulation, stage_steps: u64) -> Option<Ended> {
        if self.target.is_some_and(|t| stage_steps >= t) {
            return Some(Ended::Done(format!("reached {} steps", stage_steps)));
        }
        if let Some(u) = &self.until {
            if stage_steps > 0 && stage_steps.is_multiple_of(u.check_every) {
                let ke = sim.particles.kinetic_energy();
                let ub = sim.unbalanced_force();
                let ok_ke = u.kinetic_energy_below.is_none_or(|x| ke < x);
                let ok_ub = u.unbalanced_force_below.is_none_or(|x| ub < x);
                let se = sim.servo_error();
                let ok_se = u.servo_error_below.is_none_or(|x| se < x);
                if ok_ke && ok_ub && ok_se {
                    return Some(Ended::Done(format!("threshold met at step {stage_steps}: kinetic energy {ke:.3e} J, unbalanced force {ub:.3e}, servo error {se:.3e}")));
                }
            }
            if stage_steps >= self.max_steps.unwrap_or(u64::MAX) {
                return Some(Ended::GaveUp(format!("max_duration reached before the threshold (kinetic energy {:.3e} J, unbalanced force {:.3e}, servo error {:.3e})", sim.particles.kinetic_energy(), sim.unbalanced_force(), sim.servo_error())));
            }
        }
        None
    }

    /// Steps to run now: up to the stage's next end or check (`stage_steps` into it),
    /// the next step (global `step`) that is a multiple of one of `every` (0 = never),
    /// and `halt_at_step`.
    pub(super) fn next_batch(
        &self,
        stage_steps: u64,
        step: u64,
        every: impl IntoIterator<Item = u64>,
        halt_at_step: Option<u64>,
    ) -> u64 {
        let mut batch = PROGRESS_BATCH;
        if let Some(t) = self.target {
            batch = batch.min(t - stage_steps);
        }
        if let Some(u) = &self.until {
            batch = batch.min(until_every(u.check_every, stage_steps));
            batch = batch.min(
                self.max_steps
                    .unwrap_or(u64::MAX)
                    .saturating_sub(stage_steps)
                    .max(1),
            );
        }
        for every in every {
            batch = batch.min(until_every(every, step));
        }
        if let Some(h) = halt_at_step {
            batch = batch.min(h.saturating_sub(step).max(1));
        }
        batch
    }
}

/// Steps from `now` to the next multiple of `every` (`u64::MAX` when `every` is 0).
fn until_every(every: u64, now: u64) -> u64 {
    if every > 0 {
        every - now % every
    } else {
        u64::MAX
    }
}
