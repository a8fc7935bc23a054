//! Energy balance of an indentation (Fig 6C): the bead's work `∫ F dw0`, integrated by the
//! trapezoid over the contact force, against `ΔE_el − p ΔV` from the element integrals
//! and the enclosed volume. Coarse mesh, seconds.

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use wormtouch::mechanics::solver::no_observer;
use wormtouch::mechanics::study::{EnergyPoint, trapezoid_error_pj};
use wormtouch::mechanics::{ElementChoice, LibraryParams, MeshParams, NewtonParams, solve_scene};
use wormtouch::scene::{Ends, MechanicsScene};

fn energy(scene: &MechanicsScene, w_max: f64, step: f64) -> Vec<EnergyPoint> {
    energy_on(scene, w_max, step, None)
}

/// The energy points on the coarse test mesh, meshed to `half_length_um` from the bead
/// (`None`: the whole L/2).
fn energy_on(
    scene: &MechanicsScene,
    w_max: f64,
    step: f64,
    half_length_um: Option<f64>,
) -> Vec<EnergyPoint> {
    let mesh = MeshParams {
        element: ElementChoice::HEX27,
        h0_um: 2.0,
        fine_um: (0.7 * scene.bead_radius_um + 1.0).clamp(2.0, 8.0),
        growth: 1.6,
        h_max_um: 80.0,
        quarter: true,
        half_length_um,
    };
    let params = LibraryParams {
        mesh: Some(mesh),
        newton: NewtonParams::default(),
        depth_step_um: step,
    };
    let r = solve_scene(scene, w_max, &params, &mut no_observer()).unwrap();
    assert!(r.report.converged());
    r.energy
}

/// At p = 40 and 1 kPa: at every depth the trapezoid ∫F dw0 equals ΔE_el − pΔV within
/// twice the trapezoid's own error estimate (second differences of F; power law on the
/// first interval); measured on this mesh at w0 = 4 µm: gap 2.0e-2 pJ against an
/// estimate of 3.1e-2 (W = 11.0 pJ) at 40 kPa, 5.6e-4 against 2.9e-3 (W = 1.07 pJ) at 1 kPa.
/// Halving the depth step leaves ΔE_el − pΔV unchanged (a state function) and shrinks the
/// discrepancy at least 2.5× (measured 3.0× and 4.7×; second-order quadrature: it is the trapezoid's error, not an
/// inconsistency between the contact force and the energies). The pressure term is the
/// larger one at 40 kPa (ΔE_el < 0: the bead relaxes the pre-stretched wall), the
/// elastic one at 1 kPa.
#[test]
fn indenter_work_balances_strain_energy_and_pressure_work() {
    for p_kpa in [40.0, 1.0] {
        let scene = MechanicsScene {
            pressure_kpa: p_kpa,
            ..MechanicsScene::default()
        };
        let (w_max, h) = (4.0, 0.5);
        let coarse = energy(&scene, w_max, h);
        let fine = energy(&scene, w_max, h / 2.0);
        let est = trapezoid_error_pj(&coarse);
        for (e, err) in coarse.iter().zip(&est) {
            let gap = (e.indenter_work_pj - e.balance_work_pj()).abs();
            assert!(
                gap <= 2.0 * err + 1e-9,
                "p = {p_kpa} kPa, w0 = {} µm: ∫F dw0 = {:.5} pJ, ΔE_el − pΔV = {:.5} pJ, \
                 gap {gap:.2e} > 2 × estimate {err:.2e}",
                e.w_um,
                e.indenter_work_pj,
                e.balance_work_pj()
            );
        }
        let (c, f) = (coarse.last().unwrap(), fine.last().unwrap());
        assert!((c.w_um - f.w_um).abs() < 1e-12);
        let rel = (c.balance_work_pj() - f.balance_work_pj()).abs() / c.indenter_work_pj;
        assert!(
            rel < 1e-6,
            "p = {p_kpa} kPa: balance depends on the grid ({rel:.1e})"
        );
        let gap_c = (c.indenter_work_pj - c.balance_work_pj()).abs();
        let gap_f = (f.indenter_work_pj - f.balance_work_pj()).abs();
        eprintln!(
            "p = {p_kpa} kPa, w0 = {w_max} µm: W = {:.4} pJ, ΔE_el = {:.4}, pΔV = {:.4}, \
             ψ(ΔE) = {:.4}; gap {gap_c:.2e} (estimate {:.2e}) at h = {h}, {gap_f:.2e} at h/2",
            c.indenter_work_pj,
            c.strain_energy_pj,
            c.pressure_work_pj,
            c.incremental_energy_pj,
            est.last().unwrap()
        );
        assert!(
            gap_f * 2.5 <= gap_c || gap_c < 1e-4 * c.indenter_work_pj,
            "p = {p_kpa} kPa: gap {gap_c:.2e} at h, {gap_f:.2e} at h/2: not the trapezoid's"
        );
        assert!(c.pressure_work_pj < 0.0 && c.volume_change_um3 < 0.0);
        assert!(c.incremental_energy_pj > 0.0);
        if p_kpa > 10.0 {
            assert!(-c.pressure_work_pj > c.indenter_work_pj && c.strain_energy_pj < 0.0);
        } else {
            assert!(c.strain_energy_pj > 0.0);
        }
    }
}

