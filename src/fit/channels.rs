//! The channel fit (Appendix 12): the gating parameters of the channel model fitted, by
//! least squares, to a cell's recorded current, once for each realization of the channel
//! population, then averaged across realizations, as the paper did with `lsqcurvefit`.
//!
//! * Objective ([`objective`]): Σ (I_pred − I_rec)² over every sample of the included
//!   sweeps, both leak-subtracted ([`data`]).
//! * Optimizer: the `levenberg-marquardt` crate (a port of MINPACK's `lmder`), in the
//!   bounded internal coordinates of [`params`], started from the scene's values (the
//!   paper's means by default).
//! * Per realization: the estimate, its standard errors from the Jacobian at the optimum
//!   (`s² (JᵀJ)⁻¹` with `s² = S/(m − k)`, inflated for the residuals' autocorrelation, see
//!   [`summary`]), the RMS residual, the optimizer's termination reason, and the parameters
//!   that ended at a bound.
//! * Across realizations ([`summary`]): the mean of the converged realizations, their SD,
//!   and a 95 % interval for the cell's parameters that counts both the unknown population
//!   (the SD across realizations, as a prediction interval for one more draw) and the noise
//!   (the mean standard error).
//!
//! [`FitMode::Ensemble`] fits instead the mean current over the N realizations (what
//! `predict` and `replay` overlay, and how the demo's current was made) with one parameter
//! set: one least-squares problem, whose interval is the noise's alone.

pub mod data;
pub mod objective;
pub mod params;
pub mod summary;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt, TerminationReason};
use nalgebra::{DMatrix, DVector, Dyn, Owned};
use rayon::prelude::*;
use serde::Serialize;

pub use data::{FitData, FitDataError, FitSweep};
pub use objective::{EvalError, Objective};
pub use params::{Bound, FitParam};
pub use summary::{ChannelFit, ParamEstimate, RealizationFit};

use crate::channels::EnsembleOptions;
use crate::mechanics::DeformationLibrary;
use crate::scene::Scene;

/// What is fitted to the recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FitMode {
    /// Each realization's current alone, then the estimates averaged (the paper's
    /// Appendix 12).
    #[default]
    PerRealization,
    /// The mean current over the realizations, with one parameter set.
    Ensemble,
}

impl std::str::FromStr for FitMode {
    type Err = String;

    fn from_str(s: &str) -> Result<FitMode, String> {
        match s {
            "per-realization" => Ok(FitMode::PerRealization),
            "ensemble" => Ok(FitMode::Ensemble),
            _ => Err(format!(
                "{s:?}: expected per-realization (each realization alone, then averaged, as \
                 the paper) or ensemble (the mean over the realizations)"
            )),
        }
    }
}

impl std::fmt::Display for FitMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            FitMode::PerRealization => "per-realization",
            FitMode::Ensemble => "ensemble",
        })
    }
}

/// Settings of a channel fit.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelFitOptions {
    /// The parameters fitted (the rest stay at the scene's values).
    pub free: Vec<FitParam>,
    /// Per realization, or the ensemble mean.
    pub mode: FitMode,
    /// Realizations of the population fitted, each alone (overrides the scene's count).
    pub realizations: usize,
    /// Ensemble settings of every prediction (depth tables, step accuracy, skipping).
    pub ensemble: EnsembleOptions,
    /// Relative tolerance on the sum of squares and on the parameters (MINPACK's ftol and
    /// xtol).
    pub tolerance: f64,
    /// Most residual evaluations per parameter + 1 before the optimizer gives up
    /// (MINPACK's `maxfev = patience (n + 1)`).
    pub patience: usize,
}

impl ChannelFitOptions {
    /// The ensemble settings a fit predicts with by default: the error budget of
    /// [`EnsembleOptions::fast`] (≤ 0.01 pA per realization) and its local error target,
    /// with the exact chain propagator — the tabulated one is rebuilt for every new set of
    /// gating parameters (≈ 0.2 s, several evaluations' worth) and is only piecewise
    /// linear in G, which finite differences see.
    pub fn fit_ensemble() -> EnsembleOptions {
        EnsembleOptions {
            chain_mode: crate::channels::ChainMode::Exact,
            ..EnsembleOptions::fast()
        }
    }
}

