//! Two-way fork–join on a kept helper thread that spins between jobs.
//!
//! The mechanics solve alternates short parallel sections (an assembly colour, the two
//! halves of a factorization: 0.1–5 ms each) with short sequential ones. Measured on the
//! 2-core machine (`probe_tree_factor`, docs/mechanics.md): a rayon join started from
//! outside the pool waited 50–100 µs for the first worker, and the second half often
//! started only after the first had finished (≈ 1 ms later): the idle worker sleeps and
//! the virtual CPU takes that long to wake. [`join`] instead hands the second closure to
//! one helper thread that keeps spinning for [`SPIN`] after each job before it parks, so
//! back-to-back sections find it awake; the caller runs the first closure itself.
//!
//! One process-wide helper, started on first use where the rayon pool has two threads or
//! more; a caller that finds it busy (another thread is using it) runs both closures
//! itself, so concurrent solves stay correct, only sequential.

use std::any::Any;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::{Condvar, Mutex, OnceLock};
use std::time::{Duration, Instant};

/// How long the helper spins for the next job after finishing one.
const SPIN: Duration = Duration::from_millis(10);

const IDLE: u8 = 0;
const POSTED: u8 = 1;
const DONE: u8 = 2;

/// A type-erased job: a pointer to the caller's closure slot, valid until the caller
/// has seen `DONE` (the caller waits for it before returning).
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
    state: AtomicU8,
    job: Mutex<Option<JobPtr>>,
    /// The helper parks here when it has spun for `SPIN` without a job.
    parked: Mutex<bool>,
    wake: Condvar,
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
        }));
        std::thread::Builder::new()
            .name("wormtouch-duo".into())
            .spawn(move || h.serve())
            .ok()
            .map(|_| h)
    })
}

impl Helper {
    fn serve(&self) {
        loop {
            let t0 = Instant::now();
            let mut spins = 0u32;
            while self.state.load(Ordering::Acquire) != POSTED {
                spins = spins.wrapping_add(1);
                if spins.is_multiple_of(64) {
                    if t0.elapsed() > SPIN {
                        let mut parked = self.parked.lock().unwrap_or_else(|e| e.into_inner());
                        *parked = true;
                        while *parked && self.state.load(Ordering::Acquire) != POSTED {
                            parked = self.wake.wait(parked).unwrap_or_else(|e| e.into_inner());
                        }
                        *parked = false;
                        break;
                    }
                    std::thread::yield_now();
                } else {
                    std::hint::spin_loop();
                }
            }
            if self.state.load(Ordering::Acquire) != POSTED {
                continue;
            }
            let job = self.job.lock().unwrap_or_else(|e| e.into_inner()).take();
            if let Some(job) = job {
                // SAFETY: the poster waits for DONE before the closure goes out of scope.
                unsafe { (job.run)(job.data) };
            }
            self.state.store(DONE, Ordering::Release);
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
/// results. A panic in either is resumed on the caller (after both have finished).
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
    *h.job.lock().unwrap_or_else(|e| e.into_inner()) = Some(JobPtr {
        data: &mut slot as *mut Slot<B, RB> as *mut (),
        run: run_slot::<B, RB>,
    });
    h.state.store(POSTED, Ordering::Release);
    {
        let parked = h.parked.lock().unwrap_or_else(|e| e.into_inner());
        if *parked {
            h.wake.notify_one();
        }
    }
    let ra = catch_unwind(AssertUnwindSafe(a));
    let mut spins = 0u32;
    while h.state.load(Ordering::Acquire) != DONE {
        spins = spins.wrapping_add(1);
        if spins.is_multiple_of(64) {
            std::thread::yield_now();
        } else {
            std::hint::spin_loop();
        }
    }
    h.state.store(IDLE, Ordering::Release);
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
pub(crate) struct DisjointSlice {
    ptr: *mut f64,
    len: usize,
}

// SAFETY: every access goes through the unsafe methods below, whose callers guarantee
// that no position is written by one thread while another accesses it.
unsafe impl Sync for DisjointSlice {}
unsafe impl Send for DisjointSlice {}

impl DisjointSlice {
    /// Shares `v` for the lifetime of the returned value's use (the borrow of `v` is held
    /// by the caller's scope).
    pub fn new(v: &mut [f64]) -> DisjointSlice {
        DisjointSlice {
            ptr: v.as_mut_ptr(),
            len: v.len(),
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

    #[test]
    fn a_panic_in_the_helper_reaches_the_caller() {
        let r = catch_unwind(|| join(|| 1, || -> u32 { panic!("helper job") }));
        assert!(r.is_err());
        // the helper is usable afterwards
        assert_eq!(join(|| 3, || 4), (3, 4));
    }
}
