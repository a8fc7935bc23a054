//! Random access to a session by device time, through the MCAP summary and chunk index.
//!
//! [`IndexedSession::open`] reads only the footer and summary section (schemas, channels,
//! statistics, chunk index). [`IndexedSession::read_range`] then loads just the chunks
//! whose time span meets the requested window, so seeking to the middle of a long session
//! costs one or two chunk reads, not a scan. A file without a summary (cut off mid-write)
//! still opens: the range read falls back to one streaming pass.
//!
//! The summary section and each chunk are checked before the `mcap` crate parses them,
//! as the streaming reader checks every record ([`super::records`]): every record must
//! fit the section, every length prefix its record, and a chunk's claimed decompressed
//! size the record limit. A summary that fails is not used (the file is read as one
//! without an index, and [`IndexedSession::summary_problem`] says why); a chunk that
//! fails is an error naming its offset.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};

use super::chunk::{CHUNK_OPCODE, ChunkError, open_chunk};
use super::error::{SessionError, SessionErrorKind};
use super::layout::{SWEEP_TOPIC, SweepMark, TraceSpec};
use super::reader::{
    ChannelRole, TimedBlock, channel_role, collect, decode_block, decode_marker, record_limit,
};
use super::records::check_lengths;

/// One trace topic of an indexed session.
#[derive(Debug, Clone, PartialEq)]
pub struct IndexedTrace {
    /// Topic name.
    pub topic: String,
    /// Kind, label, unit.
    pub spec: TraceSpec,
    channel_id: u16,
}

impl IndexedTrace {
    /// The topic's MCAP channel id.
    pub fn channel_id(&self) -> u16 {
        self.channel_id
    }
}

/// A session opened for seeking.
pub struct IndexedSession {
    path: PathBuf,
    file: File,
    len: u64,
    summary: Option<mcap::Summary>,
    traces: Vec<IndexedTrace>,
    marker_channel: Option<u16>,
    summary_problem: Option<String>,
}

