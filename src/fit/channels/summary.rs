//! What a channel fit reports: per realization, the estimate with its standard errors and
//! convergence; across realizations, the mean, the spread and a 95 % interval.
//!
//! **Standard errors of one realization.** With the Jacobian J of the residuals r at the
//! optimum x̂ (forward differences in x), the covariance is the heteroscedasticity- and
//! autocorrelation-consistent sandwich (Newey–West):
//! `Cov = m/(m − k) · (JᵀJ)⁻¹ B (JᵀJ)⁻¹`, `B = Σ_t r_t² j_t j_tᵀ + Σ_{ℓ=1}^{L} (1 − ℓ/(L+1))
//! Σ_t r_t r_{t−ℓ} (j_t j_{t−ℓ}ᵀ + j_{t−ℓ} j_tᵀ)`, sums within each sweep. The textbook
//! `s² (JᵀJ)⁻¹` assumes noise of one variance at every sample, uncorrelated; a patch
//! recording has neither: the channel noise grows with the open channels, so it is largest
//! exactly during the responses that carry the information, and the amplifier's filter and
//! any misfit correlate neighbouring samples. The columns in B are the leak-adjusted ones
//! of [`leak_adjusted_columns`]: the recording is leak-subtracted by the mean of each
//! sweep's first samples, so those samples' noise reaches every residual of the sweep. L is
//! the number of leading lags at which the residuals' autocorrelation exceeds 0.05 (at most
//! 200; 0 for white noise). A parameter at a bound is held there: it has no standard error,
//! and the others' come from the remaining columns. Synthetic recoveries with the demo's
//! noise (tests/fit_channels.rs) cover the truth at the nominal rate with this covariance;
//! without the leak adjustment the intervals of g1 covered 13 of 20.
//!
//! **Across realizations.** A cell has one population, unknown; each realization is a
//! draw of it, and each realization's estimate is what the data say under that draw. The
//! reported value is the mean over the N converged realizations (the paper's estimate);
//! its 95 % interval is a prediction interval for the estimate under one more draw — the
//! cell's own — plus the noise: `mean ± t₀.₉₇₅,N−1 √((1 + 1/N) SD² + SE²)`, with SD the
//! spread across realizations and SE² the mean squared standard error. With one
//! realization the spread is unknown and the interval is `± 1.96 SE` (noise only), which
//! the report says.

use serde::Serialize;

use super::data::FitData;
use super::objective::{EvalError, Objective};
use super::params::{Bound, FitParam};
use super::{ChannelFitError, FitMode};
use crate::fit::numeric::student_t_quantile;
use crate::scene::Scene;

/// Largest lag summed in the autocorrelation inflation.
pub const MAX_LAG: usize = 200;

/// Autocorrelations below this end the sum.
pub const MIN_CORRELATION: f64 = 0.05;

/// One realization's fit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RealizationFit {
    /// The realization (index of the population drawn from the scene's seed); the first
    /// of the run in an ensemble fit.
    pub realization: u64,
    /// Realizations whose mean current was fitted (1 in a fit per realization).
    pub count: usize,
    /// The fitted values, in the order of the free parameters.
    pub values: Vec<f64>,
    /// Their standard errors (None at a bound, or when JᵀJ is singular).
    pub standard_errors: Vec<Option<f64>>,
    /// Which bound each parameter ended at, if any.
    pub at_bound: Vec<Option<Bound>>,
    /// Whether the optimizer converged.
    pub converged: bool,
    /// Why it stopped, in words.
    pub reason: String,
    /// Residual evaluations the optimizer made (Jacobian columns not counted).
    pub evaluations: usize,
    /// RMS residual at the optimum, pA.
    pub rms_residual_pa: f64,
    /// Lags of residual autocorrelation the covariance counts (L; 0: white residuals).
    pub correlation_lags: usize,
    /// Why the standard errors are missing, when they are.
    pub covariance_note: Option<String>,
}

