//! `wormtouch calibrate` on photodiode calibration sessions written by the MCAP writer.

use std::collections::BTreeMap;

use wormtouch::rig::RigSettings;
use wormtouch::sources::mcap_session::{SessionCompression, write_recording};
use wormtouch::sources::{
    AmplifierState, Group, Recording, Series, SourceFormat, Sweep, Trace, TraceKind,
};

use super::{stderr, stdout, wormtouch};

const GAIN_V_PER_AXIAL_UM: f64 = 0.38;

/// Photodiode volts for a commanded depth waveform: through the command filter, seen along
/// the 17°-tilted axis, plus a deterministic ripple as noise.
fn photodiode(command_um: &[f64], offset_v: f64) -> Vec<f64> {
    let cos = 17f64.to_radians().cos();
    RigSettings::default()
        .motion(command_um, 1e4)
        .unwrap()
        .iter()
        .enumerate()
        .map(|(i, d)| {
            offset_v + GAIN_V_PER_AXIAL_UM * d / cos + 0.02 * ((i * 7919 % 13) as f64 - 6.0) / 6.0
        })
        .collect()
}

fn pd_sweep(k: usize, samples: Vec<f64>) -> Sweep {
    Sweep {
        label: format!("calib {}", k + 1),
        start_s: 2.0 * k as f64,
        traces: vec![Trace {
            label: "PD".into(),
            unit: "V".into(),
            kind: TraceKind::Photodiode,
            sample_interval_s: 1e-4,
            t0_s: 0.0,
            samples,
        }],
        rebuilt: vec![],
        gaps: Vec::new(),
    }
}

fn write(dir: &std::path::Path, name: &str, sweeps: Vec<Sweep>) -> String {
    let rec = Recording {
        path: name.into(),
        format: SourceFormat::Synthetic,
        groups: vec![Group {
            label: "rig".into(),
            series: vec![Series {
                label: "PD calibration".into(),
                sweeps,
                amplifier: AmplifierState::default(),
                metadata: BTreeMap::new(),
            }],
        }],
        metadata: BTreeMap::new(),
        warnings: Vec::new(),
    };
    let path = dir.join(name);
    write_recording(&path, &rec, &[], SessionCompression::None).unwrap();
    path.display().to_string()
}

fn factor(out: &std::process::Output) -> f64 {
    assert!(out.status.success(), "{}", stderr(out));
    let doc: serde_json::Value = serde_json::from_str(&stdout(out)).unwrap();
    let f = doc["calibration"]["axial_um_per_volt"].as_f64().unwrap();
    assert_eq!(
        doc["metadata"]["photodiode_axial_um_per_volt"],
        f.to_string()
    );
    f
}

#[test]
fn calibrate_one_sweep_per_step_and_staircase() {
    let dir = tempfile::tempdir().unwrap();
    let steps = [0.0, 2.5, 5.0, 7.5, 10.0];
    let per_step: Vec<Sweep> = steps
        .iter()
        .enumerate()
        .map(|(k, &s)| {
            let cmd: Vec<f64> = (0..3000).map(|i| if i >= 500 { s } else { 0.0 }).collect();
            pd_sweep(k, photodiode(&cmd, 0.1 * k as f64))
        })
        .collect();
    let file = write(dir.path(), "per_step.mcap", per_step);
    let f = factor(&wormtouch(&["calibrate", &file, "--json"]));
    assert!((f * GAIN_V_PER_AXIAL_UM - 1.0).abs() < 0.005, "{f}");

    let stair: Vec<f64> = steps
        .iter()
        .flat_map(|&s| std::iter::repeat_n(s, 2000))
        .collect();
    let file = write(
        dir.path(),
        "stair.mcap",
        vec![pd_sweep(0, photodiode(&stair, -0.2))],
    );
    let f = factor(&wormtouch(&["calibrate", &file, "--json"]));
    assert!((f * GAIN_V_PER_AXIAL_UM - 1.0).abs() < 0.005, "{f}");
    let text = stdout(&wormtouch(&["calibrate", &file]));
    assert!(text.contains("staircase in one sweep"), "{text}");

    // Wrong step count and a missing series are bad input (exit 2) naming the file.
    let o = wormtouch(&["calibrate", &file, "--steps", "0,5"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("found 5 plateaus"), "{}", stderr(&o));
    let o = wormtouch(&["calibrate", &file, "--series", "3"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("cell 1 series 3: cell 1 has 1 series"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn calibration_is_saved_with_a_recording_and_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let steps = [0.0, 2.5, 5.0, 7.5, 10.0];
    let stair: Vec<f64> = steps
        .iter()
        .flat_map(|&s| std::iter::repeat_n(s, 2000))
        .collect();
    let file = write(
        dir.path(),
        "stair.mcap",
        vec![pd_sweep(0, photodiode(&stair, 0.1))],
    );
    let out = dir.path().join("calibrated.mcap");
    let out_s = out.to_str().unwrap().to_string();
    let o = wormtouch(&[
        "calibrate",
        &file,
        "--json",
        "--apply-to",
        &file,
        "--out",
        &out_s,
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let fitted = factor(&o);
    // The copy carries the calibration in its `rig.*` metadata, and reads back exactly.
    let copy = wormtouch::sources::open_recording(&out).unwrap();
    let map: BTreeMap<String, String> = copy
        .metadata
        .iter()
        .filter_map(|(k, v)| k.strip_prefix("rig.").map(|k| (k.to_string(), v.clone())))
        .collect();
    let rig = wormtouch::rig::RigCalibration::from_metadata(&map).unwrap();
    let pd = rig.photodiode.expect("photodiode calibration saved");
    assert_eq!(pd.axial_um_per_volt, fitted);
    assert!((pd.axial_um_per_volt * GAIN_V_PER_AXIAL_UM - 1.0).abs() < 0.005);
    // Samples are copied unchanged.
    let original = wormtouch::sources::open_recording(std::path::Path::new(&file)).unwrap();
    assert_eq!(copy.groups, original.groups);
}
