//! `wormtouch predict`: the predicted current for a protocol (preview) or for the sweeps
//! of a recording (replay), per sweep: time, depth, mean current, SD across realizations
//! and the on/off peaks.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use serde::Serialize;
use wormtouch::predict::{Peak, PredictOptions, Predictor, depth_from_force, predict_from};
use wormtouch::protocol::{Clamp, Protocol};
use wormtouch::rig::RigSettings;
use wormtouch::scene::Scene;
use wormtouch::sources::SeriesAddress;
use wormtouch::stimulus::{self, RecordingRig, RigOrigin};

use super::{RigArgs, SeriesArgs};

/// What drives the model from a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Drive {
    /// The piezo command (V → µm), through the rig's command filter unless the rig says
    /// the recorded command is an efference copy taken after it.
    Command,
    /// The calibrated photodiode: the probe's measured motion.
    Photodiode,
}

impl From<Drive> for stimulus::Drive {
    fn from(d: Drive) -> Self {
        match d {
            Drive::Command => stimulus::Drive::Command,
            Drive::Photodiode => stimulus::Drive::Photodiode,
        }
    }
}

/// Arguments of `wormtouch predict`.
#[derive(Args, Debug)]
#[command(mut_arg("scene", |a| a.help("Scene file (TOML). Without it: for a recording, the scene it attaches (as the replay view does; each series then keeps the realization seed it records), else the default stiff-worm scene. The output names the scene used.")))]
pub struct PredictArgs {
    /// Protocol file (TOML) to preview.
    #[arg(
        long,
        required_unless_present = "recording",
        conflicts_with = "recording"
    )]
    pub protocol: Option<PathBuf>,
    /// Recording (MCAP session or Patchmaster bundle) whose sweeps drive the model.
    #[arg(long)]
    pub recording: Option<PathBuf>,
    /// The series of the recording to predict.
    #[command(flatten)]
    pub series: SeriesArgs,
    /// How the recording's traces are read.
    #[command(flatten)]
    pub rig: RigArgs,
    /// The scene (`--scene`).
    #[command(flatten)]
    pub scene: super::SceneArgs,
    /// What drives the model from a recording (default: the photodiode when the recording
    /// carries a fitted photodiode calibration, else the command).
    #[arg(long, value_enum, requires = "recording")]
    pub drive: Option<Drive>,
    /// Number of realizations of the channel population (overrides the scene's).
    #[arg(long)]
    pub realizations: Option<usize>,
    /// Seed of the channel population (overrides the scene's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Also compute the channel-noise SD within a realization.
    #[arg(long)]
    pub variance: bool,
    /// Print one JSON document on stdout.
    #[arg(long, conflicts_with = "csv")]
    pub json: bool,
    /// Write the traces as CSV to this file (sweep, t_ms, depth_um, current_mean_pa,
    /// current_sd_pa).
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// The deformation library cache (`--cache DIR`).
    #[command(flatten)]
    pub cache: super::CacheArgs,
    /// Channel stepping: error-budgeted by default, `--exact` for the exact settings.
    #[command(flatten)]
    pub channels: super::ChannelArgs,
}

/// One stimulus to predict: a sweep's depth (or force) at its sample rate.
struct Stimulus {
    label: String,
    sample_rate_hz: f64,
    clamp: Clamp,
    /// µm (displacement clamp) or µN (force clamp).
    values: Vec<f64>,
    /// Which samples it came from (a recording's sweep).
    source: Option<stimulus::StimulusSource>,
    /// The realization seed of the sweep's series, when the scene is the recording's own.
    seed: Option<u64>,
}

/// A recording's stimuli, and how they were read.
struct FromRecording {
    address: SeriesAddress,
    drive: stimulus::Drive,
    rig_origin: RigOrigin,
    stimuli: Vec<Stimulus>,
    /// Sweeps skipped because the recording's sidecar excludes them.
    excluded_sweeps: usize,
}

#[derive(Serialize)]
struct SweepOut {
    sweep: String,
    clamp: Clamp,
    sample_rate_hz: f64,
    t_ms: Vec<f64>,
    depth_um: Vec<f64>,
    current_mean_pa: Vec<f64>,
    current_sd_pa: Vec<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    channel_noise_sd_pa: Option<Vec<f64>>,
    peaks: Vec<Peak>,
    clamped_samples: usize,
    reached_channels: f64,
    responding_channels: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    stimulus_source: Option<stimulus::StimulusSource>,
    wall_s: f64,
}

