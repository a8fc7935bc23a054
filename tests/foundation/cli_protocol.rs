//! `wormtouch protocol show`.

use super::{stderr, stdout, wormtouch};

#[test]
fn help_lists_protocol_and_qc() {
    let out = stdout(&wormtouch(&["--help"]));
    assert!(out.contains("protocol") && out.contains("qc"), "{out}");
}

#[test]
fn show_json_and_csv_of_the_step_family() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("steps.csv");
    let o = wormtouch(&[
        "protocol",
        "show",
        "protocols/steps_1_to_10um.toml",
        "--json",
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(doc["sweep_count"], 10);
    assert_eq!(doc["deepest"], 10.0);
    assert_eq!(doc["duration_ms"], 9600.0);
    assert_eq!(doc["clamp"], "displacement");
    assert_eq!(doc["sweeps"][2]["segments"][1]["to"], 3.0);
    assert_eq!(doc["sweeps"][2]["stimulus_edges_ms"][0], 100.0);
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t_ms,sweep,command_um,motion_um"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 10 * 6000);
    // Sweep 3, t = 250 ms: command 3 µm, motion settled at 3 µm.
    let r = rows
        .iter()
        .find(|r| r[1] == 3.0 && (r[0] - 250.0).abs() < 1e-9)
        .unwrap();
    assert_eq!(r[2], 3.0);
    assert!((r[3] - 3.0).abs() < 1e-6, "{r:?}");
}

#[test]
fn show_summary_names_the_deepest_point() {
    let o = wormtouch(&["protocol", "show", "protocols/pre_indent_steps.toml"]);
    assert!(o.status.success());
    let out = stdout(&o);
    assert!(out.contains("deepest   10 µm"), "{out}");
    assert!(out.contains("sweeps    5, every 3000 ms"), "{out}");
}

#[test]
fn malformed_protocol_exits_2_naming_file_line_and_field() {
    let o = wormtouch(&[
        "protocol",
        "show",
        "tests/data/protocols/invalid/beyond_travel.toml",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(
        err.contains("beyond_travel.toml: line 5: segment 1 (step): to_um = 25"),
        "{err}"
    );
}
