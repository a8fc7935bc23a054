//! Fig 6A–B: the longitudinal extension y_h of the dimple (where the vertical deformation
//! falls to half its value under the bead) against p/E for several shell thicknesses t,
//! and against p/(Et), where the curves should collapse (stretching and pressure
//! dominate bending).
//!
//! Panel C: the energy balance at w0 = [`DEPTH_UM`] against p/E (t = 1 µm): the elastic
//! energy ΔE_el, the pressure's share −W_p (its work p|ΔV|, less the open end's edge term
//! where the mesh is truncated, `mechanics::energy`) and the energy of the strain increment
//! alone, each over the bead's work W = ∫F dw0 (W = ΔE_el − W_p, checked).
//!
//! Each (p, t) is its own mechanics scene (E fixed), solved on the run's preset and cached.

use super::{Check, Figure, FigureContext, FigureError, Legend, Mark, Panel, Series};
use crate::mechanics::study::{Profile, trapezoid_error_pj};

/// Shell thicknesses of the figure, µm (the worm's is 1 µm).
pub const THICKNESSES_UM: [f64; 3] = [0.5, 1.0, 2.0];
/// Internal pressures, kPa (p/E from 10⁻⁵ to 10⁻² at E = 4 MPa: the bending-dominated
/// end, the crossover near 10⁻⁴ and the stretching-dominated end).
pub const PRESSURES_KPA: [f64; 7] = [0.04, 0.1, 0.4, 1.0, 4.0, 10.0, 40.0];
/// Depth at which y_h is measured, µm.
pub const DEPTH_UM: f64 = 5.0;

/// Shell thickness of panel C, µm.
pub const ENERGY_THICKNESS_UM: f64 = 1.0;

/// The energy balance of one scene at [`DEPTH_UM`], each over the bead's work W.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnergyShares {
    /// Pressure, kPa.
    pub p_kpa: f64,
    /// The bead's work W = ∫F dw0 (trapezoid on the library's depth grid), pJ.
    pub work_pj: f64,
    /// ΔE_el / W (relative to the pressurized state; negative where the bead relaxes the
    /// pre-stretched wall more than it strains it).
    pub elastic: f64,
    /// −W_p / W: the pressure's work on the shell (p|ΔV| less the open end's edge term).
    pub pressure: f64,
    /// ψ(ΔE) / W: the energy of the strain increment alone.
    pub incremental: f64,
    /// |p ΔV − W_p| / W: the open end's edge term (about 0 on the whole tube, 1–2 % of W
    /// where the mesh is truncated at 6 R_out and the free end moves).
    pub edge: f64,
    /// |W − (ΔE_el − W_p)| / W.
    pub gap: f64,
    /// −p dV/dw₀ over the bead force F at [`DEPTH_UM`] (central difference of the enclosed
    /// volume on the depth grid): the paper's "F ≈ p dV/dw₀" holds where this is 1.
    pub p_dv_over_f: f64,
    /// The trapezoid's error estimate over W.
    pub gap_estimate: f64,
}

/// The energy shares of the scene with pressure `p_kpa` and thickness `t_um` at
/// [`DEPTH_UM`].
pub fn energy_shares(
    ctx: &mut FigureContext,
    p_kpa: f64,
    t_um: f64,
) -> Result<EnergyShares, FigureError> {
    let mut m = ctx.scene().mechanics;
    m.pressure_kpa = p_kpa;
    m.thickness_um = t_um;
    let points = ctx.energy(&m, &format!("p = {p_kpa} kPa, t = {t_um} µm"))?;
    let est = trapezoid_error_pj(&points);
    let k = points
        .iter()
        .position(|e| (e.w_um - DEPTH_UM).abs() < 1e-9)
        .ok_or_else(|| FigureError::Protocol {
            name: "fig6".into(),
            message: format!("no energy at w0 = {DEPTH_UM} µm on the depth grid"),
        })?;
    let e = points[k];
    let w = e.indenter_work_pj;
    let p_dv_over_f = match (k.checked_sub(1).map(|j| points[j]), points.get(k + 1)) {
        (Some(a), Some(b)) if b.w_um > a.w_um && e.force_un > 0.0 => {
            -p_kpa * 1e-3 * (b.volume_change_um3 - a.volume_change_um3)
                / (b.w_um - a.w_um)
                / e.force_un
        }
        _ => f64::NAN,
    };
    Ok(EnergyShares {
        p_kpa,
        work_pj: w,
        elastic: e.strain_energy_pj / w,
        pressure: -e.pressure_work_pj / w,
        incremental: e.incremental_energy_pj / w,
        edge: (e.pressure_work_pj - p_kpa * 1e-3 * e.volume_change_um3).abs() / w,
        gap: (w - e.balance_work_pj()).abs() / w,
        p_dv_over_f,
        gap_estimate: est[k] / w,
    })
}

