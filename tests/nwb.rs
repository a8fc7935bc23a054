//! `wormtouch export --nwb`: the demo session, the three public Patchmaster bundles and the
//! TRN-rig fixture (with `--qc --measure --predict`) exported by the real binary, then
//! * read back by wormtouch (`open_recording`, `inspect`, `qc`, the replay view's source)
//!   and compared with what the input's own reader reads, sample for sample;
//! * read by pynwb (`tests/py/nwb_check.py`): samples, rates and starting times against
//!   the input's, the icephys tables' links, pynwb's validator and nwbinspector;
//!
//! plus partial sweeps (left out, named, counted) and bad input (a clear error, no output).

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "support/python.rs"]
mod python;

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use wormtouch::analysis::is_current_clamp;
use wormtouch::rig::{RigCalibration, RigSettings};
use wormtouch::scene::Scene;
use wormtouch::sources::mcap_session::{SessionCompression, kind_name, write_recording};
use wormtouch::sources::{
    Recording, RecordingIndex, SampleGap, SourceFormat, Sweep, TraceKind, open_recording,
};
use wormtouch::stimulus::{RecordingRig, read_recording};
use wormtouch::tui::{RecordingSource, SweepSource};

const BIN: &str = env!("CARGO_BIN_EXE_wormtouch");
const SCRIPT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/py/nwb_check.py");

fn repo(rel: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(rel);
    assert!(p.exists(), "test file missing: {}", p.display());
    p
}

fn sheet() -> PathBuf {
    repo("tests/data/nwb/subjects.csv")
}

