//! Pressure-fit benchmarks: one worm's fit once the grid is cached (the < 5 s target of
//! docs/fit.md), as the command runs it — read the cached grid and fit — and the fit alone.
//! The grid (the default 28 curves, 0.04–80 kPa, 0–12 µm, on the `fast` mesh, or the
//! preset of `$WORMTOUCH_BENCH_FIT_PRESET`) is built once into
//! the user's cache directory before timing; the data are a
//! direct solve at 1.6 kPa (the pooled soft worm) on 10 depths with 3 % noise. And the
//! channel fit of the demo's step family (`fit_channels`).

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use criterion::{Criterion, criterion_group, criterion_main};
use wormtouch::fit::grid::{self, force_curve};
use wormtouch::fit::pressure::fit_pressure;
use wormtouch::fit::{FitOptions, ForceData, FreeParams, GridSpec};
use wormtouch::mechanics::{Control, cache};
use wormtouch::scene::{MechanicsScene, MeshPreset};

fn fit(c: &mut Criterion) {
    let preset: MeshPreset = std::env::var("WORMTOUCH_BENCH_FIT_PRESET")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(MeshPreset::Fast);
    let scene = MechanicsScene {
        preset,
        ..MechanicsScene::default()
    };
    let spec = GridSpec::default();
    let dir = cache::cache_dir(None);
    let (_, _) =
        grid::load_or_build(&scene, &spec, &dir, &mut |_| Control::Continue).expect("grid");
    let depths: Vec<f64> = (1..=10).map(|k| k as f64).collect();
    let soft = MechanicsScene {
        pressure_kpa: 1.6,
        ..scene.clone()
    };
    let clean = force_curve(&soft, &depths, 0.5, &mut |_| Control::Continue)
        .expect("direct solve")
        .force_un;
    // deterministic ±3 % pattern in place of noise
    let force: Vec<f64> = clean
        .iter()
        .enumerate()
        .map(|(k, f)| f * (1.0 + 0.03 * if k % 2 == 0 { 1.0 } else { -1.0 }))
        .collect();
    let data = ForceData {
        source: "bench".into(),
        sd_un: Some(clean.iter().map(|f| 0.03 * f + 0.005).collect()),
        w_um: depths,
        force_un: force,
    };
    let mut g = c.benchmark_group("fit pressure");
    g.sample_size(20);
    g.bench_function(format!("cached grid ({preset}) read + fit p"), |b| {
        b.iter(|| {
            let (grid, cached) =
                grid::load_or_build(&scene, &spec, &dir, &mut |_| Control::Continue).unwrap();
            assert!(cached);
            fit_pressure(&data, &grid, &FitOptions::default()).unwrap()
        })
    });
    let (grid, _) = grid::load_or_build(&scene, &spec, &dir, &mut |_| Control::Continue).unwrap();
    g.bench_function("fit p (grid in memory)", |b| {
        b.iter(|| fit_pressure(&data, &grid, &FitOptions::default()).unwrap())
    });
    let pe = FitOptions {
        free: FreeParams::PE,
        ..FitOptions::default()
    };
    g.bench_function("fit p and E (grid in memory)", |b| {
        b.iter(|| fit_pressure(&data, &grid, &pe).unwrap())
    });
    g.finish();
}

/// The channel fit of issue 15's target (< 60 s on 2 cores): the demo session's 10-sweep
/// step family, 8 realizations fitted one at a time, the 5 default free parameters, from
/// the paper's means; the demo scene's library from the user's cache directory (built first if
/// absent). Ten samples of one whole fit: a few minutes.
fn fit_channels(c: &mut Criterion) {
    use std::sync::Arc;
    use wormtouch::analysis::Exclusions;
    use wormtouch::fit::channels::{ChannelFitOptions, FitData, FitProgress};
    use wormtouch::sources::SeriesAddress;

    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/demo.mcap");
    let scene = wormtouch::demo::demo_scene();
    let (rec, rig) =
        wormtouch::stimulus::read_recording(&path, None, None, &scene.rig).expect("demo");
    let exclusions = Exclusions::load_for(&rec, &path).expect("exclusions");
    let data = FitData::from_recording(
        &rec,
        "demo",
        &[SeriesAddress { cell: 1, series: 1 }],
        &rig,
        &exclusions,
    )
    .expect("fit data");
    let w_max = data.library_depth_um();
    let (library, _) = wormtouch::mechanics::load_or_build(
        &scene.mechanics,
        w_max,
        &cache::cache_dir(None),
        &mut |_| Control::Continue,
    )
    .expect("library");
    let library = Arc::new(library);
    let options = ChannelFitOptions {
        ensemble: wormtouch::channels::EnsembleOptions {
            max_depth_um: Some(w_max),
            ..ChannelFitOptions::fit_ensemble()
        },
        ..ChannelFitOptions::default()
    };
    let mut g = c.benchmark_group("fit channels");
    g.sample_size(10);
    g.bench_function("demo steps, 10 sweeps, 8 realizations, 5 free", |b| {
        b.iter(|| {
            wormtouch::fit::channels::fit_channels(
                &scene,
                &library,
                &data,
                &options,
                &FitProgress::default(),
            )
            .unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, fit, fit_channels);
criterion_main!(benches);
