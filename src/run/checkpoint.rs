//! `checkpoint.bin` and the `state_<stage>.bin` files: what they hold, how they are
//! written and read, and the trimming of the CSV files on resume.

use super::summary::StageReport;
use super::{io_err, RunError};
use crate::engine::simulation::{DynamicState, Simulation};
use crate::output::write_atomic;
use serde::{Deserialize, Serialize};
use std::fs;
use std::path::Path;

/// Format version of `checkpoint.bin`.
///
/// - 5: the VPP sample's strain reference stored by the driver;
/// - 6: the experiment's state as opaque bytes that the experiment encodes itself.
const CHECKPOINT_VERSION: u32 = 6;

/// What `checkpoint.bin` holds.
#[derive(Serialize, Deserialize)]
pub(super) struct Checkpoint {
    pub(super) version: u32,
    /// Stage being run and steps done in it.
    pub(super) stage: usize,
    pub(super) stage_steps: u64,
    /// Reports of finished stages (and the partial one).
    pub(super) reports: Vec<StageReport>,
    pub(super) state: DynamicState,
    /// The experiment's state, as [`crate::experiments::Experiment::state`] encoded it
    /// (empty without an experiment).
    pub(super) experiment: Vec<u8>,
}

impl Checkpoint {
    /// The checkpoint of `sim` now, `stage_steps` into stage `stage`.
    pub(super) fn now(
        stage: usize,
        stage_steps: u64,
        reports: &[StageReport],
        sim: &Simulation,
        experiment: Vec<u8>,
    ) -> Checkpoint {
        Checkpoint {
            version: CHECKPOINT_VERSION,
            stage,
            stage_steps,
            reports: reports.to_vec(),
            state: sim.dynamic_state(),
            experiment,
        }
    }
}

/// Write `dir/checkpoint.bin` atomically and synced to disk.
pub(super) fn write_checkpoint(dir: &Path, ck: &Checkpoint) -> Result<(), RunError> {
    let path = dir.join("checkpoint.bin");
    let bytes = bincode::serialize(ck)
        .map_err(|e| RunError::Io(format!("cannot encode the checkpoint: {e}")))?;
    write_atomic(&path, &bytes, true).map_err(|e| io_err(e.doing, &e.path)(e.error))
}

/// Write the state file `path` (`state_<stage>.bin`) atomically.
pub(super) fn write_state(path: &Path, ck: &Checkpoint) -> Result<(), RunError> {
    let bytes = bincode::serialize(ck).expect("state encodes");
    write_atomic(path, &bytes, false).map_err(|e| io_err("cannot write", path)(e.error))
}

pub(super) fn read_checkpoint(path: &Path) -> Result<Checkpoint, RunError> {
    let bytes = fs::read(path).map_err(io_err("cannot read", path))?;
    let ck: Checkpoint = bincode::deserialize(&bytes).map_err(|e| {
        RunError::Io(format!(
            "{} is not a readable checkpoint: {e}",
            path.display()
        ))
    })?;
    if ck.version != CHECKPOINT_VERSION {
        return Err(RunError::Io(format!(
            "{} has checkpoint version {}, this jamdem reads {CHECKPOINT_VERSION}",
            path.display(),
            ck.version
        )));
    }
    Ok(ck)
}

/// Keep only the `series.csv` rows up to `step` (used on resume).
pub(super) fn truncate_series(path: &Path, step: u64) -> Result<(), RunError> {
    let text = fs::read_to_string(path).map_err(io_err("cannot read", path))?;
    let mut kept = String::new();
    for (n, line) in text.lines().enumerate() {
        let keep = n == 0
            || line
                .split(',')
                .next()
                .and_then(|s| s.parse::<u64>().ok())
                .is_some_and(|s| s <= step);
        if keep {
            kept.push_str(line);
            kept.push('\n');
        }
    }
    fs::write(path, kept).map_err(io_err("cannot write", path))
}
