//! The rebuilt stimulus outputs of a series ([`crate::sources::Sweep::rebuilt`]) as one
//! TOML attachment per series, `rebuilt/<group>-<series>.toml` (indices from 0, as in the
//! series record), so that a converted session keeps what QC's baseline window is computed
//! from (recordings/README.md, "Attachments").
//!
//! Each output is stored run-length encoded: `runs = [[value, count], ...]` in the output's
//! unit, consecutive samples of equal value (bit for bit) forming one run. TOML floats are
//! written in shortest round-trip form and parsed exactly, so the samples read back bit for
//! bit.

use serde::{Deserialize, Serialize};

use crate::sources::{RebuiltOutput, Series};

/// Prefix of the rebuilt-output attachments' names.
pub const REBUILT_PREFIX: &str = "rebuilt/";

/// The attachment name for series `series` of group `group` (indices from 0).
pub fn attachment_name(group: u32, series: u32) -> String {
    format!("{REBUILT_PREFIX}{group}-{series}.toml")
}

/// Parses `rebuilt/<group>-<series>.toml` into its indices.
pub fn parse_name(name: &str) -> Option<(u32, u32)> {
    let stem = name.strip_prefix(REBUILT_PREFIX)?.strip_suffix(".toml")?;
    let (g, s) = stem.split_once('-')?;
    Some((g.parse().ok()?, s.parse().ok()?))
}

#[derive(Serialize, Deserialize)]
struct FileDoc {
    group: u32,
    series: u32,
    #[serde(default)]
    sweep: Vec<SweepDoc>,
}

#[derive(Serialize, Deserialize)]
struct SweepDoc {
    /// Sweep index within the series, from 0.
    sweep: u32,
    #[serde(default)]
    output: Vec<OutputDoc>,
}

#[derive(Serialize, Deserialize)]
struct OutputDoc {
    dac_channel: i32,
    position: usize,
    unit: String,
    amplifier_command: bool,
    runs: Vec<(f64, u64)>,
}

/// Encodes the rebuilt outputs of every sweep of `series`; None when it has none.
pub fn encode(group: u32, series_index: u32, series: &Series) -> Option<Vec<u8>> {
    if series.sweeps.iter().all(|w| w.rebuilt.is_empty()) {
        return None;
    }
    let doc = FileDoc {
        group,
        series: series_index,
        sweep: series
            .sweeps
            .iter()
            .enumerate()
            .filter(|(_, w)| !w.rebuilt.is_empty())
            .map(|(i, w)| SweepDoc {
                sweep: i as u32,
                output: w
                    .rebuilt
                    .iter()
                    .map(|o| OutputDoc {
                        dac_channel: o.dac_channel,
                        position: o.position,
                        unit: o.unit.clone(),
                        amplifier_command: o.amplifier_command,
                        runs: runs(&o.samples),
                    })
                    .collect(),
            })
            .collect(),
    };
    toml::to_string(&doc).ok().map(String::into_bytes)
}

fn runs(samples: &[f64]) -> Vec<(f64, u64)> {
    let mut out: Vec<(f64, u64)> = Vec::new();
    for &v in samples {
        match out.last_mut() {
            Some((last, n)) if last.to_bits() == v.to_bits() => *n += 1,
            _ => out.push((v, 1)),
        }
    }
    out
}

/// The rebuilt outputs of one series, by sweep index (from 0).
pub type Decoded = Vec<(u32, Vec<RebuiltOutput>)>;

/// Decodes a rebuilt-output attachment named for `(group, series)`. No output may expand
/// to more than `max_samples` samples (the caller passes a bound from the sweep's traces),
/// so a damaged or hostile attachment cannot claim unbounded memory.
pub fn decode(
    name: &str,
    data: &[u8],
    group: u32,
    series: u32,
    max_samples: u64,
) -> Result<Decoded, String> {
    let text =
        std::str::from_utf8(data).map_err(|e| format!("attachment {name}: not UTF-8: {e}"))?;
    let doc: FileDoc =
        toml::from_str(text).map_err(|e| format!("attachment {name}: {}", e.message()))?;
    if (doc.group, doc.series) != (group, series) {
        return Err(format!(
            "attachment {name}: names group {} series {} inside, {group} {series} in its name",
            doc.group, doc.series
        ));
    }
    let mut out = Vec::new();
    for w in doc.sweep {
        let mut outputs = Vec::new();
        for o in w.output {
            let total = o.runs.iter().try_fold(0u64, |acc, r| acc.checked_add(r.1));
            match total {
                Some(n) if n <= max_samples => {}
                _ => {
                    return Err(format!(
                        "attachment {name}, sweep {}, DA {}: the runs add up to more than \
                         {max_samples} samples (the sweep's traces bound them)",
                        w.sweep + 1,
                        o.dac_channel
                    ));
                }
            }
            let mut samples = Vec::new();
            for (v, n) in o.runs {
                samples.extend(std::iter::repeat_n(v, n as usize));
            }
            outputs.push(RebuiltOutput {
                dac_channel: o.dac_channel,
                position: o.position,
                unit: o.unit,
                amplifier_command: o.amplifier_command,
                samples,
            });
        }
        out.push((w.sweep, outputs));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sources::{AmplifierState, Sweep};

    #[test]
    fn outputs_round_trip_bit_for_bit_and_bad_sizes_are_refused() {
        let samples: Vec<f64> = (0..1000)
            .map(|i| match i {
                0..200 => 0.0,
                200..700 => -0.1730000000000001,
                _ => f64::from(i) * 1e-3,
            })
            .collect();
        let out = RebuiltOutput {
            dac_channel: 3,
            position: 1,
            unit: "V".into(),
            amplifier_command: true,
            samples,
        };
        let series = Series {
            label: "s".into(),
            sweeps: vec![Sweep {
                label: "sweep 1".into(),
                start_s: 0.0,
                traces: vec![],
                rebuilt: vec![out.clone()],
                gaps: vec![],
            }],
            amplifier: AmplifierState::default(),
            metadata: Default::default(),
        };
        let name = attachment_name(1, 2);
        assert_eq!(parse_name(&name), Some((1, 2)));
        let data = encode(1, 2, &series).unwrap();
        let back = decode(&name, &data, 1, 2, 1000).unwrap();
        assert_eq!(back.len(), 1);
        assert_eq!(back[0].0, 0);
        let b = &back[0].1[0];
        assert_eq!(b.samples.len(), 1000);
        assert!(
            b.samples
                .iter()
                .zip(&out.samples)
                .all(|(x, y)| x.to_bits() == y.to_bits())
        );
        assert_eq!(
            (b.dac_channel, b.position, b.amplifier_command),
            (3, 1, true)
        );
        let e = decode(&name, &data, 1, 2, 999).unwrap_err();
        assert!(e.contains("more than 999 samples"), "{e}");
        assert!(
            decode(&name, &data, 0, 2, 1000)
                .unwrap_err()
                .contains("names group 1")
        );
        assert!(decode(&name, b"runs = [", 1, 2, 10).is_err());
    }
}
