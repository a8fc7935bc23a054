//! Fig 9A, D–G: symmetric against directional channels — the mean step response, the
//! coefficient of variation against the stimulus, the conducting fraction against the
//! distance to the bead, the on-peak as the bead slides off the neuron's end, and single
//! populations stimulated near the end (on/off asymmetry).
//!
//! The directional model is Eq 13 (G = g0 − g2 x·v, v isotropic per channel) with the
//! scene's g2; everything else (i_o, positions, filaments) is shared with the symmetric
//! model. Panels B–C (fit errors against the Fig 3 data) need the recordings and are not
//! drawn.

use super::fig3::{window_peak, window_peak_of};
use super::fig7::step_stimulus;
use super::stats::{DECIDED_SE, Paired, mean_trace, peaks_in, realization_currents};
use super::{Check, Figure, FigureContext, FigureError, Mark, Panel, Series};
use crate::predict::{Prediction, Predictor};
use crate::scene::{ChannelModel, Scene};

/// Depth of the step of panels A, E–G, µm.
pub const STEP_DEPTH_UM: f64 = 8.0;
/// Step depths of panel D, µm.
pub const CV_DEPTHS_UM: [f64; 5] = [2.0, 4.0, 6.0, 8.0, 10.0];
/// Bead positions of panel F, µm from the neuron's posterior end (the cell body);
/// negative: beyond the end, over the insensitive middle of the body.
pub const BEAD_POSITIONS_UM: [f64; 9] = [-40.0, -20.0, -10.0, 0.0, 10.0, 20.0, 40.0, 60.0, 100.0];
/// Bead position of panel G, µm (few channels stimulated).
pub const FEW_CHANNELS_POSITION_UM: f64 = -10.0;
/// Single populations of panel G's asymmetry statistic (at least; the run's realizations if more):
/// enough that the paired comparison between the models is decided.
pub const SINGLE_POPULATIONS: u64 = 64;

const MODELS: [(ChannelModel, &str, usize); 2] = [
    (ChannelModel::Symmetric, "symmetric", 0),
    (ChannelModel::Directional, "directional", 2),
];

fn with_model(scene: &Scene, model: ChannelModel) -> Scene {
    let mut s = scene.clone();
    s.channels.model = model;
    s
}

/// Index of the extreme of I − I_base in the window [`from_ms`, `to_ms`) and that value.
fn peak_index(p: &Prediction, from_ms: f64, to_ms: f64) -> (usize, f64, f64) {
    let per_ms = p.sample_rate_hz * 1e-3;
    let n = p.current_mean_pa.len();
    let idx = |ms: f64| ((ms * per_ms).round().max(0.0) as usize).min(n);
    let (a, b, b0) = (idx(from_ms), idx(to_ms), idx(from_ms - 5.0));
    let base = p.current_mean_pa[b0..a].iter().sum::<f64>() / (a - b0).max(1) as f64;
    let mut best = (a, 0.0f64);
    for k in a..b {
        let d = p.current_mean_pa[k] - base;
        if d.abs() > best.1.abs() {
            best = (k, d);
        }
    }
    (best.0, best.1, base)
}

/// Coefficient of variation of the current at the on-peak of a step to `depth_um`: the
/// channel-noise SD within a realization (what repetitions of the stimulus on one worm
/// scatter by) over the peak's size, for `model`.
pub fn peak_cv(
    ctx: &mut FigureContext,
    model: ChannelModel,
    depth_um: f64,
) -> Result<f64, FigureError> {
    let scene = with_model(&ctx.scene(), model);
    let w = step_stimulus(&scene, depth_um)?;
    let p = ctx.predict_with(
        &scene,
        &w,
        10_000.0,
        &format!("fig9 {model:?} CV, {depth_um} µm"),
        None,
        true,
    )?;
    let (k, peak, _) = peak_index(&p, 100.0, 400.0);
    let sd = p
        .channel_noise_sd_pa
        .as_ref()
        .map(|v| v[k])
        .unwrap_or(f64::NAN);
    Ok(sd / peak.abs().max(1e-12))
}

