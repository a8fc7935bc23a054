//! Packets of the serial protocol (`docs/serial-protocol.md`): layout, encoding, parsing.
//!
//! A packet is a 16-byte header, a payload and a CRC-32 (ISO-HDLC, the zlib/Ethernet CRC)
//! of everything before it; all fields little-endian. Parsing checks every length against
//! the bytes present before it reads, so any byte string yields a packet or a typed error.

use crate::sources::TraceKind;

/// The protocol version this code speaks (byte 0 of every packet).
pub const VERSION: u8 = 1;
/// Bytes of the common header.
pub const HEADER_LEN: usize = 16;
/// Bytes of the CRC trailer.
pub const CRC_LEN: usize = 4;
/// Largest packet (header + payload + CRC) a device may send, bytes.
pub const MAX_PACKET_LEN: usize = 1024;
/// Largest frame on the wire: a COBS-encoded packet of `MAX_PACKET_LEN` bytes, without the
/// 0x00 delimiter.
pub const MAX_FRAME_LEN: usize = super::cobs::max_encoded_len(MAX_PACKET_LEN);
/// Most channels in a samples packet.
pub const MAX_CHANNELS: usize = 8;
/// Most bytes of a device name.
pub const MAX_NAME_LEN: usize = 64;

/// Packet kind codes (byte 1).
pub mod kind {
    /// A block of samples.
    pub const SAMPLES: u8 = 1;
    /// A marker (sweep start/end, user mark).
    pub const MARKER: u8 = 2;
    /// Device information.
    pub const DEVICE_INFO: u8 = 3;
    /// End of session: the board finished streaming (its protocol ended).
    pub const END: u8 = 4;
}

/// End-of-session reason codes (end payload bytes 8-9).
pub mod end_reason {
    /// The protocol played to its end.
    pub const PROTOCOL_FINISHED: u16 = 1;
    /// Streaming was stopped on the board (a button, a host command).
    pub const STOPPED_ON_BOARD: u16 = 2;
}

/// Sample format codes (samples payload byte 1).
pub mod sample_format {
    /// Signed 16-bit little-endian counts.
    pub const I16: u8 = 1;
}

/// Marker codes.
pub mod marker_code {
    /// A sweep starts at the marker's device time.
    pub const SWEEP_START: u16 = 1;
    /// A sweep ended at the marker's device time.
    pub const SWEEP_END: u16 = 2;
    /// A mark set by the user (button on the board).
    pub const USER: u16 = 3;
}

/// The CRC of the protocol: CRC-32/ISO-HDLC (poly 0x04C11DB7 reflected, init and xor-out
/// 0xFFFFFFFF; check value of "123456789" is 0xCBF43926), as zlib's `crc32` — the CRC
/// MCAP uses too, so one crate (`crc32fast`) computes both.
pub fn crc32(bytes: &[u8]) -> u32 {
    crc32fast::hash(bytes)
}

/// Channel kind codes of a channel descriptor, mapped to [`TraceKind`].
pub fn channel_kind_code(kind: TraceKind) -> u8 {
    match kind {
        TraceKind::Other => 0,
        TraceKind::Command => 1,
        TraceKind::Photodiode => 2,
        TraceKind::Current => 3,
        TraceKind::Voltage => 4,
        TraceKind::Force => 5,
    }
}

/// The [`TraceKind`] of a channel kind code (unknown codes are `Other`).
pub fn channel_kind_from_code(code: u8) -> TraceKind {
    match code {
        1 => TraceKind::Command,
        2 => TraceKind::Photodiode,
        3 => TraceKind::Current,
        4 => TraceKind::Voltage,
        5 => TraceKind::Force,
        _ => TraceKind::Other,
    }
}

/// One channel of a samples packet: what it measures and its scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelDesc {
    /// What the channel measures.
    pub kind: TraceKind,
    /// SI units (V or A) per ADC count.
    pub scale_per_count: f32,
}

/// A block of consecutive samples of all channels, stamped with the device clock.
#[derive(Debug, Clone, PartialEq)]
pub struct SamplesPacket {
    /// Packet sequence number.
    pub seq: u32,
    /// Device time of the first sample, ns.
    pub t0_ns: u64,
    /// Time between samples, ns.
    pub dt_ns: u32,
    /// The channels, in the order of the interleaved counts.
    pub channels: Vec<ChannelDesc>,
    /// Counts, interleaved: sample 0 of every channel, then sample 1, ...
    pub counts: Vec<i16>,
}

