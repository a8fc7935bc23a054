//! Measurements the views mark: stimulus edges, on/off peaks, QC of a series.
//!
//! This is the one place the TUI asks for measurements, so that the analysis stage can be
//! swapped in without touching a view.

use super::data::{PeakMark, QcView, TraceData};
use crate::predict::{PeakKind, find_peaks};
use std::collections::HashMap;

use crate::analysis::{QcSettings, qc_recording};
use crate::sources::Recording;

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
            amplitude_pa: p.current_pa,
            on: p.kind == PeakKind::On,
        })
        .collect()
}

/// [`measure_peaks`] of a current smoothed by a centred moving average of
/// `window_samples`: the smoothed trace starts to move half a window before the
/// stimulus does, so the baseline is read where the window has not yet reached the
/// movement (the drive is read `window_samples / 2 + 1` current samples early); the
/// peaks are searched from there on.
pub fn measure_smoothed_peaks(
    smoothed: &TraceData,
    window_samples: usize,
    drive_um: &[f64],
    drive_rate_hz: f64,
) -> Vec<PeakMark> {
    let lead_s = (window_samples / 2 + 1) as f64 * smoothed.dt_s;
    let lead = (lead_s * drive_rate_hz).ceil() as usize;
    let n = drive_um.len();
    let early: Vec<f64> = (0..n).map(|i| drive_um[(i + lead).min(n - 1)]).collect();
    measure_peaks(smoothed, &early, drive_rate_hz)
}

/// Times of the stimulus edges of a depth trace sampled at `rate_hz` (t = 0 at its first
/// sample), s: where each movement of [`crate::predict::peaks::movements`] (the same cut
/// the peak finder makes) starts (its first moved sample) and ends (its last moving
/// sample), sorted; a step's two edges are one time.
pub fn stimulus_edges_s(drive_um: &[f64], rate_hz: f64) -> Vec<f64> {
    let mut t: Vec<f64> = crate::predict::peaks::movements(drive_um)
        .into_iter()
        .flat_map(|(s, e, _)| [s as f64 / rate_hz, e as f64 / rate_hz])
        .collect();
    t.sort_by(f64::total_cmp);
    t.dedup_by(|a, b| (*a - *b).abs() <= 0.5 / rate_hz);
    t
}

/// QC of every sweep of a recording, through the analysis stage
/// ([`crate::analysis::qc_recording`], the paper's inclusion criteria), keyed by
/// (group, series, sweep) counted from 0.
pub fn recording_qc(
    recording: &Recording,
    volts_per_um: f64,
) -> HashMap<(usize, usize, usize), QcView> {
    let settings = QcSettings {
        volts_per_um,
        ..QcSettings::default()
    };
    qc_recording(recording, &settings)
        .into_iter()
        .filter_map(|row| {
            let sweep = row.sweep?;
            let key = (
                row.cell.checked_sub(1)?,
                row.series.checked_sub(1)?,
                sweep.checked_sub(1)?,
            );
            Some((
                key,
                QcView {
                    holding_pa: row.holding_current_pa,
                    series_resistance_mohm: row.series_resistance_mohm,
                    pass: row.pass,
                    reasons: row.reasons,
                },
            ))
        })
        .collect()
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
