//! Dormant channels whose free energy is still relaxing, summed in closed form.
//!
//! Once a channel's carried filament holds still, its elongation decays as e^{−t/τ}, so
//! its free energy is G(t) = g0 + ε(t) with ε(t) = ε₀ e^{−κt/τ} exactly (κ = 1 for the
//! symmetric and directional rules, 2 for the quadratic one; [`GateRule::offset_decay`]).
//! The chain then obeys y' = A(G) y + r(G) (reduced coordinates y = (P_s, P_o), see
//! [`super::chain`]). With y = π + δ (π the resting equilibrium) and the rates expanded
//! in ε, `A(g0 + ε) = Σ_j ε^j A_j`, `r(g0 + ε) = Σ_j ε^j r_j` (R_k e^{c_k ε}: the j-th
//! coefficient of rate k is R_k c_k^j / j!), the moments u_n = ε^n δ and e_n = ε^n obey
//! a *linear system with constant coefficients*:
//!
//! ```text
//! u_n' = (A0 − nκ/τ) u_n + Σ_{j≥1} (A_j u_{n+j} + b_j e_{n+j}),   b_j = A_j π + r_j,
//! e_n' = −nκ/τ e_n,
//! ```
//!
//! and, for the channel-noise variance, V_n = ε^n δδᵀ obeys
//! `V_n' = L_0(V_n) − nκ/τ V_n + Σ_{j≥1} (L_j(V_{n+j}) + b_j u_{n+j}ᵀ + u_{n+j} b_jᵀ)` with
//! L_j(V) = A_j V + V A_jᵀ. Truncated at order N (u_m, e_m, V_m with m > N dropped), the
//! state X = (u, e, V) of one channel advances by a fixed matrix Φ = exp(H h) per sample,
//! so any number of dormant channels is carried as one sum Σ w X (their current is
//! W I(π) + i·Σ w u_0, their variance W σ²(π) + ∇σ²·Σ w u_0 + quad(Σ w V_0)). Order 0 is
//! the plain resting model of [`super::rest`], exact only when G = g0.
//!
//! **Error bound** (derived here, measured in the tests): the true moments obey the same
//! system plus the dropped terms ρ_m = ε^m × (the remainder of the rate series beyond
//! order N − m), with ‖ρ_m‖₁ ≤ P_m |ε|^{N+1}, P_m = 2 max_i Σ_{k out of i} R_k
//! |c_k|^{N−m+1}/(N−m+1)! e^{|c_k ε₀|} (every rate moves probability out of one state;
//! l1 norm of the full three-state vector). The blocks e^{(A0 − mκ/τ)t} have l1 norm
//! ≤ e^{−mκt/τ} on differences of distributions and ‖A_j‖ ≤ a_j = min(Σ_k R_k |c_k|^j/j!,
//! 2 max_i Σ_{k out of i} R_k |c_k|^j/j!), so the errors E_m of the moments are bounded
//! from the top order down: ‖E_m(t)‖ ≤ η_m |ε₀|^{N+1} e^{−mκt/τ} with
//! η_m = Σ_j a_j η_{m+j} τ/(jκ) + P_m τ/((N+1−m)κ) for m ≥ 1, and for the probabilities
//! themselves sup_t ‖E_0(t)‖ ≤ η_0 |ε₀|^{N+1}, η_0 = min(∫g, g(0) K) for the forcing
//! g(s) = Σ_j a_j η_j e^{−jκs/τ} + P_0 e^{−(N+1)κs/τ} (K = ∫‖e^{A0 s}‖ ds, see
//! [`super::rest::RestSensitivity::mixing_ms`]). The current error of the channel, while
//! dormant and after it wakes (the chain is a contraction), is at most (span/2) ‖E_0‖,
//! span the largest difference between the unitary currents (0, i_s, i_o).

use super::chain::ChainState;
use super::gating::GatingParams;

