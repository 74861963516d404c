//! What a run reports: the per-stage timing, `summary.json`, and the progress bar.

use serde::{Deserialize, Serialize};
use std::io;

/// Timing of one stage, as written to `summary.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StageReport {
    /// Stage name.
    pub name: String,
    /// Steps run in this stage.
    pub steps: u64,
    /// Wall-clock time \[s\].
    pub wall_seconds: f64,
    /// `particles × steps / wall_seconds`.
    pub particle_steps_per_second: f64,
    /// How the stage ended.
    pub end: String,
}

/// `summary.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    /// Scene file.
    pub scene: String,
    /// Scene name.
    pub name: String,
    /// jamdem version.
    pub jamdem_version: String,
    /// Time step \[s\].
    pub time_step: f64,
    /// Why this step.
    pub time_step_reason: String,
    /// Rayleigh time \[s\].
    pub rayleigh_time: f64,
    /// Rayon threads.
    pub threads: usize,
    /// Number of particles.
    pub particles: usize,
    /// Steps in all.
    pub steps: u64,
    /// Simulated time at the end \[s\].
    pub time: f64,
    /// Neighbour-list rebuilds.
    pub neighbor_rebuilds: u64,
    /// Per-stage figures.
    pub stages: Vec<StageReport>,
    /// Mass scaling factor (`time.mass_scale`; 1 = real inertia).
    pub mass_scale: f64,
    /// What the scene's experiment measured (the absorber's peak force and absorbed
    /// energy), where it reports figures.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub experiment: Option<serde_json::Value>,
}

/// The progress bar of stage `name` over `total` steps; hidden unless `enabled` and
/// stderr is a terminal.
pub(super) fn progress_bar(enabled: bool, total: u64, name: &str) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if !enabled || !io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix:>12} [{bar:30}] {pos}/{len} steps  {msg}  ETA {eta}",
        )
        .unwrap()
        .progress_chars("=> "),
    );
    bar.set_prefix(name.to_string());
    bar
}
