//! Writers for run outputs: probes, HDF5 snapshots, VTK series.
//!
//! Every writer takes a [`Frame`]: a borrowed, read-only view of the state at one
//! output step, so writers never reach into the simulation's internals.

pub mod hdf5;
pub mod probes;
pub mod table;
pub mod vtk;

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
