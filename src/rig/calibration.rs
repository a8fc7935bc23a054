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
const K_NAME: &str = "name";
const K_FILTERED: &str = "command_is_filtered";
const K_STIM_DA: &str = "stimulator_dac_channel";
const K_TRACES: &str = "traces";
/// A bare photodiode gain, V per µm along the probe axis (the demo writes it): a
/// calibration whose offset is found per sweep at rest.
const K_PD_BARE_GAIN: &str = "photodiode_volts_per_um";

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
        if !s.name.is_empty() {
            m.insert(K_NAME.into(), s.name.clone());
        }
        if s.command_is_filtered {
            m.insert(K_FILTERED.into(), "true".into());
        }
        if let Some(da) = s.stimulator_dac_channel {
            m.insert(K_STIM_DA.into(), da.to_string());
        }
        if !s.traces.is_empty() {
            m.insert(K_TRACES.into(), s.traces.to_overrides());
        }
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
            name: map.get(K_NAME).cloned().unwrap_or_default(),
            traces: match map.get(K_TRACES) {
                Some(text) => super::parse_trace_overrides(text)
                    .map_err(|e| bad(K_TRACES, text, &e.to_string()))?,
                None => super::TraceLayout::default(),
            },
            command_is_filtered: match map.get(K_FILTERED).map(|t| t.trim()) {
                None | Some("false") => false,
                Some("true") => true,
                Some(_) => return Err(bad(K_FILTERED, get(map, K_FILTERED)?, "true or false")),
            },
            stimulator_dac_channel: match map.get(K_STIM_DA) {
                Some(text) => Some(
                    text.trim()
                        .parse::<i32>()
                        .map_err(|_| bad(K_STIM_DA, text, "a DA channel number"))?,
                ),
                None => None,
            },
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

    /// The calibration a recording carries in its `rig.*` metadata: `Ok(None)` when it has
    /// none, an error naming the key when a stored value is malformed. A bare photodiode gain
    /// (`rig.photodiode_volts_per_um`, V per µm along the probe axis) becomes a gain-only
    /// calibration whose offset is NaN: the stimulus path zeroes it per sweep at rest.
    pub fn of_recording(recording: &crate::sources::Recording) -> Result<Option<Self>, RigError> {
        let map: BTreeMap<String, String> = recording
            .metadata
            .iter()
            .filter_map(|(k, v)| k.strip_prefix("rig.").map(|k| (k.to_string(), v.clone())))
            .collect();
        if map.is_empty() {
            return Ok(None);
        }
        let mut cal = RigCalibration::from_metadata(&map)?;
        if cal.photodiode.is_none()
            && let Some(text) = map.get(K_PD_BARE_GAIN)
        {
            let k = number(&map, K_PD_BARE_GAIN)?;
            if k == 0.0 {
                return Err(bad(K_PD_BARE_GAIN, text, "a non-zero gain"));
            }
            cal.photodiode = Some(PhotodiodeCalibration {
                axial_um_per_volt: 1.0 / k,
                offset_v: f64::NAN,
                mounting_angle_deg: 0.0,
                steps_um: Vec::new(),
                levels_v: Vec::new(),
                rms_residual_um: f64::NAN,
            });
        }
        Ok(Some(cal))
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
