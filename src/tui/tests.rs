//! View snapshots, key handling and the scene-edit → recompute → redraw path, on
//! synthetic recordings and a synthetic model (so they do not depend on the model stages).
//!
//! Over 800 lines: unit tests only (`cfg(test)`), one snapshot test per view and key path;
//! the scene editor's are in `edit_tests.rs`.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use ratatui::Terminal;
use ratatui::backend::TestBackend;

use super::app::{App, ModelState};
use super::keymap::Action;
use super::model::{
    Control, ModelError, ModelInput, ModelProgress, ModelResult, PredictionProvider, ProfileTable,
    Recruitment,
};
use super::render;
use super::replay::RecordingSource;
use super::worker::{Slot, Worker, WorkerMsg};
use crate::rig::RigSettings;
use crate::scene::Scene;
use crate::sources::{
    AmplifierState, Group, Recording, Series, SourceFormat, Sweep, Trace, TraceKind,
};
use crate::stimulus::RecordingRig;

const RATE: f64 = 10_000.0;

/// A step sweep: 0 → `depth` µm from 50 to 250 ms of 300 ms, current with on/off
/// responses decaying in 10 ms on top of `holding_pa`.
fn step_sweep(depth: f64, holding_pa: f64) -> Sweep {
    let n = 3000;
    let depth_um: Vec<f64> = (0..n)
        .map(|i| if (500..2500).contains(&i) { depth } else { 0.0 })
        .collect();
    let current_a: Vec<f64> = (0..n)
        .map(|i| {
            let t_on = (i as f64 - 500.0) / RATE;
            let t_off = (i as f64 - 2500.0) / RATE;
            let on = if t_on >= 0.0 {
                -2.0 * depth * (-t_on / 0.01).exp()
            } else {
                0.0
            };
            let off = if t_off >= 0.0 {
                -1.5 * depth * (-t_off / 0.01).exp()
            } else {
                0.0
            };
            (holding_pa + on + off) * 1e-12
        })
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
        label: format!("{depth} µm"),
        start_s: 0.0,
        traces: vec![
            trace(
                "stim",
                "V",
                TraceKind::Command,
                depth_um.iter().map(|d| d * 0.418).collect(),
            ),
            trace("Imon", "A", TraceKind::Current, current_a),
        ],
        rebuilt: vec![],
        gaps: Vec::new(),
    }
}

fn series(label: &str, depths: &[f64], holding_pa: f64, rs_mohm: f64) -> Series {
    Series {
        label: label.into(),
        sweeps: depths.iter().map(|d| step_sweep(*d, holding_pa)).collect(),
        amplifier: AmplifierState {
            series_resistance_mohm: Some(rs_mohm),
            c_slow_pf: Some(1.0),
            holding_mv: Some(-60.0),
        },
        metadata: BTreeMap::new(),
    }
}

/// Two cells: one passing QC, one leaky with a high series resistance.
pub(crate) fn recording() -> Recording {
    Recording {
        path: "synthetic.mcap".into(),
        format: SourceFormat::Synthetic,
        groups: vec![
            Group {
                label: "cell 1".into(),
                series: vec![series("steps", &[3.0, 6.0, 9.0], -4.0, 150.0)],
            },
            Group {
                label: "cell 2".into(),
                series: vec![series("leaky", &[6.0], -25.0, 260.0)],
            },
        ],
        metadata: BTreeMap::new(),
        warnings: Vec::new(),
    }
}

/// A synthetic model: current = −2 × the part of the depth that a 10 ms low-pass has not
/// caught up with (rapidly adapting on and off responses), scaled by p/40 kPa; SD 10 %;
/// Gaussian profile of half-width 20 µm × (40 kPa / p)^¼; channels every 5 µm.
pub(crate) struct SyntheticModel {
    pub delay: Duration,
}

impl PredictionProvider for SyntheticModel {
    fn describe(&self) -> String {
        "synthetic test model".into()
    }

    fn predict(
        &mut self,
        input: &ModelInput,
        observer: &mut dyn FnMut(ModelProgress) -> Control,
    ) -> Result<ModelResult, ModelError> {
        let steps = 10;
        for k in 0..steps {
            let p = ModelProgress {
                stage: "synthetic".into(),
                fraction: k as f64 / steps as f64,
            };
            if observer(p) == Control::Stop {
                return Err(ModelError::Cancelled);
            }
            std::thread::sleep(self.delay / steps);
        }
        let gain = input.scene.mechanics.pressure_kpa / 40.0;
        let alpha = 1.0 / (0.01 * input.sample_rate_hz);
        let mut lp = input.depth_um.first().copied().unwrap_or(0.0);
        let mean_pa: Vec<f64> = input
            .depth_um
            .iter()
            .map(|d| {
                lp += alpha * (d - lp);
                -2.0 * gain * (d - lp).abs()
            })
            .collect();
        let sd_pa = mean_pa.iter().map(|m| 0.1 * m.abs()).collect();
        let half = 20.0 * (40.0 / input.scene.mechanics.pressure_kpa).powf(0.25);
        let y_um: Vec<f64> = (-50..=50).map(|i| i as f64 * 2.0).collect();
        let depth_um: Vec<f64> = (0..=10).map(|i| i as f64).collect();
        let uz_um = depth_um
            .iter()
            .map(|w| {
                y_um.iter()
                    .map(|y| -w * (-(y / half).powi(2)).exp())
                    .collect()
            })
            .collect();
        let channel_y_um: Vec<f64> = (-20..=20).map(|i| i as f64 * 5.0).collect();
        let every = (input.sample_rate_hz * 0.001) as usize;
        let t_s: Vec<f64> = (0..mean_pa.len())
            .step_by(every.max(1))
            .map(|i| i as f64 / input.sample_rate_hz)
            .collect();
        let p_open = t_s
            .iter()
            .map(|t| {
                let i = ((t * input.sample_rate_hz) as usize).min(mean_pa.len() - 1);
                let a = (mean_pa[i].abs() / 20.0).min(1.0);
                channel_y_um
                    .iter()
                    .map(|y| (a * (-(y / half).powi(2)).exp()) as f32)
                    .collect()
            })
            .collect();
        Ok(ModelResult {
            mean_pa,
            sd_pa,
            sample_rate_hz: input.sample_rate_hz,
            depth_um: Vec::new(),
            profile: ProfileTable {
                y_um,
                depth_um,
                uz_um,
            },
            recruitment: Recruitment {
                channel_y_um,
                t_s,
                p_open,
            },
            provenance: "synthetic test model".into(),
            resting_pa: Some(-2.0),
        })
    }
}

fn replay_app(provider_ok: bool) -> App {
    let src = RecordingSource::new(recording(), RecordingRig::plain(RigSettings::default()));
    App::new(
        Box::new(src),
        Scene::default(),
        (!provider_ok).then(|| "no model in this test".to_string()),
    )
}

/// Runs every queued request through a synthetic model synchronously.
fn settle(app: &mut App) {
    let mut model = SyntheticModel {
        delay: Duration::ZERO,
    };
    for req in std::mem::take(&mut app.outbox) {
        let result = model
            .predict(&req.input, &mut |_| Control::Continue)
            .expect("synthetic model");
        app.on_worker(WorkerMsg::Done {
            slot: req.slot,
            generation: req.generation,
            result: Arc::new(result),
            cached: false,
            elapsed: Duration::from_millis(7),
        });
    }
}

