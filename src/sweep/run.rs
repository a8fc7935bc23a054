//! Running one scene row (`predict`, `mech`) into its records. Recording rows (`measure`,
//! `fit-channels`) run the commands of the same names; the binary does that.
//!
//! A prediction row's records are one per sweep of its protocol: the depth reached and the
//! on and off peaks of the mean current (relative to the current before each movement,
//! `analysis::find_peaks`). A mech row's records are its force–indentation curve. Neither
//! carries anything that varies from run to run (wall time and whether the library came
//! from the cache go into the shard's `info`), so the records of a local run and of a
//! Slurm array are equal.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use super::SweepError;
use super::plan::{Job, LibrarySource};
use super::record::Record;
use crate::analysis::PeakKind;
use crate::channels::EnsembleOptions;
use crate::channels::synthetic::Dimple;
use crate::mechanics::{self, Control, DeformationLibrary};
use crate::predict::{PredictOptions, depth_from_force, predict_sweep};
use crate::protocol::{Clamp, Protocol};
use crate::scene::{MechanicsScene, Scene};

/// A row's results and what is not a result.
#[derive(Debug, Clone, PartialEq)]
pub struct RowOutput {
    /// The result rows.
    pub records: Vec<Record>,
    /// Wall time, library origin.
    pub info: Record,
}

/// One sweep of a protocol, sampled: the model's input.
struct Stimulus {
    sample_rate_hz: f64,
    clamp: Clamp,
    /// µm (displacement clamp) or µN (force clamp): the stage motion through the rig's
    /// command filter.
    values: Vec<f64>,
}

fn stimuli(scene: &Scene, protocol: &Path) -> Result<Vec<Stimulus>, SweepError> {
    let task = |e: String| SweepError::Task(format!("{}: {e}", protocol.display()));
    let p = Protocol::from_file_with_rig(protocol, &scene.rig).map_err(|e| task(e.to_string()))?;
    p.sweeps()
        .into_iter()
        .map(|s| {
            Ok(Stimulus {
                sample_rate_hz: s.sample_rate_hz,
                clamp: s.clamp,
                values: s.motion(&scene.rig).map_err(|e| task(e.to_string()))?,
            })
        })
        .collect()
}

/// The deepest depth a set of stimuli needs, rounded up to whole µm with 0.5 µm of margin
/// (as `wormtouch predict` rounds it, so the two share cached libraries).
fn depth_needed_um(scene: &Scene, stimuli: &[Stimulus]) -> f64 {
    let w = stimuli
        .iter()
        .map(|s| {
            let top = s.values.iter().fold(0.0f64, |m, &v| m.max(v));
            match s.clamp {
                Clamp::Displacement => top,
                Clamp::Force => crate::predict::depth_bound_for_force_um(scene, top),
            }
        })
        .fold(0.0f64, f64::max);
    (w + 0.5).ceil().max(1.0)
}

/// The finite-element library a row needs (its mechanics and depth), if any: what a local
/// sweep builds once per distinct library before it runs the rows in parallel.
pub fn library_need(job: &Job) -> Result<Option<(MechanicsScene, f64)>, SweepError> {
    match job {
        Job::Predict {
            scene,
            protocol,
            library: LibrarySource::Fe,
            ..
        } => {
            let s = stimuli(scene, protocol)?;
            Ok(Some((scene.mechanics.clone(), depth_needed_um(scene, &s))))
        }
        Job::Mech { scene, w_max_um } => Ok(Some((scene.mechanics.clone(), *w_max_um))),
        _ => Ok(None),
    }
}

/// The scene's library from the cache, or built and stored (once across processes: see
/// [`mechanics::load_or_build`]); `true` when this call built it.
pub fn library(
    mechanics_scene: &MechanicsScene,
    w_max_um: f64,
    cache_dir: &Path,
) -> Result<(DeformationLibrary, bool), SweepError> {
    let (lib, report) = mechanics::load_or_build(mechanics_scene, w_max_um, cache_dir, &mut |_| {
        Control::Continue
    })
    .map_err(|e| SweepError::Task(format!("mechanics: {e}")))?;
    Ok((lib, report.is_some()))
}

