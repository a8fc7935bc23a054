//! A recording row runs the command of its kind on its recording — `wormtouch measure REC
//! --json` or `wormtouch fit channels REC --series S --json` — as a child process of this
//! same binary, so a sweep's row is exactly what the lab would run by hand, and a crash or
//! a bad file fails that row alone. Its records are the command's JSON rows (measure: one
//! per stimulus; fit: one per free parameter).

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Instant;

use anyhow::{Context, bail};
use serde::Deserialize;
use wormtouch::sweep::Job;
use wormtouch::sweep::Record;
use wormtouch::sweep::run::RowOutput;

/// What `measure --json` prints, as far as a row needs it.
#[derive(Deserialize)]
struct MeasureOut {
    rows: Vec<Record>,
    #[serde(default)]
    errors: Vec<Note>,
    #[serde(default)]
    files_measured: usize,
}

#[derive(Deserialize)]
struct Note {
    message: String,
}

/// What `fit channels --json` prints, as far as a row needs it.
#[derive(Deserialize)]
struct FitOut {
    status: String,
    #[serde(default)]
    message: Option<String>,
    #[serde(default)]
    fit: Option<FitBody>,
}

#[derive(Deserialize)]
struct FitBody {
    estimates: Vec<Record>,
    converged: usize,
    realizations: Vec<serde_json::Value>,
    rms_residual_pa: f64,
}

/// Runs a recording row of the sweep in `out`; `threads` caps the child's thread pool
/// (RAYON_NUM_THREADS). A fit writes its fitted scene to `out/fits/K.toml`.
pub fn run(
    job: &Job,
    task: usize,
    cache: Option<&Path>,
    threads: usize,
    out: &Path,
) -> anyhow::Result<RowOutput> {
    let started = Instant::now();
    let exe = std::env::current_exe().context("cannot find the wormtouch binary")?;
    let mut cmd = Command::new(exe);
    let opt = |cmd: &mut Command, flag: &str, v: Option<String>| {
        if let Some(v) = v {
            cmd.arg(flag).arg(v);
        }
    };
    let path_text = |p: &Option<std::path::PathBuf>| p.as_ref().map(|p| p.display().to_string());
    match job {
        Job::Measure {
            recording,
            rig,
            scene,
            realizations,
        } => {
            cmd.arg("measure").arg(recording).arg("--json");
            opt(&mut cmd, "--rig", path_text(rig));
            opt(&mut cmd, "--scene", path_text(scene));
            opt(
                &mut cmd,
                "--realizations",
                realizations.map(|n| n.to_string()),
            );
        }
        Job::FitChannels {
            recording,
            series,
            rig,
            scene,
            free,
            realizations,
            mode,
        } => {
            // The fitted scene goes beside the shards, not into the working directory.
            let fits = out.join("fits");
            std::fs::create_dir_all(&fits)
                .with_context(|| format!("{}: cannot create", fits.display()))?;
            cmd.arg("fit")
                .arg("channels")
                .arg(recording)
                .arg("--series")
                .arg(series)
                .arg("--json");
            opt(&mut cmd, "--rig", path_text(rig));
            opt(&mut cmd, "--scene", path_text(scene));
            opt(&mut cmd, "--free", free.clone());
            opt(
                &mut cmd,
                "--realizations",
                realizations.map(|n| n.to_string()),
            );
            opt(&mut cmd, "--mode", mode.clone());
            cmd.arg("--save-scene")
                .arg(fits.join(format!("{task}.toml")));
        }
        _ => bail!("a scene row is not a recording row"),
    }
    if let Some(c) = cache {
        cmd.arg("--cache").arg(c);
    }
    cmd.env("RAYON_NUM_THREADS", threads.max(1).to_string());
    let output = cmd
        .stdin(Stdio::null())
        .output()
        .context("cannot run the row's command")?;
    let stderr = String::from_utf8_lossy(&output.stderr);
    let last_err = stderr
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("")
        .trim()
        .trim_start_matches("wormtouch: error: ")
        .to_string();
    let mut info = Record::new();
    let records = match job {
        Job::Measure { .. } => {
            if !output.status.success() && output.stdout.is_empty() {
                bail!("{last_err}");
            }
            let m: MeasureOut = serde_json::from_slice(&output.stdout)
                .with_context(|| format!("measure printed no JSON ({last_err})"))?;
            if m.files_measured == 0 {
                let why = m
                    .errors
                    .first()
                    .map_or(last_err.clone(), |n| n.message.clone());
                bail!("{why}");
            }
            m.rows
        }
        _ => {
            if output.stdout.is_empty() {
                bail!("{last_err}");
            }
            let f: FitOut = serde_json::from_slice(&output.stdout)
                .with_context(|| format!("fit channels printed no JSON ({last_err})"))?;
            match (f.status.as_str(), f.fit) {
                ("ok", Some(fit)) => fit
                    .estimates
                    .into_iter()
                    .map(|r| {
                        // The parameter's name first, then its estimate.
                        let (mut first, rest): (Vec<_>, Vec<_>) =
                            r.0.into_iter().partition(|(k, _)| k == "param");
                        first.extend(rest);
                        let mut r = Record(first);
                        r.push("converged", fit.converged);
                        r.push("realizations", fit.realizations.len());
                        r.push("rms_residual_pa", fit.rms_residual_pa);
                        r
                    })
                    .collect(),
                (status, _) => bail!(
                    "fit {status}: {}",
                    f.message.unwrap_or_else(|| last_err.clone())
                ),
            }
        }
    };
    info.push("wall_s", started.elapsed().as_secs_f64());
    Ok(RowOutput { records, info })
}
