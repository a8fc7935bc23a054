//! Sampling a protocol: the segments of one sweep laid out in time, evaluated at the sample
//! times.

use serde::Serialize;

use super::{Clamp, Protocol, Segment};
use crate::rig::{CommandFilter, RigError, RigSettings};

/// One segment of a sweep placed in time.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SegmentSpan {
    /// Segment index, from 1 as in the file.
    pub index: usize,
    /// The segment (with the sweep's variation applied).
    pub segment: Segment,
    /// Start within the sweep, ms.
    pub start_ms: f64,
    /// End within the sweep, ms.
    pub end_ms: f64,
    /// Level just before the segment.
    pub from: f64,
    /// Level the next segment starts from (a sine's base level).
    pub to: f64,
    /// Highest level reached in the segment.
    pub peak: f64,
    /// Lowest level reached in the segment.
    pub trough: f64,
}

impl SegmentSpan {
    /// The ideal command at `t_ms` within the sweep (inside this span).
    pub fn level_at(&self, t_ms: f64) -> f64 {
        let dt = t_ms - self.start_ms;
        match self.segment {
            Segment::Hold { .. } | Segment::Step { .. } => self.to,
            Segment::Ramp { to, .. } => {
                let len = self.end_ms - self.start_ms;
                if len <= 0.0 {
                    to
                } else {
                    self.from + (to - self.from) * (dt / len).clamp(0.0, 1.0)
                }
            }
            Segment::Sine {
                amplitude,
                frequency_hz,
                ..
            } => {
                self.from
                    + amplitude * (2.0 * std::f64::consts::PI * frequency_hz * dt * 1e-3).sin()
            }
        }
    }

    /// Whether the segment moves the level away from `from` at its start (a stimulus edge).
    pub fn is_stimulus(&self) -> bool {
        match self.segment {
            Segment::Hold { level, .. } => level.is_some_and(|l| l != self.from),
            Segment::Step { to, .. } | Segment::Ramp { to, .. } => to != self.from,
            Segment::Sine { amplitude, .. } => amplitude != 0.0,
        }
    }
}

/// The segments laid out from t = 0 and level 0.
pub(crate) fn timeline(segments: &[Segment]) -> Vec<SegmentSpan> {
    let mut t = 0.0;
    let mut level = 0.0;
    let mut spans = Vec::with_capacity(segments.len());
    for (i, seg) in segments.iter().enumerate() {
        let dur = seg.duration_ms(level);
        let (to, peak, trough) = match *seg {
            Segment::Hold { level: l, .. } => {
                let v = l.unwrap_or(level);
                (v, v, v)
            }
            Segment::Step { to, .. } => (to, to, to),
            Segment::Ramp { to, .. } => (to, to.max(level), to.min(level)),
            Segment::Sine {
                amplitude,
                frequency_hz,
                ..
            } => {
                // The extremes are reached only if the sine lasts long enough.
                let quarter_ms = 250.0 / frequency_hz;
                let up = if dur >= quarter_ms {
                    amplitude.abs()
                } else {
                    amplitude.abs() * (2.0 * std::f64::consts::PI * frequency_hz * dur * 1e-3).sin()
                };
                let down = if dur >= 3.0 * quarter_ms {
                    amplitude.abs()
                } else if dur > 2.0 * quarter_ms {
                    -amplitude.abs()
                        * (2.0 * std::f64::consts::PI * frequency_hz * dur * 1e-3).sin()
                } else {
                    0.0
                };
                let (hi, lo) = if amplitude >= 0.0 {
                    (up, down)
                } else {
                    (down, up)
                };
                (level, level + hi, level - lo)
            }
        };
        spans.push(SegmentSpan {
            index: i + 1,
            segment: seg.clone(),
            start_ms: t,
            end_ms: t + dur,
            from: level,
            to,
            peak,
            trough,
        });
        t += dur;
        level = to;
    }
    spans
}

/// One sweep of a protocol, sampled.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SampledSweep {
    /// Sweep index in the family, from 0.
    pub index: usize,
    /// Start of the sweep within the family, ms.
    pub t0_ms: f64,
    /// Sample rate, Hz.
    pub sample_rate_hz: f64,
    /// Displacement (µm) or force (µN) clamp.
    pub clamp: Clamp,
    /// The ideal command at t = i / sample_rate_hz, in the clamp's unit.
    pub command: Vec<f64>,
    /// The segments in time.
    pub segments: Vec<SegmentSpan>,
}

impl SampledSweep {
    /// Duration of the sweep, ms.
    pub fn duration_ms(&self) -> f64 {
        self.segments.last().map_or(0.0, |s| s.end_ms)
    }

    /// Time of sample `i` within the sweep, ms.
    pub fn time_ms(&self, i: usize) -> f64 {
        i as f64 * 1e3 / self.sample_rate_hz
    }

    /// The command passed through the rig's command filter: the stack's motion (µm, or µN
    /// for a force command through the same filter), starting at rest.
    pub fn motion(&self, rig: &RigSettings) -> Result<Vec<f64>, RigError> {
        Ok(CommandFilter::for_rig(rig, self.sample_rate_hz)?.filter(&self.command))
    }

    /// Start times of the segments that move the level (stimulus edges), ms.
    pub fn stimulus_edges_ms(&self) -> Vec<f64> {
        self.segments
            .iter()
            .filter(|s| s.is_stimulus())
            .map(|s| s.start_ms)
            .collect()
    }

    /// Start of the first stimulus segment, ms (the end of the QC baseline).
    pub fn first_stimulus_ms(&self) -> Option<f64> {
        self.segments
            .iter()
            .find(|s| s.is_stimulus())
            .map(|s| s.start_ms)
    }

    /// Highest level of the sweep.
    pub fn deepest(&self) -> f64 {
        self.segments.iter().map(|s| s.peak).fold(0.0, f64::max)
    }
}

/// Samples sweep `k` of a protocol.
pub(crate) fn sample_sweep(protocol: &Protocol, k: usize) -> SampledSweep {
    let segments = timeline(&protocol.segments_of_sweep(k));
    let total_ms = segments.last().map_or(0.0, |s| s.end_ms);
    let fs = protocol.sample_rate_hz;
    let n = (total_ms * 1e-3 * fs).round() as usize;
    let mut command = Vec::with_capacity(n);
    let mut j = 0;
    for i in 0..n {
        let t = i as f64 * 1e3 / fs;
        while j + 1 < segments.len() && t >= segments[j].end_ms {
            j += 1;
        }
        command.push(segments.get(j).map_or(0.0, |s| s.level_at(t)));
    }
    SampledSweep {
        index: k,
        t0_ms: k as f64 * protocol.sweeps.interval_ms,
        sample_rate_hz: fs,
        clamp: protocol.clamp,
        command,
        segments,
    }
}
