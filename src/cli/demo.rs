//! `wormtouch demo --out FILE`: writes the synthetic demo session, its current predicted by
//! the model (`wormtouch::demo`).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use wormtouch::demo::{DEMO_SEED, write_demo};

/// Arguments of `wormtouch demo`.
#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Where to write the session (MCAP).
    #[arg(long, default_value = "recordings/demo.mcap")]
    pub out: PathBuf,
    /// Seed of the synthetic noise.
    #[arg(long, default_value_t = DEMO_SEED)]
    pub seed: u64,
    /// Print one JSON document.
    #[arg(long)]
    pub json: bool,
    /// The deformation library cache (`--cache DIR`).
    #[command(flatten)]
    pub cache: super::CacheArgs,
}

/// Runs `wormtouch demo`.
pub fn run(args: DemoArgs) -> anyhow::Result<ExitCode> {
    let cache = wormtouch::mechanics::cache::cache_dir(args.cache.dir());
    let summary = write_demo(&args.out, args.seed, &cache)?;
    if args.json {
        super::print_json(&serde_json::json!({
            "file": summary.path,
            "bytes": summary.bytes,
            "sweeps": summary.sweeps,
            "blocks": summary.blocks,
            "samples": summary.samples,
            "chunks": summary.chunks,
            "seed": args.seed,
            "current_source": "model (fast preset, 8 realizations)",
        }))?;
    } else {
        println!(
            "wrote {}: {} sweeps, {} samples in {} blocks, {} chunks, {} bytes (synthetic, current from the model, seed {})",
            summary.path.display(),
            summary.sweeps,
            summary.samples,
            summary.blocks,
            summary.chunks,
            summary.bytes,
            args.seed
        );
    }
    Ok(ExitCode::SUCCESS)
}
