//! The demo session (`recordings/demo.mcap`): a small, clearly synthetic recording that
//! exercises every part of the session layout.
//!
//! Two cells, played the shipped protocols (`protocols/steps_1_to_10um.toml`,
//! `pre_indent_steps.toml`, `sines_5um_offset.toml`; cell 2 only the first two), parsed
//! and sampled by [`crate::protocol`]. Every sweep has the four rig traces: the command
//! (depth × 0.418 V/µm, as the protocol commands it), the photodiode (the stack's motion
//! through the rig's 8-pole 2.5 kHz command filter, 0.8 V/µm, 2 mV noise, 16-bit
//! quantized), the current and the voltage (−60 mV, 50 µV noise). The current is **not**
//! the model of `MODEL.md`: it is a phenomenological stand-in computed from the protocol
//! alone (every increment of the probe's travel, either direction, drives a
//! rise-and-decay kernel, τ_rise 0.5 ms, τ_decay 8 ms, saturating as tanh; inward =
//! negative), plus the cell's leak and 1.5 pA white noise, quantized to 0.1 pA. The
//! session, each cell and each series are labelled `synthetic = true`.
//!
//! Cell 1 passes the inclusion criteria (leak −4 pA, Rs 150 MΩ); cell 2 fails both (leak
//! −25 pA, Rs 240 MΩ), as its `expected_qc` metadata says.

use std::collections::BTreeMap;
use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::protocol::Protocol;
use crate::rig::RigSettings;
use crate::scene::Scene;
use crate::sources::mcap_session::{
    SessionAttachment, SessionCompression, SessionError, WriteSummary, rig_map, write_recording,
};
use crate::sources::{
    AmplifierState, Group, Recording, Series, SourceFormat, Sweep, Trace, TraceKind,
};

/// Default seed of the demo's noise.
pub const DEMO_SEED: u64 = 2019;
/// Device time between one series' last sweep and the next series, s.
pub const SERIES_GAP_S: f64 = 2.0;
/// Photodiode gain of the demo rig, V/µm.
pub const PHOTODIODE_V_PER_UM: f64 = 0.8;

/// A sweep family of the demo: a shipped protocol file, embedded.
#[derive(Clone, Copy)]
struct Family {
    /// Attachment name.
    file: &'static str,
    /// The protocol file's text (as shipped in `protocols/`).
    text: &'static str,
}

const STEPS: Family = Family {
    file: "protocol/steps_1_to_10um.toml",
    text: include_str!("../protocols/steps_1_to_10um.toml"),
};
const PRE_INDENTED: Family = Family {
    file: "protocol/pre_indent_steps.toml",
    text: include_str!("../protocols/pre_indent_steps.toml"),
};
const SINES: Family = Family {
    file: "protocol/sines_5um_offset.toml",
    text: include_str!("../protocols/sines_5um_offset.toml"),
};

impl Family {
    fn protocol(&self) -> Protocol {
        Protocol::from_toml_str(self.text, self.file)
            .unwrap_or_else(|e| unreachable!("shipped protocol {} is valid: {e}", self.file))
    }
}

/// The phenomenological current (pA, inward negative) driven by the probe's travel.
fn synthetic_current_pa(motion_um: &[f64], rate_hz: f64, i_max_pa: f64) -> Vec<f64> {
    let dt_ms = 1000.0 / rate_hz;
    let (decay, rise) = ((-dt_ms / 8.0).exp(), (-dt_ms / 0.5).exp());
    let (mut slow, mut fast) = (0.0, 0.0);
    let mut prev = motion_um.first().copied().unwrap_or(0.0);
    motion_um
        .iter()
        .map(|&w| {
            let travel = (w - prev).abs();
            prev = w;
            slow = slow * decay + travel;
            fast = fast * rise + travel;
            -i_max_pa * ((slow - fast) / 6.0).tanh()
        })
        .collect()
}

fn quantize(v: f64, lsb: f64) -> f64 {
    (v / lsb).round() * lsb
}

struct DemoCell {
    label: &'static str,
    worm: &'static str,
    neuron: &'static str,
    leak_pa: f64,
    rs_mohm: f64,
    c_slow_pf: f64,
    i_max_pa: f64,
    expected_qc: &'static str,
    families: &'static [Family],
}

const CELLS: [DemoCell; 2] = [
    DemoCell {
        label: "cell 1",
        worm: "demo worm 1",
        neuron: "ALM",
        leak_pa: -4.0,
        rs_mohm: 150.0,
        c_slow_pf: 0.9,
        i_max_pa: 55.0,
        expected_qc: "pass",
        families: &[STEPS, PRE_INDENTED, SINES],
    },
    DemoCell {
        label: "cell 2",
        worm: "demo worm 2",
        neuron: "PLM",
        leak_pa: -25.0,
        rs_mohm: 240.0,
        c_slow_pf: 1.2,
        i_max_pa: 35.0,
        expected_qc: "fail: holding current -25 pA (beyond -10 pA), Rs 240 MOhm (>= 210)",
        families: &[STEPS, PRE_INDENTED],
    },
];

