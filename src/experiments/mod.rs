//! What a specimen measures and the tests run on it: the measures of a membrane clamped
//! to two platens ([`specimen`]), the VPP uniaxial test ([`vpp`]) and the paper's
//! absorber device ([`absorber`]). An experiment reads the engine's state and writes through
//! the [`Output`] trait; it imports nothing but [`crate::engine`] and [`crate::output`].

pub mod absorber;
pub mod grain_scale;
pub mod specimen;
pub mod vpp;

use crate::engine::simulation::Simulation;
use crate::output::Output;
use std::io;

/// A test run on a specimen: an [`Output`] (its own CSV file, on its own schedule) that
/// also hears when stages begin and keeps a state across checkpoints.
pub trait Experiment: Output {
    /// A stage begins (not when a run resumes into it); `loading` when it loads the
    /// specimen. True when the state now is a new reference whose row the run should
    /// write at once.
    fn stage_begins(&mut self, sim: &Simulation, loading: bool) -> bool;
    /// The log line at the end of stage `stage`.
    fn stage_summary(&self, sim: &Simulation, stage: &str) -> String;
    /// Its state to checkpoint, encoded by the experiment itself: the run driver stores
    /// the bytes as they are (checkpoint version 6) and hands them back to
    /// [`Experiment::restore`].
    fn state(&self) -> Vec<u8>;
    /// Take back the state of [`Experiment::state`] from a checkpoint or a saved stage
    /// state; an error says why the bytes do not fit this experiment.
    fn restore(&mut self, state: &[u8]) -> Result<(), String>;
    /// The run is complete (every stage done, `sim` in its final state): flush, measure
    /// what is measured at the end, and draw; `log` takes the lines for the verbose log.
    /// Warnings go to stderr.
    fn complete(&mut self, sim: &Simulation, log: &dyn Fn(&str)) -> io::Result<()>;
    /// What the run measured, for `summary.json`'s `experiment` entry (`None`: nothing
    /// beyond its own files).
    fn figures(&self) -> Option<serde_json::Value> {
        None
    }
}
