//! From packets to a sample stream: sequence tracking, device-time stamps, SI units.
//!
//! [`StreamDecoder`] wraps the [`FrameDecoder`] and follows the packets' sequence numbers
//! and device clock. A jump in the sequence is a gap (packets lost on the line); the
//! samples lost in it are measured on the device clock, so the count is right even when
//! markers or device-info packets were lost too. Samples are stamped with device time,
//! never with arrival time.

use serde::Serialize;

use super::decoder::{Decoded, DecoderStats, FrameDecoder};
use super::packet::{
    DeviceInfoPacket, EndPacket, MarkerPacket, Packet, SamplesPacket, marker_code,
};
use crate::sources::TraceKind;

/// One channel of a [`SampleBlock`], in SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelBlock {
    /// What the channel measures.
    pub kind: TraceKind,
    /// Values in SI units (V for command and photodiode, A for current).
    pub values: Vec<f64>,
}

/// Consecutive samples of all channels from one packet.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleBlock {
    /// Sequence number of the packet.
    pub seq: u32,
    /// Device time of the first sample, ns.
    pub t0_ns: u64,
    /// Time between samples, ns.
    pub dt_ns: u64,
    /// The channels.
    pub channels: Vec<ChannelBlock>,
}

impl SampleBlock {
    /// Samples per channel.
    pub fn len(&self) -> usize {
        self.channels.first().map_or(0, |c| c.values.len())
    }
    /// True when the block holds no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The first channel of a kind.
    pub fn channel(&self, kind: TraceKind) -> Option<&[f64]> {
        self.channels
            .iter()
            .find(|c| c.kind == kind)
            .map(|c| c.values.as_slice())
    }
    /// Builds a block from a samples packet.
    pub fn from_packet(p: &SamplesPacket) -> SampleBlock {
        SampleBlock {
            seq: p.seq,
            t0_ns: p.t0_ns,
            dt_ns: u64::from(p.dt_ns),
            channels: (0..p.channels.len())
                .map(|c| ChannelBlock {
                    kind: p.channels[c].kind,
                    values: p.channel_values(c),
                })
                .collect(),
        }
    }
}

/// What the stream produced.
#[derive(Debug, Clone, PartialEq)]
pub enum StreamEvent {
    /// A block of samples.
    Samples(SampleBlock),
    /// A marker.
    Marker(MarkerPacket),
    /// Device information.
    DeviceInfo(DeviceInfoPacket),
    /// The board's end of session (its last packet).
    End(EndPacket),
}

/// Counters of the stream: the frame layer's plus sequence and clock tracking.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct StreamStats {
    /// Frame-layer counters.
    #[serde(flatten)]
    pub frame: DecoderStats,
    /// Sample packets decoded.
    pub sample_packets: u64,
    /// Samples per channel decoded.
    pub samples: u64,
    /// Markers decoded.
    pub markers: u64,
    /// Jumps in the sequence numbers.
    pub gaps: u64,
    /// Packets missing in those jumps.
    pub lost_packets: u64,
    /// Samples per channel missing on the device clock (packets lost on the line).
    pub lost_samples: u64,
    /// Times the sequence number repeated or went backwards (device reset).
    pub device_resets: u64,
    /// Times the device clock went backwards (a board that rebooted) and its samples were
    /// re-aligned onto the session's time line, after the samples before them.
    pub clock_realignments: u64,
    /// Samples per channel of `lost_samples` that were measured on the host's clock, not
    /// the device's: the span a rebooted board was away, from the arrival times of the
    /// packets on either side of it (within a few ms; the device clock cannot say).
    pub estimated_lost_samples: u64,
    /// Samples per channel the board says it sent (from its end-of-session packet;
    /// `None` until one arrives). Then `samples + lost_samples == samples_sent`.
    pub samples_sent: Option<u64>,
}

/// Sequence numbers further ahead than this count as a device reset, not a gap.
const MAX_FORWARD_JUMP: u32 = 1 << 30;

/// The stream decoder: bytes in, [`StreamEvent`]s out, [`StreamStats`] kept.
///
/// Times it hands on are on the session's time line: the device clock, plus an offset
/// that is zero until the board's clock goes backwards (it rebooted). Then the offset is
/// chosen so the new samples follow the old ones after the span the board was away, as
/// measured on the host's clock, and every later time (samples, markers, the end) is
/// shifted by it: sweeps never overlap, and the span is a gap like any other.
#[derive(Debug, Default)]
pub struct StreamDecoder {
    frames: FrameDecoder,
    decoded: Vec<Decoded>,
    last_seq: Option<u32>,
    next_t0_ns: Option<u64>,
    last_dt_ns: Option<u64>,
    /// Added to the device clock to place it on the session's time line, ns.
    clock_offset_ns: i128,
    /// When the last samples packet arrived (the host's clock).
    last_arrival: Option<std::time::Instant>,
    stats: StreamStats,
}

impl StreamDecoder {
    /// A decoder at the start of a stream.
    pub fn new() -> Self {
        Self::default()
    }

    /// The counters so far.
    pub fn stats(&self) -> StreamStats {
        let mut s = self.stats.clone();
        s.frame = self.frames.stats().clone();
        s
    }

    /// Feeds a chunk of the stream that arrived now; appends completed events to `out`.
    pub fn feed(&mut self, chunk: &[u8], out: &mut Vec<StreamEvent>) {
        self.feed_at(chunk, std::time::Instant::now(), out);
    }

