//! The lab's response measurements in one code path, on plain slices so that the same code
//! measures recorded and predicted currents (`wormtouch measure`, the replay view's marks).
//!
//! **Stimulus detection** from the command ([`detect_stimuli`], wormsenseLab `newStepFind.m`,
//! heka-format.md §2.5): the derivative of the command (µm per sample) smoothed by a 1 ms
//! moving average; threshold = 5 × the SURE threshold of its first 10 ms (never below
//! [`DetectParams::min_rate_um_per_ms`], so a noise-free command still works); each run above
//! it, with its ends moved in by the smoothing's half-widths, is a transition. A transition no longer than
//! rate/filter + 1 samples (2.5 kHz stimulus filter) is a step, else a ramp; size = mean of
//! 10 ms after − mean of 10 ms before (ramps: the 3 samples at the ramp's end); position = the
//! running sum of sizes; velocity = size / duration. Runs less than `merge_gap_ms` apart that
//! reverse direction at least twice are an oscillation (a sine): it is reported as its onset
//! (size = the train's mean − the 10 ms before) and its offset (the 10 ms after − the train's
//! mean), the two edges the lab's analysis answers.
//!
//! **Response measurement** ([`measure_responses`], `findMRCs.m`, heka-format.md §2.3–2.4):
//!
//! 1. subtract the mean of the first 30 ms (`SubtractLeak`; the window ends at the first
//!    stimulus if that comes earlier, as it may in a prediction);
//! 2. smooth by a moving average of 1 ms;
//! 3. threshold = 1.5 × the SURE threshold (MATLAB `thselect(x, 'rigrsure')`) of the first
//!    100 ms of the smoothed trace (ending at the first stimulus if that comes earlier);
//! 4. per stimulus, search from its start + an artifact offset (1.2 ms at 5 or 10 kHz, else
//!    1 ms) to its end + 20 ms for local maxima of |smoothed| at or above the threshold; the
//!    largest is the peak (none ⇒ amplitude 0, `detected = false`);
//! 5. activation = stimulus start → first |smoothed| ≥ |peak|/2; decay = peak → first
//!    |smoothed| ≤ |peak|/2 within 100 ms; and a single-exponential fit from the peak to the
//!    first fall below |peak|/(2e) or 75 ms, whichever is first (the brief's 1/(2e);
//!    heka-format.md reads `findMRCs.m` as 2/e, [`PeakParams::fit_floor_fraction`]);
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
    /// The fit window ends where |smoothed| first falls below this fraction of the peak.
    pub fit_floor_fraction: f64,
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
            fit_floor_fraction: 0.5 * (-1.0f64).exp(),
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
    // Baseline and threshold windows end at the first stimulus when it comes earlier.
    let first_start = stimuli
        .iter()
        .map(|s| samples(s.start_ms))
        .min()
        .unwrap_or(n)
        .max(1);
    let nb = samples(params.baseline_ms).min(first_start).clamp(1, n);
    let baseline_pa = current_pa[..nb].iter().sum::<f64>() / nb as f64;
    let sub: Vec<f64> = current_pa.iter().map(|v| v - baseline_pa).collect();
    let smooth = moving_average(&sub, samples(params.smooth_ms).max(1));
    let nt = samples(params.threshold_window_ms)
        .min(first_start)
        .clamp(1, n);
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
            let floor = peak * params.fit_floor_fraction;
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

/// Settings of stimulus detection from the command (defaults: the lab's `newStepFind.m`).
#[derive(Debug, Clone, PartialEq)]
pub struct DetectParams {
    /// Moving-average window of the derivative, ms.
    pub smooth_ms: f64,
    /// Threshold as a multiple of the SURE threshold of the first window of the derivative.
    pub threshold_factor: f64,
    /// Window at the sweep start for the noise estimate, ms.
    pub noise_window_ms: f64,
    /// Smallest threshold on the smoothed derivative, µm/ms (a noise-free command's SURE
    /// threshold is 0).
    pub min_rate_um_per_ms: f64,
    /// Step sizes are means over this long before and after the transition, ms.
    pub size_window_ms: f64,
    /// The external stimulus filter, Hz: a transition no longer than rate/filter + 1
    /// samples is a step.
    pub stimulus_filter_hz: f64,
    /// Runs closer than this are one oscillation when they reverse direction twice, ms.
    pub merge_gap_ms: f64,
}

