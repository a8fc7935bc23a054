//! A tmux server of its own for an end-to-end test of the real binary in a terminal:
//! start a session, send keys, read the screen, wait for text. Shared by `tests/tui.rs` and
//! `tests/live.rs` (`#[path]` module; not a test target of its own).

use std::process::Command;
use std::time::{Duration, Instant};

/// One tmux server (`-L socket`) and the session the test drives (`target`); the server is
/// killed on drop.
pub struct Tmux {
    /// Socket name, unique per test and process.
    pub socket: String,
    /// The session the keys and screen reads go to.
    pub target: &'static str,
    /// How long `wait_for` / `wait_without` wait before failing with the screen.
    pub timeout: Duration,
}

impl Tmux {
    /// Starts a tmux server of its own (socket `wormtouch-{name}-{pid}`) with one detached
    /// session `target` of `cols` × `rows` running `script` in a shell.
    pub fn start(
        name: &str,
        target: &'static str,
        (cols, rows): (u16, u16),
        timeout: Duration,
        script: &str,
    ) -> Tmux {
        let tmux = Tmux {
            socket: format!("wormtouch-{name}-{}", std::process::id()),
            target,
            timeout,
        };
        let (cols, rows) = (cols.to_string(), rows.to_string());
        tmux.run(&[
            "new-session",
            "-d",
            "-s",
            target,
            "-x",
            &cols,
            "-y",
            &rows,
            script,
        ]);
        tmux
    }

    /// Runs `tmux -L socket ARGS`, returns its stdout.
    pub fn run(&self, args: &[&str]) -> String {
        let out = Command::new("tmux")
            .arg("-L")
            .arg(&self.socket)
            .args(args)
            .output()
            .expect("tmux runs (install it: apt-get install tmux; .ci/setup does)");
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    /// The visible screen of the session.
    pub fn screen(&self) -> String {
        self.run(&["capture-pane", "-p", "-t", self.target])
    }

    /// Sends keys to the session.
    pub fn keys(&self, keys: &[&str]) {
        let mut args = vec!["send-keys", "-t", self.target];
        args.extend_from_slice(keys);
        self.run(&args);
    }

    /// Waits until the screen shows `text`; panics with the screen after the timeout.
    pub fn wait_for(&self, text: &str) -> String {
        let deadline = Instant::now() + self.timeout;
        loop {
            let s = self.screen();
            if s.contains(text) {
                return s;
            }
            assert!(
                Instant::now() < deadline,
                "screen never showed {text:?}:\n{s}"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Waits until the screen no longer shows `text`.
    #[allow(dead_code)] // used by tests/tui.rs only
    pub fn wait_without(&self, text: &str) {
        let deadline = Instant::now() + self.timeout;
        while self.screen().contains(text) {
            assert!(Instant::now() < deadline, "screen kept showing {text:?}");
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

/// Checks the last screen of a script ending `echo EXITED $?; stty -a; echo STTY-DONE`:
/// the program exited 0 and left the terminal in canonical mode with echo.
#[allow(dead_code)] // not every test target uses it
pub fn assert_exited_and_restored(s: &str) {
    assert!(s.contains("EXITED 0"), "{s}");
    let words: Vec<&str> = s.split_whitespace().collect();
    assert!(
        words.contains(&"icanon") && words.contains(&"echo"),
        "terminal not restored:\n{s}"
    );
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = Command::new("tmux")
            .args(["-L", &self.socket, "kill-server"])
            .output();
    }
}
