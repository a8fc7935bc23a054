//! Pressurization of the free tube and the stress-free geometry (MODEL.md section 1,
//! "No-stress state"; paper Appendix 2).
//!
//! A free (or plugged) tube under internal pressure deforms uniformly along its axis, so
//! its state is computed on a slice: a quarter ring (symmetry planes x = 0 and z = 0), one
//! element long, the near end held at u_y = 0 and the far end's axial displacements tied
//! to one unknown (plane sections stay plane, zero axial resultant: free ends; or the
//! plugs' axial force `p_in π r_in² − p_out π r_out²`: plugged ends). The same elements,
//! material and follower pressure as the indentation model are used, so the indentation
//! starts from the model's own pressurized state. The stress-free geometry (R0, t0, L0) is
//! found by Newton's method on (R0, t0) with a finite-difference Jacobian, starting from
//! the inverse of the paper's Eq 23 fit.

use std::f64::consts::FRAC_PI_2;
use std::time::Instant;

use nalgebra::Matrix3;
use serde::Serialize;

use super::element::{Svk, deformation_gradient_at};
use super::mesh::SectorMesh;
use super::reference;
use super::solver::{
    Control, FaceLoad, Model, NewtonOutcome, NewtonParams, Progress, SolveError, SolveReport,
    State, StepReport, Workspace, newton,
};

/// Element family and through-thickness resolution shared by ring and indentation models.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub struct ElementChoice {
    /// Lagrange order: 1 = HEX8, 2 = HEX27.
    pub order: usize,
    /// Elements through the thickness.
    pub n_thick: usize,
    /// Gauss points per direction along the surface.
    pub gauss: usize,
    /// Gauss points through the thickness (per element).
    pub gauss_thick: usize,
}

impl ElementChoice {
    /// Quadratic 27-node hexahedra, one through the thickness, full 3×3×3 Gauss rule.
    pub const HEX27: ElementChoice = ElementChoice {
        order: 2,
        n_thick: 1,
        gauss: 3,
        gauss_thick: 3,
    };
    /// HEX27 with 3×3 points along the surface and 2 through the thickness (exact for
    /// cubic variation through the wall; a third fewer points, no spurious mode since
    /// the quadratic through-thickness mode has a non-zero derivative at ±1/√3).
    pub const HEX27_T2: ElementChoice = ElementChoice {
        order: 2,
        n_thick: 1,
        gauss: 3,
        gauss_thick: 2,
    };
    /// Trilinear 8-node hexahedra, two through the thickness, 2×2×2 Gauss rule.
    pub const HEX8: ElementChoice = ElementChoice {
        order: 1,
        n_thick: 2,
        gauss: 2,
        gauss_thick: 2,
    };

    /// Short name, e.g. `HEX27×1 (3×3×3)`.
    pub fn name(&self) -> String {
        format!(
            "HEX{}×{} ({}×{}×{})",
            (self.order + 1).pow(3),
            self.n_thick,
            self.gauss_thick,
            self.gauss,
            self.gauss
        )
    }

    /// Gauss points per direction (through the thickness, around, along).
    pub fn rule(&self) -> [usize; 3] {
        [self.gauss_thick, self.gauss, self.gauss]
    }
}

/// Loads of a tube: pressures on both surfaces and what closes the ends.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TubeLoads {
    /// Pressure on the inner surface, MPa (gauge + atmospheric).
    pub inner_mpa: f64,
    /// Pressure on the outer surface, MPa (atmospheric).
    pub outer_mpa: f64,
    /// Ends closed by plugs (axial force) instead of free.
    pub plugged: bool,
}

/// A pressurized tube slice: radii before and after, axial stretch, stresses.
#[derive(Debug, Clone, Serialize)]
pub struct RingState {
    /// Stress-free radius of each radial node, µm.
    pub r0_nodes_um: Vec<f64>,
    /// Pressurized radius of each radial node, µm.
    pub r_nodes_um: Vec<f64>,
    /// Axial stretch L/L0.
    pub axial_stretch: f64,
    /// Cauchy stress at the radial Gauss points at φ = 0: (pressurized r µm, σ_rr, σ_θθ,
    /// σ_yy MPa).
    pub stress_mpa: Vec<[f64; 4]>,
    /// Convergence record.
    pub report: SolveReport,
}

