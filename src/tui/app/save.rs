//! Saving and quitting: what is unsaved, the save-path and yes/no prompts, and writing the
//! scene or protocol file they ask for.

use super::*;

impl App {
    /// What has edits not yet saved: scene A (replay, preview) and the preview's
    /// protocol. The live view saves nothing on quit: its recording is what it keeps.
    pub fn unsaved(&self) -> Vec<SaveWhat> {
        let mut v = Vec::new();
        if self.source.kind() == ViewKind::Live {
            return v;
        }
        if self.model_a.scene != self.saved_scene_a {
            v.push(SaveWhat::Scene);
        }
        if self.source.protocol_unsaved() {
            v.push(SaveWhat::Protocol);
        }
        v
    }

    /// `q`: quits, or asks first when there are unsaved edits.
    pub(super) fn ask_quit(&mut self) {
        let unsaved = self.unsaved();
        if unsaved.is_empty() {
            self.quit = true;
        } else {
            self.prompt = Some(Prompt::Quit { unsaved });
        }
    }

    pub(super) fn close_prompt(&mut self) {
        if !matches!(self.prompt.take(), Some(Prompt::Quit { .. })) {
            self.message = Some("not saved".into());
        }
    }

    /// Opens the path prompt for `what`, with a default file in the current directory.
    pub(super) fn open_save(&mut self, what: SaveWhat, then_quit: bool) {
        let stem = match what {
            SaveWhat::Scene => "scene".to_string(),
            SaveWhat::Protocol => match self.source.protocol() {
                Some((p, _)) => {
                    let stem = std::path::Path::new(&p.origin)
                        .file_stem()
                        .map(|s| s.to_string_lossy().into_owned())
                        .unwrap_or_else(|| p.name.clone());
                    format!("{stem}-edited")
                }
                None => {
                    self.message = Some(
                        "no protocol to save: protocols are edited in the preview view".into(),
                    );
                    return;
                }
            },
        };
        let default = prompt::default_path(&stem, |p| p.exists());
        self.prompt = Some(Prompt::path(what, default, then_quit));
    }

    /// Enter in the path prompt: saves, or asks before overwriting a file.
    pub(super) fn accept_path(&mut self) {
        let Some(Prompt::Path {
            what,
            text,
            then_quit,
            ..
        }) = self.prompt.clone()
        else {
            return;
        };
        match prompt::typed_path(&text) {
            Err(e) => self.prompt_error(e),
            Ok(path) if path.is_file() => {
                self.prompt = Some(Prompt::Overwrite {
                    what,
                    path,
                    then_quit,
                });
            }
            Ok(path) => self.save(what, &path, then_quit),
        }
    }

    pub(super) fn prompt_error(&mut self, e: String) {
        if let Some(Prompt::Path { error, .. }) = &mut self.prompt {
            *error = Some(e);
        }
    }

    /// y / n in a yes/no prompt.
    pub(super) fn answer(&mut self, yes: bool) {
        match self.prompt.clone() {
            Some(Prompt::Quit { unsaved }) => {
                if yes {
                    self.prompt = None;
                    self.open_save(unsaved[0], true);
                } else {
                    self.quit = true;
                }
            }
            Some(Prompt::Overwrite {
                what,
                path,
                then_quit,
            }) => {
                if yes {
                    self.prompt = Some(Prompt::path(what, path.display().to_string(), then_quit));
                    self.save(what, &path, then_quit);
                } else {
                    self.prompt = Some(Prompt::path(what, path.display().to_string(), then_quit));
                }
            }
            _ => {}
        }
    }

    /// Writes `what` to `path`; says where it went, or keeps the prompt with the error.
    pub(super) fn save(&mut self, what: SaveWhat, path: &std::path::Path, then_quit: bool) {
        let written = match what {
            SaveWhat::Scene => prompt::save_scene(&self.model_a.scene, path),
            SaveWhat::Protocol => match self.source.protocol() {
                Some((p, rig)) => prompt::save_protocol(p, rig, path),
                None => Err("no protocol to save".into()),
            },
        };
        let at = match written {
            Ok(at) => at,
            Err(e) => {
                if !matches!(self.prompt, Some(Prompt::Path { .. })) {
                    self.prompt = Some(Prompt::path(what, path.display().to_string(), then_quit));
                }
                self.prompt_error(e);
                return;
            }
        };
        match what {
            SaveWhat::Scene => {
                self.saved_scene_a = self.model_a.scene.clone();
                if self.model_a.origin.is_some() {
                    let name = at
                        .file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                        .unwrap_or_default();
                    self.model_a.origin = Some(format!("scene {name}"));
                }
            }
            SaveWhat::Protocol => self.source.protocol_saved(),
        }
        self.prompt = None;
        self.message = Some(format!("{} saved to {}", what.name(), at.display()));
        if then_quit {
            match self.unsaved().first() {
                Some(next) => {
                    let next = *next;
                    let said = self.message.clone();
                    self.open_save(next, true);
                    self.message = said;
                }
                None => self.quit = true,
            }
        }
    }
}
