//! The lock file of [`super::build_once`]: created with `create_new` (exactly one process
//! succeeds, on a local file system and on NFS v3+), holding `host pid token`, its
//! modification time refreshed every [`HEARTBEAT_S`] while its holder builds.
//!
//! A lock is broken (removed, then taken again with `create_new`) when its holder is
//! known to be gone: on this host, no process with its pid; anywhere, no heartbeat for
//! [`STALE_S`]. Breaking re-reads the lock first and removes it only if it is still the
//! one judged stale; two processes breaking the same stale lock at once can at worst both
//! build, which the atomic store makes harmless.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, SystemTime};

/// How often a holder refreshes its lock's time stamp, s.
pub const HEARTBEAT_S: f64 = 2.0;

/// A lock not refreshed for this long is taken to be abandoned, s.
pub const STALE_S: f64 = 60.0;

/// What [`BuildLock::acquire`] found.
#[derive(Debug)]
pub enum LockState {
    /// This call created the lock; it is removed when the guard is released or dropped.
    Acquired(BuildLock),
    /// Another thread of this process holds it.
    HeldByThisProcess,
    /// Another process holds it, alive as far as can be told.
    Held {
        /// `host pid` of the holder.
        holder: String,
    },
}

/// A held lock file.
#[derive(Debug)]
pub struct BuildLock {
    path: PathBuf,
    contents: String,
    released: bool,
}

/// This host's name (`unknown` where it cannot be read).
pub fn host_name() -> String {
    nix::unistd::gethostname()
        .ok()
        .and_then(|h| h.into_string().ok())
        .unwrap_or_else(|| "unknown".to_string())
}

/// Whether a process with this pid exists on this host.
fn process_alive(pid: i32) -> bool {
    use nix::errno::Errno;
    match nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid), None) {
        Ok(()) => true,
        Err(Errno::ESRCH) => false,
        Err(_) => true, // EPERM: exists, owned by someone else
    }
}

/// The parsed contents of a lock file.
struct Holder {
    host: String,
    pid: i32,
}

fn parse_holder(text: &str) -> Option<Holder> {
    let mut it = text.split_whitespace();
    let host = it.next()?.to_string();
    let pid = it.next()?.parse().ok()?;
    Some(Holder { host, pid })
}

impl BuildLock {
    /// Tries to take the lock at `path` once (no waiting). Breaks a stale lock and tries
    /// again. Errors are I/O errors other than "the lock exists".
    pub fn acquire(path: &Path) -> std::io::Result<LockState> {
        static TOKEN: AtomicU64 = AtomicU64::new(0);
        if let Some(dir) = path.parent()
            && !dir.as_os_str().is_empty()
        {
            std::fs::create_dir_all(dir)?;
        }
        let host = host_name();
        let pid = std::process::id();
        let contents = format!("{host} {pid} {}\n", TOKEN.fetch_add(1, Ordering::Relaxed));
        for _ in 0..3 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(path)
            {
                Ok(mut f) => {
                    if let Err(e) = f.write_all(contents.as_bytes()).and_then(|()| f.sync_all()) {
                        let _ = std::fs::remove_file(path);
                        return Err(e);
                    }
                    return Ok(LockState::Acquired(BuildLock {
                        path: path.to_path_buf(),
                        contents,
                        released: false,
                    }));
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                Err(e) => return Err(e),
            }
            let Some((text, modified)) = read_lock(path)? else {
                continue; // released between the two calls: try again
            };
            let holder = parse_holder(&text);
            let age_s = SystemTime::now()
                .duration_since(modified)
                .map_or(0.0, |d| d.as_secs_f64());
            // A holder that has not written its line yet is young: wait for it.
            let stale = match &holder {
                Some(h) if h.host == host && h.pid == pid as i32 => {
                    return Ok(LockState::HeldByThisProcess);
                }
                Some(h) if h.host == host => !process_alive(h.pid) || age_s > STALE_S,
                _ => age_s > STALE_S,
            };
            if !stale {
                let holder = holder.map_or_else(
                    || "a process starting up".to_string(),
                    |h| format!("{} {}", h.host, h.pid),
                );
                return Ok(LockState::Held { holder });
            }
            // Break it only if it is still the lock judged stale.
            if let Some((again, _)) = read_lock(path)?
                && again == text
            {
                match std::fs::remove_file(path) {
                    Ok(()) => {}
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                    Err(e) => return Err(e),
                }
            }
        }
        Ok(LockState::Held {
            holder: "contended".to_string(),
        })
    }

