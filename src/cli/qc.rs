//! `wormtouch qc FILE... [--json] [--strict] [--max-leak-pa 10] [--max-rs-mohm 210]
//! [--holding-mv -60] [--baseline-ms FROM,TO]`: holding current, holding potential and
//! series resistance per sweep and per series, against the paper's inclusion criteria, each
//! sweep with the baseline window its holding current was taken over; a current-clamp series
//! gets one line saying the criteria do not apply. Sweeps a sidecar excludes (`REC.exclude`,
//! docs/measure.md) are skipped and counted.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use std::collections::BTreeMap;

use wormtouch::analysis::{BaselineSource, Exclusions, QcRow, QcSettings, qc_recording};
use wormtouch::sources::heka::{self, HekaOptions};
use wormtouch::sources::{OpenError, Recording, open_recording};

/// Arguments of `wormtouch qc`.
#[derive(Args, Debug)]
pub struct QcArgs {
    /// Recordings (MCAP sessions, Patchmaster bundles).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Print one JSON document (a list of rows) instead of the table.
    #[arg(long)]
    pub json: bool,
    /// How the recordings' traces are read (which trace is the current).
    #[command(flatten)]
    pub rig: super::RigArgs,
    /// Exit with status 1 when any sweep or series fails.
    #[arg(long)]
    pub strict: bool,
    /// Largest leak allowed, pA: the holding current must lie within ±this.
    #[arg(long, default_value_t = 10.0, value_name = "PA")]
    pub max_leak_pa: f64,
    /// Largest series resistance allowed (1/G-series), MΩ, inclusive.
    #[arg(long, default_value_t = 210.0, value_name = "MOHM")]
    pub max_rs_mohm: f64,
    /// Holding potential the criteria assume, mV.
    #[arg(long, default_value_t = -60.0, allow_hyphen_values = true, value_name = "MV")]
    pub holding_mv: f64,
    /// How far from --holding-mv a recording may be held and still be judged, mV.
    #[arg(long, default_value_t = 5.0, value_name = "MV")]
    pub holding_tolerance_mv: f64,
    /// Baseline window for the holding current, ms from the sweep start (`FROM,TO`, 0 ≤ FROM
    /// < TO, within every sweep). Default: from the sweep start (or after a transient there)
    /// to 1 ms before the first edge of any stimulus output, the amplifier's own command
    /// included; 30 ms without one.
    #[arg(long, value_name = "FROM,TO", allow_hyphen_values = true)]
    pub baseline_ms: Option<String>,
}

/// Parses `--baseline-ms FROM,TO` (0 ≤ FROM < TO, finite).
pub(crate) fn parse_baseline_ms(text: &str) -> anyhow::Result<(f64, f64)> {
    let bad = |why: &str| anyhow::anyhow!("--baseline-ms {text:?}: {why}");
    let (a, b) = text
        .split_once(',')
        .ok_or_else(|| bad("expected FROM,TO in ms, e.g. 0,30"))?;
    let num = |t: &str| {
        t.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| bad(&format!("{:?} is not a number of ms", t.trim())))
    };
    let (from, to) = (num(a)?, num(b)?);
    if from < 0.0 {
        return Err(bad("FROM must be ≥ 0 ms (the sweep start)"));
    }
    if from >= to {
        return Err(bad("FROM must be before TO"));
    }
    Ok((from, to))
}

/// Checks a given baseline window lies within every sweep of a recording.
fn check_window_fits(recording: &Recording, (_, to_ms): (f64, f64)) -> anyhow::Result<()> {
    for address in recording.addresses() {
        let Ok(series) = recording.series_at(address) else {
            continue;
        };
        for (w, sweep) in series.sweeps.iter().enumerate() {
            let Some(t) = sweep
                .trace(wormtouch::sources::TraceKind::Current)
                .or(sweep.traces.first())
            else {
                continue;
            };
            let duration_ms = t.duration_s() * 1e3;
            if to_ms > duration_ms + 1e-9 {
                anyhow::bail!(
                    "--baseline-ms: TO {to_ms} ms is past the end of {}, series {address},                      sweep {} ({duration_ms:.2} ms long)",
                    recording.path,
                    w + 1
                );
            }
        }
    }
    Ok(())
}