/// One parameter across realizations.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParamEstimate {
    /// The parameter.
    pub param: FitParam,
    /// Where the fit started (the scene's value).
    pub start: f64,
    /// Mean over the converged realizations.
    pub value: f64,
    /// SD across the converged realizations (0 with one).
    pub spread: f64,
    /// Root-mean-square standard error within a realization (None when no realization
    /// has one).
    pub standard_error: Option<f64>,
    /// The 95 % interval, clipped to the bounds (None without any uncertainty estimate).
    pub interval: Option<(f64, f64)>,
    /// Converged realizations in which it ended at a bound.
    pub at_bound: usize,
    /// Which bound, when the mean itself lies at one.
    pub mean_at_bound: Option<Bound>,
}

impl ParamEstimate {
    /// Whether `v` lies in the interval.
    pub fn covers(&self, v: f64) -> bool {
        self.interval.is_some_and(|(lo, hi)| v >= lo && v <= hi)
    }
}

/// The whole fit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChannelFit {
    /// What was fitted: each realization, or the ensemble mean.
    pub mode: FitMode,
    /// The free parameters.
    pub free: Vec<FitParam>,
    /// One row per free parameter.
    pub estimates: Vec<ParamEstimate>,
    /// Every realization's fit, converged or not.
    pub realizations: Vec<RealizationFit>,
    /// Realizations that converged (and were averaged).
    pub converged: usize,
    /// Sweeps and samples fitted.
    pub sweeps: usize,
    /// Samples fitted.
    pub samples: usize,
    /// Mean RMS residual of the converged realizations, pA.
    pub rms_residual_pa: f64,
    /// The scene with the fitted means.
    #[serde(skip)]
    pub scene: Scene,
    /// Sweeps left out (excluded), with reasons.
    pub left_out: Vec<(String, String)>,
    /// Where the stimulus came from.
    pub stimulus_source: String,
}

impl ChannelFit {
    /// The free parameters that ended at a bound in some realization, in words.
    pub fn bound_warnings(&self) -> Vec<String> {
        self.estimates
            .iter()
            .filter(|e| e.at_bound > 0 || e.mean_at_bound.is_some())
            .map(|e| {
                let (lo, hi) = e.param.bounds();
                format!(
                    "{} ended at a bound ([{lo}, {hi}]) in {} of {} converged realizations{}: \
                     the data do not bound it from that side; fix it (leave it out of \
                     --free) or check the scene",
                    e.param,
                    e.at_bound,
                    self.converged,
                    match e.mean_at_bound {
                        Some(Bound::Lower) => ", and its mean is at the lower bound",
                        Some(Bound::Upper) => ", and its mean is at the upper bound",
                        None => "",
                    }
                )
            })
            .collect()
    }
}

/// The sweeps' sample ranges within the concatenated residuals.
fn sweep_ranges(data: &FitData) -> Vec<std::ops::Range<usize>> {
    let mut offset = 0;
    data.sweeps
        .iter()
        .map(|s| {
            let r = offset..offset + s.recorded_pa.len();
            offset = r.end;
            r
        })
        .collect()
}

/// L: the leading lags at which the residuals' autocorrelation (within sweeps) exceeds
/// [`MIN_CORRELATION`], at most [`MAX_LAG`].
pub fn correlation_lags(residuals: &[f64], data: &FitData) -> usize {
    let ranges = sweep_ranges(data);
    let mut den = 0.0f64;
    let means: Vec<f64> = ranges
        .iter()
        .map(|r| residuals[r.clone()].iter().sum::<f64>() / r.len().max(1) as f64)
        .collect();
    for (r, m) in ranges.iter().zip(&means) {
        den += residuals[r.clone()]
            .iter()
            .map(|v| (v - m) * (v - m))
            .sum::<f64>();
    }
    if den <= 0.0 {
        return 0;
    }
    for lag in 1..=MAX_LAG {
        let num: f64 = ranges
            .iter()
            .zip(&means)
            .filter(|(r, _)| r.len() > lag)
            .map(|(r, m)| {
                let x = &residuals[r.clone()];
                (lag..x.len())
                    .map(|i| (x[i] - m) * (x[i - lag] - m))
                    .sum::<f64>()
            })
            .sum();
        if num / den <= MIN_CORRELATION {
            return lag - 1;
        }
    }
    MAX_LAG
}