const CURRENT_SOURCE: &str = "phenomenological stand-in from the protocol (not the model)";

/// The demo recording, from `seed` (the same seed gives the same samples, bit for bit).
pub fn demo_recording(seed: u64) -> Recording {
    let rig = RigSettings::default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let unit = Normal::new(0.0, 1.0).unwrap_or_else(|_| unreachable!("sigma 1 is valid"));
    // Device time in whole ns, so sweep starts survive the session's 1 ns clock exactly.
    let mut t_ns: u64 = 0;
    let mut groups = Vec::new();
    for cell in &CELLS {
        let mut series_list = Vec::new();
        for family in cell.families {
            let protocol = family.protocol();
            let family_start_ns = t_ns;
            let mut sweeps = Vec::new();
            for sampled in protocol.sweeps() {
                let rate = sampled.sample_rate_hz;
                let depth = &sampled.command;
                let motion = sampled
                    .motion(&rig)
                    .unwrap_or_else(|e| unreachable!("the default rig's filter is valid: {e}"));
                let current = synthetic_current_pa(&motion, rate, cell.i_max_pa);
                let command: Vec<f64> = depth.iter().map(|d| d * rig.volts_per_um).collect();
                let photodiode: Vec<f64> = motion
                    .iter()
                    .map(|m| {
                        let v = 0.05 + PHOTODIODE_V_PER_UM * m + 0.002 * unit.sample(&mut rng);
                        quantize(v, 10.0 / 32768.0)
                    })
                    .collect();
                let current_a: Vec<f64> = current
                    .iter()
                    .map(|i| {
                        let pa = cell.leak_pa + i + 1.5 * unit.sample(&mut rng);
                        quantize(pa, 0.1) * 1e-12
                    })
                    .collect();
                let voltage: Vec<f64> = (0..depth.len())
                    .map(|_| quantize(-0.060 + 0.00005 * unit.sample(&mut rng), 1e-5))
                    .collect();
                let trace = |kind, label: &str, unit: &str, samples| Trace {
                    label: label.into(),
                    unit: unit.into(),
                    kind,
                    sample_interval_s: 1.0 / rate,
                    t0_s: 0.0,
                    samples,
                };
                let start_ns = family_start_ns + (sampled.t0_ms * 1e6).round() as u64;
                let start_s = start_ns as f64 / 1e9;
                sweeps.push(Sweep {
                    label: format!("sweep {}", sampled.index + 1),
                    start_s,
                    traces: vec![
                        trace(TraceKind::Command, "stim", "V", command),
                        trace(TraceKind::Photodiode, "PD", "V", photodiode),
                        trace(TraceKind::Current, "Imon", "A", current_a),
                        trace(TraceKind::Voltage, "Vmon", "V", voltage),
                    ],
                    rebuilt_command_um: None,
                });
                t_ns = start_ns + (sampled.duration_ms() * 1e6).round() as u64;
            }
            t_ns += (SERIES_GAP_S * 1e9) as u64;
            let mut metadata = BTreeMap::new();
            metadata.insert("protocol".into(), family.file.into());
            metadata.insert("synthetic".into(), "true".into());
            metadata.insert("current_source".into(), CURRENT_SOURCE.into());
            metadata.insert("cell.worm".into(), cell.worm.into());
            metadata.insert("cell.neuron".into(), cell.neuron.into());
            metadata.insert("cell.synthetic".into(), "true".into());
            metadata.insert("cell.leak_pa".into(), cell.leak_pa.to_string());
            metadata.insert("cell.expected_qc".into(), cell.expected_qc.into());
            series_list.push(Series {
                label: protocol.name.clone(),
                sweeps,
                amplifier: AmplifierState {
                    series_resistance_mohm: Some(cell.rs_mohm),
                    c_slow_pf: Some(cell.c_slow_pf),
                    holding_mv: Some(-60.0),
                },
                metadata,
            });
        }
        groups.push(Group {
            label: cell.label.into(),
            series: series_list,
        });
        t_ns += 10_000_000_000;
    }
    let mut metadata = BTreeMap::new();
    metadata.insert("synthetic".into(), "true".into());
    metadata.insert("generator".into(), format!("wormtouch demo, seed {seed}"));
    metadata.insert("current_source".into(), CURRENT_SOURCE.into());
    for (k, v) in rig_map(&rig) {
        metadata.insert(format!("rig.{k}"), v);
    }
    metadata.insert(
        "rig.photodiode_volts_per_um".into(),
        PHOTODIODE_V_PER_UM.to_string(),
    );
    Recording {
        path: String::new(),
        format: SourceFormat::Synthetic,
        groups,
        metadata,
        warnings: Vec::new(),
    }
}

