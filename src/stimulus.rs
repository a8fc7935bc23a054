//! The one stimulus path: a recorded sweep, the rig and a drive → the depth samples the
//! model gets.
//!
//! `predict --recording`, the replay view, `measure`, the fitting code and the live stage all
//! call this module, so they feed the model identical input for the same sweep:
//!
//! * **Command** drive: the recorded command trace (V → µm at the rig's V/µm) passed through
//!   the rig's command filter, unless the rig says the trace is an efference copy taken
//!   after the filter (`command_is_filtered`: the lab's rig records it after the LPF-8
//!   Bessel, so filtering it again would be wrong). Without a command trace, the output of
//!   the DA channel the rig names as the stimulator's (`stimulator_dac_channel`), rebuilt
//!   from the file's stimulus description, through the filter. The amplifier's own command
//!   is never a stimulus: a series with neither is reported as having no stimulus.
//! * **Photodiode** drive: the photodiode trace through its calibration (µm of axial probe
//!   motion; a gain-only calibration is zeroed at the mean of the first 5 ms).
//!
//! [`CommandToDepth`] is the streaming form of the command path (the live stage feeds it
//! block by block, and a whole sweep is one block), so a stream and a sweep give the same
//! samples bit for bit, and the same as `CommandFilter::filter` of the whole command.
//!
//! Protocol sweeps (preview, `predict --protocol`, figures) take the same filter through
//! `protocol::SampledSweep::motion`.

use serde::Serialize;

use crate::rig::{
    CommandFilter, LayoutError, PhotodiodeCalibration, RigCalibration, RigError, RigSettings,
    TraceLayout, apply_layout,
};
use crate::sources::{OpenError, Recording, Series, Sweep, TraceKind, open_recording};

/// What drives the model from a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Drive {
    /// The piezo command (V → µm), through the rig's command filter unless it is an
    /// efference copy.
    Command,
    /// The calibrated photodiode: the probe's measured motion.
    Photodiode,
}

/// Where the rig settings a recording is read with came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RigOrigin {
    /// A rig profile given on the command line (`--rig`, `--trace`).
    Profile,
    /// The rig calibration the recording stores.
    Recording,
    /// The scene's `[rig]` table (the paper's rig when the scene sets none).
    Scene,
}

/// The rig a recording is read with: its settings (gain, filter, trace layout, stimulator
/// channel) and the photodiode calibration the recording carries.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingRig {
    /// The settings in force.
    pub settings: RigSettings,
    /// The recording's photodiode calibration, if it was calibrated.
    pub photodiode: Option<PhotodiodeCalibration>,
    /// Where `settings` came from.
    pub origin: RigOrigin,
}

impl RecordingRig {
    /// The rig for `recording`: a profile given explicitly wins, then the settings the
    /// recording stores (`rig.*` metadata), then the scene's. The photodiode calibration is
    /// always the recording's own. A malformed stored calibration is an error naming the key.
    pub fn resolve(
        recording: &Recording,
        profile: Option<&RigSettings>,
        scene: &RigSettings,
    ) -> Result<RecordingRig, RigError> {
        let stored = RigCalibration::of_recording(recording)?;
        let photodiode = stored.as_ref().and_then(|c| c.photodiode.clone());
        let (settings, origin) = match (profile, stored) {
            (Some(p), _) => (p.clone(), RigOrigin::Profile),
            (None, Some(c)) => (c.settings, RigOrigin::Recording),
            (None, None) => (scene.clone(), RigOrigin::Scene),
        };
        Ok(RecordingRig {
            settings,
            photodiode,
            origin,
        })
    }

    /// A rig of `settings` alone: no photodiode calibration (a recording without `rig.*`
    /// metadata read with the scene's rig).
    pub fn plain(settings: RigSettings) -> RecordingRig {
        RecordingRig {
            settings,
            photodiode: None,
            origin: RigOrigin::Scene,
        }
    }

