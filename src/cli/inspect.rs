//! `wormtouch inspect FILE [--json]`: the structure of any recording.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use serde_json::{Value, json};
use wormtouch::sources::{Recording, Series, Trace, open_recording};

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
    /// How the traces are read: with a profile or `--trace`, their roles are the profile's.
    #[command(flatten)]
    pub rig: super::RigArgs,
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
            json!({"index": g + 1, "cell": g + 1, "label": group.label, "series": series})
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

/// A number to at most 4 significant digits, trailing zeros dropped: `7.305`, `25`,
/// `0.8`, `-1.245`. The JSON keeps every digit; this is for reading.
pub(crate) fn sig4(x: f64) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    if x == 0.0 {
        return "0".into();
    }
    let e = x.abs().log10().floor() as i32;
    let mut s = if e > 3 {
        let scale = 10f64.powi(e - 3);
        format!("{:.0}", (x / scale).round() * scale)
    } else {
        let decimals = (3 - e) as usize;
        format!("{x:.decimals$}")
    };
    if s.contains('.') {
        let kept = s.trim_end_matches('0').trim_end_matches('.').len();
        s.truncate(kept);
    }
    if s == "-0" { "0".into() } else { s }
}

/// `1 sweep`, `2 sweeps`; `series` is its own plural.
pub(crate) fn count(n: usize, one: &str) -> String {
    if n == 1 || one == "series" {
        format!("{n} {one}")
    } else {
        format!("{n} {one}s")
    }
}

fn opt(v: Option<f64>, unit: &str) -> String {
    v.map(|x| format!("{} {unit}", sig4(x)))
        .unwrap_or_else(|| "unknown".into())
}

/// A sample rate in Hz or kHz, 4 significant digits: `25 kHz`, `500 Hz`.
fn rate(hz: f64) -> String {
    if hz.abs() >= 1000.0 {
        format!("{} kHz", sig4(hz / 1000.0))
    } else {
        format!("{} Hz", sig4(hz))
    }
}

/// The unit a metadata key's suffix names (`_mohm` → MΩ …), for the amplifier numbers
/// the text shows to 4 significant digits.
fn key_unit(key: &str) -> Option<&'static str> {
    [
        ("_mohm", "MΩ"),
        ("_pf", "pF"),
        ("_pa", "pA"),
        ("_mv", "mV"),
        ("rs_fraction", ""),
    ]
    .iter()
    .find(|(suffix, _)| key.ends_with(suffix))
    .map(|&(_, unit)| unit)
}

/// A metadata value for reading: amplifier numbers (keys with a unit suffix) to 4
/// significant digits with their unit; everything else as stored.
fn metadata_value(key: &str, value: &str) -> String {
    match (key_unit(key), value.trim().parse::<f64>()) {
        (Some(""), Ok(x)) => sig4(x),
        (Some(unit), Ok(x)) => format!("{} {unit}", sig4(x)),
        _ => value.to_string(),
    }
}

fn trace_line(t: &Trace) -> String {
    format!(
        "{} [{}, {}] {}, {}",
        t.label,
        serde_json::to_value(t.kind)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default(),
        t.unit,
        rate(t.sample_rate_hz()),
        count(t.samples.len(), "sample")
    )
}

/// The per-channel amplifier numbers a series keeps as `trace.LABEL.FIELD` metadata
/// (multipatch: one amplifier per trace), one readable line per channel, by label.
fn amplifier_channels(series: &Series) -> BTreeMap<String, String> {
    let unit_of = |label: &str| {
        series
            .sweeps
            .first()
            .and_then(|w| w.traces.iter().find(|t| t.label == label))
            .map_or(String::new(), |t| t.unit.clone())
    };
    // Per label: (display order, text) of each field.
    let mut fields: BTreeMap<String, Vec<(u8, String)>> = BTreeMap::new();
    for (key, value) in &series.metadata {
        let Some(rest) = key.strip_prefix("trace.") else {
            continue;
        };
        let Some((label, field)) = rest.rsplit_once('.') else {
            continue;
        };
        let number = value.trim().parse::<f64>().ok();
        let text = match (field, number) {
            ("series_resistance_mohm", Some(x)) => (0, format!("Rs {} MΩ", sig4(x))),
            ("c_slow_pf", Some(x)) => (1, format!("C-slow {} pF", sig4(x))),
            ("holding_mv", Some(x)) => (2, format!("holding {} mV", sig4(x))),
            ("holding_current_pa", Some(x)) => (3, format!("holding current {} pA", sig4(x))),
            ("zero_data", Some(x)) => (4, format!("zero {} {}", sig4(x), unit_of(label))),
            _ => (5, format!("{field} {}", metadata_value(field, value))),
        };
        fields.entry(label.to_string()).or_default().push(text);
    }
    fields
        .into_iter()
        .map(|(label, mut parts)| {
            parts.sort();
            let parts: Vec<String> = parts.into_iter().map(|(_, t)| t).collect();
            (label, parts.join(", "))
        })
        .collect()
}

