//! The real model behind the views: mechanics library, then the channel ensemble.
//!
//! [`SanzeniModel`] implements [`PredictionProvider`] with the stages of the crate: a
//! [`LibrarySource`] gives the deformation library of the scene's mechanics (the finite-
//! element solve, cached on disk, in [`CachedMechanics`]), then a [`Predictor`] plays the
//! stimulus through the channel ensemble in blocks, so that progress is reported and a
//! newer request can stop it between blocks. After each block the open state of the first
//! realization's channels is kept as a recruitment frame. The profile panel's vertical
//! deformation along the neuron comes from the same library: u_z(y) = −∫_y^{y_max} F_zy dy
//! at the neuron's angle, with u_z = 0 at the patch's end (where the library takes F = I).

use std::collections::HashMap;
use std::sync::Arc;

use super::model::{
    Control, ModelError, ModelInput, ModelProgress, ModelResult, PredictionProvider, ProfileTable,
    Recruitment,
};
use crate::channels::EnsembleOptions;
use crate::mechanics::DeformationLibrary;
use crate::predict::{PredictOptions, Predictor};
use crate::scene::MechanicsScene;

/// Gives the deformation library of a mechanics scene up to a depth.
pub trait LibrarySource: Send {
    /// What it is, for the status bar.
    fn describe(&self) -> String;
    /// The library of `scene` covering depths 0..=`w_max_um`; `progress(fraction, stage)`
    /// may answer [`Control::Stop`].
    fn library(
        &mut self,
        scene: &MechanicsScene,
        w_max_um: f64,
        progress: &mut dyn FnMut(f64, &str) -> Control,
    ) -> Result<Arc<DeformationLibrary>, ModelError>;
}

/// One library for every scene (tests and benchmarks, e.g. the analytic dimple of
/// `channels::synthetic`).
pub struct FixedLibrary(pub Arc<DeformationLibrary>);

impl LibrarySource for FixedLibrary {
    fn describe(&self) -> String {
        format!("fixed library {}", self.0.scene_key)
    }

    fn library(
        &mut self,
        _scene: &MechanicsScene,
        _w_max_um: f64,
        _progress: &mut dyn FnMut(f64, &str) -> Control,
    ) -> Result<Arc<DeformationLibrary>, ModelError> {
        Ok(Arc::clone(&self.0))
    }
}

/// Most recruitment frames kept per prediction.
const MAX_FRAMES: usize = 400;
/// Share of the progress bar given to the mechanics.
const MECHANICS_SHARE: f64 = 0.6;

/// The mechanics-plus-channels model of Sanzeni et al. 2019.
pub struct SanzeniModel<L: LibrarySource> {
    libraries: L,
    /// Libraries already in memory, by mechanics key and depth range.
    memo: HashMap<(String, u64), Arc<DeformationLibrary>>,
    /// How the channel ensemble is stepped (realization count and seed come from the
    /// scene).
    ensemble: EnsembleOptions,
}

impl<L: LibrarySource> SanzeniModel<L> {
    /// The model over a library source, stepping the channels with the error-budgeted
    /// settings of [`EnsembleOptions::fast`].
    pub fn new(libraries: L) -> Self {
        SanzeniModel {
            libraries,
            memo: HashMap::new(),
            ensemble: EnsembleOptions::fast(),
        }
    }

    /// The same model stepping the channels with `ensemble` (e.g. the exact settings of
    /// `--exact`).
    pub fn with_ensemble(mut self, ensemble: EnsembleOptions) -> Self {
        self.ensemble = ensemble;
        self
    }
}

/// The library depth range for a stimulus: its deepest depth rounded up to a whole µm
/// (so sweeps of one family share a library), at least 1 µm; force clamp: 12 µm, the
/// paper's range.
pub fn depth_range_um(input: &ModelInput) -> f64 {
    if input.force_clamp {
        return 12.0;
    }
    let deepest = input
        .depth_um
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    deepest.ceil().max(1.0)
}

/// Vertical displacement along the neuron line at angle `phi_rad`, for every tabulated
/// depth, by integrating F_zy = ∂u_z/∂y inward from the patch's end (trapezoid rule on
/// the library's own y grid), mirrored to y < 0.
pub fn profile_from_library(lib: &DeformationLibrary, phi_rad: f64) -> ProfileTable {
    let ys = &lib.y_um;
    // Mirror: −y for every y > 0 (y_um[0] = 0 is not repeated).
    let mut y_um: Vec<f64> = ys.iter().skip(1).rev().map(|y| -y).collect();
    y_um.extend_from_slice(ys);
    let uz_um = lib
        .w_um
        .iter()
        .map(|&w| {
            let uz = lib.vertical_profile_um(w, phi_rad);
            let mut full: Vec<f64> = uz.iter().skip(1).rev().copied().collect();
            full.extend_from_slice(&uz);
            full
        })
        .collect();
    ProfileTable {
        y_um,
        depth_um: lib.w_um.clone(),
        uz_um,
    }
}

