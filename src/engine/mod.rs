//! The physics: particles, materials, neighbour search, walls, the contact law and its
//! lane kernel, the thread team, the sleeve, the rigid bodies and the simulation with its one step order.
//!
//! Nothing here reads a scene file, writes an output or knows an experiment: the engine
//! takes its own parameter types and is driven by the run driver (`src/run/`) through
//! [`simulation::Simulation`]. It imports nothing from outside `engine/` (checked by
//! `scripts/layers.sh` in CI).

pub mod bodies;
pub mod contact;
pub mod material;
pub mod membrane;
pub mod neighbor;
pub mod particles;
pub mod ramp;
pub mod rng;
pub mod simulation;
pub mod sleeve;
pub mod team;
pub mod timestep;
pub mod walls;

/// 3-vector of `f64` used for every position, velocity and force (nalgebra).
pub type Vec3 = nalgebra::Vector3<f64>;
