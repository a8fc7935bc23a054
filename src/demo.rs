//! The demo session (`recordings/demo.mcap`): a small, clearly synthetic recording that
//! exercises every part of the session layout.
//!
//! Two cells, each with three sweep families played on a displacement clamp at 10 kHz
//! (steps 2–10 µm from rest, steps from a 3 µm pre-indentation, sines about 5 µm). Every
//! sweep has the four rig traces: the command (depth × 0.418 V/µm, unfiltered), the
//! photodiode (the probe's motion after a two-pole low-pass standing in for the rig's
//! 2.5 kHz command filter, 0.8 V/µm, 16-bit quantized, 2 mV noise), the current and the
//! voltage. The current is **not** the model of `MODEL.md`: it is a phenomenological
//! stand-in computed from the protocol alone (every increment of the probe's travel, either
//! direction, drives a rise-and-decay kernel, τ_rise 0.5 ms, τ_decay 8 ms, saturating as
//! tanh; inward = negative), plus the cell's leak and 1.5 pA white noise, quantized to
//! 0.1 pA. The session, each cell and each series are labelled `synthetic = true`.
//!
//! Cell 1 passes the inclusion criteria (leak −4 pA, Rs 150 MΩ); cell 2 fails both (leak
//! −25 pA, Rs 240 MΩ), as its `expected_qc` metadata says.

use std::collections::BTreeMap;
use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::rig::RigSettings;
use crate::scene::Scene;
use crate::sources::mcap_session::{
    SessionAttachment, SessionCompression, SessionError, WriteSummary, rig_map, write_recording,
};
use crate::sources::{
    AmplifierState, Group, Recording, Series, SourceFormat, Sweep, Trace, TraceKind,
};

/// Sample rate of the demo, Hz.
pub const DEMO_SAMPLE_RATE_HZ: f64 = 10_000.0;
/// Default seed of the demo's noise.
pub const DEMO_SEED: u64 = 2019;
/// Device time between sweep starts, s.
pub const SWEEP_INTERVAL_S: f64 = 2.0;
/// Photodiode gain of the demo rig, V/µm.
pub const PHOTODIODE_V_PER_UM: f64 = 0.8;

/// One segment of a demo protocol (the DESIGN.md protocol kinds the demo uses).
#[derive(Debug, Clone, Copy)]
enum Segment {
    Hold { depth_um: f64, ms: f64 },
    Step { to_um: f64, ms: f64 },
    Sine { amplitude_um: f64, hz: f64, ms: f64 },
}

/// A sweep family: segments, plus which segment field grows by how much per sweep.
struct Family {
    name: &'static str,
    file: &'static str,
    segments: Vec<Segment>,
    count: usize,
    vary_segment: usize,
    vary_step: f64,
}

fn families() -> Vec<Family> {
    use Segment::*;
    vec![
        Family {
            name: "steps 2-10 um",
            file: "protocol/demo_steps.toml",
            segments: vec![
                Hold {
                    depth_um: 0.0,
                    ms: 50.0,
                },
                Step {
                    to_um: 2.0,
                    ms: 300.0,
                },
                Step {
                    to_um: 0.0,
                    ms: 150.0,
                },
            ],
            count: 5,
            vary_segment: 1,
            vary_step: 2.0,
        },
        Family {
            name: "pre-indented steps",
            file: "protocol/demo_pre_indented.toml",
            segments: vec![
                Hold {
                    depth_um: 0.0,
                    ms: 50.0,
                },
                Step {
                    to_um: 3.0,
                    ms: 200.0,
                },
                Step {
                    to_um: 5.0,
                    ms: 200.0,
                },
                Step {
                    to_um: 3.0,
                    ms: 100.0,
                },
                Step {
                    to_um: 0.0,
                    ms: 50.0,
                },
            ],
            count: 2,
            vary_segment: 2,
            vary_step: 3.0,
        },
        Family {
            name: "sines about 5 um",
            file: "protocol/demo_sines.toml",
            segments: vec![
                Hold {
                    depth_um: 0.0,
                    ms: 50.0,
                },
                Step {
                    to_um: 5.0,
                    ms: 100.0,
                },
                Sine {
                    amplitude_um: 1.0,
                    hz: 50.0,
                    ms: 300.0,
                },
                Step {
                    to_um: 0.0,
                    ms: 50.0,
                },
            ],
            count: 2,
            vary_segment: 2,
            vary_step: 50.0,
        },
    ]
}

