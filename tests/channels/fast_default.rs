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
