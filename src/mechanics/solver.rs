//! Newton's method on the assembled system: parameters in, report out (STYLE.md 5–6).
//!
//! The tangent is assembled into a fixed sparsity pattern (built once per mesh), the
//! symbolic LU analysis of faer is done once, and each iteration refactors numerically.
//! LU rather than Cholesky because the follower-pressure tangent is not symmetric and the
//! contact multipliers make the system indefinite. Elements are computed in parallel
//! (rayon), in bounded chunks, then scattered serially through precomputed positions.

use std::time::{Duration, Instant};

use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Lu, SymbolicLu};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use rayon::prelude::*;
use serde::Serialize;

use super::contact::SphereContact;
use super::element::{ElementGeometry, HexRule, Svk, element_force_tangent, gauss_1d, quad_shape};
use super::mesh::SectorMesh;

/// Marks a fixed degree of freedom in a dof map.
pub(crate) const FIXED: u32 = u32::MAX;

/// Settings of the Newton solver. `Default` works for every scene in range.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NewtonParams {
    /// Converged when the max-norm of the force residual is below `force_tol × E t²`
    /// (1e-6 × 4 µN for the stiff worm: seven digits below the bead force).
    pub force_tol: f64,
    /// … and the max-norm of the last correction is below `disp_tol × t`.
    pub disp_tol: f64,
    /// Iterations allowed per load step before the step is cut.
    pub max_iters: usize,
    /// How many times a load step may be halved before the solve fails.
    pub max_cuts: usize,
    /// Backtracking line search on the residual norm.
    pub line_search: bool,
}

impl Default for NewtonParams {
    fn default() -> Self {
        NewtonParams {
            force_tol: 1e-6,
            disp_tol: 1e-6,
            max_iters: 25,
            max_cuts: 8,
            line_search: true,
        }
    }
}

/// One converged (or failed) load step.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepReport {
    /// Stage: "pressurize" or "indent".
    pub stage: &'static str,
    /// Load parameter reached: pressure (kPa) when pressurizing, depth (µm) when indenting.
    pub load: f64,
    /// Newton iterations.
    pub iterations: usize,
    /// Final max-norm of the force residual, µN.
    pub residual_un: f64,
    /// Whether the step converged.
    pub converged: bool,
    /// Contact nodes active at the end of the step.
    pub active_contacts: usize,
}

/// Where the time went, summed over a solve.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct TimeSplit {
    /// Element and face assembly, s.
    pub assembly_s: f64,
    /// Numeric LU factorization and solves, s.
    pub factorization_s: f64,
    /// Contact evaluation, s.
    pub contact_s: f64,
    /// Symbolic analysis (once per mesh), s.
    pub symbolic_s: f64,
}

/// Convergence record of a whole solve: a row per load step.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SolveReport {
    /// Every load step, in order (cut steps included as failed rows).
    pub steps: Vec<StepReport>,
    /// Time split.
    pub time: TimeSplit,
    /// Wall time of the whole solve, s.
    pub wall_s: f64,
}

impl SolveReport {
    /// Total Newton iterations.
    pub fn iterations(&self) -> usize {
        self.steps.iter().map(|s| s.iterations).sum()
    }
    /// Largest final residual over converged steps, µN.
    pub fn max_residual_un(&self) -> f64 {
        self.steps
            .iter()
            .filter(|s| s.converged)
            .map(|s| s.residual_un)
            .fold(0.0, f64::max)
    }
    /// Whether the last step converged (a failed solve returns an error instead).
    pub fn converged(&self) -> bool {
        self.steps.last().is_some_and(|s| s.converged)
    }
    /// Appends another report's steps and times.
    pub fn absorb(&mut self, other: &SolveReport) {
        self.steps.extend(other.steps.iter().cloned());
        self.time.assembly_s += other.time.assembly_s;
        self.time.factorization_s += other.time.factorization_s;
        self.time.contact_s += other.time.contact_s;
        self.time.symbolic_s += other.time.symbolic_s;
        self.wall_s += other.wall_s;
    }
}

