//! Recording quality control: holding current, holding potential and series resistance,
//! per sweep and per series, against the paper's inclusion criteria (MODEL.md §3).
//!
//! * Holding current = mean current over the baseline before the first stimulus segment
//!   (the lab's `ExcludeSweeps`: the first segment's duration − 1 ms; without a stimulus
//!   description, the first 30 ms).
//! * Sign (MODEL.md §3, heka-format.md §2.2): inward currents are negative; the criterion
//!   "holding current at −60 mV no more negative than −10 pA" keeps I_hold ≥ −10 pA (a leak
//!   of at most 10 pA). An outward holding current beyond +10 pA is flagged too (it is not a
//!   leak, but no healthy TRN at −60 mV shows it). Both bounds are inclusive, as the lab's
//!   `FilterRecordings` applies `'<210'` as ≤ 210.
//! * Series resistance = 1/G-series (Patchmaster), must be ≤ 210 MΩ; a recording without one
//!   fails with that reason rather than passing unchecked.
//! * The criteria hold at −60 mV: a sweep held elsewhere (beyond ±5 mV) fails with a reason
//!   that says so (the leak bound, stated at −60 mV, is then not checked: one reason, not
//!   two that contradict each other), and a sweep whose holding potential is unknown is
//!   marked likewise (its leak is still checked).

use serde::Serialize;

use super::AnalysisError;
use crate::sources::{Recording, Sweep, TraceKind};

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
        }
    }
}

/// Where the baseline window came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum BaselineSource {
    /// Before the first stimulus of the stimulus rebuilt from the file.
    RebuiltCommand,
    /// Before the first departure of the recorded command trace.
    CommandTrace,
    /// No stimulus found: the default window.
    Default,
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
    /// Holding current, pA (series: the mean over its sweeps).
    pub holding_current_pa: Option<f64>,
    /// Holding potential, mV.
    pub holding_potential_mv: Option<f64>,
    /// Series resistance, MΩ.
    pub series_resistance_mohm: Option<f64>,
    /// Whether every criterion was checked and met.
    pub pass: bool,
    /// Why not (empty when passing).
    pub reasons: Vec<String>,
}

/// End of the QC baseline of a sweep, ms from its start, and where it came from.
pub fn baseline_end_ms(sweep: &Sweep, settings: &QcSettings) -> (f64, BaselineSource) {
    let interval_s = sweep.traces.first().map_or(1e-4, |t| t.sample_interval_s);
    let first_departure = |values: &[f64], scale: f64| -> Option<usize> {
        let v0 = *values.first()?;
        values
            .iter()
            .position(|v| ((v - v0) * scale).abs() > settings.stimulus_threshold_um)
    };
    // The first output of the stimulus description to move: an external device's command
    // (V, read as µm) or the amplifier's own command (its steps bring capacitive transients).
    let rebuilt = sweep
        .rebuilt
        .iter()
        .filter_map(|o| {
            let scale = match (o.amplifier_command, o.unit.as_str()) {
                (false, "V") => 1.0 / settings.volts_per_um,
                // 1 mV of command voltage, 1 pA of command current count as a departure
                // of the threshold.
                (true, "V") => settings.stimulus_threshold_um / 1e-3,
                (true, "A") => settings.stimulus_threshold_um / 1e-12,
                _ => return None,
            };
            first_departure(&o.samples, scale)
        })
        .min();
    let found = if let Some(i) = rebuilt {
        Some((i, BaselineSource::RebuiltCommand))
    } else if let Some(trace) = sweep.trace(TraceKind::Command) {
        let scale = if trace.unit == "V" {
            1.0 / settings.volts_per_um
        } else {
            1.0
        };
        first_departure(&trace.samples, scale).map(|i| (i, BaselineSource::CommandTrace))
    } else {
        None
    };
    match found {
        Some((i, source)) => (
            (i as f64 * interval_s * 1e3 - settings.baseline_margin_ms).max(0.0),
            source,
        ),
        None => (settings.default_baseline_ms, BaselineSource::Default),
    }
}

/// Mean of a trace over `[0, baseline_end_ms)`, in the trace's unit.
fn baseline_mean(
    samples: &[f64],
    sample_rate_hz: f64,
    baseline_end_ms: f64,
) -> Result<f64, AnalysisError> {
    super::check_trace(samples, sample_rate_hz)?;
    let n = ((baseline_end_ms * 1e-3 * sample_rate_hz).floor() as usize).min(samples.len());
    if n == 0 {
        return Err(AnalysisError::NoBaseline { baseline_end_ms });
    }
    Ok(samples[..n].iter().sum::<f64>() / n as f64)
}

/// Mean current over `[0, baseline_end_ms)` of a current trace in A, in pA.
pub fn holding_current_pa(
    current_a: &[f64],
    sample_rate_hz: f64,
    baseline_end_ms: f64,
) -> Result<f64, AnalysisError> {
    Ok(baseline_mean(current_a, sample_rate_hz, baseline_end_ms)? * 1e12)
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
    let mut leak_applies = true;
    match holding_potential_mv {
        None => reasons.push(format!(
            "holding potential not recorded: cannot tell whether it was held at {} mV",
            settings.holding_mv
        )),
        Some(v) if (v - settings.holding_mv).abs() > settings.holding_tolerance_mv => {
            leak_applies = false;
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
        None => reasons.push("no holding current: no current trace with a baseline".into()),
        Some(_) if !leak_applies => {}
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

/// QC of every sweep of every series of a recording, each series followed by its summary.
pub fn qc_recording(recording: &Recording, settings: &QcSettings) -> Vec<QcRow> {
    let mut rows = Vec::new();
    for (g, group) in recording.groups.iter().enumerate() {
        for (s, series) in group.series.iter().enumerate() {
            let rs = series.amplifier.series_resistance_mohm;
            let mut currents = Vec::new();
            let mut failing = 0;
            let mut potentials = Vec::new();
            for (w, sweep) in series.sweeps.iter().enumerate() {
                let (end_ms, _) = baseline_end_ms(sweep, settings);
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
                    Some(t) => match holding_current_pa(&t.samples, t.sample_rate_hz(), end_ms) {
                        Ok(v) => Some(v),
                        Err(e) => {
                            extra.push(e.to_string());
                            None
                        }
                    },
                };
                let potential = series.amplifier.holding_mv.or_else(|| {
                    let t = sweep.trace(TraceKind::Voltage)?;
                    let volts = baseline_mean(&t.samples, t.sample_rate_hz(), end_ms).ok()?;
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
        let (end, source) = baseline_end_ms(&s, &QcSettings::default());
        assert_eq!(source, BaselineSource::CommandTrace);
        assert!((end - 99.0).abs() < 1e-9, "{end}");
        let t = s.trace(TraceKind::Current).unwrap();
        let i = holding_current_pa(&t.samples, FS, end).unwrap();
        // 990 samples of 1 pA noise: SE 0.03 pA; the −50 pA response after 100 ms is excluded.
        assert!((i + 4.0).abs() < 0.15, "{i}");
        let bare = sweep(-4.0, 1, false);
        assert_eq!(
            baseline_end_ms(&bare, &QcSettings::default()),
            (30.0, BaselineSource::Default)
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
        assert_eq!(
            baseline_end_ms(&rebuilt, &QcSettings::default()),
            (199.0, BaselineSource::RebuiltCommand)
        );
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
