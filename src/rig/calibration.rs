//! What a recording stores about its rig, and reads back.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::{PhotodiodeCalibration, RigError, RigSettings};

/// The rig calibration saved with a recording: the settings in force, and the photodiode
/// calibration when one was made. Serialize it with serde (JSON/TOML attachments), or flatten
/// it to the string map of an MCAP metadata record with [`RigCalibration::to_metadata`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RigCalibration {
    /// The rig's settings (gain, filter, travel, angle).
    pub settings: RigSettings,
    /// The photodiode calibration, if the rig was calibrated.
    pub photodiode: Option<PhotodiodeCalibration>,
}

/// Name of the MCAP metadata record that holds a [`RigCalibration`].
pub const METADATA_NAME: &str = "rig";

const K_VPU: &str = "volts_per_um";
const K_FHZ: &str = "command_filter_hz";
const K_POLES: &str = "command_filter_poles";
const K_TRAVEL: &str = "travel_um";
const K_ANGLE: &str = "mounting_angle_deg";
const K_PD_GAIN: &str = "photodiode_axial_um_per_volt";
const K_PD_OFF: &str = "photodiode_offset_v";
const K_PD_ANGLE: &str = "photodiode_mounting_angle_deg";
const K_PD_STEPS: &str = "photodiode_steps_um";
const K_PD_LEVELS: &str = "photodiode_levels_v";
const K_PD_RMS: &str = "photodiode_rms_residual_um";

impl RigCalibration {
    /// Name of the MCAP metadata record that holds it (`rig`).
    pub const METADATA_NAME: &'static str = METADATA_NAME;

    /// Flat `key → value` strings (numbers printed so they read back bit for bit; lists
    /// comma-separated).
    pub fn to_metadata(&self) -> BTreeMap<String, String> {
        let s = &self.settings;
        let mut m = BTreeMap::new();
        m.insert(K_VPU.into(), s.volts_per_um.to_string());
        m.insert(K_FHZ.into(), s.command_filter_hz.to_string());
        m.insert(K_POLES.into(), s.command_filter_poles.to_string());
        m.insert(K_TRAVEL.into(), s.travel_um.to_string());
        m.insert(K_ANGLE.into(), s.mounting_angle_deg.to_string());
        if let Some(pd) = &self.photodiode {
            m.insert(K_PD_GAIN.into(), pd.axial_um_per_volt.to_string());
            m.insert(K_PD_OFF.into(), pd.offset_v.to_string());
            m.insert(K_PD_ANGLE.into(), pd.mounting_angle_deg.to_string());
            m.insert(K_PD_STEPS.into(), join(&pd.steps_um));
            m.insert(K_PD_LEVELS.into(), join(&pd.levels_v));
            m.insert(K_PD_RMS.into(), pd.rms_residual_um.to_string());
        }
        m
    }

    /// Reads a calibration back from [`RigCalibration::to_metadata`]'s map. The photodiode
    /// part is read when its gain key is present.
    pub fn from_metadata(map: &BTreeMap<String, String>) -> Result<Self, RigError> {
        let settings = RigSettings {
            volts_per_um: positive(map, K_VPU)?,
            command_filter_hz: positive(map, K_FHZ)?,
            command_filter_poles: {
                let text = get(map, K_POLES)?;
                let n: usize = text
                    .trim()
                    .parse()
                    .map_err(|_| bad(K_POLES, text, "an integer"))?;
                if !(1..=super::MAX_POLES).contains(&n) {
                    return Err(bad(K_POLES, text, "1 to 12 poles"));
                }
                n
            },
            travel_um: positive(map, K_TRAVEL)?,
            mounting_angle_deg: number(map, K_ANGLE)?,
        };
        let photodiode = if map.contains_key(K_PD_GAIN) {
            let steps_um = list(map, K_PD_STEPS)?;
            let levels_v = list(map, K_PD_LEVELS)?;
            if steps_um.len() != levels_v.len() {
                return Err(bad(
                    K_PD_LEVELS,
                    get(map, K_PD_LEVELS)?,
                    &format!("as many levels as steps ({})", steps_um.len()),
                ));
            }
            let gain = number(map, K_PD_GAIN)?;
            if gain == 0.0 {
                return Err(bad(K_PD_GAIN, get(map, K_PD_GAIN)?, "a non-zero gain"));
            }
            Some(PhotodiodeCalibration {
                axial_um_per_volt: gain,
                offset_v: number(map, K_PD_OFF)?,
                mounting_angle_deg: number(map, K_PD_ANGLE)?,
                steps_um,
                levels_v,
                rms_residual_um: number(map, K_PD_RMS)?,
            })
        } else {
            None
        };
        Ok(RigCalibration {
            settings,
            photodiode,
        })
    }
}

fn join(values: &[f64]) -> String {
    values
        .iter()
        .map(|v| v.to_string())
        .collect::<Vec<_>>()
        .join(",")
}

fn get<'a>(map: &'a BTreeMap<String, String>, key: &str) -> Result<&'a str, RigError> {
    map.get(key)
        .map(String::as_str)
        .ok_or_else(|| RigError::MissingKey { key: key.into() })
}

fn bad(key: &str, value: &str, expected: &str) -> RigError {
    RigError::BadValue {
        key: key.into(),
        value: value.into(),
        expected: format!("expected {expected}"),
    }
}

fn number(map: &BTreeMap<String, String>, key: &str) -> Result<f64, RigError> {
    let text = get(map, key)?;
    match text.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(bad(key, text, "a finite number")),
    }
}

fn positive(map: &BTreeMap<String, String>, key: &str) -> Result<f64, RigError> {
    let v = number(map, key)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(bad(key, get(map, key)?, "a positive number"))
    }
}

fn list(map: &BTreeMap<String, String>, key: &str) -> Result<Vec<f64>, RigError> {
    let text = get(map, key)?;
    if text.trim().is_empty() {
        return Ok(Vec::new());
    }
    text.split(',')
        .map(|part| match part.trim().parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(bad(key, text, "comma-separated finite numbers")),
        })
        .collect()
}
