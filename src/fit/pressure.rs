//! The pressure fit: p (optionally E too) from a force–indentation series, with a 95 %
//! profile-likelihood interval.
//!
//! Objective: `S = Σ ((F_i − F(w_i; p, E)) / σ_i)²`, with σ_i the data's `sd_un` column,
//! or σ_i = 1 (unweighted) without it. The model is the grid's interpolated curve
//! ([`ForceGrid`]); with E free it is `(E/E₀) F(w; p E₀/E)`, which is linear in E at a
//! fixed ratio q = p E₀/E, so E is solved in closed form inside every evaluation and each
//! profile is a one-dimensional minimization over ln q (Brent).
//!
//! Interval (profile likelihood): with known σ (an `sd_un` column), the set where
//! `S(θ) − S_min ≤ χ²₁(0.95) = 3.84`; without it, σ² is estimated as `S_min/(n − k)` and
//! the set is `S(θ) ≤ S_min (1 + F₁,ₙ₋ₖ(0.95)/(n − k))` (the F form, exact for a model
//! linear in its parameters, and wider than the χ² cut for few points). A bound that the
//! cut does not reach within the grid is reported open.

use serde::Serialize;

use super::data::ForceData;
use super::grid::ForceGrid;
use super::numeric::{CHI2_1_95, bisect_root, brent_min, student_t_quantile};

/// Which parameters the fit frees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FreeParams {
    /// p only; E and everything else from the scene.
    P,
    /// p and E.
    PE,
}

/// Settings of the fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// Which parameters are free.
    pub free: FreeParams,
    /// Iterations allowed to each one-dimensional minimization (Brent).
    pub max_iterations: usize,
    /// Tolerance of the minimizations and of the interval bounds, in ln p.
    pub tol_ln: f64,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            free: FreeParams::P,
            max_iterations: 200,
            tol_ln: 1e-7,
        }
    }
}

/// Why a fit gave no estimate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    /// The data cannot be fitted on this grid (too few points, too deep).
    #[error("{data}: {message}")]
    BadData {
        /// The data's source.
        data: String,
        /// What is wrong.
        message: String,
    },
    /// A minimization ran out of iterations.
    #[error(
        "the fit did not converge: {what} stopped after {iterations} iterations with the bracket still wider than {tol:.1e} in ln p"
    )]
    NotConverged {
        /// Which minimization.
        what: String,
        /// Iterations used.
        iterations: usize,
        /// The tolerance asked for.
        tol: f64,
    },
    /// The best fit lies at the edge of the grid: the data are softer (or stiffer) than
    /// every curve in it.
    #[error(
        "{what} = {value:.4} is at the {edge} edge of the grid ({grid_range}): the data are {adjective} than every curve of the grid{}; widen the grid (--p-min/--p-max) or check the data and the scene",
        inner_bound.map_or(String::new(), |b| format!(" (the profile cut still bounds p on the other side: 95 % {} {b:.4} kPa)", if *edge == "lower" { "upper bound" } else { "lower bound" }))
    )]
    AtGridEdge {
        /// The 95 % bound on the grid's inner side (the profile's cut crossed toward the
        /// interior), kPa; `None` with E free or when the cut is not reached.
        inner_bound: Option<f64>,
        /// Which parameter (`p` or `p/E`).
        what: String,
        /// Its value at the best fit.
        value: f64,
        /// `lower` or `upper`.
        edge: &'static str,
        /// The grid's range, in words.
        grid_range: String,
        /// `softer` or `stiffer`.
        adjective: &'static str,
    },
}

/// One fitted parameter with its interval.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Estimate {
    /// The best fit.
    pub value: f64,
    /// Lower bound of the 95 % interval; `None` when the cut is not reached within the
    /// grid (then the interval is open below: `open_below` is the last value tried).
    pub lower: Option<f64>,
    /// Upper bound of the 95 % interval; `None` when open.
    pub upper: Option<f64>,
    /// Where the search for an open lower bound stopped.
    pub open_below: Option<f64>,
    /// Where the search for an open upper bound stopped.
    pub open_above: Option<f64>,
}

