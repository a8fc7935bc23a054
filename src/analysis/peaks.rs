//! On- and off-current peaks and their decay, measured as the lab's analysis does
//! (wormsenseLab `findMRCs.m`, heka-format.md §2.3–2.4), on plain slices so that the same
//! code measures recorded and predicted currents:
//!
//! 1. subtract the mean of the first 30 ms (`SubtractLeak`);
//! 2. smooth by a moving average of 1 ms;
//! 3. threshold = 1.5 × the SURE threshold (MATLAB `thselect(x, 'rigrsure')`) of the first
//!    100 ms of the smoothed trace;
//! 4. per stimulus, search from its start + an artifact offset (1.2 ms at 5 or 10 kHz, else
//!    1 ms) to its end + 20 ms for local maxima of |smoothed| at or above the threshold; the
//!    largest is the peak (none ⇒ amplitude 0, `detected = false`);
//! 5. activation = stimulus start → first |smoothed| ≥ |peak|/2; decay = peak → first
//!    |smoothed| ≤ |peak|/2 within 100 ms; and a single-exponential fit from the peak to the
//!    first fall below |peak|·e⁻² or 75 ms, whichever is first;
//! 6. charge = trapezoid of the baseline-subtracted current from stimulus start to its end +
//!    150 ms.
//!
//! "On" and "off" are the first and second stimulus of a sweep, as in the lab's `IdAnalysis`.

use serde::Serialize;

use super::AnalysisError;
use super::fit::{ExpFit, FitParams, fit_exponential};
use crate::protocol::{SampledSweep, Segment};

/// Settings of response measurement (defaults: the lab's).
#[derive(Debug, Clone, PartialEq)]
pub struct PeakParams {
    /// Baseline window at the start of the sweep, ms (subtracted).
    pub baseline_ms: f64,
    /// Moving-average window, ms.
    pub smooth_ms: f64,
    /// Time after a stimulus start that is skipped (artifact), ms; `None`: 1.2 ms at 5 or
    /// 10 kHz, else 1 ms, as the lab does.
    pub artifact_ms: Option<f64>,
    /// The search runs until this long after the stimulus end, ms.
    pub search_after_ms: f64,
    /// Detection threshold as a multiple of the SURE threshold of the first window.
    pub threshold_factor: f64,
    /// Window at the sweep start for the SURE threshold, ms.
    pub threshold_window_ms: f64,
    /// Longest time from the peak to half decay that is searched, ms.
    pub decay_window_ms: f64,
    /// Longest exponential-fit window, ms.
    pub fit_max_ms: f64,
    /// Charge is integrated until this long after the stimulus end, ms.
    pub charge_after_ms: f64,
}

impl Default for PeakParams {
    fn default() -> Self {
        PeakParams {
            baseline_ms: 30.0,
            smooth_ms: 1.0,
            artifact_ms: None,
            search_after_ms: 20.0,
            threshold_factor: 1.5,
            threshold_window_ms: 100.0,
            decay_window_ms: 100.0,
            fit_max_ms: 75.0,
            charge_after_ms: 150.0,
        }
    }
}

/// A stimulus edge: the time a transition starts and ends (equal for a step), ms from the
/// sweep start.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stimulus {
    /// Start of the transition, ms.
    pub start_ms: f64,
    /// End of the transition (a ramp's end; = start for a step), ms.
    pub end_ms: f64,
}

/// The stimuli of a protocol sweep: each segment that moves the level (steps, ramps, holds
/// that jump, sines).
pub fn stimuli_of_sweep(sweep: &SampledSweep) -> Vec<Stimulus> {
    sweep
        .segments
        .iter()
        .filter(|s| s.is_stimulus())
        .map(|s| Stimulus {
            start_ms: s.start_ms,
            end_ms: match s.segment {
                Segment::Ramp { .. } | Segment::Sine { .. } => s.end_ms,
                _ => s.start_ms,
            },
        })
        .collect()
}

