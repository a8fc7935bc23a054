//! Recording quality control: holding current, holding potential and series resistance,
//! per sweep and per series, against the paper's inclusion criteria (MODEL.md §3).
//!
//! * Holding current = mean current over the sweep's baseline window
//!   ([`baseline_window`]), which every format computes from the same things (the traces
//!   and the stimulus outputs rebuilt from the file's description, `Sweep::rebuilt`, which
//!   `convert` keeps in the MCAP session): it ends 1 ms before the first edge of any output
//!   (the lab's `ExcludeSweeps`: the first segment's duration − 1 ms; the amplifier's own
//!   command steps count, as they bring capacitive transients), or of the recorded command
//!   trace; without either, it is the first 30 ms (the lab's default). It starts after a
//!   transient at the sweep start, when the current shows one. `--baseline-ms` sets it.
//! * Sign (MODEL.md §3, heka-format.md §2.2): inward currents are negative; the criterion
//!   "holding current at −60 mV no more negative than −10 pA" keeps I_hold ≥ −10 pA (a leak
//!   of at most 10 pA). An outward holding current beyond +10 pA is flagged too (it is not a
//!   leak, but no healthy TRN at −60 mV shows it). Both bounds are inclusive, as the lab's
//!   `FilterRecordings` applies `'<210'` as ≤ 210.
//! * Series resistance = 1/G-series (Patchmaster), must be ≤ 210 MΩ; a recording without one
//!   fails with that reason rather than passing unchecked.
//! * The criteria hold at −60 mV in voltage clamp: a sweep held elsewhere (beyond ±5 mV)
//!   fails with a reason that says so (the leak bound, stated at −60 mV, is then not
//!   checked: one reason, not two that contradict each other), a sweep whose holding
//!   potential is unknown is marked likewise (its leak is still checked), and a
//!   current-clamp series (series metadata `clamp_mode = current-clamp`) gets one row
//!   saying the criteria do not apply.

use serde::Serialize;

use super::AnalysisError;
use crate::sources::{Recording, Series, Sweep, TraceKind};

/// QC thresholds (settings; defaults from the paper's Methods).
#[derive(Debug, Clone, PartialEq)]
pub struct QcSettings {
    /// Largest leak allowed, pA: holding current must be ≥ −max_leak_pa (and ≤ +max_leak_pa).
    pub max_leak_pa: f64,
    /// Largest series resistance allowed, MΩ (inclusive).
    pub max_rs_mohm: f64,
    /// The holding potential the criteria assume, mV.
    pub holding_mv: f64,
    /// How far from `holding_mv` a recording may be held and still be judged, mV.
    pub holding_tolerance_mv: f64,
    /// Baseline when the sweep has no stimulus description, ms (the lab's 30 ms).
    pub default_baseline_ms: f64,
    /// The baseline ends this long before the first stimulus, ms (the lab's 1 ms).
    pub baseline_margin_ms: f64,
    /// A command departure larger than this marks the first stimulus, µm.
    pub stimulus_threshold_um: f64,
    /// Command gain used to read a command trace in V as µm.
    pub volts_per_um: f64,
    /// A baseline window given by the user, ms from the sweep start (`--baseline-ms`):
    /// replaces the computed one.
    pub baseline_ms: Option<(f64, f64)>,
    /// Width of the bins in which a transient at the sweep start is looked for, ms.
    pub settle_bin_ms: f64,
    /// A start bin whose mean lies further than this from the median current of the
    /// window's start (and beyond 5 standard errors of the bin) is part of a start
    /// transient, pA.
    pub transient_floor_pa: f64,
}

impl Default for QcSettings {
    fn default() -> Self {
        QcSettings {
            max_leak_pa: 10.0,
            max_rs_mohm: 210.0,
            holding_mv: -60.0,
            holding_tolerance_mv: 5.0,
            default_baseline_ms: 30.0,
            baseline_margin_ms: 1.0,
            stimulus_threshold_um: 0.05,
            volts_per_um: 0.418,
            baseline_ms: None,
            settle_bin_ms: 1.0,
            transient_floor_pa: 5.0,
        }
    }
}