    /// The port was reopened: a frame cut off by the break is dropped; the sequence and
    /// the clock are followed on, so what was lost meanwhile is counted as a gap.
    pub fn restart(&mut self) {
        self.frames.restart();
    }

    /// A device time on the session's time line: a clock that went backwards (a
    /// rebooted board) is re-aligned first, from `arrived` and the arrival of the last
    /// samples packet; `own_ns` is how long the packet's own samples took to acquire
    /// (0 for a marker), since a packet leaves the board after its last sample.
    fn session_time(&mut self, device_ns: u64, own_ns: u64, arrived: std::time::Instant) -> u64 {
        let mapped = i128::from(device_ns) + self.clock_offset_ns;
        if let (Some(expected), Some(dt)) = (self.next_t0_ns, self.last_dt_ns)
            && mapped + i128::from(dt / 2) < i128::from(expected)
        {
            let away_ns = self
                .last_arrival
                .map_or(0, |at| arrived.saturating_duration_since(at).as_nanos());
            let away_ns = i128::try_from(away_ns).unwrap_or(i128::MAX) - i128::from(own_ns);
            let dt = i128::from(dt.max(1));
            let lost = ((away_ns + dt / 2) / dt).max(0);
            self.clock_offset_ns = i128::from(expected) + lost * dt - i128::from(device_ns);
            self.stats.clock_realignments += 1;
            self.stats.estimated_lost_samples += u64::try_from(lost).unwrap_or(u64::MAX);
        }
        let t = i128::from(device_ns) + self.clock_offset_ns;
        u64::try_from(t.max(0)).unwrap_or(u64::MAX)
    }

    /// Feeds a chunk of the stream that arrived at `arrived` (the host's clock, used only
    /// to re-align a rebooted board); appends completed events to `out`.
    pub fn feed_at(
        &mut self,
        chunk: &[u8],
        arrived: std::time::Instant,
        out: &mut Vec<StreamEvent>,
    ) {
        let mut decoded = std::mem::take(&mut self.decoded);
        decoded.clear();
        self.frames.feed(chunk, &mut decoded);
        for item in decoded.drain(..) {
            let Decoded::Packet(packet) = item else {
                continue;
            };
            track_seq(&mut self.stats, &mut self.last_seq, packet.seq());
            match packet {
                Packet::Samples(mut p) => {
                    let n = p.samples_per_channel() as u64;
                    let dt = u64::from(p.dt_ns);
                    p.t0_ns = self.session_time(p.t0_ns, n * dt, arrived);
                    self.last_arrival = Some(arrived);
                    if let Some(expected) = self.next_t0_ns
                        && p.t0_ns > expected
                    {
                        self.stats.lost_samples += (p.t0_ns - expected + dt / 2) / dt;
                    }
                    self.next_t0_ns = Some(p.t0_ns + n * dt);
                    self.last_dt_ns = Some(dt);
                    self.stats.sample_packets += 1;
                    self.stats.samples += n;
                    out.push(StreamEvent::Samples(SampleBlock::from_packet(&p)));
                }
                Packet::Marker(mut m) => {
                    m.t_ns = self.session_time(m.t_ns, 0, arrived);
                    self.stats.markers += 1;
                    // A sweep start is the time of the sweep's first sample: before any
                    // samples arrived, samples lost after it are counted from there.
                    if m.code == marker_code::SWEEP_START && self.next_t0_ns.is_none() {
                        self.next_t0_ns = Some(m.t_ns);
                    }
                    out.push(StreamEvent::Marker(m));
                }
                Packet::DeviceInfo(d) => out.push(StreamEvent::DeviceInfo(d)),
                Packet::End(mut e) => {
                    e.t_ns = self.session_time(e.t_ns, 0, arrived);
                    end_session(&mut self.stats, self.next_t0_ns, self.last_dt_ns, &e);
                    out.push(StreamEvent::End(e));
                }
            }
        }
        self.decoded = decoded;
    }
}

/// The board's end of session: the samples lost after the last one received (on the
/// device clock, from `next_t0_ns` up to the end packet's time) are counted, and any the
/// clock cannot place (lost before the first packet received) from the board's own count,
/// so that `samples + lost_samples == samples_sent`.
fn end_session(
    stats: &mut StreamStats,
    next_t0_ns: Option<u64>,
    last_dt_ns: Option<u64>,
    e: &EndPacket,
) {
    if let (Some(next), Some(dt)) = (next_t0_ns, last_dt_ns)
        && e.t_ns > next
    {
        stats.lost_samples += (e.t_ns - next + dt / 2) / dt;
    }
    let accounted = stats.samples + stats.lost_samples;
    if e.samples_sent > accounted {
        stats.lost_samples += e.samples_sent - accounted;
    }
    stats.samples_sent = Some(e.samples_sent);
}

fn track_seq(stats: &mut StreamStats, last: &mut Option<u32>, seq: u32) {
    if let Some(prev) = *last {
        let ahead = seq.wrapping_sub(prev);
        if ahead == 0 || ahead > MAX_FORWARD_JUMP {
            stats.device_resets += 1;
        } else if ahead > 1 {
            stats.gaps += 1;
            stats.lost_packets += u64::from(ahead - 1);
        }
    }
    *last = Some(seq);
}