/// Runs the binary; returns (status ok, stdout, stderr).
fn run(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(BIN).args(args).output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).to_string(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

/// `wormtouch export INPUTS --nwb OUT --json EXTRA`: the report.
fn export(inputs: &[&Path], out: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args: Vec<String> = vec!["export".into()];
    args.extend(inputs.iter().map(|p| p.display().to_string()));
    args.extend(["--nwb".into(), out.display().to_string(), "--json".into()]);
    args.extend(extra.iter().map(|s| s.to_string()));
    let (ok, stdout, stderr) = run(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(ok, "export {inputs:?} failed: {stderr}");
    serde_json::from_str(&stdout).unwrap()
}

/// What the input's own reader reads, with the rig the export used.
fn original(path: &Path, rig: Option<&Path>) -> (Recording, RecordingRig) {
    let profile = rig.map(|p| Scene::read_rig_profile(p).unwrap());
    read_recording(path, profile.as_ref(), None, &RigSettings::default()).unwrap()
}

/// Every trace, rebuilt output, label, unit, time and amplifier value of `back` (the NWB
/// file read by wormtouch) equals `orig`'s, samples bit for bit.
fn assert_same_recording(orig: &Recording, back: &Recording) {
    assert_eq!(back.format, SourceFormat::Nwb);
    assert_eq!(orig.groups.len(), back.groups.len());
    for (g, (a, b)) in orig.groups.iter().zip(&back.groups).enumerate() {
        assert_eq!(a.label, b.label, "cell {}", g + 1);
        assert_eq!(a.series.len(), b.series.len(), "cell {}", g + 1);
        for (s, (sa, sb)) in a.series.iter().zip(&b.series).enumerate() {
            let at = format!("{}.{}", g + 1, s + 1);
            assert_eq!(sa.label, sb.label, "{at}");
            assert_eq!(sa.amplifier, sb.amplifier, "{at}");
            assert_eq!(sa.metadata, sb.metadata, "{at}");
            assert_eq!(sa.sweeps.len(), sb.sweeps.len(), "{at}");
            for (w, (wa, wb)) in sa.sweeps.iter().zip(&sb.sweeps).enumerate() {
                let at = format!("{at}.{}", w + 1);
                assert_eq!(wa.label, wb.label, "{at}");
                assert_eq!(wa.start_s, wb.start_s, "{at}");
                assert_eq!(wa.rebuilt, wb.rebuilt, "{at}: rebuilt outputs");
                assert_eq!(wa.gaps, wb.gaps, "{at}: sample gaps");
                assert_eq!(wa.traces.len(), wb.traces.len(), "{at}");
                for (ta, tb) in wa.traces.iter().zip(&wb.traces) {
                    let at = format!("{at} {}", ta.label);
                    assert_eq!(
                        (&ta.label, &ta.unit, ta.kind),
                        (&tb.label, &tb.unit, tb.kind),
                        "{at}"
                    );
                    assert_eq!(ta.sample_interval_s, tb.sample_interval_s, "{at}");
                    assert_eq!(ta.t0_s, tb.t0_s, "{at}");
                    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert!(
                        bits(&ta.samples) == bits(&tb.samples),
                        "{at}: samples differ"
                    );
                }
            }
        }
    }
}

/// `ROLE_LABEL` as the export names it (docs/nwb.md, Names).
fn sanitize(label: &str) -> String {
    let s: String = label
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    let s = s.trim_matches('_').to_string();
    if s.is_empty() { "trace".into() } else { s }
}

/// Whether python3 with pynwb and nwbinspector is there (skipped with a notice if not,
/// except under CI).
fn pynwb_ready() -> bool {
    python::python_ready(
        "import numpy, pynwb, nwbinspector",
        "pynwb and nwbinspector",
    )
}

/// Writes what `nwb_check.py` compares the file with: names, rates, starting times and
/// counts of every trace of `orig` (one input, starting at the session start), the
/// samples as f64, the series, cells, subject and the report's analysis counts.
fn expectation(
    orig: &Recording,
    rig: &RecordingRig,
    input: &Path,
    subject: serde_json::Value,
    report: &serde_json::Value,
    dir: &Path,
) -> (PathBuf, PathBuf) {
    // Patchmaster bundles store int16 samples (every trace of every bundle in tests/data:
    // TrDataFormat 0, as pyheka reads them); the export keeps that type.
    let dtype = (orig.format == SourceFormat::Patchmaster).then_some("int16");
    let mut gaps = Vec::new();
    let mut samples: Vec<f64> = Vec::new();
    let mut sweeps = serde_json::Map::new();
    let mut series_list = Vec::new();
    let mut cells = Vec::new();
    for (g, group) in orig.groups.iter().enumerate() {
        let c = g + 1;
        cells.push(
            serde_json::json!({"electrode": format!("electrode{c}"), "cell_id": group.label}),
        );
        for (s, series) in group.series.iter().enumerate() {
            let cc = is_current_clamp(series);
            let mut keys = Vec::new();
            for (w, sweep) in series.sweeps.iter().enumerate() {
                let key = format!("{c}.{}.{}", s + 1, w + 1);
                let prefix = format!("c{c}_s{}_w{}", s + 1, w + 1);
                let (kind, unit) = if cc {
                    (TraceKind::Voltage, "V")
                } else {
                    (TraceKind::Current, "A")
                };
                let response = sweep
                    .traces
                    .iter()
                    .position(|t| t.kind == kind && t.unit == unit);
                let stimulus = sweep
                    .traces
                    .iter()
                    .position(|t| t.kind == TraceKind::Command);
                let mut used: Vec<String> = Vec::new();
                let mut traces = Vec::new();
                let (mut response_name, mut stimulus_name) = (None, None);
                for (i, t) in sweep.traces.iter().enumerate() {
                    let mut name = format!("{prefix}_{}_{}", kind_name(t.kind), sanitize(&t.label));
                    let base = name.clone();
                    let mut n = 2;
                    while used.contains(&name) {
                        name = format!("{base}_{n}");
                        n += 1;
                    }
                    used.push(name.clone());
                    let um = (t.kind == TraceKind::Photodiode && rig.photodiode.is_some())
                        .then(|| format!("{prefix}_photodiode_um_{}", sanitize(&t.label)));
                    if let Some(u) = &um {
                        used.push(u.clone());
                    }
                    let nwb_unit = match t.unit.as_str() {
                        "A" => "amperes",
                        "V" => "volts",
                        other => other,
                    };
                    traces.push(serde_json::json!({
                        "name": name,
                        "where": if Some(i) == stimulus { "stimulus" } else { "acquisition" },
                        "rate_hz": 1.0 / t.sample_interval_s,
                        "starting_time_s": sweep.start_s + t.t0_s,
                        "count": t.samples.len(),
                        "offset": samples.len(),
                        "unit": nwb_unit,
                        "photodiode_um": um,
                        "dtype": dtype,
                    }));
                    samples.extend(&t.samples);
                    if Some(i) == response {
                        response_name = Some(name.clone());
                    }
                    if Some(i) == stimulus {
                        stimulus_name = Some(name.clone());
                    }
                }
                // The DA outputs rebuilt from the stimulus description, after the traces.
                let mut amplifier_stimulus = None;
                for o in &sweep.rebuilt {
                    let base = format!("{prefix}_rebuilt_da{}", o.dac_channel.max(0));
                    let mut name = base.clone();
                    let mut n = 2;
                    while used.contains(&name) {
                        name = format!("{base}_{n}");
                        n += 1;
                    }
                    used.push(name.clone());
                    let amp_kind = o.amplifier_command && o.unit == if cc { "A" } else { "V" };
                    if amp_kind && amplifier_stimulus.is_none() {
                        amplifier_stimulus = Some(name.clone());
                    }
                    if stimulus_name.is_none()
                        && !o.amplifier_command
                        && rig.settings.stimulator_dac_channel == Some(o.dac_channel)
                    {
                        stimulus_name = Some(name.clone());
                    }
                    traces.push(serde_json::json!({
                        "name": name,
                        "where": "stimulus",
                        "rate_hz": 1.0 / sweep.traces[0].sample_interval_s,
                        "starting_time_s": sweep.start_s,
                        "count": o.samples.len(),
                        "offset": samples.len(),
                        "unit": if o.unit == "A" { "amperes" } else { "volts" },
                    }));
                    samples.extend(&o.samples);
                }
                let stimulus_name = stimulus_name.or(amplifier_stimulus);
                for g in &sweep.gaps {
                    let start = sweep.start_s + g.start_s;
                    gaps.push(serde_json::json!({
                        "sweep": key,
                        "start_time": start,
                        "stop_time": start + g.samples as f64 * g.sample_interval_s,
                        "lost_samples": g.samples,
                        "start_in_sweep_s": g.start_s,
                        "sample_interval_s": g.sample_interval_s,
                    }));
                }
                let response_type = match (response, cc) {
                    (Some(_), false) => "VoltageClampSeries",
                    (Some(_), true) => "CurrentClampSeries",
                    (None, _) => "TimeSeries",
                };
                sweeps.insert(
                    key.clone(),
                    serde_json::json!({
                        "response": response_name.unwrap_or_else(|| traces[0]["name"].as_str().unwrap().to_string()),
                        "response_type": response_type,
                        "stimulus": stimulus_name,
                        "traces": traces,
                    }),
                );
                keys.push(key);
            }
            let a = &series.amplifier;
            series_list.push(serde_json::json!({
                "cell": c,
                "stimulus_type": series.label,
                "sweeps": keys,
                "rs_mohm": a.series_resistance_mohm,
                "c_slow_pf": a.c_slow_pf,
                "holding_mv": a.holding_mv,
            }));
        }
    }
    let start_unix_s = match orig.metadata.get("start_time_unix_s") {
        Some(t) => t.parse::<f64>().unwrap(),
        None => std::fs::metadata(input)
            .unwrap()
            .modified()
            .unwrap()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_secs_f64(),
    };
    let doc = serde_json::json!({
        "session_start_unix_s": start_unix_s,
        "subject": subject,
        "lab": "wormtouch test lab",
        "institution": "wormtouch test institute",
        "cells": cells,
        "series": series_list,
        "sweeps": sweeps,
        "gaps": gaps,
        "analyses": report["analyses"],
    });
    let json = dir.join("expect.json");
    std::fs::write(&json, serde_json::to_string(&doc).unwrap()).unwrap();
    let bin = dir.join("samples.f64");
    let mut f = std::fs::File::create(&bin).unwrap();
    for v in &samples {
        f.write_all(&v.to_le_bytes()).unwrap();
    }
    (json, bin)
}

/// Runs `nwb_check.py` on `nwb`; returns its summary line.
fn pynwb_check(nwb: &Path, json: &Path, bin: &Path) -> Option<String> {
    if !pynwb_ready() {
        return None;
    }
    let out = Command::new("python3")
        .arg(SCRIPT)
        .arg(nwb)
        .arg(json)
        .arg(bin)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "pynwb check of {} failed:\n{stdout}\n{}",
        nwb.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("{stdout}");
    Some(stdout)
}

/// Exports `input` with the sheet (and `extra`), reads it back both ways, checks both.
fn export_and_check(
    input: &Path,
    rig: Option<&Path>,
    extra: &[&str],
    subject: serde_json::Value,
) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.nwb");
    let sheet = sheet();
    let mut args = vec!["--metadata", sheet.to_str().unwrap()];
    let rig_text;
    if let Some(r) = rig {
        rig_text = r.display().to_string();
        args.extend(["--rig", rig_text.as_str()]);
    }
    args.extend(extra);
    let report = export(&[input], &out, &args);
    assert!(report["skipped"].as_array().unwrap().is_empty(), "{report}");
    let warnings = report["warnings"].to_string();
    assert!(
        !warnings.contains("subject"),
        "the sheet gives age and sex: {warnings}"
    );
    let (orig, orig_rig) = original(input, rig);
    // Read back by wormtouch with no --rig: the file carries the rig it was exported with.
    let (back, back_rig) = read_recording(&out, None, None, &RigSettings::default()).unwrap();
    assert_same_recording(&orig, &back);
    let cal = |r: &RecordingRig| {
        RigCalibration {
            settings: r.settings.clone(),
            photodiode: r.photodiode.clone(),
        }
        .to_metadata()
    };
    assert_eq!(cal(&orig_rig), cal(&back_rig), "the rig read back");
    let sweeps: usize = orig
        .groups
        .iter()
        .flat_map(|g| &g.series)
        .map(|s| s.sweeps.len())
        .sum();
    assert_eq!(report["sweeps"], sweeps);
    let (json, bin) = expectation(&orig, &orig_rig, input, subject, &report, dir.path());
    if let Some(line) = pynwb_check(&out, &json, &bin) {
        assert!(line.contains(" 0 failures"), "{line}");
    }
    report
}

fn subject(worm: &str, strain: &str, age: &str, sex: &str) -> serde_json::Value {
    serde_json::json!({"subject_id": worm, "species": "Caenorhabditis elegans", "strain": strain, "age": age, "sex": sex})
}

#[test]
fn demo_session_exports_and_reads_back() {
    let report = export_and_check(
        &repo("recordings/demo.mcap"),
        None,
        &["--qc", "--measure"],
        subject("demo worm 1", "TU2769", "P3D", "XX"),
    );
    // The demo attaches its protocols and is photodiode-calibrated (µm series written).
    assert!(
        report["analyses"]["qc_sweeps"].as_u64().unwrap() > 0,
        "{report}"
    );
    assert!(
        report["analyses"]["measured_responses"].as_u64().unwrap() > 0,
        "{report}"
    );
    assert!(
        report["session_start_time"]
            .as_str()
            .unwrap()
            .contains("modification time")
    );
}

#[test]
fn public_patchmaster_bundles_export_and_read_back() {
    for (name, worm) in [
        ("load-heka-python__1", "lhp-1"),
        ("patchview__190604s1c7r1", "190604s1c7"),
        ("patchview__test_singleFP", "singleFP"),
    ] {
        let report = export_and_check(
            &repo(&format!("tests/data/heka/{name}.dat")),
            None,
            &["--qc"],
            subject(worm, "unknown", "P3D", "XX"),
        );
        assert!(
            report["session_start_time"]
                .as_str()
                .unwrap()
                .contains("the file's start time"),
            "{name}: {report}"
        );
        // Every trace is stored as the bundle's int16 with the scale as conversion.
        let rec = open_recording(&repo(&format!("tests/data/heka/{name}.dat"))).unwrap();
        let traces: usize = rec
            .groups
            .iter()
            .flat_map(|g| &g.series)
            .flat_map(|s| &s.sweeps)
            .map(|w| w.traces.len())
            .sum();
        assert_eq!(
            report["written"]["stored_types"]["int16"], traces,
            "{name}: {report}"
        );
    }
}

#[test]
fn trn_fixture_exports_qc_measurements_and_predictions() {
    let cache = tempfile::tempdir().unwrap();
    let scene = repo("tests/data/nwb/fast_scene.toml");
    let report = export_and_check(
        &repo("tests/data/heka/trn_rig_le.dat"),
        Some(&repo("rigs/goodman-lab.toml")),
        &[
            "--qc",
            "--measure",
            "--predict",
            "--scene",
            scene.to_str().unwrap(),
            "--realizations",
            "2",
            "--cache",
            cache.path().to_str().unwrap(),
        ],
        subject("trn-worm-1", "TU2769", "P2D/P3D", "XX"),
    );
    let a = &report["analyses"];
    // 2 cells × 23 sweeps, each QC'd and predicted; 8 series summaries.
    assert_eq!(a["qc_sweeps"], 46, "{report}");
    assert_eq!(a["qc_series"], 8, "{report}");
    assert_eq!(a["predicted_sweeps"], 46, "{report}");
    // Every sweep's on and off steps (and more) are measured.
    assert!(a["measured_responses"].as_u64().unwrap() >= 92, "{report}");
}

/// The demo session with samples lost in two sweeps, as `DIR/demo.mcap`; the lost
/// samples of each gap in order.
fn gap_session(dir: &Path) -> (PathBuf, Vec<usize>) {
    let mut rec = open_recording(&repo("recordings/demo.mcap")).unwrap();
    // Lose samples in two sweeps as a live link does: the span holds the last value before
    // it, and the sweep lists the gap (Sweep::gaps).
    let mut lost = Vec::new();
    for (s, w, spans) in [
        (0, 1, vec![(1000, 40), (3000, 7)]),
        (0, 4, vec![(2500, 125)]),
    ] {
        let sweep = &mut rec.groups[0].series[s].sweeps[w];
        let (dt, t0) = (sweep.traces[0].sample_interval_s, sweep.traces[0].t0_s);
        for (at, n) in spans {
            for t in &mut sweep.traces {
                let hold = t.samples[at - 1];
                t.samples[at..at + n].fill(hold);
            }
            sweep.gaps.push(SampleGap {
                start_s: t0 + at as f64 * dt,
                samples: n,
                sample_interval_s: dt,
            });
            lost.push(n);
        }
    }
    let input = dir.join("demo.mcap");
    write_recording(&input, &rec, &[], SessionCompression::Zstd).unwrap();
    (input, lost)
}

#[test]
fn sample_gaps_are_stored_and_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let (input, lost) = gap_session(dir.path());
    let reread = open_recording(&input).unwrap();
    let read_lost: Vec<usize> = reread
        .groups
        .iter()
        .flat_map(|g| &g.series)
        .flat_map(|s| &s.sweeps)
        .flat_map(|w| w.gaps.iter().map(|g| g.samples))
        .collect();
    assert_eq!(read_lost, lost, "the MCAP session keeps the gaps");
    // Read back by wormtouch (gaps equal, assert_same_recording) and by pynwb
    // (invalid_times rows against the gaps above).
    let report = export_and_check(
        &input,
        None,
        &["--qc"],
        subject("demo worm 1", "TU2769", "P3D", "XX"),
    );
    assert_eq!(report["gaps"], 3, "{report}");
}

