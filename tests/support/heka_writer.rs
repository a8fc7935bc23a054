//! A test-only Patchmaster bundle writer, and the TRN-rig fixture it writes
//! (`tests/data/heka/trn_rig_le.dat`, `trn_rig_be.dat`, `trn_rig_truth.json`).
//!
//! The writer lays out a `DAT2` bundle as HEKA's `DataFile_v9.txt` / `FileFormat.txt`
//! describe it (summarized with sources in `shared/reference/heka-format.md` §1): a 256-byte
//! bundle header, the raw samples (`.dat` item, from byte 256), then the `.pul` and `.pgf`
//! trees, each `"Tree"` magic + level sizes + records depth-first, in one byte order. The
//! layout generation is PatchMaster v2x73 ("v9": `.pul` levels 640/144/1408/288/424, `.pgf`
//! 584/280/400/80, the amplifier state inside the series record at byte 472) — the versions
//! the lab's code was used with.
//!
//! The fixture is the lab's layout (heka-format.md §2.3–2.5): per sweep, trace 1 the probe
//! current (A), trace 2 the stimulus command's efference copy (V, after the 8-pole 2.5 kHz
//! Bessel low-pass), trace 3 the photodiode (V), 10 kHz, int16. The `.pgf` holds the
//! amplifier's holding channel (VC, −60 mV, amplifier stimulus scaling) and the stimulator's
//! DA channel in volts (0.408 V/µm, no amplifier scaling). The current is a synthetic
//! mechanoreceptor current of known shape per stimulus edge (see [`response_at`]), a leak
//! offset and Gaussian noise from fixed seeds; the truth is written beside it as JSON.
//! Every number is defined here and documented in `tests/data/README.md`.
//!
//! Nothing here uses the crate's reader: the layout is written from the format documents,
//! so that reading it back tests the reader. The one crate item used is
//! `wormtouch::rig::CommandFilter`, the filter the rig puts between DA and stimulator.

#![allow(dead_code)]

use serde_json::{Value, json};
use wormtouch::rig::CommandFilter;

/// Byte order of a written bundle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Order {
    /// Windows / Intel writers.
    Little,
    /// PowerPC Mac writers.
    Big,
}

/// A record of fixed size being filled, in one byte order.
pub struct Rec {
    bytes: Vec<u8>,
    order: Order,
}

impl Rec {
    /// A zeroed record of `size` bytes.
    pub fn new(size: usize, order: Order) -> Rec {
        Rec {
            bytes: vec![0; size],
            order,
        }
    }

    fn put(&mut self, at: usize, le: &[u8]) -> &mut Rec {
        let n = le.len();
        let dst = &mut self.bytes[at..at + n];
        dst.copy_from_slice(le);
        if self.order == Order::Big {
            dst.reverse();
        }
        self
    }

    /// A `u8` at `at`.
    pub fn u8(&mut self, at: usize, v: u8) -> &mut Rec {
        self.bytes[at] = v;
        self
    }
    /// An `i16` at `at`.
    pub fn i16(&mut self, at: usize, v: i16) -> &mut Rec {
        self.put(at, &v.to_le_bytes())
    }
    /// A `u16` at `at`.
    pub fn u16(&mut self, at: usize, v: u16) -> &mut Rec {
        self.put(at, &v.to_le_bytes())
    }
    /// An `i32` at `at`.
    pub fn i32(&mut self, at: usize, v: i32) -> &mut Rec {
        self.put(at, &v.to_le_bytes())
    }
    /// An `f64` at `at`.
    pub fn f64(&mut self, at: usize, v: f64) -> &mut Rec {
        self.put(at, &v.to_le_bytes())
    }
    /// A NUL-padded string field of `len` bytes at `at` (truncated to `len − 1` bytes).
    pub fn str(&mut self, at: usize, len: usize, s: &str) -> &mut Rec {
        let b = s.as_bytes();
        let n = b.len().min(len - 1);
        self.bytes[at..at + n].copy_from_slice(&b[..n]);
        self
    }
    /// The finished bytes.
    pub fn done(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.bytes)
    }
}

/// One record of a tree and its children.
pub struct Node {
    /// The record's bytes (exactly the level size).
    pub record: Vec<u8>,
    /// Children in order.
    pub children: Vec<Node>,
}

