//! Keys → [`Action`]s through one table, which the help overlay also prints.
//!
//! Every binding lives in [`KEYMAP`]; nothing else in the app looks at key codes. A key is
//! looked up in the context of what has focus (the main view, the scene editor popup, the
//! help overlay, a path prompt, a yes/no question); Ctrl-C quits from anywhere, at once.
//! Typed text is the one rule outside the table: in a path prompt every character not
//! bound there is [`Action::Input`], in the editor digits and `.` are.

use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyEventKind, KeyModifiers};

use super::app::ViewKind;
use super::data::TraceId;

/// What a key asks the app to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Action {
    /// Leave the app (terminal restored); asks first when there are unsaved edits.
    Quit,
    /// Leave the app at once, unsaved edits or not (Ctrl-C).
    ForceQuit,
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
    /// Replay: fit the channel parameters to the series on screen (again: cancel).
    FitChannels,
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
    /// Editor: set the typed value; with nothing typed, apply the edited scene
    /// (recomputes the prediction).
    EditorApply,
    /// Live: start recording to a new file, or stop (and close) the recording.
    ToggleRecording,
    /// Editor: the paper's worm `i` of [`super::scene_edit::PRESETS`].
    EditorPreset(u8),
    /// Close the popup without applying (editor: first drop a typed value).
    Close,
    /// A typed character (editor: part of a number; prompt: part of a path).
    Input(char),
    /// Delete the last typed character.
    Backspace,
    /// Prompt: save to the typed path.
    PromptAccept,
    /// Yes to the question asked.
    Yes,
    /// No to the question asked.
    No,
    /// Save scene A to a file (a prompt asks where).
    SaveScene,
    /// Preview: save the edited protocol to a file (a prompt asks where).
    SaveProtocol,
    /// Cycle the display filter of the recorded trace: raw → 1 ms → 2 ms average.
    CycleFilter,
    /// Show or hide one trace.
    ToggleTrace(TraceId),
    /// Move the cursor to the next recorded or predicted peak or stimulus edge.
    NextEvent,
    /// Move the cursor to the previous peak or stimulus edge.
    PrevEvent,
    /// Help: scroll by this many lines (negative: up).
    HelpScroll(i16),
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
    /// A prompt that takes a file path.
    Prompt,
    /// A yes/no question (overwrite? save before quitting?).
    Confirm,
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

use Context::{Confirm, Editor, Help, Main, Prompt};
use KeyCode::{
    Backspace, Char, Down, End, Enter, Esc, Home, Left, PageDown, PageUp, Right, Tab, Up,
};

