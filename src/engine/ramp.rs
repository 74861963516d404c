//! A value ramped linearly over a stage (a membrane's pressure, the grains' radius
//! scale): a plain value type below the sleeve and the simulation, which both use it.

use serde::{Deserialize, Serialize};

/// A value ramped linearly over a stage: `from` at its start to `to` at `duration` \[s\],
/// then held (units those of the value). Stored in checkpoints as the three numbers in
/// this order (bincode writes it as it wrote the `(start, target, duration)` tuple).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Ramp {
    /// Value at the stage start.
    pub from: f64,
    /// Value at the end of the ramp and after.
    pub to: f64,
    /// Ramp duration \[s\]; 0 jumps to `to` at once.
    pub duration: f64,
}

impl Ramp {
    /// The constant ramp at `x`.
    pub fn hold(x: f64) -> Ramp {
        Ramp {
            from: x,
            to: x,
            duration: 0.0,
        }
    }

    /// The value at `tau` \[s\] into the stage: `from + (to − from) (τ / duration)` while
    /// `τ < duration`, else `to`.
    #[inline]
    pub fn at(&self, tau: f64) -> f64 {
        if self.duration > 0.0 && tau < self.duration {
            self.from + (self.to - self.from) * (tau / self.duration)
        } else {
            self.to
        }
    }
}
