//! Tests of the serial layers together: captures split at every byte, random corruption,
//! sequence tracking, and the simulator's account against the decoder's counters.

use proptest::prelude::*;

use super::packet::{MAX_FRAME_LEN, marker_code};
use super::*;
use crate::sources::TraceKind;

/// A capture from the simulator: `sweeps` short sweeps with markers.
fn capture(cfg: SimConfig, samples: usize) -> (Vec<u8>, SimReport) {
    let mut sim = Simulator::new(cfg).unwrap();
    let mut out = Vec::new();
    sim.sweep_start(0, &mut out);
    let cmd: Vec<f64> = (0..samples)
        .map(|i| (i as f64 * 0.01).sin() * 2.0)
        .collect();
    let pd: Vec<f64> = cmd.iter().map(|v| v * 0.5).collect();
    sim.push_samples(&cmd, &pd, &mut out);
    sim.sweep_end(0, &mut out);
    (out, sim.report().clone())
}

fn decode_all(chunks: &[&[u8]]) -> (Vec<Packet>, StreamStats) {
    let mut dec = StreamDecoder::new();
    let mut events = Vec::new();
    for chunk in chunks {
        dec.feed(chunk, &mut events);
    }
    let mut frames = FrameDecoder::new();
    let mut out = Vec::new();
    for chunk in chunks {
        frames.feed(chunk, &mut out);
    }
    let packets = out
        .into_iter()
        .filter_map(|d| match d {
            Decoded::Packet(p) => Some(p),
            Decoded::Dropped { .. } => None,
        })
        .collect();
    (packets, dec.stats())
}

#[test]
fn split_at_every_byte_position_gives_the_same_packets() {
    let (bytes, report) = capture(SimConfig::default(), 1000);
    let (whole, whole_stats) = decode_all(&[&bytes]);
    // 1 info + 2 markers + 10 sample packets, every one decoded, nothing counted bad.
    assert_eq!(whole.len() as u64, report.frames_sent);
    assert_eq!(whole.len(), 13);
    assert_eq!(whole_stats.frame.bad_frames(), 0);
    assert_eq!(whole_stats.samples, 1000);
    for split in 0..=bytes.len() {
        let (packets, stats) = decode_all(&[&bytes[..split], &bytes[split..]]);
        assert_eq!(packets, whole, "split at {split}");
        assert_eq!(stats, whole_stats, "split at {split}");
    }
    let singles: Vec<&[u8]> = bytes.chunks(1).collect();
    assert_eq!(decode_all(&singles).0, whole);
}

#[test]
fn samples_are_device_time_stamped_in_volts() {
    let cfg = SimConfig {
        clock_start_ns: 5_000_000_000,
        ..SimConfig::default()
    };
    let mut sim = Simulator::new(cfg.clone()).unwrap();
    let mut out = Vec::new();
    let cmd: Vec<f64> = (0..250).map(|i| f64::from(i) * 0.01).collect();
    let pd = vec![-1.0; 250];
    sim.push_samples(&cmd, &pd, &mut out);
    sim.flush_samples(&mut out);
    let mut dec = StreamDecoder::new();
    let mut events = Vec::new();
    dec.feed(&out, &mut events);
    let blocks: Vec<SampleBlock> = events
        .into_iter()
        .filter_map(|e| match e {
            StreamEvent::Samples(b) => Some(b),
            _ => None,
        })
        .collect();
    assert_eq!(blocks.len(), 3);
    assert_eq!(blocks[0].t0_ns, 5_000_000_000);
    assert_eq!(blocks[1].t0_ns, 5_000_000_000 + 100 * 100_000);
    assert_eq!(blocks[2].len(), 50);
    let lsb = f64::from(cfg.volts_per_count);
    let got: Vec<f64> = blocks
        .iter()
        .flat_map(|b| b.channel(TraceKind::Command).unwrap_or(&[]).to_vec())
        .collect();
    for (g, c) in got.iter().zip(&cmd) {
        assert!((g - c).abs() <= lsb / 2.0 + 1e-12, "{g} vs {c}");
    }
    let pd_got = blocks[1].channel(TraceKind::Photodiode).unwrap_or(&[]);
    assert!(pd_got.iter().all(|v| (v + 1.0).abs() <= lsb / 2.0));
}

