//! Prompts over the views: a file path to save to, and the yes/no questions (overwrite
//! a file? save the unsaved edits before quitting?), plus the writers they call.
//!
//! Saving writes a scene file ([`Scene::to_toml_string`]) or a protocol file
//! ([`Protocol::to_toml_string`]) that is read back before it is written, so what lands
//! on disk is a file `Scene::from_file` / `Protocol::from_file` reload to the same
//! values; it goes to a temporary file beside the target and is renamed over it, so a
//! failed write never leaves half a file.

use std::path::{Path, PathBuf};

use crate::protocol::Protocol;
use crate::rig::RigSettings;
use crate::scene::Scene;

/// What a save writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SaveWhat {
    /// Scene A, as a scene file.
    Scene,
    /// The preview's protocol, as a protocol file.
    Protocol,
}

impl SaveWhat {
    /// Words for prompts and messages.
    pub fn name(self) -> &'static str {
        match self {
            SaveWhat::Scene => "scene A",
            SaveWhat::Protocol => "the protocol",
        }
    }
}

/// An open prompt.
#[derive(Debug, Clone, PartialEq)]
pub enum Prompt {
    /// A path being typed for a save.
    Path {
        /// What is saved.
        what: SaveWhat,
        /// The path typed so far (starts as a default in the current directory).
        text: String,
        /// Quit once this save (and any other unsaved one) is done.
        then_quit: bool,
        /// Why the last try failed.
        error: Option<String>,
    },
    /// The path exists: overwrite it?
    Overwrite {
        /// What is saved.
        what: SaveWhat,
        /// The existing file.
        path: PathBuf,
        /// Quit once the saves are done.
        then_quit: bool,
    },
    /// `q` with unsaved edits: save them first?
    Quit {
        /// What is unsaved.
        unsaved: Vec<SaveWhat>,
    },
}

impl Prompt {
    /// A path prompt for `what` with `default` filled in.
    pub fn path(what: SaveWhat, default: String, then_quit: bool) -> Prompt {
        Prompt::Path {
            what,
            text: default,
            then_quit,
            error: None,
        }
    }

    /// True when the prompt takes text (else it is a yes/no question).
    pub fn takes_text(&self) -> bool {
        matches!(self, Prompt::Path { .. })
    }

    /// Title line of the prompt box.
    pub fn title(&self) -> String {
        match self {
            Prompt::Path { what, .. } => format!("Save {}", what.name()),
            Prompt::Overwrite { .. } => "File exists".into(),
            Prompt::Quit { .. } => "Unsaved edits".into(),
        }
    }

    /// The lines of the prompt box (the text field, the question, the keys).
    pub fn lines(&self) -> Vec<String> {
        match self {
            Prompt::Path {
                text, then_quit, ..
            } => vec![
                format!("to: {text}▏"),
                format!(
                    "Enter save{} · Esc cancel",
                    if *then_quit { " (then quit)" } else { "" }
                ),
            ],
            Prompt::Overwrite { path, .. } => vec![
                format!("{} exists.", path.display()),
                "Overwrite it?  y overwrite · n other path · Esc cancel".into(),
            ],
            Prompt::Quit { unsaved } => vec![
                format!(
                    "{} not saved.",
                    unsaved
                        .iter()
                        .map(|w| w.name())
                        .collect::<Vec<_>>()
                        .join(" and ")
                ),
                "Save before quitting?".into(),
                "y save, then quit · n quit without saving · Esc stay".into(),
            ],
        }
    }

    /// The error of the last try, if any.
    pub fn error(&self) -> Option<&str> {
        match self {
            Prompt::Path { error, .. } => error.as_deref(),
            _ => None,
        }
    }
}

/// `stem.toml` in the current directory, or `stem-2.toml`, `stem-3.toml`, … when taken.
pub fn default_path(stem: &str, exists: impl Fn(&Path) -> bool) -> String {
    let stem: String = stem
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let stem = if stem.is_empty() {
        "saved".into()
    } else {
        stem
    };
    (1..)
        .map(|k| {
            if k == 1 {
                format!("{stem}.toml")
            } else {
                format!("{stem}-{k}.toml")
            }
        })
        .find(|p| !exists(Path::new(p)))
        .unwrap_or_else(|| format!("{stem}.toml"))
}

/// The typed path: trimmed, a leading `~/` taken as `$HOME`; refused when empty.
pub fn typed_path(text: &str) -> Result<PathBuf, String> {
    let t = text.trim();
    if t.is_empty() {
        return Err("type a file path".into());
    }
    if let Some(rest) = t.strip_prefix("~/")
        && let Some(home) = std::env::var_os("HOME")
    {
        return Ok(PathBuf::from(home).join(rest));
    }
    Ok(PathBuf::from(t))
}

/// Writes `text` to `path` through a temporary file beside it; returns the absolute path.
fn write_atomic(path: &Path, text: &str) -> Result<PathBuf, String> {
    let shown = path.display();
    if path.is_dir() {
        return Err(format!("{shown} is a directory"));
    }
    let name = path
        .file_name()
        .ok_or_else(|| format!("{shown}: no file name"))?;
    let tmp = path.with_file_name(format!(".{}.tmp", name.to_string_lossy()));
    std::fs::write(&tmp, text).map_err(|e| format!("cannot write {shown}: {e}"))?;
    if let Err(e) = std::fs::rename(&tmp, path) {
        let _ = std::fs::remove_file(&tmp);
        return Err(format!("cannot write {shown}: {e}"));
    }
    Ok(std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf()))
}

