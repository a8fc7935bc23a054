//! The steady state of each held step of one sweep: one (depth, force) point per hold.
//!
//! A force–indentation point is read where both the probe and the worm have come to rest:
//!
//! 1. **Holds.** The depth's transitions are found as `measure` finds stimuli
//!    ([`detect_stimuli`], the lab's `newStepFind`); a hold runs from the end of one
//!    transition to the start of the next (or the sweep's end). A pause shorter than
//!    [`PlateauParams::min_hold_ms`] is part of the movement (the detector splits the
//!    filtered rise of a large step into two transitions 0.5 ms apart); the stretch after
//!    a sine's onset is an oscillation, not a hold.
//! 2. **Rest.** The samples before the first transition are the rest: the probe at first
//!    contact. Their mean depth is the zero of the depths (depth counts from first
//!    contact) and their mean force the zero of the forces (the transducer's offset).
//! 3. **Window.** The last [`PlateauParams::window_fraction`] of each hold (default the
//!    last half), so the transient after the step (the filtered edge, the creep of a
//!    force-clamped probe, the worm's relaxation) is left out; samples lost in a gap are
//!    left out of every mean.
//! 4. **Flat.** The depth must be steady there: the mean of the window's second half may
//!    differ from that of its first half by at most `max(flat_tol_um, flat_tol_rel · w)`;
//!    a hold still creeping is skipped, with the drift it showed.
//! 5. **Point.** w = mean depth − rest depth, F = mean force − rest force, over the window.
//!    A hold at rest or withdrawn (w < `min_depth_um`) gives no point.
//!
//! The same rule reads a displacement step (depth held, force relaxing to its plateau)
//! and a force clamp (force held, depth creeping to its plateau).

use std::ops::Range;

use serde::Serialize;

use crate::analysis::{AnalysisError, DetectParams, StimulusKind, detect_stimuli};

/// Settings of the plateau rule (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct PlateauParams {
    /// Fraction of each hold, at its end, that is averaged (0 < f ≤ 1).
    pub window_fraction: f64,
    /// Shortest hold, ms: a pause between transitions shorter than this is part of the
    /// movement (the detector splits the filtered rise of a large step into two
    /// transitions 0.5 ms apart).
    pub min_hold_ms: f64,
    /// Shortest rest before the first transition, ms (the transition detector estimates
    /// its noise over the first `detect.noise_window_ms`, so a step inside that window is
    /// not found).
    pub min_rest_ms: f64,
    /// Largest drift of the depth over the window, µm (absolute part).
    pub flat_tol_um: f64,
    /// Largest drift of the depth over the window, as a fraction of the depth from rest.
    pub flat_tol_rel: f64,
    /// Shallowest depth from rest that is a held indentation, µm.
    pub min_depth_um: f64,
    /// How the depth's transitions are found.
    pub detect: DetectParams,
}

impl Default for PlateauParams {
    /// The last half of each hold of at least 5 ms, a rest of at least 10 ms (the
    /// detector's noise window), the depth flat to 0.02 µm or 1 % of the depth (whichever
    /// is larger), points from 0.05 µm deep.
    fn default() -> Self {
        PlateauParams {
            window_fraction: 0.5,
            min_hold_ms: 5.0,
            min_rest_ms: 10.0,
            flat_tol_um: 0.02,
            flat_tol_rel: 0.01,
            min_depth_um: 0.05,
            detect: DetectParams::default(),
        }
    }
}

/// One plateau: the steady state of one hold.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Plateau {
    /// Which hold of the sweep, from 1 (every hold of at least `min_hold_ms` counts, read
    /// or not).
    pub hold: usize,
    /// Start of the averaged window, ms from the first sample.
    pub start_ms: f64,
    /// End of the averaged window, ms from the first sample.
    pub end_ms: f64,
    /// Depth from first contact (the rest level), µm.
    pub depth_um: f64,
    /// Force above the rest force, N.
    pub force_n: f64,
    /// Standard deviation of the force samples in the window, N (the noise, not the error
    /// of the mean).
    pub force_sd_n: f64,
    /// Samples averaged.
    pub samples: usize,
    /// Mean depth of the window's second half minus that of its first half, µm.
    pub drift_um: f64,
}

