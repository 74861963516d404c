//! Hertz–Mindlin contact with restitution damping and Coulomb friction: the template law.
//!
//! The law is the sum of four pure parts, each a function of explicit arguments:
//! [`normal_force`] (Hertz spring and dashpot), [`tangential_force`] (Mindlin spring,
//! dashpot and Coulomb cap), [`rolling_torque`] (EPSD or EPSD2 spring) and the pair constants in
//! [`PairConstants`]. [`evaluate`] chains them for one contact. Formulas: docs/PHYSICS.md §2.
//! Beside the law: [`stored_energy`] (the elastic energy a contact holds) and
//! [`hertz_impact`] (the closed-form head-on impact that `jamdem check` prints).
//!
//! Sign conventions: `n` is the unit normal pointing from the partner (sphere `j` or the
//! wall) to sphere `i`; the overlap `δ > 0` in contact; `v_n = v_rel · n` is negative
//! while approaching; forces and torques returned act on sphere `i`.

use super::{ContactOptions, DampingModel, RollingHistory, RollingStiffness, TangentialHistory};
use crate::engine::material::{damping_beta, damping_beta_thornton, effective_modulus, Material};
use crate::engine::Vec3;

/// `2√(5/6)`, the prefactor of the restitution damping.
const DAMP_PREFACTOR: f64 = 1.825_741_858_350_553_8;

/// Constants of one material pair, computed once per pair of materials.
#[derive(Clone, Copy, Debug, Default)]
pub struct PairConstants {
    /// Effective Young's modulus `E*` \[Pa\].
    pub e_star: f64,
    /// Effective shear modulus `G*` \[Pa\].
    pub g_star: f64,
    /// Friction coefficient `μ` [-].
    pub friction: f64,
    /// Damping factor (≥ 0) from the restitution coefficient: `γ_n = damp · √(S_n m*)`;
    /// `−2√(5/6) β` by default, `2 β_T` with [`DampingModel::Thornton`] [-].
    pub damp: f64,
    /// `√(S_t/S_n) = √(4 G*/E*)`, turns the normal damping root into the tangential one [-].
    pub st_over_sn_sqrt: f64,
    /// Rolling friction coefficient `μ_r` [-].
    pub rolling_friction: f64,
    /// Restitution coefficient `e` the damping was made from [-].
    pub restitution: f64,
    /// Largest overlap before the run stops, as a fraction of the smaller radius [-]
    /// (`limits.max_overlap_ratio`, or `limits.max_overlap_ratio_membrane` for contacts
    /// of a membrane's material); set by the simulation, 0.05 here.
    pub overlap_ratio: f64,
}

impl PairConstants {
    /// Pair constants from the effective moduli and the pair's `μ`, `e`, `μ_r`.
    pub fn new(e_star: f64, g_star: f64, friction: f64, restitution: f64, mu_r: f64) -> Self {
        PairConstants {
            e_star,
            g_star,
            friction,
            damp: -DAMP_PREFACTOR * damping_beta(restitution),
            st_over_sn_sqrt: (4.0 * g_star / e_star).sqrt(),
            rolling_friction: mu_r,
            restitution,
            overlap_ratio: 0.05,
        }
    }

    /// Pair table entry for materials `a`, `b`, with optional overrides of `μ, e, μ_r`;
    /// otherwise each is the mean of the two materials' values ([`mixed_coefficients`]).
    pub fn mixed(a: &Material, b: &Material, over: Option<(f64, f64, f64)>) -> PairConstants {
        let e = effective_modulus(a.normal_compliance(), b.normal_compliance());
        let g = effective_modulus(a.shear_compliance(), b.shear_compliance());
        let (mu, rest, mur) = over.unwrap_or(mixed_coefficients(a, b));
        PairConstants::new(e, g, mu, rest, mur)
    }