impl Default for ChannelFitOptions {
    fn default() -> Self {
        ChannelFitOptions {
            free: FitParam::DEFAULT_FREE.to_vec(),
            mode: FitMode::PerRealization,
            realizations: 8,
            ensemble: ChannelFitOptions::fit_ensemble(),
            tolerance: 1e-6,
            patience: 30,
        }
    }
}

/// Why a channel fit gave no estimate.
#[derive(Debug, thiserror::Error)]
pub enum ChannelFitError {
    /// A setting is out of range.
    #[error("{0}")]
    BadOptions(String),
    /// The model could not be evaluated at the start.
    #[error("{0}")]
    Eval(#[from] EvalError),
    /// No realization's fit converged.
    #[error("the fit did not converge for any of the {realizations} realizations: {first_reason}")]
    NotConverged {
        /// Realizations tried.
        realizations: usize,
        /// Why the first one stopped.
        first_reason: String,
    },
    /// Stopped by the caller.
    #[error("the fit was cancelled")]
    Cancelled,
}

/// Progress of a running fit, shared with a progress bar.
#[derive(Debug)]
pub struct FitProgress {
    /// Residual evaluations done (Jacobian columns included), over all realizations.
    pub evaluations: AtomicUsize,
    /// Realizations finished.
    pub realizations_done: AtomicUsize,
    /// Set by the caller to stop the fit.
    pub cancel: AtomicBool,
    /// The optimizer's own residual evaluations (what its evaluation limit counts).
    pub optimizer_evaluations: AtomicUsize,
    /// The most optimizer evaluations the fit may make, summed over its problems (set when
    /// the fit starts; 0 before).
    pub evaluation_limit: AtomicUsize,
    /// Least-squares problems the fit solves (realizations, or 1 in ensemble mode).
    pub problems: AtomicUsize,
    /// Least-squares problems finished.
    pub problems_done: AtomicUsize,
    /// The lowest RMS residual met so far, pA, as `f64` bits (infinite before the first).
    best_rms_bits: AtomicU64,
}

impl Default for FitProgress {
    fn default() -> Self {
        FitProgress {
            evaluations: AtomicUsize::new(0),
            realizations_done: AtomicUsize::new(0),
            cancel: AtomicBool::new(false),
            optimizer_evaluations: AtomicUsize::new(0),
            evaluation_limit: AtomicUsize::new(0),
            problems: AtomicUsize::new(0),
            problems_done: AtomicUsize::new(0),
            best_rms_bits: AtomicU64::new(f64::INFINITY.to_bits()),
        }
    }
}

impl FitProgress {
    /// The lowest RMS residual met so far, pA (None before the first evaluation).
    pub fn best_rms_pa(&self) -> Option<f64> {
        let v = f64::from_bits(self.best_rms_bits.load(Ordering::Relaxed));
        v.is_finite().then_some(v)
    }

    /// Records an evaluation's RMS residual, keeping the lowest.
    fn offer_rms(&self, rms_pa: f64) {
        if !rms_pa.is_finite() {
            return;
        }
        let _ = self
            .best_rms_bits
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |bits| {
                (rms_pa < f64::from_bits(bits)).then_some(rms_pa.to_bits())
            });
    }

    /// The fraction of the fit done, in [0, 1], for a progress bar: each finished problem
    /// counts whole; the running ones by their evaluations against the optimizer's limit
    /// (an upper bound: a fit usually converges well before it, and the bar then jumps).
    pub fn fraction(&self) -> f64 {
        let problems = self.problems.load(Ordering::Relaxed);
        if problems == 0 {
            return 0.0;
        }
        let done = self.problems_done.load(Ordering::Relaxed).min(problems);
        let limit = self.evaluation_limit.load(Ordering::Relaxed).max(1);
        let per_problem = limit as f64 / problems as f64;
        let used = self.optimizer_evaluations.load(Ordering::Relaxed) as f64;
        let running = (used - done as f64 * per_problem).max(0.0) / limit as f64;
        ((done as f64 / problems as f64) + running).clamp(0.0, 1.0)
    }
}

