//! End to end: the real binary in a pseudo-terminal (tmux), on a recording written with
//! the MCAP session writer; keys pressed, the screen read back, and the terminal restored
//! after quitting (alternate screen left, canonical mode and echo back on).

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

#[path = "support/tmux.rs"]
mod tmux;
use tmux::{Tmux, assert_exited_and_restored};
use wormtouch::sources::mcap_session::{SessionCompression, write_recording};
use wormtouch::sources::{
    AmplifierState, Group, Recording, Series, SourceFormat, Sweep, Trace, TraceKind,
};

const RATE: f64 = 10_000.0;

fn sweep(start_s: f64, depth: f64, holding_pa: f64) -> Sweep {
    let n = 3000;
    let d: Vec<f64> = (0..n)
        .map(|i| if (500..2500).contains(&i) { depth } else { 0.0 })
        .collect();
    let trace = |label: &str, unit: &str, kind, samples| Trace {
        label: label.into(),
        unit: unit.into(),
        kind,
        sample_interval_s: 1.0 / RATE,
        t0_s: 0.0,
        samples,
    };
    Sweep {
        label: format!("sweep at {depth} um"),
        start_s,
        traces: vec![
            trace(
                "stim",
                "V",
                TraceKind::Command,
                d.iter().map(|x| x * 0.418).collect(),
            ),
            trace(
                "Imon",
                "A",
                TraceKind::Current,
                d.iter().map(|x| (holding_pa - 2.0 * x) * 1e-12).collect(),
            ),
        ],
        rebuilt: vec![],
        gaps: Vec::new(),
    }
}

fn recording() -> Recording {
    let series = |label: &str, t0: f64, depths: &[f64], hold: f64, rs: f64| Series {
        label: label.into(),
        sweeps: depths
            .iter()
            .enumerate()
            .map(|(k, d)| sweep(t0 + k as f64, *d, hold))
            .collect(),
        amplifier: AmplifierState {
            series_resistance_mohm: Some(rs),
            c_slow_pf: Some(1.2),
            holding_mv: Some(-60.0),
        },
        metadata: BTreeMap::new(),
    };
    Recording {
        path: "e2e.mcap".into(),
        format: SourceFormat::Synthetic,
        groups: vec![
            Group {
                label: "cell 1".into(),
                series: vec![series("steps", 0.0, &[3.0, 6.0, 9.0], -4.0, 150.0)],
            },
            Group {
                label: "cell 2".into(),
                series: vec![series("leaky", 10.0, &[6.0], -30.0, 150.0)],
            },
        ],
        metadata: BTreeMap::new(),
        warnings: Vec::new(),
    }
}

#[test]
fn replay_in_a_pseudo_terminal() {
    let dir = tempfile::tempdir().expect("temp dir");
    let file = dir.path().join("e2e.mcap");
    write_recording(&file, &recording(), &[], SessionCompression::None).expect("write session");
    let bin = env!("CARGO_BIN_EXE_wormtouch");
    let script = format!(
        "{bin} replay {} --cache {}; echo EXITED $?; stty -a; echo STTY-DONE; sleep 60",
        file.display(),
        Path::new(dir.path()).join("cache").display()
    );
    let tmux = Tmux::start("e2e", "e2e", (150, 45), Duration::from_secs(20), &script);
    // Wait for the last line of the first frame (the QC status), so the whole frame is on
    // screen before it is checked.
    let s = tmux.wait_for("QC: hold -4.00 pA Rs 150 MΩ PASS");
    assert!(s.contains("cell 1 series 1 (1/2) steps"), "{s}");
    assert!(s.contains("sweep 1/3"), "{s}");
    assert!(
        s.contains("Indentation (µm)") && s.contains("Current (pA)"),
        "{s}"
    );
    assert!(s.contains("QC: hold -4.00 pA Rs 150 MΩ PASS"), "{s}");
    tmux.keys(&["n"]);
    tmux.wait_for("sweep 2/3");
    tmux.keys(&["Right", "Right"]);
    tmux.wait_for("t 0.0600 s");
    tmux.keys(&["+"]);
    tmux.wait_for("view 0.030–0.180 s");
    tmux.keys(&["?"]);
    tmux.wait_for("Help (Esc to close)");
    tmux.keys(&["Escape"]);
    // A lone Esc is told from an escape sequence by the pause after it.
    tmux.wait_without("Help (Esc to close)");
    tmux.keys(&["PageDown"]);
    tmux.wait_for("cell 2 series 1 (2/2) leaky");
    tmux.wait_for("FAIL: holding current -30.00 pA is more negative than −10 pA");
    tmux.keys(&["q"]);
    // Wait for the end of `stty -a`'s output, not just the exit line, so the check below
    // never races the shell.
    let s = tmux.wait_for("STTY-DONE");
    // The alternate screen is gone and the terminal is back in canonical mode with echo.
    assert!(!s.contains("Current (pA)"), "{s}");
    assert_exited_and_restored(&s);
}

