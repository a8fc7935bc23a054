//! Load shedding for the live prediction: keep the lag of each block's prediction inside a
//! budget when the machine is busy, by predicting from fewer realizations and, when a
//! batch would still come too late, by leaving it unpredicted (counted) — rather than
//! letting the prediction queue up behind the stream.
//!
//! [`ShedPolicy`] is the decision alone, with no clock and no threads: before each batch
//! the worker tells it how long the batch's oldest block has waited, how many samples and
//! how much device time the batch holds ([`Backlog`]); the policy answers with a
//! [`Plan`]; after a predicted batch it is told how long the prediction took
//! ([`ShedPolicy::measured`]).
//!
//! Two rules, on two time scales:
//! * **Per batch, lateness**: a batch whose expected lag (its oldest block's wait plus
//!   the expected cost of predicting it) exceeds the budget is left unpredicted: the
//!   backlog is dropped from the prediction (never from the recording), so the queue
//!   cannot grow and the next blocks are predicted on time.
//! * **Per window of stream, utilization**: over each [`WINDOW_S`] of stream the policy
//!   sums the wall time spent predicting per second of stream predicted (`u`; above 1
//!   the prediction falls behind). Realizations are stepped independently, so the cost
//!   scales with their number: when `u` is above [`HIGH_UTILIZATION`] the level drops at
//!   once to the most realizations expected to fit; when the level above would run below
//!   [`UP_UTILIZATION`] for [`ShedConfig::calm_s`] of stream, it steps up one level.
//!   A window averages over the protocol's step edges (where channels wake and the cost
//!   peaks) so one edge does not shed.
//!
//! Levels: 0 predicts from every realization, each next one from half as many, down to
//! the floor ([`ShedConfig::floor_realizations`]).

use serde::Serialize;

/// Settings of the shedding.
#[derive(Debug, Clone, PartialEq)]
pub struct ShedConfig {
    /// Longest lag wanted from a block's arrival to its prediction, s.
    pub budget_s: f64,
    /// Fewest realizations predicted from.
    pub floor_realizations: usize,
    /// Stream time (s of device time) the level above must be expected to fit before
    /// stepping up to it.
    pub calm_s: f64,
}

impl Default for ShedConfig {
    fn default() -> Self {
        ShedConfig {
            budget_s: 0.05,
            floor_realizations: 4,
            calm_s: 2.0,
        }
    }
}

/// Stream time over which the utilization is measured, s.
pub const WINDOW_S: f64 = 1.0;
/// Utilization above which the level drops.
pub const HIGH_UTILIZATION: f64 = 0.85;
/// Utilization the level above must be expected to stay under to step up to it.
pub const UP_UTILIZATION: f64 = 0.7;

/// What is queued for the prediction when a batch is taken.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Backlog {
    /// How long the batch's oldest block has waited since it arrived, s.
    pub oldest_wait_s: f64,
    /// Samples in the batch.
    pub samples: usize,
    /// Blocks in the batch.
    pub blocks: usize,
    /// Device time the batch covers, s.
    pub span_s: f64,
}

/// What to do with a batch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Plan {
    /// Predict it from this many realizations.
    Predict {
        /// Realizations to step.
        realizations: usize,
    },
    /// Leave it unpredicted (it is still recorded).
    Skip,
}

/// What the shedding is doing, for the status (`live --json`, the view's status panel).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ShedStatus {
    /// 0: every realization; each level up predicts from half as many.
    pub level: usize,
    /// Realizations predicted from now.
    pub realizations_now: usize,
    /// Whether the last batch was left unpredicted (too late).
    pub skipping: bool,
    /// Utilization over the last window: wall time predicting per second of stream
    /// predicted (above 1 the prediction falls behind).
    pub utilization: Option<f64>,
    /// Realizations of the full prediction.
    pub realizations_full: usize,
    /// Blocks left unpredicted because their prediction would have come too late.
    pub unpredicted_blocks: u64,
    /// Times the level changed.
    pub changes: u64,
    /// Blocks left unpredicted because the prediction's queue was full (filled in by
    /// the threaded stage; 0 from the policy alone).
    pub queue_full_blocks: u64,
    /// The lag budget, ms.
    pub lag_budget_ms: f64,
}