/// Where the end of the baseline window came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum BaselineSource {
    /// Before the first edge of an output rebuilt from the file's stimulus description.
    RebuiltOutput,
    /// Before the first departure of the recorded command trace.
    CommandTrace,
    /// No stimulus found: the default window (30 ms).
    Default,
    /// Given with `--baseline-ms`.
    Given,
}

/// The baseline window of a sweep, ms from its start: `[from_ms, to_ms)`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BaselineWindow {
    /// Start, ms (0, or after a transient at the sweep start).
    pub from_ms: f64,
    /// End, ms.
    pub to_ms: f64,
    /// Where the end came from.
    pub source: BaselineSource,
    /// The start was moved past a transient at the sweep start.
    pub after_start_transient: bool,
    /// In words: what the window ends before, and why it starts where it does.
    pub detail: String,
}

/// One QC row: a sweep (`sweep` set) or a whole series (`sweep` = None). Indices from 1.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QcRow {
    /// The file.
    pub file: String,
    /// Cell (Patchmaster group), from 1.
    pub cell: usize,
    /// Series within the cell, from 1.
    pub series: usize,
    /// Sweep within the series, from 1; None for the series summary.
    pub sweep: Option<usize>,
    /// Holding current, pA (series: the mean over its sweeps; current clamp: the injected
    /// holding current the amplifier reports, for information).
    pub holding_current_pa: Option<f64>,
    /// Holding potential, mV.
    pub holding_potential_mv: Option<f64>,
    /// Series resistance, MΩ.
    pub series_resistance_mohm: Option<f64>,
    /// The sweep's baseline window (sweep rows of voltage-clamp series).
    pub baseline: Option<BaselineWindow>,
    /// The series is recorded in current clamp: the voltage-clamp criteria were not applied
    /// (one row for the whole series, `judged` false).
    pub current_clamp: bool,
    /// Whether the criteria were applied at all (false for a current-clamp series).
    pub judged: bool,
    /// Whether every criterion was checked and met.
    pub pass: bool,
    /// Why not (empty when passing).
    pub reasons: Vec<String>,
}

/// The reason a current-clamp series carries instead of per-sweep failures.
pub const CURRENT_CLAMP_REASON: &str =
    "current clamp: the voltage-clamp criteria (holding current at −60 mV, Rs) do not apply";

/// Index of the first sample departing from the first by more than the threshold.
fn first_departure(values: &[f64], scale: f64, threshold: f64) -> Option<usize> {
    let v0 = *values.first()?;
    values
        .iter()
        .position(|v| ((v - v0) * scale).abs() > threshold)
}

/// Where the baseline window of a sweep ends, ms, where that came from, and in words.
fn window_end_ms(sweep: &Sweep, settings: &QcSettings) -> (f64, BaselineSource, String) {
    let interval_s = sweep.traces.first().map_or(1e-4, |t| t.sample_interval_s);
    let threshold = settings.stimulus_threshold_um;
    // The first output of the stimulus description to move, any of them: an external
    // device's command (V, read as µm) or the amplifier's own command (its steps bring
    // capacitive transients). 1 mV of command voltage, 1 pA of command current count as a
    // departure of the threshold; an output in another unit moves at any change.
    let rebuilt = sweep
        .rebuilt
        .iter()
        .filter_map(|o| {
            let scale = match (o.amplifier_command, o.unit.as_str()) {
                (false, "V") => 1.0 / settings.volts_per_um,
                (true, "V") => threshold / 1e-3,
                (_, "A") => threshold / 1e-12,
                _ => f64::INFINITY,
            };
            first_departure(&o.samples, scale, threshold).map(|i| (i, o))
        })
        .min_by_key(|(i, _)| *i);
    let trace = sweep.trace(TraceKind::Command).and_then(|t| {
        let scale = if t.unit == "V" {
            1.0 / settings.volts_per_um
        } else {
            1.0
        };
        first_departure(&t.samples, scale, threshold).map(|i| (i, t))
    });
    let edge_ms = |i: usize| i as f64 * interval_s * 1e3;
    let margin = settings.baseline_margin_ms;
    let end = |i: usize| (edge_ms(i) - margin).max(0.0);
    match (rebuilt, trace) {
        (Some((i, o)), t) if t.is_none_or(|(j, _)| i <= j) => (
            end(i),
            BaselineSource::RebuiltOutput,
            format!(
                "ends {margin} ms before the first edge of DA {} ({}) at {:.2} ms",
                o.dac_channel,
                if o.amplifier_command {
                    "the amplifier's command"
                } else {
                    "an external output"
                },
                edge_ms(i)
            ),
        ),
        (_, Some((j, t))) => (
            end(j),
            BaselineSource::CommandTrace,
            format!(
                "ends {margin} ms before the command trace {:?} departs at {:.2} ms",
                t.label,
                edge_ms(j)
            ),
        ),
        _ => (
            settings.default_baseline_ms,
            BaselineSource::Default,
            format!(
                "the default {} ms: no output or command trace moves",
                settings.default_baseline_ms
            ),
        ),
    }
}

