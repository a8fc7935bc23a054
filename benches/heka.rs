//! Decode throughput of the Patchmaster reader, samples per second, on the real bundles of
//! `tests/data/heka/` (whole bundle: header, trees, samples, stimulus rebuild).
//!
//! Run: `cargo bench --bench heka` (criterion prints time per bundle and Melem/s).

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use wormtouch::sources::heka::{self, HekaOptions};

fn bench_decode(c: &mut Criterion) {
    let dir = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data"));
    let mut group = c.benchmark_group("heka_decode");
    for name in [
        "load-heka-python__1",
        "patchview__test_singleFP",
        "patchview__190604s1c7r1",
    ] {
        let path = dir.join(format!("heka/{name}.dat"));
        let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let rec = heka::read_bundle(&bytes, name, &HekaOptions::default())
            .unwrap_or_else(|e| panic!("{e}"));
        let samples: usize = rec
            .all_series()
            .flat_map(|(_, s)| s.sweeps.iter())
            .flat_map(|w| w.traces.iter())
            .map(|t| t.samples.len())
            .sum();
        group.throughput(Throughput::Elements(samples as u64));
        group.bench_function(name, |b| {
            b.iter(|| {
                heka::read_bundle(std::hint::black_box(&bytes), name, &HekaOptions::default())
                    .map(|r| r.groups.len())
            })
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    // No plots: criterion's SVG plotting needs system fonts this machine lacks.
    config = Criterion::default().without_plots();
    targets = bench_decode
}
criterion_main!(benches);
