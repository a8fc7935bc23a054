//! Work–precision studies: error against run time, for the mechanics across mesh presets
//! and for the channel stepping across step tolerances and sample intervals. Used by
//! `wormtouch bench` and drawn log–log into `docs/figures/`.

use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use super::{FigureError, Mark, Panel, Series, rel};
use crate::channels::ChainMode;
use crate::channels::synthetic::Dimple;
use crate::mechanics::{self, Control, LibraryParams, Progress};
use crate::predict::{PredictOptions, predict_sweep};
use crate::scene::{MeshPreset, Scene};

/// One point of a work–precision curve.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorkPoint {
    /// What was run (preset, tolerance, step).
    pub label: String,
    /// Wall time, s.
    pub wall_s: f64,
    /// Error against the reference run (relative, see the study).
    pub error: f64,
    /// Extra numbers (e.g. force, dofs, channel-steps).
    pub detail: String,
}

/// Mechanics: F(w_max) and the force curve of the default scene on each preset of
/// `presets` (coarse to fine); the last preset is the reference, and a point's error is
/// the largest relative force difference over depths ≥ 1 µm. `observer` sees progress.
pub fn mechanics_study(
    presets: &[MeshPreset],
    w_max_um: f64,
    observer: &mut dyn FnMut(&str),
) -> Result<Vec<WorkPoint>, FigureError> {
    let mut runs = Vec::new();
    for &preset in presets {
        let mut m = Scene::default().mechanics;
        m.preset = preset;
        let params = LibraryParams {
            depth_step_um: 1.0,
            ..LibraryParams::default()
        };
        let t = Instant::now();
        let c0 = crate::predict::speed::cpu_time_s();
        let mut obs = |p: Progress| {
            observer(&format!("mechanics {preset}: {} {:.2}", p.stage, p.load));
            Control::Continue
        };
        let r = mechanics::solve_scene(&m, w_max_um, &params, &mut obs).map_err(|source| {
            FigureError::Mechanics {
                scene: format!("default, preset {preset}"),
                source,
            }
        })?;
        runs.push((
            preset,
            t.elapsed().as_secs_f64(),
            crate::predict::speed::cpu_time_s() - c0,
            r,
        ));
    }
    let Some((_, _, _, reference)) = runs.last() else {
        return Ok(Vec::new());
    };
    let f_ref = reference.library.force_un.clone();
    let w = reference.library.w_um.clone();
    Ok(runs
        .iter()
        .map(|(preset, wall, cpu, r)| {
            let err = w
                .iter()
                .zip(r.library.force_un.iter().zip(&f_ref))
                .filter(|(w, _)| **w >= 1.0)
                .map(|(_, (f, g))| rel(*f, *g))
                .fold(0.0, f64::max);
            let f_last = r.library.force_un.last().copied().unwrap_or(0.0);
            let f_ref_last = f_ref.last().copied().unwrap_or(f64::NAN);
            // profile error: max |Δu_z| / w0 over depths ≥ 1 µm, at this run's nodes (the
            // reference's finer profile interpolated linearly there)
            let profile_err = r
                .profiles
                .iter()
                .zip(&reference.profiles)
                .filter(|(p, _)| p.w_um >= 1.0)
                .map(|(p, q)| {
                    p.y_um
                        .iter()
                        .zip(&p.uz_um)
                        .map(|(y, uz)| (interp(&q.y_um, &q.uz_um, *y) - uz).abs())
                        .fold(0.0, f64::max)
                        / p.w_um
                })
                .fold(0.0, f64::max);
            let ts = &r.report.time;
            WorkPoint {
                label: preset.to_string(),
                wall_s: *wall,
                error: err,
                detail: format!(
                    "{} elements, {} dofs, CPU {cpu:.2} s, F({w_max_um} µm) = {f_last:.4} µN \
                     (error {:+.2e}), profile max|Δu_z|/w0 {profile_err:.2e}; assembly {:.2} s, \
                     factorization {:.2} s, contact {:.3} s; {} iterations, {} factorizations, \
                     converged {}",
                    r.mesh.elements,
                    r.mesh.dofs,
                    f_last / f_ref_last - 1.0,
                    ts.assembly_s,
                    ts.factorization_s,
                    ts.contact_s,
                    r.report.iterations(),
                    ts.factorizations,
                    r.report.converged()
                ),
            }
        })
        .collect())
}

/// Linear interpolation of `v(x)` at `x0` (`x` ascending; clamped at the ends).
fn interp(x: &[f64], v: &[f64], x0: f64) -> f64 {
    match x.iter().position(|&xi| xi >= x0) {
        None => v.last().copied().unwrap_or(0.0),
        Some(0) => v.first().copied().unwrap_or(0.0),
        Some(k) => {
            let f = (x0 - x[k - 1]) / (x[k] - x[k - 1]);
            v[k - 1] + f * (v[k] - v[k - 1])
        }
    }
}

