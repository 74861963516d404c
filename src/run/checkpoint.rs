//! `checkpoint.bin` and the `state_<stage>.bin` files: what they hold, how they are
//! written and read, and the trimming of the CSV files on resume.

use super::summary::StageReport;
use super::{io_err, RunError};
use crate::engine::simulation::{DynamicState, Simulation};
use crate::output::write_atomic;
use serde::{Deserialize, Serialize};
use std::fs;
use std::path::Path;

/// Format version of `checkpoint.bin` and the state files.
///
/// - 5: the VPP sample's strain reference stored by the driver;
/// - 6: the experiment's state as opaque bytes that the experiment encodes itself;
/// - 7: a header (magic, version, scene hash, length, checksum) before the bincode body,
///   and the resolved scene of the run that wrote it inside;
/// - 8: the neighbour lists' travel reference (each particle's position at the last
///   rebuild) and the growth since then;
/// - 9: each wall's rotation and spin, the turned walls' references in the wall list,
///   and the rigid bodies' world;
/// - 10: the rigid bodies' energy flows, the vacuum's work on the sealed ends they carry
///   (the ledger's `caps`), and the absorber test's work to its largest displacement,
///   tilts and escape count;
/// - 11: the energy ledger's stiffness work (`Ledger::stiffness`, and in the experiments'
///   energy terms).
const CHECKPOINT_VERSION: u32 = 11;

/// First bytes of a checkpoint or state file.
const MAGIC: &[u8; 8] = b"JAMDEMCK";

/// Header length: magic, version (u32), scene hash, body length, checksum (u64 each).
const HEADER: usize = 8 + 4 + 8 + 8 + 8;

/// What `checkpoint.bin` and `state_<stage>.bin` hold.
#[derive(Serialize, Deserialize)]
pub(super) struct Checkpoint {
    /// Stage being run and steps done in it.
    pub(super) stage: usize,
    pub(super) stage_steps: u64,
    /// Reports of finished stages (and the partial one).
    pub(super) reports: Vec<StageReport>,
    /// The resolved scene (TOML) of the run that wrote it: `--resume` and
    /// `--start-from` compare it with theirs before restoring anything.
    pub(super) scene: String,
    pub(super) state: DynamicState,
    /// The experiment's state, as [`crate::experiments::Experiment::state`] encoded it
    /// (empty without an experiment).
    pub(super) experiment: Vec<u8>,
}

impl Checkpoint {
    /// The checkpoint of `sim` now, `stage_steps` into stage `stage`, of the run of the
    /// resolved scene `scene`.
    pub(super) fn now(
        stage: usize,
        stage_steps: u64,
        reports: &[StageReport],
        scene: &str,
        sim: &Simulation,
        experiment: Vec<u8>,
    ) -> Checkpoint {
        Checkpoint {
            stage,
            stage_steps,
            reports: reports.to_vec(),
            scene: scene.to_string(),
            state: sim.dynamic_state(),
            experiment,
        }
    }
}

/// 64-bit FNV-1a hash of `bytes`: the checksum of a checkpoint and the hash of a scene.
/// Not cryptographic: it detects damage and mix-ups, not forgery.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    fnv1a_parts(&[bytes])
}

