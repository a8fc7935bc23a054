//! `wormtouch measure` end to end on the TRN-rig Patchmaster fixture (tests/data/heka/, with
//! its truth written by the fixture's generator), and the bad inputs the command must name:
//! a unit mismatch, a series without a stimulus, a sidecar naming sweeps that do not exist,
//! a malformed metadata sheet; a batch goes on past a bad file. Sweep exclusions are
//! honoured by `measure`, `qc` and `predict --recording`.

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

const BIN: &str = env!("CARGO_BIN_EXE_wormtouch");

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/heka")
        .join(name)
}

fn rig() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("rigs/goodman-lab.toml")
}

struct Run {
    code: i32,
    stdout: String,
    stderr: String,
}

fn run(args: &[&std::ffi::OsStr]) -> Run {
    let o = Command::new(BIN)
        .args(args)
        .output()
        .expect("run wormtouch");
    Run {
        code: o.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
    }
}

macro_rules! args {
    ($($a:expr),* $(,)?) => { &[$(std::ffi::OsStr::new($a)),*] };
}

fn measure_json(file: &Path, extra: &[&str]) -> (Run, Value) {
    let mut a: Vec<&std::ffi::OsStr> = vec![
        "measure".as_ref(),
        file.as_os_str(),
        "--rig".as_ref(),
        rig().into_os_string().leak(),
        "--json".as_ref(),
    ];
    a.extend(extra.iter().map(std::ffi::OsStr::new));
    let r = run(&a);
    let v = serde_json::from_str(&r.stdout).unwrap_or(Value::Null);
    (r, v)
}

/// The fixture's response shape (truth's `response_model`), smoothed by the lab's 1 ms
/// moving average and integrated finely: (peak pA, time of the peak from the edge, ms).
fn smoothed_peak(peak_pa: f64, rise_ms: f64, tau_ms: f64) -> (f64, f64) {
    let shape = |s: f64| -> f64 {
        if s < 0.0 {
            0.0
        } else if s < rise_ms {
            -peak_pa.abs() * (std::f64::consts::PI * s / (2.0 * rise_ms)).sin().powi(2)
        } else {
            -peak_pa.abs() * (-(s - rise_ms) / tau_ms).exp()
        }
    };
    let boxcar = |t: f64| {
        (0..1000)
            .map(|j| shape(t - 0.5 + (j as f64 + 0.5) * 1e-3))
            .sum::<f64>()
            / 1000.0
    };
    (0..1000)
        .map(|k| k as f64 * 0.01)
        .map(|t| (boxcar(t), t))
        .fold((0.0, 0.0), |a, b| if b.0 < a.0 { b } else { a })
}

fn row(rows: &[Value], cell: u64, series: u64, sweep: u64, stim: u64) -> Option<&Value> {
    rows.iter().find(|r| {
        r["cell"] == cell && r["series"] == series && r["sweep"] == sweep && r["stimulus"] == stim
    })
}