#[test]
fn gaps_and_lost_samples_follow_the_sequence_and_clock() {
    let (bytes, _) = capture(SimConfig::default(), 1000);
    // Frames: [info, marker, s0..s9, marker]; drop s3, s4 and s7.
    let frames: Vec<&[u8]> = bytes[1..].split_inclusive(|&b| b == 0).collect();
    assert_eq!(frames.len(), 13);
    let mut kept = vec![0u8];
    for (i, f) in frames.iter().enumerate() {
        if ![5, 6, 9].contains(&i) {
            kept.extend_from_slice(f);
        }
    }
    let (_, stats) = decode_all(&[&kept]);
    assert_eq!(stats.gaps, 2);
    assert_eq!(stats.lost_packets, 3);
    assert_eq!(stats.lost_samples, 300);
    assert_eq!(stats.samples, 700);
    assert_eq!(stats.frame.bad_frames(), 0);
}

#[test]
fn oversize_frames_are_dropped_and_memory_stays_bounded() {
    let (bytes, _) = capture(SimConfig::default(), 200);
    let mut stream = bytes.clone();
    stream.extend(std::iter::repeat_n(0x55u8, 10 * MAX_FRAME_LEN));
    stream.push(0);
    stream.extend_from_slice(&bytes[1..]);
    let (packets, stats) = decode_all(&[&stream]);
    assert_eq!(stats.frame.oversize, 1);
    assert_eq!(stats.frame.resyncs, 1);
    assert_eq!(packets.len(), 2 * 5);
}

#[test]
fn joining_mid_frame_is_not_an_error() {
    let (bytes, _) = capture(SimConfig::default(), 300);
    let (all, _) = decode_all(&[&bytes]);
    let (packets, stats) = decode_all(&[&bytes[20..]]);
    assert_eq!(stats.frame.bad_frames(), 0);
    assert!(stats.frame.leading_bytes_skipped > 0);
    assert_eq!(packets[..], all[1..]);
}

/// The simulator's account of what it broke equals what the decoder counts.
#[test]
fn simulator_report_matches_decoder_counters() {
    for seed in 1..=5 {
        let cfg = SimConfig {
            corrupt_rate: 0.08,
            garbage_rate: 0.05,
            seed,
            ..SimConfig::default()
        };
        let (bytes, report) = capture(cfg, 20_000);
        // Gaps and resyncs are only seen when good data follows the damage.
        let last_seq = (report.frames_sent - 1) as u32;
        let clean_end = report.corrupted_seqs.last() != Some(&last_seq);
        let (_, stats) = decode_all(&[&bytes]);
        assert!(
            report.corrupted_frames > 5,
            "seed {seed}: too few corruptions"
        );
        assert_eq!(
            stats.frame.bad_frames(),
            report.corrupted_frames + report.garbage_bursts,
            "seed {seed}"
        );
        assert_eq!(
            stats.frame.frames,
            report.frames_sent - report.corrupted_frames
        );
        if clean_end {
            assert_eq!(stats.frame.resyncs, report.expected_resyncs, "seed {seed}");
            assert_eq!(stats.gaps, report.expected_gaps, "seed {seed}");
            assert_eq!(stats.lost_packets, report.corrupted_frames, "seed {seed}");
            assert_eq!(stats.lost_samples, report.corrupted_samples, "seed {seed}");
        }
        assert_eq!(
            stats.samples,
            report.samples_sent - report.corrupted_samples
        );
    }
}

#[test]
fn marker_codes_survive() {
    let (bytes, _) = capture(SimConfig::default(), 10);
    let (packets, _) = decode_all(&[&bytes]);
    let markers: Vec<u16> = packets
        .iter()
        .filter_map(|p| match p {
            Packet::Marker(m) => Some(m.code),
            _ => None,
        })
        .collect();
    assert_eq!(markers, [marker_code::SWEEP_START, marker_code::SWEEP_END]);
}

