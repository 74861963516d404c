//! What each `[[stages]]` entry asks of the engine: wall motions, active walls, membrane
//! pressures and holds, grain growth; and the [`StagePlan`]: every stage resolved once,
//! with its [`End`] and [`Role`].

use super::spec::BodyDrive;
use super::{Role, Scene, UntilSpec};
use crate::engine::bodies::Drive;
use crate::engine::simulation::StageSettings;
use crate::engine::walls::Motion;
use crate::Vec3;

impl Scene {
    /// Wall motions of stage `k`, one per wall.
    pub fn stage_motions(&self, k: usize) -> Vec<Motion> {
        let stage = &self.file.stages[k];
        self.wall_names()
            .iter()
            .map(|w| match stage.walls.get(w) {
                // A wall carried by a rigid body moves with it in every stage.
                _ if self.carrier(w).is_some() => Motion::Body(self.carrier(w).unwrap()),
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
                        smooth: 0.0,
                    },
                    _ => Motion::Fixed,
                },
            })
            .collect()
    }

    /// How long stage `k`'s triangular body drives (`stroke` and `speed`) take, the
    /// longest of them with its smoothing \[s\]: the stage's duration where it gives no
    /// end condition. `None` without such a drive.
    pub fn stage_drive_time(&self, k: usize) -> Option<f64> {
        self.file.stages[k]
            .bodies
            .values()
            .filter(|s| s.stroke.is_some())
            .filter_map(|s| s.program()?.end_time())
            .reduce(f64::max)
    }

    /// The rigid body (its index) that carries wall `name`, if any.
    pub fn carrier(&self, name: &str) -> Option<usize> {
        self.file
            .bodies
            .iter()
            .position(|b| b.walls.iter().any(|w| w == name))
    }

    /// Each rigid body's drive from stage `k` on (`None`: it keeps its drive).
    pub fn stage_bodies(&self, k: usize) -> Vec<Option<Drive>> {
        let stage = &self.file.stages[k];
        self.file
            .bodies
            .iter()
            .map(|b| {
                let s = stage.bodies.get(&b.name)?;
                if let Some(m) = s.program() {
                    return Some(Drive::Driven(m));
                }
                Some(match (&s.velocity, s.drive) {
                    (Some(v), _) => Drive::Driven(Motion::Velocity((*v).into())),
                    (_, Some(BodyDrive::Fixed)) => Drive::Fixed,
                    _ => Drive::Free,
                })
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
}

/// How a resolved stage ends.
#[derive(Clone, Debug)]
pub enum End {
    /// After this many steps.
    Steps(u64),
    /// After this much simulated time \[s\].
    Duration(f64),
    /// On a threshold, or at its `max_duration` at the latest.
    Until(UntilSpec),
}

/// Steps that `seconds` of simulated time take at step `dt` \[s\]: rounded to the
/// nearest, at least one (the run driver and the peer exporters count the same way).
fn steps_in(seconds: f64, dt: f64) -> u64 {
    (seconds / dt).round().max(1.0) as u64
}

impl End {
    /// The fixed number of steps of this end at step `dt` \[s\]: `Steps` as given,
    /// `Duration` rounded to the nearest step and at least one; `None` for a threshold end.
    pub fn step_budget(&self, dt: f64) -> Option<u64> {
        match self {
            End::Until(_) => None,
            _ => Some(self.max_steps(dt)),
        }
    }

    /// The most steps the stage can take at step `dt` \[s\]: its [`End::step_budget`], or
    /// for a threshold end its `max_duration` counted the same way.
    pub fn max_steps(&self, dt: f64) -> u64 {
        match self {
            End::Steps(n) => *n,
            End::Duration(d) => steps_in(*d, dt),
            End::Until(u) => steps_in(u.max_duration, dt),
        }
    }
}

impl Role {
    /// The default role of a stage named `name` (no `role` key): `Load` when the name
    /// starts with `load`, as the run told a loading stage before the key existed. The
    /// one place a stage name has a meaning.
    pub fn of(name: &str) -> Role {
        if name.starts_with("load") {
            Role::Load
        } else {
            Role::Prepare
        }
    }
}

/// One stage of a [`StagePlan`], resolved from its `[[stages]]` entry.
#[derive(Clone, Debug)]
pub struct PlannedStage {
    /// Name (summary, progress, `state_NAME.bin`).
    pub name: String,
    /// How it ends.
    pub end: End,
    /// Save the state at its end for `--start-from`.
    pub save_state: bool,
    /// Preparation or loading.
    pub role: Role,
    /// What it sets in the engine ([`crate::engine::simulation::Simulation::enter_stage`]).
    pub settings: StageSettings,
}

/// Every stage of a scene, in order, resolved once.
#[derive(Clone, Debug)]
pub struct StagePlan {
    /// The stages.
    pub stages: Vec<PlannedStage>,
}

impl Scene {
    /// The end condition of stage `k` (validation leaves exactly one).
    pub fn stage_end(&self, k: usize) -> End {
        let st = &self.file.stages[k];
        if let Some(n) = st.steps {
            End::Steps(n)
        } else if let Some(d) = st.duration.or_else(|| self.stage_drive_time(k)) {
            End::Duration(d)
        } else {
            End::Until(
                st.until
                    .clone()
                    .expect("validated: one end condition per stage"),
            )
        }
    }

    /// What stage `k` sets in the engine.
    pub fn stage_settings(&self, k: usize) -> StageSettings {
        let st = &self.file.stages[k];
        StageSettings {
            motions: self.stage_motions(k),
            active_walls: self.stage_active_walls(k),
            membrane_holds: self.stage_membrane_holds(k),
            pressures: self.stage_membranes(k),
            growth: self.stage_growth(k),
            friction: st.friction,
            rolling_friction: st.rolling_friction,
            bodies: self.stage_bodies(k),
        }
    }

    /// The stage plan: every stage's name, end, `save_state`, role and settings.
    pub fn stage_plan(&self) -> StagePlan {
        StagePlan {
            stages: (0..self.file.stages.len())
                .map(|k| {
                    let st = &self.file.stages[k];
                    PlannedStage {
                        name: st.name.clone(),
                        end: self.stage_end(k),
                        save_state: st.save_state,
                        role: st.role.unwrap_or(Role::of(&st.name)),
                        settings: self.stage_settings(k),
                    }
                })
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Today's count in run/ and peers/, written out.
    fn formula(d: f64, dt: f64) -> u64 {
        (d / dt).round().max(1.0) as u64
    }

    #[test]
    fn step_budget_counts_as_the_run_driver_does() {
        for (d, dt) in [
            (1e-3, 1e-6),
            (0.092, 9.2e-7),
            (2.5e-6, 1e-6),
            (1e-9, 1e-6),
            (0.3, 3.7e-7),
            (1.0, 1.0 / 3.0),
        ] {
            assert_eq!(End::Duration(d).step_budget(dt), Some(formula(d, dt)));
        }
        assert_eq!(End::Duration(1e-3).step_budget(1e-6), Some(1000));
        assert_eq!(End::Duration(1e-9).step_budget(1e-6), Some(1));
        assert_eq!(End::Steps(7).step_budget(1e-6), Some(7));
    }

    #[test]
    fn a_threshold_end_has_no_budget_but_a_cap() {
        let u = UntilSpec {
            kinetic_energy_below: Some(1e-9),
            unbalanced_force_below: None,
            servo_error_below: None,
            check_every: 1000,
            max_duration: 0.05,
        };
        let end = End::Until(u);
        assert_eq!(end.step_budget(1e-6), None);
        assert_eq!(end.max_steps(1e-6), formula(0.05, 1e-6));
        assert_eq!(End::Steps(7).max_steps(1e-6), 7);
    }

    #[test]
    fn a_stage_named_load_is_the_loading_stage() {
        assert_eq!(Role::of("load"), Role::Load);
        assert_eq!(Role::of("load_axial"), Role::Load);
        assert_eq!(Role::of("settle"), Role::Prepare);
        assert_eq!(Role::of("preload"), Role::Prepare);
    }
}
