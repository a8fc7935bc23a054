//! The sensitivity map of the calibration: elasticities d ln(metric)/d ln(parameter) of
//! the on-peak of a 10 µm step, its off/on ratio, the half-decay time of its on-current,
//! the pre-indentation gain (Fig 4) and the Fig 5D slope, against g0, g1, τ, the gating
//! rates r_cs and r_so, the channel density and the mesh preset, around the run's scene.
//!
//! Each parameter is scaled by 1 ± [`STEP_H`] with the same populations (the scene's
//! seed), and the central difference's standard error is the paired jackknife over the
//! realizations ([`super::elasticity`]). The mesh preset is a switch: its column is
//! ln(metric_standard / metric_fast). Drawn as a heatmap, tabled in the caption and in
//! `sensitivity.csv`.

use super::elasticity::{Estimate, LeaveOneOut, elasticity, ln_step, mean_without, sum_trace};
use super::fig3::window_peak_of;
use super::fig5::stretch_along_neuron;
use super::fig7::step_stimulus;
use super::heatmap::Heatmap;
use super::stats::{DECIDED_SE, realization_currents};
use super::{Attachment, Check, Figure, FigureContext, FigureError, Panel};
use crate::scene::{MeshPreset, Scene};

/// Relative size h of the central differences (parameters at 1 ± h).
pub const STEP_H: f64 = 0.1;

/// Internal pressures of the Fig 5D slope: the paper's soft and stiff worms, kPa.
pub const SLOPE_PRESSURES_KPA: [f64; 2] = [1.6, 40.0];

/// Depth of the Fig 5D displacement clamp, µm (as in Fig 5).
const CLAMP_DEPTH_UM: f64 = super::fig5::CLAMP_DEPTH_UM;

/// A parameter the map varies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Knob {
    /// Resting free-energy offset g0.
    G0,
    /// Force coupling g1.
    G1,
    /// Filament relaxation time τ.
    Tau,
    /// Base rate r_cs of C→S.
    Rcs,
    /// Base rate r_so of S→O.
    Rso,
    /// Channel density (inter-punctum intervals scaled by its inverse).
    Density,
    /// Mesh preset: fast against standard.
    Preset,
}

impl Knob {
    /// Every knob, in the map's column order.
    pub const ALL: [Knob; 7] = [
        Knob::G0,
        Knob::G1,
        Knob::Tau,
        Knob::Rcs,
        Knob::Rso,
        Knob::Density,
        Knob::Preset,
    ];

    /// Column label.
    pub fn label(self) -> &'static str {
        match self {
            Knob::G0 => "g0",
            Knob::G1 => "g1",
            Knob::Tau => "τ",
            Knob::Rcs => "r_cs",
            Knob::Rso => "r_so",
            Knob::Density => "density",
            Knob::Preset => "ln std/fast",
        }
    }

    /// Short name for the CSV.
    pub fn key(self) -> &'static str {
        match self {
            Knob::G0 => "g0",
            Knob::G1 => "g1",
            Knob::Tau => "tau",
            Knob::Rcs => "r_cs",
            Knob::Rso => "r_so",
            Knob::Density => "density",
            Knob::Preset => "ln_standard_over_fast",
        }
    }

    /// `scene` with this knob's parameter multiplied by `factor` (the preset is not a
    /// scale: [`Knob::Preset`] returns the scene unchanged). The density is scaled by
    /// dividing every inter-punctum interval by `factor`: the log-mean shifts by
    /// −ln factor and the redraw limit shrinks with it, so the same draws of the
    /// generator land `factor` times closer together.
    pub fn scaled(self, scene: &Scene, factor: f64) -> Scene {
        let mut s = scene.clone();
        let c = &mut s.channels;
        match self {
            Knob::G0 => c.g0 *= factor,
            Knob::G1 => c.g1 *= factor,
            Knob::Tau => c.tau_ms *= factor,
            Knob::Rcs => c.r_cs_per_ms *= factor,
            Knob::Rso => c.r_so_per_ms *= factor,
            Knob::Density => {
                c.ipi_log_mean -= factor.ln();
                c.ipi_max_um /= factor;
            }
            Knob::Preset => {}
        }
        s
    }
}

