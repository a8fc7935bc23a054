//! The prediction stage of `wormtouch live`: command volts → depth → `predict::Predictor`.
//!
//! [`ThreadedStage`] runs it on its own thread so that the prediction never holds up the
//! session (recording) or the reader (decoding): blocks are queued, and whatever queued
//! up while a prediction ran is pushed as one batch (one ensemble step for many blocks,
//! which is where the time goes at small blocks). Batching does not change the numbers:
//! the predictor gives the same samples however the stimulus is cut.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, TryRecvError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use wormtouch::mechanics::DeformationLibrary;
use wormtouch::predict::{ChannelOpen, PredictOptions, PredictionBlock, Predictor};
use wormtouch::rig::RigSettings;
use wormtouch::scene::Scene;
use wormtouch::sources::TraceKind;
use wormtouch::sources::live::{BlockStage, LiveError};
use wormtouch::sources::serial::SampleBlock;
use wormtouch::stimulus::CommandToDepth;
use wormtouch::tui::live::LiveEvent;

/// Longest run of lost samples filled (holding the last depth) so the model's time stays
/// aligned with the device clock; a longer gap is filled only this far.
pub const MAX_FILL_SAMPLES: u64 = 100_000;

/// Where each block's prediction goes (the live view), with the resting current of the
/// predictor that made it (pA: its ensemble adapted at depth 0).
pub type PredictionSink = Box<dyn FnMut(&SampleBlock, &PredictionBlock, Option<f64>) + Send>;

/// Where the progress of a scene change goes (the live view's status bar).
pub type SceneSink = Arc<dyn Fn(LiveEvent) + Send + Sync>;

/// Gives the deformation library of a scene (the FE mechanics, cached), reporting
/// progress as (fraction, stage).
pub type LibraryFn = Arc<
    dyn Fn(&Scene, &mut dyn FnMut(f64, &str)) -> Result<Arc<DeformationLibrary>, String>
        + Send
        + Sync,
>;

/// Scene changes from the live view: each new scene is prepared (library if its
/// mechanics differ, then the ensemble) on a background thread while the stage keeps
/// predicting with the old one, and swapped in between two blocks when ready. A newer
/// scene supersedes one still being prepared.
pub struct SceneChanges {
    /// Scenes sent by the view.
    pub requests: Receiver<Scene>,
    /// The library of a scene whose mechanics differ from the current one.
    pub library: LibraryFn,
    /// Progress, applied and failed messages.
    pub status: SceneSink,
    generation: u64,
    pending: Option<Receiver<(u64, Result<Prepared, String>)>>,
}

impl SceneChanges {
    /// Scene changes from `requests`.
    pub fn new(requests: Receiver<Scene>, library: LibraryFn, status: SceneSink) -> Self {
        SceneChanges {
            requests,
            library,
            status,
            generation: 0,
            pending: None,
        }
    }
}

/// Where a scene change took effect: the new scene's predictor predicts every sample from
/// `at_ns` on (device time of the first sample of the block it starts with, or of the
/// first lost sample filled before it), the old one every sample before.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneSwap {
    /// Device time of the first sample the new scene predicts, ns.
    pub at_ns: u64,
    /// Key of the new scene ([`Scene::key`]).
    pub scene_key: String,
}

/// A scene prepared in the background.
pub struct Prepared {
    setup: PredictSetup,
    dt_ns: u64,
    predictor: Predictor,
    resting_pa: Option<f64>,
}

/// The resting current of a fresh predictor, pA: a copy started (adapted) at depth 0.
fn resting_current_pa(p: &Predictor) -> Option<f64> {
    p.clone().push(&[0.0]).current_mean_pa.first().copied()
}

/// Where the channel snapshots go (the live view's recruitment and profile panels):
/// called with the device time of a block's last sample, s, the depth there, µm, and the
/// first realization's channels.
pub type SnapshotSink = Box<dyn FnMut(f64, f64, Vec<ChannelOpen>) + Send>;

/// Shortest device time between two snapshots (20 Hz).
pub const SNAPSHOT_EVERY_NS: u64 = 50_000_000;

