//! The live prediction stage (`wormtouch::predict::live`) through its public API:
//! snapshots at 20 Hz of device time, the threaded stage equal to the synchronous one,
//! and the scene swap exact at the block boundary it reports.

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use wormtouch::channels::synthetic::Dimple;
use wormtouch::predict::live::{
    LibraryFn, PredictSetup, PredictStage, SceneChanges, StageEvent, ThreadedStage,
    resting_current_pa,
};
use wormtouch::predict::{PredictOptions, Predictor};
use wormtouch::scene::Scene;
use wormtouch::sources::TraceKind;
use wormtouch::sources::live::{BlockStage, LiveError};
use wormtouch::sources::serial::{ChannelBlock, SampleBlock};
use wormtouch::stimulus::CommandToDepth;

/// 1 s of 10 ms blocks at 10 kHz, 5 µm from 0.5 s: 20 snapshots (one per 50 ms of device
/// time), each at its block's last sample and depth, with every channel.
#[test]
fn snapshots_at_twenty_hz_of_device_time() {
    let scene = Scene::default();
    let mut options = PredictOptions::default();
    options.ensemble.realizations = Some(1);
    let setup = PredictSetup {
        scene: scene.clone(),
        library: Arc::new(Dimple::default().library(10.0, 21)),
        options,
    };
    let rig = scene.rig.clone();
    let mut stage = PredictStage::new(rig.clone(), Some(setup));
    let got = Arc::new(Mutex::new(Vec::new()));
    let sink = got.clone();
    stage.on_snapshot = Some(Box::new(move |t, d, ch| {
        sink.lock().expect("lock").push((t, d, ch.len()))
    }));
    for k in 0..100u64 {
        let depth = if k >= 50 { 5.0 } else { 0.0 };
        let block = SampleBlock {
            seq: k as u32,
            t0_ns: 2_000_000_000 + k * 10_000_000,
            dt_ns: 100_000,
            channels: vec![ChannelBlock {
                kind: TraceKind::Command,
                values: vec![depth * rig.volts_per_um; 100],
            }],
        };
        stage.process(&block).expect("block");
    }
    let got = got.lock().expect("lock");
    assert_eq!(got.len(), 20, "{got:?}");
    for (i, (t, d, n)) in got.iter().enumerate() {
        let expect_t = 2.0 + 0.05 * i as f64 + 0.0099;
        assert!((t - expect_t).abs() < 1e-9, "snapshot {i} at {t}");
        let expect_d = if i >= 10 { 5.0 } else { 0.0 };
        assert!((d - expect_d).abs() < 1e-9, "snapshot {i} depth {d}");
        assert!(*n > 0);
    }
}

/// The threaded stage (batches of whatever queued up) gives the same prediction,
/// block for block, as the synchronous one, reports one lag per block, and hands the
/// stage back with its counters.
#[test]
fn threaded_batches_equal_block_by_block() {
    let scene = Scene::default();
    let mut options = PredictOptions::default();
    options.ensemble.realizations = Some(2);
    let lib = Arc::new(Dimple::default().library(10.0, 21));
    let rig = scene.rig.clone();
    let blocks: Vec<Arc<SampleBlock>> = (0..60u64)
        // A lost block (k = 30) is filled and predicted, not shown.
        .filter(|&k| k != 30)
        .map(|k| {
            let values = (0..100)
                .map(|i| {
                    let t = (k * 100 + i) as f64;
                    (5.0 + 3.0 * (t * 0.01).sin()) * rig.volts_per_um
                })
                .collect();
            Arc::new(SampleBlock {
                seq: k as u32,
                t0_ns: k * 10_000_000,
                dt_ns: 100_000,
                channels: vec![ChannelBlock {
                    kind: TraceKind::Command,
                    values,
                }],
            })
        })
        .collect();
    let run = |threaded: bool| {
        let setup = PredictSetup {
            scene: scene.clone(),
            library: lib.clone(),
            options: options.clone(),
        };
        let mut stage = PredictStage::new(rig.clone(), Some(setup));
        let got = Arc::new(Mutex::new(Vec::new()));
        let sink = got.clone();
        stage.on_prediction = Some(Box::new(move |b, p, _rest| {
            sink.lock()
                .expect("lock")
                .push((b.seq, p.current_mean_pa.clone()))
        }));
        let mut lags = Vec::new();
        let filled = if threaded {
            let mut t = ThreadedStage::spawn(stage);
            for b in &blocks {
                assert!(t.submit(b, Instant::now()).expect("submit").is_none());
            }
            t.finish();
            assert!(t.take_completed(&mut lags).is_none());
            t.into_inner().expect("stage back").filled_samples
        } else {
            for b in &blocks {
                lags.extend(stage.submit(b, Instant::now()).expect("block"));
            }
            stage.filled_samples
        };
        assert_eq!(lags.len(), blocks.len());
        assert_eq!(filled, 100);
        got.lock().expect("lock").clone()
    };
    let (a, b) = (run(false), run(true));
    assert_eq!(a.len(), blocks.len());
    assert!(a.iter().all(|(_, v)| v.len() == 100));
    assert_eq!(a, b);
}

