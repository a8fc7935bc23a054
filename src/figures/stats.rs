//! Uncertainty of the figures' comparisons: every realization's current for a stimulus,
//! its peaks in a window, and paired differences between two stimuli on the same channel
//! populations (the populations are seeded, so realization k of one stimulus is the same
//! worm as realization k of another).
//!
//! A comparison is *decided* when its paired mean difference lies beyond
//! [`DECIDED_SE`] standard errors of zero; a check that needs a sign (on-peak larger,
//! peak rising with p) passes only when the sign is decided, and one that needs equality
//! passes when the difference is small against the compared size, decided or not.

use super::fig3::window_peak_of;
use super::{FigureContext, FigureError};
use crate::channels::Ensemble;
use crate::predict::PredictError;
use crate::scene::Scene;

/// How many standard errors a paired difference must lie from zero to be decided.
pub const DECIDED_SE: f64 = 2.0;

/// Every realization's current (pA per sample) of `scene` for the depth stimulus
/// `depth_um` (µm at `rate_hz`): the context's ensemble options and populations, as
/// [`FigureContext::predict`] uses them, with `realizations` overriding the run's.
pub fn realization_currents(
    ctx: &mut FigureContext,
    scene: &Scene,
    depth_um: &[f64],
    rate_hz: f64,
    realizations: Option<usize>,
    what: &str,
) -> Result<Vec<Vec<f64>>, FigureError> {
    Ok(realization_run(ctx, scene, depth_um, rate_hz, realizations, what)?.currents)
}

/// What [`realization_run`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct RealizationRun {
    /// Each realization's current, pA per sample.
    pub currents: Vec<Vec<f64>>,
    /// Each realization's number of channels the stimulus drove at least half open (open
    /// probability moved by ≥ 0.5 from rest at some sample).
    pub driven_half_open: Vec<f64>,
}

/// [`realization_currents`] with the count of channels each realization's stimulus drove
/// half open.
pub fn realization_run(
    ctx: &mut FigureContext,
    scene: &Scene,
    depth_um: &[f64],
    rate_hz: f64,
    realizations: Option<usize>,
    what: &str,
) -> Result<RealizationRun, FigureError> {
    let lib = ctx.library(&scene.mechanics, what)?;
    ctx.say(&format!("predict {what}"));
    let err = |source: PredictError| FigureError::Predict {
        what: what.to_string(),
        source,
    };
    if let Some(w) = depth_um.iter().find(|w| !w.is_finite()) {
        return Err(err(PredictError::Stimulus(format!("depth sample {w}"))));
    }
    lib.validate().map_err(|e| err(e.into()))?;
    let opts = ctx.predict_options(&lib, realizations, false);
    let mut ensemble =
        Ensemble::new(scene, &lib, rate_hz, &opts.ensemble).map_err(|e| err(e.into()))?;
    let currents = ensemble
        .step_block(depth_um, false)
        .into_iter()
        .map(|b| b.current_pa)
        .collect();
    let driven_half_open = ensemble
        .realizations()
        .iter()
        .map(|r| r.responding_channels(0.5))
        .collect();
    Ok(RealizationRun {
        currents,
        driven_half_open,
    })
}

/// The mean over realizations at each sample.
pub fn mean_trace(currents: &[Vec<f64>]) -> Vec<f64> {
    let n = currents.len().max(1) as f64;
    let len = currents.first().map_or(0, Vec::len);
    (0..len)
        .map(|s| currents.iter().map(|c| c[s]).sum::<f64>() / n)
        .collect()
}

/// The SD over realizations at each sample (0 with one realization).
pub fn sd_trace(currents: &[Vec<f64>]) -> Vec<f64> {
    let len = currents.first().map_or(0, Vec::len);
    (0..len)
        .map(|s| {
            let v: Vec<f64> = currents.iter().map(|c| c[s]).collect();
            mean_sd(&v).1
        })
        .collect()
}

/// Each realization's inward peak in [`from_ms`, `to_ms`) ([`window_peak_of`]), pA.
pub fn peaks_in(currents: &[Vec<f64>], rate_hz: f64, from_ms: f64, to_ms: f64) -> Vec<f64> {
    currents
        .iter()
        .map(|c| window_peak_of(c, rate_hz, from_ms, to_ms))
        .collect()
}

/// Mean and sample SD of `v` (SD 0 with fewer than two values; mean 0 when empty).
pub fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len();
    if n == 0 {
        return (0.0, 0.0);
    }
    let m = v.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return (m, 0.0);
    }
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1) as f64;
    (m, var.sqrt())
}

