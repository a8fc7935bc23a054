//! A live session: what happens to the blocks the serial reader publishes.
//!
//! Over 800 lines only with its unit tests (about 650 lines of code).
//!
//! [`LiveSession`] takes each [`LiveMessage`] in order: it passes sample blocks through a
//! pluggable [`BlockStage`] (the prediction, in `wormtouch live`) and measures the lag from
//! the read that completed a block to the stage's result; it writes every channel to a
//! [`SessionRecorder`] (the MCAP session writer) and flushes it at least every
//! [`LiveOptions::flush_every`], so that a killed process loses at most that much; and it
//! closes the recording when the stream ends, however it ends. It knows nothing of the
//! prediction or of MCAP: both come in through the traits, which keeps `sources` free of
//! later stages.

use std::time::{Duration, Instant};

mod mcap;
pub mod resident;
pub use mcap::McapRecorder;

use serde::Serialize;

use super::TraceKind;
pub use super::mcap_session::GapMark;
use super::serial::{LiveMessage, ReaderEnd, ReaderStats, SampleBlock, packet::marker_code};

/// An error of a stage or a recorder, with what it concerns.
#[derive(Debug, thiserror::Error)]
#[error("{what}: {source}")]
pub struct LiveError {
    /// What failed (e.g. `recording OUT.mcap`, `prediction`).
    pub what: String,
    /// The cause.
    #[source]
    pub source: Box<dyn std::error::Error + Send + Sync>,
}

/// Work done on each block as it arrives (the prediction). The lag is measured up to the
/// return of [`BlockStage::process`].
pub trait BlockStage {
    /// Processes one block (blocks come in stream order; gaps are visible in `seq`/`t0_ns`).
    fn process(&mut self, block: &SampleBlock) -> Result<(), LiveError>;

    /// Takes one block that arrived at `arrived`. A synchronous stage processes it and
    /// returns its lag; a stage that works on another thread (so that it never holds up
    /// the recording) queues it, returns `None`, and reports the lag later through
    /// [`BlockStage::take_completed`].
    fn submit(
        &mut self,
        block: &std::sync::Arc<SampleBlock>,
        arrived: Instant,
    ) -> Result<Option<Duration>, LiveError> {
        self.process(block)?;
        Ok(Some(arrived.elapsed()))
    }

    /// Lags of the blocks finished since the last call (appended to `lags`), and the
    /// first error, if any. Synchronous stages have nothing to report.
    fn take_completed(&mut self, _lags: &mut Vec<Duration>) -> Option<LiveError> {
        None
    }

    /// Waits until every submitted block is done (the stream ended).
    fn finish(&mut self) {}
}

/// A stage that does nothing (lag of the pipeline itself).
#[derive(Debug, Default)]
pub struct NoStage;

impl BlockStage for NoStage {
    fn process(&mut self, _block: &SampleBlock) -> Result<(), LiveError> {
        Ok(())
    }
}

/// Where a live session is recorded (implemented over the MCAP session writer).
pub trait SessionRecorder {
    /// Writes consecutive samples of one channel: device time of the first, interval, SI
    /// values.
    fn write_block(
        &mut self,
        kind: TraceKind,
        t0_ns: u64,
        dt_ns: u64,
        values: &[f64],
    ) -> Result<(), LiveError>;
    /// Marks the start of sweep `sweep` (from 0) at device time `t_ns`.
    fn mark_sweep(&mut self, t_ns: u64, sweep: u32) -> Result<(), LiveError>;
    /// Records samples missing from the stream (lost on the line or dropped): the
    /// recording's traces carry on after them.
    fn mark_gap(&mut self, gap: &GapMark) -> Result<(), LiveError>;
    /// Makes everything written so far durable (chunk closed, file flushed).
    fn flush(&mut self) -> Result<(), LiveError>;
    /// Closes the recording properly (summary, index). Called once, at the end.
    fn finish(&mut self) -> Result<(), LiveError>;
}

