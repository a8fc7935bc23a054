//! Indentation of the pressurized body wall against the paper's published values and
//! trends (Eq 12, bulk modulus, Figs 6A and 7B), symmetry, robustness, the deformation
//! library's interpolation and its cache.
//!
//! CI runs these on the `fast` preset and on a coarse test mesh; the `fine`-preset Eq 12
//! check and the full robustness grid are `#[ignore]`d:
//! `cargo test --release --test mechanics_indent -- --ignored --nocapture`.

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::OnceLock;
use std::time::Instant;

use proptest::prelude::*;
use wormtouch::mechanics::reference::eq12_force_un;
use wormtouch::mechanics::solver::no_observer;
use wormtouch::mechanics::{
    ElementChoice, IndentationModel, LibraryParams, MechanicsResult, MeshParams, NewtonParams,
    SolveError, load_or_build, solve_scene,
};
use wormtouch::scene::{MechanicsScene, MeshPreset};

/// A coarse mesh for trend tests (cheap; trends, not values).
fn coarse(scene: &MechanicsScene) -> MeshParams {
    MeshParams {
        element: ElementChoice::HEX27,
        h0_um: 2.0,
        fine_um: (0.7 * scene.bead_radius_um + 1.0).clamp(2.0, 8.0),
        growth: 1.6,
        h_max_um: 80.0,
        quarter: true,
        half_length_um: None,
    }
}

fn solve(
    scene: &MechanicsScene,
    mesh: Option<MeshParams>,
    w_max: f64,
    step: f64,
) -> MechanicsResult {
    let params = LibraryParams {
        mesh,
        newton: NewtonParams::default(),
        depth_step_um: step,
    };
    solve_scene(scene, w_max, &params, &mut no_observer()).unwrap()
}

fn stiff_fast() -> &'static MechanicsResult {
    static R: OnceLock<MechanicsResult> = OnceLock::new();
    R.get_or_init(|| {
        let scene = MechanicsScene {
            preset: MeshPreset::Fast,
            ..MechanicsScene::default()
        };
        solve(&scene, None, 10.0, 1.0)
    })
}

/// Stiff worm, fast preset: F(w0) monotone and within 15 % of Eq 12 for w0 = 2–10 µm;
/// the bead's bottom follows the shell's top (u_z(0) = −w0); the model reproduces the
/// scene's pressurized geometry; Newton converged everywhere.
#[test]
fn stiff_worm_force_follows_eq12() {
    let r = stiff_fast();
    let lib = &r.library;
    assert!(r.report.converged());
    for k in 1..lib.w_um.len() {
        assert!(
            lib.force_un[k] > lib.force_un[k - 1],
            "not monotone at {}",
            lib.w_um[k]
        );
    }
    for (k, &w) in lib.w_um.iter().enumerate() {
        if w < 2.0 - 1e-9 {
            continue;
        }
        let f12 = eq12_force_un(0.04, 25.0, 10.0, w);
        let ratio = lib.force_un[k] / f12;
        eprintln!(
            "w0 {w:5.2}  F {:8.4} µN  Eq12 {f12:8.4}  ratio {ratio:.4}",
            lib.force_un[k]
        );
        assert!((ratio - 1.0).abs() < 0.15, "w0 {w}: F/Eq12 = {ratio}");
    }
    for p in &r.profiles {
        assert!(
            (p.uz_um[0] + p.w_um).abs() < 1e-5,
            "u_z(0) = {} at w0 {}",
            p.uz_um[0],
            p.w_um
        );
    }
    assert!((r.pressurized_um[0] - 24.5).abs() < 1e-6);
    assert!((r.pressurized_um[1] - 1.0).abs() < 1e-6);
    assert!((r.pressurized_um[2] - 1000.0).abs() < 1e-6);
}

