//! Probe behind the Fig 6C and Fig 8C rows of docs/VALIDATION.md.
//!
//! `cargo run --release --example fig6_fig8_probe -- energy P_KPA PRESET [full|cut]`: the
//! energy balance at each library depth (`STEP=0.25` halves the depth step), with the gap
//! the plain pΔV would leave ("old gap/W"); `full` meshes the whole L/2, `cut` 150 µm.
//!
//! `cargo run --release --example fig6_fig8_probe -- shear PRESET [N_THICK [GAUSS_THICK]]`:
//! Green–Lagrange strains of the inner surface on the top generatrix and the carried
//! filaments (γ − 1 of ŵ1, ŵ2; the tangential components of the ŵ3 one) at w0 = 2–8 µm,
//! y = 0–9 µm, from the library's stored (one-sided) F on φ = 0; "sym": the ŵ3 filament's
//! components as the library reads F (its mirror-symmetric part).

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use nalgebra::{Matrix3, Vector3};
use wormtouch::channels::frame::carried_filament;
use wormtouch::mechanics::solver::no_observer;
use wormtouch::mechanics::study::trapezoid_error_pj;
use wormtouch::mechanics::{LibraryParams, MeshParams, solve_scene};
use wormtouch::predict::speed::cpu_time_s;
use wormtouch::scene::{MechanicsScene, MeshPreset};

/// The tabulated F on the top generatrix at grid depth `w` (linear between y nodes),
/// without the reader's mirror symmetrization.
fn raw_top(lib: &wormtouch::mechanics::DeformationLibrary, w: f64, y: f64) -> Matrix3<f64> {
    let iw = lib
        .w_um
        .iter()
        .position(|&v| (v - w).abs() < 1e-9)
        .expect("a grid depth");
    let (np, ny) = (lib.phi_rad.len(), lib.y_um.len());
    let k = lib.y_um.iter().rposition(|&v| v <= y).unwrap().min(ny - 2);
    let f = (y - lib.y_um[k]) / (lib.y_um[k + 1] - lib.y_um[k]);
    let at = |iy: usize| Matrix3::from_row_slice(&lib.gradient[(iw * np) * ny + iy]);
    at(k) * (1.0 - f) + at(k + 1) * f
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let c0 = cpu_time_s();
    let t0 = std::time::Instant::now();
    match a[1].as_str() {
        "energy" => {
            let p: f64 = a[2].parse().unwrap();
            let preset: MeshPreset = a[3].parse().unwrap();
            let scene = MechanicsScene {
                preset,
                pressure_kpa: p,
                ..MechanicsScene::default()
            };
            let mut mp = MeshParams::for_preset(preset, &scene);
            match a.get(4).map(|s| s.as_str()) {
                Some("full") => mp.half_length_um = None,
                Some("cut") => mp.half_length_um = Some(150.0),
                _ => {}
            }
            let params = LibraryParams {
                mesh: Some(mp),
                depth_step_um: std::env::var("STEP").map_or(0.5, |s| s.parse().unwrap()),
                ..LibraryParams::default()
            };
            let r = solve_scene(&scene, 10.0, &params, &mut no_observer()).unwrap();
            println!(
                "p = {p} kPa {preset:?} half_length {:?} converged {}",
                mp.half_length_um,
                r.report.converged()
            );
            let est = trapezoid_error_pj(&r.energy);
            for (e, er) in r.energy.iter().zip(&est) {
                let gap = e.indenter_work_pj - e.balance_work_pj();
                let old =
                    e.indenter_work_pj - (e.strain_energy_pj - p * 1e-3 * e.volume_change_um3);
                println!(
                    "w {:5.2} F {:8.4} W {:9.4} dE {:9.4} pdV {:9.4} dV {:9.3} gap {:+.3e} est {:.3e} gap/W {:.2e} old gap/W {:.2e}",
                    e.w_um,
                    e.force_un,
                    e.indenter_work_pj,
                    e.strain_energy_pj,
                    e.pressure_work_pj,
                    e.volume_change_um3,
                    gap,
                    er,
                    gap / e.indenter_work_pj.max(1e-30),
                    old / e.indenter_work_pj.max(1e-30)
                );
            }
        }
        "shear" => {
            let preset: MeshPreset = a[2].parse().unwrap();
            let scene = MechanicsScene {
                preset,
                ..MechanicsScene::default()
            };
            let mut mp = MeshParams::for_preset(preset, &scene);
            if let Some(n) = a.get(3) {
                mp.element.n_thick = n.parse().unwrap();
            }
            if let Some(g) = a.get(4) {
                mp.element.gauss_thick = g.parse().unwrap();
            }
            let params = LibraryParams {
                mesh: Some(mp),
                ..LibraryParams::default()
            };
            let r = solve_scene(&scene, 10.0, &params, &mut no_observer()).unwrap();
            let lib = &r.library;
            println!(
                "{preset:?} element {} dofs {} converged {}",
                mp.element.name(),
                r.mesh.dofs,
                r.report.converged()
            );
            for &w in &[2.0, 4.0, 6.0, 8.0] {
                for &y in &[0.0, 1.0, 2.0, 4.0, 9.0] {
                    // The stored (one-sided) values on φ = 0, linear in y, at a grid depth;
                    // `gradient` reads their mirror-symmetric part.
                    let f1 = raw_top(lib, w, y);
                    let fs = lib.gradient(w, y, 0.0);
                    let gs = carried_filament(&fs, 0.0, 0.0, &Vector3::z());
                    let f = f1;
                    let e = (f.transpose() * f - Matrix3::identity()) * 0.5;
                    let g: Vec<Vector3<f64>> = [Vector3::x(), Vector3::y(), Vector3::z()]
                        .iter()
                        .map(|g0| carried_filament(&f, 0.0, 0.0, g0))
                        .collect();
                    println!(
                        "w {w:4.1} y {y:4.1} exx {:+.4} eyy {:+.4} ezz {:+.4} exy {:+.4} exz {:+.4} eyz {:+.4} | g1-1 {:+.4} g2-1 {:+.4} g3 tang ({:+.4}, {:+.4}) sym ({:+.4}, {:+.4})",
                        e[(0, 0)],
                        e[(1, 1)],
                        e[(2, 2)],
                        e[(0, 1)],
                        e[(0, 2)],
                        e[(1, 2)],
                        g[0][0] - 1.0,
                        g[1][1] - 1.0,
                        g[2][0],
                        g[2][1],
                        gs[0],
                        gs[1]
                    );
                }
            }
        }
        _ => panic!("mode"),
    }
    eprintln!(
        "wall {:.1} s cpu {:.1} s",
        t0.elapsed().as_secs_f64(),
        cpu_time_s() - c0
    );
}
