//! Keys → [`Action`]s through one table, which the help overlay also prints.
//!
//! Every binding lives in [`KEYMAP`]; nothing else in the app looks at key codes. A key is
//! looked up in the context of what has focus (the main view, the scene editor popup, the
//! help overlay); Ctrl-C quits from anywhere.

use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyEventKind, KeyModifiers};

/// What a key asks the app to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Action {
    /// Leave the app (terminal restored).
    Quit,
    /// Show or hide the key help.
    ToggleHelp,
    /// Start or stop the replay clock (live: freeze or follow the stream).
    PlayPause,
    /// Double the playback speed.
    Faster,
    /// Halve the playback speed.
    Slower,
    /// Move the cursor forward by a tenth of the view.
    SeekForward,
    /// Move the cursor back by a tenth of the view.
    SeekBack,
    /// Move the cursor to the start of the sweep.
    SeekStart,
    /// Move the cursor to the end of the sweep.
    SeekEnd,
    /// Halve the visible time span about the cursor.
    ZoomIn,
    /// Double the visible time span about the cursor.
    ZoomOut,
    /// Shift the view left by a quarter of its span.
    PanLeft,
    /// Shift the view right by a quarter of its span.
    PanRight,
    /// Show the whole sweep.
    ResetView,
    /// Next sweep of the series (preview: of the protocol).
    NextSweep,
    /// Previous sweep.
    PrevSweep,
    /// Next series of the recording.
    NextSeries,
    /// Previous series.
    PrevSeries,
    /// Replay: mark the sweep on screen excluded (or included again) in the recording's
    /// `.exclude` sidecar, which `qc`, `measure` and `predict` honour.
    ToggleExclusion,
    /// Open the scene editor.
    EditScene,
    /// Turn the comparison with a second scene on or off.
    ToggleCompare,
    /// Preview: select the next protocol segment.
    NextSegment,
    /// Preview: select the previous protocol segment.
    PrevSegment,
    /// Preview: select the next editable field of the segment.
    NextSegmentField,
    /// Preview: increase the selected segment field.
    SegmentUp,
    /// Preview: decrease the selected segment field.
    SegmentDown,
    /// Editor: select the previous field.
    EditorUp,
    /// Editor: select the next field.
    EditorDown,
    /// Editor: increase the selected field.
    EditorIncrease,
    /// Editor: decrease the selected field.
    EditorDecrease,
    /// Editor: switch between scene A and the comparison scene B.
    EditorSwitchScene,
    /// Editor: apply the edited scene (recomputes the prediction).
    EditorApply,
    /// Close the popup without applying.
    Close,
}

/// Who has the keyboard.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Context {
    /// The main view.
    Main,
    /// The scene editor popup.
    Editor,
    /// The help overlay.
    Help,
}

/// One row of the keymap.
#[derive(Debug, Clone, Copy)]
pub struct Binding {
    /// Where the binding applies.
    pub context: Context,
    /// The key.
    pub code: KeyCode,
    /// Modifiers that must be held (SHIFT is ignored for characters).
    pub modifiers: KeyModifiers,
    /// What it does.
    pub action: Action,
    /// The key as the help overlay shows it.
    pub key_text: &'static str,
    /// What the help overlay says it does.
    pub help: &'static str,
}

const fn bind(
    context: Context,
    code: KeyCode,
    action: Action,
    key_text: &'static str,
    help: &'static str,
) -> Binding {
    Binding {
        context,
        code,
        modifiers: KeyModifiers::NONE,
        action,
        key_text,
        help,
    }
}

use Context::{Editor, Help, Main};
use KeyCode::{Char, Down, End, Enter, Esc, Home, Left, PageDown, PageUp, Right, Tab, Up};

