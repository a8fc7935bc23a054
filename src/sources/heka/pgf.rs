//! The `.pgf` (stimulus) tree: Root → Stimulation → Channel → StimSegment, and the rebuild of
//! a sweep's stimulus waveform from it.
//!
//! Offsets from HEKA `StimFile_v9.txt` / `StimFile_v1000.txt` (heka-format.md §1.8); the
//! segment record is packed, so its doubles at 20/28/48/56 are unaligned.
//!
//! ## Rebuild rules
//! * Samples per segment: `round(duration / sample interval)` (as load-heka-python does);
//!   the sum over stored segments equals `TrDataPoints` in every sample file.
//! * Level of a segment in sweep `k`: `seVoltage + ΔV·(1 + f + … + f^(i−1))`, where `ΔV` is
//!   `seDeltaVIncrement`, `f` is `seDeltaVFactor` (1 ⇒ linear) and `i` the sweep's place in
//!   the increment order of `seVoltageIncMode` (Inc: `i = k`; Dec: `i = N−1−k`;
//!   IncInterleaved: 0, 2, 4, …, 1, 3, …; DecInterleaved: that order reversed; Alternate:
//!   0, N−1, 1, N−2, …; `N` = `stNumberSweeps`). Durations likewise with `seDeltaTIncrement`,
//!   `seDeltaTFactor` and `seDurationIncMode`. The log modes are refused when their
//!   increment is non-zero (an increment of zero makes the mode irrelevant, as in every
//!   sample file, whose duration mode reads "LogInc" with a zero increment).
//! * `seVoltageSource = Hold` ⇒ the level is the channel's `chHolding`; otherwise, when the
//!   channel's `UseRelative` bit is set, `chHolding` is added to the level.
//! * Constant and Continuous segments hold their level; a Ramp runs linearly from the level
//!   before it to its own level (sample `j` of `n` at `prev + (level − prev)·(j+1)/n`);
//!   a ConstSine adds `chSine_Amplitude · sin(2π t / chSine_Cycle)` to its level, `t` from
//!   the segment's start. Square and chirp waves are refused.
//! * Not stored (DataFile_v9 §3.3): segments before `stDataStartSegment`, time before
//!   `stDataStartTime`, and segments whose store flag is `NoStore` are generated (so later
//!   ramps start from the right level) but not emitted.

use super::bytes::Record;
use super::tree::Node;

/// Stimulation record offsets.
pub mod stimulation {
    /// `stEntryName` char32.
    pub const ENTRY_NAME: usize = 4;
    /// `stDataStartSegment` i32.
    pub const DATA_START_SEGMENT: usize = 100;
    /// `stDataStartTime` f64, s.
    pub const DATA_START_TIME: usize = 104;
    /// `stSampleInterval` f64, s.
    pub const SAMPLE_INTERVAL: usize = 112;
    /// `stSweepInterval` f64, s.
    pub const SWEEP_INTERVAL: usize = 120;
    /// `stNumberSweeps` i32 (the template's count, not the recorded one).
    pub const NUMBER_SWEEPS: usize = 144;
}

/// Channel record offsets.
pub mod channel {
    /// `chLinkedChannel` i32.
    pub const LINKED_CHANNEL: usize = 4;
    /// `chYUnit` char8: unit of the recorded ADC trace.
    pub const Y_UNIT: usize = 12;
    /// `chAdcChannel` i16.
    pub const ADC_CHANNEL: usize = 20;
    /// `chDoWrite` u8: whether the ADC trace is stored.
    pub const DO_WRITE: usize = 23;
    /// `chAmplMode` u8: 0 Any, 1 VC, 2 CC, 3 IDensity.
    pub const AMPL_MODE: usize = 25;
    /// `chDacChannel` i16.
    pub const DAC_CHANNEL: usize = 28;
    /// `chDacUnit` char8.
    pub const DAC_UNIT: usize = 40;
    /// `chHolding` f64, DAC unit.
    pub const HOLDING: usize = 48;
    /// `chStimToDacID` u16 bits (bit0 UseStimScale, bit1 UseRelative).
    pub const STIM_TO_DAC_ID: usize = 76;
    /// `chSine_Cycle` f64, s.
    pub const SINE_CYCLE: usize = 96;
    /// `chSine_Amplitude` f64, DAC unit.
    pub const SINE_AMPLITUDE: usize = 104;
}