/// One measured response.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Response {
    /// The stimulus it answers.
    pub stimulus: Stimulus,
    /// Whether a peak above threshold was found.
    pub detected: bool,
    /// Peak of the smoothed, baseline-subtracted current, pA, with its recorded sign
    /// (inward currents are negative); 0 when not detected.
    pub peak_pa: f64,
    /// Time of the peak from the sweep start, ms.
    pub peak_time_ms: Option<f64>,
    /// Stimulus start → first half-maximum, ms.
    pub activation_ms: Option<f64>,
    /// Peak → first fall to half, ms (None when it does not fall to half within the window).
    pub decay_half_ms: Option<f64>,
    /// Single exponential fitted from the peak (τ in ms, amplitude in pA).
    pub decay_fit: Option<ExpFit>,
    /// Charge carried from the stimulus start to its end + 150 ms, pC.
    pub charge_pc: f64,
}

/// All responses of one sweep, and the baseline and threshold used.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Measurement {
    /// Mean of the baseline window, pA (subtracted before measuring).
    pub baseline_pa: f64,
    /// Detection threshold on |smoothed|, pA.
    pub threshold_pa: f64,
    /// One response per stimulus, in order (first = on, second = off).
    pub responses: Vec<Response>,
}

impl Measurement {
    /// The on-response (first stimulus).
    pub fn on(&self) -> Option<&Response> {
        self.responses.first()
    }
    /// The off-response (second stimulus).
    pub fn off(&self) -> Option<&Response> {
        self.responses.get(1)
    }
}

/// MATLAB's `thselect(x, 'rigrsure')`: Stein's unbiased risk estimate threshold.
pub fn sure_threshold(x: &[f64]) -> f64 {
    let n = x.len();
    if n == 0 {
        return 0.0;
    }
    let mut sx2: Vec<f64> = x.iter().map(|v| v * v).collect();
    sx2.sort_by(f64::total_cmp);
    let mut cum = 0.0;
    let mut best = (f64::INFINITY, 0.0);
    for (i, &s) in sx2.iter().enumerate() {
        cum += s;
        let k = (i + 1) as f64;
        let risk = (n as f64 - 2.0 * k + cum + (n - 1 - i) as f64 * s) / n as f64;
        if risk < best.0 {
            best = (risk, s);
        }
    }
    best.1.sqrt()
}

/// Centred moving average over `w` samples (shorter at the ends).
pub fn moving_average(x: &[f64], w: usize) -> Vec<f64> {
    let n = x.len();
    let w = w.max(1);
    let mut prefix = Vec::with_capacity(n + 1);
    prefix.push(0.0);
    for v in x {
        prefix.push(prefix.last().copied().unwrap_or(0.0) + v);
    }
    let half = w / 2;
    (0..n)
        .map(|i| {
            let lo = i.saturating_sub(half);
            let hi = (i + w - half).min(n);
            (prefix[hi] - prefix[lo]) / (hi - lo) as f64
        })
        .collect()
}

