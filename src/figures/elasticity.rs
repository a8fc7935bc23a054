//! Elasticities d ln(metric)/d ln(parameter) by paired central differences, with
//! jackknife standard errors over the realizations of the channel population.
//!
//! A metric of a parameter setting is computed from the mean over realizations of its
//! stimuli's currents. The + and − settings use the same populations (the same seed), so
//! realization k is the same worm in both; deleting realization k from both and
//! recomputing gives the paired leave-one-out estimates whose spread is the jackknife
//! standard error (Efron & Tibshirani 1993, ch. 11). For the mean of n values this error
//! is the sample SD over √n exactly.

/// An estimate with its standard error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The estimate from all realizations.
    pub value: f64,
    /// Its jackknife standard error (0 with one realization).
    pub se: f64,
}

impl Estimate {
    /// Whether the estimate lies beyond `k` standard errors of zero.
    pub fn decided(&self, k: f64) -> bool {
        self.value.abs() > k * self.se
    }

    /// Decimals that show this estimate's error with at least one significant digit:
    /// 2 to 4 ([`digits_for`]).
    pub fn digits(&self) -> usize {
        digits_for(self.se)
    }

    /// `value ± se` with `digits` decimals and a true minus sign.
    pub fn text(&self, digits: usize) -> String {
        format!(
            "{} ± {:.digits$}",
            super::plot::tick_label_fixed(self.value, digits),
            self.se
        )
    }
}

/// Decimals (2 to 4) that show a standard error `se` with at least one significant digit.
pub fn digits_for(se: f64) -> usize {
    if se > 0.0 && se.is_finite() {
        (-se.log10().floor()).clamp(2.0, 4.0) as usize
    } else {
        2
    }
}

/// A metric's value on every leave-one-out subset of one parameter setting: `all` from
/// every realization, `without[k]` with realization k left out. `None` where the metric
/// is undefined (a peak that never halves, a non-positive value under a logarithm).
#[derive(Debug, Clone, PartialEq)]
pub struct LeaveOneOut {
    /// From every realization.
    pub all: Option<f64>,
    /// With realization k left out, one per realization.
    pub without: Vec<Option<f64>>,
}

impl LeaveOneOut {
    /// Evaluates `stat` on every subset: `stat(None)` uses every realization,
    /// `stat(Some(k))` leaves realization k out.
    pub fn of(n: usize, stat: impl Fn(Option<usize>) -> Option<f64>) -> LeaveOneOut {
        LeaveOneOut {
            all: stat(None),
            without: (0..n).map(|k| stat(Some(k))).collect(),
        }
    }

    /// The jackknife estimate of the metric itself.
    pub fn estimate(&self) -> Option<Estimate> {
        jackknife(self.all, &self.without)
    }
}

/// The jackknife estimate from the full-sample value and the leave-one-out values:
/// SE² = (n − 1)/n Σ (θ₋ₖ − θ̄)². `None` if any value is missing or not finite.
pub fn jackknife(all: Option<f64>, without: &[Option<f64>]) -> Option<Estimate> {
    let value = all.filter(|v| v.is_finite())?;
    let loo: Vec<f64> = without
        .iter()
        .map(|v| v.filter(|x| x.is_finite()))
        .collect::<Option<_>>()?;
    let n = loo.len();
    if n < 2 {
        return Some(Estimate { value, se: 0.0 });
    }
    let mean = loo.iter().sum::<f64>() / n as f64;
    let ss: f64 = loo.iter().map(|t| (t - mean) * (t - mean)).sum();
    Some(Estimate {
        value,
        se: ((n - 1) as f64 / n as f64 * ss).sqrt(),
    })
}

/// ln of a positive value; `None` for anything else.
fn ln_pos(v: Option<f64>) -> Option<f64> {
    v.filter(|x| *x > 0.0 && x.is_finite()).map(f64::ln)
}

/// The central-difference elasticity (ln m₊ − ln m₋) / `ln_step` of a metric from its
/// values at the + and − settings, paired realization by realization, with its
/// jackknife SE. `ln_step` = ln(θ₊/θ₋) of the parameter (ln((1+h)/(1−h)) for ±h); with
/// `ln_step` = 1 it is the log ratio of the two settings itself (a switch such as the mesh
/// preset). `None` where a value is missing or not positive, or the settings have
/// different realization counts.
pub fn elasticity(plus: &LeaveOneOut, minus: &LeaveOneOut, ln_step: f64) -> Option<Estimate> {
    if plus.without.len() != minus.without.len() || ln_step == 0.0 || !ln_step.is_finite() {
        return None;
    }
    let e = |a: Option<f64>, b: Option<f64>| Some((ln_pos(a)? - ln_pos(b)?) / ln_step);
    let without: Vec<Option<f64>> = plus
        .without
        .iter()
        .zip(&minus.without)
        .map(|(a, b)| e(*a, *b))
        .collect();
    jackknife(e(plus.all, minus.all), &without)
}

/// ln(θ₊/θ₋) of a central difference of relative size ±`h` (0 < h < 1).
pub fn ln_step(h: f64) -> f64 {
    ((1.0 + h) / (1.0 - h)).ln()
}

/// The mean over realizations of `traces` (one per realization, equal lengths), leaving
/// realization `drop` out; from their per-sample `sum`.
pub fn mean_without(sum: &[f64], traces: &[Vec<f64>], drop: Option<usize>) -> Vec<f64> {
    match drop.and_then(|k| traces.get(k)) {
        Some(t) if traces.len() > 1 => {
            let d = (traces.len() - 1) as f64;
            sum.iter().zip(t).map(|(s, x)| (s - x) / d).collect()
        }
        _ => {
            let d = traces.len().max(1) as f64;
            sum.iter().map(|s| s / d).collect()
        }
    }
}

