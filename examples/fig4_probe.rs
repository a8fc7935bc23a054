//! Why Fig 4D's ordering depends on g1 (docs/channels.md, "Calibration"): the figure's
//! pre-indented and standard families through the figure pipeline, the per-channel
//! tangential stretch |Δγ_t| of the relative steps, and, for Δ = 1 µm, each channel's
//! conducting fraction at the on-peak against its stretch.
//!
//! `[N=8] cargo run --release --example fig4_probe -- [g0=7.2] [g1=1500] [tau=1.4]`
//! (the fast-preset library is cached in /tmp/wormtouch-fig4-probe).

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use wormtouch::figures::{FigureContext, FigureOptions, fig4};
use wormtouch::predict::{PeakKind, PredictOptions, predict_sweep};
use wormtouch::rig::CommandFilter;
use wormtouch::scene::MeshPreset;

fn main() -> anyhow::Result<()> {
    let dir = std::path::PathBuf::from("/tmp/wormtouch-fig4-probe");
    let mut quiet = |_: &str| {};
    let opts = FigureOptions {
        preset: MeshPreset::Fast,
        realizations: std::env::var("N").map_or(8, |v| v.parse().unwrap()),
        cache_dir: dir.clone(),
        w_max_um: 10.0,
        scene: None,
        ..FigureOptions::default()
    };
    let mut ctx = FigureContext::new(opts, &mut quiet);
    let mut scene = ctx.scene();
    for a in std::env::args().skip(1) {
        let (k, v) = a
            .split_once('=')
            .ok_or_else(|| anyhow::anyhow!("expected NAME=VALUE, got {a}"))?;
        let v: f64 = v.parse()?;
        match k {
            "g0" => scene.channels.g0 = v,
            "g1" => scene.channels.g1 = v,
            "tau" => scene.channels.tau_ms = v,
            _ => anyhow::bail!("unknown parameter {k}"),
        }
    }
    let nr = scene.channels.realizations;
    let t = std::time::Instant::now();
    let lib = ctx.library(&scene.mechanics, "stiff")?;
    eprintln!(
        "lib {:?} depths {:?}",
        t.elapsed(),
        &lib.w_um[..lib.w_um.len().min(50)]
    );
    let mut c = vec![0.0; 500];
    c.extend(std::iter::repeat_n(10.0, 3000));
    c.extend(std::iter::repeat_n(0.0, 3000));
    let w = CommandFilter::new(2500.0, 8, 1e4)?.filter(&c);
    for md in [None, Some(lib.max_depth_um())] {
        let mut o = PredictOptions::default();
        o.ensemble.max_depth_um = md;
        let p = predict_sweep(&scene, lib.clone(), &w, 1e4, &o)?;
        let on = p.peaks.iter().find(|q| q.kind == PeakKind::On).unwrap();
        println!(
            "10um step max_depth {md:?}: on {:.2} (base {:.2}) window {:.2}",
            on.current_pa,
            on.baseline_pa,
            wormtouch::figures::fig3::window_peak(&p, 50.0, 350.0)
        );
    }
    {
        use wormtouch::channels::{frame::carried_filament, population::draw};
        let phi = scene.neuron.angle_deg.to_radians();
        for d in [1.0, 2.0, 3.0, 5.0] {
            let mut acc = [[0.0f64; 3]; 2];
            for r in 0..nr as u64 {
                for c in draw(&scene, r)? {
                    let g0 = nalgebra::Vector3::new(c.gamma0[0], c.gamma0[1], c.gamma0[2]);
                    let g = |w: f64| {
                        carried_filament(&lib.gradient(w, c.y_um, phi), phi, c.theta_rad, &g0)
                    };
                    for (k, base) in [0.0, 5.0].into_iter().enumerate() {
                        let dg = g(base + d) - g(base);
                        let s = (dg[0] * dg[0] + dg[1] * dg[1]).sqrt();
                        acc[k][0] += s;
                        acc[k][1] = acc[k][1].max(s);
                        acc[k][2] += if s > 0.5 * scene.channels.g0 / scene.channels.g1 {
                            1.0
                        } else {
                            0.0
                        };
                    }
                }
            }
            println!(
                "Δ {d}: std Σs {:.4} max {:.4} n>s_h/2 {} | pre Σs {:.4} max {:.4} n>s_h/2 {}",
                acc[0][0], acc[0][1], acc[0][2], acc[1][0], acc[1][1], acc[1][2]
            );
        }
    }
    {
        use wormtouch::channels::{frame::carried_filament, population::draw};
        use wormtouch::predict::Predictor;
        let phi = scene.neuron.angle_deg.to_radians();
        let e = wormtouch::channels::GatingParams::from_scene(&scene.channels)
            .equilibrium(scene.channels.g0);
        let rest = e[2] + scene.channels.i_sub_ratio * e[1];
        let (pre, _) = ctx.sweeps(&scene, "pre_indent_steps.toml")?;
        let (std, _) = ctx.sweeps(&scene, "no_pre_indent_steps.toml")?;
        for (name, w, base) in [("std", &std[0], 0.0), ("pre", &pre[0], 5.0)] {
            let p = predict_sweep(&scene, lib.clone(), w, 1e4, &PredictOptions::default())?;
            let i_peak = (6000..9000)
                .max_by(|&a, &b| {
                    (-p.current_mean_pa[a])
                        .partial_cmp(&-p.current_mean_pa[b])
                        .unwrap()
                })
                .unwrap();
            let mut pr = Predictor::new(&scene, lib.clone(), 1e4, PredictOptions::default())?;
            pr.push(&w[..5990]);
            let mut best: Vec<Vec<f64>> = (0..nr)
                .map(|r| vec![0.0; pr.channel_open(r).len()])
                .collect();
            for i in 5990..6100 {
                pr.push(&w[i..i + 1]);
                for (r, row) in best.iter_mut().enumerate() {
                    for (b, o) in row.iter_mut().zip(pr.channel_open(r)) {
                        *b = b.max(o.open_fraction);
                    }
                }
            }
            let mut pr = Predictor::new(&scene, lib.clone(), 1e4, PredictOptions::default())?;
            pr.push(&w[..=i_peak]);
            let mut rows = Vec::new();
            let mut tot = 0.0;
            for r in 0..nr {
                let chans = draw(&scene, r as u64)?;
                for (c, o) in chans.iter().zip(pr.channel_open(r)) {
                    let g0 = nalgebra::Vector3::new(c.gamma0[0], c.gamma0[1], c.gamma0[2]);
                    let g = |w: f64| {
                        carried_filament(&lib.gradient(w, c.y_um, phi), phi, c.theta_rad, &g0)
                    };
                    let dg = g(base + 1.0) - g(base);
                    let s = (dg[0] * dg[0] + dg[1] * dg[1]).sqrt();
                    tot += o.open_fraction - rest;
                    rows.push((
                        s,
                        o.open_fraction,
                        c.y_um,
                        r,
                        best[r][rows
                            .iter()
                            .filter(|q: &&(f64, f64, f64, usize, f64)| q.3 == r)
                            .count()],
                    ));
                }
            }
            rows.sort_by(|a, b| b.0.partial_cmp(&a.0).unwrap());
            println!(
                "{name}: peak at {} ms, I {:.2}, Σ(open-rest) {:.3}",
                i_peak as f64 / 10.0,
                p.current_mean_pa[i_peak],
                tot
            );
            for r in rows.iter().filter(|r| r.0 < 0.03).take(12) {
                println!(
                    "   s {:.4} open {:.3} max {:.3} y {:.1} real {}",
                    r.0, r.1, r.4, r.2, r.3
                );
            }
            let above: f64 = rows
                .iter()
                .filter(|r| r.0 > 0.5 * scene.channels.g0 / scene.channels.g1)
                .map(|r| r.1)
                .sum();
            println!(
                "   Σ open of s > s_h/2: {above:.2} over {}",
                rows.iter()
                    .filter(|r| r.0 > 0.5 * scene.channels.g0 / scene.channels.g1)
                    .count()
            );
        }
    }
    let pk = fig4::pre_indent_peaks(&mut ctx, &scene, "probe")?;
    println!(
        "pre on  {:?}",
        pk.pre_on_pa
            .iter()
            .map(|x| (x * 100.0).round() / 100.0)
            .collect::<Vec<_>>()
    );
    println!(
        "std on  {:?}",
        pk.std_on_pa
            .iter()
            .map(|x| (x * 100.0).round() / 100.0)
            .collect::<Vec<_>>()
    );
    println!(
        "pre off {:?}",
        pk.pre_off_pa
            .iter()
            .map(|x| (x * 100.0).round() / 100.0)
            .collect::<Vec<_>>()
    );
    println!(
        "std off {:?}",
        pk.std_off_pa
            .iter()
            .map(|x| (x * 100.0).round() / 100.0)
            .collect::<Vec<_>>()
    );
    Ok(())
}
