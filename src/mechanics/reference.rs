//! Analytic references and the paper's fits (Appendix 2 Eqs 19–23, main text Eq 12).
//!
//! These are what the finite-element model is checked against (and the starting guess of
//! the stress-free geometry); they are never used as the model's answer.

/// Lamé solution of a thick cylinder with free ends under internal pressure (Eq 19–20),
/// linear elasticity. Radii in µm, pressure and modulus in MPa.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lame {
    /// Inner radius, µm.
    pub r_in_um: f64,
    /// Outer radius, µm.
    pub r_out_um: f64,
    /// Internal pressure, MPa.
    pub p_mpa: f64,
    /// Young's modulus, MPa.
    pub e_mpa: f64,
    /// Poisson ratio.
    pub nu: f64,
}

impl Lame {
    fn k(&self) -> f64 {
        self.p_mpa / (self.r_out_um * self.r_out_um / (self.r_in_um * self.r_in_um) - 1.0)
    }
    /// Radial displacement u_r(r), µm (Eq 19).
    pub fn radial_displacement_um(&self, r_um: f64) -> f64 {
        self.k() / self.e_mpa
            * ((1.0 + self.nu) * self.r_out_um * self.r_out_um / r_um + (1.0 - self.nu) * r_um)
    }
    /// Axial strain u_y / y (Eq 19).
    pub fn axial_strain(&self) -> f64 {
        -2.0 * self.nu * self.k() / self.e_mpa
    }
    /// Radial stress σ_rr(r), MPa (Eq 20).
    pub fn radial_stress_mpa(&self, r_um: f64) -> f64 {
        self.k() * (1.0 - self.r_out_um * self.r_out_um / (r_um * r_um))
    }
    /// Hoop stress σ_θθ(r), MPa (Eq 20).
    pub fn hoop_stress_mpa(&self, r_um: f64) -> f64 {
        self.k() * (1.0 + self.r_out_um * self.r_out_um / (r_um * r_um))
    }
}

/// Coefficients of the paper's Eq 23 fit.
pub const EQ23_ALPHA_R: f64 = -0.6182;
/// Coefficient α_t of Eq 23.
pub const EQ23_ALPHA_T: f64 = -0.0626;
/// Coefficient α_L of Eq 23.
pub const EQ23_ALPHA_L: f64 = 0.0479;

/// Eq 23: pressurized (R, t, L) from the stress-free (R0, t0, L0), µm; p and E in MPa.
pub fn eq23_forward(r0: f64, t0: f64, l0: f64, p_mpa: f64, e_mpa: f64, nu: f64) -> (f64, f64, f64) {
    let x = p_mpa * r0 / (e_mpa * t0);
    (
        r0 * (1.0 + x * (1.0 + EQ23_ALPHA_R * x)),
        t0 * (1.0 + x * (-nu + EQ23_ALPHA_T * x)),
        l0 * (1.0 + x * (-nu / 2.0 + EQ23_ALPHA_L * x)),
    )
}

/// The stress-free (R0, t0, L0) that Eq 23 maps onto the pressurized (R, t, L), by fixed
/// point iteration (the map is a small perturbation of the identity for x ≤ 0.4).
pub fn eq23_inverse(r: f64, t: f64, l: f64, p_mpa: f64, e_mpa: f64, nu: f64) -> (f64, f64, f64) {
    let (mut r0, mut t0) = (r, t);
    for _ in 0..200 {
        let x = p_mpa * r0 / (e_mpa * t0);
        let nr = r / (1.0 + x * (1.0 + EQ23_ALPHA_R * x));
        let nt = t / (1.0 + x * (-nu + EQ23_ALPHA_T * x));
        let done = (nr - r0).abs() < 1e-14 * r && (nt - t0).abs() < 1e-14 * t;
        r0 = nr;
        t0 = nt;
        if done {
            break;
        }
    }
    let x = p_mpa * r0 / (e_mpa * t0);
    (r0, t0, l / (1.0 + x * (-nu / 2.0 + EQ23_ALPHA_L * x)))
}

/// Eq 12: bead force at depth w0 for a strongly pressurized shell, µN
/// (`F = 0.76 p R w0 (1 + 2.1 R_b/R)(1 + 0.66 w0/R)`, p in MPa, lengths in µm).
pub fn eq12_force_un(p_mpa: f64, r_um: f64, bead_um: f64, w0_um: f64) -> f64 {
    0.76 * p_mpa * r_um * w0_um * (1.0 + 2.1 * bead_um / r_um) * (1.0 + 0.66 * w0_um / r_um)
}

/// Linear bulk modulus of a thin tube, Eq 22: `k = E t / (R (2 − ν/2))`, MPa.
pub fn eq22_bulk_modulus_mpa(e_mpa: f64, t_um: f64, r_um: f64, nu: f64) -> f64 {
    e_mpa * t_um / (r_um * (2.0 - nu / 2.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lame_satisfies_its_boundary_conditions() {
        let l = Lame {
            r_in_um: 24.0,
            r_out_um: 25.0,
            p_mpa: 4e-4,
            e_mpa: 4.0,
            nu: 0.3,
        };
        assert!((l.radial_stress_mpa(24.0) + 4e-4).abs() < 1e-15);
        assert!(l.radial_stress_mpa(25.0).abs() < 1e-15);
        // hoop strain = u_r/r = (σθθ − ν σrr)/E with σyy = 0
        let r = 24.5;
        let eps = l.radial_displacement_um(r) / r;
        let hooke = (l.hoop_stress_mpa(r) - 0.3 * l.radial_stress_mpa(r)) / 4.0;
        assert!((eps - hooke).abs() < 1e-12 * eps.abs());
    }

    #[test]
    fn eq23_inverse_inverts_forward() {
        let (r0, t0, l0) = eq23_inverse(24.5, 1.0, 1000.0, 0.04, 4.0, 0.3);
        let (r, t, l) = eq23_forward(r0, t0, l0, 0.04, 4.0, 0.3);
        assert!((r - 24.5).abs() < 1e-10 && (t - 1.0).abs() < 1e-10 && (l - 1000.0).abs() < 1e-8);
        assert!(r0 < 24.5 && t0 > 1.0 && l0 > 1000.0);
    }

    #[test]
    fn eq12_matches_hand_value() {
        // 0.76·0.04·25·10·(1+0.84)(1+0.264) = 17.6758 µN
        let f = eq12_force_un(0.04, 25.0, 10.0, 10.0);
        assert!((f - 17.6758).abs() < 1e-3, "{f}");
    }
}