#[test]
fn no_terminal_points_to_headless_commands() {
    let dir = tempfile::tempdir().expect("temp dir");
    let file = dir.path().join("e2e.mcap");
    write_recording(&file, &recording(), &[], SessionCompression::None).expect("write session");
    let out = Command::new(env!("CARGO_BIN_EXE_wormtouch"))
        .args(["replay", &file.display().to_string()])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no terminal on stdout") && err.contains("wormtouch qc FILE"),
        "{err}"
    );
}

#[test]
fn bad_series_is_bad_input() {
    let dir = tempfile::tempdir().expect("temp dir");
    let file = dir.path().join("e2e.mcap");
    write_recording(&file, &recording(), &[], SessionCompression::None).expect("write session");
    let out = Command::new(env!("CARGO_BIN_EXE_wormtouch"))
        .args(["replay", &file.display().to_string(), "--series", "7"])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("cell 1 series 7: cell 1 has") && err.contains("(from 1)"),
        "{err}"
    );
}

#[test]
fn bare_wormtouch_replays_the_demo() {
    let demo = concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/demo.mcap");
    assert!(Path::new(demo).exists(), "missing {demo}");
    let dir = tempfile::tempdir().expect("temp dir");
    let bin = env!("CARGO_BIN_EXE_wormtouch");
    let script = format!(
        "cd {}; WORMTOUCH_CACHE={} {bin}; echo EXITED $?; sleep 60",
        env!("CARGO_MANIFEST_DIR"),
        dir.path().display()
    );
    let tmux = Tmux::start("demo", "e2e", (200, 50), Duration::from_secs(20), &script);
    tmux.wait_for("replay │ demo.mcap │ cell 1 series 1 (1/");
    // The demo's own scene (its scene.toml attachment: fast preset, 8 realizations), said
    // in the status bar, not the default (standard preset, 64 realizations).
    tmux.wait_for(
        "A [scene of demo.mcap]: p 40 kPa · E 4 MPa · Rb 10 µm · θ 0° · N 8 · symmetric · fast",
    );
    // The demo's photodiode is calibrated, so the indentation panel shows it (waited for,
    // not asserted at once: the first frame may still be reaching the terminal).
    tmux.wait_for("photodiode");
    // The model starts computing in the background while the view answers keys.
    tmux.keys(&["n"]);
    tmux.wait_for("sweep 2/");
    tmux.keys(&["C-c"]);
    tmux.wait_for("EXITED 0");
}

