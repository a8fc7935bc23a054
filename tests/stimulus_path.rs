//! One stimulus path: `predict --recording`, the replay view, the live stage's streaming
//! converter and the library's `stimulus::sweep_stimulus` give the model identical input for
//! the same sweep.

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::process::Command;

use wormtouch::rig::RigSettings;
use wormtouch::scene::Scene;
use wormtouch::stimulus::{self, CommandToDepth, Drive, read_recording, sweep_stimulus};
use wormtouch::tui::{RecordingSource, SweepSource};

const BIN: &str = env!("CARGO_BIN_EXE_wormtouch");

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// The JSON document `wormtouch ARGS...` prints, after checking it succeeded.
fn json_of(args: &[&str]) -> serde_json::Value {
    let out = Command::new(BIN).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The depth `predict --recording FILE --json` fed the model for every sweep of a series.
fn predicted_depths(file: &Path, extra: &[&str]) -> Vec<Vec<f64>> {
    let cache = tempfile::tempdir().unwrap();
    let mut args = vec![
        "predict".to_string(),
        "--recording".into(),
        file.display().to_string(),
    ];
    args.extend(extra.iter().map(|a| a.to_string()));
    args.extend(["--realizations", "1", "--json", "--cache"].map(String::from));
    args.push(cache.path().display().to_string());
    let doc = json_of(&args.iter().map(String::as_str).collect::<Vec<_>>());
    doc["sweeps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            s["depth_um"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect()
        })
        .collect()
}