/// The columns through which each RECORDED sample's noise reaches the estimate: the
/// Jacobian's columns, less, in each sweep's leak window, that sweep's column sum spread
/// over the window's samples.
///
/// The recording is leak-subtracted by the mean of its first samples (the leak window of
/// [`FitData`]), so one sample's noise e_t enters every residual of its sweep: its own
/// residual, and, when t lies in the window, all of them through the subtracted mean. At
/// the truth the residuals are `−(e_t − ē_window)`, and the score `Jᵀr` is
/// `−Σ_t (j_t − 1[t ∈ window] Σ_s j_s / n_window) e_t`: these adjusted columns carry
/// independent noise, so they belong in the sandwich's middle. With the plain columns the
/// window's mean — one number shared by a whole sweep, whose noise over a response of
/// hundreds of samples outweighs the samples' own — would be counted as if it averaged
/// away (the intervals came out 1.7× too narrow in g1 on synthetic recordings).
pub fn leak_adjusted_columns(columns: &[Vec<f64>], data: &FitData) -> Vec<Vec<f64>> {
    let ranges = sweep_ranges(data);
    columns
        .iter()
        .map(|col| {
            let mut out = col.clone();
            for (range, sweep) in ranges.iter().zip(&data.sweeps) {
                let n = sweep.baseline_samples.clamp(1, range.len().max(1));
                if range.is_empty() {
                    continue;
                }
                let total: f64 = col[range.clone()].iter().sum();
                let share = total / n as f64;
                for v in &mut out[range.start..range.start + n] {
                    *v -= share;
                }
            }
            out
        })
        .collect()
}

/// The Newey–West middle matrix B (row-major, k × k) of the columns `columns` (one per
/// parameter) and residuals `r`, with `lags` Bartlett-weighted lags, within sweeps.
fn sandwich_middle(
    columns: &[&[f64]],
    r: &[f64],
    ranges: &[std::ops::Range<usize>],
    lags: usize,
) -> Vec<f64> {
    let k = columns.len();
    let mut b = vec![0.0; k * k];
    for range in ranges {
        for t in range.clone() {
            for a in 0..k {
                for c in 0..k {
                    b[a * k + c] += r[t] * r[t] * columns[a][t] * columns[c][t];
                }
            }
        }
        for lag in 1..=lags {
            let w = 1.0 - lag as f64 / (lags + 1) as f64;
            for t in range.start + lag..range.end {
                let rr = w * r[t] * r[t - lag];
                for a in 0..k {
                    for c in 0..k {
                        b[a * k + c] += rr
                            * (columns[a][t] * columns[c][t - lag]
                                + columns[a][t - lag] * columns[c][t]);
                    }
                }
            }
        }
    }
    b
}

/// Inverse of a small symmetric positive-definite matrix (row-major, k × k) by
/// Cholesky; None when it is not positive definite (the parameters are not separately
/// determined by the data).
fn spd_inverse(a: &[f64], k: usize) -> Option<Vec<f64>> {
    let m = nalgebra::DMatrix::from_row_slice(k, k, a);
    let chol = nalgebra::Cholesky::new(m)?;
    let inv = chol.inverse();
    if inv.iter().any(|v| !v.is_finite()) {
        return None;
    }
    Some(inv.transpose().as_slice().to_vec())
}

