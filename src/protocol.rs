//! Protocol files → stimulus waveforms (DESIGN.md, "Protocol (TOML)").
//!
//! A [`Protocol`] is a list of [`Segment`]s played on a depth (displacement clamp, µm) or a
//! force (force clamp, µN), at a sample rate, optionally as a family of sweeps in which one
//! or more segment fields change from sweep to sweep ([`SweepFamily`]). Read one with
//! [`Protocol::from_file`] or [`Protocol::from_toml_str`]; every refusal is a
//! [`ProtocolError`] naming the file, the line and the field. [`Protocol::sweeps`] samples
//! the family into [`SampledSweep`]s (the ideal command), and [`SampledSweep::motion`]
//! passes a command through the rig's command filter to give the stack's motion.
//!
//! Semantics (also in `docs/protocols.md`): the level starts at 0; `hold` keeps the current
//! level (or jumps to `depth_um` when given) for `duration_ms`; `step` jumps to `to_um` and
//! stays for `duration_ms`; `ramp` goes linearly to `to_um` at `speed_um_per_s` or over
//! `duration_ms`; `sine` adds `amplitude_um · sin(2π f t)` about the current level for
//! `cycles` or `duration_ms`, after which the level is the base level again.

mod error;
mod parse;
mod sample;
mod write;

use std::path::Path;

use serde::Serialize;

use crate::rig::RigSettings;

pub use error::{Location, ProtocolError};
pub use sample::{SampledSweep, SegmentSpan};

/// What the protocol's values drive: the bead's depth or its force.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Clamp {
    /// Depth in µm (`*_um` keys).
    Displacement,
    /// Force in µN (`*_un` keys).
    Force,
}

impl Clamp {
    /// The unit of the protocol's levels: `µm` or `µN`.
    pub fn unit(self) -> &'static str {
        match self {
            Clamp::Displacement => "µm",
            Clamp::Force => "µN",
        }
    }

    /// The key suffix of the protocol's levels: `um` or `un`.
    pub fn suffix(self) -> &'static str {
        match self {
            Clamp::Displacement => "um",
            Clamp::Force => "un",
        }
    }

    /// The name used in files: `displacement` or `force`.
    pub fn name(self) -> &'static str {
        match self {
            Clamp::Displacement => "displacement",
            Clamp::Force => "force",
        }
    }
}

/// How a ramp's duration is given.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RampPace {
    /// Speed in the clamp's unit per second (`speed_um_per_s` / `speed_un_per_s`).
    Speed(f64),
    /// Duration, ms.
    DurationMs(f64),
}

/// How long a sine lasts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SineExtent {
    /// Number of cycles (may be fractional).
    Cycles(f64),
    /// Duration, ms.
    DurationMs(f64),
}

/// One segment of a protocol. Levels are in the clamp's unit ([`Clamp::unit`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Segment {
    /// Stay at the current level, or jump to `level` when given, for `duration_ms`.
    Hold {
        /// `depth_um` / `depth_un`, when given.
        level: Option<f64>,
        /// Duration, ms.
        duration_ms: f64,
    },
    /// Jump to `to` (the rig's filter shapes the edge) and stay for `duration_ms`.
    Step {
        /// `to_um` / `to_un`.
        to: f64,
        /// Duration, ms.
        duration_ms: f64,
    },
    /// Go linearly from the current level to `to`.
    Ramp {
        /// `to_um` / `to_un`.
        to: f64,
        /// Speed or duration.
        pace: RampPace,
    },
    /// Oscillate about the current level.
    Sine {
        /// `amplitude_um` / `amplitude_un` (zero to peak).
        amplitude: f64,
        /// Frequency, Hz.
        frequency_hz: f64,
        /// Cycles or duration.
        extent: SineExtent,
    },
}

impl Segment {
    /// The segment's kind as written in files.
    pub fn kind_name(&self) -> &'static str {
        match self {
            Segment::Hold { .. } => "hold",
            Segment::Step { .. } => "step",
            Segment::Ramp { .. } => "ramp",
            Segment::Sine { .. } => "sine",
        }
    }

    /// Duration of the segment when it starts at level `from`, ms.
    pub fn duration_ms(&self, from: f64) -> f64 {
        match *self {
            Segment::Hold { duration_ms, .. } | Segment::Step { duration_ms, .. } => duration_ms,
            Segment::Ramp { to, pace } => match pace {
                RampPace::Speed(speed) => (to - from).abs() / speed * 1e3,
                RampPace::DurationMs(ms) => ms,
            },
            Segment::Sine {
                frequency_hz,
                extent,
                ..
            } => match extent {
                SineExtent::Cycles(c) => c / frequency_hz * 1e3,
                SineExtent::DurationMs(ms) => ms,
            },
        }
    }

    /// The field of this segment a sweep variation may change (`to`, `level`, `amplitude`,
    /// `speed`, `duration_ms`, `frequency_hz`, `cycles`), by its unit-free name.
    pub(crate) fn field_mut(&mut self, name: &str) -> Option<&mut f64> {
        match (self, name) {
            (Segment::Hold { level, .. }, "depth") => level.as_mut(),
            (Segment::Hold { duration_ms, .. }, "duration_ms")
            | (Segment::Step { duration_ms, .. }, "duration_ms") => Some(duration_ms),
            (Segment::Step { to, .. }, "to") | (Segment::Ramp { to, .. }, "to") => Some(to),
            (
                Segment::Ramp {
                    pace: RampPace::Speed(s),
                    ..
                },
                "speed",
            ) => Some(s),
            (
                Segment::Ramp {
                    pace: RampPace::DurationMs(d),
                    ..
                },
                "duration_ms",
            ) => Some(d),
            (Segment::Sine { amplitude, .. }, "amplitude") => Some(amplitude),
            (Segment::Sine { frequency_hz, .. }, "frequency_hz") => Some(frequency_hz),
            (
                Segment::Sine {
                    extent: SineExtent::Cycles(c),
                    ..
                },
                "cycles",
            ) => Some(c),
            (
                Segment::Sine {
                    extent: SineExtent::DurationMs(d),
                    ..
                },
                "duration_ms",
            ) => Some(d),
            _ => None,
        }
    }
}

