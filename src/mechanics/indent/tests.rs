//! Unit tests of `indent`.

use super::*;
use faer::Side;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};

/// The kept Cholesky plan (permuted triangle, identity ordering inside faer) solves
/// the symmetrized tangent: ‖K_sym x − b‖ / ‖b‖ checked with the full-pattern matrix
/// itself (not the factor), on `fast` (AMD kept) and `standard` (nested dissection
/// kept), and the solve with the kept factor gives the same x.
#[test]
fn cholesky_plan_solves_the_symmetrized_tangent() {
    for (preset, ordering) in [
        (MeshPreset::Fast, "amd"),
        (MeshPreset::Standard, "nested dissection"),
    ] {
        let scene = MechanicsScene {
            preset,
            ..MechanicsScene::default()
        };
        let mp = MeshParams::for_preset(preset, &scene);
        let mut m = IndentationModel::new(&scene, &mp, &NewtonParams::default(), &mut |_| {
            Control::Continue
        })
        .unwrap();
        assert_eq!(m.ws.factor_info().map(|f| f.0), Some(ordering));
        let n = m.model.n_u;
        let mut r = vec![0.0; n];
        let s = m.state.clone();
        assert!(m.ws.assemble(&m.model, &s, &mut r, true));
        let b: Vec<f64> = (0..n)
            .map(|i| ((i * 7919) % 1000) as f64 / 500.0 - 1.0)
            .collect();
        let mut x = b.clone();
        m.ws.solve(&mut x).unwrap();
        let (cp, ri, v) = m.ws.parts();
        // K_sym x with K_sym = (K + Kᵀ)/2 from the full pattern
        let mut kx = vec![0.0; n];
        for c in 0..n {
            for p in cp[c]..cp[c + 1] {
                kx[ri[p]] += 0.5 * v[p] * x[c];
                kx[c] += 0.5 * v[p] * x[ri[p]];
            }
        }
        // normwise backward error ‖K x − b‖∞ / (‖K‖∞ ‖x‖∞ + ‖b‖∞): ~1e-16 for a
        // stable solve of the right system, O(1) for a wrong permutation or triangle
        let mut row_sum = vec![0.0; n];
        for c in 0..n {
            for p in cp[c]..cp[c + 1] {
                row_sum[ri[p]] += 0.5 * v[p].abs();
                row_sum[c] += 0.5 * v[p].abs();
            }
        }
        let inf = |w: &[f64]| w.iter().fold(0.0f64, |m, a| m.max(a.abs()));
        let res: Vec<f64> = kx.iter().zip(&b).map(|(a, c)| a - c).collect();
        let eta = inf(&res) / (inf(&row_sum) * inf(&x) + inf(&b));
        assert!(eta < 1e-13, "{preset}: backward error {eta:.2e}");
        let mut y = b.clone();
        assert!(m.ws.solve_with_kept_factor(&mut y));
        assert!(x.iter().zip(&y).all(|(a, c)| a == c));
    }
}

/// The upper triangle (rows ≤ column) of the first `n` columns of a CSC matrix given as
/// (column pointers, row indices, values): what the probes hand to faer's LLᵀ.
fn upper_triangle(
    n: usize,
    (cp, ri, v): (&[usize], &[usize], &[f64]),
) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
    let mut col_ptr = vec![0usize];
    let mut rows = Vec::new();
    let mut vals = Vec::new();
    for c in 0..n {
        for p in cp[c]..cp[c + 1] {
            if ri[p] <= c {
                rows.push(ri[p]);
                vals.push(v[p]);
            }
        }
        col_ptr.push(rows.len());
    }
    (col_ptr, rows, vals)
}

