//! Fig 3A–C: predicted responses to steps, ramps and sines, each over its stimulus; peak
//! current against ramp speed; and the frequency response the paper describes in words
//! (D–E: amplitude and phase of the current's 2f component for ±1 µm sines about 5 µm,
//! 1–500 Hz).
//!
//! Comparisons between stimuli are paired over the same channel populations
//! ([`super::stats`]): realization k of every stimulus is the same worm.

use super::stats::{
    DECIDED_SE, Paired, mean_sd, mean_trace, peaks_in, realization_currents, sd_trace,
};
use super::{Check, Figure, FigureContext, FigureError, Mark, Panel, Series};
use crate::predict::Prediction;
use crate::scene::Scene;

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

/// Dashed mean ± 1 SD lines (unlabelled) of a trace, every fifth sample.
fn sd_lines(t: &[f64], mean: &[f64], sd: &[f64], color: usize) -> Vec<Series> {
    [1.0, -1.0]
        .into_iter()
        .map(|sign| {
            let v: Vec<f64> = mean.iter().zip(sd).map(|(m, s)| m + sign * s).collect();
            let (tt, vv) = decimate(t, &v, 5);
            Series::new("", tt, vv, Mark::Dashed, color)
        })
        .collect()
}

/// Sine frequencies of the frequency response, Hz.
pub const FREQUENCIES_HZ: [f64; 9] = [1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0];
/// The sines' offset (the pre-indentation they oscillate about), µm.
pub const SINE_OFFSET_UM: f64 = 5.0;
/// The sines' amplitude, µm.
pub const SINE_AMPLITUDE_UM: f64 = 1.0;
/// Time at the offset before the sine starts, ms (the current adapts; as
/// `sines_5um_offset.toml`).
const SINE_ADAPT_MS: f64 = 300.0;
/// Rest before the step to the offset, ms.
const SINE_REST_MS: f64 = 50.0;

/// The sample rate used for a sine of `f_hz`: 10 kHz (the rig's) from 20 Hz up, 2 kHz
/// below, where a cycle is ≥ 50 ms long and 0.5 ms steps resolve the current (τ = 1.4 ms)
/// at a fifth of the cost. Both divide into whole samples per cycle for every frequency of
/// [`FREQUENCIES_HZ`].
pub fn sine_rate_hz(f_hz: f64) -> f64 {
    if f_hz >= 20.0 { 10_000.0 } else { 2_000.0 }
}

/// A sine stimulus at `f_hz`: rest, a step to [`SINE_OFFSET_UM`] held
/// [`SINE_ADAPT_MS`], then ±[`SINE_AMPLITUDE_UM`] for `cycles` whole cycles starting at
/// phase 0, through the scene's rig filter at `rate_hz`. Returns the depth and the index
/// of the sine's first sample.
pub fn sine_stimulus(
    scene: &Scene,
    f_hz: f64,
    cycles: usize,
    rate_hz: f64,
) -> Result<(Vec<f64>, usize), FigureError> {
    let per_ms = rate_hz * 1e-3;
    let start = ((SINE_REST_MS + SINE_ADAPT_MS) * per_ms).round() as usize;
    let rest = (SINE_REST_MS * per_ms).round() as usize;
    let n_sine = (cycles as f64 * rate_hz / f_hz).round() as usize;
    let tail = (20.0 * per_ms) as usize;
    let cmd: Vec<f64> = (0..start + n_sine + tail)
        .map(|i| {
            if i < rest {
                0.0
            } else if i < start || i >= start + n_sine {
                SINE_OFFSET_UM
            } else {
                let t = (i - start) as f64 / rate_hz;
                SINE_OFFSET_UM + SINE_AMPLITUDE_UM * (std::f64::consts::TAU * f_hz * t).sin()
            }
        })
        .collect();
    let w = scene
        .rig
        .motion(&cmd, rate_hz)
        .map_err(|e| FigureError::Protocol {
            name: format!("fig3 sine {f_hz} Hz"),
            message: e.to_string(),
        })?;
    Ok((w, start))
}

