//! The Patchmaster reader on the real bundles in `tests/data/heka/`, checked against
//! an independent reader (pyheka 1.0.1, values in `heka/pyheka_expected.rs`), against the
//! recorded command, on a big-endian copy, and on broken input; and the TRN-rig fixture of
//! `tests/data/heka/trn_rig_*.dat` (written by `support/heka_writer.rs`), read back in both
//! byte orders, checked against its truth and cross-read by pyheka (`py/heka_cross.py`).

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "support/heka_writer.rs"]
mod heka_writer;

#[path = "support/python.rs"]
mod python;
#[path = "heka/trn_fixture.rs"]
mod trn_fixture;

#[path = "heka/pyheka_expected.rs"]
#[allow(dead_code, missing_docs)]
mod pyheka_expected;

use std::path::PathBuf;

use wormtouch::sources::heka::{self, HekaOptions};
use wormtouch::sources::{Recording, TraceKind};

/// A file of `tests/data/` (see its README for sources and licences). A missing file fails
/// the test, it never skips it.
fn data(rel: &str) -> PathBuf {
    let path = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data")).join(rel);
    assert!(path.exists(), "sample file missing: {}", path.display());
    path
}

fn sample_bytes(name: &str) -> Vec<u8> {
    let path = data(&format!("heka/{name}.dat"));
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn read(name: &str) -> Recording {
    heka::read_bundle(&sample_bytes(name), name, &HekaOptions::default())
        .unwrap_or_else(|e| panic!("{e}"))
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()) + f64::MIN_POSITIVE
}

#[test]
fn every_trace_matches_pyheka() {
    for expected in pyheka_expected::FILES {
        let rec = read(expected.file);
        let sizes: Vec<String> = expected.level_sizes.iter().map(|s| s.to_string()).collect();
        assert_eq!(
            rec.metadata["pul_level_sizes"],
            sizes.join(","),
            "{}",
            expected.file
        );
        let version = if expected.format == "v9" { "9" } else { "1000" };
        assert_eq!(rec.metadata["pul_version"], version, "{}", expected.file);
        let series: Vec<_> = rec.all_series().map(|(_, s)| s).collect();
        let labels: Vec<&str> = series.iter().map(|s| s.label.as_str()).collect();
        assert_eq!(labels, expected.series_labels, "{}", expected.file);
        let counts: Vec<usize> = series.iter().map(|s| s.sweeps.len()).collect();
        assert_eq!(counts, expected.sweeps_per_series, "{}", expected.file);
        let total_traces: usize = series
            .iter()
            .flat_map(|s| s.sweeps.iter())
            .map(|w| w.traces.len())
            .sum();
        assert_eq!(total_traces, expected.traces.len(), "{}", expected.file);

        for e in expected.traces {
            let s = &rec.groups[e.group].series[e.series];
            let t = &s.sweeps[e.sweep].traces[e.trace];
            let at = format!(
                "{} g{} s{} w{} t{}",
                expected.file, e.group, e.series, e.sweep, e.trace
            );
            assert_eq!(t.label, e.label, "{at}");
            assert_eq!(t.unit, e.unit, "{at}");
            assert_eq!(t.samples.len(), e.points, "{at}");
            assert_eq!(t.sample_interval_s, e.x_interval_s, "{at}");
            // raw × scaler in f64 on both sides: bit-identical.
            assert_eq!(&t.samples[..3], &e.first[..], "{at}");
            assert_eq!(*t.samples.last().unwrap(), e.last, "{at}");
            let sum: f64 = t.samples.iter().sum();
            assert!(close(sum, e.sum, 1e-9), "{at}: sum {sum} vs {}", e.sum);

            if e.sweep == 0 && e.trace == 0 {
                let amp = &s.amplifier;
                let rs = amp.series_resistance_mohm.expect("Rs");
                assert!(close(rs, 1e-6 / e.g_series_s, 1e-12), "{at}: Rs {rs}");
                let cslow = amp.c_slow_pf.expect("C-slow");
                let expect_cslow = if e.amp_c_slow_f > 0.0 {
                    e.amp_c_slow_f
                } else {
                    e.c_slow_f
                };
                assert!(
                    close(cslow, expect_cslow * 1e12, 1e-12),
                    "{at}: C-slow {cslow}"
                );
                if s.metadata["clamp_mode"] == "current-clamp" {
                    assert_eq!(amp.holding_mv, None, "{at}");
                    let i: f64 = s.metadata["holding_current_pa"].parse().unwrap();
                    assert!(
                        close(i, e.amp_cc_i_hold_a * 1e12, 1e-12),
                        "{at}: I-hold {i}"
                    );
                } else {
                    let v = amp.holding_mv.expect("holding");
                    assert!(close(v, e.amp_v_hold_v * 1e3, 1e-12), "{at}: V-hold {v}");
                }
            }
            if let Some(rs) = s
                .metadata
                .get(&format!("trace.{}.series_resistance_mohm", e.label))
            {
                let rs: f64 = rs.parse().unwrap();
                assert!(
                    close(rs, 1e-6 / e.g_series_s, 1e-12),
                    "{at}: per-trace Rs {rs}"
                );
            }
        }
    }
}