/// `a` and `b` are the same sweep, every sample bit for bit.
fn assert_same_sweep(a: &Sweep, b: &Sweep, at: &str) {
    assert_eq!(a, b, "{at}");
    let bits = |w: &Sweep| -> Vec<u64> {
        w.traces
            .iter()
            .flat_map(|t| &t.samples)
            .chain(w.rebuilt.iter().flat_map(|o| &o.samples))
            .map(|v| v.to_bits())
            .collect()
    };
    assert_eq!(bits(a), bits(b), "{at}: samples differ in their bits");
}

#[test]
fn sweeps_read_one_at_a_time_equal_the_whole_file_reader() {
    let dir = tempfile::tempdir().unwrap();
    let gaps = dir.path().join("gaps");
    std::fs::create_dir(&gaps).unwrap();
    let mut inputs = vec![
        (repo("recordings/demo.mcap"), true),
        (gap_session(&gaps).0, true),
        (cut_session(dir.path()), true),
    ];
    for name in [
        "load-heka-python__1",
        "patchview__190604s1c7r1",
        "patchview__test_singleFP",
        "trn_rig_le",
        "trn_rig_be",
    ] {
        inputs.push((repo(&format!("tests/data/heka/{name}.dat")), false));
    }
    for (input, lazy) in inputs {
        let name = input.display().to_string();
        let whole = open_recording(&input).unwrap();
        let mut index = RecordingIndex::open(&input).unwrap();
        assert_eq!(
            index.is_lazy(),
            lazy,
            "{name}: read through the chunk index"
        );
        let layout = index.recording().clone();
        assert_eq!(
            (&layout.path, layout.format, &layout.metadata),
            (&whole.path, whole.format, &whole.metadata),
            "{name}"
        );
        assert_eq!(layout.groups.len(), whole.groups.len(), "{name}");
        let mut sweeps = 0;
        for (g, (lg, wg)) in layout.groups.iter().zip(&whole.groups).enumerate() {
            assert_eq!(lg.label, wg.label, "{name}");
            assert_eq!(lg.series.len(), wg.series.len(), "{name}");
            for (s, (ls, ws)) in lg.series.iter().zip(&wg.series).enumerate() {
                assert_eq!(
                    (&ls.label, &ls.amplifier, &ls.metadata, ls.sweeps.len()),
                    (&ws.label, &ws.amplifier, &ws.metadata, ws.sweeps.len()),
                    "{name} {}.{}",
                    g + 1,
                    s + 1
                );
                for (k, w) in ws.sweeps.iter().enumerate() {
                    let at = format!("{name} {}.{}.{}", g + 1, s + 1, k + 1);
                    assert_eq!(
                        (&ls.sweeps[k].label, ls.sweeps[k].start_s),
                        (&w.label, w.start_s),
                        "{at}"
                    );
                    assert_same_sweep(&index.load_sweep(g, s, k).unwrap(), w, &at);
                    sweeps += 1;
                }
                // Out of order too (a chunk read twice, a sweep after a later one).
                if let Some(w) = ws.sweeps.first() {
                    assert_same_sweep(&index.load_sweep(g, s, 0).unwrap(), w, &name);
                }
            }
        }
        assert!(sweeps > 0, "{name}");
        // The gap session's lost samples come through the lazy read.
        if name.contains("gaps") {
            let lost: usize = (0..layout.groups[0].series[0].sweeps.len())
                .map(|k| index.load_sweep(0, 0, k).unwrap().lost_samples())
                .sum();
            assert_eq!(lost, 40 + 7 + 125, "{name}");
        }
    }
    assert!(RecordingIndex::open(&dir.path().join("missing.mcap")).is_err());
}

