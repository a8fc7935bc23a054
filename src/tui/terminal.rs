//! The event loop on a real terminal: snapshot, draw, handle (trippy's loop).
//!
//! The terminal is put into raw mode and the alternate screen by `ratatui::try_init`, which
//! also installs a panic hook that restores it; a guard restores it on every other way out
//! (error or quit). Keys are polled with a short timeout so the replay clock, the model
//! worker's messages and a live stream are taken in at least every frame interval.

use std::io::IsTerminal;
use std::sync::mpsc::Sender;
use std::time::{Duration, Instant};

use ratatui::crossterm::event::{self, Event};

use super::app::App;
use super::keymap::action_for;
use super::model::PredictionProvider;
use super::worker::Worker;
use super::{SweepSource, render};
use crate::scene::Scene;

/// Why the interactive app could not run.
#[derive(Debug, thiserror::Error)]
pub enum TuiError {
    /// Standard output is not a terminal (piped, redirected, CI).
    #[error(
        "no terminal on stdout: the interactive views need one. For headless use, try \
         `wormtouch inspect FILE`, `wormtouch qc FILE`, `wormtouch predict ... --json` or \
         `wormtouch live --headless`"
    )]
    NoTerminal,
    /// Terminal I/O failed.
    #[error("terminal: {0}")]
    Io(#[from] std::io::Error),
}

/// Fails with [`TuiError::NoTerminal`] unless stdin and stdout are terminals.
pub fn ensure_terminal() -> Result<(), TuiError> {
    if std::io::stdout().is_terminal() && std::io::stdin().is_terminal() {
        Ok(())
    } else {
        Err(TuiError::NoTerminal)
    }
}

/// Restores the terminal when dropped, however the loop ends.
struct RestoreGuard;

impl Drop for RestoreGuard {
    fn drop(&mut self) {
        ratatui::restore();
    }
}

/// Time between frames while the view animates (a replay playing, a stream, progress).
const FRAME: Duration = Duration::from_millis(33);

/// Longest wait for a key while nothing moves: the view is redrawn only when something
/// happened, and at least this often.
const IDLE_FRAME: Duration = Duration::from_millis(500);

/// Runs the app on the terminal until the user quits. `scene_origin` says where scene A
/// came from (shown in the status bar).
pub fn run_app(
    source: Box<dyn SweepSource>,
    series: usize,
    scene: Scene,
    scene_origin: Option<String>,
    scene_b: Option<Scene>,
    provider: Result<Box<dyn PredictionProvider>, String>,
) -> Result<(), TuiError> {
    ensure_terminal()?;
    let (worker, unavailable) = match provider {
        Ok(p) => (Some(Worker::spawn(p)?), None),
        Err(reason) => (None, Some(reason)),
    };
    let mut app = App::new(source, scene, unavailable);
    app.model_a.origin = scene_origin;
    if series > 0 {
        app.select(series, 0);
    }
    if let Some(b) = scene_b {
        app.set_scene_b(b);
    }
    event_loop(app, worker, None)
}

/// Runs a live source on the terminal; scene edits go to `scene_changes`.
pub(crate) fn run_live_app(
    source: Box<dyn SweepSource>,
    scene: Scene,
    scene_changes: Option<Sender<Scene>>,
) -> Result<(), TuiError> {
    ensure_terminal()?;
    let app = App::new(source, scene, None);
    event_loop(app, None, scene_changes)
}

fn event_loop(
    mut app: App,
    worker: Option<Worker>,
    scene_tx: Option<Sender<Scene>>,
) -> Result<(), TuiError> {
    let mut terminal = ratatui::try_init()?;
    let _guard = RestoreGuard;
    let mut last = Instant::now();
    let mut last_draw: Option<Instant> = None;
    // Something happened since the last frame (a key, a resize, a worker's message).
    let mut happened = true;
    while !app.quit {
        happened |= pump(&mut app, worker.as_ref(), scene_tx.as_ref());
        let now = Instant::now();
        app.tick(now - last);
        last = now;
        let animating = app.animating();
        if happened || animating || last_draw.is_none_or(|t| t.elapsed() >= IDLE_FRAME) {
            terminal.draw(|f| render::draw(&app, f))?;
            last_draw = Some(Instant::now());
            happened = false;
        }
        if event::poll(if animating { FRAME } else { IDLE_FRAME })? {
            happened = true;
            // Take every pending event before the next frame.
            loop {
                if let Event::Key(key) = event::read()?
                    && let Some(action) = action_for(app.context(), key)
                {
                    app.apply(action);
                }
                if !event::poll(Duration::ZERO)? {
                    break;
                }
            }
        }
    }
    Ok(())
}

/// Moves queued requests to the worker and the worker's messages into the app; says
/// whether anything moved (the view then has something new to draw).
pub fn pump(app: &mut App, worker: Option<&Worker>, scene_tx: Option<&Sender<Scene>>) -> bool {
    let mut moved = !app.outbox.is_empty() || !app.scene_updates.is_empty();
    match worker {
        Some(w) => {
            for req in app.outbox.drain(..) {
                w.submit(req);
            }
            while let Ok(msg) = w.messages.try_recv() {
                app.on_worker(msg);
                moved = true;
            }
        }
        None => app.outbox.clear(),
    }
    for scene in app.scene_updates.drain(..) {
        if let Some(tx) = scene_tx {
            let _ = tx.send(scene);
        }
    }
    moved
}