/// Order N of the expansion the ensemble uses: the error of a dormant channel is
/// O(ε₀^{N+1}) (see the module docs), at 3N + 2 numbers per realization for the mean
/// current (and 3N + 3 more for the variance).
pub const DORMANCY_ORDER: usize = 3;

/// The closed-form dynamics of dormant channels whose G still relaxes to g0: the one-step
/// map of the truncated moment system, its powers, and the error bound.
#[derive(Debug, Clone, PartialEq)]
pub struct RelaxingRest {
    order: usize,
    dim_mean: usize,
    dim: usize,
    /// Φ = exp(H h), `dim × dim`, row-major.
    step: Vec<f64>,
    /// Number of leading columns of each row of Φ that can be nonzero (the system is
    /// block triangular in the order; the layout puts the highest order first).
    prefix: Vec<usize>,
    /// Φ^(2^k) for k = 0, 1, … (for restoring one channel after n samples).
    powers: Vec<Vec<f64>>,
    /// Resting equilibrium π.
    pub pi: ChainState,
    /// Bound data: per order m, P_m / |ε₀|^{N+1} without the e^{|c ε₀|} factor split out.
    rates: [f64; 4],
    coefficients: [f64; 4],
    tau_ms: f64,
    kappa: f64,
    mixing_ms: f64,
    span_pa: f64,
}

/// Rates in the order cs, sc, so, os; their source states (0 = C, 1 = S, 2 = O).
const SOURCE: [usize; 4] = [0, 1, 1, 2];

