//! Write → read round trips: samples, intervals, times and metadata identical.

use std::collections::BTreeMap;

use wormtouch::rig::RigSettings;
use wormtouch::sources::mcap_session::{
    CellInfo, IndexedSession, SeriesInfo, SessionAttachment, SessionCompression, SessionInfo,
    SessionWriter, SweepMark, read_session, rig_from_map, write_recording,
};
use wormtouch::sources::{Recording, SourceFormat, TraceKind, open_recording};

use crate::common::{awkward, rich_recording};

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

fn assert_same(read: &Recording, original: &Recording) {
    assert_eq!(read.format, SourceFormat::Mcap);
    assert!(read.warnings.is_empty(), "{:?}", read.warnings);
    assert_eq!(read.metadata, original.metadata);
    assert_eq!(read.groups.len(), original.groups.len());
    for (rg, og) in read.groups.iter().zip(&original.groups) {
        assert_eq!(rg.label, og.label);
        assert_eq!(rg.series.len(), og.series.len());
        for (rs, os) in rg.series.iter().zip(&og.series) {
            assert_eq!(rs.label, os.label);
            assert_eq!(rs.amplifier, os.amplifier);
            assert_eq!(rs.metadata, os.metadata);
            assert_eq!(rs.sweeps.len(), os.sweeps.len());
            for (rw, ow) in rs.sweeps.iter().zip(&os.sweeps) {
                assert_eq!(rw.label, ow.label);
                assert_eq!(rw.start_s.to_bits(), ow.start_s.to_bits(), "{}", rw.label);
                assert_eq!(rw.traces.len(), ow.traces.len());
                for (rt, ot) in rw.traces.iter().zip(&ow.traces) {
                    assert_eq!(
                        (&rt.label, &rt.unit, rt.kind),
                        (&ot.label, &ot.unit, ot.kind)
                    );
                    assert_eq!(
                        rt.sample_interval_s.to_bits(),
                        ot.sample_interval_s.to_bits()
                    );
                    assert_eq!(rt.t0_s.to_bits(), ot.t0_s.to_bits(), "{} t0", rt.label);
                    assert!(same_bits(&rt.samples, &ot.samples), "{} samples", rt.label);
                }
            }
        }
    }
}

#[test]
fn recording_round_trips_bit_exact_compressed_and_not() {
    let original = rich_recording();
    let dir = tempfile::tempdir().unwrap();
    for compression in [SessionCompression::Zstd, SessionCompression::None] {
        let path = dir.path().join(format!("rt-{compression:?}.mcap"));
        let scene = SessionAttachment::toml("scene.toml", "[mechanics]\npressure_kpa = 40.0\n");
        let summary = write_recording(&path, &original, &[scene], compression).unwrap();
        assert_eq!(summary.sweeps, 12);
        let expected_samples: u64 = original
            .groups
            .iter()
            .flat_map(|g| &g.series)
            .flat_map(|s| &s.sweeps)
            .flat_map(|w| &w.traces)
            .map(|t| t.samples.len() as u64)
            .sum();
        assert_eq!(summary.samples, expected_samples);
        let read = open_recording(&path).unwrap();
        assert_same(&read, &original);
        // The rig record reads back as settings.
        let rig_map: BTreeMap<String, String> = read
            .metadata
            .iter()
            .filter_map(|(k, v)| k.strip_prefix("rig.").map(|k| (k.to_string(), v.clone())))
            .collect();
        let rig = rig_from_map(&rig_map).unwrap();
        assert_eq!(rig.volts_per_um, 0.418);
    }
}

#[test]
fn overlapping_sweeps_are_refused_with_both_named() {
    let mut rec = rich_recording();
    rec.groups[0].series[0].sweeps[1].start_s = 0.1;
    let dir = tempfile::tempdir().unwrap();
    let err = write_recording(
        &dir.path().join("x.mcap"),
        &rec,
        &[],
        SessionCompression::Zstd,
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("group 1, series 1, sweep 2") && err.contains("sweep 1 ends"),
        "{err}"
    );
}

fn live_info() -> SessionInfo {
    let mut info = SessionInfo::for_rig(&RigSettings::default());
    info.metadata.insert("synthetic".into(), "true".into());
    info.cells.push(CellInfo {
        group: 0,
        label: "cell A".into(),
        worm: Some("TU2769".into()),
        neuron: Some("PLM".into()),
        series_resistance_mohm: Some(180.0),
        capacitance_pf: Some(1.1),
        holding_mv: Some(-60.0),
        synthetic: true,
        extra: BTreeMap::new(),
    });
    info.series.push(SeriesInfo {
        group: 0,
        series: 0,
        label: "live".into(),
        protocol: Some("protocol/live.toml".into()),
        ..Default::default()
    });
    info.attachments.push(SessionAttachment::toml(
        "protocol/live.toml",
        "name = \"live\"\n",
    ));
    info
}