impl<R: SessionRecorder + ?Sized> SessionRecorder for &mut R {
    fn write_block(
        &mut self,
        kind: TraceKind,
        t0_ns: u64,
        dt_ns: u64,
        values: &[f64],
    ) -> Result<(), LiveError> {
        (**self).write_block(kind, t0_ns, dt_ns, values)
    }
    fn mark_sweep(&mut self, t_ns: u64, sweep: u32) -> Result<(), LiveError> {
        (**self).mark_sweep(t_ns, sweep)
    }
    fn mark_gap(&mut self, gap: &GapMark) -> Result<(), LiveError> {
        (**self).mark_gap(gap)
    }
    fn flush(&mut self) -> Result<(), LiveError> {
        (**self).flush()
    }
    fn finish(&mut self) -> Result<(), LiveError> {
        (**self).finish()
    }
}

/// Settings of a live session.
#[derive(Debug, Clone)]
pub struct LiveOptions {
    /// Longest time between recorder flushes (what a SIGKILL can lose, plus the reader's
    /// own latency).
    pub flush_every: Duration,
}

impl Default for LiveOptions {
    fn default() -> Self {
        LiveOptions {
            flush_every: Duration::from_millis(500),
        }
    }
}

/// Percentiles of the lag, from a log-spaced histogram (bounded memory, 2 % resolution).
#[derive(Debug, Clone)]
pub struct LagHistogram {
    counts: Vec<u64>,
    total: u64,
    max: Duration,
}

/// Bins per factor of ten.
const LAG_BINS_PER_DECADE: f64 = 115.0;
/// Smallest lag resolved, s (smaller ones fall in the first bin).
const LAG_MIN_S: f64 = 1e-6;
/// Decades covered above `LAG_MIN_S`.
const LAG_DECADES: f64 = 8.0;

impl Default for LagHistogram {
    fn default() -> Self {
        LagHistogram {
            counts: vec![0; (LAG_BINS_PER_DECADE * LAG_DECADES) as usize + 1],
            total: 0,
            max: Duration::ZERO,
        }
    }
}

impl LagHistogram {
    /// Adds one lag.
    pub fn record(&mut self, lag: Duration) {
        let s = lag.as_secs_f64().max(LAG_MIN_S);
        let bin = ((s / LAG_MIN_S).log10() * LAG_BINS_PER_DECADE).ceil() as usize;
        let last = self.counts.len() - 1;
        self.counts[bin.min(last)] += 1;
        self.total += 1;
        self.max = self.max.max(lag);
    }

    /// The `q` quantile (0..=1), s: the upper edge of the bin holding it (at most 2 % high),
    /// never above the maximum seen. `None` before any lag.
    pub fn quantile_s(&self, q: f64) -> Option<f64> {
        if self.total == 0 {
            return None;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.total as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (bin, &count) in self.counts.iter().enumerate() {
            seen += count;
            if seen >= rank {
                let edge = LAG_MIN_S * 10f64.powf(bin as f64 / LAG_BINS_PER_DECADE);
                return Some(edge.min(self.max.as_secs_f64()));
            }
        }
        Some(self.max.as_secs_f64())
    }

    /// The summary reported by `live --json`.
    pub fn summary(&self) -> LagSummary {
        let ms = |q: f64| self.quantile_s(q).map(|s| s * 1e3);
        LagSummary {
            blocks: self.total,
            p50_ms: ms(0.5),
            p99_ms: ms(0.99),
            max_ms: (self.total > 0).then_some(self.max.as_secs_f64() * 1e3),
        }
    }
}

/// Lag from the read that completed a block to the stage's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LagSummary {
    /// Blocks measured.
    pub blocks: u64,
    /// Median, ms.
    pub p50_ms: Option<f64>,
    /// 99th percentile, ms.
    pub p99_ms: Option<f64>,
    /// Largest, ms.
    pub max_ms: Option<f64>,
}

