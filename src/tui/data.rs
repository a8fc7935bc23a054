//! The data a view draws for one sweep, prepared once when it is loaded or arrives.
//!
//! Traces are converted to display units (command and photodiode in µm, current in pA)
//! and wrapped in a [`MinMaxPyramid`], so every later frame decimates in microseconds.

use std::sync::Arc;

use super::pyramid::MinMaxPyramid;

/// One displayed trace.
#[derive(Debug, Clone, PartialEq)]
pub struct TraceData {
    /// Label (as stored in the file, or what it is).
    pub label: String,
    /// Time between samples, s.
    pub dt_s: f64,
    /// Time of the first sample from the sweep start, s.
    pub t0_s: f64,
    /// The samples in display units, with their min/max pyramid.
    pub pyramid: MinMaxPyramid,
}

impl TraceData {
    /// A trace of `samples` (display units) at interval `dt_s` starting at `t0_s`.
    pub fn new(label: impl Into<String>, dt_s: f64, t0_s: f64, samples: Vec<f64>) -> Self {
        TraceData {
            label: label.into(),
            dt_s,
            t0_s,
            pyramid: MinMaxPyramid::new(samples),
        }
    }

    /// Time just past the last sample, s.
    pub fn end_s(&self) -> f64 {
        self.t0_s + self.pyramid.len() as f64 * self.dt_s
    }

    /// The sample nearest to time `t_s`, if `t_s` lies within the trace.
    pub fn value_at(&self, t_s: f64) -> Option<f64> {
        let n = self.pyramid.len() as f64;
        let x = ((t_s - self.t0_s) / self.dt_s).round();
        // The end of the trace reads its last sample (the live cursor sits there).
        if x.is_nan() || x < 0.0 || x > n || n == 0.0 {
            return None;
        }
        let x = x.min(n - 1.0);
        self.pyramid
            .samples()
            .get(x as usize)
            .copied()
            .filter(|v| v.is_finite())
    }

    /// Extents of `ncols` columns covering times `t0_s..t1_s`.
    pub fn columns(&self, t0_s: f64, t1_s: f64, ncols: usize) -> Vec<Option<(f64, f64)>> {
        let x0 = (t0_s - self.t0_s) / self.dt_s;
        let x1 = (t1_s - self.t0_s) / self.dt_s;
        self.pyramid.columns(x0, x1, ncols)
    }
}

/// A measured peak of a current trace, marked on the chart.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeakMark {
    /// Time of the peak from the sweep start, s.
    pub t_s: f64,
    /// Current at the peak, pA.
    pub value_pa: f64,
    /// True for an on-response (stimulus onset), false for an off-response.
    pub on: bool,
}

/// Quality control of the series a sweep belongs to, as shown in the status bar.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct QcView {
    /// Holding current, pA.
    pub holding_pa: Option<f64>,
    /// Series resistance, MΩ.
    pub series_resistance_mohm: Option<f64>,
    /// True when every criterion passed.
    pub pass: bool,
    /// Why it failed (empty when it passed).
    pub reasons: Vec<String>,
}

/// Everything the panels of one sweep draw, except the model's prediction.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SweepData {
    /// Label of the sweep.
    pub label: String,
    /// The command, µm.
    pub command_um: Option<TraceData>,
    /// The calibrated photodiode, µm.
    pub photodiode_um: Option<TraceData>,
    /// The recorded current, pA.
    pub current_pa: Option<TraceData>,
    /// The depth stimulus the model is driven with, µm (µN in force clamp), and its
    /// sample rate, Hz.
    pub drive_um: Option<(Arc<Vec<f64>>, f64)>,
    /// The drive and the command are bead forces (µN), not depths.
    pub force_clamp: bool,
    /// Measured on/off peaks of the recorded current.
    pub recorded_peaks: Vec<PeakMark>,
    /// QC of the series.
    pub qc: Option<QcView>,
    /// A note about the data (e.g. "photodiode uncalibrated").
    pub note: Option<String>,
}

impl SweepData {
    /// End of the longest trace, s (at least 1 ms, so views have a span).
    pub fn duration_s(&self) -> f64 {
        [&self.command_um, &self.photodiode_um, &self.current_pa]
            .into_iter()
            .flatten()
            .map(|t| t.end_s())
            .fold(1e-3, f64::max)
    }
}