impl RelaxingRest {
    /// The model at resting free energy `g0` for sample interval `h_ms`, relaxation time
    /// `tau_ms`, offset decay power `kappa` (ε ∝ e^{−κt/τ}) and expansion order `order`;
    /// `mixing_ms` is K (for the bound), `i_open_pa`, `i_sub_pa` the unitary currents.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        params: &GatingParams,
        g0: f64,
        h_ms: f64,
        tau_ms: f64,
        kappa: f64,
        order: usize,
        mixing_ms: f64,
        i_open_pa: f64,
        i_sub_pa: f64,
    ) -> RelaxingRest {
        let n = order;
        let dim_mean = 3 * n + 2;
        let dim = dim_mean + 3 * (n + 1);
        let r0 = params.rates(g0);
        let rates = [r0.cs, r0.sc, r0.so, r0.os];
        let c = params.exponent_coefficients();
        let pi = ChainState::equilibrium(params, g0);
        let pi_v = [pi.p_sub, pi.p_open];
        // Taylor coefficients of the reduced generator and forcing.
        let a_of = |j: usize| -> ([f64; 4], [f64; 2]) {
            let f = factorial(j);
            let r: Vec<f64> = (0..4).map(|k| rates[k] * c[k].powi(j as i32) / f).collect();
            let (cs, sc, so, os) = (r[0], r[1], r[2], r[3]);
            ([-(cs + sc + so), os - cs, so, -os], [cs, 0.0])
        };
        let decay = kappa / tau_ms;
        let mut h = vec![0.0; dim * dim];
        let mut set = |row: usize, col: usize, v: f64| h[row * dim + col] += v;
        for m in 0..=n {
            let um = u_index(n, m);
            let (a0, _) = a_of(0);
            // (A0 − mκ/τ) u_m.
            for i in 0..2 {
                for k in 0..2 {
                    set(um + i, um + k, a0[2 * i + k]);
                }
                set(um + i, um + i, -(m as f64) * decay);
            }
            if m >= 1 {
                set(e_index(n, m), e_index(n, m), -(m as f64) * decay);
            }
            for j in 1..=(n - m) {
                let (aj, rj) = a_of(j);
                let bj = [
                    aj[0] * pi_v[0] + aj[1] * pi_v[1] + rj[0],
                    aj[2] * pi_v[0] + aj[3] * pi_v[1] + rj[1],
                ];
                let uj = u_index(n, m + j);
                for i in 0..2 {
                    for k in 0..2 {
                        set(um + i, uj + k, aj[2 * i + k]);
                    }
                    set(um + i, e_index(n, m + j), bj[i]);
                }
            }
            // Second moments V_m in symmetric coordinates [ss, so, oo].
            let vm = v_index(n, m);
            let l0 = lyapunov(&a0);
            for i in 0..3 {
                for k in 0..3 {
                    set(vm + i, vm + k, l0[3 * i + k]);
                }
                set(vm + i, vm + i, -(m as f64) * decay);
            }
            for j in 1..=(n - m) {
                let (aj, rj) = a_of(j);
                let bj = [
                    aj[0] * pi_v[0] + aj[1] * pi_v[1] + rj[0],
                    aj[2] * pi_v[0] + aj[3] * pi_v[1] + rj[1],
                ];
                let lj = lyapunov(&aj);
                let (vj, uj) = (v_index(n, m + j), u_index(n, m + j));
                for i in 0..3 {
                    for k in 0..3 {
                        set(vm + i, vj + k, lj[3 * i + k]);
                    }
                }
                // b uᵀ + u bᵀ = [2 b1 u1, b1 u2 + b2 u1, 2 b2 u2].
                set(vm, uj, 2.0 * bj[0]);
                set(vm + 1, uj, bj[1]);
                set(vm + 1, uj + 1, bj[0]);
                set(vm + 2, uj + 1, 2.0 * bj[1]);
            }
        }
        let h: Vec<f64> = h.iter().map(|v| v * h_ms).collect();
        let step = expm(&h, dim);
        let prefix = (0..dim)
            .map(|row| {
                (0..dim)
                    .rev()
                    .find(|&col| step[row * dim + col] != 0.0)
                    .map_or(0, |col| col + 1)
            })
            .collect();
        // step^(2^k), k = 0..=48, each the square of the one before
        let mut powers = Vec::with_capacity(49);
        let mut last = step.clone();
        for _ in 0..48 {
            let next = matmul(&last, &last, dim);
            powers.push(std::mem::replace(&mut last, next));
        }
        powers.push(last);
        let span_pa = [0.0, i_open_pa, i_sub_pa]
            .iter()
            .fold(f64::NEG_INFINITY, |m, v| m.max(*v))
            - [0.0, i_open_pa, i_sub_pa]
                .iter()
                .fold(f64::INFINITY, |m, v| m.min(*v));
        RelaxingRest {
            order,
            dim_mean,
            dim,
            step,
            prefix,
            powers,
            pi,
            rates,
            coefficients: c,
            tau_ms,
            kappa,
            mixing_ms,
            span_pa,
        }
    }

    /// Expansion order N.
    pub fn order(&self) -> usize {
        self.order
    }

    /// Length of the state: the mean part only, or with the second moments.
    pub fn dim(&self, variance: bool) -> usize {
        if variance { self.dim } else { self.dim_mean }
    }

    /// Adds `weight` × the state of one channel entering with offset `eps` = G − g0 and
    /// deviation `delta` = y − π to `x` (length [`Self::dim`]).
    pub fn add_entry(&self, x: &mut [f64], weight: f64, eps: f64, delta: [f64; 2]) {
        let n = self.order;
        let variance = x.len() >= self.dim;
        let mut p = weight;
        for m in 0..=n {
            let u = u_index(n, m);
            x[u] += p * delta[0];
            x[u + 1] += p * delta[1];
            if m >= 1 {
                x[e_index(n, m)] += p;
            }
            if variance {
                let v = v_index(n, m);
                x[v] += p * delta[0] * delta[0];
                x[v + 1] += p * delta[0] * delta[1];
                x[v + 2] += p * delta[1] * delta[1];
            }
            p *= eps;
        }
    }

    /// The state of one channel (weight 1) entering with `eps` and `delta`.
    pub fn entry(&self, eps: f64, delta: [f64; 2], variance: bool) -> Vec<f64> {
        let mut x = vec![0.0; self.dim(variance)];
        self.add_entry(&mut x, 1.0, eps, delta);
        x
    }

    /// One sample step of a state (one channel or a sum), in place; `tmp` is scratch of
    /// the same length.
    #[inline]
    pub fn advance(&self, x: &mut [f64], tmp: &mut [f64]) {
        apply(&self.step, &self.prefix, self.dim, x, tmp);
        x.copy_from_slice(&tmp[..x.len()]);
    }

    /// x ← Φ^n x (n sample steps), from the table of powers of two; `tmp` is scratch of
    /// the same length.
    pub fn propagate(&self, n: u64, x: &mut [f64], tmp: &mut [f64]) {
        let mut k = 0;
        let mut rest = n;
        while rest > 0 && k < self.powers.len() {
            if rest & 1 == 1 {
                apply_full(&self.powers[k], self.dim, x, tmp);
                x.copy_from_slice(&tmp[..x.len()]);
            }
            rest >>= 1;
            k += 1;
        }
        if rest > 0 {
            // Beyond 2^49 samples every mode has decayed to nothing.
            x.iter_mut().for_each(|v| *v = 0.0);
        }
    }

    /// Φ^n x as a new vector.
    pub fn propagated(&self, n: u64, x: &[f64]) -> Vec<f64> {
        let mut cur = x.to_vec();
        let mut tmp = vec![0.0; x.len()];
        self.propagate(n, &mut cur, &mut tmp);
        cur
    }

    /// The deviation Σ w δ (u_0) of a state.
    #[inline]
    pub fn deviation(&self, x: &[f64]) -> [f64; 2] {
        let u = u_index(self.order, 0);
        [x[u], x[u + 1]]
    }

    /// The second moment Σ w δδᵀ (V_0, [ss, so, oo]) of a state with the variance part.
    #[inline]
    pub fn second_moment(&self, x: &[f64]) -> [f64; 3] {
        let v = v_index(self.order, 0);
        [x[v], x[v + 1], x[v + 2]]
    }

    /// Upper bound on the error of one channel's mean current (pA, any time while dormant
    /// and after it wakes) when it enters with |G − g0| = `eps_abs`, whatever its chain
    /// state (the module docs derive it).
    pub fn error_bound_pa(&self, eps_abs: f64) -> f64 {
        let n = self.order;
        let e0 = eps_abs.abs();
        let (r, c) = (&self.rates, &self.coefficients);
        // Per state: the summed |coefficient| of the rates leaving it, at power p.
        let out_of = |p: i32, with_exp: bool| -> (f64, f64) {
            let mut per_state = [0.0f64; 3];
            let mut total = 0.0;
            for k in 0..4 {
                let mut v = r[k] * c[k].abs().powi(p) / factorial(p as usize);
                if with_exp {
                    v *= (c[k].abs() * e0).exp();
                }
                per_state[SOURCE[k]] += v;
                total += v;
            }
            (total, per_state.iter().fold(0.0f64, |m, v| m.max(*v)))
        };
        let big_p = |m: usize| 2.0 * out_of((n - m + 1) as i32, true).1;
        let a = |j: usize| {
            let (total, max_state) = out_of(j as i32, false);
            total.min(2.0 * max_state)
        };
        let tk = self.tau_ms / self.kappa;
        let mut eta = vec![0.0f64; n + 1];
        for m in (1..=n).rev() {
            let mut v = big_p(m) * tk / (n + 1 - m) as f64;
            for j in 1..=(n - m) {
                v += a(j) * eta[m + j] * tk / j as f64;
            }
            eta[m] = v;
        }
        let mut integral = big_p(0) * tk / (n + 1) as f64;
        let mut at_zero = big_p(0);
        for (j, eta_j) in eta.iter().enumerate().skip(1) {
            integral += a(j) * eta_j * tk / j as f64;
            at_zero += a(j) * eta_j;
        }
        let eta0 = integral.min(at_zero * self.mixing_ms);
        0.5 * self.span_pa * eta0 * e0.powi(n as i32 + 1)
    }

    /// The largest |G − g0| at which a channel may enter with its error bound within
    /// `allowance_pa` (0 if none), capped where the expansion stops being useful
    /// (c |ε| ≤ 1 for every rate coefficient c).
    pub fn offset_for(&self, allowance_pa: f64) -> f64 {
        if allowance_pa.is_nan() || allowance_pa <= 0.0 {
            return 0.0;
        }
        let c_max = self
            .coefficients
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()))
            .max(1e-300);
        let cap = 1.0 / c_max;
        if self.error_bound_pa(cap) <= allowance_pa {
            return cap;
        }
        let (mut lo, mut hi) = (0.0f64, cap);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if self.error_bound_pa(mid) <= allowance_pa {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    }
}

