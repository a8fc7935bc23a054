//! [`NwbWriter`]: an NWB 2.x file laid out as pynwb writes it, streamed one TimeSeries at a
//! time.
//!
//! The writer works on a temporary file beside the output (`OUT.partial-<pid>`) and renames
//! it over the output only in [`NwbWriter::finish`]; a writer dropped before that (an error
//! midway) removes the temporary file, so no half-written file is ever left as the output.
//! Sample datasets are written as they come ([`NwbWriter::write_series`]) and not kept; the
//! tables (a few values per sweep) are kept in memory and written at the end.

use std::path::{Path, PathBuf};

use super::h5::{H5Error, H5File, H5Result};
use super::layout::{self, NWB_VERSION, path};
use super::stored::SampleData;
use super::table::{Column, ColumnData, Table, join, type_attrs, write_table};

/// File-level metadata of an NWBFile.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FileInfo {
    /// Unique identifier of the file (a UUID).
    pub identifier: String,
    /// What the session is.
    pub session_description: String,
    /// Start of the session, ISO 8601 with a UTC offset.
    pub session_start_time: String,
    /// When the file was made, ISO 8601 with a UTC offset.
    pub file_create_date: String,
    /// Who recorded (NWB `experimenter`).
    pub experimenter: Vec<String>,
    /// The lab.
    pub lab: Option<String>,
    /// The institution.
    pub institution: Option<String>,
    /// The experiment (NWB `experiment_description`).
    pub experiment_description: Option<String>,
    /// Notes about stimuli: the protocol files (NWB `general/stimulus`).
    pub stimulus_notes: Option<String>,
    /// Notes about data collection: the rig profile (NWB `general/data_collection`).
    pub data_collection: Option<String>,
    /// Keywords.
    pub keywords: Vec<String>,
    /// The subject.
    pub subject: Option<SubjectInfo>,
    /// JSON written as the root's `wormtouch_metadata` attribute.
    pub wormtouch_metadata: String,
    /// The input files, written as the root's `wormtouch_sources` attribute (JSON).
    pub sources: Vec<String>,
}

/// NWB `Subject`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SubjectInfo {
    /// Identifier of the animal.
    pub subject_id: String,
    /// Latin binomial (`Caenorhabditis elegans`).
    pub species: String,
    /// Strain.
    pub strain: Option<String>,
    /// Sex as NWB best practice spells it for the species (C. elegans: `XX`, `XO`).
    pub sex: Option<String>,
    /// Age, ISO 8601 duration (`P3D`) or range (`P2D/P3D`).
    pub age: Option<String>,
    /// Free text (developmental stage).
    pub description: Option<String>,
    /// Genotype.
    pub genotype: Option<String>,
}

/// NWB `Device`.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceInfo {
    /// Name (the group's name).
    pub name: String,
    /// What it is.
    pub description: String,
    /// Maker.
    pub manufacturer: Option<String>,
}

/// NWB `IntracellularElectrode`.
#[derive(Debug, Clone, PartialEq)]
pub struct ElectrodeInfo {
    /// Name (the group's name).
    pub name: String,
    /// What it is.
    pub description: String,
    /// The device's name (a group in `/general/devices`).
    pub device: String,
    /// The cell it recorded from.
    pub cell_id: Option<String>,
    /// Extra attributes (name, JSON text).
    pub attrs: Vec<(String, String)>,
}

/// Where a TimeSeries goes.
#[derive(Debug, Clone, PartialEq)]
pub enum Place {
    /// `/acquisition`.
    Acquisition,
    /// `/stimulus/presentation`.
    Presentation,
    /// A processing module (`/processing/<name>`, created by [`NwbWriter::add_module`]).
    Processing(String),
}