/// A paired difference a − b over the same realizations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Paired {
    /// Mean of a_k − b_k.
    pub mean: f64,
    /// Its standard error, SD(a_k − b_k)/√n.
    pub se: f64,
    /// Number of pairs.
    pub n: usize,
}

impl Paired {
    /// The paired difference of `a` and `b` (the shorter length is used).
    pub fn of(a: &[f64], b: &[f64]) -> Paired {
        let d: Vec<f64> = a.iter().zip(b).map(|(a, b)| a - b).collect();
        let (mean, sd) = mean_sd(&d);
        Paired {
            mean,
            se: sd / (d.len().max(1) as f64).sqrt(),
            n: d.len(),
        }
    }

    /// Mean over its standard error (±∞ for an exact nonzero difference, 0 for none).
    pub fn z(&self) -> f64 {
        if self.se > 0.0 {
            self.mean / self.se
        } else if self.mean == 0.0 {
            0.0
        } else {
            self.mean.signum() * f64::INFINITY
        }
    }

    /// Whether a − b > 0 is decided: the mean beyond [`DECIDED_SE`] standard errors.
    pub fn positive(&self) -> bool {
        self.n >= 2 && self.z() > DECIDED_SE
    }

    /// Whether a − b < 0 is decided.
    pub fn negative(&self) -> bool {
        self.n >= 2 && self.z() < -DECIDED_SE
    }

    /// "+1.23 ± 0.45" (mean ± SE, `digits` decimals).
    pub fn text(&self, digits: usize) -> String {
        format!("{} ± {}", signed(self.mean, digits), plain(self.se, digits))
    }
}

/// `x` with `digits` decimals and an explicit sign, never "−0.00".
pub fn signed(x: f64, digits: usize) -> String {
    let s = plain(x, digits);
    if s.starts_with('-') {
        s
    } else {
        format!("+{s}")
    }
}

/// `x` with `digits` decimals, "0.00" rather than "-0.00".
pub fn plain(x: f64, digits: usize) -> String {
    let s = format!("{x:.digits$}");
    if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
        s[1..].to_string()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paired_difference_is_the_textbook_paired_t_statistic() {
        // Worked by hand: differences 1, 2, 3, 4 → mean 2.5, SD √(5/3), SE √(5/3)/2.
        let a = [11.0, 12.0, 13.0, 14.0];
        let b = [10.0, 10.0, 10.0, 10.0];
        let p = Paired::of(&a, &b);
        assert_eq!(p.n, 4);
        assert!((p.mean - 2.5).abs() < 1e-12);
        let se = (5.0f64 / 3.0).sqrt() / 2.0;
        assert!((p.se - se).abs() < 1e-12);
        assert!((p.z() - 2.5 / se).abs() < 1e-12);
        assert!(p.positive() && !p.negative());
        // A shared offset per realization cancels: the same worm on both sides.
        let a2 = [1.0, 101.0, 201.0, 301.0];
        let b2 = [0.9, 100.9, 200.9, 300.9];
        let q = Paired::of(&a2, &b2);
        assert!(q.positive(), "{q:?}");
        // An unpaired reading of the same numbers would be undecided.
        let (ma, sa) = mean_sd(&a2);
        let (mb, sb) = mean_sd(&b2);
        assert!((ma - mb) / ((sa * sa + sb * sb) / 4.0).sqrt() < 0.01);
        // Differences straddling zero are undecided.
        let r = Paired::of(&[1.0, -1.0, 1.0, -1.0], &[0.0; 4]);
        assert!(!r.positive() && !r.negative());
        assert!(
            !Paired::of(&[1.0], &[0.0]).positive(),
            "one pair decides nothing"
        );
    }

    #[test]
    fn numbers_never_print_as_negative_zero() {
        assert_eq!(plain(-0.0004, 2), "0.00");
        assert_eq!(plain(-0.004, 2), "0.00");
        assert_eq!(plain(-0.006, 2), "-0.01");
        assert_eq!(signed(-0.0001, 1), "+0.0");
        assert_eq!(signed(0.26, 1), "+0.3");
        assert_eq!(signed(-1.5, 1), "-1.5");
    }

    #[test]
    fn traces_mean_and_sd_per_sample() {
        let c = vec![vec![1.0, 2.0], vec![3.0, 2.0]];
        assert_eq!(mean_trace(&c), vec![2.0, 2.0]);
        let sd = sd_trace(&c);
        assert!((sd[0] - 2f64.sqrt()).abs() < 1e-12 && sd[1] == 0.0);
        assert_eq!(mean_sd(&[]), (0.0, 0.0));
    }
}
