//! CalculiX side by side: writes the indentation problem of an [`IndentationModel`] as a
//! CalculiX (`ccx`) input deck from our own mesh, and reads the bead force back from
//! `ccx`'s `.dat` output. Used by `examples/ccx_compare.rs` and the `#[ignore]`d test
//! `ccx_matches_our_force_indentation` to check our solver against an independent one.
//!
//! The deck is the same problem, as far as CalculiX can state it:
//! - the same nodes (stress-free coordinates) and elements: each of our 27-node
//!   hexahedra becomes a 20-node C3D20 (its corner and edge nodes; the face and body
//!   centres are dropped, so the element is the serendipity one, full 3×3×3 rule);
//! - St Venant–Kirchhoff = `*ELASTIC` with `NLGEOM` (Green–Lagrange strain, 2nd
//!   Piola–Kirchhoff stress);
//! - follower pressure on the inner (and, with atmospheric pressure, outer) surface,
//!   `*DLOAD … P`, which CalculiX applies on the deformed faces under `NLGEOM`;
//! - every degree of freedom we fix (symmetry planes, the held lower half) prescribed
//!   at the value it has in our pressurized state, ramped in a first step with the
//!   pressure, so step 1 ends in the pressurized state;
//! - the bead: a rigid body (`*RIGID BODY`) meshed as a thin layer of C3D8 elements
//!   whose outer faces lie on the sphere (a cube-sphere mesh of the lower quarter, from
//!   the bottom pole to the equator), surface-to-surface frictionless contact with a
//!   linear penalty, its reference node moved down by w0 from first contact, one
//!   step per depth.
//!
//! What differs: the element (serendipity C3D20 vs our Lagrange HEX27), the contact
//! (penalty with a faceted sphere vs our exact elimination on the exact sphere) and
//! the solver's tolerances. The penalty's penetration is estimated and reported.

use std::fmt::Write as _;

use super::indent::IndentationModel;
use super::solver::FIXED;

/// Options of the deck.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CcxOptions {
    /// Contact penalty: contact pressure per µm of overclosure, MPa/µm.
    pub penalty_mpa_per_um: f64,
    /// Cells per edge of each of the three cube-sphere patches of the bead.
    pub bead_cells: usize,
}

impl Default for CcxOptions {
    fn default() -> Self {
        CcxOptions {
            penalty_mpa_per_um: 1000.0,
            bead_cells: 24,
        }
    }
}

/// A written deck and what is needed to read its result.
#[derive(Debug, Clone)]
pub struct CcxDeck {
    /// The input deck (`.inp` text).
    pub inp: String,
    /// The depths, one step each after the pressurization step, µm.
    pub depths_um: Vec<f64>,
    /// Factor from the quarter (or half) model's force to the whole bead's.
    pub symmetry_factor: f64,
    /// C3D20 elements of the wall.
    pub wall_elements: usize,
    /// Nodes written for the wall.
    pub wall_nodes: usize,
}

/// C3D20 node order in our HEX27 local grid (index `a + 3 b + 9 c` for the local
/// coordinates (r, φ, y) = (ξ, η, ζ), which is right-handed).
const C3D20_FROM_HEX27: [usize; 20] = [
    0, 2, 8, 6, 18, 20, 26, 24, // corners 1–8
    1, 5, 7, 3, 19, 23, 25, 21, // edges 9–16
    9, 11, 17, 15, // edges 17–20
];

