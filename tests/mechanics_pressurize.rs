//! Pressurization of the free tube against independent references:
//! the Lamé thick cylinder (paper Appendix 2, Eqs 19–20) at small pressure, and an exact
//! St Venant–Kirchhoff tube (a 1D radial boundary-value problem solved here by shooting,
//! independent of the finite elements) at p/E = 0.01.

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use wormtouch::mechanics::element::Svk;
use wormtouch::mechanics::reference::{Lame, eq23_forward};
use wormtouch::mechanics::solver::no_observer;
use wormtouch::mechanics::{
    ElementChoice, NewtonParams, TubeLoads, find_no_stress, pressurize_ring,
};

const E: f64 = 4.0;
const NU: f64 = 0.3;

fn free(p: f64) -> TubeLoads {
    TubeLoads {
        inner_mpa: p,
        outer_mpa: 0.0,
        plugged: false,
    }
}

/// Hoop-stress and displacement errors of the FE ring against Lamé at pressure `p`.
fn lame_errors(el: ElementChoice, p: f64) -> (f64, f64) {
    let (ri, ro) = (24.0, 25.0);
    let lame = Lame {
        r_in_um: ri,
        r_out_um: ro,
        p_mpa: p,
        e_mpa: E,
        nu: NU,
    };
    let ring = pressurize_ring(
        Svk::from_young_poisson(E, NU),
        el,
        ri,
        ro,
        free(p),
        (ri, ro),
        &NewtonParams::default(),
        &mut no_observer(),
    )
    .unwrap();
    let mut worst_u: f64 = 0.0;
    for (&r0, &r) in ring.r0_nodes_um.iter().zip(&ring.r_nodes_um) {
        worst_u = worst_u.max(((r - r0) / lame.radial_displacement_um(r0) - 1.0).abs());
    }
    let eps_y = ring.axial_stretch - 1.0;
    worst_u = worst_u.max((eps_y / lame.axial_strain() - 1.0).abs());
    let mut worst_s: f64 = 0.0;
    for s in &ring.stress_mpa {
        worst_s = worst_s.max((s[2] / lame.hoop_stress_mpa(s[0]) - 1.0).abs());
    }
    (worst_u, worst_s)
}

/// Lamé (Eqs 19–20): radial displacement, axial strain and hoop stress within 0.5 % at
/// p/E = 1e-5; the difference is the geometric nonlinearity, so it must shrink in
/// proportion to p (checked between p/E = 1e-4 and 1e-5).
#[test]
fn lame_thick_cylinder_small_pressure() {
    for el in [
        ElementChoice::HEX27,
        ElementChoice::HEX27_T2,
        ElementChoice::HEX8,
    ] {
        let (u5, s5) = lame_errors(el, 1e-5 * E);
        let (u4, s4) = lame_errors(el, 1e-4 * E);
        eprintln!(
            "{}: p/E=1e-5: u {u5:.2e} σθθ {s5:.2e}; p/E=1e-4: u {u4:.2e} σθθ {s4:.2e}",
            el.name()
        );
        // The model's element (HEX27) within 0.5 %; the HEX8 comparison within 1 %.
        let limit = if el.order == 2 { 5e-3 } else { 1e-2 };
        assert!(u5 < limit && s5 < limit, "{}: u {u5}, σθθ {s5}", el.name());
        if el.order == 2 {
            // the discretization error is far below the nonlinearity: error ∝ p
            assert!(
                s4 / s5 > 7.0 && s4 / s5 < 13.0,
                "σθθ error ratio {}",
                s4 / s5
            );
        }
    }
}

/// Exact SVK tube: r = f(R), y = λ Y. Shooting from the inner surface on (f(R_in), λ).
struct SvkTube {
    lam: f64,
    mu: f64,
}

