//! The bead's contact in Newton's system: the active-set update and the contact forces
//! λ of a state ([`contact_step`]), and the elimination of the active constraints from
//! the tangent system (`x = T y + t`: tangent `Tᵀ K T`, right-hand side `Tᵀ (b − K t)`).
//! The rigid sphere itself (gap, normal, curvature) is `mechanics::contact`.

use std::time::Instant;

use super::Workspace;
use super::model::{FIXED, Model, State};

/// One active contact node, as eliminated from Newton's system.
/// One active contact node, as eliminated from Newton's system.
#[derive(Debug, Clone, Copy)]
pub(super) struct Eliminated {
    /// Slot of the node among the contact candidates.
    pub node_slot: usize,
    /// Dependent equation and the node's other free equations with their coefficients.
    pub d: usize,
    pub others: [(usize, f64); 2],
    pub n_others: usize,
    /// Offset of the dependent increment: −g / n_d.
    pub offset: f64,
}

impl Workspace {
    /// Adds the contact Hessian `−λ (I − n nᵀ)/|x − c|` of the active nodes to the tangent,
    /// then eliminates their constraints: tangent `Tᵀ K T`, right-hand side
    /// `Tᵀ (rhs − K t)`, identity rows for the dependent equations.
    // Index loops over the node's coupled components read clearer than iterators here.
    #[allow(clippy::needless_range_loop)]
    pub(super) fn eliminate(
        &mut self,
        model: &Model,
        s: &State,
        elim: &[Eliminated],
        rhs: &mut [f64],
    ) {
        let t0 = Instant::now();
        let Some(ct) = &model.contact else { return };
        for e in elim {
            let node = ct.nodes[e.node_slot];
            let ev = ct.evaluate(model.position(s, node));
            let lam = s.lam[e.node_slot];
            let slots = &self.pattern.contact_map[e.node_slot];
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
            for p in self.pattern.col_ptr[e.d]..self.pattern.col_ptr[e.d + 1] {
                rhs[self.pattern.row_idx[p]] -= self.values[p] * e.offset;
            }
        }
        // column operations: K T
        for e in elim {
            let (pd, len) = self.pattern.column_span(e.d);
            for &(eq, a) in &e.others[..e.n_others] {
                let pe = self.pattern.col_ptr[eq];
                for k in 0..len {
                    self.values[pe + k] += a * self.values[pd + k];
                }
            }
        }
        // row operations: Tᵀ (K T), and Tᵀ on the right-hand side
        for e in elim {
            let (pd, len) = self.pattern.column_span(e.d);
            for &(eq, a) in &e.others[..e.n_others] {
                let pe = self.pattern.col_ptr[eq];
                for k in 0..len {
                    let (td, te) = (
                        self.pattern.transpose[pd + k],
                        self.pattern.transpose[pe + k],
                    );
                    self.values[te] += a * self.values[td];
                }
                rhs[eq] += a * rhs[e.d];
            }
        }
        // identity rows and columns for the dependent equations
        for e in elim {
            for p in self.pattern.col_ptr[e.d]..self.pattern.col_ptr[e.d + 1] {
                let t = self.pattern.transpose[p];
                self.values[p] = 0.0;
                self.values[t] = 0.0;
                if self.pattern.row_idx[p] == e.d {
                    self.values[p] = 1.0;
                }
            }
            rhs[e.d] = 0.0;
        }
        self.time.contact_s += t0.elapsed().as_secs_f64();
    }

