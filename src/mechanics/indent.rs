//! The indentation model: the upper half of the pressurized body wall (quarter model with
//! the symmetry planes x = 0 and y = 0), glued lower half, free (or plugged) ends, rigid
//! frictionless bead under displacement control (MODEL.md section 1).
//!
//! Setup: the stress-free geometry comes from [`find_no_stress`]; the mesh is built in it
//! (graded toward the bead in the pressurized arc length and axial position, mapped back
//! through the tube's own pressurization); the pressurized state of the tube is restored
//! node by node from the ring solution (the radial nodes coincide) and re-equilibrated
//! with the lower half held (this is "the pressurized state", the reference of the
//! deformation library); then the bead descends from first contact.
//!
//! The whole half-length L/2 is meshed (element sizes grow geometrically away from the
//! bead, capped), so no length truncation is made.

use std::f64::consts::{FRAC_PI_2, PI};
use std::time::Instant;

use nalgebra::Matrix3;
use serde::Serialize;

use super::contact::SphereContact;
use super::element::{Svk, deformation_gradient_at};
use super::energy;
use super::mesh::{SectorMesh, graded_edges};
use super::pressurize::{ElementChoice, NoStressGeometry, TubeLoads, end_load, find_no_stress};
use super::solver::{
    Control, FaceLoad, Model, NewtonOutcome, NewtonParams, Progress, SolveError, SolveReport,
    State, StepReport, TimeSplit, Workspace, newton,
};
use crate::scene::{Ends, Gluing, MechanicsScene, MeshPreset};

/// How the indentation mesh is made.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeshParams {
    /// Element family and through-thickness resolution.
    pub element: ElementChoice,
    /// Element size at the bead (pressurized arc length and axial length), µm.
    pub h0_um: f64,
    /// Extent of the uniform fine zone around the bead's axis, µm.
    pub fine_um: f64,
    /// Growth factor of element sizes beyond the fine zone.
    pub growth: f64,
    /// Largest axial element size, µm.
    pub h_max_um: f64,
    /// Use the y = 0 symmetry plane (quarter model); false meshes −L/2…L/2 (half model).
    pub quarter: bool,
    /// Meshed (pressurized) half-length from the bead's axis, µm, with a free (or plugged)
    /// end there; `None` meshes the whole L/2. The pressurized tube is uniform along its
    /// axis, so a truncated tube has exactly the same pressurized state; only the
    /// indentation response can change (docs/mechanics.md, truncation study).
    pub half_length_um: Option<f64>,
}

impl MeshParams {
    /// The mesh of a preset for a scene (the fine zone scales with the bead).
    pub fn for_preset(preset: MeshPreset, scene: &MechanicsScene) -> MeshParams {
        // (h0 µm, growth, element): chosen by the sweep in docs/mechanics.md (the coarsest
        // meshes within 3 % / 1 % of `reference`), table in docs/VALIDATION.md. The
        // 3×3×2 rule matches the full 3×3×3 one to 1e-4 in force at a third less cost;
        // fine and reference keep the full rule as the independent check.
        let (h0, growth, element): (f64, f64, ElementChoice) = match preset {
            MeshPreset::Fast => (3.0, 1.6, ElementChoice::HEX27_T2),
            MeshPreset::Standard => (1.5, 1.4, ElementChoice::HEX27_T2),
            MeshPreset::Fine => (0.6, 1.2, ElementChoice::HEX27),
            MeshPreset::Reference => (0.4, 1.12, ElementChoice::HEX27),
        };
        MeshParams {
            element,
            // small beads need contact nodes closer than their radius
            h0_um: h0.min(0.4 * scene.bead_radius_um),
            fine_um: (0.7 * scene.bead_radius_um + 1.0).clamp(2.0, 8.0),
            growth,
            h_max_um: 60.0,
            quarter: true,
            half_length_um: truncation_um(preset, scene),
        }
    }
}

