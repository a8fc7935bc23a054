//! The objective of a channel fit: the residuals (predicted − recorded current, both
//! leak-subtracted, every sample of every included sweep) as a function of the free
//! parameters, and their Jacobian by forward differences. The predicted current is that of
//! one realization of the channel population (the paper's fit per realization), or the mean
//! over a run of realizations (the ensemble mean that `predict` shows).
//!
//! What makes an evaluation cheap:
//! * one deformation library, shared by every realization and evaluation;
//! * the realization's depth tables (each channel's filament γ(w0) on the depth grid) are
//!   built once ([`Ensemble::retuned`] keeps them when only gating parameters change), and
//!   so is the list of channels the stimulus reaches;
//! * each sweep starts from a copy of the tuned ensemble, adapted at its first depth, as
//!   `predict_sweep` starts each sweep;
//! * the Jacobian's columns are evaluated in parallel.

use std::sync::Arc;

use rayon::prelude::*;

use super::data::FitData;
use super::params::FitParam;
use crate::channels::{Ensemble, EnsembleError, EnsembleOptions};
use crate::mechanics::DeformationLibrary;
use crate::scene::{ChannelScene, Scene};

/// Relative step of the forward differences, in the coordinate each parameter is bounded
/// in (ln x for the positive ones, x for the others, scaled by max(|x|, 0.1)).
pub const DIFFERENCE_STEP: f64 = 1e-4;

/// Why an evaluation failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvalError {
    /// The ensemble could not be built for these parameters.
    #[error("realization {realization}: {source}")]
    Ensemble {
        /// The realization.
        realization: u64,
        /// Why.
        source: EnsembleError,
    },
    /// The prediction gave a value that is not a finite number.
    #[error(
        "realization {realization}: the predicted current is not finite at {sweep}, sample {sample} ({params})"
    )]
    NonFinite {
        /// The realization.
        realization: u64,
        /// The sweep.
        sweep: String,
        /// The sample.
        sample: usize,
        /// The parameters, in words.
        params: String,
    },
}

/// The objective of one realization, or of the mean of a run of realizations.
pub struct Objective<'a> {
    data: &'a FitData,
    free: &'a [FitParam],
    base: Scene,
    /// One template ensemble per distinct sample rate of the data, at the base parameters.
    templates: Vec<(f64, Ensemble)>,
    realization: u64,
    count: usize,
}