#[derive(Serialize)]
struct Output {
    source: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    cell: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    series: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    drive: Option<stimulus::Drive>,
    #[serde(skip_serializing_if = "Option::is_none")]
    rig: Option<RigOrigin>,
    /// Sweeps skipped because the recording's sidecar (`REC.exclude`) excludes them.
    #[serde(skip_serializing_if = "Option::is_none")]
    excluded_sweeps: Option<usize>,
    /// Which scene was used: a file, the recording's attachment, or the default.
    scene: String,
    /// Peaks are measured from the current just before each movement.
    peaks_relative_to: &'static str,
    scene_key: String,
    mechanics_key: String,
    realizations: usize,
    seed: u64,
    mechanics_wall_s: f64,
    mechanics_cached: bool,
    wall_s: f64,
    sweeps: Vec<SweepOut>,
}

/// Runs `wormtouch predict`.
pub fn run(args: PredictArgs) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    if let Some(path) = &args.scene.file {
        Scene::from_file(path)?; // bad input before the recording is read
    }
    let (mut scene, scene_origin, recording) = match &args.recording {
        Some(path) => {
            // The scene is chosen as the replay view chooses it; the recording is read
            // with the rig once the scene (and its [rig]) is known.
            let plain = wormtouch::sources::open_recording(path)?;
            let (scene, origin) =
                super::replay::replay_scene(args.scene.file.as_deref(), path, &plain)?;
            let (rec, rig) = args.rig.read(path, &scene.rig)?;
            (scene, origin, Some((path.clone(), rec, rig)))
        }
        None => {
            let scene = super::replay::load_scene(args.scene.file.as_deref())?;
            let origin = match &args.scene.file {
                Some(p) => wormtouch::tui::SceneOrigin::File(super::replay::file_name(p)),
                None => wormtouch::tui::SceneOrigin::Default("no --scene".into()),
            };
            (scene, origin, None)
        }
    };
    if let Some(n) = args.realizations {
        scene.channels.realizations = n;
    }
    if let Some(s) = args.seed {
        scene.channels.seed = s;
    }
    scene.validate(args.scene.file.as_deref().map_or("<scene>", |_| "--scene"))?;
    let cell_seeds =
        matches!(scene_origin, wormtouch::tui::SceneOrigin::Recording(_)) && args.seed.is_none();
    let (source, from_rec, stimuli) = match (&args.protocol, recording) {
        (Some(path), _) => (
            path.display().to_string(),
            None,
            from_protocol(path, &scene.rig)?,
        ),
        (None, Some((path, rec, rig))) => {
            let mut r = from_recording(&path, &rec, &rig, &args, cell_seeds)?;
            let stimuli = std::mem::take(&mut r.stimuli);
            (path.display().to_string(), Some(r), stimuli)
        }
        (None, None) => bail!("give --protocol FILE or --recording FILE"),
    };
    if stimuli.is_empty() {
        bail!("{source}: no sweeps to predict (a sidecar may exclude them all)");
    }
    // The library only needs to reach the deepest depth any sweep asks for.
    let w_max = stimuli
        .iter()
        .map(|s| match s.clamp {
            Clamp::Displacement => s.values.iter().fold(0.0f64, |m, &v| m.max(v)),
            Clamp::Force => wormtouch::predict::depth_bound_for_force_um(
                &scene,
                s.values.iter().fold(0.0f64, |m, &v| m.max(v)),
            ),
        })
        .fold(0.0f64, f64::max);
    // At least 0.5 µm of margin (filter overshoot), rounded up to whole µm so that nearby
    // stimuli share one cached library.
    let w_max = (w_max + 0.5).ceil().max(1.0);
    let mech_started = Instant::now();
    let (library, cached) = super::library_with_progress(&scene, w_max, args.cache.dir())?;
    let mechanics_wall_s = mech_started.elapsed().as_secs_f64();
    let library = Arc::new(library);
    let options = PredictOptions {
        variance: args.variance,
        ensemble: args.channels.ensemble(),
    };
    let mut sweeps = Vec::with_capacity(stimuli.len());
    let mut templates: Vec<((u64, u64), Predictor)> = Vec::new();
    for s in &stimuli {
        let t = Instant::now();
        let depth = match s.clamp {
            Clamp::Displacement => s.values.clone(),
            Clamp::Force => depth_from_force(&library, &s.values),
        };
        let sweep_scene = match s.seed {
            Some(seed) if seed != scene.channels.seed => {
                let mut own = scene.clone();
                own.channels.seed = seed;
                std::borrow::Cow::Owned(own)
            }
            _ => std::borrow::Cow::Borrowed(&scene),
        };
        if depth.iter().any(|w| !w.is_finite()) {
            anyhow::bail!(
                "{source}: {}: a depth sample is not a finite number",
                s.label
            );
        }
        // One predictor per seed and rate, cloned for each sweep: the 64 populations and
        // their depth tables (to the library's depth) are built once, not per sweep.
        let key = (sweep_scene.channels.seed, s.sample_rate_hz.to_bits());
        let template = match templates.iter().position(|(k, _)| *k == key) {
            Some(i) => &templates[i].1,
            None => {
                let predictor = Predictor::new(&sweep_scene, library.clone(), s.sample_rate_hz, {
                    let mut o = options.clone();
                    o.ensemble.max_depth_um = Some(library.max_depth_um());
                    o
                })
                .with_context(|| format!("{source}: {}", s.label))?;
                templates.push((key, predictor));
                &templates[templates.len() - 1].1
            }
        };
        let p = predict_from(template.clone(), &depth);
        sweeps.push(SweepOut {
            sweep: s.label.clone(),
            clamp: s.clamp,
            sample_rate_hz: s.sample_rate_hz,
            t_ms: p.t_ms,
            depth_um: p.depth_um,
            current_mean_pa: p.current_mean_pa,
            current_sd_pa: p.current_sd_pa,
            channel_noise_sd_pa: p.channel_noise_sd_pa,
            peaks: p.peaks,
            clamped_samples: p.clamped_samples,
            reached_channels: p.reached_channels,
            responding_channels: p.responding_channels,
            stimulus_source: s.source.clone(),
            wall_s: t.elapsed().as_secs_f64(),
        });
    }
    let out = Output {
        source,
        cell: from_rec.as_ref().map(|r| r.address.cell),
        series: from_rec.as_ref().map(|r| r.address.series),
        drive: from_rec.as_ref().map(|r| r.drive),
        rig: from_rec.as_ref().map(|r| r.rig_origin),
        excluded_sweeps: from_rec.as_ref().map(|r| r.excluded_sweeps),
        scene: scene_origin.label(),
        peaks_relative_to: "the current just before each movement",
        scene_key: scene.key()?,
        mechanics_key: scene.mechanics_key()?,
        realizations: scene.channels.realizations,
        seed: scene.channels.seed,
        mechanics_wall_s,
        mechanics_cached: cached,
        wall_s: started.elapsed().as_secs_f64(),
        sweeps,
    };
    if let Some(path) = &args.csv {
        write_csv(path, &out).with_context(|| format!("{}: cannot write CSV", path.display()))?;
    }
    if args.json {
        super::print_json(&out)?;
    } else {
        print_summary(&out)?;
    }
    Ok(ExitCode::SUCCESS)
}

