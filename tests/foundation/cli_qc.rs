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

#[test]
fn qc_of_real_patchmaster_bundles_marks_what_it_cannot_pass() {
    // A voltage-clamp bundle held at 0 mV (VHold = 0 in its amplifier state, heka-format.md
    // §1.5): every row is marked as not held at −60 mV; Rs = 1/G-series = 7.30 MΩ.
    let vc = heka_sample("load-heka-python__1.dat");
    let o = wormtouch(&["qc", &vc, "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let rows: Vec<serde_json::Value> = serde_json::from_str(&stdout(&o)).unwrap();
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
    // A current-clamp bundle has no current trace: no holding current, said so.
    let cc = heka_sample("patchview__test_singleFP.dat");
    let o = wormtouch(&["qc", &cc, "--json", "--strict"]);
    assert_eq!(o.status.code(), Some(1));
    let rows: Vec<serde_json::Value> = serde_json::from_str(&stdout(&o)).unwrap();
    assert!(rows.iter().all(|r| r["holding_current_pa"].is_null()));
    assert!(rows.iter().all(|r| {
        r["reasons"]
            .as_array()
            .unwrap()
            .iter()
            .any(|x| x.as_str().unwrap().starts_with("no holding current"))
    }));
}

#[test]
fn qc_text_gives_each_reason_once_per_series_with_its_sweeps() {
    // The current-clamp bundle: 50 sweeps without a current trace. The JSON gives every
    // row that reason; the table gives it once, for "sweeps 1–50 and the series" (reasons
    // that differ from sweep to sweep, such as where each was held, stay apart).
    let cc = heka_sample("patchview__test_singleFP.dat");
    let rows: Vec<serde_json::Value> =
        serde_json::from_str(&stdout(&wormtouch(&["qc", &cc, "--json"]))).unwrap();
    assert_eq!(rows.len(), 51);
    let reasons = |r: &serde_json::Value| -> Vec<String> {
        r["reasons"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_str().unwrap().to_string())
            .collect()
    };
    let common: Vec<String> = reasons(&rows[0])
        .into_iter()
        .filter(|x| rows.iter().all(|r| reasons(r).contains(x)))
        .collect();
    assert!(
        common.iter().any(|x| x.starts_with("no holding current")),
        "{common:?}"
    );
    let text = stdout(&wormtouch(&["qc", &cc]));
    for reason in &common {
        let line = format!("    sweeps 1–50 and the series: {reason}\n");
        assert_eq!(text.matches(reason.as_str()).count(), 1, "{reason}\n{text}");
        assert!(text.contains(&line), "{line}\n{text}");
    }
    assert!(
        text.contains("    series: 50 of 50 sweeps fail\n"),
        "{text}"
    );
    // The file, the header, 51 rows, one line per distinct reason, the count.
    let mut distinct: Vec<String> = rows.iter().flat_map(reasons).collect();
    distinct.sort();
    distinct.dedup();
    assert_eq!(text.lines().count(), 2 + 51 + distinct.len() + 1, "{text}");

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
    // load-heka-python__1 is held at 0 mV: sweep 4 carries a −14.7 pA baseline, but the
    // one reason is where it was held, not a leak the criteria do not apply to.
    let vc = heka_sample("load-heka-python__1.dat");
    let rows: Vec<serde_json::Value> =
        serde_json::from_str(&stdout(&wormtouch(&["qc", &vc, "--json"]))).unwrap();
    let sweep4 = rows
        .iter()
        .find(|r| r["series"] == 1 && r["sweep"] == 4)
        .unwrap();
    assert!(
        sweep4["holding_current_pa"].as_f64().unwrap() < -10.0,
        "{sweep4}"
    );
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
