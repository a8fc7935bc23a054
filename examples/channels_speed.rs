//! Quick throughput probe (one thread): `cargo run --release --example channels_speed`.
use std::sync::Arc;
use std::time::Instant;
use wormtouch::channels::ChainMode;
use wormtouch::channels::synthetic::Dimple;
use wormtouch::predict::{PredictOptions, predict_sweep};
use wormtouch::scene::Scene;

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

fn main() {
    let lib = Arc::new(Dimple::default().library(10.0, 21));
    let w = stimulus();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let modes = if std::env::var("TAB").is_ok() {
        vec![ChainMode::Tabulated]
    } else {
        vec![ChainMode::Exact, ChainMode::Tabulated]
    };
    for mode in modes {
        let mut scene = Scene::default();
        scene.channels.realizations = std::env::var("NR")
            .map(|v| v.parse().expect("NR"))
            .unwrap_or(4);
        let mut options = PredictOptions::default();
        options.ensemble.chain_mode = mode;
        if let Ok(v) = std::env::var("TOL") {
            options.ensemble.max_local_error = v.parse().expect("tol");
        }
        let t0 = Instant::now();
        let pr = pool
            .install(|| {
                wormtouch::predict::Predictor::new(&scene, lib.clone(), 10_000.0, options.clone())
            })
            .expect("new");
        println!("build {:.3} s", t0.elapsed().as_secs_f64());
        drop(pr);
        let t = Instant::now();
        let p = pool
            .install(|| predict_sweep(&scene, lib.clone(), &w, 10_000.0, &options))
            .expect("predict");
        let wall = t.elapsed().as_secs_f64();
        let sample_steps = p.reached_channels * p.realizations as f64 * w.len() as f64;
        println!(
            "{mode:?}: reached {:.1}/realization, propagators {}, sample-steps {:.0}, {:.1} ns per channel-step (build included), wall {:.3} s",
            p.reached_channels,
            p.channel_steps,
            sample_steps,
            wall * 1e9 / sample_steps,
            wall
        );
    }
}
