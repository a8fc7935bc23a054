//! A min/max pyramid over one trace, so the extent of any sample range — one chart
//! column — is found in O(fan-out × levels) instead of O(samples).
//!
//! Level `k` (k ≥ 1) holds the (min, max) of consecutive blocks of `FANOUT^k` samples; level
//! 0 is the samples themselves. A range query covers the whole blocks it contains at the
//! coarsest level that fits and recurses into the finer levels only for its two ragged
//! ends, so a column of a zoomed-out view of 10^6 samples costs about a hundred
//! comparisons. The pyramid grows in place ([`MinMaxPyramid::push`]) for live streams.
//! Non-finite samples are ignored (a column of only NaN has no extent).

/// Samples per block at level 1; each further level multiplies the block by this.
pub(crate) const FANOUT: usize = 8;

/// Min/max pyramid over a trace of samples.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MinMaxPyramid {
    raw: Vec<f64>,
    /// `levels[k]` has blocks of `FANOUT^(k+1)` samples.
    levels: Vec<Vec<(f64, f64)>>,
}

/// The (min, max) of two extents.
fn merge(a: Option<(f64, f64)>, b: (f64, f64)) -> Option<(f64, f64)> {
    if b.0 > b.1 {
        return a; // empty block (only non-finite samples)
    }
    Some(match a {
        None => b,
        Some((lo, hi)) => (lo.min(b.0), hi.max(b.1)),
    })
}

const EMPTY: (f64, f64) = (f64::INFINITY, f64::NEG_INFINITY);

