//! The crash-safe streaming session writer, and `Recording` → session file.
//!
//! Every message is written straight to the file inside the current chunk; a chunk is
//! closed (its header and message indexes written, the buffer handed to the OS) whenever
//! the device time reaches one second past the chunk's first message, and on
//! [`SessionWriter::flush`], which also fsyncs. A process killed at any point therefore
//! leaves a file whose every closed chunk is whole: the reader recovers everything up to
//! the last closed chunk and says so in a warning. [`SessionWriter::finish`] writes the
//! summary (schemas, channels, statistics, chunk/metadata/attachment indexes) and footer.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions, Writer};
use prost::Message as _;

use super::error::{SessionError, SessionErrorKind};
use super::layout::*;
use super::schema::{self, SampleBlock, SweepMarker};
use crate::sources::{Recording, TraceKind};

/// Longest span of device time one chunk covers, ns.
pub const CHUNK_SPAN_NS: u64 = 1_000_000_000;
/// Largest uncompressed chunk before it is closed regardless of time, bytes.
pub const CHUNK_MAX_BYTES: u64 = 8 << 20;
/// Most samples `write_recording` puts in one block.
pub const RECORDING_BLOCK_SAMPLES: usize = 4096;

struct TraceChannel {
    spec: TraceSpec,
    id: u16,
    sequence: u32,
}

/// What a finished session holds.
#[derive(Debug, Clone, PartialEq)]
pub struct WriteSummary {
    /// The file written.
    pub path: PathBuf,
    /// Sample blocks written.
    pub blocks: u64,
    /// Samples written (all traces).
    pub samples: u64,
    /// Sweep markers written.
    pub sweeps: u64,
    /// Chunks closed.
    pub chunks: u64,
    /// Size of the file, bytes.
    pub bytes: u64,
}

/// Streams a session to an MCAP file (see the module docs for the crash guarantees).
pub struct SessionWriter {
    path: PathBuf,
    writer: Option<Writer<BufWriter<File>>>,
    sync: File,
    traces: Vec<TraceChannel>,
    sweep_channel: u16,
    sweep_sequence: u32,
    chunk_start_ns: Option<u64>,
    blocks: u64,
    samples: u64,
    sweeps: u64,
    chunks: u64,
}

impl SessionWriter {
    /// Creates `path` and writes the session's metadata, cells, series and attachments,
    /// then flushes, so even a session killed before its first sample names its cell.
    pub fn create(path: &Path, info: &SessionInfo) -> Result<Self, SessionError> {
        let err = |kind| SessionError::new(path, kind);
        let file = File::create(path).map_err(|source| {
            err(SessionErrorKind::Io {
                what: "cannot create",
                source,
            })
        })?;
        let sync = file.try_clone().map_err(|source| {
            err(SessionErrorKind::Io {
                what: "cannot duplicate the file handle",
                source,
            })
        })?;
        let compression = match info.compression {
            SessionCompression::None => None,
            SessionCompression::Zstd => Some(Compression::Zstd),
        };
        let options = WriteOptions::new()
            .compression(compression)
            .compression_threads(0)
            .chunk_size(Some(CHUNK_MAX_BYTES))
            .library(format!("wormtouch {}", env!("CARGO_PKG_VERSION")));
        let writer = options
            .create(BufWriter::with_capacity(1 << 16, file))
            .map_err(|e| err(SessionErrorKind::Write(e)))?;
        let mut this = SessionWriter {
            path: path.to_path_buf(),
            writer: Some(writer),
            sync,
            traces: Vec::new(),
            sweep_channel: 0,
            sweep_sequence: 0,
            chunk_start_ns: None,
            blocks: 0,
            samples: 0,
            sweeps: 0,
            chunks: 0,
        };
        this.setup(info)?;
        this.flush()?;
        Ok(this)
    }

    fn err(&self, kind: SessionErrorKind) -> SessionError {
        SessionError::new(&self.path, kind)
    }

