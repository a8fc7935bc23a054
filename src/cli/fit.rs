//! `wormtouch fit`: fit the model to measurements. `fit pressure DATA`: the internal
//! pressure p of a worm (optionally E) from a force–indentation series (a CSV, or the
//! force trace of a recording read at the plateau of each held step), with a 95 %
//! profile-likelihood interval, through a cached grid of curves over p. `fit channels REC`:
//! the channel model's gating parameters from a recorded current, per realization of the
//! population, then averaged (docs/fit.md).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use wormtouch::analysis::Exclusions;
use wormtouch::figures::{Legend, Mark, Panel, Series, plot};
use wormtouch::fit::grid::{self, GridProgress};
use wormtouch::fit::pressure::fit_pressure;
use wormtouch::fit::{
    FitError, FitOptions, ForceData, ForceGrid, FreeParams, GridSpec, PlateauParams, PressureFit,
    RecordedForce,
};
use wormtouch::mechanics::{Control, cache};
use wormtouch::scene::{MeshPreset, Scene};
use wormtouch::sources::{open_recording, sniff_format};

/// Arguments of `wormtouch fit`.
#[derive(Args, Debug)]
pub struct FitArgs {
    #[command(subcommand)]
    command: FitCommand,
}

#[derive(Subcommand, Debug)]
enum FitCommand {
    /// Fit the internal pressure p (optionally E) to a force–indentation series.
    ///
    /// DATA is a CSV with the header `w_um,force_un` or `w_um,force_un,sd_un` (depth from
    /// first contact, bead force, and optionally each force's SD), or a recording (MCAP
    /// session, Patchmaster bundle, NWB file: by extension or by its first bytes) with a
    /// force trace (unit N): each held step of each included sweep of --series gives one
    /// point, the mean depth and force over the last half of the hold where the depth is
    /// steady, both counted from the rest before the first step. The other mechanics
    /// come from the scene (default: the paper's stiff worm, standard mesh). The first fit
    /// of a scene solves a grid of force–indentation curves over p (log-spaced,
    /// 0.04–80 kPa by default) and caches it; later fits take well under a second.
    /// Prints p with its 95 % profile-likelihood interval (χ² cut with an sd column, F
    /// form with σ from the residuals without), the residual and the convergence.
    /// Exit 1 when the fit fails (no convergence, p at the grid's edge), 2 for bad input.
    Pressure(PressureArgs),
    /// Fit the channel model's parameters to a recorded current.
    ///
    /// The objective is the least-squares distance between the predicted and the recorded
    /// current over every sample of the included sweeps of the series (sweeps in the
    /// recording's `.exclude` sidecar are left out), both leak-subtracted (the mean of the
    /// first 50 ms, or up to the first stimulus). The stimulus is the one `predict` and
    /// `replay` use: the recorded command (or the rebuilt stimulator output) on the rig.
    /// As in the paper (Appendix 12), each realization of the channel population is fitted
    /// alone (Levenberg–Marquardt from the scene's values, the paper's means by default,
    /// within the bounds b, d ∈ [−1, 0], a, i_s/i_o ∈ [0, 1], rates and τ > 0), then the
    /// realizations are averaged. Prints the parameter table (mean, standard error from the
    /// Jacobian, spread across realizations, 95 % interval), the RMS residual, and each
    /// realization's convergence; writes the fitted scene (ready for `replay --scene`,
    /// `preview --scene`) and, with --plot, recorded against fitted current per sweep.
    /// Exit 1 when no realization converges, 2 for bad input.
    Channels(ChannelsArgs),
}