/// The presets truncate the meshed length at 6 R_out = 150 µm for p/E ≥ 1e-3, with a free
/// end there. That end moves while the bead indents, and the volume `∫ z n_z dA` of the
/// open inner surface then grows by the curtain its edge sweeps, on which no pressure acts:
/// counting `pΔV` as the pressure's work left a gap of 1–2 % of W (Fig 6C, fast preset:
/// 1.9e-2 at 10 kPa against a trapezoid estimate of 1.9e-3). With the edge term the
/// truncated mesh's balance is the whole tube's (whose far end does not move), with free
/// and with plugged ends (the plug's dead end load does the work the swept cap would
/// otherwise count twice). Measured on this mesh at 10 kPa, w0 = 4 µm: edge term 9.1e-2 pJ
/// (2.2 % of W, free) and 2.3e-2 pJ (0.4 %, plugged); the truncated and whole-tube gaps
/// (6.9e-3 and 9.9e-3 pJ, the trapezoid's) agree to 1e-6 pJ.
#[test]
fn balance_on_the_truncated_mesh_is_the_whole_tubes() {
    for ends in [Ends::Free, Ends::Plugged] {
        let scene = MechanicsScene {
            pressure_kpa: 10.0,
            ends,
            ..MechanicsScene::default()
        };
        let cut = 6.0 * scene.outer_radius_um;
        let points = energy_on(&scene, 4.0, 0.5, Some(cut));
        let full = energy_on(&scene, 4.0, 0.5, None);
        let p_mpa = scene.pressure_kpa * 1e-3;
        // What pΔV alone misses: the open end's edge term.
        let edge = |e: &EnergyPoint| {
            (e.strain_energy_pj - p_mpa * e.volume_change_um3 - e.balance_work_pj()).abs()
        };
        let gap = |e: &EnergyPoint| e.indenter_work_pj - e.balance_work_pj();
        for (c, f) in points.iter().zip(&full) {
            assert!((c.w_um - f.w_um).abs() < 1e-12);
            assert!(
                (gap(c) - gap(f)).abs() <= 1e-2 * edge(c) + 1e-7,
                "{ends:?}, w0 = {} µm: gap {:.3e} pJ cut at {cut} µm, {:.3e} on the whole \
                 tube (edge term {:.3e})",
                c.w_um,
                gap(c),
                gap(f),
                edge(c)
            );
            // The whole tube's far end stays put: its edge term is negligible.
            assert!(
                edge(f) <= 1e-2 * edge(c) + 1e-9,
                "{ends:?}: {:.2e}",
                edge(f)
            );
        }
        let (c, f) = (points.last().unwrap(), full.last().unwrap());
        eprintln!(
            "{ends:?}, w0 = 4 µm: W = {:.4} pJ; edge term {:.3e} pJ ({:.1} % of W) cut at \
             {cut} µm, {:.1e} on the whole tube; gap {:.3e} (cut) / {:.3e} (whole)",
            c.indenter_work_pj,
            edge(c),
            100.0 * edge(c) / c.indenter_work_pj,
            edge(f),
            gap(c),
            gap(f)
        );
        // The term matters: it is larger than the trapezoid's own error.
        assert!(edge(c) > 2.0 * gap(f).abs(), "{ends:?}");
    }
}
