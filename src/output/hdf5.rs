//! HDF5 snapshot writer: one self-contained `.h5` file per output step.
//!
//! Layout of each file (all values SI):
//!
//! | path                          | type | shape |
//! |-------------------------------|------|-------|
//! | `/` attribute `step`          | u64  | scalar |
//! | `/` attribute `time`          | f64  | scalar |
//! | `/` attribute `jamdem_version`| variable-length UTF-8 string | scalar |
//! | `/particles/id`               | u32  | N |
//! | `/particles/position`         | f64  | N×3 |
//! | `/particles/velocity`         | f64  | N×3 |
//! | `/particles/angular_velocity` | f64  | N×3 |
//! | `/particles/radius`           | f64  | N |
//! | `/particles/material`         | u32  | N |
//! | `/particles/kind`             | u32  | N (0 grain, 1 membrane node) |
//! | `/contacts/pairs`             | u32  | M×2 (particle ids) |
//! | `/contacts/force`             | f64  | M×3 (force on the first id of the pair) |
//! | `/contacts/point`             | f64  | M×3 |
//!
//! Each group also carries a `count` attribute (u64: N or M). Empty arrays
//! (N = 0 or M = 0) are written as zero-length datasets of the full rank
//! (e.g. 0×3), which h5py opens as empty arrays.
//!
//! The file is first written to `<path>.h5.tmp` (via `Path::with_extension`),
//! flushed to disk, and then renamed onto `path`, so a crash never leaves a
//! truncated snapshot under the final name.

use std::fs;
use std::io::{self, BufWriter, Write};
use std::path::Path;

use hdf5_pure::{AttrValue, FileBuilder, GroupBuilder};

use super::{failed, with_frame, Frame, Output, Stage};
use crate::engine::simulation::Simulation;
use std::path::PathBuf;

/// The HDF5 snapshots of a run: `dir/snapshots/snap_<step>.h5` every `every` steps.
pub struct Snapshots {
    /// The run folder.
    dir: PathBuf,
    /// Steps between snapshots.
    every: u64,
}

impl Snapshots {
    /// Snapshots into `dir/snapshots` (created here) every `every` steps.
    pub fn new(dir: &Path, every: u64) -> io::Result<Snapshots> {
        fs::create_dir_all(dir.join("snapshots"))
            .map_err(failed(format!("cannot create {}", dir.display())))?;
        Ok(Snapshots {
            dir: dir.to_path_buf(),
            every,
        })
    }
}

impl Output for Snapshots {
    fn every(&self) -> u64 {
        self.every
    }

    fn write(&mut self, sim: &Simulation, _stage: Stage) -> io::Result<()> {
        let p = self
            .dir
            .join("snapshots")
            .join(format!("snap_{:08}.h5", sim.clock.step));
        with_frame(sim, |f| write_snapshot(&p, f))
            .map_err(failed(format!("cannot write {}", p.display())))
    }
}

/// Write one snapshot file (one HDF5 file per snapshot) at `path`.
///
/// The parent directory is created if it does not exist. The data goes to
/// `path.with_extension("h5.tmp")` first and is renamed onto `path` only after
/// it has been written and synced completely. Fails with
/// [`io::ErrorKind::InvalidInput`] when the per-particle or per-contact slices
/// of `frame` disagree in length; any error from the HDF5 encoder is returned
/// as an [`io::Error`] whose message names `path`.
pub fn write_snapshot(path: &Path, frame: &Frame) -> io::Result<()> {
    frame.check().map_err(|msg| invalid(path, msg))?;

    if let Some(parent) = path.parent() {
        if !parent.as_os_str().is_empty() {
            fs::create_dir_all(parent)?;
        }
    }

    let builder = build_file(frame);

    let tmp = path.with_extension("h5.tmp");
    let result = write_builder(&tmp, builder).and_then(|()| fs::rename(&tmp, path));
    if result.is_err() {
        // Best effort: do not leave a partial temporary file behind.
        let _ = fs::remove_file(&tmp);
    }
    result.map_err(|e| {
        io::Error::new(
            e.kind(),
            format!("writing HDF5 snapshot {}: {}", path.display(), e),
        )
    })
}

/// Serialize the assembled file into `tmp` through a buffered writer and sync it.
fn write_builder(tmp: &Path, builder: FileBuilder) -> io::Result<()> {
    let file = fs::File::create(tmp)?;
    let mut out = BufWriter::with_capacity(1 << 20, file);
    builder.finish_to(&mut out).map_err(hdf5_to_io)?;
    out.flush()?;
    let file = out.into_inner().map_err(|e| e.into_error())?;
    file.sync_all()
}

/// Turn an hdf5-pure error into an `io::Error`, keeping the kind of a wrapped I/O error.
fn hdf5_to_io(e: hdf5_pure::Error) -> io::Error {
    match e {
        hdf5_pure::Error::Io(inner) => inner,
        other => io::Error::other(other.to_string()),
    }
}

/// An `InvalidInput` error that names the snapshot path.
fn invalid(path: &Path, msg: String) -> io::Error {
    io::Error::new(
        io::ErrorKind::InvalidInput,
        format!("HDF5 snapshot {}: {}", path.display(), msg),
    )
}

/// Assemble the whole file in an hdf5-pure builder.
fn build_file(frame: &Frame) -> FileBuilder {
    let mut fb = FileBuilder::new();
    fb.set_attr("step", AttrValue::U64(frame.step));
    fb.set_attr("time", AttrValue::F64(frame.time));
    fb.set_attr(
        "jamdem_version",
        AttrValue::VarLenString(env!("CARGO_PKG_VERSION").to_string()),
    );

    let n = frame.ids.len();
    let mut particles = fb.create_group("particles");
    particles.set_attr("count", AttrValue::U64(n as u64));
    particles
        .create_dataset("id")
        .with_u32_data(frame.ids)
        .with_shape(&[n as u64]);
    vec3_dataset(&mut particles, "position", frame.pos);
    vec3_dataset(&mut particles, "velocity", frame.vel);
    vec3_dataset(&mut particles, "angular_velocity", frame.omega);
    particles
        .create_dataset("radius")
        .with_f64_data(frame.radius)
        .with_shape(&[n as u64]);
    particles
        .create_dataset("material")
        .with_u32_data(frame.material)
        .with_shape(&[n as u64]);
    particles
        .create_dataset("kind")
        .with_u32_data(frame.kind)
        .with_shape(&[n as u64]);
    fb.add_group(particles.finish());

    let m = frame.contact_pairs.len();
    let mut contacts = fb.create_group("contacts");
    contacts.set_attr("count", AttrValue::U64(m as u64));
    contacts
        .create_dataset("pairs")
        .with_u32_data(frame.contact_pairs.as_flattened())
        .with_shape(&[m as u64, 2]);
    vec3_dataset(&mut contacts, "force", frame.contact_force);
    vec3_dataset(&mut contacts, "point", frame.contact_point);
    fb.add_group(contacts.finish());

    fb
}

/// Add an `len × 3` f64 dataset named `name` to `group`.
fn vec3_dataset(group: &mut GroupBuilder, name: &str, rows: &[[f64; 3]]) {
    group
        .create_dataset(name)
        .with_f64_data(rows.as_flattened())
        .with_shape(&[rows.len() as u64, 3]);
}
