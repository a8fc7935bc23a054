//! Factorization of the tangent: the symbolic analyses made once per mesh
//! ([`CholeskyPlan`]: fill-reducing ordering chosen between AMD and nested dissection,
//! the permuted triangle, the two-thread tree schedule; [`LuPlan`]), and [`Factors`], which
//! solves `K x = b` by Cholesky of the symmetrized tangent, by Cholesky of a shifted
//! `K + μ D` where `K` is indefinite, or by LU, and keeps the last numeric factor for
//! reuse (modified Newton).
//!
//! Over 800 lines with its tests (about 200: every solve path checked against a dense
//! solve); the code itself is about 630.

use std::time::Instant;

use faer::Side;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltError;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::linalg::lu::{
    LuRef, LuSymbolicParams, NumericLu, SymbolicLu, factorize_symbolic_lu,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, Par};

use super::super::tree_llt::{LowerCsc, PivotFailure, TreeLlt};
use super::model::Model;
use super::pattern::Pattern;
use super::report::{SolveError, TimeSplit};

/// Why the tangent system could not be solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub(crate) enum FactorError {
    /// No shift `K + μ D` factored by Cholesky.
    #[error(
        "no positive definite shift K + μ·|diag K| of the tangent found (up to μ = {last_shift:.1e}{})",
        last.map_or(String::new(), |p| format!("; at that shift {p}"))
    )]
    NoShift {
        /// The largest shift tried (relative to the diagonal).
        last_shift: f64,
        /// Where the factorization of `K + μ D` failed at that shift.
        last: Option<PivotFailure>,
    },
    /// faer's sparse LU (symbolic or numeric) failed.
    #[error("sparse LU failed: {0}")]
    Lu(String),
    /// The factorization succeeded but the solution has NaN or infinite entries (a
    /// singular tangent).
    #[error("singular tangent: the solution is not finite")]
    NonFiniteSolution,
}

/// A numeric factorization kept for reuse (modified Newton).
enum NumericFactor {
    /// The Cholesky factor in `Factors::l_values`.
    Llt,
    /// The LU factor in `Factors::lu`.
    Lu,
}

/// The symbolic Cholesky factorization of the symmetrized tangent, made once per mesh,
/// with the numeric scratch kept between factorizations.
///
/// Measured (docs/mechanics.md, "Sparse factorization"; `probe_factorization`): faer's
/// supernodal numeric factorization of the `fast` tangent takes ~4–5 ms of CPU, but the
/// high-level `Llt::try_new_with_symbolic` + `solve_in_place` path took ~25 ms of CPU per
/// call (fresh factor and scratch allocations each call, the global rayon parallelism on
/// small supernodes, and a permuted copy of the matrix made inside every numeric
/// factorization). So the fill-reducing permutation is applied once to the pattern: the
/// symmetrized tangent is written straight into one triangle of `P K Pᵀ`, which is
/// factored with the identity ordering, with the buffers allocated once.
struct CholeskyPlan {
    /// Symbolic factorization of the permuted lower triangle (identity ordering).
    symbolic: SymbolicCholesky<usize>,
    /// `perm[k]`: the equation eliminated k-th.
    perm: Vec<usize>,
    /// Which triangle of `P K Pᵀ` is stored (the one faer's numeric factorization reads).
    side: Side,
    /// That triangle of `P K Pᵀ` (CSC, rows sorted) and its values.
    lo_col_ptr: Vec<usize>,
    lo_row_idx: Vec<usize>,
    lo_values: Vec<f64>,
    /// For each lower entry, the tangent's entry and its transpose (full pattern).
    lo_src: Vec<(u32, u32)>,
    /// Position of each diagonal entry in `lo_values`.
    lo_diag: Vec<usize>,
    /// Permuted right-hand side.
    tmp: Vec<f64>,
    /// Parallelism of the numeric factorization.
    par: Par,
    factor_stack: MemBuffer,
    solve_stack: MemBuffer,
    /// Estimated flops of one numeric factorization (Σ column count²).
    flops: f64,
    /// Which fill-reducing ordering was kept ("amd" or "nested dissection").
    ordering: &'static str,
    /// The two-thread schedule of the supernodal factorization (None: faer's own
    /// numeric factorization with `par`).
    tree: Option<TreeLlt>,
}

