//! Unit tests of `qc`.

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
    assert!((series.holding_current_pa.unwrap() - (-9.5 - 10.5 + 9.5 + 10.5) / 4.0).abs() < 0.1);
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
