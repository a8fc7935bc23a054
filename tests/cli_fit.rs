//! `wormtouch fit pressure` end to end: bad input exits 2 with a message naming the file
//! and line; a fit on a small fast grid prints JSON with the interval and draws the plot.

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::process::Command;

fn run(args: &[&str], cache: &std::path::Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_wormtouch"))
        .args(args)
        .env("WORMTOUCH_CACHE", cache)
        .output()
        .expect("run wormtouch")
}

#[test]
fn bad_input_exits_2_naming_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    for (name, text, want) in [
        ("empty.csv", "", "empty file"),
        ("rows.csv", "w_um,force_un\n", "no data rows"),
        (
            "neg.csv",
            "w_um,force_un\n1,0.1\n-2,0.3\n",
            "line 3: w_um = -2: negative depth",
        ),
        (
            "nan.csv",
            "w_um,force_un,sd_un\n1,NaN,0.01\n",
            "line 2: force_un = NaN",
        ),
        (
            "head.csv",
            "depth,force\n1,2\n",
            "line 1: expected the header",
        ),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let out = run(&["fit", "pressure", path.to_str().unwrap()], dir.path());
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(name) && err.contains(want), "{name}: {err}");
    }
    let out = run(&["fit", "pressure", "/nonexistent/x.csv"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    let ok = dir.path().join("ok.csv");
    std::fs::write(&ok, "w_um,force_un\n1,0.1\n2,0.3\n").unwrap();
    let out = run(
        &["fit", "pressure", ok.to_str().unwrap(), "--free", "q"],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("expected `p` or `p,E`"));
}

#[test]
fn fits_a_stiff_worm_curve_on_a_small_fast_grid_with_json_and_plot() {
    let dir = tempfile::tempdir().unwrap();
    // Eq 12 at p = 40 kPa, R = 24.5 µm, R_b = 10 µm (the model is within a few per cent
    // of it, docs/mechanics.md), 5 % sd.
    let mut csv = String::from("w_um,force_un,sd_un\n");
    for k in 1..=8 {
        let w = k as f64;
        let f = 0.76 * 0.04 * 24.5 * w * (1.0 + 2.1 * 10.0 / 24.5) * (1.0 + 0.66 * w / 24.5);
        csv += &format!("{w},{f},{}\n", 0.05 * f);
    }
    let data = dir.path().join("stiff.csv");
    std::fs::write(&data, csv).unwrap();
    let png = dir.path().join("fit.png");
    let args = [
        "fit",
        "pressure",
        data.to_str().unwrap(),
        "--preset",
        "fast",
        "--per-decade",
        "2",
        "--p-min",
        "4",
        "--p-max",
        "160",
        "--w-max",
        "8",
        "--json",
        "--plot",
        png.to_str().unwrap(),
    ];
    let out = run(&args, dir.path());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let p = &doc["fit"]["p_kpa"];
    let (v, lo, hi) = (
        p["value"].as_f64().unwrap(),
        p["lower"].as_f64().unwrap(),
        p["upper"].as_f64().unwrap(),
    );
    assert!(lo < v && v < hi, "{p}");
    // Eq 12 is the code-aster fit at 40 kPa; our fast mesh is within ~10 % of it.
    assert!((30.0..55.0).contains(&v), "p = {v}");
    assert_eq!(doc["grid"]["cached"], false);
    assert!(std::fs::metadata(&png).unwrap().len() > 1000);
    // The second run reads the cached grid.
    let out = run(&args, dir.path());
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(doc["grid"]["cached"], true);
    assert_eq!(doc["fit"]["p_kpa"]["value"].as_f64().unwrap(), v);
}
