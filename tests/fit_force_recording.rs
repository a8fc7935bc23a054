//! `wormtouch fit pressure REC` from a recording's force trace (docs/fit.md, "From a
//! recording").
//!
//! A synthetic displacement-step session is made at a KNOWN pressure: the bead force at
//! each held depth is a DIRECT solve of the indentation model (fast mesh) at the true p,
//! the probe follows the piezo command through the rig's command filter, and the force
//! trace carries an indentation rig's noise (a 3 % scatter between holds, 5 nN of white
//! noise per sample, a 40 nN transducer offset). It is written with our MCAP writer into
//! a temporary directory at test time, read back, and fitted by the CLI on a coarse grid.
//! The points are checked against the truth used to make them, and the interval must
//! cover the true p.

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use wormtouch::fit::grid::force_curve;
use wormtouch::mechanics::Control;
use wormtouch::rig::RigSettings;
use wormtouch::scene::{MechanicsScene, MeshPreset};
use wormtouch::sources::mcap_session::{SessionCompression, write_recording};
use wormtouch::sources::{
    AmplifierState, Group, Recording, Series, SourceFormat, Sweep, Trace, TraceKind, open_recording,
};
use wormtouch::stimulus::CommandToDepth;

/// The pressure the session is made at, kPa.
const P_TRUE_KPA: f64 = 4.0;
const RATE_HZ: f64 = 10_000.0;
/// Samples per ms.
const PER_MS: usize = 10;
const REST_MS: usize = 20;
const HOLD_MS: usize = 60;
/// The held depths of each sweep, µm: single steps and one staircase.
const SWEEPS_UM: [&[f64]; 5] = [&[1.5], &[3.0], &[4.5, 7.5, 9.5], &[6.0], &[8.5]];
/// A sixth sweep, excluded by the sidecar: its force is twice the truth (a slipped bead).
const EXCLUDED_UM: f64 = 5.0;
/// Scatter between holds (relative) and white noise per sample (N) of the force trace.
const HOLD_SCATTER: f64 = 0.03;
const SAMPLE_NOISE_N: f64 = 5e-9;
const OFFSET_N: f64 = 4e-8;

fn scene() -> MechanicsScene {
    MechanicsScene {
        preset: MeshPreset::Fast,
        pressure_kpa: P_TRUE_KPA,
        ..MechanicsScene::default()
    }
}

/// The direct solve at the true p: forces (µN) at `depths` (µm, increasing, from 0).
fn direct_curve(depths: &[f64]) -> Vec<f64> {
    force_curve(&scene(), depths, 0.5, &mut |_| Control::Continue)
        .expect("direct solve")
        .force_un
}

/// Linear interpolation of (x, y) at `x0` (x increasing).
fn interp(x: &[f64], y: &[f64], x0: f64) -> f64 {
    let k = x.partition_point(|&v| v <= x0).clamp(1, x.len() - 1);
    let t = (x0 - x[k - 1]) / (x[k] - x[k - 1]);
    y[k - 1] + t * (y[k] - y[k - 1])
}

fn trace(label: &str, unit: &str, kind: TraceKind, samples: Vec<f64>) -> Trace {
    Trace {
        label: label.into(),
        unit: unit.into(),
        kind,
        sample_interval_s: 1.0 / RATE_HZ,
        t0_s: 0.0,
        samples,
    }
}

/// One truth point: sweep number (from 1), depth µm, force µN with its hold's scatter.
#[derive(Debug, Clone, Copy)]
struct Truth {
    sweep: usize,
    w_um: f64,
    force_un: f64,
}

/// What a session's sweeps look like, for the bad-input variants.
#[derive(Clone, Copy, PartialEq)]
enum Variant {
    Good,
    NoForce,
    ForceInVolts,
    Still,
}