/// [`fnv1a`] of the concatenation of `parts`.
fn fnv1a_parts(parts: &[&[u8]]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in parts.iter().flat_map(|p| p.iter()) {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The bincode options of the body: those of `bincode::serialize`, with a size limit
/// on reading so that no length read from a file allocates more than the file holds.
fn body_options(limit: u64) -> impl bincode::Options {
    use bincode::Options;
    bincode::DefaultOptions::new()
        .with_fixint_encoding()
        .with_limit(limit)
}

/// The file's bytes: header, then the bincode body.
fn encode(ck: &Checkpoint) -> Result<Vec<u8>, RunError> {
    use bincode::Options;
    let body = body_options(u64::MAX)
        .serialize(ck)
        .map_err(|e| RunError::Io(format!("cannot encode the checkpoint: {e}")))?;
    let mut out = Vec::with_capacity(HEADER + body.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&CHECKPOINT_VERSION.to_le_bytes());
    out.extend_from_slice(&fnv1a(ck.scene.as_bytes()).to_le_bytes());
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    let sum = fnv1a_parts(&[&out, &body]);
    out.extend_from_slice(&sum.to_le_bytes());
    out.extend_from_slice(&body);
    Ok(out)
}

/// Read back what [`encode`] wrote, checking the magic, the version, the length and the
/// checksum before decoding anything.
pub(super) fn decode(bytes: &[u8], path: &Path) -> Result<Checkpoint, RunError> {
    let bad = |why: String| {
        RunError::Io(format!(
            "{} is not a usable checkpoint: {why}",
            path.display()
        ))
    };
    if bytes.len() < HEADER || &bytes[..8] != MAGIC {
        // Versions up to 6 began with their version number (a little-endian u32).
        let old = bytes
            .get(..4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
        return Err(match old {
            Some(v @ 1..=6) => bad(format!(
                "it has checkpoint version {v}, this jamdem reads {CHECKPOINT_VERSION}: rerun the stage that wrote it"
            )),
            _ => bad(format!(
                "it does not start as a jamdem checkpoint does ({} bytes, no \"JAMDEMCK\" header)",
                bytes.len()
            )),
        });
    }
    let u64_at = |k: usize| u64::from_le_bytes(bytes[k..k + 8].try_into().unwrap());
    let version = u32::from_le_bytes(bytes[8..12].try_into().unwrap());
    if version != CHECKPOINT_VERSION {
        return Err(bad(format!(
            "it has checkpoint version {version}, this jamdem reads {CHECKPOINT_VERSION}: rerun the stage that wrote it (a sweep: delete its prep/ folder)"
        )));
    }
    let (len, sum) = (u64_at(20), u64_at(28));
    let body = &bytes[HEADER..];
    if len != body.len() as u64 {
        return Err(bad(format!(
            "its header announces {len} bytes of state but {} follow: the file is truncated or damaged",
            body.len()
        )));
    }
    let actual = fnv1a_parts(&[&bytes[..28], body]);
    if actual != sum {
        return Err(bad(format!(
            "its checksum {actual:016x} differs from the one it was written with ({sum:016x}): the file is damaged"
        )));
    }
    use bincode::Options;
    let ck: Checkpoint = body_options(len)
        .deserialize(body)
        .map_err(|e| bad(format!("its body does not decode ({e})")))?;
    if fnv1a(ck.scene.as_bytes()) != u64_at(12) {
        return Err(bad(
            "its scene hash does not match the scene it holds".into()
        ));
    }
    Ok(ck)
}

/// Write `dir/checkpoint.bin` atomically and synced to disk.
pub(super) fn write_checkpoint(dir: &Path, ck: &Checkpoint) -> Result<(), RunError> {
    let path = dir.join("checkpoint.bin");
    let bytes = encode(ck)?;
    write_atomic(&path, &bytes, true).map_err(|e| io_err(e.doing, &e.path)(e.error))
}

/// Write the state file `path` (`state_<stage>.bin`) atomically.
pub(super) fn write_state(path: &Path, ck: &Checkpoint) -> Result<(), RunError> {
    let bytes = encode(ck)?;
    write_atomic(path, &bytes, false).map_err(|e| io_err("cannot write", path)(e.error))
}

/// Read and check a checkpoint or state file (its own integrity, not yet whether it
/// fits a scene: see [`super::start`]).
pub(super) fn read_checkpoint(path: &Path) -> Result<Checkpoint, RunError> {
    let bytes = fs::read(path).map_err(io_err("cannot read", path))?;
    decode(&bytes, path)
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
