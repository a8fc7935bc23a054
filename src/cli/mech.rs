//! `wormtouch mech`: solve the mechanics of a scene and report geometry, force–indentation,
//! profiles, bulk modulus and convergence.

use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use wormtouch::mechanics::{self, Control, LibraryParams, Progress, cache};
use wormtouch::scene::{MeshPreset, Scene};

/// Arguments of `wormtouch mech`.
#[derive(Args, Debug)]
#[command(mut_arg("scene", |a| a.help("Scene file (TOML); without it, the default stiff-worm scene")))]
pub struct MechArgs {
    /// The scene.
    #[command(flatten)]
    pub scene: super::SceneArgs,
    /// Mesh preset (fast, standard, fine, reference); overrides the scene's.
    #[arg(long)]
    pub preset: Option<MeshPreset>,
    /// Deepest indentation to solve, µm.
    #[arg(long, default_value_t = 10.0)]
    pub w_max: f64,
    /// Spacing of the depth grid, µm.
    #[arg(long, default_value_t = 0.5)]
    pub w_step: f64,
    /// Print one JSON document on stdout.
    #[arg(long)]
    pub json: bool,
    /// The deformation library cache (`--cache DIR`).
    #[command(flatten)]
    pub cache: super::CacheArgs,
}

/// Runs `wormtouch mech`.
pub fn run(args: MechArgs) -> anyhow::Result<ExitCode> {
    let scene = match &args.scene.file {
        Some(path) => Scene::from_file(path)?,
        None => Scene::default(),
    };
    let mut m = scene.mechanics.clone();
    if let Some(p) = args.preset {
        m.preset = p;
    }
    let params = LibraryParams {
        depth_step_um: args.w_step,
        ..LibraryParams::default()
    };
    let bar = ProgressBar::new(1000);
    bar.set_style(
        ProgressStyle::with_template("{spinner} {msg} [{bar:30}] {elapsed}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let w_max = args.w_max;
    let mut observer = |p: Progress| {
        let frac = if p.stage == "indent" {
            p.load / w_max
        } else {
            0.0
        };
        bar.set_position((frac * 1000.0) as u64);
        bar.set_message(format!(
            "{} {:.2} it {} |R| {:.1e}",
            p.stage, p.load, p.iteration, p.residual_un
        ));
        Control::Continue
    };
    let result = mechanics::solve_scene(&m, w_max, &params, &mut observer)
        .with_context(|| format!("mechanics of scene {}", m_name(&args)))?;
    bar.finish_and_clear();
    let dir = cache::cache_dir(args.cache.dir());
    let file = cache::cache_file(&dir, &result.library.scene_key);
    // A cache that cannot be written is not fatal for a report; say so on stderr.
    if let Err(e) = cache::write(&file, &result.library) {
        eprintln!("wormtouch: warning: {e}");
    }
    let r = &result;
    let mech = &m;
    let eq23_p = mechanics::reference::eq23_forward(
        r.no_stress_um[0],
        r.no_stress_um[1],
        r.no_stress_um[2],
        mech.pressure_kpa * 1e-3,
        mech.youngs_modulus_mpa,
        mech.poisson_ratio,
    );
    let fi: Vec<serde_json::Value> = r
        .library
        .w_um
        .iter()
        .zip(&r.library.force_un)
        .map(|(w, f)| serde_json::json!({ "w_um": w, "force_un": f }))
        .collect();
    let profiles: Vec<serde_json::Value> = r
        .profiles
        .iter()
        .map(|p| serde_json::json!({ "w_um": p.w_um, "y_um": p.y_um, "uz_um": p.uz_um }))
        .collect();
    let y_half: Vec<serde_json::Value> = r
        .profiles
        .iter()
        .map(|p| serde_json::json!({ "w_um": p.w_um, "y_half_um": p.y_half_um() }))
        .collect();
    let energy_err = mechanics::study::trapezoid_error_pj(&r.energy);
    let energy: Vec<serde_json::Value> = r
        .energy
        .iter()
        .zip(&energy_err)
        .map(|(e, err)| {
            serde_json::json!({
                "w_um": e.w_um,
                "indenter_work_pj": e.indenter_work_pj,
                "strain_energy_pj": e.strain_energy_pj,
                "incremental_energy_pj": e.incremental_energy_pj,
                "pressure_work_pj": e.pressure_work_pj,
                "volume_change_um3": e.volume_change_um3,
                "balance_work_pj": e.balance_work_pj(),
                "trapezoid_error_pj": err,
            })
        })
        .collect();
    let doc = serde_json::json!({
        "preset": mech.preset.to_string(),
        "mesh": r.mesh,
        "no_stress": { "R0_um": r.no_stress_um[0], "t0_um": r.no_stress_um[1], "L0_um": r.no_stress_um[2] },
        "pressurized": { "R_um": r.pressurized_um[0], "t_um": r.pressurized_um[1], "L_um": r.pressurized_um[2] },
        "eq23_fit": {
            "R0_um": r.eq23_no_stress_um[0], "t0_um": r.eq23_no_stress_um[1], "L0_um": r.eq23_no_stress_um[2],
            "R_um": eq23_p.0, "t_um": eq23_p.1, "L_um": eq23_p.2,
        },
        "force_indentation": fi,
        "profiles": profiles,
        "y_half_um": y_half,
        "bulk_modulus_kpa": r.bulk_modulus_kpa,
        "energy": energy,
        "newton": {
            "steps": r.report.steps.len(),
            "iterations": r.report.iterations(),
            "max_residual": r.report.max_residual_un(),
            "converged": r.report.converged(),
            "time": r.report.time,
        },
        "cache_file": file.display().to_string(),
        "wall_s": r.wall_s,
    });
    if args.json {
        super::print_json(&doc)?;
    } else {
        println!(
            "mechanics, preset {}: {} elements, {} nodes, {} dofs",
            mech.preset, r.mesh.elements, r.mesh.nodes, r.mesh.dofs
        );
        println!(
            "stress-free  R0 {:.4} µm  t0 {:.4} µm  L0 {:.2} µm   (Eq 23: {:.4} {:.4} {:.2})",
            r.no_stress_um[0],
            r.no_stress_um[1],
            r.no_stress_um[2],
            r.eq23_no_stress_um[0],
            r.eq23_no_stress_um[1],
            r.eq23_no_stress_um[2]
        );
        println!(
            "pressurized  R  {:.4} µm  t  {:.4} µm  L  {:.2} µm   (Eq 23 from R0,t0,L0: {:.4} {:.4} {:.2})",
            r.pressurized_um[0],
            r.pressurized_um[1],
            r.pressurized_um[2],
            eq23_p.0,
            eq23_p.1,
            eq23_p.2
        );
        println!("bulk modulus {:.1} kPa", r.bulk_modulus_kpa);
        println!("  w0 µm   force µN   y_half µm");
        for (p, f) in r.profiles.iter().zip(&r.library.force_un) {
            let yh = p.y_half_um().map_or("-".to_string(), |v| format!("{v:.2}"));
            println!("  {:5.2}  {:9.4}  {yh}", p.w_um, f);
        }
        println!(
            "newton: {} steps, {} iterations, max residual {:.2e} µN, converged {}; wall {:.2} s",
            r.report.steps.len(),
            r.report.iterations(),
            r.report.max_residual_un(),
            r.report.converged(),
            r.wall_s
        );
        println!("library cached at {}", file.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn m_name(args: &MechArgs) -> String {
    args.scene
        .file
        .as_ref()
        .map_or("<default>".to_string(), |p| p.display().to_string())
}
