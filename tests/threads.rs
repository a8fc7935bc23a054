//! `wormtouch --threads N`: the thread count is an argument, and the answers do not depend
//! on it. Predictions (channel realizations in parallel, summed in index order) are bit
//! for bit the same on 1 and 2 threads; the mechanics (the two-thread elimination-tree
//! factorization against faer's sequential one) agree to rounding.

// Test code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;
use std::process::{Command, Output};

fn wormtouch(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_wormtouch"))
        .args(args)
        .output()
        .expect("running wormtouch")
}

fn json(o: &Output) -> serde_json::Value {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).expect("one JSON document on stdout")
}

/// `predict` on the shipped step family, 8 realizations, the same cached library: the
/// mean and SD of every sample are identical on 1 and 2 threads.
#[test]
fn predictions_are_bit_identical_on_one_and_two_threads() {
    let cache = tempfile::tempdir().unwrap();
    let protocol = Path::new(env!("CARGO_MANIFEST_DIR")).join("protocols/steps_1_to_10um.toml");
    let run = |threads: &str| {
        json(&wormtouch(&[
            "--threads",
            threads,
            "predict",
            "--protocol",
            protocol.to_str().unwrap(),
            "--realizations",
            "8",
            "--cache",
            cache.path().to_str().unwrap(),
            "--json",
        ]))
    };
    let two = run("2");
    let one = run("1");
    let sweeps = two["sweeps"].as_array().unwrap();
    assert_eq!(sweeps.len(), 10);
    for (a, b) in sweeps.iter().zip(one["sweeps"].as_array().unwrap()) {
        for key in ["current_mean_pa", "current_sd_pa"] {
            assert_eq!(a[key], b[key], "{key} of {}", a["sweep"]);
        }
        assert!(a["current_mean_pa"].as_array().unwrap().len() > 1000);
    }
}

/// `mech --preset fast` solved from an empty cache on 1 and on 2 threads: every force of
/// the force–indentation curve agrees to 1e-10 relative (the factorizations differ in
/// the order of their sums only), with the same Newton steps.
#[test]
fn mechanics_agree_to_rounding_on_one_and_two_threads() {
    let run = |threads: &str| {
        let cache = tempfile::tempdir().unwrap();
        json(&wormtouch(&[
            "--threads",
            threads,
            "mech",
            "--preset",
            "fast",
            "--cache",
            cache.path().to_str().unwrap(),
            "--json",
        ]))
    };
    let one = run("1");
    let two = run("2");
    let curve = |v: &serde_json::Value| -> Vec<f64> {
        v["force_indentation"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["force_un"].as_f64().unwrap())
            .collect()
    };
    let (f1, f2) = (curve(&one), curve(&two));
    assert_eq!(f1.len(), f2.len());
    assert!(f1.len() > 10);
    let top = f1.iter().fold(0.0f64, |m, f| m.max(f.abs()));
    assert!(
        top > 1.0,
        "the stiff worm's force at 10 µm is µN-sized: {top}"
    );
    for (a, b) in f1.iter().zip(&f2) {
        assert!((a - b).abs() <= 1e-10 * top, "{a} vs {b}");
    }
    assert_eq!(one["newton"]["steps"], two["newton"]["steps"]);
    assert_eq!(one["newton"]["converged"], true);
}

/// A thread count of 0, or one that is not a number, is refused with exit 2.
#[test]
fn a_bad_thread_count_is_refused() {
    for bad in ["0", "many"] {
        let o = wormtouch(&["--threads", bad, "scene"]);
        assert_eq!(o.status.code(), Some(2), "--threads {bad}");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains("--threads"),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}