impl MinMaxPyramid {
    /// Builds the pyramid over `samples`.
    pub fn new(samples: Vec<f64>) -> Self {
        let mut p = MinMaxPyramid {
            raw: samples,
            levels: Vec::new(),
        };
        // A level exists while the one below has more than one block's worth.
        while (if p.levels.is_empty() {
            p.raw.len()
        } else {
            p.levels[p.levels.len() - 1].len()
        }) > FANOUT
        {
            let built = p.build_level(p.levels.len());
            p.levels.push(built);
        }
        p
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.raw.len()
    }

    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.raw.is_empty()
    }

    /// The samples.
    pub fn samples(&self) -> &[f64] {
        &self.raw
    }

    /// Appends samples, updating every level (amortised O(levels) per sample).
    pub fn push(&mut self, samples: &[f64]) {
        for &v in samples {
            let i = self.raw.len();
            self.raw.push(v);
            let ext = if v.is_finite() { (v, v) } else { EMPTY };
            let mut block = FANOUT;
            let mut level = 0;
            loop {
                if level == self.levels.len() {
                    // A new level is needed once the level below has more than one block.
                    let below = if level == 0 {
                        self.raw.len()
                    } else {
                        self.levels[level - 1].len()
                    };
                    if below <= FANOUT {
                        break;
                    }
                    // Build it from the level below (or the samples).
                    let built = self.build_level(level);
                    self.levels.push(built);
                } else {
                    let idx = i / block;
                    let lvl = &mut self.levels[level];
                    if idx == lvl.len() {
                        lvl.push(ext);
                    } else if let Some(last) = lvl.last_mut()
                        && ext.0 <= ext.1
                    {
                        last.0 = last.0.min(ext.0);
                        last.1 = last.1.max(ext.1);
                    }
                }
                level += 1;
                block *= FANOUT;
            }
        }
    }

    fn build_level(&self, level: usize) -> Vec<(f64, f64)> {
        if level == 0 {
            self.raw
                .chunks(FANOUT)
                .map(|c| {
                    c.iter()
                        .filter(|v| v.is_finite())
                        .fold(EMPTY, |(lo, hi), &v| (lo.min(v), hi.max(v)))
                })
                .collect()
        } else {
            self.levels[level - 1]
                .chunks(FANOUT)
                .map(|c| {
                    c.iter()
                        .fold(EMPTY, |(lo, hi), &(a, b)| (lo.min(a), hi.max(b)))
                })
                .collect()
        }
    }

    /// The (min, max) of samples `a..b` (clamped to the trace), ignoring non-finite ones;
    /// `None` when the range holds no finite sample.
    pub fn range(&self, a: usize, b: usize) -> Option<(f64, f64)> {
        let b = b.min(self.raw.len());
        if a >= b {
            return None;
        }
        self.query(self.levels.len(), a, b, None)
    }

    fn query(
        &self,
        level: usize,
        a: usize,
        b: usize,
        acc: Option<(f64, f64)>,
    ) -> Option<(f64, f64)> {
        if a >= b {
            return acc;
        }
        if level == 0 {
            return self.raw[a..b]
                .iter()
                .filter(|v| v.is_finite())
                .fold(acc, |acc, &v| merge(acc, (v, v)));
        }
        let bs = FANOUT.pow(level as u32);
        let a2 = a.div_ceil(bs) * bs;
        let b2 = (b / bs) * bs;
        if a2 >= b2 {
            return self.query(level - 1, a, b, acc);
        }
        let mut acc = self.query(level - 1, a, a2, acc);
        for &blk in &self.levels[level - 1][a2 / bs..b2 / bs] {
            acc = merge(acc, blk);
        }
        self.query(level - 1, b2, b, acc)
    }

    /// Extents of `ncols` equal columns spanning the fractional sample positions
    /// `x0..x1`. Column `c` covers samples `floor(x_c) ..= floor(x_{c+1})`, so neighbouring
    /// columns share their boundary sample and a line drawn from the extents has no gaps,
    /// zoomed in or out.
    pub fn columns(&self, x0: f64, x1: f64, ncols: usize) -> Vec<Option<(f64, f64)>> {
        let n = self.raw.len();
        let mut out = Vec::with_capacity(ncols);
        if n == 0 || ncols == 0 || x1.partial_cmp(&x0) != Some(std::cmp::Ordering::Greater) {
            out.resize(ncols, None);
            return out;
        }
        let step = (x1 - x0) / ncols as f64;
        for c in 0..ncols {
            let xa = x0 + step * c as f64;
            let xb = x0 + step * (c + 1) as f64;
            if xb < 0.0 || xa > (n - 1) as f64 {
                out.push(None);
                continue;
            }
            let a = xa.max(0.0).floor() as usize;
            let b = (xb.max(0.0).floor() as usize).min(n - 1);
            out.push(self.range(a, b.max(a) + 1));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn brute(s: &[f64], a: usize, b: usize) -> Option<(f64, f64)> {
        let b = b.min(s.len());
        s.get(a..b)?
            .iter()
            .filter(|v| v.is_finite())
            .fold(None, |acc, &v| merge(acc, (v, v)))
    }

    /// Levels built independently: chunk the level below until it fits in one block.
    fn batch_levels(s: &[f64]) -> Vec<Vec<(f64, f64)>> {
        let mut levels: Vec<Vec<(f64, f64)>> = Vec::new();
        let mut below: Vec<Option<(f64, f64)>> =
            s.iter().map(|&v| v.is_finite().then_some((v, v))).collect();
        while below.len() > FANOUT {
            let next: Vec<Option<(f64, f64)>> = below
                .chunks(FANOUT)
                .map(|c| c.iter().flatten().fold(None, |acc, &e| merge(acc, e)))
                .collect();
            levels.push(next.iter().map(|e| e.unwrap_or(EMPTY)).collect());
            below = next;
        }
        levels
    }

    proptest! {
        #[test]
        fn range_matches_brute_force(
            samples in proptest::collection::vec(-1e3f64..1e3, 0..3000),
            a in 0usize..3100, len in 0usize..3100,
        ) {
            let p = MinMaxPyramid::new(samples.clone());
            prop_assert_eq!(p.range(a, a + len), brute(&samples, a, a + len));
        }

        #[test]
        fn incremental_push_equals_batch_build(
            samples in proptest::collection::vec(-1e3f64..1e3, 0..2000),
            cut in 0usize..2000,
        ) {
            let cut = cut.min(samples.len());
            let mut p = MinMaxPyramid::new(samples[..cut].to_vec());
            p.push(&samples[cut..]);
            prop_assert_eq!(&p.levels, &batch_levels(&samples));
            prop_assert_eq!(p.samples(), &samples[..]);
            prop_assert_eq!(&MinMaxPyramid::new(samples.clone()).levels, &batch_levels(&samples));
        }
    }

    #[test]
    fn ignores_nan_and_reports_empty() {
        let p = MinMaxPyramid::new(vec![f64::NAN, 2.0, f64::NAN, -1.0]);
        assert_eq!(p.range(0, 4), Some((-1.0, 2.0)));
        assert_eq!(p.range(0, 1), None);
        assert_eq!(p.range(3, 2), None);
        assert_eq!(MinMaxPyramid::new(vec![]).range(0, 10), None);
    }

    #[test]
    fn million_sample_columns_are_exact() {
        let n = 1_000_000;
        let s: Vec<f64> = (0..n)
            .map(|i| ((i as f64) * 0.001).sin() * (i % 7) as f64)
            .collect();
        let p = MinMaxPyramid::new(s.clone());
        let cols = p.columns(0.0, (n - 1) as f64, 400);
        assert_eq!(cols.len(), 400);
        let step = (n - 1) as f64 / 400.0;
        for (c, col) in cols.iter().enumerate() {
            let a = (step * c as f64).floor() as usize;
            let b = (step * (c + 1) as f64).floor() as usize;
            assert_eq!(*col, brute(&s, a, b + 1), "column {c}");
        }
    }

    #[test]
    fn zoomed_in_columns_connect_steps() {
        // A step between samples 1 and 2; 8 columns over 4 samples.
        let p = MinMaxPyramid::new(vec![0.0, 0.0, 1.0, 1.0]);
        let cols = p.columns(0.0, 4.0, 8);
        // The column that straddles the edge spans both levels.
        assert!(cols.contains(&Some((0.0, 1.0))));
        assert_eq!(cols[0], Some((0.0, 0.0)));
        assert_eq!(cols[6], Some((1.0, 1.0)));
        assert_eq!(cols[7], None); // past the last sample
    }
}
