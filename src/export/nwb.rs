//! Recordings of one cell or one worm → one NWB file (`wormtouch export --nwb`).
//!
//! Over 800 lines: the streaming walk (inputs → series → sweeps, `export_recording`) and
//! the per-sweep writing (`write_sweep`, `analyse_sweep`) are one file while the NWB export
//! is being extended; `write_sweep` is the seam to split along.
//!
//! Each input (Patchmaster bundle or MCAP session) is opened with its rig as a
//! `RecordingIndex` (`stimulus::read_recording_index`: its layout and metadata) and read one
//! sweep at a time (one series with `--qc`), each sweep written and dropped before the next,
//! so memory holds one sweep's samples (an MCAP session with a chunk index) or one input
//! (a file read whole), never the output. Samples are stored as the input quantized them
//! (`sources::nwb::stored`); sample gaps go to `/intervals/invalid_times`. Each cell (group)
//! gets an IntracellularElectrode; each series a row of the SequentialRecordingsTable (its
//! protocol as `stimulus_type`, its amplifier state in extra columns); each sweep a row of
//! the SimultaneousRecordingsTable with one IntracellularRecordingsTable row: the current
//! as a VoltageClampSeries (the voltage as a CurrentClampSeries in current clamp) and the
//! piezo command as its stimulus. The photodiode (volts, and µm where calibrated), other
//! traces and the DA outputs rebuilt from the stimulus description go in as TimeSeries.
//! `docs/nwb.md` lists every name.

mod analyses;
pub mod session;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

pub use analyses::{Analyses, MODULE, PredictedRow, SweepRef};

use crate::analysis::{
    DetectParams, Exclusions, MetadataSheet, PeakParams, QcSettings, SweepKey, is_current_clamp,
    measure_sweep, qc_recording,
};
use crate::predict::Prediction;
use crate::rig::{RigCalibration, RigSettings, TraceLayout, apply_layout_to_sweep};
use crate::sources::nwb::layout::{self, nwb_unit, uuid4};
use crate::sources::nwb::stored::store;
use crate::sources::nwb::table::{Column, ColumnData, Table};
use crate::sources::nwb::{
    AttrValue, DeviceInfo, ElectrodeInfo, FileInfo, NwbWriter, PatchClamp, Place, RecordingRow,
    SeriesData, SeriesKind, WriteError, WriteReport,
};
use crate::sources::quantized::{Quantization, SampleStorage};
use crate::sources::{Recording, RecordingIndex, Series, SourceFormat, Sweep, Trace, TraceKind};
use crate::stimulus::{self, Drive, ReadError, RecordingRig};

/// Device names.
const AMPLIFIER: &str = "amplifier";
const PIEZO: &str = "piezo_stimulator";
const PHOTODIODE: &str = "photodiode";

/// Predicts the current of one sweep's depth; the CLI's model (scene, cached library).
pub trait SweepPredictor {
    /// The prediction for `depth_um` sampled at `rate_hz`.
    fn predict(&mut self, depth_um: &[f64], rate_hz: f64) -> Result<Prediction, String>;
    /// The scene's key, its TOML (every default filled in) and where it came from.
    fn scene(&self) -> (String, String, String);
}

/// What an export reads and adds.
#[derive(Default)]
pub struct ExportOptions<'a> {
    /// A rig profile (`--rig`) and its file's text, stored in the file.
    pub rig_profile: Option<(RigSettings, PathBuf, String)>,
    /// `--trace` overrides.
    pub trace_overrides: Option<TraceLayout>,
    /// The scene's rig (the fallback when neither profile nor recording has one).
    pub scene_rig: RigSettings,
    /// The lab's metadata sheet.
    pub sheet: Option<&'a MetadataSheet>,
    /// QC with these settings (`--qc`).
    pub qc: Option<QcSettings>,
    /// Measure the responses (`--measure`).
    pub measure: bool,
    /// Predict every sweep (`--predict`).
    pub predictor: Option<&'a mut dyn SweepPredictor>,
}

/// A sweep left out, and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SkippedSweep {
    /// The input file.
    pub file: String,
    /// `cell.series.sweep` in the input, from 1.
    pub sweep: String,
    /// Why.
    pub why: String,
}

/// What an export wrote.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExportReport {
    /// The inputs, in order.
    pub inputs: Vec<String>,
    /// The NWB file's counts.
    pub written: WriteReport,
    /// Cells (electrodes), series and sweeps written.
    pub cells: usize,
    /// Series written.
    pub series: usize,
    /// Sweeps written.
    pub sweeps: usize,
    /// Partial or unreadable sweeps left out, named.
    pub skipped: Vec<SkippedSweep>,
    /// Sweeps the inputs' `.exclude` sidecars set aside: written and marked, not analysed.
    pub excluded_sweeps: usize,
    /// Sample gaps (samples lost inside a sweep) stored in `/intervals/invalid_times`.
    pub gaps: usize,
    /// Sweeps without a stimulus the model or the measurement could use (`cell.series.sweep: why`).
    pub no_stimulus: Vec<String>,
    /// QC rows (sweeps, series), measured responses and predicted sweeps stored.
    pub analyses: AnalysisCounts,
    /// Warnings (missing metadata that archives require, readers' warnings).
    pub warnings: Vec<String>,
    /// Where the session start time came from.
    pub session_start_time: String,
}

/// Rows of the analysis tables.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AnalysisCounts {
    /// QC rows of sweeps.
    pub qc_sweeps: usize,
    /// QC rows of series.
    pub qc_series: usize,
    /// Measured responses.
    pub measured_responses: usize,
    /// Predicted sweeps.
    pub predicted_sweeps: usize,
}

/// Why an export failed (nothing is left at the output then).
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// An input could not be read.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// The NWB file could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// An input cannot be exported.
    #[error("{file}: {what}")]
    Input {
        /// The input.
        file: String,
        /// What is wrong.
        what: String,
    },
}

/// A name usable in an HDF5 path: ASCII letters, digits and `_`.
fn sanitize(text: &str) -> String {
    let s: String = text
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    let s = s.trim_matches('_').to_string();
    if s.is_empty() { "trace".into() } else { s }
}

