//! One sample step of one channel: the filament exactly (γ linear over the step), then the
//! chain with its rates held at the free energy of the step's midpoint.
//!
//! Holding the rates at the midpoint makes the chain step second order (an exponential
//! midpoint rule). Its local error is estimated from what the step computed anyway (the
//! change of p, the swing of G, the size of the rates); where the estimate exceeds
//! [`StepConfig::max_local_error`] (the onset of a fast step, under the bead), the step is
//! split into equal sub-steps, each propagated exactly with the rates at its own midpoint.
//! The elongation at any instant of the step is known in closed form, so sub-steps cost
//! only the chain's exponentials. Channels at rest or moving slowly take one propagator
//! per step.
//!
//! The single-step propagator is either computed exactly each time ([`ChainMode::Exact`],
//! the default) or interpolated linearly in G from a table of exact propagators for the
//! sample interval ([`ChainMode::Tabulated`]); a linear blend of two stochastic maps is
//! stochastic, so tabulated probabilities stay in the simplex. Sub-steps are always exact.

use super::chain::{ChainState, Propagator};
use super::filament::Relaxation;
use super::gating::{GatingParams, Rates};
use super::variants::GateRule;

/// How the one-step chain propagator is obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ChainMode {
    /// Closed-form exp(A h) at every step (four rate exponentials and two more).
    #[default]
    Exact,
    /// Linear interpolation in G between exact propagators tabulated every
    /// [`TABLE_DG`] over [`TABLE_G_MIN`, `TABLE_G_MAX`] (G clamped to that range, where
    /// every probability is saturated to within e^−30). A sample at which the filament
    /// holds still uses a second table, indexed by G at the sample's start, of the
    /// one-sample map while G relaxes (see [`PropagatorTable::still`]): no midpoint rule
    /// and no sub-steps while a channel relaxes after an edge.
    Tabulated,
}

/// Gauss points of the fourth-order commutator-free Magnus step (Blanes & Moan 2006).
const CF4_C1: f64 = 0.5 - 0.288_675_134_594_812_9;
const CF4_C2: f64 = 0.5 + 0.288_675_134_594_812_9;
/// Weights of the two blended generators: 1/4 ± √3/6.
const CF4_A1: f64 = 0.25 + 0.288_675_134_594_812_9;
const CF4_A2: f64 = 0.25 - 0.288_675_134_594_812_9;

/// Default target local error per sample step ([`StepConfig::max_local_error`]): at
/// 0.1 ms it keeps the probabilities within 1e-6 of a 100× finer reference (see
/// docs/channels.md for the table of error against cost).
pub const DEFAULT_MAX_LOCAL_ERROR: f64 = 1e-8;

/// Spacing of the propagator table in G.
pub const TABLE_DG: f64 = 0.01;
/// Lowest G of the propagator table.
pub const TABLE_G_MIN: f64 = -60.0;
/// Highest G of the propagator table.
pub const TABLE_G_MAX: f64 = 60.0;
/// Fewest Magnus sub-steps per entry of the still-filament table
/// ([`PropagatorTable::still`]).
pub const STILL_TABLE_SUBSTEPS: usize = 2;
/// Most Magnus sub-steps per entry of the still-filament table.
pub const STILL_TABLE_MAX_SUBSTEPS: usize = 64;

/// The dynamic state of one channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelState {
    /// Filament elongation x in co-rotating components.
    pub x: [f64; 3],
    /// The carried filament γ at the last sample.
    pub gamma: [f64; 3],
    /// Free energy G at the last sample.
    pub g: f64,
    /// Chain probabilities.
    pub chain: ChainState,
}

impl ChannelState {
    /// A channel adapted to carried filament `gamma`: x = 0, the chain at rest.
    pub fn adapted(gamma: [f64; 3], config: &StepConfig) -> ChannelState {
        let g = config.rule.resting();
        ChannelState {
            x: [0.0; 3],
            gamma,
            g,
            chain: ChainState::equilibrium(&config.params, g),
        }
    }
}

/// A table of one-step propagators indexed by G.
#[derive(Debug, Clone, PartialEq)]
pub struct PropagatorTable {
    entries: Vec<[f64; 8]>,
}

