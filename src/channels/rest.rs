//! Channels at rest, summed in closed form.
//!
//! Once a channel's carried filament stops moving (the depth holds still) and its
//! elongation has relaxed until G is within a tolerance of the resting g0, its chain
//! evolves under the fixed resting generator: p(t) = π + M^n (p(t₀) − π), with M the
//! one-step propagator at g0 and π the resting equilibrium. That is linear in the
//! deviation δ = p − π, so all such "dormant" channels of a realization can be carried
//! as one aggregate: D = Σ w δ evolves as D ← M D, and the current of the group is
//! W I(π) + i·D (W the summed weight). The channel-noise variance is quadratic in δ,
//! so the aggregate also carries S = Σ w δ δᵀ, which evolves as S ← M S Mᵀ.
//!
//! A dormant channel costs one table lookup and comparison per sample; when its filament
//! moves again, its own δ and elongation are restored exactly (M^n and e^{−n h/τ} in
//! closed form) and it is stepped again.

use super::chain::{ChainState, exp_generator};
use super::gating::GatingParams;

/// The resting generator's one-step map and the currents' coefficients.
#[derive(Debug, Clone, PartialEq)]
pub struct RestModel {
    /// One-step propagator at g0, row-major over (P_s, P_o).
    pub m: [f64; 4],
    /// Resting equilibrium.
    pub pi: ChainState,
    /// Rates at g0 (for M^n).
    rates: super::gating::Rates,
    h_ms: f64,
    /// Current of one channel at rest, pA.
    pub current_pa: f64,
    /// Variance of one channel at rest, pA².
    pub variance_pa2: f64,
    /// d current / d(δs, δo), pA.
    pub current_gradient: [f64; 2],
    /// d variance / d(δs, δo) at π, pA².
    pub variance_gradient: [f64; 2],
    i_open_pa: f64,
    i_sub_pa: f64,
}

impl RestModel {
    /// The resting model at free energy `g0` for sample interval `h_ms`.
    pub fn new(
        params: &GatingParams,
        g0: f64,
        h_ms: f64,
        i_open_pa: f64,
        i_sub_pa: f64,
    ) -> RestModel {
        let rates = params.rates(g0);
        let pi = ChainState::equilibrium(params, g0);
        let (io, is) = (i_open_pa, i_sub_pa);
        RestModel {
            m: exp_generator(&rates, h_ms),
            pi,
            rates,
            h_ms,
            current_pa: pi.current_pa(io, is),
            variance_pa2: pi.current_variance_pa2(io, is),
            current_gradient: [is, io],
            variance_gradient: [
                is * is * (1.0 - 2.0 * pi.p_sub) - 2.0 * io * is * pi.p_open,
                io * io * (1.0 - 2.0 * pi.p_open) - 2.0 * io * is * pi.p_sub,
            ],
            i_open_pa,
            i_sub_pa,
        }
    }

    /// M^n δ, computed as exp(A n h) δ in closed form.
    pub fn propagate(&self, n: u64, delta: [f64; 2]) -> [f64; 2] {
        if n == 0 {
            return delta;
        }
        let m = exp_generator(&self.rates, n as f64 * self.h_ms);
        mul(&m, delta)
    }

    /// One step of the aggregate deviation.
    #[inline]
    pub fn step(&self, d: [f64; 2]) -> [f64; 2] {
        mul(&self.m, d)
    }

    /// One step of the aggregate second moment S (symmetric: [ss, so, oo]).
    #[inline]
    pub fn step_second(&self, s: [f64; 3]) -> [f64; 3] {
        let m = &self.m;
        // (M S Mᵀ) with S = [[a, b], [b, c]].
        let (a, b, c) = (s[0], s[1], s[2]);
        let r0 = [m[0] * a + m[1] * b, m[0] * b + m[1] * c];
        let r1 = [m[2] * a + m[3] * b, m[2] * b + m[3] * c];
        [
            r0[0] * m[0] + r0[1] * m[1],
            r0[0] * m[2] + r0[1] * m[3],
            r1[0] * m[2] + r1[1] * m[3],
        ]
    }

    /// First-order bounds on how far a channel's mean current can drift from what the
    /// resting model gives it, per unit of |G − g0| (see [`RestSensitivity`]).
    pub fn sensitivity(&self, params: &GatingParams, tau_ms: f64) -> RestSensitivity {
        let c = params.exponent_coefficients();
        let r = &self.rates;
        // ‖ΔQ p‖₁ ≤ 2 Σ_k |ΔR_k| ≤ 2 Σ_k r_k |c_k| ε (to first order in ε): every changed
        // rate moves probability from one state to another.
        let dq =
            2.0 * (r.cs * c[0].abs() + r.sc * c[1].abs() + r.so * c[2].abs() + r.os * c[3].abs());
        let k_ms = self.mixing_integral_ms();
        let i_max = self.i_open_pa.abs().max(self.i_sub_pa.abs());
        RestSensitivity {
            held_pa: i_max * dq * k_ms,
            decaying_pa: i_max * dq * k_ms.min(tau_ms),
            mixing_ms: k_ms,
            max_coefficient: c.iter().fold(0.0f64, |m, v| m.max(v.abs())),
        }
    }