#[test]
fn measure_gives_the_fixtures_truth() {
    let truth: Value =
        serde_json::from_str(&std::fs::read_to_string(data("trn_rig_truth.json")).unwrap())
            .unwrap();
    let model = &truth["response_model"];
    let rise = model["rise_ms"].as_f64().unwrap();
    for file in ["trn_rig_le.dat", "trn_rig_be.dat"] {
        let (r, out) = measure_json(&data(file), &[]);
        assert_eq!(r.code, 0, "{file}: {}", r.stderr);
        let rows = out["rows"].as_array().unwrap();
        let mut checked = 0;
        let mut worst = [0.0f64; 4];
        for cell in truth["cells"].as_array().unwrap() {
            let g = cell["group"].as_u64().unwrap();
            for series in cell["series"].as_array().unwrap() {
                let s = series["series"].as_u64().unwrap();
                for sweep in series["sweep_detail"].as_array().unwrap() {
                    let w = sweep["sweep"].as_u64().unwrap();
                    let stimuli = sweep["stimuli"].as_array().unwrap();
                    let found = rows
                        .iter()
                        .filter(|r| r["cell"] == g && r["series"] == s && r["sweep"] == w)
                        .count();
                    assert_eq!(found, stimuli.len(), "{file} {g}.{s}.{w}: stimuli found");
                    for st in stimuli {
                        let k = st["stimulus"].as_u64().unwrap();
                        let got = row(rows, g, s, w, k).unwrap();
                        let at = format!("{file} {g}.{s}.{w} stimulus {k}");
                        let f = |v: &Value, key: &str| v[key].as_f64().unwrap_or(f64::NAN);
                        assert!(
                            (f(got, "start_ms") - f(st, "start_ms")).abs() <= 0.5,
                            "{at}: {got}"
                        );
                        assert!(
                            (f(got, "size_um") - f(st, "size_um")).abs() <= 0.05,
                            "{at}: {got}"
                        );
                        assert!(
                            (f(got, "position_um") - f(st, "position_um")).abs() <= 0.1,
                            "{at}: {got}"
                        );
                        let Some(resp) = st["response"].as_object() else {
                            continue;
                        };
                        let peak = resp["peak_pa"].as_f64().unwrap();
                        let tau = resp["tau_decay_ms"].as_f64().unwrap();
                        let (want_peak, want_t) = smoothed_peak(peak, rise, tau);
                        // 2 pA noise smoothed over 10 samples: ~0.6 pA SD.
                        let e_peak = (f(got, "peak_pa") - want_peak).abs();
                        assert!(e_peak < 2.0, "{at}: peak {} vs {want_peak}", got["peak_pa"]);
                        let e_t = (f(got, "t_peak_ms") - want_t).abs();
                        assert!(e_t < 1.0, "{at}: t_peak {} vs {want_t}", got["t_peak_ms"]);
                        let want_q = resp["charge_pc"].as_f64().unwrap();
                        // The leak is the mean of the first 30 ms (300 samples of 2 pA noise: 0.115 pA SD),
                        // integrated over 150 ms: 0.017 pC SD, plus 0.008 pC of integrated noise;
                        // 0.08 pC is about 4 SD.
                        let e_q = (f(got, "charge_pc") - want_q).abs();
                        assert!(e_q < 0.08, "{at}: charge {} vs {want_q}", got["charge_pc"]);
                        worst[0] = worst[0].max(e_peak);
                        worst[2] = worst[2].max(e_q);
                        // Decay τ and t½ where the response stands well above the noise.
                        if peak.abs() >= 20.0 {
                            let got_tau = f(got, "tau_decay_ms");
                            let e_tau = (got_tau - tau).abs() / tau;
                            assert!(e_tau < 0.15, "{at}: τ {got_tau} vs {tau}");
                            let want_half = resp["t_half_ms"].as_f64().unwrap() - (want_t - rise);
                            let e_half = (f(got, "t_half_ms") - want_half).abs();
                            assert!(e_half < 1.0, "{at}: t½ {} vs {want_half}", got["t_half_ms"]);
                            worst[1] = worst[1].max(e_tau);
                            worst[3] = worst[3].max(e_half);
                        }
                        checked += 1;
                    }
                }
            }
        }
        eprintln!(
            "{file}: {checked} responses; worst |Δpeak| {:.2} pA, τ {:.1} %, |Δcharge| {:.4} pC, |Δt½| {:.2} ms",
            worst[0],
            worst[1] * 100.0,
            worst[2],
            worst[3]
        );
        assert!(checked > 40, "{checked}");
        // QC travels with each row: TRN1 passes, TRN2 fails (Rs 300 MΩ, −40 pA).
        assert!(
            rows.iter()
                .filter(|r| r["cell"] == 1)
                .all(|r| r["qc_pass"] == true)
        );
        assert!(
            rows.iter()
                .filter(|r| r["cell"] == 2)
                .all(|r| r["qc_pass"] == false)
        );
        // Replicates grouped per cell, pooled across the two cells.
        let cells = out["cells"].as_array().unwrap();
        let steps_on_5 = cells
            .iter()
            .find(|c| {
                c["cell"] == 1
                    && c["protocol"] == "Steps"
                    && c["stimulus"] == 1
                    && c["size_um"]
                        .as_f64()
                        .is_some_and(|v| (v - 5.0).abs() < 0.05)
            })
            .expect("Steps 5 µm on cell 1");
        assert!(steps_on_5["n"].as_u64().unwrap() >= 1);
        let pooled = out["pooled"].as_array().unwrap();
        assert!(
            pooled.iter().any(|p| p["peak_pa"]["n"] == 2),
            "pooled over both cells"
        );
    }
}

#[test]
fn a_batch_goes_on_past_a_bad_file_and_fails_only_when_all_do() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("broken.dat");
    std::fs::write(&bad, b"not a recording at all").unwrap();
    let good = data("trn_rig_le.dat");
    let r = run(args!["measure", &bad, &good, "--rig", &rig(), "--json"]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let out: Value = serde_json::from_str(&r.stdout).unwrap();
    assert_eq!(out["files_measured"], 1);
    let errors = out["errors"].as_array().unwrap();
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(errors[0]["file"].as_str().unwrap().ends_with("broken.dat"));
    assert!(!out["rows"].as_array().unwrap().is_empty());
    assert!(r.stderr.contains("broken.dat: skipped"), "{}", r.stderr);
    let r = run(args!["measure", &bad, "--rig", &rig()]);
    assert_eq!(r.code, 2, "every file failed: {}", r.stderr);
}

