//! Fig 4B–E: pre-indented against standard steps — on and off currents against total and
//! relative displacement (full model, and the mean-field model beside it), and the change
//! of the deformation profile that explains the difference.

use super::fig2::{PROFILE_HALF_WIDTH_UM, depth_index, inner_profile};
use super::fig3::window_peak_of;
use super::stats::{DECIDED_SE, Paired, mean_trace, peaks_in, realization_currents};
use super::{Check, Figure, FigureContext, FigureError, Mark, Panel, Series};
use crate::scene::{ChannelModel, Scene};

/// On- and off-peaks (inward, pA) of the relative steps Δ = 1..5 µm, pre-indented by 5 µm
/// and from rest, for one channel model, with the paired differences over the same
/// populations ([`Paired`]: realization k of every stimulus is the same worm).
#[derive(Debug, Clone, PartialEq)]
pub struct PreIndentPeaks {
    /// Relative displacements Δ, µm.
    pub relative_um: Vec<f64>,
    /// On-peaks of the mean current of the pre-indented steps (5 → 5 + Δ).
    pub pre_on_pa: Vec<f64>,
    /// On-peaks of the mean current of the matched steps from rest (0 → Δ).
    pub std_on_pa: Vec<f64>,
    /// Per-realization on-peaks, pre-indented minus matched, one per Δ.
    pub on_diff: Vec<Paired>,
    /// Off-peaks of the pre-indented steps, whose off-step goes from 5 + Δ to rest
    /// (`pre_indent_to_rest.toml`).
    pub pre_off_pa: Vec<f64>,
    /// Off-peaks of the standard steps to the same total depth 5 + Δ, back to rest after
    /// the same 300 ms hold (`steps_1_to_10um.toml`): the identical off-step.
    pub std_off_pa: Vec<f64>,
    /// On-peaks of those standard steps to 5 + Δ (panel B's standard points beyond 5 µm).
    pub std_total_on_pa: Vec<f64>,
    /// Per-realization off-peaks, pre-indented minus standard, one per Δ.
    pub off_diff: Vec<Paired>,
}

/// Predicts the protocol families for `scene` and collects their peaks: the pre-indented
/// steps that return to rest (`pre_indent_to_rest`: pre-step at 100 ms, on at 600 ms,
/// off to rest at 900 ms), the matched steps from rest (`no_pre_indent_steps`: on at 600
/// ms) and the standard steps to the same total depths (`steps_1_to_10um`: on at 100 ms,
/// off to rest at 400 ms). Every realization's current is kept, so each comparison is
/// paired over the same populations.
pub fn pre_indent_peaks(
    ctx: &mut FigureContext,
    scene: &Scene,
    tag: &str,
) -> Result<PreIndentPeaks, FigureError> {
    let (pre, rate) = ctx.sweeps(scene, "pre_indent_to_rest.toml")?;
    let (matched, rate_m) = ctx.sweeps(scene, "no_pre_indent_steps.toml")?;
    let (steps, rate_s) = ctx.sweeps(scene, "steps_1_to_10um.toml")?;
    let mut out = PreIndentPeaks {
        relative_um: Vec::new(),
        pre_on_pa: Vec::new(),
        std_on_pa: Vec::new(),
        on_diff: Vec::new(),
        pre_off_pa: Vec::new(),
        std_off_pa: Vec::new(),
        std_total_on_pa: Vec::new(),
        off_diff: Vec::new(),
    };
    for (k, (wp, wm)) in pre.iter().zip(&matched).enumerate() {
        let d = k as f64 + 1.0;
        // steps_1_to_10um's sweep j steps to j + 1 µm: 5 + Δ is sweep 4 + Δ.
        let ws = steps.get(k + 5).ok_or_else(|| FigureError::Protocol {
            name: "steps_1_to_10um.toml".into(),
            message: format!("no sweep to {} µm", d + 5.0),
        })?;
        let p = realization_currents(
            ctx,
            scene,
            wp,
            rate,
            None,
            &format!("fig4 {tag} pre-indented Δ = {d} µm"),
        )?;
        let m = realization_currents(
            ctx,
            scene,
            wm,
            rate_m,
            None,
            &format!("fig4 {tag} standard Δ = {d} µm"),
        )?;
        let s = realization_currents(
            ctx,
            scene,
            ws,
            rate_s,
            None,
            &format!("fig4 {tag} standard to {} µm", d + 5.0),
        )?;
        let (pm, mm, sm) = (mean_trace(&p), mean_trace(&m), mean_trace(&s));
        out.relative_um.push(d);
        out.pre_on_pa.push(window_peak_of(&pm, rate, 600.0, 900.0));
        out.std_on_pa
            .push(window_peak_of(&mm, rate_m, 600.0, 900.0));
        out.on_diff.push(Paired::of(
            &peaks_in(&p, rate, 600.0, 900.0),
            &peaks_in(&m, rate_m, 600.0, 900.0),
        ));
        out.pre_off_pa
            .push(window_peak_of(&pm, rate, 900.0, 1400.0));
        out.std_off_pa
            .push(window_peak_of(&sm, rate_s, 400.0, 600.0));
        out.std_total_on_pa
            .push(window_peak_of(&sm, rate_s, 100.0, 400.0));
        out.off_diff.push(Paired::of(
            &peaks_in(&p, rate, 900.0, 1400.0),
            &peaks_in(&s, rate_s, 400.0, 600.0),
        ));
    }
    Ok(out)
}

