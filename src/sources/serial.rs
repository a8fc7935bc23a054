//! The live serial stream from the rig's acquisition board (`docs/serial-protocol.md`).
//!
//! Layers, bottom up, each usable alone:
//!
//! * [`cobs`]: Consistent Overhead Byte Stuffing, the framing (0x00 ends a frame).
//! * [`packet`]: the packets (samples, marker, device info) with their CRC-32; encoding
//!   and checked parsing ([`FrameError`]).
//! * [`FrameDecoder`]: a sans-I/O state machine fed arbitrary chunks; counts CRC errors,
//!   malformed and oversize frames and resynchronizations, and never stops.
//! * [`StreamDecoder`]: sequence gaps, samples lost on the device clock, blocks in SI units
//!   stamped with device time ([`SampleBlock`]).
//! * [`read_stream`] / [`SerialPortReader`]: tokio, over a serial port or any `AsyncRead`,
//!   publishing [`LiveMessage`]s on a bounded channel (what the live TUI consumes).
//! * [`read_stream_reopening`] / [`ReconnectOptions`]: the same stream across an unplug
//!   (the port reopened by path, or by USB serial number through [`usb`]).
//! * [`Simulator`]: the board, for `wormtouch device-sim` and the tests.
//!
//! Memory is bounded everywhere: the decoder holds at most one maximal frame
//! ([`packet::MAX_FRAME_LEN`]), the channel is bounded and drops (and counts) sample blocks
//! a slow consumer cannot take.

pub mod cobs;
mod decoder;
pub mod packet;
mod port;
mod sim;
mod stream;
pub mod usb;

pub use decoder::{Decoded, DecoderStats, FrameDecoder};
pub use packet::{
    ChannelDesc, DeviceInfoPacket, EncodeError, FrameError, MarkerPacket, Packet, SamplesPacket,
};
pub use port::{
    LiveMessage, LiveStream, MAX_PENDING_MESSAGES, PortError, ReaderEnd, ReaderOptions,
    ReaderStats, ReconnectOptions, SerialPortReader, read_stream, read_stream_reopening,
};
pub use sim::{MAX_LISTED_SEQS, SimConfig, SimConfigError, SimReport, Simulator};
pub use stream::{ChannelBlock, SampleBlock, StreamDecoder, StreamEvent, StreamStats};

#[cfg(test)]
mod tests;
