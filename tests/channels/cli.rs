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
