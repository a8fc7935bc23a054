//! The replay source: sweeps of a recorded session, series by series.

use std::sync::Arc;

use super::app::{SweepSource, ViewKind};
use super::data::{SweepData, TraceData};
use crate::rig::{PhotodiodeCalibration, RigCalibration, RigSettings};
use crate::sources::{Recording, Series, Sweep, TraceKind};

/// A recording as the replay view walks it.
pub struct RecordingSource {
    recording: Recording,
    /// (group, series) of every series, in file order.
    index: Vec<(usize, usize)>,
    rig: RigSettings,
    /// Photodiode calibration, when the rig was calibrated.
    photodiode: Option<PhotodiodeCalibration>,
}

impl RecordingSource {
    /// Walks `recording` with the rig settings `rig`; the photodiode is shown in µm when
    /// its calibration is known.
    pub fn new(
        recording: Recording,
        rig: RigSettings,
        photodiode: Option<PhotodiodeCalibration>,
    ) -> Self {
        let index = recording
            .groups
            .iter()
            .enumerate()
            .flat_map(|(g, grp)| (0..grp.series.len()).map(move |s| (g, s)))
            .collect();
        RecordingSource {
            recording,
            index,
            rig,
            photodiode,
        }
    }

    /// Index of the first series whose position in file order is `n` (0-based), clamped.
    pub fn series_position(&self, n: usize) -> usize {
        n.min(self.index.len().saturating_sub(1))
    }

    fn series_ref(&self, i: usize) -> Option<&Series> {
        let (g, s) = *self.index.get(i)?;
        self.recording.groups.get(g)?.series.get(s)
    }

    /// The recording.
    pub fn recording(&self) -> &Recording {
        &self.recording
    }

    /// Builds the display data of one sweep.
    pub fn sweep_data(&self, series: &Series, sweep: &Sweep) -> SweepData {
        let vpu = self.rig.volts_per_um;
        let command_um = sweep.trace(TraceKind::Command).map(|t| {
            TraceData::new(
                format!("command {}", t.label),
                t.sample_interval_s,
                t.t0_s,
                t.samples.iter().map(|v| v / vpu).collect(),
            )
        });
        let rebuilt = sweep.rebuilt_command_um.as_ref().and_then(|c| {
            let dt = sweep.traces.first()?.sample_interval_s;
            Some((c.clone(), dt))
        });
        let command_um = command_um.or_else(|| {
            rebuilt
                .as_ref()
                .map(|(c, dt)| TraceData::new("command (rebuilt)", *dt, 0.0, c.clone()))
        });
        let mut note = None;
        let photodiode_um =
            sweep
                .trace(TraceKind::Photodiode)
                .and_then(|t| match &self.photodiode {
                    Some(k) => Some(TraceData::new(
                        format!("photodiode {}", t.label),
                        t.sample_interval_s,
                        t.t0_s,
                        k.depths_um(&t.samples),
                    )),
                    None => {
                        note = Some("photodiode uncalibrated, not shown".to_string());
                        None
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
        let drive_um = command_um
            .as_ref()
            .map(|c| (Arc::new(c.pyramid.samples().to_vec()), 1.0 / c.dt_s));
        let edges_s = drive_um
            .as_ref()
            .map(|(d, rate)| super::bridge::stimulus_edges(d, *rate))
            .unwrap_or_default();
        let recorded_peaks = current_pa
            .as_ref()
            .map(|c| super::bridge::measure_peaks(c, &edges_s))
            .unwrap_or_default();
        SweepData {
            label: sweep.label.clone(),
            command_um,
            photodiode_um,
            current_pa,
            drive_um,
            force_clamp: false,
            recorded_peaks,
            qc: super::bridge::series_qc(series),
            edges_s,
            note,
        }
    }
}

/// The rig calibration a recording carries (its `rig.*` metadata), if any.
pub fn recording_calibration(recording: &Recording) -> Option<RigCalibration> {
    let map: std::collections::BTreeMap<String, String> = recording
        .metadata
        .iter()
        .filter_map(|(k, v)| k.strip_prefix("rig.").map(|k| (k.to_string(), v.clone())))
        .collect();
    if map.is_empty() {
        return None;
    }
    RigCalibration::from_metadata(&map).ok()
}

impl SweepSource for RecordingSource {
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

    fn load(&mut self, series: usize, sweep: usize) -> SweepData {
        let Some(s) = self.series_ref(series) else {
            return SweepData {
                note: Some("the recording has no series".into()),
                ..Default::default()
            };
        };
        match s.sweeps.get(sweep) {
            Some(sw) => self.sweep_data(s, sw),
            None => SweepData {
                note: Some("this series has no sweeps".into()),
                ..Default::default()
            },
        }
    }
}
