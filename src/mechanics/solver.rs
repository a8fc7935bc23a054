//! Newton's method on the assembled system: parameters in, report out (STYLE.md 5–6).
//!
//! The tangent is assembled into a fixed sparsity pattern (built once per mesh), the
//! symbolic LU analysis of faer is done once, and each iteration refactors numerically.
//! LU rather than Cholesky because the follower-pressure tangent is not symmetric and the
//! contact multipliers make the system indefinite. Elements are computed in parallel
//! (rayon), in bounded chunks, then scattered serially through precomputed positions.

use std::time::Instant;

use faer::Side;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::linalg::lu::{
    LuRef, LuSymbolicParams, NumericLu, SymbolicLu, factorize_symbolic_lu,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, Par};
use rayon::prelude::*;
use serde::Serialize;

use super::contact::SphereContact;
use super::duo::DisjointSlice;
use super::element::{ElementGeometry, HexRule, Svk, element_force_tangent, gauss_1d, quad_shape};
use super::mesh::SectorMesh;
use super::tree_llt::{LowerCsc, TreeLlt};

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
    /// Reuse the last assembled tangent while Newton converges fast (the residual drops
    /// by at least 4× per iteration), refreshing it otherwise: element tangents are the
    /// dominant cost, residuals and the Cholesky refactorization are cheap.
    pub reuse_tangent: bool,
    /// Where the tangent is not positive definite (Cholesky fails), solve with the
    /// shifted tangent `K + μ D` (D = |diag K|, μ raised until Cholesky succeeds and
    /// adapted by the line search) and accept steps that lower the total potential
    /// energy, instead of handing the indefinite tangent to LU with a residual-norm line
    /// search (which stalls at the small-bead stiffness collapse, docs/mechanics.md).
    /// Positive definite tangents take exactly the plain Newton path either way.
    pub regularize: bool,
    /// Iterations allowed per load step once a shifted (indefinite) tangent has been met
    /// in it (with `regularize`): the energy descent to the next stable state takes tens.
    pub max_iters_indefinite: usize,
}