/// Bulk modulus of the stiff worm inside the paper's 150–230 kPa; the stress-free
/// geometry within 2 % of Eq 23's for R0 and t0 (L0 reported).
#[test]
fn stiff_worm_bulk_modulus_and_no_stress_geometry() {
    let r = stiff_fast();
    eprintln!(
        "κ = {:.1} kPa; R0 {:.4} (Eq 23 {:.4}), t0 {:.4} ({:.4}), L0 {:.2} ({:.2})",
        r.bulk_modulus_kpa,
        r.no_stress_um[0],
        r.eq23_no_stress_um[0],
        r.no_stress_um[1],
        r.eq23_no_stress_um[1],
        r.no_stress_um[2],
        r.eq23_no_stress_um[2]
    );
    assert!(
        (150.0..=230.0).contains(&r.bulk_modulus_kpa),
        "κ = {}",
        r.bulk_modulus_kpa
    );
    assert!((r.no_stress_um[0] / r.eq23_no_stress_um[0] - 1.0).abs() < 0.02);
    assert!((r.no_stress_um[1] / r.eq23_no_stress_um[1] - 1.0).abs() < 0.02);
}

/// Linear interpolation of the library in w0, measured against direct solves at the
/// mid-grid depths: a 2 µm grid interpolated at odd depths vs the 1 µm grid's solves.
#[test]
fn library_interpolation_error_is_measured_and_small() {
    let fine = &stiff_fast().library;
    let scene = MechanicsScene {
        preset: MeshPreset::Fast,
        ..MechanicsScene::default()
    };
    let coarse_lib = solve(&scene, None, 10.0, 2.0).library;
    assert_eq!(coarse_lib.y_um, fine.y_um);
    let mut worst_f: f64 = 0.0;
    let mut worst_force: f64 = 0.0;
    for (k, &w) in fine.w_um.iter().enumerate() {
        if (w.round() as i64) % 2 == 0 {
            continue;
        }
        for (ip, &phi) in fine.phi_rad.iter().enumerate() {
            for (iy, &y) in fine.y_um.iter().enumerate() {
                if y > 40.0 {
                    continue;
                }
                let direct = fine.gradient[(k * fine.phi_rad.len() + ip) * fine.y_um.len() + iy];
                let interp = coarse_lib.gradient(w, y, phi);
                for i in 0..3 {
                    for j in 0..3 {
                        worst_f = worst_f.max((interp[(i, j)] - direct[3 * i + j]).abs());
                    }
                }
            }
        }
        let ef = (coarse_lib.force_at(w) / fine.force_un[k] - 1.0).abs();
        eprintln!("w0 {w}: force interpolation error {ef:.4}");
        // the first interval holds the strongest curvature of F(w0) (F ∝ w0^1.2 there)
        if w > 2.0 {
            worst_force = worst_force.max(ef);
        } else {
            assert!(ef < 0.2, "force interpolation error {ef} at w0 {w}");
        }
    }
    eprintln!("2 µm grid at mid depths: max |ΔF_ij| = {worst_f:.4}, force {worst_force:.4}");
    assert!(
        worst_f.is_finite() && worst_f < 0.15,
        "max |ΔF_ij| = {worst_f}"
    );
    assert!(
        worst_force < 0.05,
        "force interpolation error {worst_force}"
    );
    // and the field is not trivial: the largest entry of F − I at 10 µm is sizeable
    let last = fine.w_um.len() - 1;
    let n = fine.phi_rad.len() * fine.y_um.len();
    let big = fine.gradient[last * n..(last + 1) * n]
        .iter()
        .flat_map(|g| {
            [
                g[0] - 1.0,
                g[1],
                g[2],
                g[3],
                g[4] - 1.0,
                g[5],
                g[6],
                g[7],
                g[8] - 1.0,
            ]
        })
        .fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(big > 0.1, "largest |F − I| at 10 µm is only {big}");
}