#[test]
fn two_inputs_of_one_worm_are_one_file_in_time_order() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("worm.nwb");
    let (le, be) = (
        repo("tests/data/heka/trn_rig_le.dat"),
        repo("tests/data/heka/trn_rig_be.dat"),
    );
    let rig = repo("rigs/goodman-lab.toml");
    let report = export(&[&le, &be], &out, &["--rig", rig.to_str().unwrap()]);
    assert_eq!(report["cells"], 4, "{report}");
    let back = open_recording(&out).unwrap();
    assert_eq!(back.groups.len(), 4);
    let (orig, _) = original(&le, Some(&rig));
    // Both bundles hold the same recording (one byte order each) and say the same start
    // time, so the second follows the first's last sweep, on the next whole second.
    let last = orig
        .groups
        .iter()
        .flat_map(|g| &g.series)
        .flat_map(|s| &s.sweeps)
        .last()
        .unwrap();
    let end = last.start_s + last.traces[0].duration_s();
    let second = &back.groups[2].series[0].sweeps[0];
    assert_eq!(
        second.start_s, orig.groups[0].series[0].sweeps[0].start_s,
        "sweep starts are per input"
    );
    // The session time of the second input's first current sample: the starting_time of
    // its VoltageClampSeries.
    let dataset_start = hdf5_start(&out, "/acquisition/c3_s1_w1_current_Imon_1");
    assert_eq!(
        dataset_start,
        (end + 1.0).ceil() + second.start_s,
        "second input placed after the first"
    );
    assert_same_recording(
        &Recording {
            groups: orig.groups.iter().chain(&orig.groups).cloned().collect(),
            ..orig.clone()
        },
        &back,
    );
}

