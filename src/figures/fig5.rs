//! Fig 5A–D: soft against stiff worms — force–indentation for several internal pressures,
//! profiles under displacement and force clamp, peak currents of displacement- and
//! force-clamped steps, and the peak current against p.
//!
//! Only p changes between the scenes (E, t and the channels are fixed), as in the paper.
//! A force clamp is a step of bead force with the rig filter's shape; the depth follows
//! from each scene's force–indentation curve ([`crate::predict::depth_from_force`]).

use std::sync::Arc;

use super::fig2::{PROFILE_HALF_WIDTH_UM, mirrored};
use super::fig3::window_peak;
use super::fig7::step_stimulus;
use super::{Check, Figure, FigureContext, FigureError, Legend, Mark, Panel, Series};
use crate::mechanics::DeformationLibrary;
use crate::predict::depth_from_force;
use crate::scene::Scene;

/// Internal pressures of panel D, kPa (the paper's soft worms span 0.04–16 kPa; 40 kPa
/// is the stiff worm).
pub const PRESSURES_KPA: [f64; 5] = [0.4, 1.6, 4.0, 16.0, 40.0];

/// Pooled soft-worm pressure, kPa.
pub const SOFT_KPA: f64 = 1.6;

/// Stiff-worm pressure, kPa.
pub const STIFF_KPA: f64 = 40.0;

/// Depth of the displacement-clamped step of panels B and D, µm.
pub const CLAMP_DEPTH_UM: f64 = 8.0;

/// The force of the force-clamped step of panels B and D: what the soft worm needs for
/// [`CLAMP_DEPTH_UM`], so both clamps agree for the soft worm.
pub fn clamp_force_un(soft: &DeformationLibrary) -> f64 {
    soft.force_at(CLAMP_DEPTH_UM)
}

/// The scene at internal pressure `p_kpa`.
pub fn scene_at(ctx: &FigureContext, p_kpa: f64) -> Scene {
    let mut s = ctx.scene();
    s.mechanics.pressure_kpa = p_kpa;
    s
}

/// On-peak (inward, pA) of a displacement-clamped step to `depth_um`.
pub fn displacement_peak(
    ctx: &mut FigureContext,
    scene: &Scene,
    depth_um: f64,
) -> Result<f64, FigureError> {
    let w = step_stimulus(scene, depth_um)?;
    let p = ctx.predict(
        scene,
        &w,
        10_000.0,
        &format!(
            "fig5 p = {} kPa, w₀ = {depth_um} µm",
            scene.mechanics.pressure_kpa
        ),
    )?;
    Ok(window_peak(&p, 100.0, 400.0))
}

/// On-peak (inward, pA) of a force-clamped step to `force_un` on the scene's library
/// `lib`: the force follows the rig filter's step shape and the depth the scene's
/// force–indentation curve (clamped to the library's depth range).
pub fn force_peak(
    ctx: &mut FigureContext,
    scene: &Scene,
    lib: &Arc<DeformationLibrary>,
    force_un: f64,
) -> Result<f64, FigureError> {
    let shape = step_stimulus(scene, 1.0)?;
    let force: Vec<f64> = shape.iter().map(|s| (s * force_un).max(0.0)).collect();
    let w = depth_from_force(lib, &force);
    let p = ctx.predict(
        scene,
        &w,
        10_000.0,
        &format!(
            "fig5 p = {} kPa, F = {force_un:.2} µN",
            scene.mechanics.pressure_kpa
        ),
    )?;
    Ok(window_peak(&p, 100.0, 400.0))
}

/// Peak currents against p: (displacement clamp at [`CLAMP_DEPTH_UM`], force clamp at
/// `force_un`), pA, one pair per pressure of `pressures_kpa`.
pub fn peaks_vs_pressure(
    ctx: &mut FigureContext,
    pressures_kpa: &[f64],
    force_un: f64,
) -> Result<Vec<(f64, f64)>, FigureError> {
    let mut out = Vec::new();
    for &p in pressures_kpa {
        let scene = scene_at(ctx, p);
        let lib = ctx.library(&scene.mechanics, &format!("p = {p} kPa"))?;
        let d = displacement_peak(ctx, &scene, CLAMP_DEPTH_UM)?;
        let f = force_peak(ctx, &scene, &lib, force_un)?;
        out.push((d, f));
    }
    Ok(out)
}

fn listed(v: &[f64], digits: usize) -> String {
    v.iter()
        .map(|x| format!("{x:.digits$}"))
        .collect::<Vec<_>>()
        .join(" / ")
}