fn draw(app: &App, w: u16, h: u16) -> Terminal<TestBackend> {
    let mut t = Terminal::new(TestBackend::new(w, h)).expect("test terminal");
    t.draw(|f| render::draw(app, f)).expect("draw");
    t
}

fn screen(t: &Terminal<TestBackend>) -> String {
    t.backend().to_string()
}

#[test]
fn replay_view_snapshot() {
    let mut app = replay_app(true);
    settle(&mut app);
    app.cursor_s = 0.052;
    let t = draw(&app, 120, 36);
    insta::assert_snapshot!("replay", t.backend());
}

/// A bare `wormtouch` replays the demo with the model that made it: the demo attaches its
/// scene (the fast preset, 8 realizations, as the `model.*` metadata the session reader
/// reads back says; its key equals `model.scene_key`), each series is predicted with its
/// cell's realization seed (series metadata), the status bar says where scene A came
/// from, and an edit says "edited". A recording attaching no scene gives none.
#[test]
fn replay_uses_the_recordings_own_scene_and_cell_seeds() {
    use super::SceneOrigin;
    use super::replay::{REALIZATION_SEED_KEY, recording_scene};
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/demo.mcap");
    let rec = crate::sources::open_recording(&path).expect("demo.mcap");
    let found = recording_scene(&path, &rec)
        .expect("readable")
        .expect("the demo attaches its scene");
    assert_eq!(found.matches_model_key, Some(true));
    let scene = found.scene;
    assert_eq!(
        scene.mechanics.preset.to_string(),
        rec.metadata["model.preset"]
    );
    assert_eq!(
        scene.channels.realizations.to_string(),
        rec.metadata["model.realizations"]
    );
    assert_eq!(scene.channels.g1.to_string(), rec.metadata["model.g1"]);
    // Why it matters: the default scene is another model.
    assert_ne!(
        scene.mechanics_key().unwrap(),
        Scene::default().mechanics_key().unwrap()
    );
    let seeds: Vec<u64> = rec
        .all_series()
        .map(|(_, s)| s.metadata[REALIZATION_SEED_KEY].parse().expect("seed"))
        .collect();
    assert!(seeds.contains(&1) && seeds.contains(&2), "{seeds:?}");

    let src = RecordingSource::new(rec.clone(), RecordingRig::plain(RigSettings::default()))
        .with_cell_seeds(true);
    let mut app = App::new(Box::new(src), scene.clone(), None);
    app.model_a.origin = Some(SceneOrigin::Recording("demo.mcap".into()).label());
    for (i, seed) in seeds.iter().enumerate() {
        app.select(i, 0);
        let req = app.outbox.last().expect("a request");
        assert_eq!(req.input.scene.channels.seed, *seed, "series {i}");
        assert_eq!(req.input.scene.mechanics, scene.mechanics);
    }
    let text = screen(&draw(&app, 200, 50));
    assert!(
        text.contains(
            "A [scene of demo.mcap]: p 40 kPa · E 4 MPa · Rb 10 µm · θ 0° · N 8 · symmetric · fast"
        ),
        "{text}"
    );
    app.apply(Action::EditScene);
    app.apply(Action::EditorDecrease);
    app.apply(Action::EditorApply);
    assert!(screen(&draw(&app, 200, 50)).contains("A [edited]: p 20 kPa"));

    // A scene the user chose keeps its own seed.
    let src = RecordingSource::new(rec, RecordingRig::plain(RigSettings::default()));
    let mut app = App::new(Box::new(src), Scene::default(), None);
    app.select(seeds.len() - 1, 0);
    let req = app.outbox.last().expect("a request");
    assert_eq!(
        req.input.scene.channels.seed,
        Scene::default().channels.seed
    );

    let dir = tempfile::tempdir().expect("temp dir");
    let file = dir.path().join("bare.mcap");
    let mut one = recording();
    one.groups.truncate(1);
    one.groups[0].series[0].sweeps.truncate(1);
    crate::sources::mcap_session::write_recording(
        &file,
        &one,
        &[],
        crate::sources::mcap_session::SessionCompression::None,
    )
    .expect("write");
    let bare = crate::sources::open_recording(&file).expect("read");
    assert_eq!(recording_scene(&file, &bare), Ok(None));
    // Cut off mid-write (a killed session): the scene written at the start is still
    // found; a cut file without one has none (not an error).
    let bytes = std::fs::read(&path).expect("demo bytes");
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).expect("write");
    let cut_rec = crate::sources::open_recording(&cut).expect("a cut file reads");
    let found = recording_scene(&cut, &cut_rec)
        .expect("readable")
        .expect("scene");
    assert_eq!(found.scene, scene);
    let bytes = std::fs::read(&file).expect("bare bytes");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).expect("write");
    let cut_rec = crate::sources::open_recording(&cut).expect("a cut file reads");
    assert_eq!(recording_scene(&cut, &cut_rec), Ok(None));
}

#[test]
fn qc_failure_snapshot() {
    let mut app = replay_app(true);
    app.apply(Action::NextSeries);
    settle(&mut app);
    let qc = app.sweep.qc.clone().expect("qc");
    assert!(!qc.pass);
    assert_eq!(qc.reasons.len(), 2, "{:?}", qc.reasons);
    assert!(qc.reasons[1].contains("260"), "{:?}", qc.reasons);
    let text = screen(&draw(&app, 120, 36));
    assert!(
        text.contains("FAIL: holding current -25.00 pA is more negative than −10 pA"),
        "{text}"
    );
    insta::assert_snapshot!("qc_failure", draw(&app, 120, 36).backend());
}

#[test]
fn scene_being_computed_snapshot() {
    let mut app = replay_app(true);
    let req = app.outbox.pop().expect("a request for the first sweep");
    app.on_worker(WorkerMsg::Progress {
        slot: Slot::A,
        generation: req.generation,
        progress: ModelProgress {
            stage: "mechanics: depth 5 of 12".into(),
            fraction: 0.43,
        },
    });
    let text = screen(&draw(&app, 120, 36));
    assert!(
        text.contains("computing [█████████░░░░░░░░░░░]  43% mechanics: depth 5 of 12"),
        "{text}"
    );
    insta::assert_snapshot!("computing", draw(&app, 120, 36).backend());
}

#[test]
fn model_unavailable_is_said() {
    let app = replay_app(false);
    let text = screen(&draw(&app, 120, 36));
    assert!(
        text.contains("model unavailable: no model in this test"),
        "{text}"
    );
}

#[test]
fn help_and_editor_snapshots() {
    let mut app = replay_app(true);
    settle(&mut app);
    app.apply(Action::ToggleHelp);
    insta::assert_snapshot!("help", draw(&app, 120, 45).backend());
    app.apply(Action::Close);
    app.apply(Action::EditScene);
    app.apply(Action::EditorDecrease);
    insta::assert_snapshot!("editor", draw(&app, 120, 36).backend());
}

#[test]
fn seek_zoom_and_pan() {
    let mut app = replay_app(true);
    assert!((app.duration_s() - 0.3).abs() < 1e-12);
    assert_eq!((app.view_t0_s, app.view_span_s), (0.0, 0.3));
    app.apply(Action::SeekForward);
    assert!((app.cursor_s - 0.03).abs() < 1e-12);
    app.apply(Action::ZoomIn);
    assert!((app.view_span_s - 0.15).abs() < 1e-12);
    // The cursor keeps its place on screen: it was at 10 % of the view.
    assert!((app.cursor_s - app.view_t0_s - 0.1 * app.view_span_s).abs() < 1e-12);
    app.apply(Action::PanRight);
    assert!((app.view_t0_s - (0.015 + 0.0375)).abs() < 1e-12);
    for _ in 0..20 {
        app.apply(Action::PanRight);
    }
    assert!(
        (app.view_t0_s + app.view_span_s - 0.3).abs() < 1e-12,
        "pan stops at the end"
    );
    for _ in 0..30 {
        app.apply(Action::ZoomOut);
    }
    assert_eq!((app.view_t0_s, app.view_span_s), (0.0, 0.3));
    app.apply(Action::SeekEnd);
    assert_eq!(app.cursor_s, 0.3);
    app.apply(Action::SeekForward);
    assert_eq!(app.cursor_s, 0.3, "seek stops at the end");
}