/// StimSegment record offsets.
pub mod segment {
    /// `seClass` u8.
    pub const CLASS: usize = 4;
    /// `seDoStore` (v9 boolean) / `seStoreKind` (v1000) u8.
    pub const STORE_KIND: usize = 5;
    /// `seVoltageIncMode` u8.
    pub const VOLTAGE_INC_MODE: usize = 6;
    /// `seDurationIncMode` u8.
    pub const DURATION_INC_MODE: usize = 7;
    /// `seVoltage` f64.
    pub const VOLTAGE: usize = 8;
    /// `seVoltageSource` i32: 0 Constant, 1 Hold, 2 Parameter.
    pub const VOLTAGE_SOURCE: usize = 16;
    /// `seDeltaVFactor` f64.
    pub const DELTA_V_FACTOR: usize = 20;
    /// `seDeltaVIncrement` f64.
    pub const DELTA_V_INCREMENT: usize = 28;
    /// `seDuration` f64, s.
    pub const DURATION: usize = 36;
    /// `seDeltaTFactor` f64.
    pub const DELTA_T_FACTOR: usize = 48;
    /// `seDeltaTIncrement` f64, s.
    pub const DELTA_T_INCREMENT: usize = 56;
}

/// `chStimToDacID` bit: the DAC goes through the amplifier's stimulus scaling.
pub const USE_STIM_SCALE: u16 = 1;
/// `chStimToDacID` bit: levels are relative to the holding level.
pub const USE_RELATIVE: u16 = 2;

/// Names of the `.pgf` levels, for messages.
pub const LEVEL_NAMES: [&str; 4] = ["root", "stimulation", "channel", "segment"];

/// Most samples one rebuilt sweep may have (an hour at 100 kHz); protects against
/// durations that are corrupt rather than long.
const MAX_REBUILT_SAMPLES: f64 = 3.6e8;

/// Segment shapes (`seClass`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum SegmentClass {
    /// A constant level.
    Constant,
    /// A linear ramp to the segment's level.
    Ramp,
    /// A constant level in a continuous acquisition.
    Continuous,
    /// A sine about the level.
    ConstSine,
    /// A square wave (not rebuilt).
    Squarewave,
    /// A chirp (not rebuilt).
    Chirpwave,
    /// A code this reader does not know.
    Unknown(u8),
}

impl SegmentClass {
    fn from_code(code: u8) -> Self {
        match code {
            0 => SegmentClass::Constant,
            1 => SegmentClass::Ramp,
            2 => SegmentClass::Continuous,
            3 => SegmentClass::ConstSine,
            4 => SegmentClass::Squarewave,
            5 => SegmentClass::Chirpwave,
            other => SegmentClass::Unknown(other),
        }
    }
}

/// One stimulus segment as stored.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StimSegment {
    /// Shape.
    pub class: SegmentClass,
    /// Whether its samples are stored (`NoStore` = false).
    pub stored: bool,
    /// Level, DAC unit (the end level for a ramp).
    pub voltage: f64,
    /// Whether the level is the holding level (`seVoltageSource = Hold`).
    pub level_is_holding: bool,
    /// Increment of the level per sweep.
    pub delta_v_increment: f64,
    /// Factor applied to the level increment from one sweep to the next.
    pub delta_v_factor: f64,
    /// Order of the level increments (`seVoltageIncMode`).
    pub voltage_inc_mode: u8,
    /// Duration, s.
    pub duration_s: f64,
    /// Increment of the duration per sweep, s.
    pub delta_t_increment_s: f64,
    /// Factor applied to the duration increment from one sweep to the next.
    pub delta_t_factor: f64,
    /// Order of the duration increments (`seDurationIncMode`).
    pub duration_inc_mode: u8,
}