impl RingState {
    /// A starting guess for a ring solve: the stress-free wall `r0` (inner, outer radius)
    /// mapped linearly onto the pressurized one `r`, with axial stretch `stretch`. None
    /// where the radii are not ordered and positive.
    pub fn guess(
        element: ElementChoice,
        r0_um: (f64, f64),
        r_um: (f64, f64),
        stretch: f64,
    ) -> Option<RingState> {
        let ok = |r: (f64, f64)| r.0 > 0.0 && r.1 > r.0 && r.1.is_finite();
        if !(ok(r0_um) && ok(r_um) && stretch.is_finite() && stretch > 0.0) {
            return None;
        }
        let n_r = element.order * element.n_thick + 1;
        let at = |r: (f64, f64), k: usize| r.0 + (r.1 - r.0) * k as f64 / (n_r - 1) as f64;
        Some(RingState {
            r0_nodes_um: (0..n_r).map(|k| at(r0_um, k)).collect(),
            r_nodes_um: (0..n_r).map(|k| at(r_um, k)).collect(),
            axial_stretch: stretch,
            stress_mpa: Vec::new(),
            report: SolveReport::default(),
        })
    }

    /// Pressurized inner radius, µm.
    pub fn r_in_um(&self) -> f64 {
        self.r_nodes_um[0]
    }
    /// Pressurized outer radius, µm.
    pub fn r_out_um(&self) -> f64 {
        *self.r_nodes_um.last().unwrap_or(&0.0)
    }
    /// Pressurized mid-surface radius, µm.
    pub fn mid_radius_um(&self) -> f64 {
        0.5 * (self.r_in_um() + self.r_out_um())
    }
    /// Pressurized thickness, µm.
    pub fn thickness_um(&self) -> f64 {
        self.r_out_um() - self.r_in_um()
    }
}

/// Number of quadratic elements around the quarter ring (the state is axisymmetric; 8
/// quadratic elements represent the circle to ~1e-6; linear elements get 6× as many).
const RING_PHI_ELEMENTS: usize = 8;

/// Pressurizes a stress-free tube of radii `r_in0 < r_out0` with the given loads.
/// `plug_radius_um`: (inner, outer) pressurized radii the plug force is computed from.
// The tube, its loads and the solver settings are all independent inputs.
#[allow(clippy::too_many_arguments)]
pub fn pressurize_ring(
    mat: Svk,
    element: ElementChoice,
    r_in0_um: f64,
    r_out0_um: f64,
    loads: TubeLoads,
    plug_radius_um: (f64, f64),
    params: &NewtonParams,
    observer: &mut dyn FnMut(Progress) -> Control,
) -> Result<RingState, SolveError> {
    pressurize_ring_from(
        mat,
        element,
        r_in0_um,
        r_out0_um,
        loads,
        plug_radius_um,
        params,
        None,
        &mut RingWorkspace::default(),
        observer,
    )
}

/// The sparsity pattern and symbolic factorization of the ring slice, kept between ring
/// solves of one element choice (the slice's topology does not depend on its radii):
/// the stress-free search solves ten rings, the bulk modulus two more.
#[derive(Default)]
pub struct RingWorkspace {
    kept: Option<(ElementChoice, Workspace)>,
}