    fn mcap(&mut self) -> Result<&mut Writer<BufWriter<File>>, SessionError> {
        match self.writer.as_mut() {
            Some(w) => Ok(w),
            None => Err(SessionError::new(
                &self.path,
                SessionErrorKind::InvalidInput("session already finished".into()),
            )),
        }
    }

    fn setup(&mut self, info: &SessionInfo) -> Result<(), SessionError> {
        let descriptor = schema::descriptor_set_bytes();
        let path = self.path.clone();
        let wr = |e| SessionError::new(&path, SessionErrorKind::Write(e));
        let w = self.mcap()?;
        let block_schema = w
            .add_schema(schema::SAMPLE_BLOCK_SCHEMA, schema::PROTOBUF, &descriptor)
            .map_err(wr)?;
        let marker_schema = w
            .add_schema(schema::SWEEP_MARKER_SCHEMA, schema::PROTOBUF, &descriptor)
            .map_err(wr)?;
        let sweep_channel = w
            .add_channel(
                marker_schema,
                SWEEP_TOPIC,
                schema::PROTOBUF,
                &BTreeMap::new(),
            )
            .map_err(wr)?;
        let mut topics: Vec<String> = Vec::new();
        let mut channels = Vec::new();
        for spec in &info.traces {
            let base = kind_topic(spec.kind);
            let mut topic = if topics.iter().any(|t| t == base) {
                format!("{base}/{}", sanitize(&spec.label))
            } else {
                base.to_string()
            };
            let stem = topic.clone();
            let mut n = 2;
            while topics.contains(&topic) {
                topic = format!("{stem}_{n}");
                n += 1;
            }
            let mut meta = BTreeMap::new();
            meta.insert("kind".to_string(), kind_name(spec.kind).to_string());
            meta.insert("label".to_string(), spec.label.clone());
            meta.insert("unit".to_string(), spec.unit.clone());
            let id = w
                .add_channel(block_schema, &topic, schema::PROTOBUF, &meta)
                .map_err(wr)?;
            topics.push(topic);
            channels.push(TraceChannel {
                spec: spec.clone(),
                id,
                sequence: 0,
            });
        }
        let mut session = info.metadata.clone();
        session.insert("layout_version".into(), LAYOUT_VERSION.into());
        self.write_metadata_record(SESSION_RECORD, session)?;
        self.write_metadata_record(RIG_RECORD, info.rig.clone())?;
        for cell in &info.cells {
            self.add_cell(cell)?;
        }
        for series in &info.series {
            self.add_series(series)?;
        }
        for attachment in &info.attachments {
            self.attach(attachment)?;
        }
        self.traces = channels;
        self.sweep_channel = sweep_channel;
        Ok(())
    }

    fn write_metadata_record(
        &mut self,
        name: &str,
        metadata: BTreeMap<String, String>,
    ) -> Result<(), SessionError> {
        let record = Metadata {
            name: name.to_string(),
            metadata,
        };
        self.chunk_start_ns = None;
        self.mcap()?
            .write_metadata(&record)
            .map_err(|e| SessionError::new(&self.path, SessionErrorKind::Write(e)))
    }

    /// Adds a cell record (may be called at any time while recording).
    pub fn add_cell(&mut self, cell: &CellInfo) -> Result<(), SessionError> {
        self.write_metadata_record(CELL_RECORD, cell.to_map())
    }

    /// Adds a series record (may be called at any time while recording).
    pub fn add_series(&mut self, series: &SeriesInfo) -> Result<(), SessionError> {
        self.write_metadata_record(SERIES_RECORD, series.to_map())
    }

    /// Records a stretch of samples lost while recording (a `wormtouch.gap` record; may
    /// be called at any time).
    pub fn mark_gap(&mut self, gap: &GapMark) -> Result<(), SessionError> {
        self.write_metadata_record(GAP_RECORD, gap.to_map())
    }