/// Issue #7's benchmark, the scene-edit half: the time from applying a scene edit in the
/// editor to the first frame (200×50) that draws its prediction, on the demo's deepest
/// step sweep (series 1, last sweep) with the scene the bare `wormtouch` uses (the demo's
/// own: fast preset, 8 realizations), through the real model (finite-element mechanics
/// in an empty disk cache, then the channel ensemble). Prints wall and process CPU time
/// (getrusage) and the load average; asserts only that every step ends in a prediction.
///
/// `cargo test --release --test tui -- --ignored scene_edit_timings --nocapture`
#[test]
#[ignore = "timing (FE solves, tens of seconds on a loaded machine): prints the numbers of docs/VALIDATION.md"]
fn scene_edit_timings() {
    use ratatui::Terminal;
    use ratatui::backend::TestBackend;
    use wormtouch::predict::speed::cpu_time_s;
    use wormtouch::scene::{MeshPreset, Scene};
    use wormtouch::stimulus::RecordingRig;
    use wormtouch::tui::provider::{CachedMechanics, SanzeniModel};
    use wormtouch::tui::replay::recording_scene;
    use wormtouch::tui::terminal::pump;
    use wormtouch::tui::worker::Worker;
    use wormtouch::tui::{Action, App, ModelState, RecordingSource, render};

    let loadavg = || std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let demo = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/demo.mcap");
    let rec = wormtouch::sources::open_recording(&demo).expect("demo");
    let scene = recording_scene(&demo, &rec)
        .expect("readable")
        .expect("the demo's scene")
        .scene;
    let cache = tempfile::tempdir().expect("temp dir");
    let provider = SanzeniModel::new(CachedMechanics {
        cache_dir: cache.path().to_path_buf(),
    });
    let worker = Worker::spawn(Box::new(provider)).expect("worker");
    let rig = RecordingRig::resolve(&rec, None, &scene.rig).expect("the demo's rig");
    let src = RecordingSource::new(rec, rig).with_cell_seeds(true);
    let mut app = App::new(Box::new(src), scene, None);
    let last = app.source.sweep_count(0) - 1;
    app.select(0, last);
    let mut term = Terminal::new(TestBackend::new(200, 50)).expect("terminal");
    println!("load average at start: {}", loadavg().trim());
    println!(
        "sweep: series 1 sweep {} ({}), {:.3} s",
        last + 1,
        app.sweep.label,
        app.duration_s()
    );
    // From `start` (just before the edit is applied) to the drawn frame.
    let mut until_drawn = |app: &mut App, what: &str| {
        let (t0, c0) = (Instant::now(), cpu_time_s());
        loop {
            pump(app, Some(&worker), None);
            match &app.model_a.state {
                ModelState::Ready(_) => break,
                ModelState::Failed(e) => panic!("{what}: model failed: {e}"),
                _ => std::thread::sleep(Duration::from_millis(1)),
            }
        }
        term.draw(|f| render::draw(app, f)).expect("draw");
        let cached = matches!(&app.model_a.state, ModelState::Ready(r) if r.cached);
        println!(
            "{what}: wall {:.1} ms, process CPU {:.1} ms, {} (load {})",
            t0.elapsed().as_secs_f64() * 1e3,
            (cpu_time_s() - c0) * 1e3,
            if cached { "cached" } else { "computed" },
            loadavg()
                .split_whitespace()
                .take(3)
                .collect::<Vec<_>>()
                .join(" ")
        );
    };
    let edit = |app: &mut App, change: &dyn Fn(&mut Scene)| {
        app.apply(Action::EditScene);
        if let Some(e) = app.editor.as_mut() {
            change(&mut e.draft_a);
        }
        app.apply(Action::EditorApply);
    };
    until_drawn(
        &mut app,
        "open (40 kPa, fast, 8 realizations; FE solve, empty cache)",
    );
    edit(&mut app, &|s| s.mechanics.pressure_kpa = 20.0);
    until_drawn(
        &mut app,
        "edit p 40 → 20 kPa: uncached, FE mechanics (fast preset)",
    );
    edit(&mut app, &|s| s.mechanics.pressure_kpa = 40.0);
    until_drawn(&mut app, "edit p 20 → 40 kPa: cached");
    // (Not the seed: a recording's cell seed overrides it.)
    edit(&mut app, &|s| s.channels.realizations = 16);
    until_drawn(
        &mut app,
        "edit realizations 8 → 16: uncached, channels only (FE library in memory)",
    );
    edit(&mut app, &|s| {
        s.mechanics.preset = MeshPreset::Standard;
        s.channels.realizations = 64;
    });
    until_drawn(
        &mut app,
        "edit preset fast → standard, 64 realizations (the default scene's): uncached, FE mechanics",
    );
    println!("load average at end: {}", loadavg().trim());
}