/// One DAC/ADC channel of a stimulation.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StimChannel {
    /// `chLinkedChannel`.
    pub linked_channel: i32,
    /// Unit of the recorded ADC trace.
    pub adc_unit: String,
    /// `chAdcChannel`.
    pub adc_channel: i16,
    /// Whether the ADC trace is stored (one `.pul` trace per stored channel, in order).
    pub stores_trace: bool,
    /// `chAmplMode`: 0 Any, 1 VC, 2 CC, 3 IDensity.
    pub ampl_mode: u8,
    /// `chDacChannel`.
    pub dac_channel: i16,
    /// Unit of the DAC output (`V`, `A`).
    pub dac_unit: String,
    /// Holding level, DAC unit.
    pub holding: f64,
    /// The DAC output passes through the amplifier's stimulus scaling (an amplifier command).
    pub use_stim_scale: bool,
    /// Levels are relative to `holding`.
    pub use_relative: bool,
    /// Sine period, s.
    pub sine_cycle_s: f64,
    /// Sine amplitude, DAC unit.
    pub sine_amplitude: f64,
    /// The segments in order.
    pub segments: Vec<StimSegment>,
}

/// One stimulation (the template of one `.pul` series).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Stimulation {
    /// `stEntryName`: equals the `.pul` series label.
    pub name: String,
    /// `stSampleInterval`, s.
    pub sample_interval_s: f64,
    /// `stSweepInterval`, s.
    pub sweep_interval_s: f64,
    /// `stNumberSweeps`: the template's sweep count.
    pub number_sweeps: i32,
    /// `stDataStartSegment`.
    pub data_start_segment: i32,
    /// `stDataStartTime`, s.
    pub data_start_time_s: f64,
    /// Channels in order.
    pub channels: Vec<StimChannel>,
}

/// Why a stimulus could not be rebuilt (a warning for the recording, not a read error).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RebuildError {
    /// No channel with that index.
    #[error("no stimulus channel {0}")]
    NoChannel(usize),
    /// A segment shape that is not rebuilt.
    #[error("segment {segment}: {class:?} segments are not rebuilt")]
    UnsupportedClass {
        /// 1-based segment.
        segment: usize,
        /// Its class.
        class: SegmentClass,
    },
    /// An increment mode that is not rebuilt, with a non-zero increment.
    #[error("segment {segment}: increment mode {mode} (log modes) is not rebuilt")]
    UnsupportedIncMode {
        /// 1-based segment.
        segment: usize,
        /// `seVoltageIncMode` or `seDurationIncMode`.
        mode: u8,
    },
    /// Durations or the sample interval make no sense.
    #[error("segment {segment}: duration {duration_s} s at sample interval {interval_s} s")]
    BadTiming {
        /// 1-based segment.
        segment: usize,
        /// The duration for this sweep.
        duration_s: f64,
        /// The sample interval.
        interval_s: f64,
    },
}

impl Stimulation {
    /// Reads a Stimulation node (with its channel and segment children).
    pub fn from_node(node: &Node<'_>) -> Stimulation {
        let r = node.record;
        Stimulation {
            name: r.string(stimulation::ENTRY_NAME, 32),
            sample_interval_s: r.f64(stimulation::SAMPLE_INTERVAL),
            sweep_interval_s: r.f64(stimulation::SWEEP_INTERVAL),
            number_sweeps: r.i32(stimulation::NUMBER_SWEEPS),
            data_start_segment: r.i32(stimulation::DATA_START_SEGMENT),
            data_start_time_s: r.f64(stimulation::DATA_START_TIME),
            channels: node.children.iter().map(channel_from_node).collect(),
        }
    }