impl Default for NewtonParams {
    fn default() -> Self {
        NewtonParams {
            force_tol: 1e-6,
            disp_tol: 1e-6,
            max_iters: 25,
            max_cuts: 8,
            line_search: true,
            reuse_tangent: true,
            regularize: true,
            max_iters_indefinite: 100,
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
    /// Tangent assemblies.
    pub tangents: usize,
    /// Iterations that reused the last tangent.
    pub reuses: usize,
    /// Factorizations (Cholesky or LU).
    pub factorizations: usize,
    /// Iterations solved with the last numeric factorization (same tangent, same contact
    /// elimination pattern): a residual and two triangular solves, no factorization.
    pub factor_reuses: usize,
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

impl TimeSplit {
    /// Adds another split to this one.
    pub fn add(&mut self, o: &TimeSplit) {
        self.assembly_s += o.assembly_s;
        self.factorization_s += o.factorization_s;
        self.contact_s += o.contact_s;
        self.symbolic_s += o.symbolic_s;
        self.tangents += o.tangents;
        self.reuses += o.reuses;
        self.factorizations += o.factorizations;
        self.factor_reuses += o.factor_reuses;
    }

    /// This split minus an earlier snapshot of the same counters.
    pub fn since(&self, earlier: &TimeSplit) -> TimeSplit {
        TimeSplit {
            assembly_s: self.assembly_s - earlier.assembly_s,
            factorization_s: self.factorization_s - earlier.factorization_s,
            contact_s: self.contact_s - earlier.contact_s,
            symbolic_s: self.symbolic_s - earlier.symbolic_s,
            tangents: self.tangents - earlier.tangents,
            reuses: self.reuses - earlier.reuses,
            factorizations: self.factorizations - earlier.factorizations,
            factor_reuses: self.factor_reuses - earlier.factor_reuses,
        }
    }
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
        self.time.add(&other.time);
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
    /// The indentation found no equilibrium at a depth even with the step cut
    /// `max_cuts` times: says the scene, the depth, the step and why.
    #[error(
        "indent: no equilibrium at w0 = {depth_um:.4} µm (p = {pressure_kpa} kPa, R_b = {bead_radius_um} µm, step {step}, last converged w0 = {converged_um:.4} µm, smallest increment {increment:.3e} µm, residual {residual:.3e} µN after {iters} iterations): {reason}"
    )]
    NoEquilibrium {
        /// Turgor pressure of the scene, kPa.
        pressure_kpa: f64,
        /// Bead radius, µm.
        bead_radius_um: f64,
        /// Depth the failing step aimed at, µm.
        depth_um: f64,
        /// Last converged depth, µm.
        converged_um: f64,
        /// Load step index.
        step: usize,
        /// Smallest increment tried, µm.
        increment: f64,
        /// Iterations of the last try.
        iters: usize,
        /// Residual reached, µN.
        residual: f64,
        /// Why, in words.
        reason: String,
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
    /// The library could not be stored in the cache.
    #[error("cache: {0}")]
    Cache(String),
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
    /// Factor the symmetrized tangent by Cholesky (true) or the full tangent by LU.
    pub symmetric: bool,
}

/// The state: total displacement of every node from the stress-free configuration, and
/// the contact active set with its forces.
#[derive(Debug, Clone)]
pub(crate) struct State {
    pub u: Vec<[f64; 3]>,
    /// Contact force (reaction) of each candidate node, µN.
    pub lam: Vec<f64>,
    /// Whether each candidate node is in the active set.
    pub active: Vec<bool>,
}

impl Model {
    pub fn new(
        mesh: SectorMesh,
        mat: Svk,
        points_per_dir: [usize; 3],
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
            symmetric: true,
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

    pub fn zero_state(&self) -> State {
        State {
            u: vec![[0.0; 3]; self.mesh.n_nodes()],
            lam: vec![0.0; self.n_contact()],
            active: vec![false; self.n_contact()],
        }
    }

    /// Current position of a node.
    pub fn position(&self, s: &State, node: usize) -> [f64; 3] {
        let x = self.mesh.coords[node];
        let u = s.u[node];
        [x[0] + u[0], x[1] + u[1], x[2] + u[2]]
    }
}

/// Sparsity pattern, scatter maps and the symbolic factorizations of one model: built once.
///
/// The tangent is assembled in full (both triangles), then symmetrized into its upper
/// triangle and factored by sparse Cholesky (faer's supernodal LLᵀ, symbolic analysis
/// once). The only non-symmetric part is the follower pressure's boundary term at the
/// free end, far from the bead; Newton with the symmetrized tangent still converges in a
/// few iterations. If Cholesky meets a non-positive pivot (a tangent that is not positive
/// definite), the step falls back to sparse LU of the full tangent, whose symbolic
/// analysis is also made once, on first use.
pub(crate) struct Workspace {
    n: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    values: Vec<f64>,
    /// Position of the transposed entry of each entry.
    transpose: Vec<usize>,
    /// Upper triangle pattern (CSC arrays), for the orderings.
    up_col_ptr: Vec<usize>,
    up_row_idx: Vec<usize>,
    elem_map: Vec<Vec<u32>>,
    /// Elements grouped so that no two of a group share a node (`None` where dofs are
    /// tied, as in the ring slice): each group is assembled in parallel straight into
    /// the matrix ([`assemble_colored`]).
    colors: Option<Vec<Vec<usize>>>,
    face_map: Vec<Vec<Vec<u32>>>,
    /// Per contact node: positions of its 3×3 diagonal block (FIXED where a dof is fixed).
    contact_map: Vec<[[u32; 3]; 3]>,
    /// The symbolic Cholesky (ordering chosen once per mesh) and its scratch buffers.
    chol: Option<CholeskyPlan>,
    /// Values of the last numeric Cholesky factor (valid while `factor` is `Llt`).
    l_values: Vec<f64>,
    symmetric: bool,
    lu: Option<LuPlan>,
    /// Factorizations whose tangent was not positive definite (Cholesky failed): solved
    /// by LU, or by Cholesky of a shifted tangent ([`Workspace::solve_shifted`]).
    pub lu_fallbacks: usize,
    /// Of those, how many were solved with a shifted (regularized) tangent.
    pub regularized: usize,
    /// The last assembled tangent (before contact elimination), for reuse.
    saved: Vec<f64>,
    saved_valid: bool,
    /// The last numeric factorization, of `saved` with the contact elimination `factor_key`
    /// (node slot, dependent equation) applied; `None` after a new tangent is assembled.
    factor: Option<NumericFactor>,
    factor_key: Vec<(usize, usize)>,

    pub time: TimeSplit,
}

const ELEMENT_CHUNK: usize = 256;

/// A numeric factorization kept for reuse (modified Newton).
enum NumericFactor {
    /// The Cholesky factor in `Workspace::l_values`.
    Llt,
    /// The LU factor in `Workspace::lu`.
    Lu,
}

/// The symbolic Cholesky factorization of the symmetrized tangent, made once per mesh,
/// with the numeric scratch kept between factorizations.
///
/// Measured (docs/mechanics.md, "Sparse factorization"; `probe_factorization`): faer's
/// supernodal numeric factorization of the `fast` tangent takes ~4–5 ms of CPU, but the
/// high-level `Llt::try_new_with_symbolic` + `solve_in_place` path took ~25 ms of CPU per
/// call (fresh factor and scratch allocations each call, the global rayon parallelism on
/// small supernodes, and a permuted copy of the matrix made inside every numeric
/// factorization). So the fill-reducing permutation is applied once to the pattern: the
/// symmetrized tangent is written straight into one triangle of `P K Pᵀ`, which is
/// factored with the identity ordering, with the buffers allocated once.
struct CholeskyPlan {
    /// Symbolic factorization of the permuted lower triangle (identity ordering).
    symbolic: SymbolicCholesky<usize>,
    /// `perm[k]`: the equation eliminated k-th.
    perm: Vec<usize>,
    /// Which triangle of `P K Pᵀ` is stored (the one faer's numeric factorization reads).
    side: Side,
    /// That triangle of `P K Pᵀ` (CSC, rows sorted) and its values.
    lo_col_ptr: Vec<usize>,
    lo_row_idx: Vec<usize>,
    lo_values: Vec<f64>,
    /// For each lower entry, the tangent's entry and its transpose (full pattern).
    lo_src: Vec<(u32, u32)>,
    /// Position of each diagonal entry in `lo_values`.
    lo_diag: Vec<usize>,
    /// Permuted right-hand side.
    tmp: Vec<f64>,
    /// Parallelism of the numeric factorization.
    par: Par,
    factor_stack: MemBuffer,
    solve_stack: MemBuffer,
    /// Estimated flops of one numeric factorization (Σ column count²).
    flops: f64,
    /// Which fill-reducing ordering was kept ("amd" or "nested dissection").
    ordering: &'static str,
    /// The two-thread schedule of the supernodal factorization (None: faer's own
    /// numeric factorization with `par`).
    tree: Option<TreeLlt>,
}

/// The lower (or, with `upper`, the upper) triangle of `P K Pᵀ` for the forward
/// permutation `perm`: CSC arrays, the source (entry, transposed entry) of each stored
/// entry in the full pattern, diagonal positions.
// The entry positions p are data here (stored as sources), not just indices.
#[allow(clippy::type_complexity, clippy::needless_range_loop)]
fn permuted_triangle(
    upper: bool,
    perm: &[usize],
    col_ptr: &[usize],
    row_idx: &[usize],
    transpose: &[usize],
) -> (Vec<usize>, Vec<usize>, Vec<(u32, u32)>, Vec<usize>) {
    let n = perm.len();
    let mut inv = vec![0usize; n];
    for (k, &e) in perm.iter().enumerate() {
        inv[e] = k;
    }
    // bucket the entries on or above the diagonal by new column, then sort each column
    let mut cp = vec![0usize; n + 1];
    let place = |row: usize, col: usize| {
        let (a, b) = (inv[row], inv[col]);
        if upper {
            (a.max(b), a.min(b))
        } else {
            (a.min(b), a.max(b))
        }
    };
    for col in 0..n {
        for p in col_ptr[col]..col_ptr[col + 1] {
            if row_idx[p] <= col {
                cp[place(row_idx[p], col).0 + 1] += 1;
            }
        }
    }
    for c in 0..n {
        cp[c + 1] += cp[c];
    }
    let mut next = cp.clone();
    let mut ent = vec![(0usize, 0usize); cp[n]];
    for col in 0..n {
        for p in col_ptr[col]..col_ptr[col + 1] {
            if row_idx[p] <= col {
                let (c, r) = place(row_idx[p], col);
                ent[next[c]] = (r, p);
                next[c] += 1;
            }
        }
    }
    let mut ri = Vec::with_capacity(ent.len());
    let mut src = Vec::with_capacity(ent.len());
    let mut diag = vec![0usize; n];
    for c in 0..n {
        let col = &mut ent[cp[c]..cp[c + 1]];
        col.sort_unstable();
        for (k, &(r, p)) in col.iter().enumerate() {
            ri.push(r);
            src.push((p as u32, transpose[p] as u32));
            if r == c {
                diag[c] = cp[c] + k;
            }
        }
    }
    (cp, ri, src, diag)
}

impl CholeskyPlan {
    /// Symbolic analysis: faer's AMD and the shell's nested dissection
    /// ([`super::ordering`]) are both analysed and the one with the fewer flops is kept.
    fn new(
        model: &Model,
        upper: SymbolicSparseColMatRef<'_, usize>,
        col_ptr: &[usize],
        row_idx: &[usize],
        transpose: &[usize],
    ) -> Result<Self, String> {
        let n = upper.nrows();
        let err = |e: faer::sparse::FaerError| format!("{e:?}");
        let amd = factorize_symbolic_cholesky(
            upper,
            Side::Upper,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams::default(),
        )
        .map_err(err)?;
        let amd_perm: Vec<usize> = match amd.perm() {
            Some(p) => p.arrays().0.to_vec(),
            None => (0..n).collect(),
        };
        let mut candidates = vec![(amd_perm, "amd")];
        if let Some(nd) = super::ordering::nested_dissection(&model.mesh, &model.dof, n) {
            candidates.push((nd, "nested dissection"));
        }
        let mode = factor_mode();
        let mut best: Option<(f64, SymbolicCholesky<usize>, Vec<usize>, &'static str)> = None;
        let mut best_tree: Option<TreeLlt> = None;
        for (perm, name) in candidates {
            // faer's symbolic analysis with the identity ordering reads the upper triangle
            let (cp, ri, _, _) = permuted_triangle(true, &perm, col_ptr, row_idx, transpose);
            let pat = SymbolicSparseColMatRef::new_checked(n, n, &cp, None, &ri);
            let sym = factorize_symbolic_cholesky(
                pat,
                Side::Upper,
                SymmetricOrdering::Identity,
                CholeskySymbolicParams::default(),
            )
            .map_err(err)?;
            // the time of one factorization: flops of one thread on the two-thread
            // schedule, else all flops
            let tree = match (mode, sym.raw()) {
                (FactorMode::Tree, SymbolicCholeskyRaw::Supernodal(sn)) => Some(TreeLlt::new(sn)?),
                _ => None,
            };
            let f = tree
                .as_ref()
                .map_or_else(|| cholesky_flops(&sym), |t| t.parallel_flops());
            if best.as_ref().is_none_or(|b| f < b.0) {
                best = Some((f, sym, perm, name));
                best_tree = tree;
            }
        }
        let (_, symbolic, perm, ordering) = best.ok_or("no ordering")?;
        let flops = cholesky_flops(&symbolic);
        let tree = best_tree;
        // the numeric factorization works on the lower triangle (supernodal) or the upper
        // one (simplicial): the values are stored on that side, so faer copies nothing
        let side = match symbolic.raw() {
            SymbolicCholeskyRaw::Supernodal(_) => Side::Lower,
            SymbolicCholeskyRaw::Simplicial(_) => Side::Upper,
        };
        let (lo_col_ptr, lo_row_idx, lo_src, lo_diag) =
            permuted_triangle(side == Side::Upper, &perm, col_ptr, row_idx, transpose);
        let par = factor_parallelism(mode, flops);
        let factor_stack = MemBuffer::try_new(
            symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
        )
        .map_err(|e| format!("{e:?}"))?;
        let solve_stack = MemBuffer::try_new(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq))
            .map_err(|e| format!("{e:?}"))?;
        Ok(CholeskyPlan {
            lo_values: vec![0.0; lo_row_idx.len()],
            side,
            lo_col_ptr,
            lo_row_idx,
            lo_src,
            lo_diag,
            tmp: vec![0.0; n],
            symbolic,
            perm,
            par,
            factor_stack,
            solve_stack,
            flops,
            ordering,
            tree,
        })
    }

    /// Writes the symmetrized tangent `(K + Kᵀ)/2` of the full-pattern `values`, shifted
    /// by `μ |diag|`, into the permuted lower triangle.
    fn load(&mut self, values: &[f64], mu: f64) {
        for (v, &(p, t)) in self.lo_values.iter_mut().zip(&self.lo_src) {
            *v = 0.5 * (values[p as usize] + values[t as usize]);
        }
        if mu > 0.0 {
            for &d in &self.lo_diag {
                self.lo_values[d] += mu * self.lo_values[d].abs();
            }
        }
    }

    /// Numeric factorization of the loaded matrix into `l`; false where a pivot is not
    /// positive (the tangent is not positive definite).
    fn factor(&mut self, l: &mut [f64]) -> bool {
        let n = self.perm.len();
        // SAFETY: the pattern was validated by `new_checked` when the plan was made and
        // is never modified.
        if let Some(tree) = self.tree.as_mut() {
            return tree.factor(
                LowerCsc {
                    col_ptr: &self.lo_col_ptr,
                    row_idx: &self.lo_row_idx,
                    values: &self.lo_values,
                },
                l,
            );
        }
        let pat = unsafe {
            SymbolicSparseColMatRef::new_unchecked(n, n, &self.lo_col_ptr, None, &self.lo_row_idx)
        };
        self.symbolic
            .factorize_numeric_llt::<f64>(
                l,
                SparseColMatRef::new(pat, &self.lo_values),
                self.side,
                Default::default(),
                self.par,
                MemStack::new(&mut self.factor_stack),
                Default::default(),
            )
            .is_ok()
    }

    /// Solves with the factor `l` in place (permute, two triangular solves, permute back;
    /// sequential: on these sizes the solves are shorter than a thread wake-up).
    fn solve(&mut self, l: &[f64], rhs: &mut [f64]) {
        for (t, &e) in self.tmp.iter_mut().zip(&self.perm) {
            *t = rhs[e];
        }
        let n = rhs.len();
        LltRef::new(&self.symbolic, l).solve_in_place_with_conj(
            Conj::No,
            faer::MatMut::from_column_major_slice_mut(&mut self.tmp, n, 1),
            Par::Seq,
            MemStack::new(&mut self.solve_stack),
        );
        for (t, &e) in self.tmp.iter().zip(&self.perm) {
            rhs[e] = *t;
        }
    }
}

/// Sparse LU of the full (non-symmetric) tangent, for the ring slice: symbolic analysis
/// once, numeric factor and scratch kept, sequential (the ring has ~450 equations; the
/// global rayon parallelism and fresh buffers of faer's high-level `Lu` cost more than
/// the factorization). `WORMTOUCH_MECH_LU=supernodal|simplicial` forces faer's variant
/// (for measurements; by default faer chooses by its flop ratio).
struct LuPlan {
    symbolic: SymbolicLu<usize>,
    numeric: NumericLu<usize, f64>,
    factor_stack: MemBuffer,
    solve_stack: MemBuffer,
}

impl LuPlan {
    fn new(full: SymbolicSparseColMatRef<'_, usize>) -> Result<Self, String> {
        let threshold = match std::env::var("WORMTOUCH_MECH_LU").as_deref() {
            Ok("supernodal") => SupernodalThreshold::FORCE_SUPERNODAL,
            Ok("simplicial") => SupernodalThreshold::FORCE_SIMPLICIAL,
            _ => SupernodalThreshold::AUTO,
        };
        let symbolic = factorize_symbolic_lu(
            full,
            LuSymbolicParams {
                supernodal_flop_ratio_threshold: threshold,
                ..Default::default()
            },
        )
        .map_err(|e| format!("{e:?}"))?;
        let factor_stack = MemBuffer::try_new(
            symbolic.factorize_numeric_lu_scratch::<f64>(Par::Seq, Default::default()),
        )
        .map_err(|e| format!("{e:?}"))?;
        let solve_stack = MemBuffer::try_new(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq))
            .map_err(|e| format!("{e:?}"))?;
        Ok(LuPlan {
            symbolic,
            numeric: NumericLu::new(),
            factor_stack,
            solve_stack,
        })
    }

    fn factor(&mut self, mat: SparseColMatRef<'_, usize, f64>) -> Result<(), String> {
        self.symbolic
            .factorize_numeric_lu::<f64>(
                &mut self.numeric,
                mat,
                Par::Seq,
                MemStack::new(&mut self.factor_stack),
                Default::default(),
            )
            .map(|_| ())
            .map_err(|e| format!("{e:?}"))
    }

    fn solve(&mut self, rhs: &mut [f64]) {
        let n = rhs.len();
        LuRef::new_unchecked(&self.symbolic, &self.numeric).solve_in_place_with_conj(
            Conj::No,
            faer::MatMut::from_column_major_slice_mut(rhs, n, 1),
            Par::Seq,
            MemStack::new(&mut self.solve_stack),
        );
    }
}

/// Flops of one numeric Cholesky factorization, Σ over columns of (entries below and on
/// the diagonal)²; for a simplicial structure, n × (nnz(L)/n)² as an estimate.
fn cholesky_flops(s: &SymbolicCholesky<usize>) -> f64 {
    match s.raw() {
        SymbolicCholeskyRaw::Supernodal(sn) => {
            let (b, e, cp) = (
                sn.supernode_begin(),
                sn.supernode_end(),
                sn.col_ptr_for_row_idx(),
            );
            let mut flops = 0.0;
            for k in 0..sn.n_supernodes() {
                let w = e[k] - b[k];
                let below = cp[k + 1] - cp[k];
                for j in 0..w {
                    let c = (w - j + below) as f64;
                    flops += c * c;
                }
            }
            flops
        }
        SymbolicCholeskyRaw::Simplicial(_) => {
            let n = s.nrows().max(1) as f64;
            let c = s.len_val() as f64 / n;
            n * c * c
        }
    }
}

/// How the numeric Cholesky factorization runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum FactorMode {
    /// Two threads along the elimination tree ([`TreeLlt`]), the default where the rayon
    /// pool has at least two threads.
    Tree,
    /// faer's numeric factorization, sequential.
    Seq,
    /// faer's numeric factorization with the rayon pool inside its dense kernels.
    Rayon,
}

/// `WORMTOUCH_MECH_PAR=tree|seq|rayon` overrides the default (for measurements).
fn factor_mode() -> FactorMode {
    match std::env::var("WORMTOUCH_MECH_PAR").as_deref() {
        Ok("seq") => FactorMode::Seq,
        Ok("rayon") => FactorMode::Rayon,
        Ok("tree") => FactorMode::Tree,
        _ if rayon::current_num_threads() >= 2 => FactorMode::Tree,
        _ => FactorMode::Seq,
    }
}

/// Parallelism inside faer's numeric factorization (where the tree schedule is not
/// used): sequential below 1e9 flops (the `fast` and `standard` tangents, 4e7 and 3e8:
/// their supernodes are too small for two threads to pay, docs/mechanics.md), the
/// global rayon pool above or with `FactorMode::Rayon`.
fn factor_parallelism(mode: FactorMode, flops: f64) -> Par {
    match mode {
        FactorMode::Rayon => Par::rayon(0),
        _ if flops > 1e9 => Par::rayon(0),
        _ => Par::Seq,
    }
}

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
        let n = model.n_u;
        let mut eq_nodes: Vec<Vec<usize>> = vec![Vec::new(); n];
        for node in 0..nn {
            for c in 0..3 {
                let e = model.dof[3 * node + c];
                if e != FIXED {
                    eq_nodes[e as usize].push(node);
                }
            }
        }
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx: Vec<usize> = Vec::new();
        col_ptr.push(0);
        let mut rows: Vec<usize> = Vec::new();
        for nodes in &eq_nodes {
            rows.clear();
            for &node in nodes {
                for &m in &adj[node] {
                    for c in 0..3 {
                        let e = model.dof[3 * m + c];
                        if e != FIXED {
                            rows.push(e as usize);
                        }
                    }
                }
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
            for &node in &ct.nodes {
                let mut s = [[FIXED; 3]; 3];
                for (i, row) in s.iter_mut().enumerate() {
                    let ei = model.dof[3 * node + i];
                    for (k, slot) in row.iter_mut().enumerate() {
                        let ek = model.dof[3 * node + k];
                        if ei != FIXED && ek != FIXED {
                            *slot = find(ei as usize, ek as usize);
                        }
                    }
                }
                contact_map.push(s);
            }
        }
        // transpose positions and the upper triangle
        let mut transpose = vec![0usize; row_idx.len()];
        let mut up_col_ptr = vec![0usize];
        let mut up_row_idx = Vec::new();
        for col in 0..n {
            for p in col_ptr[col]..col_ptr[col + 1] {
                let row = row_idx[p];
                let t = find(col, row);
                if t == FIXED {
                    return Err(SolveError::Invalid(
                        "tangent pattern is not symmetric".into(),
                    ));
                }
                transpose[p] = t as usize;
                if row <= col {
                    up_row_idx.push(row);
                }
            }
            up_col_ptr.push(up_row_idx.len());
        }
        let nnz = row_idx.len();
        let mut ws = Workspace {
            n,
            col_ptr,
            row_idx,
            values: vec![0.0; nnz],
            transpose,
            up_col_ptr,
            up_row_idx,
            colors: injective_dofs(&model.dof, n).then(|| color_elements(&mesh.elements, nn)),
            elem_map,
            face_map,
            contact_map,
            chol: None,
            l_values: Vec::new(),
            symmetric: model.symmetric,
            lu: None,
            lu_fallbacks: 0,
            regularized: 0,
            saved: Vec::new(),
            saved_valid: false,
            factor: None,
            factor_key: Vec::new(),
            time: TimeSplit::default(),
        };
        let setup_err = |e: String| SolveError::Factorization {
            stage: "setup",
            load: 0.0,
            message: e,
        };
        if ws.symmetric {
            let plan = CholeskyPlan::new(
                model,
                ws.upper_ref(),
                &ws.col_ptr,
                &ws.row_idx,
                &ws.transpose,
            )
            .map_err(setup_err)?;
            ws.l_values = vec![0.0; plan.symbolic.len_val()];
            ws.chol = Some(plan);
        } else {
            ws.lu = Some(LuPlan::new(ws.full_ref()).map_err(setup_err)?);
        }
        ws.time.symbolic_s = t0.elapsed().as_secs_f64();
        Ok(ws)
    }