/// Why a sweep cannot be written whole, if it cannot: no traces, an empty trace, traces of
/// different lengths (a sweep cut off mid-write), or a non-finite sample.
pub fn partial_reason(sweep: &Sweep) -> Option<String> {
    if sweep.traces.is_empty() {
        return Some("no traces".into());
    }
    if let Some(t) = sweep.traces.iter().find(|t| t.samples.is_empty()) {
        return Some(format!("trace {:?} has no samples", t.label));
    }
    let span = |t: &Trace| t.samples.len() as f64 * t.sample_interval_s;
    let longest = sweep.traces.iter().map(span).fold(0.0, f64::max);
    if let Some(t) = sweep
        .traces
        .iter()
        .find(|t| span(t) < longest - 0.5 * t.sample_interval_s)
    {
        return Some(format!(
            "partial: trace {:?} covers {:.4} s of the sweep's {:.4} s ({} samples)",
            t.label,
            span(t),
            longest,
            t.samples.len()
        ));
    }
    for t in &sweep.traces {
        if let Some(i) = t.samples.iter().position(|v| !v.is_finite()) {
            return Some(format!(
                "trace {:?} sample {i} is {}",
                t.label, t.samples[i]
            ));
        }
    }
    None
}

/// Exports `inputs` (one cell or one worm) to `out` (module docs).
pub fn export_nwb(
    inputs: &[PathBuf],
    out: &Path,
    options: ExportOptions<'_>,
) -> Result<ExportReport, ExportError> {
    let Some(first_path) = inputs.first() else {
        return Err(ExportError::Input {
            file: out.display().to_string(),
            what: "no input files".into(),
        });
    };
    let ExportOptions {
        rig_profile,
        trace_overrides,
        scene_rig,
        sheet,
        qc,
        measure,
        mut predictor,
    } = options;
    let profile = rig_profile.as_ref().map(|(r, _, _)| r);
    let read =
        |p: &Path| stimulus::read_recording_index(p, profile, trace_overrides.as_ref(), &scene_rig);

    let mut warnings = Vec::new();
    let (first_index, first_rig) = read(first_path)?;
    // The first input's layout and metadata (its sweeps are read one at a time below).
    let first = first_index.recording().clone();
    let (start, start_origin) = session::start_time_unix_s(&first, first_path);
    if start.is_none() {
        warnings.push(format!(
            "{}: no start time (none stored, no modification time): the session starts at \
             1970-01-01T00:00:00+00:00",
            first_path.display()
        ));
    }
    let start_unix = start.unwrap_or(0.0);
    let session_start = session::iso8601_utc(start_unix);
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0);
    let fields = sheet
        .and_then(|s| {
            first
                .groups
                .iter()
                .find_map(|g| s.row_for(first_path, &g.label))
                .map(|row| session::SheetFields::of_row(s, row))
        })
        .unwrap_or_default();
    if sheet.is_some() && fields == session::SheetFields::default() {
        warnings.push(format!(
            "--metadata: no row for {} (by File and Cell ID, docs/measure.md): subject and lab \
             fields are not filled",
            first_path.display()
        ));
    }
    let subject = session::subject(first_path, &fields, &mut warnings);
    let mut metadata: BTreeMap<String, String> = first
        .metadata
        .iter()
        .filter(|(k, _)| !k.starts_with("rig."))
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    for (k, v) in stored_rig(&first, &first_rig) {
        metadata.insert(k, v);
    }
    let data_collection = rig_text(&first_rig, rig_profile.as_ref());
    let info = FileInfo {
        identifier: uuid4(),
        session_description: format!(
            "Patch-clamp recordings of C. elegans neurons, exported by wormtouch from {}",
            inputs
                .iter()
                .map(|p| p.file_name().map_or_else(
                    || p.display().to_string(),
                    |n| n.to_string_lossy().to_string()
                ))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        session_start_time: session_start.clone(),
        file_create_date: session::iso8601_utc(now),
        experimenter: fields.experimenter.iter().cloned().collect(),
        lab: fields.lab.clone(),
        institution: fields.institution.clone(),
        experiment_description: fields.experiment.clone(),
        stimulus_notes: None,
        data_collection: Some(data_collection),
        keywords: vec![
            "C. elegans".into(),
            "patch clamp".into(),
            "intracellular electrophysiology".into(),
        ],
        subject: Some(subject),
        wormtouch_metadata: serde_json::to_string(&metadata).unwrap_or_else(|_| "{}".into()),
        sources: inputs.iter().map(|p| p.display().to_string()).collect(),
    };
    let mut w = NwbWriter::create(out, &info)?;
    let (amp_name, manufacturer) = session::amplifier(&first);
    w.add_device(&DeviceInfo {
        name: AMPLIFIER.into(),
        description: format!("patch-clamp amplifier: {amp_name}"),
        manufacturer,
    })?;
    w.add_device(&DeviceInfo {
        name: PIEZO.into(),
        description: format!(
            "piezo stack driving the stimulus probe: {} V/um command gain, {}-pole {} Hz \
             command filter, {} deg from vertical",
            first_rig.settings.volts_per_um,
            first_rig.settings.command_filter_poles,
            first_rig.settings.command_filter_hz,
            first_rig.settings.mounting_angle_deg
        ),
        manufacturer: None,
    })?;
    w.add_device(&DeviceInfo {
        name: PHOTODIODE.into(),
        description: "photodiode reading the probe's motion (volts; calibrated to um where \
                      the recording carries a calibration)"
            .into(),
        manufacturer: None,
    })?;
    let analyses_on = qc.is_some() || measure || predictor.is_some();
    if analyses_on {
        w.add_module(
            MODULE,
            "wormtouch analyses of the intracellular recordings: QC against the inclusion \
             criteria, measured responses, predicted currents",
        )?;
    }

    let mut st = State {
        cells: 0,
        series: 0,
        sweeps: 0,
        sweep_number: 0,
        skipped: Vec::new(),
        no_stimulus: Vec::new(),
        analyses: Analyses::default(),
        seq_meta: Vec::new(),
        sim_labels: Vec::new(),
        sim_excluded: Vec::new(),
        sim_exclusion_reasons: Vec::new(),
        excluded: 0,
        protocols: Vec::new(),
        next_offset_s: 0.0,
        gaps: Vec::new(),
    };
    let predicting = predictor.is_some();
    if let Some(p) = predictor.as_ref() {
        let (key, toml, origin) = p.scene();
        st.analyses.set_scene(key, toml, origin);
    }
    let mut pending = Some((first_index, first_rig));
    for (i, input) in inputs.iter().enumerate() {
        let (mut index, rig) = match pending.take() {
            Some(r) => r,
            None => read(input)?,
        };
        let rec = index.recording().clone();
        warnings.extend(
            rec.warnings
                .iter()
                .map(|m| format!("{}: {m}", input.display())),
        );
        // Inputs after the first start at their own start time when both are known, else
        // after the previous input's last sweep.
        let offset_s = match (start, session::start_time_unix_s(&rec, input)) {
            _ if i == 0 => 0.0,
            (Some(s0), (Some(t), source)) if source.is_stored() && t >= s0 => {
                (t - s0).max(st.next_offset_s)
            }
            _ => st.next_offset_s,
        };
        let p = predictor
            .as_mut()
            .map(|p| &mut **p as &mut dyn SweepPredictor);
        export_recording(
            &mut w,
            &mut index,
            &rig,
            input,
            offset_s,
            &mut st,
            qc.as_ref(),
            measure,
            p,
        )?;
        warnings.extend(
            index
                .sweep_warnings
                .iter()
                .map(|m| format!("{}: {m}", input.display())),
        );
        st.protocols.extend(protocol_notes(&rec, input));
    }
    if st.sweeps == 0 {
        return Err(ExportError::Input {
            file: first_path.display().to_string(),
            what: format!(
                "nothing to export: no whole sweep ({} left out{})",
                st.skipped.len(),
                st.skipped
                    .first()
                    .map(|s| format!(", e.g. {}: {}", s.sweep, s.why))
                    .unwrap_or_default()
            ),
        });
    }
    w.set_general_text("stimulus", &st.protocols.join("\n\n"))?;
    let (rs, cs, hold, meta): (Vec<f64>, Vec<f64>, Vec<f64>, Vec<Vec<String>>) = st
        .seq_meta
        .iter()
        .cloned()
        .fold((vec![], vec![], vec![], vec![]), |mut acc, (a, b, c, d)| {
            acc.0.push(a);
            acc.1.push(b);
            acc.2.push(c);
            acc.3.push(d);
            acc
        });
    let any_meta = meta.iter().any(|m| !m.is_empty());
    let mut seq_columns = vec![
        Column::new(
            layout::COL_RS,
            "Series resistance the amplifier reports, MOhm (NaN: unknown)",
            ColumnData::F64(rs),
        ),
        Column::new(
            layout::COL_CSLOW,
            "C-slow compensation, pF (NaN: unknown)",
            ColumnData::F64(cs),
        ),
        Column::new(
            layout::COL_HOLDING,
            "Holding potential, mV (NaN: unknown)",
            ColumnData::F64(hold),
        ),
    ];
    // A ragged column with no values at all is left out (readers index its first value).
    if any_meta {
        seq_columns.push(Column::new(
            layout::COL_SERIES_METADATA,
            "The series' metadata as the input stores it, one key=value per entry",
            ColumnData::TextList(meta),
        ));
    }
    w.set_sequential_columns(seq_columns);
    w.set_simultaneous_columns(vec![
        Column::new(
            "sweep",
            "cell.series.sweep of the sweep in the export's numbering (from 1; sweeps as numbered in the input)",
            ColumnData::Text(st.sim_labels.clone()),
        ),
        Column::new(
            "excluded",
            "The lab set the sweep aside (the input's .exclude sidecar, docs/measure.md); it is not analysed",
            ColumnData::Bool(st.sim_excluded.clone()),
        ),
        Column::new(
            "exclusion_reason",
            "Why, as the sidecar says (empty: not excluded or no reason given)",
            ColumnData::Text(st.sim_exclusion_reasons.clone()),
        ),
    ]);
    if analyses_on {
        for t in st.analyses.tables(qc.is_some(), measure, predicting) {
            w.add_table(MODULE, t)?;
        }
    }
    let gaps = st.gaps.len();
    if let Some(table) = gap_table(std::mem::take(&mut st.gaps)) {
        w.add_intervals(table)?;
    }
    let (qs, qr, m, p) = st.analyses.counts();
    let written = w.finish()?;
    Ok(ExportReport {
        inputs: inputs.iter().map(|p| p.display().to_string()).collect(),
        written,
        cells: st.cells,
        series: st.series,
        sweeps: st.sweeps,
        skipped: st.skipped,
        excluded_sweeps: st.excluded,
        gaps,
        no_stimulus: st.no_stimulus,
        analyses: AnalysisCounts {
            qc_sweeps: qs,
            qc_series: qr,
            measured_responses: m,
            predicted_sweeps: p,
        },
        warnings,
        session_start_time: format!(
            "{session_start} ({} of {})",
            start_origin.describe(),
            first_path.display()
        ),
    })
}

