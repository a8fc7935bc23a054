//! The piezo command filter: an analog low-pass Bessel filter (the rig's LPF-8, 8 poles,
//! 2.5 kHz), and its exact discretization for a sampled command.
//!
//! **Normalization.** Lab filters (Warner LPF-8, Frequency Devices) quote the corner
//! frequency of a Bessel filter as its −3 dB point, not the frequency that normalizes the
//! group delay; so do we: the analog prototype's poles are scaled so that |H(j 2π f_c)|² = ½.
//!
//! **Discretization.** The DAC holds each command sample for one sample interval before the
//! analog filter sees it, so the filter's input is a staircase (zero-order hold). Integrating
//! the filter's state-space model exactly over one interval with a held input,
//! `x[n+1] = e^{AT} x[n] + A⁻¹(e^{AT} − I) B u[n]`, gives the analog output **exactly** at
//! the sample times, at any sample rate — no frequency warping, unlike a bilinear transform.
//! The output at sample n is `C x[n]` (the filter has no direct feed-through), so it depends
//! on commands up to sample n − 1.
//!
//! The state-space model is the cascade of second-order sections (and one first-order
//! section for an odd order), one per conjugate pole pair, each with states scaled by its
//! natural frequency so the matrix is well conditioned.

use nalgebra::{Complex, DMatrix};

use super::RigError;

/// Largest filter order accepted.
pub const MAX_POLES: usize = 12;

