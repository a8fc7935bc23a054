//! Fig 7A–D: effect of the bead radius — profiles, force–indentation with the Eq 12
//! curves, normalized force, and the peak current.

use super::fig2::{PROFILE_HALF_WIDTH_UM, depth_index, eq12_deviation, inner_profile, mirrored};
use super::fig3::{window_peak, window_peak_of};
use super::stats::{DECIDED_SE, Paired, mean_trace, peaks_in, realization_currents};
use super::{Check, Figure, FigureContext, FigureError, Mark, Panel, Series};
use crate::mechanics::reference::eq12_force_un;

/// Bead radii of the figure, µm (the paper's 3–10 µm range).
pub const BEAD_RADII_UM: [f64; 3] = [3.0, 5.0, 10.0];

/// Depth of the profiles of panel A, µm (and the deeper step of panel D).
pub const STEP_DEPTH_UM: f64 = 8.0;

/// Step depths of panel D, µm: 4 µm, below the saturation of the channels under the bead,
/// and 8 µm, where they saturate with the calibration g1 = 1500.
pub const PEAK_DEPTHS_UM: [f64; 2] = [4.0, 8.0];
/// Depth at which panel C normalizes every curve, µm: F(w₀)/F(8 µm). The paper's F_max is
/// each curve's largest force; a fixed depth keeps a curve that snaps beyond it (R_b = 3
/// µm between 8 and 8.5 µm) from moving every other point of that curve.
pub const NORM_DEPTH_UM: f64 = 8.0;

/// Pressures of panel D, kPa (soft and stiff worm).
pub const PEAK_PRESSURES_KPA: [f64; 2] = [1.6, 40.0];

/// Panel D's peak currents for one (pressure, step depth) against the bead radius.
#[derive(Debug, Clone, PartialEq)]
pub struct PeakCurve {
    /// Pressure, kPa.
    pub p_kpa: f64,
    /// Step depth, µm.
    pub depth_um: f64,
    /// Bead radii whose mechanics solved, µm.
    pub radii_um: Vec<f64>,
    /// On-peak (inward, pA) of the mean current at each of `radii_um`.
    pub peaks_pa: Vec<f64>,
    /// Each realization's on-peak at each of `radii_um` (the same populations at every
    /// radius), pA.
    pub realization_peaks_pa: Vec<Vec<f64>>,
    /// Bead radii left out because the mechanics did not converge, µm.
    pub left_out_um: Vec<f64>,
}

impl PeakCurve {
    /// The peaks over the peak at R_b = 5 µm (`None` if 5 µm is not among the radii).
    pub fn normalized(&self) -> Option<Vec<f64>> {
        let k = self.radii_um.iter().position(|&r| r == 5.0)?;
        let p5 = self.peaks_pa[k];
        (p5 > 0.0).then(|| self.peaks_pa.iter().map(|p| p / p5).collect())
    }

    /// Whether the peak strictly rises with R_b over the radii that solved (two at least).
    pub fn rises(&self) -> bool {
        self.peaks_pa.len() >= 2 && self.peaks_pa.windows(2).all(|q| q[1] > q[0])
    }

    /// The paired change of the on-peak from the smallest to the largest radius that
    /// solved (`None` with fewer than two).
    pub fn smallest_to_largest(&self) -> Option<Paired> {
        let (a, b) = (
            self.realization_peaks_pa.first()?,
            self.realization_peaks_pa.last()?,
        );
        (self.realization_peaks_pa.len() >= 2).then(|| Paired::of(b, a))
    }
}

/// F/F_max of a force–indentation curve: each force over the curve's largest (the paper's
/// "force normalized by its maximum value", Fig 7C); an all-zero curve stays zero.
pub fn normalized_force(force_un: &[f64]) -> Vec<f64> {
    let f_max = force_un.iter().copied().fold(0.0f64, f64::max);
    force_un
        .iter()
        .map(|f| if f_max > 0.0 { f / f_max } else { 0.0 })
        .collect()
}

