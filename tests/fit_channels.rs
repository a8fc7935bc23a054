//! Parameter recovery of the channel fit (`wormtouch fit channels`, docs/fit.md).
//!
//! Synthetic recordings are made as the demo makes its current: a step family commanded in
//! volts on the default rig, the model's current for the filtered command at KNOWN
//! parameters (drawn around the paper's means), shifted to a holding current, plus the
//! demo's noise (the model's own channel noise, white per sample, and 1.5 pA of amplifier
//! noise). They are read back through `FitData::from_recording` (the one stimulus path,
//! leak subtraction) and fitted from the paper's means. The mechanics is the analytic
//! dimple library (`channels::synthetic`), so no finite-element solve is waited for.

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;
use std::sync::Arc;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use wormtouch::analysis::Exclusions;
use wormtouch::channels::synthetic::Dimple;
use wormtouch::fit::channels::{
    ChannelFitOptions, FitData, FitMode, FitParam, FitProgress, fit_channels,
};
use wormtouch::mechanics::DeformationLibrary;
use wormtouch::predict::{PredictOptions, predict_sweep};
use wormtouch::rig::RigSettings;
use wormtouch::scene::Scene;
use wormtouch::sources::{
    AmplifierState, Group, Recording, SeriesAddress, SourceFormat, Sweep, Trace, TraceKind,
};
use wormtouch::stimulus::{Drive, RecordingRig, sweep_stimulus};

const RATE_HZ: f64 = 10_000.0;
const AMPLIFIER_NOISE_PA: f64 = 1.5;
const STEPS_UM: [f64; 4] = [2.0, 4.0, 6.0, 8.0];

fn library() -> Arc<DeformationLibrary> {
    Arc::new(Dimple::default().library(10.0, 21))
}

/// The commanded depth of one sweep: 30 ms at rest, a step to `depth_um` held 60 ms, back
/// to rest for 60 ms (steps, as the protocol files make them; the rig's filter rounds them).
fn command_um(depth_um: f64) -> Vec<f64> {
    let n = |ms: f64| (ms * RATE_HZ / 1e3) as usize;
    let mut w = vec![0.0; n(30.0)];
    w.extend(std::iter::repeat_n(depth_um, n(60.0)));
    w.extend(std::iter::repeat_n(0.0, n(60.0)));
    w
}

fn trace(kind: TraceKind, label: &str, unit: &str, samples: Vec<f64>) -> Trace {
    Trace {
        label: label.into(),
        unit: unit.into(),
        kind,
        sample_interval_s: 1.0 / RATE_HZ,
        t0_s: 0.0,
        samples,
    }
}

/// A one-series recording of the step family whose current is `truth`'s model current:
/// the mean over realizations `first .. first + count` of `truth`'s seed, plus the demo's
/// noise times `noise_scale` (seeded by `noise_seed`) and a −4 pA holding current.
fn recording(
    truth: &Scene,
    lib: &Arc<DeformationLibrary>,
    first: u64,
    count: usize,
    noise_seed: u64,
    noise_scale: f64,
) -> Recording {
    let rig = RecordingRig::plain(RigSettings::default());
    let mut rng = ChaCha8Rng::seed_from_u64(noise_seed);
    let unit = Normal::new(0.0, 1.0).unwrap();
    let mut sweeps = Vec::new();
    for (k, &d) in STEPS_UM.iter().enumerate() {
        let command: Vec<f64> = command_um(d)
            .iter()
            .map(|w| w * rig.settings.volts_per_um)
            .collect();
        let mut sweep = Sweep {
            label: format!("sweep {}", k + 1),
            start_s: k as f64,
            traces: vec![trace(TraceKind::Command, "stim", "V", command)],
            rebuilt: vec![],
            gaps: vec![],
        };
        let series_stub = wormtouch::sources::Series {
            label: "steps".into(),
            sweeps: vec![sweep.clone()],
            amplifier: AmplifierState::default(),
            metadata: BTreeMap::new(),
        };
        let depth = sweep_stimulus(&series_stub, &sweep, &rig, Drive::Command, "synthetic")
            .expect("stimulus")
            .depth_um;
        let mut options = PredictOptions {
            variance: true,
            ..PredictOptions::default()
        };
        options.ensemble.realizations = Some(count);
        options.ensemble.first_realization = first;
        options.ensemble.max_depth_um = Some(10.0);
        let p = predict_sweep(truth, Arc::clone(lib), &depth, RATE_HZ, &options).expect("model");
        let rest = p.current_mean_pa[0];
        let noise = p.channel_noise_sd_pa.expect("variance asked for");
        let current_a: Vec<f64> = p
            .current_mean_pa
            .iter()
            .zip(&noise)
            .map(|(i, sd)| {
                let n = sd * unit.sample(&mut rng) + AMPLIFIER_NOISE_PA * unit.sample(&mut rng);
                let n = n * noise_scale;
                (-4.0 + i - rest + n) * 1e-12
            })
            .collect();
        sweep
            .traces
            .push(trace(TraceKind::Current, "Imon", "A", current_a));
        sweeps.push(sweep);
    }
    Recording {
        path: "synthetic.mcap".into(),
        format: SourceFormat::Synthetic,
        groups: vec![Group {
            label: "cell 1".into(),
            series: vec![wormtouch::sources::Series {
                label: "steps".into(),
                sweeps,
                amplifier: AmplifierState {
                    series_resistance_mohm: Some(150.0),
                    c_slow_pf: Some(1.0),
                    holding_mv: Some(-60.0),
                },
                metadata: BTreeMap::new(),
            }],
        }],
        metadata: BTreeMap::new(),
        warnings: vec![],
    }
}