/// y_h (µm) of the inner surface's profile at [`DEPTH_UM`] of the scene with pressure
/// `p_kpa` and thickness `t_um` (everything else the run's scene).
pub fn half_width_um(ctx: &mut FigureContext, p_kpa: f64, t_um: f64) -> Result<f64, FigureError> {
    let mut m = ctx.scene().mechanics;
    m.pressure_kpa = p_kpa;
    m.thickness_um = t_um;
    let lib = ctx.library(&m, &format!("p = {p_kpa} kPa, t = {t_um} µm"))?;
    let profile = Profile {
        w_um: DEPTH_UM,
        y_um: lib.y_um.clone(),
        uz_um: lib.vertical_profile_um(DEPTH_UM, 0.0),
    };
    profile.y_half_um().ok_or_else(|| FigureError::Protocol {
        name: "fig6".into(),
        message: format!("p = {p_kpa} kPa, t = {t_um} µm: the profile does not fall to half"),
    })
}

/// Builds Fig 6.
pub fn build(ctx: &mut FigureContext) -> Result<Figure, FigureError> {
    let e_mpa = ctx.scene().mechanics.youngs_modulus_mpa;
    let mut a = Vec::new();
    let mut b = Vec::new();
    let mut table: Vec<(f64, Vec<(f64, f64)>)> = Vec::new();
    let mut failures = String::new();
    for (k, &t) in THICKNESSES_UM.iter().enumerate() {
        let mut pts = Vec::new();
        for &p in &PRESSURES_KPA {
            match half_width_um(ctx, p, t) {
                Ok(yh) => pts.push((p, yh)),
                Err(e) => failures.push_str(&format!(" p = {p} kPa, t = {t} µm: {e}.")),
            }
        }
        let pe: Vec<f64> = pts.iter().map(|q| q.0 * 1e-3 / e_mpa).collect();
        let yh: Vec<f64> = pts.iter().map(|q| q.1).collect();
        a.push(Series::new(
            format!("t = {t} µm"),
            pe.clone(),
            yh.clone(),
            Mark::Line,
            k + 1,
        ));
        a.push(Series::new("", pe.clone(), yh.clone(), Mark::Points, k + 1));
        let pet: Vec<f64> = pe.iter().map(|x| x / t).collect();
        b.push(Series::new(
            format!("t = {t} µm"),
            pet.clone(),
            yh.clone(),
            Mark::Line,
            k + 1,
        ));
        b.push(Series::new("", pet, yh, Mark::Points, k + 1));
        table.push((t, pts));
    }
    // Two regimes: y_h falls over the whole range, and its log-log slope is steepest
    // inside the range: flat where bending dominates (small p/E), flattening again where
    // stretching does (large p/E). The steepest interval marks the crossover, which moves
    // to larger p/E as t grows (bending stiffness ∝ t³).
    let steepest = |pts: &[(f64, f64)]| -> Option<(usize, f64)> {
        pts.windows(2)
            .map(|q| (q[1].1 / q[0].1).ln() / (q[1].0 / q[0].0).ln())
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1))
    };
    let crossovers: Vec<Option<(usize, f64)>> =
        table.iter().map(|(_, pts)| steepest(pts)).collect();
    let cross_pe = |pts: &[(f64, f64)], k: usize| (pts[k].0 * pts[k + 1].0).sqrt() * 1e-3 / e_mpa;
    let interior = table.iter().zip(&crossovers).all(|((_, pts), c)| {
        pts.len() >= 4
            && pts.last().map(|q| q.1) < pts.first().map(|q| q.1)
            && matches!(c, Some((k, _)) if *k > 0 && *k + 2 < pts.len())
    });
    let moving = crossovers
        .windows(2)
        .zip(table.windows(2))
        .all(|(c, t)| match (c[0], c[1]) {
            (Some((a, _)), Some((b, _))) => cross_pe(&t[1].1, b) >= cross_pe(&t[0].1, a),
            _ => false,
        });
    let falls = interior && moving;
    let slope_text = table
        .iter()
        .zip(&crossovers)
        .map(|((t, pts), c)| match c {
            Some((k, sl)) => format!(
                "t = {t} µm: slope {sl:.3} at p/E ≈ {:.1e}",
                cross_pe(pts, *k)
            ),
            None => format!("t = {t} µm: n/a"),
        })
        .collect::<Vec<_>>()
        .join("; ");
    // Collapse: at the stiff end the thicknesses agree better at matching p/(Et) than at
    // matching p/E; both measured on curves interpolated linearly in log abscissa.
    let interp = |pts: &[(f64, f64)], t: f64, x: f64| -> Option<f64> {
        let xs: Vec<f64> = pts.iter().map(|q| (q.0 * 1e-3 / e_mpa / t).ln()).collect();
        let lx = x.ln();
        (1..xs.len()).find_map(|i| {
            (xs[i - 1] <= lx && lx <= xs[i]).then(|| {
                let f = (lx - xs[i - 1]) / (xs[i] - xs[i - 1]);
                pts[i - 1].1 * (1.0 - f) + pts[i].1 * f
            })
        })
    };
    // Common abscissae inside every curve's range.
    let range = |scale: &dyn Fn(f64) -> f64| {
        let lo = table
            .iter()
            .map(|(t, pts)| {
                pts.first()
                    .map(|q| scale(q.0 * 1e-3 / e_mpa / t))
                    .unwrap_or(f64::INFINITY)
            })
            .fold(f64::NEG_INFINITY, f64::max);
        let hi = table
            .iter()
            .map(|(t, pts)| {
                pts.last()
                    .map(|q| scale(q.0 * 1e-3 / e_mpa / t))
                    .unwrap_or(f64::NEG_INFINITY)
            })
            .fold(f64::INFINITY, f64::min);
        (lo, hi)
    };
    let spread = |vals: Vec<Option<f64>>| -> Option<f64> {
        let v: Option<Vec<f64>> = vals.into_iter().collect();
        let v = v?;
        let (lo, hi) = v
            .iter()
            .fold((f64::INFINITY, 0.0f64), |m, &x| (m.0.min(x), m.1.max(x)));
        Some(hi / lo - 1.0)
    };
    // Against p/(Et): spread at the top of the common range.
    let (_, hi_et) = range(&|x| x);
    let spread_et = spread(
        table
            .iter()
            .map(|(t, pts)| interp(pts, *t, hi_et * 0.999))
            .collect(),
    );
    // Against p/E at the same p/E the thicknesses differ.
    let pe_common = PRESSURES_KPA[PRESSURES_KPA.len() - 1] * 1e-3 / e_mpa;
    let spread_e = spread(
        table
            .iter()
            .map(|(_, pts)| interp(pts, 1.0, pe_common * 0.999))
            .collect(),
    );
    let fmt_pts = |pts: &[(f64, f64)]| {
        pts.iter()
            .map(|q| format!("{:.2}", q.1))
            .collect::<Vec<_>>()
            .join(" / ")
    };
    let per_t = table
        .iter()
        .map(|(t, pts)| format!("t = {t} µm: {}", fmt_pts(pts)))
        .collect::<Vec<_>>()
        .join("; ");
    let s_et = spread_et
        .map(|s| format!("{:.0} %", s * 100.0))
        .unwrap_or("n/a".into());
    let s_e = spread_e
        .map(|s| format!("{:.0} %", s * 100.0))
        .unwrap_or("n/a".into());
    let collapse = matches!((spread_et, spread_e), (Some(a), Some(b)) if a < b);
    let pp = PRESSURES_KPA
        .iter()
        .map(|p| format!("{p}"))
        .collect::<Vec<_>>()
        .join(" / ");
    let mut checks = vec![
        Check {
            name: format!(
                "Fig 6A: y_h falls as p/E rises, with a bending and a stretching regime (w₀ = \
                 {DEPTH_UM} µm, p = {pp} kPa)"
            ),
            reference: "Fig 6A caption: \"Different trends at small and large values of p/E \
                        reflect the contributions of bending to the elastic energy\""
                .into(),
            tolerance: "for every t: y_h at the largest p/E below that at the smallest; the \
                        steepest d ln y_h / d ln(p/E) between neighbouring p lies inside the \
                        range (flatter at both ends), at a p/E that does not fall as t grows"
                .into(),
            measured: format!("y_h (µm) {per_t}; steepest {slope_text}"),
            passed: falls,
        },
        Check {
            name: "Fig 6B: curves for different t closer against p/(Et) than against p/E".into(),
            reference: "Fig 6B (collapse at large p/(Et))".into(),
            tolerance: "relative spread at the largest common p/(Et) below that at p/E = 0.01"
                .into(),
            measured: format!(
                "spread {s_et} at p/(Et) = {:.4} µm⁻¹, {s_e} at p/E = {pe_common}",
                hi_et
            ),
            passed: collapse,
        },
    ];
    let mut shares = Vec::new();
    for &p in &PRESSURES_KPA {
        match energy_shares(ctx, p, ENERGY_THICKNESS_UM) {
            Ok(s) => shares.push(s),
            Err(e) => failures.push_str(&format!(" energy at p = {p} kPa: {e}.")),
        }
    }
    let pe_c: Vec<f64> = shares.iter().map(|s| s.p_kpa * 1e-3 / e_mpa).collect();
    let col = |f: fn(&EnergyShares) -> f64| shares.iter().map(f).collect::<Vec<f64>>();
    let mut c = Vec::new();
    for (k, (name, ys)) in [
        ("ΔE_el / W", col(|s| s.elastic)),
        ("−W_p / W (pressure)", col(|s| s.pressure)),
        ("ψ(ΔE) / W", col(|s| s.incremental)),
        ("(ΔE_el − W_p) / W", col(|s| s.elastic + s.pressure)),
    ]
    .into_iter()
    .enumerate()
    {
        c.push(Series::new(
            name,
            pe_c.clone(),
            ys.clone(),
            Mark::Line,
            k + 1,
        ));
        c.push(Series::new("", pe_c.clone(), ys, Mark::Points, k + 1));
    }
    let fmt_col = |f: fn(&EnergyShares) -> f64| {
        shares
            .iter()
            .map(|s| format!("{:.2}", f(s)))
            .collect::<Vec<_>>()
            .join(" / ")
    };
    let el_s = fmt_col(|s| s.elastic);
    let pr_s = fmt_col(|s| s.pressure);
    let inc_s = fmt_col(|s| s.incremental);
    let w_s = fmt_col(|s| s.work_pj);
    let pdv_s = fmt_col(|s| s.p_dv_over_f);
    let edge_s = shares
        .iter()
        .map(|s| format!("{:.1e}", s.edge))
        .collect::<Vec<_>>()
        .join(" / ");
    let el_falls = shares.len() == PRESSURES_KPA.len()
        && shares.windows(2).all(|q| q[1].elastic < q[0].elastic);
    let closes = !shares.is_empty() && shares.iter().all(|s| s.gap <= 2.0 * s.gap_estimate + 1e-9);
    let gaps = shares
        .iter()
        .map(|s| format!("{:.1e} ({:.1e})", s.gap, s.gap_estimate))
        .collect::<Vec<_>>()
        .join(" / ");
    checks.push(Check {
        name: format!(
            "Fig 6C: ΔE_el/W falls as p/E rises (w₀ = {DEPTH_UM} µm, t = {ENERGY_THICKNESS_UM} \
             µm, p = {pp} kPa)"
        ),
        reference: "Fig 6C and text: the ratio of elastic energy to the work reduces as p/E rises"
            .into(),
        tolerance: "strictly decreasing".into(),
        measured: format!("ΔE_el/W {el_s}; ψ(ΔE)/W {inc_s}; −W_p/W {pr_s}; −p dV/dw₀ / F {pdv_s}"),
        passed: el_falls,
    });
    checks.push(Check {
        name: "Fig 6C: energy balance W = ΔE_el − W_p".into(),
        reference: "virtual work: contact force (∫F dw₀, trapezoid) against element energies and \
                    enclosed volume"
            .into(),
        tolerance: "|W − (ΔE_el − W_p)| ≤ 2 × the trapezoid's error estimate".into(),
        measured: format!("relative gap (estimate) {gaps}"),
        passed: closes,
    });
    let caption = format!(
        "Paper Fig 6: the half-width y_h of the dimple falls as p/E rises, with different trends \
         at small and large p/E as bending gives way to stretching (A); plotted against p/(Et) the \
         curves for different t collapse at the right end, where the experiments lie (B); the ratio of \
         the elastic energy to the indenter's work falls as p/E rises and the elastic energy becomes \
         marginal (C). Here (preset {preset}, E = {e_mpa} MPa, w₀ = {DEPTH_UM} µm, inner surface): y_h \
         (µm) at p = {pp} kPa, {per_t}. Relative spread between thicknesses {s_et} at the largest \
         common p/(Et) against {s_e} at p/E = {pe_common}.{failures} C (t = {ENERGY_THICKNESS_UM} µm, w₀ = \
         {DEPTH_UM} µm, p = {pp} kPa; W = {w_s} pJ): ΔE_el/W = {el_s}, −W_p/W = {pr_s}, ψ(ΔE)/W \
         = {inc_s}, and −p dV/dw₀ / F = {pdv_s} (central difference of the enclosed volume at \
         w₀ = {DEPTH_UM} µm): the paper's F ≈ p dV/dw₀ holds only near the bending end; in the \
         stretching regime the pressure's rate of work exceeds the bead's by that factor, \
         because the pre-stretched wall gives back elastic energy as it is pushed in \
         (−W_p/W = {pr_s}), where W_p is the pressure's work, ΔE_el the strain energy relative to the pressurized state and ψ(ΔE) \
         the energy of the strain increment alone (ΔE_el = S₀:ΔE + ψ(ΔE)). ΔE_el/W falls as in the \
         paper, but it does not become marginal: from p/E ≈ 10⁻³ on it is negative, because the \
         bead relaxes the pre-stretched wall (the pre-stress term S₀:ΔE < 0) and the work goes, \
         with the released stretch, into p|ΔV|, which then exceeds W. The increment's own energy \
         ψ(ΔE)/W falls with p/E and levels off near a third: this \
         model does not reproduce the paper's \"elastic energy tends to become marginal\" for \
         any of the three measures (the paper does not say which energy it plots). W = ΔE_el − W_p \
         closes within the trapezoid's error (gap/W {gaps}). W_p is pΔV, with ΔV the change of \
         ∫ z n_z dA over the inner surface, less the open end's edge term: the follower pressure \
         does no work on the curtain that closes that volume under the tube's free end, which \
         moves where the mesh is truncated at 6 R_out (p/E ≥ 10⁻³); the term is {edge_s} of W \
         here, and without it the balance missed by 1.8e-2 / 1.9e-2 / 9.8e-3 at 4 / 10 / 40 kPa. \
         With it the truncated mesh's gap is the whole tube's (10 kPa: 9.8e-4 on both). The fast preset keeps the trend (a coarse-mesh test in \
         tests/mechanics_indent.rs shows the same fall; tests/mechanics_energy.rs checks the \
         balance).",
        preset = ctx.options.preset,
    );
    Ok(Figure {
        id: "fig6",
        attachments: Vec::new(),
        title: "Half-width of the dimple against p/E and p/(Et); energy balance (Fig 6A–C)".into(),
        caption,
        panels: vec![
            Panel {
                title: format!("A  y_h against p/E (w₀ = {DEPTH_UM} µm)"),
                x_label: "p/E".into(),
                y_label: "y_h (µm)".into(),
                series: a,
                log_x: true,
                legend: Legend::MiddleRight,
                ..Panel::default()
            },
            Panel {
                title: "B  y_h against p/(Et)".into(),
                x_label: "p/(E t) (µm⁻¹)".into(),
                y_label: "y_h (µm)".into(),
                series: b,
                log_x: true,
                legend: Legend::MiddleRight,
                ..Panel::default()
            },
            Panel {
                title: format!("C  energy over the bead's work (w₀ = {DEPTH_UM} µm, t = 1 µm)"),
                x_label: "p/E".into(),
                y_label: "energy / W".into(),
                series: c,
                log_x: true,
                legend: Legend::Auto,
                ..Panel::default()
            },
        ],
        columns: 3,
        checks,
    })
}
