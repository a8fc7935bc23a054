//! Measurements the views mark: stimulus edges, on/off peaks, QC of a series.
//!
//! This is the one place the TUI asks for measurements, so that the analysis stage can be
//! swapped in without touching a view.

use super::data::{PeakMark, QcView, TraceData};
use std::collections::HashMap;

use crate::analysis::{
    DetectParams, PeakParams, QcSettings, Stimulus, detect_stimuli, measure_responses, qc_recording,
};
use crate::sources::Recording;

/// On and off peaks of a current for its depth stimulus, measured as `wormtouch measure`
/// measures them (`analysis::detect_stimuli` on the stimulus, `analysis::measure_responses`
/// on the current: leak subtraction, 1 ms smoothing, the lab's threshold and windows), so
/// recorded and predicted currents are marked by the one measurement. Only responses above
/// threshold are marked, at their absolute smoothed current (baseline + peak); a stimulus
/// that indents is an on-response.
pub fn measure_peaks(current: &TraceData, drive_um: &[f64], drive_rate_hz: f64) -> Vec<PeakMark> {
    let s = current.pyramid.samples();
    if s.is_empty() || drive_um.is_empty() || s.iter().any(|v| !v.is_finite()) {
        return Vec::new();
    }
    let Ok(stimuli) = detect_stimuli(drive_um, drive_rate_hz, &DetectParams::default()) else {
        return Vec::new();
    };
    // Stimulus times are from the sweep start; the current's samples from its t0.
    let t0_ms = current.t0_s * 1e3;
    let duration_ms = s.len() as f64 * current.dt_s * 1e3;
    let kept: Vec<_> = stimuli
        .iter()
        .filter(|st| st.start_ms - t0_ms >= 0.0 && st.start_ms - t0_ms < duration_ms)
        .collect();
    let windows: Vec<Stimulus> = kept
        .iter()
        .map(|st| Stimulus {
            start_ms: st.start_ms - t0_ms,
            end_ms: st.stop_ms - t0_ms,
        })
        .collect();
    let Ok(m) = measure_responses(s, 1.0 / current.dt_s, &windows, &PeakParams::default()) else {
        return Vec::new();
    };
    m.responses
        .iter()
        .zip(&kept)
        .filter(|(r, _)| r.detected)
        .filter_map(|(r, st)| {
            Some(PeakMark {
                t_s: current.t0_s + r.peak_time_ms? * 1e-3,
                value_pa: m.baseline_pa + r.peak_pa,
                amplitude_pa: r.peak_pa,
                on: st.size_um > 0.0,
            })
        })
        .collect()
}

/// Times of the stimulus edges of a depth trace sampled at `rate_hz` (t = 0 at its first
/// sample), s: where each movement of [`crate::analysis::movements`] (the same cut
/// the peak finder makes) starts (its first moved sample) and ends (its last moving
/// sample), sorted; a step's two edges are one time.
pub fn stimulus_edges_s(drive_um: &[f64], rate_hz: f64) -> Vec<f64> {
    let mut t: Vec<f64> = crate::analysis::movements(drive_um)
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
        // 10 kHz: step to 5 µm from 40 to 240 ms; current −2 pA baseline, an inward
        // response of 20 pA (τ_rise 1 ms, τ_decay 8 ms: the peak comes after the lab's 1.2 ms
        // artefact skip) after the on edge and of 12 pA after the off edge.
        let rate = 10_000.0;
        let depth: Vec<f64> = (0..4000)
            .map(|i| if (400..2400).contains(&i) { 5.0 } else { 0.0 })
            .collect();
        let (tr, td) = (1.0f64, 8.0f64);
        let t_peak = (td / tr).ln() * tr * td / (td - tr);
        let shape = |s: f64| {
            if s > 0.0 {
                (-s / td).exp() - (-s / tr).exp()
            } else {
                0.0
            }
        };
        let norm = shape(t_peak);
        let cur: Vec<f64> = (0..4000)
            .map(|i| {
                let t = i as f64 / 10.0;
                -2.0 - 20.0 * shape(t - 40.0) / norm - 12.0 * shape(t - 240.0) / norm
            })
            .collect();
        let td_ = TraceData::new("I", 1.0 / rate, 0.0, cur);
        let peaks = measure_peaks(&td_, &depth, rate);
        assert_eq!(peaks.len(), 2, "{peaks:?}");
        assert!(peaks[0].on && !peaks[1].on);
        // The 1 ms moving average lowers the peak a little (< 8 %) and moves it < 0.3 ms.
        assert!(
            (peaks[0].t_s - (0.040 + t_peak * 1e-3)).abs() < 0.3e-3,
            "{peaks:?}"
        );
        assert!(
            (peaks[1].t_s - (0.240 + t_peak * 1e-3)).abs() < 0.3e-3,
            "{peaks:?}"
        );
        assert!(
            peaks[0].value_pa < -2.0 - 0.92 * 20.0 && peaks[0].value_pa > -22.0,
            "{peaks:?}"
        );
        assert!(
            peaks[1].value_pa < -2.0 - 0.92 * 12.0 && peaks[1].value_pa > -14.0,
            "{peaks:?}"
        );
    }
}
