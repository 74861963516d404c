//! Writers for run outputs: the series, probes, HDF5 snapshots, VTK series.
//!
//! Every writer takes a [`Frame`]: a borrowed, read-only view of the state at one
//! output step, so writers never reach into the simulation's internals.

pub mod hdf5;
pub mod plot;
pub mod probes;
pub mod series;
pub mod table;
pub mod vtk;

use crate::engine::simulation::Simulation;
use crate::Vec3;
use std::fs::{self, File};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// The stage an output writes in.
#[derive(Clone, Copy, Debug)]
pub struct Stage<'a> {
    /// Its name (the `stage` column of the CSV files).
    pub name: &'a str,
    /// Whether it loads the specimen (its role `load`, declared or by default a name
    /// starting with `load`).
    pub loading: bool,
}

/// A run output: written every [`every`](Output::every) steps by the run loop, which
/// sizes its step batches so that no output step is skipped.
pub trait Output {
    /// Steps between two writes (0: never).
    fn every(&self) -> u64;
    /// Write the state of `sim` now, in `stage` (the run calls it when it is due). The
    /// error's message says what could not be written where.
    fn write(&mut self, sim: &Simulation, stage: Stage) -> io::Result<()>;
    /// `stage` ended (not by a halt) with `sim` in its last state. Nothing by default.
    fn stage_ends(&mut self, _sim: &Simulation, _stage: Stage) -> io::Result<()> {
        Ok(())
    }
    /// The run stops (finished or halted). Nothing by default.
    fn finish(&mut self) -> io::Result<()> {
        Ok(())
    }
}

/// `e` with `what` (the file and the action) before its message.
pub(crate) fn failed(what: String) -> impl FnOnce(io::Error) -> io::Error {
    move |e| io::Error::new(e.kind(), format!("{what}: {e}"))
}

/// A read-only view of the simulation at one output step (SI units throughout).
pub struct Frame<'a> {
    /// Step number since the start of the run.
    pub step: u64,
    /// Simulated time \[s\].
    pub time: f64,
    /// Particle ids (stable over the run).
    pub ids: &'a [u32],
    /// Positions \[m\].
    pub pos: &'a [[f64; 3]],
    /// Velocities \[m/s\].
    pub vel: &'a [[f64; 3]],
    /// Angular velocities [rad/s].
    pub omega: &'a [[f64; 3]],
    /// Radii \[m\].
    pub radius: &'a [f64],
    /// Material index of each particle.
    pub material: &'a [u32],
    /// Kind of each particle: 0 grain, 1 membrane node.
    pub kind: &'a [u32],
    /// Particle-particle contacts in touch: (id i, id j) pairs.
    pub contact_pairs: &'a [[u32; 2]],
    /// Force on particle i from particle j for each contact \[N\].
    pub contact_force: &'a [[f64; 3]],
    /// Contact point for each contact \[m\].
    pub contact_point: &'a [[f64; 3]],
}

/// Call `f` with a [`Frame`] of `sim` as it is now (the particle arrays copied into
/// plain arrays, the touching contacts listed).
pub fn with_frame<R>(sim: &Simulation, f: impl FnOnce(&Frame) -> R) -> R {
    let p = &sim.particles;
    let arr = |v: &[Vec3]| v.iter().map(|x| [x.x, x.y, x.z]).collect::<Vec<_>>();
    let ids: Vec<u32> = p.id.iter().map(|i| i.0).collect();
    let (pos, vel, omega) = (arr(&p.pos), arr(&p.vel), arr(&p.omega));
    let material: Vec<u32> = p.material.iter().map(|m| m.0).collect();
    let kind: Vec<u32> = p
        .kind
        .iter()
        .map(|k| (*k == crate::engine::particles::ParticleKind::MembraneNode) as u32)
        .collect();
    let contacts = sim.contacts();
    let pairs: Vec<[u32; 2]> = contacts
        .iter()
        .map(|c| [ids[c.0 as usize], ids[c.1 as usize]])
        .collect();
    let force: Vec<[f64; 3]> = contacts.iter().map(|c| [c.2.x, c.2.y, c.2.z]).collect();
    let point: Vec<[f64; 3]> = contacts.iter().map(|c| [c.3.x, c.3.y, c.3.z]).collect();
    f(&Frame {
        step: sim.clock.step,
        time: sim.clock.time,
        ids: &ids,
        pos: &pos,
        vel: &vel,
        omega: &omega,
        radius: &p.radius,
        material: &material,
        kind: &kind,
        contact_pairs: &pairs,
        contact_force: &force,
        contact_point: &point,
    })
}

impl Frame<'_> {
    /// Check that every per-particle slice is as long as `ids`; the error names the
    /// slice that is not.
    pub fn check_particles(&self) -> Result<(), String> {
        let n = self.ids.len();
        let particle = [
            ("pos", self.pos.len()),
            ("vel", self.vel.len()),
            ("omega", self.omega.len()),
            ("radius", self.radius.len()),
            ("material", self.material.len()),
            ("kind", self.kind.len()),
        ];
        for (name, len) in particle {
            if len != n {
                return Err(format!(
                    "frame.{name} has {len} entries but frame.ids has {n}"
                ));
            }
        }
        Ok(())
    }

    /// Check that every per-particle slice is as long as `ids` and every per-contact
    /// slice as long as `contact_pairs`; the error names the first slice that is not.
    pub fn check(&self) -> Result<(), String> {
        self.check_particles()?;
        let m = self.contact_pairs.len();
        let contact = [
            ("contact_force", self.contact_force.len()),
            ("contact_point", self.contact_point.len()),
        ];
        for (name, len) in contact {
            if len != m {
                return Err(format!(
                    "frame.{name} has {len} entries but frame.contact_pairs has {m}"
                ));
            }
        }
        Ok(())
    }
}

/// The step of [`write_atomic`] that failed.
#[derive(Debug)]
pub struct AtomicError {
    /// What was being done: "cannot create", "cannot write", "cannot sync" (all on the
    /// temporary file) or "cannot rename onto" (the final name).
    pub doing: &'static str,
    /// The file it was done to.
    pub path: PathBuf,
    /// The error.
    pub error: io::Error,
}

/// Write `bytes` to `path` atomically: into `<path>.tmp` first (synced to disk when
/// `sync`), then renamed onto `path`, so a reader or a crash never sees a partial file.
pub fn write_atomic(path: &Path, bytes: &[u8], sync: bool) -> Result<(), AtomicError> {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".tmp");
    let tmp = path.with_file_name(name);
    let failed = |doing: &'static str, path: &Path| {
        let path = path.to_path_buf();
        move |error| AtomicError { doing, path, error }
    };
    {
        let mut f = File::create(&tmp).map_err(failed("cannot create", &tmp))?;
        f.write_all(bytes).map_err(failed("cannot write", &tmp))?;
        if sync {
            f.sync_all().map_err(failed("cannot sync", &tmp))?;
        }
    }
    fs::rename(&tmp, path).map_err(failed("cannot rename onto", path))
}