    /// The drive used when none is asked for: the photodiode when the recording carries a
    /// fitted photodiode calibration (`calibrate --apply-to`), else the command.
    pub fn default_drive(&self) -> Drive {
        match &self.photodiode {
            Some(c) if c.offset_v.is_finite() => Drive::Photodiode,
            _ => Drive::Command,
        }
    }
}

/// Why a recording could not be read with its rig.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be opened or parsed.
    #[error(transparent)]
    Open(#[from] OpenError),
    /// The rig calibration the recording stores is malformed.
    #[error("{path}: {source}")]
    Rig {
        /// The recording.
        path: String,
        /// What is wrong.
        source: RigError,
    },
    /// The trace layout does not fit the recording.
    #[error(transparent)]
    Layout(#[from] LayoutError),
}

/// Opens the recording at `path` and reads it with its rig: resolves the rig
/// ([`RecordingRig::resolve`] with `profile`, the recording's own calibration and `scene`),
/// lays `trace_overrides` over its trace layout, and re-tags the traces by that layout
/// (`rig::apply_layout`). Every command that reads recordings goes through here.
pub fn read_recording(
    path: &std::path::Path,
    profile: Option<&RigSettings>,
    trace_overrides: Option<&TraceLayout>,
    scene: &RigSettings,
) -> Result<(Recording, RecordingRig), ReadError> {
    let mut recording = open_recording(path)?;
    let mut rig =
        RecordingRig::resolve(&recording, profile, scene).map_err(|source| ReadError::Rig {
            path: path.display().to_string(),
            source,
        })?;
    if let Some(overrides) = trace_overrides {
        rig.settings.traces = rig.settings.traces.overridden_by(overrides);
    }
    apply_layout(&mut recording, &rig.settings.traces)?;
    Ok((recording, rig))
}

/// Opens the recording at `path` for reading one sweep at a time
/// ([`crate::sources::RecordingIndex`]) and resolves its rig as [`read_recording`] does. The
/// trace layout (`rig.settings.traces`, with `trace_overrides` laid over it) is not yet
/// applied: apply it to each sweep read (`rig::apply_layout_to_sweep`).
pub fn read_recording_index(
    path: &std::path::Path,
    profile: Option<&RigSettings>,
    trace_overrides: Option<&TraceLayout>,
    scene: &RigSettings,
) -> Result<(crate::sources::RecordingIndex, RecordingRig), ReadError> {
    let index = crate::sources::RecordingIndex::open(path)?;
    let mut rig = RecordingRig::resolve(index.recording(), profile, scene).map_err(|source| {
        ReadError::Rig {
            path: path.display().to_string(),
            source,
        }
    })?;
    if let Some(overrides) = trace_overrides {
        rig.settings.traces = rig.settings.traces.overridden_by(overrides);
    }
    Ok((index, rig))
}

/// Which samples became the stimulus.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum StimulusSource {
    /// The recorded command trace; `filtered` says whether the rig filter was applied here
    /// (false for an efference copy).
    CommandTrace {
        /// The trace's label.
        label: String,
        /// Whether the command filter was applied to it.
        filtered: bool,
    },
    /// The stimulator's DA output rebuilt from the stimulus description, filtered.
    Rebuilt {
        /// The DA channel.
        dac_channel: i32,
    },
    /// The calibrated photodiode trace.
    Photodiode {
        /// The trace's label.
        label: String,
    },
}

impl std::fmt::Display for StimulusSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StimulusSource::CommandTrace { label, filtered } => write!(
                f,
                "command trace {label:?}{}",
                if *filtered {
                    " through the rig's command filter"
                } else {
                    " (efference copy, already filtered)"
                }
            ),
            StimulusSource::Rebuilt { dac_channel } => write!(
                f,
                "stimulator output DA {dac_channel} rebuilt from the stimulus description, \
                 through the rig's command filter"
            ),
            StimulusSource::Photodiode { label } => {
                write!(f, "photodiode trace {label:?} through its calibration")
            }
        }
    }
}

