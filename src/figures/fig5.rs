//! Fig 5A–D: soft against stiff worms — force–indentation for several internal pressures,
//! profiles under displacement and force clamp, peak currents of displacement- and
//! force-clamped steps, and the peak current against p.
//!
//! Only p changes between the scenes (E, t and the channels are fixed), as in the paper.
//! A force clamp is a step of bead force with the rig filter's shape; the depth follows
//! from each scene's force–indentation curve ([`crate::predict::depth_from_force`]).

use std::sync::Arc;

use super::fig2::{PROFILE_HALF_WIDTH_UM, mirrored};
use super::fig3::window_peak_of;
use super::fig7::step_stimulus;
use super::stats::{DECIDED_SE, Paired, mean_sd, mean_trace, peaks_in, realization_run};
use super::{Check, Figure, FigureContext, FigureError, Legend, Mark, Panel, Series};
use crate::mechanics::DeformationLibrary;
use crate::predict::depth_from_force;
use crate::scene::Scene;

/// Internal pressures of panels A and D, kPa (the paper's soft worms span 0.04–16 kPa;
/// 40 kPa is the stiff worm).
pub const PRESSURES_KPA: [f64; 7] = [0.04, 0.1, 0.4, 1.6, 4.0, 16.0, 40.0];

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

/// Depths of panel C's displacement-clamped steps, µm; the force-clamped steps use the
/// soft worm's forces at these depths, so they reach the same depths in the soft worm.
pub const C_DEPTHS_UM: [f64; 4] = [2.0, 4.0, 6.0, CLAMP_DEPTH_UM];

/// Sample rate of the figure's stimuli, Hz.
const RATE_HZ: f64 = 10_000.0;

/// An on-peak with its spread across the realizations of the channel population.
#[derive(Debug, Clone, PartialEq)]
pub struct PeakStat {
    /// On-peak of the mean current over realizations (inward positive, pA, from the 5 ms
    /// before the step; [`window_peak_of`] within 100–400 ms).
    pub peak_pa: f64,
    /// SD across realizations of each realization's own on-peak, pA (the paper's ±1 SD
    /// lines of Fig 5D; 0 with one realization).
    pub sd_pa: f64,
    /// Each realization's on-peak, pA (realization k is the same population at every p,
    /// so two stats compare pairwise: [`Paired`]).
    pub peaks_pa: Vec<f64>,
    /// The deepest depth the stimulus reached, µm.
    pub depth_um: f64,
    /// Channels per realization (mean) that the stimulus drove at least half open.
    pub driven_half_open: f64,
}

/// On-peak of a depth stimulus (µm at 10 kHz, within the library's range) on `scene`:
/// the peak of the mean current and every realization's peak, from the context's
/// ensemble (same options, populations and arithmetic as [`FigureContext::predict`]).
pub fn stimulus_stat(
    ctx: &mut FigureContext,
    scene: &Scene,
    depth_um: &[f64],
    what: &str,
) -> Result<PeakStat, FigureError> {
    let run = realization_run(ctx, scene, depth_um, RATE_HZ, None, what)?;
    let currents = run.currents;
    let peaks_pa = peaks_in(&currents, RATE_HZ, 100.0, 400.0);
    let sd_pa = mean_sd(&peaks_pa).1;
    Ok(PeakStat {
        peak_pa: window_peak_of(&mean_trace(&currents), RATE_HZ, 100.0, 400.0),
        sd_pa,
        peaks_pa,
        depth_um: depth_um.iter().copied().fold(0.0, f64::max),
        driven_half_open: mean_sd(&run.driven_half_open).0,
    })
}

/// On-peak (inward, pA) of a displacement-clamped step to `depth_um`, with its SD.
pub fn displacement_stat(
    ctx: &mut FigureContext,
    scene: &Scene,
    depth_um: f64,
) -> Result<PeakStat, FigureError> {
    let w = step_stimulus(scene, depth_um)?;
    let what = format!(
        "fig5 p = {} kPa, w₀ = {depth_um} µm",
        scene.mechanics.pressure_kpa
    );
    stimulus_stat(ctx, scene, &w, &what)
}