    /// Stores a file (protocol, scene) with the session.
    pub fn attach(&mut self, attachment: &SessionAttachment) -> Result<(), SessionError> {
        let record = mcap::Attachment {
            log_time: attachment.log_time_ns,
            create_time: attachment.log_time_ns,
            name: attachment.name.clone(),
            media_type: attachment.media_type.clone(),
            data: Cow::Borrowed(&attachment.data),
        };
        self.chunk_start_ns = None;
        self.mcap()?
            .attach(&record)
            .map_err(|e| SessionError::new(&self.path, SessionErrorKind::Write(e)))
    }

    /// Closes the current chunk when `log_time_ns` is a chunk span past its start (or
    /// before it), so no chunk covers more than [`CHUNK_SPAN_NS`] of device time.
    fn rotate_chunk(&mut self, log_time_ns: u64) -> Result<(), SessionError> {
        if let Some(start) = self.chunk_start_ns
            && (log_time_ns < start || log_time_ns - start >= CHUNK_SPAN_NS)
        {
            self.mcap()?
                .flush()
                .map_err(|e| SessionError::new(&self.path, SessionErrorKind::Write(e)))?;
            self.chunks += 1;
            self.chunk_start_ns = None;
        }
        if self.chunk_start_ns.is_none() {
            self.chunk_start_ns = Some(log_time_ns);
        }
        Ok(())
    }

    /// Writes one block of consecutive samples of the first trace of `kind`: first sample
    /// at device time `t0_ns`, one every `dt_ns`, values in the trace's SI unit.
    pub fn write_block(
        &mut self,
        kind: TraceKind,
        t0_ns: u64,
        dt_ns: u64,
        samples: &[f64],
    ) -> Result<(), SessionError> {
        let index = self
            .traces
            .iter()
            .position(|t| t.spec.kind == kind)
            .ok_or_else(|| {
                self.err(SessionErrorKind::InvalidInput(format!(
                    "no {} trace in this session (declare it in SessionInfo::traces)",
                    kind_name(kind)
                )))
            })?;
        self.write_trace_block(index, t0_ns, dt_ns, 0.0, samples)
    }

    /// Writes one block to trace `index` of `SessionInfo::traces`; `interval_s` is the exact
    /// interval when it is not a whole number of ns (0: `dt_ns` is exact).
    pub fn write_trace_block(
        &mut self,
        index: usize,
        t0_ns: u64,
        dt_ns: u64,
        interval_s: f64,
        samples: &[f64],
    ) -> Result<(), SessionError> {
        let Some(trace) = self.traces.get(index) else {
            return Err(self.err(SessionErrorKind::InvalidInput(format!(
                "trace index {index} out of range ({} traces)",
                self.traces.len()
            ))));
        };
        let label = trace.spec.label.clone();
        let bad = |what: String| {
            SessionErrorKind::InvalidInput(format!("trace {label}, block at {t0_ns} ns: {what}"))
        };
        if dt_ns == 0 {
            return Err(self.err(bad("sample interval of 0 ns".into())));
        }
        if samples.is_empty() {
            return Err(self.err(bad("no samples".into())));
        }
        if let Some(i) = samples.iter().position(|v| !v.is_finite()) {
            return Err(self.err(bad(format!("sample {i} is {}", samples[i]))));
        }
        if !(interval_s == 0.0 || (interval_s.is_finite() && interval_s > 0.0)) {
            return Err(self.err(bad(format!("sample interval {interval_s} s"))));
        }
        let span = (samples.len() as u64).checked_mul(dt_ns);
        if span.and_then(|s| s.checked_add(t0_ns)).is_none() {
            return Err(self.err(bad("block runs past the end of the u64 ns clock".into())));
        }
        let block = SampleBlock {
            t0_ns,
            dt_ns,
            samples: samples.to_vec(),
            sample_interval_s: interval_s,
        };
        self.rotate_chunk(t0_ns)?;
        let trace = &mut self.traces[index];
        let header = MessageHeader {
            channel_id: trace.id,
            sequence: trace.sequence,
            log_time: t0_ns,
            publish_time: t0_ns,
        };
        trace.sequence = trace.sequence.wrapping_add(1);
        let data = block.encode_to_vec();
        self.mcap()?
            .write_to_known_channel(&header, &data)
            .map_err(|e| SessionError::new(&self.path, SessionErrorKind::Write(e)))?;
        self.blocks += 1;
        self.samples += samples.len() as u64;
        Ok(())
    }