/// Builds Fig 5.
pub fn build(ctx: &mut FigureContext) -> Result<Figure, FigureError> {
    // A: force–indentation for each pressure.
    let mut a = Vec::new();
    let mut libs = Vec::new();
    for (k, &p) in PRESSURES_KPA.iter().enumerate() {
        let scene = scene_at(ctx, p);
        let lib = ctx.library(&scene.mechanics, &format!("p = {p} kPa"))?;
        a.push(Series::new(
            format!("p = {p} kPa"),
            lib.w_um.clone(),
            lib.force_un.clone(),
            Mark::Line,
            k + 1,
        ));
        libs.push(lib);
    }
    let soft_i = PRESSURES_KPA
        .iter()
        .position(|&p| p == SOFT_KPA)
        .unwrap_or(0);
    let stiff_i = PRESSURES_KPA.len() - 1;
    let (soft, stiff) = (libs[soft_i].clone(), libs[stiff_i].clone());
    let f_clamp = clamp_force_un(&soft);
    let w_stiff_force = stiff.depth_for_force(f_clamp);
    let stiffness_ratio = stiff.force_at(CLAMP_DEPTH_UM) / soft.force_at(CLAMP_DEPTH_UM);

    // B: profiles under displacement clamp (same w₀) and force clamp (same F).
    let profile = |lib: &DeformationLibrary, w: f64| {
        let uz = lib.vertical_profile_um(w, 0.0);
        mirrored(&lib.y_um, &uz, 2.0 * PROFILE_HALF_WIDTH_UM)
    };
    let (ys, zs) = profile(&soft, CLAMP_DEPTH_UM);
    let (yh, zh) = profile(&stiff, CLAMP_DEPTH_UM);
    let (yf, zf) = profile(&stiff, w_stiff_force);
    let b = vec![
        Series::new(
            format!("soft, both clamps (w₀ = {CLAMP_DEPTH_UM} µm, F = {f_clamp:.2} µN)"),
            ys,
            zs,
            Mark::Line,
            1,
        ),
        Series::new(
            format!("stiff, displacement clamp (w₀ = {CLAMP_DEPTH_UM} µm)"),
            yh,
            zh,
            Mark::Line,
            2,
        ),
        Series::new(
            format!("stiff, force clamp (F = {f_clamp:.2} µN: w₀ = {w_stiff_force:.2} µm)"),
            yf,
            zf,
            Mark::Dashed,
            2,
        ),
    ];

    // C: peak currents against the stimulus, both clamps, soft and stiff.
    let depths = [2.0, 5.0, 8.0];
    let fracs = [0.25, 0.625, 1.0];
    let mut c_disp = Vec::new();
    let mut c_force = Vec::new();
    let mut cd: Vec<Vec<f64>> = Vec::new();
    let mut cf: Vec<Vec<f64>> = Vec::new();
    for (k, (lib, p)) in [(&soft, SOFT_KPA), (&stiff, STIFF_KPA)]
        .into_iter()
        .enumerate()
    {
        let scene = scene_at(ctx, p);
        let name = if k == 0 { "soft" } else { "stiff" };
        let mut d = Vec::new();
        for &w in &depths {
            d.push(displacement_peak(ctx, &scene, w)?);
        }
        let mut f = Vec::new();
        for &q in &fracs {
            f.push(force_peak(ctx, &scene, lib, q * f_clamp)?);
        }
        c_disp.push(Series::new(
            format!("{name} (p = {p} kPa)"),
            depths.to_vec(),
            d.clone(),
            Mark::Line,
            k + 1,
        ));
        c_force.push(Series::new(
            format!("{name} (p = {p} kPa)"),
            fracs.iter().map(|q| q * f_clamp).collect(),
            f.clone(),
            Mark::Line,
            k + 1,
        ));
        cd.push(d);
        cf.push(f);
    }

    // D: peak against p.
    let pd = peaks_vs_pressure(ctx, &PRESSURES_KPA, f_clamp)?;
    let (dp, fp): (Vec<f64>, Vec<f64>) = pd.iter().copied().unzip();
    let disp_ratio = cd[1][2] / cd[0][2];
    let force_ratio = cf[0][2] / cf[1][2].max(1e-12);
    let checks = vec![
        Check {
            name: format!(
                "Fig 5C: displacement clamp ({CLAMP_DEPTH_UM} µm), stiff/soft on-peak ratio"
            ),
            reference: "Fig 5C, Eastwood et al. 2015 (similar currents)".into(),
            tolerance: "within 0.5–2".into(),
            measured: format!(
                "{:.1} pA stiff / {:.1} pA soft = {disp_ratio:.2}",
                cd[1][2], cd[0][2]
            ),
            passed: (0.5..=2.0).contains(&disp_ratio),
        },
        Check {
            name: format!("Fig 5C: force clamp ({f_clamp:.2} µN), soft/stiff on-peak ratio"),
            reference: "Fig 5C, Eastwood et al. 2015 (very different currents)".into(),
            tolerance: "> 2".into(),
            measured: format!(
                "{:.1} pA soft / {:.2} pA stiff = {force_ratio:.1}",
                cf[0][2], cf[1][2]
            ),
            passed: force_ratio > 2.0,
        },
        Check {
            name: format!(
                "Fig 5D: displacement-clamped peak rises with p ({} kPa)",
                listed(&PRESSURES_KPA, 1)
            ),
            reference: "Fig 5D (rises with p)".into(),
            tolerance: "monotone rise".into(),
            measured: format!("{} pA", listed(&dp, 1)),
            passed: dp.windows(2).all(|q| q[1] > q[0]),
        },
        Check {
            name: format!(
                "Fig 5D: force-clamped peak falls with p ({} kPa)",
                listed(&PRESSURES_KPA, 1)
            ),
            reference: "Fig 5D (falls with p)".into(),
            tolerance: "monotone fall".into(),
            measured: format!("{} pA", listed(&fp, 2)),
            passed: fp.windows(2).all(|q| q[1] < q[0]),
        },
    ];
    let caption = format!(
        "Paper Fig 5: with E and t fixed, the slope of the force–indentation curve falls with the \
         internal pressure p (A; soft worms p ≈ 1.6 kPa, stiff 40 kPa); the profiles of soft and \
         stiff worms differ little under displacement clamp and widely under force clamp (B); so \
         displacement-clamped currents are similar and force-clamped currents very different (C, \
         Eastwood et al. 2015); and the peak rises with p under displacement clamp and falls under \
         force clamp (D). Experimental dots are not drawn. Here (preset {preset}, {n} \
         realizations; only p changes): F({CLAMP_DEPTH_UM} µm) is {stiffness_ratio:.1}× larger \
         for the stiff worm; the force clamp is F = {f_clamp:.2} µN (the soft worm's force at \
         {CLAMP_DEPTH_UM} µm), which indents the stiff worm only {w_stiff_force:.2} µm. \
         Displacement-clamped on-peaks (2/5/8 µm): soft {sd} pA, stiff {hd} pA (ratio at 8 µm \
         {disp_ratio:.2}); force-clamped (25/62.5/100 % of F): soft {sf} pA, stiff {hf} pA \
         (ratio {force_ratio:.0}). Against p = {pp} kPa: displacement clamp {dps} pA, force clamp \
         {fps} pA. Currents are in pA, not normalized as in the paper's C. The fast preset keeps \
         the point: the stiffness ratio is far larger than the mesh error.",
        preset = ctx.options.preset,
        n = ctx.options.realizations,
        sd = listed(&cd[0], 1),
        hd = listed(&cd[1], 1),
        sf = listed(&cf[0], 1),
        hf = listed(&cf[1], 2),
        pp = listed(&PRESSURES_KPA, 1),
        dps = listed(&dp, 1),
        fps = listed(&fp, 2),
    );
    Ok(Figure {
        id: "fig5",
        title: "Soft against stiff worms (Fig 5A–D)".into(),
        caption,
        panels: vec![
            Panel {
                title: "A  force–indentation against p".into(),
                x_label: "w₀ (µm)".into(),
                y_label: "F (µN)".into(),
                series: a,
                ..Panel::default()
            },
            Panel {
                title: "B  profiles: displacement vs force clamp".into(),
                x_label: "y (µm)".into(),
                y_label: "u_z (µm)".into(),
                series: b,
                legend: Legend::MiddleRight,
                ..Panel::default()
            },
            Panel {
                title: "C  displacement clamp: on-peak".into(),
                x_label: "w₀ (µm)".into(),
                y_label: "I_peak (pA)".into(),
                series: c_disp,
                ..Panel::default()
            },
            Panel {
                title: "C  force clamp: on-peak".into(),
                x_label: "F (µN)".into(),
                y_label: "I_peak (pA)".into(),
                series: c_force,
                ..Panel::default()
            },
            Panel {
                title: "D  on-peak against p".into(),
                x_label: "p (kPa)".into(),
                y_label: "I_peak (pA)".into(),
                series: vec![
                    Series::new(
                        format!("displacement clamp ({CLAMP_DEPTH_UM} µm)"),
                        PRESSURES_KPA.to_vec(),
                        dp,
                        Mark::Line,
                        1,
                    ),
                    Series::new(
                        format!("force clamp ({f_clamp:.2} µN)"),
                        PRESSURES_KPA.to_vec(),
                        fp,
                        Mark::Line,
                        2,
                    ),
                ],
                log_x: true,
                ..Panel::default()
            },
        ],
        columns: 3,
        checks,
    })
}