/// The synthetic session and the truth of its points.
fn session(variant: Variant) -> (Recording, Vec<Truth>) {
    let rig = RigSettings::default();
    // The direct curve on a 0.25 µm lattice plus every held depth (exact at the holds,
    // linear in between for the transitions, which the plateaus do not read).
    let mut depths: Vec<f64> = (0..=40).map(|k| 0.25 * k as f64).collect();
    depths.extend(SWEEPS_UM.iter().flat_map(|s| s.iter().copied()));
    depths.push(EXCLUDED_UM);
    depths.sort_by(f64::total_cmp);
    depths.dedup();
    let curve = if variant == Variant::Good {
        direct_curve(&depths)
    } else {
        depths.iter().map(|w| 0.1 * w).collect()
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2019);
    let scatter = Normal::new(0.0, HOLD_SCATTER).unwrap();
    let noise = Normal::new(0.0, SAMPLE_NOISE_N).unwrap();
    let mut truth = Vec::new();
    let mut sweeps = Vec::new();
    let mut start_s = 0.0;
    let all: Vec<&[f64]> = SWEEPS_UM
        .iter()
        .copied()
        .chain(std::iter::once(&[EXCLUDED_UM][..]))
        .collect();
    for (k, holds) in all.iter().enumerate() {
        let excluded = k == SWEEPS_UM.len();
        // The command: rest, each hold, back to rest (as long as the rest).
        let mut target = vec![0.0; REST_MS * PER_MS];
        let mut gain = vec![1.0; REST_MS * PER_MS];
        for &w in *holds {
            let g = if excluded {
                2.0
            } else {
                1.0 + scatter.sample(&mut rng)
            };
            if variant != Variant::Still {
                target.extend(std::iter::repeat_n(w, HOLD_MS * PER_MS));
            } else {
                target.extend(std::iter::repeat_n(0.0, HOLD_MS * PER_MS));
            }
            gain.extend(std::iter::repeat_n(g, HOLD_MS * PER_MS));
            if !excluded {
                truth.push(Truth {
                    sweep: k + 1,
                    w_um: w,
                    force_un: g * interp(&depths, &curve, w),
                });
            }
        }
        target.extend(std::iter::repeat_n(0.0, REST_MS * PER_MS));
        gain.extend(std::iter::repeat_n(1.0, REST_MS * PER_MS));
        let command_v: Vec<f64> = target.iter().map(|w| w * rig.volts_per_um).collect();
        // The probe follows the command through the rig's filter.
        let depth = CommandToDepth::new(&rig, RATE_HZ)
            .unwrap()
            .convert(&command_v);
        let force_n: Vec<f64> = depth
            .iter()
            .zip(&gain)
            .map(|(&d, g)| {
                let f_un = if d > 0.0 {
                    interp(&depths, &curve, d)
                } else {
                    0.0
                };
                g * f_un * 1e-6 + OFFSET_N + noise.sample(&mut rng)
            })
            .collect();
        let mut traces = vec![trace("stim", "V", TraceKind::Command, command_v)];
        match variant {
            Variant::NoForce => {}
            Variant::ForceInVolts => traces.push(trace("Force", "V", TraceKind::Force, force_n)),
            _ => traces.push(trace("Force", "N", TraceKind::Force, force_n)),
        }
        let n = target.len();
        sweeps.push(Sweep {
            label: format!("sweep {}", k + 1),
            start_s,
            traces,
            rebuilt: vec![],
            gaps: vec![],
        });
        start_s += n as f64 / RATE_HZ + 0.5;
    }
    let rec = Recording {
        path: String::new(),
        format: SourceFormat::Synthetic,
        groups: vec![Group {
            label: "worm 1".into(),
            series: vec![Series {
                label: "indentation steps".into(),
                sweeps,
                amplifier: AmplifierState::default(),
                metadata: BTreeMap::new(),
            }],
        }],
        metadata: BTreeMap::from([("synthetic".to_string(), "true".to_string())]),
        warnings: vec![],
    };
    (rec, truth)
}

/// Writes the session to `dir/name` with the sidecar excluding the sixth sweep.
fn write(dir: &Path, name: &str, variant: Variant, exclude: &str) -> (PathBuf, Recording) {
    let (rec, _) = session(variant);
    let path = dir.join(name);
    write_recording(&path, &rec, &[], SessionCompression::Zstd).unwrap();
    std::fs::write(dir.join(format!("{name}.exclude")), exclude).unwrap();
    (path, rec)
}

fn run(args: &[&str], cache: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_wormtouch"))
        .args(args)
        .env("WORMTOUCH_CACHE", cache)
        .output()
        .expect("run wormtouch")
}

