//! `wormtouch replay FILE [--cell G] [--series S] [--rig R] [--scene FILE] [--compare FILE]`: the
//! replay view of a recorded session (MCAP or Patchmaster), and the no-argument
//! `wormtouch`, which replays the bundled demo session.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use wormtouch::scene::Scene;
use wormtouch::sources::{Recording, open_recording};
use wormtouch::tui;
use wormtouch::tui::SceneOrigin;

/// Arguments of `wormtouch replay`.
#[derive(Args, Debug)]
#[command(mut_arg("scene", |a| a.help("Scene (TOML) for the prediction; default: the scene the recording attaches, else the paper's stiff-worm scene.")))]
#[command(mut_arg("compare", |a| a.help("Second scene to compare with (`c` in the view); default: the scene at 1.6 kPa.")))]
pub struct ReplayArgs {
    /// The recording: an MCAP session or a Patchmaster `.dat` bundle.
    pub file: PathBuf,
    /// The series to open first.
    #[command(flatten)]
    pub series: super::SeriesArgs,
    /// How the recording's traces are read.
    #[command(flatten)]
    pub rig: super::RigArgs,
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

/// The demo session, built into the binary so that a bare `wormtouch` works from any
/// directory and on a machine without the sources.
const EMBEDDED_DEMO: &[u8] =
    include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/demo.mcap"));

/// The demo session replayed by a bare `wormtouch`: `recordings/demo.mcap` under the
/// working directory, else beside the crate's sources, else the copy built into the
/// binary, written once to the temporary directory.
pub fn demo_path() -> anyhow::Result<PathBuf> {
    let local = PathBuf::from("recordings/demo.mcap");
    if local.exists() {
        return Ok(local);
    }
    let beside_sources = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/demo.mcap");
    if beside_sources.exists() {
        return Ok(beside_sources);
    }
    embedded_demo_copy()
}

/// The built-in demo written to the temporary directory (once per content).
fn embedded_demo_copy() -> anyhow::Result<PathBuf> {
    let embedded =
        std::env::temp_dir().join(format!("wormtouch-demo-{:016x}.mcap", fnv1a(EMBEDDED_DEMO)));
    let up_to_date = std::fs::metadata(&embedded)
        .map(|m| m.len() == EMBEDDED_DEMO.len() as u64)
        .unwrap_or(false);
    if !up_to_date {
        // Written beside and renamed, so a second wormtouch never opens a half-written copy.
        let part = embedded.with_extension(format!("part{}", std::process::id()));
        std::fs::write(&part, EMBEDDED_DEMO)
            .with_context(|| format!("writing the built-in demo to {}", part.display()))?;
        std::fs::rename(&part, &embedded)
            .with_context(|| format!("moving the built-in demo to {}", embedded.display()))?;
    }
    Ok(embedded)
}

/// 64-bit FNV-1a of `bytes`: names the built-in demo's copy by its content.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// Reads an optional scene file (default scene without one).
pub fn load_scene(path: Option<&Path>) -> anyhow::Result<Scene> {
    Ok(match path {
        Some(p) => Scene::from_file(p)?,
        None => Scene::default(),
    })
}

/// The file name of `path`, for the status bar.
pub fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}

/// Scene A of a replay and where it came from: the `--scene` file when given; else the
/// scene the recording attaches (the model that made the demo, the scene a live session
/// predicted with), so the overlay is that model; else the default scene. A recording's
/// scene that cannot be read is said in the status bar, and the default is used.
pub fn replay_scene(
    scene_file: Option<&Path>,
    file: &Path,
    recording: &Recording,
) -> anyhow::Result<(Scene, SceneOrigin)> {
    if let Some(path) = scene_file {
        return Ok((Scene::from_file(path)?, SceneOrigin::File(file_name(path))));
    }
    Ok(match tui::replay::recording_scene(file, recording) {
        Ok(Some(found)) => {
            let mut name = file_name(file);
            if found.matches_model_key == Some(false) {
                name.push_str(", key differs from its model.scene_key");
            }
            (found.scene, SceneOrigin::Recording(name))
        }
        Ok(None) => (
            Scene::default(),
            SceneOrigin::Default("the recording attaches none".into()),
        ),
        Err(e) => (Scene::default(), SceneOrigin::Default(e)),
    })
}

/// Runs `wormtouch replay`.
pub fn run(args: ReplayArgs) -> anyhow::Result<ExitCode> {
    let address = args.series.address()?;
    if let Some(path) = &args.scene.file {
        Scene::from_file(path)?; // bad input before the recording is read
    }
    let compare = args
        .compare
        .file
        .as_deref()
        .map(|p| load_scene(Some(p)))
        .transpose()?;
    let plain = open_recording(&args.file)?;
    let (scene, origin) = replay_scene(args.scene.file.as_deref(), &args.file, &plain)?;
    drop(plain);
    let (recording, rig) = args.rig.read(&args.file, &scene.rig)?;
    if recording.groups.iter().all(|g| g.series.is_empty()) {
        anyhow::bail!("{}: the recording holds no series", args.file.display());
    }
    recording
        .series_at(address)
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.file.display()))?;
    let start = recording
        .addresses()
        .position(|a| a == address)
        .unwrap_or(0);
    let provider = tui::provider::default_provider(args.cache.dir(), args.channels.ensemble());
    let cache_dir = wormtouch::mechanics::cache::cache_dir(args.cache.dir());
    let fit_library: tui::fitting::LibraryFn = std::sync::Arc::new(move |mech, w_max_um| {
        wormtouch::mechanics::load_or_build(mech, w_max_um, &cache_dir, &mut |_| {
            wormtouch::mechanics::Control::Continue
        })
        .map(|(lib, _)| std::sync::Arc::new(lib))
        .map_err(|e| format!("mechanics of scene A: {e}"))
    });
    tui::run_replay(
        recording,
        rig,
        start,
        scene,
        origin,
        compare,
        provider,
        Some(fit_library),
    )?;
    Ok(ExitCode::SUCCESS)
}

/// Runs a bare `wormtouch`: the replay view of the demo session with the demo's own scene
/// (its `scene.toml` attachment: the fast preset and realizations that generated it).
pub fn run_demo() -> anyhow::Result<ExitCode> {
    let path = demo_path()?;
    run(ReplayArgs {
        file: path,
        series: super::SeriesArgs::default(),
        rig: super::RigArgs::default(),
        scene: super::SceneArgs::default(),
        compare: super::CompareArgs::default(),
        // Not parsed by clap, so its environment default is read here.
        cache: super::CacheArgs {
            dir: std::env::var_os("WORMTOUCH_CACHE").map(PathBuf::from),
        },
        channels: super::ChannelArgs::default(),
    })
    .context("replaying the demo session")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The copy a bare `wormtouch` falls back to opens as the same session as the file.
    #[test]
    fn built_in_demo_reads_like_the_committed_file() {
        let copy = embedded_demo_copy().expect("writing the built-in demo");
        let from_copy = open_recording(&copy).expect("built-in demo opens");
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/demo.mcap");
        let from_file = open_recording(&file).expect("committed demo opens");
        assert_eq!(from_copy.groups.len(), from_file.groups.len());
        let sweeps = |r: &Recording| -> usize {
            r.groups
                .iter()
                .flat_map(|g| &g.series)
                .map(|s| s.sweeps.len())
                .sum()
        };
        assert!(sweeps(&from_file) > 1);
        assert_eq!(sweeps(&from_copy), sweeps(&from_file));
    }
}