/// The shedding decision (see the module documentation).
#[derive(Debug, Clone)]
pub struct ShedPolicy {
    config: ShedConfig,
    /// Realizations at each level, from all down to the floor.
    ladder: Vec<usize>,
    level: usize,
    /// Wall time per second of stream per realization, from the last window.
    cost_per_realization: Option<f64>,
    /// The window: stream time seen (predicted or not), stream time predicted and the
    /// wall time it took.
    window_span_s: f64,
    window_predicted_s: f64,
    window_busy_s: f64,
    /// Whether the level changed during the window (its utilization then mixes levels).
    window_mixed: bool,
    calm_s: f64,
    status: ShedStatus,
}

impl ShedPolicy {
    /// A policy for a prediction of `full` realizations.
    pub fn new(config: ShedConfig, full: usize) -> ShedPolicy {
        let mut p = ShedPolicy {
            config,
            ladder: Vec::new(),
            level: 0,
            cost_per_realization: None,
            window_span_s: 0.0,
            window_predicted_s: 0.0,
            window_busy_s: 0.0,
            window_mixed: false,
            calm_s: 0.0,
            status: ShedStatus::default(),
        };
        p.set_full(full);
        p
    }

    /// The prediction now has `full` realizations (a new scene): the ladder is rebuilt,
    /// keeping the level (clamped).
    pub fn set_full(&mut self, full: usize) {
        let full = full.max(1);
        if self.ladder.first() == Some(&full) {
            return;
        }
        let floor = self.config.floor_realizations.clamp(1, full);
        let mut ladder = vec![full];
        let mut r = full;
        while r / 2 >= floor && r > floor {
            r /= 2;
            ladder.push(r);
        }
        if ladder.last() != Some(&floor) {
            ladder.push(floor);
        }
        self.ladder = ladder;
        self.level = self.level.min(self.ladder.len() - 1);
        self.status.realizations_full = full;
        self.update_status();
    }

    /// The level now.
    pub fn level(&self) -> usize {
        self.level
    }

    /// The lowest level (the floor's).
    pub fn floor_level(&self) -> usize {
        self.ladder.len() - 1
    }

    /// Realizations at each level.
    pub fn ladder(&self) -> &[usize] {
        &self.ladder
    }

    /// What it is doing.
    pub fn status(&self) -> ShedStatus {
        self.status.clone()
    }

    fn realizations(&self, level: usize) -> usize {
        self.ladder.get(level).copied().unwrap_or(1)
    }

    /// Decides what to do with a batch.
    pub fn plan(&mut self, b: &Backlog) -> Plan {
        let span = b.span_s.max(0.0);
        self.window_span_s += span;
        let cost = self
            .cost_per_realization
            .map_or(0.0, |c| c * self.realizations(self.level) as f64 * span);
        let late = b.oldest_wait_s.max(0.0) + cost > self.config.budget_s;
        if late {
            self.status.unpredicted_blocks += b.blocks as u64;
            self.calm_s = 0.0;
        }
        self.status.skipping = late;
        self.close_window();
        if late {
            Plan::Skip
        } else {
            Plan::Predict {
                realizations: self.realizations(self.level),
            }
        }
    }

    /// A batch covering `span_s` of stream was predicted from `realizations` in
    /// `elapsed_s` of wall time.
    pub fn measured(&mut self, realizations: usize, span_s: f64, elapsed_s: f64) {
        if !(span_s > 0.0 && elapsed_s.is_finite() && elapsed_s >= 0.0) {
            return;
        }
        if realizations != self.realizations(self.level) {
            self.window_mixed = true;
        }
        self.window_predicted_s += span_s;
        self.window_busy_s += elapsed_s;
    }

