//! Fig 8A–D: what a step does to one channel — the step, the strain components along the
//! neuron, the tangential force on a channel for three filament directions, and the
//! gating of a symmetric and a directional channel.
//!
//! Panel C integrates the filament equation dx/dt + x/τ = dγ/dt (MODEL.md section 2) for
//! one channel at y = 1 µm, θ = 0, with the library's F(w₀(t), y) carried into the
//! channel's co-rotating frame ([`crate::channels::frame::carried_filament`]); panel D
//! propagates the three-state chain exactly ([`crate::channels::Propagator::exact`]) at the
//! free energy of each rule ([`crate::channels::GateRule`]).

use nalgebra::{Matrix3, Vector3};

use super::{Check, Figure, FigureContext, FigureError, Mark, Panel, Series};
use crate::channels::filament::{Relaxation, tangential_force};
use crate::channels::frame::carried_filament;
use crate::channels::{ChainState, GateRule, GatingParams, Propagator};
use crate::mechanics::DeformationLibrary;
use crate::scene::Scene;

/// Depth of the step, µm.
pub const STEP_DEPTH_UM: f64 = 8.0;
/// Axial position of the channel of panels C–D, µm from the bead's axis (the paper's).
pub const CHANNEL_Y_UM: f64 = 1.0;
/// Sample rate of the step, Hz.
const RATE_HZ: f64 = 10_000.0;
/// Step onset and offset, ms.
const ON_MS: f64 = 10.0;
const OFF_MS: f64 = 60.0;
const END_MS: f64 = 140.0;

/// The step 0 → [`STEP_DEPTH_UM`] at 10 ms → 0 at 60 ms, through the rig filter, µm.
pub fn short_step(scene: &Scene) -> Result<Vec<f64>, FigureError> {
    let n = (END_MS * 1e-3 * RATE_HZ) as usize;
    let per_ms = RATE_HZ * 1e-3;
    let cmd: Vec<f64> = (0..n)
        .map(|i| {
            let t = i as f64 / per_ms;
            if (ON_MS..OFF_MS).contains(&t) {
                STEP_DEPTH_UM
            } else {
                0.0
            }
        })
        .collect();
    scene
        .rig
        .motion(&cmd, RATE_HZ)
        .map_err(|e| FigureError::Protocol {
            name: "fig8 step".into(),
            message: e.to_string(),
        })
}

/// Green–Lagrange strain ½(FᵀF − I) of the inner surface on the top generatrix at depth
/// `w_um`, at each tabulated y: (y_um, diagonal [ε_xx, ε_yy, ε_zz], eigenvalues ascending,
/// largest off-diagonal magnitude).
pub fn strain_along_neuron(
    lib: &DeformationLibrary,
    w_um: f64,
) -> Vec<(f64, [f64; 3], [f64; 3], f64)> {
    lib.y_um
        .iter()
        .map(|&y| {
            let f = lib.gradient(w_um, y, 0.0);
            let e = (f.transpose() * f - Matrix3::identity()) * 0.5;
            let mut ev: Vec<f64> = e.symmetric_eigen().eigenvalues.iter().copied().collect();
            ev.sort_by(f64::total_cmp);
            let off = [e[(0, 1)], e[(0, 2)], e[(1, 2)]]
                .iter()
                .fold(0.0f64, |m, v| m.max(v.abs()));
            (
                y,
                [e[(0, 0)], e[(1, 1)], e[(2, 2)]],
                [ev[0], ev[1], ev[2]],
                off,
            )
        })
        .collect()
}

/// Green–Lagrange strain of the inner surface at the channel of panels C–D (y =
/// [`CHANNEL_Y_UM`], top generatrix) at each library depth up to `w_max_um`: (w_um,
/// [ε_xx, ε_yy, ε_zz, ε_xz, ε_yz]).
pub fn channel_strains(lib: &DeformationLibrary, w_max_um: f64) -> Vec<(f64, [f64; 5])> {
    lib.w_um
        .iter()
        .copied()
        .filter(|&w| w <= w_max_um + 1e-9)
        .chain(std::iter::once(w_max_um))
        .map(|w| {
            let f = lib.gradient(w, CHANNEL_Y_UM, 0.0);
            let e = (f.transpose() * f - Matrix3::identity()) * 0.5;
            (w, [e[(0, 0)], e[(1, 1)], e[(2, 2)], e[(0, 2)], e[(1, 2)]])
        })
        .collect()
}