/// The lower (or, with `upper`, the upper) triangle of `P K Pᵀ` for the forward
/// permutation `perm`: CSC arrays, the source (entry, transposed entry) of each stored
/// entry in the full pattern, diagonal positions.
// The entry positions p are data here (stored as sources), not just indices.
#[allow(clippy::type_complexity, clippy::needless_range_loop)]
fn permuted_triangle(
    upper: bool,
    perm: &[usize],
    col_ptr: &[usize],
    row_idx: &[usize],
    transpose: &[usize],
) -> (Vec<usize>, Vec<usize>, Vec<(u32, u32)>, Vec<usize>) {
    let n = perm.len();
    let mut inv = vec![0usize; n];
    for (k, &e) in perm.iter().enumerate() {
        inv[e] = k;
    }
    // bucket the entries on or above the diagonal by new column, then sort each column
    let mut cp = vec![0usize; n + 1];
    let place = |row: usize, col: usize| {
        let (a, b) = (inv[row], inv[col]);
        if upper {
            (a.max(b), a.min(b))
        } else {
            (a.min(b), a.max(b))
        }
    };
    for col in 0..n {
        for p in col_ptr[col]..col_ptr[col + 1] {
            if row_idx[p] <= col {
                cp[place(row_idx[p], col).0 + 1] += 1;
            }
        }
    }
    for c in 0..n {
        cp[c + 1] += cp[c];
    }
    let mut next = cp.clone();
    let mut ent = vec![(0usize, 0usize); cp[n]];
    for col in 0..n {
        for p in col_ptr[col]..col_ptr[col + 1] {
            if row_idx[p] <= col {
                let (c, r) = place(row_idx[p], col);
                ent[next[c]] = (r, p);
                next[c] += 1;
            }
        }
    }
    let mut ri = Vec::with_capacity(ent.len());
    let mut src = Vec::with_capacity(ent.len());
    let mut diag = vec![0usize; n];
    for c in 0..n {
        let col = &mut ent[cp[c]..cp[c + 1]];
        col.sort_unstable();
        for (k, &(r, p)) in col.iter().enumerate() {
            ri.push(r);
            src.push((p as u32, transpose[p] as u32));
            if r == c {
                diag[c] = cp[c] + k;
            }
        }
    }
    (cp, ri, src, diag)
}

impl CholeskyPlan {
    /// Symbolic analysis: faer's AMD and the shell's nested dissection
    /// ([`super::super::ordering`]) are both analysed and the one with the fewer flops is kept.
    fn new(
        model: &Model,
        upper: SymbolicSparseColMatRef<'_, usize>,
        col_ptr: &[usize],
        row_idx: &[usize],
        transpose: &[usize],
    ) -> Result<Self, String> {
        let n = upper.nrows();
        let err = |e: faer::sparse::FaerError| format!("{e:?}");
        let amd = factorize_symbolic_cholesky(
            upper,
            Side::Upper,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams::default(),
        )
        .map_err(err)?;
        let amd_perm: Vec<usize> = match amd.perm() {
            Some(p) => p.arrays().0.to_vec(),
            None => (0..n).collect(),
        };
        let mut candidates = vec![(amd_perm, "amd")];
        if let Some(nd) = super::super::ordering::nested_dissection(&model.mesh, &model.dof, n) {
            candidates.push((nd, "nested dissection"));
        }
        let mode = factor_mode(model);
        let mut best: Option<(f64, SymbolicCholesky<usize>, Vec<usize>, &'static str)> = None;
        let mut best_tree: Option<TreeLlt> = None;
        for (perm, name) in candidates {
            // faer's symbolic analysis with the identity ordering reads the upper triangle
            let (cp, ri, _, _) = permuted_triangle(true, &perm, col_ptr, row_idx, transpose);
            let pat = SymbolicSparseColMatRef::new_checked(n, n, &cp, None, &ri);
            let sym = factorize_symbolic_cholesky(
                pat,
                Side::Upper,
                SymmetricOrdering::Identity,
                CholeskySymbolicParams::default(),
            )
            .map_err(err)?;
            // the time of one factorization: flops of one thread on the two-thread
            // schedule, else all flops
            let tree = match (mode, sym.raw()) {
                (FactorMode::Tree, SymbolicCholeskyRaw::Supernodal(sn)) => Some(TreeLlt::new(sn)?),
                _ => None,
            };
            let f = tree
                .as_ref()
                .map_or_else(|| cholesky_flops(&sym), |t| t.parallel_flops());
            if best.as_ref().is_none_or(|b| f < b.0) {
                best = Some((f, sym, perm, name));
                best_tree = tree;
            }
        }
        let (_, symbolic, perm, ordering) = best.ok_or("no ordering")?;
        let flops = cholesky_flops(&symbolic);
        let tree = best_tree;
        // the numeric factorization works on the lower triangle (supernodal) or the upper
        // one (simplicial): the values are stored on that side, so faer copies nothing
        let side = match symbolic.raw() {
            SymbolicCholeskyRaw::Supernodal(_) => Side::Lower,
            SymbolicCholeskyRaw::Simplicial(_) => Side::Upper,
        };
        let (lo_col_ptr, lo_row_idx, lo_src, lo_diag) =
            permuted_triangle(side == Side::Upper, &perm, col_ptr, row_idx, transpose);
        let par = factor_parallelism(mode, flops);
        let factor_stack = MemBuffer::try_new(
            symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
        )
        .map_err(|e| format!("{e:?}"))?;
        let solve_stack = MemBuffer::try_new(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq))
            .map_err(|e| format!("{e:?}"))?;
        Ok(CholeskyPlan {
            lo_values: vec![0.0; lo_row_idx.len()],
            side,
            lo_col_ptr,
            lo_row_idx,
            lo_src,
            lo_diag,
            tmp: vec![0.0; n],
            symbolic,
            perm,
            par,
            factor_stack,
            solve_stack,
            flops,
            ordering,
            tree,
        })
    }