/// The optimizer's view of one realization's objective, in internal coordinates.
struct Problem<'o, 'a> {
    objective: &'o Objective<'a>,
    u: DVector<f64>,
    /// Residuals at `u` (None: the evaluation failed).
    residuals: Option<Vec<f64>>,
    /// The first evaluation error met.
    error: Option<EvalError>,
    progress: &'o FitProgress,
}

impl Problem<'_, '_> {
    fn x(&self, u: &DVector<f64>) -> Vec<f64> {
        self.objective
            .free()
            .iter()
            .zip(u.iter())
            .map(|(p, &u)| p.from_internal(u))
            .collect()
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_, '_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, u: &DVector<f64>) {
        self.u = u.clone();
        if self.progress.cancel.load(Ordering::Relaxed) {
            self.residuals = None;
            return;
        }
        let x = self.x(u);
        self.progress.evaluations.fetch_add(1, Ordering::Relaxed);
        self.progress
            .optimizer_evaluations
            .fetch_add(1, Ordering::Relaxed);
        match self.objective.residuals(&x) {
            Ok(r) => {
                let ss: f64 = r.iter().map(|v| v * v).sum();
                self.progress.offer_rms((ss / r.len().max(1) as f64).sqrt());
                self.residuals = Some(r)
            }
            Err(e) => {
                self.error.get_or_insert(e);
                self.residuals = None;
            }
        }
    }

    fn params(&self) -> DVector<f64> {
        self.u.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        self.residuals
            .as_ref()
            .map(|r| DVector::from_column_slice(r))
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let r0 = self.residuals.as_ref()?;
        if self.progress.cancel.load(Ordering::Relaxed) {
            return None;
        }
        let x = self.x(&self.u);
        let columns = self.objective.jacobian(&x, r0).ok()?;
        self.progress
            .evaluations
            .fetch_add(columns.len(), Ordering::Relaxed);
        // dr/du = dr/dx · dx/du, dx/du from the transform (exact, by its derivative).
        let m = r0.len();
        let mut j = DMatrix::<f64>::zeros(m, columns.len());
        for (k, col) in columns.iter().enumerate() {
            let dxdu = self.objective.free()[k].dx_du(self.u[k]);
            for (i, v) in col.iter().enumerate() {
                j[(i, k)] = v * dxdu;
            }
        }
        Some(j)
    }
}

/// The termination reason in words, and whether it counts as converged.
fn termination_words(t: &TerminationReason) -> (bool, String) {
    let ok = t.was_successful();
    let words = match t {
        TerminationReason::User(what) => format!("the model could not be evaluated ({what})"),
        TerminationReason::Numerical(what) => format!("a non-finite value in the {what}"),
        TerminationReason::ResidualsZero => "the residuals are zero".to_string(),
        TerminationReason::Orthogonal => {
            "converged: the residuals are orthogonal to the Jacobian (gtol)".to_string()
        }
        TerminationReason::Converged { ftol, xtol } => match (ftol, xtol) {
            (true, true) => "converged: sum of squares and parameters settled (ftol, xtol)",
            (true, false) => "converged: the sum of squares settled (ftol)",
            _ => "converged: the parameters settled (xtol)",
        }
        .to_string(),
        TerminationReason::NoImprovementPossible(what) => {
            format!("no further improvement possible at machine precision ({what})")
        }
        TerminationReason::LostPatience => {
            "stopped: the evaluation limit was reached before convergence".to_string()
        }
        TerminationReason::NoParameters => "no free parameters".to_string(),
        TerminationReason::NoResiduals => "no samples to fit".to_string(),
        TerminationReason::WrongDimensions(what) => format!("wrong dimensions of the {what}"),
    };
    (ok, words)
}

