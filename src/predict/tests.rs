//! Predictor tests on the analytic dimple library (the real mechanics' tests are in
//! `tests/`).

use std::sync::Arc;

use super::*;
use crate::channels::ChainMode;
use crate::channels::synthetic::Dimple;

/// A 10 µm step, rising over 0.5 ms (raised cosine), held `hold_ms`, then back.
pub(crate) fn step_stimulus(depth_um: f64, hold_ms: f64, rate_hz: f64) -> Vec<f64> {
    let n_hold = (hold_ms * rate_hz / 1000.0) as usize;
    let n_edge = (0.5 * rate_hz / 1000.0) as usize;
    let edge = |i: usize| 0.5 - 0.5 * (std::f64::consts::PI * i as f64 / n_edge as f64).cos();
    let mut w = vec![0.0; 20];
    w.extend((0..=n_edge).map(|i| depth_um * edge(i)));
    w.extend(std::iter::repeat_n(depth_um, n_hold));
    w.extend((0..=n_edge).map(|i| depth_um * (1.0 - edge(i))));
    w.extend(std::iter::repeat_n(0.0, n_hold));
    w
}

fn small_scene(realizations: usize) -> Scene {
    let mut scene = Scene::default();
    scene.channels.realizations = realizations;
    scene.channels.g0 = 7.2;
    scene.channels.g1 = 500.0;
    scene
}

fn library() -> Arc<DeformationLibrary> {
    Arc::new(Dimple::default().library(12.0, 25))
}

#[test]
fn streaming_equals_batch_bit_for_bit() {
    let scene = small_scene(6);
    let lib = library();
    let w = step_stimulus(10.0, 30.0, 10_000.0);
    let options = PredictOptions {
        variance: true,
        ..PredictOptions::default()
    };
    let mut batch = Predictor::new(&scene, lib.clone(), 10_000.0, options.clone()).unwrap();
    let whole = batch.push(&w);
    let mut stream = Predictor::new(&scene, lib, 10_000.0, options).unwrap();
    let mut parts = PredictionBlock::default();
    let mut noise = Vec::new();
    // Blocks of uneven sizes, including empty ones and single samples.
    let mut at = 0;
    for (k, size) in [1usize, 0, 7, 64, 1, 333, 1000].iter().cycle().enumerate() {
        if at >= w.len() || k > 10_000 {
            break;
        }
        let end = (at + size).min(w.len());
        let b = stream.push(&w[at..end]);
        assert_eq!(b.first_sample, at as u64);
        parts.current_mean_pa.extend(b.current_mean_pa);
        parts.current_sd_pa.extend(b.current_sd_pa);
        noise.extend(b.channel_noise_sd_pa.unwrap());
        at = end;
    }
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&whole.current_mean_pa), bits(&parts.current_mean_pa));
    assert_eq!(bits(&whole.current_sd_pa), bits(&parts.current_sd_pa));
    assert_eq!(bits(&whole.channel_noise_sd_pa.unwrap()), bits(&noise));
}

#[test]
fn thread_count_does_not_change_results() {
    let scene = small_scene(5);
    let lib = library();
    let w = step_stimulus(8.0, 10.0, 10_000.0);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            predict_sweep(
                &scene,
                lib.clone(),
                &w,
                10_000.0,
                &PredictOptions::default(),
            )
            .unwrap()
            .current_mean_pa
        })
    };
    assert_eq!(run(1), run(3));
}

#[test]
fn skipped_channels_equal_stepped_ones() {
    // The closed-form share of unreached channels must equal stepping every channel.
    let scene = small_scene(3);
    let lib = library();
    let w = step_stimulus(10.0, 10.0, 10_000.0);
    let skip = predict_sweep(
        &scene,
        lib.clone(),
        &w,
        10_000.0,
        &PredictOptions::default(),
    )
    .unwrap();
    let mut all = PredictOptions::default();
    all.ensemble.reach_tolerance = -1.0;
    let full = predict_sweep(&scene, lib, &w, 10_000.0, &all).unwrap();
    assert!(full.reached_channels > skip.reached_channels);
    for (a, b) in skip.current_mean_pa.iter().zip(&full.current_mean_pa) {
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }
}