/// Issue #7's benchmark, the frame half, with CPU time: one frame of the replay view at
/// 200×50 cells with 10^6-sample traces (command, current) and a 10^6-sample prediction
/// with its ±SD band, whole sweep and zoomed 8×, wall and process CPU time per frame
/// (getrusage) over 200 frames, and the load average. `cargo bench --bench tui` gives
/// the same frames without a prediction, with criterion's statistics.
///
/// `cargo test --release --test tui -- --ignored frame_timings --nocapture`
#[test]
#[ignore = "timing: prints the frame times of docs/VALIDATION.md"]
fn frame_timings() {
    use std::sync::Arc;

    use ratatui::Terminal;
    use ratatui::backend::TestBackend;
    use wormtouch::predict::speed::cpu_time_s;
    use wormtouch::rig::RigSettings;
    use wormtouch::scene::Scene;
    use wormtouch::stimulus::RecordingRig;
    use wormtouch::tui::worker::WorkerMsg;
    use wormtouch::tui::{Action, App, ModelResult, RecordingSource, render};

    let n = 1_000_000;
    let mut x = 0x2545_f491_4f6c_dd1du64;
    let mut noise = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let depth: Vec<f64> = (0..n)
        .map(|i| if (i / 5000) % 2 == 1 { 5.0 } else { 0.0 })
        .collect();
    let trace = |label: &str, unit: &str, kind, samples| Trace {
        label: label.into(),
        unit: unit.into(),
        kind,
        sample_interval_s: 1e-4,
        t0_s: 0.0,
        samples,
    };
    let rec = Recording {
        path: "frames.mcap".into(),
        format: SourceFormat::Synthetic,
        groups: vec![Group {
            label: "cell".into(),
            series: vec![Series {
                label: "long".into(),
                sweeps: vec![Sweep {
                    label: "10^6 samples".into(),
                    start_s: 0.0,
                    traces: vec![
                        trace(
                            "stim",
                            "V",
                            TraceKind::Command,
                            depth.iter().map(|d| d * 0.418).collect(),
                        ),
                        trace(
                            "Imon",
                            "A",
                            TraceKind::Current,
                            depth
                                .iter()
                                .map(|d| (-4.0 - 2.0 * d + noise()) * 1e-12)
                                .collect(),
                        ),
                    ],
                    rebuilt: vec![],
                    gaps: Vec::new(),
                }],
                amplifier: AmplifierState::default(),
                metadata: BTreeMap::new(),
            }],
        }],
        metadata: BTreeMap::new(),
        warnings: Vec::new(),
    };
    let src = RecordingSource::new(rec, RecordingRig::plain(RigSettings::default()));
    let mut app = App::new(Box::new(src), Scene::default(), None);
    let req = app.outbox.pop().expect("the sweep's request");
    let mean_pa: Vec<f64> = depth.iter().map(|d| -2.0 - 1.8 * d).collect();
    let sd_pa = mean_pa.iter().map(|m| 0.1 * m.abs()).collect();
    app.on_worker(WorkerMsg::Done {
        slot: req.slot,
        generation: req.generation,
        result: Arc::new(ModelResult {
            mean_pa,
            sd_pa,
            sample_rate_hz: 1e4,
            resting_pa: Some(-2.0),
            provenance: "frame timing".into(),
            ..Default::default()
        }),
        cached: false,
        elapsed: Duration::ZERO,
    });
    app.cursor_s = 0.4 * app.duration_s();
    let mut term = Terminal::new(TestBackend::new(200, 50)).expect("terminal");
    let load = || std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("load average: {}", load().trim());
    for view in ["whole sweep (100 s)", "zoomed 8x"] {
        if view == "zoomed 8x" {
            for _ in 0..3 {
                app.apply(Action::ZoomIn);
            }
        }
        term.draw(|f| render::draw(&app, f)).expect("draw");
        let frames = 200;
        let (t0, c0) = (Instant::now(), cpu_time_s());
        for _ in 0..frames {
            term.draw(|f| render::draw(&app, f)).expect("draw");
        }
        let text = term.backend().to_string();
        assert!(
            text.contains("predicted A") && text.contains("±1 SD"),
            "{text}"
        );
        println!(
            "frame 200x50, 10^6 samples + prediction ±SD, {view}: wall {:.3} ms, process CPU {:.3} ms per frame",
            t0.elapsed().as_secs_f64() * 1e3 / frames as f64,
            (cpu_time_s() - c0) * 1e3 / frames as f64
        );
    }
    println!("load average: {}", load().trim());
}

