//! The replay view's channel fit (`F`): starting and cancelling it, and taking its progress
//! and result.

use super::*;

impl App {
    /// `F`: starts a channel fit of the series on screen with scene A, or cancels the one
    /// running.
    pub(super) fn start_or_cancel_fit(&mut self) {
        if let Some(job) = self.fit_job.take() {
            job.cancel();
            self.message = Some(format!("fit of {} cancelled", job.series_name));
            return;
        }
        let (data, library) = match self.source.fit_input(self.series) {
            Ok(x) => x,
            Err(e) => {
                self.message = Some(format!("cannot fit: {e}"));
                return;
            }
        };
        let mut scene = self.model_a.scene.clone();
        if let Some(seed) = self.source.realization_seed(self.series) {
            scene.channels.seed = seed;
        }
        let job = crate::tui::fitting::FitJob::start(
            scene,
            data,
            library,
            self.series,
            self.series_name(),
        );
        self.message = Some(job.status());
        self.fit_job = Some(job);
    }

    /// Takes in a finished fit: scene A becomes the fitted scene (predicted again), the
    /// scene before it becomes B, and the comparison is shown; while it runs, its progress
    /// is the status line.
    pub(super) fn poll_fit(&mut self) {
        let Some(job) = self.fit_job.as_mut() else {
            return;
        };
        let Some(result) = job.take() else {
            self.message = Some(job.status());
            return;
        };
        let name = job.series_name.clone();
        self.fit_job = None;
        match result {
            Ok(fit) => {
                let before = self.model_a.scene.clone();
                let mut fitted = fit.scene.clone();
                fitted.channels.realizations = before.channels.realizations;
                fitted.channels.seed = before.channels.seed;
                self.model_a.scene = fitted;
                self.model_a.origin = Some(format!("fitted to {name}"));
                self.model_b.scene = before;
                self.model_b.origin = Some("before the fit".into());
                self.compare = true;
                self.request(Slot::A);
                self.request(Slot::B);
                self.message = Some(crate::tui::fitting::summary(&fit));
            }
            Err(e) => self.message = Some(format!("fit of {name} failed: {e}")),
        }
    }
}