/// On- and off-peak (inward positive, pA) of an [`STEP_DEPTH_UM`] step with the bead
/// `position_um` from the neuron's posterior end, for `model`, with `realizations` and
/// `seed` overrides.
pub fn on_off_at(
    ctx: &mut FigureContext,
    model: ChannelModel,
    position_um: f64,
    realizations: Option<usize>,
    seed: Option<u64>,
) -> Result<(f64, f64, Prediction), FigureError> {
    let mut scene = with_model(&ctx.scene(), model);
    scene.neuron.cell_body_offset_um = position_um;
    if let Some(s) = seed {
        scene.channels.seed = s;
    }
    let w = step_stimulus(&scene, STEP_DEPTH_UM)?;
    let p = ctx.predict_with(
        &scene,
        &w,
        10_000.0,
        &format!("fig9 {model:?} bead at {position_um} µm"),
        realizations,
        false,
    )?;
    let on = window_peak(&p, 100.0, 400.0);
    let off = window_peak(&p, 400.0, 600.0);
    Ok((on, off, p))
}

/// Mean conducting fraction of the channels against their distance from the bead's axis
/// (bins of `bin_um` out to `max_um`) at the on-peak of an [`STEP_DEPTH_UM`] step, for
/// `model`: (bin centres, fractions).
pub fn recruitment(
    ctx: &mut FigureContext,
    model: ChannelModel,
    peak_sample: usize,
    bin_um: f64,
    max_um: f64,
) -> Result<(Vec<f64>, Vec<f64>), FigureError> {
    let scene = with_model(&ctx.scene(), model);
    let lib = ctx.library(&scene.mechanics, "stiff worm")?;
    let w = step_stimulus(&scene, STEP_DEPTH_UM)?;
    ctx.say(&format!("fig9 {model:?} recruitment"));
    let opts = ctx.predict_options(&lib, None, false);
    let mut pr =
        Predictor::new(&scene, lib, 10_000.0, opts).map_err(|source| FigureError::Predict {
            what: format!("fig9 {model:?} recruitment"),
            source,
        })?;
    pr.push(&w[..(peak_sample + 1).min(w.len())]);
    let bins = (2.0 * max_um / bin_um).round() as usize;
    let prof = pr.recruitment_profile(-max_um, max_um, bins);
    // Fold ±y into distance.
    let half = bins / 2;
    let mut x = Vec::new();
    let mut y = Vec::new();
    for k in 0..half {
        x.push((k as f64 + 0.5) * bin_um);
        y.push(0.5 * (prof[half + k] + prof[half - 1 - k]));
    }
    Ok((x, y))
}

fn listed(v: &[f64], digits: usize) -> String {
    v.iter()
        .map(|x| format!("{x:.digits$}"))
        .collect::<Vec<_>>()
        .join(" / ")
}

