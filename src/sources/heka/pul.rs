//! The `.pul` (pulsed) tree: Root → Group → Series → Sweep → Trace.
//!
//! Offsets from HEKA's `PulsedFile_v9.txt` (v2.70) and `PulsedFile_v1000.txt` (v2.90.4),
//! as collected in `shared/reference/heka-format.md` §1.3. Known fields keep their offsets
//! across layout generations; each view reads only what the stored record holds (shorter
//! records read as zero past their end, see [`Record`]).

use super::bytes::Record;

/// Root record offsets.
pub mod root {
    /// `RoVersion` i32: 9 in v9 layouts, 1000 in v2x90.3+.
    pub const VERSION: usize = 0;
    /// `RoVersionName` char32.
    pub const VERSION_NAME: usize = 8;
    /// `RoStartTime` f64, HEKA seconds.
    pub const START_TIME: usize = 520;
}

/// Group record offsets.
pub mod group {
    /// `GrLabel` char32.
    pub const LABEL: usize = 4;
    /// `GrText` char80.
    pub const TEXT: usize = 36;
}

/// Series record offsets.
pub mod series {
    /// `SeLabel` char32 (= the `.pgf` stimulation name).
    pub const LABEL: usize = 4;
    /// `SeComment` char80.
    pub const COMMENT: usize = 36;
    /// `SeAmplStateOffset` (v9) / `SeAmplStateFlag` (v1000) i32.
    pub const AMPL_STATE_FLAG: usize = 124;
    /// `SeAmplStateSeries` (v9) / `SeAmplStateRef` (v1000) i32: 1-based `.amp` series.
    pub const AMPL_STATE_REF: usize = 128;
    /// `SeTime` f64, HEKA seconds.
    pub const TIME: usize = 136;
    /// `SeAmplifierState` (v9) / `SeOldAmpState` (v1000), 400 bytes.
    pub const AMPLIFIER_STATE: usize = 472;
    /// `SeUsername` char80.
    pub const USERNAME: usize = 872;
}

/// Sweep record offsets.
pub mod sweep {
    /// `SwLabel` char32.
    pub const LABEL: usize = 4;
    /// `SwSweepCount` i32.
    pub const SWEEP_COUNT: usize = 44;
    /// `SwTime` f64, HEKA seconds.
    pub const TIME: usize = 48;
    /// `SwTimer` f64, s.
    pub const TIMER: usize = 56;
    /// `SwTemperature` f64, °C.
    pub const TEMPERATURE: usize = 96;
}

/// Trace record offsets.
pub mod trace {
    /// `TrLabel` char32.
    pub const LABEL: usize = 4;
    /// `TrData` i32: absolute byte offset of the samples in the bundle.
    pub const DATA: usize = 40;
    /// `TrDataPoints` i32.
    pub const DATA_POINTS: usize = 44;
    /// `TrDataKind` u16 (bit0 little-endian samples, bit1 leak, bit3 Imon, bit4 Vmon).
    pub const DATA_KIND: usize = 64;
    /// `TrRecordingMode` u8.
    pub const RECORDING_MODE: usize = 68;
    /// `TrAmplIndex` u8: the `.amp` state's `AmStateCount`.
    pub const AMPL_INDEX: usize = 69;
    /// `TrDataFormat` u8: 0 int16, 1 int32, 2 real32, 3 real64.
    pub const DATA_FORMAT: usize = 70;
    /// `TrDataScaler` f64: raw → SI.
    pub const DATA_SCALER: usize = 72;
    /// `TrTimeOffset` f64, s.
    pub const TIME_OFFSET: usize = 80;
    /// `TrZeroData` f64, SI.
    pub const ZERO_DATA: usize = 88;
    /// `TrYUnit` char8.
    pub const Y_UNIT: usize = 96;
    /// `TrXInterval` f64, s.
    pub const X_INTERVAL: usize = 104;
    /// `TrXStart` f64, s.
    pub const X_START: usize = 112;
    /// `TrBandwidth` f64, Hz.
    pub const BANDWIDTH: usize = 144;
    /// `TrCSlow` f64, F.
    pub const C_SLOW: usize = 176;
    /// `TrGSeries` f64, S (R-series = 1 / G-series).
    pub const G_SERIES: usize = 184;
    /// `TrRsValue` f64, Ω: the compensated part of Rs.
    pub const RS_VALUE: usize = 192;
    /// `TrInterleaveSize` i32, bytes (0 = contiguous).
    pub const INTERLEAVE_SIZE: usize = 292;
    /// `TrInterleaveSkip` i32, bytes from one block's start to the next one's.
    pub const INTERLEAVE_SKIP: usize = 296;
    /// `TrTrHolding` f64, stimulus unit (V in VC, A in CC); only in records ≥ 416 bytes.
    pub const TR_HOLDING: usize = 408;
}

/// `TrRecordingMode` of current-clamp traces.
pub const MODE_CCLAMP: u8 = 4;

/// Names of the `.pul` levels, for messages.
pub const LEVEL_NAMES: [&str; 5] = ["root", "group", "series", "sweep", "trace"];

/// View of a Group record.
#[derive(Debug, Clone, Copy)]
pub struct GroupRec<'a>(pub Record<'a>);

impl GroupRec<'_> {
    /// `GrLabel`.
    pub fn label(&self) -> String {
        self.0.string(group::LABEL, 32)
    }
    /// `GrText`.
    pub fn text(&self) -> String {
        self.0.string(group::TEXT, 80)
    }
}

