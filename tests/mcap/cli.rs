//! `wormtouch inspect` and `wormtouch demo`, run as the binary.

use std::process::Command;

use wormtouch::demo::{DEMO_SEED, demo_recording};
use wormtouch::sources::{TraceKind, open_recording};

const BIN: &str = env!("CARGO_BIN_EXE_wormtouch");
const DEMO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/demo.mcap");

#[test]
fn committed_demo_matches_the_generator_bit_for_bit() {
    let read = open_recording(std::path::Path::new(DEMO)).unwrap();
    let made = demo_recording(DEMO_SEED);
    assert!(read.warnings.is_empty(), "{:?}", read.warnings);
    assert_eq!(
        read.groups, made.groups,
        "regenerate with: wormtouch demo --out recordings/demo.mcap"
    );
    assert_eq!(read.metadata, made.metadata);
    let bytes = std::fs::metadata(DEMO).unwrap().len();
    assert!(bytes < 4 << 20, "demo is {bytes} bytes");
}

#[test]
fn inspect_json_reports_the_structure() {
    let out = Command::new(BIN)
        .args(["inspect", "--json", DEMO])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["format"], "mcap");
    let groups = v["groups"].as_array().unwrap();
    assert_eq!(groups.len(), 2);
    let s = &groups[1]["series"][0];
    assert_eq!(s["series_resistance_mohm"], 240.0);
    assert_eq!(s["holding_mv"], -60.0);
    assert_eq!(s["c_slow_pf"], 1.2);
    assert_eq!(s["sweep_count"], 5);
    let t = &s["sweeps"][0]["traces"][2];
    assert_eq!(t["kind"], "current");
    assert_eq!(t["unit"], "A");
    assert_eq!(t["sample_rate_hz"], 10000.0);
    assert_eq!(t["sample_count"], 5000);
    // The numbers agree with the library's own read of the file.
    let rec = open_recording(std::path::Path::new(DEMO)).unwrap();
    let cur = rec.groups[1].series[0].sweeps[0]
        .trace(TraceKind::Current)
        .unwrap();
    assert_eq!(cur.samples.len(), 5000);
}

#[test]
fn inspect_bad_input_exits_2_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("junk.dat");
    std::fs::write(&p, b"GARBAGE!").unwrap();
    let out = Command::new(BIN).arg("inspect").arg(&p).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("junk.dat") && err.contains("47 41 52 42"),
        "{err}"
    );
}

#[test]
fn demo_command_writes_a_readable_session() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("d.mcap");
    let out = Command::new(BIN)
        .args(["demo", "--json", "--seed", "7", "--out"])
        .arg(&p)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["sweeps"], 18);
    let rec = open_recording(&p).unwrap();
    assert_eq!(rec.groups.len(), 2);
    assert_eq!(rec.metadata["synthetic"], "true");
}