/// What is carried from input to input.
struct State {
    cells: usize,
    series: usize,
    sweeps: usize,
    sweep_number: u32,
    skipped: Vec<SkippedSweep>,
    no_stimulus: Vec<String>,
    analyses: Analyses,
    /// Per sequential row: Rs, C-slow, holding (NaN unknown), metadata as `key=value`.
    seq_meta: Vec<(f64, f64, f64, Vec<String>)>,
    sim_labels: Vec<String>,
    sim_excluded: Vec<bool>,
    sim_exclusion_reasons: Vec<String>,
    excluded: usize,
    protocols: Vec<String>,
    next_offset_s: f64,
    gaps: Vec<GapRow>,
}

/// One sample gap of a written sweep: a row of `/intervals/invalid_times`.
struct GapRow {
    /// Session time of the first missing sample and just past the last, s.
    start_time_s: f64,
    stop_time_s: f64,
    /// The sweep's row of the SimultaneousRecordingsTable and its `cell.series.sweep`.
    sweep_row: usize,
    sweep: String,
    /// The gap as the recording holds it.
    gap: crate::sources::SampleGap,
}

/// The `invalid_times` TimeIntervals table of the gaps (ascending by start time, as NWB
/// asks), or `None` without gaps.
fn gap_table(mut rows: Vec<GapRow>) -> Option<Table> {
    if rows.is_empty() {
        return None;
    }
    rows.sort_by(|a, b| a.start_time_s.total_cmp(&b.start_time_s));
    let f = |g: &dyn Fn(&GapRow) -> f64| ColumnData::F64(rows.iter().map(g).collect());
    Some(Table::dynamic(
        "invalid_times",
        "Samples lost inside a sweep (a live link's lost packets): the reader filled them \
         with the last value received before the gap (the first after it, at a sweep's \
         start); leave these spans out of analyses",
        vec![
            Column::new(
                "start_time",
                "Session time of the first missing sample, s",
                f(&|r| r.start_time_s),
            ),
            Column::new(
                "stop_time",
                "Session time of the first sample after the gap, s",
                f(&|r| r.stop_time_s),
            ),
            Column::new(
                layout::COL_GAP_SWEEP_ROW,
                "The sweep: a row of /general/intracellular_ephys/simultaneous_recordings",
                ColumnData::Region {
                    table: crate::sources::nwb::layout::path::SIMULTANEOUS.into(),
                    rows: rows.iter().map(|r| r.sweep_row as i64).collect(),
                },
            ),
            Column::new(
                layout::COL_GAP_SWEEP,
                "cell.series.sweep of the sweep (the export's numbering)",
                ColumnData::Text(rows.iter().map(|r| r.sweep.clone()).collect()),
            ),
            Column::new(
                layout::COL_GAP_START_IN_SWEEP,
                "Time of the first missing sample from the sweep's start, s",
                f(&|r| r.gap.start_s),
            ),
            Column::new(
                layout::COL_GAP_SAMPLES,
                "Samples lost (per trace of the sweep)",
                ColumnData::I64(rows.iter().map(|r| r.gap.samples as i64).collect()),
            ),
            Column::new(
                layout::COL_GAP_INTERVAL,
                "Sample interval of the lost samples, s",
                f(&|r| r.gap.sample_interval_s),
            ),
        ],
    ))
}