/// `starting_time` of a TimeSeries, read with the library's HDF5 layer.
fn hdf5_start(file: &Path, series: &str) -> f64 {
    let h5 = wormtouch::sources::nwb::h5::H5File::open(file).unwrap();
    h5.read_f64(&format!("{series}/starting_time")).unwrap()
}

/// The demo session with the current of sweep 1.1.3 cut to 2500 samples (a recording
/// stopped mid-write), as `DIR/cut.mcap`.
fn cut_session(dir: &Path) -> PathBuf {
    let mut rec = open_recording(&repo("recordings/demo.mcap")).unwrap();
    // Cut the current of cell 1 series 1 sweep 3 short, as a recording stopped mid-write.
    let sweep = &mut rec.groups[0].series[0].sweeps[2];
    let current = sweep
        .traces
        .iter_mut()
        .find(|t| t.kind == TraceKind::Current)
        .unwrap();
    current.samples.truncate(2500);
    let input = dir.join("cut.mcap");
    write_recording(&input, &rec, &[], SessionCompression::Zstd).unwrap();
    input
}

#[test]
fn partial_sweep_is_left_out_named_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    let input = cut_session(dir.path());
    let reread = open_recording(&input).unwrap();
    let cut = &reread.groups[0].series[0].sweeps[2];
    assert!(
        cut.traces.iter().any(|t| t.samples.len() == 2500),
        "the MCAP layout keeps the short trace"
    );
    let out = dir.path().join("cut.nwb");
    let report = export(&[&input], &out, &[]);
    let skipped = report["skipped"].as_array().unwrap();
    assert_eq!(skipped.len(), 1, "{report}");
    assert_eq!(skipped[0]["sweep"], "1.1.3");
    assert!(
        skipped[0]["why"].as_str().unwrap().contains("partial"),
        "{report}"
    );
    let total: usize = reread
        .groups
        .iter()
        .flat_map(|g| &g.series)
        .map(|s| s.sweeps.len())
        .sum();
    assert_eq!(report["sweeps"], total - 1);
    let back = open_recording(&out).unwrap();
    let labels: Vec<&str> = back.groups[0].series[0]
        .sweeps
        .iter()
        .map(|w| w.label.as_str())
        .collect();
    assert!(!labels.contains(&cut.label.as_str()), "{labels:?}");
    assert_eq!(labels.len(), reread.groups[0].series[0].sweeps.len() - 1);
    // The text summary names and counts it too.
    let (ok, stdout, _) = run(&[
        "export",
        input.to_str().unwrap(),
        "--nwb",
        out.to_str().unwrap(),
    ]);
    assert!(ok);
    assert!(
        stdout.contains("1 sweep left out") && stdout.contains("1.1.3"),
        "{stdout}"
    );
}