/// How one frame of a capture is damaged.
#[derive(Debug, Clone)]
enum Damage {
    /// Replace a byte (not the delimiter) with a different non-zero byte.
    Byte { at: usize, value: u8 },
    /// Replace any byte, the delimiter included, with any different byte (zero too).
    Any { at: usize, value: u8 },
    /// Insert junk before the frame.
    Junk(Vec<u8>),
}

fn damage_strategy() -> impl Strategy<Value = Option<Damage>> {
    prop_oneof![
        6 => Just(None),
        2 => (any::<usize>(), 1..=255u8).prop_map(|(at, value)| Some(Damage::Byte { at, value })),
        1 => (any::<usize>(), any::<u8>()).prop_map(|(at, value)| Some(Damage::Any { at, value })),
        1 => proptest::collection::vec(any::<u8>(), 1..40).prop_map(|v| Some(Damage::Junk(v))),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    /// Every intact frame is recovered, in order; nothing is fabricated; frames damaged
    /// without touching a delimiter are each counted once; no panic.
    #[test]
    fn random_corruption(
        lens in proptest::collection::vec(1usize..120, 1..40),
        damage in proptest::collection::vec(damage_strategy(), 40),
        chunk in 1usize..300,
    ) {
        let mut sim = Simulator::new(SimConfig { samples_per_packet: 200, ..SimConfig::default() }).unwrap();
        let mut frames: Vec<Vec<u8>> = Vec::new();
        let mut lead = Vec::new();
        sim.start(&mut lead);
        let lead = lead[..1].to_vec(); // the boot delimiter; the info frame is frames[0]
        let mut info = Vec::new();
        let mut sim0 = Simulator::new(SimConfig::default()).unwrap();
        sim0.start(&mut info);
        frames.push(info[1..].to_vec());
        for (k, &n) in lens.iter().enumerate() {
            let mut out = Vec::new();
            let cmd: Vec<f64> = (0..n).map(|i| (i * (k + 1)) as f64 * 1e-3).collect();
            sim.push_samples(&cmd, &cmd, &mut out);
            sim.flush_samples(&mut out);
            frames.push(out);
        }
        // Reference packets, from intact frames.
        let reference: Vec<Packet> = frames
            .iter()
            .map(|f| {
                let mut raw = Vec::new();
                cobs::decode(&f[..f.len() - 1], &mut raw).unwrap();
                Packet::parse(&raw).unwrap()
            })
            .collect();
        let mut stream = lead;
        let mut intact = vec![true; frames.len()];
        let mut clean_damage = 0u64;
        for (i, frame) in frames.iter().enumerate() {
            let mut f = frame.clone();
            match &damage[i % damage.len()] {
                None => {}
                Some(Damage::Byte { at, value }) => {
                    let at = at % (f.len() - 1);
                    if f[at] != *value {
                        f[at] = *value;
                        intact[i] = false;
                        clean_damage += 1;
                    }
                }
                Some(Damage::Any { at, value }) => {
                    let at = at % f.len();
                    if f[at] != *value {
                        f[at] = *value;
                        intact[i] = false;
                        if at == f.len() - 1 && i + 1 < frames.len() {
                            intact[i + 1] = false; // lost delimiter: merged with the next
                        }
                    }
                }
                Some(Damage::Junk(junk)) => {
                    // Junk ending in a delimiter is its own bad frame; without one it
                    // merges into this frame.
                    stream.extend_from_slice(junk);
                    if junk.last() != Some(&0) {
                        intact[i] = false;
                    }
                }
            }
            stream.extend_from_slice(&f);
        }
        let chunks: Vec<&[u8]> = stream.chunks(chunk).collect();
        let (decoded, stats) = decode_all(&chunks);
        let expected: Vec<&Packet> = reference
            .iter()
            .zip(&intact)
            .filter(|(_, ok)| **ok)
            .map(|(p, _)| p)
            .collect();
        // Decoded packets are the sent packets that survived, in order (CRC-32 catches
        // every damage of these kinds, barring a 2^-32 collision).
        let mut it = reference.iter();
        for p in &decoded {
            prop_assert!(it.any(|r| r == p), "fabricated or out-of-order packet {:?}", p.seq());
        }
        for p in expected {
            prop_assert!(decoded.contains(p), "lost intact packet {}", p.seq());
        }
        prop_assert!(stats.frame.bad_frames() >= clean_damage);
        prop_assert_eq!(stats.frame.bytes, stream.len() as u64);
        let only_clean = damage.iter().take(frames.len()).all(|d| matches!(d, None | Some(Damage::Byte { .. })));
        if only_clean {
            prop_assert_eq!(stats.frame.bad_frames(), clean_damage);
            prop_assert_eq!(decoded.len() as u64, frames.len() as u64 - clean_damage);
        }
    }
}

/// The hex bytes between `<!-- NAME:begin -->` and `<!-- NAME:end -->` in the protocol doc.
fn doc_bytes(name: &str) -> Vec<u8> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/serial-protocol.md");
    let doc = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let begin = format!("<!-- {name}:begin -->");
    let end = format!("<!-- {name}:end -->");
    let start = doc
        .find(&begin)
        .unwrap_or_else(|| panic!("{begin} missing"))
        + begin.len();
    let stop = doc[start..]
        .find(&end)
        .unwrap_or_else(|| panic!("{end} missing"))
        + start;
    doc[start..stop]
        .lines()
        .filter(|l| !l.starts_with("```"))
        .flat_map(|l| l.split_whitespace())
        .map(|h| u8::from_str_radix(h, 16).unwrap_or_else(|e| panic!("{h}: {e}")))
        .collect()
}