/// Measures the responses of one sweep's current (pA, at `sample_rate_hz`, t = 0 at the
/// sweep start) to the given stimuli.
pub fn measure_responses(
    current_pa: &[f64],
    sample_rate_hz: f64,
    stimuli: &[Stimulus],
    params: &PeakParams,
) -> Result<Measurement, AnalysisError> {
    super::check_trace(current_pa, sample_rate_hz)?;
    let n = current_pa.len();
    let per_ms = sample_rate_hz * 1e-3;
    let samples = |ms: f64| -> usize { (ms * per_ms).round().max(0.0) as usize };
    let duration_ms = n as f64 / per_ms;
    for (index, s) in stimuli.iter().enumerate() {
        if !(s.start_ms.is_finite()
            && s.end_ms >= s.start_ms
            && s.start_ms < duration_ms
            && s.start_ms >= 0.0)
        {
            return Err(AnalysisError::StimulusOutside {
                index,
                start_ms: s.start_ms,
                end_ms: s.end_ms,
                duration_ms,
            });
        }
    }
    let nb = samples(params.baseline_ms).clamp(1, n);
    let baseline_pa = current_pa[..nb].iter().sum::<f64>() / nb as f64;
    let sub: Vec<f64> = current_pa.iter().map(|v| v - baseline_pa).collect();
    let smooth = moving_average(&sub, samples(params.smooth_ms).max(1));
    let nt = samples(params.threshold_window_ms).clamp(1, n);
    let threshold_pa = params.threshold_factor * sure_threshold(&smooth[..nt]);
    let artifact_ms = params.artifact_ms.unwrap_or(
        if (sample_rate_hz - 5e3).abs() < 1.0 || (sample_rate_hz - 1e4).abs() < 1.0 {
            1.2
        } else {
            1.0
        },
    );
    let abs: Vec<f64> = smooth.iter().map(|v| v.abs()).collect();
    let mut responses = Vec::with_capacity(stimuli.len());
    for stim in stimuli {
        let start = samples(stim.start_ms).min(n - 1);
        let lo = samples(stim.start_ms + artifact_ms).max(1);
        let hi = samples(stim.end_ms + params.search_after_ms).min(n - 1);
        let mut best: Option<usize> = None;
        for i in lo..hi {
            let is_peak = abs[i] > abs[i - 1]
                && abs[i] >= abs[i + 1]
                && abs[i] >= threshold_pa
                && abs[i] > 0.0;
            if is_peak && best.is_none_or(|b| abs[i] > abs[b]) {
                best = Some(i);
            }
        }
        let charge_end = samples(stim.end_ms + params.charge_after_ms).min(n - 1);
        let charge_pa_ms: f64 = (start..charge_end)
            .map(|i| 0.5 * (sub[i] + sub[i + 1]) / per_ms)
            .sum();
        let Some(p) = best else {
            responses.push(Response {
                stimulus: *stim,
                detected: false,
                peak_pa: 0.0,
                peak_time_ms: None,
                activation_ms: None,
                decay_half_ms: None,
                decay_fit: None,
                charge_pc: charge_pa_ms * 1e-3,
            });
            continue;
        };
        let peak = abs[p];
        let half = 0.5 * peak;
        let activation_ms = (start..=p)
            .find(|&i| abs[i] >= half)
            .map(|i| (i as f64 - stim.start_ms * per_ms) / per_ms);
        let decay_end = (p + samples(params.decay_window_ms)).min(n - 1);
        let decay_half_ms = (p..=decay_end)
            .find(|&i| abs[i] <= half)
            .map(|i| (i - p) as f64 / per_ms);
        let fit_end = {
            let cap = (p + samples(params.fit_max_ms)).min(n - 1);
            let floor = peak * (-2.0f64).exp();
            (p..=cap).find(|&i| abs[i] <= floor).unwrap_or(cap)
        };
        let decay_fit = if fit_end > p + 3 {
            let t: Vec<f64> = (p..=fit_end).map(|i| (i - p) as f64 / per_ms).collect();
            fit_exponential(&t, &smooth[p..=fit_end], false, &FitParams::default()).ok()
        } else {
            None
        };
        responses.push(Response {
            stimulus: *stim,
            detected: true,
            peak_pa: smooth[p],
            peak_time_ms: Some(p as f64 / per_ms),
            activation_ms,
            decay_half_ms,
            decay_fit,
            charge_pc: charge_pa_ms * 1e-3,
        });
    }
    Ok(Measurement {
        baseline_pa,
        threshold_pa,
        responses,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::Protocol;
    use rand::SeedableRng;
    use rand_distr::Distribution;

    /// A mechanoreceptor current: inward, rising with τ_rise, decaying with τ_decay,
    /// normalized so that its extreme is `peak_pa` (negative = inward).
    fn mrc(t_ms: f64, onset_ms: f64, peak_pa: f64, rise_ms: f64, decay_ms: f64) -> f64 {
        let t = t_ms - onset_ms;
        if t <= 0.0 {
            return 0.0;
        }
        let shape = |t: f64| (-t / decay_ms).exp() - (-t / rise_ms).exp();
        let t_peak = (decay_ms / rise_ms).ln() * rise_ms * decay_ms / (decay_ms - rise_ms);
        peak_pa * shape(t) / shape(t_peak)
    }

    /// (peak value, peak time, half-decay time) of the analytic current smoothed by a 1 ms
    /// boxcar, integrated finely, on a 0.02 ms grid — independent of the sampled code path.
    fn reference(onset: f64, peak: f64, decay: f64) -> (f64, f64, f64) {
        let boxcar = |t: f64| -> f64 {
            (0..1000)
                .map(|j| mrc(t - 0.5 + (j as f64 + 0.5) * 1e-3, onset, peak, 0.3, decay))
                .sum::<f64>()
                / 1000.0
        };
        let grid: Vec<(f64, f64)> = (0..1500)
            .map(|k| onset + k as f64 * 0.02)
            .map(|t| (t, boxcar(t)))
            .collect();
        let (tp, vp) = grid
            .iter()
            .copied()
            .fold((0.0, 0.0), |a, b| if b.1 < a.1 { b } else { a });
        let th = grid
            .iter()
            .find(|(t, v)| *t > tp && *v >= 0.5 * vp)
            .map_or(f64::NAN, |p| p.0);
        (vp, tp, th - tp)
    }

    fn synthetic_sweep(noise_pa: f64) -> (Vec<f64>, Vec<Stimulus>) {
        // The shipped step protocol, sweep 5: on at 100 ms, off at 400 ms, 600 ms long.
        let p = Protocol::from_file(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/protocols/steps_1_to_10um.toml"
        )))
        .unwrap();
        let sweep = p.sweep(4).unwrap();
        let stimuli = stimuli_of_sweep(&sweep);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let normal = rand_distr::Normal::new(0.0, noise_pa).unwrap();
        let leak = -6.0;
        let current = (0..sweep.command.len())
            .map(|i| {
                let t = sweep.time_ms(i);
                leak + mrc(t, 101.0, -20.0, 0.3, 8.0)
                    + mrc(t, 401.0, -12.0, 0.3, 6.0)
                    + normal.sample(&mut rng)
            })
            .collect();
        (current, stimuli)
    }

    #[test]
    fn sure_threshold_matches_hand_computation() {
        // x = [1, 2, 3]: sorted squares 1, 4, 9; risks (3 − 2k + cumsum + (n−k) s)/3:
        // k=1: (3−2+1+2·1)/3 = 4/3; k=2: (3−4+5+1·4)/3 = 8/3; k=3: (3−6+14+0)/3 = 11/3.
        assert_eq!(sure_threshold(&[1.0, -2.0, 3.0]), 1.0);
        assert_eq!(sure_threshold(&[]), 0.0);
    }

    #[test]
    fn on_and_off_peaks_and_decay_of_a_known_current() {
        let (current, stimuli) = synthetic_sweep(0.5);
        assert_eq!(stimuli.len(), 2);
        let m = measure_responses(&current, 1e4, &stimuli, &PeakParams::default()).unwrap();
        assert!((m.baseline_pa + 6.0).abs() < 0.3, "{}", m.baseline_pa);
        let on = m.on().unwrap();
        let off = m.off().unwrap();
        assert!(on.detected && off.detected);
        // The lab's 1 ms boxcar lowers a fast peak: compare with the boxcar of the analytic
        // current, integrated finely (independent of the sampled code path).
        let want_on = reference(101.0, -20.0, 8.0).0;
        let want_off = reference(401.0, -12.0, 6.0).0;
        assert!(want_on > -20.0 && want_on < -18.5, "{want_on}");
        assert!(
            (on.peak_pa - want_on).abs() < 0.5,
            "on {} vs {want_on}",
            on.peak_pa
        );
        assert!(
            (off.peak_pa - want_off).abs() < 0.5,
            "off {} vs {want_off}",
            off.peak_pa
        );
        // Analytic time of the peak: onset + ln(τd/τr) τr τd/(τd − τr).
        let t_peak = 101.0 + (8.0f64 / 0.3).ln() * 0.3 * 8.0 / 7.7;
        assert!(
            (on.peak_time_ms.unwrap() - t_peak).abs() < 0.5,
            "{:?}",
            on.peak_time_ms
        );
        let half = on.decay_half_ms.unwrap();
        let (_, _, want_half) = reference(101.0, -20.0, 8.0);
        assert!((half - want_half).abs() < 0.4, "half {half} vs {want_half}");
        eprintln!(
            "peaks: on {} pA (ref {want_on}), off {} pA (ref {want_off}), half {half} ms (ref {want_half})",
            on.peak_pa, off.peak_pa
        );
        let fit = on.decay_fit.as_ref().unwrap();
        assert!(fit.converged);
        assert!((fit.tau - 8.0).abs() / 8.0 < 0.08, "tau {}", fit.tau);
        let off_fit = off.decay_fit.as_ref().unwrap();
        assert!(
            (off_fit.tau - 6.0).abs() / 6.0 < 0.08,
            "tau {}",
            off_fit.tau
        );
        // Charge of the on-current: ∫ peak·shape = peak (τd − τr)/shape(t_peak), pA·ms.
        assert!(on.charge_pc < 0.0);
    }

    #[test]
    fn no_response_means_zero_amplitude() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let normal = rand_distr::Normal::new(0.0, 1.0).unwrap();
        let current: Vec<f64> = (0..6000).map(|_| -3.0 + normal.sample(&mut rng)).collect();
        let stimuli = [Stimulus {
            start_ms: 100.0,
            end_ms: 100.0,
        }];
        let m = measure_responses(&current, 1e4, &stimuli, &PeakParams::default()).unwrap();
        let r = &m.responses[0];
        assert!(!r.detected, "{r:?}");
        assert_eq!(r.peak_pa, 0.0);
    }

    #[test]
    fn noise_free_prediction_is_measured_too() {
        let (current, stimuli) = synthetic_sweep(1e-12);
        let m = measure_responses(&current, 1e4, &stimuli, &PeakParams::default()).unwrap();
        let on = m.on().unwrap();
        assert!(on.detected);
        let (want, want_t, want_half) = reference(101.0, -20.0, 8.0);
        assert!((on.peak_pa - want).abs() < 0.02, "{} vs {want}", on.peak_pa);
        let t = on.peak_time_ms.unwrap();
        assert!((t - want_t).abs() < 0.1, "{t} vs {want_t}");
        let half = on.decay_half_ms.unwrap();
        assert!((half - want_half).abs() < 0.15, "{half} vs {want_half}");
        // Charge: ∫ of the analytic on-current = peak (τd − τr) / shape(t_peak), pA·ms.
        let t_peak = (8.0f64 / 0.3).ln() * 0.3 * 8.0 / 7.7;
        let shape = (-t_peak / 8.0).exp() - (-t_peak / 0.3).exp();
        let want_q = -20.0 * (8.0 - 0.3) / shape * 1e-3;
        assert!(
            (on.charge_pc - want_q).abs() < 0.01 * want_q.abs(),
            "{} vs {want_q}",
            on.charge_pc
        );
    }

    #[test]
    fn bad_input_is_refused() {
        let p = PeakParams::default();
        assert!(measure_responses(&[], 1e4, &[], &p).is_err());
        assert!(measure_responses(&[0.0, f64::NAN], 1e4, &[], &p).is_err());
        assert!(measure_responses(&[0.0; 10], 0.0, &[], &p).is_err());
        let far = [Stimulus {
            start_ms: 5000.0,
            end_ms: 5000.0,
        }];
        let err = measure_responses(&[0.0; 100], 1e4, &far, &p)
            .unwrap_err()
            .to_string();
        assert!(err.contains("stimulus 1"), "{err}");
    }
}
