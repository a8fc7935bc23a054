//! The frame decoder: a state machine fed arbitrary chunks of the byte stream.
//!
//! It collects bytes up to each 0x00 delimiter, removes the COBS encoding and parses the
//! packet. A frame that fails (bad COBS, bad CRC, bad fields, longer than
//! [`MAX_FRAME_LEN`](super::packet::MAX_FRAME_LEN)) is counted and dropped, and decoding
//! starts afresh after the next delimiter: the decoder never stops and never holds more
//! than one maximal frame. It does no I/O, so the same code serves a serial port, a
//! pseudo-terminal, a file and the tests (which split one capture at every byte position).

use serde::Serialize;

use super::cobs;
use super::packet::{FrameError, MAX_FRAME_LEN, MAX_PACKET_LEN, Packet};

/// Counters of the frame layer.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct DecoderStats {
    /// Bytes fed.
    pub bytes: u64,
    /// Valid packets decoded.
    pub frames: u64,
    /// Frames whose CRC did not match.
    pub crc_errors: u64,
    /// Frames that were not valid COBS, or whose CRC matched but whose fields did not
    /// (length, version, kind, payload fields).
    pub malformed: u64,
    /// Frames longer than the maximum, discarded up to the next delimiter.
    pub oversize: u64,
    /// Times the decoder regained lock: a valid frame after one or more bad frames.
    pub resyncs: u64,
    /// Bytes before the first delimiter that did not form a valid frame (the reader
    /// joined the stream mid-frame); not counted as errors.
    pub leading_bytes_skipped: u64,
}

impl DecoderStats {
    /// All frames dropped as bad: CRC errors, malformed and oversize.
    pub fn bad_frames(&self) -> u64 {
        self.crc_errors + self.malformed + self.oversize
    }
}

/// What one delimiter produced.
#[derive(Debug, Clone, PartialEq)]
pub enum Decoded {
    /// A valid packet.
    Packet(Packet),
    /// A frame that was dropped, and why. `offset` is the stream byte offset of its start.
    Dropped {
        /// Stream offset of the frame's first byte.
        offset: u64,
        /// Why it was dropped.
        error: FrameError,
    },
}

/// The decoder state machine. Feed it bytes with [`FrameDecoder::feed`].
#[derive(Debug)]
pub struct FrameDecoder {
    frame: Vec<u8>,
    raw: Vec<u8>,
    frame_start: u64,
    overflowed: bool,
    seen_delimiter: bool,
    out_of_lock: bool,
    stats: DecoderStats,
}

impl Default for FrameDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameDecoder {
    /// A decoder at the start of a stream.
    pub fn new() -> Self {
        FrameDecoder {
            frame: Vec::with_capacity(MAX_FRAME_LEN),
            raw: Vec::with_capacity(MAX_PACKET_LEN),
            frame_start: 0,
            overflowed: false,
            seen_delimiter: false,
            out_of_lock: false,
            stats: DecoderStats::default(),
        }
    }

    /// The byte stream starts again (the port was reopened): a frame cut off by the break
    /// is discarded, and bytes before the next delimiter count as a reader joining
    /// mid-frame, not as an error. The counters carry on.
    pub fn restart(&mut self) {
        self.frame.clear();
        self.overflowed = false;
        self.seen_delimiter = false;
        self.out_of_lock = false;
        self.frame_start = self.stats.bytes;
    }

    /// The counters so far.
    pub fn stats(&self) -> &DecoderStats {
        &self.stats
    }

    /// Feeds a chunk of the stream; appends what each delimiter in it completed to `out`.
    pub fn feed(&mut self, chunk: &[u8], out: &mut Vec<Decoded>) {
        for &byte in chunk {
            self.stats.bytes += 1;
            if byte != 0 {
                if self.frame.len() < MAX_FRAME_LEN {
                    self.frame.push(byte);
                } else {
                    self.overflowed = true;
                }
                continue;
            }
            self.end_frame(out);
            self.frame.clear();
            self.overflowed = false;
            self.frame_start = self.stats.bytes;
        }
    }

    fn end_frame(&mut self, out: &mut Vec<Decoded>) {
        let first = !self.seen_delimiter;
        self.seen_delimiter = true;
        if self.frame.is_empty() && !self.overflowed {
            return; // back-to-back delimiters carry nothing
        }
        let result = if self.overflowed {
            Err(FrameError::Oversize { max: MAX_FRAME_LEN })
        } else {
            cobs::decode(&self.frame, &mut self.raw)
                .map_err(FrameError::from)
                .and_then(|()| Packet::parse(&self.raw))
        };
        match result {
            Ok(packet) => {
                self.stats.frames += 1;
                if self.out_of_lock {
                    self.stats.resyncs += 1;
                    self.out_of_lock = false;
                }
                out.push(Decoded::Packet(packet));
            }
            Err(_) if first => {
                let skipped = self.frame.len() as u64 + u64::from(self.overflowed);
                self.stats.leading_bytes_skipped += skipped;
            }
            Err(error) => {
                match error {
                    FrameError::Crc { .. } => self.stats.crc_errors += 1,
                    FrameError::Oversize { .. } => self.stats.oversize += 1,
                    _ => self.stats.malformed += 1,
                }
                self.out_of_lock = true;
                out.push(Decoded::Dropped {
                    offset: self.frame_start,
                    error,
                });
            }
        }
    }
}