/// How each trace of a Patchmaster input stores its samples (`heka::sample_storage`),
/// indexed like its recording; empty for other formats (their samples are f64 in the file).
fn sample_storage(rec: &Recording, input: &Path) -> Result<SampleStorage, ExportError> {
    if rec.format != SourceFormat::Patchmaster {
        return Ok(Vec::new());
    }
    let file = input.display().to_string();
    let bytes = std::fs::read(input).map_err(|e| ExportError::Input {
        file: file.clone(),
        what: format!("cannot read: {e}"),
    })?;
    crate::sources::heka::sample_storage(
        &bytes,
        &file,
        &crate::sources::heka::HekaOptions::default(),
    )
    .map_err(|e| ExportError::Input {
        file,
        what: e.to_string(),
    })
}

/// The `rig.*` metadata that reads back as `rig` (`RigCalibration::of_recording`): its
/// settings and photodiode calibration; a gain-only photodiode calibration (offset found
/// per sweep at rest) as the recording's own bare gain key.
fn stored_rig(recording: &Recording, rig: &RecordingRig) -> BTreeMap<String, String> {
    const BARE_GAIN: &str = "rig.photodiode_volts_per_um";
    let gain_only = rig
        .photodiode
        .as_ref()
        .is_some_and(|c| !c.offset_v.is_finite());
    let calibration = RigCalibration {
        settings: rig.settings.clone(),
        photodiode: if gain_only {
            None
        } else {
            rig.photodiode.clone()
        },
    };
    let mut map: BTreeMap<String, String> = calibration
        .to_metadata()
        .into_iter()
        .map(|(k, v)| (format!("rig.{k}"), v))
        .collect();
    if gain_only {
        let bare = recording.metadata.get(BARE_GAIN).cloned().or_else(|| {
            rig.photodiode
                .as_ref()
                .map(|c| (1.0 / c.axial_um_per_volt).to_string())
        });
        if let Some(v) = bare {
            map.insert(BARE_GAIN.into(), v);
        }
    }
    map
}

/// The rig text stored as `general/data_collection`.
fn rig_text(rig: &RecordingRig, profile: Option<&(RigSettings, PathBuf, String)>) -> String {
    let mut text = match profile {
        Some((_, path, toml)) => format!("rig profile {} (--rig):\n{toml}\n", path.display()),
        None => format!(
            "rig settings from {}:\n",
            match rig.origin {
                stimulus::RigOrigin::Profile => "a rig profile",
                stimulus::RigOrigin::Recording => "the recording",
                stimulus::RigOrigin::Scene =>
                    "the scene (the paper's rig unless the scene sets one)",
            }
        ),
    };
    let cal = RigCalibration {
        settings: rig.settings.clone(),
        photodiode: rig.photodiode.clone(),
    };
    text.push_str("settings in force (rig.* keys, docs/rig.md):\n");
    for (k, v) in cal.to_metadata() {
        text.push_str(&format!("{k} = {v}\n"));
    }
    text
}

/// The protocol files of a recording, as text for `general/stimulus`.
fn protocol_notes(rec: &Recording, file: &Path) -> Vec<String> {
    let attachments = session::protocol_attachments(file);
    if !attachments.is_empty() {
        return attachments
            .into_iter()
            .map(|(name, text)| format!("{} attachment {name}:\n{text}", file.display()))
            .collect();
    }
    rec.all_series()
        .map(|(g, s)| {
            let outputs = s
                .metadata
                .get("pgf_outputs")
                .map(String::as_str)
                .unwrap_or("not described");
            format!(
                "{} cell {} series {:?}: protocol {:?}; stimulus outputs: {outputs}",
                file.display(),
                g + 1,
                s.label,
                s.metadata.get("protocol").unwrap_or(&s.label)
            )
        })
        .collect()
}

