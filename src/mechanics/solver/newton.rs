//! Newton's method at fixed load (STYLE.md 5): [`NewtonParams`] in, [`NewtonOutcome`] out.
//!
//! Each iteration assembles the residual, updates the contact active set, and (unless the
//! state has converged) solves the tangent system with the active constraints eliminated:
//! Cholesky of the symmetrized tangent where it is positive definite, Cholesky of the
//! shifted `K + μ D` with an energy line search where it is not (`regularize`), LU
//! otherwise. The tangent is reused while Newton converges fast (modified Newton), and
//! the last numeric factor with it where the contact pattern is unchanged. A backtracking
//! line search on the residual norm (or the energy, on a shifted step) takes the step.

use serde::Serialize;

use super::Workspace;
use super::contact::contact_step;
use super::factor::FactorError;
use super::model::{FIXED, Model, State};
use super::report::{Control, SolveError, SolveReport};

/// Settings of the Newton solver. `Default` works for every scene in range; the defaults
/// are the values the library's accuracy and timings in docs/mechanics.md were measured
/// with. The tuning fields after `max_iters_indefinite` enter the cache key only where
/// they differ from their defaults (so the keys of default solves stay as they are).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NewtonParams {
    /// Converged when the max-norm of the force residual is below `force_tol × E t²`
    /// (1e-6 × 4 µN for the stiff worm: seven digits below the bead force).
    pub force_tol: f64,
    /// … and the max-norm of the last correction is below `disp_tol × t`.
    pub disp_tol: f64,
    /// Iterations allowed per load step before the step is cut.
    pub max_iters: usize,
    /// How many times a load step may be halved before the solve fails.
    pub max_cuts: usize,
    /// Backtracking line search on the residual norm.
    pub line_search: bool,
    /// Reuse the last assembled tangent while Newton converges fast (the residual drops
    /// by at least `1 / fast_ratio` per iteration), refreshing it otherwise: element
    /// tangents are the dominant cost, residuals and the Cholesky refactorization are cheap.
    pub reuse_tangent: bool,
    /// Where the tangent is not positive definite (Cholesky fails), solve with the
    /// shifted tangent `K + μ D` (D = |diag K|, μ raised until Cholesky succeeds and
    /// adapted by the line search) and accept steps that lower the total potential
    /// energy, instead of handing the indefinite tangent to LU with a residual-norm line
    /// search (which stalls at the small-bead stiffness collapse, docs/mechanics.md).
    /// Positive definite tangents take exactly the plain Newton path either way.
    pub regularize: bool,
    /// Iterations allowed per load step once a shifted (indefinite) tangent has been met
    /// in it (with `regularize`): the energy descent to the next stable state takes tens.
    pub max_iters_indefinite: usize,
    /// The contact active set is updated in every one of the first `set_free_iters`
    /// iterations of a load step (default 10) …
    #[serde(skip_serializing_if = "is_default_set_free_iters")]
    pub set_free_iters: usize,
    /// … and after that only every `set_update_every`-th iteration (default 4), so a
    /// node hovering at the contact edge cannot make the set cycle.
    #[serde(skip_serializing_if = "is_default_set_update_every")]
    pub set_update_every: usize,
    /// With `reuse_tangent`, the tangent is kept for the next iteration while the residual
    /// fell to at most `fast_ratio` of the previous iteration's (default 0.25) …
    #[serde(skip_serializing_if = "is_default_fast_ratio")]
    pub fast_ratio: f64,
    /// … and refreshed after every `refresh_every`-th iteration regardless (default 6),
    /// so a slowly drifting tangent is not kept for long.
    #[serde(skip_serializing_if = "is_default_refresh_every")]
    pub refresh_every: usize,
    /// Step lengths tried by the line search, halving each time (default 8: down to
    /// 1/128 of the step).
    #[serde(skip_serializing_if = "is_default_line_search_tries")]
    pub line_search_tries: usize,
    /// Largest nodal move of one iteration, in wall thicknesses (default 0.5: keeps a
    /// contact step that starts far from equilibrium from diverging).
    #[serde(skip_serializing_if = "is_default_max_move")]
    pub max_move: f64,
    /// Levenberg–Marquardt adaptation of the shift μ: the next iteration starts from
    /// `shift_shrink × μ` after a full step was accepted (default 0.1) …
    #[serde(skip_serializing_if = "is_default_shift_shrink")]
    pub shift_shrink: f64,
    /// … and from `shift_grow × μ` after the line search cut the step (default 10).
    #[serde(skip_serializing_if = "is_default_shift_grow")]
    pub shift_grow: f64,
    /// Shifts tried (each ×10 the last, from at least 1e-8) before the search for a
    /// positive definite `K + μ D` gives up (default 40: past 1e31, where any finite
    /// tangent is diagonally dominant).
    #[serde(skip_serializing_if = "is_default_max_shift_tries")]
    pub max_shift_tries: usize,
    /// How the Cholesky factorization runs (default: the two-thread elimination-tree
    /// schedule where the thread pool has two threads, else sequential). A measurement
    /// choice: the answers agree to rounding, so it is not part of the cache key.
    #[serde(skip)]
    pub factorization: Factorization,
    /// faer's LU variant for the non-symmetric ring slice (default: faer's choice by its
    /// flop ratio). A measurement choice, not part of the cache key.
    #[serde(skip)]
    pub lu_variant: LuVariant,
}

