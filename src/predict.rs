//! Prediction: scene + stimulus → predicted current, for a whole stimulus or block by
//! block (replay and live modes), with identical results either way.
//!
//! A [`Predictor`] owns the channel [`Ensemble`] of a scene at one sample rate. Each
//! [`Predictor::push`] takes the next block of depth samples (µm of bead travel since
//! first contact; force samples through [`Predictor::push_force`] in force clamp) and
//! returns the predicted block: the mean current over realizations of the quenched
//! disorder, its SD across realizations (what the paper plots as ±1 SD), and, when
//! [`PredictOptions::variance`] is set, the channel-noise SD within a realization
//! (Appendix 10: σ_I² = Σ σ_k², averaged over realizations). Pushing a stimulus in one
//! block or in many gives the same numbers bit for bit: realizations are stepped
//! independently and combined in index order, one sample at a time.
//!
//! [`predict_sweep`] does the whole-stimulus case, sizing the depth tables to the deepest
//! depth the stimulus reaches, and finds the on and off peaks ([`crate::analysis::find_peaks`]).

use std::sync::Arc;

use serde::Serialize;

use crate::channels::{ChainState, Ensemble, EnsembleError, EnsembleOptions};
use crate::mechanics::{DeformationLibrary, LibraryError};
use crate::scene::Scene;

pub mod live;
pub mod shed;
pub mod speed;

/// A prediction's peaks are measured by the analysis stage ([`crate::analysis::find_peaks`]).
pub use crate::analysis::{Peak, PeakKind, find_peaks};

/// Choices of a prediction that are not part of the scene.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PredictOptions {
    /// Ensemble choices: realizations and seed overrides, depth range, step accuracy.
    pub ensemble: EnsembleOptions,
    /// Also compute the channel-noise SD within a realization (costs a little more).
    pub variance: bool,
}

/// Why a prediction could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum PredictError {
    /// The deformation library is unusable.
    #[error("deformation library: {0}")]
    Library(#[from] LibraryError),
    /// The ensemble could not be built.
    #[error("channel ensemble: {0}")]
    Ensemble(#[from] EnsembleError),
    /// The stimulus is unusable.
    #[error("stimulus: {0}")]
    Stimulus(String),
    /// The scene has no key (it does not serialize).
    #[error("{0}")]
    Scene(#[from] crate::scene::SceneError),
}

/// One block of predicted current.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct PredictionBlock {
    /// Index of the block's first sample since the predictor started.
    pub first_sample: u64,
    /// The depth each sample was predicted at, µm (after force conversion and clamping
    /// to the library's range).
    pub depth_um: Vec<f64>,
    /// Mean current over realizations, pA (inward negative).
    pub current_mean_pa: Vec<f64>,
    /// SD of the current across realizations, pA (0 with one realization).
    pub current_sd_pa: Vec<f64>,
    /// Channel-noise SD within a realization, pA (√ of the realization-mean of Σ σ_k²);
    /// `None` unless asked for.
    pub channel_noise_sd_pa: Option<Vec<f64>>,
    /// Samples deeper than the deepest tabulated depth (or not finite), clamped.
    pub clamped_samples: usize,
}

/// Open state of one channel at the current time (for the recruitment view).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ChannelOpen {
    /// Axial position from the bead's axis, µm.
    pub y_um: f64,
    /// P_o.
    pub p_open: f64,
    /// P_s.
    pub p_sub: f64,
    /// Conducting fraction P_o + (i_s/i_o) P_s: the channel's share of a full opening.
    pub open_fraction: f64,
}

/// Predicts current from depth, incrementally.
#[derive(Debug, Clone)]
pub struct Predictor {
    ensemble: Ensemble,
    library: Arc<DeformationLibrary>,
    options: PredictOptions,
    sample_rate_hz: f64,
    next_sample: u64,
    sub_ratio: f64,
    scene_key: String,
}

