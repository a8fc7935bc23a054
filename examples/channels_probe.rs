//! Channel settings probe: the error and the work of one set of ensemble options against
//! the exact default, on the bench step and every displacement sweep of the shipped
//! protocols, default scene on its cached `standard` library (the user's cache directory).
//!
//! `cargo run --release --example channels_probe -- [key=value …]` with keys `real`
//! (realizations, 16), `mode` (exact|tabulated, tabulated), `tol` (local error, 1e-6),
//! `budget` (pA, 0.01), `dormancy` (pA per channel, the default), `only` (a substring of
//! the stimulus names), `speed` (realizations of a throughput run on 2 threads, 0: none).

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::Arc;

use wormtouch::channels::{ChainMode, EnsembleOptions};
use wormtouch::mechanics::{self, Control, cache};
use wormtouch::predict::PredictOptions;
use wormtouch::predict::speed::{bench_step, error_against, throughput};
use wormtouch::protocol::{Clamp, Protocol};
use wormtouch::scene::{MeshPreset, Scene};

fn main() -> anyhow::Result<()> {
    let mut real = 16usize;
    let mut ensemble = EnsembleOptions::fast();
    let mut only = String::new();
    let mut speed = 0usize;
    for arg in std::env::args().skip(1) {
        let (k, v) = arg
            .split_once('=')
            .ok_or_else(|| anyhow::anyhow!("{arg:?}: expected key=value"))?;
        match k {
            "real" => real = v.parse()?,
            "mode" => {
                ensemble.chain_mode = match v {
                    "exact" => ChainMode::Exact,
                    "tabulated" => ChainMode::Tabulated,
                    _ => anyhow::bail!("mode {v:?}: expected exact or tabulated"),
                }
            }
            "tol" => ensemble.max_local_error = v.parse()?,
            "budget" => ensemble.error_budget_pa = v.parse()?,
            "dormancy" => ensemble.dormancy_error_pa = v.parse()?,
            "only" => only = v.to_string(),
            "speed" => speed = v.parse()?,
            _ => anyhow::bail!("unknown key {k:?}"),
        }
    }
    ensemble.max_depth_um = Some(10.0);
    let mut scene = Scene::default();
    scene.mechanics.preset = MeshPreset::Standard;
    scene.channels.realizations = real;
    let dir = cache::cache_dir(None);
    let lib = Arc::new(
        mechanics::load_or_build(&scene.mechanics, 11.0, &dir, &mut |_| Control::Continue)?.0,
    );
    let exact = PredictOptions {
        ensemble: EnsembleOptions {
            max_depth_um: Some(10.0),
            ..EnsembleOptions::default()
        },
        variance: false,
    };
    let probe = PredictOptions {
        ensemble,
        variance: false,
    };
    println!("{:?}", probe.ensemble);
    if speed > 0 {
        let mut sc = scene.clone();
        sc.channels.realizations = speed;
        for (label, o) in [("exact", &exact), ("probe", &probe)] {
            let r = throughput(label, &sc, lib.clone(), &bench_step(), 10_000.0, o, 2)?;
            println!(
                "{label}: {speed} realizations, 2 threads: {:.3} s wall, {:.3} s CPU, RTF CPU-bound {:.2}, \
                 {} propagators in {} active steps",
                r.wall_s, r.cpu_s, r.rtf_cpu, r.propagators, r.active_steps
            );
        }
    }
    let mut stimuli = vec![("bench step".to_string(), bench_step(), 10_000.0)];
    let pdir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("protocols");
    for name in wormtouch::predict::speed::ERROR_PROTOCOLS {
        let protocol = Protocol::from_file(&pdir.join(format!("{name}.toml")))?;
        for sweep in protocol.sweeps() {
            if sweep.clamp == Clamp::Displacement {
                stimuli.push((
                    format!("{name} {}", sweep.index + 1),
                    sweep.command.clone(),
                    sweep.sample_rate_hz,
                ));
            }
        }
    }
    let (mut worst, mut cpu_a, mut cpu_b) = (0.0f64, 0.0, 0.0);
    for (name, w, rate) in &stimuli {
        if !name.contains(&only) {
            continue;
        }
        let e = error_against(name, &scene, lib.clone(), w, *rate, &exact, &probe)?;
        println!(
            "{name:<24} max |ΔI| {:.2e} pA of {:.2} pA; CPU {:.3} → {:.3} s",
            e.max_abs_error_pa, e.max_response_pa, e.reference_cpu_s, e.fast_cpu_s
        );
        worst = worst.max(e.max_abs_error_pa);
        cpu_a += e.reference_cpu_s;
        cpu_b += e.fast_cpu_s;
    }
    println!("worst {worst:.2e} pA; CPU {cpu_a:.3} → {cpu_b:.3} s");
    Ok(())
}
