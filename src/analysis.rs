//! Analysis of recorded and predicted currents: recording QC, on/off peaks and decay, and
//! exponential fits.
//!
//! * `qc`: holding current, holding potential and series resistance per sweep and series
//!   against the paper's inclusion criteria ([`QcSettings`], [`qc_recording`]).
//! * `measure`: stimulus detection from the command and response measurement as the lab's
//!   analysis does them ([`detect_stimuli`], [`measure_responses`], [`measure_sweep`] on
//!   plain slices, so recorded and predicted currents go through the same code).
//! * `peaks`: the exact peak after each movement of a noise-free depth trace, relative to
//!   the current before it ([`find_peaks`]; what a prediction reports of itself).
//! * `exclusions`: the sweep-exclusion sidecar beside a recording ([`Exclusions`]).
//! * `metadata`: the lab's per-cell metadata sheet and `--where` filters ([`MetadataSheet`]).
//! * `fit`: single-exponential fits by variable projection ([`fit_exponential`]).

mod exclusions;
mod fit;
mod measure;
mod metadata;
mod peaks;
mod qc;

pub use exclusions::{ExclusionError, Exclusions, SweepKey, sidecar_path};
pub use fit::{ExpFit, FitError, FitParams, fit_exponential};
pub use measure::{
    DetectParams, DetectedStimulus, Measurement, PeakParams, Response, Stimulus, StimulusKind,
    SweepMeasurement, detect_stimuli, measure_responses, measure_sweep, moving_average,
    stimuli_of_sweep, sure_threshold,
};
pub use metadata::{MetadataError, MetadataSheet, WhereFilter, normalize_header};
pub use peaks::{Peak, PeakKind, find_peaks, movements};
pub use qc::{
    BaselineSource, BaselineWindow, CURRENT_CLAMP_REASON, QcRow, QcSettings, baseline_window,
    holding_current_pa, is_current_clamp, judge, qc_recording, settle_start_ms,
};

/// Why a trace could not be analysed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AnalysisError {
    /// The trace has no samples.
    #[error("trace has no samples")]
    Empty,
    /// The sample rate is not a positive number.
    #[error("sample rate {0} Hz: expected a positive number")]
    SampleRate(f64),
    /// A sample is NaN or infinite.
    #[error("sample {index} is not finite")]
    NotFinite {
        /// Index of the sample.
        index: usize,
    },
    /// A stimulus lies outside the trace.
    #[error("stimulus {} at {start_ms}–{end_ms} ms lies outside the {duration_ms} ms trace", .index + 1)]
    StimulusOutside {
        /// Index of the stimulus, from 0.
        index: usize,
        /// Its start, ms.
        start_ms: f64,
        /// Its end, ms.
        end_ms: f64,
        /// The trace's duration, ms.
        duration_ms: f64,
    },
    /// No baseline before the first stimulus.
    #[error("no baseline: the first stimulus starts at {baseline_end_ms} ms")]
    NoBaseline {
        /// End of the baseline window, ms.
        baseline_end_ms: f64,
    },
}

/// Checks a trace is non-empty, finite, with a positive sample rate.
pub(crate) fn check_trace(samples: &[f64], sample_rate_hz: f64) -> Result<(), AnalysisError> {
    if !(sample_rate_hz.is_finite() && sample_rate_hz > 0.0) {
        return Err(AnalysisError::SampleRate(sample_rate_hz));
    }
    if samples.is_empty() {
        return Err(AnalysisError::Empty);
    }
    if let Some(index) = samples.iter().position(|v| !v.is_finite()) {
        return Err(AnalysisError::NotFinite { index });
    }
    Ok(())
}
