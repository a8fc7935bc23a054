//! The commands' default channel settings (`EnsembleOptions::fast`, `--exact` opts out):
//! their error against the exact settings stays within the budget on every displacement
//! sweep of the shipped step, ramp, sine and pre-indentation protocols.

use std::path::Path;

use wormtouch::channels::EnsembleOptions;
use wormtouch::predict::PredictOptions;
use wormtouch::predict::speed::{ERROR_PROTOCOLS, error_against};
use wormtouch::protocol::{Clamp, Protocol};

/// Every displacement sweep of [`ERROR_PROTOCOLS`] (steps 1–10 µm, ramps to 8 µm, sines of
/// 10–500 Hz on a 5 µm offset, steps on a pre-indentation and without one), the default
/// scene on the fast-preset library with 8 realizations: the fast settings' mean current
/// is within the error budget (0.01 pA per realization, so of the mean) of the exact
/// settings' at every sample, and the shortcuts do change something. (That they save
/// work is asserted on step counts in `predict::tests`; their speed is `wormtouch bench`'s.)
#[test]
fn fast_settings_stay_within_their_budget_on_the_shipped_protocols() {
    let scene = super::scene();
    let lib = super::library();
    let exact = PredictOptions::default();
    let fast = PredictOptions {
        ensemble: EnsembleOptions::fast(),
        variance: false,
    };
    let budget = fast.ensemble.error_budget_pa;
    assert!(budget > 0.0);
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("protocols");
    let mut families = 0;
    for name in ERROR_PROTOCOLS {
        let protocol = Protocol::from_file(&dir.join(format!("{name}.toml"))).expect(name);
        let (mut worst, mut exact_cpu, mut fast_cpu, mut sweeps) = (0.0f64, 0.0, 0.0, 0);
        for sweep in protocol.sweeps() {
            if sweep.clamp != Clamp::Displacement {
                continue;
            }
            let e = error_against(
                &format!("{name} sweep {}", sweep.index + 1),
                &scene,
                lib.clone(),
                &sweep.command,
                sweep.sample_rate_hz,
                &exact,
                &fast,
            )
            .expect("prediction");
            assert!(
                e.max_abs_error_pa <= budget,
                "{}: max |ΔI| {:e} pA over the budget {budget} pA (response {} pA)",
                e.stimulus,
                e.max_abs_error_pa,
                e.max_response_pa
            );
            worst = worst.max(e.max_abs_error_pa);
            exact_cpu += e.reference_cpu_s;
            fast_cpu += e.fast_cpu_s;
            sweeps += 1;
        }
        assert!(sweeps > 0, "{name}: no displacement sweeps");
        assert!(worst > 0.0, "{name}: the fast settings changed nothing");
        eprintln!(
            "{name}: {sweeps} sweeps, worst max |ΔI| {worst:.2e} pA; CPU exact {exact_cpu:.2} s, fast {fast_cpu:.2} s (process CPU, other tests included)"
        );
        families += 1;
    }
    assert_eq!(families, ERROR_PROTOCOLS.len());
}

/// The channels' depth table does not depend on where its range ends: the 1 µm step of
/// `steps_1_to_10um` through the rig's filter (deepest sample 1.00027 µm), default scene,
/// 64 realizations, `standard` library, exact settings, predicted with tables to the
/// sweep's deepest sample and to the library's 11 µm gives the same current bit for bit,
/// within 5e-3 pA of a table ten times finer (the discretization reference). A range
/// ending between multiples of the step once stretched the node spacing off the library's
/// depths and cost 0.08 pA on this step.
#[test]
fn the_depth_table_is_the_same_wherever_its_range_ends() {
    let mut scene = wormtouch::scene::Scene::default();
    scene.channels.realizations = 64;
    let lib = super::library_of(&scene);
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("protocols");
    let protocol =
        Protocol::from_file_with_rig(&dir.join("steps_1_to_10um.toml"), &scene.rig).unwrap();
    let sweep = &protocol.sweeps()[0];
    let w = sweep.motion(&scene.rig).unwrap();
    let deepest = w.iter().fold(0.0f64, |m, &v| m.max(v));
    assert!(
        deepest > 1.0 && deepest < 1.01,
        "the filter's overshoot: {deepest}"
    );
    let run = |max_um: f64, step_um: f64| {
        let mut o = PredictOptions::default();
        o.ensemble.max_depth_um = Some(max_um);
        o.ensemble.depth_step_um = step_um;
        wormtouch::predict::predict_sweep(&scene, lib.clone(), &w, sweep.sample_rate_hz, &o)
            .unwrap()
            .current_mean_pa
    };
    let own = run(deepest, 0.1);
    let library = run(lib.max_depth_um(), 0.1);
    let fine = run(lib.max_depth_um(), 0.01);
    assert_eq!(own, library);
    let worst = library
        .iter()
        .zip(&fine)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    let response = fine.iter().fold(0.0f64, |m, v| m.max((v - fine[0]).abs()));
    assert!(response > 1.0, "the 1 µm step's response: {response} pA");
    assert!(worst <= 5e-3, "table step 0.1 against 0.01 µm: {worst} pA");
}