/// The live recorder's pattern: blocks as they arrive, a sweep marker each second.
fn stream(writer: &mut SessionWriter, seconds: u64, block: usize) -> Vec<f64> {
    let dt_ns = 100_000; // 10 kHz
    let mut all = Vec::new();
    let per_s = 1_000_000_000 / dt_ns as usize;
    let mut t = 0u64;
    let mut i = 0usize;
    while t < seconds * 1_000_000_000 {
        if i.is_multiple_of(per_s) {
            writer
                .mark_sweep(&SweepMark {
                    group: 0,
                    series: 0,
                    sweep: (i / per_s) as u32,
                    label: format!("sweep {}", i / per_s + 1),
                    start_ns: t,
                    end_ns: 0,
                })
                .unwrap();
        }
        let samples = awkward(block, i as u64);
        for kind in [TraceKind::Command, TraceKind::Current] {
            writer.write_block(kind, t, dt_ns, &samples).unwrap();
        }
        all.extend_from_slice(&samples);
        i += block;
        t += block as u64 * dt_ns;
    }
    all
}

#[test]
fn streaming_writer_round_trip_and_cell_metadata() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("live.mcap");
    let mut w = SessionWriter::create(&path, &live_info()).unwrap();
    let all = stream(&mut w, 3, 500);
    let summary = w.finish().unwrap();
    assert!(
        summary.chunks >= 3,
        "a chunk per second of device time: {summary:?}"
    );
    let rec = read_session(&path).unwrap();
    assert!(rec.warnings.is_empty(), "{:?}", rec.warnings);
    let series = &rec.groups[0].series[0];
    assert_eq!(rec.groups[0].label, "cell A");
    assert_eq!(series.amplifier.series_resistance_mohm, Some(180.0));
    assert_eq!(series.amplifier.c_slow_pf, Some(1.1));
    assert_eq!(series.metadata["cell.neuron"], "PLM");
    assert_eq!(series.metadata["cell.synthetic"], "true");
    assert_eq!(series.metadata["protocol"], "protocol/live.toml");
    assert_eq!(series.sweeps.len(), 3);
    let joined: Vec<f64> = series
        .sweeps
        .iter()
        .flat_map(|s| s.trace(TraceKind::Current).unwrap().samples.clone())
        .collect();
    assert!(same_bits(&joined, &all));
    assert_eq!(series.sweeps[2].start_s, 2.0);
}

#[test]
fn killed_writer_leaves_everything_up_to_the_last_flush() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("killed.mcap");
    let mut w = SessionWriter::create(&path, &live_info()).unwrap();
    let all = stream(&mut w, 2, 250);
    w.flush().unwrap();
    let flushed_len = std::fs::metadata(&path).unwrap().len();
    // More data after the flush, then "SIGKILL": the bytes on disk are what a kill leaves.
    let _ = stream(&mut w, 1, 100);
    let on_disk = std::fs::read(&path).unwrap();
    std::mem::forget(w); // never finishes, like a killed process
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &on_disk).unwrap();
    let rec = read_session(&cut).unwrap();
    assert_eq!(rec.warnings.len(), 1, "{:?}", rec.warnings);
    assert!(rec.warnings[0].contains("cut off"), "{}", rec.warnings[0]);
    let got: Vec<f64> = rec.groups[0].series[0]
        .sweeps
        .iter()
        .flat_map(|s| s.trace(TraceKind::Current).unwrap().samples.clone())
        .collect();
    assert!(
        got.len() >= all.len(),
        "recovered {} of {} flushed samples",
        got.len(),
        all.len()
    );
    assert!(same_bits(&got[..all.len()], &all));
    // Cutting exactly at the flush point loses nothing flushed either.
    std::fs::write(&cut, &on_disk[..flushed_len as usize]).unwrap();
    let rec = read_session(&cut).unwrap();
    let n: usize = rec.groups[0].series[0]
        .sweeps
        .iter()
        .map(|s| s.trace(TraceKind::Current).unwrap().samples.len())
        .sum();
    assert_eq!(n, all.len());
}