/// The baseline window of a sweep: given (`QcSettings::baseline_ms`), or ending before the
/// first edge of any output ([`BaselineSource`]) and starting after a transient at the
/// sweep start that the current trace shows (see [`settle_start_ms`]). Both come only from
/// the sweep's traces and rebuilt outputs, which every format keeps.
pub fn baseline_window(sweep: &Sweep, settings: &QcSettings) -> BaselineWindow {
    if let Some((from_ms, to_ms)) = settings.baseline_ms {
        return BaselineWindow {
            from_ms,
            to_ms,
            source: BaselineSource::Given,
            after_start_transient: false,
            detail: "given with --baseline-ms".into(),
        };
    }
    let (to_ms, source, mut detail) = window_end_ms(sweep, settings);
    let settled = sweep
        .trace(TraceKind::Current)
        .filter(|t| t.unit == "A")
        .and_then(|t| settle_start_ms(&t.samples, t.sample_rate_hz(), to_ms, settings));
    let from_ms = settled.unwrap_or(0.0);
    if settled.is_some() {
        detail.push_str(&format!(
            "; starts at {from_ms:.2} ms, after a transient at the sweep start"
        ));
    }
    BaselineWindow {
        from_ms,
        to_ms,
        source,
        after_start_transient: settled.is_some(),
        detail,
    }
}

/// Where the current has settled after a transient at the sweep start, ms; None when it
/// shows none. The start of the window (its first `default_baseline_ms`, 30 ms, at most, so
/// that a slow drift over a long window does not count) is cut into bins of
/// `settle_bin_ms`; the transient is the run of bins from the sweep start whose means lie
/// further from the span's median than 5 standard errors (the noise taken from the median
/// absolute deviation) and `transient_floor_pa`, and the window starts after it. The run
/// covers at most half of the span.
pub fn settle_start_ms(
    current_a: &[f64],
    sample_rate_hz: f64,
    to_ms: f64,
    settings: &QcSettings,
) -> Option<f64> {
    if !(sample_rate_hz.is_finite() && sample_rate_hz > 0.0) {
        return None;
    }
    let samples_in = |ms: f64| (ms * 1e-3 * sample_rate_hz).floor() as usize;
    let n = samples_in(to_ms.min(settings.default_baseline_ms)).min(current_a.len());
    let bin = ((settings.settle_bin_ms * 1e-3 * sample_rate_hz).round() as usize).max(1);
    if n < 4 * bin {
        return None;
    }
    let pa: Vec<f64> = current_a[..n].iter().map(|x| x * 1e12).collect();
    if pa.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let m = median(&mut pa.clone());
    let sigma = 1.4826 * median(&mut pa.iter().map(|x| (x - m).abs()).collect());
    let limit = (5.0 * sigma / (bin as f64).sqrt()).max(settings.transient_floor_pa);
    let run = (0..(n / 2) / bin)
        .take_while(|&k| {
            let b = &pa[k * bin..(k + 1) * bin];
            (b.iter().sum::<f64>() / bin as f64 - m).abs() > limit
        })
        .count();
    (run > 0).then(|| (run * bin) as f64 / sample_rate_hz * 1e3)
}