#[test]
fn published_observations_hold() {
    // heka-format.md §1.7 (observed): 190604s1c7r1, amplifier 1: 1/GSeries = 56.67 MΩ,
    // RsValue = 45.34 MΩ (the compensated part, 80 %).
    let rec = read("patchview__190604s1c7r1");
    let s = &rec.groups[0].series[0];
    let rs = s.amplifier.series_resistance_mohm.unwrap();
    assert!((rs - 56.67).abs() < 0.01, "{rs}");
    let comp: f64 = s.metadata["rs_value_mohm"].parse().unwrap();
    assert!((comp - 45.34).abs() < 0.01, "{comp}");
    assert_eq!(s.sweeps[0].traces.len(), 8);
    assert_eq!(rec.metadata["amplifier"], "EPC10_USB");
    // Σ stored segment durations / interval = TrDataPoints (395 ms / 50 µs = 7900).
    let rec = read("load-heka-python__1");
    assert_eq!(
        rec.groups[0].series[0].sweeps[0].traces[0].samples.len(),
        7900
    );
    let kinds: Vec<TraceKind> = rec.groups[0].series[0].sweeps[0]
        .traces
        .iter()
        .map(|t| t.kind)
        .collect();
    assert_eq!(kinds, vec![TraceKind::Current, TraceKind::Voltage]);
}