    fn full_ref(&self) -> SymbolicSparseColMatRef<'_, usize> {
        SymbolicSparseColMatRef::new_checked(self.n, self.n, &self.col_ptr, None, &self.row_idx)
    }

    fn upper_ref(&self) -> SymbolicSparseColMatRef<'_, usize> {
        SymbolicSparseColMatRef::new_checked(
            self.n,
            self.n,
            &self.up_col_ptr,
            None,
            &self.up_row_idx,
        )
    }

    /// The CSC arrays of the tangent (column pointers, row indices, values).
    #[cfg(test)]
    pub fn parts(&self) -> (&[usize], &[usize], &[f64]) {
        (&self.col_ptr, &self.row_idx, &self.values)
    }

    /// Drops the kept tangent and factor (the model's geometry changed; the pattern and
    /// the symbolic analysis stay).
    pub(crate) fn forget_numeric(&mut self) {
        self.saved_valid = false;
        self.factor = None;
        self.factor_key.clear();
    }

    /// Unknowns of the system.
    pub(crate) fn n(&self) -> usize {
        self.n
    }

    /// Non-zeros of the tangent.
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// The Cholesky factorization's ordering, stored entries of L and flops per numeric
    /// factorization (`None` where the model is solved by LU).
    pub fn factor_info(&self) -> Option<(&'static str, usize, f64)> {
        self.chol
            .as_ref()
            .map(|c| (c.ordering, c.symbolic.len_val(), c.flops))
    }

    /// Flops of one numeric factorization done by one thread: the top and the larger bin
    /// of the two-thread schedule ([`TreeLlt`]), or all of them where it runs on one.
    pub fn factor_flops_per_thread(&self) -> Option<f64> {
        self.chol.as_ref().map(|c| {
            c.tree.as_ref().map_or(c.flops, |t| {
                t.parallel_flops() * c.flops / t.flops_split().0
            })
        })
    }

    /// Assembles the residual `r` (length n_u) and, if `tangent`, the matrix values.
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
        if let Some(colors) = &self.colors {
            ok = assemble_colored(
                model,
                s,
                colors,
                &self.elem_map,
                r,
                &mut self.values,
                tangent,
            );
        }
        let ne = if self.colors.is_some() { 0 } else { ne };
        let chunk = ELEMENT_CHUNK.min(ne);
        let mut fbuf: Vec<Vec<f64>> = vec![vec![0.0; nd]; chunk];
        let mut kbuf: Vec<Vec<f64>> = if tangent {
            vec![vec![0.0; nd * nd]; chunk]
        } else {
            vec![Vec::new(); chunk]
        };
        let mut start = 0;
        while start < ne {
            let end = (start + ELEMENT_CHUNK).min(ne);
            let m = end - start;
            let oks: Vec<bool> = fbuf[..m]
                .par_iter_mut()
                .zip(kbuf[..m].par_iter_mut())
                .enumerate()
                .map_init(
                    || Vec::with_capacity(npe),
                    |ue, (i, (f, k))| {
                        let e = start + i;
                        ue.clear();
                        ue.extend(model.mesh.elements[e].iter().map(|&nn| s.u[nn]));
                        let kk = if tangent {
                            Some(k.as_mut_slice())
                        } else {
                            None
                        };
                        element_force_tangent(&model.mat, npe, &model.geo[e], ue, f, kk)
                    },
                )
                .collect();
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
        ok && r.iter().all(|v| v.is_finite())
            && (!tangent || self.values.iter().all(|v| v.is_finite()))
    }

    /// Solves `K x = rhs` in place with the current tangent: Cholesky of the symmetrized
    /// tangent, or LU of the full one if Cholesky fails.
    pub fn solve(&mut self, rhs: &mut [f64]) -> Result<(), String> {
        self.solve_shifted(rhs, None)
    }

    /// Cholesky of the symmetrized tangent shifted by `μ · |diag|`, `K + μ D`: `Some` with
    /// the shift tried, `None` where the model does not use Cholesky. A positive definite
    /// `K + μ D` gives a descent direction of the total potential energy even where `K`
    /// itself is indefinite (Levenberg–Marquardt-like regularized Newton).
    fn try_shifted_llt(&mut self, mu: f64) -> Option<bool> {
        let plan = self.chol.as_mut()?;
        plan.load(&self.values, mu);
        Some(plan.factor(&mut self.l_values))
    }

    /// Solves the tangent system in place. With `shift = Some(μ)`, a non-positive-definite
    /// tangent is not handed to LU: the shift `μ` (dimensionless, relative to the
    /// diagonal) is raised ×10 from its given value until `K + μ D` factors by Cholesky,
    /// and the shift used is written back (0 where the plain tangent factored).
    pub fn solve_shifted(
        &mut self,
        rhs: &mut [f64],
        shift: Option<&mut f64>,
    ) -> Result<(), String> {
        let t0 = Instant::now();
        self.time.factorizations += 1;
        // the factor buffer is overwritten by the tries below
        self.factor = None;
        let has_chol = self.chol.is_some();
        let mut llt = None;
        if has_chol {
            llt = self.try_shifted_llt(0.0).filter(|ok| *ok);
        }
        if let Some(mu) = shift {
            let mut m = mu.max(1e-8);
            let plain = llt.is_some();
            if !plain && has_chol {
                self.lu_fallbacks += 1;
                self.regularized += 1;
                for _ in 0..40 {
                    llt = self.try_shifted_llt(m).filter(|ok| *ok);
                    if llt.is_some() {
                        break;
                    }
                    m *= 10.0;
                }
            }
            // no shift where the plain tangent factored or the model uses LU anyway
            *mu = if plain || !has_chol { 0.0 } else { m };
            if llt.is_none() && has_chol {
                self.time.factorization_s += t0.elapsed().as_secs_f64();
                return Err("no positive definite shift of the tangent found".into());
            }
        }
        self.factor = None;
        let res: Result<(), String> = match llt {
            Some(_) => {
                if let Some(plan) = self.chol.as_mut() {
                    plan.solve(&self.l_values, rhs);
                }
                self.factor = Some(NumericFactor::Llt);
                Ok(())
            }
            None => {
                if self.symmetric {
                    self.lu_fallbacks += 1;
                }
                if self.lu.is_none() {
                    self.lu = Some(LuPlan::new(self.full_ref())?);
                }
                // SAFETY: the full pattern was validated when the workspace was made.
                let full = unsafe {
                    SymbolicSparseColMatRef::new_unchecked(
                        self.n,
                        self.n,
                        &self.col_ptr,
                        None,
                        &self.row_idx,
                    )
                };
                let plan = self.lu.as_mut().ok_or("no symbolic LU")?;
                plan.factor(SparseColMatRef::new(full, &self.values))?;
                plan.solve(rhs);
                self.factor = Some(NumericFactor::Lu);
                Ok(())
            }
        };
        self.time.factorization_s += t0.elapsed().as_secs_f64();
        res?;
        if rhs.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err("singular tangent (non-finite solution)".into())
        }
    }
}

