//! Files that other processes may read or build at the same time: written whole or not at
//! all ([`write_atomic`]), and built once across processes ([`build_once`], with the lock
//! file of [`lock`]).
//!
//! The deformation-library cache, the pressure fits' force grids and the sweep's shards
//! are shared by concurrent tasks (a Slurm array, a local sweep on every core): a reader
//! must never see half a file, two writers must never interleave, and two tasks that need
//! the same library should solve it once, the other waiting for it.

pub mod lock;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

pub use lock::{BuildLock, LockState};

/// A temporary name beside `path` that no other writer uses: process id and a counter of
/// this process (threads of one process get different names).
fn temp_name(path: &Path) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let name = path
        .file_name()
        .map_or_else(|| "file".into(), |s| s.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.tmp{}.{n}", std::process::id()))
}

/// Writes `bytes` to `path` atomically: into a temporary file beside it (unique to this
/// process and call), flushed to disk, then renamed over `path`. A reader sees the old
/// file, no file, or the whole new one; concurrent writers of the same path leave one of
/// their files whole. Creates the parent directory. The temporary file is removed on error.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    if let Some(dir) = path.parent()
        && !dir.as_os_str().is_empty()
    {
        std::fs::create_dir_all(dir)?;
    }
    let tmp = temp_name(path);
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// The lock file that guards building `target`: `target` with `.lock` appended.
pub fn lock_path(target: &Path) -> PathBuf {
    let mut s = target.as_os_str().to_owned();
    s.push(".lock");
    PathBuf::from(s)
}

/// How [`build_once`] got its value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Origin {
    /// Read from the target file (already there, or written by another process while
    /// this one waited).
    Loaded,
    /// Built by this call (and stored).
    Built,
}

/// Why [`build_once`] failed.
#[derive(Debug, thiserror::Error)]
pub enum BuildOnceError<E> {
    /// Building or storing failed.
    #[error(transparent)]
    Build(E),
    /// The lock file could not be created, read or removed.
    #[error("{path}: {source}")]
    Lock {
        /// The lock file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Another process held the lock, alive, for longer than the wait allows.
    #[error("{path}: held by {holder} for more than {waited_s:.0} s")]
    Timeout {
        /// The lock file.
        path: String,
        /// Who holds it (`host pid`).
        holder: String,
        /// How long this call waited, s.
        waited_s: f64,
    },
}

/// How long [`build_once`] waits for another builder, at most (6 h: longer than any
/// library build; a builder that died is noticed much sooner, see [`lock`]).
pub const MAX_WAIT_S: f64 = 6.0 * 3600.0;

/// The value stored at `target`, built at most once across processes.
///
/// `load` reads the target (`None`: absent or unusable); `build` computes the value and
/// `store` writes it (with [`write_atomic`]). Protocol: load; else create the lock file
/// `target.lock` with `create_new` (one process wins); the winner loads again (another
/// may have finished in between), else builds, stores, and removes the lock, refreshing
/// its time stamp every [`lock::HEARTBEAT_S`] while it builds. The others poll until the
/// lock is gone and load the target; if the winner failed (no target), the next one
/// takes the lock and builds. A lock whose holder is dead (same host, no such process) or
/// silent (no heartbeat for [`lock::STALE_S`], e.g. a node that went down) is broken.
///
/// A lock held by this very process (another thread) is not waited for: that thread may
/// be the one waiting on this one's work (rayon runs queued jobs while it waits), so this
/// one builds too, and the atomic store keeps the file whole. Within one process, avoid
/// the duplicate by building each target once before fanning out.
pub fn build_once<T, E>(
    target: &Path,
    mut load: impl FnMut() -> Option<T>,
    build: impl FnOnce() -> Result<T, E>,
    store: impl FnOnce(&T) -> Result<(), E>,
) -> Result<(T, Origin), BuildOnceError<E>> {
    build_once_waiting(target, &mut load, build, store, MAX_WAIT_S)
}

/// [`build_once`] with the longest wait given, s.
pub fn build_once_waiting<T, E>(
    target: &Path,
    load: &mut dyn FnMut() -> Option<T>,
    build: impl FnOnce() -> Result<T, E>,
    store: impl FnOnce(&T) -> Result<(), E>,
    max_wait_s: f64,
) -> Result<(T, Origin), BuildOnceError<E>> {
    let lock_file = lock_path(target);
    let lock_err = |source| BuildOnceError::Lock {
        path: lock_file.display().to_string(),
        source,
    };
    let started = std::time::Instant::now();
    let mut poll = std::time::Duration::from_millis(20);
    loop {
        if let Some(v) = load() {
            return Ok((v, Origin::Loaded));
        }
        match BuildLock::acquire(&lock_file).map_err(lock_err)? {
            LockState::Acquired(guard) => {
                if let Some(v) = load() {
                    drop(guard);
                    return Ok((v, Origin::Loaded));
                }
                let value = guard.while_held(build).map_err(BuildOnceError::Build)?;
                store(&value).map_err(BuildOnceError::Build)?;
                guard.release().map_err(lock_err)?;
                return Ok((value, Origin::Built));
            }
            LockState::HeldByThisProcess => {
                let value = build().map_err(BuildOnceError::Build)?;
                store(&value).map_err(BuildOnceError::Build)?;
                return Ok((value, Origin::Built));
            }
            LockState::Held { holder } => {
                let waited_s = started.elapsed().as_secs_f64();
                if waited_s > max_wait_s {
                    return Err(BuildOnceError::Timeout {
                        path: lock_file.display().to_string(),
                        holder,
                        waited_s,
                    });
                }
                std::thread::sleep(poll);
                poll = (poll * 2).min(std::time::Duration::from_millis(250));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn write_atomic_replaces_whole_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sub").join("x.bin");
        write_atomic(&p, b"first").unwrap();
        write_atomic(&p, b"second, longer").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"second, longer");
        let names: Vec<_> = std::fs::read_dir(p.parent().unwrap())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("x.bin")]);
    }

