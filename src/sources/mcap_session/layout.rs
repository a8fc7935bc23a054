//! The session layout: topic names, metadata record names and keys, attachments, and the
//! plain structs the writer takes and the reader fills (`recordings/README.md`).

use std::collections::BTreeMap;

use crate::rig::RigSettings;
use crate::sources::{AmplifierState, TraceKind};

use super::error::SessionErrorKind;

/// Topic of the sweep markers.
pub const SWEEP_TOPIC: &str = "/sweeps";
/// Metadata record with the file-level metadata (free-form keys).
pub const SESSION_RECORD: &str = "wormtouch.session";
/// Metadata record with the rig calibration (`RigSettings` keys).
pub const RIG_RECORD: &str = "wormtouch.rig";
/// Metadata record describing one cell (one per group).
pub const CELL_RECORD: &str = "wormtouch.cell";
/// Metadata record describing one series.
pub const SERIES_RECORD: &str = "wormtouch.series";
/// Metadata record of one stretch of samples lost while recording (one per gap).
pub const GAP_RECORD: &str = "wormtouch.gap";
/// Media type of the protocol and scene attachments.
pub const TOML_MEDIA_TYPE: &str = "application/toml";
/// Name of the scene attachment.
pub const SCENE_ATTACHMENT: &str = "scene.toml";
/// Prefix of protocol attachment names (`protocol/<name>.toml`).
pub const PROTOCOL_ATTACHMENT_PREFIX: &str = "protocol/";
/// Key prefix, in a series' `Recording` metadata, of the keys that come from its cell record.
pub const CELL_KEY_PREFIX: &str = "cell.";
/// Key prefix, in `Recording::metadata`, of the keys that come from the rig record.
pub const RIG_KEY_PREFIX: &str = "rig.";
/// Key prefix, in a series record, of the series' free-form metadata.
pub const SERIES_META_PREFIX: &str = "meta.";
/// Version of the layout, stored as `layout_version` in the session record.
pub const LAYOUT_VERSION: &str = "1";

/// The default topic of a trace kind.
pub fn kind_topic(kind: TraceKind) -> &'static str {
    match kind {
        TraceKind::Command => "/command",
        TraceKind::Photodiode => "/photodiode",
        TraceKind::Current => "/current",
        TraceKind::Voltage => "/voltage",
        TraceKind::Force => "/force",
        TraceKind::Other => "/other",
    }
}

/// The name of a trace kind in channel metadata (`kind` key).
pub fn kind_name(kind: TraceKind) -> &'static str {
    match kind {
        TraceKind::Command => "command",
        TraceKind::Photodiode => "photodiode",
        TraceKind::Current => "current",
        TraceKind::Voltage => "voltage",
        TraceKind::Force => "force",
        TraceKind::Other => "other",
    }
}

/// Parses a kind name (`kind_name`); `None` for anything else.
pub fn parse_kind(name: &str) -> Option<TraceKind> {
    Some(match name {
        "command" => TraceKind::Command,
        "photodiode" => TraceKind::Photodiode,
        "current" => TraceKind::Current,
        "voltage" => TraceKind::Voltage,
        "force" => TraceKind::Force,
        "other" => TraceKind::Other,
        _ => return None,
    })
}

/// The SI unit a kind's samples are stored in when the channel does not say.
pub fn default_unit(kind: TraceKind) -> &'static str {
    match kind {
        TraceKind::Current => "A",
        TraceKind::Force => "N",
        _ => "V",
    }
}

/// One sampled channel of a session (one topic).
#[derive(Debug, Clone, PartialEq)]
pub struct TraceSpec {
    /// What it measures.
    pub kind: TraceKind,
    /// Label (e.g. `Imon`, `stim`, `PD`).
    pub label: String,
    /// SI unit of the samples (`A`, `V`, `N`).
    pub unit: String,
}