/// [`pressurize_ring`] started from the stretches of a nearby solution `start` (same
/// element choice; another stress-free geometry or pressure): each radial node keeps its
/// radial stretch, the axial stretch is kept, and the full load is tried in one step
/// (halved on failure as usual). The find of the stress-free geometry and the bulk
/// modulus solve a dozen nearby rings; started this way each needs 2–4 Newton iterations
/// instead of two load steps of 6–7. The ring slice's pattern and symbolic analysis are
/// taken from `kept` (made there on the first call) and left there for the next solve.
#[allow(clippy::too_many_arguments)]
pub fn pressurize_ring_from(
    mat: Svk,
    element: ElementChoice,
    r_in0_um: f64,
    r_out0_um: f64,
    loads: TubeLoads,
    plug_radius_um: (f64, f64),
    params: &NewtonParams,
    start: Option<&RingState>,
    kept: &mut RingWorkspace,
    observer: &mut dyn FnMut(Progress) -> Control,
) -> Result<RingState, SolveError> {
    let t_wall = Instant::now();
    params.validate()?;
    if !(r_in0_um > 0.0 && r_out0_um > r_in0_um && r_out0_um.is_finite()) {
        return Err(SolveError::Invalid(format!(
            "ring radii r_in0 = {r_in0_um}, r_out0 = {r_out0_um} µm: expected 0 < r_in0 < r_out0"
        )));
    }
    let t0 = r_out0_um - r_in0_um;
    let r_edges: Vec<f64> = (0..=element.n_thick)
        .map(|k| r_in0_um + t0 * k as f64 / element.n_thick as f64)
        .collect();
    let n_phi_el = if element.order >= 2 {
        RING_PHI_ELEMENTS
    } else {
        6 * RING_PHI_ELEMENTS
    };
    let phi_edges: Vec<f64> = (0..=n_phi_el)
        .map(|k| FRAC_PI_2 * k as f64 / n_phi_el as f64)
        .collect();
    let y_edges = [0.0, t0];
    let mesh = SectorMesh::new(element.order, &r_edges, &phi_edges, &y_edges);
    let e_mpa = mat.mu_mpa * 2.0 * (1.0 + mat.lambda_mpa / (2.0 * (mat.lambda_mpa + mat.mu_mpa)));
    let mut model = Model::new(mesh, mat, element.rule(), e_mpa * t0 * t0, t0)?;
    model.factorization = params.factorization;
    model.lu_variant = params.lu_variant;
    // The slice is short, so the follower pressure's non-symmetric end terms matter: LU.
    model.symmetric = false;
    let (n_r, n_phi, n_y) = (model.mesh.n_r, model.mesh.n_phi, model.mesh.n_y);
    let grid = move |node: usize| (node % n_r, (node / n_r) % n_phi, node / (n_r * n_phi));
    model.number_dofs(
        |node, c| {
            let (_, ip, iy) = grid(node);
            (c == 0 && ip == 0) || (c == 2 && ip == n_phi - 1) || (c == 1 && iy == 0)
        },
        |node, c| {
            let (_, _, iy) = grid(node);
            (c == 1 && iy == n_y - 1).then_some(0)
        },
    );
    model.loads.push(FaceLoad {
        faces: model.mesh.radial_faces(false),
        pressure_mpa: loads.inner_mpa,
    });
    if loads.outer_mpa != 0.0 {
        model.loads.push(FaceLoad {
            faces: model.mesh.radial_faces(true),
            pressure_mpa: -loads.outer_mpa,
        });
    }
    let mut ws = match kept.kept.take() {
        Some((e, mut ws)) if e == element && ws.n() == model.n_u => {
            ws.forget_numeric();
            ws
        }
        _ => Workspace::new(&model)?,
    };
    let time0 = ws.time;
    let mut s = model.zero_state();
    let start = start.filter(|st| {
        st.r_nodes_um.len() == n_r
            && st.r0_nodes_um.len() == n_r
            && st.r0_nodes_um.iter().all(|r| *r > 0.0)
            && st.axial_stretch.is_finite()
    });
    if let Some(st) = start {
        for node in 0..model.mesh.n_nodes() {
            let (ir, ip, iy) = grid(node);
            let r0 = model.mesh.r_nodes[ir];
            let ur = r0 * (st.r_nodes_um[ir] / st.r0_nodes_um[ir] - 1.0);
            let phi = model.mesh.phi_nodes[ip];
            let y = model.mesh.y_nodes[iy];
            let u = [ur * phi.sin(), (st.axial_stretch - 1.0) * y, ur * phi.cos()];
            for (c, uc) in u.iter().enumerate() {
                if model.dof[3 * node + c] != super::solver::FIXED {
                    s.u[node][c] = *uc;
                }
            }
        }
    }
    let mut report = SolveReport::default();
    // Load stepping in the pressure, with cuts on failure.
    let target = 1.0f64;
    let mut done = 0.0f64;
    let mut inc = if start.is_some() { 1.0 } else { 0.5f64 };
    let mut cuts = 0;
    let mut step = 0;
    while done < target - 1e-12 {
        let next = (done + inc).min(target);
        set_ring_loads(&mut model, loads, next, plug_radius_um);
        let saved = s.clone();
        let load_kpa = next * loads.inner_mpa * 1e3;
        let mut prog = |it: usize, res: f64| {
            observer(Progress {
                stage: "pressurize",
                load: load_kpa,
                target: loads.inner_mpa * 1e3,
                iteration: it,
                residual_un: res,
            })
        };
        let out = newton(&model, &mut ws, &mut s, params, &mut prog);
        let stats = out.stats();
        let partial = |report: &SolveReport, ws: &Workspace| {
            let mut r = report.clone();
            r.time = ws.time.since(&time0);
            r
        };
        if let NewtonOutcome::Stopped(_) = out {
            return Err(SolveError::Stopped {
                stage: "pressurize",
                load: load_kpa,
                report: Box::new(partial(&report, &ws)),
            });
        }
        report.steps.push(StepReport {
            stage: "pressurize",
            load: load_kpa,
            iterations: stats.iterations,
            residual_un: stats.residual_un,
            converged: out.converged(),
            active_contacts: 0,
        });
        if out.converged() {
            done = next;
            step += 1;
            if cuts == 0 {
                inc = (inc * 1.5).min(1.0);
            }
        } else {
            s = saved;
            cuts += 1;
            inc *= 0.5;
            if cuts > params.max_cuts {
                let report = partial(&report, &ws);
                if let NewtonOutcome::Failed { cause, .. } = out {
                    return Err(cause.into_error(
                        "pressurize",
                        load_kpa,
                        step,
                        stats.iterations,
                        report,
                    ));
                }
                return Err(SolveError::NoConvergence {
                    stage: "pressurize",
                    load: load_kpa,
                    step,
                    increment: inc * 2.0 * loads.inner_mpa * 1e3,
                    iters: stats.iterations,
                    residual: stats.residual_un,
                    report: Box::new(report),
                });
            }
        }
    }
    report.time = ws.time.since(&time0);
    kept.kept = Some((element, ws));
    // Read the state at φ = 0, y = 0.
    let mesh = &model.mesh;
    let r0_nodes_um = mesh.r_nodes.clone();
    let r_nodes_um: Vec<f64> = (0..n_r)
        .map(|ir| {
            let p = model.position(&s, mesh.node(ir, 0, 0));
            (p[0] * p[0] + p[2] * p[2]).sqrt()
        })
        .collect();
    let top = model.position(&s, mesh.node(0, 0, n_y - 1));
    let axial_stretch = top[1] / mesh.y_nodes[n_y - 1];
    let stress_mpa = ring_stresses(&model, &s);
    report.wall_s = t_wall.elapsed().as_secs_f64();
    Ok(RingState {
        r0_nodes_um,
        r_nodes_um,
        axial_stretch,
        stress_mpa,
        report,
    })
}