/// On-peak (inward, pA) of a displacement-clamped step to `depth_um`.
pub fn displacement_peak(
    ctx: &mut FigureContext,
    scene: &Scene,
    depth_um: f64,
) -> Result<f64, FigureError> {
    Ok(displacement_stat(ctx, scene, depth_um)?.peak_pa)
}

/// On-peak (inward, pA) of a force-clamped step to `force_un` on the scene's library
/// `lib`, with its SD: the force follows the rig filter's step shape and the depth the
/// scene's force–indentation curve (clamped to the library's depth range).
pub fn force_stat(
    ctx: &mut FigureContext,
    scene: &Scene,
    lib: &Arc<DeformationLibrary>,
    force_un: f64,
) -> Result<PeakStat, FigureError> {
    let shape = step_stimulus(scene, 1.0)?;
    let force: Vec<f64> = shape.iter().map(|s| (s * force_un).max(0.0)).collect();
    let w = depth_from_force(lib, &force);
    let what = format!(
        "fig5 p = {} kPa, F = {force_un:.2} µN",
        scene.mechanics.pressure_kpa
    );
    stimulus_stat(ctx, scene, &w, &what)
}

/// On-peak (inward, pA) of a force-clamped step to `force_un` (see [`force_stat`]).
pub fn force_peak(
    ctx: &mut FigureContext,
    scene: &Scene,
    lib: &Arc<DeformationLibrary>,
    force_un: f64,
) -> Result<f64, FigureError> {
    Ok(force_stat(ctx, scene, lib, force_un)?.peak_pa)
}

/// Peak currents against p: (displacement clamp at [`CLAMP_DEPTH_UM`], force clamp at
/// `force_un`), one pair per pressure of `pressures_kpa`.
pub fn peaks_vs_pressure(
    ctx: &mut FigureContext,
    pressures_kpa: &[f64],
    force_un: f64,
) -> Result<Vec<(PeakStat, PeakStat)>, FigureError> {
    let mut out = Vec::new();
    for &p in pressures_kpa {
        let scene = scene_at(ctx, p);
        let lib = ctx.library(&scene.mechanics, &format!("p = {p} kPa"))?;
        let d = displacement_stat(ctx, &scene, CLAMP_DEPTH_UM)?;
        let f = force_stat(ctx, &scene, &lib, force_un)?;
        out.push((d, f));
    }
    Ok(out)
}

/// Panel C of one worm: on-peaks of the displacement-clamped steps to [`C_DEPTHS_UM`]
/// and of the force-clamped steps to `forces_un`, pA.
#[derive(Debug, Clone, PartialEq)]
pub struct ClampCurves {
    /// Displacement clamp, one per depth of [`C_DEPTHS_UM`].
    pub displacement_pa: Vec<f64>,
    /// Force clamp, one per force.
    pub force_pa: Vec<f64>,
}

impl ClampCurves {
    /// The paper's normalization of Fig 5C ("normalized by the mean peak in soft and stiff
    /// worms, respectively"), read as one scale per worm shared by both clamps: the mean of
    /// the worm's displacement-clamped on-peaks (the series both worms get at the same
    /// depths), pA. `None` unless positive.
    pub fn scale_pa(&self) -> Option<f64> {
        let n = self.displacement_pa.len();
        let m = self.displacement_pa.iter().sum::<f64>() / n.max(1) as f64;
        (n > 0 && m > 0.0).then_some(m)
    }
}

/// Panel C of the worm at `p_kpa` ([`ClampCurves`]).
pub fn clamp_curves(
    ctx: &mut FigureContext,
    p_kpa: f64,
    forces_un: &[f64],
) -> Result<ClampCurves, FigureError> {
    let scene = scene_at(ctx, p_kpa);
    let lib = ctx.library(&scene.mechanics, &format!("p = {p_kpa} kPa"))?;
    let mut displacement_pa = Vec::new();
    for &w in &C_DEPTHS_UM {
        displacement_pa.push(displacement_peak(ctx, &scene, w)?);
    }
    let mut force_pa = Vec::new();
    for &f in forces_un {
        force_pa.push(force_peak(ctx, &scene, &lib, f)?);
    }
    Ok(ClampCurves {
        displacement_pa,
        force_pa,
    })
}

