//! Measurements the views mark: stimulus edges, on/off peaks, QC of a series.
//!
//! This is the one place the TUI asks for measurements, so that the analysis stage can be
//! swapped in without touching a view.

use super::data::{PeakMark, QcView, TraceData};
use crate::predict::{PeakKind, find_peaks};
use crate::sources::Series;

/// On and off peaks of a current for its depth stimulus, through the prediction stage's
/// peak finder ([`crate::predict::find_peaks`]), so recorded and predicted currents are
/// measured by the same code. The stimulus (at `drive_rate_hz`) is read at the current's
/// sample times; peaks are placed at their absolute current (baseline + peak).
pub fn measure_peaks(current: &TraceData, drive_um: &[f64], drive_rate_hz: f64) -> Vec<PeakMark> {
    let s = current.pyramid.samples();
    if s.is_empty() || drive_um.is_empty() || s.iter().any(|v| !v.is_finite()) {
        return Vec::new();
    }
    let depth: Vec<f64> = (0..s.len())
        .map(|i| {
            let t = current.t0_s + i as f64 * current.dt_s;
            let j = (t * drive_rate_hz)
                .round()
                .clamp(0.0, (drive_um.len() - 1) as f64);
            drive_um[j as usize]
        })
        .collect();
    find_peaks(&depth, s, 1.0 / current.dt_s)
        .into_iter()
        .map(|p| PeakMark {
            t_s: current.t0_s + p.t_ms * 1e-3,
            value_pa: p.baseline_pa + p.current_pa,
            on: p.kind == PeakKind::On,
        })
        .collect()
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
    fn peaks_of_a_step_on_both_edges() {
        // 10 kHz: step to 5 µm from 10 to 60 ms; current −2 pA baseline, −20 pA 2 ms
        // after the on edge, −12 pA 2 ms after the off edge.
        let rate = 10_000.0;
        let depth: Vec<f64> = (0..1000)
            .map(|i| if (100..600).contains(&i) { 5.0 } else { 0.0 })
            .collect();
        let cur: Vec<f64> = (0..1000)
            .map(|i| match i {
                120 => -20.0,
                620 => -12.0,
                _ => -2.0,
            })
            .collect();
        let td = TraceData::new("I", 1.0 / rate, 0.0, cur);
        let peaks = measure_peaks(&td, &depth, rate);
        assert_eq!(peaks.len(), 2, "{peaks:?}");
        assert!((peaks[0].t_s - 0.012).abs() < 1e-12 && peaks[0].value_pa == -20.0 && peaks[0].on);
        assert!((peaks[1].t_s - 0.062).abs() < 1e-12 && peaks[1].value_pa == -12.0 && !peaks[1].on);
    }
}