/// A hold that gave no point, and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SkippedHold {
    /// Which hold of the sweep, from 1.
    pub hold: usize,
    /// Start of the hold, ms from the first sample.
    pub start_ms: f64,
    /// End of the hold, ms from the first sample.
    pub end_ms: f64,
    /// Why it gave no point.
    pub reason: String,
}

/// The plateaus of one sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepPlateaus {
    /// Mean depth before the first transition (first contact), µm.
    pub rest_depth_um: f64,
    /// Mean force before the first transition (the transducer's zero), N.
    pub rest_force_n: f64,
    /// Samples of the rest.
    pub rest_samples: usize,
    /// The holds that gave a point, in time order.
    pub plateaus: Vec<Plateau>,
    /// The holds that did not.
    pub skipped: Vec<SkippedHold>,
}

/// Why a sweep gives no plateaus at all.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlateauError {
    /// The depth and force traces cannot be read (empty, not finite, bad rate).
    #[error("{what}: {source}")]
    Trace {
        /// Which trace.
        what: &'static str,
        /// What is wrong.
        source: AnalysisError,
    },
    /// The settings are out of range.
    #[error("plateau settings: {0}")]
    Params(String),
    /// The depth never moves: no held step.
    #[error("no held step: the probe does not move (no transition in the depth)")]
    NoMovement,
    /// The first transition leaves too little rest before it to set the zero.
    #[error(
        "no rest before the first step: it starts at {first_ms:.2} ms, the rest (first \
         contact, the zero of depth and force) must last at least {min_ms} ms"
    )]
    NoRest {
        /// Start of the first transition, ms.
        first_ms: f64,
        /// The shortest rest allowed, ms.
        min_ms: f64,
    },
}

/// Mean of `x[range]` without the samples in `gaps`; `None` when nothing is left.
fn mean_outside(x: &[f64], range: Range<usize>, gaps: &[Range<usize>]) -> Option<(f64, usize)> {
    let (mut sum, mut n) = (0.0, 0usize);
    for i in range {
        if !gaps.iter().any(|g| g.contains(&i)) {
            sum += x[i];
            n += 1;
        }
    }
    (n > 0).then(|| (sum / n as f64, n))
}