/// What a live session did.
#[derive(Debug, Clone, Serialize)]
pub struct LiveReport {
    /// Why the stream ended (`None` while it runs).
    pub end: Option<ReaderEnd>,
    /// The reader's counters (frames, samples, crc_errors, gaps, resyncs, dropped_samples…).
    #[serde(flatten)]
    pub stats: ReaderStats,
    /// Prediction lag.
    pub lag: LagSummary,
    /// Sample blocks written to the recording.
    pub recorded_blocks: u64,
    /// Samples per channel written to the recording.
    pub recorded_samples: u64,
    /// Sweeps marked in the recording.
    pub recorded_sweeps: u64,
    /// Gaps marked in the recording (stretches of samples lost or dropped).
    pub recorded_gaps: u64,
    /// Samples per channel in those gaps: with `recorded_samples`, every sample of the
    /// device clock the recording spans.
    pub recorded_gap_samples: u64,
    /// Recordings started (the one given at launch, and each started from the view).
    pub recordings: u64,
    /// Recorder flushes.
    pub flushes: u64,
    /// Whether the recording was closed properly.
    pub recording_closed: bool,
    /// The first recorder error, if any (recording stops, the session goes on).
    pub recording_error: Option<String>,
    /// The first stage error, if any (the stage is skipped from then on).
    pub stage_error: Option<String>,
    /// Blocks not passed to the stage because the session was stopping (they are still
    /// recorded): the backlog a slow prediction left when the stop came.
    pub unpredicted_blocks: u64,
    /// Device name from its device-info packets.
    pub device: Option<String>,
    /// Device time of the first and last sample seen, ns.
    pub device_time_ns: Option<(u64, u64)>,
    /// `streaming`, or `waiting for the board` while it is gone or silent.
    pub status: LinkStatus,
    /// Times the board went away or fell silent and was waited for.
    pub outages: u64,
    /// Times the port was reopened after it vanished.
    pub reconnects: u64,
    /// Seconds spent waiting for the board, in all.
    pub waited_s: f64,
    /// The outages, oldest first (the first [`MAX_OUTAGES_LISTED`]).
    pub outage_log: Vec<Outage>,
}

/// Whether the board is streaming.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum LinkStatus {
    /// Blocks are coming.
    #[serde(rename = "streaming")]
    Streaming,
    /// The port vanished or nothing came for a while: the session is open, waiting.
    #[serde(rename = "waiting for the board")]
    Waiting,
}

/// Most outages listed in [`LiveReport::outage_log`] (all are counted).
pub const MAX_OUTAGES_LISTED: usize = 100;

/// One stretch without the board.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Outage {
    /// What happened (`serial port lost: …`, `no data for 1.0 s`).
    pub why: String,
    /// Seconds into the session it began (the host's clock).
    pub at_s: f64,
    /// How long it lasted, s (`None` while it lasts, or when the session ended in it).
    pub lasted_s: Option<f64>,
    /// The port reopened, when it was.
    pub reopened: Option<String>,
}

/// The consumer side of a live session.
pub struct LiveSession<'a> {
    stage: &'a mut dyn BlockStage,
    recorder: Option<Box<dyn SessionRecorder + 'a>>,
    /// Device time of the next sample the stream owes, ns, and the interval: a block that
    /// starts later leaves a gap.
    next_sample: Option<(u64, u64)>,
    /// Whether the current recording holds a block yet (gaps are marked from then on).
    recording_started: bool,
    /// The last sweep start seen (device time, sweep), written first into a recording
    /// started mid-sweep.
    last_sweep: Option<(u64, u32)>,
    options: LiveOptions,
    lag: LagHistogram,
    started: Instant,
    last_flush: Instant,
    dirty: bool,
    draining: bool,
    report: LiveReport,
}

impl<'a> LiveSession<'a> {
    /// A session passing blocks through `stage` and, when given, recording them.
    pub fn new(
        stage: &'a mut dyn BlockStage,
        recorder: Option<&'a mut dyn SessionRecorder>,
        options: LiveOptions,
    ) -> LiveSession<'a> {
        let recordings = u64::from(recorder.is_some());
        LiveSession {
            stage,
            recorder: recorder.map(|r| Box::new(r) as Box<dyn SessionRecorder + 'a>),
            next_sample: None,
            recording_started: false,
            last_sweep: None,
            options,
            lag: LagHistogram::default(),
            started: Instant::now(),
            last_flush: Instant::now(),
            dirty: false,
            draining: false,
            report: LiveReport {
                end: None,
                stats: ReaderStats::default(),
                lag: LagHistogram::default().summary(),
                recorded_blocks: 0,
                recorded_samples: 0,
                recorded_sweeps: 0,
                recorded_gaps: 0,
                recorded_gap_samples: 0,
                recordings,
                flushes: 0,
                recording_closed: false,
                recording_error: None,
                stage_error: None,
                unpredicted_blocks: 0,
                device: None,
                device_time_ns: None,
                status: LinkStatus::Streaming,
                outages: 0,
                reconnects: 0,
                waited_s: 0.0,
                outage_log: Vec::new(),
            },
        }
    }