impl Workspace {
    /// Solves with the kept factorization (no refactorization). Returns false when there
    /// is none or the solution is not finite.
    pub(crate) fn solve_with_kept_factor(&mut self, rhs: &mut [f64]) -> bool {
        let t0 = Instant::now();
        match &self.factor {
            Some(NumericFactor::Llt) => match self.chol.as_mut() {
                Some(plan) => plan.solve(&self.l_values, rhs),
                None => return false,
            },
            Some(NumericFactor::Lu) => match self.lu.as_mut() {
                Some(plan) => plan.solve(rhs),
                None => return false,
            },
            None => return false,
        }
        self.time.factor_reuses += 1;
        self.time.factorization_s += t0.elapsed().as_secs_f64();
        rhs.iter().all(|v| v.is_finite())
    }

    /// The right-hand side part of [`Workspace::eliminate`] with the kept (pre-elimination)
    /// tangent `saved`: `Tᵀ (rhs − K t)`, zero for the dependent equations.
    fn eliminate_rhs_only(&mut self, elim: &[Eliminated], rhs: &mut [f64]) {
        let t0 = Instant::now();
        for e in elim {
            for p in self.col_ptr[e.d]..self.col_ptr[e.d + 1] {
                rhs[self.row_idx[p]] -= self.saved[p] * e.offset;
            }
        }
        for e in elim {
            for &(eq, a) in &e.others[..e.n_others] {
                rhs[eq] += a * rhs[e.d];
            }
        }
        for e in elim {
            rhs[e.d] = 0.0;
        }
        self.time.contact_s += t0.elapsed().as_secs_f64();
    }
}