fn from_protocol(path: &Path, rig: &RigSettings) -> anyhow::Result<Vec<Stimulus>> {
    let protocol = Protocol::from_file_with_rig(path, rig)?;
    let mut out = Vec::new();
    for sweep in protocol.sweeps() {
        // The stack moves as the command through the rig's filter.
        let values = sweep.motion(rig)?;
        out.push(Stimulus {
            label: format!("sweep {}", sweep.index + 1),
            sample_rate_hz: sweep.sample_rate_hz,
            clamp: sweep.clamp,
            values,
            source: None,
            seed: None,
        });
    }
    Ok(out)
}

/// The stimuli of the chosen series, each from `stimulus::sweep_stimulus` (the path the
/// replay view drives the model with).
fn from_recording(
    path: &Path,
    rec: &wormtouch::sources::Recording,
    rig: &RecordingRig,
    args: &PredictArgs,
    cell_seeds: bool,
) -> anyhow::Result<FromRecording> {
    let address = args.series.address()?;
    let series = rec
        .series_at(address)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let drive = args
        .drive
        .map_or(rig.default_drive(), stimulus::Drive::from);
    let at_series = format!(
        "{}: cell {} series {}",
        path.display(),
        address.cell,
        address.series
    );
    stimulus::series_stimulus_check(series, rig, &at_series)?;
    let seed = if cell_seeds {
        series
            .metadata
            .get(wormtouch::tui::replay::REALIZATION_SEED_KEY)
            .and_then(|s| s.parse().ok())
    } else {
        None
    };
    let exclusions = wormtouch::analysis::Exclusions::load_for(rec, path)?;
    let mut stimuli = Vec::new();
    let mut excluded_sweeps = 0;
    for (k, sweep) in series.sweeps.iter().enumerate() {
        if exclusions.is_excluded(address.cell, address.series, k + 1) {
            excluded_sweeps += 1;
            continue;
        }
        let label = format!(
            "cell {} series {} sweep {} ({})",
            address.cell,
            address.series,
            k + 1,
            sweep.label
        );
        let at = format!("{}: {label}", path.display());
        let s = stimulus::sweep_stimulus(series, sweep, rig, drive, &at)?;
        stimuli.push(Stimulus {
            label,
            sample_rate_hz: s.sample_rate_hz,
            clamp: Clamp::Displacement,
            values: s.depth_um,
            source: Some(s.source),
            seed,
        });
    }
    Ok(FromRecording {
        address,
        drive,
        rig_origin: rig.origin,
        stimuli,
        excluded_sweeps,
    })
}