    /// The pgf channels whose ADC trace is stored, in order: the `i`-th of them belongs to
    /// the `i`-th trace of each sweep.
    pub fn stored_channels(&self) -> Vec<usize> {
        (0..self.channels.len())
            .filter(|&c| self.channels[c].stores_trace)
            .collect()
    }

    /// The stimulus of `channel` in sweep `sweep` (0-based), in the channel's DAC unit, at
    /// `sample_interval_s`, stored samples only (module docs give the rules).
    pub fn rebuild(
        &self,
        channel: usize,
        sweep: usize,
        sample_interval_s: f64,
    ) -> Result<Vec<f64>, RebuildError> {
        let ch = self
            .channels
            .get(channel)
            .ok_or(RebuildError::NoChannel(channel))?;
        let n_sweeps = usize::try_from(self.number_sweeps)
            .unwrap_or(0)
            .max(sweep + 1);
        let mut out = Vec::new();
        let mut level_before = ch.holding;
        let mut t_sweep = 0.0;
        let mut total_samples = 0.0;
        let data_start_segment = usize::try_from(self.data_start_segment).unwrap_or(0);
        for (s, seg) in ch.segments.iter().enumerate() {
            let segment = s + 1;
            if !matches!(
                seg.class,
                SegmentClass::Constant
                    | SegmentClass::Continuous
                    | SegmentClass::Ramp
                    | SegmentClass::ConstSine
            ) {
                return Err(RebuildError::UnsupportedClass {
                    segment,
                    class: seg.class,
                });
            }
            let level = if seg.level_is_holding {
                ch.holding
            } else {
                let i =
                    increment_index(seg.voltage_inc_mode, sweep, n_sweeps, seg.delta_v_increment)
                        .ok_or(RebuildError::UnsupportedIncMode {
                        segment,
                        mode: seg.voltage_inc_mode,
                    })?;
                let v = seg.voltage + seg.delta_v_increment * geometric_sum(seg.delta_v_factor, i);
                if ch.use_relative { v + ch.holding } else { v }
            };
            let i = increment_index(
                seg.duration_inc_mode,
                sweep,
                n_sweeps,
                seg.delta_t_increment_s,
            )
            .ok_or(RebuildError::UnsupportedIncMode {
                segment,
                mode: seg.duration_inc_mode,
            })?;
            let duration_s =
                seg.duration_s + seg.delta_t_increment_s * geometric_sum(seg.delta_t_factor, i);
            let n = duration_s / sample_interval_s;
            total_samples += n.max(0.0);
            if !n.is_finite()
                || n < 0.0
                || sample_interval_s.is_nan()
                || sample_interval_s <= 0.0
                || total_samples > MAX_REBUILT_SAMPLES
            {
                return Err(RebuildError::BadTiming {
                    segment,
                    duration_s,
                    interval_s: sample_interval_s,
                });
            }
            let n = n.round() as usize;
            let emit = seg.stored && s >= data_start_segment;
            for j in 0..n {
                let t = j as f64 * sample_interval_s;
                let value = match seg.class {
                    SegmentClass::Constant | SegmentClass::Continuous => level,
                    SegmentClass::Ramp => {
                        level_before + (level - level_before) * (j + 1) as f64 / n as f64
                    }
                    SegmentClass::ConstSine => {
                        let phase = if ch.sine_cycle_s > 0.0 {
                            2.0 * std::f64::consts::PI * t / ch.sine_cycle_s
                        } else {
                            0.0
                        };
                        level + ch.sine_amplitude * phase.sin()
                    }
                    // Refused before the loop.
                    _ => level,
                };
                if emit && t_sweep + t >= self.data_start_time_s - 0.5 * sample_interval_s {
                    out.push(value);
                }
            }
            t_sweep += n as f64 * sample_interval_s;
            level_before = level;
        }
        Ok(out)
    }
}