/// Preview in a terminal: the shipped step family with scene A from a file, `c` compares
/// it with the `--compare` scene (the soft worm: its values in the status bar, its
/// prediction drawn), a segment edit (`s`, ↑) changes the protocol and the view counts
/// it, and `q` quits with the terminal restored. Both scenes on the fast mesh, so the
/// background solves (0–2 µm) take a second or two.
#[test]
fn preview_compares_two_scenes_and_edits_a_segment() {
    let dir = tempfile::tempdir().expect("temp dir");
    let stiff = dir.path().join("stiff_fast.toml");
    let soft = dir.path().join("soft_fast.toml");
    std::fs::write(&stiff, "[mechanics]\npreset = \"fast\"\n").expect("write");
    std::fs::write(
        &soft,
        "[mechanics]\npreset = \"fast\"\npressure_kpa = 1.6\n",
    )
    .expect("write");
    let protocol = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/protocols/steps_1_to_10um.toml"
    );
    let bin = env!("CARGO_BIN_EXE_wormtouch");
    let script = format!(
        "{bin} preview {protocol} --scene {} --compare {} --cache {}; echo EXITED $?; \
         stty -a; echo STTY-DONE; sleep 60",
        stiff.display(),
        soft.display(),
        dir.path().join("cache").display()
    );
    let tmux = Tmux::start(
        "preview",
        "e2e",
        (200, 50),
        Duration::from_secs(20),
        &script,
    );
    tmux.wait_for("preview │ steps 1-10 um");
    tmux.wait_for("A [scene stiff_fast.toml]: p 40 kPa · E 4 MPa · Rb 10 µm");
    tmux.wait_for("segment 1/3 hold");
    tmux.wait_for("predicted A");
    tmux.keys(&["c"]);
    tmux.wait_for("B: p 1.6 kPa · E 4 MPa · Rb 10 µm");
    tmux.wait_for("predicted B");
    tmux.keys(&["s"]);
    tmux.wait_for("segment 2/3 step");
    tmux.keys(&["Up"]);
    tmux.wait_for("1 edits");
    // The protocol edit is unsaved: `q` asks, `n` quits without saving.
    tmux.keys(&["q"]);
    tmux.wait_for("Save before quitting?");
    tmux.keys(&["n"]);
    let s = tmux.wait_for("STTY-DONE");
    assert_exited_and_restored(&s);
}

/// Issue 21, "edits you can keep", in a terminal: the scene editor reaches 1.6 and
/// 40 kPa by typing and the soft worm by its preset key; `w` saves scene A to the
/// default path the prompt offers (in the current directory) and says where; a protocol
/// edit makes `q` ask (Esc stays), and `y` saves the protocol, then quits. The saved
/// scene reloads through `wormtouch scene FILE --json` with the pressure typed, the saved
/// protocol through `Protocol::from_file` with the edited step.
#[test]
fn editor_types_values_saves_and_quit_asks() {
    let dir = tempfile::tempdir().expect("temp dir");
    let stiff = dir.path().join("stiff_fast.toml");
    std::fs::write(
        &stiff,
        "[mechanics]\npreset = \"fast\"\n[channels]\nrealizations = 4\n",
    )
    .expect("write");
    let protocol = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/protocols/steps_1_to_10um.toml"
    );
    let bin = env!("CARGO_BIN_EXE_wormtouch");
    let script = format!(
        "cd {}; {bin} preview {protocol} --scene {} --cache {}; echo EXITED $?; \
         stty -a; echo STTY-DONE; sleep 60",
        dir.path().display(),
        stiff.display(),
        dir.path().join("cache").display()
    );
    let tmux = Tmux::start("edit", "e2e", (200, 50), Duration::from_secs(20), &script);
    tmux.wait_for("A [scene stiff_fast.toml]: p 40 kPa · E 4 MPa");
    // Type 1.6 into the pressure field: Enter sets it, Enter again applies.
    tmux.keys(&["e"]);
    tmux.wait_for("Enter apply");
    tmux.keys(&["1.6"]);
    tmux.wait_for("1.6▏");
    tmux.keys(&["Enter"]);
    tmux.wait_without("1.6▏");
    tmux.keys(&["Enter"]);
    tmux.wait_for("A [edited]: p 1.6 kPa · E 4 MPa");
    // And back to 40.
    tmux.keys(&["e"]);
    tmux.wait_for("Enter apply");
    tmux.keys(&["40"]);
    tmux.wait_for("40▏");
    tmux.keys(&["Enter"]);
    tmux.wait_without("40▏");
    tmux.keys(&["Enter"]);
    tmux.wait_for("A [edited]: p 40 kPa · E 4 MPa");
    // The soft-worm preset, one key.
    tmux.keys(&["e"]);
    tmux.wait_for("f soft worm 1.6 kPa");
    tmux.keys(&["f"]);
    tmux.keys(&["Enter"]);
    tmux.wait_for("A [edited]: p 1.6 kPa · E 4 MPa");
    // Save scene A where the prompt suggests; the status bar says where it went.
    tmux.keys(&["w"]);
    tmux.wait_for("Save scene A");
    tmux.wait_for("to: scene.toml");
    tmux.keys(&["Enter"]);
    let saved = dir.path().join("scene.toml");
    tmux.wait_for(&format!("scene A saved to {}", saved.display()));
    tmux.wait_for("A [scene scene.toml]: p 1.6 kPa");
    // A protocol edit: the on-step from 1 to 1.5 µm.
    tmux.keys(&["s"]);
    tmux.wait_for("segment 2/3 step");
    tmux.keys(&["Up"]);
    tmux.wait_for("1 edits (unsaved, W saves)");
    // `q` asks; Esc stays.
    tmux.keys(&["q"]);
    tmux.wait_for("the protocol not saved.");
    tmux.wait_for("y save, then quit · n quit without saving · Esc stay");
    tmux.keys(&["Escape"]);
    tmux.wait_without("Save before quitting?");
    tmux.wait_for("preview │ steps 1-10 um");
    // `q`, `y`: the save prompt for the protocol, Enter saves it, then the app quits.
    tmux.keys(&["q"]);
    tmux.wait_for("Save before quitting?");
    tmux.keys(&["y"]);
    tmux.wait_for("to: steps_1_to_10um-edited.toml");
    tmux.keys(&["Enter"]);
    let s = tmux.wait_for("STTY-DONE");
    assert_exited_and_restored(&s);

    let out = Command::new(bin)
        .args(["scene", &saved.display().to_string(), "--json"])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(0), "{out:?}");
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON document");
    assert_eq!(
        doc["scene"]["mechanics"]["pressure_kpa"].as_f64(),
        Some(1.6)
    );
    assert_eq!(
        doc["scene"]["mechanics"]["youngs_modulus_mpa"].as_f64(),
        Some(4.0)
    );
    assert_eq!(doc["scene"]["mechanics"]["preset"].as_str(), Some("fast"));
    assert_eq!(doc["scene"]["channels"]["realizations"].as_u64(), Some(4));
    let p =
        wormtouch::protocol::Protocol::from_file(&dir.path().join("steps_1_to_10um-edited.toml"))
            .expect("the saved protocol reloads");
    assert_eq!(
        p.segments[1],
        wormtouch::protocol::Segment::Step {
            to: 1.5,
            duration_ms: 300.0
        }
    );
    assert_eq!(p.sweep_count(), 10);
}

