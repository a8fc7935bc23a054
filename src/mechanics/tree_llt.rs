//! Supernodal numeric Cholesky factorization on two threads, split along the
//! elimination tree.
//!
//! faer's supernodal LLᵀ is left-looking and visits its supernodes one after the other;
//! its parallelism is inside the dense kernels, and on these shell meshes the supernodes
//! are too small for that to pay (docs/mechanics.md, "Sparse factorization"). The
//! elimination tree offers coarser parallelism: two disjoint subtrees share no data
//! until their common ancestors. [`TreeLlt`] splits the supernodal tree into a *top*
//! (the ancestors) and two *bins* of whole subtrees balanced by their flops, factors the
//! two bins on two threads, then the top supernodes in order, each one gathering the
//! updates of its descendants in bin 0 and in bin 1 on the two threads at once.
//!
//! Every supernode's block is computed as faer's numeric factorization computes it
//! (same symbolic structure and value layout, so faer's triangular solves read the
//! result): the matrix entries scattered, the updates `−L_d,mid·bot L_d,midᵀ` of every
//! descendant subtracted, a dense Cholesky of the diagonal block and a triangular solve
//! for the rows below. Only the order in which the updates are summed differs (round-off),
//! and it is fixed by the plan, so the result does not depend on thread timing.

use super::duo::DisjointSlice;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{LltError, cholesky_in_place, cholesky_in_place_scratch};
use faer::linalg::matmul::matmul;
use faer::linalg::matmul::triangular::{BlockStructure, matmul as triangular_matmul};
use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::sparse::linalg::cholesky::supernodal::SymbolicSupernodalCholesky;
use faer::{Accum, MatMut, MatRef, Par};

/// Which part of the tree a supernode belongs to.
const TOP: u8 = 2;

/// The two-thread schedule of one supernodal symbolic structure.
pub(crate) struct TreeLlt {
    n: usize,
    /// Supernode `s` holds columns `begin[s]..begin[s + 1]`.
    begin: Vec<usize>,
    /// Row pattern (below the diagonal block) of supernode `s`: `rows[row_ptr[s]..row_ptr[s + 1]]`.
    row_ptr: Vec<usize>,
    rows: Vec<usize>,
    /// Values of supernode `s`: `val_ptr[s]..val_ptr[s + 1]`, column-major, (columns +
    /// pattern) rows × columns.
    val_ptr: Vec<usize>,
    /// Descendants updating supernode `s` (their pattern has a row among its columns),
    /// increasing: `desc[desc_ptr[s]..desc_ptr[s + 1]]`.
    desc_ptr: Vec<usize>,
    desc: Vec<usize>,
    /// 0 or 1: the supernode's subtree is factored by that thread; [`TOP`]: after both.
    bin: Vec<u8>,
    /// Estimated flops (Σ column count²): the whole factorization, the larger bin, the top.
    flops: f64,
    flops_bin_max: f64,
    flops_top: f64,
    /// Scratch of the two threads.
    scratch: [Scratch; 2],
}

/// One thread's buffers.
struct Scratch {
    /// Global row → row within the current supernode's block (pattern rows only).
    local: Vec<usize>,
    /// Product of one update.
    product: Vec<f64>,
    /// A second copy of a top supernode's block (thread 1 gathers its updates there).
    block: Vec<f64>,
    stack: MemBuffer,
}

/// Where a numeric Cholesky factorization stopped: the column, in the factor's
/// elimination order, whose pivot was not positive (the matrix is not positive
/// definite) or not finite.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct PivotFailure {
    /// Column of the failing pivot (0-based, in elimination order).
    pub column: usize,
    /// The pivot was NaN or infinite rather than ≤ 0.
    pub non_finite: bool,
}

impl std::fmt::Display for PivotFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let what = if self.non_finite {
            "not finite"
        } else {
            "not positive"
        };
        write!(f, "pivot {} is {what}", self.column)
    }
}

/// The lower triangle of the (permuted) matrix to factor, CSC with sorted rows.
#[derive(Clone, Copy)]
pub(crate) struct LowerCsc<'a> {
    pub col_ptr: &'a [usize],
    pub row_idx: &'a [usize],
    pub values: &'a [f64],
}