impl SamplesPacket {
    /// Samples per channel.
    pub fn samples_per_channel(&self) -> usize {
        self.counts.len() / self.channels.len().max(1)
    }
    /// Channel `c` in SI units (count × scale).
    pub fn channel_values(&self, c: usize) -> Vec<f64> {
        let n = self.channels.len();
        let scale = f64::from(self.channels[c].scale_per_count);
        self.counts
            .iter()
            .skip(c)
            .step_by(n)
            .map(|&count| f64::from(count) * scale)
            .collect()
    }
}

/// A marker: an event on the device clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MarkerPacket {
    /// Packet sequence number.
    pub seq: u32,
    /// Device time of the event, ns.
    pub t_ns: u64,
    /// What happened (see [`marker_code`]).
    pub code: u16,
    /// Sweep index from 0 (sweep markers), else 0.
    pub sweep: u16,
    /// Free value (reserved, 0).
    pub value: i32,
}

/// What the device says about itself (sent at start and about once a second).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeviceInfoPacket {
    /// Packet sequence number.
    pub seq: u32,
    /// Device time when sent, ns.
    pub t_ns: u64,
    /// Nominal sample interval, ns.
    pub sample_interval_ns: u32,
    /// Samples per channel in each samples packet.
    pub samples_per_packet: u16,
    /// Number of channels.
    pub channel_count: u8,
    /// Device and firmware name, UTF-8.
    pub name: String,
}

/// The board's last packet: streaming is over, and how many samples it sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EndPacket {
    /// Packet sequence number.
    pub seq: u32,
    /// Device time just after the last sample sent, ns.
    pub t_ns: u64,
    /// Samples per channel in all samples packets sent since streaming started.
    pub samples_sent: u64,
    /// Why streaming ended (see [`end_reason`]).
    pub reason: u16,
}

/// A decoded packet.
#[derive(Debug, Clone, PartialEq)]
pub enum Packet {
    /// A block of samples.
    Samples(SamplesPacket),
    /// A marker.
    Marker(MarkerPacket),
    /// Device information.
    DeviceInfo(DeviceInfoPacket),
    /// End of session.
    End(EndPacket),
}

impl Packet {
    /// The packet's sequence number.
    pub fn seq(&self) -> u32 {
        match self {
            Packet::Samples(p) => p.seq,
            Packet::Marker(p) => p.seq,
            Packet::DeviceInfo(p) => p.seq,
            Packet::End(p) => p.seq,
        }
    }
}

/// Why bytes are not a valid packet or frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameError {
    /// Not valid COBS.
    #[error(transparent)]
    Cobs(#[from] super::cobs::CobsError),
    /// Longer than the largest frame.
    #[error("frame longer than the {max}-byte maximum")]
    Oversize {
        /// The maximum, bytes.
        max: usize,
    },
    /// Shorter than header plus CRC.
    #[error("packet of {found} bytes is shorter than the {min}-byte minimum")]
    TooShort {
        /// Bytes present.
        found: usize,
        /// Bytes needed.
        min: usize,
    },
    /// The CRC trailer does not match the bytes.
    #[error("CRC mismatch: stored {stored:#010x}, computed {computed:#010x}")]
    Crc {
        /// CRC in the trailer.
        stored: u32,
        /// CRC of the bytes.
        computed: u32,
    },
    /// A protocol version this code does not speak.
    #[error("unsupported protocol version {found} at byte 0 (expected {VERSION})")]
    Version {
        /// The version byte.
        found: u8,
    },
    /// An unknown packet kind.
    #[error("unknown packet kind {found} at byte 1")]
    Kind {
        /// The kind byte.
        found: u8,
    },
    /// The header's payload length disagrees with the packet's size.
    #[error("header claims {claimed} payload bytes at bytes 2-3, packet holds {found}")]
    PayloadLength {
        /// Bytes the header claims.
        claimed: usize,
        /// Bytes present.
        found: usize,
    },
    /// A payload field out of range.
    #[error(
        "{packet} payload: field `{field}` at payload byte {offset}: expected {expected}, found {found}"
    )]
    Field {
        /// The packet kind.
        packet: &'static str,
        /// The field.
        field: &'static str,
        /// Its offset in the payload.
        offset: usize,
        /// What was expected.
        expected: String,
        /// What was found.
        found: String,
    },
}