#[test]
fn play_advances_with_speed_and_stops_at_end() {
    let mut app = replay_app(true);
    app.apply(Action::PlayPause);
    app.tick(Duration::from_millis(100));
    assert!((app.cursor_s - 0.1).abs() < 1e-9);
    app.apply(Action::Slower);
    app.tick(Duration::from_millis(100));
    assert!((app.cursor_s - 0.15).abs() < 1e-9);
    app.apply(Action::Faster);
    app.apply(Action::Faster);
    app.tick(Duration::from_secs(1));
    assert_eq!(app.cursor_s, 0.3);
    assert!(!app.playing);
}

#[test]
fn sweep_and_series_switching() {
    let mut app = replay_app(true);
    assert_eq!(app.sweep.label, "3 µm");
    let first_gen = app.model_a.generation;
    app.apply(Action::NextSweep);
    assert_eq!(
        (app.series, app.sweep_index, app.sweep.label.as_str()),
        (0, 1, "6 µm")
    );
    assert!(
        app.model_a.generation > first_gen,
        "a new sweep is re-predicted"
    );
    app.apply(Action::PrevSweep);
    app.apply(Action::PrevSweep);
    assert_eq!(app.sweep_index, 2, "wraps around");
    app.apply(Action::NextSeries);
    assert_eq!((app.series, app.sweep_index), (1, 0));
    let qc = app.sweep.qc.clone().expect("qc");
    assert!(!qc.pass);
    assert_eq!(qc.series_resistance_mohm, Some(260.0));
    assert!((qc.holding_pa.unwrap_or(0.0) + 25.0).abs() < 1e-9);
    let text = screen(&draw(&app, 120, 36));
    assert!(text.contains("cell 2 series 1 (2/2) leaky"), "{text}");
}

#[test]
fn stale_results_are_ignored() {
    let mut app = replay_app(true);
    let old = app.outbox.pop().expect("request");
    app.apply(Action::NextSweep);
    let result = SyntheticModel {
        delay: Duration::ZERO,
    }
    .predict(&old.input, &mut |_| Control::Continue)
    .expect("model");
    app.on_worker(WorkerMsg::Done {
        slot: Slot::A,
        generation: old.generation,
        result: Arc::new(result),
        cached: false,
        elapsed: Duration::ZERO,
    });
    assert!(matches!(app.model_a.state, ModelState::Computing(_)));
}

fn wait_ready(app: &mut App, worker: &Worker) -> bool {
    let deadline = Instant::now() + Duration::from_secs(10);
    for req in app.outbox.drain(..) {
        worker.submit(req);
    }
    while Instant::now() < deadline {
        if let Ok(msg) = worker.messages.recv_timeout(Duration::from_millis(50)) {
            app.on_worker(msg);
            if matches!(app.model_a.state, ModelState::Ready(_)) {
                return true;
            }
        }
    }
    false
}

#[test]
fn scene_edit_recomputes_in_background_and_redraws() {
    let worker = Worker::spawn(Box::new(SyntheticModel {
        delay: Duration::from_millis(30),
    }))
    .expect("worker");
    let mut app = replay_app(true);
    app.select(0, 2); // the 9 µm step
    assert!(wait_ready(&mut app, &worker));
    let peak = |app: &App| {
        app.model_a
            .shown()
            .map(|p| p.result.mean_pa.iter().fold(0.0f64, |m, v| m.min(*v)))
            .unwrap_or(0.0)
    };
    let stiff = peak(&app);
    // Edit: halve the pressure (40 → 20 kPa) and apply.
    app.apply(Action::EditScene);
    app.apply(Action::EditorDecrease);
    app.apply(Action::EditorApply);
    assert_eq!(app.model_a.scene.mechanics.pressure_kpa, 20.0);
    assert!(matches!(app.model_a.state, ModelState::Computing(_)));
    // While computing, the previous prediction is still drawn.
    assert!(app.model_a.shown().is_some());
    assert!(wait_ready(&mut app, &worker));
    let soft = peak(&app);
    assert!(
        (soft / stiff - 0.5).abs() < 1e-9,
        "synthetic gain follows p: {soft} vs {stiff}"
    );
    let text = screen(&draw(&app, 160, 40));
    assert!(text.contains("A: p 20 kPa"), "{text}");
    assert!(text.contains("computed"), "{text}");
    // Back to 40 kPa (the stiff-worm preset): served from the cache.
    app.apply(Action::EditScene);
    app.apply(Action::EditorPreset(0));
    app.apply(Action::EditorApply);
    assert!(wait_ready(&mut app, &worker));
    let ModelState::Ready(r) = &app.model_a.state else {
        unreachable!()
    };
    assert!(r.cached);
    assert_eq!(peak(&app), stiff);
}

#[test]
fn latest_request_wins() {
    let worker = Worker::spawn(Box::new(SyntheticModel {
        delay: Duration::from_millis(200),
    }))
    .expect("worker");
    let mut app = replay_app(true);
    // Three edits in a row; only the last one's result may be shown.
    for _ in 0..3 {
        app.apply(Action::EditScene);
        app.apply(Action::EditorDecrease);
        app.apply(Action::EditorApply);
        for req in app.outbox.drain(..) {
            worker.submit(req);
        }
    }
    assert_eq!(app.model_a.scene.mechanics.pressure_kpa, 5.0);
    assert!(wait_ready(&mut app, &worker));
    let ModelState::Ready(r) = &app.model_a.state else {
        unreachable!()
    };
    // The synthetic gain is p / 40 kPa: the shown result is the 5 kPa one.
    let min = r.result.mean_pa.iter().fold(0.0f64, |m, v| m.min(*v));
    // The synthetic model at 40 kPa on the same drive (the 3 µm step through the rig's
    // command filter), computed here: the shown result is 5/40 of it.
    let (drive, rate) = app.sweep.drive_um.clone().expect("a drive");
    let alpha = 1.0 / (0.01 * rate);
    let mut lp = drive[0];
    let full = drive
        .iter()
        .map(|d| {
            lp += alpha * (d - lp);
            -2.0 * (d - lp).abs()
        })
        .fold(0.0f64, f64::min);
    assert!(full < -5.0, "{full}");
    assert!((min / full - 5.0 / 40.0).abs() < 1e-6, "{min} vs {full}");
}

#[test]
fn compare_draws_scene_b() {
    let mut app = replay_app(true);
    app.apply(Action::ToggleCompare);
    assert!(app.compare);
    settle(&mut app);
    assert!(app.model_b.shown().is_some());
    let text = screen(&draw(&app, 160, 40));
    assert!(text.contains("predicted B"), "{text}");
    assert!(text.contains("B: p 1.6 kPa"), "{text}");
}

