//! What each `[[stages]]` entry asks of the engine: wall motions, active walls, membrane
//! pressures and holds, grain growth.

use super::Scene;
use crate::engine::walls::Motion;
use crate::Vec3;

impl Scene {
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
}