/// The filament elongation x(t) (co-rotating components on ŵ1, ŵ2, ŵ3) of a channel at
/// `y_um`, θ = `theta_rad`, on the top generatrix, with initial filament `gamma0`, for the
/// depth trace `depth_um` sampled at `rate_hz`, relaxation time `tau_ms`.
pub fn filament_response(
    lib: &DeformationLibrary,
    depth_um: &[f64],
    rate_hz: f64,
    y_um: f64,
    theta_rad: f64,
    gamma0: Vector3<f64>,
    tau_ms: f64,
) -> Vec<[f64; 3]> {
    let h = 1000.0 / rate_hz;
    let relax = Relaxation::new(tau_ms, h);
    let gamma = |w: f64| carried_filament(&lib.gradient(w, y_um, 0.0), 0.0, theta_rad, &gamma0);
    let mut x = [0.0; 3];
    let mut prev = gamma(depth_um.first().copied().unwrap_or(0.0));
    let mut out = Vec::with_capacity(depth_um.len());
    for &w in depth_um {
        let g = gamma(w);
        let v = (g - prev) / h;
        x = relax.advance(x, [v[0], v[1], v[2]]);
        prev = g;
        out.push(x);
    }
    out
}

/// Conducting fraction P_o + (i_s/i_o) P_s of one channel driven by `x(t)` under `rule`
/// with preferred direction `v` (directional rule only), starting at rest.
pub fn gating_response(
    scene: &Scene,
    rule: GateRule,
    x: &[[f64; 3]],
    v: [f64; 2],
    rate_hz: f64,
) -> Vec<f64> {
    let params = GatingParams::from_scene(&scene.channels);
    let h = 1000.0 / rate_hz;
    let mut s = ChainState::equilibrium(&params, rule.resting());
    x.iter()
        .map(|xi| {
            s = Propagator::exact(&params, rule.free_energy(xi, &v), h).apply(s);
            s.p_open + scene.channels.i_sub_ratio * s.p_sub
        })
        .collect()
}

/// The first sample at or after `from` where the depth is within 1 % of the step's size
/// from `target_um` (the end of the rig-filtered edge).
pub fn edge_end(depth_um: &[f64], from: usize, target_um: f64, step_um: f64) -> usize {
    (from..depth_um.len())
        .find(|&k| (depth_um[k] - target_um).abs() <= 0.01 * step_um.abs())
        .unwrap_or(depth_um.len().saturating_sub(1))
}

fn extreme(v: &[f64]) -> f64 {
    v.iter()
        .copied()
        .fold(0.0f64, |m, x| if x.abs() > m.abs() { x } else { m })
}