/// Whether every equation belongs to exactly one node dof (no tied dofs).
fn injective_dofs(dof: &[u32], n: usize) -> bool {
    let mut seen = vec![false; n];
    dof.iter()
        .filter(|&&e| e != FIXED)
        .all(|&e| (e as usize) < n && !std::mem::replace(&mut seen[e as usize], true))
}

/// Greedy colouring of the elements: no two elements of one colour share a node (a
/// structured hexahedral mesh takes 4–8 colours).
fn color_elements(elements: &[Vec<usize>], n_nodes: usize) -> Vec<Vec<usize>> {
    let mut node_colors = vec![0u128; n_nodes];
    let mut colors: Vec<Vec<usize>> = Vec::new();
    for (e, conn) in elements.iter().enumerate() {
        let used = conn.iter().fold(0u128, |m, &n| m | node_colors[n]);
        let c = used.trailing_ones() as usize;
        if c >= 128 {
            // cannot happen for hexahedra (at most 26 neighbours); one colour per element
            colors.push(vec![e]);
            continue;
        }
        for &n in conn {
            node_colors[n] |= 1 << c;
        }
        if colors.len() <= c {
            colors.resize(c + 1, Vec::new());
        }
        colors[c].push(e);
    }
    colors
}

/// Element forces (and tangents) computed and added to `r` and `values` in parallel,
/// colour by colour. The elements of one colour share no node and the dof map is
/// injective, so the equations and the matrix positions (rows of the element's own
/// nodes) that two elements of one colour touch are distinct: no two threads write the
/// same entry. Each element's 81×81 block is scattered while it is still in cache.
fn assemble_colored(
    model: &Model,
    s: &State,
    colors: &[Vec<usize>],
    elem_map: &[Vec<u32>],
    r: &mut [f64],
    values: &mut [f64],
    tangent: bool,
) -> bool {
    let npe = model.rule.npe;
    let nd = 3 * npe;
    let rw = DisjointSlice::new(r);
    let vw = DisjointSlice::new(values);
    let (rw, vw) = (&rw, &vw);
    let run = |elems: &[usize]| -> bool {
        let mut f = vec![0.0; nd];
        let mut k = vec![0.0; if tangent { nd * nd } else { 0 }];
        let mut ue = Vec::with_capacity(npe);
        let mut ok = true;
        for &e in elems {
            let conn = &model.mesh.elements[e];
            ue.clear();
            ue.extend(conn.iter().map(|&nn| s.u[nn]));
            let kk = if tangent {
                Some(k.as_mut_slice())
            } else {
                None
            };
            ok &= element_force_tangent(&model.mat, npe, &model.geo[e], &ue, &mut f, kk);
            for (a, &node) in conn.iter().enumerate() {
                for c in 0..3 {
                    let eq = model.dof[3 * node + c];
                    if eq != FIXED {
                        // SAFETY: equation of this element's own node (see above).
                        unsafe { rw.add(eq as usize, f[3 * a + c]) };
                    }
                }
            }
            if tangent {
                for (p, &pos) in elem_map[e].iter().enumerate() {
                    if pos != FIXED {
                        // SAFETY: a row of this element's own node (see above).
                        unsafe { vw.add(pos as usize, k[p]) };
                    }
                }
            }
        }
        ok
    };
    let mut ok = true;
    for elems in colors {
        // the two halves of a colour on the caller and the helper thread (duo: a rayon
        // join from outside the pool waits for sleeping workers, docs/mechanics.md)
        let (lo, hi) = elems.split_at(elems.len() / 2);
        let (a, b) = if hi.len() >= 2 {
            super::duo::join(|| run(hi), || run(lo))
        } else {
            (run(elems), true)
        };
        ok &= a && b;
    }
    ok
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
    /// The last iteration's tangent was not positive definite (it needed a shift).
    pub indefinite: bool,
}