/// Saves `scene` as a scene file at `path`; returns where it went.
pub fn save_scene(scene: &Scene, path: &Path) -> Result<PathBuf, String> {
    let text = format!(
        "# wormtouch scene, saved from the terminal app\n{}",
        scene.to_toml_string().map_err(|e| e.to_string())?
    );
    let back = Scene::from_toml_str(&text, &path.display().to_string())
        .map_err(|e| format!("the scene does not read back: {e}"))?;
    if &back != scene {
        return Err("the scene does not read back to the same values".into());
    }
    write_atomic(path, &text)
}

/// Saves `protocol` as a protocol file at `path`, checked against `rig` (the rig the
/// preview runs it on); returns where it went.
pub fn save_protocol(
    protocol: &Protocol,
    rig: &RigSettings,
    path: &Path,
) -> Result<PathBuf, String> {
    let text = protocol.to_toml_string(&[&format!(
        "wormtouch protocol, saved from the preview of {}",
        protocol.origin
    )]);
    let back = Protocol::from_toml_str_with_rig(&text, &path.display().to_string(), rig)
        .map_err(|e| format!("the protocol does not read back: {e}"))?;
    if !back.same_values(protocol) {
        return Err("the protocol does not read back to the same values".into());
    }
    write_atomic(path, &text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_paths_skip_taken_names() {
        let taken = ["scene.toml", "scene-2.toml"];
        let exists = |p: &Path| taken.iter().any(|t| Path::new(t) == p);
        assert_eq!(default_path("scene", exists), "scene-3.toml");
        assert_eq!(
            default_path("steps 1-10 um", |_| false),
            "steps_1-10_um.toml"
        );
        assert_eq!(default_path("", |_| false), "saved.toml");
    }

    #[test]
    fn typed_paths() {
        assert!(typed_path("  ").is_err());
        assert_eq!(typed_path(" a/b.toml ").unwrap(), PathBuf::from("a/b.toml"));
    }

    /// Values set as the editor sets them come back from the saved file (compared with
    /// the numbers set, not with the writer's text).
    #[test]
    fn saved_scene_reloads_to_the_values_set() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = Scene::default();
        s.mechanics.pressure_kpa = 1.6;
        s.mechanics.youngs_modulus_mpa = 2.5;
        s.mechanics.bead_radius_um = 7.0;
        s.neuron.angle_deg = -30.0;
        s.channels.realizations = 16;
        s.channels.model = crate::scene::ChannelModel::Directional;
        s.mechanics.preset = crate::scene::MeshPreset::Fast;
        let path = dir.path().join("soft.toml");
        let at = save_scene(&s, &path).unwrap();
        assert!(
            at.is_absolute() && at.ends_with("soft.toml"),
            "{}",
            at.display()
        );
        let back = Scene::from_file(&path).unwrap();
        assert_eq!(back.mechanics.pressure_kpa, 1.6);
        assert_eq!(back.mechanics.youngs_modulus_mpa, 2.5);
        assert_eq!(back.mechanics.bead_radius_um, 7.0);
        assert_eq!(back.neuron.angle_deg, -30.0);
        assert_eq!(back.channels.realizations, 16);
        assert_eq!(back.channels.model, crate::scene::ChannelModel::Directional);
        assert_eq!(back.mechanics.preset, crate::scene::MeshPreset::Fast);
        // Everything else is the default scene's.
        assert_eq!(back.channels.g1, 1500.0);
        assert_eq!(back.rig.volts_per_um, 0.418);
        assert_eq!(back.key().unwrap(), s.key().unwrap());
        // No temporary file is left beside it.
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1);
    }

    #[test]
    fn saved_protocol_reloads_to_the_values_set() {
        let dir = tempfile::tempdir().unwrap();
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("protocols/steps_1_to_10um.toml");
        let mut p = Protocol::from_file(&src).unwrap();
        let crate::protocol::Segment::Step { to, duration_ms } = &mut p.segments[1] else {
            panic!(
                "segment 2 of the step family is a step: {:?}",
                p.segments[1]
            );
        };
        *to = 2.5;
        *duration_ms = 312.5;
        let path = dir.path().join("steps.toml");
        save_protocol(&p, &RigSettings::default(), &path).unwrap();
        let back = Protocol::from_file(&path).unwrap();
        assert_eq!(
            back.segments[1],
            crate::protocol::Segment::Step {
                to: 2.5,
                duration_ms: 312.5
            }
        );
        assert_eq!(back.name, p.name);
        assert_eq!(back.sweeps.count, p.sweeps.count);
    }

    #[test]
    fn a_protocol_beyond_the_rig_is_not_written() {
        let dir = tempfile::tempdir().unwrap();
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("protocols/steps_1_to_10um.toml");
        let p = Protocol::from_file(&src).unwrap();
        let short = RigSettings {
            travel_um: 5.0,
            ..RigSettings::default()
        };
        let path = dir.path().join("steps.toml");
        let err = save_protocol(&p, &short, &path).unwrap_err();
        assert!(err.contains("travel"), "{err}");
        assert!(!path.exists());
    }

    #[test]
    fn a_directory_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let err = save_scene(&Scene::default(), dir.path()).unwrap_err();
        assert!(err.contains("is a directory"), "{err}");
    }
}