impl SvkTube {
    fn stresses(&self, fp: f64, fr: f64, ly: f64) -> (f64, f64, f64) {
        let e1 = 0.5 * (fp * fp - 1.0);
        let e2 = 0.5 * (fr * fr - 1.0);
        let e3 = 0.5 * (ly * ly - 1.0);
        let tr = e1 + e2 + e3;
        (
            self.lam * tr + 2.0 * self.mu * e1,
            self.lam * tr + 2.0 * self.mu * e2,
            self.lam * tr + 2.0 * self.mu * e3,
        )
    }
    /// f' from the nominal radial stress P = f' S_rr(f').
    fn slope(&self, p_nominal: f64, fr: f64, ly: f64, guess: f64) -> f64 {
        let mut fp = guess;
        for _ in 0..60 {
            let (s1, _, _) = self.stresses(fp, fr, ly);
            let g = fp * s1 - p_nominal;
            let dg = s1 + fp * fp * (self.lam + 2.0 * self.mu);
            let step = g / dg;
            fp -= step;
            if step.abs() < 1e-15 {
                break;
            }
        }
        fp
    }
    /// Integrates from R_in to R_out; returns (outer radial traction mismatch, axial force,
    /// f(R_out)).
    fn shoot(&self, ri: f64, ro: f64, p: f64, f_in: f64, ly: f64) -> (f64, f64, f64) {
        let n = 2000;
        let h = (ro - ri) / n as f64;
        // state: (f, P) with P = nominal radial stress P_rR
        let rhs = |r: f64, f: f64, pr: f64, guess: f64| -> (f64, f64, f64) {
            let fp = self.slope(pr, f / r, ly, guess);
            let (_, s2, _) = self.stresses(fp, f / r, ly);
            (fp, ((f / r) * s2 - pr) / r, fp)
        };
        let mut f = f_in;
        let mut pr = -p * (f_in / ri) * ly;
        let mut r = ri;
        let mut guess = 1.0;
        let mut axial = 0.0;
        let axial_density = |r: f64, f: f64, pr: f64, guess: f64| {
            let fp = self.slope(pr, f / r, ly, guess);
            let (_, _, s3) = self.stresses(fp, f / r, ly);
            ly * s3 * 2.0 * std::f64::consts::PI * r
        };
        for _ in 0..n {
            let (k1f, k1p, g1) = rhs(r, f, pr, guess);
            let (k2f, k2p, _) = rhs(r + 0.5 * h, f + 0.5 * h * k1f, pr + 0.5 * h * k1p, g1);
            let (k3f, k3p, _) = rhs(r + 0.5 * h, f + 0.5 * h * k2f, pr + 0.5 * h * k2p, g1);
            let (k4f, k4p, _) = rhs(r + h, f + h * k3f, pr + h * k3p, g1);
            // Simpson on the axial force density
            let a0 = axial_density(r, f, pr, g1);
            let am = axial_density(r + 0.5 * h, f + 0.5 * h * k2f, pr + 0.5 * h * k2p, g1);
            f += h / 6.0 * (k1f + 2.0 * k2f + 2.0 * k3f + k4f);
            pr += h / 6.0 * (k1p + 2.0 * k2p + 2.0 * k3p + k4p);
            r += h;
            let a1 = axial_density(r, f, pr, g1);
            axial += h / 6.0 * (a0 + 4.0 * am + a1);
            guess = g1;
        }
        (pr, axial, f)
    }
    /// Solves for (f(R_in), λ) with zero outer traction and zero axial force.
    fn solve(&self, ri: f64, ro: f64, p: f64) -> (f64, f64, f64) {
        let mut x = [ri * 1.1, 0.97];
        for _ in 0..50 {
            let (t, a, _) = self.shoot(ri, ro, p, x[0], x[1]);
            if t.abs() < 1e-13 && a.abs() < 1e-11 {
                break;
            }
            let h0 = 1e-7 * ri;
            let h1 = 1e-8;
            let (t0, a0, _) = self.shoot(ri, ro, p, x[0] + h0, x[1]);
            let (t1, a1, _) = self.shoot(ri, ro, p, x[0], x[1] + h1);
            let j = [
                [(t0 - t) / h0, (t1 - t) / h1],
                [(a0 - a) / h0, (a1 - a) / h1],
            ];
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            x[0] -= (t * j[1][1] - a * j[0][1]) / det;
            x[1] -= (j[0][0] * a - j[1][0] * t) / det;
        }
        let (_, _, f_out) = self.shoot(ri, ro, p, x[0], x[1]);
        (x[0], f_out, x[1])
    }
}