/// The neurodata type of a TimeSeries and its type-specific fields.
#[derive(Debug, Clone, PartialEq)]
pub enum SeriesKind {
    /// A plain `TimeSeries`.
    Plain,
    /// `VoltageClampSeries` (response in amperes), with the amplifier state.
    VoltageClamp {
        /// Slow capacitance compensation, F (`capacitance_slow`).
        capacitance_slow_f: Option<f64>,
        /// Whole-cell series resistance, Ω (`whole_cell_series_resistance_comp`).
        series_resistance_ohm: Option<f64>,
    },
    /// `CurrentClampSeries` (response in volts).
    CurrentClamp,
    /// `VoltageClampStimulusSeries` (the amplifier's voltage command, volts).
    VoltageClampStimulus,
    /// `CurrentClampStimulusSeries` (the amplifier's current command, amperes).
    CurrentClampStimulus,
}

impl SeriesKind {
    fn neurodata_type(&self) -> &'static str {
        match self {
            SeriesKind::Plain => "TimeSeries",
            SeriesKind::VoltageClamp { .. } => "VoltageClampSeries",
            SeriesKind::CurrentClamp => "CurrentClampSeries",
            SeriesKind::VoltageClampStimulus => "VoltageClampStimulusSeries",
            SeriesKind::CurrentClampStimulus => "CurrentClampStimulusSeries",
        }
    }

    fn is_patch_clamp(&self) -> bool {
        !matches!(self, SeriesKind::Plain)
    }
}

/// Per-series fields of PatchClampSeries.
#[derive(Debug, Clone, PartialEq)]
pub struct PatchClamp {
    /// The electrode's name.
    pub electrode: String,
    /// The protocol (`stimulus_description`).
    pub stimulus_description: String,
    /// Sweep number (`sweep_number`), unique per sweep within the file.
    pub sweep_number: u32,
    /// Gain of the recording, in the unit per volt (`gain`); 1 when data are already in SI.
    pub gain: f64,
}

/// A value of an extra attribute.
#[derive(Debug, Clone, PartialEq)]
pub enum AttrValue {
    /// Text.
    Text(String),
    /// A number.
    Number(f64),
}

/// One TimeSeries to write.
#[derive(Debug, Clone, PartialEq)]
pub struct SeriesData<'a> {
    /// Name (unique within its place).
    pub name: String,
    /// Where it goes.
    pub place: Place,
    /// Its type.
    pub kind: SeriesKind,
    /// PatchClampSeries fields (required for every kind but `Plain`).
    pub patch_clamp: Option<PatchClamp>,
    /// The samples in their stored type (`stored::store` picks it).
    pub data: SampleData<'a>,
    /// NWB unit name (`amperes`, `volts`, `meters`).
    pub unit: String,
    /// value in `unit` = data × conversion + offset.
    pub conversion: f64,
    /// See `conversion`.
    pub offset: f64,
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// Time of the first sample from the session start, s.
    pub starting_time_s: f64,
    /// What it is.
    pub description: String,
    /// Free comments.
    pub comments: String,
    /// Extra attributes on the group (wormtouch's round-trip fields).
    pub attrs: Vec<(String, AttrValue)>,
}

/// A row of the IntracellularRecordingsTable: an electrode, its stimulus and response.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingRow {
    /// The electrode's name.
    pub electrode: String,
    /// The stimulus TimeSeries (path, samples); None: none recorded.
    pub stimulus: Option<(String, usize)>,
    /// The response TimeSeries (path, samples).
    pub response: (String, usize),
}

/// Counts of what a finished file holds.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct WriteReport {
    /// The file written.
    pub path: PathBuf,
    /// TimeSeries written.
    pub series: usize,
    /// Samples written, all TimeSeries together.
    pub samples: u64,
    /// Rows of the IntracellularRecordingsTable.
    pub recordings: usize,
    /// Rows of the SimultaneousRecordingsTable.
    pub simultaneous: usize,
    /// Rows of the SequentialRecordingsTable.
    pub sequential: usize,
    /// Bytes of the file.
    pub bytes: u64,
    /// TimeSeries per stored sample type (`int16`, `float32`, `float64`, …).
    pub stored_types: std::collections::BTreeMap<String, usize>,
}