/// A metric of the map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// Inward on-peak of the 10 µm step, pA.
    OnPeak,
    /// Off-peak over on-peak of the 10 µm step.
    OffOn,
    /// Half-decay time of the on-current, from the step's onset, ms ([`half_decay_ms`]).
    HalfMs,
    /// Pre-indentation gain: on-peak of 5 → 10 µm over that of 0 → 5 µm.
    Gain,
    /// Fig 5D slope: d ln(peak) / d ln p of the 8 µm displacement clamp, 1.6 → 40 kPa.
    Slope5d,
}

impl Metric {
    /// Every metric, in the map's row order.
    pub const ALL: [Metric; 5] = [
        Metric::OnPeak,
        Metric::OffOn,
        Metric::HalfMs,
        Metric::Gain,
        Metric::Slope5d,
    ];

    /// Row label.
    pub fn label(self) -> &'static str {
        match self {
            Metric::OnPeak => "on-peak (10 µm)",
            Metric::OffOn => "off/on",
            Metric::HalfMs => "t½ of on",
            Metric::Gain => "pre-indent gain",
            Metric::Slope5d => "Fig 5D slope",
        }
    }

    /// The paper's claim that rests on this metric.
    pub fn claim(self) -> &'static str {
        match self {
            Metric::OnPeak => "the size of Fig 3's step currents (the calibration's on-current)",
            Metric::OffOn => "the onset–offset symmetry of the response (Fig 3)",
            Metric::HalfMs => {
                "the rapid adaptation, its decay time rising with τ (Fig 3, Appendix 13)"
            }
            Metric::Gain => "the stronger response to pre-indented steps (Fig 4D)",
            Metric::Slope5d => "the peak rising with p under displacement clamp (Fig 5D)",
        }
    }

    /// Short name for the CSV.
    pub fn key(self) -> &'static str {
        match self {
            Metric::OnPeak => "on_peak_pa",
            Metric::OffOn => "off_on",
            Metric::HalfMs => "t_half_ms",
            Metric::Gain => "gain",
            Metric::Slope5d => "slope_5d",
        }
    }
}

/// The time from the step's onset `on_ms` until the deviation of `current_pa` from the
/// 5 ms baseline before `on_ms`, past its largest value in [`on_ms`, `off_ms`), first
/// falls to half of that value, ms (linear between samples); `None` if it never does
/// within the window. Counted from the onset rather than from the peak (as Appendix 13
/// does), so a broad peak whose sample of largest value moves between two realizations'
/// subsets does not move the time.
pub fn half_decay_ms(current_pa: &[f64], rate_hz: f64, on_ms: f64, off_ms: f64) -> Option<f64> {
    let per_ms = rate_hz * 1e-3;
    let n = current_pa.len();
    let idx = |ms: f64| ((ms * per_ms).round().max(0.0) as usize).min(n);
    let (a, b, b0) = (idx(on_ms), idx(off_ms), idx(on_ms - 5.0));
    if a <= b0 || b <= a {
        return None;
    }
    let base = current_pa[b0..a].iter().sum::<f64>() / (a - b0) as f64;
    let dev = |k: usize| current_pa[k] - base;
    let peak = (a..b).max_by(|&i, &j| dev(i).abs().total_cmp(&dev(j).abs()))?;
    let dp = dev(peak);
    if dp == 0.0 {
        return None;
    }
    let k = (peak + 1..b).find(|&k| dev(k) / dp <= 0.5)?;
    let (f0, f1) = (dev(k - 1) / dp, dev(k) / dp);
    let frac = if f0 > f1 { (f0 - 0.5) / (f0 - f1) } else { 1.0 };
    Some(((k - 1 - a) as f64 + frac) / per_ms)
}