impl TraceSpec {
    /// A trace of `kind` with its default label (the kind's name) and unit.
    pub fn of_kind(kind: TraceKind) -> Self {
        TraceSpec {
            kind,
            label: kind_name(kind).to_string(),
            unit: default_unit(kind).to_string(),
        }
    }

    /// The four rig traces: command (V), photodiode (V), current (A), voltage (V).
    pub fn rig_defaults() -> Vec<TraceSpec> {
        [
            TraceKind::Command,
            TraceKind::Photodiode,
            TraceKind::Current,
            TraceKind::Voltage,
        ]
        .into_iter()
        .map(TraceSpec::of_kind)
        .collect()
    }
}

/// One cell (a group of series), stored as a `wormtouch.cell` metadata record.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CellInfo {
    /// Group index, from 0.
    pub group: u32,
    /// Group label.
    pub label: String,
    /// Worm (strain / animal id).
    pub worm: Option<String>,
    /// Neuron (e.g. `ALM`, `PLM`).
    pub neuron: Option<String>,
    /// Series resistance, MΩ.
    pub series_resistance_mohm: Option<f64>,
    /// Membrane capacitance (C-slow), pF.
    pub capacitance_pf: Option<f64>,
    /// Holding potential, mV.
    pub holding_mv: Option<f64>,
    /// Whether the cell's data were synthesized (demo, tests), not recorded.
    pub synthetic: bool,
    /// Further free-form keys.
    pub extra: BTreeMap<String, String>,
}

/// One series, stored as a `wormtouch.series` metadata record.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SeriesInfo {
    /// Group index, from 0.
    pub group: u32,
    /// Series index within the group, from 0.
    pub series: u32,
    /// Series label (the protocol's name).
    pub label: String,
    /// Name of the protocol attachment this series played, if any.
    pub protocol: Option<String>,
    /// Amplifier state during the series.
    pub amplifier: AmplifierState,
    /// Free-form metadata (stored with the `meta.` prefix).
    pub metadata: BTreeMap<String, String>,
}

/// A sweep marker: where one sweep starts (and ends) on the device clock.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SweepMark {
    /// Group index, from 0.
    pub group: u32,
    /// Series index within the group, from 0.
    pub series: u32,
    /// Sweep index within the series, from 0.
    pub sweep: u32,
    /// Label (empty: `sweep N`).
    pub label: String,
    /// Device time of the sweep start, ns (the marker's log time).
    pub start_ns: u64,
    /// Device time just after its last sample, ns; 0 = until the next marker.
    pub end_ns: u64,
}

/// Samples missing from every sample topic of a live recording (packets lost on the
/// line, or blocks the reader dropped), stored as a `wormtouch.gap` metadata record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GapMark {
    /// Device time of the first missing sample, ns.
    pub start_ns: u64,
    /// Sample interval, ns.
    pub dt_ns: u64,
    /// Samples per channel missing.
    pub samples: u64,
}

impl GapMark {
    /// Device time of the first sample after the gap, ns.
    pub fn end_ns(&self) -> u64 {
        self.start_ns
            .saturating_add(self.samples.saturating_mul(self.dt_ns))
    }

    /// The gap record's keys.
    pub fn to_map(&self) -> BTreeMap<String, String> {
        BTreeMap::from([
            ("start_ns".to_string(), self.start_ns.to_string()),
            ("dt_ns".to_string(), self.dt_ns.to_string()),
            ("samples".to_string(), self.samples.to_string()),
        ])
    }

