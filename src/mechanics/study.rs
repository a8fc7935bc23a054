//! One mechanics scene solved end to end: stress-free geometry, pressurized state,
//! indentation over a grid of depths, and what the rest of wormtouch reads from it
//! (the deformation library, the force–indentation curve, the profiles, the bulk modulus).

use std::time::Instant;

use serde::Serialize;

use super::element::Svk;
use super::indent::{IndentationModel, MeshInfo, MeshParams};
use super::library::DeformationLibrary;
use super::pressurize::{RingState, RingWorkspace, TubeLoads, pressurize_ring_from};
use super::reference;
use super::solver::{Control, NewtonParams, Progress, SolveError, SolveReport};
use crate::scene::{Ends, MechanicsScene};

/// How a library is computed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LibraryParams {
    /// The mesh; `None` takes the scene's preset.
    pub mesh: Option<MeshParams>,
    /// Newton settings.
    pub newton: NewtonParams,
    /// Spacing of the depth grid, µm (the grid is uniform from 0 to w_max).
    pub depth_step_um: f64,
}

impl Default for LibraryParams {
    fn default() -> Self {
        LibraryParams {
            mesh: None,
            newton: NewtonParams::default(),
            depth_step_um: 0.5,
        }
    }
}

/// The vertical profile of the top generatrix at one depth.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Profile {
    /// Depth, µm.
    pub w_um: f64,
    /// Axial positions from the bead's axis (pressurized), µm.
    pub y_um: Vec<f64>,
    /// Vertical displacement of the outer surface from the pressurized state, µm.
    pub uz_um: Vec<f64>,
}

impl Profile {
    /// Where |u_z| first falls to half its value at y = 0, by linear interpolation, µm
    /// (`None` at zero depth).
    pub fn y_half_um(&self) -> Option<f64> {
        let u0 = self.uz_um.first()?.abs();
        if u0 <= 0.0 {
            return None;
        }
        for k in 1..self.uz_um.len() {
            let (a, b) = (self.uz_um[k - 1].abs(), self.uz_um[k].abs());
            if b <= 0.5 * u0 {
                let f = (a - 0.5 * u0) / (a - b);
                return Some(self.y_um[k - 1] + f * (self.y_um[k] - self.y_um[k - 1]));
            }
        }
        None
    }
}

/// Everything one solve of a scene produces.
#[derive(Debug, Clone, Serialize)]
pub struct MechanicsResult {
    /// Mesh size.
    pub mesh: MeshInfo,
    /// Stress-free mid radius R0, thickness t0 and length L0, µm.
    pub no_stress_um: [f64; 3],
    /// The model's pressurized mid radius R, thickness t and length L, µm.
    pub pressurized_um: [f64; 3],
    /// What Eq 23 says the stress-free geometry is, µm.
    pub eq23_no_stress_um: [f64; 3],
    /// Bulk modulus κ = V dp/dV of the free tube at the scene's pressure, kPa.
    pub bulk_modulus_kpa: f64,
    /// Profiles at each library depth.
    pub profiles: Vec<Profile>,
    /// Energy balance at each library depth (Fig 6C).
    pub energy: Vec<EnergyPoint>,
    /// The deformation library.
    #[serde(skip)]
    pub library: DeformationLibrary,
    /// Convergence record.
    pub report: SolveReport,
    /// Wall time, s.
    pub wall_s: f64,
}

/// Code version that enters the cache key: bump when results change.
pub const MECHANICS_CODE_VERSION: &str = "mechanics-3";