/// Why a mechanics solve failed. Each variant says where.
#[derive(Debug, Clone, thiserror::Error)]
pub enum SolveError {
    /// Newton did not converge even after cutting the load step `max_cuts` times.
    #[error(
        "{stage}: no convergence at load {load:.4} (step {step}, last increment {increment:.3e}): {iters} iterations, residual {residual:.3e} µN"
    )]
    NoConvergence {
        /// "pressurize", "no-stress geometry" or "indent".
        stage: &'static str,
        /// The load (kPa or µm) the failing step aimed at.
        load: f64,
        /// Load step index.
        step: usize,
        /// Smallest increment tried.
        increment: f64,
        /// Iterations of the last try.
        iters: usize,
        /// Residual reached, µN.
        residual: f64,
    },
    /// A NaN or infinity appeared in the residual or tangent.
    #[error("{stage}: non-finite value at load {load:.4} (step {step}, iteration {iter})")]
    NonFinite {
        /// Stage name.
        stage: &'static str,
        /// Load (kPa or µm).
        load: f64,
        /// Load step.
        step: usize,
        /// Newton iteration.
        iter: usize,
    },
    /// An element turned inside out (non-positive Jacobian) in the reference mesh.
    #[error("mesh: element {element} has a non-positive Jacobian")]
    BadElement {
        /// Element index.
        element: usize,
    },
    /// The sparse factorization failed.
    #[error("{stage}: sparse LU failed at load {load:.4}: {message}")]
    Factorization {
        /// Stage name.
        stage: &'static str,
        /// Load (kPa or µm).
        load: f64,
        /// faer's message.
        message: String,
    },
    /// The observer asked to stop.
    #[error("{stage}: stopped by the caller at load {load:.4}")]
    Stopped {
        /// Stage name.
        stage: &'static str,
        /// Load reached.
        load: f64,
    },
    /// The scene or the parameters are outside what the model supports.
    #[error("mechanics input: {0}")]
    Invalid(String),
}

/// What a solve tells its observer after each Newton iteration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Stage name.
    pub stage: &'static str,
    /// Load (kPa or µm) the current step aims at.
    pub load: f64,
    /// Final load of this stage.
    pub target: f64,
    /// Newton iteration within the step.
    pub iteration: usize,
    /// Force residual max-norm, µN.
    pub residual_un: f64,
}

/// The observer's answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    /// Go on.
    Continue,
    /// Stop as soon as possible (the solve returns `SolveError::Stopped`).
    Stop,
}

/// An observer that never stops.
pub fn no_observer() -> impl FnMut(Progress) -> Control {
    |_| Control::Continue
}

/// A follower pressure on a set of faces: force `pressure · (x_s × x_t)` per unit
/// parametric area (positive pushes along the face's orientation).
#[derive(Debug, Clone)]
pub(crate) struct FaceLoad {
    pub faces: Vec<Vec<usize>>,
    pub pressure_mpa: f64,
}

/// The discrete problem: mesh, material, dof map, loads and the optional bead.
#[derive(Debug, Clone)]
pub(crate) struct Model {
    pub mesh: SectorMesh,
    pub rule: HexRule,
    pub geo: Vec<ElementGeometry>,
    pub mat: Svk,
    /// Equation of each node dof (`3·node + comp`), or `FIXED`.
    pub dof: Vec<u32>,
    /// Number of displacement equations.
    pub n_u: usize,
    pub loads: Vec<FaceLoad>,
    /// Dead nodal forces (end loads), per node dof.
    pub dead: Vec<f64>,
    pub contact: Option<SphereContact>,
    /// Scale of forces for the tolerances, µN (E t²).
    pub force_scale_un: f64,
    /// Scale of lengths for the tolerances, µm (t).
    pub length_scale_um: f64,
}

/// The state: total displacement of every node from the stress-free configuration, and
/// the contact multipliers (µN, ≥ 0).
#[derive(Debug, Clone)]
pub(crate) struct State {
    pub u: Vec<[f64; 3]>,
    pub lam: Vec<f64>,
}

