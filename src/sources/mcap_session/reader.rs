//! Session file → [`Recording`], streaming in file order.
//!
//! Over 800 lines: the record walk (`Collector`) and the sweep extraction (`extract`) are
//! one file while the session reader is being extended; `extract` is the seam to split along.
//!
//! The file is read once, record by record ([`RecordReader`]); each sample block is decoded
//! as it arrives, so memory holds the decoded samples plus one chunk. The layout is decided
//! from the metadata and markers alone ([`plan`]) and each sweep cut from the blocks by
//! [`build_sweep`]; the sweep-at-a-time reader (`super::lazy`) uses the same two. A file cut off
//! mid-write (or damaged after its first samples) yields everything before the break and a
//! warning in [`Recording::warnings`] that says how much was recovered.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

use mcap::records::Record;
use prost::Message as _;

use super::error::{SessionError, SessionErrorKind};
use super::layout::*;
use super::records::{DEFAULT_RECORD_LIMIT, RecordError, RecordFault, RecordReader};
use super::schema::{self, SampleBlock, SweepMarker};
use crate::sources::{
    AmplifierState, Group, Recording, SampleGap, Series, SourceFormat, Sweep, Trace, TraceKind,
};

/// One decoded block, placed on the device clock.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedBlock {
    /// Device time of the first sample, ns.
    pub t0_ns: u64,
    /// Exact sample interval, s.
    pub interval_s: f64,
    /// The samples in the channel's unit.
    pub samples: Vec<f64>,
    /// The message's sequence number.
    pub sequence: u32,
}

impl TimedBlock {
    fn interval_ns(&self) -> f64 {
        self.interval_s * 1e9
    }
    /// Device time just past the last sample, ns (as f64).
    pub fn end_ns(&self) -> f64 {
        self.t0_ns as f64 + self.samples.len() as f64 * self.interval_ns()
    }
}

/// What a channel of the file is, for wormtouch.
#[derive(Debug, Clone)]
pub(crate) enum ChannelRole {
    /// Sample blocks of one trace.
    Trace(TraceSpec),
    /// Sweep markers.
    Markers,
    /// Something else (kept out of the Recording, named in a warning).
    Ignored(String),
}

/// Decides a channel's role from its schema and metadata; an error when it claims the
/// wormtouch schema but its descriptor disagrees.
pub(crate) fn channel_role(
    channel: &mcap::records::Channel,
    schema: Option<(&str, &str, &[u8])>,
) -> Result<ChannelRole, SessionErrorKind> {
    let Some((name, encoding, data)) = schema else {
        return Ok(ChannelRole::Ignored(format!(
            "{} (no schema, {})",
            channel.topic, channel.message_encoding
        )));
    };
    let ours = name == schema::SAMPLE_BLOCK_SCHEMA || name == schema::SWEEP_MARKER_SCHEMA;
    if !ours {
        return Ok(ChannelRole::Ignored(format!(
            "{} ({name}, {})",
            channel.topic, channel.message_encoding
        )));
    }
    let bad = |what: String| SessionErrorKind::BadSchema {
        topic: channel.topic.clone(),
        what,
    };
    if encoding != schema::PROTOBUF || channel.message_encoding != schema::PROTOBUF {
        return Err(bad(format!(
            "schema encoding {encoding:?} / message encoding {:?}, expected \"protobuf\"",
            channel.message_encoding
        )));
    }
    schema::check_descriptor(data, name).map_err(bad)?;
    if name == schema::SWEEP_MARKER_SCHEMA {
        return Ok(ChannelRole::Markers);
    }
    let meta = &channel.metadata;
    let kind = match meta.get("kind") {
        Some(k) => parse_kind(k).ok_or_else(|| {
            bad(format!(
                "channel metadata kind = {k:?}, expected command, photodiode, current, voltage, force or other"
            ))
        })?,
        None => {
            let base = channel.topic.trim_start_matches('/');
            let base = base.split('/').next().unwrap_or(base);
            // No kind given: the topic names it, else a channel in newtons is a force.
            parse_kind(base).unwrap_or(if meta.get("unit").map(String::as_str) == Some("N") {
                TraceKind::Force
            } else {
                TraceKind::Other
            })
        }
    };
    let label = meta.get("label").cloned().unwrap_or_else(|| {
        channel
            .topic
            .rsplit('/')
            .next()
            .unwrap_or(&channel.topic)
            .to_string()
    });
    let unit = meta
        .get("unit")
        .cloned()
        .unwrap_or_else(|| default_unit(kind).to_string());
    Ok(ChannelRole::Trace(TraceSpec { kind, label, unit }))
}