/// Meshed half-length of a preset: `TRUNCATION_RADII × R_out` when the pressure is at
/// least `TRUNCATION_MIN_P_OVER_E × E`, else the whole L/2; `reference` never truncates.
/// Measured on the `fast` mesh, R_out = 25 µm, 0–10 µm (docs/mechanics.md): truncating
/// at 150 µm changes F by 8e-6 (p = 40 kPa), 6e-5 (16 kPa), 3.6e-4 (4 kPa, p/E = 1e-3)
/// and 7e-3 at p = 0, where the bending-dominated deformation reaches far along the tube.
pub fn truncation_um(preset: MeshPreset, scene: &MechanicsScene) -> Option<f64> {
    let p_over_e = scene.pressure_kpa * 1e-3 / scene.youngs_modulus_mpa;
    let half = TRUNCATION_RADII * scene.outer_radius_um;
    (preset != MeshPreset::Reference
        && p_over_e >= TRUNCATION_MIN_P_OVER_E
        && half < 0.5 * scene.length_um)
        .then_some(half)
}

/// Truncated half-length in outer radii (150 µm for the default worm).
pub const TRUNCATION_RADII: f64 = 6.0;
/// Smallest p/E at which the presets truncate.
pub const TRUNCATION_MIN_P_OVER_E: f64 = 1e-3;

/// Size of the discrete problem.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct MeshInfo {
    /// Elements.
    pub elements: usize,
    /// Nodes.
    pub nodes: usize,
    /// Unknowns (free displacement components).
    pub dofs: usize,
    /// Contact candidate nodes.
    pub contact_nodes: usize,
    /// Non-zeros of the tangent.
    pub nnz: usize,
    /// Stored entries of the Cholesky factor L (supernodal blocks included).
    pub factor_nnz: usize,
    /// Flops of one numeric factorization (Σ column count²), millions.
    pub factor_mflops: u64,
    /// Of those, the ones one thread does on the two-thread schedule (the top of the
    /// elimination tree and the larger of its two halves), millions.
    pub factor_mflops_per_thread: u64,
    /// Fill-reducing ordering kept for the factorization ("amd" or "nested dissection").
    pub ordering: &'static str,
}

/// The indentation problem, its state and its record.
pub struct IndentationModel {
    model: Model,
    ws: Workspace,
    state: State,
    pressurized: State,
    /// The stress-free geometry this model was built on.
    pub geometry: NoStressGeometry,
    z_top_um: f64,
    depth_um: f64,
    symmetry_factor: f64,
    params: NewtonParams,
    /// Convergence record so far (no-stress search, re-equilibration, indentation).
    pub report: SolveReport,
    /// Default depth increment, µm.
    pub step_um: f64,
    n_steps: usize,
    /// Turgor pressure of the scene, kPa (for error messages).
    pressure_kpa: f64,
    /// The last converged state before the current one and its depth (for the predictor).
    previous: Option<(State, f64)>,
}

fn check_scene(s: &MechanicsScene) -> Result<(), SolveError> {
    let bad = |k: &str, v: f64| Err(SolveError::Invalid(format!("{k} = {v} is out of range")));
    if !(s.youngs_modulus_mpa.is_finite() && s.youngs_modulus_mpa > 0.0) {
        return bad("youngs_modulus_mpa", s.youngs_modulus_mpa);
    }
    if !(0.0..0.5).contains(&s.poisson_ratio) {
        return bad("poisson_ratio", s.poisson_ratio);
    }
    if !(s.pressure_kpa.is_finite() && s.pressure_kpa >= 0.0) {
        return bad("pressure_kpa", s.pressure_kpa);
    }
    if !(s.thickness_um > 0.0 && s.thickness_um < s.outer_radius_um) {
        return bad("thickness_um", s.thickness_um);
    }
    if !(s.bead_radius_um > 0.0 && s.bead_radius_um.is_finite()) {
        return bad("bead_radius_um", s.bead_radius_um);
    }
    if !(s.length_um > 4.0 * s.thickness_um && s.length_um.is_finite()) {
        return bad("length_um", s.length_um);
    }
    if !(s.atmospheric_kpa.is_finite() && s.atmospheric_kpa >= 0.0) {
        return bad("atmospheric_kpa", s.atmospheric_kpa);
    }
    Ok(())
}

/// Element boundaries along one direction: graded from the bead, mirrored for a half model.
fn axis_edges(end: f64, mp: &MeshParams, h_max: f64, mirrored: bool) -> Vec<f64> {
    let e = graded_edges(end, mp.h0_um, mp.fine_um, mp.growth, h_max);
    if !mirrored {
        return e;
    }
    let mut m: Vec<f64> = e.iter().rev().map(|v| -v).collect();
    m.extend_from_slice(&e[1..]);
    m
}