/// Solves a scene over depths 0..=`w_max_um` and collects the results.
pub fn solve_scene(
    scene: &MechanicsScene,
    w_max_um: f64,
    params: &LibraryParams,
    observer: &mut dyn FnMut(Progress) -> Control,
) -> Result<MechanicsResult, SolveError> {
    let t0 = Instant::now();
    if !(w_max_um.is_finite() && w_max_um > 0.0 && w_max_um <= 0.8 * scene.outer_radius_um) {
        return Err(SolveError::Invalid(format!(
            "w_max = {w_max_um} µm: expected 0 < w_max ≤ 0.8 R_out = {:.1} µm",
            0.8 * scene.outer_radius_um
        )));
    }
    if !(params.depth_step_um.is_finite() && params.depth_step_um > 0.0) {
        return Err(SolveError::Invalid(format!(
            "depth step {} µm: expected > 0",
            params.depth_step_um
        )));
    }
    let mp = params
        .mesh
        .unwrap_or_else(|| MeshParams::for_preset(scene.preset, scene));
    let mut model = IndentationModel::new(scene, &mp, &params.newton, observer)?;
    let n = (w_max_um / params.depth_step_um).ceil().max(1.0) as usize;
    let w_um: Vec<f64> = (0..=n).map(|k| w_max_um * k as f64 / n as f64).collect();
    model.step_um = w_max_um / n as f64;
    let (phi_rad, y_um, inner_radius_um) = model.inner_grid();
    let mut gradient = Vec::with_capacity(w_um.len() * phi_rad.len() * y_um.len());
    let mut force_un = Vec::with_capacity(w_um.len());
    let mut profiles = Vec::with_capacity(w_um.len());
    let mut energy: Vec<EnergyPoint> = Vec::with_capacity(w_um.len());
    for &w in &w_um {
        model.indent_to(w, observer)?;
        force_un.push(model.force_un());
        gradient.extend(model.inner_gradients());
        energy.push(EnergyPoint::at(&model, energy.last()));
        let (y, uz) = model.profile();
        profiles.push(Profile {
            w_um: w,
            y_um: y,
            uz_um: uz,
        });
    }
    let library = DeformationLibrary {
        scene_key: cache_key(scene, w_max_um, params)?,
        w_um,
        phi_rad,
        y_um,
        gradient,
        force_un,
        inner_radius_um,
    };
    library
        .validate()
        .map_err(|e| SolveError::Invalid(format!("library: {e}")))?;
    let g = &model.geometry;
    let e = scene.youngs_modulus_mpa;
    let nu = scene.poisson_ratio;
    let (r0, t0g, l0) = reference::eq23_inverse(
        scene.mid_radius_um(),
        scene.thickness_um,
        scene.length_um,
        scene.pressure_kpa * 1e-3,
        e,
        nu,
    );
    let bulk_modulus_kpa = bulk_modulus_kpa(scene, &mp, g.r0_um, g.t0_um, &g.ring, &params.newton)?;
    let mut report = model.report.clone();
    report.wall_s = t0.elapsed().as_secs_f64();
    Ok(MechanicsResult {
        mesh: model.mesh_info(),
        no_stress_um: [g.r0_um, g.t0_um, g.l0_um],
        pressurized_um: [
            g.ring.mid_radius_um(),
            g.ring.thickness_um(),
            g.l0_um * g.ring.axial_stretch,
        ],
        eq23_no_stress_um: [r0, t0g, l0],
        bulk_modulus_kpa,
        profiles,
        energy,
        library,
        report,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

/// κ = V dp/dV at the scene's pressure, by a central difference of the tube's volume
/// `V = π L r_out²` (Eq 22's convention) over ±2 % of p on the same stress-free tube
/// (each ring solve starts from `ring`, the tube at the scene's pressure).
fn bulk_modulus_kpa(
    scene: &MechanicsScene,
    mp: &MeshParams,
    r0: f64,
    t0: f64,
    ring: &RingState,
    newton: &NewtonParams,
) -> Result<f64, SolveError> {
    let mat = Svk::from_young_poisson(scene.youngs_modulus_mpa, scene.poisson_ratio);
    let p = scene.pressure_kpa * 1e-3;
    let dp = (0.02 * p).max(1e-6);
    let mut kept = RingWorkspace::default();
    let mut volume = |pp: f64| -> Result<f64, SolveError> {
        let loads = TubeLoads {
            inner_mpa: pp + scene.atmospheric_kpa * 1e-3,
            outer_mpa: scene.atmospheric_kpa * 1e-3,
            plugged: scene.ends == Ends::Plugged,
        };
        let plug = (
            scene.mid_radius_um() - 0.5 * scene.thickness_um,
            scene.outer_radius_um,
        );
        let ring = pressurize_ring_from(
            mat,
            mp.element,
            r0 - 0.5 * t0,
            r0 + 0.5 * t0,
            loads,
            plug,
            newton,
            Some(ring),
            &mut kept,
            &mut |_| Control::Continue,
        )?;
        Ok(ring.axial_stretch * ring.r_out_um() * ring.r_out_um())
    };
    let (vp, vm) = (volume(p + dp)?, volume((p - dp).max(0.0))?);
    // the tube at p itself is `ring` (the stress-free search's last solve)
    let v = ring.axial_stretch * ring.r_out_um() * ring.r_out_um();
    let dpp = p + dp - (p - dp).max(0.0);
    Ok(v * dpp / (vp - vm) * 1e3)
}

/// Cache key: hash of the mechanics scene, the code version, w_max and the library
/// parameters (hex SHA-256). Fails (rather than hashing an empty text, which would give
/// every such scene one key) where the scene or the parameters do not serialize.
pub fn cache_key(
    scene: &MechanicsScene,
    w_max_um: f64,
    params: &LibraryParams,
) -> Result<String, SolveError> {
    use sha2::{Digest, Sha256};
    let json = |what: &str, v: Result<String, serde_json::Error>| {
        v.map_err(|e| SolveError::Invalid(format!("cache key: the {what} do not serialize: {e}")))
    };
    let text = format!(
        "{}|{}|{:.6}|{}",
        json("mechanics settings", serde_json::to_string(scene))?,
        MECHANICS_CODE_VERSION,
        w_max_um,
        json("library parameters", serde_json::to_string(params))?
    );
    Ok(hex::encode(Sha256::digest(text.as_bytes())))
}

/// The energy balance of an indentation at one depth, all relative to the pressurized
/// state (pJ = µN·µm). At equilibrium `indenter_work_pj ≈ strain_energy_pj −
/// pressure_work_pj`, up to the trapezoid's error (see [`EnergyPoint::trapezoid_error_pj`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct EnergyPoint {
    /// Depth w0, µm.
    pub w_um: f64,
    /// Bead force at this depth, µN.
    pub force_un: f64,
    /// Work of the bead `∫ F dw0` from 0 to `w_um` by the trapezoid on the depth grid, pJ.
    pub indenter_work_pj: f64,
    /// Strain energy of the shell minus its value in the pressurized state, pJ.
    pub strain_energy_pj: f64,
    /// Energy of the strain increment alone, `∫ ψ(E − E_press) dV` (≥ 0; the rest of
    /// `strain_energy_pj` is the pre-stress working through the increment), pJ.
    pub incremental_energy_pj: f64,
    /// Work of the pressure on the shell, `p ΔV` (negative: the bead reduces the volume), pJ.
    pub pressure_work_pj: f64,
    /// Change of the volume inside the inner surface, µm³.
    pub volume_change_um3: f64,
}

impl EnergyPoint {
    /// The energies of the model's current state; `previous` is the point of the previous
    /// depth, from which the trapezoid continues `∫ F dw0`.
    fn at(model: &IndentationModel, previous: Option<&EnergyPoint>) -> EnergyPoint {
        let (w_um, force_un) = (model.depth_um(), model.force_un());
        let (strain_energy_pj, incremental_energy_pj) = model.strain_energy_parts_pj();
        EnergyPoint {
            w_um,
            force_un,
            indenter_work_pj: previous.map_or(0.0, |p| {
                p.indenter_work_pj + 0.5 * (force_un + p.force_un) * (w_um - p.w_um)
            }),
            strain_energy_pj,
            incremental_energy_pj,
            pressure_work_pj: model.pressure_work_pj(),
            volume_change_um3: model.volume_change_um3(),
        }
    }

    /// What the energies say the bead's work is, `ΔE_el − p ΔV`, pJ.
    pub fn balance_work_pj(&self) -> f64 {
        self.strain_energy_pj - self.pressure_work_pj
    }
}

/// Estimated error of the cumulative trapezoid `∫ F dw0` at each point of `points`, pJ.
/// On an interval of width h the rule's error is `(h³/12) F''(ξ)`, estimated with the
/// second difference of the force, `(h/12) |F_{i+1} − 2F_i + F_{i−1}|` (the larger of the
/// two centred on the interval's ends; absolute values, since contact nodes entering one by
/// one make F'' change sign). The first interval starts at first contact, where F'' is
/// not smooth: there F ≈ c w0^α with α = log₂(F(2h)/F(h)), whose exact integral gives the
/// error `F(h) h (1/2 − 1/(α+1))`. An estimate, not a bound.
pub fn trapezoid_error_pj(points: &[EnergyPoint]) -> Vec<f64> {
    let n = points.len();
    let f: Vec<f64> = points.iter().map(|p| p.force_un).collect();
    let mut out = vec![0.0; n];
    if n < 3 {
        return out;
    }
    let d2 = |i: usize| (f[i + 1] - 2.0 * f[i] + f[i - 1]).abs();
    let mut acc = 0.0;
    for k in 1..n {
        let h = points[k].w_um - points[k - 1].w_um;
        let e = if k == 1 && f[1] > 0.0 && f[2] > f[1] {
            let alpha = (f[2] / f[1]).log2();
            (f[1] * h * (0.5 - 1.0 / (alpha + 1.0))).abs()
        } else {
            let left = if k >= 2 { d2(k - 1) } else { 0.0 };
            let right = if k < n - 1 { d2(k) } else { 0.0 };
            h / 12.0 * left.max(right)
        };
        acc += e;
        out[k] = acc;
    }
    out
}
