//! Unit tests of `measure`.

use super::*;
use crate::protocol::Protocol;
use rand::SeedableRng;
use rand_distr::Distribution;

/// A mechanoreceptor current: inward, rising with τ_rise, decaying with τ_decay,
/// normalized so that its extreme is `peak_pa` (negative = inward).
fn mrc(t_ms: f64, onset_ms: f64, peak_pa: f64, rise_ms: f64, decay_ms: f64) -> f64 {
    let t = t_ms - onset_ms;
    if t <= 0.0 {
        return 0.0;
    }
    let shape = |t: f64| (-t / decay_ms).exp() - (-t / rise_ms).exp();
    let t_peak = (decay_ms / rise_ms).ln() * rise_ms * decay_ms / (decay_ms - rise_ms);
    peak_pa * shape(t) / shape(t_peak)
}

/// (peak value, peak time, half-decay time) of the analytic current smoothed by a 1 ms
/// boxcar, integrated finely, on a 0.02 ms grid — independent of the sampled code path.
fn reference(onset: f64, peak: f64, decay: f64) -> (f64, f64, f64) {
    let boxcar = |t: f64| -> f64 {
        (0..1000)
            .map(|j| mrc(t - 0.5 + (j as f64 + 0.5) * 1e-3, onset, peak, 0.3, decay))
            .sum::<f64>()
            / 1000.0
    };
    let grid: Vec<(f64, f64)> = (0..1500)
        .map(|k| onset + k as f64 * 0.02)
        .map(|t| (t, boxcar(t)))
        .collect();
    let (tp, vp) = grid
        .iter()
        .copied()
        .fold((0.0, 0.0), |a, b| if b.1 < a.1 { b } else { a });
    let th = grid
        .iter()
        .find(|(t, v)| *t > tp && *v >= 0.5 * vp)
        .map_or(f64::NAN, |p| p.0);
    (vp, tp, th - tp)
}

fn synthetic_sweep(noise_pa: f64) -> (Vec<f64>, Vec<Stimulus>) {
    // The shipped step protocol, sweep 5: on at 100 ms, off at 400 ms, 600 ms long.
    let p = Protocol::from_file(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/protocols/steps_1_to_10um.toml"
    )))
    .unwrap();
    let sweep = p.sweep(4).unwrap();
    let stimuli = stimuli_of_sweep(&sweep);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let normal = rand_distr::Normal::new(0.0, noise_pa).unwrap();
    let leak = -6.0;
    let current = (0..sweep.command.len())
        .map(|i| {
            let t = sweep.time_ms(i);
            leak + mrc(t, 101.0, -20.0, 0.3, 8.0)
                + mrc(t, 401.0, -12.0, 0.3, 6.0)
                + normal.sample(&mut rng)
        })
        .collect();
    (current, stimuli)
}

#[test]
fn sure_threshold_matches_hand_computation() {
    // x = [1, 2, 3]: sorted squares 1, 4, 9; risks (3 − 2k + cumsum + (n−k) s)/3:
    // k=1: (3−2+1+2·1)/3 = 4/3; k=2: (3−4+5+1·4)/3 = 8/3; k=3: (3−6+14+0)/3 = 11/3.
    assert_eq!(sure_threshold(&[1.0, -2.0, 3.0]), 1.0);
    assert_eq!(sure_threshold(&[]), 0.0);
}

