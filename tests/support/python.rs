//! Whether the Python readers a cross-check needs are installed (`tests/nwb.rs`,
//! `tests/heka/`).

use std::process::Command;

/// Whether `python3 -c IMPORTS` succeeds. When it does not, the cross-check is skipped with
/// a notice naming `what` — except under CI (`CI` set), where `.ci/setup` installs
/// `.ci/requirements.txt` and a missing reader is a failure.
pub fn python_ready(imports: &str, what: &str) -> bool {
    let out = Command::new("python3").args(["-c", imports]).output();
    let ok = out.as_ref().map(|o| o.status.success()).unwrap_or(false);
    if !ok {
        let why = match &out {
            Ok(o) => String::from_utf8_lossy(&o.stderr).trim().to_string(),
            Err(e) => format!("python3: {e}"),
        };
        assert!(
            std::env::var_os("CI").is_none(),
            "CI is set but python3 with {what} (.ci/requirements.txt) is missing: {why}"
        );
        eprintln!("NOTICE: skipping the {what} cross-read: python3 with {what} not found: {why}");
    }
    ok
}
