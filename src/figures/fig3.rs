//! Fig 3A–C: predicted responses to steps, ramps and sines; peak current against ramp
//! speed.

use super::{Check, Figure, FigureContext, FigureError, Mark, Panel, Series};
use crate::predict::Prediction;

/// Inward peak of the response in the window [`from_ms`, `to_ms`) of a prediction, pA
/// (positive for an inward current, negative for an outward one): the extreme of I − I_base, with I_base the mean
/// current over the 5 ms before `from_ms`. The windows come from the protocol's segment
/// times, so movements that the trace-based peak finder would merge (a pre-step and the
/// step from it) are kept apart.
pub fn window_peak(p: &Prediction, from_ms: f64, to_ms: f64) -> f64 {
    window_peak_of(&p.current_mean_pa, p.sample_rate_hz, from_ms, to_ms)
}

/// [`window_peak`] of one current trace, pA at `rate_hz`.
pub fn window_peak_of(current_pa: &[f64], rate_hz: f64, from_ms: f64, to_ms: f64) -> f64 {
    let per_ms = rate_hz * 1e-3;
    let n = current_pa.len();
    let idx = |ms: f64| ((ms * per_ms).round().max(0.0) as usize).min(n);
    let (a, b) = (idx(from_ms), idx(to_ms));
    let base_from = idx(from_ms - 5.0);
    let base = if a > base_from {
        current_pa[base_from..a].iter().sum::<f64>() / (a - base_from) as f64
    } else {
        current_pa.first().copied().unwrap_or(0.0)
    };
    let extreme = current_pa[a..b.max(a)]
        .iter()
        .map(|i| i - base)
        .fold(0.0f64, |m, d| if d.abs() > m.abs() { d } else { m });
    -extreme
}

/// Every k-th sample of a trace as (t_ms, value) series data.
fn decimate(t: &[f64], v: &[f64], k: usize) -> (Vec<f64>, Vec<f64>) {
    t.iter()
        .zip(v)
        .step_by(k.max(1))
        .map(|(&a, &b)| (a, b))
        .unzip()
}

/// Builds Fig 3.
pub fn build(ctx: &mut FigureContext) -> Result<Figure, FigureError> {
    let scene = ctx.scene();
    let (steps, rate) = ctx.sweeps(&scene, "steps_1_to_10um.toml")?;
    let mut step_series = Vec::new();
    let mut step_peaks = Vec::new();
    for (c, k) in [1usize, 3, 5, 7, 9].into_iter().enumerate() {
        let Some(w) = steps.get(k) else { continue };
        let p = ctx.predict(&scene, w, rate, &format!("fig3 step {} µm", k + 1))?;
        // steps_1_to_10um: on at 100 ms, off at 400 ms.
        step_peaks.push((k as f64 + 1.0, window_peak(&p, 100.0, 400.0)));
        let (t, i) = decimate(&p.t_ms, &p.current_mean_pa, 5);
        step_series.push(Series::new(
            format!("{} µm", k + 1),
            t,
            i,
            Mark::Line,
            c + 1,
        ));
    }
    let speeds = [106.0, 320.0, 1000.0, 3790.0];
    let (ramps, rate_r) = ctx.sweeps(&scene, "ramps_8um.toml")?;
    let mut ramp_series = Vec::new();
    let mut ramp_peaks = Vec::new();
    for (k, w) in ramps.iter().enumerate() {
        let speed = speeds.get(k).copied().unwrap_or(0.0);
        let p = ctx.predict(&scene, w, rate_r, &format!("fig3 ramp {speed} µm/s"))?;
        // ramps_8um: ramp in from 100 ms, hold 300 ms, then ramp out.
        let ramp_out_ms = 100.0 + 8.0 / speed * 1e3 + 300.0;
        ramp_peaks.push(window_peak(&p, 100.0, ramp_out_ms));
        if k == 0 || k + 1 == ramps.len() {
            let (t, i) = decimate(&p.t_ms, &p.current_mean_pa, 5);
            ramp_series.push(Series::new(
                format!("ramp {speed} µm/s"),
                t,
                i,
                Mark::Line,
                k + 1,
            ));
        }
    }
    let (sines, rate_s) = ctx.sweeps(&scene, "sines_5um_offset.toml")?;
    if let Some(w) = sines.get(1) {
        let p = ctx.predict(&scene, w, rate_s, "fig3 sine 100 Hz")?;
        let (t, i) = decimate(&p.t_ms, &p.current_mean_pa, 2);
        ramp_series.push(Series::new("sine 100 Hz about 5 µm", t, i, Mark::Line, 3));
    }
    let monotone_steps = step_peaks.windows(2).all(|q| q[1].1 >= q[0].1);
    let monotone_ramps = ramp_peaks.windows(2).all(|q| q[1] >= q[0]);
    let checks = vec![
        Check {
            name: "Fig 3A: on-peak grows with step size (2–10 µm)".into(),
            reference: "Fig 3A / Eastwood et al. 2015 (monotone, saturating)".into(),
            tolerance: "monotone".into(),
            measured: step_peaks
                .iter()
                .map(|(w, i)| format!("{w:.0} µm: {i:.1} pA"))
                .collect::<Vec<_>>()
                .join(", "),
            passed: monotone_steps,
        },
        Check {
            name: "Fig 3C: on-peak grows with ramp speed (8 µm)".into(),
            reference: "Fig 3C (peak rises with speed and saturates above ~1000 µm/s)".into(),
            tolerance: "monotone".into(),
            measured: speeds
                .iter()
                .zip(&ramp_peaks)
                .map(|(s, i)| format!("{s} µm/s: {i:.1} pA"))
                .collect::<Vec<_>>()
                .join(", "),
            passed: monotone_ramps,
        },
    ];
    let caption = format!(
        "Paper Fig 3 shows that the model follows recorded TRN currents: (A) fast on and off \
         transients to steps that adapt within tens of ms, (B) a smaller, slower response to ramps, \
         and (C) a peak current that rises with ramp speed and saturates, red points from Eastwood \
         et al. 2015/2019. Here: mean over {n} realizations (preset {preset}), the default stiff \
         worm and the shipped protocols through the rig's command filter. Step on-peaks: {sp}. Ramp \
         on-peaks: {rp}. The shape (on and off transients, adaptation, monotone rise with speed) is \
         the paper's; absolute amplitudes depend on the calibrated g0/g1 of the channel scene and the \
         recorded data are not overlaid (no published table of them is bundled).",
        n = ctx.options.realizations,
        preset = ctx.options.preset,
        sp = checks[0].measured,
        rp = checks[1].measured,
    );
    Ok(Figure {
        id: "fig3",
        title: "Responses to steps, ramps and sines (Fig 3A–C)".into(),
        caption,
        panels: vec![
            Panel {
                title: "A  step responses".into(),
                x_label: "t (ms)".into(),
                y_label: "I (pA)".into(),
                series: step_series,
                ..Panel::default()
            },
            Panel {
                title: "B  ramp and sine responses".into(),
                x_label: "t (ms)".into(),
                y_label: "I (pA)".into(),
                series: ramp_series,
                ..Panel::default()
            },
            Panel {
                title: "C  peak against ramp speed (8 µm)".into(),
                x_label: "speed (µm/s)".into(),
                y_label: "−I_peak (pA)".into(),
                series: vec![Series::new(
                    "model",
                    speeds.to_vec(),
                    ramp_peaks,
                    Mark::Points,
                    0,
                )],
                log_x: true,
                ..Panel::default()
            },
        ],
        columns: 3,
        checks,
    })
}
