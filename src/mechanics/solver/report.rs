//! What a solve says about itself (STYLE.md 6): a [`SolveReport`] with a row per load step
//! and the time split, the [`SolveError`] of a failed solve, and the observer protocol
//! ([`Progress`] in, [`Control`] out) that lets callers draw progress or stop a solve.

use serde::Serialize;

/// One converged (or failed) load step.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepReport {
    /// Stage: "pressurize" or "indent".
    pub stage: &'static str,
    /// Load parameter reached: pressure (kPa) when pressurizing, depth (µm) when indenting.
    pub load: f64,
    /// Newton iterations.
    pub iterations: usize,
    /// Final max-norm of the force residual, µN.
    pub residual_un: f64,
    /// Whether the step converged.
    pub converged: bool,
    /// Contact nodes active at the end of the step.
    pub active_contacts: usize,
}

/// Where the time went, summed over a solve.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct TimeSplit {
    /// Element and face assembly, s.
    pub assembly_s: f64,
    /// Numeric LU factorization and solves, s.
    pub factorization_s: f64,
    /// Contact evaluation, s.
    pub contact_s: f64,
    /// Symbolic analysis (once per mesh), s.
    pub symbolic_s: f64,
    /// Tangent assemblies.
    pub tangents: usize,
    /// Iterations that reused the last tangent.
    pub reuses: usize,
    /// Factorizations (Cholesky or LU).
    pub factorizations: usize,
    /// Iterations solved with the last numeric factorization (same tangent, same contact
    /// elimination pattern): a residual and two triangular solves, no factorization.
    pub factor_reuses: usize,
}

/// Convergence record of a whole solve: a row per load step.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SolveReport {
    /// Every load step, in order (cut steps included as failed rows).
    pub steps: Vec<StepReport>,
    /// Time split.
    pub time: TimeSplit,
    /// Wall time of the whole solve, s.
    pub wall_s: f64,
}

impl TimeSplit {
    /// Adds another split to this one.
    pub fn add(&mut self, o: &TimeSplit) {
        self.assembly_s += o.assembly_s;
        self.factorization_s += o.factorization_s;
        self.contact_s += o.contact_s;
        self.symbolic_s += o.symbolic_s;
        self.tangents += o.tangents;
        self.reuses += o.reuses;
        self.factorizations += o.factorizations;
        self.factor_reuses += o.factor_reuses;
    }

    /// This split minus an earlier snapshot of the same counters.
    pub fn since(&self, earlier: &TimeSplit) -> TimeSplit {
        TimeSplit {
            assembly_s: self.assembly_s - earlier.assembly_s,
            factorization_s: self.factorization_s - earlier.factorization_s,
            contact_s: self.contact_s - earlier.contact_s,
            symbolic_s: self.symbolic_s - earlier.symbolic_s,
            tangents: self.tangents - earlier.tangents,
            reuses: self.reuses - earlier.reuses,
            factorizations: self.factorizations - earlier.factorizations,
            factor_reuses: self.factor_reuses - earlier.factor_reuses,
        }
    }
}

impl SolveReport {
    /// Total Newton iterations.
    pub fn iterations(&self) -> usize {
        self.steps.iter().map(|s| s.iterations).sum()
    }
    /// Largest final residual over converged steps, µN.
    pub fn max_residual_un(&self) -> f64 {
        self.steps
            .iter()
            .filter(|s| s.converged)
            .map(|s| s.residual_un)
            .fold(0.0, f64::max)
    }
    /// Whether the last step converged (a failed solve returns an error instead).
    pub fn converged(&self) -> bool {
        self.steps.last().is_some_and(|s| s.converged)
    }
    /// Appends another report's steps and times.
    pub fn absorb(&mut self, other: &SolveReport) {
        self.steps.extend(other.steps.iter().cloned());
        self.time.add(&other.time);
        self.wall_s += other.wall_s;
    }
}