/// Poles of the analog Bessel low-pass prototype of order `n`, normalized to −3 dB at
/// ω = 1 rad/s, in order of increasing imaginary part magnitude (upper-half-plane member of
/// each pair first, then the real pole for odd `n`).
pub fn bessel_poles(n: usize) -> Result<Vec<Complex<f64>>, RigError> {
    check_poles(n)?;
    let coeffs = reverse_bessel_coefficients(n);
    let roots = polynomial_roots(&coeffs);
    // −3 dB frequency of H(s) = θ(0)/θ(s) with the unscaled roots, by bisection on |H|².
    let gain2 = |w: f64| -> f64 {
        let mut den = Complex::new(1.0, 0.0);
        let mut num = Complex::new(1.0, 0.0);
        for r in &roots {
            den *= Complex::new(0.0, w) - r;
            num *= -r;
        }
        (num / den).norm_sqr()
    };
    let (mut lo, mut hi) = (1e-3_f64, 1e3_f64);
    for _ in 0..200 {
        let mid = (lo * hi).sqrt();
        if gain2(mid) > 0.5 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let w3 = (lo * hi).sqrt();
    let mut poles: Vec<Complex<f64>> = roots
        .iter()
        .map(|r| r / w3)
        .filter(|p| p.im >= -1e-9)
        .collect();
    poles.sort_by(|a, b| b.im.abs().total_cmp(&a.im.abs()));
    Ok(poles)
}

fn check_poles(n: usize) -> Result<(), RigError> {
    if (1..=MAX_POLES).contains(&n) {
        Ok(())
    } else {
        Err(RigError::Filter {
            what: "command_filter_poles",
            value: n as f64,
            expected: format!("expected 1 ≤ poles ≤ {MAX_POLES}"),
        })
    }
}

/// Coefficients a_k (of s^k, k = 0..n) of the reverse Bessel polynomial
/// θ_n(s) = Σ (2n−k)! / (2^{n−k} k! (n−k)!) s^k.
fn reverse_bessel_coefficients(n: usize) -> Vec<f64> {
    let fact = |m: usize| -> f64 { (1..=m).map(|i| i as f64).product() };
    (0..=n)
        .map(|k| fact(2 * n - k) / (2f64.powi((n - k) as i32) * fact(k) * fact(n - k)))
        .collect()
}

/// All roots of a real polynomial (coefficients from s⁰ up), by the Aberth–Ehrlich method
/// followed by Newton polishing.
fn polynomial_roots(coeffs: &[f64]) -> Vec<Complex<f64>> {
    let n = coeffs.len() - 1;
    let lead = coeffs[n];
    let monic: Vec<f64> = coeffs.iter().map(|c| c / lead).collect();
    let eval = |z: Complex<f64>| -> (Complex<f64>, Complex<f64>) {
        let mut p = Complex::new(0.0, 0.0);
        let mut dp = Complex::new(0.0, 0.0);
        for &c in monic.iter().rev() {
            dp = dp * z + p;
            p = p * z + c;
        }
        (p, dp)
    };
    // Start on a circle of the roots' geometric-mean radius, off the real axis.
    let radius = monic[0].abs().powf(1.0 / n as f64);
    let mut z: Vec<Complex<f64>> = (0..n)
        .map(|k| {
            let angle = 2.0 * std::f64::consts::PI * (k as f64 + 0.25) / n as f64 + 0.4;
            Complex::from_polar(radius, angle)
        })
        .collect();
    for _ in 0..500 {
        let mut max_step = 0.0_f64;
        for i in 0..n {
            let (p, dp) = eval(z[i]);
            if p.norm() == 0.0 {
                continue;
            }
            let ratio = p / dp;
            let mut sum = Complex::new(0.0, 0.0);
            for j in 0..n {
                if j != i {
                    sum += Complex::new(1.0, 0.0) / (z[i] - z[j]);
                }
            }
            let step = ratio / (Complex::new(1.0, 0.0) - ratio * sum);
            z[i] -= step;
            max_step = max_step.max(step.norm() / z[i].norm().max(1e-300));
        }
        if max_step < 1e-15 {
            break;
        }
    }
    for zi in z.iter_mut() {
        for _ in 0..3 {
            let (p, dp) = eval(*zi);
            if dp.norm() > 0.0 {
                *zi -= p / dp;
            }
        }
        if zi.im.abs() < 1e-12 * zi.norm() {
            zi.im = 0.0;
        }
    }
    z
}

/// The continuous-time state-space model (A, B, C) of a cascade of sections with the given
/// poles (upper-half-plane members of pairs, plus real poles), unit DC gain, states scaled.
fn cascade_state_space(poles: &[Complex<f64>], omega_c: f64) -> (DMatrix<f64>, Vec<f64>, Vec<f64>) {
    let n: usize = poles
        .iter()
        .map(|p| if p.im.abs() > 0.0 { 2 } else { 1 })
        .sum();
    let mut a = DMatrix::<f64>::zeros(n, n);
    let mut b = vec![0.0; n];
    let mut c = vec![0.0; n];
    let mut row = 0;
    let mut prev_out: Option<usize> = None;
    for p in poles {
        let p = p * omega_c;
        // Input of this section: the previous section's output state, or u for the first.
        let feed = |a: &mut DMatrix<f64>, b: &mut [f64], target: usize, gain: f64| match prev_out {
            Some(k) => a[(target, k)] += gain,
            None => b[target] += gain,
        };
        if p.im.abs() > 0.0 {
            // H = w²/(s² + 2ζw s + w²): x1' = w x2, x2' = −w x1 − 2ζw x2 + w u, y = x1.
            let w = p.norm();
            let two_zeta_w = -2.0 * p.re;
            a[(row, row + 1)] = w;
            a[(row + 1, row)] = -w;
            a[(row + 1, row + 1)] = -two_zeta_w;
            feed(&mut a, &mut b, row + 1, w);
            prev_out = Some(row);
            row += 2;
        } else {
            // H = w/(s + w): x' = −w x + w u.
            let w = -p.re;
            a[(row, row)] = -w;
            feed(&mut a, &mut b, row, w);
            prev_out = Some(row);
            row += 1;
        }
    }
    if let Some(k) = prev_out {
        c[k] = 1.0;
    }
    (a, b, c)
}

/// An analog Bessel low-pass filter discretized exactly for a zero-order-held input.
///
/// Create one per sample rate with [`CommandFilter::new`]; run samples through
/// [`CommandFilter::filter`] (a whole sweep, starting at rest at its first value) or one at a
/// time with [`CommandFilter::reset`] and [`CommandFilter::step`].
#[derive(Debug, Clone)]
pub struct CommandFilter {
    n: usize,
    /// e^{AT}, row-major n×n.
    ad: Vec<f64>,
    /// A⁻¹(e^{AT} − I) B.
    bd: Vec<f64>,
    /// Output row.
    c: Vec<f64>,
    /// Indices of the states that equal the input at rest (the others are zero).
    rest_states: Vec<usize>,
    state: Vec<f64>,
    scratch: Vec<f64>,
    cutoff_hz: f64,
    sample_rate_hz: f64,
    group_delay_s: f64,
}

impl CommandFilter {
    /// An `poles`-pole Bessel low-pass with its −3 dB point at `cutoff_hz`, for samples at
    /// `sample_rate_hz`.
    pub fn new(cutoff_hz: f64, poles: usize, sample_rate_hz: f64) -> Result<Self, RigError> {
        if !(cutoff_hz.is_finite() && cutoff_hz > 0.0) {
            return Err(RigError::Filter {
                what: "command_filter_hz",
                value: cutoff_hz,
                expected: "expected a positive cut-off frequency in Hz".into(),
            });
        }
        if !(sample_rate_hz.is_finite() && sample_rate_hz > 0.0) {
            return Err(RigError::Filter {
                what: "sample_rate_hz",
                value: sample_rate_hz,
                expected: "expected a positive sample rate in Hz".into(),
            });
        }
        let poles_n = bessel_poles(poles)?;
        let omega_c = 2.0 * std::f64::consts::PI * cutoff_hz;
        let (a, b, c) = cascade_state_space(&poles_n, omega_c);
        let n = a.nrows();
        let dt = 1.0 / sample_rate_hz;
        // exp([[A, B], [0, 0]] T) = [[Ad, Bd], [0, 1]].
        let mut m = DMatrix::<f64>::zeros(n + 1, n + 1);
        for i in 0..n {
            for j in 0..n {
                m[(i, j)] = a[(i, j)] * dt;
            }
            m[(i, n)] = b[i] * dt;
        }
        let e = m.exp();
        let mut ad = vec![0.0; n * n];
        let mut bd = vec![0.0; n];
        for i in 0..n {
            for j in 0..n {
                ad[i * n + j] = e[(i, j)];
            }
            bd[i] = e[(i, n)];
        }
        if ad.iter().chain(bd.iter()).any(|v| !v.is_finite()) {
            return Err(RigError::Filter {
                what: "sample_rate_hz",
                value: sample_rate_hz,
                expected: "a sample rate for which the filter discretizes to finite numbers".into(),
            });
        }
        // At rest with input u every section's first state equals u, the second is 0.
        let mut rest_states = Vec::new();
        let mut row = 0;
        for p in &poles_n {
            rest_states.push(row);
            row += if p.im.abs() > 0.0 { 2 } else { 1 };
        }
        // Group delay at DC: Σ Re(−1/p) over all poles (pairs counted twice).
        let group_delay_s = poles_n
            .iter()
            .map(|p| {
                let d = (-1.0 / (p * omega_c)).re;
                if p.im.abs() > 0.0 { 2.0 * d } else { d }
            })
            .sum();
        Ok(CommandFilter {
            n,
            ad,
            bd,
            c,
            rest_states,
            state: vec![0.0; n],
            scratch: vec![0.0; n],
            cutoff_hz,
            sample_rate_hz,
            group_delay_s,
        })
    }

    /// The rig's command filter for a sample rate (RigSettings: cut-off and poles).
    pub fn for_rig(rig: &super::RigSettings, sample_rate_hz: f64) -> Result<Self, RigError> {
        CommandFilter::new(
            rig.command_filter_hz,
            rig.command_filter_poles,
            sample_rate_hz,
        )
    }

    /// The −3 dB cut-off, Hz.
    pub fn cutoff_hz(&self) -> f64 {
        self.cutoff_hz
    }

    /// The sample rate the filter was discretized for, Hz.
    pub fn sample_rate_hz(&self) -> f64 {
        self.sample_rate_hz
    }

    /// Group delay at DC of the analog filter, s (≈ the lag of a slow ramp).
    pub fn group_delay_s(&self) -> f64 {
        self.group_delay_s
    }

    /// Puts the filter at rest with a constant input `value` (output = `value`).
    pub fn reset(&mut self, value: f64) {
        self.state.iter_mut().for_each(|s| *s = 0.0);
        for &k in &self.rest_states {
            self.state[k] = value;
        }
    }

    /// Output at the current sample, then advances one sample with `input` held.
    pub fn step(&mut self, input: f64) -> f64 {
        let n = self.n;
        let y: f64 = self.c.iter().zip(&self.state).map(|(c, x)| c * x).sum();
        for i in 0..n {
            let row = &self.ad[i * n..(i + 1) * n];
            let mut acc = self.bd[i] * input;
            for (a, x) in row.iter().zip(&self.state) {
                acc += a * x;
            }
            self.scratch[i] = acc;
        }
        std::mem::swap(&mut self.state, &mut self.scratch);
        y
    }

    /// Filters a whole waveform, starting at rest at its first value.
    pub fn filter(&mut self, input: &[f64]) -> Vec<f64> {
        let Some(&first) = input.first() else {
            return Vec::new();
        };
        self.reset(first);
        input.iter().map(|&u| self.step(u)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bessel_pole_count_and_stability() {
        for n in 1..=MAX_POLES {
            let poles = bessel_poles(n).unwrap();
            let count: usize = poles.iter().map(|p| if p.im > 0.0 { 2 } else { 1 }).sum();
            assert_eq!(count, n, "order {n}");
            assert!(poles.iter().all(|p| p.re < 0.0));
        }
    }

    #[test]
    fn second_order_bessel_matches_textbook_poles() {
        // Bessel 2nd order, −3 dB normalized: poles −1.1016 ± 0.6368j (standard tables).
        let p = bessel_poles(2).unwrap();
        assert!((p[0].re + 1.1016).abs() < 1e-3, "{:?}", p);
        assert!((p[0].im.abs() - 0.6368).abs() < 1e-3, "{:?}", p);
    }

    #[test]
    fn refuses_bad_settings() {
        assert!(CommandFilter::new(0.0, 8, 1e4).is_err());
        assert!(CommandFilter::new(2500.0, 0, 1e4).is_err());
        assert!(CommandFilter::new(2500.0, 8, f64::NAN).is_err());
    }

    /// Independent analog reference: θ_n by the three-term recursion, roots as eigenvalues of
    /// the companion matrix (nalgebra's Schur), −3 dB scaling by bisection on the real
    /// polynomial, and the step response by partial fractions,
    /// y(t) = 1 + Σ_k e^{p_k t} Π_j(−p_j) / (p_k Π_{j≠k}(p_k − p_j)).
    struct AnalogReference {
        poles: Vec<Complex<f64>>,
        residues: Vec<Complex<f64>>,
    }

    impl AnalogReference {
        fn new(n: usize, cutoff_hz: f64) -> Self {
            // θ_0 = 1, θ_1 = s + 1, θ_n = (2n − 1) θ_{n−1} + s² θ_{n−2}; coefficients from s⁰.
            let mut prev = vec![1.0];
            let mut cur = vec![1.0, 1.0];
            for k in 2..=n {
                let mut next = vec![0.0; k + 1];
                for (i, c) in cur.iter().enumerate() {
                    next[i] += (2 * k - 1) as f64 * c;
                }
                for (i, c) in prev.iter().enumerate() {
                    next[i + 2] += c;
                }
                prev = cur;
                cur = next;
            }
            let coeffs = if n == 1 { vec![1.0, 1.0] } else { cur };
            let lead = coeffs[n];
            let mut companion = nalgebra::DMatrix::<f64>::zeros(n, n);
            for i in 1..n {
                companion[(i, i - 1)] = 1.0;
            }
            for i in 0..n {
                companion[(i, n - 1)] = -coeffs[i] / lead;
            }
            let roots: Vec<Complex<f64>> =
                companion.complex_eigenvalues().iter().copied().collect();
            let gain2 = |w: f64| {
                let mut re = 0.0;
                let mut im = 0.0;
                for (k, c) in coeffs.iter().enumerate() {
                    // (jw)^k
                    let mag = c * w.powi(k as i32);
                    match k % 4 {
                        0 => re += mag,
                        1 => im += mag,
                        2 => re -= mag,
                        _ => im -= mag,
                    }
                }
                coeffs[0] * coeffs[0] / (re * re + im * im)
            };
            let (mut lo, mut hi) = (0.01, 100.0);
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if gain2(mid) > 0.5 { lo = mid } else { hi = mid }
            }
            let scale = 2.0 * std::f64::consts::PI * cutoff_hz / (0.5 * (lo + hi));
            let poles: Vec<Complex<f64>> = roots.iter().map(|r| r * scale).collect();
            let prod: Complex<f64> = poles.iter().map(|p| -p).product();
            let residues = poles
                .iter()
                .enumerate()
                .map(|(k, pk)| {
                    let mut den = *pk;
                    for (j, pj) in poles.iter().enumerate() {
                        if j != k {
                            den *= pk - pj;
                        }
                    }
                    prod / den
                })
                .collect();
            AnalogReference { poles, residues }
        }

        fn step(&self, t: f64) -> f64 {
            let mut y = Complex::new(1.0, 0.0);
            for (p, r) in self.poles.iter().zip(&self.residues) {
                y += r * (p * t).exp();
            }
            y.re
        }

        /// First time the step response reaches `level`, by a fine scan then bisection.
        fn crossing(&self, level: f64) -> f64 {
            let dt = 1e-7;
            let mut t = 0.0;
            while self.step(t + dt) < level {
                t += dt;
            }
            let (mut lo, mut hi) = (t, t + dt);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if self.step(mid) < level {
                    lo = mid
                } else {
                    hi = mid
                }
            }
            0.5 * (lo + hi)
        }
    }

    fn sampled_crossing(y: &[f64], dt: f64, level: f64) -> f64 {
        let i = y.iter().position(|&v| v >= level).unwrap();
        let frac = (level - y[i - 1]) / (y[i] - y[i - 1]);
        (i as f64 - 1.0 + frac) * dt
    }

    fn step_response(fs: f64, samples: usize) -> Vec<f64> {
        let mut f = CommandFilter::new(2500.0, 8, fs).unwrap();
        f.reset(0.0);
        (0..samples).map(|_| f.step(1.0)).collect()
    }

    #[test]
    fn bessel_8_pole_2500_hz_rise_time_overshoot_and_dc_gain() {
        let reference = AnalogReference::new(8, 2500.0);
        let rise_ref = reference.crossing(0.9) - reference.crossing(0.1);
        // Published: a Bessel filter's 10–90 % rise time is ≈ 0.34/f_c (Gaussian limit 0.339).
        assert!(
            (rise_ref * 2500.0 - 0.34).abs() < 0.01,
            "{}",
            rise_ref * 2500.0
        );

        let fs = 2e6;
        let y = step_response(fs, 4000);
        let rise = sampled_crossing(&y, 1.0 / fs, 0.9) - sampled_crossing(&y, 1.0 / fs, 0.1);
        let rel = (rise - rise_ref).abs() / rise_ref;
        assert!(rel < 0.05, "rise {rise} s vs analytic {rise_ref} s ({rel})");
        assert!(
            rel < 1e-3,
            "exact discretization should match closely: {rel}"
        );

        let peak = y.iter().copied().fold(f64::MIN, f64::max);
        eprintln!(
            "8-pole Bessel 2.5 kHz: rise {rise:.6e} s, analytic {rise_ref:.6e} s, \
             rise·fc {:.4}, overshoot {:.3e}",
            rise_ref * 2500.0,
            peak - 1.0
        );
        assert!(peak - 1.0 < 0.01, "overshoot {}", peak - 1.0);
        let settled = *y.last().unwrap();
        assert!((settled - 1.0).abs() < 1e-9, "DC gain {settled}");
    }

    #[test]
    fn zero_order_hold_discretization_is_exact_at_10_khz() {
        let reference = AnalogReference::new(8, 2500.0);
        let y = step_response(1e4, 40);
        for (n, v) in y.iter().enumerate() {
            let want = reference.step(n as f64 * 1e-4);
            assert!((v - want).abs() < 1e-9, "sample {n}: {v} vs {want}");
        }
    }

    #[test]
    fn group_delay_matches_ramp_lag() {
        // A slow ramp is delayed by the DC group delay.
        let fs = 1e5;
        let mut f = CommandFilter::new(2500.0, 8, fs).unwrap();
        let input: Vec<f64> = (0..5000).map(|i| i as f64 / fs).collect();
        let out = f.filter(&input);
        let lag = input[4999] - out[4999];
        // The output at sample n is C x[n]: it trails the held input by one extra half sample.
        let expected = f.group_delay_s() + 0.5 / fs;
        eprintln!("group delay {} s", f.group_delay_s());
        assert!(
            (lag - expected).abs() < 1e-3 * expected,
            "{lag} vs {expected}"
        );
    }
}