/// The amplifier command of the voltage-clamp file, rebuilt from the `.pgf` with its
/// per-sweep increments, against the V-mon trace the amplifier recorded: the median of
/// V-mon over each level's plateau must equal the rebuilt level within 0.5 mV + 1 %
/// (measured: at most 0.84 mV at −173 mV, a 0.5 % gain). The edges are left out: in this
/// file V-mon's onset lags the pgf timing by 52 samples (2.6 ms) and the last 10 ms ring.
#[test]
fn rebuilt_amplifier_command_matches_recorded_vmon() {
    let bytes = sample_bytes("load-heka-python__1");
    let rec = read("load-heka-python__1");
    let stims = heka::stimulations(&bytes, "load-heka-python__1").unwrap();
    assert_eq!(stims.len(), 4);
    let median = |x: &[f64]| {
        let mut v = x.to_vec();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let mut worst = 0.0f64;
    for (si, series) in rec.groups[0].series.iter().enumerate().take(3) {
        for (k, sweep) in series.sweeps.iter().enumerate() {
            let vmon = &sweep.traces[1];
            assert_eq!(vmon.label, "V-mon");
            let cmd = stims[si].rebuild(0, k, vmon.sample_interval_s).unwrap();
            assert_eq!(cmd.len(), vmon.samples.len());
            // The step level of this sweep: 27 mV − 20 mV per sweep (pyheka: seVoltage
            // 0.027, seDeltaVIncrement −0.02) over samples 200..7700, 0 V around it.
            let level = 0.027 - 0.02 * k as f64;
            assert!(cmd[199].abs() < 1e-15 && (cmd[200] - level).abs() < 1e-12);
            assert!((cmd[7699] - level).abs() < 1e-12 && cmd[7700].abs() < 1e-15);
            for (lo, hi) in [(20usize, 190usize), (300, 2650), (2750, 5150), (5250, 7650)] {
                let rebuilt = median(&cmd[lo..hi]);
                let recorded = median(&vmon.samples[lo..hi]);
                let err = (rebuilt - recorded).abs();
                assert!(
                    err <= 5e-4 + 0.01 * rebuilt.abs(),
                    "series {si} sweep {k} samples {lo}..{hi}: rebuilt {rebuilt} V, V-mon {recorded} V"
                );
                worst = worst.max(err);
            }
        }
    }
    assert!(worst > 0.0 && worst < 1e-3, "worst plateau error {worst} V");
}

#[test]
fn rebuilt_stimuli_skip_unstored_segments_and_apply_increments() {
    for name in [
        "load-heka-python__1",
        "patchview__test_singleFP",
        "patchview__190604s1c7r1",
    ] {
        let bytes = sample_bytes(name);
        let rec = read(name);
        let stims = heka::stimulations(&bytes, name).unwrap();
        for (i, (_, series)) in rec.all_series().enumerate() {
            for (k, sweep) in series.sweeps.iter().enumerate() {
                let t = &sweep.traces[0];
                let w = stims[i].rebuild(0, k, t.sample_interval_s).unwrap();
                assert_eq!(w.len(), t.samples.len(), "{name} series {i} sweep {k}");
            }
        }
    }
    // 190604s1c7r1 series 1: segments 4 and 5 (402 ms) are NoStore: 602 ms / 40 µs.
    let rec = read("patchview__190604s1c7r1");
    assert_eq!(
        rec.groups[0].series[0].sweeps[0].traces[0].samples.len(),
        15050
    );
    // test_singleFP: UseRelative, holding −0.8909…, segment 2 = −0.1 + 0.02·k (pyheka).
    let bytes = sample_bytes("patchview__test_singleFP");
    let stims = heka::stimulations(&bytes, "fp").unwrap();
    let holding = -0.8909489694417275;
    for k in [0usize, 1, 7, 49] {
        let w = stims[0].rebuild(0, k, 4e-5).unwrap();
        assert!((w[0] - holding).abs() < 1e-12);
        let level = holding - 0.1 + 0.02 * k as f64;
        assert!(
            (w[2500 + 100] - level).abs() < 1e-12,
            "sweep {k}: {}",
            w[2600]
        );
        assert!((w[24_999] - holding).abs() < 1e-12);
    }
}

#[test]
fn every_pgf_output_is_rebuilt_in_its_dac_unit() {
    // Channel 2 of the fast-app protocol drives an external device: 0 V, −4 V for 125 ms
    // from 135 ms, then 0 V (series 3: +4 V). Channel 1 is the amplifier's command.
    let rec = read("load-heka-python__1");
    for (si, volts) in [(0usize, -4.0), (2, 4.0)] {
        let sweep = &rec.groups[0].series[si].sweeps[3];
        let external: Vec<_> = sweep
            .rebuilt
            .iter()
            .filter(|o| !o.amplifier_command)
            .collect();
        assert_eq!(
            external.len(),
            1,
            "{:?}",
            sweep
                .rebuilt
                .iter()
                .map(|o| o.dac_channel)
                .collect::<Vec<_>>()
        );
        let out = external[0];
        assert_eq!(out.unit, "V");
        assert_eq!(out.position, 2);
        assert_eq!(out.samples.len(), 7900);
        let dt = 5e-5;
        for (i, v) in out.samples.iter().enumerate() {
            let t = i as f64 * dt;
            let expect = if (0.135..0.26).contains(&(t + 1e-9)) {
                volts
            } else {
                0.0
            };
            assert!((v - expect).abs() < 1e-12, "series {si} sample {i}: {v}");
        }
        assert!(
            sweep
                .rebuilt
                .iter()
                .any(|o| o.amplifier_command && o.position == 1)
        );
    }
    // With no rig profile naming a stimulator channel, none of them is a stimulus.
    let series = &rec.groups[0].series[0];
    let rig = wormtouch::stimulus::RecordingRig::plain(Default::default());
    let e = wormtouch::stimulus::sweep_stimulus(
        series,
        &series.sweeps[0],
        &rig,
        wormtouch::stimulus::Drive::Command,
        "load-heka-python__1.dat: cell 1 series 1 sweep 1",
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("no stimulus channel: a voltage-clamp series with no command trace"),
        "{e}"
    );
    assert!(e.contains("names no stimulator DA channel"), "{e}");
    // Current-clamp files drive only the amplifiers.
    let rec = read("patchview__test_singleFP");
    assert!(
        rec.groups[0].series[0].sweeps[0]
            .rebuilt
            .iter()
            .all(|o| o.amplifier_command)
    );
}

mod big_endian {
    //! A big-endian copy of a bundle, made here field by field from the layout of
    //! heka-format.md (every numeric field the reader uses, plus the tree structure and the
    //! samples), must read the same.
    use super::*;

    fn swap(buf: &mut [u8], at: usize, width: usize) {
        if at + width <= buf.len() {
            buf[at..at + width].reverse();
        }
    }

    fn rd_i32(buf: &[u8], at: usize) -> usize {
        i32::from_le_bytes(buf[at..at + 4].try_into().unwrap()) as usize
    }

    /// (offset, width) of the numeric fields per level, for each tree.
    const PUL: [&[(usize, usize)]; 5] = [
        &[(0, 4), (4, 4), (520, 8), (528, 4), (532, 4)],
        &[(0, 4), (116, 4), (120, 4), (128, 8), (136, 8)],
        &[
            (0, 4),
            (116, 4),
            (120, 4),
            (124, 4),
            (128, 4),
            (136, 8),
            (144, 8),
            // the amplifier state at 472
            (472 + 8, 8),
            (472 + 16, 8),
            (472 + 24, 8),
            (472 + 32, 8),
            (472 + 40, 8),
            (472 + 80, 8),
            (472 + 88, 8),
            (472 + 112, 8),
            (472 + 144, 8),
        ],
        &[
            (0, 4),
            (36, 4),
            (40, 4),
            (44, 4),
            (48, 8),
            (56, 8),
            (64, 8),
            (96, 8),
            (160, 8),
        ],
        &[
            (0, 4),
            (36, 4),
            (40, 4),
            (44, 4),
            (48, 4),
            (52, 4),
            (56, 4),
            (60, 4),
            (64, 2),
            (72, 8),
            (80, 8),
            (88, 8),
            (104, 8),
            (112, 8),
            (128, 8),
            (136, 8),
            (144, 8),
            (152, 8),
            (160, 8),
            (168, 8),
            (176, 8),
            (184, 8),
            (192, 8),
            (200, 8),
            (208, 8),
            (292, 4),
            (296, 4),
            (408, 8),
        ],
    ];
    const PGF: [&[(usize, usize)]; 4] = [
        &[(0, 4), (40, 4)],
        &[
            (100, 4),
            (104, 8),
            (112, 8),
            (120, 8),
            (144, 4),
            (148, 4),
            (152, 4),
        ],
        &[
            (0, 4),
            (4, 4),
            (8, 4),
            (20, 2),
            (28, 2),
            (48, 8),
            (56, 8),
            (76, 2),
            (96, 8),
            (104, 8),
        ],
        &[
            (0, 4),
            (8, 8),
            (16, 4),
            (20, 8),
            (28, 8),
            (36, 8),
            (44, 4),
            (48, 8),
            (56, 8),
        ],
    ];
    const AMP: [&[(usize, usize)]; 3] = [
        &[(0, 4)],
        &[(0, 4), (4, 4)],
        &[
            (0, 4),
            (4, 4),
            (112 + 32, 8),
            (112 + 40, 8),
            (112 + 80, 8),
            (112 + 88, 8),
            (112 + 112, 8),
            (112 + 144, 8),
        ],
    ];

    /// Swaps one tree in place (it is little-endian on entry); returns the trace records'
    /// absolute offsets when `traces_at_level` is given.
    fn swap_tree(
        buf: &mut [u8],
        start: usize,
        fields: &[&[(usize, usize)]],
        traces_at_level: Option<usize>,
    ) -> Vec<usize> {
        assert_eq!(&buf[start..start + 4], b"eerT");
        buf[start..start + 4].copy_from_slice(b"Tree");
        let levels = rd_i32(buf, start + 4);
        let sizes: Vec<usize> = (0..levels)
            .map(|l| rd_i32(buf, start + 8 + 4 * l))
            .collect();
        for l in 0..=levels {
            swap(buf, start + 4 + 4 * l, 4);
        }
        let mut traces = Vec::new();
        let mut pos = start + 8 + 4 * levels;
        // Iterative pre-order walk: a stack of children still to read per level.
        let mut stack: Vec<usize> = vec![1];
        while let Some(left) = stack.last_mut() {
            if *left == 0 {
                stack.pop();
                continue;
            }
            *left -= 1;
            let level = stack.len() - 1;
            let size = sizes[level];
            for &(off, width) in fields[level] {
                if off + width <= size {
                    swap(buf, pos + off, width);
                }
            }
            if traces_at_level == Some(level) {
                traces.push(pos);
            }
            pos += size;
            let n = rd_i32(buf, pos);
            swap(buf, pos, 4);
            pos += 4;
            stack.push(n);
        }
        traces
    }

    fn big_endian_copy(le: &[u8]) -> Vec<u8> {
        let mut buf = le.to_vec();
        assert_eq!(buf[52], 1, "little-endian sample expected");
        buf[52] = 0;
        let mut items = Vec::new();
        for slot in 0..12 {
            let base = 64 + 16 * slot;
            let ext = String::from_utf8_lossy(&le[base + 8..base + 16])
                .trim_end_matches('\0')
                .to_string();
            items.push((ext, rd_i32(le, base)));
            swap(&mut buf, base, 4);
            swap(&mut buf, base + 4, 4);
        }
        swap(&mut buf, 40, 8);
        swap(&mut buf, 48, 4);
        let find = |e: &str| items.iter().find(|(x, _)| x == e).map(|(_, s)| *s);
        let traces = swap_tree(&mut buf, find(".pul").unwrap(), &PUL, Some(4));
        if let Some(s) = find(".pgf") {
            swap_tree(&mut buf, s, &PGF, None);
        }
        if let Some(s) = find(".amp") {
            swap_tree(&mut buf, s, &AMP, None);
        }
        // Samples: int16 in every sample file; clear DataKind bit 0 (now big-endian).
        for t in traces {
            let data = rd_i32(le, t + 40);
            let points = rd_i32(le, t + 44);
            assert_eq!(le[t + 70], 0, "int16 samples expected");
            for k in 0..points {
                swap(&mut buf, data + 2 * k, 2);
            }
            // DataKind was swapped as a u16 with the record: bit 0 is now in the second byte.
            buf[t + 64 + 1] &= !1;
        }
        buf
    }

    #[test]
    fn big_endian_copies_read_the_same() {
        for name in [
            "load-heka-python__1",
            "patchview__test_singleFP",
            "patchview__190604s1c7r1",
        ] {
            let le = sample_bytes(name);
            let be = big_endian_copy(&le);
            assert_ne!(le, be);
            let a = heka::read_bundle(&le, name, &HekaOptions::default()).unwrap();
            let mut b = heka::read_bundle(&be, name, &HekaOptions::default())
                .unwrap_or_else(|e| panic!("big-endian copy: {e}"));
            assert_eq!(b.metadata["byte_order"], "big-endian");
            b.metadata
                .insert("byte_order".into(), "little-endian".into());
            assert_eq!(a, b, "{name}");
        }
    }
}

mod record_sizes {
    //! The `.pul` tree rewritten with the old record sizes of PatchMaster's earlier layouts
    //! (root 544, group 128, series 1120, sweep 160, trace 296: the sizes Stimfit,
    //! heka_reader and the lab's importer were written for) or with longer records (a
    //! future layout) must read the same: the reader uses the sizes stored in the file.
    use super::*;

    fn rd_i32(buf: &[u8], at: usize) -> usize {
        i32::from_le_bytes(buf[at..at + 4].try_into().unwrap()) as usize
    }

    /// Re-encodes the little-endian tree at `start` with each level's records cut or
    /// zero-padded to `new_sizes`.
    fn resize_tree(file: &[u8], start: usize, new_sizes: &[usize]) -> Vec<u8> {
        let levels = rd_i32(file, start + 4);
        assert_eq!(levels, new_sizes.len());
        let sizes: Vec<usize> = (0..levels)
            .map(|l| rd_i32(file, start + 8 + 4 * l))
            .collect();
        let mut out = Vec::new();
        out.extend_from_slice(b"eerT");
        out.extend_from_slice(&(levels as i32).to_le_bytes());
        for &n in new_sizes {
            out.extend_from_slice(&(n as i32).to_le_bytes());
        }
        let mut pos = start + 8 + 4 * levels;
        let mut stack: Vec<usize> = vec![1];
        while let Some(left) = stack.last_mut() {
            if *left == 0 {
                stack.pop();
                continue;
            }
            *left -= 1;
            let level = stack.len() - 1;
            let (old, new) = (sizes[level], new_sizes[level]);
            let keep = old.min(new);
            out.extend_from_slice(&file[pos..pos + keep]);
            out.resize(out.len() + (new - keep), 0);
            pos += old;
            let n = rd_i32(file, pos);
            out.extend_from_slice(&file[pos..pos + 4]);
            pos += 4;
            stack.push(n);
        }
        out
    }

    /// The bundle with its `.pul` replaced by `pul`, appended at the end.
    fn with_pul(file: &[u8], pul: &[u8]) -> Vec<u8> {
        let mut out = file.to_vec();
        let slot = (0..12)
            .find(|k| &file[64 + 16 * k + 8..64 + 16 * k + 12] == b".pul")
            .unwrap();
        let base = 64 + 16 * slot;
        out[base..base + 4].copy_from_slice(&(file.len() as i32).to_le_bytes());
        out[base + 4..base + 8].copy_from_slice(&(pul.len() as i32).to_le_bytes());
        out.extend_from_slice(pul);
        out
    }

    fn pul_start(file: &[u8]) -> usize {
        let slot = (0..12)
            .find(|k| &file[64 + 16 * k + 8..64 + 16 * k + 12] == b".pul")
            .unwrap();
        rd_i32(file, 64 + 16 * slot)
    }

    #[test]
    fn old_and_longer_record_sizes_read_the_same() {
        let name = "load-heka-python__1";
        let file = sample_bytes(name);
        let original = heka::read_bundle(&file, name, &HekaOptions::default()).unwrap();
        for sizes in [[544usize, 128, 1120, 160, 296], [700, 200, 1500, 400, 600]] {
            let pul = resize_tree(&file, pul_start(&file), &sizes);
            let bundle = with_pul(&file, &pul);
            let mut rec = heka::read_bundle(&bundle, name, &HekaOptions::default())
                .unwrap_or_else(|e| panic!("{sizes:?}: {e}"));
            let stored: Vec<String> = sizes.iter().map(|s| s.to_string()).collect();
            assert_eq!(rec.metadata["pul_level_sizes"], stored.join(","));
            rec.metadata.insert(
                "pul_level_sizes".into(),
                original.metadata["pul_level_sizes"].clone(),
            );
            assert_eq!(rec, original, "{sizes:?}");
        }
    }
}

/// Interleaved storage (DataFile_v9 §3.2): the two traces of one sweep of a real bundle
/// rewritten as alternating 200-byte blocks (TrInterleaveSize 200, TrInterleaveSkip 400)
/// read the same samples.
#[test]
fn interleaved_traces_read_the_same() {
    let name = "load-heka-python__1";
    let mut bytes = sample_bytes(name);
    let original = read(name);
    // First sweep's trace records (v9 layout: tree header 28, root 640+4, group 144+4,
    // series 1408+4, sweep 288+4; trace 424+4 each).
    let first = 1_243_056 + 28 + 644 + 148 + 1412 + 292;
    let second = first + 428;
    assert_eq!(&bytes[second + 4..second + 9], b"V-mon");
    let (a, b) = (256usize, 256 + 15_800);
    let (ia, ib) = (bytes[a..a + 15_800].to_vec(), bytes[b..b + 15_800].to_vec());
    for j in 0..79 {
        let dst = 256 + 400 * j;
        bytes[dst..dst + 200].copy_from_slice(&ia[200 * j..200 * (j + 1)]);
        bytes[dst + 200..dst + 400].copy_from_slice(&ib[200 * j..200 * (j + 1)]);
    }
    for (rec, data) in [(first, 256i32), (second, 456)] {
        bytes[rec + 40..rec + 44].copy_from_slice(&data.to_le_bytes());
        bytes[rec + 292..rec + 296].copy_from_slice(&200i32.to_le_bytes());
        bytes[rec + 296..rec + 300].copy_from_slice(&400i32.to_le_bytes());
    }
    let rec = heka::read_bundle(&bytes, name, &HekaOptions::default()).unwrap();
    assert_eq!(rec, original);
    // The contiguous reading of the rewritten bytes would differ: the test is not vacuous.
    bytes[first + 292..first + 296].copy_from_slice(&0i32.to_le_bytes());
    let wrong = heka::read_bundle(&bytes, name, &HekaOptions::default()).unwrap();
    assert_ne!(
        wrong.groups[0].series[0].sweeps[0].traces[0],
        original.groups[0].series[0].sweeps[0].traces[0]
    );
}

/// Every sample format: the first trace of a real bundle re-stored (appended at the end of
/// the file, `TrData` pointing there) as int32 and real32 with the same scaler, and as
/// real64 holding the scaled values with scaler 1, reads the same samples.
#[test]
fn every_sample_format_reads_the_same() {
    let name = "load-heka-python__1";
    let base = sample_bytes(name);
    let original = read(name);
    let expect = &original.groups[0].series[0].sweeps[0].traces[0];
    let trace = 1_243_056 + 28 + 644 + 148 + 1412 + 292;
    let raw: Vec<i16> = base[256..256 + 15_800]
        .chunks_exact(2)
        .map(|c| i16::from_le_bytes([c[0], c[1]]))
        .collect();
    let scaler = f64::from_le_bytes(base[trace + 72..trace + 80].try_into().unwrap());
    for format in [1u8, 2, 3] {
        let mut bytes = base.clone();
        let at = bytes.len() as i32;
        for &r in &raw {
            match format {
                1 => bytes.extend_from_slice(&i32::from(r).to_le_bytes()),
                2 => bytes.extend_from_slice(&f32::from(r).to_le_bytes()),
                _ => bytes.extend_from_slice(&(f64::from(r) * scaler).to_le_bytes()),
            }
        }
        bytes[trace + 40..trace + 44].copy_from_slice(&at.to_le_bytes());
        bytes[trace + 70] = format;
        if format == 3 {
            bytes[trace + 72..trace + 80].copy_from_slice(&1.0f64.to_le_bytes());
        }
        let rec = heka::read_bundle(&bytes, name, &HekaOptions::default()).unwrap();
        let got = &rec.groups[0].series[0].sweeps[0].traces[0];
        assert_eq!(got.samples.len(), 7900);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&got.samples), bits(&expect.samples), "format {format}");
    }
}