/// Arguments of `wormtouch fit channels`.
#[derive(Args, Debug)]
#[command(mut_arg("scene", |a| a.help("Scene file (TOML): the mechanics, the neuron, the population and the starting values. Default: the scene the recording attaches (the demo's model), else the default scene.")))]
pub struct ChannelsArgs {
    /// The recording (Patchmaster bundle or MCAP session).
    pub recording: PathBuf,
    /// The series to fit: `S` (within --cell) or `G.S`; repeat to fit several series of
    /// one cell together (default 1.1).
    #[arg(long, value_name = "S|G.S")]
    pub series: Vec<String>,
    /// The cell (Patchmaster group) of a bare --series S, from 1 (default 1).
    #[arg(long, alias = "group", value_name = "G")]
    pub cell: Option<usize>,
    /// How the recording's traces are read.
    #[command(flatten)]
    pub rig: super::RigArgs,
    /// The scene (`--scene`).
    #[command(flatten)]
    pub scene: super::SceneArgs,
    /// The parameters to fit, from g0, g1, tau, r_cs, b, r_so, d, a, is_io.
    #[arg(long, default_value = "g0,g1,tau,r_cs,r_so")]
    pub free: String,
    /// Realizations of the population, each fitted alone, then averaged.
    #[arg(long, default_value_t = 8, value_name = "N")]
    pub realizations: usize,
    /// What is fitted: `per-realization` (each realization's current alone, then the
    /// estimates averaged, as the paper did) or `ensemble` (the mean current over the
    /// realizations, what `predict` overlays, with one parameter set).
    #[arg(long, default_value = "per-realization", value_name = "MODE")]
    pub mode: wormtouch::fit::channels::FitMode,
    /// Most model evaluations per free parameter + 1 before a realization's fit gives up
    /// and is reported as not converged (MINPACK's maxfev = patience (n + 1)).
    #[arg(long, default_value_t = 30, value_name = "N")]
    pub patience: usize,
    /// Use the exact channel settings (no error budget on the skipping rules) for every
    /// prediction; slower. Default: the error-budgeted settings (≤ 0.01 pA per
    /// realization).
    #[arg(long)]
    pub exact: bool,
    /// Print one JSON document on stdout.
    #[arg(long)]
    pub json: bool,
    /// Draw recorded against fitted current per sweep to this PNG (an SVG beside it).
    #[arg(long, value_name = "OUT.png")]
    pub plot: Option<PathBuf>,
    /// Write the fitted scene here (default: `<recording stem>-<G>.<S>-fit.toml` in the
    /// current directory).
    #[arg(long, value_name = "FILE")]
    pub save_scene: Option<PathBuf>,
    /// The deformation library cache (`--cache DIR`).
    #[command(flatten)]
    pub cache: super::CacheArgs,
}

/// Arguments of `wormtouch fit pressure`.
#[derive(Args, Debug)]
#[command(mut_arg("scene", |a| a.help("Scene file (TOML) for the other mechanics; default the scene a recording attaches, else the stiff-worm scene.")))]
struct PressureArgs {
    /// Force–indentation CSV (`w_um,force_un[,sd_un]`) or a recording with a force trace.
    data: PathBuf,
    /// Of a recording: the series to read, `S` (within --cell) or `G.S`; repeat to pool
    /// several series of one worm (default 1.1).
    #[arg(long, value_name = "S|G.S")]
    series: Vec<String>,
    /// Of a recording: the cell (Patchmaster group) of a bare --series S, from 1
    /// (default 1).
    #[arg(long, alias = "group", value_name = "G")]
    cell: Option<usize>,
    /// Of a recording: how its traces are read (`--trace force=N` names the force trace).
    #[command(flatten)]
    rig: super::RigArgs,
    /// Of a recording: what gives the depth (default: the photodiode when the recording
    /// carries a fitted photodiode calibration, else the command).
    #[arg(long, value_enum)]
    drive: Option<super::predict::Drive>,
    /// The scene (`--scene`).
    #[command(flatten)]
    scene: super::SceneArgs,
    /// Mesh preset (fast, standard, fine, reference); overrides the scene's.
    #[arg(long)]
    preset: Option<MeshPreset>,
    /// Free parameters: `p` or `p,E`.
    #[arg(long, default_value = "p", value_parser = parse_free)]
    free: FreeParams,
    /// Lowest pressure of the grid, kPa.
    #[arg(long, default_value_t = 0.04)]
    p_min: f64,
    /// Highest pressure of the grid, kPa.
    #[arg(long, default_value_t = 80.0)]
    p_max: f64,
    /// Grid curves per decade of p.
    #[arg(long, default_value_t = 8)]
    per_decade: usize,
    /// Deepest depth of the grid, µm (default: 12, or the data's deepest rounded up to
    /// an even number of µm).
    #[arg(long)]
    w_max: Option<f64>,
    /// Print one JSON document on stdout.
    #[arg(long)]
    json: bool,
    /// Draw the fitted curve over the data to this PNG (an SVG is written beside it).
    #[arg(long, value_name = "OUT.png")]
    plot: Option<PathBuf>,
    /// The deformation library cache (`--cache DIR`).
    #[command(flatten)]
    cache: super::CacheArgs,
}

