//! `wormtouch qc` on sessions written by the MCAP writer.

use std::collections::BTreeMap;

use wormtouch::sources::mcap_session::{SessionCompression, write_recording};
use wormtouch::sources::{
    AmplifierState, Group, Recording, Series, SourceFormat, Sweep, Trace, TraceKind,
};

use super::{heka_sample, stderr, stdout, wormtouch};

/// A 300 ms sweep at 10 kHz: holding current `leak_pa`, a command step at 100 ms.
fn sweep(leak_pa: f64, k: usize) -> Sweep {
    let n = 3000;
    let trace = |label: &str, unit: &str, kind, samples| Trace {
        label: label.into(),
        unit: unit.into(),
        kind,
        sample_interval_s: 1e-4,
        t0_s: 0.0,
        samples,
    };
    Sweep {
        label: format!("sweep {k}"),
        start_s: k as f64,
        traces: vec![
            trace(
                "Imon",
                "A",
                TraceKind::Current,
                (0..n)
                    .map(|i| {
                        (leak_pa
                            + if i > 1000 { -40.0 } else { 0.0 }
                            + 0.3 * ((i % 7) as f64 - 3.0))
                            * 1e-12
                    })
                    .collect(),
            ),
            trace(
                "stim",
                "V",
                TraceKind::Command,
                (0..n).map(|i| if i >= 1000 { 2.09 } else { 0.0 }).collect(),
            ),
        ],
        rebuilt: vec![],
        gaps: Vec::new(),
    }
}

fn series(label: &str, leaks: &[f64], first: usize, rs: f64) -> Series {
    Series {
        label: label.into(),
        sweeps: leaks
            .iter()
            .enumerate()
            .map(|(i, &l)| sweep(l, first + i))
            .collect(),
        amplifier: AmplifierState {
            series_resistance_mohm: Some(rs),
            c_slow_pf: Some(2.0),
            holding_mv: Some(-60.0),
        },
        metadata: BTreeMap::new(),
    }
}

fn session(dir: &std::path::Path) -> std::path::PathBuf {
    let rec = Recording {
        path: "qc.mcap".into(),
        format: SourceFormat::Synthetic,
        groups: vec![Group {
            label: "cell 1".into(),
            series: vec![
                series("good", &[-3.0, -4.0], 0, 120.0),
                series("leaky", &[-5.0, -15.0], 10, 150.0),
            ],
        }],
        metadata: BTreeMap::new(),
        warnings: Vec::new(),
    };
    let path = dir.join("qc.mcap");
    write_recording(&path, &rec, &[], SessionCompression::None).unwrap();
    path
}