mod bad_input {
    use super::*;
    use rand::{RngExt, SeedableRng};

    fn try_read(bytes: &[u8]) -> Result<Recording, String> {
        heka::read_bundle(bytes, "bad.dat", &HekaOptions::default()).map_err(|e| e.to_string())
    }

    fn samples_total(rec: &Recording) -> usize {
        rec.all_series()
            .flat_map(|(_, s)| s.sweeps.iter())
            .flat_map(|w| w.traces.iter())
            .map(|t| t.samples.len())
            .sum()
    }

    #[test]
    fn empty_and_foreign_files() {
        let err = try_read(&[]).unwrap_err();
        assert!(err.contains("bad.dat: file is empty"), "{err}");
        let err = try_read(b"DAT1\0\0\0\0").unwrap_err();
        assert!(err.contains("\"DAT1\"") && err.contains("bundle"), "{err}");
        let err = try_read(b"\x89PNG\r\n\x1a\n").unwrap_err();
        assert!(err.contains("signature"), "{err}");
    }

    #[test]
    fn truncated_files_give_errors_that_say_where() {
        let full = sample_bytes("patchview__test_singleFP");
        let err = try_read(&full[..100]).unwrap_err();
        assert!(
            err.contains("bundle header") && err.contains("100 bytes remain"),
            "{err}"
        );
        for cut in (0..full.len()).step_by(full.len() / 97) {
            let result = try_read(&full[..cut]);
            assert!(result.is_err(), "cut at {cut} read as a whole file");
        }
        // Cut inside the .pul tree: the error names the tree.
        let err = try_read(&full[..2_500_256 + 10_000]).unwrap_err();
        assert!(err.contains(".pul") || err.contains("bundle item"), "{err}");
    }