/// The summary of one realization at its optimum `x`.
pub fn realization_fit(
    objective: &Objective<'_>,
    x: &[f64],
    converged: bool,
    reason: String,
    evaluations: usize,
) -> Result<RealizationFit, EvalError> {
    let free = objective.free();
    let r = objective.residuals(x)?;
    let m = r.len();
    let ss: f64 = r.iter().map(|v| v * v).sum();
    let rms_residual_pa = (ss / m.max(1) as f64).sqrt();
    let at_bound: Vec<Option<Bound>> = free.iter().zip(x).map(|(p, &v)| p.at_bound(v)).collect();
    let interior: Vec<usize> = (0..free.len()).filter(|&j| at_bound[j].is_none()).collect();
    let lags = correlation_lags(&r, objective.data());
    let mut standard_errors = vec![None; free.len()];
    let mut covariance_note = None;
    if interior.is_empty() {
        covariance_note = Some("every free parameter is at a bound".to_string());
    } else if m <= interior.len() {
        covariance_note = Some("fewer samples than parameters".to_string());
    } else {
        let columns = objective.jacobian(x, &r)?;
        let k = interior.len();
        let mut jtj = vec![0.0; k * k];
        for (a, &ja) in interior.iter().enumerate() {
            for (b, &jb) in interior.iter().enumerate().skip(a) {
                let v: f64 = columns[ja]
                    .iter()
                    .zip(&columns[jb])
                    .map(|(p, q)| p * q)
                    .sum();
                jtj[a * k + b] = v;
                jtj[b * k + a] = v;
            }
        }
        match spd_inverse(&jtj, k) {
            Some(inv) => {
                let adjusted = leak_adjusted_columns(&columns, objective.data());
                let cols: Vec<&[f64]> = interior.iter().map(|&j| adjusted[j].as_slice()).collect();
                let b = sandwich_middle(&cols, &r, &sweep_ranges(objective.data()), lags);
                let scale = m as f64 / (m - k) as f64;
                for (a, &j) in interior.iter().enumerate() {
                    // (A⁻¹ B A⁻¹)_aa
                    let mut var = 0.0;
                    for p in 0..k {
                        for q in 0..k {
                            var += inv[a * k + p] * b[p * k + q] * inv[q * k + a];
                        }
                    }
                    let var = scale * var;
                    standard_errors[j] = (var.is_finite() && var >= 0.0).then(|| var.sqrt());
                }
            }
            None => {
                covariance_note = Some(
                    "JᵀJ is singular at the optimum: the data do not determine these \
                     parameters separately"
                        .to_string(),
                )
            }
        }
    }
    Ok(RealizationFit {
        realization: objective.realization(),
        count: objective.count(),
        values: x.to_vec(),
        standard_errors,
        at_bound,
        converged,
        reason,
        evaluations,
        rms_residual_pa,
        correlation_lags: lags,
        covariance_note,
    })
}