    /// A gap from its record's keys.
    pub fn from_map(map: &BTreeMap<String, String>) -> Result<Self, SessionErrorKind> {
        let num = |key: &'static str| -> Result<u64, SessionErrorKind> {
            let text = map.get(key).ok_or_else(|| missing(GAP_RECORD, key))?;
            text.trim()
                .parse::<u64>()
                .map_err(|_| SessionErrorKind::BadMetadata {
                    record: GAP_RECORD.into(),
                    key: key.into(),
                    expected: "a whole number from 0",
                    found: text.clone(),
                })
        };
        let gap = GapMark {
            start_ns: num("start_ns")?,
            dt_ns: num("dt_ns")?,
            samples: num("samples")?,
        };
        if gap.dt_ns == 0 {
            return Err(SessionErrorKind::BadMetadata {
                record: GAP_RECORD.into(),
                key: "dt_ns".into(),
                expected: "at least 1",
                found: "0".into(),
            });
        }
        Ok(gap)
    }
}

/// A file stored with the session (protocol, scene).
#[derive(Debug, Clone, PartialEq)]
pub struct SessionAttachment {
    /// Name (`scene.toml`, `protocol/<name>.toml`).
    pub name: String,
    /// Media type (`application/toml`).
    pub media_type: String,
    /// Device time it applies from, ns.
    pub log_time_ns: u64,
    /// Contents.
    pub data: Vec<u8>,
}

impl SessionAttachment {
    /// A TOML attachment (protocol or scene text).
    pub fn toml(name: &str, text: &str) -> Self {
        SessionAttachment {
            name: name.to_string(),
            media_type: TOML_MEDIA_TYPE.to_string(),
            log_time_ns: 0,
            data: text.as_bytes().to_vec(),
        }
    }
}

/// Chunk compression of a written session.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum SessionCompression {
    /// No compression (fastest to write and read).
    None,
    /// zstd (default: command and holding segments compress well).
    #[default]
    Zstd,
}

/// Everything known when a session starts.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SessionInfo {
    /// File-level metadata (free-form; `synthetic` = `true` for generated data).
    pub metadata: BTreeMap<String, String>,
    /// Rig calibration keys (`RigSettings` field names; see [`rig_map`]).
    pub rig: BTreeMap<String, String>,
    /// The sampled channels, one topic each.
    pub traces: Vec<TraceSpec>,
    /// Cells known at the start (more can be added while recording).
    pub cells: Vec<CellInfo>,
    /// Series known at the start (more can be added while recording).
    pub series: Vec<SeriesInfo>,
    /// Protocol and scene files.
    pub attachments: Vec<SessionAttachment>,
    /// Chunk compression.
    pub compression: SessionCompression,
}

impl SessionInfo {
    /// A session on `rig` with the four rig traces and nothing else yet.
    pub fn for_rig(rig: &RigSettings) -> Self {
        SessionInfo {
            rig: rig_map(rig),
            traces: TraceSpec::rig_defaults(),
            ..Default::default()
        }
    }
}

/// The rig record's keys for `rig`.
pub fn rig_map(rig: &RigSettings) -> BTreeMap<String, String> {
    let mut map = BTreeMap::new();
    map.insert("volts_per_um".into(), rig.volts_per_um.to_string());
    map.insert(
        "command_filter_hz".into(),
        rig.command_filter_hz.to_string(),
    );
    map.insert(
        "command_filter_poles".into(),
        rig.command_filter_poles.to_string(),
    );
    map.insert("travel_um".into(), rig.travel_um.to_string());
    map.insert(
        "mounting_angle_deg".into(),
        rig.mounting_angle_deg.to_string(),
    );
    map
}

/// Rig settings from a rig record's keys (missing keys keep their defaults).
pub fn rig_from_map(map: &BTreeMap<String, String>) -> Result<RigSettings, SessionErrorKind> {
    let mut rig = RigSettings::default();
    let num = |key: &str| parse_f64(map, RIG_RECORD, key);
    if let Some(v) = num("volts_per_um")? {
        rig.volts_per_um = v;
    }
    if let Some(v) = num("command_filter_hz")? {
        rig.command_filter_hz = v;
    }
    if let Some(v) = map.get("command_filter_poles") {
        rig.command_filter_poles = v.parse().map_err(|_| SessionErrorKind::BadMetadata {
            record: RIG_RECORD.into(),
            key: "command_filter_poles".into(),
            expected: "a whole number",
            found: v.clone(),
        })?;
    }
    if let Some(v) = num("travel_um")? {
        rig.travel_um = v;
    }
    if let Some(v) = num("mounting_angle_deg")? {
        rig.mounting_angle_deg = v;
    }
    Ok(rig)
}