/// A tree sub-file: magic, level count, level sizes, records depth-first, each followed by
/// its child count (`FileFormat.txt`).
pub fn tree_bytes(order: Order, level_sizes: &[usize], root: &Node) -> Vec<u8> {
    let mut out = Vec::new();
    let mut int = |out: &mut Vec<u8>, v: i32| match order {
        Order::Little => out.extend_from_slice(&v.to_le_bytes()),
        Order::Big => out.extend_from_slice(&v.to_be_bytes()),
    };
    // The magic is the i32 0x54726565 ("Tree") in the file's byte order.
    int(&mut out, 0x5472_6565);
    int(&mut out, level_sizes.len() as i32);
    for &s in level_sizes {
        int(&mut out, s as i32);
    }
    fn walk(
        out: &mut Vec<u8>,
        node: &Node,
        level: usize,
        sizes: &[usize],
        int: &mut dyn FnMut(&mut Vec<u8>, i32),
    ) {
        assert_eq!(
            node.record.len(),
            sizes[level],
            "record size of level {level}"
        );
        out.extend_from_slice(&node.record);
        int(out, node.children.len() as i32);
        for c in &node.children {
            walk(out, c, level + 1, sizes, int);
        }
    }
    walk(&mut out, root, 0, level_sizes, &mut int);
    out
}

/// A `DAT2` bundle: the 256-byte header, then `data` (the `.dat` item, from byte 256), then
/// each `(extension, bytes)` tree in order.
pub fn bundle_bytes(
    order: Order,
    version: &str,
    time: f64,
    data: &[u8],
    trees: &[(&str, Vec<u8>)],
) -> Vec<u8> {
    let mut items = vec![(".dat", 256usize, data.len())];
    let mut at = 256 + data.len();
    for (ext, bytes) in trees {
        items.push((ext, at, bytes.len()));
        at += bytes.len();
    }
    let mut h = Rec::new(256, order);
    h.str(0, 8, "DAT2")
        .str(8, 32, version)
        .f64(40, time)
        .i32(48, items.len() as i32)
        .u8(52, u8::from(order == Order::Little));
    for (slot, (ext, start, len)) in items.iter().enumerate() {
        let base = 64 + 16 * slot;
        h.i32(base, *start as i32)
            .i32(base + 4, *len as i32)
            .str(base + 8, 8, ext);
    }
    let mut out = h.done();
    out.extend_from_slice(data);
    for (_, bytes) in trees {
        out.extend_from_slice(bytes);
    }
    out
}

// ---------------------------------------------------------------------------------------
// The TRN-rig fixture.
// ---------------------------------------------------------------------------------------

/// Sample rate of every trace, Hz.
pub const SAMPLE_RATE_HZ: f64 = 10_000.0;
/// The lab's command conversion (IdAnalysis.m stimConversionFactor), V per µm.
pub const VOLTS_PER_UM: f64 = 0.408;
/// The LPF-8 Bessel between DA and stimulator: cut-off (Hz) and poles.
pub const COMMAND_FILTER_HZ: f64 = 2500.0;
/// Poles of that filter.
pub const COMMAND_FILTER_POLES: usize = 8;
/// Mounting angle of the stimulator from vertical, degrees.
pub const MOUNTING_ANGLE_DEG: f64 = 17.0;
/// Photodiode gain along the probe's axis, V per axial µm.
pub const PD_GAIN_V_PER_AXIAL_UM: f64 = 0.2;
/// Photodiode output at rest, V.
pub const PD_OFFSET_V: f64 = 0.05;
/// int16 scaler of the current trace, A per LSB (±2.048 nA full scale).
pub const CURRENT_SCALER: f64 = 6.25e-14;
/// int16 scaler of the voltage traces, V per LSB (±10.24 V full scale, the LIH ADC).
pub const VOLTS_SCALER: f64 = 3.125e-4;
/// Gaussian noise of the current, pA (SD).
pub const CURRENT_NOISE_PA: f64 = 2.0;
/// Gaussian noise of the efference copy, V (SD).
pub const COMMAND_NOISE_V: f64 = 5e-4;
/// Gaussian noise of the photodiode, V (SD).
pub const PD_NOISE_V: f64 = 2e-3;
/// Seed of the noise generator (each trace's stream is derived from it and its indices).
pub const SEED: u64 = 0x5452_4e5f_7269_6731;
/// Holding potential of the amplifier channel, V.
pub const HOLDING_V: f64 = -0.06;

/// Response model: rise time from the edge to the peak, ms (sin² rise).
pub const RISE_MS: f64 = 2.0;
/// Largest peak (saturation) of an "on" response, pA.
pub const PEAK_MAX_PA: f64 = 60.0;
/// Edge size giving half the largest peak, µm.
pub const HALF_SIZE_UM: f64 = 3.0;
/// Off (retraction) peak as a fraction of the on peak of the same size.
pub const OFF_FRACTION: f64 = 0.5;
/// Decay τ of on responses, ms.
pub const TAU_ON_MS: f64 = 8.0;
/// Decay τ of off responses, ms.
pub const TAU_OFF_MS: f64 = 5.0;
/// Charge window from the edge, ms (the lab's 150 ms).
pub const CHARGE_WINDOW_MS: f64 = 150.0;

