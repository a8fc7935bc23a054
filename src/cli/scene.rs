//! `wormtouch scene [FILE] [--json]`: the scene with defaults filled in, and its keys.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use wormtouch::scene::Scene;

/// Arguments of `wormtouch scene`.
#[derive(Args, Debug)]
pub struct SceneArgs {
    /// Scene file (TOML); without it, the default stiff-worm scene.
    pub file: Option<PathBuf>,
    /// Print one JSON document instead of TOML.
    #[arg(long)]
    pub json: bool,
}

/// Runs `wormtouch scene`.
pub fn run(args: SceneArgs) -> anyhow::Result<ExitCode> {
    let scene = match &args.file {
        Some(path) => Scene::from_file(path)?,
        None => Scene::default(),
    };
    if args.json {
        let doc = serde_json::json!({
            "scene": scene,
            "key": scene.key()?,
            "mechanics_key": scene.mechanics_key()?,
        });
        super::print_json(&doc)?;
    } else {
        print!("{}", scene.to_toml_string()?);
        println!("# key           = {}", scene.key()?);
        println!("# mechanics_key = {}", scene.mechanics_key()?);
    }
    Ok(ExitCode::SUCCESS)
}