pub(crate) fn parse_f64(
    map: &BTreeMap<String, String>,
    record: &str,
    key: &str,
) -> Result<Option<f64>, SessionErrorKind> {
    match map.get(key) {
        None => Ok(None),
        Some(text) => match text.trim().parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(Some(v)),
            _ => Err(SessionErrorKind::BadMetadata {
                record: record.into(),
                key: key.into(),
                expected: "a finite number",
                found: text.clone(),
            }),
        },
    }
}

pub(crate) fn parse_u32(
    map: &BTreeMap<String, String>,
    record: &str,
    key: &str,
) -> Result<Option<u32>, SessionErrorKind> {
    match map.get(key) {
        None => Ok(None),
        Some(text) => {
            text.trim()
                .parse::<u32>()
                .map(Some)
                .map_err(|_| SessionErrorKind::BadMetadata {
                    record: record.into(),
                    key: key.into(),
                    expected: "a whole number from 0",
                    found: text.clone(),
                })
        }
    }
}

const CELL_KEYS: [&str; 8] = [
    "group",
    "label",
    "worm",
    "neuron",
    "series_resistance_mohm",
    "capacitance_pf",
    "holding_mv",
    "synthetic",
];

impl CellInfo {
    /// The cell record's keys.
    pub fn to_map(&self) -> BTreeMap<String, String> {
        let mut map = self.extra.clone();
        map.insert("group".into(), self.group.to_string());
        map.insert("label".into(), self.label.clone());
        if let Some(w) = &self.worm {
            map.insert("worm".into(), w.clone());
        }
        if let Some(n) = &self.neuron {
            map.insert("neuron".into(), n.clone());
        }
        put_f64(
            &mut map,
            "series_resistance_mohm",
            self.series_resistance_mohm,
        );
        put_f64(&mut map, "capacitance_pf", self.capacitance_pf);
        put_f64(&mut map, "holding_mv", self.holding_mv);
        map.insert("synthetic".into(), self.synthetic.to_string());
        map
    }

    /// A cell from its record's keys.
    pub fn from_map(map: &BTreeMap<String, String>) -> Result<Self, SessionErrorKind> {
        let group =
            parse_u32(map, CELL_RECORD, "group")?.ok_or_else(|| missing(CELL_RECORD, "group"))?;
        let synthetic = match map.get("synthetic").map(String::as_str) {
            None | Some("false") => false,
            Some("true") => true,
            Some(other) => {
                return Err(SessionErrorKind::BadMetadata {
                    record: CELL_RECORD.into(),
                    key: "synthetic".into(),
                    expected: "true or false",
                    found: other.to_string(),
                });
            }
        };
        Ok(CellInfo {
            group,
            label: map.get("label").cloned().unwrap_or_default(),
            worm: map.get("worm").cloned(),
            neuron: map.get("neuron").cloned(),
            series_resistance_mohm: parse_f64(map, CELL_RECORD, "series_resistance_mohm")?,
            capacitance_pf: parse_f64(map, CELL_RECORD, "capacitance_pf")?,
            holding_mv: parse_f64(map, CELL_RECORD, "holding_mv")?,
            synthetic,
            extra: map
                .iter()
                .filter(|(k, _)| !CELL_KEYS.contains(&k.as_str()))
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect(),
        })
    }
}

