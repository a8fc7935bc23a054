//! `wormtouch bench`: the work–precision benchmarks of the mechanics (error against time
//! across mesh presets) and of the channel stepping (error against time across step
//! tolerances), printed as tables and drawn log–log as PNG/SVG.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Args, ValueEnum};
use indicatif::ProgressBar;
use wormtouch::figures::{plot, workprecision};
use wormtouch::scene::MeshPreset;

/// Prints a line of a benchmark's table: to stdout, or to stderr under `--json` (stdout is
/// then the JSON document alone).
macro_rules! table {
    ($json:expr, $($arg:tt)*) => {
        if $json {
            eprintln!($($arg)*)
        } else {
            println!($($arg)*)
        }
    };
}

/// Which benchmark.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Which {
    /// Mechanics across presets.
    Mech,
    /// Channel stepping across tolerances.
    Channels,
    /// The pressure fit on a cached grid, and the channel fit of the demo's step family.
    Fit,
    /// `wormtouch predict` as a whole process on every shipped displacement protocol, 64
    /// realizations, warm cache: the real-time factor of the default (error-budgeted) and
    /// the exact channel settings.
    Predict,
    /// All of them.
    All,
}

/// What the columns of `bench`'s tables mean (`wormtouch bench --help`).
const COLUMNS_HELP: &str = "\
The channel throughput table (`channels`, `all`): one 10 µm step, 500 ms at 10 kHz, timed
after the ensemble is built.
  mode      exact: the default settings (every skipping rule exact to its tolerance);
            fast: the fast settings (`live` uses them), a bounded current error whose
            budget is printed above the error table
  real      realizations of the channel population
  threads   threads of the pool that ran it
  wall s    wall-clock time of the prediction, s
  CPU s     CPU time of the process over that time, all threads, s
  RTF wall  real-time factor: seconds of stimulus predicted per wall-clock second
            (above 1: faster than the rig records)
  RTF CPU   the real-time factor the CPU time allows on that many idle cores
  ns/ch-st  CPU ns per channel-step: per channel of the population (stepped or not),
            per realization, per sample
  ns/reach  CPU ns per stepped channel-step: only the channels the deformation moves
  reached   channels per realization that are stepped at all (their filament moves
            within the step's depth range; the others are summed in closed form)

The fast-settings table: per stimulus (the bench step, every displacement sweep of the
shipped protocols), the largest |ΔI| of the fast settings against the exact default, pA,
beside the largest response, and the CPU time of each, 16 realizations.

The predict table (`predict`, `all`): `wormtouch predict --protocol P --realizations 64`
run as a child process on every shipped displacement protocol, after one run that fills
the library cache. stimulus s: the protocol's sweeps end to end; default s: the median
wall time of three runs with the default (error-budgeted) channel settings; --exact s: one
run with the exact settings; RTF: stimulus seconds per wall second of the whole process
(start, library read, prediction, JSON output). The slowest protocol is named.

The work–precision tables (`mechanics`, `channels`): what was run (mesh preset, step
tolerance), its wall time, its error against the reference run, and details. Mechanics:
the largest relative force difference over depths ≥ 1 µm against the last preset of
--presets. Channels: max |I − I_ref| / max |I_ref| of one realization on the analytic
dimple against a run at tolerance 1e-12. The same points are drawn log–log into
workprecision_channels.{png,svg} and workprecision_mechanics.{png,svg} in --out; the
command prints where they went.";

/// Arguments of `wormtouch bench`.
#[derive(Args, Debug)]
#[command(
    after_help = "`wormtouch bench --help` says what each column of the tables means.",
    after_long_help = COLUMNS_HELP
)]
pub struct BenchArgs {
    /// Which benchmark.
    #[arg(value_enum, default_value = "all")]
    pub which: Which,
    /// Directory the plots go to (created if missing; default: the current directory).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Mesh presets of the mechanics study, coarse to fine; the last is the reference.
    #[arg(long, value_delimiter = ',', default_value = "fast,standard,fine")]
    pub presets: Vec<MeshPreset>,
    /// Deepest depth of the mechanics study, µm.
    #[arg(long, default_value_t = 10.0)]
    pub w_max: f64,
    /// Print one JSON document on stdout.
    #[arg(long)]
    pub json: bool,
    /// Library of the channel throughput: the default scene's (finite elements, cached;
    /// `--channels-preset` picks its mesh) or the analytic dimple.
    #[arg(long, default_value = "scene")]
    pub channels_library: String,
    /// Mesh preset of the channel throughput's scene library.
    #[arg(long, default_value = "standard")]
    pub channels_preset: MeshPreset,
    /// Threads of the channel throughput (0: all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Skip the channel work–precision study (throughput and error tables only).
    #[arg(long)]
    pub no_workprecision: bool,
    /// The deformation library (and force grid) cache of the fit and predict benchmarks
    /// (`--cache DIR`).
    #[command(flatten)]
    pub cache: super::CacheArgs,
}