/// One active contact node, as eliminated from Newton's system.
#[derive(Debug, Clone, Copy)]
struct Eliminated {
    node_slot: usize,
    /// Dependent equation and the node's other free equations with their coefficients.
    d: usize,
    others: [(usize, f64); 2],
    n_others: usize,
    /// Offset of the dependent increment: −g / n_d.
    offset: f64,
}

impl Workspace {
    /// Adds the contact Hessian `−λ (I − n nᵀ)/|x − c|` of the active nodes to the tangent,
    /// then eliminates their constraints: tangent `Tᵀ K T`, right-hand side
    /// `Tᵀ (rhs − K t)`, identity rows for the dependent equations.
    // Index loops over the node's coupled components read clearer than iterators here.
    #[allow(clippy::needless_range_loop)]
    fn eliminate(&mut self, model: &Model, s: &State, elim: &[Eliminated], rhs: &mut [f64]) {
        let t0 = Instant::now();
        let Some(ct) = &model.contact else { return };
        for e in elim {
            let node = ct.nodes[e.node_slot];
            let ev = ct.evaluate(model.position(s, node));
            let lam = s.lam[e.node_slot];
            let slots = &self.contact_map[e.node_slot];
            for i in 0..3 {
                for k in 0..3 {
                    let p = slots[i][k];
                    if p != FIXED {
                        self.values[p as usize] -= lam * ev.curvature[i][k];
                    }
                }
            }
        }
        // rhs − K t (original columns d)
        for e in elim {
            for p in self.col_ptr[e.d]..self.col_ptr[e.d + 1] {
                rhs[self.row_idx[p]] -= self.values[p] * e.offset;
            }
        }
        // column operations: K T
        for e in elim {
            let (pd, len) = (self.col_ptr[e.d], self.col_ptr[e.d + 1] - self.col_ptr[e.d]);
            for &(eq, a) in &e.others[..e.n_others] {
                let pe = self.col_ptr[eq];
                for k in 0..len {
                    self.values[pe + k] += a * self.values[pd + k];
                }
            }
        }
        // row operations: Tᵀ (K T), and Tᵀ on the right-hand side
        for e in elim {
            let (pd, len) = (self.col_ptr[e.d], self.col_ptr[e.d + 1] - self.col_ptr[e.d]);
            for &(eq, a) in &e.others[..e.n_others] {
                let pe = self.col_ptr[eq];
                for k in 0..len {
                    let (td, te) = (self.transpose[pd + k], self.transpose[pe + k]);
                    self.values[te] += a * self.values[td];
                }
                rhs[eq] += a * rhs[e.d];
            }
        }
        // identity rows and columns for the dependent equations
        for e in elim {
            for p in self.col_ptr[e.d]..self.col_ptr[e.d + 1] {
                let t = self.transpose[p];
                self.values[p] = 0.0;
                self.values[t] = 0.0;
                if self.row_idx[p] == e.d {
                    self.values[p] = 1.0;
                }
            }
            rhs[e.d] = 0.0;
        }
        self.time.contact_s += t0.elapsed().as_secs_f64();
    }
}

