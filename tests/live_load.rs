//! The live path under load and over long sessions, with the real binary over
//! pseudo-terminals (`wormtouch device-sim --pty` → `wormtouch live --headless --json`):
//! with a core kept busy by another process the prediction sheds load and the lag stays
//! bounded; resident memory stays flat; the recording holds every received sample.

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;
use wormtouch::figures::plot::{Mark, Panel, Series, render};
use wormtouch::sources::live::resident::parse_kb;
use wormtouch::sources::mcap_session::read_session;
use wormtouch::sources::{Recording, TraceKind};

#[path = "support/live_sim.rs"]
mod live_sim;
use live_sim::{spawn_sim, write_long_protocol};

const BIN: &str = env!("CARGO_BIN_EXE_wormtouch");

/// Starts `device-sim --pty` with line noise (photodiode noise, random garbage bursts
/// between frames); returns it and the terminal's path.
fn spawn_noisy_sim(protocol: &Path, report: &Path) -> (Child, String) {
    let report = report.to_str().expect("utf-8 path");
    spawn_sim(
        protocol,
        &[
            "--noise",
            "0.002",
            "--garbage",
            "0.01",
            "--seed",
            "11",
            "--linger",
            "0.2",
            "--hold-open",
            "30",
            "--report",
            report,
        ],
    )
}

/// A process that keeps one core busy until dropped.
struct Spinner(Child);

impl Spinner {
    fn start() -> Spinner {
        Spinner(
            Command::new("sh")
                .args(["-c", "while :; do :; done"])
                .spawn()
                .expect("spawn a busy loop"),
        )
    }
}

impl Drop for Spinner {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// VmRSS of process `pid`, MB.
fn rss_mb(pid: u32) -> Option<f64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    parse_kb(&text, "VmRSS:").map(|kb| kb * 1e-3)
}

/// What a run of `live` gave: its JSON, and its resident memory sampled from outside
/// every `every`: (seconds since start, MB).
struct Run {
    stats: Value,
    sent: Value,
    rss: Vec<(f64, f64)>,
    recording: PathBuf,
    _dir: tempfile::TempDir,
}