    /// Runs `f` while refreshing the lock's time stamp every [`HEARTBEAT_S`] from a
    /// helper thread, so waiters can tell a long build from a dead one.
    pub fn while_held<R>(&self, f: impl FnOnce() -> R) -> R {
        let (stop, stopped) = std::sync::mpsc::channel::<()>();
        std::thread::scope(|s| {
            let path = &self.path;
            s.spawn(move || {
                let period = Duration::from_secs_f64(HEARTBEAT_S);
                while let Err(std::sync::mpsc::RecvTimeoutError::Timeout) =
                    stopped.recv_timeout(period)
                {
                    if let Ok(file) = std::fs::File::options().write(true).open(path) {
                        let _ = file.set_modified(SystemTime::now());
                    }
                }
            });
            let r = f();
            drop(stop);
            r
        })
    }

    /// Removes the lock file (if it is still this lock).
    pub fn release(mut self) -> std::io::Result<()> {
        self.released = true;
        self.remove()
    }

    fn remove(&self) -> std::io::Result<()> {
        match read_lock(&self.path)? {
            Some((text, _)) if text == self.contents => match std::fs::remove_file(&self.path) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
                _ => Ok(()),
            },
            _ => Ok(()),
        }
    }
}

impl Drop for BuildLock {
    fn drop(&mut self) {
        if !self.released {
            let _ = self.remove();
        }
    }
}

/// The lock's text and modification time; `None` when there is no lock file.
fn read_lock(path: &Path) -> std::io::Result<Option<(String, SystemTime)>> {
    let meta = match std::fs::metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e),
    };
    match std::fs::read_to_string(path) {
        Ok(text) => Ok(Some((text, meta.modified()?))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_acquirer_wins_and_release_removes_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.lock");
        let LockState::Acquired(lock) = BuildLock::acquire(&p).unwrap() else {
            panic!("first acquire must win");
        };
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.starts_with(&format!("{} {} ", host_name(), std::process::id())));
        // The same process asking again is told so (it must not wait on itself).
        assert!(matches!(
            BuildLock::acquire(&p).unwrap(),
            LockState::HeldByThisProcess
        ));
        lock.release().unwrap();
        assert!(!p.exists());
    }

    #[test]
    fn a_dead_holder_on_this_host_is_broken() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.lock");
        // A pid that existed and is gone: a child that has exited and been reaped.
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        std::fs::write(&p, format!("{} {dead} 0\n", host_name())).unwrap();
        assert!(matches!(
            BuildLock::acquire(&p).unwrap(),
            LockState::Acquired(_)
        ));
    }

    #[test]
    fn a_silent_foreign_holder_is_broken_and_a_fresh_one_is_not() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.lock");
        std::fs::write(&p, "node17 4242 0\n").unwrap();
        match BuildLock::acquire(&p).unwrap() {
            LockState::Held { holder } => assert_eq!(holder, "node17 4242"),
            other => panic!("a fresh foreign lock must be held, got {other:?}"),
        }
        let old = SystemTime::now() - Duration::from_secs_f64(STALE_S + 5.0);
        std::fs::File::options()
            .write(true)
            .open(&p)
            .unwrap()
            .set_modified(old)
            .unwrap();
        assert!(matches!(
            BuildLock::acquire(&p).unwrap(),
            LockState::Acquired(_)
        ));
    }

    #[test]
    fn the_heartbeat_refreshes_the_time_stamp() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.lock");
        let LockState::Acquired(lock) = BuildLock::acquire(&p).unwrap() else {
            panic!("must win");
        };
        let old = SystemTime::now() - Duration::from_secs(100);
        std::fs::File::options()
            .write(true)
            .open(&p)
            .unwrap()
            .set_modified(old)
            .unwrap();
        lock.while_held(|| std::thread::sleep(Duration::from_secs_f64(HEARTBEAT_S + 0.5)));
        let age = SystemTime::now()
            .duration_since(std::fs::metadata(&p).unwrap().modified().unwrap())
            .unwrap();
        assert!(age.as_secs_f64() < HEARTBEAT_S + 1.0, "age {age:?}");
    }
}
