//! Rigid frictionless sphere contact, node to rigid surface, by Lagrange multipliers with
//! a semi-smooth Newton (primal–dual active set) treatment of the complementarity
//! conditions `λ ≥ 0, g ≥ 0, λ g = 0`.
//!
//! Why this and not a penalty: a penalty lets the bead sink into the shell by F/k, which
//! biases both the force and the depth at the accuracy asked for (< 1 %), and a stiff
//! penalty spoils the conditioning. Augmented Lagrangian removes the bias but needs outer
//! loops (several Newton solves per depth). The multipliers give zero penetration at
//! convergence, and the NCP function `C(λ, g) = λ − max(0, λ − c g)` makes the active set
//! part of Newton's iteration, so one Newton solve per depth suffices; the pattern of the
//! tangent holds every candidate node (inactive rows read `λ = 0`), so the symbolic
//! factorization is reused whatever the active set.
//!
//! Gap `g(x) = |x − c| − R_b`; the bead pushes a node with force `λ n`,
//! `n = (x − c)/|x − c|`; the tangent of that force is `λ (I − n nᵀ)/|x − c|`.

/// The bead and the nodes it may touch.
#[derive(Debug, Clone)]
pub(crate) struct SphereContact {
    /// Candidate nodes (outer surface, near the bead's axis).
    pub nodes: Vec<usize>,
    /// Bead radius, µm.
    pub radius_um: f64,
    /// Current centre of the bead, µm.
    pub centre: [f64; 3],
    /// The NCP constant c, µN/µm (E t: makes `c g` a force).
    pub ncp_scale: f64,
}

/// Values and derivatives of one contact node.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ContactEval {
    pub normal: [f64; 3],
    pub curvature: [[f64; 3]; 3],
    pub ncp: f64,
    pub dncp_dx: [f64; 3],
    pub dncp_dlam: f64,
    pub gap_um: f64,
}

impl SphereContact {
    pub fn evaluate(&self, x: [f64; 3], lam: f64) -> ContactEval {
        let d = [
            x[0] - self.centre[0],
            x[1] - self.centre[1],
            x[2] - self.centre[2],
        ];
        let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-12);
        let n = [d[0] / dist, d[1] / dist, d[2] / dist];
        let g = dist - self.radius_um;
        let mut curv = [[0.0; 3]; 3];
        for i in 0..3 {
            for k in 0..3 {
                curv[i][k] = ((i == k) as u8 as f64 - n[i] * n[k]) / dist;
            }
        }
        let c = self.ncp_scale;
        if lam - c * g > 0.0 {
            ContactEval {
                normal: n,
                curvature: curv,
                ncp: c * g,
                dncp_dx: [c * n[0], c * n[1], c * n[2]],
                dncp_dlam: 0.0,
                gap_um: g,
            }
        } else {
            ContactEval {
                normal: n,
                curvature: curv,
                ncp: lam,
                dncp_dx: [0.0; 3],
                dncp_dlam: 1.0,
                gap_um: g,
            }
        }
    }

    /// Whether a node with multiplier `lam` and gap `g` counts as in contact.
    pub fn is_active(&self, lam: f64) -> bool {
        lam > 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ncp_switches_and_derivatives_match() {
        let ct = SphereContact {
            nodes: vec![0],
            radius_um: 10.0,
            centre: [0.0, 0.0, 35.0],
            ncp_scale: 4.0,
        };
        // penetrating node: active
        let x = [0.5, 0.3, 25.2];
        let e = ct.evaluate(x, 0.0);
        assert!(e.gap_um < 0.0);
        assert!((e.ncp - 4.0 * e.gap_um).abs() < 1e-12);
        let h = 1e-7;
        for i in 0..3 {
            let mut xp = x;
            xp[i] += h;
            let mut xm = x;
            xm[i] -= h;
            let d = (ct.evaluate(xp, 0.0).ncp - ct.evaluate(xm, 0.0).ncp) / (2.0 * h);
            assert!((d - e.dncp_dx[i]).abs() < 1e-6);
            // curvature = d n / dx
            for k in 0..3 {
                let dn =
                    (ct.evaluate(xp, 0.0).normal[k] - ct.evaluate(xm, 0.0).normal[k]) / (2.0 * h);
                assert!((dn - e.curvature[k][i]).abs() < 1e-6);
            }
        }
        // separated node with zero multiplier: inactive, C = λ
        let e = ct.evaluate([0.0, 0.0, 24.0], 0.0);
        assert_eq!(e.ncp, 0.0);
        assert_eq!(e.dncp_dlam, 1.0);
    }
}