impl Model {
    pub fn new(
        mesh: SectorMesh,
        mat: Svk,
        points_per_dir: usize,
        force_scale_un: f64,
        length_scale_um: f64,
    ) -> Result<Model, SolveError> {
        let rule = HexRule::new(mesh.order, points_per_dir);
        let mut geo = Vec::with_capacity(mesh.elements.len());
        for (e, conn) in mesh.elements.iter().enumerate() {
            let x: Vec<[f64; 3]> = conn.iter().map(|&n| mesh.coords[n]).collect();
            geo.push(
                rule.geometry(&x)
                    .ok_or(SolveError::BadElement { element: e })?,
            );
        }
        let n = mesh.n_nodes();
        Ok(Model {
            dof: vec![0; 3 * n],
            n_u: 0,
            mesh,
            rule,
            geo,
            mat,
            loads: Vec::new(),
            dead: vec![0.0; 3 * n],
            contact: None,
            force_scale_un,
            length_scale_um,
        })
    }

    /// Numbers the dofs: `fixed(node, comp)` true → fixed; `tie(node, comp)` returns a
    /// group id for dofs that share one equation.
    pub fn number_dofs(
        &mut self,
        fixed: impl Fn(usize, usize) -> bool,
        tie: impl Fn(usize, usize) -> Option<usize>,
    ) {
        let mut next = 0u32;
        let mut groups: std::collections::HashMap<usize, u32> = Default::default();
        for node in 0..self.mesh.n_nodes() {
            for c in 0..3 {
                let k = 3 * node + c;
                if fixed(node, c) {
                    self.dof[k] = FIXED;
                } else if let Some(g) = tie(node, c) {
                    let e = *groups.entry(g).or_insert_with(|| {
                        next += 1;
                        next - 1
                    });
                    self.dof[k] = e;
                } else {
                    self.dof[k] = next;
                    next += 1;
                }
            }
        }
        self.n_u = next as usize;
    }

    pub fn n_contact(&self) -> usize {
        self.contact.as_ref().map_or(0, |c| c.nodes.len())
    }

    pub fn n_eq(&self) -> usize {
        self.n_u + self.n_contact()
    }

    pub fn zero_state(&self) -> State {
        State {
            u: vec![[0.0; 3]; self.mesh.n_nodes()],
            lam: vec![0.0; self.n_contact()],
        }
    }

    /// Current position of a node.
    pub fn position(&self, s: &State, node: usize) -> [f64; 3] {
        let x = self.mesh.coords[node];
        let u = s.u[node];
        [x[0] + u[0], x[1] + u[1], x[2] + u[2]]
    }
}

/// Sparsity pattern, scatter maps and the symbolic LU of one model: built once.
pub(crate) struct Workspace {
    n: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    values: Vec<f64>,
    elem_map: Vec<Vec<u32>>,
    face_map: Vec<Vec<Vec<u32>>>,
    /// Per contact node: positions of (u_c, u_c') block, (u_c, λ), (λ, u_c), (λ, λ).
    contact_map: Vec<ContactSlots>,
    symbolic: Option<SymbolicLu<usize>>,
    pub time: TimeSplit,
}

#[derive(Debug, Clone, Default)]
struct ContactSlots {
    uu: [[u32; 3]; 3],
    u_lam: [u32; 3],
    lam_u: [u32; 3],
    lam_lam: u32,
}

const ELEMENT_CHUNK: usize = 256;

