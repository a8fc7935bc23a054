//! The editor, save and quit flows driven by key events through the keymap (as the
//! terminal loop drives them), on the preview of a shipped protocol without a model.

use std::path::Path;

use ratatui::Terminal;
use ratatui::backend::TestBackend;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

use super::app::App;
use super::keymap::{Context, action_for};
use super::preview::ProtocolSource;
use super::prompt::{Prompt, SaveWhat};
use super::render;
use crate::protocol::{Protocol, Segment};
use crate::rig::RigSettings;
use crate::scene::Scene;

fn preview_app() -> App {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("protocols/steps_1_to_10um.toml");
    let protocol = Protocol::from_file(&path).expect("shipped protocol");
    let src = ProtocolSource::new(protocol, RigSettings::default());
    App::new(
        Box::new(src),
        Scene::default(),
        Some("no model in this test".into()),
    )
}

fn press(app: &mut App, code: KeyCode) {
    if let Some(a) = action_for(app.context(), KeyEvent::new(code, KeyModifiers::NONE)) {
        app.apply(a);
    }
}

/// Presses each character of `text` (tmux-style `send-keys` of a string).
fn type_keys(app: &mut App, text: &str) {
    for c in text.chars() {
        press(app, KeyCode::Char(c));
    }
}

/// Replaces the path prompt's text with `path`.
fn type_path(app: &mut App, path: &Path) {
    while matches!(&app.prompt, Some(Prompt::Path { text, .. }) if !text.is_empty()) {
        press(app, KeyCode::Backspace);
    }
    type_keys(app, &path.display().to_string());
}

fn screen(app: &App, w: u16, h: u16) -> String {
    let mut t = Terminal::new(TestBackend::new(w, h)).expect("terminal");
    t.draw(|f| render::draw(app, f)).expect("draw");
    t.backend().to_string()
}

#[test]
fn typed_pressures_and_presets_reach_the_scene() {
    let mut app = preview_app();
    press(&mut app, KeyCode::Char('e'));
    assert_eq!(app.context(), Context::Editor);
    type_keys(&mut app, "1.6");
    assert!(screen(&app, 100, 30).contains("1.6▏"));
    press(&mut app, KeyCode::Enter); // sets the value
    assert_eq!(
        app.editor.as_ref().unwrap().draft_a.mechanics.pressure_kpa,
        1.6
    );
    assert_eq!(
        app.model_a.scene.mechanics.pressure_kpa, 40.0,
        "not applied yet"
    );
    press(&mut app, KeyCode::Enter); // applies
    assert!(app.editor.is_none());
    assert_eq!(app.model_a.scene.mechanics.pressure_kpa, 1.6);
    assert!(screen(&app, 200, 50).contains("A: p 1.6 kPa"));

    press(&mut app, KeyCode::Char('e'));
    type_keys(&mut app, "40");
    press(&mut app, KeyCode::Enter);
    press(&mut app, KeyCode::Enter);
    assert_eq!(app.model_a.scene.mechanics.pressure_kpa, 40.0);

    // Presets, one key each; steps from there on the 1-2-5 grid.
    press(&mut app, KeyCode::Char('e'));
    press(&mut app, KeyCode::Char('f'));
    assert_eq!(
        app.editor.as_ref().unwrap().draft_a.mechanics.pressure_kpa,
        1.6
    );
    press(&mut app, KeyCode::Right);
    assert_eq!(
        app.editor.as_ref().unwrap().draft_a.mechanics.pressure_kpa,
        2.0
    );
    press(&mut app, KeyCode::Char('s'));
    press(&mut app, KeyCode::Left);
    assert_eq!(
        app.editor.as_ref().unwrap().draft_a.mechanics.pressure_kpa,
        20.0
    );
    // Esc drops a typed value first, then closes without applying.
    type_keys(&mut app, "7");
    press(&mut app, KeyCode::Esc);
    assert!(app.editor.is_some());
    assert_eq!(app.editor.as_ref().unwrap().typing, None);
    press(&mut app, KeyCode::Esc);
    assert!(app.editor.is_none());
    assert_eq!(app.model_a.scene.mechanics.pressure_kpa, 40.0);
}

#[test]
fn a_refused_value_is_said_and_kept_for_correcting() {
    let mut app = preview_app();
    press(&mut app, KeyCode::Char('e'));
    type_keys(&mut app, "400");
    press(&mut app, KeyCode::Enter);
    let s = screen(&app, 100, 30);
    assert!(s.contains("pressure (kPa) = 400: expected 0 to 200"), "{s}");
    press(&mut app, KeyCode::Backspace);
    press(&mut app, KeyCode::Backspace);
    press(&mut app, KeyCode::Enter);
    press(&mut app, KeyCode::Enter);
    assert_eq!(app.model_a.scene.mechanics.pressure_kpa, 4.0);
}

#[test]
fn quit_without_edits_quits_and_with_edits_asks() {
    let mut app = preview_app();
    press(&mut app, KeyCode::Char('q'));
    assert!(app.quit);

    let mut app = preview_app();
    press(&mut app, KeyCode::Char('e'));
    type_keys(&mut app, "1.6");
    press(&mut app, KeyCode::Enter);
    press(&mut app, KeyCode::Enter);
    press(&mut app, KeyCode::Char('s')); // next segment
    press(&mut app, KeyCode::Up); // a protocol edit
    press(&mut app, KeyCode::Char('q'));
    assert!(!app.quit);
    assert_eq!(
        app.prompt,
        Some(Prompt::Quit {
            unsaved: vec![SaveWhat::Scene, SaveWhat::Protocol]
        })
    );
    let s = screen(&app, 80, 24);
    assert!(
        s.contains("scene A and the protocol not saved.") && s.contains("Esc stay"),
        "{s}"
    );
    // Esc: stay; n: quit without saving.
    press(&mut app, KeyCode::Esc);
    assert!(app.prompt.is_none() && !app.quit);
    press(&mut app, KeyCode::Char('q'));
    press(&mut app, KeyCode::Char('n'));
    assert!(app.quit);
}