/// Decodes one sample-block payload and checks it can be placed on the clock.
pub(crate) fn decode_block(
    topic: &str,
    header: &mcap::records::MessageHeader,
    data: &[u8],
) -> Result<TimedBlock, SessionErrorKind> {
    let block = SampleBlock::decode(data).map_err(|source| SessionErrorKind::Decode {
        topic: topic.to_string(),
        sequence: header.sequence,
        log_time_ns: header.log_time,
        schema: schema::SAMPLE_BLOCK_SCHEMA,
        source,
    })?;
    let bad = |what: String| SessionErrorKind::BadBlock {
        topic: topic.to_string(),
        sequence: header.sequence,
        what,
    };
    let interval_s = block.interval_s();
    if !(interval_s > 0.0 && interval_s.is_finite()) {
        return Err(bad(
            "sample interval is 0 (dt_ns and sample_interval_s both unset)".into(),
        ));
    }
    if let Some(i) = block.samples.iter().position(|v| !v.is_finite()) {
        return Err(bad(format!("sample {i} is {}", block.samples[i])));
    }
    let end = block.t0_ns as f64 + block.samples.len() as f64 * interval_s * 1e9;
    if end >= u64::MAX as f64 {
        return Err(bad("block runs past the end of the u64 ns clock".into()));
    }
    Ok(TimedBlock {
        t0_ns: block.t0_ns,
        interval_s,
        samples: block.samples,
        sequence: header.sequence,
    })
}

/// Decodes one sweep-marker payload.
pub(crate) fn decode_marker(
    topic: &str,
    header: &mcap::records::MessageHeader,
    data: &[u8],
) -> Result<SweepMark, SessionErrorKind> {
    let m = SweepMarker::decode(data).map_err(|source| SessionErrorKind::Decode {
        topic: topic.to_string(),
        sequence: header.sequence,
        log_time_ns: header.log_time,
        schema: schema::SWEEP_MARKER_SCHEMA,
        source,
    })?;
    Ok(SweepMark {
        group: m.group,
        series: m.series,
        sweep: m.sweep,
        label: m.label,
        start_ns: m.start_ns,
        end_ns: m.end_ns,
    })
}

/// Everything gathered from a session's records, before it is laid out as a Recording.
#[derive(Default)]
pub(crate) struct Collected {
    pub(crate) traces: Vec<(u16, String, TraceSpec, Vec<TimedBlock>)>,
    pub(crate) markers: Vec<SweepMark>,
    pub(crate) session: BTreeMap<String, String>,
    pub(crate) rig: BTreeMap<String, String>,
    pub(crate) cells: Vec<BTreeMap<String, String>>,
    pub(crate) series: Vec<BTreeMap<String, String>>,
    pub(crate) gaps: Vec<BTreeMap<String, String>>,
    pub(crate) attachments: Vec<String>,
    /// Rebuilt-output attachments (`rebuilt/<g>-<s>.toml`): name and bytes.
    pub(crate) rebuilt: Vec<(String, Vec<u8>)>,
    pub(crate) warnings: Vec<String>,
    /// Some sample block's log time is not its first sample's time (the chunk index,
    /// which is by log time, cannot then find a sweep's blocks).
    pub(crate) log_time_differs: bool,
    /// The records stopped at a cut or damaged record (what came before was recovered).
    pub(crate) damaged: bool,
}

struct Collector {
    schemas: HashMap<u16, (String, String, Vec<u8>)>,
    roles: HashMap<u16, (String, ChannelRole, Option<usize>)>,
    out: Collected,
    ignored: BTreeSet<String>,
    unknown_channel_messages: u64,
    blocks: u64,
    samples: u64,
    min_t_ns: Option<u64>,
    max_t_ns: f64,
    /// Keep the blocks' samples (the whole-file read) or only their times (the structure
    /// pass of the sweep-at-a-time read).
    keep_samples: bool,
}

impl Collector {
    fn new(keep_samples: bool) -> Self {
        Collector {
            keep_samples,
            schemas: HashMap::new(),
            roles: HashMap::new(),
            out: Collected::default(),
            ignored: BTreeSet::new(),
            unknown_channel_messages: 0,
            blocks: 0,
            samples: 0,
            min_t_ns: None,
            max_t_ns: 0.0,
        }
    }

