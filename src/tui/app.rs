//! App state and how actions and messages change it.
//!
//! The app owns a [`SweepSource`] (a recording, a protocol, a live stream), the sweep on
//! screen, the viewport and cursor, the scenes and the state of their predictions. Keys
//! arrive as [`Action`]s, the model worker's results as [`WorkerMsg`]s, the clock as
//! [`App::tick`]; requests for the worker queue up in [`App::outbox`] for the loop to send
//! (gitui's internal-event queue). Nothing here draws or blocks: the render functions only
//! read an `App`, which is what makes the views testable with a `TestBackend`.

use std::sync::Arc;
use std::time::Duration;

use super::data::{DisplayFilter, PeakMark, SweepData, TraceData, TraceId, moving_average_trace};
use super::keymap::{Action, Context};
use super::model::{ModelInput, ModelProgress, ModelResult};
use super::prompt::{self, Prompt, SaveWhat};
use super::scene_edit::{SceneEditor, soft_worm};
use super::worker::{ModelRequest, Slot, WorkerMsg};
use crate::protocol::Protocol;
use crate::rig::RigSettings;
use crate::scene::Scene;

mod fit;
mod save;
mod slot;
mod source;

pub use slot::{Baseline, ModelSlot, ModelState, ReadyPrediction};
pub use source::SweepSource;

/// Which of the three views the app shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewKind {
    /// A recorded session.
    Replay,
    /// A protocol before it is run.
    Preview,
    /// A live stream.
    Live,
}

impl ViewKind {
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            ViewKind::Replay => "replay",
            ViewKind::Preview => "preview",
            ViewKind::Live => "live",
        }
    }
}

/// Events closer than this are one, and a jump moves the cursor by more, s.
const EVENT_EPS_S: f64 = 1e-6;

/// The moving average the recorded peaks are measured on when the display is raw, ms
/// (the lab's smoothing, `analysis::PeakParams::smooth_ms`).
const PEAK_SMOOTHING_MS: f64 = 1.0;

/// Smallest span of the view, s.
const MIN_SPAN_S: f64 = 1e-3;
/// Largest span of the live view, s (the live source keeps at least this much).
const MAX_LIVE_SPAN_S: f64 = 60.0;

/// The whole app state.
pub struct App {
    /// Where sweeps come from.
    pub source: Box<dyn SweepSource>,
    /// Current series index.
    pub series: usize,
    /// Current sweep index.
    pub sweep_index: usize,
    /// The sweep on screen.
    pub sweep: SweepData,
    /// Start of the visible window, s from the sweep start.
    pub view_t0_s: f64,
    /// Width of the visible window, s.
    pub view_span_s: f64,
    /// Cursor time, s from the sweep start.
    pub cursor_s: f64,
    /// Replay clock running (live: following the stream, i.e. not frozen).
    pub playing: bool,
    /// Playback speed, × real time.
    pub speed: f64,
    /// Scene A and its prediction.
    pub model_a: ModelSlot,
    /// Comparison scene B and its prediction.
    pub model_b: ModelSlot,
    /// Comparison on.
    pub compare: bool,
    /// Whether a model provider exists; if not, the reason.
    pub model_unavailable: Option<String>,
    /// The scene editor, when open.
    pub editor: Option<SceneEditor>,
    /// The prompt over everything (a save path, a yes/no question), when open.
    pub prompt: Option<Prompt>,
    /// Scene A as last saved (or as opened): a different scene A is unsaved.
    pub saved_scene_a: Scene,
    /// Help overlay shown.
    pub help: bool,
    /// Set by [`Action::Quit`].
    pub quit: bool,
    /// Requests for the model worker, drained by the loop.
    pub outbox: Vec<ModelRequest>,
    /// Live: the time at which the view was frozen, s (trippy's freeze).
    pub frozen_at_s: Option<f64>,
    /// A transient message for the status bar.
    pub message: Option<String>,
    /// Live: scenes applied in the editor, for the stream's predictor (drained by the loop).
    pub scene_updates: Vec<Scene>,
    /// The display filter of the recorded trace.
    pub filter: DisplayFilter,
    /// Traces the user hid, by [`TraceId::index`].
    pub hidden: [bool; 5],
    /// First help line shown (the help scrolls).
    pub help_scroll: u16,
    /// The largest useful `help_scroll` at the last draw (the renderer knows the height).
    pub help_max_scroll: std::cell::Cell<u16>,
    /// The recorded response under the display filter, when one is on.
    filtered: Option<TraceData>,
    /// Peaks of the recorded current, measured on its moving average.
    filtered_peaks: Vec<PeakMark>,
    /// The channel fit running (`F`), if any.
    pub fit_job: Option<super::fitting::FitJob>,
}