/// Why a mechanics solve failed. Each variant says where.
#[derive(Debug, Clone, thiserror::Error)]
pub enum SolveError {
    /// Newton did not converge even after cutting the load step `max_cuts` times.
    #[error(
        "{stage}: no convergence at load {load:.4} (step {step}, last increment {increment:.3e}): {iters} iterations, residual {residual:.3e} µN"
    )]
    NoConvergence {
        /// "pressurize", "no-stress geometry" or "indent".
        stage: &'static str,
        /// The load (kPa or µm) the failing step aimed at.
        load: f64,
        /// Load step index.
        step: usize,
        /// Smallest increment tried.
        increment: f64,
        /// Iterations of the last try.
        iters: usize,
        /// Residual reached, µN.
        residual: f64,
        /// The convergence record up to and including the failed step.
        report: Box<SolveReport>,
    },
    /// The indentation found no equilibrium at a depth even with the step cut
    /// `max_cuts` times: says the scene, the depth, the step and why.
    #[error(
        "indent: no equilibrium at w0 = {depth_um:.4} µm (p = {pressure_kpa} kPa, R_b = {bead_radius_um} µm, step {step}, last converged w0 = {converged_um:.4} µm, smallest increment {increment:.3e} µm, residual {residual:.3e} µN after {iters} iterations): {reason}"
    )]
    NoEquilibrium {
        /// Turgor pressure of the scene, kPa.
        pressure_kpa: f64,
        /// Bead radius, µm.
        bead_radius_um: f64,
        /// Depth the failing step aimed at, µm.
        depth_um: f64,
        /// Last converged depth, µm.
        converged_um: f64,
        /// Load step index.
        step: usize,
        /// Smallest increment tried, µm.
        increment: f64,
        /// Iterations of the last try.
        iters: usize,
        /// Residual reached, µN.
        residual: f64,
        /// Why, in words.
        reason: String,
        /// The convergence record up to and including the failed step.
        report: Box<SolveReport>,
    },
    /// A NaN or infinity appeared in the residual, the tangent or a solution.
    #[error(
        "{stage}: non-finite value in the {at} at load {load:.4} (step {step}, iteration {iter})"
    )]
    NonFinite {
        /// Stage name.
        stage: &'static str,
        /// Load (kPa or µm).
        load: f64,
        /// Load step.
        step: usize,
        /// Newton iteration.
        iter: usize,
        /// Where in the iteration: "residual assembly", "tangent assembly", "solve with
        /// the kept factor".
        at: String,
        /// The convergence record up to and including the failed step.
        report: Box<SolveReport>,
    },
    /// An element turned inside out (non-positive Jacobian) in the reference mesh.
    #[error("mesh: element {element} has a non-positive Jacobian")]
    BadElement {
        /// Element index.
        element: usize,
    },
    /// The symbolic analysis of the tangent (made once per mesh) failed.
    #[error("setup: the symbolic {factorization} analysis of the tangent failed: {message}")]
    Setup {
        /// "Cholesky" or "LU".
        factorization: &'static str,
        /// faer's message.
        message: String,
    },
    /// The tangent system could not be solved: no positive definite shift, an LU
    /// failure, or a non-finite solution.
    #[error(
        "{stage}: the tangent system could not be solved at load {load:.4} (step {step}, iteration {iter}): {cause}"
    )]
    Factorization {
        /// Stage name.
        stage: &'static str,
        /// Load (kPa or µm).
        load: f64,
        /// Load step.
        step: usize,
        /// Newton iteration.
        iter: usize,
        /// What failed, in words.
        cause: String,
        /// The convergence record up to and including the failed step.
        report: Box<SolveReport>,
    },
    /// The observer asked to stop.
    #[error("{stage}: stopped by the caller at load {load:.4}")]
    Stopped {
        /// Stage name.
        stage: &'static str,
        /// Load reached.
        load: f64,
        /// The convergence record up to the stop.
        report: Box<SolveReport>,
    },
    /// The library could not be stored in the cache.
    #[error("cache: {0}")]
    Cache(String),
    /// The scene or the parameters are outside what the model supports.
    #[error("mechanics input: {0}")]
    Invalid(String),
}

impl SolveError {
    /// The convergence record of the solve up to the failure, where one was under way.
    pub fn report(&self) -> Option<&SolveReport> {
        match self {
            SolveError::NoConvergence { report, .. }
            | SolveError::NoEquilibrium { report, .. }
            | SolveError::NonFinite { report, .. }
            | SolveError::Factorization { report, .. }
            | SolveError::Stopped { report, .. } => Some(report),
            SolveError::BadElement { .. }
            | SolveError::Setup { .. }
            | SolveError::Cache(_)
            | SolveError::Invalid(_) => None,
        }
    }
}

/// What a solve tells its observer after each Newton iteration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Stage name.
    pub stage: &'static str,
    /// Load (kPa or µm) the current step aims at.
    pub load: f64,
    /// Final load of this stage.
    pub target: f64,
    /// Newton iteration within the step.
    pub iteration: usize,
    /// Force residual max-norm, µN.
    pub residual_un: f64,
}

/// The observer's answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    /// Go on.
    Continue,
    /// Stop as soon as possible (the solve returns `SolveError::Stopped`).
    Stop,
}

/// An observer that never stops.
pub fn no_observer() -> impl FnMut(Progress) -> Control {
    |_| Control::Continue
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(load: f64, iterations: usize, residual_un: f64, converged: bool) -> StepReport {
        StepReport {
            stage: "indent",
            load,
            iterations,
            residual_un,
            converged,
            active_contacts: 0,
        }
    }

    #[test]
    fn report_sums_iterations_and_takes_the_largest_converged_residual() {
        let mut r = SolveReport {
            steps: vec![step(1.0, 4, 1e-7, true), step(2.0, 25, 5.0, false)],
            ..SolveReport::default()
        };
        assert_eq!(r.iterations(), 29);
        assert_eq!(r.max_residual_un(), 1e-7);
        assert!(!r.converged());
        r.absorb(&SolveReport {
            steps: vec![step(1.5, 3, 2e-7, true)],
            time: TimeSplit {
                tangents: 2,
                ..TimeSplit::default()
            },
            wall_s: 0.5,
        });
        assert!(r.converged());
        assert_eq!((r.iterations(), r.max_residual_un()), (32, 2e-7));
        assert_eq!((r.time.tangents, r.wall_s), (2, 0.5));
    }

    #[test]
    fn time_split_since_undoes_add() {
        let a = TimeSplit {
            assembly_s: 1.0,
            factorizations: 3,
            reuses: 2,
            ..TimeSplit::default()
        };
        let mut b = a;
        let d = TimeSplit {
            assembly_s: 0.5,
            contact_s: 0.25,
            factorizations: 4,
            ..TimeSplit::default()
        };
        b.add(&d);
        assert_eq!(b.since(&a), d);
    }

    #[test]
    fn errors_of_a_running_solve_carry_the_report() {
        let report = SolveReport {
            steps: vec![step(1.0, 4, 1e-7, true)],
            ..SolveReport::default()
        };
        let e = SolveError::Stopped {
            stage: "indent",
            load: 1.0,
            report: Box::new(report.clone()),
        };
        assert_eq!(e.report(), Some(&report));
        assert!(SolveError::Invalid("x".into()).report().is_none());
        let setup = SolveError::Setup {
            factorization: "Cholesky",
            message: "out of memory".into(),
        };
        let msg = setup.to_string();
        assert!(
            msg.contains("symbolic Cholesky analysis") && !msg.contains("LU"),
            "{msg}"
        );
    }
}