impl TreeLlt {
    /// The schedule of `sn`: the top is grown from the roots, one subtree root at a time
    /// (the heaviest), and the split with the least estimated time (top + larger bin,
    /// the bins filled heaviest subtree first) is kept.
    pub fn new(sn: &SymbolicSupernodalCholesky<usize>) -> Result<TreeLlt, String> {
        let ns = sn.n_supernodes();
        let n = sn.nrows();
        let mut begin: Vec<usize> = sn.supernode_begin().to_vec();
        begin.push(n);
        let mut row_ptr = vec![0usize];
        let mut rows = Vec::new();
        for s in 0..ns {
            rows.extend_from_slice(sn.supernode(s).pattern());
            row_ptr.push(rows.len());
        }
        let val_ptr: Vec<usize> = sn.col_ptr_for_val().to_vec();
        let mut owner = vec![0usize; n];
        for s in 0..ns {
            owner[begin[s]..begin[s + 1]].fill(s);
        }
        // work (Σ column count², as faer's flop estimate) and the supernodal tree
        let mut work = vec![0.0f64; ns];
        let mut parent = vec![usize::MAX; ns];
        let mut updated_by: Vec<Vec<usize>> = vec![Vec::new(); ns];
        for s in 0..ns {
            let w = begin[s + 1] - begin[s];
            let pat = &rows[row_ptr[s]..row_ptr[s + 1]];
            for j in 0..w {
                let c = (w - j + pat.len()) as f64;
                work[s] += c * c;
            }
            if let Some(&first) = pat.first() {
                parent[s] = owner[first];
            }
            let mut last = usize::MAX;
            for &r in pat {
                let t = owner[r];
                if t != last {
                    if t <= s {
                        return Err("supernodal pattern is not below its supernode".into());
                    }
                    updated_by[t].push(s);
                    last = t;
                }
            }
        }
        let mut subtree = work.clone();
        for s in 0..ns {
            if parent[s] != usize::MAX {
                let w = subtree[s];
                subtree[parent[s]] += w;
            }
        }
        let total: f64 = work.iter().sum();
        let mut top = vec![false; ns];
        for s in 0..ns {
            top[s] = parent[s] == usize::MAX;
        }
        let mut best: Option<(f64, Vec<u8>, f64, f64)> = None;
        for _ in 0..ns.min(256) {
            let mut roots: Vec<usize> = (0..ns)
                .filter(|&s| !top[s] && (parent[s] == usize::MAX || top[parent[s]]))
                .collect();
            roots.sort_by(|a, b| subtree[*b].total_cmp(&subtree[*a]).then(a.cmp(b)));
            let mut bins = [0.0f64; 2];
            let mut root_bin = vec![TOP; ns];
            for &r in &roots {
                let b = usize::from(bins[1] < bins[0]);
                bins[b] += subtree[r];
                root_bin[r] = b as u8;
            }
            let top_work: f64 = (0..ns).filter(|&s| top[s]).map(|s| work[s]).sum();
            let t = top_work + bins[0].max(bins[1]);
            if best.as_ref().is_none_or(|b| t < b.0) {
                // every supernode takes its subtree root's bin (ancestors have larger indices)
                let mut bin = vec![TOP; ns];
                for s in (0..ns).rev() {
                    if top[s] {
                        continue;
                    }
                    bin[s] = if root_bin[s] != TOP {
                        root_bin[s]
                    } else {
                        bin[parent[s]]
                    };
                }
                best = Some((t, bin, bins[0].max(bins[1]), top_work));
            }
            match roots.first() {
                Some(&r) => top[r] = true,
                None => break,
            }
        }
        let (_, bin, flops_bin_max, flops_top) = best.ok_or("empty factorization")?;

        let mut desc_ptr = vec![0usize];
        let mut desc = Vec::new();
        for list in &updated_by {
            desc.extend_from_slice(list);
            desc_ptr.push(desc.len());
        }
        let mut max_block = 0;
        let mut max_product = 0;
        let mut max_cols = 0;
        for s in 0..ns {
            let w = begin[s + 1] - begin[s];
            max_cols = max_cols.max(w);
            max_block = max_block.max(val_ptr[s + 1] - val_ptr[s]);
            let m = w + row_ptr[s + 1] - row_ptr[s];
            // an update into s has at most (rows of s) × (columns of s) entries
            max_product = max_product.max(m * w);
        }
        let make_scratch = || -> Result<Scratch, String> {
            Ok(Scratch {
                local: vec![usize::MAX; n],
                product: vec![0.0; max_product],
                block: vec![0.0; max_block],
                stack: MemBuffer::try_new(cholesky_in_place_scratch::<f64>(
                    max_cols,
                    Par::Seq,
                    Default::default(),
                ))
                .map_err(|e| format!("{e:?}"))?,
            })
        };
        Ok(TreeLlt {
            n,
            begin,
            row_ptr,
            rows,
            val_ptr,
            desc_ptr,
            desc,
            bin,
            flops: total,
            flops_bin_max,
            flops_top,
            scratch: [make_scratch()?, make_scratch()?],
        })
    }