/// Every realization's current of the map's five stimuli for one parameter setting.
struct Setting {
    /// The 10 µm step of `steps_1_to_10um.toml` (on at 100 ms, off at 400 ms).
    step10: Vec<Vec<f64>>,
    /// 0 → 5 → 10 µm (`pre_indent_to_rest.toml`, on at 600 ms).
    pre: Vec<Vec<f64>>,
    /// 0 → 5 µm at 600 ms (`no_pre_indent_steps.toml`).
    nopre: Vec<Vec<f64>>,
    /// The 8 µm clamp at each of [`SLOPE_PRESSURES_KPA`] (on at 100 ms).
    clamp: [Vec<Vec<f64>>; 2],
    /// Sample rates of step10, pre, nopre, clamp, Hz.
    rates_hz: [f64; 4],
}

/// The metrics of one setting from its mean traces, in the order of [`Metric::ALL`],
/// then the 8 µm clamp's on-peaks at the two pressures of [`SLOPE_PRESSURES_KPA`] (the
/// parts of the Fig 5D slope).
fn metrics_of(means: &[Vec<f64>; 5], rates: [f64; 4]) -> [Option<f64>; 7] {
    let pos = |v: f64| Some(v).filter(|x| *x > 0.0 && x.is_finite());
    let on = pos(window_peak_of(&means[0], rates[0], 100.0, 400.0));
    let off = pos(window_peak_of(&means[0], rates[0], 400.0, 600.0));
    let half = half_decay_ms(&means[0], rates[0], 100.0, 400.0);
    let pre = pos(window_peak_of(&means[1], rates[1], 600.0, 900.0));
    let nopre = pos(window_peak_of(&means[2], rates[2], 600.0, 900.0));
    let soft = pos(window_peak_of(&means[3], rates[3], 100.0, 400.0));
    let stiff = pos(window_peak_of(&means[4], rates[3], 100.0, 400.0));
    let [p0, p1] = SLOPE_PRESSURES_KPA;
    [
        on,
        on.zip(off).map(|(a, b)| b / a),
        half,
        pre.zip(nopre).map(|(a, b)| a / b),
        soft.zip(stiff).map(|(a, b)| (b / a).ln() / (p1 / p0).ln()),
        soft,
        stiff,
    ]
}

impl Setting {
    /// Predicts the five stimuli on `scene` with the context's preset and realizations.
    fn run(ctx: &mut FigureContext, scene: &Scene, tag: &str) -> Result<Setting, FigureError> {
        let (steps, r0) = ctx.sweeps(scene, "steps_1_to_10um.toml")?;
        let (pre, r1) = ctx.sweeps(scene, "pre_indent_to_rest.toml")?;
        let (nopre, r2) = ctx.sweeps(scene, "no_pre_indent_steps.toml")?;
        let pick = |v: &[Vec<f64>], k: usize, name: &str| {
            v.get(k).cloned().ok_or_else(|| FigureError::Protocol {
                name: name.into(),
                message: format!("no sweep {}", k + 1),
            })
        };
        let w10 = pick(&steps, 9, "steps_1_to_10um.toml")?;
        let wpre = pick(&pre, 4, "pre_indent_to_rest.toml")?;
        let wnopre = pick(&nopre, 4, "no_pre_indent_steps.toml")?;
        let step10 = realization_currents(ctx, scene, &w10, r0, None, &format!("{tag} 10 µm"))?;
        let pre = realization_currents(ctx, scene, &wpre, r1, None, &format!("{tag} 5 → 10"))?;
        let nopre = realization_currents(ctx, scene, &wnopre, r2, None, &format!("{tag} 0 → 5"))?;
        let mut clamp = [Vec::new(), Vec::new()];
        for (c, &p) in clamp.iter_mut().zip(&SLOPE_PRESSURES_KPA) {
            let mut s = scene.clone();
            s.mechanics.pressure_kpa = p;
            let w = step_stimulus(&s, CLAMP_DEPTH_UM)?;
            *c = realization_currents(ctx, &s, &w, 10_000.0, None, &format!("{tag} {p} kPa"))?;
        }
        Ok(Setting {
            step10,
            pre,
            nopre,
            clamp,
            rates_hz: [r0, r1, r2, 10_000.0],
        })
    }

