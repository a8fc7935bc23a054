//! One module per subcommand: its `clap` arguments and its `run`.

pub mod bench;
pub mod calibrate;
pub mod convert;
pub mod demo;
pub mod device_sim;
pub mod export;
pub mod figures;
pub mod fit;
pub mod fit_channels;
pub mod gather;
pub mod inspect;
pub mod live;
pub mod measure;
pub mod mech;
pub mod predict;
pub mod preview;
pub mod protocol;
pub mod qc;
pub mod replay;
pub mod scene;
pub mod sweep;

/// An error and its causes on one line: `outer: inner: innermost`.
pub fn one_line(err: &anyhow::Error) -> String {
    let mut parts: Vec<String> = Vec::new();
    for cause in err.chain() {
        let text = cause.to_string();
        if !parts.iter().any(|p| p.contains(&text)) {
            parts.push(text);
        }
    }
    parts.join(": ")
}

/// Writes `value` as pretty JSON on stdout, followed by a newline.
pub fn print_json<T: serde::Serialize>(value: &T) -> anyhow::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    // As an io::Error, so a closed pipe is recognised (and treated as success) by main.
    serde_json::to_writer_pretty(&mut out, value).map_err(std::io::Error::from)?;
    writeln!(out)?;
    Ok(())
}

/// The scene's deformation library up to `w_max_um`, from the cache (`--cache`, else
/// `WORMTOUCH_CACHE`, else the user's cache directory) or solved now with a progress bar on
/// stderr. Returns the library and whether it came from the cache.
pub fn library_with_progress(
    scene: &wormtouch::scene::Scene,
    w_max_um: f64,
    cache_dir: Option<&std::path::Path>,
) -> anyhow::Result<(wormtouch::mechanics::DeformationLibrary, bool)> {
    use anyhow::Context as _;
    use indicatif::{ProgressBar, ProgressStyle};
    use wormtouch::mechanics::{self, Control, Progress, cache};

    let dir = cache::cache_dir(cache_dir);
    let bar = ProgressBar::new(1000);
    bar.set_style(
        ProgressStyle::with_template("{spinner} mechanics {msg} [{bar:30}] {elapsed}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut observer = |p: Progress| {
        let frac = if p.stage == "indent" {
            p.load / w_max_um
        } else {
            0.0
        };
        bar.set_position((frac.clamp(0.0, 1.0) * 1000.0) as u64);
        bar.set_message(format!("{} {:.2}", p.stage, p.load));
        Control::Continue
    };
    let (library, report) =
        mechanics::load_or_build(&scene.mechanics, w_max_um, &dir, &mut observer)
            .context("mechanics of the scene")?;
    bar.finish_and_clear();
    Ok((library, report.is_none()))
}

/// Where the deformation libraries are cached: one flag for every command that needs a
/// library.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct CacheArgs {
    /// Cache directory of deformation libraries (default: $WORMTOUCH_CACHE, else the
    /// user's cache directory); a library missing there is computed and stored.
    #[arg(long = "cache", value_name = "CACHE", env = "WORMTOUCH_CACHE")]
    pub dir: Option<std::path::PathBuf>,
}

impl CacheArgs {
    /// The directory given with `--cache`, if any.
    pub fn dir(&self) -> Option<&std::path::Path> {
        self.dir.as_deref()
    }
}

/// The series a fit reads: each `--series` (`S` within `cell`, or `G.S`), or series 1 of
/// `cell` (default 1) when none is given.
pub fn series_addresses(
    series: &[String],
    cell: Option<usize>,
) -> anyhow::Result<Vec<wormtouch::sources::SeriesAddress>> {
    let cell = cell.unwrap_or(1);
    if cell == 0 {
        anyhow::bail!("--cell 0: cells are counted from 1");
    }
    if series.is_empty() {
        return Ok(vec![wormtouch::sources::SeriesAddress { cell, series: 1 }]);
    }
    series
        .iter()
        .map(|t| {
            wormtouch::sources::SeriesAddress::parse(t, cell)
                .map_err(|e| anyhow::anyhow!("--series {e}"))
        })
        .collect()
}

/// How the channel ensemble is stepped: the error-budgeted settings by default, the exact
/// ones with `--exact` (one flag for every command that predicts a current).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ChannelArgs {
    /// Step the channels exactly (every skipping rule at its tolerance, the exact chain
    /// propagator) instead of the default error-budgeted settings, whose mean current is
    /// within 0.01 pA per realization of the exact one (docs/channels.md) and several
    /// times faster.
    #[arg(long)]
    pub exact: bool,
}

