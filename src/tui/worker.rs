//! The model worker: predictions computed off the UI thread, latest request wins.
//!
//! Like gitui's `AsyncSingleJob`, each slot (scene A, comparison scene B) holds at most one
//! pending request; a newer one replaces it, and the computation in flight is stopped at its
//! next progress report. Results are cached by scene key and stimulus hash, so going back
//! to a scene already seen redraws at once. The worker talks to the app only through
//! [`WorkerMsg`]s on a bounded channel; progress messages are dropped when the app is
//! behind (the next one will say more), results never are.

use std::collections::{HashMap, VecDeque};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use sha2::{Digest, Sha256};

use super::model::{
    Control, ModelError, ModelInput, ModelProgress, ModelResult, PredictionProvider,
};

/// Which prediction a request is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Slot {
    /// The main scene.
    A,
    /// The comparison scene.
    B,
}

impl Slot {
    fn index(self) -> usize {
        match self {
            Slot::A => 0,
            Slot::B => 1,
        }
    }
}

/// A request for a prediction.
#[derive(Debug, Clone)]
pub struct ModelRequest {
    /// Generation: the app keeps only the result of its latest request per slot.
    pub generation: u64,
    /// Which prediction this is.
    pub slot: Slot,
    /// Scene and stimulus.
    pub input: ModelInput,
}

impl ModelRequest {
    /// Cache key: the scene's key plus a hash of the stimulus and its rate; an error when
    /// the scene has no key.
    pub fn cache_key(&self) -> Result<String, crate::scene::SceneError> {
        let mut h = Sha256::new();
        h.update(self.input.scene.key()?.as_bytes());
        h.update(self.input.sample_rate_hz.to_le_bytes());
        h.update([u8::from(self.input.force_clamp)]);
        for v in self.input.depth_um.iter() {
            h.update(v.to_le_bytes());
        }
        Ok(hex::encode(h.finalize()))
    }
}

/// What the worker tells the app.
#[derive(Debug, Clone)]
pub enum WorkerMsg {
    /// A computation started or advanced.
    Progress {
        /// Slot of the request.
        slot: Slot,
        /// Its generation.
        generation: u64,
        /// How far it is.
        progress: ModelProgress,
    },
    /// A prediction is ready.
    Done {
        /// Slot of the request.
        slot: Slot,
        /// Its generation.
        generation: u64,
        /// The prediction.
        result: Arc<ModelResult>,
        /// True when it came from the cache.
        cached: bool,
        /// Time from the request to the result.
        elapsed: Duration,
    },
    /// The model failed for this request.
    Failed {
        /// Slot of the request.
        slot: Slot,
        /// Its generation.
        generation: u64,
        /// The error, for the status bar.
        error: String,
    },
}

#[derive(Default)]
struct Mailbox {
    pending: [Option<(ModelRequest, Instant)>; 2],
    shutdown: bool,
}

struct Shared {
    mailbox: Mutex<Mailbox>,
    wake: Condvar,
}

/// Handle to the worker thread; dropping it stops the thread.
pub struct Worker {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
    /// Messages from the worker.
    pub messages: Receiver<WorkerMsg>,
}

/// Results kept in memory, oldest dropped first.
const CACHE_ENTRIES: usize = 32;
/// Capacity of the message channel.
const CHANNEL_CAPACITY: usize = 64;

impl Worker {
    /// Starts the worker thread around `provider`.
    pub fn spawn(provider: Box<dyn PredictionProvider>) -> std::io::Result<Worker> {
        let shared = Arc::new(Shared {
            mailbox: Mutex::new(Mailbox::default()),
            wake: Condvar::new(),
        });
        let (tx, rx) = sync_channel(CHANNEL_CAPACITY);
        let thread_shared = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("wormtouch-model".into())
            .spawn(move || worker_loop(provider, thread_shared, tx))?;
        Ok(Worker {
            shared,
            thread: Some(thread),
            messages: rx,
        })
    }

    /// Submits a request; an older pending request for the same slot is dropped and a
    /// computation in flight for that slot stops at its next progress report.
    pub fn submit(&self, request: ModelRequest) {
        if let Ok(mut mb) = self.shared.mailbox.lock() {
            let i = request.slot.index();
            mb.pending[i] = Some((request, Instant::now()));
        }
        self.shared.wake.notify_all();
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        if let Ok(mut mb) = self.shared.mailbox.lock() {
            mb.shutdown = true;
        }
        self.shared.wake.notify_all();
        // Not joined: a computation in flight stops at its next progress report, and
        // quitting must not wait for a long solve between two reports.
        drop(self.thread.take());
    }
}

fn superseded(shared: &Shared, slot: Slot) -> bool {
    shared
        .mailbox
        .lock()
        .map(|mb| mb.shutdown || mb.pending[slot.index()].is_some())
        .unwrap_or(true)
}

fn worker_loop(
    mut provider: Box<dyn PredictionProvider>,
    shared: Arc<Shared>,
    tx: SyncSender<WorkerMsg>,
) {
    let mut cache: HashMap<String, Arc<ModelResult>> = HashMap::new();
    let mut order: VecDeque<String> = VecDeque::new();
    loop {
        let (request, started) = {
            let Ok(mut mb) = shared.mailbox.lock() else {
                return;
            };
            loop {
                if mb.shutdown {
                    return;
                }
                if let Some(job) = mb.pending[0].take().or_else(|| mb.pending[1].take()) {
                    break job;
                }
                mb = match shared.wake.wait(mb) {
                    Ok(g) => g,
                    Err(_) => return,
                };
            }
        };
        let (slot, generation) = (request.slot, request.generation);
        let key = match request.cache_key() {
            Ok(key) => key,
            Err(e) => {
                let msg = WorkerMsg::Failed {
                    slot,
                    generation,
                    error: e.to_string(),
                };
                if tx.send(msg).is_err() {
                    return;
                }
                continue;
            }
        };
        if let Some(hit) = cache.get(&key) {
            let msg = WorkerMsg::Done {
                slot,
                generation,
                result: Arc::clone(hit),
                cached: true,
                elapsed: started.elapsed(),
            };
            if tx.send(msg).is_err() {
                return;
            }
            continue;
        }
        let mut observer = |progress: ModelProgress| {
            match tx.try_send(WorkerMsg::Progress {
                slot,
                generation,
                progress,
            }) {
                Ok(()) | Err(TrySendError::Full(_)) => {}
                Err(TrySendError::Disconnected(_)) => return Control::Stop,
            }
            if superseded(&shared, slot) {
                Control::Stop
            } else {
                Control::Continue
            }
        };
        let outcome = provider.predict(&request.input, &mut observer);
        let msg = match outcome {
            Ok(result) => {
                let result = Arc::new(result);
                cache.insert(key.clone(), Arc::clone(&result));
                order.push_back(key);
                while order.len() > CACHE_ENTRIES {
                    if let Some(old) = order.pop_front() {
                        cache.remove(&old);
                    }
                }
                WorkerMsg::Done {
                    slot,
                    generation,
                    result,
                    cached: false,
                    elapsed: started.elapsed(),
                }
            }
            Err(ModelError::Cancelled) => continue,
            Err(ModelError::Failed(error)) => WorkerMsg::Failed {
                slot,
                generation,
                error,
            },
        };
        if tx.send(msg).is_err() {
            return;
        }
    }
}