/// Writes the deck for `model` (built for `scene`) with the bead stepping through
/// `depths_um` (increasing, > 0).
pub fn write_deck(
    model: &IndentationModel,
    youngs_modulus_mpa: f64,
    poisson_ratio: f64,
    depths_um: &[f64],
    opts: &CcxOptions,
) -> Result<CcxDeck, String> {
    let (m, pressurized, z_top_um, bead_radius_um, symmetry_factor) = model.ccx_parts();
    let mesh = &m.mesh;
    if mesh.order != 2 {
        return Err(format!(
            "CalculiX export: element order {} (only the 27-node hexahedra export, as C3D20)",
            mesh.order
        ));
    }
    if m.dead.iter().any(|f| *f != 0.0) {
        return Err("CalculiX export: plugged ends (end loads) are not exported".into());
    }
    if depths_um.is_empty()
        || depths_um.windows(2).any(|w| w[1] <= w[0])
        || !(depths_um[0] > 0.0 && depths_um.iter().all(|w| w.is_finite()))
    {
        return Err(format!(
            "CalculiX export: depths {depths_um:?} must be finite, positive, increasing"
        ));
    }
    let mut inp = String::new();
    let w = &mut inp;
    let _ = writeln!(w, "*HEADING\nwormtouch indentation, exported from our mesh");
    // Wall nodes used by the C3D20 elements (CalculiX numbers from 1).
    let mut used = vec![false; mesh.n_nodes()];
    for conn in &mesh.elements {
        for &k in &C3D20_FROM_HEX27 {
            used[conn[k]] = true;
        }
    }
    let _ = writeln!(w, "*NODE, NSET=WALLN");
    let mut wall_nodes = 0;
    for (n, x) in mesh.coords.iter().enumerate() {
        if used[n] {
            wall_nodes += 1;
            let _ = writeln!(w, "{}, {:.12e}, {:.12e}, {:.12e}", n + 1, x[0], x[1], x[2]);
        }
    }
    let _ = writeln!(w, "*ELEMENT, TYPE=C3D20, ELSET=WALL");
    for (e, conn) in mesh.elements.iter().enumerate() {
        let ids: Vec<String> = C3D20_FROM_HEX27
            .iter()
            .map(|&k| (conn[k] + 1).to_string())
            .collect();
        // at most 16 entries per line in CalculiX input
        let _ = writeln!(w, "{}, {},", e + 1, ids[..15].join(", "));
        let _ = writeln!(w, "{}", ids[15..].join(", "));
    }
    let ne = mesh.n_elem;
    let elem = |er: usize, ep: usize, ey: usize| (ey * ne[1] + ep) * ne[0] + er + 1;
    // The bead: cube-sphere patches of the lower quarter (x ≥ 0, y ≥ 0, z ≤ centre),
    // C3D8 layer between 0.8 R_b and R_b; faces S2 (nodes 5–8) on the sphere.
    let rb = bead_radius_um;
    let centre = [0.0, 0.0, z_top_um + rb];
    let n_cells = opts.bead_cells.max(2);
    let mut node_id = mesh.n_nodes() + 1;
    let mut bead_nodes = String::new();
    let mut bead_elems = String::new();
    let mut master = String::new();
    let mut elem_id = mesh.elements.len() + 1;
    for patch in 0..3 {
        // direction of a cube point (s, t) ∈ [0, 1]², equal-angle parametrization
        let dir = |s: f64, t: f64| -> [f64; 3] {
            let (a, b) = (
                (s * std::f64::consts::FRAC_PI_4).tan(),
                (t * std::f64::consts::FRAC_PI_4).tan(),
            );
            let v = match patch {
                0 => [a, b, -1.0],      // bottom face z = −1
                1 => [1.0, b, a - 1.0], // side x = 1, z from −1 to 0
                _ => [b, 1.0, a - 1.0], // side y = 1
            };
            let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            [v[0] / l, v[1] / l, v[2] / l]
        };
        let base = node_id;
        let id = |i: usize, j: usize, layer: usize| {
            base + (layer * (n_cells + 1) + j) * (n_cells + 1) + i
        };
        for layer in 0..2 {
            let rad = if layer == 0 { 0.8 * rb } else { rb };
            for j in 0..=n_cells {
                for i in 0..=n_cells {
                    let d = dir(i as f64 / n_cells as f64, j as f64 / n_cells as f64);
                    let _ = writeln!(
                        bead_nodes,
                        "{}, {:.12e}, {:.12e}, {:.12e}",
                        id(i, j, layer),
                        centre[0] + rad * d[0],
                        centre[1] + rad * d[1],
                        centre[2] + rad * d[2]
                    );
                }
            }
        }
        node_id += 2 * (n_cells + 1) * (n_cells + 1);
        for j in 0..n_cells {
            for i in 0..n_cells {
                let mut q = [
                    id(i, j, 0),
                    id(i + 1, j, 0),
                    id(i + 1, j + 1, 0),
                    id(i, j + 1, 0),
                ];
                // orient 1–2–3–4 so that (2 − 1) × (4 − 1) points out of the sphere
                let p = |s: f64, t: f64| dir(s / n_cells as f64, t / n_cells as f64);
                let (p1, p2, p4) = (
                    p(i as f64, j as f64),
                    p(i as f64 + 1.0, j as f64),
                    p(i as f64, j as f64 + 1.0),
                );
                let a = [p2[0] - p1[0], p2[1] - p1[1], p2[2] - p1[2]];
                let b = [p4[0] - p1[0], p4[1] - p1[1], p4[2] - p1[2]];
                let c = [
                    a[1] * b[2] - a[2] * b[1],
                    a[2] * b[0] - a[0] * b[2],
                    a[0] * b[1] - a[1] * b[0],
                ];
                if c[0] * p1[0] + c[1] * p1[1] + c[2] * p1[2] < 0.0 {
                    q.swap(1, 3);
                }
                let off = (n_cells + 1) * (n_cells + 1);
                let _ = writeln!(
                    bead_elems,
                    "{elem_id}, {}, {}, {}, {}, {}, {}, {}, {}",
                    q[0],
                    q[1],
                    q[2],
                    q[3],
                    q[0] + off,
                    q[1] + off,
                    q[2] + off,
                    q[3] + off
                );
                let _ = writeln!(master, "{elem_id}, S2");
                elem_id += 1;
            }
        }
    }
    let ref_node = node_id;
    let rot_node = node_id + 1;
    let _ = writeln!(w, "*NODE, NSET=BEADN\n{}", bead_nodes.trim_end());
    let _ = writeln!(
        w,
        "*NODE, NSET=REFN\n{ref_node}, {:.12e}, {:.12e}, {:.12e}",
        centre[0], centre[1], centre[2]
    );
    let _ = writeln!(
        w,
        "*NODE, NSET=ROTN\n{rot_node}, {:.12e}, {:.12e}, {:.12e}",
        centre[0], centre[1], centre[2]
    );
    let _ = writeln!(
        w,
        "*ELEMENT, TYPE=C3D8, ELSET=BEAD\n{}",
        bead_elems.trim_end()
    );
    let _ = writeln!(
        w,
        "*MATERIAL, NAME=SVK\n*ELASTIC\n{youngs_modulus_mpa:.12e}, {poisson_ratio:.12e}"
    );
    let _ = writeln!(w, "*SOLID SECTION, ELSET=WALL, MATERIAL=SVK");
    let _ = writeln!(w, "*SOLID SECTION, ELSET=BEAD, MATERIAL=SVK");
    let _ = writeln!(
        w,
        "*RIGID BODY, NSET=BEADN, REF NODE={ref_node}, ROT NODE={rot_node}"
    );
    // Slave: outer faces (S4, ξ = +1 = outer radius) of the elements near the bead.
    let reach = 2.0 * rb + 2.0;
    let mut slave = String::new();
    for ey in 0..ne[2] {
        for ep in 0..ne[1] {
            let conn = &mesh.elements[elem(ne[0] - 1, ep, ey) - 1];
            let x = model_position(pressurized, mesh, conn[2 + 3 + 9]);
            if x[2] > 0.0 && (x[0] * x[0] + x[1] * x[1]).sqrt() <= reach {
                let _ = writeln!(slave, "{}, S4", elem(ne[0] - 1, ep, ey));
            }
        }
    }
    let _ = writeln!(
        w,
        "*SURFACE, NAME=SLAVE, TYPE=ELEMENT\n{}",
        slave.trim_end()
    );
    let _ = writeln!(
        w,
        "*SURFACE, NAME=MASTER, TYPE=ELEMENT\n{}",
        master.trim_end()
    );
    let _ = writeln!(
        w,
        "*CONTACT PAIR, INTERACTION=SI1, TYPE=SURFACE TO SURFACE\nSLAVE, MASTER"
    );
    let _ = writeln!(
        w,
        "*SURFACE INTERACTION, NAME=SI1\n*SURFACE BEHAVIOR, PRESSURE-OVERCLOSURE=LINEAR\n{:.6e}",
        opts.penalty_mpa_per_um
    );
    // The bead moves along z only.
    let _ = writeln!(w, "*BOUNDARY\n{ref_node}, 1, 2, 0.0\n{rot_node}, 1, 3, 0.0");
    // Step 1: pressurize, fixed dofs ramped to their pressurized values.
    let _ = writeln!(
        w,
        "*STEP, NLGEOM, INC=1000\n*STATIC\n0.25, 1.0, 1e-6, 0.5\n*DLOAD"
    );
    for load in &m.loads {
        for face in &load.faces {
            // a face is inner if its nodes are at the first radial node
            let ir = face[0] % mesh.n_r;
            let (ep, ey) = (
                (face[0] / mesh.n_r % mesh.n_phi) / 2,
                (face[0] / (mesh.n_r * mesh.n_phi)) / 2,
            );
            let (er, side, p) = if ir == 0 {
                (0, "P6", load.pressure_mpa)
            } else {
                (ne[0] - 1, "P4", -load.pressure_mpa)
            };
            let _ = writeln!(w, "{}, {side}, {p:.12e}", elem(er, ep, ey));
        }
    }
    let _ = writeln!(w, "*BOUNDARY");
    for (n, _) in used.iter().enumerate().filter(|(_, u)| **u) {
        for c in 0..3 {
            if m.dof[3 * n + c] == FIXED {
                let _ = writeln!(
                    w,
                    "{}, {}, {}, {:.12e}",
                    n + 1,
                    c + 1,
                    c + 1,
                    pressurized.u[n][c]
                );
            }
        }
    }
    let _ = writeln!(w, "{ref_node}, 3, 3, 0.0");
    let _ = writeln!(w, "*NODE PRINT, NSET=REFN\nU, RF\n*END STEP");
    for &d in depths_um {
        let _ = writeln!(
            w,
            "*STEP, NLGEOM, INC=1000\n*STATIC\n0.25, 1.0, 1e-6, 0.5\n*BOUNDARY\n{ref_node}, 3, 3, {:.12e}\n*NODE PRINT, NSET=REFN\nU, RF\n*END STEP",
            -d
        );
    }
    Ok(CcxDeck {
        inp,
        depths_um: depths_um.to_vec(),
        symmetry_factor,
        wall_elements: mesh.elements.len(),
        wall_nodes,
    })
}