    #[test]
    fn random_bytes_never_panic() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for len in [1usize, 3, 4, 255, 256, 257, 1000, 65_536] {
            for _ in 0..20 {
                let mut bytes: Vec<u8> = (0..len).map(|_| rng.random()).collect();
                if rng.random::<bool>() && len >= 4 {
                    bytes[..4].copy_from_slice(b"DAT2");
                }
                if let Ok(rec) = try_read(&bytes) {
                    assert!(samples_total(&rec) <= bytes.len());
                }
            }
        }
    }

    #[test]
    fn bit_flips_give_an_error_or_a_bounded_read() {
        let original = sample_bytes("load-heka-python__1");
        // Flip bits in the header and the trees (where a flip changes structure).
        let regions = [(0usize, 256usize), (1_243_056, 1_243_056 + 45_500 + 8_340)];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut errors = 0;
        for i in 0..400 {
            let (lo, hi) = regions[i % 2];
            let mut bytes = original.clone();
            for _ in 0..(1 + i % 3) {
                let at = rng.random_range(lo..hi);
                bytes[at] ^= 1 << rng.random_range(0..8);
            }
            match try_read(&bytes) {
                Ok(rec) => assert!(samples_total(&rec) <= bytes.len()),
                Err(e) => {
                    assert!(e.starts_with("bad.dat: "), "{e}");
                    errors += 1;
                }
            }
        }
        assert!(errors > 0);
    }

    #[test]
    fn a_damaged_pgf_is_a_partial_read() {
        let mut bytes = sample_bytes("load-heka-python__1");
        // The .pgf item starts at 1 288 556 (pyheka's catalog): break its magic.
        assert_eq!(&bytes[1_288_556..1_288_560], b"eerT");
        bytes[1_288_556] = b'X';
        let rec = try_read(&bytes).unwrap();
        assert!(
            rec.warnings
                .iter()
                .any(|w| w.contains(".pgf") && w.contains("partial read")),
            "{:?}",
            rec.warnings
        );
        assert!(rec.groups[0].series[0].sweeps[0].rebuilt.is_empty());
        assert_eq!(samples_total(&rec), 621_400);
    }

    #[test]
    fn absurd_sample_counts_are_refused_before_allocating() {
        let mut bytes = sample_bytes("load-heka-python__1");
        // First trace record of the .pul: find it by walking the known v9 layout:
        // tree header 4 + 4 + 5·4, root 640 + 4, group 144 + 4, series 1408 + 4, sweep 288 + 4.
        let pul = 1_243_056;
        let trace = pul + 28 + 644 + 148 + 1412 + 292;
        assert_eq!(&bytes[trace + 4..trace + 9], b"I-mon");
        bytes[trace + 44..trace + 48].copy_from_slice(&i32::MAX.to_le_bytes());
        let err = try_read(&bytes).unwrap_err();
        assert!(err.contains("claim"), "{err}");
        // A count that fits the total budget but not the room after its offset.
        bytes[trace + 44..trace + 48].copy_from_slice(&7900i32.to_le_bytes());
        let near_end = (bytes.len() - 100) as i32;
        bytes[trace + 40..trace + 44].copy_from_slice(&near_end.to_le_bytes());
        let err = try_read(&bytes).unwrap_err();
        assert!(
            err.contains(".pul group 1, series 1, sweep 1, trace 1")
                && err.contains("7900 samples")
                && err.contains("100 bytes remain"),
            "{err}"
        );
        // An unknown sample format.
        bytes[trace + 44..trace + 48].copy_from_slice(&7900i32.to_le_bytes());
        bytes[trace + 70] = 9;
        let err = try_read(&bytes).unwrap_err();
        assert!(err.contains("TrDataFormat = 9"), "{err}");
    }
}

