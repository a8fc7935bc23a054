//! Fig 4B–E: pre-indented against standard steps — on and off currents against total and
//! relative displacement (full model, and the mean-field model beside it), and the change
//! of the deformation profile that explains the difference.

use super::fig2::{PROFILE_HALF_WIDTH_UM, depth_index, inner_profile};
use super::fig3::window_peak;
use super::{Check, Figure, FigureContext, FigureError, Mark, Panel, Series};
use crate::scene::{ChannelModel, Scene};

/// On- and off-peaks (inward, pA) of the relative steps Δ = 1..5 µm, pre-indented by 5 µm
/// and from rest, for one channel model: (Δ, pre on, std on, pre off, std off).
#[derive(Debug, Clone, PartialEq)]
pub struct PreIndentPeaks {
    /// Relative displacements Δ, µm.
    pub relative_um: Vec<f64>,
    /// On-peaks of the pre-indented steps (5 → 5 + Δ).
    pub pre_on_pa: Vec<f64>,
    /// On-peaks of the matched steps from rest (0 → Δ).
    pub std_on_pa: Vec<f64>,
    /// Off-peaks of the pre-indented steps (5 + Δ → 5).
    pub pre_off_pa: Vec<f64>,
    /// Off-peaks of the matched steps (Δ → 0).
    pub std_off_pa: Vec<f64>,
}

/// Predicts the two protocol families (`pre_indent_steps`, `no_pre_indent_steps`) for
/// `scene` and collects their peaks. Both families step at 600 ms and back at 900 ms.
pub fn pre_indent_peaks(
    ctx: &mut FigureContext,
    scene: &Scene,
    tag: &str,
) -> Result<PreIndentPeaks, FigureError> {
    let (pre, rate) = ctx.sweeps(scene, "pre_indent_steps.toml")?;
    let (std, rate_s) = ctx.sweeps(scene, "no_pre_indent_steps.toml")?;
    let mut out = PreIndentPeaks {
        relative_um: Vec::new(),
        pre_on_pa: Vec::new(),
        std_on_pa: Vec::new(),
        pre_off_pa: Vec::new(),
        std_off_pa: Vec::new(),
    };
    for (k, (wp, ws)) in pre.iter().zip(&std).enumerate() {
        let d = k as f64 + 1.0;
        let p = ctx.predict(
            scene,
            wp,
            rate,
            &format!("fig4 {tag} pre-indented Δ = {d} µm"),
        )?;
        let s = ctx.predict(
            scene,
            ws,
            rate_s,
            &format!("fig4 {tag} standard Δ = {d} µm"),
        )?;
        out.relative_um.push(d);
        out.pre_on_pa.push(window_peak(&p, 600.0, 900.0));
        out.std_on_pa.push(window_peak(&s, 600.0, 900.0));
        out.pre_off_pa.push(window_peak(&p, 900.0, 1200.0));
        out.std_off_pa.push(window_peak(&s, 900.0, 1200.0));
    }
    Ok(out)
}