/// The depth the model gets for one sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepStimulus {
    /// Indentation depth per sample, µm.
    pub depth_um: Vec<f64>,
    /// Sample rate, Hz.
    pub sample_rate_hz: f64,
    /// Time of the first sample relative to the sweep start, s.
    pub t0_s: f64,
    /// The drive it came from.
    pub drive: Drive,
    /// The samples it came from.
    pub source: StimulusSource,
}

/// Why a sweep gives no stimulus.
#[derive(Debug, thiserror::Error)]
pub enum StimulusError {
    /// The sweep records no stimulus the model could be driven by.
    #[error("{at}: no stimulus channel: {why}")]
    NoStimulus {
        /// Recording, cell, series and sweep.
        at: String,
        /// What the sweep has instead.
        why: String,
    },
    /// The photodiode drive was asked for without a photodiode trace or calibration.
    #[error("{at}: --drive photodiode: {why}")]
    NoPhotodiode {
        /// Recording, cell, series and sweep.
        at: String,
        /// What is missing.
        why: String,
    },
    /// A stimulus trace in a unit the path cannot read.
    #[error("{at}: {what} {label:?} is in {unit:?}: expected V")]
    Unit {
        /// Recording, cell, series and sweep.
        at: String,
        /// Which trace or output.
        what: &'static str,
        /// Its label.
        label: String,
        /// The unit found.
        unit: String,
    },
    /// A sample that is not a finite number.
    #[error("{at}: {what} sample {index} is not a finite number")]
    NonFinite {
        /// Recording, cell, series and sweep.
        at: String,
        /// Which trace.
        what: &'static str,
        /// The sample's index.
        index: usize,
    },
    /// The rig's filter settings are out of range.
    #[error("{at}: {source}")]
    Rig {
        /// Recording, cell, series and sweep.
        at: String,
        /// The rig error.
        source: RigError,
    },
}

/// The command path, streaming: command volts → µm at the rig's gain, through the rig's
/// command filter unless the command is an efference copy. Feed it consecutive blocks of
/// one stream; a whole sweep is one block.
#[derive(Debug, Clone)]
pub struct CommandToDepth {
    volts_per_um: f64,
    filter: Option<CommandFilter>,
    /// Whether the filter has been put at rest at the stream's first sample.
    started: bool,
}

impl CommandToDepth {
    /// The converter for a command sampled at `sample_rate_hz`, starting at rest.
    pub fn new(rig: &RigSettings, sample_rate_hz: f64) -> Result<CommandToDepth, RigError> {
        Self::with_filtering(rig, sample_rate_hz, !rig.command_is_filtered)
    }

    /// The converter for a DA output as the board plays it (before the filter): always
    /// filtered.
    pub fn for_dac_output(
        rig: &RigSettings,
        sample_rate_hz: f64,
    ) -> Result<CommandToDepth, RigError> {
        Self::with_filtering(rig, sample_rate_hz, true)
    }

    fn with_filtering(
        rig: &RigSettings,
        sample_rate_hz: f64,
        filtered: bool,
    ) -> Result<CommandToDepth, RigError> {
        Ok(CommandToDepth {
            volts_per_um: rig.volts_per_um,
            filter: if filtered {
                Some(CommandFilter::for_rig(rig, sample_rate_hz)?)
            } else {
                None
            },
            started: false,
        })
    }

    /// Whether the rig's filter is applied.
    pub fn filters(&self) -> bool {
        self.filter.is_some()
    }

    /// Appends the depths of `command_v` (the next samples of the stream) to `out`, µm. The
    /// filter starts at rest at the stream's first sample (as `CommandFilter::filter`).
    pub fn extend(&mut self, command_v: &[f64], out: &mut Vec<f64>) {
        let k = self.volts_per_um;
        if !self.started
            && let (Some(f), Some(&first)) = (&mut self.filter, command_v.first())
        {
            f.reset(first / k);
            self.started = true;
        }
        match &mut self.filter {
            Some(f) => out.extend(command_v.iter().map(|&v| f.step(v / k))),
            None => out.extend(command_v.iter().map(|&v| v / k)),
        }
    }