/// Offsets of u_m, e_m (m ≥ 1) and V_m in the state: the mean part holds blocks
/// [u_N, e_N], …, [u_1, e_1], then u_0; the variance part V_N, …, V_0 follows.
#[inline]
fn u_index(n: usize, m: usize) -> usize {
    3 * (n - m)
}

#[inline]
fn e_index(n: usize, m: usize) -> usize {
    3 * (n - m) + 2
}

#[inline]
fn v_index(n: usize, m: usize) -> usize {
    3 * n + 2 + 3 * (n - m)
}

fn factorial(j: usize) -> f64 {
    (1..=j).fold(1.0, |f, k| f * k as f64)
}

/// V ↦ A V + V Aᵀ on symmetric 2×2 V = [ss, so, oo], as a 3×3 row-major matrix.
fn lyapunov(a: &[f64; 4]) -> [f64; 9] {
    let (a11, a12, a21, a22) = (a[0], a[1], a[2], a[3]);
    [
        2.0 * a11,
        2.0 * a12,
        0.0,
        a21,
        a11 + a22,
        a12,
        0.0,
        2.0 * a21,
        2.0 * a22,
    ]
}

fn matmul(a: &[f64], b: &[f64], d: usize) -> Vec<f64> {
    let mut c = vec![0.0; d * d];
    for i in 0..d {
        for k in 0..d {
            let v = a[i * d + k];
            if v != 0.0 {
                for j in 0..d {
                    c[i * d + j] += v * b[k * d + j];
                }
            }
        }
    }
    c
}

