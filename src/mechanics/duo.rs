//! Two-way fork–join on a kept helper thread that spins between jobs.
//!
//! The mechanics solve alternates short parallel sections (an assembly colour, the two
//! halves of a factorization: 0.1–5 ms each) with short sequential ones. Measured on the
//! 2-core machine (`probe_tree_factor`, docs/mechanics.md): a rayon join started from
//! outside the pool waited 50–100 µs for the first worker, and the second half often
//! started only after the first had finished (≈ 1 ms later): the idle worker sleeps and
//! the virtual CPU takes that long to wake. [`join`] instead hands the second closure to
//! one helper thread that keeps spinning for [`SPIN`] after each job before it parks, so
//! back-to-back sections find it awake; the caller runs the first closure itself, and takes
//! the second back where the helper has not started it by then (a busy machine: the
//! helper then parks at once instead of spinning, for [`LOADED_FOR`]).
//!
//! One process-wide helper, started on first use where the rayon pool has two threads or
//! more; a caller that finds it busy (another thread is using it) runs both closures
//! itself, so concurrent solves stay correct, only sequential.

use std::any::Any;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU32, AtomicU64, Ordering};
use std::sync::{Condvar, Mutex, MutexGuard, OnceLock};
use std::time::{Duration, Instant};

/// How long the helper spins for the next job after finishing one.
const SPIN: Duration = Duration::from_millis(10);

/// After the caller had to take jobs back from a spinning helper `LOADED_AFTER_MISSES`
/// times in a row (it had not started them: it got no CPU), the helper parks at once
/// instead of spinning, for this long: the machine is busy, and a spinning helper would take the CPU from the caller (measured with one
/// other busy process on the 2-core machine: fast 0.72–0.86 s instead of 0.34–0.39 s when
/// it kept spinning).
const LOADED_FOR: Duration = Duration::from_millis(200);

/// Take-backs in a row from a spinning helper that mark the machine busy (on the idle
/// machine a single one happens now and then: the helper's virtual CPU is late).
const LOADED_AFTER_MISSES: u32 = 3;

/// How long a caller that is done with its own half gives a spinning helper to claim the
/// other before it takes it back.
const CLAIM_WAIT: Duration = Duration::from_micros(20);

/// How long a caller spins for the helper to finish before it blocks.
const WAIT_SPIN: Duration = Duration::from_micros(50);

const IDLE: u8 = 0;
const POSTED: u8 = 1;
const RUNNING: u8 = 2;
const DONE: u8 = 3;

/// A type-erased job: a pointer to the caller's closure slot, valid until the caller
/// has seen `DONE` or taken the job back (the caller waits for one of them).
#[derive(Clone, Copy)]
struct JobPtr {
    data: *mut (),
    run: unsafe fn(*mut ()),
}

// SAFETY: the closure behind `data` is `Send` (required by `join`) and is run by the
// helper only while the caller waits.
unsafe impl Send for JobPtr {}

struct Helper {
    /// Held by the caller that uses the helper (try-locked; a busy helper is skipped).
    busy: AtomicBool,
    /// IDLE → POSTED (caller) → RUNNING (helper) → DONE (helper) → IDLE (caller), or
    /// POSTED → IDLE where the caller takes the job back before the helper started it.
    state: AtomicU8,
    job: Mutex<Option<JobPtr>>,
    /// The helper parks here when it has spun for `SPIN` without a job.
    parked: Mutex<bool>,
    wake: Condvar,
    /// The caller blocks here (after `WAIT_SPIN`) until the job is done.
    waiting: Mutex<bool>,
    done: Condvar,
    /// Jobs taken back in a row from a spinning helper.
    misses: AtomicU32,
    /// When the machine was last found busy (`LOADED_AFTER_MISSES` in a row), ns since
    /// `epoch`.
    last_take_back_ns: AtomicU64,
    epoch: Instant,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

fn helper() -> Option<&'static Helper> {
    static HELPER: OnceLock<Option<&'static Helper>> = OnceLock::new();
    *HELPER.get_or_init(|| {
        // the rayon pool's size is the process's parallelism setting
        // (`RAYON_NUM_THREADS=1` makes the mechanics sequential, for measurements)
        if rayon::current_num_threads() < 2 {
            return None;
        }
        let h: &'static Helper = Box::leak(Box::new(Helper {
            busy: AtomicBool::new(false),
            state: AtomicU8::new(IDLE),
            job: Mutex::new(None),
            parked: Mutex::new(false),
            wake: Condvar::new(),
            waiting: Mutex::new(false),
            done: Condvar::new(),
            misses: AtomicU32::new(0),
            last_take_back_ns: AtomicU64::new(0),
            epoch: Instant::now(),
        }));
        std::thread::Builder::new()
            .name("wormtouch-duo".into())
            .spawn(move || h.serve())
            .ok()
            .map(|_| h)
    })
}

impl Helper {
    fn now_ns(&self) -> u64 {
        self.epoch.elapsed().as_nanos() as u64
    }

