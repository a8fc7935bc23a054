//! A cached grid of force–indentation curves over the internal pressure p.
//!
//! The pressure fit needs only the bead force F(w; p), not the deformation gradient a
//! [`DeformationLibrary`](crate::mechanics::DeformationLibrary) holds: [`force_curve`]
//! runs the same indentation as [`solve_scene`](crate::mechanics::solve_scene) (same
//! mesh, Newton settings and depth steps, so the same forces) but skips the gradients, the
//! profiles, the energies and the bulk modulus. [`ForceGrid::build`] solves one curve per
//! pressure, log-spaced over [`GridSpec`]; [`load_or_build`] keeps the grid on disk under
//! the cache directory ([`crate::mechanics::cache::cache_dir`]), keyed by the scene's
//! mechanics with p left out.
//!
//! Between the grid's pressures, `ln F` at each grid depth is a natural cubic spline in
//! `ln p` (F ≈ c·p for a stiff worm and F → the unpressurized bending curve as p → 0, so
//! `ln F` against `ln p` is smooth and nearly linear at both ends); between depths, F is a
//! natural cubic spline in w through (0, 0). The error of both is measured against direct
//! solves at the midpoints by [`midpoint_errors`] (docs/fit.md).
//!
//! E enters only through p/E: for St Venant–Kirchhoff with the geometry given in the
//! pressurized state, scaling E and p (and the atmospheric pressure) by the same factor
//! scales every stress and the force by it and leaves the strains alone, and the mesh
//! depends on p/E only. So `F(w; p, E) = (E/E₀) F(w; p E₀/E, E₀)` and one grid over p at
//! the scene's E₀ serves a fit with E free too ([`ForceGrid::force_scaled`]).

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::numeric::Spline;
use crate::mechanics::study::MECHANICS_CODE_VERSION;
use crate::mechanics::{Control, IndentationModel, MeshParams, NewtonParams, Progress, SolveError};
use crate::scene::MechanicsScene;

/// The pressures and depths of a grid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GridSpec {
    /// Lowest pressure, kPa.
    pub p_min_kpa: f64,
    /// Highest pressure, kPa.
    pub p_max_kpa: f64,
    /// Curves per decade of p (log-spaced, both ends included).
    pub per_decade: usize,
    /// Deepest depth, µm.
    pub w_max_um: f64,
    /// Spacing of the depths, µm (uniform from 0 to `w_max_um`, as a library's).
    pub w_step_um: f64,
}

impl Default for GridSpec {
    /// 0.04–80 kPa (the paper's soft worms span 0.04–16 kPa, the stiff worm is 40 kPa),
    /// 8 curves per decade (28 curves), depths 0–12 µm every 0.5 µm.
    fn default() -> Self {
        GridSpec {
            p_min_kpa: 0.04,
            p_max_kpa: 80.0,
            per_decade: 8,
            w_max_um: 12.0,
            w_step_um: 0.5,
        }
    }
}

impl GridSpec {
    /// The grid's pressures, kPa: log-spaced from `p_min_kpa` to `p_max_kpa`.
    pub fn pressures_kpa(&self) -> Vec<f64> {
        let decades = (self.p_max_kpa / self.p_min_kpa).log10();
        let n = ((self.per_decade as f64 * decades).ceil() as usize).max(1);
        let ratio = self.p_max_kpa / self.p_min_kpa;
        (0..=n)
            .map(|k| match k {
                0 => self.p_min_kpa,
                k if k == n => self.p_max_kpa,
                k => self.p_min_kpa * ratio.powf(k as f64 / n as f64),
            })
            .collect()
    }

    /// The grid's depths, µm (0 to `w_max_um`, as [`crate::mechanics::solve_scene`] lays
    /// out a library's).
    pub fn depths_um(&self) -> Vec<f64> {
        let n = self.depth_intervals();
        (0..=n)
            .map(|k| self.w_max_um * k as f64 / n as f64)
            .collect()
    }

    fn depth_intervals(&self) -> usize {
        (self.w_max_um / self.w_step_um).ceil().max(1.0) as usize
    }

