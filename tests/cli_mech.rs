//! `wormtouch mech --json`: one JSON document with the keys of issue 3, exit code 0; a bad
//! scene value exits 2 with a message naming the key.

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::process::Command;

#[test]
fn mech_json_has_the_issue_keys() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_wormtouch"))
        .args([
            "mech", "--preset", "fast", "--w-max", "1", "--w-step", "1", "--json", "--cache",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in ["elements", "nodes", "dofs"] {
        assert!(v["mesh"][key].as_u64().unwrap() > 0);
    }
    for key in ["R0_um", "t0_um", "L0_um"] {
        assert!(v["no_stress"][key].as_f64().unwrap() > 0.0);
        assert!(v["eq23_fit"][key].as_f64().unwrap() > 0.0);
    }
    assert!((v["pressurized"]["R_um"].as_f64().unwrap() - 24.5).abs() < 1e-6);
    assert!((v["pressurized"]["t_um"].as_f64().unwrap() - 1.0).abs() < 1e-6);
    assert!((v["pressurized"]["L_um"].as_f64().unwrap() - 1000.0).abs() < 1e-6);
    let fi = v["force_indentation"].as_array().unwrap();
    assert_eq!(fi.len(), 2);
    assert!(fi[1]["force_un"].as_f64().unwrap() > 0.5 && fi[1]["w_um"].as_f64().unwrap() == 1.0);
    let prof = &v["profiles"][1];
    assert_eq!(
        prof["y_um"].as_array().unwrap().len(),
        prof["uz_um"].as_array().unwrap().len()
    );
    assert!(v["y_half_um"][1]["y_half_um"].as_f64().unwrap() > 0.0);
    let kappa = v["bulk_modulus_kpa"].as_f64().unwrap();
    assert!((150.0..230.0).contains(&kappa));
    assert!(v["newton"]["converged"].as_bool().unwrap());
    assert!(v["newton"]["iterations"].as_u64().unwrap() > 0);
    assert!(v["newton"]["steps"].as_u64().unwrap() > 0);
    assert!(v["newton"]["max_residual"].as_f64().unwrap() < 1e-3);
    assert!(v["wall_s"].as_f64().unwrap() > 0.0);
}

#[test]
fn mech_rejects_a_bad_depth() {
    let out = Command::new(env!("CARGO_BIN_EXE_wormtouch"))
        .args(["mech", "--w-max=-3"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("w_max"), "{err}");
}