/// exp(M) of a small dense matrix: scaling and squaring of a Taylor series (‖M/2^s‖∞ ≤
/// 1/8, 20 terms: truncation far below rounding).
fn expm(m: &[f64], d: usize) -> Vec<f64> {
    let norm = (0..d)
        .map(|i| (0..d).map(|j| m[i * d + j].abs()).sum::<f64>())
        .fold(0.0f64, f64::max);
    let mut s = 0;
    while norm / 2f64.powi(s) > 0.125 {
        s += 1;
    }
    let scale = 2f64.powi(-s);
    let a: Vec<f64> = m.iter().map(|v| v * scale).collect();
    let mut sum = vec![0.0; d * d];
    let mut term = vec![0.0; d * d];
    for i in 0..d {
        sum[i * d + i] = 1.0;
        term[i * d + i] = 1.0;
    }
    for k in 1..=20 {
        term = matmul(&term, &a, d)
            .into_iter()
            .map(|v| v / k as f64)
            .collect();
        for (s, t) in sum.iter_mut().zip(&term) {
            *s += t;
        }
    }
    for _ in 0..s {
        sum = matmul(&sum, &sum, d);
    }
    sum
}

/// out = Φ x for the leading `x.len()` rows and columns of a `d × d` map, using only each
/// row's leading nonzero columns.
#[inline]
fn apply(phi: &[f64], prefix: &[usize], d: usize, x: &[f64], out: &mut [f64]) {
    let len = x.len();
    for row in 0..len {
        let p = prefix[row].min(len);
        let r = &phi[row * d..row * d + p];
        out[row] = r.iter().zip(&x[..p]).map(|(a, b)| a * b).sum();
    }
}

