//! Channel throughput probe: `cargo run --release --example channels_speed -- [REALIZATIONS]
//! [THREADS] [exact|tabulated] [dimple|fast]`. Prints wall time, the real-time factor of a
//! 500 ms, 10 kHz, 10 µm step stimulus, and ns per channel-step (reached channels ×
//! samples). With `fast`, the default scene's real library (fast preset) is loaded from
//! (or built into) the cache; with `dimple`, the analytic dimple. Run it under
//! `perf stat -e task-clock` to get CPU time on a loaded machine.
use std::sync::Arc;
use std::time::Instant;

use wormtouch::channels::ChainMode;
use wormtouch::channels::synthetic::Dimple;
use wormtouch::mechanics::{self, Control, cache};
use wormtouch::predict::{PredictOptions, Predictor};
use wormtouch::scene::{MeshPreset, Scene};

/// A 10 µm step, 0.5 ms raised-cosine edges, held 250 ms, 500 ms in all at 10 kHz.
fn stimulus() -> Vec<f64> {
    (0..5000)
        .map(|i| {
            let edge = |t: f64| {
                let u = (t / 5.0).clamp(0.0, 1.0);
                0.5 - 0.5 * (std::f64::consts::PI * u).cos()
            };
            10.0 * (edge(i as f64 - 20.0) - edge(i as f64 - 2520.0))
        })
        .collect()
}

/// CPU time of the whole process (all threads), s, from /proc/self/stat (Linux; 0 elsewhere).
fn cpu_s() -> f64 {
    let text = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = text.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // Fields 14 and 15 (utime, stime) are at 11 and 12 after the command name.
    (tick(11) + tick(12)) / 100.0
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let realizations: usize = args.get(1).map_or(Ok(16), |s| s.parse())?;
    let threads: usize = args.get(2).map_or(Ok(1), |s| s.parse())?;
    let mode = match args.get(3).map(String::as_str) {
        Some("tabulated") => ChainMode::Tabulated,
        _ => ChainMode::Exact,
    };
    let mut scene = Scene::default();
    scene.channels.realizations = realizations;
    let lib = match args.get(4).map(String::as_str) {
        Some("fast") => {
            scene.mechanics.preset = MeshPreset::Fast;
            let dir = cache::cache_dir(None);
            mechanics::load_or_build(&scene.mechanics, 11.0, &dir, &mut |_| Control::Continue)?.0
        }
        _ => Dimple::default().library(11.0, 23),
    };
    let lib = Arc::new(lib);
    let w = stimulus();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    let mut options = PredictOptions::default();
    options.ensemble.chain_mode = mode;
    options.ensemble.max_depth_um = Some(10.0);
    let t = Instant::now();
    let mut p = pool.install(|| Predictor::new(&scene, lib.clone(), 10_000.0, options))?;
    let build = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let c0 = cpu_s();
    pool.install(|| p.push(&w));
    let run = t.elapsed().as_secs_f64();
    let cpu = cpu_s() - c0;
    let r = p.ensemble().realizations();
    let reached: usize = r.iter().map(|r| r.reached.len()).sum();
    let props: u64 = r.iter().map(|r| r.propagators).sum();
    let steps = reached as f64 * w.len() as f64;
    println!(
        "{mode:?} {realizations} realizations, {threads} threads: build {build:.3} s, run {run:.3} s \
         wall / {cpu:.2} s CPU, RTF {:.2} (wall) {:.2} (CPU, on {threads} idle cores), \
         {:.1} reached/realization, {props} propagators, {:.1} ns CPU per channel-step",
        0.5 / run,
        0.5 * threads as f64 / cpu,
        reached as f64 / realizations as f64,
        cpu * 1e9 / steps
    );
    Ok(())
}