/// How the numeric Cholesky factorization runs ([`NewtonParams::factorization`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Factorization {
    /// The tree schedule where rayon's pool has at least two threads, else sequential.
    #[default]
    Auto,
    /// Two threads along the elimination tree.
    Tree,
    /// faer's numeric factorization, sequential.
    Sequential,
    /// faer's numeric factorization with rayon's pool inside its dense kernels.
    Rayon,
}

/// faer's sparse LU variant ([`NewtonParams::lu_variant`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LuVariant {
    /// faer's choice by its flop ratio.
    #[default]
    Auto,
    /// Supernodal.
    Supernodal,
    /// Simplicial.
    Simplicial,
}

impl Default for NewtonParams {
    fn default() -> Self {
        NewtonParams {
            force_tol: 1e-6,
            disp_tol: 1e-6,
            max_iters: 25,
            max_cuts: 8,
            line_search: true,
            reuse_tangent: true,
            regularize: true,
            max_iters_indefinite: 100,
            set_free_iters: 10,
            set_update_every: 4,
            fast_ratio: 0.25,
            refresh_every: 6,
            line_search_tries: 8,
            max_move: 0.5,
            shift_shrink: 0.1,
            shift_grow: 10.0,
            max_shift_tries: 40,
            factorization: Factorization::Auto,
            lu_variant: LuVariant::Auto,
        }
    }
}

macro_rules! default_test {
    ($($name:ident: $field:ident: $ty:ty),* $(,)?) => {
        $(
            fn $name(v: &$ty) -> bool {
                *v == NewtonParams::default().$field
            }
        )*
    };
}

default_test!(
    is_default_set_free_iters: set_free_iters: usize,
    is_default_set_update_every: set_update_every: usize,
    is_default_fast_ratio: fast_ratio: f64,
    is_default_refresh_every: refresh_every: usize,
    is_default_line_search_tries: line_search_tries: usize,
    is_default_max_move: max_move: f64,
    is_default_shift_shrink: shift_shrink: f64,
    is_default_shift_grow: shift_grow: f64,
    is_default_max_shift_tries: max_shift_tries: usize,
);