    /// Each value of [`metrics_of`] on every leave-one-out subset of the realizations.
    fn leave_one_out(&self) -> Vec<LeaveOneOut> {
        let all: [&Vec<Vec<f64>>; 5] = [
            &self.step10,
            &self.pre,
            &self.nopre,
            &self.clamp[0],
            &self.clamp[1],
        ];
        let sums: Vec<Vec<f64>> = all.iter().map(|t| sum_trace(t)).collect();
        let n = self.step10.len();
        let eval = |drop: Option<usize>| {
            let means: [Vec<f64>; 5] =
                std::array::from_fn(|k| mean_without(&sums[k], all[k], drop));
            metrics_of(&means, self.rates_hz)
        };
        let full = eval(None);
        let loo: Vec<[Option<f64>; 7]> = (0..n).map(|k| eval(Some(k))).collect();
        (0..7)
            .map(|m| LeaveOneOut {
                all: full[m],
                without: loo.iter().map(|v| v[m]).collect(),
            })
            .collect()
    }
}

/// The map's numbers: the base point's metrics and every elasticity.
#[derive(Debug, Clone, PartialEq)]
pub struct Map {
    /// The metrics at the base scene, one per [`Metric::ALL`].
    pub base: Vec<Option<Estimate>>,
    /// `elasticity[metric][knob]`, in the orders of [`Metric::ALL`] and [`Knob::ALL`].
    pub elasticity: Vec<Vec<Option<Estimate>>>,
    /// One-sided elasticities (+ side, − side) of the scaled knobs, same layout (`None`
    /// for the preset): how far the central difference is from linear.
    pub one_sided: Vec<Vec<Option<(f64, f64)>>>,
    /// ln(standard / fast) of the 8 µm clamp's on-peak at each pressure of
    /// [`SLOPE_PRESSURES_KPA`]: where the preset's effect on the Fig 5D slope comes from.
    pub preset_clamp: [Option<Estimate>; 2],
}

/// Computes the map around `scene` (the context's preset is the base; the preset column
/// is computed by switching the context to the standard preset and back).
pub fn map(ctx: &mut FigureContext, scene: &Scene) -> Result<Map, FigureError> {
    let base = Setting::run(ctx, scene, "sensitivity base")?.leave_one_out();
    let nm = Metric::ALL.len();
    let mut el = vec![Vec::new(); nm];
    let mut sided = vec![Vec::new(); nm];
    let mut preset_clamp = [None, None];
    for knob in Knob::ALL {
        let (plus, minus, step) = if knob == Knob::Preset {
            let keep = ctx.options.preset;
            let other = if keep == MeshPreset::Standard {
                MeshPreset::Fast
            } else {
                MeshPreset::Standard
            };
            ctx.options.preset = other;
            let r = Setting::run(ctx, scene, &format!("sensitivity preset {other}"));
            ctx.options.preset = keep;
            let r = r?.leave_one_out();
            // Standard over fast, whichever the run's base is.
            if other == MeshPreset::Standard {
                (r, base.clone(), 1.0)
            } else {
                (base.clone(), r, 1.0)
            }
        } else {
            let tag = format!("sensitivity {}", knob.label());
            let p = Setting::run(ctx, &knob.scaled(scene, 1.0 + STEP_H), &format!("{tag} +"))?;
            let m = Setting::run(ctx, &knob.scaled(scene, 1.0 - STEP_H), &format!("{tag} −"))?;
            (p.leave_one_out(), m.leave_one_out(), ln_step(STEP_H))
        };
        if knob == Knob::Preset {
            for (k, c) in preset_clamp.iter_mut().enumerate() {
                *c = elasticity(&plus[nm + k], &minus[nm + k], 1.0);
            }
        }
        for m in 0..nm {
            el[m].push(elasticity(&plus[m], &minus[m], step));
            let one = |a: &LeaveOneOut, b: &LeaveOneOut, s: f64| {
                let (x, y) = (a.all.filter(|v| *v > 0.0)?, b.all.filter(|v| *v > 0.0)?);
                Some((x / y).ln() / s)
            };
            sided[m].push(if knob == Knob::Preset {
                None
            } else {
                one(&plus[m], &base[m], (1.0 + STEP_H).ln()).zip(one(
                    &base[m],
                    &minus[m],
                    -(1.0 - STEP_H).ln(),
                ))
            });
        }
    }
    Ok(Map {
        base: base.iter().take(nm).map(LeaveOneOut::estimate).collect(),
        preset_clamp,
        elasticity: el,
        one_sided: sided,
    })
}