impl Default for DetectParams {
    fn default() -> Self {
        DetectParams {
            smooth_ms: 1.0,
            threshold_factor: 5.0,
            noise_window_ms: 10.0,
            min_rate_um_per_ms: 1e-3,
            size_window_ms: 10.0,
            stimulus_filter_hz: 2500.0,
            merge_gap_ms: 2.0,
        }
    }
}

/// What kind of transition a detected stimulus is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum StimulusKind {
    /// A step: no longer than the stimulus filter's rise.
    Step,
    /// A ramp: a longer monotone transition.
    Ramp,
    /// The onset of an oscillation (a sine train).
    SineOnset,
    /// The offset of an oscillation.
    SineOffset,
}

impl StimulusKind {
    /// The kind's name as JSON and CSV write it.
    pub fn name(self) -> &'static str {
        match self {
            StimulusKind::Step => "step",
            StimulusKind::Ramp => "ramp",
            StimulusKind::SineOnset => "sine-onset",
            StimulusKind::SineOffset => "sine-offset",
        }
    }
}

/// A stimulus found in the command: the lab's `newStepFind` row.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DetectedStimulus {
    /// Step, ramp, or a sine's onset or offset.
    pub kind: StimulusKind,
    /// Start of the transition, ms from the sweep start.
    pub start_ms: f64,
    /// End of the transition, ms from the sweep start.
    pub stop_ms: f64,
    /// Size of the movement, µm (positive: indenting).
    pub size_um: f64,
    /// Position after the movement (running sum of sizes within the sweep), µm.
    pub position_um: f64,
    /// Size / duration (one sample when the transition is shorter), µm/s.
    pub velocity_um_per_s: f64,
}

impl DetectedStimulus {
    /// The search window of the response measurement.
    pub fn window(&self) -> Stimulus {
        Stimulus {
            start_ms: self.start_ms,
            end_ms: self.stop_ms,
        }
    }
}