#[test]
fn a_force_step_session_at_a_known_pressure_is_read_back_and_fitted() {
    let dir = tempfile::tempdir().unwrap();
    let (rec, truth) = session(Variant::Good);
    let path = dir.path().join("force-steps.mcap");
    write_recording(&path, &rec, &[], SessionCompression::Zstd).unwrap();
    std::fs::write(
        dir.path().join("force-steps.mcap.exclude"),
        "1.1.6 # bead slipped\n",
    )
    .unwrap();
    // The force trace reads back as the force, in N, bit for bit.
    let back = open_recording(&path).unwrap();
    for (a, b) in back.groups[0].series[0]
        .sweeps
        .iter()
        .zip(&rec.groups[0].series[0].sweeps)
    {
        let (fa, fb) = (
            a.trace(TraceKind::Force).unwrap(),
            b.trace(TraceKind::Force).unwrap(),
        );
        assert_eq!((fa.label.as_str(), fa.unit.as_str()), ("Force", "N"));
        assert!(
            fa.samples
                .iter()
                .zip(&fb.samples)
                .all(|(x, y)| x.to_bits() == y.to_bits())
                && fa.samples.len() == fb.samples.len()
        );
    }
    let p = path.to_str().unwrap();
    let args = [
        "fit",
        "pressure",
        p,
        "--series",
        "1.1",
        "--preset",
        "fast",
        "--per-decade",
        "4",
        "--p-min",
        "1",
        "--p-max",
        "16",
        "--w-max",
        "10",
        "--json",
    ];
    let out = run(&args, dir.path());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let points = doc["recording"]["points"].as_array().unwrap();
    assert_eq!(points.len(), truth.len(), "{}", doc["recording"]);
    // Each point is its hold's depth (from first contact) and force, named by its sweep.
    for (got, want) in points.iter().zip(&truth) {
        assert_eq!(got["sweep_number"].as_u64().unwrap() as usize, want.sweep);
        let w = got["w_um"].as_f64().unwrap();
        let f = got["force_un"].as_f64().unwrap();
        assert!((w - want.w_um).abs() < 1e-4, "{got} vs {want:?}");
        // The mean of 300 samples of 5 nN noise, less the rest's mean: ~0.4 nN.
        assert!((f - want.force_un).abs() < 2e-3, "{got} vs {want:?}");
    }
    let left_out = doc["recording"]["left_out"].as_array().unwrap();
    assert_eq!(left_out.len(), 1, "{left_out:?}");
    assert!(left_out[0]["sweep"].as_str().unwrap().ends_with("sweep 6"));
    assert!(
        left_out[0]["reason"]
            .as_str()
            .unwrap()
            .contains("bead slipped")
    );
    assert!(
        doc["recording"]["depth_source"]
            .as_str()
            .unwrap()
            .contains("through the rig's command filter")
    );
    // The fit: the interval covers the true p.
    let fit = &doc["fit"];
    let (v, lo, hi) = (
        fit["p_kpa"]["value"].as_f64().unwrap(),
        fit["p_kpa"]["lower"].as_f64().unwrap(),
        fit["p_kpa"]["upper"].as_f64().unwrap(),
    );
    eprintln!("p = {v:.4} kPa [{lo:.4}, {hi:.4}], truth {P_TRUE_KPA}");
    assert!(lo <= P_TRUE_KPA && P_TRUE_KPA <= hi, "{}", fit["p_kpa"]);
    assert!((v / P_TRUE_KPA - 1.0).abs() < 0.15, "p = {v}");
    assert_eq!(fit["interval"]["kind"], "F");
    assert_eq!(fit["points"].as_u64().unwrap() as usize, truth.len());
    assert!(
        fit["source"]
            .as_str()
            .unwrap()
            .contains("force-steps.mcap: cell 1, series 1")
    );
    // The human output names each point's sweep.
    let out = run(&args[..args.len() - 1], dir.path());
    let text = String::from_utf8_lossy(&out.stdout);
    eprintln!("{text}");
    assert_eq!(out.status.code(), Some(0), "{text}");
    assert!(text.contains("cell 1, series 1, sweep 3"), "{text}");
    assert!(
        text.contains("left out cell 1, series 1, sweep 6: excluded: bead slipped"),
        "{text}"
    );
}

#[test]
fn bad_recordings_exit_2_naming_the_file_and_what_is_missing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let fit = |file: &Path, extra: &[&str]| {
        let mut args = vec!["fit", "pressure", file.to_str().unwrap()];
        args.extend_from_slice(extra);
        let out = run(&args, d);
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).to_string(),
        )
    };
    let (no_force, _) = write(d, "no-force.mcap", Variant::NoForce, "");
    let (code, err) = fit(&no_force, &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("no-force.mcap: cell 1, series 1, sweep 1: no force trace")
            && err.contains("--trace force="),
        "{err}"
    );
    let (volts, _) = write(d, "volts.mcap", Variant::ForceInVolts, "");
    let (code, err) = fit(&volts, &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("volts.mcap") && err.contains("is in \"V\": expected N"),
        "{err}"
    );
    let (still, _) = write(d, "still.mcap", Variant::Still, "");
    let (code, err) = fit(&still, &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("still.mcap: cell 1, series 1: no held step found")
            && err.contains("does not move"),
        "{err}"
    );
    let all = "1.1.1\n1.1.2\n1.1.3\n1.1.4\n1.1.5\n1.1.6\n";
    let (excluded, _) = write(d, "excluded.mcap", Variant::Still, all);
    let (code, err) = fit(&excluded, &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("excluded.mcap: cell 1, series 1: every sweep is excluded"),
        "{err}"
    );
    let (code, err) = fit(&still, &["--series", "1.2"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("still.mcap") && err.contains("cell 1 has 1 series"),
        "{err}"
    );
    // A role the profile names that the file does not have.
    let (code, err) = fit(&still, &["--trace", "force=7"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("no force trace"), "{err}");
    // An empty file named like a recording.
    let empty = d.join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let (code, err) = fit(&empty, &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("empty.mcap") && err.contains("empty file"),
        "{err}"
    );
    // A recording without an extension is found by its first bytes.
    let bare = d.join("session");
    std::fs::copy(&no_force, &bare).unwrap();
    let (code, err) = fit(&bare, &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("no force trace"), "{err}");
    // Recording options on a CSV.
    let csv = d.join("w.csv");
    std::fs::write(&csv, "w_um,force_un\n1,0.1\n2,0.3\n").unwrap();
    let (code, err) = fit(&csv, &["--series", "1.1"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("w.csv") && err.contains("--series read a recording"),
        "{err}"
    );
}