/// What the stage needs to build (and rebuild) its predictor.
pub struct PredictSetup {
    /// The scene.
    pub scene: Scene,
    /// The deformation library of the scene's mechanics.
    pub library: Arc<DeformationLibrary>,
    /// Options (realizations override, depth range).
    pub options: PredictOptions,
}

/// Command → depth → prediction, one block at a time.
pub struct PredictStage {
    rig: RigSettings,
    setup: Option<PredictSetup>,
    predictor: Option<(u64, Predictor)>,
    /// The command path (`stimulus::CommandToDepth`) at the stream's sample interval.
    command: Option<(u64, CommandToDepth)>,
    next_t0_ns: Option<u64>,
    /// The last command sample, V: held through lost samples (the DAC holds it).
    last_command_v: f64,
    depth_um: Vec<f64>,
    /// Samples filled in for lost ones.
    pub filled_samples: u64,
    /// Samples clamped to the library's depth range.
    pub clamped_samples: u64,
    /// Called with each block's prediction (the live view).
    pub on_prediction: Option<PredictionSink>,
    /// Called at most every [`SNAPSHOT_EVERY_NS`] of device time with the channels' state.
    pub on_snapshot: Option<SnapshotSink>,
    last_snapshot_ns: Option<u64>,
    /// Scene changes from the live view, if any.
    pub scene_changes: Option<SceneChanges>,
    resting_pa: Option<f64>,
    /// Scene changes applied so far, in order, with where each took effect.
    pub swaps: Vec<SceneSwap>,
}

impl PredictStage {
    /// A stage converting at `rig`'s gain and, with `setup`, predicting.
    pub fn new(rig: RigSettings, setup: Option<PredictSetup>) -> PredictStage {
        PredictStage {
            rig,
            setup,
            predictor: None,
            command: None,
            next_t0_ns: None,
            last_command_v: 0.0,
            depth_um: Vec::new(),
            filled_samples: 0,
            clamped_samples: 0,
            on_prediction: None,
            on_snapshot: None,
            last_snapshot_ns: None,
            scene_changes: None,
            resting_pa: None,
            swaps: Vec::new(),
        }
    }

