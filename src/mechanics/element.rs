//! Isoparametric Lagrange hexahedra (HEX8, HEX27) in total-Lagrangian form, with the
//! St Venant–Kirchhoff material of MODEL.md section 1.
//!
//! Kinematics: `F = I + ∇u` (gradient in the stress-free configuration),
//! Green–Lagrange strain `E = (FᵀF − I)/2` (Eq 1), second Piola stress
//! `S = λ tr(E) I + 2μ E`, first Piola `P = F S`, equilibrium `Div P = 0` (Eq 2).
//! Nodal internal force `f_a = Σ_gp w P ∇N_a`; consistent tangent between nodes a, b:
//! `K_ab = λ g_a g_bᵀ + μ (∇N_a·∇N_b) F Fᵀ + μ g_b g_aᵀ + (∇N_aᵀ S ∇N_b) I`, with
//! `g_a = F ∇N_a` — the contraction of the SVK elasticity tensor between two shape-function
//! gradients (the fenris pattern), so no 6×6 Voigt matrices are formed.

use nalgebra::{Matrix3, Vector3};

/// Lamé constants (λ, μ) of the shell, MPa.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Svk {
    /// First Lamé constant λ, MPa.
    pub lambda_mpa: f64,
    /// Shear modulus μ, MPa.
    pub mu_mpa: f64,
}

impl Svk {
    /// From Young's modulus (MPa) and the Poisson ratio.
    pub fn from_young_poisson(e_mpa: f64, nu: f64) -> Svk {
        Svk {
            lambda_mpa: e_mpa * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)),
            mu_mpa: e_mpa / (2.0 * (1.0 + nu)),
        }
    }

    /// Second Piola–Kirchhoff stress from the deformation gradient, MPa.
    #[allow(non_snake_case)]
    pub fn second_piola(&self, F: &Matrix3<f64>) -> Matrix3<f64> {
        let E = 0.5 * (F.transpose() * F - Matrix3::identity());
        Matrix3::identity() * (self.lambda_mpa * E.trace()) + E * (2.0 * self.mu_mpa)
    }

    /// Strain energy density, MPa (= µJ/µm³·1e…; consistent with the stress unit).
    #[allow(non_snake_case)]
    pub fn energy_density(&self, F: &Matrix3<f64>) -> f64 {
        let E = 0.5 * (F.transpose() * F - Matrix3::identity());
        let tr = E.trace();
        0.5 * self.lambda_mpa * tr * tr + self.mu_mpa * (E.transpose() * E).trace()
    }
}

/// 1D Lagrange basis of order 1 (nodes −1, 1) or 2 (nodes −1, 0, 1): values and derivatives.
pub(crate) fn lagrange_1d(order: usize, s: f64) -> ([f64; 3], [f64; 3]) {
    if order == 1 {
        ([0.5 * (1.0 - s), 0.5 * (1.0 + s), 0.0], [-0.5, 0.5, 0.0])
    } else {
        (
            [0.5 * s * (s - 1.0), 1.0 - s * s, 0.5 * s * (s + 1.0)],
            [s - 0.5, -2.0 * s, s + 0.5],
        )
    }
}

/// Gauss–Legendre points and weights on [−1, 1].
pub(crate) fn gauss_1d(n: usize) -> Vec<(f64, f64)> {
    match n {
        1 => vec![(0.0, 2.0)],
        2 => {
            let a = 1.0 / 3f64.sqrt();
            vec![(-a, 1.0), (a, 1.0)]
        }
        3 => {
            let a = (0.6f64).sqrt();
            vec![(-a, 5.0 / 9.0), (0.0, 8.0 / 9.0), (a, 5.0 / 9.0)]
        }
        _ => {
            let a = (3.0 / 7.0 - 2.0 / 7.0 * (6.0f64 / 5.0).sqrt()).sqrt();
            let b = (3.0 / 7.0 + 2.0 / 7.0 * (6.0f64 / 5.0).sqrt()).sqrt();
            let wa = (18.0 + 30f64.sqrt()) / 36.0;
            let wb = (18.0 - 30f64.sqrt()) / 36.0;
            vec![(-b, wb), (-a, wa), (a, wa), (b, wb)]
        }
    }
}

