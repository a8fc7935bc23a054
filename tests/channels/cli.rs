//! `wormtouch predict` end to end: JSON keys of the issue, CSV, bad input.

use std::process::Command;

use super::*;

const BIN: &str = env!("CARGO_BIN_EXE_wormtouch");

fn protocol_file(dir: &std::path::Path) -> PathBuf {
    let p = dir.join("step.toml");
    std::fs::write(
        &p,
        "name = \"10 um step\"\n[[segment]]\nkind = \"hold\"\ndepth_um = 0.0\nduration_ms = 20.0\n\
         [[segment]]\nkind = \"step\"\nto_um = 10.0\nduration_ms = 60.0\n\
         [[segment]]\nkind = \"step\"\nto_um = 0.0\nduration_ms = 60.0\n",
    )
    .unwrap();
    p
}

fn scene_file(dir: &std::path::Path) -> PathBuf {
    let p = dir.join("scene.toml");
    std::fs::write(&p, "[mechanics]\npreset = \"fast\"\n").unwrap();
    p
}

#[test]
fn predict_protocol_json_has_the_contract_keys() {
    let _ = library(); // build the cached library first (shared with the other tests)
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(BIN)
        .args(["predict", "--protocol"])
        .arg(protocol_file(dir.path()))
        .arg("--scene")
        .arg(scene_file(dir.path()))
        .args(["--realizations", "2", "--seed", "3", "--json", "--cache"])
        .arg(cache_dir())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(doc["scene_key"].as_str().is_some_and(|k| k.len() == 64));
    assert!(doc["wall_s"].as_f64().is_some());
    let sweep = &doc["sweeps"][0];
    for key in ["t_ms", "depth_um", "current_mean_pa", "current_sd_pa"] {
        assert_eq!(sweep[key].as_array().map(Vec::len), Some(1400), "{key}");
    }
    let peaks = sweep["peaks"].as_array().unwrap();
    assert_eq!(peaks.len(), 2);
    assert_eq!(peaks[0]["kind"], "on");
    assert_eq!(peaks[1]["kind"], "off");
    assert!(peaks[0]["current_pa"].as_f64().unwrap() < -5.0);
    assert!(peaks[0]["t_ms"].as_f64().unwrap() > 20.0);
}

#[test]
fn predict_writes_csv_and_refuses_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(BIN)
        .args(["predict", "--protocol", "/nonexistent/p.toml"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/p.toml"));
    let _ = library();
    let csv = dir.path().join("out.csv");
    let out = Command::new(BIN)
        .args(["predict", "--protocol"])
        .arg(protocol_file(dir.path()))
        .arg("--scene")
        .arg(scene_file(dir.path()))
        .args(["--realizations", "1", "--csv"])
        .arg(&csv)
        .arg("--cache")
        .arg(cache_dir())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("sweep,t_ms,depth_um,current_mean_pa,current_sd_pa\n"));
    assert_eq!(text.lines().count(), 1401);
}