    /// True while the last take-back is recent (the machine is busy).
    fn loaded(&self) -> bool {
        let t = self.last_take_back_ns.load(Ordering::Relaxed);
        t > 0 && self.now_ns().saturating_sub(t) < LOADED_FOR.as_nanos() as u64
    }

    /// Parks until a job is posted.
    fn park(&self) {
        let mut parked = lock(&self.parked);
        *parked = true;
        while self.state.load(Ordering::Acquire) != POSTED {
            parked = self.wake.wait(parked).unwrap_or_else(|e| e.into_inner());
        }
        *parked = false;
    }

    fn serve(&self) {
        loop {
            // wait for a job: spin (yielding now and then) unless the machine is busy
            let t0 = Instant::now();
            let spin = !self.loaded();
            let mut spins = 0u32;
            while self.state.load(Ordering::Acquire) != POSTED {
                spins = spins.wrapping_add(1);
                if !spin {
                    self.park();
                } else if spins.is_multiple_of(64) {
                    if t0.elapsed() > SPIN {
                        self.park();
                    } else {
                        std::thread::yield_now();
                    }
                } else {
                    std::hint::spin_loop();
                }
            }
            // claim it (the caller may have taken it back meanwhile)
            if self
                .state
                .compare_exchange(POSTED, RUNNING, Ordering::AcqRel, Ordering::Acquire)
                .is_err()
            {
                continue;
            }
            let job = lock(&self.job).take();
            if let Some(job) = job {
                // SAFETY: the poster waits for DONE before the closure goes out of scope.
                unsafe { (job.run)(job.data) };
            }
            let waiting = lock(&self.waiting);
            self.state.store(DONE, Ordering::Release);
            if *waiting {
                self.done.notify_one();
            }
        }
    }

    /// Waits for the running job: spins for `WAIT_SPIN`, then blocks.
    fn wait_done(&self) {
        let t0 = Instant::now();
        while self.state.load(Ordering::Acquire) != DONE {
            if t0.elapsed() > WAIT_SPIN {
                let mut waiting = lock(&self.waiting);
                *waiting = true;
                while self.state.load(Ordering::Acquire) != DONE {
                    waiting = self.done.wait(waiting).unwrap_or_else(|e| e.into_inner());
                }
                *waiting = false;
                return;
            }
            std::hint::spin_loop();
        }
    }
}

/// The closure slot the helper runs: the closure, then its result (or panic).
struct Slot<B, RB> {
    f: Option<B>,
    out: Option<Result<RB, Box<dyn Any + Send>>>,
}

unsafe fn run_slot<B: FnOnce() -> RB, RB>(p: *mut ()) {
    // SAFETY: `p` points to the `Slot<B, RB>` of the waiting caller.
    let slot = unsafe { &mut *(p as *mut Slot<B, RB>) };
    if let Some(f) = slot.f.take() {
        slot.out = Some(catch_unwind(AssertUnwindSafe(f)));
    }
}

/// Runs `a` on the calling thread and `b` on the helper at the same time; returns both
/// results. Where the helper has not started `b` by the time `a` is done (it is parked, or
/// the machine is busy), the caller takes `b` back and runs it itself, so a join never
/// waits for a helper that cannot run. A panic in either is resumed on the caller (after
/// both have finished).
pub(crate) fn join<A, B, RA, RB>(a: A, b: B) -> (RA, RB)
where
    A: FnOnce() -> RA,
    B: FnOnce() -> RB + Send,
    RB: Send,
{
    let Some(h) = helper().filter(|h| {
        h.busy
            .compare_exchange(false, true, Ordering::Acquire, Ordering::Relaxed)
            .is_ok()
    }) else {
        let ra = a();
        return (ra, b());
    };
    let mut slot: Slot<B, RB> = Slot {
        f: Some(b),
        out: None,
    };
    *lock(&h.job) = Some(JobPtr {
        data: &mut slot as *mut Slot<B, RB> as *mut (),
        run: run_slot::<B, RB>,
    });
    let posted = Instant::now();
    h.state.store(POSTED, Ordering::Release);
    let was_parked = *lock(&h.parked);
    if was_parked {
        h.wake.notify_one();
    }
    let ra = catch_unwind(AssertUnwindSafe(a));
    if !was_parked {
        // a spinning helper claims a job within a microsecond or two on an idle machine;
        // give it `CLAIM_WAIT` from the post (when `a` was shorter than that)
        while h.state.load(Ordering::Acquire) == POSTED && posted.elapsed() < CLAIM_WAIT {
            std::hint::spin_loop();
        }
    }
    if h.state
        .compare_exchange(POSTED, IDLE, Ordering::AcqRel, Ordering::Acquire)
        .is_ok()
    {
        // taken back: the helper never saw the job. A helper that was spinning and still
        // did not start it did not get a CPU: the machine is busy. (A parked one may just
        // be slow to wake.)
        lock(&h.job).take();
        if !was_parked && h.misses.fetch_add(1, Ordering::Relaxed) + 1 >= LOADED_AFTER_MISSES {
            h.last_take_back_ns
                .store(h.now_ns().max(1), Ordering::Relaxed);
        }
        // SAFETY: the slot is ours again (the helper did not claim it).
        unsafe { run_slot::<B, RB>(&mut slot as *mut Slot<B, RB> as *mut ()) };
    } else {
        h.misses.store(0, Ordering::Relaxed);
        h.wait_done();
        h.state.store(IDLE, Ordering::Release);
    }
    h.busy.store(false, Ordering::Release);
    let rb = slot
        .out
        .take()
        .unwrap_or_else(|| Err(Box::new("duo job did not run")));
    match (ra, rb) {
        (Ok(ra), Ok(rb)) => (ra, rb),
        (Err(p), _) | (_, Err(p)) => resume_unwind(p),
    }
}