impl PropagatorTable {
    /// Tabulates exact propagators over `h_ms` for G on the fixed grid.
    pub fn new(params: &GatingParams, h_ms: f64) -> PropagatorTable {
        let n = ((TABLE_G_MAX - TABLE_G_MIN) / TABLE_DG).round() as usize + 1;
        let entries = (0..n)
            .map(|i| {
                let g = TABLE_G_MIN + i as f64 * TABLE_DG;
                let p = Propagator::exact(params, g, h_ms);
                let (m, y) = (p.m, p.fixed);
                let c0 = y[0] - m[0] * y[0] - m[1] * y[1];
                let c1 = y[1] - m[2] * y[0] - m[3] * y[1];
                let r = params.rates(g);
                let lam_h = (h_ms * (r.cs + r.sc + r.so + r.os)).min(1.0);
                [m[0], m[1], m[2], m[3], c0, c1, lam_h, 0.0]
            })
            .collect();
        PropagatorTable { entries }
    }

    /// Tabulates, for G_s on the fixed grid, the one-sample map of the chain while the
    /// filament holds still: x decays as e^{−t/τ}, so G(t) = g0 + (G_s − g0) e^{−κt/τ}
    /// exactly for every gate rule (κ from [`GateRule::offset_decay`]), and the map
    /// depends on G_s alone. Each entry composes fourth-order commutator-free Magnus
    /// sub-steps (exact exponentials of the blended rates), their number doubled from
    /// [`STILL_TABLE_SUBSTEPS`] until the map changes by less than 1e-9 (the largest
    /// swing per sub-step, c |ΔG| ≤ 0.375 × 4.7 / 4, keeps the blend positive); where
    /// that fails within [`STILL_TABLE_MAX_SUBSTEPS`] (very stiff rates, G ≪ 0) the node is
    /// marked unusable and such samples are stepped as moving ones. Built in parallel,
    /// once per parameter set and process ([`StepConfig::new`] keeps the last few).
    pub fn still(params: &GatingParams, g0: f64, kappa: f64, tau_ms: f64, h_ms: f64) -> Self {
        use rayon::prelude::*;
        let n = ((TABLE_G_MAX - TABLE_G_MIN) / TABLE_DG).round() as usize + 1;
        let entries = (0..n)
            .into_par_iter()
            .map(|i| {
                let eps = TABLE_G_MIN + i as f64 * TABLE_DG - g0;
                let rates = |t: f64| params.rates(g0 + eps * (-kappa * t / tau_ms).exp());
                // The affine map y ↦ M y + c of `subs` sub-steps, composed.
                let map = |subs: usize| {
                    let hs = h_ms / subs as f64;
                    let (mut m, mut c) = ([1.0, 0.0, 0.0, 1.0], [0.0, 0.0]);
                    for j in 0..subs {
                        let t = j as f64 * hs;
                        let (r1, r2) = (rates(t + CF4_C1 * hs), rates(t + CF4_C2 * hs));
                        let blend = |a: f64, b: f64| {
                            let r = |x: f64, y: f64| (a * x + b * y).max(f64::MIN_POSITIVE);
                            Rates {
                                cs: r(r1.cs, r2.cs),
                                sc: r(r1.sc, r2.sc),
                                so: r(r1.so, r2.so),
                                os: r(r1.os, r2.os),
                            }
                        };
                        for p in [
                            Propagator::from_rates(&blend(CF4_A1, CF4_A2), hs),
                            Propagator::from_rates(&blend(CF4_A2, CF4_A1), hs),
                        ] {
                            // y ↦ y* + P (y − y*) after y ↦ M y + c.
                            let (q, y) = (p.m, p.fixed);
                            let m_new = [
                                q[0] * m[0] + q[1] * m[2],
                                q[0] * m[1] + q[1] * m[3],
                                q[2] * m[0] + q[3] * m[2],
                                q[2] * m[1] + q[3] * m[3],
                            ];
                            let c_new = [
                                y[0] + q[0] * (c[0] - y[0]) + q[1] * (c[1] - y[1]),
                                y[1] + q[2] * (c[0] - y[0]) + q[3] * (c[1] - y[1]),
                            ];
                            (m, c) = (m_new, c_new);
                        }
                    }
                    [m[0], m[1], m[2], m[3], c[0], c[1], 0.0, 0.0]
                };
                // Double the sub-steps until the map moves by less than 1e-9 (the error
                // of the finer one is then ≈ 1/15 of that where the scheme is fourth
                // order; where the rates are stiff the limit stops it).
                let mut subs = STILL_TABLE_SUBSTEPS;
                let mut coarse = map(subs);
                loop {
                    let fine = map(2 * subs);
                    let diff = (0..6).fold(0.0f64, |d, k| d.max((fine[k] - coarse[k]).abs()));
                    subs *= 2;
                    coarse = fine;
                    if diff < 1e-9 {
                        // Converged: usable (slot 7 marks it).
                        coarse[7] = 1.0;
                        break;
                    }
                    if subs >= STILL_TABLE_MAX_SUBSTEPS {
                        break;
                    }
                }
                coarse
            })
            .collect();
        PropagatorTable { entries }
    }

