//! Rigid frictionless sphere contact, node to rigid surface, with an exact active set.
//!
//! Gap `g(x) = |x − c| − R_b`, bead normal `n = (x − c)/|x − c|`. For an active node the
//! linearized constraint `n·Δx = −g` is eliminated from Newton's system: the free
//! component with the largest |n_c| becomes dependent on the node's other components,
//! `Δx = T Δx̃ + t`, and the tangent becomes `Tᵀ K T` (computed in place on the assembled
//! matrix, since T only mixes the components of one node, whose rows and columns share
//! the same pattern). The contact force is the node's reaction, `λ = r_d / n_d`
//! (residual of the dependent equation); its Hessian term `−λ (I − n nᵀ)/|x − c|` is
//! added to the tangent. Each iteration, inactive nodes that penetrate become active and
//! active nodes pulled by the bead (λ < 0) are released. At convergence there is no
//! penetration and no tension, to the solver's tolerances.
//!
//! Why this and not the alternatives, by measurement: Lagrange multipliers as unknowns
//! (tried first, with a semi-smooth Newton on the complementarity function) make the
//! system indefinite, so it needs LU; on the `fast` mesh faer's sparse LU took 0.34 s per
//! factorization against 0.026 s for Cholesky of the tangent without multiplier rows
//! (13×). A stiff penalty (tried second, with augmented-Lagrangian updates) keeps the
//! system positive definite but made the active set chatter (nodes entering and leaving
//! contact with large force swings) and needed many more iterations. The elimination
//! keeps the tangent symmetric positive definite and the contact exact.

/// The bead and the nodes it may touch.
#[derive(Debug, Clone)]
pub(crate) struct SphereContact {
    /// Candidate nodes (outer surface, near the bead's axis).
    pub nodes: Vec<usize>,
    /// Bead radius, µm.
    pub radius_um: f64,
    /// Current centre of the bead, µm.
    pub centre: [f64; 3],
}

/// Gap and normal of one node.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ContactEval {
    /// Outward normal of the bead in the node's direction.
    pub normal: [f64; 3],
    /// `(I − n nᵀ)/|x − c|`: derivative of the normal (Hessian of the gap).
    pub curvature: [[f64; 3]; 3],
    /// Gap, µm (negative: penetration).
    pub gap_um: f64,
}

impl SphereContact {
    pub fn evaluate(&self, x: [f64; 3]) -> ContactEval {
        let d = [
            x[0] - self.centre[0],
            x[1] - self.centre[1],
            x[2] - self.centre[2],
        ];
        let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-12);
        let n = [d[0] / dist, d[1] / dist, d[2] / dist];
        let mut curv = [[0.0; 3]; 3];
        for (i, row) in curv.iter_mut().enumerate() {
            for (k, v) in row.iter_mut().enumerate() {
                *v = ((i == k) as u8 as f64 - n[i] * n[k]) / dist;
            }
        }
        ContactEval {
            normal: n,
            curvature: curv,
            gap_um: dist - self.radius_um,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gap_and_its_derivatives_match_finite_differences() {
        let ct = SphereContact {
            nodes: vec![0],
            radius_um: 10.0,
            centre: [0.0, 0.0, 35.0],
        };
        let x = [0.5, 0.3, 25.2];
        let e = ct.evaluate(x);
        let gap = (0.25f64 + 0.09 + 9.8 * 9.8).sqrt() - 10.0;
        assert!((e.gap_um - gap).abs() < 1e-12 && gap < 0.0);
        let h = 1e-7;
        for i in 0..3 {
            let mut xp = x;
            xp[i] += h;
            let mut xm = x;
            xm[i] -= h;
            let (ep, em) = (ct.evaluate(xp), ct.evaluate(xm));
            let dg = (ep.gap_um - em.gap_um) / (2.0 * h);
            assert!((dg - e.normal[i]).abs() < 1e-7);
            for k in 0..3 {
                let dn = (ep.normal[k] - em.normal[k]) / (2.0 * h);
                assert!((dn - e.curvature[k][i]).abs() < 1e-6);
            }
        }
    }
}