/// The whole keymap. The first match wins; the help overlay lists the rows with text.
pub const KEYMAP: &[Binding] = &[
    bind(
        Main,
        Char('q'),
        Action::Quit,
        "q",
        "quit (asks when edits are unsaved)",
    ),
    bind(Main, Char('?'), Action::ToggleHelp, "?", "this help"),
    bind(Main, Char(' '), Action::PlayPause, "space", "play / pause"),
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
        Char('F'),
        Action::FitChannels,
        "F",
        "replay: fit the channels to this series (again: cancel)",
    ),
    bind(
        Main,
        Char('r'),
        Action::ToggleRecording,
        "r",
        "live: start / stop recording (new file)",
    ),
    bind(
        Main,
        Char('w'),
        Action::SaveScene,
        "w",
        "save scene A to a file",
    ),
    bind(
        Main,
        Char('W'),
        Action::SaveProtocol,
        "W",
        "preview: save the protocol to a file",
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
        Char('m'),
        Action::CycleFilter,
        "m",
        "display filter: raw / 1 ms / 2 ms moving average",
    ),
    bind(
        Main,
        Char('1'),
        Action::ToggleTrace(TraceId::Command),
        "1 … 5",
        "show / hide: command, photodiode, recorded, pred. A, pred. B",
    ),
    bind(
        Main,
        Char('2'),
        Action::ToggleTrace(TraceId::Photodiode),
        "",
        "",
    ),
    bind(
        Main,
        Char('3'),
        Action::ToggleTrace(TraceId::Recorded),
        "",
        "",
    ),
    bind(
        Main,
        Char('4'),
        Action::ToggleTrace(TraceId::PredictedA),
        "",
        "",
    ),
    bind(
        Main,
        Char('5'),
        Action::ToggleTrace(TraceId::PredictedB),
        "",
        "",
    ),
    bind(
        Main,
        Char('.'),
        Action::NextEvent,
        ". / ,",
        "cursor to the next / previous peak or stimulus edge",
    ),
    bind(Main, Char('>'), Action::NextEvent, "", ""),
    bind(Main, Char(','), Action::PrevEvent, "", ""),
    bind(Main, Char('<'), Action::PrevEvent, "", ""),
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
    bind(
        Editor,
        Right,
        Action::EditorIncrease,
        "→ / +",
        "step up (p, E: 1-2-5)",
    ),
    bind(Editor, Char('+'), Action::EditorIncrease, "", ""),
    bind(Editor, Left, Action::EditorDecrease, "← / -", "step down"),
    bind(Editor, Char('-'), Action::EditorDecrease, "", ""),
    bind(
        Editor,
        Char('0'),
        Action::Input('0'),
        "0-9 .",
        "type a value (Enter sets it)",
    ),
    bind(Editor, Backspace, Action::Backspace, "", ""),
    bind(
        Editor,
        Char('s'),
        Action::EditorPreset(0),
        "s",
        "stiff worm: p 40 kPa, E 4 MPa",
    ),
    bind(
        Editor,
        Char('f'),
        Action::EditorPreset(1),
        "f",
        "soft worm: p 1.6 kPa, E 4 MPa",
    ),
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
        "set the typed value, else apply",
    ),
    bind(
        Editor,
        Esc,
        Action::Close,
        "Esc",
        "drop the typed value, else cancel",
    ),
    bind(Editor, Char('q'), Action::Quit, "q", "quit"),
    bind(Help, Esc, Action::Close, "Esc / ?", "close the help"),
    bind(
        Help,
        Down,
        Action::HelpScroll(1),
        "↑ / ↓",
        "scroll the help",
    ),
    bind(Help, Up, Action::HelpScroll(-1), "", ""),
    bind(
        Help,
        PageDown,
        Action::HelpScroll(10),
        "PgUp / PgDn",
        "scroll the help by a page",
    ),
    bind(Help, PageUp, Action::HelpScroll(-10), "", ""),
    bind(Help, Char('?'), Action::Close, "", ""),
    bind(Help, Char('q'), Action::Quit, "q", "quit"),
    bind(Prompt, Enter, Action::PromptAccept, "Enter", "save"),
    bind(Prompt, Backspace, Action::Backspace, "Backspace", "delete"),
    bind(Prompt, Esc, Action::Close, "Esc", "cancel"),
    bind(Confirm, Char('y'), Action::Yes, "y", "yes"),
    bind(Confirm, Char('Y'), Action::Yes, "", ""),
    bind(Confirm, Char('n'), Action::No, "n", "no"),
    bind(Confirm, Char('N'), Action::No, "", ""),
    bind(Confirm, Esc, Action::Close, "Esc", "cancel"),
];

/// The action bound to `key` in `context`, if any. Ctrl-C is always [`Action::Quit`];
/// key releases (reported by some terminals) are ignored.
pub fn action_for(context: Context, key: KeyEvent) -> Option<Action> {
    if key.kind == KeyEventKind::Release {
        return None;
    }
    if key.modifiers.contains(KeyModifiers::CONTROL) {
        return matches!(key.code, Char('c') | Char('C')).then_some(Action::ForceQuit);
    }
    let mods = key.modifiers - KeyModifiers::SHIFT;
    let bound = KEYMAP
        .iter()
        .find(|b| b.context == context && b.code == key.code && b.modifiers == mods)
        .map(|b| b.action);
    // Typed text: characters not bound in the context.
    match (bound, context, key.code) {
        (Some(Action::Input(_)), _, Char(c)) => Some(Action::Input(c)),
        (None, Prompt, Char(c)) if !c.is_control() => Some(Action::Input(c)),
        (None, Editor, Char(c)) if c.is_ascii_digit() || c == '.' => Some(Action::Input(c)),
        _ => bound,
    }
}

