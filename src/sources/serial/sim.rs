//! The device simulator's core: turns voltage waveforms into the frames a board would send,
//! optionally corrupting some of them, and keeps an exact account of what it did.
//!
//! Sans-I/O like the decoder: it appends bytes to a buffer; pacing and the port belong to
//! the caller (`wormtouch device-sim`). The account ([`SimReport`]) is what tests compare
//! with the reader's statistics, so it is computed from the corruption plan itself, not by
//! decoding the output.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;

use super::packet::{
    CRC_LEN, ChannelDesc, DeviceInfoPacket, EndPacket, HEADER_LEN, MAX_PACKET_LEN, MarkerPacket,
    Packet, SamplesPacket, end_reason, marker_code,
};
use crate::sources::TraceKind;

/// Largest number of corrupted sequence numbers listed in the report.
pub const MAX_LISTED_SEQS: usize = 10_000;

/// How the simulated board samples and misbehaves.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// Sample interval, ns (10 kHz: 100 000).
    pub dt_ns: u32,
    /// Samples per channel in each samples packet.
    pub samples_per_packet: usize,
    /// Volts per ADC count of each channel (±10 V over i16: 10/32768).
    pub volts_per_count: f32,
    /// Probability that a frame gets one byte replaced by another non-zero byte.
    pub corrupt_rate: f64,
    /// Probability, per frame, of a burst of random non-zero bytes and a delimiter after
    /// it (line noise between frames).
    pub garbage_rate: f64,
    /// Standard deviation of Gaussian noise added to the photodiode, V.
    pub noise_v: f64,
    /// Seed of the corruption and noise generator.
    pub seed: u64,
    /// A device-info packet every this many samples packets.
    pub info_every: u32,
    /// Device clock at the first sample, ns.
    pub clock_start_ns: u64,
    /// Device name sent in device-info packets.
    pub name: String,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            dt_ns: 100_000,
            samples_per_packet: 100,
            volts_per_count: 10.0 / 32768.0,
            corrupt_rate: 0.0,
            garbage_rate: 0.0,
            noise_v: 0.0,
            seed: 1,
            info_every: 100,
            clock_start_ns: 0,
            name: "wormtouch device-sim".into(),
        }
    }
}

/// A simulator setting out of range.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("device simulator: `{field}` must be {expected}, found {found}")]
pub struct SimConfigError {
    /// The setting.
    pub field: &'static str,
    /// What it must be.
    pub expected: String,
    /// What it was.
    pub found: String,
}

/// What the simulator sent and what it broke.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SimReport {
    /// Frames sent (all kinds, including corrupted ones; not counting garbage bursts).
    pub frames_sent: u64,
    /// Samples packets sent.
    pub sample_packets_sent: u64,
    /// Samples per channel sent (including those in corrupted packets).
    pub samples_sent: u64,
    /// Markers sent.
    pub markers_sent: u64,
    /// End-of-session packets sent (corrupted ones included).
    pub end_packets_sent: u64,
    /// Frames corrupted (one byte replaced each).
    pub corrupted_frames: u64,
    /// Samples packets among them.
    pub corrupted_sample_packets: u64,
    /// Samples per channel in corrupted packets.
    pub corrupted_samples: u64,
    /// Bursts of line noise inserted between frames.
    pub garbage_bursts: u64,
    /// Runs of consecutive bad frames (corrupted frames or bursts) that a good frame
    /// follows: the resynchronizations a reader should count.
    pub expected_resyncs: u64,
    /// Sequence gaps a reader should count: runs of consecutive corrupted frames followed
    /// by a good one.
    pub expected_gaps: u64,
    /// Sequence numbers of the corrupted frames (the first `MAX_LISTED_SEQS`).
    pub corrupted_seqs: Vec<u32>,
    /// Device time of the first sample, ns.
    pub first_t0_ns: Option<u64>,
    /// Device time after the last sample, ns.
    pub end_t_ns: u64,
    /// Bytes written, including the start delimiter.
    pub bytes: u64,
    /// Reboots ([`Simulator::reboot`]): the clock and the sequence restarted.
    pub reboots: u64,
}

/// The simulated board.
#[derive(Debug)]
pub struct Simulator {
    cfg: SimConfig,
    rng: ChaCha8Rng,
    noise: Option<Normal<f64>>,
    seq: u32,
    t_ns: u64,
    pending_cmd: Vec<f64>,
    pending_pd: Vec<f64>,
    bad_run: bool,
    corrupt_run: bool,
    started: bool,
    /// `report.samples_sent` at the last reboot: the end packet counts from there, as a
    /// rebooted board has forgotten what it sent before.
    samples_at_boot: u64,
    report: SimReport,
}

impl Simulator {
    /// Most samples per channel in one packet of this simulator's two channels.
    pub const MAX_SAMPLES_PER_PACKET: usize = (MAX_PACKET_LEN - HEADER_LEN - CRC_LEN - 8 - 16) / 4;

