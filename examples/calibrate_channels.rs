//! Calibration of g0 and g1 on the real mechanics (docs/channels.md, "Calibration").
//!
//! `cargo run --release --example calibrate_channels -- [PRESET] [REALIZATIONS]`
//! builds (or loads from the user's cache directory) the default scene's library at
//! the given preset (default `fast`), then for a grid of (g0, g1) prints the resting open
//! fraction, the 10 µm step's on/off peaks and half-decay time, the pre-indentation gain
//! (5 → 10 µm against 0 → 5 µm), the dominant frequency of the answer to a 100 Hz sine,
//! and the peaks of ramps to 8 µm at three speeds.
//! `P_KPA=1.6` runs the same grid on the soft worm (scenes/soft_worm.toml).

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::Arc;

use wormtouch::channels::{GatingParams, resting_g0};
use wormtouch::mechanics::{self, Control, cache};
use wormtouch::predict::{PeakKind, PredictOptions, predict_sweep};
use wormtouch::rig::CommandFilter;
use wormtouch::scene::{MeshPreset, Scene};

const RATE: f64 = 10_000.0;

/// Piecewise command: (level µm, duration ms) holds, with optional ramps (speed µm/s).
fn command(parts: &[(f64, f64, Option<f64>)]) -> Vec<f64> {
    let mut out = Vec::new();
    let mut level = 0.0f64;
    for &(to, ms, speed) in parts {
        if let Some(v) = speed {
            let n = ((to - level).abs() / v * RATE).round() as usize;
            for i in 1..=n {
                out.push(level + (to - level) * i as f64 / n as f64);
            }
        }
        level = to;
        out.extend(std::iter::repeat_n(to, (ms * RATE / 1000.0) as usize));
    }
    out
}