/// Fig 5C's comparison: normalized stiff/soft ratios of the displacement-clamped peaks
/// (one per depth) and normalized soft/stiff ratios of the force-clamped peaks (one per
/// force); `None` if a worm's scale is not positive. The product of the two ratios at
/// the same stimulus does not depend on the scales.
pub fn normalized_ratios(soft: &ClampCurves, stiff: &ClampCurves) -> Option<(Vec<f64>, Vec<f64>)> {
    let (ns, nh) = (soft.scale_pa()?, stiff.scale_pa()?);
    let disp = soft
        .displacement_pa
        .iter()
        .zip(&stiff.displacement_pa)
        .map(|(s, h)| (h / nh) / (s / ns).max(1e-12))
        .collect();
    let force = soft
        .force_pa
        .iter()
        .zip(&stiff.force_pa)
        .map(|(s, h)| (s / ns) / (h / nh).max(1e-12))
        .collect();
    Some((disp, force))
}

fn listed(v: &[f64], digits: usize) -> String {
    v.iter()
        .map(|x| format!("{x:.digits$}"))
        .collect::<Vec<_>>()
        .join(" / ")
}

fn listed_plain(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x}"))
        .collect::<Vec<_>>()
        .join(" / ")
}

fn scale_text(c: &ClampCurves) -> String {
    c.scale_pa()
        .map_or("not positive".into(), |s| format!("{s:.1} pA"))
}

fn listed_sd(m: &[f64], sd: &[f64]) -> String {
    m.iter()
        .zip(sd)
        .map(|(m, s)| format!("{m:.1} ± {s:.1}"))
        .collect::<Vec<_>>()
        .join(" / ")
}

/// Whether a force clamp to `force_un` lies beyond the library's deepest depth, where the
/// depth is held there ([`depth_from_force`]) and the peak is only a lower bound.
pub fn clamp_is_clipped(lib: &DeformationLibrary, force_un: f64) -> bool {
    lib.force_at(lib.max_depth_um()) < force_un
}

/// How far the neurite is stretched past a threshold at one depth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stretch {
    /// Length of neurite (both sides of the bead, µm) whose largest tangential strain
    /// exceeds the threshold.
    pub above_um: f64,
    /// The largest tangential strain along the neurite.
    pub peak: f64,
}