/// The channel throughput (1, 16, 64 realizations; exact default and fast settings) and
/// the fast settings' error on the shipped protocols; printed, and returned as JSON.
fn channels_speed(args: &BenchArgs) -> anyhow::Result<serde_json::Value> {
    use std::sync::Arc;
    use wormtouch::channels::EnsembleOptions;
    use wormtouch::channels::synthetic::Dimple;
    use wormtouch::predict::PredictOptions;
    use wormtouch::predict::speed::{bench_step, error_against, throughput};
    use wormtouch::protocol::{Clamp, Protocol};
    use wormtouch::scene::Scene;

    let mut scene = Scene::default();
    scene.mechanics.preset = args.channels_preset;
    let w_max = 10.0;
    let library = Arc::new(match args.channels_library.as_str() {
        "dimple" => Dimple::default().library(w_max + 1.0, 23),
        "scene" => super::library_with_progress(&scene, w_max + 1.0, args.cache.dir())?.0,
        other => anyhow::bail!("--channels-library {other:?}: expected scene or dimple"),
    });
    let threads = if args.threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        args.threads
    };
    let exact = PredictOptions {
        ensemble: EnsembleOptions {
            max_depth_um: Some(w_max),
            ..EnsembleOptions::default()
        },
        variance: false,
    };
    let fast = PredictOptions {
        ensemble: EnsembleOptions {
            max_depth_um: Some(w_max),
            ..EnsembleOptions::fast()
        },
        variance: false,
    };
    let w = bench_step();
    let mut rows = Vec::new();
    table!(
        args.json,
        "channel throughput, 10 µm step, 500 ms at 10 kHz, {} library ({:?}):",
        args.channels_library,
        args.channels_preset
    );
    table!(
        args.json,
        "  {:<6} {:>4} {:>8}  {:>8} {:>8}  {:>8} {:>8}  {:>9} {:>9}  {:>7}",
        "mode",
        "real",
        "threads",
        "wall s",
        "CPU s",
        "RTF wall",
        "RTF CPU",
        "ns/ch-st",
        "ns/reach",
        "reached"
    );
    for (label, o) in [("exact", &exact), ("fast", &fast)] {
        for (n, t) in [(1usize, 1usize), (16, threads), (64, threads), (64, 1)] {
            let mut sc = scene.clone();
            sc.channels.realizations = n;
            let r = throughput(label, &sc, library.clone(), &w, 10_000.0, o, t)?;
            table!(
                args.json,
                "  {:<6} {:>4} {:>8}  {:>8.3} {:>8.3}  {:>8.2} {:>8.2}  {:>9.2} {:>9.2}  {:>7.1}",
                label,
                n,
                t,
                r.wall_s,
                r.cpu_s,
                r.rtf_wall,
                r.rtf_cpu,
                r.ns_per_channel_step,
                r.ns_per_reached_step,
                r.reached
            );
            rows.push(r);
        }
    }
    // The fast settings' error against the exact default, every sweep of the shipped
    // displacement protocols (and the bench step), 16 realizations.
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("protocols");
    let mut errors = Vec::new();
    let mut sc = scene.clone();
    sc.channels.realizations = 16;
    errors.push(error_against(
        "bench step 10 µm",
        &sc,
        library.clone(),
        &w,
        10_000.0,
        &exact,
        &fast,
    )?);
    for name in wormtouch::predict::speed::ERROR_PROTOCOLS {
        let path = dir.join(format!("{name}.toml"));
        let Ok(protocol) = Protocol::from_file(&path) else {
            eprintln!("bench: {} not readable, skipped", path.display());
            continue;
        };
        for sweep in protocol.sweeps() {
            if sweep.clamp != Clamp::Displacement {
                continue;
            }
            errors.push(error_against(
                &format!("{name} sweep {}", sweep.index + 1),
                &sc,
                library.clone(),
                &sweep.command,
                sweep.sample_rate_hz,
                &exact,
                &fast,
            )?);
        }
    }
    table!(
        args.json,
        "fast settings (budget {} pA/realization, tabulated) vs exact default, 16 realizations:",
        EnsembleOptions::fast().error_budget_pa
    );
    for e in &errors {
        table!(
            args.json,
            "  {:<28} max |ΔI| {:>9.2e} pA of response {:>7.2} pA; CPU {:>6.3} → {:>6.3} s",
            e.stimulus,
            e.max_abs_error_pa,
            e.max_response_pa,
            e.reference_cpu_s,
            e.fast_cpu_s
        );
    }
    let worst = errors.iter().fold(0.0f64, |m, e| m.max(e.max_abs_error_pa));
    table!(args.json, "  worst max |ΔI| {worst:.2e} pA");
    Ok(serde_json::json!({ "throughput": rows, "fast_error": errors, "worst_error_pa": worst }))
}