#[test]
fn predict_replays_the_demo_recording_from_its_command() {
    let _ = library();
    let dir = tempfile::tempdir().unwrap();
    let demo = concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/demo.mcap");
    let out = Command::new(BIN)
        .args([
            "predict",
            "--recording",
            demo,
            "--series",
            "1",
            "--drive",
            "command",
        ])
        .arg("--scene")
        .arg(scene_file(dir.path()))
        .args(["--realizations", "1", "--json", "--cache"])
        .arg(cache_dir())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(doc["drive"], "command");
    let sweeps = doc["sweeps"].as_array().unwrap();
    assert!(!sweeps.is_empty());
    // Deeper sweeps answer with larger on-currents.
    let on = |s: &serde_json::Value| s["peaks"][0]["current_pa"].as_f64().unwrap();
    assert!(on(sweeps.last().unwrap()) < on(&sweeps[0]));
    // A series that does not exist is bad input, named.
    let out = Command::new(BIN)
        .args(["predict", "--recording", demo, "--series", "99"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cell 1 series 99: cell 1 has"));
}

/// A one-sweep MCAP session whose command (a 10 µm step) and photodiode (a slower,
/// shallower move to 9.6 µm, read through an offset) differ, with the rig's calibration
/// in its `rig.*` metadata when `calibrated`. Returns the file, the command in µm and the
/// photodiode's true depth in µm.
fn drive_recording(
    dir: &std::path::Path,
    calibrated: bool,
    rig: &wormtouch::rig::RigSettings,
    pd: &wormtouch::rig::PhotodiodeCalibration,
) -> (PathBuf, Vec<f64>, Vec<f64>) {
    use std::collections::BTreeMap;
    use wormtouch::sources::mcap_session::{SessionCompression, write_recording};
    use wormtouch::sources::{
        AmplifierState, Group, Recording, Series, SourceFormat, Sweep, Trace, TraceKind,
    };
    let n = 1500;
    let command_um: Vec<f64> = (0..n)
        .map(|i| if (200..1000).contains(&i) { 10.0 } else { 0.0 })
        .collect();
    // The probe's measured motion: a first-order lag (τ = 1 ms) towards 9.6 µm.
    let mut pd_um = Vec::with_capacity(n);
    let mut x = 0.0f64;
    for c in &command_um {
        x += (0.96 * c - x) * (1.0 - (-0.1f64).exp());
        pd_um.push(x);
    }
    // Volts as the photodiode reads them: depth = (V − offset) · gain · cos(angle).
    let scale = pd.axial_um_per_volt * pd.mounting_angle_deg.to_radians().cos();
    let pd_v: Vec<f64> = pd_um.iter().map(|d| pd.offset_v + d / scale).collect();
    let trace = |label: &str, unit: &str, kind, samples| Trace {
        label: label.into(),
        unit: unit.into(),
        kind,
        sample_interval_s: 1.0 / RATE,
        t0_s: 0.0,
        samples,
    };
    let sweep = Sweep {
        label: "10 um step".into(),
        start_s: 0.0,
        traces: vec![
            trace(
                "stim",
                "V",
                TraceKind::Command,
                command_um.iter().map(|d| d * rig.volts_per_um).collect(),
            ),
            trace("PD", "V", TraceKind::Photodiode, pd_v),
            trace("Imon", "A", TraceKind::Current, vec![-5e-12; n]),
        ],
        rebuilt: vec![],
        gaps: Vec::new(),
    };
    let metadata: BTreeMap<String, String> = if calibrated {
        wormtouch::rig::RigCalibration {
            settings: rig.clone(),
            photodiode: Some(pd.clone()),
        }
        .to_metadata()
        .into_iter()
        .map(|(k, v)| (format!("rig.{k}"), v))
        .collect()
    } else {
        BTreeMap::new()
    };
    let rec = Recording {
        path: "drive.mcap".into(),
        format: SourceFormat::Synthetic,
        groups: vec![Group {
            label: "cell 1".into(),
            series: vec![Series {
                label: "step".into(),
                sweeps: vec![sweep],
                amplifier: AmplifierState {
                    series_resistance_mohm: Some(10.0),
                    c_slow_pf: Some(1.0),
                    holding_mv: Some(-60.0),
                },
                metadata: BTreeMap::new(),
            }],
        }],
        metadata,
        warnings: Vec::new(),
    };
    let file = dir.join(if calibrated {
        "calibrated.mcap"
    } else {
        "uncalibrated.mcap"
    });
    write_recording(&file, &rec, &[], SessionCompression::None).expect("write session");
    (file, command_um, pd_um)
}

/// `wormtouch predict --recording` with the given extra arguments: the JSON document.
fn predict_recording(
    file: &std::path::Path,
    dir: &std::path::Path,
    extra: &[&str],
) -> serde_json::Value {
    let out = Command::new(BIN)
        .args(["predict", "--recording"])
        .arg(file)
        .args(extra)
        .arg("--scene")
        .arg(scene_file(dir))
        .args(["--realizations", "1", "--json", "--cache"])
        .arg(cache_dir())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn depth_of(doc: &serde_json::Value) -> Vec<f64> {
    doc["sweeps"][0]["depth_um"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect()
}

#[test]
fn predict_drives_from_the_calibrated_photodiode_or_the_filtered_command() {
    let _ = library();
    let dir = tempfile::tempdir().unwrap();
    // A rig that differs from the defaults, so the recording's own settings must be used.
    let rig = wormtouch::rig::RigSettings {
        volts_per_um: 0.5,
        command_filter_hz: 1000.0,
        command_filter_poles: 4,
        ..Default::default()
    };
    let pd = wormtouch::rig::PhotodiodeCalibration {
        axial_um_per_volt: 12.5,
        offset_v: 0.2,
        mounting_angle_deg: 17.0,
        steps_um: vec![0.0, 5.0, 10.0],
        levels_v: vec![0.2, 0.2 + 5.0 / 11.954, 0.2 + 10.0 / 11.954],
        rms_residual_um: 0.01,
    };
    let (file, command_um, pd_um) = drive_recording(dir.path(), true, &rig, &pd);

    // Default with a calibrated photodiode: the photodiode, in calibrated µm.
    let doc = predict_recording(&file, dir.path(), &[]);
    assert_eq!(doc["drive"], "photodiode");
    let depth = depth_of(&doc);
    assert_eq!(depth.len(), pd_um.len());
    let worst = depth
        .iter()
        .zip(&pd_um)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-9, "photodiode depth off by {worst} µm");
    let explicit = predict_recording(&file, dir.path(), &["--drive", "photodiode"]);
    assert_eq!(depth_of(&explicit), depth);

    // The command drive: the command (V → µm at the recording's 0.5 V/µm) through the
    // recording's 4-pole 1 kHz filter; the filter's undershoot after the release reads
    // as depth 0 (the bead has left the worm).
    let doc = predict_recording(&file, dir.path(), &["--drive", "command"]);
    assert_eq!(doc["drive"], "command");
    let depth_c = depth_of(&doc);
    let filtered = CommandFilter::new(1000.0, 4, RATE)
        .unwrap()
        .filter(&command_um);
    assert!(
        filtered.iter().any(|&w| w < -0.01),
        "the filter undershoots"
    );
    let expected: Vec<f64> = filtered.iter().map(|w| w.max(0.0)).collect();
    let (at, worst) = depth_c
        .iter()
        .zip(&expected)
        .map(|(a, b)| (a - b).abs())
        .enumerate()
        .fold((0, 0.0), |m, (i, d)| if d > m.1 { (i, d) } else { m });
    assert!(
        worst < 1e-9,
        "command depth off by {worst} µm at sample {at}: {} vs {}",
        depth_c[at],
        expected[at]
    );
    // The plateau is the command's 10 µm, not the photodiode's 9.6 µm, and the two
    // drives predict different currents.
    assert!((depth_c[900] - 10.0).abs() < 1e-6 && (depth[900] - 9.6).abs() < 1e-6);
    let on = |d: &serde_json::Value| d["sweeps"][0]["peaks"][0]["current_pa"].as_f64().unwrap();
    let pd_doc = predict_recording(&file, dir.path(), &[]);
    assert!(on(&doc) < -5.0 && on(&pd_doc) < -5.0);
    assert_ne!(on(&doc), on(&pd_doc));

    // Without a calibration the default is the command, and the photodiode is refused.
    // (Its command is written at the default 0.418 V/µm, which the CLI then assumes.)
    let (bare, _, _) = drive_recording(dir.path(), false, &Default::default(), &pd);
    assert_eq!(
        predict_recording(&bare, dir.path(), &[])["drive"],
        "command"
    );
    let out = Command::new(BIN)
        .args(["predict", "--recording"])
        .arg(&bare)
        .args(["--drive", "photodiode"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no photodiode calibration"));
}