    /// Entry for a sphere of material `m` against a wall: a rigid wall (`wall = None`)
    /// adds no compliance and takes the sphere's `μ, e, μ_r`; a wall of a material mixes
    /// them with its own ([`mixed_coefficients`]). The wall's own `friction` and
    /// `restitution`, when given, replace the mixed `μ` and `e`.
    pub fn against_wall(
        m: &Material,
        wall: Option<&Material>,
        friction: Option<f64>,
        restitution: Option<f64>,
    ) -> PairConstants {
        let (ce, cg, (mu, e, mur)) = match wall {
            None => (0.0, 0.0, (m.friction, m.restitution, m.rolling_friction)),
            Some(wm) => (
                wm.normal_compliance(),
                wm.shear_compliance(),
                mixed_coefficients(m, wm),
            ),
        };
        PairConstants::new(
            effective_modulus(m.normal_compliance(), ce),
            effective_modulus(m.shear_compliance(), cg),
            friction.unwrap_or(mu),
            restitution.unwrap_or(e),
            mur,
        )
    }

    /// The same constants with the damping factor of `model` ([`DampingModel`]).
    pub fn with_damping(mut self, model: DampingModel) -> Self {
        self.damp = match model {
            DampingModel::Log => -DAMP_PREFACTOR * damping_beta(self.restitution),
            DampingModel::Thornton => 2.0 * damping_beta_thornton(self.restitution),
        };
        self
    }
}

/// The mixing rule of a contact between materials `a` and `b`: friction, restitution and
/// rolling friction `(μ, e, μ_r)`, each the mean `½ (a + b)` of the two values [-].
pub fn mixed_coefficients(a: &Material, b: &Material) -> (f64, f64, f64) {
    (
        0.5 * (a.friction + b.friction),
        0.5 * (a.restitution + b.restitution),
        0.5 * (a.rolling_friction + b.rolling_friction),
    )
}

/// Friction, restitution and rolling friction `(μ, e, μ_r)` given for the material pair `(a, b)`.
pub type PairOverride = ((usize, usize), (f64, f64, f64));

/// The pair table of `materials`, row `a`, column `b` ([`PairConstants::mixed`]), with the
/// `μ, e, μ_r` of the pairs listed in `overrides` (either order) replacing the mixed ones.
pub fn pair_table(materials: &[Material], overrides: &[PairOverride]) -> Vec<PairConstants> {
    let n_mat = materials.len();
    let mut pair_consts = Vec::with_capacity(n_mat * n_mat);
    for a in 0..n_mat {
        for b in 0..n_mat {
            let over = overrides
                .iter()
                .find(|((x, y), _)| (*x == a && *y == b) || (*x == b && *y == a))
                .map(|(_, v)| *v);
            pair_consts.push(PairConstants::mixed(&materials[a], &materials[b], over));
        }
    }
    pair_consts
}

/// Geometry and relative motion of one contact, the input of every part of the law.
#[derive(Clone, Copy, Debug)]
pub struct Kinematics {
    /// Unit normal from the partner to sphere `i`.
    pub n: Vec3,
    /// Overlap `δ` \[m\] (> 0 in contact).
    pub overlap: f64,
    /// Effective radius `R*` \[m\].
    pub r_star: f64,
    /// Effective mass `m*` \[kg\].
    pub m_star: f64,
    /// Normal relative velocity `v_rel · n` [m/s] (negative when approaching).
    pub vn: f64,
    /// Tangential relative velocity at the contact point [m/s].
    pub vt: Vec3,
    /// Relative angular velocity `ω_i − ω_j` [rad/s] (used by rolling resistance).
    pub w_rel: Vec3,
}

/// Result of the normal part.
#[derive(Clone, Copy, Debug)]
pub struct Normal {
    /// Total normal force magnitude along `n` on sphere `i` \[N\] (may be negative in tension).
    pub force: f64,
    /// Normal stiffness `k_n = (4/3) E* a` [N/m].
    pub kn: f64,
    /// `√(S_n m*)` [kg/s], reused by the tangential damping.
    pub damp_root: f64,
    /// Contact radius `a = √(R* δ)` \[m\].
    pub a: f64,
}

/// Contact radius `a = √(R* δ)` and damping root `√(S_n m*)`, `S_n = 2E*a`: the two
/// square roots of the normal part, split out so a hot loop can compute them for several
/// contacts before it needs them.
#[inline(always)]
pub fn contact_size(c: &PairConstants, r_star: f64, m_star: f64, overlap: f64) -> (f64, f64) {
    let a = (r_star * overlap).sqrt();
    (a, (2.0 * c.e_star * a * m_star).sqrt())
}