    /// Checks the ranges against the scene (the mechanics refuses depths beyond 0.8 R_out).
    pub fn validate(&self, scene: &MechanicsScene) -> Result<(), GridError> {
        let bad = |m: String| Err(GridError::Spec(m));
        let p_ok = self.p_min_kpa.is_finite()
            && self.p_max_kpa.is_finite()
            && self.p_min_kpa > 0.0
            && self.p_max_kpa > self.p_min_kpa;
        if !p_ok {
            return bad(format!(
                "pressures {}–{} kPa: expected 0 < p_min < p_max",
                self.p_min_kpa, self.p_max_kpa
            ));
        }
        if !(1..=50).contains(&self.per_decade) {
            return bad(format!(
                "{} curves per decade: expected 1–50",
                self.per_decade
            ));
        }
        let w_cap = 0.8 * scene.outer_radius_um;
        if !(self.w_max_um.is_finite() && self.w_max_um > 0.0 && self.w_max_um <= w_cap) {
            return bad(format!(
                "deepest depth {} µm: expected 0 < w_max ≤ 0.8 R_out = {w_cap:.1} µm",
                self.w_max_um
            ));
        }
        if !(self.w_step_um.is_finite() && self.w_step_um > 0.0 && self.w_step_um <= self.w_max_um)
        {
            return bad(format!(
                "depth step {} µm: expected 0 < step ≤ w_max",
                self.w_step_um
            ));
        }
        Ok(())
    }
}

/// Why a grid could not be built, read or used.
#[derive(Debug, thiserror::Error)]
pub enum GridError {
    /// The grid's ranges are wrong.
    #[error("force grid: {0}")]
    Spec(String),
    /// One curve's mechanics failed.
    #[error("force grid: the curve at p = {p_kpa:.4} kPa: {source}")]
    Solve {
        /// The curve's pressure, kPa.
        p_kpa: f64,
        /// The solver's error.
        source: SolveError,
    },
    /// A curve is not usable (a force ≤ 0 below the bead, not finite).
    #[error("force grid: {0}")]
    Invalid(String),
    /// The cache could not be written.
    #[error("force grid cache {path}: {message}")]
    Cache {
        /// The cache file.
        path: String,
        /// What went wrong.
        message: String,
    },
}

/// One curve's solve: forces at the asked depths and its record.
#[derive(Debug, Clone)]
pub struct CurveSolve {
    /// Force at each asked depth, µN (in the order asked).
    pub force_un: Vec<f64>,
    /// Newton iterations over all load steps.
    pub iterations: usize,
    /// Wall time, s.
    pub wall_s: f64,
}