impl<'a> Objective<'a> {
    /// The objective of the mean of realizations `realization .. realization + count` of
    /// `scene`'s population (one realization: `count` 1), on `library`, with the ensemble
    /// settings of `options` (its realization count and first index are set here).
    pub fn new(
        scene: &Scene,
        library: &Arc<DeformationLibrary>,
        data: &'a FitData,
        free: &'a [FitParam],
        options: &EnsembleOptions,
        realization: u64,
        count: usize,
    ) -> Result<Objective<'a>, EvalError> {
        let mut options = options.clone();
        options.realizations = Some(count.max(1));
        options.first_realization = realization;
        if options.max_depth_um.is_none() {
            options.max_depth_um = Some(data.max_depth_um());
        }
        let mut templates: Vec<(f64, Ensemble)> = Vec::new();
        for sweep in &data.sweeps {
            if templates.iter().any(|(r, _)| *r == sweep.sample_rate_hz) {
                continue;
            }
            let e = Ensemble::new(scene, library, sweep.sample_rate_hz, &options).map_err(
                |source| EvalError::Ensemble {
                    realization,
                    source,
                },
            )?;
            templates.push((sweep.sample_rate_hz, e));
        }
        Ok(Objective {
            data,
            free,
            base: scene.clone(),
            templates,
            realization,
            count: count.max(1),
        })
    }

    /// How many realizations the prediction averages.
    pub fn count(&self) -> usize {
        self.count
    }

    /// The free parameters, in the order of `x`.
    pub fn free(&self) -> &[FitParam] {
        self.free
    }

    /// The data fitted.
    pub fn data(&self) -> &FitData {
        self.data
    }

    /// The (first) realization this objective fits.
    pub fn realization(&self) -> u64 {
        self.realization
    }

    /// The channel section with the free parameters set to `x`.
    pub fn channels_at(&self, x: &[f64]) -> ChannelScene {
        let mut c = self.base.channels.clone();
        for (p, &v) in self.free.iter().zip(x) {
            p.set(&mut c, v);
        }
        c
    }

    /// The parameters in words, for messages.
    pub fn describe(&self, x: &[f64]) -> String {
        self.free
            .iter()
            .zip(x)
            .map(|(p, v)| format!("{p} = {v:.6}"))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The leak-subtracted predicted current of every sweep at parameters `x`, pA.
    pub fn predict(&self, x: &[f64]) -> Result<Vec<Vec<f64>>, EvalError> {
        let channels = self.channels_at(x);
        let tuned: Vec<(f64, Ensemble)> = self
            .templates
            .iter()
            .map(|(rate, e)| {
                e.retuned(&channels)
                    .map(|t| (*rate, t))
                    .map_err(|source| EvalError::Ensemble {
                        realization: self.realization,
                        source,
                    })
            })
            .collect::<Result<_, _>>()?;
        let mut out = Vec::with_capacity(self.data.sweeps.len());
        for sweep in &self.data.sweeps {
            let Some((_, template)) = tuned.iter().find(|(r, _)| *r == sweep.sample_rate_hz) else {
                unreachable!("a template exists for every sample rate of the data");
            };
            let mut e = template.clone();
            let blocks = e.step_block(&sweep.depth_um, false);
            // The mean over realizations in index order, as `Predictor::push` sums it.
            let count = blocks.len().max(1) as f64;
            let mut current: Vec<f64> = (0..sweep.depth_um.len())
                .map(|i| blocks.iter().map(|b| b.current_pa[i]).sum::<f64>() / count)
                .collect();
            let nb = sweep.baseline_samples.clamp(1, current.len().max(1));
            let base = current[..nb.min(current.len())].iter().sum::<f64>() / nb as f64;
            for (s, v) in current.iter_mut().enumerate() {
                *v -= base;
                if !v.is_finite() {
                    return Err(EvalError::NonFinite {
                        realization: self.realization,
                        sweep: sweep.label.clone(),
                        sample: s,
                        params: self.describe(x),
                    });
                }
            }
            out.push(current);
        }
        Ok(out)
    }

    /// Residuals (predicted − recorded, pA) at parameters `x`, all sweeps end to end.
    pub fn residuals(&self, x: &[f64]) -> Result<Vec<f64>, EvalError> {
        let predicted = self.predict(x)?;
        let mut r = Vec::with_capacity(self.data.samples());
        for (p, sweep) in predicted.iter().zip(&self.data.sweeps) {
            r.extend(p.iter().zip(&sweep.recorded_pa).map(|(a, b)| a - b));
        }
        Ok(r)
    }

    /// The forward-difference step for parameter `j` at `x`, in x.
    pub fn step(&self, j: usize, x: &[f64]) -> f64 {
        let p = self.free[j];
        let v = x[j];
        match p {
            FitParam::G1 | FitParam::Tau | FitParam::RCs | FitParam::RSo => {
                v * (DIFFERENCE_STEP.exp() - 1.0)
            }
            _ => DIFFERENCE_STEP * v.abs().max(0.1),
        }
    }

    /// The Jacobian of the residuals with respect to x (column-major: one column per free
    /// parameter), by forward differences (backward where a step would leave the bounds),
    /// given the residuals `r0` at `x`.
    pub fn jacobian(&self, x: &[f64], r0: &[f64]) -> Result<Vec<Vec<f64>>, EvalError> {
        (0..self.free.len())
            .into_par_iter()
            .map(|j| {
                let mut h = self.step(j, x);
                let (_, hi) = self.free[j].bounds();
                if x[j] + h > hi {
                    h = -h;
                }
                let mut xs = x.to_vec();
                xs[j] += h;
                let h = xs[j] - x[j];
                let r = self.residuals(&xs)?;
                Ok(r.iter().zip(r0).map(|(a, b)| (a - b) / h).collect())
            })
            .collect()
    }
}