/// The pressure fit once the grid is cached (docs/fit.md): the stiff worm's default grid
/// on the `fast` mesh (built first if absent), a direct solve at 1.6 kPa on 10 depths as the
/// data, five timed runs of read-the-cached-grid + fit, and the grid's interpolation error
/// at the midpoints of three pressure intervals (near 0.1, 1.6 and 40 kPa).
fn fit_speed(json: bool, cache: Option<&std::path::Path>) -> anyhow::Result<serde_json::Value> {
    use std::time::Instant;
    use wormtouch::fit::grid::{self, force_curve};
    use wormtouch::fit::pressure::fit_pressure;
    use wormtouch::fit::{FitOptions, ForceData, GridSpec};
    use wormtouch::mechanics::{Control, cache};
    use wormtouch::scene::MechanicsScene;

    let scene = MechanicsScene {
        preset: MeshPreset::Fast,
        ..MechanicsScene::default()
    };
    let spec = GridSpec::default();
    let dir = cache::cache_dir(cache);
    eprintln!(
        "fit: force grid (fast, {} curves)",
        spec.pressures_kpa().len()
    );
    let t = Instant::now();
    let (g, cached) = grid::load_or_build(&scene, &spec, &dir, &mut |_| Control::Continue)?;
    let grid_s = t.elapsed().as_secs_f64();
    let depths: Vec<f64> = (1..=10).map(f64::from).collect();
    let soft = MechanicsScene {
        pressure_kpa: 1.6,
        ..scene.clone()
    };
    let clean = force_curve(&soft, &depths, 0.5, &mut |_| Control::Continue)?.force_un;
    let data = ForceData {
        source: "direct solve at 1.6 kPa".into(),
        sd_un: Some(clean.iter().map(|f| 0.03 * f + 0.005).collect()),
        w_um: depths,
        force_un: clean,
    };
    let mut walls = Vec::new();
    let mut p_kpa = 0.0;
    for _ in 0..5 {
        let t = Instant::now();
        let (grid, _) = grid::load_or_build(&scene, &spec, &dir, &mut |_| Control::Continue)?;
        let f = fit_pressure(&data, &grid, &FitOptions::default())?;
        walls.push(t.elapsed().as_secs_f64());
        p_kpa = f.p_kpa.value;
    }
    walls.sort_by(f64::total_cmp);
    let pick = |p: f64| g.p_kpa.iter().rposition(|&q| q <= p).unwrap_or(0);
    let intervals = [pick(0.1), pick(1.6), pick(40.0)];
    let errs = grid::midpoint_errors(&g, &scene, &intervals, &mut |_| Control::Continue)?;
    table!(
        json,
        "fit: grid {} in {grid_s:.2} s; read grid + fit p: median {:.4} s (max {:.4} s, 5 runs); p = {p_kpa:.4} kPa for data at 1.6 kPa",
        if cached { "read" } else { "built" },
        walls[2],
        walls[4]
    );
    for e in &errs {
        table!(
            json,
            "  interpolation at p = {:.4} kPa: {:.2e} at grid depths, {:.2e} at depth midpoints ≥ 1 µm, {:.2e} below 1 µm",
            e.p_kpa,
            e.max_rel_at_grid_depths,
            e.max_rel_at_mid_depths,
            e.max_rel_shallow
        );
    }
    Ok(serde_json::json!({
        "grid_cached": cached,
        "grid_s": grid_s,
        "fit_wall_s": walls,
        "fit_median_s": walls[2],
        "p_kpa": p_kpa,
        "interpolation": errs,
    }))
}