/// Fig 7B: with p = 0 the force no longer depends on R_b (and with p = 40 kPa it does).
#[test]
fn unpressurized_force_is_independent_of_bead_radius() {
    let force = |p: f64, rb: f64| {
        let scene = MechanicsScene {
            pressure_kpa: p,
            bead_radius_um: rb,
            ..MechanicsScene::default()
        };
        let mut s = scene.clone();
        s.bead_radius_um = 10.0; // same mesh for both beads
        let r = solve(&scene, Some(coarse(&s)), 3.0, 1.5);
        *r.library.force_un.last().unwrap()
    };
    let (f3, f10) = (force(0.0, 3.0), force(0.0, 10.0));
    let (g3, g10) = (force(40.0, 3.0), force(40.0, 10.0));
    eprintln!("p = 0: F(3) {f3:.4} F(10) {f10:.4}; p = 40: F(3) {g3:.4} F(10) {g10:.4}");
    assert!(
        (f10 / f3 - 1.0).abs() < 0.1,
        "p = 0: F(10)/F(3) = {}",
        f10 / f3
    );
    assert!(g10 / g3 > 1.2, "p = 40: F(10)/F(3) = {}", g10 / g3);
}

/// Fig 6A: the half-width y_h of the profile falls as p/E rises.
#[test]
fn half_width_falls_with_pressure() {
    let mut last = f64::INFINITY;
    for p in [1.6, 16.0, 40.0] {
        let scene = MechanicsScene {
            pressure_kpa: p,
            ..MechanicsScene::default()
        };
        let r = solve(&scene, Some(coarse(&scene)), 5.0, 2.5);
        let yh = r.profiles.last().unwrap().y_half_um().unwrap();
        eprintln!("p = {p} kPa: y_h = {yh:.3} µm");
        assert!(yh < last, "y_h did not fall at p = {p}");
        last = yh;
    }
}

/// The quarter model agrees with the half model (no y = 0 symmetry plane) within 0.5 %.
#[test]
fn quarter_model_matches_half_model() {
    let scene = MechanicsScene::default();
    let q = coarse(&scene);
    let h = MeshParams {
        quarter: false,
        ..q
    };
    let run = |mp: MeshParams| {
        let mut m =
            IndentationModel::new(&scene, &mp, &NewtonParams::default(), &mut no_observer())
                .unwrap();
        m.indent_to(4.0, &mut no_observer()).unwrap();
        (m.force_un(), m.profile())
    };
    let (fq, (yq, uq)) = run(q);
    let (fh, (yh, uh)) = run(h);
    eprintln!("F quarter {fq:.5} half {fh:.5}");
    assert!((fq / fh - 1.0).abs() < 5e-3);
    assert_eq!(yq.len(), yh.len());
    for k in 0..yq.len() {
        assert!((yq[k] - yh[k]).abs() < 1e-9);
        assert!(
            (uq[k] - uh[k]).abs() < 5e-3 * 4.0,
            "u_z at y {}: {} vs {}",
            yq[k],
            uq[k],
            uh[k]
        );
    }
}

/// What a robustness case must give.
#[derive(Clone, Copy, PartialEq)]
enum Expect {
    /// A valid library, finite forces, largest at the deepest point.
    Library,
    /// A library as above, or `SolveError::NoEquilibrium` (the equilibrium path loses
    /// stability; the error names the scene, the depth and why): the full grid's corners
    /// whose outcome is not pinned down.
    LibraryOrNoEquilibrium,
}

fn robustness_case(p: f64, rb: f64, w_max: f64, mesh: Option<MeshParams>, expect: Expect) {
    let scene = MechanicsScene {
        pressure_kpa: p,
        bead_radius_um: rb,
        preset: MeshPreset::Fast,
        ..MechanicsScene::default()
    };
    let params = LibraryParams {
        mesh,
        newton: NewtonParams::default(),
        depth_step_um: 1.0,
    };
    match solve_scene(&scene, w_max, &params, &mut no_observer()) {
        Ok(r) => {
            assert!(
                r.library.validate().is_ok(),
                "p {p} R_b {rb}: invalid library"
            );
            let f = &r.library.force_un;
            assert!(f.iter().all(|f| f.is_finite()));
            // Deepest is strongest; on the way it may dip where the path loses stability
            // (80 kPa, 3 µm bead: 8.13 → 7.68 µN between 5 and 6 µm, the collapse of
            // issue 3).
            let last = *f.last().unwrap();
            assert!(
                last > 0.0 && f.iter().all(|&x| x <= last),
                "p {p} R_b {rb}: force not largest at the deepest point: {f:?}"
            );
            eprintln!(
                "p {p:5} kPa R_b {rb:4}: F({w_max}) = {:.4} µN",
                f.last().unwrap()
            );
        }
        Err(e @ SolveError::NoEquilibrium { .. }) if expect == Expect::LibraryOrNoEquilibrium => {
            let msg = e.to_string();
            eprintln!("p {p:5} kPa R_b {rb:4}: {msg}");
            assert!(msg.contains(&format!("R_b = {rb} µm")), "{msg}");
            assert!(e.report().is_some_and(|r| !r.steps.is_empty()), "{msg}");
        }
        Err(e) => panic!("p {p} R_b {rb}: {e}"),
    }
}