/// How a varied field changes from sweep to sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum VaryChange {
    /// Sweep k (from 0) adds k · step to the segment's value (Patchmaster's increment).
    Step(f64),
    /// Sweep k takes the k-th value (one per sweep).
    Values(Vec<f64>),
}

/// One field varied across the sweeps of a family.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Vary {
    /// Segment index, from 1 as in the file.
    pub segment: usize,
    /// The field's key as written (`to_um`, `duration_ms`, ...).
    pub field: String,
    /// The change.
    pub change: VaryChange,
    /// Line of the `vary` entry in the file.
    #[serde(skip)]
    pub(crate) line: usize,
}

/// A family of sweeps (Patchmaster's series): `count` sweeps, `interval_ms` apart
/// (start to start), with the fields in `vary` changing per sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepFamily {
    /// Number of sweeps (1 when the file has no `[sweeps]`).
    pub count: usize,
    /// Start-to-start interval, ms (0 for a single sweep).
    pub interval_ms: f64,
    /// The varied fields.
    pub vary: Vec<Vary>,
}

/// A parsed, validated protocol.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Protocol {
    /// Its name (`name`, or the file stem).
    pub name: String,
    /// The file (or origin) it came from.
    pub origin: String,
    /// Sample rate, Hz (default 10 000).
    pub sample_rate_hz: f64,
    /// Displacement or force clamp.
    pub clamp: Clamp,
    /// The segments of sweep 0 as written.
    pub segments: Vec<Segment>,
    /// The sweep family.
    pub sweeps: SweepFamily,
}

/// Most samples one protocol may expand to (all sweeps together).
pub const MAX_SAMPLES: usize = 20_000_000;

impl Protocol {
    /// Reads and validates a protocol file against the default rig.
    pub fn from_file(path: &Path) -> Result<Protocol, ProtocolError> {
        Protocol::from_file_with_rig(path, &RigSettings::default())
    }

    /// Reads and validates a protocol file against a rig (its travel bounds the depths).
    pub fn from_file_with_rig(path: &Path, rig: &RigSettings) -> Result<Protocol, ProtocolError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ProtocolError::Io {
            path: shown.clone(),
            source,
        })?;
        let mut protocol = Protocol::from_toml_str_with_rig(&text, &shown, rig)?;
        if protocol.name.is_empty() {
            protocol.name = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
        }
        Ok(protocol)
    }

    /// Parses and validates a protocol from TOML text against the default rig; `origin`
    /// names it in messages.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Protocol, ProtocolError> {
        Protocol::from_toml_str_with_rig(text, origin, &RigSettings::default())
    }

    /// Parses and validates a protocol from TOML text against a rig.
    pub fn from_toml_str_with_rig(
        text: &str,
        origin: &str,
        rig: &RigSettings,
    ) -> Result<Protocol, ProtocolError> {
        parse::parse(text, origin, rig)
    }

    /// Number of sweeps in the family.
    pub fn sweep_count(&self) -> usize {
        self.sweeps.count
    }

    /// The segments of sweep `k` (from 0), with the family's variation applied.
    pub fn segments_of_sweep(&self, k: usize) -> Vec<Segment> {
        parse::apply_vary(&self.segments, &self.sweeps.vary, k)
    }

    /// Sweep `k` (from 0) sampled, or `None` beyond the family.
    pub fn sweep(&self, k: usize) -> Option<SampledSweep> {
        (k < self.sweeps.count).then(|| sample::sample_sweep(self, k))
    }

    /// All sweeps of the family, sampled.
    pub fn sweeps(&self) -> Vec<SampledSweep> {
        (0..self.sweeps.count)
            .map(|k| sample::sample_sweep(self, k))
            .collect()
    }

    /// Duration of sweep `k`, ms.
    pub fn sweep_duration_ms(&self, k: usize) -> f64 {
        sample::timeline(&self.segments_of_sweep(k))
            .last()
            .map_or(0.0, |s| s.end_ms)
    }

    /// Duration of the whole family, first sweep's start to last sweep's end, ms.
    pub fn duration_ms(&self) -> f64 {
        let last = self.sweeps.count.saturating_sub(1);
        last as f64 * self.sweeps.interval_ms + self.sweep_duration_ms(last)
    }

    /// The deepest (largest) level any sweep reaches, sine peaks included, in the clamp's
    /// unit.
    pub fn deepest(&self) -> f64 {
        (0..self.sweeps.count)
            .flat_map(|k| sample::timeline(&self.segments_of_sweep(k)))
            .map(|s| s.peak)
            .fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests;