fn cell(e: &Option<Estimate>) -> String {
    e.map_or("—".into(), |e| {
        let s = e.text(e.digits());
        if e.decided(DECIDED_SE) {
            format!("**{s}**")
        } else {
            s
        }
    })
}

/// The map as a markdown table (decided elasticities in bold).
pub fn markdown(m: &Map) -> String {
    let mut t = String::from("| metric | base |");
    for k in Knob::ALL {
        t.push_str(&format!(" {} |", k.label()));
    }
    t.push_str("\n|---|---|");
    for _ in Knob::ALL {
        t.push_str("---|");
    }
    for (r, metric) in Metric::ALL.iter().enumerate() {
        let base = m.base[r].map_or("—".into(), |e| e.text(3));
        t.push_str(&format!("\n| {} | {base} |", metric.label()));
        for e in &m.elasticity[r] {
            t.push_str(&format!(" {} |", cell(e)));
        }
    }
    t.push('\n');
    t
}

/// The map as CSV: one row per (metric, knob) with the base value, the elasticity, its
/// SE, whether it is decided, and the one-sided elasticities.
pub fn csv(m: &Map) -> String {
    let mut t = String::from(
        "metric,parameter,base,base_se,elasticity,se,decided,elasticity_plus_side,elasticity_minus_side\n",
    );
    let num = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x:.6}"));
    for (r, metric) in Metric::ALL.iter().enumerate() {
        for (c, knob) in Knob::ALL.iter().enumerate() {
            let e = m.elasticity[r][c];
            let s = m.one_sided[r][c];
            t.push_str(&format!(
                "{},{},{},{},{},{},{},{},{}\n",
                metric.key(),
                knob.key(),
                num(m.base[r].map(|e| e.value)),
                num(m.base[r].map(|e| e.se)),
                num(e.map(|e| e.value)),
                num(e.map(|e| e.se)),
                e.is_some_and(|e| e.decided(DECIDED_SE)),
                num(s.map(|s| s.0)),
                num(s.map(|s| s.1)),
            ));
        }
    }
    t
}

/// |elasticity| from which a decided dependence is said to constrain a parameter.
pub const CONSTRAINS: f64 = 0.1;

/// The parameters (not the preset) whose decided |elasticity| of `metric` reaches
/// [`CONSTRAINS`], largest first, as "g1 0.85 ± 0.07, g0 …".
fn constraints(m: &Map, metric: usize) -> String {
    let mut v: Vec<(Knob, Estimate)> = Knob::ALL
        .iter()
        .zip(&m.elasticity[metric])
        .filter(|(k, _)| **k != Knob::Preset)
        .filter_map(|(k, e)| e.filter(|e| e.decided(DECIDED_SE)).map(|e| (*k, e)))
        .filter(|(_, e)| e.value.abs() >= CONSTRAINS)
        .collect();
    v.sort_by(|a, b| b.1.value.abs().total_cmp(&a.1.value.abs()));
    v.iter()
        .map(|(k, e)| format!("{} {}", k.label(), text_of(Some(*e))))
        .collect::<Vec<_>>()
        .join(", ")
}

fn at(m: &Map, metric: Metric, knob: Knob) -> Option<Estimate> {
    let r = Metric::ALL.iter().position(|x| *x == metric)?;
    let c = Knob::ALL.iter().position(|x| *x == knob)?;
    m.elasticity[r][c]
}

fn text_of(e: Option<Estimate>) -> String {
    e.map_or("undefined".into(), |e| e.text(e.digits()))
}