/// Hertz spring plus restitution dashpot: `F_n = k_n δ − γ_n v_n`, `γ_n = −2√(5/6) β √(S_n m*)`,
/// with `(a, damp_root)` from [`contact_size`].
///
/// With `tension = false` the total is clipped at zero (no attraction).
#[inline(always)]
pub fn normal_force(c: &PairConstants, k: &Kinematics, size: (f64, f64), tension: bool) -> Normal {
    let (a, damp_root) = size;
    let kn = (4.0 / 3.0) * c.e_star * a;
    let mut f = kn * k.overlap - c.damp * damp_root * k.vn;
    if !tension && f < 0.0 {
        f = 0.0;
    }
    Normal {
        force: f,
        kn,
        damp_root,
        a,
    }
}

/// Rotate a stored tangential vector into the current tangent plane (normal `n`),
/// keeping its magnitude.
#[inline(always)]
pub fn rotate_into_plane(h: Vec3, n: &Vec3) -> Vec3 {
    let h2 = h.norm_squared();
    if h2 == 0.0 {
        return h;
    }
    let p = h - n * h.dot(n);
    let p2 = p.norm_squared();
    if p2 == 0.0 {
        return Vec3::zeros();
    }
    p * (h2 / p2).sqrt()
}

/// Mindlin spring (`k_t = S_t = 8 G* a`), dashpot `−γ_t v_t` and Coulomb cap.
///
/// `history` holds the elastic tangential force (incremental form) or the tangential
/// displacement (displacement form) and receives the new value; `rotated` is the old
/// value already turned into the current tangent plane ([`rotate_into_plane`]). The cap acts on the elastic
/// part: when `k_t|ξ| > μ|F_n|` the spring is rescaled onto the cap and no damping acts
/// (sliding). Returns the tangential force on `i` and whether the contact slides.
#[inline(always)]
pub fn tangential_force(
    c: &PairConstants,
    k: &Kinematics,
    nrm: &Normal,
    dt: f64,
    opts: &ContactOptions,
    rotated: Vec3,
    history: &mut Vec3,
) -> (Vec3, bool, f64, f64) {
    let kt = 8.0 * c.g_star * nrm.a;
    let elastic = match opts.tangential_history {
        TangentialHistory::Incremental => {
            let f = rotated - k.vt * (kt * dt);
            *history = f;
            f
        }
        TangentialHistory::Displacement => {
            let xi = rotated + k.vt * dt;
            *history = xi;
            -xi * kt
        }
    };
    let cap = c.friction * nrm.force.abs();
    let e2 = elastic.norm_squared();
    if e2 > cap * cap {
        // Sliding: put the spring on the Coulomb cap, no viscous part.
        let scale = cap / e2.sqrt();
        *history *= scale;
        // Energy lost to friction: the cap force over the slip (|trial| − cap) / k_t.
        let slip_work = cap * (e2.sqrt() - cap) / kt;
        (elastic * scale, true, 0.0, slip_work)
    } else if opts.tangential_damping {
        let gamma_t = c.damp * nrm.damp_root * c.st_over_sn_sqrt;
        let vt2 = k.vt.norm_squared();
        (elastic - k.vt * gamma_t, false, gamma_t * vt2 * dt, 0.0)
    } else {
        (elastic, false, 0.0, 0.0)
    }
}

/// The rolling spring's stiffness [N·m/rad] for the option `model`: `2.25 k_n μ_r² R*²`
/// ([`RollingStiffness::Epsd`]) or `k_t R*²` ([`RollingStiffness::Epsd2`]), from the
/// contact's normal and tangential springs `kn`, `kt` [N/m].
#[inline(always)]
pub fn rolling_stiffness(model: RollingStiffness, mu_r: f64, kn: f64, kt: f64, r_star: f64) -> f64 {
    match model {
        RollingStiffness::Epsd => 2.25 * kn * (mu_r * mu_r) * r_star * r_star,
        RollingStiffness::Epsd2 => kt * r_star * r_star,
    }
}

