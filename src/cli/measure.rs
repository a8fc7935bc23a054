//! `wormtouch measure FILES... [--rig R] [--trace ...] [--scene S] [--metadata SHEET.csv]
//! [--where KEY=VALUE] [--json | --csv OUT] [--plots DIR]`: the lab's response measurements
//! (`analysis::measure_sweep`) of every stimulus of every sweep, grouped per cell by stimulus
//! and pooled across cells (docs/measure.md).
//!
//! Files are read one at a time (memory stays that of one file); a file that cannot be read
//! is reported on stderr and in the JSON `errors` and skipped. Exit status: 0 when at least
//! one file was measured, 2 when every file failed (or on bad arguments).

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::{Context, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use wormtouch::analysis::{
    DetectParams, Exclusions, MetadataSheet, PeakParams, QcSettings, Response, WhereFilter,
    measure_sweep, qc_recording,
};
use wormtouch::mechanics::DeformationLibrary;
use wormtouch::predict::{PredictOptions, predict_sweep};
use wormtouch::rig::RigSettings;
use wormtouch::scene::Scene;
use wormtouch::sources::{Recording, TraceKind};
use wormtouch::stimulus::{self, Drive, RecordingRig, StimulusError};

use super::RigArgs;

mod output;

use output::{print_text, write_csv, write_plots};

/// Arguments of `wormtouch measure`.
#[derive(Args, Debug)]
#[command(mut_arg("scene", |a| a.help("Scene file (TOML): also predict every sweep from its stimulus (the same stimulus path as `predict --recording`) and measure the prediction the same way; the predicted values appear beside the recorded ones. Its `[rig]` is the rig when --rig is not given.")))]
pub struct MeasureArgs {
    /// Recordings (Patchmaster bundles, MCAP sessions), measured one at a time.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// How the recordings' traces are read.
    #[command(flatten)]
    pub rig: RigArgs,
    /// The scene (`--scene`).
    #[command(flatten)]
    pub scene: super::SceneArgs,
    /// Realizations of the channel population for --scene predictions (default 4, with the
    /// ensemble's fast settings; the scene's own count with --realizations 0).
    #[arg(long, default_value_t = 4, value_name = "N")]
    pub realizations: usize,
    /// The lab's per-cell metadata sheet (CSV with a `Cell ID` column); its columns are
    /// joined to each cell (docs/measure.md says how rows are matched).
    #[arg(long, value_name = "SHEET.csv")]
    pub metadata: Option<PathBuf>,
    /// Keep only cells whose sheet row satisfies KEY=VALUE (repeatable; `included=1`;
    /// `rs=<210` keeps values ≤ 210). Cells without a row are then left out.
    #[arg(long = "where", value_name = "KEY=VALUE", requires = "metadata")]
    pub where_: Vec<String>,
    /// Print one JSON document on stdout.
    #[arg(long, conflicts_with = "csv")]
    pub json: bool,
    /// Write one CSV row per stimulus to this file.
    #[arg(long, value_name = "OUT")]
    pub csv: Option<PathBuf>,
    /// Write current–depth, charge–depth and on/off-ratio plots (PNG and SVG) here.
    #[arg(long, value_name = "DIR")]
    pub plots: Option<PathBuf>,
    /// The deformation library cache (`--cache DIR`).
    #[command(flatten)]
    pub cache: super::CacheArgs,
}

/// What one response measured.
#[derive(Debug, Clone, Serialize)]
pub struct Values {
    /// Whether a peak above threshold was found.
    pub detected: bool,
    /// Peak of the smoothed, leak-subtracted current, pA (inward negative; 0: none).
    pub peak_pa: f64,
    /// Stimulus start → peak, ms.
    pub t_peak_ms: Option<f64>,
    /// Stimulus start → first half-maximum, ms.
    pub tau_act_ms: Option<f64>,
    /// Single-exponential decay τ, ms (only when the fit converged).
    pub tau_decay_ms: Option<f64>,
    /// Peak → first fall to half, ms.
    pub t_half_ms: Option<f64>,
    /// Charge over 150 ms from the stimulus, pC.
    pub charge_pc: f64,
}

impl Values {
    fn of(r: &Response) -> Values {
        Values {
            detected: r.detected,
            peak_pa: r.peak_pa,
            t_peak_ms: r.peak_time_ms.map(|t| t - r.stimulus.start_ms),
            tau_act_ms: r.activation_ms,
            tau_decay_ms: r.decay_fit.as_ref().filter(|f| f.converged).map(|f| f.tau),
            t_half_ms: r.decay_half_ms,
            charge_pc: r.charge_pc,
        }
    }
}

/// One row: one stimulus of one sweep.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    file: String,
    cell: usize,
    cell_label: String,
    series: usize,
    protocol: String,
    sweep: usize,
    stimulus: usize,
    kind: &'static str,
    start_ms: f64,
    stop_ms: f64,
    size_um: f64,
    position_um: f64,
    velocity_um_per_s: f64,
    #[serde(flatten)]
    recorded: Values,
    #[serde(skip_serializing_if = "Option::is_none")]
    predicted: Option<Values>,
    qc_pass: bool,
    qc_reasons: Vec<String>,
}