/// Runs `wormtouch qc`.
pub fn run(args: QcArgs) -> anyhow::Result<ExitCode> {
    for (name, value) in [
        ("--max-leak-pa", args.max_leak_pa),
        ("--max-rs-mohm", args.max_rs_mohm),
        ("--holding-tolerance-mv", args.holding_tolerance_mv),
    ] {
        if !(value.is_finite() && value >= 0.0) {
            anyhow::bail!("{name} {value}: expected a non-negative number");
        }
    }
    if !args.holding_mv.is_finite() {
        anyhow::bail!("--holding-mv {}: expected a number", args.holding_mv);
    }
    let baseline_ms = args
        .baseline_ms
        .as_deref()
        .map(parse_baseline_ms)
        .transpose()?;
    let settings = QcSettings {
        baseline_ms,
        max_leak_pa: args.max_leak_pa,
        max_rs_mohm: args.max_rs_mohm,
        holding_mv: args.holding_mv,
        holding_tolerance_mv: args.holding_tolerance_mv,
        ..QcSettings::default()
    };
    let mut rows: Vec<QcRow> = Vec::new();
    let mut warnings = Vec::new();
    let mut excluded = 0;
    for file in &args.files {
        let recording = if args.rig.rig.is_some() || args.rig.trace.is_some() {
            args.rig
                .read(file, &wormtouch::rig::RigSettings::default())?
                .0
        } else {
            open_any(file)?
        };
        if let Some(window) = baseline_ms {
            check_window_fits(&recording, window)?;
        }
        let exclusions = Exclusions::load_for(&recording, file)?;
        excluded += exclusions.len();
        let (recording, kept) = without_excluded(recording, &exclusions);
        warnings.extend(
            recording
                .warnings
                .iter()
                .map(|w| format!("{}: {w}", file.display())),
        );
        rows.extend(
            qc_recording(&recording, &settings)
                .into_iter()
                .map(|mut r| {
                    // Back to the sweep's number in the file.
                    r.sweep = r.sweep.and_then(|k| {
                        kept.get(&(r.cell, r.series))
                            .and_then(|v| v.get(k - 1))
                            .map(|&i| i + 1)
                    });
                    r
                }),
        );
    }
    for w in &warnings {
        eprintln!("wormtouch: warning: {w}");
    }
    if excluded > 0 {
        eprintln!("wormtouch: {excluded} sweeps excluded by sidecars (.exclude) were skipped");
    }
    if args.json {
        super::print_json(&rows)?;
    } else {
        print_table(&rows, excluded)?;
    }
    let failed = rows.iter().any(|r| r.judged && !r.pass);
    Ok(if args.strict && failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

/// Opens a recording by its contents; Patchmaster bundles go to the HEKA reader when the
/// generic opener does not know them yet.
pub(crate) fn open_any(path: &std::path::Path) -> anyhow::Result<Recording> {
    match open_recording(path) {
        Err(OpenError::UnsupportedFormat { .. }) if starts_like_patchmaster(path) => {
            Ok(heka::open(path, &HekaOptions::default())?)
        }
        other => Ok(other?),
    }
}

fn starts_like_patchmaster(path: &std::path::Path) -> bool {
    use std::io::Read;
    let mut head = [0u8; 4];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut head))
        .is_ok_and(|()| heka::looks_like_patchmaster(&head))
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("—".to_string(), |x| format!("{x:.digits$}"))
}