/// The rows of the status bar (below the last panel's bottom border), joined into one
/// line with runs of spaces collapsed: an item wrapped over rows reads back whole.
fn status_text(screen: &str) -> String {
    let lines: Vec<&str> = screen.lines().collect();
    let last_border = lines
        .iter()
        .rposition(|l| l.trim_start().starts_with('└'))
        .unwrap_or(0);
    lines[last_border + 1..]
        .join(" ")
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

/// Issue 21's small terminals: at 80×24 and at 160×45 the header keeps the play state and
/// `? help  q quit` and names the cell; every QC reason of a failing cell is on screen
/// whole (the reasons as the QC stage words them, read back from the file); the help
/// lists the replay view's keys only and scrolls to its last row; at 160 columns the
/// comparison scene B's status is whole.
#[test]
fn small_and_wide_terminals_keep_header_help_and_qc_whole() {
    let dir = tempfile::tempdir().expect("temp dir");
    let file = dir.path().join("e2e.mcap");
    let mut rec = recording();
    // Cell 2 fails twice: leaky and a high series resistance.
    rec.groups[1].series[0].amplifier.series_resistance_mohm = Some(260.0);
    write_recording(&file, &rec, &[], SessionCompression::None).expect("write session");
    let back = wormtouch::sources::open_recording(&file).expect("read back");
    let vpu = wormtouch::rig::RigSettings::default().volts_per_um;
    let qc = wormtouch::tui::bridge::recording_qc(&back, vpu);
    let reasons = qc[&(1, 0, 0)].reasons.clone();
    assert_eq!(reasons.len(), 2, "{reasons:?}");
    let bin = env!("CARGO_BIN_EXE_wormtouch");
    for (cols, rows) in [(80u16, 24u16), (160, 45)] {
        let script = format!(
            "{bin} replay {} --cache {}; echo EXITED $?; stty -a; echo STTY-DONE; sleep 60",
            file.display(),
            Path::new(dir.path()).join("cache").display()
        );
        let name = format!("small-{cols}");
        let tmux = Tmux::start(&name, "e2e", (cols, rows), Duration::from_secs(30), &script);
        let s = tmux.wait_for("QC: hold -4.00 pA");
        let header = s.lines().next().unwrap_or_default().to_string();
        assert!(
            header.contains("❚❚ 1×") && header.trim_end().ends_with("? help  q quit"),
            "{cols}×{rows}: {header}"
        );
        assert!(header.contains("cell 1 series 1"), "{header}");
        if cols >= 160 {
            assert!(
                header.contains("cell 1 series 1 (1/2) steps │ sweep 1/3 sweep at 3 um"),
                "{header}"
            );
        }
        tmux.keys(&["PageDown"]);
        // The status bar is written last in a frame: wait for it, not for the header, so
        // the screen is read whole.
        let s = tmux.wait_for("now cell 2 (was cell 1)");
        assert!(s.contains("cell 2 series 1"), "{s}");
        let status = status_text(&s);
        for r in &reasons {
            let r = r.split_whitespace().collect::<Vec<_>>().join(" ");
            assert!(
                status.contains(&r),
                "{cols}×{rows}: {r:?} not whole in\n{s}"
            );
        }
        assert!(status.contains("now cell 2 (was cell 1)"), "{s}");
        // The help: the replay view's keys, scrolled to the end.
        tmux.keys(&["?"]);
        let s = tmux.wait_for("Keys of the replay view");
        assert!(!s.contains("segment"), "{s}");
        for _ in 0..5 {
            tmux.keys(&["PageDown"]);
        }
        let s = tmux.wait_for("scroll the help by a page");
        assert!(s.contains("Scene editor (e)"), "{s}");
        tmux.keys(&["Escape"]);
        tmux.wait_without("Help (Esc to close)");
        if cols >= 160 {
            tmux.keys(&["c"]);
            let s = tmux.wait_for("B: p 1.6 kPa");
            let line = s
                .lines()
                .find(|l| l.contains("B: p 1.6 kPa"))
                .unwrap_or_default();
            assert!(
                line.contains(
                    "B: p 1.6 kPa · E 4 MPa · Rb 10 µm · θ 0° · N 64 · symmetric · standard"
                ),
                "{s}"
            );
        }
        tmux.keys(&["q"]);
        let s = tmux.wait_for("STTY-DONE");
        assert_exited_and_restored(&s);
    }
}

/// CPU ticks (user + system, all threads) the process has used, from `/proc/PID/stat`.
fn cpu_ticks(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name may hold spaces: fields are counted after its closing parenthesis.
    let rest = &stat[stat.rfind(')')? + 1..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    Some(f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?)
}

/// A view doing nothing uses no core: once the bare `wormtouch`'s background work (the
/// demo's model) is done, the process uses at most 1 % of one core over 5 s (measured as
/// CPU ticks of all its threads, so a loaded machine does not change the answer).
#[test]
fn an_idle_view_uses_at_most_one_percent_of_a_core() {
    let dir = tempfile::tempdir().expect("temp dir");
    let bin = env!("CARGO_BIN_EXE_wormtouch");
    let script = format!(
        "cd {}; WORMTOUCH_CACHE={} exec {bin}",
        env!("CARGO_MANIFEST_DIR"),
        dir.path().display()
    );
    let tmux = Tmux::start("idle", "e2e", (160, 45), Duration::from_secs(30), &script);
    tmux.wait_for("replay │ demo.mcap");
    let pid: u32 = tmux
        .run(&["list-panes", "-t", "e2e", "-F", "#{pane_pid}"])
        .trim()
        .parse()
        .expect("pane pid");
    let hz = 100.0; // USER_HZ on Linux
    let window = Duration::from_secs(5);
    let started = std::time::Instant::now();
    let mut last = f64::INFINITY;
    // The model computes in the background first; then the view should go quiet.
    while started.elapsed() < Duration::from_secs(240) {
        let a = cpu_ticks(pid).expect("process alive");
        std::thread::sleep(window);
        let b = cpu_ticks(pid).expect("process alive");
        last = (b - a) as f64 / hz / window.as_secs_f64();
        if last <= 0.01 {
            break;
        }
    }
    eprintln!("idle view: {:.2} % of a core over {window:?}", last * 100.0);
    assert!(
        last <= 0.01,
        "an idle view used {:.1} % of a core",
        last * 100.0
    );
    tmux.keys(&["q"]);
}
