//! Appendix 2 figure 1: pressurization of a free tube — relative change of R, t and L
//! against p/E and pR/Et for several t/R, with the linear Eq 21 and the empirical Eq 23;
//! the volume and bulk modulus with Eq 22 and Eq 23.

use super::{Check, Figure, FigureContext, FigureError, Mark, Panel, Series, rel};
use crate::mechanics::element::Svk;
use crate::mechanics::reference::Lame;
use crate::mechanics::reference::{EQ23_ALPHA_L, EQ23_ALPHA_R, EQ23_ALPHA_T};
use crate::mechanics::{Control, ElementChoice, NewtonParams, TubeLoads, pressurize_ring};

/// Tolerance of the model against Eq 23 for pR₀/Et₀ ≤ 0.4, absolute in the relative change.
pub const EQ23_TOLERANCE: f64 = 0.01;

/// Relative changes (ΔR/R₀, Δt/t₀, ΔL/L₀) of a stress-free free-ended tube of mid radius
/// `r0_um` and thickness `t0_um` pressurized to `p_mpa` (E, ν of the scene).
pub fn pressurized_changes(
    r0_um: f64,
    t0_um: f64,
    p_mpa: f64,
    e_mpa: f64,
    nu: f64,
) -> Result<[f64; 3], FigureError> {
    let (ri, ro) = (r0_um - 0.5 * t0_um, r0_um + 0.5 * t0_um);
    let loads = TubeLoads {
        inner_mpa: p_mpa,
        outer_mpa: 0.0,
        plugged: false,
    };
    let ring = pressurize_ring(
        Svk::from_young_poisson(e_mpa, nu),
        ElementChoice::HEX27,
        ri,
        ro,
        loads,
        (ri, ro),
        &NewtonParams::default(),
        &mut |_| Control::Continue,
    )
    .map_err(|source| FigureError::Mechanics {
        scene: format!("tube R₀ = {r0_um} µm, t₀ = {t0_um} µm, p = {p_mpa} MPa"),
        source,
    })?;
    Ok([
        ring.mid_radius_um() / r0_um - 1.0,
        ring.thickness_um() / t0_um - 1.0,
        ring.axial_stretch - 1.0,
    ])
}

/// ΔV/V₀ of a tube with V = π L (R + t/2)², from its relative changes (ΔR/R₀, Δt/t₀,
/// ΔL/L₀), mid radius `r0_um`, thickness `t0_um`.
pub fn volume_change(r0_um: f64, t0_um: f64, d: [f64; 3]) -> f64 {
    let outer0 = r0_um + 0.5 * t0_um;
    let outer = r0_um * (1.0 + d[0]) + 0.5 * t0_um * (1.0 + d[1]);
    (1.0 + d[2]) * (outer / outer0).powi(2) - 1.0
}