    /// The report so far.
    pub fn report(&self) -> LiveReport {
        let mut r = self.report.clone();
        r.lag = self.lag.summary();
        r
    }

    /// From now on, record the remaining blocks without passing them to the stage, so a
    /// stop is not held up by a prediction backlog.
    pub fn drain(&mut self) {
        self.draining = true;
    }

    /// Whether the stream has ended.
    pub fn ended(&self) -> bool {
        self.report.end.is_some()
    }

    /// Handles one message from the reader. After [`LiveMessage::Ended`] the recording is
    /// closed.
    pub fn handle(&mut self, msg: LiveMessage) {
        match msg {
            LiveMessage::Block { block, arrived } => {
                if self.draining {
                    self.report.unpredicted_blocks += 1;
                } else {
                    if self.report.stage_error.is_none() {
                        match self.stage.submit(&block, arrived) {
                            Ok(Some(lag)) => self.lag.record(lag),
                            Ok(None) => {}
                            Err(e) => self.report.stage_error = Some(e.to_string()),
                        }
                    } else {
                        self.lag.record(arrived.elapsed());
                    }
                }
                let end = block.t0_ns + block.len() as u64 * block.dt_ns;
                let first = self.report.device_time_ns.map_or(block.t0_ns, |(a, _)| a);
                self.report.device_time_ns = Some((first, end));
                if self.recording_started {
                    self.mark_gap_until(block.t0_ns, block.dt_ns);
                }
                self.next_sample = Some((end, block.dt_ns.max(1)));
                self.record(|r| {
                    for ch in &block.channels {
                        r.write_block(ch.kind, block.t0_ns, block.dt_ns, &ch.values)?;
                    }
                    Ok(())
                });
                if self.is_recording() {
                    self.recording_started = true;
                    self.report.recorded_blocks += 1;
                    self.report.recorded_samples += block.len() as u64;
                }
            }
            LiveMessage::Marker(m) => {
                if m.code == marker_code::SWEEP_START {
                    self.last_sweep = Some((m.t_ns, u32::from(m.sweep)));
                    // The sweep's first sample is due at the marker's time: a recording
                    // that holds nothing yet starts there, so samples lost from there on
                    // are its gap (samples lost later show in the next block's time).
                    let dt = self.next_sample.map_or(0, |(_, dt)| dt);
                    let due = self.next_sample.map_or(m.t_ns, |(t, _)| t);
                    if !self.recording_started && self.is_recording() {
                        self.recording_started = true;
                        self.next_sample = Some((due.max(m.t_ns), dt));
                    } else if self.next_sample.is_none() {
                        self.next_sample = Some((m.t_ns, 0));
                    }
                    self.record(|r| r.mark_sweep(m.t_ns, u32::from(m.sweep)));
                    if self.is_recording() {
                        self.report.recorded_sweeps += 1;
                    }
                }
            }
            LiveMessage::DeviceInfo(d) => self.report.device = Some(d.name),
            LiveMessage::Stats(s) => self.report.stats = s,
            LiveMessage::Waiting { why } => {
                // A silence that turns into a lost port is one outage.
                if self.report.status == LinkStatus::Streaming {
                    self.report.outages += 1;
                    if self.report.outage_log.len() < MAX_OUTAGES_LISTED {
                        self.report.outage_log.push(Outage {
                            why,
                            at_s: self.started.elapsed().as_secs_f64(),
                            lasted_s: None,
                            reopened: None,
                        });
                    }
                } else if let Some(last) = self.report.outage_log.last_mut()
                    && last.lasted_s.is_none()
                {
                    last.why = why;
                }
                self.report.status = LinkStatus::Waiting;
                // What was written before the break is made durable now.
                if self.dirty {
                    self.flush();
                }
            }
            LiveMessage::Back { after, reopened } => {
                self.report.status = LinkStatus::Streaming;
                self.report.waited_s += after.as_secs_f64();
                if reopened.is_some() {
                    self.report.reconnects += 1;
                }
                if self.report.outages as usize <= MAX_OUTAGES_LISTED
                    && let Some(last) = self.report.outage_log.last_mut()
                    && last.lasted_s.is_none()
                {
                    last.lasted_s = Some(after.as_secs_f64());
                    last.reopened = reopened;
                }
            }
            LiveMessage::Ended { end, stats } => {
                self.report.stats = stats;
                if let ReaderEnd::Finished { device_time_ns, .. } = &end
                    && self.recording_started
                {
                    // Lost after the last sample received, up to the board's end.
                    self.mark_gap_until(*device_time_ns, 0);
                }
                self.report.end = Some(end);
                self.finish();
                self.stage.finish();
            }
        }
        self.collect();
        self.tick();
    }

