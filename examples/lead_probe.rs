#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
use std::sync::Arc;
use wormtouch::channels::EnsembleOptions;
use wormtouch::mechanics::{self, Control, cache};
use wormtouch::predict::PredictOptions;
use wormtouch::predict::speed::throughput;
use wormtouch::protocol::{Clamp, Protocol};
use wormtouch::scene::{MeshPreset, Scene};
fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut scene = Scene::default();
    scene.mechanics.preset = MeshPreset::Standard;
    scene.channels.realizations = 16;
    let dir = cache::cache_dir(None);
    let lib = Arc::new(mechanics::load_or_build(&scene.mechanics, 11.0, &dir, &mut |_| Control::Continue)?.0);
    let mut ens = EnsembleOptions::fast();
    ens.max_depth_um = Some(11.0);
    let o = PredictOptions { ensemble: ens, variance: false };
    let pdir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("protocols");
    for name in &args {
        let protocol = Protocol::from_file(&pdir.join(format!("{name}.toml")))?;
        for sweep in protocol.sweeps() {
            if sweep.clamp != Clamp::Displacement { continue; }
            let r = throughput(name, &scene, lib.clone(), &sweep.command, sweep.sample_rate_hz, &o, 1)?;
            println!("{name} {}: {:.3} s CPU, reached {:.0}/{:.0}, active {} ({:.1}/ch), props {}, ns/active {:.1}",
                sweep.index + 1, r.cpu_s, r.reached, r.channels, r.active_steps,
                r.active_steps as f64 / (r.reached * 16.0), r.propagators, r.cpu_s * 1e9 / r.active_steps as f64);
        }
    }
    Ok(())
}