/// Why an NWB file could not be written.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// An HDF5 operation failed.
    #[error(transparent)]
    H5(#[from] H5Error),
    /// The caller's data break a rule of the format.
    #[error("{path}: {what}")]
    Invalid {
        /// The output file.
        path: String,
        /// What is wrong.
        what: String,
    },
    /// The finished temporary file could not be moved over the output.
    #[error("{}: cannot rename {} over it: {source}", path.display(), temp.display())]
    Rename {
        /// The output.
        path: PathBuf,
        /// The temporary file.
        temp: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
}

/// A sequential recording: its simultaneous recordings and the protocol.
#[derive(Debug, Clone, PartialEq)]
struct SequentialRow {
    simultaneous: Vec<i64>,
    stimulus_type: String,
}

/// An NWB file being written (module docs).
pub struct NwbWriter {
    h5: Option<H5File>,
    out: PathBuf,
    temp: PathBuf,
    recordings: Vec<RecordingRow>,
    simultaneous: Vec<Vec<i64>>,
    sequential: Vec<SequentialRow>,
    simultaneous_columns: Vec<Column>,
    sequential_columns: Vec<Column>,
    modules: Vec<String>,
    tables: Vec<(String, Table)>,
    intervals: Vec<Table>,
    series: usize,
    samples: u64,
    stored_types: std::collections::BTreeMap<String, usize>,
}

impl Drop for NwbWriter {
    fn drop(&mut self) {
        if let Some(h5) = self.h5.take() {
            let _ = h5.close();
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}

/// The temporary file an export to `out` writes before renaming it.
pub fn temp_path(out: &Path) -> PathBuf {
    let mut name = out
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(format!(".partial-{}", std::process::id()));
    out.with_file_name(name)
}

impl NwbWriter {
    /// Starts the file `out` (as a temporary file beside it) with the NWBFile's fixed groups
    /// and `info`.
    pub fn create(out: &Path, info: &FileInfo) -> Result<NwbWriter, WriteError> {
        let temp = temp_path(out);
        let h5 = H5File::create_named(&temp, &format!("{} (being written)", out.display()))?;
        let mut w = NwbWriter {
            h5: Some(h5),
            out: out.to_path_buf(),
            temp,
            recordings: Vec::new(),
            simultaneous: Vec::new(),
            sequential: Vec::new(),
            simultaneous_columns: Vec::new(),
            sequential_columns: Vec::new(),
            modules: Vec::new(),
            tables: Vec::new(),
            intervals: Vec::new(),
            series: 0,
            samples: 0,
            stored_types: std::collections::BTreeMap::new(),
        };
        w.write_file_info(info)?;
        Ok(w)
    }

    /// The open file: present from `create` until `finish` consumes the writer.
    fn h5(&self) -> H5Result<&H5File> {
        self.h5.as_ref().ok_or_else(|| self.closed())
    }

    fn closed(&self) -> H5Error {
        H5Error {
            file: self.out.display().to_string(),
            object: "/".to_string(),
            what: "the NWB writer was used after it finished".to_string(),
        }
    }

    fn invalid(&self, what: impl std::fmt::Display) -> WriteError {
        WriteError::Invalid {
            path: self.out.display().to_string(),
            what: what.to_string(),
        }
    }

    fn write_file_info(&mut self, info: &FileInfo) -> H5Result<()> {
        let h5 = self.h5()?;
        let root = h5.root()?;
        type_attrs(h5, &root, "NWBFile", "core")?;
        h5.attr_str(&root, "nwb_version", NWB_VERSION)?;
        h5.attr_str(&root, layout::ATTR_METADATA, &info.wormtouch_metadata)?;
        let sources = serde_json::to_string(&info.sources).unwrap_or_else(|_| "[]".into());
        h5.attr_str(&root, layout::ATTR_SOURCES, &sources)?;
        h5.dataset_ascii_array(&root, "file_create_date", &[info.file_create_date.as_str()])?;
        h5.dataset_str(&root, "identifier", &info.identifier)?;
        h5.dataset_str(&root, "session_description", &info.session_description)?;
        h5.dataset_ascii(&root, "session_start_time", &info.session_start_time)?;
        h5.dataset_ascii(&root, "timestamps_reference_time", &info.session_start_time)?;
        for g in [
            "acquisition",
            "analysis",
            "processing",
            "stimulus",
            "general",
        ] {
            h5.create_group(&format!("/{g}"))?;
        }
        for g in ["presentation", "templates"] {
            h5.create_group(&format!("/stimulus/{g}"))?;
        }
        h5.create_group(path::DEVICES)?;
        h5.create_group(path::ICEPHYS)?;
        let general = h5.group("/general")?;
        let optional = [
            ("lab", &info.lab),
            ("institution", &info.institution),
            ("experiment_description", &info.experiment_description),
            ("stimulus", &info.stimulus_notes),
            ("data_collection", &info.data_collection),
        ];
        for (name, value) in optional {
            if let Some(v) = value {
                h5.dataset_str(&general, name, v)?;
            }
        }
        if !info.experimenter.is_empty() {
            h5.dataset_str_array(&general, "experimenter", &info.experimenter)?;
        }
        if !info.keywords.is_empty() {
            h5.dataset_str_array(&general, "keywords", &info.keywords)?;
        }
        if let Some(s) = &info.subject {
            let g = h5.create_group("/general/subject")?;
            type_attrs(h5, &g, "Subject", "core")?;
            h5.dataset_str(&g, "subject_id", &s.subject_id)?;
            h5.dataset_str(&g, "species", &s.species)?;
            let optional = [
                ("strain", &s.strain),
                ("sex", &s.sex),
                ("age", &s.age),
                ("description", &s.description),
                ("genotype", &s.genotype),
            ];
            for (name, value) in optional {
                if let Some(v) = value {
                    let d = h5.dataset_str(&g, name, v)?;
                    if name == "age" {
                        h5.attr_str(&d, "reference", "birth")?;
                    }
                }
            }
        }
        Ok(())
    }

    /// Adds a device under `/general/devices`.
    pub fn add_device(&mut self, device: &DeviceInfo) -> Result<(), WriteError> {
        let h5 = self.h5()?;
        let g = h5.create_group(&join(path::DEVICES, &device.name))?;
        type_attrs(h5, &g, "Device", "core")?;
        h5.attr_str(&g, "description", &device.description)?;
        if let Some(m) = &device.manufacturer {
            h5.attr_str(&g, "manufacturer", m)?;
        }
        Ok(())
    }

    /// Adds an intracellular electrode (linked to its device) under
    /// `/general/intracellular_ephys`.
    pub fn add_electrode(&mut self, electrode: &ElectrodeInfo) -> Result<(), WriteError> {
        let h5 = self.h5()?;
        let device = join(path::DEVICES, &electrode.device);
        if !h5.exists(&device) {
            return Err(self.invalid(format!(
                "electrode {}: device {} was not added",
                electrode.name, electrode.device
            )));
        }
        let g = h5.create_group(&join(path::ICEPHYS, &electrode.name))?;
        type_attrs(h5, &g, "IntracellularElectrode", "core")?;
        h5.dataset_str(&g, "description", &electrode.description)?;
        if let Some(c) = &electrode.cell_id {
            h5.dataset_str(&g, "cell_id", c)?;
        }
        for (k, v) in &electrode.attrs {
            h5.attr_str(&g, k, v)?;
        }
        h5.soft_link(&g, "device", &device)?;
        Ok(())
    }

    /// Writes the text dataset `/general/<name>` (an NWBFile's free-text fields:
    /// `stimulus`, `data_collection`, `notes`, …); empty text writes nothing.
    pub fn set_general_text(&mut self, name: &str, text: &str) -> Result<(), WriteError> {
        if text.is_empty() {
            return Ok(());
        }
        let h5 = self.h5()?;
        if h5.exists(&join("/general", name)) {
            return Err(self.invalid(format!("/general/{name}: written twice")));
        }
        let general = h5.group("/general")?;
        h5.dataset_str(&general, name, text)?;
        Ok(())
    }

    /// Adds a processing module `/processing/<name>`.
    pub fn add_module(&mut self, name: &str, description: &str) -> Result<(), WriteError> {
        let h5 = self.h5()?;
        let g = h5.create_group(&join(path::PROCESSING, name))?;
        type_attrs(h5, &g, "ProcessingModule", "core")?;
        h5.attr_str(&g, "description", description)?;
        self.modules.push(name.to_string());
        Ok(())
    }

    /// Writes one TimeSeries now (its samples are not kept). Returns its absolute path.
    pub fn write_series(&mut self, s: &SeriesData<'_>) -> Result<String, WriteError> {
        let parent = match &s.place {
            Place::Acquisition => path::ACQUISITION.to_string(),
            Place::Presentation => path::PRESENTATION.to_string(),
            Place::Processing(m) => {
                if !self.modules.contains(m) {
                    return Err(self.invalid(format!("{}: no processing module {m}", s.name)));
                }
                join(path::PROCESSING, m)
            }
        };
        let at = join(&parent, &s.name);
        if !(s.rate_hz.is_finite() && s.rate_hz > 0.0) {
            return Err(self.invalid(format!("{at}: sample rate {} Hz", s.rate_hz)));
        }
        if let Some((i, v)) = s.data.first_non_finite() {
            return Err(self.invalid(format!("{at}: sample {i} is {v}")));
        }
        let h5 = self.h5()?;
        if h5.exists(&at) {
            return Err(self.invalid(format!("{at}: written twice")));
        }
        let g = h5.create_group(&at)?;
        type_attrs(h5, &g, s.kind.neurodata_type(), "core")?;
        h5.attr_str(&g, "description", &s.description)?;
        h5.attr_str(&g, "comments", &s.comments)?;
        let data = match &s.data {
            SampleData::F64(v) => h5.dataset_samples(&g, "data", v)?,
            SampleData::F32(v) => h5.dataset_samples(&g, "data", v)?,
            SampleData::I16(v) => h5.dataset_samples(&g, "data", v)?,
            SampleData::I32(v) => h5.dataset_samples(&g, "data", v)?,
        };
        h5.attr_num(&data, "conversion", s.conversion)?;
        h5.attr_num(&data, "offset", s.offset)?;
        h5.attr_num(&data, "resolution", -1.0f64)?;
        h5.attr_str(&data, "unit", &s.unit)?;
        let t = h5.dataset_num(&g, "starting_time", s.starting_time_s)?;
        h5.attr_num(&t, "rate", s.rate_hz)?;
        h5.attr_str(&t, "unit", "seconds")?;
        match (&s.kind, &s.patch_clamp) {
            (k, Some(pc)) if k.is_patch_clamp() => {
                let electrode = join(path::ICEPHYS, &pc.electrode);
                if !h5.exists(&electrode) {
                    return Err(
                        self.invalid(format!("{at}: electrode {} was not added", pc.electrode))
                    );
                }
                h5.attr_str(&g, "stimulus_description", &pc.stimulus_description)?;
                h5.attr_num(&g, "sweep_number", pc.sweep_number)?;
                h5.dataset_num(&g, "gain", pc.gain)?;
                h5.soft_link(&g, "electrode", &electrode)?;
            }
            (k, None) if k.is_patch_clamp() => {
                return Err(self.invalid(format!(
                    "{at}: a {} needs an electrode, protocol and sweep number",
                    k.neurodata_type()
                )));
            }
            _ => {}
        }
        if let SeriesKind::VoltageClamp {
            capacitance_slow_f,
            series_resistance_ohm,
        } = &s.kind
        {
            if let Some(c) = capacitance_slow_f {
                let d = h5.dataset_num(&g, "capacitance_slow", *c)?;
                h5.attr_str(&d, "unit", "farads")?;
            }
            if let Some(r) = series_resistance_ohm {
                let d = h5.dataset_num(&g, "whole_cell_series_resistance_comp", *r)?;
                h5.attr_str(&d, "unit", "ohms")?;
            }
        }
        for (k, v) in &s.attrs {
            match v {
                AttrValue::Text(t) => h5.attr_str(&g, k, t)?,
                AttrValue::Number(x) => h5.attr_num(&g, k, *x)?,
            }
        }
        self.series += 1;
        self.samples += s.data.len() as u64;
        *self
            .stored_types
            .entry(s.data.type_name().to_string())
            .or_default() += 1;
        Ok(at)
    }

    /// Adds a row to the IntracellularRecordingsTable; returns its index.
    pub fn add_recording(&mut self, row: RecordingRow) -> usize {
        self.recordings.push(row);
        self.recordings.len() - 1
    }

    /// Adds a row to the SimultaneousRecordingsTable (recordings made at once: one sweep);
    /// returns its index.
    pub fn add_simultaneous(&mut self, recordings: &[usize]) -> Result<usize, WriteError> {
        if let Some(&r) = recordings.iter().find(|&&r| r >= self.recordings.len()) {
            return Err(self.invalid(format!(
                "simultaneous recording names recording {r}, which does not exist"
            )));
        }
        self.simultaneous
            .push(recordings.iter().map(|&r| r as i64).collect());
        Ok(self.simultaneous.len() - 1)
    }

    /// Adds a row to the SequentialRecordingsTable (one series of one protocol); returns
    /// its index.
    pub fn add_sequential(
        &mut self,
        simultaneous: &[usize],
        stimulus_type: &str,
    ) -> Result<usize, WriteError> {
        if let Some(&r) = simultaneous.iter().find(|&&r| r >= self.simultaneous.len()) {
            return Err(self.invalid(format!(
                "sequential recording names simultaneous recording {r}, which does not exist"
            )));
        }
        self.sequential.push(SequentialRow {
            simultaneous: simultaneous.iter().map(|&r| r as i64).collect(),
            stimulus_type: stimulus_type.to_string(),
        });
        Ok(self.sequential.len() - 1)
    }

    /// Extra columns of the SimultaneousRecordingsTable (one value per row, at finish).
    pub fn set_simultaneous_columns(&mut self, columns: Vec<Column>) {
        self.simultaneous_columns = columns;
    }

    /// Extra columns of the SequentialRecordingsTable (one value per row, at finish).
    pub fn set_sequential_columns(&mut self, columns: Vec<Column>) {
        self.sequential_columns = columns;
    }

    /// Adds a DynamicTable to the processing module `module`, written by
    /// [`NwbWriter::finish`] after the icephys tables (its regions may point into them);
    /// returns the path it will have.
    pub fn add_table(&mut self, module: &str, table: Table) -> Result<String, WriteError> {
        if !self.modules.iter().any(|m| m == module) {
            return Err(self.invalid(format!(
                "table {}: no processing module {module}",
                table.name
            )));
        }
        let at = join(&join(path::PROCESSING, module), &table.name);
        self.tables.push((module.to_string(), table));
        Ok(at)
    }

    /// Adds a TimeIntervals table under `/intervals` (e.g. `invalid_times`), written by
    /// [`NwbWriter::finish`] after the icephys tables (its regions may point into them);
    /// returns the path it will have. Its columns must begin with `start_time` and
    /// `stop_time`, rows ascending by `start_time`.
    pub fn add_intervals(&mut self, table: Table) -> Result<String, WriteError> {
        let names: Vec<&str> = table.columns.iter().map(|c| c.name.as_str()).collect();
        if names.get(..2) != Some(&["start_time", "stop_time"][..]) {
            return Err(self.invalid(format!(
                "intervals {}: columns {names:?} do not begin with start_time, stop_time",
                table.name
            )));
        }
        if self.intervals.iter().any(|t| t.name == table.name) {
            return Err(self.invalid(format!("intervals {}: added twice", table.name)));
        }
        let at = join(path::INTERVALS, &table.name);
        self.intervals.push(Table {
            neurodata_type: ("TimeIntervals", "core"),
            ..table
        });
        Ok(at)
    }

    /// Writes the icephys tables, closes the file and renames it over the output.
    pub fn finish(mut self) -> Result<WriteReport, WriteError> {
        self.write_icephys_tables()?;
        let h5 = self.h5()?;
        for (module, table) in &self.tables {
            let parent_path = join(path::PROCESSING, module);
            let parent = h5.group(&parent_path)?;
            write_table(h5, &parent, &parent_path, table, 0)?;
        }
        if !self.intervals.is_empty() {
            let parent = if h5.exists(path::INTERVALS) {
                h5.group(path::INTERVALS)?
            } else {
                h5.create_group(path::INTERVALS)?
            };
            for table in &self.intervals {
                write_table(h5, &parent, path::INTERVALS, table, 0)?;
            }
        }
        let recordings = self.recordings.len();
        let simultaneous = self.simultaneous.len();
        let sequential = self.sequential.len();
        let Some(h5) = self.h5.take() else {
            return Err(self.closed().into());
        };
        if let Err(e) = h5.close() {
            let _ = std::fs::remove_file(&self.temp);
            return Err(e.into());
        }
        if let Err(source) = std::fs::rename(&self.temp, &self.out) {
            let _ = std::fs::remove_file(&self.temp);
            return Err(WriteError::Rename {
                path: self.out.clone(),
                temp: self.temp.clone(),
                source,
            });
        }
        let bytes = std::fs::metadata(&self.out).map(|m| m.len()).unwrap_or(0);
        Ok(WriteReport {
            path: self.out.clone(),
            series: self.series,
            samples: self.samples,
            recordings,
            simultaneous,
            sequential,
            bytes,
            stored_types: self.stored_types.clone(),
        })
    }

    fn write_icephys_tables(&mut self) -> Result<(), WriteError> {
        if self.recordings.is_empty() {
            return Err(self.invalid("nothing to export: no sweep was written"));
        }
        for (what, columns, rows) in [
            (
                "simultaneous",
                &self.simultaneous_columns,
                self.simultaneous.len(),
            ),
            (
                "sequential",
                &self.sequential_columns,
                self.sequential.len(),
            ),
        ] {
            if let Some(c) = columns.iter().find(|c| c.data.len() != rows) {
                return Err(self.invalid(format!(
                    "{what} recordings column {} has {} rows, the table {rows}",
                    c.name,
                    c.data.len()
                )));
            }
        }
        let h5 = self.h5()?;
        let n = self.recordings.len();
        // The IntracellularRecordingsTable: an AlignedDynamicTable with three category
        // tables and no columns of its own.
        let g = h5.create_group(path::RECORDINGS)?;
        type_attrs(h5, &g, "IntracellularRecordingsTable", "core")?;
        h5.attr_str(
            &g,
            "description",
            "A table to group together a stimulus and response from a single electrode and a \
             single simultaneous recording and for storing metadata about the intracellular \
             recording.",
        )?;
        h5.attr_str_array(&g, "categories", &["electrodes", "stimuli", "responses"])?;
        h5.attr_str_array(&g, "colnames", &[])?;
        let ids: Vec<i64> = (0..n as i64).collect();
        let id = h5.dataset_array(&g, "id", &ids)?;
        type_attrs(h5, &id, "ElementIdentifiers", "hdmf-common")?;
        let electrode_refs: Vec<String> = self
            .recordings
            .iter()
            .map(|r| join(path::ICEPHYS, &r.electrode))
            .collect();
        if let Some(e) = electrode_refs.iter().find(|e| !h5.exists(e)) {
            return Err(self.invalid(format!(
                "a recording names electrode {e}, which was not added"
            )));
        }
        let electrodes_table = Table {
            name: "electrodes".into(),
            neurodata_type: ("IntracellularElectrodesTable", "core"),
            description: "Table for storing intracellular electrode related metadata.".into(),
            columns: vec![Column::new(
                "electrode",
                "Column for storing the reference to the intracellular electrode",
                ColumnData::Refs(electrode_refs),
            )],
        };
        write_table(h5, &g, path::RECORDINGS, &electrodes_table, n)?;
        // A recording without a stimulus points at its response with (-1, -1), as pynwb.
        let stimuli: Vec<(i32, i32, String)> = self
            .recordings
            .iter()
            .map(|r| match &r.stimulus {
                Some((p, count)) => (0, *count as i32, p.clone()),
                None => (-1, -1, r.response.0.clone()),
            })
            .collect();
        let responses: Vec<(i32, i32, String)> = self
            .recordings
            .iter()
            .map(|r| (0, r.response.1 as i32, r.response.0.clone()))
            .collect();
        for (name, ty, desc, col, rows) in [
            (
                "stimuli",
                "IntracellularStimuliTable",
                "Table for storing intracellular stimulus related metadata.",
                (
                    "stimulus",
                    "Column storing the reference to the recorded stimulus for the recording (rows)",
                ),
                stimuli,
            ),
            (
                "responses",
                "IntracellularResponsesTable",
                "Table for storing intracellular response related metadata.",
                (
                    "response",
                    "Column storing the reference to the recorded response for the recording (rows)",
                ),
                responses,
            ),
        ] {
            let t = Table {
                name: name.into(),
                neurodata_type: (ty, "core"),
                description: desc.into(),
                columns: vec![Column::new(col.0, col.1, ColumnData::TimeSeries(rows))],
            };
            write_table(h5, &g, path::RECORDINGS, &t, n)?;
        }
        let mut sim_columns = vec![Column::new(
            "recordings",
            "Column with references to one or more rows in the IntracellularRecordingsTable table",
            ColumnData::RegionList {
                table: path::RECORDINGS.to_string(),
                rows: self.simultaneous.clone(),
            },
        )];
        sim_columns.extend(self.simultaneous_columns.iter().cloned());
        let icephys = h5.group(path::ICEPHYS)?;
        let sim = Table {
            name: "simultaneous_recordings".into(),
            neurodata_type: ("SimultaneousRecordingsTable", "core"),
            description: "A table for grouping different intracellular recordings from the \
                          IntracellularRecordingsTable table together that were recorded \
                          simultaneously from different electrodes."
                .into(),
            columns: sim_columns,
        };
        write_table(h5, &icephys, path::ICEPHYS, &sim, 0)?;
        let mut seq_columns = vec![
            Column::new(
                "simultaneous_recordings",
                "Column with references to one or more rows in the SimultaneousRecordingsTable table",
                ColumnData::RegionList {
                    table: path::SIMULTANEOUS.to_string(),
                    rows: self
                        .sequential
                        .iter()
                        .map(|s| s.simultaneous.clone())
                        .collect(),
                },
            ),
            Column::new(
                "stimulus_type",
                "Column storing the type of stimulus used for the sequential recording",
                ColumnData::Text(
                    self.sequential
                        .iter()
                        .map(|s| s.stimulus_type.clone())
                        .collect(),
                ),
            ),
        ];
        seq_columns.extend(self.sequential_columns.iter().cloned());
        let seq = Table {
            name: "sequential_recordings".into(),
            neurodata_type: ("SequentialRecordingsTable", "core"),
            description: "A table for grouping different intracellular recording \
                          simultaneous_recordings from the SimultaneousRecordingsTable table \
                          together. This is typically used to group together \
                          simultaneous_recordings where the a sequence of stimuli of the same \
                          type with varying parameters have been presented in a sequence."
                .into(),
            columns: seq_columns,
        };
        write_table(h5, &icephys, path::ICEPHYS, &seq, 0)?;
        Ok(())
    }
}