impl NewtonParams {
    /// Checks that every setting is in range; the error names the field and its value.
    pub fn validate(&self) -> Result<(), SolveError> {
        let bad = |field: &str, value: String, expected: &str| {
            Err(SolveError::Invalid(format!(
                "Newton setting {field} = {value}: expected {expected}"
            )))
        };
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(self.force_tol) {
            return bad(
                "force_tol",
                self.force_tol.to_string(),
                "a finite value > 0",
            );
        }
        if !positive(self.disp_tol) {
            return bad("disp_tol", self.disp_tol.to_string(), "a finite value > 0");
        }
        for (field, v) in [
            ("set_update_every", self.set_update_every),
            ("refresh_every", self.refresh_every),
            ("line_search_tries", self.line_search_tries),
            ("max_shift_tries", self.max_shift_tries),
        ] {
            if v == 0 {
                return bad(field, v.to_string(), "at least 1");
            }
        }
        if !(positive(self.fast_ratio) && self.fast_ratio < 1.0) {
            return bad("fast_ratio", self.fast_ratio.to_string(), "0 < value < 1");
        }
        if !positive(self.max_move) {
            return bad("max_move", self.max_move.to_string(), "a finite value > 0");
        }
        if !(positive(self.shift_shrink) && self.shift_shrink < 1.0) {
            return bad(
                "shift_shrink",
                self.shift_shrink.to_string(),
                "0 < value < 1",
            );
        }
        if !(self.shift_grow.is_finite() && self.shift_grow > 1.0) {
            return bad(
                "shift_grow",
                self.shift_grow.to_string(),
                "a finite value > 1",
            );
        }
        Ok(())
    }
}

/// Where in an iteration a value turned non-finite.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum NewtonStep {
    /// Assembling the residual.
    Residual,
    /// Assembling the tangent.
    Tangent,
    /// Solving with the kept numeric factor.
    KeptFactorSolve,
}

impl std::fmt::Display for NewtonStep {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            NewtonStep::Residual => "residual assembly",
            NewtonStep::Tangent => "tangent assembly",
            NewtonStep::KeptFactorSolve => "solve with the kept factor",
        })
    }
}

/// Why a Newton solve stopped short of convergence, other than the iteration budget.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum NewtonFailure {
    /// A NaN or infinity appeared at this step.
    NonFinite(NewtonStep),
    /// The tangent system could not be solved (no positive definite shift, LU failure,
    /// a non-finite solution).
    Factor(FactorError),
}

impl std::fmt::Display for NewtonFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NewtonFailure::NonFinite(step) => write!(f, "non-finite value in the {step}"),
            NewtonFailure::Factor(e) => write!(f, "{e}"),
        }
    }
}

impl NewtonFailure {
    /// The solve's error for this failure of the Newton solve at `load` (load step
    /// `step`) of `stage`, with the convergence record so far.
    pub fn into_error(
        self,
        stage: &'static str,
        load: f64,
        step: usize,
        iter: usize,
        report: SolveReport,
    ) -> SolveError {
        let report = Box::new(report);
        match self {
            NewtonFailure::NonFinite(at) => SolveError::NonFinite {
                stage,
                load,
                step,
                iter,
                at: at.to_string(),
                report,
            },
            NewtonFailure::Factor(e) => SolveError::Factorization {
                stage,
                load,
                step,
                iter,
                cause: e.to_string(),
                report,
            },
        }
    }
}

/// Iterations and residual reached by one Newton solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct NewtonStats {
    /// Iterations done (the index of the last residual evaluated).
    pub iterations: usize,
    /// Max-norm of the last force residual (with the contact forces), µN.
    pub residual_un: f64,
    /// The last solved tangent was not positive definite (it needed a shift).
    pub indefinite: bool,
}

/// How one Newton solve at fixed load ended.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum NewtonOutcome {
    /// Residual and correction below the tolerances, the active set settled.
    Converged(NewtonStats),
    /// The iteration budget ran out.
    NotConverged(NewtonStats),
    /// The observer answered [`Control::Stop`].
    Stopped(NewtonStats),
    /// The solve could not go on.
    Failed {
        /// Where it stood.
        stats: NewtonStats,
        /// Why.
        cause: NewtonFailure,
    },
}