/// The error of an I/O step `what` on `path`, for `map_err`.
pub(super) fn io_err<'a>(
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
        let (summary, summary_problem) = match check_summary_section(&mut file, len) {
            Ok(()) => (read_summary(&mut file, len).ok().flatten(), None),
            Err(why) => (None, Some(why)),
        };
        let mut this = IndexedSession {
            path: path.to_path_buf(),
            file,
            len,
            summary,
            traces: Vec::new(),
            marker_channel: None,
            summary_problem,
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

    /// Why the file's summary section was not used (it failed the checks before
    /// parsing); `None` when it was used or there is none.
    pub fn summary_problem(&self) -> Option<&str> {
        self.summary_problem.as_deref()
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
        let channels: Vec<u16> = self.traces.iter().map(|t| t.channel_id).collect();
        let mut out = Vec::new();
        let traces = self.traces.clone();
        self.indexed(start_ns, end_ns, &channels, |header, data| {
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
        let Some(marker_channel) = self.marker_channel.filter(|_| self.is_indexed()) else {
            let file = File::open(&self.path).map_err(io_err(&self.path, "cannot open"))?;
            let c = collect(std::io::BufReader::new(file), Some(self.len))
                .map_err(|k| SessionError::new(&self.path, k))?;
            let mut marks = c.markers;
            marks.sort_by_key(|m| m.start_ns);
            return Ok(marks);
        };
        let mut out = Vec::new();
        self.indexed(0, u64::MAX, &[marker_channel], |header, data| {
            out.push(decode_marker(SWEEP_TOPIC, header, data)?);
            Ok(())
        })?;
        Ok(out)
    }

    /// Calls `each` for every message on `channels` with a log time in `[start_ns,
    /// end_ns)`, in log-time order (file order among equal times), loading only the chunks
    /// the index says can hold one. Each chunk is read whole from the file and opened by
    /// [`open_chunk`] (the checks of the streaming reader) after its index entry has been
    /// checked against the file and against the chunk's own header.
    fn indexed(
        &mut self,
        start_ns: u64,
        end_ns: u64,
        channels: &[u16],
        mut each: impl FnMut(&mcap::records::MessageHeader, &[u8]) -> Result<(), SessionErrorKind>,
    ) -> Result<(), SessionError> {
        let path = self.path.clone();
        let err = |kind| SessionError::new(&path, kind);
        let Some(summary) = &self.summary else {
            return Ok(());
        };
        let limit = record_limit(Some(self.len));
        let mut chunks: Vec<&mcap::records::ChunkIndex> = summary
            .chunk_indexes
            .iter()
            .filter(|c| c.message_end_time >= start_ns && c.message_start_time < end_ns)
            .filter(|c| {
                // Without message indexes the index cannot say which channels a chunk holds.
                c.message_index_offsets.is_empty()
                    || c.message_index_offsets
                        .keys()
                        .any(|id| channels.contains(id))
            })
            .collect();
        chunks.sort_by_key(|c| (c.message_start_time, c.chunk_start_offset));
        let mut messages: Vec<(mcap::records::MessageHeader, Vec<u8>)> = Vec::new();
        let mut record = Vec::new();
        let mut scratch = Vec::new();
        for index in chunks {
            let offset = index.chunk_start_offset;
            let bad = |what: String| err(SessionErrorKind::Chunk(ChunkError { offset, what }));
            let end = offset.checked_add(index.chunk_length);
            if offset < mcap::MAGIC.len() as u64
                || index.chunk_length < 9
                || end.is_none_or(|e| e > self.len)
            {
                return Err(bad(format!(
                    "the chunk index gives {} bytes at byte {offset}, outside the file's \
                     records (8..{})",
                    index.chunk_length, self.len
                )));
            }
            if index.chunk_length - 9 > limit as u64 {
                return Err(bad(format!(
                    "the chunk index gives it {} bytes, more than the {limit} this file may hold",
                    index.chunk_length
                )));
            }
            record.resize(index.chunk_length as usize, 0);
            self.file
                .seek(SeekFrom::Start(offset))
                .map_err(io_err(&path, "cannot seek"))?;
            self.file
                .read_exact(&mut record)
                .map_err(io_err(&path, "cannot read"))?;
            let mut len = [0u8; 8];
            len.copy_from_slice(&record[1..9]);
            let len = u64::from_le_bytes(len);
            if record[0] != CHUNK_OPCODE || len != index.chunk_length - 9 {
                return Err(bad(format!(
                    "the chunk index points at a record with opcode 0x{:02x} and length {len}, \
                     expected a chunk record (0x06) of length {}",
                    record[0],
                    index.chunk_length - 9
                )));
            }
            let before = messages.len();
            let view = open_chunk(offset, &record[9..], limit, &mut scratch, |inner| {
                if inner.opcode != 0x05 {
                    return Ok(());
                }
                match mcap::parse_record(inner.opcode, inner.body) {
                    Ok(mcap::records::Record::Message { header, data }) => {
                        if channels.contains(&header.channel_id)
                            && header.log_time >= start_ns
                            && header.log_time < end_ns
                        {
                            messages.push((header, data.into_owned()));
                        }
                        Ok(())
                    }
                    Ok(_) => Ok(()),
                    Err(e) => Err(format!(
                        "message at byte {} of the records does not parse: {e}",
                        inner.at
                    )),
                }
            })
            .map_err(|e| err(SessionErrorKind::Chunk(e)))?;
            if view.compression != index.compression
                || view.uncompressed_size != index.uncompressed_size
                || view.records.len() as u64 != index.compressed_size
            {
                messages.truncate(before);
                return Err(bad(format!(
                    "the chunk index says {:?}, {} bytes stored, {} decompressed; the chunk \
                     header says {:?}, {} stored, {} decompressed",
                    index.compression,
                    index.compressed_size,
                    index.uncompressed_size,
                    view.compression,
                    view.records.len(),
                    view.uncompressed_size
                )));
            }
        }
        messages.sort_by_key(|(header, _)| header.log_time);
        for (header, data) in &messages {
            each(header, data).map_err(err)?;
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

/// Bytes of the footer record (opcode, length, two offsets, CRC) before the end magic.
const FOOTER_RECORD_LEN: u64 = 1 + 8 + 8 + 8 + 4;

/// Checks the summary section the footer points at, record by record, before it is
/// parsed: each record must fit the section and pass [`check_lengths`]. `Ok` also for a
/// file without a footer or summary (nothing to parse; the summary reader then finds
/// none), `Err` saying what is wrong otherwise.
fn check_summary_section(file: &mut File, len: u64) -> Result<(), String> {
    let magic = mcap::MAGIC.len() as u64;
    let Some(footer_at) = len.checked_sub(magic + FOOTER_RECORD_LEN) else {
        return Ok(());
    };
    let mut footer = [0u8; FOOTER_RECORD_LEN as usize];
    let read = file
        .seek(SeekFrom::Start(footer_at))
        .and_then(|_| file.read_exact(&mut footer));
    if read.is_err() || footer[0] != 0x02 {
        return Ok(()); // no footer: cut off, read without the summary
    }
    let word = |at: usize| u64::from_le_bytes(footer[at..at + 8].try_into().unwrap_or([0; 8]));
    let summary_start = word(9);
    if summary_start == 0 {
        return Ok(());
    }
    if summary_start < magic || summary_start > footer_at {
        return Err(format!(
            "the footer's summary start {summary_start} is outside the file's records \
             (8..{footer_at})"
        ));
    }
    let mut section = vec![0u8; (footer_at - summary_start) as usize];
    file.seek(SeekFrom::Start(summary_start))
        .and_then(|_| file.read_exact(&mut section))
        .map_err(|e| format!("cannot read the summary section: {e}"))?;
    let mut pos = 0usize;
    while pos < section.len() {
        let at = summary_start + pos as u64;
        let Some(head) = section.get(pos..pos + 9) else {
            return Err(format!(
                "a cut-off record header at byte {at} of the summary"
            ));
        };
        let opcode = head[0];
        let body_len = u64::from_le_bytes(head[1..9].try_into().unwrap_or([0; 8]));
        let rest = (section.len() - pos - 9) as u64;
        if body_len > rest {
            return Err(format!(
                "summary record 0x{opcode:02x} at byte {at} claims {body_len} bytes, \
                 {rest} remain"
            ));
        }
        let body = &section[pos + 9..pos + 9 + body_len as usize];
        if let Err(claim) = check_lengths(opcode, body) {
            return Err(format!(
                "summary record 0x{opcode:02x} at byte {at} has a field claiming {claim} \
                 bytes in a {body_len}-byte record"
            ));
        }
        pos += 9 + body_len as usize;
    }
    Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sources::mcap_session::{SessionCompression, write_recording};
    use crate::sources::{
        AmplifierState, Group, Recording, Series, SourceFormat, Sweep, Trace, TraceKind,
    };

    /// A one-sweep session (1000 current samples at 10 kHz) with a summary, as bytes.
    fn session(dir: &Path) -> (PathBuf, Vec<u8>) {
        let trace = Trace {
            label: "Imon".into(),
            unit: "A".into(),
            kind: TraceKind::Current,
            sample_interval_s: 1e-4,
            t0_s: 0.0,
            samples: (0..1000).map(|i| i as f64 * 1e-12).collect(),
        };
        let rec = Recording {
            path: String::new(),
            format: SourceFormat::Synthetic,
            groups: vec![Group {
                label: "cell".into(),
                series: vec![Series {
                    label: "s".into(),
                    sweeps: vec![Sweep {
                        label: "sweep 1".into(),
                        start_s: 0.0,
                        traces: vec![trace],
                        rebuilt: vec![],
                        gaps: Vec::new(),
                    }],
                    amplifier: AmplifierState::default(),
                    metadata: Default::default(),
                }],
            }],
            metadata: Default::default(),
            warnings: Vec::new(),
        };
        let path = dir.join("ok.mcap");
        write_recording(&path, &rec, &[], SessionCompression::None).expect("write");
        let bytes = std::fs::read(&path).expect("read");
        (path, bytes)
    }

    /// (summary start, footer start) of a well-formed file.
    fn summary_bounds(bytes: &[u8]) -> (usize, usize) {
        let footer_at = bytes.len() - 8 - FOOTER_RECORD_LEN as usize;
        assert_eq!(bytes[footer_at], 0x02);
        let start = u64::from_le_bytes(bytes[footer_at + 9..footer_at + 17].try_into().unwrap());
        (start as usize, footer_at)
    }

    /// Offset of the first summary record with `opcode` (its opcode byte).
    fn find_summary_record(bytes: &[u8], opcode: u8) -> usize {
        let (mut pos, end) = summary_bounds(bytes);
        while pos < end {
            let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
            if bytes[pos] == opcode {
                return pos;
            }
            pos += 9 + len;
        }
        panic!("no record 0x{opcode:02x} in the summary");
    }

    fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, bytes).expect("write");
        p
    }

    #[test]
    fn a_good_file_is_indexed() {
        let dir = tempfile::tempdir().unwrap();
        let (path, _) = session(dir.path());
        let mut s = IndexedSession::open(&path).unwrap();
        assert!(s.is_indexed());
        assert_eq!(s.summary_problem(), None);
        let blocks = s.read_range(0, u64::MAX).unwrap();
        assert_eq!(
            blocks.iter().map(|(_, b)| b.samples.len()).sum::<usize>(),
            1000
        );
    }

    #[test]
    fn corrupt_summary_offsets_and_lengths_fall_back_to_a_scan() {
        let dir = tempfile::tempdir().unwrap();
        let (_, good) = session(dir.path());
        let (_, footer_at) = summary_bounds(&good);
        let mut cases: Vec<(&str, Vec<u8>)> = Vec::new();
        // The footer's summary start past the footer, and before the magic.
        for (name, at) in [("past.mcap", good.len() as u64 * 4), ("early.mcap", 3)] {
            let mut b = good.clone();
            b[footer_at + 9..footer_at + 17].copy_from_slice(&at.to_le_bytes());
            cases.push((name, b));
        }
        // A channel record whose topic claims 0xFF000000 bytes (the crate would reserve
        // 4 GiB); a summary record whose length runs past the section.
        let ch = find_summary_record(&good, 0x04);
        let mut b = good.clone();
        b[ch + 9 + 4..ch + 9 + 8].copy_from_slice(&0xFF00_0000u32.to_le_bytes());
        cases.push(("topic.mcap", b));
        let mut b = good.clone();
        b[ch + 1..ch + 9].copy_from_slice(&(u64::MAX / 2).to_le_bytes());
        cases.push(("record.mcap", b));
        for (name, bytes) in cases {
            let p = write(dir.path(), name, &bytes);
            let mut s = IndexedSession::open(&p).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(!s.is_indexed(), "{name}");
            assert!(s.summary_problem().is_some(), "{name}");
            // Still readable, by one pass over the records.
            let blocks = s.read_range(0, u64::MAX).unwrap();
            let n: usize = blocks.iter().map(|(_, b)| b.samples.len()).sum();
            assert_eq!(n, 1000, "{name}");
        }
    }

    #[test]
    fn corrupt_chunk_indexes_are_errors_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let (_, good) = session(dir.path());
        let body = find_summary_record(&good, 0x08) + 9;
        let u32_at = |b: &[u8], at: usize| u32::from_le_bytes(b[at..at + 4].try_into().unwrap());
        // ChunkIndex: start, end, chunk offset, chunk length, message index offsets (map),
        // message index length, compression (string), compressed size, uncompressed size.
        let after_map = body + 36 + u32_at(&good, body + 32) as usize;
        let compression = after_map + 8;
        let sizes = compression + 4 + u32_at(&good, compression) as usize;
        let set = |at: usize, v: u64| {
            let mut b = good.clone();
            b[at..at + 8].copy_from_slice(&v.to_le_bytes());
            b
        };
        let cases = [
            // A decompressed size of 1 TiB, a compressed size past the file, the chunk
            // past the end of the file.
            ("huge.mcap", set(sizes + 8, 1 << 40)),
            ("long.mcap", set(sizes, 1 << 40)),
            ("past.mcap", set(body + 16, good.len() as u64)),
        ];
        for (file, bytes) in cases {
            let p = write(dir.path(), file, &bytes);
            let mut s = IndexedSession::open(&p).unwrap();
            let e = s.read_range(0, u64::MAX).expect_err(file).to_string();
            assert!(e.contains(file), "{e}");
        }
    }
}