/// Measurement probe of the two-thread factorization (docs/mechanics.md, "Two threads
/// along the elimination tree"): numeric factorization + solve of the pressurized
/// tangent, 40 repetitions, with faer's sequential factorization and with the tree
/// schedule, on `fast` and `standard` (`NewtonParams::factorization`); the two schedules'
/// solutions agree to 1e-9 of the solution's size (ignored: the timing is the point):
/// `cargo test --release --lib probe_tree_factor -- --ignored --nocapture`
#[test]
#[ignore]
fn probe_tree_factor() {
    for preset in [MeshPreset::Fast, MeshPreset::Standard] {
        let mut sequential: Option<Vec<f64>> = None;
        for mode in [
            crate::mechanics::Factorization::Sequential,
            crate::mechanics::Factorization::Tree,
        ] {
            let params = NewtonParams {
                factorization: mode,
                ..NewtonParams::default()
            };
            let scene = MechanicsScene {
                preset,
                ..MechanicsScene::default()
            };
            let mp = MeshParams::for_preset(preset, &scene);
            let mut m =
                IndentationModel::new(&scene, &mp, &params, &mut |_| Control::Continue).unwrap();
            let n = m.model.n_u;
            let mut r = vec![0.0; n];
            let s = m.state.clone();
            assert!(m.ws.assemble(&m.model, &s, &mut r, true));
            let mut ms = Vec::new();
            let mut solution = None;
            for _ in 0..40 {
                let mut x: Vec<f64> = (0..n)
                    .map(|i| ((i * 7919) % 1000) as f64 / 500.0 - 1.0)
                    .collect();
                let t = Instant::now();
                m.ws.solve(&mut x).unwrap();
                ms.push(t.elapsed().as_secs_f64() * 1e3);
                solution.get_or_insert(x);
            }
            let x = solution.unwrap();
            match &sequential {
                None => sequential = Some(x),
                Some(xs) => {
                    let (diff, size) = max_diff(xs, &x);
                    eprintln!("{preset}: tree − sequential {diff:.2e} (solution size {size:.2e})");
                    assert!(diff <= 1e-9 * size, "{preset}: {diff:e} of {size:e}");
                }
            }
            ms.sort_by(f64::total_cmp);
            eprintln!(
                "{preset} {mode:?}: {:?}, {:?} Mflop per thread: factor + solve median {:.2} ms \
                 (min {:.2})",
                m.ws.factor_info(),
                m.ws.factor_flops_per_thread().map(|f| (f * 1e-6).round()),
                ms[20],
                ms[0]
            );
        }
    }
}

