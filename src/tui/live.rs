//! The live source: panels scrolling with a stream, with pause-and-inspect.
//!
//! The live session (the serial reader, the recorder, the streaming predictor) runs
//! elsewhere and sends [`LiveEvent`]s on a bounded `std::sync::mpsc` channel; it should use
//! `try_send`, so a slow screen never holds up the recording. The source keeps the last
//! [`LiveSource::window_s`] seconds of each channel in growing min/max pyramids. Freezing
//! the view (space, or any seek) only stops the view from following: events keep arriving
//! and being stored, and the recording is not touched.

use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, TryRecvError};

use super::app::{SweepSource, ViewKind};
use super::data::{SweepData, TraceData};
use super::model::ProfileTable;
use crate::rig::{PhotodiodeCalibration, RigSettings};
use crate::sources::TraceKind;

/// What a live session tells the view.
#[derive(Debug, Clone, PartialEq)]
pub enum LiveEvent {
    /// Consecutive samples of one channel, in SI units (V for command and photodiode, A for
    /// current), stamped with device time.
    Samples {
        /// Which channel.
        kind: TraceKind,
        /// Device time of the first sample, s.
        t0_s: f64,
        /// Sample interval, s.
        dt_s: f64,
        /// The samples.
        values: Vec<f64>,
    },
    /// The streaming prediction for consecutive samples, pA.
    Prediction {
        /// Device time of the first sample, s.
        t0_s: f64,
        /// Sample interval, s.
        dt_s: f64,
        /// Mean current, pA.
        mean_pa: Vec<f64>,
        /// SD across realizations, pA (empty when not computed).
        sd_pa: Vec<f64>,
        /// The resting current of the predictor that made it, pA (its ensemble adapted
        /// at depth 0), for drawing it on the recording's baseline; `None` if unknown.
        resting_pa: Option<f64>,
    },
    /// A scene sent from the view (see [`crate::tui::run_live`]) is being prepared for
    /// the stream's predictor in the background (mechanics, ensemble).
    SceneProgress {
        /// What is being computed.
        stage: String,
        /// Fraction done, 0–1.
        fraction: f64,
    },
    /// The stream's predictor now runs the scene sent from the view.
    SceneApplied {
        /// What runs now (realizations, preset).
        what: String,
        /// Device time of the first sample the new scene predicts, s (the samples before
        /// it are the old scene's prediction).
        from_t_s: f64,
    },
    /// The scene sent from the view could not be prepared; the predictor keeps the old one.
    SceneFailed(String),
    /// A sweep started on the device.
    SweepStart {
        /// Sweep number from 0.
        sweep: u32,
        /// Device time, s.
        t_s: f64,
    },
    /// Stream statistics, as (name, value) pairs shown in order (frames, crc_errors,
    /// gaps, resyncs, dropped_samples, lag p50/p99, recording state, ...).
    Stats(Vec<(String, String)>),
    /// The deformation profile table of the stream's scene (sent once, when the predictor
    /// is built): the profile panel reads it at each snapshot's depth.
    Profile(Arc<ProfileTable>),
    /// The channels' state at one instant (sent at a bounded rate, e.g. ≤ 20 Hz).
    Snapshot(RecruitmentSnapshot),
    /// The board went away or fell silent (`Some(why)`: the session waits for it), or is
    /// back (`None`).
    Link(Option<String>),
    /// The stream ended, and how.
    Ended(StreamEnd),
    /// The recording started (`file`) or stopped (`None`), with a line for the status.
    Recording {
        /// The file being recorded, while recording.
        file: Option<String>,
        /// What happened (`recording to …`, `recording saved: …`, an error).
        note: String,
    },
}

/// How a live stream ended: the two ends the user must tell apart are a protocol that
/// finished (the board's end-of-session packet) and a board that vanished.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StreamEnd {
    /// The board ended the session (`protocol finished`, `stopped on the board`).
    Finished(String),
    /// The port reported end of file or an error mid-session (the OS message).
    PortLost(String),
    /// The session was stopped here (quit, signal, duration).
    Stopped,
}

