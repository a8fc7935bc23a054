//! Measures the force grid's interpolation error (docs/fit.md): builds the grid of a
//! preset at several densities and compares it, at the geometric midpoints between its
//! pressures, with direct solves there (at the grid depths and halfway between them).
//!
//! `cargo run --release --example fit_probe -- [fast|standard] [per_decade,...] [interval,...]`
//! (defaults: fast, 4,8; every interval). Grids are cached in the user's cache directory.

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use wormtouch::fit::grid::{self, GridSpec};
use wormtouch::mechanics::{Control, cache};
use wormtouch::scene::{MechanicsScene, MeshPreset};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let preset: MeshPreset = args
        .first()
        .map_or(Ok(MeshPreset::Fast), |s| s.parse())
        .map_err(anyhow::Error::msg)?;
    let densities: Vec<usize> = args
        .get(1)
        .map_or("4,8", String::as_str)
        .split(',')
        .map(str::parse)
        .collect::<Result<_, _>>()?;
    let only: Option<Vec<usize>> = args
        .get(2)
        .map(|s| s.split(',').map(str::parse).collect())
        .transpose()?;
    let scene = MechanicsScene {
        preset,
        ..MechanicsScene::default()
    };
    let dir = cache::cache_dir(None);
    for d in densities {
        let spec = GridSpec {
            per_decade: d,
            ..GridSpec::default()
        };
        let t = std::time::Instant::now();
        let (g, cached) = grid::load_or_build(&scene, &spec, &dir, &mut |_| Control::Continue)?;
        println!(
            "{preset}, {d} per decade: {} curves, {} ({:.1} s; solves {:.1} s)",
            g.p_kpa.len(),
            if cached { "cached" } else { "built" },
            t.elapsed().as_secs_f64(),
            g.solve_wall_s.iter().sum::<f64>()
        );
        let intervals: Vec<usize> = only
            .clone()
            .unwrap_or_else(|| (0..g.p_kpa.len() - 1).collect());
        let errs = grid::midpoint_errors(&g, &scene, &intervals, &mut |_| Control::Continue)?;
        println!("  p_mid kPa   rel@grid-w   rel@mid-w(≥1µm)  rel@mid-w(<1µm)  abs µN");
        let mut worst = [0.0f64; 3];
        for e in &errs {
            println!(
                "  {:>9.4}   {:>10.2e}   {:>14.2e}   {:>14.2e}   {:.2e}",
                e.p_kpa,
                e.max_rel_at_grid_depths,
                e.max_rel_at_mid_depths,
                e.max_rel_shallow,
                e.max_abs_un
            );
            worst[0] = worst[0].max(e.max_rel_at_grid_depths);
            worst[1] = worst[1].max(e.max_rel_at_mid_depths);
            worst[2] = worst[2].max(e.max_rel_shallow);
        }
        println!(
            "  worst: {:.2e} at grid depths, {:.2e} at depth midpoints ≥ 1 µm, {:.2e} below 1 µm",
            worst[0], worst[1], worst[2]
        );
    }
    Ok(())
}
