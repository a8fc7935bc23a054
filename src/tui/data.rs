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
    /// The peak relative to the current just before its movement, pA (what the lab
    /// reads as the response's amplitude).
    pub amplitude_pa: f64,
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
    /// The recorded membrane voltage (Vmon), mV.
    pub voltage_mv: Option<TraceData>,
    /// The series was recorded in current clamp: the voltage is the response, the
    /// voltage-clamp QC criteria and the (voltage-clamp) model do not apply.
    pub current_clamp: bool,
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
        [
            &self.command_um,
            &self.photodiode_um,
            &self.current_pa,
            &self.voltage_mv,
        ]
        .into_iter()
        .flatten()
        .map(|t| t.end_s())
        .fold(1e-3, f64::max)
    }

    /// The recorded response the middle panel draws: the voltage in current clamp (or
    /// when no current was recorded), else the current.
    pub fn response(&self) -> Option<&TraceData> {
        if self.current_clamp || self.current_pa.is_none() {
            self.voltage_mv.as_ref().or(self.current_pa.as_ref())
        } else {
            self.current_pa.as_ref()
        }
    }

    /// True when [`SweepData::response`] is the voltage (mV), not the current (pA).
    pub fn response_is_voltage(&self) -> bool {
        (self.current_clamp || self.current_pa.is_none()) && self.voltage_mv.is_some()
    }
}

/// The display filter of the recorded trace: off, or a centred moving average of 1 or
/// 2 ms (the lab's 1 ms smoothing, `analysis::moving_average`). Only what is drawn and
/// read out changes; the recording is untouched.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DisplayFilter {
    /// Raw samples.
    #[default]
    Off,
    /// 1 ms moving average.
    Ms1,
    /// 2 ms moving average.
    Ms2,
}

impl DisplayFilter {
    /// The next setting: off → 1 ms → 2 ms → off.
    pub fn next(self) -> Self {
        match self {
            DisplayFilter::Off => DisplayFilter::Ms1,
            DisplayFilter::Ms1 => DisplayFilter::Ms2,
            DisplayFilter::Ms2 => DisplayFilter::Off,
        }
    }

    /// The window, ms (`None`: off).
    pub fn window_ms(self) -> Option<f64> {
        match self {
            DisplayFilter::Off => None,
            DisplayFilter::Ms1 => Some(1.0),
            DisplayFilter::Ms2 => Some(2.0),
        }
    }

    /// How the status bar names it.
    pub fn label(self) -> &'static str {
        match self {
            DisplayFilter::Off => "raw",
            DisplayFilter::Ms1 => "1 ms average",
            DisplayFilter::Ms2 => "2 ms average",
        }
    }
}

/// A moving-average window of `window_ms` in samples of interval `dt_s` (rounded, ≥ 1).
pub fn window_samples(window_ms: f64, dt_s: f64) -> usize {
    ((window_ms * 1e-3 / dt_s).round() as usize).max(1)
}

/// `trace` smoothed by a centred moving average of `window_ms` (the window in samples is
/// `window_ms / dt` rounded, at least 1; shorter at the ends and at gaps). Each run of
/// finite samples is averaged on its own, so a gap (NaN) stays a gap and never spreads.
pub fn moving_average_trace(trace: &TraceData, window_ms: f64) -> TraceData {
    let w = window_samples(window_ms, trace.dt_s);
    let x = trace.pyramid.samples();
    let mut out = Vec::with_capacity(x.len());
    let mut i = 0;
    while i < x.len() {
        if !x[i].is_finite() {
            out.push(x[i]);
            i += 1;
            continue;
        }
        let end = x[i..]
            .iter()
            .position(|v| !v.is_finite())
            .map_or(x.len(), |k| i + k);
        out.extend(crate::analysis::moving_average(&x[i..end], w));
        i = end;
    }
    TraceData::new(trace.label.clone(), trace.dt_s, trace.t0_s, out)
}

/// The traces a view can show or hide (keys 1–5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TraceId {
    /// The stimulus command.
    Command,
    /// The photodiode (preview: the filtered stage motion).
    Photodiode,
    /// The recorded current (current clamp: voltage).
    Recorded,
    /// Scene A's prediction with its ±SD band.
    PredictedA,
    /// Scene B's prediction.
    PredictedB,
}

impl TraceId {
    /// Every trace, in key order (key 1 is the first).
    pub const ALL: [TraceId; 5] = [
        TraceId::Command,
        TraceId::Photodiode,
        TraceId::Recorded,
        TraceId::PredictedA,
        TraceId::PredictedB,
    ];

    /// Position in [`TraceId::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// Name in the legend's "hidden" note.
    pub fn name(self) -> &'static str {
        match self {
            TraceId::Command => "command",
            TraceId::Photodiode => "photodiode",
            TraceId::Recorded => "recorded",
            TraceId::PredictedA => "predicted A",
            TraceId::PredictedB => "predicted B",
        }
    }
}
