//! The voltages the simulated board plays: a protocol's sweeps at the rig's gain.
//!
//! Interim reader until `protocol::Protocol` lands: `hold`, `step` and `ramp`
//! (`duration_ms`) segments and a `[sweeps]` count and interval, without `vary`.

use std::path::Path;

use anyhow::{Context, bail};
use wormtouch::rig::RigSettings;

/// One sweep's channels, V.
pub struct SweepWave {
    /// Piezo command, V.
    pub command_v: Vec<f64>,
    /// Photodiode, V.
    pub photodiode_v: Vec<f64>,
}

/// What to play.
pub struct Plan {
    /// Sample rate, Hz.
    pub sample_rate_hz: f64,
    /// Sweep start to sweep start, s.
    pub interval_s: f64,
    /// The sweeps.
    pub sweeps: Vec<SweepWave>,
}

/// Reads the protocol at `path` and turns it into voltages.
pub fn load(path: &Path, rig: &RigSettings) -> anyhow::Result<Plan> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading protocol {}", path.display()))?;
    let doc: toml::Table =
        toml::from_str(&text).with_context(|| format!("{}: not valid TOML", path.display()))?;
    let num = |t: &toml::Table, key: &str| -> Option<f64> {
        t.get(key)
            .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
    };
    let rate = num(&doc, "sample_rate_hz").unwrap_or(10_000.0);
    let mut depth = Vec::new();
    let mut current = 0.0;
    let segments = doc
        .get("segment")
        .and_then(|s| s.as_array())
        .with_context(|| format!("{}: no [[segment]]", path.display()))?;
    for (i, seg) in segments.iter().enumerate() {
        let seg = seg
            .as_table()
            .with_context(|| format!("{}: segment {} is not a table", path.display(), i + 1))?;
        let kind = seg.get("kind").and_then(|k| k.as_str()).unwrap_or("");
        let ms = num(seg, "duration_ms")
            .with_context(|| format!("{}: segment {}: needs duration_ms", path.display(), i + 1))?;
        let n = (ms * 1e-3 * rate).round() as usize;
        match kind {
            "hold" => {
                current = num(seg, "depth_um").unwrap_or(current);
                depth.extend(std::iter::repeat_n(current, n));
            }
            "step" => {
                current = num(seg, "to_um").unwrap_or(current);
                depth.extend(std::iter::repeat_n(current, n));
            }
            "ramp" => {
                let to = num(seg, "to_um").unwrap_or(current);
                for k in 1..=n {
                    depth.push(current + (to - current) * k as f64 / n as f64);
                }
                current = to;
            }
            other => bail!(
                "{}: segment {}: kind `{other}` is not supported by the interim reader",
                path.display(),
                i + 1
            ),
        }
    }
    let sweeps = doc.get("sweeps").and_then(|s| s.as_table());
    let count = sweeps
        .and_then(|s| s.get("count"))
        .and_then(|c| c.as_integer())
        .unwrap_or(1)
        .max(1) as usize;
    let interval_s = sweeps
        .and_then(|s| num(s, "interval_ms"))
        .map_or(depth.len() as f64 / rate, |ms| ms * 1e-3);
    let command_v: Vec<f64> = depth.iter().map(|&d| d * rig.volts_per_um).collect();
    Ok(Plan {
        sample_rate_hz: rate,
        interval_s,
        sweeps: (0..count)
            .map(|_| SweepWave {
                photodiode_v: command_v.clone(),
                command_v: command_v.clone(),
            })
            .collect(),
    })
}