    /// Starts preparing the newest scene sent by the view, and swaps in a prepared one.
    /// Called between two batches, before `first` (the next block to predict): a swap
    /// takes effect at the next sample on the device clock (the first lost sample filled
    /// before `first`, else `first`'s first sample), recorded in [`PredictStage::swaps`]
    /// and sent to the view (`LiveEvent::SceneApplied::from_t_s`).
    fn take_scene_changes(&mut self, first: Option<&SampleBlock>) {
        let Some(changes) = self.scene_changes.as_mut() else {
            return;
        };
        let mut newest = None;
        while let Ok(scene) = changes.requests.try_recv() {
            newest = Some(scene);
        }
        if let (Some(scene), Some(setup)) = (newest, self.setup.as_ref()) {
            changes.generation += 1;
            let generation = changes.generation;
            let (tx, rx) = std::sync::mpsc::channel();
            changes.pending = Some(rx);
            let same_mechanics = scene.mechanics_key() == setup.scene.mechanics_key();
            let old_library = setup.library.clone();
            let options = setup.options.clone();
            let dt_ns = self.predictor.as_ref().map_or(100_000, |(dt, _)| *dt);
            let library = changes.library.clone();
            let status = changes.status.clone();
            std::thread::spawn(move || {
                let report = |stage: &str, fraction: f64| {
                    status(LiveEvent::SceneProgress {
                        stage: stage.to_string(),
                        fraction,
                    })
                };
                report("queued", 0.0);
                let prepared = (|| {
                    let lib = if same_mechanics {
                        old_library
                    } else {
                        library(&scene, &mut |f, stage| {
                            report(&format!("mechanics: {stage}"), 0.9 * f)
                        })?
                    };
                    report("channels: building the ensemble", 0.9);
                    let rate = 1e9 / dt_ns as f64;
                    let predictor = Predictor::new(&scene, lib.clone(), rate, options.clone())
                        .map_err(|e| format!("channels: {e}"))?;
                    let resting_pa = resting_current_pa(&predictor);
                    Ok(Prepared {
                        setup: PredictSetup {
                            scene,
                            library: lib,
                            options,
                        },
                        dt_ns,
                        predictor,
                        resting_pa,
                    })
                })();
                let _ = tx.send((generation, prepared));
            });
        }
        let Some(rx) = changes.pending.as_ref() else {
            return;
        };
        match rx.try_recv() {
            Ok((generation, result)) if generation == changes.generation => {
                changes.pending = None;
                match result {
                    Ok(p) => {
                        let at_ns = self
                            .next_t0_ns
                            .or(first.map(|b| b.t0_ns))
                            .unwrap_or_default();
                        self.swaps.push(SceneSwap {
                            at_ns,
                            scene_key: p.setup.scene.key(),
                        });
                        (changes.status)(LiveEvent::SceneApplied {
                            what: format!(
                                "{} realizations, {} preset",
                                p.predictor.ensemble().realizations().len(),
                                p.setup.scene.mechanics.preset
                            ),
                            from_t_s: at_ns as f64 * 1e-9,
                        });
                        // The profile panel follows the new scene's mechanics.
                        let table = wormtouch::tui::provider::profile_from_library(
                            &p.setup.library,
                            p.setup.scene.neuron.angle_deg.to_radians(),
                        );
                        (changes.status)(LiveEvent::Profile(Arc::new(table)));
                        self.setup = Some(p.setup);
                        self.predictor = Some((p.dt_ns, p.predictor));
                        self.resting_pa = p.resting_pa;
                    }
                    Err(e) => (changes.status)(LiveEvent::SceneFailed(e)),
                }
            }
            Ok(_) => {} // superseded
            Err(TryRecvError::Empty) => {}
            Err(TryRecvError::Disconnected) => {
                changes.pending = None;
                (changes.status)(LiveEvent::SceneFailed(
                    "the scene's preparation stopped".into(),
                ));
            }
        }
    }

    /// The rig settings converting command volts to depth.
    pub fn rig(&self) -> &RigSettings {
        &self.rig
    }

    /// The deformation library predictions use (None without prediction).
    pub fn library(&self) -> Option<&Arc<DeformationLibrary>> {
        self.setup.as_ref().map(|s| &s.library)
    }

    /// Builds the predictor for `dt_ns` ahead of the stream (so the first block is not
    /// slowed by it).
    pub fn prepare(&mut self, dt_ns: u64) -> Result<(), LiveError> {
        self.predictor_for(dt_ns).map(|_| ())
    }

    fn predictor_for(&mut self, dt_ns: u64) -> Result<Option<&mut Predictor>, LiveError> {
        let Some(setup) = &self.setup else {
            return Ok(None);
        };
        if self.predictor.as_ref().is_none_or(|(dt, _)| *dt != dt_ns) {
            let rate = 1e9 / dt_ns as f64;
            let p = Predictor::new(
                &setup.scene,
                setup.library.clone(),
                rate,
                setup.options.clone(),
            )
            .map_err(|e| LiveError {
                what: format!("prediction at {rate} Hz"),
                source: Box::new(e),
            })?;
            self.resting_pa = resting_current_pa(&p);
            self.predictor = Some((dt_ns, p));
        }
        Ok(self.predictor.as_mut().map(|(_, p)| p))
    }
}

impl PredictStage {
    /// Predicts consecutive blocks with one push per run of blocks at the same sample
    /// interval. Each block's own samples go to the prediction sink (lost samples before
    /// it are filled with the last depth, predicted, and not shown); the snapshot is
    /// taken at the end of the run.
    pub fn process_batch(&mut self, blocks: &[&SampleBlock]) -> Result<(), LiveError> {
        self.take_scene_changes(blocks.first().copied());
        let mut start = 0;
        while start < blocks.len() {
            let dt = blocks[start].dt_ns.max(1);
            let mut end = start + 1;
            while end < blocks.len() && blocks[end].dt_ns.max(1) == dt {
                end += 1;
            }
            self.process_run(&blocks[start..end], dt)?;
            start = end;
        }
        Ok(())
    }