    /// Marks the start of a sweep (its log time is `mark.start_ns`).
    pub fn mark_sweep(&mut self, mark: &SweepMark) -> Result<(), SessionError> {
        if mark.end_ns != 0 && mark.end_ns <= mark.start_ns {
            return Err(self.err(SessionErrorKind::InvalidInput(format!(
                "sweep {}/{}/{} ends at {} ns, not after its start {} ns",
                mark.group, mark.series, mark.sweep, mark.end_ns, mark.start_ns
            ))));
        }
        let marker = SweepMarker {
            group: mark.group,
            series: mark.series,
            sweep: mark.sweep,
            label: mark.label.clone(),
            start_ns: mark.start_ns,
            end_ns: mark.end_ns,
        };
        self.rotate_chunk(mark.start_ns)?;
        let header = MessageHeader {
            channel_id: self.sweep_channel,
            sequence: self.sweep_sequence,
            log_time: mark.start_ns,
            publish_time: mark.start_ns,
        };
        self.sweep_sequence = self.sweep_sequence.wrapping_add(1);
        let data = marker.encode_to_vec();
        self.mcap()?
            .write_to_known_channel(&header, &data)
            .map_err(|e| SessionError::new(&self.path, SessionErrorKind::Write(e)))?;
        self.sweeps += 1;
        Ok(())
    }

    /// Closes the current chunk, hands everything to the OS and fsyncs: a crash after this
    /// loses nothing written before it.
    pub fn flush(&mut self) -> Result<(), SessionError> {
        self.mcap()?
            .flush()
            .map_err(|e| SessionError::new(&self.path, SessionErrorKind::Write(e)))?;
        if self.chunk_start_ns.take().is_some() {
            self.chunks += 1;
        }
        self.sync.sync_data().map_err(|source| {
            SessionError::new(
                &self.path,
                SessionErrorKind::Io {
                    what: "cannot fsync",
                    source,
                },
            )
        })
    }

    /// Writes the summary, index and footer, fsyncs and closes the file.
    pub fn finish(mut self) -> Result<WriteSummary, SessionError> {
        self.close()
    }

    /// [`Self::finish`] through a mutable reference (for owners that cannot give the
    /// writer up, such as a recorder trait object); later writes are refused.
    pub fn close(&mut self) -> Result<WriteSummary, SessionError> {
        let path = self.path.clone();
        let mut writer = self.writer.take().ok_or_else(|| {
            SessionError::new(
                &path,
                SessionErrorKind::InvalidInput("session already finished".into()),
            )
        })?;
        if self.chunk_start_ns.take().is_some() {
            self.chunks += 1;
        }
        writer
            .finish()
            .map_err(|e| SessionError::new(&path, SessionErrorKind::Write(e)))?;
        drop(writer);
        let io = |what| {
            let path = path.clone();
            move |source| SessionError::new(&path, SessionErrorKind::Io { what, source })
        };
        self.sync.sync_all().map_err(io("cannot fsync"))?;
        let bytes = self.sync.metadata().map_err(io("cannot stat"))?.len();
        Ok(WriteSummary {
            path: self.path.clone(),
            blocks: self.blocks,
            samples: self.samples,
            sweeps: self.sweeps,
            chunks: self.chunks,
            bytes,
        })
    }
}

/// Makes a label safe as a topic segment: letters, digits, `_`, `-`, `.` kept, others `_`.
fn sanitize(label: &str) -> String {
    let s: String = label
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "_-.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() { "trace".into() } else { s }
}

