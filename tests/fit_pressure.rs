//! Parameter recovery of the pressure fit (`wormtouch fit pressure`, docs/fit.md).
//!
//! Synthetic force–indentation data are made by DIRECT solves of the indentation model at
//! the true p ([`force_curve`], not from the grid) plus the noise of an indentation rig:
//! Gaussian with σ = 3 % of the force + 5 nN (a cantilever's calibration spread and its
//! resolution floor). They are fitted through one coarse grid (fast mesh, 4 curves per
//! decade, shared by every test of this file) whose interpolation error is below 0.5 %
//! (measured in docs/fit.md), well under the noise.

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::OnceLock;

use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};
use wormtouch::fit::grid::force_curve;
use wormtouch::fit::pressure::fit_pressure;
use wormtouch::fit::{FitError, FitOptions, ForceData, ForceGrid, FreeParams, GridSpec};
use wormtouch::mechanics::{Control, LibraryParams, solve_scene};
use wormtouch::scene::{MechanicsScene, MeshPreset};

/// Depths of every synthetic series, µm: on and between the grid's depths.
const DEPTHS_UM: [f64; 8] = [0.75, 1.5, 2.75, 4.0, 5.25, 6.5, 8.25, 10.0];

fn scene() -> MechanicsScene {
    MechanicsScene {
        preset: MeshPreset::Fast,
        ..MechanicsScene::default()
    }
}

/// The coarse grid: 0.01–80 kPa (a decade below the truths, so a soft truth's estimate
/// is not pushed onto the edge by noise), 4 per decade, 0–10 µm.
fn grid() -> &'static ForceGrid {
    static GRID: OnceLock<ForceGrid> = OnceLock::new();
    GRID.get_or_init(|| {
        let spec = GridSpec {
            p_min_kpa: 0.01,
            per_decade: 4,
            w_max_um: 10.0,
            ..GridSpec::default()
        };
        ForceGrid::build(&scene(), &spec, &mut |_| Control::Continue).expect("grid")
    })
}

fn direct(p_kpa: f64, e_mpa: f64, depths: &[f64]) -> Vec<f64> {
    let s = MechanicsScene {
        pressure_kpa: p_kpa,
        youngs_modulus_mpa: e_mpa,
        ..scene()
    };
    force_curve(&s, depths, 0.5, &mut |_| Control::Continue)
        .expect("direct solve")
        .force_un
}

/// A series at `p_kpa` with rig noise; with `with_sd` the σ column is given (3 % + 5 nN),
/// without it the noise is the same at every depth (3 % of the deepest force), as the
/// unweighted fit assumes.
fn series(p_kpa: f64, e_mpa: f64, seed: u64, with_sd: bool) -> ForceData {
    let clean = direct(p_kpa, e_mpa, &DEPTHS_UM);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let top = clean.iter().fold(0.0f64, |m, v| m.max(*v));
    let sd: Vec<f64> = clean
        .iter()
        .map(|f| {
            if with_sd {
                0.03 * f + 0.005
            } else {
                0.03 * top
            }
        })
        .collect();
    let force = clean
        .iter()
        .zip(&sd)
        .map(|(f, s)| f + Normal::new(0.0, *s).unwrap().sample(&mut rng))
        .collect();
    ForceData {
        source: format!("synthetic p = {p_kpa:.4} kPa"),
        w_um: DEPTHS_UM.to_vec(),
        force_un: force,
        sd_un: with_sd.then_some(sd),
    }
}

#[test]
fn intervals_cover_the_true_pressure_in_at_least_18_of_20() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2019);
    let g = grid();
    let mut covered = 0;
    let mut closed = 0;
    for k in 0..20 {
        // log-uniform over 0.04–40 kPa
        let p = 0.04 * 1000f64.powf(rng.random::<f64>());
        let data = series(p, 4.0, 100 + k, true);
        let (ok, lo, hi, est) = match fit_pressure(&data, g, &FitOptions::default()) {
            Ok(f) => {
                assert!(f.convergence.converged, "{:?}", f.convergence);
                if f.p_kpa.lower.is_some() && f.p_kpa.upper.is_some() {
                    closed += 1;
                }
                (
                    f.p_kpa.covers(p),
                    f.p_kpa.lower,
                    f.p_kpa.upper,
                    f.p_kpa.value,
                )
            }
            // A soft truth whose noise puts the best fit on the grid's lower edge still
            // has a one-sided interval: it covers when the truth is below its bound.
            Err(FitError::AtGridEdge {
                inner_bound,
                edge,
                value,
                ..
            }) => {
                let ok = edge == "lower" && inner_bound.is_some_and(|b| p <= b);
                (ok, None, inner_bound, value)
            }
            Err(e) => panic!("p = {p}: {e}"),
        };
        eprintln!(
            "p {p:>8.4}  est {est:>8.4}  [{lo:?}, {hi:?}]  {}",
            if ok { "covers" } else { "MISSES" }
        );
        covered += ok as usize;
    }
    assert!(covered >= 18, "covered {covered} of 20");
    // The intervals are informative, not open-ended: soft truths may leave them open
    // below (the bending stiffness dominates there), the others close both sides.
    assert!(
        closed >= 12,
        "only {closed} of 20 intervals closed on both sides"
    );
}