/// Robustness, cheap subset: the extremes of pressure with the smallest bead to 12 µm
/// both give a library (F(12 µm) = 1.06 µN at 0 kPa, 21.4 µN at 80 kPa on the coarse mesh).
#[test]
fn robustness_extremes_converge() {
    for p in [0.0, 80.0] {
        let scene = MechanicsScene {
            pressure_kpa: p,
            bead_radius_um: 3.0,
            ..MechanicsScene::default()
        };
        robustness_case(p, 3.0, 12.0, Some(coarse(&scene)), Expect::Library);
    }
}

/// Robustness, full grid on the fast preset (slow).
#[test]
#[ignore]
fn robustness_full_grid() {
    for p in [0.0, 0.04, 1.6, 16.0, 40.0, 80.0] {
        for rb in [3.0, 5.0, 10.0] {
            robustness_case(p, rb, 12.0, None, Expect::LibraryOrNoEquilibrium);
        }
    }
}

/// Eq 12 on the `fine` preset for R_b = 3, 5, 10 µm, w0 = 2–10 µm, within 15 % (slow).
#[test]
#[ignore]
fn eq12_on_fine_preset_all_beads() {
    for rb in [3.0, 5.0, 10.0] {
        let scene = MechanicsScene {
            bead_radius_um: rb,
            preset: MeshPreset::Fine,
            ..MechanicsScene::default()
        };
        let r = solve(&scene, None, 10.0, 1.0);
        for (k, &w) in r.library.w_um.iter().enumerate() {
            if w < 2.0 - 1e-9 {
                continue;
            }
            let ratio = r.library.force_un[k] / eq12_force_un(0.04, 25.0, rb, w);
            eprintln!("R_b {rb} w0 {w}: F/Eq12 = {ratio:.4}");
            assert!(
                (ratio - 1.0).abs() < 0.15,
                "R_b {rb} w0 {w}: F/Eq12 = {ratio}"
            );
        }
    }
}

