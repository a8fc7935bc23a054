//! `wormtouch sweep PLAN.toml --out DIR [--slurm [--sbatch OPT]...] [--task K] [--threads N]
//! [--cache DIR]`: expands a plan (`wormtouch::sweep::Plan`, docs/sweep.md) into rows and
//! runs them — every row on this machine's cores (default, then gathers), one row
//! (`--task K`, what each Slurm array task runs), or none: `--slurm` writes the manifest
//! and the `sbatch` array script and says how to submit it.

mod recording_row;

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, bail};
use clap::Args;
use rayon::prelude::*;
use wormtouch::mechanics::cache;
use wormtouch::sweep::shard::SHARD_FORMAT;
use wormtouch::sweep::slurm::{SlurmOptions, sbatch_script};
use wormtouch::sweep::{Job, Manifest, Plan, Record, Row, Shard, ShardStatus, run};

/// Arguments of `wormtouch sweep`.
#[derive(Args, Debug)]
pub struct SweepArgs {
    /// The plan (TOML): a grid of scene keys × protocols (`kind = "predict"`, `"mech"`) or
    /// a list of recordings (`kind = "measure"`, `"fit-channels"`); docs/sweep.md.
    pub plan: PathBuf,
    /// Output directory: manifest.json, shards/K.json, sweep.sbatch, logs/, gathered.*.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Write the manifest and a Slurm array script (DIR/sweep.sbatch) instead of running;
    /// prints the command that submits it.
    #[arg(long, conflicts_with = "task")]
    pub slurm: bool,
    /// Run task K alone (from 0; what each array task runs) and write its shard.
    #[arg(long, value_name = "K")]
    pub task: Option<usize>,
    /// Threads to run on (default: every core; with --slurm, the CPUs per array task,
    /// default 1).
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// An extra `#SBATCH` option for the array script (repeatable): `--sbatch
    /// --time=00:10:00 --sbatch --partition=short`.
    #[arg(
        long = "sbatch",
        value_name = "OPTION",
        requires = "slurm",
        allow_hyphen_values = true
    )]
    pub sbatch: Vec<String>,
    /// The deformation library cache shared by every task (`--cache DIR`).
    #[command(flatten)]
    pub cache: super::CacheArgs,
}

/// Runs `wormtouch sweep`.
pub fn run(args: SweepArgs) -> anyhow::Result<ExitCode> {
    let plan = Plan::from_file(&args.plan)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("--out {}: cannot create", args.out.display()))?;
    let out =
        std::path::absolute(&args.out).with_context(|| format!("--out {}", args.out.display()))?;
    let cache_arg = args
        .cache
        .dir()
        .map(std::path::absolute)
        .transpose()
        .context("--cache")?;
    let manifest = Manifest::of(&plan, cache_arg.as_deref())?;
    manifest.write_or_check(&out)?;
    let cache_dir = cache::cache_dir(cache_arg.as_deref());
    if args.slurm {
        return write_slurm(&plan, &out, &args, cache_arg);
    }
    if let Some(k) = args.task {
        let Some(row) = plan.rows.get(k) else {
            bail!(
                "--task {k}: {} has {} tasks (0 to {})",
                args.plan.display(),
                plan.rows.len(),
                plan.rows.len() - 1
            );
        };
        let threads = args.threads.unwrap_or(0);
        let pool = pool(threads)?;
        let shard =
            pool.install(|| run_row(&plan, &out, row, &cache_dir, cache_arg.as_deref(), threads))?;
        shard.write(&out)?;
        return Ok(match shard.status {
            ShardStatus::Ok => {
                eprintln!(
                    "wormtouch: task {k} ({}): {} records",
                    row.label,
                    shard.records.len()
                );
                ExitCode::SUCCESS
            }
            ShardStatus::Failed => {
                eprintln!(
                    "wormtouch: task {k} ({}) failed: {}",
                    row.label,
                    shard.error.as_deref().unwrap_or("")
                );
                ExitCode::from(1)
            }
        });
    }
    run_local(&plan, &out, &cache_dir, cache_arg.as_deref(), args.threads)
}

fn pool(threads: usize) -> anyhow::Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("cannot start the thread pool")
}

