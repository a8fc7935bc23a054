//! Channel throughput: ns per channel-step on one thread, and the real-time factor
//! (seconds of 10 kHz stimulus per second of wall time) with 1, 16 and 64 realizations.
//!
//! `cargo bench --bench channels`. Uses the analytic dimple library so it does not need
//! the finite-element mechanics (the per-step cost does not depend on where γ comes from).

use std::sync::Arc;
use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use wormtouch::channels::ChainMode;
use wormtouch::channels::synthetic::Dimple;
use wormtouch::predict::{PredictOptions, predict_sweep};
use wormtouch::scene::Scene;

/// A 10 µm step, 0.5 ms raised-cosine edges, held 250 ms, 500 ms in all at 10 kHz.
fn stimulus() -> Vec<f64> {
    (0..5000)
        .map(|i| {
            let edge = |t: f64| {
                let u = (t / 5.0).clamp(0.0, 1.0);
                0.5 - 0.5 * (std::f64::consts::PI * u).cos()
            };
            10.0 * (edge(i as f64 - 20.0) - edge(i as f64 - 2520.0))
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let lib = Arc::new(Dimple::default().library(10.0, 21));
    let w = stimulus();
    let mut group = c.benchmark_group("channels");
    group.sample_size(10);
    for mode in [ChainMode::Exact, ChainMode::Tabulated] {
        for realizations in [1usize, 16, 64] {
            let mut scene = Scene::default();
            scene.channels.realizations = realizations;
            let mut options = PredictOptions::default();
            options.ensemble.chain_mode = mode;
            // Throughput line printed once per configuration.
            let t = Instant::now();
            let p = predict_sweep(&scene, lib.clone(), &w, 10_000.0, &options).expect("predict");
            let wall = t.elapsed().as_secs_f64();
            eprintln!(
                "{mode:?} {realizations:>3} realizations: {:.1} channels reached, {} channel-steps, RTF {:.2}",
                p.reached_channels,
                p.channel_steps,
                0.5 / wall
            );
            group.bench_function(format!("{mode:?}/{realizations}"), |b| {
                b.iter(|| {
                    predict_sweep(&scene, lib.clone(), &w, 10_000.0, &options).expect("predict")
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