impl Estimate {
    /// Whether `v` lies inside the interval (an open side counts as reaching past it).
    pub fn covers(&self, v: f64) -> bool {
        self.lower.is_none_or(|l| v >= l) && self.upper.is_none_or(|u| v <= u)
    }
}

/// How the interval was cut.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IntervalMethod {
    /// `chi-square` (σ from the data's sd column) or `F` (σ from the residuals).
    pub kind: &'static str,
    /// In words.
    pub description: String,
    /// The interval is where the profile of S exceeds its minimum by at most this.
    pub delta_s: f64,
}

/// Convergence of the fit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Convergence {
    /// Whether every minimization and bound converged.
    pub converged: bool,
    /// Iterations of the main minimization.
    pub iterations: usize,
    /// Function evaluations of the whole fit (profiles included).
    pub evaluations: usize,
    /// In words.
    pub reason: String,
}

/// The result of a pressure fit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PressureFit {
    /// The data's source.
    pub source: String,
    /// Which parameters were free.
    pub free: FreeParams,
    /// Internal pressure p, kPa.
    pub p_kpa: Estimate,
    /// Young's modulus E, MPa (fitted when free, else the scene's, without interval).
    pub e_mpa: Option<Estimate>,
    /// The scene's E, MPa (held fixed when only p is free).
    pub e_scene_mpa: f64,
    /// Number of data points.
    pub points: usize,
    /// Degrees of freedom n − k.
    pub dof: usize,
    /// Minimum of the objective S (weighted with known σ).
    pub s_min: f64,
    /// RMS of the force residuals, µN.
    pub rms_un: f64,
    /// RMS of the weighted residuals (r_i/σ_i; ≈ 1 when the sd column is right); `None`
    /// without an sd column.
    pub weighted_rms: Option<f64>,
    /// σ estimated from the residuals, µN (no sd column), `None` with one.
    pub sigma_est_un: Option<f64>,
    /// The interval's cut.
    pub interval: IntervalMethod,
    /// Convergence record.
    pub convergence: Convergence,
    /// Fitted force at each data depth, µN.
    pub fitted_un: Vec<f64>,
    /// Warnings that do not stop the fit (open interval, poor χ²).
    pub warnings: Vec<String>,
}

/// The objective over (ln q, s), with q = p E₀/E in kPa on the grid and s = E/E₀.
struct Objective<'a> {
    grid: &'a ForceGrid,
    w: &'a [f64],
    f: &'a [f64],
    inv_var: Vec<f64>,
    evaluations: usize,
}

impl Objective<'_> {
    fn model(&self, q: f64) -> Vec<f64> {
        self.grid.forces(q, self.w)
    }

    /// S at ratio q and scale s.
    fn s_at(&mut self, q: f64, s: f64) -> f64 {
        self.evaluations += 1;
        let g = self.model(q);
        g.iter()
            .zip(self.f)
            .zip(&self.inv_var)
            .map(|((g, f), iv)| (f - s * g) * (f - s * g) * iv)
            .sum()
    }

    /// The best scale at q (weighted least squares, closed form) and S there.
    fn s_best_scale(&mut self, q: f64) -> (f64, f64) {
        self.evaluations += 1;
        let g = self.model(q);
        let (mut num, mut den) = (0.0, 0.0);
        for ((g, f), iv) in g.iter().zip(self.f).zip(&self.inv_var) {
            num += g * f * iv;
            den += g * g * iv;
        }
        let s = if den > 0.0 {
            (num / den).max(1e-12)
        } else {
            1.0
        };
        let ss = g
            .iter()
            .zip(self.f)
            .zip(&self.inv_var)
            .map(|((g, f), iv)| (f - s * g) * (f - s * g) * iv)
            .sum();
        (s, ss)
    }
}