/// The worked example of `docs/serial-protocol.md` (bytes computed there with Python's
/// `struct` and `zlib.crc32`): our encoder produces exactly those bytes, and our decoder
/// reads the documented fields back.
#[test]
fn worked_example_in_the_protocol_doc() {
    let packet_doc = doc_bytes("example-packet");
    let frame_doc = doc_bytes("example-frame");
    assert_eq!(packet_doc.len(), 52);
    assert_eq!(frame_doc.len(), 54);
    let scale = 10.0f32 / 32768.0;
    let packet = Packet::Samples(SamplesPacket {
        seq: 1,
        t0_ns: 1_000_000,
        dt_ns: 100_000,
        channels: vec![
            ChannelDesc {
                kind: TraceKind::Command,
                scale_per_count: scale,
            },
            ChannelDesc {
                kind: TraceKind::Photodiode,
                scale_per_count: scale,
            },
        ],
        counts: vec![0, -3, 1370, 1365],
    });
    let mut raw = Vec::new();
    packet.write_raw(&mut raw).unwrap();
    assert_eq!(raw, packet_doc);
    assert_eq!(
        u32::from_le_bytes([raw[48], raw[49], raw[50], raw[51]]),
        0x756E_D06D
    );
    let mut frame = Vec::new();
    packet.write_frame(&mut frame).unwrap();
    assert_eq!(frame, frame_doc);
    let mut dec = FrameDecoder::new();
    let mut out = Vec::new();
    dec.feed(&frame_doc, &mut out);
    assert_eq!(out, vec![Decoded::Packet(packet)]);
    let Decoded::Packet(Packet::Samples(p)) = &out[0] else {
        unreachable!()
    };
    assert_eq!(p.channel_values(0), vec![0.0, 1370.0 * 10.0 / 32768.0]);
    assert!((p.channel_values(0)[1] / 0.418 - 1.0).abs() < 1e-3);
}

/// A capture made by the C firmware sketch of the protocol doc, compiled with a host `main`
/// (`tests/data/serial/generate.sh`): our decoder reads the three packets it sent.
#[test]
fn decodes_the_c_firmware_sketch() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/serial/c_sketch_capture.bin"
    );
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut dec = StreamDecoder::new();
    let mut events = Vec::new();
    dec.feed(&bytes, &mut events);
    let stats = dec.stats();
    assert_eq!(stats.frame.bad_frames(), 0);
    assert_eq!(stats.gaps, 0);
    assert_eq!(stats.samples, 300);
    let blocks: Vec<SampleBlock> = events
        .into_iter()
        .filter_map(|e| match e {
            StreamEvent::Samples(b) => Some(b),
            _ => None,
        })
        .collect();
    assert_eq!(blocks.len(), 3);
    let lsb = 10.0 / 32768.0;
    for (k, b) in blocks.iter().enumerate() {
        assert_eq!(b.seq, k as u32);
        assert_eq!(b.t0_ns, k as u64 * 10_000_000);
        assert_eq!(b.dt_ns, 100_000);
        let cmd = b.channel(TraceKind::Command).unwrap_or(&[]);
        let pd = b.channel(TraceKind::Photodiode).unwrap_or(&[]);
        for i in 0..100 {
            assert_eq!(cmd[i], (k * 1000 + i) as f64 * lsb);
            assert_eq!(pd[i], -(i as f64) * lsb);
        }
    }
}

