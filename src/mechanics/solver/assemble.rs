//! Assembly of the residual and the tangent: element forces and tangents in parallel
//! (coloured elements written straight into the matrix where the dof map is injective,
//! bounded chunks scattered serially otherwise), the follower pressure on faces, and the
//! dead end loads.

use std::time::Instant;

use rayon::prelude::*;

use super::super::duo::DisjointSlice;
use super::super::element::{element_force_tangent, gauss_1d, quad_shape};
use super::Workspace;
use super::model::{FIXED, Model, State, cross};

/// Elements computed in parallel per chunk where the elements are not coloured.
const ELEMENT_CHUNK: usize = 256;

impl Workspace {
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
        if let Some(colors) = &self.pattern.colors {
            ok = assemble_colored(
                model,
                s,
                colors,
                &self.pattern.elem_map,
                r,
                &mut self.values,
                tangent,
            );
        }
        let ne = if self.pattern.colors.is_some() { 0 } else { ne };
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
                    let map = &self.pattern.elem_map[e];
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
                    let map = &self.pattern.face_map[li][fi];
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
            super::super::duo::join(|| run(hi), || run(lo))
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

fn skew(v: [f64; 3]) -> [[f64; 3]; 3] {
    [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]
}

#[cfg(test)]
mod tests {
    use super::super::testing::{rel_diff, tube, wobble};
    use super::*;

    /// The inner pressure's resultant on the quarter tube is `p R L` along x and along z
    /// (the projected areas), exactly: the faces' projections are the rectangle their
    /// edge nodes span, and Gauss integrates the polynomial integrand exactly.
    #[test]
    fn pressure_resultant_is_p_times_projected_area() {
        for order in [1, 2] {
            let p = 0.01;
            let m = tube(order, p, false);
            let s = m.zero_state();
            let (mut fx, mut fy, mut fz) = (0.0, 0.0, 0.0);
            for face in &m.loads[0].faces {
                let (f, _) = face_pressure(&m, &s, face, p, false);
                for a in 0..face.len() {
                    fx += f[3 * a];
                    fy += f[3 * a + 1];
                    fz += f[3 * a + 2];
                }
            }
            let expected = p * 12.0 * 4.0;
            assert!((fx - expected).abs() < 1e-13, "order {order}: fx {fx}");
            assert!((fz - expected).abs() < 1e-13, "order {order}: fz {fz}");
            assert!(fy.abs() < 1e-13, "order {order}: fy {fy}");
        }
    }

    /// The assembled tangent is the derivative of the assembled residual (central
    /// differences at a deformed state, follower pressure included).
    #[test]
    fn tangent_is_the_derivative_of_the_residual() {
        let m = tube(2, 0.02, false);
        let mut ws = Workspace::new(&m).expect("workspace");
        let mut s = m.zero_state();
        s.u = wobble(&m, 0.2);
        let n = m.n_u;
        let mut r = vec![0.0; n];
        assert!(ws.assemble(&m, &s, &mut r, true));
        let k = ws.values.clone();
        let h = 1e-6;
        let (mut rp, mut rm) = (vec![0.0; n], vec![0.0; n]);
        let mut worst: f64 = 0.0;
        let kmax = k.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for j in (0..n).step_by(7) {
            let k_dof = m.dof.iter().position(|&e| e as usize == j).expect("dof");
            let (node, c) = (k_dof / 3, k_dof % 3);
            let mut sp = s.clone();
            sp.u[node][c] += h;
            let mut sm = s.clone();
            sm.u[node][c] -= h;
            assert!(ws.assemble(&m, &sp, &mut rp, false));
            assert!(ws.assemble(&m, &sm, &mut rm, false));
            let mut col = vec![0.0; n];
            for q in ws.pattern.col_ptr[j]..ws.pattern.col_ptr[j + 1] {
                col[ws.pattern.row_idx[q]] = k[q];
            }
            for i in 0..n {
                let fd = (rp[i] - rm[i]) / (2.0 * h);
                worst = worst.max((fd - col[i]).abs());
            }
        }
        assert!(
            worst < 1e-6 * kmax,
            "max |K − FD| = {worst:.3e} (|K| {kmax:.3e})"
        );
    }

    /// The coloured parallel assembly gives what the chunked one gives.
    #[test]
    fn coloured_and_chunked_assembly_agree() {
        let m = tube(2, 0.02, false);
        let mut ws = Workspace::new(&m).expect("workspace");
        assert!(ws.pattern.colors.is_some());
        let mut s = m.zero_state();
        s.u = wobble(&m, 0.2);
        let mut r1 = vec![0.0; m.n_u];
        assert!(ws.assemble(&m, &s, &mut r1, true));
        let k1 = ws.values.clone();
        ws.pattern.colors = None;
        let mut r2 = vec![0.0; m.n_u];
        assert!(ws.assemble(&m, &s, &mut r2, true));
        assert!(rel_diff(&r1, &r2) < 1e-13);
        assert!(rel_diff(&k1, &ws.values) < 1e-13);
    }

    #[test]
    fn a_non_finite_state_is_reported() {
        let m = tube(1, 0.02, false);
        let mut ws = Workspace::new(&m).expect("workspace");
        let mut s = m.zero_state();
        s.u[5][1] = f64::NAN;
        let mut r = vec![0.0; m.n_u];
        assert!(!ws.assemble(&m, &s, &mut r, false));
        assert!(!ws.assemble(&m, &s, &mut r, true));
    }
}
