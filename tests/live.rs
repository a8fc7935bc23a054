//! End-to-end tests of the live path with the real binary over pseudo-terminals:
//! `wormtouch device-sim --pty` → `wormtouch live --headless`. No hardware.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

const BIN: &str = env!("CARGO_BIN_EXE_wormtouch");

/// A protocol of two 0.3 s sweeps 0.4 s apart (0.7 s of stream).
fn write_protocol(dir: &Path) -> PathBuf {
    let path = dir.join("steps.toml");
    std::fs::write(
        &path,
        r#"name = "two steps"
sample_rate_hz = 10000
[[segment]]
kind = "hold"
depth_um = 0.0
duration_ms = 50.0
[[segment]]
kind = "step"
to_um = 5.0
duration_ms = 200.0
[[segment]]
kind = "step"
to_um = 0.0
duration_ms = 50.0
[sweeps]
count = 2
interval_ms = 400.0
"#,
    )
    .unwrap();
    path
}

/// Starts `device-sim --pty` with extra arguments; returns it and the terminal's path.
fn spawn_sim(protocol: &Path, extra: &[&str]) -> (Child, String) {
    let mut child = Command::new(BIN)
        .arg("device-sim")
        .arg("--protocol")
        .arg(protocol)
        .arg("--pty")
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn device-sim");
    let stdout = child.stdout.take().expect("stdout");
    let mut line = String::new();
    BufReader::new(stdout)
        .read_line(&mut line)
        .expect("pty path");
    let path = line.trim().to_string();
    assert!(path.starts_with("/dev/"), "device-sim printed {line:?}");
    (child, path)
}

fn wait_with_timeout(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("wait") {
            return status;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("process did not exit within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn live(args: &[&str]) -> (Output, Value) {
    let out = Command::new(BIN)
        .arg("live")
        .args(args)
        .output()
        .expect("run live");
    let json: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "live printed no JSON ({e}); stderr: {}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    (out, json)
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

fn u(v: &Value, key: &str) -> u64 {
    v[key]
        .as_u64()
        .unwrap_or_else(|| panic!("`{key}` missing or not a count in {v}"))
}

/// With line noise and corrupted frames, the reader's counters equal the simulator's
/// account of what it broke, and samples carry the device clock.
#[test]
fn corrupted_stream_statistics_match_the_simulator_report() {
    let dir = tempfile::tempdir().unwrap();
    let protocol = write_protocol(dir.path());
    let report = dir.path().join("sim.json");
    let (mut sim, port) = spawn_sim(
        &protocol,
        &[
            "--corrupt",
            "0.06",
            "--garbage",
            "0.03",
            "--seed",
            "7",
            "--clock-start",
            "100",
            "--linger",
            "0.1",
            "--hold-open",
            "20",
            "--report",
            report.to_str().unwrap(),
        ],
    );
    let (out, stats) = live(&["--port", &port, "--headless", "--duration", "1.6", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let status = wait_with_timeout(&mut sim, Duration::from_secs(10));
    assert!(status.success());
    let sent = read_json(&report);
    assert_eq!(sent["ended"], "done", "{sent}");
    let last_seq = u(&sent, "frames_sent") - 1;
    let seqs = sent["corrupted_seqs"].as_array().unwrap();
    assert!(u(&sent, "corrupted_frames") >= 3, "{sent}");
    assert_ne!(
        seqs.last().and_then(Value::as_u64),
        Some(last_seq),
        "ends on a bad frame: change the seed"
    );

    let bad = u(&stats, "crc_errors") + u(&stats, "malformed") + u(&stats, "oversize");
    assert_eq!(
        bad,
        u(&sent, "corrupted_frames") + u(&sent, "garbage_bursts")
    );
    assert_eq!(u(&stats, "resyncs"), u(&sent, "expected_resyncs"));
    assert_eq!(u(&stats, "gaps"), u(&sent, "expected_gaps"));
    assert_eq!(u(&stats, "lost_packets"), u(&sent, "corrupted_frames"));
    assert_eq!(u(&stats, "lost_samples"), u(&sent, "corrupted_samples"));
    assert_eq!(
        u(&stats, "samples"),
        u(&sent, "samples_sent") - u(&sent, "corrupted_samples")
    );
    assert_eq!(
        u(&stats, "frames"),
        u(&sent, "frames_sent") - u(&sent, "corrupted_frames")
    );
    assert_eq!(u(&stats, "dropped_samples"), 0);
    assert_eq!(stats["end"]["reason"], "stopped");
    // Device time, not arrival time: the board's clock started at 100 s.
    assert_eq!(stats["device_time_ns"][0].as_u64(), Some(100_000_000_000));
    assert_eq!(
        stats["device_time_ns"][1].as_u64(),
        sent["end_t_ns"].as_u64()
    );
    assert!(stats["lag"]["p99_ms"].as_f64().is_some());
}

/// A port that cannot be opened is bad input (exit 2) with a message naming it.
#[test]
fn missing_port_is_bad_input() {
    let out = Command::new(BIN)
        .args([
            "live",
            "--port",
            "/dev/does-not-exist-wormtouch",
            "--headless",
            "--duration",
            "1",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/dev/does-not-exist-wormtouch"), "{err}");
}
