//! The prediction stage of a live session (`wormtouch live`): command volts → depth →
//! [`Predictor`], one block of the stream at a time. It is the [`BlockStage`] that
//! `sources::live::LiveSession` drives; it lives here, not in `sources`, because it needs
//! the later stages (mechanics, channels) that `sources` must not know.
//!
//! [`ThreadedStage`] runs it on its own thread so that the prediction never holds up the
//! session (recording) or the reader (decoding): blocks are queued, and whatever queued
//! up while a prediction ran is pushed as one batch (one ensemble step for many blocks,
//! which is where the time goes at small blocks). Batching does not change the numbers:
//! the predictor gives the same samples however the stimulus is cut.

use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, Sender, TryRecvError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::shed::{Backlog, Plan, ShedConfig, ShedPolicy, ShedStatus};
use super::{ChannelOpen, PredictOptions, PredictionBlock, Predictor};
use crate::mechanics::DeformationLibrary;
use crate::rig::RigSettings;
use crate::scene::Scene;
use crate::sources::TraceKind;
use crate::sources::live::{BlockStage, LiveError};
use crate::sources::serial::SampleBlock;
use crate::stimulus::CommandToDepth;

/// Longest run of lost samples filled (holding the last depth) so the model's time stays
/// aligned with the device clock; a longer gap is filled only this far.
pub const MAX_FILL_SAMPLES: u64 = 100_000;

/// Where each block's prediction goes (the live view), with the resting current of the
/// predictor that made it (pA: its ensemble adapted at depth 0).
pub type PredictionSink = Box<dyn FnMut(&SampleBlock, &PredictionBlock, Option<f64>) + Send>;

/// What the stage says about a scene change (the live view shows it in its status bar).
#[derive(Clone)]
pub enum StageEvent {
    /// The scene sent from the view is being prepared in the background (mechanics,
    /// ensemble).
    SceneProgress {
        /// What is being computed.
        stage: String,
        /// Fraction done, 0–1.
        fraction: f64,
    },
    /// The new scene's predictor now runs.
    SceneApplied {
        /// What runs now (realizations, preset).
        what: String,
        /// Device time of the first sample the new scene predicts, s (the samples before
        /// it are the old scene's prediction): [`SceneSwap::at_ns`].
        from_t_s: f64,
        /// The new scene's deformation library (the view redraws its profile from it).
        library: Arc<DeformationLibrary>,
        /// The new scene's neuron angle, rad.
        neuron_angle_rad: f64,
    },
    /// The scene could not be prepared; the old one keeps predicting.
    SceneFailed(String),
}

impl std::fmt::Debug for StageEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StageEvent::SceneProgress { stage, fraction } => f
                .debug_struct("SceneProgress")
                .field("stage", stage)
                .field("fraction", fraction)
                .finish(),
            StageEvent::SceneApplied { what, from_t_s, .. } => f
                .debug_struct("SceneApplied")
                .field("what", what)
                .field("from_t_s", from_t_s)
                .finish_non_exhaustive(),
            StageEvent::SceneFailed(why) => f.debug_tuple("SceneFailed").field(why).finish(),
        }
    }
}

/// Where the progress of a scene change goes (the live view's status bar).
pub type SceneSink = Arc<dyn Fn(StageEvent) + Send + Sync>;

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

