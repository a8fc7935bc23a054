//! A sweep as a Slurm job array: `sweep --slurm` writes the array script, `sbatch --wait`
//! runs its 4 tasks, `gather` merges them, and the table equals a local run of the same
//! plan. Needs a Slurm controller (`.ci/slurm-up` starts a single-node one); without
//! `sbatch` on PATH or a controller that answers, the test says so and passes, except under
//! CI (`CI` set), where it fails.

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "support/sweep.rs"]
mod support;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use support::{gathered, gathered_csv, said, sweep, tiny_plan, wormtouch};

/// Why Slurm cannot be used here, if it cannot.
fn slurm_missing() -> Option<String> {
    let on_path = |name: &str| {
        std::env::var_os("PATH")
            .is_some_and(|p| std::env::split_paths(&p).any(|d| d.join(name).is_file()))
    };
    for tool in ["sbatch", "scontrol", "scancel"] {
        if !on_path(tool) {
            return Some(format!("`{tool}` is not on PATH"));
        }
    }
    let ping = Command::new("scontrol")
        .arg("ping")
        .stdin(Stdio::null())
        .output();
    match ping {
        Ok(o) if o.status.success() && String::from_utf8_lossy(&o.stdout).contains("UP") => None,
        Ok(o) => Some(format!(
            "no Slurm controller answers `scontrol ping`: {}",
            String::from_utf8_lossy(&o.stdout).trim()
        )),
        Err(e) => Some(format!("`scontrol ping` failed: {e}")),
    }
}

#[test]
fn a_four_task_array_gathers_to_the_local_run() {
    if let Some(why) = slurm_missing() {
        // CI starts a controller (.ci/run calls .ci/slurm-up): there a missing one fails.
        assert!(
            std::env::var_os("CI").is_none(),
            "no Slurm under CI: {why} (bash .ci/slurm-up starts one)"
        );
        eprintln!("skipping the Slurm array test: {why} (bash .ci/slurm-up starts one)");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let plan = tiny_plan(dir.path());
    let cluster = dir.path().join("cluster");
    let o = sweep(
        &plan,
        &cluster,
        &[
            "--slurm".as_ref(),
            "--sbatch".as_ref(),
            "--time=00:10:00".as_ref(),
        ],
    );
    assert!(o.status.success(), "{}", said(&o));
    let script = cluster.join("sweep.sbatch");
    assert!(
        std::fs::read_to_string(&script)
            .unwrap()
            .contains("--array=0-3")
    );

    let mut sbatch = Command::new("sbatch")
        .arg("--wait")
        .arg("--parsable")
        .arg(&script)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Bounded: a queue that never runs the array fails the test instead of hanging it.
    let started = Instant::now();
    let status = loop {
        if let Some(s) = sbatch.try_wait().unwrap() {
            break s;
        }
        if started.elapsed() > Duration::from_secs(300) {
            let _ = sbatch.kill();
            let _ = Command::new("scancel")
                .args(["--name", "wormtouch-sweep"])
                .status();
            panic!("the array did not finish within 300 s");
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    let out = sbatch.wait_with_output().unwrap();
    let logs: String = (0..4)
        .map(|k| {
            let err =
                std::fs::read_to_string(cluster.join(format!("logs/{k}.err"))).unwrap_or_default();
            format!("task {k} stderr: {err}\n")
        })
        .collect();
    assert!(
        status.success(),
        "sbatch --wait: {status:?} {}\n{logs}",
        String::from_utf8_lossy(&out.stderr)
    );

    let o = wormtouch(["gather".as_ref(), cluster.as_os_str()]);
    assert!(o.status.success(), "{}\n{logs}", said(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("4 tasks: 4 ok, 0 failed, 0 missing"));

    let local = dir.path().join("local");
    let o = wormtouch([
        "sweep".as_ref(),
        plan.as_os_str(),
        "--out".as_ref(),
        local.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", said(&o));
    assert_eq!(gathered(&cluster)["records"], gathered(&local)["records"]);
    assert_eq!(gathered_csv(&cluster), gathered_csv(&local));
    // Each array task wrote its own shard, on the node Slurm gave it.
    for k in 0..4 {
        let shard: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(cluster.join(format!("shards/{k}.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(shard["status"], "ok");
        assert!(shard["info"]["host"].is_string());
    }
}