/// The channel fit of issue 15's benchmark: the demo's 10-sweep step family (cell 1,
/// series 1: 10 sweeps, 60 000 samples), 8 realizations, the 5 default free parameters,
/// from the paper's means, per realization (the paper's method) and of the ensemble mean;
/// the library read from the cache (built first if absent). One timed run of each.
fn fit_channels_speed(
    json: bool,
    cache: Option<&std::path::Path>,
) -> anyhow::Result<serde_json::Value> {
    use std::time::Instant;
    use wormtouch::analysis::Exclusions;
    use wormtouch::fit::channels::{
        ChannelFitOptions, FitData, FitMode, FitProgress, fit_channels,
    };
    use wormtouch::sources::SeriesAddress;

    let path = super::replay::demo_path()?;
    let scene = wormtouch::demo::demo_scene();
    let (rec, rig) = wormtouch::stimulus::read_recording(&path, None, None, &scene.rig)?;
    let exclusions = Exclusions::load_for(&rec, &path)?;
    let data = FitData::from_recording(
        &rec,
        &path.display().to_string(),
        &[SeriesAddress { cell: 1, series: 1 }],
        &rig,
        &exclusions,
    )?;
    let w_max = data.library_depth_um();
    let (library, _) = super::library_with_progress(&scene, w_max, cache)?;
    let library = std::sync::Arc::new(library);
    let mut runs = Vec::new();
    for mode in [FitMode::PerRealization, FitMode::Ensemble] {
        let options = ChannelFitOptions {
            mode,
            realizations: 8,
            ensemble: wormtouch::channels::EnsembleOptions {
                max_depth_um: Some(w_max),
                ..ChannelFitOptions::fit_ensemble()
            },
            ..ChannelFitOptions::default()
        };
        let progress = FitProgress::default();
        let t = Instant::now();
        let fit = fit_channels(&scene, &library, &data, &options, &progress)?;
        let wall_s = t.elapsed().as_secs_f64();
        let evaluations = progress
            .evaluations
            .load(std::sync::atomic::Ordering::Relaxed);
        table!(
            json,
            "fit channels ({mode}): {} sweeps, {} samples, 8 realizations, {} free: {wall_s:.1} s, {evaluations} model evaluations ({:.1} ms each per realization), {}/{} converged, RMS {:.3} pA",
            fit.sweeps,
            fit.samples,
            fit.free.len(),
            1e3 * wall_s * rayon::current_num_threads() as f64
                / (evaluations as f64 * if mode == FitMode::Ensemble { 8.0 } else { 1.0 }),
            fit.converged,
            fit.realizations.len(),
            fit.rms_residual_pa
        );
        runs.push(serde_json::json!({
            "mode": mode.to_string(),
            "wall_s": wall_s,
            "evaluations": evaluations,
            "threads": rayon::current_num_threads(),
            "converged": fit.converged,
            "rms_residual_pa": fit.rms_residual_pa,
            "estimates": fit.estimates,
        }));
    }
    Ok(serde_json::json!({ "sweeps": data.sweeps.len(), "samples": data.samples(), "runs": runs }))
}

