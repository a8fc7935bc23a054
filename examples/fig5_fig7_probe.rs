//! The numbers behind the Fig 5D and Fig 7C notes of docs/VALIDATION.md (Figures):
//! - `fig5`: on-peaks (± SD of the realizations' peaks) of displacement-clamped steps to
//!   2–10 µm at each pressure (default 0.4 / 1.6 / 4 / 16 / 40 kPa, or a comma list);
//! - `fig4`: Fig 4D's pre-indented and standard on-peaks (Δ = 1–5 µm);
//! - `fig7`: the force–indentation curves of R_b = 3 / 5 / 10 µm at 40 kPa and the
//!   largest F/F_max difference against R_b = 5 µm over w₀ ≤ 10 / 8 / 6 µm.
//!
//! `[G1=1500] cargo run --release --example fig5_fig7_probe -- fig5|fig4|fig7 [PRESET] [N]
//! [p,p,...]` (the libraries go to the default figure cache).

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use wormtouch::figures::{FigureContext, FigureOptions, fig5, fig7};
use wormtouch::predict::speed::cpu_time_s;
use wormtouch::scene::MeshPreset;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let what = args.first().cloned().unwrap_or("fig5".into());
    let preset: MeshPreset = args.get(1).map_or("fast", |s| s.as_str()).parse().unwrap();
    let n: usize = args.get(2).map_or(8, |s| s.parse().unwrap());
    let ps: Vec<f64> = args.get(3).map_or(vec![0.4, 1.6, 4.0, 16.0, 40.0], |s| {
        s.split(',').map(|x| x.parse().unwrap()).collect()
    });
    let mut say = |m: &str| {
        if !m.contains("indent") {
            eprintln!("  {m}")
        }
    };
    let opts = FigureOptions {
        preset,
        realizations: n,
        cache_dir: wormtouch::mechanics::cache::cache_dir(None),
        w_max_um: 10.0,
        scene: None,
        ..FigureOptions::default()
    };
    let mut ctx = FigureContext::new(opts, &mut say);
    let t0 = std::time::Instant::now();
    let c0 = cpu_time_s();
    if what == "fig4" {
        let mut scene = ctx.scene();
        if let Ok(g1) = std::env::var("G1") {
            scene.channels.g1 = g1.parse().unwrap();
        }
        let pk = wormtouch::figures::fig4::pre_indent_peaks(&mut ctx, &scene, "probe")?;
        println!(
            "g1 {}: pre {:?} std {:?}",
            scene.channels.g1, pk.pre_on_pa, pk.std_on_pa
        );
    } else if what == "fig7" {
        let base = ctx.scene();
        let mut norms = Vec::new();
        for &rb in &fig7::BEAD_RADII_UM {
            let mut m = base.mechanics.clone();
            m.bead_radius_um = rb;
            let lib = ctx.library(&m, &format!("R_b {rb}"))?;
            let fmax = lib.force_un.iter().cloned().fold(0.0, f64::max);
            let last = *lib.force_un.last().unwrap();
            println!("R_b {rb}: F_max {fmax:.3} last {last:.3}");
            for (w, f) in lib.w_um.iter().zip(&lib.force_un) {
                print!("{w:.3}:{f:.3} ");
            }
            println!();
            norms.push((rb, lib.w_um.clone(), lib.force_un.clone()));
        }
        let (_, w5, f5) = norms[1].clone();
        for (rb, w, f) in &norms {
            assert_eq!(w.len(), w5.len());
            for wcut in [10.0, 8.0, 6.0] {
                let k = w.iter().position(|&x| x >= wcut - 1e-9).unwrap();
                let fm = f[..=k].iter().cloned().fold(0.0, f64::max);
                let fm5 = f5[..=k].iter().cloned().fold(0.0, f64::max);
                let mut worst = (0.0f64, 0.0);
                for j in 1..=k {
                    let d = (f[j] / fm - f5[j] / fm5).abs();
                    if d > worst.0 {
                        worst = (d, w[j]);
                    }
                }
                println!(
                    "R_b {rb} vs 5, w0 <= {wcut}: worst |diff| {:.4} at {:.2} µm",
                    worst.0, worst.1
                );
            }
        }
    } else {
        for &p in &ps {
            let mut scene = fig5::scene_at(&ctx, p);
            if let Ok(g1) = std::env::var("G1") {
                scene.channels.g1 = g1.parse().unwrap();
            }
            let lib = ctx.library(&scene.mechanics, &format!("p {p}"))?;
            print!(
                "p {p} kPa: F(8) {:.3} µN, n_w {} w_max {:.2};",
                lib.force_at(8.0),
                lib.w_um.len(),
                lib.max_depth_um()
            );
            for d in [2.0, 4.0, 6.0, 8.0, 10.0] {
                let st = fig5::displacement_stat(&mut ctx, &scene, d)?;
                print!(" {d}: {:.2} ± {:.2}", st.peak_pa, st.sd_pa);
            }
            println!();
        }
    }
    eprintln!(
        "wall {:.1} s, cpu {:.1} s",
        t0.elapsed().as_secs_f64(),
        cpu_time_s() - c0
    );
    Ok(())
}