/// The largest difference of F/F_max between two bead radii (Fig 7C).
#[derive(Debug, Clone, PartialEq)]
pub struct ForceSpread {
    /// Largest |F_a/F_max,a − F_b/F_max,b| over the depths compared.
    pub spread: f64,
    /// The two bead radii where it occurs, µm.
    pub radii_um: (f64, f64),
    /// The depth where it occurs, µm.
    pub w_um: f64,
}

/// The force of a curve at `w_um`, linear between its depths (clamped to its range).
fn force_at(w: &[f64], f: &[f64], w_um: f64) -> f64 {
    let k = w.partition_point(|&x| x < w_um);
    if k == 0 {
        return f.first().copied().unwrap_or(0.0);
    }
    if k >= w.len() {
        return f.last().copied().unwrap_or(0.0);
    }
    let s = (w_um - w[k - 1]) / (w[k] - w[k - 1]);
    f[k - 1] + s * (f[k] - f[k - 1])
}

/// Fig 7C's spread: every curve `(R_b µm, w₀ µm, F µN)` is cut to 0 < w₀ ≤ `w_cut_um` and
/// normalized by its largest force there; the result is the largest difference between
/// two curves at the depths of the first curve (`None` with fewer than two curves).
pub fn normalized_force_spread(
    curves: &[(f64, Vec<f64>, Vec<f64>)],
    w_cut_um: f64,
) -> Option<ForceSpread> {
    if curves.len() < 2 {
        return None;
    }
    let grid: Vec<f64> = curves[0]
        .1
        .iter()
        .copied()
        .filter(|&w| w > 0.0 && w <= w_cut_um + 1e-9)
        .collect();
    let norm: Vec<Vec<f64>> = curves
        .iter()
        .map(|(_, w, f)| {
            let at: Vec<f64> = grid.iter().map(|&x| force_at(w, f, x)).collect();
            normalized_force(&at)
        })
        .collect();
    let mut worst = ForceSpread {
        spread: 0.0,
        radii_um: (curves[0].0, curves[1].0),
        w_um: grid.first().copied().unwrap_or(0.0),
    };
    for a in 0..curves.len() {
        for b in a + 1..curves.len() {
            for (k, &w) in grid.iter().enumerate() {
                let d = (norm[a][k] - norm[b][k]).abs();
                if d > worst.spread {
                    worst = ForceSpread {
                        spread: d,
                        radii_um: (curves[a].0, curves[b].0),
                        w_um: w,
                    };
                }
            }
        }
    }
    Some(worst)
}

/// A force–indentation curve over its force at `w_ref_um` (linear between depths); zero
/// where that force is not positive.
pub fn force_over_reference(w_um: &[f64], force_un: &[f64], w_ref_um: f64) -> Vec<f64> {
    let f_ref = force_at(w_um, force_un, w_ref_um);
    force_un
        .iter()
        .map(|f| if f_ref > 0.0 { f / f_ref } else { 0.0 })
        .collect()
}

/// A snap of the wall: where the force first falls, and by how much.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Snap {
    /// The last depth before the fall, µm.
    pub before_um: f64,
    /// The first depth after it, µm.
    pub after_um: f64,
    /// The force at those depths, µN.
    pub force_before_un: f64,
    /// The force after the fall, µN.
    pub force_after_un: f64,
}

/// The first fall of a force–indentation curve (`None` if the force never falls).
pub fn first_snap(w_um: &[f64], force_un: &[f64]) -> Option<Snap> {
    (1..force_un.len().min(w_um.len()))
        .find(|&k| force_un[k] < force_un[k - 1])
        .map(|k| Snap {
            before_um: w_um[k - 1],
            after_um: w_um[k],
            force_before_un: force_un[k - 1],
            force_after_un: force_un[k],
        })
}

/// The first depth at which a force–indentation curve falls below its value at the
/// previous depth (a snap of the wall), µm; `None` if the force never falls.
pub fn first_force_drop_um(w_um: &[f64], force_un: &[f64]) -> Option<f64> {
    (1..force_un.len().min(w_um.len()))
        .find(|&k| force_un[k] < force_un[k - 1])
        .map(|k| w_um[k])
}