impl NewtonOutcome {
    /// Iterations, residual and definiteness, whatever the ending.
    pub fn stats(&self) -> NewtonStats {
        match self {
            NewtonOutcome::Converged(s)
            | NewtonOutcome::NotConverged(s)
            | NewtonOutcome::Stopped(s)
            | NewtonOutcome::Failed { stats: s, .. } => *s,
        }
    }

    /// Whether the solve converged.
    pub fn converged(&self) -> bool {
        matches!(self, NewtonOutcome::Converged(_))
    }
}

/// Newton with backtracking line search at fixed load, with the contact active set
/// updated every iteration, from `s` (updated in place). `progress` gets the iteration
/// and the residual max-norm (µN) each iteration and may stop the solve.
pub(crate) fn newton(
    model: &Model,
    ws: &mut Workspace,
    s: &mut State,
    params: &NewtonParams,
    progress: &mut dyn FnMut(usize, f64) -> Control,
) -> NewtonOutcome {
    let n = model.n_u;
    let mut r = vec![0.0; n];
    let mut dx = vec![0.0; n];
    let ftol = params.force_tol * model.force_scale_un;
    let utol = params.disp_tol * model.length_scale_um;
    let norm = |r: &[f64]| r.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let l2 = |r: &[f64]| r.iter().map(|v| v * v).sum::<f64>().sqrt();
    let mut stats = NewtonStats {
        iterations: 0,
        residual_un: f64::INFINITY,
        indefinite: false,
    };
    let fail = |stats: NewtonStats, cause: NewtonFailure| NewtonOutcome::Failed { stats, cause };
    // Shift to try first where the tangent is indefinite, and the one of the kept factor.
    let mut mu_next = 0.0f64;
    let mut kept_shift = 0.0f64;
    let mut last_step = f64::INFINITY;
    let mut trial = vec![0.0; n];
    let mut prev_res = f64::INFINITY;
    let mut refresh = !(params.reuse_tangent && ws.saved_valid);
    // The residual at the current state is already in `r` when the line search accepted
    // its last trial.
    let mut r_ready = false;
    // Past an indefinite tangent the energy descent slides the wall to the next stable
    // equilibrium in many short steps: it gets the larger budget.
    let mut max_iters = params.max_iters;
    for it in 0.. {
        // Residual first; the tangent (30× the cost) only once the state is known not to
        // have converged.
        if !r_ready && !ws.assemble(model, s, &mut r, false) {
            return fail(stats, NewtonFailure::NonFinite(NewtonStep::Residual));
        }
        r_ready = false;
        // After `set_free_iters` iterations the active set is updated only every
        // `set_update_every`-th iteration, so a node hovering at the contact edge cannot
        // make the set cycle.
        let update = it < params.set_free_iters || it % params.set_update_every == 0;
        let active_before = (it == 0).then(|| s.active.clone());
        let (mut elim, mut rc, mut violation, changed) =
            contact_step(model, s, &r, update, utol, ftol);
        // The first iteration of a new load (the bead moved) keeps the active set of the
        // kept factorization where the set would change: that step costs two triangular
        // solves instead of a factorization, and the set is updated from the next
        // iteration on (measured: 64 → 54 factorizations on `fast`, 67 → 58 on
        // `standard`, the same iterations; docs/mechanics.md). Such a state is not
        // converged (its active set is about to change).
        let mut set_kept = false;
        if let Some(before) = active_before
            && changed
            && params.reuse_tangent
            && ws.factors.has_kept()
            && !refresh
        {
            s.active = before;
            (elim, rc, violation, _) = contact_step(model, s, &r, false, utol, ftol);
            set_kept = true;
        }
        let ru = norm(&rc);
        stats.residual_un = ru;
        stats.iterations = it;
        if progress(it, ru) == Control::Stop {
            return NewtonOutcome::Stopped(stats);
        }
        let quiet = violation <= utol && !changed && update && !set_kept;
        if quiet && ru <= ftol && ((it > 0 && last_step <= utol) || ru <= 1e-3 * ftol) {
            return NewtonOutcome::Converged(stats);
        }
        if it == max_iters {
            break;
        }
        if refresh {
            if !ws.assemble(model, s, &mut r, true) {
                return fail(stats, NewtonFailure::NonFinite(NewtonStep::Tangent));
            }
            ws.saved.clone_from(&ws.values);
            ws.saved_valid = true;
            ws.factors.forget();
            ws.time.tangents += 1;
        } else {
            ws.time.reuses += 1;
        }
        // right-hand side: −r with the contact forces of the active nodes
        for (d, v) in dx.iter_mut().zip(&r) {
            *d = -v;
        }
        if let Some(ct) = &model.contact {
            for e in &elim {
                let node = ct.nodes[e.node_slot];
                let ev = ct.evaluate(model.position(s, node));
                for c in 0..3 {
                    let eq = model.dof[3 * node + c];
                    if eq != FIXED {
                        dx[eq as usize] += s.lam[e.node_slot] * ev.normal[c];
                    }
                }
            }
        }
        // Modified Newton: with the tangent kept and the same contact pattern, the last
        // numeric factorization is reused (only the right-hand side is transformed).
        let key: Vec<(usize, usize)> = elim.iter().map(|e| (e.node_slot, e.d)).collect();
        let kept = !refresh && ws.factors.has_kept() && key == ws.factor_key;
        if kept {
            ws.eliminate_rhs_only(&elim, &mut dx);
            if !ws.solve_with_kept_factor(&mut dx) {
                return fail(stats, NewtonFailure::NonFinite(NewtonStep::KeptFactorSolve));
            }
        } else {
            if !refresh {
                ws.values.copy_from_slice(&ws.saved);
            }
            ws.eliminate(model, s, &elim, &mut dx);
            let solved = if params.regularize {
                let mut m = mu_next;
                let r = ws.solve_shifted(&mut dx, &mut m, params.max_shift_tries);
                kept_shift = m;
                r
            } else {
                ws.solve(&mut dx)
            };
            if let Err(e) = solved {
                return fail(stats, NewtonFailure::Factor(e));
            }
            ws.factor_key = key;
        }
        let shift = kept_shift;
        stats.indefinite = shift > 0.0;
        if stats.indefinite {
            max_iters = max_iters.max(params.max_iters_indefinite);
        }
        for e in &elim {
            let mut v = e.offset;
            for &(eq, a) in &e.others[..e.n_others] {
                v += a * dx[eq];
            }
            dx[e.d] = v;
        }
        // Limit the largest nodal move to `max_move` wall thicknesses per iteration
        // (keeps a contact step that starts far from equilibrium from diverging).
        let biggest = norm(&dx);
        let cap = params.max_move * model.length_scale_um;
        let scale = if biggest > cap { cap / biggest } else { 1.0 };
        let base = s.u.clone();
        let saved_lam = s.lam.clone();
        let f0 = l2(&rc);
        // Slope of the total potential energy (with the contact constraints) along the
        // step: the reduced residual `rc` is its gradient, so `s0 < 0` on a descent step.
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        let s0 = dot(&dx, &rc);
        let energy_merit = shift > 0.0 && s0 < 0.0;
        let mut alpha = scale;
        let mut first_try = true;
        let tries = if params.line_search {
            params.line_search_tries
        } else {
            1
        };
        for _ in 0..tries {
            apply(model, &base, &dx, alpha, s);
            if tries == 1 {
                break;
            }
            if ws.assemble(model, s, &mut trial, false) {
                let (_, rt, _, _) = contact_step(model, s, &trial, false, utol, ftol);
                // Energy change by the trapezoid rule on the slope (exact for a quadratic
                // energy): α (s0 + s(α)) / 2 ≤ 1e-4 α s0.
                let energy_ok = energy_merit && dot(&dx, &rt) <= -(1.0 - 2e-4) * s0;
                if l2(&rt) <= (1.0 - 1e-4 * alpha) * f0 || f0 < ftol || energy_ok {
                    std::mem::swap(&mut r, &mut trial);
                    r_ready = true;
                    break;
                }
            }
            alpha *= 0.5;
            first_try = false;
        }
        // Levenberg–Marquardt-like adaptation: a full step accepted lowers the next shift,
        // a cut step raises it.
        if shift > 0.0 {
            mu_next = if first_try {
                params.shift_shrink * shift
            } else {
                params.shift_grow * shift
            };
        }
        s.lam = saved_lam;
        last_step = norm(&dx) * alpha;
        // Refresh the tangent for the next iteration unless convergence is fast.
        refresh = !params.reuse_tangent
            || ru > params.fast_ratio * prev_res
            || (it + 1) % params.refresh_every == 0;
        prev_res = ru;
    }
    NewtonOutcome::NotConverged(stats)
}

