//! Random access to a session by device time, through the MCAP summary and chunk index.
//!
//! [`IndexedSession::open`] reads only the footer and summary section (schemas, channels,
//! statistics, chunk index). [`IndexedSession::read_range`] then loads just the chunks
//! whose time span meets the requested window, so seeking to the middle of a long session
//! costs one or two chunk reads, not a scan. A file without a summary (cut off mid-write)
//! still opens: the range read falls back to one streaming pass.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use mcap::sans_io::indexed_reader::{IndexedReadEvent, IndexedReader, IndexedReaderOptions};
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};

use super::error::{SessionError, SessionErrorKind};
use super::layout::{SWEEP_TOPIC, SweepMark, TraceSpec};
use super::reader::{
    ChannelRole, TimedBlock, channel_role, collect, decode_block, decode_marker, record_limit,
};

/// One trace topic of an indexed session.
#[derive(Debug, Clone, PartialEq)]
pub struct IndexedTrace {
    /// Topic name.
    pub topic: String,
    /// Kind, label, unit.
    pub spec: TraceSpec,
    channel_id: u16,
}

/// A session opened for seeking.
pub struct IndexedSession {
    path: PathBuf,
    file: File,
    len: u64,
    summary: Option<mcap::Summary>,
    traces: Vec<IndexedTrace>,
    marker_channel: Option<u16>,
}

fn io_err<'a>(
    path: &'a Path,
    what: &'static str,
) -> impl FnOnce(std::io::Error) -> SessionError + 'a {
    move |source| SessionError::new(path, SessionErrorKind::Io { what, source })
}

impl IndexedSession {
    /// Opens `path` and reads its summary, if it has one.
    pub fn open(path: &Path) -> Result<Self, SessionError> {
        let mut file = File::open(path).map_err(io_err(path, "cannot open"))?;
        let len = file.metadata().map_err(io_err(path, "cannot stat"))?.len();
        let mut head = [0u8; 8];
        let n = file.read(&mut head).map_err(io_err(path, "cannot read"))?;
        if head[..n] != mcap::MAGIC[..n.min(8)] || n < 8 {
            return Err(SessionError::new(
                path,
                SessionErrorKind::NotMcap {
                    found: head[..n]
                        .iter()
                        .map(|b| format!("{b:02x}"))
                        .collect::<Vec<_>>()
                        .join(" "),
                },
            ));
        }
        let summary = read_summary(&mut file, len).ok().flatten();
        let mut this = IndexedSession {
            path: path.to_path_buf(),
            file,
            len,
            summary,
            traces: Vec::new(),
            marker_channel: None,
        };
        if let Some(summary) = &this.summary {
            let mut ids: Vec<&u16> = summary.channels.keys().collect();
            ids.sort();
            for id in ids {
                let ch = &summary.channels[id];
                let record = mcap::records::Channel {
                    id: ch.id,
                    schema_id: ch.schema.as_ref().map(|s| s.id).unwrap_or(0),
                    topic: ch.topic.clone(),
                    message_encoding: ch.message_encoding.clone(),
                    metadata: ch.metadata.clone(),
                };
                let schema = ch
                    .schema
                    .as_ref()
                    .map(|s| (s.name.as_str(), s.encoding.as_str(), &s.data[..]));
                match channel_role(&record, schema).map_err(|k| SessionError::new(path, k))? {
                    ChannelRole::Trace(spec) => this.traces.push(IndexedTrace {
                        topic: ch.topic.clone(),
                        spec,
                        channel_id: ch.id,
                    }),
                    ChannelRole::Markers => this.marker_channel = Some(ch.id),
                    ChannelRole::Ignored(_) => {}
                }
            }
        }
        Ok(this)
    }

    /// Whether the file has a summary with a chunk index (seeks are index lookups).
    pub fn is_indexed(&self) -> bool {
        self.summary
            .as_ref()
            .is_some_and(|s| !s.chunk_indexes.is_empty())
    }

    /// First and last message log times, ns, from the statistics record.
    pub fn time_range_ns(&self) -> Option<(u64, u64)> {
        let stats = self.summary.as_ref()?.stats.as_ref()?;
        Some((stats.message_start_time, stats.message_end_time))
    }

    /// The trace topics (from the summary; empty for a file without one).
    pub fn traces(&self) -> &[IndexedTrace] {
        &self.traces
    }

    /// Size of the file, bytes.
    pub fn file_len(&self) -> u64 {
        self.len
    }