/// Active-set bookkeeping for the state `s` with residual `r` (no contact forces):
/// updates λ of active nodes, returns the eliminated constraints, the equilibrium
/// residual with the contact forces applied (`r − Σ λ n`, dependent rows zeroed), the
/// largest violation of the contact conditions (µm), and whether the set changed.
fn contact_step(
    model: &Model,
    s: &mut State,
    r: &[f64],
    update_set: bool,
    gap_tol: f64,
    force_tol: f64,
) -> (Vec<Eliminated>, Vec<f64>, f64, bool) {
    let mut rc = r.to_vec();
    let mut elim = Vec::new();
    let mut violation: f64 = 0.0;
    let mut changed = false;
    let Some(ct) = &model.contact else {
        return (elim, rc, 0.0, false);
    };
    for (l, &node) in ct.nodes.iter().enumerate() {
        let ev = ct.evaluate(model.position(s, node));
        let n = ev.normal;
        // dependent component: the free one with the largest |n_c|
        let mut d = None;
        for c in 0..3 {
            let eq = model.dof[3 * node + c];
            if eq != FIXED && d.is_none_or(|(_, best): (usize, usize)| n[c].abs() > n[best].abs()) {
                d = Some((eq as usize, c));
            }
        }
        let Some((d_eq, dc)) = d else { continue };
        if n[dc].abs() < 1e-3 {
            continue;
        }
        let lam = r[d_eq] / n[dc];
        if update_set {
            if s.active[l] && lam < -10.0 * force_tol {
                s.active[l] = false;
                changed = true;
            } else if !s.active[l] && ev.gap_um < -gap_tol {
                s.active[l] = true;
                changed = true;
            }
        }
        if !s.active[l] {
            s.lam[l] = 0.0;
            violation = violation.max(-ev.gap_um);
            continue;
        }
        s.lam[l] = lam;
        violation = violation.max(ev.gap_um.abs());
        let mut others = [(0usize, 0.0f64); 2];
        let mut k = 0;
        for c in 0..3 {
            let eq = model.dof[3 * node + c];
            if eq == FIXED {
                continue;
            }
            rc[eq as usize] -= lam * n[c];
            if c != dc {
                others[k] = (eq as usize, -n[c] / n[dc]);
                k += 1;
            }
        }
        rc[d_eq] = 0.0;
        elim.push(Eliminated {
            node_slot: l,
            d: d_eq,
            others,
            n_others: k,
            offset: -ev.gap_um / n[dc],
        });
    }
    (elim, rc, violation, changed)
}

/// Newton with backtracking line search at fixed load, with the contact active set
/// updated every iteration, from `s` (updated in place).
pub(crate) fn newton(
    model: &Model,
    ws: &mut Workspace,
    s: &mut State,
    params: &NewtonParams,
    progress: &mut dyn FnMut(usize, f64) -> Control,
) -> NewtonOutcome {
    newton_on_worker(model, ws, s, params, progress)
}