    /// The depths of `command_v`, µm.
    pub fn convert(&mut self, command_v: &[f64]) -> Vec<f64> {
        let mut out = Vec::with_capacity(command_v.len());
        self.extend(command_v, &mut out);
        out
    }
}

/// The depth the model gets for `sweep` of `series`, driven by `drive` on `rig`. `at` names
/// the sweep in messages (file, cell, series, sweep).
pub fn sweep_stimulus(
    series: &Series,
    sweep: &Sweep,
    rig: &RecordingRig,
    drive: Drive,
    at: &str,
) -> Result<SweepStimulus, StimulusError> {
    let settings = &rig.settings;
    let rig_err = |source| StimulusError::Rig {
        at: at.to_string(),
        source,
    };
    match drive {
        Drive::Command => {
            if let Some(t) = sweep.trace(TraceKind::Command) {
                if t.unit != "V" {
                    return Err(StimulusError::Unit {
                        at: at.to_string(),
                        what: "command trace",
                        label: t.label.clone(),
                        unit: t.unit.clone(),
                    });
                }
                check_finite(&t.samples, at, "command trace")?;
                let mut path =
                    CommandToDepth::new(settings, t.sample_rate_hz()).map_err(rig_err)?;
                return Ok(SweepStimulus {
                    depth_um: path.convert(&t.samples),
                    sample_rate_hz: t.sample_rate_hz(),
                    t0_s: t.t0_s,
                    drive,
                    source: StimulusSource::CommandTrace {
                        label: t.label.clone(),
                        filtered: path.filters(),
                    },
                });
            }
            let output = settings
                .stimulator_dac_channel
                .and_then(|da| sweep.rebuilt_output(da));
            match (output, sweep.traces.first()) {
                (Some(o), Some(first)) if !o.amplifier_command => {
                    if o.unit != "V" {
                        return Err(StimulusError::Unit {
                            at: at.to_string(),
                            what: "stimulator output",
                            label: format!("DA {}", o.dac_channel),
                            unit: o.unit.clone(),
                        });
                    }
                    check_finite(&o.samples, at, "stimulator output")?;
                    let rate = first.sample_rate_hz();
                    let mut path =
                        CommandToDepth::for_dac_output(settings, rate).map_err(rig_err)?;
                    Ok(SweepStimulus {
                        depth_um: path.convert(&o.samples),
                        sample_rate_hz: rate,
                        t0_s: 0.0,
                        drive,
                        source: StimulusSource::Rebuilt {
                            dac_channel: o.dac_channel,
                        },
                    })
                }
                _ => Err(StimulusError::NoStimulus {
                    at: at.to_string(),
                    why: no_stimulus_reason(series, sweep, settings),
                }),
            }
        }
        Drive::Photodiode => {
            let no = |why: String| StimulusError::NoPhotodiode {
                at: at.to_string(),
                why,
            };
            let Some(cal) = &rig.photodiode else {
                return Err(no(
                    "the recording has no photodiode calibration (wormtouch calibrate \
                     --apply-to)"
                        .into(),
                ));
            };
            let Some(t) = sweep.trace(TraceKind::Photodiode) else {
                return Err(no(format!(
                    "no photodiode trace (traces: {})",
                    trace_list(sweep)
                )));
            };
            check_finite(&t.samples, at, "photodiode trace")?;
            let depth_um = if cal.offset_v.is_finite() {
                cal.depths_um(&t.samples)
            } else {
                // Gain-only calibration: zero at the resting probe, the mean of the first 5 ms.
                let n = ((0.005 / t.sample_interval_s) as usize).clamp(1, t.samples.len().max(1));
                let rest: Vec<f64> = t.samples.iter().take(n).copied().collect();
                let mut zeroed = cal.clone();
                zeroed.offset_v = rest.iter().sum::<f64>() / rest.len().max(1) as f64;
                zeroed.depths_um(&t.samples)
            };
            Ok(SweepStimulus {
                depth_um,
                sample_rate_hz: t.sample_rate_hz(),
                t0_s: t.t0_s,
                drive,
                source: StimulusSource::Photodiode {
                    label: t.label.clone(),
                },
            })
        }
    }
}

