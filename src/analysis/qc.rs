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
mod tests {
    use super::*;
    use crate::sources::{AmplifierState, Group, Recording, Series, SourceFormat, Trace};
    use rand::SeedableRng;
    use rand_distr::Distribution;
    use std::collections::BTreeMap;

    const FS: f64 = 1e4;

    /// A 500 ms sweep: holding current `leak_pa` with 1 pA noise, a 5 µm command step at
    /// 100 ms (V at 0.418 V/µm) and a −50 pA response after it that QC must ignore.
    fn sweep(leak_pa: f64, seed: u64, with_command: bool) -> Sweep {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let noise = rand_distr::Normal::new(0.0, 1.0).unwrap();
        let n = 5000;
        let current: Vec<f64> = (0..n)
            .map(|i| {
                let response = if (1005..1500).contains(&i) {
                    -50.0
                } else {
                    0.0
                };
                (leak_pa + response + noise.sample(&mut rng)) * 1e-12
            })
            .collect();
        let command: Vec<f64> = (0..n)
            .map(|i| if i >= 1000 { 5.0 * 0.418 } else { 0.0 })
            .collect();
        let trace = |label: &str, unit: &str, kind, samples| Trace {
            label: label.into(),
            unit: unit.into(),
            kind,
            sample_interval_s: 1.0 / FS,
            t0_s: 0.0,
            samples,
        };
        let mut traces = vec![trace("Imon", "A", TraceKind::Current, current)];
        if with_command {
            traces.push(trace("stim", "V", TraceKind::Command, command));
        }
        Sweep {
            label: format!("sweep {seed}"),
            start_s: 0.0,
            traces,
            rebuilt: vec![],
            gaps: Vec::new(),
        }
    }

    fn recording(leaks: &[f64], rs: Option<f64>, holding: Option<f64>) -> Recording {
        let sweeps = leaks
            .iter()
            .enumerate()
            .map(|(i, &l)| sweep(l, i as u64 + 1, true))
            .collect();
        Recording {
            path: "synthetic.mcap".into(),
            format: SourceFormat::Synthetic,
            groups: vec![Group {
                label: "cell".into(),
                series: vec![Series {
                    label: "steps".into(),
                    sweeps,
                    amplifier: AmplifierState {
                        series_resistance_mohm: rs,
                        c_slow_pf: Some(1.0),
                        holding_mv: holding,
                    },
                    metadata: BTreeMap::new(),
                }],
            }],
            metadata: BTreeMap::new(),
            warnings: Vec::new(),
        }
    }

    fn row(rows: &[QcRow], sweep: Option<usize>) -> &QcRow {
        rows.iter().find(|r| r.sweep == sweep).unwrap()
    }

    #[test]
    fn holding_current_is_the_baseline_before_the_stimulus() {
        let s = sweep(-4.0, 1, true);
        let w = baseline_window(&s, &QcSettings::default());
        assert_eq!(w.source, BaselineSource::CommandTrace);
        assert_eq!(w.from_ms, 0.0, "no start transient: {w:?}");
        let end = w.to_ms;
        assert!((end - 99.0).abs() < 1e-9, "{end}");
        let t = s.trace(TraceKind::Current).unwrap();
        let i = holding_current_pa(&t.samples, FS, end).unwrap();
        // 990 samples of 1 pA noise: SE 0.03 pA; the −50 pA response after 100 ms is excluded.
        assert!((i + 4.0).abs() < 0.15, "{i}");
        let bare = sweep(-4.0, 1, false);
        let w = baseline_window(&bare, &QcSettings::default());
        assert_eq!(
            (w.from_ms, w.to_ms, w.source),
            (0.0, 30.0, BaselineSource::Default)
        );
        let mut rebuilt = bare.clone();
        rebuilt.rebuilt = vec![crate::sources::RebuiltOutput {
            dac_channel: 2,
            position: 2,
            unit: "V".into(),
            amplifier_command: false,
            samples: (0..5000)
                .map(|i| if i >= 2000 { 3.0 * 0.418 } else { 0.0 })
                .collect(),
        }];
        let w = baseline_window(&rebuilt, &QcSettings::default());
        assert_eq!((w.to_ms, w.source), (199.0, BaselineSource::RebuiltOutput));
        // The amplifier's own command stepping earlier ends the window before its edge.
        rebuilt.rebuilt.push(crate::sources::RebuiltOutput {
            dac_channel: 3,
            position: 1,
            unit: "V".into(),
            amplifier_command: true,
            samples: (0..5000)
                .map(|i| if i >= 100 { -0.07 } else { -0.06 })
                .collect(),
        });
        let w = baseline_window(&rebuilt, &QcSettings::default());
        assert_eq!((w.to_ms, w.source), (9.0, BaselineSource::RebuiltOutput));
        assert!(w.detail.contains("DA 3"), "{}", w.detail);
    }