fn field_err(
    packet: &'static str,
    field: &'static str,
    offset: usize,
    expected: impl Into<String>,
    found: impl ToString,
) -> FrameError {
    FrameError::Field {
        packet,
        field,
        offset,
        expected: expected.into(),
        found: found.to_string(),
    }
}

fn put_header(out: &mut Vec<u8>, kind: u8, payload_len: usize, seq: u32, t_ns: u64) {
    out.push(VERSION);
    out.push(kind);
    out.extend_from_slice(&(payload_len as u16).to_le_bytes());
    out.extend_from_slice(&seq.to_le_bytes());
    out.extend_from_slice(&t_ns.to_le_bytes());
}

/// Error for a packet too large to encode.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what}: {found} (at most {max})")]
pub struct EncodeError {
    /// What is too large.
    pub what: &'static str,
    /// The size found.
    pub found: usize,
    /// The largest allowed.
    pub max: usize,
}

impl Packet {
    /// Appends the packet's bytes (header, payload, CRC; not yet COBS-encoded) to `out`.
    pub fn write_raw(&self, out: &mut Vec<u8>) -> Result<(), EncodeError> {
        let start = out.len();
        match self {
            Packet::Samples(p) => {
                let c = p.channels.len();
                if c == 0 || c > MAX_CHANNELS {
                    return Err(EncodeError {
                        what: "channel count",
                        found: c,
                        max: MAX_CHANNELS,
                    });
                }
                let spc = p.counts.len() / c;
                let payload = 8 + 8 * c + 2 * p.counts.len();
                let max_payload = MAX_PACKET_LEN - HEADER_LEN - CRC_LEN;
                if payload > max_payload || p.counts.len() % c != 0 {
                    return Err(EncodeError {
                        what: "samples payload bytes",
                        found: payload,
                        max: max_payload,
                    });
                }
                put_header(out, kind::SAMPLES, payload, p.seq, p.t0_ns);
                out.push(c as u8);
                out.push(sample_format::I16);
                out.extend_from_slice(&(spc as u16).to_le_bytes());
                out.extend_from_slice(&p.dt_ns.to_le_bytes());
                for ch in &p.channels {
                    out.push(channel_kind_code(ch.kind));
                    out.extend_from_slice(&[0, 0, 0]);
                    out.extend_from_slice(&ch.scale_per_count.to_le_bytes());
                }
                for &count in &p.counts {
                    out.extend_from_slice(&count.to_le_bytes());
                }
            }
            Packet::Marker(m) => {
                put_header(out, kind::MARKER, 8, m.seq, m.t_ns);
                out.extend_from_slice(&m.code.to_le_bytes());
                out.extend_from_slice(&m.sweep.to_le_bytes());
                out.extend_from_slice(&m.value.to_le_bytes());
            }
            Packet::DeviceInfo(d) => {
                let name = d.name.as_bytes();
                if name.len() > MAX_NAME_LEN {
                    return Err(EncodeError {
                        what: "device name bytes",
                        found: name.len(),
                        max: MAX_NAME_LEN,
                    });
                }
                put_header(out, kind::DEVICE_INFO, 8 + name.len(), d.seq, d.t_ns);
                out.extend_from_slice(&d.sample_interval_ns.to_le_bytes());
                out.extend_from_slice(&d.samples_per_packet.to_le_bytes());
                out.push(d.channel_count);
                out.push(name.len() as u8);
                out.extend_from_slice(name);
            }
            Packet::End(e) => {
                put_header(out, kind::END, 12, e.seq, e.t_ns);
                out.extend_from_slice(&e.samples_sent.to_le_bytes());
                out.extend_from_slice(&e.reason.to_le_bytes());
                out.extend_from_slice(&[0, 0]);
            }
        }
        let crc = crc32(&out[start..]);
        out.extend_from_slice(&crc.to_le_bytes());
        Ok(())
    }

    /// Appends the packet as a frame on the wire: COBS-encoded, then the 0x00 delimiter.
    pub fn write_frame(&self, out: &mut Vec<u8>) -> Result<(), EncodeError> {
        let mut raw = Vec::with_capacity(MAX_PACKET_LEN);
        self.write_raw(&mut raw)?;
        super::cobs::encode(&raw, out);
        out.push(0);
        Ok(())
    }