impl App {
    /// An app on the first sweep of `source` with scene `scene`. `model_unavailable` is
    /// the reason when there is no prediction provider.
    pub fn new(
        source: Box<dyn SweepSource>,
        scene: Scene,
        model_unavailable: Option<String>,
    ) -> Self {
        let b = soft_worm(&scene);
        let mut app = App {
            source,
            series: 0,
            sweep_index: 0,
            sweep: SweepData::default(),
            view_t0_s: 0.0,
            view_span_s: 1.0,
            cursor_s: 0.0,
            playing: false,
            speed: 1.0,
            saved_scene_a: scene.clone(),
            model_a: ModelSlot::new(scene),
            model_b: ModelSlot::new(b),
            compare: false,
            model_unavailable,
            editor: None,
            prompt: None,
            help: false,
            quit: false,
            outbox: Vec::new(),
            frozen_at_s: None,
            message: None,
            scene_updates: Vec::new(),
            filter: DisplayFilter::Off,
            hidden: [false; 5],
            help_scroll: 0,
            help_max_scroll: std::cell::Cell::new(u16::MAX),
            filtered: None,
            filtered_peaks: Vec::new(),
            fit_job: None,
        };
        if app.source.kind() == ViewKind::Live {
            app.playing = true;
            app.view_span_s = 5.0;
        }
        app.load_sweep();
        app
    }

    /// Sets the comparison scene B.
    pub fn set_scene_b(&mut self, scene: Scene) {
        self.model_b.scene = scene;
        if self.compare {
            self.request(Slot::B);
        }
    }

    /// How `pred` (a prediction of the sweep on screen) is drawn: on the recording's
    /// baseline when the sweep has a holding current and the model a resting current,
    /// else (`None`) as the model's absolute current (preview: nothing was recorded).
    pub fn baseline(&self, pred: &ReadyPrediction) -> Option<Baseline> {
        Some(Baseline {
            resting_pa: pred.result.resting_pa?,
            holding_pa: self.sweep.qc.as_ref()?.holding_pa?,
        })
    }

    /// Who has the keyboard.
    pub fn context(&self) -> Context {
        if let Some(p) = &self.prompt {
            if p.takes_text() {
                Context::Prompt
            } else {
                Context::Confirm
            }
        } else if self.help {
            Context::Help
        } else if self.editor.is_some() {
            Context::Editor
        } else {
            Context::Main
        }
    }

    /// Whether trace `t` is shown (keys 1–5 hide and show).
    pub fn shown(&self, t: TraceId) -> bool {
        !self.hidden[t.index()]
    }

    /// The recorded response as drawn and read out: the current (current clamp: the
    /// voltage), under the display filter.
    pub fn response(&self) -> Option<&TraceData> {
        self.filtered.as_ref().or(self.sweep.response())
    }

    /// The measured on/off peaks of the recorded current: measured on its moving average
    /// over the display filter's window, and over the lab's 1 ms when the display is raw
    /// (a peak of the raw 10 kHz samples is mostly noise: ±10 pA on the demo).
    pub fn response_peaks(&self) -> &[PeakMark] {
        &self.filtered_peaks
    }

    /// Recomputes the filtered response and the recorded peaks (after a load, a filter
    /// change, new live data).
    fn refresh_filter(&mut self) {
        self.filtered = None;
        self.filtered_peaks.clear();
        let Some(raw) = self.sweep.response() else {
            return;
        };
        let drive = self
            .sweep
            .drive_um
            .as_ref()
            .filter(|_| !self.sweep.response_is_voltage());
        if self.filter.window_ms().is_none() && drive.is_none() {
            return;
        }
        let window_ms = self.filter.window_ms().unwrap_or(PEAK_SMOOTHING_MS);
        let f = moving_average_trace(raw, window_ms);
        if let Some((d, rate)) = drive {
            // The lab's measurement smooths the raw trace by 1 ms itself, whatever the
            // display shows.
            self.filtered_peaks = super::bridge::measure_peaks(raw, d, *rate);
        }
        if self.filter.window_ms().is_some() {
            self.filtered = Some(f);
        }
    }