    /// K = ∫₀^∞ ‖e^{Q₀ s}‖ ds, the l1 operator norm on differences of distributions
    /// (≤ 1, non-increasing in s), bounded above by a left Riemann sum on a geometric
    /// grid plus the tail; ms.
    fn mixing_integral_ms(&self) -> f64 {
        let norm = |s_ms: f64| {
            let m = exp_generator(&self.rates, s_ms);
            // Extreme points of the unit ball of sum-zero vectors: (e_i − e_j)/2, in the
            // reduced (P_s, P_o) coordinates (1, 0), (0, 1), (1, −1), each of l1 norm 2.
            [[1.0, 0.0], [0.0, 1.0], [1.0, -1.0]]
                .iter()
                .map(|d: &[f64; 2]| {
                    let (a, b) = (m[0] * d[0] + m[1] * d[1], m[2] * d[0] + m[3] * d[1]);
                    0.5 * (a.abs() + b.abs() + (a + b).abs())
                })
                .fold(0.0f64, f64::max)
                .min(1.0)
        };
        let lam = self.rates.cs + self.rates.sc + self.rates.so + self.rates.os;
        let mut s = 1e-3 / lam.max(1e-300);
        let mut integral = s; // ∫₀^s ≤ s (norm ≤ 1)
        for _ in 0..4000 {
            let next = s * 1.01;
            let n = norm(s);
            integral += (next - s) * n;
            s = next;
            if n < 1e-14 {
                break;
            }
        }
        // The tail beyond s: ≤ ‖e^{Q₀ s}‖ ∫ decay; ‖e^{Q₀ (s+t)}‖ ≤ ‖e^{Q₀ s}‖ ‖e^{Q₀ t}‖.
        integral + norm(s) * s
    }

    /// Variance reduction of the quadratic part, −Σ w (i·δ)², from S.
    #[inline]
    pub fn variance_quadratic(&self, s: &[f64; 3]) -> f64 {
        let (io, is) = (self.i_open_pa, self.i_sub_pa);
        -(is * is * s[0] + 2.0 * io * is * s[1] + io * io * s[2])
    }
}

/// How a channel's mean current responds, to first order, when its G differs from g0 by
/// ε while the resting model assumes g0. The error e of the probabilities obeys
/// e' = Q₀ e + ΔQ(t) p, so ‖e(t)‖₁ ≤ ∫ ‖e^{Q₀ (t−s)}‖ ‖ΔQ(s)‖ ds, with
/// ‖ΔQ p‖₁ ≤ 2 Σ_k r_k |c_k| ε and the current error ≤ max(|i_o|, |i_s|) ‖e‖₁.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestSensitivity {
    /// pA per unit ε held for any time (a channel the stimulus barely reaches): uses
    /// K = ∫₀^∞ ‖e^{Q₀ s}‖ ds.
    pub held_pa: f64,
    /// pA per unit ε at entry when ε then decays as e^{−t/τ} (a dormant channel whose
    /// filament relaxes): uses min(τ, K).
    pub decaying_pa: f64,
    /// K, ms.
    pub mixing_ms: f64,
    /// Largest |c_k| (the bounds are first order: valid while c ε ≪ 1).
    pub max_coefficient: f64,
}

#[inline]
fn mul(m: &[f64; 4], d: [f64; 2]) -> [f64; 2] {
    [m[0] * d[0] + m[1] * d[1], m[2] * d[0] + m[3] * d[1]]
}

/// The outer product δ δᵀ as [ss, so, oo].
#[inline]
pub fn outer(d: [f64; 2]) -> [f64; 3] {
    [d[0] * d[0], d[0] * d[1], d[1] * d[1]]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::ChannelScene;

    #[test]
    fn variance_expansion_is_exact() {
        // σ²(π + δ) = σ²(π) + ∇σ²·δ + quadratic(δδᵀ), a quadratic form: exact for any δ.
        let p = GatingParams::from_scene(&ChannelScene::default());
        let rest = RestModel::new(&p, 4.0, 0.1, -1.6, -1.136);
        let d = [0.07, -0.03];
        let q = ChainState {
            p_sub: rest.pi.p_sub + d[0],
            p_open: rest.pi.p_open + d[1],
        };
        let direct = q.current_variance_pa2(-1.6, -1.136);
        let g = rest.variance_gradient;
        let expanded =
            rest.variance_pa2 + g[0] * d[0] + g[1] * d[1] + rest.variance_quadratic(&outer(d));
        assert!((direct - expanded).abs() < 1e-14, "{direct} vs {expanded}");
    }

    #[test]
    fn power_of_m_matches_repeated_steps() {
        let p = GatingParams::from_scene(&ChannelScene::default());
        let rest = RestModel::new(&p, 7.2, 0.1, -1.6, -1.136);
        let mut d = [0.2, 0.1];
        let mut s = outer(d);
        for _ in 0..500 {
            d = rest.step(d);
            s = rest.step_second(s);
        }
        let e = rest.propagate(500, [0.2, 0.1]);
        assert!((d[0] - e[0]).abs() < 1e-14 && (d[1] - e[1]).abs() < 1e-14);
        let o = outer(e);
        for i in 0..3 {
            assert!((s[i] - o[i]).abs() < 1e-14);
        }
    }
}
