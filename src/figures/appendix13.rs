//! Appendix 13 figure 1: the on-peak current and its decay time against the filament's
//! relaxation time τ = γ/k, for a step of fixed depth (all other parameters fixed).

use super::fig3::window_peak;
use super::fig7::step_stimulus;
use super::{Check, Figure, FigureContext, FigureError, Mark, Panel, Series};
use crate::predict::Prediction;

/// Relaxation times of the figure, ms (the published mean is 1.4 ms).
pub const TAU_MS: [f64; 6] = [0.35, 0.7, 1.4, 2.8, 5.6, 11.2];

/// Depth of the step, µm.
pub const STEP_DEPTH_UM: f64 = 8.0;

/// Time from the on-peak of the mean current in [`from_ms`, `to_ms`) until it has decayed
/// to half of the peak (relative to the baseline of the 5 ms before `from_ms`), ms,
/// linearly interpolated between samples. `None` when it does not decay to half in the
/// window.
pub fn half_decay_ms(p: &Prediction, from_ms: f64, to_ms: f64) -> Option<f64> {
    let per_ms = p.sample_rate_hz * 1e-3;
    let n = p.current_mean_pa.len();
    let idx = |ms: f64| ((ms * per_ms).round().max(0.0) as usize).min(n);
    let (a, b) = (idx(from_ms), idx(to_ms));
    let base_from = idx(from_ms - 5.0);
    if a <= base_from || b <= a + 1 {
        return None;
    }
    let base = p.current_mean_pa[base_from..a].iter().sum::<f64>() / (a - base_from) as f64;
    let rel: Vec<f64> = p.current_mean_pa[a..b].iter().map(|i| i - base).collect();
    let (k_peak, peak) = rel
        .iter()
        .copied()
        .enumerate()
        .fold(
            (0, 0.0f64),
            |m, (k, v)| if v.abs() > m.1.abs() { (k, v) } else { m },
        );
    if peak == 0.0 {
        return None;
    }
    let half = 0.5 * peak.abs();
    for k in k_peak + 1..rel.len() {
        let (u, v) = (rel[k - 1].abs(), rel[k].abs());
        if v <= half {
            let f = if u > v { (u - half) / (u - v) } else { 0.0 };
            return Some((k - 1 - k_peak) as f64 / per_ms + f / per_ms);
        }
    }
    None
}

/// On-peak (inward, pA) and half-decay time (ms; NaN where it does not decay to half
/// within the held step) of a step to `depth_um` for each relaxation time of `taus_ms`.
pub fn peak_and_decay_vs_tau(
    ctx: &mut FigureContext,
    taus_ms: &[f64],
    depth_um: f64,
) -> Result<Vec<(f64, f64)>, FigureError> {
    let base = ctx.scene();
    let w = step_stimulus(&base, depth_um)?;
    let mut out = Vec::new();
    for &tau in taus_ms {
        let mut scene = base.clone();
        scene.channels.tau_ms = tau;
        let p = ctx.predict(&scene, &w, 10_000.0, &format!("app13 τ = {tau} ms"))?;
        let peak = window_peak(&p, 100.0, 400.0);
        let decay = half_decay_ms(&p, 100.0, 400.0).unwrap_or(f64::NAN);
        out.push((peak, decay));
    }
    Ok(out)
}

/// Builds Appendix 13 figure 1.
pub fn build(ctx: &mut FigureContext) -> Result<Figure, FigureError> {
    let res = peak_and_decay_vs_tau(ctx, &TAU_MS, STEP_DEPTH_UM)?;
    let peaks: Vec<f64> = res.iter().map(|r| r.0).collect();
    let decays: Vec<f64> = res.iter().map(|r| r.1).collect();
    let rising = |v: &[f64]| v.iter().all(|x| x.is_finite()) && v.windows(2).all(|q| q[1] > q[0]);
    let listed = |v: &[f64], digits: usize| {
        v.iter()
            .map(|x| format!("{x:.digits$}"))
            .collect::<Vec<_>>()
            .join(" / ")
    };
    let taus = listed(&TAU_MS, 2);
    let checks = vec![
        Check {
            name: format!(
                "App 13 fig 1A: on-peak of an {STEP_DEPTH_UM} µm step rises with τ ({taus} ms)"
            ),
            reference: "Appendix 13 figure 1A (peak increases with τ)".into(),
            tolerance: "monotone rise".into(),
            measured: format!("{} pA", listed(&peaks, 1)),
            passed: rising(&peaks),
        },
        Check {
            name: format!("App 13 fig 1B: half-decay time rises with τ ({taus} ms)"),
            reference: "Appendix 13 figure 1B (decay time increases with τ)".into(),
            tolerance: "monotone rise".into(),
            measured: format!("{} ms", listed(&decays, 1)),
            passed: rising(&decays),
        },
    ];
    let caption = format!(
        "Paper Appendix 13 figure 1 shows that both the peak current (A) and the decay time \
         (the time for the current to fall to half its peak, B) of the response to a step of \
         fixed amplitude increase with the relaxation time τ of the filament: filaments relax \
         more slowly, so the channels' stimulus lasts longer. Here (preset {preset}, {n} \
         realizations, a {STEP_DEPTH_UM} µm step held 300 ms, τ = {taus} ms, everything else the \
         default scene): on-peak {pk} pA; half-decay {dc} ms. The fast mesh preset is enough: \
         τ only enters the channels, and all points share one deformation library.",
        preset = ctx.options.preset,
        n = ctx.options.realizations,
        pk = listed(&peaks, 1),
        dc = listed(&decays, 1),
    );
    Ok(Figure {
        id: "app13",
        attachments: Vec::new(),
        title: "Peak current and decay time against τ (Appendix 13 figure 1)".into(),
        caption,
        panels: vec![
            Panel {
                title: "A  peak current".into(),
                x_label: "τ (ms)".into(),
                y_label: "I_peak (pA)".into(),
                series: vec![Series::new(
                    "model",
                    TAU_MS.to_vec(),
                    peaks,
                    Mark::Points,
                    0,
                )],
                log_x: true,
                ..Panel::default()
            },
            Panel {
                title: "B  decay time (to half the peak)".into(),
                x_label: "τ (ms)".into(),
                y_label: "t½ (ms)".into(),
                series: vec![Series::new(
                    "model",
                    TAU_MS.to_vec(),
                    decays,
                    Mark::Points,
                    0,
                )],
                log_x: true,
                ..Panel::default()
            },
        ],
        columns: 2,
        checks,
    })
}