/// Shape functions of a tensor-product Lagrange hexahedron at a parametric point.
/// Local node `(a, b, c)` (along ξ, η, ζ) has index `(c (o+1) + b)(o+1) + a`.
/// Returns values and parametric derivatives `[∂/∂ξ, ∂/∂η, ∂/∂ζ]`.
pub(crate) fn hex_shape(order: usize, xi: [f64; 3]) -> (Vec<f64>, Vec<[f64; 3]>) {
    let n1 = order + 1;
    let (nx, dx) = lagrange_1d(order, xi[0]);
    let (ny, dy) = lagrange_1d(order, xi[1]);
    let (nz, dz) = lagrange_1d(order, xi[2]);
    let mut n = Vec::with_capacity(n1 * n1 * n1);
    let mut d = Vec::with_capacity(n1 * n1 * n1);
    for c in 0..n1 {
        for b in 0..n1 {
            for a in 0..n1 {
                n.push(nx[a] * ny[b] * nz[c]);
                d.push([
                    dx[a] * ny[b] * nz[c],
                    nx[a] * dy[b] * nz[c],
                    nx[a] * ny[b] * dz[c],
                ]);
            }
        }
    }
    (n, d)
}

/// Shape functions of a tensor-product Lagrange quadrilateral (a face), node `(a, b)` at
/// index `b (o+1) + a`: values and derivatives `[∂/∂s, ∂/∂t]`.
pub(crate) fn quad_shape(order: usize, st: [f64; 2]) -> (Vec<f64>, Vec<[f64; 2]>) {
    let n1 = order + 1;
    let (ns, ds) = lagrange_1d(order, st[0]);
    let (nt, dt) = lagrange_1d(order, st[1]);
    let mut n = Vec::with_capacity(n1 * n1);
    let mut d = Vec::with_capacity(n1 * n1);
    for b in 0..n1 {
        for a in 0..n1 {
            n.push(ns[a] * nt[b]);
            d.push([ds[a] * nt[b], ns[a] * dt[b]]);
        }
    }
    (n, d)
}

/// Precomputed reference-configuration data of one element: at each quadrature point the
/// shape-function gradients in X and the weight `w · det J`.
#[derive(Debug, Clone)]
pub(crate) struct ElementGeometry {
    /// `grad[q * npe + a]` = ∇_X N_a at quadrature point q.
    pub grad: Vec<[f64; 3]>,
    /// `w · det J` per quadrature point, µm³.
    pub wdet: Vec<f64>,
}

/// Reference shape data shared by all elements of one order and rule.
#[derive(Debug, Clone)]
pub(crate) struct HexRule {
    pub npe: usize,
    /// Parametric derivatives at each point, `dref[q * npe + a]`.
    pub dref: Vec<[f64; 3]>,
    pub weights: Vec<f64>,
}

impl HexRule {
    pub fn new(order: usize, points_per_dir: usize) -> HexRule {
        let g = gauss_1d(points_per_dir);
        let npe = (order + 1).pow(3);
        let mut dref = Vec::new();
        let mut weights = Vec::new();
        for &(z, wz) in &g {
            for &(y, wy) in &g {
                for &(x, wx) in &g {
                    let (_, d) = hex_shape(order, [x, y, z]);
                    dref.extend_from_slice(&d);
                    weights.push(wx * wy * wz);
                }
            }
        }
        HexRule { npe, dref, weights }
    }

    pub fn n_points(&self) -> usize {
        self.weights.len()
    }

    /// Gradients in X and weights for an element with reference coordinates `x`.
    /// Returns `None` if the Jacobian is not positive at some point.
    pub fn geometry(&self, x: &[[f64; 3]]) -> Option<ElementGeometry> {
        let npe = self.npe;
        let mut grad = Vec::with_capacity(self.n_points() * npe);
        let mut wdet = Vec::with_capacity(self.n_points());
        for q in 0..self.n_points() {
            let d = &self.dref[q * npe..(q + 1) * npe];
            // J_ij = ∂X_i/∂ξ_j
            let mut j = Matrix3::<f64>::zeros();
            for a in 0..npe {
                for i in 0..3 {
                    for k in 0..3 {
                        j[(i, k)] += x[a][i] * d[a][k];
                    }
                }
            }
            let det = j.determinant();
            if !(det > 0.0 && det.is_finite()) {
                return None;
            }
            let jinv_t = j.try_inverse()?.transpose();
            for da in d {
                let g = jinv_t * Vector3::new(da[0], da[1], da[2]);
                grad.push([g[0], g[1], g[2]]);
            }
            wdet.push(det * self.weights[q]);
        }
        Some(ElementGeometry { grad, wdet })
    }
}