    /// Estimated time of one factorization in flops of one thread (top + larger bin).
    pub fn parallel_flops(&self) -> f64 {
        self.flops_top + self.flops_bin_max
    }

    /// Estimated flops of the whole factorization, of the top and of the larger bin.
    pub fn flops_split(&self) -> (f64, f64, f64) {
        (self.flops, self.flops_top, self.flops_bin_max)
    }

    /// Numeric factorization of `a` (the lower triangle, in the structure's order) into
    /// `l` (faer's supernodal value layout). Fails at the first pivot (in the order the
    /// plan factors them) that is not positive (the matrix is not positive definite) or
    /// not finite; where both threads fail, the one with the lower column is reported.
    pub fn factor(&mut self, a: LowerCsc<'_>, l: &mut [f64]) -> Result<(), PivotFailure> {
        assert_eq!(l.len(), *self.val_ptr.last().unwrap_or(&0));
        assert_eq!(a.col_ptr.len(), self.n + 1);
        let blocks = DisjointSlice::new(l);
        let [s0, s1] = &mut self.scratch;
        let plan = Plan {
            begin: &self.begin,
            row_ptr: &self.row_ptr,
            rows: &self.rows,
            val_ptr: &self.val_ptr,
            desc_ptr: &self.desc_ptr,
            desc: &self.desc,
            bin: &self.bin,
        };
        let blocks = &blocks;
        // Phase 1: the two bins; a supernode of bin b reads only descendants of bin b,
        // which that thread finished earlier (descendants have smaller indices).
        let (ok0, ok1) = super::duo::join(
            || plan.factor_bin(0, a, blocks, s0),
            || plan.factor_bin(1, a, blocks, s1),
        );
        match (ok0, ok1) {
            (Ok(()), Ok(())) => {}
            (Err(e), Ok(())) | (Ok(()), Err(e)) => return Err(e),
            (Err(e0), Err(e1)) => return Err(if e0.column <= e1.column { e0 } else { e1 }),
        }
        // Phase 2: the top, in order; both bins are complete.
        for s in 0..plan.bin.len() {
            if plan.bin[s] != TOP {
                continue;
            }
            plan.factor_top(s, a, blocks, s0, s1)?;
        }
        Ok(())
    }
}

/// The read-only part of the schedule (shared by the two threads).
#[derive(Clone, Copy)]
struct Plan<'a> {
    begin: &'a [usize],
    row_ptr: &'a [usize],
    rows: &'a [usize],
    val_ptr: &'a [usize],
    desc_ptr: &'a [usize],
    desc: &'a [usize],
    bin: &'a [u8],
}