/// Amplitude and phase (rad) of the component of `x` at `freq_hz` over samples
/// [`from`, `to`) at `rate_hz`: with X = Σ x_n e^{−iωt_n} over the window, x ≈
/// A cos(ωt + φ) gives A = 2|X|/N, φ = arg X. The window should hold whole cycles.
pub fn harmonic(x: &[f64], rate_hz: f64, freq_hz: f64, from: usize, to: usize) -> (f64, f64) {
    let to = to.min(x.len());
    let n = to.saturating_sub(from);
    if n == 0 {
        return (0.0, 0.0);
    }
    let mean = x[from..to].iter().sum::<f64>() / n as f64;
    let w = std::f64::consts::TAU * freq_hz / rate_hz;
    let (mut re, mut im) = (0.0, 0.0);
    for (k, v) in x[from..to].iter().enumerate() {
        let ph = w * (from + k) as f64;
        re += (v - mean) * ph.cos();
        im -= (v - mean) * ph.sin();
    }
    (2.0 * re.hypot(im) / n as f64, im.atan2(re))
}

/// The frequency response at one frequency.
#[derive(Debug, Clone, PartialEq)]
pub struct FrequencyPoint {
    /// Stimulus frequency, Hz.
    pub f_hz: f64,
    /// Amplitude of the mean current's 2f component, pA.
    pub amp_2f_pa: f64,
    /// Amplitude of the mean current's 1f component, pA.
    pub amp_1f_pa: f64,
    /// Phase of the inward current's 2f component against that of the stimulus' |speed|,
    /// degrees (negative: the current lags), unwrapped across the frequencies of one
    /// [`frequency_response`] from the first, which lies in (−180, 180].
    pub phase_2f_deg: f64,
    /// Each realization's 2f amplitude, pA.
    pub realization_2f_pa: Vec<f64>,
    /// Each realization's 1f amplitude, pA.
    pub realization_1f_pa: Vec<f64>,
}

/// Cycles of the sine at `f_hz`: at least 3 and at least 0.2 s, plus one skipped for the
/// transient at its start.
fn sine_cycles(f_hz: f64) -> usize {
    ((0.2 * f_hz).ceil() as usize).max(3) + 1
}

/// The frequency response of `scene` at each of `freqs_hz` (inward current, every
/// realization kept). The first cycle is skipped; the rest are analysed whole.
pub fn frequency_response(
    ctx: &mut FigureContext,
    scene: &Scene,
    freqs_hz: &[f64],
) -> Result<Vec<FrequencyPoint>, FigureError> {
    let mut out = Vec::new();
    for &f in freqs_hz {
        let rate = sine_rate_hz(f);
        let cycles = sine_cycles(f);
        let (w, start) = sine_stimulus(scene, f, cycles, rate)?;
        let per_cycle = (rate / f).round() as usize;
        let (a, b) = (start + per_cycle, start + cycles * per_cycle);
        let c = realization_currents(ctx, scene, &w, rate, None, &format!("fig3 sine {f} Hz"))?;
        let inward = |v: &[f64]| v.iter().map(|i| -i).collect::<Vec<f64>>();
        let mean = inward(&mean_trace(&c));
        let (amp_2f_pa, ph2) = harmonic(&mean, rate, 2.0 * f, a, b);
        let (amp_1f_pa, _) = harmonic(&mean, rate, f, a, b);
        // Reference: the 2f component of the stimulus' |speed| (what a rectifying, fast
        // response would follow).
        let speed: Vec<f64> = std::iter::once(0.0)
            .chain(w.windows(2).map(|q| (q[1] - q[0]).abs()))
            .collect();
        let (_, ph_s) = harmonic(&speed, rate, 2.0 * f, a, b);
        let mut rel = (ph2 - ph_s).to_degrees() % 360.0;
        if rel > 180.0 {
            rel -= 360.0;
        } else if rel <= -180.0 {
            rel += 360.0;
        }
        let per_real: Vec<(f64, f64)> = c
            .iter()
            .map(|r| {
                let r = inward(r);
                (
                    harmonic(&r, rate, 2.0 * f, a, b).0,
                    harmonic(&r, rate, f, a, b).0,
                )
            })
            .collect();
        out.push(FrequencyPoint {
            f_hz: f,
            amp_2f_pa,
            amp_1f_pa,
            phase_2f_deg: rel,
            realization_2f_pa: per_real.iter().map(|q| q.0).collect(),
            realization_1f_pa: per_real.iter().map(|q| q.1).collect(),
        });
    }
    // Unwrap across frequencies: the lag grows with f, past −180 °.
    for k in 1..out.len() {
        let prev = out[k - 1].phase_2f_deg;
        while out[k].phase_2f_deg - prev > 180.0 {
            out[k].phase_2f_deg -= 360.0;
        }
        while out[k].phase_2f_deg - prev < -180.0 {
            out[k].phase_2f_deg += 360.0;
        }
    }
    Ok(out)
}

