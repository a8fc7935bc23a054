//! Helpers shared by the MCAP tests.

use std::collections::BTreeMap;
use std::path::PathBuf;

use wormtouch::sources::{
    AmplifierState, Group, Recording, Series, SourceFormat, Sweep, Trace, TraceKind,
};

/// A file of `tests/data/mcap/` (the MCAP conformance files; README there); panics naming
/// the path when it is missing.
pub fn sample(name: &str) -> PathBuf {
    let p = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/mcap/")).join(name);
    assert!(p.exists(), "missing sample {}", p.display());
    p
}

/// Deterministic pseudo-random doubles with awkward bit patterns (no RNG dependency).
pub fn awkward(n: usize, seed: u64) -> Vec<f64> {
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..n)
        .map(|i| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let v = (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            match i % 7 {
                0 => v * 1e-12, // pA-scale current in A
                1 => -0.0,
                2 => f64::MIN_POSITIVE * v,
                3 => v * 1e300,
                _ => v,
            }
        })
        .collect()
}

fn trace(kind: TraceKind, label: &str, unit: &str, dt: f64, t0: f64, samples: Vec<f64>) -> Trace {
    Trace {
        label: label.into(),
        unit: unit.into(),
        kind,
        sample_interval_s: dt,
        t0_s: t0,
        samples,
    }
}

/// A two-cell recording with every feature the layout stores.
pub fn rich_recording() -> Recording {
    let mut groups = Vec::new();
    let mut t = 0.0;
    for g in 0..2 {
        let mut series = Vec::new();
        for s in 0..2 {
            let mut sweeps = Vec::new();
            for w in 0..3 {
                let n = 5000 + 1000 * w + 17 * s;
                let seed = (g * 100 + s * 10 + w) as u64;
                let mut traces = vec![
                    trace(TraceKind::Command, "stim", "V", 1e-4, 0.0, awkward(n, seed)),
                    trace(
                        TraceKind::Photodiode,
                        "PD",
                        "V",
                        1e-4,
                        0.0,
                        awkward(n, seed + 1),
                    ),
                    trace(
                        TraceKind::Current,
                        "Imon",
                        "A",
                        1e-4,
                        0.0,
                        awkward(n, seed + 2),
                    ),
                    trace(
                        TraceKind::Voltage,
                        "Vmon",
                        "V",
                        2e-4,
                        0.0005,
                        awkward(n / 2, seed + 3),
                    ),
                ];
                if g == 1 {
                    // An interval that is not a whole number of ns must survive exactly.
                    traces.push(trace(
                        TraceKind::Other,
                        "temp probe",
                        "V",
                        1.0 / 3000.0,
                        0.0,
                        awkward(300, seed + 4),
                    ));
                    // A force transducer's trace (N) gets its own kind and topic.
                    traces.push(trace(
                        TraceKind::Force,
                        "Force",
                        "N",
                        1e-4,
                        0.0,
                        awkward(n, seed + 5),
                    ));
                }
                sweeps.push(Sweep {
                    label: format!("sweep {}", w + 1),
                    start_s: t,
                    traces,
                    rebuilt: vec![],
                    gaps: Vec::new(),
                });
                t += 2.0;
            }
            let mut metadata = BTreeMap::new();
            metadata.insert("cell.worm".to_string(), format!("TU2769 #{g}"));
            metadata.insert("cell.neuron".to_string(), "ALM".to_string());
            metadata.insert("cell.synthetic".to_string(), "true".to_string());
            metadata.insert("protocol".to_string(), format!("protocol/steps{s}.toml"));
            metadata.insert("note".to_string(), "ünïcode ok; = and , too".to_string());
            series.push(Series {
                label: format!("steps {s}"),
                sweeps,
                amplifier: AmplifierState {
                    series_resistance_mohm: Some(150.0 + g as f64 * 70.0 + 0.1),
                    c_slow_pf: if s == 0 { Some(0.8) } else { None },
                    holding_mv: Some(-60.0),
                },
                metadata,
            });
        }
        groups.push(Group {
            label: format!("cell {}", g + 1),
            series,
        });
    }
    let mut metadata = BTreeMap::new();
    metadata.insert("synthetic".to_string(), "true".to_string());
    metadata.insert("rig.volts_per_um".to_string(), "0.418".to_string());
    metadata.insert("rig.travel_um".to_string(), "20".to_string());
    metadata.insert("operator".to_string(), "test".to_string());
    Recording {
        path: String::new(),
        format: SourceFormat::Synthetic,
        groups,
        metadata,
        warnings: Vec::new(),
    }
}
