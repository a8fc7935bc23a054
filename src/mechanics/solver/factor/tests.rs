//! Unit tests of `factor`.

use super::super::Workspace;
use super::super::testing::{dense, dense_solve, mul, rel_diff, tube, wobble};
use super::*;

/// A deformed, pressurized tube's workspace with its tangent assembled.
fn assembled(symmetric: bool) -> (Model, Workspace) {
    let mut m = tube(2, 0.02, false);
    m.symmetric = symmetric;
    let mut ws = Workspace::new(&m).expect("workspace");
    let mut s = m.zero_state();
    s.u = wobble(&m, 0.05);
    let mut r = vec![0.0; m.n_u];
    assert!(ws.assemble(&m, &s, &mut r, true));
    (m, ws)
}

fn rhs(n: usize) -> Vec<f64> {
    (0..n).map(|i| ((i * 37 % 11) as f64 - 5.0) * 0.1).collect()
}

/// `(K + Kᵀ)/2 + μ |diag K|` as a dense matrix.
fn symmetrized(ws: &Workspace, mu: f64) -> Vec<f64> {
    let n = ws.n();
    let (cp, ri, v) = ws.parts();
    let k = dense(n, cp, ri, v);
    let mut a = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            a[i * n + j] = 0.5 * (k[i * n + j] + k[j * n + i]);
        }
        a[i * n + i] += mu * a[i * n + i].abs();
    }
    a
}

#[test]
fn permuted_triangle_holds_each_entry_of_p_k_pt_once() {
    let m = tube(2, 0.0, false);
    let p = Pattern::new(&m).expect("pattern");
    let n = p.n;
    let perm: Vec<usize> = (0..n).map(|k| (k * 7 + 3) % n).collect();
    assert!(!n.is_multiple_of(7), "7 must be coprime to n = {n}");
    let mut inv = vec![0; n];
    for (k, &e) in perm.iter().enumerate() {
        inv[e] = k;
    }
    let col_of = |q: usize| p.col_ptr.partition_point(|&c| c <= q) - 1;
    for upper in [false, true] {
        let (cp, ri, src, diag) =
            permuted_triangle(upper, &perm, &p.col_ptr, &p.row_idx, &p.transpose);
        assert_eq!(ri.len(), (p.nnz() + n) / 2);
        for c in 0..n {
            let rows = &ri[cp[c]..cp[c + 1]];
            assert!(rows.windows(2).all(|w| w[0] < w[1]), "sorted rows");
            assert_eq!(ri[diag[c]], c);
            for (k, &r) in rows.iter().enumerate() {
                assert!(if upper { r <= c } else { r >= c });
                let (q, t) = src[cp[c] + k];
                let (q, t) = (q as usize, t as usize);
                assert_eq!(p.transpose[q], t);
                let mut got = [inv[p.row_idx[q]], inv[col_of(q)]];
                got.sort_unstable();
                assert_eq!(got, [r.min(c), r.max(c)]);
            }
        }
    }
}

/// Cholesky solves the symmetrized tangent; the kept factor solves it again.
#[test]
fn cholesky_solves_the_symmetrized_tangent() {
    let (_, mut ws) = assembled(true);
    let n = ws.n();
    let b = rhs(n);
    let mut x = b.clone();
    ws.solve(&mut x).expect("positive definite");
    let reference = dense_solve(symmetrized(&ws, 0.0), b.clone());
    assert!(
        rel_diff(&x, &reference) < 1e-10,
        "{:.2e}",
        rel_diff(&x, &reference)
    );
    let mut again = b;
    assert!(ws.solve_with_kept_factor(&mut again));
    assert!(
        again
            .iter()
            .zip(&x)
            .all(|(a, b)| a.to_bits() == b.to_bits())
    );
    assert_eq!(ws.lu_fallbacks(), 0);
}

/// A model marked non-symmetric is solved by LU of the full tangent.
#[test]
fn lu_solves_the_full_tangent() {
    let (_, mut ws) = assembled(false);
    let n = ws.n();
    let b = rhs(n);
    let mut x = b.clone();
    ws.solve(&mut x).expect("LU");
    let (cp, ri, v) = ws.parts();
    let k = dense(n, cp, ri, v);
    let back = mul(&k, &x);
    assert!(rel_diff(&back, &b) < 1e-10, "{:.2e}", rel_diff(&back, &b));
    assert!(ws.factor_info().is_none());
}

/// A negative definite tangent: the shift search raises μ until `K + μ D` factors,
/// and the step solves the shifted system; without a shift it goes to LU.
#[test]
fn an_indefinite_tangent_is_shifted_until_cholesky_succeeds() {
    let (_, mut ws) = assembled(true);
    ws.values.iter_mut().for_each(|v| *v = -*v);
    let n = ws.n();
    let b = rhs(n);
    let mut x = b.clone();
    let mut mu = 0.0;
    ws.solve_shifted(&mut x, &mut mu, 40).expect("a shift");
    // the search starts at 1e-8 and multiplies by 10: μ is a power of ten above 1
    let exponent = mu.log10();
    assert!(
        mu > 1.0 && (exponent - exponent.round()).abs() < 1e-9,
        "μ = {mu}"
    );
    let a = symmetrized(&ws, mu);
    assert!(rel_diff(&mul(&a, &x), &b) < 1e-10);
    assert_eq!((ws.lu_fallbacks(), ws.regularized()), (1, 1));
    // not positive definite at a ten times smaller shift
    let mut y = b.clone();
    let mut small = mu / 10.0;
    ws.solve_shifted(&mut y, &mut small, 1)
        .expect_err("one try at μ / 10");
    // no shift: LU of the full (negated) tangent
    let mut z = b.clone();
    ws.solve(&mut z).expect("LU");
    assert_eq!(ws.lu_fallbacks(), 3);
}

/// A NaN in the tangent: no shift helps, and the error says so with the last pivot.
#[test]
fn a_non_finite_tangent_fails_the_shift_search() {
    let (_, mut ws) = assembled(true);
    ws.values[0] = f64::NAN;
    let mut x = rhs(ws.n());
    let mut mu = 0.0;
    match ws.solve_shifted(&mut x, &mut mu, 5) {
        Err(FactorError::NoShift { last_shift, last }) => {
            assert!((last_shift - 1e-4).abs() < 1e-12 * 1e-4, "{last_shift}");
            assert!(last.is_some());
        }
        other => panic!("expected NoShift, got {other:?}"),
    }
}