impl StreamEnd {
    /// The header's state text.
    pub fn header(&self) -> String {
        match self {
            StreamEnd::Finished(why) => format!("■ {why}"),
            StreamEnd::PortLost(_) => "✖ serial port lost mid-session".into(),
            StreamEnd::Stopped => "■ stopped".into(),
        }
    }

    /// The status line's text.
    pub fn status(&self) -> String {
        match self {
            StreamEnd::Finished(why) => format!("stream ended: {why}"),
            StreamEnd::PortLost(message) => {
                format!("stream ended: serial port lost mid-session ({message})")
            }
            StreamEnd::Stopped => "stream ended: stopped".into(),
        }
    }
}

/// What the live view asks of the session (sent on the channel given to
/// [`crate::tui::run_live`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordRequest {
    /// Start recording to a new file, or stop the recording running now.
    Toggle,
}

/// The channels along the neuron at one instant of the stream, for the recruitment panel.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RecruitmentSnapshot {
    /// Device time, s.
    pub t_s: f64,
    /// Indentation depth the predictor was driven at, µm.
    pub depth_um: f64,
    /// Axial position of each channel of the first realization, µm from the bead's axis.
    pub channel_y_um: Vec<f64>,
    /// Conducting fraction P_o + (i_s/i_o) P_s of each channel, same order.
    pub open_fraction: Vec<f32>,
}

/// Length of the stretch at the start of the stream whose mean recorded current is taken
/// as the holding current (the stream is assumed to start at rest), s.
pub const BASELINE_S: f64 = 0.1;

/// Most snapshots kept (about 60 s at 20 Hz); older ones are dropped first.
pub const MAX_SNAPSHOTS: usize = 1200;

/// The most samples a gap is filled with (NaN), so a bad timestamp cannot allocate much.
const MAX_GAP_SAMPLES: usize = 100_000;

/// Appends a block to a growing trace (created on the first block), filling a gap since
/// its last sample with NaN, which draws as a gap.
fn append(slot: &mut Option<TraceData>, label: &str, t0_s: f64, dt_s: f64, values: &[f64]) {
    let trace = slot.get_or_insert_with(|| TraceData::new(label, dt_s, t0_s, Vec::new()));
    let gap = ((t0_s - trace.end_s()) / trace.dt_s).round();
    if gap >= 1.0 {
        let n = (gap as usize).min(MAX_GAP_SAMPLES);
        trace.pyramid.push(&vec![f64::NAN; n]);
    }
    trace.pyramid.push(values);
}

/// Most samples of history kept per trace (the window shrinks at sample rates above
/// 1 MHz / `window_s`): with the trim's factor of two, a trace never holds more than
/// twice this, however long the session and whatever the rate.
pub const MAX_HISTORY_SAMPLES: usize = 1_000_000;

/// Samples of history a trace at interval `dt_s` keeps for `window_s` seconds (at least
/// one, at most [`MAX_HISTORY_SAMPLES`]).
pub fn history_samples(window_s: f64, dt_s: f64) -> usize {
    let n = window_s / dt_s;
    if n.is_finite() {
        (n.max(1.0) as usize).min(MAX_HISTORY_SAMPLES)
    } else {
        MAX_HISTORY_SAMPLES
    }
}

/// Drops the oldest samples of a trace longer than twice its history
/// ([`history_samples`]), keeping that history (rebuilding its pyramid: O(n) once per
/// window, not per block).
fn trim(trace: &mut TraceData, window_s: f64) {
    let keep = history_samples(window_s, trace.dt_s);
    let n = trace.pyramid.len();
    if n > 2 * keep {
        let drop = n - keep;
        let rest = trace.pyramid.samples()[drop..].to_vec();
        trace.t0_s += drop as f64 * trace.dt_s;
        trace.pyramid = super::pyramid::MinMaxPyramid::new(rest);
    }
}