/// The bead force of `scene` at each of `depths_um` (any order, ≥ 0), µN, by the
/// indentation model alone: the scene's preset mesh, default Newton settings, the bead
/// moved in steps of at most `step_um` through the depths in increasing order. With the
/// depths and step of a library ([`GridSpec::depths_um`]) the forces are the library's
/// `force_un` (the same solves in the same order).
pub fn force_curve(
    scene: &MechanicsScene,
    depths_um: &[f64],
    step_um: f64,
    observer: &mut dyn FnMut(Progress) -> Control,
) -> Result<CurveSolve, SolveError> {
    let t0 = Instant::now();
    if let Some(w) = depths_um.iter().find(|w| !(w.is_finite() && **w >= 0.0)) {
        return Err(SolveError::Invalid(format!(
            "depth {w} µm: expected a finite depth ≥ 0"
        )));
    }
    let w_max = depths_um.iter().fold(0.0f64, |m, &w| m.max(w));
    if w_max > 0.8 * scene.outer_radius_um {
        return Err(SolveError::Invalid(format!(
            "depth {w_max} µm: expected ≤ 0.8 R_out = {:.1} µm",
            0.8 * scene.outer_radius_um
        )));
    }
    if !(step_um.is_finite() && step_um > 0.0) {
        return Err(SolveError::Invalid(format!(
            "depth step {step_um} µm: expected > 0"
        )));
    }
    let mp = MeshParams::for_preset(scene.preset, scene);
    let newton = NewtonParams::default();
    let mut model = IndentationModel::new(scene, &mp, &newton, observer)?;
    model.step_um = step_um;
    let mut order: Vec<usize> = (0..depths_um.len()).collect();
    order.sort_by(|&a, &b| depths_um[a].total_cmp(&depths_um[b]));
    let mut force_un = vec![0.0; depths_um.len()];
    for i in order {
        model.indent_to(depths_um[i], observer)?;
        force_un[i] = model.force_un();
    }
    let iterations = model.report.steps.iter().map(|s| s.iterations).sum();
    Ok(CurveSolve {
        force_un,
        iterations,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

/// Where a grid build is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridProgress {
    /// Index of the curve being solved.
    pub curve: usize,
    /// Number of curves.
    pub curves: usize,
    /// Its pressure, kPa.
    pub p_kpa: f64,
    /// The mechanics' own progress within the curve.
    pub inner: Progress,
}

/// Force–indentation curves over a log-spaced range of p, for one scene with p left
/// free, and their interpolation (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct ForceGrid {
    /// Cache key: the scene's mechanics without p, the code version and the spec.
    pub key: String,
    /// The pressures and depths.
    pub spec: GridSpec,
    /// Young's modulus E₀ the curves were solved at, MPa.
    pub youngs_modulus_mpa: f64,
    /// The curves' pressures, kPa (increasing).
    pub p_kpa: Vec<f64>,
    /// The depths, µm (from 0, increasing).
    pub w_um: Vec<f64>,
    /// Force per pressure and depth, µN: `force_un[i][k]` at `p_kpa[i]`, `w_um[k]`.
    pub force_un: Vec<Vec<f64>>,
    /// Wall time of each curve's solve, s.
    pub solve_wall_s: Vec<f64>,
    /// Per depth k ≥ 1: ln F against ln p.
    splines: Vec<Spline>,
}

struct Stored {
    format: String,
    key: String,
    spec: GridSpec,
    youngs_modulus_mpa: f64,
    p_kpa: Vec<f64>,
    w_um: Vec<f64>,
    force_un: Vec<Vec<f64>>,
    solve_wall_s: Vec<f64>,
}

const FORMAT: &str = "wormtouch force grid 1";
const MAGIC: &[u8; 8] = b"WTFGRID\x01";

/// The cache key of a scene's grid: SHA-256 of the mechanics scene with p set to 0, the
/// mechanics code version, the Newton settings and the spec. Fails (rather than hashing an
/// empty text) where one of them does not serialize.
pub fn grid_key(scene: &MechanicsScene, spec: &GridSpec) -> Result<String, GridError> {
    use sha2::{Digest, Sha256};
    let mut s = scene.clone();
    s.pressure_kpa = 0.0;
    let json = |what: &str, v: Result<String, serde_json::Error>| {
        v.map_err(|e| GridError::Spec(format!("cache key: the {what} do not serialize: {e}")))
    };
    let text = format!(
        "{FORMAT}|{}|{MECHANICS_CODE_VERSION}|{}|{}",
        json("mechanics settings", serde_json::to_string(&s))?,
        json(
            "Newton settings",
            serde_json::to_string(&NewtonParams::default())
        )?,
        json("grid settings", serde_json::to_string(spec))?,
    );
    Ok(hex::encode(Sha256::digest(text.as_bytes())))
}

/// The grid's file in a cache directory.
pub fn grid_file(cache_dir: &Path, key: &str) -> PathBuf {
    cache_dir.join(format!("{key}.wtgrid"))
}

impl ForceGrid {
    /// Solves one curve per pressure of `spec` on `scene` (its p is ignored).
    pub fn build(
        scene: &MechanicsScene,
        spec: &GridSpec,
        observer: &mut dyn FnMut(GridProgress) -> Control,
    ) -> Result<ForceGrid, GridError> {
        spec.validate(scene)?;
        let p_kpa = spec.pressures_kpa();
        let w_um = spec.depths_um();
        let step = spec.w_max_um / spec.depth_intervals() as f64;
        let mut force_un = Vec::with_capacity(p_kpa.len());
        let mut solve_wall_s = Vec::with_capacity(p_kpa.len());
        let curves = p_kpa.len();
        for (curve, &p) in p_kpa.iter().enumerate() {
            let mut s = scene.clone();
            s.pressure_kpa = p;
            let mut inner = |pr: Progress| {
                observer(GridProgress {
                    curve,
                    curves,
                    p_kpa: p,
                    inner: pr,
                })
            };
            let c = force_curve(&s, &w_um, step, &mut inner)
                .map_err(|source| GridError::Solve { p_kpa: p, source })?;
            force_un.push(c.force_un);
            solve_wall_s.push(c.wall_s);
        }
        ForceGrid::from_parts(Stored {
            format: FORMAT.into(),
            key: grid_key(scene, spec)?,
            spec: *spec,
            youngs_modulus_mpa: scene.youngs_modulus_mpa,
            p_kpa,
            w_um,
            force_un,
            solve_wall_s,
        })
    }

    fn from_parts(s: Stored) -> Result<ForceGrid, GridError> {
        let bad = |m: String| Err(GridError::Invalid(m));
        if s.format != FORMAT {
            return bad(format!("format {:?}, expected {FORMAT:?}", s.format));
        }
        let (np, nw) = (s.p_kpa.len(), s.w_um.len());
        if np < 2 || nw < 2 || s.force_un.len() != np || s.force_un.iter().any(|c| c.len() != nw) {
            return bad(format!(
                "{np} pressures × {nw} depths do not match the forces"
            ));
        }
        if s.w_um[0] != 0.0 || s.w_um.windows(2).any(|w| w[1] <= w[0]) {
            return bad("depths must start at 0 and increase".into());
        }
        if s.p_kpa.windows(2).any(|w| w[1] <= w[0]) || s.p_kpa[0] <= 0.0 {
            return bad("pressures must be > 0 and increase".into());
        }
        for (i, c) in s.force_un.iter().enumerate() {
            if let Some(k) = (1..nw).find(|&k| !(c[k].is_finite() && c[k] > 0.0)) {
                return bad(format!(
                    "the curve at p = {} kPa has force {} µN at w = {} µm (expected > 0)",
                    s.p_kpa[i], c[k], s.w_um[k]
                ));
            }
        }
        let lp: Vec<f64> = s.p_kpa.iter().map(|p| p.ln()).collect();
        let mut splines = Vec::with_capacity(nw - 1);
        for k in 1..nw {
            let lf: Vec<f64> = s.force_un.iter().map(|c| c[k].ln()).collect();
            splines.push(
                Spline::new(&lp, &lf).ok_or_else(|| GridError::Invalid("spline in ln p".into()))?,
            );
        }
        Ok(ForceGrid {
            key: s.key,
            spec: s.spec,
            youngs_modulus_mpa: s.youngs_modulus_mpa,
            p_kpa: s.p_kpa,
            w_um: s.w_um,
            force_un: s.force_un,
            solve_wall_s: s.solve_wall_s,
            splines,
        })
    }

    /// Serializes the grid (little-endian): magic `WTFGRID\x01`, u32 key length, the key,
    /// the spec (5 × f64: p_min, p_max, per_decade, w_max, w_step), E₀, u32 n_p, u32 n_w,
    /// then f64 arrays p (n_p), w (n_w), force (n_p·n_w, by pressure), wall (n_p).
    pub fn encode(&self) -> Vec<u8> {
        let mut b = Vec::new();
        b.extend_from_slice(MAGIC);
        b.extend_from_slice(&(self.key.len() as u32).to_le_bytes());
        b.extend_from_slice(self.key.as_bytes());
        let sp = &self.spec;
        for v in [
            sp.p_min_kpa,
            sp.p_max_kpa,
            sp.per_decade as f64,
            sp.w_max_um,
            sp.w_step_um,
            self.youngs_modulus_mpa,
        ] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&(self.p_kpa.len() as u32).to_le_bytes());
        b.extend_from_slice(&(self.w_um.len() as u32).to_le_bytes());
        for v in self
            .p_kpa
            .iter()
            .chain(&self.w_um)
            .chain(self.force_un.iter().flatten())
            .chain(&self.solve_wall_s)
        {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b
    }

    /// Parses a grid written by [`ForceGrid::encode`], checking every size and value
    /// before allocating.
    pub fn decode(bytes: &[u8]) -> Result<ForceGrid, GridError> {
        let bad = |m: &str| GridError::Invalid(format!("cache file: {m}"));
        let mut o = 0usize;
        let mut take = |n: usize| -> Result<&[u8], GridError> {
            let end = o
                .checked_add(n)
                .filter(|&e| e <= bytes.len())
                .ok_or_else(|| bad("truncated"))?;
            let s = &bytes[o..end];
            o = end;
            Ok(s)
        };
        if take(8)? != MAGIC {
            return Err(bad("not a wormtouch force grid (magic or version differs)"));
        }
        let u32_of = |s: &[u8]| u32::from_le_bytes([s[0], s[1], s[2], s[3]]) as usize;
        let f64_of =
            |s: &[u8]| f64::from_le_bytes([s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7]]);
        let nk = u32_of(take(4)?);
        let key = std::str::from_utf8(take(nk)?)
            .map_err(|_| bad("key is not UTF-8"))?
            .to_string();
        let h: Vec<f64> = take(48)?.chunks_exact(8).map(f64_of).collect();
        let np = u32_of(take(4)?);
        let nw = u32_of(take(4)?);
        let total = np
            .checked_mul(nw)
            .and_then(|v| v.checked_add(2 * np + nw))
            .and_then(|v| v.checked_mul(8))
            .ok_or_else(|| bad("sizes overflow"))?;
        let rest = take(total)?;
        if o != bytes.len() {
            return Err(bad("trailing bytes"));
        }
        let vals: Vec<f64> = rest.chunks_exact(8).map(f64_of).collect();
        let (p_kpa, r) = vals.split_at(np);
        let (w_um, r) = r.split_at(nw);
        let (forces, wall) = r.split_at(np * nw);
        if !(h[2].is_finite() && h[2] >= 1.0 && h[2] <= 1e3) {
            return Err(bad("curves per decade out of range"));
        }
        ForceGrid::from_parts(Stored {
            format: FORMAT.into(),
            key,
            spec: GridSpec {
                p_min_kpa: h[0],
                p_max_kpa: h[1],
                per_decade: h[2] as usize,
                w_max_um: h[3],
                w_step_um: h[4],
            },
            youngs_modulus_mpa: h[5],
            p_kpa: p_kpa.to_vec(),
            w_um: w_um.to_vec(),
            force_un: forces.chunks(nw.max(1)).map(<[f64]>::to_vec).collect(),
            solve_wall_s: wall.to_vec(),
        })
    }

    /// Lowest pressure of the grid, kPa.
    pub fn p_min_kpa(&self) -> f64 {
        self.p_kpa[0]
    }

    /// Highest pressure of the grid, kPa.
    pub fn p_max_kpa(&self) -> f64 {
        self.p_kpa[self.p_kpa.len() - 1]
    }

    /// Deepest depth of the grid, µm.
    pub fn w_max_um(&self) -> f64 {
        self.w_um[self.w_um.len() - 1]
    }

    /// The force at every grid depth for pressure `p_kpa` (interpolated in ln p; outside
    /// the grid's range the end cubic continues, which the fit never asks for), µN.
    pub fn curve_at(&self, p_kpa: f64) -> Vec<f64> {
        let lp = p_kpa.ln();
        std::iter::once(0.0)
            .chain(self.splines.iter().map(|s| s.eval(lp).exp()))
            .collect()
    }

    /// The force at each of `depths_um` (within 0..=w_max) for pressure `p_kpa` at the
    /// grid's E, µN.
    pub fn forces(&self, p_kpa: f64, depths_um: &[f64]) -> Vec<f64> {
        let c = self.curve_at(p_kpa);
        // The depths increase and the forces are finite, so the spline exists.
        let s = Spline::new(&self.w_um, &c);
        depths_um
            .iter()
            .map(|&w| match &s {
                _ if w <= 0.0 => 0.0,
                Some(s) => {
                    let f = s.eval(w);
                    if f > 0.0 {
                        f
                    } else {
                        linear(&self.w_um, &c, w)
                    }
                }
                None => linear(&self.w_um, &c, w),
            })
            .collect()
    }

    /// The force at each of `depths_um` for pressure `p_kpa` and Young's modulus
    /// `e_mpa`, by the p/E scaling (module docs): `(E/E₀) F(w; p E₀/E, E₀)`.
    pub fn force_scaled(&self, p_kpa: f64, e_mpa: f64, depths_um: &[f64]) -> Vec<f64> {
        let s = e_mpa / self.youngs_modulus_mpa;
        self.forces(p_kpa / s, depths_um)
            .into_iter()
            .map(|f| s * f)
            .collect()
    }
}

