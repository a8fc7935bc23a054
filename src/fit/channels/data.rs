//! What a channel fit is fitted to: for each included sweep, the stimulus depth the model
//! is driven by (the one stimulus path, [`crate::stimulus::sweep_stimulus`]) and the
//! recorded current after leak subtraction, sample for sample.
//!
//! Leak subtraction is the lab's (`analysis::measure_responses`): the mean current over the
//! first [`PeakParams::baseline_ms`] of the sweep, ended at the first stimulus when that
//! comes earlier, is subtracted. The prediction is treated the same way over the same
//! samples, so the model's resting channel current (part of the holding current a real cell
//! shows) cancels as well.

use crate::analysis::{DetectParams, Exclusions, PeakParams, detect_stimuli};
use crate::sources::{Recording, SeriesAddress, TraceKind};
use crate::stimulus::{Drive, RecordingRig, sweep_stimulus};

/// One sweep of the fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitSweep {
    /// Which sweep, for messages and tables ("cell 1, series 1, sweep 3").
    pub label: String,
    /// Cell, series and sweep, from 1.
    pub key: (usize, usize, usize),
    /// Sample rate of both traces, Hz.
    pub sample_rate_hz: f64,
    /// Indentation depth per sample, µm.
    pub depth_um: Vec<f64>,
    /// Recorded current per sample after leak subtraction, pA.
    pub recorded_pa: Vec<f64>,
    /// Samples of the leak-subtraction window at the sweep's start.
    pub baseline_samples: usize,
    /// The leak (holding) current that was subtracted, pA.
    pub leak_pa: f64,
}

/// The sweeps of a fit and the ones left out.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FitData {
    /// The sweeps fitted.
    pub sweeps: Vec<FitSweep>,
    /// Sweeps left out, with the reason (excluded by the sidecar).
    pub left_out: Vec<(String, String)>,
    /// Where the stimulus came from, in words (the first sweep's).
    pub stimulus_source: String,
}

/// Why a recording gives nothing to fit.
#[derive(Debug, thiserror::Error)]
pub enum FitDataError {
    /// The series asked for is not in the recording.
    #[error("{0}")]
    NoSeries(String),
    /// The sweep has no stimulus the model could be driven by.
    #[error(transparent)]
    Stimulus(#[from] crate::stimulus::StimulusError),
    /// A sweep cannot be fitted (no current trace, a wrong unit, traces that do not line
    /// up, no movement of the probe).
    #[error("{at}: {why}")]
    Sweep {
        /// The sweep.
        at: String,
        /// What is wrong.
        why: String,
    },
    /// Every sweep of the series is excluded.
    #[error("{0}: every sweep is excluded (see the .exclude sidecar); nothing to fit")]
    AllExcluded(String),
}

impl FitData {
    /// Total samples over all sweeps.
    pub fn samples(&self) -> usize {
        self.sweeps.iter().map(|s| s.recorded_pa.len()).sum()
    }

    /// Deepest depth any sweep reaches, µm.
    pub fn max_depth_um(&self) -> f64 {
        self.sweeps
            .iter()
            .flat_map(|s| s.depth_um.iter())
            .fold(0.0f64, |m, &w| m.max(w))
    }

    /// The depth a fit's deformation library reaches, µm: the deepest sample plus 0.5 µm,
    /// rounded up to a whole µm, as `predict` asks for (so a fit shares `predict`'s cached
    /// library, and the library's depths stay whole multiples of the channels' depth step).
    pub fn library_depth_um(&self) -> f64 {
        (self.max_depth_um() + 0.5).ceil().max(1.0)
    }

    /// The included sweeps of the series at each of `series` of `recording` (named
    /// `file` in messages), their stimulus by the command on `rig`.
    pub fn from_recording(
        recording: &Recording,
        file: &str,
        series: &[SeriesAddress],
        rig: &RecordingRig,
        exclusions: &Exclusions,
    ) -> Result<FitData, FitDataError> {
        let mut data = FitData::default();
        for address in series {
            let (cell, si) = (address.cell, address.series);
            let s = recording
                .series_at(*address)
                .map_err(|why| FitDataError::NoSeries(format!("{file}: {why}")))?;
            let before = data.sweeps.len();
            for (wi, sweep) in s.sweeps.iter().enumerate() {
                let label = format!("cell {cell}, series {si}, sweep {}", wi + 1);
                let at = format!("{file}: {label}");
                if exclusions.is_excluded(cell, si, wi + 1) {
                    let reason = exclusions
                        .reason(crate::analysis::SweepKey {
                            cell,
                            series: si,
                            sweep: wi + 1,
                        })
                        .unwrap_or("excluded")
                        .to_string();
                    data.left_out.push((label, reason));
                    continue;
                }
                let stim = sweep_stimulus(s, sweep, rig, Drive::Command, &at)?;
                if data.stimulus_source.is_empty() {
                    data.stimulus_source = stim.source.to_string();
                }
                let bad = |why: String| FitDataError::Sweep {
                    at: at.clone(),
                    why,
                };
                let current = sweep
                    .trace(TraceKind::Current)
                    .ok_or_else(|| bad("no current trace".to_string()))?;
                if current.unit != "A" {
                    return Err(bad(format!(
                        "current trace {:?} is in {:?}: expected A",
                        current.label, current.unit
                    )));
                }
                let rate = current.sample_rate_hz();
                if (rate - stim.sample_rate_hz).abs() > 1e-6 * rate {
                    return Err(bad(format!(
                        "the current is sampled at {rate} Hz and the stimulus at {} Hz: a fit \
                         needs them sample for sample",
                        stim.sample_rate_hz
                    )));
                }
                if let Some(i) = current.samples.iter().position(|v| !v.is_finite()) {
                    return Err(bad(format!("current sample {i} is not a finite number")));
                }
                let n = current.samples.len().min(stim.depth_um.len());
                let depth_um = stim.depth_um[..n].to_vec();
                let current_pa: Vec<f64> = current.samples[..n].iter().map(|a| a * 1e12).collect();
                let stimuli = detect_stimuli(&depth_um, rate, &DetectParams::default())
                    .map_err(|e| bad(format!("stimulus detection: {e}")))?;
                let Some(first) = stimuli.first() else {
                    return Err(bad(
                        "the probe does not move in this sweep (no stimulus detected in the \
                         command): nothing for the channels to respond to"
                            .to_string(),
                    ));
                };
                let per_ms = rate * 1e-3;
                let first_start = ((first.start_ms * per_ms).round().max(0.0) as usize).max(1);
                let baseline_samples = ((PeakParams::default().baseline_ms * per_ms).round()
                    as usize)
                    .min(first_start)
                    .clamp(1, n.max(1));
                if n < 2 * baseline_samples {
                    return Err(bad(format!(
                        "only {n} samples: too short to fit after a {baseline_samples}-sample \
                         leak window"
                    )));
                }
                let leak_pa =
                    current_pa[..baseline_samples].iter().sum::<f64>() / baseline_samples as f64;
                data.sweeps.push(FitSweep {
                    label,
                    key: (cell, si, wi + 1),
                    sample_rate_hz: rate,
                    depth_um,
                    recorded_pa: current_pa.iter().map(|v| v - leak_pa).collect(),
                    baseline_samples,
                    leak_pa,
                });
            }
            if data.sweeps.len() == before && !s.sweeps.is_empty() {
                return Err(FitDataError::AllExcluded(format!(
                    "{file}: cell {cell}, series {si}"
                )));
            }
        }
        Ok(data)
    }
}