/// The plateaus of one sweep: `depth_um` and `force_n` sampled together at
/// `sample_rate_hz` (the shorter sets the length), `gaps` the sample ranges that are
/// filled, not recorded (module docs for the rule).
pub fn find_plateaus(
    depth_um: &[f64],
    force_n: &[f64],
    sample_rate_hz: f64,
    gaps: &[Range<usize>],
    params: &PlateauParams,
) -> Result<SweepPlateaus, PlateauError> {
    let p = params;
    if !(p.window_fraction > 0.0 && p.window_fraction <= 1.0) {
        return Err(PlateauError::Params(format!(
            "window_fraction {}: expected 0 < f ≤ 1",
            p.window_fraction
        )));
    }
    for (name, v) in [
        ("min_hold_ms", p.min_hold_ms),
        ("min_rest_ms", p.min_rest_ms),
        ("flat_tol_um", p.flat_tol_um),
        ("flat_tol_rel", p.flat_tol_rel),
        ("min_depth_um", p.min_depth_um),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(PlateauError::Params(format!(
                "{name} {v}: expected a finite number ≥ 0"
            )));
        }
    }
    let n = depth_um.len().min(force_n.len());
    let (depth, force) = (&depth_um[..n], &force_n[..n]);
    crate::analysis::check_trace(depth, sample_rate_hz).map_err(|source| PlateauError::Trace {
        what: "depth",
        source,
    })?;
    crate::analysis::check_trace(force, sample_rate_hz).map_err(|source| PlateauError::Trace {
        what: "force",
        source,
    })?;
    let per_ms = sample_rate_hz * 1e-3;
    let ms = |i: usize| i as f64 / per_ms;
    let index = |t_ms: f64| ((t_ms * per_ms).round().max(0.0) as usize).min(n);
    let transitions =
        detect_stimuli(depth, sample_rate_hz, &p.detect).map_err(|source| PlateauError::Trace {
            what: "depth",
            source,
        })?;
    let Some(first) = transitions.first() else {
        // A step inside the detector's noise window hides itself: say so rather than
        // that the probe does not move.
        let moved = depth
            .iter()
            .position(|d| (d - depth[0]).abs() > p.min_depth_um.max(p.flat_tol_um));
        return Err(match moved {
            Some(i) => PlateauError::NoRest {
                first_ms: ms(i),
                min_ms: p.min_rest_ms.max(p.detect.noise_window_ms),
            },
            None => PlateauError::NoMovement,
        });
    };
    let rest_end = index(first.start_ms);
    let rest = mean_outside(depth, 0..rest_end, gaps).zip(mean_outside(force, 0..rest_end, gaps));
    let rest = match rest {
        Some(r) if ms(rest_end) >= p.min_rest_ms => r,
        _ => {
            return Err(PlateauError::NoRest {
                first_ms: first.start_ms,
                min_ms: p.min_rest_ms.max(p.detect.noise_window_ms),
            });
        }
    };
    let ((rest_depth_um, rest_samples), (rest_force_n, _)) = rest;
    let mut out = SweepPlateaus {
        rest_depth_um,
        rest_force_n,
        rest_samples,
        plateaus: Vec::new(),
        skipped: Vec::new(),
    };
    let mut hold = 0;
    for (k, t) in transitions.iter().enumerate() {
        let start = (index(t.stop_ms) + 1).min(n);
        let end = transitions
            .get(k + 1)
            .map_or(n, |next| index(next.start_ms));
        if end <= start || ms(end - start) < p.min_hold_ms {
            // Part of the movement (the detector can split one filtered rise into two
            // runs a fraction of a ms apart), or the tail of the sweep.
            continue;
        }
        hold += 1;
        let mut skip = |reason: String| {
            out.skipped.push(SkippedHold {
                hold,
                start_ms: ms(start),
                end_ms: ms(end),
                reason,
            });
        };
        if t.kind == StimulusKind::SineOnset {
            skip("an oscillation (a sine), not a hold".into());
            continue;
        }
        let len = end - start;
        let w_len = ((len as f64 * p.window_fraction).round() as usize).clamp(2, len);
        let w_start = end - w_len;
        let mid = w_start + w_len / 2;
        let halves =
            mean_outside(depth, w_start..mid, gaps).zip(mean_outside(depth, mid..end, gaps));
        let (Some(((d1, _), (d2, _))), Some((d, count)), Some((f, _))) = (
            halves,
            mean_outside(depth, w_start..end, gaps),
            mean_outside(force, w_start..end, gaps),
        ) else {
            skip("every sample of the window was lost in a gap".into());
            continue;
        };
        let w = d - rest_depth_um;
        let drift = d2 - d1;
        let tol = p.flat_tol_um.max(p.flat_tol_rel * w.abs());
        if drift.abs() > tol {
            skip(format!(
                "the depth is not steady: it drifts {drift:+.4} µm over the last {:.1} ms \
                 (tolerance {tol:.4} µm)",
                ms(w_len)
            ));
            continue;
        }
        if w < p.min_depth_um {
            skip(format!(
                "at {w:+.4} µm from first contact: {}",
                if w < -p.min_depth_um {
                    "withdrawn above the rest level"
                } else {
                    "at rest"
                }
            ));
            continue;
        }
        let force_rel = f - rest_force_n;
        let var = (w_start..end)
            .filter(|i| !gaps.iter().any(|g| g.contains(i)))
            .map(|i| (force[i] - f) * (force[i] - f))
            .sum::<f64>()
            / (count.max(2) - 1) as f64;
        out.plateaus.push(Plateau {
            hold,
            start_ms: ms(w_start),
            end_ms: ms(end),
            depth_um: w,
            force_n: force_rel,
            force_sd_n: var.sqrt(),
            samples: count,
            drift_um: drift,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const RATE: f64 = 10_000.0;

    /// A staircase: rest at `rest_um`, then each (depth from rest, hold ms) in turn.
    fn staircase(rest_um: f64, rest_ms: f64, steps: &[(f64, f64)]) -> Vec<f64> {
        let per_ms = RATE * 1e-3;
        let mut d = vec![rest_um; (rest_ms * per_ms) as usize];
        for &(w, hold_ms) in steps {
            d.extend(std::iter::repeat_n(
                rest_um + w,
                (hold_ms * per_ms) as usize,
            ));
        }
        d
    }

    /// A noise sequence of zero mean, deterministic (sum of incommensurate sines).
    fn wiggle(i: usize, amp: f64) -> f64 {
        let x = i as f64;
        amp * ((0.37 * x).sin() + (1.13 * x + 0.4).sin()) / 2.0
    }

    #[test]
    fn a_staircase_gives_one_point_per_indenting_hold_from_the_rest_level() {
        // Rest at 3 µm (the stack's offset), steps of 2, 4, 6 µm, then back to rest.
        let depth = staircase(
            3.0,
            20.0,
            &[(2.0, 50.0), (4.0, 50.0), (6.0, 80.0), (0.0, 30.0)],
        );
        // Force: 0.1 µN/µm of depth plus a 50 nN offset and noise.
        let force: Vec<f64> = depth
            .iter()
            .enumerate()
            .map(|(i, d)| 1e-7 * (d - 3.0) + 5e-8 + wiggle(i, 2e-9))
            .collect();
        let r = find_plateaus(&depth, &force, RATE, &[], &PlateauParams::default()).unwrap();
        assert!((r.rest_depth_um - 3.0).abs() < 1e-12);
        assert!((r.rest_force_n - 5e-8).abs() < 1e-9, "{}", r.rest_force_n);
        let w: Vec<f64> = r.plateaus.iter().map(|p| p.depth_um).collect();
        assert_eq!(w.len(), 3, "{r:?}");
        for (got, want) in w.iter().zip([2.0, 4.0, 6.0]) {
            assert!((got - want).abs() < 1e-12, "{got} {want}");
        }
        for p in &r.plateaus {
            assert!((p.force_n - 1e-7 * p.depth_um).abs() < 5e-10, "{p:?}");
            assert!(p.force_sd_n > 5e-10 && p.force_sd_n < 3e-9, "{p:?}");
        }
        // The last half of the 80 ms hold: 40 ms, 400 samples, ending at 200 ms.
        let last = &r.plateaus[2];
        assert_eq!(last.samples, 400);
        assert!((last.end_ms - 200.0).abs() < 0.2 && (last.start_ms - 160.0).abs() < 0.2);
        // The return to rest is a hold that gives no point.
        assert_eq!(r.skipped.len(), 1);
        assert!(r.skipped[0].reason.contains("at rest"), "{:?}", r.skipped);
    }

    #[test]
    fn a_creeping_hold_is_read_once_it_settles_and_skipped_while_it_creeps() {
        let per_ms = RATE * 1e-3;
        // Force clamp: the depth jumps to 4 µm and creeps 1 µm more with τ = 5 ms; the
        // detector calls the fast part of the creep part of the transition, and the last
        // half of the hold has settled.
        let mut depth = vec![0.0; (20.0 * per_ms) as usize];
        for i in 0..(100.0 * per_ms) as usize {
            let t = i as f64 / per_ms;
            depth.push(4.0 + 1.0 - (-t / 5.0).exp());
        }
        let mut force = vec![2e-7; depth.len()];
        force[..(20.0 * per_ms) as usize].fill(0.0);
        let r = find_plateaus(&depth, &force, RATE, &[], &PlateauParams::default()).unwrap();
        assert_eq!(r.plateaus.len(), 1, "{r:?}");
        assert!((r.plateaus[0].depth_um - 5.0).abs() < 1e-3);
        assert!((r.plateaus[0].force_n - 2e-7).abs() < 1e-15);
        // A slow creep (0.8 nm/ms, below the detector's threshold) over a 200 ms hold at
        // 1 µm: the window's halves differ by 0.04 µm, over the 0.02 µm tolerance.
        let mut depth = vec![0.0; (20.0 * per_ms) as usize];
        for i in 0..(200.0 * per_ms) as usize {
            depth.push(1.0 + 0.0008 * i as f64 / per_ms);
        }
        let force = vec![0.0; depth.len()];
        let r = find_plateaus(&depth, &force, RATE, &[], &PlateauParams::default()).unwrap();
        assert!(r.plateaus.is_empty(), "{r:?}");
        assert!(r.skipped[0].reason.contains("not steady"), "{r:?}");
        assert!(r.skipped[0].reason.contains("+0.04"), "{r:?}");
    }

    #[test]
    fn gaps_are_left_out_of_the_means() {
        let depth = staircase(0.0, 20.0, &[(5.0, 100.0)]);
        let mut force: Vec<f64> = depth.iter().map(|d| 1e-7 * d).collect();
        // A gap filled with a wrong value inside the window.
        let gap = 900..1000;
        force[gap.clone()].fill(1.0);
        let r = find_plateaus(&depth, &force, RATE, &[gap], &PlateauParams::default()).unwrap();
        let p = &r.plateaus[0];
        assert!((p.force_n - 5e-7).abs() < 1e-15, "{p:?}");
        assert_eq!(p.samples, 400);
    }

    #[test]
    fn a_still_probe_or_a_missing_rest_is_an_error() {
        let flat = vec![1.0; 2000];
        let e = find_plateaus(&flat, &flat, RATE, &[], &PlateauParams::default()).unwrap_err();
        assert_eq!(e, PlateauError::NoMovement);
        // A step 2 ms in (inside the detector's 10 ms noise window) and one 7 ms in (found,
        // but too little rest).
        for rest_ms in [2.0, 7.0] {
            let early = staircase(0.0, rest_ms, &[(5.0, 100.0)]);
            let e =
                find_plateaus(&early, &early, RATE, &[], &PlateauParams::default()).unwrap_err();
            assert!(matches!(e, PlateauError::NoRest { .. }), "{e}");
            assert!(e.to_string().contains("at least 10 ms"), "{e}");
        }
        let mut bad = staircase(0.0, 20.0, &[(5.0, 100.0)]);
        let depth = bad.clone();
        bad[7] = f64::NAN;
        let e = find_plateaus(&depth, &bad, RATE, &[], &PlateauParams::default()).unwrap_err();
        assert!(e.to_string().starts_with("force: sample 7"), "{e}");
    }

    #[test]
    fn short_holds_and_sines_give_no_point() {
        let per_ms = RATE * 1e-3;
        let mut depth = staircase(0.0, 20.0, &[(3.0, 2.0), (0.0, 40.0)]);
        // A 50 Hz sine of 1 µm for 60 ms.
        for i in 0..(60.0 * per_ms) as usize {
            depth.push((2.0 * std::f64::consts::PI * 50.0 * i as f64 / RATE).sin());
        }
        depth.extend(std::iter::repeat_n(0.0, (40.0 * per_ms) as usize));
        let force = vec![0.0; depth.len()];
        let r = find_plateaus(&depth, &force, RATE, &[], &PlateauParams::default()).unwrap();
        assert!(r.plateaus.is_empty(), "{r:?}");
        // The 2 ms pause at 3 µm is part of the movement: the first hold is the rest after.
        assert!(r.skipped[0].reason.contains("at rest"), "{r:?}");
        assert!((r.skipped[0].start_ms - 22.0).abs() < 1.0, "{r:?}");
        assert_eq!(r.skipped[1].reason, "an oscillation (a sine), not a hold");
        assert_eq!(r.skipped.len(), 3, "{r:?}");
    }
}