/// p/E = 0.01: R, t, L of the FE tube vs the exact SVK tube within 0.5 % (of the change,
/// which is stricter than of the value); R and t vs Eq 23 within 2 %.
#[test]
fn large_strain_pressurization_matches_exact_svk_tube() {
    let p = 0.01 * E;
    let (r0, t0) = (20.6, 1.08);
    let (ri, ro) = (r0 - t0 / 2.0, r0 + t0 / 2.0);
    let mat = Svk::from_young_poisson(E, NU);
    let exact = SvkTube {
        lam: mat.lambda_mpa,
        mu: mat.mu_mpa,
    };
    let (fi, fo, ly) = exact.solve(ri, ro, p);
    let (r_ex, t_ex) = (0.5 * (fi + fo), fo - fi);
    for el in [
        ElementChoice::HEX27,
        ElementChoice::HEX27_T2,
        ElementChoice::HEX8,
    ] {
        let ring = pressurize_ring(
            mat,
            el,
            ri,
            ro,
            free(p),
            (fi, fo),
            &NewtonParams::default(),
            &mut no_observer(),
        )
        .unwrap();
        let dr = (ring.mid_radius_um() - r0) / (r_ex - r0) - 1.0;
        let dt = (ring.thickness_um() - t0) / (t_ex - t0) - 1.0;
        let dl = (ring.axial_stretch - 1.0) / (ly - 1.0) - 1.0;
        eprintln!(
            "{}: ΔR {:.5} vs {:.5} ({dr:.2e}), Δt {:.5} vs {:.5} ({dt:.2e}), ΔL/L {:.5} vs {:.5} ({dl:.2e})",
            el.name(),
            ring.mid_radius_um() - r0,
            r_ex - r0,
            ring.thickness_um() - t0,
            t_ex - t0,
            ring.axial_stretch - 1.0,
            ly - 1.0
        );
        assert!(dr.abs() < 5e-3 && dt.abs() < 5e-3 && dl.abs() < 5e-3);
    }
    // Eq 23 fit vs the exact tube: R and t within 2 %; L reported only.
    let (r23, t23, l23) = eq23_forward(r0, t0, 1.0, p, E, NU);
    eprintln!(
        "Eq 23: R {r23:.4} vs exact {r_ex:.4}, t {t23:.4} vs {t_ex:.4}, L/L0 {l23:.4} vs {ly:.4}"
    );
    assert!((r23 / r_ex - 1.0).abs() < 0.02);
    assert!((t23 / t_ex - 1.0).abs() < 0.02);
}

/// The stress-free geometry reproduces the scene's R, t after pressurization, and lies
/// near Eq 23's inverse.
#[test]
fn no_stress_geometry_round_trips() {
    let g = find_no_stress(
        Svk::from_young_poisson(E, NU),
        ElementChoice::HEX27,
        24.5,
        1.0,
        1000.0,
        NU,
        E,
        free(0.04),
        &NewtonParams::default(),
        &mut no_observer(),
    )
    .unwrap();
    assert!((g.ring.mid_radius_um() - 24.5).abs() < 1e-8);
    assert!((g.ring.thickness_um() - 1.0).abs() < 1e-8);
    let (r0, t0, l0) =
        wormtouch::mechanics::reference::eq23_inverse(24.5, 1.0, 1000.0, 0.04, E, NU);
    eprintln!(
        "no-stress: R0 {:.4} t0 {:.4} L0 {:.2}; Eq 23: {r0:.4} {t0:.4} {l0:.2}",
        g.r0_um, g.t0_um, g.l0_um
    );
    assert!((g.r0_um / r0 - 1.0).abs() < 0.02);
    assert!((g.t0_um / t0 - 1.0).abs() < 0.02);
    assert!(g.l0_um > 1000.0);
}
