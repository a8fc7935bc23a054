//! The terminal app: replay, preview and live views (ratatui + crossterm).
//!
//! Shape (STYLE.md §7, after trippy and gitui): producers — the replay clock, the model
//! [`worker`], the live stream — send typed messages on bounded channels; the loop in
//! [`terminal`] applies them and the keys ([`keymap`] → [`Action`]) to the [`App`], then
//! draws. Each frame draws from data decimated to min/max per column through a
//! [`pyramid::MinMaxPyramid`] built when the data arrived, so a frame of 10^6-sample
//! traces costs about as much as one of 10^3. Slow work (a scene not in the cache) runs on
//! the worker, latest request wins, with a progress bar while the view stays responsive.
//!
//! Entry points: [`run_replay`], [`run_preview`], [`run_live`]; [`ensure_terminal`] says
//! what to do instead when there is no terminal.

pub(crate) mod app;
pub mod bridge;
pub(crate) mod chart;
pub(crate) mod data;
pub mod fitting;
pub(crate) mod keymap;
pub mod live;
pub(crate) mod model;
pub(crate) mod preview;
pub(crate) mod prompt;
pub mod provider;
pub mod pyramid;
pub mod render;
pub mod replay;
pub(crate) mod scene_edit;
pub mod terminal;
pub mod worker;

pub use app::{App, ModelState, SweepSource, ViewKind};
pub use keymap::{Action, Context};
pub use model::{Control, ModelError, ModelInput, ModelProgress, ModelResult, PredictionProvider};
pub use replay::RecordingSource;
pub use terminal::{TuiError, ensure_terminal, run_app};

use crate::scene::Scene;
use crate::sources::Recording;

/// Where the scene of a view comes from (said in the status bar).
#[derive(Debug, Clone, PartialEq)]
pub enum SceneOrigin {
    /// A scene file the user gave (`--scene`).
    File(String),
    /// The recording's own scene ([`replay::recording_scene`]); each series is predicted
    /// with the realization seed its metadata records, as the recording's model was.
    Recording(String),
    /// The default scene, with why (e.g. the recording attaches none).
    Default(String),
}

impl SceneOrigin {
    /// The status-bar label.
    pub fn label(&self) -> String {
        match self {
            SceneOrigin::File(name) => format!("scene {name}"),
            SceneOrigin::Recording(name) => format!("scene of {name}"),
            SceneOrigin::Default(why) if why.is_empty() => "default scene".into(),
            SceneOrigin::Default(why) => format!("default scene: {why}"),
        }
    }
}

/// Opens the replay view on `recording`, starting at series `series` (0-based, file
/// order), with scene `scene` from `origin`. `provider` is the model, or `None` with the
/// reason shown; `fit_library` gives the channel fit (`F`) its deformation libraries.
#[allow(clippy::too_many_arguments)]
pub fn run_replay(
    recording: Recording,
    rig: crate::stimulus::RecordingRig,
    series: usize,
    scene: Scene,
    origin: SceneOrigin,
    scene_b: Option<Scene>,
    provider: Result<Box<dyn PredictionProvider>, String>,
    fit_library: Option<fitting::LibraryFn>,
) -> Result<(), TuiError> {
    ensure_terminal()?;
    let cell_seeds = matches!(origin, SceneOrigin::Recording(_));
    let mut source = RecordingSource::new(recording, rig).with_cell_seeds(cell_seeds);
    if let Some(f) = fit_library {
        source = source.with_fit_library(f);
    }
    let start = source.series_position(series);
    run_app(
        Box::new(source),
        start,
        scene,
        Some(origin.label()),
        scene_b,
        provider,
    )
}

/// Opens the preview view on `protocol` with scene `scene` from `origin` (and comparison
/// `scene_b`).
pub fn run_preview(
    protocol: crate::protocol::Protocol,
    scene: Scene,
    origin: SceneOrigin,
    scene_b: Option<Scene>,
    provider: Result<Box<dyn PredictionProvider>, String>,
) -> Result<(), TuiError> {
    ensure_terminal()?;
    let source = preview::ProtocolSource::new(protocol, scene.rig.clone());
    run_app(
        Box::new(source),
        0,
        scene,
        Some(origin.label()),
        scene_b,
        provider,
    )
}

/// Opens the live view on a stream of [`live::LiveEvent`]s until the user quits.
///
/// `name` is shown in the title (e.g. the port). The live session (reader, recorder,
/// streaming predictor) runs on other threads and sends on a bounded
/// `std::sync::mpsc::sync_channel` with `try_send`, so the screen never slows the
/// recording; quitting the view drops `events`, which the session sees as a closed
/// channel. Scene edits made in the view are sent on `scene_changes` (when given) for the
/// session's predictor to pick up; the recording key's requests go to `recording` (when
/// given), and the session answers with [`live::LiveEvent::Recording`]. Call it on a
/// plain (non-async) thread.
pub fn run_live(
    name: &str,
    events: std::sync::mpsc::Receiver<live::LiveEvent>,
    scene: Scene,
    photodiode: Option<crate::rig::PhotodiodeCalibration>,
    scene_changes: Option<std::sync::mpsc::Sender<Scene>>,
    recording: Option<std::sync::mpsc::Sender<live::RecordRequest>>,
) -> Result<(), TuiError> {
    ensure_terminal()?;
    let mut source = live::LiveSource::new(name, events, scene.rig.clone(), photodiode);
    if let Some(tx) = recording {
        source = source.with_recording(tx);
    }
    terminal::run_live_app(Box::new(source), scene, scene_changes)
}

#[cfg(test)]
mod edit_tests;
#[cfg(test)]
mod tests;