    /// Advances `s` over one still sample from G = `g` at its start, where both nodes
    /// around `g` converged (see [`Self::still`]).
    #[inline]
    pub fn apply_still(&self, g: f64, s: ChainState) -> Option<ChainState> {
        if !(TABLE_G_MIN..=TABLE_G_MAX).contains(&g) {
            return None;
        }
        let u = (g - TABLE_G_MIN) / TABLE_DG;
        let i = (u as usize).min(self.entries.len() - 2);
        let (a, b) = (&self.entries[i], &self.entries[i + 1]);
        if a[7] != 1.0 || b[7] != 1.0 {
            return None;
        }
        let f = u - i as f64;
        let e = |k: usize| a[k] + f * (b[k] - a[k]);
        let ps = e(0) * s.p_sub + e(1) * s.p_open + e(4);
        let po = e(2) * s.p_sub + e(3) * s.p_open + e(5);
        Some(super::chain::simplex(ps, po))
    }

    /// Advances `s` by one sample step at free energy `g`; also returns min(1, λ h), with
    /// λ the sum of the rates (for the error estimate).
    #[inline]
    pub fn apply(&self, g: f64, s: ChainState) -> (ChainState, f64) {
        let u = ((g - TABLE_G_MIN) / TABLE_DG).clamp(0.0, (self.entries.len() - 1) as f64);
        let i = (u as usize).min(self.entries.len() - 2);
        let f = u - i as f64;
        let (a, b) = (&self.entries[i], &self.entries[i + 1]);
        let e = |k: usize| a[k] + f * (b[k] - a[k]);
        // The affine map y ↦ M y + c, with c = (I − M) y*, blended entry by entry.
        let ps = e(0) * s.p_sub + e(1) * s.p_open + e(4);
        let po = e(2) * s.p_sub + e(3) * s.p_open + e(5);
        (super::chain::simplex(ps, po), e(6))
    }
}

/// Everything a step needs that is shared by all channels of a scene.
#[derive(Debug, Clone)]
pub struct StepConfig {
    /// Sample interval h, ms.
    pub h_ms: f64,
    /// Filament relaxation time τ, ms.
    pub tau_ms: f64,
    /// Gating rule of the model.
    pub rule: GateRule,
    /// Kinetic parameters.
    pub params: GatingParams,
    /// Target local error of one sample step in the probabilities (the step is split
    /// into sub-steps until the estimate meets it).
    pub max_local_error: f64,
    /// Largest |c| of the rate exponents c G.
    max_coefficient: f64,
    /// Most sub-steps per sample step.
    pub max_substeps: usize,
    full: Relaxation,
    half: Relaxation,
    table: Option<PropagatorTable>,
    still_table: Option<std::sync::Arc<PropagatorTable>>,
}

/// The still-filament tables built so far in this process, by their parameters (the
/// last few; each costs ≈ 0.1 s of CPU).
static STILL_TABLES: std::sync::Mutex<Vec<([u64; 9], std::sync::Arc<PropagatorTable>)>> =
    std::sync::Mutex::new(Vec::new());

fn still_table(
    params: &GatingParams,
    g0: f64,
    kappa: f64,
    tau_ms: f64,
    h_ms: f64,
) -> std::sync::Arc<PropagatorTable> {
    let key = [
        params.r_cs_per_ms.to_bits(),
        params.b.to_bits(),
        params.r_so_per_ms.to_bits(),
        params.d.to_bits(),
        params.a.to_bits() ^ u64::from(params.printed_r_os),
        g0.to_bits(),
        kappa.to_bits(),
        tau_ms.to_bits(),
        h_ms.to_bits(),
    ];
    if let Ok(cache) = STILL_TABLES.lock()
        && let Some((_, t)) = cache.iter().find(|(k, _)| *k == key)
    {
        return t.clone();
    }
    let t = std::sync::Arc::new(PropagatorTable::still(params, g0, kappa, tau_ms, h_ms));
    if let Ok(mut cache) = STILL_TABLES.lock() {
        if cache.len() >= 8 {
            cache.remove(0);
        }
        cache.push((key, t.clone()));
    }
    t
}