/// The attachments of the demo: each protocol file it played and the default scene.
pub fn demo_attachments() -> Vec<SessionAttachment> {
    let mut out: Vec<SessionAttachment> = [STEPS, PRE_INDENTED, SINES]
        .iter()
        .map(|f| SessionAttachment::toml(f.file, f.text))
        .collect();
    out.push(SessionAttachment::toml(
        "scene.toml",
        &Scene::default().to_toml_string(),
    ));
    out
}

/// Generates the demo and writes it to `path` (zstd chunks).
pub fn write_demo(path: &Path, seed: u64) -> Result<WriteSummary, SessionError> {
    write_recording(
        path,
        &demo_recording(seed),
        &demo_attachments(),
        SessionCompression::Zstd,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn steps(levels: &[(f64, usize)]) -> Vec<f64> {
        levels
            .iter()
            .flat_map(|&(v, n)| std::iter::repeat_n(v, n))
            .collect()
    }

    #[test]
    fn synthetic_current_has_equal_on_and_off_peaks_and_doubles_sine_frequency() {
        // A 5 µm step held 300 ms: inward peaks at onset and release, back to ~0 between.
        let depth = steps(&[(0.0, 500), (5.0, 3000), (0.0, 1500)]);
        let i = synthetic_current_pa(&depth, 1e4, 50.0);
        let on = i[500..1000].iter().cloned().fold(0.0, f64::min);
        let off = i[3500..4000].iter().cloned().fold(0.0, f64::min);
        assert!(
            on < -20.0 && (on - off).abs() < 1e-6 * on.abs(),
            "on {on} off {off}"
        );
        assert!(
            i[3400].abs() < 0.1,
            "adapted by the end of the hold: {}",
            i[3400]
        );
        // Sine at 50 Hz: the current's main period is 10 ms (twice the frequency).
        let depth: Vec<f64> = (0..4000)
            .map(|k| 5.0 + (2.0 * std::f64::consts::PI * 50.0 * k as f64 / 1e4).sin())
            .collect();
        let i = synthetic_current_pa(&depth, 1e4, 50.0);
        let tail = &i[2000..];
        let mean = tail.iter().sum::<f64>() / tail.len() as f64;
        let crossings = tail
            .windows(2)
            .filter(|w| (w[0] - mean) < 0.0 && (w[1] - mean) >= 0.0)
            .count();
        // 200 ms of a 100 Hz oscillation: 20 upward crossings.
        assert!((19..=21).contains(&crossings), "{crossings}");
    }

    #[test]
    fn demo_cells_have_the_documented_leak_rs_and_protocol_depths() {
        let rec = demo_recording(DEMO_SEED);
        assert_eq!(rec.groups.len(), 2);
        for (g, want_leak) in [(0usize, -4.0), (1, -25.0)] {
            let s = &rec.groups[g].series[0];
            // Baseline: the protocol's 100 ms hold before the first step, all sweeps.
            let base: Vec<f64> = s
                .sweeps
                .iter()
                .flat_map(|w| {
                    w.trace(TraceKind::Current)
                        .map(|t| t.samples[..950].to_vec())
                })
                .flatten()
                .collect();
            let mean_pa = base.iter().sum::<f64>() / base.len() as f64 * 1e12;
            assert!((mean_pa - want_leak).abs() < 0.2, "cell {g}: {mean_pa} pA");
            assert_eq!(s.metadata["cell.synthetic"], "true");
        }
        assert_eq!(
            rec.groups[1].series[0].amplifier.series_resistance_mohm,
            Some(240.0)
        );
        // Sweep 10 of steps_1_to_10um.toml steps to 10 µm: the command converts back.
        let w = &rec.groups[0].series[0].sweeps[9];
        let cmd = w.trace(TraceKind::Command).unwrap();
        assert!((cmd.samples[2000] / 0.418 - 10.0).abs() < 1e-12);
        // Sweeps of a family keep the protocol's interval (1000 ms).
        let s = &rec.groups[0].series[0];
        assert!((s.sweeps[1].start_s - s.sweeps[0].start_s - 1.0).abs() < 1e-12);
    }

    #[test]
    fn protocol_attachments_are_the_shipped_files() {
        let a = demo_attachments();
        assert_eq!(a.len(), 4);
        let shipped = std::fs::read(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/protocols/pre_indent_steps.toml"
        ))
        .unwrap();
        assert_eq!(a[1].data, shipped);
    }
}
