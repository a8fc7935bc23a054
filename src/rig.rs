//! Rig calibration (MODEL.md §3): command volts ↔ µm, the piezo command filter, the
//! photodiode.
//!
//! * [`RigSettings`]: the rig's constants (0.418 V/µm, the 8-pole 2.5 kHz Bessel command
//!   filter, 20 µm of travel, the 17° mounting angle); part of every scene.
//! * [`CommandFilter`]: the analog command filter, discretized exactly for a held (DAC)
//!   input, which turns a command waveform into the stack's motion (`docs/rig.md`).
//! * [`fit_photodiode`] → [`PhotodiodeCalibration`]: µm per photodiode volt from a sweep of
//!   known steps, with the 17° angle handled as the lab does.
//! * [`RigCalibration`]: what a recording stores about its rig (serde, and a flat string map
//!   for MCAP metadata records), read back with [`RigCalibration::from_metadata`].
//! * The rig profile: [`RigSettings`] also says which trace plays which role
//!   ([`TraceLayout`], applied to a recording by [`apply_layout`]), whether the recorded
//!   command is already filtered, and which DA channel drives the stimulator; profiles are
//!   the `[rig]` table of a scene or a file of their own (`Scene::read_rig_profile`,
//!   `--rig`), with `--trace` overrides ([`parse_trace_overrides`]). `docs/rig.md` documents them.

mod calibration;
mod filter;
mod layout;
mod photodiode;

use serde::{Deserialize, Serialize};

pub use calibration::RigCalibration;
pub use filter::{CommandFilter, MAX_POLES, bessel_poles};
pub use layout::{
    LayoutError, TraceLayout, TraceRole, TraceSpec, UnitMismatch, apply_layout,
    apply_layout_to_sweep, parse_trace_overrides,
};
pub use photodiode::{
    PhotodiodeCalibration, Plateau, PlateauParams, SweepCalibrationParams, detect_plateaus,
    fit_levels, fit_photodiode, fit_photodiode_sweeps,
};

/// Why a rig computation or a stored calibration was refused.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    /// A filter setting is out of range.
    #[error("command filter: {what} = {value}: {expected}")]
    Filter {
        /// The setting, e.g. `command_filter_hz`.
        what: &'static str,
        /// The value found.
        value: f64,
        /// What was expected.
        expected: String,
    },
    /// The photodiode calibration could not be fitted.
    #[error("photodiode calibration: {0}")]
    Calibration(String),
    /// A stored calibration (recording metadata) is missing a key.
    #[error("rig calibration metadata: missing key {key:?}")]
    MissingKey {
        /// The key.
        key: String,
    },
    /// A stored calibration value does not parse or is out of range.
    #[error("rig calibration metadata: {key} = {value:?}: {expected}")]
    BadValue {
        /// The key.
        key: String,
        /// The stored text.
        value: String,
        /// What was expected.
        expected: String,
    },
}

/// Settings of one rig (MODEL.md section 3). All have the paper's defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RigSettings {
    /// Piezo-stack command gain, volts of command per µm of travel (paper: 0.418).
    pub volts_per_um: f64,
    /// Cut-off of the command filter (8-pole Bessel), Hz.
    pub command_filter_hz: f64,
    /// Number of poles of the command filter.
    pub command_filter_poles: usize,
    /// Travel of the piezo stack, µm; protocols deeper than this are refused.
    pub travel_um: f64,
    /// Mounting angle of the stimulator from vertical, degrees (the lab divides by cos 17°).
    pub mounting_angle_deg: f64,
    /// A name for the rig profile, shown where a recording is read with it.
    #[serde(skip_serializing_if = "String::is_empty")]
    pub name: String,
    /// Which recorded trace is the current, the command and the photodiode (by label or
    /// position); roles it leaves out are guessed from labels and units.
    #[serde(skip_serializing_if = "TraceLayout::is_empty")]
    pub traces: TraceLayout,
    /// The recorded command is an efference copy taken after the command filter (the lab's
    /// LPF-8 Bessel): it is the stack's motion already and is not filtered again.
    #[serde(skip_serializing_if = "is_false")]
    pub command_is_filtered: bool,
    /// The DA channel of the acquisition board that drives the stimulator (Patchmaster
    /// `chDacChannel`): its output, rebuilt from the stimulus description, is the command
    /// of a series that stored no command trace. Without it, no rebuilt output is taken for
    /// a stimulus (the amplifier's own command never is).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stimulator_dac_channel: Option<i32>,
}

fn is_false(b: &bool) -> bool {
    !*b
}

impl Default for RigSettings {
    fn default() -> Self {
        RigSettings {
            volts_per_um: 0.418,
            command_filter_hz: 2500.0,
            command_filter_poles: 8,
            travel_um: 20.0,
            mounting_angle_deg: 17.0,
            name: String::new(),
            traces: TraceLayout::default(),
            command_is_filtered: false,
            stimulator_dac_channel: None,
        }
    }
}

impl RigSettings {
    /// Command volts for a depth, V.
    pub fn um_to_volts(&self, depth_um: f64) -> f64 {
        depth_um * self.volts_per_um
    }

    /// Depth for command volts, µm.
    pub fn volts_to_um(&self, volts: f64) -> f64 {
        volts / self.volts_per_um
    }

    /// A whole command trace in V converted to µm.
    pub fn command_um(&self, volts: &[f64]) -> Vec<f64> {
        volts.iter().map(|&v| self.volts_to_um(v)).collect()
    }

    /// The stack's motion for a command waveform (µm or V alike) sampled at
    /// `sample_rate_hz`: the command through the rig's filter, starting at rest.
    pub fn motion(&self, command: &[f64], sample_rate_hz: f64) -> Result<Vec<f64>, RigError> {
        Ok(CommandFilter::for_rig(self, sample_rate_hz)?.filter(command))
    }
}