#[test]
fn on_and_off_peaks_and_decay_of_a_known_current() {
    let (current, stimuli) = synthetic_sweep(0.5);
    assert_eq!(stimuli.len(), 2);
    let m = measure_responses(&current, 1e4, &stimuli, &PeakParams::default()).unwrap();
    assert!((m.baseline_pa + 6.0).abs() < 0.3, "{}", m.baseline_pa);
    let on = m.on().unwrap();
    let off = m.off().unwrap();
    assert!(on.detected && off.detected);
    // The lab's 1 ms boxcar lowers a fast peak: compare with the boxcar of the analytic
    // current, integrated finely (independent of the sampled code path).
    let want_on = reference(101.0, -20.0, 8.0).0;
    let want_off = reference(401.0, -12.0, 6.0).0;
    assert!(want_on > -20.0 && want_on < -18.5, "{want_on}");
    assert!(
        (on.peak_pa - want_on).abs() < 0.5,
        "on {} vs {want_on}",
        on.peak_pa
    );
    assert!(
        (off.peak_pa - want_off).abs() < 0.5,
        "off {} vs {want_off}",
        off.peak_pa
    );
    // Analytic time of the peak: onset + ln(τd/τr) τr τd/(τd − τr).
    let t_peak = 101.0 + (8.0f64 / 0.3).ln() * 0.3 * 8.0 / 7.7;
    assert!(
        (on.peak_time_ms.unwrap() - t_peak).abs() < 0.5,
        "{:?}",
        on.peak_time_ms
    );
    let half = on.decay_half_ms.unwrap();
    let (_, _, want_half) = reference(101.0, -20.0, 8.0);
    assert!((half - want_half).abs() < 0.4, "half {half} vs {want_half}");
    eprintln!(
        "peaks: on {} pA (ref {want_on}), off {} pA (ref {want_off}), half {half} ms (ref {want_half})",
        on.peak_pa, off.peak_pa
    );
    let fit = on.decay_fit.as_ref().unwrap();
    assert!(fit.converged);
    assert!((fit.tau - 8.0).abs() / 8.0 < 0.08, "tau {}", fit.tau);
    let off_fit = off.decay_fit.as_ref().unwrap();
    assert!(
        (off_fit.tau - 6.0).abs() / 6.0 < 0.08,
        "tau {}",
        off_fit.tau
    );
    // Charge of the on-current: ∫ peak·shape = peak (τd − τr)/shape(t_peak), pA·ms.
    assert!(on.charge_pc < 0.0);
}

#[test]
fn no_response_means_zero_amplitude() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let normal = rand_distr::Normal::new(0.0, 1.0).unwrap();
    let current: Vec<f64> = (0..6000).map(|_| -3.0 + normal.sample(&mut rng)).collect();
    let stimuli = [Stimulus {
        start_ms: 100.0,
        end_ms: 100.0,
    }];
    let m = measure_responses(&current, 1e4, &stimuli, &PeakParams::default()).unwrap();
    let r = &m.responses[0];
    assert!(!r.detected, "{r:?}");
    assert_eq!(r.peak_pa, 0.0);
}

#[test]
fn noise_free_prediction_is_measured_too() {
    let (current, stimuli) = synthetic_sweep(1e-12);
    let m = measure_responses(&current, 1e4, &stimuli, &PeakParams::default()).unwrap();
    let on = m.on().unwrap();
    assert!(on.detected);
    let (want, want_t, want_half) = reference(101.0, -20.0, 8.0);
    assert!((on.peak_pa - want).abs() < 0.02, "{} vs {want}", on.peak_pa);
    let t = on.peak_time_ms.unwrap();
    assert!((t - want_t).abs() < 0.1, "{t} vs {want_t}");
    let half = on.decay_half_ms.unwrap();
    assert!((half - want_half).abs() < 0.15, "{half} vs {want_half}");
    // Charge: ∫ of the analytic on-current = peak (τd − τr) / shape(t_peak), pA·ms.
    let t_peak = (8.0f64 / 0.3).ln() * 0.3 * 8.0 / 7.7;
    let shape = (-t_peak / 8.0).exp() - (-t_peak / 0.3).exp();
    let want_q = -20.0 * (8.0 - 0.3) / shape * 1e-3;
    assert!(
        (on.charge_pc - want_q).abs() < 0.01 * want_q.abs(),
        "{} vs {want_q}",
        on.charge_pc
    );
}