/// Appends one formatted line to a `String`.
macro_rules! line {
    ($out:ident, $($arg:tt)*) => {{
        $out.push_str(&format!($($arg)*));
        $out.push('\n');
    }};
}

/// The readable structure of a recording: counts, metadata, amplifier numbers to 4
/// significant digits, the amplifier channels once per group (and again only where a
/// series differs), the first sweep's traces per series (every sweep's with `all`).
pub fn text(rec: &Recording, file: &str, all: bool) -> String {
    let mut out = String::new();
    let n_series: usize = rec.groups.iter().map(|g| g.series.len()).sum();
    let n_sweeps: usize = rec.all_series().map(|(_, s)| s.sweeps.len()).sum();
    line!(
        out,
        "{file}: {:?}, {}, {}, {}",
        rec.format,
        count(rec.groups.len(), "cell"),
        count(n_series, "series"),
        count(n_sweeps, "sweep")
    );
    for (k, v) in &rec.metadata {
        line!(out, "  {k} = {}", metadata_value(k, v));
    }
    for w in &rec.warnings {
        line!(out, "  warning: {w}");
    }
    for (g, group) in rec.groups.iter().enumerate() {
        line!(out, "cell {} \"{}\"", g + 1, group.label);
        // The amplifier channels last printed in this group, and the series they were.
        let mut shown: Option<(usize, BTreeMap<String, String>)> = None;
        for (s, series) in group.series.iter().enumerate() {
            line!(
                out,
                "  series {} \"{}\": Rs {}, C-slow {}, holding {}, {}",
                s + 1,
                series.label,
                opt(series.amplifier.series_resistance_mohm, "MΩ"),
                opt(series.amplifier.c_slow_pf, "pF"),
                opt(series.amplifier.holding_mv, "mV"),
                count(series.sweeps.len(), "sweep")
            );
            for (k, v) in &series.metadata {
                if !k.starts_with("trace.") {
                    line!(out, "    {k} = {}", metadata_value(k, v));
                }
            }
            let channels = amplifier_channels(series);
            if !channels.is_empty() {
                match &shown {
                    Some((at, before)) if *before == channels => {
                        line!(out, "    amplifier channels as in series {}", at + 1);
                    }
                    Some((at, before)) => {
                        line!(
                            out,
                            "    amplifier channels (only those that differ from series {}):",
                            at + 1
                        );
                        for (label, now) in &channels {
                            if before.get(label) != Some(now) {
                                line!(out, "      {label}: {now}");
                            }
                        }
                        for label in before.keys().filter(|l| !channels.contains_key(*l)) {
                            line!(out, "      {label}: not recorded");
                        }
                        shown = Some((s, channels));
                    }
                    None => {
                        line!(out, "    amplifier channels:");
                        for (label, now) in &channels {
                            line!(out, "      {label}: {now}");
                        }
                        shown = Some((s, channels));
                    }
                }
            }
            for (w, sweep) in series.sweeps.iter().enumerate() {
                if all || w == 0 {
                    line!(
                        out,
                        "    sweep {} \"{}\" at {:.3} s:",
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
                        "    sweep {} \"{}\" at {:.3} s: {}, {} {}",
                        w + 1,
                        sweep.label,
                        sweep.start_s,
                        count(sweep.traces.len(), "trace"),
                        if counts.len() == 1 && counts[0] == "1" {
                            "sample"
                        } else {
                            "samples"
                        },
                        counts.join("/")
                    );
                }
            }
        }
    }
    out
}

/// Runs `wormtouch inspect`.
pub fn run(args: InspectArgs) -> anyhow::Result<ExitCode> {
    let rec = if args.rig.rig.is_some() || args.rig.trace.is_some() {
        args.rig
            .read(&args.file, &wormtouch::rig::RigSettings::default())?
            .0
    } else {
        open_recording(&args.file)?
    };
    if args.json {
        super::print_json(&structure(&rec))?;
        return Ok(ExitCode::SUCCESS);
    }
    let out = text(&rec, &args.file.display().to_string(), args.all);
    use std::io::Write;
    std::io::stdout().lock().write_all(out.as_bytes())?;
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn four_significant_digits_at_most() {
        assert_eq!(sig4(7.304888668477367), "7.305");
        assert_eq!(sig4(24.999999999999996), "25");
        assert_eq!(sig4(12.323287124715053), "12.32");
        assert_eq!(sig4(0.7999977323173464), "0.8");
        assert_eq!(sig4(-1.2445971893517267), "-1.245");
        assert_eq!(sig4(163.28046463298924), "163.3");
        assert_eq!(sig4(0.000123456), "0.0001235");
        assert_eq!(sig4(1594290921.046), "1594000000");
        assert_eq!(sig4(9.99996), "10");
        assert_eq!(sig4(-0.00001), "-0.00001");
        assert_eq!(sig4(0.0), "0");
        assert_eq!(rate(24999.999999999996), "25 kHz");
        assert_eq!(rate(500.0), "500 Hz");
        assert_eq!(count(1, "cell"), "1 cell");
        assert_eq!(count(2, "sweep"), "2 sweeps");
        assert_eq!(count(1, "series"), "1 series");
    }
}