#[test]
fn bad_input_is_a_clear_error_and_leaves_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("notes.txt");
    std::fs::write(&junk, b"not a recording").unwrap();
    let out = dir.path().join("out.nwb");
    let (ok, _, stderr) = run(&[
        "export",
        junk.to_str().unwrap(),
        "--nwb",
        out.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(
        stderr.contains("notes.txt") && stderr.contains("unsupported format"),
        "{stderr}"
    );
    assert!(!out.exists());
    // A good first input and a bad second one: the error names the second, and neither the
    // output nor its temporary file is left.
    let demo = repo("recordings/demo.mcap");
    let (ok, _, stderr) = run(&[
        "export",
        demo.to_str().unwrap(),
        junk.to_str().unwrap(),
        "--nwb",
        out.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(stderr.contains("notes.txt"), "{stderr}");
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        left,
        vec![std::ffi::OsString::from("notes.txt")],
        "{left:?}"
    );
    // An existing output is kept when the export fails.
    std::fs::write(&out, b"previous").unwrap();
    let (ok, _, _) = run(&[
        "export",
        junk.to_str().unwrap(),
        "--nwb",
        out.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert_eq!(std::fs::read(&out).unwrap(), b"previous");
    // An unwritable place.
    let (ok, _, stderr) = run(&[
        "export",
        demo.to_str().unwrap(),
        "--nwb",
        "/nonexistent-dir/x.nwb",
    ]);
    assert!(!ok);
    assert!(stderr.contains("/nonexistent-dir/x.nwb"), "{stderr}");
}

#[test]
fn inspect_qc_and_the_replay_source_read_the_export() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("trn.nwb");
    let input = repo("tests/data/heka/trn_rig_le.dat");
    let rig = repo("rigs/goodman-lab.toml");
    export(&[&input], &out, &["--rig", rig.to_str().unwrap()]);
    let json = |args: &[&str]| -> serde_json::Value {
        let (ok, stdout, stderr) = run(args);
        assert!(ok, "{args:?}: {stderr}");
        serde_json::from_str(&stdout).unwrap()
    };
    let a = json(&["inspect", input.to_str().unwrap(), "--json"]);
    let b = json(&["inspect", out.to_str().unwrap(), "--json"]);
    assert_eq!(b["format"], "nwb");
    let structure = |v: &serde_json::Value| {
        let mut g = v["groups"].clone();
        for group in g.as_array_mut().unwrap() {
            for s in group["series"].as_array_mut().unwrap() {
                s.as_object_mut().unwrap().remove("metadata");
            }
        }
        g
    };
    assert_eq!(structure(&a), structure(&b));
    // QC reads the same holding currents from the export as from the bundle.
    let qa = json(&[
        "qc",
        input.to_str().unwrap(),
        "--rig",
        rig.to_str().unwrap(),
        "--json",
    ]);
    let qb = json(&["qc", out.to_str().unwrap(), "--json"]);
    let rows = |q: &serde_json::Value| {
        let mut r = q.clone();
        for row in r.as_array_mut().unwrap() {
            row.as_object_mut().unwrap().remove("file");
        }
        r
    };
    assert_eq!(rows(&qa), rows(&qb));
    // The replay view drives the model with the same samples from either file.
    let (orig, orig_rig) = original(&input, Some(&rig));
    let (back, back_rig) = read_recording(&out, None, None, &RigSettings::default()).unwrap();
    let mut sa = RecordingSource::new(orig, orig_rig);
    let mut sb = RecordingSource::new(back, back_rig);
    for k in 0..5 {
        assert_eq!(
            sa.load(0, k).drive_um,
            sb.load(0, k).drive_um,
            "sweep {}",
            k + 1
        );
    }
}

#[test]
fn excluded_sweeps_are_stored_marked_and_not_analysed() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("demo.mcap");
    std::fs::copy(repo("recordings/demo.mcap"), &input).unwrap();
    std::fs::write(dir.path().join("demo.mcap.exclude"), "1.1.2 # seal lost\n").unwrap();
    let out = dir.path().join("demo.nwb");
    let report = export(&[&input], &out, &["--qc"]);
    assert_eq!(report["excluded_sweeps"], 1, "{report}");
    let sweeps = report["sweeps"].as_u64().unwrap();
    assert_eq!(
        report["analyses"]["qc_sweeps"].as_u64().unwrap(),
        sweeps - 1,
        "{report}"
    );
    let h5 = wormtouch::sources::nwb::h5::H5File::open(&out).unwrap();
    let sim = "/general/intracellular_ephys/simultaneous_recordings";
    let reasons = h5
        .read_str_array(&format!("{sim}/exclusion_reason"), 1000)
        .unwrap();
    let labels = h5.read_str_array(&format!("{sim}/sweep"), 1000).unwrap();
    assert_eq!(labels[1], "1.1.2");
    assert_eq!(reasons[1], "seal lost");
    assert!(
        reasons
            .iter()
            .enumerate()
            .all(|(i, r)| i == 1 || r.is_empty())
    );
    // The sweep itself is in the file, whole.
    let back = open_recording(&out).unwrap();
    assert_eq!(back.groups[0].series[0].sweeps.len(), 10);
    // A sidecar naming a sweep the recording lacks is bad input.
    std::fs::write(dir.path().join("demo.mcap.exclude"), "1.1.99\n").unwrap();
    let (ok, _, stderr) = run(&[
        "export",
        input.to_str().unwrap(),
        "--nwb",
        out.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(stderr.contains("1.1.99"), "{stderr}");
}
