//! `wormtouch export IN... --nwb OUT.nwb [--rig R] [--trace ...] [--metadata SHEET.csv]
//! [--scene S] [--qc] [--measure] [--predict]`: recordings of one cell or one worm to an NWB
//! 2.x file (`export::nwb`, `docs/nwb.md`).

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::Context as _;
use clap::Args;
use wormtouch::analysis::{MetadataSheet, QcSettings};
use wormtouch::export::nwb::{ExportOptions, SweepPredictor, export_nwb};
use wormtouch::mechanics::DeformationLibrary;
use wormtouch::predict::{PredictOptions, Prediction, predict_sweep};
use wormtouch::rig::RigSettings;
use wormtouch::scene::Scene;

/// Arguments of `wormtouch export`.
#[derive(Args, Debug)]
#[command(mut_arg("scene", |a| a.help("Scene for --predict (and the fallback rig); without it: the scene the first input attaches (the demo's), else the paper's stiff worm.")))]
pub struct ExportArgs {
    /// The recordings of one cell or one worm: Patchmaster bundles (`.dat`) and MCAP
    /// sessions, in time order.
    #[arg(required = true, value_name = "IN")]
    pub inputs: Vec<PathBuf>,
    /// The NWB file to write (replaced if it exists; written to a temporary file beside it
    /// and renamed when complete).
    #[arg(long, value_name = "OUT.nwb")]
    pub nwb: PathBuf,
    #[command(flatten)]
    pub rig: super::RigArgs,
    /// The lab's per-cell metadata sheet (CSV: `Cell ID`, `Strain`, `Age`, `Stage`, `Sex`,
    /// `Genotype`, `Worm`, `Lab`, `Institution`, `Experimenter`, …): the subject and lab
    /// fields of the file. NWB archives require the subject's age and sex.
    #[arg(long, value_name = "SHEET.csv")]
    pub metadata: Option<PathBuf>,
    /// The scene (`--scene`).
    #[command(flatten)]
    pub scene: super::SceneArgs,
    /// Store QC against the inclusion criteria (per sweep and per series).
    #[arg(long)]
    pub qc: bool,
    /// Store the lab's measurement of every stimulus' response (`wormtouch measure`).
    #[arg(long)]
    pub measure: bool,
    /// Store the predicted current of every sweep (mean and SD) and the scene.
    #[arg(long)]
    pub predict: bool,
    /// Realizations for --predict (default 4, with the ensemble's fast settings, as
    /// `measure --scene`; 0 keeps the scene's count).
    #[arg(long, default_value_t = 4)]
    pub realizations: usize,
    /// Cache directory for the deformation library (--predict).
    #[arg(long, value_name = "DIR")]
    pub cache: Option<PathBuf>,
    /// Largest leak allowed by --qc, pA.
    #[arg(long, default_value_t = 10.0)]
    pub max_leak_pa: f64,
    /// Largest series resistance allowed by --qc, MΩ.
    #[arg(long, default_value_t = 210.0)]
    pub max_rs_mohm: f64,
    /// Print one JSON document (the export report) instead of a summary.
    #[arg(long)]
    pub json: bool,
}

/// The --predict model: the scene and a library deep enough for the sweeps seen so far.
struct Model {
    scene: Scene,
    /// The scene's key and TOML text, written (or failed) once, before any export.
    scene_key: String,
    scene_toml: String,
    origin: String,
    library: Option<(Arc<DeformationLibrary>, f64)>,
    options: PredictOptions,
    cache: Option<PathBuf>,
}

impl SweepPredictor for Model {
    fn predict(&mut self, depth_um: &[f64], rate_hz: f64) -> Result<Prediction, String> {
        let deepest = depth_um.iter().fold(0.0f64, |m, &w| m.max(w));
        let need = (deepest + 0.5).ceil().max(1.0);
        if self.library.as_ref().is_none_or(|(_, w)| *w < need) {
            let (lib, _) = super::library_with_progress(&self.scene, need, self.cache.as_deref())
                .map_err(|e| super::one_line(&e))?;
            self.library = Some((Arc::new(lib), need));
        }
        let lib = match &self.library {
            Some((l, _)) => l.clone(),
            None => return Err("no deformation library".into()),
        };
        predict_sweep(&self.scene, lib, depth_um, rate_hz, &self.options).map_err(|e| e.to_string())
    }