/// Mean of a trace over `[from_ms, to_ms)`, in the trace's unit.
fn window_mean(
    samples: &[f64],
    sample_rate_hz: f64,
    from_ms: f64,
    to_ms: f64,
) -> Result<f64, AnalysisError> {
    super::check_trace(samples, sample_rate_hz)?;
    let index = |ms: f64| ((ms * 1e-3 * sample_rate_hz).floor() as usize).min(samples.len());
    let (a, b) = (index(from_ms), index(to_ms));
    if b <= a {
        return Err(AnalysisError::NoBaseline {
            baseline_end_ms: to_ms,
        });
    }
    Ok(samples[a..b].iter().sum::<f64>() / (b - a) as f64)
}

/// Mean current over `[0, baseline_end_ms)` of a current trace in A, in pA.
pub fn holding_current_pa(
    current_a: &[f64],
    sample_rate_hz: f64,
    baseline_end_ms: f64,
) -> Result<f64, AnalysisError> {
    Ok(window_mean(current_a, sample_rate_hz, 0.0, baseline_end_ms)? * 1e12)
}

/// Judges one set of values against the criteria: (pass, reasons).
pub fn judge(
    holding_current_pa: Option<f64>,
    holding_potential_mv: Option<f64>,
    series_resistance_mohm: Option<f64>,
    settings: &QcSettings,
) -> (bool, Vec<String>) {
    let mut reasons = Vec::new();
    // Held elsewhere, the leak bound (stated at the criteria's potential) is not checked:
    // the row fails for where it was held, not for a leak it was never judged on.
    let held_elsewhere = holding_potential_mv
        .is_some_and(|v| (v - settings.holding_mv).abs() > settings.holding_tolerance_mv);
    match holding_potential_mv {
        None => reasons.push(format!(
            "holding potential not recorded: cannot tell whether it was held at {} mV",
            settings.holding_mv
        )),
        Some(v) if held_elsewhere => {
            reasons.push(format!(
                "held at {v:.1} mV, not at the criteria's {} mV (±{} mV): the leak criterion \
                 (±{} pA at {} mV) was not checked",
                settings.holding_mv,
                settings.holding_tolerance_mv,
                settings.max_leak_pa,
                settings.holding_mv
            ));
        }
        Some(_) => {}
    }
    match holding_current_pa {
        // Held elsewhere: the leak criterion is not judged (the reason above says so).
        _ if held_elsewhere => {}
        None => reasons.push("no holding current: no current trace with a baseline".into()),
        Some(i) if i < -settings.max_leak_pa => reasons.push(format!(
            "holding current {i:.2} pA is more negative than −{} pA (leak larger than {} pA)",
            settings.max_leak_pa, settings.max_leak_pa
        )),
        Some(i) if i > settings.max_leak_pa => reasons.push(format!(
            "holding current {i:+.2} pA is outward beyond +{} pA",
            settings.max_leak_pa
        )),
        Some(_) => {}
    }
    match series_resistance_mohm {
        None => reasons.push(format!(
            "series resistance not recorded: cannot check ≤ {} MΩ",
            settings.max_rs_mohm
        )),
        Some(r) if !(r.is_finite() && r <= settings.max_rs_mohm) => reasons.push(format!(
            "series resistance {r:.1} MΩ is above {} MΩ",
            settings.max_rs_mohm
        )),
        Some(_) => {}
    }
    (reasons.is_empty(), reasons)
}

