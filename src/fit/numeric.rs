//! One-dimensional numerics of the fits: natural cubic splines, Brent's minimizer, a
//! bracketed root finder, and the Student-t quantile behind the F-form interval.

/// A cubic spline through `(x_k, y_k)` (x strictly increasing), C², with parabolic
/// run-out ends (the second derivative of the end intervals equals that of their
/// neighbours), so it reproduces any quadratic exactly — a natural spline's zero end
/// curvature costs 0.4 % on the first depth interval of a force curve.
#[derive(Debug, Clone, PartialEq)]
pub struct Spline {
    x: Vec<f64>,
    y: Vec<f64>,
    /// Second derivatives at the knots.
    m: Vec<f64>,
}

impl Spline {
    /// The spline through the points; `None` unless there are ≥ 2 points, all finite, with
    /// strictly increasing x.
    pub fn new(x: &[f64], y: &[f64]) -> Option<Spline> {
        let n = x.len();
        if n < 2 || y.len() != n || x.iter().chain(y).any(|v| !v.is_finite()) {
            return None;
        }
        if x.windows(2).any(|w| w[1] <= w[0]) {
            return None;
        }
        let mut m = vec![0.0; n];
        if n > 2 {
            // Tridiagonal system for the interior second derivatives (Thomas algorithm).
            let k = n - 2;
            let mut c = vec![0.0; k];
            let mut d = vec![0.0; k];
            for i in 0..k {
                let (h0, h1) = (x[i + 1] - x[i], x[i + 2] - x[i + 1]);
                let a = h0 / 6.0;
                let b = (h0 + h1) / 3.0;
                let cc = h1 / 6.0;
                let rhs = (y[i + 2] - y[i + 1]) / h1 - (y[i + 1] - y[i]) / h0;
                // parabolic run-out: M₀ = M₁ and M_{n−1} = M_{n−2}
                let b = b + if i == 0 { a } else { 0.0 } + if i + 1 == k { cc } else { 0.0 };
                let denom = if i == 0 { b } else { b - a * c[i - 1] };
                c[i] = cc / denom;
                d[i] = if i == 0 {
                    rhs / denom
                } else {
                    (rhs - a * d[i - 1]) / denom
                };
            }
            for i in (0..k).rev() {
                m[i + 1] = if i + 1 == k {
                    d[i]
                } else {
                    d[i] - c[i] * m[i + 2]
                };
            }
            m[0] = m[1];
            m[n - 1] = m[n - 2];
        }
        Some(Spline {
            x: x.to_vec(),
            y: y.to_vec(),
            m,
        })
    }

    /// The value at `t`; outside the knots, the end interval's cubic continued.
    pub fn eval(&self, t: f64) -> f64 {
        let n = self.x.len();
        let i = match self.x.partition_point(|&v| v <= t) {
            0 => 0,
            k if k >= n => n - 2,
            k => k - 1,
        };
        let (x0, x1) = (self.x[i], self.x[i + 1]);
        let h = x1 - x0;
        let a = (x1 - t) / h;
        let b = (t - x0) / h;
        a * self.y[i]
            + b * self.y[i + 1]
            + ((a * a * a - a) * self.m[i] + (b * b * b - b) * self.m[i + 1]) * h * h / 6.0
    }
}

/// Result of a one-dimensional minimization.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Minimum {
    /// Where.
    pub x: f64,
    /// The function's value there.
    pub f: f64,
    /// Iterations used.
    pub iterations: usize,
    /// Whether the bracket shrank below the tolerance within the iteration limit.
    pub converged: bool,
}