#[test]
fn tiny_terminals_do_not_panic() {
    let mut app = replay_app(true);
    settle(&mut app);
    app.apply(Action::ToggleHelp);
    for (w, h) in [(1, 1), (10, 5), (40, 12), (80, 24)] {
        draw(&app, w, h);
    }
}

#[test]
fn prediction_is_drawn_on_the_recordings_baseline() {
    let mut app = replay_app(true);
    settle(&mut app);
    let pred = app.model_a.shown().expect("ready").clone();
    let hold = app
        .sweep
        .qc
        .as_ref()
        .and_then(|q| q.holding_pa)
        .expect("hold");
    let b = app.baseline(&pred).expect("baseline");
    assert_eq!(b.resting_pa, -2.0);
    assert_eq!(b.holding_pa, hold);
    assert!((b.offset_pa() - (hold + 2.0)).abs() < 1e-12);
    // The drawn series is the model's current shifted by holding − resting.
    let chart = render::current_chart(&app, ratatui::layout::Rect::new(0, 0, 120, 12));
    let drawn = chart
        .series
        .iter()
        .find(|s| s.label == "predicted A")
        .expect("predicted A");
    let raw = pred.mean.columns(
        app.view_t0_s,
        app.view_t0_s + app.view_span_s,
        drawn.cols.len(),
    );
    let mut compared = 0;
    for (d, r) in drawn.cols.iter().zip(raw) {
        if let (Some(d), Some(r)) = (d, r) {
            assert!((d.0 - (r.0 + hold + 2.0)).abs() < 1e-9, "{d:?} vs {r:?}");
            compared += 1;
        }
    }
    assert!(compared > 100);
    // The readout says which.
    let text = screen(&draw(&app, 200, 50));
    assert!(
        text.contains("on the recording's baseline: model rest -2.00 pA → hold"),
        "{text}"
    );
}

mod live_view {
    use std::sync::mpsc::sync_channel;

    use super::super::live::{LiveEvent, LiveSource};
    use super::*;

    /// 100 ms blocks at 10 kHz of a 5 µm step train, current and prediction.
    #[test]
    fn stream_prediction_sits_on_the_streams_holding_current_and_scene_progress_shows() {
        let (tx, rx) = sync_channel(64);
        let src = LiveSource::new("test", rx, RigSettings::default(), None);
        let mut app = App::new(Box::new(src), Scene::default(), None);
        for k in 0..3 {
            for ev in block(k) {
                tx.send(ev).expect("send");
            }
        }
        app.tick(Duration::from_millis(10));
        // Holding: the first 100 ms of the recorded current (0 pA); resting: −2 pA.
        let b = app.source.stream_baseline().expect("baseline");
        assert_eq!((b.resting_pa, b.holding_pa), (-2.0, 0.0));
        let text = screen(&draw(&app, 200, 50));
        assert!(
            text.contains("on the recording's baseline: model rest -2.00 pA → hold 0.00 pA"),
            "{text}"
        );
        // A scene edit goes out; its background preparation shows as a progress bar
        // while the stream keeps being drawn; then it is applied.
        app.apply(Action::EditScene);
        app.apply(Action::EditorIncrease);
        app.apply(Action::EditorApply);
        assert_eq!(app.scene_updates.len(), 1);
        tx.send(LiveEvent::SceneProgress {
            stage: "mechanics: indent 4.00/12 µm".into(),
            fraction: 0.3,
        })
        .expect("send");
        for ev in block(3) {
            tx.send(ev).expect("send");
        }
        app.tick(Duration::from_millis(10));
        assert!(matches!(app.model_a.state, ModelState::Computing(Some(_))));
        let text = screen(&draw(&app, 200, 50));
        assert!(
            text.contains("computing") && text.contains(" 30%"),
            "{text}"
        );
        assert!((app.duration_s() - 0.4).abs() < 1e-9, "the stream went on");
        // The swap's device time is shown on the view's clock (device 100 s is t 0).
        tx.send(LiveEvent::SceneApplied {
            what: "2 realizations, fast preset".into(),
            from_t_s: 100.25,
        })
        .expect("send");
        app.tick(Duration::from_millis(10));
        assert!(matches!(app.model_a.state, ModelState::Idle));
        let text = screen(&draw(&app, 200, 50));
        assert!(
            text.contains("predictor: scene applied from t 0.2500 s (2 realizations, fast preset)"),
            "{text}"
        );
    }

    /// The board drops off: the header and the status line say the session is waiting for
    /// it, the data so far stays; when it is back, the header follows the stream again.
    #[test]
    fn a_board_that_is_away_is_waited_for_in_the_header() {
        let (tx, rx) = sync_channel(64);
        let src = LiveSource::new("/dev/ttyACM0", rx, RigSettings::default(), None);
        let mut app = App::new(Box::new(src), Scene::default(), None);
        for ev in block(0) {
            tx.send(ev).expect("send");
        }
        tx.send(LiveEvent::Link(Some(
            "serial port lost: end of file".into(),
        )))
        .expect("send");
        app.tick(Duration::from_millis(10));
        let text = screen(&draw(&app, 200, 50));
        assert!(text.contains("⌛ waiting for the board"), "{text}");
        assert!(
            text.contains("waiting for the board: serial port lost: end of file"),
            "{text}"
        );
        assert!(
            (app.duration_s() - 0.1).abs() < 1e-9,
            "the data so far stays"
        );
        tx.send(LiveEvent::Link(None)).expect("send");
        for ev in block(1) {
            tx.send(ev).expect("send");
        }
        app.tick(Duration::from_millis(10));
        let text = screen(&draw(&app, 200, 50));
        assert!(!text.contains("waiting for the board"), "{text}");
        assert!(text.contains("● following"), "{text}");
        assert!((app.duration_s() - 0.2).abs() < 1e-9);
    }

    fn block(k: usize) -> Vec<LiveEvent> {
        let dt = 1e-4;
        let t0 = 100.0 + k as f64 * 0.1; // device clock starts at 100 s
        let depth: Vec<f64> = (0..1000)
            .map(|i| if (k % 2 == 1) && i < 500 { 5.0 } else { 0.0 })
            .collect();
        vec![
            LiveEvent::Samples {
                kind: TraceKind::Command,
                t0_s: t0,
                dt_s: dt,
                values: depth.iter().map(|d| d * 0.418).collect(),
            },
            LiveEvent::Samples {
                kind: TraceKind::Current,
                t0_s: t0,
                dt_s: dt,
                values: depth.iter().map(|d| -d * 1e-12).collect(),
            },
            LiveEvent::Prediction {
                t0_s: t0,
                dt_s: dt,
                mean_pa: depth.iter().map(|d| -2.0 - 0.8 * d).collect(),
                sd_pa: vec![0.3; 1000],
                resting_pa: Some(-2.0),
            },
            LiveEvent::Stats(vec![
                ("frames".into(), format!("{}", 10 * (k + 1))),
                ("crc_errors".into(), "0".into()),
                ("lag_p99".into(), "1.2 ms".into()),
            ]),
        ]
    }

