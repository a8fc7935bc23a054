//! `wormtouch inspect FILE [--json]`: the structure of any recording.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use serde_json::{Value, json};
use wormtouch::sources::{Recording, Trace, open_recording};

/// Arguments of `wormtouch inspect`.
#[derive(Args, Debug)]
pub struct InspectArgs {
    /// The recording (MCAP session or Patchmaster bundle; the format is sniffed).
    pub file: PathBuf,
    /// Print one JSON document (structure only, no samples).
    #[arg(long)]
    pub json: bool,
    /// List every trace of every sweep (default: the first sweep's traces per series).
    #[arg(long)]
    pub all: bool,
}

fn trace_json(t: &Trace) -> Value {
    json!({
        "label": t.label,
        "kind": t.kind,
        "unit": t.unit,
        "sample_rate_hz": t.sample_rate_hz(),
        "sample_interval_s": t.sample_interval_s,
        "sample_count": t.samples.len(),
        "t0_s": t.t0_s,
        "duration_s": t.duration_s(),
    })
}

/// The structure of a recording as JSON (groups → series → sweeps → traces).
pub fn structure(rec: &Recording) -> Value {
    let groups: Vec<Value> = rec
        .groups
        .iter()
        .enumerate()
        .map(|(g, group)| {
            let series: Vec<Value> = group
                .series
                .iter()
                .enumerate()
                .map(|(s, series)| {
                    let sweeps: Vec<Value> = series
                        .sweeps
                        .iter()
                        .enumerate()
                        .map(|(w, sweep)| {
                            json!({
                                "index": w + 1,
                                "label": sweep.label,
                                "start_s": sweep.start_s,
                                "traces": sweep.traces.iter().map(trace_json).collect::<Vec<_>>(),
                            })
                        })
                        .collect();
                    json!({
                        "index": s + 1,
                        "label": series.label,
                        "series_resistance_mohm": series.amplifier.series_resistance_mohm,
                        "c_slow_pf": series.amplifier.c_slow_pf,
                        "holding_mv": series.amplifier.holding_mv,
                        "metadata": series.metadata,
                        "sweep_count": series.sweeps.len(),
                        "sweeps": sweeps,
                    })
                })
                .collect();
            json!({"index": g + 1, "label": group.label, "series": series})
        })
        .collect();
    json!({
        "file": rec.path,
        "format": rec.format,
        "metadata": rec.metadata,
        "warnings": rec.warnings,
        "groups": groups,
    })
}

fn opt(v: Option<f64>, unit: &str) -> String {
    v.map(|x| format!("{x} {unit}"))
        .unwrap_or_else(|| "unknown".into())
}

fn trace_line(t: &Trace) -> String {
    format!(
        "{} [{}, {}] {} Hz, {} samples",
        t.label,
        serde_json::to_value(t.kind)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default(),
        t.unit,
        t.sample_rate_hz(),
        t.samples.len()
    )
}

/// Appends one formatted line to a `String`.
macro_rules! line {
    ($out:ident, $($arg:tt)*) => {{
        $out.push_str(&format!($($arg)*));
        $out.push('\n');
    }};
}

/// Runs `wormtouch inspect`.
pub fn run(args: InspectArgs) -> anyhow::Result<ExitCode> {
    let rec = open_recording(&args.file)?;
    if args.json {
        super::print_json(&structure(&rec))?;
        return Ok(ExitCode::SUCCESS);
    }
    let mut out = String::new();
    let n_series: usize = rec.groups.iter().map(|g| g.series.len()).sum();
    let n_sweeps: usize = rec.all_series().map(|(_, s)| s.sweeps.len()).sum();
    line!(
        out,
        "{}: {:?}, {} groups, {} series, {} sweeps",
        args.file.display(),
        rec.format,
        rec.groups.len(),
        n_series,
        n_sweeps
    );
    for (k, v) in &rec.metadata {
        line!(out, "  {k} = {v}");
    }
    for w in &rec.warnings {
        line!(out, "  warning: {w}");
    }
    for (g, group) in rec.groups.iter().enumerate() {
        line!(out, "group {} \"{}\"", g + 1, group.label);
        for (s, series) in group.series.iter().enumerate() {
            line!(
                out,
                "  series {} \"{}\": Rs {}, C-slow {}, holding {}, {} sweeps",
                s + 1,
                series.label,
                opt(series.amplifier.series_resistance_mohm, "MOhm"),
                opt(series.amplifier.c_slow_pf, "pF"),
                opt(series.amplifier.holding_mv, "mV"),
                series.sweeps.len()
            );
            for (k, v) in &series.metadata {
                line!(out, "    {k} = {v}");
            }
            for (w, sweep) in series.sweeps.iter().enumerate() {
                if args.all || w == 0 {
                    line!(
                        out,
                        "    sweep {} \"{}\" at {} s:",
                        w + 1,
                        sweep.label,
                        sweep.start_s
                    );
                    for t in &sweep.traces {
                        line!(out, "      {}", trace_line(t));
                    }
                } else {
                    let counts: Vec<String> = sweep
                        .traces
                        .iter()
                        .map(|t| t.samples.len().to_string())
                        .collect();
                    line!(
                        out,
                        "    sweep {} \"{}\" at {} s: {} traces, samples {}",
                        w + 1,
                        sweep.label,
                        sweep.start_s,
                        sweep.traces.len(),
                        counts.join("/")
                    );
                }
            }
        }
    }
    use std::io::Write;
    std::io::stdout().lock().write_all(out.as_bytes())?;
    Ok(ExitCode::SUCCESS)
}