impl Workspace {
    pub fn new(model: &Model) -> Result<Workspace, SolveError> {
        let t0 = Instant::now();
        let mesh = &model.mesh;
        let nn = mesh.n_nodes();
        // node adjacency
        let mut adj: Vec<Vec<usize>> = vec![Vec::new(); nn];
        for conn in &mesh.elements {
            for &a in conn {
                adj[a].extend_from_slice(conn);
            }
        }
        for a in adj.iter_mut() {
            a.sort_unstable();
            a.dedup();
        }
        let n_u = model.n_u;
        let n = model.n_eq();
        // eq -> (node) list
        let mut eq_nodes: Vec<Vec<usize>> = vec![Vec::new(); n_u];
        for node in 0..nn {
            for c in 0..3 {
                let e = model.dof[3 * node + c];
                if e != FIXED {
                    eq_nodes[e as usize].push(node);
                }
            }
        }
        let mut contact_of_node: Vec<Option<usize>> = vec![None; nn];
        if let Some(ct) = &model.contact {
            for (l, &node) in ct.nodes.iter().enumerate() {
                contact_of_node[node] = Some(l);
            }
        }
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx: Vec<usize> = Vec::new();
        col_ptr.push(0);
        let mut rows: Vec<usize> = Vec::new();
        for col in 0..n {
            rows.clear();
            if col < n_u {
                for &node in &eq_nodes[col] {
                    for &m in &adj[node] {
                        for c in 0..3 {
                            let e = model.dof[3 * m + c];
                            if e != FIXED {
                                rows.push(e as usize);
                            }
                        }
                    }
                    if let Some(l) = contact_of_node[node] {
                        rows.push(n_u + l);
                    }
                }
            } else {
                let l = col - n_u;
                if let Some(ct) = &model.contact {
                    let node = ct.nodes[l];
                    for c in 0..3 {
                        let e = model.dof[3 * node + c];
                        if e != FIXED {
                            rows.push(e as usize);
                        }
                    }
                }
                rows.push(col);
            }
            rows.sort_unstable();
            rows.dedup();
            row_idx.extend_from_slice(&rows);
            col_ptr.push(row_idx.len());
        }
        let find = |row: usize, col: usize| -> u32 {
            let s = &row_idx[col_ptr[col]..col_ptr[col + 1]];
            match s.binary_search(&row) {
                Ok(p) => (col_ptr[col] + p) as u32,
                Err(_) => FIXED,
            }
        };
        let local_map = |nodes: &[usize]| -> Vec<u32> {
            let nd = 3 * nodes.len();
            let mut m = vec![FIXED; nd * nd];
            for (a, &na) in nodes.iter().enumerate() {
                for i in 0..3 {
                    let ei = model.dof[3 * na + i];
                    if ei == FIXED {
                        continue;
                    }
                    for (b, &nb) in nodes.iter().enumerate() {
                        for k in 0..3 {
                            let ek = model.dof[3 * nb + k];
                            if ek == FIXED {
                                continue;
                            }
                            m[(3 * a + i) * nd + 3 * b + k] = find(ei as usize, ek as usize);
                        }
                    }
                }
            }
            m
        };
        let elem_map: Vec<Vec<u32>> = mesh.elements.par_iter().map(|c| local_map(c)).collect();
        let face_map = model
            .loads
            .iter()
            .map(|l| l.faces.iter().map(|f| local_map(f)).collect())
            .collect();
        let mut contact_map = Vec::new();
        if let Some(ct) = &model.contact {
            for (l, &node) in ct.nodes.iter().enumerate() {
                let mut s = ContactSlots::default();
                let lam = n_u + l;
                for i in 0..3 {
                    let ei = model.dof[3 * node + i];
                    for k in 0..3 {
                        let ek = model.dof[3 * node + k];
                        s.uu[i][k] = if ei == FIXED || ek == FIXED {
                            FIXED
                        } else {
                            find(ei as usize, ek as usize)
                        };
                    }
                    s.u_lam[i] = if ei == FIXED {
                        FIXED
                    } else {
                        find(ei as usize, lam)
                    };
                    s.lam_u[i] = if ei == FIXED {
                        FIXED
                    } else {
                        find(lam, ei as usize)
                    };
                }
                s.lam_lam = find(lam, lam);
                contact_map.push(s);
            }
        }
        let nnz = row_idx.len();
        let mut ws = Workspace {
            n,
            col_ptr,
            row_idx,
            values: vec![0.0; nnz],
            elem_map,
            face_map,
            contact_map,
            symbolic: None,
            time: TimeSplit::default(),
        };
        let sym =
            SymbolicLu::try_new(ws.symbolic_ref()).map_err(|e| SolveError::Factorization {
                stage: "setup",
                load: 0.0,
                message: format!("{e:?}"),
            })?;
        ws.symbolic = Some(sym);
        ws.time.symbolic_s = t0.elapsed().as_secs_f64();
        Ok(ws)
    }

