//! What a specimen measures and the tests run on it: the measures of a membrane clamped
//! to two platens ([`specimen`]) and the VPP uniaxial test ([`vpp`]), with room for the
//! paper's absorber device. An experiment reads the engine's state; it imports nothing
//! but [`crate::engine`].

pub mod specimen;
pub mod vpp;