fn parse_free(s: &str) -> Result<FreeParams, String> {
    let names: Vec<String> = s
        .split(',')
        .map(|v| v.trim().to_ascii_lowercase())
        .collect();
    match names
        .iter()
        .map(String::as_str)
        .collect::<Vec<_>>()
        .as_slice()
    {
        ["p"] => Ok(FreeParams::P),
        ["p", "e"] | ["e", "p"] => Ok(FreeParams::PE),
        _ => Err(format!("{s:?}: expected `p` or `p,E`")),
    }
}

/// Runs `wormtouch fit ...`.
pub fn run(args: FitArgs) -> anyhow::Result<ExitCode> {
    match args.command {
        FitCommand::Pressure(a) => run_pressure(a),
        FitCommand::Channels(a) => super::fit_channels::run(a),
    }
}

/// Whether DATA is a recording: by its extension (`.mcap`, `.dat`, `.nwb`), else by its
/// first bytes; anything else is read as CSV.
fn is_recording(path: &Path) -> bool {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    match ext.as_deref() {
        Some("csv") => false,
        Some("mcap" | "dat" | "nwb") => true,
        _ => sniff_format(path).is_some(),
    }
}

/// The force–indentation series of a recording (docs/fit.md, "From a recording"), and
/// the scene to fit it with.
fn read_recording_data(args: &PressureArgs) -> anyhow::Result<(RecordedForce, Scene, String)> {
    let addresses = super::series_addresses(&args.series, args.cell)?;
    if let Some(path) = &args.scene.file {
        Scene::from_file(path)?; // bad input before the recording is read
    }
    let file = args.data.display().to_string();
    let plain = open_recording(&args.data)?;
    let (scene, origin) =
        super::replay::replay_scene(args.scene.file.as_deref(), &args.data, &plain)?;
    drop(plain);
    let (recording, rig) = args.rig.read(&args.data, &scene.rig)?;
    let exclusions = Exclusions::load_for(&recording, &args.data)?;
    let drive = args
        .drive
        .map_or(rig.default_drive(), wormtouch::stimulus::Drive::from);
    let recorded = ForceData::from_recording(
        &recording,
        &file,
        &addresses,
        &rig,
        drive,
        &exclusions,
        &PlateauParams::default(),
    )?;
    Ok((recorded, scene, origin.label()))
}

