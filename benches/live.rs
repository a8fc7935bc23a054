//! Live-path benchmarks: serial stream decoding throughput, and the prediction's cost per
//! 10 ms block at 10 kHz with 1, 16 and 64 realizations (the compute part of the live lag:
//! a block must be predicted in under 10 ms to keep up in real time).
//!
//! `cargo bench --bench live`. The end-to-end lag over a pseudo-terminal is measured by
//! the ignored test `long_run_drops_nothing` (see docs/live.md).

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::hint::black_box;
use std::sync::Arc;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use wormtouch::channels::synthetic::Dimple;
use wormtouch::predict::{PredictOptions, Predictor};
use wormtouch::scene::Scene;
use wormtouch::sources::serial::{SimConfig, Simulator, StreamDecoder};

/// Ten seconds of a two-channel 10 kHz stream in 100-sample packets.
fn capture() -> Vec<u8> {
    let mut sim = Simulator::new(SimConfig::default()).expect("sim");
    let mut out = Vec::new();
    let cmd: Vec<f64> = (0..100_000)
        .map(|i| ((i / 2500) % 2) as f64 * 2.09)
        .collect();
    sim.push_samples(&cmd, &cmd, &mut out);
    out
}

fn decode(c: &mut Criterion) {
    let bytes = capture();
    let mut group = c.benchmark_group("serial_decode");
    group.throughput(Throughput::Bytes(bytes.len() as u64));
    group.bench_function("10s_10kHz_2ch", |b| {
        b.iter(|| {
            let mut dec = StreamDecoder::new();
            let mut events = Vec::new();
            for chunk in bytes.chunks(4096) {
                dec.feed(chunk, &mut events);
                events.clear();
            }
            black_box(dec.stats().samples)
        })
    });
    group.finish();
}

/// Depth of sample `i` of a 1 s cycle: rest, 0.5 s at 5 µm, rest.
fn depth_um(i: u64) -> f64 {
    if (2500..7500).contains(&(i % 10_000)) {
        5.0
    } else {
        0.0
    }
}

fn predict(c: &mut Criterion) {
    let scene = Scene::default();
    let library = Arc::new(Dimple::default().library(12.0, 49));
    let mut group = c.benchmark_group("predict_10ms_block");
    group.sample_size(10);
    for realizations in [1usize, 16, 64] {
        // What `wormtouch live` runs: the fast settings.
        let mut options = PredictOptions {
            ensemble: wormtouch::channels::EnsembleOptions::fast(),
            ..PredictOptions::default()
        };
        options.ensemble.realizations = Some(realizations);
        options.ensemble.max_depth_um = Some(12.0);
        let mut p = Predictor::new(&scene, library.clone(), 10_000.0, options).expect("predictor");
        let mut i = 0u64;
        let mut block = vec![0.0; 100];
        group.throughput(Throughput::Elements(100));
        group.bench_function(format!("{realizations}_realizations"), |b| {
            b.iter(|| {
                for v in block.iter_mut() {
                    *v = depth_um(i);
                    i += 1;
                }
                black_box(p.push(&block).current_mean_pa[99])
            })
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    // No plots: plotters has no system fonts here.
    config = Criterion::default().without_plots();
    targets = decode, predict
}
criterion_main!(benches);