    #[test]
    fn the_window_starts_after_a_transient_at_the_sweep_start() {
        // −4 pA with 1 pA noise; the sweep starts with a +300 pA transient decaying with
        // a time constant of 0.5 ms.
        let mut s = sweep(-4.0, 7, true);
        let t = &mut s.traces[0];
        for (i, x) in t.samples.iter_mut().enumerate().take(100) {
            *x += 300e-12 * (-(i as f64) / 5.0).exp();
        }
        let w = baseline_window(&s, &QcSettings::default());
        assert!(w.after_start_transient, "{w:?}");
        // Mean of the transient over the 1 ms bins: 0.9–1.9 ms 19.4 pA, 2–2.9 ms 2.6 pA:
        // the window starts after the second bin, at 2 ms.
        assert!((w.from_ms - 2.0).abs() < 1e-9, "{w:?}");
        let rows = qc_recording(
            &Recording {
                groups: vec![Group {
                    label: "c".into(),
                    series: vec![Series {
                        label: "s".into(),
                        sweeps: vec![s],
                        amplifier: AmplifierState {
                            series_resistance_mohm: Some(100.0),
                            c_slow_pf: None,
                            holding_mv: Some(-60.0),
                        },
                        metadata: BTreeMap::new(),
                    }],
                }],
                ..recording(&[], None, None)
            },
            &QcSettings::default(),
        );
        let i = rows[0].holding_current_pa.unwrap();
        assert!((i + 4.0).abs() < 0.2, "{i}");
        // A given window replaces the computed one.
        let given = QcSettings {
            baseline_ms: Some((1.0, 2.0)),
            ..QcSettings::default()
        };
        let w = baseline_window(&sweep(-4.0, 7, true), &given);
        assert_eq!(
            (w.from_ms, w.to_ms, w.source),
            (1.0, 2.0, BaselineSource::Given)
        );
    }

    #[test]
    fn a_current_clamp_series_gets_one_row() {
        let mut rec = recording(&[-2.0, -3.0, -4.0], Some(100.0), None);
        let meta = &mut rec.groups[0].series[0].metadata;
        meta.insert("clamp_mode".into(), "current-clamp".into());
        meta.insert("holding_current_pa".into(), "15".into());
        let rows = qc_recording(&rec, &QcSettings::default());
        assert_eq!(rows.len(), 1, "{rows:?}");
        let r = &rows[0];
        assert!(r.current_clamp && !r.judged && !r.pass && r.sweep.is_none());
        assert_eq!(r.reasons, [CURRENT_CLAMP_REASON]);
        assert_eq!(r.holding_current_pa, Some(15.0));
    }

    #[test]
    fn leak_threshold_on_both_sides_with_the_sign_convention() {
        let rows = qc_recording(
            &recording(&[-9.5, -10.5, 9.5, 10.5], Some(100.0), Some(-60.0)),
            &QcSettings::default(),
        );
        assert!(row(&rows, Some(1)).pass, "{:?}", row(&rows, Some(1)));
        let inward = row(&rows, Some(2));
        assert!(!inward.pass);
        assert!(
            inward.reasons[0].contains("more negative than −10 pA"),
            "{:?}",
            inward.reasons
        );
        assert!(
            row(&rows, Some(3)).pass,
            "outward 9.5 pA is within the bound"
        );
        let outward = row(&rows, Some(4));
        assert!(
            !outward.pass && outward.reasons[0].contains("outward"),
            "{:?}",
            outward.reasons
        );
        let series = row(&rows, None);
        assert!(!series.pass);
        assert!(
            series.reasons.iter().any(|r| r == "2 of 4 sweeps fail"),
            "{:?}",
            series.reasons
        );
        assert!(
            (series.holding_current_pa.unwrap() - (-9.5 - 10.5 + 9.5 + 10.5) / 4.0).abs() < 0.1
        );
    }

