//! One sample step of one channel: the filament exactly (γ linear over the step), then the
//! chain with its rates held at the free energy of the step's midpoint.
//!
//! Holding the rates at the midpoint makes the chain step second order in the change of G
//! over the step (an exponential midpoint rule). Where G moves by more than
//! [`StepConfig::max_delta_g`] within one step (the onset of a fast step, under the bead),
//! the step is split into equal sub-steps, each propagated exactly with the rates at its
//! own midpoint; the elongation at any instant of the step is known in closed form, so
//! sub-steps cost only the chain's exponentials. Channels at rest or moving slowly take
//! one propagator per step.
//!
//! The single-step propagator is either computed exactly each time ([`ChainMode::Exact`],
//! the default) or interpolated linearly in G from a table of exact propagators for the
//! sample interval ([`ChainMode::Tabulated`]); a linear blend of two stochastic maps is
//! stochastic, so tabulated probabilities stay in the simplex. Sub-steps are always exact.

use super::chain::{ChainState, Propagator};
use super::filament::Relaxation;
use super::gating::GatingParams;
use super::variants::GateRule;

/// How the one-step chain propagator is obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ChainMode {
    /// Closed-form exp(A h) at every step (four rate exponentials and two more).
    #[default]
    Exact,
    /// Linear interpolation in G between exact propagators tabulated every
    /// [`TABLE_DG`] over [`TABLE_G_MIN`, `TABLE_G_MAX`] (G clamped to that range, where
    /// every probability is saturated to within e^−30).
    Tabulated,
}

/// Spacing of the propagator table in G.
pub const TABLE_DG: f64 = 0.004;
/// Lowest G of the propagator table.
pub const TABLE_G_MIN: f64 = -60.0;
/// Highest G of the propagator table.
pub const TABLE_G_MAX: f64 = 60.0;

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
    entries: Vec<[f64; 6]>,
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
                [m[0], m[1], m[2], m[3], c0, c1]
            })
            .collect();
        PropagatorTable { entries }
    }

    /// Advances `s` by one sample step at free energy `g`.
    #[inline]
    pub fn apply(&self, g: f64, s: ChainState) -> ChainState {
        let u = ((g - TABLE_G_MIN) / TABLE_DG).clamp(0.0, (self.entries.len() - 1) as f64);
        let i = (u as usize).min(self.entries.len() - 2);
        let f = u - i as f64;
        let (a, b) = (&self.entries[i], &self.entries[i + 1]);
        let e = |k: usize| a[k] + f * (b[k] - a[k]);
        // The affine map y ↦ M y + c, with c = (I − M) y*, blended entry by entry.
        let ps = e(0) * s.p_sub + e(1) * s.p_open + e(4);
        let po = e(2) * s.p_sub + e(3) * s.p_open + e(5);
        super::chain::simplex(ps, po)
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
    /// Largest change of G handled by one propagator; larger changes are sub-stepped.
    pub max_delta_g: f64,
    /// Most sub-steps per sample step.
    pub max_substeps: usize,
    full: Relaxation,
    half: Relaxation,
    table: Option<PropagatorTable>,
}

impl StepConfig {
    /// A configuration for sample interval `h_ms`.
    pub fn new(
        h_ms: f64,
        tau_ms: f64,
        rule: GateRule,
        params: GatingParams,
        max_delta_g: f64,
        max_substeps: usize,
        mode: ChainMode,
    ) -> StepConfig {
        StepConfig {
            h_ms,
            tau_ms,
            rule,
            params,
            max_delta_g,
            max_substeps: max_substeps.max(1),
            full: Relaxation::new(tau_ms, h_ms),
            half: Relaxation::new(tau_ms, 0.5 * h_ms),
            table: match mode {
                ChainMode::Exact => None,
                ChainMode::Tabulated => Some(PropagatorTable::new(&params, h_ms)),
            },
        }
    }

    /// Advances one channel by one sample step to carried filament `gamma_new`; returns
    /// the number of chain propagators used (1 unless sub-stepped).
    #[inline]
    pub fn step(&self, st: &mut ChannelState, gamma_new: [f64; 3], dir: &[f64; 2]) -> usize {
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
        let used = if spread <= self.max_delta_g || !spread.is_finite() {
            st.chain = match &self.table {
                Some(t) => t.apply(g_mid, st.chain),
                None => Propagator::exact(&self.params, g_mid, self.h_ms).apply(st.chain),
            };
            1
        } else {
            let n = ((spread / self.max_delta_g).ceil() as usize).clamp(1, self.max_substeps);
            let hs = self.h_ms / n as f64;
            for j in 0..n {
                let s = (j as f64 + 0.5) * hs;
                let xs = Relaxation::new(self.tau_ms, s).advance(st.x, v);
                let gs = self.rule.free_energy(&xs, dir);
                st.chain = Propagator::exact(&self.params, gs, hs).apply(st.chain);
            }
            n
        };
        st.x = x_end;
        st.gamma = gamma_new;
        st.g = g_end;
        used
    }
}