#[allow(clippy::too_many_arguments)] // one recording's worth of state, passed down once
fn export_recording(
    w: &mut NwbWriter,
    index: &mut RecordingIndex,
    rig: &RecordingRig,
    input: &Path,
    offset_s: f64,
    st: &mut State,
    qc: Option<&QcSettings>,
    measure: bool,
    mut predictor: Option<&mut dyn SweepPredictor>,
) -> Result<(), ExportError> {
    // The layout (labels, starts, metadata); the samples are read sweep by sweep.
    let skeleton = index.recording().clone();
    let rec = &skeleton;
    let file = input.display().to_string();
    let predicting = predictor.is_some();
    let exclusions = Exclusions::load_for(rec, input).map_err(|e| ExportError::Input {
        file: file.clone(),
        what: format!("sweep exclusions: {e}"),
    })?;
    let qc_settings = qc.map(|s| QcSettings {
        volts_per_um: rig.settings.volts_per_um,
        ..s.clone()
    });
    let sources =
        serde_json::to_string(&BTreeMap::from([("file", file.clone())])).map_err(|e| {
            ExportError::Input {
                file: file.clone(),
                what: format!("the input's name as JSON: {e}"),
            }
        })?;
    let storage = sample_storage(rec, input)?;
    let mut last_end = offset_s;
    for (g, group) in rec.groups.iter().enumerate() {
        if group.series.iter().all(|s| s.sweeps.is_empty()) {
            continue;
        }
        st.cells += 1;
        let cell = st.cells;
        let electrode = format!("electrode{cell}");
        w.add_electrode(&ElectrodeInfo {
            name: electrode.clone(),
            description: format!(
                "patch pipette on cell {:?} (cell {} of {file})",
                group.label,
                g + 1
            ),
            device: AMPLIFIER.into(),
            cell_id: Some(group.label.clone()),
            attrs: vec![("wormtouch_source".into(), sources.clone())],
        })?;
        let mut series_no = 0;
        for (s, series) in group.series.iter().enumerate() {
            let mut sims = Vec::new();
            let cc = is_current_clamp(series);
            series_no += 1;
            let seq_index = st.seq_meta.len();
            // QC judges a series from all its sweeps: with --qc the series is read whole
            // (one series in memory), else sweep by sweep.
            let (whole, qc_rows) = match &qc_settings {
                Some(settings) => {
                    let (whole, rows) = qc_series(index, rig, rec, g, s, settings)?;
                    (Some(whole), rows)
                }
                None => (None, Vec::new()),
            };
            for k in 0..series.sweeps.len() {
                let owned;
                let sweep: &Sweep = match whole.as_ref().and_then(|w| w.sweeps.get(k)) {
                    Some(sweep) => sweep,
                    None => {
                        owned = load_sweep(index, rig, rec, (g, s, k))?;
                        &owned
                    }
                };
                let input_at = format!("{}.{}.{}", g + 1, s + 1, k + 1);
                if let Some(why) = partial_reason(sweep) {
                    st.skipped.push(SkippedSweep {
                        file: file.clone(),
                        sweep: input_at,
                        why,
                    });
                    continue;
                }
                let at = SweepRef {
                    cell,
                    series: series_no,
                    sweep: k + 1,
                    row: st.sim_labels.len(),
                };
                let key = format!("{}.{}.{}", at.cell, at.series, at.sweep);
                let names = format!("c{}_s{}_w{}", at.cell, at.series, at.sweep);
                let ctx = SweepCtx {
                    electrode: &electrode,
                    series,
                    sweep,
                    key: &key,
                    names: &names,
                    start_s: offset_s + sweep.start_s,
                    number: st.sweep_number,
                    current_clamp: cc,
                    storage: storage
                        .get(g)
                        .and_then(|x| x.get(s))
                        .and_then(|x| x.get(k))
                        .map_or(&[][..], Vec::as_slice),
                };
                let recording = write_sweep(w, rig, &ctx)?;
                let r = w.add_recording(recording);
                let sweep_row = w.add_simultaneous(&[r])?;
                sims.push(sweep_row);
                for gap in &sweep.gaps {
                    let start_time_s = offset_s + sweep.start_s + gap.start_s;
                    st.gaps.push(GapRow {
                        start_time_s,
                        stop_time_s: start_time_s + gap.samples as f64 * gap.sample_interval_s,
                        sweep_row,
                        sweep: key.clone(),
                        gap: gap.clone(),
                    });
                }
                st.sim_labels.push(key.clone());
                let excluded = exclusions.is_excluded(g + 1, s + 1, k + 1);
                st.sim_excluded.push(excluded);
                st.sim_exclusion_reasons.push(
                    exclusions
                        .reason(SweepKey {
                            cell: g + 1,
                            series: s + 1,
                            sweep: k + 1,
                        })
                        .unwrap_or_default()
                        .to_string(),
                );
                if excluded {
                    st.excluded += 1;
                }
                st.sweep_number += 1;
                st.sweeps += 1;
                let end = offset_s
                    + sweep.start_s
                    + sweep
                        .traces
                        .iter()
                        .map(|t| t.t0_s + t.duration_s())
                        .fold(0.0, f64::max);
                last_end = last_end.max(end);
                if excluded {
                    continue; // set aside by the lab: stored and marked, not analysed
                }
                if let Some(row) = qc_rows
                    .iter()
                    .find(|q| q.cell == g + 1 && q.series == s + 1 && q.sweep == Some(k + 1))
                {
                    st.analyses.qc_sweep(at, row.clone());
                }
                if measure || predicting {
                    let p = predictor
                        .as_mut()
                        .map(|p| &mut **p as &mut dyn SweepPredictor);
                    let sweep_at = SweepAt {
                        at,
                        file: &file,
                        names: &names,
                        start_s: offset_s + sweep.start_s,
                    };
                    analyse_sweep(w, rig, series, sweep, &sweep_at, measure, p, st)?;
                }
            }
            if sims.is_empty() {
                continue;
            }
            let seq = w.add_sequential(&sims, &series.label)?;
            debug_assert_eq!(seq, seq_index);
            st.series += 1;
            let a = &series.amplifier;
            st.seq_meta.push((
                a.series_resistance_mohm.unwrap_or(f64::NAN),
                a.c_slow_pf.unwrap_or(f64::NAN),
                a.holding_mv.unwrap_or(f64::NAN),
                series
                    .metadata
                    .iter()
                    .map(|(k, v)| format!("{k}={v}"))
                    .collect(),
            ));
            if let Some(row) = qc_rows
                .iter()
                .find(|q| q.cell == g + 1 && q.series == s + 1 && q.sweep.is_none())
            {
                let mut row = row.clone();
                row.cell = cell;
                row.series = series_no;
                st.analyses.qc_series(seq, row);
            }
        }
    }
    st.next_offset_s = (last_end + 1.0).ceil();
    Ok(())
}