/// The one row of a current-clamp series: the criteria do not apply; the injected holding
/// current (`holding_current_pa` metadata, CCIHold) is carried for information.
fn current_clamp_row(recording: &Recording, cell: usize, index: usize, series: &Series) -> QcRow {
    let injected = series
        .metadata
        .get("holding_current_pa")
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|v| v.is_finite());
    QcRow {
        file: recording.path.clone(),
        cell,
        series: index,
        sweep: None,
        holding_current_pa: injected,
        holding_potential_mv: None,
        series_resistance_mohm: series.amplifier.series_resistance_mohm,
        baseline: None,
        current_clamp: true,
        judged: false,
        pass: false,
        reasons: vec![CURRENT_CLAMP_REASON.to_string()],
    }
}

/// Whether a series was recorded in current clamp (series metadata `clamp_mode`, from the
/// amplifier state).
pub fn is_current_clamp(series: &Series) -> bool {
    series.metadata.get("clamp_mode").map(String::as_str) == Some("current-clamp")
}

/// QC of every sweep of every series of a recording, each series followed by its summary;
/// a current-clamp series gets one row ([`CURRENT_CLAMP_REASON`]).
pub fn qc_recording(recording: &Recording, settings: &QcSettings) -> Vec<QcRow> {
    let mut rows = Vec::new();
    for (g, group) in recording.groups.iter().enumerate() {
        for (s, series) in group.series.iter().enumerate() {
            if is_current_clamp(series) {
                rows.push(current_clamp_row(recording, g + 1, s + 1, series));
                continue;
            }
            let rs = series.amplifier.series_resistance_mohm;
            let mut currents = Vec::new();
            let mut failing = 0;
            let mut potentials = Vec::new();
            for (w, sweep) in series.sweeps.iter().enumerate() {
                let window = baseline_window(sweep, settings);
                let (from_ms, to_ms) = (window.from_ms, window.to_ms);
                let mut extra = Vec::new();
                let current = match sweep.trace(TraceKind::Current) {
                    None => None,
                    Some(t) if t.unit != "A" => {
                        extra.push(format!(
                            "current trace {:?} is in {:?}, expected A",
                            t.label, t.unit
                        ));
                        None
                    }
                    Some(t) => match window_mean(&t.samples, t.sample_rate_hz(), from_ms, to_ms) {
                        Ok(v) => Some(v * 1e12),
                        Err(e) => {
                            extra.push(e.to_string());
                            None
                        }
                    },
                };
                let potential = series.amplifier.holding_mv.or_else(|| {
                    let t = sweep.trace(TraceKind::Voltage)?;
                    let volts = window_mean(&t.samples, t.sample_rate_hz(), from_ms, to_ms).ok()?;
                    Some(volts * 1e3)
                });
                let (mut pass, mut reasons) = judge(current, potential, rs, settings);
                if !extra.is_empty() {
                    pass = false;
                    reasons.splice(0..0, extra);
                }
                if let Some(c) = current {
                    currents.push(c);
                }
                if let Some(p) = potential {
                    potentials.push(p);
                }
                if !pass {
                    failing += 1;
                }
                rows.push(QcRow {
                    file: recording.path.clone(),
                    cell: g + 1,
                    series: s + 1,
                    sweep: Some(w + 1),
                    holding_current_pa: current,
                    holding_potential_mv: potential,
                    series_resistance_mohm: rs,
                    baseline: Some(window),
                    current_clamp: false,
                    judged: true,
                    pass,
                    reasons,
                });
            }
            let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
            let current = mean(&currents);
            let potential = series.amplifier.holding_mv.or_else(|| mean(&potentials));
            let (mut pass, mut reasons) = judge(current, potential, rs, settings);
            if failing > 0 {
                pass = false;
                reasons.push(format!("{failing} of {} sweeps fail", series.sweeps.len()));
            }
            if series.sweeps.is_empty() {
                pass = false;
                reasons.push("series has no sweeps".into());
            }
            rows.push(QcRow {
                file: recording.path.clone(),
                cell: g + 1,
                series: s + 1,
                sweep: None,
                holding_current_pa: current,
                holding_potential_mv: potential,
                series_resistance_mohm: rs,
                baseline: None,
                current_clamp: false,
                judged: true,
                pass,
                reasons,
            });
        }
    }
    rows
}

#[cfg(test)]
mod tests;