    /// Parses a packet from its raw bytes (COBS already removed): checks size, CRC,
    /// version, kind and every payload field.
    pub fn parse(raw: &[u8]) -> Result<Packet, FrameError> {
        let min = HEADER_LEN + CRC_LEN;
        if raw.len() < min {
            return Err(FrameError::TooShort {
                found: raw.len(),
                min,
            });
        }
        if raw.len() > MAX_PACKET_LEN {
            return Err(FrameError::Oversize {
                max: MAX_PACKET_LEN,
            });
        }
        let body_len = raw.len() - CRC_LEN;
        let stored = u32::from_le_bytes([
            raw[body_len],
            raw[body_len + 1],
            raw[body_len + 2],
            raw[body_len + 3],
        ]);
        let computed = crc32(&raw[..body_len]);
        if stored != computed {
            return Err(FrameError::Crc { stored, computed });
        }
        if raw[0] != VERSION {
            return Err(FrameError::Version { found: raw[0] });
        }
        let kind_byte = raw[1];
        let claimed = usize::from(u16::from_le_bytes([raw[2], raw[3]]));
        let payload = &raw[HEADER_LEN..body_len];
        if claimed != payload.len() {
            return Err(FrameError::PayloadLength {
                claimed,
                found: payload.len(),
            });
        }
        let seq = u32::from_le_bytes([raw[4], raw[5], raw[6], raw[7]]);
        let mut t = [0u8; 8];
        t.copy_from_slice(&raw[8..16]);
        let t_ns = u64::from_le_bytes(t);
        match kind_byte {
            kind::SAMPLES => parse_samples(seq, t_ns, payload).map(Packet::Samples),
            kind::MARKER => parse_marker(seq, t_ns, payload).map(Packet::Marker),
            kind::DEVICE_INFO => parse_info(seq, t_ns, payload).map(Packet::DeviceInfo),
            kind::END => parse_end(seq, t_ns, payload).map(Packet::End),
            found => Err(FrameError::Kind { found }),
        }
    }
}

fn le_u16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}
fn le_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn parse_samples(seq: u32, t0_ns: u64, p: &[u8]) -> Result<SamplesPacket, FrameError> {
    const WHAT: &str = "samples";
    if p.len() < 8 {
        return Err(field_err(
            WHAT,
            "header",
            0,
            "8 bytes",
            format!("{} bytes", p.len()),
        ));
    }
    let c = usize::from(p[0]);
    if c == 0 || c > MAX_CHANNELS {
        return Err(field_err(
            WHAT,
            "channel_count",
            0,
            format!("1..={MAX_CHANNELS}"),
            c,
        ));
    }
    if p[1] != sample_format::I16 {
        return Err(field_err(WHAT, "sample_format", 1, "1 (i16)", p[1]));
    }
    let spc = usize::from(le_u16(p, 2));
    if spc == 0 {
        return Err(field_err(WHAT, "samples_per_channel", 2, "at least 1", 0));
    }
    let dt_ns = le_u32(p, 4);
    if dt_ns == 0 {
        return Err(field_err(WHAT, "sample_interval_ns", 4, "at least 1", 0));
    }
    let expected = 8 + 8 * c + 2 * c * spc;
    if p.len() != expected {
        return Err(field_err(
            WHAT,
            "samples",
            8 + 8 * c,
            format!("{expected} payload bytes for {c} channels × {spc} samples"),
            format!("{} bytes", p.len()),
        ));
    }
    let mut channels = Vec::with_capacity(c);
    for k in 0..c {
        let at = 8 + 8 * k;
        let scale = f32::from_le_bytes([p[at + 4], p[at + 5], p[at + 6], p[at + 7]]);
        if !scale.is_finite() || scale == 0.0 {
            return Err(field_err(WHAT, "scale", at + 4, "finite, non-zero", scale));
        }
        channels.push(ChannelDesc {
            kind: channel_kind_from_code(p[at]),
            scale_per_count: scale,
        });
    }
    let counts = p[8 + 8 * c..]
        .chunks_exact(2)
        .map(|b| i16::from_le_bytes([b[0], b[1]]))
        .collect();
    Ok(SamplesPacket {
        seq,
        t0_ns,
        dt_ns,
        channels,
        counts,
    })
}

fn parse_marker(seq: u32, t_ns: u64, p: &[u8]) -> Result<MarkerPacket, FrameError> {
    if p.len() != 8 {
        return Err(field_err(
            "marker",
            "payload",
            0,
            "8 bytes",
            format!("{} bytes", p.len()),
        ));
    }
    Ok(MarkerPacket {
        seq,
        t_ns,
        code: le_u16(p, 0),
        sweep: le_u16(p, 2),
        value: i32::from_le_bytes([p[4], p[5], p[6], p[7]]),
    })
}