mod convert {
    //! `open_recording` takes `.dat` files, and `wormtouch convert` writes sessions whose
    //! samples, read back by the MCAP reader, equal the bundle's bit for bit.
    use super::*;
    use wormtouch::sources::convert::{ConvertOptions, convert_patchmaster};
    use wormtouch::sources::{SourceFormat, open_recording};

    #[test]
    fn open_recording_reads_patchmaster_bundles() {
        let rec = open_recording(&data("heka/patchview__test_singleFP.dat")).unwrap();
        assert_eq!(rec.format, SourceFormat::Patchmaster);
        assert_eq!(rec.groups[0].series[0].sweeps.len(), 50);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("cut.dat");
        let full = sample_bytes("patchview__test_singleFP");
        std::fs::write(&p, &full[..300]).unwrap();
        let err = open_recording(&p).unwrap_err().to_string();
        assert!(
            err.contains("cut.dat") && err.contains("bundle item"),
            "{err}"
        );
    }

    #[test]
    fn converted_sessions_read_back_bit_for_bit() {
        let dir = tempfile::tempdir().unwrap();
        for name in [
            "load-heka-python__1",
            "patchview__test_singleFP",
            "patchview__190604s1c7r1",
        ] {
            let input = data(&format!("heka/{name}.dat"));
            let out = dir.path().join(format!("{name}.mcap"));
            let report = convert_patchmaster(&input, &out, &ConvertOptions::default())
                .unwrap_or_else(|e| panic!("{e}"));
            let original = read(name);
            let back = open_recording(&out).unwrap();
            assert_eq!(back.format, SourceFormat::Mcap);
            let mut compared = 0u64;
            for ((_, sa), (_, sb)) in original.all_series().zip(back.all_series()) {
                assert_eq!(sa.label, sb.label);
                assert_eq!(sa.sweeps.len(), sb.sweeps.len());
                assert_eq!(sa.amplifier, sb.amplifier, "{name} {}", sa.label);
                for (wa, wb) in sa.sweeps.iter().zip(&sb.sweeps) {
                    assert_eq!(wa.traces.len(), wb.traces.len());
                    for (ta, tb) in wa.traces.iter().zip(&wb.traces) {
                        assert_eq!(
                            (&ta.label, &ta.unit, ta.kind),
                            (&tb.label, &tb.unit, tb.kind)
                        );
                        assert_eq!(
                            ta.sample_interval_s.to_bits(),
                            tb.sample_interval_s.to_bits()
                        );
                        let bits = |t: &wormtouch::sources::Trace| -> Vec<u64> {
                            t.samples.iter().map(|v| v.to_bits()).collect()
                        };
                        assert_eq!(bits(ta), bits(tb), "{name} {}", ta.label);
                        compared += ta.samples.len() as u64;
                    }
                }
            }
            assert_eq!(original.all_series().count(), back.all_series().count());
            assert_eq!(compared, report.samples, "{name}");
        }
    }

    #[test]
    fn cli_converts_one_series_and_refuses_bad_selections() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("s4.mcap");
        let input = data("heka/load-heka-python__1.dat");
        let run = |extra: &[&str]| {
            std::process::Command::new(env!("CARGO_BIN_EXE_wormtouch"))
                .arg("convert")
                .arg(&input)
                .arg("--out")
                .arg(&out)
                .args(extra)
                .output()
                .unwrap()
        };
        let ok = run(&["--group", "1", "--series", "4", "--json"]);
        assert_eq!(
            ok.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&ok.stderr)
        );
        let doc: serde_json::Value = serde_json::from_slice(&ok.stdout).unwrap();
        assert_eq!(doc["series"], 1);
        assert_eq!(doc["samples"], 100_000);
        let back = open_recording(&out).unwrap();
        assert_eq!(back.groups[0].series[0].label, "risetime");
        let bad = run(&["--series", "9"]);
        assert_eq!(bad.status.code(), Some(2));
        let msg = String::from_utf8_lossy(&bad.stderr);
        assert!(
            msg.contains("--series 9") && msg.contains("4 series"),
            "{msg}"
        );
    }
}