#[test]
fn soft_worm_at_1_6_kpa_is_recovered_with_and_without_an_sd_column() {
    let g = grid();
    for (seed, with_sd) in [(7, true), (8, false)] {
        let data = series(1.6, 4.0, seed, with_sd);
        let f = fit_pressure(&data, g, &FitOptions::default()).unwrap();
        let (lo, hi) = (f.p_kpa.lower.unwrap(), f.p_kpa.upper.unwrap());
        assert!(lo <= 1.6 && 1.6 <= hi, "[{lo}, {hi}] with_sd {with_sd}");
        assert!(
            (f.p_kpa.value / 1.6 - 1.0).abs() < 0.25,
            "{}",
            f.p_kpa.value
        );
        assert!(
            hi / lo < 3.0,
            "interval [{lo}, {hi}] too wide for 8 points at 3 %"
        );
        assert_eq!(f.interval.kind, if with_sd { "chi-square" } else { "F" });
        assert!(
            f.convergence.converged && f.warnings.is_empty(),
            "{:?}",
            f.warnings
        );
        // the fitted curve is the grid's curve at the estimate, close to the data
        assert!(f.rms_un < 0.2 * data.force_un.iter().fold(0.0f64, |m, v| m.max(*v)));
    }
}

#[test]
fn free_e_recovers_p_and_e_by_the_p_over_e_scaling() {
    // Exact scaling first: (p, E) and (2p, 2E) give forces in the ratio 2.
    let a = direct(8.0, 4.0, &[2.0, 6.0]);
    let b = direct(16.0, 8.0, &[2.0, 6.0]);
    for (x, y) in a.iter().zip(&b) {
        assert!((y / x - 2.0).abs() < 1e-6, "{x} {y}");
    }
    let g = grid();
    let data = series(1.6, 6.0, 21, true);
    let opts = FitOptions {
        free: FreeParams::PE,
        ..FitOptions::default()
    };
    let f = fit_pressure(&data, g, &opts).unwrap();
    let e = f.e_mpa.clone().unwrap();
    assert!(f.p_kpa.covers(1.6), "p {:?}", f.p_kpa);
    assert!(e.covers(6.0), "E {e:?}");
    assert!((e.value / 6.0 - 1.0).abs() < 0.5, "E {}", e.value);
}

#[test]
fn force_curve_equals_the_librarys_force() {
    let s = MechanicsScene {
        pressure_kpa: 16.0,
        ..scene()
    };
    let params = LibraryParams::default();
    let lib = solve_scene(&s, 4.0, &params, &mut |_| Control::Continue)
        .unwrap()
        .library;
    let c = force_curve(&s, &lib.w_um, 0.5, &mut |_| Control::Continue).unwrap();
    assert_eq!(c.force_un, lib.force_un);
}

#[test]
fn edges_and_non_convergence_have_their_own_messages() {
    let g = grid();
    let w = DEPTHS_UM.to_vec();
    let mk = |force: Vec<f64>| ForceData {
        source: "edge.csv".into(),
        w_um: w.clone(),
        sd_un: Some(force.iter().map(|f| 0.03 * f + 0.005).collect()),
        force_un: force,
    };
    let soft = mk(g
        .forces(g.p_min_kpa(), &w)
        .iter()
        .map(|f| 0.5 * f)
        .collect());
    let e = fit_pressure(&soft, g, &FitOptions::default()).unwrap_err();
    assert!(
        matches!(e, FitError::AtGridEdge { edge: "lower", .. }),
        "{e}"
    );
    assert!(e.to_string().contains("softer than every curve"), "{e}");
    let stiff = mk(g
        .forces(g.p_max_kpa(), &w)
        .iter()
        .map(|f| 2.0 * f)
        .collect());
    let e = fit_pressure(&stiff, g, &FitOptions::default()).unwrap_err();
    assert!(
        matches!(e, FitError::AtGridEdge { edge: "upper", .. }),
        "{e}"
    );
    assert!(e.to_string().contains("stiffer"), "{e}");
    let data = series(2.0, 4.0, 3, true);
    let short = FitOptions {
        max_iterations: 2,
        ..FitOptions::default()
    };
    let e = fit_pressure(&data, g, &short).unwrap_err();
    assert!(
        matches!(e, FitError::NotConverged { iterations: 2, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("did not converge"), "{e}");
    let deep = ForceData {
        w_um: vec![5.0, 11.0],
        force_un: vec![1.0, 2.0],
        sd_un: None,
        source: "deep.csv".into(),
    };
    let e = fit_pressure(&deep, g, &FitOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("deep.csv") && e.contains("beyond the grid"),
        "{e}"
    );
    let few = ForceData {
        w_um: vec![0.0, 5.0],
        force_un: vec![0.0, 2.0],
        sd_un: None,
        source: "few.csv".into(),
    };
    let e = fit_pressure(&few, g, &FitOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("needs at least 2"), "{e}");
}