#[test]
fn resting_current_is_closed_form() {
    // Before the stimulus every channel is at the resting equilibrium: the current is the
    // channel count times i_o P_o + i_s P_s at G = g0, from the Boltzmann weights.
    let scene = small_scene(1);
    let lib = library();
    let mut p = Predictor::new(&scene, lib, 10_000.0, PredictOptions::default()).unwrap();
    let b = p.push(&[0.0; 10]);
    let count = p.ensemble().realizations()[0].channels.len() as f64;
    let (g, a) = (scene.channels.g0, scene.channels.a);
    let w = [1.0, (-(1.0 - a) * g).exp(), (-g).exp()];
    let z: f64 = w.iter().sum();
    let io = scene.channels.i_open_pa;
    let expect = count * (io * w[2] / z + io * scene.channels.i_sub_ratio * w[1] / z);
    for c in b.current_mean_pa {
        assert!((c - expect).abs() < 1e-9, "{c} vs {expect}");
    }
}

#[test]
fn exact_and_tabulated_chains_agree() {
    let scene = small_scene(2);
    let lib = library();
    let w = step_stimulus(10.0, 20.0, 10_000.0);
    let exact = predict_sweep(
        &scene,
        lib.clone(),
        &w,
        10_000.0,
        &PredictOptions::default(),
    )
    .unwrap();
    let mut t = PredictOptions::default();
    t.ensemble.chain_mode = ChainMode::Tabulated;
    let table = predict_sweep(&scene, lib, &w, 10_000.0, &t).unwrap();
    for (a, b) in exact.current_mean_pa.iter().zip(&table.current_mean_pa) {
        assert!((a - b).abs() < 1e-4, "{a} vs {b}");
    }
}

#[test]
fn step_response_adapts_with_on_and_off_peaks() {
    let scene = small_scene(4);
    let lib = library();
    let w = step_stimulus(10.0, 100.0, 10_000.0);
    let p = predict_sweep(&scene, lib, &w, 10_000.0, &PredictOptions::default()).unwrap();
    assert_eq!(p.peaks.len(), 2, "{:?}", p.peaks);
    let (on, off) = (p.peaks[0], p.peaks[1]);
    assert_eq!(on.kind, PeakKind::On);
    assert_eq!(off.kind, PeakKind::Off);
    // Inward (negative) currents that adapt: back near baseline after the 100 ms hold.
    assert!(
        on.current_pa < -1.0 && off.current_pa < -1.0,
        "{on:?} {off:?}"
    );
    let end_of_hold = 20 + 5 + 1000;
    let rest = p.current_mean_pa[0];
    assert!((p.current_mean_pa[end_of_hold] - rest).abs() < 0.1 * on.current_pa.abs());
}

#[test]
fn force_clamp_inverts_the_force_curve() {
    let lib = library();
    let forces: Vec<f64> = [0.0, 2.0, 5.0, 9.0].to_vec();
    let depths = depth_from_force(&lib, &forces);
    for (f, w) in forces.iter().zip(&depths) {
        // Dimple force curve: 0.9 w (1 + w/10), tabulated on a 0.5 µm grid.
        assert!((0.9 * w * (1.0 + w / 10.0) - f).abs() < 0.01, "{f} → {w}");
    }
}

#[test]
fn recruitment_profile_shows_channels_under_the_bead() {
    let scene = small_scene(3);
    let lib = library();
    let mut p = Predictor::new(&scene, lib, 10_000.0, PredictOptions::default()).unwrap();
    let w = step_stimulus(10.0, 0.0, 10_000.0);
    p.push(&w[..30]);
    let profile = p.recruitment_profile(-200.0, 200.0, 8);
    // Bins 3 and 4 straddle the bead; the outer bins are at rest.
    assert!(profile[3].max(profile[4]) > 2.0 * profile[0], "{profile:?}");
    assert!(profile.iter().all(|v| v.is_finite()));
}

