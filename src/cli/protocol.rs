//! `wormtouch protocol show FILE [--json] [--csv OUT]`: a protocol's sweeps, segments,
//! duration and deepest point; `--csv` writes the sampled waveform.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Args, Subcommand};
use wormtouch::protocol::{Protocol, RampPace, SampledSweep, Segment, SineExtent, VaryChange};
use wormtouch::rig::RigSettings;
use wormtouch::scene::Scene;

/// Arguments of `wormtouch protocol`.
#[derive(Args, Debug)]
pub struct ProtocolArgs {
    #[command(subcommand)]
    command: ProtocolCommand,
}

#[derive(Subcommand, Debug)]
enum ProtocolCommand {
    /// Show a protocol file: sweeps, segments, duration, deepest point.
    Show(ShowArgs),
}

/// Arguments of `wormtouch protocol show`.
#[derive(Args, Debug)]
#[command(mut_arg("scene", |a| a.help("Take the rig settings (travel, command filter) from this scene file's [rig] table.")))]
struct ShowArgs {
    /// Protocol file (TOML; see docs/protocols.md).
    file: PathBuf,
    /// Print one JSON document instead of the summary.
    #[arg(long)]
    json: bool,
    /// Write the sampled waveform of every sweep to this CSV file
    /// (t_ms, sweep, command, motion = command through the rig's command filter).
    #[arg(long, value_name = "OUT")]
    csv: Option<PathBuf>,
    /// The scene whose rig is used (`--scene`).
    #[command(flatten)]
    scene: super::SceneArgs,
}

/// Runs `wormtouch protocol ...`.
pub fn run(args: ProtocolArgs) -> anyhow::Result<ExitCode> {
    match args.command {
        ProtocolCommand::Show(show) => run_show(show),
    }
}

fn run_show(args: ShowArgs) -> anyhow::Result<ExitCode> {
    let rig = match &args.scene.file {
        Some(path) => Scene::from_file(path)?.rig,
        None => RigSettings::default(),
    };
    let protocol = Protocol::from_file_with_rig(&args.file, &rig)?;
    let sweeps = protocol.sweeps();
    if let Some(out) = &args.csv {
        write_csv(out, &protocol, &sweeps, &rig)
            .with_context(|| format!("{}: cannot write CSV", out.display()))?;
    }
    if args.json {
        super::print_json(&summary_json(&args, &protocol, &sweeps))?;
    } else {
        print_summary(&args, &protocol, &sweeps)?;
    }
    Ok(ExitCode::SUCCESS)
}

fn write_csv(
    out: &PathBuf,
    protocol: &Protocol,
    sweeps: &[SampledSweep],
    rig: &RigSettings,
) -> anyhow::Result<()> {
    let file = std::fs::File::create(out)?;
    let mut w = std::io::BufWriter::new(file);
    let s = protocol.clamp.suffix();
    writeln!(w, "t_ms,sweep,command_{s},motion_{s}")?;
    for sweep in sweeps {
        let motion = sweep.motion(rig)?;
        for (i, (c, m)) in sweep.command.iter().zip(&motion).enumerate() {
            writeln!(w, "{},{},{},{}", sweep.time_ms(i), sweep.index + 1, c, m)?;
        }
    }
    w.flush()?;
    Ok(())
}

fn describe_segment(seg: &Segment, unit: &str) -> String {
    match seg {
        Segment::Hold {
            level: Some(l),
            duration_ms,
        } => format!("hold at {l} {unit} for {duration_ms} ms"),
        Segment::Hold {
            level: None,
            duration_ms,
        } => format!("hold for {duration_ms} ms"),
        Segment::Step { to, duration_ms } => format!("step to {to} {unit}, {duration_ms} ms"),
        Segment::Ramp { to, pace } => match pace {
            RampPace::Speed(v) => format!("ramp to {to} {unit} at {v} {unit}/s"),
            RampPace::DurationMs(d) => format!("ramp to {to} {unit} over {d} ms"),
        },
        Segment::Sine {
            amplitude,
            frequency_hz,
            extent,
        } => match extent {
            SineExtent::Cycles(c) => {
                format!("sine ±{amplitude} {unit} at {frequency_hz} Hz, {c} cycles")
            }
            SineExtent::DurationMs(d) => {
                format!("sine ±{amplitude} {unit} at {frequency_hz} Hz, {d} ms")
            }
        },
    }
}