fn parse_end(seq: u32, t_ns: u64, p: &[u8]) -> Result<EndPacket, FrameError> {
    if p.len() != 12 {
        return Err(field_err(
            "end",
            "payload",
            0,
            "12 bytes",
            format!("{} bytes", p.len()),
        ));
    }
    let mut n = [0u8; 8];
    n.copy_from_slice(&p[..8]);
    Ok(EndPacket {
        seq,
        t_ns,
        samples_sent: u64::from_le_bytes(n),
        reason: le_u16(p, 8),
    })
}

fn parse_info(seq: u32, t_ns: u64, p: &[u8]) -> Result<DeviceInfoPacket, FrameError> {
    const WHAT: &str = "device-info";
    if p.len() < 8 {
        return Err(field_err(
            WHAT,
            "header",
            0,
            "8 bytes",
            format!("{} bytes", p.len()),
        ));
    }
    let name_len = usize::from(p[7]);
    if name_len > MAX_NAME_LEN || p.len() != 8 + name_len {
        return Err(field_err(
            WHAT,
            "name_len",
            7,
            format!("≤ {MAX_NAME_LEN} and {} (the bytes present)", p.len() - 8),
            name_len,
        ));
    }
    let name = std::str::from_utf8(&p[8..])
        .map_err(|e| field_err(WHAT, "name", 8 + e.valid_up_to(), "UTF-8", "invalid byte"))?
        .to_string();
    Ok(DeviceInfoPacket {
        seq,
        t_ns,
        sample_interval_ns: le_u32(p, 0),
        samples_per_packet: le_u16(p, 4),
        channel_count: p[6],
        name,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_check_value() {
        // The catalogue check value of CRC-32/ISO-HDLC.
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn every_kind_round_trips() {
        let packets = [
            Packet::Samples(SamplesPacket {
                seq: 7,
                t0_ns: 123_456_789_000,
                dt_ns: 100_000,
                channels: vec![
                    ChannelDesc {
                        kind: TraceKind::Command,
                        scale_per_count: 10.0 / 32768.0,
                    },
                    ChannelDesc {
                        kind: TraceKind::Photodiode,
                        scale_per_count: 10.0 / 32768.0,
                    },
                ],
                counts: vec![0, -1, 32767, -32768, 1370, 0],
            }),
            Packet::Marker(MarkerPacket {
                seq: u32::MAX,
                t_ns: 5,
                code: marker_code::SWEEP_START,
                sweep: 3,
                value: -2,
            }),
            Packet::DeviceInfo(DeviceInfoPacket {
                seq: 0,
                t_ns: 0,
                sample_interval_ns: 100_000,
                samples_per_packet: 100,
                channel_count: 2,
                name: "wormtouch device-sim µ".into(),
            }),
            Packet::End(EndPacket {
                seq: 1061,
                t_ns: 10_600_000_000,
                samples_sent: 106_000,
                reason: end_reason::PROTOCOL_FINISHED,
            }),
        ];
        for p in packets {
            let mut raw = Vec::new();
            p.write_raw(&mut raw).unwrap();
            assert_eq!(Packet::parse(&raw).unwrap(), p);
        }
    }

    #[test]
    fn field_errors_name_the_field() {
        let p = Packet::Marker(MarkerPacket {
            seq: 1,
            t_ns: 2,
            code: 1,
            sweep: 0,
            value: 0,
        });
        let mut raw = Vec::new();
        p.write_raw(&mut raw).unwrap();
        // Change the kind to samples and fix up the CRC: the payload no longer fits.
        raw[1] = kind::SAMPLES;
        let n = raw.len() - CRC_LEN;
        let crc = crc32(&raw[..n]).to_le_bytes();
        raw[n..].copy_from_slice(&crc);
        let err = Packet::parse(&raw).unwrap_err().to_string();
        assert!(err.contains("sample_format"), "{err}");
        raw[5] ^= 1;
        assert!(matches!(Packet::parse(&raw), Err(FrameError::Crc { .. })));
        assert!(matches!(
            Packet::parse(&raw[..10]),
            Err(FrameError::TooShort { found: 10, min: 20 })
        ));
    }
}
