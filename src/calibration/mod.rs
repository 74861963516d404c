//! The continuum calibration pipeline (docs/PHYSICS.md §6): the paper's JC-p model
//! ([`jcp`]), its fit to the stress–strain curves of run folders and CSV files ([`fit`],
//! `jamdem fit`), the JC-p curve beside a run ([`overlay`]), sweeps of runs ([`sweep`],
//! `jamdem sweep`), the search for the grain parameters that come closest to a JC-p
//! target ([`calibrate`], `jamdem calibrate`), where the continuum description fails
//! ([`limit`], `jamdem limit`) and the model at one vacuum as an LS-DYNA MAT_124 card ([`lsdyna`],
//! `jamdem lsdyna`). It reads run folders through [`crate::output::table`], never the
//! engine's internals; only [`sweep`] (and [`calibrate`] through it) drives runs (through `crate::run` and
//! `crate::scene`).

pub mod calibrate;
pub mod fit;
pub mod jcp;
pub mod limit;
pub mod lsdyna;
pub mod overlay;
pub mod sweep;