/// `1 + f + … + f^(i−1)`: how many increments sweep place `i` has accumulated.
/// A factor of 0 (or a non-finite one) is read as 1: linear increments.
fn geometric_sum(factor: f64, i: usize) -> f64 {
    if factor == 1.0 || !factor.is_finite() || factor == 0.0 {
        return i as f64;
    }
    let mut sum = 0.0;
    let mut term = 1.0;
    for _ in 0..i {
        sum += term;
        term *= factor;
    }
    sum
}

/// Place of sweep `k` in the increment order of `mode` (module docs); `None` for the log
/// modes with a non-zero increment.
fn increment_index(mode: u8, k: usize, n: usize, increment: f64) -> Option<usize> {
    if increment == 0.0 {
        return Some(0);
    }
    let interleaved = |k: usize| {
        let evens = n.div_ceil(2);
        if k < evens {
            2 * k
        } else {
            2 * (k - evens) + 1
        }
    };
    match mode {
        0 => Some(k),
        1 => Some(n - 1 - k),
        2 => Some(interleaved(k)),
        3 => Some(interleaved(n - 1 - k)),
        4 => Some(if k.is_multiple_of(2) {
            k / 2
        } else {
            n - 1 - k / 2
        }),
        _ => None,
    }
}

fn channel_from_node(node: &Node<'_>) -> StimChannel {
    let r = node.record;
    let id = r.u16(channel::STIM_TO_DAC_ID);
    StimChannel {
        linked_channel: r.i32(channel::LINKED_CHANNEL),
        adc_unit: r.string(channel::Y_UNIT, 8),
        adc_channel: r.i16(channel::ADC_CHANNEL),
        stores_trace: r.u8(channel::DO_WRITE) != 0,
        ampl_mode: r.u8(channel::AMPL_MODE),
        dac_channel: r.i16(channel::DAC_CHANNEL),
        dac_unit: r.string(channel::DAC_UNIT, 8),
        holding: r.f64(channel::HOLDING),
        use_stim_scale: id & USE_STIM_SCALE != 0,
        use_relative: id & USE_RELATIVE != 0,
        sine_cycle_s: r.f64(channel::SINE_CYCLE),
        sine_amplitude: r.f64(channel::SINE_AMPLITUDE),
        segments: node
            .children
            .iter()
            .map(|n| segment_from(n.record))
            .collect(),
    }
}

