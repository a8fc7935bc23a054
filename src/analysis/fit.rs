//! Single-exponential fits, `y(t) = A e^{−t/τ} (+ C)`, by variable projection: for a fixed τ
//! the amplitude (and offset) are linear and solved exactly, so the least-squares problem is
//! a one-dimensional minimization over ln τ — a grid scan to bracket the minimum, then a
//! golden-section search. Robust to noise (no log transform, so no bias) and to bad starting
//! guesses, and it always reports whether it converged.

use serde::Serialize;

/// Settings of an exponential fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitParams {
    /// Smallest τ considered, as a fraction of the sample spacing.
    pub tau_min_samples: f64,
    /// Largest τ considered, as a multiple of the window length.
    pub tau_max_windows: f64,
    /// Grid points of the initial scan over ln τ.
    pub grid: usize,
    /// Stop when the bracket on ln τ is narrower than this.
    pub tol_ln_tau: f64,
    /// Most golden-section iterations.
    pub max_iters: usize,
}

impl Default for FitParams {
    fn default() -> Self {
        FitParams {
            tau_min_samples: 0.1,
            tau_max_windows: 100.0,
            grid: 64,
            tol_ln_tau: 1e-9,
            max_iters: 200,
        }
    }
}

/// The result of an exponential fit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExpFit {
    /// Amplitude A at t = 0 (the window's first time), in the data's unit.
    pub amplitude: f64,
    /// Time constant τ, in the unit of the times given.
    pub tau: f64,
    /// Offset C (0 when fitted without offset).
    pub offset: f64,
    /// RMS residual, in the data's unit.
    pub rms_residual: f64,
    /// Golden-section iterations used.
    pub iterations: usize,
    /// Whether the bracket closed to the tolerance inside the τ range (false when the
    /// best τ sits at the range's edge or the iterations ran out).
    pub converged: bool,
}

/// Why a fit could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    /// Too few points.
    #[error("exponential fit: {points} points; need at least {needed}")]
    TooFewPoints {
        /// Points given.
        points: usize,
        /// Points needed.
        needed: usize,
    },
    /// Times and values differ in length.
    #[error("exponential fit: {times} times but {values} values")]
    LengthMismatch {
        /// Times given.
        times: usize,
        /// Values given.
        values: usize,
    },
    /// A time or value is NaN or infinite.
    #[error("exponential fit: point {index} is not finite")]
    NotFinite {
        /// Index of the point.
        index: usize,
    },
    /// Times are not strictly increasing.
    #[error("exponential fit: times must increase strictly (point {index})")]
    NotIncreasing {
        /// Index of the first offending point.
        index: usize,
    },
}

/// Linear least squares of y on the basis for a given τ: returns (A, C, rss).
fn project(t: &[f64], y: &[f64], tau: f64, with_offset: bool) -> (f64, f64, f64) {
    let t0 = t[0];
    let e: Vec<f64> = t.iter().map(|ti| (-(ti - t0) / tau).exp()).collect();
    let (a, c) = if with_offset {
        let n = t.len() as f64;
        let se: f64 = e.iter().sum();
        let see: f64 = e.iter().map(|v| v * v).sum();
        let sy: f64 = y.iter().sum();
        let sey: f64 = e.iter().zip(y).map(|(a, b)| a * b).sum();
        let det = see * n - se * se;
        if det.abs() < 1e-300 {
            (0.0, sy / n)
        } else {
            ((sey * n - se * sy) / det, (see * sy - se * sey) / det)
        }
    } else {
        let see: f64 = e.iter().map(|v| v * v).sum();
        let sey: f64 = e.iter().zip(y).map(|(a, b)| a * b).sum();
        (if see > 0.0 { sey / see } else { 0.0 }, 0.0)
    };
    let rss = e
        .iter()
        .zip(y)
        .map(|(ei, yi)| (yi - a * ei - c).powi(2))
        .sum();
    (a, c, rss)
}

