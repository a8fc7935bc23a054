//! `wormtouch gather DIR [--json]`: merges a sweep's shards (`wormtouch::sweep::gather`)
//! into DIR/gathered.json and DIR/gathered.csv, draws DIR/gathered.png/.svg where the kind
//! has a natural plot, and lists every failed or missing task with its error and the
//! command that re-runs it alone. Exit status 1 when any task failed or is missing.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use wormtouch::figures::{Legend, Mark, Panel, Series, plot};
use wormtouch::sweep::{Gathered, PlanKind, gather};

/// Arguments of `wormtouch gather`.
#[derive(Args, Debug)]
pub struct GatherArgs {
    /// The sweep's output directory (`sweep --out DIR`).
    pub dir: PathBuf,
    /// Print the gathered JSON document on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Runs `wormtouch gather`.
pub fn run(args: GatherArgs) -> anyhow::Result<ExitCode> {
    let dir = std::path::absolute(&args.dir).with_context(|| args.dir.display().to_string())?;
    let g = gather(&dir)?;
    let files = write_all(&g, &dir)?;
    if args.json {
        super::print_json(&g)?;
        return Ok(exit_code(&g));
    }
    report(&g, &files);
    Ok(exit_code(&g))
}

/// Gathers `dir` and reports as `gather` does (what a local `sweep` ends with).
pub fn gather_and_report(dir: &Path) -> anyhow::Result<ExitCode> {
    let g = gather(dir)?;
    let files = write_all(&g, dir)?;
    report(&g, &files);
    Ok(exit_code(&g))
}

fn exit_code(g: &Gathered) -> ExitCode {
    if g.complete() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}

fn write_all(g: &Gathered, dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let mut files = g.write(dir)?;
    if let Some(panel) = panel(g) {
        files.extend(
            plot::render(&[panel], 1, &dir.join("gathered"))
                .with_context(|| format!("{}: cannot draw", dir.display()))?,
        );
    }
    Ok(files)
}

fn report(g: &Gathered, files: &[PathBuf]) {
    println!(
        "{} tasks: {} ok, {} failed, {} missing; {} records",
        g.tasks,
        g.ok,
        g.failed.len(),
        g.missing.len(),
        g.records.len()
    );
    for (what, list) in [("failed", &g.failed), ("missing", &g.missing)] {
        for p in list.iter() {
            println!("task {} ({}) {what}: {}", p.task, p.label, p.error);
            println!("  re-run alone: {}", p.rerun);
        }
    }
    for f in files {
        println!("wrote {}", f.display());
    }
}

/// The plot of a kind: one series per task (x, y columns of its records).
fn panel(g: &Gathered) -> Option<Panel> {
    let (x, y, title, x_label, y_label) = match g.kind {
        PlanKind::Predict => (
            "depth_max_um",
            "peak_on_pa",
            "predicted on-peak per sweep",
            "depth reached (µm)",
            "on peak (pA)",
        ),
        PlanKind::Mech => (
            "w_um",
            "force_un",
            "force–indentation",
            "indentation (µm)",
            "force (µN)",
        ),
        PlanKind::Measure => (
            "size_um",
            "peak_pa",
            "measured peak per stimulus",
            "stimulus size (µm)",
            "peak (pA)",
        ),
        PlanKind::FitChannels => return None,
    };
    let mut by_task: Vec<(usize, Vec<f64>, Vec<f64>)> = Vec::new();
    for r in &g.records {
        let task = r.get("task").and_then(|v| v.as_u64()).unwrap_or(0) as usize;
        let (Some(xv), Some(yv)) = (
            r.get(x).and_then(|v| v.as_f64()),
            r.get(y).and_then(|v| v.as_f64()),
        ) else {
            continue;
        };
        match by_task.last_mut() {
            Some((t, xs, ys)) if *t == task => {
                xs.push(xv);
                ys.push(yv);
            }
            _ => by_task.push((task, vec![xv], vec![yv])),
        }
    }
    if by_task.is_empty() {
        return None;
    }
    let labelled = by_task.len() <= 12;
    let series = by_task
        .into_iter()
        .map(|(task, xs, ys)| {
            let label = if labelled {
                format!("task {task}")
            } else {
                String::new()
            };
            let mark = if g.kind == PlanKind::Measure {
                Mark::Points
            } else {
                Mark::Line
            };
            Series::new(label, xs, ys, mark, task + 1)
        })
        .collect();
    Some(Panel {
        title: title.to_string(),
        x_label: x_label.to_string(),
        y_label: y_label.to_string(),
        series,
        legend: Legend::Auto,
        ..Panel::default()
    })
}