    fn process_run(&mut self, blocks: &[&SampleBlock], dt: u64) -> Result<(), LiveError> {
        self.depth_um.clear();
        if self.command.as_ref().is_none_or(|(d, _)| *d != dt) {
            let rate = 1e9 / dt as f64;
            let path = CommandToDepth::new(&self.rig, rate).map_err(|e| LiveError {
                what: format!("command filter at {rate} Hz"),
                source: Box::new(e),
            })?;
            self.command = Some((dt, path));
        }
        let Some((_, path)) = self.command.as_mut() else {
            return Ok(());
        };
        // (block, first own sample, own samples) within the pushed depth.
        let mut spans = Vec::with_capacity(blocks.len());
        for &block in blocks {
            let Some(command_v) = block.channel(TraceKind::Command) else {
                continue;
            };
            if let Some(expected) = self.next_t0_ns
                && block.t0_ns > expected
            {
                let lost = ((block.t0_ns - expected) / dt).min(MAX_FILL_SAMPLES);
                self.filled_samples += lost;
                let held = vec![self.last_command_v; lost as usize];
                path.extend(&held, &mut self.depth_um);
            }
            let own = self.depth_um.len();
            path.extend(command_v, &mut self.depth_um);
            spans.push((block, own, command_v.len()));
            self.next_t0_ns = Some(block.t0_ns + block.len() as u64 * dt);
            if let Some(&last) = command_v.last() {
                self.last_command_v = last;
            }
        }
        let Some(&(last_block, _, _)) = spans.last() else {
            return Ok(());
        };
        let depth = std::mem::take(&mut self.depth_um);
        let result = self.predictor_for(dt).map(|p| p.map(|p| p.push(&depth)));
        self.depth_um = depth;
        let Some(prediction) = result? else {
            return Ok(());
        };
        self.clamped_samples += prediction.clamped_samples as u64;
        if let Some(f) = self.on_prediction.as_mut() {
            let n = spans.len();
            for (k, &(block, own, len)) in spans.iter().enumerate() {
                let cut = |v: &[f64]| v.get(own..own + len).unwrap_or_default().to_vec();
                let piece = PredictionBlock {
                    first_sample: prediction.first_sample + own as u64,
                    depth_um: cut(&prediction.depth_um),
                    current_mean_pa: cut(&prediction.current_mean_pa),
                    current_sd_pa: cut(&prediction.current_sd_pa),
                    channel_noise_sd_pa: prediction.channel_noise_sd_pa.as_deref().map(cut),
                    // The run's count, on its last block.
                    clamped_samples: if k + 1 == n {
                        prediction.clamped_samples
                    } else {
                        0
                    },
                };
                f(block, &piece, self.resting_pa);
            }
        }
        let end_ns = last_block.t0_ns + (last_block.len() as u64).saturating_sub(1) * dt;
        let due = self
            .last_snapshot_ns
            .is_none_or(|t| end_ns < t || end_ns - t >= SNAPSHOT_EVERY_NS);
        if due
            && let (Some(sink), Some((_, predictor)), Some(&depth)) = (
                self.on_snapshot.as_mut(),
                self.predictor.as_ref(),
                prediction.depth_um.last(),
            )
        {
            self.last_snapshot_ns = Some(end_ns);
            sink(end_ns as f64 * 1e-9, depth, predictor.channel_open(0));
        }
        Ok(())
    }
}

impl BlockStage for PredictStage {
    fn process(&mut self, block: &SampleBlock) -> Result<(), LiveError> {
        self.process_batch(&[block])
    }
}

/// Most blocks pushed as one batch.
pub const MAX_BATCH_BLOCKS: usize = 256;

enum Done {
    Lags(Vec<Duration>),
    Error(LiveError),
}

/// A [`PredictStage`] on its own thread: [`BlockStage::submit`] only queues the block, the
/// worker predicts whatever has queued up as one batch, and the lags (arrival to the end
/// of the block's prediction) come back through [`BlockStage::take_completed`].
pub struct ThreadedStage {
    jobs: Option<Sender<(Arc<SampleBlock>, Instant)>>,
    done: Receiver<Done>,
    worker: Option<JoinHandle<PredictStage>>,
    inner: Option<PredictStage>,
}

