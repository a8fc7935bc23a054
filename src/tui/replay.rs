//! The replay source: sweeps of a recorded session, series by series.

use std::sync::Arc;

use super::app::{SweepSource, ViewKind};
use super::data::{SweepData, TraceData};
use crate::scene::Scene;
use crate::sources::{Recording, Series, Sweep, TraceKind};
use crate::stimulus::{RecordingRig, StimulusError, sweep_stimulus};

/// Series metadata key of the realization seed the model of a synthetic recording used
/// for that cell (the demo writes it).
pub const REALIZATION_SEED_KEY: &str = "cell.realization_seed";

/// The scene a recording says it was made with.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingScene {
    /// The scene of the `scene.toml` attachment.
    pub scene: Scene,
    /// Whether its key equals the recording's `model.scene_key` metadata (`None` when the
    /// recording has no such key).
    pub matches_model_key: Option<bool>,
}

/// The scene attached to a recording: the `scene.toml` attachment of an MCAP session (the
/// demo attaches the scene its current was generated with, `wormtouch live --scene` the
/// scene it predicted with). `Ok(None)` when the file is not an MCAP session or attaches
/// no scene (also when the file ends, cut off, before one); an attachment that cannot be
/// read or parsed, or a corrupt record before it, is an error naming the file.
/// `recording` (the same file, already read) gives the `model.scene_key` to check against.
pub fn recording_scene(
    path: &std::path::Path,
    recording: &Recording,
) -> Result<Option<RecordingScene>, String> {
    use std::io::Read;

    use crate::sources::mcap_session::{DEFAULT_RECORD_LIMIT, RecordReader, SCENE_ATTACHMENT};
    let shown = path.display();
    let mut file = std::fs::File::open(path).map_err(|e| format!("{shown}: {e}"))?;
    let mut head = [0u8; 8];
    if file.read_exact(&mut head).is_err() || head.as_slice() != mcap::MAGIC {
        return Ok(None); // not MCAP (Patchmaster): no attachments
    }
    let file = std::fs::File::open(path).map_err(|e| format!("{shown}: {e}"))?;
    let records = RecordReader::new(std::io::BufReader::new(file), DEFAULT_RECORD_LIMIT);
    for record in records {
        let record = match record {
            Ok(r) => r,
            // A file cut off mid-write (a killed live session) attaches what it got to.
            Err(e) if e.truncated => return Ok(None),
            Err(e) => return Err(format!("{shown}: looking for {SCENE_ATTACHMENT}: {e}")),
        };
        if let mcap::records::Record::Attachment { header, data, .. } = record
            && header.name == SCENE_ATTACHMENT
        {
            let origin = format!("{shown} ({SCENE_ATTACHMENT})");
            let text =
                std::str::from_utf8(&data).map_err(|e| format!("{origin}: not UTF-8 text: {e}"))?;
            let scene = Scene::from_toml_str(text, &origin).map_err(|e| e.to_string())?;
            let key = scene.key().map_err(|e| format!("{origin}: {e}"))?;
            let matches_model_key = recording.metadata.get("model.scene_key").map(|k| *k == key);
            return Ok(Some(RecordingScene {
                scene,
                matches_model_key,
            }));
        }
    }
    Ok(None)
}

/// A recording as the replay view walks it.
pub struct RecordingSource {
    recording: Recording,
    /// (group, series) of every series, in file order.
    index: Vec<(usize, usize)>,
    /// The rig the recording is read with (settings and photodiode calibration).
    rig: RecordingRig,
    /// QC of every sweep, by (group, series, sweep).
    qc: std::collections::HashMap<(usize, usize, usize), super::data::QcView>,
    /// Predict each series with the realization seed its metadata records.
    cell_seeds: bool,
    /// The libraries of a channel fit (`F`); none: fitting is not offered.
    fit_library: Option<super::fitting::LibraryFn>,
}

impl RecordingSource {
    /// Walks `recording` read with `rig` (`stimulus::read_recording`); the model is driven
    /// by `stimulus::sweep_stimulus` with the rig's default drive, and the photodiode is
    /// shown in µm when its calibration is known.
    pub fn new(recording: Recording, rig: RecordingRig) -> Self {
        let index = recording
            .groups
            .iter()
            .enumerate()
            .flat_map(|(g, grp)| (0..grp.series.len()).map(move |s| (g, s)))
            .collect();
        let qc = super::bridge::recording_qc(&recording, rig.settings.volts_per_um);
        RecordingSource {
            recording,
            index,
            rig,
            qc,
            cell_seeds: false,
            fit_library: None,
        }
    }

    /// Predicts each series with the realization seed its metadata records
    /// ([`REALIZATION_SEED_KEY`]), as the model that made a synthetic recording did: for
    /// the recording's own scene, not for a scene the user chose.
    pub fn with_cell_seeds(mut self, on: bool) -> Self {
        self.cell_seeds = on;
        self
    }