/// A slice shared by the two halves of a [`join`] (or the threads of any fork) that
/// touch disjoint parts of it: the element assembly adds at distinct positions, the tree
/// factorization writes distinct supernode blocks and reads finished ones.
/// It holds the exclusive borrow of the slice (`'a`), so the slice cannot be used or
/// freed while it is shared.
pub(crate) struct DisjointSlice<'a> {
    ptr: *mut f64,
    len: usize,
    _borrow: std::marker::PhantomData<&'a mut [f64]>,
}

// SAFETY: every access goes through the unsafe methods below, whose callers guarantee
// that no position is written by one thread while another accesses it.
unsafe impl Sync for DisjointSlice<'_> {}
unsafe impl Send for DisjointSlice<'_> {}

impl<'a> DisjointSlice<'a> {
    /// Shares `v` while the returned value lives (it keeps `v` mutably borrowed).
    pub fn new(v: &'a mut [f64]) -> DisjointSlice<'a> {
        DisjointSlice {
            ptr: v.as_mut_ptr(),
            len: v.len(),
            _borrow: std::marker::PhantomData,
        }
    }

    /// Adds `v` at `i`.
    ///
    /// SAFETY: no other thread may access position `i` during the call.
    #[inline]
    pub unsafe fn add(&self, i: usize, v: f64) {
        assert!(i < self.len);
        // SAFETY: in bounds (checked) and not shared (the caller's contract).
        unsafe { *self.ptr.add(i) += v };
    }

    /// `range` for writing.
    ///
    /// SAFETY: no other thread may access `range` during the borrow.
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn range_mut(&self, range: std::ops::Range<usize>) -> &mut [f64] {
        assert!(range.start <= range.end && range.end <= self.len);
        // SAFETY: in bounds (checked); exclusive by the caller's contract.
        unsafe { std::slice::from_raw_parts_mut(self.ptr.add(range.start), range.len()) }
    }

    /// `range` for reading.
    ///
    /// SAFETY: no thread may write `range` during the borrow.
    pub unsafe fn range(&self, range: std::ops::Range<usize>) -> &[f64] {
        assert!(range.start <= range.end && range.end <= self.len);
        // SAFETY: in bounds (checked); not written by the caller's contract.
        unsafe { std::slice::from_raw_parts(self.ptr.add(range.start), range.len()) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn join_runs_both_and_returns_their_results() {
        let mut v = vec![0u64; 1000];
        let (lo, hi) = v.split_at_mut(500);
        let (a, b) = join(
            || {
                lo.iter_mut().enumerate().for_each(|(i, x)| *x = i as u64);
                1
            },
            || {
                hi.iter_mut()
                    .enumerate()
                    .for_each(|(i, x)| *x = 500 + i as u64);
                2
            },
        );
        assert_eq!((a, b), (1, 2));
        assert!(v.iter().enumerate().all(|(i, x)| *x == i as u64));
        // many back-to-back joins, and nested use from two threads (one falls back)
        let total: u64 = std::thread::scope(|s| {
            let t = s.spawn(|| (0..200).map(|k| join(|| k, || k + 1).1).sum::<u64>());
            let here: u64 = (0..200).map(|k| join(|| k, || k + 1).0).sum();
            here + t.join().unwrap()
        });
        assert_eq!(total, (0..200).sum::<u64>() * 2 + 200);
    }

    /// Joins whose first half is instant race the helper's claim against the caller's
    /// take-back (both paths run here); every result must come back once, with a busy
    /// thread beside them so that some claims are late.
    #[test]
    fn claims_and_take_backs_return_every_result() {
        let stop = AtomicBool::new(false);
        std::thread::scope(|s| {
            s.spawn(|| {
                let mut x = 0u64;
                while !stop.load(Ordering::Relaxed) {
                    x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
                }
                x
            });
            for k in 0..3000u64 {
                let spin = (k % 7) * 200;
                let (a, b) = join(
                    || k,
                    || {
                        let mut v = k;
                        for _ in 0..spin {
                            v = std::hint::black_box(v.wrapping_add(1));
                        }
                        v
                    },
                );
                assert_eq!((a, b), (k, k + spin));
            }
            stop.store(true, Ordering::Relaxed);
        });
    }

    #[test]
    fn a_panic_in_the_helper_reaches_the_caller() {
        let r = catch_unwind(|| join(|| 1, || -> u32 { panic!("helper job") }));
        assert!(r.is_err());
        // the helper is usable afterwards
        assert_eq!(join(|| 3, || 4), (3, 4));
    }
}