#[test]
fn indexed_seek_returns_the_blocks_of_the_window() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("seek.mcap");
    let mut w = SessionWriter::create(&path, &live_info()).unwrap();
    let all = stream(&mut w, 4, 1000);
    w.finish().unwrap();
    let mut s = IndexedSession::open(&path).unwrap();
    assert!(s.is_indexed());
    assert_eq!(s.time_range_ns(), Some((0, 3_900_000_000)));
    let current = s
        .traces()
        .iter()
        .position(|t| t.spec.kind == TraceKind::Current)
        .unwrap();
    let blocks = s.read_range(2_000_000_000, 2_200_000_000).unwrap();
    let cur: Vec<_> = blocks.iter().filter(|(i, _)| *i == current).collect();
    assert_eq!(cur.len(), 2);
    assert_eq!(cur[0].1.t0_ns, 2_000_000_000);
    assert!(same_bits(&cur[0].1.samples, &all[20_000..21_000]));
    assert_eq!(s.sweep_marks().unwrap().len(), 4);
    // The same window from a copy without its summary (linear fallback).
    let bytes = std::fs::read(&path).unwrap();
    let footer_start = bytes.len() - 8 - 29;
    std::fs::write(&path, &bytes[..footer_start - 100]).unwrap();
    let mut s = IndexedSession::open(&path).unwrap();
    assert!(!s.is_indexed());
    let again = s.read_range(2_000_000_000, 2_200_000_000).unwrap();
    let cur2: Vec<_> = again
        .iter()
        .filter(|(i, _)| s.traces()[*i].spec.kind == TraceKind::Current)
        .collect();
    assert_eq!(cur2.len(), 2);
    assert!(same_bits(&cur2[0].1.samples, &all[20_000..21_000]));
}

/// Power lost at any instant of the last flushes: the file cut at every byte offset of
/// its last flushed chunk keeps every sample of every flush that was complete on
/// disk at that offset (the file sizes the OS reported after each flush), bit for bit, and
/// never fails to open.
#[test]
fn cut_at_every_offset_of_the_last_flushes_keeps_every_earlier_flush() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("power-lost.mcap");
    let mut w = SessionWriter::create(&path, &live_info()).unwrap();
    w.mark_sweep(&SweepMark {
        group: 0,
        series: 0,
        sweep: 0,
        label: "sweep 1".into(),
        start_ns: 0,
        end_ns: 0,
    })
    .unwrap();
    let (dt_ns, block) = (100_000u64, 200usize);
    let mut all = Vec::new();
    // (file length after the flush, samples flushed by then)
    let mut flushed: Vec<(u64, usize)> = Vec::new();
    for k in 0..8 {
        let samples = awkward(block, k as u64 * block as u64);
        for kind in [TraceKind::Command, TraceKind::Current] {
            w.write_block(kind, k as u64 * block as u64 * dt_ns, dt_ns, &samples)
                .unwrap();
        }
        all.extend_from_slice(&samples);
        w.flush().unwrap();
        flushed.push((std::fs::metadata(&path).unwrap().len(), all.len()));
    }
    let bytes = std::fs::read(&path).unwrap();
    std::mem::forget(w); // never finished: the power went
    assert_eq!(bytes.len() as u64, flushed.last().unwrap().0);
    let from = flushed[flushed.len() - 2].0 as usize;
    let cut = dir.path().join("cut.mcap");
    let mut checked = 0;
    for offset in from..=bytes.len() {
        std::fs::write(&cut, &bytes[..offset]).unwrap();
        let rec = read_session(&cut)
            .unwrap_or_else(|e| panic!("cut at {offset} of {}: {e}", bytes.len()));
        let got: Vec<f64> = rec
            .all_series()
            .flat_map(|(_, s)| s.sweeps.iter())
            .filter_map(|s| s.trace(TraceKind::Current))
            .flat_map(|t| t.samples.iter().copied())
            .collect();
        let owed = flushed
            .iter()
            .filter(|(len, _)| *len as usize <= offset)
            .map(|(_, n)| *n)
            .max()
            .unwrap_or(0);
        assert!(
            got.len() >= owed && got.len() <= all.len(),
            "cut at {offset}: {} samples, {owed} flushed before it",
            got.len()
        );
        assert!(same_bits(&got, &all[..got.len()]), "cut at {offset}");
        checked += 1;
    }
    eprintln!("{checked} cut offsets checked");
    assert!(checked > 500, "{checked} offsets");
}