#[test]
fn resting_aggregate_equals_stepping_every_channel() {
    // Dormant channels summed in closed form (with their remaining relaxation) vs every
    // channel stepped at every sample. The stepping's midpoint rule makes up to its local
    // error target per sample, and a still chain relaxing over ~300 samples adds those
    // up (at the default 1e-8 both are ≈ 8e-6 pA from a tight reference, mostly from the
    // edges; at 1e-12 the stepped holds alone drift by 6e-8 pA), so both run at a 1e-15
    // target: what is left is the closed form's own error.
    let scene = small_scene(3);
    let lib = library();
    let w = step_stimulus(10.0, 60.0, 10_000.0);
    let mut on = PredictOptions {
        variance: true,
        ..PredictOptions::default()
    };
    on.ensemble.max_local_error = 1e-15;
    on.ensemble.max_substeps = 4096;
    let mut off = on.clone();
    off.ensemble.dormancy_error_pa = -1.0;
    let a = predict_sweep(&scene, lib.clone(), &w, 10_000.0, &on).unwrap();
    let b = predict_sweep(&scene, lib.clone(), &w, 10_000.0, &off).unwrap();
    // The work saved at the default target: a third of the channel-steps.
    let mut default_off = PredictOptions::default();
    default_off.ensemble.dormancy_error_pa = -1.0;
    let da = predict_sweep(
        &scene,
        lib.clone(),
        &w,
        10_000.0,
        &PredictOptions::default(),
    );
    let db = predict_sweep(&scene, lib, &w, 10_000.0, &default_off);
    let (da, db) = (da.unwrap().channel_steps, db.unwrap().channel_steps);
    assert!(
        2 * da < db && a.channel_steps < b.channel_steps,
        "{da} vs {db}"
    );
    let worst = |x: &[f64], y: &[f64]| {
        x.iter()
            .zip(y)
            .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()))
    };
    let mean = worst(&a.current_mean_pa, &b.current_mean_pa);
    let noise = worst(
        &a.channel_noise_sd_pa.unwrap(),
        &b.channel_noise_sd_pa.unwrap(),
    );
    eprintln!("dormant vs stepped: mean {mean:.2e} pA, channel-noise SD {noise:.2e} pA");
    assert!(
        mean < 1e-8 && noise < 1e-8,
        "mean {mean:e} pA, channel-noise SD {noise:e} pA"
    );
}