impl ChannelArgs {
    /// The ensemble settings the flag selects.
    pub fn ensemble(&self) -> wormtouch::channels::EnsembleOptions {
        if self.exact {
            wormtouch::channels::EnsembleOptions::default()
        } else {
            wormtouch::channels::EnsembleOptions::fast()
        }
    }
}

/// The scene a command models: one `--scene` flag for every command that takes one. What
/// each command falls back to without it differs, so each states it in its own help
/// (`#[command(mut_arg("scene", ...))]` on the command's arguments).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct SceneArgs {
    /// Scene file (TOML: the mechanics, the neuron, the channels and the rig; see
    /// scenes/ and docs/).
    #[arg(long = "scene", id = "scene", value_name = "SCENE.toml")]
    pub file: Option<std::path::PathBuf>,
}

/// A second scene drawn beside the first: one `--compare` flag for the views that overlay
/// two predictions.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct CompareArgs {
    /// A second scene file (TOML) whose prediction is drawn beside the first (`c` toggles
    /// the comparison in the view).
    #[arg(long = "compare", id = "compare", value_name = "SCENE.toml")]
    pub file: Option<std::path::PathBuf>,
}

/// How a command reads a recording's traces: the rig profile and per-run overrides
/// (`docs/rig.md`).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct RigArgs {
    /// Rig profile: a TOML file with a `[rig]` table (`rigs/*.toml`, or a scene) that sets
    /// the command gain (V/µm), which trace is the current, the command, the photodiode and
    /// the force, whether the recorded command is an already-filtered efference copy, and
    /// the DA channel that drives the stimulator. Without it: the rig the recording stores, else
    /// the scene's `[rig]`, else the paper's rig (0.418 V/µm, roles guessed from labels).
    #[arg(long, value_name = "FILE")]
    pub rig: Option<std::path::PathBuf>,
    /// Which trace plays which role, by position from 1 or by label, overriding the
    /// profile: `current=1,command=2,photodiode=3`; `ROLE=none` says the rig records no
    /// such trace; `ROLE=N:UNIT` sets the unit it must carry (default A for the current,
    /// N for the force, V otherwise).
    #[arg(long, value_name = "ROLE=N,...")]
    pub trace: Option<String>,
}

impl RigArgs {
    /// The profile of `--rig`, if given.
    pub fn profile(&self) -> anyhow::Result<Option<wormtouch::rig::RigSettings>> {
        self.rig
            .as_deref()
            .map(|p| wormtouch::scene::Scene::read_rig_profile(p).map_err(anyhow::Error::from))
            .transpose()
    }

    /// The `--trace` overrides, if given.
    pub fn overrides(&self) -> anyhow::Result<Option<wormtouch::rig::TraceLayout>> {
        self.trace
            .as_deref()
            .map(|t| wormtouch::rig::parse_trace_overrides(t).map_err(anyhow::Error::from))
            .transpose()
    }

    /// Opens `path` and reads it with the rig these arguments name, on top of `scene_rig`
    /// (`stimulus::read_recording`).
    pub fn read(
        &self,
        path: &std::path::Path,
        scene_rig: &wormtouch::rig::RigSettings,
    ) -> anyhow::Result<(
        wormtouch::sources::Recording,
        wormtouch::stimulus::RecordingRig,
    )> {
        let profile = self.profile()?;
        let overrides = self.overrides()?;
        Ok(wormtouch::stimulus::read_recording(
            path,
            profile.as_ref(),
            overrides.as_ref(),
            scene_rig,
        )?)
    }
}

/// Which series of a recording a command works on: `--cell G --series S` (both from 1), or
/// `--series G.S`. Every command and every JSON document names series this way.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct SeriesArgs {
    /// The cell (Patchmaster group), from 1 (default 1).
    #[arg(long, alias = "group", value_name = "G")]
    pub cell: Option<usize>,
    /// The series within the cell, from 1 (default 1); or `G.S` for cell G, series S.
    #[arg(long, value_name = "S|G.S")]
    pub series: Option<String>,
}

impl SeriesArgs {
    /// The address these arguments name (cell 1 series 1 when neither is given).
    pub fn address(&self) -> anyhow::Result<wormtouch::sources::SeriesAddress> {
        let cell = self.cell.unwrap_or(1);
        if cell == 0 {
            anyhow::bail!("--cell 0: cells are counted from 1");
        }
        let address = match &self.series {
            None => wormtouch::sources::SeriesAddress { cell, series: 1 },
            Some(text) => wormtouch::sources::SeriesAddress::parse(text, cell)
                .map_err(|e| anyhow::anyhow!("--series {e}"))?,
        };
        if let (Some(c), Some(text)) = (self.cell, &self.series)
            && text.contains('.')
            && c != address.cell
        {
            anyhow::bail!("--cell {c} and --series {text} name different cells");
        }
        Ok(address)
    }
}