    /// Writes the symmetrized tangent `(K + Kᵀ)/2` of the full-pattern `values`, shifted
    /// by `μ |diag|`, into the permuted lower triangle.
    fn load(&mut self, values: &[f64], mu: f64) {
        for (v, &(p, t)) in self.lo_values.iter_mut().zip(&self.lo_src) {
            *v = 0.5 * (values[p as usize] + values[t as usize]);
        }
        if mu > 0.0 {
            for &d in &self.lo_diag {
                self.lo_values[d] += mu * self.lo_values[d].abs();
            }
        }
    }

    /// Numeric factorization of the loaded matrix into `l`; fails where a pivot is not
    /// positive (the tangent is not positive definite), naming it.
    fn factor(&mut self, l: &mut [f64]) -> Result<(), PivotFailure> {
        let n = self.perm.len();
        // SAFETY: the pattern was validated by `new_checked` when the plan was made and
        // is never modified.
        if let Some(tree) = self.tree.as_mut() {
            return tree.factor(
                LowerCsc {
                    col_ptr: &self.lo_col_ptr,
                    row_idx: &self.lo_row_idx,
                    values: &self.lo_values,
                },
                l,
            );
        }
        let pat = unsafe {
            SymbolicSparseColMatRef::new_unchecked(n, n, &self.lo_col_ptr, None, &self.lo_row_idx)
        };
        self.symbolic
            .factorize_numeric_llt::<f64>(
                l,
                SparseColMatRef::new(pat, &self.lo_values),
                self.side,
                Default::default(),
                self.par,
                MemStack::new(&mut self.factor_stack),
                Default::default(),
            )
            .map(|_| ())
            .map_err(|e| match e {
                LltError::NonPositivePivot { index } => PivotFailure {
                    column: index,
                    non_finite: false,
                },
            })
    }

    /// Solves with the factor `l` in place (permute, two triangular solves, permute back;
    /// sequential: on these sizes the solves are shorter than a thread wake-up).
    fn solve(&mut self, l: &[f64], rhs: &mut [f64]) {
        for (t, &e) in self.tmp.iter_mut().zip(&self.perm) {
            *t = rhs[e];
        }
        let n = rhs.len();
        LltRef::new(&self.symbolic, l).solve_in_place_with_conj(
            Conj::No,
            faer::MatMut::from_column_major_slice_mut(&mut self.tmp, n, 1),
            Par::Seq,
            MemStack::new(&mut self.solve_stack),
        );
        for (t, &e) in self.tmp.iter().zip(&self.perm) {
            rhs[e] = *t;
        }
    }
}