/// Builds Fig 4.
pub fn build(ctx: &mut FigureContext) -> Result<Figure, FigureError> {
    let scene = ctx.scene();
    let full = pre_indent_peaks(ctx, &scene, "full")?;
    let mut mf_scene = scene.clone();
    mf_scene.channels.model = ChannelModel::MeanField;
    let mf = pre_indent_peaks(ctx, &mf_scene, "mean-field")?;
    let d = full.relative_um.clone();
    let total: Vec<f64> = d.iter().map(|x| x + 5.0).collect();
    let lib = ctx.library(&scene.mechanics, "stiff worm")?;
    let mut profiles = Vec::new();
    for (c, (label, from, to)) in [
        ("pre-indented 5 → 8 µm", 5.0, 8.0),
        ("standard 0 → 3 µm", 0.0, 3.0),
    ]
    .into_iter()
    .enumerate()
    {
        let (y, a) = inner_profile(&lib, depth_index(&lib, from));
        let (_, b) = inner_profile(&lib, depth_index(&lib, to));
        let dz: Vec<f64> = a.iter().zip(&b).map(|(a, b)| b - a).collect();
        let (y, dz): (Vec<f64>, Vec<f64>) = y
            .iter()
            .zip(&dz)
            .filter(|(y, _)| **y <= PROFILE_HALF_WIDTH_UM)
            .map(|(a, b)| (*a, *b))
            .unzip();
        profiles.push(Series::new(label, y, dz, Mark::Line, [4, 1][c]));
    }
    let above = full
        .pre_on_pa
        .iter()
        .zip(&full.std_on_pa)
        .filter(|(p, s)| p > s)
        .count();
    let off_ratio = full
        .pre_off_pa
        .iter()
        .zip(&full.std_off_pa)
        .map(|(p, s)| p / s.max(1e-12))
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), r| {
            (lo.min(r), hi.max(r))
        });
    // Half width of |Δz| (where it falls to half its value under the bead).
    let half_width = |s: &Series| -> f64 {
        let u0 = s.y.first().copied().unwrap_or(0.0).abs();
        s.x.iter()
            .zip(&s.y)
            .find(|(_, z)| z.abs() <= 0.5 * u0)
            .map_or(f64::NAN, |(y, _)| *y)
    };
    let (hw_pre, hw_std) = (half_width(&profiles[0]), half_width(&profiles[1]));
    let fmt = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.1}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let checks = vec![
        Check {
            name: "Fig 4D: pre-indented on-current above the matched step (Δ = 1–5 µm)".into(),
            reference: "Fig 4D (stronger response for pre-indented stimuli)".into(),
            tolerance: "all 5 relative steps".into(),
            measured: format!(
                "{above}/5; pre {} pA, standard {} pA",
                fmt(&full.pre_on_pa),
                fmt(&full.std_on_pa)
            ),
            passed: above == full.pre_on_pa.len() && above > 0,
        },
        Check {
            name: "Fig 4E: Δz of the relative step wider when pre-indented (Δ = 3 µm)".into(),
            reference: "Fig 4E".into(),
            tolerance: "half width larger".into(),
            measured: format!("half width {hw_pre:.1} µm vs {hw_std:.1} µm"),
            passed: hw_pre > hw_std,
        },
    ];
    let caption = format!(
        "Paper Fig 4 shows that a step from a 5 µm pre-indentation evokes a larger on-current than \
         the same relative step from rest (D), because the added deformation spreads wider along \
         the neuron (E); off-currents are alike (C), and the mean-field model of Eastwood et al. \
         2015 (dotted) misses the difference since it has no spatial integration. Here ({n} \
         realizations, preset {preset}): on-peaks pre-indented {pre} pA against standard {std} pA \
         ({above}/5 above); off-peak ratio pre/standard {lo:.2}–{hi:.2} (the shipped protocol's \
         off-step returns to the 5 µm pre-indentation, 5 + Δ → 5, where the paper's returns to \
         rest, so C compares different off-steps; identical off-steps, 10 → 0 µm after 0 → 5 → 10 \
         and after 0 → 10, give the same off-current: tests/channels); half width of Δz for a 3 µm \
         relative step {hw_pre:.1} µm pre-indented vs {hw_std:.1} µm from rest. Mean-field on-peaks: \
         pre {mfp} pA, standard {mfs} pA (the reconstruction in channels, not the paper's code).",
        n = ctx.options.realizations,
        preset = ctx.options.preset,
        pre = fmt(&full.pre_on_pa),
        std = fmt(&full.std_on_pa),
        lo = off_ratio.0,
        hi = off_ratio.1,
        mfp = fmt(&mf.pre_on_pa),
        mfs = fmt(&mf.std_on_pa),
    );
    let on_std_total = d.clone();
    Ok(Figure {
        id: "fig4",
        title: "Pre-indented against standard steps (Fig 4B–E)".into(),
        caption,
        panels: vec![
            Panel {
                title: "B  on-current against total displacement".into(),
                x_label: "total displacement (µm)".into(),
                y_label: "−I_on (pA)".into(),
                series: vec![
                    Series::new(
                        "standard",
                        on_std_total.clone(),
                        full.std_on_pa.clone(),
                        Mark::Points,
                        1,
                    ),
                    Series::new(
                        "pre-indented",
                        total.clone(),
                        full.pre_on_pa.clone(),
                        Mark::Points,
                        4,
                    ),
                    Series::new(
                        "MF standard",
                        on_std_total,
                        mf.std_on_pa.clone(),
                        Mark::Dashed,
                        1,
                    ),
                    Series::new(
                        "MF pre-indented",
                        total,
                        mf.pre_on_pa.clone(),
                        Mark::Dashed,
                        4,
                    ),
                ],
                ..Panel::default()
            },
            Panel {
                title: "C  off-current against relative displacement".into(),
                x_label: "relative displacement (µm)".into(),
                y_label: "−I_off (pA)".into(),
                series: vec![
                    Series::new(
                        "standard",
                        d.clone(),
                        full.std_off_pa.clone(),
                        Mark::Points,
                        1,
                    ),
                    Series::new(
                        "pre-indented",
                        d.clone(),
                        full.pre_off_pa.clone(),
                        Mark::Points,
                        4,
                    ),
                ],
                ..Panel::default()
            },
            Panel {
                title: "D  on-current against relative displacement".into(),
                x_label: "relative displacement (µm)".into(),
                y_label: "−I_on (pA)".into(),
                series: vec![
                    Series::new(
                        "standard",
                        d.clone(),
                        full.std_on_pa.clone(),
                        Mark::Points,
                        1,
                    ),
                    Series::new(
                        "pre-indented",
                        d.clone(),
                        full.pre_on_pa.clone(),
                        Mark::Points,
                        4,
                    ),
                    Series::new(
                        "MF standard",
                        d.clone(),
                        mf.std_on_pa.clone(),
                        Mark::Dashed,
                        1,
                    ),
                    Series::new("MF pre-indented", d, mf.pre_on_pa.clone(), Mark::Dashed, 4),
                ],
                ..Panel::default()
            },
            Panel {
                title: "E  change of profile, Δ = 3 µm".into(),
                x_label: "y (µm)".into(),
                y_label: "Δz (µm)".into(),
                series: profiles,
                ..Panel::default()
            },
        ],
        columns: 2,
        checks,
    })
}
