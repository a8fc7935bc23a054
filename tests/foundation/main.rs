//! Public-CLI tests of the foundation commands: `protocol show`, `inspect`, `qc`, `convert`
//! and `calibrate`.

// Test code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod cli_calibrate;
mod cli_convert;
mod cli_inspect;
mod cli_protocol;
mod cli_qc;

use std::process::{Command, Output};

/// Runs the built `wormtouch` binary from the repository root.
pub fn wormtouch(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_wormtouch"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run wormtouch")
}

/// Stdout as text.
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A Patchmaster bundle copied into `tests/data/heka/`, as a path relative to the
/// repository root (where [`wormtouch`] runs).
pub fn heka_sample(name: &str) -> String {
    let path = format!("tests/data/heka/{name}");
    assert!(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join(&path)
            .exists(),
        "missing sample {path}"
    );
    path
}