/// Largest relative off-peak difference |pre − std| / std over the relative steps.
pub fn off_mismatch(p: &PreIndentPeaks) -> f64 {
    p.pre_off_pa
        .iter()
        .zip(&p.std_off_pa)
        .map(|(a, b)| (a - b).abs() / b.abs().max(1e-12))
        .fold(0.0, f64::max)
}

/// Tolerance of Fig 4C: the off-peaks of the identical off-steps agree within this
/// fraction (the paper's "statistically indistinguishable"; the model, with adaptation
/// complete after 300 ms, gives the same current to well below it).
pub const OFF_TOLERANCE: f64 = 0.02;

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
    // D: decided only where the paired difference lies beyond DECIDED_SE standard errors.
    let above = full.on_diff.iter().filter(|p| p.positive()).count();
    let diffs = |v: &[Paired]| {
        v.iter()
            .map(|p| format!("{} (z {:.1})", p.text(2), p.z()))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let off_worst = off_mismatch(&full);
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
    let n_real = ctx.options.realizations;
    let checks = vec![
        Check {
            name: "Fig 4C: off-currents of identical off-steps (5 + Δ → 0 µm, pre-indented and \
                   standard, Δ = 1–5 µm)"
                .into(),
            reference: "Fig 4C caption: \"Off-currents are statistically indistinguishable, as \
                        expected since off-steps are identical and adaptation erased the memory \
                        of the pre-step\""
                .into(),
            tolerance: format!(
                "|pre − standard| / standard ≤ {:.0} % at every Δ",
                OFF_TOLERANCE * 100.0
            ),
            measured: format!(
                "largest {:.2} %; pre {} pA, standard {} pA; paired pre − standard {} pA",
                off_worst * 100.0,
                fmt(&full.pre_off_pa),
                fmt(&full.std_off_pa),
                diffs(&full.off_diff)
            ),
            passed: off_worst <= OFF_TOLERANCE,
        },
        Check {
            name: "Fig 4D: pre-indented on-current above the matched step (Δ = 1–5 µm)".into(),
            reference: "Fig 4D (stronger response for pre-indented stimuli)".into(),
            tolerance: format!(
                "all 5 relative steps, each paired difference over the {n_real} realizations \
                 beyond {DECIDED_SE} standard errors"
            ),
            measured: format!(
                "{above}/5 decided; pre {} pA, standard {} pA (peaks of the mean); paired pre − \
                 standard {} pA",
                fmt(&full.pre_on_pa),
                fmt(&full.std_on_pa),
                diffs(&full.on_diff)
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
         the neuron (E); off-currents of the identical off-steps are alike (C), and the mean-field \
         model of Eastwood et al. 2015 (dashed) misses the difference since it has no spatial \
         integration. Here ({n} realizations, preset {preset}; pre-indented: 0 → 5 µm at 100 ms, \
         → 5 + Δ at 600 ms, → 0 at 900 ms): on-peaks pre-indented {pre} pA against standard {std} \
         pA, {above}/5 decided above (paired differences over the same populations, mean ± SE: \
         {on_d} pA). C: the pre-indented off-step 5 + Δ → 0 against the standard step to the same \
         total depth 5 + Δ µm, each after 300 ms at that depth: off-peaks {pre_off} against \
         {std_off} pA, at most {off_worst:.2} % apart (paired {off_d} pA): adaptation leaves no \
         memory of the pre-step. Half width of Δz for a 3 µm relative step {hw_pre:.1} µm \
         pre-indented vs {hw_std:.1} µm from rest. Mean-field on-peaks: pre {mfp} pA, standard \
         {mfs} pA (the reconstruction in channels, not the paper's code). B's standard points \
         beyond 5 µm are the steps to 6–10 µm from rest: {std_tot} pA.",
        n = n_real,
        preset = ctx.options.preset,
        pre = fmt(&full.pre_on_pa),
        std = fmt(&full.std_on_pa),
        on_d = diffs(&full.on_diff),
        pre_off = fmt(&full.pre_off_pa),
        std_off = fmt(&full.std_off_pa),
        off_worst = off_worst * 100.0,
        off_d = diffs(&full.off_diff),
        mfp = fmt(&mf.pre_on_pa),
        mfs = fmt(&mf.std_on_pa),
        std_tot = fmt(&full.std_total_on_pa),
    );
    let on_std_total: Vec<f64> = d.iter().chain(total.iter()).copied().collect();
    let std_total_on: Vec<f64> = full
        .std_on_pa
        .iter()
        .chain(&full.std_total_on_pa)
        .copied()
        .collect();
    Ok(Figure {
        id: "fig4",
        attachments: Vec::new(),
        title: "Pre-indented against standard steps (Fig 4B–E)".into(),
        caption,
        panels: vec![
            Panel {
                title: "B  on-current against total displacement".into(),
                x_label: "total displacement (µm)".into(),
                y_label: "−I_on (pA)".into(),
                series: vec![
                    Series::new("standard", on_std_total, std_total_on, Mark::Points, 1),
                    Series::new(
                        "pre-indented",
                        total.clone(),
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
                    Series::new(
                        "MF pre-indented",
                        total.clone(),
                        mf.pre_on_pa.clone(),
                        Mark::Dashed,
                        4,
                    ),
                ],
                ..Panel::default()
            },
            Panel {
                title: "C  off-current, off-step 5 + Δ → 0 µm".into(),
                x_label: "total displacement before the off-step (µm)".into(),
                y_label: "−I_off (pA)".into(),
                series: vec![
                    Series::new(
                        "standard",
                        total.clone(),
                        full.std_off_pa.clone(),
                        Mark::Points,
                        1,
                    ),
                    Series::new(
                        "pre-indented",
                        total.clone(),
                        full.pre_off_pa.clone(),
                        Mark::Line,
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