/// One cell (group) of the fixture.
pub struct Cell {
    /// `GrLabel`.
    pub label: &'static str,
    /// `GrText`.
    pub text: &'static str,
    /// R-series, MΩ (stored as G-series = 1/Rs).
    pub rs_mohm: f64,
    /// C-slow, pF.
    pub c_slow_pf: f64,
    /// Holding (leak) current at −60 mV, pA: the current trace's offset.
    pub holding_current_pa: f64,
    /// Scale of this cell's mechanoreceptor currents.
    pub current_scale: f64,
    /// Whether the cell passes the lab's QC (Rs < 210 MΩ, |I_hold| ≤ 10 pA).
    pub passes_qc: bool,
    /// Why not.
    pub qc_reasons: &'static [&'static str],
}

/// The cells: one that passes QC, one that fails it.
pub const CELLS: [Cell; 2] = [
    Cell {
        label: "TRN1",
        text: "synthetic TRN: passes QC (Rs 150 MOhm, holding current -4 pA)",
        rs_mohm: 150.0,
        c_slow_pf: 0.85,
        holding_current_pa: -4.0,
        current_scale: 1.0,
        passes_qc: true,
        qc_reasons: &[],
    },
    Cell {
        label: "TRN2",
        text: "synthetic TRN: fails QC (Rs 300 MOhm, holding current -40 pA)",
        rs_mohm: 300.0,
        c_slow_pf: 0.70,
        holding_current_pa: -40.0,
        current_scale: 0.7,
        passes_qc: false,
        qc_reasons: &[
            "series resistance 300 MOhm > 210 MOhm",
            "holding current -40 pA below -10 pA",
        ],
    },
];

/// Segment shape of the stimulator channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A constant level (`seClass` 0).
    Constant,
    /// The level plus the channel's sine (`seClass` 3).
    Sine,
}

/// One segment of the stimulator channel: level in sweep k = `level_um + k·delta_um`.
#[derive(Debug, Clone, Copy)]
pub struct Seg {
    /// Shape.
    pub shape: Shape,
    /// Level in the first sweep, µm.
    pub level_um: f64,
    /// Increment of the level per sweep, µm.
    pub delta_um: f64,
    /// Duration, s.
    pub duration_s: f64,
}

const fn seg(shape: Shape, level_um: f64, delta_um: f64, duration_s: f64) -> Seg {
    Seg {
        shape,
        level_um,
        delta_um,
        duration_s,
    }
}

/// One series (protocol) of every cell.
pub struct Protocol {
    /// `SeLabel` = `stEntryName`.
    pub label: &'static str,
    /// Sweeps recorded.
    pub sweeps: usize,
    /// The stimulator channel's segments.
    pub segments: &'static [Seg],
    /// Sine amplitude, µm (`chSine_Amplitude` = this × 0.408 V).
    pub sine_amplitude_um: f64,
    /// Sine period, s.
    pub sine_cycle_s: f64,
    /// Whether the cell responds (false for the photodiode calibration, probe off the worm).
    pub responds: bool,
}

use Shape::{Constant, Sine};

/// The series of each cell, in order.
pub const PROTOCOLS: [Protocol; 4] = [
    Protocol {
        label: "ProbeCalib",
        sweeps: 5,
        segments: &[
            seg(Constant, 0.0, 0.0, 0.05),
            seg(Constant, 0.0, 2.5, 0.25),
            seg(Constant, 0.0, 0.0, 0.10),
        ],
        sine_amplitude_um: 0.0,
        sine_cycle_s: 0.0,
        responds: false,
    },
    Protocol {
        label: "Steps",
        sweeps: 10,
        segments: &[
            seg(Constant, 0.0, 0.0, 0.15),
            seg(Constant, 1.0, 1.0, 0.30),
            seg(Constant, 0.0, 0.0, 0.15),
        ],
        sine_amplitude_um: 0.0,
        sine_cycle_s: 0.0,
        responds: true,
    },
    Protocol {
        label: "PrePulse",
        sweeps: 5,
        segments: &[
            seg(Constant, 0.0, 0.0, 0.10),
            seg(Constant, 5.0, 0.0, 0.25),
            seg(Constant, 6.0, 1.0, 0.20),
            seg(Constant, 5.0, 0.0, 0.15),
            seg(Constant, 0.0, 0.0, 0.10),
        ],
        sine_amplitude_um: 0.0,
        sine_cycle_s: 0.0,
        responds: true,
    },
    Protocol {
        label: "Sine",
        sweeps: 3,
        segments: &[
            seg(Constant, 0.0, 0.0, 0.10),
            seg(Sine, 3.0, 2.0, 0.30),
            seg(Constant, 0.0, 0.0, 0.20),
        ],
        sine_amplitude_um: 1.0,
        sine_cycle_s: 0.01,
        responds: true,
    },
];

/// Samples in a segment.
fn seg_samples(duration_s: f64) -> usize {
    (duration_s * SAMPLE_RATE_HZ).round() as usize
}