    /// The sample blocks whose first sample lies in `[start_ns, end_ns)`, in device-time
    /// order, each with the index of its trace in [`Self::traces`] (or, for a file without
    /// an index, in the order topics appear in the file).
    pub fn read_range(
        &mut self,
        start_ns: u64,
        end_ns: u64,
    ) -> Result<Vec<(usize, TimedBlock)>, SessionError> {
        if !self.is_indexed() {
            return self.scan_range(start_ns, end_ns);
        }
        let topics: Vec<String> = self.traces.iter().map(|t| t.topic.clone()).collect();
        let mut out = Vec::new();
        let traces = self.traces.clone();
        self.indexed(start_ns, end_ns, topics, |header, data| {
            let Some(i) = traces
                .iter()
                .position(|t| t.channel_id == header.channel_id)
            else {
                return Ok(());
            };
            let block = decode_block(&traces[i].topic, header, data)?;
            out.push((i, block));
            Ok(())
        })?;
        Ok(out)
    }

    /// All sweep markers, in device-time order.
    pub fn sweep_marks(&mut self) -> Result<Vec<SweepMark>, SessionError> {
        if !self.is_indexed() || self.marker_channel.is_none() {
            let file = File::open(&self.path).map_err(io_err(&self.path, "cannot open"))?;
            let c = collect(std::io::BufReader::new(file), Some(self.len))
                .map_err(|k| SessionError::new(&self.path, k))?;
            let mut marks = c.markers;
            marks.sort_by_key(|m| m.start_ns);
            return Ok(marks);
        }
        let mut out = Vec::new();
        self.indexed(
            0,
            u64::MAX,
            vec![SWEEP_TOPIC.to_string()],
            |header, data| {
                out.push(decode_marker(SWEEP_TOPIC, header, data)?);
                Ok(())
            },
        )?;
        Ok(out)
    }

    fn indexed(
        &mut self,
        start_ns: u64,
        end_ns: u64,
        topics: Vec<String>,
        mut each: impl FnMut(&mcap::records::MessageHeader, &[u8]) -> Result<(), SessionErrorKind>,
    ) -> Result<(), SessionError> {
        let path = self.path.clone();
        let err = |kind| SessionError::new(&path, kind);
        let rec = |source| SessionError::new(&path, SessionErrorKind::Record { offset: 0, source });
        let Some(summary) = &self.summary else {
            return Ok(());
        };
        let options = IndexedReaderOptions::new()
            .starting_at(start_ns)
            .ending_before(end_ns)
            .include_topics(topics)
            .with_record_length_limit(record_limit(Some(self.len)));
        let mut reader = IndexedReader::new_with_options(summary, options).map_err(rec)?;
        let mut buffer = Vec::new();
        while let Some(event) = reader.next_event() {
            match event.map_err(rec)? {
                IndexedReadEvent::ReadChunkRequest { offset, length } => {
                    if offset.saturating_add(length as u64) > self.len {
                        return Err(err(SessionErrorKind::Record {
                            offset,
                            source: mcap::McapError::BadChunkStartOffset(offset),
                        }));
                    }
                    self.file
                        .seek(SeekFrom::Start(offset))
                        .map_err(io_err(&path, "cannot seek"))?;
                    buffer.resize(length, 0);
                    self.file
                        .read_exact(&mut buffer)
                        .map_err(io_err(&path, "cannot read"))?;
                    reader
                        .insert_chunk_record_data(offset, &buffer)
                        .map_err(|source| err(SessionErrorKind::Record { offset, source }))?;
                }
                IndexedReadEvent::Message { header, data } => each(&header, data).map_err(err)?,
            }
        }
        Ok(())
    }

    fn scan_range(
        &mut self,
        start_ns: u64,
        end_ns: u64,
    ) -> Result<Vec<(usize, TimedBlock)>, SessionError> {
        let file = File::open(&self.path).map_err(io_err(&self.path, "cannot open"))?;
        let c = collect(std::io::BufReader::new(file), Some(self.len))
            .map_err(|k| SessionError::new(&self.path, k))?;
        if self.traces.is_empty() {
            self.traces = c
                .traces
                .iter()
                .map(|(id, topic, spec, _)| IndexedTrace {
                    topic: topic.clone(),
                    spec: spec.clone(),
                    channel_id: *id,
                })
                .collect();
        }
        let mut out = Vec::new();
        for (id, _, _, blocks) in c.traces {
            let Some(i) = self.traces.iter().position(|t| t.channel_id == id) else {
                continue;
            };
            out.extend(
                blocks
                    .into_iter()
                    .filter(|b| b.t0_ns >= start_ns && b.t0_ns < end_ns)
                    .map(|b| (i, b)),
            );
        }
        out.sort_by_key(|(i, b)| (b.t0_ns, *i));
        Ok(out)
    }
}

fn read_summary(file: &mut File, len: u64) -> Result<Option<mcap::Summary>, mcap::McapError> {
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default()
            .with_file_size(len)
            .with_record_length_limit(record_limit(Some(len))),
    );
    while let Some(event) = reader.next_event() {
        match event? {
            SummaryReadEvent::ReadRequest(n) => {
                let got = file.read(reader.insert(n))?;
                reader.notify_read(got);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to)?;
                reader.notify_seeked(pos);
            }
        }
    }
    Ok(reader.finish())
}