/// The paper's two claims on the sines, decided on a frequency response: (twice the
/// frequency at every f: the paired 2f − 1f amplitude per f; reduced at high f: the
/// paired change of the 2f amplitude from its largest to the highest frequency).
pub fn frequency_claims(points: &[FrequencyPoint]) -> (Vec<Paired>, Option<(f64, Paired)>) {
    let doubling = points
        .iter()
        .map(|p| Paired::of(&p.realization_2f_pa, &p.realization_1f_pa))
        .collect();
    let top = points
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.amp_2f_pa.total_cmp(&b.1.amp_2f_pa));
    let fall = match (top, points.last()) {
        (Some((k, t)), Some(last)) if k + 1 < points.len() => Some((
            t.f_hz,
            Paired::of(&last.realization_2f_pa, &t.realization_2f_pa),
        )),
        _ => None,
    };
    (doubling, fall)
}

fn listed(v: &[f64], digits: usize) -> String {
    v.iter()
        .map(|x| format!("{x:.digits$}"))
        .collect::<Vec<_>>()
        .join(" / ")
}

/// Builds Fig 3.
pub fn build(ctx: &mut FigureContext) -> Result<Figure, FigureError> {
    let scene = ctx.scene();
    let (steps, rate) = ctx.sweeps(&scene, "steps_1_to_10um.toml")?;
    let t_of = |n: usize, rate: f64| (0..n).map(|i| i as f64 * 1e3 / rate).collect::<Vec<_>>();
    let mut step_series = Vec::new();
    let mut step_stim = Vec::new();
    let mut step_peaks = Vec::new();
    let mut step_real = Vec::new();
    for (c, k) in [1usize, 3, 5, 7, 9].into_iter().enumerate() {
        let Some(w) = steps.get(k) else { continue };
        let cur = realization_currents(
            ctx,
            &scene,
            w,
            rate,
            None,
            &format!("fig3 step {} µm", k + 1),
        )?;
        let mean = mean_trace(&cur);
        // steps_1_to_10um: on at 100 ms, off at 400 ms.
        step_peaks.push((k as f64 + 1.0, window_peak_of(&mean, rate, 100.0, 400.0)));
        step_real.push(peaks_in(&cur, rate, 100.0, 400.0));
        let t = t_of(w.len(), rate);
        let (tt, i) = decimate(&t, &mean, 5);
        step_series.push(Series::new(
            format!("{} µm", k + 1),
            tt,
            i,
            Mark::Line,
            c + 1,
        ));
        if k == 9 {
            // The paper's dot-dashed ±1 SD lines, for the largest step.
            step_series.extend(sd_lines(&t, &mean, &sd_trace(&cur), c + 1));
        }
        let (tt, d) = decimate(&t, w, 5);
        step_stim.push(Series::new("", tt, d, Mark::Line, c + 1));
    }
    let speeds = [106.0, 320.0, 1000.0, 3790.0];
    let (ramps, rate_r) = ctx.sweeps(&scene, "ramps_8um.toml")?;
    let mut ramp_series = Vec::new();
    let mut ramp_stim = Vec::new();
    let mut ramp_peaks = Vec::new();
    let mut ramp_real = Vec::new();
    for (k, w) in ramps.iter().enumerate() {
        let speed = speeds.get(k).copied().unwrap_or(0.0);
        let cur = realization_currents(
            ctx,
            &scene,
            w,
            rate_r,
            None,
            &format!("fig3 ramp {speed} µm/s"),
        )?;
        let mean = mean_trace(&cur);
        // ramps_8um: ramp in from 100 ms, hold 300 ms, then ramp out.
        let ramp_out_ms = 100.0 + 8.0 / speed * 1e3 + 300.0;
        ramp_peaks.push(window_peak_of(&mean, rate_r, 100.0, ramp_out_ms));
        ramp_real.push(peaks_in(&cur, rate_r, 100.0, ramp_out_ms));
        let t = t_of(w.len(), rate_r);
        let (tt, i) = decimate(&t, &mean, 5);
        ramp_series.push(Series::new(
            format!("{speed} µm/s"),
            tt,
            i,
            Mark::Line,
            k + 1,
        ));
        if k + 1 == ramps.len() {
            ramp_series.extend(sd_lines(&t, &mean, &sd_trace(&cur), k + 1));
        }
        let (tt, d) = decimate(&t, w, 5);
        ramp_stim.push(Series::new("", tt, d, Mark::Line, k + 1));
    }
    // A's sine: 100 Hz about 5 µm (the shipped protocol's middle sweep).
    let (sines, rate_s) = ctx.sweeps(&scene, "sines_5um_offset.toml")?;
    let mut sine_series = Vec::new();
    let mut sine_stim = Vec::new();
    if let Some(w) = sines.get(1) {
        let p = ctx.predict(&scene, w, rate_s, "fig3 sine 100 Hz")?;
        let (t, i) = decimate(&p.t_ms, &p.current_mean_pa, 2);
        sine_series.push(Series::new("", t, i, Mark::Line, 3));
        let (t, d) = decimate(&p.t_ms, w, 2);
        sine_stim.push(Series::new("", t, d, Mark::Line, 3));
    }
    // D–E: the frequency response.
    let fr = frequency_response(ctx, &scene, &FREQUENCIES_HZ)?;
    let (doubling, fall) = frequency_claims(&fr);

    let step_rises: Vec<Paired> = step_real
        .windows(2)
        .map(|q| Paired::of(&q[1], &q[0]))
        .collect();
    let ramp_rises: Vec<Paired> = ramp_real
        .windows(2)
        .map(|q| Paired::of(&q[1], &q[0]))
        .collect();
    let pairs = |v: &[Paired]| {
        v.iter()
            .map(|p| format!("{} (z {:.1})", p.text(2), p.z()))
            .collect::<Vec<_>>()
            .join(", ")
    };
    // Levelling off: the gain in ln(peak) per decade of speed, below 1000 µm/s and above.
    let per_decade =
        |a: usize, b: usize| (ramp_peaks[b] / ramp_peaks[a]).ln() / (speeds[b] / speeds[a]).log10();
    let (slope_lo, slope_hi) = (per_decade(0, 2), per_decade(2, 3));
    let top_rise = ramp_peaks[3] / ramp_peaks[2] - 1.0;
    let amp2: Vec<f64> = fr.iter().map(|p| p.amp_2f_pa).collect();
    let amp1: Vec<f64> = fr.iter().map(|p| p.amp_1f_pa).collect();
    let phase: Vec<f64> = fr.iter().map(|p| p.phase_2f_deg).collect();
    let sd2: Vec<f64> = fr.iter().map(|p| mean_sd(&p.realization_2f_pa).1).collect();
    let fl = listed(&FREQUENCIES_HZ, 0);
    let checks = vec![
        Check {
            name: "Fig 3A: on-peak grows with step size (2–10 µm)".into(),
            reference: "Fig 3A / Eastwood et al. 2015 (monotone, saturating)".into(),
            tolerance: format!(
                "every rise decided: paired over the same populations, beyond {DECIDED_SE} SE"
            ),
            measured: format!(
                "{}; paired rises {} pA",
                step_peaks
                    .iter()
                    .map(|(w, i)| format!("{w:.0} µm: {i:.1} pA"))
                    .collect::<Vec<_>>()
                    .join(", "),
                pairs(&step_rises)
            ),
            passed: !step_rises.is_empty() && step_rises.iter().all(Paired::positive),
        },
        Check {
            name: "Fig 3C: on-peak grows with ramp speed and levels off (8 µm)".into(),
            reference: "Fig 3C and text (\"the slower the indentation, the smaller the response \
                        because of adaptation\"; the recorded peaks level off at high speed)"
                .into(),
            tolerance: format!(
                "every rise decided (paired, beyond {DECIDED_SE} SE) and the gain in ln(peak) \
                 per decade of speed above 1000 µm/s below that from 106 to 1000 µm/s"
            ),
            measured: format!(
                "{}; paired rises {} pA; ln(peak) per decade {slope_lo:.2} below 1000 µm/s, \
                 {slope_hi:.2} above ({:+.0} % from 1000 to 3790 µm/s)",
                speeds
                    .iter()
                    .zip(&ramp_peaks)
                    .map(|(s, i)| format!("{s} µm/s: {i:.1} pA"))
                    .collect::<Vec<_>>()
                    .join(", "),
                pairs(&ramp_rises),
                100.0 * top_rise
            ),
            passed: ramp_rises.iter().all(Paired::positive) && slope_hi < slope_lo,
        },
        Check {
            name: format!("Fig 3A text: sines give a current at twice the frequency ({fl} Hz)"),
            reference: "text: \"the response to sinusoidal stimuli oscillates at twice the \
                        input frequency\""
                .into(),
            tolerance: format!(
                "2f amplitude above the 1f amplitude at every frequency, paired beyond \
                 {DECIDED_SE} SE"
            ),
            measured: format!(
                "2f {} pA, 1f {} pA; paired 2f − 1f {} pA",
                listed(&amp2, 2),
                listed(&amp1, 2),
                pairs(&doubling)
            ),
            passed: doubling.iter().all(Paired::positive),
        },
        Check {
            name: "Fig 3A text: reduced amplitude at high frequencies".into(),
            reference: "text: \"At high frequencies, inertia in the switch between open and \
                        closed states of the channels contributes to the reduced amplitude of \
                        the oscillations\""
                .into(),
            tolerance: format!(
                "the 2f amplitude at {} Hz below its largest over {fl} Hz, paired beyond \
                 {DECIDED_SE} SE",
                FREQUENCIES_HZ[FREQUENCIES_HZ.len() - 1]
            ),
            measured: match &fall {
                Some((f_top, d)) => format!(
                    "largest at {f_top} Hz; change to {} Hz {} pA (z {:.1}); phase of 2f \
                     against the stimulus' |speed| {} °",
                    FREQUENCIES_HZ[FREQUENCIES_HZ.len() - 1],
                    d.text(2),
                    d.z(),
                    listed(&phase, 0)
                ),
                None => format!(
                    "the 2f amplitude is largest at the highest frequency ({} pA)",
                    listed(&amp2, 2)
                ),
            },
            passed: fall.as_ref().is_some_and(|(_, d)| d.negative()),
        },
    ];
    let caption = format!(
        "Paper Fig 3 shows that the model follows recorded TRN currents: (A) fast on and off \
         transients to steps that adapt within tens of ms, and a response to sines at twice their \
         frequency, with a reduced amplitude at high frequencies (text); (B) a smaller, slower \
         response to ramps; (C) a peak current that rises with ramp speed and levels off, red \
         points from Eastwood et al. 2015/2019. Here: mean over {n} realizations (preset \
         {preset}), the default stiff worm and the shipped protocols through the rig's command \
         filter, each current above the stimulus that drove it. Step on-peaks: {sp}. Ramp \
         on-peaks: {rp}. The ramp peaks rise more slowly above 1000 µm/s than below (ln(peak) \
         per decade {slope_lo:.2} against {slope_hi:.2}), but they still rise {top:.0} % from \
         1000 to 3790 µm/s: the model levels off less sharply than the recorded peaks. D–E (not \
         panels of the paper; its text states the claims): ±{amp} µm sines about {off} µm at \
         {fl} Hz, the first cycle skipped, the rest analysed whole: the inward current's 2f \
         amplitude {a2} pA (SD over realizations {s2}), its 1f amplitude {a1} pA, and the 2f \
         phase against the 2f component of the stimulus' |speed| {ph} ° (negative: the current \
         lags; the filament's relaxation, τ = {tau} ms, and the channels' switching add lag as f \
         rises). The response is at 2f at every frequency; its amplitude {fall_text}. The \
         absolute amplitudes depend on the calibrated g0/g1; the recorded data are not overlaid \
         (no published table of them is bundled).",
        n = ctx.options.realizations,
        preset = ctx.options.preset,
        sp = checks[0].measured,
        rp = checks[1].measured,
        top = 100.0 * top_rise,
        amp = SINE_AMPLITUDE_UM,
        off = SINE_OFFSET_UM,
        a2 = listed(&amp2, 2),
        s2 = listed(&sd2, 2),
        a1 = listed(&amp1, 2),
        ph = listed(&phase, 0),
        tau = scene.channels.tau_ms,
        fall_text = match &fall {
            Some((f_top, d)) => format!(
                "is largest at {f_top} Hz and changes by {} pA from there to {} Hz",
                d.text(2),
                FREQUENCIES_HZ[FREQUENCIES_HZ.len() - 1]
            ),
            None => "rises up to the highest frequency".into(),
        },
    );
    let speed_panel = Panel {
        title: "C  peak against ramp speed (8 µm)".into(),
        x_label: "speed (µm/s)".into(),
        y_label: "−I_peak (pA)".into(),
        series: vec![Series::new(
            "model",
            speeds.to_vec(),
            ramp_peaks.clone(),
            Mark::Points,
            0,
        )],
        log_x: true,
        ..Panel::default()
    };
    let band =
        |sign: f64| -> Vec<f64> { amp2.iter().zip(&sd2).map(|(m, s)| m + sign * s).collect() };
    Ok(Figure {
        id: "fig3",
        attachments: Vec::new(),
        title: "Responses to steps, ramps and sines; the frequency response (Fig 3A–C, D–E)".into(),
        caption,
        panels: vec![
            Panel {
                title: "A  step responses (10 µm ± SD dashed)".into(),
                x_label: "t (ms)".into(),
                y_label: "I (pA)".into(),
                series: step_series,
                ..Panel::default()
            },
            Panel {
                title: "A  sine, 100 Hz about 5 µm".into(),
                x_label: "t (ms)".into(),
                y_label: "I (pA)".into(),
                series: sine_series,
                ..Panel::default()
            },
            Panel {
                title: "B  ramp responses (3790 µm/s ± SD dashed)".into(),
                x_label: "t (ms)".into(),
                y_label: "I (pA)".into(),
                series: ramp_series,
                ..Panel::default()
            },
            Panel {
                title: "A  stimulus: steps".into(),
                x_label: "t (ms)".into(),
                y_label: "w₀ (µm)".into(),
                series: step_stim,
                ..Panel::default()
            },
            Panel {
                title: "A  stimulus: sine".into(),
                x_label: "t (ms)".into(),
                y_label: "w₀ (µm)".into(),
                series: sine_stim,
                ..Panel::default()
            },
            Panel {
                title: "B  stimulus: ramps".into(),
                x_label: "t (ms)".into(),
                y_label: "w₀ (µm)".into(),
                series: ramp_stim,
                ..Panel::default()
            },
            speed_panel,
            Panel {
                title: "D  sine response amplitude (± SD dashed)".into(),
                x_label: "f (Hz)".into(),
                y_label: "amplitude (pA)".into(),
                series: vec![
                    Series::new("2f", FREQUENCIES_HZ.to_vec(), amp2.clone(), Mark::Line, 2),
                    Series::new("", FREQUENCIES_HZ.to_vec(), band(1.0), Mark::Dashed, 2),
                    Series::new("", FREQUENCIES_HZ.to_vec(), band(-1.0), Mark::Dashed, 2),
                    Series::new("1f", FREQUENCIES_HZ.to_vec(), amp1, Mark::Line, 1),
                ],
                log_x: true,
                ..Panel::default()
            },
            Panel {
                title: "E  phase of the 2f component".into(),
                x_label: "f (Hz)".into(),
                y_label: "phase against |speed| (°)".into(),
                series: vec![Series::new(
                    "",
                    FREQUENCIES_HZ.to_vec(),
                    phase,
                    Mark::Line,
                    2,
                )],
                log_x: true,
                ..Panel::default()
            },
        ],
        columns: 3,
        checks,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn harmonic_reads_amplitude_and_phase_of_a_known_cosine() {
        // 3 + 2 cos(2π·50 t + 0.7) + 0.5 cos(2π·100 t − 1.1), 10 kHz, 4 whole cycles.
        let rate = 10_000.0;
        let x: Vec<f64> = (0..1000)
            .map(|n| {
                let t = n as f64 / rate;
                3.0 + 2.0 * (std::f64::consts::TAU * 50.0 * t + 0.7).cos()
                    + 0.5 * (std::f64::consts::TAU * 100.0 * t - 1.1).cos()
            })
            .collect();
        let (a, p) = harmonic(&x, rate, 50.0, 200, 1000);
        assert!((a - 2.0).abs() < 1e-9 && (p - 0.7).abs() < 1e-9, "{a} {p}");
        let (a, p) = harmonic(&x, rate, 100.0, 200, 1000);
        assert!((a - 0.5).abs() < 1e-9 && (p + 1.1).abs() < 1e-9, "{a} {p}");
        assert_eq!(harmonic(&x, rate, 50.0, 5, 5), (0.0, 0.0));
    }

    #[test]
    fn a_rectified_sine_is_all_2f() {
        // |sin| has no 1f component and a 2f amplitude of 4/(3π).
        let rate = 2_000.0;
        let x: Vec<f64> = (0..4000)
            .map(|n| (std::f64::consts::TAU * 10.0 * n as f64 / rate).sin().abs())
            .collect();
        let (a1, _) = harmonic(&x, rate, 10.0, 0, 4000);
        let (a2, _) = harmonic(&x, rate, 20.0, 0, 4000);
        assert!(a1 < 1e-9, "{a1}");
        assert!(
            (a2 - 4.0 / (3.0 * std::f64::consts::PI)).abs() < 1e-3,
            "{a2}"
        );
    }

    #[test]
    fn every_frequency_has_whole_samples_per_cycle() {
        for f in FREQUENCIES_HZ {
            let r = sine_rate_hz(f) / f;
            assert!((r - r.round()).abs() < 1e-12 && r >= 20.0, "{f} Hz: {r}");
        }
    }
}
