//! Streaming MCAP records out of any `Read`, in bounded memory.
//!
//! A thin driver around the `mcap` crate's sans-I/O [`LinearReader`], which is asked for
//! whole records only: chunks come out as chunk records and are opened here
//! ([`super::chunk::open_chunk`]: header, declared sizes, decompression, CRC and the
//! framing of every inner record checked before any inner record is parsed), so a chunk's
//! records are yielded in place (a session is read in file order) and only after the whole
//! chunk passed. The reader never reserves more than [`READ_STEP`] bytes ahead of what the
//! source actually delivered, so a corrupt length field cannot make it allocate more than
//! the file holds; memory holds at most one chunk (stored and decompressed).

use std::collections::VecDeque;
use std::io::Read;

use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::chunk::{CHUNK_OPCODE, ChunkError, open_chunk};

/// Largest read handed to the source at once, bytes.
pub const READ_STEP: usize = 1 << 20;
/// Default cap on one record's (or one decompressed chunk's) length, bytes.
pub const DEFAULT_RECORD_LIMIT: usize = 256 << 20;

/// What is wrong with the record stream.
#[derive(Debug, thiserror::Error)]
pub enum RecordFault {
    /// The `mcap` crate's diagnosis (framing, CRCs, a record that does not parse, a cut-off
    /// file).
    #[error(transparent)]
    Mcap(#[from] mcap::McapError),
    /// A chunk record that failed wormtouch's checks.
    #[error(transparent)]
    Chunk(#[from] ChunkError),
}

/// An error in the record stream, with how far into the file it was found.
#[derive(Debug, thiserror::Error)]
#[error("after {bytes_read} bytes: {source}")]
pub struct RecordError {
    /// Bytes delivered by the source when the error was raised.
    pub bytes_read: u64,
    /// True when the source ended in the middle of a record (a file cut off mid-write).
    pub truncated: bool,
    /// The diagnosis.
    #[source]
    pub source: RecordFault,
}

/// Iterator over the records of an MCAP stream, chunks flattened, owned.
pub struct RecordReader<R> {
    source: R,
    reader: LinearReader,
    bytes_read: u64,
    /// File offset of the next record the linear reader yields.
    next_offset: u64,
    record_limit: usize,
    /// Records of the last chunk not yet handed out.
    pending: VecDeque<Record<'static>>,
    /// Decompressed records of the last chunk (reused).
    scratch: Vec<u8>,
    done: bool,
}

impl<R: Read> RecordReader<R> {
    /// Reads `source` with CRC checks and a record-length cap of `record_limit` bytes (also
    /// the cap on a chunk's decompressed records).
    pub fn new(source: R, record_limit: usize) -> Self {
        let options = LinearReaderOptions::default()
            .with_emit_chunks(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_record_length_limit(record_limit);
        RecordReader {
            source,
            reader: LinearReader::new_with_options(options),
            bytes_read: 0,
            next_offset: mcap::MAGIC.len() as u64,
            record_limit,
            pending: VecDeque::new(),
            scratch: Vec::new(),
            done: false,
        }
    }

    /// Bytes the source has delivered so far.
    pub fn bytes_read(&self) -> u64 {
        self.bytes_read
    }

    fn fail(&mut self, source: RecordFault) -> Option<Result<Record<'static>, RecordError>> {
        self.done = true;
        self.pending.clear();
        // The `mcap` writer gives a chunk it is still filling the length u64::MAX and
        // writes the real one when the chunk closes: such a chunk is where a recording
        // stopped mid-write, like a file that ends inside a record.
        let (source, unfinished) = match source {
            RecordFault::Mcap(mcap::McapError::RecordTooLarge {
                opcode: CHUNK_OPCODE,
                len: u64::MAX,
            }) => (
                RecordFault::Chunk(ChunkError {
                    offset: self.next_offset,
                    what: "unfinished: its length is still the writer's placeholder \
                           (u64::MAX), so the recording stopped while this chunk was open"
                        .into(),
                }),
                true,
            ),
            other => (other, false),
        };
        let truncated = unfinished
            || matches!(
                source,
                RecordFault::Mcap(mcap::McapError::UnexpectedEof | mcap::McapError::UnexpectedEoc)
            );
        Some(Err(RecordError {
            bytes_read: self.bytes_read,
            truncated,
            source,
        }))
    }
}

impl<R: Read> Iterator for RecordReader<R> {
    type Item = Result<Record<'static>, RecordError>;

    fn next(&mut self) -> Option<Self::Item> {
        if let Some(record) = self.pending.pop_front() {
            return Some(Ok(record));
        }
        if self.done {
            return None;
        }
        loop {
            // Chunks are opened here, not by the crate (`chunk.rs`), so no input the fuzzer
            // has found reaches a panic in it; a panic the fuzzer has not found still becomes
            // an error here instead of taking the app down (libFuzzer's hook aborts on it
            // first, so the fuzz target still reports it).
            let reader = &mut self.reader;
            let next = std::panic::catch_unwind(std::panic::AssertUnwindSafe(move || {
                let reader = reader;
                reader.next_event()
            }));
            let Ok(next) = next else {
                return self.fail(
                    mcap::McapError::Io(std::io::Error::new(
                        std::io::ErrorKind::InvalidData,
                        "malformed record: the MCAP decoder rejected it",
                    ))
                    .into(),
                );
            };
            let event = match next {
                None => {
                    self.done = true;
                    return None;
                }
                Some(Err(err)) => return self.fail(err.into()),
                Some(Ok(event)) => event,
            };
            match event {
                LinearReadEvent::ReadRequest(need) => {
                    let want = need.clamp(1, READ_STEP);
                    let got = loop {
                        match self.source.read(self.reader.insert(want)) {
                            Ok(n) => break n,
                            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                            Err(e) => {
                                self.reader.notify_read(0);
                                return self.fail(mcap::McapError::Io(e).into());
                            }
                        }
                    };
                    self.bytes_read += got as u64;
                    self.reader.notify_read(got);
                }
                LinearReadEvent::Record { opcode, data } => {
                    let offset = self.next_offset;
                    self.next_offset += 9 + data.len() as u64;
                    if opcode == CHUNK_OPCODE {
                        let pending = &mut self.pending;
                        let opened = open_chunk(
                            offset,
                            data,
                            self.record_limit,
                            &mut self.scratch,
                            |inner| match mcap::parse_record(inner.opcode, inner.body) {
                                Ok(record) => {
                                    pending.push_back(record.into_owned());
                                    Ok(())
                                }
                                Err(e) => Err(format!(
                                    "record (opcode 0x{:02x}) at byte {} of the records does \
                                     not parse: {e}",
                                    inner.opcode, inner.at
                                )),
                            },
                        );
                        if let Err(err) = opened {
                            return self.fail(err.into());
                        }
                        match self.pending.pop_front() {
                            Some(record) => return Some(Ok(record)),
                            None => continue, // an empty chunk
                        }
                    }
                    if let Err(len) = check_lengths(opcode, data) {
                        return self.fail(mcap::McapError::RecordTooLarge { opcode, len }.into());
                    }
                    return match mcap::parse_record(opcode, data) {
                        Ok(record) => Some(Ok(record.into_owned())),
                        Err(err) => self.fail(err.into()),
                    };
                }
            }
        }
    }
}

/// A field of a record body, for [`check_lengths`].
#[derive(Clone, Copy)]
enum Field {
    /// Fixed-size field of this many bytes.
    Fixed(usize),
    /// String: u32 length + bytes.
    Str,
    /// Byte array: u32 length + bytes.
    Bytes32,
    /// Byte array: u64 length + bytes.
    Bytes64,
    /// Map of strings: u32 byte length, then (string, string) entries.
    StrMap,
    /// Array or map of fixed-size entries: u32 byte length + bytes.
    FixedMap,
}

/// Checks every length prefix of a record body against the bytes that follow it, before
/// the record is parsed: the parser reserves a string's claimed length up front, so a
/// corrupt prefix would otherwise ask for gigabytes. Returns the offending length.
pub(crate) fn check_lengths(opcode: u8, body: &[u8]) -> Result<(), u64> {
    use Field::*;
    let layout: &[Field] = match opcode {
        0x01 => &[Str, Str],                               // Header
        0x03 => &[Fixed(2), Str, Str, Bytes32],            // Schema
        0x04 => &[Fixed(4), Str, Str, StrMap],             // Channel
        0x07 => &[Fixed(2), FixedMap],                     // MessageIndex
        0x08 => &[Fixed(32), FixedMap, Fixed(8), Str],     // ChunkIndex
        0x09 => &[Fixed(16), Str, Str, Bytes64, Fixed(4)], // Attachment
        0x0A => &[Fixed(40), Str, Str],                    // AttachmentIndex
        0x0B => &[Fixed(8 + 2 + 16 + 16), FixedMap],       // Statistics
        0x0C => &[Str, StrMap],                            // Metadata
        0x0D => &[Fixed(16), Str],                         // MetadataIndex
        _ => return Ok(()),
    };
    let mut rest = body;
    let take = |rest: &mut &[u8], n: u64| -> Result<(), u64> {
        if n > rest.len() as u64 {
            return Err(n);
        }
        *rest = &rest[n as usize..];
        Ok(())
    };
    let prefix32 = |rest: &mut &[u8]| -> Result<u64, u64> {
        let Some((head, tail)) = rest.split_first_chunk::<4>() else {
            return Err(4);
        };
        *rest = tail;
        Ok(u64::from(u32::from_le_bytes(*head)))
    };
    for field in layout {
        match *field {
            Fixed(n) => take(&mut rest, n as u64)?,
            Str | Bytes32 | FixedMap => {
                let n = prefix32(&mut rest)?;
                take(&mut rest, n)?;
            }
            Bytes64 => {
                let Some((head, tail)) = rest.split_first_chunk::<8>() else {
                    return Err(8);
                };
                rest = tail;
                take(&mut rest, u64::from_le_bytes(*head))?;
            }
            StrMap => {
                let n = prefix32(&mut rest)?;
                if n > rest.len() as u64 {
                    return Err(n);
                }
                let mut map = &rest[..n as usize];
                while !map.is_empty() {
                    for _ in 0..2 {
                        let len = prefix32(&mut map)?;
                        take(&mut map, len)?;
                    }
                }
                take(&mut rest, n)?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Found by `cargo fuzz run mcap_session`: a Header whose profile string claims
    /// 0xFF000000 bytes made the parser reserve 4 GiB.
    #[test]
    fn absurd_string_lengths_are_refused_before_parsing() {
        let mut file = mcap::MAGIC.to_vec();
        file.push(0x01);
        file.extend_from_slice(&8u64.to_le_bytes());
        file.extend_from_slice(&0xFF00_0000u32.to_le_bytes());
        file.extend_from_slice(&[0, 0, 0, 0]);
        let first = RecordReader::new(&file[..], DEFAULT_RECORD_LIMIT).next();
        match first {
            Some(Err(RecordError {
                source: RecordFault::Mcap(mcap::McapError::RecordTooLarge { opcode: 1, len }),
                ..
            })) => assert_eq!(len, 0xFF00_0000),
            other => panic!("{other:?}"),
        }
        // Found by the fuzzer next: an attachment without room for its CRC made the
        // parser slice past the body.
        let mut att = vec![0u8; 16];
        att.extend_from_slice(&0u32.to_le_bytes());
        att.extend_from_slice(&0u32.to_le_bytes());
        att.extend_from_slice(&0u64.to_le_bytes());
        assert_eq!(check_lengths(0x09, &att), Err(4));
        att.extend_from_slice(&[0; 4]);
        assert_eq!(check_lengths(0x09, &att), Ok(()));
        // A map entry inside a metadata record is checked too.
        let mut body = Vec::new();
        body.extend_from_slice(&1u32.to_le_bytes());
        body.push(b'm');
        body.extend_from_slice(&8u32.to_le_bytes());
        body.extend_from_slice(&0x7FFF_FFFFu32.to_le_bytes());
        body.extend_from_slice(b"abcd");
        assert_eq!(check_lengths(0x0C, &body), Err(0x7FFF_FFFF));
        // Well-formed records pass.
        let mut ok = Vec::new();
        ok.extend_from_slice(&0u32.to_le_bytes());
        ok.extend_from_slice(&0u32.to_le_bytes());
        assert_eq!(check_lengths(0x01, &ok), Ok(()));
    }

    /// Found by `cargo fuzz run mcap_session`: an uncompressed chunk whose inner
    /// record runs past the chunk's end overflowed a subtraction inside the `mcap` crate
    /// (a panic in debug and fuzz builds, a wrap in release). The chunk is now opened by
    /// wormtouch, which refuses the record before anything parses it: an error naming the
    /// chunk (at byte 25, after the header record) and what is wrong.
    #[test]
    fn chunk_record_past_the_chunk_end_is_an_error_not_a_panic() {
        let file = include_bytes!("../../../tests/data/fuzz/mcap_chunk_record_past_chunk_end.mcap");
        let mut records = 0;
        let mut error = None;
        for item in RecordReader::new(&file[..], DEFAULT_RECORD_LIMIT) {
            match item {
                Ok(_) => records += 1,
                Err(e) => {
                    error = Some(e);
                    break;
                }
            }
            assert!(records < 10_000, "the reader must not loop");
        }
        assert_eq!(records, 1, "only the header precedes the chunk");
        let Some(RecordError {
            source: RecordFault::Chunk(chunk),
            truncated: false,
            ..
        }) = error
        else {
            panic!("{error:?}");
        };
        assert_eq!(chunk.offset, 25);
        assert!(
            chunk.what.contains("record 1 (opcode 0x00) at byte 0 of the records claims 81 bytes, 61 remain in the chunk"),
            "{chunk}"
        );
        // And the session reader on top of it says so, naming the file.
        let err = crate::sources::mcap_session::read_session_bytes(
            std::path::Path::new("fuzz.mcap"),
            file,
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.starts_with("fuzz.mcap: MCAP chunk record at byte 25: "),
            "{err}"
        );
    }
}