    #[test]
    fn series_resistance_threshold_on_both_sides() {
        let s = QcSettings::default();
        assert!(qc_recording(&recording(&[-2.0], Some(209.0), Some(-60.0)), &s)[0].pass);
        assert!(
            qc_recording(&recording(&[-2.0], Some(210.0), Some(-60.0)), &s)[0].pass,
            "inclusive"
        );
        let high = &qc_recording(&recording(&[-2.0], Some(211.0), Some(-60.0)), &s)[0];
        assert!(
            !high.pass && high.reasons == ["series resistance 211.0 MΩ is above 210 MΩ"],
            "{:?}",
            high.reasons
        );
        let unknown = &qc_recording(&recording(&[-2.0], None, Some(-60.0)), &s)[0];
        assert!(!unknown.pass && unknown.reasons[0].starts_with("series resistance not recorded"));
        // Thresholds are settings.
        let lenient = QcSettings {
            max_rs_mohm: 250.0,
            max_leak_pa: 20.0,
            ..QcSettings::default()
        };
        assert!(qc_recording(&recording(&[-15.0], Some(240.0), Some(-60.0)), &lenient)[0].pass);
    }

    #[test]
    fn recordings_not_held_at_minus_60_are_marked() {
        let s = QcSettings::default();
        let off = &qc_recording(&recording(&[-2.0], Some(100.0), Some(-30.0)), &s)[0];
        assert!(!off.pass);
        // Held elsewhere, a leak is not judged as well (no contradicting second reason).
        let leaky = &qc_recording(&recording(&[-14.0], Some(100.0), Some(0.0)), &s)[0];
        assert_eq!(leaky.reasons.len(), 1, "{:?}", leaky.reasons);
        assert!(
            off.reasons[0].starts_with("held at -30.0 mV, not at the criteria's -60 mV"),
            "{:?}",
            off.reasons
        );
        // Held elsewhere, a leak beyond the bound is not judged: the one reason says why.
        let leaky = &qc_recording(&recording(&[-15.0], Some(100.0), Some(0.0)), &s)[0];
        assert!(!leaky.pass);
        assert_eq!(leaky.reasons.len(), 1, "{:?}", leaky.reasons);
        assert!(
            leaky.reasons[0].ends_with("the leak criterion (±10 pA at -60 mV) was not checked"),
            "{:?}",
            leaky.reasons
        );
        // Held at −60 mV, the same leak fails on the leak.
        let judged = &qc_recording(&recording(&[-15.0], Some(100.0), Some(-60.0)), &s)[0];
        assert!(judged.reasons[0].contains("more negative than −10 pA"));
        assert!(qc_recording(&recording(&[-2.0], Some(100.0), Some(-57.0)), &s)[0].pass);
        let unknown = &qc_recording(&recording(&[-2.0], Some(100.0), None), &s)[0];
        assert!(!unknown.pass && unknown.reasons[0].starts_with("holding potential not recorded"));
        // A voltage trace supplies the holding potential when the amplifier state lacks it.
        let mut rec = recording(&[-2.0], Some(100.0), None);
        rec.groups[0].series[0].sweeps[0].traces.push(Trace {
            label: "Vmon".into(),
            unit: "V".into(),
            kind: TraceKind::Voltage,
            sample_interval_s: 1.0 / FS,
            t0_s: 0.0,
            samples: vec![-0.0601; 5000],
        });
        let r = &qc_recording(&rec, &s)[0];
        assert!(r.pass, "{:?}", r.reasons);
        assert!((r.holding_potential_mv.unwrap() + 60.1).abs() < 1e-9);
    }

    #[test]
    fn missing_or_mislabelled_current_fails_with_its_reason() {
        let mut rec = recording(&[-2.0], Some(100.0), Some(-60.0));
        rec.groups[0].series[0].sweeps[0].traces[0].unit = "pA".into();
        let r = &qc_recording(&rec, &QcSettings::default())[0];
        assert!(
            !r.pass && r.reasons[0].contains("expected A"),
            "{:?}",
            r.reasons
        );
        rec.groups[0].series[0].sweeps[0].traces.remove(0);
        let r = &qc_recording(&rec, &QcSettings::default())[0];
        assert!(
            !r.pass
                && r.reasons
                    .iter()
                    .any(|x| x.starts_with("no holding current"))
        );
    }
}
