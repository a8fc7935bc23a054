//! End-to-end tests of the live path with the real binary over pseudo-terminals:
//! `wormtouch device-sim --pty` → `wormtouch live --headless`. No hardware.

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;
#[path = "support/live_sim.rs"]
mod live_sim;
#[path = "support/tmux.rs"]
mod tmux;
use live_sim::{spawn_sim, write_long_protocol};
use tmux::{Tmux, assert_exited_and_restored};
use wormtouch::protocol::Protocol;
use wormtouch::rig::RigSettings;
use wormtouch::sources::mcap_session::read_session;
use wormtouch::sources::{Recording, TraceKind};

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
    let (out, stats) = live(&[
        "--port",
        &port,
        "--headless",
        "--duration",
        "1.6",
        "--json",
        "--no-predict",
    ]);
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
    // The board's end-of-session packet: a normal end, every sample accounted for.
    assert_eq!(stats["end"]["reason"], "finished", "{stats}");
    assert_eq!(u(&stats, "samples_sent"), u(&sent, "samples_sent"));
    assert_eq!(
        u(&stats, "samples") + u(&stats, "lost_samples"),
        u(&sent, "samples_sent")
    );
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
            "--no-predict",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/dev/does-not-exist-wormtouch"), "{err}");
}

/// The board vanishing mid-session (the simulator closes the terminal abruptly) is
/// reported: exit code 1, `end.reason` = `port-lost`, everything before it counted.
#[test]
fn unplugged_port_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let protocol = write_protocol(dir.path());
    let report = dir.path().join("sim.json");
    let mcap = dir.path().join("unplugged.mcap");
    let (mut sim, port) = spawn_sim(
        &protocol,
        &["--stop-after", "0.35", "--report", report.to_str().unwrap()],
    );
    let (out, stats) = live(&[
        "--port",
        &port,
        "--headless",
        "--duration",
        "5",
        "--json",
        "--no-predict",
        "--reconnect-timeout",
        "0",
        "--record",
        mcap.to_str().unwrap(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("lost mid-session") && err.contains(&port),
        "{err}"
    );
    assert_eq!(stats["end"]["reason"], "port-lost");
    assert!(
        stats["wall_s"].as_f64().unwrap() < 4.0,
        "ended at the unplug, not the duration"
    );
    assert!(wait_with_timeout(&mut sim, Duration::from_secs(5)).success());
    let sent = read_json(&report);
    assert_eq!(sent["ended"], "stop-after");
    // What was still in the terminal's buffer when it closed is lost, as on a real unplug:
    // at most the last few packets.
    let (got, total) = (u(&stats, "samples"), u(&sent, "samples_sent"));
    assert!(
        got <= total && got + 300 >= total,
        "{got} of {total} samples"
    );
    assert!(got >= 3000, "{got} samples before the unplug at 0.35 s");
    assert_eq!(u(&stats, "crc_errors") + u(&stats, "malformed"), 0);
    // The recording was closed properly: summary and index present, no warnings.
    assert_eq!(stats["recording_closed"], true);
    let rec = read_session(&mcap).unwrap();
    assert!(rec.warnings.is_empty(), "{:?}", rec.warnings);
    assert_eq!(check_recording_against_protocol(&rec, &protocol, 1), got);
    let index = wormtouch::sources::mcap_session::IndexedSession::open(&mcap).unwrap();
    assert!(index.is_indexed());
}

/// Long run at 10 kHz: no sample dropped, lag percentiles printed. Not in CI (it runs in
/// real time): `WORMTOUCH_LONG_RUN_S=600 cargo test --release --test live -- --ignored
/// long_run --nocapture` (default 60 s). The `live` arguments after the port come from
/// `WORMTOUCH_LIVE_ARGS` (default `--synthetic-library --realizations 16`).
#[test]
#[ignore = "real-time run of a minute or more"]
fn long_run_drops_nothing() {
    let seconds: u64 = std::env::var("WORMTOUCH_LONG_RUN_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60);
    let extra = std::env::var("WORMTOUCH_LIVE_ARGS")
        .unwrap_or_else(|_| "--synthetic-library --realizations 16".into());
    let dir = tempfile::tempdir().unwrap();
    let protocol = write_long_protocol(dir.path(), seconds);
    let report = dir.path().join("sim.json");
    let (mut sim, port) = spawn_sim(
        &protocol,
        &[
            "--linger",
            "0.2",
            "--hold-open",
            "30",
            "--report",
            report.to_str().unwrap(),
        ],
    );
    let duration = (seconds as f64 + 1.5).to_string();
    let mut args = vec![
        "--port",
        port.as_str(),
        "--headless",
        "--duration",
        &duration,
        "--json",
    ];
    args.extend(extra.split_whitespace());
    let (out, stats) = live(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(wait_with_timeout(&mut sim, Duration::from_secs(30)).success());
    let sent = read_json(&report);
    println!(
        "{} s at 10 kHz, live {extra:?}: samples {} of {}, dropped {}, lag p50 {} ms, p99 {} ms, max {} ms",
        seconds,
        stats["samples"],
        sent["samples_sent"],
        stats["dropped_samples"],
        stats["lag"]["p50_ms"],
        stats["lag"]["p99_ms"],
        stats["lag"]["max_ms"]
    );
    assert_eq!(u(&stats, "samples"), u(&sent, "samples_sent"));
    assert_eq!(u(&stats, "dropped_samples"), 0);
    assert_eq!(u(&stats, "gaps"), 0);
}

/// The device-sim's ADC resolution, V per count (±10 V, 16 bits).
const LSB_V: f64 = 10.0 / 32768.0;

/// Checks a recording against the protocol it was played from: sweep k's command trace
/// starts with the protocol's sweep k at 0.418 V/µm (within half an ADC count) and rests at
/// 0 V after it; the photodiode is the rig-filtered motion. Returns the samples checked.
fn check_recording_against_protocol(
    rec: &Recording,
    protocol: &Path,
    sweeps_expected: usize,
) -> u64 {
    let rig = RigSettings::default();
    let proto = Protocol::from_file(protocol).unwrap();
    let expected = proto.sweeps();
    let sweeps: Vec<_> = rec
        .all_series()
        .flat_map(|(_, s)| s.sweeps.iter())
        .collect();
    assert_eq!(sweeps.len(), sweeps_expected, "sweeps in the recording");
    let mut checked = 0;
    for (k, sweep) in sweeps.iter().enumerate() {
        let cmd = sweep.trace(TraceKind::Command).expect("command trace");
        let pd = sweep
            .trace(TraceKind::Photodiode)
            .expect("photodiode trace");
        assert_eq!(cmd.samples.len(), pd.samples.len());
        assert!((cmd.sample_interval_s - 1e-4).abs() < 1e-12);
        let want = &expected[k];
        let motion = want.motion(&rig).unwrap();
        // Samples lost on the line are filled and marked: only received ones are checked.
        let filled = sweep.gap_ranges(cmd);
        assert_eq!(filled, sweep.gap_ranges(pd));
        assert!(
            cmd.t0_s.abs() < 1e-9,
            "sweep {k} starts {} s late",
            cmd.t0_s
        );
        for (i, &v) in cmd.samples.iter().enumerate() {
            if filled.iter().any(|r| r.contains(&i)) {
                continue;
            }
            let (c, p) = match want.command.get(i) {
                Some(&um) => (um * rig.volts_per_um, motion[i] * rig.volts_per_um),
                None => (0.0, 0.0),
            };
            assert!(
                (v - c).abs() <= LSB_V / 2.0 + 1e-12,
                "sweep {k} sample {i}: {v} V, sent {c} V"
            );
            let q = pd.samples[i];
            assert!(
                (q - p).abs() <= LSB_V / 2.0 + 1e-12,
                "sweep {k} photodiode {i}: {q} V vs {p} V"
            );
        }
        checked += cmd.samples.len() as u64 - sweep.lost_samples() as u64;
    }
    checked
}

/// A lossy link (`device-sim --corrupt`) recorded to the end of the protocol: the protocol
/// finishes normally (exit 0, "protocol finished"), sent = received + lost exactly, every
/// received sample lies inside its sweep at its device time with the value sent, and each
/// lost packet is a marked gap inside its sweep (the sweep keeps its full length).
#[test]
fn lossy_recording_keeps_every_received_sample_inside_its_sweep() {
    let dir = tempfile::tempdir().unwrap();
    let protocol = write_protocol(dir.path());
    let report = dir.path().join("sim.json");
    let mcap = dir.path().join("lossy.mcap");
    let (mut sim, port) = spawn_sim(
        &protocol,
        &[
            "--corrupt",
            "0.08",
            "--seed",
            "3",
            "--linger",
            "0.1",
            "--report",
            report.to_str().unwrap(),
        ],
    );
    let (out, stats) = live(&[
        "--port",
        &port,
        "--headless",
        "--duration",
        "10",
        "--json",
        "--no-predict",
        "--record",
        mcap.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("protocol finished"), "{err}");
    assert!(!err.contains("lost mid-session"), "{err}");
    assert_eq!(stats["end"]["reason"], "finished", "{stats}");
    assert!(
        stats["wall_s"].as_f64().unwrap() < 5.0,
        "ended at the end packet"
    );
    assert!(wait_with_timeout(&mut sim, Duration::from_secs(10)).success());
    let sent = read_json(&report);
    assert_eq!(sent["ended"], "done", "{sent}");
    let (received, lost) = (u(&stats, "samples"), u(&stats, "lost_samples"));
    assert!(u(&sent, "corrupted_sample_packets") >= 2, "{sent}");
    assert_eq!(lost, u(&sent, "corrupted_samples"), "{sent}");
    assert_eq!(received + lost, u(&sent, "samples_sent"));
    assert_eq!(u(&stats, "samples_sent"), u(&sent, "samples_sent"));
    assert_eq!(u(&stats, "recorded_samples"), received);
    assert_eq!(u(&stats, "recorded_gap_samples"), lost);

    let rec = read_session(&mcap).unwrap();
    assert!(rec.warnings.is_empty(), "{:?}", rec.warnings);
    let sweeps: Vec<_> = rec
        .all_series()
        .flat_map(|(_, s)| s.sweeps.iter())
        .collect();
    assert_eq!(sweeps.len(), 2, "a sweep marker was lost: change the seed");
    let marked: usize = sweeps.iter().map(|s| s.lost_samples()).sum();
    assert_eq!(marked as u64, lost, "every lost sample is a marked gap");
    let full: u64 = sweeps
        .iter()
        .map(|s| s.trace(TraceKind::Command).unwrap().samples.len() as u64)
        .sum();
    assert_eq!(
        full,
        u(&sent, "samples_sent"),
        "sweeps keep their full length"
    );
    let checked = check_recording_against_protocol(&rec, &protocol, 2);
    assert_eq!(
        checked, received,
        "every received sample, at its device time"
    );
}

/// `device-sim --pty` → `live --headless --record`: every sample recorded equals the
/// sample sent, sweeps are marked, and the closed file has no warnings.
#[test]
fn recorded_samples_equal_samples_sent() {
    let dir = tempfile::tempdir().unwrap();
    let protocol = write_protocol(dir.path());
    let report = dir.path().join("sim.json");
    let mcap = dir.path().join("live.mcap");
    let (mut sim, port) = spawn_sim(
        &protocol,
        &[
            "--clock-start",
            "3",
            "--linger",
            "0.1",
            "--hold-open",
            "20",
            "--report",
            report.to_str().unwrap(),
        ],
    );
    let (out, stats) = live(&[
        "--port",
        &port,
        "--headless",
        "--duration",
        "1.5",
        "--json",
        "--synthetic-library",
        "--realizations",
        "2",
        "--record",
        mcap.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(wait_with_timeout(&mut sim, Duration::from_secs(10)).success());
    let sent = read_json(&report);
    assert_eq!(stats["recording_closed"], true);
    assert_eq!(u(&stats, "recorded_samples"), u(&sent, "samples_sent"));
    assert_eq!(u(&stats, "recorded_sweeps"), 2);
    let rec = read_session(&mcap).unwrap();
    assert!(rec.warnings.is_empty(), "{:?}", rec.warnings);
    let checked = check_recording_against_protocol(&rec, &protocol, 2);
    assert_eq!(checked, u(&sent, "samples_sent"));
}

/// SIGKILL mid-session: the partial file opens and holds every sample up to at most one
/// second before the kill, each equal to the sample sent.
#[test]
fn killed_recorder_loses_at_most_the_last_second() {
    let dir = tempfile::tempdir().unwrap();
    let protocol = write_long_protocol(dir.path(), 4);
    let report = dir.path().join("sim.json");
    let mcap = dir.path().join("killed.mcap");
    let (mut sim, port) = spawn_sim(
        &protocol,
        &["--hold-open", "20", "--report", report.to_str().unwrap()],
    );
    let mut recorder = Command::new(BIN)
        .args([
            "live",
            "--port",
            &port,
            "--headless",
            "--duration",
            "30",
            "--json",
            "--synthetic-library",
            "--realizations",
            "1",
            "--record",
        ])
        .arg(&mcap)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(2300));
    recorder.kill().unwrap(); // SIGKILL
    recorder.wait().unwrap();
    // The simulator notices the reader is gone and reports what it had sent by then.
    assert!(wait_with_timeout(&mut sim, Duration::from_secs(10)).success());
    let sent = read_json(&report);
    assert_eq!(sent["ended"], "reader-closed", "{sent}");
    let sent_until_ns = u(&sent, "end_t_ns");
    assert!(sent_until_ns > 1_500_000_000, "{sent_until_ns}");
    let rec = read_session(&mcap).unwrap();
    let sweeps = rec.all_series().map(|(_, s)| s.sweeps.len()).sum::<usize>();
    let checked = check_recording_against_protocol(&rec, &protocol, sweeps);
    // `wormtouch inspect` opens the partial file and counts the same samples.
    let out = Command::new(BIN)
        .args(["inspect", "--json", "--all"])
        .arg(&mcap)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let doc: Value = serde_json::from_slice(&out.stdout).unwrap();
    let mut inspected = 0;
    for group in doc["groups"].as_array().unwrap() {
        for series in group["series"].as_array().unwrap() {
            for sweep in series["sweeps"].as_array().unwrap() {
                for trace in sweep["traces"].as_array().unwrap() {
                    if trace["kind"] == "command" {
                        inspected += u(trace, "sample_count");
                    }
                }
            }
        }
    }
    assert_eq!(inspected, checked);
    let recorded_until_ns = checked * 100_000;
    eprintln!("killed: recorded up to {recorded_until_ns} ns of {sent_until_ns} ns sent");
    assert!(
        recorded_until_ns + 1_000_000_000 >= sent_until_ns,
        "recorded up to {recorded_until_ns} ns, sent up to {sent_until_ns} ns"
    );
}

/// The first number right after `key` on the screen (e.g. `recording 12300 samples`).
fn count_after(screen: &str, key: &str) -> Option<u64> {
    screen.match_indices(key).find_map(|(at, _)| {
        let digits: String = screen[at + key.len()..]
            .chars()
            .take_while(|c| c.is_ascii_digit())
            .collect();
        digits.parse().ok()
    })
}

/// A tmux server of its own, killed when dropped.
/// The live view in a real terminal (tmux), fed by `device-sim --pty`, recording: it
/// follows the stream; space freezes it (pause-and-inspect) while the recording keeps
/// growing (the counter on screen, then the file); a scene edit reaches the predictor
/// and the view says from which device time; `q` quits with exit code 0, the terminal
/// restored, and the recording closed (index, no warnings) holding everything counted
/// while frozen.
#[test]
fn live_view_freezes_while_recording_and_applies_a_scene_edit() {
    let dir = tempfile::tempdir().unwrap();
    let protocol = write_long_protocol(dir.path(), 60);
    let (mut sim, port) = spawn_sim(&protocol, &["--hold-open", "5"]);
    let file = dir.path().join("live.mcap");
    let script = format!(
        "{BIN} live --port {port} --record {} --synthetic-library --realizations 2; \
         echo EXITED $?; stty -a; echo STTY-DONE; sleep 60",
        file.display()
    );
    let tmux = Tmux::start("live", "live", (250, 50), Duration::from_secs(30), &script);
    tmux.wait_for("● following");
    tmux.wait_for("recording 1");
    tmux.keys(&["Space"]);
    let s = tmux.wait_for("frozen (recording continues)");
    let at_freeze = count_after(&s, "recording ").expect("recorded count on screen");
    std::thread::sleep(Duration::from_millis(1500));
    let s = tmux.screen();
    assert!(s.contains("frozen (recording continues)"), "{s}");
    let later = count_after(&s, "recording ").expect("recorded count on screen");
    // 1.5 s at 10 kHz is 15 000 samples; the counter is refreshed every 250 ms.
    assert!(
        later >= at_freeze + 8000,
        "frozen view, recording {at_freeze} → {later} samples:\n{s}"
    );
    // Scene editor: pressure down one step, apply; the predictor swaps in the background.
    tmux.keys(&["e"]);
    tmux.wait_for("Enter apply");
    tmux.keys(&["-"]);
    tmux.keys(&["Enter"]);
    tmux.wait_for("predictor: scene applied from t ");
    tmux.keys(&["q"]);
    let s = tmux.wait_for("STTY-DONE");
    assert_exited_and_restored(&s);
    let _ = sim.kill();
    let _ = sim.wait();
    let rec = read_session(&file).expect("the recording opens");
    assert!(rec.warnings.is_empty(), "{:?}", rec.warnings);
    let sweeps = rec.all_series().map(|(_, s)| s.sweeps.len()).sum::<usize>();
    // Every sample equal to the one sent, and at least what the frozen view counted.
    let recorded = check_recording_against_protocol(&rec, &protocol, sweeps);
    assert!(
        recorded >= later,
        "file holds {recorded} samples, the view counted {later}"
    );
}

/// One 3 s sweep: 0.5 s at rest, a 2 s step to 5 µm, 0.5 s back at rest.
fn write_one_long_sweep(dir: &Path) -> PathBuf {
    let path = dir.join("one-long-sweep.toml");
    std::fs::write(
        &path,
        r#"name = "one long step"
sample_rate_hz = 10000
[[segment]]
kind = "hold"
depth_um = 0.0
duration_ms = 500.0
[[segment]]
kind = "step"
to_um = 5.0
duration_ms = 2000.0
[[segment]]
kind = "step"
to_um = 0.0
duration_ms = 500.0
"#,
    )
    .unwrap();
    path
}

/// The samples of the recording's only sweep (command trace) and the first gap's range.
fn one_sweep(rec: &Recording) -> (Vec<f64>, Vec<std::ops::Range<usize>>) {
    let sweeps: Vec<_> = rec
        .all_series()
        .flat_map(|(_, s)| s.sweeps.iter())
        .collect();
    assert_eq!(sweeps.len(), 1, "one sweep in the recording");
    let cmd = sweeps[0].trace(TraceKind::Command).unwrap();
    (cmd.samples.clone(), sweeps[0].gap_ranges(cmd))
}

/// `live --headless --json --no-predict` on `port`, recording to `mcap`, for up to 20 s,
/// with `extra` arguments.
fn record_headless(port: &str, mcap: &Path, extra: &[&str]) -> (Output, Value) {
    let mut args = vec!["--port", port, "--headless", "--duration", "20", "--json"];
    args.extend_from_slice(&["--no-predict", "--record", mcap.to_str().unwrap()]);
    args.extend_from_slice(extra);
    live(&args)
}

/// `device-sim` playing `protocol` behind the link `dir/board`, dropping off at `drop_at`
/// s, with `extra` arguments; its report goes to `dir/sim.json`.
fn spawn_dropping_sim(
    protocol: &Path,
    dir: &Path,
    drop_at: &str,
    extra: &[&str],
) -> (Child, String, PathBuf) {
    let report = dir.join("sim.json");
    let link = dir.join("board");
    let mut args = vec!["--link", link.to_str().unwrap(), "--drop-at", drop_at];
    args.extend_from_slice(&["--report", report.to_str().unwrap()]);
    args.extend_from_slice(extra);
    let (sim, port) = spawn_sim(protocol, &args);
    assert_eq!(port, link.display().to_string());
    (sim, port, report)
}

/// The board drops off the line mid-sweep (its port closes, as an unplug) and comes back
/// 0.5 s later on a new terminal behind the same link, its clock running on: `live` keeps
/// the session open, says it is waiting, reopens the link, and records into the same file.
/// The span away is one marked gap: received + lost = the board's count exactly, and every
/// received sample sits at its device time with the value sent.
#[test]
fn a_board_that_drops_off_and_comes_back_is_one_session() {
    let dir = tempfile::tempdir().unwrap();
    let protocol = write_one_long_sweep(dir.path());
    let mcap = dir.path().join("replugged.mcap");
    let (mut sim, port, report) = spawn_dropping_sim(
        &protocol,
        dir.path(),
        "1.0",
        &["--back-after", "0.5", "--linger", "0.1"],
    );
    let (out, stats) = record_headless(&port, &mcap, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("waiting for the board"), "{err}");
    assert!(err.contains("the board is back"), "{err}");
    assert!(err.contains("protocol finished"), "{err}");
    assert!(wait_with_timeout(&mut sim, Duration::from_secs(10)).success());
    let sent = read_json(&report);
    assert_eq!(sent["ended"], "done", "{sent}");
    let away = u(&sent["outage"], "lost_samples");
    assert!(away >= 4000, "{sent}");
    assert_eq!(stats["end"]["reason"], "finished", "{stats}");
    assert_eq!(stats["status"], "streaming");
    assert_eq!(u(&stats, "outages"), 1);
    assert_eq!(u(&stats, "reconnects"), 1);
    assert_eq!(u(&stats, "clock_realignments"), 0);
    let (received, lost) = (u(&stats, "samples"), u(&stats, "lost_samples"));
    let board = u(&sent, "samples_sent");
    assert_eq!(
        received + lost,
        board,
        "every sample of the board accounted for"
    );
    // What was away, and at most a few packets still in the terminal when it closed.
    assert!(
        lost >= away && lost <= away + 300,
        "lost {lost}, away {away}"
    );
    assert_eq!(u(&stats, "recorded_samples"), received);
    assert_eq!(u(&stats, "recorded_gap_samples"), lost);

    let rec = read_session(&mcap).unwrap();
    assert!(rec.warnings.is_empty(), "{:?}", rec.warnings);
    let (samples, gaps) = one_sweep(&rec);
    assert_eq!(
        samples.len() as u64,
        board,
        "the sweep keeps its full length"
    );
    assert_eq!(gaps.len(), 1, "{gaps:?}");
    assert_eq!(gaps[0].len() as u64, lost);
    assert_eq!(
        check_recording_against_protocol(&rec, &protocol, 1),
        received
    );
}

/// The board comes back rebooted: its clock restarts at 0 and its sequence at 0. The
/// reader recognises it, places the new samples after the span it was away (measured on
/// the host's clock, within 20 ms), and the sweep carries on in the same file: samples
/// before the break match the protocol at their index, those after it at their index less
/// the estimate's error.
#[test]
fn a_rebooted_board_is_realigned_onto_the_session() {
    let dir = tempfile::tempdir().unwrap();
    let protocol = write_one_long_sweep(dir.path());
    let mcap = dir.path().join("rebooted.mcap");
    let (mut sim, port, report) = spawn_dropping_sim(
        &protocol,
        dir.path(),
        "1.0",
        &[
            "--back-after",
            "0.5",
            "--reboot",
            "--clock-start",
            "5",
            "--linger",
            "0.1",
        ],
    );
    let (out, stats) = record_headless(&port, &mcap, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(wait_with_timeout(&mut sim, Duration::from_secs(10)).success());
    let sent = read_json(&report);
    assert_eq!(sent["outage"]["rebooted"], true, "{sent}");
    assert_eq!(u(&stats, "clock_realignments"), 1, "{stats}");
    assert!(u(&stats, "device_resets") >= 1, "{stats}");
    let received = u(&stats, "samples");
    let total = u(&sent, "samples_sent"); // the simulator's own account, across the reboot
    // The board's end packet counts only what it sent since it rebooted.
    assert!(u(&stats, "samples_sent") < total, "{stats}");
    let truly_lost = total - received;
    let estimated = u(&stats, "estimated_lost_samples");
    let error = estimated as i64 - truly_lost as i64;
    assert!(
        error.abs() <= 200,
        "estimated {estimated}, lost {truly_lost}"
    );
    assert_eq!(u(&stats, "lost_samples"), estimated);

    let rec = read_session(&mcap).unwrap();
    assert!(rec.warnings.is_empty(), "{:?}", rec.warnings);
    let (samples, gaps) = one_sweep(&rec);
    assert_eq!(gaps.len(), 1, "{gaps:?}");
    assert_eq!(gaps[0].len() as u64, estimated);
    let rig = RigSettings::default();
    let want = &Protocol::from_file(&protocol).unwrap().sweeps()[0];
    let expected = |i: i64| {
        usize::try_from(i)
            .ok()
            .and_then(|i| want.command.get(i))
            .map_or(0.0, |um| um * rig.volts_per_um)
    };
    let mut checked = 0u64;
    for (i, &v) in samples.iter().enumerate() {
        if gaps[0].contains(&i) {
            continue;
        }
        let at = if i >= gaps[0].end {
            i as i64 - error
        } else {
            i as i64
        };
        assert!(
            (v - expected(at)).abs() <= LSB_V / 2.0 + 1e-12,
            "sample {i}: {v} V, sent {} V",
            expected(at)
        );
        checked += 1;
    }
    assert_eq!(checked, received);
}

/// A board that never comes back: the session waits `--reconnect-timeout`, then ends with
/// exit 1 and a message that says so; the recording is closed with every sample received.
#[test]
fn a_board_that_stays_away_ends_the_session_after_the_timeout() {
    let dir = tempfile::tempdir().unwrap();
    let protocol = write_one_long_sweep(dir.path());
    let mcap = dir.path().join("gone.mcap");
    let (mut sim, port, report) = spawn_dropping_sim(&protocol, dir.path(), "0.6", &[]);
    let started = Instant::now();
    let (out, stats) = record_headless(&port, &mcap, &["--reconnect-timeout", "1"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("did not come back within 1 s"), "{err}");
    assert!(
        started.elapsed() < Duration::from_secs(10),
        "ended at the timeout"
    );
    assert_eq!(stats["end"]["reason"], "port-lost");
    assert_eq!(stats["status"], "waiting for the board");
    assert_eq!(stats["recording_closed"], true);
    assert!(wait_with_timeout(&mut sim, Duration::from_secs(10)).success());
    assert_eq!(read_json(&report)["ended"], "dropped");
    let rec = read_session(&mcap).unwrap();
    assert!(rec.warnings.is_empty(), "{:?}", rec.warnings);
    assert_eq!(
        check_recording_against_protocol(&rec, &protocol, 1),
        u(&stats, "samples")
    );
}

/// `--record` onto an existing file is refused before anything is opened (exit 2), and the
/// file is left as it was; `--force` replaces it.
#[test]
fn recording_onto_an_existing_file_is_refused_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("earlier.mcap");
    std::fs::write(&mcap, b"an earlier session").unwrap();
    let out = Command::new(BIN)
        .args([
            "live",
            "--port",
            "/dev/null",
            "--headless",
            "--no-predict",
            "--record",
        ])
        .arg(&mcap)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("exists") && err.contains("--force"), "{err}");
    assert!(err.contains("earlier.mcap"), "{err}");
    assert_eq!(std::fs::read(&mcap).unwrap(), b"an earlier session");
}

/// A recording that cannot be created (a read-only directory; for root, who may write
/// anywhere, a path under /proc) is refused at start with a message naming it (exit 2).
#[test]
fn an_unwritable_recording_is_refused_at_start() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let ro = dir.path().join("read-only");
    std::fs::create_dir(&ro).unwrap();
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
    let writable = std::fs::write(ro.join("probe"), b"").is_ok();
    let target = if writable {
        PathBuf::from("/proc/wormtouch-live-test.mcap")
    } else {
        ro.join("session.mcap")
    };
    let protocol = write_protocol(dir.path());
    let (mut sim, port) = spawn_sim(&protocol, &["--hold-open", "5"]);
    let out = Command::new(BIN)
        .args([
            "live",
            "--port",
            &port,
            "--headless",
            "--no-predict",
            "--record",
        ])
        .arg(&target)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains(&*target.to_string_lossy()), "{err}");
    assert!(err.contains("cannot create"), "{err}");
    let _ = sim.kill();
    let _ = sim.wait();
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o755)).unwrap();
}

/// A disk that fills mid-session (a 64 KiB tmpfs, where this machine allows mounting one):
/// the recording stops with the system's error, the session goes on to its end, the exit
/// status is 1, and the file on the full disk opens with every sample it holds equal to
/// the sample sent, up to at least the last flush before the disk filled.
#[test]
fn a_full_disk_keeps_what_was_flushed() {
    let dir = tempfile::tempdir().unwrap();
    let mnt = dir.path().join("small-disk");
    std::fs::create_dir(&mnt).unwrap();
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=64k", "tmpfs"])
        .arg(&mnt)
        .output()
        .is_ok_and(|o| o.status.success());
    if !mounted {
        eprintln!(
            "a_full_disk_keeps_what_was_flushed: cannot mount a tmpfs here (not root?); \
             the recorder's error path is tested in sources::live"
        );
        assert!(
            std::env::var_os("CI").is_none(),
            "CI runs as root and mounts"
        );
        return;
    }
    struct Unmount(PathBuf);
    impl Drop for Unmount {
        fn drop(&mut self) {
            let _ = Command::new("umount").arg(&self.0).status();
        }
    }
    let _guard = Unmount(mnt.clone());
    let protocol = write_long_protocol(dir.path(), 3);
    let report = dir.path().join("sim.json");
    let mcap = mnt.join("full.mcap");
    let (mut sim, port) = spawn_sim(
        &protocol,
        &[
            "--noise",
            "0.01",
            "--linger",
            "0.1",
            "--report",
            report.to_str().unwrap(),
        ],
    );
    let (out, stats) = record_headless(&port, &mcap, &["--flush-ms", "100"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(wait_with_timeout(&mut sim, Duration::from_secs(10)).success());
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(
        stats["end"]["reason"], "finished",
        "the session went on: {stats}"
    );
    let why = stats["recording_error"].as_str().unwrap_or_default();
    assert!(why.contains("full.mcap") && why.contains("space"), "{why}");
    assert!(err.contains("recording failed"), "{err}");
    let recorded = u(&stats, "recorded_samples");
    assert!(recorded < u(&stats, "samples"), "the disk filled: {stats}");
    let rec = read_session(&mcap).unwrap();
    // The photodiode carries noise: the command is checked, sample by sample.
    let rig = RigSettings::default();
    let proto = Protocol::from_file(&protocol).unwrap().sweeps();
    let mut kept = 0u64;
    for (k, sweep) in rec
        .all_series()
        .flat_map(|(_, s)| s.sweeps.iter())
        .enumerate()
    {
        let cmd = sweep.trace(TraceKind::Command).unwrap();
        let filled = sweep.gap_ranges(cmd);
        for (i, &v) in cmd.samples.iter().enumerate() {
            if filled.iter().any(|r| r.contains(&i)) {
                continue;
            }
            let c = proto[k]
                .command
                .get(i)
                .map_or(0.0, |um| um * rig.volts_per_um);
            assert!((v - c).abs() <= LSB_V / 2.0 + 1e-12, "sweep {k} sample {i}");
            kept += 1;
        }
    }
    eprintln!("full disk: {kept} of {recorded} recorded samples kept on the 64 KiB disk");
    // 100 ms flushes: at most the last one's samples and the chunk in the making are lost.
    assert!(kept > 0 && kept + 3000 >= recorded, "{kept} of {recorded}");
}
