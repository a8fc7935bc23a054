//! `wormtouch measure` on 100 copies of the TRN-rig Patchmaster fixture
//! (tests/data/heka/trn_rig_le.dat, 2 cells, 46 sweeps at 10 kHz): the whole command —
//! read, rig layout, stimulus detection, response measurement, QC, grouping, JSON — as a
//! user runs it, so the time per file includes process start spread over 100 files.
//!
//! Run: `cargo bench --bench measure` (criterion prints the time per file as the time per
//! element). Memory stays flat because files are read one at a time (docs/measure.md gives
//! the max RSS for 10 and 100 copies, from `/usr/bin/time -v`).

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};

const COPIES: usize = 100;

fn bench_measure(c: &mut Criterion) {
    let fixture = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/heka/trn_rig_le.dat"
    );
    let rig = concat!(env!("CARGO_MANIFEST_DIR"), "/rigs/goodman-lab.toml");
    let dir = tempfile::tempdir().expect("temporary directory");
    let files: Vec<std::path::PathBuf> = (0..COPIES)
        .map(|k| {
            let p = dir.path().join(format!("cell{k:03}.dat"));
            std::fs::copy(fixture, &p).unwrap_or_else(|e| panic!("{fixture}: {e}"));
            p
        })
        .collect();
    let mut group = c.benchmark_group("measure");
    group.sample_size(10);
    group.throughput(Throughput::Elements(COPIES as u64));
    group.bench_function("trn_rig_fixture_x100", |b| {
        b.iter(|| {
            let out = std::process::Command::new(env!("CARGO_BIN_EXE_wormtouch"))
                .arg("measure")
                .args(&files)
                .args(["--rig", rig, "--json"])
                .output()
                .expect("run wormtouch measure");
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            out.stdout.len()
        })
    });
    group.finish();
}

criterion_group!(benches, bench_measure);
criterion_main!(benches);