/// Brent's minimizer (golden section with parabolic steps) of `f` on `[a, b]`, to an
/// absolute tolerance `tol` in x, in at most `max_iter` iterations.
pub fn brent_min(
    f: &mut dyn FnMut(f64) -> f64,
    a: f64,
    b: f64,
    tol: f64,
    max_iter: usize,
) -> Minimum {
    const CGOLD: f64 = 0.381_966_011_250_105;
    let (mut a, mut b) = if a < b { (a, b) } else { (b, a) };
    let mut x = a + CGOLD * (b - a);
    let (mut w, mut v) = (x, x);
    let mut fx = f(x);
    let (mut fw, mut fv) = (fx, fx);
    let (mut d, mut e) = (0.0f64, 0.0f64);
    for iter in 1..=max_iter {
        let xm = 0.5 * (a + b);
        let tol1 = tol * 0.5 + 1e-12 * x.abs();
        let tol2 = 2.0 * tol1;
        if (x - xm).abs() <= tol2 - 0.5 * (b - a) {
            return Minimum {
                x,
                f: fx,
                iterations: iter - 1,
                converged: true,
            };
        }
        let mut golden = true;
        if e.abs() > tol1 {
            let r = (x - w) * (fx - fv);
            let mut q = (x - v) * (fx - fw);
            let mut p = (x - v) * q - (x - w) * r;
            q = 2.0 * (q - r);
            if q > 0.0 {
                p = -p;
            }
            q = q.abs();
            let etemp = e;
            e = d;
            if p.abs() < (0.5 * q * etemp).abs() && p > q * (a - x) && p < q * (b - x) {
                d = p / q;
                let u = x + d;
                if u - a < tol2 || b - u < tol2 {
                    d = tol1.copysign(xm - x);
                }
                golden = false;
            }
        }
        if golden {
            e = if x >= xm { a - x } else { b - x };
            d = CGOLD * e;
        }
        let u = if d.abs() >= tol1 {
            x + d
        } else {
            x + tol1.copysign(d)
        };
        let fu = f(u);
        if fu <= fx {
            if u >= x {
                a = x;
            } else {
                b = x;
            }
            (v, fv, w, fw, x, fx) = (w, fw, x, fx, u, fu);
        } else {
            if u < x {
                a = u;
            } else {
                b = u;
            }
            if fu <= fw || w == x {
                (v, fv, w, fw) = (w, fw, u, fu);
            } else if fu <= fv || v == x || v == w {
                (v, fv) = (u, fu);
            }
        }
    }
    Minimum {
        x,
        f: fx,
        iterations: max_iter,
        converged: false,
    }
}

/// A root of `g` in `[a, b]` where `g(a)` and `g(b)` differ in sign, by bisection to an
/// absolute tolerance `tol` (at most `max_iter` halvings); `None` without a sign change
/// or when the iterations run out.
pub fn bisect_root(
    g: &mut dyn FnMut(f64) -> f64,
    a: f64,
    b: f64,
    tol: f64,
    max_iter: usize,
) -> Option<f64> {
    let (mut a, mut b) = (a, b);
    let (mut ga, gb) = (g(a), g(b));
    if !(ga.is_finite() && gb.is_finite()) || ga.signum() == gb.signum() {
        return None;
    }
    for _ in 0..max_iter {
        let m = 0.5 * (a + b);
        if (b - a).abs() <= tol {
            return Some(m);
        }
        let gm = g(m);
        if gm.signum() == ga.signum() {
            a = m;
            ga = gm;
        } else {
            b = m;
        }
    }
    None
}

/// P(|T| ≤ t) for Student's t with `nu` ≥ 1 degrees of freedom, by the closed forms of
/// Abramowitz & Stegun 26.7.3–26.7.4 (finite sums for integer ν).
pub fn student_t_two_sided(t: f64, nu: usize) -> f64 {
    let t = t.abs();
    let theta = (t / (nu as f64).sqrt()).atan();
    let (s, c) = theta.sin_cos();
    let c2 = c * c;
    if nu % 2 == 1 {
        // (2/π)[θ + sinθ (cosθ + (2/3)cos³θ + … + (2·4…(ν−3))/(1·3…(ν−2)) cos^{ν−2}θ)]
        let mut sum = 0.0;
        if nu > 1 {
            let mut term = c;
            sum = term;
            let mut k = 3;
            while k < nu {
                term *= c2 * (k - 1) as f64 / k as f64;
                sum += term;
                k += 2;
            }
        }
        (2.0 / std::f64::consts::PI) * (theta + s * sum)
    } else {
        // sinθ [1 + (1/2)cos²θ + (1·3)/(2·4)cos⁴θ + … + (1·3…(ν−3))/(2·4…(ν−2)) cos^{ν−2}θ]
        let mut term = 1.0;
        let mut sum = 1.0;
        let mut k = 2;
        while k < nu {
            term *= c2 * (k - 1) as f64 / k as f64;
            sum += term;
            k += 2;
        }
        s * sum
    }
}

