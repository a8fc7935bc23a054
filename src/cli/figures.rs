//! `wormtouch figures`: regenerate the model's side of the paper's figures as PNG and SVG,
//! with captions (`captions.md`, `captions.json`) next to them.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use wormtouch::figures::{self, FigureContext, FigureOptions, plot};
use wormtouch::mechanics::cache;
use wormtouch::scene::MeshPreset;

/// Arguments of `wormtouch figures`.
#[derive(Args, Debug)]
#[command(mut_arg("scene", |a| a.help("Scene file every figure starts from (default: the stiff worm), e.g. scenes/soft_worm.toml; its preset and realizations are the run's.")))]
pub struct FiguresArgs {
    /// Output directory (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Only these figure groups, comma-separated: fig2, fig3, fig4, fig5, fig6, fig7, fig8,
    /// fig9, app2, app13.
    #[arg(long)]
    pub only: Option<String>,
    /// Mesh preset of the mechanics (fast, standard, fine, reference).
    #[arg(long, default_value = "fast")]
    pub preset: MeshPreset,
    /// Realizations of the channel population per prediction (64: enough that the paired
    /// comparisons behind the checks are decided beyond 2 standard errors).
    #[arg(long, default_value_t = 64)]
    pub realizations: usize,
    /// The scene (`--scene`).
    #[command(flatten)]
    pub scene: super::SceneArgs,
    /// The deformation library cache (`--cache DIR`).
    #[command(flatten)]
    pub cache: super::CacheArgs,
    /// Channel stepping: error-budgeted by default, `--exact` for the exact settings.
    #[command(flatten)]
    pub channels: super::ChannelArgs,
    /// Print one JSON document (files, captions, checks) on stdout.
    #[arg(long)]
    pub json: bool,
    /// Rewrite the generated `figures` region of this Markdown file (between the lines
    /// `<!-- generated:figures begin -->` and `<!-- generated:figures end -->`) with every
    /// check this run measured: docs/VALIDATION.md. A run of opt-in figures alone
    /// (`--only sensitivity`) rewrites its own region, `figures-sensitivity`.
    #[arg(long)]
    pub validation: Option<PathBuf>,
    /// Exit 1 when any reproduction check differs from the paper (without it, the
    /// differences are listed and the command exits 0 once every figure is written).
    #[arg(long)]
    pub strict: bool,
}

/// Runs `wormtouch figures`. Exit 2 when a figure cannot be made; with `--strict`, exit 1
/// when a reproduction check differs from the paper.
pub fn run(args: FiguresArgs) -> anyhow::Result<ExitCode> {
    if args.realizations == 0 {
        anyhow::bail!("--realizations 0: expected at least 1");
    }
    let selected = figures::select(args.only.as_deref())?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let options = FigureOptions {
        preset: args.preset,
        realizations: args.realizations,
        cache_dir: cache::cache_dir(args.cache.dir()),
        scene: match &args.scene.file {
            Some(p) => Some(wormtouch::scene::Scene::from_file(p)?),
            None => None,
        },
        ensemble: args.channels.ensemble(),
        ..FigureOptions::default()
    };
    let bar = ProgressBar::new(selected.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{bar:20}] {pos}/{len} {elapsed} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let bar2 = bar.clone();
    let mut progress = move |m: &str| bar2.set_message(m.to_string());
    let mut ctx = FigureContext::new(options, &mut progress);
    let mut made = Vec::new();
    let mut files = Vec::new();
    let mut errors = Vec::new();
    for (id, build) in selected {
        bar.set_message(id.to_string());
        // One figure that cannot be made does not stop the others; it is reported and
        // the command exits 2 at the end.
        match build(&mut ctx) {
            Ok(fig) => {
                files.extend(plot::render(&fig.panels, fig.columns, &args.out.join(id))?);
                for a in &fig.attachments {
                    files.push(a.write(&args.out)?);
                }
                made.push(fig);
            }
            Err(e) => {
                bar.suspend(|| eprintln!("wormtouch: error: figure {id}: {e}"));
                errors.push(format!("{id}: {e}"));
            }
        }
        bar.inc(1);
    }
    let solves = ctx.solves;
    drop(ctx);
    bar.finish_and_clear();
    files.extend(figures::write_captions(&args.out, &made)?);
    let failed: Vec<String> = made
        .iter()
        .flat_map(|f| {
            f.checks
                .iter()
                .filter(|c| !c.passed)
                .map(|c| c.name.clone())
        })
        .collect();
    if args.json {
        let doc = serde_json::json!({
            "files": files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>(),
            "figures": made.iter().map(|f| serde_json::json!({
                "id": f.id, "title": f.title, "caption": f.caption, "checks": f.checks,
            })).collect::<Vec<_>>(),
            "mechanics_solves": solves,
            "failed_checks": failed,
            "errors": errors,
        });
        super::print_json(&doc)?;
    } else {
        for f in &made {
            println!("{}: {}", f.id, f.title);
            for c in &f.checks {
                println!(
                    "  [{}] {}: {}",
                    if c.passed { "ok" } else { "FAIL" },
                    c.name,
                    c.measured
                );
            }
        }
        println!(
            "{} files in {} ({solves} mechanics solves)",
            files.len(),
            args.out.display()
        );
    }
    if let Some(doc) = &args.validation {
        let text =
            std::fs::read_to_string(doc).with_context(|| format!("reading {}", doc.display()))?;
        let command = format!(
            "wormtouch figures --out {} --preset {} --realizations {}{}{} --validation {}",
            args.out.display(),
            args.preset,
            args.realizations,
            args.scene
                .file
                .as_ref()
                .map(|s| format!(" --scene {}", s.display()))
                .unwrap_or_default(),
            args.only
                .as_deref()
                .map(|o| format!(" --only {o}"))
                .unwrap_or_default(),
            doc.display()
        );
        let body = figures::validation::figures_section(&made, &command);
        // The default set writes the region `figures`; a run of opt-in figures alone (the
        // sensitivity map) writes its own, `figures-<id>…`, so neither overwrites the other.
        let opt_in = |id: &str| figures::OPT_IN.iter().any(|(name, _)| *name == id);
        let region = if !made.is_empty() && made.iter().all(|f| opt_in(f.id)) {
            let ids: Vec<&str> = made.iter().map(|f| f.id).collect();
            format!("figures-{}", ids.join("-"))
        } else {
            "figures".to_string()
        };
        let new =
            figures::validation::replace_region(&text, &region, &body, &doc.display().to_string())?;
        std::fs::write(doc, new).with_context(|| format!("writing {}", doc.display()))?;
    }
    let checks: usize = made.iter().map(|f| f.checks.len()).sum();
    if !failed.is_empty() {
        eprintln!(
            "wormtouch: {} of {checks} reproduction checks differ from the paper (each caption \
             says how and why): {}",
            failed.len(),
            failed.join("; ")
        );
    }
    Ok(if !errors.is_empty() {
        ExitCode::from(2)
    } else if args.strict && !failed.is_empty() {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