impl Predictor {
    /// Builds the ensemble of `scene` on `library` for a stimulus sampled at
    /// `sample_rate_hz`. The depth tables cover `options.ensemble.max_depth_um` (or the
    /// whole library).
    pub fn new(
        scene: &Scene,
        library: Arc<DeformationLibrary>,
        sample_rate_hz: f64,
        options: PredictOptions,
    ) -> Result<Predictor, PredictError> {
        library.validate()?;
        let ensemble = Ensemble::new(scene, &library, sample_rate_hz, &options.ensemble)?;
        Ok(Predictor {
            ensemble,
            library,
            options,
            sample_rate_hz,
            next_sample: 0,
            sub_ratio: scene.channels.i_sub_ratio,
            scene_key: scene.key()?,
        })
    }

    /// Sample rate the predictor was built for, Hz.
    pub fn sample_rate_hz(&self) -> f64 {
        self.sample_rate_hz
    }

    /// Key of the scene predicted.
    pub fn scene_key(&self) -> &str {
        &self.scene_key
    }

    /// Samples pushed so far.
    pub fn samples_pushed(&self) -> u64 {
        self.next_sample
    }

    /// Deepest depth predicted, µm; deeper samples are clamped to it.
    pub fn max_depth_um(&self) -> f64 {
        self.ensemble.max_depth_um()
    }

    /// The ensemble (populations, reached channels, work done).
    pub fn ensemble(&self) -> &Ensemble {
        &self.ensemble
    }

    /// Predicts from the first `n` realizations only from now on (a live session shedding
    /// load; [`Ensemble::set_active_realizations`]): the mean and SD are over those.
    pub fn set_active_realizations(&mut self, n: usize) {
        self.ensemble.set_active_realizations(n);
    }

    /// Realizations the prediction is made from now.
    pub fn active_realizations(&self) -> usize {
        self.ensemble.active_realizations()
    }

    /// Predicts the next block of depth samples, µm. The first sample ever pushed sets
    /// the starting state: the model starts adapted at that depth.
    pub fn push(&mut self, depth_um: &[f64]) -> PredictionBlock {
        let max = self.ensemble.max_depth_um();
        let mut clamped_samples = 0;
        let depth: Vec<f64> = depth_um
            .iter()
            .map(|&w| {
                // Below 0 the bead has left the worm (depth 0, not a clamp); above the
                // deepest tabulated depth the sample is clamped and counted.
                if !w.is_finite() || w > max * (1.0 + 1e-9) + 1e-12 {
                    clamped_samples += 1;
                }
                if w.is_finite() {
                    w.clamp(0.0, max)
                } else {
                    0.0
                }
            })
            .collect();
        let variance = self.options.variance;
        let blocks = self.ensemble.step_block(&depth, variance);
        let n = depth.len();
        let count = blocks.len().max(1) as f64;
        let mut mean = vec![0.0; n];
        let mut sd = vec![0.0; n];
        let mut noise = variance.then(|| vec![0.0; n]);
        for s in 0..n {
            let mut sum = 0.0;
            for b in &blocks {
                sum += b.current_pa[s];
            }
            let m = sum / count;
            let mut ss = 0.0;
            for b in &blocks {
                let d = b.current_pa[s] - m;
                ss += d * d;
            }
            mean[s] = m;
            sd[s] = if blocks.len() > 1 {
                (ss / (count - 1.0)).sqrt()
            } else {
                0.0
            };
            if let Some(noise) = noise.as_mut() {
                let mut v = 0.0;
                for b in &blocks {
                    v += b.variance_pa2[s];
                }
                noise[s] = (v / count).sqrt();
            }
        }
        let first_sample = self.next_sample;
        self.next_sample += n as u64;
        PredictionBlock {
            first_sample,
            depth_um: depth,
            current_mean_pa: mean,
            current_sd_pa: sd,
            channel_noise_sd_pa: noise,
            clamped_samples,
        }
    }