/// The tokio reader over an in-memory pipe: blocks arrive in order, EOF ends the session
/// as a lost port, and a full channel drops (and counts) sample blocks only.
#[test]
fn reader_over_any_async_read() {
    use tokio::io::AsyncWriteExt;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let (bytes, report) = capture(SimConfig::default(), 2_000);
    rt.block_on(async {
        // A consumer that keeps up.
        let (mut w, r) = tokio::io::duplex(256);
        let mut stream = LiveStream::spawn(r, 64, ReaderOptions::default());
        let data = bytes.clone();
        tokio::spawn(async move {
            for chunk in data.chunks(97) {
                w.write_all(chunk).await.unwrap();
            }
        });
        let mut samples = 0;
        let mut last_seq = None;
        let end = loop {
            match stream.rx.recv().await.unwrap() {
                LiveMessage::Block { block, .. } => {
                    assert!(last_seq < Some(block.seq));
                    last_seq = Some(block.seq);
                    samples += block.len() as u64;
                }
                LiveMessage::Ended { end, stats } => {
                    assert_eq!(stats.stream.samples, report.samples_sent);
                    break end;
                }
                _ => {}
            }
        };
        assert_eq!(samples, report.samples_sent);
        assert!(matches!(end, ReaderEnd::PortLost { .. }), "{end:?}");

        // A consumer that reads nothing until the reader ends: the channel (4) fills, the
        // rest of the sample blocks are dropped and counted, and the reader never stalls.
        let (mut w, r) = tokio::io::duplex(1 << 16);
        let mut stream = LiveStream::spawn(r, 4, ReaderOptions::default());
        w.write_all(&bytes).await.unwrap();
        drop(w);
        let reader_done = tokio::time::timeout(std::time::Duration::from_secs(5), async {
            // The reader finishes reading without anyone receiving; only its final
            // `Ended` waits, so drain the channel once the port is done.
            loop {
                tokio::time::sleep(std::time::Duration::from_millis(20)).await;
                if stream.rx.len() == 4 {
                    break;
                }
            }
            let mut last = None;
            while let Some(msg) = stream.rx.recv().await {
                last = Some(msg);
            }
            last
        })
        .await
        .expect("the reader stalled");
        assert!(matches!(reader_done, Some(LiveMessage::Ended { .. })));
        let (end, stats) = stream.task.await.unwrap();
        assert!(matches!(end, ReaderEnd::PortLost { .. }));
        assert!(stats.dropped_blocks > 0);
        assert_eq!(stats.dropped_samples, stats.dropped_blocks * 100);
    });
}

/// Samples of a sine on both channels, as `capture` sends them.
fn sine(from: usize, n: usize) -> Vec<f64> {
    (from..from + n).map(|i| (i as f64 * 0.01).sin()).collect()
}

