//! `wormtouch calibrate FILE [--steps 0,2.5,5,7.5,10] [--group G] [--series S] [--json]`:
//! fits the photodiode calibration (µm per volt, 17° mounting angle handled as the lab does)
//! from a calibration series — one sweep per step (the lab's way), or one sweep holding the
//! steps as a staircase — and prints it with the metadata keys a recording stores.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use clap::Args;
use wormtouch::rig::{
    PlateauParams, RigCalibration, RigSettings, SweepCalibrationParams, fit_photodiode,
    fit_photodiode_sweeps,
};
use wormtouch::sources::mcap_session::{SessionCompression, write_recording};
use wormtouch::sources::{TraceKind, open_recording};

/// Arguments of `wormtouch calibrate`.
#[derive(Args, Debug)]
pub struct CalibrateArgs {
    /// Recording holding the calibration series (MCAP session or Patchmaster bundle).
    pub file: PathBuf,
    /// Commanded depths of the calibration steps, µm, in order.
    #[arg(long, value_delimiter = ',', default_value = "0,2.5,5,7.5,10")]
    pub steps: Vec<f64>,
    /// The calibration series (a ProbeCalib series of photodiode steps).
    #[command(flatten)]
    pub series: super::SeriesArgs,
    /// How the recording's traces are read (which trace is the photodiode); the profile's
    /// settings are saved with the calibration.
    #[command(flatten)]
    pub rig: super::RigArgs,
    /// Mounting angle of the stimulator from vertical, degrees.
    #[arg(long, default_value_t = 17.0)]
    pub angle_deg: f64,
    /// Print one JSON document instead of the summary.
    #[arg(long)]
    pub json: bool,
    /// Save the calibration with a recording: write a copy of this recording (MCAP or
    /// Patchmaster) to `--out` as an MCAP session whose `rig.*` metadata holds it, so that
    /// `predict`, `replay` and `live` reuse it (samples are copied bit for bit; attachments
    /// of an MCAP source are not carried over).
    #[arg(long, requires = "out", value_name = "RECORDING")]
    pub apply_to: Option<PathBuf>,
    /// Where `--apply-to` writes the calibrated copy (MCAP).
    #[arg(long, requires = "apply_to", value_name = "OUT.mcap")]
    pub out: Option<PathBuf>,
}

/// Runs `wormtouch calibrate`.
pub fn run(args: CalibrateArgs) -> anyhow::Result<ExitCode> {
    let (recording, resolved) = args.rig.read(&args.file, &RigSettings::default())?;
    let file = args.file.display().to_string();
    let address = args.series.address()?;
    let series = recording
        .series_at(address)
        .map_err(|e| anyhow::anyhow!("{file}: {e}"))?;
    let where_ = format!("{file}: cell {} series {}", address.cell, address.series);
    let mut traces = Vec::new();
    for (k, sweep) in series.sweeps.iter().enumerate() {
        let t = sweep
            .trace(TraceKind::Photodiode)
            .with_context(|| format!("{where_}: sweep {} has no photodiode trace", k + 1))?;
        traces.push(t);
    }
    let Some(first) = traces.first() else {
        bail!("{where_}: the series has no sweeps");
    };
    let rate = first.sample_rate_hz();
    let (method, calibration) = if traces.len() == args.steps.len() && traces.len() > 1 {
        let samples: Vec<&[f64]> = traces.iter().map(|t| t.samples.as_slice()).collect();
        let cal = fit_photodiode_sweeps(
            &samples,
            rate,
            &args.steps,
            args.angle_deg,
            &SweepCalibrationParams::default(),
        )
        .with_context(|| where_.clone())?;
        ("one sweep per step", cal)
    } else if traces.len() == 1 {
        let cal = fit_photodiode(
            &first.samples,
            rate,
            &args.steps,
            args.angle_deg,
            &PlateauParams::default(),
        )
        .with_context(|| where_.clone())?;
        ("staircase in one sweep", cal)
    } else {
        bail!(
            "{where_}: {} sweeps for {} steps; give one sweep per step, or one sweep with all steps",
            traces.len(),
            args.steps.len()
        );
    };
    let rig = RigCalibration {
        settings: RigSettings {
            mounting_angle_deg: args.angle_deg,
            ..resolved.settings
        },
        photodiode: Some(calibration),
    };
    if let (Some(source), Some(out)) = (&args.apply_to, &args.out) {
        let mut recording = open_recording(source).with_context(|| {
            format!(
                "{}: cannot open the recording to calibrate",
                source.display()
            )
        })?;
        for (key, value) in rig.to_metadata() {
            recording.metadata.insert(format!("rig.{key}"), value);
        }
        write_recording(out, &recording, &[], SessionCompression::default())
            .with_context(|| format!("{}: cannot write the calibrated copy", out.display()))?;
        eprintln!(
            "calibration saved with {} in {}",
            source.display(),
            out.display()
        );
    }
    if args.json {
        super::print_json(&serde_json::json!({
            "file": file,
            "cell": address.cell,
            "series": address.series,
            "method": method,
            "calibration": rig.photodiode,
            "metadata_name": RigCalibration::METADATA_NAME,
            "metadata": rig.to_metadata(),
        }))?;
    } else if let Some(pd) = &rig.photodiode {
        let mut out = std::io::stdout().lock();
        writeln!(out, "{where_} ({method}, {} sweeps)", traces.len())?;
        writeln!(
            out,
            "photodiode  {:.6} axial µm/V, offset {:.6} V, mounting angle {}°",
            pd.axial_um_per_volt, pd.offset_v, pd.mounting_angle_deg
        )?;
        writeln!(
            out,
            "fit         rms residual {:.4} axial µm",
            pd.rms_residual_um
        )?;
        writeln!(out, "  step (µm)  level (V)  depth from fit (µm)")?;
        for (s, v) in pd.steps_um.iter().zip(&pd.levels_v) {
            writeln!(out, "  {s:>9}  {v:>9.5}  {:>19.4}", pd.depth_um(*v))?;
        }
        writeln!(out, "metadata record {:?}:", RigCalibration::METADATA_NAME)?;
        for (k, v) in rig.to_metadata() {
            writeln!(out, "  {k} = {v}")?;
        }
    }
    Ok(ExitCode::SUCCESS)
}
