//! Names in an NWB file as pynwb writes them (NWB 2.x core, hdmf-common), and the
//! wormtouch-specific attributes that let [`super::read_nwb`] restore a `Recording`.

/// The NWB core version the files declare (pynwb 4.2's schema, which validates them).
pub const NWB_VERSION: &str = "2.11.0";

/// Paths of the fixed groups of an NWBFile.
pub mod path {
    /// Raw acquired data (the current, the photodiode, other traces).
    pub const ACQUISITION: &str = "/acquisition";
    /// Stimuli presented (the piezo command, rebuilt DA outputs).
    pub const PRESENTATION: &str = "/stimulus/presentation";
    /// Devices (amplifier, piezo stack, photodiode).
    pub const DEVICES: &str = "/general/devices";
    /// Electrodes and the icephys tables.
    pub const ICEPHYS: &str = "/general/intracellular_ephys";
    /// The IntracellularRecordingsTable.
    pub const RECORDINGS: &str = "/general/intracellular_ephys/intracellular_recordings";
    /// The SimultaneousRecordingsTable.
    pub const SIMULTANEOUS: &str = "/general/intracellular_ephys/simultaneous_recordings";
    /// The SequentialRecordingsTable.
    pub const SEQUENTIAL: &str = "/general/intracellular_ephys/sequential_recordings";
    /// Processing modules.
    pub const PROCESSING: &str = "/processing";
    /// Time intervals (TimeIntervals tables).
    pub const INTERVALS: &str = "/intervals";
    /// The standard TimeIntervals table of spans to leave out of analyses: wormtouch's
    /// sample gaps (samples lost inside a sweep, filled by the reader).
    pub const INVALID_TIMES: &str = "/intervals/invalid_times";
}

/// Gap-table column: the sweep (a row of the SimultaneousRecordingsTable).
pub const COL_GAP_SWEEP_ROW: &str = "simultaneous_recording";
/// Gap-table column: `cell.series.sweep` of the sweep.
pub const COL_GAP_SWEEP: &str = "sweep";
/// Gap-table column: the gap's first missing sample, s from the sweep start (exact).
pub const COL_GAP_START_IN_SWEEP: &str = "start_in_sweep_s";
/// Gap-table column: samples lost per trace.
pub const COL_GAP_SAMPLES: &str = "lost_samples";
/// Gap-table column: the sample interval of the lost samples, s.
pub const COL_GAP_INTERVAL: &str = "sample_interval_s";

/// Root attribute: JSON object of the recording's file-level metadata (the rig keys
/// `rig.*` among them), so a re-read recording is read with the same rig.
pub const ATTR_METADATA: &str = "wormtouch_metadata";
/// Root attribute: JSON array of the input files, in order.
pub const ATTR_SOURCES: &str = "wormtouch_sources";
/// TimeSeries attribute: `cell.series.sweep` (from 1, in the export's numbering).
pub const ATTR_SWEEP: &str = "wormtouch_sweep";
/// TimeSeries attribute: the trace label as stored in the input.
pub const ATTR_LABEL: &str = "wormtouch_label";
/// TimeSeries attribute: the trace kind (`current`, `command`, `photodiode`, …) or
/// `rebuilt` / `photodiode-um` for derived series.
pub const ATTR_KIND: &str = "wormtouch_kind";
/// TimeSeries attribute: the unit as the input stored it (`A`, `V`).
pub const ATTR_UNIT: &str = "wormtouch_unit";
/// TimeSeries attribute: first sample's time from the sweep start, s.
pub const ATTR_T0: &str = "wormtouch_t0_s";
/// TimeSeries attribute: the sweep's start from the recording start, s.
pub const ATTR_SWEEP_START: &str = "wormtouch_sweep_start_s";
/// TimeSeries attribute: the sweep's label.
pub const ATTR_SWEEP_LABEL: &str = "wormtouch_sweep_label";
/// TimeSeries attribute: the trace's position among its sweep's traces, from 0.
pub const ATTR_TRACE_INDEX: &str = "wormtouch_trace_index";
/// Rebuilt-output attribute: the DA channel.
pub const ATTR_DAC: &str = "wormtouch_dac_channel";
/// Rebuilt-output attribute: its position in the stimulus description, from 1.
pub const ATTR_POSITION: &str = "wormtouch_position";
/// Rebuilt-output attribute: 1 when it is the amplifier's own command.
pub const ATTR_AMP_COMMAND: &str = "wormtouch_amplifier_command";

/// Sequential-recordings column: the series' metadata as a JSON object.
pub const COL_SERIES_METADATA: &str = "wormtouch_metadata";
/// Sequential-recordings column: series resistance, MΩ (NaN: unknown).
pub const COL_RS: &str = "series_resistance_mohm";
/// Sequential-recordings column: C-slow, pF (NaN: unknown).
pub const COL_CSLOW: &str = "c_slow_pf";
/// Sequential-recordings column: holding potential, mV (NaN: unknown).
pub const COL_HOLDING: &str = "holding_potential_mv";

/// The NWB unit name of an SI unit symbol (`A` → `amperes`), else the symbol itself.
pub fn nwb_unit(unit: &str) -> &str {
    match unit {
        "A" => "amperes",
        "V" => "volts",
        "s" => "seconds",
        "m" => "meters",
        "Ohm" | "Ω" => "ohms",
        "F" => "farads",
        "N" => "newtons",
        other => other,
    }
}

/// The SI symbol of an NWB unit name (`amperes` → `A`), else the name itself.
pub fn si_unit(unit: &str) -> &str {
    match unit {
        "amperes" => "A",
        "volts" => "V",
        "seconds" => "s",
        "meters" => "m",
        "ohms" => "Ohm",
        "farads" => "F",
        "newtons" => "N",
        other => other,
    }
}

/// A random (version 4) UUID, as NWB's `object_id` and `identifier` are.
pub fn uuid4() -> String {
    use rand::RngExt as _;
    let mut b: [u8; 16] = rand::rng().random();
    b[6] = (b[6] & 0x0f) | 0x40;
    b[8] = (b[8] & 0x3f) | 0x80;
    let h: Vec<String> = b.iter().map(|x| format!("{x:02x}")).collect();
    format!(
        "{}-{}-{}-{}-{}",
        h[0..4].concat(),
        h[4..6].concat(),
        h[6..8].concat(),
        h[8..10].concat(),
        h[10..16].concat()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uuid4_has_the_version_and_variant_bits() {
        let u = uuid4();
        assert_eq!(u.len(), 36);
        let parts: Vec<&str> = u.split('-').collect();
        assert_eq!(
            parts.iter().map(|p| p.len()).collect::<Vec<_>>(),
            [8, 4, 4, 4, 12]
        );
        assert!(parts[2].starts_with('4'), "{u}");
        assert!("89ab".contains(&parts[3][..1]), "{u}");
        assert_ne!(uuid4(), u);
    }

    #[test]
    fn units_map_both_ways() {
        for u in ["A", "V", "s", "m", "F", "N"] {
            assert_eq!(si_unit(nwb_unit(u)), u);
        }
        assert_eq!(nwb_unit("um"), "um");
    }
}