/// Sets `s.u = base + α dx` on the free dofs (fixed dofs keep `base`).
fn apply(model: &Model, base: &[[f64; 3]], dx: &[f64], alpha: f64, s: &mut State) {
    for (node, (u, b)) in s.u.iter_mut().zip(base).enumerate() {
        for (c, (uc, bc)) in u.iter_mut().zip(b).enumerate() {
            let eq = model.dof[3 * node + c];
            *uc = bc
                + if eq != FIXED {
                    alpha * dx[eq as usize]
                } else {
                    0.0
                };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::super::reference::Lame;
    use super::super::testing::tube;
    use super::*;

    fn run(m: &Model, params: &NewtonParams) -> (NewtonOutcome, State, Vec<f64>) {
        let mut ws = Workspace::new(m).expect("workspace");
        let mut s = m.zero_state();
        let mut residuals = Vec::new();
        let out = newton(m, &mut ws, &mut s, params, &mut |_, r| {
            residuals.push(r);
            Control::Continue
        });
        (out, s, residuals)
    }

    /// A small inner pressure on the tube with free ends: the inner surface moves out by
    /// Lamé's u_r(R_i) (Eq 19). One quadratic element through the wall and two over the
    /// quarter circle: the discretization error is well under 1 %.
    #[test]
    fn pressurized_tube_matches_lame() {
        let p = 1e-4;
        let m = tube(2, p, false);
        let (out, s, _) = run(&m, &NewtonParams::default());
        assert!(out.converged(), "{out:?}");
        let lame = Lame {
            r_in_um: 12.0,
            r_out_um: 13.0,
            p_mpa: p,
            e_mpa: 4.0,
            nu: 0.3,
        };
        let expected = lame.radial_displacement_um(12.0);
        for node in (0..m.mesh.n_nodes()).filter(|n| n % m.mesh.n_r == 0) {
            let x = m.mesh.coords[node];
            let u = s.u[node];
            let ur = (x[0] * u[0] + x[2] * u[2]) / 12.0;
            assert!(
                (ur / expected - 1.0).abs() < 0.01,
                "node {node}: u_r {ur} vs Lamé {expected}"
            );
        }
    }

    /// Full Newton (the full, non-symmetric tangent by LU, refreshed every iteration)
    /// converges quadratically: each residual, relative to the first, is at most about
    /// the square of the one before. (With the symmetrized tangent of the Cholesky path
    /// the follower pressure's non-symmetric part is dropped and convergence is linear.)
    #[test]
    fn full_newton_converges_quadratically() {
        let mut m = tube(2, 0.05, false);
        m.symmetric = false;
        let params = NewtonParams {
            reuse_tangent: false,
            ..NewtonParams::default()
        };
        let (out, _, res) = run(&m, &params);
        assert!(out.converged(), "{out:?}");
        let rel: Vec<f64> = res.iter().map(|r| r / res[0]).collect();
        assert!(rel.len() >= 3, "{rel:?}");
        let mut checked = 0;
        for w in rel.windows(2).skip(1) {
            if w[0] < 1e-2 && w[1] > 1e-14 {
                assert!(w[1] <= 10.0 * w[0] * w[0], "{rel:?}");
                checked += 1;
            }
        }
        assert!(checked >= 1, "no iteration in the quadratic range: {rel:?}");
    }

    #[test]
    fn the_observer_stops_the_solve() {
        let m = tube(1, 0.01, false);
        let mut ws = Workspace::new(&m).expect("workspace");
        let mut s = m.zero_state();
        let out = newton(
            &m,
            &mut ws,
            &mut s,
            &NewtonParams::default(),
            &mut |_, _| Control::Stop,
        );
        assert!(matches!(
            out,
            NewtonOutcome::Stopped(NewtonStats { iterations: 0, .. })
        ));
    }

    #[test]
    fn a_non_finite_load_fails_at_the_residual() {
        let m = tube(1, f64::NAN, false);
        let (out, _, _) = run(&m, &NewtonParams::default());
        assert_eq!(
            out,
            NewtonOutcome::Failed {
                stats: NewtonStats {
                    iterations: 0,
                    residual_un: f64::INFINITY,
                    indefinite: false
                },
                cause: NewtonFailure::NonFinite(NewtonStep::Residual)
            }
        );
        let e = NewtonFailure::NonFinite(NewtonStep::Residual).into_error(
            "pressurize",
            1.0,
            2,
            3,
            SolveReport::default(),
        );
        assert!(matches!(
            e,
            SolveError::NonFinite {
                step: 2,
                iter: 3,
                ..
            }
        ));
        assert!(
            e.to_string()
                .contains("non-finite value in the residual assembly")
        );
        assert!(e.report().is_some());
    }

    #[test]
    fn the_iteration_budget_ends_the_solve() {
        let m = tube(2, 0.05, false);
        let params = NewtonParams {
            max_iters: 1,
            ..NewtonParams::default()
        };
        let (out, _, res) = run(&m, &params);
        assert!(matches!(
            out,
            NewtonOutcome::NotConverged(NewtonStats { iterations: 1, .. })
        ));
        assert_eq!(res.len(), 2);
    }

    #[test]
    fn settings_out_of_range_are_named() {
        assert!(NewtonParams::default().validate().is_ok());
        let bad = NewtonParams {
            refresh_every: 0,
            ..NewtonParams::default()
        };
        let msg = bad.validate().expect_err("zero").to_string();
        assert!(msg.contains("refresh_every = 0"), "{msg}");
        let bad = NewtonParams {
            shift_grow: 0.5,
            ..NewtonParams::default()
        };
        let msg = bad.validate().expect_err("shrinking growth").to_string();
        assert!(msg.contains("shift_grow = 0.5"), "{msg}");
    }

    /// The defaults serialize as the eight settings did before the tuning constants
    /// became fields, so the cache keys of default solves are unchanged; a changed tuning
    /// field enters the key.
    #[test]
    fn default_tuning_fields_stay_out_of_the_key_text() {
        let text = serde_json::to_string(&NewtonParams::default()).expect("json");
        assert_eq!(
            text,
            r#"{"force_tol":1e-6,"disp_tol":1e-6,"max_iters":25,"max_cuts":8,"line_search":true,"reuse_tangent":true,"regularize":true,"max_iters_indefinite":100}"#
        );
        let changed = NewtonParams {
            fast_ratio: 0.5,
            ..NewtonParams::default()
        };
        let text = serde_json::to_string(&changed).expect("json");
        assert!(text.ends_with(r#","fast_ratio":0.5}"#), "{text}");
    }
}