    /// Force clamp: predicts the next block of bead-force samples, µN, turned into
    /// depths through the library's force–indentation curve.
    pub fn push_force(&mut self, force_un: &[f64]) -> PredictionBlock {
        let depth = depth_from_force(&self.library, force_un);
        self.push(&depth)
    }

    /// Open state of every channel of realization `index` now, in order along the
    /// neurite (empty if there is no such realization).
    pub fn channel_open(&self, index: usize) -> Vec<ChannelOpen> {
        let Some(r) = self.ensemble.realizations().get(index) else {
            return Vec::new();
        };
        let states: Vec<ChainState> = self.ensemble.channel_states(index);
        r.channels
            .iter()
            .zip(states)
            .map(|(ch, s)| ChannelOpen {
                y_um: ch.y_um,
                p_open: s.p_open,
                p_sub: s.p_sub,
                open_fraction: s.p_open + self.sub_ratio * s.p_sub,
            })
            .collect()
    }

    /// Mean conducting fraction of the channels in each of `bins` equal bins of
    /// [`y_min_um`, `y_max_um`), over all realizations (NaN-free: empty bins read 0).
    pub fn recruitment_profile(&self, y_min_um: f64, y_max_um: f64, bins: usize) -> Vec<f64> {
        let bins = bins.max(1);
        let width = (y_max_um - y_min_um) / bins as f64;
        let mut sum = vec![0.0; bins];
        let mut count = vec![0usize; bins];
        if !(width > 0.0 && width.is_finite()) {
            return sum;
        }
        for index in 0..self.ensemble.realizations().len() {
            for ch in self.channel_open(index) {
                let b = ((ch.y_um - y_min_um) / width).floor();
                if b >= 0.0 && (b as usize) < bins {
                    sum[b as usize] += ch.open_fraction;
                    count[b as usize] += 1;
                }
            }
        }
        sum.iter()
            .zip(count)
            .map(|(s, c)| if c > 0 { s / c as f64 } else { 0.0 })
            .collect()
    }
}

/// An upper bound on the depth a force of `force_un` needs, µm (how deep a force-clamp
/// stimulus's library must reach): Eq 12 of the paper inverted, with a
/// 50 % margin, capped at 20 µm (the force curve itself comes from the library).
pub fn depth_bound_for_force_um(scene: &Scene, force_un: f64) -> f64 {
    let m = &scene.mechanics;
    let r = m.mid_radius_um();
    // F = 0.76 p R w (1 + 2.1 Rb/R)(1 + 0.66 w/R), p in kPa → 1e-3 µN/µm².
    let k = 0.76 * m.pressure_kpa.max(0.04) * 1e-3 * r * (1.0 + 2.1 * m.bead_radius_um / r);
    let (a, b, c) = (k * 0.66 / r, k, -force_un.max(0.0));
    let w = if a > 0.0 {
        (-b + (b * b - 4.0 * a * c).sqrt()) / (2.0 * a)
    } else {
        -c / b
    };
    (1.5 * w).clamp(0.5, 20.0)
}

/// Depths for bead forces, µm, through the library's force–indentation curve (clamped to
/// its range; non-finite forces read as 0).
pub fn depth_from_force(library: &DeformationLibrary, force_un: &[f64]) -> Vec<f64> {
    force_un
        .iter()
        .map(|&f| library.depth_for_force(if f.is_finite() { f } else { 0.0 }))
        .collect()
}