#[test]
fn bad_options_and_libraries_are_typed_errors() {
    let scene = small_scene(1);
    let lib = library();
    for rate in [0.0, -1.0, f64::NAN, 1e9] {
        let err = Predictor::new(&scene, lib.clone(), rate, PredictOptions::default()).unwrap_err();
        assert!(err.to_string().contains("sample_rate_hz"), "{err}");
    }
    let mut broken = (*lib).clone();
    broken.force_un.pop();
    let err = Predictor::new(
        &scene,
        Arc::new(broken),
        10_000.0,
        PredictOptions::default(),
    )
    .unwrap_err();
    assert!(matches!(err, PredictError::Library(_)), "{err}");
    let err = predict_sweep(
        &scene,
        lib,
        &[0.0, f64::NAN],
        10_000.0,
        &PredictOptions::default(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("non-finite"), "{err}");
}

#[test]
fn error_budget_bounds_the_mean_current_error() {
    // The fast settings against the exact default on a step and a fast sine: the measured
    // error of the mean current stays within the budget, the work falls, and streaming in
    // uneven blocks still equals the whole stimulus bit for bit.
    let scene = small_scene(3);
    let lib = library();
    let mut sine = step_stimulus(10.0, 20.0, 10_000.0);
    sine.extend((0..1500).map(|i| 5.0 + 2.0 * (i as f64 * 0.0628).sin()));
    for w in [step_stimulus(10.0, 40.0, 10_000.0), sine] {
        let exact = predict_sweep(
            &scene,
            lib.clone(),
            &w,
            10_000.0,
            &PredictOptions::default(),
        )
        .unwrap();
        let fast_options = PredictOptions {
            ensemble: EnsembleOptions::fast(),
            variance: false,
        };
        let fast = predict_sweep(&scene, lib.clone(), &w, 10_000.0, &fast_options).unwrap();
        let budget = fast_options.ensemble.error_budget_pa;
        let worst = exact
            .current_mean_pa
            .iter()
            .zip(&fast.current_mean_pa)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(
            worst <= budget,
            "max |ΔI| {worst:e} pA over budget {budget}"
        );
        assert!(worst > 0.0, "the shortcuts changed nothing");
        assert!(
            fast.channel_steps < exact.channel_steps,
            "{} vs {}",
            fast.channel_steps,
            exact.channel_steps
        );
        let mut o = fast_options.clone();
        o.ensemble.max_depth_um = Some(w.iter().fold(0.0f64, |m, &v| m.max(v)));
        let mut p = Predictor::new(&scene, lib.clone(), 10_000.0, o).unwrap();
        let mut streamed = Vec::new();
        let mut at = 0;
        for (k, len) in [1usize, 7, 100, 333, 5].iter().cycle().enumerate() {
            if at >= w.len() || k > 10_000 {
                break;
            }
            let end = (at + len).min(w.len());
            streamed.extend(p.push(&w[at..end]).current_mean_pa);
            at = end;
        }
        assert_eq!(streamed, fast.current_mean_pa);
    }
}

#[test]
fn bad_error_budget_is_refused() {
    let mut o = PredictOptions::default();
    o.ensemble.error_budget_pa = f64::NAN;
    let err = Predictor::new(&small_scene(1), library(), 10_000.0, o).unwrap_err();
    assert!(err.to_string().contains("error_budget_pa"), "{err}");
}

#[test]
fn responding_channels_follow_the_stimulus_size() {
    // Every channel whose filament the dimple moves at all is stepped, for a 0.03 µm step
    // as for a 10 µm one; the channels the stimulus drives (open probability moved by at
    // least 0.01 from rest) are none for the first and many for the second.
    let scene = small_scene(2);
    let lib = library();
    let run = |depth_um: f64| {
        let w = step_stimulus(depth_um, 20.0, 10_000.0);
        predict_sweep(
            &scene,
            lib.clone(),
            &w,
            10_000.0,
            &PredictOptions::default(),
        )
        .unwrap()
    };
    let (tiny, large) = (run(0.03), run(10.0));
    assert!(tiny.reached_channels > 0.0);
    assert!(
        tiny.responding_channels == 0.0 && tiny.responding_channels.is_sign_positive(),
        "{}",
        tiny.responding_channels
    );
    assert!(
        large.responding_channels >= 1.0 && large.responding_channels <= large.reached_channels,
        "{} of {}",
        large.responding_channels,
        large.reached_channels
    );
    // The count is the peak over the sweep: at least the channels that are away from rest
    // at one sample, read from the channel states directly.
    let w = step_stimulus(10.0, 20.0, 10_000.0);
    let options = PredictOptions {
        ensemble: crate::channels::EnsembleOptions {
            max_depth_um: Some(10.0),
            ..crate::channels::EnsembleOptions::default()
        },
        ..PredictOptions::default()
    };
    let mut p = Predictor::new(&scene, lib.clone(), 10_000.0, options).unwrap();
    // Up to 1 ms into the hold, where the current is near its on-peak.
    p.push(&w[..20 + 5 + 10]);
    // The resting open probability from the Boltzmann weights at G = g0.
    let (g, a) = (scene.channels.g0, scene.channels.a);
    let rest_open = (-g).exp() / (1.0 + (-(1.0 - a) * g).exp() + (-g).exp());
    let away = |r: usize| {
        p.ensemble()
            .channel_states(r)
            .iter()
            .filter(|c| (c.p_open - rest_open).abs() >= RESPONSE_OPEN_CHANGE)
            .count() as f64
    };
    let now = (away(0) + away(1)) / 2.0;
    assert!(now >= 1.0, "{now}");
    assert!(
        large.responding_channels >= now,
        "{} < {now}",
        large.responding_channels
    );
}

/// A retuned ensemble is the ensemble a new scene would build, bit for bit, for every
/// setting that only changes the gating (here every one a fit may free, and the models'
/// skipping rules with and without the error budget); and realization k drawn alone
/// (`first_realization`) is realization k of the larger ensemble.
#[test]
fn retuned_ensemble_equals_a_new_one_and_single_realizations_match() {
    use crate::channels::{Ensemble, EnsembleOptions};
    let lib = library();
    let w = step_stimulus(8.0, 15.0, 10_000.0);
    let base = small_scene(3);
    let mut other = base.clone();
    let c = &mut other.channels;
    c.g0 = 6.1;
    c.g1 = 900.0;
    c.tau_ms = 2.3;
    c.r_cs_per_ms = 0.03;
    c.b = -0.5;
    c.r_so_per_ms = 0.09;
    c.d = -0.3;
    c.a = 0.6;
    c.i_sub_ratio = 0.5;
    for options in [
        EnsembleOptions::default(),
        EnsembleOptions {
            chain_mode: ChainMode::Exact,
            ..EnsembleOptions::fast()
        },
    ] {
        let from_base = Ensemble::new(&base, &lib, 10_000.0, &options).unwrap();
        let mut retuned = from_base.retuned(&other.channels).unwrap();
        let mut fresh = Ensemble::new(&other, &lib, 10_000.0, &options).unwrap();
        let a = retuned.step_block(&w, true);
        let b = fresh.step_block(&w, true);
        assert_eq!(a, b, "retuned against new, {options:?}");
        // And the retuned ensemble does respond to the new parameters.
        let mut unchanged = from_base.clone();
        assert_ne!(
            unchanged.step_block(&w, false)[0].current_pa,
            a[0].current_pa
        );
        for k in 0..3u64 {
            let one = EnsembleOptions {
                realizations: Some(1),
                first_realization: k,
                ..options.clone()
            };
            let mut alone = Ensemble::new(&other, &lib, 10_000.0, &one).unwrap();
            let got = alone.step_block(&w, true);
            assert_eq!(got[0], b[k as usize], "realization {k} alone");
        }
    }
    // What the populations were drawn with cannot be retuned.
    let e = Ensemble::new(&base, &lib, 10_000.0, &EnsembleOptions::default()).unwrap();
    let mut moved = base.channels.clone();
    moved.ipi_log_mean = 0.5;
    assert!(matches!(
        e.retuned(&moved),
        Err(crate::channels::EnsembleError::PopulationChanged { .. })
    ));
    let mut bad = base.channels.clone();
    bad.tau_ms = 0.0;
    assert!(matches!(
        e.retuned(&bad),
        Err(crate::channels::EnsembleError::BadOption { name: "tau_ms", .. })
    ));
}

/// Shedding load: predicting from the first 2 of 6 realizations gives exactly the mean of
/// what those 2 give in a 2-realization predictor (the same draws), and bringing the
/// others back makes all 6 predict again, the set-aside ones resuming from the depth they
/// last saw (their first sample back counts as a move: a set-aside realization resumed
/// after a step differs from one that never stopped).
#[test]
fn active_realizations_are_the_first_ones_exactly() {
    let lib = library();
    let w = step_stimulus(10.0, 30.0, 10_000.0);
    let half = w.len() / 2;
    let options = PredictOptions::default();
    let mut six = Predictor::new(&small_scene(6), lib.clone(), 10_000.0, options.clone()).unwrap();
    let mut two = Predictor::new(&small_scene(2), lib.clone(), 10_000.0, options).unwrap();
    let mut full = six.clone();
    six.set_active_realizations(2);
    assert_eq!(six.active_realizations(), 2);
    let a = six.push(&w[..half]);
    let b = two.push(&w[..half]);
    assert_eq!(a.current_mean_pa, b.current_mean_pa);
    assert_eq!(a.current_sd_pa, b.current_sd_pa);
    six.set_active_realizations(usize::MAX);
    assert_eq!(six.active_realizations(), 6);
    let back = six.push(&w[half..]);
    let never_stopped = {
        let _ = full.push(&w[..half]);
        full.push(&w[half..])
    };
    assert_eq!(back.current_mean_pa.len(), w.len() - half);
    assert!(back.current_mean_pa.iter().all(|v| v.is_finite()));
    // Set aside at rest and resumed in the step's hold, the four set-aside realizations
    // meet the step only then: the prediction differs from one that never stopped.
    let diff = back
        .current_mean_pa
        .iter()
        .zip(&never_stopped.current_mean_pa)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f64, f64::max);
    assert!(diff > 0.0, "diff {diff} pA");
    six.set_active_realizations(0);
    assert_eq!(six.active_realizations(), 1);
}
