//! Channel throughput probe: `cargo run --release --example channels_speed -- [REALIZATIONS]
//! [THREADS] [exact|tabulated|fast] [dimple|fast|standard]`. Prints wall and CPU time
//! (getrusage), the real-time factor of a 500 ms, 10 kHz, 10 µm step stimulus, and ns per
//! channel-step (every channel × samples, and stepped channels × samples). With `fast` or
//! `standard`, the default scene's real library of that mesh preset is loaded from (or
//! built into) the user's cache directory; with `dimple`, the analytic dimple.
//! `fast` settings: [`EnsembleOptions::fast`] (error budget and tabulated chain).

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::Arc;

use wormtouch::channels::synthetic::Dimple;
use wormtouch::channels::{ChainMode, EnsembleOptions};
use wormtouch::mechanics::{self, Control, cache};
use wormtouch::predict::PredictOptions;
use wormtouch::predict::speed::{bench_step, throughput};
use wormtouch::scene::{MeshPreset, Scene};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let realizations: usize = args.get(1).map_or(Ok(16), |s| s.parse())?;
    let threads: usize = args.get(2).map_or(Ok(1), |s| s.parse())?;
    let mode = args.get(3).map_or("exact", String::as_str);
    let mut ensemble = match mode {
        "fast" => EnsembleOptions::fast(),
        "tabulated" => EnsembleOptions {
            chain_mode: ChainMode::Tabulated,
            ..EnsembleOptions::default()
        },
        _ => EnsembleOptions::default(),
    };
    ensemble.max_depth_um = Some(10.0);
    let mut scene = Scene::default();
    scene.channels.realizations = realizations;
    let lib = match args.get(4).map(String::as_str) {
        Some(p @ ("fast" | "standard")) => {
            scene.mechanics.preset = if p == "fast" {
                MeshPreset::Fast
            } else {
                MeshPreset::Standard
            };
            let dir = cache::cache_dir(None);
            mechanics::load_or_build(&scene.mechanics, 11.0, &dir, &mut |_| Control::Continue)?.0
        }
        _ => Dimple::default().library(11.0, 23),
    };
    let options = PredictOptions {
        ensemble,
        variance: false,
    };
    let r = throughput(
        mode,
        &scene,
        Arc::new(lib),
        &bench_step(),
        10_000.0,
        &options,
        threads,
    )?;
    println!(
        "{mode} {realizations} realizations, {threads} threads: run {:.3} s wall / {:.3} s CPU, \
         RTF {:.2} (wall) {:.2} (CPU, on {threads} idle cores), {:.1} of {:.1} channels stepped, \
         {} propagators in {} active steps, {:.2} ns CPU per channel-step ({:.2} per stepped channel-step)",
        r.wall_s,
        r.cpu_s,
        r.rtf_wall,
        r.rtf_cpu,
        r.reached,
        r.channels,
        r.propagators,
        r.active_steps,
        r.ns_per_channel_step,
        r.ns_per_reached_step
    );
    Ok(())
}