/// The stimulator DA output of sweep `k` (0-based), V: each segment's level, plus the
/// channel's sine `A·sin(2π t / cycle)` (t from the segment's start) in sine segments.
pub fn da_volts(p: &Protocol, k: usize) -> Vec<f64> {
    let dt = 1.0 / SAMPLE_RATE_HZ;
    let mut out = Vec::new();
    for s in p.segments {
        let level = (s.level_um + k as f64 * s.delta_um) * VOLTS_PER_UM;
        for j in 0..seg_samples(s.duration_s) {
            out.push(match s.shape {
                Shape::Constant => level,
                Shape::Sine => {
                    let t = j as f64 * dt;
                    level
                        + p.sine_amplitude_um
                            * VOLTS_PER_UM
                            * (2.0 * std::f64::consts::PI * t / p.sine_cycle_s).sin()
                }
            });
        }
    }
    out
}

/// One stimulus edge: where a segment's (base) level differs from the one before it.
#[derive(Debug, Clone, Copy)]
pub struct Edge {
    /// First sample of the new level.
    pub sample: usize,
    /// Signed size, µm (positive = deeper).
    pub size_um: f64,
    /// Level after the edge, µm.
    pub position_um: f64,
}

/// The edges of sweep `k`.
pub fn edges(p: &Protocol, k: usize) -> Vec<Edge> {
    let mut out = Vec::new();
    let mut level = 0.0;
    let mut at = 0;
    for s in p.segments {
        let next = s.level_um + k as f64 * s.delta_um;
        if (next - level).abs() > 1e-9 {
            out.push(Edge {
                sample: at,
                size_um: next - level,
                position_um: next,
            });
        }
        level = next;
        at += seg_samples(s.duration_s);
    }
    out
}

/// Peak (pA, positive = inward magnitude), decay τ (ms) of the response to `edge`.
pub fn response_params(cell: &Cell, edge: &Edge) -> (f64, f64) {
    let x = edge.size_um.abs();
    let on = PEAK_MAX_PA * x / (x + HALF_SIZE_UM) * cell.current_scale;
    if edge.size_um > 0.0 {
        (on, TAU_ON_MS)
    } else {
        (on * OFF_FRACTION, TAU_OFF_MS)
    }
}

/// The response shape, inward magnitude in pA, `s_ms` after its edge: zero before it,
/// `P·sin²(π s / 2r)` while rising (r = [`RISE_MS`]), `P·exp(−(s − r)/τ)` after the peak.
pub fn response_at(peak_pa: f64, tau_ms: f64, s_ms: f64) -> f64 {
    if s_ms <= 0.0 {
        0.0
    } else if s_ms < RISE_MS {
        let x = (std::f64::consts::FRAC_PI_2 * s_ms / RISE_MS).sin();
        peak_pa * x * x
    } else {
        peak_pa * (-(s_ms - RISE_MS) / tau_ms).exp()
    }
}

/// ∫ of [`response_at`] from the edge over `window_ms`, pA·ms (valid for window ≥ rise).
pub fn response_charge(peak_pa: f64, tau_ms: f64, window_ms: f64) -> f64 {
    peak_pa * (RISE_MS / 2.0 + tau_ms * (1.0 - (-(window_ms - RISE_MS) / tau_ms).exp()))
}

/// The splitmix64 output function (a bijection of u64 with full avalanche).
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A splitmix64 stream with Box–Muller normals (no crate: the bytes must not change
/// with a dependency's version).
struct Noise {
    state: u64,
    spare: Option<f64>,
}

impl Noise {
    /// The stream of `parts` (cell, series, sweep, trace): the seed and each part pass
    /// through the splitmix64 finalizer, so that streams of neighbouring indices are
    /// unrelated (a linear mix would make them shifted copies of one another).
    fn new(parts: &[u64]) -> Noise {
        let mut state = mix(SEED);
        for &p in parts {
            state = mix(state ^ mix(p.wrapping_add(1)));
        }
        Noise { state, spare: None }
    }

    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        mix(self.state)
    }

    fn uniform(&mut self) -> f64 {
        // (0, 1]: never 0, so the log below is finite.
        ((self.next_u64() >> 11) + 1) as f64 / (1u64 << 53) as f64
    }

    fn normal(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let r = (-2.0 * self.uniform().ln()).sqrt();
        let a = 2.0 * std::f64::consts::PI * self.uniform();
        self.spare = Some(r * a.sin());
        r * a.cos()
    }
}

/// int16 of `value / scaler`, rounded to nearest, clamped.
fn quantize(value: f64, scaler: f64) -> i16 {
    (value / scaler).round().clamp(-32768.0, 32767.0) as i16
}

