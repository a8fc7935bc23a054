//! Errors of the MCAP session reader and writer.

use std::path::{Path, PathBuf};

/// What went wrong, without the file (see [`SessionError`] for the wrapper).
#[derive(Debug, thiserror::Error)]
pub enum SessionErrorKind {
    /// The file could not be opened, read, written or synced.
    #[error("{what}: {source}")]
    Io {
        /// What was being done.
        what: &'static str,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The file does not start with the MCAP magic.
    #[error("not an MCAP file: starts with {found} (expected 89 4d 43 41 50 30 0d 0a)")]
    NotMcap {
        /// The first bytes, hex.
        found: String,
    },
    /// The MCAP structure is broken before any sample could be read.
    #[error("MCAP record ending at or before byte {offset}: {source}")]
    Record {
        /// Bytes of the file read when the error was found.
        offset: u64,
        /// The MCAP library's diagnosis.
        #[source]
        source: mcap::McapError,
    },
    /// A chunk record that failed the checks made before its records are parsed (header,
    /// declared sizes, decompression, CRC, the framing of its records).
    #[error("MCAP {0}")]
    Chunk(super::chunk::ChunkError),
    /// A message payload does not decode as its protobuf schema.
    #[error(
        "topic {topic}, message {sequence} (log time {log_time_ns} ns): bad {schema} payload: {source}"
    )]
    Decode {
        /// Topic of the message.
        topic: String,
        /// Its sequence number.
        sequence: u32,
        /// Its log time, ns.
        log_time_ns: u64,
        /// The schema it was decoded as.
        schema: &'static str,
        /// The protobuf error.
        #[source]
        source: prost::DecodeError,
    },
    /// A sample block that cannot be placed on the time axis.
    #[error("topic {topic}, message {sequence}: {what}")]
    BadBlock {
        /// Topic of the message.
        topic: String,
        /// Its sequence number.
        sequence: u32,
        /// What is wrong (zero interval, time overflow, non-finite sample, ...).
        what: String,
    },
    /// A wormtouch channel whose schema is not the one wormtouch wrote.
    #[error("topic {topic}: {what}")]
    BadSchema {
        /// Topic of the channel.
        topic: String,
        /// What differs.
        what: String,
    },
    /// A metadata value that does not parse.
    #[error("metadata {record}, key {key}: expected {expected}, found {found:?}")]
    BadMetadata {
        /// Metadata record name.
        record: String,
        /// Key.
        key: String,
        /// What was expected.
        expected: &'static str,
        /// What was found.
        found: String,
    },
    /// A valid MCAP file without any wormtouch sample topic.
    #[error(
        "no wormtouch sample topics (schema wormtouch.SampleBlock); channels found: {channels}"
    )]
    NoSampleTopics {
        /// The channels present, as `topic (schema, encoding)`.
        channels: String,
    },
    /// The writer was asked to do something the layout cannot hold.
    #[error("{0}")]
    InvalidInput(String),
    /// The MCAP library refused a write (the message carries the system's cause, e.g.
    /// `No space left on device`).
    #[error("writing MCAP: {}", with_causes(.0))]
    Write(#[source] mcap::McapError),
}

/// An error's message followed by its causes' (the MCAP library's I/O error says only
/// that a write failed; its source says why).
fn with_causes(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let more = c.to_string();
        if !text.contains(&more) {
            text.push_str(": ");
            text.push_str(&more);
        }
        cause = c.source();
    }
    text
}

/// An error reading or writing an MCAP session, naming the file.
#[derive(Debug, thiserror::Error)]
#[error("{}: {kind}", path.display())]
pub struct SessionError {
    /// The file.
    pub path: PathBuf,
    /// What went wrong.
    #[source]
    pub kind: SessionErrorKind,
}

impl SessionError {
    pub(crate) fn new(path: &Path, kind: SessionErrorKind) -> Self {
        SessionError {
            path: path.to_path_buf(),
            kind,
        }
    }
}
