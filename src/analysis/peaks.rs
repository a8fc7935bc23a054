//! On and off peaks of every movement of a noise-free depth trace: the model's own answer,
//! beside the lab's measurement in [`super::measure`].
//!
//! The two answer different questions, so both are here, in the one analysis stage:
//! [`super::measure_sweep`] is what the lab's analysis reports for a sweep (leak subtracted,
//! 1 ms smoothing, a SURE detection threshold, on and off = the first and second stimulus
//! found in a noisy command): it is how a recording and a prediction are compared
//! (`wormtouch measure`, with `--scene` for the prediction, and the replay view's marks).
//! [`find_peaks`] is the exact peak of a noise-free current after each movement of the
//! exact depth the model was given (every step of a staircase, every half-cycle of a sine),
//! relative to the current just before that movement: what `Prediction::peaks`, `predict`'s
//! summary, the sweep rows and the behaviour tests report. On a clean step response the
//! two agree to within the smoothing (`agrees_with_the_lab_measurement_on_a_clean_step`).
//!
//! The stimulus is cut into movements: maximal runs of samples in which the depth moves
//! in one direction, ignoring wiggles smaller than 2 % of the largest movement (filter
//! ringing, noise). A movement that indents is followed by an **on** response, one that
//! withdraws by an **off** response. Each response's peak is the sample of largest
//! |I − I_base| between the movement's start and the next movement's start, with I_base
//! the current just before the movement; it is reported relative to I_base.

use serde::Serialize;

/// Whether a peak answers an indentation or a withdrawal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum PeakKind {
    /// After the depth increased.
    On,
    /// After the depth decreased.
    Off,
}

/// One response peak.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Peak {
    /// On or off.
    pub kind: PeakKind,
    /// Time of the peak from the stimulus start, ms.
    pub t_ms: f64,
    /// Peak current relative to the current before the movement, pA.
    pub current_pa: f64,
    /// The current before the movement, pA.
    pub baseline_pa: f64,
    /// Depth change of the movement, µm.
    pub depth_change_um: f64,
}

/// Same-direction movements closer than this many samples are one movement.
const MERGE_GAP: usize = 20;

/// Movements of a depth trace: (first sample, last sample, depth change); the first
/// sample is ≥ 1 (the depth moves between it and the sample before).
pub fn movements(depth_um: &[f64]) -> Vec<(usize, usize, f64)> {
    let mut runs: Vec<(usize, usize, f64)> = Vec::new();
    let mut start: Option<(usize, f64)> = None;
    for i in 1..depth_um.len() {
        let d = depth_um[i] - depth_um[i - 1];
        let sign = if d > 1e-9 {
            1.0
        } else if d < -1e-9 {
            -1.0
        } else {
            0.0
        };
        match start {
            Some((_, sg)) if sg == sign => {}
            Some((s, sg)) => {
                runs.push((s, i - 1, sg));
                start = (sign != 0.0).then_some((i, sign));
            }
            None if sign != 0.0 => start = Some((i, sign)),
            None => {}
        }
    }
    if let Some((s, sg)) = start {
        runs.push((s, depth_um.len() - 1, sg));
    }
    let changes: Vec<(usize, usize, f64)> = runs
        .iter()
        .map(|&(s, e, _)| (s, e, depth_um[e] - depth_um[s - 1]))
        .collect();
    let largest = changes.iter().fold(0.0f64, |m, c| m.max(c.2.abs()));
    let mut merged: Vec<(usize, usize, f64)> = Vec::new();
    for c in changes
        .into_iter()
        .filter(|c| c.2.abs() >= 0.02 * largest && c.2.abs() > 0.0)
    {
        match merged.last_mut() {
            // Two movements the same way within a few samples (split only by a dropped
            // wiggle): one movement.
            Some(last) if (last.2 > 0.0) == (c.2 > 0.0) && c.0 <= last.1 + MERGE_GAP => {
                last.1 = c.1;
                last.2 = depth_um[c.1] - depth_um[last.0 - 1];
            }
            _ => merged.push(c),
        }
    }
    merged
}