    #[test]
    fn concurrent_writers_leave_one_whole_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("shared.bin");
        std::thread::scope(|s| {
            for k in 0..8u8 {
                let p = &p;
                s.spawn(move || {
                    for _ in 0..20 {
                        write_atomic(p, &vec![k; 100_000]).unwrap();
                    }
                });
            }
        });
        let bytes = std::fs::read(&p).unwrap();
        assert_eq!(bytes.len(), 100_000);
        assert!(bytes.iter().all(|&b| b == bytes[0]), "interleaved writes");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn build_once_loads_what_is_there_and_builds_what_is_not() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("v.txt");
        let load = || std::fs::read_to_string(&target).ok();
        let store = |v: &String| write_atomic(&target, v.as_bytes());
        let (v, o) = build_once(&target, load, || Ok("built".to_string()), store).unwrap();
        assert_eq!((v.as_str(), o), ("built", Origin::Built));
        assert!(!lock_path(&target).exists(), "lock left behind");
        let (v, o) = build_once(
            &target,
            || std::fs::read_to_string(&target).ok(),
            || Err(std::io::Error::other("must not build")),
            |_| Ok(()),
        )
        .unwrap();
        assert_eq!((v.as_str(), o), ("built", Origin::Loaded));
    }

    #[test]
    fn a_failed_build_releases_the_lock() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("v.txt");
        let r = build_once(
            &target,
            || None::<String>,
            || Err(std::io::Error::other("solver failed")),
            |_| Ok(()),
        );
        assert!(r.unwrap_err().to_string().contains("solver failed"));
        assert!(!lock_path(&target).exists(), "lock left behind");
    }

    #[test]
    fn a_live_foreign_lock_is_waited_for_until_the_limit() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("v.txt");
        // A lock of another host, fresh: alive as far as this host can tell.
        std::fs::write(lock_path(&target), "other-host 1 token\n").unwrap();
        let t = std::time::Instant::now();
        let r = build_once_waiting(
            &target,
            &mut || None::<String>,
            || Ok("x".to_string()),
            |_| Ok::<(), std::io::Error>(()),
            0.3,
        );
        let e = r.unwrap_err().to_string();
        assert!(e.contains("held by other-host 1"), "{e}");
        assert!(t.elapsed().as_secs_f64() >= 0.3);
    }
}