/// Fits `y = A e^{−(t − t₀)/τ} (+ C)` to the points, t₀ = the first time.
pub fn fit_exponential(
    t: &[f64],
    y: &[f64],
    with_offset: bool,
    params: &FitParams,
) -> Result<ExpFit, FitError> {
    if t.len() != y.len() {
        return Err(FitError::LengthMismatch {
            times: t.len(),
            values: y.len(),
        });
    }
    let needed = if with_offset { 4 } else { 3 };
    if t.len() < needed {
        return Err(FitError::TooFewPoints {
            points: t.len(),
            needed,
        });
    }
    if let Some(index) = t
        .iter()
        .zip(y)
        .position(|(a, b)| !a.is_finite() || !b.is_finite())
    {
        return Err(FitError::NotFinite { index });
    }
    if let Some(i) = t.windows(2).position(|w| w[1] <= w[0]) {
        return Err(FitError::NotIncreasing { index: i + 1 });
    }
    let span = t[t.len() - 1] - t[0];
    let dt_min = t
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold(f64::INFINITY, f64::min);
    let lo = (dt_min * params.tau_min_samples).ln();
    let hi = (span * params.tau_max_windows).ln();
    let rss = |ln_tau: f64| project(t, y, ln_tau.exp(), with_offset).2;
    // Scan.
    let m = params.grid.max(3);
    let grid: Vec<f64> = (0..m)
        .map(|i| lo + (hi - lo) * i as f64 / (m - 1) as f64)
        .collect();
    let values: Vec<f64> = grid.iter().map(|&g| rss(g)).collect();
    let best = values
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map_or(0, |(i, _)| i);
    let at_edge = best == 0 || best == m - 1;
    let mut a = grid[best.saturating_sub(1)];
    let mut b = grid[(best + 1).min(m - 1)];
    // Golden section on [a, b].
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let mut x1 = b - g * (b - a);
    let mut x2 = a + g * (b - a);
    let mut f1 = rss(x1);
    let mut f2 = rss(x2);
    let mut iterations = 0;
    while (b - a) > params.tol_ln_tau && iterations < params.max_iters {
        iterations += 1;
        if f1 < f2 {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - g * (b - a);
            f1 = rss(x1);
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + g * (b - a);
            f2 = rss(x2);
        }
    }
    let ln_tau = 0.5 * (a + b);
    let tau = ln_tau.exp();
    let (amplitude, offset, rss_best) = project(t, y, tau, with_offset);
    Ok(ExpFit {
        amplitude,
        tau,
        offset,
        rms_residual: (rss_best / t.len() as f64).sqrt(),
        iterations,
        converged: !at_edge && (b - a) <= params.tol_ln_tau,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::Distribution;

    fn samples(
        a: f64,
        tau: f64,
        c: f64,
        n: usize,
        dt: f64,
        noise: f64,
        seed: u64,
    ) -> (Vec<f64>, Vec<f64>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let normal = rand_distr::Normal::new(0.0, noise.max(1e-300)).unwrap();
        let t: Vec<f64> = (0..n).map(|i| 3.0 + i as f64 * dt).collect();
        let y = t
            .iter()
            .map(|ti| {
                a * (-(ti - 3.0) / tau).exp()
                    + c
                    + if noise > 0.0 {
                        normal.sample(&mut rng)
                    } else {
                        0.0
                    }
            })
            .collect();
        (t, y)
    }

    #[test]
    fn exact_exponential_is_recovered() {
        let (t, y) = samples(-25.0, 12.5, 0.0, 750, 0.1, 0.0, 1);
        let fit = fit_exponential(&t, &y, false, &FitParams::default()).unwrap();
        assert!(fit.converged);
        assert!((fit.tau - 12.5).abs() < 1e-6, "{}", fit.tau);
        assert!((fit.amplitude + 25.0).abs() < 1e-6, "{}", fit.amplitude);
    }

    #[test]
    fn noisy_exponential_within_one_percent() {
        // Peak 30 pA, τ = 15 ms, 1 pA noise, 75 ms window at 10 kHz.
        let (t, y) = samples(30.0, 15.0, 0.0, 750, 0.1, 1.0, 2);
        let fit = fit_exponential(&t, &y, false, &FitParams::default()).unwrap();
        eprintln!(
            "noisy exponential: tau {} ms vs 15 ms, {} iterations",
            fit.tau, fit.iterations
        );
        assert!(fit.converged);
        assert!((fit.tau - 15.0).abs() / 15.0 < 0.01, "{}", fit.tau);
        assert!((fit.rms_residual - 1.0).abs() < 0.1, "{}", fit.rms_residual);
    }

    #[test]
    fn offset_is_fitted_when_asked() {
        let (t, y) = samples(10.0, 4.0, -2.0, 400, 0.1, 0.05, 3);
        let fit = fit_exponential(&t, &y, true, &FitParams::default()).unwrap();
        assert!((fit.tau - 4.0).abs() / 4.0 < 0.01, "{}", fit.tau);
        assert!((fit.offset + 2.0).abs() < 0.02, "{}", fit.offset);
        // Without the offset the same data give a biased τ.
        let biased = fit_exponential(&t, &y, false, &FitParams::default()).unwrap();
        assert!((biased.tau - 4.0).abs() / 4.0 > 0.05, "{}", biased.tau);
    }

    #[test]
    fn flat_data_do_not_converge() {
        let t: Vec<f64> = (0..50).map(|i| i as f64).collect();
        let y = vec![1.0; 50];
        let fit = fit_exponential(&t, &y, false, &FitParams::default()).unwrap();
        assert!(!fit.converged, "{fit:?}");
    }

    #[test]
    fn bad_input_is_refused() {
        let p = FitParams::default();
        assert_eq!(
            fit_exponential(&[0.0, 1.0], &[1.0, 0.5], false, &p),
            Err(FitError::TooFewPoints {
                points: 2,
                needed: 3
            })
        );
        assert!(matches!(
            fit_exponential(&[0.0, 1.0, 2.0], &[1.0, f64::NAN, 0.2], false, &p),
            Err(FitError::NotFinite { index: 1 })
        ));
        assert!(matches!(
            fit_exponential(&[0.0, 1.0, 1.0], &[1.0, 0.5, 0.2], false, &p),
            Err(FitError::NotIncreasing { index: 2 })
        ));
        assert!(matches!(
            fit_exponential(&[0.0, 1.0, 2.0], &[1.0, 0.5], false, &p),
            Err(FitError::LengthMismatch { .. })
        ));
    }
}