fn data_of(rec: &Recording) -> FitData {
    FitData::from_recording(
        rec,
        "synthetic",
        &[SeriesAddress { cell: 1, series: 1 }],
        &RecordingRig::plain(RigSettings::default()),
        &Exclusions::empty("synthetic.mcap.exclude".into()),
    )
    .expect("fit data")
}

/// The base scene of every fit (the paper's means) on a small population.
fn base_scene(seed: u64) -> Scene {
    let mut scene = Scene::default();
    scene.channels.seed = seed;
    scene.channels.g1 = 800.0;
    scene
}

/// Truths around the base: g0 ± 0.6, g1 and τ × [0.75, 1.33]; with `rates` also r_cs and
/// r_so × [0.75, 1.33].
fn truth(seed: u64, rng: &mut ChaCha8Rng, rates: bool) -> Scene {
    let mut s = base_scene(seed);
    s.channels.g0 += rng.random_range(-0.6..0.6);
    s.channels.g1 *= rng.random_range(0.75f64..1.33).max(0.75);
    s.channels.tau_ms *= rng.random_range(0.75f64..1.33).max(0.75);
    if rates {
        s.channels.r_cs_per_ms *= rng.random_range(0.75f64..1.33).max(0.75);
        s.channels.r_so_per_ms *= rng.random_range(0.75f64..1.33).max(0.75);
    }
    s
}

const FREE: [FitParam; 3] = [FitParam::G0, FitParam::G1, FitParam::Tau];

/// Fits `free` from the base scene of `seed`, `realizations` realizations in `mode`.
fn fit_free(
    free: &[FitParam],
    seed: u64,
    lib: &Arc<DeformationLibrary>,
    data: &FitData,
    mode: FitMode,
    realizations: usize,
) -> wormtouch::fit::channels::ChannelFit {
    let options = ChannelFitOptions {
        free: free.to_vec(),
        mode,
        realizations,
        ..ChannelFitOptions::default()
    };
    fit_channels(
        &base_scene(seed),
        lib,
        data,
        &options,
        &FitProgress::default(),
    )
    .expect("fit")
}

/// Fits [`FREE`] from the base scene of `seed`, `realizations` realizations in `mode`.
fn fit(
    seed: u64,
    lib: &Arc<DeformationLibrary>,
    data: &FitData,
    mode: FitMode,
    realizations: usize,
) -> wormtouch::fit::channels::ChannelFit {
    fit_free(&FREE, seed, lib, data, mode, realizations)
}

/// ≥ 20 synthetic recordings made by the model's ensemble mean (4 realizations, as the demo
/// averages 8), with the demo's noise, truths drawn around the start (and r_cs, r_so too
/// when `rates`), fitted with `free` free: the ensemble fit's 95 % interval covers each
/// true parameter in ≥ 90 % of them, and the standard errors match the estimates' actual
/// scatter (the RMS of (estimate − truth)/SE lies in [0.6, 1.6]).
fn coverage(free: &[FitParam], rates: bool, rng_seed: u64) {
    let lib = library();
    let mut rng = ChaCha8Rng::seed_from_u64(rng_seed);
    let recordings = 20;
    let mut covered = vec![0usize; free.len()];
    let mut z2 = vec![0.0f64; free.len()];
    for k in 0..recordings {
        let seed = 100 + k as u64;
        let truth = truth(seed, &mut rng, rates);
        let rec = recording(&truth, &lib, 0, 4, 1000 + k as u64, 1.0);
        let data = data_of(&rec);
        let fit = fit_free(free, seed, &lib, &data, FitMode::Ensemble, 4);
        assert_eq!(fit.converged, 1, "recording {k}: {:?}", fit.realizations);
        for (j, p) in free.iter().enumerate() {
            let e = &fit.estimates[j];
            let true_value = p.get(&truth.channels);
            let se = e.standard_error.expect("standard error");
            z2[j] += ((e.value - true_value) / se).powi(2);
            if e.covers(true_value) {
                covered[j] += 1;
            } else {
                eprintln!(
                    "recording {k}: {p} = {} (SE {se}) misses the truth {true_value}",
                    e.value
                );
            }
        }
    }
    for (j, p) in free.iter().enumerate() {
        let rms_z = (z2[j] / recordings as f64).sqrt();
        eprintln!("{p}: covered {}/{recordings}, RMS z {rms_z:.3}", covered[j]);
        assert!(
            covered[j] * 10 >= recordings * 9,
            "{p}: the 95 % interval covered the truth in {}/{recordings}",
            covered[j]
        );
        assert!(
            (0.6..=1.6).contains(&rms_z),
            "{p}: RMS of (estimate − truth)/SE is {rms_z}: the standard errors do not match the scatter"
        );
    }
}