/// Runs this executable's `predict` on `protocol` with `realizations` realizations (and
/// `--exact` when `exact`), its output discarded; the wall time of the whole process.
fn predict_process(
    protocol: &std::path::Path,
    realizations: usize,
    exact: bool,
    cache: Option<&std::path::Path>,
) -> anyhow::Result<f64> {
    let exe = std::env::current_exe().context("finding the wormtouch executable")?;
    let mut cmd = std::process::Command::new(exe);
    cmd.arg("predict")
        .arg("--protocol")
        .arg(protocol)
        .arg("--realizations")
        .arg(realizations.to_string())
        .arg("--json")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped());
    if exact {
        cmd.arg("--exact");
    }
    if let Some(dir) = cache {
        cmd.arg("--cache").arg(dir);
    }
    let t = std::time::Instant::now();
    let out = cmd
        .output()
        .with_context(|| format!("running predict on {}", protocol.display()))?;
    let wall_s = t.elapsed().as_secs_f64();
    if !out.status.success() {
        anyhow::bail!(
            "predict on {} failed ({}): {}",
            protocol.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(wall_s)
}

/// The whole-process real-time factor of `predict` (seconds of stimulus per second of
/// wall time) on every displacement protocol of [`ERROR_PROTOCOLS`], 64 realizations,
/// after a first run that fills the library cache: three runs with the default settings
/// (median) and one with `--exact`.
///
/// [`ERROR_PROTOCOLS`]: wormtouch::predict::speed::ERROR_PROTOCOLS
fn predict_speed(args: &BenchArgs) -> anyhow::Result<serde_json::Value> {
    use wormtouch::protocol::Protocol;
    const REALIZATIONS: usize = 64;
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("protocols");
    let cache = args.cache.dir();
    table!(
        args.json,
        "predict, whole process, {REALIZATIONS} realizations, warm cache, {} threads:",
        rayon::current_num_threads()
    );
    table!(
        args.json,
        "  {:<22} {:>10} {:>12} {:>9} {:>12} {:>9}",
        "protocol",
        "stimulus s",
        "default s",
        "RTF",
        "--exact s",
        "RTF"
    );
    let mut rows = Vec::new();
    for name in wormtouch::predict::speed::ERROR_PROTOCOLS {
        let path = dir.join(format!("{name}.toml"));
        let protocol =
            Protocol::from_file(&path).with_context(|| format!("reading {}", path.display()))?;
        let stimulus_s: f64 = protocol
            .sweeps()
            .iter()
            .map(|s| s.command.len() as f64 / s.sample_rate_hz)
            .sum();
        predict_process(&path, REALIZATIONS, false, cache)?;
        let mut walls: Vec<f64> = (0..3)
            .map(|_| predict_process(&path, REALIZATIONS, false, cache))
            .collect::<anyhow::Result<_>>()?;
        walls.sort_by(f64::total_cmp);
        let default_s = walls[1];
        let exact_s = predict_process(&path, REALIZATIONS, true, cache)?;
        table!(
            args.json,
            "  {:<22} {:>10.2} {:>12.2} {:>9.1} {:>12.2} {:>9.1}",
            name,
            stimulus_s,
            default_s,
            stimulus_s / default_s,
            exact_s,
            stimulus_s / exact_s
        );
        rows.push(serde_json::json!({
            "protocol": name,
            "stimulus_s": stimulus_s,
            "default_wall_s": default_s,
            "default_runs_s": walls,
            "default_rtf": stimulus_s / default_s,
            "exact_wall_s": exact_s,
            "exact_rtf": stimulus_s / exact_s,
        }));
    }
    let slowest = rows
        .iter()
        .min_by(|a, b| {
            let f = |v: &serde_json::Value| v["default_rtf"].as_f64().unwrap_or(f64::INFINITY);
            f(a).total_cmp(&f(b))
        })
        .cloned();
    if let Some(s) = &slowest {
        table!(
            args.json,
            "  slowest: {} at RTF {:.1} (default settings)",
            s["protocol"].as_str().unwrap_or(""),
            s["default_rtf"].as_f64().unwrap_or(0.0)
        );
    }
    Ok(serde_json::json!({
        "realizations": REALIZATIONS,
        "threads": rayon::current_num_threads(),
        "rows": rows,
        "slowest": slowest,
    }))
}

/// Runs `wormtouch bench`.
pub fn run(args: BenchArgs) -> anyhow::Result<ExitCode> {
    let out_dir = args.out.clone().unwrap_or_else(|| PathBuf::from("."));
    std::fs::create_dir_all(&out_dir)
        .with_context(|| format!("--out {}: cannot create it", out_dir.display()))?;
    // Named in full, so the message says where the files went whatever the directory.
    let out_dir = std::fs::canonicalize(&out_dir).unwrap_or(out_dir);
    let bar = ProgressBar::new_spinner();
    let mut doc = serde_json::Map::new();
    let mut files = Vec::new();
    if matches!(args.which, Which::Channels | Which::All) {
        doc.insert("channels_speed".into(), channels_speed(&args)?);
    }
    if matches!(args.which, Which::Channels | Which::All) && !args.no_workprecision {
        bar.set_message("channels work–precision");
        let pts = workprecision::channels_study(&[1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10])?;
        let p = workprecision::panel("channel stepping (10 µm step, 1 realization)", &pts);
        files.extend(plot::render(
            &[p],
            1,
            &out_dir.join("workprecision_channels"),
        )?);
        doc.insert("channels".into(), serde_json::to_value(&pts)?);
    }
    if matches!(args.which, Which::Predict | Which::All) {
        doc.insert("predict".into(), predict_speed(&args)?);
    }
    if matches!(args.which, Which::Fit | Which::All) {
        doc.insert("fit".into(), fit_speed(args.json, args.cache.dir())?);
        doc.insert(
            "fit_channels".into(),
            fit_channels_speed(args.json, args.cache.dir())?,
        );
    }
    if matches!(args.which, Which::Mech | Which::All) {
        let b = bar.clone();
        let pts = workprecision::mechanics_study(&args.presets, args.w_max, &mut |m| {
            b.set_message(m.to_string())
        })?;
        let p = workprecision::panel("mechanics: force error against the finest preset run", &pts);
        files.extend(plot::render(
            &[p],
            1,
            &out_dir.join("workprecision_mechanics"),
        )?);
        doc.insert("mechanics".into(), serde_json::to_value(&pts)?);
    }
    bar.finish_and_clear();
    doc.insert(
        "files".into(),
        serde_json::to_value(
            files
                .iter()
                .map(|f| f.display().to_string())
                .collect::<Vec<_>>(),
        )?,
    );
    if args.json {
        super::print_json(&serde_json::Value::Object(doc))?;
    } else {
        for (name, v) in &doc {
            if name == "files"
                || name == "channels_speed"
                || name == "fit"
                || name == "fit_channels"
                || name == "predict"
            {
                continue;
            }
            println!("{name}:");
            for p in v.as_array().into_iter().flatten() {
                println!(
                    "  {:<26} {:>9.3} s  error {:>9.2e}  {}",
                    p["label"].as_str().unwrap_or(""),
                    p["wall_s"].as_f64().unwrap_or(0.0),
                    p["error"].as_f64().unwrap_or(0.0),
                    p["detail"].as_str().unwrap_or("")
                );
            }
        }
        for f in &files {
            println!("wrote {}", f.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}