/// Sweep `at` (cell, series, sweep from 0) of `index`, its traces tagged by the rig's
/// layout.
fn load_sweep(
    index: &mut RecordingIndex,
    rig: &RecordingRig,
    rec: &Recording,
    at: (usize, usize, usize),
) -> Result<Sweep, ExportError> {
    let (g, s, k) = at;
    let mut sweep = index
        .load_sweep(g, s, k)
        .map_err(|e| ExportError::Read(ReadError::Open(e)))?;
    let warnings = apply_layout_to_sweep(&rec.path, &rig.settings.traces, at, &mut sweep)
        .map_err(|e| ExportError::Read(ReadError::Layout(e)))?;
    // A layout warning is given once per series, as `apply_layout` gives it.
    let series = format!("{}: cell {} series {} sweep ", rec.path, g + 1, s + 1);
    for w in warnings {
        if !index.sweep_warnings.iter().any(|x| x.starts_with(&series)) {
            index.sweep_warnings.push(w);
        }
    }
    Ok(sweep)
}

/// Series `s` of cell `g` read whole and its QC rows (`qc_recording`, numbered as in the
/// input).
fn qc_series(
    index: &mut RecordingIndex,
    rig: &RecordingRig,
    rec: &Recording,
    g: usize,
    s: usize,
    settings: &QcSettings,
) -> Result<(Series, Vec<crate::analysis::QcRow>), ExportError> {
    let (Some(group), Some(series)) = (
        rec.groups.get(g),
        rec.groups.get(g).and_then(|x| x.series.get(s)),
    ) else {
        return Err(ExportError::Input {
            file: rec.path.clone(),
            what: format!("no series {}.{}", g + 1, s + 1),
        });
    };
    let mut whole = series.clone();
    for k in 0..whole.sweeps.len() {
        whole.sweeps[k] = load_sweep(index, rig, rec, (g, s, k))?;
    }
    let one = Recording {
        path: rec.path.clone(),
        format: rec.format,
        groups: vec![crate::sources::Group {
            label: group.label.clone(),
            series: vec![whole],
        }],
        metadata: rec.metadata.clone(),
        warnings: Vec::new(),
    };
    let mut rows = qc_recording(&one, settings);
    for row in &mut rows {
        row.cell = g + 1;
        row.series = s + 1;
    }
    let whole = one
        .groups
        .into_iter()
        .next()
        .and_then(|c| c.series.into_iter().next())
        .unwrap_or_else(|| series.clone());
    Ok((whole, rows))
}

/// One sweep's names and numbers.
struct SweepCtx<'a> {
    electrode: &'a str,
    series: &'a Series,
    sweep: &'a Sweep,
    key: &'a str,
    names: &'a str,
    start_s: f64,
    number: u32,
    current_clamp: bool,
    /// How the input stores each trace's samples, by trace index (empty: f64).
    storage: &'a [Option<Quantization>],
}

