//! Cross-implementation checks with the official Python `mcap` reader and writer
//! (`tests/py/mcap_cross.py`). Skipped, with a notice, where python3 or the packages of
//! `.ci/requirements.txt` are missing; `.ci/setup` installs them, so CI runs it.

use std::process::Command;

use wormtouch::sources::TraceKind;
use wormtouch::sources::mcap_session::{SessionCompression, read_session, write_recording};

use crate::common::rich_recording;

const SCRIPT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/py/mcap_cross.py");

fn python_ready() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import mcap, mcap_protobuf, google.protobuf"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !ok {
        eprintln!(
            "NOTICE: skipping the Python cross-check: python3 with mcap, mcap-protobuf-support \
             and protobuf (.ci/requirements.txt) not found"
        );
    }
    ok
}

#[test]
fn python_reader_decodes_a_wormtouch_session() {
    if !python_ready() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("by-rust.mcap");
    let rec = rich_recording();
    write_recording(&path, &rec, &[], SessionCompression::Zstd).unwrap();
    // The expected values the script must decode: per topic, sample count and a checksum
    // of the exact bits, plus the first and last sample.
    let mut expect = serde_json::Map::new();
    for (topic, kind, label) in [
        ("/command", TraceKind::Command, "stim"),
        ("/current", TraceKind::Current, "Imon"),
        ("/other", TraceKind::Other, "temp probe"),
        ("/force", TraceKind::Force, "Force"),
    ] {
        let samples: Vec<f64> = rec
            .groups
            .iter()
            .flat_map(|g| &g.series)
            .flat_map(|s| &s.sweeps)
            .flat_map(|w| &w.traces)
            .filter(|t| t.kind == kind && t.label == label)
            .flat_map(|t| t.samples.clone())
            .collect();
        let xor = samples
            .iter()
            .fold(0u64, |a, v| a ^ v.to_bits().rotate_left(7) ^ 0x5bd1e995);
        expect.insert(
            topic.into(),
            serde_json::json!({"count": samples.len(), "xor": xor.to_string(),
                "first": samples[0], "last": samples[samples.len() - 1]}),
        );
    }
    let expect_path = dir.path().join("expect.json");
    std::fs::write(&expect_path, serde_json::Value::Object(expect).to_string()).unwrap();
    let out = Command::new("python3")
        .args([SCRIPT, "read"])
        .arg(&path)
        .arg(&expect_path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python reader failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("sweeps 12"), "{stdout}");
}

#[test]
fn wormtouch_reads_a_session_the_python_writer_made() {
    if !python_ready() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("by-python.mcap");
    let out = Command::new("python3")
        .args([SCRIPT, "write"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python writer failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rec = read_session(&path).unwrap();
    assert!(rec.warnings.is_empty(), "{:?}", rec.warnings);
    // What the script wrote (tests/py/mcap_cross.py, write_session): one cell, one series,
    // two sweeps of 1000 samples at 20 kHz; current = 1e-12 * (i % 50) A, command =
    // 0.418 * 5 V from sample 200 of each sweep.
    assert_eq!(rec.groups.len(), 1);
    let g = &rec.groups[0];
    assert_eq!(g.label, "py cell");
    let s = &g.series[0];
    assert_eq!(s.label, "py steps");
    assert_eq!(s.amplifier.series_resistance_mohm, Some(95.5));
    assert_eq!(s.amplifier.holding_mv, Some(-60.0));
    assert_eq!(s.metadata["cell.worm"], "py-worm");
    assert_eq!(s.sweeps.len(), 2);
    for (w, sweep) in s.sweeps.iter().enumerate() {
        assert_eq!(sweep.start_s, w as f64 * 1.5);
        let cur = sweep.trace(TraceKind::Current).unwrap();
        assert_eq!(cur.unit, "A");
        assert_eq!(cur.sample_interval_s, 5e-5);
        assert_eq!(cur.samples.len(), 1000);
        for (i, v) in cur.samples.iter().enumerate() {
            assert_eq!(*v, 1e-12 * (i % 50) as f64);
        }
        let cmd = sweep.trace(TraceKind::Command).unwrap();
        assert_eq!(cmd.samples[199], 0.0);
        assert_eq!(cmd.samples[200], 0.418 * 5.0);
    }
    assert_eq!(rec.metadata["rig.volts_per_um"], "0.418");
}