/// Whether `series` has a stimulus the model can be driven by (its first sweep's, by the
/// command); `Err` says why not, as [`sweep_stimulus`] would.
pub fn series_stimulus_check(
    series: &Series,
    rig: &RecordingRig,
    at: &str,
) -> Result<(), StimulusError> {
    match series.sweeps.first() {
        None => Err(StimulusError::NoStimulus {
            at: at.to_string(),
            why: "the series has no sweeps".into(),
        }),
        Some(sweep) => match sweep_stimulus(series, sweep, rig, Drive::Command, at) {
            Ok(_) => Ok(()),
            Err(e @ StimulusError::NoStimulus { .. }) => {
                if sweep.trace(TraceKind::Photodiode).is_some() && rig.photodiode.is_some() {
                    Ok(())
                } else {
                    Err(e)
                }
            }
            Err(e) => Err(e),
        },
    }
}

fn check_finite(samples: &[f64], at: &str, what: &'static str) -> Result<(), StimulusError> {
    match samples.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(StimulusError::NonFinite {
            at: at.to_string(),
            what,
            index,
        }),
        None => Ok(()),
    }
}

/// The sweep's traces in words (`Imon [A], stim [V]`), for messages that say what a sweep
/// records instead of what was looked for.
pub(crate) fn trace_list(sweep: &Sweep) -> String {
    if sweep.traces.is_empty() {
        return "none".into();
    }
    sweep
        .traces
        .iter()
        .map(|t| format!("{} [{}]", t.label, t.unit))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Why `sweep` gives no command: what it records and what its stimulus description drives.
fn no_stimulus_reason(series: &Series, sweep: &Sweep, rig: &RigSettings) -> String {
    let clamp = series
        .metadata
        .get("clamp_mode")
        .map(|m| format!("a {m} series"))
        .unwrap_or_else(|| "the series".to_string());
    let outputs = if sweep.rebuilt.is_empty() {
        "no stimulus description".to_string()
    } else {
        let list: Vec<String> = sweep
            .rebuilt
            .iter()
            .map(|o| {
                format!(
                    "DA {} ({}{})",
                    o.dac_channel,
                    o.unit,
                    if o.amplifier_command {
                        ", the amplifier's command"
                    } else {
                        ""
                    }
                )
            })
            .collect();
        format!("its stimulus description drives {}", list.join(", "))
    };
    let stimulator = match rig.stimulator_dac_channel {
        None => "the rig profile names no stimulator DA channel".to_string(),
        Some(da) => match sweep.rebuilt_output(da) {
            Some(o) if o.amplifier_command => {
                format!("the rig's stimulator channel DA {da} is the amplifier's own command")
            }
            _ => format!("the stimulus description has no DA {da} output"),
        },
    };
    format!(
        "{clamp} with no command trace (traces: {}); {outputs}; {stimulator}",
        trace_list(sweep)
    )
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use super::*;
    use crate::sources::{AmplifierState, RebuiltOutput, Trace};

    fn trace(label: &str, unit: &str, kind: TraceKind, samples: Vec<f64>) -> Trace {
        Trace {
            label: label.into(),
            unit: unit.into(),
            kind,
            sample_interval_s: 1e-4,
            t0_s: 0.0,
            samples,
        }
    }

    fn series(sweep: Sweep) -> Series {
        let mut metadata = BTreeMap::new();
        metadata.insert("clamp_mode".into(), "voltage-clamp".into());
        Series {
            label: "s".into(),
            sweeps: vec![sweep],
            amplifier: AmplifierState::default(),
            metadata,
        }
    }

    fn rig(settings: RigSettings) -> RecordingRig {
        RecordingRig {
            settings,
            photodiode: None,
            origin: RigOrigin::Scene,
        }
    }

    /// A 1 µm step at 0.418 V/µm, 200 samples at 10 kHz, the step at sample 50.
    fn step_v() -> Vec<f64> {
        (0..200)
            .map(|i| if i >= 50 { 0.418 } else { 0.0 })
            .collect()
    }

    #[test]
    fn an_efference_copy_is_not_filtered_again_and_a_dac_command_is() {
        let sweep = Sweep {
            label: "1".into(),
            start_s: 0.0,
            traces: vec![trace("stim", "V", TraceKind::Command, step_v())],
            rebuilt: vec![],
            gaps: Vec::new(),
        };
        let s = series(sweep.clone());
        let raw = sweep_stimulus(
            &s,
            &sweep,
            &rig(RigSettings::default()),
            Drive::Command,
            "x",
        )
        .unwrap();
        // Through the 8-pole 2.5 kHz Bessel: the step is delayed and smooth, and settles
        // at 1 µm.
        assert!(raw.depth_um[50].abs() < 1e-3, "{}", raw.depth_um[50]);
        assert!((raw.depth_um[199] - 1.0).abs() < 1e-6);
        let efference = RigSettings {
            command_is_filtered: true,
            ..RigSettings::default()
        };
        let copy = sweep_stimulus(&s, &sweep, &rig(efference), Drive::Command, "x").unwrap();
        assert_eq!(copy.depth_um[50], 1.0);
        assert_eq!(copy.depth_um[49], 0.0);
        assert_eq!(
            copy.source,
            StimulusSource::CommandTrace {
                label: "stim".into(),
                filtered: false
            }
        );
    }

    #[test]
    fn the_stream_and_the_sweep_are_the_same_samples() {
        let v = step_v();
        let rig = RigSettings::default();
        let whole = CommandToDepth::new(&rig, 1e4).unwrap().convert(&v);
        let mut stream = CommandToDepth::new(&rig, 1e4).unwrap();
        let mut pieces = Vec::new();
        for chunk in v.chunks(7) {
            stream.extend(chunk, &mut pieces);
        }
        assert_eq!(whole, pieces);
    }

    #[test]
    fn only_the_named_stimulator_output_is_a_stimulus() {
        let output = |da, amp: bool| RebuiltOutput {
            dac_channel: da,
            position: 1,
            unit: "V".into(),
            amplifier_command: amp,
            samples: step_v(),
        };
        let sweep = Sweep {
            label: "1".into(),
            start_s: 0.0,
            traces: vec![
                trace("I-mon", "A", TraceKind::Current, vec![0.0; 200]),
                trace("V-mon", "V", TraceKind::Voltage, vec![0.0; 200]),
            ],
            rebuilt: vec![output(0, true), output(2, false)],
            gaps: Vec::new(),
        };
        let s = series(sweep.clone());
        let e = sweep_stimulus(
            &s,
            &sweep,
            &rig(RigSettings::default()),
            Drive::Command,
            "f",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.starts_with("f: no stimulus channel: a voltage-clamp series"),
            "{e}"
        );
        assert!(e.contains("names no stimulator DA channel"), "{e}");
        let amp = RigSettings {
            stimulator_dac_channel: Some(0),
            ..RigSettings::default()
        };
        let e = sweep_stimulus(&s, &sweep, &rig(amp), Drive::Command, "f").unwrap_err();
        assert!(
            e.to_string().contains("is the amplifier's own command"),
            "{e}"
        );
        let stim = RigSettings {
            stimulator_dac_channel: Some(2),
            ..RigSettings::default()
        };
        let got = sweep_stimulus(&s, &sweep, &rig(stim), Drive::Command, "f").unwrap();
        assert_eq!(got.source, StimulusSource::Rebuilt { dac_channel: 2 });
        assert!((got.depth_um[199] - 1.0).abs() < 1e-6);
    }
}