/// Rolling resistance: a spring ([`rolling_stiffness`]) on the relative rolling rotation
/// (the relative spin less its twist about `n`), capped at `μ_r R* |F_n|` with the total
/// normal force. `history` holds the elastic rolling torque, turned into the current
/// tangent plane first or kept as it is ([`RollingHistory`]). Returns the torque on sphere
/// `i` (sphere `j` receives its negative) and the energy the cap dissipated this step \[J\]
/// (the cap torque over the plastic rolling angle `(|M_trial| − cap) / k_r`, as the
/// Coulomb slip of the tangential spring).
#[inline(always)]
pub fn rolling_torque(
    c: &PairConstants,
    k: &Kinematics,
    nrm: &Normal,
    dt: f64,
    opts: &ContactOptions,
    history: &mut Vec3,
) -> (Vec3, f64) {
    let w_roll = k.w_rel - k.n * k.w_rel.dot(&k.n);
    let kt = 8.0 * c.g_star * nrm.a;
    let kr = rolling_stiffness(
        opts.rolling_stiffness,
        c.rolling_friction,
        nrm.kn,
        kt,
        k.r_star,
    );
    let old = match opts.rolling_history {
        RollingHistory::Rotated => rotate_into_plane(*history, &k.n),
        RollingHistory::Unrotated => *history,
    };
    let mut m = old - w_roll * (kr * dt);
    let cap = c.rolling_friction * k.r_star * nrm.force.abs();
    let m2 = m.norm_squared();
    let mut work = 0.0;
    if m2 > cap * cap {
        if kr > 0.0 {
            work = cap * (m2.sqrt() - cap) / kr;
        }
        m *= cap / m2.sqrt();
    }
    *history = m;
    (m, work)
}

/// The elastic energy stored in one contact \[J\], term by term (a caller sums them in
/// this order).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StoredEnergy {
    /// Hertz spring `(2/5) k_n δ²`, `k_n = (4/3) E* a` \[J\].
    pub normal: f64,
    /// Tangential spring: `|F_t|² / (2 k_t)` of the stored force (incremental history) or
    /// `½ k_t |ξ|²` of the stored displacement, `k_t = 8 G* a`; 0 where `k_t ≤ 0` \[J\].
    pub tangential: f64,
    /// Rolling spring `|M_r|² / (2 k_r)` ([`rolling_stiffness`] of the scene's option) with
    /// rolling resistance on and a rolling history; else 0 \[J\].
    pub rolling: f64,
}

/// The elastic energy stored in a contact of overlap `δ = overlap` \[m\] and effective
/// radius `r_star` \[m\], with its tangential history `hist_t` and rolling history
/// `hist_r` (`None` when none is kept), contact radius `a = √(R* δ)`.
pub fn stored_energy(
    c: &PairConstants,
    r_star: f64,
    overlap: f64,
    opts: &ContactOptions,
    hist_t: Vec3,
    hist_r: Option<&Vec3>,
) -> StoredEnergy {
    let a = (r_star * overlap).sqrt();
    let normal = 0.4 * (4.0 / 3.0) * c.e_star * a * overlap * overlap;
    let kt = 8.0 * c.g_star * a;
    let tangential = if kt <= 0.0 {
        0.0
    } else {
        match opts.tangential_history {
            TangentialHistory::Incremental => hist_t.norm_squared() / (2.0 * kt),
            TangentialHistory::Displacement => 0.5 * kt * hist_t.norm_squared(),
        }
    };
    let kr = rolling_stiffness(
        opts.rolling_stiffness,
        c.rolling_friction,
        (4.0 / 3.0) * c.e_star * a,
        kt,
        r_star,
    );
    let rolling = match hist_r {
        Some(h) if opts.rolling && kr > 0.0 => h.norm_squared() / (2.0 * kr),
        _ => 0.0,
    };
    StoredEnergy {
        normal,
        tangential,
        rolling,
    }
}