    fn record(&mut self, record: Record<'static>) -> Result<(), SessionErrorKind> {
        match record {
            Record::Schema { header, data } => {
                self.schemas.entry(header.id).or_insert((
                    header.name,
                    header.encoding,
                    data.into_owned(),
                ));
            }
            Record::Channel(channel) => {
                if self.roles.contains_key(&channel.id) {
                    return Ok(());
                }
                let schema = self
                    .schemas
                    .get(&channel.schema_id)
                    .map(|(n, e, d)| (n.as_str(), e.as_str(), d.as_slice()));
                let role = channel_role(&channel, schema)?;
                let slot = match &role {
                    ChannelRole::Trace(spec) => {
                        self.out.traces.push((
                            channel.id,
                            channel.topic.clone(),
                            spec.clone(),
                            Vec::new(),
                        ));
                        Some(self.out.traces.len() - 1)
                    }
                    ChannelRole::Ignored(what) => {
                        self.ignored.insert(what.clone());
                        None
                    }
                    ChannelRole::Markers => None,
                };
                self.roles.insert(channel.id, (channel.topic, role, slot));
            }
            Record::Message { header, data } => {
                let Some((topic, role, slot)) = self.roles.get(&header.channel_id) else {
                    self.unknown_channel_messages += 1;
                    return Ok(());
                };
                match role {
                    ChannelRole::Trace(_) => {
                        let mut block = decode_block(topic, &header, &data)?;
                        self.blocks += 1;
                        self.samples += block.samples.len() as u64;
                        self.min_t_ns =
                            Some(self.min_t_ns.map_or(block.t0_ns, |t| t.min(block.t0_ns)));
                        self.max_t_ns = self.max_t_ns.max(block.end_ns());
                        if !self.keep_samples {
                            self.out.log_time_differs |= header.log_time != block.t0_ns;
                            block.samples = Vec::new();
                        }
                        if let Some(i) = slot {
                            self.out.traces[*i].3.push(block);
                        }
                    }
                    ChannelRole::Markers => {
                        let mark = decode_marker(topic, &header, &data)?;
                        self.out.markers.push(mark);
                    }
                    ChannelRole::Ignored(_) => {}
                }
            }
            Record::Metadata(m) => match m.name.as_str() {
                SESSION_RECORD => self.out.session.extend(m.metadata),
                RIG_RECORD => self.out.rig.extend(m.metadata),
                CELL_RECORD => self.out.cells.push(m.metadata),
                SERIES_RECORD => self.out.series.push(m.metadata),
                GAP_RECORD => self.out.gaps.push(m.metadata),
                _ => {}
            },
            Record::Attachment { header, data, .. } => {
                if header.name.starts_with(super::rebuilt::REBUILT_PREFIX) {
                    self.out
                        .rebuilt
                        .push((header.name.clone(), data.into_owned()));
                }
                self.out.attachments.push(header.name);
            }
            _ => {}
        }
        Ok(())
    }
}