    /// Records the lags (and the first error) of blocks a threaded stage finished.
    fn collect(&mut self) {
        let mut lags = Vec::new();
        if let Some(e) = self.stage.take_completed(&mut lags)
            && self.report.stage_error.is_none()
        {
            self.report.stage_error = Some(e.to_string());
        }
        for l in lags {
            self.lag.record(l);
        }
    }

    /// Waits for the stage to finish what it was given and records its lags (for a
    /// consumer whose channel closed without [`LiveMessage::Ended`]).
    pub fn finish_stage(&mut self) {
        self.stage.finish();
        self.collect();
    }

    /// Flushes the recorder when `flush_every` has passed since the last flush; call it
    /// also when no message came for a while.
    pub fn tick(&mut self) {
        if self.dirty && self.last_flush.elapsed() >= self.options.flush_every {
            self.flush();
        }
    }

    fn flush(&mut self) {
        self.last_flush = Instant::now();
        self.dirty = false;
        self.record(|r| r.flush());
        self.report.flushes += 1;
    }

    /// Closes the recording (idempotent). Called on `Ended`; call it yourself when the
    /// channel closed without one.
    pub fn finish(&mut self) {
        if let Some(mut r) = self.recorder.take() {
            match r.finish() {
                Ok(()) => self.report.recording_closed = true,
                Err(e) => {
                    self.report.recording_error.get_or_insert(e.to_string());
                }
            }
        }
        self.recording_started = false;
    }

    /// Whether a recording is open (and has not failed).
    pub fn is_recording(&self) -> bool {
        self.recorder.is_some() && self.report.recording_error.is_none()
    }

    /// Starts recording into `recorder` from the next message on, closing the recording
    /// open now first. A recording started mid-sweep begins with that sweep's marker (at
    /// its device time), so its first samples belong to their sweep.
    pub fn start_recording(&mut self, recorder: Box<dyn SessionRecorder + 'a>) {
        self.finish();
        self.recorder = Some(recorder);
        self.recording_started = false;
        self.report.recording_closed = false;
        self.report.recording_error = None;
        self.report.recordings += 1;
        if let Some((t_ns, sweep)) = self.last_sweep {
            self.record(|r| r.mark_sweep(t_ns, sweep));
            if self.is_recording() {
                self.report.recorded_sweeps += 1;
            }
        }
    }

    /// Stops the recording open now, closing its file properly; returns the first error
    /// of that recording, if any.
    pub fn stop_recording(&mut self) -> Option<String> {
        self.finish();
        self.report.recording_error.clone()
    }