impl StepConfig {
    /// A configuration for sample interval `h_ms`.
    pub fn new(
        h_ms: f64,
        tau_ms: f64,
        rule: GateRule,
        params: GatingParams,
        max_local_error: f64,
        max_substeps: usize,
        mode: ChainMode,
    ) -> StepConfig {
        StepConfig {
            h_ms,
            tau_ms,
            rule,
            params,
            max_local_error,
            max_coefficient: params
                .exponent_coefficients()
                .iter()
                .fold(0.0f64, |m, c| m.max(c.abs())),
            max_substeps: max_substeps.max(1),
            full: Relaxation::new(tau_ms, h_ms),
            half: Relaxation::new(tau_ms, 0.5 * h_ms),
            table: match mode {
                ChainMode::Exact => None,
                ChainMode::Tabulated => Some(PropagatorTable::new(&params, h_ms)),
            },
            still_table: match mode {
                ChainMode::Exact => None,
                ChainMode::Tabulated => Some(still_table(
                    &params,
                    rule.resting(),
                    rule.offset_decay(),
                    tau_ms,
                    h_ms,
                )),
            },
        }
    }

    /// Advances one channel by one sample step to carried filament `gamma_new`; returns
    /// the number of chain propagators used (1 unless sub-stepped).
    #[inline]
    pub fn step(&self, st: &mut ChannelState, gamma_new: [f64; 3], dir: &[f64; 2]) -> usize {
        if let Some(t) = &self.still_table
            && gamma_new == st.gamma
            && let Some(chain) = t.apply_still(st.g, st.chain)
        {
            // The filament holds still: the tabulated relaxation map of G at the start.
            let x_end = self.full.advance(st.x, [0.0; 3]);
            st.chain = chain;
            st.x = x_end;
            st.g = self.rule.free_energy(&x_end, dir);
            return 1;
        }
        let inv_h = 1.0 / self.h_ms;
        let v = [
            (gamma_new[0] - st.gamma[0]) * inv_h,
            (gamma_new[1] - st.gamma[1]) * inv_h,
            (gamma_new[2] - st.gamma[2]) * inv_h,
        ];
        let x_end = self.full.advance(st.x, v);
        let x_mid = self.half.advance(st.x, v);
        let g_end = self.rule.free_energy(&x_end, dir);
        let g_mid = self.rule.free_energy(&x_mid, dir);
        let spread = (g_end - st.g)
            .abs()
            .max(2.0 * (g_mid - 0.5 * (g_end + st.g)).abs());
        let (one, lam_h) = match &self.table {
            Some(t) => t.apply(g_mid, st.chain),
            None => {
                let r = self.params.rates(g_mid);
                let lam_h = (self.h_ms * (r.cs + r.sc + r.so + r.os)).min(1.0);
                // The stationary point from the rate ratios (log space only for extreme
                // rates), sparing three exponentials.
                (Propagator::from_rates(&r, self.h_ms).apply(st.chain), lam_h)
            }
        };
        // Local error of the midpoint rule (rates held at the midpoint) while G moves by
        // ΔG over the step: about |Δp| [(cΔG)²/24 + min(1, λh) cΔG/12], from the curvature
        // of the rates and from the commutator of the generators (second Magnus term);
        // Δp is the step's change of p, c the largest rate-exponent coefficient, λ the
        // sum of the rates. n equal sub-steps divide it by n².
        let dp = (one.p_sub - st.chain.p_sub)
            .abs()
            .max((one.p_open - st.chain.p_open).abs())
            .max((one.p_closed() - st.chain.p_closed()).abs());
        let cg = self.max_coefficient * spread;
        let estimate = dp * cg * (cg / 24.0 + lam_h / 12.0);
        let mut used = 1;
        if estimate <= self.max_local_error || !estimate.is_finite() {
            st.chain = one;
        } else {
            // Fourth-order commutator-free Magnus sub-steps (two exponentials each, the
            // rates at the two Gauss points blended): the midpoint estimate's square
            // root of a square root sets their number, and each sub-step's swing c ΔG is
            // kept below 4 so the blended rates stay positive (α1 R(t1) + α2 R(t2) > 0
            // needs R(t2)/R(t1) < α1/|α2| ≈ 13.9, i.e. c ΔG (c2 − c1) < 2.6).
            let n = ((estimate / self.max_local_error).sqrt().sqrt().ceil() as usize)
                .max((cg / 4.0).ceil() as usize)
                .clamp(1, self.max_substeps);
            st.chain = self.magnus(st.x, v, dir, st.chain, n);
            used = n;
        }
        st.x = x_end;
        st.gamma = gamma_new;
        st.g = g_end;
        used
    }

