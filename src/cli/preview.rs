//! `wormtouch preview PROTOCOL [--scene FILE] [--compare FILE] [--cache DIR]`: a
//! protocol's sweeps and their predicted currents before anything is run.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use wormtouch::protocol::Protocol;
use wormtouch::tui;

use super::replay::load_scene;

/// Arguments of `wormtouch preview`.
#[derive(Args, Debug)]
#[command(mut_arg("scene", |a| a.help("Scene (TOML) for the prediction; default: the paper's stiff-worm scene.")))]
#[command(mut_arg("compare", |a| a.help("Second scene to compare with (`c` in the view); default: the scene at 1.6 kPa.")))]
pub struct PreviewArgs {
    /// The protocol (TOML, see docs/protocols.md).
    pub protocol: PathBuf,
    /// The scene (`--scene`).
    #[command(flatten)]
    pub scene: super::SceneArgs,
    /// The second scene (`--compare`).
    #[command(flatten)]
    pub compare: super::CompareArgs,
    /// The deformation library cache (`--cache DIR`).
    #[command(flatten)]
    pub cache: super::CacheArgs,
    /// Channel stepping: error-budgeted by default, `--exact` for the exact settings.
    #[command(flatten)]
    pub channels: super::ChannelArgs,
}

/// Runs `wormtouch preview`.
pub fn run(args: PreviewArgs) -> anyhow::Result<ExitCode> {
    let scene = load_scene(args.scene.file.as_deref())?;
    let compare = args
        .compare
        .file
        .as_deref()
        .map(|p| load_scene(Some(p)))
        .transpose()?;
    let protocol = Protocol::from_file_with_rig(&args.protocol, &scene.rig)?;
    let provider = tui::provider::default_provider(args.cache.dir(), args.channels.ensemble());
    let origin = match &args.scene.file {
        Some(path) => tui::SceneOrigin::File(super::replay::file_name(path)),
        None => tui::SceneOrigin::Default(String::new()),
    };
    tui::run_preview(protocol, scene, origin, compare, provider)?;
    Ok(ExitCode::SUCCESS)
}
