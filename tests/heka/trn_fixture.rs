//! The TRN-rig fixture (`tests/data/heka/trn_rig_{le,be}.dat`, `trn_rig_truth.json`):
//! the committed files are what the writer writes (bundles byte for byte, the truth's
//! numbers to 1e-12); the other checks read the committed truth; our reader reads both byte
//! orders to the same recording; the samples follow the documented response model, command
//! and photodiode; pyheka reads the same trees and samples (`tests/py/heka_cross.py`).
//!
//! Regenerate the files after changing the writer:
//! `WORMTOUCH_WRITE_FIXTURE=1 cargo test --release --test heka trn_fixture`.

use std::path::{Path, PathBuf};
use std::process::Command;

use wormtouch::rig::CommandFilter;
use wormtouch::sources::heka::{self, HekaOptions};
use wormtouch::sources::{Recording, TraceKind, open_recording};

use super::data;
use super::heka_writer::{self as w, CELLS, Order, PROTOCOLS};

const FILES: [(Order, &str); 2] = [
    (Order::Little, "trn_rig_le.dat"),
    (Order::Big, "trn_rig_be.dat"),
];

fn fixture_path(name: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/heka")).join(name)
}

fn truth_text() -> String {
    serde_json::to_string_pretty(&w::trn_truth()).unwrap() + "\n"
}