impl Family {
    fn sweep_segments(&self, sweep: usize) -> Vec<Segment> {
        let mut segs = self.segments.clone();
        let add = self.vary_step * sweep as f64;
        segs[self.vary_segment] = match segs[self.vary_segment] {
            Segment::Hold { depth_um, ms } => Segment::Hold {
                depth_um: depth_um + add,
                ms,
            },
            Segment::Step { to_um, ms } => Segment::Step {
                to_um: to_um + add,
                ms,
            },
            Segment::Sine {
                amplitude_um,
                hz,
                ms,
            } => Segment::Sine {
                amplitude_um,
                hz: hz + add,
                ms,
            },
        };
        segs
    }

    /// The protocol as a DESIGN.md protocol file (what the attachment holds).
    fn toml(&self) -> String {
        let mut out = format!(
            "name = \"{}\"\nsample_rate_hz = {}\nclamp = \"displacement\"\n",
            self.name, DEMO_SAMPLE_RATE_HZ
        );
        for seg in &self.segments {
            out.push_str("\n[[segment]]\n");
            match *seg {
                Segment::Hold { depth_um, ms } => out.push_str(&format!(
                    "kind = \"hold\"\ndepth_um = {depth_um:?}\nduration_ms = {ms:?}\n"
                )),
                Segment::Step { to_um, ms } => out.push_str(&format!(
                    "kind = \"step\"\nto_um = {to_um:?}\nduration_ms = {ms:?}\n"
                )),
                Segment::Sine { amplitude_um, hz, ms } => out.push_str(&format!(
                    "kind = \"sine\"\namplitude_um = {amplitude_um:?}\nfrequency_hz = {hz:?}\nduration_ms = {ms:?}\n"
                )),
            }
        }
        let field = match self.segments[self.vary_segment] {
            Segment::Hold { .. } => "depth_um",
            Segment::Step { .. } => "to_um",
            Segment::Sine { .. } => "frequency_hz",
        };
        out.push_str(&format!(
            "\n[sweeps]\ncount = {}\ninterval_ms = {:?}\nvary = {{ segment = {}, field = \"{field}\", step = {:?} }}\n",
            self.count,
            SWEEP_INTERVAL_S * 1000.0,
            self.vary_segment + 1,
            self.vary_step
        ));
        out
    }
}

/// The depth waveform of a segment list at `rate_hz`, µm (steps are instantaneous here).
fn depth_waveform(segments: &[Segment], rate_hz: f64) -> Vec<f64> {
    let mut out = Vec::new();
    let mut depth = 0.0;
    for seg in segments {
        let (ms, f): (f64, Box<dyn Fn(f64) -> f64>) = match *seg {
            Segment::Hold { depth_um, ms } => {
                depth = depth_um;
                (ms, Box::new(move |_| depth_um))
            }
            Segment::Step { to_um, ms } => {
                depth = to_um;
                (ms, Box::new(move |_| to_um))
            }
            Segment::Sine {
                amplitude_um,
                hz,
                ms,
            } => {
                let base = depth;
                (
                    ms,
                    Box::new(move |t| {
                        base + amplitude_um * (2.0 * std::f64::consts::PI * hz * t).sin()
                    }),
                )
            }
        };
        let n = (ms * 1e-3 * rate_hz).round() as usize;
        out.extend((0..n).map(|i| f(i as f64 / rate_hz)));
    }
    out
}

/// Two cascaded first-order low-passes at `cutoff_hz` (the probe's motion).
fn low_pass(x: &[f64], rate_hz: f64, cutoff_hz: f64) -> Vec<f64> {
    let a = (-2.0 * std::f64::consts::PI * cutoff_hz / rate_hz).exp();
    let (mut y1, mut y2) = (
        x.first().copied().unwrap_or(0.0),
        x.first().copied().unwrap_or(0.0),
    );
    x.iter()
        .map(|&v| {
            y1 = a * y1 + (1.0 - a) * v;
            y2 = a * y2 + (1.0 - a) * y1;
            y2
        })
        .collect()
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
}

fn cells() -> [DemoCell; 2] {
    [
        DemoCell {
            label: "cell 1",
            worm: "demo worm 1",
            neuron: "ALM",
            leak_pa: -4.0,
            rs_mohm: 150.0,
            c_slow_pf: 0.9,
            i_max_pa: 55.0,
            expected_qc: "pass",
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
        },
    ]
}

