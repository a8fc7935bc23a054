use std::time::Instant;
use wormtouch::mechanics::reference::eq12_force_un;
use wormtouch::mechanics::solver::no_observer;
use wormtouch::mechanics::{IndentationModel, MeshParams, NewtonParams};
use wormtouch::scene::{MechanicsScene, MeshPreset};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let preset: MeshPreset = args
        .get(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(MeshPreset::Fast);
    let rb: f64 = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(10.0);
    let p: f64 = args.get(3).map(|s| s.parse().unwrap()).unwrap_or(40.0);
    let mut scene = MechanicsScene::default();
    scene.bead_radius_um = rb;
    scene.pressure_kpa = p;
    let mp = MeshParams::for_preset(preset, &scene);
    let t0 = Instant::now();
    let mut m =
        IndentationModel::new(&scene, &mp, &NewtonParams::default(), &mut no_observer()).unwrap();
    eprintln!(
        "setup {:.3}s {:?}",
        t0.elapsed().as_secs_f64(),
        m.mesh_info()
    );
    eprintln!(
        "R0 {:.4} t0 {:.4} L0 {:.2}",
        m.geometry.r0_um, m.geometry.t0_um, m.geometry.l0_um
    );
    let t1 = Instant::now();
    for k in 1..=10 {
        let w = k as f64;
        m.indent_to(w, &mut |pr: wormtouch::mechanics::Progress| {
            if k == 3 {
                eprint!("{:.2e} ", pr.residual_un);
            }
            wormtouch::mechanics::Control::Continue
        })
        .unwrap();
        let f = m.force_un();
        let f12 = eq12_force_un(p * 1e-3, 25.0, rb, w);
        let (_y, uz) = m.profile();
        eprintln!(
            "w {w:5.2} F {f:9.4} eq12 {f12:9.4} ratio {:.4} uz0 {:.4} t {:.3}",
            f / f12,
            uz[0],
            t1.elapsed().as_secs_f64()
        );
    }
    let r = &m.report;
    eprintln!(
        "iters {} time {:?} wall {:.3}",
        r.iterations(),
        r.time,
        r.wall_s
    );
    for s in r.steps.iter().filter(|s| s.stage == "indent") {
        eprint!("{}:{} ", s.iterations, s.active_contacts);
    }
    eprintln!();
}