/// The resting current of a fresh predictor, pA: a copy started (adapted) at depth 0
/// (what the view draws the prediction's baseline at).
pub fn resting_current_pa(p: &Predictor) -> Option<f64> {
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
    /// and sent to the view ([`StageEvent::SceneApplied`]).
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
            // A scene without a mechanics key is prepared afresh, and its predictor reports why.
            let same_mechanics = matches!(
                (scene.mechanics_key(), setup.scene.mechanics_key()),
                (Ok(a), Ok(b)) if a == b
            );
            let old_library = setup.library.clone();
            let options = setup.options.clone();
            let dt_ns = self.predictor.as_ref().map_or(100_000, |(dt, _)| *dt);
            let library = changes.library.clone();
            let status = changes.status.clone();
            std::thread::spawn(move || {
                let report = |stage: &str, fraction: f64| {
                    status(StageEvent::SceneProgress {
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
                            scene_key: p.predictor.scene_key().to_string(),
                        });
                        (changes.status)(StageEvent::SceneApplied {
                            what: format!(
                                "{} realizations, {} preset",
                                p.predictor.ensemble().realizations().len(),
                                p.setup.scene.mechanics.preset
                            ),
                            from_t_s: at_ns as f64 * 1e-9,
                            library: p.setup.library.clone(),
                            neuron_angle_rad: p.setup.scene.neuron.angle_deg.to_radians(),
                        });
                        self.setup = Some(p.setup);
                        self.predictor = Some((p.dt_ns, p.predictor));
                        self.resting_pa = p.resting_pa;
                    }
                    Err(e) => (changes.status)(StageEvent::SceneFailed(e)),
                }
            }
            Ok(_) => {} // superseded
            Err(TryRecvError::Empty) => {}
            Err(TryRecvError::Disconnected) => {
                changes.pending = None;
                (changes.status)(StageEvent::SceneFailed(
                    "the scene's preparation stopped".into(),
                ));
            }
        }
    }

    /// Realizations of the predictor built now (None before it is built, or without
    /// prediction).
    pub fn full_realizations(&self) -> Option<usize> {
        self.predictor
            .as_ref()
            .map(|(_, p)| p.ensemble().realizations().len())
    }

    /// Predicts from the first `n` realizations from now on ([`Predictor::set_active_realizations`]).
    pub fn set_active_realizations(&mut self, n: usize) {
        if let Some((_, p)) = self.predictor.as_mut() {
            p.set_active_realizations(n);
        }
    }

    /// Leaves `blocks` unpredicted (load shedding): the predictor does not see them, and
    /// the next block predicted follows them without filling them in (the model's time
    /// skips the stretch).
    pub fn skip_batch(&mut self, blocks: &[&SampleBlock]) {
        for block in blocks {
            if let Some(command_v) = block.channel(TraceKind::Command) {
                self.next_t0_ns = Some(block.t0_ns + block.len() as u64 * block.dt_ns.max(1));
                if let Some(&last) = command_v.last() {
                    self.last_command_v = last;
                }
            }
        }
    }

    /// Forgets where the stream was, so the next block is not filled back to it (blocks
    /// between were never given to the stage).
    pub fn resync(&mut self) {
        self.next_t0_ns = None;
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

/// Most blocks a shedding [`ThreadedStage`] holds queued (10 s of 100-sample blocks at
/// 10 kHz, ≈ 2 MB); a block arriving at a full queue is left unpredicted, and counted.
pub const MAX_QUEUED_BLOCKS: usize = 1024;

enum Done {
    Lags(Vec<Duration>),
    Error(LiveError),
}

/// What a shedding [`ThreadedStage`] is doing, read from any thread.
#[derive(Clone)]
pub struct ShedHandle {
    status: Arc<Mutex<ShedStatus>>,
    not_queued: Arc<AtomicU64>,
}

impl ShedHandle {
    /// The shedding status now, with the blocks left unpredicted at a full queue.
    pub fn status(&self) -> ShedStatus {
        let mut s = self
            .status
            .lock()
            .map(|s| s.clone())
            .unwrap_or_else(|e| e.into_inner().clone());
        s.queue_full_blocks = self.not_queued.load(Ordering::Relaxed);
        s
    }
}

/// A [`PredictStage`] on its own thread: [`BlockStage::submit`] only queues the block, the
/// worker predicts whatever has queued up as one batch, and the lags (arrival to the end
/// of the block's prediction) come back through [`BlockStage::take_completed`].
///
/// Spawned with a [`ShedConfig`] ([`ThreadedStage::spawn_shedding`]), it keeps the lag
/// within the budget when the machine is busy ([`super::shed`]): each batch is planned
/// from its oldest block's wait and the measured cost, predicted from fewer
/// realizations, or left unpredicted; and the queue holds at most
/// [`MAX_QUEUED_BLOCKS`]. Submitting never waits: the session (the recording) is never
/// held up by the prediction.
pub struct ThreadedStage {
    jobs: Option<Sender<(Arc<SampleBlock>, Instant)>>,
    done: Receiver<Done>,
    worker: Option<JoinHandle<PredictStage>>,
    inner: Option<PredictStage>,
    queued: Arc<AtomicUsize>,
    max_queued: usize,
    shed: Option<ShedHandle>,
}

impl ThreadedStage {
    /// Moves `stage` (with its sinks) onto a worker thread; every block is predicted from
    /// every realization, however late.
    pub fn spawn(stage: PredictStage) -> ThreadedStage {
        Self::spawn_with(stage, None)
    }

    /// Moves `stage` onto a worker thread that sheds load to keep within `config`'s
    /// lag budget.
    pub fn spawn_shedding(stage: PredictStage, config: ShedConfig) -> ThreadedStage {
        Self::spawn_with(stage, Some(config))
    }

    fn spawn_with(mut stage: PredictStage, config: Option<ShedConfig>) -> ThreadedStage {
        let (jobs, queue) = std::sync::mpsc::channel::<(Arc<SampleBlock>, Instant)>();
        let (report, done) = std::sync::mpsc::channel();
        let queued = Arc::new(AtomicUsize::new(0));
        let max_queued = if config.is_some() {
            MAX_QUEUED_BLOCKS
        } else {
            usize::MAX
        };
        let mut policy = config.map(|c| ShedPolicy::new(c, stage.full_realizations().unwrap_or(1)));
        let shed = policy.as_ref().map(|p| ShedHandle {
            status: Arc::new(Mutex::new(p.status())),
            not_queued: Arc::new(AtomicU64::new(0)),
        });
        let (worker_queued, worker_shed) = (queued.clone(), shed.clone());
        let worker = std::thread::Builder::new()
            .name("wormtouch-predict".into())
            .spawn(move || {
                let mut failed = false;
                let mut batch = Vec::new();
                let mut seen_not_queued = 0;
                while let Ok(first) = queue.recv() {
                    batch.clear();
                    batch.push(first);
                    while batch.len() < MAX_BATCH_BLOCKS {
                        match queue.try_recv() {
                            Ok(job) => batch.push(job),
                            Err(TryRecvError::Empty | TryRecvError::Disconnected) => break,
                        }
                    }
                    worker_queued.fetch_sub(batch.len(), Ordering::Relaxed);
                    let mut predicted = true;
                    if !failed {
                        let blocks: Vec<&SampleBlock> = batch.iter().map(|(b, _)| &**b).collect();
                        if let Some(h) = &worker_shed {
                            let n = h.not_queued.load(Ordering::Relaxed);
                            if n != seen_not_queued {
                                seen_not_queued = n;
                                stage.resync();
                            }
                        }
                        let plan = match (policy.as_mut(), stage.full_realizations()) {
                            (Some(p), Some(full)) => {
                                p.set_full(full);
                                let samples = blocks.iter().map(|b| b.len()).sum();
                                let span_ns: u64 =
                                    blocks.iter().map(|b| b.len() as u64 * b.dt_ns).sum();
                                Some(p.plan(&Backlog {
                                    oldest_wait_s: batch[0].1.elapsed().as_secs_f64(),
                                    samples,
                                    blocks: blocks.len(),
                                    span_s: span_ns as f64 * 1e-9,
                                }))
                            }
                            _ => None,
                        };
                        let result = match plan {
                            Some(Plan::Skip) => {
                                stage.skip_batch(&blocks);
                                predicted = false;
                                Ok(())
                            }
                            Some(Plan::Predict { realizations }) => {
                                stage.set_active_realizations(realizations);
                                let started = Instant::now();
                                let r = stage.process_batch(&blocks);
                                if let Some(p) = policy.as_mut() {
                                    let span_ns: u64 =
                                        blocks.iter().map(|b| b.len() as u64 * b.dt_ns).sum();
                                    p.measured(
                                        realizations,
                                        span_ns as f64 * 1e-9,
                                        started.elapsed().as_secs_f64(),
                                    );
                                }
                                r
                            }
                            None => stage.process_batch(&blocks),
                        };
                        if let (Some(p), Some(h)) = (policy.as_ref(), &worker_shed)
                            && let Ok(mut s) = h.status.lock()
                        {
                            *s = p.status();
                        }
                        if let Err(e) = result {
                            failed = true;
                            let _ = report.send(Done::Error(e));
                        }
                    }
                    if predicted {
                        let lags = batch.iter().map(|(_, t)| t.elapsed()).collect();
                        let _ = report.send(Done::Lags(lags));
                    }
                }
                stage
            })
            .ok();
        ThreadedStage {
            jobs: worker.is_some().then_some(jobs),
            done,
            worker,
            inner: None,
            queued,
            max_queued,
            shed,
        }
    }

    /// What the shedding is doing (None when spawned without it).
    pub fn shed_handle(&self) -> Option<ShedHandle> {
        self.shed.clone()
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
        if let Some(jobs) = &self.jobs {
            if self.queued.load(Ordering::Relaxed) >= self.max_queued {
                if let Some(h) = &self.shed {
                    h.not_queued.fetch_add(1, Ordering::Relaxed);
                }
                return Ok(None);
            }
            self.queued.fetch_add(1, Ordering::Relaxed);
            if jobs.send((block.clone(), arrived)).is_ok() {
                return Ok(None);
            }
            self.queued.fetch_sub(1, Ordering::Relaxed);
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