/// Minimizes `h(ln q)` over the grid's range: a scan of the grid's pressures and their
/// midpoints, then Brent in the bracket around the best. Returns (ln q, h, iterations,
/// converged).
fn minimize_ln_q(
    h: &mut dyn FnMut(f64) -> f64,
    lo: f64,
    hi: f64,
    knots: &[f64],
    opts: &FitOptions,
) -> (f64, f64, usize, bool) {
    let mut pts: Vec<f64> = Vec::with_capacity(2 * knots.len());
    for (i, &k) in knots.iter().enumerate() {
        pts.push(k);
        if i + 1 < knots.len() {
            pts.push(0.5 * (k + knots[i + 1]));
        }
    }
    pts.retain(|&x| x >= lo && x <= hi);
    pts.insert(0, lo);
    pts.push(hi);
    pts.dedup();
    let vals: Vec<f64> = pts.iter().map(|&x| h(x)).collect();
    let best = (0..pts.len())
        .min_by(|&a, &b| vals[a].total_cmp(&vals[b]))
        .unwrap_or(0);
    let a = pts[best.saturating_sub(1)];
    let b = pts[(best + 1).min(pts.len() - 1)];
    let m = brent_min(h, a, b, opts.tol_ln, opts.max_iterations);
    if m.f <= vals[best] {
        (m.x, m.f, m.iterations, m.converged)
    } else {
        (pts[best], vals[best], m.iterations, m.converged)
    }
}

