//! Channel throughput: ns per channel-step on one thread, and the real-time factor
//! (seconds of 10 kHz stimulus per second of wall time) with 1, 16 and 64 realizations,
//! for the exact default and the fast settings ([`EnsembleOptions::fast`]).
//!
//! `cargo bench --bench channels`. Uses the analytic dimple library so it does not need
//! the finite-element mechanics; `wormtouch bench channels` runs the same on the default
//! scene's library and also measures the fast settings' error.

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use wormtouch::channels::EnsembleOptions;
use wormtouch::channels::synthetic::Dimple;
use wormtouch::predict::speed::{bench_step, throughput};
use wormtouch::predict::{PredictOptions, predict_sweep};
use wormtouch::scene::Scene;

fn bench(c: &mut Criterion) {
    let lib = Arc::new(Dimple::default().library(10.0, 21));
    let w = bench_step();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut group = c.benchmark_group("channels");
    group.sample_size(10);
    for (label, ensemble) in [
        ("exact", EnsembleOptions::default()),
        ("fast", EnsembleOptions::fast()),
    ] {
        let options = PredictOptions {
            ensemble,
            variance: false,
        };
        for realizations in [1usize, 16, 64] {
            let mut scene = Scene::default();
            scene.channels.realizations = realizations;
            for t in [1, threads] {
                let r = throughput(label, &scene, lib.clone(), &w, 10_000.0, &options, t)
                    .expect("predict");
                eprintln!(
                    "{label} {realizations:>3} realizations, {t} threads: {:.2} ns CPU/channel-step \
                     ({:.2} per stepped), RTF {:.2} wall, {:.2} CPU-bound on {t} cores",
                    r.ns_per_channel_step, r.ns_per_reached_step, r.rtf_wall, r.rtf_cpu
                );
            }
            group.bench_function(format!("{label}/{realizations}"), |b| {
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