/// Builds Fig 8.
pub fn build(ctx: &mut FigureContext) -> Result<Figure, FigureError> {
    let scene = ctx.scene();
    let lib = ctx.library(&scene.mechanics, "stiff worm")?;
    let w = short_step(&scene)?;
    let per_ms = RATE_HZ * 1e-3;
    let t: Vec<f64> = (0..w.len()).map(|i| i as f64 / per_ms).collect();
    let i_off = (OFF_MS * per_ms) as usize;
    let held = w[i_off - 1];

    // B: strains.
    let strains = strain_along_neuron(&lib, held);
    let ys: Vec<f64> = strains.iter().map(|s| s.0).filter(|y| *y <= 60.0).collect();
    let ny = ys.len();
    let mut b = Vec::new();
    for (k, name) in ["ε_xx", "ε_yy", "ε_zz"].iter().enumerate() {
        b.push(Series::new(
            *name,
            ys.clone(),
            strains[..ny].iter().map(|s| s.1[k]).collect(),
            Mark::Line,
            k + 1,
        ));
    }
    for k in 0..3 {
        b.push(Series::new(
            if k == 0 { "eigenvalues" } else { "" },
            ys.clone(),
            strains[..ny].iter().map(|s| s.2[k]).collect(),
            Mark::Dashed,
            0,
        ));
    }
    let diag_max = strains
        .iter()
        .flat_map(|s| s.1)
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let (off_y, off_max) = strains
        .iter()
        .fold((0.0, 0.0f64), |m, s| if s.3 > m.1 { (s.0, s.3) } else { m });
    let eig_gap = strains
        .iter()
        .map(|s| {
            let mut d = s.1;
            d.sort_by(f64::total_cmp);
            (0..3).map(|k| (d[k] - s.2[k]).abs()).fold(0.0f64, f64::max)
        })
        .fold(0.0f64, f64::max);

    // C: tangential forces for filaments along ŵ1, ŵ2 (tangential) and ŵ3 (orthogonal).
    let tau = scene.channels.tau_ms;
    let dirs = [
        ("Γ(0) = ŵ1 (tangential, around)", Vector3::x()),
        ("Γ(0) = ŵ2 (tangential, axial)", Vector3::y()),
        ("Γ(0) = ŵ3 (orthogonal)", Vector3::z()),
    ];
    let mut c_panels = Vec::new();
    let mut xs = Vec::new();
    let mut fmax = Vec::new();
    for (k, (name, g0)) in dirs.iter().enumerate() {
        let x = filament_response(&lib, &w, RATE_HZ, CHANNEL_Y_UM, 0.0, *g0, tau);
        fmax.push(x.iter().map(tangential_force).fold(0.0f64, f64::max));
        c_panels.push(Panel {
            title: format!("C{}  {name}, max force {:.4}", k + 1, fmax[k]),
            x_label: "t (ms)".into(),
            y_label: "force (k × filament length)".into(),
            series: vec![
                Series::new(
                    "x·ŵ1",
                    t.clone(),
                    x.iter().map(|v| v[0]).collect(),
                    Mark::Line,
                    3,
                ),
                Series::new(
                    "x·ŵ2",
                    t.clone(),
                    x.iter().map(|v| v[1]).collect(),
                    Mark::Line,
                    1,
                ),
            ],
            ..Panel::default()
        });
        xs.push(x);
    }
    // Onset/offset of the tangential components of the two tangential filaments.
    let on_off = |x: &[[f64; 3]], comp: usize| {
        let on: Vec<f64> = x[..i_off].iter().map(|v| v[comp]).collect();
        let off: Vec<f64> = x[i_off..].iter().map(|v| v[comp]).collect();
        (extreme(&on), extreme(&off))
    };
    let (on_ax, off_ax) = on_off(&xs[1], 1);
    let (on_ci, off_ci) = on_off(&xs[0], 0);
    // The circumferential filament at the end of each edge: the hoop strain at the channel
    // is not monotone in w₀ (it peaks at a few µm and falls), so while the edge sweeps the
    // depth through that peak faster than τ, x·ŵ1 overshoots with one sign at both edges;
    // once the edge is over, what is left has the sign of ε_xx(end) − ε_xx(start).
    let i_on = (ON_MS * per_ms) as usize;
    let on_end = edge_end(&w, i_on, held, held);
    let off_end = edge_end(&w, i_off, 0.0, held);
    let (ci_on_end, ci_off_end) = (xs[0][on_end][0], xs[0][off_end][0]);
    let (ax_on_end, ax_off_end) = (xs[1][on_end][1], xs[1][off_end][1]);
    let edge_ms = |k: usize, from: usize| (k - from) as f64 / per_ms;
    let at_channel = channel_strains(&lib, held);
    let peak = |k: usize| {
        at_channel.iter().fold((0.0, 0.0f64), |m, s| {
            if s.1[k].abs() > m.1.abs() {
                (s.0, s.1[k])
            } else {
                m
            }
        })
    };
    let (w_hoop, hoop_max) = peak(0);
    let hoop_held = at_channel.last().map_or(0.0, |s| s.1[0]);
    let (_, axial_max) = peak(1);
    let (_, exz_max) = peak(3);
    let (_, eyz_max) = peak(4);
    // What the relaxation keeps of each carried stretch (γ − 1 at its peak).
    let kept_ci = fmax[0] / hoop_max.abs().max(1e-15);
    let kept_ax = fmax[1] / axial_max.abs().max(1e-15);

    // D: gating of a symmetric and a directional channel driven by the axial filament.
    let (g0, g1, g2) = (scene.channels.g0, scene.channels.g1, scene.channels.g2);
    let sym = GateRule::Symmetric { g0, g1 };
    let dir = GateRule::Directional { g0, g2, cut: false };
    let third = std::f64::consts::FRAC_PI_3;
    let v = [third.cos(), -third.sin()];
    let x_d = &xs[1];
    let p_sym = gating_response(&scene, sym, x_d, v, RATE_HZ);
    let p_dir = gating_response(&scene, dir, x_d, v, RATE_HZ);
    let rest = p_sym[0];
    let rise = |p: &[f64], a: usize, b: usize| p[a..b].iter().fold(0.0f64, |m, &q| m.max(q - rest));
    let (sym_on, sym_off) = (rise(&p_sym, 0, i_off), rise(&p_sym, i_off, p_sym.len()));
    let (dir_on, dir_off) = (rise(&p_dir, 0, i_off), rise(&p_dir, i_off, p_dir.len()));
    let asym = |a: f64, b: f64| a.min(b) / a.max(b).max(1e-15);

    let checks = vec![
        Check {
            name: format!("Fig 8B: strain tensor on the neuron essentially diagonal (w₀ = {held:.1} µm)"),
            reference: "Fig 8B (diagonal components and eigenvalues overlap)".into(),
            tolerance: "sorted eigenvalues within 10 % of the largest diagonal component of the sorted diagonal".into(),
            measured: format!(
                "eigenvalues within {eig_gap:.4} of the diagonal ({:.1} % of {diag_max:.4}); largest off-diagonal {off_max:.4} ({:.1} %)",
                100.0 * eig_gap / diag_max.max(1e-15),
                100.0 * off_max / diag_max.max(1e-15)
            ),
            passed: eig_gap < 0.1 * diag_max,
        },
        Check {
            name: "Fig 8C: axial filament, onset and offset forces opposite and similar".into(),
            reference: "Fig 8C (opposite signs, very similar amplitudes)".into(),
            tolerance: "opposite signs, |off|/|on| within 0.5–2".into(),
            measured: format!("x·ŵ2 on {on_ax:.4}, off {off_ax:.4}"),
            passed: on_ax * off_ax < 0.0 && (0.5..=2.0).contains(&(off_ax.abs() / on_ax.abs().max(1e-15))),
        },
        Check {
            name: "Fig 8C1: circumferential filament, opposite signs at the end of the onset \
                   and offset edges"
                .into(),
            reference: "Fig 8C (onset and offset forces of opposite sign)".into(),
            tolerance: "x·ŵ1 at the end of the two edges of opposite sign (the transient \
                        overshoot during an edge is reported, not compared)"
                .into(),
            measured: format!(
                "x·ŵ1 at the end of the onset edge ({:.2} ms) {ci_on_end:.4}, of the offset \
                 edge ({:.2} ms) {ci_off_end:.4}; largest excursion during onset {on_ci:.4}, \
                 offset {off_ci:.4}",
                edge_ms(on_end, i_on),
                edge_ms(off_end, i_off)
            ),
            passed: ci_on_end * ci_off_end < 0.0,
        },
        Check {
            name: "Fig 8C: orthogonal filament's tangential force negligible".into(),
            reference: "Fig 8C and text: \"The force is maximal if the elastic filament is \
                        initially in the tangential plane while orthogonal filaments generate \
                        negligible forces\""
                .into(),
            tolerance: "max 𝓕 of ŵ3 below both tangential filaments' and below 10 % of the \
                        largest (Fig 8B's 10 %)"
                .into(),
            measured: format!(
                "max 𝓕: ŵ1 {:.4}, ŵ2 {:.4}, ŵ3 {:.4} ({:.1} % of the largest); at the channel \
                 |ε_xz| ≤ {:.4}, |ε_yz| ≤ {:.4}, ε_yy up to {:.4}",
                fmax[0],
                fmax[1],
                fmax[2],
                100.0 * fmax[2] / fmax[0].max(fmax[1]).max(1e-15),
                exz_max.abs(),
                eyz_max.abs(),
                axial_max
            ),
            passed: fmax[2] < fmax[0].min(fmax[1]) && fmax[2] < 0.1 * fmax[0].max(fmax[1]),
        },
        Check {
            name: "Fig 8D: symmetric channel gates at onset and offset; directional mostly at one".into(),
            reference: "Fig 8D".into(),
            tolerance: "symmetric min/max of on, off rises > 0.5; directional < symmetric".into(),
            measured: format!(
                "rise of conducting fraction on/off: symmetric {sym_on:.3}/{sym_off:.3}, directional {dir_on:.3}/{dir_off:.3}"
            ),
            passed: asym(sym_on, sym_off) > 0.5 && asym(dir_on, dir_off) < asym(sym_on, sym_off),
        },
    ];
    let caption = format!(
        "Paper Fig 8: for a step (A), the diagonal strain components along the neuron overlap the \
         eigenvalues of ε_ij, so the tensor is essentially diagonal (B); the tangential components \
         of the force on a channel (Eqs 5, 9) are largest for filaments initially in the tangent \
         plane and negligible for orthogonal ones, with opposite signs and similar amplitude at \
         onset and offset (C); a symmetric channel opens at both, a directional one (Eq 13, v = \
         cos(π/3) ŵ1 − sin(π/3) ŵ2) only for the properly aligned one (D). Here (preset {preset}, \
         stiff worm, a {STEP_DEPTH_UM} µm step from {ON_MS} to {OFF_MS} ms through the rig \
         filter, channel at y = {CHANNEL_Y_UM} µm, θ = 0, τ = {tau} ms): the sorted diagonal \
         strains are within {eig_gap:.4} of the eigenvalues (largest diagonal {diag_max:.4}); the \
         largest off-diagonal component, {off_max:.4}, is at y = {off_y:.1} µm; onset/offset x·ŵ2 of the axial \
         filament {on_ax:.4}/{off_ax:.4} (at the end of the edges {ax_on_end:.4}/{ax_off_end:.4}) \
         and x·ŵ1 of the circumferential one {on_ci:.4}/{off_ci:.4}. C1's largest excursions \
         have the same sign at onset and offset, unlike the paper's, and this is the measured \
         cause: the hoop strain at the channel is not monotone in w₀ (ε_xx peaks at \
         {hoop_max:.4} at w₀ = {w_hoop:.1} µm and is {hoop_held:.4} at {held:.1} µm), and each \
         rig-filtered edge sweeps the depth through that peak in a fraction of τ, so the \
         filament follows the rise and fall of ε_xx on the way in and again on the way out; once \
         an edge is over, x·ŵ1 is {ci_on_end:.4} after the onset and {ci_off_end:.4} after the \
         offset, of opposite signs as in the paper; \
         largest tangential force ŵ1 {f1:.4}, ŵ2 {f2:.4}, ŵ3 {f3:.4}; D is driven by the axial \
         filament of C2: rise of the conducting fraction at onset/offset symmetric \
         {sym_on:.3}/{sym_off:.3}, directional {dir_on:.3}/{dir_off:.3} (g2 = {g2}). Gating \
         regime: the axial filament's largest force {f2:.4} gives βΔG = g0 − g1 𝓕 = \
         {bdg:.0} k_BT (g0 = {g0}, g1 = {g1}); the channel is a switch, closed at rest (βΔG = \
         g0) and fully open within a sample once 𝓕 passes g0/g1 = {thr:.4}. Such energies are \
         beyond any physical gate (tens of k_BT at most), and the model keeps the paper's \
         linear form anyway, as the calibration demands it (docs/channels.md): it bounds only \
         the numbers, clamping each rate's exponent at ±200 and computing the equilibrium in \
         log space (channels::gating), so no rate overflows and no probability leaves [0, 1]. \
         The \
         orthogonal filament's tangential components are those of F ŵ3 on the deformed tangent \
         plane, 2ε_xz and 2ε_yz at θ = 0 (to first order): at the channel |ε_xz| ≤ {exz:.4} and \
         |ε_yz| ≤ {eyz:.4} over 0–{held:.1} µm, against ε_yy up to {axial_max:.4}. On the inner \
         surface, which carries only the normal pressure, the continuum shear strains ε_xz, ε_yz \
         vanish (the paper's thin-shell argument holds there exactly), and ε_xz vanishes on the \
         top generatrix by the mirror symmetry; what is left is discretization. Until the \
         library read the mirror-symmetric part of F on the planes φ = 0 and y = 0, the \
         one-sided FE derivative across φ = 0 gave ε_xz = 0.020 at y = 1 µm, w₀ = 2 µm on the \
         fast mesh (0.003 on standard, 0.0002 on fine; unchanged with two elements through the \
         wall), and the \
         ŵ3 filament's force was 0.0244, above the circumferential one's. The circumferential \
         filament's force is small because the hoop strain at the channel is: ε_xx peaks at \
         {hoop_max:.4} at w₀ = {w_hoop:.1} µm and is {hoop_held:.4} at {held:.1} µm (in a thin \
         wall the inner fibre's hoop strain is the membrane strain plus the bending strain \
         (t/2)|Δκ| of the curvature inverted under the bead, up to (t/2)(1/R + 1/R_b) ≈ 0.07 \
         at full conformity, so the two largely cancel); its force keeps {kept_ci:.2} of that peak, as the axial \
         filament's keeps {kept_ax:.2} of ε_yy (the step's rise against τ). ε_xx at y = 1 µm and w₀ = 2 / 4 / \
         6 / 8 µm is 0.022 / 0.023 / 0.019 / 0.007 on fast, 0.027 / 0.028 / 0.011 / 0.001 on \
         standard and 0.027 / 0.022 / 0.009 / 0.000 on fine: small on every mesh (fast \
         overstates it at depth). The largest off-diagonal strain of panel B is ε_yz at the \
         contact's edge (y ≈ 9 µm at 8 µm), where the continuum value on the inner surface is \
         again 0: at w₀ = 8 µm, y = 9 µm it is 0.029 / 0.012 / 0.009 with 1 / 2 / 3 quadratic \
         elements through the wall (fast in-plane mesh) and 0.022 on fine, whose wall is one \
         element too, so every preset keeps this artefact near the contact's edge. The fast preset keeps the point (the strain field's shape, \
         not its last digit). Strains are Green–Lagrange in the lab frame (x around, y along, z \
         up) on the inner surface.",
        exz = exz_max.abs(),
        bdg = g0 - g1 * fmax[1],
        thr = g0 / g1,
        eyz = eyz_max.abs(),
        preset = ctx.options.preset,
        f1 = fmax[0],
        f2 = fmax[1],
        f3 = fmax[2],
    );
    let mut panels = vec![
        Panel {
            title: "A  step".into(),
            x_label: "t (ms)".into(),
            y_label: "w₀ (µm)".into(),
            series: vec![Series::new("", t.clone(), w.clone(), Mark::Line, 0)],
            ..Panel::default()
        },
        Panel {
            title: format!("B  strain along the neuron, w₀ = {held:.1} µm"),
            x_label: "y (µm)".into(),
            y_label: "ε".into(),
            series: b,
            ..Panel::default()
        },
    ];
    panels.extend(c_panels);
    panels.push(Panel {
        title: "D  gating (axial filament of C2)".into(),
        x_label: "t (ms)".into(),
        y_label: "P_o + (i_s/i_o) P_s".into(),
        series: vec![
            Series::new("symmetric", t.clone(), p_sym, Mark::Line, 0),
            Series::new("directional", t, p_dir, Mark::Line, 2),
        ],
        ..Panel::default()
    });
    Ok(Figure {
        id: "fig8",
        attachments: Vec::new(),
        title: "Stimuli on one channel (Fig 8A–D)".into(),
        caption,
        panels,
        columns: 3,
        checks,
    })
}