/// The recording without the sweeps `exclusions` names, and for each (cell, series) from 1
/// the indices (from 0) of the sweeps kept.
fn without_excluded(
    mut recording: Recording,
    exclusions: &Exclusions,
) -> (Recording, BTreeMap<(usize, usize), Vec<usize>>) {
    let mut kept = BTreeMap::new();
    for (g, group) in recording.groups.iter_mut().enumerate() {
        for (s, series) in group.series.iter_mut().enumerate() {
            let keep: Vec<usize> = (0..series.sweeps.len())
                .filter(|&w| !exclusions.is_excluded(g + 1, s + 1, w + 1))
                .collect();
            if keep.len() < series.sweeps.len() {
                let sweeps = std::mem::take(&mut series.sweeps);
                series.sweeps = sweeps
                    .into_iter()
                    .enumerate()
                    .filter(|(w, _)| keep.contains(w))
                    .map(|(_, sw)| sw)
                    .collect();
            }
            kept.insert((g + 1, s + 1), keep);
        }
    }
    (recording, kept)
}

fn print_table(rows: &[QcRow], excluded: usize) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(format_table(rows).as_bytes())?;
    if excluded > 0 {
        writeln!(
            out,
            "{excluded} sweeps excluded by sidecars (.exclude), not checked"
        )?;
    }
    Ok(())
}

/// The table: one line of numbers per sweep and per series, then each series' reasons
/// once each, with the sweeps they apply to ("sweeps 1–50: …" rather than 50 lines).
fn format_table(rows: &[QcRow]) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let mut file: Option<&str> = None;
    let mut start = 0;
    while start < rows.len() {
        let r0 = &rows[start];
        let len = rows[start..]
            .iter()
            .take_while(|r| r.file == r0.file && r.cell == r0.cell && r.series == r0.series)
            .count();
        let block = &rows[start..start + len];
        start += len;
        if file != Some(r0.file.as_str()) {
            let _ = writeln!(out, "{}", r0.file);
            let _ = writeln!(
                out,
                "  cell series  sweep  I_hold (pA)  V_hold (mV)  Rs (MΩ)  baseline (ms)       result"
            );
            file = Some(r0.file.as_str());
        }
        if let Some(r) = block.iter().find(|r| r.current_clamp) {
            let injected = r
                .holding_current_pa
                .map(|i| format!(" (holding current {i:.1} pA injected)"))
                .unwrap_or_default();
            let _ = writeln!(
                out,
                "  {:>4} {:>6}    all  {}{injected}",
                r.cell,
                r.series,
                r.reasons.join("; ")
            );
            continue;
        }
        for r in block {
            let sweep = r.sweep.map_or("all".to_string(), |s| s.to_string());
            let window = r.baseline.as_ref().map_or(String::new(), |w| {
                let from = match w.source {
                    BaselineSource::RebuiltOutput => "edge",
                    BaselineSource::CommandTrace => "command",
                    BaselineSource::Default => "default",
                    BaselineSource::Given => "given",
                };
                let settled = if w.after_start_transient {
                    "+settle"
                } else {
                    ""
                };
                format!("{:.1}–{:.1} {from}{settled}", w.from_ms, w.to_ms)
            });
            let _ = writeln!(
                out,
                "  {:>4} {:>6} {:>6} {:>12} {:>12} {:>8}  {window:<18}  {}",
                r.cell,
                r.series,
                sweep,
                opt(r.holding_current_pa, 2),
                opt(r.holding_potential_mv, 1),
                opt(r.series_resistance_mohm, 1),
                if r.pass { "pass" } else { "FAIL" }
            );
        }
        for (reason, sweeps, series) in grouped_reasons(block) {
            let _ = writeln!(out, "    {}: {reason}", where_label(&sweeps, series));
        }
    }
    let series: Vec<&QcRow> = rows.iter().filter(|r| r.sweep.is_none()).collect();
    let passing = series.iter().filter(|r| r.pass).count();
    let clamp = series.iter().filter(|r| r.current_clamp).count();
    let judged = series.len() - clamp;
    let _ = write!(out, "{passing} of {judged} series pass");
    if clamp > 0 {
        let _ = write!(out, "; {clamp} current-clamp series not judged");
    }
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "baseline: edge = ends 1 ms before the first edge of any stimulus output; command = \
         before the command trace moves; default = the first 30 ms; given = --baseline-ms; \
         +settle = starts after a transient at the sweep start"
    );
    out
}