/// The two-sided Student-t quantile: the t with P(|T| ≤ t) = `level` for `nu` degrees of
/// freedom (e.g. 2.228 for ν = 10, level 0.95), by bisection on
/// [`student_t_two_sided`] to 1e-10. For ν > 10⁵ the normal quantile's bracket is used
/// the same way (the sums stay exact, only longer).
pub fn student_t_quantile(level: f64, nu: usize) -> f64 {
    let nu = nu.max(1);
    let (mut lo, mut hi) = (0.0, 1.0);
    while student_t_two_sided(hi, nu) < level && hi < 1e12 {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let m = 0.5 * (lo + hi);
        if student_t_two_sided(m, nu) < level {
            lo = m;
        } else {
            hi = m;
        }
        if hi - lo < 1e-10 * hi.max(1.0) {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// The 95 % point of χ² with one degree of freedom (1.959964²).
pub const CHI2_1_95: f64 = 3.841_458_820_694_124;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spline_is_exact_for_quadratics_and_close_for_smooth_functions() {
        let x: Vec<f64> = [0.0, 0.7, 1.1, 2.0, 2.2, 3.5].to_vec();
        let q = |t: f64| 0.5 * t * t - 2.0 * t + 1.0;
        let y: Vec<f64> = x.iter().map(|&v| q(v)).collect();
        let s = Spline::new(&x, &y).unwrap();
        for t in [0.0, 0.33, 1.9, 3.5] {
            assert!((s.eval(t) - q(t)).abs() < 1e-12, "at {t}");
        }
        // exp on 21 knots over [0, 2]: h = 0.1, the ends' run-out error ~ h² Δf''/16.
        let x: Vec<f64> = (0..=20).map(|k| k as f64 * 0.1).collect();
        let y: Vec<f64> = x.iter().map(|v| v.exp()).collect();
        let s = Spline::new(&x, &y).unwrap();
        for (k, &xk) in x.iter().enumerate().take(20) {
            let t = xk + 0.05;
            let tol = if (2..18).contains(&k) { 3e-5 } else { 4e-4 };
            assert!((s.eval(t) - t.exp()).abs() / t.exp() < tol, "at {t}");
        }
        assert!(Spline::new(&[0.0, 0.0], &[1.0, 2.0]).is_none());
        assert!(Spline::new(&[0.0, 1.0], &[f64::NAN, 2.0]).is_none());
    }

    #[test]
    fn brent_finds_the_minimum_of_a_quartic() {
        let mut f = |x: f64| (x - 1.3).powi(4) + 0.5 * (x - 1.3).powi(2) + 2.0;
        let m = brent_min(&mut f, -3.0, 5.0, 1e-9, 200);
        assert!(m.converged && (m.x - 1.3).abs() < 1e-6 && (m.f - 2.0).abs() < 1e-12);
        let short = brent_min(&mut f, -3.0, 5.0, 1e-12, 3);
        assert!(!short.converged && short.iterations == 3);
    }

    #[test]
    fn bisection_finds_sqrt_two() {
        let r = bisect_root(&mut |x| x * x - 2.0, 0.0, 2.0, 1e-12, 100).unwrap();
        assert!((r - 2f64.sqrt()).abs() < 1e-11);
        assert!(bisect_root(&mut |x| x * x + 1.0, 0.0, 2.0, 1e-12, 100).is_none());
    }

    #[test]
    fn t_quantiles_match_the_tables() {
        // Two-sided 95 % points of Student's t (standard tables) and the normal limit.
        for (nu, t) in [
            (1, 12.706_205),
            (2, 4.302_653),
            (3, 3.182_446),
            (5, 2.570_582),
            (10, 2.228_139),
            (30, 2.042_272),
            (1000, 1.962_339),
        ] {
            let q = student_t_quantile(0.95, nu);
            assert!((q - t).abs() < 2e-6, "ν = {nu}: {q} vs {t}");
        }
        assert!((CHI2_1_95.sqrt() - 1.959_964).abs() < 1e-6);
    }
}