/// A whole-stimulus prediction.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Prediction {
    /// Key of the scene.
    pub scene_key: String,
    /// Sample rate, Hz.
    pub sample_rate_hz: f64,
    /// Time of each sample from the stimulus start, ms.
    pub t_ms: Vec<f64>,
    /// Depth of each sample, µm.
    pub depth_um: Vec<f64>,
    /// Mean current over realizations, pA.
    pub current_mean_pa: Vec<f64>,
    /// SD across realizations, pA.
    pub current_sd_pa: Vec<f64>,
    /// Channel-noise SD within a realization, pA (when asked for).
    pub channel_noise_sd_pa: Option<Vec<f64>>,
    /// On and off peaks of the mean current.
    pub peaks: Vec<Peak>,
    /// Samples clamped to the library's depth range.
    pub clamped_samples: usize,
    /// Realizations averaged.
    pub realizations: usize,
    /// Mean number of channels per realization that are stepped: their filament moves at
    /// all within the stimulus' depth range (the rest are summed in closed form).
    pub reached_channels: f64,
    /// Mean number of channels per realization whose open probability moved by at least
    /// [`RESPONSE_OPEN_CHANGE`] from rest at some sample: the channels the stimulus drove.
    pub responding_channels: f64,
    /// Chain propagators evaluated (channel-steps, sub-steps included).
    pub channel_steps: u64,
}

/// The change in open probability (absolute) from which a channel counts as driven by a
/// stimulus in [`Prediction::responding_channels`]: one percentage point.
pub const RESPONSE_OPEN_CHANGE: f64 = 0.01;

/// Predicts the current for a whole depth stimulus, µm at `sample_rate_hz`. The depth
/// tables stop at the stimulus' deepest depth unless `options` says otherwise.
pub fn predict_sweep(
    scene: &Scene,
    library: Arc<DeformationLibrary>,
    depth_um: &[f64],
    sample_rate_hz: f64,
    options: &PredictOptions,
) -> Result<Prediction, PredictError> {
    if depth_um.iter().any(|w| !w.is_finite()) {
        return Err(PredictError::Stimulus(
            "non-finite depth sample".to_string(),
        ));
    }
    let mut options = options.clone();
    if options.ensemble.max_depth_um.is_none() {
        let deepest = depth_um.iter().fold(0.0f64, |m, &w| m.max(w));
        options.ensemble.max_depth_um = Some(deepest);
    }
    let predictor = Predictor::new(scene, library, sample_rate_hz, options)?;
    Ok(predict_from(predictor, depth_um))
}

/// The prediction of `depth_um` (µm per sample, at the rate `predictor` was built for) by
/// a fresh `predictor` (one nothing has been pushed to). Several sweeps of one scene and
/// rate can each take a clone of one predictor, so the populations and their depth tables
/// are built once: each clone starts exactly as a new predictor does. Its depth tables
/// should cover the deepest sweep (`max_depth_um`); deeper samples are clamped.
pub fn predict_from(mut predictor: Predictor, depth_um: &[f64]) -> Prediction {
    let sample_rate_hz = predictor.sample_rate_hz();
    let block = predictor.push(depth_um);
    let realizations = predictor.ensemble().realizations();
    let reached = realizations
        .iter()
        .map(|r| r.reached.len() as f64)
        .sum::<f64>()
        / realizations.len().max(1) as f64;
    let responding = realizations
        .iter()
        .map(|r| r.responding_channels(RESPONSE_OPEN_CHANGE))
        .sum::<f64>()
        / realizations.len().max(1) as f64;
    let channel_steps = realizations.iter().map(|r| r.propagators).sum();
    let t_ms = (0..block.depth_um.len())
        .map(|i| i as f64 * 1000.0 / sample_rate_hz)
        .collect();
    let peaks = find_peaks(&block.depth_um, &block.current_mean_pa, sample_rate_hz);
    Prediction {
        scene_key: predictor.scene_key().to_string(),
        sample_rate_hz,
        t_ms,
        depth_um: block.depth_um,
        current_mean_pa: block.current_mean_pa,
        current_sd_pa: block.current_sd_pa,
        channel_noise_sd_pa: block.channel_noise_sd_pa,
        peaks,
        clamped_samples: block.clamped_samples,
        realizations: realizations.len(),
        reached_channels: reached,
        responding_channels: responding,
        channel_steps,
    }
}

#[cfg(test)]
mod tests;