#[test]
fn bad_inputs_each_have_their_own_message_and_exit_2() {
    // Unit mismatch: the command trace (V) named as the current (A).
    let r = run(args![
        "measure",
        &data("trn_rig_le.dat"),
        "--trace",
        "current=2,command=1"
    ]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(
        r.stderr.contains("\"V\"") || r.stderr.contains(" V"),
        "{}",
        r.stderr
    );
    assert!(r.stderr.to_lowercase().contains("current"), "{}", r.stderr);
    // No stimulus: a voltage-clamp recording whose only output is the amplifier's command.
    let r = run(args!["measure", &data("load-heka-python__1.dat"), "--json"]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(r.stderr.contains("no stimulus"), "{}", r.stderr);
    let out: Value = serde_json::from_str(&r.stdout).unwrap();
    assert!(!out["no_stimulus"].as_array().unwrap().is_empty());
    // A sidecar naming a sweep that does not exist.
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("cell.dat");
    std::fs::copy(data("trn_rig_le.dat"), &rec).unwrap();
    std::fs::write(
        dir.path().join("cell.dat.exclude"),
        "1.2.3\n1.2.99 # typo\n",
    )
    .unwrap();
    for cmd in [
        args!["measure", &rec, "--rig", &rig()].to_vec(),
        args!["qc", &rec].to_vec(),
        args![
            "predict",
            "--recording",
            &rec,
            "--rig",
            &rig(),
            "--series",
            "1.2"
        ]
        .to_vec(),
    ] {
        let r = run(&cmd);
        assert_eq!(r.code, 2, "{cmd:?}: {}", r.stderr);
        assert!(
            r.stderr.contains("cell.dat.exclude:2")
                && r.stderr.contains("sweep 1.2.99 does not exist"),
            "{cmd:?}: {}",
            r.stderr
        );
    }
    // A malformed metadata sheet names its line; an unknown --where column names itself.
    let sheet = dir.path().join("cells.csv");
    std::fs::write(&sheet, "Cell ID,Included\nTRN1,1\nTRN2,0,extra\n").unwrap();
    let good = data("trn_rig_le.dat");
    let r = run(args![
        "measure",
        &good,
        "--rig",
        &rig(),
        "--metadata",
        &sheet
    ]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(
        r.stderr.contains("cells.csv:3") && r.stderr.contains("3 fields"),
        "{}",
        r.stderr
    );
    std::fs::write(&sheet, "Cell ID,Included\nTRN1,1\nTRN2,0\n").unwrap();
    let r = run(args![
        "measure",
        &good,
        "--rig",
        &rig(),
        "--metadata",
        &sheet,
        "--where",
        "strain=x"
    ]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(r.stderr.contains("no column \"strain\""), "{}", r.stderr);
}

#[test]
fn exclusions_and_metadata_filters_are_honoured() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("cell.dat");
    std::fs::copy(data("trn_rig_le.dat"), &rec).unwrap();
    std::fs::write(
        dir.path().join("cell.dat.exclude"),
        "# set aside\n1.2.1 # seal\n1.2.2\n",
    )
    .unwrap();
    let (r, out) = measure_json(&rec, &[]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert_eq!(out["excluded_sweeps"], 2);
    let rows = out["rows"].as_array().unwrap();
    assert!(
        rows.iter()
            .all(|r| !(r["cell"] == 1 && r["series"] == 2 && r["sweep"].as_u64() < Some(3)))
    );
    assert!(
        rows.iter()
            .any(|r| r["cell"] == 1 && r["series"] == 2 && r["sweep"] == 3)
    );
    // qc skips them too, keeping the other sweeps' numbers.
    let r = run(args!["qc", &rec, "--json"]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let qc: Value = serde_json::from_str(&r.stdout).unwrap();
    let sweeps: Vec<u64> = qc
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["cell"] == 1 && r["series"] == 2)
        .filter_map(|r| r["sweep"].as_u64())
        .collect();
    assert_eq!(sweeps, (3..=10).collect::<Vec<u64>>());
    assert!(r.stderr.contains("2 sweeps excluded"), "{}", r.stderr);
    // --metadata with --where included=1 keeps TRN1 only.
    let sheet = dir.path().join("cells.csv");
    std::fs::write(
        &sheet,
        "Cell ID,Strain,R_s (MΩ),Included\nTRN1,TU2769,150,1\nTRN2,TU2769,300,0\n",
    )
    .unwrap();
    let s = sheet.to_str().unwrap();
    let (r, out) = measure_json(&rec, &["--metadata", s, "--where", "included=1"]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert_eq!(out["filtered_cells"], 1);
    let rows = out["rows"].as_array().unwrap();
    assert!(!rows.is_empty() && rows.iter().all(|r| r["cell"] == 1));
    let cells = out["cells"].as_array().unwrap();
    assert_eq!(cells[0]["metadata"]["Strain"], "TU2769");
    // A range: R_s ≤ 210 keeps TRN1 too; ≤ 100 keeps neither.
    let (_, out) = measure_json(&rec, &["--metadata", s, "--where", "rs=<210"]);
    assert_eq!(out["filtered_cells"], 1);
    let (_, out) = measure_json(&rec, &["--metadata", s, "--where", "R_s (MΩ)=<100"]);
    assert_eq!(out["filtered_cells"], 2);
    // CSV and plots.
    let csv = dir.path().join("rows.csv");
    let plots = dir.path().join("plots");
    let r = run(args![
        "measure",
        &rec,
        "--rig",
        &rig(),
        "--csv",
        &csv,
        "--plots",
        &plots
    ]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("file,cell,series,protocol,sweep,stimulus,kind"));
    assert!(text.lines().count() > 40);
    for name in ["current_depth.png", "charge_depth.png", "on_off_ratio.png"] {
        assert!(plots.join(name).metadata().unwrap().len() > 1000, "{name}");
    }
}