/// Builds the sensitivity map.
pub fn build(ctx: &mut FigureContext) -> Result<Figure, FigureError> {
    let scene = ctx.scene();
    let m = map(ctx, &scene)?;
    // The gating regime at the map's deepest stimuli: βΔG = g0 − g1 s, s the largest
    // tangential strain on the top generatrix.
    let (g0, g1) = (scene.channels.g0, scene.channels.g1);
    let threshold = g0 / g1;
    let mut regime = Vec::new();
    for (p, depth) in [
        (scene.mechanics.pressure_kpa, 10.0),
        (SLOPE_PRESSURES_KPA[0], CLAMP_DEPTH_UM),
        (SLOPE_PRESSURES_KPA[1], CLAMP_DEPTH_UM),
    ] {
        let mut s = scene.clone();
        s.mechanics.pressure_kpa = p;
        let lib = ctx.library(&s.mechanics, &format!("p = {p} kPa"))?;
        let st = stretch_along_neuron(&lib, depth, threshold);
        regime.push((p, depth, st.peak, g0 - g1 * st.peak));
    }
    let worst = regime.iter().map(|r| r.3).fold(f64::INFINITY, f64::min);
    let regime_text = regime
        .iter()
        .map(|(p, d, s, b)| format!("{d} µm at {p} kPa: s = {s:.4}, βΔG = {}", signed(*b, 0)))
        .collect::<Vec<_>>()
        .join("; ");

    let nm = Metric::ALL.len();
    let heat = Heatmap {
        rows: Metric::ALL.iter().map(|x| x.label().to_string()).collect(),
        columns: Knob::ALL.iter().map(|x| x.label().to_string()).collect(),
        cells: (0..nm)
            .map(|r| {
                m.elasticity[r]
                    .iter()
                    .map(|e| e.map(|e| (e.value, e.se)))
                    .collect()
            })
            .collect(),
        // Colour saturates at |E| = 1 (proportionality).
        limit: 1.0,
        decided_se: DECIDED_SE,
    };
    let panel = Panel {
        title: format!(
            "d ln(metric) / d ln(parameter), ±{:.0} % central differences",
            STEP_H * 100.0
        ),
        heatmap: Some(heat),
        ..Panel::default()
    };

    let n_real = ctx.options.realizations;
    let tau_on = at(&m, Metric::OnPeak, Knob::Tau);
    let tau_half = at(&m, Metric::HalfMs, Knob::Tau);
    let up = |e: Option<Estimate>| e.is_some_and(|e| e.value > 0.0 && e.decided(DECIDED_SE));
    let dens_on = at(&m, Metric::OnPeak, Knob::Density);
    let dens_ok = dens_on.is_some_and(|e| (e.value - 1.0).abs() <= DECIDED_SE * e.se + 0.05);
    let preset: Vec<Option<Estimate>> = Metric::ALL
        .iter()
        .map(|x| at(&m, *x, Knob::Preset))
        .collect();
    let preset_worst = preset
        .iter()
        .map(|e| e.map_or(f64::INFINITY, |e| e.value.abs()))
        .fold(0.0, f64::max);
    let preset_text = Metric::ALL
        .iter()
        .zip(&preset)
        .map(|(x, e)| format!("{} {}", x.label(), text_of(*e)))
        .collect::<Vec<_>>()
        .join(", ");
    let checks = vec![
        Check {
            name: "Sensitivity: on-peak and half-decay time rise with τ".into(),
            reference: "Appendix 13—figure 1: \"both the peak current and the decay time \
                        increase with τ\""
                .into(),
            tolerance: format!(
                "both elasticities positive, beyond {DECIDED_SE} standard errors (paired, {n_real} realizations)"
            ),
            measured: format!(
                "d ln(on)/d ln τ = {}, d ln t½/d ln τ = {}",
                text_of(tau_on),
                text_of(tau_half)
            ),
            passed: up(tau_on) && up(tau_half),
        },
        Check {
            name: "Sensitivity: on-peak proportional to the channel density".into(),
            reference: "independent channels: the current is a sum over channels, so its mean \
                        scales with their number (elasticity 1)"
                .into(),
            tolerance: format!("|E − 1| ≤ {DECIDED_SE} SE + 0.05"),
            measured: format!("d ln(on)/d ln ρ = {}", text_of(dens_on)),
            passed: dens_ok,
        },
        Check {
            name: "Sensitivity: the fast preset's metrics against the standard preset's".into(),
            reference: "MeshPreset::Fast: within a few per cent of the reference".into(),
            tolerance: "|ln(standard / fast)| ≤ 0.05 for every metric".into(),
            measured: preset_text.clone(),
            passed: preset_worst <= 0.05,
        },
    ];

    let base_text = Metric::ALL
        .iter()
        .zip(&m.base)
        .map(|(x, e)| {
            format!(
                "{} {}",
                x.label(),
                e.map_or("undefined".into(), |e| e.text(3))
            )
        })
        .collect::<Vec<_>>()
        .join(", ");
    let constraint_text = Metric::ALL
        .iter()
        .enumerate()
        .map(|(r, x)| {
            let listed = constraints(&m, r);
            format!(
                "{}, behind {}: {}",
                x.label(),
                x.claim(),
                if listed.is_empty() {
                    format!("no parameter (no decided |elasticity| reaches {CONSTRAINS})")
                } else {
                    listed
                }
            )
        })
        .collect::<Vec<_>>()
        .join("; ");
    let nonlinear = Metric::ALL
        .iter()
        .enumerate()
        .flat_map(|(r, x)| {
            Knob::ALL
                .iter()
                .zip(&m.one_sided[r])
                .zip(&m.elasticity[r])
                .filter(|(_, e)| e.is_some_and(|e| e.decided(DECIDED_SE)))
                .filter_map(move |((k, s), _)| s.map(|s| (x, k, s)))
        })
        .max_by(|a, b| (a.2.0 - a.2.1).abs().total_cmp(&(b.2.0 - b.2.1).abs()))
        .map_or(String::new(), |(x, k, s)| {
            format!(
                " Of the decided elasticities, the one furthest from linear over ±{h:.0} % is {} against {}: one-sided + side {}, − side {}.",
                x.label(),
                k.label(),
                signed(s.0, 2),
                signed(s.1, 2),
                h = STEP_H * 100.0
            )
        });
    let c = &scene.channels;
    let caption = format!(
        "Sensitivity of the calibration's metrics to the channel parameters around the scene \
         (g0 = {g0}, g1 = {g1}, τ = {tau} ms, r_cs = 1/{rcs:.1} ms⁻¹, r_so = 1/{rso:.1} ms⁻¹, \
         ipi log-mean {ipi}, p = {p} kPa; preset {preset}, {n_real} realizations). Each cell \
         is the elasticity d ln(metric)/d ln(parameter) from a ±{h:.0} % central difference on \
         the same populations, ± its paired jackknife standard error over the realizations; \
         grey values lie within {DECIDED_SE} SE of zero (bold in the table: decided); the colour \
         saturates at |E| = 1. Density scales \
         the inter-punctum intervals by its inverse. The last column is ln(metric_standard / \
         metric_fast), the mesh preset's effect. Metrics, from the mean current: the inward \
         on-peak of a 10 µm step (100–400 ms), its off/on peak ratio, the time from the \
         step's onset until the current has fallen past its peak to half of it (t½), the pre-indentation gain (the on-peak of 5 → 10 µm over \
         that of 0 → 5 µm, Fig 4D at Δ = 5 µm) and the Fig 5D slope d ln(peak)/d ln p of an \
         8 µm displacement clamp between p = {p0} and {p1} kPa. Base values (± SE): \
         {base_text}.\n\n{table}\nWhich paper claim constrains which parameter (the decided \
         elasticities of its metric with |E| ≥ {CONSTRAINS}, largest first): \
         {constraint_text}. τ: d ln(on)/d ln τ = {t_on}, \
         d ln t½/d ln τ = {t_half}. Density: d ln(on)/d ln ρ = {d_on} (independent \
         channels give 1). Mesh preset (ln standard/fast): {preset_text}; of the 8 µm clamp's peaks, {pc0} \
         at {p0} kPa and {pc1} at {p1} kPa, so the slope's preset effect is the difference \
         of two peaks' few-per-cent mesh errors divided by ln({p1}/{p0}) and by the small \
         slope itself.{nonlinear} Gating regime: with \
         βΔG = g0 − g1 s for the largest tangential strain s on the top generatrix, \
         {regime_text}; the largest |βΔG| is {worst_abs:.0} k_BT, against a half-activation \
         strain g0/g1 = {threshold:.4}. Such energies are beyond any physical gate; the model \
         keeps the paper's linear form (Eq 7), because the calibration's currents need it, \
         and bounds only the numbers: each rate's exponent is clamped at ±200 and \
         equilibria are computed in log space (channels::gating), so no rate overflows and \
         no probability leaves [0, 1]. `sensitivity.csv` beside the figure holds every cell \
         with its one-sided elasticities.",
        tau = c.tau_ms,
        rcs = 1.0 / c.r_cs_per_ms,
        rso = 1.0 / c.r_so_per_ms,
        ipi = c.ipi_log_mean,
        p = scene.mechanics.pressure_kpa,
        preset = ctx.options.preset,
        h = STEP_H * 100.0,
        p0 = SLOPE_PRESSURES_KPA[0],
        p1 = SLOPE_PRESSURES_KPA[1],
        table = markdown(&m),
        t_on = text_of(tau_on),
        t_half = text_of(tau_half),
        d_on = text_of(dens_on),
        worst_abs = worst.abs(),
        pc0 = text_of(m.preset_clamp[0]),
        pc1 = text_of(m.preset_clamp[1]),
    );
    Ok(Figure {
        id: "sensitivity",
        title: "Sensitivity map of the calibration".into(),
        caption,
        panels: vec![panel],
        columns: 1,
        checks,
        attachments: vec![Attachment {
            file_name: "sensitivity.csv".into(),
            text: csv(&m),
        }],
    })
}

