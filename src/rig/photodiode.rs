//! Photodiode calibration: µm per volt from a calibration sweep of known steps.
//!
//! The lab calibrates each rig with command steps of known size (0, 2.5, 5, 7.5, 10 µm),
//! reads the photodiode's steady-state voltage at each, and fits a line (heka-format.md
//! §2.5). The stimulator is mounted at 17° from vertical and the photodiode sees the probe's
//! motion along its own axis, so the lab divides the step sizes by cos 17° to get the axial
//! displacement the photodiode saw (MODEL.md §3). We do the same: the fit is PD volts
//! against **axial** µm, stored as [`PhotodiodeCalibration::axial_um_per_volt`], and
//! [`PhotodiodeCalibration::depth_um`] multiplies back by cos 17°, so that depths come out
//! in the units of the commanded steps (the protocol's µm).
//!
//! Plateau detection is robust to noise and to the filtered edges: the trace is smoothed by a
//! moving average, samples whose centred difference exceeds a multiple of the noise level
//! (estimated from the median absolute first difference) are marked as moving, runs of
//! still samples longer than a minimum form plateaus, and each plateau's level is the median
//! of its inner part. Adjacent plateaus whose levels do not differ significantly are merged.

use serde::{Deserialize, Serialize};

use super::RigError;

/// Settings of plateau detection.
#[derive(Debug, Clone, PartialEq)]
pub struct PlateauParams {
    /// Moving-average window, ms (the lab's analysis smooths over 1 ms).
    pub smooth_ms: f64,
    /// Shortest plateau kept, ms.
    pub min_plateau_ms: f64,
    /// A sample is moving when its centred difference exceeds this many noise SDs.
    pub motion_threshold_sd: f64,
    /// Fraction of each plateau discarded at both ends before taking its level.
    pub trim_fraction: f64,
}

impl Default for PlateauParams {
    fn default() -> Self {
        PlateauParams {
            smooth_ms: 1.0,
            min_plateau_ms: 20.0,
            motion_threshold_sd: 8.0,
            trim_fraction: 0.2,
        }
    }
}

/// One detected plateau of a calibration trace.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plateau {
    /// First sample of the plateau.
    pub start: usize,
    /// One past the last sample.
    pub end: usize,
    /// Median level over the trimmed plateau, V.
    pub level_v: f64,
}

/// A photodiode calibration: axial µm per PD volt, and how well the line fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhotodiodeCalibration {
    /// Axial probe displacement per photodiode volt, µm/V.
    pub axial_um_per_volt: f64,
    /// Photodiode voltage at zero displacement, V.
    pub offset_v: f64,
    /// Mounting angle of the stimulator from vertical used in the fit, degrees.
    pub mounting_angle_deg: f64,
    /// The commanded step depths the fit used, µm.
    pub steps_um: Vec<f64>,
    /// The plateau voltages measured at those steps, V.
    pub levels_v: Vec<f64>,
    /// RMS residual of the fit, in axial µm.
    pub rms_residual_um: f64,
}

impl PhotodiodeCalibration {
    /// Depth (in the commanded steps' µm) for a photodiode voltage.
    pub fn depth_um(&self, volts: f64) -> f64 {
        (volts - self.offset_v)
            * self.axial_um_per_volt
            * self.mounting_angle_deg.to_radians().cos()
    }

    /// Depths for a whole photodiode trace.
    pub fn depths_um(&self, volts: &[f64]) -> Vec<f64> {
        volts.iter().map(|&v| self.depth_um(v)).collect()
    }
}