/// The largest tangential Green–Lagrange strain of the inner surface on the top
/// generatrix (the larger eigenvalue of its (x, y) block: around and along the neurite)
/// at depth `w_um`, compared with `threshold` along the library's y grid: the length
/// above it (linear between grid points, doubled for the two sides) and the peak. To
/// first order this is the largest tangential filament force a fast step gives a channel
/// there (|Γ(0)| = 1, 𝓕 ≈ Γ̂ᵀεΓ̂ before the filament relaxes).
pub fn stretch_along_neuron(lib: &DeformationLibrary, w_um: f64, threshold: f64) -> Stretch {
    let strain: Vec<f64> = lib
        .y_um
        .iter()
        .map(|&y| {
            let f = lib.gradient(w_um, y, 0.0);
            let e = (f.transpose() * f - nalgebra::Matrix3::identity()) * 0.5;
            let (a, b, c) = (e[(0, 0)], e[(1, 1)], e[(0, 1)]);
            0.5 * (a + b) + (0.25 * (a - b) * (a - b) + c * c).sqrt()
        })
        .collect();
    let mut above_um = 0.0;
    for k in 1..strain.len() {
        let (y0, y1) = (lib.y_um[k - 1], lib.y_um[k]);
        let (s0, s1) = (strain[k - 1] - threshold, strain[k] - threshold);
        above_um += if s0 >= 0.0 && s1 >= 0.0 {
            y1 - y0
        } else if s0 >= 0.0 || s1 >= 0.0 {
            // The crossing, linear between the two points.
            (y1 - y0) * s0.max(s1) / (s0 - s1).abs()
        } else {
            0.0
        };
    }
    Stretch {
        above_um: 2.0 * above_um,
        peak: strain.iter().copied().fold(0.0, f64::max),
    }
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

    // C: peak currents against the stimulus, both clamps, soft and stiff, each worm
    // normalized by its own scale (ClampCurves::scale_pa).
    let forces: Vec<f64> = C_DEPTHS_UM.iter().map(|&w| soft.force_at(w)).collect();
    let soft_c = clamp_curves(ctx, SOFT_KPA, &forces)?;
    let stiff_c = clamp_curves(ctx, STIFF_KPA, &forces)?;
    let mut c_disp = Vec::new();
    let mut c_force = Vec::new();
    for (k, (cv, p)) in [(&soft_c, SOFT_KPA), (&stiff_c, STIFF_KPA)]
        .into_iter()
        .enumerate()
    {
        let name = if k == 0 { "soft" } else { "stiff" };
        let scale = cv.scale_pa().unwrap_or(1.0);
        c_disp.push(Series::new(
            format!("{name} (p = {p} kPa)"),
            C_DEPTHS_UM.to_vec(),
            cv.displacement_pa.iter().map(|i| i / scale).collect(),
            Mark::Line,
            k + 1,
        ));
        c_force.push(Series::new(
            format!("{name} (p = {p} kPa)"),
            forces.clone(),
            cv.force_pa.iter().map(|i| i / scale).collect(),
            Mark::Line,
            k + 1,
        ));
    }
    let ratios = normalized_ratios(&soft_c, &stiff_c);
    let last = C_DEPTHS_UM.len() - 1;
    let abs_disp_ratio = stiff_c.displacement_pa[last] / soft_c.displacement_pa[last];
    let abs_force_ratio = soft_c.force_pa[last] / stiff_c.force_pa[last].max(1e-12);

    // D: peak against p, mean ± SD across realizations.
    let pd = peaks_vs_pressure(ctx, &PRESSURES_KPA, f_clamp)?;
    let dp: Vec<f64> = pd.iter().map(|q| q.0.peak_pa).collect();
    let dsd: Vec<f64> = pd.iter().map(|q| q.0.sd_pa).collect();
    let fp: Vec<f64> = pd.iter().map(|q| q.1.peak_pa).collect();
    let fsd: Vec<f64> = pd.iter().map(|q| q.1.sd_pa).collect();
    let band = |m: &[f64], sd: &[f64], sign: f64| -> Vec<f64> {
        m.iter().zip(sd).map(|(m, s)| m + sign * s).collect()
    };
    let paper_c = "Fig 5C caption: \"The current is normalized by the mean peak in soft and \
                   stiff worms, respectively\"";
    let (disp_check, force_check) = match &ratios {
        Some((d, f)) => (
            Check {
                name: format!(
                    "Fig 5C: displacement clamp, normalized stiff/soft on-peak at w₀ = {} µm",
                    listed(&C_DEPTHS_UM, 0)
                ),
                reference: format!(
                    "{paper_c}; text: \"similar for displacement-clamped stimuli\" \
                     (Eastwood et al. 2015)"
                ),
                tolerance: "within 0.5–2 at every depth".into(),
                measured: format!(
                    "{} (absolute at {CLAMP_DEPTH_UM} µm: {:.1} pA stiff / {:.1} pA soft = \
                     {abs_disp_ratio:.2})",
                    listed(d, 2),
                    stiff_c.displacement_pa[last],
                    soft_c.displacement_pa[last]
                ),
                passed: d.iter().all(|r| (0.5..=2.0).contains(r)),
            },
            Check {
                name: format!(
                    "Fig 5C: force clamp, normalized soft/stiff on-peak at F = {} µN",
                    listed(&forces, 2)
                ),
                reference: format!(
                    "{paper_c}; text: \"responses for force-clamped stimuli widely differ for \
                     soft and stiff animals\" (Eastwood et al. 2015)"
                ),
                tolerance: "> 2 at every force".into(),
                measured: format!(
                    "{} (absolute at {:.2} µN: {:.1} pA soft / {:.2} pA stiff = \
                     {abs_force_ratio:.2})",
                    listed(f, 2),
                    forces[last],
                    soft_c.force_pa[last],
                    stiff_c.force_pa[last]
                ),
                passed: f.iter().all(|r| *r > 2.0),
            },
        ),
        None => {
            let fail = |name: &str| Check {
                name: name.into(),
                reference: paper_c.into(),
                tolerance: "a positive mean peak per worm".into(),
                measured: format!(
                    "displacement-clamped peaks soft {} pA, stiff {} pA",
                    listed(&soft_c.displacement_pa, 2),
                    listed(&stiff_c.displacement_pa, 2)
                ),
                passed: false,
            };
            (
                fail("Fig 5C: displacement clamp, normalized stiff/soft on-peak"),
                fail("Fig 5C: force clamp, normalized soft/stiff on-peak"),
            )
        }
    };
    // Paired changes between neighbouring pressures (the same populations at every p).
    let steps = |pick: fn(&(PeakStat, PeakStat)) -> &PeakStat| -> Vec<Paired> {
        pd.windows(2)
            .map(|q| Paired::of(&pick(&q[1]).peaks_pa, &pick(&q[0]).peaks_pa))
            .collect()
    };
    let d_steps = steps(|q| &q.0);
    let f_steps = steps(|q| &q.1);
    // Force clamps beyond a library's deepest depth are held there (depth_from_force):
    // those peaks are lower bounds, and no fall is decided from one.
    let clipped: Vec<bool> = libs
        .iter()
        .map(|lib| clamp_is_clipped(lib, f_clamp))
        .collect();
    let step_text = |v: &[Paired]| {
        PRESSURES_KPA
            .windows(2)
            .zip(v)
            .map(|(p, d)| format!("{} → {}: {} (z {:.1})", p[0], p[1], d.text(2), d.z()))
            .collect::<Vec<_>>()
            .join("; ")
    };
    let d_rises = d_steps.iter().all(Paired::positive);
    let f_falls = f_steps
        .iter()
        .enumerate()
        .all(|(k, d)| clipped[k] || d.negative());
    // The measured cause: how far along the neurite the stretch exceeds the gating
    // threshold g0/g1 (the tangential strain at which open and closed are equally likely).
    let scene0 = ctx.scene();
    let threshold = scene0.channels.g0 / scene0.channels.g1;
    let stretch_d: Vec<Stretch> = libs
        .iter()
        .map(|lib| stretch_along_neuron(lib, CLAMP_DEPTH_UM, threshold))
        .collect();
    let beta_dg = |st: &[Stretch]| {
        st.iter()
            .map(|s| scene0.channels.g1 * s.peak - scene0.channels.g0)
            .fold(0.0, f64::max)
    };
    let checks = vec![
        disp_check,
        force_check,
        Check {
            name: format!(
                "Fig 5D: displacement-clamped peak rises with p ({} kPa)",
                listed_plain(&PRESSURES_KPA)
            ),
            reference: "Fig 5D, text: \"the peak current increases systematically with p for \
                        displacement-clamp\""
                .into(),
            tolerance: format!(
                "every rise between neighbouring pressures decided: paired over the same \
                 populations, beyond {DECIDED_SE} standard errors"
            ),
            measured: format!(
                "{} pA (mean ± SD); paired changes {} pA",
                listed_sd(&dp, &dsd),
                step_text(&d_steps)
            ),
            passed: d_rises,
        },
        Check {
            name: format!(
                "Fig 5D: force-clamped peak falls with p ({} kPa)",
                listed_plain(&PRESSURES_KPA)
            ),
            reference: "Fig 5D, text: \"and has the opposite behavior for force-clamped stimuli\""
                .into(),
            tolerance: format!(
                "every fall between neighbouring pressures decided (beyond {DECIDED_SE} SE, \
                 paired), the lower-pressure end of each step not clipped"
            ),
            measured: format!(
                "{} pA (mean ± SD; clipped, lower bounds: {}); paired changes {} pA",
                listed_sd(&fp, &fsd),
                PRESSURES_KPA
                    .iter()
                    .zip(&clipped)
                    .filter(|(_, c)| **c)
                    .map(|(p, _)| format!("{p} kPa"))
                    .collect::<Vec<_>>()
                    .join(", "),
                step_text(&f_steps)
            ),
            passed: f_falls,
        },
    ];
    let held: Vec<String> = PRESSURES_KPA
        .iter()
        .zip(&libs)
        .zip(&clipped)
        .filter(|(_, c)| **c)
        .map(|((p, lib), _)| {
            format!(
                "{p} kPa (F({:.0} µm) = {:.2} µN)",
                lib.max_depth_um(),
                lib.force_at(lib.max_depth_um())
            )
        })
        .collect();
    let held_text = if held.is_empty() {
        String::new()
    } else {
        format!(
            " The {f_clamp:.2} µN force clamp would indent deeper than the libraries' {w:.0} µm \
             at p = {}: there the depth is held at {w:.0} µm (open circles in D), so those \
             force-clamped peaks are lower bounds and the check decides no fall from them. A \
             deeper library would not reach them: at 0.04 kPa the force at 12 µm is still about \
             1.1 µN (docs/VALIDATION.md, robustness grid), and the bead's radius is 10 µm.",
            held.join(", "),
            w = ctx.options.w_max_um,
        )
    };
    let driven = |pick: fn(&(PeakStat, PeakStat)) -> f64| {
        pd.iter()
            .map(|q| format!("{:.1}", pick(q)))
            .collect::<Vec<_>>()
            .join(" / ")
    };
    let driven_d = driven(|q| q.0.driven_half_open);
    let driven_f = driven(|q| q.1.driven_half_open);
    // Current per driven channel: the peak over the count, over every stimulus of D.
    let per_channel: Vec<f64> = pd
        .iter()
        .flat_map(|q| {
            [
                (q.0.peak_pa, q.0.driven_half_open),
                (q.1.peak_pa, q.1.driven_half_open),
            ]
        })
        .filter(|(_, n)| *n > 0.0)
        .map(|(i, n)| i / n)
        .collect();
    let (pc_lo, pc_hi) = per_channel
        .iter()
        .fold((f64::INFINITY, 0.0f64), |m, &x| (m.0.min(x), m.1.max(x)));
    let d_cause = format!(
        " Measured cause of D's shape: the channels act as a threshold switch, and the peak \
         counts the channels a step drives open. With g0 = {g0}, g1 = {g1} the half-activation \
         stretch is g0/g1 = {threshold:.4}, while an {CLAMP_DEPTH_UM} µm step stretches the \
         neurite by up to {peaks_d} (the largest tangential Green–Lagrange strain on the top \
         generatrix at p = {pp} kPa), so βΔG reaches −{bdg:.0} k_BT: a channel whose filament \
         is stretched past threshold opens fully, one below it hardly at all. The channels per \
         realization that a stimulus drives at least half open are {driven_d} under the \
         displacement clamp and {driven_f} under the force clamp, and every peak of D is \
         {pc_lo:.2}–{pc_hi:.2} pA per such channel (i_o = {io} pA, i_s/i_o = {isr}): both curves \
         have the shape of those counts. Which \
         channels cross is set by each channel's angle and filament direction, not by the \
         dimple's extent: the length of neurite whose largest tangential strain exceeds g0/g1 \
         is {len_d} µm (displacement clamp), which does not follow the peaks.",
        g0 = scene0.channels.g0,
        g1 = scene0.channels.g1,
        bdg = beta_dg(&stretch_d),
        peaks_d = stretch_d
            .iter()
            .map(|s| format!("{:.3}", s.peak))
            .collect::<Vec<_>>()
            .join(" / "),
        len_d = stretch_d
            .iter()
            .map(|s| format!("{:.0}", s.above_um))
            .collect::<Vec<_>>()
            .join(" / "),
        io = scene0.channels.i_open_pa,
        isr = scene0.channels.i_sub_ratio,
        pp = listed_plain(&PRESSURES_KPA),
    );
    let (nd, nf) = ratios.clone().unwrap_or_default();
    let caption = format!(
        "Paper Fig 5: with E and t fixed, the slope of the force–indentation curve falls with the \
         internal pressure p (A; soft worms p ≈ 1.6 kPa, ~4 % of the stiff worms' 40 kPa); the \
         profiles of soft and stiff worms differ little under displacement clamp and widely under \
         force clamp (B); so, with the current of each worm type normalized by its mean peak, the \
         displacement-clamped currents are similar and the force-clamped ones very different (C, \
         Eastwood et al. 2015); and the peak rises with p under displacement clamp and falls under \
         force clamp (D, mean ± SD). Experimental dots are not drawn. Here (preset {preset}, {n} \
         realizations, the same channel populations at every p; only p changes): F({CLAMP_DEPTH_UM} \
         µm) is {stiffness_ratio:.1}× larger for the stiff worm; the largest force clamp, \
         F = {f_clamp:.2} µN (the soft worm's force at {CLAMP_DEPTH_UM} µm), indents the stiff worm \
         only {w_stiff_force:.2} µm. C: displacement-clamped steps to {cd} µm, force-clamped steps \
         to the soft worm's forces at those depths ({cf} µN); on-peaks soft {sd} / {sf} pA, stiff \
         {hd} / {hf} pA (displacement / force). Each worm's currents are divided by its mean \
         displacement-clamped peak ({ns} soft, {nh} stiff; the paper does not say over \
         which stimuli its mean is taken; any one scale per worm leaves the product of the two \
         ratios below unchanged): normalized stiff/soft under displacement clamp {nd}, soft/stiff \
         under force clamp {nf}. In absolute pA the stiff worm gives {abs_disp_ratio:.2}× the soft \
         worm's current at {CLAMP_DEPTH_UM} µm and the soft worm {abs_force_ratio:.2}× the stiff \
         worm's at {f_clamp:.2} µN: the force clamp separates the worms \
         {sep:.1}× more than the displacement clamp. D: against p = {pp} kPa, displacement clamp \
         ({CLAMP_DEPTH_UM} µm) {dps} pA, force clamp ({f_clamp:.2} µN) {fps} pA (mean ± SD of the \
         realizations' peaks; dashed lines ± SD).{held_text}{d_cause} The panel beside D draws \
         those counts against p.",
        preset = ctx.options.preset,
        n = ctx.options.realizations,
        cd = listed(&C_DEPTHS_UM, 0),
        cf = listed(&forces, 2),
        sd = listed(&soft_c.displacement_pa, 1),
        sf = listed(&soft_c.force_pa, 1),
        hd = listed(&stiff_c.displacement_pa, 1),
        hf = listed(&stiff_c.force_pa, 2),
        ns = scale_text(&soft_c),
        nh = scale_text(&stiff_c),
        nd = listed(&nd, 2),
        nf = listed(&nf, 2),
        sep = abs_disp_ratio * abs_force_ratio,
        pp = listed_plain(&PRESSURES_KPA),
        dps = listed_sd(&dp, &dsd),
        fps = listed_sd(&fp, &fsd),
    );
    let mut d_series = Vec::new();
    for (k, (label, m, sd)) in [
        (
            format!("displacement clamp ({CLAMP_DEPTH_UM} µm)"),
            &dp,
            &dsd,
        ),
        (format!("force clamp ({f_clamp:.2} µN)"), &fp, &fsd),
    ]
    .into_iter()
    .enumerate()
    {
        d_series.push(Series::new(
            label,
            PRESSURES_KPA.to_vec(),
            m.clone(),
            Mark::Line,
            k + 1,
        ));
        for sign in [1.0, -1.0] {
            d_series.push(Series::new(
                "",
                PRESSURES_KPA.to_vec(),
                band(m, sd, sign),
                Mark::Dashed,
                k + 1,
            ));
        }
    }
    let (bp, bv): (Vec<f64>, Vec<f64>) = PRESSURES_KPA
        .iter()
        .zip(&fp)
        .zip(&clipped)
        .filter(|(_, c)| **c)
        .map(|((p, f), _)| (*p, *f))
        .unzip();
    if !bp.is_empty() {
        d_series.push(Series::new(
            "lower bound (depth held at the library's end)",
            bp,
            bv,
            Mark::OpenPoints,
            2,
        ));
    }
    let count_series = vec![
        Series::new(
            format!("displacement clamp ({CLAMP_DEPTH_UM} µm)"),
            PRESSURES_KPA.to_vec(),
            pd.iter().map(|q| q.0.driven_half_open).collect(),
            Mark::Line,
            1,
        ),
        Series::new(
            format!("force clamp ({f_clamp:.2} µN)"),
            PRESSURES_KPA.to_vec(),
            pd.iter().map(|q| q.1.driven_half_open).collect(),
            Mark::Line,
            2,
        ),
    ];
    Ok(Figure {
        id: "fig5",
        attachments: Vec::new(),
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
                title: "C (top)  force clamp: normalized on-peak".into(),
                x_label: "F (µN)".into(),
                y_label: "I_peak / mean peak of the worm".into(),
                series: c_force,
                legend: Legend::UpperRight,
                ..Panel::default()
            },
            Panel {
                title: "C (bottom)  displacement clamp: normalized on-peak".into(),
                x_label: "w₀ (µm)".into(),
                y_label: "I_peak / mean peak of the worm".into(),
                series: c_disp,
                ..Panel::default()
            },
            Panel {
                title: "D  on-peak against p (± SD dashed)".into(),
                x_label: "p (kPa)".into(),
                y_label: "I_peak (pA)".into(),
                series: d_series,
                log_x: true,
                legend: Legend::Auto,
                ..Panel::default()
            },
            Panel {
                title: "channels driven half open (model, the cause of D)".into(),
                x_label: "p (kPa)".into(),
                y_label: "channels per realization".into(),
                series: count_series,
                log_x: true,
                legend: Legend::Auto,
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
    fn normalized_ratios_divide_each_worm_by_its_mean_displacement_peak() {
        let soft = ClampCurves {
            displacement_pa: vec![2.0, 4.0, 6.0, 8.0],
            force_pa: vec![2.0, 4.0, 6.0, 8.0],
        };
        let stiff = ClampCurves {
            displacement_pa: vec![4.0, 8.0, 12.0, 16.0],
            force_pa: vec![0.5, 1.0, 1.5, 2.0],
        };
        assert_eq!(soft.scale_pa(), Some(5.0));
        assert_eq!(stiff.scale_pa(), Some(10.0));
        let (d, f) = normalized_ratios(&soft, &stiff).unwrap();
        // Same shape under displacement clamp: ratio 1 at every depth.
        assert!(d.iter().all(|r| (r - 1.0).abs() < 1e-12), "{d:?}");
        // Force clamp: (2/5)/(0.5/10) = 8 at every force.
        assert!(f.iter().all(|r| (r - 8.0).abs() < 1e-12), "{f:?}");
        // The product of the two ratios does not depend on the scales: absolute
        // stiff/soft 2 under displacement clamp times soft/stiff 4 under force clamp.
        for k in 0..4 {
            assert!((d[k] * f[k] - 8.0).abs() < 1e-12);
        }
        let dead = ClampCurves {
            displacement_pa: vec![0.0; 4],
            force_pa: vec![1.0; 4],
        };
        assert_eq!(dead.scale_pa(), None);
        assert!(normalized_ratios(&soft, &dead).is_none());
    }
}