    /// Where the cursor can jump with [`Action::NextEvent`] / [`Action::PrevEvent`], s
    /// from the sweep start, sorted: the stimulus edges and the peaks of the traces shown.
    pub fn events_s(&self) -> Vec<f64> {
        let mut t = Vec::new();
        // The edges of the command as the indentation panel draws it (the model's drive
        // is the command through the rig's filter, whose edges are drawn out).
        if let Some(c) = &self.sweep.command_um {
            t.extend(
                super::bridge::stimulus_edges_s(c.pyramid.samples(), 1.0 / c.dt_s)
                    .into_iter()
                    .map(|e| e + c.t0_s),
            );
        } else if let Some((d, rate)) = &self.sweep.drive_um {
            t.extend(super::bridge::stimulus_edges_s(d, *rate));
        }
        if self.shown(TraceId::Recorded) {
            t.extend(self.response_peaks().iter().map(|p| p.t_s));
        }
        if self.shown(TraceId::PredictedA)
            && let Some(p) = self.model_a.shown()
        {
            t.extend(p.peaks.iter().map(|p| p.t_s));
        }
        if self.compare
            && self.shown(TraceId::PredictedB)
            && let Some(p) = self.model_b.shown()
        {
            t.extend(p.peaks.iter().map(|p| p.t_s));
        }
        t.retain(|v| v.is_finite());
        t.sort_by(f64::total_cmp);
        t.dedup_by(|a, b| (*a - *b).abs() < EVENT_EPS_S);
        t
    }

    /// How the header and messages name the series on screen: `cell 2 series 1 (4/6)
    /// label` (a recording), `series 1/1 label` (a protocol, a stream).
    pub fn series_name(&self) -> String {
        let src = &self.source;
        let label = src.series_label(self.series);
        let pos = format!("{}/{}", self.series + 1, src.series_count());
        let name = match src.series_cell(self.series) {
            Some((g, s)) => format!("cell {g} series {s} ({pos})"),
            None => format!("series {pos}"),
        };
        if label.is_empty() {
            name
        } else {
            format!("{name} {label}")
        }
    }

    /// Duration of the sweep on screen, s.
    pub fn duration_s(&self) -> f64 {
        self.sweep.duration_s()
    }

    fn load_sweep(&mut self) {
        self.sweep = self.source.load(self.series, self.sweep_index);
        let d = self.duration_s();
        if self.source.kind() != ViewKind::Live {
            self.view_t0_s = 0.0;
            self.view_span_s = d;
            self.cursor_s = self.cursor_s.clamp(0.0, d);
        }
        self.model_a.last_ready = None;
        self.model_b.last_ready = None;
        self.refresh_filter();
        self.request(Slot::A);
        if self.compare {
            self.request(Slot::B);
        }
    }

    fn slot_mut(&mut self, slot: Slot) -> &mut ModelSlot {
        match slot {
            Slot::A => &mut self.model_a,
            Slot::B => &mut self.model_b,
        }
    }

    /// Queues a prediction of the current sweep under the slot's scene.
    fn request(&mut self, slot: Slot) {
        if self.source.kind() == ViewKind::Live {
            return; // the stream carries its own prediction
        }
        let unavailable = self.model_unavailable.clone();
        let drive = self.sweep.drive_um.clone();
        let force_clamp = self.sweep.force_clamp;
        let seed = self.source.realization_seed(self.series);
        let current_clamp = self.sweep.current_clamp;
        let s = self.slot_mut(slot);
        s.generation += 1;
        if let Some(reason) = unavailable {
            s.state = ModelState::Unavailable(reason);
            return;
        }
        if current_clamp {
            s.state = ModelState::Unavailable(
                "current clamp: the model predicts voltage-clamp currents".into(),
            );
            return;
        }
        let Some((depth_um, sample_rate_hz)) = drive else {
            s.state =
                ModelState::Unavailable("this sweep has no stimulus to drive the model".into());
            return;
        };
        if let ModelState::Ready(r) = std::mem::take(&mut s.state) {
            s.last_ready = Some(r);
        }
        s.state = ModelState::Computing(None);
        let mut scene = s.scene.clone();
        if let Some(seed) = seed {
            scene.channels.seed = seed;
        }
        let request = ModelRequest {
            generation: s.generation,
            slot,
            input: ModelInput {
                scene,
                depth_um,
                sample_rate_hz,
                force_clamp,
            },
        };
        self.outbox.push(request);
    }