/// Writes one sweep's TimeSeries; returns its IntracellularRecordingsTable row.
fn write_sweep(
    w: &mut NwbWriter,
    rig: &RecordingRig,
    c: &SweepCtx<'_>,
) -> Result<RecordingRow, ExportError> {
    let response_kind = if c.current_clamp {
        TraceKind::Voltage
    } else {
        TraceKind::Current
    };
    let response_index =
        c.sweep.traces.iter().position(|t| {
            t.kind == response_kind && t.unit == if c.current_clamp { "V" } else { "A" }
        });
    let stimulus_index = c
        .sweep
        .traces
        .iter()
        .position(|t| t.kind == TraceKind::Command);
    let patch = PatchClamp {
        electrode: c.electrode.to_string(),
        stimulus_description: c.series.label.clone(),
        sweep_number: c.number,
        gain: 1.0,
    };
    let common = |t: &Trace, index: usize, kind: &str| -> Vec<(String, AttrValue)> {
        vec![
            (
                layout::ATTR_SWEEP.into(),
                AttrValue::Text(c.key.to_string()),
            ),
            (layout::ATTR_LABEL.into(), AttrValue::Text(t.label.clone())),
            (layout::ATTR_KIND.into(), AttrValue::Text(kind.to_string())),
            (layout::ATTR_UNIT.into(), AttrValue::Text(t.unit.clone())),
            (layout::ATTR_T0.into(), AttrValue::Number(t.t0_s)),
            (
                layout::ATTR_SWEEP_START.into(),
                AttrValue::Number(c.sweep.start_s),
            ),
            (
                layout::ATTR_SWEEP_LABEL.into(),
                AttrValue::Text(c.sweep.label.clone()),
            ),
            (
                layout::ATTR_TRACE_INDEX.into(),
                AttrValue::Number(index as f64),
            ),
        ]
    };
    let mut used: Vec<String> = Vec::new();
    let mut name_for = |base: String| -> String {
        let mut name = base.clone();
        let mut n = 2;
        while used.contains(&name) {
            name = format!("{base}_{n}");
            n += 1;
        }
        used.push(name.clone());
        name
    };
    let mut response: Option<(String, usize)> = None;
    let mut stimulus: Option<(String, usize)> = None;
    let mut first_written: Option<(String, usize)> = None;
    for (index, t) in c.sweep.traces.iter().enumerate() {
        let kind_name = crate::sources::mcap_session::kind_name(t.kind);
        let name = name_for(format!("{}_{}_{}", c.names, kind_name, sanitize(&t.label)));
        let is_response = Some(index) == response_index;
        let is_stimulus = Some(index) == stimulus_index;
        let (place, kind, patch_clamp, description) = if is_response && !c.current_clamp {
            (
                Place::Acquisition,
                SeriesKind::VoltageClamp {
                    capacitance_slow_f: c.series.amplifier.c_slow_pf.map(|p| p * 1e-12),
                    series_resistance_ohm: c
                        .series
                        .amplifier
                        .series_resistance_mohm
                        .map(|r| r * 1e6),
                },
                Some(patch.clone()),
                format!(
                    "membrane current in voltage clamp (trace {:?}; holding {} mV)",
                    t.label,
                    c.series
                        .amplifier
                        .holding_mv
                        .map_or("unknown".into(), |v| v.to_string())
                ),
            )
        } else if is_response {
            (
                Place::Acquisition,
                SeriesKind::CurrentClamp,
                Some(patch.clone()),
                format!("membrane potential in current clamp (trace {:?})", t.label),
            )
        } else if is_stimulus {
            (
                Place::Presentation,
                SeriesKind::Plain,
                None,
                format!(
                    "piezo stack command (trace {:?}), {} V per um of stack travel",
                    t.label, rig.settings.volts_per_um
                ),
            )
        } else {
            let what = match t.kind {
                TraceKind::Photodiode => "photodiode reading of the probe's motion",
                TraceKind::Voltage => "membrane potential monitor",
                TraceKind::Current => "current monitor",
                TraceKind::Command => "command",
                TraceKind::Force => "force on the probe",
                TraceKind::Other => "recorded trace",
            };
            (
                Place::Acquisition,
                SeriesKind::Plain,
                None,
                format!("{what} (trace {:?})", t.label),
            )
        };
        let stored = store(
            &t.samples,
            c.storage.get(index).and_then(Option::as_ref),
            1.0,
        );
        let path = w.write_series(&SeriesData {
            name,
            place,
            kind,
            patch_clamp,
            data: stored.data,
            unit: nwb_unit(&t.unit).to_string(),
            conversion: stored.conversion,
            offset: stored.offset,
            rate_hz: t.sample_rate_hz(),
            starting_time_s: c.start_s + t.t0_s,
            description,
            comments: format!("wormtouch sweep {} ({:?})", c.key, c.sweep.label),
            attrs: common(t, index, kind_name),
        })?;
        if first_written.is_none() {
            first_written = Some((path.clone(), t.samples.len()));
        }
        if is_response {
            response = Some((path.clone(), t.samples.len()));
        }
        if is_stimulus {
            stimulus = Some((path.clone(), t.samples.len()));
        }
        if t.kind == TraceKind::Photodiode && rig.photodiode.is_some() {
            let at = format!("sweep {}", c.key);
            if let Ok(depth) =
                stimulus::sweep_stimulus(c.series, c.sweep, rig, Drive::Photodiode, &at)
            {
                let name = name_for(format!("{}_photodiode_um_{}", c.names, sanitize(&t.label)));
                let stored = store(&depth.depth_um, None, 1e-6);
                w.write_series(&SeriesData {
                    name,
                    place: Place::Acquisition,
                    kind: SeriesKind::Plain,
                    patch_clamp: None,
                    data: stored.data,
                    unit: "meters".into(),
                    conversion: stored.conversion,
                    offset: stored.offset,
                    rate_hz: depth.sample_rate_hz,
                    starting_time_s: c.start_s + depth.t0_s,
                    description: format!(
                        "the probe's axial motion from photodiode trace {:?} through the \
                         recording's calibration (data in um)",
                        t.label
                    ),
                    comments: format!("wormtouch sweep {}", c.key),
                    attrs: common(t, index, "photodiode-um"),
                })?;
            }
        }
    }
    let dt = c.sweep.traces.first().map_or(1e-4, |t| t.sample_interval_s);
    let mut amplifier_stimulus: Option<(String, usize)> = None;
    for o in &c.sweep.rebuilt {
        let kind = match (o.amplifier_command, o.unit.as_str()) {
            (true, "V") => SeriesKind::VoltageClampStimulus,
            (true, "A") => SeriesKind::CurrentClampStimulus,
            _ => SeriesKind::Plain,
        };
        let pc = if matches!(kind, SeriesKind::Plain) {
            None
        } else {
            Some(patch.clone())
        };
        let is_amp_stimulus = match kind {
            SeriesKind::VoltageClampStimulus => !c.current_clamp,
            SeriesKind::CurrentClampStimulus => c.current_clamp,
            _ => false,
        };
        let is_stim_da =
            rig.settings.stimulator_dac_channel == Some(o.dac_channel) && !o.amplifier_command;
        let name = name_for(format!("{}_rebuilt_da{}", c.names, o.dac_channel.max(0)));
        let mut attrs = vec![
            (
                layout::ATTR_SWEEP.into(),
                AttrValue::Text(c.key.to_string()),
            ),
            (layout::ATTR_KIND.into(), AttrValue::Text("rebuilt".into())),
            (layout::ATTR_UNIT.into(), AttrValue::Text(o.unit.clone())),
            (
                layout::ATTR_DAC.into(),
                AttrValue::Number(o.dac_channel as f64),
            ),
            (
                layout::ATTR_POSITION.into(),
                AttrValue::Number(o.position as f64),
            ),
            (
                layout::ATTR_AMP_COMMAND.into(),
                AttrValue::Number(if o.amplifier_command { 1.0 } else { 0.0 }),
            ),
        ];
        attrs.push((
            layout::ATTR_SWEEP_START.into(),
            AttrValue::Number(c.sweep.start_s),
        ));
        let stored = store(&o.samples, None, 1.0);
        let path = w.write_series(&SeriesData {
            name,
            place: Place::Presentation,
            kind,
            patch_clamp: pc,
            data: stored.data,
            unit: nwb_unit(&o.unit).to_string(),
            conversion: stored.conversion,
            offset: stored.offset,
            rate_hz: 1.0 / dt,
            starting_time_s: c.start_s,
            description: format!(
                "DA channel {} output rebuilt from the stimulus description{}",
                o.dac_channel,
                if o.amplifier_command {
                    " (the amplifier's command)"
                } else {
                    ""
                }
            ),
            comments: format!("wormtouch sweep {}", c.key),
            attrs,
        })?;
        if stimulus.is_none() && is_stim_da {
            stimulus = Some((path.clone(), o.samples.len()));
        }
        if amplifier_stimulus.is_none() && is_amp_stimulus {
            amplifier_stimulus = Some((path, o.samples.len()));
        }
    }
    // Without a piezo command (recorded or rebuilt), the recording's stimulus is the
    // amplifier's own command, rebuilt from the stimulus description.
    let stimulus = stimulus.or(amplifier_stimulus);
    // No current (or voltage, in current clamp) trace: the first trace stands in, so the
    // sweep is still a recording of the tables.
    let Some(response) = response.or(first_written) else {
        return Err(ExportError::Input {
            file: c.key.to_string(),
            what: "a sweep without traces reached the writer".into(),
        });
    };
    Ok(RecordingRow {
        electrode: c.electrode.to_string(),
        stimulus,
        response,
    })
}

/// Where an analysed sweep is: its table reference, input file, name prefix and session
/// time of its start, s.
struct SweepAt<'a> {
    at: SweepRef,
    file: &'a str,
    names: &'a str,
    start_s: f64,
}

