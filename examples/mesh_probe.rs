//! Mesh probe for tuning presets: `H0`, `GROWTH`, `T2=1` (3×3×2 rule) from the
//! environment; prints F(2), F(10) and CPU time for 0–10 µm in 1 µm steps on the `fast`
//! preset's mesh with those changes. `H0=1.5 cargo run --release --example mesh_probe`

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use wormtouch::mechanics::solver::no_observer;
use wormtouch::mechanics::{ElementChoice, LibraryParams, MeshParams, NewtonParams, solve_scene};
use wormtouch::predict::speed::cpu_time_s as cpu_s;
use wormtouch::scene::{MechanicsScene, MeshPreset};

fn main() {
    let env = |k: &str, d: f64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let scene = MechanicsScene::default();
    let mut mp = MeshParams::for_preset(MeshPreset::Fast, &scene);
    mp.h0_um = env("H0", mp.h0_um);
    mp.growth = env("GROWTH", mp.growth);
    if env("T2", 0.0) > 0.0 {
        mp.element = ElementChoice::HEX27_T2;
    }
    let c0 = cpu_s();
    let params = LibraryParams {
        mesh: Some(mp),
        newton: NewtonParams::default(),
        depth_step_um: 1.0,
    };
    let r = solve_scene(&scene, 10.0, &params, &mut no_observer()).unwrap();
    eprintln!(
        "h0 {} growth {} {}: {} elements, F(2) {:.4} F(10) {:.4} µN, {:.1} s CPU, {:?}",
        mp.h0_um,
        mp.growth,
        mp.element.name(),
        r.mesh.elements,
        r.library.force_un[2],
        r.library.force_un[10],
        cpu_s() - c0,
        r.report.time
    );
}
