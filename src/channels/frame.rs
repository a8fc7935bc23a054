//! The channel's local frame and the filament as the tissue carries it (MODEL.md
//! section 2, "Local frame" and "Filament"; Appendix 8).
//!
//! At a point of the neuron with deformation gradient F (lab frame: ê_y the body axis,
//! ê_z up through the bead), the neurite frame is
//!
//! * ê′_y = F ê_y / |F ê_y|, the deformed axis;
//! * ê′_z = cof(F) n̂ / |cof(F) n̂| with n̂ = (sin φ, 0, cos φ) the reference outward normal
//!   at the neuron's angle φ (cof F = det F · F⁻ᵀ maps normals to normals; it is exactly
//!   orthogonal to F ê_y because n̂ · ê_y = 0);
//! * ê′_x = ê′_y × ê′_z (right-handed).
//!
//! A channel at angle θ around the neurite has ŵ1 = cosθ ê′_x − sinθ ê′_z, ŵ2 = ê′_y,
//! ŵ3 = sinθ ê′_x + cosθ ê′_z (the orthonormal reading of the paper's text). With
//! W = [ŵ1 ŵ2 ŵ3], the filament carried by the tissue, in the channel's co-rotating
//! components, is γ(t) = W(t)ᵀ F(t) W(0) γ(0): a rigid rotation of the tissue leaves γ,
//! and so the force, unchanged.

use nalgebra::{Matrix3, Vector3};

/// The neurite frame [ê′_x ê′_y ê′_z] (columns) at a point with gradient `f`, for a
/// neuron at angle `phi_rad` from the top generatrix. Falls back to the reference frame
/// if `f` is singular (cannot happen for an admissible deformation).
pub fn neurite_frame(f: &Matrix3<f64>, phi_rad: f64) -> Matrix3<f64> {
    let n0 = Vector3::new(phi_rad.sin(), 0.0, phi_rad.cos());
    let axis = f * Vector3::y();
    let cof = cofactor(f);
    let normal = cof * n0;
    let (la, ln) = (axis.norm(), normal.norm());
    if !(la > 1e-12 && ln > 1e-12 && la.is_finite() && ln.is_finite()) {
        return neurite_frame(&Matrix3::identity(), phi_rad);
    }
    let ey = axis / la;
    // Remove any rounding-level axial component so the frame is orthonormal to 1e-16.
    let nz = normal / ln;
    let ez = (nz - ey * ey.dot(&nz)).normalize();
    let ex = ey.cross(&ez);
    Matrix3::from_columns(&[ex, ey, ez])
}

/// The channel frame W = [ŵ1 ŵ2 ŵ3] (columns) from the neurite frame `e` and the
/// channel's angle `theta_rad` around the neurite.
pub fn channel_frame(e: &Matrix3<f64>, theta_rad: f64) -> Matrix3<f64> {
    let (s, c) = theta_rad.sin_cos();
    let (ex, ey, ez) = (e.column(0), e.column(1), e.column(2));
    Matrix3::from_columns(&[ex * c - ez * s, ey.into_owned(), ex * s + ez * c])
}

/// The cofactor matrix det(F) F⁻ᵀ, written out (defined for singular F as well).
pub fn cofactor(f: &Matrix3<f64>) -> Matrix3<f64> {
    let m = |i: usize, j: usize| f[(i, j)];
    Matrix3::new(
        m(1, 1) * m(2, 2) - m(1, 2) * m(2, 1),
        m(1, 2) * m(2, 0) - m(1, 0) * m(2, 2),
        m(1, 0) * m(2, 1) - m(1, 1) * m(2, 0),
        m(0, 2) * m(2, 1) - m(0, 1) * m(2, 2),
        m(0, 0) * m(2, 2) - m(0, 2) * m(2, 0),
        m(0, 1) * m(2, 0) - m(0, 0) * m(2, 1),
        m(0, 1) * m(1, 2) - m(0, 2) * m(1, 1),
        m(0, 2) * m(1, 0) - m(0, 0) * m(1, 2),
        m(0, 0) * m(1, 1) - m(0, 1) * m(1, 0),
    )
}

/// The carried filament γ = W(F)ᵀ F W(I) γ0 in co-rotating components, for a channel at
/// neuron angle `phi_rad`, channel angle `theta_rad`, initial local filament `gamma0`.
pub fn carried_filament(
    f: &Matrix3<f64>,
    phi_rad: f64,
    theta_rad: f64,
    gamma0: &Vector3<f64>,
) -> Vector3<f64> {
    let w0 = channel_frame(&neurite_frame(&Matrix3::identity(), phi_rad), theta_rad);
    let w = channel_frame(&neurite_frame(f, phi_rad), theta_rad);
    w.transpose() * (f * (w0 * gamma0))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rotation(axis: Vector3<f64>, angle: f64) -> Matrix3<f64> {
        nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle)
            .into_inner()
    }

    #[test]
    fn reference_frame_is_lab_frame_at_top() {
        let e = neurite_frame(&Matrix3::identity(), 0.0);
        assert!((e - Matrix3::identity()).norm() < 1e-15);
        let w = channel_frame(&e, 0.3);
        assert!((w.transpose() * w - Matrix3::identity()).norm() < 1e-15);
        assert!((w.determinant() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn cofactor_is_det_times_inverse_transpose() {
        let f = Matrix3::new(1.1, 0.2, -0.1, 0.05, 0.9, 0.3, -0.2, 0.1, 1.2);
        let reference = f.try_inverse().unwrap().transpose() * f.determinant();
        assert!((cofactor(&f) - reference).norm() < 1e-14);
    }

    #[test]
    fn rigid_rotation_carries_no_stretch() {
        let g0 = Vector3::new(0.3, -0.5, 0.8).normalize();
        for (axis, angle) in [
            (Vector3::x(), 0.9),
            (Vector3::new(1.0, 2.0, -0.5), 0.6),
            (Vector3::z(), -1.1),
        ] {
            let r = rotation(axis, angle);
            for phi in [0.0, 0.4] {
                let g = carried_filament(&r, phi, 1.2, &g0);
                assert!((g - g0).norm() < 1e-14, "axis {axis:?}: {g:?}");
            }
        }
    }

    #[test]
    fn axial_stretch_lengthens_axial_filament() {
        // F = diag(1, 1.05, 1): an axial filament (ŵ2) grows by 5 %, a normal one not.
        let f = Matrix3::from_diagonal(&Vector3::new(1.0, 1.05, 1.0));
        let g = carried_filament(&f, 0.0, 0.7, &Vector3::y());
        assert!((g - Vector3::new(0.0, 1.05, 0.0)).norm() < 1e-14);
        let g = carried_filament(&f, 0.0, 0.7, &Vector3::z());
        assert!((g - Vector3::z()).norm() < 1e-14);
    }

    #[test]
    fn rotation_after_stretch_changes_nothing() {
        // γ depends only on the stretch part of F = R U (polar decomposition).
        let u = Matrix3::new(1.04, 0.02, 0.0, 0.02, 0.97, 0.01, 0.0, 0.01, 1.0);
        let r = rotation(Vector3::new(0.2, 1.0, 0.4), 0.8);
        let g0 = Vector3::new(0.6, 0.0, 0.8);
        let a = carried_filament(&u, 0.0, 0.0, &g0);
        let b = carried_filament(&(r * u), 0.0, 0.0, &g0);
        // W(RU) = R W(U) (axis and normal both turn with R), so γ is exactly invariant.
        assert!((a - b).norm() < 1e-14, "{a:?} vs {b:?}");
        assert!((a.norm() - (u * g0).norm()).abs() < 1e-14);
    }
}