    /// Applies a message from the model worker; stale generations are ignored.
    pub fn on_worker(&mut self, msg: WorkerMsg) {
        let t0 = self
            .sweep
            .command_um
            .as_ref()
            .map(|t| t.t0_s)
            .unwrap_or(0.0);
        match msg {
            WorkerMsg::Progress {
                slot,
                generation,
                progress,
            } => {
                let s = self.slot_mut(slot);
                if s.generation == generation && matches!(s.state, ModelState::Computing(_)) {
                    s.state = ModelState::Computing(Some(progress));
                }
            }
            WorkerMsg::Done {
                slot,
                generation,
                result,
                cached,
                elapsed,
            } => {
                let drive = self.sweep.drive_um.clone();
                let s = self.slot_mut(slot);
                if s.generation == generation {
                    s.state = ModelState::Ready(Box::new(ReadyPrediction::new(
                        result,
                        cached,
                        elapsed,
                        t0,
                        drive.as_ref(),
                    )));
                    s.last_ready = None;
                }
            }
            WorkerMsg::Failed {
                slot,
                generation,
                error,
            } => {
                let s = self.slot_mut(slot);
                if s.generation == generation {
                    s.state = ModelState::Failed(error);
                }
            }
        }
    }

    /// Whether the view changes by itself from frame to frame: a replay playing, a live
    /// stream, a model or a fit computing (their progress). Otherwise nothing on screen
    /// moves until a key, a resize or a worker's message, and the event loop need not
    /// draw (an idle view uses no core).
    pub fn animating(&self) -> bool {
        self.playing
            || self.source.kind() == ViewKind::Live
            || self.fit_job.is_some()
            || [&self.model_a, &self.model_b]
                .iter()
                .any(|m| matches!(m.state, ModelState::Computing(_)))
    }

    /// Advances the replay clock by `elapsed` wall time (live: takes in the stream).
    pub fn tick(&mut self, elapsed: Duration) {
        self.poll_fit();
        if self.source.kind() == ViewKind::Live {
            let changed = self.source.poll(&mut self.sweep);
            // A scene sent to the stream's predictor: its progress is slot A's state.
            self.model_a.state = self.source.stream_scene_state().unwrap_or_default();
            if changed && self.filter != DisplayFilter::Off {
                self.refresh_filter();
            }
            if changed && self.frozen_at_s.is_none() {
                let end = self.duration_s();
                self.view_t0_s = (end - self.view_span_s).max(0.0);
                self.cursor_s = end;
            }
            return;
        }
        if !self.playing {
            return;
        }
        let d = self.duration_s();
        self.cursor_s += elapsed.as_secs_f64() * self.speed;
        if self.cursor_s >= d {
            self.cursor_s = d;
            self.playing = false;
        }
        self.follow_cursor();
    }

    /// Keeps the cursor in view, paging the window when it runs off.
    fn follow_cursor(&mut self) {
        if self.cursor_s > self.view_t0_s + self.view_span_s {
            self.view_t0_s = self.cursor_s - 0.1 * self.view_span_s;
        } else if self.cursor_s < self.view_t0_s {
            self.view_t0_s = self.cursor_s - 0.9 * self.view_span_s;
        }
        self.clamp_view();
    }

    fn clamp_view(&mut self) {
        let d = self.duration_s();
        self.view_span_s = if self.source.kind() == ViewKind::Live {
            // A stream grows: the span is the user's, not the data's so far.
            self.view_span_s.clamp(MIN_SPAN_S, MAX_LIVE_SPAN_S)
        } else {
            self.view_span_s.clamp(MIN_SPAN_S.min(d), d.max(MIN_SPAN_S))
        };
        self.view_t0_s = self.view_t0_s.clamp(0.0, (d - self.view_span_s).max(0.0));
    }

    /// Shows sweep `sweep` of series `series` (clamped to what the source has).
    pub fn select(&mut self, series: usize, sweep: usize) {
        let series = series.min(self.source.series_count().saturating_sub(1));
        let sweep = sweep.min(self.source.sweep_count(series).saturating_sub(1));
        self.set_sweep(series, sweep);
    }

    fn set_sweep(&mut self, series: usize, sweep: usize) {
        self.series = series;
        self.sweep_index = sweep;
        self.load_sweep();
    }