/// Whether `action` does something in `view` (the help lists only those): playback
/// speed and comparison are not part of the live view, series belong to a recording,
/// segments to a protocol.
pub fn applies_in(action: Action, view: ViewKind) -> bool {
    use ViewKind::{Live, Preview, Replay};
    match action {
        Action::Faster | Action::Slower | Action::ToggleCompare => view != Live,
        Action::NextSweep | Action::PrevSweep => view != Live,
        Action::NextSeries | Action::PrevSeries | Action::FitChannels => view == Replay,
        Action::NextSegment
        | Action::PrevSegment
        | Action::NextSegmentField
        | Action::SegmentUp
        | Action::SegmentDown => view == Preview,
        _ => true,
    }
}

/// The help overlay's rows for `context` in `view`: (key, what it does), only the keys
/// that do something there, worded for the view.
pub fn help_rows_in(context: Context, view: ViewKind) -> Vec<(&'static str, String)> {
    help_rows(context)
        .filter(|b| applies_in(b.action, view))
        .map(|b| {
            let help = match (b.action, view) {
                (Action::PlayPause, ViewKind::Live) => {
                    "freeze / follow the stream (recording continues)".to_string()
                }
                (Action::SeekForward | Action::SeekBack, ViewKind::Live) => {
                    format!("{} (freezes the view)", b.help)
                }
                _ => b.help.to_string(),
            };
            (b.key_text, help)
        })
        .collect()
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
        for ctx in [Main, Editor, Help, Prompt, Confirm] {
            assert_eq!(action_for(ctx, ctrl_c), Some(Action::ForceQuit));
        }
    }

    #[test]
    fn typed_text() {
        // The editor takes digits and the decimal point; `-` stays a step.
        assert_eq!(action_for(Editor, key(Char('7'))), Some(Action::Input('7')));
        assert_eq!(action_for(Editor, key(Char('0'))), Some(Action::Input('0')));
        assert_eq!(action_for(Editor, key(Char('.'))), Some(Action::Input('.')));
        assert_eq!(
            action_for(Editor, key(Char('-'))),
            Some(Action::EditorDecrease)
        );
        assert_eq!(action_for(Editor, key(Char('x'))), None);
        assert_eq!(
            action_for(Editor, key(Char('f'))),
            Some(Action::EditorPreset(1))
        );
        // A path prompt takes every character, `q` included.
        for c in ['q', '/', '~', 'W', '-', '1'] {
            assert_eq!(action_for(Prompt, key(Char(c))), Some(Action::Input(c)));
        }
        assert_eq!(action_for(Prompt, key(Enter)), Some(Action::PromptAccept));
        assert_eq!(action_for(Confirm, key(Char('q'))), None);
        assert_eq!(action_for(Confirm, key(Char('y'))), Some(Action::Yes));
    }

    #[test]
    fn context_decides() {
        assert_eq!(action_for(Main, key(Up)), Some(Action::SegmentUp));
        assert_eq!(action_for(Editor, key(Up)), Some(Action::EditorUp));
        assert_eq!(action_for(Help, key(Left)), None);
        let shifted = KeyEvent::new(Char('N'), KeyModifiers::SHIFT);
        assert_eq!(action_for(Main, shifted), Some(Action::NextSeries));
    }

    #[test]
    fn help_lists_the_views_own_keys() {
        let keys = |ctx, view| -> Vec<String> {
            help_rows_in(ctx, view)
                .into_iter()
                .map(|(k, h)| format!("{k} {h}"))
                .collect()
        };
        let live = keys(Main, ViewKind::Live).join("\n");
        let replay = keys(Main, ViewKind::Replay).join("\n");
        let preview = keys(Main, ViewKind::Preview).join("\n");
        for text in [&live, &replay] {
            assert!(!text.contains("segment"), "{text}");
        }
        assert!(
            preview.contains("preview: next / previous segment"),
            "{preview}"
        );
        assert!(
            !live.contains("faster") && !live.contains("compare"),
            "{live}"
        );
        assert!(live.contains("freeze / follow"), "{live}");
        assert!(replay.contains("next series") && !preview.contains("series"));
        for text in [&live, &replay, &preview] {
            assert!(text.contains("display filter") && text.contains("peak or stimulus edge"));
        }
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