/// Mean and SEM over n values.
#[derive(Debug, Clone, Copy, Serialize)]
struct Stat {
    mean: f64,
    sem: Option<f64>,
    n: usize,
}

fn stat(values: impl IntoIterator<Item = f64>) -> Option<Stat> {
    let v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    let n = v.len();
    let mean = v.iter().sum::<f64>() / n as f64;
    let sem = (n > 1).then(|| {
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        (var / n as f64).sqrt()
    });
    Some(Stat { mean, sem, n })
}

/// The grouping key of a stimulus: protocol, its number in the sweep, its kind, size and
/// position rounded to 0.01 µm.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
struct StimKey {
    protocol: String,
    stimulus: usize,
    kind: &'static str,
    size_cum: i64,
    position_cum: i64,
}

impl StimKey {
    fn of(r: &Row) -> StimKey {
        StimKey {
            protocol: r.protocol.clone(),
            stimulus: r.stimulus,
            kind: r.kind,
            size_cum: (r.size_um * 100.0).round() as i64,
            position_cum: (r.position_um * 100.0).round() as i64,
        }
    }
}

/// Technical replicates of one stimulus on one cell, averaged.
#[derive(Debug, Clone, Serialize)]
struct CellStimulus {
    file: String,
    cell: usize,
    cell_label: String,
    protocol: String,
    stimulus: usize,
    kind: &'static str,
    size_um: f64,
    position_um: f64,
    /// Sweeps averaged.
    n: usize,
    peak_pa: f64,
    charge_pc: f64,
    t_peak_ms: Option<f64>,
    tau_act_ms: Option<f64>,
    tau_decay_ms: Option<f64>,
    t_half_ms: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    predicted_peak_pa: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    predicted_charge_pc: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    metadata: Option<BTreeMap<String, String>>,
}

/// One stimulus pooled across cells (each cell's mean counts once).
#[derive(Debug, Clone, Serialize)]
struct Pooled {
    protocol: String,
    stimulus: usize,
    kind: &'static str,
    size_um: f64,
    position_um: f64,
    peak_pa: Stat,
    charge_pc: Stat,
    #[serde(skip_serializing_if = "Option::is_none")]
    tau_decay_ms: Option<Stat>,
    #[serde(skip_serializing_if = "Option::is_none")]
    t_half_ms: Option<Stat>,
    #[serde(skip_serializing_if = "Option::is_none")]
    predicted_peak_pa: Option<Stat>,
}

/// Off/on peak ratio of one protocol's step pairs (stimulus 2 / stimulus 1 of a sweep),
/// pooled across cells by on-step size.
#[derive(Debug, Clone, Serialize)]
struct OnOff {
    protocol: String,
    size_um: f64,
    ratio: Stat,
}

/// A series measured with no stimulus, or a file or series that could not be measured.
#[derive(Debug, Clone, Serialize)]
struct Note {
    file: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    cell: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    series: Option<usize>,
    message: String,
}