    /// Marks the samples from the one the stream owes up to device time `t_ns` as a gap
    /// of the recording.
    /// `dt_hint` is the interval when none is known yet (the stream's first block).
    fn mark_gap_until(&mut self, t_ns: u64, dt_hint: u64) {
        let Some((next, dt)) = self.next_sample else {
            return;
        };
        let dt = if dt == 0 { dt_hint } else { dt };
        if dt == 0 || t_ns <= next {
            return;
        }
        let samples = (t_ns - next + dt / 2) / dt;
        if samples == 0 {
            return;
        }
        let gap = GapMark {
            start_ns: next,
            dt_ns: dt,
            samples,
        };
        self.record(|r| r.mark_gap(&gap));
        if self.is_recording() {
            self.report.recorded_gaps += 1;
            self.report.recorded_gap_samples += samples;
        }
    }

    fn record(&mut self, f: impl FnOnce(&mut dyn SessionRecorder) -> Result<(), LiveError>) {
        if self.report.recording_error.is_some() {
            return;
        }
        if let Some(r) = self.recorder.as_deref_mut() {
            match f(r) {
                Ok(()) => self.dirty = true,
                Err(e) => self.report.recording_error = Some(e.to_string()),
            }
        }
    }
}

/// Drives `session` from `rx` on the current (non-async) thread until the stream ends:
/// waits for messages through `runtime`, ticking the session at least every
/// `flush_every / 4` so that an idle stream is still flushed. Returns the final report.
pub fn run_session(
    session: &mut LiveSession<'_>,
    rx: &mut tokio::sync::mpsc::Receiver<LiveMessage>,
    runtime: &tokio::runtime::Handle,
) -> LiveReport {
    run_session_observed(session, rx, runtime, None, &mut |_, _| {})
}