fn run_pressure(args: PressureArgs) -> anyhow::Result<ExitCode> {
    let recording = is_recording(&args.data);
    if !recording {
        let given: Vec<&str> = [
            (!args.series.is_empty(), "--series"),
            (args.cell.is_some(), "--cell"),
            (args.rig.rig.is_some(), "--rig"),
            (args.rig.trace.is_some(), "--trace"),
            (args.drive.is_some(), "--drive"),
        ]
        .into_iter()
        .filter_map(|(g, name)| g.then_some(name))
        .collect();
        if !given.is_empty() {
            bail!(
                "{}: {} read a recording, and this is a CSV (a recording is an MCAP session, \
                 a Patchmaster bundle or an NWB file)",
                args.data.display(),
                given.join(", ")
            );
        }
    }
    let (data, recorded, scene, scene_origin) = if recording {
        let (r, scene, origin) = read_recording_data(&args)?;
        (r.data.clone(), Some(r), scene, Some(origin))
    } else {
        let scene = match &args.scene.file {
            Some(path) => Scene::from_file(path)?,
            None => Scene::default(),
        };
        (ForceData::from_file(&args.data)?, None, scene, None)
    };
    let mut mech = scene.mechanics.clone();
    if let Some(p) = args.preset {
        mech.preset = p;
    }
    if args.free == FreeParams::PE && mech.atmospheric_kpa != 0.0 {
        anyhow::bail!(
            "--free p,E needs atmospheric_kpa = 0 (the scene has {} kPa): the grid's E scaling holds only when every pressure scales with E",
            mech.atmospheric_kpa
        );
    }
    let w_cap = 0.8 * mech.outer_radius_um;
    let deepest = data.max_depth_um();
    let w_max = match args.w_max {
        Some(w) => w,
        None if deepest <= 12.0 => 12.0,
        None => (2.0 * (deepest / 2.0).ceil()).min(w_cap),
    };
    if deepest > w_max {
        anyhow::bail!(
            "{}: depth {deepest} µm is deeper than the grid's {w_max} µm (the mechanics reaches at most 0.8 R_out = {w_cap:.1} µm)",
            args.data.display()
        );
    }
    let spec = GridSpec {
        p_min_kpa: args.p_min,
        p_max_kpa: args.p_max,
        per_decade: args.per_decade,
        w_max_um: w_max,
        ..GridSpec::default()
    };
    spec.validate(&mech)?;
    let dir = cache::cache_dir(args.cache.dir());
    let (grid, cached) = grid_with_progress(&mech, &spec, &dir)?;
    let opts = FitOptions {
        free: args.free,
        ..FitOptions::default()
    };
    let grid_doc = serde_json::json!({
        "file": grid::grid_file(&dir, &grid.key).display().to_string(),
        "cached": cached,
        "curves": grid.p_kpa.len(),
        "p_min_kpa": grid.p_min_kpa(),
        "p_max_kpa": grid.p_max_kpa(),
        "w_max_um": grid.w_max_um(),
        "preset": mech.preset.to_string(),
        "youngs_modulus_mpa": grid.youngs_modulus_mpa,
    });
    let fit = match fit_pressure(&data, &grid, &opts) {
        Ok(f) => f,
        Err(e @ FitError::BadData { .. }) => return Err(e.into()),
        Err(e) => {
            let status = match &e {
                FitError::NotConverged { .. } => "not_converged",
                _ => "at_grid_edge",
            };
            if args.json {
                super::print_json(&serde_json::json!({
                    "status": status,
                    "message": e.to_string(),
                    "data": data.source,
                    "recording": recorded.as_ref().map(recording_doc),
                    "grid": grid_doc,
                }))?;
            }
            eprintln!("wormtouch: fit failed: {e}");
            return Ok(ExitCode::from(1));
        }
    };
    let mut files = Vec::new();
    if let Some(out) = &args.plot {
        files = draw(out, &data, &grid, &fit)?;
    }
    if args.json {
        super::print_json(&serde_json::json!({
            "status": "ok",
            "fit": fit,
            "recording": recorded.as_ref().map(|r| {
                let mut doc = recording_doc(r);
                doc["scene"] = serde_json::json!(scene_origin);
                doc
            }),
            "grid": grid_doc,
            "files": files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>(),
        }))?;
    } else {
        print_human(&data, &fit, &grid, cached, &mech.preset.to_string());
        if let Some(r) = &recorded {
            print_points(r, &fit, scene_origin.as_deref().unwrap_or("default scene"));
        }
        for f in &files {
            println!("wrote {}", f.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// What was read from a recording: each point with its sweep and plateau window, the
/// holds and sweeps that gave none, the depth and force sources.
fn recording_doc(r: &RecordedForce) -> serde_json::Value {
    serde_json::json!({
        "depth_source": r.depth_source,
        "force_trace": r.force_trace,
        "points": r.points.iter().map(|p| serde_json::json!({
            "sweep": p.sweep,
            "cell": p.key.0,
            "series": p.key.1,
            "sweep_number": p.key.2,
            "hold": p.plateau.hold,
            "window_ms": [p.plateau.start_ms, p.plateau.end_ms],
            "samples": p.plateau.samples,
            "w_um": p.plateau.depth_um,
            "force_un": p.plateau.force_n * 1e6,
            "force_sd_un": p.plateau.force_sd_n * 1e6,
            "drift_um": p.plateau.drift_um,
        })).collect::<Vec<_>>(),
        "skipped_holds": r.skipped.iter().map(|s| serde_json::json!({
            "sweep": s.sweep,
            "hold": s.hold.hold,
            "window_ms": [s.hold.start_ms, s.hold.end_ms],
            "reason": s.hold.reason,
        })).collect::<Vec<_>>(),
        "left_out": r.left_out.iter().map(|(sweep, reason)| serde_json::json!({
            "sweep": sweep,
            "reason": reason,
        })).collect::<Vec<_>>(),
    })
}

fn print_points(r: &RecordedForce, fit: &PressureFit, scene: &str) {
    println!(
        "recording: depth from the {}, force from trace {:?}; {scene}",
        r.depth_source, r.force_trace
    );
    println!("  sweep                       hold  window ms        w µm    F µN   fit µN");
    for (p, f) in r.points.iter().zip(&fit.fitted_un) {
        println!(
            "  {:<27} {:>4}  {:>6.1}–{:<6.1} {:>8.3} {:>7.4} {:>8.4}",
            p.sweep,
            p.plateau.hold,
            p.plateau.start_ms,
            p.plateau.end_ms,
            p.plateau.depth_um,
            p.plateau.force_n * 1e6,
            f
        );
    }
    for s in &r.skipped {
        println!(
            "  skipped {} hold {}: {}",
            s.sweep, s.hold.hold, s.hold.reason
        );
    }
    for (sweep, reason) in &r.left_out {
        println!("  left out {sweep}: {reason}");
    }
}

fn grid_with_progress(
    mech: &wormtouch::scene::MechanicsScene,
    spec: &GridSpec,
    dir: &Path,
) -> anyhow::Result<(ForceGrid, bool)> {
    let n = spec.pressures_kpa().len() as u64;
    let bar = ProgressBar::new(n * 1000);
    bar.set_style(
        ProgressStyle::with_template("{spinner} force grid {msg} [{bar:30}] {elapsed}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let w_max = spec.w_max_um;
    let mut observer = |g: GridProgress| {
        let frac = if g.inner.stage == "indent" {
            (g.inner.load / w_max).clamp(0.0, 1.0)
        } else {
            0.0
        };
        bar.set_position(g.curve as u64 * 1000 + (frac * 1000.0) as u64);
        bar.set_message(format!(
            "curve {}/{} p = {:.3} kPa {} {:.2}",
            g.curve + 1,
            g.curves,
            g.p_kpa,
            g.inner.stage,
            g.inner.load
        ));
        Control::Continue
    };
    let r = grid::load_or_build(mech, spec, dir, &mut observer).context("mechanics of the grid");
    bar.finish_and_clear();
    r
}

fn interval_text(e: &wormtouch::fit::pressure::Estimate, unit: &str) -> String {
    let lo = e.lower.map_or_else(
        || format!("< {:.4}", e.open_below.unwrap_or(0.0)),
        |v| format!("{v:.4}"),
    );
    let hi = e.upper.map_or_else(
        || format!("> {:.4}", e.open_above.unwrap_or(0.0)),
        |v| format!("{v:.4}"),
    );
    format!("{:.4} {unit}, 95 % interval [{lo}, {hi}] {unit}", e.value)
}

fn print_human(data: &ForceData, fit: &PressureFit, grid: &ForceGrid, cached: bool, preset: &str) {
    println!(
        "fit pressure: {} ({} points, {})",
        data.source,
        fit.points,
        if data.sd_un.is_some() {
            "sd_un column: weighted"
        } else {
            "no sd column: equal weights, σ from the residuals"
        }
    );
    println!(
        "grid: {} curves, p {}–{} kPa, depths 0–{} µm, preset {preset}, E₀ = {} MPa ({})",
        grid.p_kpa.len(),
        grid.p_min_kpa(),
        grid.p_max_kpa(),
        grid.w_max_um(),
        grid.youngs_modulus_mpa,
        if cached {
            "cached"
        } else {
            "built now, cached"
        }
    );
    println!("p = {}", interval_text(&fit.p_kpa, "kPa"));
    match &fit.e_mpa {
        Some(e) => println!("E = {}", interval_text(e, "MPa")),
        None => println!("E = {} MPa (fixed, from the scene)", fit.e_scene_mpa),
    }
    println!("interval: {}", fit.interval.description);
    match (fit.weighted_rms, fit.sigma_est_un) {
        (Some(w), _) => println!(
            "residual: RMS {:.4} µN, weighted RMS {w:.3} (χ² = {:.2} on {} dof)",
            fit.rms_un, fit.s_min, fit.dof
        ),
        (None, Some(s)) => println!(
            "residual: RMS {:.4} µN, σ estimated {s:.4} µN on {} dof",
            fit.rms_un, fit.dof
        ),
        _ => println!("residual: RMS {:.4} µN", fit.rms_un),
    }
    println!(
        "convergence: {} ({} iterations, {} evaluations): {}",
        if fit.convergence.converged {
            "converged"
        } else {
            "NOT converged"
        },
        fit.convergence.iterations,
        fit.convergence.evaluations,
        fit.convergence.reason
    );
    for w in &fit.warnings {
        println!("warning: {w}");
    }
}

fn draw(
    out: &Path,
    data: &ForceData,
    grid: &ForceGrid,
    fit: &PressureFit,
) -> anyhow::Result<Vec<PathBuf>> {
    let w_top = data.max_depth_um().max(1e-3);
    let ws: Vec<f64> = (0..=200).map(|k| w_top * k as f64 / 200.0).collect();
    let e = fit.e_mpa.as_ref().map_or(fit.e_scene_mpa, |e| e.value);
    let curve = |p: f64| grid.force_scaled(p, e, &ws);
    let mut series = vec![
        Series::new(
            "data",
            data.w_um.clone(),
            data.force_un.clone(),
            Mark::Points,
            0,
        ),
        Series::new(
            format!("fit p = {:.3} kPa", fit.p_kpa.value),
            ws.clone(),
            curve(fit.p_kpa.value),
            Mark::Line,
            2,
        ),
    ];
    for (b, name) in [
        (fit.p_kpa.lower, "95 % lower"),
        (fit.p_kpa.upper, "95 % upper"),
    ] {
        if let Some(p) = b
            && fit.e_mpa.is_none()
        {
            series.push(Series::new(
                format!("{name} {p:.3} kPa"),
                ws.clone(),
                curve(p),
                Mark::Dashed,
                1,
            ));
        }
    }
    let panel = Panel {
        title: format!("force–indentation: {}", data.source),
        heatmap: None,
        x_label: "depth w₀ (µm)".into(),
        y_label: "force (µN)".into(),
        series,
        log_x: false,
        log_y: false,
        legend: Legend::Auto,
    };
    let stem = out.with_extension("");
    plot::render(&[panel], 1, &stem).with_context(|| format!("{}: cannot draw", out.display()))
}