fn set_ring_loads(model: &mut Model, loads: TubeLoads, frac: f64, plug: (f64, f64)) {
    model.loads[0].pressure_mpa = frac * loads.inner_mpa;
    if model.loads.len() > 1 {
        model.loads[1].pressure_mpa = -frac * loads.outer_mpa;
    }
    model.dead.iter_mut().for_each(|v| *v = 0.0);
    if loads.plugged {
        let force = frac
            * (loads.inner_mpa * plug.0 * plug.0 - loads.outer_mpa * plug.1 * plug.1)
            * FRAC_PI_2
            / 2.0;
        end_load(model, force);
    }
}

/// Distributes an axial force (µN) uniformly over the reference area of the far end.
pub(crate) fn end_load(model: &mut Model, force_un: f64) {
    use super::element::{gauss_1d, quad_shape};
    let faces = model.mesh.end_faces();
    let o = model.mesh.order;
    let g = gauss_1d(o + 1);
    let mut area = 0.0;
    let mut nodal = vec![0.0; model.mesh.n_nodes()];
    for f in &faces {
        let x: Vec<[f64; 3]> = f.iter().map(|&n| model.mesh.coords[n]).collect();
        for &(t, wt) in &g {
            for &(sp, wsp) in &g {
                let (n, d) = quad_shape(o, [sp, t]);
                let mut xs = [0.0; 3];
                let mut xt = [0.0; 3];
                for a in 0..f.len() {
                    for i in 0..3 {
                        xs[i] += x[a][i] * d[a][0];
                        xt[i] += x[a][i] * d[a][1];
                    }
                }
                let c = super::solver::cross(xs, xt);
                let da = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt() * wsp * wt;
                area += da;
                for (a, &node) in f.iter().enumerate() {
                    nodal[node] += n[a] * da;
                }
            }
        }
    }
    if area > 0.0 {
        for (node, v) in nodal.iter().enumerate() {
            model.dead[3 * node + 1] += force_un * v / area;
        }
    }
}