/// Checks the three paths on every sweep of cell 1 series 1 of `file`, read with `profile`.
fn same_input_everywhere(file: &Path, profile: Option<&Path>, scene: &Scene) {
    let profile_settings = profile.map(|p| Scene::read_rig_profile(p).unwrap());
    let (rec, rig) = read_recording(file, profile_settings.as_ref(), None, &scene.rig).unwrap();
    let series = &rec.groups[0].series[0];
    let library: Vec<_> = series
        .sweeps
        .iter()
        .map(|w| sweep_stimulus(series, w, &rig, Drive::Command, "t").unwrap())
        .collect();
    assert!(library.iter().any(|s| s.depth_um.iter().any(|&d| d > 1.0)));

    // The replay view drives the model with exactly these samples.
    let mut source = RecordingSource::new(rec.clone(), rig.clone());
    for (k, want) in library.iter().enumerate() {
        let data = source.load(0, k);
        let (drive, rate) = data.drive_um.expect("the replay view has a drive");
        assert_eq!(rate, want.sample_rate_hz);
        assert_eq!(
            drive.as_slice(),
            want.depth_um.as_slice(),
            "sweep {}",
            k + 1
        );
    }

    // The live stage's converter, block by block, gives the same samples.
    for (k, want) in library.iter().enumerate() {
        let command = series.sweeps[k]
            .trace(wormtouch::sources::TraceKind::Command)
            .expect("a command trace");
        let mut conv = CommandToDepth::new(&rig.settings, command.sample_rate_hz()).unwrap();
        let mut streamed = Vec::new();
        for block in command.samples.chunks(97) {
            conv.extend(block, &mut streamed);
        }
        assert_eq!(streamed, want.depth_um, "sweep {}", k + 1);
    }

    // `predict --recording` fed the model the same samples (the predictor clamps depths
    // below 0 to 0: the bead has left the worm). They travel through JSON, whose reader
    // (serde_json without `float_roundtrip`) may land one ulp off: equal to 2 ulp.
    let mut args: Vec<String> = Vec::new();
    if let Some(p) = profile {
        args.push("--rig".into());
        args.push(p.display().to_string());
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let predicted = predicted_depths(file, &args);
    assert_eq!(predicted.len(), library.len());
    for (k, (got, want)) in predicted.iter().zip(&library).enumerate() {
        let want: Vec<f64> = want.depth_um.iter().map(|d| d.max(0.0)).collect();
        assert_eq!(got.len(), want.len(), "sweep {}", k + 1);
        let ulps = |a: f64, b: f64| (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs();
        if let Some(i) = (0..got.len()).find(|&i| got[i] != want[i] && ulps(got[i], want[i]) > 2) {
            panic!(
                "sweep {}: sample {i}: predict {} library {}",
                k + 1,
                got[i],
                want[i]
            );
        }
    }
}

#[test]
fn the_demo_gives_the_model_the_same_input_on_every_path() {
    let demo = repo("recordings/demo.mcap");
    let plain = wormtouch::sources::open_recording(&demo).unwrap();
    let scene = wormtouch::tui::replay::recording_scene(&demo, &plain)
        .unwrap()
        .unwrap()
        .scene;
    same_input_everywhere(&demo, None, &scene);
}

#[test]
fn an_efference_copy_is_the_depth_and_a_dac_command_is_filtered() {
    // The same recorded command read by the paper's rig (a DAC command: filtered here) and
    // by a profile that says it is an efference copy (taken after the filter: not again).
    let demo = repo("recordings/demo.mcap");
    let copy = RigSettings {
        command_is_filtered: true,
        ..RigSettings::default()
    };
    let (rec, rig) = read_recording(&demo, Some(&copy), None, &RigSettings::default()).unwrap();
    let series = &rec.groups[0].series[0];
    let sweep = series.sweeps.last().unwrap();
    let s = sweep_stimulus(series, sweep, &rig, Drive::Command, "t").unwrap();
    let command = sweep.trace(wormtouch::sources::TraceKind::Command).unwrap();
    for (d, v) in s.depth_um.iter().zip(&command.samples) {
        assert_eq!(*d, v / 0.418);
    }
    assert_eq!(
        s.source,
        stimulus::StimulusSource::CommandTrace {
            label: command.label.clone(),
            filtered: false
        }
    );
}

#[test]
fn the_trn_rig_fixture_gives_the_model_the_same_input_on_every_path() {
    // The lab's layout (rigs/goodman-lab.toml): trace 2 is the command's efference copy,
    // taken after the LPF-8, so the depth is trace 2 / 0.408 V/µm, not filtered again.
    let fixture = repo("tests/data/heka/trn_rig_le.dat");
    let profile = repo("rigs/goodman-lab.toml");
    same_input_everywhere(&fixture, Some(&profile), &Scene::default());
    let lab = Scene::read_rig_profile(&profile).unwrap();
    let (rec, rig) = read_recording(&fixture, Some(&lab), None, &RigSettings::default()).unwrap();
    let series = &rec.groups[0].series[0];
    let sweep = &series.sweeps[0];
    let s = sweep_stimulus(series, sweep, &rig, Drive::Command, "t").unwrap();
    for (d, v) in s.depth_um.iter().zip(&sweep.traces[1].samples) {
        assert_eq!(*d, v / 0.408);
    }
    // Without the profile's trace layout trace 2 is not known to be the command; with the
    // profile's stimulator channel and no command trace, the .pgf's DA 0 output is rebuilt
    // and filtered: the same stimulus up to the recorded copy's noise.
    let no_command = wormtouch::rig::parse_trace_overrides("command=none").unwrap();
    let (rec, rig) = read_recording(
        &fixture,
        Some(&lab),
        Some(&no_command),
        &RigSettings::default(),
    )
    .unwrap();
    let series = &rec.groups[0].series[0];
    let rebuilt = sweep_stimulus(series, &series.sweeps[0], &rig, Drive::Command, "t").unwrap();
    assert_eq!(
        rebuilt.source,
        stimulus::StimulusSource::Rebuilt { dac_channel: 0 }
    );
    let worst = rebuilt
        .depth_um
        .iter()
        .zip(&s.depth_um)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(worst < 0.05, "rebuilt vs recorded copy: {worst} µm");
}

/// `wormtouch predict --recording FILE ARGS...`: exit code and stderr.
fn predict_fails(file: &Path, args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(BIN)
        .arg("predict")
        .arg("--recording")
        .arg(file)
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_series_without_a_stimulus_is_said_and_never_predicted() {
    // A voltage-clamp bundle whose .pgf drives the amplifier and a fast-application device:
    // no profile names a stimulator channel, so there is no stimulus (it used to be
    // predicted from a rebuilt output: "deepest 0.03 µm").
    let (code, err) = predict_fails(&repo("tests/data/heka/load-heka-python__1.dat"), &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("cell 1 series 1: no stimulus channel: a voltage-clamp series with no command trace (traces: I-mon [A], V-mon [V])"),
        "{err}"
    );
    assert!(
        err.contains("the rig profile names no stimulator DA channel"),
        "{err}"
    );
    // Current clamp: the amplifier's command only.
    let (code, err) = predict_fails(&repo("tests/data/heka/patchview__test_singleFP.dat"), &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("no stimulus channel: a current-clamp series"),
        "{err}"
    );
    assert!(err.contains("DA 3 (A, the amplifier's command)"), "{err}");
    // The lab's layout by position on a file whose trace 2 is the amplifier's V-mon: not
    // taken for the command.
    let (code, err) = predict_fails(
        &repo("tests/data/heka/load-heka-python__1.dat"),
        &["--trace", "current=1,command=2"],
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("no stimulus channel"), "{err}");
}

#[test]
fn a_unit_that_contradicts_its_role_is_refused() {
    let fixture = repo("tests/data/heka/trn_rig_le.dat");
    let profile = repo("rigs/goodman-lab.toml").display().to_string();
    let (code, err) = predict_fails(&fixture, &["--rig", &profile, "--trace", "current=2"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("cell 1 series 1 sweep 1: trace 2")
            && err.contains("unit is \"V\" where \"A\" was expected"),
        "{err}"
    );
    let (code, err) = predict_fails(&fixture, &["--trace", "current=1,piezo=2"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("unknown role \"piezo\""), "{err}");
    let (code, err) = predict_fails(&fixture, &["--rig", "/nonexistent/rig.toml"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("/nonexistent/rig.toml"), "{err}");
}

#[test]
fn qc_and_inspect_read_the_traces_by_the_profile() {
    // With the lab's layout, trace 2 of the fixture is the command and trace 3 the
    // photodiode (their labels alone would not say so).
    let fixture = repo("tests/data/heka/trn_rig_le.dat");
    let profile = repo("rigs/goodman-lab.toml").display().to_string();
    let doc = json_of(&[
        "inspect",
        &fixture.display().to_string(),
        "--json",
        "--rig",
        &profile,
    ]);
    let traces = &doc["groups"][0]["series"][0]["sweeps"][0]["traces"];
    let kinds: Vec<&str> = (0..3)
        .map(|i| traces[i]["kind"].as_str().unwrap())
        .collect();
    assert_eq!(kinds, ["current", "command", "photodiode"]);
    let out = Command::new(BIN)
        .args([
            "qc",
            &fixture.display().to_string(),
            "--json",
            "--trace",
            "current=2",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("where \"A\" was expected"));
}