/// The demo recording, from `seed` (the same seed gives the same samples, bit for bit).
pub fn demo_recording(seed: u64) -> Recording {
    let rate = DEMO_SAMPLE_RATE_HZ;
    let dt = 1.0 / rate;
    let rig = RigSettings::default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let unit = Normal::new(0.0, 1.0).unwrap_or_else(|_| unreachable!("sigma 1 is valid"));
    let mut t_s = 0.0;
    let mut groups = Vec::new();
    for cell in cells() {
        let mut series_list = Vec::new();
        for family in families() {
            let mut sweeps = Vec::new();
            for k in 0..family.count {
                let depth = depth_waveform(&family.sweep_segments(k), rate);
                let motion = low_pass(&depth, rate, 2500.0);
                let current = synthetic_current_pa(&motion, rate, cell.i_max_pa);
                let n = depth.len();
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
                let voltage: Vec<f64> = (0..n)
                    .map(|_| quantize(-0.060 + 0.00005 * unit.sample(&mut rng), 1e-5))
                    .collect();
                let trace = |kind, label: &str, unit: &str, samples| Trace {
                    label: label.into(),
                    unit: unit.into(),
                    kind,
                    sample_interval_s: dt,
                    t0_s: 0.0,
                    samples,
                };
                sweeps.push(Sweep {
                    label: format!("sweep {}", k + 1),
                    start_s: t_s,
                    traces: vec![
                        trace(TraceKind::Command, "stim", "V", command),
                        trace(TraceKind::Photodiode, "PD", "V", photodiode),
                        trace(TraceKind::Current, "Imon", "A", current_a),
                        trace(TraceKind::Voltage, "Vmon", "V", voltage),
                    ],
                    rebuilt_command_um: None,
                });
                t_s += SWEEP_INTERVAL_S;
            }
            let mut metadata = BTreeMap::new();
            metadata.insert("protocol".into(), family.file.into());
            metadata.insert("synthetic".into(), "true".into());
            metadata.insert(
                "current_source".into(),
                "phenomenological stand-in from the protocol (not the model)".into(),
            );
            metadata.insert("cell.worm".into(), cell.worm.into());
            metadata.insert("cell.neuron".into(), cell.neuron.into());
            metadata.insert("cell.synthetic".into(), "true".into());
            metadata.insert("cell.leak_pa".into(), cell.leak_pa.to_string());
            metadata.insert("cell.expected_qc".into(), cell.expected_qc.into());
            series_list.push(Series {
                label: family.name.into(),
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
        t_s += 10.0;
    }
    let mut metadata = BTreeMap::new();
    metadata.insert("synthetic".into(), "true".into());
    metadata.insert("generator".into(), format!("wormtouch demo, seed {seed}"));
    metadata.insert(
        "current_source".into(),
        "phenomenological stand-in from the protocol (not the model)".into(),
    );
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

/// The attachments of the demo: each family's protocol file and the default scene.
pub fn demo_attachments() -> Vec<SessionAttachment> {
    let mut out: Vec<SessionAttachment> = families()
        .iter()
        .map(|f| SessionAttachment::toml(f.file, &f.toml()))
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

    #[test]
    fn synthetic_current_has_on_and_off_peaks_and_doubles_sine_frequency() {
        // A 5 µm step held 300 ms: inward peaks at onset and release, back to ~0 between.
        let depth = depth_waveform(
            &[
                Segment::Hold {
                    depth_um: 0.0,
                    ms: 50.0,
                },
                Segment::Step {
                    to_um: 5.0,
                    ms: 300.0,
                },
                Segment::Step {
                    to_um: 0.0,
                    ms: 150.0,
                },
            ],
            10_000.0,
        );
        assert_eq!(depth.len(), 5000);
        let i = synthetic_current_pa(&low_pass(&depth, 1e4, 2500.0), 1e4, 50.0);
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
        let depth = depth_waveform(
            &[
                Segment::Hold {
                    depth_um: 5.0,
                    ms: 10.0,
                },
                Segment::Sine {
                    amplitude_um: 1.0,
                    hz: 50.0,
                    ms: 400.0,
                },
            ],
            1e4,
        );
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
    fn demo_cells_have_the_documented_leak_and_rs() {
        let rec = demo_recording(DEMO_SEED);
        assert_eq!(rec.groups.len(), 2);
        for (g, want_leak) in [(0usize, -4.0), (1, -25.0)] {
            let s = &rec.groups[g].series[0];
            // Baseline: the 50 ms hold before the first segment, all sweeps.
            let base: Vec<f64> = s
                .sweeps
                .iter()
                .flat_map(|w| {
                    w.trace(TraceKind::Current)
                        .map(|t| t.samples[..450].to_vec())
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
        // The command converts back to the protocol's depths.
        let w = &rec.groups[0].series[0].sweeps[4];
        let cmd = w.trace(TraceKind::Command).unwrap();
        assert!((cmd.samples[1000] / 0.418 - 10.0).abs() < 1e-12);
    }

    #[test]
    fn protocol_attachments_are_contract_toml() {
        for a in demo_attachments() {
            let text = std::str::from_utf8(&a.data).unwrap();
            let value: toml::Value = toml::from_str(text).unwrap();
            if a.name.starts_with("protocol/") {
                assert!(value.get("segment").and_then(|s| s.as_array()).is_some());
                assert!(value["sweeps"]["vary"]["segment"].as_integer().is_some());
            }
        }
    }
}