/// The per-sample sum over realizations.
pub fn sum_trace(traces: &[Vec<f64>]) -> Vec<f64> {
    let len = traces.first().map_or(0, Vec::len);
    let mut out = vec![0.0; len];
    for t in traces {
        for (o, x) in out.iter_mut().zip(t) {
            *o += x;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic spread of realization factors in [0.5, 1.5).
    fn factors(n: usize) -> Vec<f64> {
        (0..n)
            .map(|k| 0.5 + ((k as f64 * 0.618_034) % 1.0))
            .collect()
    }

    #[test]
    fn jackknife_of_a_mean_is_the_standard_error() {
        let x = factors(12);
        let n = x.len() as f64;
        let mean = x.iter().sum::<f64>() / n;
        let sd = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        let loo = LeaveOneOut::of(x.len(), |drop| {
            let s: f64 = x
                .iter()
                .enumerate()
                .filter(|(k, _)| Some(*k) != drop)
                .map(|(_, v)| v)
                .sum();
            Some(s / if drop.is_some() { n - 1.0 } else { n })
        });
        let e = loo.estimate().unwrap();
        assert!((e.value - mean).abs() < 1e-12);
        assert!(
            (e.se - sd / n.sqrt()).abs() < 1e-12,
            "{} vs {}",
            e.se,
            sd / n.sqrt()
        );
    }

    /// A metric that is c_k θ^α per realization, averaged: its elasticity is α exactly at
    /// any step, and the paired populations leave no spread.
    #[test]
    fn power_law_elasticity_is_its_exponent_with_zero_error() {
        let c = factors(16);
        let alpha = -1.7;
        let h = 0.15;
        let theta = 3.0;
        let traces = |t: f64| -> Vec<Vec<f64>> {
            c.iter()
                .map(|ck| vec![ck * t.powf(alpha), 2.0 * ck * t.powf(alpha)])
                .collect()
        };
        let setting = |t: f64| {
            let tr = traces(t);
            let sum = sum_trace(&tr);
            LeaveOneOut::of(tr.len(), |drop| {
                let m = mean_without(&sum, &tr, drop);
                Some(m[1])
            })
        };
        let e = elasticity(
            &setting(theta * (1.0 + h)),
            &setting(theta * (1.0 - h)),
            ln_step(h),
        )
        .unwrap();
        assert!((e.value - alpha).abs() < 1e-12, "{}", e.value);
        assert!(e.se < 1e-12, "{}", e.se);
        assert!(e.decided(2.0));
    }

    /// m = e^θ: d ln m / d ln θ = θ; the central difference gives θ·2h/ln((1+h)/(1−h)),
    /// which is θ(1 − h²/3 + O(h⁴)).
    #[test]
    fn central_difference_of_an_exponential_has_the_known_truncation() {
        let theta: f64 = 2.5;
        let h = 0.1;
        let one = |t: f64| LeaveOneOut {
            all: Some(t.exp()),
            without: vec![Some(t.exp()); 4],
        };
        let e = elasticity(&one(theta * (1.0 + h)), &one(theta * (1.0 - h)), ln_step(h)).unwrap();
        let expect = theta * 2.0 * h / ln_step(h);
        assert!((e.value - expect).abs() < 1e-12);
        assert!((e.value - theta).abs() / theta < h * h / 3.0 * 1.1);
        assert!((e.value - theta).abs() / theta > h * h / 3.0 * 0.9);
    }

    /// Independent noise on the + and − runs: the elasticity's SE grows with it, and a
    /// zero true elasticity is not decided.
    #[test]
    fn noise_without_a_trend_is_not_decided() {
        let c = factors(32);
        let noisy = |phase: f64| {
            let v: Vec<f64> = c
                .iter()
                .enumerate()
                .map(|(k, x)| x * (1.0 + 0.3 * ((k as f64 + phase) * 2.1).sin()))
                .collect();
            let tr: Vec<Vec<f64>> = v.iter().map(|x| vec![*x]).collect();
            let sum = sum_trace(&tr);
            LeaveOneOut::of(tr.len(), |drop| Some(mean_without(&sum, &tr, drop)[0]))
        };
        let e = elasticity(&noisy(0.0), &noisy(0.0), ln_step(0.1)).unwrap();
        assert!(e.value.abs() < 1e-12 && e.se < 1e-12, "identical runs");
        let e = elasticity(&noisy(0.0), &noisy(1.3), ln_step(0.1)).unwrap();
        assert!(e.se > 0.1, "{e:?}");
        assert!(!e.decided(2.0), "{e:?}");
    }

    #[test]
    fn errors_keep_a_significant_digit() {
        assert_eq!(digits_for(0.04), 2);
        assert_eq!(digits_for(0.002), 3);
        assert_eq!(digits_for(0.0002), 4);
        assert_eq!(digits_for(1e-9), 4);
        assert_eq!(digits_for(0.0), 2);
        assert_eq!(digits_for(3.0), 2);
    }

    #[test]
    fn undefined_metrics_give_none_not_nan() {
        let bad = LeaveOneOut {
            all: Some(-1.0),
            without: vec![Some(-1.0); 3],
        };
        let good = LeaveOneOut {
            all: Some(1.0),
            without: vec![Some(1.0); 3],
        };
        assert!(elasticity(&bad, &good, ln_step(0.1)).is_none());
        let short = LeaveOneOut {
            all: Some(1.0),
            without: vec![Some(1.0); 2],
        };
        assert!(elasticity(&good, &short, ln_step(0.1)).is_none());
        let missing = LeaveOneOut {
            all: Some(1.0),
            without: vec![Some(1.0), None, Some(1.0)],
        };
        assert!(elasticity(&good, &missing, ln_step(0.1)).is_none());
    }
}