/// A recorder that keeps every block it is given.
#[derive(Default)]
struct KeepAll {
    blocks: Vec<(TraceKind, u64, u64, Vec<f64>)>,
    finished: bool,
}

impl wormtouch::sources::live::SessionRecorder for KeepAll {
    fn write_block(
        &mut self,
        kind: TraceKind,
        t0_ns: u64,
        dt_ns: u64,
        values: &[f64],
    ) -> Result<(), LiveError> {
        self.blocks.push((kind, t0_ns, dt_ns, values.to_vec()));
        Ok(())
    }
    fn mark_sweep(&mut self, _t_ns: u64, _sweep: u32) -> Result<(), LiveError> {
        Ok(())
    }
    fn mark_gap(&mut self, _gap: &wormtouch::sources::live::GapMark) -> Result<(), LiveError> {
        Ok(())
    }
    fn flush(&mut self) -> Result<(), LiveError> {
        Ok(())
    }
    fn finish(&mut self) -> Result<(), LiveError> {
        self.finished = true;
        Ok(())
    }
}

/// A scene edit mid-stream, through the threaded stage inside a live session (what
/// `wormtouch live` runs): the new scene (other mechanics, other seed) is prepared in
/// the background while the old one keeps predicting, then swapped in at a block
/// boundary the stage reports. Every block is predicted exactly once, in order (a
/// dropped or duplicated block fails); the blocks before the swap equal the old
/// scene's predictor fed the stream from its start, the blocks after equal a fresh
/// predictor of the new scene fed the stream from the swap on (a lost block after
/// the swap filled with the last depth in both), bit for bit; the resting current
/// follows the new predictor; the recording gets every block unchanged.
#[test]
fn scene_swap_mid_stream_is_exact_at_a_reported_boundary() {
    use wormtouch::sources::live::{LiveOptions, LiveSession};
    use wormtouch::sources::serial::{LiveMessage, ReaderEnd, ReaderStats};

    let scene_a = Scene::default();
    let mut scene_b = Scene::default();
    scene_b.mechanics.pressure_kpa = 1.6;
    scene_b.channels.seed = 7;
    assert_ne!(
        scene_a.mechanics_key().unwrap(),
        scene_b.mechanics_key().unwrap()
    );
    let mut options = PredictOptions::default();
    options.ensemble.realizations = Some(2);
    let lib_a = Arc::new(Dimple::default().library(10.0, 21));
    let dimple_b = Dimple {
        width_um: 2.0 * Dimple::default().width_um,
        ..Dimple::default()
    };
    let lib_b = Arc::new(dimple_b.library(10.0, 21));
    let rig = scene_a.rig.clone();
    let depth_at = |i: u64| 4.0 + 3.0 * (i as f64 * std::f64::consts::TAU / 4000.0).sin();
    let block = |k: u64| SampleBlock {
        seq: k as u32,
        t0_ns: 1_000_000_000 + k * 10_000_000,
        dt_ns: 100_000,
        channels: vec![ChannelBlock {
            kind: TraceKind::Command,
            values: (0..100)
                .map(|i| depth_at(k * 100 + i) * rig.volts_per_um)
                .collect(),
        }],
    };

    let mut stage = PredictStage::new(
        rig.clone(),
        Some(PredictSetup {
            scene: scene_a.clone(),
            library: lib_a.clone(),
            options: options.clone(),
        }),
    );
    let shown = Arc::new(Mutex::new(Vec::new()));
    let sink = shown.clone();
    stage.on_prediction = Some(Box::new(move |b, p, rest| {
        sink.lock()
            .expect("lock")
            .push((b.seq, p.current_mean_pa.clone(), rest))
    }));
    let status = Arc::new(Mutex::new(Vec::new()));
    let status_sink = status.clone();
    let library_b = lib_b.clone();
    let library: LibraryFn = Arc::new(move |scene, progress| {
        assert_eq!(scene.mechanics.pressure_kpa, 1.6);
        progress(0.5, "indent");
        std::thread::sleep(Duration::from_millis(30)); // the solve takes a while
        Ok(library_b.clone())
    });
    let (scene_tx, scene_rx) = std::sync::mpsc::channel();
    stage.scene_changes = Some(SceneChanges::new(
        scene_rx,
        library,
        Arc::new(move |ev| status_sink.lock().expect("lock").push(ev)),
    ));
    stage.prepare(100_000).expect("prepare");

    let applied = || {
        status.lock().expect("lock").iter().find_map(|e| match e {
            StageEvent::SceneApplied { from_t_s, .. } => Some(*from_t_s),
            StageEvent::SceneFailed(why) => panic!("scene failed: {why}"),
            _ => None,
        })
    };
    let mut threaded = ThreadedStage::spawn(stage);
    let mut recorder = KeepAll::default();
    let mut fed = Vec::new();
    let (lost, n): (u64, u64);
    {
        let mut session = LiveSession::new(
            &mut threaded,
            Some(&mut recorder as &mut dyn wormtouch::sources::live::SessionRecorder),
            LiveOptions::default(),
        );
        let mut send = |k: u64| {
            let b = Arc::new(block(k));
            fed.push(b.clone());
            session.handle(LiveMessage::Block {
                block: b,
                arrived: Instant::now(),
            });
        };
        let mut k = 0;
        while k < 100 {
            send(k);
            k += 1;
        }
        scene_tx.send(scene_b.clone()).expect("send scene");
        // Keep streaming (at 5× real time) until the stage says the swap is done.
        let started = Instant::now();
        while applied().is_none() {
            assert!(started.elapsed() < Duration::from_secs(120), "no swap");
            send(k);
            k += 1;
            std::thread::sleep(Duration::from_millis(2));
        }
        // 100 more as fast as they come (the worker batches whatever queued up),
        // one of them lost on the line.
        lost = k + 50;
        n = k + 100;
        while k < n {
            if k != lost {
                send(k);
            }
            k += 1;
        }
        session.handle(LiveMessage::Ended {
            end: ReaderEnd::Stopped,
            stats: ReaderStats::default(),
        });
        let report = session.report();
        assert_eq!(report.recorded_blocks, n - 1);
        assert!(report.recording_closed && report.stage_error.is_none());
    }
    let stage = threaded.into_inner().expect("stage back");

    // (b) One swap, at the first sample of a block the stream delivered, said so.
    assert_eq!(stage.swaps.len(), 1, "{:?}", stage.swaps);
    let swap = &stage.swaps[0];
    assert_eq!(swap.scene_key, scene_b.key().unwrap());
    let k_swap = fed
        .iter()
        .position(|b| b.t0_ns == swap.at_ns)
        .expect("the swap is at a block's first sample");
    assert!(
        (1..lost as usize).contains(&k_swap),
        "swap at block {k_swap}"
    );
    assert_eq!(applied(), Some(swap.at_ns as f64 * 1e-9));
    // The events: queued, the mechanics' progress, the ensemble, then the applied scene
    // with its library (the view's profile follows it) and neuron angle.
    {
        let events = status.lock().expect("lock");
        let stages: Vec<&str> = events
            .iter()
            .filter_map(|e| match e {
                StageEvent::SceneProgress { stage, .. } => Some(stage.as_str()),
                _ => None,
            })
            .collect();
        assert_eq!(
            stages,
            [
                "queued",
                "mechanics: indent",
                "channels: building the ensemble"
            ]
        );
        match events.last() {
            Some(StageEvent::SceneApplied {
                library,
                neuron_angle_rad,
                what,
                ..
            }) => {
                assert!(Arc::ptr_eq(library, &lib_b));
                assert_eq!(*neuron_angle_rad, scene_b.neuron.angle_deg.to_radians());
                assert!(what.starts_with("2 realizations, "), "{what}");
            }
            other => panic!("last event {other:?}"),
        }
    }

    // (a) Every delivered block predicted once, in order.
    let shown = shown.lock().expect("lock");
    let seqs: Vec<u32> = shown.iter().map(|(s, _, _)| *s).collect();
    let fed_seqs: Vec<u32> = fed.iter().map(|b| b.seq).collect();
    assert_eq!(seqs, fed_seqs);

    // (c) Old scene before, fresh new scene from the swap on, bit for bit. The depth is
    // the command through the one stimulus path, fed block after block (the lost block
    // held at the last command sample).
    let mut path = CommandToDepth::new(&rig, 1e4).expect("command path");
    let mut depth = |v: &[f64]| -> Vec<f64> { path.convert(v) };
    let mut ref_a =
        Predictor::new(&scene_a, lib_a.clone(), 1e4, options.clone()).expect("predictor A");
    let mut ref_b =
        Predictor::new(&scene_b, lib_b.clone(), 1e4, options.clone()).expect("predictor B");
    let rest_a = resting_current_pa(&ref_a);
    let rest_b = resting_current_pa(&ref_b);
    assert_ne!(rest_a, rest_b);
    let mut differs = false;
    for (i, b) in fed.iter().enumerate() {
        let (_, got, rest) = &shown[i];
        if i < k_swap {
            let d = depth(&b.channels[0].values);
            assert_eq!(got, &ref_a.push(&d).current_mean_pa, "block {i}");
            assert_eq!(*rest, rest_a, "block {i}");
            continue;
        }
        if b.seq as u64 == lost + 1 {
            let held_v = *fed[i - 1].channels[0].values.last().expect("sample");
            let held = depth(&[held_v; 100]);
            ref_b.push(&held);
            ref_a.push(&held);
        }
        let d = depth(&b.channels[0].values);
        let want = ref_b.push(&d).current_mean_pa;
        let old = ref_a.push(&d).current_mean_pa;
        differs |= want.iter().zip(&old).any(|(x, y)| (x - y).abs() > 1e-3);
        assert_eq!(got, &want, "block {i} (swap at {k_swap})");
        assert_eq!(*rest, rest_b, "block {i}");
    }
    assert!(
        differs,
        "the two scenes predict the same: the test cannot tell"
    );
    assert_eq!(stage.filled_samples, 100);

    // (d) The recording holds every block as it came, in order.
    assert!(recorder.finished);
    assert_eq!(recorder.blocks.len(), fed.len());
    for (got, b) in recorder.blocks.iter().zip(&fed) {
        let want = (
            TraceKind::Command,
            b.t0_ns,
            b.dt_ns,
            b.channels[0].values.clone(),
        );
        assert_eq!(got, &want);
    }
}
