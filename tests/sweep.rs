//! `wormtouch sweep` and `wormtouch gather` without Slurm: a local run equals each task run
//! alone and gathered; the records equal predictions made through the library directly; a
//! failed task is listed with its error and the command that re-runs it; processes that
//! share a cache build one library; `--slurm` writes an array over every row.

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "support/sweep.rs"]
mod support;

use std::sync::Arc;

use support::{gathered, gathered_csv, repo, said, sweep, tiny_plan, wormtouch};
use wormtouch::channels::EnsembleOptions;
use wormtouch::channels::synthetic::Dimple;
use wormtouch::predict::{PeakKind, PredictOptions, predict_sweep};
use wormtouch::protocol::Protocol;
use wormtouch::scene::Scene;

#[test]
fn a_local_run_equals_every_task_alone_then_gather_and_the_library_directly() {
    let dir = tempfile::tempdir().unwrap();
    let plan = tiny_plan(dir.path());
    let local = dir.path().join("local");
    let o = sweep(&plan, &local, &[]);
    assert!(o.status.success(), "{}", said(&o));
    let split = dir.path().join("split");
    for k in 0..4 {
        let task = k.to_string();
        let o = sweep(
            &plan,
            &split,
            &[
                "--task".as_ref(),
                task.as_ref(),
                "--threads".as_ref(),
                "1".as_ref(),
            ],
        );
        assert!(o.status.success(), "task {k}: {}", said(&o));
    }
    let o = wormtouch(["gather".as_ref(), split.as_os_str()]);
    assert!(o.status.success(), "{}", said(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("4 tasks: 4 ok, 0 failed, 0 missing"));
    let (a, b) = (gathered(&local), gathered(&split));
    assert_eq!(a["records"], b["records"]);
    assert_eq!(gathered_csv(&local), gathered_csv(&split));
    assert!(split.join("gathered.png").exists() && split.join("gathered.svg").exists());

    // 2 seeds × (10 steps + the ramp family's sweeps), in task order.
    let records = a["records"].as_array().unwrap();
    let ramps = Protocol::from_file(&repo("protocols/ramps_8um.toml"))
        .unwrap()
        .sweeps()
        .len();
    assert_eq!(records.len(), 2 * (10 + ramps));
    // Each record against a prediction through the library's own API.
    let mut checked = 0;
    for (seed, protocol) in [
        (1u64, "protocols/steps_1_to_10um.toml"),
        (2, "protocols/ramps_8um.toml"),
    ] {
        let mut scene = Scene::default();
        scene.channels.seed = seed;
        scene.channels.realizations = 2;
        let p = Protocol::from_file_with_rig(&repo(protocol), &scene.rig).unwrap();
        let sweeps = p.sweeps();
        let motions: Vec<Vec<f64>> = sweeps
            .iter()
            .map(|s| s.motion(&scene.rig).unwrap())
            .collect();
        let deepest = motions.iter().flatten().fold(0.0f64, |m, &w| m.max(w));
        let w_max = (deepest + 0.5).ceil();
        let lib = Arc::new(Dimple::default().library(w_max, (w_max / 0.25) as usize + 1));
        let options = PredictOptions {
            ensemble: EnsembleOptions::fast(),
            variance: false,
        };
        for (k, (s, depth)) in sweeps.iter().zip(&motions).enumerate() {
            let pred =
                predict_sweep(&scene, lib.clone(), depth, s.sample_rate_hz, &options).unwrap();
            let on = pred
                .peaks
                .iter()
                .filter(|q| q.kind == PeakKind::On)
                .max_by(|a, b| a.current_pa.abs().total_cmp(&b.current_pa.abs()))
                .unwrap();
            let rec = records
                .iter()
                .find(|r| {
                    r["channels.seed"] == seed
                        && r["protocol"].as_str().unwrap().ends_with(protocol)
                        && r["sweep"] == k + 1
                })
                .unwrap();
            assert_eq!(rec["peak_on_pa"].as_f64().unwrap(), on.current_pa, "{rec}");
            let top = depth.iter().fold(0.0f64, |m, &w| m.max(w));
            assert_eq!(rec["depth_max_um"].as_f64().unwrap(), top);
            checked += 1;
        }
    }
    assert_eq!(checked, 10 + ramps);
    // The step family's peaks grow with the step (1 … 10 µm), inward (negative).
    let steps: Vec<f64> = records
        .iter()
        .filter(|r| r["channels.seed"] == 1 && r["protocol"].as_str().unwrap().contains("steps"))
        .map(|r| r["peak_on_pa"].as_f64().unwrap())
        .collect();
    assert_eq!(steps.len(), 10);
    assert!(
        steps[0] < 0.0 && steps.windows(2).all(|w| w[1] <= w[0]),
        "{steps:?}"
    );
}

#[test]
fn a_failed_task_is_listed_with_its_error_and_its_command() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("broken.mcap");
    std::fs::write(&bad, b"\x89MCAP0\r\nnot really an mcap file").unwrap();
    let plan = dir.path().join("measure.toml");
    std::fs::write(
        &plan,
        format!(
            "kind = \"measure\"\nrecordings = [{:?}, \"broken.mcap\"]\n",
            repo("recordings/demo.mcap").display().to_string()
        ),
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = sweep(&plan, &out, &[]);
    assert_eq!(o.status.code(), Some(1), "{}", said(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("2 tasks: 1 ok, 1 failed, 0 missing"),
        "{stdout}"
    );
    let g = gathered(&out);
    let failed = g["failed"].as_array().unwrap();
    assert_eq!(failed.len(), 1);
    assert_eq!(failed[0]["task"], 1);
    let error = failed[0]["error"].as_str().unwrap();
    assert!(error.contains("broken.mcap"), "{error}");
    let rerun = failed[0]["rerun"].as_str().unwrap();
    assert!(rerun.ends_with("--task 1"), "{rerun}");
    // The demo's rows are there, each with its recording.
    let records = g["records"].as_array().unwrap();
    assert!(!records.is_empty());
    assert!(
        records
            .iter()
            .all(|r| r["task"] == 0 && r["peak_pa"].is_number())
    );
    // Its command, run as printed (without the binary's name), fails the same way alone.
    let args: Vec<String> = shell_words(rerun)[1..].to_vec();
    let o = wormtouch(&args);
    assert_eq!(o.status.code(), Some(1), "{}", said(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("broken.mcap"));
    // A task whose shard is gone is listed as missing, and gather fails.
    std::fs::remove_file(out.join("shards/0.json")).unwrap();
    let o = wormtouch(["gather".as_ref(), out.as_os_str()]);
    assert_eq!(o.status.code(), Some(1));
    let g = gathered(&out);
    assert_eq!(g["missing"][0]["task"], 0);
    assert!(g["records"].as_array().unwrap().is_empty());
}
/// Splits a command line quoted by `shell_quote` (plain words and '...' words).
fn shell_words(s: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut any = false;
    for c in s.chars() {
        match c {
            '\'' => {
                quoted = !quoted;
                any = true;
            }
            ' ' if !quoted => {
                if any || !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                }
                any = false;
            }
            c => cur.push(c),
        }
    }
    if any || !cur.is_empty() {
        out.push(cur);
    }
    out
}
#[test]
fn concurrent_tasks_sharing_a_cache_build_one_library_and_agree_with_a_local_run() {
    let dir = tempfile::tempdir().unwrap();
    let plan = dir.path().join("fe.toml");
    std::fs::write(
        &plan,
        format!(
            "kind = \"predict\"\nprotocols = [{:?}]\n[set]\n\"mechanics.preset\" = \"fast\"\n\
        \"channels.realizations\" = 1\n[grid]\n\"channels.seed\" = [1, 2, 3]\n",
            repo("protocols/steps_1_to_10um.toml").display().to_string()
        ),
    )
    .unwrap();
    let cache = dir.path().join("cache");
    let out = dir.path().join("tasks");
    // The manifest first (as --slurm writes it), then three tasks at once.
    let o = sweep(&plan, &out, &["--slurm".as_ref()]);
    assert!(o.status.success(), "{}", said(&o));
    let children: Vec<_> = (0..3)
        .map(|k| {
            std::process::Command::new(env!("CARGO_BIN_EXE_wormtouch"))
                .arg("sweep")
                .arg(&plan)
                .arg("--out")
                .arg(&out)
                .args(["--task", &k.to_string(), "--threads", "1", "--cache"])
                .arg(&cache)
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for c in children {
        let o = c.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", said(&o));
    }
    let built: Vec<bool> = (0..3)
        .map(|k| {
            let s: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(out.join(format!("shards/{k}.json"))).unwrap(),
            )
            .unwrap();
            s["info"]["library_built"].as_bool().unwrap()
        })
        .collect();
    assert_eq!(built.iter().filter(|&&b| b).count(), 1, "{built:?}");
    let names: Vec<String> = std::fs::read_dir(&cache)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 1, "{names:?}");
    assert!(names[0].ends_with(".wtlib"), "{names:?}");
    let lib = wormtouch::mechanics::cache::read(&cache.join(&names[0])).unwrap();
    assert!(names[0].starts_with(&lib.scene_key));
    let o = wormtouch(["gather".as_ref(), out.as_os_str()]);
    assert!(o.status.success(), "{}", said(&o));
    // A local run on the same cache loads that library and gives the same table.
    let local = dir.path().join("local");
    let o = sweep(&plan, &local, &["--cache".as_ref(), cache.as_os_str()]);
    assert!(o.status.success(), "{}", said(&o));
    assert_eq!(gathered_csv(&local), gathered_csv(&out));
    assert_eq!(std::fs::read_dir(&cache).unwrap().count(), 1);
}

#[test]
fn slurm_mode_writes_an_array_over_every_row_and_tasks_check_their_plan() {
    let dir = tempfile::tempdir().unwrap();
    let plan = tiny_plan(dir.path());
    let out = dir.path().join("s");
    let o = sweep(
        &plan,
        &out,
        &[
            "--slurm".as_ref(),
            "--sbatch".as_ref(),
            "--time=00:05:00".as_ref(),
        ],
    );
    assert!(o.status.success(), "{}", said(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("sbatch "));
    let script = std::fs::read_to_string(out.join("sweep.sbatch")).unwrap();
    assert!(script.contains("#SBATCH --array=0-3\n"), "{script}");
    assert!(script.contains("#SBATCH --time=00:05:00\n"), "{script}");
    assert!(
        script.contains("--task \"$SLURM_ARRAY_TASK_ID\""),
        "{script}"
    );
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["tasks"].as_array().unwrap().len(), 4);
    // Nothing has run: gather lists all four as missing and fails.
    let o = wormtouch(["gather".as_ref(), out.as_os_str()]);
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(gathered(&out)["missing"].as_array().unwrap().len(), 4);
    // A task beyond the plan, and a changed plan, are refused with what and where.
    let o = sweep(&plan, &out, &["--task".as_ref(), "4".as_ref()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("--task 4: "),
        "{}",
        said(&o)
    );
    let text = std::fs::read_to_string(&plan)
        .unwrap()
        .replace("[1, 2]", "[1, 2, 3]");
    std::fs::write(&plan, text).unwrap();
    let o = sweep(&plan, &out, &["--task".as_ref(), "0".as_ref()]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("manifest.json") && e.contains("another plan"),
        "{e}"
    );
}
