//! `wormtouch inspect` and `wormtouch demo`, run as the binary.

use std::process::Command;

use wormtouch::demo::{DEMO_SEED, demo_library, demo_recording};
use wormtouch::sources::{TraceKind, open_recording};

const BIN: &str = env!("CARGO_BIN_EXE_wormtouch");
const DEMO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/demo.mcap");

/// The committed demo equals what the generator makes now: structure, metadata, command,
/// photodiode and voltage bit for bit; the model's current to 0.25 pA (the noise comes
/// from the same seed; the tolerance absorbs last-bit changes of the channel stepping,
/// which flip a 0.1 pA quantization step, but not a changed model, whose currents move
/// by picoamps).
#[test]
fn committed_demo_matches_the_generator() {
    let read = open_recording(std::path::Path::new(DEMO)).unwrap();
    let cache = wormtouch::mechanics::cache::cache_dir(None);
    let library = demo_library(&cache).unwrap();
    let made = demo_recording(DEMO_SEED, &library).unwrap();
    let again = "regenerate with: wormtouch demo --out recordings/demo.mcap";
    assert!(read.warnings.is_empty(), "{:?}", read.warnings);
    let mut keys_read = read.metadata.clone();
    let mut keys_made = made.metadata.clone();
    for m in [&mut keys_read, &mut keys_made] {
        m.remove("model.resting_current_pa");
    }
    assert_eq!(keys_read, keys_made, "{again}");
    let rest = |r: &wormtouch::sources::Recording| -> f64 {
        r.metadata["model.resting_current_pa"].parse().unwrap()
    };
    assert!((rest(&read) - rest(&made)).abs() < 0.01, "{again}");
    assert_eq!(read.groups.len(), made.groups.len());
    let mut worst_pa = 0.0f64;
    for (gr, gm) in read.groups.iter().zip(&made.groups) {
        assert_eq!(gr.label, gm.label);
        assert_eq!(gr.series.len(), gm.series.len());
        for (sr, sm) in gr.series.iter().zip(&gm.series) {
            assert_eq!(
                (&sr.label, &sr.amplifier, &sr.metadata),
                (&sm.label, &sm.amplifier, &sm.metadata)
            );
            assert_eq!(sr.sweeps.len(), sm.sweeps.len());
            for (wr, wm) in sr.sweeps.iter().zip(&sm.sweeps) {
                assert_eq!((&wr.label, wr.start_s), (&wm.label, wm.start_s));
                for (tr, tm) in wr.traces.iter().zip(&wm.traces) {
                    if tr.kind == TraceKind::Current {
                        assert_eq!(tr.samples.len(), tm.samples.len());
                        for (a, b) in tr.samples.iter().zip(&tm.samples) {
                            worst_pa = worst_pa.max((a - b).abs() * 1e12);
                        }
                    } else {
                        assert_eq!(tr, tm, "{again}");
                    }
                }
            }
        }
    }
    assert!(
        worst_pa <= 0.25,
        "current differs by {worst_pa} pA: {again}"
    );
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
    assert_eq!(s["sweep_count"], 10);
    let t = &s["sweeps"][0]["traces"][2];
    assert_eq!(t["kind"], "current");
    assert_eq!(t["unit"], "A");
    assert_eq!(t["sample_rate_hz"], 10000.0);
    assert_eq!(t["sample_count"], 6000);
    // The numbers agree with the library's own read of the file.
    let rec = open_recording(std::path::Path::new(DEMO)).unwrap();
    let cur = rec.groups[1].series[0].sweeps[0]
        .trace(TraceKind::Current)
        .unwrap();
    assert_eq!(cur.samples.len(), 6000);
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
    assert_eq!(v["sweeps"], 33);
    let rec = open_recording(&p).unwrap();
    assert_eq!(rec.groups.len(), 2);
    assert_eq!(rec.metadata["synthetic"], "true");
}

#[test]
fn qc_passes_cell_1_and_fails_cell_2_of_the_demo() {
    let out = Command::new(BIN)
        .args(["qc", "--json", DEMO])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows: Vec<serde_json::Value> = serde_json::from_slice(&out.stdout).unwrap();
    assert!(rows.len() >= 33, "{} rows", rows.len());
    for row in rows {
        let want = row["cell"] == 1;
        assert_eq!(row["pass"], want, "{row}");
    }
}