#[test]
fn qc_json_rows_thresholds_and_strict_exit() {
    let dir = tempfile::tempdir().unwrap();
    let path = session(dir.path());
    let file = path.to_str().unwrap();
    let o = wormtouch(&["qc", file, "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let rows: Vec<serde_json::Value> = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(rows.len(), 2 * 3, "{rows:#?}");
    let keys: Vec<&str> = rows[0]
        .as_object()
        .unwrap()
        .keys()
        .map(|k| k.as_str())
        .collect();
    let mut want = vec![
        "file",
        "cell",
        "series",
        "sweep",
        "holding_current_pa",
        "holding_potential_mv",
        "series_resistance_mohm",
        "baseline",
        "current_clamp",
        "judged",
        "pass",
        "reasons",
    ];
    want.sort();
    let mut got = keys.clone();
    got.sort();
    assert_eq!(got, want);
    let find = |series: u64, sweep: Option<u64>| {
        rows.iter()
            .find(|r| r["series"] == series && r["sweep"].as_u64() == sweep)
            .unwrap()
    };
    let good = find(1, None);
    assert_eq!(good["pass"], true, "{good}");
    assert!((good["series_resistance_mohm"].as_f64().unwrap() - 120.0).abs() < 1e-9);
    let i = find(1, Some(2))["holding_current_pa"].as_f64().unwrap();
    assert!((i + 4.0).abs() < 0.2, "{i}");
    // No stimulus description: the window ends 1 ms before the command trace steps at 100 ms.
    let w = &find(1, Some(2))["baseline"];
    assert_eq!(w["source"], "command-trace", "{w}");
    assert_eq!(
        (w["from_ms"].as_f64(), w["to_ms"].as_f64()),
        (Some(0.0), Some(99.0))
    );
    let bad = find(2, Some(2));
    assert_eq!(bad["pass"], false);
    assert!(
        bad["reasons"][0]
            .as_str()
            .unwrap()
            .contains("more negative than −10 pA")
    );
    assert_eq!(find(2, None)["pass"], false);

    assert_eq!(wormtouch(&["qc", file, "--strict"]).status.code(), Some(1));
    let lenient = wormtouch(&["qc", file, "--strict", "--max-leak-pa", "20"]);
    assert_eq!(lenient.status.code(), Some(0), "{}", stdout(&lenient));
    let strict_rs = wormtouch(&[
        "qc",
        file,
        "--strict",
        "--max-leak-pa",
        "20",
        "--max-rs-mohm",
        "130",
    ]);
    assert_eq!(strict_rs.status.code(), Some(1));
    let elsewhere = wormtouch(&["qc", file, "--json", "--holding-mv", "-30"]);
    let rows: Vec<serde_json::Value> = serde_json::from_str(&stdout(&elsewhere)).unwrap();
    assert!(rows.iter().all(|r| r["pass"] == false));
    assert!(
        rows[0]["reasons"][0]
            .as_str()
            .unwrap()
            .starts_with("held at -60.0 mV")
    );
    let table = stdout(&wormtouch(&["qc", file]));
    assert!(table.contains("1 of 2 series pass"), "{table}");
}

#[test]
fn qc_of_a_missing_file_exits_2() {
    let o = wormtouch(&["qc", "no/such/file.mcap"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no/such/file.mcap"), "{}", stderr(&o));
}

/// A real Patchmaster bundle committed under tests/data/heka.
fn bundle(name: &str) -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/heka/").to_string() + name;
    assert!(std::path::Path::new(&path).exists(), "missing {path}");
    path
}

/// Every bundle of tests/data/heka: the three public ones and the TRN-rig fixture.
const BUNDLES: [&str; 5] = [
    "load-heka-python__1.dat",
    "patchview__190604s1c7r1.dat",
    "patchview__test_singleFP.dat",
    "trn_rig_le.dat",
    "trn_rig_be.dat",
];

fn qc_json(args: &[&str]) -> Vec<serde_json::Value> {
    let o = wormtouch(args);
    assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
    serde_json::from_str(&stdout(&o)).unwrap()
}

#[test]
fn qc_of_real_patchmaster_bundles_marks_what_it_cannot_pass() {
    // A voltage-clamp bundle held at 0 mV (VHold = 0 in its amplifier state, heka-format.md
    // §1.5): every row is marked as not held at −60 mV; Rs = 1/G-series = 7.30 MΩ.
    let vc = bundle("load-heka-python__1.dat");
    let rows = qc_json(&["qc", &vc, "--json"]);
    assert!(!rows.is_empty());
    for r in &rows {
        assert_eq!(r["pass"], false);
        assert!(
            r["reasons"][0]
                .as_str()
                .unwrap()
                .starts_with("held at 0.0 mV"),
            "{r}"
        );
    }
    let rs = rows[0]["series_resistance_mohm"].as_f64().unwrap();
    assert!((rs - 7.3049).abs() < 1e-3, "{rs}");
}

#[test]
fn a_current_clamp_series_gets_one_line_not_a_failure_per_sweep() {
    // patchview__test_singleFP: one current-clamp series of 50 sweeps (clamp mode from its
    // amplifier state); its holding current CCIHold is reported for information.
    let cc = bundle("patchview__test_singleFP.dat");
    let o = wormtouch(&["qc", &cc, "--json", "--strict"]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "not judged is not failed: {}",
        stderr(&o)
    );
    let rows: Vec<serde_json::Value> = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(rows.len(), 1, "{rows:#?}");
    let r = &rows[0];
    assert_eq!(
        (r["current_clamp"].as_bool(), r["judged"].as_bool()),
        (Some(true), Some(false))
    );
    assert!(r["sweep"].is_null() && r["baseline"].is_null());
    assert_eq!(
        r["reasons"],
        serde_json::json!([
            "current clamp: the voltage-clamp criteria (holding current at −60 mV, Rs) do not apply"
        ])
    );
    let table = stdout(&wormtouch(&["qc", &cc]));
    assert_eq!(
        table
            .matches("current clamp: the voltage-clamp criteria")
            .count(),
        1,
        "{table}"
    );
    assert!(!table.contains("FAIL"), "{table}");
    assert!(
        table.contains("0 of 0 series pass; 1 current-clamp series not judged"),
        "{table}"
    );
}

#[test]
fn qc_of_each_real_bundle_and_of_its_mcap_agree_and_state_the_window() {
    let dir = tempfile::tempdir().unwrap();
    for name in BUNDLES {
        let dat = bundle(name);
        let mcap = dir.path().join(name.replace(".dat", ".mcap"));
        let mcap = mcap.to_str().unwrap();
        let o = wormtouch(&["convert", &dat, "--out", mcap]);
        assert_eq!(o.status.code(), Some(0), "{name}: {}", stderr(&o));
        let a = qc_json(&["qc", &dat, "--json"]);
        let b = qc_json(&["qc", mcap, "--json"]);
        assert_eq!(a.len(), b.len(), "{name}");
        for (ra, rb) in a.iter().zip(&b) {
            let mut ra = ra.clone();
            let mut rb = rb.clone();
            ra["file"] = serde_json::Value::Null;
            rb["file"] = serde_json::Value::Null;
            // Holding currents, reasons and windows identical, number for number.
            assert_eq!(ra, rb, "{name}");
            if ra["sweep"].is_u64() && ra["judged"] == true {
                let w = &ra["baseline"];
                let (from, to) = (w["from_ms"].as_f64().unwrap(), w["to_ms"].as_f64().unwrap());
                assert!(0.0 <= from && from < to, "{name}: {w}");
                assert!(!w["detail"].as_str().unwrap().is_empty());
            }
        }
        let table = stdout(&wormtouch(&["qc", mcap]));
        assert!(table.contains("baseline (ms)"), "{table}");
    }
}

/// Mean of `samples` over `[from_ms, to_ms)` at `rate_hz`, pA (samples in A).
fn mean_pa(samples: &[f64], rate_hz: f64, from_ms: f64, to_ms: f64) -> f64 {
    let a = (from_ms * rate_hz / 1e3).round() as usize;
    let b = (to_ms * rate_hz / 1e3).round() as usize;
    samples[a..b].iter().sum::<f64>() / (b - a) as f64 * 1e12
}

#[test]
fn the_window_of_a_real_sweep_keeps_clear_of_the_capacitive_transient() {
    use wormtouch::sources::heka::{self, HekaOptions};
    let dat = bundle("load-heka-python__1.dat");
    let rec = heka::open(std::path::Path::new(&dat), &HekaOptions::default()).unwrap();
    let sweep = &rec.groups[0].series[0].sweeps[10];
    let current = sweep.trace(TraceKind::Current).unwrap();
    let rate = current.sample_rate_hz();
    let pa = |i: usize| current.samples[i] * 1e12;
    // The sweep: −6.25 pA at t = 0 and a capacitive transient of more than +1500 pA later.
    assert!((pa(0) + 6.25).abs() < 0.01, "{}", pa(0));
    let (peak_at, peak) = (0..current.samples.len())
        .map(|i| (i, pa(i)))
        .max_by(|x, y| x.1.total_cmp(&y.1))
        .unwrap();
    // (+1625 pA in the stored samples at 12.75 ms; the reader saw +1805 pA.)
    assert!(peak > 1500.0, "{peak} pA at sample {peak_at}");

    let rows = qc_json(&["qc", &dat, "--json"]);
    let row = rows
        .iter()
        .find(|r| r["cell"] == 1 && r["series"] == 1 && r["sweep"] == 11)
        .unwrap();
    let w = &row["baseline"];
    let (from, to) = (w["from_ms"].as_f64().unwrap(), w["to_ms"].as_f64().unwrap());
    // The window ends before the transient, and before the amplifier's command steps.
    assert!(
        (to * rate / 1e3) < peak_at as f64,
        "{w} vs the transient at sample {peak_at}"
    );
    assert_eq!(w["source"], "rebuilt-output", "{w}");
    let i = row["holding_current_pa"].as_f64().unwrap();
    assert!(
        (i - mean_pa(&current.samples, rate, from, to)).abs() < 1e-6,
        "{i}"
    );
    assert!((i - pa(0)).abs() < 3.0, "{i} pA vs {} pA at t = 0", pa(0));
    let a = (from * rate / 1e3).round() as usize;
    let b = (to * rate / 1e3).round() as usize;
    let in_window = (a..b).map(pa).fold(0.0f64, |m, x| m.max(x.abs()));
    assert!(in_window < 30.0, "{in_window} pA inside the window {w}");

    // --baseline-ms replaces the window, for every sweep.
    let rows = qc_json(&["qc", &dat, "--json", "--baseline-ms", "1,5"]);
    for r in rows.iter().filter(|r| r["sweep"].is_u64()) {
        assert_eq!(r["baseline"]["source"], "given", "{r}");
        assert_eq!(r["baseline"]["from_ms"].as_f64(), Some(1.0));
        assert_eq!(r["baseline"]["to_ms"].as_f64(), Some(5.0));
    }
    let row = rows
        .iter()
        .find(|r| r["cell"] == 1 && r["series"] == 1 && r["sweep"] == 11)
        .unwrap();
    let i = row["holding_current_pa"].as_f64().unwrap();
    assert!(
        (i - mean_pa(&current.samples, rate, 1.0, 5.0)).abs() < 1e-6,
        "{i}"
    );
    // Bad windows: exit 2, naming what is wrong.
    for (arg, says) in [
        ("5,1", "FROM must be before TO"),
        ("-1,3", "FROM must be ≥ 0"),
        ("0", "expected FROM,TO"),
        ("0,x", "not a number"),
        ("0,1000", "past the end of"),
    ] {
        let o = wormtouch(&["qc", &dat, "--baseline-ms", arg]);
        assert_eq!(o.status.code(), Some(2), "{arg}");
        assert!(stderr(&o).contains(says), "{arg}: {}", stderr(&o));
    }
}

#[test]
fn qc_text_gives_each_reason_once_per_series_with_its_sweeps() {
    // The voltage-clamp bundle held at 0 mV: every sweep of its 4 series has the same
    // reason. The JSON gives every sweep row that reason; the table gives it once per
    // series, for its sweeps ("sweeps 1–11 …").
    let vc = heka_sample("load-heka-python__1.dat");
    let rows: Vec<serde_json::Value> =
        serde_json::from_str(&stdout(&wormtouch(&["qc", &vc, "--json"]))).unwrap();
    assert_eq!(rows.len(), 11 + 11 + 11 + 1 + 4);
    let reasons = |r: &serde_json::Value| -> Vec<String> {
        r["reasons"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_str().unwrap().to_string())
            .collect()
    };
    let held = "held at 0.0 mV, not at the criteria's -60 mV (±5 mV): the leak criterion \
                (±10 pA at -60 mV) was not checked";
    assert!(
        rows.iter()
            .filter(|r| !r["sweep"].is_null())
            .all(|r| reasons(r) == [held]),
        "{rows:?}"
    );
    let text = stdout(&wormtouch(&["qc", &vc]));
    assert_eq!(text.matches(held).count(), 4, "{text}");
    assert!(
        text.lines()
            .any(|l| l.starts_with("    sweeps 1–11") && l.ends_with(held)),
        "{text}"
    );
    assert!(
        text.contains("    series: 11 of 11 sweeps fail\n"),
        "{text}"
    );

    // The synthetic session: only the leaky sweep (series 2, sweep 2) has its reason.
    let dir = tempfile::tempdir().unwrap();
    let path = session(dir.path());
    let text = stdout(&wormtouch(&["qc", path.to_str().unwrap()]));
    let leak = text
        .lines()
        .find(|l| l.contains("more negative than"))
        .unwrap_or_else(|| panic!("{text}"));
    assert!(
        leak.starts_with("    sweep 2: holding current -1"),
        "{text}"
    );
    assert!(text.contains("    series: 1 of 2 sweeps fail\n"), "{text}");
    assert_eq!(
        text.matches("FAIL").count(),
        2,
        "sweep 2 and its series\n{text}"
    );
}

#[test]
fn off_the_criteria_potential_the_leak_is_not_judged() {
    // load-heka-python__1 is held at 0 mV: the one reason of sweep 4 is where it was held,
    // not a leak the criteria do not apply to.
    let vc = heka_sample("load-heka-python__1.dat");
    let rows: Vec<serde_json::Value> =
        serde_json::from_str(&stdout(&wormtouch(&["qc", &vc, "--json"]))).unwrap();
    let sweep4 = rows
        .iter()
        .find(|r| r["series"] == 1 && r["sweep"] == 4)
        .unwrap();
    assert_eq!(
        sweep4["reasons"],
        serde_json::json!([
            "held at 0.0 mV, not at the criteria's -60 mV (±5 mV): the leak criterion (±10 pA at -60 mV) was not checked"
        ])
    );
    assert!(rows.iter().all(|r| {
        r["reasons"]
            .as_array()
            .unwrap()
            .iter()
            .all(|x| !x.as_str().unwrap().contains("more negative"))
    }));
}