/// The three traces of one sweep as stored (int16) — current, efference copy, photodiode.
pub fn sweep_samples(cell_index: usize, series_index: usize, k: usize) -> [Vec<i16>; 3] {
    let cell = &CELLS[cell_index];
    let p = &PROTOCOLS[series_index];
    let da = da_volts(p, k);
    let mut filter = CommandFilter::new(COMMAND_FILTER_HZ, COMMAND_FILTER_POLES, SAMPLE_RATE_HZ)
        .expect("the rig filter");
    let command = filter.filter(&da);
    let cos = MOUNTING_ANGLE_DEG.to_radians().cos();
    let es = edges(p, k);
    let dt_ms = 1e3 / SAMPLE_RATE_HZ;
    let ids = |t: u64| [cell_index as u64, series_index as u64, k as u64, t];
    let mut n_i = Noise::new(&ids(1));
    let mut n_c = Noise::new(&ids(2));
    let mut n_p = Noise::new(&ids(3));
    let mut current = Vec::with_capacity(da.len());
    let mut cmd = Vec::with_capacity(da.len());
    let mut pd = Vec::with_capacity(da.len());
    for (i, &c) in command.iter().enumerate() {
        let mut inward = 0.0;
        if p.responds {
            for e in &es {
                let (peak, tau) = response_params(cell, e);
                inward += response_at(peak, tau, (i as f64 - e.sample as f64) * dt_ms);
            }
        }
        let i_pa = cell.holding_current_pa - inward + CURRENT_NOISE_PA * n_i.normal();
        current.push(quantize(i_pa * 1e-12, CURRENT_SCALER));
        cmd.push(quantize(c + COMMAND_NOISE_V * n_c.normal(), VOLTS_SCALER));
        let axial_um = c / VOLTS_PER_UM / cos;
        pd.push(quantize(
            PD_OFFSET_V + PD_GAIN_V_PER_AXIAL_UM * axial_um + PD_NOISE_V * n_p.normal(),
            VOLTS_SCALER,
        ));
    }
    [current, cmd, pd]
}

/// HEKA time (seconds, `TimeFormat.txt`: Unix + 3 663 792 000) of 2026-01-15 10:00:00 UTC.
pub const START_TIME_HEKA: f64 = 1_768_471_200.0 + 3_663_792_000.0;
/// Seconds between sweep starts.
pub const SWEEP_INTERVAL_S: f64 = 2.0;
/// The bundle's version string (parsed as a v2x73 "v9" layout by every reader).
pub const VERSION: &str = "v2x73.5, wormtouch fixture";
/// Record sizes of the `.pul` levels (v2x73).
pub const PUL_SIZES: [usize; 5] = [640, 144, 1408, 288, 424];
/// Record sizes of the `.pgf` levels (v2x73).
pub const PGF_SIZES: [usize; 4] = [584, 280, 400, 80];
/// Trace labels, units and `TrAdcChannel` of the lab's layout.
pub const TRACES: [(&str, &str, i16); 3] = [("Imon-1", "A", 0), ("Stim", "V", 1), ("PD", "V", 2)];

fn series_time(g: usize, s: usize) -> f64 {
    START_TIME_HEKA + 1000.0 * g as f64 + 60.0 * s as f64
}

/// The 400-byte amplifier state of a cell (v9: inside the series record at byte 472).
fn amp_state(order: Order, cell: &Cell) -> Vec<u8> {
    let mut r = Rec::new(400, order);
    r.str(0, 8, "EPC_v9")
        .f64(8, 5e9) // RealCurrentGain, V/A
        .f64(16, 2873.478855663455) // RealF2Bandwidth, Hz
        .f64(24, 3000.0) // F2Frequency, Hz
        .f64(32, 0.0) // RsValue (no Rs compensation)
        .f64(40, 0.0) // RsFraction
        .f64(80, cell.c_slow_pf * 1e-12) // CSlow, F
        .f64(88, 1.0 / (cell.rs_mohm * 1e6)) // GSeries, S
        .f64(112, HOLDING_V) // VHold
        .f64(120, HOLDING_V) // LastVHold
        .u8(232, 3) // AmplKind EPC10
        .u8(234, 2) // ADBoard LIH1600
        .u8(237, 1); // Mode VCMode
    r.done()
}

