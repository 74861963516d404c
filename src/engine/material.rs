//! Materials and the mixing rules that turn two materials into pair properties.

use serde::{Deserialize, Serialize};

/// An elastic, frictional solid.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Material {
    /// Name used in the scene file.
    pub name: String,
    /// Young's modulus `E` \[Pa\].
    pub young: f64,
    /// Poisson ratio `ν` [-].
    pub poisson: f64,
    /// Density `ρ` [kg/m³].
    pub density: f64,
    /// Coulomb friction coefficient `μ` [-].
    pub friction: f64,
    /// Coefficient of normal restitution `e` in (0, 1] [-].
    pub restitution: f64,
    /// Rolling friction coefficient `μ_r` [-] (used only when rolling resistance is on).
    pub rolling_friction: f64,
}

impl Material {
    /// Shear modulus `G = E / (2(1+ν))` \[Pa\].
    pub fn shear_modulus(&self) -> f64 {
        self.young / (2.0 * (1.0 + self.poisson))
    }

    /// Compliance term `(1−ν²)/E` of `1/E*` [1/Pa].
    pub fn normal_compliance(&self) -> f64 {
        (1.0 - self.poisson * self.poisson) / self.young
    }

    /// Compliance term `2(2−ν)(1+ν)/E` of `1/G*` [1/Pa].
    pub fn shear_compliance(&self) -> f64 {
        2.0 * (2.0 - self.poisson) * (1.0 + self.poisson) / self.young
    }

    /// Rayleigh time step `t_R = π R √(ρ/G) / (0.1631 ν + 0.8766)` for radius `r` \[s\].
    ///
    /// ```
    /// # use jamdem::engine::material::Material;
    /// let pom = Material { name: "pom".into(), young: 2.9e9, poisson: 0.35, density: 1410.0,
    ///     friction: 0.3, restitution: 0.5, rolling_friction: 0.0 };
    /// let t = pom.rayleigh_time(1.5e-3);
    /// assert!((t - 5.7827e-6).abs() < 1e-9); // docs/PHYSICS.md §2: 5.78 µs
    /// ```
    pub fn rayleigh_time(&self, r: f64) -> f64 {
        std::f64::consts::PI * r * (self.density / self.shear_modulus()).sqrt()
            / (0.1631 * self.poisson + 0.8766)
    }
}

/// Effective modulus `E*` from two compliances: `1/E* = c₁ + c₂` \[Pa\].
pub fn effective_modulus(c1: f64, c2: f64) -> f64 {
    1.0 / (c1 + c2)
}

/// `β = ln e / √(ln²e + π²)` (≤ 0), the damping factor of the restitution law.
pub fn damping_beta(restitution: f64) -> f64 {
    if restitution >= 1.0 {
        return 0.0;
    }
    let l = restitution.ln();
    l / (l * l + std::f64::consts::PI * std::f64::consts::PI).sqrt()
}

/// Thornton et al. (2013) eq. B6: the damping ratio `β_T(e)` (≥ 0) that gives restitution
/// `e` to a Hertz contact with viscous damping `2 β_T √(S_n m*)` and the force clipped at
/// zero (`ln e` does not: it assumes tension is allowed). YADE 2023 uses it.
pub fn damping_beta_thornton(restitution: f64) -> f64 {
    if restitution >= 1.0 {
        return 0.0;
    }
    const H: [f64; 10] = [
        -6.918798, -16.41105, 146.8049, -796.4559, 2928.711, -7206.864, 11494.29, -11342.18,
        6276.757, -1489.915,
    ];
    let e = restitution;
    let mut poly = 0.0;
    for h in H.iter().rev() {
        poly = h + e * poly;
    }
    let alpha = e * poly;
    (1.0 / (1.0 - (1.0 + e).powi(2) * alpha.exp()) - 1.0).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_equal_pom_spheres_give_half_plane_strain_modulus() {
        let pom = Material {
            name: "pom".into(),
            young: 2.9e9,
            poisson: 0.35,
            density: 1410.0,
            friction: 0.3,
            restitution: 0.5,
            rolling_friction: 0.0,
        };
        let e = effective_modulus(pom.normal_compliance(), pom.normal_compliance());
        assert!((e - 2.9e9 / (2.0 * (1.0 - 0.35 * 0.35))).abs() < 1.0);
    }

    #[test]
    fn beta_is_zero_for_elastic_and_negative_otherwise() {
        assert_eq!(damping_beta(1.0), 0.0);
        let b = damping_beta(0.5);
        // ln 0.5 = -0.693147; sqrt(0.480453 + 9.869604) = 3.217151
        assert!((b - (-0.215454)).abs() < 1e-5, "{b}");
    }

    #[test]
    fn thornton_beta_matches_yade_at_one_half() {
        // YADE 2023.02a's MindlinPhys.betan for en = 0.5, read from a run: 0.23302.
        let b = damping_beta_thornton(0.5);
        assert!((b - 0.23302).abs() < 1e-5, "{b}");
        assert_eq!(damping_beta_thornton(1.0), 0.0);
    }
}