/// Builds Appendix 2 figure 1 (panels A–H: the changes against p/E and against pR/Et,
/// the volume and the bulk modulus).
pub fn build(ctx: &mut FigureContext) -> Result<Figure, FigureError> {
    let scene = ctx.scene();
    let (e, nu) = (
        scene.mechanics.youngs_modulus_mpa,
        scene.mechanics.poisson_ratio,
    );
    let r0 = 24.0;
    let ratios = [0.02, 0.04, 0.08];
    let xs: Vec<f64> = (1..=16).map(|k| 0.025 * k as f64).collect();
    let mut panels: Vec<Panel> = ["ΔR/R", "Δt/t", "ΔL/L"]
        .iter()
        .zip(["D", "E", "F"])
        .map(|(q, letter)| Panel {
            title: format!("{letter}  {q} against pR/Et"),
            x_label: "pR₀/(E t₀)".into(),
            y_label: (*q).into(),
            ..Panel::default()
        })
        .collect();
    let mut raw: Vec<Panel> = ["ΔR/R", "Δt/t", "ΔL/L"]
        .iter()
        .zip(["A", "B", "C"])
        .map(|(q, letter)| Panel {
            title: format!("{letter}  {q} against p/E"),
            x_label: "p/E".into(),
            y_label: (*q).into(),
            ..Panel::default()
        })
        .collect();
    let mut vol: (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
    let mut bulk: Vec<f64> = Vec::new();
    let mut worst = [0.0f64; 3];
    let mut lame_axial = 0.0f64;
    let mut lame_line: (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
    for (c, &tr) in ratios.iter().enumerate() {
        ctx.say(&format!("app2: tube t/R = {tr}"));
        let t0 = tr * r0;
        let mut cols: [Vec<f64>; 3] = Default::default();
        for &x in &xs {
            let p = x * e * t0 / r0;
            let d = pressurized_changes(r0, t0, p, e, nu)?;
            let eq23 = [
                x * (1.0 + EQ23_ALPHA_R * x),
                x * (-nu + EQ23_ALPHA_T * x),
                x * (-nu / 2.0 + EQ23_ALPHA_L * x),
            ];
            for q in 0..3 {
                cols[q].push(d[q]);
                // The scene's t/R (1/24.5) is where the paper's Eq 23 applies.
                if tr == 0.04 {
                    worst[q] = worst[q].max((d[q] - eq23[q]).abs());
                }
            }
            if x <= 0.05 + 1e-12 {
                // Linear elasticity, free ends: ε_y = −2νk/E (Lamé, mechanics::reference).
                let lame = Lame {
                    r_in_um: r0 - 0.5 * t0,
                    r_out_um: r0 + 0.5 * t0,
                    p_mpa: p,
                    e_mpa: e,
                    nu,
                };
                lame_axial = lame_axial.max(rel(d[2], lame.axial_strain()));
            }
            if tr == 0.04 && x <= 0.15 + 1e-12 {
                let lame = Lame {
                    r_in_um: r0 - 0.5 * t0,
                    r_out_um: r0 + 0.5 * t0,
                    p_mpa: p,
                    e_mpa: e,
                    nu,
                };
                lame_line.0.push(x);
                lame_line.1.push(lame.axial_strain());
            }
        }
        for q in 0..3 {
            panels[q].series.push(Series::new(
                format!("FEM t/R = {tr}"),
                xs.clone(),
                cols[q].clone(),
                Mark::Points,
                c + 1,
            ));
            // Against p/E (panels A–C): p/E = (pR₀/Et₀)(t₀/R₀).
            raw[q].series.push(Series::new(
                format!("FEM t/R = {tr}"),
                xs.iter().map(|x| x * tr).collect(),
                cols[q].clone(),
                Mark::Line,
                c + 1,
            ));
        }
        if tr == 0.04 {
            // Volume V = π L (R + t/2)² of the pressurized tube (G) and its secant bulk
            // modulus p V₀/ΔV (H).
            for (k, &x) in xs.iter().enumerate() {
                let dv = volume_change(r0, t0, [cols[0][k], cols[1][k], cols[2][k]]);
                vol.0.push(x * tr);
                vol.1.push(dv);
                bulk.push(x * tr * e / dv);
            }
        }
    }
    let tr = 0.04;
    let eq21: [Vec<f64>; 3] = [
        xs.iter()
            .map(|x| x * (1.0 + (nu - 1.0) * tr / 2.0))
            .collect(),
        xs.iter()
            .map(|x| -x * (nu + (1.0 - nu) * tr / 2.0))
            .collect(),
        xs.iter().map(|x| -nu * x / 2.0).collect(),
    ];
    let eq23: [Vec<f64>; 3] = [
        xs.iter().map(|x| x * (1.0 + EQ23_ALPHA_R * x)).collect(),
        xs.iter().map(|x| x * (-nu + EQ23_ALPHA_T * x)).collect(),
        xs.iter()
            .map(|x| x * (-nu / 2.0 + EQ23_ALPHA_L * x))
            .collect(),
    ];
    for q in 0..3 {
        let lin: Vec<f64> = xs.iter().copied().filter(|&x| x <= 0.15).collect();
        panels[q].series.push(Series::new(
            "Eq 21 (linear, t/R = 0.04)",
            lin.clone(),
            eq21[q][..lin.len()].to_vec(),
            Mark::Dashed,
            0,
        ));
        panels[q].series.push(Series::new(
            "Eq 23",
            xs.clone(),
            eq23[q].clone(),
            Mark::Line,
            0,
        ));
    }
    panels[2].series.push(Series::new(
        "Lamé, free ends (t/R = 0.04)",
        lame_line.0,
        lame_line.1,
        Mark::Dashed,
        5,
    ));
    // G–H: volume and bulk modulus at t/R = 0.04: FEM, Eq 23 and the linear Eq 22.
    let (t0, tr) = (0.04 * r0, 0.04);
    let eq23_dv: Vec<f64> = xs
        .iter()
        .map(|&x| {
            volume_change(
                r0,
                t0,
                [
                    x * (1.0 + EQ23_ALPHA_R * x),
                    x * (-nu + EQ23_ALPHA_T * x),
                    x * (-nu / 2.0 + EQ23_ALPHA_L * x),
                ],
            )
        })
        .collect();
    let pe: Vec<f64> = xs.iter().map(|x| x * tr).collect();
    let eq22_dv: Vec<f64> = xs.iter().map(|x| (2.0 - nu / 2.0) * x).collect();
    let k_lin = e * tr / (2.0 - nu / 2.0);
    let eq23_k: Vec<f64> = pe.iter().zip(&eq23_dv).map(|(p, dv)| p * e / dv).collect();
    // Linear slope of the FEM volume at the smallest load, against Eq 22's 2 − ν/2.
    let fem_slope = vol.1.first().copied().unwrap_or(f64::NAN) / xs[0];
    let g_panel = Panel {
        title: "G  ΔV/V against p/E (t/R = 0.04)".into(),
        x_label: "p/E".into(),
        y_label: "ΔV/V₀".into(),
        series: vec![
            Series::new("FEM", vol.0.clone(), vol.1.clone(), Mark::Points, 2),
            Series::new("Eq 23", pe.clone(), eq23_dv, Mark::Line, 0),
            Series::new("Eq 22 (linear)", pe.clone(), eq22_dv, Mark::Dashed, 0),
        ],
        ..Panel::default()
    };
    let h_panel = Panel {
        title: "H  bulk modulus p V₀/ΔV (t/R = 0.04)".into(),
        x_label: "p/E".into(),
        y_label: "k (MPa)".into(),
        series: vec![
            Series::new("FEM", vol.0.clone(), bulk.clone(), Mark::Points, 2),
            Series::new("Eq 23", pe.clone(), eq23_k, Mark::Line, 0),
            Series::new(
                "Eq 22 (linear)",
                pe.clone(),
                vec![k_lin; pe.len()],
                Mark::Dashed,
                0,
            ),
        ],
        ..Panel::default()
    };
    let names = ["ΔR/R", "Δt/t"];
    let mut checks: Vec<Check> = (0..2)
        .map(|q| Check {
            name: format!(
                "App 2 fig 1: {} of a pressurized free tube, t/R = 0.04, pR₀/Et₀ ≤ 0.4",
                names[q]
            ),
            reference: "Eq 23 (the paper's fit to its simulations)".into(),
            tolerance: format!("{EQ23_TOLERANCE} absolute"),
            measured: format!("worst |FEM − Eq 23| = {:.4}", worst[q]),
            passed: worst[q] <= EQ23_TOLERANCE,
        })
        .collect();
    checks.push(Check {
        name: "App 2 fig 1: ΔL/L of a free tube, pR₀/Et₀ ≤ 0.05".into(),
        reference: "linear Lamé with free ends, ε_y = −2νk/E (Eq 21 prints half of it)".into(),
        tolerance: "5 % relative".into(),
        measured: format!(
            "worst {:.1} %; |FEM − Eq 23| up to {:.3} at 0.4",
            lame_axial * 100.0,
            worst[2]
        ),
        passed: lame_axial <= 0.05,
    });
    let caption = format!(
        "Paper Appendix 2 figure 1 shows the relative change of radius, thickness and length of a \
         pressurized free-ended tube: curves for different t/R collapse against pR/Et, follow the \
         linear Eq 21 below pR/Et ≈ 0.1 and the empirical Eq 23 up to 0.4. Here: panels D–F of the \
         paper (the collapsed plots), from the axisymmetric finite-element ring at t/R = 0.02, 0.04, \
         0.08 (E = {e} MPa, ν = {nu}); dashed Eq 21, solid Eq 23. Worst distance to Eq 23: ΔR/R \
         {:.4}, Δt/t {:.4} (at the scene's t/R = 0.04); the curves collapse up to the order-(t/R)(pR/Et) \
         term of Eq 21 (visible in Δt/t at 0.4). ΔL/L differs from the paper: the model shortens by \
         ≈ ν pR/Et (worst {:.3} from Eq 23), which is what linear elasticity with free ends gives \
         (ε_y = −2νk/E, within {:.1} % below pR/Et = 0.05); Eq 19/21 print u_y with half that \
         coefficient and Eq 23 inherits it, so either the paper's ends were not free or its Eq 19 \
         dropped a factor 2. Panels A–C plot the same FEM points against p/E, where the t/R curves \
         separate. G–H: the volume V = πL(R + t/2)² and the secant bulk modulus pV₀/ΔV of the \
         t/R = 0.04 tube, with Eq 23 and the linear Eq 22 (ΔV/V = (2 − ν/2) pR/Et): the FEM's \
         small-load slope is {fem_slope:.3} against Eq 22's {eq22:.3}, the difference being the \
         ΔL/L factor above (2 − ν with free ends); its modulus is {k0:.3} MPa at the smallest load \
         against Eq 22's {k_lin:.3} MPa (E t/R/(2 − ν/2)).",
        worst[0],
        worst[1],
        worst[2],
        lame_axial * 100.0,
        eq22 = 2.0 - nu / 2.0,
        k0 = bulk.first().copied().unwrap_or(f64::NAN),
    );
    raw.extend(panels);
    raw.push(g_panel);
    raw.push(h_panel);
    let panels = raw;
    Ok(Figure {
        id: "app2",
        attachments: Vec::new(),
        title: "Pressurization against Eq 21, 22 and 23 (Appendix 2 figure 1A–H)".into(),
        caption,
        panels,
        columns: 3,
        checks,
    })
}
