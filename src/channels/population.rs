//! One realization of the quenched disorder (MODEL.md section 2): where the channels sit,
//! their angle around the neurite, the initial direction of their filaments and, for the
//! directional model, their preferred direction.
//!
//! Every realization draws from its own ChaCha8 stream: the generator is seeded with the
//! scene's seed and its stream number set to the realization index, so realization k is
//! the same whatever the number of threads or realizations, on every machine.
//!
//! Inter-punctum intervals (IPI): `ln(IPI/µm) ~ N(μ, σ²)` with intervals of `ipi_max_um`
//! or more redrawn (the lab's sampler, after Cueva et al. 2007; μ = 0.2, σ = 2.34,
//! max 15 µm gives a mean of 2.25 µm). Channel angle θ: uniform on [0, 2π). Filament
//! Γ̂(0): uniform on the hemisphere with non-negative ŵ3 component (z uniform on [0, 1],
//! azimuth uniform), |Γ(0)| = 1; or uniform on the tangent circle for the
//! tangential variants.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::scene::{ChannelModel, Scene};

/// Most channels one realization may hold; a scene that would place more (an absurd IPI
/// distribution) is refused rather than allocated.
pub const MAX_CHANNELS: usize = 200_000;

/// Most redraws of one interval before the IPI distribution is declared unusable.
pub const MAX_REDRAWS: usize = 10_000;

/// Why a population could not be drawn.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PopulationError {
    /// The IPI distribution almost never yields an interval below the cut.
    #[error(
        "[channels] ipi_log_mean = {log_mean}, ipi_log_sd = {log_sd}: {MAX_REDRAWS} draws in a row were ≥ ipi_max_um = {max_um} µm"
    )]
    IpiCut {
        /// μ of ln(IPI).
        log_mean: f64,
        /// σ of ln(IPI).
        log_sd: f64,
        /// The cut, µm.
        max_um: f64,
    },
    /// The intervals are so short that the neurite would hold too many channels.
    #[error(
        "[channels] the IPI distribution places more than {MAX_CHANNELS} channels on a {length_um} µm neurite"
    )]
    TooManyChannels {
        /// Neurite length, µm.
        length_um: f64,
    },
}

/// One channel of one realization (its quenched parameters).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Channel {
    /// Axial position from the bead's axis, µm (positive: posterior).
    pub y_um: f64,
    /// Angle θ around the neurite, rad.
    pub theta_rad: f64,
    /// Initial filament direction Γ̂(0) in (ŵ1, ŵ2, ŵ3) components, unit length.
    pub gamma0: [f64; 3],
    /// Preferred direction v in the tangent plane, (ŵ1, ŵ2) components (directional model).
    pub direction: [f64; 2],
}

/// The generator of realization `index` for a scene seed (see the module docs).
pub fn realization_rng(seed: u64, index: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index);
    rng
}

/// One inter-punctum interval, µm: log-normal, redrawn at or above `max_um`.
pub fn sample_ipi(
    rng: &mut ChaCha8Rng,
    log_mean: f64,
    log_sd: f64,
    max_um: f64,
) -> Result<f64, PopulationError> {
    for _ in 0..MAX_REDRAWS {
        let z: f64 = StandardNormal.sample(rng);
        let ipi = (log_mean + log_sd * z).exp();
        if ipi < max_um && ipi > 0.0 {
            return Ok(ipi);
        }
    }
    Err(PopulationError::IpiCut {
        log_mean,
        log_sd,
        max_um,
    })
}

