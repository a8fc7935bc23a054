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

    /// Variance reduction of the quadratic part, −Σ w (i·δ)², from S.
    #[inline]
    pub fn variance_quadratic(&self, s: &[f64; 3]) -> f64 {
        let (io, is) = (self.i_open_pa, self.i_sub_pa);
        -(is * is * s[0] + 2.0 * io * is * s[1] + io * io * s[2])
    }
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