impl<L: LibrarySource> PredictionProvider for SanzeniModel<L> {
    fn describe(&self) -> String {
        format!("Sanzeni model ({})", self.libraries.describe())
    }

    fn predict(
        &mut self,
        input: &ModelInput,
        observer: &mut dyn FnMut(ModelProgress) -> Control,
    ) -> Result<ModelResult, ModelError> {
        let scene = &input.scene;
        let w_max = depth_range_um(input);
        let mechanics_key = scene
            .mechanics_key()
            .map_err(|e| ModelError::Failed(e.to_string()))?;
        let key = (mechanics_key, w_max.to_bits());
        let lib = match self.memo.get(&key) {
            Some(lib) => Arc::clone(lib),
            None => {
                let mut progress = |f: f64, stage: &str| {
                    observer(ModelProgress {
                        stage: format!("mechanics ({stage})"),
                        fraction: MECHANICS_SHARE * f.clamp(0.0, 1.0),
                    })
                };
                let lib = self
                    .libraries
                    .library(&scene.mechanics, w_max, &mut progress)?;
                self.memo.insert(key, Arc::clone(&lib));
                lib
            }
        };
        if observer(ModelProgress {
            stage: "channels (building the ensemble)".into(),
            fraction: MECHANICS_SHARE,
        }) == Control::Stop
        {
            return Err(ModelError::Cancelled);
        }
        let mut predictor = Predictor::new(
            scene,
            Arc::clone(&lib),
            input.sample_rate_hz,
            PredictOptions {
                ensemble: self.ensemble.clone(),
                variance: false,
            },
        )
        .map_err(|e| ModelError::Failed(format!("channels: {e}")))?;
        // The resting current: a copy of the fresh ensemble started (adapted) at depth 0.
        let resting_pa = predictor
            .clone()
            .push(&[0.0])
            .current_mean_pa
            .first()
            .copied();
        let samples = &input.depth_um;
        let n = samples.len();
        let block = (n / MAX_FRAMES)
            .max((input.sample_rate_hz * 1e-3).ceil() as usize)
            .max(1);
        let mut result = ModelResult {
            mean_pa: Vec::with_capacity(n),
            sd_pa: Vec::with_capacity(n),
            sample_rate_hz: input.sample_rate_hz,
            depth_um: Vec::with_capacity(n),
            resting_pa,
            ..Default::default()
        };
        let mut rec = Recruitment::default();
        let mut done = 0;
        for chunk in samples.chunks(block) {
            let b = if input.force_clamp {
                predictor.push_force(chunk)
            } else {
                predictor.push(chunk)
            };
            done += chunk.len();
            result.mean_pa.extend_from_slice(&b.current_mean_pa);
            result.sd_pa.extend_from_slice(&b.current_sd_pa);
            result.depth_um.extend_from_slice(&b.depth_um);
            let open = predictor.channel_open(0);
            if rec.channel_y_um.is_empty() {
                rec.channel_y_um = open.iter().map(|c| c.y_um).collect();
            }
            rec.t_s.push((done - 1) as f64 / input.sample_rate_hz);
            rec.p_open
                .push(open.iter().map(|c| c.open_fraction as f32).collect());
            let fraction =
                MECHANICS_SHARE + (1.0 - MECHANICS_SHARE) * done as f64 / n.max(1) as f64;
            if observer(ModelProgress {
                stage: "channels".into(),
                fraction,
            }) == Control::Stop
            {
                return Err(ModelError::Cancelled);
            }
        }
        result.recruitment = rec;
        result.profile = profile_from_library(&lib, scene.neuron.angle_deg.to_radians());
        result.provenance = format!(
            "Sanzeni model, {} realizations, {} preset",
            predictor.ensemble().realizations().len(),
            scene.mechanics.preset
        );
        Ok(result)
    }
}

/// The finite-element library of [`crate::mechanics::load_or_build`], cached on disk.
pub struct CachedMechanics {
    /// The cache directory.
    pub cache_dir: std::path::PathBuf,
}

impl LibrarySource for CachedMechanics {
    fn describe(&self) -> String {
        format!("FE mechanics, cache {}", self.cache_dir.display())
    }

    fn library(
        &mut self,
        scene: &MechanicsScene,
        w_max_um: f64,
        progress: &mut dyn FnMut(f64, &str) -> Control,
    ) -> Result<Arc<DeformationLibrary>, ModelError> {
        use crate::mechanics::{Control as MechControl, Progress, SolveError, load_or_build};
        let mut observer = |p: Progress| {
            let f = match p.stage {
                "indent" => 0.05 + 0.95 * (p.load / w_max_um).clamp(0.0, 1.0),
                _ => 0.02,
            };
            // Words only: the one number shown is the whole prediction's percentage.
            let text = match p.stage {
                "indent" => "indenting".to_string(),
                other => other.to_string(),
            };
            match progress(f, &text) {
                Control::Continue => MechControl::Continue,
                Control::Stop => MechControl::Stop,
            }
        };
        match load_or_build(scene, w_max_um, &self.cache_dir, &mut observer) {
            Ok((lib, _report)) => Ok(Arc::new(lib)),
            Err(SolveError::Stopped { .. }) => Err(ModelError::Cancelled),
            Err(e) => Err(ModelError::Failed(format!("mechanics: {e}"))),
        }
    }
}

