//! `wormtouch fit channels REC [--series S|G.S ...] [--rig R] [--scene S] [--free LIST]
//! [--realizations N] [--exact] [--json] [--plot OUT.png] [--save-scene FILE]`: the channel
//! fit of `wormtouch::fit::channels` on a recording, with a progress bar, the parameter
//! table, the fitted scene and the plot.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use indicatif::{ProgressBar, ProgressStyle};
use wormtouch::analysis::Exclusions;
use wormtouch::channels::EnsembleOptions;
use wormtouch::figures::{Legend, Mark, Panel, Series, plot};
use wormtouch::fit::channels::{
    ChannelFit, ChannelFitError, ChannelFitOptions, FitData, FitParam, FitProgress, fit_channels,
    predicted_sweeps,
};
use wormtouch::sources::open_recording;

use super::fit::ChannelsArgs;

/// Runs `wormtouch fit channels`.
pub fn run(args: ChannelsArgs) -> anyhow::Result<ExitCode> {
    let free = FitParam::parse_list(&args.free).map_err(anyhow::Error::msg)?;
    if !(1..=256).contains(&args.realizations) {
        bail!("--realizations {}: expected 1 to 256", args.realizations);
    }
    let addresses = super::series_addresses(&args.series, args.cell)?;
    if addresses.iter().any(|a| a.cell != addresses[0].cell) {
        bail!("--series: every series of one fit must belong to one cell (one population)");
    }
    if let Some(path) = &args.scene.file {
        wormtouch::scene::Scene::from_file(path)?; // bad input before the recording is read
    }
    let file = args.recording.display().to_string();
    let plain = open_recording(&args.recording)?;
    let (mut scene, origin) =
        super::replay::replay_scene(args.scene.file.as_deref(), &args.recording, &plain)?;
    drop(plain);
    let (recording, rig) = args.rig.read(&args.recording, &scene.rig)?;
    let exclusions = Exclusions::load_for(&recording, &args.recording)?;
    let data = FitData::from_recording(&recording, &file, &addresses, &rig, &exclusions)?;
    if data.sweeps.is_empty() {
        bail!("{file}: the series has no sweeps to fit");
    }
    scene.channels.realizations = args.realizations;
    // A recording's own scene predicts each series with the realization seed its metadata
    // records (as `predict` and `replay` do), so its populations are the recording's model's.
    let cell_seed = matches!(origin, wormtouch::tui::SceneOrigin::Recording(_))
        .then(|| {
            recording
                .series_at(addresses[0])
                .ok()?
                .metadata
                .get(wormtouch::tui::replay::REALIZATION_SEED_KEY)?
                .parse::<u64>()
                .ok()
        })
        .flatten();
    if let Some(seed) = cell_seed {
        scene.channels.seed = seed;
    }
    let w_max = data.library_depth_um();
    let (library, cached) = super::library_with_progress(&scene, w_max, args.cache.dir())?;
    let library = Arc::new(library);
    let options = ChannelFitOptions {
        free: free.clone(),
        mode: args.mode,
        realizations: args.realizations,
        patience: args.patience,
        ensemble: EnsembleOptions {
            max_depth_um: Some(w_max),
            ..if args.exact {
                EnsembleOptions::default()
            } else {
                ChannelFitOptions::fit_ensemble()
            }
        },
        ..ChannelFitOptions::default()
    };
    let started = Instant::now();
    let progress = FitProgress::default();
    let bar = ProgressBar::new(args.realizations as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} fit channels [{bar:30}] {pos}/{len} realizations {msg} {elapsed}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let result = std::thread::scope(|s| {
        let worker = s.spawn(|| fit_channels(&scene, &library, &data, &options, &progress));
        while !worker.is_finished() {
            bar.set_position(progress.realizations_done.load(Ordering::Relaxed) as u64);
            bar.set_message(format!(
                "({} model evaluations)",
                progress.evaluations.load(Ordering::Relaxed)
            ));
            std::thread::sleep(Duration::from_millis(100));
        }
        worker
            .join()
            .unwrap_or_else(|_| Err(ChannelFitError::BadOptions("the fit panicked".into())))
    });
    bar.finish_and_clear();
    let elapsed_s = started.elapsed().as_secs_f64();
    let series_names: Vec<String> = addresses
        .iter()
        .map(|a| {
            let label = recording
                .series_at(*a)
                .map(|s| s.label.clone())
                .unwrap_or_default();
            format!("{a} {label:?}")
        })
        .collect();
    let fit = match result {
        Ok(f) => f,
        Err(e @ ChannelFitError::NotConverged { .. }) => {
            if args.json {
                super::print_json(&serde_json::json!({
                    "status": "not_converged",
                    "message": e.to_string(),
                    "recording": file,
                    "series": series_names,
                }))?;
            }
            eprintln!("wormtouch: fit channels: {e}");
            return Ok(ExitCode::from(1));
        }
        Err(e) => return Err(e.into()),
    };
    let scene_path = args.save_scene.clone().unwrap_or_else(|| {
        let stem = args
            .recording
            .file_stem()
            .map_or_else(|| "recording".into(), |s| s.to_string_lossy().into_owned());
        let a = addresses[0];
        PathBuf::from(format!("{stem}-{}.{}-fit.toml", a.cell, a.series))
    });
    write_scene(&scene_path, &fit, &file, &series_names)?;
    let mut files = vec![scene_path.clone()];
    let fitted_pa = if args.plot.is_some() {
        Some(predicted_sweeps(
            &fit.scene,
            &library,
            &data,
            args.realizations,
            &options.ensemble,
        )?)
    } else {
        None
    };
    if let (Some(out), Some(fitted)) = (&args.plot, &fitted_pa) {
        files.extend(draw(out, &data, fitted, &fit, &series_names)?);
    }
    let warnings = warnings(&fit);
    if args.json {
        super::print_json(&serde_json::json!({
            "status": "ok",
            "recording": file,
            "series": series_names,
            "scene_origin": origin.label(),
            "library_cached": cached,
            "channel_settings": if args.exact { "exact" } else { "fast" },
            "seed": scene.channels.seed,
            "elapsed_s": elapsed_s,
            "fit": fit,
            "warnings": warnings,
            "files": files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>(),
        }))?;
    } else {
        print_human(
            &fit,
            &file,
            &series_names,
            &origin.label(),
            args.exact,
            elapsed_s,
        );
        println!(
            "population: seed {}{}",
            scene.channels.seed,
            if cell_seed.is_some() {
                " (the series' realization seed, from the recording)"
            } else {
                ""
            }
        );
        for w in &warnings {
            println!("warning: {w}");
        }
        for f in &files {
            println!("wrote {}", f.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The plain-words warnings of a fit: parameters at a bound, realizations that did not
/// converge, no uncertainty.
fn warnings(fit: &ChannelFit) -> Vec<String> {
    let mut out = fit.bound_warnings();
    let failed: Vec<String> = fit
        .realizations
        .iter()
        .filter(|r| !r.converged)
        .map(|r| format!("realization {}: {}", r.realization, r.reason))
        .collect();
    if !failed.is_empty() {
        out.push(format!(
            "{} of {} realizations did not converge and are left out of the mean: {}",
            failed.len(),
            fit.realizations.len(),
            failed.join("; ")
        ));
    }
    if fit.converged == 1 && fit.mode == wormtouch::fit::channels::FitMode::PerRealization {
        out.push(
            "one realization: the interval counts the noise only, not the unknown channel \
             population (use --realizations 8 or more)"
                .to_string(),
        );
    }
    out
}

fn print_human(
    fit: &ChannelFit,
    file: &str,
    series: &[String],
    origin: &str,
    exact: bool,
    elapsed_s: f64,
) {
    println!(
        "fit channels: {file}, series {} — {} sweeps, {} samples{}",
        series.join(", "),
        fit.sweeps,
        fit.samples,
        if fit.left_out.is_empty() {
            String::new()
        } else {
            format!(", {} sweeps excluded", fit.left_out.len())
        }
    );
    println!("stimulus: {}", fit.stimulus_source);
    println!(
        "model: {origin}; {}; {} channel settings",
        match fit.mode {
            wormtouch::fit::channels::FitMode::PerRealization => format!(
                "{} realizations fitted one at a time, then averaged",
                fit.realizations.len()
            ),
            wormtouch::fit::channels::FitMode::Ensemble => format!(
                "the mean current of {} realizations fitted with one parameter set",
                fit.realizations.first().map_or(0, |r| r.count)
            ),
        },
        if exact {
            "exact"
        } else {
            "error-budgeted (fast)"
        }
    );
    println!(
        "{:<7} {:>12} {:>12} {:>11} {:>11}  {:<27} bound",
        "param", "start", "fit", "SE", "SD(real.)", "95 % interval"
    );
    for e in &fit.estimates {
        let unit = e.param.unit();
        let interval = e.interval.map_or_else(
            || "—".to_string(),
            |(lo, hi)| format!("[{}, {}]", num(lo), num(hi)),
        );
        println!(
            "{:<7} {:>12} {:>12} {:>11} {:>11}  {:<27} {}{}",
            e.param.name(),
            num(e.start),
            num(e.value),
            e.standard_error.map_or_else(|| "—".to_string(), num),
            if fit.mode == wormtouch::fit::channels::FitMode::Ensemble {
                "—".to_string()
            } else {
                num(e.spread)
            },
            interval,
            if e.at_bound > 0 {
                format!("AT BOUND in {}", e.at_bound)
            } else {
                String::new()
            },
            if unit.is_empty() {
                String::new()
            } else {
                format!(" ({unit})")
            }
        );
    }
    println!(
        "residual: RMS {:.3} pA (mean over the {} converged realizations)",
        fit.rms_residual_pa, fit.converged
    );
    for r in &fit.realizations {
        println!(
            "  realization {}: {} — {}; {} evaluations, RMS {:.3} pA, {} correlated lags{}",
            r.realization,
            if r.converged {
                "converged"
            } else {
                "NOT converged"
            },
            r.reason,
            r.evaluations,
            r.rms_residual_pa,
            r.correlation_lags,
            r.covariance_note
                .as_ref()
                .map_or_else(String::new, |n| format!("; {n}"))
        );
    }
    println!("time: {elapsed_s:.1} s");
}

/// A number in 5 significant digits (scientific below 1e-3).
fn num(v: f64) -> String {
    if v == 0.0 {
        "0".to_string()
    } else if v.abs() < 1e-3 || v.abs() >= 1e5 {
        format!("{v:.4e}")
    } else {
        let digits = (4 - v.abs().log10().floor() as i32).clamp(0, 8) as usize;
        format!("{v:.digits$}")
    }
}

/// Writes the fitted scene, with a header naming the fit (atomically).
fn write_scene(path: &Path, fit: &ChannelFit, file: &str, series: &[String]) -> anyhow::Result<()> {
    let mut text = format!(
        "# Fitted by `wormtouch fit channels` to {file}, series {}: {} ({} of {} realizations \
         converged, RMS residual {:.3} pA).\n",
        series.join(", "),
        fit.estimates
            .iter()
            .map(|e| format!("{} = {}", e.param.scene_key(), num(e.value)))
            .collect::<Vec<_>>()
            .join(", "),
        fit.converged,
        fit.realizations.len(),
        fit.rms_residual_pa
    );
    text.push_str(&fit.scene.to_toml_string()?);
    let tmp = path.with_extension("toml.tmp");
    std::fs::write(&tmp, &text).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// Recorded against fitted current, one panel per sweep.
fn draw(
    out: &Path,
    data: &FitData,
    fitted_pa: &[Vec<f64>],
    fit: &ChannelFit,
    series: &[String],
) -> anyhow::Result<Vec<PathBuf>> {
    let panels: Vec<Panel> = data
        .sweeps
        .iter()
        .zip(fitted_pa)
        .map(|(sweep, fitted)| {
            let t_ms: Vec<f64> = (0..sweep.recorded_pa.len())
                .map(|i| i as f64 * 1e3 / sweep.sample_rate_hz)
                .collect();
            let deepest = sweep.depth_um.iter().fold(0.0f64, |m, &w| m.max(w));
            Panel {
                title: format!("{} (deepest {deepest:.1} µm)", sweep.label),
                heatmap: None,
                x_label: "time (ms)".into(),
                y_label: "current − leak (pA)".into(),
                series: vec![
                    Series::new(
                        "recorded",
                        t_ms.clone(),
                        sweep.recorded_pa.clone(),
                        Mark::Line,
                        7,
                    ),
                    Series::new(
                        format!("fit ({} realizations)", fit.realizations.len()),
                        t_ms,
                        fitted.clone(),
                        Mark::Line,
                        2,
                    ),
                ],
                log_x: false,
                log_y: false,
                legend: Legend::LowerRight,
            }
        })
        .collect();
    let cols = if panels.len() > 4 { 2 } else { 1 };
    let stem = out.with_extension("");
    let _ = series;
    plot::render(&panels, cols, &stem).with_context(|| format!("{}: cannot draw", out.display()))
}