/// Runs a `predict` or `mech` row; other rows are refused.
pub fn run_scene_row(job: &Job, cache_dir: &Path) -> Result<RowOutput, SweepError> {
    let started = Instant::now();
    let mut info = Record::new();
    let records = match job {
        Job::Predict {
            scene,
            protocol,
            library: source,
            exact,
        } => {
            let stimuli = stimuli(scene, protocol)?;
            let w_max = depth_needed_um(scene, &stimuli);
            let lib = match source {
                LibrarySource::Fe => {
                    let (lib, built) = library(&scene.mechanics, w_max, cache_dir)?;
                    info.push("library_built", built);
                    lib
                }
                LibrarySource::Dimple => {
                    info.push("library", "dimple");
                    Dimple::default().library(w_max, (w_max / 0.25).round() as usize + 1)
                }
            };
            predict_records(scene, Arc::new(lib), &stimuli, *exact)?
        }
        Job::Mech { scene, w_max_um } => {
            let (lib, built) = library(&scene.mechanics, *w_max_um, cache_dir)?;
            info.push("library_built", built);
            info.push("library_key", &lib.scene_key);
            lib.w_um
                .iter()
                .zip(&lib.force_un)
                .map(|(&w, &f)| {
                    let mut r = Record::new();
                    r.push("w_um", w);
                    r.push("force_un", f);
                    r
                })
                .collect()
        }
        _ => {
            return Err(SweepError::Task(
                "a recording row runs a command, not a scene".into(),
            ));
        }
    };
    info.push("wall_s", started.elapsed().as_secs_f64());
    Ok(RowOutput { records, info })
}

fn predict_records(
    scene: &Scene,
    library: Arc<DeformationLibrary>,
    stimuli: &[Stimulus],
    exact: bool,
) -> Result<Vec<Record>, SweepError> {
    let options = PredictOptions {
        ensemble: if exact {
            EnsembleOptions::default()
        } else {
            EnsembleOptions::fast()
        },
        variance: false,
    };
    let mut out = Vec::with_capacity(stimuli.len());
    for (k, s) in stimuli.iter().enumerate() {
        let depth = match s.clamp {
            Clamp::Displacement => s.values.clone(),
            Clamp::Force => depth_from_force(&library, &s.values),
        };
        let p = predict_sweep(scene, library.clone(), &depth, s.sample_rate_hz, &options)
            .map_err(|e| SweepError::Task(format!("sweep {}: {e}", k + 1)))?;
        // The largest on and off responses of the sweep.
        let largest = |kind: PeakKind| {
            p.peaks
                .iter()
                .filter(|q| q.kind == kind)
                .max_by(|a, b| a.current_pa.abs().total_cmp(&b.current_pa.abs()))
        };
        let (on, off) = (largest(PeakKind::On), largest(PeakKind::Off));
        let mut r = Record::new();
        r.push("sweep", k + 1);
        r.push("depth_max_um", depth.iter().fold(0.0f64, |m, &w| m.max(w)));
        r.push("peak_on_pa", on.map(|q| q.current_pa));
        r.push("t_on_ms", on.map(|q| q.t_ms));
        r.push("peak_off_pa", off.map(|q| q.current_pa));
        r.push("t_off_ms", off.map(|q| q.t_ms));
        r.push("peaks", p.peaks.len());
        r.push(
            "current_min_pa",
            p.current_mean_pa.iter().fold(0.0f64, |m, &v| m.min(v)),
        );
        r.push("reached_channels", p.reached_channels);
        r.push("responding_channels", p.responding_channels);
        r.push("clamped_samples", p.clamped_samples);
        out.push(r);
    }
    Ok(out)
}