fn segment_from(r: Record<'_>) -> StimSegment {
    StimSegment {
        class: SegmentClass::from_code(r.u8(segment::CLASS)),
        stored: r.u8(segment::STORE_KIND) != 0,
        voltage: r.f64(segment::VOLTAGE),
        level_is_holding: r.i32(segment::VOLTAGE_SOURCE) == 1,
        delta_v_increment: r.f64(segment::DELTA_V_INCREMENT),
        delta_v_factor: r.f64(segment::DELTA_V_FACTOR),
        voltage_inc_mode: r.u8(segment::VOLTAGE_INC_MODE),
        duration_s: r.f64(segment::DURATION),
        delta_t_increment_s: r.f64(segment::DELTA_T_INCREMENT),
        delta_t_factor: r.f64(segment::DELTA_T_FACTOR),
        duration_inc_mode: r.u8(segment::DURATION_INC_MODE),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seg(class: SegmentClass, v: f64, dv: f64, dur: f64, stored: bool) -> StimSegment {
        StimSegment {
            class,
            stored,
            voltage: v,
            level_is_holding: false,
            delta_v_increment: dv,
            delta_v_factor: 1.0,
            voltage_inc_mode: 0,
            duration_s: dur,
            delta_t_increment_s: 0.0,
            delta_t_factor: 1.0,
            duration_inc_mode: 5,
        }
    }

    fn stim(segments: Vec<StimSegment>, holding: f64, relative: bool) -> Stimulation {
        Stimulation {
            name: "t".into(),
            sample_interval_s: 1e-3,
            sweep_interval_s: 1.0,
            number_sweeps: 5,
            data_start_segment: 0,
            data_start_time_s: 0.0,
            channels: vec![StimChannel {
                linked_channel: 1,
                adc_unit: "A".into(),
                adc_channel: 0,
                stores_trace: true,
                ampl_mode: 1,
                dac_channel: 0,
                dac_unit: "V".into(),
                holding,
                use_stim_scale: false,
                use_relative: relative,
                sine_cycle_s: 0.004,
                sine_amplitude: 1.0,
                segments,
            }],
        }
    }

    #[test]
    fn steps_increment_per_sweep_and_skip_unstored() {
        let s = stim(
            vec![
                seg(SegmentClass::Constant, 0.0, 0.0, 0.002, true),
                seg(SegmentClass::Constant, 1.0, 0.5, 0.003, true),
                seg(SegmentClass::Constant, 9.0, 0.0, 0.004, false),
            ],
            0.0,
            false,
        );
        assert_eq!(
            s.rebuild(0, 0, 1e-3).unwrap(),
            vec![0.0, 0.0, 1.0, 1.0, 1.0]
        );
        assert_eq!(
            s.rebuild(0, 2, 1e-3).unwrap(),
            vec![0.0, 0.0, 2.0, 2.0, 2.0]
        );
    }

    #[test]
    fn ramps_from_the_previous_level_and_relative_holding() {
        let s = stim(
            vec![
                seg(SegmentClass::Constant, 0.0, 0.0, 0.001, true),
                seg(SegmentClass::Ramp, 4.0, 0.0, 0.004, true),
            ],
            -1.0,
            true,
        );
        // Levels are holding-relative: -1 then a ramp from -1 to 3 in 4 samples.
        assert_eq!(
            s.rebuild(0, 0, 1e-3).unwrap(),
            vec![-1.0, 0.0, 1.0, 2.0, 3.0]
        );
    }

    #[test]
    fn sine_and_orders() {
        let s = stim(
            vec![seg(SegmentClass::ConstSine, 2.0, 0.0, 0.004, true)],
            0.0,
            false,
        );
        let w = s.rebuild(0, 0, 1e-3).unwrap();
        let expect = [2.0, 3.0, 2.0, 1.0];
        for (a, b) in w.iter().zip(expect) {
            assert!((a - b).abs() < 1e-12, "{w:?}");
        }
        assert_eq!(increment_index(1, 0, 5, 1.0), Some(4));
        let order: Vec<usize> = (0..5)
            .map(|k| increment_index(2, k, 5, 1.0).unwrap())
            .collect();
        assert_eq!(order, vec![0, 2, 4, 1, 3]);
        let alt: Vec<usize> = (0..5)
            .map(|k| increment_index(4, k, 5, 1.0).unwrap())
            .collect();
        assert_eq!(alt, vec![0, 4, 1, 3, 2]);
        assert_eq!(increment_index(5, 3, 5, 1.0), None);
        assert_eq!(increment_index(5, 3, 5, 0.0), Some(0));
        assert_eq!(geometric_sum(2.0, 3), 7.0);
    }

    #[test]
    fn square_waves_and_absurd_durations_are_refused() {
        let s = stim(
            vec![seg(SegmentClass::Squarewave, 1.0, 0.0, 0.002, true)],
            0.0,
            false,
        );
        assert!(matches!(
            s.rebuild(0, 0, 1e-3),
            Err(RebuildError::UnsupportedClass { .. })
        ));
        let s = stim(
            vec![seg(SegmentClass::Constant, 1.0, 0.0, 1e300, true)],
            0.0,
            false,
        );
        assert!(matches!(
            s.rebuild(0, 0, 1e-3),
            Err(RebuildError::BadTiming { .. })
        ));
        let s = stim(
            vec![seg(SegmentClass::Constant, 1.0, 0.0, f64::NAN, true)],
            0.0,
            false,
        );
        assert!(matches!(
            s.rebuild(0, 0, 1e-3),
            Err(RebuildError::BadTiming { .. })
        ));
    }
}