/// The cache: a second call loads what the first stored (bit for bit), without solving.
#[test]
fn cache_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let scene = MechanicsScene {
        preset: MeshPreset::Fast,
        ..MechanicsScene::default()
    };
    let (lib, rep) = load_or_build(&scene, 1.0, dir.path(), &mut no_observer()).unwrap();
    assert!(rep.is_some());
    let t = Instant::now();
    let (again, rep2) = load_or_build(&scene, 1.0, dir.path(), &mut no_observer()).unwrap();
    eprintln!(
        "cached library loaded in {:.1} ms",
        t.elapsed().as_secs_f64() * 1e3
    );
    assert!(rep2.is_none());
    assert_eq!(lib, again);
    // a corrupted file is rebuilt, not trusted
    let file = std::fs::read_dir(dir.path())
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    std::fs::write(&file, b"WTLIB\0\0\x01 garbage").unwrap();
    let (third, rep3) = load_or_build(&scene, 1.0, dir.path(), &mut no_observer()).unwrap();
    assert!(rep3.is_some());
    assert_eq!(third, lib);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 4, ..ProptestConfig::default() })]
    /// Random scenes in range: a result with finite numbers, or no equilibrium (said so);
    /// never NaN, never another error.
    #[test]
    fn random_scenes_give_finite_results(
        p in 0.0f64..80.0,
        rb in 3.0f64..10.0,
        e in 1.0f64..10.0,
        t in 0.6f64..1.6,
        w in 1.0f64..6.0,
    ) {
        let scene = MechanicsScene {
            pressure_kpa: p,
            bead_radius_um: rb,
            youngs_modulus_mpa: e,
            thickness_um: t,
            ..MechanicsScene::default()
        };
        let mesh = MeshParams { h0_um: 2.5, growth: 1.8, ..coarse(&scene) };
        let params = LibraryParams { mesh: Some(mesh), newton: NewtonParams::default(), depth_step_um: w / 2.0 };
        match solve_scene(&scene, w, &params, &mut no_observer()) {
            Ok(r) => {
                prop_assert!(r.library.validate().is_ok());
                prop_assert!(r.bulk_modulus_kpa.is_finite());
                prop_assert!(r.profiles.iter().all(|p| p.uz_um.iter().all(|u| u.is_finite())));
            }
            // In range, the one acceptable failure is an equilibrium path that loses
            // stability, said as such with the record of the solve; anything else fails.
            Err(err @ SolveError::NoEquilibrium { .. }) => {
                let names_bead = err.to_string().contains(&format!("R_b = {rb} µm"));
                prop_assert!(names_bead, "{}", err);
                prop_assert!(err.report().is_some_and(|r| !r.steps.is_empty()));
            }
            Err(err) => prop_assert!(false, "unexpected error: {err}"),
        }
    }
}