/// Finds the plateaus of a calibration trace sampled at `sample_rate_hz`.
pub fn detect_plateaus(
    samples_v: &[f64],
    sample_rate_hz: f64,
    params: &PlateauParams,
) -> Result<Vec<Plateau>, RigError> {
    if let Some(i) = samples_v.iter().position(|v| !v.is_finite()) {
        return Err(RigError::Calibration(format!(
            "photodiode sample {i} is not a finite number"
        )));
    }
    let n = samples_v.len();
    let w = ((params.smooth_ms * 1e-3 * sample_rate_hz).round() as usize).max(1);
    let min_len = ((params.min_plateau_ms * 1e-3 * sample_rate_hz).round() as usize).max(3);
    if n < 2 * min_len {
        return Err(RigError::Calibration(format!(
            "calibration trace has {n} samples; need at least {} (two plateaus of {} ms)",
            2 * min_len,
            params.min_plateau_ms
        )));
    }
    // Moving average (centred, window w) through a prefix sum.
    let mut prefix = Vec::with_capacity(n + 1);
    prefix.push(0.0);
    for v in samples_v {
        prefix.push(prefix.last().copied().unwrap_or(0.0) + v);
    }
    let half = w / 2;
    let smooth: Vec<f64> = (0..n)
        .map(|i| {
            let lo = i.saturating_sub(half);
            let hi = (i + w - half).min(n);
            (prefix[hi] - prefix[lo]) / (hi - lo) as f64
        })
        .collect();
    // Noise SD of the raw samples from the median absolute first difference.
    let mut diffs: Vec<f64> = samples_v.windows(2).map(|p| (p[1] - p[0]).abs()).collect();
    let mad = median(&mut diffs);
    let sigma = 1.4826 * mad / std::f64::consts::SQRT_2;
    // The centred difference of the smoothed trace over ±w has SD ≈ σ √(2/w).
    let sd_diff = sigma * (2.0 / w as f64).sqrt();
    let range = samples_v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        - samples_v.iter().copied().fold(f64::INFINITY, f64::min);
    let threshold = (params.motion_threshold_sd * sd_diff).max(1e-9 * range.max(1e-300));
    let moving: Vec<bool> = (0..n)
        .map(|i| {
            let lo = i.saturating_sub(w);
            let hi = (i + w).min(n - 1);
            (smooth[hi] - smooth[lo]).abs() > threshold
        })
        .collect();
    let mut plateaus: Vec<Plateau> = Vec::new();
    let mut i = 0;
    while i < n {
        if moving[i] {
            i += 1;
            continue;
        }
        let start = i;
        while i < n && !moving[i] {
            i += 1;
        }
        if i - start >= min_len {
            plateaus.push(make_plateau(samples_v, start, i, params.trim_fraction));
        }
    }
    // Merge neighbours whose levels do not differ significantly.
    let mut merged: Vec<Plateau> = Vec::new();
    for p in plateaus {
        if let Some(last) = merged.last_mut() {
            let len = (p.end - p.start).min(last.end - last.start) as f64;
            let se = sigma * (2.0 / len.max(1.0)).sqrt();
            if (p.level_v - last.level_v).abs() < (params.motion_threshold_sd * se).max(1e-12) {
                let start = last.start;
                *last = make_plateau(samples_v, start, p.end, params.trim_fraction);
                continue;
            }
        }
        merged.push(p);
    }
    Ok(merged)
}

fn make_plateau(samples: &[f64], start: usize, end: usize, trim: f64) -> Plateau {
    let len = end - start;
    let cut = ((len as f64) * trim.clamp(0.0, 0.45)) as usize;
    let mut inner: Vec<f64> = samples[start + cut..end - cut].to_vec();
    Plateau {
        start,
        end,
        level_v: median(&mut inner),
    }
}

fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f64::total_cmp);
    let m = values.len() / 2;
    if values.len() % 2 == 1 {
        values[m]
    } else {
        0.5 * (values[m - 1] + values[m])
    }
}

/// Fits a photodiode calibration to a trace holding, in order, the commanded depths
/// `steps_um` (the lab's staircase 0, 2.5, 5, 7.5, 10 µm, or any sequence; one plateau per
/// entry, a return to an earlier depth is its own entry).
pub fn fit_photodiode(
    samples_v: &[f64],
    sample_rate_hz: f64,
    steps_um: &[f64],
    mounting_angle_deg: f64,
    params: &PlateauParams,
) -> Result<PhotodiodeCalibration, RigError> {
    let plateaus = detect_plateaus(samples_v, sample_rate_hz, params)?;
    if plateaus.len() != steps_um.len() {
        return Err(RigError::Calibration(format!(
            "found {} plateaus in the photodiode trace (levels {:?} V), expected {} for the steps {:?} µm",
            plateaus.len(),
            plateaus.iter().map(|p| p.level_v).collect::<Vec<_>>(),
            steps_um.len(),
            steps_um
        )));
    }
    let levels: Vec<f64> = plateaus.iter().map(|p| p.level_v).collect();
    fit_levels(steps_um, &levels, mounting_angle_deg)
}