/// Fits p (and E) to `data` through `grid` (module docs).
pub fn fit_pressure(
    data: &ForceData,
    grid: &ForceGrid,
    opts: &FitOptions,
) -> Result<PressureFit, FitError> {
    let bad = |message: String| FitError::BadData {
        data: data.source.clone(),
        message,
    };
    let k = match opts.free {
        FreeParams::P => 1,
        FreeParams::PE => 2,
    };
    let n = data.len();
    if data.force_un.len() != n || data.sd_un.as_ref().is_some_and(|s| s.len() != n) {
        return Err(bad("columns of different lengths".into()));
    }
    let known_sigma = data.sd_un.is_some();
    let need = if known_sigma { k } else { k + 1 };
    if data.indented_points() < need {
        return Err(bad(format!(
            "{} point(s) with depth > 0: fitting {k} parameter(s) {} needs at least {need}",
            data.indented_points(),
            if known_sigma {
                "with known σ"
            } else {
                "and σ"
            }
        )));
    }
    if data.max_depth_um() > grid.w_max_um() * (1.0 + 1e-12) {
        return Err(bad(format!(
            "depth {} µm is beyond the grid's deepest {} µm",
            data.max_depth_um(),
            grid.w_max_um()
        )));
    }
    if let Some(bad_v) = data
        .w_um
        .iter()
        .chain(&data.force_un)
        .find(|v| !v.is_finite())
    {
        return Err(bad(format!("non-finite value {bad_v}")));
    }
    let inv_var: Vec<f64> = match &data.sd_un {
        Some(sd) => {
            if let Some(s) = sd.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
                return Err(bad(format!("sd_un = {s}: expected > 0")));
            }
            sd.iter().map(|s| 1.0 / (s * s)).collect()
        }
        None => vec![1.0; n],
    };
    let mut obj = Objective {
        grid,
        w: &data.w_um,
        f: &data.force_un,
        inv_var,
        evaluations: 0,
    };
    let (lo, hi) = (grid.p_min_kpa().ln(), grid.p_max_kpa().ln());
    let knots: Vec<f64> = grid.p_kpa.iter().map(|p| p.ln()).collect();
    let e0 = grid.youngs_modulus_mpa;

    // Main minimization over ln q (q = p at E₀ when only p is free).
    let free_e = opts.free == FreeParams::PE;
    let main = |x: f64, o: &mut Objective| {
        if free_e {
            o.s_best_scale(x.exp()).1
        } else {
            o.s_at(x.exp(), 1.0)
        }
    };
    let dof = n - k;
    let (x_hat, s_min, iterations, converged) = {
        let mut h = |x: f64| main(x, &mut obj);
        minimize_ln_q(&mut h, lo, hi, &knots, opts)
    };
    if !converged {
        return Err(FitError::NotConverged {
            what: "the minimization of S over ln p".into(),
            iterations,
            tol: opts.tol_ln,
        });
    }
    // The interval's cut.
    let interval = if known_sigma {
        IntervalMethod {
            kind: "chi-square",
            description:
                "profile likelihood with σ from the sd_un column: S(θ) − S_min ≤ χ²₁(0.95) = 3.84"
                    .into(),
            delta_s: CHI2_1_95,
        }
    } else {
        let t = student_t_quantile(0.95, dof);
        let f1 = t * t;
        IntervalMethod {
            kind: "F",
            description: format!(
                "profile likelihood with σ estimated from the residuals (equal weights): S(θ) ≤ S_min (1 + F₁,{dof}(0.95)/{dof}), F₁,{dof}(0.95) = {f1:.3}"
            ),
            delta_s: s_min * f1 / dof as f64,
        }
    };
    let cut = interval.delta_s;

    let edge_tol = 10.0 * opts.tol_ln + 1e-9;
    let what = if free_e { "p/E (as p at E₀)" } else { "p" };
    let range = format!(
        "{} to {} kPa{}",
        grid.p_min_kpa(),
        grid.p_max_kpa(),
        if free_e {
            format!(" at E₀ = {e0} MPa")
        } else {
            String::new()
        }
    );
    if x_hat - lo < edge_tol || hi - x_hat < edge_tol {
        let lower = x_hat - lo < edge_tol;
        let inner_bound = if free_e {
            None
        } else {
            let mut prof = |x: f64| obj.s_at(x.exp(), 1.0) - s_min - cut;
            match bound(&mut prof, x_hat, if lower { hi } else { lo }, opts) {
                (Bound::At(x), _) => Some(x.exp()),
                _ => None,
            }
        };
        return Err(FitError::AtGridEdge {
            inner_bound,
            what: what.to_string(),
            value: x_hat.exp(),
            edge: if lower { "lower" } else { "upper" },
            grid_range: range,
            adjective: if lower { "softer" } else { "stiffer" },
        });
    }
    let q_hat = x_hat.exp();
    let s_hat = if free_e {
        obj.s_best_scale(q_hat).0
    } else {
        1.0
    };
    let p_hat = q_hat * s_hat;
    let fitted_un: Vec<f64> = obj.model(q_hat).iter().map(|g| s_hat * g).collect();

    let mut warnings = Vec::new();
    let mut all_converged = true;
    let bound_fail = |name: &str, side: &str| {
        format!("the {side} bound of the {name} interval did not converge")
    };

    // Profile of p.
    let p_est;
    let e_est;
    if !free_e {
        let mut prof = |x: f64| obj.s_at(x.exp(), 1.0) - s_min - cut;
        let (lower, ob) = bound(&mut prof, x_hat, lo, opts);
        let (upper, oa) = bound(&mut prof, x_hat, hi, opts);
        for (b, side) in [(&lower, "lower"), (&upper, "upper")] {
            if let Bound::Failed = b {
                all_converged = false;
                warnings.push(bound_fail("p", side));
            }
        }
        p_est = estimate(p_hat, lower, upper, ob, oa);
        e_est = None;
    } else {
        // Profile of p: at fixed p, minimize over q (then s = p/q) within the grid.
        let lp_hat = p_hat.ln();
        let mut prof_p = |lp: f64| {
            let p = lp.exp();
            let mut h = |x: f64| obj.s_at(x.exp(), p / x.exp());
            let (_, v, _, _) = minimize_ln_q(&mut h, lo, hi, &knots, opts);
            v - s_min - cut
        };
        let span = 3.0 * std::f64::consts::LN_10; // search three decades either side
        let (lower, ob) = bound(&mut prof_p, lp_hat, lp_hat - span, opts);
        let (upper, oa) = bound(&mut prof_p, lp_hat, lp_hat + span, opts);
        // Profile of E: at fixed s, minimize over q.
        let ls_hat = s_hat.ln();
        let mut prof_e = |ls: f64| {
            let s = ls.exp();
            let mut h = |x: f64| obj.s_at(x.exp(), s);
            let (_, v, _, _) = minimize_ln_q(&mut h, lo, hi, &knots, opts);
            v - s_min - cut
        };
        let (el, eob) = bound(&mut prof_e, ls_hat, ls_hat - span, opts);
        let (eu, eoa) = bound(&mut prof_e, ls_hat, ls_hat + span, opts);
        for (b, name, side) in [
            (&lower, "p", "lower"),
            (&upper, "p", "upper"),
            (&el, "E", "lower"),
            (&eu, "E", "upper"),
        ] {
            if let Bound::Failed = b {
                all_converged = false;
                warnings.push(bound_fail(name, side));
            }
        }
        p_est = estimate(p_hat, lower, upper, ob, oa);
        let scale = |b: Bound| match b {
            Bound::At(x) => Bound::At(x + e0.ln()),
            other => other,
        };
        e_est = Some(estimate(
            s_hat * e0,
            scale(el),
            scale(eu),
            eob.map(|v| v * e0),
            eoa.map(|v| v * e0),
        ));
    }
    for (est, name, unit) in [(Some(&p_est), "p", "kPa"), (e_est.as_ref(), "E", "MPa")] {
        let Some(est) = est else { continue };
        if let Some(v) = est.open_below {
            warnings.push(format!(
                "the 95 % interval of {name} is open below: the cut is not reached down to {v:.4} {unit} (the data do not bound {name} from below)"
            ));
        }
        if let Some(v) = est.open_above {
            warnings.push(format!(
                "the 95 % interval of {name} is open above: the cut is not reached up to {v:.4} {unit} (the data do not bound {name} from above)"
            ));
        }
    }

    let resid: Vec<f64> = data
        .force_un
        .iter()
        .zip(&fitted_un)
        .map(|(f, m)| f - m)
        .collect();
    let rms_un = (resid.iter().map(|r| r * r).sum::<f64>() / n as f64).sqrt();
    let weighted_rms = known_sigma.then(|| (s_min / n as f64).sqrt());
    let sigma_est_un = (!known_sigma && dof > 0).then(|| (s_min / dof as f64).sqrt());
    if known_sigma && dof > 0 {
        // χ²_ν upper 0.1 % point, Wilson–Hilferty.
        let nu = dof as f64;
        let z = 3.090_232;
        let c = 2.0 / (9.0 * nu);
        let crit = nu * (1.0 - c + z * c.sqrt()).powi(3);
        if s_min > crit {
            warnings.push(format!(
                "χ² = {s_min:.1} on {dof} degrees of freedom (p < 0.001): the residuals are larger than sd_un says, or the model does not fit these data; the interval is too narrow"
            ));
        }
    }
    Ok(PressureFit {
        source: data.source.clone(),
        free: opts.free,
        p_kpa: p_est,
        e_mpa: e_est,
        e_scene_mpa: e0,
        points: n,
        dof,
        s_min,
        rms_un,
        weighted_rms,
        sigma_est_un,
        interval,
        convergence: Convergence {
            converged: all_converged,
            iterations,
            evaluations: obj.evaluations,
            reason: if all_converged {
                format!(
                    "Brent converged to {:.0e} in ln p after {iterations} iterations; the interval bounds bisected to the same tolerance",
                    opts.tol_ln
                )
            } else {
                "the estimate converged but an interval bound did not (see warnings)".into()
            },
        },
        fitted_un,
        warnings,
    })
}