    /// The chain over one sample step in `n` fourth-order commutator-free Magnus
    /// sub-steps (two exponentials each, the rates at the two Gauss points blended),
    /// from elongation `x0` with carried velocity `v`. Each sub-step's swing c ΔG must
    /// stay below 4 so the blended rates stay positive (α1 R(t1) + α2 R(t2) > 0 needs
    /// R(t2)/R(t1) < α1/|α2| ≈ 13.9, i.e. c ΔG (c2 − c1) < 2.6); [`Self::step`] ensures it.
    fn magnus(
        &self,
        x0: [f64; 3],
        v: [f64; 3],
        dir: &[f64; 2],
        mut chain: ChainState,
        n: usize,
    ) -> ChainState {
        let hs = self.h_ms / n as f64;
        // e^{−s/τ} at the Gauss points of sub-step j: e^{−j hs/τ} e^{−c hs/τ}.
        let tau = self.tau_ms;
        let (d_sub, d1, d2) = (
            (-hs / tau).exp(),
            (-CF4_C1 * hs / tau).exp(),
            (-CF4_C2 * hs / tau).exp(),
        );
        let rates_at = |decay: f64| {
            let r = Relaxation {
                tau_ms: tau,
                decay,
                gain_ms: tau * (1.0 - decay),
            };
            self.params
                .rates(self.rule.free_energy(&r.advance(x0, v), dir))
        };
        let mut d_start = 1.0;
        for _ in 0..n {
            let r1 = rates_at(d_start * d1);
            let r2 = rates_at(d_start * d2);
            d_start *= d_sub;
            let blend = |a: f64, b: f64| {
                let r = |x: f64, y: f64| (a * x + b * y).max(f64::MIN_POSITIVE);
                Rates {
                    cs: r(r1.cs, r2.cs),
                    sc: r(r1.sc, r2.sc),
                    so: r(r1.so, r2.so),
                    os: r(r1.os, r2.os),
                }
            };
            let first = Propagator::from_rates(&blend(CF4_A1, CF4_A2), hs);
            let second = Propagator::from_rates(&blend(CF4_A2, CF4_A1), hs);
            chain = second.apply(first.apply(chain));
        }
        chain
    }