fn linear(x: &[f64], y: &[f64], t: f64) -> f64 {
    let i = x.partition_point(|&v| v <= t).clamp(1, x.len() - 1) - 1;
    let f = (t - x[i]) / (x[i + 1] - x[i]);
    y[i] * (1.0 - f) + y[i + 1] * f
}

/// The scene's grid from `cache_dir` if present and valid (second value `true`), else
/// built and stored there.
pub fn load_or_build(
    scene: &MechanicsScene,
    spec: &GridSpec,
    cache_dir: &Path,
    observer: &mut dyn FnMut(GridProgress) -> Control,
) -> Result<(ForceGrid, bool), GridError> {
    spec.validate(scene)?;
    let key = grid_key(scene, spec)?;
    let file = grid_file(cache_dir, &key);
    if let Ok(bytes) = std::fs::read(&file)
        && let Ok(g) = ForceGrid::decode(&bytes)
        && g.key == key
    {
        return Ok((g, true));
    }
    let g = ForceGrid::build(scene, spec, observer)?;
    write_atomic(&file, &g.encode())?;
    Ok((g, false))
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), GridError> {
    let err = |e: std::io::Error| GridError::Cache {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    crate::atomic::write_atomic(path, bytes).map_err(err)
}

/// The interpolation error at the geometric midpoint between two grid pressures, against
/// a direct solve there on depths every half grid step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MidpointError {
    /// The midpoint pressure √(p_i p_{i+1}), kPa.
    pub p_kpa: f64,
    /// Largest |F_grid − F_direct| / F_direct at the grid depths (interpolation in p only).
    pub max_rel_at_grid_depths: f64,
    /// Largest relative error at the depth midpoints from 1 µm on (in p and w).
    pub max_rel_at_mid_depths: f64,
    /// Largest relative error at depth midpoints shallower than 1 µm.
    pub max_rel_shallow: f64,
    /// Largest absolute error anywhere, µN.
    pub max_abs_un: f64,
}