/// Every row on this machine: the distinct finite-element libraries first, one at a time
/// (each solve uses the threads it can), then the rows in parallel.
fn run_local(
    plan: &Plan,
    out: &Path,
    cache_dir: &Path,
    cache_arg: Option<&Path>,
    threads: Option<usize>,
) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    let pool = pool(threads.unwrap_or(0))?;
    let n_threads = pool.current_num_threads();
    // Build each library once here, so rows in parallel never wait on each other.
    let mut needs: Vec<(String, wormtouch::scene::MechanicsScene, f64)> = Vec::new();
    for row in &plan.rows {
        if let Ok(Some((m, w))) = run::library_need(&row.job)
            && let Ok(key) = wormtouch::mechanics::cache_key(
                &m,
                w,
                &wormtouch::mechanics::LibraryParams::default(),
            )
            && !needs.iter().any(|(k, _, _)| *k == key)
        {
            needs.push((key, m, w));
        }
    }
    pool.install(|| {
        for (k, (_, m, w)) in needs.iter().enumerate() {
            eprintln!(
                "wormtouch: sweep: library {}/{} (w ≤ {w} µm)",
                k + 1,
                needs.len()
            );
            // A failure here is the failure of every row that needs it: they report it.
            let _ = run::library(m, *w, cache_dir);
        }
    });
    let rows_at_once = n_threads.min(plan.rows.len()).max(1);
    let per_row = (n_threads / rows_at_once).max(1);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let shards: Vec<anyhow::Result<Shard>> = pool.install(|| {
        plan.rows
            .par_iter()
            .map(|row| {
                let shard = run_row(plan, out, row, cache_dir, cache_arg, per_row)?;
                shard.write(out)?;
                let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                let status = match shard.status {
                    ShardStatus::Ok => "ok".to_string(),
                    ShardStatus::Failed => {
                        format!("FAILED: {}", shard.error.as_deref().unwrap_or(""))
                    }
                };
                eprintln!(
                    "wormtouch: sweep: {n}/{} task {} ({}) {status}",
                    plan.rows.len(),
                    row.task,
                    row.label
                );
                Ok(shard)
            })
            .collect()
    });
    for s in shards {
        s?;
    }
    eprintln!(
        "wormtouch: sweep: {} tasks on {n_threads} threads in {:.1} s",
        plan.rows.len(),
        started.elapsed().as_secs_f64()
    );
    super::gather::gather_and_report(out)
}

/// Runs one row into its shard; the row's error becomes a failed shard (an error here is
/// only a plan without a fingerprint).
fn run_row(
    plan: &Plan,
    out: &Path,
    row: &Row,
    cache_dir: &Path,
    cache_arg: Option<&Path>,
    threads: usize,
) -> anyhow::Result<Shard> {
    let started = Instant::now();
    let result = match &row.job {
        Job::Predict { .. } | Job::Mech { .. } => {
            run::run_scene_row(&row.job, cache_dir).map_err(anyhow::Error::from)
        }
        Job::Measure { .. } | Job::FitChannels { .. } => {
            recording_row::run(&row.job, row.task, cache_arg, threads, out)
        }
    };
    let (status, error, records, mut info) = match result {
        Ok(o) => (ShardStatus::Ok, None, o.records, o.info),
        Err(e) => (
            ShardStatus::Failed,
            Some(super::one_line(&e)),
            Vec::new(),
            Record::new(),
        ),
    };
    if info.get("wall_s").is_none() {
        info.push("wall_s", started.elapsed().as_secs_f64());
    }
    info.push("host", wormtouch::atomic::lock::host_name());
    Ok(Shard {
        format: SHARD_FORMAT.to_string(),
        task: row.task,
        label: row.label.clone(),
        fingerprint: plan.fingerprint()?,
        status,
        error,
        records,
        info,
    })
}

fn write_slurm(
    plan: &Plan,
    out: &Path,
    args: &SweepArgs,
    cache: Option<PathBuf>,
) -> anyhow::Result<ExitCode> {
    if out.display().to_string().contains(char::is_whitespace) {
        bail!(
            "--out {}: Slurm's #SBATCH lines cannot carry a path with whitespace; choose another directory",
            out.display()
        );
    }
    let exe = std::env::current_exe().context("cannot find the wormtouch binary")?;
    let options = SlurmOptions {
        exe,
        cpus_per_task: args.threads.unwrap_or(1).max(1),
        extra: args.sbatch.clone(),
        cache,
    };
    let script = sbatch_script(&plan.path, out, plan.rows.len(), &options);
    let script_path = out.join("sweep.sbatch");
    std::fs::create_dir_all(out.join("logs"))
        .with_context(|| format!("{}: cannot create logs/", out.display()))?;
    wormtouch::atomic::write_atomic(&script_path, script.as_bytes())
        .with_context(|| format!("{}: cannot write", script_path.display()))?;
    println!(
        "wrote {} ({} tasks) and {}",
        script_path.display(),
        plan.rows.len(),
        wormtouch::sweep::manifest_path(out).display()
    );
    println!("submit:  sbatch {}", script_path.display());
    println!("         (or sbatch --wait ... to return when every task has ended)");
    println!("then:    wormtouch gather {}", out.display());
    Ok(ExitCode::SUCCESS)
}
