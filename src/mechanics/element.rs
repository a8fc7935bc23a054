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
    /// Tensor Gauss rule with `points[d]` points along ξ, η, ζ.
    pub fn new(order: usize, points: [usize; 3]) -> HexRule {
        let (gx, gy, gz) = (
            gauss_1d(points[0]),
            gauss_1d(points[1]),
            gauss_1d(points[2]),
        );
        let npe = (order + 1).pow(3);
        let mut dref = Vec::new();
        let mut weights = Vec::new();
        for &(z, wz) in &gz {
            for &(y, wy) in &gy {
                for &(x, wx) in &gx {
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

/// Deformation gradient `F = I + Σ_a u_a ⊗ ∇N_a` and second Piola–Kirchhoff stress at one
/// Gauss point (`gr`: the shape-function gradients there).
#[allow(non_snake_case)]
fn point_strain_stress(mat: &Svk, u: &[[f64; 3]], gr: &[[f64; 3]]) -> (Matrix3<f64>, Matrix3<f64>) {
    let mut F = Matrix3::identity();
    for (ua, ga) in u.iter().zip(gr) {
        for i in 0..3 {
            for J in 0..3 {
                F[(i, J)] += ua[i] * ga[J];
            }
        }
    }
    let S = mat.second_piola(&F);
    (F, S)
}

/// Adds one Gauss point's internal force `w P ∇N_a` to every node's `f` (P = F S).
#[allow(non_snake_case)]
fn add_point_force(f: &mut [f64], gr: &[[f64; 3]], P: &Matrix3<f64>, w: f64) {
    for (a, ga) in gr.iter().enumerate() {
        let pa = P * Vector3::new(ga[0], ga[1], ga[2]);
        f[3 * a] += w * pa[0];
        f[3 * a + 1] += w * pa[1];
        f[3 * a + 2] += w * pa[2];
    }
}

/// Internal force and tangent of one element. `u` holds the nodal displacements;
/// `f` (length 3·npe) and `k` (row-major (3·npe)², index `(3a+i)·n + 3b+k`) are overwritten.
/// Returns false if a non-finite value appeared.
///
/// The tangent is formed as three matrix products (one per row component i):
/// `K[(a,i),(b,k)] = Σ_{q,J} ∇N_a^q_J · T^q[(i,J),(b,k)]` with
/// `T^q[(i,J),(b,k)] = w_q Σ_L C_iJkL ∇N_b^q_L` (the SVK elasticity `C_iJkL = λ F_iJ F_kL +
/// μ F_iL F_kJ + μ δ_JL (FFᵀ)_ik + S_JL δ_ik` contracted with one shape-function gradient).
/// The products run in `matrixmultiply`'s dgemm (AVX2/FMA picked at run time; the crate
/// is built for baseline x86-64), only for the block columns b ≥ a of each group of 8 rows;
/// the lower block triangle is mirrored from the upper one (the 3×3 diagonal blocks are
/// symmetric to round-off, as with the pairwise loop this replaced).
/// Measured (`probe_kernel_speed`, docs/mechanics.md): the HEX27 tangent about 2× faster
/// than the pairwise loop it replaced (kept in the tests as the reference), same values
/// to round-off.
#[allow(non_snake_case)]
pub(crate) fn element_force_tangent(
    mat: &Svk,
    npe: usize,
    geo: &ElementGeometry,
    u: &[[f64; 3]],
    f: &mut [f64],
    k: Option<&mut [f64]>,
) -> bool {
    let n = 3 * npe;
    f.iter_mut().for_each(|v| *v = 0.0);
    let nq = geo.wdet.len();
    let m3 = 3 * nq;
    let tangent = k.is_some();
    if !tangent {
        // residual only: no products, no thread-local buffers
        for q in 0..nq {
            let gr = &geo.grad[q * npe..(q + 1) * npe];
            let (F, S) = point_strain_stress(mat, u, gr);
            add_point_force(f, gr, &(F * S), geo.wdet[q]);
        }
        return f.iter().all(|v| v.is_finite());
    }
    TANGENT_SCRATCH.with(|cell| {
        let mut buf = cell.borrow_mut();
        let (dmat, tmat) = &mut *buf;
        // D[a][3q + J] = ∂N_a/∂X_J at point q; T[i][3q + J][3b + k]
        dmat.resize(npe * m3, 0.0);
        tmat.resize(3 * m3 * n, 0.0);
        for q in 0..nq {
            let gr = &geo.grad[q * npe..(q + 1) * npe];
            let w = geo.wdet[q];
            let (F, S) = point_strain_stress(mat, u, gr);
            add_point_force(f, gr, &(F * S), w);
            let (lam, mu) = (mat.lambda_mpa * w, mat.mu_mpa * w);
            let fft = F * F.transpose() * mu;
            let fm: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| F[(i, j)]));
            let sw: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| S[(i, j)] * w));
            for (a, d) in gr.iter().enumerate() {
                dmat[a * m3 + 3 * q..a * m3 + 3 * q + 3].copy_from_slice(d);
                // g = F d, sd = w S d
                let g: [f64; 3] =
                    std::array::from_fn(|i| fm[i][0] * d[0] + fm[i][1] * d[1] + fm[i][2] * d[2]);
                let sd: [f64; 3] =
                    std::array::from_fn(|i| sw[i][0] * d[0] + sw[i][1] * d[1] + sw[i][2] * d[2]);
                for i in 0..3 {
                    for J in 0..3 {
                        let row = (i * m3 + 3 * q + J) * n + 3 * a;
                        let t = &mut tmat[row..row + 3];
                        let lf = lam * fm[i][J];
                        let mg = mu * g[i];
                        for (kk, v) in t.iter_mut().enumerate() {
                            *v = lf * g[kk] + mg * fm[kk][J] + fft[(i, kk)] * d[J];
                        }
                        t[i] += sd[J];
                    }
                }
            }
        }
        if let Some(k) = k {
            // every entry is written below (the products with beta = 0 cover the blocks
            // b ≥ a, the mirror the rest), so `k` is not zeroed first
            let mut a0 = 0;
            while a0 < npe {
                let a1 = (a0 + 8).min(npe);
                for i in 0..3 {
                    // SAFETY: A is (a1−a0)×m3 inside `dmat` (row stride m3), B is
                    // m3×(n−3a0) inside `tmat` block i (row stride n), C is
                    // (a1−a0)×(n−3a0) inside `k` (row stride 3n, start (3a0+i)n + 3a0):
                    // all in bounds, C does not alias A or B.
                    unsafe {
                        matrixmultiply::dgemm(
                            a1 - a0,
                            m3,
                            n - 3 * a0,
                            1.0,
                            dmat.as_ptr().add(a0 * m3),
                            m3 as isize,
                            1,
                            tmat.as_ptr().add(i * m3 * n + 3 * a0),
                            n as isize,
                            1,
                            0.0,
                            k.as_mut_ptr().add((3 * a0 + i) * n + 3 * a0),
                            (3 * n) as isize,
                            1,
                        );
                    }
                }
                a0 = a1;
            }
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
    })
}

type TangentScratch = (Vec<f64>, Vec<f64>);

thread_local! {
    /// Per-thread buffers of the tangent products (`D` and `T` of `element_force_tangent`),
    /// kept between calls so the hot loop does not allocate.
    static TANGENT_SCRATCH: std::cell::RefCell<TangentScratch> =
        const { std::cell::RefCell::new((Vec::new(), Vec::new())) };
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
            let rule = HexRule::new(order, [order + 1; 3]);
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
            assert!(element_force_tangent(
                &mat,
                npe,
                &geo,
                &u,
                &mut f,
                Some(&mut k)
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
                element_force_tangent(&mat, npe, &geo, &up, &mut fp, None);
                element_force_tangent(&mat, npe, &geo, &um, &mut fm, None);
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

    /// The pairwise-loop kernel (b ≥ a per Gauss point, then mirrored), its
    /// tangent loop kept verbatim as the independent reference and the timing baseline of
    /// the dgemm form (F, S and the force by the same helpers as the kernel).
    /// Internal force and tangent of one element. `u` holds the nodal displacements;
    /// `f` (length 3·npe) and `k` (row-major (3·npe)², index `(3a+i)·n + 3b+k`) are overwritten.
    /// Returns false if a non-finite value appeared.
    #[allow(non_snake_case)]
    fn pairwise_force_tangent(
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
            let (F, S) = point_strain_stress(mat, u, gr);
            add_point_force(f, gr, &(F * S), w);
            if let Some(k) = k.as_deref_mut() {
                // g_a = F ∇N_a (scaled by λw and μw), s_a = w S ∇N_a
                let (lam, mu) = (mat.lambda_mpa * w, mat.mu_mpa * w);
                scratch.clear();
                for ga in gr.iter() {
                    let v = Vector3::new(ga[0], ga[1], ga[2]);
                    let fg = F * v;
                    let sv = S * v * w;
                    scratch.push([fg[0], fg[1], fg[2]]);
                    scratch.push([lam * fg[0], lam * fg[1], lam * fg[2]]);
                    scratch.push([sv[0], sv[1], sv[2]]);
                }
                let fft = F * F.transpose() * mu;
                let m = [
                    [fft[(0, 0)], fft[(0, 1)], fft[(0, 2)]],
                    [fft[(1, 0)], fft[(1, 1)], fft[(1, 2)]],
                    [fft[(2, 0)], fft[(2, 1)], fft[(2, 2)]],
                ];
                for a in 0..npe {
                    let ga = scratch[3 * a];
                    let la = scratch[3 * a + 1];
                    let ma = [mu * ga[0], mu * ga[1], mu * ga[2]];
                    let da = gr[a];
                    for b in a..npe {
                        let gb = scratch[3 * b];
                        let sb = scratch[3 * b + 2];
                        let db = gr[b];
                        let dot = da[0] * db[0] + da[1] * db[1] + da[2] * db[2];
                        let geo_term = da[0] * sb[0] + da[1] * sb[1] + da[2] * sb[2];
                        for i in 0..3 {
                            let base = (3 * a + i) * n + 3 * b;
                            let row = &mut k[base..base + 3];
                            for (kk, v) in row.iter_mut().enumerate() {
                                *v += la[i] * gb[kk] + dot * m[i][kk] + gb[i] * ma[kk];
                            }
                            row[i] += geo_term;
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

    /// The dgemm tangent equals the pairwise loop to round-off, HEX8 and HEX27, on a
    /// distorted element under a large displacement, and is symmetric.
    #[test]
    fn product_tangent_matches_pairwise_loop() {
        let mat = Svk::from_young_poisson(4.0, 0.3);
        for order in [1, 2] {
            let rule = HexRule::new(order, [order + 1; 3]);
            let geo = rule.geometry(&distorted_element(order)).unwrap();
            let npe = rule.npe;
            let u: Vec<[f64; 3]> = (0..npe)
                .map(|a| {
                    let t = a as f64;
                    [0.2 * (t * 0.7).sin(), 0.15 * (t * 1.3).cos(), 0.1 * t.sin()]
                })
                .collect();
            let n = 3 * npe;
            let (mut f, mut k) = (vec![0.0; n], vec![f64::NAN; n * n]);
            let mut scr = Vec::new();
            assert!(element_force_tangent(
                &mat,
                npe,
                &geo,
                &u,
                &mut f,
                Some(&mut k)
            ));
            let (mut f_ref, mut reference) = (vec![0.0; n], vec![0.0; n * n]);
            assert!(pairwise_force_tangent(
                &mat,
                npe,
                &geo,
                &u,
                &mut f_ref,
                Some(&mut reference),
                &mut scr
            ));
            assert_eq!(f, f_ref);
            let scale = reference.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let err = k
                .iter()
                .zip(&reference)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            assert!(err <= 1e-13 * scale, "order {order}: {err} vs {scale}");
            // off-diagonal blocks mirrored exactly, diagonal blocks symmetric to round-off
            for i in 0..n {
                for j in 0..n {
                    let d = (k[i * n + j] - k[j * n + i]).abs();
                    assert!(
                        d <= 1e-14 * scale,
                        "order {order}: asymmetry {d} at {i},{j}"
                    );
                    if i / 3 != j / 3 {
                        assert_eq!(k[i * n + j], k[j * n + i]);
                    }
                }
            }
        }
    }

    /// Timing probe of the HEX27 kernel (CPU time; not a timed test), checking that the two
    /// kernels timed give the same tangent.
    #[test]
    #[ignore]
    fn probe_kernel_speed() {
        let mat = Svk::from_young_poisson(4.0, 0.3);
        let rule = HexRule::new(2, [3; 3]);
        let x = distorted_element(2);
        let geo = rule.geometry(&x).unwrap();
        let u = vec![[0.01, 0.02, 0.03]; 27];
        let mut f = vec![0.0; 81];
        let mut k = vec![0.0; 81 * 81];
        let mut scr = Vec::new();
        let cpu = || {
            let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
            let f: Vec<String> = s
                .rsplit(')')
                .next()
                .unwrap_or("")
                .split_whitespace()
                .map(String::from)
                .collect();
            f.get(11).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0) / 100.0
        };
        let t = cpu();
        for _ in 0..2000 {
            element_force_tangent(&mat, 27, &geo, &u, &mut f, Some(&mut k));
        }
        let tk = (cpu() - t) / 2000.0;
        let t = cpu();
        for _ in 0..2000 {
            pairwise_force_tangent(&mat, 27, &geo, &u, &mut f, Some(&mut k), &mut scr);
        }
        let tp = (cpu() - t) / 2000.0;
        let t = cpu();
        for _ in 0..100000 {
            element_force_tangent(&mat, 27, &geo, &u, &mut f, None);
        }
        let tf = (cpu() - t) / 100000.0;
        // What was timed is the same tangent both ways (to round-off of its largest entry).
        let (mut f2, mut k2) = (vec![0.0; 81], vec![0.0; 81 * 81]);
        assert!(element_force_tangent(
            &mat,
            27,
            &geo,
            &u,
            &mut f,
            Some(&mut k)
        ));
        assert!(pairwise_force_tangent(
            &mat,
            27,
            &geo,
            &u,
            &mut f2,
            Some(&mut k2),
            &mut scr
        ));
        let scale = k.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let diff = k
            .iter()
            .zip(&k2)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(
            diff <= 1e-12 * scale,
            "dgemm − pairwise {diff:e} of {scale:e}"
        );
        eprintln!(
            "HEX27 tangent {:.1} µs (pairwise loop: {:.1} µs), residual {:.1} µs",
            tk * 1e6,
            tp * 1e6,
            tf * 1e6
        );
    }

    #[test]
    fn partition_of_unity_and_volume() {
        for order in [1, 2] {
            let (n, d) = hex_shape(order, [0.3, -0.2, 0.7]);
            assert!((n.iter().sum::<f64>() - 1.0).abs() < 1e-14);
            for k in 0..3 {
                assert!(d.iter().map(|g| g[k]).sum::<f64>().abs() < 1e-13);
            }
            let rule = HexRule::new(order, [order + 1; 3]);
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
