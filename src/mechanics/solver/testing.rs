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

/// Solves the dense row-major `a x = b` by Gaussian elimination with partial pivoting.
pub(super) fn dense_solve(mut a: Vec<f64>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for k in 0..n {
        let p = (k..n)
            .max_by(|&i, &j| a[i * n + k].abs().total_cmp(&a[j * n + k].abs()))
            .expect("non-empty");
        if p != k {
            for j in 0..n {
                a.swap(k * n + j, p * n + j);
            }
            b.swap(k, p);
        }
        let d = a[k * n + k];
        assert!(d != 0.0, "singular at {k}");
        for i in k + 1..n {
            let f = a[i * n + k] / d;
            if f != 0.0 {
                for j in k..n {
                    a[i * n + j] -= f * a[k * n + j];
                }
                b[i] -= f * b[k];
            }
        }
    }
    let mut x = vec![0.0; n];
    for k in (0..n).rev() {
        let s: f64 = (k + 1..n).map(|j| a[k * n + j] * x[j]).sum();
        x[k] = (b[k] - s) / a[k * n + k];
    }
    x
}

/// Largest |a − b| over the largest |b| (0 where b is 0).
pub(super) fn rel_diff(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let d = a
        .iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    if scale > 0.0 { d / scale } else { d }
}

/// A smooth displacement field of amplitude `amp` µm (not symmetric in any plane).
pub(super) fn wobble(model: &Model, amp: f64) -> Vec<[f64; 3]> {
    model
        .mesh
        .coords
        .iter()
        .map(|c| {
            let (x, y, z) = (c[0], c[1], c[2]);
            [
                amp * (0.2 * y + 0.1 * z).sin(),
                amp * 0.7 * (0.3 * x - 0.1 * y).cos(),
                amp * (0.015 * x * y).sin(),
            ]
        })
        .collect()
}