impl IndentationModel {
    /// Builds the model of a scene: finds the stress-free geometry, meshes, restores and
    /// re-equilibrates the pressurized state.
    pub fn new(
        scene: &MechanicsScene,
        mp: &MeshParams,
        params: &NewtonParams,
        observer: &mut dyn FnMut(Progress) -> Control,
    ) -> Result<IndentationModel, SolveError> {
        check_scene(scene)?;
        params.validate()?;
        if !mp.quarter && scene.ends == Ends::Plugged {
            return Err(SolveError::Invalid(
                "the half model supports free ends only".into(),
            ));
        }
        let t_wall = Instant::now();
        let e = scene.youngs_modulus_mpa;
        let nu = scene.poisson_ratio;
        let mat = Svk::from_young_poisson(e, nu);
        let t = scene.thickness_um;
        let r = scene.mid_radius_um();
        let loads = TubeLoads {
            inner_mpa: (scene.pressure_kpa + scene.atmospheric_kpa) * 1e-3,
            outer_mpa: scene.atmospheric_kpa * 1e-3,
            plugged: scene.ends == Ends::Plugged,
        };
        let geometry = find_no_stress(
            mat,
            mp.element,
            r,
            t,
            scene.length_um,
            nu,
            e,
            loads,
            params,
            observer,
        )?;
        let ring = &geometry.ring;
        let stretch = ring.axial_stretch;
        // Mesh in the stress-free configuration.
        let r_edges: Vec<f64> = (0..=mp.element.n_thick)
            .map(|k| {
                geometry.r0_um - 0.5 * geometry.t0_um
                    + geometry.t0_um * k as f64 / mp.element.n_thick as f64
            })
            .collect();
        let phi_max = match scene.gluing {
            Gluing::LowerHalf => FRAC_PI_2,
            Gluing::BottomLine => PI,
        };
        let arc_edges = axis_edges(r * phi_max, mp, mp.h_max_um.min(0.25 * r), false);
        let phi_edges: Vec<f64> = arc_edges.iter().map(|s| s / r).collect();
        let half_length = mp
            .half_length_um
            .map_or(0.5 * scene.length_um, |h| h.min(0.5 * scene.length_um));
        if !(half_length.is_finite() && half_length > 4.0 * t) {
            return Err(SolveError::Invalid(format!(
                "meshed half-length {half_length} µm: expected > 4 t = {} µm",
                4.0 * t
            )));
        }
        let y_edges: Vec<f64> = axis_edges(half_length, mp, mp.h_max_um, !mp.quarter)
            .iter()
            .map(|y| y / stretch)
            .collect();
        let mesh = SectorMesh::new(mp.element.order, &r_edges, &phi_edges, &y_edges);
        let mut model = Model::new(mesh, mat, mp.element.rule(), e * t * t, t)?;
        model.factorization = params.factorization;
        model.lu_variant = params.lu_variant;
        let (n_r, n_phi) = (model.mesh.n_r, model.mesh.n_phi);
        let quarter = mp.quarter;
        let gluing = scene.gluing;
        let grid = move |node: usize| (node % n_r, (node / n_r) % n_phi, node / (n_r * n_phi));
        model.number_dofs(
            |node, c| {
                let (ir, ip, iy) = grid(node);
                let sym_x =
                    (ip == 0 || (gluing == Gluing::BottomLine && ip == n_phi - 1)) && c == 0;
                let sym_y = quarter && iy == 0 && c == 1;
                let glued = match gluing {
                    Gluing::LowerHalf => ip == n_phi - 1,
                    Gluing::BottomLine => ip == n_phi - 1 && ir == n_r - 1,
                };
                sym_x || sym_y || glued
            },
            |_, _| None,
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
        if loads.plugged {
            let (ri, ro) = (r - 0.5 * t, r + 0.5 * t);
            let force = (loads.inner_mpa * ri * ri - loads.outer_mpa * ro * ro) * phi_max / 2.0;
            end_load(&mut model, force);
        }
        // Restore the pressurized tube.
        let mut state = model.zero_state();
        for node in 0..model.mesh.n_nodes() {
            let (ir, ip, iy) = grid(node);
            let ur = ring.r_nodes_um[ir] - ring.r0_nodes_um[ir];
            let phi = model.mesh.phi_nodes[ip];
            let y = model.mesh.y_nodes[iy];
            state.u[node] = [ur * phi.sin(), (stretch - 1.0) * y, ur * phi.cos()];
        }
        // Contact candidates: outer nodes within reach of the bead.
        let reach = scene.bead_radius_um + 1.0;
        let nodes: Vec<usize> = (0..model.mesh.n_nodes())
            .filter(|&node| {
                let (ir, _, _) = grid(node);
                let p = model.position(&state, node);
                ir == n_r - 1 && p[2] > 0.0 && (p[0] * p[0] + p[1] * p[1]).sqrt() <= reach
            })
            .collect();
        let z_guess = scene.outer_radius_um;
        model.contact = Some(SphereContact {
            nodes,
            radius_um: scene.bead_radius_um,
            centre: [0.0, 0.0, z_guess + scene.bead_radius_um + 10.0 * t],
        });
        state.lam = vec![0.0; model.n_contact()];
        state.active = vec![false; model.n_contact()];
        let mut ws = Workspace::new(&model)?;
        let mut report = geometry.ring.report.clone();
        let t_eq = Instant::now();
        let mut prog = |it: usize, res: f64| {
            observer(Progress {
                stage: "pressurize",
                load: scene.pressure_kpa,
                target: scene.pressure_kpa,
                iteration: it,
                residual_un: res,
            })
        };
        let out = newton(&model, &mut ws, &mut state, params, &mut prog);
        let stats = out.stats();
        let partial = |report: &SolveReport, ws: &Workspace| {
            let mut r = report.clone();
            r.time.add(&ws.time);
            r
        };
        if let NewtonOutcome::Stopped(_) = out {
            return Err(SolveError::Stopped {
                stage: "pressurize",
                load: scene.pressure_kpa,
                report: Box::new(partial(&report, &ws)),
            });
        }
        report.steps.push(StepReport {
            stage: "pressurize",
            load: scene.pressure_kpa,
            iterations: stats.iterations,
            residual_un: stats.residual_un,
            converged: out.converged(),
            active_contacts: 0,
        });
        if let NewtonOutcome::Failed { cause, .. } = out {
            return Err(cause.into_error(
                "pressurize",
                scene.pressure_kpa,
                0,
                stats.iterations,
                partial(&report, &ws),
            ));
        }
        if !out.converged() {
            return Err(SolveError::NoConvergence {
                stage: "pressurize",
                load: scene.pressure_kpa,
                step: 0,
                increment: 0.0,
                iters: stats.iterations,
                residual: stats.residual_un,
                report: Box::new(partial(&report, &ws)),
            });
        }
        let _ = t_eq;
        report.time.add(&ws.time);
        ws.time = Default::default();
        let top = model
            .mesh
            .node(n_r - 1, 0, if quarter { 0 } else { model.mesh.n_y / 2 });
        let z_top_um = model.position(&state, top)[2];
        if let Some(ct) = model.contact.as_mut() {
            ct.centre = [0.0, 0.0, z_top_um + scene.bead_radius_um];
        }
        report.wall_s = t_wall.elapsed().as_secs_f64();
        Ok(IndentationModel {
            pressurized: state.clone(),
            state,
            model,
            ws,
            geometry,
            z_top_um,
            depth_um: 0.0,
            symmetry_factor: if quarter { 4.0 } else { 2.0 },
            params: *params,
            report,
            step_um: 1.0,
            n_steps: 0,
            pressure_kpa: scene.pressure_kpa,
            previous: None,
        })
    }

    /// Size of the problem.
    pub fn mesh_info(&self) -> MeshInfo {
        MeshInfo {
            elements: self.model.mesh.elements.len(),
            nodes: self.model.mesh.n_nodes(),
            dofs: self.model.n_u,
            contact_nodes: self.model.n_contact(),
            nnz: self.ws.nnz(),
            factor_nnz: self.ws.factor_info().map_or(0, |f| f.1),
            factor_mflops: self
                .ws
                .factor_info()
                .map_or(0, |f| (f.2 * 1e-6).round() as u64),
            factor_mflops_per_thread: self
                .ws
                .factor_flops_per_thread()
                .map_or(0, |f| (f * 1e-6).round() as u64),
            ordering: self.ws.factor_info().map_or("lu", |f| f.0),
        }
    }

    /// Current depth w0, µm.
    pub fn depth_um(&self) -> f64 {
        self.depth_um
    }

    fn set_depth(&mut self, w: f64) {
        let z = self.z_top_um;
        if let Some(ct) = self.model.contact.as_mut() {
            ct.centre = [0.0, 0.0, z + ct.radius_um - w];
        }
    }

    /// Moves the bead to depth `w_um` (from the current one) in steps of at most
    /// `step_um`, cutting steps that fail to converge.
    pub fn indent_to(
        &mut self,
        w_um: f64,
        observer: &mut dyn FnMut(Progress) -> Control,
    ) -> Result<(), SolveError> {
        if !(w_um.is_finite() && w_um >= 0.0) {
            return Err(SolveError::Invalid(format!(
                "depth {w_um} µm: expected a finite depth ≥ 0"
            )));
        }
        let t0 = Instant::now();
        let time0 = self.ws.time;
        let mut inc = self.step_um.min((w_um - self.depth_um).abs()).max(1e-9);
        let mut cuts = 0;
        while (w_um - self.depth_um).abs() > 1e-12 {
            let dir = (w_um - self.depth_um).signum();
            let next = if (w_um - self.depth_um).abs() <= inc * (1.0 + 1e-9) {
                w_um
            } else {
                self.depth_um + dir * inc
            };
            self.set_depth(next);
            let saved = self.state.clone();
            // Secant predictor from the last two converged depths (gets the contact
            // active set nearly right before Newton starts).
            if let Some((prev, wp)) = &self.previous {
                let dw_old = self.depth_um - wp;
                let dw = next - self.depth_um;
                if dw_old.abs() > 1e-12 && dw * dw_old > 0.0 {
                    let a = dw / dw_old;
                    for (u, (u1, u0)) in self.state.u.iter_mut().zip(saved.u.iter().zip(&prev.u)) {
                        for c in 0..3 {
                            u[c] = u1[c] + a * (u1[c] - u0[c]);
                        }
                    }
                }
            }
            let step = self.n_steps;
            let mut prog = |it: usize, res: f64| {
                observer(Progress {
                    stage: "indent",
                    load: next,
                    target: w_um,
                    iteration: it,
                    residual_un: res,
                })
            };
            let out = newton(
                &self.model,
                &mut self.ws,
                &mut self.state,
                &self.params,
                &mut prog,
            );
            let stats = out.stats();
            if let NewtonOutcome::Stopped(_) = out {
                return Err(SolveError::Stopped {
                    stage: "indent",
                    load: next,
                    report: Box::new(self.partial_report(&time0)),
                });
            }
            let active = self.state.active.iter().filter(|a| **a).count();
            self.report.steps.push(StepReport {
                stage: "indent",
                load: next,
                iterations: stats.iterations,
                residual_un: stats.residual_un,
                converged: out.converged(),
                active_contacts: active,
            });
            if out.converged() {
                self.previous = Some((saved, self.depth_um));
                self.depth_um = next;
                self.n_steps += 1;
                if cuts > 0 {
                    inc = (inc * 2.0).min(self.step_um);
                }
            } else {
                self.state = saved;
                cuts += 1;
                inc *= 0.5;
                if cuts > self.params.max_cuts {
                    let report = self.partial_report(&time0);
                    if let NewtonOutcome::Failed { cause, .. } = out {
                        return Err(cause.into_error(
                            "indent",
                            next,
                            step,
                            stats.iterations,
                            report,
                        ));
                    }
                    let reason = if stats.indefinite {
                        format!(
                            "the tangent stiffness is not positive definite there even with the \
                             bead held: the indentation stiffness vanishes (the equilibrium \
                             path loses stability) between w0 = {:.4} and {next:.4} µm",
                            self.depth_um
                        )
                    } else {
                        "Newton's residual stalls with a positive definite tangent".to_string()
                    };
                    return Err(SolveError::NoEquilibrium {
                        pressure_kpa: self.pressure_kpa,
                        bead_radius_um: self.model.contact.as_ref().map_or(0.0, |c| c.radius_um),
                        depth_um: next,
                        converged_um: self.depth_um,
                        step,
                        increment: inc * 2.0,
                        iters: stats.iterations,
                        residual: stats.residual_un,
                        reason,
                        report: Box::new(report),
                    });
                }
            }
        }
        self.set_depth(self.depth_um);
        let t = self.ws.time.since(&time0);
        self.report.time.add(&t);
        self.report.wall_s += t0.elapsed().as_secs_f64();
        Ok(())
    }

    /// The convergence record so far, with the time since the indentation's start
    /// `time0` (a snapshot of the workspace's counters).
    fn partial_report(&self, time0: &TimeSplit) -> SolveReport {
        let mut r = self.report.clone();
        r.time.add(&self.ws.time.since(time0));
        r
    }

    /// Where the contact is: (active nodes, largest polar angle of an active node on the
    /// bead measured from its bottom pole in degrees (90° = the bead's equator), largest
    /// horizontal distance of an active node from the bead's axis, µm, and of any
    /// candidate node, µm). For diagnosing deep indentations by small beads.
    pub fn contact_extent(&self) -> (usize, f64, f64, f64) {
        let Some(ct) = &self.model.contact else {
            return (0, 0.0, 0.0, 0.0);
        };
        let (mut n, mut polar, mut r_act, mut r_cand) = (0, 0.0f64, 0.0f64, 0.0f64);
        for (l, &node) in ct.nodes.iter().enumerate() {
            let x = self.model.position(&self.state, node);
            let rh = (x[0] * x[0] + x[1] * x[1]).sqrt();
            r_cand = r_cand.max(rh);
            if self.state.active[l] {
                let ev = ct.evaluate(x);
                n += 1;
                polar = polar.max((-ev.normal[2]).clamp(-1.0, 1.0).acos().to_degrees());
                r_act = r_act.max(rh);
            }
        }
        (n, polar, r_act, r_cand)
    }

    /// How many times the Cholesky factorization of the tangent failed (not positive
    /// definite) and the solver fell back to LU, since the model was built.
    pub fn lu_fallbacks(&self) -> usize {
        self.ws.lu_fallbacks()
    }

    /// Of [`IndentationModel::lu_fallbacks`], how many were solved with the shifted
    /// (regularized) tangent `K + μ D` instead of LU.
    pub fn regularized_solves(&self) -> usize {
        self.ws.regularized()
    }

    /// What the CalculiX export needs: the model, the pressurized state, the pressurized
    /// top of the shell (µm), the bead radius (µm) and the symmetry factor.
    pub(crate) fn ccx_parts(&self) -> (&Model, &State, f64, f64, f64) {
        let rb = self.model.contact.as_ref().map_or(0.0, |c| c.radius_um);
        (
            &self.model,
            &self.pressurized,
            self.z_top_um,
            rb,
            self.symmetry_factor,
        )
    }

    /// Vertical bead force at the current depth (whole bead, all symmetry images), µN.
    pub fn force_un(&self) -> f64 {
        let Some(ct) = &self.model.contact else {
            return 0.0;
        };
        let mut f = 0.0;
        for (l, &node) in ct.nodes.iter().enumerate() {
            if self.state.active[l] {
                let ev = ct.evaluate(self.model.position(&self.state, node));
                f -= self.state.lam[l] * ev.normal[2];
            }
        }
        f * self.symmetry_factor
    }

    /// Vertical displacement of the outer top generatrix from the pressurized state:
    /// (pressurized y ≥ 0, µm; u_z, µm).
    pub fn profile(&self) -> (Vec<f64>, Vec<f64>) {
        let m = &self.model.mesh;
        let mut ys = Vec::new();
        let mut uz = Vec::new();
        for iy in 0..m.n_y {
            let node = m.node(m.n_r - 1, 0, iy);
            let p0 = self.model.position(&self.pressurized, node);
            if p0[1] < -1e-9 {
                continue;
            }
            let p = self.model.position(&self.state, node);
            ys.push(p0[1].max(0.0));
            uz.push(p[2] - p0[2]);
        }
        (ys, uz)
    }

    /// The (φ, y) grid of the inner surface in the pressurized state: angles (rad) and
    /// axial positions (µm, y ≥ 0), plus the inner radius (µm).
    pub fn inner_grid(&self) -> (Vec<f64>, Vec<f64>, f64) {
        let m = &self.model.mesh;
        let mut ys = Vec::new();
        for iy in 0..m.n_y {
            let y = self.model.position(&self.pressurized, m.node(0, 0, iy))[1];
            if y >= -1e-9 {
                ys.push(y.max(0.0));
            }
        }
        let p = self.model.position(&self.pressurized, m.node(0, 0, 0));
        (m.phi_nodes.clone(), ys, (p[0] * p[0] + p[2] * p[2]).sqrt())
    }

    /// Deformation gradient relative to the pressurized state, `F = F_now F_press⁻¹`, at
    /// the inner-surface nodes (averaged over the elements that share a node), row-major,
    /// index `iphi * n_y + iy` on [`IndentationModel::inner_grid`].
    #[allow(non_snake_case)]
    pub fn inner_gradients(&self) -> Vec<[f64; 9]> {
        let m = &self.model.mesh;
        let o = m.order;
        let y_off = if self.symmetry_factor > 2.0 {
            0
        } else {
            m.n_y / 2
        };
        let ny = m.n_y - y_off;
        let mut sum = vec![Matrix3::<f64>::zeros(); m.n_phi * ny];
        let mut count = vec![0usize; m.n_phi * ny];
        for ey in 0..m.n_elem[2] {
            for ep in 0..m.n_elem[1] {
                let e = (ey * m.n_elem[1] + ep) * m.n_elem[0];
                let conn = &m.elements[e];
                let x: Vec<[f64; 3]> = conn.iter().map(|&n| m.coords[n]).collect();
                let u: Vec<[f64; 3]> = conn.iter().map(|&n| self.state.u[n]).collect();
                let u0: Vec<[f64; 3]> = conn.iter().map(|&n| self.pressurized.u[n]).collect();
                for c in 0..=o {
                    let iy = ey * o + c;
                    if iy < y_off {
                        continue;
                    }
                    for b in 0..=o {
                        let ip = ep * o + b;
                        let xi = [
                            -1.0,
                            -1.0 + 2.0 * b as f64 / o as f64,
                            -1.0 + 2.0 * c as f64 / o as f64,
                        ];
                        let (Some(F), Some(F0)) = (
                            deformation_gradient_at(o, &x, &u, xi),
                            deformation_gradient_at(o, &x, &u0, xi),
                        ) else {
                            continue;
                        };
                        if let Some(inv) = F0.try_inverse() {
                            let k = ip * ny + iy - y_off;
                            sum[k] += F * inv;
                            count[k] += 1;
                        }
                    }
                }
            }
        }
        sum.iter()
            .zip(&count)
            .map(|(s, &c)| {
                let f = if c > 0 {
                    s / c as f64
                } else {
                    Matrix3::identity()
                };
                let mut row = [0.0; 9];
                for i in 0..3 {
                    for j in 0..3 {
                        row[3 * i + j] = f[(i, j)];
                    }
                }
                row
            })
            .collect()
    }

    /// Strain energy of the whole shell (all symmetry images) relative to the pressurized
    /// state, pJ (= µN·µm): the element integrals of the SVK energy density, with the
    /// quadrature the internal forces use.
    pub fn strain_energy_pj(&self) -> f64 {
        self.strain_energy_parts_pj().0
    }

    /// (strain energy relative to the pressurized state, energy of the strain increment
    /// alone `∫ ψ(E − E_press) dV`), pJ, all symmetry images (see
    /// `energy::strain_energy_change_pj`).
    pub fn strain_energy_parts_pj(&self) -> (f64, f64) {
        let (d, inc) = energy::strain_energy_change_pj(&self.model, &self.pressurized, &self.state);
        (self.symmetry_factor * d, self.symmetry_factor * inc)
    }

    /// Work done on the shell by the pressure (and any dead end load) since the pressurized
    /// state, pJ: `p ΔV` summed over the loaded surfaces (negative when the bead pushes in).
    pub fn pressure_work_pj(&self) -> f64 {
        self.symmetry_factor * energy::load_work_pj(&self.model, &self.pressurized, &self.state)
    }

    /// Change of the volume enclosed by the inner surface since the pressurized state, µm³
    /// (all symmetry images).
    pub fn volume_change_um3(&self) -> f64 {
        self.symmetry_factor
            * energy::inner_volume_change_um3(&self.model, &self.pressurized, &self.state)
    }

    /// Enclosed volume per unit length is not needed here; the bulk modulus comes from the
    /// ring (see `bulk_modulus_kpa`).
    pub fn pressurized_outer_radius_um(&self) -> f64 {
        self.z_top_um
    }
}

#[cfg(test)]
mod tests;