fn print_summary(
    args: &ShowArgs,
    protocol: &Protocol,
    sweeps: &[SampledSweep],
) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    let unit = protocol.clamp.unit();
    writeln!(out, "protocol  {} ({})", protocol.name, args.file.display())?;
    writeln!(
        out,
        "clamp     {} ({unit}), {} Hz",
        protocol.clamp.name(),
        protocol.sample_rate_hz
    )?;
    writeln!(
        out,
        "sweeps    {}, every {} ms",
        protocol.sweeps.count, protocol.sweeps.interval_ms
    )?;
    for v in &protocol.sweeps.vary {
        let change = match &v.change {
            VaryChange::Step(s) => format!("by {s:+} per sweep"),
            VaryChange::Values(vals) => format!("through {vals:?}"),
        };
        writeln!(out, "  varies  segment {} {} {change}", v.segment, v.field)?;
    }
    writeln!(out, "duration  {:.2} ms", protocol.duration_ms())?;
    writeln!(out, "deepest   {} {unit}", protocol.deepest())?;
    writeln!(out, "segments (sweep 1):")?;
    if let Some(first) = sweeps.first() {
        for span in &first.segments {
            writeln!(
                out,
                "  {:>2}  {:>8.2} – {:>8.2} ms  {}",
                span.index,
                span.start_ms,
                span.end_ms,
                describe_segment(&span.segment, unit)
            )?;
        }
    }
    writeln!(
        out,
        "sweep   t0 (ms)  length (ms)  samples  deepest ({unit})  edges (ms)"
    )?;
    for s in sweeps {
        let edges: Vec<String> = s
            .stimulus_edges_ms()
            .iter()
            .map(|e| format!("{e:.1}"))
            .collect();
        writeln!(
            out,
            "{:>5}  {:>8}  {:>11.2}  {:>7}  {:>12.3}  {}",
            s.index + 1,
            s.t0_ms,
            s.duration_ms(),
            s.command.len(),
            s.deepest(),
            edges.join(" ")
        )?;
    }
    if let Some(csv) = &args.csv {
        writeln!(out, "waveform  written to {}", csv.display())?;
    }
    Ok(())
}

fn summary_json(
    args: &ShowArgs,
    protocol: &Protocol,
    sweeps: &[SampledSweep],
) -> serde_json::Value {
    let sweep_docs: Vec<serde_json::Value> = sweeps
        .iter()
        .map(|s| {
            serde_json::json!({
                "index": s.index + 1,
                "t0_ms": s.t0_ms,
                "duration_ms": s.duration_ms(),
                "samples": s.command.len(),
                "deepest": s.deepest(),
                "stimulus_edges_ms": s.stimulus_edges_ms(),
                "segments": s.segments.iter().map(|sp| serde_json::json!({
                    "index": sp.index,
                    "kind": sp.segment.kind_name(),
                    "start_ms": sp.start_ms,
                    "end_ms": sp.end_ms,
                    "from": sp.from,
                    "to": sp.to,
                    "peak": sp.peak,
                    "trough": sp.trough,
                    "segment": sp.segment,
                })).collect::<Vec<_>>(),
            })
        })
        .collect();
    serde_json::json!({
        "file": args.file.display().to_string(),
        "name": protocol.name,
        "clamp": protocol.clamp,
        "unit": protocol.clamp.unit(),
        "sample_rate_hz": protocol.sample_rate_hz,
        "sweep_count": protocol.sweeps.count,
        "interval_ms": protocol.sweeps.interval_ms,
        "vary": protocol.sweeps.vary,
        "duration_ms": protocol.duration_ms(),
        "deepest": protocol.deepest(),
        "csv": args.csv.as_ref().map(|p| p.display().to_string()),
        "sweeps": sweep_docs,
    })
}