/// Least-squares line through (commanded depth, plateau voltage) pairs: volts = offset +
/// gain · axial µm, axial = depth / cos(angle).
pub fn fit_levels(
    steps_um: &[f64],
    levels_v: &[f64],
    mounting_angle_deg: f64,
) -> Result<PhotodiodeCalibration, RigError> {
    if steps_um.len() != levels_v.len() || steps_um.len() < 2 {
        return Err(RigError::Calibration(format!(
            "need at least two (step, level) pairs of equal count, got {} steps and {} levels",
            steps_um.len(),
            levels_v.len()
        )));
    }
    if !(mounting_angle_deg.is_finite() && mounting_angle_deg.abs() < 80.0) {
        return Err(RigError::Calibration(format!(
            "mounting angle {mounting_angle_deg}° out of range: expected |angle| < 80°"
        )));
    }
    let cos = mounting_angle_deg.to_radians().cos();
    let x: Vec<f64> = steps_um.iter().map(|s| s / cos).collect();
    let n = x.len() as f64;
    let mx = x.iter().sum::<f64>() / n;
    let my = levels_v.iter().sum::<f64>() / n;
    let sxx: f64 = x.iter().map(|xi| (xi - mx).powi(2)).sum();
    let sxy: f64 = x
        .iter()
        .zip(levels_v)
        .map(|(xi, yi)| (xi - mx) * (yi - my))
        .sum();
    if sxx <= 0.0 || !sxx.is_finite() {
        return Err(RigError::Calibration(format!(
            "the calibration steps {steps_um:?} µm do not span a range; need two different depths"
        )));
    }
    let gain = sxy / sxx;
    if gain == 0.0 || !gain.is_finite() {
        return Err(RigError::Calibration(format!(
            "photodiode levels {levels_v:?} V do not change with the steps: gain {gain} V/µm"
        )));
    }
    let offset = my - gain * mx;
    let rss: f64 = x
        .iter()
        .zip(levels_v)
        .map(|(xi, yi)| ((yi - offset - gain * xi) / gain).powi(2))
        .sum();
    Ok(PhotodiodeCalibration {
        axial_um_per_volt: 1.0 / gain,
        offset_v: offset,
        mounting_angle_deg,
        steps_um: steps_um.to_vec(),
        levels_v: levels_v.to_vec(),
        rms_residual_um: (rss / n).sqrt(),
    })
}

/// Settings of the lab's per-sweep calibration (`PDCalibTest.m`): one sweep per known step.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepCalibrationParams {
    /// Each sweep's photodiode signal is referred to its mean over the first this many ms.
    pub baseline_ms: f64,
    /// Start of the steady-state window, ms from the sweep start (the lab: sample 1750 at
    /// 10 kHz).
    pub steady_start_ms: f64,
    /// End of the steady-state window, ms (the lab: sample 2249 at 10 kHz).
    pub steady_end_ms: f64,
}

impl Default for SweepCalibrationParams {
    fn default() -> Self {
        SweepCalibrationParams {
            baseline_ms: 30.0,
            steady_start_ms: 175.0,
            steady_end_ms: 225.0,
        }
    }
}

