//! An analytic deformation library, for tests and benchmarks that must not wait for the
//! finite-element mechanics: a smooth dimple of the inner surface under the bead.
//!
//! Not physics: a displacement field with the right shape and scale, whose gradient is
//! known in closed form. On the inner surface P(y, φ) = (r sin φ, y, r cos φ), with
//! outward normal n̂(φ) = (sin φ, 0, cos φ), tangent t̂(φ) = (cos φ, 0, −sin φ) and
//! A(y, φ) = exp(−y²/2ℓ² − φ²/2ℓ_φ²),
//!
//! ```text
//! u = w0 A (−n̂ + κ (y/ℓ) ê_y)
//! ```
//!
//! (an inward dimple of depth w0 plus an axial stretch of relative size κ w0/ℓ), extended
//! off the surface independently of r. Its gradient is
//! `F = I + ∂u/∂y ⊗ ê_y + (1/r) ∂u/∂φ ⊗ t̂`.

use nalgebra::{Matrix3, Vector3};

use crate::mechanics::DeformationLibrary;

/// Shape of the analytic dimple.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dimple {
    /// Axial half-width ℓ, µm.
    pub width_um: f64,
    /// Angular half-width ℓ_φ, rad.
    pub angular_width_rad: f64,
    /// Axial stretch coefficient κ.
    pub stretch: f64,
    /// Inner radius r, µm.
    pub radius_um: f64,
    /// Force per depth, µN/µm (the force curve is `k w0 (1 + w0/10)`).
    pub stiffness_un_per_um: f64,
}

impl Default for Dimple {
    fn default() -> Self {
        Dimple {
            width_um: 20.0,
            angular_width_rad: 0.6,
            stretch: 0.5,
            radius_um: 24.0,
            stiffness_un_per_um: 0.9,
        }
    }
}

impl Dimple {
    /// The exact gradient F at depth `w_um`, axial position `y_um`, angle `phi_rad`.
    pub fn gradient(&self, w_um: f64, y_um: f64, phi_rad: f64) -> Matrix3<f64> {
        let (l, lp, k, r) = (
            self.width_um,
            self.angular_width_rad,
            self.stretch,
            self.radius_um,
        );
        let a = (-(y_um * y_um) / (2.0 * l * l) - phi_rad * phi_rad / (2.0 * lp * lp)).exp();
        let a_y = -y_um / (l * l) * a;
        let a_p = -phi_rad / (lp * lp) * a;
        let (s, c) = phi_rad.sin_cos();
        let n = Vector3::new(s, 0.0, c);
        let t = Vector3::new(c, 0.0, -s);
        let ey = Vector3::y();
        // ∂u/∂y and ∂u/∂φ of u = w (−A n̂ + κ (y/ℓ) A ê_y).
        let du_dy = (-n * a_y + ey * (k / l * (a + y_um * a_y))) * w_um;
        let du_dp = (-n * a_p - t * a + ey * (k * y_um / l * a_p)) * w_um;
        Matrix3::identity() + du_dy * ey.transpose() + (du_dp / r) * t.transpose()
    }

    /// A library tabulating this field on a quarter patch (y ≥ 0, φ ≥ 0).
    pub fn library(&self, max_depth_um: f64, depth_points: usize) -> DeformationLibrary {
        let depth_points = depth_points.max(2);
        let w_um: Vec<f64> = (0..depth_points)
            .map(|i| max_depth_um * i as f64 / (depth_points - 1) as f64)
            .collect();
        let phi_rad: Vec<f64> = (0..13).map(|i| i as f64 * 0.25).collect();
        let y_max = 6.0 * self.width_um;
        let y_um: Vec<f64> = (0..=240).map(|i| y_max * i as f64 / 240.0).collect();
        let mut gradient = Vec::with_capacity(w_um.len() * phi_rad.len() * y_um.len());
        for &w in &w_um {
            for &p in &phi_rad {
                for &y in &y_um {
                    let f = self.gradient(w, y, p);
                    let mut row = [0.0; 9];
                    for i in 0..3 {
                        for j in 0..3 {
                            row[3 * i + j] = f[(i, j)];
                        }
                    }
                    gradient.push(row);
                }
            }
        }
        let force_un = w_um
            .iter()
            .map(|w| self.stiffness_un_per_um * w * (1.0 + w / 10.0))
            .collect();
        DeformationLibrary {
            scene_key: format!("synthetic-dimple-{:?}", self),
            w_um,
            phi_rad,
            y_um,
            gradient,
            force_un,
            inner_radius_um: self.radius_um,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_finite_differences_of_the_displacement() {
        let d = Dimple::default();
        let u = |w: f64, y: f64, p: f64| {
            let a = (-(y * y) / (2.0 * d.width_um * d.width_um)
                - p * p / (2.0 * d.angular_width_rad * d.angular_width_rad))
                .exp();
            let n = Vector3::new(p.sin(), 0.0, p.cos());
            (-n * a + Vector3::y() * (d.stretch * y / d.width_um * a)) * w
        };
        let (w, y, p) = (8.0, 13.0, 0.2);
        let h = 1e-5;
        let du_dy = (u(w, y + h, p) - u(w, y - h, p)) / (2.0 * h);
        let du_dp = (u(w, y, p + h) - u(w, y, p - h)) / (2.0 * h);
        let f = d.gradient(w, y, p);
        let t = Vector3::new(p.cos(), 0.0, -p.sin());
        assert!((f * Vector3::y() - (Vector3::y() + du_dy)).norm() < 1e-8);
        assert!((f * t - (t + du_dp / d.radius_um)).norm() < 1e-8);
    }

    #[test]
    fn library_is_valid_and_interpolates_the_field() {
        let d = Dimple::default();
        let lib = d.library(12.0, 25);
        lib.validate().unwrap();
        let f = lib.gradient(6.0, 10.0, 0.0);
        assert!((f - d.gradient(6.0, 10.0, 0.0)).norm() < 1e-3);
        // Mirror symmetry y → −y is applied by the library.
        let fm = lib.gradient(6.0, -10.0, 0.0);
        assert!((fm - d.gradient(6.0, -10.0, 0.0)).norm() < 1e-3);
    }
}
