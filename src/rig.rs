//! Rig calibration: command volts ↔ µm, the piezo command filter, the photodiode.
//!
//! (The filter and photodiode calibration are filled in by the foundation work; this file
//! starts with the settings every other stage reads.)

use serde::{Deserialize, Serialize};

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
}

impl Default for RigSettings {
    fn default() -> Self {
        RigSettings {
            volts_per_um: 0.418,
            command_filter_hz: 2500.0,
            command_filter_poles: 8,
            travel_um: 20.0,
            mounting_angle_deg: 17.0,
        }
    }
}