fn hex_prefix(bytes: &[u8]) -> String {
    if bytes.is_empty() {
        return "nothing (empty file)".into();
    }
    bytes
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The longest record (or decompressed chunk) a file of `file_len` bytes may hold: 64×
/// its size (zstd on quiet traces), at least 1 MiB, at most [`DEFAULT_RECORD_LIMIT`].
pub(crate) fn record_limit(file_len: Option<u64>) -> usize {
    file_len
        .map(|n| (n.saturating_mul(64)).clamp(1 << 20, DEFAULT_RECORD_LIMIT as u64) as usize)
        .unwrap_or(DEFAULT_RECORD_LIMIT)
}

/// The session error for a broken record stream.
fn record_error(err: RecordError) -> SessionErrorKind {
    match err.source {
        RecordFault::Mcap(source) => SessionErrorKind::Record {
            offset: err.bytes_read,
            source,
        },
        RecordFault::Chunk(chunk) => SessionErrorKind::Chunk(chunk),
    }
}

/// Reads everything from `source` (the records of one session file).
pub(crate) fn collect<R: Read>(
    source: R,
    file_len: Option<u64>,
) -> Result<Collected, SessionErrorKind> {
    collect_with(source, file_len, true)
}

/// Reads `source`, keeping the sample blocks' samples or (`keep_samples` false: the
/// structure pass) only their times, so memory holds one chunk.
pub(crate) fn collect_with<R: Read>(
    mut source: R,
    file_len: Option<u64>,
    keep_samples: bool,
) -> Result<Collected, SessionErrorKind> {
    let mut head = Vec::with_capacity(8);
    (&mut source)
        .take(8)
        .read_to_end(&mut head)
        .map_err(|source| SessionErrorKind::Io {
            what: "cannot read",
            source,
        })?;
    if head.as_slice() != mcap::MAGIC {
        return Err(SessionErrorKind::NotMcap {
            found: hex_prefix(&head),
        });
    }
    let limit = record_limit(file_len);
    let mut reader = RecordReader::new(std::io::Cursor::new(head).chain(source), limit);
    let mut c = Collector::new(keep_samples);
    let mut header_seen = false;
    for item in reader.by_ref() {
        match item {
            Ok(record) => {
                if matches!(record, Record::Header(_)) {
                    header_seen = true;
                }
                c.record(record)?;
            }
            Err(err) => {
                let have_data = c.blocks > 0 || !c.out.markers.is_empty();
                if !(header_seen && (err.truncated || have_data)) || c.out.traces.is_empty() {
                    return Err(record_error(err));
                }
                let of = file_len.map(|n| format!(" of {n}")).unwrap_or_default();
                let what = if err.truncated {
                    "the file is cut off mid-record (a recording stopped mid-write?)"
                } else {
                    "the file is damaged"
                };
                let span = match c.min_t_ns {
                    Some(t0) => format!(
                        ", device time {:.6} s to {:.6} s",
                        t0 as f64 / 1e9,
                        c.max_t_ns / 1e9
                    ),
                    None => String::new(),
                };
                c.out.damaged = true;
                c.out.warnings.push(format!(
                    "{what} after {}{of} bytes ({}); recovered what came before: {} sample blocks \
                     ({} samples{span}) and {} sweep markers; the summary and index are missing",
                    err.bytes_read,
                    err.source,
                    c.blocks,
                    c.samples,
                    c.out.markers.len()
                ));
                break;
            }
        }
    }
    if c.out.traces.is_empty() {
        let channels: Vec<String> = c.ignored.iter().cloned().collect();
        return Err(SessionErrorKind::NoSampleTopics {
            channels: if channels.is_empty() {
                "none".into()
            } else {
                channels.join(", ")
            },
        });
    }
    if !c.ignored.is_empty() {
        let list: Vec<String> = c.ignored.iter().cloned().collect();
        c.out.warnings.push(format!(
            "topics not in the wormtouch layout, skipped: {}",
            list.join(", ")
        ));
    }
    if c.unknown_channel_messages > 0 {
        c.out.warnings.push(format!(
            "{} messages on channels never declared, skipped",
            c.unknown_channel_messages
        ));
    }
    Ok(c.out)
}

/// Reads a session file into a [`Recording`].
pub fn read_session(path: &Path) -> Result<Recording, SessionError> {
    let err = |kind| SessionError::new(path, kind);
    let file = File::open(path).map_err(super::index::io_err(path, "cannot open"))?;
    let len = file.metadata().ok().map(|m| m.len());
    let collected = collect(BufReader::with_capacity(1 << 16, file), len).map_err(err)?;
    assemble(path, collected).map_err(err)
}

/// Reads a session from bytes already in memory (tests, fuzzing).
pub fn read_session_bytes(path: &Path, bytes: &[u8]) -> Result<Recording, SessionError> {
    let err = |kind| SessionError::new(path, kind);
    let collected = collect(bytes, Some(bytes.len() as u64)).map_err(err)?;
    assemble(path, collected).map_err(err)
}

/// Most samples one gap is filled with: a longer stretch without samples (a stalled
/// board, a bad timestamp) ends the trace instead, so a file cannot make the reader
/// allocate without bound.
pub const MAX_FILL_SAMPLES: usize = 1_000_000;

/// One trace of one sweep, as [`extract`] joined it.
#[derive(Debug, Default)]
struct Extracted {
    /// `(first sample time ns, interval s, samples)`, gaps filled.
    piece: Option<(f64, f64, Vec<f64>)>,
    /// Filled stretches: device time of the first filled sample (ns) and their count.
    gaps: Vec<(f64, usize)>,
    /// Why the trace stopped before the end of the sweep's samples, if it did.
    stopped: Option<String>,
    /// Samples of the file used (filled ones not counted).
    used: u64,
    /// Gaps found in the samples that no gap record names.
    unrecorded: Vec<String>,
}

/// Whether a gap record names a gap starting at `start_ns` (within half a sample).
fn recorded(records: &[GapMark], start_ns: f64, dt_ns: f64) -> bool {
    records
        .iter()
        .any(|r| (r.start_ns as f64 - start_ns).abs() <= 0.5 * dt_ns)
}

/// Samples of one trace inside `[start_ns, end_ns)`, joined across blocks. A stretch
/// without samples between two blocks (lost packets) is filled with the last value before
/// it and reported in `gaps`; so is a stretch at either end of the trace that a gap
/// record (`records`, ascending by start) names, and a record over samples that are
/// present (a written Recording's filled gap) marks them. Overlapping blocks, a change of
/// rate or a stretch longer than [`MAX_FILL_SAMPLES`] stop the trace (and say so).
fn extract(blocks: &[TimedBlock], start_ns: u64, end_ns: u64, records: &[GapMark]) -> Extracted {
    let hi = blocks.partition_point(|b| b.t0_ns < end_ns);
    let lo = blocks[..hi]
        .partition_point(|b| b.t0_ns < start_ns)
        .saturating_sub(1);
    let mut x = Extracted::default();
    for b in &blocks[lo..hi] {
        let n = b.samples.len();
        let dt = b.interval_ns();
        let first = if b.t0_ns >= start_ns {
            0
        } else {
            (((start_ns - b.t0_ns) as f64 / dt) - 1e-6).ceil().max(0.0) as usize
        };
        let last = if (b.end_ns()) <= end_ns as f64 {
            n
        } else {
            ((((end_ns - b.t0_ns) as f64) / dt) - 1e-6)
                .ceil()
                .clamp(0.0, n as f64) as usize
        };
        if first >= last {
            continue;
        }
        let t_first = b.t0_ns as f64 + first as f64 * dt;
        match &mut x.piece {
            None => x.piece = Some((t_first, b.interval_s, b.samples[first..last].to_vec())),
            Some((t0, interval, samples)) => {
                let expected = *t0 + samples.len() as f64 * *interval * 1e9;
                let same_rate = ((b.interval_s - *interval) / *interval).abs() < 1e-9;
                let missing = ((t_first - expected) / dt).round();
                if same_rate && missing >= 1.0 && missing <= MAX_FILL_SAMPLES as f64 {
                    let missing = missing as usize;
                    let hold = samples.last().copied().unwrap_or(0.0);
                    samples.resize(samples.len() + missing, hold);
                    x.gaps.push((expected, missing));
                    if !recorded(records, expected, dt) {
                        x.unrecorded.push(format!(
                            "{missing} samples missing at device time {:.6} s (message {})",
                            expected / 1e9,
                            b.sequence
                        ));
                    }
                } else if !same_rate || (t_first - expected).abs() > 0.5 * dt {
                    x.stopped = Some(if same_rate {
                        format!(
                            "a gap of {:.0} ns at device time {:.6} s (message {})",
                            t_first - expected,
                            expected / 1e9,
                            b.sequence
                        )
                    } else {
                        format!(
                            "the sample interval changes from {} s to {} s (message {})",
                            interval, b.interval_s, b.sequence
                        )
                    });
                    return x;
                }
                samples.extend_from_slice(&b.samples[first..last]);
            }
        }
        x.used += (last - first) as u64;
    }
    if let Some((t0, interval, samples)) = &mut x.piece {
        let dt = *interval * 1e9;
        let lo_r = records.partition_point(|r| (r.end_ns() as f64) < start_ns as f64);
        let hi_r = records.partition_point(|r| r.start_ns < end_ns);
        for r in &records[lo_r..hi_r.max(lo_r)] {
            let (r_start, r_end) = (r.start_ns as f64, r.end_ns() as f64);
            let end = *t0 + samples.len() as f64 * dt;
            if (r_end - *t0).abs() <= 0.5 * dt && r_start < *t0 {
                // Lost before the first sample received: fill from the sweep's start.
                let from = r_start.max(start_ns as f64);
                let n = ((*t0 - from) / dt)
                    .round()
                    .clamp(0.0, MAX_FILL_SAMPLES as f64) as usize;
                if n > 0 {
                    let first = samples[0];
                    samples.splice(0..0, std::iter::repeat_n(first, n));
                    *t0 -= n as f64 * dt;
                    x.gaps.insert(0, (*t0, n));
                }
            } else if (r_start - end).abs() <= 0.5 * dt {
                // Lost after the last sample received, up to the end of the sweep.
                let room = ((end_ns as f64 - end) / dt).floor().max(0.0);
                let n = (r.samples as f64).min(room).min(MAX_FILL_SAMPLES as f64) as usize;
                if n > 0 {
                    let hold = samples.last().copied().unwrap_or(0.0);
                    samples.resize(samples.len() + n, hold);
                    x.gaps.push((end, n));
                }
            } else if r_start >= *t0 - 0.5 * dt
                && r_start < end
                && !x.gaps.iter().any(|g| (g.0 - r_start).abs() <= 0.5 * dt)
            {
                // Over samples that are present: a written Recording's filled gap.
                let n = (((end.min(r_end)) - r_start) / dt).round().max(0.0) as usize;
                if n > 0 {
                    x.gaps.push((r_start, n));
                }
            }
        }
        x.gaps.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    x
}

/// A series as laid out before any sample is read.
pub(crate) struct PlannedSeries {
    /// Its `(group, series)` in the file's numbering (from 0).
    pub(crate) key: (u32, u32),
    /// Its label.
    pub(crate) label: String,
    /// How warnings name it (`series` when the file gives no label).
    place: String,
    pub(crate) amplifier: AmplifierState,
    pub(crate) metadata: BTreeMap<String, String>,
    /// Its sweeps in order: indices into [`Plan::markers`].
    pub(crate) sweeps: Vec<usize>,
    /// Its rebuilt-output attachment: an index into [`Collected::rebuilt`].
    pub(crate) rebuilt: Option<usize>,
}

/// A cell as laid out before any sample is read.
pub(crate) struct PlannedGroup {
    pub(crate) label: String,
    pub(crate) series: Vec<PlannedSeries>,
}

/// The layout of a session from its metadata records and sweep markers: groups → series →
/// sweeps (each a marker and its window on the device clock), read before any sample, so
/// that the whole-file reader ([`assemble`]) and the sweep-at-a-time reader
/// (`super::lazy`) cut the same sweeps ([`build_sweep`]) from the same blocks.
pub(crate) struct Plan {
    pub(crate) groups: Vec<PlannedGroup>,
    /// Sweep markers, ascending by start.
    pub(crate) markers: Vec<SweepMark>,
    /// Each marker's window `[start, end)`, device ns.
    pub(crate) windows: Vec<(u64, u64)>,
    /// Gap records, ascending by start.
    pub(crate) gap_records: Vec<GapMark>,
    /// Warnings so far (the collector's, a missing marker).
    pub(crate) warnings: Vec<String>,
    /// The recording's metadata (session and `rig.*` keys).
    pub(crate) metadata: BTreeMap<String, String>,
}

/// Lays out the collected records (sorting each topic's blocks by first-sample time);
/// the samples are not touched.
pub(crate) fn plan(c: &mut Collected) -> Result<Plan, SessionErrorKind> {
    let mut warnings = std::mem::take(&mut c.warnings);
    for (_, _, _, blocks) in &mut c.traces {
        blocks.sort_by_key(|b| b.t0_ns);
    }
    let mut cells: BTreeMap<u32, BTreeMap<String, String>> = BTreeMap::new();
    for map in &c.cells {
        let cell = CellInfo::from_map(map)?;
        cells.insert(cell.group, map.clone());
    }
    let mut series_info: BTreeMap<(u32, u32), SeriesInfo> = BTreeMap::new();
    for map in &c.series {
        let s = SeriesInfo::from_map(map)?;
        series_info.insert((s.group, s.series), s);
    }
    let mut markers = std::mem::take(&mut c.markers);
    if markers.is_empty() {
        let start = c
            .traces
            .iter()
            .filter_map(|t| t.3.first().map(|b| b.t0_ns))
            .min()
            .unwrap_or(0);
        markers.push(SweepMark {
            group: 0,
            series: 0,
            sweep: 0,
            label: "sweep 1".into(),
            start_ns: start,
            end_ns: 0,
        });
        warnings.push("no sweep markers: the whole session is read as one sweep".into());
    }
    markers.sort_by_key(|m| m.start_ns);
    let mut gap_records = c
        .gaps
        .iter()
        .map(GapMark::from_map)
        .collect::<Result<Vec<_>, _>>()?;
    gap_records.sort_by_key(|g| g.start_ns);
    // Sweep windows on the device clock.
    let mut windows = Vec::with_capacity(markers.len());
    for (i, m) in markers.iter().enumerate() {
        let next = markers.get(i + 1).map(|n| n.start_ns).unwrap_or(u64::MAX);
        let end = if m.end_ns > m.start_ns {
            m.end_ns
        } else {
            next
        };
        windows.push((m.start_ns, end));
    }
    // Structure: every (group, series) named anywhere.
    let mut keys: BTreeSet<(u32, u32)> = series_info.keys().copied().collect();
    keys.extend(markers.iter().map(|m| (m.group, m.series)));
    let mut groups_idx: BTreeSet<u32> = cells.keys().copied().collect();
    groups_idx.extend(keys.iter().map(|k| k.0));
    let mut sweeps_of: BTreeMap<(u32, u32), Vec<usize>> = BTreeMap::new();
    for (i, m) in markers.iter().enumerate() {
        sweeps_of.entry((m.group, m.series)).or_default().push(i);
    }
    let mut groups = Vec::new();
    for g in groups_idx {
        let cell_map = cells.get(&g);
        let cell = cell_map.map(CellInfo::from_map).transpose()?;
        let label = cell
            .as_ref()
            .map(|c| c.label.clone())
            .unwrap_or_else(|| format!("group {}", g + 1));
        let mut series_list = Vec::new();
        for &(kg, ks) in keys.iter().filter(|k| k.0 == g) {
            let info = series_info.get(&(kg, ks));
            let mut metadata = info.map(|s| s.metadata.clone()).unwrap_or_default();
            if let Some(p) = info.and_then(|s| s.protocol.clone()) {
                metadata.insert("protocol".into(), p);
            }
            if let Some(map) = cell_map {
                for (k, v) in map {
                    if ![
                        "group",
                        "label",
                        "series_resistance_mohm",
                        "capacitance_pf",
                        "holding_mv",
                    ]
                    .contains(&k.as_str())
                    {
                        metadata.insert(format!("{CELL_KEY_PREFIX}{k}"), v.clone());
                    }
                }
            }
            let amp = info.map(|s| s.amplifier.clone()).unwrap_or_default();
            let amplifier = AmplifierState {
                series_resistance_mohm: amp
                    .series_resistance_mohm
                    .or(cell.as_ref().and_then(|c| c.series_resistance_mohm)),
                c_slow_pf: amp
                    .c_slow_pf
                    .or(cell.as_ref().and_then(|c| c.capacitance_pf)),
                holding_mv: amp.holding_mv.or(cell.as_ref().and_then(|c| c.holding_mv)),
            };
            let mut rebuilt = None;
            for (i, entry) in c.rebuilt.iter().enumerate() {
                if super::rebuilt::parse_name(&entry.0) == Some((kg, ks)) {
                    rebuilt = Some(i);
                }
            }
            let mut order = sweeps_of.get(&(kg, ks)).cloned().unwrap_or_default();
            order.sort_by_key(|&i| (markers[i].sweep, markers[i].start_ns));
            series_list.push(PlannedSeries {
                key: (kg, ks),
                label: info
                    .map(|s| s.label.clone())
                    .unwrap_or_else(|| format!("series {}", ks + 1)),
                place: info
                    .map(|s| s.label.clone())
                    .unwrap_or_else(|| "series".into()),
                amplifier,
                metadata,
                sweeps: order,
                rebuilt,
            });
        }
        groups.push(PlannedGroup {
            label,
            series: series_list,
        });
    }
    let mut metadata = std::mem::take(&mut c.session);
    metadata.remove("layout_version");
    for (k, v) in std::mem::take(&mut c.rig) {
        metadata.insert(format!("{RIG_KEY_PREFIX}{k}"), v);
    }
    Ok(Plan {
        groups,
        markers,
        windows,
        gap_records,
        warnings,
        metadata,
    })
}

/// One trace topic's blocks as [`build_sweep`] reads them: topic, spec, blocks ascending
/// by first-sample time (at least every block [`extract`] reads for the sweep's window).
pub(crate) type TopicBlocks<'a> = (&'a str, &'a TraceSpec, &'a [TimedBlock]);

/// Sweep `marker` (an index into [`Plan::markers`]) of series `series` in cell `cell`, cut
/// from each topic's blocks; warnings are added to `warnings`, the samples used per topic
/// to `used`.
pub(crate) fn build_sweep(
    plan: &Plan,
    marker: usize,
    cell: &str,
    series: &PlannedSeries,
    traces: &[TopicBlocks<'_>],
    warnings: &mut Vec<String>,
    used: &mut [u64],
) -> Sweep {
    let m = &plan.markers[marker];
    let (start, end) = plan.windows[marker];
    let mut out = Vec::new();
    let mut gaps: Vec<SampleGap> = Vec::new();
    for (ti, (topic, spec, blocks)) in traces.iter().enumerate() {
        let x = extract(blocks, start, end, &plan.gap_records);
        if let Some(u) = used.get_mut(ti) {
            *u += x.used;
        }
        let place = || format!("topic {topic}, {} / {} / {}", cell, series.place, m.label);
        if let Some(why) = &x.stopped {
            warnings.push(format!("{}: {why}; the trace stops there", place()));
        }
        for what in &x.unrecorded {
            warnings.push(format!(
                "{}: {what} with no gap record; filled with the last value and \
                 marked as a gap",
                place()
            ));
        }
        let Some((t_first, interval_s, samples)) = x.piece else {
            continue;
        };
        for &(at_ns, n) in &x.gaps {
            let start_s = (at_ns - start as f64) / 1e9;
            let known = gaps
                .iter()
                .any(|g| g.samples == n && (g.start_s - start_s).abs() <= 0.5 * interval_s);
            if !known {
                gaps.push(SampleGap {
                    start_s,
                    samples: n,
                    sample_interval_s: interval_s,
                });
            }
        }
        let t0_s = if t_first >= start as f64 && t_first.fract() == 0.0 {
            (t_first as u64 - start) as f64 / 1e9
        } else {
            (t_first - start as f64) / 1e9
        };
        out.push(Trace {
            label: spec.label.clone(),
            unit: spec.unit.clone(),
            kind: spec.kind,
            sample_interval_s: interval_s,
            t0_s,
            samples,
        });
    }
    gaps.sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
    Sweep {
        label: m.label.clone(),
        start_s: m.start_ns as f64 / 1e9,
        traces: out,
        rebuilt: vec![],
        gaps,
    }
}

/// Lays the collected records out as groups → series → sweeps → traces.
pub(crate) fn assemble(path: &Path, mut c: Collected) -> Result<Recording, SessionErrorKind> {
    let mut plan = plan(&mut c)?;
    let mut warnings = std::mem::take(&mut plan.warnings);
    let traces: Vec<TopicBlocks<'_>> = c
        .traces
        .iter()
        .map(|(_, topic, spec, blocks)| (topic.as_str(), spec, blocks.as_slice()))
        .collect();
    let mut used = vec![0u64; c.traces.len()];
    let mut groups = Vec::new();
    for pg in &plan.groups {
        let mut series_list = Vec::new();
        for ps in &pg.series {
            let mut sweeps: Vec<Sweep> = ps
                .sweeps
                .iter()
                .map(|&i| build_sweep(&plan, i, &pg.label, ps, &traces, &mut warnings, &mut used))
                .collect();
            if let Some((name, data)) = ps.rebuilt.and_then(|i| c.rebuilt.get(i)) {
                let (kg, ks) = ps.key;
                // No output may be longer than twice the series' longest trace.
                let longest = sweeps
                    .iter()
                    .flat_map(|w| w.traces.iter().map(|t| t.samples.len() as u64))
                    .max()
                    .unwrap_or(0);
                match super::rebuilt::decode(name, data, kg, ks, longest.max(1) * 2) {
                    Ok(decoded) => {
                        for (w, outputs) in decoded {
                            match sweeps.get_mut(w as usize) {
                                Some(sweep) => sweep.rebuilt = outputs,
                                None => warnings.push(format!(
                                    "attachment {name}: sweep {} is not in the series ({} sweeps); ignored",
                                    w + 1,
                                    sweeps.len()
                                )),
                            }
                        }
                    }
                    Err(e) => warnings.push(format!("{e}; the rebuilt outputs are ignored")),
                }
            }
            series_list.push(Series {
                label: ps.label.clone(),
                sweeps,
                amplifier: ps.amplifier.clone(),
                metadata: ps.metadata.clone(),
            });
        }
        groups.push(Group {
            label: pg.label.clone(),
            series: series_list,
        });
    }
    for (ti, (_, topic, _, blocks)) in c.traces.iter().enumerate() {
        let total: u64 = blocks.iter().map(|b| b.samples.len() as u64).sum();
        if total > used[ti] {
            warnings.push(format!(
                "topic {topic}: {} of {total} samples lie outside every sweep and are not shown",
                total - used[ti]
            ));
        }
    }
    Ok(Recording {
        path: path.display().to_string(),
        format: SourceFormat::Mcap,
        groups,
        metadata: plan.metadata,
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use super::*;

    fn role(topic: &str, meta: &[(&str, &str)]) -> ChannelRole {
        let channel = mcap::records::Channel {
            id: 1,
            schema_id: 1,
            topic: topic.into(),
            message_encoding: schema::PROTOBUF.into(),
            metadata: meta
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect::<BTreeMap<_, _>>(),
        };
        let data = schema::descriptor_set_bytes();
        let schema = Some((
            schema::SAMPLE_BLOCK_SCHEMA,
            schema::PROTOBUF,
            data.as_slice(),
        ));
        channel_role(&channel, schema).unwrap()
    }

    fn kind(r: ChannelRole) -> TraceKind {
        match r {
            ChannelRole::Trace(t) => t.kind,
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_force_channel_is_named_by_kind_topic_or_unit() {
        assert_eq!(kind(role("/x", &[("kind", "force")])), TraceKind::Force);
        let r = role("/force", &[]);
        match &r {
            ChannelRole::Trace(t) => {
                assert_eq!((t.label.as_str(), t.unit.as_str()), ("force", "N"))
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(kind(r), TraceKind::Force);
        assert_eq!(kind(role("/adc3", &[("unit", "N")])), TraceKind::Force);
        assert_eq!(kind(role("/adc3", &[("unit", "V")])), TraceKind::Other);
        // A kind that says otherwise wins over the unit.
        assert_eq!(
            kind(role("/adc3", &[("kind", "other"), ("unit", "N")])),
            TraceKind::Other
        );
    }
}
