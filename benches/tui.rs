//! TUI benchmarks: the time to draw one frame of the replay view with 10^6-sample traces
//! at 200×50 cells (decimation through the min/max pyramids included), against the same
//! with 10^3 samples, and with a 10^6-sample prediction and ±SD band drawn too; and the
//! pyramid build itself (paid once when a sweep loads).
//!
//! Run: `cargo bench --bench tui`.

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;
use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use wormtouch::rig::RigSettings;
use wormtouch::scene::Scene;
use wormtouch::sources::{
    AmplifierState, Group, Recording, Series, SourceFormat, Sweep, Trace, TraceKind,
};
use wormtouch::stimulus::RecordingRig;
use wormtouch::tui::pyramid::MinMaxPyramid;
use wormtouch::tui::worker::WorkerMsg;
use wormtouch::tui::{Action, App, ModelResult, RecordingSource, render};

/// A recording with one sweep of `n` samples per trace: steps with noise.
fn recording(n: usize) -> Recording {
    let dt = 1e-4;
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
    let cmd: Vec<f64> = depth.iter().map(|d| d * 0.418).collect();
    let cur: Vec<f64> = depth.iter().map(|d| (-2.0 * d + noise()) * 1e-12).collect();
    let trace = |label: &str, kind, samples| Trace {
        label: label.into(),
        unit: "V".into(),
        kind,
        sample_interval_s: dt,
        t0_s: 0.0,
        samples,
    };
    Recording {
        path: "bench.mcap".into(),
        format: SourceFormat::Synthetic,
        groups: vec![Group {
            label: "cell".into(),
            series: vec![Series {
                label: "long".into(),
                sweeps: vec![Sweep {
                    label: "sweep 1".into(),
                    start_s: 0.0,
                    traces: vec![
                        trace("stim", TraceKind::Command, cmd),
                        trace("Imon", TraceKind::Current, cur),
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
    }
}

fn frame(c: &mut Criterion) {
    let mut g = c.benchmark_group("tui frame 200x50");
    for n in [1_000usize, 1_000_000] {
        let src = RecordingSource::new(recording(n), RecordingRig::plain(RigSettings::default()));
        let mut app = App::new(Box::new(src), Scene::default(), Some("bench".into()));
        app.cursor_s = 0.4 * app.duration_s();
        let mut term = Terminal::new(TestBackend::new(200, 50)).expect("terminal");
        g.bench_function(format!("whole sweep, {n} samples"), |b| {
            b.iter(|| term.draw(|f| render::draw(black_box(&app), f)).map(|_| ()))
        });
        app.apply(Action::ZoomIn);
        app.apply(Action::ZoomIn);
        app.apply(Action::ZoomIn);
        g.bench_function(format!("zoomed 8x, {n} samples"), |b| {
            b.iter(|| term.draw(|f| render::draw(black_box(&app), f)).map(|_| ()))
        });
    }
    // The same 10^6 samples with a 10^6-sample prediction and its ±SD band drawn.
    let n = 1_000_000;
    let src = RecordingSource::new(recording(n), RecordingRig::plain(RigSettings::default()));
    let mut app = App::new(Box::new(src), Scene::default(), None);
    if let Some(req) = app.outbox.pop() {
        let mean_pa: Vec<f64> = (0..n)
            .map(|i| if (i / 5000) % 2 == 1 { -11.0 } else { -2.0 })
            .collect();
        let sd_pa = mean_pa.iter().map(|m| 0.1 * m.abs()).collect();
        app.on_worker(WorkerMsg::Done {
            slot: req.slot,
            generation: req.generation,
            result: std::sync::Arc::new(ModelResult {
                mean_pa,
                sd_pa,
                sample_rate_hz: 1e4,
                resting_pa: Some(-2.0),
                ..Default::default()
            }),
            cached: false,
            elapsed: std::time::Duration::ZERO,
        });
    }
    app.cursor_s = 0.4 * app.duration_s();
    let mut term = Terminal::new(TestBackend::new(200, 50)).expect("terminal");
    g.bench_function(format!("whole sweep, {n} samples + prediction ±SD"), |b| {
        b.iter(|| term.draw(|f| render::draw(black_box(&app), f)).map(|_| ()))
    });
    g.finish();
}

fn pyramid(c: &mut Criterion) {
    let s: Vec<f64> = (0..1_000_000).map(|i| (i as f64 * 1e-3).sin()).collect();
    c.bench_function("pyramid build, 10^6 samples", |b| {
        b.iter(|| MinMaxPyramid::new(black_box(s.clone())))
    });
    let p = MinMaxPyramid::new(s);
    c.bench_function("pyramid 400 columns over 10^6 samples", |b| {
        b.iter(|| p.columns(0.0, 999_999.0, black_box(400)))
    });
}

/// Time from a scene edit to the first frame that draws its prediction: the edit is
/// applied, the request goes to the model worker, the loop pumps messages until the result
/// arrives, and the frame is drawn. "cached": the scene was computed before (worker cache
/// hit). "uncached": a new seed each time, predicted by the real channel ensemble on the
/// analytic dimple library (8 realizations; the finite-element solve of a new mechanics
/// scene is not in this number — it takes tens of seconds, see docs/tui.md).
fn scene_edit(c: &mut Criterion) {
    use std::sync::Arc;
    use wormtouch::channels::synthetic::Dimple;
    use wormtouch::tui::provider::{FixedLibrary, SanzeniModel};
    use wormtouch::tui::terminal::pump;
    use wormtouch::tui::worker::Worker;

    let lib = Arc::new(Dimple::default().library(10.0, 11));
    let worker = Worker::spawn(Box::new(SanzeniModel::new(FixedLibrary(lib)))).expect("worker");
    let src = RecordingSource::new(recording(5000), RecordingRig::plain(RigSettings::default()));
    let mut scene = Scene::default();
    scene.channels.realizations = 8;
    let mut app = App::new(Box::new(src), scene, None);
    let mut term = Terminal::new(TestBackend::new(200, 50)).expect("terminal");
    let mut redraw_after_edit = |app: &mut App, seed: u64| {
        app.apply(Action::EditScene);
        if let Some(e) = app.editor.as_mut() {
            e.draft_a.channels.seed = seed;
        }
        app.apply(Action::EditorApply);
        loop {
            pump(app, Some(&worker), None);
            if matches!(app.model_a.state, wormtouch::tui::ModelState::Ready(_)) {
                break;
            }
            std::thread::sleep(std::time::Duration::from_micros(200));
        }
        term.draw(|f| render::draw(app, f))
            .map(|_| ())
            .expect("draw");
    };
    redraw_after_edit(&mut app, 1);
    redraw_after_edit(&mut app, 2);
    let mut g = c.benchmark_group("scene edit to redrawn prediction");
    g.sample_size(10);
    let mut flip = 0u64;
    g.bench_function("cached", |b| {
        b.iter(|| {
            flip = 1 - flip;
            redraw_after_edit(&mut app, 1 + flip)
        })
    });
    let mut seed = 100u64;
    g.bench_function(
        "uncached, channels only (dimple library, 8 realizations)",
        |b| {
            b.iter(|| {
                seed += 1;
                redraw_after_edit(&mut app, seed)
            })
        },
    );
    g.finish();
}

criterion_group! {
    name = benches;
    // No plots: plotters has no system fonts here.
    config = Criterion::default().without_plots();
    targets = frame, pyramid, scene_edit
}
criterion_main!(benches);
