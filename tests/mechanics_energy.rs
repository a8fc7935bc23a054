//! Energy balance of an indentation (Fig 6C): the bead's work `∫ F dw0`, integrated by the
//! trapezoid over the contact force, against `ΔE_el − p ΔV` from the element integrals
//! and the enclosed volume. Coarse mesh, seconds.

use wormtouch::mechanics::solver::no_observer;
use wormtouch::mechanics::study::{EnergyPoint, trapezoid_error_pj};
use wormtouch::mechanics::{ElementChoice, LibraryParams, MeshParams, NewtonParams, solve_scene};
use wormtouch::scene::MechanicsScene;

fn energy(scene: &MechanicsScene, w_max: f64, step: f64) -> Vec<EnergyPoint> {
    let mesh = MeshParams {
        element: ElementChoice::HEX27,
        h0_um: 2.0,
        fine_um: (0.7 * scene.bead_radius_um + 1.0).clamp(2.0, 8.0),
        growth: 1.6,
        h_max_um: 80.0,
        quarter: true,
        half_length_um: None,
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