/// Draws realization `index` of the scene's population. The neurite runs from the cell
/// body at `y = +cell_body_offset_um` (posterior of the bead) `length_um` anterior (−y);
/// the first punctum lies one interval from the cell body.
pub fn draw(scene: &Scene, index: u64) -> Result<Vec<Channel>, PopulationError> {
    let c = &scene.channels;
    let n = &scene.neuron;
    let mut rng = realization_rng(c.seed, index);
    let tangential = matches!(
        c.model,
        ChannelModel::TangentialInitial | ChannelModel::TangentialAlways
    );
    let mut channels = Vec::new();
    let mut along = 0.0;
    loop {
        along += sample_ipi(&mut rng, c.ipi_log_mean, c.ipi_log_sd, c.ipi_max_um)?;
        if along > n.length_um {
            break;
        }
        if channels.len() >= MAX_CHANNELS {
            return Err(PopulationError::TooManyChannels {
                length_um: n.length_um,
            });
        }
        let theta_rad = std::f64::consts::TAU * rng.random::<f64>();
        let azimuth = std::f64::consts::TAU * rng.random::<f64>();
        let z = if tangential { 0.0 } else { rng.random::<f64>() };
        let r = (1.0 - z * z).max(0.0).sqrt();
        let psi = std::f64::consts::TAU * rng.random::<f64>();
        channels.push(Channel {
            y_um: n.cell_body_offset_um - along,
            theta_rad,
            gamma0: [r * azimuth.cos(), r * azimuth.sin(), z],
            direction: [psi.cos(), psi.sin()],
        });
    }
    Ok(channels)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Standard normal CDF via erfc (Abramowitz–Stegun 7.1.26 is too coarse; use the
    /// continued-fraction-free series of erf for |x| < 3 and the complement beyond).
    fn phi(x: f64) -> f64 {
        // erf by its Maclaurin series (converges for all x; enough terms for |x| < 4).
        let t = x / std::f64::consts::SQRT_2;
        let mut term = t;
        let mut sum = t;
        for n in 1..200 {
            term *= -t * t / n as f64;
            sum += term / (2 * n + 1) as f64;
        }
        0.5 * (1.0 + 2.0 / std::f64::consts::PI.sqrt() * sum)
    }

    #[test]
    fn ipi_mean_matches_truncated_lognormal() {
        // Mean of a log-normal truncated at M: e^{μ+σ²/2} Φ((ln M − μ − σ²)/σ) / Φ((ln M − μ)/σ).
        let (mu, sigma, max): (f64, f64, f64) = (0.2, 2.34, 15.0);
        let exact = (mu + 0.5 * sigma * sigma).exp() * phi((max.ln() - mu - sigma * sigma) / sigma)
            / phi((max.ln() - mu) / sigma);
        assert!((exact - 2.25).abs() < 0.01, "{exact}");
        let mut rng = realization_rng(7, 0);
        let n = 200_000;
        let mut sum = 0.0;
        let mut sum2 = 0.0;
        for _ in 0..n {
            let v = sample_ipi(&mut rng, mu, sigma, max).unwrap();
            assert!(v > 0.0 && v < max);
            sum += v;
            sum2 += v * v;
        }
        let mean = sum / n as f64;
        let sd = (sum2 / n as f64 - mean * mean).sqrt();
        let se = sd / (n as f64).sqrt();
        assert!((mean - exact).abs() < 4.0 * se, "{mean} vs {exact} ± {se}");
    }

    #[test]
    fn realizations_are_reproducible_and_distinct() {
        let scene = Scene::default();
        let a = draw(&scene, 3).unwrap();
        let b = draw(&scene, 3).unwrap();
        let c = draw(&scene, 4).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        // ~500/2.25 ≈ 222 channels, all on the neurite, filaments on the hemisphere.
        assert!(a.len() > 120 && a.len() < 400, "{}", a.len());
        for ch in &a {
            assert!(ch.y_um <= 108.0 && ch.y_um >= 108.0 - 500.0);
            let g = ch.gamma0;
            assert!((g[0] * g[0] + g[1] * g[1] + g[2] * g[2] - 1.0).abs() < 1e-12);
            assert!(g[2] >= 0.0);
        }
    }

    #[test]
    fn absurd_ipi_is_an_error_not_a_hang() {
        let mut scene = Scene::default();
        scene.channels.ipi_log_mean = 50.0;
        scene.channels.ipi_log_sd = 0.1;
        assert!(matches!(
            draw(&scene, 0),
            Err(PopulationError::IpiCut { .. })
        ));
        scene.channels.ipi_log_mean = -40.0;
        assert!(matches!(
            draw(&scene, 0),
            Err(PopulationError::TooManyChannels { .. })
        ));
    }
}
