//! Probe of one mechanics library solve: per-step Newton iterations, the time split and
//! the process CPU time (getrusage). `cargo run --release --example mech_probe -- fast 1.0`

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use wormtouch::mechanics::solver::no_observer;
use wormtouch::mechanics::{LibraryParams, solve_scene};
use wormtouch::scene::{MechanicsScene, MeshPreset};

use wormtouch::predict::speed::cpu_time_s as cpu_s;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let preset: MeshPreset = a.get(1).map_or("fast", |s| s).parse().unwrap();
    let step: f64 = a.get(2).map_or(1.0, |s| s.parse().unwrap());
    let mut scene = MechanicsScene {
        preset,
        ..MechanicsScene::default()
    };
    if let Ok(p) = std::env::var("PRESSURE_KPA") {
        scene.pressure_kpa = p.parse().unwrap();
    }
    if let Ok(b) = std::env::var("BEAD_UM") {
        scene.bead_radius_um = b.parse().unwrap();
    }
    let mut params = LibraryParams {
        depth_step_um: step,
        ..LibraryParams::default()
    };
    if let (Ok(h0), Ok(g)) = (std::env::var("H0"), std::env::var("GROWTH")) {
        let mut mp = wormtouch::mechanics::MeshParams::for_preset(preset, &scene);
        mp.h0_um = h0.parse().unwrap();
        mp.growth = g.parse().unwrap();
        params.mesh = Some(mp);
    }
    if let Ok(h) = std::env::var("HALF_LENGTH") {
        let mut mp = wormtouch::mechanics::MeshParams::for_preset(preset, &scene);
        mp.half_length_um = Some(h.parse().unwrap());
        params.mesh = Some(mp);
    }
    if std::env::var("PHASES").is_ok() {
        use wormtouch::mechanics::{IndentationModel, MeshParams, NewtonParams};
        let mp = MeshParams::for_preset(preset, &scene);
        let c = cpu_s();
        let mut m =
            IndentationModel::new(&scene, &mp, &NewtonParams::default(), &mut no_observer())
                .unwrap();
        println!(
            "phase new (no-stress + mesh + re-equilibrate): cpu {:.3}",
            cpu_s() - c
        );
        println!("  ring time split {:?}", m.geometry.ring.report.time);
        m.step_um = step;
        let mut w = 0.0;
        while w < 10.0 - 1e-9 {
            w += step;
            let c = cpu_s();
            let mut trace = String::new();
            m.indent_to(w, &mut |p: wormtouch::mechanics::Progress| {
                trace += &format!(" {:.1e}", p.residual_un);
                wormtouch::mechanics::Control::Continue
            })
            .unwrap();
            if std::env::var("TRACE").is_ok() {
                println!("w {w}: {trace}");
            }
            print!("{w}:{:.3} ", cpu_s() - c);
        }
        println!();
        println!("  total split {:?}", m.report.time);
    }
    let c0 = cpu_s();
    let t0 = std::time::Instant::now();
    let r = solve_scene(&scene, 10.0, &params, &mut no_observer()).unwrap();
    let (cpu, wall) = (cpu_s() - c0, t0.elapsed().as_secs_f64());
    for s in &r.report.steps {
        println!(
            "{:<12} {:8.3} it {:3} res {:.2e} conv {} act {}",
            s.stage, s.load, s.iterations, s.residual_un, s.converged, s.active_contacts
        );
    }
    println!("{:?}", r.mesh);
    println!("{:?}", r.report.time);
    println!("cpu {cpu:.3} s wall {wall:.3} s");
    if let Ok(path) = std::env::var("OUT_JSON") {
        let doc = serde_json::json!({
            "preset": preset.to_string(),
            "mesh": r.mesh,
            "cpu_s": cpu,
            "wall_s": wall,
            "time": r.report.time,
            "w_um": r.library.w_um,
            "force_un": r.library.force_un,
            "profiles": r.profiles,
            "iterations": r.report.iterations(),
            "converged": r.report.converged(),
        });
        std::fs::write(path, serde_json::to_string(&doc).unwrap()).unwrap();
    }
    for (w, f) in r.library.w_um.iter().zip(&r.library.force_un) {
        print!("{w}:{f:.5} ");
    }
    println!();
}