/// [`run_session`], calling `observe` after each message is handled (a live view forwards
/// the message and the session's report from there). Once `stopping` turns true (the
/// reader's stop switch), the backlog is recorded without prediction ([`LiveSession::drain`]).
pub fn run_session_observed(
    session: &mut LiveSession<'_>,
    rx: &mut tokio::sync::mpsc::Receiver<LiveMessage>,
    runtime: &tokio::runtime::Handle,
    stopping: Option<tokio::sync::watch::Receiver<bool>>,
    observe: &mut dyn FnMut(&LiveMessage, &mut LiveSession<'_>),
) -> LiveReport {
    let tick = (session.options.flush_every / 4).max(Duration::from_millis(5));
    while !session.ended() {
        if !session.draining && stopping.as_ref().is_some_and(|s| *s.borrow()) {
            session.drain();
        }
        let next = runtime.block_on(async { tokio::time::timeout(tick, rx.recv()).await });
        match next {
            Ok(Some(msg)) => {
                let copy = msg.clone();
                session.handle(msg);
                observe(&copy, session);
            }
            Ok(None) => {
                session.finish();
                session.finish_stage();
                break;
            }
            Err(_elapsed) => {
                session.collect();
                session.tick();
            }
        }
    }
    session.report()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lag_quantiles_are_within_two_percent() {
        let mut h = LagHistogram::default();
        for ms in 1..=1000u64 {
            h.record(Duration::from_micros(ms * 100));
        }
        let p50 = h.quantile_s(0.5).unwrap();
        let p99 = h.quantile_s(0.99).unwrap();
        assert!((p50 / 0.050 - 1.0).abs() < 0.021, "{p50}");
        assert!((p99 / 0.099 - 1.0).abs() < 0.021, "{p99}");
        assert!((h.quantile_s(1.0).unwrap() - 0.1).abs() < 1e-12);
        assert!(h.quantile_s(1.0).unwrap() <= 0.1);
        assert!(LagHistogram::default().quantile_s(0.5).is_none());
    }
}

#[cfg(test)]
mod session_tests {
    use std::sync::Arc;

    use super::*;
    use crate::sources::serial::{ChannelBlock, MarkerPacket, ReaderEnd, ReaderStats, SampleBlock};

    #[derive(Default)]
    struct Log {
        calls: Vec<String>,
        fail_after: Option<usize>,
    }

    impl SessionRecorder for Log {
        fn write_block(
            &mut self,
            kind: TraceKind,
            t0_ns: u64,
            _dt_ns: u64,
            values: &[f64],
        ) -> Result<(), LiveError> {
            if self.fail_after.is_some_and(|n| self.calls.len() >= n) {
                return Err(LiveError {
                    what: "recording test.mcap".into(),
                    source: "disk full".into(),
                });
            }
            self.calls
                .push(format!("{kind:?}@{t0_ns}x{}", values.len()));
            Ok(())
        }
        fn mark_sweep(&mut self, t_ns: u64, sweep: u32) -> Result<(), LiveError> {
            self.calls.push(format!("sweep{sweep}@{t_ns}"));
            Ok(())
        }
        fn mark_gap(&mut self, gap: &GapMark) -> Result<(), LiveError> {
            self.calls
                .push(format!("gap@{}x{}", gap.start_ns, gap.samples));
            Ok(())
        }
        fn flush(&mut self) -> Result<(), LiveError> {
            self.calls.push("flush".into());
            Ok(())
        }
        fn finish(&mut self) -> Result<(), LiveError> {
            self.calls.push("finish".into());
            Ok(())
        }
    }

    fn block(seq: u32) -> LiveMessage {
        LiveMessage::Block {
            block: Arc::new(SampleBlock {
                seq,
                t0_ns: u64::from(seq) * 1_000,
                dt_ns: 100,
                channels: vec![
                    ChannelBlock {
                        kind: TraceKind::Command,
                        values: vec![0.1; 10],
                    },
                    ChannelBlock {
                        kind: TraceKind::Photodiode,
                        values: vec![0.2; 10],
                    },
                ],
            }),
            arrived: Instant::now(),
        }
    }

    fn ended() -> LiveMessage {
        LiveMessage::Ended {
            end: ReaderEnd::PortLost {
                message: "EIO".into(),
            },
            stats: ReaderStats::default(),
        }
    }

    #[test]
    fn records_every_channel_marks_sweeps_and_closes_on_end() {
        let mut log = Log::default();
        let mut stage = NoStage;
        let mut s = LiveSession::new(&mut stage, Some(&mut log), LiveOptions::default());
        // The sweep starts with its first sample (a marker earlier than the first block
        // would leave the samples between them as a marked gap).
        s.handle(LiveMessage::Marker(MarkerPacket {
            seq: 0,
            t_ns: 1_000,
            code: marker_code::SWEEP_START,
            sweep: 2,
            value: 0,
        }));
        s.handle(block(1));
        s.handle(ended());
        let r = s.report();
        assert!(r.recording_closed);
        assert_eq!(r.recorded_samples, 10);
        assert_eq!(r.recorded_sweeps, 1);
        assert_eq!(r.lag.blocks, 1);
        assert_eq!(r.device_time_ns, Some((1_000, 2_000)));
        drop(s);
        assert_eq!(
            log.calls,
            [
                "sweep2@1000",
                "Command@1000x10",
                "Photodiode@1000x10",
                "finish"
            ]
        );
    }

    #[test]
    fn flushes_when_due_even_without_messages() {
        let mut log = Log::default();
        let mut stage = NoStage;
        let opts = LiveOptions {
            flush_every: Duration::from_millis(20),
        };
        let mut s = LiveSession::new(&mut stage, Some(&mut log), opts);
        s.handle(block(1));
        s.tick();
        std::thread::sleep(Duration::from_millis(30));
        s.tick();
        s.tick(); // nothing new written: no second flush
        s.finish();
        assert_eq!(s.report().flushes, 1);
        drop(s);
        assert_eq!(
            log.calls,
            ["Command@1000x10", "Photodiode@1000x10", "flush", "finish"]
        );
    }

    #[test]
    fn a_recorder_error_stops_recording_not_the_session() {
        let mut log = Log {
            fail_after: Some(3),
            ..Log::default()
        };
        let mut stage = NoStage;
        let mut s = LiveSession::new(&mut stage, Some(&mut log), LiveOptions::default());
        for seq in 1..=4 {
            s.handle(block(seq));
        }
        s.handle(ended());
        let r = s.report();
        assert_eq!(r.lag.blocks, 4);
        assert_eq!(r.recorded_blocks, 1);
        let err = r.recording_error.unwrap_or_default();
        assert!(
            err.contains("test.mcap") && err.contains("disk full"),
            "{err}"
        );
        assert!(r.recording_closed, "finish is still attempted");
    }
}