fn filtered(c: &[f64]) -> Vec<f64> {
    let mut f = CommandFilter::new(2500.0, 8, RATE).expect("filter");
    f.filter(c)
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let preset: MeshPreset = args
        .get(1)
        .map_or(Ok(MeshPreset::Fast), |s| s.parse())
        .map_err(anyhow::Error::msg)?;
    let realizations: usize = args.get(2).map_or(Ok(16), |s| s.parse())?;
    let mut scene = Scene::default();
    scene.mechanics.preset = preset;
    // P_KPA: the internal pressure of the calibration (default the stiff worm's 40 kPa;
    // 1.6 for the soft worm of scenes/soft_worm.toml).
    if let Ok(p) = std::env::var("P_KPA") {
        scene.mechanics.pressure_kpa = p.parse()?;
    }
    scene.channels.realizations = realizations;
    let dir = cache::cache_dir(None);
    let (lib, _) =
        mechanics::load_or_build(&scene.mechanics, 11.0, &dir, &mut |_| Control::Continue)?;
    let lib = Arc::new(lib);
    let step10 = filtered(&command(&[
        (0.0, 50.0, None),
        (10.0, 300.0, None),
        (0.0, 300.0, None),
    ]));
    let pre = filtered(&command(&[
        (0.0, 50.0, None),
        (5.0, 500.0, None),
        (10.0, 300.0, None),
        (5.0, 300.0, None),
    ]));
    let nopre = filtered(&command(&[
        (0.0, 550.0, None),
        (5.0, 300.0, None),
        (0.0, 300.0, None),
    ]));
    let mut sine = command(&[(0.0, 50.0, None), (5.0, 300.0, None)]);
    let start = sine.len();
    sine.extend(
        (0..3000).map(|i| 5.0 + (2.0 * std::f64::consts::PI * 100.0 * i as f64 / RATE).sin()),
    );
    let sine = filtered(&sine);
    let ramps: Vec<Vec<f64>> = [106.0, 320.0, 1000.0]
        .iter()
        .map(|&v| {
            filtered(&command(&[
                (0.0, 50.0, None),
                (8.0, 200.0, Some(v)),
                (0.0, 200.0, Some(v)),
            ]))
        })
        .collect();
    let params = GatingParams::from_scene(&scene.channels);
    println!(
        "preset {preset}, {realizations} realizations; g0 for a 2 % resting open fraction: {:.3}",
        resting_g0(&params, scene.channels.i_sub_ratio, 0.02).unwrap_or(f64::NAN)
    );
    println!(
        "   g0     g1   rest%   on10    off10  off/on  t½(ms)  pre-on  nopre-on gain  pre-off nopre-off  sine-f  ramps(106,320,1000)"
    );
    let opts = PredictOptions::default();
    let grid: Vec<(f64, f64)> = match std::env::var("GRID") {
        Ok(g) => g
            .split(';')
            .filter_map(|p| {
                let (a, b) = p.split_once(',')?;
                Some((a.trim().parse().ok()?, b.trim().parse().ok()?))
            })
            .collect(),
        Err(_) => vec![(4.5, 500.0), (7.2, 500.0), (7.2, 700.0), (7.2, 1000.0)],
    };
    for &(g0, g1) in &grid {
        let mut s = scene.clone();
        s.channels.g0 = g0;
        s.channels.g1 = g1;
        let e = GatingParams::from_scene(&s.channels).equilibrium(g0);
        let rest = e[2] + s.channels.i_sub_ratio * e[1];
        let run = |w: &[f64]| predict_sweep(&s, lib.clone(), w, RATE, &opts).expect("predict");
        let a = run(&step10);
        let on = a.peaks.iter().find(|p| p.kind == PeakKind::On).copied();
        let off = a.peaks.iter().find(|p| p.kind == PeakKind::Off).copied();
        let (on, off) = (on.expect("on"), off.expect("off"));
        let i_on = (on.t_ms * RATE / 1000.0) as usize;
        let half = a.current_mean_pa[i_on..]
            .iter()
            .position(|c| (c - on.baseline_pa).abs() < 0.5 * on.current_pa.abs())
            .map_or(f64::NAN, |k| k as f64 * 1000.0 / RATE);
        let p = run(&pre);
        let n = run(&nopre);
        let last_on = |x: &wormtouch::predict::Prediction| {
            x.peaks
                .iter()
                .rfind(|p| p.kind == PeakKind::On)
                .map_or(f64::NAN, |p| p.current_pa)
        };
        let last_off = |x: &wormtouch::predict::Prediction| {
            x.peaks
                .iter()
                .rfind(|p| p.kind == PeakKind::Off)
                .map_or(f64::NAN, |p| p.current_pa)
        };
        // Pre-indented: the on-step 5 → 10 is the second on; its off is 10 → 5.
        let pre_on = p
            .peaks
            .iter()
            .filter(|q| q.kind == PeakKind::On)
            .nth(1)
            .map_or(f64::NAN, |q| q.current_pa);
        let pre_off = p
            .peaks
            .iter()
            .find(|q| q.kind == PeakKind::Off)
            .map_or(f64::NAN, |q| q.current_pa);
        let sn = run(&sine);
        let f = dominant_hz(&sn.current_mean_pa[start + 500..]);
        let rp: Vec<f64> = ramps
            .iter()
            .map(|w| {
                run(w)
                    .peaks
                    .iter()
                    .find(|q| q.kind == PeakKind::On)
                    .map_or(f64::NAN, |q| q.current_pa)
            })
            .collect();
        println!(
            "{g0:5.2} {g1:6.0} {:6.2} {:7.2} {:7.2} {:6.2} {:7.1} {:7.2} {:8.2} {:5.2} {:7.2} {:8.2} {:7.0}  {:.2} {:.2} {:.2}",
            100.0 * rest,
            on.current_pa,
            off.current_pa,
            off.current_pa / on.current_pa,
            half,
            pre_on,
            last_on(&n),
            pre_on / last_on(&n),
            pre_off,
            last_off(&n),
            f,
            rp[0],
            rp[1],
            rp[2]
        );
    }
    Ok(())
}

/// Frequency of the largest DFT bin at or above 20 Hz (linear trend removed), Hz.
fn dominant_hz(x: &[f64]) -> f64 {
    let n = x.len();
    let nf = n as f64;
    let (mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0);
    for (i, &v) in x.iter().enumerate() {
        let t = i as f64;
        sx += t;
        sy += v;
        sxx += t * t;
        sxy += t * v;
    }
    let slope = (nf * sxy - sx * sy) / (nf * sxx - sx * sx);
    let icpt = (sy - slope * sx) / nf;
    let mut best = (0.0, 0.0);
    let k_min = (20.0 * nf / RATE).ceil() as usize;
    for k in k_min.max(1)..n / 2 {
        let (mut re, mut im) = (0.0, 0.0);
        for (i, v) in x.iter().enumerate() {
            let d = v - (icpt + slope * i as f64);
            let ph = 2.0 * std::f64::consts::PI * (k * i) as f64 / nf;
            re += d * ph.cos();
            im -= d * ph.sin();
        }
        let p = re * re + im * im;
        if p > best.1 {
            best = (k as f64 * RATE / nf, p);
        }
    }
    best.0
}