    #[test]
    fn follows_the_stream_and_freezes_without_dropping_data() {
        let (tx, rx) = sync_channel(1024);
        let src = LiveSource::new("/dev/pts/7", rx, RigSettings::default(), None);
        let mut app = App::new(Box::new(src), Scene::default(), None);
        app.view_span_s = 0.5;
        for k in 0..10 {
            for ev in block(k) {
                tx.try_send(ev).expect("room in the channel");
            }
        }
        app.tick(Duration::from_millis(30));
        assert!(
            (app.duration_s() - 1.0).abs() < 1e-9,
            "{}",
            app.duration_s()
        );
        assert!(
            (app.view_t0_s - 0.5).abs() < 1e-9,
            "the view follows the end"
        );
        insta::assert_snapshot!("live", draw(&app, 120, 36).backend());
        // Freeze, then more data arrives: stored, but the view stays.
        app.apply(Action::PlayPause);
        assert!(app.frozen_at_s.is_some());
        for k in 10..20 {
            for ev in block(k) {
                tx.try_send(ev).expect("room in the channel");
            }
        }
        app.tick(Duration::from_millis(30));
        assert!((app.duration_s() - 2.0).abs() < 1e-9, "recording continued");
        assert!((app.view_t0_s - 0.5).abs() < 1e-9, "the frozen view stays");
        // Inspect: the cursor moves within the frozen data.
        app.apply(Action::SeekBack);
        assert!(app.cursor_s < 2.0);
        let text = screen(&draw(&app, 120, 36));
        assert!(text.contains("frozen (stream continues)"), "{text}");
        assert!(text.contains("frames 200"), "{text}");
        // Unfreeze: follows again.
        app.apply(Action::PlayPause);
        for ev in block(20) {
            tx.try_send(ev).expect("room");
        }
        app.tick(Duration::from_millis(30));
        assert!((app.view_t0_s - (2.1 - 0.5)).abs() < 1e-9);
        drop(tx);
        app.tick(Duration::from_millis(30));
        let text = screen(&draw(&app, 160, 36));
        assert!(text.contains("stream ended"), "{text}");
    }

    /// The channels of the first realization as a live session snapshots them.
    fn snapshot_of(
        p: &crate::predict::Predictor,
        t_s: f64,
        depth_um: f64,
    ) -> super::super::live::RecruitmentSnapshot {
        let open = p.channel_open(0);
        super::super::live::RecruitmentSnapshot {
            t_s,
            depth_um,
            channel_y_um: open.iter().map(|c| c.y_um).collect(),
            open_fraction: open.iter().map(|c| c.open_fraction as f32).collect(),
        }
    }

    #[test]
    fn profile_and_recruitment_panels_follow_the_stream_and_inspect_when_frozen() {
        use crate::channels::synthetic::Dimple;
        use crate::predict::{PredictOptions, Predictor};
        let scene = Scene::default();
        let lib = Arc::new(Dimple::default().library(10.0, 21));
        let mut options = PredictOptions::default();
        options.ensemble.realizations = Some(2);
        options.ensemble.max_depth_um = Some(10.0);
        let mut predictor =
            Predictor::new(&scene, lib.clone(), 10_000.0, options).expect("dimple predictor");
        let (tx, rx) = sync_channel(1024);
        let src = LiveSource::new("/dev/pts/7", rx, RigSettings::default(), None);
        let mut app = App::new(Box::new(src), Scene::default(), None);
        app.view_span_s = 0.5;
        let table = super::super::provider::profile_from_library(&lib, 0.0);
        tx.try_send(LiveEvent::Profile(Arc::new(table)))
            .expect("room");
        // Before any snapshot: the profile is drawn at the command's depth, the recruitment
        // panel says what it waits for.
        app.tick(Duration::ZERO);
        let text = screen(&draw(&app, 120, 36));
        assert!(
            text.contains("waiting for the stream's channel snapshots"),
            "{text}"
        );
        for k in 0..10 {
            for ev in block(k) {
                tx.try_send(ev).expect("room in the channel");
            }
            // The session's rate: one snapshot per 50 ms of device time (20 Hz), at the
            // end of each half block (odd blocks: 5 µm for the first half).
            let t0 = 100.0 + k as f64 * 0.1;
            for half in 0..2 {
                let depth = if k % 2 == 1 && half == 0 { 5.0 } else { 0.0 };
                predictor.push(&[depth; 500]);
                let t = t0 + (500 * half + 499) as f64 * 1e-4;
                tx.try_send(LiveEvent::Snapshot(snapshot_of(&predictor, t, depth)))
                    .expect("room");
            }
        }
        app.tick(Duration::from_millis(30));
        // Following: the newest snapshot (t 0.9999 s, at rest).
        let rec = render::recruitment_chart(&app, ratatui::layout::Rect::new(0, 0, 60, 12));
        assert!(rec.title.contains("at t 0.9999 s"), "{}", rec.title);
        // Freeze and inspect: the cursor 50 ms back is in the last 5 µm step.
        app.apply(Action::PlayPause);
        app.apply(Action::SeekBack);
        assert!((app.cursor_s - 0.95).abs() < 1e-9, "{}", app.cursor_s);
        let area = ratatui::layout::Rect::new(0, 0, 60, 12);
        let prof = render::profile_chart(&app, area);
        assert!(prof.title.contains("at depth 5.00 µm"), "{}", prof.title);
        // The analytic dimple: u_z(y = 0) = −w0 at φ = 0 (trapezoid profile within 1 %).
        let deepest = prof.series[0]
            .cols
            .iter()
            .flatten()
            .fold(0.0f64, |m, c| m.min(c.0));
        assert!((deepest + 5.0).abs() < 0.05, "u_z min {deepest}");
        let rec = render::recruitment_chart(&app, area);
        assert!(rec.title.contains("at t 0.9499 s"), "{}", rec.title);
        let open = |t: f64| -> f64 {
            let s = app.source.stream_snapshot(t).expect("snapshot");
            s.open_fraction.iter().map(|p| *p as f64).sum()
        };
        assert!(
            open(0.9499) > open(0.8999) + 1.0,
            "a 5 µm step opens channels: {} vs {}",
            open(0.9499),
            open(0.8999)
        );
        insta::assert_snapshot!("live_panels", draw(&app, 120, 36).backend());
        // Recording continues while frozen: newer snapshots are stored, the view stays.
        predictor.push(&[0.0; 500]);
        tx.try_send(LiveEvent::Snapshot(snapshot_of(&predictor, 101.0499, 0.0)))
            .expect("room");
        app.tick(Duration::from_millis(30));
        assert!(
            app.source
                .stream_snapshot(2.0)
                .is_some_and(|s| (s.t_s - 1.0499).abs() < 1e-9)
        );
        let rec = render::recruitment_chart(&app, area);
        assert!(rec.title.contains("at t 0.9499 s"), "{}", rec.title);
    }

    #[test]
    fn snapshot_history_is_bounded() {
        use super::super::app::SweepSource;
        use super::super::live::{MAX_SNAPSHOTS, RecruitmentSnapshot};
        let (tx, rx) = sync_channel(8192);
        let mut src = LiveSource::new("sim", rx, RigSettings::default(), None);
        for i in 0..5000 {
            let snap = RecruitmentSnapshot {
                t_s: i as f64 * 0.05,
                depth_um: 1.0,
                channel_y_um: vec![0.0],
                open_fraction: vec![0.5],
            };
            tx.try_send(LiveEvent::Snapshot(snap)).expect("room");
        }
        // Non-finite times are ignored, not stored.
        tx.try_send(LiveEvent::Snapshot(RecruitmentSnapshot {
            t_s: f64::NAN,
            ..Default::default()
        }))
        .expect("room");
        let mut sweep = super::super::data::SweepData::default();
        while src.poll(&mut sweep) {}
        assert!(
            src.snapshot_count() <= MAX_SNAPSHOTS,
            "{}",
            src.snapshot_count()
        );
        let newest = src.snapshot_at(1e9).expect("newest");
        assert!((newest.t_s - 4999.0 * 0.05).abs() < 1e-9);
        let oldest = src.snapshot_at(-1.0).expect("oldest");
        assert!(newest.t_s - oldest.t_s <= src.window_s + 1e-9);
        // Nearest, not the next one.
        let near = src.snapshot_at(4000.0 * 0.05 + 0.02).expect("near");
        assert!((near.t_s - 200.0).abs() < 1e-9, "{}", near.t_s);
    }