/// CalculiX side by side on our own `fast` mesh (same nodes, C3D20 elements, rigid
/// meshed bead, penalty contact), stiff worm, w0 = 1–3 µm: F(w0) within 2 % for
/// w0 ≥ 2 µm. Needs `ccx` (`apt-get install calculix-ccx`); fails, not skips, without
/// it. About a minute of CPU for ccx. The 10 µm comparison with CPU times is
/// `cargo run --release --example ccx_compare -- --preset fast`.
#[test]
#[ignore]
fn ccx_matches_our_force_indentation() {
    use wormtouch::mechanics::ccx::{CcxOptions, forces_at_depths, parse_dat, write_deck};
    assert!(
        std::process::Command::new("ccx").arg("-v").output().is_ok(),
        "`ccx` not found on PATH: apt-get install calculix-ccx"
    );
    let scene = MechanicsScene {
        preset: MeshPreset::Fast,
        ..MechanicsScene::default()
    };
    let mp = MeshParams::for_preset(MeshPreset::Fast, &scene);
    let mut m =
        IndentationModel::new(&scene, &mp, &NewtonParams::default(), &mut no_observer()).unwrap();
    let depths = [1.0, 2.0, 3.0];
    let mut ours = Vec::new();
    for w in depths {
        m.indent_to(w, &mut no_observer()).unwrap();
        ours.push(m.force_un());
    }
    let deck = write_deck(&m, 4.0, 0.3, &depths, &CcxOptions::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("indent.inp"), &deck.inp).unwrap();
    let out = std::process::Command::new("ccx")
        .args(["-i", "indent"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    let dat = std::fs::read_to_string(dir.path().join("indent.dat")).unwrap_or_default();
    let theirs = forces_at_depths(&deck, &parse_dat(&dat).unwrap()).unwrap_or_else(|e| {
        panic!(
            "{e}; ccx said: {}",
            String::from_utf8_lossy(&out.stdout)
                .lines()
                .rev()
                .take(20)
                .collect::<Vec<_>>()
                .join(" | ")
        )
    });
    for k in 0..depths.len() {
        let ratio = ours[k] / theirs[k];
        eprintln!(
            "w0 {}: ours {:.4} µN, ccx {:.4} µN, ratio {ratio:.4}",
            depths[k], ours[k], theirs[k]
        );
        if depths[k] >= 2.0 {
            assert!(
                (ratio - 1.0).abs() < 0.02,
                "w0 {}: ours/ccx = {ratio}",
                depths[k]
            );
        }
    }
}

/// Issue 3, the small-bead stall: with R_b = 3 µm the stiff worm's tangent turns
/// indefinite past w0 ≈ 8.22 µm (`fast`); the regularized Newton step (shifted Cholesky
/// with the energy line search) gets through to the next stable equilibrium, with the
/// residual tolerance unchanged, and the force stays within Eq 12's 15 % and monotone.
#[test]
fn small_bead_passes_the_stiffness_collapse() {
    let scene = MechanicsScene {
        bead_radius_um: 3.0,
        preset: MeshPreset::Fast,
        ..MechanicsScene::default()
    };
    let params = NewtonParams::default();
    let mp = MeshParams::for_preset(MeshPreset::Fast, &scene);
    let mut m = IndentationModel::new(&scene, &mp, &params, &mut no_observer()).unwrap();
    let mut last = 0.0;
    for w in [2.0, 4.0, 6.0, 8.0, 9.0] {
        m.indent_to(w, &mut no_observer())
            .unwrap_or_else(|e| panic!("w0 {w}: {e}"));
        let f = m.force_un();
        let ratio = f / eq12_force_un(0.04, 25.0, 3.0, w);
        assert!((ratio - 1.0).abs() < 0.15, "w0 {w}: F/Eq12 = {ratio}");
        assert!(f > last, "w0 {w}: F = {f} µN not above {last}");
        last = f;
    }
    // the collapse was met (the tangent was indefinite) and every step converged
    assert!(m.regularized_solves() > 0);
    let ftol = params.force_tol * scene.youngs_modulus_mpa * scene.thickness_um.powi(2);
    assert!(
        m.report.max_residual_un() <= ftol,
        "{}",
        m.report.max_residual_un()
    );
}

/// The regularization only acts where Cholesky fails: on the default scene (positive
/// definite tangents throughout) the path is the plain Newton one, bit for bit.
#[test]
fn regularization_leaves_positive_definite_paths_unchanged() {
    let scene = MechanicsScene {
        preset: MeshPreset::Fast,
        ..MechanicsScene::default()
    };
    let mp = MeshParams::for_preset(MeshPreset::Fast, &scene);
    let run = |params: NewtonParams| {
        let mut m = IndentationModel::new(&scene, &mp, &params, &mut no_observer()).unwrap();
        m.indent_to(10.0, &mut no_observer()).unwrap();
        (m.force_un(), m.report.iterations(), m.lu_fallbacks())
    };
    let plain = run(NewtonParams {
        regularize: false,
        ..NewtonParams::default()
    });
    let reg = run(NewtonParams::default());
    assert_eq!(reg.2, 0, "the default scene met an indefinite tangent");
    assert_eq!(plain, reg);
}

/// Where no equilibrium is found (here: the budget past the collapse cut to the plain
/// 25 iterations and 2 step cuts), the error names p, R_b, the depth, the step and why.
#[test]
fn small_bead_failure_names_scene_depth_and_reason() {
    let scene = MechanicsScene {
        bead_radius_um: 3.0,
        preset: MeshPreset::Fast,
        ..MechanicsScene::default()
    };
    let params = NewtonParams {
        max_iters_indefinite: 25,
        max_cuts: 2,
        ..NewtonParams::default()
    };
    let mp = MeshParams::for_preset(MeshPreset::Fast, &scene);
    let mut m = IndentationModel::new(&scene, &mp, &params, &mut no_observer()).unwrap();
    m.indent_to(8.0, &mut no_observer()).unwrap();
    let msg = m
        .indent_to(9.0, &mut no_observer())
        .unwrap_err()
        .to_string();
    for part in [
        "no equilibrium at w0 = 8.",
        "p = 40 kPa",
        "R_b = 3 µm",
        "step ",
        "last converged w0 = 8.",
        "indentation stiffness vanishes",
    ] {
        assert!(msg.contains(part), "{part:?} missing from: {msg}");
    }
}