/// The provider the interactive commands use: the full model, libraries cached in
/// `cache_dir` (else the user's cache directory; the command line passes `--cache` or
/// `$WORMTOUCH_CACHE`). `Err` would
/// say why there is no model (shown in the status bar; the views work without one).
pub fn default_provider(
    cache_dir: Option<&std::path::Path>,
    ensemble: EnsembleOptions,
) -> Result<Box<dyn PredictionProvider>, String> {
    let cache_dir = crate::mechanics::cache::cache_dir(cache_dir);
    Ok(Box::new(
        SanzeniModel::new(CachedMechanics { cache_dir }).with_ensemble(ensemble),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::channels::synthetic::Dimple;
    use crate::scene::Scene;

    #[test]
    fn profile_integrates_the_dimple_exactly() {
        // The dimple's vertical displacement on the top line is −w exp(−y²/2ℓ²).
        let d = Dimple::default();
        let lib = d.library(10.0, 11);
        let t = profile_from_library(&lib, 0.0);
        let uz = t.at_depth(10.0);
        let mut worst = 0.0f64;
        for (y, u) in t.y_um.iter().zip(&uz) {
            let exact = -10.0 * (-(y * y) / (2.0 * d.width_um * d.width_um)).exp();
            worst = worst.max((u - exact).abs());
        }
        // Trapezoid error on a 0.5 µm grid plus the tail beyond 6ℓ (e^-18): ~1e-4 µm.
        assert!(worst < 1e-3, "worst error {worst} µm");
        assert!((uz[t.y_um.len() / 2] + 10.0).abs() < 1e-3);
        // Mirrored without repeating y = 0.
        assert_eq!(t.y_um.len(), 2 * lib.y_um.len() - 1);
        assert_eq!(t.y_um[0], -lib.y_um[lib.y_um.len() - 1]);
        assert!(t.y_um.windows(2).all(|w| w[1] > w[0]));
    }

    #[test]
    fn predicts_with_a_fixed_library_in_blocks() {
        let lib = Arc::new(Dimple::default().library(10.0, 11));
        let mut model = SanzeniModel::new(FixedLibrary(Arc::clone(&lib)));
        let mut scene = Scene::default();
        scene.channels.realizations = 4;
        let rate = 10_000.0;
        let depth: Vec<f64> = (0..2000)
            .map(|i| if (500..1500).contains(&i) { 8.0 } else { 0.0 })
            .collect();
        let input = ModelInput {
            scene: scene.clone(),
            depth_um: Arc::new(depth.clone()),
            sample_rate_hz: rate,
            force_clamp: false,
        };
        let mut fractions = Vec::new();
        let mut stages = Vec::new();
        let r = model
            .predict(&input, &mut |p| {
                fractions.push(p.fraction);
                stages.push(p.stage);
                Control::Continue
            })
            .expect("prediction");
        assert_eq!(r.mean_pa.len(), 2000);
        assert!(
            fractions.windows(2).all(|w| w[1] >= w[0]),
            "progress only grows"
        );
        assert_eq!(fractions.last().copied(), Some(1.0));
        // The progress says one number (the fraction of the whole prediction): the
        // stage is words only, not a second count ("77 % channels: 5985/14000").
        assert!(
            stages
                .iter()
                .all(|s| !s.chars().any(|c| c.is_ascii_digit())),
            "{stages:?}"
        );
        assert!(stages.iter().any(|s| s == "channels"), "{stages:?}");
        // Blockwise pushing equals the whole-stimulus prediction bit for bit.
        let whole = crate::predict::predict_sweep(
            &scene,
            lib,
            &depth,
            rate,
            &PredictOptions {
                ensemble: EnsembleOptions {
                    max_depth_um: Some(8.0),
                    ..EnsembleOptions::fast()
                },
                ..Default::default()
            },
        )
        .expect("predict_sweep");
        assert_eq!(r.mean_pa, whole.current_mean_pa);
        assert_eq!(r.recruitment.t_s.len(), r.recruitment.p_open.len());
        assert!(!r.recruitment.channel_y_um.is_empty());
        // Stop at the first channel block: cancelled.
        let mut calls = 0;
        let stopped = model.predict(&input, &mut |_| {
            calls += 1;
            if calls > 1 {
                Control::Stop
            } else {
                Control::Continue
            }
        });
        assert_eq!(stopped, Err(ModelError::Cancelled));
    }
}
