//! Measurements the views mark: stimulus edges, on/off peaks, QC of a series.
//!
//! This is the one place the TUI asks for measurements, so that the analysis stage can be
//! swapped in without touching a view.

use super::data::{PeakMark, QcView, TraceData};
use crate::sources::Series;

/// Depth change per sample below which the stimulus counts as still, µm.
const STILL_UM: f64 = 1e-3;

/// Times (s) at which the depth stimulus starts to move after being still.
pub fn stimulus_edges(depth_um: &[f64], sample_rate_hz: f64) -> Vec<f64> {
    let mut edges = Vec::new();
    let mut still = true;
    for i in 1..depth_um.len() {
        let moving = (depth_um[i] - depth_um[i - 1]).abs() > STILL_UM;
        if moving && still {
            edges.push(i as f64 / sample_rate_hz);
        }
        still = !moving;
    }
    edges
}

/// On/off peaks of a current after each stimulus edge: the largest deviation from the
/// mean of the 5 ms before the edge, within the time to the next edge (at most 100 ms).
/// An edge is "on" when it is the first, third, ... of the sweep.
pub fn measure_peaks(current: &TraceData, edges_s: &[f64]) -> Vec<PeakMark> {
    let s = current.pyramid.samples();
    let idx = |t: f64| (((t - current.t0_s) / current.dt_s).round().max(0.0) as usize).min(s.len());
    let mut out = Vec::new();
    for (k, &t) in edges_s.iter().enumerate() {
        let end_t = edges_s
            .get(k + 1)
            .copied()
            .unwrap_or(f64::INFINITY)
            .min(t + 0.1);
        let (b0, e, e1) = (idx(t - 0.005), idx(t), idx(end_t));
        if e <= b0 || e1 <= e {
            continue;
        }
        let base: Vec<f64> = s[b0..e].iter().copied().filter(|v| v.is_finite()).collect();
        if base.is_empty() {
            continue;
        }
        let baseline = base.iter().sum::<f64>() / base.len() as f64;
        let best = s[e..e1]
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .max_by(|a, b| (a.1 - baseline).abs().total_cmp(&(b.1 - baseline).abs()));
        if let Some((i, v)) = best {
            out.push(PeakMark {
                t_s: current.t0_s + (e + i) as f64 * current.dt_s,
                value_pa: *v,
                on: k % 2 == 0,
            });
        }
    }
    out
}

/// Holding current of a series: mean current over the first 10 ms of its first sweep, pA.
fn holding_pa(series: &Series) -> Option<f64> {
    let t = series
        .sweeps
        .first()?
        .trace(crate::sources::TraceKind::Current)?;
    let n = ((0.01 / t.sample_interval_s) as usize).clamp(1, t.samples.len().max(1));
    let v: Vec<f64> = t
        .samples
        .iter()
        .take(n)
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    (!v.is_empty()).then(|| 1e12 * v.iter().sum::<f64>() / v.len() as f64)
}

/// QC of a series by the paper's inclusion criteria (MODEL.md §3): holding current no
/// more negative than −10 pA, series resistance below 210 MΩ.
pub fn series_qc(series: &Series) -> Option<QcView> {
    let holding = holding_pa(series);
    let rs = series.amplifier.series_resistance_mohm;
    if holding.is_none() && rs.is_none() {
        return None;
    }
    let mut reasons = Vec::new();
    if let Some(h) = holding.filter(|h| *h < -10.0) {
        reasons.push(format!("leak {h:.1} pA beyond −10 pA"));
    }
    if let Some(r) = rs.filter(|r| *r >= 210.0) {
        reasons.push(format!("Rs {r:.0} MΩ ≥ 210 MΩ"));
    }
    Some(QcView {
        holding_pa: holding,
        series_resistance_mohm: rs,
        pass: reasons.is_empty(),
        reasons,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edges_and_peaks_of_a_step() {
        // 10 kHz: still 0–10 ms, step to 5 µm at 10 ms, back at 60 ms.
        let rate = 10_000.0;
        let depth: Vec<f64> = (0..1000)
            .map(|i| if (100..600).contains(&i) { 5.0 } else { 0.0 })
            .collect();
        let edges = stimulus_edges(&depth, rate);
        assert_eq!(edges, vec![0.01, 0.06]);
        // Current: −2 pA baseline, −20 pA dip 2 ms after the on edge, −12 pA after off.
        let cur: Vec<f64> = (0..1000)
            .map(|i| match i {
                120 => -20.0,
                620 => -12.0,
                _ => -2.0,
            })
            .collect();
        let td = TraceData::new("I", 1.0 / rate, 0.0, cur);
        let peaks = measure_peaks(&td, &edges);
        assert_eq!(peaks.len(), 2);
        assert!((peaks[0].t_s - 0.012).abs() < 1e-12 && peaks[0].value_pa == -20.0 && peaks[0].on);
        assert!((peaks[1].t_s - 0.062).abs() < 1e-12 && peaks[1].value_pa == -12.0 && !peaks[1].on);
    }
}
