//! Times one evaluation of the channel fit's objective (one realization, every sweep of the
//! demo's step family) under the exact and the error-budgeted settings, and the objective at
//! the demo scene's own parameters against the fitted ones.
//!
//! `cargo run --release --example fit_channels_probe -- [realization]`

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::Arc;
use std::time::Instant;

use wormtouch::analysis::Exclusions;
use wormtouch::channels::EnsembleOptions;
use wormtouch::fit::channels::{FitData, FitParam, Objective};
use wormtouch::sources::SeriesAddress;

fn main() -> anyhow::Result<()> {
    let r: u64 = std::env::args().nth(1).map_or(Ok(0), |s| s.parse())?;
    let path = std::path::Path::new("recordings/demo.mcap");
    let scene = wormtouch::demo::demo_scene();
    let (rec, rig) = wormtouch::stimulus::read_recording(path, None, None, &scene.rig)?;
    let ex = Exclusions::load_for(&rec, path)?;
    let data = FitData::from_recording(
        &rec,
        "demo",
        &[SeriesAddress { cell: 1, series: 1 }],
        &rig,
        &ex,
    )?;
    let lib = wormtouch::demo::demo_library(&wormtouch::mechanics::cache::cache_dir(None))?;
    let free = FitParam::DEFAULT_FREE.to_vec();
    let x0: Vec<f64> = free.iter().map(|p| p.get(&scene.channels)).collect();
    for (name, opts) in [
        ("exact", EnsembleOptions::default()),
        ("fast", EnsembleOptions::fast()),
        (
            "budget, exact chain",
            EnsembleOptions {
                chain_mode: wormtouch::channels::ChainMode::Exact,
                ..EnsembleOptions::fast()
            },
        ),
        (
            "budget, exact chain, local error 1e-8",
            EnsembleOptions {
                chain_mode: wormtouch::channels::ChainMode::Exact,
                max_local_error: EnsembleOptions::default().max_local_error,
                ..EnsembleOptions::fast()
            },
        ),
    ] {
        let o = EnsembleOptions {
            max_depth_um: Some(10.2),
            ..opts
        };
        let t = Instant::now();
        let obj = Objective::new(&scene, &Arc::clone(&lib), &data, &free, &o, r, 1)?;
        let setup = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let res = obj.residuals(&x0)?;
        let eval = t.elapsed().as_secs_f64();
        let rms = (res.iter().map(|v| v * v).sum::<f64>() / res.len() as f64).sqrt();
        let mut x1 = x0.clone();
        x1[0] += 1e-3;
        let t = Instant::now();
        let res1 = obj.residuals(&x1)?;
        let moved = t.elapsed().as_secs_f64();
        let d: f64 = res1
            .iter()
            .zip(&res)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        println!("  evaluation at g0 + 1e-3: {moved:.3} s, largest change {d:.3e} pA");
        println!(
            "{name}: setup {setup:.3} s, one evaluation {eval:.3} s, RMS at the demo's parameters {rms:.4} pA"
        );
    }
    Ok(())
}
