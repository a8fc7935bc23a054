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

    /// A command through a one-pole smoothing of ~0.1 ms (a filtered rig command), with
    /// Gaussian noise of `noise_um`, at 10 kHz.
    fn command(level: impl Fn(f64) -> f64, n: usize, noise_um: f64, seed: u64) -> Vec<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let normal = rand_distr::Normal::new(0.0, noise_um.max(1e-300)).unwrap();
        let a = (-1.0f64 / 1.0).exp(); // τ = 1 sample = 0.1 ms
        let mut y = level(0.0);
        (0..n)
            .map(|i| {
                y = a * y + (1.0 - a) * level(i as f64 * 0.1);
                y + if noise_um > 0.0 {
                    normal.sample(&mut rng)
                } else {
                    0.0
                }
            })
            .collect()
    }

    fn kinds(found: &[DetectedStimulus]) -> Vec<StimulusKind> {
        found.iter().map(|s| s.kind).collect()
    }

    #[test]
    fn steps_are_found_with_their_edges_sizes_and_positions() {
        // 0 → 4 µm at 100 ms, back at 400 ms; 0.0012 µm noise (0.5 mV at 0.408 V/µm).
        let c = command(
            |t| {
                if (100.0..400.0).contains(&t) {
                    4.0
                } else {
                    0.0
                }
            },
            6000,
            0.0012,
            3,
        );
        let found = detect_stimuli(&c, 1e4, &DetectParams::default()).unwrap();
        assert_eq!(
            kinds(&found),
            [StimulusKind::Step, StimulusKind::Step],
            "{found:?}"
        );
        let (on, off) = (found[0], found[1]);
        assert!((on.start_ms - 100.0).abs() <= 0.3, "{on:?}");
        assert!((off.start_ms - 400.0).abs() <= 0.3, "{off:?}");
        assert!(on.stop_ms - on.start_ms <= 0.5, "{on:?}");
        assert!((on.size_um - 4.0).abs() < 0.01 && (off.size_um + 4.0).abs() < 0.01);
        assert!(on.position_um > 3.99 && off.position_um.abs() < 0.01);
        // The 0.1 ms filter spreads the edge over ~0.5 ms.
        assert!(on.velocity_um_per_s > 4.0 / 0.6e-3, "{on:?}");
    }

    #[test]
    fn ramps_report_their_duration_and_velocity() {
        // A ramp 0 → 6 µm from 100 to 130 ms (200 µm/s), held, then a step back at 300 ms.
        let level = |t: f64| match t {
            t if t < 100.0 => 0.0,
            t if t < 130.0 => (t - 100.0) * 0.2,
            t if t < 300.0 => 6.0,
            _ => 0.0,
        };
        let c = command(level, 5000, 0.0012, 4);
        let found = detect_stimuli(&c, 1e4, &DetectParams::default()).unwrap();
        assert_eq!(
            kinds(&found),
            [StimulusKind::Ramp, StimulusKind::Step],
            "{found:?}"
        );
        let r = found[0];
        assert!(
            (r.start_ms - 100.0).abs() < 0.5 && (r.stop_ms - 130.0).abs() < 0.5,
            "{r:?}"
        );
        assert!((r.size_um - 6.0).abs() < 0.05, "{r:?}");
        assert!((r.velocity_um_per_s - 200.0).abs() < 5.0, "{r:?}");
        assert!((found[1].size_um + 6.0).abs() < 0.02);
    }

    #[test]
    fn a_pre_indentation_family_gives_cumulative_positions() {
        // 5 µm pre-indentation at 100 ms, +2 at 350, −2 at 550, −5 at 700 (the PrePulse
        // protocol).
        let level = |t: f64| match t {
            t if t < 100.0 => 0.0,
            t if t < 350.0 => 5.0,
            t if t < 550.0 => 7.0,
            t if t < 700.0 => 5.0,
            _ => 0.0,
        };
        let c = command(level, 9000, 0.0012, 5);
        let found = detect_stimuli(&c, 1e4, &DetectParams::default()).unwrap();
        assert_eq!(found.len(), 4, "{found:?}");
        let want = [
            (100.0, 5.0, 5.0),
            (350.0, 2.0, 7.0),
            (550.0, -2.0, 5.0),
            (700.0, -5.0, 0.0),
        ];
        for (f, (t, size, pos)) in found.iter().zip(want) {
            assert_eq!(f.kind, StimulusKind::Step);
            assert!((f.start_ms - t).abs() <= 0.3, "{f:?}");
            assert!((f.size_um - size).abs() < 0.01, "{f:?}");
            assert!((f.position_um - pos).abs() < 0.02, "{f:?}");
        }
    }

    #[test]
    fn a_sine_is_its_onset_and_offset() {
        // A step to 3 µm at 100 ms with a 1 µm, 100 Hz sine on it until 400 ms, then back.
        let level = |t: f64| match t {
            t if (100.0..400.0).contains(&t) => {
                3.0 + (2.0 * std::f64::consts::PI * (t - 100.0) / 10.0).sin()
            }
            _ => 0.0,
        };
        for noise in [0.0, 0.0012] {
            let c = command(level, 6000, noise, 6);
            let found = detect_stimuli(&c, 1e4, &DetectParams::default()).unwrap();
            assert_eq!(
                kinds(&found),
                [StimulusKind::SineOnset, StimulusKind::SineOffset],
                "{found:?}"
            );
            assert!((found[0].start_ms - 100.0).abs() <= 0.3, "{found:?}");
            assert!((found[1].start_ms - 400.0).abs() <= 0.3, "{found:?}");
            assert!(found[1].stop_ms - 400.0 <= 1.0, "{found:?}");
            assert!((found[0].size_um - 3.0).abs() < 0.02, "{found:?}");
            assert!((found[1].size_um + 3.0).abs() < 0.02, "{found:?}");
            assert!(found[1].position_um.abs() < 0.02);
        }
    }

    #[test]
    fn a_flat_command_has_no_stimulus() {
        let c = command(|_| 1.0, 3000, 0.0012, 7);
        assert!(
            detect_stimuli(&c, 1e4, &DetectParams::default())
                .unwrap()
                .is_empty()
        );
        let flat = vec![0.0; 3000];
        assert!(
            detect_stimuli(&flat, 1e4, &DetectParams::default())
                .unwrap()
                .is_empty()
        );
        assert!(detect_stimuli(&[0.0, f64::NAN, 0.0], 1e4, &DetectParams::default()).is_err());
    }

    #[test]
    fn measure_sweep_finds_stimuli_and_responses_together() {
        let (current, _) = synthetic_sweep(0.5);
        // The shipped protocol's edges at 100 and 400 ms, 10 µm.
        let c = command(
            |t| {
                if (100.0..400.0).contains(&t) {
                    10.0
                } else {
                    0.0
                }
            },
            current.len(),
            0.0012,
            8,
        );
        let m = measure_sweep(
            &c,
            1e4,
            &current,
            1e4,
            &DetectParams::default(),
            &PeakParams::default(),
        )
        .unwrap();
        assert_eq!(m.stimuli.len(), 2);
        let on = m.measurement.on().unwrap();
        let want_on = reference(101.0, -20.0, 8.0).0;
        assert!(
            (on.peak_pa - want_on).abs() < 0.5,
            "{} vs {want_on}",
            on.peak_pa
        );
        let tau = on.decay_fit.as_ref().unwrap().tau;
        assert!((tau - 8.0).abs() / 8.0 < 0.08, "tau {tau}");
    }
}