fn apply_full(phi: &[f64], d: usize, x: &[f64], out: &mut [f64]) {
    let len = x.len();
    for row in 0..len {
        let r = &phi[row * d..row * d + len];
        out[row] = r.iter().zip(x).map(|(a, b)| a * b).sum();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::channels::chain::{Propagator, exp_generator};
    use crate::channels::gating::Rates;
    use crate::scene::ChannelScene;

    fn params() -> GatingParams {
        GatingParams::from_scene(&ChannelScene::default())
    }

    fn model(order: usize, kappa: f64) -> RelaxingRest {
        let p = params();
        let rest = crate::channels::rest::RestModel::new(&p, 7.2, 0.1, -1.6, -1.136);
        let k = rest.sensitivity(&p, 1.4).mixing_ms;
        RelaxingRest::new(&p, 7.2, 0.1, 1.4, kappa, order, k, -1.6, -1.136)
    }

    /// The reference: the chain under G(t) = g0 + ε₀ e^{−κt/τ} from `start`, integrated
    /// with `sub` fourth-order commutator-free Magnus sub-steps per 0.1 ms sample.
    fn reference(
        eps: f64,
        kappa: f64,
        start: ChainState,
        samples: usize,
        sub: usize,
    ) -> Vec<ChainState> {
        let p = params();
        let (h, tau) = (0.1 / sub as f64, 1.4);
        let g = |t: f64| 7.2 + eps * (-kappa * t / tau).exp();
        let (c1, c2) = (0.5 - 0.288_675_134_594_812_9, 0.5 + 0.288_675_134_594_812_9);
        let (a1, a2) = (
            0.25 + 0.288_675_134_594_812_9,
            0.25 - 0.288_675_134_594_812_9,
        );
        let mut s = start;
        let mut out = vec![s];
        for i in 0..samples * sub {
            let t = i as f64 * h;
            let (r1, r2) = (p.rates(g(t + c1 * h)), p.rates(g(t + c2 * h)));
            let blend = |a: f64, b: f64| Rates {
                cs: a * r1.cs + b * r2.cs,
                sc: a * r1.sc + b * r2.sc,
                so: a * r1.so + b * r2.so,
                os: a * r1.os + b * r2.os,
            };
            s = Propagator::from_rates(&blend(a2, a1), h)
                .apply(Propagator::from_rates(&blend(a1, a2), h).apply(s));
            if (i + 1) % sub == 0 {
                out.push(s);
            }
        }
        out
    }

    #[test]
    fn order_zero_is_the_resting_propagator() {
        let p = params();
        let m0 = model(0, 1.0);
        let m = exp_generator(&p.rates(7.2), 0.1);
        let mut x = m0.entry(0.3, [0.1, -0.05], true);
        let mut tmp = vec![0.0; x.len()];
        m0.advance(&mut x, &mut tmp);
        let d = m0.deviation(&x);
        let e = [m[0] * 0.1 - m[1] * 0.05, m[2] * 0.1 - m[3] * 0.05];
        assert!((d[0] - e[0]).abs() < 1e-15 && (d[1] - e[1]).abs() < 1e-15);
        let s = m0.second_moment(&x);
        assert!((s[0] - e[0] * e[0]).abs() < 1e-15 && (s[2] - e[1] * e[1]).abs() < 1e-15);
    }

    #[test]
    fn powers_match_repeated_steps_and_sums_are_linear() {
        let m = model(3, 1.0);
        let a = m.entry(-0.4, [0.2, 0.1], true);
        let b = m.entry(0.7, [-0.01, 0.03], true);
        let mut sum: Vec<f64> = a.iter().zip(&b).map(|(x, y)| 2.0 * x + y).collect();
        let mut tmp = vec![0.0; sum.len()];
        for _ in 0..777 {
            m.advance(&mut sum, &mut tmp);
        }
        let (pa, pb) = (m.propagated(777, &a), m.propagated(777, &b));
        for i in 0..sum.len() {
            let e = 2.0 * pa[i] + pb[i];
            assert!((sum[i] - e).abs() < 1e-14, "{i}: {} vs {e}", sum[i]);
        }
    }

    /// Largest current error (pA, span/2 × l1 of the probabilities) of the order-N
    /// closed form against the fine reference, over the three pure starting states.
    fn measured_error(m: &RelaxingRest, eps: f64, kappa: f64) -> f64 {
        let pi = m.pi;
        let samples = 600;
        let mut worst = 0.0f64;
        for start in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)] {
            let s0 = ChainState {
                p_sub: start.0,
                p_open: start.1,
            };
            let r = reference(eps, kappa, s0, samples, 16);
            let mut x = m.entry(eps, [s0.p_sub - pi.p_sub, s0.p_open - pi.p_open], false);
            let mut tmp = vec![0.0; x.len()];
            for (i, want) in r.iter().enumerate() {
                if i > 0 {
                    m.advance(&mut x, &mut tmp);
                }
                let d = m.deviation(&x);
                let (es, eo) = (pi.p_sub + d[0] - want.p_sub, pi.p_open + d[1] - want.p_open);
                worst = worst.max(0.8 * (es.abs() + eo.abs() + (es + eo).abs()));
            }
        }
        worst
    }

    #[test]
    fn error_is_within_the_derived_bound_and_falls_with_the_order() {
        // Symmetric (κ = 1, ε < 0) and quadratic (κ = 2) offsets, orders 0–3.
        for (kappa, eps) in [(1.0, -0.5), (1.0, -2.0), (2.0, -1.0), (1.0, 1.5)] {
            let mut last = f64::INFINITY;
            for order in 0..=3 {
                let m = model(order, kappa);
                let measured = measured_error(&m, eps, kappa);
                let bound = m.error_bound_pa(eps.abs());
                assert!(
                    measured <= bound,
                    "κ {kappa} ε {eps} N {order}: measured {measured:e} > bound {bound:e}"
                );
                assert!(
                    measured < last,
                    "κ {kappa} ε {eps} N {order}: {measured:e} not below order N−1's {last:e}"
                );
                last = measured;
            }
        }
    }

    /// The table of docs/channels.md: the bound holds at every order and offset (above the
    /// measurement's own round-off floor, 1e-12 pA), and the offsets for the two allowances
    /// `cargo test --release --lib relaxing::tests::bound_table -- --nocapture` prints.
    #[test]
    fn bound_table() {
        for order in 0..=4 {
            let m = model(order, 1.0);
            for eps in [1e-3, 1e-2, 0.1, 0.5, 1.0, 2.0] {
                let (measured, bound) = (measured_error(&m, -eps, 1.0), m.error_bound_pa(eps));
                eprintln!("N {order} ε {eps:e}: measured {measured:.2e} pA, bound {bound:.2e} pA");
                assert!(
                    measured <= bound + 1e-12,
                    "N {order} ε {eps}: {measured:e} > {bound:e}"
                );
            }
            for allowance in [1e-10, 2.2e-5] {
                eprintln!(
                    "N {order}: allowance {allowance:e} pA → ε {:.3e}",
                    m.offset_for(allowance)
                );
            }
        }
    }

    #[test]
    fn offset_meets_its_allowance() {
        let m = model(3, 1.0);
        for allowance in [1e-12, 1e-9, 1e-5] {
            let e = m.offset_for(allowance);
            assert!(e > 0.0 && m.error_bound_pa(e) <= allowance * (1.0 + 1e-12));
            assert!(m.error_bound_pa(e * 1.01) > allowance || e == 1.0 / 0.375);
        }
        assert_eq!(m.offset_for(0.0), 0.0);
        assert_eq!(m.offset_for(f64::NAN), 0.0);
    }
}