fn newton_on_worker(
    model: &Model,
    ws: &mut Workspace,
    s: &mut State,
    params: &NewtonParams,
    progress: &mut dyn FnMut(usize, f64) -> Control,
) -> NewtonOutcome {
    let n = model.n_u;
    let mut r = vec![0.0; n];
    let mut dx = vec![0.0; n];
    let ftol = params.force_tol * model.force_scale_un;
    let utol = params.disp_tol * model.length_scale_um;
    let norm = |r: &[f64]| r.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let l2 = |r: &[f64]| r.iter().map(|v| v * v).sum::<f64>().sqrt();
    let mut out = NewtonOutcome {
        iterations: 0,
        residual_un: f64::INFINITY,
        converged: false,
        non_finite: false,
        stopped: false,
        indefinite: false,
    };
    // Shift to try first where the tangent is indefinite, and the one of the kept factor.
    let mut mu_next = 0.0f64;
    let mut kept_shift = 0.0f64;
    let mut last_step = f64::INFINITY;
    let mut trial = vec![0.0; n];
    let mut prev_res = f64::INFINITY;
    let mut refresh = !(params.reuse_tangent && ws.saved_valid);
    // The residual at the current state is already in `r` when the line search accepted
    // its last trial.
    let mut r_ready = false;
    // Past an indefinite tangent the energy descent slides the wall to the next stable
    // equilibrium in many short steps: it gets the larger budget.
    let mut max_iters = params.max_iters;
    for it in 0.. {
        // Residual first; the tangent (30× the cost) only once the state is known not to
        // have converged.
        if !r_ready && !ws.assemble(model, s, &mut r, false) {
            out.non_finite = true;
            return out;
        }
        r_ready = false;
        // After 10 iterations the active set is updated only every 4th iteration, so a
        // node hovering at the contact edge cannot make the set cycle.
        let update = it < 10 || it % 4 == 0;
        let active_before = (it == 0).then(|| s.active.clone());
        let (mut elim, mut rc, mut violation, changed) =
            contact_step(model, s, &r, update, utol, ftol);
        // The first iteration of a new load (the bead moved) keeps the active set of the
        // kept factorization where the set would change: that step costs two triangular
        // solves instead of a factorization, and the set is updated from the next
        // iteration on (measured: 64 → 54 factorizations on `fast`, 67 → 58 on
        // `standard`, the same iterations; docs/mechanics.md). Such a state is not
        // converged (its active set is about to change).
        let mut set_kept = false;
        if let Some(before) = active_before
            && changed
            && params.reuse_tangent
            && ws.factor.is_some()
            && !refresh
        {
            s.active = before;
            (elim, rc, violation, _) = contact_step(model, s, &r, false, utol, ftol);
            set_kept = true;
        }
        let ru = norm(&rc);
        out.residual_un = ru;
        out.iterations = it;
        if progress(it, ru) == Control::Stop {
            out.stopped = true;
            return out;
        }
        let quiet = violation <= utol && !changed && update && !set_kept;
        if quiet && ru <= ftol && ((it > 0 && last_step <= utol) || ru <= 1e-3 * ftol) {
            out.converged = true;
            return out;
        }
        if it == max_iters {
            break;
        }
        if refresh {
            if !ws.assemble(model, s, &mut r, true) {
                out.non_finite = true;
                return out;
            }
            ws.saved.clone_from(&ws.values);
            ws.saved_valid = true;
            ws.factor = None;
            ws.time.tangents += 1;
        } else {
            ws.time.reuses += 1;
        }
        // right-hand side: −r with the contact forces of the active nodes
        for (d, v) in dx.iter_mut().zip(&r) {
            *d = -v;
        }
        if let Some(ct) = &model.contact {
            for e in &elim {
                let node = ct.nodes[e.node_slot];
                let ev = ct.evaluate(model.position(s, node));
                for c in 0..3 {
                    let eq = model.dof[3 * node + c];
                    if eq != FIXED {
                        dx[eq as usize] += s.lam[e.node_slot] * ev.normal[c];
                    }
                }
            }
        }
        // Modified Newton: with the tangent kept and the same contact pattern, the last
        // numeric factorization is reused (only the right-hand side is transformed).
        let key: Vec<(usize, usize)> = elim.iter().map(|e| (e.node_slot, e.d)).collect();
        let kept = !refresh && ws.factor.is_some() && key == ws.factor_key;
        if kept {
            ws.eliminate_rhs_only(&elim, &mut dx);
            if !ws.solve_with_kept_factor(&mut dx) {
                out.non_finite = true;
                return out;
            }
        } else {
            if !refresh {
                ws.values.copy_from_slice(&ws.saved);
            }
            ws.eliminate(model, s, &elim, &mut dx);
            let solved = if params.regularize {
                let mut m = mu_next;
                let r = ws.solve_shifted(&mut dx, Some(&mut m));
                kept_shift = m;
                r
            } else {
                ws.solve(&mut dx)
            };
            if solved.is_err() {
                out.non_finite = true;
                return out;
            }
            ws.factor_key = key;
        }
        let shift = kept_shift;
        out.indefinite = shift > 0.0;
        if out.indefinite {
            max_iters = max_iters.max(params.max_iters_indefinite);
        }
        for e in &elim {
            let mut v = e.offset;
            for &(eq, a) in &e.others[..e.n_others] {
                v += a * dx[eq];
            }
            dx[e.d] = v;
        }
        // Limit the largest nodal move to half the wall thickness per iteration (keeps a
        // contact step that starts far from equilibrium from diverging).
        let biggest = norm(&dx);
        let cap = 0.5 * model.length_scale_um;
        let scale = if biggest > cap { cap / biggest } else { 1.0 };
        let base = s.u.clone();
        let saved_lam = s.lam.clone();
        let f0 = l2(&rc);
        // Slope of the total potential energy (with the contact constraints) along the
        // step: the reduced residual `rc` is its gradient, so `s0 < 0` on a descent step.
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        let s0 = dot(&dx, &rc);
        let energy_merit = shift > 0.0 && s0 < 0.0;
        let mut alpha = scale;
        let mut first_try = true;
        let tries = if params.line_search { 8 } else { 1 };
        for _ in 0..tries {
            apply(model, &base, &dx, alpha, s);
            if tries == 1 {
                break;
            }
            if ws.assemble(model, s, &mut trial, false) {
                let (_, rt, _, _) = contact_step(model, s, &trial, false, utol, ftol);
                // Energy change by the trapezoid rule on the slope (exact for a quadratic
                // energy): α (s0 + s(α)) / 2 ≤ 1e-4 α s0.
                let energy_ok = energy_merit && dot(&dx, &rt) <= -(1.0 - 2e-4) * s0;
                if l2(&rt) <= (1.0 - 1e-4 * alpha) * f0 || f0 < ftol || energy_ok {
                    std::mem::swap(&mut r, &mut trial);
                    r_ready = true;
                    break;
                }
            }
            alpha *= 0.5;
            first_try = false;
        }
        // Levenberg–Marquardt-like adaptation: a full step accepted lowers the next shift,
        // a cut step raises it.
        if shift > 0.0 {
            mu_next = if first_try { 0.1 * shift } else { 10.0 * shift };
        }
        s.lam = saved_lam;
        last_step = norm(&dx) * alpha;
        // Refresh the tangent for the next iteration unless convergence is fast.
        refresh = !params.reuse_tangent || ru > 0.25 * prev_res || it % 6 == 5;
        prev_res = ru;
    }
    out
}

fn apply(model: &Model, base: &[[f64; 3]], dx: &[f64], alpha: f64, s: &mut State) {
    for (node, (u, b)) in s.u.iter_mut().zip(base).enumerate() {
        for (c, (uc, bc)) in u.iter_mut().zip(b).enumerate() {
            let eq = model.dof[3 * node + c];
            *uc = bc
                + if eq != FIXED {
                    alpha * dx[eq as usize]
                } else {
                    0.0
                };
        }
    }
}
