//! Mechanics benchmarks: the tube pressurization (stress-free geometry search) and a short
//! deformation library on the `fast` preset, after the work-precision table (library
//! 0–10 µm on each preset of `$WORMTOUCH_BENCH_PRESETS`, default `fast,standard,fine`, the
//! last one the reference; `fast,standard,reference` is the table of docs/VALIDATION.md,
//! also printed by `wormtouch bench mech --presets fast,standard,reference`).

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use criterion::{Criterion, criterion_group, criterion_main};
use wormtouch::mechanics::element::Svk;
use wormtouch::mechanics::solver::no_observer;
use wormtouch::mechanics::{
    ElementChoice, LibraryParams, NewtonParams, TubeLoads, find_no_stress, solve_scene,
};
use wormtouch::scene::{MechanicsScene, MeshPreset};

fn no_stress(c: &mut Criterion) {
    let loads = TubeLoads {
        inner_mpa: 0.04,
        outer_mpa: 0.0,
        plugged: false,
    };
    c.bench_function("no-stress geometry (HEX27 ring)", |b| {
        b.iter(|| {
            find_no_stress(
                Svk::from_young_poisson(4.0, 0.3),
                ElementChoice::HEX27,
                24.5,
                1.0,
                1000.0,
                0.3,
                4.0,
                loads,
                &NewtonParams::default(),
                &mut no_observer(),
            )
            .map(|g| g.r0_um)
        })
    });
}

fn library_fast(c: &mut Criterion) {
    let scene = MechanicsScene {
        preset: MeshPreset::Fast,
        ..MechanicsScene::default()
    };
    let params = LibraryParams {
        depth_step_um: 1.0,
        ..LibraryParams::default()
    };
    let mut g = c.benchmark_group("library");
    g.sample_size(10);
    g.bench_function("fast, 0-2 um, 1 um steps", |b| {
        b.iter(|| solve_scene(&scene, 2.0, &params, &mut no_observer()).map(|r| r.wall_s))
    });
    g.finish();
}

fn work_precision_table(_: &mut Criterion) {
    let presets: Vec<MeshPreset> = std::env::var("WORMTOUCH_BENCH_PRESETS")
        .unwrap_or_else(|_| "fast,standard,fine".into())
        .split(',')
        .filter_map(|p| p.trim().parse().ok())
        .collect();
    match wormtouch::figures::workprecision::mechanics_study(&presets, 10.0, &mut |_| {}) {
        Ok(points) => {
            println!("mechanics work-precision (library 0-10 um, 1 um steps):");
            for p in points {
                println!(
                    "  {:<10} wall {:>7.2} s  max force error {:.2e}  {}",
                    p.label, p.wall_s, p.error, p.detail
                );
            }
        }
        Err(e) => println!("mechanics work-precision failed: {e}"),
    }
}

criterion_group!(benches, work_precision_table, no_stress, library_fast);
criterion_main!(benches);