fn model_position(
    s: &super::solver::State,
    mesh: &super::mesh::SectorMesh,
    node: usize,
) -> [f64; 3] {
    let (x, u) = (mesh.coords[node], s.u[node]);
    [x[0] + u[0], x[1] + u[1], x[2] + u[2]]
}

/// Reads the bead's reference node from a `.dat` file: every printed increment as
/// (u_z, RF_z), µm and µN, in file order.
pub fn parse_dat(dat: &str) -> Result<Vec<(f64, f64)>, String> {
    let mut uz = Vec::new();
    let mut rf = Vec::new();
    let mut mode = 0; // 1: displacements, 2: forces
    for (k, line) in dat.lines().enumerate() {
        let t = line.trim();
        if t.starts_with("displacements") {
            mode = 1;
            continue;
        }
        if t.starts_with("forces") {
            mode = 2;
            continue;
        }
        if t.is_empty() {
            continue;
        }
        let f: Vec<&str> = t.split_whitespace().collect();
        if mode == 0 || f.len() != 4 || f[0].parse::<usize>().is_err() {
            mode = 0;
            continue;
        }
        let v: f64 = f[3]
            .parse()
            .map_err(|e| format!(".dat line {}: {e}: {t:?}", k + 1))?;
        if mode == 1 {
            uz.push(v);
        } else {
            rf.push(v);
        }
        mode = 0;
    }
    if uz.len() != rf.len() {
        return Err(format!(
            ".dat: {} displacement blocks but {} force blocks",
            uz.len(),
            rf.len()
        ));
    }
    Ok(uz.into_iter().zip(rf).collect())
}