/// Sparse LU of the full (non-symmetric) tangent, for the ring slice: symbolic analysis
/// once, numeric factor and scratch kept, sequential (the ring has ~450 equations; the
/// global rayon parallelism and fresh buffers of faer's high-level `Lu` cost more than
/// the factorization). `NewtonParams::lu_variant` forces faer's variant (for
/// measurements; by default faer chooses by its flop ratio).
struct LuPlan {
    symbolic: SymbolicLu<usize>,
    numeric: NumericLu<usize, f64>,
    factor_stack: MemBuffer,
    solve_stack: MemBuffer,
}

impl LuPlan {
    fn new(
        full: SymbolicSparseColMatRef<'_, usize>,
        variant: super::newton::LuVariant,
    ) -> Result<Self, String> {
        let threshold = match variant {
            super::newton::LuVariant::Supernodal => SupernodalThreshold::FORCE_SUPERNODAL,
            super::newton::LuVariant::Simplicial => SupernodalThreshold::FORCE_SIMPLICIAL,
            super::newton::LuVariant::Auto => SupernodalThreshold::AUTO,
        };
        let symbolic = factorize_symbolic_lu(
            full,
            LuSymbolicParams {
                supernodal_flop_ratio_threshold: threshold,
                ..Default::default()
            },
        )
        .map_err(|e| format!("{e:?}"))?;
        let factor_stack = MemBuffer::try_new(
            symbolic.factorize_numeric_lu_scratch::<f64>(Par::Seq, Default::default()),
        )
        .map_err(|e| format!("{e:?}"))?;
        let solve_stack = MemBuffer::try_new(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq))
            .map_err(|e| format!("{e:?}"))?;
        Ok(LuPlan {
            symbolic,
            numeric: NumericLu::new(),
            factor_stack,
            solve_stack,
        })
    }

    fn factor(&mut self, mat: SparseColMatRef<'_, usize, f64>) -> Result<(), String> {
        self.symbolic
            .factorize_numeric_lu::<f64>(
                &mut self.numeric,
                mat,
                Par::Seq,
                MemStack::new(&mut self.factor_stack),
                Default::default(),
            )
            .map(|_| ())
            .map_err(|e| format!("{e:?}"))
    }

    fn solve(&mut self, rhs: &mut [f64]) {
        let n = rhs.len();
        LuRef::new_unchecked(&self.symbolic, &self.numeric).solve_in_place_with_conj(
            Conj::No,
            faer::MatMut::from_column_major_slice_mut(rhs, n, 1),
            Par::Seq,
            MemStack::new(&mut self.solve_stack),
        );
    }
}

/// Flops of one numeric Cholesky factorization, Σ over columns of (entries below and on
/// the diagonal)²; for a simplicial structure, n × (nnz(L)/n)² as an estimate.
fn cholesky_flops(s: &SymbolicCholesky<usize>) -> f64 {
    match s.raw() {
        SymbolicCholeskyRaw::Supernodal(sn) => {
            let (b, e, cp) = (
                sn.supernode_begin(),
                sn.supernode_end(),
                sn.col_ptr_for_row_idx(),
            );
            let mut flops = 0.0;
            for k in 0..sn.n_supernodes() {
                let w = e[k] - b[k];
                let below = cp[k + 1] - cp[k];
                for j in 0..w {
                    let c = (w - j + below) as f64;
                    flops += c * c;
                }
            }
            flops
        }
        SymbolicCholeskyRaw::Simplicial(_) => {
            let n = s.nrows().max(1) as f64;
            let c = s.len_val() as f64 / n;
            n * c * c
        }
    }
}

/// How the numeric Cholesky factorization runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum FactorMode {
    /// Two threads along the elimination tree ([`TreeLlt`]), the default where the rayon
    /// pool has at least two threads.
    Tree,
    /// faer's numeric factorization, sequential.
    Seq,
    /// faer's numeric factorization with the rayon pool inside its dense kernels.
    Rayon,
}

/// The factorization mode `model` asks for ([`super::newton::Factorization`]).
fn factor_mode(model: &Model) -> FactorMode {
    use super::newton::Factorization;
    match model.factorization {
        Factorization::Sequential => FactorMode::Seq,
        Factorization::Rayon => FactorMode::Rayon,
        Factorization::Tree => FactorMode::Tree,
        Factorization::Auto if rayon::current_num_threads() >= 2 => FactorMode::Tree,
        Factorization::Auto => FactorMode::Seq,
    }
}