/// View of a Series record.
#[derive(Debug, Clone, Copy)]
pub struct SeriesRec<'a>(pub Record<'a>);

impl<'a> SeriesRec<'a> {
    /// `SeLabel`.
    pub fn label(&self) -> String {
        self.0.string(series::LABEL, 32)
    }
    /// `SeComment`.
    pub fn comment(&self) -> String {
        self.0.string(series::COMMENT, 80)
    }
    /// `SeAmplStateFlag` / `SeAmplStateOffset`.
    pub fn ampl_state_flag(&self) -> i32 {
        self.0.i32(series::AMPL_STATE_FLAG)
    }
    /// `SeAmplStateRef` / `SeAmplStateSeries`.
    pub fn ampl_state_ref(&self) -> i32 {
        self.0.i32(series::AMPL_STATE_REF)
    }
    /// `SeTime`, HEKA seconds.
    pub fn time(&self) -> f64 {
        self.0.f64(series::TIME)
    }
    /// `SeUsername`.
    pub fn username(&self) -> String {
        self.0.string(series::USERNAME, 80)
    }
    /// The 400-byte amplifier state stored inside the series record, when the record holds it.
    pub fn local_amplifier_state(&self) -> Option<Record<'a>> {
        self.0.sub(series::AMPLIFIER_STATE, 400)
    }
}

/// View of a Sweep record.
#[derive(Debug, Clone, Copy)]
pub struct SweepRec<'a>(pub Record<'a>);

impl SweepRec<'_> {
    /// `SwLabel`.
    pub fn label(&self) -> String {
        self.0.string(sweep::LABEL, 32)
    }
    /// `SwSweepCount`.
    pub fn sweep_count(&self) -> i32 {
        self.0.i32(sweep::SWEEP_COUNT)
    }
    /// `SwTime`, HEKA seconds.
    pub fn time(&self) -> f64 {
        self.0.f64(sweep::TIME)
    }
    /// `SwTimer`, s.
    pub fn timer_s(&self) -> f64 {
        self.0.f64(sweep::TIMER)
    }
    /// `SwTemperature`, °C.
    pub fn temperature_c(&self) -> f64 {
        self.0.f64(sweep::TEMPERATURE)
    }
}

/// View of a Trace record.
#[derive(Debug, Clone, Copy)]
pub struct TraceRec<'a>(pub Record<'a>);

impl TraceRec<'_> {
    /// `TrLabel`.
    pub fn label(&self) -> String {
        self.0.string(trace::LABEL, 32)
    }
    /// `TrData`: absolute offset of the samples in the bundle.
    pub fn data_offset(&self) -> i32 {
        self.0.i32(trace::DATA)
    }
    /// `TrDataPoints`.
    pub fn data_points(&self) -> i32 {
        self.0.i32(trace::DATA_POINTS)
    }
    /// `TrDataKind` bits.
    pub fn data_kind(&self) -> u16 {
        self.0.u16(trace::DATA_KIND)
    }
    /// `TrRecordingMode`.
    pub fn recording_mode(&self) -> u8 {
        self.0.u8(trace::RECORDING_MODE)
    }
    /// `TrAmplIndex`.
    pub fn ampl_index(&self) -> u8 {
        self.0.u8(trace::AMPL_INDEX)
    }
    /// `TrDataFormat`.
    pub fn data_format(&self) -> u8 {
        self.0.u8(trace::DATA_FORMAT)
    }
    /// `TrDataScaler`.
    pub fn data_scaler(&self) -> f64 {
        self.0.f64(trace::DATA_SCALER)
    }
    /// `TrZeroData`, SI.
    pub fn zero_data(&self) -> f64 {
        self.0.f64(trace::ZERO_DATA)
    }
    /// `TrYUnit`.
    pub fn y_unit(&self) -> String {
        self.0.string(trace::Y_UNIT, 8)
    }
    /// `TrXInterval`, s.
    pub fn x_interval_s(&self) -> f64 {
        self.0.f64(trace::X_INTERVAL)
    }
    /// `TrXStart`, s.
    pub fn x_start_s(&self) -> f64 {
        self.0.f64(trace::X_START)
    }
    /// `TrBandwidth`, Hz.
    pub fn bandwidth_hz(&self) -> f64 {
        self.0.f64(trace::BANDWIDTH)
    }
    /// `TrCSlow`, F.
    pub fn c_slow_f(&self) -> f64 {
        self.0.f64(trace::C_SLOW)
    }
    /// `TrGSeries`, S.
    pub fn g_series_s(&self) -> f64 {
        self.0.f64(trace::G_SERIES)
    }
    /// `TrRsValue`, Ω.
    pub fn rs_value_ohm(&self) -> f64 {
        self.0.f64(trace::RS_VALUE)
    }
    /// `TrInterleaveSize`, bytes.
    pub fn interleave_size(&self) -> i32 {
        self.0.i32(trace::INTERLEAVE_SIZE)
    }
    /// `TrInterleaveSkip`, bytes.
    pub fn interleave_skip(&self) -> i32 {
        self.0.i32(trace::INTERLEAVE_SKIP)
    }
    /// `TrTrHolding` in the stimulus unit, when the stored record is long enough to hold it.
    pub fn holding(&self) -> Option<f64> {
        self.0
            .has(trace::TR_HOLDING + 8)
            .then(|| self.0.f64(trace::TR_HOLDING))
    }
}