/// The change that one step's change of the spring stiffnesses makes in a contact's
/// stored energy at fixed history \[J\]: the incremental law keeps the elastic tangential
/// force `F_t` while `k_t = 8 G* a` follows the overlap, so the stored `|F_t|² / 2k_t`
/// changes with no force doing work, by `½ |F_t|² (1/k_t − 1/k_t⁻)` (the displacement form
/// `½ |ξ|² (k_t − k_t⁻)`), and the rolling spring's `|M_r|² / 2k_r` likewise. `overlap` is
/// this step's, `overlap_before` the step before's (at most 0: not touching, no spring);
/// `hist_t` and `hist_r` are the histories as the step before left them (`hist_r`: `None`
/// without a rolling history). The energy ledger counts it as work put in
/// (`Ledger::stiffness`), so that the stored energy's change balances.
#[inline(always)]
pub fn stiffness_work(
    c: &PairConstants,
    r_star: f64,
    overlap: f64,
    overlap_before: f64,
    opts: &ContactOptions,
    hist_t: &Vec3,
    hist_r: Option<&Vec3>,
) -> f64 {
    let before = if overlap_before > 0.0 {
        overlap_before
    } else {
        0.0
    };
    let a = (r_star * overlap).sqrt();
    let a0 = (r_star * before).sqrt();
    let kt = 8.0 * c.g_star * a;
    let kt0 = 8.0 * c.g_star * a0;
    let h2 = hist_t.norm_squared();
    let tangential = match opts.tangential_history {
        TangentialHistory::Incremental => {
            if kt0 > 0.0 {
                0.5 * h2 * (1.0 / kt - 1.0 / kt0)
            } else {
                0.0
            }
        }
        TangentialHistory::Displacement => 0.5 * h2 * (kt - kt0),
    };
    let rolling = match hist_r {
        Some(h) if opts.rolling => {
            let kn = (4.0 / 3.0) * c.e_star * a;
            let kn0 = (4.0 / 3.0) * c.e_star * a0;
            let mu_r = c.rolling_friction;
            let kr = rolling_stiffness(opts.rolling_stiffness, mu_r, kn, kt, r_star);
            let kr0 = rolling_stiffness(opts.rolling_stiffness, mu_r, kn0, kt0, r_star);
            if kr > 0.0 && kr0 > 0.0 {
                0.5 * h.norm_squared() * (1.0 / kr - 1.0 / kr0)
            } else {
                0.0
            }
        }
        _ => 0.0,
    };
    tangential + rolling
}

/// What one contact does to sphere `i` this step.
#[derive(Clone, Copy, Debug)]
pub struct ContactResult {
    /// Total contact force on `i` \[N\] (normal plus tangential).
    pub force: Vec3,
    /// Tangential part of `force` \[N\]; its torque on a sphere is `(lever × (−n)) × F_t`
    /// for `i` and the same with `j`'s lever for `j` (both spin the same way).
    pub tangential: Vec3,
    /// Rolling-resistance torque on `i` [N·m] (zero when off; `j` receives its negative).
    pub torque_roll: Vec3,
    /// The tangential force sits on the Coulomb cap.
    pub sliding: bool,
    /// Energy dissipated this step \[J\]: by the dashpots (normal and tangential), and by
    /// friction (the Coulomb force over the slip, plus the rolling cap's loss).
    pub dissipated: [f64; 2],
}

/// Evaluate the whole law for one contact in touch (`k.overlap > 0`).
///
/// `hist_t` is the tangential history, `hist_r` the rolling one (untouched when the
/// `ROLLING` parameter is false; the scene picks the variant once, outside the loop).
#[inline(always)]
pub fn evaluate<const ROLLING: bool>(
    c: &PairConstants,
    k: &Kinematics,
    dt: f64,
    opts: &ContactOptions,
    hist_t: &mut Vec3,
    hist_r: &mut Vec3,
) -> ContactResult {
    let size = contact_size(c, k.r_star, k.m_star, k.overlap);
    let nrm = normal_force(c, k, size, opts.tension);
    let rotated = rotate_into_plane(*hist_t, &k.n);
    let (ft, sliding, damp_t, fric) = tangential_force(c, k, &nrm, dt, opts, rotated, hist_t);
    // The normal force's non-elastic part (the dashpot, and what a tension clip removed)
    // against the normal relative speed.
    let damp_n = (nrm.kn * k.overlap - nrm.force) * k.vn * dt;
    let (torque_roll, roll_work) = if ROLLING {
        rolling_torque(c, k, &nrm, dt, opts, hist_r)
    } else {
        (Vec3::zeros(), 0.0)
    };
    ContactResult {
        force: k.n * nrm.force + ft,
        tangential: ft,
        torque_roll,
        sliding,
        dissipated: [damp_n + damp_t, fric + roll_work],
    }
}

