//! Newton's method on the assembled finite-element system: parameters in, report out
//! (STYLE.md 5–6). One job per file:
//!
//! - [`model`]: the discrete problem (mesh, material, dof map, loads, bead) and its state;
//! - [`pattern`]: the tangent's sparsity pattern and scatter maps, built once per mesh;
//! - [`assemble`]: residual and tangent (colour-parallel elements, follower pressure);
//! - [`contact`]: the contact active set and the elimination of its constraints;
//! - [`factor`]: the symbolic analyses (once) and the numeric factorizations and solves
//!   (Cholesky of the symmetrized tangent, shifted Cholesky, LU), the last factor kept;
//! - [`newton`]: Newton's loop at fixed load ([`NewtonParams`] in, an outcome out);
//! - [`report`]: the [`SolveReport`], [`SolveError`] and the observer protocol.
//!
//! The load stepping (pressure, depth) around Newton is in `pressurize.rs` and `indent.rs`.

mod assemble;
mod contact;
mod factor;
mod model;
mod newton;
mod pattern;
mod report;
#[cfg(test)]
mod testing;

pub use newton::{Factorization, LuVariant, NewtonParams};
pub use report::{Control, Progress, SolveError, SolveReport, StepReport, TimeSplit, no_observer};

pub(crate) use factor::FactorError;
pub(crate) use model::{FIXED, FaceLoad, Model, State, cross};
pub(crate) use newton::{NewtonOutcome, newton};

use std::time::Instant;

use factor::Factors;
use pattern::Pattern;

/// Everything Newton keeps between iterations and load steps of one model: the pattern
/// and the symbolic factorizations (made once per mesh), the matrix values, the last
/// assembled tangent and the last numeric factor (modified Newton), and the time split.
///
/// The tangent is assembled in full (both triangles), then symmetrized into one triangle
/// and factored by sparse Cholesky (faer's supernodal LLᵀ, symbolic analysis once). The
/// only non-symmetric part is the follower pressure's boundary term at the free end, far
/// from the bead; Newton with the symmetrized tangent still converges in a few
/// iterations. If Cholesky meets a non-positive pivot (a tangent that is not positive
/// definite), the step is solved with a shifted tangent or by sparse LU of the full
/// tangent, whose symbolic analysis is made once, on first use.
pub(crate) struct Workspace {
    pattern: Pattern,
    /// Values of the tangent on `pattern` (after the contact elimination while solving).
    values: Vec<f64>,
    factors: Factors,
    /// The last assembled tangent (before contact elimination), for reuse.
    saved: Vec<f64>,
    saved_valid: bool,
    /// The contact elimination (node slot, dependent equation) applied to the kept
    /// numeric factor.
    factor_key: Vec<(usize, usize)>,
    /// Where the time went.
    pub time: TimeSplit,
}

impl Workspace {
    /// The pattern and the symbolic analysis of `model`'s tangent.
    pub fn new(model: &Model) -> Result<Workspace, SolveError> {
        let t0 = Instant::now();
        let pattern = Pattern::new(model)?;
        let factors = Factors::new(model, &pattern)?;
        let mut ws = Workspace {
            values: vec![0.0; pattern.nnz()],
            pattern,
            factors,
            saved: Vec::new(),
            saved_valid: false,
            factor_key: Vec::new(),
            time: TimeSplit::default(),
        };
        ws.time.symbolic_s = t0.elapsed().as_secs_f64();
        Ok(ws)
    }

    /// The CSC arrays of the tangent (column pointers, row indices, values).
    #[cfg(test)]
    pub fn parts(&self) -> (&[usize], &[usize], &[f64]) {
        (&self.pattern.col_ptr, &self.pattern.row_idx, &self.values)
    }

    /// Drops the kept tangent and factor (the model's geometry changed; the pattern and
    /// the symbolic analysis stay).
    pub(crate) fn forget_numeric(&mut self) {
        self.saved_valid = false;
        self.factors.forget();
        self.factor_key.clear();
    }

    /// Unknowns of the system.
    pub(crate) fn n(&self) -> usize {
        self.pattern.n
    }

    /// Non-zeros of the tangent.
    pub fn nnz(&self) -> usize {
        self.pattern.nnz()
    }

    /// Factorizations whose tangent was not positive definite (solved by LU or by a
    /// shifted Cholesky).
    pub fn lu_fallbacks(&self) -> usize {
        self.factors.lu_fallbacks
    }

    /// Of [`Workspace::lu_fallbacks`], how many were solved with a shifted tangent.
    pub fn regularized(&self) -> usize {
        self.factors.regularized
    }

    /// The Cholesky factorization's ordering, stored entries of L and flops per numeric
    /// factorization (`None` where the model is solved by LU).
    pub fn factor_info(&self) -> Option<(&'static str, usize, f64)> {
        self.factors.info()
    }

    /// Flops of one numeric factorization done by one thread.
    pub fn factor_flops_per_thread(&self) -> Option<f64> {
        self.factors.flops_per_thread()
    }

    /// Solves `K x = rhs` in place with the current tangent: Cholesky of the symmetrized
    /// tangent, or LU of the full one if Cholesky fails.
    pub fn solve(&mut self, rhs: &mut [f64]) -> Result<(), FactorError> {
        self.factors
            .solve(&self.pattern, &self.values, rhs, None, &mut self.time)
    }

    /// Solves the tangent system in place; a tangent that is not positive definite is
    /// solved shifted, `K + μ D`, with μ raised ×10 from `*shift` (at most `max_tries`
    /// times) until Cholesky succeeds; the shift used is written back (0 where the plain
    /// tangent factored).
    pub fn solve_shifted(
        &mut self,
        rhs: &mut [f64],
        shift: &mut f64,
        max_tries: usize,
    ) -> Result<(), FactorError> {
        self.factors.solve(
            &self.pattern,
            &self.values,
            rhs,
            Some((shift, max_tries)),
            &mut self.time,
        )
    }

    /// Solves with the kept factorization (no refactorization). Returns false when there
    /// is none or the solution is not finite.
    pub(crate) fn solve_with_kept_factor(&mut self, rhs: &mut [f64]) -> bool {
        self.factors.solve_with_kept(rhs, &mut self.time)
    }
}
