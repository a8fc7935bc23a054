//! `wormtouch bench`: the work–precision benchmarks of the mechanics (error against time
//! across mesh presets) and of the channel stepping (error against time across step
//! tolerances), printed as tables and drawn log–log as PNG/SVG.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, ValueEnum};
use indicatif::ProgressBar;
use wormtouch::figures::{plot, workprecision};
use wormtouch::scene::MeshPreset;

/// Which benchmark.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Which {
    /// Mechanics across presets.
    Mech,
    /// Channel stepping across tolerances.
    Channels,
    /// Both.
    All,
}

/// Arguments of `wormtouch bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Which benchmark.
    #[arg(value_enum, default_value = "all")]
    pub which: Which,
    /// Where the plots go.
    #[arg(long, default_value = "docs/figures")]
    pub out: PathBuf,
    /// Mesh presets of the mechanics study, coarse to fine; the last is the reference.
    #[arg(long, value_delimiter = ',', default_value = "fast,standard,fine")]
    pub presets: Vec<MeshPreset>,
    /// Deepest depth of the mechanics study, µm.
    #[arg(long, default_value_t = 10.0)]
    pub w_max: f64,
    /// Print one JSON document on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Runs `wormtouch bench`.
pub fn run(args: BenchArgs) -> anyhow::Result<ExitCode> {
    std::fs::create_dir_all(&args.out)?;
    let bar = ProgressBar::new_spinner();
    let mut doc = serde_json::Map::new();
    let mut files = Vec::new();
    if matches!(args.which, Which::Channels | Which::All) {
        bar.set_message("channels work–precision");
        let pts = workprecision::channels_study(&[1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10])?;
        let p = workprecision::panel("channel stepping (10 µm step, 1 realization)", &pts);
        files.extend(plot::render(
            &[p],
            1,
            &args.out.join("workprecision_channels"),
        )?);
        doc.insert("channels".into(), serde_json::to_value(&pts)?);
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
            &args.out.join("workprecision_mechanics"),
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
            if name == "files" {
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