    /// Offers the channel fit (`F`), with its deformation libraries from `library`.
    pub fn with_fit_library(mut self, library: super::fitting::LibraryFn) -> Self {
        self.fit_library = Some(library);
        self
    }

    /// Index of the first series whose position in file order is `n` (0-based), clamped.
    pub fn series_position(&self, n: usize) -> usize {
        n.min(self.index.len().saturating_sub(1))
    }

    /// Position in file order of cell `cell`, series `series` (both from 1), if it exists.
    pub fn position_of(&self, address: crate::sources::SeriesAddress) -> Option<usize> {
        self.index
            .iter()
            .position(|&(g, s)| (g + 1, s + 1) == (address.cell, address.series))
    }

    fn series_ref(&self, i: usize) -> Option<&Series> {
        let (g, s) = *self.index.get(i)?;
        self.recording.groups.get(g)?.series.get(s)
    }

    /// The recording.
    pub fn recording(&self) -> &Recording {
        &self.recording
    }

    /// Builds the display data of one sweep. The model's drive is exactly what
    /// `stimulus::sweep_stimulus` gives `predict --recording` for the same sweep; the
    /// command panel shows the recorded command (or the stimulator output rebuilt from the
    /// stimulus description) in µm.
    pub fn sweep_data(&self, series: &Series, sweep: &Sweep) -> SweepData {
        let vpu = self.rig.settings.volts_per_um;
        let command_um = sweep.trace(TraceKind::Command).map(|t| {
            TraceData::new(
                format!("command {}", t.label),
                t.sample_interval_s,
                t.t0_s,
                t.samples.iter().map(|v| v / vpu).collect(),
            )
        });
        let rebuilt = self
            .rig
            .settings
            .stimulator_dac_channel
            .and_then(|da| sweep.rebuilt_output(da))
            .filter(|o| !o.amplifier_command && o.unit == "V")
            .and_then(|o| {
                let dt = sweep.traces.first()?.sample_interval_s;
                Some(TraceData::new(
                    format!("command (DA {} rebuilt)", o.dac_channel),
                    dt,
                    0.0,
                    o.samples.iter().map(|v| v / vpu).collect(),
                ))
            });
        let command_um = command_um.or(rebuilt);
        let mut notes = Vec::new();
        let photodiode_um = sweep.trace(TraceKind::Photodiode).and_then(|t| {
            match sweep_stimulus(
                series,
                sweep,
                &self.rig,
                crate::stimulus::Drive::Photodiode,
                "",
            ) {
                Ok(s) => Some(TraceData::new(
                    format!("photodiode {}", t.label),
                    t.sample_interval_s,
                    t.t0_s,
                    s.depth_um,
                )),
                Err(_) => {
                    notes.push("photodiode uncalibrated, not shown".to_string());
                    None
                }
            }
        });
        let current_pa = sweep.trace(TraceKind::Current).map(|t| {
            TraceData::new(
                t.label.clone(),
                t.sample_interval_s,
                t.t0_s,
                t.samples.iter().map(|a| a * 1e12).collect(),
            )
        });
        // Current clamp: the membrane voltage (Vmon) is the response, in mV.
        let voltage_mv = sweep.trace(TraceKind::Voltage).map(|t| {
            TraceData::new(
                t.label.clone(),
                t.sample_interval_s,
                t.t0_s,
                t.samples.iter().map(|v| v * 1e3).collect(),
            )
        });
        let current_clamp = series.metadata.get("clamp_mode").map(String::as_str)
            == Some("current-clamp")
            || (current_pa.is_none() && voltage_mv.is_some());
        let drive_um = match sweep_stimulus(series, sweep, &self.rig, self.rig.default_drive(), "")
        {
            Ok(s) => Some((Arc::new(s.depth_um), s.sample_rate_hz)),
            Err(StimulusError::NoStimulus { why, .. }) => {
                notes.push(format!("no stimulus channel: {why}"));
                None
            }
            Err(e) => {
                notes.push(e.to_string().trim_start_matches(": ").to_string());
                None
            }
        };
        let recorded_peaks = match (&current_pa, &drive_um) {
            (Some(c), Some((d, rate))) => super::bridge::measure_peaks(c, d, *rate),
            _ => Vec::new(),
        };
        // Lost samples: the model is driven across the filled gap (`drive_um`, taken
        // above), the traces drawn break there, and the note says how much was lost.
        let (command_um, photodiode_um, current_pa) = (
            command_um.map(|t| show_gaps(t, sweep)),
            photodiode_um.map(|t| show_gaps(t, sweep)),
            current_pa.map(|t| show_gaps(t, sweep)),
        );
        if !sweep.gaps.is_empty() {
            notes.push(format!(
                "{} samples lost in {} gap{} (breaks in the traces)",
                sweep.lost_samples(),
                sweep.gaps.len(),
                if sweep.gaps.len() == 1 { "" } else { "s" }
            ));
        }
        SweepData {
            label: sweep.label.clone(),
            command_um,
            photodiode_um,
            current_pa,
            voltage_mv,
            current_clamp,
            drive_um,
            force_clamp: false,
            recorded_peaks,
            qc: None,
            note: (!notes.is_empty()).then(|| notes.join("; ")),
        }
    }
}