/// A live stream as the live view shows it.
pub struct LiveSource {
    name: String,
    events: Receiver<LiveEvent>,
    rig: RigSettings,
    photodiode: Option<PhotodiodeCalibration>,
    /// Seconds of history kept per channel.
    pub window_s: f64,
    /// Device time of the first event, s (the view's zero).
    origin_s: Option<f64>,
    mean: Option<TraceData>,
    lo: Option<TraceData>,
    hi: Option<TraceData>,
    sweep: Option<u32>,
    stats: Vec<(String, String)>,
    ended: Option<StreamEnd>,
    /// Why the board is waited for, while it is.
    waiting: Option<String>,
    /// Where recording requests go (`None`: the view cannot record).
    record_tx: Option<Sender<RecordRequest>>,
    /// The file being recorded, as the session last said.
    recording: Option<String>,
    /// What happened to the last recording request.
    record_note: Option<String>,
    events_taken: u64,
    profile: Option<Arc<ProfileTable>>,
    /// Snapshots, times relative to the view's zero, ascending.
    snapshots: VecDeque<RecruitmentSnapshot>,
    /// Sum and count of the recorded current (pA) over the first [`BASELINE_S`] s.
    holding_sum: (f64, usize),
    /// Holding current, pA, once the first [`BASELINE_S`] s have arrived.
    holding_pa: Option<f64>,
    /// Resting current of the stream's latest predictor, pA.
    resting_pa: Option<f64>,
    /// State of a scene sent to the stream's predictor.
    scene_state: Option<super::app::ModelState>,
    /// What happened to the last scene sent (applied, failed).
    scene_note: Option<String>,
}

/// Most events taken per poll, so a flood cannot starve the screen.
const MAX_EVENTS_PER_POLL: usize = 4096;

impl LiveSource {
    /// A source over `events`; `name` is shown in the title (the port).
    pub fn new(
        name: impl Into<String>,
        events: Receiver<LiveEvent>,
        rig: RigSettings,
        photodiode: Option<PhotodiodeCalibration>,
    ) -> Self {
        LiveSource {
            name: name.into(),
            events,
            rig,
            photodiode,
            window_s: 60.0,
            origin_s: None,
            mean: None,
            lo: None,
            hi: None,
            sweep: None,
            stats: Vec::new(),
            ended: None,
            waiting: None,
            record_tx: None,
            recording: None,
            record_note: None,
            events_taken: 0,
            profile: None,
            snapshots: VecDeque::new(),
            holding_sum: (0.0, 0),
            holding_pa: None,
            resting_pa: None,
            scene_state: None,
            scene_note: None,
        }
    }

    /// Lets the view start and stop recording: requests go to `tx` (the session).
    pub fn with_recording(mut self, tx: Sender<RecordRequest>) -> Self {
        self.record_tx = Some(tx);
        self
    }

    /// The file being recorded, as the session last reported.
    pub fn recording(&self) -> Option<&str> {
        self.recording.as_deref()
    }

    /// How the stream ended, once it has.
    pub fn ended(&self) -> Option<&StreamEnd> {
        self.ended.as_ref()
    }

    /// Takes the recorded current (pA, starting at view time `t_s`) into the holding
    /// current until [`BASELINE_S`] s of it have arrived.
    fn take_holding(&mut self, t_s: f64, dt_s: f64, current_pa: &[f64]) {
        if self.holding_pa.is_some() || dt_s.is_nan() || dt_s <= 0.0 {
            return;
        }
        for (i, v) in current_pa.iter().enumerate() {
            // Half a sample of slack: stream times are differences of large clock values.
            if t_s + (i as f64 + 0.5) * dt_s >= BASELINE_S {
                let (sum, n) = self.holding_sum;
                self.holding_pa = (n > 0).then(|| sum / n as f64);
                return;
            }
            if v.is_finite() {
                self.holding_sum.0 += v;
                self.holding_sum.1 += 1;
            }
        }
    }

    fn rel(&mut self, t_s: f64) -> f64 {
        let o = *self.origin_s.get_or_insert(t_s);
        t_s - o
    }