impl Plan<'_> {
    fn factor_bin(
        &self,
        b: u8,
        a: LowerCsc<'_>,
        blocks: &DisjointSlice<'_>,
        scr: &mut Scratch,
    ) -> Result<(), PivotFailure> {
        for s in 0..self.bin.len() {
            if self.bin[s] != b {
                continue;
            }
            // SAFETY: block s is written only here (its bin's thread); nobody reads it
            // before this thread has finished it.
            let ls = unsafe { blocks.range_mut(self.val_ptr[s]..self.val_ptr[s + 1]) };
            self.scatter(s, a, ls, &mut scr.local);
            for &d in &self.desc[self.desc_ptr[s]..self.desc_ptr[s + 1]] {
                debug_assert_eq!(self.bin[d], b);
                self.update(s, d, ls, blocks, &scr.local, &mut scr.product);
            }
            self.clear_local(s, &mut scr.local);
            self.finish(s, ls, scr)?;
        }
        Ok(())
    }

    fn factor_top(
        &self,
        s: usize,
        a: LowerCsc<'_>,
        blocks: &DisjointSlice<'_>,
        s0: &mut Scratch,
        s1: &mut Scratch,
    ) -> Result<(), PivotFailure> {
        let range = self.val_ptr[s]..self.val_ptr[s + 1];
        let len = range.len();
        // SAFETY: phase 2 runs after both bins; block s is written only here, and the
        // descendants read below (smaller indices) are complete.
        let ls = unsafe { blocks.range_mut(range) };
        let descendants = &self.desc[self.desc_ptr[s]..self.desc_ptr[s + 1]];
        self.scatter(s, a, ls, &mut s0.local);
        let Scratch {
            local: local1,
            product: product1,
            block: block1,
            ..
        } = s1;
        let extra = &mut block1[..len];
        extra.fill(0.0);
        self.fill_local(s, local1);
        {
            let (local0, product0) = (&s0.local, &mut s0.product);
            let ls0 = &mut *ls;
            let extra = &mut *extra;
            let local1 = &*local1;
            super::duo::join(
                || {
                    for &d in descendants.iter().filter(|&&d| self.bin[d] == 0) {
                        self.update(s, d, ls0, blocks, local0, product0);
                    }
                },
                || {
                    for &d in descendants.iter().filter(|&&d| self.bin[d] == 1) {
                        self.update(s, d, extra, blocks, local1, product1);
                    }
                },
            );
        }
        for (v, e) in ls.iter_mut().zip(extra.iter()) {
            *v += e;
        }
        self.clear_local(s, local1);
        for &d in descendants.iter().filter(|&&d| self.bin[d] == TOP) {
            self.update(s, d, ls, blocks, &s0.local, &mut s0.product);
        }
        self.clear_local(s, &mut s0.local);
        self.finish(s, ls, s0)
    }

    fn shape(&self, s: usize) -> (usize, usize, &[usize]) {
        let w = self.begin[s + 1] - self.begin[s];
        let pat = &self.rows[self.row_ptr[s]..self.row_ptr[s + 1]];
        (w, w + pat.len(), pat)
    }

    fn fill_local(&self, s: usize, local: &mut [usize]) {
        let (w, _, pat) = self.shape(s);
        for (i, &r) in pat.iter().enumerate() {
            local[r] = w + i;
        }
    }

    fn clear_local(&self, s: usize, local: &mut [usize]) {
        for &r in self.shape(s).2 {
            local[r] = usize::MAX;
        }
    }

    /// Zeroes block s, writes the matrix's lower entries of its columns and fills the
    /// row map.
    fn scatter(&self, s: usize, a: LowerCsc<'_>, ls: &mut [f64], local: &mut [usize]) {
        let (w, m, _) = self.shape(s);
        let (start, end) = (self.begin[s], self.begin[s + 1]);
        self.fill_local(s, local);
        ls.fill(0.0);
        for j in start..end {
            let col = j - start;
            for p in a.col_ptr[j]..a.col_ptr[j + 1] {
                let i = a.row_idx[p];
                if i < j {
                    continue;
                }
                let li = if i >= end { local[i] } else { i - start };
                debug_assert!(li < m && col < w);
                ls[li + col * m] += a.values[p];
            }
        }
    }

    /// Subtracts descendant d's update from block s (`local` must map s's pattern).
    fn update(
        &self,
        s: usize,
        d: usize,
        ls: &mut [f64],
        blocks: &DisjointSlice<'_>,
        local: &[usize],
        product: &mut [f64],
    ) {
        let (ws, ms, _) = self.shape(s);
        let (start, end) = (self.begin[s], self.begin[s + 1]);
        let (wd, md, pd) = self.shape(d);
        // SAFETY: d is a complete descendant of s; nobody writes it any more.
        let ld = unsafe { blocks.range(self.val_ptr[d]..self.val_ptr[d + 1]) };
        let ld = MatRef::from_column_major_slice(ld, md, wd);
        let lo = pd.partition_point(|&r| r < start);
        let mid = pd[lo..].partition_point(|&r| r < end);
        let rows = pd.len() - lo;
        if mid == 0 {
            return;
        }
        let ld_rows = ld.subrows(wd + lo, rows);
        let ld_mid = ld.subrows(wd + lo, mid);
        let prod = &mut product[..rows * mid];
        {
            let mut pm = MatMut::from_column_major_slice_mut(prod, rows, mid);
            let (top, bot) = pm.rb_mut().split_at_row_mut(mid);
            triangular_matmul(
                top,
                BlockStructure::TriangularLower,
                Accum::Replace,
                ld_mid,
                BlockStructure::Rectangular,
                ld_mid.transpose(),
                BlockStructure::Rectangular,
                1.0,
                Par::Seq,
            );
            if rows > mid {
                matmul(
                    bot,
                    Accum::Replace,
                    ld_rows.subrows(mid, rows - mid),
                    ld_mid.transpose(),
                    1.0,
                    Par::Seq,
                );
            }
        }
        let tgt = &pd[lo..];
        for jj in 0..mid {
            let col = tgt[jj] - start;
            debug_assert!(col < ws);
            let pcol = &prod[jj * rows..(jj + 1) * rows];
            let lcol = &mut ls[col * ms..(col + 1) * ms];
            for ii in jj..rows {
                let r = tgt[ii];
                let li = if r < end { r - start } else { local[r] };
                lcol[li] -= pcol[ii];
            }
        }
    }

    /// Dense Cholesky of block s's diagonal part and the solve for the rows below.
    fn finish(&self, s: usize, ls: &mut [f64], scr: &mut Scratch) -> Result<(), PivotFailure> {
        let (w, m, _) = self.shape(s);
        let lm = MatMut::from_column_major_slice_mut(ls, m, w);
        let (mut top, bot) = lm.split_at_row_mut(w);
        if let Some(k) = top
            .rb()
            .diagonal()
            .column_vector()
            .iter()
            .position(|v| !v.is_finite())
        {
            return Err(PivotFailure {
                column: self.begin[s] + k,
                non_finite: true,
            });
        }
        if let Err(LltError::NonPositivePivot { index }) = cholesky_in_place(
            top.rb_mut(),
            Default::default(),
            Par::Seq,
            MemStack::new(&mut scr.stack),
            Default::default(),
        ) {
            return Err(PivotFailure {
                column: self.begin[s] + index,
                non_finite: false,
            });
        }
        solve_lower_triangular_in_place(top.rb(), bot.transpose_mut(), Par::Seq);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::Side;
    use faer::sparse::linalg::cholesky::{
        CholeskySymbolicParams, SymbolicCholeskyRaw, SymmetricOrdering, factorize_symbolic_cholesky,
    };
    use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};

    /// A 3D grid (27-point stencil) SPD matrix ordered like one level of nested
    /// dissection: the half x < m, the half x > m (from x = nx − 1 down), then the plane
    /// x = m. Returns the upper
    /// and lower triangles (CSC: col_ptr, row_idx, values).
    #[allow(clippy::type_complexity)]
    fn dissected_grid(
        nx: usize,
        ny: usize,
        nz: usize,
    ) -> ((Vec<usize>, Vec<usize>), (Vec<usize>, Vec<usize>, Vec<f64>)) {
        let m = nx / 2;
        let mut cells: Vec<(usize, usize, usize)> = Vec::new();
        for part in 0..3 {
            // the second half from its far end, so both halves fill toward the plane
            let xs: Vec<usize> = if part == 1 {
                (0..nx).rev().collect()
            } else {
                (0..nx).collect()
            };
            for x in xs {
                let p = if x < m {
                    0
                } else if x > m {
                    1
                } else {
                    2
                };
                if p != part {
                    continue;
                }
                for y in 0..ny {
                    for z in 0..nz {
                        cells.push((x, y, z));
                    }
                }
            }
        }
        let n = cells.len();
        let mut index = std::collections::HashMap::new();
        for (k, c) in cells.iter().enumerate() {
            index.insert(*c, k);
        }
        let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
        for (j, &(x, y, z)) in cells.iter().enumerate() {
            for dx in -1i64..=1 {
                for dy in -1i64..=1 {
                    for dz in -1i64..=1 {
                        let (a, b, c) = (x as i64 + dx, y as i64 + dy, z as i64 + dz);
                        if a < 0 || b < 0 || c < 0 {
                            continue;
                        }
                        let Some(&i) = index.get(&(a as usize, b as usize, c as usize)) else {
                            continue;
                        };
                        let v = if i == j {
                            27.0 + (j % 7) as f64 * 0.1
                        } else {
                            -0.9 - 0.01 * ((i * 31 + j * 17) % 5) as f64
                        };
                        // symmetric: the value depends on the unordered pair
                        let v = if i == j {
                            v
                        } else {
                            -0.9 - 0.01 * ((i.min(j) * 31 + i.max(j) * 17) % 5) as f64
                        };
                        cols[j].push((i, v));
                    }
                }
            }
        }
        let (mut ucp, mut uri) = (vec![0], Vec::new());
        let (mut lcp, mut lri, mut lv) = (vec![0], Vec::new(), Vec::new());
        for col in cols.iter_mut() {
            col.sort_by_key(|e| e.0);
        }
        for (j, col) in cols.iter().enumerate() {
            for &(i, v) in col {
                if i <= j {
                    uri.push(i);
                }
                if i >= j {
                    lri.push(i);
                    lv.push(v);
                }
            }
            ucp.push(uri.len());
            lcp.push(lri.len());
        }
        ((ucp, uri), (lcp, lri, lv))
    }

    /// The two-thread factor equals faer's sequential one to round-off, on a matrix whose
    /// tree has two large subtrees and a top; a non-positive pivot in a bin or in the top
    /// is reported.
    #[test]
    fn tree_factor_matches_faer_and_detects_indefinite_matrices() {
        let ((ucp, uri), (lcp, lri, lv)) = dissected_grid(13, 9, 8);
        let n = ucp.len() - 1;
        let pat = SymbolicSparseColMatRef::new_checked(n, n, &ucp, None, &uri);
        let sym = factorize_symbolic_cholesky(
            pat,
            Side::Upper,
            SymmetricOrdering::Identity,
            CholeskySymbolicParams::default(),
        )
        .unwrap();
        let SymbolicCholeskyRaw::Supernodal(sn) = sym.raw() else {
            panic!("expected a supernodal structure");
        };
        let mut tree = TreeLlt::new(sn).unwrap();
        let (total, top, _) = tree.flops_split();
        assert!(top > 0.0 && top < 0.5 * total);
        assert!(tree.parallel_flops() < 0.75 * total, "no useful split");
        assert!(tree.bin.contains(&0) && tree.bin.contains(&1));
        let lower = SymbolicSparseColMatRef::new_checked(n, n, &lcp, None, &lri);
        let mut l_faer = vec![0.0; sym.len_val()];
        let mut stack =
            MemBuffer::new(sym.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()));
        sym.factorize_numeric_llt::<f64>(
            &mut l_faer,
            SparseColMatRef::new(lower, &lv),
            Side::Lower,
            Default::default(),
            Par::Seq,
            MemStack::new(&mut stack),
            Default::default(),
        )
        .unwrap();
        let mut l_tree = vec![f64::NAN; sym.len_val()];
        let a = LowerCsc {
            col_ptr: &lcp,
            row_idx: &lri,
            values: &lv,
        };
        tree.factor(a, &mut l_tree).expect("positive definite");
        let scale = l_faer.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let diff = l_faer
            .iter()
            .zip(&l_tree)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        assert!(
            diff <= 1e-13 * scale,
            "max |ΔL| = {diff:.2e} (scale {scale:.2e})"
        );
        // twice in a row (buffers reused) gives the same bits
        let mut again = vec![0.0; sym.len_val()];
        tree.factor(a, &mut again).expect("positive definite");
        assert!(
            again
                .iter()
                .zip(&l_tree)
                .all(|(x, y)| x.to_bits() == y.to_bits())
        );
        // a negative pivot in the first column (a bin) and in the last (the top)
        for col in [0, n - 1] {
            let mut bad = lv.clone();
            bad[lcp[col]] = -1.0;
            let a = LowerCsc {
                col_ptr: &lcp,
                row_idx: &lri,
                values: &bad,
            };
            let failure = tree
                .factor(a, &mut l_tree)
                .expect_err("not positive definite");
            assert_eq!(
                failure,
                PivotFailure {
                    column: col,
                    non_finite: false
                },
                "column {col}"
            );
        }
        // and the factor is still right afterwards
        tree.factor(a, &mut l_tree).expect("positive definite");
        assert!(
            l_tree
                .iter()
                .zip(&l_faer)
                .all(|(x, y)| (x - y).abs() <= 1e-13 * scale)
        );
    }
}
