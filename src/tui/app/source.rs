//! Where the app's sweeps come from: a recording, a protocol preview or a live stream,
//! behind one trait.

use super::*;

/// Where sweeps come from. Series and sweeps are indexed from 0.
pub trait SweepSource {
    /// Which view this source feeds.
    fn kind(&self) -> ViewKind;
    /// Name for the title bar (file name, protocol name, port).
    fn name(&self) -> String;
    /// Number of series (1 for a protocol or a stream).
    fn series_count(&self) -> usize;
    /// Label of a series.
    fn series_label(&self, series: usize) -> String;
    /// Number of sweeps in a series.
    fn sweep_count(&self, series: usize) -> usize;
    /// Prepares a sweep for display.
    fn load(&mut self, series: usize, sweep: usize) -> SweepData;
    /// Preview: handles a segment-editing action; true when the protocol changed (the
    /// current sweep is then reloaded and re-predicted).
    fn edit(&mut self, _action: Action) -> bool {
        false
    }
    /// Preview: a line describing the selected segment.
    fn edit_status(&self) -> Option<String> {
        None
    }
    /// Replay: marks the sweep excluded, or included again, in the recording's sidecar
    /// (`analysis::Exclusions`) and saves it; the status-bar message, or why not.
    fn toggle_exclusion(&mut self, _series: usize, _sweep: usize) -> Result<String, String> {
        Err("sweep exclusions are kept for recordings (the replay view)".into())
    }
    /// Preview: the protocol as edited, and the rig it is checked against.
    fn protocol(&self) -> Option<(&Protocol, &RigSettings)> {
        None
    }
    /// Preview: whether the protocol has edits not yet saved.
    fn protocol_unsaved(&self) -> bool {
        false
    }
    /// Preview: the protocol as it is now was saved.
    fn protocol_saved(&mut self) {}
    /// Live: takes in what arrived; true when the sweep on screen changed.
    fn poll(&mut self, _sweep: &mut SweepData) -> bool {
        false
    }
    /// Live: stream statistics for the status bar.
    fn stats_line(&self) -> Option<String> {
        None
    }
    /// Live: the stream's own prediction (mean, mean − SD, mean + SD), pA.
    fn stream_prediction(&self) -> Option<[&TraceData; 3]> {
        None
    }
    /// Live: the stream's deformation profile table.
    fn stream_profile(&self) -> Option<&crate::tui::model::ProfileTable> {
        None
    }
    /// Live: the channel snapshot nearest to view time `t_s`, s.
    fn stream_snapshot(&self, _t_s: f64) -> Option<&crate::tui::live::RecruitmentSnapshot> {
        None
    }
    /// Live: the stream prediction's baseline (resting current of the stream's predictor,
    /// holding current of the stream), once both are known.
    fn stream_baseline(&self) -> Option<Baseline> {
        None
    }
    /// Live: the state of a scene sent to the stream's predictor (computing with
    /// progress, failed), `None` when nothing is pending.
    fn stream_scene_state(&self) -> Option<ModelState> {
        None
    }
    /// Live: starts or stops recording; a line for the status when it cannot.
    fn toggle_recording(&mut self) -> Option<String> {
        Some("recording is for the live view".into())
    }
    /// Live: the header's state (recording, following or frozen, how the stream ended).
    fn live_state(&self, _frozen: bool) -> Option<String> {
        None
    }
    /// Replay: the cell (group) and the series within it, both counted from 1, of series
    /// `series` (which counts across cells); `None` where the source has no cells.
    fn series_cell(&self, _series: usize) -> Option<(usize, usize)> {
        None
    }
    /// Replay: the realization seed the recording says the model used for a series (a
    /// synthetic recording's cell); predictions of that series use it.
    fn realization_seed(&self, _series: usize) -> Option<u64> {
        None
    }
    /// Replay: what a channel fit of series `series` needs: its included sweeps (stimulus
    /// and leak-subtracted current) and the deformation libraries; or why it cannot be fit.
    fn fit_input(
        &self,
        _series: usize,
    ) -> Result<
        (
            crate::fit::channels::FitData,
            crate::tui::fitting::LibraryFn,
        ),
        String,
    > {
        Err("fitting is for recordings (the replay view)".into())
    }
}