/// Each distinct reason of one series' rows, in order of first appearance, with the
/// sweeps that give it and whether the series summary gives it.
fn grouped_reasons(block: &[QcRow]) -> Vec<(&str, Vec<usize>, bool)> {
    let mut groups: Vec<(&str, Vec<usize>, bool)> = Vec::new();
    for r in block {
        for reason in &r.reasons {
            let k = match groups.iter().position(|g| g.0 == reason.as_str()) {
                Some(k) => k,
                None => {
                    groups.push((reason.as_str(), Vec::new(), false));
                    groups.len() - 1
                }
            };
            match r.sweep {
                Some(s) => groups[k].1.push(s),
                None => groups[k].2 = true,
            }
        }
    }
    groups
}

/// "sweep 4", "sweeps 1–11, 13", "sweeps 1–50 and the series", "series".
fn where_label(sweeps: &[usize], series: bool) -> String {
    let mut sorted = sweeps.to_vec();
    sorted.sort_unstable();
    sorted.dedup();
    let mut ranges: Vec<String> = Vec::new();
    let mut i = 0;
    while i < sorted.len() {
        let mut j = i;
        while j + 1 < sorted.len() && sorted[j + 1] == sorted[j] + 1 {
            j += 1;
        }
        ranges.push(if j > i {
            format!("{}–{}", sorted[i], sorted[j])
        } else {
            sorted[i].to_string()
        });
        i = j + 1;
    }
    let sweeps = match sorted.len() {
        0 => String::new(),
        1 => format!("sweep {}", ranges[0]),
        _ => format!("sweeps {}", ranges.join(", ")),
    };
    match (sweeps.is_empty(), series) {
        (true, _) => "series".to_string(),
        (false, true) => format!("{sweeps} and the series"),
        (false, false) => sweeps,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(sweep: Option<usize>, reasons: &[&str]) -> QcRow {
        QcRow {
            file: "f.mcap".into(),
            cell: 1,
            series: 1,
            sweep,
            holding_current_pa: Some(-1.0),
            holding_potential_mv: Some(0.0),
            series_resistance_mohm: Some(7.3),
            baseline: None,
            current_clamp: false,
            judged: true,
            pass: reasons.is_empty(),
            reasons: reasons.iter().map(|r| r.to_string()).collect(),
        }
    }

    #[test]
    fn sweep_lists_compress_into_ranges() {
        assert_eq!(where_label(&[4], false), "sweep 4");
        assert_eq!(
            where_label(&[1, 2, 3, 5, 7, 8], false),
            "sweeps 1–3, 5, 7–8"
        );
        assert_eq!(where_label(&[2, 1], true), "sweeps 1–2 and the series");
        assert_eq!(where_label(&[], true), "series");
    }

    #[test]
    fn identical_reasons_are_printed_once_per_series() {
        let mut rows: Vec<QcRow> = (1..=50).map(|s| row(Some(s), &["a"])).collect();
        rows[9].reasons.push("b".into());
        rows.push(row(None, &["a", "50 of 50 sweeps fail"]));
        let mut other = row(Some(1), &[]);
        other.series = 2;
        rows.push(other.clone());
        other.sweep = None;
        rows.push(other);
        let text = format_table(&rows);
        let lines: Vec<&str> = text.lines().collect();
        // Header, 51 + 2 rows, three reason lines, the count, the baseline legend.
        assert_eq!(lines.len(), 2 + 53 + 3 + 2, "{text}");
        assert!(
            lines.contains(&"    sweeps 1–50 and the series: a"),
            "{text}"
        );
        assert!(lines.contains(&"    sweep 10: b"), "{text}");
        assert!(
            lines.contains(&"    series: 50 of 50 sweeps fail"),
            "{text}"
        );
        assert_eq!(text.matches(": a").count(), 1);
        assert_eq!(lines[lines.len() - 2], "1 of 2 series pass");
    }
}