    /// A board with this configuration; nothing is sent until [`Simulator::start`].
    /// Refuses a packet size that does not fit a frame, or rates outside 0..=1.
    pub fn new(cfg: SimConfig) -> Result<Simulator, SimConfigError> {
        if cfg.samples_per_packet == 0 || cfg.samples_per_packet > Self::MAX_SAMPLES_PER_PACKET {
            return Err(SimConfigError {
                field: "samples_per_packet",
                expected: format!("1..={}", Self::MAX_SAMPLES_PER_PACKET),
                found: cfg.samples_per_packet.to_string(),
            });
        }
        for (field, rate) in [
            ("corrupt_rate", cfg.corrupt_rate),
            ("garbage_rate", cfg.garbage_rate),
        ] {
            if !(0.0..=1.0).contains(&rate) {
                return Err(SimConfigError {
                    field,
                    expected: "a probability in 0..=1".into(),
                    found: rate.to_string(),
                });
            }
        }
        if cfg.dt_ns == 0
            || !(cfg.noise_v >= 0.0 && cfg.noise_v.is_finite())
            || !(cfg.volts_per_count > 0.0 && cfg.volts_per_count.is_finite())
        {
            return Err(SimConfigError {
                field: "dt_ns, noise_v or volts_per_count",
                expected: "positive and finite (noise may be 0)".into(),
                found: format!(
                    "{} ns, {} V, {} V/count",
                    cfg.dt_ns, cfg.noise_v, cfg.volts_per_count
                ),
            });
        }
        let noise = (cfg.noise_v > 0.0)
            .then(|| Normal::new(0.0, cfg.noise_v).ok())
            .flatten();
        Ok(Simulator {
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            noise,
            seq: 0,
            t_ns: cfg.clock_start_ns,
            pending_cmd: Vec::new(),
            pending_pd: Vec::new(),
            bad_run: false,
            corrupt_run: false,
            started: false,
            samples_at_boot: 0,
            report: SimReport::default(),
            cfg,
        })
    }

    /// What has been sent so far.
    pub fn report(&self) -> &SimReport {
        &self.report
    }

    /// Device time of the next sample, ns.
    pub fn device_time_ns(&self) -> u64 {
        self.t_ns
    }

    /// The boot: a lone delimiter (so a reader starts in sync) and a device-info packet.
    pub fn start(&mut self, out: &mut Vec<u8>) {
        if !self.started {
            self.started = true;
            out.push(0);
            self.report.bytes += 1;
            self.emit_info(out);
        }
    }

    /// The board reboots (a reset, or power lost with the USB cable): samples queued and
    /// not yet sent are lost, the clock restarts at the configured start, the sequence at
    /// 0, and the next bytes are a fresh boot (delimiter, device info). Its end-of-session
    /// count then covers only what it sent since.
    pub fn reboot(&mut self) {
        self.pending_cmd.clear();
        self.pending_pd.clear();
        self.seq = 0;
        self.t_ns = self.cfg.clock_start_ns;
        self.started = false;
        self.samples_at_boot = self.report.samples_sent;
        self.report.reboots += 1;
    }

    /// Queues samples (command and photodiode, V); full packets are appended to `out`.
    pub fn push_samples(&mut self, command_v: &[f64], photodiode_v: &[f64], out: &mut Vec<u8>) {
        self.start(out);
        for (&c, &p) in command_v.iter().zip(photodiode_v) {
            self.pending_cmd.push(c);
            let noise = self.noise.map_or(0.0, |n| n.sample(&mut self.rng));
            self.pending_pd.push(p + noise);
            if self.pending_cmd.len() == self.cfg.samples_per_packet {
                self.emit_samples(out);
            }
        }
    }

    /// Sends the samples queued so far as a (short) packet.
    pub fn flush_samples(&mut self, out: &mut Vec<u8>) {
        if !self.pending_cmd.is_empty() {
            self.emit_samples(out);
        }
    }

    /// Sends a marker at the device time of the next sample (queued samples go first).
    pub fn marker(&mut self, code: u16, sweep: u16, out: &mut Vec<u8>) {
        self.start(out);
        self.flush_samples(out);
        let packet = Packet::Marker(MarkerPacket {
            seq: self.seq,
            t_ns: self.t_ns,
            code,
            sweep,
            value: 0,
        });
        self.report.markers_sent += 1;
        self.emit(&packet, 0, out);
    }

    /// Marks the start of sweep `sweep` (from 0).
    pub fn sweep_start(&mut self, sweep: u16, out: &mut Vec<u8>) {
        self.marker(marker_code::SWEEP_START, sweep, out);
    }

    /// Marks the end of sweep `sweep` (from 0).
    pub fn sweep_end(&mut self, sweep: u16, out: &mut Vec<u8>) {
        self.marker(marker_code::SWEEP_END, sweep, out);
    }