/// Fits a photodiode calibration the lab's way: sweep k holds the commanded depth
/// `steps_um[k]`; its level is the median over the steady-state window minus the mean of
/// its baseline, so drifts between sweeps cancel.
pub fn fit_photodiode_sweeps(
    sweeps_v: &[&[f64]],
    sample_rate_hz: f64,
    steps_um: &[f64],
    mounting_angle_deg: f64,
    params: &SweepCalibrationParams,
) -> Result<PhotodiodeCalibration, RigError> {
    if sweeps_v.len() != steps_um.len() {
        return Err(RigError::Calibration(format!(
            "{} photodiode sweeps for {} steps {:?} µm; need one sweep per step",
            sweeps_v.len(),
            steps_um.len(),
            steps_um
        )));
    }
    if !(sample_rate_hz.is_finite() && sample_rate_hz > 0.0) {
        return Err(RigError::Calibration(format!(
            "sample rate {sample_rate_hz} Hz: expected a positive number"
        )));
    }
    let at = |ms: f64| (ms * 1e-3 * sample_rate_hz).round().max(0.0) as usize;
    let (b, lo, hi) = (
        at(params.baseline_ms).max(1),
        at(params.steady_start_ms),
        at(params.steady_end_ms),
    );
    if hi <= lo {
        return Err(RigError::Calibration(format!(
            "steady-state window {}–{} ms is empty",
            params.steady_start_ms, params.steady_end_ms
        )));
    }
    let mut levels = Vec::with_capacity(sweeps_v.len());
    for (k, sweep) in sweeps_v.iter().enumerate() {
        if sweep.len() < hi.max(b) {
            return Err(RigError::Calibration(format!(
                "photodiode sweep {} has {} samples; the steady-state window ends at sample {hi}",
                k + 1,
                sweep.len()
            )));
        }
        if let Some(i) = sweep.iter().position(|v| !v.is_finite()) {
            return Err(RigError::Calibration(format!(
                "photodiode sweep {}: sample {i} is not a finite number",
                k + 1
            )));
        }
        let base = sweep[..b].iter().sum::<f64>() / b as f64;
        let mut steady = sweep[lo..hi].to_vec();
        levels.push(median(&mut steady) - base);
    }
    fit_levels(steps_um, &levels, mounting_angle_deg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::{RigCalibration, RigSettings};
    use rand::SeedableRng;
    use rand_distr::Distribution;

    /// A calibration staircase as the rig would record it: commanded depths held 200 ms
    /// each, through the 2.5 kHz command filter, seen by a photodiode of axial gain
    /// `gain_v_per_um` along the 17°-tilted axis, plus Gaussian noise.
    fn synthetic_sweep(steps: &[f64], gain_v_per_um: f64, offset_v: f64, noise_v: f64) -> Vec<f64> {
        let fs = 1e4;
        let hold = 2000;
        let command: Vec<f64> = steps
            .iter()
            .flat_map(|&s| std::iter::repeat_n(s, hold))
            .collect();
        let motion = RigSettings::default().motion(&command, fs).unwrap();
        let cos = 17f64.to_radians().cos();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let noise = rand_distr::Normal::new(0.0, noise_v).unwrap();
        motion
            .iter()
            .map(|d| offset_v + gain_v_per_um * d / cos + noise.sample(&mut rng))
            .collect()
    }

    #[test]
    fn recovers_known_factor_from_noisy_sweep() {
        let steps = [0.0, 2.5, 5.0, 7.5, 10.0];
        let gain = 0.35; // V per axial µm
        // 0.1 V noise: 0.29 axial µm per sample, 8 % of the smallest step.
        let pd = synthetic_sweep(&steps, gain, -0.12, 0.1);
        let cal = fit_photodiode(&pd, 1e4, &steps, 17.0, &PlateauParams::default()).unwrap();
        let want = 1.0 / gain;
        let rel = (cal.axial_um_per_volt - want).abs() / want;
        eprintln!(
            "photodiode: {} µm/V vs {want} µm/V, rel {rel:.2e}",
            cal.axial_um_per_volt
        );
        assert!(
            rel < 0.005,
            "{} µm/V vs {want} ({rel})",
            cal.axial_um_per_volt
        );
        assert!((cal.offset_v + 0.12).abs() < 0.01, "{}", cal.offset_v);
        // A PD voltage converts back to the commanded depth (the cos 17° cancels).
        let v = -0.12 + gain * 6.0 / 17f64.to_radians().cos();
        assert!((cal.depth_um(v) - 6.0).abs() < 0.03, "{}", cal.depth_um(v));
        // Without the angle the factor would be off by 1/cos 17° = 4.6 %.
        let flat = fit_photodiode(&pd, 1e4, &steps, 0.0, &PlateauParams::default()).unwrap();
        assert!((flat.axial_um_per_volt * gain - 17f64.to_radians().cos()).abs() < 0.005);
    }

    #[test]
    fn steps_down_and_returns_are_plateaus_too() {
        let steps = [0.0, 10.0, 0.0, 5.0, 0.0];
        let pd = synthetic_sweep(&steps, -0.2, 0.3, 0.01);
        let cal = fit_photodiode(&pd, 1e4, &steps, 17.0, &PlateauParams::default()).unwrap();
        assert!(
            (cal.axial_um_per_volt + 5.0).abs() / 5.0 < 0.005,
            "{}",
            cal.axial_um_per_volt
        );
    }

    #[test]
    fn wrong_plateau_count_is_refused_with_counts() {
        let pd = synthetic_sweep(&[0.0, 2.5, 5.0], 0.35, 0.0, 0.01);
        let err = fit_photodiode(
            &pd,
            1e4,
            &[0.0, 2.5, 5.0, 7.5],
            17.0,
            &PlateauParams::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("found 3 plateaus") && err.contains("expected 4"),
            "{err}"
        );
    }

    #[test]
    fn degenerate_inputs_are_refused() {
        assert!(fit_levels(&[5.0, 5.0], &[1.0, 1.1], 17.0).is_err());
        assert!(fit_levels(&[0.0, 5.0], &[1.0, 1.0], 17.0).is_err());
        assert!(fit_levels(&[0.0], &[1.0], 17.0).is_err());
        let err = detect_plateaus(&[0.0, f64::NAN, 1.0], 1e4, &PlateauParams::default())
            .unwrap_err()
            .to_string();
        assert!(err.contains("sample 1"), "{err}");
    }

    #[test]
    fn calibration_metadata_round_trips_bit_for_bit() {
        let cal = fit_levels(&[0.0, 2.5, 5.0], &[0.1, 0.9123456789, 1.7000001], 17.0).unwrap();
        let rig = RigCalibration {
            settings: RigSettings::default(),
            photodiode: Some(cal),
        };
        let map = rig.to_metadata();
        assert_eq!(RigCalibration::from_metadata(&map).unwrap(), rig);
        let json = serde_json::to_string(&rig).unwrap();
        assert_eq!(serde_json::from_str::<RigCalibration>(&json).unwrap(), rig);
        let mut broken = map.clone();
        broken.insert("volts_per_um".into(), "fast".into());
        let err = RigCalibration::from_metadata(&broken)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("volts_per_um") && err.contains("\"fast\""),
            "{err}"
        );
        broken.remove("volts_per_um");
        let err = RigCalibration::from_metadata(&broken)
            .unwrap_err()
            .to_string();
        assert!(err.contains("missing key \"volts_per_um\""), "{err}");
    }

    #[test]
    fn per_sweep_calibration_the_lab_way() {
        // One 300 ms sweep per step: at rest 50 ms, then the step; each sweep with its own
        // photodiode drift (offset) that the baseline removes.
        let steps = [0.0, 2.5, 5.0, 7.5, 10.0];
        let gain = 0.42;
        let cos = 17f64.to_radians().cos();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let noise = rand_distr::Normal::new(0.0, 0.05).unwrap();
        let sweeps: Vec<Vec<f64>> = steps
            .iter()
            .enumerate()
            .map(|(k, &s)| {
                let command: Vec<f64> = (0..3000).map(|i| if i >= 500 { s } else { 0.0 }).collect();
                let motion = RigSettings::default().motion(&command, 1e4).unwrap();
                motion
                    .iter()
                    .map(|d| 0.3 * k as f64 + gain * d / cos + noise.sample(&mut rng))
                    .collect()
            })
            .collect();
        let refs: Vec<&[f64]> = sweeps.iter().map(|v| v.as_slice()).collect();
        let params = SweepCalibrationParams::default();
        let cal = fit_photodiode_sweeps(&refs, 1e4, &steps, 17.0, &params).unwrap();
        let rel = (cal.axial_um_per_volt * gain - 1.0).abs();
        assert!(rel < 0.005, "{} ({rel})", cal.axial_um_per_volt);
        let err = fit_photodiode_sweeps(&refs[..3], 1e4, &steps, 17.0, &params)
            .unwrap_err()
            .to_string();
        assert!(err.contains("3 photodiode sweeps for 5 steps"), "{err}");
        let short = [&sweeps[0][..100], &sweeps[1][..100]];
        let err = fit_photodiode_sweeps(&short, 1e4, &steps[..2], 17.0, &params)
            .unwrap_err()
            .to_string();
        assert!(err.contains("sweep 1 has 100 samples"), "{err}");
    }
}