/// The whole bead's force at each depth of the deck, µN, from the parsed `.dat`
/// records: the last increment whose u_z equals −w0 (the end of that depth's step).
pub fn forces_at_depths(deck: &CcxDeck, records: &[(f64, f64)]) -> Result<Vec<f64>, String> {
    deck.depths_um
        .iter()
        .map(|&w| {
            records
                .iter()
                .rev()
                .find(|(uz, _)| (uz + w).abs() <= 1e-9 * w.max(1.0))
                .map(|(_, rf)| -rf * deck.symmetry_factor)
                .ok_or_else(|| format!("CalculiX output has no converged increment at w0 = {w} µm"))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The node order maps the HEX27 local grid onto CalculiX's C3D20 numbering: corners
    /// at (±1, ±1, ±1) in its order, edge nodes at the edge midpoints between them.
    #[test]
    fn c3d20_order_matches_the_calculix_element() {
        let xi = |k: usize| {
            [
                (k % 3) as f64 - 1.0,
                ((k / 3) % 3) as f64 - 1.0,
                (k / 9) as f64 - 1.0,
            ]
        };
        // CalculiX manual, C3D20: corners, then edges 1-2, 2-3, 3-4, 4-1, 5-6, 6-7,
        // 7-8, 8-5, 1-5, 2-6, 3-7, 4-8.
        let corners = [
            [-1., -1., -1.],
            [1., -1., -1.],
            [1., 1., -1.],
            [-1., 1., -1.],
            [-1., -1., 1.],
            [1., -1., 1.],
            [1., 1., 1.],
            [-1., 1., 1.],
        ];
        let edges = [
            (0, 1),
            (1, 2),
            (2, 3),
            (3, 0),
            (4, 5),
            (5, 6),
            (6, 7),
            (7, 4),
            (0, 4),
            (1, 5),
            (2, 6),
            (3, 7),
        ];
        for (i, c) in corners.iter().enumerate() {
            assert_eq!(xi(C3D20_FROM_HEX27[i]), *c);
        }
        for (i, (a, b)) in edges.iter().enumerate() {
            let mid = [
                0.5 * (corners[*a][0] + corners[*b][0]),
                0.5 * (corners[*a][1] + corners[*b][1]),
                0.5 * (corners[*a][2] + corners[*b][2]),
            ];
            assert_eq!(xi(C3D20_FROM_HEX27[8 + i]), mid);
        }
    }

    /// A `.dat` excerpt in CalculiX 2.20's layout.
    #[test]
    fn parses_calculix_node_print() {
        let dat = "\n displacements (vx,vy,vz) for set REFN and time  0.1000000E+01\n\n      \
                   5001  0.000000E+00  0.000000E+00 -2.000000E+00\n\n forces (fx,fy,fz) for \
                   set REFN and time  0.1000000E+01\n\n      5001  0.000000E+00  0.000000E+00 \
                   -1.250000E+00\n";
        let r = parse_dat(dat).unwrap();
        assert_eq!(r, vec![(-2.0, -1.25)]);
        let deck = CcxDeck {
            inp: String::new(),
            depths_um: vec![2.0],
            symmetry_factor: 4.0,
            wall_elements: 0,
            wall_nodes: 0,
        };
        assert_eq!(forces_at_depths(&deck, &r).unwrap(), vec![5.0]);
        let missing = CcxDeck {
            depths_um: vec![3.0],
            ..deck
        };
        assert!(
            forces_at_depths(&missing, &r)
                .unwrap_err()
                .contains("w0 = 3")
        );
    }
}
