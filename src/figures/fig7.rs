//! Fig 7A–D: effect of the bead radius — profiles, force–indentation with the Eq 12
//! curves, normalized force, and the peak current.

use super::fig2::{PROFILE_HALF_WIDTH_UM, depth_index, eq12_deviation, inner_profile, mirrored};
use super::fig3::window_peak;
use super::{Check, Figure, FigureContext, FigureError, Mark, Panel, Series};
use crate::mechanics::reference::eq12_force_un;

/// Bead radii of the figure, µm (the paper's 3–10 µm range).
pub const BEAD_RADII_UM: [f64; 3] = [3.0, 5.0, 10.0];

/// Depth of the step whose on-peak Fig 7D plots, µm.
pub const STEP_DEPTH_UM: f64 = 8.0;

/// A step 0 → `depth_um` → 0 (100 ms rest, 300 ms held, 200 ms after), through the
/// scene's rig filter, at 10 kHz.
pub fn step_stimulus(scene: &crate::scene::Scene, depth_um: f64) -> Result<Vec<f64>, FigureError> {
    let n = 6000;
    let cmd: Vec<f64> = (0..n)
        .map(|i| {
            if (1000..4000).contains(&i) {
                depth_um
            } else {
                0.0
            }
        })
        .collect();
    scene
        .rig
        .motion(&cmd, 10_000.0)
        .map_err(|e| FigureError::Protocol {
            name: "fig7 step".into(),
            message: e.to_string(),
        })
}

/// On-peak (inward, pA) of a step to `depth_um` for each bead radius of `radii_um`.
pub fn peak_vs_bead(
    ctx: &mut FigureContext,
    radii_um: &[f64],
    depth_um: f64,
) -> Result<Vec<f64>, FigureError> {
    let base = ctx.scene();
    let w = step_stimulus(&base, depth_um)?;
    let mut out = Vec::new();
    for &rb in radii_um {
        let mut scene = base.clone();
        scene.mechanics.bead_radius_um = rb;
        let p = ctx.predict(&scene, &w, 10_000.0, &format!("fig7 R_b = {rb} µm"))?;
        out.push(window_peak(&p, 100.0, 400.0));
    }
    Ok(out)
}

