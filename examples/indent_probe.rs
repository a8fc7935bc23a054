//! Convergence probe for one scene: `RB` (µm), `P` (kPa), `PRESET` (fast|standard|fine|
//! reference, default fine), `WMAX` (µm), `STEP` (largest depth increment, µm), `WSTEP`
//! (depths reported, µm), `REG=0` (the plain Newton, LU where the tangent is indefinite),
//! `VERBOSE` (every iteration) from the environment; prints every load step of the
//! indentation and the error, if any.
//! `RB=3 PRESET=fast cargo run --release --example indent_probe`

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use wormtouch::mechanics::reference::eq12_force_un;
use wormtouch::mechanics::solver::no_observer;
use wormtouch::mechanics::{IndentationModel, MeshParams, NewtonParams};
use wormtouch::predict::speed::cpu_time_s as cpu_s;
use wormtouch::scene::{MechanicsScene, MeshPreset};

fn main() {
    let env = |k: &str, d: f64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let preset = match std::env::var("PRESET").as_deref() {
        Ok("fast") => MeshPreset::Fast,
        Ok("standard") => MeshPreset::Standard,
        Ok("reference") => MeshPreset::Reference,
        _ => MeshPreset::Fine,
    };
    let scene = MechanicsScene {
        bead_radius_um: env("RB", 3.0),
        pressure_kpa: env("P", 40.0),
        preset,
        ..MechanicsScene::default()
    };
    let mp = MeshParams::for_preset(preset, &scene);
    let c0 = cpu_s();
    // REG=0: the plain Newton (LU where the tangent is indefinite), for comparison
    let params = NewtonParams {
        regularize: std::env::var("REG").as_deref() != Ok("0"),
        ..NewtonParams::default()
    };
    let mut m = IndentationModel::new(&scene, &mp, &params, &mut no_observer()).unwrap();
    // STEP: the largest depth increment, µm (path dependence past an instability)
    m.step_um = env("STEP", 1.0);
    eprintln!("{:?} {:?}", mp, m.mesh_info());
    let w_max = env("WMAX", 10.0);
    let mut w = 0.0;
    let mut shown = 0;
    while w < w_max - 1e-9 {
        w += env("WSTEP", 1.0); // depths reported, µm
        let verbose = std::env::var("VERBOSE").is_ok();
        let res = m.indent_to(w, &mut |pr| {
            if verbose {
                eprintln!(
                    "    {} w {:.5} it {} res {:.3e}",
                    pr.stage, pr.load, pr.iteration, pr.residual_un
                );
            }
            wormtouch::mechanics::Control::Continue
        });
        for s in &m.report.steps[shown..] {
            eprintln!(
                "  {} {:.5} it {} res {:.2e} conv {} active {}",
                s.stage, s.load, s.iterations, s.residual_un, s.converged, s.active_contacts
            );
        }
        shown = m.report.steps.len();
        match res {
            Ok(()) => eprintln!(
                "w0 {w}: contact {:?}, LU fallbacks {}, F {:.5} µN, Eq12 ratio {:.4}, CPU {:.1} s",
                m.contact_extent(),
                m.lu_fallbacks(),
                m.force_un(),
                m.force_un()
                    / eq12_force_un(scene.pressure_kpa * 1e-3, 25.0, scene.bead_radius_um, w),
                cpu_s() - c0
            ),
            Err(e) => {
                eprintln!("w0 {w}: {e}; LU fallbacks {}", m.lu_fallbacks());
                break;
            }
        }
    }
}