    fn symbolic_ref(&self) -> SymbolicSparseColMatRef<'_, usize> {
        SymbolicSparseColMatRef::new_checked(self.n, self.n, &self.col_ptr, None, &self.row_idx)
    }

    /// Non-zeros of the tangent.
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// Assembles the residual `r` (length n_eq) and, if `tangent`, the matrix values.
    /// Returns false on a non-finite value.
    pub fn assemble(&mut self, model: &Model, s: &State, r: &mut [f64], tangent: bool) -> bool {
        let t0 = Instant::now();
        r.iter_mut().for_each(|v| *v = 0.0);
        if tangent {
            self.values.iter_mut().for_each(|v| *v = 0.0);
        }
        let npe = model.rule.npe;
        let nd = 3 * npe;
        let ne = model.mesh.elements.len();
        let mut ok = true;
        let mut fbuf: Vec<Vec<f64>> = vec![vec![0.0; nd]; ELEMENT_CHUNK.min(ne)];
        let mut kbuf: Vec<Vec<f64>> = if tangent {
            vec![vec![0.0; nd * nd]; ELEMENT_CHUNK.min(ne)]
        } else {
            Vec::new()
        };
        let mut start = 0;
        while start < ne {
            let end = (start + ELEMENT_CHUNK).min(ne);
            let m = end - start;
            let oks: Vec<bool> = if tangent {
                fbuf[..m]
                    .par_iter_mut()
                    .zip(kbuf[..m].par_iter_mut())
                    .enumerate()
                    .map_init(
                        || (Vec::with_capacity(2 * npe), Vec::with_capacity(npe)),
                        |(scr, ue), (i, (f, k))| {
                            let e = start + i;
                            ue.clear();
                            ue.extend(model.mesh.elements[e].iter().map(|&nn| s.u[nn]));
                            element_force_tangent(
                                &model.mat,
                                npe,
                                &model.geo[e],
                                ue,
                                f,
                                Some(k),
                                scr,
                            )
                        },
                    )
                    .collect()
            } else {
                fbuf[..m]
                    .par_iter_mut()
                    .enumerate()
                    .map_init(
                        || (Vec::with_capacity(2 * npe), Vec::with_capacity(npe)),
                        |(scr, ue), (i, f)| {
                            let e = start + i;
                            ue.clear();
                            ue.extend(model.mesh.elements[e].iter().map(|&nn| s.u[nn]));
                            element_force_tangent(&model.mat, npe, &model.geo[e], ue, f, None, scr)
                        },
                    )
                    .collect()
            };
            ok &= oks.iter().all(|&b| b);
            for i in 0..m {
                let e = start + i;
                let conn = &model.mesh.elements[e];
                for (a, &node) in conn.iter().enumerate() {
                    for c in 0..3 {
                        let eq = model.dof[3 * node + c];
                        if eq != FIXED {
                            r[eq as usize] += fbuf[i][3 * a + c];
                        }
                    }
                }
                if tangent {
                    let map = &self.elem_map[e];
                    let k = &kbuf[i];
                    for (p, &pos) in map.iter().enumerate() {
                        if pos != FIXED {
                            self.values[pos as usize] += k[p];
                        }
                    }
                }
            }
            start = end;
        }
        // follower pressure
        for (li, load) in model.loads.iter().enumerate() {
            for (fi, face) in load.faces.iter().enumerate() {
                let (f, k) = face_pressure(model, s, face, load.pressure_mpa, tangent);
                for (a, &node) in face.iter().enumerate() {
                    for c in 0..3 {
                        let eq = model.dof[3 * node + c];
                        if eq != FIXED {
                            r[eq as usize] -= f[3 * a + c];
                        }
                    }
                }
                if tangent {
                    let map = &self.face_map[li][fi];
                    for (p, &pos) in map.iter().enumerate() {
                        if pos != FIXED {
                            self.values[pos as usize] -= k[p];
                        }
                    }
                }
            }
        }
        for (k, &f) in model.dead.iter().enumerate() {
            let eq = model.dof[k];
            if f != 0.0 && eq != FIXED {
                r[eq as usize] -= f;
            }
        }
        self.time.assembly_s += t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        if let Some(ct) = &model.contact {
            for (l, &node) in ct.nodes.iter().enumerate() {
                let x = model.position(s, node);
                let ev = ct.evaluate(x, s.lam[l]);
                let slots = &self.contact_map[l];
                let leq = model.n_u + l;
                for i in 0..3 {
                    let eq = model.dof[3 * node + i];
                    if eq != FIXED {
                        r[eq as usize] -= s.lam[l] * ev.normal[i];
                    }
                }
                r[leq] = ev.ncp;
                if tangent {
                    for i in 0..3 {
                        for k in 0..3 {
                            let p = slots.uu[i][k];
                            if p != FIXED {
                                self.values[p as usize] -= s.lam[l] * ev.curvature[i][k];
                            }
                        }
                        if slots.u_lam[i] != FIXED {
                            self.values[slots.u_lam[i] as usize] -= ev.normal[i];
                        }
                        if slots.lam_u[i] != FIXED {
                            self.values[slots.lam_u[i] as usize] += ev.dncp_dx[i];
                        }
                    }
                    self.values[slots.lam_lam as usize] += ev.dncp_dlam;
                }
            }
        }
        self.time.contact_s += t1.elapsed().as_secs_f64();
        ok && r.iter().all(|v| v.is_finite())
            && (!tangent || self.values.iter().all(|v| v.is_finite()))
    }

    /// Solves `K x = rhs` in place with the current tangent.
    pub fn solve(&mut self, rhs: &mut [f64]) -> Result<(), String> {
        let t0 = Instant::now();
        let sym = self.symbolic.clone().ok_or("no symbolic factorization")?;
        let mat = SparseColMatRef::new(self.symbolic_ref(), &self.values);
        let lu = Lu::try_new_with_symbolic(sym, mat).map_err(|e| format!("{e:?}"))?;
        let n = rhs.len();
        lu.solve_in_place(faer::MatMut::from_column_major_slice_mut(rhs, n, 1));
        self.time.factorization_s += t0.elapsed().as_secs_f64();
        if rhs.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err("singular tangent (non-finite solution)".into())
        }
    }
}