/// The whole keymap. The first match wins; the help overlay lists the rows with text.
pub const KEYMAP: &[Binding] = &[
    bind(Main, Char('q'), Action::Quit, "q", "quit"),
    bind(Main, Char('?'), Action::ToggleHelp, "?", "this help"),
    bind(
        Main,
        Char(' '),
        Action::PlayPause,
        "space",
        "play / pause (live: freeze)",
    ),
    bind(Main, Char(']'), Action::Faster, "]", "faster playback"),
    bind(Main, Char('['), Action::Slower, "[", "slower playback"),
    bind(Main, Right, Action::SeekForward, "→", "cursor forward"),
    bind(Main, Left, Action::SeekBack, "←", "cursor back"),
    bind(
        Main,
        Home,
        Action::SeekStart,
        "Home",
        "cursor to sweep start",
    ),
    bind(Main, End, Action::SeekEnd, "End", "cursor to sweep end"),
    bind(Main, Char('+'), Action::ZoomIn, "+", "zoom in"),
    bind(Main, Char('='), Action::ZoomIn, "", ""),
    bind(Main, Char('-'), Action::ZoomOut, "-", "zoom out"),
    bind(Main, Char('h'), Action::PanLeft, "h", "pan left"),
    bind(Main, Char('l'), Action::PanRight, "l", "pan right"),
    bind(Main, Char('0'), Action::ResetView, "0", "whole sweep"),
    bind(Main, Char('n'), Action::NextSweep, "n", "next sweep"),
    bind(Main, Char('p'), Action::PrevSweep, "p", "previous sweep"),
    bind(
        Main,
        PageDown,
        Action::NextSeries,
        "PgDn / N",
        "next series",
    ),
    bind(Main, Char('N'), Action::NextSeries, "", ""),
    bind(
        Main,
        PageUp,
        Action::PrevSeries,
        "PgUp / P",
        "previous series",
    ),
    bind(Main, Char('P'), Action::PrevSeries, "", ""),
    bind(Main, Char('e'), Action::EditScene, "e", "edit the scene"),
    bind(
        Main,
        Char('x'),
        Action::ToggleExclusion,
        "x",
        "replay: exclude / include this sweep (.exclude)",
    ),
    bind(
        Main,
        Char('c'),
        Action::ToggleCompare,
        "c",
        "compare with scene B",
    ),
    bind(
        Main,
        Char('s'),
        Action::NextSegment,
        "s / S",
        "preview: next / previous segment",
    ),
    bind(Main, Char('S'), Action::PrevSegment, "", ""),
    bind(
        Main,
        Char('f'),
        Action::NextSegmentField,
        "f",
        "preview: next segment field",
    ),
    bind(
        Main,
        Up,
        Action::SegmentUp,
        "↑ / ↓",
        "preview: change the segment field",
    ),
    bind(Main, Down, Action::SegmentDown, "", ""),
    bind(
        Editor,
        Up,
        Action::EditorUp,
        "↑ / ↓",
        "select a scene field",
    ),
    bind(Editor, Down, Action::EditorDown, "", ""),
    bind(Editor, Right, Action::EditorIncrease, "→ / +", "increase"),
    bind(Editor, Char('+'), Action::EditorIncrease, "", ""),
    bind(Editor, Left, Action::EditorDecrease, "← / -", "decrease"),
    bind(Editor, Char('-'), Action::EditorDecrease, "", ""),
    bind(
        Editor,
        Tab,
        Action::EditorSwitchScene,
        "Tab",
        "edit scene A / scene B",
    ),
    bind(
        Editor,
        Enter,
        Action::EditorApply,
        "Enter",
        "apply (recompute)",
    ),
    bind(Editor, Esc, Action::Close, "Esc", "cancel"),
    bind(Editor, Char('q'), Action::Quit, "q", "quit"),
    bind(Help, Esc, Action::Close, "Esc / ?", "close the help"),
    bind(Help, Char('?'), Action::Close, "", ""),
    bind(Help, Char('q'), Action::Quit, "q", "quit"),
];

/// The action bound to `key` in `context`, if any. Ctrl-C is always [`Action::Quit`];
/// key releases (reported by some terminals) are ignored.
pub fn action_for(context: Context, key: KeyEvent) -> Option<Action> {
    if key.kind == KeyEventKind::Release {
        return None;
    }
    if key.modifiers.contains(KeyModifiers::CONTROL) {
        return matches!(key.code, Char('c') | Char('C')).then_some(Action::Quit);
    }
    let mods = key.modifiers - KeyModifiers::SHIFT;
    KEYMAP
        .iter()
        .find(|b| b.context == context && b.code == key.code && b.modifiers == mods)
        .map(|b| b.action)
}

/// The rows the help overlay shows for `context`.
pub fn help_rows(context: Context) -> impl Iterator<Item = &'static Binding> {
    KEYMAP
        .iter()
        .filter(move |b| b.context == context && !b.key_text.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(code: KeyCode) -> KeyEvent {
        KeyEvent::new(code, KeyModifiers::NONE)
    }

    #[test]
    fn ctrl_c_quits_everywhere() {
        let ctrl_c = KeyEvent::new(Char('c'), KeyModifiers::CONTROL);
        for ctx in [Main, Editor, Help] {
            assert_eq!(action_for(ctx, ctrl_c), Some(Action::Quit));
        }
    }

    #[test]
    fn context_decides() {
        assert_eq!(action_for(Main, key(Up)), Some(Action::SegmentUp));
        assert_eq!(action_for(Editor, key(Up)), Some(Action::EditorUp));
        assert_eq!(action_for(Help, key(Up)), None);
        let shifted = KeyEvent::new(Char('N'), KeyModifiers::SHIFT);
        assert_eq!(action_for(Main, shifted), Some(Action::NextSeries));
    }

    #[test]
    fn no_key_is_bound_twice_in_one_context() {
        for (i, a) in KEYMAP.iter().enumerate() {
            for b in &KEYMAP[i + 1..] {
                assert!(
                    !(a.context == b.context && a.code == b.code && a.modifiers == b.modifiers),
                    "{:?} bound twice in {:?}",
                    a.code,
                    a.context
                );
            }
        }
    }
}