    /// Ends the window once it holds [`WINDOW_S`] of stream: the level follows the
    /// utilization measured in it.
    fn close_window(&mut self) {
        if self.window_span_s < WINDOW_S {
            return;
        }
        let (predicted, busy) = (self.window_predicted_s, self.window_busy_s);
        let mixed = self.window_mixed;
        self.window_span_s = 0.0;
        self.window_predicted_s = 0.0;
        self.window_busy_s = 0.0;
        self.window_mixed = false;
        if predicted <= 0.0 {
            // Nothing predicted in a whole window: every batch came too late. Cheaper
            // predictions at least shorten the part of the lag that is ours.
            if self.level < self.floor_level() {
                self.set_level(self.level + 1);
            }
            return;
        }
        if mixed {
            return;
        }
        let r_now = self.realizations(self.level) as f64;
        let u = busy / predicted;
        self.status.utilization = Some(u);
        self.cost_per_realization = Some(u / r_now);
        let at = |p: &ShedPolicy, level: usize| u * p.realizations(level) as f64 / r_now;
        if u > HIGH_UTILIZATION {
            let mut level = self.level;
            while level < self.floor_level() && at(self, level) > HIGH_UTILIZATION {
                level += 1;
            }
            self.set_level(level);
        } else if self.level > 0 && at(self, self.level - 1) < UP_UTILIZATION {
            self.calm_s += predicted;
            if self.calm_s >= self.config.calm_s {
                self.set_level(self.level - 1);
            }
        } else {
            self.calm_s = 0.0;
        }
    }

    fn set_level(&mut self, level: usize) {
        if level != self.level {
            self.level = level;
            self.status.changes += 1;
        }
        self.calm_s = 0.0;
        self.update_status();
    }

