//! The discrete problem Newton solves: mesh, material, dof map, loads, the optional bead
//! ([`Model`]), and the state it updates ([`State`]).

use super::super::contact::SphereContact;
use super::super::element::{ElementGeometry, HexRule, Svk};
use super::super::mesh::SectorMesh;
use super::SolveError;

/// Marks a fixed degree of freedom in a dof map.
pub(crate) const FIXED: u32 = u32::MAX;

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
    /// How the Cholesky factorization runs (from [`super::NewtonParams`]).
    pub factorization: super::newton::Factorization,
    /// faer's LU variant (from [`super::NewtonParams`]).
    pub lu_variant: super::newton::LuVariant,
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
            factorization: super::newton::Factorization::Auto,
            lu_variant: super::newton::LuVariant::Auto,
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

/// The cross product `a × b`.
pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[cfg(test)]
mod tests {
    use super::super::testing::tube;
    use super::*;

    /// The linear test tube has 2 × 3 × 3 nodes; three symmetry planes fix one
    /// component of 6 nodes each.
    #[test]
    fn dofs_are_numbered_once_and_tied_dofs_share_one_equation() {
        let m = tube(1, 0.0, false);
        assert_eq!(m.mesh.n_nodes(), 18);
        assert_eq!(m.dof.iter().filter(|&&e| e == FIXED).count(), 18);
        assert_eq!(m.n_u, 54 - 18);
        let mut seen = vec![0; m.n_u];
        for &e in m.dof.iter().filter(|&&e| e != FIXED) {
            seen[e as usize] += 1;
        }
        assert!(seen.iter().all(|&c| c == 1));
        // the far end's 6 axial dofs become one equation
        let t = tube(1, 0.0, true);
        assert_eq!(t.n_u, 54 - 18 - 5);
        let mut seen = vec![0; t.n_u];
        for &e in t.dof.iter().filter(|&&e| e != FIXED) {
            seen[e as usize] += 1;
        }
        assert_eq!(seen.iter().filter(|&&c| c == 6).count(), 1);
        assert_eq!(seen.iter().filter(|&&c| c == 1).count(), t.n_u - 1);
    }

    #[test]
    fn position_adds_the_displacement() {
        let m = tube(1, 0.0, false);
        let mut s = m.zero_state();
        s.u[3] = [0.5, -0.25, 1.0];
        let x = m.mesh.coords[3];
        assert_eq!(m.position(&s, 3), [x[0] + 0.5, x[1] - 0.25, x[2] + 1.0]);
    }

    #[test]
    fn cross_is_the_right_handed_product() {
        assert_eq!(cross([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]), [0.0, 0.0, 1.0]);
        let (a, b) = ([1.0, 2.0, 3.0], [-2.0, 0.5, 4.0]);
        let c = cross(a, b);
        let dot = |u: [f64; 3], v: [f64; 3]| u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
        assert_eq!(dot(a, c), 0.0);
        assert_eq!(dot(b, c), 0.0);
        // |a × b|² = |a|²|b|² − (a·b)²
        assert!((dot(c, c) - (dot(a, a) * dot(b, b) - dot(a, b).powi(2))).abs() < 1e-12);
    }
}
