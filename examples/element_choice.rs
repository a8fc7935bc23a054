//! Element choice by measurement: HEX8 (2 and 4 through the thickness, node spacing of
//! the HEX27 mesh) against HEX27, force at 5 µm vs the `fine` HEX27 value, and CPU time
//! (docs/VALIDATION.md, "element choice"). `cargo run --release --example element_choice`

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use wormtouch::mechanics::solver::no_observer;
use wormtouch::mechanics::{ElementChoice, IndentationModel, MeshParams, NewtonParams};
use wormtouch::predict::speed::cpu_time_s as cpu_s;
use wormtouch::scene::{MechanicsScene, MeshPreset};

fn main() {
    let scene = MechanicsScene::default();
    let base = MeshParams::for_preset(MeshPreset::Fast, &scene);
    let fine = MeshParams::for_preset(MeshPreset::Fine, &scene);
    let run = |mp: MeshParams| {
        let c0 = cpu_s();
        let mut m =
            IndentationModel::new(&scene, &mp, &NewtonParams::default(), &mut no_observer())
                .unwrap();
        for w in [1.0, 2.0, 3.0, 4.0, 5.0] {
            m.indent_to(w, &mut no_observer()).unwrap();
        }
        (m.force_un(), cpu_s() - c0, m.mesh_info().dofs)
    };
    let (f_ref, t_ref, n_ref) = run(fine);
    eprintln!("fine HEX27: F(5) {f_ref:.4} µN, {t_ref:.1} s CPU, {n_ref} dofs");
    let cases = [
        ("HEX27×1 fast", base),
        (
            "HEX27×1 3×3×2 fast",
            MeshParams {
                element: ElementChoice::HEX27_T2,
                ..base
            },
        ),
        (
            "HEX8×2 fast/2",
            MeshParams {
                element: ElementChoice::HEX8,
                h0_um: base.h0_um / 2.0,
                growth: base.growth.sqrt(),
                ..base
            },
        ),
        (
            "HEX8×4 fast/2",
            MeshParams {
                element: ElementChoice {
                    order: 1,
                    n_thick: 4,
                    gauss: 2,
                    gauss_thick: 2,
                },
                h0_um: base.h0_um / 2.0,
                growth: base.growth.sqrt(),
                ..base
            },
        ),
    ];
    for (name, mp) in cases {
        let (f, t, n) = run(mp);
        eprintln!(
            "{name}: F(5) {f:.4} µN, error {:+.3} %, {t:.1} s CPU, {n} dofs",
            100.0 * (f / f_ref - 1.0)
        );
    }
}
