//! The long protocol the live tests stream: `sweeps` one-second sweeps every second
//! (`#[path]` module of `tests/live.rs` and `tests/live_load.rs`; not a test target).

use std::path::{Path, PathBuf};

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