    fn take(&mut self, ev: LiveEvent, sweep: &mut SweepData) {
        self.events_taken += 1;
        match ev {
            LiveEvent::Samples {
                kind,
                t0_s,
                dt_s,
                values,
            } => {
                let t = self.rel(t0_s);
                let (slot, label, scale) = match kind {
                    TraceKind::Command => (
                        &mut sweep.command_um,
                        "command",
                        1.0 / self.rig.volts_per_um,
                    ),
                    TraceKind::Photodiode => {
                        if let Some(pd) = &self.photodiode {
                            let depth = pd.depths_um(&values);
                            append(&mut sweep.photodiode_um, "photodiode", t, dt_s, &depth);
                        }
                        return;
                    }
                    TraceKind::Current => (&mut sweep.current_pa, "recorded", 1e12),
                    _ => return,
                };
                let scaled: Vec<f64> = values.iter().map(|v| v * scale).collect();
                append(slot, label, t, dt_s, &scaled);
                if kind == TraceKind::Current {
                    self.take_holding(t, dt_s, &scaled);
                }
            }
            LiveEvent::Prediction {
                t0_s,
                dt_s,
                mean_pa,
                sd_pa,
                resting_pa,
            } => {
                if resting_pa.is_some() {
                    self.resting_pa = resting_pa;
                }
                let t = self.rel(t0_s);
                let sd = if sd_pa.len() == mean_pa.len() {
                    sd_pa
                } else {
                    vec![0.0; mean_pa.len()]
                };
                let lo: Vec<f64> = mean_pa.iter().zip(&sd).map(|(m, s)| m - s).collect();
                let hi: Vec<f64> = mean_pa.iter().zip(&sd).map(|(m, s)| m + s).collect();
                append(&mut self.mean, "predicted", t, dt_s, &mean_pa);
                append(&mut self.lo, "-sd", t, dt_s, &lo);
                append(&mut self.hi, "+sd", t, dt_s, &hi);
            }
            LiveEvent::SweepStart { sweep: n, .. } => self.sweep = Some(n),
            LiveEvent::Stats(s) => self.stats = s,
            LiveEvent::Profile(table) => self.profile = Some(table),
            LiveEvent::Snapshot(mut snap) => {
                if !(snap.t_s.is_finite() && snap.depth_um.is_finite()) {
                    return;
                }
                snap.t_s = self.rel(snap.t_s);
                // Keep the history ascending: a snapshot from before the last one (a
                // restarted clock) replaces the history.
                if self.snapshots.back().is_some_and(|b| b.t_s > snap.t_s) {
                    self.snapshots.clear();
                }
                if self.snapshots.len() >= MAX_SNAPSHOTS {
                    self.snapshots.pop_front();
                }
                self.snapshots.push_back(snap);
            }
            LiveEvent::Ended(end) => {
                self.ended = Some(end);
                self.waiting = None;
            }
            LiveEvent::Link(waiting) => self.waiting = waiting,
            LiveEvent::Recording { file, note } => {
                self.recording = file;
                self.record_note = Some(note);
            }
            LiveEvent::SceneProgress { stage, fraction } => {
                self.scene_state = Some(super::app::ModelState::Computing(Some(
                    super::model::ModelProgress { stage, fraction },
                )));
            }
            LiveEvent::SceneApplied { what, from_t_s } => {
                self.scene_state = None;
                let at = if from_t_s.is_finite() {
                    format!(" from t {:.4} s", self.rel(from_t_s))
                } else {
                    String::new()
                };
                self.scene_note = Some(format!("predictor: scene applied{at} ({what})"));
            }
            LiveEvent::SceneFailed(why) => {
                self.scene_state = Some(super::app::ModelState::Failed(why.clone()));
                self.scene_note = Some(format!("scene not applied: {why}"));
            }
        }
    }

    fn trim_all(&mut self, sweep: &mut SweepData) {
        let w = self.window_s;
        for t in [
            &mut sweep.command_um,
            &mut sweep.photodiode_um,
            &mut sweep.current_pa,
            &mut self.mean,
            &mut self.lo,
            &mut self.hi,
        ]
        .into_iter()
        .flatten()
        {
            trim(t, w);
        }
        let newest = self.snapshots.back().map_or(0.0, |s| s.t_s);
        while self.snapshots.front().is_some_and(|s| s.t_s < newest - w) {
            self.snapshots.pop_front();
        }
    }