#[derive(Serialize)]
struct Output {
    files: usize,
    files_measured: usize,
    rows: Vec<Row>,
    cells: Vec<CellStimulus>,
    pooled: Vec<Pooled>,
    on_off: Vec<OnOff>,
    /// Sweeps skipped because a sidecar excludes them.
    excluded_sweeps: usize,
    /// Cells left out by --where (or missing from the sheet while --where is given).
    filtered_cells: usize,
    no_stimulus: Vec<Note>,
    errors: Vec<Note>,
    #[serde(skip_serializing_if = "Option::is_none")]
    prediction: Option<PredictionInfo>,
}

#[derive(Serialize)]
struct PredictionInfo {
    scene: String,
    scene_key: String,
    realizations: usize,
    settings: &'static str,
}

/// The --scene predictor: the scene and a library deep enough for the files seen so far.
struct Model {
    scene: Scene,
    library: Option<(Arc<DeformationLibrary>, f64)>,
    options: PredictOptions,
    cache: Option<PathBuf>,
}

impl Model {
    fn predict(&mut self, depth_um: &[f64], rate_hz: f64) -> anyhow::Result<Vec<f64>> {
        let deepest = depth_um.iter().fold(0.0f64, |m, &w| m.max(w));
        let need = (deepest + 0.5).ceil().max(1.0);
        if self.library.as_ref().is_none_or(|(_, w)| *w < need) {
            let (lib, _) = super::library_with_progress(&self.scene, need, self.cache.as_deref())?;
            self.library = Some((Arc::new(lib), need));
        }
        let lib = self
            .library
            .as_ref()
            .map(|(l, _)| l.clone())
            .context("library")?;
        let p = predict_sweep(&self.scene, lib, depth_um, rate_hz, &self.options)?;
        Ok(p.current_mean_pa)
    }
}