    /// One sample step with exactly `n` Magnus sub-steps (for measuring the sub-step
    /// error against more sub-steps); returns `n`.
    pub fn step_with_substeps(
        &self,
        st: &mut ChannelState,
        gamma_new: [f64; 3],
        dir: &[f64; 2],
        n: usize,
    ) -> usize {
        let inv_h = 1.0 / self.h_ms;
        let v = [
            (gamma_new[0] - st.gamma[0]) * inv_h,
            (gamma_new[1] - st.gamma[1]) * inv_h,
            (gamma_new[2] - st.gamma[2]) * inv_h,
        ];
        let x_end = self.full.advance(st.x, v);
        st.chain = self.magnus(st.x, v, dir, st.chain, n.max(1));
        st.x = x_end;
        st.gamma = gamma_new;
        st.g = self.rule.free_energy(&x_end, dir);
        n.max(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::channels::chain::euler_step;
    use crate::scene::ChannelScene;
    use proptest::prelude::*;

    fn config(h_ms: f64, g0: f64, g1: f64, mode: ChainMode) -> StepConfig {
        let c = ChannelScene::default();
        StepConfig::new(
            h_ms,
            c.tau_ms,
            GateRule::Symmetric { g0, g1 },
            GatingParams::from_scene(&c),
            TOL.with(|t| t.get()),
            4096,
            mode,
        )
    }

    thread_local! {
        static TOL: std::cell::Cell<f64> = const { std::cell::Cell::new(DEFAULT_MAX_LOCAL_ERROR) };
        static USED: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
    }

    /// A filtered step of tangential size `size` from t = 1 ms (rise ≈ 0.4 ms), back
    /// at t = 21 ms: the carried filament of a channel under the bead.
    fn stimulus(t_ms: f64, size: f64) -> [f64; 3] {
        let edge = |t: f64| {
            if t <= 0.0 {
                0.0
            } else {
                1.0 - (-(t / 0.2).powi(2)).exp()
            }
        };
        let s = edge(t_ms - 1.0) - edge(t_ms - 21.0);
        [0.3 + 0.6 * size * s, -0.2 + 0.8 * size * s, 0.9]
    }

    /// Runs the coarse stepper at `h` and a reference at h/100 on the same piecewise-linear
    /// input; returns the largest probability difference at the coarse sample times.
    fn max_error(size: f64, mode: ChainMode, euler: bool) -> f64 {
        let h = 0.1;
        let (g0, g1) = (7.2, 500.0);
        let coarse = config(h, g0, g1, mode);
        let fine = config(h / 100.0, g0, g1, ChainMode::Exact);
        let start = stimulus(0.0, size);
        let mut a = ChannelState::adapted(start, &coarse);
        let mut b = a;
        let mut x_euler = [0.0; 3];
        let mut worst: f64 = 0.0;
        let dir = [1.0, 0.0];
        for n in 1..400 {
            let (g_prev, g_next) = (
                stimulus((n - 1) as f64 * h, size),
                stimulus(n as f64 * h, size),
            );
            if euler {
                // Forward Euler for the filament and the chain, rates at the step start.
                let gate = coarse.rule.free_energy(&x_euler, &dir);
                a.chain = euler_step(&coarse.params, gate, h, a.chain);
                for k in 0..3 {
                    x_euler[k] += (g_next[k] - g_prev[k]) - h * x_euler[k] / coarse.tau_ms;
                }
                x_euler[2] = x_euler[2].max(0.0);
            } else {
                let n = coarse.step(&mut a, g_next, &dir);
                USED.with(|u| u.set(u.get() + n));
            }
            for m in 1..=100 {
                let f = m as f64 / 100.0;
                let g = [0, 1, 2].map(|k| g_prev[k] + f * (g_next[k] - g_prev[k]));
                fine.step(&mut b, g, &dir);
            }
            let e = (a.chain.p_open - b.chain.p_open)
                .abs()
                .max((a.chain.p_sub - b.chain.p_sub).abs());
            worst = worst.max(if e.is_finite() { e } else { f64::INFINITY });
        }
        worst
    }

    #[test]
    fn exact_step_matches_fine_reference() {
        // Sizes: a channel at the edge of the deformation (0.005, G swings by 2.5) and one
        // under the bead (0.05, G from 7.2 down to −18).
        for size in [0.005, 0.02, 0.05, 0.2] {
            let exact = max_error(size, ChainMode::Exact, false);
            let table = max_error(size, ChainMode::Tabulated, false);
            assert!(exact < 1e-6, "size {size}: exact error {exact:e}");
            assert!(table < 1e-6, "size {size}: tabulated error {table:e}");
        }
    }

    /// The error table of docs/channels.md, and what it shows: a tighter target costs more
    /// propagators and does not raise the error beyond the 100× finer reference's floor
    /// (~1e-6 at any target); at the default target the exact and tabulated steps are
    /// within 1e-6, and forward Euler (the rates of the step's start) is worse at every
    /// size (`cargo test --release --lib stepping::tests::error_table -- --nocapture`
    /// prints it).
    #[test]
    fn error_table() {
        for size in [0.005, 0.05, 0.2] {
            let mut last_cost = 0.0;
            for tol in [1e-6, 1e-7, 1e-8, 1e-9] {
                TOL.with(|t| t.set(tol));
                USED.with(|u| u.set(0));
                let e = max_error(size, ChainMode::Exact, false);
                let cost = USED.with(|u| u.get()) as f64 / 399.0;
                eprintln!("tol {tol:e} size {size}: error {e:.2e}, propagators per step {cost:.2}");
                assert!(e < 1e-5, "tol {tol:e} size {size}: error {e:e}");
                assert!(
                    cost >= last_cost,
                    "tol {tol:e} size {size}: {cost} < {last_cost}"
                );
                last_cost = cost;
            }
        }
        TOL.with(|t| t.set(DEFAULT_MAX_LOCAL_ERROR));
        for size in [0.005, 0.02, 0.05, 0.2] {
            let exact = max_error(size, ChainMode::Exact, false);
            let table = max_error(size, ChainMode::Tabulated, false);
            let euler = max_error(size, ChainMode::Exact, true);
            eprintln!(
                "size {size}: exact {exact:.2e}  tabulated {table:.2e}  forward Euler {euler:.2e}"
            );
            assert!(
                exact < 1e-6 && table < 1e-6,
                "size {size}: {exact:e}, {table:e}"
            );
            assert!(
                euler.is_nan() || euler > 10.0 * exact,
                "size {size}: Euler {euler:e}"
            );
        }
    }

    /// How conservative the sub-step count is: for every sample the default estimate
    /// sub-steps, the local error of that sample step (same start state) against the same
    /// scheme with 64× more sub-steps, relative to the target, for targets 1e-6 and 1e-8
    /// and couplings g1 = 500 and 1500. The estimate keeps every sub-stepped sample within
    /// a small factor of its target (2.3 at worst on these stimuli; asserted ≤ 4):
    /// `cargo test --release --lib stepping::tests::substep_local_error -- --nocapture`.
    #[test]
    fn substep_local_error() {
        for g1 in [500.0, 1500.0] {
            for tol in [1e-6, 1e-8] {
                TOL.with(|t| t.set(tol));
                let coarse = config(0.1, 7.2, g1, ChainMode::Exact);
                let dir = [1.0, 0.0];
                for size in [0.005, 0.02, 0.05, 0.2] {
                    let mut a = ChannelState::adapted(stimulus(0.0, size), &coarse);
                    let (mut worst, mut sum_n, mut count) = (0.0f64, 0usize, 0usize);
                    for n in 1..400 {
                        let g = stimulus(n as f64 * 0.1, size);
                        let mut b = a;
                        let used = coarse.step(&mut b, g, &dir);
                        if used > 1 {
                            // The same sub-steps, 64 times as many.
                            let mut c = a;
                            coarse.step_with_substeps(&mut c, g, &dir, used * 64);
                            let e = (b.chain.p_open - c.chain.p_open)
                                .abs()
                                .max((b.chain.p_sub - c.chain.p_sub).abs());
                            worst = worst.max(e / tol);
                            sum_n += used;
                            count += 1;
                        }
                        a = b;
                    }
                    eprintln!(
                        "g1 {g1} tol {tol:e} size {size}: {count} sub-stepped samples, \
                         mean {:.1} sub-steps, worst local error / tol {worst:.2e}",
                        sum_n as f64 / count.max(1) as f64
                    );
                    assert!(worst <= 4.0, "g1 {g1} tol {tol:e} size {size}: {worst}");
                }
            }
        }
        TOL.with(|t| t.set(DEFAULT_MAX_LOCAL_ERROR));
    }

    #[test]
    fn still_table_matches_finer_substeps() {
        // Entries against 2048 sub-steps, over the whole G range (g0 = 7.2).
        let params = GatingParams::from_scene(&ChannelScene::default());
        let clock = std::time::Instant::now();
        let t = PropagatorTable::still(&params, 7.2, 1.0, 1.4, 0.1);
        eprintln!(
            "still table built in {:.3} s",
            clock.elapsed().as_secs_f64()
        );
        let mut worst = 0.0f64;
        let usable = t.entries.iter().filter(|e| e[7] == 1.0).count();
        eprintln!("still table: {usable} of {} nodes usable", t.entries.len());
        assert!(usable > t.entries.len() / 2);
        for (i, e) in t.entries.iter().enumerate().step_by(97) {
            if e[7] != 1.0 {
                continue;
            }
            let eps = TABLE_G_MIN + i as f64 * TABLE_DG - 7.2;
            // The reference: the same map from 128 sub-steps of the Magnus step.
            // A directional rule reaches G on both sides of g0: G = g0 − g2 x₁.
            let cfg = StepConfig::new(
                0.1,
                1.4,
                GateRule::Directional {
                    g0: 7.2,
                    g2: 1500.0,
                    cut: false,
                },
                params,
                1e-8,
                4096,
                ChainMode::Exact,
            );
            let x0 = [-eps / 1500.0, 0.0, 0.0];
            for start in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (0.3, 0.2)] {
                let s = ChainState {
                    p_sub: start.0,
                    p_open: start.1,
                };
                let want = cfg.magnus(x0, [0.0; 3], &[1.0, 0.0], s, 2048);
                let got = (
                    e[0] * s.p_sub + e[1] * s.p_open + e[4],
                    e[2] * s.p_sub + e[3] * s.p_open + e[5],
                );
                worst = worst
                    .max((got.0 - want.p_sub).abs())
                    .max((got.1 - want.p_open).abs());
            }
        }
        eprintln!("still table: worst {worst:.2e} against 2048 sub-steps");
        assert!(worst < 1e-8, "worst {worst:e}");
    }

    #[test]
    fn forward_euler_is_worse() {
        for size in [0.005, 0.05] {
            let exact = max_error(size, ChainMode::Exact, false);
            let euler = max_error(size, ChainMode::Exact, true);
            assert!(
                euler > 100.0 * exact,
                "size {size}: euler {euler:e}, exact {exact:e}"
            );
        }
    }

    #[test]
    fn chain_relaxes_to_boltzmann_ratios_with_force_held() {
        // Eq 7 with Eq 10: P_s/P_c = e^{−(1−a)G}, P_o/P_s = e^{−aG}, whatever the start.
        let c = ChannelScene::default();
        let params = GatingParams::from_scene(&c);
        for g in [-4.0, 0.0, 2.0, 7.2] {
            let prop = Propagator::exact(&params, g, 0.1);
            let mut s = ChainState {
                p_sub: 0.0,
                p_open: 0.0,
            };
            for _ in 0..100_000 {
                s = prop.apply(s);
            }
            let ratio_sc = s.p_sub / s.p_closed();
            let ratio_os = s.p_open / s.p_sub;
            assert!(
                (ratio_sc / (-(1.0 - c.a) * g).exp() - 1.0).abs() < 1e-9,
                "g {g}"
            );
            assert!((ratio_os / (-c.a * g).exp() - 1.0).abs() < 1e-9, "g {g}");
        }
        // The printed R_os exponent relaxes elsewhere: Eq 7 fails.
        let mut printed = params;
        printed.printed_r_os = true;
        let prop = Propagator::exact(&printed, 2.0, 0.1);
        let mut s = ChainState {
            p_sub: 0.0,
            p_open: 0.0,
        };
        for _ in 0..100_000 {
            s = prop.apply(s);
        }
        assert!((s.p_open / s.p_sub / (-c.a * 2.0f64).exp() - 1.0).abs() > 0.1);
    }

    /// Random rates and gate coupling, random jumps of γ, each held for 0–3 more samples
    /// (the still-filament path): the state stays a probability vector.
    fn stays_in_simplex(
        (r_cs, r_so, b, d, a): (f64, f64, f64, f64, f64),
        g0: f64,
        log_g1: f64,
        h: f64,
        moves: Vec<(f64, f64, f64, usize)>,
        mode: ChainMode,
    ) -> Result<(), TestCaseError> {
        let params = GatingParams {
            r_cs_per_ms: r_cs,
            b,
            r_so_per_ms: r_so,
            d,
            a,
            printed_r_os: false,
        };
        let rule = GateRule::Symmetric {
            g0,
            g1: 10f64.powf(log_g1),
        };
        let cfg = StepConfig::new(h, 1.4, rule, params, 1e-9, 64, mode);
        let mut st = ChannelState::adapted([0.0, 1.0, 0.0], &cfg);
        for (x, y, z, hold) in moves {
            for _ in 0..=hold {
                cfg.step(&mut st, [x, y, z], &[1.0, 0.0]);
                let c = st.chain;
                prop_assert!(c.p_sub.is_finite() && c.p_open.is_finite());
                prop_assert!((0.0..=1.0).contains(&c.p_sub) && (0.0..=1.0).contains(&c.p_open));
                prop_assert!(c.p_closed() >= -1e-12);
                prop_assert!((c.p_closed() + c.p_sub + c.p_open - 1.0).abs() < 1e-12);
                prop_assert!(st.x.iter().all(|v| v.is_finite()) && st.x[2] >= 0.0);
            }
        }
        Ok(())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        #[test]
        fn probabilities_stay_in_simplex(
            rates in (1e-4f64..1e3, 1e-4f64..1e3, -1.0f64..0.0, -1.0f64..0.0, 0.0f64..1.0),
            g0 in -50.0f64..50.0, log_g1 in -2.0f64..8.0,
            h in 1e-3f64..10.0,
            moves in proptest::collection::vec((-1e3f64..1e3, -1e3f64..1e3, -1e3f64..1e3, 0usize..4), 1..40),
        ) {
            stays_in_simplex(rates, g0, log_g1, h, moves, ChainMode::Exact)?;
        }
    }

    proptest! {
        // Each case builds its own two propagator tables (≈ 0.1 s): fewer cases.
        #![proptest_config(ProptestConfig::with_cases(24))]

        #[test]
        fn tabulated_probabilities_stay_in_simplex(
            rates in (1e-4f64..1e3, 1e-4f64..1e3, -1.0f64..0.0, -1.0f64..0.0, 0.0f64..1.0),
            g0 in -50.0f64..50.0, log_g1 in -2.0f64..8.0,
            h in 1e-3f64..10.0,
            moves in proptest::collection::vec((-1e3f64..1e3, -1e3f64..1e3, -1e3f64..1e3, 0usize..4), 1..40),
        ) {
            stays_in_simplex(rates, g0, log_g1, h, moves, ChainMode::Tabulated)?;
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        #[test]
        fn extreme_free_energies_give_no_nan(g in proptest::num::f64::NORMAL, h in 1e-6f64..1e6) {
            let params = GatingParams::from_scene(&ChannelScene::default());
            let s = Propagator::exact(&params, g, h).apply(ChainState { p_sub: 0.2, p_open: 0.3 });
            prop_assert!(s.p_sub.is_finite() && s.p_open.is_finite());
            prop_assert!(s.p_closed() >= -1e-12 && s.p_sub >= 0.0 && s.p_open >= 0.0);
        }
    }
}