/// Builds Fig 9.
pub fn build(ctx: &mut FigureContext) -> Result<Figure, FigureError> {
    let base = ctx.scene();
    let w = step_stimulus(&base, STEP_DEPTH_UM)?;
    // A: mean response.
    let mut a = Vec::new();
    let mut on_a = [0.0; 2];
    let mut off_a = [0.0; 2];
    let mut peak_k = [0usize; 2];
    let mut a_real = Vec::new();
    for (m, (model, name, color)) in MODELS.iter().enumerate() {
        let scene = with_model(&base, *model);
        let c = realization_currents(
            ctx,
            &scene,
            &w,
            10_000.0,
            None,
            &format!("fig9 {name} step"),
        )?;
        a_real.push(peaks_in(&c, 10_000.0, 100.0, 400.0));
        let p = ctx.predict(&scene, &w, 10_000.0, &format!("fig9 {name} step"))?;
        on_a[m] = window_peak(&p, 100.0, 400.0);
        off_a[m] = window_peak(&p, 400.0, 600.0);
        peak_k[m] = peak_index(&p, 100.0, 400.0).0;
        let (t, i): (Vec<f64>, Vec<f64>) = p
            .t_ms
            .iter()
            .zip(&p.current_mean_pa)
            .step_by(5)
            .map(|(&t, &i)| (t, i))
            .unzip();
        a.push(Series::new(*name, t, i, Mark::Line, *color));
    }
    // D: CV against the stimulus.
    let mut d = Vec::new();
    let mut cvs = Vec::new();
    for (model, name, color) in MODELS {
        let mut cv = Vec::new();
        for &depth in &CV_DEPTHS_UM {
            cv.push(peak_cv(ctx, model, depth)?);
        }
        d.push(Series::new(
            name,
            CV_DEPTHS_UM.to_vec(),
            cv.clone(),
            Mark::Line,
            color,
        ));
        cvs.push(cv);
    }
    // E: conducting fraction against distance.
    let mut e = Vec::new();
    let mut reach = Vec::new();
    for (m, (model, name, color)) in MODELS.iter().enumerate() {
        let (x, y) = recruitment(ctx, *model, peak_k[m], 2.0, 60.0)?;
        let rest = y.last().copied().unwrap_or(0.0);
        let top = y.iter().copied().fold(0.0f64, f64::max);
        // Distance where the fraction falls to halfway between its top and rest.
        let half = x
            .iter()
            .zip(&y)
            .rev()
            .find(|(_, f)| **f - rest >= 0.5 * (top - rest))
            .map(|(x, _)| *x)
            .unwrap_or(0.0);
        reach.push(half);
        e.push(Series::new(*name, x, y, Mark::Line, *color));
    }
    // F and G: the bead slides along the neuron. Every realization is its own population
    // (positions, angles, filaments), so one ensemble gives F's mean on-peak and G's
    // spread of single populations' on/off differences, ⟨(I_on − I_off)²⟩^½ (the paper's
    // measure), from the same runs.
    let mut f = Vec::new();
    let mut f_peaks = Vec::new();
    let mut g_rms = Vec::new();
    let mut rms = vec![Vec::new(); 2];
    // Per model, the squared on/off differences of each population at the few-channel
    // position (for the paired comparison between the models).
    let mut few_sq: Vec<Vec<f64>> = vec![Vec::new(); 2];
    let n_pop = ctx.options.realizations.max(SINGLE_POPULATIONS as usize);
    for (m, (model, name, color)) in MODELS.iter().enumerate() {
        let mut v = Vec::new();
        for &s in &BEAD_POSITIONS_UM {
            let mut scene = with_model(&base, *model);
            scene.neuron.cell_body_offset_um = s;
            let c = realization_currents(
                ctx,
                &scene,
                &w,
                10_000.0,
                Some(n_pop),
                &format!("fig9 {name} bead at {s} µm"),
            )?;
            v.push(window_peak_of(&mean_trace(&c), 10_000.0, 100.0, 400.0));
            let on = peaks_in(&c, 10_000.0, 100.0, 400.0);
            let off = peaks_in(&c, 10_000.0, 400.0, 600.0);
            let sq: Vec<f64> = on
                .iter()
                .zip(&off)
                .map(|(a, b)| (a - b) * (a - b))
                .collect();
            rms[m].push((sq.iter().sum::<f64>() / sq.len().max(1) as f64).sqrt());
            if s == FEW_CHANNELS_POSITION_UM {
                few_sq[m] = sq;
            }
        }
        f.push(Series::new(
            *name,
            BEAD_POSITIONS_UM.to_vec(),
            v.clone(),
            Mark::Line,
            *color,
        ));
        g_rms.push(Series::new(
            *name,
            BEAD_POSITIONS_UM.to_vec(),
            rms[m].clone(),
            Mark::Line,
            *color,
        ));
        f_peaks.push(v);
    }
    let few_k = BEAD_POSITIONS_UM
        .iter()
        .position(|&s| s == FEW_CHANNELS_POSITION_UM)
        .unwrap_or(0);
    let few_diff = Paired::of(&few_sq[1], &few_sq[0]);
    // G's traces: one population (realization 1 of seed 1) per model.
    let mut g = Vec::new();
    for (model, name, color) in MODELS.iter() {
        let (_, _, p) = on_off_at(ctx, *model, FEW_CHANNELS_POSITION_UM, Some(1), Some(1))?;
        let (t, i): (Vec<f64>, Vec<f64>) = p
            .t_ms
            .iter()
            .zip(&p.current_mean_pa)
            .step_by(5)
            .map(|(&t, &i)| (t, i))
            .unzip();
        g.push(Series::new(
            format!("{name} (one population)"),
            t,
            i,
            Mark::Line,
            *color,
        ));
    }
    let a_diff = Paired::of(&a_real[1], &a_real[0]);
    let stim_t: Vec<f64> = (0..w.len()).map(|i| i as f64 / 10.0).collect();
    let stimulus = |title: &str| Panel {
        title: title.into(),
        x_label: "t (ms)".into(),
        y_label: "w₀ (µm)".into(),
        series: vec![Series::new("", stim_t.clone(), w.clone(), Mark::Line, 0)],
        ..Panel::default()
    };
    let checks = vec![
        Check {
            name: format!(
                "Fig 9A: directional mean on-peak below symmetric ({STEP_DEPTH_UM} µm step, same i_o)"
            ),
            reference: "Fig 9A (Eq 13 underestimates the mean current)".into(),
            tolerance: format!(
                "directional < symmetric, paired over the same populations beyond {DECIDED_SE} SE"
            ),
            measured: format!(
                "symmetric {:.1} pA, directional {:.1} pA; paired directional − symmetric {} pA \
                 (z {:.1})",
                on_a[0],
                on_a[1],
                a_diff.text(2),
                a_diff.z()
            ),
            passed: a_diff.negative(),
        },
        Check {
            name: "Fig 9D: CV of the on-peak larger for directional channels (2–10 µm)".into(),
            reference: "Fig 9D (fewer active channels, more noise)".into(),
            tolerance: "directional > symmetric at every depth".into(),
            measured: format!(
                "symmetric {}, directional {}",
                listed(&cvs[0], 3),
                listed(&cvs[1], 3)
            ),
            passed: cvs[0].iter().zip(&cvs[1]).all(|(s, d)| d > s),
        },
        Check {
            name: format!(
                "Fig 9G: on/off asymmetry ⟨(I_on − I_off)²⟩^½ of single populations, bead \
                 {FEW_CHANNELS_POSITION_UM} µm from the end"
            ),
            reference: "Fig 9G (the standard deviation ⟨(I_on − I_off)²⟩^½ between the peak \
                        responses at onset and offset, averaged over the distributions of the \
                        channels; larger for directional channels when few are stimulated)"
                .into(),
            tolerance: format!(
                "directional above symmetric: the paired difference of (I_on − I_off)² over \
                 the same {n_pop} populations beyond {DECIDED_SE} SE"
            ),
            measured: format!(
                "symmetric {:.2} pA, directional {:.2} pA; paired difference of the squares \
                 {} pA² (z {:.1})",
                rms[0][few_k],
                rms[1][few_k],
                few_diff.text(2),
                few_diff.z()
            ),
            passed: few_diff.positive(),
        },
    ];
    let caption = format!(
        "Paper Fig 9 compares symmetric channels (Eq 8) with directional ones (Eq 13, preferred \
         directions isotropic): for the same i_o the directional model gives a smaller mean \
         current (A); its CV over repeated stimuli is larger (D), since fewer channels are \
         active; E shows how far from the bead channels feel the indentation, F the current as \
         the bead slides off the neuron's end, and G that single populations of directional \
         channels are more asymmetric between on and off when few channels are stimulated. B–C \
         (errors of fits to the Fig 3 recordings) are not drawn. Here (preset {preset}, {n} \
         realizations, an {STEP_DEPTH_UM} µm step, g1 = {g1}, g2 = {g2}): on/off peaks symmetric \
         {s_on:.1}/{s_off:.1} pA, directional {d_on:.1}/{d_off:.1} pA; CV at the on-peak \
         ({cvd} µm) symmetric {cv0}, directional {cv1} (channel noise within a realization over \
         the peak); the conducting fraction falls halfway to rest at {r0:.0} µm (symmetric) and \
         {r1:.0} µm (directional) from the bead's axis; on-peak with the bead at {pos} µm from \
         the neuron's end: symmetric {f0} pA, directional {f1} pA; with the bead \
         {FEW_CHANNELS_POSITION_UM} µm beyond the end, ⟨(I_on − I_off)²⟩^½ over {n_pop} \
         single populations is {a0:.2} pA (symmetric) and {a1:.2} pA (directional); against \
         the bead's position ({pos} µm) it is symmetric {q0} pA, directional {q1} pA. G plots \
         one population's current. The fast preset keeps the point (the comparison \
         shares one library).",
        preset = ctx.options.preset,
        n = ctx.options.realizations,
        g1 = base.channels.g1,
        g2 = base.channels.g2,
        s_on = on_a[0],
        s_off = off_a[0],
        d_on = on_a[1],
        d_off = off_a[1],
        cvd = listed(&CV_DEPTHS_UM, 0),
        cv0 = listed(&cvs[0], 3),
        cv1 = listed(&cvs[1], 3),
        r0 = reach[0],
        r1 = reach[1],
        pos = listed(&BEAD_POSITIONS_UM, 0),
        f0 = listed(&f_peaks[0], 1),
        f1 = listed(&f_peaks[1], 1),
        a0 = rms[0][few_k],
        a1 = rms[1][few_k],
        q0 = listed(&rms[0], 2),
        q1 = listed(&rms[1], 2),
    );
    Ok(Figure {
        id: "fig9",
        attachments: Vec::new(),
        title: "Symmetric against directional channels (Fig 9A, D–G)".into(),
        caption,
        panels: vec![
            Panel {
                title: format!("A  mean current, {STEP_DEPTH_UM} µm step"),
                x_label: "t (ms)".into(),
                y_label: "I (pA)".into(),
                series: a,
                ..Panel::default()
            },
            Panel {
                title: format!(
                    "G  one population, bead {FEW_CHANNELS_POSITION_UM} µm beyond the end"
                ),
                x_label: "t (ms)".into(),
                y_label: "I (pA)".into(),
                series: g,
                ..Panel::default()
            },
            Panel {
                title: "D  CV of the on-peak".into(),
                x_label: "w₀ (µm)".into(),
                y_label: "CV".into(),
                series: d,
                ..Panel::default()
            },
            Panel {
                title: "E  conducting fraction at the on-peak".into(),
                x_label: "distance from the bead's axis (µm)".into(),
                y_label: "P_o + (i_s/i_o) P_s".into(),
                series: e,
                ..Panel::default()
            },
            stimulus("A  stimulus"),
            stimulus("G  stimulus"),
            Panel {
                title: "F  on-peak against bead position".into(),
                x_label: "bead from the neuron's end (µm)".into(),
                y_label: "I_peak (pA)".into(),
                series: f,
                ..Panel::default()
            },
            Panel {
                title: "G  on/off asymmetry of single populations".into(),
                x_label: "bead from the neuron's end (µm)".into(),
                y_label: "⟨(I_on − I_off)²⟩^½ (pA)".into(),
                series: g_rms,
                ..Panel::default()
            },
        ],
        columns: 4,
        checks,
    })
}