#[test]
fn bad_input_is_refused() {
    let p = PeakParams::default();
    assert!(measure_responses(&[], 1e4, &[], &p).is_err());
    assert!(measure_responses(&[0.0, f64::NAN], 1e4, &[], &p).is_err());
    assert!(measure_responses(&[0.0; 10], 0.0, &[], &p).is_err());
    let far = [Stimulus {
        start_ms: 5000.0,
        end_ms: 5000.0,
    }];
    let err = measure_responses(&[0.0; 100], 1e4, &far, &p)
        .unwrap_err()
        .to_string();
    assert!(err.contains("stimulus 1"), "{err}");
}

/// A command through a one-pole smoothing of ~0.1 ms (a filtered rig command), with
/// Gaussian noise of `noise_um`, at 10 kHz.
fn command(level: impl Fn(f64) -> f64, n: usize, noise_um: f64, seed: u64) -> Vec<f64> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let normal = rand_distr::Normal::new(0.0, noise_um.max(1e-300)).unwrap();
    let a = (-1.0f64 / 1.0).exp(); // τ = 1 sample = 0.1 ms
    let mut y = level(0.0);
    (0..n)
        .map(|i| {
            y = a * y + (1.0 - a) * level(i as f64 * 0.1);
            y + if noise_um > 0.0 {
                normal.sample(&mut rng)
            } else {
                0.0
            }
        })
        .collect()
}

fn kinds(found: &[DetectedStimulus]) -> Vec<StimulusKind> {
    found.iter().map(|s| s.kind).collect()
}

#[test]
fn steps_are_found_with_their_edges_sizes_and_positions() {
    // 0 → 4 µm at 100 ms, back at 400 ms; 0.0012 µm noise (0.5 mV at 0.408 V/µm).
    let c = command(
        |t| {
            if (100.0..400.0).contains(&t) {
                4.0
            } else {
                0.0
            }
        },
        6000,
        0.0012,
        3,
    );
    let found = detect_stimuli(&c, 1e4, &DetectParams::default()).unwrap();
    assert_eq!(
        kinds(&found),
        [StimulusKind::Step, StimulusKind::Step],
        "{found:?}"
    );
    let (on, off) = (found[0], found[1]);
    assert!((on.start_ms - 100.0).abs() <= 0.3, "{on:?}");
    assert!((off.start_ms - 400.0).abs() <= 0.3, "{off:?}");
    assert!(on.stop_ms - on.start_ms <= 0.5, "{on:?}");
    assert!((on.size_um - 4.0).abs() < 0.01 && (off.size_um + 4.0).abs() < 0.01);
    assert!(on.position_um > 3.99 && off.position_um.abs() < 0.01);
    // The 0.1 ms filter spreads the edge over ~0.5 ms.
    assert!(on.velocity_um_per_s > 4.0 / 0.6e-3, "{on:?}");
}

#[test]
fn ramps_report_their_duration_and_velocity() {
    // A ramp 0 → 6 µm from 100 to 130 ms (200 µm/s), held, then a step back at 300 ms.
    let level = |t: f64| match t {
        t if t < 100.0 => 0.0,
        t if t < 130.0 => (t - 100.0) * 0.2,
        t if t < 300.0 => 6.0,
        _ => 0.0,
    };
    let c = command(level, 5000, 0.0012, 4);
    let found = detect_stimuli(&c, 1e4, &DetectParams::default()).unwrap();
    assert_eq!(
        kinds(&found),
        [StimulusKind::Ramp, StimulusKind::Step],
        "{found:?}"
    );
    let r = found[0];
    assert!(
        (r.start_ms - 100.0).abs() < 0.5 && (r.stop_ms - 130.0).abs() < 0.5,
        "{r:?}"
    );
    assert!((r.size_um - 6.0).abs() < 0.05, "{r:?}");
    assert!((r.velocity_um_per_s - 200.0).abs() < 5.0, "{r:?}");
    assert!((found[1].size_um + 6.0).abs() < 0.02);
}