/// Measurement probe of the sparse Cholesky (docs/mechanics.md, "Sparse
/// factorization"): for `fast` and `standard`, the symbolic structure (simplicial or
/// supernodal, nnz(L), supernode widths, flops) and the numeric factorization and
/// solve times with faer's AMD and with the shell's nested dissection, sequential and
/// on two threads; every ordering and schedule solves to 1e-9 of the solution's size.
/// `cargo test --release --lib probe_factorization -- --ignored
/// --nocapture`
#[test]
#[ignore]
fn probe_factorization() {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::perm::PermRef;
    use faer::sparse::linalg::cholesky::{
        CholeskySymbolicParams, LltRef, SymbolicCholeskyRaw, SymmetricOrdering,
        factorize_symbolic_cholesky,
    };
    use faer::{Conj, Par};
    let cpu = crate::predict::speed::cpu_time_s;
    for preset in [MeshPreset::Fast, MeshPreset::Standard] {
        let scene = MechanicsScene {
            preset,
            ..MechanicsScene::default()
        };
        let mp = MeshParams::for_preset(preset, &scene);
        let mut m = IndentationModel::new(&scene, &mp, &NewtonParams::default(), &mut |_| {
            Control::Continue
        })
        .unwrap();
        let n = m.model.n_u;
        let mut r = vec![0.0; n];
        let s = m.state.clone();
        m.ws.assemble(&m.model, &s, &mut r, true);
        let (col_ptr, rows, vals) = upper_triangle(n, m.ws.parts());
        let a = SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &rows);
        let amat = SparseColMatRef::new(a, &vals);
        eprintln!(
            "{preset}: n = {n}, nnz(A upper) = {}, mesh {}×{}×{} nodes",
            rows.len(),
            m.model.mesh.n_r,
            m.model.mesh.n_phi,
            m.model.mesh.n_y
        );
        let nd =
            crate::mechanics::ordering::nested_dissection(&m.model.mesh, &m.model.dof, n).unwrap();
        let mut inv = vec![0usize; n];
        for (k, &e) in nd.iter().enumerate() {
            inv[e] = k;
        }
        let natural: Vec<usize> = (0..n).collect();
        let mut first: Option<Vec<f64>> = None;
        for (name, perm) in [
            ("amd", None),
            ("nd", Some((&nd, &inv))),
            ("natural", Some((&natural, &natural))),
        ] {
            let t = Instant::now();
            let ord = match perm {
                None => SymmetricOrdering::Amd,
                Some((f, i)) => SymmetricOrdering::Custom(PermRef::new_checked(f, i, n)),
            };
            let sym =
                factorize_symbolic_cholesky(a, Side::Upper, ord, CholeskySymbolicParams::default())
                    .unwrap();
            let t_sym = t.elapsed().as_secs_f64();
            let (kind, nsup, maxw, flops) = match sym.raw() {
                SymbolicCholeskyRaw::Supernodal(sn) => {
                    let b = sn.supernode_begin();
                    let e = sn.supernode_end();
                    let cpr = sn.col_ptr_for_row_idx();
                    let mut maxw = 0;
                    let mut flops = 0.0;
                    for k in 0..sn.n_supernodes() {
                        let w = e[k] - b[k];
                        let below = cpr[k + 1] - cpr[k];
                        maxw = maxw.max(w);
                        for j in 0..w {
                            let c = (w - j + below) as f64;
                            flops += c * c;
                        }
                    }
                    ("supernodal", sn.n_supernodes(), maxw, flops)
                }
                SymbolicCholeskyRaw::Simplicial(_) => ("simplicial", 0, 0, 0.0),
            };
            let mut l = vec![0.0f64; sym.len_val()];
            for (pname, par) in [("seq", Par::Seq), ("rayon2", Par::rayon(2))] {
                let reps = 10;
                let mut mem = MemBuffer::new(
                    sym.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
                );
                let (t, c) = (Instant::now(), cpu());
                for _ in 0..reps {
                    sym.factorize_numeric_llt::<f64>(
                        &mut l,
                        amat,
                        Side::Upper,
                        Default::default(),
                        par,
                        MemStack::new(&mut mem),
                        Default::default(),
                    )
                    .unwrap();
                }
                let (tf, cf) = (
                    t.elapsed().as_secs_f64() / reps as f64,
                    (cpu() - c) / reps as f64,
                );
                let llt = LltRef::new(&sym, &l);
                let mut x = r.clone();
                let mut smem = MemBuffer::new(sym.solve_in_place_scratch::<f64>(1, par));
                let t = Instant::now();
                for _ in 0..reps {
                    x.copy_from_slice(&r);
                    llt.solve_in_place_with_conj(
                        Conj::No,
                        faer::MatMut::from_column_major_slice_mut(&mut x, n, 1),
                        par,
                        MemStack::new(&mut smem),
                    );
                }
                let ts = t.elapsed().as_secs_f64() / reps as f64;
                match &first {
                    None => first = Some(x.clone()),
                    Some(x0) => {
                        let (diff, size) = max_diff(x0, &x);
                        assert!(
                            diff <= 1e-9 * size,
                            "{preset} {name} {pname}: {diff:e} from amd seq (size {size:e})"
                        );
                    }
                }
                eprintln!(
                    "  {name:7} {pname:6} {kind} {nsup} supernodes (widest {maxw}), len(L) {:.3e}, \
                     flops {:.3e}, symbolic {:.1} ms, factor {:.2} ms wall / {:.2} ms cpu ({:.2} GFlop/s), solve {:.3} ms",
                    sym.len_val() as f64,
                    flops,
                    t_sym * 1e3,
                    tf * 1e3,
                    cf * 1e3,
                    flops / tf * 1e-9,
                    ts * 1e3
                );
            }
        }
        eprintln!("  kept by the workspace: {:?}", m.ws.factor_info());
        let reps = 10;
        // Wall and CPU time per repetition of `f`, printed under `label`.
        let timed = |label: &str, f: &mut dyn FnMut()| {
            let (t, c) = (Instant::now(), cpu());
            for _ in 0..reps {
                f();
            }
            eprintln!(
                "  {label}: {:.2} ms wall / {:.2} ms cpu",
                t.elapsed().as_secs_f64() / reps as f64 * 1e3,
                (cpu() - c) / reps as f64 * 1e3
            );
        };
        timed("tangent assembly", &mut || {
            m.ws.assemble(&m.model, &s, &mut r, true);
        });
        timed("residual assembly", &mut || {
            m.ws.assemble(&m.model, &s, &mut r, false);
        });
        // the production path (Workspace::solve): symmetrize, factor, solve
        timed("workspace solve (factor + solve)", &mut || {
            let mut x = r.clone();
            m.ws.solve(&mut x).unwrap();
        });
    }
}

/// Largest |a − b| and largest |a| of two solutions.
fn max_diff(a: &[f64], b: &[f64]) -> (f64, f64) {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).fold((0.0f64, 0.0f64), |(d, s), (x, y)| {
        (d.max((x - y).abs()), s.max(x.abs()))
    })
}
