//! Energies of a discrete state, for the energy balance of an indentation (Fig 6C).
//!
//! The internal forces are the gradient of the strain energy `Σ_e Σ_q w_q det J ψ(F_q)`
//! summed with the element's own quadrature rule, and the follower pressure on a face set
//! is the gradient of `p V`, with `V = ∫ z n_z dA` over those faces (the divergence
//! theorem with the field (0, 0, z); the symmetry planes x = 0, y = 0 and the glued
//! equator z = 0 add nothing to it). So between two equilibria the work of the bead is
//! `ΔE_el − Σ p ΔV − Σ f_dead·Δu`: an independent check of the contact force, which comes
//! from the contact multipliers and not from these integrals. The open end of the tube is
//! the one place where the identity is not exact (its cap is not closed); it lies L/2 from
//! the bead, where the indentation moves nothing measurable.
//!
//! Units: MPa·µm³ = µN·µm = pJ.

use nalgebra::Matrix3;

use super::element::{gauss_1d, quad_shape};
use super::solver::{Model, State, cross};

/// Strain energy of the meshed part of the shell in state `s` minus that in `s0`, and the
/// energy of the strain increment alone, `Σ w ψ(E − E0)`, pJ (not scaled by the symmetry
/// images). For the SVK material `ψ(E0 + ΔE) − ψ(E0) = S0 : ΔE + ψ(ΔE)`: the first term is
/// the pre-stress working through the increment (linear in it), the second the energy the
/// increment would store in an unstressed shell (≥ 0).
#[allow(non_snake_case)]
pub(crate) fn strain_energy_change_pj(model: &Model, s0: &State, s: &State) -> (f64, f64) {
    let npe = model.rule.npe;
    let (mut total, mut incremental) = (0.0, 0.0);
    let mat = &model.mat;
    for (e, conn) in model.mesh.elements.iter().enumerate() {
        let geo = &model.geo[e];
        for (q, &w) in geo.wdet.iter().enumerate() {
            let gr = &geo.grad[q * npe..(q + 1) * npe];
            let mut F = Matrix3::<f64>::identity();
            let mut F0 = Matrix3::<f64>::identity();
            for (a, &node) in conn.iter().enumerate() {
                let (u, u0) = (s.u[node], s0.u[node]);
                for i in 0..3 {
                    for j in 0..3 {
                        F[(i, j)] += u[i] * gr[a][j];
                        F0[(i, j)] += u0[i] * gr[a][j];
                    }
                }
            }
            total += w * (mat.energy_density(&F) - mat.energy_density(&F0));
            let dE = 0.5 * (F.transpose() * F - F0.transpose() * F0);
            let tr = dE.trace();
            incremental +=
                w * (0.5 * mat.lambda_mpa * tr * tr + mat.mu_mpa * (dE.transpose() * dE).trace());
        }
    }
    (total, incremental)
}

/// `∫ z n_z dA` over a face set in state `s` (faces oriented as their [`FaceLoad`]), µm³,
/// integrated with the rule of the face load (exact for the polynomial surface).
///
/// [`FaceLoad`]: super::solver::FaceLoad
fn face_volume_um3(model: &Model, s: &State, faces: &[Vec<usize>]) -> f64 {
    let o = model.mesh.order;
    let g = gauss_1d(o + 1);
    let mut v = 0.0;
    for face in faces {
        let x: Vec<[f64; 3]> = face.iter().map(|&n| model.position(s, n)).collect();
        for &(t, wt) in &g {
            for &(sp, ws) in &g {
                let (n, d) = quad_shape(o, [sp, t]);
                let mut xs = [0.0; 3];
                let mut xt = [0.0; 3];
                let mut z = 0.0;
                for a in 0..face.len() {
                    z += x[a][2] * n[a];
                    for i in 0..3 {
                        xs[i] += x[a][i] * d[a][0];
                        xt[i] += x[a][i] * d[a][1];
                    }
                }
                v += ws * wt * z * cross(xs, xt)[2];
            }
        }
    }
    v
}

/// Volume change from `s0` to `s1` under the first face load (the inner, pressurized
/// surface), µm³ (not scaled by the symmetry images; negative when the bead pushes in).
pub(crate) fn inner_volume_change_um3(model: &Model, s0: &State, s1: &State) -> f64 {
    model.loads.first().map_or(0.0, |l| {
        face_volume_um3(model, s1, &l.faces) - face_volume_um3(model, s0, &l.faces)
    })
}

/// Work of the pressure loads (`Σ p ΔV` over every face load) and of the dead nodal loads
/// (`Σ f·Δu`) from `s0` to `s1`, pJ (not scaled by the symmetry images).
pub(crate) fn load_work_pj(model: &Model, s0: &State, s1: &State) -> f64 {
    let mut w: f64 = model
        .loads
        .iter()
        .map(|l| {
            l.pressure_mpa
                * (face_volume_um3(model, s1, &l.faces) - face_volume_um3(model, s0, &l.faces))
        })
        .sum();
    for (k, &f) in model.dead.iter().enumerate() {
        if f != 0.0 {
            w += f * (s1.u[k / 3][k % 3] - s0.u[k / 3][k % 3]);
        }
    }
    w
}