    /// Applies one action.
    pub fn apply(&mut self, action: Action) {
        self.message = None;
        let live = self.source.kind() == ViewKind::Live;
        match action {
            Action::Quit => self.ask_quit(),
            Action::ForceQuit => self.quit = true,
            Action::ToggleHelp => {
                self.help = !self.help;
                self.help_scroll = 0;
            }
            Action::HelpScroll(by) => {
                let max = self.help_max_scroll.get();
                self.help_scroll =
                    (self.help_scroll as i32 + by as i32).clamp(0, max as i32) as u16;
            }
            Action::CycleFilter => {
                self.filter = self.filter.next();
                self.refresh_filter();
                self.message = Some(format!("display filter: {}", self.filter.label()));
            }
            Action::ToggleTrace(t) => {
                self.hidden[t.index()] = !self.hidden[t.index()];
                self.message = Some(format!(
                    "{} {}",
                    t.name(),
                    if self.shown(t) { "shown" } else { "hidden" }
                ));
            }
            Action::NextEvent | Action::PrevEvent => {
                if live && self.frozen_at_s.is_none() {
                    self.frozen_at_s = Some(self.duration_s());
                    self.playing = false;
                }
                let events = self.events_s();
                let c = self.cursor_s;
                let next = if action == Action::NextEvent {
                    events.into_iter().find(|t| *t > c + EVENT_EPS_S)
                } else {
                    events.into_iter().rev().find(|t| *t < c - EVENT_EPS_S)
                };
                match next {
                    Some(t) => {
                        self.cursor_s = t.clamp(0.0, self.duration_s());
                        self.follow_cursor();
                    }
                    None => {
                        self.message = Some(format!(
                            "no {} peak or stimulus edge",
                            if action == Action::NextEvent {
                                "later"
                            } else {
                                "earlier"
                            }
                        ))
                    }
                }
            }
            Action::Close => {
                if self.prompt.is_some() {
                    self.close_prompt();
                } else if let Some(e) = &mut self.editor
                    && !self.help
                    && e.cancel_typing()
                {
                    // Esc while typing drops the typed value, not the editor.
                } else {
                    self.help = false;
                    self.editor = None;
                }
            }
            Action::Input(c) => {
                if let Some(Prompt::Path { text, error, .. }) = &mut self.prompt {
                    if text.chars().count() < 4096 {
                        text.push(c);
                    }
                    *error = None;
                } else if let Some(e) = &mut self.editor {
                    e.type_char(c);
                }
            }
            Action::Backspace => {
                if let Some(Prompt::Path { text, error, .. }) = &mut self.prompt {
                    text.pop();
                    *error = None;
                } else if let Some(e) = &mut self.editor {
                    e.backspace();
                }
            }
            Action::PromptAccept => self.accept_path(),
            Action::Yes | Action::No => self.answer(action == Action::Yes),
            Action::SaveScene => self.open_save(SaveWhat::Scene, false),
            Action::SaveProtocol => self.open_save(SaveWhat::Protocol, false),
            Action::EditorPreset(i) => {
                if let Some(e) = &mut self.editor {
                    e.preset(i as usize);
                }
            }
            Action::PlayPause if live => {
                self.frozen_at_s = match self.frozen_at_s {
                    Some(_) => None,
                    None => Some(self.duration_s()),
                };
                self.playing = self.frozen_at_s.is_none();
            }
            Action::PlayPause => {
                if !self.playing && self.cursor_s >= self.duration_s() {
                    self.cursor_s = 0.0;
                }
                self.playing = !self.playing;
            }
            Action::ToggleRecording => self.message = self.source.toggle_recording(),
            Action::Faster => self.speed = (self.speed * 2.0).min(64.0),
            Action::Slower => self.speed = (self.speed / 2.0).max(1.0 / 64.0),
            Action::SeekForward | Action::SeekBack | Action::SeekStart | Action::SeekEnd => {
                if live && self.frozen_at_s.is_none() {
                    self.frozen_at_s = Some(self.duration_s());
                    self.playing = false;
                }
                let step = 0.1 * self.view_span_s;
                self.cursor_s = match action {
                    Action::SeekForward => self.cursor_s + step,
                    Action::SeekBack => self.cursor_s - step,
                    Action::SeekStart => 0.0,
                    _ => self.duration_s(),
                }
                .clamp(0.0, self.duration_s());
                self.follow_cursor();
            }
            Action::ZoomIn | Action::ZoomOut => {
                let factor = if action == Action::ZoomIn { 0.5 } else { 2.0 };
                let rel = if self.view_span_s > 0.0 {
                    ((self.cursor_s - self.view_t0_s) / self.view_span_s).clamp(0.0, 1.0)
                } else {
                    0.5
                };
                self.view_span_s *= factor;
                self.clamp_view();
                self.view_t0_s = self.cursor_s - rel * self.view_span_s;
                self.clamp_view();
            }
            Action::PanLeft | Action::PanRight => {
                let d = 0.25 * self.view_span_s;
                self.view_t0_s += if action == Action::PanLeft { -d } else { d };
                self.clamp_view();
            }
            Action::ResetView => {
                self.view_t0_s = 0.0;
                self.view_span_s = self.duration_s();
            }
            Action::NextSweep | Action::PrevSweep => {
                let n = self.source.sweep_count(self.series);
                if n > 1 {
                    let next = if action == Action::NextSweep {
                        (self.sweep_index + 1) % n
                    } else {
                        (self.sweep_index + n - 1) % n
                    };
                    self.set_sweep(self.series, next);
                }
            }
            Action::NextSeries | Action::PrevSeries => {
                let n = self.source.series_count();
                if n > 1 {
                    let next = if action == Action::NextSeries {
                        (self.series + 1) % n
                    } else {
                        (self.series + n - 1) % n
                    };
                    let before = self.source.series_cell(self.series).map(|c| c.0);
                    self.set_sweep(next, 0);
                    let after = self.source.series_cell(self.series).map(|c| c.0);
                    let qc = match &self.sweep.qc {
                        Some(_) if self.sweep.current_clamp => " · current clamp".to_string(),
                        Some(q) if q.pass => " · QC PASS".to_string(),
                        Some(q) => format!(" · QC FAIL ({})", q.reasons.len()),
                        None => String::new(),
                    };
                    let moved = match (before, after) {
                        (Some(a), Some(b)) if a != b => format!("now cell {b} (was cell {a}): "),
                        _ => "now ".to_string(),
                    };
                    self.message = Some(format!("{moved}{}{qc}", self.series_name()));
                }
            }
            Action::FitChannels => self.start_or_cancel_fit(),
            Action::ToggleExclusion => {
                self.message = Some(
                    match self.source.toggle_exclusion(self.series, self.sweep_index) {
                        Ok(m) | Err(m) => m,
                    },
                );
            }
            Action::EditScene => {
                self.editor = Some(SceneEditor::new(&self.model_a.scene, &self.model_b.scene));
            }
            Action::ToggleCompare => {
                self.compare = !self.compare;
                if self.compare {
                    self.request(Slot::B);
                } else {
                    self.model_b.state = ModelState::Idle;
                }
            }
            Action::NextSegment
            | Action::PrevSegment
            | Action::NextSegmentField
            | Action::SegmentUp
            | Action::SegmentDown => {
                if self.source.edit(action) {
                    let cursor = self.cursor_s;
                    self.load_sweep();
                    self.cursor_s = cursor.clamp(0.0, self.duration_s());
                }
            }
            Action::EditorUp | Action::EditorDown => {
                if let Some(e) = &mut self.editor {
                    e.select(action == Action::EditorDown);
                }
            }
            Action::EditorIncrease | Action::EditorDecrease => {
                if let Some(e) = &mut self.editor {
                    e.step(action == Action::EditorIncrease);
                }
            }
            Action::EditorSwitchScene => {
                if let Some(e) = &mut self.editor {
                    e.switch_scene();
                }
            }
            Action::EditorApply => {
                // Enter after typing sets the typed value; Enter again applies.
                if let Some(Ok(false)) = self.editor.as_mut().map(|e| e.commit_typed()) {
                    self.apply_editor();
                }
            }
        }
    }

    fn apply_editor(&mut self) {
        let Some(editor) = self.editor.take() else {
            return;
        };
        for (scene, name) in [(&editor.draft_a, "scene A"), (&editor.draft_b, "scene B")] {
            if let Err(e) = scene.validate(name) {
                let mut editor = editor.clone();
                editor.error = Some(e.to_string());
                self.editor = Some(editor);
                return;
            }
        }
        if editor.draft_a != self.model_a.scene {
            self.model_a.scene = editor.draft_a;
            if self.model_a.origin.is_some() {
                self.model_a.origin = Some("edited".into());
            }
            if self.source.kind() == ViewKind::Live {
                self.scene_updates.push(self.model_a.scene.clone());
                self.message = Some("scene sent to the live predictor".into());
            }
            self.request(Slot::A);
        }
        if editor.draft_b != self.model_b.scene {
            self.model_b.scene = editor.draft_b;
            if self.model_b.origin.is_some() {
                self.model_b.origin = Some("edited".into());
            }
            if editor.editing_b && !self.compare {
                self.compare = true;
            }
            if self.compare {
                self.request(Slot::B);
            }
        }
    }
}