#[test]
fn a_pre_indentation_family_gives_cumulative_positions() {
    // 5 µm pre-indentation at 100 ms, +2 at 350, −2 at 550, −5 at 700 (the PrePulse
    // protocol).
    let level = |t: f64| match t {
        t if t < 100.0 => 0.0,
        t if t < 350.0 => 5.0,
        t if t < 550.0 => 7.0,
        t if t < 700.0 => 5.0,
        _ => 0.0,
    };
    let c = command(level, 9000, 0.0012, 5);
    let found = detect_stimuli(&c, 1e4, &DetectParams::default()).unwrap();
    assert_eq!(found.len(), 4, "{found:?}");
    let want = [
        (100.0, 5.0, 5.0),
        (350.0, 2.0, 7.0),
        (550.0, -2.0, 5.0),
        (700.0, -5.0, 0.0),
    ];
    for (f, (t, size, pos)) in found.iter().zip(want) {
        assert_eq!(f.kind, StimulusKind::Step);
        assert!((f.start_ms - t).abs() <= 0.3, "{f:?}");
        assert!((f.size_um - size).abs() < 0.01, "{f:?}");
        assert!((f.position_um - pos).abs() < 0.02, "{f:?}");
    }
}

#[test]
fn a_sine_is_its_onset_and_offset() {
    // A step to 3 µm at 100 ms with a 1 µm, 100 Hz sine on it until 400 ms, then back.
    let level = |t: f64| match t {
        t if (100.0..400.0).contains(&t) => {
            3.0 + (2.0 * std::f64::consts::PI * (t - 100.0) / 10.0).sin()
        }
        _ => 0.0,
    };
    for noise in [0.0, 0.0012] {
        let c = command(level, 6000, noise, 6);
        let found = detect_stimuli(&c, 1e4, &DetectParams::default()).unwrap();
        assert_eq!(
            kinds(&found),
            [StimulusKind::SineOnset, StimulusKind::SineOffset],
            "{found:?}"
        );
        assert!((found[0].start_ms - 100.0).abs() <= 0.3, "{found:?}");
        assert!((found[1].start_ms - 400.0).abs() <= 0.3, "{found:?}");
        assert!(found[1].stop_ms - 400.0 <= 1.0, "{found:?}");
        assert!((found[0].size_um - 3.0).abs() < 0.02, "{found:?}");
        assert!((found[1].size_um + 3.0).abs() < 0.02, "{found:?}");
        assert!(found[1].position_um.abs() < 0.02);
    }
}

#[test]
fn a_flat_command_has_no_stimulus() {
    let c = command(|_| 1.0, 3000, 0.0012, 7);
    assert!(
        detect_stimuli(&c, 1e4, &DetectParams::default())
            .unwrap()
            .is_empty()
    );
    let flat = vec![0.0; 3000];
    assert!(
        detect_stimuli(&flat, 1e4, &DetectParams::default())
            .unwrap()
            .is_empty()
    );
    assert!(detect_stimuli(&[0.0, f64::NAN, 0.0], 1e4, &DetectParams::default()).is_err());
}

#[test]
fn measure_sweep_finds_stimuli_and_responses_together() {
    let (current, _) = synthetic_sweep(0.5);
    // The shipped protocol's edges at 100 and 400 ms, 10 µm.
    let c = command(
        |t| {
            if (100.0..400.0).contains(&t) {
                10.0
            } else {
                0.0
            }
        },
        current.len(),
        0.0012,
        8,
    );
    let m = measure_sweep(
        &c,
        1e4,
        &current,
        1e4,
        &DetectParams::default(),
        &PeakParams::default(),
    )
    .unwrap();
    assert_eq!(m.stimuli.len(), 2);
    let on = m.measurement.on().unwrap();
    let want_on = reference(101.0, -20.0, 8.0).0;
    assert!(
        (on.peak_pa - want_on).abs() < 0.5,
        "{} vs {want_on}",
        on.peak_pa
    );
    let tau = on.decay_fit.as_ref().unwrap().tau;
    assert!((tau - 8.0).abs() / 8.0 < 0.08, "tau {tau}");
}