/// On-peak of a step to `depth_um` at pressure `p_kpa` for each of `radii_um`; a radius
/// whose mechanics does not converge is left out (and listed), other errors are returned.
pub fn peak_curve(
    ctx: &mut FigureContext,
    radii_um: &[f64],
    depth_um: f64,
    p_kpa: f64,
) -> Result<PeakCurve, FigureError> {
    let base = ctx.scene();
    let w = step_stimulus(&base, depth_um)?;
    let mut curve = PeakCurve {
        p_kpa,
        depth_um,
        radii_um: Vec::new(),
        peaks_pa: Vec::new(),
        realization_peaks_pa: Vec::new(),
        left_out_um: Vec::new(),
    };
    for &rb in radii_um {
        let mut scene = base.clone();
        scene.mechanics.bead_radius_um = rb;
        scene.mechanics.pressure_kpa = p_kpa;
        let label = format!("fig7 R_b = {rb} µm, p = {p_kpa} kPa");
        match realization_currents(ctx, &scene, &w, 10_000.0, None, &label) {
            Ok(c) => {
                curve.radii_um.push(rb);
                curve
                    .peaks_pa
                    .push(window_peak_of(&mean_trace(&c), 10_000.0, 100.0, 400.0));
                curve
                    .realization_peaks_pa
                    .push(peaks_in(&c, 10_000.0, 100.0, 400.0));
            }
            // A bead the mechanics cannot indent that deep (Newton does not converge, or no
            // equilibrium exists at the next load step) is left out and named in the caption.
            Err(FigureError::Mechanics {
                source:
                    crate::mechanics::SolveError::NoConvergence { .. }
                    | crate::mechanics::SolveError::NoEquilibrium { .. },
                ..
            }) => curve.left_out_um.push(rb),
            Err(e) => return Err(e),
        }
    }
    Ok(curve)
}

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
    let mut forces: Vec<(f64, Vec<f64>, Vec<f64>)> = Vec::new();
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
        let norm = force_over_reference(&lib.w_um, &lib.force_un, NORM_DEPTH_UM);
        forces.push((rb, lib.w_um.clone(), lib.force_un.clone()));
        c.push(Series::new(
            format!("R_b = {rb} µm"),
            lib.w_um.clone(),
            norm,
            Mark::Line,
            k + 1,
        ));
    }
    // C: F/F(NORM_DEPTH_UM) compared over 0 < w₀ ≤ NORM_DEPTH_UM (where every curve is
    // normalized by a force it reaches on the same branch); a snap is reported apart.
    let spread = normalized_force_spread(&forces, NORM_DEPTH_UM);
    let spread_value = spread.as_ref().map(|s| s.spread);
    let spread_text = match &spread {
        Some(s) => format!(
            "largest spread {:.3} (R_b {} vs {} µm at w₀ = {:.2} µm)",
            s.spread, s.radii_um.0, s.radii_um.1, s.w_um
        ),
        None => "fewer than two bead radii solved".into(),
    };
    let w_common = forces
        .iter()
        .map(|c| c.1.last().copied().unwrap_or(0.0))
        .fold(f64::INFINITY, f64::min);
    let by_max = normalized_force_spread(&forces, w_common);
    let snaps: Vec<(f64, Snap)> = forces
        .iter()
        .filter_map(|(rb, w, f)| first_snap(w, f).map(|s| (*rb, s)))
        .collect();
    let snap_before_norm = snaps
        .iter()
        .any(|(_, s)| s.after_um <= NORM_DEPTH_UM + 1e-9);
    let snap_text = if snaps.is_empty() {
        " No curve snaps (every force rises with w₀).".to_string()
    } else {
        format!(
            " Finding: the wall snaps for {}. Past w₀ ≈ R_b (the wall under a small bead wraps \
             around it) the contact jumps to a new branch with a lower force, after which the \
             force rises again at the old slope. Normalized by each curve's largest force (the \
             paper's F_max) this snap lowers that curve's F_max and lifts all its points: \
             spread {} over 0–{w_common:.0} µm, which is why C normalizes at a fixed w₀. The \
             snap is the mechanics', not our solver's: the CalculiX peer deck \
             (`peer/calculix` in the shared reference set, C3D8I, the bead meshed to 110° from the pole, `--Rb 3`; \
             tests/data/calculix/rb3_snap.json) follows the same branch with surface-to-surface \
             contact and snaps between 7.75 and 8.0 µm, 9.65 → 9.15 µN (−5.2 %), within 0.5 % \
             of our forces before it; with node-to-surface contact it loses convergence at \
             7.3–7.4 µm (h = 1.0 and 0.5 µm), where the force still rises. Our standard preset \
             snaps between 8.25 and 8.5 µm (10.41 → 9.48 µN). The paper's R_b = 3 µm curve has \
             no visible snap; Eq 12 has none.",
            snaps
                .iter()
                .map(|(rb, s)| format!(
                    "R_b = {rb} µm between {:.2} and {:.2} µm ({:.2} → {:.2} µN, {:+.1} %)",
                    s.before_um,
                    s.after_um,
                    s.force_before_un,
                    s.force_after_un,
                    100.0 * (s.force_after_un / s.force_before_un - 1.0)
                ))
                .collect::<Vec<_>>()
                .join("; "),
            by_max.map_or("n/a".into(), |s| format!(
                "{:.3} (R_b {} vs {} µm at {:.2} µm)",
                s.spread, s.radii_um.0, s.radii_um.1, s.w_um
            )),
        )
    };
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
    let mut curves = Vec::new();
    for &p in &PEAK_PRESSURES_KPA {
        for &d in &PEAK_DEPTHS_UM {
            curves.push(peak_curve(ctx, &BEAD_RADII_UM, d, p)?);
        }
    }
    let mut d_series = Vec::new();
    let mut d_notes = Vec::new();
    for cv in &curves {
        let label = format!("p = {} kPa, {} µm", cv.p_kpa, cv.depth_um);
        let pk = cv
            .peaks_pa
            .iter()
            .map(|x| format!("{x:.1}"))
            .collect::<Vec<_>>()
            .join(" / ");
        let rr = cv
            .radii_um
            .iter()
            .map(|x| format!("{x}"))
            .collect::<Vec<_>>()
            .join(" / ");
        let mut note = format!("{label}: {pk} pA at R_b = {rr} µm");
        if let Some(norm) = cv.normalized() {
            let nn = norm
                .iter()
                .map(|x| format!("{x:.3}"))
                .collect::<Vec<_>>()
                .join(" / ");
            note.push_str(&format!(" (normalized {nn})"));
            let mark = if cv.depth_um < STEP_DEPTH_UM {
                Mark::Line
            } else {
                Mark::Dashed
            };
            let colour = if cv.p_kpa < 10.0 { 1 } else { 2 };
            d_series.push(Series::new(
                label,
                cv.radii_um.clone(),
                norm.clone(),
                mark,
                colour,
            ));
            d_series.push(Series::new(
                "",
                cv.radii_um.clone(),
                norm,
                Mark::Points,
                colour,
            ));
        }
        note.push_str(if cv.rises() {
            ", rises"
        } else {
            ", does not rise"
        });
        if !cv.left_out_um.is_empty() {
            note.push_str(&format!(
                "; R_b = {:?} µm left out (mechanics did not converge)",
                cv.left_out_um
            ));
        }
        d_notes.push(note);
    }
    let d_text = d_notes.join("; ");
    // The paper's claim is the rise from 3 to 10 µm: decided, paired, at the shallow depth.
    let shallow_rises = curves
        .iter()
        .filter(|c| c.depth_um < STEP_DEPTH_UM)
        .all(|c| c.smallest_to_largest().is_some_and(|d| d.positive()));
    let decided_text = curves
        .iter()
        .map(|c| {
            format!(
                "p {} kPa, {} µm: {}",
                c.p_kpa,
                c.depth_um,
                c.smallest_to_largest().map_or("n/a".into(), |d| format!(
                    "{} pA (z {:.1})",
                    d.text(2),
                    d.z()
                ))
            )
        })
        .collect::<Vec<_>>()
        .join("; ");
    // p-dependence: the relative rise from 5 µm to the largest bead at the shallow depth
    // differs between the pressures.
    let rise_10 = |c: &PeakCurve| {
        c.normalized()
            .and_then(|n| n.last().copied())
            .map(|x| x - 1.0)
    };
    let shallow: Vec<Option<f64>> = curves
        .iter()
        .filter(|c| c.depth_um < STEP_DEPTH_UM)
        .map(rise_10)
        .collect();
    let p_dependent = match shallow.as_slice() {
        [Some(a), Some(b)] => (a - b).abs() > 0.02,
        _ => false,
    };
    let rises_text = curves
        .iter()
        .map(|c| {
            format!(
                "p {} kPa, {} µm: {}",
                c.p_kpa,
                c.depth_um,
                rise_10(c)
                    .map(|r| format!("{:+.1} %", r * 100.0))
                    .unwrap_or("n/a".into())
            )
        })
        .collect::<Vec<_>>()
        .join("; ");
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
            name: format!(
                "Fig 7C: F/F(w₀ = {NORM_DEPTH_UM} µm) independent of R_b over 0 < w₀ ≤ \
                 {NORM_DEPTH_UM} µm"
            ),
            reference: "Fig 7C caption: \"The ratio F(w_0)/F_max of the force normalized by \
                        its maximum value is essentially independent of R_b\" (Eq 12's ratio \
                        does not depend on R_b at all)"
                .into(),
            tolerance: "0.05 absolute, and no curve snaps before the normalizing depth".into(),
            measured: spread_text.clone(),
            passed: spread_value.is_some_and(|s| s <= 0.05) && !snap_before_norm,
        },
        Check {
            name: format!(
                "Fig 7D: on-peak of a {} µm step rises with R_b at p = {} kPa",
                PEAK_DEPTHS_UM[0],
                listed(&PEAK_PRESSURES_KPA, "")
            ),
            reference: "Fig 7D, text: ~20 % from 3 to 10 µm".into(),
            tolerance: format!(
                "the peak at the largest radius above the smallest's, paired over the same \
                 populations beyond {DECIDED_SE} standard errors, at both pressures"
            ),
            measured: format!("{d_text}; paired change smallest → largest radius: {decided_text}"),
            passed: shallow_rises,
        },
        Check {
            name: format!(
                "Fig 7D: the rise depends on p ({} µm step, R_b 5 → 10 µm)",
                PEAK_DEPTHS_UM[0]
            ),
            reference: "Fig 7D caption: \"in a p-dependent manner\"".into(),
            tolerance: "relative rises differ by more than 2 points".into(),
            measured: rises_text.clone(),
            passed: p_dependent,
        },
    ];
    let caption = format!(
        "Paper Fig 7 shows that in a pressurized shell a larger bead widens the dimple (A) and \
         stiffens the force–indentation curve, which follows Eq 12 (B); the normalized force \
         F/F_max barely depends on R_b (C); and the peak current rises with R_b in a p-dependent \
         manner, by ~20 % from R_b = 3 to 10 µm (D, normalized at 5 µm). Here (preset {preset}, {n} realizations): worst deviation from \
         Eq 12 {wd:.1} % ({dl}); C, F/F({NORM_DEPTH_UM} µm) over 0–{NORM_DEPTH_UM} µm: \
         {spread_text}.{snap_text} D, on-peak of steps to \
         {d1} and {d2} µm at p = {p1} and {p2} kPa: {d_text}. Rise from R_b = 5 to 10 µm: \
         {rises_text} (paper ≈ 20 % from 3 to 10 µm). Solid lines {d1} µm, dashed {d2} µm, where \
         the channels under the bead saturate (g1 = 1500): the rise shrinks at the low pressure \
         and reverses at 40 kPa (the wider dimple adds few channels to those already open; \
         why the peak falls is not analysed here).{left_out}{unpressurized}{failures} Profiles are of the inner surface.",
        preset = ctx.options.preset,
        n = ctx.options.realizations,
        wd = worst_dev * 100.0,
        dl = checks[0].measured,
        left_out = if curves.iter().any(|c| !c.left_out_um.is_empty()) {
            " Radii whose mechanics did not converge are left out of D."
        } else {
            ""
        },
        d1 = PEAK_DEPTHS_UM[0],
        d2 = PEAK_DEPTHS_UM[1],
        p1 = PEAK_PRESSURES_KPA[0],
        p2 = PEAK_PRESSURES_KPA[1],
    );
    Ok(Figure {
        id: "fig7",
        attachments: Vec::new(),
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
                title: format!("C  force normalized at w₀ = {NORM_DEPTH_UM} µm"),
                x_label: "w₀ (µm)".into(),
                y_label: format!("F / F({NORM_DEPTH_UM} µm)"),
                series: c,
                ..Panel::default()
            },
            Panel {
                title: "D  peak current (normalized at R_b = 5 µm)".into(),
                x_label: "R_b (µm)".into(),
                y_label: "I_peak / I_peak(5 µm)".into(),
                series: d_series,
                ..Panel::default()
            },
        ],
        columns: 2,
        checks,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Eq 12 curves (p = 40 kPa, R = 24.5 µm) on the figure's depth grid.
    fn eq12_curve(rb: f64) -> (f64, Vec<f64>, Vec<f64>) {
        let w: Vec<f64> = (0..=20).map(|k| 0.5 * k as f64).collect();
        let f = w
            .iter()
            .map(|&w| eq12_force_un(0.04, 24.5, rb, w))
            .collect();
        (rb, w, f)
    }

    #[test]
    fn eq12_curves_normalize_onto_one_curve() {
        // Eq 12 factorizes: F/F_max = w(1 + α₃w/R) / (w_max(1 + α₃w_max/R)) for every R_b.
        let curves: Vec<_> = BEAD_RADII_UM.iter().map(|&rb| eq12_curve(rb)).collect();
        let s = normalized_force_spread(&curves, 10.0).unwrap();
        assert!(s.spread < 1e-12, "{s:?}");
        let n = normalized_force(&curves[0].2);
        let expect = 4.0 * (1.0 + 0.66 * 4.0 / 24.5) / (10.0 * (1.0 + 0.66 * 10.0 / 24.5));
        assert!((n[8] - expect).abs() < 1e-12, "{} vs {expect}", n[8]);
        assert!(
            curves
                .iter()
                .all(|c| first_force_drop_um(&c.1, &c.2).is_none())
        );
    }

    #[test]
    fn a_snap_lowers_f_max_and_is_found() {
        let mut curves: Vec<_> = BEAD_RADII_UM.iter().map(|&rb| eq12_curve(rb)).collect();
        // R_b = 3 µm: from 8.5 µm on, the force is 10 % lower (a snap at 8.5 µm).
        let (_, ws, fs) = &mut curves[0];
        for (w, f) in ws.iter().zip(fs.iter_mut()) {
            if *w >= 8.5 {
                *f *= 0.9;
            }
        }
        assert_eq!(first_force_drop_um(&curves[0].1, &curves[0].2), Some(8.5));
        let s = normalized_force_spread(&curves, 10.0).unwrap();
        // At 8 µm the snapped curve reads F(8)/(0.9 F(10)) against F(8)/F(10).
        let r = eq12_force_un(0.04, 24.5, 3.0, 8.0) / eq12_force_un(0.04, 24.5, 3.0, 10.0);
        assert!((s.spread - (r / 0.9 - r)).abs() < 1e-12, "{s:?}");
        assert_eq!(s.w_um, 8.0);
        assert_eq!(s.radii_um.0, 3.0);
        // Before the snap the curves agree again.
        assert!(normalized_force_spread(&curves, 8.0).unwrap().spread < 1e-12);
        assert!(normalized_force_spread(&curves[..1], 10.0).is_none());
        assert_eq!(normalized_force(&[0.0, 0.0]), vec![0.0, 0.0]);
    }
}