/// An interval bound in ln units.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Bound {
    At(f64),
    /// The cut is not reached before the limit (the limit's exp is kept).
    Open(f64),
    Failed,
}

/// Walks from `x_hat` toward `limit` in steps of 0.1 in ln units until `g` (the profile
/// less its minimum less the cut) turns positive, then bisects.
fn bound(
    g: &mut dyn FnMut(f64) -> f64,
    x_hat: f64,
    limit: f64,
    opts: &FitOptions,
) -> (Bound, Option<f64>) {
    let dir = (limit - x_hat).signum();
    let mut prev = x_hat;
    let step = 0.1;
    loop {
        let next = if (limit - prev).abs() <= step {
            limit
        } else {
            prev + dir * step
        };
        let v = g(next);
        if v > 0.0 {
            return match bisect_root(g, prev, next, opts.tol_ln, 200) {
                Some(r) => (Bound::At(r), None),
                None => (Bound::Failed, None),
            };
        }
        if next == limit {
            return (Bound::Open(limit), Some(limit.exp()));
        }
        prev = next;
    }
}

fn estimate(
    value: f64,
    lower: Bound,
    upper: Bound,
    open_below: Option<f64>,
    open_above: Option<f64>,
) -> Estimate {
    let at = |b: Bound| match b {
        Bound::At(x) => Some(x.exp()),
        _ => None,
    };
    Estimate {
        value,
        lower: at(lower),
        upper: at(upper),
        open_below,
        open_above,
    }
}