/// Parallelism inside faer's numeric factorization (where the tree schedule is not
/// used): sequential below 1e9 flops (the `fast` and `standard` tangents, 4e7 and 3e8:
/// their supernodes are too small for two threads to pay, docs/mechanics.md), the
/// global rayon pool above or with `FactorMode::Rayon`.
fn factor_parallelism(mode: FactorMode, flops: f64) -> Par {
    match mode {
        FactorMode::Rayon => Par::rayon(0),
        _ if flops > 1e9 => Par::rayon(0),
        _ => Par::Seq,
    }
}

/// The smallest shift the search for a positive definite `K + μ D` starts from.
const MIN_SHIFT: f64 = 1e-8;

/// The factorizations of one model's tangent and the last numeric factor.
pub(super) struct Factors {
    /// The symbolic Cholesky (ordering chosen once per mesh) and its scratch buffers.
    chol: Option<CholeskyPlan>,
    /// Values of the last numeric Cholesky factor (valid while `kept` is `Llt`).
    l_values: Vec<f64>,
    /// Whether the model is symmetric (Cholesky first) or solved by LU only.
    symmetric: bool,
    /// The symbolic LU, made on first use where the model is symmetric.
    lu: Option<LuPlan>,
    /// faer's LU variant of that symbolic LU (the model's).
    lu_variant: super::newton::LuVariant,
    /// The last numeric factorization; `None` after a new tangent is assembled.
    kept: Option<NumericFactor>,
    /// Factorizations whose tangent was not positive definite (Cholesky failed): solved
    /// by LU, or by Cholesky of a shifted tangent.
    pub lu_fallbacks: usize,
    /// Of those, how many were solved with a shifted (regularized) tangent.
    pub regularized: usize,
}

impl Factors {
    /// The symbolic analysis of `pattern`: Cholesky where `model.symmetric`, else LU.
    pub fn new(model: &Model, pattern: &Pattern) -> Result<Factors, SolveError> {
        let mut f = Factors {
            chol: None,
            l_values: Vec::new(),
            symmetric: model.symmetric,
            lu: None,
            lu_variant: model.lu_variant,
            kept: None,
            lu_fallbacks: 0,
            regularized: 0,
        };
        if f.symmetric {
            let plan = CholeskyPlan::new(
                model,
                pattern.upper_ref(),
                &pattern.col_ptr,
                &pattern.row_idx,
                &pattern.transpose,
            )
            .map_err(|message| SolveError::Setup {
                factorization: "Cholesky",
                message,
            })?;
            f.l_values = vec![0.0; plan.symbolic.len_val()];
            f.chol = Some(plan);
        } else {
            f.lu = Some(
                LuPlan::new(pattern.full_ref(), model.lu_variant).map_err(|message| {
                    SolveError::Setup {
                        factorization: "LU",
                        message,
                    }
                })?,
            );
        }
        Ok(f)
    }

    /// Whether a numeric factor is kept.
    pub fn has_kept(&self) -> bool {
        self.kept.is_some()
    }

    /// Drops the kept numeric factor (the tangent changed).
    pub fn forget(&mut self) {
        self.kept = None;
    }

    /// The Cholesky factorization's ordering, stored entries of L and flops per numeric
    /// factorization (`None` where the model is solved by LU).
    pub fn info(&self) -> Option<(&'static str, usize, f64)> {
        self.chol
            .as_ref()
            .map(|c| (c.ordering, c.symbolic.len_val(), c.flops))
    }

    /// Flops of one numeric factorization done by one thread: the top and the larger bin
    /// of the two-thread schedule ([`TreeLlt`]), or all of them where it runs on one.
    pub fn flops_per_thread(&self) -> Option<f64> {
        self.chol.as_ref().map(|c| {
            c.tree.as_ref().map_or(c.flops, |t| {
                t.parallel_flops() * c.flops / t.flops_split().0
            })
        })
    }

    /// Cholesky of the symmetrized tangent shifted by `μ · |diag|`, `K + μ D`: `Some` with
    /// the shift tried, `None` where the model does not use Cholesky. A positive definite
    /// `K + μ D` gives a descent direction of the total potential energy even where `K`
    /// itself is indefinite (Levenberg–Marquardt-like regularized Newton).
    fn try_shifted_llt(&mut self, values: &[f64], mu: f64) -> Option<Result<(), PivotFailure>> {
        let plan = self.chol.as_mut()?;
        plan.load(values, mu);
        Some(plan.factor(&mut self.l_values))
    }