impl ThreadedStage {
    /// Moves `stage` (with its sinks) onto a worker thread.
    pub fn spawn(mut stage: PredictStage) -> ThreadedStage {
        let (jobs, queue) = std::sync::mpsc::channel::<(Arc<SampleBlock>, Instant)>();
        let (report, done) = std::sync::mpsc::channel();
        let worker = std::thread::Builder::new()
            .name("wormtouch-predict".into())
            .spawn(move || {
                let mut failed = false;
                let mut batch = Vec::new();
                while let Ok(first) = queue.recv() {
                    batch.clear();
                    batch.push(first);
                    while batch.len() < MAX_BATCH_BLOCKS {
                        match queue.try_recv() {
                            Ok(job) => batch.push(job),
                            Err(TryRecvError::Empty | TryRecvError::Disconnected) => break,
                        }
                    }
                    if !failed {
                        let blocks: Vec<&SampleBlock> = batch.iter().map(|(b, _)| &**b).collect();
                        if let Err(e) = stage.process_batch(&blocks) {
                            failed = true;
                            let _ = report.send(Done::Error(e));
                        }
                    }
                    let lags = batch.iter().map(|(_, t)| t.elapsed()).collect();
                    let _ = report.send(Done::Lags(lags));
                }
                stage
            })
            .ok();
        ThreadedStage {
            jobs: worker.is_some().then_some(jobs),
            done,
            worker,
            inner: None,
        }
    }

    /// The stage back, once [`BlockStage::finish`] has run (joins the worker if not).
    pub fn into_inner(mut self) -> Option<PredictStage> {
        self.finish();
        self.inner.take()
    }
}

impl BlockStage for ThreadedStage {
    fn process(&mut self, block: &SampleBlock) -> Result<(), LiveError> {
        match self.inner.as_mut() {
            Some(s) => s.process(block),
            None => self
                .submit(&Arc::new(block.clone()), Instant::now())
                .map(|_| ()),
        }
    }

    fn submit(
        &mut self,
        block: &Arc<SampleBlock>,
        arrived: Instant,
    ) -> Result<Option<Duration>, LiveError> {
        if let Some(jobs) = &self.jobs
            && jobs.send((block.clone(), arrived)).is_ok()
        {
            return Ok(None);
        }
        match self.inner.as_mut() {
            Some(s) => s.submit(block, arrived),
            None => Err(LiveError {
                what: "prediction".into(),
                source: "the prediction thread is gone".into(),
            }),
        }
    }

    fn take_completed(&mut self, lags: &mut Vec<Duration>) -> Option<LiveError> {
        let mut error = None;
        while let Ok(d) = self.done.try_recv() {
            match d {
                Done::Lags(l) => lags.extend(l),
                Done::Error(e) => {
                    error.get_or_insert(e);
                }
            }
        }
        error
    }

    fn finish(&mut self) {
        self.jobs = None;
        if let Some(w) = self.worker.take()
            && let Ok(stage) = w.join()
        {
            self.inner = Some(stage);
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::{Arc, Mutex};

    use wormtouch::channels::synthetic::Dimple;
    use wormtouch::sources::serial::ChannelBlock;

    use super::*;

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
        assert_ne!(scene_a.mechanics_key(), scene_b.mechanics_key());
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
                LiveEvent::SceneApplied { from_t_s, .. } => Some(*from_t_s),
                LiveEvent::SceneFailed(why) => panic!("scene failed: {why}"),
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
        assert_eq!(swap.scene_key, scene_b.key());
        let k_swap = fed
            .iter()
            .position(|b| b.t0_ns == swap.at_ns)
            .expect("the swap is at a block's first sample");
        assert!(
            (1..lost as usize).contains(&k_swap),
            "swap at block {k_swap}"
        );
        assert_eq!(applied(), Some(swap.at_ns as f64 * 1e-9));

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
}
