//! One module per subcommand: its `clap` arguments and its `run`.

pub mod bench;
pub mod calibrate;
pub mod convert;
pub mod demo;
pub mod device_sim;
pub mod figures;
pub mod fit;
pub mod inspect;
pub mod live;
pub mod mech;
pub mod predict;
pub mod preview;
pub mod protocol;
pub mod qc;
pub mod replay;
pub mod scene;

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