/// One fixture bundle in `order`.
pub fn trn_fixture(order: Order) -> Vec<u8> {
    let little = order == Order::Little;
    let mut data: Vec<u8> = Vec::new();
    let mut groups = Vec::new();
    for (g, cell) in CELLS.iter().enumerate() {
        let mut series_nodes = Vec::new();
        for (s, p) in PROTOCOLS.iter().enumerate() {
            let mut sweeps = Vec::new();
            for k in 0..p.sweeps {
                let traces = sweep_samples(g, s, k);
                let mut trace_nodes = Vec::new();
                for (t, samples) in traces.iter().enumerate() {
                    let offset = 256 + data.len();
                    for v in samples {
                        data.extend_from_slice(&if little {
                            v.to_le_bytes()
                        } else {
                            v.to_be_bytes()
                        });
                    }
                    let (label, unit, adc) = TRACES[t];
                    let scaler = if t == 0 { CURRENT_SCALER } else { VOLTS_SCALER };
                    let kind: u16 = u16::from(little) | if t == 0 { 8 } else { 0 };
                    let mut r = Rec::new(PUL_SIZES[4], order);
                    r.str(4, 32, label)
                        .i32(36, t as i32 + 1) // TrTraceID
                        .i32(40, offset as i32) // TrData
                        .i32(44, samples.len() as i32) // TrDataPoints
                        .i32(52, 1) // TrAverageCount
                        .u16(64, kind) // TrDataKind
                        .u8(68, 3) // TrRecordingMode WholeCell
                        .u8(70, 0) // TrDataFormat int16
                        .u8(71, 1) // TrDataAbscissa time
                        .f64(72, scaler) // TrDataScaler
                        .str(96, 8, unit) // TrYUnit
                        .f64(104, 1.0 / SAMPLE_RATE_HZ) // TrXInterval
                        .str(120, 8, "s") // TrXUnit
                        .f64(128, scaler * 32767.0) // TrYRange
                        .f64(
                            144,
                            if t == 0 {
                                2873.478855663455
                            } else {
                                SAMPLE_RATE_HZ / 2.0
                            },
                        )
                        .f64(176, cell.c_slow_pf * 1e-12) // TrCSlow
                        .f64(184, 1.0 / (cell.rs_mohm * 1e6)) // TrGSeries
                        .i32(216, 1) // TrLinkDAChannel
                        .u8(220, 1) // TrValidYrange
                        .u8(221, 1) // TrAdcMode analog
                        .i16(222, adc) // TrAdcChannel
                        .i32(240, t as i32 + 1) // TrSourceChannel
                        .i32(288, t as i32 + 1) // TrSelfChannel
                        .f64(408, if t == 0 { HOLDING_V } else { 0.0 }); // TrTrHolding
                    trace_nodes.push(Node {
                        record: r.done(),
                        children: Vec::new(),
                    });
                }
                let t = series_time(g, s) + SWEEP_INTERVAL_S * k as f64;
                let mut r = Rec::new(PUL_SIZES[3], order);
                r.i32(40, 1) // SwStimCount
                    .i32(44, k as i32 + 1) // SwSweepCount
                    .f64(48, t) // SwTime
                    .f64(56, t - START_TIME_HEKA) // SwTimer
                    .f64(96, 21.0); // SwTemperature
                sweeps.push(Node {
                    record: r.done(),
                    children: trace_nodes,
                });
            }
            let duration: f64 = p.segments.iter().map(|x| x.duration_s).sum();
            let mut r = Rec::new(PUL_SIZES[2], order);
            r.str(4, 32, p.label)
                .i32(116, s as i32 + 1) // SeSeriesCount
                .i32(120, p.sweeps as i32) // SeNumberSweeps
                .i32(124, 472) // SeAmplStateOffset: the state is in this record
                .f64(136, series_time(g, s)) // SeTime
                .f64(144, duration); // SePageWidth
            let mut rec = r.done();
            rec[472..872].copy_from_slice(&amp_state(order, cell));
            series_nodes.push(Node {
                record: rec,
                children: sweeps,
            });
        }
        let mut r = Rec::new(PUL_SIZES[1], order);
        r.str(4, 32, cell.label)
            .str(36, 80, cell.text)
            .i32(116, g as i32 + 1) // GrExperimentNumber
            .i32(120, g as i32 + 1); // GrGroupCount
        groups.push(Node {
            record: r.done(),
            children: series_nodes,
        });
    }
    let mut r = Rec::new(PUL_SIZES[0], order);
    r.i32(0, 9) // RoVersion
        .str(8, 32, VERSION)
        .str(
            120,
            400,
            "synthetic TRN-rig fixture, written by tests/support/heka_writer.rs",
        )
        .f64(520, START_TIME_HEKA)
        .i32(528, 8000); // RoMaxSamples
    let pul = tree_bytes(
        order,
        &PUL_SIZES,
        &Node {
            record: r.done(),
            children: groups,
        },
    );
    let pgf = tree_bytes(order, &PGF_SIZES, &pgf_root(order));
    bundle_bytes(
        order,
        VERSION,
        START_TIME_HEKA,
        &data,
        &[(".pul", pul), (".pgf", pgf)],
    )
}

/// A `.pgf` segment record.
fn segment_record(
    order: Order,
    class: u8,
    voltage: f64,
    source: i32,
    delta_v: f64,
    duration_s: f64,
) -> Vec<u8> {
    let mut r = Rec::new(PGF_SIZES[3], order);
    r.u8(4, class) // seClass
        .u8(5, 1) // seStoreKind Store
        .u8(6, 0) // seVoltageIncMode Inc
        .u8(7, 0) // seDurationIncMode Inc
        .f64(8, voltage)
        .i32(16, source) // seVoltageSource
        .f64(20, 1.0) // seDeltaVFactor
        .f64(28, delta_v) // seDeltaVIncrement
        .f64(36, duration_s)
        .f64(48, 1.0); // seDeltaTFactor
    r.done()
}

