//! The tangent's sparsity pattern, built once per mesh: CSC arrays of the full matrix,
//! the transposed position of every entry, the upper triangle (for the orderings), the
//! scatter maps of elements, pressure faces and contact nodes, and the element colouring
//! of the parallel assembly.

use rayon::prelude::*;

use faer::sparse::SymbolicSparseColMatRef;

use super::SolveError;
use super::model::{FIXED, Model};

/// Sparsity pattern and scatter maps of one model's tangent.
pub(super) struct Pattern {
    /// Unknowns (equations).
    pub n: usize,
    /// CSC column pointers of the full tangent.
    pub col_ptr: Vec<usize>,
    /// CSC row indices of the full tangent (sorted within each column).
    pub row_idx: Vec<usize>,
    /// Position of the transposed entry of each entry.
    pub transpose: Vec<usize>,
    /// Upper triangle pattern (CSC arrays), for the orderings.
    pub up_col_ptr: Vec<usize>,
    pub up_row_idx: Vec<usize>,
    /// Per element: the position in the values of each entry of its `3·npe`-square block
    /// (row-major), `FIXED` where a dof is fixed.
    pub elem_map: Vec<Vec<u32>>,
    /// Elements grouped so that no two of a group share a node (`None` where dofs are
    /// tied, as in the ring slice): each group is assembled in parallel straight into
    /// the matrix ([`super::assemble`]).
    pub colors: Option<Vec<Vec<usize>>>,
    /// Per load, per face: the positions of its block, as `elem_map`.
    pub face_map: Vec<Vec<Vec<u32>>>,
    /// Per contact node: positions of its 3×3 diagonal block (FIXED where a dof is fixed).
    pub contact_map: Vec<[[u32; 3]; 3]>,
}

impl Pattern {
    /// Where column `c` starts in `row_idx` (and the values), and how many entries it has.
    #[inline]
    pub fn column_span(&self, c: usize) -> (usize, usize) {
        (self.col_ptr[c], self.col_ptr[c + 1] - self.col_ptr[c])
    }

    /// The pattern of `model`'s tangent: every pair of equations of nodes that share an
    /// element. Fails where the pattern is not structurally symmetric (a dof map that
    /// ties equations inconsistently).
    pub fn new(model: &Model) -> Result<Pattern, SolveError> {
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
        Ok(Pattern {
            n,
            col_ptr,
            row_idx,
            transpose,
            up_col_ptr,
            up_row_idx,
            colors: injective_dofs(&model.dof, n).then(|| color_elements(&mesh.elements, nn)),
            elem_map,
            face_map,
            contact_map,
        })
    }

    /// The full pattern, as faer reads it.
    pub fn full_ref(&self) -> SymbolicSparseColMatRef<'_, usize> {
        SymbolicSparseColMatRef::new_checked(self.n, self.n, &self.col_ptr, None, &self.row_idx)
    }

    /// The upper triangle, as faer's symbolic Cholesky reads it.
    pub fn upper_ref(&self) -> SymbolicSparseColMatRef<'_, usize> {
        SymbolicSparseColMatRef::new_checked(
            self.n,
            self.n,
            &self.up_col_ptr,
            None,
            &self.up_row_idx,
        )
    }

    /// Stored entries of the full tangent.
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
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

#[cfg(test)]
mod tests {
    use super::super::testing::tube;
    use super::*;

    #[test]
    fn transpose_positions_swap_row_and_column() {
        let m = tube(2, 0.0, false);
        let p = Pattern::new(&m).expect("pattern");
        let col_of = |q: usize| p.col_ptr.partition_point(|&c| c <= q) - 1;
        for q in 0..p.nnz() {
            let t = p.transpose[q];
            assert_eq!(p.transpose[t], q);
            assert_eq!(p.row_idx[t], col_of(q));
            assert_eq!(col_of(t), p.row_idx[q]);
        }
        // the upper triangle holds the diagonal and half the rest
        assert_eq!(p.up_row_idx.len(), (p.nnz() + p.n) / 2);
    }

    /// Every entry of an element's block points at (its row's equation, its column's).
    #[test]
    fn element_maps_point_at_their_equations() {
        let m = tube(2, 0.0, false);
        let p = Pattern::new(&m).expect("pattern");
        let col_of = |q: usize| p.col_ptr.partition_point(|&c| c <= q) - 1;
        for (conn, map) in m.mesh.elements.iter().zip(&p.elem_map) {
            let nd = 3 * conn.len();
            for a in 0..nd {
                for b in 0..nd {
                    let (ea, eb) = (
                        m.dof[3 * conn[a / 3] + a % 3],
                        m.dof[3 * conn[b / 3] + b % 3],
                    );
                    let pos = map[a * nd + b];
                    if ea == FIXED || eb == FIXED {
                        assert_eq!(pos, FIXED);
                    } else {
                        assert_eq!(p.row_idx[pos as usize], ea as usize);
                        assert_eq!(col_of(pos as usize), eb as usize);
                    }
                }
            }
        }
    }

    #[test]
    fn colours_partition_elements_without_shared_nodes() {
        let m = tube(2, 0.0, false);
        let p = Pattern::new(&m).expect("pattern");
        let colors = p.colors.as_ref().expect("untied dofs are coloured");
        let mut count = vec![0; m.mesh.elements.len()];
        for c in colors {
            let mut used = vec![false; m.mesh.n_nodes()];
            for &e in c {
                count[e] += 1;
                for &n in &m.mesh.elements[e] {
                    assert!(!std::mem::replace(&mut used[n], true), "node {n} twice");
                }
            }
        }
        assert!(count.iter().all(|&c| c == 1));
        // 2 × 2 × 1 elements that all share the middle edge: four colours
        assert_eq!(colors.len(), 4);
        // tied dofs: no colouring (two elements far apart share the tied equation)
        let t = tube(2, 0.0, true);
        assert!(Pattern::new(&t).expect("pattern").colors.is_none());
        assert!(!injective_dofs(&t.dof, t.n_u));
        assert!(injective_dofs(&m.dof, m.n_u));
    }
}