    /// The snapshot nearest to view time `t_s` (None before the first one).
    pub fn snapshot_at(&self, t_s: f64) -> Option<&RecruitmentSnapshot> {
        let s = &self.snapshots;
        let i = s.partition_point(|x| x.t_s < t_s);
        let i = match i {
            0 => 0,
            i if i >= s.len() => s.len().checked_sub(1)?,
            i if s[i].t_s - t_s < t_s - s[i - 1].t_s => i,
            i => i - 1,
        };
        s.get(i)
    }

    /// Snapshots held (bounded by [`MAX_SNAPSHOTS`] and the window).
    pub fn snapshot_count(&self) -> usize {
        self.snapshots.len()
    }

    /// Samples held in the prediction's traces (mean, −SD, +SD): bounded by
    /// [`history_samples`] (twice it between trims).
    pub fn prediction_samples_held(&self) -> usize {
        [&self.mean, &self.lo, &self.hi]
            .into_iter()
            .flatten()
            .map(|t| t.pyramid.len())
            .sum()
    }
}

impl SweepSource for LiveSource {
    fn kind(&self) -> ViewKind {
        ViewKind::Live
    }

    fn name(&self) -> String {
        self.name.clone()
    }

    fn series_count(&self) -> usize {
        1
    }

    fn series_label(&self, _series: usize) -> String {
        "stream".into()
    }

    fn sweep_count(&self, _series: usize) -> usize {
        1
    }

    fn load(&mut self, _series: usize, _sweep: usize) -> SweepData {
        SweepData {
            label: "live".into(),
            ..Default::default()
        }
    }

    fn poll(&mut self, sweep: &mut SweepData) -> bool {
        let mut changed = false;
        for _ in 0..MAX_EVENTS_PER_POLL {
            match self.events.try_recv() {
                Ok(ev) => {
                    self.take(ev, sweep);
                    changed = true;
                }
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => {
                    if self.ended.is_none() {
                        self.ended = Some(StreamEnd::Stopped);
                        changed = true;
                    }
                    self.recording = None;
                    break;
                }
            }
        }
        if changed {
            self.trim_all(sweep);
            sweep.label = self
                .sweep
                .map(|s| format!("device sweep {}", s + 1))
                .unwrap_or_else(|| "live".into());
            if self.photodiode.is_none() {
                sweep.note = Some("photodiode uncalibrated, not shown".into());
            }
        }
        changed
    }

    fn stats_line(&self) -> Option<String> {
        let mut parts: Vec<String> = self.stats.iter().map(|(k, v)| format!("{k} {v}")).collect();
        if let Some(n) = &self.scene_note {
            parts.insert(0, n.clone());
        }
        if let Some(n) = &self.record_note {
            parts.insert(0, n.clone());
        }
        if let Some(e) = &self.ended {
            parts.insert(0, e.status());
        }
        if let Some(why) = &self.waiting {
            parts.insert(0, format!("waiting for the board: {why}"));
        }
        if parts.is_empty() {
            parts.push(format!(
                "waiting for the stream ({} events)",
                self.events_taken
            ));
        }
        Some(parts.join(" · "))
    }

    fn stream_prediction(&self) -> Option<[&TraceData; 3]> {
        Some([self.mean.as_ref()?, self.lo.as_ref()?, self.hi.as_ref()?])
    }

    fn toggle_recording(&mut self) -> Option<String> {
        let Some(tx) = &self.record_tx else {
            return Some("this view cannot record".into());
        };
        if self.ended.is_some() && self.recording.is_none() {
            return Some("the stream has ended: nothing to record".into());
        }
        if tx.send(RecordRequest::Toggle).is_err() {
            return Some("the live session has closed".into());
        }
        None
    }

    fn live_state(&self, frozen: bool) -> Option<String> {
        if let Some(end) = &self.ended {
            return Some(end.header());
        }
        if self.waiting.is_some() {
            return Some(match &self.recording {
                Some(file) => format!("● REC {file} │ ⌛ waiting for the board"),
                None => "⌛ waiting for the board".to_string(),
            });
        }
        let view = if frozen {
            if self.recording.is_some() {
                "❚❚ frozen (recording continues)"
            } else {
                "❚❚ frozen (stream continues)"
            }
        } else {
            "● following"
        };
        Some(match &self.recording {
            Some(file) => format!("● REC {file} │ {view}"),
            None => view.to_string(),
        })
    }