/// Fits the free channel parameters of `scene` to `data`, on `library`, once per
/// realization (in parallel), and summarizes them. `progress` counts evaluations and
/// finished realizations, and stops the fit when its `cancel` is set.
pub fn fit_channels(
    scene: &Scene,
    library: &Arc<DeformationLibrary>,
    data: &FitData,
    options: &ChannelFitOptions,
    progress: &FitProgress,
) -> Result<ChannelFit, ChannelFitError> {
    if options.free.is_empty() {
        return Err(ChannelFitError::BadOptions(
            "no free parameters: name at least one with --free".to_string(),
        ));
    }
    if !(1..=256).contains(&options.realizations) {
        return Err(ChannelFitError::BadOptions(format!(
            "--realizations {}: expected 1 to 256",
            options.realizations
        )));
    }
    if !(options.tolerance.is_finite() && options.tolerance > 0.0) {
        return Err(ChannelFitError::BadOptions(format!(
            "tolerance {}: expected > 0",
            options.tolerance
        )));
    }
    if data.sweeps.is_empty() {
        return Err(ChannelFitError::BadOptions("no sweeps to fit".to_string()));
    }
    let n = data.samples();
    if n <= options.free.len() {
        return Err(ChannelFitError::BadOptions(format!(
            "{n} samples cannot determine {} parameters",
            options.free.len()
        )));
    }
    let start: Vec<f64> = options
        .free
        .iter()
        .map(|p| p.get(&scene.channels))
        .collect();
    for (p, &v) in options.free.iter().zip(&start) {
        let (lo, hi) = p.bounds();
        if !(v >= lo && v <= hi) {
            return Err(ChannelFitError::BadOptions(format!(
                "the scene's {} = {v} is outside the fit's bounds [{lo}, {hi}]",
                p.scene_key()
            )));
        }
    }
    let lm = LevenbergMarquardt::new()
        .with_ftol(options.tolerance)
        .with_xtol(options.tolerance)
        .with_patience(options.patience.max(1));
    // The problems: one per realization, or one over the ensemble mean.
    let problems: Vec<(u64, usize)> = match options.mode {
        FitMode::PerRealization => (0..options.realizations as u64).map(|r| (r, 1)).collect(),
        FitMode::Ensemble => vec![(0, options.realizations)],
    };
    progress.problems.store(problems.len(), Ordering::Relaxed);
    progress.evaluation_limit.store(
        problems.len() * options.patience.max(1) * (options.free.len() + 1),
        Ordering::Relaxed,
    );
    let fits: Vec<Result<RealizationFit, EvalError>> = problems
        .into_par_iter()
        .map(|(first, count)| {
            let objective = Objective::new(
                scene,
                library,
                data,
                &options.free,
                &options.ensemble,
                first,
                count,
            )?;
            let u0 = DVector::from_iterator(
                start.len(),
                options
                    .free
                    .iter()
                    .zip(&start)
                    .map(|(p, &x)| p.to_internal(x)),
            );
            let mut problem = Problem {
                objective: &objective,
                u: u0.clone(),
                residuals: None,
                error: None,
                progress,
            };
            problem.set_params(&u0);
            let (problem, report) = lm.minimize(problem);
            let (converged, mut reason) = termination_words(&report.termination);
            if let Some(e) = &problem.error {
                reason = format!("{reason}: {e}");
            }
            let x = problem.x(&problem.u);
            let fit = summary::realization_fit(
                &objective,
                &x,
                converged,
                reason,
                report.number_of_evaluations,
            );
            progress
                .realizations_done
                .fetch_add(count, Ordering::Relaxed);
            progress.problems_done.fetch_add(1, Ordering::Relaxed);
            fit
        })
        .collect();
    if progress.cancel.load(Ordering::Relaxed) {
        return Err(ChannelFitError::Cancelled);
    }
    let fits: Vec<RealizationFit> = fits.into_iter().collect::<Result<_, _>>()?;
    summary::combine(scene, &options.free, &start, fits, data, options.mode)
}

/// The scene's predicted current for every sweep of `data` with `scene`'s channels, leak
/// subtracted as the fit does, averaged over `realizations` realizations: the fitted
/// prediction to lay over the recording.
pub fn predicted_sweeps(
    scene: &Scene,
    library: &Arc<DeformationLibrary>,
    data: &FitData,
    realizations: usize,
    ensemble: &EnsembleOptions,
) -> Result<Vec<Vec<f64>>, EvalError> {
    Objective::new(scene, library, data, &[], ensemble, 0, realizations.max(1))?.predict(&[])
}
