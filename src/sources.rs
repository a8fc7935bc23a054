//! Recordings in memory, whatever file they came from.
//!
//! Both readers (MCAP sessions in `mcap_session` and Patchmaster bundles in `heka`) produce a
//! [`Recording`]: groups → series → sweeps → traces, with every trace's samples scaled to
//! SI units (A, V) and tagged with its role ([`TraceKind`]). QC, response measurement, the
//! prediction pipeline and the TUI read only this model.

pub mod convert;
pub mod heka;

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

pub mod mcap_session;
mod open;

pub use open::{OpenError, open_recording};

/// Which file format a recording was read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SourceFormat {
    /// An MCAP session in wormtouch's layout (`recordings/README.md`).
    Mcap,
    /// A HEKA Patchmaster `.dat` bundle.
    Patchmaster,
    /// Samples that arrived over the serial line.
    Serial,
    /// Synthesized in memory (tests, demo generation).
    Synthetic,
}

/// The role of a trace on the rig.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TraceKind {
    /// The piezo-stack command, V (0.418 V/µm by default).
    Command,
    /// The photodiode reading of the probe's motion, V.
    Photodiode,
    /// Membrane current, A.
    Current,
    /// Membrane voltage, V.
    Voltage,
    /// Anything else (kept, shown, not interpreted).
    Other,
}

/// One sampled channel of one sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trace {
    /// Label as stored in the file (e.g. `Imon`, `Vmon`, `stim`, `PD`).
    pub label: String,
    /// SI unit of `samples` as stored in the file (`A`, `V`, ...).
    pub unit: String,
    /// What the trace measures.
    pub kind: TraceKind,
    /// Time between samples, s.
    pub sample_interval_s: f64,
    /// Time of the first sample relative to the sweep start, s.
    pub t0_s: f64,
    /// Samples in `unit` (scaling and zero level already applied).
    pub samples: Vec<f64>,
}

impl Trace {
    /// Sample rate, Hz.
    pub fn sample_rate_hz(&self) -> f64 {
        1.0 / self.sample_interval_s
    }
    /// Duration covered by the samples, s.
    pub fn duration_s(&self) -> f64 {
        self.samples.len() as f64 * self.sample_interval_s
    }
}

/// One sweep: traces recorded together.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sweep {
    /// Label as stored (or `sweep N`).
    pub label: String,
    /// Start of the sweep relative to the start of the recording, s.
    pub start_s: f64,
    /// The sweep's traces.
    pub traces: Vec<Trace>,
    /// The stimulus of this sweep as a depth waveform rebuilt from the file's stimulus
    /// description (Patchmaster `.pgf`, or the protocol attachment of an MCAP session), µm,
    /// at `traces[0]`'s sample interval, when the file describes it.
    pub rebuilt_command_um: Option<Vec<f64>>,
    /// Stretches of samples lost inside the sweep (a live link's lost packets), in time
    /// order. The traces keep their full length: a gap's samples hold the last value
    /// received before it (the first one after it, for a gap at the start), the rule the
    /// live prediction fills with, so every consumer sees a uniform, NaN-free trace;
    /// measurements and views that must not read filled samples skip these spans
    /// ([`Sweep::gap_ranges`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub gaps: Vec<SampleGap>,
}

/// Samples lost inside a sweep (see [`Sweep::gaps`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleGap {
    /// Time of the first missing sample, s from the sweep start.
    pub start_s: f64,
    /// Samples missing (per trace), filled as [`Sweep::gaps`] says.
    pub samples: usize,
    /// The sample interval, s (the gap lasts `samples × sample_interval_s`).
    pub sample_interval_s: f64,
}

impl SampleGap {
    /// End of the gap (the time of the first sample after it), s from the sweep start.
    pub fn end_s(&self) -> f64 {
        self.start_s + self.samples as f64 * self.sample_interval_s
    }
}

impl Sweep {
    /// The first trace of a kind, if any.
    pub fn trace(&self, kind: TraceKind) -> Option<&Trace> {
        self.traces.iter().find(|t| t.kind == kind)
    }

    /// The sample index ranges of `trace` that are filled gaps, ascending (empty when
    /// nothing was lost).
    pub fn gap_ranges(&self, trace: &Trace) -> Vec<std::ops::Range<usize>> {
        let n = trace.samples.len();
        let dt = trace.sample_interval_s;
        let index = |t_s: f64| (((t_s - trace.t0_s) / dt).round().max(0.0) as usize).min(n);
        self.gaps
            .iter()
            .map(|g| index(g.start_s)..index(g.end_s()))
            .filter(|r| !r.is_empty())
            .collect()
    }

    /// Samples lost inside the sweep (per trace), all gaps together.
    pub fn lost_samples(&self) -> usize {
        self.gaps.iter().map(|g| g.samples).sum()
    }
}

/// Amplifier state of a series (what QC needs), as the file reports it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct AmplifierState {
    /// Series resistance, MΩ (Patchmaster: 1/G-series, not the compensated "Rs value").
    pub series_resistance_mohm: Option<f64>,
    /// Slow capacitance compensation C-slow, pF.
    pub c_slow_pf: Option<f64>,
    /// Holding potential, mV.
    pub holding_mv: Option<f64>,
}

/// One series: sweeps of one protocol on one cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Series {
    /// Label as stored (the protocol's name in Patchmaster).
    pub label: String,
    /// The series' sweeps in order.
    pub sweeps: Vec<Sweep>,
    /// Amplifier state.
    pub amplifier: AmplifierState,
    /// Free-form metadata (protocol name, cell, synthetic flag, ...).
    pub metadata: BTreeMap<String, String>,
}

/// One group: usually one cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Group {
    /// Label as stored.
    pub label: String,
    /// The group's series.
    pub series: Vec<Series>,
}

/// A whole recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Recording {
    /// The file it came from (as given by the user).
    pub path: String,
    /// The format it was read from.
    pub format: SourceFormat,
    /// Groups → series → sweeps → traces.
    pub groups: Vec<Group>,
    /// File-level metadata (rig, software version, synthetic flag, ...).
    pub metadata: BTreeMap<String, String>,
    /// Warnings raised while reading (e.g. a truncated file read up to its last record).
    pub warnings: Vec<String>,
}

impl Recording {
    /// All series in file order, flattened, with their group index.
    pub fn all_series(&self) -> impl Iterator<Item = (usize, &Series)> {
        self.groups
            .iter()
            .enumerate()
            .flat_map(|(g, group)| group.series.iter().map(move |s| (g, s)))
    }
}

pub mod live;
pub mod serial;