/// Cauchy stress components at φ = 0 through the thickness, sampled at the radial Gauss
/// points of the first element row (where the stress of displacement elements is most
/// accurate).
#[allow(non_snake_case)]
fn ring_stresses(model: &Model, s: &State) -> Vec<[f64; 4]> {
    let mesh = &model.mesh;
    let mut out = Vec::new();
    for er in 0..mesh.n_elem[0] {
        let e = er; // ep = 0, ey = 0
        let conn = &mesh.elements[e];
        let x: Vec<[f64; 3]> = conn.iter().map(|&n| mesh.coords[n]).collect();
        let u: Vec<[f64; 3]> = conn.iter().map(|&n| s.u[n]).collect();
        for &(xi, _) in &super::element::gauss_1d(mesh.order + 1) {
            let Some(F) = deformation_gradient_at(mesh.order, &x, &u, [xi, -1.0, 0.0]) else {
                continue;
            };
            let S = model.mat.second_piola(&F);
            let J = F.determinant();
            let sigma: Matrix3<f64> = F * S * F.transpose() / J;
            // position
            let (n, _) = super::element::hex_shape(mesh.order, [xi, -1.0, 0.0]);
            let mut p = [0.0; 3];
            for a in 0..n.len() {
                for i in 0..3 {
                    p[i] += n[a] * (x[a][i] + u[a][i]);
                }
            }
            let r = (p[0] * p[0] + p[2] * p[2]).sqrt();
            // at φ = 0: radial = z, hoop = x
            out.push([r, sigma[(2, 2)], sigma[(0, 0)], sigma[(1, 1)]]);
        }
    }
    out
}

/// The stress-free geometry and the pressurized state it leads to.
#[derive(Debug, Clone, Serialize)]
pub struct NoStressGeometry {
    /// Stress-free mid-surface radius R0, µm.
    pub r0_um: f64,
    /// Stress-free thickness t0, µm.
    pub t0_um: f64,
    /// Stress-free length L0, µm.
    pub l0_um: f64,
    /// The pressurized ring state from (R0, t0).
    pub ring: RingState,
    /// Newton iterations on (R0, t0).
    pub iterations: usize,
}

