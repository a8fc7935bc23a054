//! Fig 2B–C: deformation profiles along the top generatrix, and the force–indentation
//! curve of the stiff worm with Eq 12 overlaid.

use super::{Check, Figure, FigureContext, FigureError, Mark, Panel, Series, rel};
use crate::mechanics::DeformationLibrary;
use crate::mechanics::reference::eq12_force_un;

/// Tolerance of the Eq 12 overlay: the mechanics' own (tests/mechanics_indent.rs), 15 %.
pub const EQ12_TOLERANCE: f64 = 0.15;

/// Vertical displacement of the inner surface along the top generatrix (φ = 0) at the
/// library's depth `iw`, relative to the pressurized state, µm: u_z(y) = −∫_y^{y_max}
/// F_zy dy', since F = I + ∇u and the tissue beyond the tabulated patch is undeformed.
/// Returns (y_um, uz_um), y ascending from the bead's axis.
pub fn inner_profile(lib: &DeformationLibrary, iw: usize) -> (Vec<f64>, Vec<f64>) {
    (lib.y_um.clone(), lib.vertical_profile_um(lib.w_um[iw], 0.0))
}

/// Half width of the profile plots around the bead's axis, µm.
pub const PROFILE_HALF_WIDTH_UM: f64 = 40.0;

/// A profile on y ≥ 0 mirrored about the bead's axis (y → −y), as the paper plots it,
/// cut to |y| ≤ `max_um`.
pub fn mirrored(y: &[f64], v: &[f64], max_um: f64) -> (Vec<f64>, Vec<f64>) {
    let mut pts: Vec<(f64, f64)> = y
        .iter()
        .zip(v)
        .filter(|(y, _)| y.abs() <= max_um)
        .flat_map(|(&y, &z)| [(-y, z), (y, z)])
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    pts.dedup_by(|a, b| a.0 == b.0);
    pts.into_iter().unzip()
}

/// Index of the library depth nearest `w_um`.
pub fn depth_index(lib: &DeformationLibrary, w_um: f64) -> usize {
    let mut best = 0;
    for (k, w) in lib.w_um.iter().enumerate() {
        if (w - w_um).abs() < (lib.w_um[best] - w_um).abs() {
            best = k;
        }
    }
    best
}

/// Worst relative deviation of the library's force from Eq 12 over w0 ∈ [2, w_max] µm,
/// with the depth where it occurs: (deviation, w0).
pub fn eq12_deviation(lib: &DeformationLibrary, p_mpa: f64, r_um: f64, bead_um: f64) -> (f64, f64) {
    let mut worst = (0.0, 0.0);
    for (&w, &f) in lib.w_um.iter().zip(&lib.force_un) {
        if w >= 2.0 - 1e-9 {
            let d = rel(f, eq12_force_un(p_mpa, r_um, bead_um, w));
            if d > worst.0 {
                worst = (d, w);
            }
        }
    }
    worst
}

/// Builds Fig 2B–C.
pub fn build(ctx: &mut FigureContext) -> Result<Figure, FigureError> {
    let scene = ctx.scene();
    let m = &scene.mechanics;
    let lib = ctx.library(m, "stiff worm")?;
    let mut profiles = Vec::new();
    let mut tip = Vec::new();
    for (k, w) in [2.0, 4.0, 6.0, 8.0, 10.0].into_iter().enumerate() {
        let iw = depth_index(&lib, w);
        let (y, uz) = inner_profile(&lib, iw);
        tip.push((lib.w_um[iw], -uz[0]));
        let (y, z) = mirrored(&y, &uz, PROFILE_HALF_WIDTH_UM);
        profiles.push(Series::new(
            format!("w₀ = {:.0} µm", lib.w_um[iw]),
            y,
            z,
            Mark::Line,
            k + 1,
        ));
    }
    let p_mpa = m.pressure_kpa * 1e-3;
    let r = m.outer_radius_um;
    let eq12: Vec<f64> = lib
        .w_um
        .iter()
        .map(|&w| eq12_force_un(p_mpa, r, m.bead_radius_um, w))
        .collect();
    let (dev, dev_w) = eq12_deviation(&lib, p_mpa, r, m.bead_radius_um);
    let f_max = *lib.force_un.last().unwrap_or(&0.0);
    let w_max = lib.max_depth_um();
    let worst_tip = tip.iter().map(|(w, d)| rel(*d, *w)).fold(0.0, f64::max);
    let checks = vec![
        Check {
            name: "Fig 2C: force–indentation against Eq 12 (w₀ = 2–10 µm)".into(),
            reference: format!(
                "Eq 12, p = {} kPa, R = {r} µm, R_b = {} µm",
                m.pressure_kpa, m.bead_radius_um
            ),
            tolerance: format!("{:.0} % (the mechanics' tolerance)", EQ12_TOLERANCE * 100.0),
            measured: format!(
                "worst {:.1} % at w₀ = {dev_w:.1} µm; F({w_max:.0} µm) = {f_max:.2} µN",
                dev * 100.0
            ),
            passed: dev <= EQ12_TOLERANCE,
        },
        Check {
            name: "Fig 2B: inner surface under the bead follows the bead".into(),
            reference: "−u_z(0) = w₀ (contact; thickness change small)".into(),
            tolerance: "10 %".into(),
            measured: format!("worst {:.1} %", worst_tip * 100.0),
            passed: worst_tip <= 0.10,
        },
    ];
    let caption = format!(
        "Paper Fig 2B shows measured and simulated profiles of the body wall along the generatrix: \
         a dimple that conforms to the bead in the contact zone and spreads ~10–20 µm to each side; \
         Fig 2C shows the force–indentation curve of a stiff worm (p = 40 kPa, E = 4 MPa), rising \
         slightly faster than linearly to ≈ 15–20 µN at 10 µm. Here (preset {preset}): B, the vertical \
         displacement of the inner surface (where the neuron runs), obtained by integrating \
         ∂u_z/∂y = F_zy of the deformation library; under the bead −u_z(0) matches w₀ within \
         {tipp:.1} %. C, the finite-element force against Eq 12 (dashed): worst deviation {devp:.1} % \
         (at {dev_w:.1} µm), F(10 µm) = {f_max:.2} µN vs {e10:.2} µN from Eq 12. The model is \
         stiffer than Eq 12 at depth, as in the mechanics' own tests (Eq 12 is the paper's fit, \
         R² = 0.995, on a finer mesh).",
        preset = ctx.options.preset,
        tipp = worst_tip * 100.0,
        devp = dev * 100.0,
        e10 = eq12.last().copied().unwrap_or(0.0),
    );
    Ok(Figure {
        id: "fig2",
        attachments: Vec::new(),
        title: "Deformation profiles and force–indentation (Fig 2B–C)".into(),
        caption,
        panels: vec![
            Panel {
                title: "B  profiles along the neuron (inner surface)".into(),
                x_label: "y (µm)".into(),
                y_label: "u_z (µm)".into(),
                series: profiles,
                ..Panel::default()
            },
            Panel {
                title: "C  force–indentation".into(),
                x_label: "w₀ (µm)".into(),
                y_label: "F (µN)".into(),
                series: vec![
                    Series::new(
                        "FEM",
                        lib.w_um.clone(),
                        lib.force_un.clone(),
                        Mark::Points,
                        0,
                    ),
                    Series::new("Eq 12", lib.w_um.clone(), eq12, Mark::Dashed, 2),
                ],
                ..Panel::default()
            },
        ],
        columns: 2,
        checks,
    })
}