/// Closed form of the elastic (Hertz) head-on impact of two spheres with effective
/// modulus `e_star` \[Pa\], effective radius `r_star` \[m\] and effective mass `m_star`
/// \[kg\] at relative speed `v` \[m/s\]: the largest overlap `δ_max` \[m\], the peak force
/// `F_max` \[N\] and the contact duration `t_c` \[s\], from
/// `δ_max = (15 m* v²/(16 E* √R*))^{2/5}`, `F_max = (4/3)E*√R* δ_max^{3/2}`, `t_c = 2.94328 δ_max / v`.
///
/// ```
/// // two POM spheres of 3 mm at 1 m/s (docs/PHYSICS.md §3)
/// let e_star = 2.9e9 / (2.0 * (1.0 - 0.35f64 * 0.35));
/// let m = 1410.0 * 4.0 / 3.0 * std::f64::consts::PI * 1.5e-3f64.powi(3);
/// let (d, f, t) = jamdem::engine::contact::hertz_mindlin::hertz_impact(e_star, 0.75e-3, 0.5 * m, 1.0);
/// assert!((d - 8.4323e-6).abs() < 1e-9 && (f - 1.4775).abs() < 1e-3 && (t - 24.82e-6).abs() < 1e-8);
/// ```
pub fn hertz_impact(e_star: f64, r_star: f64, m_star: f64, v: f64) -> (f64, f64, f64) {
    let d = (15.0 * m_star * v * v / (16.0 * e_star * r_star.sqrt())).powf(0.4);
    let f = 4.0 / 3.0 * e_star * r_star.sqrt() * d.powf(1.5);
    (d, f, 2.94328 * d / v)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pom_pair() -> PairConstants {
        let c = (1.0 - 0.35f64 * 0.35) / 2.9e9;
        let g = 2.0 * (2.0 - 0.35) * 1.35 / 2.9e9;
        PairConstants::new(1.0 / (2.0 * c), 1.0 / (2.0 * g), 0.3, 1.0, 0.0)
    }

    fn kin(overlap: f64, vn: f64, vt: Vec3) -> Kinematics {
        Kinematics {
            n: Vec3::new(1.0, 0.0, 0.0),
            overlap,
            r_star: 0.75e-3,
            m_star: 1e-5,
            vn,
            vt,
            w_rel: Vec3::zeros(),
        }
    }

    /// A contact unloaded along its normal with no tangential or rolling motion: no force
    /// works on the tangential and rolling springs, yet their stored `|F_t|²/2k_t` and
    /// `|M_r|²/2k_r` rise as the springs soften. The stiffness work summed over the steps is
    /// that rise (both history forms, both rolling stiffnesses), and it is positive.
    #[test]
    fn stiffness_work_is_the_stored_energy_change_that_no_force_makes() {
        let mut c = pom_pair();
        c.rolling_friction = 0.1;
        let r_star = 0.75e-3;
        let steps = 1000;
        let overlap = |k: usize| 6e-6 - 4e-6 * k as f64 / steps as f64;
        for form in [
            TangentialHistory::Incremental,
            TangentialHistory::Displacement,
        ] {
            for model in [RollingStiffness::Epsd, RollingStiffness::Epsd2] {
                let opts = ContactOptions {
                    tangential_history: form,
                    rolling: true,
                    rolling_stiffness: model,
                    ..Default::default()
                };
                // Below both caps at the smallest overlap (μ F_n ≈ 0.05 N there).
                let mut ht = match form {
                    TangentialHistory::Incremental => Vec3::new(0.0, 0.01, 0.005),
                    TangentialHistory::Displacement => Vec3::new(0.0, 2e-7, 1e-7),
                };
                let mut hr = Vec3::new(0.0, 1e-7, 0.0);
                let (t0, r0) = (ht, hr);
                let e = |h: Vec3, m: Vec3, d: f64| {
                    let s = stored_energy(&c, r_star, d, &opts, h, Some(&m));
                    s.tangential + s.rolling
                };
                let before = e(ht, hr, overlap(0));
                let mut work = 0.0;
                for k in 1..=steps {
                    work += stiffness_work(
                        &c,
                        r_star,
                        overlap(k),
                        overlap(k - 1),
                        &opts,
                        &ht,
                        Some(&hr),
                    );
                    let mut kk = kin(overlap(k), 0.0, Vec3::zeros());
                    kk.r_star = r_star;
                    let res = evaluate::<true>(&c, &kk, 1e-6, &opts, &mut ht, &mut hr);
                    assert!(!res.sliding, "{form:?}, {model:?}: slides at step {k}");
                    assert_eq!(res.dissipated, [0.0, 0.0]);
                }
                assert_eq!((ht, hr), (t0, r0), "no motion, no change of history");
                let change = e(ht, hr, overlap(steps)) - before;
                // The force-form springs soften and hold more; a displacement spring less.
                if form == TangentialHistory::Incremental {
                    assert!(change > 0.0, "unloading raises the stored {change:e} J");
                }
                assert!(
                    change != 0.0 && (work - change).abs() < 1e-9 * change.abs(),
                    "{form:?}, {model:?}: stiffness work {work:e} J, stored change {change:e} J"
                );
            }
        }
    }

    #[test]
    fn elastic_normal_force_is_hertz() {
        let c = pom_pair();
        let d = 5e-6;
        let k = kin(d, -0.3, Vec3::zeros());
        let n = normal_force(&c, &k, contact_size(&c, k.r_star, k.m_star, d), true);
        let hertz = 4.0 / 3.0 * c.e_star * (0.75e-3f64).sqrt() * d.powf(1.5);
        assert!((n.force - hertz).abs() < 1e-12 * hertz);
    }

    #[test]
    fn clipped_normal_force_is_never_tensile() {
        let mut c = pom_pair();
        c.damp = 2.0;
        let k = kin(1e-9, 5.0, Vec3::zeros());
        let size = contact_size(&c, k.r_star, k.m_star, k.overlap);
        let n = normal_force(&c, &k, size, false);
        assert_eq!(n.force, 0.0);
        let t = normal_force(&c, &k, size, true);
        assert!(t.force < 0.0);
    }

    #[test]
    fn tangential_force_is_capped_at_coulomb() {
        let c = pom_pair();
        let k = kin(5e-6, 0.0, Vec3::new(0.0, 1.0, 0.0));
        for form in [
            TangentialHistory::Incremental,
            TangentialHistory::Displacement,
        ] {
            let opts = ContactOptions {
                tangential_history: form,
                ..Default::default()
            };
            let mut h = Vec3::zeros();
            let nrm = normal_force(
                &c,
                &k,
                contact_size(&c, k.r_star, k.m_star, k.overlap),
                true,
            );
            let mut last = (Vec3::zeros(), false, 0.0, 0.0);
            for _ in 0..1000 {
                let rot = rotate_into_plane(h, &k.n);
                last = tangential_force(&c, &k, &nrm, 1e-6, &opts, rot, &mut h);
            }
            assert!(last.1, "must slide after 1 mm of tangential travel");
            let ratio = last.0.norm() / (c.friction * nrm.force);
            assert!((ratio - 1.0).abs() < 1e-12, "{ratio}");
            // the force opposes the sliding direction
            assert!(last.0.y < 0.0);
        }
    }

    #[test]
    fn rotation_into_plane_keeps_magnitude() {
        let h = Vec3::new(0.3, 1.0, 0.0);
        let n = Vec3::new(1.0, 0.0, 0.0);
        let r = rotate_into_plane(h, &n);
        assert!(r.dot(&n).abs() < 1e-15);
        assert!((r.norm() - h.norm()).abs() < 1e-15);
    }
}
