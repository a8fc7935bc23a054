//! The filament's elongation x (Eq 5, MODEL.md "Filament"): `dx/dt + x/τ = dγ/dt` in
//! the channel's co-rotating components, with the membrane constraint `x₃ ≥ 0`.
//!
//! Over a step of length h in which the carried filament γ moves linearly (velocity v),
//! each component obeys a linear ODE with constant forcing, solved exactly:
//!
//! ```text
//! x(s) = x(0) e^{−s/τ} + v τ (1 − e^{−s/τ}),   0 ≤ s ≤ h.
//! ```
//!
//! Each component moves monotonically from x(0) towards vτ, so the constrained solution
//! (the membrane holds x₃ at 0 once reached while v₃ pushes it down) is exactly
//! `max(x₃(s), 0)` when x₃(0) ≥ 0: the constraint costs nothing and stays exact.

/// The decay factors of one step, shared by every channel of a scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Relaxation {
    /// τ, ms.
    pub tau_ms: f64,
    /// e^{−s/τ} for the sub-interval s.
    pub decay: f64,
    /// τ (1 − e^{−s/τ}), ms: what a unit velocity adds over s.
    pub gain_ms: f64,
}

impl Relaxation {
    /// Factors for a sub-interval of `s_ms` with relaxation time `tau_ms`.
    #[inline]
    pub fn new(tau_ms: f64, s_ms: f64) -> Relaxation {
        let decay = (-s_ms / tau_ms).exp();
        Relaxation {
            tau_ms,
            decay,
            // −expm1 keeps τ(1 − e^{−s/τ}) accurate for s ≪ τ.
            gain_ms: -tau_ms * (-s_ms / tau_ms).exp_m1(),
        }
    }

    /// x after the sub-interval, from x at its start and the carried velocity `v` (per
    /// ms), with the membrane constraint on the third (normal) component.
    #[inline]
    pub fn advance(&self, x: [f64; 3], v: [f64; 3]) -> [f64; 3] {
        [
            x[0] * self.decay + v[0] * self.gain_ms,
            x[1] * self.decay + v[1] * self.gain_ms,
            (x[2] * self.decay + v[2] * self.gain_ms).max(0.0),
        ]
    }
}

/// The tangential force magnitude 𝓕 = k |(x₁, x₂)| with k = 1 (Eq 9).
#[inline]
pub fn tangential_force(x: &[f64; 3]) -> f64 {
    (x[0] * x[0] + x[1] * x[1]).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_analytic_ramp_response() {
        // γ = v t from rest: x(t) = v τ (1 − e^{−t/τ}); stepping in 1000 pieces must land
        // on the closed form (the propagator composes exactly).
        let (tau, v) = (1.4, [0.01, -0.02, 0.005]);
        let step = Relaxation::new(tau, 0.01);
        let mut x = [0.0; 3];
        for _ in 0..1000 {
            x = step.advance(x, v);
        }
        for i in 0..3 {
            let exact = v[i] * tau * (1.0 - (-10.0f64 / tau).exp());
            assert!((x[i] - exact).abs() < 1e-15, "{i}: {} vs {exact}", x[i]);
        }
    }

    #[test]
    fn membrane_holds_normal_component() {
        // Pushed down from x₃ = 0.01 at v₃ = −0.1/ms: reaches 0 and stays there, while a
        // fine-step projected Euler integration agrees.
        let tau = 1.4;
        let coarse = Relaxation::new(tau, 1.0).advance([0.0, 0.0, 0.01], [0.0, 0.0, -0.1]);
        assert_eq!(coarse[2], 0.0);
        let mut x3 = 0.01f64;
        let dt = 1e-6;
        for _ in 0..1_000_000 {
            x3 = (x3 + dt * (-0.1 - x3 / tau)).max(0.0);
        }
        assert!(x3.abs() < 1e-9);
        // Moving up is unconstrained.
        let up = Relaxation::new(tau, 1.0).advance([0.0, 0.0, 0.0], [0.0, 0.0, 0.1]);
        assert!((up[2] - 0.1 * tau * (1.0 - (-1.0f64 / tau).exp())).abs() < 1e-15);
    }
}
