//! Recordings in memory, whatever file they came from.
//!
//! Every reader (MCAP sessions in `mcap_session`, Patchmaster bundles in `heka`, NWB files in
//! `nwb`) produces a
//! [`Recording`]: groups → series → sweeps → traces, with every trace's samples scaled to
//! SI units (A, V, N) and tagged with its role ([`TraceKind`]). QC, response measurement, the
//! prediction pipeline and the TUI read only this model.

pub mod convert;
pub mod heka;

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

pub mod mcap_session;
pub mod nwb;
mod open;
pub mod quantized;
pub mod sweeps;

pub use sweeps::RecordingIndex;

pub use open::{OpenError, format_of, open_recording, sniff_format};

/// Which file format a recording was read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SourceFormat {
    /// An MCAP session in wormtouch's layout (`recordings/README.md`).
    Mcap,
    /// A HEKA Patchmaster `.dat` bundle.
    Patchmaster,
    /// An NWB 2.x file (HDF5) with the icephys tables, as `wormtouch export` writes it.
    Nwb,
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
    /// Force on the probe, N (a force transducer's or a calibrated cantilever's reading;
    /// under force clamp, the clamped force).
    Force,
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
    /// The outputs of the acquisition board during this sweep, rebuilt from the file's
    /// stimulus description (Patchmaster `.pgf`), one per DA channel, in the DAC's unit.
    /// Which of them (if any) drives the stimulator is the rig's business
    /// (`RigSettings::stimulator_dac_channel`), not the reader's.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub rebuilt: Vec<RebuiltOutput>,
    /// Stretches of samples lost inside the sweep (a live link's lost packets), in time
    /// order. The traces keep their full length: a gap's samples hold the last value
    /// received before it (the first one after it, for a gap at the start), the rule the
    /// live prediction fills with, so every consumer sees a uniform, NaN-free trace;
    /// measurements and views that must not read filled samples skip these spans
    /// ([`Sweep::gap_ranges`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub gaps: Vec<SampleGap>,
}

/// One DA output of a sweep, rebuilt from the stimulus description the file keeps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RebuiltOutput {
    /// The DA channel as the acquisition software numbers it (Patchmaster `chDacChannel`).
    pub dac_channel: i32,
    /// Position of the channel in the sweep's stimulus description, from 1.
    pub position: usize,
    /// Unit of `samples` (the DAC unit: `V`, or `A` for a current-clamp command).
    pub unit: String,
    /// The output is the amplifier's own command (it passes through the amplifier's
    /// stimulus scaling: the voltage- or current-clamp command), not an external device.
    pub amplifier_command: bool,
    /// Samples in `unit` from the sweep start, at the sample interval of the sweep's first
    /// trace.
    pub samples: Vec<f64>,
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
    /// A sweep's place in a recording's layout, without its samples (what
    /// [`RecordingIndex`] lists before a sweep is loaded).
    pub fn layout_only(label: String, start_s: f64) -> Sweep {
        Sweep {
            label,
            start_s,
            traces: Vec::new(),
            rebuilt: Vec::new(),
            gaps: Vec::new(),
        }
    }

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

    /// The rebuilt output of DA channel `dac_channel`, if the file describes it.
    pub fn rebuilt_output(&self, dac_channel: i32) -> Option<&RebuiltOutput> {
        self.rebuilt.iter().find(|o| o.dac_channel == dac_channel)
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

    /// The series at `address`, or a message naming what the recording holds.
    pub fn series_at(&self, address: SeriesAddress) -> Result<&Series, String> {
        let SeriesAddress { cell, series } = address;
        let group = cell
            .checked_sub(1)
            .and_then(|g| self.groups.get(g))
            .ok_or_else(|| {
                format!(
                    "cell {cell}: the recording has {} (from 1)",
                    plural(self.groups.len(), "cell", "cells")
                )
            })?;
        series
            .checked_sub(1)
            .and_then(|s| group.series.get(s))
            .ok_or_else(|| {
                format!(
                    "cell {cell} series {series}: cell {cell} has {} (from 1)",
                    plural(group.series.len(), "series", "series")
                )
            })
    }

    /// The address of every series, in file order.
    pub fn addresses(&self) -> impl Iterator<Item = SeriesAddress> + '_ {
        self.groups.iter().enumerate().flat_map(|(g, group)| {
            (0..group.series.len()).map(move |s| SeriesAddress {
                cell: g + 1,
                series: s + 1,
            })
        })
    }
}

/// `n` followed by the singular or plural noun.
fn plural(n: usize, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

/// Where a series sits in a recording: its cell (the Patchmaster group) and its position
/// within that cell, both from 1. Every command names series this way (`--cell G --series
/// S`, or `--series G.S`), and JSON output carries both numbers; text prints `G.S`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct SeriesAddress {
    /// The cell (group), from 1.
    pub cell: usize,
    /// The series within the cell, from 1.
    pub series: usize,
}

impl SeriesAddress {
    /// Parses `G.S` (cell G, series S), or a bare `S` within `default_cell`.
    pub fn parse(text: &str, default_cell: usize) -> Result<SeriesAddress, String> {
        let number = |t: &str, what: &str| -> Result<usize, String> {
            match t.trim().parse::<usize>() {
                Ok(n) if n >= 1 => Ok(n),
                _ => Err(format!(
                    "{what} {t:?} in {text:?}: expected a whole number from 1 (a series is \
                     named S within its cell, or G.S: cell G, series S)"
                )),
            }
        };
        match text.split_once('.') {
            Some((g, s)) => Ok(SeriesAddress {
                cell: number(g, "cell")?,
                series: number(s, "series")?,
            }),
            None => Ok(SeriesAddress {
                cell: default_cell,
                series: number(text, "series")?,
            }),
        }
    }
}

impl std::fmt::Display for SeriesAddress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}", self.cell, self.series)
    }
}

pub mod live;
pub mod serial;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn series_addresses_parse_and_name_what_is_missing() {
        assert_eq!(
            SeriesAddress::parse("2.3", 1),
            Ok(SeriesAddress { cell: 2, series: 3 })
        );
        assert_eq!(
            SeriesAddress::parse("4", 2),
            Ok(SeriesAddress { cell: 2, series: 4 })
        );
        assert!(SeriesAddress::parse("0", 1).is_err());
        assert!(
            SeriesAddress::parse("1.x", 1)
                .unwrap_err()
                .contains("series \"x\"")
        );
        let rec = Recording {
            path: "r".into(),
            format: SourceFormat::Synthetic,
            groups: vec![Group {
                label: "c".into(),
                series: vec![Series {
                    label: "s".into(),
                    sweeps: vec![],
                    amplifier: AmplifierState::default(),
                    metadata: BTreeMap::new(),
                }],
            }],
            metadata: BTreeMap::new(),
            warnings: vec![],
        };
        assert!(rec.series_at(SeriesAddress { cell: 1, series: 1 }).is_ok());
        let e = rec
            .series_at(SeriesAddress { cell: 1, series: 2 })
            .unwrap_err();
        assert_eq!(e, "cell 1 series 2: cell 1 has 1 series (from 1)");
        let e = rec
            .series_at(SeriesAddress { cell: 3, series: 1 })
            .unwrap_err();
        assert_eq!(e, "cell 3: the recording has 1 cell (from 1)");
        assert_eq!(
            rec.addresses().collect::<Vec<_>>(),
            vec![SeriesAddress { cell: 1, series: 1 }]
        );
    }
}
