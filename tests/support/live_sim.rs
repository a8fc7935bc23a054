//! What the live tests share: the board simulator on a pseudo-terminal and the long
//! protocol they stream (`#[path]` module of `tests/live.rs` and `tests/live_load.rs`; not
//! a test target).

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// Starts `device-sim --pty` with extra arguments; returns it and the path it printed (the
/// terminal's, or its `--link`). A simulator that prints no path is killed and its stderr
/// shown.
pub fn spawn_sim(protocol: &Path, extra: &[&str]) -> (Child, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_wormtouch"))
        .arg("device-sim")
        .arg("--protocol")
        .arg(protocol)
        .arg("--pty")
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn device-sim");
    let stdout = child.stdout.take().expect("stdout");
    let mut line = String::new();
    BufReader::new(stdout)
        .read_line(&mut line)
        .expect("pty path");
    let path = line.trim().to_string();
    if !path.starts_with('/') {
        let _ = child.kill();
        let err = child
            .wait_with_output()
            .map(|o| String::from_utf8_lossy(&o.stderr).into_owned())
            .unwrap_or_default();
        panic!("device-sim printed {line:?}; stderr: {err}");
    }
    (child, path)
}

/// A protocol of `sweeps` one-second sweeps (a 0.5 s step to 5 µm) every second.
pub fn write_long_protocol(dir: &Path, sweeps: u64) -> PathBuf {
    let path = dir.join("long.toml");
    std::fs::write(
        &path,
        format!(
            r#"name = "long run"
sample_rate_hz = 10000
[[segment]]
kind = "hold"
depth_um = 0.0
duration_ms = 250.0
[[segment]]
kind = "step"
to_um = 5.0
duration_ms = 500.0
[[segment]]
kind = "step"
to_um = 0.0
duration_ms = 250.0
[sweeps]
count = {sweeps}
interval_ms = 1000.0
"#
        ),
    )
    .unwrap();
    path
}
