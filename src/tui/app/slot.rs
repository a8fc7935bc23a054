//! What a model slot (A, or the comparison B) holds: its scene, the state of its
//! prediction, the prediction ready to show, and the recording's baseline it is drawn on.

use super::*;

/// A prediction ready to draw: the result and its decimation pyramids.
#[derive(Debug, Clone)]
pub struct ReadyPrediction {
    /// The model's result.
    pub result: Arc<ModelResult>,
    /// Mean current, pA.
    pub mean: TraceData,
    /// Mean − SD and mean + SD, pA (None when no SD was computed).
    pub band: Option<(TraceData, TraceData)>,
    /// True when it came from the cache.
    pub cached: bool,
    /// Time from the request to the result.
    pub elapsed: Duration,
    /// On/off peaks of the mean current, measured when the result arrived.
    pub peaks: Vec<PeakMark>,
}

impl ReadyPrediction {
    pub(super) fn new(
        result: Arc<ModelResult>,
        cached: bool,
        elapsed: Duration,
        t0_s: f64,
        drive: Option<&(Arc<Vec<f64>>, f64)>,
    ) -> Self {
        let dt = 1.0 / result.sample_rate_hz.max(1e-9);
        let mean = TraceData::new("predicted", dt, t0_s, result.mean_pa.clone());
        let band =
            (result.sd_pa.len() == result.mean_pa.len() && !result.sd_pa.is_empty()).then(|| {
                let lo = result
                    .mean_pa
                    .iter()
                    .zip(&result.sd_pa)
                    .map(|(m, s)| m - s)
                    .collect();
                let hi = result
                    .mean_pa
                    .iter()
                    .zip(&result.sd_pa)
                    .map(|(m, s)| m + s)
                    .collect();
                (
                    TraceData::new("-sd", dt, t0_s, lo),
                    TraceData::new("+sd", dt, t0_s, hi),
                )
            });
        let peaks = match drive {
            // The model's own depths when it gives them (force clamp), else the drive.
            _ if result.depth_um.len() == result.mean_pa.len() => {
                crate::tui::bridge::measure_peaks(&mean, &result.depth_um, result.sample_rate_hz)
            }
            Some((d, rate)) => crate::tui::bridge::measure_peaks(&mean, d, *rate),
            None => Vec::new(),
        };
        ReadyPrediction {
            result,
            mean,
            band,
            cached,
            elapsed,
            peaks,
        }
    }
}

/// State of one slot's prediction.
#[derive(Debug, Clone, Default)]
pub enum ModelState {
    /// No prediction wanted (e.g. no comparison scene).
    #[default]
    Idle,
    /// No model to run, with the reason.
    Unavailable(String),
    /// Being computed; the last progress report.
    Computing(Option<ModelProgress>),
    /// Ready.
    Ready(Box<ReadyPrediction>),
    /// The model failed.
    Failed(String),
}

/// One slot: the scene, its latest request and its prediction.
#[derive(Debug, Clone)]
pub struct ModelSlot {
    /// The scene.
    pub scene: Scene,
    /// Generation of the latest request.
    pub generation: u64,
    /// State of the latest request.
    pub state: ModelState,
    /// The last ready prediction, drawn while a newer one is computed.
    pub last_ready: Option<Box<ReadyPrediction>>,
    /// Where the scene came from (`scene of demo.mcap`, `scene stiff.toml`, `default
    /// scene`, `edited`), shown in the status bar; `None`: not said.
    pub origin: Option<String>,
}

impl ModelSlot {
    pub(super) fn new(scene: Scene) -> Self {
        ModelSlot {
            scene,
            generation: 0,
            state: ModelState::Idle,
            last_ready: None,
            origin: None,
        }
    }

    /// The prediction to draw: the ready one, else the last one.
    pub fn shown(&self) -> Option<&ReadyPrediction> {
        match &self.state {
            ModelState::Ready(r) => Some(r),
            _ => self.last_ready.as_deref(),
        }
    }
}

/// Where a prediction is drawn against the recording: the model's current minus its
/// resting current plus the recording's holding current, i.e. the prediction on the
/// recording's baseline (the model's resting channel current, e.g. −7 pA, is part of what
/// a recording's holding current holds, so the absolute model current would sit off the
/// recorded trace by the difference).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Baseline {
    /// The model's resting current, pA.
    pub resting_pa: f64,
    /// The recording's holding current, pA (replay: the QC holding current of the sweep,
    /// the mean over the baseline before the first stimulus; live: the mean recorded
    /// current over the stream's first [`crate::tui::live::BASELINE_S`] s).
    pub holding_pa: f64,
}

impl Baseline {
    /// What is added to the model's current to draw it, pA.
    pub fn offset_pa(&self) -> f64 {
        self.holding_pa - self.resting_pa
    }

    /// The status-bar note saying how the prediction is drawn.
    pub fn describe(b: Option<Baseline>) -> String {
        match b {
            Some(b) => format!(
                "prediction on the recording's baseline: model rest {:.2} pA → hold {:.2} pA",
                b.resting_pa, b.holding_pa
            ),
            None => "prediction: the model's absolute current".into(),
        }
    }
}