/// The committed truth, as other tests and tools read it.
fn truth() -> serde_json::Value {
    let path = fixture_path("trn_rig_truth.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Where two JSON documents differ beyond a relative 1e-12 on numbers (the analytic values
/// go through `exp` and the filter's pole finding, whose last bits may differ across libms).
fn json_difference(a: &serde_json::Value, b: &serde_json::Value, at: &str) -> Option<String> {
    use serde_json::Value::{Array, Number, Object};
    match (a, b) {
        (Number(x), Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            ((x - y).abs() > 1e-12 * x.abs().max(y.abs())).then(|| format!("{at}: {x} vs {y}"))
        }
        (Array(x), Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .find_map(|(i, (p, q))| json_difference(p, q, &format!("{at}[{i}]"))),
        (Object(x), Object(y)) if x.len() == y.len() => {
            x.iter().find_map(|(k, p)| match y.get(k) {
                Some(q) => json_difference(p, q, &format!("{at}.{k}")),
                None => Some(format!("{at}.{k}: missing")),
            })
        }
        _ => (a != b).then(|| format!("{at}: {a} vs {b}")),
    }
}

/// Where two byte strings first differ, for a readable failure.
fn first_difference(a: &[u8], b: &[u8]) -> Option<usize> {
    a.iter()
        .zip(b)
        .position(|(x, y)| x != y)
        .or_else(|| (a.len() != b.len()).then(|| a.len().min(b.len())))
}

#[test]
fn committed_files_are_what_the_writer_writes() {
    let write = std::env::var_os("WORMTOUCH_WRITE_FIXTURE").is_some();
    let mut outputs: Vec<(String, Vec<u8>)> = FILES
        .iter()
        .map(|&(order, name)| (name.to_string(), w::trn_fixture(order)))
        .collect();
    outputs.push(("trn_rig_truth.json".into(), truth_text().into_bytes()));
    for (name, bytes) in outputs {
        let path = fixture_path(&name);
        if write {
            std::fs::write(&path, &bytes).unwrap();
            eprintln!("wrote {} ({} bytes)", path.display(), bytes.len());
            continue;
        }
        let committed = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        if name.ends_with(".json") {
            let parse = |b: &[u8]| serde_json::from_slice::<serde_json::Value>(b).unwrap();
            if let Some(d) = json_difference(&parse(&committed), &parse(&bytes), "truth") {
                panic!(
                    "{}: the writer's truth differs: {d}: regenerate with WORMTOUCH_WRITE_FIXTURE=1",
                    path.display()
                );
            }
            continue;
        }
        if let Some(at) = first_difference(&committed, &bytes) {
            panic!(
                "{}: the writer now writes different bytes (first difference at byte {at}; \
                 committed {} bytes, written {}): regenerate with WORMTOUCH_WRITE_FIXTURE=1",
                path.display(),
                committed.len(),
                bytes.len()
            );
        }
    }
}

fn read_fixture(name: &str, options: &HekaOptions) -> Recording {
    let path = data(&format!("heka/{name}"));
    let bytes = std::fs::read(&path).unwrap();
    heka::read_bundle(&bytes, name, options).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn both_byte_orders_read_to_the_same_recording() {
    let le = open_recording(&data("heka/trn_rig_le.dat")).unwrap();
    let be = open_recording(&data("heka/trn_rig_be.dat")).unwrap();
    assert_eq!(le.metadata["byte_order"], "little-endian");
    assert_eq!(be.metadata["byte_order"], "big-endian");
    for rec in [&le, &be] {
        assert!(rec.warnings.is_empty(), "{:?}", rec.warnings);
        assert_eq!(rec.metadata["pul_version"], "9");
        assert_eq!(rec.metadata["pul_level_sizes"], "640,144,1408,288,424");
        assert_eq!(rec.metadata["pgf_level_sizes"], "584,280,400,80");
        assert_eq!(rec.metadata["software"], w::VERSION);
    }
    assert_eq!(le.groups.len(), be.groups.len());
    for (gl, gb) in le.groups.iter().zip(&be.groups) {
        assert_eq!(gl.label, gb.label);
        for (sl, sb) in gl.series.iter().zip(&gb.series) {
            assert_eq!(sl.label, sb.label);
            assert_eq!(sl.amplifier, sb.amplifier);
            assert_eq!(sl.metadata, sb.metadata);
            for (wl, wb) in sl.sweeps.iter().zip(&sb.sweeps) {
                assert_eq!(wl.start_s, wb.start_s);
                assert_eq!(wl.rebuilt, wb.rebuilt);
                for (tl, tb) in wl.traces.iter().zip(&wb.traces) {
                    assert_eq!(
                        (&tl.label, &tl.unit, tl.kind),
                        (&tb.label, &tb.unit, tb.kind)
                    );
                    assert_eq!(tl.sample_interval_s, tb.sample_interval_s);
                    assert!(
                        tl.samples
                            .iter()
                            .zip(&tb.samples)
                            .all(|(a, b)| a.to_bits() == b.to_bits())
                    );
                    assert_eq!(tl.samples.len(), tb.samples.len());
                }
            }
        }
    }
}

#[test]
fn a_trace_stored_in_newtons_reads_as_the_force() {
    // The fixture with its photodiode traces' TrYUnit (byte 96 of the 424-byte trace
    // record, label at byte 4) rewritten from "V" to "N": a force transducer on that ADC.
    let original = read_fixture("trn_rig_le.dat", &HekaOptions::default());
    let mut bytes = std::fs::read(data("heka/trn_rig_le.dat")).unwrap();
    let mut label = [0u8; 32];
    label[..2].copy_from_slice(b"PD");
    let mut patched = 0;
    let mut at = 0;
    while let Some(k) = bytes[at..].windows(32).position(|w| w == label) {
        let start = at + k - 4;
        let unit = start + 96;
        if bytes[unit..unit + 8] == *b"V\0\0\0\0\0\0\0" && bytes[start + 120] == b's' {
            bytes[unit] = b'N';
            patched += 1;
        }
        at += k + 32;
    }
    assert!(patched > 0, "no PD trace record found");
    let rec = heka::read_bundle(&bytes, "force.dat", &HekaOptions::default()).unwrap();
    let mut forces = 0;
    for (g, go) in rec.groups.iter().zip(&original.groups) {
        for (s, so) in g.series.iter().zip(&go.series) {
            for (w, wo) in s.sweeps.iter().zip(&so.sweeps) {
                let f = w.trace(TraceKind::Force).expect("the PD trace, now in N");
                let pd = wo.trace(TraceKind::Photodiode).unwrap();
                assert_eq!((f.label.as_str(), f.unit.as_str()), ("PD", "N"));
                assert!(w.trace(TraceKind::Photodiode).is_none());
                assert_eq!(f.samples, pd.samples);
                forces += 1;
            }
        }
    }
    assert_eq!(forces, patched);
}

#[test]
fn tree_and_amplifier_state_are_the_truth() {
    let truth = truth();
    for (_, name) in FILES {
        let rec = read_fixture(name, &HekaOptions::default());
        assert_eq!(rec.groups.len(), CELLS.len(), "{name}");
        for (g, (group, cell)) in rec.groups.iter().zip(&CELLS).enumerate() {
            let t = &truth["cells"][g];
            assert_eq!(group.label, cell.label);
            assert_eq!(t["label"], cell.label);
            let labels: Vec<&str> = group.series.iter().map(|s| s.label.as_str()).collect();
            assert_eq!(
                labels,
                ["ProbeCalib", "Steps", "PrePulse", "Sine"],
                "{name}"
            );
            for (s, series) in group.series.iter().enumerate() {
                let ts = &t["series"][s];
                assert_eq!(series.sweeps.len() as u64, ts["sweeps"].as_u64().unwrap());
                let rs = series.amplifier.series_resistance_mohm.unwrap();
                assert!(
                    (rs - cell.rs_mohm).abs() < 1e-9 * cell.rs_mohm,
                    "{name}: {rs}"
                );
                let cs = series.amplifier.c_slow_pf.unwrap();
                assert!((cs - cell.c_slow_pf).abs() < 1e-12, "{name}: {cs}");
                assert_eq!(series.amplifier.holding_mv, Some(-60.0));
                assert_eq!(series.metadata["clamp_mode"], "voltage-clamp");
                assert_eq!(series.metadata["amplifier_state_source"], "series record");
                assert_eq!(
                    series.metadata["pgf_outputs"],
                    "DA 3 (V, amplifier), DA 0 (V), DA 1 (V)"
                );
                for sweep in &series.sweeps {
                    let kinds: Vec<(&str, &str, TraceKind)> = sweep
                        .traces
                        .iter()
                        .map(|t| (t.label.as_str(), t.unit.as_str(), t.kind))
                        .collect();
                    assert_eq!(
                        kinds,
                        [
                            ("Imon-1", "A", TraceKind::Current),
                            ("Stim", "V", TraceKind::Command),
                            ("PD", "V", TraceKind::Photodiode)
                        ]
                    );
                    for tr in &sweep.traces {
                        assert_eq!(tr.sample_interval_s, 1e-4);
                        assert_eq!(
                            tr.samples.len() as u64,
                            ts["samples_per_sweep"].as_u64().unwrap()
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn samples_are_the_written_int16_times_the_scaler() {
    let rec = read_fixture("trn_rig_be.dat", &HekaOptions::default());
    for (g, group) in rec.groups.iter().enumerate() {
        for (s, series) in group.series.iter().enumerate() {
            for (k, sweep) in series.sweeps.iter().enumerate() {
                let raw = w::sweep_samples(g, s, k);
                for (t, tr) in sweep.traces.iter().enumerate() {
                    let scaler = if t == 0 {
                        w::CURRENT_SCALER
                    } else {
                        w::VOLTS_SCALER
                    };
                    assert_eq!(tr.samples.len(), raw[t].len());
                    for (i, (&v, &r)) in tr.samples.iter().zip(&raw[t]).enumerate() {
                        assert_eq!(
                            v,
                            f64::from(r) * scaler,
                            "cell {g} series {s} sweep {k} trace {t} sample {i}"
                        );
                    }
                }
            }
        }
    }
}

/// Mean and SD.
fn mean_sd(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    (
        m,
        (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt(),
    )
}

/// Pearson correlation of the common length of `a` and `b`.
fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (ma, sa) = mean_sd(&a[..n]);
    let (mb, sb) = mean_sd(&b[..n]);
    let cov: f64 = a[..n]
        .iter()
        .zip(&b[..n])
        .map(|(x, y)| (x - ma) * (y - mb))
        .sum::<f64>()
        / (n as f64 - 1.0);
    cov / (sa * sb)
}

#[test]
fn current_follows_the_documented_response_model() {
    let truth = truth();
    let rec = read_fixture("trn_rig_le.dat", &HekaOptions::default());
    for (g, group) in rec.groups.iter().enumerate() {
        let leak = truth["cells"][g]["holding_current_pa"].as_f64().unwrap();
        for (s, series) in group.series.iter().enumerate() {
            let ts = &truth["cells"][g]["series"][s];
            let mut residual = Vec::new();
            let mut per_sweep: Vec<Vec<f64>> = Vec::new();
            for (k, sweep) in series.sweeps.iter().enumerate() {
                let first = residual.len();
                let pa: Vec<f64> = sweep.traces[0].samples.iter().map(|a| a * 1e12).collect();
                // The lab's leak estimate: the mean of the first 30 ms.
                let (base, _) = mean_sd(&pa[..300]);
                assert!(
                    (base - leak).abs() < 0.5,
                    "cell {g} series {s} sweep {k}: baseline {base} pA"
                );
                // Model from the truth JSON alone: leak + Σ peak·shape(t − start).
                for (i, v) in pa.iter().enumerate() {
                    let t_ms = i as f64 * 0.1;
                    let mut model = leak;
                    for st in ts["sweep_detail"][k]["stimuli"].as_array().unwrap() {
                        let r = &st["response"];
                        if r.is_null() {
                            continue;
                        }
                        let peak = r["peak_pa"].as_f64().unwrap();
                        let tau = r["tau_decay_ms"].as_f64().unwrap();
                        let rise = r["time_to_peak_ms"].as_f64().unwrap();
                        let ds = t_ms - st["start_ms"].as_f64().unwrap();
                        model += if ds <= 0.0 {
                            0.0
                        } else if ds < rise {
                            peak * (std::f64::consts::FRAC_PI_2 * ds / rise).sin().powi(2)
                        } else {
                            peak * (-(ds - rise) / tau).exp()
                        };
                        // Analytic half-decay and charge as the JSON states them.
                        let t_half = r["t_half_ms"].as_f64().unwrap();
                        assert!((t_half - tau * 2f64.ln()).abs() < 1e-12);
                    }
                    residual.push(v - model);
                }
                per_sweep.push(residual[first..].to_vec());
            }
            // The noise of one sweep is unrelated to any other's, also when shifted by a few
            // samples (streams of a linearly mixed seed would be shifted copies).
            for a in 0..per_sweep.len() {
                for b in a + 1..per_sweep.len() {
                    for lag in 0..4 {
                        for (x, y) in [
                            (&per_sweep[a][lag..], &per_sweep[b][..]),
                            (&per_sweep[a][..], &per_sweep[b][lag..]),
                        ] {
                            let r = correlation(x, y);
                            assert!(
                                r.abs() < 0.08,
                                "cell {g} series {s}: noise of sweeps {a} and {b} correlates, r = {r} at lag {lag}"
                            );
                        }
                    }
                }
            }
            // What is left is the noise: mean 0, SD 2 pA (quantization adds 0.018 pA).
            let (m, sd) = mean_sd(&residual);
            assert!(m.abs() < 0.1, "cell {g} series {s}: residual mean {m} pA");
            assert!(
                (sd - w::CURRENT_NOISE_PA).abs() < 0.06,
                "cell {g} series {s}: residual SD {sd} pA"
            );
        }
    }
    // Charge of the 5 µm on response of cell 1 (Steps sweep 5) by the trapezoid rule over
    // the noise-free model, against the JSON's analytic value.
    let st = &truth["cells"][0]["series"][1]["sweep_detail"][4]["stimuli"][0];
    let r = &st["response"];
    assert_eq!(st["size_um"], 5.0);
    let (peak, tau) = (
        -r["peak_pa"].as_f64().unwrap(),
        r["tau_decay_ms"].as_f64().unwrap(),
    );
    assert!((peak - 60.0 * 5.0 / 8.0).abs() < 1e-12);
    let h = 1e-3;
    let n = (150.0 / h) as usize;
    let trapz: f64 = (0..n)
        .map(|i| {
            0.5 * h
                * (w::response_at(peak, tau, i as f64 * h)
                    + w::response_at(peak, tau, (i + 1) as f64 * h))
        })
        .sum();
    let q = -r["charge_pc"].as_f64().unwrap() * 1e3;
    assert!(
        (trapz - q).abs() < 1e-5 * q,
        "trapezoid {trapz} pA·ms, analytic {q}"
    );
}

#[test]
fn command_is_the_filtered_stimulus_and_the_photodiode_its_calibrated_image() {
    let truth = truth();
    let rec = read_fixture("trn_rig_be.dat", &HekaOptions::default());
    let cos17 = 17f64.to_radians().cos();
    for group in &rec.groups {
        for (s, series) in group.series.iter().enumerate() {
            for (k, sweep) in series.sweeps.iter().enumerate() {
                // The reader's rebuild of pgf channel 2 (the stimulator, DA 0, in V, not
                // through the amplifier) is the DA the writer generated.
                let out = sweep
                    .rebuilt
                    .iter()
                    .find(|o| o.position == 2)
                    .expect("pgf channel 2 rebuilt");
                assert_eq!(
                    (out.dac_channel, out.unit.as_str(), out.amplifier_command),
                    (0, "V", false)
                );
                let da = w::da_volts(&PROTOCOLS[s], k);
                assert_eq!(out.samples.len(), da.len());
                for (a, b) in out.samples.iter().zip(&da) {
                    assert!((a - b).abs() < 1e-12, "series {s} sweep {k}");
                }
                // Trace 2 is that stimulus through the LPF-8, plus noise and quantization.
                let volts: Vec<f64> = out.samples.clone();
                let filtered = CommandFilter::new(2500.0, 8, 1e4).unwrap().filter(&volts);
                let diff: Vec<f64> = sweep.traces[1]
                    .samples
                    .iter()
                    .zip(&filtered)
                    .map(|(a, b)| a - b)
                    .collect();
                let (m, sd) = mean_sd(&diff);
                assert!(
                    m.abs() < 1e-4 && (sd - w::COMMAND_NOISE_V).abs() < 6e-5,
                    "series {s} sweep {k}: {m} {sd}"
                );
                let raw = sweep.traces[1]
                    .samples
                    .iter()
                    .zip(&volts)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                if volts.iter().any(|v| *v != 0.0) {
                    // Unfiltered, the edges would stand out far beyond the noise.
                    assert!(
                        raw > 0.2,
                        "series {s} sweep {k}: the efference copy is not filtered"
                    );
                }
            }
        }
        // ProbeCalib: photodiode steady state (175–225 ms) minus its 30 ms baseline is the
        // axial displacement times the gain.
        let calib = &group.series[0];
        let steps = truth["cells"][0]["series"][0]["calibration_steps_um"]
            .as_array()
            .unwrap();
        for (k, sweep) in calib.sweeps.iter().enumerate() {
            let pd = &sweep.traces[2].samples;
            let (base, _) = mean_sd(&pd[..300]);
            let (steady, _) = mean_sd(&pd[1750..2250]);
            let expect = w::PD_GAIN_V_PER_AXIAL_UM * steps[k].as_f64().unwrap() / cos17;
            assert!(
                (steady - base - expect).abs() < 1e-3,
                "sweep {k}: {} V vs {expect} V",
                steady - base
            );
        }
    }
}

#[test]
fn inspect_reads_both_fixtures() {
    for (_, name) in FILES {
        let path = data(&format!("heka/{name}"));
        let out = Command::new(env!("CARGO_BIN_EXE_wormtouch"))
            .arg("inspect")
            .arg(&path)
            .arg("--json")
            .output()
            .unwrap();
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(doc["groups"].as_array().unwrap().len(), 2);
        let s = &doc["groups"][1]["series"][1];
        assert_eq!(s["label"], "Steps");
        assert_eq!(s["sweep_count"], 10);
        assert_eq!(s["holding_mv"], -60.0);
        assert!((s["series_resistance_mohm"].as_f64().unwrap() - 300.0).abs() < 1e-6);
        assert_eq!(s["sweeps"][0]["traces"][1]["kind"], "command");
        assert_eq!(s["sweeps"][0]["traces"][2]["sample_count"], 6000);
    }
}

// ---------------------------------------------------------------------------------------
// The cross-read by pyheka.
// ---------------------------------------------------------------------------------------

const SCRIPT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/py/heka_cross.py");

/// Whether python3 with pyheka (and numpy) is there (skipped with a notice if not, except
/// under CI).
fn pyheka_ready() -> bool {
    crate::python::python_ready(
        "import numpy, pyheka; from pyheka.pyheka import Bundle",
        "pyheka",
    )
}

/// What our reader reads, for the script: the tree as JSON, and every sample (f64,
/// little-endian) in group, series, sweep, trace order.
fn expectation(rec: &Recording, dir: &Path) -> (PathBuf, PathBuf) {
    let mut samples = Vec::new();
    let groups: Vec<serde_json::Value> = rec
        .groups
        .iter()
        .map(|g| {
            let series: Vec<serde_json::Value> = g
                .series
                .iter()
                .map(|s| {
                    let sweeps: Vec<serde_json::Value> = s
                        .sweeps
                        .iter()
                        .map(|w| {
                            let traces: Vec<serde_json::Value> = w
                                .traces
                                .iter()
                                .map(|t| {
                                    for v in &t.samples {
                                        samples.extend_from_slice(&v.to_le_bytes());
                                    }
                                    serde_json::json!({"label": t.label, "unit": t.unit,
                                        "points": t.samples.len(), "x_interval_s": t.sample_interval_s})
                                })
                                .collect();
                            serde_json::json!({"traces": traces})
                        })
                        .collect();
                    serde_json::json!({
                        "label": s.label,
                        "series_resistance_mohm": s.amplifier.series_resistance_mohm,
                        "c_slow_pf": s.amplifier.c_slow_pf,
                        "holding_mv": s.amplifier.holding_mv,
                        "sweeps": sweeps,
                    })
                })
                .collect();
            serde_json::json!({"label": g.label, "series": series})
        })
        .collect();
    let tree = dir.join("tree.json");
    let bin = dir.join("samples.f64");
    std::fs::write(&tree, serde_json::json!({"groups": groups}).to_string()).unwrap();
    std::fs::write(&bin, samples).unwrap();
    (tree, bin)
}

#[test]
fn pyheka_reads_the_same_trees_and_samples() {
    if !pyheka_ready() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    for (_, name) in FILES {
        let path = data(&format!("heka/{name}"));
        let rec = open_recording(&path).unwrap();
        let (tree, bin) = expectation(&rec, dir.path());
        let out = Command::new("python3")
            .arg(SCRIPT)
            .arg(&path)
            .arg(&tree)
            .arg(&bin)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "pyheka cross-read of {name} failed:\n{stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        // 2 cells × (5 + 10 + 5 + 3 sweeps) × 3 traces.
        assert!(stdout.contains("traces 138 "), "{name}: {stdout}");
        eprintln!("{name}: {stdout}");
    }
}

fn wormtouch(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_wormtouch"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn qc_passes_the_good_cell_and_fails_the_bad_one_for_both_reasons() {
    let truth = truth();
    for (_, name) in FILES {
        let path = data(&format!("heka/{name}"));
        let path = path.to_str().unwrap();
        let out = wormtouch(&["qc", path, "--json"]);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let rows: Vec<serde_json::Value> = serde_json::from_slice(&out.stdout).unwrap();
        // One row per sweep and one per series: 2 × (23 + 4).
        assert_eq!(rows.len(), 54, "{name}");
        for row in &rows {
            let g = row["cell"].as_u64().unwrap() as usize - 1;
            let cell = &truth["cells"][g];
            assert_eq!(row["pass"], cell["passes_qc"], "{name}: {row}");
            let i = row["holding_current_pa"].as_f64().unwrap();
            assert!(
                (i - cell["holding_current_pa"].as_f64().unwrap()).abs() < 0.5,
                "{name}: {row}"
            );
            assert_eq!(
                row["series_resistance_mohm"],
                cell["series_resistance_mohm"]
            );
            let reasons = row["reasons"].to_string();
            if g == 1 {
                assert!(
                    reasons.contains("holding current") && reasons.contains("series resistance"),
                    "{row}"
                );
            } else {
                assert_eq!(row["reasons"].as_array().unwrap().len(), 0, "{row}");
            }
        }
        assert_eq!(wormtouch(&["qc", path, "--strict"]).status.code(), Some(1));
    }
}

#[test]
fn calibrate_finds_the_photodiode_gain_of_both_cells() {
    let truth = truth();
    let expect = truth["rig"]["photodiode_axial_um_per_volt"]
        .as_f64()
        .unwrap();
    for (_, name) in FILES {
        let path = data(&format!("heka/{name}"));
        for group in ["1", "2"] {
            let out = wormtouch(&[
                "calibrate",
                path.to_str().unwrap(),
                "--group",
                group,
                "--json",
            ]);
            assert_eq!(
                out.status.code(),
                Some(0),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            let got = doc["calibration"]["axial_um_per_volt"].as_f64().unwrap();
            // 2 mV photodiode noise over 500 steady samples: well under 0.2 %.
            assert!(
                (got - expect).abs() < 2e-3 * expect,
                "{name} group {group}: {got} µm/V"
            );
        }
    }
}
