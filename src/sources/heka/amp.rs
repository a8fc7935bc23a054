//! The amplifier state (400 bytes) and the `.amp` tree (Root → Series → State).
//!
//! Layout: HEKA `AmplTreeFile_v9.txt` / `AmplTreeFile_v1000.txt` and the `AmplifierState`
//! record of `PulsedFile_*.txt` (heka-format.md §1.5). In v9 bundles the state lives inside
//! the `.pul` series record at byte 472; from v2x90.3 on that copy is zeroed and the state
//! is in the `.amp` tree: `.pul` series with `SeAmplStateRef = k` ↔ the `.amp` series whose
//! `SeSeriesCount = k`, and a trace's state is the one whose `AmStateCount = TrAmplIndex`.

use super::bytes::Record;
use super::tree::Node;

/// AmplifierState offsets (the doubles up to 200 are the same in v9 and v1000).
pub mod state {
    /// `RsValue` f64, Ω (compensated part).
    pub const RS_VALUE: usize = 32;
    /// `RsFraction` f64, 0..1.
    pub const RS_FRACTION: usize = 40;
    /// `CSlow` f64, F.
    pub const C_SLOW: usize = 80;
    /// `GSeries` f64, S.
    pub const G_SERIES: usize = 88;
    /// `VHold` f64, V.
    pub const V_HOLD: usize = 112;
    /// `CCIHold` f64, A.
    pub const CC_I_HOLD: usize = 144;
    /// `AmplKind` u8.
    pub const AMPL_KIND: usize = 232;
    /// `Mode` u8: 0 TestMode, 1 VCMode, 2 CCMode, 3 NoMode.
    pub const MODE: usize = 237;
}

/// `.amp` tree: Series record offsets.
pub mod amp_series {
    /// `SeSeriesCount` i32.
    pub const SERIES_COUNT: usize = 4;
}

/// `.amp` tree: State record offsets.
pub mod amp_state {
    /// `AmStateCount` i32.
    pub const STATE_COUNT: usize = 4;
    /// `AmAmplifierState`, 400 bytes.
    pub const AMPLIFIER_STATE: usize = 112;
}

/// `.amp` tree: Root record offsets.
pub mod amp_root {
    /// `RoAmplifierName` char32.
    pub const AMPLIFIER_NAME: usize = 40;
}

/// Amplifier `Mode` for current clamp.
pub const MODE_CC: u8 = 2;
/// Amplifier `Mode` for voltage clamp.
pub const MODE_VC: u8 = 1;

/// Names of the `.amp` levels, for messages.
pub const LEVEL_NAMES: [&str; 3] = ["root", "series", "state"];

/// View of a 400-byte AmplifierState.
#[derive(Debug, Clone, Copy)]
pub struct AmpState<'a>(pub Record<'a>);

impl AmpState<'_> {
    /// `RsValue`, Ω.
    pub fn rs_value_ohm(&self) -> f64 {
        self.0.f64(state::RS_VALUE)
    }
    /// `RsFraction`.
    pub fn rs_fraction(&self) -> f64 {
        self.0.f64(state::RS_FRACTION)
    }
    /// `CSlow`, F.
    pub fn c_slow_f(&self) -> f64 {
        self.0.f64(state::C_SLOW)
    }
    /// `GSeries`, S.
    pub fn g_series_s(&self) -> f64 {
        self.0.f64(state::G_SERIES)
    }
    /// `VHold`, V.
    pub fn v_hold_v(&self) -> f64 {
        self.0.f64(state::V_HOLD)
    }
    /// `CCIHold`, A.
    pub fn cc_i_hold_a(&self) -> f64 {
        self.0.f64(state::CC_I_HOLD)
    }
    /// `Mode`.
    pub fn mode(&self) -> u8 {
        self.0.u8(state::MODE)
    }
    /// `AmplKind`.
    pub fn ampl_kind(&self) -> u8 {
        self.0.u8(state::AMPL_KIND)
    }
    /// Whether every field we use is zero: the "not stored here" copy of v2x90.3+ series.
    pub fn is_blank(&self) -> bool {
        self.g_series_s() == 0.0 && self.c_slow_f() == 0.0 && self.v_hold_v() == 0.0
    }
}

/// The amplifier name of the `.amp` root (e.g. `EPC10_USB`).
pub fn amplifier_name(root: &Node<'_>) -> String {
    root.record.string(amp_root::AMPLIFIER_NAME, 32)
}

/// The state for `.pul` series reference `series_ref` and trace amplifier index
/// `ampl_index` in the `.amp` tree. Falls back to the `series_ref`-th series by position
/// when no series carries that count, and to the only state when the series has one.
pub fn find_state<'a>(root: &Node<'a>, series_ref: i32, ampl_index: u8) -> Option<AmpState<'a>> {
    let series = root
        .children
        .iter()
        .find(|s| s.record.i32(amp_series::SERIES_COUNT) == series_ref)
        .or_else(|| {
            usize::try_from(series_ref)
                .ok()
                .and_then(|k| k.checked_sub(1))
                .and_then(|k| root.children.get(k))
        })?;
    let state = series
        .children
        .iter()
        .find(|st| st.record.i32(amp_state::STATE_COUNT) == i32::from(ampl_index))
        .or_else(|| (series.children.len() == 1).then(|| &series.children[0]))?;
    state
        .record
        .sub(amp_state::AMPLIFIER_STATE, 400)
        .map(AmpState)
}