    fn scene(&self) -> (String, String, String) {
        (
            self.scene_key.clone(),
            self.scene_toml.clone(),
            self.origin.clone(),
        )
    }
}

/// Runs `wormtouch export`.
pub fn run(args: ExportArgs) -> anyhow::Result<ExitCode> {
    let profile = args.rig.profile()?;
    let overrides = args.rig.overrides()?;
    let profile_text = match (&profile, &args.rig.rig) {
        (Some(p), Some(path)) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("--rig {}", path.display()))?;
            Some((p.clone(), path.clone(), text))
        }
        _ => None,
    };
    let sheet = args
        .metadata
        .as_deref()
        .map(MetadataSheet::read)
        .transpose()?;
    if let Some(path) = &args.scene.file {
        Scene::from_file(path)?; // bad input before any recording is read
    }
    let mut model = if args.predict {
        let first = &args.inputs[0];
        // The scene a recording attaches is found from its metadata: its layout suffices.
        let layout = wormtouch::sources::RecordingIndex::open(first)?;
        let (mut scene, origin) =
            super::replay::replay_scene(args.scene.file.as_deref(), first, layout.recording())?;
        drop(layout);
        if args.realizations > 0 {
            scene.channels.realizations = args.realizations;
        }
        scene.validate(if args.scene.file.is_some() {
            "--scene"
        } else {
            "<scene>"
        })?;
        Some(Model {
            scene_key: scene.key()?,
            scene_toml: scene.to_toml_string()?,
            scene,
            origin: origin.label(),
            library: None,
            options: PredictOptions {
                ensemble: wormtouch::channels::EnsembleOptions::fast(),
                variance: false,
            },
            cache: args.cache.clone(),
        })
    } else {
        None
    };
    let scene_rig = match (&model, &args.scene.file) {
        (Some(m), _) => m.scene.rig.clone(),
        (None, Some(path)) => Scene::from_file(path)?.rig,
        (None, None) => RigSettings::default(),
    };
    let qc = args.qc.then(|| QcSettings {
        max_leak_pa: args.max_leak_pa,
        max_rs_mohm: args.max_rs_mohm,
        ..QcSettings::default()
    });
    let options = ExportOptions {
        rig_profile: profile_text,
        trace_overrides: overrides,
        scene_rig,
        sheet: sheet.as_ref(),
        qc,
        measure: args.measure,
        predictor: model.as_mut().map(|m| m as &mut dyn SweepPredictor),
    };
    let report = export_nwb(&args.inputs, &args.nwb, options)?;
    if args.json {
        super::print_json(&report)?;
        return Ok(ExitCode::SUCCESS);
    }
    for w in &report.warnings {
        eprintln!("wormtouch: warning: {w}");
    }
    let count = super::inspect::count;
    println!(
        "{} → {}: {}, {}, {}, {} TimeSeries, {}, {}",
        report.inputs.join(", "),
        report.written.path.display(),
        count(report.cells, "cell"),
        count(report.series, "series"),
        count(report.sweeps, "sweep"),
        report.written.series,
        count(report.written.samples as usize, "sample"),
        count(report.written.bytes as usize, "byte")
    );
    println!("session start {}", report.session_start_time);
    if !report.skipped.is_empty() {
        println!(
            "{} left out (partial or unreadable):",
            count(report.skipped.len(), "sweep")
        );
        for s in &report.skipped {
            println!("  {} {}: {}", s.file, s.sweep, s.why);
        }
    }
    if report.excluded_sweeps > 0 {
        println!(
            "{} set aside by the .exclude sidecar: stored and marked (simultaneous_recordings.excluded), not analysed",
            count(report.excluded_sweeps, "sweep")
        );
    }
    let a = &report.analyses;
    if args.qc || args.measure || args.predict {
        println!(
            "analyses (processing/icephys): {} QC sweep rows, {} QC series rows, {} measured responses, {} predicted sweeps",
            a.qc_sweeps, a.qc_series, a.measured_responses, a.predicted_sweeps
        );
    }
    if !report.no_stimulus.is_empty() {
        println!(
            "{} without a stimulus to measure or predict (first: {})",
            count(report.no_stimulus.len(), "sweep"),
            report.no_stimulus[0]
        );
    }
    Ok(ExitCode::SUCCESS)
}