#[test]
fn a_rebooted_board_is_realigned_by_the_host_clock() {
    let mut sim = Simulator::new(SimConfig {
        clock_start_ns: 9_000_000_000,
        ..SimConfig::default()
    })
    .unwrap();
    let (mut before, mut after) = (Vec::new(), Vec::new());
    sim.push_samples(&sine(0, 1000), &sine(0, 1000), &mut before);
    sim.reboot();
    sim.push_samples(&sine(1000, 500), &sine(1000, 500), &mut after);
    let mut dec = StreamDecoder::new();
    let mut events = Vec::new();
    let t = std::time::Instant::now();
    dec.feed_at(&before, t, &mut events);
    // The first packet after the reboot arrives 0.3 s after the last one before it, and
    // holds 100 samples (10 ms) acquired just before it left: 2 900 samples were missed.
    dec.feed_at(
        &after,
        t + std::time::Duration::from_millis(300),
        &mut events,
    );
    let blocks: Vec<&SampleBlock> = events
        .iter()
        .filter_map(|e| match e {
            StreamEvent::Samples(b) => Some(b),
            _ => None,
        })
        .collect();
    assert_eq!(blocks.len(), 15);
    assert_eq!(blocks[9].t0_ns, 9_000_000_000 + 900 * 100_000);
    assert_eq!(blocks[10].t0_ns, 9_000_000_000 + (1000 + 2900) * 100_000);
    assert!(
        blocks
            .windows(2)
            .skip(10)
            .all(|w| w[1].t0_ns == w[0].t0_ns + 10_000_000)
    );
    let st = dec.stats();
    assert_eq!(
        (
            st.clock_realignments,
            st.estimated_lost_samples,
            st.lost_samples
        ),
        (1, 2900, 2900)
    );
    assert_eq!(st.device_resets, 1);
    assert_eq!(st.samples, 1500);
}

#[test]
fn the_reader_reopens_a_port_that_vanished_and_counts_what_it_missed() {
    use tokio::io::AsyncWriteExt;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let mut sim = Simulator::new(SimConfig::default()).unwrap();
    let (mut first, mut missed, mut second) = (Vec::new(), Vec::new(), Vec::new());
    sim.push_samples(&sine(0, 1000), &sine(0, 1000), &mut first);
    sim.push_samples(&sine(1000, 500), &sine(1000, 500), &mut missed);
    sim.push_samples(&sine(1500, 1000), &sine(1500, 1000), &mut second);
    rt.block_on(async {
        let (mut w1, r1) = tokio::io::duplex(1 << 16);
        let (mut w2, r2) = tokio::io::duplex(1 << 16);
        w1.write_all(&first).await.unwrap();
        drop(w1); // the port vanishes after the first part
        w2.write_all(&second).await.unwrap();
        drop(w2); // ... and again after the second
        let mut later = vec![Ok((r2, "second".to_string()))];
        let mut attempts = 0;
        // Absent on the first attempt, back on the second, then never again.
        let reopen = move || {
            attempts += 1;
            if attempts == 1 {
                return Err("no such device".to_string());
            }
            later
                .pop()
                .unwrap_or_else(|| Err("no such device".to_string()))
        };
        let options = ReaderOptions {
            reconnect: Some(ReconnectOptions {
                timeout: std::time::Duration::from_millis(400),
                retry_every: std::time::Duration::from_millis(20),
            }),
            ..ReaderOptions::default()
        };
        let (tx, mut rx) = tokio::sync::mpsc::channel(1024);
        let (_stop, stop_rx) = tokio::sync::watch::channel(false);
        let task = tokio::spawn(read_stream_reopening(
            r1,
            Some(reopen),
            tx,
            stop_rx,
            options,
        ));
        let mut log = Vec::new();
        let mut samples = 0;
        while let Some(msg) = rx.recv().await {
            match msg {
                LiveMessage::Block { block, .. } => samples += block.len(),
                LiveMessage::Waiting { why } => log.push(format!("waiting: {why}")),
                LiveMessage::Back { reopened, .. } => log.push(format!("back: {reopened:?}")),
                LiveMessage::Ended { end, stats } => {
                    log.push(format!("ended: {end:?}"));
                    assert_eq!(stats.stream.lost_samples, 500);
                    assert_eq!(stats.stream.gaps, 1);
                    assert_eq!(stats.stream.lost_packets, 5);
                }
                _ => {}
            }
        }
        assert_eq!(samples, 2000);
        assert_eq!(log.len(), 4, "{log:?}");
        assert!(log[0].starts_with("waiting: serial port lost"), "{log:?}");
        assert_eq!(log[1], "back: Some(\"second\")");
        assert!(log[2].starts_with("waiting: serial port lost"), "{log:?}");
        assert!(log[3].contains("did not come back within 0.4 s"), "{log:?}");
        task.await.unwrap();
    });
}