fn write_csv(path: &Path, out: &Output) -> std::io::Result<()> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(f, "sweep,t_ms,depth_um,current_mean_pa,current_sd_pa")?;
    for s in &out.sweeps {
        for i in 0..s.t_ms.len() {
            writeln!(
                f,
                "\"{}\",{},{},{},{}",
                s.sweep, s.t_ms[i], s.depth_um[i], s.current_mean_pa[i], s.current_sd_pa[i]
            )?;
        }
    }
    f.flush()
}

fn print_summary(out: &Output) -> std::io::Result<()> {
    let mut o = std::io::stdout().lock();
    writeln!(o, "source       {}", out.source)?;
    if let (Some(c), Some(s)) = (out.cell, out.series) {
        writeln!(o, "series       cell {c} series {s}")?;
    }
    if let Some(d) = out.drive {
        writeln!(o, "drive        {d:?}")?;
    }
    if let Some(r) = out.rig {
        writeln!(
            o,
            "rig          {}",
            match r {
                RigOrigin::Profile => "the profile given (--rig/--trace)",
                RigOrigin::Recording => "the calibration the recording stores",
                RigOrigin::Scene => "the scene's [rig]",
            }
        )?;
    }
    if let Some(n) = out.excluded_sweeps.filter(|&n| n > 0) {
        writeln!(
            o,
            "excluded     {n} sweeps (the recording's .exclude sidecar)"
        )?;
    }
    writeln!(o, "scene        {}", out.scene)?;
    writeln!(o, "scene key    {}", out.scene_key)?;
    writeln!(
        o,
        "mechanics    {:.2} s{}",
        out.mechanics_wall_s,
        if out.mechanics_cached {
            " (cached)"
        } else {
            ""
        }
    )?;
    writeln!(o, "realizations {} (seed {})", out.realizations, out.seed)?;
    for s in &out.sweeps {
        let deepest = s.depth_um.iter().fold(0.0f64, |m, &v| m.max(v));
        writeln!(
            o,
            "{}: {} samples, deepest {:.2} µm, {:.0} channels driven (open probability \
             moved ≥ {}), {:.0} stepped, {:.2} s",
            s.sweep,
            s.t_ms.len(),
            deepest,
            s.responding_channels,
            wormtouch::predict::RESPONSE_OPEN_CHANGE,
            s.reached_channels,
            s.wall_s
        )?;
        for p in &s.peaks {
            writeln!(
                o,
                "  {:<3} t = {:8.2} ms  {:8.2} pA (Δdepth {:+.2} µm)",
                match p.kind {
                    wormtouch::predict::PeakKind::On => "on",
                    wormtouch::predict::PeakKind::Off => "off",
                },
                p.t_ms,
                p.current_pa,
                p.depth_change_um
            )?;
        }
        if let Some(src) = &s.stimulus_source {
            writeln!(o, "  stimulus: {src}")?;
        }
        if s.clamped_samples > 0 {
            writeln!(
                o,
                "  warning: {} samples clamped to the library's depth range",
                s.clamped_samples
            )?;
        }
    }
    writeln!(o, "peaks are relative to {}", out.peaks_relative_to)?;
    writeln!(o, "wall time    {:.2} s", out.wall_s)?;
    Ok(())
}