/// Seconds → ns on the device clock, refusing negative, non-finite or overflowing times.
fn to_ns(seconds: f64, what: &dyn Fn() -> String) -> Result<u64, SessionErrorKind> {
    let ns = (seconds * 1e9).round();
    if !(0.0..1.8e19).contains(&ns) {
        return Err(SessionErrorKind::InvalidInput(format!(
            "{}: time {seconds} s is not on the device clock (0 to 1.8e10 s)",
            what()
        )));
    }
    Ok(ns as u64)
}

/// Writes a whole [`Recording`] as a session. Sweeps must not overlap in time (one device
/// clock); their start times and trace offsets are kept to the ns, samples and intervals
/// exactly. `rig.*` keys of `Recording::metadata` go to the rig record, the rest to the
/// session record; each group's cell record takes the `cell.*` keys of its first series.
pub fn write_recording(
    path: &Path,
    recording: &Recording,
    attachments: &[SessionAttachment],
    compression: SessionCompression,
) -> Result<WriteSummary, SessionError> {
    let fail = |kind| SessionError::new(path, kind);
    let mut info = SessionInfo {
        compression,
        attachments: attachments.to_vec(),
        ..Default::default()
    };
    for (k, v) in &recording.metadata {
        match k.strip_prefix(RIG_KEY_PREFIX) {
            Some(rig_key) => info.rig.insert(rig_key.to_string(), v.clone()),
            None => info.metadata.insert(k.clone(), v.clone()),
        };
    }
    // Channels: one per distinct (kind, label, unit), in order of first appearance.
    for group in &recording.groups {
        for series in &group.series {
            for sweep in &series.sweeps {
                for trace in &sweep.traces {
                    let spec = TraceSpec {
                        kind: trace.kind,
                        label: trace.label.clone(),
                        unit: trace.unit.clone(),
                    };
                    if !info.traces.contains(&spec) {
                        info.traces.push(spec);
                    }
                }
            }
        }
    }
    let index_u32 = |i: usize, what: &str| {
        u32::try_from(i)
            .map_err(|_| fail(SessionErrorKind::InvalidInput(format!("too many {what}"))))
    };
    let mut cell_maps = Vec::new();
    for (g, group) in recording.groups.iter().enumerate() {
        let g32 = index_u32(g, "groups")?;
        let first = group.series.first();
        let cell_meta: BTreeMap<String, String> = first
            .map(|s| {
                s.metadata
                    .iter()
                    .filter_map(|(k, v)| {
                        k.strip_prefix(CELL_KEY_PREFIX)
                            .map(|k| (k.to_string(), v.clone()))
                    })
                    .collect()
            })
            .unwrap_or_default();
        let mut cell_map = cell_meta;
        cell_map.insert("group".into(), g32.to_string());
        cell_map.insert("label".into(), group.label.clone());
        // The cell record takes an amplifier value only when every series of the group
        // agrees on it, so the reader's fallback (series value, else cell value) never
        // invents a value a series did not have.
        let common = |f: &dyn Fn(&crate::sources::AmplifierState) -> Option<f64>| {
            let first = group.series.first().and_then(|s| f(&s.amplifier))?;
            group
                .series
                .iter()
                .all(|s| f(&s.amplifier).map(f64::to_bits) == Some(first.to_bits()))
                .then_some(first)
        };
        for (key, value) in [
            (
                "series_resistance_mohm",
                common(&|a| a.series_resistance_mohm),
            ),
            ("capacitance_pf", common(&|a| a.c_slow_pf)),
            ("holding_mv", common(&|a| a.holding_mv)),
        ] {
            if let Some(v) = value {
                cell_map.insert(key.into(), v.to_string());
            }
        }
        // Validate, but store the keys as given, so they read back unchanged.
        CellInfo::from_map(&cell_map).map_err(fail)?;
        cell_maps.push(cell_map);
        for (s, series) in group.series.iter().enumerate() {
            info.series.push(SeriesInfo {
                group: g32,
                series: index_u32(s, "series")?,
                label: series.label.clone(),
                protocol: series.metadata.get("protocol").cloned(),
                amplifier: series.amplifier.clone(),
                metadata: series
                    .metadata
                    .iter()
                    .filter(|(k, _)| !k.starts_with(CELL_KEY_PREFIX) && k.as_str() != "protocol")
                    .map(|(k, v)| (k.clone(), v.clone()))
                    .collect(),
            });
        }
    }
    let mut writer = SessionWriter::create(path, &info)?;
    for map in cell_maps {
        writer.write_metadata_record(CELL_RECORD, map)?;
    }
    let mut previous_end: Option<(u64, String)> = None;
    for (g, group) in recording.groups.iter().enumerate() {
        for (s, series) in group.series.iter().enumerate() {
            for (w, sweep) in series.sweeps.iter().enumerate() {
                let name = || format!("group {}, series {}, sweep {}", g + 1, s + 1, w + 1);
                let start_ns = to_ns(sweep.start_s, &name).map_err(fail)?;
                if let Some((end, ref other)) = previous_end
                    && start_ns < end
                {
                    return Err(fail(SessionErrorKind::InvalidInput(format!(
                        "{} starts at {start_ns} ns, before {other} ends at {end} ns \
                         (a session keeps all sweeps on one device clock)",
                        name()
                    ))));
                }
                let mut end_ns = start_ns + 1;
                let mut blocks = Vec::new();
                for trace in &sweep.traces {
                    let index = info
                        .traces
                        .iter()
                        .position(|t| {
                            t.kind == trace.kind && t.label == trace.label && t.unit == trace.unit
                        })
                        .unwrap_or(0);
                    let dt = trace.sample_interval_s;
                    if !(dt.is_finite() && dt > 0.0) {
                        return Err(fail(SessionErrorKind::InvalidInput(format!(
                            "{}, trace {}: sample interval {dt} s",
                            name(),
                            trace.label
                        ))));
                    }
                    let dt_ns = ((dt * 1e9).round() as u64).max(1);
                    let exact = if (dt_ns as f64 / 1e9) == dt { 0.0 } else { dt };
                    let t0_ns = start_ns
                        .checked_add(to_ns(trace.t0_s, &name).map_err(fail)?)
                        .ok_or_else(|| {
                            fail(SessionErrorKind::InvalidInput(format!(
                                "{}: time overflow",
                                name()
                            )))
                        })?;
                    let mut t = t0_ns;
                    for (c, part) in trace.samples.chunks(RECORDING_BLOCK_SAMPLES).enumerate() {
                        let t_block = if exact == 0.0 {
                            t
                        } else {
                            t0_ns + ((c * RECORDING_BLOCK_SAMPLES) as f64 * dt * 1e9).round() as u64
                        };
                        blocks.push((index, t_block, dt_ns, exact, part));
                        t = t.saturating_add(part.len() as u64 * dt_ns);
                    }
                    let trace_end =
                        t0_ns.saturating_add((trace.samples.len() as f64 * dt * 1e9).ceil() as u64);
                    end_ns = end_ns.max(trace_end);
                }
                writer.mark_sweep(&SweepMark {
                    group: g as u32,
                    series: s as u32,
                    sweep: index_u32(w, "sweeps")?,
                    label: sweep.label.clone(),
                    start_ns,
                    end_ns,
                })?;
                // The sweep's lost samples stay marked (their filled values are written
                // as samples; the record says they were not received).
                for gap in &sweep.gaps {
                    let dt_ns = ((gap.sample_interval_s * 1e9).round() as u64).max(1);
                    writer.mark_gap(&GapMark {
                        start_ns: start_ns.saturating_add(to_ns(gap.start_s, &name).map_err(fail)?),
                        dt_ns,
                        samples: gap.samples as u64,
                    })?;
                }
                // Interleave traces by time so chunks hold all traces of the same span.
                blocks.sort_by_key(|b| (b.1, b.0));
                for (index, t_block, dt_ns, exact, part) in blocks {
                    writer.write_trace_block(index, t_block, dt_ns, exact, part)?;
                }
                previous_end = Some((end_ns, name()));
            }
        }
    }
    writer.finish()
}