/// Force and tangent of the follower pressure on one face (quad of order o).
fn face_pressure(
    model: &Model,
    s: &State,
    face: &[usize],
    p: f64,
    tangent: bool,
) -> (Vec<f64>, Vec<f64>) {
    let o = model.mesh.order;
    let nf = face.len();
    let nd = 3 * nf;
    let mut f = vec![0.0; nd];
    let mut k = if tangent {
        vec![0.0; nd * nd]
    } else {
        Vec::new()
    };
    let x: Vec<[f64; 3]> = face.iter().map(|&n| model.position(s, n)).collect();
    let g = gauss_1d(o + 1);
    for &(t, wt) in &g {
        for &(sp, ws) in &g {
            let (n, d) = quad_shape(o, [sp, t]);
            let mut xs = [0.0; 3];
            let mut xt = [0.0; 3];
            for a in 0..nf {
                for i in 0..3 {
                    xs[i] += x[a][i] * d[a][0];
                    xt[i] += x[a][i] * d[a][1];
                }
            }
            let nrm = cross(xs, xt);
            let w = ws * wt * p;
            for a in 0..nf {
                for i in 0..3 {
                    f[3 * a + i] += w * n[a] * nrm[i];
                }
            }
            if tangent {
                let sk_s = skew(xs);
                let sk_t = skew(xt);
                for a in 0..nf {
                    for b in 0..nf {
                        let c = w * n[a];
                        for i in 0..3 {
                            for kk in 0..3 {
                                k[(3 * a + i) * nd + 3 * b + kk] +=
                                    c * (-d[b][0] * sk_t[i][kk] + d[b][1] * sk_s[i][kk]);
                            }
                        }
                    }
                }
            }
        }
    }
    (f, k)
}

pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn skew(v: [f64; 3]) -> [[f64; 3]; 3] {
    [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]
}

/// Outcome of one Newton solve at fixed load.
#[derive(Debug, Clone, Copy)]
pub(crate) struct NewtonOutcome {
    pub iterations: usize,
    pub residual_un: f64,
    pub converged: bool,
    pub non_finite: bool,
    pub stopped: bool,
}

/// Newton with backtracking line search at fixed load, from `s` (updated in place).
pub(crate) fn newton(
    model: &Model,
    ws: &mut Workspace,
    s: &mut State,
    params: &NewtonParams,
    progress: &mut dyn FnMut(usize, f64) -> Control,
) -> NewtonOutcome {
    let n = model.n_eq();
    let n_u = model.n_u;
    let mut r = vec![0.0; n];
    let mut dx = vec![0.0; n];
    let ftol = params.force_tol * model.force_scale_un;
    let utol = params.disp_tol * model.length_scale_um;
    let norm_u = |r: &[f64]| r[..n_u].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let norm_c = |r: &[f64]| r[n_u..].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let l2 = |r: &[f64]| r.iter().map(|v| v * v).sum::<f64>().sqrt();
    let mut out = NewtonOutcome {
        iterations: 0,
        residual_un: f64::INFINITY,
        converged: false,
        non_finite: false,
        stopped: false,
    };
    let mut last_step = f64::INFINITY;
    for it in 0..=params.max_iters {
        if !ws.assemble(model, s, &mut r, true) {
            out.non_finite = true;
            return out;
        }
        let ru = norm_u(&r);
        let rc = norm_c(&r);
        out.residual_un = ru;
        out.iterations = it;
        if progress(it, ru) == Control::Stop {
            out.stopped = true;
            return out;
        }
        let settled = it > 0 && last_step <= utol;
        if ru <= ftol && rc <= ftol && (settled || (ru <= 1e-3 * ftol && rc <= 1e-3 * ftol)) {
            out.converged = true;
            return out;
        }
        if it == params.max_iters {
            break;
        }
        for (d, v) in dx.iter_mut().zip(&r) {
            *d = -v;
        }
        if ws.solve(&mut dx).is_err() {
            out.non_finite = true;
            return out;
        }
        let base = s.clone();
        let f0 = l2(&r);
        let mut alpha = 1.0;
        let mut trial = r.clone();
        for _ in 0..if params.line_search { 8 } else { 1 } {
            apply(model, &base, &dx, alpha, s);
            if !params.line_search {
                break;
            }
            if !ws.assemble(model, s, &mut trial, false) {
                alpha *= 0.5;
                continue;
            }
            if l2(&trial) <= (1.0 - 1e-4 * alpha) * f0 || f0 < ftol {
                break;
            }
            alpha *= 0.5;
        }
        last_step = dx[..n_u].iter().fold(0.0f64, |m, v| m.max(v.abs())) * alpha;
    }
    out
}

fn apply(model: &Model, base: &State, dx: &[f64], alpha: f64, s: &mut State) {
    for node in 0..model.mesh.n_nodes() {
        for c in 0..3 {
            let eq = model.dof[3 * node + c];
            s.u[node][c] = base.u[node][c]
                + if eq != FIXED {
                    alpha * dx[eq as usize]
                } else {
                    0.0
                };
        }
    }
    for l in 0..base.lam.len() {
        s.lam[l] = base.lam[l] + alpha * dx[model.n_u + l];
    }
}

/// A wall-clock stopwatch returning seconds.
pub(crate) fn since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64()
}

/// Formats a duration in seconds (helper for reports).
pub(crate) fn secs(d: Duration) -> f64 {
    d.as_secs_f64()
}