    /// Ends the session: queued samples go first, then an end-of-session packet saying
    /// how many samples were sent. Returns whether that packet left intact (not picked
    /// for corruption), so a caller on a lossy line can send another. No line noise
    /// follows it: a receiver stops reading at the first intact one.
    pub fn end_session(&mut self, out: &mut Vec<u8>) -> bool {
        self.start(out);
        self.flush_samples(out);
        let packet = Packet::End(EndPacket {
            seq: self.seq,
            t_ns: self.t_ns,
            samples_sent: self.report.samples_sent - self.samples_at_boot,
            reason: end_reason::PROTOCOL_FINISHED,
        });
        self.report.end_packets_sent += 1;
        let corrupted = self.report.corrupted_frames;
        self.emit_with(&packet, 0, false, out);
        self.report.corrupted_frames == corrupted
    }

    fn quantize(&self, v: f64) -> i16 {
        let counts = (v / f64::from(self.cfg.volts_per_count)).round();
        counts.clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
    }

    fn emit_samples(&mut self, out: &mut Vec<u8>) {
        let n = self.pending_cmd.len();
        let mut counts = Vec::with_capacity(2 * n);
        for k in 0..n {
            counts.push(self.quantize(self.pending_cmd[k]));
            counts.push(self.quantize(self.pending_pd[k]));
        }
        self.pending_cmd.clear();
        self.pending_pd.clear();
        let scale = self.cfg.volts_per_count;
        let packet = Packet::Samples(SamplesPacket {
            seq: self.seq,
            t0_ns: self.t_ns,
            dt_ns: self.cfg.dt_ns,
            channels: vec![
                ChannelDesc {
                    kind: TraceKind::Command,
                    scale_per_count: scale,
                },
                ChannelDesc {
                    kind: TraceKind::Photodiode,
                    scale_per_count: scale,
                },
            ],
            counts,
        });
        self.report.first_t0_ns.get_or_insert(self.t_ns);
        self.t_ns += n as u64 * u64::from(self.cfg.dt_ns);
        self.report.end_t_ns = self.t_ns;
        self.report.sample_packets_sent += 1;
        self.report.samples_sent += n as u64;
        self.emit(&packet, n as u64, out);
        if self.cfg.info_every > 0
            && self
                .report
                .sample_packets_sent
                .is_multiple_of(u64::from(self.cfg.info_every))
        {
            self.emit_info(out);
        }
    }

    fn emit_info(&mut self, out: &mut Vec<u8>) {
        let packet = Packet::DeviceInfo(DeviceInfoPacket {
            seq: self.seq,
            t_ns: self.t_ns,
            sample_interval_ns: self.cfg.dt_ns,
            samples_per_packet: self.cfg.samples_per_packet as u16,
            channel_count: 2,
            name: self.cfg.name.chars().take(32).collect(),
        });
        self.emit(&packet, 0, out);
    }

    fn emit(&mut self, packet: &Packet, samples: u64, out: &mut Vec<u8>) {
        self.emit_with(packet, samples, true, out);
    }

    fn emit_with(&mut self, packet: &Packet, samples: u64, noise: bool, out: &mut Vec<u8>) {
        let start = out.len();
        // Packets built here are within the limits by construction (`Simulator::new`
        // checked samples_per_packet); were one not, it is skipped rather than a panic.
        if packet.write_frame(out).is_err() {
            out.truncate(start);
            return;
        }
        self.seq = self.seq.wrapping_add(1);
        self.report.frames_sent += 1;
        let corrupt =
            self.cfg.corrupt_rate > 0.0 && self.rng.random_bool(self.cfg.corrupt_rate.min(1.0));
        if corrupt {
            // Replace one byte of the encoded frame (never its delimiter) with a different
            // non-zero byte, so the frame keeps its boundaries and fails its CRC or COBS.
            let len = out.len() - start - 1;
            let at = start + self.rng.random_range(0..len);
            let old = out[at];
            let mut new = old;
            while new == old || new == 0 {
                new = self.rng.random();
            }
            out[at] = new;
            self.report.corrupted_frames += 1;
            if samples > 0 {
                self.report.corrupted_sample_packets += 1;
                self.report.corrupted_samples += samples;
            }
            if self.report.corrupted_seqs.len() < MAX_LISTED_SEQS {
                self.report.corrupted_seqs.push(packet.seq());
            }
            self.bad_run = true;
            self.corrupt_run = true;
        } else {
            if self.bad_run {
                self.report.expected_resyncs += 1;
            }
            if self.corrupt_run {
                self.report.expected_gaps += 1;
            }
            self.bad_run = false;
            self.corrupt_run = false;
        }
        if noise
            && self.cfg.garbage_rate > 0.0
            && self.rng.random_bool(self.cfg.garbage_rate.min(1.0))
        {
            let n = self.rng.random_range(1..=16);
            for _ in 0..n {
                out.push(self.rng.random_range(1..=255u8));
            }
            out.push(0);
            self.report.garbage_bursts += 1;
            self.bad_run = true;
        }
        self.report.bytes += (out.len() - start) as u64;
    }
}