/// Builds Fig 7.
pub fn build(ctx: &mut FigureContext) -> Result<Figure, FigureError> {
    let base = ctx.scene();
    let m0 = base.mechanics.clone();
    let p_mpa = m0.pressure_kpa * 1e-3;
    let r = m0.outer_radius_um;
    let (mut a, mut b, mut c) = (Vec::new(), Vec::new(), Vec::new());
    let mut devs = Vec::new();
    let mut fmax_ratio_spread = 0.0f64;
    let mut reference_norm: Option<Vec<f64>> = None;
    let mut radii = Vec::new();
    let mut failures = String::new();
    for (k, &rb) in BEAD_RADII_UM.iter().enumerate() {
        let mut m = m0.clone();
        m.bead_radius_um = rb;
        // A bead the mesh cannot resolve is reported, not fatal: the others still plot.
        let lib = match ctx.library(&m, &format!("R_b = {rb} µm")) {
            Ok(lib) => lib,
            Err(e) => {
                failures.push_str(&format!(
                    " R_b = {rb} µm did not solve on this preset ({e})."
                ));
                continue;
            }
        };
        radii.push(rb);
        let (y, uz) = inner_profile(&lib, depth_index(&lib, STEP_DEPTH_UM));
        let (y, uz) = mirrored(&y, &uz, PROFILE_HALF_WIDTH_UM);
        a.push(Series::new(
            format!("R_b = {rb} µm"),
            y,
            uz,
            Mark::Line,
            k + 1,
        ));
        b.push(Series::new(
            format!("R_b = {rb} µm"),
            lib.w_um.clone(),
            lib.force_un.clone(),
            Mark::Points,
            k + 1,
        ));
        let eq: Vec<f64> = lib
            .w_um
            .iter()
            .map(|&w| eq12_force_un(p_mpa, r, rb, w))
            .collect();
        b.push(Series::new("", lib.w_um.clone(), eq, Mark::Dashed, k + 1));
        devs.push(eq12_deviation(&lib, p_mpa, r, rb));
        let fmax = lib.force_un.last().copied().unwrap_or(1.0);
        let norm: Vec<f64> = lib.force_un.iter().map(|f| f / fmax).collect();
        match &reference_norm {
            None => reference_norm = Some(norm.clone()),
            Some(r0) => {
                for (x, y) in norm.iter().zip(r0).skip(1) {
                    fmax_ratio_spread = fmax_ratio_spread.max((x - y).abs());
                }
            }
        }
        c.push(Series::new(
            format!("R_b = {rb} µm"),
            lib.w_um.clone(),
            norm,
            Mark::Line,
            k + 1,
        ));
    }
    // p = 0: the profile and force no longer depend on R_b (black in the paper).
    let mut m = m0.clone();
    m.pressure_kpa = 0.0;
    let unpressurized = match ctx.library(&m, "p = 0, R_b = 10 µm") {
        Ok(lib) => {
            let (y, uz) = inner_profile(&lib, depth_index(&lib, STEP_DEPTH_UM));
            let (y, uz) = mirrored(&y, &uz, PROFILE_HALF_WIDTH_UM);
            a.push(Series::new("p = 0", y, uz, Mark::Line, 0));
            b.push(Series::new(
                "p = 0",
                lib.w_um.clone(),
                lib.force_un.clone(),
                Mark::Points,
                0,
            ));
            format!(
                " Without pressure F(10 µm) = {:.2} µN.",
                lib.force_un.last().copied().unwrap_or(0.0)
            )
        }
        Err(e) => format!(" The p = 0 scene did not solve ({e}); its curves are missing."),
    };
    let peaks = peak_vs_bead(ctx, &radii, STEP_DEPTH_UM)?;
    let at5 = radii.iter().position(|&r| r == 5.0).unwrap_or(0);
    let norm_at = peaks.get(at5).copied().unwrap_or(1.0).max(1e-12);
    let peaks_norm: Vec<f64> = peaks.iter().map(|p| p / norm_at).collect();
    let (first, last) = (
        peaks.first().copied().unwrap_or(0.0),
        peaks.last().copied().unwrap_or(0.0),
    );
    let rise = last / first.max(1e-12) - 1.0;
    let listed = |v: &[f64], unit: &str| {
        v.iter()
            .map(|x| format!("{x:.1}{unit}"))
            .collect::<Vec<_>>()
            .join(" / ")
    };
    let worst_dev = devs.iter().map(|d| d.0).fold(0.0, f64::max);
    let checks = vec![
        Check {
            name: format!(
                "Fig 7B: force against Eq 12 for R_b = {} µm (w₀ = 2–10 µm)",
                listed(&radii, "")
            ),
            reference: "Eq 12".into(),
            tolerance: format!("{:.0} %", super::fig2::EQ12_TOLERANCE * 100.0),
            measured: radii
                .iter()
                .zip(&devs)
                .map(|(rb, d)| format!("R_b {rb}: {:.1} %", d.0 * 100.0))
                .collect::<Vec<_>>()
                .join(", "),
            passed: worst_dev <= super::fig2::EQ12_TOLERANCE && !radii.is_empty(),
        },
        Check {
            name: "Fig 7C: F/F_max independent of R_b".into(),
            reference: "Fig 7C".into(),
            tolerance: "0.05 absolute".into(),
            measured: format!("largest spread {fmax_ratio_spread:.3}"),
            passed: fmax_ratio_spread <= 0.05,
        },
        Check {
            name: format!(
                "Fig 7D: on-peak of an {STEP_DEPTH_UM} µm step rises with R_b ({} µm)",
                listed(&radii, "")
            ),
            reference: "Fig 7D, text: ~20 % from 3 to 10 µm".into(),
            tolerance: "monotone rise".into(),
            measured: format!("{} pA: +{:.0} %", listed(&peaks, ""), rise * 100.0),
            passed: peaks.len() >= 2 && peaks.windows(2).all(|q| q[1] > q[0]),
        },
    ];
    let caption = format!(
        "Paper Fig 7 shows that in a pressurized shell a larger bead widens the dimple (A) and \
         stiffens the force–indentation curve, which follows Eq 12 (B); the normalized force \
         F/F_max barely depends on R_b (C); and the peak current rises by ~20 % from R_b = 3 to \
         10 µm (D, normalized at 5 µm). Here (preset {preset}, {n} realizations): worst deviation from \
         Eq 12 {wd:.1} % ({dl}); spread of F/F_max {sp:.3}; on-peak of an {STEP_DEPTH_UM} µm step \
         {pk} pA for R_b = {rr} µm, a rise of {rise:.0} % over that range \
         (paper ≈ 20 % from 3 to 10 µm).{unpressurized}{failures} Profiles are of the inner surface.",
        preset = ctx.options.preset,
        n = ctx.options.realizations,
        wd = worst_dev * 100.0,
        dl = checks[0].measured,
        sp = fmax_ratio_spread,
        pk = listed(&peaks, ""),
        rr = listed(&radii, ""),
        rise = rise * 100.0,
    );
    Ok(Figure {
        id: "fig7",
        title: "Bead radius (Fig 7A–D)".into(),
        caption,
        panels: vec![
            Panel {
                title: format!("A  profiles at w₀ = {STEP_DEPTH_UM} µm"),
                x_label: "y (µm)".into(),
                y_label: "u_z (µm)".into(),
                series: a,
                ..Panel::default()
            },
            Panel {
                title: "B  force (dots) and Eq 12 (dashed)".into(),
                x_label: "w₀ (µm)".into(),
                y_label: "F (µN)".into(),
                series: b,
                ..Panel::default()
            },
            Panel {
                title: "C  normalized force".into(),
                x_label: "w₀ (µm)".into(),
                y_label: "F / F_max".into(),
                series: c,
                ..Panel::default()
            },
            Panel {
                title: "D  peak current (normalized at R_b = 5 µm)".into(),
                x_label: "R_b (µm)".into(),
                y_label: "I_peak / I_peak(5 µm)".into(),
                series: vec![Series::new(
                    "model",
                    radii.clone(),
                    peaks_norm,
                    Mark::Points,
                    0,
                )],
                ..Panel::default()
            },
        ],
        columns: 2,
        checks,
    })
}