    #[test]
    fn gaps_are_filled_and_memory_is_bounded() {
        let (tx, rx) = sync_channel(64);
        let mut src = LiveSource::new("sim", rx, RigSettings::default(), None);
        src.window_s = 1.0;
        let mut app = App::new(Box::new(src), Scene::default(), None);
        for k in [0usize, 1, 5] {
            tx.send(block(k).remove(1)).expect("send");
        }
        app.tick(Duration::ZERO);
        let cur = app.sweep.current_pa.as_ref().expect("current");
        assert_eq!(cur.pyramid.len(), 6000, "blocks 2–4 missing → 3000 NaN");
        assert!(cur.value_at(0.25).is_none(), "the gap has no value");
        for k in 6..40 {
            tx.send(block(k).remove(1)).expect("send");
            app.tick(Duration::ZERO);
        }
        let cur = app.sweep.current_pa.as_ref().expect("current");
        assert!(
            cur.pyramid.len() <= 20_000,
            "at most twice the window: {}",
            cur.pyramid.len()
        );
        assert!((cur.end_s() - 4.0).abs() < 1e-9);
    }
}

mod preview_view {
    use super::super::preview::ProtocolSource;
    use super::*;
    use crate::protocol::Protocol;

    fn preview_app() -> App {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/protocols/steps_1_to_10um.toml"
        );
        let protocol = Protocol::from_file(std::path::Path::new(path)).expect("shipped protocol");
        let src = ProtocolSource::new(protocol, RigSettings::default());
        App::new(Box::new(src), Scene::default(), None)
    }

    fn deepest(app: &App) -> f64 {
        app.sweep
            .drive_um
            .as_ref()
            .map(|(d, _)| d.iter().fold(0.0f64, |m, v| m.max(*v)))
            .unwrap_or(0.0)
    }

    #[test]
    fn preview_snapshot() {
        let mut app = preview_app();
        app.apply(Action::NextSweep);
        app.apply(Action::NextSegment);
        settle(&mut app);
        app.cursor_s = 0.11;
        insta::assert_snapshot!("preview", draw(&app, 120, 36).backend());
    }

    #[test]
    fn segment_edit_resamples_and_repredicts() {
        let mut app = preview_app();
        settle(&mut app);
        assert_eq!(app.source.sweep_count(0), 10);
        // Sweep 1 steps to 1 µm; the filtered motion reaches it.
        assert!((deepest(&app) - 1.0).abs() < 1e-3, "{}", deepest(&app));
        let before = app.model_a.generation;
        app.apply(Action::NextSegment); // segment 2: the on-step
        app.apply(Action::SegmentUp); // to 1.5 µm
        app.apply(Action::SegmentUp); // to 2.0 µm
        assert!((deepest(&app) - 2.0).abs() < 1e-3, "{}", deepest(&app));
        assert!(
            app.model_a.generation >= before + 2,
            "each edit re-predicts"
        );
        assert_eq!(app.outbox.len(), 2);
        settle(&mut app);
        let status = app.source.edit_status().expect("status");
        assert!(
            status.contains("segment 2/3 step") && status.contains("▸level (µm) 2◂"),
            "{status}"
        );
        // Duration field: ×1.25 → 375 ms, and the sweep grows by 75 ms.
        let d0 = app.duration_s();
        app.apply(Action::NextSegmentField);
        app.apply(Action::SegmentUp);
        assert!(
            (app.duration_s() - d0 - 0.075).abs() < 1e-3,
            "{} → {}",
            d0,
            app.duration_s()
        );
        // The family follows: sweep 2 steps 1 µm deeper than sweep 1.
        app.apply(Action::NextSweep);
        assert!((deepest(&app) - 3.0).abs() < 1e-3, "{}", deepest(&app));
        let text = screen(&draw(&app, 160, 40));
        assert!(text.contains("preview │ steps 1-10 um, 300 ms"), "{text}");
    }
}

/// The display filter, trace toggles, peak and edge jumps, the peak readout, the header
/// naming the cell, and the current-clamp voltage panel.
mod view_tools {
    use super::super::data::{DisplayFilter, TraceData, TraceId, moving_average_trace};
    use super::*;

    fn trace(label: &str, unit: &str, kind: TraceKind, rate: f64, samples: Vec<f64>) -> Trace {
        Trace {
            label: label.into(),
            unit: unit.into(),
            kind,
            sample_interval_s: 1.0 / rate,
            t0_s: 0.0,
            samples,
        }
    }

    fn one_sweep_app(sweep: Sweep, metadata: BTreeMap<String, String>) -> App {
        let rec = Recording {
            path: "one.mcap".into(),
            format: SourceFormat::Synthetic,
            groups: vec![Group {
                label: "cell 1".into(),
                series: vec![Series {
                    label: "one".into(),
                    sweeps: vec![sweep],
                    amplifier: AmplifierState {
                        series_resistance_mohm: Some(150.0),
                        c_slow_pf: Some(1.0),
                        holding_mv: Some(-60.0),
                    },
                    metadata,
                }],
            }],
            metadata: BTreeMap::new(),
            warnings: Vec::new(),
        };
        let src = RecordingSource::new(rec, RecordingRig::plain(RigSettings::default()));
        App::new(Box::new(src), Scene::default(), None)
    }

    /// Step 0 → 4 µm from 50 to 250 ms of 300 ms at 10 kHz; the current is `current_pa`
    /// (pA, one per sample).
    fn step_with_current(current_pa: &[f64]) -> Sweep {
        let depth: Vec<f64> = (0..3000)
            .map(|i| if (500..2500).contains(&i) { 4.0 } else { 0.0 })
            .collect();
        Sweep {
            label: "step".into(),
            start_s: 0.0,
            traces: vec![
                trace(
                    "stim",
                    "V",
                    TraceKind::Command,
                    RATE,
                    depth.iter().map(|d| d * 0.418).collect(),
                ),
                trace(
                    "Imon",
                    "A",
                    TraceKind::Current,
                    RATE,
                    current_pa.iter().map(|i| i * 1e-12).collect(),
                ),
            ],
            rebuilt: vec![],
            gaps: vec![],
        }
    }