/// Measures the grid's interpolation error at the midpoints of the pressure intervals
/// `intervals` (indices i of [p_i, p_{i+1}]) by direct solves of `scene` (its p ignored).
pub fn midpoint_errors(
    grid: &ForceGrid,
    scene: &MechanicsScene,
    intervals: &[usize],
    observer: &mut dyn FnMut(Progress) -> Control,
) -> Result<Vec<MidpointError>, GridError> {
    let step = grid.w_um[1] - grid.w_um[0];
    let n = 2 * (grid.w_um.len() - 1);
    let depths: Vec<f64> = (0..=n)
        .map(|k| grid.w_max_um() * k as f64 / n as f64)
        .collect();
    let mut out = Vec::new();
    for &i in intervals {
        if i + 1 >= grid.p_kpa.len() {
            return Err(GridError::Spec(format!(
                "interval {i}: the grid has {} pressures",
                grid.p_kpa.len()
            )));
        }
        let p = (grid.p_kpa[i] * grid.p_kpa[i + 1]).sqrt();
        let mut s = scene.clone();
        s.youngs_modulus_mpa = grid.youngs_modulus_mpa;
        s.pressure_kpa = p;
        let direct = force_curve(&s, &depths, 0.5 * step, observer)
            .map_err(|source| GridError::Solve { p_kpa: p, source })?;
        let interp = grid.forces(p, &depths);
        let mut e = MidpointError {
            p_kpa: p,
            max_rel_at_grid_depths: 0.0,
            max_rel_at_mid_depths: 0.0,
            max_rel_shallow: 0.0,
            max_abs_un: 0.0,
        };
        for k in 1..=n {
            let (d, g) = (direct.force_un[k], interp[k]);
            let rel = (g - d).abs() / d.abs().max(1e-300);
            e.max_abs_un = e.max_abs_un.max((g - d).abs());
            if k % 2 == 0 {
                e.max_rel_at_grid_depths = e.max_rel_at_grid_depths.max(rel);
            } else if depths[k] >= 1.0 {
                e.max_rel_at_mid_depths = e.max_rel_at_mid_depths.max(rel);
            } else {
                e.max_rel_shallow = e.max_rel_shallow.max(rel);
            }
        }
        out.push(e);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn synthetic(spec: GridSpec) -> ForceGrid {
        // F = (a p + b) w (1 + w/25): ln F is smooth in ln p, as the real curves are.
        let p_kpa = spec.pressures_kpa();
        let w_um = spec.depths_um();
        let force_un = p_kpa
            .iter()
            .map(|p| {
                w_um.iter()
                    .map(|w| (0.03 * p + 0.05) * w * (1.0 + w / 25.0))
                    .collect()
            })
            .collect();
        ForceGrid::from_parts(Stored {
            format: FORMAT.into(),
            key: "k".into(),
            spec,
            youngs_modulus_mpa: 4.0,
            solve_wall_s: vec![0.0; p_kpa.len()],
            p_kpa,
            w_um,
            force_un,
        })
        .unwrap()
    }

    #[test]
    fn spec_lays_out_log_spaced_pressures_and_library_depths() {
        let s = GridSpec::default();
        let p = s.pressures_kpa();
        assert_eq!(p.len(), 28);
        assert_eq!((p[0], p[27]), (0.04, 80.0));
        let r = p[1] / p[0];
        assert!(p.windows(2).all(|w| (w[1] / w[0] - r).abs() < 1e-12));
        let w = s.depths_um();
        assert_eq!((w.len(), w[1], w[24]), (25, 0.5, 12.0));
        let scene = MechanicsScene::default();
        assert!(s.validate(&scene).is_ok());
        let deep = GridSpec {
            w_max_um: 30.0,
            ..s
        };
        assert!(
            deep.validate(&scene)
                .unwrap_err()
                .to_string()
                .contains("0.8 R_out")
        );
    }

    #[test]
    fn interpolation_is_close_on_a_smooth_family_and_exact_at_the_nodes() {
        let g = synthetic(GridSpec::default());
        let exact = |p: f64, w: f64| (0.03 * p + 0.05) * w * (1.0 + w / 25.0);
        for &p in &[0.04, 0.0517, 1.6, 7.3, 55.0, 80.0] {
            let ws = [0.25, 1.0, 3.3, 9.75, 12.0];
            for (w, f) in ws.iter().zip(g.forces(p, &ws)) {
                let e = exact(p, *w);
                assert!((f - e).abs() / e < 5e-4, "p {p} w {w}: {f} vs {e}");
            }
        }
        let f = g.force_scaled(3.2, 8.0, &[5.0])[0];
        assert!((f - 2.0 * exact(1.6, 5.0)).abs() / f < 2e-4);
    }

    #[test]
    fn cache_bytes_round_trip_and_bad_grids_are_refused() {
        let g = synthetic(GridSpec {
            per_decade: 2,
            ..GridSpec::default()
        });
        let b = g.encode();
        assert_eq!(ForceGrid::decode(&b).unwrap(), g);
        for cut in [0, 7, 12, 40, b.len() - 1] {
            assert!(ForceGrid::decode(&b[..cut]).is_err(), "cut at {cut}");
        }
        // A negative force in curve 1 at depth 3.
        let nk = g.key.len();
        let at = 8 + 4 + nk + 48 + 8 + 8 * (g.p_kpa.len() + g.w_um.len()) + 8 * (g.w_um.len() + 3);
        let mut neg = b.clone();
        neg[at..at + 8].copy_from_slice(&(-1.0f64).to_le_bytes());
        let e = ForceGrid::decode(&neg).unwrap_err().to_string();
        assert!(e.contains("expected > 0"), "{e}");
        let mut huge = b;
        huge[8 + 4 + nk + 48..8 + 4 + nk + 52].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(ForceGrid::decode(&huge).is_err());
    }
}
