//! Reader benchmarks: MCAP session decode throughput (samples/s), and the time to open a
//! 100 MB session and seek to its middle through the chunk index.
//!
//! `cargo bench --bench readers`. The sessions are generated in a temporary directory.

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use wormtouch::rig::RigSettings;
use wormtouch::sources::TraceKind;
use wormtouch::sources::mcap_session::{
    IndexedSession, SessionCompression, SessionInfo, SessionWriter, SweepMark, read_session,
};

const DT_NS: u64 = 100_000; // 10 kHz
const BLOCK: usize = 1000; // 100 ms per block

/// Writes `seconds` of a 4-trace 10 kHz session (one sweep per second); returns samples.
fn write_session(path: &Path, seconds: u64, compression: SessionCompression) -> u64 {
    let mut info = SessionInfo::for_rig(&RigSettings::default());
    info.compression = compression;
    let mut w = SessionWriter::create(path, &info).expect("create");
    let mut x = 0x2545_F491_4F6C_DD1Du64;
    let mut samples = vec![0.0; BLOCK];
    let mut t = 0u64;
    let per_s = 1_000_000_000 / (BLOCK as u64 * DT_NS);
    for b in 0..seconds * per_s {
        if b % per_s == 0 {
            let sweep = (b / per_s) as u32;
            w.mark_sweep(&SweepMark {
                group: 0,
                series: 0,
                sweep,
                label: format!("sweep {}", sweep + 1),
                start_ns: t,
                end_ns: 0,
            })
            .expect("mark");
        }
        for kind in [
            TraceKind::Command,
            TraceKind::Photodiode,
            TraceKind::Current,
            TraceKind::Voltage,
        ] {
            for v in samples.iter_mut() {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                *v = (x >> 11) as f64 * 1e-16;
            }
            w.write_block(kind, t, DT_NS, &samples).expect("block");
        }
        t += BLOCK as u64 * DT_NS;
    }
    w.finish().expect("finish").samples
}

fn decode(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut group = c.benchmark_group("mcap_decode");
    group.sample_size(10);
    for (name, compression) in [
        ("uncompressed", SessionCompression::None),
        ("zstd", SessionCompression::Zstd),
    ] {
        let path = dir.path().join(format!("{name}.mcap"));
        let samples = write_session(&path, 60, compression);
        group.throughput(Throughput::Elements(samples));
        group.bench_function(format!("read_session_{name}_{samples}_samples"), |b| {
            b.iter(|| black_box(read_session(&path).expect("read")))
        });
    }
    group.finish();
}

fn seek(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("big.mcap");
    // 4 traces × 10 kHz × 8 bytes = 320 kB/s: 330 s is just over 100 MB uncompressed.
    write_session(&path, 330, SessionCompression::None);
    let bytes = std::fs::metadata(&path).expect("stat").len();
    eprintln!("seek bench file: {bytes} bytes");
    let mid = 165_000_000_000u64;
    let mut group = c.benchmark_group("mcap_seek");
    group.sample_size(20);
    group.bench_function(format!("open_and_seek_middle_{}MB", bytes >> 20), |b| {
        b.iter(|| {
            let mut s = IndexedSession::open(&path).expect("open");
            let blocks = s.read_range(mid, mid + 100_000_000).expect("seek");
            assert_eq!(blocks.len(), 4);
            black_box(blocks)
        })
    });
    group.finish();
}

criterion_group! {
    name = benches;
    // No plots: plotters has no system fonts here (ab_glyph only).
    config = Criterion::default().without_plots();
    targets = decode, seek
}
criterion_main!(benches);