/// The `.pgf` tree: one stimulation per series, in `.pul` order (cells × protocols).
fn pgf_root(order: Order) -> Node {
    let mut stims = Vec::new();
    for _cell in &CELLS {
        for p in &PROTOCOLS {
            let mut channels = Vec::new();
            // 1: the amplifier's holding channel (VC, −60 mV, amplifier stimulus scaling).
            // 2: the stimulator DA in volts. 3: the photodiode ADC (its DA output unused, 0 V).
            for c in 0..3 {
                let segs: Vec<Node> = p
                    .segments
                    .iter()
                    .map(|s| {
                        let record = match c {
                            0 => segment_record(order, 0, 0.0, 1, 0.0, s.duration_s),
                            1 => segment_record(
                                order,
                                if s.shape == Shape::Sine { 3 } else { 0 },
                                s.level_um * VOLTS_PER_UM,
                                0,
                                s.delta_um * VOLTS_PER_UM,
                                s.duration_s,
                            ),
                            _ => segment_record(order, 0, 0.0, 0, 0.0, s.duration_s),
                        };
                        Node {
                            record,
                            children: Vec::new(),
                        }
                    })
                    .collect();
                let (label, unit, adc) = TRACES[c];
                let _ = label;
                let mut r = Rec::new(PGF_SIZES[2], order);
                r.i32(4, 1) // chLinkedChannel
                    .i32(8, 1) // chCompressionFactor
                    .str(12, 8, unit) // chYUnit
                    .i16(20, adc) // chAdcChannel
                    .u8(22, 1) // chAdcMode analog
                    .u8(23, 1) // chDoWrite
                    .u8(25, if c == 0 { 1 } else { 0 }) // chAmplMode VC / Any
                    .i16(28, [3, 0, 1][c]) // chDacChannel
                    .u8(30, 1) // chDacMode
                    .i32(32, 1) // chRelevantXSegment
                    .i32(36, 1) // chRelevantYSegment
                    .str(40, 8, "V") // chDacUnit
                    .f64(48, if c == 0 { HOLDING_V } else { 0.0 }) // chHolding
                    .u16(76, if c == 0 { 1 } else { 0 }); // chStimToDacID: UseStimScale
                if c == 1 {
                    r.f64(96, p.sine_cycle_s) // chSine_Cycle
                        .f64(104, p.sine_amplitude_um * VOLTS_PER_UM); // chSine_Amplitude
                }
                channels.push(Node {
                    record: r.done(),
                    children: segs,
                });
            }
            let mut r = Rec::new(PGF_SIZES[1], order);
            r.str(4, 32, p.label)
                .i32(100, 0) // stDataStartSegment
                .f64(104, 0.0) // stDataStartTime
                .f64(112, 1.0 / SAMPLE_RATE_HZ) // stSampleInterval
                .f64(120, SWEEP_INTERVAL_S) // stSweepInterval
                .i32(144, p.sweeps as i32) // stNumberSweeps
                .i32(152, 1) // stNumberAverages
                .i32(156, 3) // stActualAdcChannels
                .i32(160, 3) // stActualDacChannels
                .u8(165, 1); // stNoStartWait
            stims.push(Node {
                record: r.done(),
                children: channels,
            });
        }
    }
    let mut r = Rec::new(PGF_SIZES[0], order);
    r.i32(0, 9).str(8, 32, VERSION).i32(40, 8000);
    Node {
        record: r.done(),
        children: stims,
    }
}