    fn stream_profile(&self) -> Option<&ProfileTable> {
        self.profile.as_deref()
    }

    fn stream_snapshot(&self, t_s: f64) -> Option<&RecruitmentSnapshot> {
        self.snapshot_at(t_s)
    }

    fn stream_baseline(&self) -> Option<super::app::Baseline> {
        Some(super::app::Baseline {
            resting_pa: self.resting_pa?,
            holding_pa: self.holding_pa?,
        })
    }

    fn stream_scene_state(&self) -> Option<super::app::ModelState> {
        self.scene_state.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Held samples of every trace the view keeps.
    fn held(src: &LiveSource, sweep: &SweepData) -> Vec<usize> {
        [&sweep.command_um, &sweep.current_pa]
            .into_iter()
            .flatten()
            .map(|t| t.pyramid.len())
            .chain([src.prediction_samples_held()])
            .collect()
    }

    /// Ten minutes of a 10 kHz stream (command, current, prediction in 100-sample
    /// blocks) with a 5 s window: what the view holds stays within twice the window
    /// however long the stream runs, and the newest samples are the ones kept.
    #[test]
    fn history_stays_bounded_over_a_long_stream() {
        let (tx, rx) = std::sync::mpsc::sync_channel(8192);
        let mut src = LiveSource::new("test", rx, RigSettings::default(), None);
        src.window_s = 5.0;
        let mut sweep = SweepData::default();
        let (dt, block) = (1e-4, 100usize);
        let keep = history_samples(5.0, dt);
        assert_eq!(keep, 50_000);
        let mut most = vec![0usize; 3];
        let blocks = 600 * 100; // 600 s
        for k in 0..blocks {
            let t0 = k as f64 * block as f64 * dt;
            let ramp: Vec<f64> = (0..block).map(|i| (k * block + i) as f64).collect();
            for kind in [TraceKind::Command, TraceKind::Current] {
                tx.send(LiveEvent::Samples {
                    kind,
                    t0_s: t0,
                    dt_s: dt,
                    values: ramp.clone(),
                })
                .unwrap();
            }
            tx.send(LiveEvent::Prediction {
                t0_s: t0,
                dt_s: dt,
                mean_pa: ramp.clone(),
                sd_pa: vec![1.0; block],
                resting_pa: None,
            })
            .unwrap();
            if k % 20 == 19 {
                src.poll(&mut sweep);
                for (m, h) in most.iter_mut().zip(held(&src, &sweep)) {
                    *m = (*m).max(h);
                }
            }
        }
        src.poll(&mut sweep);
        // Two traces and the prediction's three: each within twice the history plus
        // one poll's worth of blocks.
        let slack = 20 * block;
        assert!(most[0] <= 2 * keep + slack, "{most:?}");
        assert!(most[1] <= 2 * keep + slack, "{most:?}");
        assert!(most[2] <= 3 * (2 * keep + slack), "{most:?}");
        // The newest sample is the last one sent, at its time.
        let cmd = sweep.command_um.as_ref().unwrap();
        let last = (blocks * block - 1) as f64;
        let v = *cmd.pyramid.samples().last().unwrap();
        assert!((v - last / RigSettings::default().volts_per_um).abs() < 1e-6);
        assert!((cmd.end_s() - blocks as f64 * block as f64 * dt).abs() < 1e-6);
    }

    #[test]
    fn history_is_capped_at_high_rates() {
        assert_eq!(history_samples(60.0, 1e-4), 600_000);
        assert_eq!(history_samples(60.0, 1e-7), MAX_HISTORY_SAMPLES);
        assert_eq!(history_samples(60.0, 0.0), MAX_HISTORY_SAMPLES);
        assert_eq!(history_samples(1e-9, 1.0), 1);
    }
}