    /// Solves the tangent system `values` (on `pattern`) in place. With `shift = Some(μ)`,
    /// a non-positive-definite tangent is not handed to LU: the shift `μ` (dimensionless,
    /// relative to the diagonal) is raised ×10 from its given value until `K + μ D`
    /// factors by Cholesky, and the shift used is written back (0 where the plain tangent
    /// factored), trying at most `max_shift_tries` shifts.
    pub fn solve(
        &mut self,
        pattern: &Pattern,
        values: &[f64],
        rhs: &mut [f64],
        shift: Option<(&mut f64, usize)>,
        time: &mut TimeSplit,
    ) -> Result<(), FactorError> {
        let t0 = Instant::now();
        time.factorizations += 1;
        // the factor buffer is overwritten by the tries below
        self.kept = None;
        let has_chol = self.chol.is_some();
        let mut llt = None;
        let mut failure = None;
        let mut attempt = |f: &mut Self, mu: f64| match f.try_shifted_llt(values, mu) {
            Some(Ok(())) => Some(()),
            Some(Err(e)) => {
                failure = Some(e);
                None
            }
            None => None,
        };
        if has_chol {
            llt = attempt(self, 0.0);
        }
        if let Some((mu, max_shift_tries)) = shift {
            let mut m = mu.max(MIN_SHIFT);
            let plain = llt.is_some();
            let mut last_shift = m;
            if !plain && has_chol {
                self.lu_fallbacks += 1;
                self.regularized += 1;
                for _ in 0..max_shift_tries {
                    last_shift = m;
                    llt = attempt(self, m);
                    if llt.is_some() {
                        break;
                    }
                    m *= 10.0;
                }
            }
            // no shift where the plain tangent factored or the model uses LU anyway
            *mu = if plain || !has_chol { 0.0 } else { m };
            if llt.is_none() && has_chol {
                time.factorization_s += t0.elapsed().as_secs_f64();
                return Err(FactorError::NoShift {
                    last_shift,
                    last: failure,
                });
            }
        }
        self.kept = None;
        let res: Result<(), FactorError> = match llt {
            Some(_) => {
                if let Some(plan) = self.chol.as_mut() {
                    plan.solve(&self.l_values, rhs);
                }
                self.kept = Some(NumericFactor::Llt);
                Ok(())
            }
            None => {
                if self.symmetric {
                    self.lu_fallbacks += 1;
                }
                if self.lu.is_none() {
                    self.lu = Some(
                        LuPlan::new(pattern.full_ref(), self.lu_variant)
                            .map_err(FactorError::Lu)?,
                    );
                }
                // SAFETY: the full pattern was validated when the workspace was made.
                let full = unsafe {
                    SymbolicSparseColMatRef::new_unchecked(
                        pattern.n,
                        pattern.n,
                        &pattern.col_ptr,
                        None,
                        &pattern.row_idx,
                    )
                };
                let plan = self
                    .lu
                    .as_mut()
                    .ok_or_else(|| FactorError::Lu("no symbolic LU".into()))?;
                plan.factor(SparseColMatRef::new(full, values))
                    .map_err(FactorError::Lu)?;
                plan.solve(rhs);
                self.kept = Some(NumericFactor::Lu);
                Ok(())
            }
        };
        time.factorization_s += t0.elapsed().as_secs_f64();
        res?;
        if rhs.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(FactorError::NonFiniteSolution)
        }
    }

    /// Solves with the kept factorization (no refactorization). Returns false when there
    /// is none or the solution is not finite.
    pub fn solve_with_kept(&mut self, rhs: &mut [f64], time: &mut TimeSplit) -> bool {
        let t0 = Instant::now();
        match &self.kept {
            Some(NumericFactor::Llt) => match self.chol.as_mut() {
                Some(plan) => plan.solve(&self.l_values, rhs),
                None => return false,
            },
            Some(NumericFactor::Lu) => match self.lu.as_mut() {
                Some(plan) => plan.solve(rhs),
                None => return false,
            },
            None => return false,
        }
        time.factor_reuses += 1;
        time.factorization_s += t0.elapsed().as_secs_f64();
        rhs.iter().all(|v| v.is_finite())
    }
}

#[cfg(test)]
mod tests;