/// The truth of the fixture, as written to `trn_rig_truth.json`: rig, noise, response
/// model, and per cell, series, sweep and stimulus the analytic response numbers.
pub fn trn_truth() -> Value {
    let dt_ms = 1e3 / SAMPLE_RATE_HZ;
    let filter = CommandFilter::new(COMMAND_FILTER_HZ, COMMAND_FILTER_POLES, SAMPLE_RATE_HZ)
        .expect("the rig filter");
    let cells: Vec<Value> = CELLS
        .iter()
        .enumerate()
        .map(|(g, cell)| {
            let series: Vec<Value> = PROTOCOLS
                .iter()
                .enumerate()
                .map(|(s, p)| {
                    let sweeps: Vec<Value> = (0..p.sweeps)
                        .map(|k| {
                            let stimuli: Vec<Value> = edges(p, k)
                                .iter()
                                .enumerate()
                                .map(|(n, e)| {
                                    let t_ms = e.sample as f64 * dt_ms;
                                    let response = p.responds.then(|| {
                                        let (peak, tau) = response_params(cell, e);
                                        json!({
                                            "peak_pa": -peak,
                                            "time_to_peak_ms": RISE_MS,
                                            "activation_t_half_ms": RISE_MS / 2.0,
                                            "tau_decay_ms": tau,
                                            "t_half_ms": tau * std::f64::consts::LN_2,
                                            "charge_pc": -response_charge(peak, tau, CHARGE_WINDOW_MS) * 1e-3,
                                            "charge_total_pc": -peak * (RISE_MS / 2.0 + tau) * 1e-3,
                                        })
                                    });
                                    json!({
                                        "stimulus": n + 1,
                                        "kind": if e.size_um > 0.0 { "on" } else { "off" },
                                        "start_ms": t_ms,
                                        "stop_ms": t_ms,
                                        "size_um": e.size_um,
                                        "position_um": e.position_um,
                                        "response": response,
                                    })
                                })
                                .collect();
                            json!({"sweep": k + 1, "stimuli": stimuli})
                        })
                        .collect();
                    let duration: f64 = p.segments.iter().map(|x| x.duration_s).sum();
                    let mut v = json!({
                        "series": s + 1,
                        "protocol": p.label,
                        "sweeps": p.sweeps,
                        "samples_per_sweep": seg_samples(duration),
                        "sweep_detail": sweeps,
                    });
                    if p.sine_amplitude_um > 0.0 {
                        v["sine_amplitude_um"] = json!(p.sine_amplitude_um);
                        v["sine_frequency_hz"] = json!(1.0 / p.sine_cycle_s);
                    }
                    if p.label == "ProbeCalib" {
                        v["calibration_steps_um"] =
                            json!((0..p.sweeps).map(|k| 2.5 * k as f64).collect::<Vec<_>>());
                    }
                    v
                })
                .collect();
            json!({
                "group": g + 1,
                "label": cell.label,
                "series_resistance_mohm": cell.rs_mohm,
                "c_slow_pf": cell.c_slow_pf,
                "holding_mv": HOLDING_V * 1e3,
                "holding_current_pa": cell.holding_current_pa,
                "current_scale": cell.current_scale,
                "passes_qc": cell.passes_qc,
                "qc_reasons": cell.qc_reasons,
                "series": series,
            })
        })
        .collect();
    json!({
        "about": "Truth of the synthetic TRN-rig Patchmaster fixture (tests/data/README.md). \
                  Currents: inward negative, pA; charge in pC over charge_window_ms from the \
                  stimulus edge; times in ms from the sweep start or from the edge.",
        "generator": "tests/support/heka_writer.rs (regenerate: WORMTOUCH_WRITE_FIXTURE=1 cargo test --release --test heka trn_fixture)",
        "files": {"little_endian": "trn_rig_le.dat", "big_endian": "trn_rig_be.dat"},
        "layout": {
            "version": VERSION,
            "pul_level_sizes": PUL_SIZES,
            "pgf_level_sizes": PGF_SIZES,
            "traces": ["current (A) Imon-1", "efference copy of the stimulus command (V) Stim, after the LPF-8", "photodiode (V) PD"],
            "pgf_channels": ["1: amplifier holding channel, VC, -60 mV, UseStimScale", "2: stimulator DA, V, no amplifier scaling", "3: photodiode ADC (DA unused, 0 V)"],
            "sample_format": "int16",
            "current_scaler_a": CURRENT_SCALER,
            "voltage_scaler_v": VOLTS_SCALER,
        },
        "sample_rate_hz": SAMPLE_RATE_HZ,
        "rig": {
            "volts_per_um": VOLTS_PER_UM,
            "command_filter_hz": COMMAND_FILTER_HZ,
            "command_filter_poles": COMMAND_FILTER_POLES,
            "command_filter_group_delay_ms": filter.group_delay_s() * 1e3,
            "command_is_filtered": true,
            "mounting_angle_deg": MOUNTING_ANGLE_DEG,
            "photodiode_gain_v_per_axial_um": PD_GAIN_V_PER_AXIAL_UM,
            "photodiode_axial_um_per_volt": 1.0 / PD_GAIN_V_PER_AXIAL_UM,
            "photodiode_offset_v": PD_OFFSET_V,
        },
        "noise": {
            "current_pa_sd": CURRENT_NOISE_PA,
            "command_v_sd": COMMAND_NOISE_V,
            "photodiode_v_sd": PD_NOISE_V,
            "generator": "splitmix64 + Box-Muller, one stream per (cell, series, sweep, trace)",
            "seed": SEED,
        },
        "response_model": {
            "shape": "I(s) = -P sin^2(pi s / (2 rise)) for 0 <= s < rise, -P exp(-(s - rise)/tau) after; s = time from the edge",
            "rise_ms": RISE_MS,
            "peak_pa": "P = peak_max_pa * |size| / (|size| + half_size_um) * current_scale, times off_fraction for retractions",
            "peak_max_pa": PEAK_MAX_PA,
            "half_size_um": HALF_SIZE_UM,
            "off_fraction": OFF_FRACTION,
            "tau_on_ms": TAU_ON_MS,
            "tau_off_ms": TAU_OFF_MS,
            "charge_window_ms": CHARGE_WINDOW_MS,
            "sine": "responses only at the sine segment's onset and offset (the oscillation itself evokes no current)",
            "probe_calibration": "no current response (probe off the worm): leak and noise only",
        },
        "cells": cells,
    })
}
