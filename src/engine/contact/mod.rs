//! Contact laws between spheres, and between spheres and walls.
//!
//! Only one law exists today, [`hertz_mindlin`], composed of small pure parts (normal,
//! tangential, damping, rolling) and selected by [`ContactOptions`]. A new law copies the
//! structure of `hertz_mindlin.rs`, which is the commented template.

pub mod hertz_mindlin;
pub mod lanes;

use serde::{Deserialize, Serialize};

/// How the tangential spring remembers the past of a contact.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TangentialHistory {
    /// Accumulate force increments `F_t ← R(F_t) − k_t v_t Δt` with the current stiffness
    /// (YADE `Law2_ScGeom_MindlinPhys_Mindlin`, LAMMPS `mindlin/force`). Default: it stays
    /// energy-consistent when the normal load changes under a held tangential load, where
    /// the displacement form creates or destroys elastic energy as `k_t` changes.
    #[default]
    Incremental,
    /// Accumulate the tangential displacement `ξ ← R(ξ) + v_t Δt` and use
    /// `F_t = −k_t ξ` with the current stiffness (LIGGGHTS `tangential history`).
    Displacement,
}

/// How the restitution coefficient `e` sets the viscous damping of a contact.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DampingModel {
    /// `γ = −2√(5/6) β √(S m*)`, `β = ln e / √(ln²e + π²)` (Tsuji; LIGGGHTS, LAMMPS).
    /// Default: with tension allowed the realised restitution equals `e` exactly.
    #[default]
    Log,
    /// `γ = 2 β_T √(S m*)` with Thornton et al. (2013) eq. B6's fit for `β_T(e)`, made for
    /// a force clipped at zero (YADE 2023 `Ip2_FrictMat_FrictMat_MindlinPhys` with `en`).
    Thornton,
}

/// Geometry of a sphere–wall contact: its effective radius and the torque lever.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum WallGeometry {
    /// `R* = r` (a flat wall has infinite radius) and the lever reaches the wall surface,
    /// `r − δ`. Default: the exact Hertz geometry of a sphere on a rigid flat wall.
    #[default]
    Flat,
    /// `R* = r`, lever `r − δ/2` as for a sphere pair, and the rolling rate at the wall
    /// `ω (r − δ/2)/(r − δ)` (LIGGGHTS: its wall contacts scale the spin by the contact
    /// radius over the centre's distance to the wall).
    Liggghts,
    /// `R* = r/2` (the wall counts as a sphere of the same radius) and lever `r − δ` (YADE
    /// `Ig2_Wall_Sphere_ScGeom`).
    Yade,
}

/// The stiffness of the rolling-resistance spring (docs/PHYSICS.md §2, "Rolling resistance").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RollingStiffness {
    /// `k_r = 2.25 k_n μ_r² R*²` (Ai et al. 2011; LIGGGHTS `rolling_friction epsd`, here
    /// without its viscous part). Default: the spring the shipped VPP results were made with.
    #[default]
    Epsd,
    /// `k_r = k_t R*²` with the current Mindlin `k_t = 8 G* a` (Iwashita & Oda 1998;
    /// LIGGGHTS `rolling_friction epsd2`).
    Epsd2,
}

/// How the rolling-resistance torque is carried from one step to the next.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RollingHistory {
    /// The stored torque is turned into the current tangent plane keeping its length, as
    /// the tangential history is. Default: the torque stays a pure rolling torque.
    #[default]
    Rotated,
    /// The stored torque is kept as it is, in the global frame (LIGGGHTS `epsd`, `epsd2`):
    /// as the contact normal turns, the part of it along the new normal acts as a twist.
    Unrotated,
}

/// The options of the Hertz–Mindlin law that differ between peer codes (docs/PHYSICS.md §2).
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContactOptions {
    /// Tangential history form; default `incremental` (see [`TangentialHistory`]).
    pub tangential_history: TangentialHistory,
    /// Allow a tensile (attractive) total normal force at the end of a damped contact.
    /// Default `true`: with it the realised restitution equals the input `e` (LIGGGHTS
    /// and LAMMPS); `false` clips `F_n ≥ 0` as YADE does.
    pub tension: bool,
    /// Viscous tangential damping `−γ_t v_t` below the Coulomb limit. Default `true`
    /// (LIGGGHTS, LAMMPS); it damps tangential oscillations of resting contacts.
    pub tangential_damping: bool,
    /// Rolling resistance (an elastic–plastic spring on the relative rolling rotation with
    /// the cap `μ_r R* |F_n|`). Default `false`: spheres of the paper are smooth; switch on
    /// to mimic shape effects.
    pub rolling: bool,
    /// The rolling spring's stiffness; default `epsd` (see [`RollingStiffness`]).
    pub rolling_stiffness: RollingStiffness,
    /// How the rolling torque is carried over; default `rotated` (see [`RollingHistory`]).
    pub rolling_history: RollingHistory,
    /// Damping from restitution; default `log` (see [`DampingModel`]).
    pub damping: DampingModel,
    /// Sphere–wall contact geometry; default `flat` (see [`WallGeometry`]).
    pub wall_geometry: WallGeometry,
}

impl Default for ContactOptions {
    fn default() -> Self {
        ContactOptions {
            tangential_history: TangentialHistory::Incremental,
            tension: true,
            tangential_damping: true,
            rolling: false,
            rolling_stiffness: RollingStiffness::Epsd,
            rolling_history: RollingHistory::Rotated,
            damping: DampingModel::Log,
            wall_geometry: WallGeometry::Flat,
        }
    }
}