/// Plays `seconds` of the protocol with line noise into `live --record --headless --json`
/// with `extra` arguments, sampling its resident memory every `every`.
fn run_live(seconds: u64, extra: &[&str], every: Duration) -> Run {
    let dir = tempfile::tempdir().unwrap();
    let protocol = write_long_protocol(dir.path(), seconds);
    let report = dir.path().join("sim.json");
    let recording = dir.path().join("session.mcap");
    let (mut sim, port) = spawn_noisy_sim(&protocol, &report);
    let duration = (seconds as f64 + 1.5).to_string();
    let mut live = Command::new(BIN)
        .arg("live")
        .args([
            "--port",
            &port,
            "--headless",
            "--json",
            "--duration",
            &duration,
        ])
        .arg("--record")
        .arg(&recording)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn live");
    let pid = live.id();
    let start = Instant::now();
    let mut rss = Vec::new();
    let limit = Duration::from_secs(seconds + 120);
    let mut next = Duration::ZERO;
    while live.try_wait().expect("wait").is_none() {
        let now = start.elapsed();
        assert!(now < limit, "live did not exit within {limit:?}");
        if now >= next {
            // Below 1 MB it is the child before `exec`, not yet `live`.
            if let Some(mb) = rss_mb(pid).filter(|&mb| mb >= 1.0) {
                rss.push((now.as_secs_f64(), mb));
            }
            next = now + every;
        }
        std::thread::sleep(Duration::from_millis(50).min(every));
    }
    let out = live.wait_with_output().expect("live output");
    assert!(
        out.status.success(),
        "live failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stats: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "live printed no JSON ({e}); stderr: {}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    let sim_start = Instant::now();
    while sim.try_wait().expect("wait").is_none() {
        if sim_start.elapsed() > Duration::from_secs(40) {
            let _ = sim.kill();
            panic!("device-sim did not exit");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let sent: Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    Run {
        stats,
        sent,
        rss,
        recording,
        _dir: dir,
    }
}

fn u(v: &Value, key: &str) -> u64 {
    v[key]
        .as_u64()
        .unwrap_or_else(|| panic!("`{key}` missing or not a count in {v}"))
}

fn f(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("`{key}` missing or not a number in {v}"))
}

/// Samples of the command channel in the closed recording that were received (its
/// sweeps' samples less those marked lost), over all sweeps.
fn recorded_command_samples(path: &Path) -> u64 {
    let rec: Recording = read_session(path).unwrap();
    rec.all_series()
        .flat_map(|(_, s)| s.sweeps.iter())
        .map(|sweep| {
            let n = sweep
                .trace(TraceKind::Command)
                .map_or(0, |t| t.samples.len());
            (n - sweep.lost_samples()) as u64
        })
        .sum()
}

/// The account every run must balance: every sample the board sent was received or
/// counted lost on the line, none was dropped for a slow prediction, and the recording
/// holds every received one.
fn check_account(run: &Run) {
    let s = &run.stats;
    assert_eq!(
        u(s, "samples") + u(s, "lost_samples"),
        u(&run.sent, "samples_sent")
    );
    assert_eq!(u(s, "dropped_samples"), 0, "{s}");
    assert_eq!(u(s, "dropped_blocks"), 0, "{s}");
    assert_eq!(u(s, "recorded_samples"), u(s, "samples"), "{s}");
    assert!(s["recording_closed"].as_bool().unwrap_or(false), "{s}");
    assert_eq!(recorded_command_samples(&run.recording), u(s, "samples"));
}

/// With one core kept busy by another process, the prediction at the default 64
/// realizations sheds load: the lag's p99 stays well bounded (generously: < 500 ms on a
/// shared 2-core machine), memory stays flat, nothing is dropped and the recording holds
/// every received sample. The numbers are printed (`--nocapture`).
/// `WORMTOUCH_BUSY_S` sets the length (default 20 s).
#[test]
fn a_busy_core_keeps_the_lag_bounded_and_memory_flat() {
    let seconds: u64 = std::env::var("WORMTOUCH_BUSY_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let _busy = Spinner::start();
    let run = run_live(
        seconds,
        &["--synthetic-library", "--lag-budget-ms", "50"],
        Duration::from_millis(500),
    );
    let s = &run.stats;
    let shed = &s["shedding"];
    let p99 = f(&s["lag"], "p99_ms");
    let (start, end) = (f(s, "rss_mb_start"), f(s, "rss_mb_end"));
    // The stream opened `wall_s` before the process ended (start-up, the library and the
    // ensemble, comes before it). After a warm-up of a fifth of the stream (queues,
    // buffers, the recorder's first chunks) and before the exit, the resident memory
    // sampled from outside must not climb.
    let t_end = run.rss.last().map_or(0.0, |r| r.0);
    let opened = t_end - f(s, "wall_s");
    let after: Vec<f64> = run
        .rss
        .iter()
        .filter(|r| r.0 >= opened + seconds as f64 / 5.0 && r.0 <= t_end - 1.0)
        .map(|r| r.1)
        .collect();
    assert!(after.len() >= 10, "{} samples after warm-up", after.len());
    let (lo, hi) = after
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
    println!(
        "{seconds} s, one core busy: lag p50 {} ms, p99 {p99} ms, max {} ms; shedding {shed}; \
         rss {start:.1} → {end:.1} MB (after warm-up {lo:.1}–{hi:.1} MB); samples {} of {}, \
         lost {}, recorded {}",
        s["lag"]["p50_ms"],
        s["lag"]["max_ms"],
        s["samples"],
        run.sent["samples_sent"],
        s["lost_samples"],
        s["recorded_samples"]
    );
    check_account(&run);
    assert!(p99 < 500.0, "lag p99 {p99} ms");
    assert!(hi - lo < 8.0, "resident memory grew {lo:.1} → {hi:.1} MB");
    assert!(
        end - start < 15.0,
        "resident memory grew {start:.1} → {end:.1} MB"
    );
    assert_eq!(shed["realizations_full"].as_u64(), Some(64), "{shed}");
    assert!(shed["lag_budget_ms"].as_f64() == Some(50.0), "{shed}");
    // Whatever was shed, most of the stream was predicted (the lag histogram counts
    // predicted blocks only).
    let predicted = u(&s["lag"], "blocks");
    let unpredicted = u(shed, "unpredicted_blocks") + u(shed, "queue_full_blocks");
    assert!(predicted > 0, "{s}");
    assert!(
        predicted + unpredicted <= u(s, "frames"),
        "{predicted} + {unpredicted} blocks"
    );
}

/// The long soak: `WORMTOUCH_SOAK_S` seconds (default 600) at 10 kHz with line noise, the
/// prediction at the default realizations (`WORMTOUCH_LIVE_ARGS`, default
/// `--synthetic-library`), recorded. Resident memory is sampled every
/// `WORMTOUCH_SOAK_EVERY_S` (default 5) into `docs/figures/live_soak_rss.csv` and drawn
/// in `docs/figures/live_soak_rss.png` (and `.svg`). Asserts: growth after the first
/// minute < 5 MB, nothing dropped, the recording holds every received sample, p99 lag
/// < 50 ms. Not in CI (real time):
/// `WORMTOUCH_SOAK_S=1950 cargo test --release --test live_load -- --ignored soak --nocapture`
/// (at most 2000 s: device-sim's longest protocol is 20 000 000 samples).
#[test]
#[ignore = "real-time run of ten minutes or more"]
fn soak_keeps_memory_flat() {
    let env = |k: &str, d: u64| {
        std::env::var(k)
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(d)
    };
    let figures = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/figures");
    if std::env::var_os("WORMTOUCH_SOAK_REPLOT").is_some() {
        // Redraw the figure from the CSV of the last soak (its title from the variable).
        let text = std::fs::read_to_string(figures.join("live_soak_rss.csv")).unwrap();
        let rss: Vec<(f64, f64)> = text
            .lines()
            .skip(1)
            .filter_map(|l| {
                let (t, mb) = l.split_once(',')?;
                Some((t.parse().ok()?, mb.parse().ok()?))
            })
            .filter(|&(_, mb): &(f64, f64)| mb >= 1.0)
            .collect();
        let title = std::env::var("WORMTOUCH_SOAK_REPLOT").unwrap_or_default();
        plot_rss(&rss, &title, &figures);
        return;
    }
    let seconds = env("WORMTOUCH_SOAK_S", 600);
    // device-sim plays a protocol of at most 20 000 000 samples per channel.
    assert!(
        seconds <= 2000,
        "WORMTOUCH_SOAK_S={seconds}: device-sim plays at most 2000 s at 10 kHz"
    );
    let every = env("WORMTOUCH_SOAK_EVERY_S", 5).max(1);
    let extra =
        std::env::var("WORMTOUCH_LIVE_ARGS").unwrap_or_else(|_| "--synthetic-library".into());
    let args: Vec<&str> = extra.split_whitespace().collect();
    let run = run_live(seconds, &args, Duration::from_secs(every));
    let s = &run.stats;
    let mut csv = String::from("t_s,rss_mb\n");
    for (t, mb) in &run.rss {
        csv.push_str(&format!("{t:.1},{mb:.3}\n"));
    }
    std::fs::write(figures.join("live_soak_rss.csv"), csv).unwrap();
    let warm_s = 60.0f64.min(seconds as f64 / 5.0);
    let after: Vec<f64> = run
        .rss
        .iter()
        .filter(|r| r.0 >= warm_s)
        .map(|r| r.1)
        .collect();
    let first = after.first().copied().unwrap_or(f64::NAN);
    let max = run.rss.iter().map(|r| r.1).fold(0.0f64, f64::max);
    let last = run.rss.last().map_or(f64::NAN, |r| r.1);
    let title = format!(
        "wormtouch live, {seconds} s at 10 kHz, line noise, {}",
        if extra.is_empty() { "defaults" } else { &extra }
    );
    plot_rss(&run.rss, &title, &figures);
    println!(
        "{seconds} s, live {extra:?}: rss {:.1} MB at the start, {first:.1} MB after {warm_s} s, \
         {last:.1} MB at the end, max {max:.1} MB; lag p50 {} ms, p99 {} ms, max {} ms; \
         shedding {}; samples {} received of {} sent, {} lost on the line, dropped {}, \
         recorded {}",
        run.rss.first().map_or(f64::NAN, |r| r.1),
        s["lag"]["p50_ms"],
        s["lag"]["p99_ms"],
        s["lag"]["max_ms"],
        s["shedding"],
        s["samples"],
        run.sent["samples_sent"],
        s["lost_samples"],
        s["dropped_samples"],
        s["recorded_samples"]
    );
    check_account(&run);
    let growth = after.iter().copied().fold(f64::MIN, f64::max) - first;
    assert!(
        growth < 5.0,
        "resident memory grew {growth:.2} MB after warm-up"
    );
    assert!(f(&s["lag"], "p99_ms") < 50.0, "lag {}", s["lag"]);
}

/// Draws resident memory over time, (s, MB), to `live_soak_rss.png` and `.svg` in `dir`.
fn plot_rss(rss: &[(f64, f64)], title: &str, dir: &Path) {
    let panel = Panel {
        title: title.to_string(),
        x_label: "time (min)".into(),
        y_label: "resident memory (MB)".into(),
        series: vec![Series::new(
            "VmRSS of live",
            rss.iter().map(|r| r.0 / 60.0).collect(),
            rss.iter().map(|r| r.1).collect(),
            Mark::Line,
            1,
        )],
        ..Panel::default()
    };
    render(&[panel], 1, &dir.join("live_soak_rss")).unwrap();
}