/// `trace` with the sweep's gaps (filled samples, [`Sweep::gaps`]) as NaN, which the
/// charts draw as a break.
fn show_gaps(trace: TraceData, sweep: &Sweep) -> TraceData {
    if sweep.gaps.is_empty() {
        return trace;
    }
    let mut samples = trace.pyramid.samples().to_vec();
    let n = samples.len();
    let index = |t_s: f64| (((t_s - trace.t0_s) / trace.dt_s).round().max(0.0) as usize).min(n);
    for g in &sweep.gaps {
        let from = index(g.start_s);
        samples[from..index(g.end_s()).max(from)].fill(f64::NAN);
    }
    TraceData::new(trace.label.clone(), trace.dt_s, trace.t0_s, samples)
}

impl SweepSource for RecordingSource {
    fn toggle_exclusion(&mut self, series: usize, sweep: usize) -> Result<String, String> {
        use crate::analysis::{Exclusions, SweepKey};
        let &(g, s) = self.index.get(series).ok_or("no such series")?;
        let path = std::path::Path::new(&self.recording.path);
        let mut ex = Exclusions::load_for(&self.recording, path).map_err(|e| e.to_string())?;
        let key = SweepKey {
            cell: g + 1,
            series: s + 1,
            sweep: sweep + 1,
        };
        let now = ex.toggle(key, Some("marked in the replay view".into()));
        ex.save().map_err(|e| e.to_string())?;
        Ok(format!(
            "cell {} series {} sweep {} {} ({})",
            key.cell,
            key.series,
            key.sweep,
            if now { "excluded" } else { "included again" },
            ex.path().display()
        ))
    }
    fn kind(&self) -> ViewKind {
        ViewKind::Replay
    }

    fn name(&self) -> String {
        std::path::Path::new(&self.recording.path)
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_else(|| self.recording.path.clone())
    }

    fn series_count(&self) -> usize {
        self.index.len()
    }

    fn series_label(&self, series: usize) -> String {
        self.series_ref(series)
            .map(|s| s.label.clone())
            .unwrap_or_default()
    }

    fn sweep_count(&self, series: usize) -> usize {
        self.series_ref(series).map(|s| s.sweeps.len()).unwrap_or(0)
    }

    fn series_cell(&self, series: usize) -> Option<(usize, usize)> {
        self.index.get(series).map(|&(g, s)| (g + 1, s + 1))
    }

    fn fit_input(
        &self,
        series: usize,
    ) -> Result<(crate::fit::channels::FitData, super::fitting::LibraryFn), String> {
        let library = self
            .fit_library
            .clone()
            .ok_or("this view has no mechanics to fit with")?;
        let &(g, s) = self.index.get(series).ok_or("no such series")?;
        let path = std::path::Path::new(&self.recording.path);
        let exclusions = crate::analysis::Exclusions::load_for(&self.recording, path)
            .map_err(|e| e.to_string())?;
        let address = crate::sources::SeriesAddress {
            cell: g + 1,
            series: s + 1,
        };
        let data = crate::fit::channels::FitData::from_recording(
            &self.recording,
            &path.display().to_string(),
            &[address],
            &self.rig,
            &exclusions,
        )
        .map_err(|e| e.to_string())?;
        Ok((data, library))
    }

    fn realization_seed(&self, series: usize) -> Option<u64> {
        if !self.cell_seeds {
            return None;
        }
        self.series_ref(series)?
            .metadata
            .get(REALIZATION_SEED_KEY)?
            .parse()
            .ok()
    }

    fn load(&mut self, series: usize, sweep: usize) -> SweepData {
        let Some(s) = self.series_ref(series) else {
            return SweepData {
                note: Some("the recording has no series".into()),
                ..Default::default()
            };
        };
        match s.sweeps.get(sweep) {
            Some(sw) => {
                let mut data = self.sweep_data(s, sw);
                if let Some(&(g, si)) = self.index.get(series) {
                    data.qc = self.qc.get(&(g, si, sweep)).cloned();
                }
                data
            }
            None => SweepData {
                note: Some("this series has no sweeps".into()),
                ..Default::default()
            },
        }
    }
}