    /// The right-hand side part of [`Workspace::eliminate`] with the kept (pre-elimination)
    /// tangent `saved`: `Tᵀ (rhs − K t)`, zero for the dependent equations.
    pub(super) fn eliminate_rhs_only(&mut self, elim: &[Eliminated], rhs: &mut [f64]) {
        let t0 = Instant::now();
        for e in elim {
            for p in self.pattern.col_ptr[e.d]..self.pattern.col_ptr[e.d + 1] {
                rhs[self.pattern.row_idx[p]] -= self.saved[p] * e.offset;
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

/// Active-set bookkeeping for the state `s` with residual `r` (no contact forces):
/// updates λ of active nodes, returns the eliminated constraints, the equilibrium
/// residual with the contact forces applied (`r − Σ λ n`, dependent rows zeroed), the
/// largest violation of the contact conditions (µm), and whether the set changed.
pub(super) fn contact_step(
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

#[cfg(test)]
mod tests {
    use super::super::super::contact::SphereContact;
    use super::super::testing::{dense, dense_solve, rel_diff, tube};
    use super::*;

    /// A pressurized linear tube with a bead of radius 5 µm pressed 0.1 µm into the
    /// outer node at φ = 0, y = 2 µm, off its axis in y so the normal is oblique.
    fn pressed() -> (Model, State) {
        let mut m = tube(1, 0.01, false);
        let outer: Vec<usize> = (0..m.mesh.n_nodes())
            .filter(|&n| n % m.mesh.n_r == m.mesh.n_r - 1)
            .collect();
        m.contact = Some(SphereContact {
            nodes: outer,
            radius_um: 5.0,
            centre: [0.0, 2.3, 13.0 + (25.0f64 - 0.09).sqrt() - 0.1],
        });
        let s = m.zero_state();
        (m, s)
    }

    #[test]
    fn a_penetrating_node_becomes_active_with_its_reaction() {
        let (m, mut s) = pressed();
        let mut ws = Workspace::new(&m).expect("workspace");
        let mut r = vec![0.0; m.n_u];
        assert!(ws.assemble(&m, &s, &mut r, false));
        let (elim, rc, violation, changed) = contact_step(&m, &mut s, &r, true, 1e-6, 1e-6);
        assert!(changed);
        assert_eq!(elim.len(), 1);
        assert_eq!(s.active.iter().filter(|a| **a).count(), 1);
        let ct = m.contact.as_ref().expect("contact");
        let node = ct.nodes[elim[0].node_slot];
        let x = m.mesh.coords[node];
        assert_eq!((x[0], x[1], x[2]), (0.0, 2.0, 13.0));
        let ev = ct.evaluate(x);
        assert!((violation + ev.gap_um).abs() < 1e-15 && ev.gap_um < -0.05);
        // the dependent equation is z (the largest normal component), the reaction
        // balances it, and the reduced residual has no component there
        assert_eq!(elim[0].d, m.dof[3 * node + 2] as usize);
        let lam = s.lam[elim[0].node_slot];
        assert!((lam * ev.normal[2] - r[elim[0].d]).abs() < 1e-15);
        assert_eq!(rc[elim[0].d], 0.0);
        // without the set update nothing changes
        let mut s2 = m.zero_state();
        let (e2, _, _, c2) = contact_step(&m, &mut s2, &r, false, 1e-6, 1e-6);
        assert!(e2.is_empty() && !c2);
    }

    /// The eliminated system gives the step of the saddle-point (KKT) system
    /// `[K_c N; Nᵀ 0] [Δx; μ] = [b; −g]` with the contact curvature in `K_c`, solved densely.
    #[test]
    fn elimination_matches_the_kkt_system() {
        let (m, mut s) = pressed();
        let mut ws = Workspace::new(&m).expect("workspace");
        let n = m.n_u;
        let mut r = vec![0.0; n];
        assert!(ws.assemble(&m, &s, &mut r, true));
        let (elim, _, _, _) = contact_step(&m, &mut s, &r, true, 1e-6, 1e-6);
        let ct = m.contact.as_ref().expect("contact");
        let e = elim[0];
        let node = ct.nodes[e.node_slot];
        let ev = ct.evaluate(m.position(&s, node));
        let lam = s.lam[e.node_slot];
        // the reference: dense K with the curvature term, bordered by the constraint
        let (cp, ri, v) = ws.parts();
        let k = dense(n, cp, ri, v);
        let mut b = r.iter().map(|x| -x).collect::<Vec<f64>>();
        let eqs: Vec<(usize, usize)> = (0..3)
            .filter(|&c| m.dof[3 * node + c] != FIXED)
            .map(|c| (c, m.dof[3 * node + c] as usize))
            .collect();
        for &(c, eq) in &eqs {
            b[eq] += lam * ev.normal[c];
        }
        let nk = n + 1;
        let mut kkt = vec![0.0; nk * nk];
        for i in 0..n {
            kkt[i * nk..i * nk + n].copy_from_slice(&k[i * n..(i + 1) * n]);
        }
        for &(ci, ei) in &eqs {
            for &(ck, ek) in &eqs {
                kkt[ei * nk + ek] -= lam * ev.curvature[ci][ck];
            }
            kkt[ei * nk + n] = ev.normal[ci];
            kkt[n * nk + ei] = ev.normal[ci];
        }
        let mut rhs = b.clone();
        rhs.push(-ev.gap_um);
        let reference = dense_solve(kkt, rhs);
        // the eliminated system, solved densely, then the dependent increment rebuilt
        let mut dx = b;
        ws.eliminate(&m, &s, &elim, &mut dx);
        let (cp, ri, v) = ws.parts();
        let mut y = dense_solve(dense(n, cp, ri, v), dx);
        let mut dep = e.offset;
        for &(eq, a) in &e.others[..e.n_others] {
            dep += a * y[eq];
        }
        y[e.d] = dep;
        let d = rel_diff(&y, &reference[..n]);
        assert!(d < 1e-9, "eliminated vs KKT: {d:.2e}");
        // the linearized constraint holds
        let moved: f64 = eqs.iter().map(|&(c, eq)| ev.normal[c] * y[eq]).sum();
        assert!((moved + ev.gap_um).abs() < 1e-12);
    }

    /// The right-hand side alone, with the kept (pre-elimination) tangent, is what the
    /// full elimination gives on the right-hand side.
    #[test]
    fn rhs_only_elimination_matches_the_full_one() {
        let (m, mut s) = pressed();
        let mut ws = Workspace::new(&m).expect("workspace");
        let mut r = vec![0.0; m.n_u];
        assert!(ws.assemble(&m, &s, &mut r, true));
        ws.saved.clone_from(&ws.values);
        let (elim, _, _, _) = contact_step(&m, &mut s, &r, true, 1e-6, 1e-6);
        // no curvature (λ = 0 would drop it): compare with the curvature-free elimination
        for l in s.lam.iter_mut() {
            *l = 0.0;
        }
        let b: Vec<f64> = r.iter().map(|x| -x).collect();
        let mut full = b.clone();
        ws.eliminate(&m, &s, &elim, &mut full);
        let mut only = b;
        ws.eliminate_rhs_only(&elim, &mut only);
        assert!(rel_diff(&only, &full) < 1e-14);
    }
}