/// Finds the stimuli in a command sampled at `sample_rate_hz` (µm, or any unit: sizes come
/// out in it), as the lab's `newStepFind.m` does (module docs).
pub fn detect_stimuli(
    command_um: &[f64],
    sample_rate_hz: f64,
    params: &DetectParams,
) -> Result<Vec<DetectedStimulus>, AnalysisError> {
    super::check_trace(command_um, sample_rate_hz)?;
    let n = command_um.len();
    if n < 3 {
        return Ok(Vec::new());
    }
    let per_ms = sample_rate_hz * 1e-3;
    let samples = |ms: f64| -> usize { (ms * per_ms).round().max(1.0) as usize };
    let mut deriv = Vec::with_capacity(n);
    deriv.push(0.0);
    deriv.extend(command_um.windows(2).map(|w| w[1] - w[0]));
    let w = samples(params.smooth_ms);
    let smooth = moving_average(&deriv, w);
    let nn = samples(params.noise_window_ms).min(n);
    let threshold = (params.threshold_factor * sure_threshold(&smooth[1..nn.max(2)]))
        .max(params.min_rate_um_per_ms / per_ms);
    // Runs above threshold: (first, last, sign).
    let mut runs: Vec<(usize, usize, f64)> = Vec::new();
    let mut i = 0;
    while i < n {
        if smooth[i].abs() > threshold {
            let sign = smooth[i].signum();
            let s = i;
            while i + 1 < n && smooth[i + 1].abs() > threshold && smooth[i + 1].signum() == sign {
                i += 1;
            }
            runs.push((s, i, sign));
        }
        i += 1;
    }
    // A one-sample edge between samples e − 1 and e lifts the smoothed derivative over
    // [e − (w − 1)/2, e + w/2]: the run's ends moved in give e back at both ends.
    let edges = |r: &(usize, usize, f64)| -> (usize, usize) {
        let (a, b) = (r.0 + (w - 1) / 2, r.1.saturating_sub(w / 2));
        if a <= b {
            (a, b)
        } else {
            let m = (a + b) / 2;
            (m, m)
        }
    };
    // Mean of samples lo..hi (indices, clamped to the trace; at least one sample).
    let mean = |lo: isize, hi: isize| -> f64 {
        let lo = lo.clamp(0, n as isize - 1) as usize;
        let hi = (hi.max(0) as usize).clamp(lo + 1, n);
        command_um[lo..hi].iter().sum::<f64>() / (hi - lo) as f64
    };
    let win = (params.size_window_ms * per_ms).round().max(1.0) as isize;
    let step_samples = sample_rate_hz / params.stimulus_filter_hz + 1.0;
    let gap = params.merge_gap_ms * per_ms;
    let mut out: Vec<DetectedStimulus> = Vec::new();
    let mut position = 0.0;
    let mut push = |kind, start: usize, stop: usize, size: f64, out: &mut Vec<DetectedStimulus>| {
        position += size;
        let duration_s = (stop - start).max(1) as f64 / sample_rate_hz;
        out.push(DetectedStimulus {
            kind,
            start_ms: start as f64 / per_ms,
            stop_ms: stop as f64 / per_ms,
            size_um: size,
            position_um: position,
            velocity_um_per_s: size / duration_s,
        });
    };
    let mut k = 0;
    while k < runs.len() {
        // The train of runs that follow each other within the merge gap.
        let mut j = k;
        while j + 1 < runs.len() && (runs[j + 1].0 - runs[j].1) as f64 <= gap {
            j += 1;
        }
        let reversals = runs[k..=j].windows(2).filter(|p| p[0].2 != p[1].2).count();
        if reversals >= 2 {
            let (start, first_stop) = edges(&runs[k]);
            let (last_start, stop) = edges(&runs[j]);
            let (a, b) = (start as isize, stop as isize);
            let level = mean(a, b + 1);
            let before = mean(a - win, a);
            let after = mean(b + 1, b + 1 + win);
            push(
                StimulusKind::SineOnset,
                start,
                first_stop,
                level - before,
                &mut out,
            );
            push(
                StimulusKind::SineOffset,
                last_start,
                stop,
                after - level,
                &mut out,
            );
        } else {
            for r in &runs[k..=j] {
                let (start, stop) = edges(r);
                let (a, b) = (start as isize, stop as isize);
                let before = mean(a - win, a);
                let (kind, size) = if (stop - start) as f64 <= step_samples {
                    (StimulusKind::Step, mean(b + 1, b + 1 + win) - before)
                } else {
                    (StimulusKind::Ramp, mean(b - 1, b + 2) - before)
                };
                push(kind, start, stop, size, &mut out);
            }
        }
        k = j + 1;
    }
    Ok(out)
}

/// The stimuli of a sweep's command and the responses of its current to them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepMeasurement {
    /// The stimuli found in the command, in order.
    pub stimuli: Vec<DetectedStimulus>,
    /// The responses, one per stimulus.
    pub measurement: Measurement,
}

/// Detects the stimuli in `command_um` (at `command_rate_hz`) and measures the responses of
/// `current_pa` (at `current_rate_hz`, same sweep start) to them: the one measurement of
/// recorded and predicted currents.
pub fn measure_sweep(
    command_um: &[f64],
    command_rate_hz: f64,
    current_pa: &[f64],
    current_rate_hz: f64,
    detect: &DetectParams,
    peaks: &PeakParams,
) -> Result<SweepMeasurement, AnalysisError> {
    let stimuli = detect_stimuli(command_um, command_rate_hz, detect)?;
    super::check_trace(current_pa, current_rate_hz)?;
    let duration_ms = current_pa.len() as f64 * 1e3 / current_rate_hz;
    let windows: Vec<Stimulus> = stimuli
        .iter()
        .filter(|s| s.start_ms < duration_ms)
        .map(|s| s.window())
        .collect();
    let measurement = measure_responses(current_pa, current_rate_hz, &windows, peaks)?;
    Ok(SweepMeasurement {
        stimuli: stimuli.into_iter().take(windows.len()).collect(),
        measurement,
    })
}

#[cfg(test)]
mod tests;