impl SeriesInfo {
    /// The series record's keys.
    pub fn to_map(&self) -> BTreeMap<String, String> {
        let mut map: BTreeMap<String, String> = self
            .metadata
            .iter()
            .map(|(k, v)| (format!("{SERIES_META_PREFIX}{k}"), v.clone()))
            .collect();
        map.insert("group".into(), self.group.to_string());
        map.insert("series".into(), self.series.to_string());
        map.insert("label".into(), self.label.clone());
        if let Some(p) = &self.protocol {
            map.insert("protocol".into(), p.clone());
        }
        put_f64(
            &mut map,
            "series_resistance_mohm",
            self.amplifier.series_resistance_mohm,
        );
        put_f64(&mut map, "c_slow_pf", self.amplifier.c_slow_pf);
        put_f64(&mut map, "holding_mv", self.amplifier.holding_mv);
        map
    }

    /// A series from its record's keys.
    pub fn from_map(map: &BTreeMap<String, String>) -> Result<Self, SessionErrorKind> {
        let group = parse_u32(map, SERIES_RECORD, "group")?
            .ok_or_else(|| missing(SERIES_RECORD, "group"))?;
        let series = parse_u32(map, SERIES_RECORD, "series")?
            .ok_or_else(|| missing(SERIES_RECORD, "series"))?;
        Ok(SeriesInfo {
            group,
            series,
            label: map.get("label").cloned().unwrap_or_default(),
            protocol: map.get("protocol").cloned(),
            amplifier: AmplifierState {
                series_resistance_mohm: parse_f64(map, SERIES_RECORD, "series_resistance_mohm")?,
                c_slow_pf: parse_f64(map, SERIES_RECORD, "c_slow_pf")?,
                holding_mv: parse_f64(map, SERIES_RECORD, "holding_mv")?,
            },
            metadata: map
                .iter()
                .filter_map(|(k, v)| {
                    k.strip_prefix(SERIES_META_PREFIX)
                        .map(|k| (k.to_string(), v.clone()))
                })
                .collect(),
        })
    }
}

fn missing(record: &str, key: &str) -> SessionErrorKind {
    SessionErrorKind::BadMetadata {
        record: record.into(),
        key: key.into(),
        expected: "a value",
        found: "nothing".into(),
    }
}

fn put_f64(map: &mut BTreeMap<String, String>, key: &str, value: Option<f64>) {
    if let Some(v) = value {
        map.insert(key.into(), v.to_string());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cell_and_series_records_round_trip() {
        let cell = CellInfo {
            group: 2,
            label: "cell 3".into(),
            worm: Some("TU2769 #4".into()),
            neuron: Some("ALM".into()),
            series_resistance_mohm: Some(123.456),
            capacitance_pf: Some(0.87),
            holding_mv: Some(-60.0),
            synthetic: true,
            extra: [("temperature_c".to_string(), "21".to_string())].into(),
        };
        assert_eq!(CellInfo::from_map(&cell.to_map()).unwrap(), cell);
        let series = SeriesInfo {
            group: 2,
            series: 1,
            label: "steps".into(),
            protocol: Some("protocol/steps.toml".into()),
            amplifier: AmplifierState {
                series_resistance_mohm: Some(0.1 + 0.2),
                c_slow_pf: None,
                holding_mv: Some(-60.0),
            },
            metadata: [("group".to_string(), "looks like a key".to_string())].into(),
        };
        assert_eq!(SeriesInfo::from_map(&series.to_map()).unwrap(), series);
    }

    #[test]
    fn bad_metadata_values_name_record_key_and_value() {
        let mut map = CellInfo::default().to_map();
        map.insert("holding_mv".into(), "minus sixty".into());
        let err = CellInfo::from_map(&map).unwrap_err().to_string();
        assert!(
            err.contains("wormtouch.cell") && err.contains("holding_mv"),
            "{err}"
        );
        assert!(err.contains("minus sixty"), "{err}");
        let rig = rig_from_map(&rig_map(&RigSettings::default())).unwrap();
        assert_eq!(rig, RigSettings::default());
    }
}