/// Measures and predicts one sweep, as `measure` and `predict --recording` do.
#[allow(clippy::too_many_arguments)] // the sweep, where it is and what to add
fn analyse_sweep(
    w: &mut NwbWriter,
    rig: &RecordingRig,
    series: &Series,
    sweep: &Sweep,
    place: &SweepAt<'_>,
    measure: bool,
    predictor: Option<&mut dyn SweepPredictor>,
    st: &mut State,
) -> Result<(), ExportError> {
    let (at, file, names) = (place.at, place.file, place.names);
    let where_ = format!(
        "{file}: cell {} series {} sweep {}",
        at.cell, at.series, at.sweep
    );
    if measure {
        match stimulus::sweep_stimulus(series, sweep, rig, Drive::Command, &where_) {
            Ok(stim) => {
                let current = sweep.trace(TraceKind::Current).filter(|t| t.unit == "A");
                match current {
                    Some(current) => {
                        let pa: Vec<f64> = current.samples.iter().map(|v| v * 1e12).collect();
                        let m = measure_sweep(
                            &stim.depth_um,
                            stim.sample_rate_hz,
                            &pa,
                            current.sample_rate_hz(),
                            &DetectParams::default(),
                            &PeakParams::default(),
                        )
                        .map_err(|e| ExportError::Input {
                            file: file.to_string(),
                            what: format!(
                                "cell {} series {} sweep {}: measurement: {e}",
                                at.cell, at.series, at.sweep
                            ),
                        })?;
                        for (n, (s, r)) in m
                            .stimuli
                            .into_iter()
                            .zip(m.measurement.responses)
                            .enumerate()
                        {
                            st.analyses.measured(at, s, r, n + 1);
                        }
                    }
                    None => st
                        .no_stimulus
                        .push(format!("{}: no current trace in A to measure", at_text(at))),
                }
            }
            Err(e) => st.no_stimulus.push(format!("{}: {e}", at_text(at))),
        }
    }
    if let Some(p) = predictor {
        let drive = rig.default_drive();
        match stimulus::sweep_stimulus(series, sweep, rig, drive, &where_) {
            Ok(stim) => {
                let pred = p
                    .predict(&stim.depth_um, stim.sample_rate_hz)
                    .map_err(|e| ExportError::Input {
                        file: file.to_string(),
                        what: format!(
                            "cell {} series {} sweep {}: prediction: {e}",
                            at.cell, at.series, at.sweep
                        ),
                    })?;
                if let Some(i) = pred
                    .current_mean_pa
                    .iter()
                    .chain(&pred.current_sd_pa)
                    .position(|v| !v.is_finite())
                {
                    return Err(ExportError::Input {
                        file: file.to_string(),
                        what: format!(
                            "cell {} series {} sweep {}: the prediction has a non-finite value at {i}",
                            at.cell, at.series, at.sweep
                        ),
                    });
                }
                let start = place.start_s + stim.t0_s;
                let mut write = |suffix: &str, data: &[f64], what: &str| {
                    let stored = store(data, None, 1e-12);
                    w.write_series(&SeriesData {
                        name: format!("{names}_predicted_{suffix}"),
                        place: Place::Processing(MODULE.into()),
                        kind: SeriesKind::Plain,
                        patch_clamp: None,
                        data: stored.data,
                        unit: "amperes".into(),
                        conversion: stored.conversion,
                        offset: stored.offset,
                        rate_hz: pred.sample_rate_hz,
                        starting_time_s: start,
                        description: format!(
                            "{what} of the current predicted for sweep {} over {} realizations (data in pA)",
                            at_text(at),
                            pred.realizations
                        ),
                        comments: format!("scene {}", pred.scene_key),
                        attrs: vec![(layout::ATTR_SWEEP.into(), AttrValue::Text(at_text(at)))],
                    })
                };
                let mean = write("mean", &pred.current_mean_pa, "mean")?;
                let sd = write("sd", &pred.current_sd_pa, "SD across realizations")?;
                let peak_pa = pred
                    .current_mean_pa
                    .iter()
                    .copied()
                    .fold(0.0f64, |m, v| if v.abs() > m.abs() { v } else { m });
                st.analyses.predicted(PredictedRow {
                    at,
                    mean: (mean, pred.current_mean_pa.len()),
                    sd,
                    drive: match drive {
                        Drive::Command => "command".into(),
                        Drive::Photodiode => "photodiode".into(),
                    },
                    realizations: pred.realizations,
                    clamped_samples: pred.clamped_samples,
                    peak_pa,
                });
            }
            Err(e) => {
                let note = format!("{}: {e}", at_text(at));
                if !st.no_stimulus.contains(&note) {
                    st.no_stimulus.push(note);
                }
            }
        }
    }
    Ok(())
}

fn at_text(at: SweepRef) -> String {
    format!("{}.{}.{}", at.cell, at.series, at.sweep)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trace(label: &str, n: usize, dt: f64) -> Trace {
        Trace {
            label: label.into(),
            unit: "V".into(),
            kind: TraceKind::Other,
            sample_interval_s: dt,
            t0_s: 0.0,
            samples: vec![0.0; n],
        }
    }

    fn sweep(traces: Vec<Trace>) -> Sweep {
        Sweep {
            label: "s".into(),
            start_s: 0.0,
            traces,
            rebuilt: vec![],
            gaps: vec![],
        }
    }

    #[test]
    fn partial_sweeps_are_told_from_whole_ones() {
        assert_eq!(
            partial_reason(&sweep(vec![trace("a", 100, 1e-4), trace("b", 100, 1e-4)])),
            None
        );
        // Same span at another rate is whole.
        assert_eq!(
            partial_reason(&sweep(vec![trace("a", 100, 1e-4), trace("b", 50, 2e-4)])),
            None
        );
        let why =
            partial_reason(&sweep(vec![trace("a", 100, 1e-4), trace("b", 60, 1e-4)])).unwrap();
        assert!(
            why.starts_with("partial: trace \"b\"") && why.contains("60 samples"),
            "{why}"
        );
        assert!(
            partial_reason(&sweep(vec![trace("a", 0, 1e-4)]))
                .unwrap()
                .contains("no samples")
        );
        assert_eq!(partial_reason(&sweep(vec![])).as_deref(), Some("no traces"));
        let mut t = trace("a", 10, 1e-4);
        t.samples[3] = f64::NAN;
        assert!(
            partial_reason(&sweep(vec![t]))
                .unwrap()
                .contains("sample 3 is NaN")
        );
        assert_eq!(sanitize("I-mon (pA)"), "I_mon__pA");
        assert_eq!(sanitize("--"), "trace");
    }
}