/// Coverage of the default free set (g0, g1, τ, r_cs, r_so), the five the CLI fits.
/// `cargo test --release --test fit_channels -- --nocapture` prints the counts.
#[test]
fn ensemble_fit_covers_the_default_free_parameters() {
    coverage(&FitParam::DEFAULT_FREE, true, 15);
}

/// Coverage of g0, g1 and τ alone (the g1–τ ridge without the rates to share it).
#[test]
fn ensemble_fit_covers_g0_g1_and_tau() {
    coverage(&FREE, false, 15);
}

/// Noise-free data made by the model's ensemble mean at known parameters away from the
/// start are recovered by the ensemble fit to 1e-4 (relative), with every realization's
/// fit converged.
#[test]
fn ensemble_fit_recovers_noise_free_parameters() {
    let lib = library();
    let mut rng = ChaCha8Rng::seed_from_u64(40);
    for k in 0..3u64 {
        let seed = 400 + k;
        let truth = truth(seed, &mut rng, false);
        let data = data_of(&recording(&truth, &lib, 0, 4, 0, 0.0));
        let fit = fit(seed, &lib, &data, FitMode::Ensemble, 4);
        assert_eq!(fit.converged, 1, "{:?}", fit.realizations);
        for (j, p) in FREE.iter().enumerate() {
            let t = p.get(&truth.channels);
            let v = fit.estimates[j].value;
            assert!(
                (v - t).abs() <= 1e-4 * t.abs(),
                "recording {k}: {p} = {v}, truth {t} (start {})",
                fit.estimates[j].start
            );
        }
        assert!(fit.rms_residual_pa < 1e-3, "RMS {}", fit.rms_residual_pa);
    }
}

/// The paper's fit per realization, on a cell whose channels ARE one of the fitted
/// realizations (realization 1 of the seed), noise-free: that realization's fit recovers
/// the parameters to 1e-4; realization 0, whose channels sit elsewhere, can only match the
/// current with other parameters; the reported mean and interval are theirs combined (the
/// interval a prediction interval over populations, so at least as wide as the spread).
#[test]
fn per_realization_fit_recovers_the_cell_with_its_own_population() {
    let lib = library();
    let mut rng = ChaCha8Rng::seed_from_u64(150);
    let seed = 300;
    let truth = truth(seed, &mut rng, false);
    let data = data_of(&recording(&truth, &lib, 1, 1, 0, 0.0));
    let fit = fit(seed, &lib, &data, FitMode::PerRealization, 2);
    assert_eq!(fit.realizations.len(), 2);
    let (other, own) = (&fit.realizations[0], &fit.realizations[1]);
    assert!(own.converged, "{}", own.reason);
    assert!(
        own.rms_residual_pa < 1e-3,
        "own RMS {}",
        own.rms_residual_pa
    );
    let mut moved = 0.0f64;
    for (j, p) in FREE.iter().enumerate() {
        let t = p.get(&truth.channels);
        assert!(
            (own.values[j] - t).abs() <= 1e-4 * t.abs(),
            "realization 1's {p} = {}, truth {t}",
            own.values[j]
        );
        moved = moved.max((other.values[j] - t).abs() / t.abs());
    }
    assert!(
        moved > 1e-3,
        "realization 0 (other channels) fits the same parameters"
    );
    assert!(other.rms_residual_pa > own.rms_residual_pa);
    if fit.converged == 2 {
        for (j, e) in fit.estimates.iter().enumerate() {
            let mean = 0.5 * (own.values[j] + other.values[j]);
            assert!((e.value - mean).abs() <= 1e-12 * mean.abs(), "{e:?}");
            let (lo, hi) = e.interval.expect("interval");
            assert!(hi - lo >= 2.0 * e.spread, "{e:?}");
        }
    }
}
