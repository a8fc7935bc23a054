//! What the figure builders share: options, the scenes' deformation libraries (solved
//! once, cached on disk through [`mechanics::load_or_build`]), built-in protocols and
//! predictions.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

use super::FigureError;
use crate::channels::EnsembleOptions;
use crate::mechanics::{self, Control, DeformationLibrary, Progress};
use crate::predict::{PredictOptions, Prediction, predict_sweep};
use crate::protocol::Protocol;
use crate::scene::{MechanicsScene, MeshPreset, Scene};

/// Choices of a figure run.
#[derive(Debug, Clone, PartialEq)]
pub struct FigureOptions {
    /// Mesh preset of every mechanics scene.
    pub preset: MeshPreset,
    /// Realizations of the channel population per prediction (64 by default: with 8, the
    /// paired differences behind Fig 4D at Δ = 1–2 µm and Fig 5D's force clamp above 16 kPa
    /// lie within 2 standard errors of zero).
    pub realizations: usize,
    /// Where deformation libraries are cached.
    pub cache_dir: PathBuf,
    /// Deepest depth of every library, µm (one value, so figures share the cache).
    pub w_max_um: f64,
    /// The scene every figure starts from (`None`: the default stiff worm); its mesh
    /// preset and realizations are replaced by the run's. Figures that vary p, t or R_b
    /// (Figs 5–7) vary them from this scene.
    pub scene: Option<Scene>,
    /// How the channel ensemble is stepped (its realization count and depth range are set
    /// per prediction): the error-budgeted [`EnsembleOptions::fast`] by default, within
    /// 0.01 pA per realization of the exact settings (`figures --exact`).
    pub ensemble: EnsembleOptions,
}

impl Default for FigureOptions {
    fn default() -> Self {
        FigureOptions {
            preset: MeshPreset::Fast,
            realizations: 64,
            cache_dir: mechanics::cache::cache_dir(None),
            w_max_um: 10.0,
            scene: None,
            ensemble: EnsembleOptions::fast(),
        }
    }
}

/// The built-in protocols (the files under `protocols/`, embedded).
const PROTOCOLS: &[(&str, &str)] = &[
    (
        "steps_1_to_10um.toml",
        include_str!("../../protocols/steps_1_to_10um.toml"),
    ),
    (
        "ramps_8um.toml",
        include_str!("../../protocols/ramps_8um.toml"),
    ),
    (
        "sines_5um_offset.toml",
        include_str!("../../protocols/sines_5um_offset.toml"),
    ),
    (
        "pre_indent_steps.toml",
        include_str!("../../protocols/pre_indent_steps.toml"),
    ),
    (
        "no_pre_indent_steps.toml",
        include_str!("../../protocols/no_pre_indent_steps.toml"),
    ),
    (
        "pre_indent_to_rest.toml",
        include_str!("../../protocols/pre_indent_to_rest.toml"),
    ),
];

/// Shared state of a figure run.
pub struct FigureContext<'a> {
    /// The options.
    pub options: FigureOptions,
    libraries: HashMap<String, Arc<DeformationLibrary>>,
    progress: &'a mut dyn FnMut(&str),
    /// Mechanics solves done in this run (cache misses).
    pub solves: usize,
}