/// Averages the converged realizations of a fit of `free` (started at `start`) on `data`
/// into the parameter table and the fitted scene.
pub fn combine(
    scene: &Scene,
    free: &[FitParam],
    start: &[f64],
    fits: Vec<RealizationFit>,
    data: &FitData,
    mode: FitMode,
) -> Result<ChannelFit, ChannelFitError> {
    let used: Vec<&RealizationFit> = fits.iter().filter(|f| f.converged).collect();
    if used.is_empty() {
        return Err(ChannelFitError::NotConverged {
            realizations: fits.len(),
            first_reason: fits
                .first()
                .map_or_else(|| "no realizations".to_string(), |f| f.reason.clone()),
        });
    }
    let n = used.len();
    let t = if n > 1 {
        student_t_quantile(0.95, n - 1)
    } else {
        1.959_963_984_540_054
    };
    let mut fitted = scene.clone();
    let estimates: Vec<ParamEstimate> = free
        .iter()
        .enumerate()
        .map(|(j, &param)| {
            let values: Vec<f64> = used.iter().map(|f| f.values[j]).collect();
            let value = values.iter().sum::<f64>() / n as f64;
            let spread = if n > 1 {
                (values.iter().map(|v| (v - value).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
            } else {
                0.0
            };
            let ses: Vec<f64> = used.iter().filter_map(|f| f.standard_errors[j]).collect();
            let standard_error = (!ses.is_empty())
                .then(|| (ses.iter().map(|s| s * s).sum::<f64>() / ses.len() as f64).sqrt());
            let se2 = standard_error.map_or(0.0, |s| s * s);
            let var = if n > 1 {
                (1.0 + 1.0 / n as f64) * spread * spread + se2
            } else {
                se2
            };
            let (lo, hi) = param.bounds();
            let interval = (n > 1 || standard_error.is_some()).then(|| {
                let half = t * var.sqrt();
                ((value - half).max(lo), (value + half).min(hi))
            });
            param.set(&mut fitted.channels, value);
            ParamEstimate {
                param,
                start: start[j],
                value,
                spread,
                standard_error,
                interval,
                at_bound: used.iter().filter(|f| f.at_bound[j].is_some()).count(),
                mean_at_bound: param.at_bound(value),
            }
        })
        .collect();
    fitted.channels.realizations = fits.iter().map(|f| f.count).sum::<usize>().max(1);
    let rms_residual_pa = used.iter().map(|f| f.rms_residual_pa).sum::<f64>() / n as f64;
    Ok(ChannelFit {
        mode,
        free: free.to_vec(),
        estimates,
        converged: n,
        sweeps: data.sweeps.len(),
        samples: data.samples(),
        rms_residual_pa,
        realizations: fits,
        scene: fitted,
        left_out: data.left_out.clone(),
        stimulus_source: data.stimulus_source.clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::channels::FitSweep;

    fn fit(realization: u64, values: Vec<f64>, at_bound: Vec<Option<Bound>>) -> RealizationFit {
        RealizationFit {
            realization,
            count: 1,
            standard_errors: vec![Some(0.1); values.len()],
            values,
            at_bound,
            converged: true,
            reason: "converged".into(),
            evaluations: 10,
            rms_residual_pa: 1.0,
            correlation_lags: 0,
            covariance_note: None,
        }
    }

    fn data() -> FitData {
        FitData {
            sweeps: vec![FitSweep {
                label: "s".into(),
                key: (1, 1, 1),
                sample_rate_hz: 1e4,
                depth_um: vec![0.0; 10],
                recorded_pa: vec![0.0; 10],
                baseline_samples: 2,
                leak_pa: 0.0,
            }],
            ..FitData::default()
        }
    }

    /// The combination across realizations: the mean, the SD, the prediction interval
    /// `mean ± t₀.₉₇₅,N−1 √((1 + 1/N) SD² + SE²)` (t₀.₉₇₅,₂ = 4.3027), clipped to the
    /// bounds; a parameter at a bound in a realization is counted and warned about;
    /// realizations that did not converge are left out of the mean.
    #[test]
    fn realizations_combine_into_a_prediction_interval_and_bounds_are_flagged() {
        let free = [FitParam::G0, FitParam::A];
        let mut failed = fit(3, vec![100.0, 0.5], vec![None, None]);
        failed.converged = false;
        let fits = vec![
            fit(0, vec![7.0, 0.4], vec![None, None]),
            fit(1, vec![7.2, 1.0], vec![None, Some(Bound::Upper)]),
            fit(2, vec![7.4, 0.7], vec![None, None]),
            failed,
        ];
        let out = combine(
            &Scene::default(),
            &free,
            &[7.2, 0.5],
            fits,
            &data(),
            FitMode::PerRealization,
        )
        .unwrap();
        assert_eq!(out.converged, 3);
        let g0 = &out.estimates[0];
        assert!((g0.value - 7.2).abs() < 1e-12);
        assert!((g0.spread - 0.2).abs() < 1e-12);
        let half = 4.302_652_729_911_275 * ((1.0 + 1.0 / 3.0) * 0.04 + 0.01f64).sqrt();
        let (lo, hi) = g0.interval.unwrap();
        assert!((lo - (7.2 - half)).abs() < 1e-6 && (hi - (7.2 + half)).abs() < 1e-6);
        let a = &out.estimates[1];
        assert_eq!(a.at_bound, 1);
        assert_eq!(a.interval.unwrap().0, 0.0, "clipped at the lower bound");
        assert!(a.interval.unwrap().1 <= 1.0);
        let warnings = out.bound_warnings();
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        assert!(warnings[0].starts_with("a ended at a bound ([0, 1]) in 1 of 3"));
        assert_eq!(out.scene.channels.g0, g0.value);
        // None converged: an error naming the first reason.
        let mut none = fit(0, vec![7.0, 0.4], vec![None, None]);
        none.converged = false;
        none.reason = "stopped: the evaluation limit".into();
        let err = combine(
            &Scene::default(),
            &free,
            &[7.2, 0.5],
            vec![none],
            &data(),
            FitMode::PerRealization,
        )
        .unwrap_err();
        assert!(err.to_string().contains("evaluation limit"), "{err}");
    }

    /// The lags counted: none for white residuals, about the filter's memory for
    /// residuals smoothed by a moving average of 5 samples (autocorrelation 1 − ℓ/5).
    #[test]
    fn correlation_lags_follow_the_residuals_memory() {
        let mut d = data();
        d.sweeps[0].recorded_pa = vec![0.0; 4000];
        let mut state = 12345u64;
        let mut uniform = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let white: Vec<f64> = (0..4000).map(|_| uniform()).collect();
        assert_eq!(correlation_lags(&white, &d), 0);
        let smooth: Vec<f64> = (0..4000)
            .map(|i| (0..5).map(|k| white[(i + k) % 4000]).sum::<f64>() / 5.0)
            .collect();
        // ρ_ℓ = 1 − ℓ/5 > 0.05 for ℓ ≤ 4.
        assert_eq!(correlation_lags(&smooth, &d), 4);
    }

    /// The leak-adjusted sandwich gives the variance the estimate really has. A linear
    /// one-parameter model `θ g_t` (a step response after the leak window) fitted to
    /// leak-subtracted data `e_t − ē_window` (white noise of SD σ, θ = 0): over 20 000 noise
    /// draws the closed-form least-squares estimate scatters with the variance
    /// `σ² Σ g̃² / (Σ g²)²` of the adjusted columns, within Monte-Carlo error; the plain
    /// columns' `σ² / Σ g²` is too small by the share the window's mean adds.
    #[test]
    fn leak_adjusted_sandwich_matches_the_estimates_scatter() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let (n, window, sigma) = (200usize, 30usize, 1.5f64);
        let g: Vec<f64> = (0..n)
            .map(|t| if (40..140).contains(&t) { 1.0 } else { 0.0 })
            .collect();
        let sweep = FitSweep {
            label: "s".into(),
            key: (1, 1, 1),
            sample_rate_hz: 10_000.0,
            depth_um: vec![0.0; n],
            recorded_pa: vec![0.0; n],
            baseline_samples: window,
            leak_pa: 0.0,
        };
        let data = FitData {
            sweeps: vec![sweep.clone(), sweep],
            ..FitData::default()
        };
        let column: Vec<f64> = g.iter().chain(&g).copied().collect();
        let jtj: f64 = column.iter().map(|v| v * v).sum();
        let flat = vec![sigma; 2 * n];
        let ranges = sweep_ranges(&data);
        let adjusted = leak_adjusted_columns(std::slice::from_ref(&column), &data);
        let b_adjusted = sandwich_middle(&[&adjusted[0]], &flat, &ranges, 0)[0];
        let b_plain = sandwich_middle(&[&column], &flat, &ranges, 0)[0];
        let var_adjusted = b_adjusted / (jtj * jtj);
        let var_plain = b_plain / (jtj * jtj);
        // Monte Carlo: θ̂ = Σ g y / Σ g² with y the leak-subtracted noise.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let normal = Normal::new(0.0, sigma).expect("normal");
        let draws = 20_000;
        let mut sum2 = 0.0;
        for _ in 0..draws {
            let mut num = 0.0;
            for _ in 0..2 {
                let e: Vec<f64> = (0..n).map(|_| normal.sample(&mut rng)).collect();
                let mean = e[..window].iter().sum::<f64>() / window as f64;
                num += g.iter().zip(&e).map(|(g, e)| g * (e - mean)).sum::<f64>();
            }
            sum2 += (num / jtj).powi(2);
        }
        let var_mc = sum2 / draws as f64;
        // Monte-Carlo SE of a variance: var √(2/draws) = 1 %.
        assert!(
            (var_adjusted / var_mc - 1.0).abs() < 0.04,
            "adjusted {var_adjusted} vs Monte Carlo {var_mc}"
        );
        assert!(
            var_plain / var_mc < 0.5,
            "the plain columns ({var_plain}) should miss most of the window's share ({var_mc})"
        );
    }
}