/// Runs `wormtouch measure`.
pub fn run(args: MeasureArgs) -> anyhow::Result<ExitCode> {
    let sheet = args
        .metadata
        .as_deref()
        .map(MetadataSheet::read)
        .transpose()?;
    let filters: Vec<WhereFilter> = match &sheet {
        Some(s) => args
            .where_
            .iter()
            .map(|w| WhereFilter::parse(w, s))
            .collect::<Result<_, _>>()?,
        None => Vec::new(),
    };
    // Bad rig arguments are bad input for every file: refuse them before the batch.
    args.rig.profile()?;
    args.rig.overrides()?;
    let mut model = match &args.scene.file {
        Some(path) => {
            let mut scene = Scene::from_file(path)?;
            if args.realizations > 0 {
                scene.channels.realizations = args.realizations;
            }
            scene.validate("--scene")?;
            Some(Model {
                scene,
                library: None,
                options: PredictOptions {
                    ensemble: wormtouch::channels::EnsembleOptions::fast(),
                    variance: false,
                },
                cache: args.cache.dir.clone(),
            })
        }
        None => None,
    };
    let scene_rig = model
        .as_ref()
        .map_or_else(RigSettings::default, |m| m.scene.rig.clone());
    let bar = ProgressBar::new(args.files.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{spinner} measure [{bar:30}] {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut out = Output {
        files: args.files.len(),
        files_measured: 0,
        rows: Vec::new(),
        cells: Vec::new(),
        pooled: Vec::new(),
        on_off: Vec::new(),
        excluded_sweeps: 0,
        filtered_cells: 0,
        no_stimulus: Vec::new(),
        errors: Vec::new(),
        prediction: None,
    };
    let mut cell_meta: BTreeMap<(String, usize), BTreeMap<String, String>> = BTreeMap::new();
    for file in &args.files {
        bar.set_message(file.display().to_string());
        let result = measure_file(
            file,
            &args,
            &scene_rig,
            sheet.as_ref(),
            &filters,
            model.as_mut(),
            &mut out,
            &mut cell_meta,
        );
        match result {
            Ok(()) => out.files_measured += 1,
            Err(e) => {
                let message = super::one_line(&e);
                bar.suspend(|| eprintln!("wormtouch: {}: skipped: {message}", file.display()));
                out.errors.push(Note {
                    file: file.display().to_string(),
                    cell: None,
                    series: None,
                    message,
                });
            }
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    for n in &out.no_stimulus {
        eprintln!("wormtouch: {}: {}", n.file, n.message);
    }
    out.cells = group_cells(&out.rows, &cell_meta);
    out.pooled = pool(&out.cells);
    out.on_off = on_off(&out.rows);
    out.prediction = match &model {
        Some(m) => Some(PredictionInfo {
            scene: args
                .scene
                .file
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_default(),
            scene_key: m.scene.key()?,
            realizations: m.scene.channels.realizations,
            settings: "EnsembleOptions::fast() (0.01 pA/realization error budget, tabulated chain)",
        }),
        None => None,
    };
    if let Some(path) = &args.csv {
        write_csv(path, &out.rows)
            .with_context(|| format!("{}: cannot write CSV", path.display()))?;
    }
    if let Some(dir) = &args.plots {
        write_plots(dir, &out).with_context(|| format!("--plots {}", dir.display()))?;
    }
    if args.json {
        super::print_json(&out)?;
    } else {
        print_text(&out)?;
    }
    Ok(if out.files_measured == 0 {
        ExitCode::from(2)
    } else {
        ExitCode::SUCCESS
    })
}

/// Measures one file into `out`. An error skips the whole file.
#[allow(clippy::too_many_arguments)]
fn measure_file(
    file: &Path,
    args: &MeasureArgs,
    scene_rig: &RigSettings,
    sheet: Option<&MetadataSheet>,
    filters: &[WhereFilter],
    mut model: Option<&mut Model>,
    out: &mut Output,
    cell_meta: &mut BTreeMap<(String, usize), BTreeMap<String, String>>,
) -> anyhow::Result<()> {
    let (recording, rig) = args.rig.read(file, scene_rig)?;
    let exclusions = Exclusions::load_for(&recording, file)?;
    let qc = qc_by_sweep(&recording, &rig);
    let name = file.display().to_string();
    let (rows_before, notes_before) = (out.rows.len(), out.no_stimulus.len());
    let mut cells_kept = 0;
    for (g, group) in recording.groups.iter().enumerate() {
        let cell = g + 1;
        let row = sheet.and_then(|s| s.row_for(file, &group.label).map(|r| (s, r)));
        if !filters.is_empty() && !row.is_some_and(|(_, r)| filters.iter().all(|f| f.keeps(r))) {
            out.filtered_cells += 1;
            continue;
        }
        cells_kept += 1;
        if let Some((s, r)) = row {
            cell_meta.insert(
                (name.clone(), cell),
                s.fields(r)
                    .into_iter()
                    .map(|(k, v)| (k.to_string(), v.to_string()))
                    .collect(),
            );
        }
        for (si, series) in group.series.iter().enumerate() {
            let at_series = format!("{name}: cell {cell} series {}", si + 1);
            let note = |message: String| Note {
                file: name.clone(),
                cell: Some(cell),
                series: Some(si + 1),
                message,
            };
            if let Err(e) = stimulus::series_stimulus_check(series, &rig, &at_series) {
                match e {
                    StimulusError::NoStimulus { .. } => out.no_stimulus.push(note(e.to_string())),
                    other => out.errors.push(note(other.to_string())),
                }
                continue;
            }
            for (wi, sweep) in series.sweeps.iter().enumerate() {
                if exclusions.is_excluded(cell, si + 1, wi + 1) {
                    out.excluded_sweeps += 1;
                    continue;
                }
                let at = format!("{at_series} sweep {}", wi + 1);
                let measured = measure_one(series, sweep, &rig, &at, model.as_deref_mut());
                let (stim, current_rate, recorded, predicted) = match measured {
                    Ok(m) => m,
                    Err(e) => {
                        out.errors.push(note(super::one_line(&e)));
                        continue;
                    }
                };
                let (qc_pass, qc_reasons) = qc
                    .get(&(cell, si + 1, wi + 1))
                    .cloned()
                    .unwrap_or((false, vec!["no QC row".into()]));
                let _ = current_rate;
                for (k, s) in stim.iter().enumerate() {
                    out.rows.push(Row {
                        file: name.clone(),
                        cell,
                        cell_label: group.label.clone(),
                        series: si + 1,
                        protocol: series.label.clone(),
                        sweep: wi + 1,
                        stimulus: k + 1,
                        kind: s.kind.name(),
                        start_ms: s.start_ms,
                        stop_ms: s.stop_ms,
                        size_um: s.size_um,
                        position_um: s.position_um,
                        velocity_um_per_s: s.velocity_um_per_s,
                        recorded: Values::of(&recorded[k]),
                        predicted: predicted.as_ref().and_then(|p| p.get(k)).map(Values::of),
                        qc_pass,
                        qc_reasons: qc_reasons.clone(),
                    });
                }
            }
        }
    }
    if cells_kept > 0 && out.rows.len() == rows_before && out.no_stimulus.len() > notes_before {
        bail!(
            "no series has a stimulus to measure ({} series without one; first: {})",
            out.no_stimulus.len() - notes_before,
            out.no_stimulus[notes_before].message
        );
    }
    Ok(())
}

type Measured = (
    Vec<wormtouch::analysis::DetectedStimulus>,
    f64,
    Vec<Response>,
    Option<Vec<Response>>,
);

/// One sweep: its stimuli from the command (the one stimulus path), the recorded current's
/// responses, and the prediction's when there is a model.
fn measure_one(
    series: &wormtouch::sources::Series,
    sweep: &wormtouch::sources::Sweep,
    rig: &RecordingRig,
    at: &str,
    model: Option<&mut Model>,
) -> anyhow::Result<Measured> {
    let stim = stimulus::sweep_stimulus(series, sweep, rig, Drive::Command, at)?;
    let Some(current) = sweep.trace(TraceKind::Current) else {
        bail!("{at}: no current trace");
    };
    if current.unit != "A" {
        bail!(
            "{at}: current trace {:?} is in {:?}: expected A",
            current.label,
            current.unit
        );
    }
    let current_pa: Vec<f64> = current.samples.iter().map(|v| v * 1e12).collect();
    let rate = current.sample_rate_hz();
    let (detect, peaks) = (DetectParams::default(), PeakParams::default());
    let m = measure_sweep(
        &stim.depth_um,
        stim.sample_rate_hz,
        &current_pa,
        rate,
        &detect,
        &peaks,
    )
    .with_context(|| at.to_string())?;
    let predicted = match model {
        Some(model) => {
            let predicted_pa = model
                .predict(&stim.depth_um, stim.sample_rate_hz)
                .with_context(|| format!("{at}: prediction"))?;
            let windows: Vec<_> = m.stimuli.iter().map(|s| s.window()).collect();
            let p = wormtouch::analysis::measure_responses(
                &predicted_pa,
                stim.sample_rate_hz,
                &windows,
                &peaks,
            )
            .with_context(|| format!("{at}: predicted current"))?;
            Some(p.responses)
        }
        None => None,
    };
    Ok((m.stimuli, rate, m.measurement.responses, predicted))
}

/// QC pass and reasons per (cell, series, sweep), all from 1.
fn qc_by_sweep(
    recording: &Recording,
    rig: &RecordingRig,
) -> BTreeMap<(usize, usize, usize), (bool, Vec<String>)> {
    let settings = QcSettings {
        volts_per_um: rig.settings.volts_per_um,
        ..QcSettings::default()
    };
    qc_recording(recording, &settings)
        .into_iter()
        .filter_map(|r| Some(((r.cell, r.series, r.sweep?), (r.pass, r.reasons))))
        .collect()
}

fn mean_opt(v: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    stat(v.flatten()).map(|s| s.mean)
}

fn group_cells(
    rows: &[Row],
    meta: &BTreeMap<(String, usize), BTreeMap<String, String>>,
) -> Vec<CellStimulus> {
    let mut groups: BTreeMap<(String, usize, StimKey), Vec<&Row>> = BTreeMap::new();
    for r in rows {
        groups
            .entry((r.file.clone(), r.cell, StimKey::of(r)))
            .or_default()
            .push(r);
    }
    groups
        .into_iter()
        .map(|((file, cell, key), rs)| {
            let first = rs[0];
            let mean = |f: &dyn Fn(&Row) -> f64| {
                stat(rs.iter().map(|r| f(r))).map_or(f64::NAN, |s| s.mean)
            };
            let predicted = rs.iter().all(|r| r.predicted.is_some());
            CellStimulus {
                metadata: meta.get(&(file.clone(), cell)).cloned(),
                file,
                cell,
                cell_label: first.cell_label.clone(),
                protocol: key.protocol,
                stimulus: key.stimulus,
                kind: key.kind,
                size_um: mean(&|r| r.size_um),
                position_um: mean(&|r| r.position_um),
                n: rs.len(),
                peak_pa: mean(&|r| r.recorded.peak_pa),
                charge_pc: mean(&|r| r.recorded.charge_pc),
                t_peak_ms: mean_opt(rs.iter().map(|r| r.recorded.t_peak_ms)),
                tau_act_ms: mean_opt(rs.iter().map(|r| r.recorded.tau_act_ms)),
                tau_decay_ms: mean_opt(rs.iter().map(|r| r.recorded.tau_decay_ms)),
                t_half_ms: mean_opt(rs.iter().map(|r| r.recorded.t_half_ms)),
                predicted_peak_pa: predicted
                    .then(|| mean_opt(rs.iter().map(|r| r.predicted.as_ref().map(|p| p.peak_pa))))
                    .flatten(),
                predicted_charge_pc: predicted
                    .then(|| mean_opt(rs.iter().map(|r| r.predicted.as_ref().map(|p| p.charge_pc))))
                    .flatten(),
            }
        })
        .collect()
}

fn pool(cells: &[CellStimulus]) -> Vec<Pooled> {
    let mut groups: BTreeMap<StimKey, Vec<&CellStimulus>> = BTreeMap::new();
    for c in cells {
        let key = StimKey {
            protocol: c.protocol.clone(),
            stimulus: c.stimulus,
            kind: c.kind,
            size_cum: (c.size_um * 100.0).round() as i64,
            position_cum: (c.position_um * 100.0).round() as i64,
        };
        groups.entry(key).or_default().push(c);
    }
    groups
        .into_iter()
        .filter_map(|(key, cs)| {
            Some(Pooled {
                size_um: key.size_cum as f64 / 100.0,
                position_um: key.position_cum as f64 / 100.0,
                peak_pa: stat(cs.iter().map(|c| c.peak_pa))?,
                charge_pc: stat(cs.iter().map(|c| c.charge_pc))?,
                tau_decay_ms: stat(cs.iter().filter_map(|c| c.tau_decay_ms)),
                t_half_ms: stat(cs.iter().filter_map(|c| c.t_half_ms)),
                predicted_peak_pa: stat(cs.iter().filter_map(|c| c.predicted_peak_pa)),
                protocol: key.protocol,
                stimulus: key.stimulus,
                kind: key.kind,
            })
        })
        .collect()
}

fn on_off(rows: &[Row]) -> Vec<OnOff> {
    // Per cell and on-size: the mean ratio over its sweeps; then pooled across cells.
    let mut per_cell: BTreeMap<(String, i64, String, usize), Vec<f64>> = BTreeMap::new();
    let mut by_sweep: BTreeMap<(&str, usize, usize, usize), Vec<&Row>> = BTreeMap::new();
    for r in rows {
        by_sweep
            .entry((r.file.as_str(), r.cell, r.series, r.sweep))
            .or_default()
            .push(r);
    }
    for rs in by_sweep.values() {
        let (Some(on), Some(off)) = (
            rs.iter().find(|r| r.stimulus == 1),
            rs.iter().find(|r| r.stimulus == 2),
        ) else {
            continue;
        };
        if on.size_um > 0.0
            && off.size_um < 0.0
            && on.recorded.detected
            && on.recorded.peak_pa != 0.0
        {
            per_cell
                .entry((
                    on.protocol.clone(),
                    (on.size_um * 100.0).round() as i64,
                    on.file.clone(),
                    on.cell,
                ))
                .or_default()
                .push(off.recorded.peak_pa / on.recorded.peak_pa);
        }
    }
    let mut pooled: BTreeMap<(String, i64), Vec<f64>> = BTreeMap::new();
    for ((protocol, size, _, _), ratios) in per_cell {
        if let Some(s) = stat(ratios) {
            pooled.entry((protocol, size)).or_default().push(s.mean);
        }
    }
    pooled
        .into_iter()
        .filter_map(|((protocol, size), v)| {
            Some(OnOff {
                protocol,
                size_um: size as f64 / 100.0,
                ratio: stat(v)?,
            })
        })
        .collect()
}