/// A 10 µm step with 0.5 ms raised-cosine edges, held 250 ms, 500 ms in all at `rate_hz`
/// (the stimulus of `benches/channels.rs`).
pub fn bench_step(rate_hz: f64) -> Vec<f64> {
    let n = (0.5 * rate_hz).round() as usize;
    let ms = rate_hz / 1000.0;
    (0..n)
        .map(|i| {
            let t = i as f64 / ms;
            let edge = |t: f64| {
                let u = (t / 0.5).clamp(0.0, 1.0);
                0.5 - 0.5 * (std::f64::consts::PI * u).cos()
            };
            10.0 * (edge(t - 2.0) - edge(t - 252.0))
        })
        .collect()
}

/// Channel stepping: the mean current of one realization on the analytic dimple library
/// for the bench step, at 10 kHz for each local-error tolerance of `tolerances` (and the
/// tabulated propagator at the default tolerance); error is max |I − I_ref| / max |I_ref|
/// against a run at 1e-12 sampled at 10 kHz.
pub fn channels_study(tolerances: &[f64]) -> Result<Vec<WorkPoint>, FigureError> {
    let lib = Arc::new(Dimple::default().library(10.0, 21));
    let mut scene = Scene::default();
    scene.channels.realizations = 1;
    let w = bench_step(10_000.0);
    let run = |tol: f64, mode: ChainMode| -> Result<(f64, Vec<f64>, u64), FigureError> {
        let mut o = PredictOptions::default();
        o.ensemble.max_local_error = tol;
        o.ensemble.chain_mode = mode;
        o.ensemble.max_substeps = 4096;
        // Best of three: wall time on a shared machine is noisy.
        let mut best = f64::INFINITY;
        let mut last = None;
        for _ in 0..3 {
            let t = Instant::now();
            let p = predict_sweep(&scene, lib.clone(), &w, 10_000.0, &o).map_err(|source| {
                FigureError::Predict {
                    what: format!("bench step, tolerance {tol:e}"),
                    source,
                }
            })?;
            best = best.min(t.elapsed().as_secs_f64());
            last = Some(p);
        }
        let p = last.ok_or_else(|| FigureError::Protocol {
            name: "bench step".into(),
            message: "no run".into(),
        })?;
        Ok((best, p.current_mean_pa, p.channel_steps))
    };
    let (_, reference, _) = run(1e-12, ChainMode::Exact)?;
    let scale = reference
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(1e-300);
    let err = |i: &[f64]| {
        i.iter()
            .zip(&reference)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
            / scale
    };
    let mut out = Vec::new();
    for &tol in tolerances {
        let (wall, i, steps) = run(tol, ChainMode::Exact)?;
        out.push(WorkPoint {
            label: format!("exact, tol {tol:.0e}"),
            wall_s: wall,
            error: err(&i),
            detail: format!(
                "{steps} channel-steps, {:.1} ns/channel-step",
                wall * 1e9 / steps.max(1) as f64
            ),
        });
    }
    let (wall, i, steps) = run(
        crate::channels::stepping::DEFAULT_MAX_LOCAL_ERROR,
        ChainMode::Tabulated,
    )?;
    out.push(WorkPoint {
        label: "tabulated, default tol".into(),
        wall_s: wall,
        error: err(&i),
        detail: format!(
            "{steps} channel-steps, {:.1} ns/channel-step",
            wall * 1e9 / steps.max(1) as f64
        ),
    });
    Ok(out)
}

/// A log–log error-against-time panel of one study: a line through the points of the
/// main family (labels not starting with "tabulated"), and each point in the legend. A
/// point of error 0 (the reference run itself) cannot be drawn on a log axis and is left
/// out.
pub fn panel(title: &str, points: &[WorkPoint]) -> Panel {
    let points: Vec<&WorkPoint> = points.iter().filter(|p| p.error > 0.0).collect();
    let main: Vec<&WorkPoint> = points
        .iter()
        .copied()
        .filter(|p| !p.label.starts_with("tabulated"))
        .collect();
    let mut series = vec![Series::new(
        "",
        main.iter().map(|p| p.wall_s).collect(),
        main.iter().map(|p| p.error).collect(),
        Mark::Line,
        0,
    )];
    for (k, p) in points.iter().enumerate() {
        series.push(Series::new(
            p.label.clone(),
            vec![p.wall_s],
            vec![p.error],
            Mark::Points,
            k + 1,
        ));
    }
    Panel {
        title: title.to_string(),
        x_label: "wall time (s)".into(),
        y_label: "relative error".into(),
        series,
        log_x: true,
        log_y: true,
        ..Panel::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bench_step_has_the_documented_shape() {
        let w = bench_step(10_000.0);
        assert_eq!(w.len(), 5000);
        assert_eq!(w[0], 0.0);
        assert!((w[1000] - 10.0).abs() < 1e-12);
        assert!(w[4999].abs() < 1e-12);
        // Half-way up the edge at t = 2.25 ms.
        assert!((w[22] + w[23] - 10.0).abs() < 2.0);
    }
}