    #[test]
    fn moving_average_of_a_known_signal() {
        // A ramp 0.01 pA per sample plus ±3 pA alternating noise: an even window of w
        // samples [i − w/2, i + w/2) averages the alternation to 0 and the ramp to its
        // value at i − ½; at the ends the window is shorter.
        let n = 3000;
        let ramp = |x: f64| -10.0 + 0.01 * x;
        let cur: Vec<f64> = (0..n)
            .map(|i| ramp(i as f64) + if i % 2 == 0 { 3.0 } else { -3.0 })
            .collect();
        let mut app = one_sweep_app(step_with_current(&cur), BTreeMap::new());
        assert_eq!(app.filter, DisplayFilter::Off);
        let is_raw = |app: &App| {
            let r = app.response().expect("raw").pyramid.samples();
            r.len() == cur.len() && r.iter().zip(&cur).all(|(a, b)| (a - b).abs() < 1e-9)
        };
        assert!(is_raw(&app));
        for (filter, w) in [(DisplayFilter::Ms1, 10usize), (DisplayFilter::Ms2, 20)] {
            app.apply(Action::CycleFilter);
            assert_eq!(app.filter, filter);
            let f = app.response().expect("filtered").pyramid.samples().to_vec();
            assert_eq!(f.len(), n);
            for (i, v) in f.iter().enumerate().take(n - w).skip(w) {
                let want = ramp(i as f64 - 0.5);
                assert!((v - want).abs() < 1e-9, "{filter:?} at {i}: {v} vs {want}");
            }
            // First sample: mean of samples 0 .. w/2 (w/2 of them).
            let h = w / 2;
            let first: f64 = cur[..w - h].iter().sum::<f64>() / (w - h) as f64;
            assert!((f[0] - first).abs() < 1e-9);
            let chart = render::current_chart(&app, ratatui::layout::Rect::new(0, 0, 100, 12));
            let label = format!("recorded ({})", filter.label());
            assert!(chart.series.iter().any(|s| s.label == label), "{chart:?}");
        }
        app.apply(Action::CycleFilter);
        assert_eq!(app.filter, DisplayFilter::Off);
        assert!(is_raw(&app));
    }

    #[test]
    fn moving_average_keeps_gaps() {
        let t = TraceData::new("x", 1e-3, 0.0, vec![1.0, 3.0, f64::NAN, 5.0, 7.0, 9.0]);
        let f = moving_average_trace(&t, 3.0);
        let s = f.pyramid.samples();
        // Runs [1, 3] and [5, 7, 9] are averaged apart over 3 samples (shorter at ends).
        assert_eq!((s[0], s[1]), (2.0, 2.0));
        assert!(s[2].is_nan());
        assert_eq!((s[3], s[4], s[5]), (6.0, 7.0, 8.0));
    }

    /// A response of known peak times under the lab's 1 ms (10-sample) moving average the
    /// recorded peaks are measured on: holding −4 pA; after the 50 ms edge a 2 ms plateau
    /// at −24 pA from 54 ms, after the 250 ms edge one at −16 pA from 257 ms. The average
    /// over samples [i − 5, i + 5) first lies wholly in a plateau 0.5 ms into it: peaks
    /// at 54.5 ms (−20 pA from the holding current) and 257.5 ms (−12 pA).
    fn plateau_current() -> Vec<f64> {
        (0..3000)
            .map(|i| match i {
                540..560 => -24.0,
                2570..2590 => -16.0,
                _ => -4.0,
            })
            .collect()
    }

    #[test]
    fn cursor_jumps_to_peaks_and_stimulus_edges() {
        let mut app = one_sweep_app(step_with_current(&plateau_current()), BTreeMap::new());
        app.outbox.clear(); // no prediction: the recorded peaks and the edges only
        let near = |a: f64, b: f64| (a - b).abs() < 1e-9;
        let mut seen = Vec::new();
        for _ in 0..4 {
            app.apply(Action::NextEvent);
            seen.push(app.cursor_s);
        }
        let want = [0.05, 0.0545, 0.25, 0.2575];
        assert!(
            seen.iter().zip(want).all(|(a, b)| near(*a, b)),
            "{seen:?} vs {want:?}"
        );
        app.apply(Action::NextEvent);
        assert!(near(app.cursor_s, 0.2575), "stays at the last event");
        assert_eq!(
            app.message.as_deref(),
            Some("no later peak or stimulus edge")
        );
        // The readout at the off peak: the recorded amplitude from the pre-step current.
        let readout = render::peak_readout(&app).expect("a peak readout");
        assert_eq!(readout, "peak ▼ 0.2575 s: rec -12.00 pA");
        app.apply(Action::PrevEvent);
        assert!(near(app.cursor_s, 0.25));
        app.apply(Action::PrevEvent);
        assert!(near(app.cursor_s, 0.0545));
        let readout = render::peak_readout(&app).expect("a peak readout");
        assert_eq!(readout, "peak ▲ 0.0545 s: rec -20.00 pA");
        // Hiding the recorded trace leaves the stimulus edges.
        app.apply(Action::ToggleTrace(TraceId::Recorded));
        assert!(!app.shown(TraceId::Recorded));
        app.apply(Action::SeekStart);
        app.apply(Action::NextEvent);
        app.apply(Action::NextEvent);
        assert!(near(app.cursor_s, 0.25), "{}", app.cursor_s);
        let chart = render::current_chart(&app, ratatui::layout::Rect::new(0, 0, 100, 12));
        assert!(chart.series.iter().all(|s| s.label != "recorded"));
        assert!(chart.title.contains("hidden: recorded"), "{}", chart.title);
        app.apply(Action::ToggleTrace(TraceId::Recorded));
        // With a prediction, its peaks are readout beside the recorded one.
        app.select(0, 0);
        settle(&mut app);
        app.cursor_s = 0.0545;
        // The synthetic model's response peaks at the edge, inside the lab's 1.2 ms
        // artefact skip, so the lab's measurement marks no predicted peak here: the
        // readout keeps the recorded one.
        let readout = render::peak_readout(&app).expect("a peak readout");
        assert!(
            readout.starts_with("peak ▲ 0.0545 s: rec -20.00"),
            "{readout}"
        );
        app.apply(Action::ToggleCompare);
        settle(&mut app);
        let text = screen(&draw(&app, 160, 45));
        assert!(
            text.contains("I pred A") && text.contains("I pred B"),
            "{text}"
        );
    }

    #[test]
    fn current_clamp_sweep_draws_the_voltage() {
        // 1 s at 25 kHz: rest −52 mV, a 30 mV square pulse from 0.4 to 0.6 s.
        let rate = 25_000.0;
        let v: Vec<f64> = (0..25_000)
            .map(|i| {
                if (10_000..15_000).contains(&i) {
                    -0.022
                } else {
                    -0.052
                }
            })
            .collect();
        let sweep = Sweep {
            label: "sweep 1".into(),
            start_s: 0.0,
            traces: vec![trace("Vmon-1", "V", TraceKind::Voltage, rate, v)],
            rebuilt: vec![],
            gaps: vec![],
        };
        let meta = BTreeMap::from([("clamp_mode".to_string(), "current-clamp".to_string())]);
        let mut app = one_sweep_app(sweep, meta);
        assert!(app.sweep.current_clamp);
        assert!(
            (app.duration_s() - 1.0).abs() < 1e-9,
            "{}",
            app.duration_s()
        );
        assert_eq!((app.view_t0_s, app.view_span_s), (0.0, app.duration_s()));
        let area = ratatui::layout::Rect::new(0, 0, 100, 12);
        let chart = render::current_chart(&app, area);
        assert!(
            chart.title.starts_with("Voltage (mV) · current clamp"),
            "{}",
            chart.title
        );
        let s = &chart.series[0];
        assert_eq!(s.label, "recorded Vmon-1");
        let lo = s
            .cols
            .iter()
            .flatten()
            .fold(f64::INFINITY, |m, c| m.min(c.0));
        let hi = s
            .cols
            .iter()
            .flatten()
            .fold(f64::NEG_INFINITY, |m, c| m.max(c.1));
        assert!(
            (lo + 52.0).abs() < 1e-9 && (hi + 22.0).abs() < 1e-9,
            "{lo} {hi}"
        );
        // The pulse sits in the middle fifth of the columns.
        let n = s.cols.len() as f64;
        let high: Vec<usize> = (0..s.cols.len())
            .filter(|&k| s.cols[k].is_some_and(|c| c.1 > -30.0))
            .collect();
        let (a, b) = (high[0] as f64 / n, *high.last().expect("high") as f64 / n);
        assert!((a - 0.4).abs() < 0.02 && (b - 0.6).abs() < 0.02, "{a} {b}");
        assert!(chart.y_min < -52.0 && chart.y_max > -22.0);
        assert!(
            matches!(&app.model_a.state, ModelState::Unavailable(r) if r.contains("current clamp"))
        );
        app.cursor_s = 0.5;
        let text = screen(&draw(&app, 120, 36));
        assert!(text.contains("V rec -22.00 mV"), "{text}");
        assert!(
            text.contains("QC: current clamp: the voltage-clamp criteria"),
            "{text}"
        );
        assert!(text.contains("t 0.000–1.000 s"), "{text}");
        // The 1 ms filter applies to the voltage too.
        app.apply(Action::CycleFilter);
        let chart = render::current_chart(&app, area);
        assert_eq!(chart.series[0].label, "recorded Vmon-1 (1 ms average)");
    }

