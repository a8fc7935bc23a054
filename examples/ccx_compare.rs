//! Our indentation solver side by side with CalculiX on the same mesh (issue #3).
//!
//! `cargo run --release --example ccx_compare -- [--preset fast|standard|fine]
//! [--rb UM] [--p KPA] [--w-max UM] [--penalty MPA_PER_UM] [--dir DIR]`
//!
//! Builds our model of the scene, indents it 1 µm at a time to `--w-max`, writes the
//! same problem as a CalculiX deck from our mesh (`wormtouch::mechanics::ccx`), runs
//! `ccx` on it, and prints F(w0) of both, their ratio, and the CPU time of each (our
//! process's own CPU time; ccx's from the kernel's accounting of the waited-for child,
//! all its threads). Fails with a clear message when `ccx` is not installed
//! (`apt-get install calculix-ccx`).

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use wormtouch::mechanics::ccx::{CcxOptions, forces_at_depths, parse_dat, write_deck};
use wormtouch::mechanics::solver::no_observer;
use wormtouch::mechanics::{IndentationModel, MeshParams, NewtonParams};
use wormtouch::scene::{MechanicsScene, MeshPreset};

/// (own CPU, waited-for children's CPU) of this process, seconds (Linux /proc).
fn cpu_s() -> (f64, f64) {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let f: Vec<&str> = s
        .rsplit(')')
        .next()
        .unwrap_or("")
        .split_whitespace()
        .collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    ((tick(11) + tick(12)) / 100.0, (tick(13) + tick(14)) / 100.0)
}

fn main() {
    if let Err(e) = run() {
        eprintln!("ccx_compare: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |k: &str| {
        args.iter()
            .position(|a| a == k)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let num = |k: &str, d: f64| -> Result<f64, String> {
        get(k).map_or(Ok(d), |v| v.parse().map_err(|e| format!("{k} {v}: {e}")))
    };
    let preset = match get("--preset").as_deref() {
        None | Some("standard") => MeshPreset::Standard,
        Some("fast") => MeshPreset::Fast,
        Some("fine") => MeshPreset::Fine,
        Some(o) => return Err(format!("--preset {o}: expected fast, standard or fine")),
    };
    let scene = MechanicsScene {
        bead_radius_um: num("--rb", 10.0)?,
        pressure_kpa: num("--p", 40.0)?,
        preset,
        ..MechanicsScene::default()
    };
    let w_max = num("--w-max", 10.0)?;
    let opts = CcxOptions {
        penalty_mpa_per_um: num("--penalty", CcxOptions::default().penalty_mpa_per_um)?,
        ..CcxOptions::default()
    };
    let dir = PathBuf::from(get("--dir").unwrap_or_else(|| "target/ccx_compare".into()));
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let which = Command::new("ccx").arg("-v").output();
    if which.is_err() {
        return Err("`ccx` not found on PATH: apt-get install calculix-ccx".into());
    }
    let depths: Vec<f64> = (1..=(w_max.round() as usize)).map(|k| k as f64).collect();

    // Ours: model from scratch (stress-free search, pressurization) and the indentation.
    let (c0, _) = cpu_s();
    let t0 = Instant::now();
    let mp = MeshParams::for_preset(preset, &scene);
    let mut model =
        IndentationModel::new(&scene, &mp, &NewtonParams::default(), &mut no_observer())
            .map_err(|e| format!("our model: {e}"))?;
    let mut ours = Vec::new();
    for &w in &depths {
        // on failure, report it and still run CalculiX on all depths (does it pass?)
        if let Err(e) = model.indent_to(w, &mut no_observer()) {
            println!("our solve: {e}");
            break;
        }
        ours.push(model.force_un());
    }
    let (c1, _) = cpu_s();
    let our_cpu = c1 - c0;
    let our_wall = t0.elapsed().as_secs_f64();

    // CalculiX on the same mesh.
    let deck = write_deck(
        &model,
        scene.youngs_modulus_mpa,
        scene.poisson_ratio,
        &depths,
        &opts,
    )?;
    let inp = dir.join("indent.inp");
    std::fs::write(&inp, &deck.inp).map_err(|e| format!("{}: {e}", inp.display()))?;
    let (_, k0) = cpu_s();
    let t1 = Instant::now();
    let out = Command::new("ccx")
        .arg("-i")
        .arg("indent")
        .current_dir(&dir)
        .output()
        .map_err(|e| format!("running ccx: {e}"))?;
    let ccx_wall = t1.elapsed().as_secs_f64();
    let (_, k1) = cpu_s();
    let ccx_cpu = k1 - k0;
    std::fs::write(dir.join("ccx_stdout.txt"), &out.stdout).ok();
    let dat_path = dir.join("indent.dat");
    let dat = std::fs::read_to_string(&dat_path).map_err(|e| {
        format!(
            "{}: {e}; ccx exit {:?}, see {}",
            dat_path.display(),
            out.status.code(),
            dir.join("ccx_stdout.txt").display()
        )
    })?;
    let records = parse_dat(&dat)?;
    let theirs = forces_at_depths(&deck, &records);
    println!(
        "scene: p {} kPa, R_b {} µm, preset {:?}; mesh {} elements ({} C3D20 nodes written), {} dofs",
        scene.pressure_kpa,
        scene.bead_radius_um,
        preset,
        deck.wall_elements,
        deck.wall_nodes,
        model.mesh_info().dofs
    );
    println!("penalty {} MPa/µm", opts.penalty_mpa_per_um);
    println!("w0_um  ours_uN  ccx_uN  ours/ccx");
    let theirs = match theirs {
        Ok(t) => t,
        Err(e) => {
            for (w, f) in depths.iter().zip(&ours) {
                println!("{w:5.1}  {f:8.4}");
            }
            return Err(format!(
                "{e} (ccx exit {:?}; stdout in {})",
                out.status.code(),
                dir.join("ccx_stdout.txt").display()
            ));
        }
    };
    for (k, (w, g)) in depths.iter().zip(&theirs).enumerate() {
        match ours.get(k) {
            Some(f) => println!("{w:5.1}  {f:8.4}  {g:8.4}  {:.4}", f / g),
            None => println!("{w:5.1}  (none)  {g:8.4}"),
        }
    }
    println!(
        "CPU: ours {our_cpu:.2} s (wall {our_wall:.2} s), ccx {ccx_cpu:.2} s (wall {ccx_wall:.2} s), ratio {:.1}×",
        ccx_cpu / our_cpu.max(1e-9)
    );
    Ok(())
}