/// Internal force and tangent of one element. `u` holds the nodal displacements;
/// `f` (length 3·npe) and `k` (row-major (3·npe)², index `(3a+i)·n + 3b+k`) are overwritten.
/// Returns false if a non-finite value appeared.
#[allow(non_snake_case)]
pub(crate) fn element_force_tangent(
    mat: &Svk,
    npe: usize,
    geo: &ElementGeometry,
    u: &[[f64; 3]],
    f: &mut [f64],
    k: Option<&mut [f64]>,
    scratch: &mut Vec<[f64; 3]>,
) -> bool {
    let n = 3 * npe;
    f.iter_mut().for_each(|v| *v = 0.0);
    let mut k = k;
    if let Some(k) = k.as_deref_mut() {
        k.iter_mut().for_each(|v| *v = 0.0);
    }
    let nq = geo.wdet.len();
    for q in 0..nq {
        let gr = &geo.grad[q * npe..(q + 1) * npe];
        let w = geo.wdet[q];
        let mut F = Matrix3::identity();
        for a in 0..npe {
            for i in 0..3 {
                for J in 0..3 {
                    F[(i, J)] += u[a][i] * gr[a][J];
                }
            }
        }
        let S = mat.second_piola(&F);
        let P = F * S;
        for a in 0..npe {
            let g = Vector3::new(gr[a][0], gr[a][1], gr[a][2]);
            let pa = P * g;
            f[3 * a] += w * pa[0];
            f[3 * a + 1] += w * pa[1];
            f[3 * a + 2] += w * pa[2];
        }
        if let Some(k) = k.as_deref_mut() {
            // g_a = F ∇N_a, s_a = S ∇N_a
            scratch.clear();
            let mut sg: Vec<[f64; 3]> = Vec::with_capacity(npe);
            for ga in gr.iter() {
                let v = Vector3::new(ga[0], ga[1], ga[2]);
                let fg = F * v;
                let s = S * v;
                scratch.push([fg[0], fg[1], fg[2]]);
                sg.push([s[0], s[1], s[2]]);
            }
            let FFt = F * F.transpose();
            let (lam, mu) = (mat.lambda_mpa * w, mat.mu_mpa * w);
            for a in 0..npe {
                let ga = scratch[a];
                let da = gr[a];
                for b in a..npe {
                    let gb = scratch[b];
                    let db = gr[b];
                    let dot = da[0] * db[0] + da[1] * db[1] + da[2] * db[2];
                    let geo_term = w * (da[0] * sg[b][0] + da[1] * sg[b][1] + da[2] * sg[b][2]);
                    for i in 0..3 {
                        for kk in 0..3 {
                            let mut v = lam * ga[i] * gb[kk]
                                + mu * dot * FFt[(i, kk)]
                                + mu * gb[i] * ga[kk];
                            if i == kk {
                                v += geo_term;
                            }
                            k[(3 * a + i) * n + 3 * b + kk] += v;
                        }
                    }
                }
            }
        }
    }
    if let Some(k) = k {
        // mirror the upper block triangle
        for a in 0..npe {
            for b in 0..a {
                for i in 0..3 {
                    for kk in 0..3 {
                        k[(3 * a + i) * n + 3 * b + kk] = k[(3 * b + kk) * n + 3 * a + i];
                    }
                }
            }
        }
        if k.iter().any(|v| !v.is_finite()) {
            return false;
        }
    }
    f.iter().all(|v| v.is_finite())
}

