//! Helpers of the sweep tests (`tests/sweep.rs`, `tests/slurm.rs`): a tiny plan, running
//! the binary, reading the gathered table.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A file of the repository.
pub fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// Writes a 4-row prediction plan on the analytic dimple (2 seeds × the step and ramp
/// families, 2 realizations each) into `dir` and returns its path.
pub fn tiny_plan(dir: &Path) -> PathBuf {
    let text = format!(
        r#"kind = "predict"
library = "dimple"
protocols = [{:?}, {:?}]
[set]
"channels.realizations" = 2
[grid]
"channels.seed" = [1, 2]
"#,
        repo("protocols/steps_1_to_10um.toml").display().to_string(),
        repo("protocols/ramps_8um.toml").display().to_string(),
    );
    let path = dir.join("tiny.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs `wormtouch ARGS...`.
pub fn wormtouch<I, S>(args: I) -> Output
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    Command::new(env!("CARGO_BIN_EXE_wormtouch"))
        .args(args)
        .output()
        .unwrap()
}

/// `wormtouch sweep PLAN --out OUT EXTRA...`.
pub fn sweep(plan: &Path, out: &Path, extra: &[&std::ffi::OsStr]) -> Output {
    let mut args: Vec<&std::ffi::OsStr> = vec![
        "sweep".as_ref(),
        plan.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ];
    args.extend_from_slice(extra);
    wormtouch(args)
}

/// stdout and stderr of a run, for assertion messages.
pub fn said(o: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// DIR/gathered.json, parsed.
pub fn gathered(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("gathered.json")).unwrap()).unwrap()
}

/// DIR/gathered.csv.
pub fn gathered_csv(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("gathered.csv")).unwrap()
}