/// y at the quit question saves scene A and the protocol (a path prompt each), then
/// quits; both files reload to the values typed and stepped.
#[test]
fn save_before_quitting_writes_files_that_reload() {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut app = preview_app();
    press(&mut app, KeyCode::Char('e'));
    type_keys(&mut app, "1.6");
    press(&mut app, KeyCode::Enter);
    press(&mut app, KeyCode::Down); // Young's modulus
    type_keys(&mut app, "2.5");
    press(&mut app, KeyCode::Enter);
    press(&mut app, KeyCode::Enter);
    press(&mut app, KeyCode::Char('s')); // segment 2: the on-step, 1 µm
    press(&mut app, KeyCode::Up); // +0.5 µm
    press(&mut app, KeyCode::Char('q'));
    press(&mut app, KeyCode::Char('y'));
    let Some(Prompt::Path {
        what: SaveWhat::Scene,
        text,
        then_quit: true,
        ..
    }) = &app.prompt
    else {
        panic!("{:?}", app.prompt)
    };
    assert!(
        text.ends_with(".toml") && text.starts_with("scene"),
        "{text}"
    );
    let scene_path = dir.path().join("soft q.toml"); // `q` and a space are typed text
    type_path(&mut app, &scene_path);
    press(&mut app, KeyCode::Enter);
    assert!(!app.quit, "the protocol is still unsaved");
    let Some(Prompt::Path {
        what: SaveWhat::Protocol,
        text,
        ..
    }) = &app.prompt
    else {
        panic!("{:?}", app.prompt)
    };
    assert!(text.starts_with("steps_1_to_10um-edited"), "{text}");
    assert!(app.message.as_deref().unwrap().contains("soft q.toml"));
    let protocol_path = dir.path().join("steps.toml");
    type_path(&mut app, &protocol_path);
    press(&mut app, KeyCode::Enter);
    assert!(app.quit);

    let scene = Scene::from_file(&scene_path).expect("saved scene reloads");
    assert_eq!(scene.mechanics.pressure_kpa, 1.6);
    assert_eq!(scene.mechanics.youngs_modulus_mpa, 2.5);
    let p = Protocol::from_file(&protocol_path).expect("saved protocol reloads");
    assert_eq!(
        p.segments[1],
        Segment::Step {
            to: 1.5,
            duration_ms: 300.0
        }
    );
    // The family's increment is kept: sweep 10 steps to 1.5 + 9 µm.
    assert_eq!(p.sweep(9).expect("sweep 10").deepest(), 10.5);
}

#[test]
fn saving_asks_before_overwriting_and_says_where() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("scene.toml");
    std::fs::write(&path, "# an older scene\n").expect("write");
    let mut app = preview_app();
    press(&mut app, KeyCode::Char('e'));
    press(&mut app, KeyCode::Char('f'));
    press(&mut app, KeyCode::Enter);
    press(&mut app, KeyCode::Char('w'));
    assert_eq!(app.context(), Context::Prompt);
    type_path(&mut app, &path);
    press(&mut app, KeyCode::Enter);
    assert!(matches!(app.prompt, Some(Prompt::Overwrite { .. })));
    // n: back to the path; Enter asks again; y writes.
    press(&mut app, KeyCode::Char('n'));
    assert_eq!(app.context(), Context::Prompt);
    press(&mut app, KeyCode::Enter);
    press(&mut app, KeyCode::Char('y'));
    assert!(app.prompt.is_none());
    assert_eq!(Scene::from_file(&path).unwrap().mechanics.pressure_kpa, 1.6);
    let s = screen(&app, 200, 50);
    assert!(s.contains("scene A saved to "), "{s}");
    assert!(s.contains("scene.toml"), "{s}");
    // Saved: q quits at once.
    press(&mut app, KeyCode::Char('q'));
    assert!(app.quit);
}

#[test]
fn a_failed_save_keeps_the_prompt_with_the_reason() {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut app = preview_app();
    press(&mut app, KeyCode::Char('w'));
    type_path(&mut app, &dir.path().join("no such dir/scene.toml"));
    press(&mut app, KeyCode::Enter);
    let Some(p) = &app.prompt else {
        panic!("prompt closed")
    };
    assert!(p.error().unwrap().contains("cannot write"), "{p:?}");
    press(&mut app, KeyCode::Esc);
    assert!(app.prompt.is_none());
    assert_eq!(app.message.as_deref(), Some("not saved"));
}

#[test]
fn a_replay_has_no_protocol_to_save() {
    use crate::sources::{Recording, SourceFormat};
    let rec = Recording {
        path: "empty.mcap".into(),
        format: SourceFormat::Synthetic,
        groups: Vec::new(),
        metadata: Default::default(),
        warnings: Vec::new(),
    };
    let src = super::replay::RecordingSource::new(
        rec,
        crate::stimulus::RecordingRig::plain(RigSettings::default()),
    );
    let mut app = App::new(Box::new(src), Scene::default(), None);
    press(&mut app, KeyCode::Char('W'));
    assert!(app.prompt.is_none());
    assert!(
        app.message
            .as_deref()
            .unwrap()
            .contains("no protocol to save")
    );
}
