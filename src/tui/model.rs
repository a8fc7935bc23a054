//! What the views need from the model, as the app's own small interface.
//!
//! The views draw a [`ModelResult`]: the predicted mean current and its SD across
//! realizations at the stimulus' sample rate, the vertical deformation profile along the
//! neuron as a function of depth, and the channels' open probability along the neuron at a
//! set of frame times. A [`PredictionProvider`] turns a scene plus a depth stimulus into
//! one; the real one ([`crate::tui::provider`]) runs the mechanics and channel stages, tests
//! and benchmarks use synthetic ones. The provider reports progress through an observer
//! that may answer [`Control::Stop`], which is how a newer scene edit cancels an older one.

use std::sync::Arc;

use crate::scene::Scene;

/// Answer of a progress observer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    /// Keep computing.
    Continue,
    /// Stop: the result is no longer wanted.
    Stop,
}

/// Progress of one computation.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelProgress {
    /// What is being computed (e.g. "mechanics", "channels").
    pub stage: String,
    /// Fraction done, 0–1.
    pub fraction: f64,
}

/// What a provider is asked to compute.
#[derive(Debug, Clone)]
pub struct ModelInput {
    /// The scene.
    pub scene: Scene,
    /// Indentation depth stimulus, µm, one value per sample.
    pub depth_um: Arc<Vec<f64>>,
    /// Sample rate of `depth_um`, Hz.
    pub sample_rate_hz: f64,
    /// Force clamp: `depth_um` holds bead forces, µN, to be turned into depths through
    /// the force–indentation curve.
    pub force_clamp: bool,
}

/// Vertical deformation of the neuron's line, tabulated against depth.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ProfileTable {
    /// Axial positions along the neuron, µm from the bead's axis.
    pub y_um: Vec<f64>,
    /// Depths w0 at which profiles are tabulated, µm, ascending.
    pub depth_um: Vec<f64>,
    /// `uz_um[i][j]`: vertical displacement at `y_um[j]` for depth `depth_um[i]`, µm.
    pub uz_um: Vec<Vec<f64>>,
}

impl ProfileTable {
    /// The profile at depth `w_um`, linear between tabulated depths (clamped).
    pub fn at_depth(&self, w_um: f64) -> Vec<f64> {
        let d = &self.depth_um;
        if d.is_empty() || self.uz_um.len() != d.len() {
            return vec![0.0; self.y_um.len()];
        }
        if d.len() == 1 || w_um <= d[0] {
            return self.uz_um[0].clone();
        }
        let last = d.len() - 1;
        if w_um >= d[last] {
            return self.uz_um[last].clone();
        }
        let i = d
            .partition_point(|x| *x <= w_um)
            .saturating_sub(1)
            .min(last - 1);
        let f = (w_um - d[i]) / (d[i + 1] - d[i]);
        self.uz_um[i]
            .iter()
            .zip(&self.uz_um[i + 1])
            .map(|(a, b)| a + f * (b - a))
            .collect()
    }
}

/// Open probability of each channel along the neuron at a set of frame times.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Recruitment {
    /// Axial position of each channel, µm from the bead's axis.
    pub channel_y_um: Vec<f64>,
    /// Frame times, s from the start of the stimulus, ascending.
    pub t_s: Vec<f64>,
    /// `p_open[k][c]`: open probability of channel `c` at `t_s[k]`.
    pub p_open: Vec<Vec<f32>>,
}

impl Recruitment {
    /// The frame nearest to time `t_s` (None when there are no frames).
    pub fn frame_at(&self, t_s: f64) -> Option<&[f32]> {
        if self.t_s.is_empty() {
            return None;
        }
        let i = self.t_s.partition_point(|t| *t < t_s);
        let i = if i == 0 {
            0
        } else if i >= self.t_s.len() {
            self.t_s.len() - 1
        } else if (self.t_s[i] - t_s) < (t_s - self.t_s[i - 1]) {
            i
        } else {
            i - 1
        };
        self.p_open.get(i).map(|v| v.as_slice())
    }
}

/// A prediction for one stimulus under one scene.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ModelResult {
    /// Mean current across realizations, pA, one per stimulus sample.
    pub mean_pa: Vec<f64>,
    /// SD of the current across realizations, pA (empty when not computed).
    pub sd_pa: Vec<f64>,
    /// Sample rate of `mean_pa`, Hz.
    pub sample_rate_hz: f64,
    /// The depth each sample was predicted at, µm (force clamp: through the
    /// force–indentation curve); empty when the provider does not say.
    pub depth_um: Vec<f64>,
    /// Deformation profile along the neuron, by depth.
    pub profile: ProfileTable,
    /// Channel open probabilities along the neuron.
    pub recruitment: Recruitment,
    /// Where the prediction came from (model, preset, realizations), shown in the status.
    pub provenance: String,
    /// The model's resting current, pA: the mean current of the scene's ensemble adapted
    /// at depth 0 (the resting channel current, e.g. ≈ −7 pA for the demo scene). The
    /// views subtract it and add the recording's holding current to draw the prediction
    /// on the recording's baseline. `None` when the provider does not say.
    pub resting_pa: Option<f64>,
}

/// Why a provider could not predict.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// The computation was stopped by the observer (a newer request superseded it).
    #[error("cancelled")]
    Cancelled,
    /// The model failed; the message names the stage and the cause.
    #[error("{0}")]
    Failed(String),
}

/// Something that predicts currents for a scene and a depth stimulus.
pub trait PredictionProvider: Send {
    /// A short description for the status bar ("Sanzeni model, fast preset").
    fn describe(&self) -> String;
    /// Computes the prediction, reporting progress to `observer` and stopping with
    /// [`ModelError::Cancelled`] when it answers [`Control::Stop`].
    fn predict(
        &mut self,
        input: &ModelInput,
        observer: &mut dyn FnMut(ModelProgress) -> Control,
    ) -> Result<ModelResult, ModelError>;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_interpolates_between_depths() {
        let t = ProfileTable {
            y_um: vec![0.0, 10.0],
            depth_um: vec![0.0, 10.0],
            uz_um: vec![vec![0.0, 0.0], vec![-10.0, -4.0]],
        };
        assert_eq!(t.at_depth(5.0), vec![-5.0, -2.0]);
        assert_eq!(t.at_depth(20.0), vec![-10.0, -4.0]);
        assert_eq!(t.at_depth(-1.0), vec![0.0, 0.0]);
    }

    #[test]
    fn recruitment_picks_nearest_frame() {
        let r = Recruitment {
            channel_y_um: vec![0.0],
            t_s: vec![0.0, 0.1, 0.2],
            p_open: vec![vec![0.0], vec![0.5], vec![1.0]],
        };
        assert_eq!(r.frame_at(0.06), Some(&[0.5f32][..]));
        assert_eq!(r.frame_at(0.04), Some(&[0.0f32][..]));
        assert_eq!(r.frame_at(9.0), Some(&[1.0f32][..]));
        assert_eq!(Recruitment::default().frame_at(0.0), None);
    }
}