/// The on and off peaks of `current_pa` for the stimulus `depth_um`, both at
/// `sample_rate_hz`.
pub fn find_peaks(depth_um: &[f64], current_pa: &[f64], sample_rate_hz: f64) -> Vec<Peak> {
    let n = depth_um.len().min(current_pa.len());
    let moves = movements(&depth_um[..n]);
    let mut peaks = Vec::with_capacity(moves.len());
    for (k, &(s, _, change)) in moves.iter().enumerate() {
        let end = moves.get(k + 1).map_or(n, |m| m.0);
        let base = current_pa[s - 1];
        let mut best = s;
        for i in s..end {
            if (current_pa[i] - base).abs() > (current_pa[best] - base).abs() {
                best = i;
            }
        }
        peaks.push(Peak {
            kind: if change > 0.0 {
                PeakKind::On
            } else {
                PeakKind::Off
            },
            t_ms: best as f64 * 1000.0 / sample_rate_hz,
            current_pa: current_pa[best] - base,
            baseline_pa: base,
            depth_change_um: change,
        });
    }
    peaks
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::{DetectParams, PeakParams, measure_sweep};

    /// A step 20 → 220 ms (10 kHz) and a noise-free response
    /// I(t) = −A (e^{−t/τd} − e^{−t/τr}) after each edge: its analytic peak lies at
    /// t* = τr τd ln(τd/τr) / (τd − τr) with value −A ((τr/τd)^{τr/(τd−τr)} − (τr/τd)^{τd/(τd−τr)}).
    /// Both measurements find it: `find_peaks` exactly (to the sample), the lab's path to
    /// within its 1 ms smoothing.
    #[test]
    fn agrees_with_the_lab_measurement_on_a_clean_step() {
        let (rate, n) = (10_000.0, 4000);
        let (on_at, off_at) = (200usize, 2200usize);
        let (a, tr, td) = (60.0, 1.0, 8.0); // pA, ms, ms
        let pulse = |t_ms: f64| {
            if t_ms < 0.0 {
                0.0
            } else {
                -a * ((-t_ms / td).exp() - (-t_ms / tr).exp())
            }
        };
        let depth: Vec<f64> = (0..n)
            .map(|i| {
                if (on_at..off_at).contains(&i) {
                    5.0
                } else {
                    0.0
                }
            })
            .collect();
        let current: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 * 1e3 / rate;
                -3.0 + pulse(t - on_at as f64 * 0.1) + 0.5 * pulse(t - off_at as f64 * 0.1)
            })
            .collect();
        let t_star = tr * td * (td / tr).ln() / (td - tr);
        let r = tr / td;
        let i_star = -a * (r.powf(tr / (td - tr)) - r.powf(td / (td - tr)));
        let exact = find_peaks(&depth, &current, rate);
        assert_eq!(exact.len(), 2, "{exact:?}");
        assert_eq!(exact[0].kind, PeakKind::On);
        assert_eq!(exact[1].kind, PeakKind::Off);
        // The peak sample is within half a sample of t*, its value within the curvature
        // over that half sample (< 0.1 % here).
        assert!((exact[0].t_ms - (20.0 + t_star)).abs() <= 0.05, "{exact:?}");
        assert!(
            (exact[0].current_pa / i_star - 1.0).abs() < 1e-3,
            "{exact:?}"
        );
        assert!(
            (exact[1].current_pa / (0.5 * i_star) - 1.0).abs() < 2e-3,
            "{exact:?}"
        );
        let lab = measure_sweep(
            &depth,
            rate,
            &current,
            rate,
            &DetectParams::default(),
            &PeakParams::default(),
        )
        .unwrap();
        let (on, off) = (
            lab.measurement.on().unwrap(),
            lab.measurement.off().unwrap(),
        );
        assert!(on.detected && off.detected);
        // 1 ms boxcar of a peak this broad: a few per cent lower, at the same time ± 0.5 ms.
        assert!(
            (on.peak_pa / exact[0].current_pa - 1.0).abs() < 0.05,
            "{on:?}"
        );
        assert!(
            (off.peak_pa / exact[1].current_pa - 1.0).abs() < 0.05,
            "{off:?}"
        );
        assert!(
            (on.peak_time_ms.unwrap() - exact[0].t_ms).abs() <= 0.5,
            "{on:?}"
        );
        assert!(
            (off.peak_time_ms.unwrap() - exact[1].t_ms).abs() <= 0.5,
            "{off:?}"
        );
    }

    #[test]
    fn step_gives_one_on_and_one_off_peak() {
        let mut depth = vec![0.0; 100];
        let mut current = vec![-5.0; 100];
        depth[20..60].fill(10.0);
        current[22] = -30.0;
        current[63] = -25.0;
        let peaks = find_peaks(&depth, &current, 10_000.0);
        assert_eq!(peaks.len(), 2, "{peaks:?}");
        assert_eq!(peaks[0].kind, PeakKind::On);
        assert!((peaks[0].t_ms - 2.2).abs() < 1e-12);
        assert!((peaks[0].current_pa + 25.0).abs() < 1e-12);
        assert_eq!(peaks[1].kind, PeakKind::Off);
        assert!((peaks[1].current_pa + 20.0).abs() < 1e-12);
    }

    #[test]
    fn two_steps_the_same_way_are_two_movements() {
        // 0 → 5 held, then 5 → 10: two on-responses, one off.
        let mut depth = vec![0.0; 300];
        depth[50..150].fill(5.0);
        depth[150..250].fill(10.0);
        let current = vec![0.0; 300];
        let kinds: Vec<PeakKind> = find_peaks(&depth, &current, 10_000.0)
            .iter()
            .map(|p| p.kind)
            .collect();
        assert_eq!(kinds, [PeakKind::On, PeakKind::On, PeakKind::Off]);
    }

    #[test]
    fn sine_gives_alternating_peaks_and_ignores_ringing() {
        let depth: Vec<f64> = (0..1000)
            .map(|i| (i as f64 * 0.02 * std::f64::consts::PI).sin() + 0.001 * ((i % 2) as f64))
            .collect();
        let current = vec![0.0; 1000];
        let peaks = find_peaks(&depth, &current, 10_000.0);
        // 10 cycles: about 20 half-cycle movements, alternating on/off.
        assert!((19..=21).contains(&peaks.len()), "{}", peaks.len());
        for p in peaks.windows(2) {
            assert_ne!(p[0].kind, p[1].kind);
        }
    }
}
