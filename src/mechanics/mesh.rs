//! Structured meshes of a cylinder sector: radial × angular × axial, tensor-product
//! Lagrange hexahedra of order 1 (HEX8) or 2 (HEX27), graded toward the bead.
//!
//! Frame (as in `library.rs`): axis ê_y, the bead above the top generatrix on ê_z,
//! angle φ from the top generatrix toward +x, so a point at radius r is
//! `(r sin φ, y, r cos φ)`. Nodes sit exactly on the cylinder (isoparametric geometry).

/// Element boundaries from `0` to `end`: a uniform zone of size `h0` up to `fine_end`,
/// then sizes growing by `growth` per element, capped at `h_max`, the last one adjusted so
/// the boundaries end exactly at `end`.
pub fn graded_edges(end: f64, h0: f64, fine_end: f64, growth: f64, h_max: f64) -> Vec<f64> {
    let mut edges = vec![0.0];
    let mut x = 0.0;
    let mut h = h0;
    while x < end - 1e-9 {
        if x >= fine_end {
            h = (h * growth).min(h_max);
        }
        let mut next = x + h;
        // Avoid a sliver at the end: merge into the last element when short.
        if next > end - 0.3 * h {
            next = end;
        }
        edges.push(next);
        x = next;
    }
    edges
}

/// A structured mesh of a cylinder sector.
#[derive(Debug, Clone)]
pub struct SectorMesh {
    /// Element order: 1 (HEX8) or 2 (HEX27).
    pub order: usize,
    /// Node counts along r, φ, y.
    pub n_r: usize,
    /// Node count along φ.
    pub n_phi: usize,
    /// Node count along y.
    pub n_y: usize,
    /// Radial node coordinates (stress-free), µm.
    pub r_nodes: Vec<f64>,
    /// Angular node coordinates, rad.
    pub phi_nodes: Vec<f64>,
    /// Axial node coordinates (stress-free), µm.
    pub y_nodes: Vec<f64>,
    /// Reference (stress-free) coordinates of the nodes, µm.
    pub coords: Vec<[f64; 3]>,
    /// Element connectivity, `npe` node indices per element.
    pub elements: Vec<Vec<usize>>,
    /// Element counts along r, φ, y.
    pub n_elem: [usize; 3],
}

impl SectorMesh {
    /// Builds the mesh from element boundaries along r, φ and y.
    pub fn new(order: usize, r_edges: &[f64], phi_edges: &[f64], y_edges: &[f64]) -> SectorMesh {
        let refine = |e: &[f64]| -> Vec<f64> {
            let mut v = Vec::new();
            for w in e.windows(2) {
                for k in 0..order {
                    v.push(w[0] + (w[1] - w[0]) * k as f64 / order as f64);
                }
            }
            if let Some(last) = e.last() {
                v.push(*last);
            }
            v
        };
        let r_nodes = refine(r_edges);
        let phi_nodes = refine(phi_edges);
        let y_nodes = refine(y_edges);
        let (n_r, n_phi, n_y) = (r_nodes.len(), phi_nodes.len(), y_nodes.len());
        let mut coords = Vec::with_capacity(n_r * n_phi * n_y);
        for &y in &y_nodes {
            for &p in &phi_nodes {
                for &r in &r_nodes {
                    coords.push([r * p.sin(), y, r * p.cos()]);
                }
            }
        }
        let ne = [r_edges.len() - 1, phi_edges.len() - 1, y_edges.len() - 1];
        let mut elements = Vec::with_capacity(ne[0] * ne[1] * ne[2]);
        let o = order;
        for ey in 0..ne[2] {
            for ep in 0..ne[1] {
                for er in 0..ne[0] {
                    let mut conn = Vec::with_capacity((o + 1).pow(3));
                    for c in 0..=o {
                        for b in 0..=o {
                            for a in 0..=o {
                                conn.push(((ey * o + c) * n_phi + ep * o + b) * n_r + er * o + a);
                            }
                        }
                    }
                    elements.push(conn);
                }
            }
        }
        SectorMesh {
            order,
            n_r,
            n_phi,
            n_y,
            r_nodes,
            phi_nodes,
            y_nodes,
            coords,
            elements,
            n_elem: ne,
        }
    }

    /// Node index of grid position (radial, angular, axial).
    pub fn node(&self, ir: usize, ip: usize, iy: usize) -> usize {
        (iy * self.n_phi + ip) * self.n_r + ir
    }

    /// Number of nodes.
    pub fn n_nodes(&self) -> usize {
        self.coords.len()
    }

    /// Faces on the inner (`outer = false`) or outer cylindrical surface: node lists in
    /// quad order (along φ fastest, then y), oriented so that `x_s × x_t` points outward
    /// (radially out of the shell's axis).
    pub fn radial_faces(&self, outer: bool) -> Vec<Vec<usize>> {
        let o = self.order;
        let ir = if outer { self.n_r - 1 } else { 0 };
        let mut faces = Vec::new();
        for ey in 0..self.n_elem[2] {
            for ep in 0..self.n_elem[1] {
                let mut f = Vec::with_capacity((o + 1) * (o + 1));
                for c in 0..=o {
                    for b in 0..=o {
                        f.push(self.node(ir, ep * o + b, ey * o + c));
                    }
                }
                faces.push(f);
            }
        }
        faces
    }

    /// Faces of the end cross-section at the last axial node (y = y_max), for end loads.
    pub fn end_faces(&self) -> Vec<Vec<usize>> {
        let o = self.order;
        let iy = self.n_y - 1;
        let mut faces = Vec::new();
        for ep in 0..self.n_elem[1] {
            for er in 0..self.n_elem[0] {
                let mut f = Vec::new();
                for b in 0..=o {
                    for a in 0..=o {
                        f.push(self.node(er * o + a, ep * o + b, iy));
                    }
                }
                faces.push(f);
            }
        }
        faces
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn graded_edges_cover_the_range() {
        let e = graded_edges(500.0, 1.0, 8.0, 1.3, 40.0);
        assert_eq!(e[0], 0.0);
        assert_eq!(*e.last().unwrap(), 500.0);
        assert!(e.windows(2).all(|w| w[1] > w[0]));
        assert!((e[1] - 1.0).abs() < 1e-12);
        assert!(e.windows(2).all(|w| w[1] - w[0] <= 40.0 * 1.3 + 1e-9));
    }

    #[test]
    fn nodes_lie_on_the_cylinder() {
        let m = SectorMesh::new(2, &[24.0, 25.0], &[0.0, 0.5, 1.0], &[0.0, 2.0, 5.0]);
        assert_eq!(m.n_r, 3);
        assert_eq!(m.n_phi, 5);
        assert_eq!(m.n_y, 5);
        assert_eq!(m.elements.len(), 4);
        for (k, x) in m.coords.iter().enumerate() {
            let r = (x[0] * x[0] + x[2] * x[2]).sqrt();
            let ir = k % m.n_r;
            assert!((r - m.r_nodes[ir]).abs() < 1e-12);
        }
    }
}
