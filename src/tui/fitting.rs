//! A channel fit started from the replay view (`F`): `fit::channels` on the series on
//! screen, off the UI thread, with a progress bar under the status bar and a cancel (`F` again,
//! or leaving the app).
//!
//! The view fits what it overlays: the mean current of scene A's realizations (at most
//! [`MAX_REALIZATIONS`]) with one parameter set ([`FitMode::Ensemble`]), the default free
//! parameters, from scene A's values. `wormtouch fit channels` does the paper's fit per
//! realization and every other choice.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::thread::JoinHandle;
use std::time::Instant;

use crate::fit::channels::{
    ChannelFit, ChannelFitOptions, FitData, FitMode, FitProgress, fit_channels,
};
use crate::mechanics::DeformationLibrary;
use crate::scene::{MechanicsScene, Scene};

/// Most realizations the view's fit averages.
pub const MAX_REALIZATIONS: usize = 8;

/// The deformation library of a mechanics scene up to a depth, µm (from the cache the
/// replay view predicts with).
pub type LibraryFn =
    Arc<dyn Fn(&MechanicsScene, f64) -> Result<Arc<DeformationLibrary>, String> + Send + Sync>;

/// A fit running on its own thread.
pub struct FitJob {
    progress: Arc<FitProgress>,
    handle: Option<JoinHandle<Result<ChannelFit, String>>>,
    started: Instant,
    /// The series fitted (the app's index).
    pub series: usize,
    /// Its name, for messages.
    pub series_name: String,
    /// Realizations averaged.
    pub realizations: usize,
    /// Sweeps fitted.
    pub sweeps: usize,
}

impl FitJob {
    /// Starts fitting `scene`'s channels to `data` on the library `library` gives.
    pub fn start(
        scene: Scene,
        data: FitData,
        library: LibraryFn,
        series: usize,
        series_name: String,
    ) -> FitJob {
        let realizations = scene.channels.realizations.clamp(1, MAX_REALIZATIONS);
        let sweeps = data.sweeps.len();
        let progress = Arc::new(FitProgress::default());
        let shared = Arc::clone(&progress);
        let handle = std::thread::spawn(move || {
            let w_max = data.library_depth_um();
            let lib = library(&scene.mechanics, w_max)?;
            let options = ChannelFitOptions {
                mode: FitMode::Ensemble,
                realizations,
                ensemble: crate::channels::EnsembleOptions {
                    max_depth_um: Some(w_max),
                    ..ChannelFitOptions::fit_ensemble()
                },
                ..ChannelFitOptions::default()
            };
            fit_channels(&scene, &lib, &data, &options, &shared).map_err(|e| e.to_string())
        });
        FitJob {
            progress,
            handle: Some(handle),
            started: Instant::now(),
            series,
            series_name,
            realizations,
            sweeps,
        }
    }

    /// Whether the fit has ended (result ready to take).
    pub fn finished(&self) -> bool {
        self.handle.as_ref().is_none_or(JoinHandle::is_finished)
    }

    /// The status-bar line while it runs (the counts are on the progress bar).
    pub fn status(&self) -> String {
        format!(
            "fitting {} ({} sweeps, mean of {} realizations) · F cancels",
            self.series_name, self.sweeps, self.realizations,
        )
    }

    /// The fraction of the fit done, for the progress bar (see [`FitProgress::fraction`]).
    pub fn fraction(&self) -> f64 {
        self.progress.fraction()
    }

    /// The progress bar's label: the model evaluations against the optimizer's limit, the
    /// lowest RMS residual so far and the time.
    pub fn gauge_label(&self) -> String {
        let rms = self
            .progress
            .best_rms_pa()
            .map_or_else(|| "—".to_string(), |v| format!("{v:.2} pA"));
        format!(
            "fit {}: {} of at most {} evaluations · best RMS {rms} · {:.0} s",
            self.series_name,
            self.progress.optimizer_evaluations.load(Ordering::Relaxed),
            self.progress.evaluation_limit.load(Ordering::Relaxed),
            self.started.elapsed().as_secs_f64()
        )
    }

    /// The result once finished (`None` before, or when already taken).
    pub fn take(&mut self) -> Option<Result<ChannelFit, String>> {
        if !self.finished() {
            return None;
        }
        let handle = self.handle.take()?;
        Some(
            handle
                .join()
                .unwrap_or_else(|_| Err("the fit stopped unexpectedly".to_string())),
        )
    }

    /// Asks the fit to stop at its next evaluation.
    pub fn cancel(&self) {
        self.progress.cancel.store(true, Ordering::Relaxed);
    }
}

impl Drop for FitJob {
    fn drop(&mut self) {
        self.cancel();
    }
}

/// The status-bar summary of a finished fit.
pub fn summary(fit: &ChannelFit) -> String {
    let params: Vec<String> = fit
        .estimates
        .iter()
        .map(|e| match e.standard_error {
            Some(se) => format!("{} {:.4} ± {:.2}", e.param, e.value, se),
            None => format!("{} {:.4}", e.param, e.value),
        })
        .collect();
    let mut line = format!(
        "fitted: {} · RMS {:.2} pA · scene A is the fit, B the scene before · w saves A",
        params.join(", "),
        fit.rms_residual_pa
    );
    for w in fit.bound_warnings() {
        line.push_str(" · ");
        line.push_str(&w);
    }
    line
}
