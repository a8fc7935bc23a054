//! Small models for the solver's unit tests.

use super::super::element::Svk;
use super::super::mesh::SectorMesh;
use super::model::{FaceLoad, Model};

/// A quarter tube slice (inner radius 12 µm, wall 1 µm, 4 µm long) of linear or
/// quadratic elements, E = 4 MPa, ν = 0.3, with the symmetry planes φ = 0, φ = π/2 and
/// y = 0 fixed normally, and a follower pressure `p_mpa` inside. `tie_end` ties the axial
/// dofs of the far end to one equation (as the ring slice does), which turns off the
/// element colouring.
pub(super) fn tube(order: usize, p_mpa: f64, tie_end: bool) -> Model {
    let h = std::f64::consts::FRAC_PI_4;
    let mesh = SectorMesh::new(order, &[12.0, 13.0], &[0.0, h, 2.0 * h], &[0.0, 2.0, 4.0]);
    let rule = [order + 1; 3];
    let mut model = Model::new(mesh, Svk::from_young_poisson(4.0, 0.3), rule, 4.0, 1.0)
        .expect("valid elements");
    let (n_r, n_phi, n_y) = (model.mesh.n_r, model.mesh.n_phi, model.mesh.n_y);
    let grid = move |node: usize| (node % n_r, (node / n_r) % n_phi, node / (n_r * n_phi));
    model.number_dofs(
        |node, c| {
            let (_, ip, iy) = grid(node);
            (c == 0 && ip == 0) || (c == 2 && ip == n_phi - 1) || (c == 1 && iy == 0)
        },
        |node, c| {
            let (_, _, iy) = grid(node);
            (tie_end && c == 1 && iy == n_y - 1).then_some(0)
        },
    );
    model.loads.push(FaceLoad {
        faces: model.mesh.radial_faces(false),
        pressure_mpa: p_mpa,
    });
    model
}

/// Dense copy of the CSC matrix (row-major `n × n`).
pub(super) fn dense(n: usize, col_ptr: &[usize], row_idx: &[usize], values: &[f64]) -> Vec<f64> {
    let mut a = vec![0.0; n * n];
    for col in 0..n {
        for p in col_ptr[col]..col_ptr[col + 1] {
            a[row_idx[p] * n + col] += values[p];
        }
    }
    a
}

/// `A x` for a dense row-major `A`.
pub(super) fn mul(a: &[f64], x: &[f64]) -> Vec<f64> {
    let n = x.len();
    (0..n)
        .map(|i| (0..n).map(|j| a[i * n + j] * x[j]).sum())
        .collect()
}
