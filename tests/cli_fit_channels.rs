//! `wormtouch fit channels` end to end on the demo session: the ensemble fit recovers the
//! demo scene's parameters (the model that made the demo's current) within its intervals,
//! writes a fitted scene that `predict` reads back and the plot; bad input exits 2 with a
//! message, and a fit that cannot converge exits 1 saying so.

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;
use std::process::Command;

fn run(args: &[&str], dir: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_wormtouch"))
        .args(args)
        .current_dir(dir)
        .env("WORMTOUCH_CACHE", dir.join("cache"))
        .output()
        .expect("run wormtouch")
}

fn demo() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("recordings/demo.mcap")
        .display()
        .to_string()
}

#[test]
fn ensemble_fit_of_the_demo_recovers_its_scene_and_writes_scene_and_plot() {
    let dir = tempfile::tempdir().unwrap();
    let demo = demo();
    let plot = dir.path().join("fit.png");
    let saved = dir.path().join("fitted.toml");
    let out = run(
        &[
            "fit",
            "channels",
            &demo,
            "--mode",
            "ensemble",
            "--json",
            "--plot",
            plot.to_str().unwrap(),
            "--save-scene",
            saved.to_str().unwrap(),
        ],
        dir.path(),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(doc["status"], "ok");
    // The demo cell 1's population: the series' realization seed, 8 realizations.
    assert_eq!(doc["seed"], 1);
    let fit = &doc["fit"];
    assert_eq!(fit["sweeps"], 10);
    assert_eq!(fit["samples"], 60_000);
    assert_eq!(fit["converged"], 1);
    assert_eq!(fit["realizations"][0]["count"], 8);
    // The demo's own scene: the paper's means (demo::demo_scene).
    let truth = [
        ("g0", 7.2),
        ("g1", 1500.0),
        ("tau", 1.4),
        ("r_cs", 1.0 / 69.5),
        ("r_so", 1.0 / 18.0),
    ];
    for (name, value) in truth {
        let e = fit["estimates"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e["param"] == name)
            .unwrap_or_else(|| panic!("{name} estimated"));
        let (lo, hi) = (
            e["interval"][0].as_f64().unwrap(),
            e["interval"][1].as_f64().unwrap(),
        );
        assert!(
            lo <= value && value <= hi,
            "{name}: the demo's {value} outside [{lo}, {hi}] (fit {})",
            e["value"]
        );
        // An interval that says something: narrower than ±60 % of the value.
        assert!(hi - lo < 1.2 * value, "{name}: [{lo}, {hi}] too wide");
    }
    // The residual is the demo's noise: 1.5 pA amplifier noise and the channel noise.
    let rms = fit["rms_residual_pa"].as_f64().unwrap();
    assert!((2.0..5.0).contains(&rms), "RMS {rms} pA");
    assert!(plot.exists() && plot.with_extension("svg").exists());
    // The fitted scene reads back as a scene with the fitted values.
    let scene = wormtouch::scene::Scene::from_file(&saved).expect("fitted scene");
    let g0 = fit["estimates"][0]["value"].as_f64().unwrap();
    assert_eq!(fit["estimates"][0]["param"], "g0");
    assert!((scene.channels.g0 - g0).abs() <= 1e-12 * g0.abs());
    assert_eq!(scene.mechanics.preset, wormtouch::scene::MeshPreset::Fast);
    // ... and predict runs on it.
    let out = run(
        &[
            "predict",
            "--recording",
            &demo,
            "--scene",
            saved.to_str().unwrap(),
            "--realizations",
            "2",
            "--json",
        ],
        dir.path(),
    );
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn bad_input_and_non_convergence_say_so() {
    let dir = tempfile::tempdir().unwrap();
    let demo = demo();
    for (args, want) in [
        (vec!["--free", "g3"], "unknown parameter \"g3\""),
        (vec!["--free", "g0,g0"], "named twice"),
        (vec!["--realizations", "0"], "expected 1 to 256"),
        (vec!["--series", "7"], "series 7"),
        (
            vec!["--trace", "command=none", "--free", "g0"],
            "no stimulus",
        ),
        (vec!["--mode", "joint"], "expected per-realization"),
    ] {
        let mut all = vec!["fit", "channels", demo.as_str()];
        all.extend(args.iter().copied());
        let out = run(&all, dir.path());
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
    }
    let out = run(&["fit", "channels", "/nonexistent/rec.mcap"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    // Far from the optimum with almost no evaluations allowed: not converged, exit 1.
    let far = dir.path().join("far.toml");
    std::fs::write(
        &far,
        "[mechanics]\npreset = \"fast\"\n[channels]\ng0 = 16.0\ng1 = 300.0\n",
    )
    .unwrap();
    let out = run(
        &[
            "fit",
            "channels",
            &demo,
            "--scene",
            far.to_str().unwrap(),
            "--free",
            "g0,g1",
            "--realizations",
            "1",
            "--patience",
            "1",
            "--json",
        ],
        dir.path(),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("did not converge"), "{err}");
    assert!(err.contains("evaluation limit"), "{err}");
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(doc["status"], "not_converged");
}
