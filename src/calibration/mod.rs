//! The continuum calibration pipeline (planned, its own issue): the JC-p model of the
//! paper, fits of it to the homogenised stress–strain curves of run folders, sweeps, and
//! the LS-DYNA card. It will read run folders (`stress_strain.csv` and its JSON
//! description through [`crate::output`]), never the engine's internals.

pub mod sweep;
