//! The paper's behaviours (MODEL.md section 4) on the default scene with the real
//! finite-element mechanics (`fast` preset), and `wormtouch predict` end to end.
//!
//! The deformation libraries (the default scene, p = 1.6 kPa, R_b = 5 µm; fast preset,
//! about 12 s each on one core) are built once and cached under Cargo's per-target temp
//! dir, so reruns reuse them.

// Test code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

use wormtouch::mechanics::{self, Control, DeformationLibrary};
use wormtouch::predict::{Peak, PeakKind, PredictOptions, Prediction, Predictor, predict_sweep};
use wormtouch::rig::CommandFilter;
use wormtouch::scene::{MeshPreset, Scene};

mod behaviours;
mod cli;
mod fast_default;

const RATE: f64 = 10_000.0;
/// Library depth: 11 µm, what `wormtouch predict` asks for a 10 µm protocol.
const W_MAX: f64 = 11.0;

pub fn cache_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("wormtouch-cache")
}

pub fn scene() -> Scene {
    let mut s = Scene::default();
    s.mechanics.preset = MeshPreset::Fast;
    s.channels.realizations = 8;
    s
}

pub fn library_of(scene: &Scene) -> Arc<DeformationLibrary> {
    let (lib, _) = mechanics::load_or_build(&scene.mechanics, W_MAX, &cache_dir(), &mut |_| {
        Control::Continue
    })
    .expect("mechanics of the test scene");
    Arc::new(lib)
}

pub fn library() -> Arc<DeformationLibrary> {
    static LIB: OnceLock<Arc<DeformationLibrary>> = OnceLock::new();
    LIB.get_or_init(|| library_of(&scene())).clone()
}

/// Piecewise command (level µm, duration ms, ramp speed µm/s) through the rig filter.
pub fn stimulus(parts: &[(f64, f64, Option<f64>)]) -> Vec<f64> {
    let mut out = Vec::new();
    let mut level = 0.0f64;
    for &(to, ms, speed) in parts {
        if let Some(v) = speed {
            let n = ((to - level).abs() / v * RATE).round() as usize;
            out.extend((1..=n).map(|i| level + (to - level) * i as f64 / n as f64));
        }
        level = to;
        out.extend(std::iter::repeat_n(to, (ms * RATE / 1000.0) as usize));
    }
    CommandFilter::new(2500.0, 8, RATE).unwrap().filter(&out)
}

pub fn predict(scene: &Scene, lib: &Arc<DeformationLibrary>, w: &[f64]) -> Prediction {
    predict_sweep(scene, lib.clone(), w, RATE, &PredictOptions::default()).unwrap()
}

pub fn peaks(p: &Prediction, kind: PeakKind) -> Vec<Peak> {
    p.peaks.iter().filter(|q| q.kind == kind).copied().collect()
}

/// SD across realizations at a peak.
pub fn sd_at(p: &Prediction, peak: &Peak) -> f64 {
    p.current_sd_pa[(peak.t_ms * RATE / 1000.0).round() as usize]
}

/// Channels of all realizations conducting more than `level` at sample `at` of `w`.
pub fn recruited(
    scene: &Scene,
    lib: &Arc<DeformationLibrary>,
    w: &[f64],
    at: usize,
    level: f64,
) -> usize {
    let mut p = Predictor::new(scene, lib.clone(), RATE, PredictOptions::default()).unwrap();
    p.push(&w[..=at]);
    (0..scene.channels.realizations)
        .map(|r| {
            p.channel_open(r)
                .iter()
                .filter(|c| c.open_fraction > level)
                .count()
        })
        .sum()
}