    #[test]
    fn header_names_the_cell_and_a_move_to_another_cell_is_said() {
        let mut app = replay_app(true);
        let text = screen(&draw(&app, 120, 36));
        assert!(text.contains("cell 1 series 1 (1/2) steps"), "{text}");
        app.apply(Action::NextSeries);
        let msg = app.message.clone().expect("a message");
        assert!(
            msg.starts_with("now cell 2 (was cell 1): cell 2 series 1 (2/2) leaky · QC FAIL"),
            "{msg}"
        );
        for (w, h) in [(80, 24), (120, 40), (160, 45)] {
            let text = screen(&draw(&app, w, h));
            let header = text.lines().next().expect("header");
            assert!(
                header.contains("? help  q quit") && header.contains("❚❚ 1×"),
                "{w}: {header}"
            );
            assert!(header.contains("cell 2 series 1"), "{w}: {header}");
        }
    }

    #[test]
    fn help_scrolls_and_lists_the_views_keys() {
        let mut app = replay_app(true);
        app.apply(Action::ToggleHelp);
        let text = screen(&draw(&app, 80, 24));
        assert!(text.contains("Keys of the replay view"), "{text}");
        assert!(!text.contains("segment"), "{text}");
        assert!(text.contains("lines 1–"), "{text}");
        for _ in 0..100 {
            app.apply(Action::HelpScroll(10));
        }
        let text = screen(&draw(&app, 80, 24));
        assert!(text.contains("scroll the help by a page"), "{text}");
        assert!(!text.contains("Keys of the replay view"), "{text}");
        // Up again from the end needs only as many steps as were scrolled.
        let max = app.help_max_scroll.get();
        assert_eq!(app.help_scroll, max);
        app.apply(Action::HelpScroll(-(max as i16)));
        assert!(screen(&draw(&app, 80, 24)).contains("Keys of the replay view"));
    }
}

/// `F` in the replay view fits the channels to the series on screen off the UI thread:
/// the status line shows its progress, and when it ends scene A is the fitted scene (the
/// same numbers as `fit::channels::fit_channels` on the same data and options), scene B the
/// scene before, the comparison is on and both are predicted; `F` again cancels a fit, and
/// a view without a recording says why it cannot fit.
#[test]
fn fit_key_fits_the_series_and_shows_the_fit_beside_the_scene_before() {
    use crate::channels::synthetic::Dimple;
    use crate::fit::channels::{ChannelFitOptions, FitMode, FitProgress, fit_channels};
    let lib = Arc::new(Dimple::default().library(10.0, 21));
    let shared = Arc::clone(&lib);
    let library: super::fitting::LibraryFn = Arc::new(move |_, _| Ok(Arc::clone(&shared)));
    let rec = recording();
    let src = RecordingSource::new(rec.clone(), RecordingRig::plain(RigSettings::default()))
        .with_fit_library(library);
    let mut scene = Scene::default();
    scene.channels.realizations = 2;
    let mut app = App::new(Box::new(src), scene.clone(), None);
    settle(&mut app);
    app.apply(Action::FitChannels);
    assert!(app.fit_job.is_some());
    assert!(
        app.message
            .as_deref()
            .unwrap_or("")
            .starts_with("fitting cell 1 series 1"),
        "{:?}",
        app.message
    );
    // F again cancels; a third F starts over.
    app.apply(Action::FitChannels);
    assert!(app.fit_job.is_none());
    assert!(app.message.as_deref().unwrap_or("").contains("cancelled"));
    app.apply(Action::FitChannels);
    let started = Instant::now();
    let mut last_fraction = 0.0;
    let mut bar_seen = false;
    while app.fit_job.is_some() {
        assert!(
            started.elapsed() < Duration::from_secs(300),
            "the fit never ended"
        );
        // The progress bar under the status bar: a fraction that never goes back, and
        // the evaluations against the optimizer's limit.
        if let Some(job) = &app.fit_job {
            let f = job.fraction();
            assert!(
                (0.0..=1.0).contains(&f) && f >= last_fraction,
                "{f} after {last_fraction}"
            );
            last_fraction = f;
            let text = screen(&draw(&app, 160, 48));
            if text.contains("evaluations · best RMS") {
                bar_seen = true;
                assert!(text.contains("fit cell 1 series 1"), "{text}");
            }
        }
        std::thread::sleep(Duration::from_millis(20));
        app.tick(Duration::from_millis(20));
    }
    assert!(bar_seen, "the fit's progress bar was never drawn");
    let message = app.message.clone().unwrap_or_default();
    assert!(message.starts_with("fitted: g0 "), "{message}");
    // The same fit, run directly.
    let data = crate::fit::channels::FitData::from_recording(
        &rec,
        "synthetic.mcap",
        &[crate::sources::SeriesAddress { cell: 1, series: 1 }],
        &RecordingRig::plain(RigSettings::default()),
        &crate::analysis::Exclusions::empty("x".into()),
    )
    .unwrap();
    let w_max = data.library_depth_um();
    let options = ChannelFitOptions {
        mode: FitMode::Ensemble,
        realizations: 2,
        ensemble: crate::channels::EnsembleOptions {
            max_depth_um: Some(w_max),
            ..ChannelFitOptions::fit_ensemble()
        },
        ..ChannelFitOptions::default()
    };
    let direct = fit_channels(&scene, &lib, &data, &options, &FitProgress::default()).unwrap();
    assert_eq!(app.model_a.scene.channels.g0, direct.scene.channels.g0);
    assert_eq!(
        app.model_a.scene.channels.tau_ms,
        direct.scene.channels.tau_ms
    );
    assert_ne!(app.model_a.scene.channels.g0, scene.channels.g0);
    assert_eq!(app.model_a.scene.channels.realizations, 2);
    assert_eq!(app.model_b.scene, scene);
    assert!(app.compare);
    let slots: Vec<Slot> = app.outbox.iter().map(|r| r.slot).collect();
    assert!(
        slots.contains(&Slot::A) && slots.contains(&Slot::B),
        "{slots:?}"
    );
    // Scene A is now unsaved: `w` would save the fit.
    assert!(!app.unsaved().is_empty());
    // A view without recordings cannot fit, and says so.
    let mut plain = replay_app(true);
    plain.apply(Action::FitChannels);
    assert!(plain.fit_job.is_none());
    assert!(
        plain
            .message
            .as_deref()
            .unwrap_or("")
            .starts_with("cannot fit"),
        "{:?}",
        plain.message
    );
}