    fn update_status(&mut self) {
        self.status.level = self.level;
        self.status.realizations_now = self.realizations(self.level);
        self.status.lag_budget_ms = self.config.budget_s * 1e3;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ladder_halves_down_to_the_floor() {
        let p = ShedPolicy::new(ShedConfig::default(), 64);
        assert_eq!(p.ladder(), [64, 32, 16, 8, 4]);
        assert_eq!(p.floor_level(), 4);
        let p = ShedPolicy::new(ShedConfig::default(), 24);
        assert_eq!(p.ladder(), [24, 12, 6, 4]);
        let p = ShedPolicy::new(ShedConfig::default(), 2);
        assert_eq!(p.ladder(), [2]);
    }

    /// One 10 ms step of a simulated stream.
    #[derive(Debug, Clone, Copy)]
    struct Step {
        t: f64,
        queued: usize,
        level: usize,
        /// Worst lag of the batches finished in the step, s.
        worst_lag: f64,
    }

    /// A simulated stream: a 100-sample block every 10 ms; a fake stage whose prediction
    /// costs `cost(t)` s per sample per realization takes everything queued as one batch
    /// whenever it is free. Returns one [`Step`] per 10 ms.
    fn simulate(policy: &mut ShedPolicy, seconds: f64, cost: impl Fn(f64) -> f64) -> Vec<Step> {
        let dt = 0.01;
        let mut queue: std::collections::VecDeque<f64> = Default::default();
        let mut free_at = 0.0f64;
        let mut out = Vec::new();
        let steps = (seconds / dt).round() as usize;
        for k in 0..steps {
            let t = k as f64 * dt;
            queue.push_back(t);
            let mut worst_lag = 0.0f64;
            while free_at < t + dt {
                let start = free_at.max(t);
                let batch: Vec<f64> = queue.drain(..).collect();
                if batch.is_empty() {
                    break;
                }
                let b = Backlog {
                    oldest_wait_s: start - batch[0],
                    samples: batch.len() * 100,
                    blocks: batch.len(),
                    span_s: batch.len() as f64 * dt,
                };
                let took = match policy.plan(&b) {
                    Plan::Predict { realizations } => {
                        let took = cost(start) * realizations as f64 * b.samples as f64;
                        policy.measured(realizations, b.span_s, took);
                        worst_lag = worst_lag.max(start + took - batch[0]);
                        took
                    }
                    Plan::Skip => 1e-5,
                };
                free_at = start + took;
            }
            out.push(Step {
                t,
                queued: queue.len(),
                level: policy.level(),
                worst_lag,
            });
        }
        out
    }

    #[test]
    fn steps_down_when_behind_and_back_up_when_it_catches_up() {
        let mut p = ShedPolicy::new(ShedConfig::default(), 64);
        // 1 µs per sample per realization: 6.4 ms per 10 ms block at 64 realizations
        // (utilization 0.64, keeps up). From 5 s to 15 s the machine is 4 times slower
        // (2.56 at 64: falls behind; 16 realizations give 0.64), then idle again.
        let slow = |t: f64| if (5.0..15.0).contains(&t) { 4e-6 } else { 1e-6 };
        let trace = simulate(&mut p, 30.0, slow);
        let at = |t: f64| trace[(t / 0.01).round() as usize];
        assert_eq!(at(4.9).level, 0, "idle: every realization");
        assert_eq!(p.ladder()[at(14.9).level], 16, "busy: a quarter of them");
        assert_eq!(at(29.9).level, 0, "idle again: back to every realization");
        // The queue never grows: the change is met by skipping the few late batches
        // until the window ends (≤ 1 s) and the level drops.
        let max_queue = trace.iter().map(|r| r.queued).max().unwrap_or(0);
        assert!(max_queue <= 5, "queue reached {max_queue} blocks");
        // Until that window ends, the cost is the idle one: a batch can come later than
        // the budget by the cost it was not expected to have; never afterwards.
        let worst = trace.iter().map(|r| r.worst_lag).fold(0.0f64, f64::max);
        assert!(worst < 0.1, "a prediction came {worst} s late");
        let late: Vec<f64> = trace
            .iter()
            .filter(|r| r.worst_lag > 0.05 + 1e-9)
            .map(|r| r.t)
            .collect();
        assert!(
            late.iter().all(|&t| (5.0..6.0 + 1e-9).contains(&t)),
            "late at {late:?}"
        );
        let s = p.status();
        assert!(s.changes >= 3, "{s:?}");
        assert!(s.unpredicted_blocks < 100, "{s:?}");
        // Once the level has dropped, every block is predicted.
        let skipped_late: usize = trace
            .iter()
            .filter(|r| (7.0..15.0).contains(&r.t) && r.worst_lag == 0.0 && r.queued == 0)
            .count();
        assert!(
            skipped_late < 10,
            "{skipped_late} steps without a prediction"
        );
    }

    #[test]
    fn skips_blocks_when_even_the_floor_falls_behind_and_bounds_the_queue() {
        let mut p = ShedPolicy::new(ShedConfig::default(), 64);
        // From 2 s to 12 s one sample of one realization costs 50 µs: 20 ms per block even
        // at 4 realizations, twice the stream's pace.
        let cost = |t: f64| if (2.0..12.0).contains(&t) { 5e-5 } else { 1e-6 };
        let trace = simulate(&mut p, 40.0, cost);
        assert!(
            trace.iter().any(|r| r.level == p.floor_level()),
            "never at the floor"
        );
        let s = p.status();
        // Roughly every other block of the busy 10 s (1000 blocks) is left out.
        assert!((300..900).contains(&s.unpredicted_blocks), "{s:?}");
        // The batch that meets the 50-fold slowdown at 64 realizations takes 0.32 s and 32
        // blocks queue behind it; from then on the queue stays short and every batch
        // predicted is within the budget.
        let max_queue = trace.iter().map(|r| r.queued).max().unwrap_or(0);
        assert!(max_queue <= 40, "queue reached {max_queue} blocks");
        let settled = &trace[300..];
        let max_queue = settled.iter().map(|r| r.queued).max().unwrap_or(0);
        assert!(max_queue <= 5, "queue reached {max_queue} blocks after 3 s");
        let worst = settled.iter().map(|r| r.worst_lag).fold(0.0f64, f64::max);
        assert!(worst <= 0.05 + 1e-9, "worst lag {worst} s after 3 s");
        assert_eq!(trace.last().map(|r| r.level), Some(0), "recovered");
    }

    #[test]
    fn a_stale_backlog_is_skipped_and_fresh_blocks_are_predicted() {
        let mut p = ShedPolicy::new(ShedConfig::default(), 16);
        let stale = Backlog {
            oldest_wait_s: 0.5,
            samples: 5000,
            blocks: 50,
            span_s: 0.5,
        };
        assert_eq!(p.plan(&stale), Plan::Skip);
        assert_eq!(p.status().unpredicted_blocks, 50);
        assert!(p.status().skipping);
        let fresh = Backlog {
            oldest_wait_s: 0.001,
            samples: 100,
            blocks: 1,
            span_s: 0.01,
        };
        assert_eq!(p.plan(&fresh), Plan::Predict { realizations: 16 });
        assert!(!p.status().skipping);
        assert_eq!(p.status().unpredicted_blocks, 50);
    }

    #[test]
    fn a_new_scene_rebuilds_the_ladder() {
        let mut p = ShedPolicy::new(ShedConfig::default(), 64);
        p.set_full(8);
        assert_eq!(p.ladder(), [8, 4]);
        assert_eq!(p.status().realizations_full, 8);
        assert!(p.level() <= p.floor_level());
    }
}