/// `v` with `digits` decimals and a true minus sign.
fn signed(v: f64, digits: usize) -> String {
    super::plot::tick_label_fixed(v, digits)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_decay_of_an_exponential_is_tau_ln2() {
        let rate = 10_000.0;
        let tau_ms = 17.0;
        let on = 1000;
        let i: Vec<f64> = (0..6000)
            .map(|k| {
                if k < on {
                    -3.0
                } else {
                    -3.0 - 40.0 * (-((k - on) as f64) / (tau_ms * 10.0)).exp()
                }
            })
            .collect();
        // The peak is at the onset here, so the time is τ ln 2.
        let t = half_decay_ms(&i, rate, 100.0, 400.0).unwrap();
        assert!((t - tau_ms * std::f64::consts::LN_2).abs() < 0.01, "{t}");
        // Delayed by 2 ms (a rise before the peak), the time from the onset grows by 2 ms.
        let late: Vec<f64> = (0..6000)
            .map(|k| if k < on + 20 { -3.0 } else { i[k - 20] })
            .collect();
        let t2 = half_decay_ms(&late, rate, 100.0, 400.0).unwrap();
        assert!((t2 - t - 2.0).abs() < 0.01, "{t2}");
        // A current that never halves within the window has no t½.
        let flat: Vec<f64> = (0..6000).map(|k| if k < on { 0.0 } else { -1.0 }).collect();
        assert_eq!(half_decay_ms(&flat, rate, 100.0, 400.0), None);
    }

    #[test]
    fn density_knob_scales_the_intervals() {
        let s = Scene::default();
        let d = Knob::Density.scaled(&s, 1.1);
        assert!((d.channels.ipi_log_mean - (s.channels.ipi_log_mean - 1.1f64.ln())).abs() < 1e-12);
        assert!((d.channels.ipi_max_um * 1.1 - s.channels.ipi_max_um).abs() < 1e-12);
        let g = Knob::G1.scaled(&s, 0.9);
        assert!((g.channels.g1 - 0.9 * s.channels.g1).abs() < 1e-9);
        assert_eq!(Knob::Preset.scaled(&s, 1.1), s);
    }
}