impl<'a> FigureContext<'a> {
    /// A context; `progress` receives one-line status messages.
    pub fn new(options: FigureOptions, progress: &'a mut dyn FnMut(&str)) -> FigureContext<'a> {
        FigureContext {
            options,
            libraries: HashMap::new(),
            progress,
            solves: 0,
        }
    }

    /// Sends a status message.
    pub fn say(&mut self, message: &str) {
        (self.progress)(message);
    }

    /// The run's scene ([`FigureOptions::scene`], else the default stiff worm) with the
    /// run's preset and realizations.
    pub fn scene(&self) -> Scene {
        let mut s = self.options.scene.clone().unwrap_or_default();
        s.mechanics.preset = self.options.preset;
        s.channels.realizations = self.options.realizations;
        s
    }

    /// The deformation library of a mechanics scene (the run's preset is applied),
    /// from memory, the disk cache, or a fresh solve. `label` names it in messages.
    pub fn library(
        &mut self,
        scene: &MechanicsScene,
        label: &str,
    ) -> Result<Arc<DeformationLibrary>, FigureError> {
        let mut m = scene.clone();
        m.preset = self.options.preset;
        let key = mechanics::cache_key(
            &m,
            self.options.w_max_um,
            &mechanics::LibraryParams::default(),
        )
        .map_err(|source| FigureError::Mechanics {
            scene: label.to_string(),
            source,
        })?;
        if let Some(lib) = self.libraries.get(&key) {
            return Ok(lib.clone());
        }
        let w_max = self.options.w_max_um;
        let dir = self.options.cache_dir.clone();
        let progress = &mut self.progress;
        let mut observer = |p: Progress| {
            if p.stage == "indent" {
                progress(&format!(
                    "mechanics {label}: indent {:.2}/{w_max} µm",
                    p.load
                ));
            } else {
                progress(&format!("mechanics {label}: {}", p.stage));
            }
            Control::Continue
        };
        let (lib, report) =
            mechanics::load_or_build(&m, w_max, &dir, &mut observer).map_err(|source| {
                FigureError::Mechanics {
                    scene: label.to_string(),
                    source,
                }
            })?;
        if report.is_some() {
            self.solves += 1;
        }
        let lib = Arc::new(lib);
        self.libraries.insert(key, lib.clone());
        Ok(lib)
    }

    /// The energy balance of a mechanics scene over the run's depth grid (the run's preset
    /// is applied): from the disk cache (`<key>.energy.json` beside the library), or a
    /// fresh solve, which also caches the library.
    pub fn energy(
        &mut self,
        scene: &MechanicsScene,
        label: &str,
    ) -> Result<Vec<mechanics::study::EnergyPoint>, FigureError> {
        let mut m = scene.clone();
        m.preset = self.options.preset;
        let params = mechanics::LibraryParams::default();
        let key = mechanics::cache_key(&m, self.options.w_max_um, &params).map_err(|source| {
            FigureError::Mechanics {
                scene: label.to_string(),
                source,
            }
        })?;
        let lib_file = mechanics::cache::cache_file(&self.options.cache_dir, &key);
        // The energy file's name carries the energy accounting's version, so points
        // computed before a change of it are recomputed, not read.
        let file = lib_file.with_extension(format!("{}.json", mechanics::energy::ENERGY_VERSION));
        if let Ok(text) = std::fs::read_to_string(&file)
            && let Ok(points) = serde_json::from_str::<Vec<mechanics::study::EnergyPoint>>(&text)
        {
            return Ok(points);
        }
        let w_max = self.options.w_max_um;
        let progress = &mut self.progress;
        let mut observer = |p: Progress| {
            progress(&format!(
                "mechanics {label} (energy): {} {:.2}/{w_max}",
                p.stage, p.load
            ));
            Control::Continue
        };
        let r = mechanics::solve_scene(&m, w_max, &params, &mut observer).map_err(|source| {
            FigureError::Mechanics {
                scene: label.to_string(),
                source,
            }
        })?;
        self.solves += 1;
        let cache_err = |e: String| FigureError::Mechanics {
            scene: label.to_string(),
            source: mechanics::SolveError::Cache(e),
        };
        if !lib_file.exists() {
            mechanics::cache::write(&lib_file, &r.library).map_err(|e| cache_err(e.to_string()))?;
        }
        let text = serde_json::to_string(&r.energy).map_err(|e| cache_err(e.to_string()))?;
        std::fs::write(&file, text)
            .map_err(|e| cache_err(format!("writing {}: {e}", file.display())))?;
        Ok(r.energy)
    }

    /// A built-in protocol by file name.
    pub fn protocol(&self, name: &str) -> Result<Protocol, FigureError> {
        let text = PROTOCOLS
            .iter()
            .find(|p| p.0 == name)
            .map(|p| p.1)
            .ok_or_else(|| FigureError::Protocol {
                name: name.to_string(),
                message: "not a built-in protocol".into(),
            })?;
        Protocol::from_toml_str(text, name).map_err(|e| FigureError::Protocol {
            name: name.to_string(),
            message: e.to_string(),
        })
    }

    /// The stack's motion (µm) of every sweep of a built-in protocol, through the scene's
    /// rig filter, with the sample rate.
    pub fn sweeps(&self, scene: &Scene, name: &str) -> Result<(Vec<Vec<f64>>, f64), FigureError> {
        let p = self.protocol(name)?;
        let mut out = Vec::new();
        let mut rate = 10_000.0;
        for s in p.sweeps() {
            rate = s.sample_rate_hz;
            out.push(s.motion(&scene.rig).map_err(|e| FigureError::Protocol {
                name: name.to_string(),
                message: e.to_string(),
            })?);
        }
        Ok((out, rate))
    }

    /// Predicts the current of `scene` (its mechanics solved through [`Self::library`])
    /// for a depth stimulus, µm at `rate_hz`.
    pub fn predict(
        &mut self,
        scene: &Scene,
        depth_um: &[f64],
        rate_hz: f64,
        what: &str,
    ) -> Result<Prediction, FigureError> {
        self.predict_with(scene, depth_um, rate_hz, what, None, false)
    }

    /// [`Self::predict`] with the realizations overridden (`None`: the run's) and, when
    /// `variance`, the channel-noise SD within a realization.
    pub fn predict_with(
        &mut self,
        scene: &Scene,
        depth_um: &[f64],
        rate_hz: f64,
        what: &str,
        realizations: Option<usize>,
        variance: bool,
    ) -> Result<Prediction, FigureError> {
        let lib = self.library(&scene.mechanics, what)?;
        self.say(&format!("predict {what}"));
        let opts = self.predict_options(&lib, realizations, variance);
        predict_sweep(scene, lib, depth_um, rate_hz, &opts).map_err(|source| FigureError::Predict {
            what: what.to_string(),
            source,
        })
    }

    /// The prediction options of this run for a stimulus on `lib`: one depth table range
    /// for all stimuli of a library (so they share channel tables), the run's realizations
    /// unless overridden, the channel noise when `variance`.
    pub fn predict_options(
        &self,
        lib: &DeformationLibrary,
        realizations: Option<usize>,
        variance: bool,
    ) -> PredictOptions {
        let mut opts = PredictOptions {
            ensemble: self.options.ensemble.clone(),
            ..PredictOptions::default()
        };
        opts.ensemble.realizations = Some(realizations.unwrap_or(self.options.realizations));
        opts.ensemble.max_depth_um = Some(lib.max_depth_um());
        opts.variance = variance;
        opts
    }
}
