//! Streaming MCAP records out of any `Read`, in bounded memory.
//!
//! A thin driver around the `mcap` crate's sans-I/O [`LinearReader`]: chunks are
//! decompressed and their records yielded in place (so a session is read in file order),
//! CRCs are checked (a chunk's before any of its records are yielded), and the reader never
//! reserves more than [`READ_STEP`] bytes ahead of what the source actually delivered, so a
//! corrupt length field cannot make it allocate more than the file holds.

use std::io::Read;

use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};

/// Largest read handed to the source at once, bytes.
pub const READ_STEP: usize = 1 << 20;
/// Default cap on one record's (or one decompressed chunk's) length, bytes.
pub const DEFAULT_RECORD_LIMIT: usize = 256 << 20;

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
    pub source: mcap::McapError,
}

/// Iterator over the records of an MCAP stream, chunks flattened, owned.
pub struct RecordReader<R> {
    source: R,
    reader: LinearReader,
    bytes_read: u64,
    done: bool,
}

impl<R: Read> RecordReader<R> {
    /// Reads `source` with CRC checks and a record-length cap of `record_limit` bytes.
    pub fn new(source: R, record_limit: usize) -> Self {
        let options = LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_record_length_limit(record_limit);
        RecordReader {
            source,
            reader: LinearReader::new_with_options(options),
            bytes_read: 0,
            done: false,
        }
    }

    /// Bytes the source has delivered so far.
    pub fn bytes_read(&self) -> u64 {
        self.bytes_read
    }

    fn fail(&mut self, source: mcap::McapError) -> Option<Result<Record<'static>, RecordError>> {
        self.done = true;
        let truncated = matches!(
            source,
            mcap::McapError::UnexpectedEof | mcap::McapError::UnexpectedEoc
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
        if self.done {
            return None;
        }
        loop {
            let event = match self.reader.next_event() {
                None => {
                    self.done = true;
                    return None;
                }
                Some(Err(err)) => return self.fail(err),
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
                                return self.fail(mcap::McapError::Io(e));
                            }
                        }
                    };
                    self.bytes_read += got as u64;
                    self.reader.notify_read(got);
                }
                LinearReadEvent::Record { opcode, data } => {
                    return match mcap::parse_record(opcode, data) {
                        Ok(record) => Some(Ok(record.into_owned())),
                        Err(err) => self.fail(err),
                    };
                }
            }
        }
    }
}