/// Finds (R0, t0, L0) such that pressurizing gives mid radius `r_um`, thickness `t_um`,
/// length `l_um`. Newton on (R0, t0) with a finite-difference Jacobian; Eq 23 starts it.
#[allow(clippy::too_many_arguments)]
pub fn find_no_stress(
    mat: Svk,
    element: ElementChoice,
    r_um: f64,
    t_um: f64,
    l_um: f64,
    nu: f64,
    e_mpa: f64,
    loads: TubeLoads,
    params: &NewtonParams,
    observer: &mut dyn FnMut(Progress) -> Control,
) -> Result<NoStressGeometry, SolveError> {
    let plug = (r_um - 0.5 * t_um, r_um + 0.5 * t_um);
    let p_gauge = loads.inner_mpa - loads.outer_mpa;
    let guess = reference::eq23_inverse(r_um, t_um, l_um, p_gauge, e_mpa, nu);
    let mut x = [guess.0, guess.1];
    let mut report = SolveReport::default();
    let mut kept = RingWorkspace::default();
    let mut solve = |x: [f64; 2],
                     start: Option<&RingState>,
                     report: &mut SolveReport,
                     obs: &mut dyn FnMut(Progress) -> Control| {
        let ring = pressurize_ring_from(
            mat,
            element,
            x[0] - 0.5 * x[1],
            x[0] + 0.5 * x[1],
            loads,
            plug,
            params,
            start,
            &mut kept,
            obs,
        )?;
        report.absorb(&ring.report);
        Ok::<_, SolveError>(ring)
    };
    // The first ring starts from the state Eq 23 predicts (the wall mapped linearly onto
    // the scene's radii, Eq 23's axial stretch) and takes the full load at once: the
    // radial move of ~R − R0 otherwise needs a dozen capped Newton iterations.
    let first = RingState::guess(
        element,
        (x[0] - 0.5 * x[1], x[0] + 0.5 * x[1]),
        (r_um - 0.5 * t_um, r_um + 0.5 * t_um),
        l_um / guess.2,
    );
    let mut ring = solve(x, first.as_ref(), &mut report, observer)?;
    let mut iterations = 0;
    for it in 0..30 {
        let f = [ring.mid_radius_um() - r_um, ring.thickness_um() - t_um];
        if f[0].abs() < 1e-10 * r_um && f[1].abs() < 1e-10 * t_um {
            break;
        }
        iterations = it + 1;
        if it == 29 {
            return Err(SolveError::NoConvergence {
                stage: "no-stress geometry",
                load: p_gauge * 1e3,
                step: it,
                increment: 0.0,
                iters: it,
                residual: f[0].abs().max(f[1].abs()),
                report: Box::new(report),
            });
        }
        // Jacobian by forward differences
        let mut jac = [[0.0; 2]; 2];
        for k in 0..2 {
            let h = 1e-6 * x[k].abs().max(1e-3);
            let mut xp = x;
            xp[k] += h;
            let rp = solve(xp, Some(&ring), &mut report, observer)?;
            jac[0][k] = (rp.mid_radius_um() - r_um - f[0]) / h;
            jac[1][k] = (rp.thickness_um() - t_um - f[1]) / h;
        }
        let det = jac[0][0] * jac[1][1] - jac[0][1] * jac[1][0];
        if !(det.is_finite() && det.abs() > 1e-300) {
            return Err(SolveError::NoConvergence {
                stage: "no-stress geometry",
                load: p_gauge * 1e3,
                step: it,
                increment: 0.0,
                iters: it,
                residual: f[0].abs().max(f[1].abs()),
                report: Box::new(report),
            });
        }
        let dx0 = (f[0] * jac[1][1] - f[1] * jac[0][1]) / det;
        let dx1 = (jac[0][0] * f[1] - jac[1][0] * f[0]) / det;
        x = [x[0] - dx0, x[1] - dx1];
        if !(x[0] > x[1] * 0.5 && x[1] > 0.0) {
            return Err(SolveError::Invalid(format!(
                "no stress-free geometry: Newton reached R0 = {:.4} µm, t0 = {:.4} µm",
                x[0], x[1]
            )));
        }
        ring = solve(x, Some(&ring), &mut report, observer)?;
    }
    ring.report = report;
    Ok(NoStressGeometry {
        r0_um: x[0],
        t0_um: x[1],
        l0_um: l_um / ring.axial_stretch,
        ring,
        iterations,
    })
}
