//! jamdem: a discrete-element simulator of granular jamming.
//!
//! The crate is built in layers (ARCHITECTURE.md states the rules, `scripts/layers.sh`
//! checks them):
//! - [`engine`]: the physics (particles, contact law, neighbour search, walls, sleeve,
//!   the simulation and its one step order); it imports nothing outside itself;
//! - [`output`] and [`experiments`]: writers and the measurements of a specimen, which
//!   read the engine;
//! - [`scene`]: the TOML scene format, its validation and the build of a simulation;
//! - [`run`]: the run driver (stages, outputs, checkpoints, summary);
//! - [`peers`]: LIGGGHTS and YADE decks and the cross-checks; [`calibration`]: the
//!   continuum calibration pipeline; [`check`]: what `jamdem check` prints.
//!
//! `src/main.rs` is only the CLI.
#![warn(missing_docs)]

pub mod calibration;
pub mod check;
pub mod engine;
pub mod experiments;
pub mod output;
pub mod peers;
pub mod run;
pub mod scene;

pub use engine::Vec3;
