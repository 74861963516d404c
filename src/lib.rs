//! jamdem: a discrete-element simulator of granular jamming.
//!
//! The library holds the physics (particles, contact law, neighbour search, walls,
//! integrator in [`simulation`]), the scene format ([`scene`]), the run driver with its
//! outputs ([`run`], [`output`]) and checkpoints. `src/main.rs` is only the CLI.
#![warn(missing_docs)]

pub mod contact;
pub mod crosscheck;
pub mod export;
pub mod material;
pub mod membrane;
pub mod neighbor;
pub mod output;
pub mod particles;
pub mod probe;
pub mod report;
pub mod rng;
pub mod run;
pub mod sample;
pub mod scene;
pub mod simulation;
pub mod team;
pub mod walls;

/// 3-vector of `f64` used for every position, velocity and force (nalgebra).
pub type Vec3 = nalgebra::Vector3<f64>;