/// Deformation gradient `F = I + ∇u` at a parametric point of an element.
#[allow(non_snake_case)]
pub(crate) fn deformation_gradient_at(
    order: usize,
    x: &[[f64; 3]],
    u: &[[f64; 3]],
    xi: [f64; 3],
) -> Option<Matrix3<f64>> {
    let (_, d) = hex_shape(order, xi);
    let mut j = Matrix3::<f64>::zeros();
    let mut h = Matrix3::<f64>::zeros();
    for a in 0..d.len() {
        for i in 0..3 {
            for k in 0..3 {
                j[(i, k)] += x[a][i] * d[a][k];
                h[(i, k)] += u[a][i] * d[a][k];
            }
        }
    }
    let jinv = j.try_inverse()?;
    Some(Matrix3::identity() + h * jinv)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn distorted_element(order: usize) -> Vec<[f64; 3]> {
        let n1 = order + 1;
        let mut x = Vec::new();
        for c in 0..n1 {
            for b in 0..n1 {
                for a in 0..n1 {
                    let s = [a, b, c].map(|v| v as f64 / order as f64);
                    x.push([
                        2.0 * s[0] + 0.1 * s[1] * s[2],
                        1.5 * s[1] + 0.05 * s[0] * s[0],
                        0.5 * s[2] + 0.02 * s[0] * s[1],
                    ]);
                }
            }
        }
        x
    }

    fn energy(mat: &Svk, rule: &HexRule, geo: &ElementGeometry, u: &[[f64; 3]]) -> f64 {
        let npe = rule.npe;
        let mut e = 0.0;
        for q in 0..geo.wdet.len() {
            let gr = &geo.grad[q * npe..(q + 1) * npe];
            let mut f = Matrix3::identity();
            for a in 0..npe {
                for i in 0..3 {
                    for j in 0..3 {
                        f[(i, j)] += u[a][i] * gr[a][j];
                    }
                }
            }
            e += geo.wdet[q] * mat.energy_density(&f);
        }
        e
    }

    /// Force = ∂energy/∂u and tangent = ∂force/∂u by central differences (fenris-style).
    #[test]
    fn force_and_tangent_match_finite_differences() {
        let mat = Svk::from_young_poisson(4.0, 0.3);
        for order in [1, 2] {
            let rule = HexRule::new(order, order + 1);
            let x = distorted_element(order);
            let geo = rule.geometry(&x).unwrap();
            let npe = rule.npe;
            let u: Vec<[f64; 3]> = (0..npe)
                .map(|a| {
                    let t = a as f64;
                    [
                        0.05 * (t * 0.7).sin(),
                        0.04 * (t * 1.3).cos(),
                        0.03 * (t * 0.4).sin(),
                    ]
                })
                .collect();
            let n = 3 * npe;
            let mut f = vec![0.0; n];
            let mut k = vec![0.0; n * n];
            let mut scr = Vec::new();
            assert!(element_force_tangent(
                &mat,
                npe,
                &geo,
                &u,
                &mut f,
                Some(&mut k),
                &mut scr
            ));
            let h = 1e-6;
            let mut fp = vec![0.0; n];
            let mut fm = vec![0.0; n];
            let mut max_f_err: f64 = 0.0;
            let mut max_k_err: f64 = 0.0;
            let fscale = f.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let kscale = k.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for j in 0..n {
                let mut up = u.clone();
                let mut um = u.clone();
                up[j / 3][j % 3] += h;
                um[j / 3][j % 3] -= h;
                let de =
                    (energy(&mat, &rule, &geo, &up) - energy(&mat, &rule, &geo, &um)) / (2.0 * h);
                max_f_err = max_f_err.max((de - f[j]).abs());
                element_force_tangent(&mat, npe, &geo, &up, &mut fp, None, &mut scr);
                element_force_tangent(&mat, npe, &geo, &um, &mut fm, None, &mut scr);
                for i in 0..n {
                    let d = (fp[i] - fm[i]) / (2.0 * h);
                    max_k_err = max_k_err.max((d - k[i * n + j]).abs());
                }
            }
            assert!(
                max_f_err < 1e-6 * fscale,
                "order {order}: force error {max_f_err} vs {fscale}"
            );
            assert!(
                max_k_err < 1e-6 * kscale,
                "order {order}: tangent error {max_k_err} vs {kscale}"
            );
        }
    }

    #[test]
    fn partition_of_unity_and_volume() {
        for order in [1, 2] {
            let (n, d) = hex_shape(order, [0.3, -0.2, 0.7]);
            assert!((n.iter().sum::<f64>() - 1.0).abs() < 1e-14);
            for k in 0..3 {
                assert!(d.iter().map(|g| g[k]).sum::<f64>().abs() < 1e-13);
            }
            let rule = HexRule::new(order, order + 1);
            let n1 = order + 1;
            let mut x = Vec::new();
            for c in 0..n1 {
                for b in 0..n1 {
                    for a in 0..n1 {
                        x.push([
                            a as f64 * 2.0 / order as f64,
                            b as f64 * 3.0 / order as f64,
                            c as f64 / order as f64,
                        ]);
                    }
                }
            }
            let geo = rule.geometry(&x).unwrap();
            assert!((geo.wdet.iter().sum::<f64>() - 6.0).abs() < 1e-12);
        }
    }
}
