//! Render functions: read an [`App`], build decimated chart snapshots, draw.
//!
//! Split by screen region like trippy's `render/`: title bar, the two time-aligned trace
//! panels (indentation, current), the profile and recruitment panels here; the status bar in
//! `render/status.rs`; the popups (scene editor, prompts, help) in `render/popups.rs`.
//! Nothing here changes the app.

use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style, Stylize};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Clear, Gauge, Paragraph, Wrap};

use super::app::{App, Baseline, ModelSlot, ModelState, ReadyPrediction, ViewKind};
use super::chart::{BandSnapshot, ChartSnapshot, Marker, SeriesSnapshot, auto_range, plot_area};
use super::data::{PeakMark, TraceData, TraceId};
use super::keymap::{Context, help_rows_in};
use super::scene_edit::{FIELDS, PRESETS, summary};

mod popups;
mod status;

use popups::{draw_editor, draw_help, draw_prompt};
pub use status::{peak_readout, status_lines};

const COMMAND: Color = Color::Cyan;
const PHOTODIODE: Color = Color::Yellow;
const RECORDED: Color = Color::White;
const PREDICTED_A: Color = Color::LightRed;
const PREDICTED_B: Color = Color::LightGreen;
const BAND: Color = Color::Rgb(70, 25, 25);

/// The screen regions of the main view.
#[derive(Debug, Clone, Copy)]
pub struct Regions {
    /// Title bar.
    pub title: Rect,
    /// Indentation panel.
    pub indentation: Rect,
    /// Current panel.
    pub current: Rect,
    /// Profile panel.
    pub profile: Rect,
    /// Recruitment panel.
    pub recruitment: Rect,
    /// Status bar.
    pub status: Rect,
}

/// Rows the trace and model panels keep at least, whatever the status bar needs.
const MIN_PANEL_ROWS: u16 = 12;

/// Splits the screen into the main view's regions with a status bar of three rows.
pub fn regions(area: Rect) -> Regions {
    regions_with_status(area, 3)
}

/// Splits the screen into the main view's regions with a status bar of `status_rows`
/// rows (fewer when the panels would keep less than [`MIN_PANEL_ROWS`]).
pub fn regions_with_status(area: Rect, status_rows: u16) -> Regions {
    let status_rows = status_rows.min(area.height.saturating_sub(1 + MIN_PANEL_ROWS).max(1));
    let [title, indentation, current, bottom, status] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Fill(3),
        Constraint::Fill(4),
        Constraint::Fill(3),
        Constraint::Length(status_rows),
    ])
    .areas(area);
    let [profile, recruitment] =
        Layout::horizontal([Constraint::Fill(1), Constraint::Fill(1)]).areas(bottom);
    Regions {
        title,
        indentation,
        current,
        profile,
        recruitment,
        status,
    }
}

/// Draws the whole app.
pub fn draw(app: &App, frame: &mut Frame) {
    let area = frame.area();
    let status = status_lines(app, area.width);
    let gauge_rows = u16::from(app.fit_job.is_some());
    let r = regions_with_status(area, status.len() as u16 + gauge_rows);
    frame.render_widget(title_bar(app, area.width), r.title);
    frame.render_widget(&indentation_chart(app, r.indentation), r.indentation);
    frame.render_widget(&current_chart(app, r.current), r.current);
    frame.render_widget(&profile_chart(app, r.profile), r.profile);
    frame.render_widget(&recruitment_chart(app, r.recruitment), r.recruitment);
    match &app.fit_job {
        Some(job) if r.status.height > 1 => {
            let [lines, bar] =
                Layout::vertical([Constraint::Fill(1), Constraint::Length(1)]).areas(r.status);
            frame.render_widget(Paragraph::new(status), lines);
            frame.render_widget(fit_gauge(job), bar);
        }
        Some(job) => frame.render_widget(fit_gauge(job), r.status),
        None => frame.render_widget(Paragraph::new(status), r.status),
    }
    if app.editor.is_some() && !app.help {
        draw_editor(app, frame);
    }
    if app.help {
        draw_help(app, frame);
    }
    if app.prompt.is_some() {
        draw_prompt(app, frame);
    }
}

/// The progress bar of a running channel fit (`F`): the fraction done, with what it
/// has evaluated, the best RMS residual so far and the time.
fn fit_gauge(job: &super::fitting::FitJob) -> Gauge<'static> {
    Gauge::default()
        .gauge_style(Style::default().fg(Color::Cyan).bg(Color::DarkGray))
        .ratio(job.fraction())
        .label(job.gauge_label())
}

/// Display width of `text`, terminal cells.
fn width_of(text: &str) -> usize {
    Line::from(text).width()
}

/// `text` cut to `max` cells, ending in `…` when cut.
fn ellipsize(text: &str, max: usize) -> String {
    if width_of(text) <= max {
        return text.to_string();
    }
    let mut out = String::new();
    for c in text.chars() {
        if width_of(&out) + width_of(&c.to_string()) + 1 > max {
            break;
        }
        out.push(c);
    }
    out.push('…');
    out
}

/// `text` cut to `max` cells by dropping its middle (`patchv…FP.dat`): a file name keeps
/// its start and its end.
fn ellipsize_middle(text: &str, max: usize) -> String {
    let chars: Vec<char> = text.chars().collect();
    if chars.len() <= max {
        return text.to_string();
    }
    let keep = max.saturating_sub(1);
    let tail = keep / 2;
    let head = keep - tail;
    let mut out: String = chars[..head].iter().collect();
    out.push('…');
    out.extend(&chars[chars.len() - tail..]);
    out
}

/// The header: what is shown on the left, the play state and `? help  q quit` on the
/// right. The right part is always whole; on a narrow terminal the left part drops the
/// sweep and series labels, then the view's name, then shortens the file name.
pub fn title_bar(app: &App, width: u16) -> Paragraph<'static> {
    let src = &app.source;
    let state = match app.source.kind() {
        ViewKind::Live => src
            .live_state(app.frozen_at_s.is_some())
            .unwrap_or_else(|| {
                if app.frozen_at_s.is_some() {
                    "❚❚ frozen (recording continues)".to_string()
                } else {
                    "● following".to_string()
                }
            }),
        _ => format!(
            "{} {}×",
            if app.playing { "▶" } else { "❚❚" },
            fmt_speed(app.speed)
        ),
    };
    let keys = "  ? help  q quit ";
    let tag = " wormtouch ";
    let sweep_pos = format!(
        "sweep {}/{}",
        app.sweep_index + 1,
        src.sweep_count(app.series).max(1)
    );
    let sweep_full = if app.sweep.label.is_empty() {
        sweep_pos.clone()
    } else {
        format!("{sweep_pos} {}", app.sweep.label)
    };
    let series_full = app.series_name();
    let pos = format!("({}/{})", app.series + 1, src.series_count());
    let (series_short, series_pos) = match src.series_cell(app.series) {
        Some((g, s)) => (
            format!("cell {g} series {s}"),
            format!("cell {g} series {s} {pos}"),
        ),
        None => {
            let s = format!("series {}/{}", app.series + 1, src.series_count());
            (s.clone(), s)
        }
    };
    let view = format!(" {} │", app.source.kind().name());
    let name = src.name();
    let avail = (width as usize).saturating_sub(width_of(tag) + width_of(&state) + width_of(keys));
    let join = |view: &str, name: &str, series: &str, sweep: &str| {
        format!("{view} {name} │ {series} │ {sweep} │ ")
    };
    let candidates = [
        join(&view, &name, &series_full, &sweep_full),
        join(&view, &name, &series_full, &sweep_pos),
        join(&view, &name, &series_pos, &sweep_pos),
        join("", &name, &series_pos, &sweep_pos),
        join("", &name, &series_short, &sweep_pos),
    ];
    let left = candidates
        .iter()
        .find(|c| width_of(c) <= avail)
        .cloned()
        .unwrap_or_else(|| {
            // Shorten the file name to what is left (at least a few characters).
            let rest = join("", "", &series_short, &sweep_pos);
            let room = avail.saturating_sub(width_of(&rest)).max(5);
            ellipsize(
                &join(
                    "",
                    &ellipsize_middle(&name, room),
                    &series_short,
                    &sweep_pos,
                ),
                avail,
            )
        });
    let pad = avail.saturating_sub(width_of(&left));
    let line = Line::from(vec![
        Span::raw(tag).bold().reversed(),
        Span::raw(left),
        Span::raw(" ".repeat(pad)),
        Span::raw(state).bold(),
        Span::raw(keys).dark_gray(),
    ]);
    Paragraph::new(line)
}

fn fmt_speed(s: f64) -> String {
    if s >= 1.0 {
        format!("{s:.0}")
    } else {
        format!("1/{:.0}", 1.0 / s)
    }
}

fn view_range(app: &App) -> (f64, f64) {
    (app.view_t0_s, app.view_t0_s + app.view_span_s)
}

fn cursor_col(app: &App, width: u16) -> Option<u16> {
    let (t0, t1) = view_range(app);
    let f = (app.cursor_s - t0) / (t1 - t0);
    (0.0..=1.0)
        .contains(&f)
        .then(|| ((f * width as f64) as u16).min(width.saturating_sub(1)))
}

fn series(td: &TraceData, label: &str, color: Color, app: &App, width: u16) -> SeriesSnapshot {
    let (t0, t1) = view_range(app);
    SeriesSnapshot {
        label: label.to_string(),
        color,
        cols: td.columns(t0, t1, 2 * width as usize),
    }
}

fn time_snapshot(
    app: &App,
    area: Rect,
    title: &str,
    series: Vec<SeriesSnapshot>,
    band: Option<BandSnapshot>,
) -> ChartSnapshot {
    let plot = plot_area(area);
    let (t0, t1) = view_range(app);
    let (y_min, y_max) = auto_range(
        series
            .iter()
            .flat_map(|s| s.cols.iter())
            .chain(band.iter().flat_map(|b| b.cols.iter())),
    );
    ChartSnapshot {
        title: title.to_string(),
        x_label: format!("t {t0:.3}–{t1:.3} s"),
        y_min,
        y_max,
        series,
        band,
        markers: Vec::new(),
        cursor_col: cursor_col(app, plot.width),
        note: None,
    }
}

/// The indentation panel: command and calibrated photodiode, µm.
pub fn indentation_chart(app: &App, area: Rect) -> ChartSnapshot {
    let w = plot_area(area).width;
    let mut s = Vec::new();
    let mut hidden = Vec::new();
    for (trace, id, color) in [
        (&app.sweep.command_um, TraceId::Command, COMMAND),
        (&app.sweep.photodiode_um, TraceId::Photodiode, PHOTODIODE),
    ] {
        match trace {
            Some(t) if app.shown(id) => s.push(series(t, &t.label, color, app, w)),
            Some(_) => hidden.push(id),
            None => {}
        }
    }
    let title = if app.sweep.force_clamp {
        "Force (µN)"
    } else {
        "Indentation (µm)"
    };
    let mut snap = time_snapshot(app, area, title, s, None);
    snap.title = with_hidden(title.to_string(), &hidden);
    if snap.series.is_empty() && hidden.is_empty() {
        snap.note = Some(if app.sweep.current_clamp {
            "current clamp: no stimulus trace recorded".into()
        } else {
            "no command or photodiode trace".into()
        });
    } else if let Some(n) = &app.sweep.note {
        snap.title = format!("{} · {n}", snap.title);
    }
    snap
}

/// `title` with the hidden traces named (`… · hidden: recorded`).
fn with_hidden(title: String, hidden: &[TraceId]) -> String {
    if hidden.is_empty() {
        return title;
    }
    let names: Vec<&str> = hidden.iter().map(|t| t.name()).collect();
    format!("{title} · hidden: {}", names.join(", "))
}

fn peak_markers(peaks: &[PeakMark], color: Color, app: &App, width: u16) -> Vec<Marker> {
    let (t0, t1) = view_range(app);
    peaks
        .iter()
        .filter(|p| p.t_s >= t0 && p.t_s <= t1)
        .map(|p| Marker {
            col: (((p.t_s - t0) / (t1 - t0)) * width as f64).min(width as f64 - 1.0) as u16,
            value: p.value_pa,
            symbol: if p.on { '▲' } else { '▼' },
            color,
        })
        .collect()
}

fn band(pred: &ReadyPrediction, app: &App, width: u16) -> Option<BandSnapshot> {
    let (lo, hi) = pred.band.as_ref()?;
    let (t0, t1) = view_range(app);
    let w = width as usize;
    let cols = lo
        .columns(t0, t1, w)
        .into_iter()
        .zip(hi.columns(t0, t1, w))
        .map(|(l, h)| match (l, h) {
            (Some(l), Some(h)) => Some((l.0, h.1)),
            _ => None,
        })
        .collect();
    Some(BandSnapshot {
        label: "±1 SD".into(),
        color: BAND,
        cols,
    })
}

fn shift(cols: Vec<Option<(f64, f64)>>, by: f64) -> Vec<Option<(f64, f64)>> {
    cols.into_iter()
        .map(|c| c.map(|(a, b)| (a + by, b + by)))
        .collect()
}

/// What is added to a slot's prediction to draw it (see [`super::app::Baseline`]).
fn offset_of(app: &App, pred: &ReadyPrediction) -> f64 {
    app.baseline(pred).map_or(0.0, |b| b.offset_pa())
}

/// The current panel: recorded (under the display filter), predicted mean ± SD (and
/// scene B), with peaks; the predictions on the recording's baseline where there is one.
/// In current clamp it is the voltage panel: the recorded membrane voltage, mV.
pub fn current_chart(app: &App, area: Rect) -> ChartSnapshot {
    let w = plot_area(area).width;
    let mut s = Vec::new();
    let mut hidden = Vec::new();
    let voltage = app.sweep.response_is_voltage();
    if let Some(c) = app.response() {
        if app.shown(TraceId::Recorded) {
            let label = match (voltage, app.filter.window_ms()) {
                (true, None) => format!("recorded {}", c.label),
                (true, Some(_)) => format!("recorded {} ({})", c.label, app.filter.label()),
                (false, None) => "recorded".to_string(),
                (false, Some(_)) => format!("recorded ({})", app.filter.label()),
            };
            s.push(series(c, &label, RECORDED, app, w));
        } else {
            hidden.push(TraceId::Recorded);
        }
    }
    let mut band_snap = None;
    let mut predicted_peaks: Vec<PeakMark> = Vec::new();
    let mut b_peaks: Vec<PeakMark> = Vec::new();
    let show_a = app.shown(TraceId::PredictedA);
    if let Some([mean, lo, hi]) = app.source.stream_prediction() {
        if show_a {
            let off = app.source.stream_baseline().map_or(0.0, |b| b.offset_pa());
            let mut m = series(mean, "predicted", PREDICTED_A, app, w);
            m.cols = shift(m.cols, off);
            s.push(m);
            let (t0, t1) = view_range(app);
            let cols = lo
                .columns(t0, t1, w as usize)
                .into_iter()
                .zip(hi.columns(t0, t1, w as usize))
                .map(|(l, h)| l.zip(h).map(|(l, h)| (l.0 + off, h.1 + off)))
                .collect();
            band_snap = Some(BandSnapshot {
                label: "±1 SD".into(),
                color: BAND,
                cols,
            });
        } else {
            hidden.push(TraceId::PredictedA);
        }
    } else if let Some(pred) = app.model_a.shown() {
        if show_a {
            let off = offset_of(app, pred);
            let mut m = series(&pred.mean, "predicted A", PREDICTED_A, app, w);
            m.cols = shift(m.cols, off);
            s.push(m);
            band_snap = band(pred, app, w).map(|mut b| {
                b.cols = shift(b.cols, off);
                b
            });
            predicted_peaks = shifted_peaks(&pred.peaks, off);
        } else {
            hidden.push(TraceId::PredictedA);
        }
    }
    if app.compare
        && let Some(pred) = app.model_b.shown()
    {
        if app.shown(TraceId::PredictedB) {
            let off = offset_of(app, pred);
            let mut m = series(&pred.mean, "predicted B", PREDICTED_B, app, w);
            m.cols = shift(m.cols, off);
            s.push(m);
            b_peaks = shifted_peaks(&pred.peaks, off);
        } else {
            hidden.push(TraceId::PredictedB);
        }
    }
    let title = if voltage {
        if app.sweep.current_clamp {
            "Voltage (mV) · current clamp"
        } else {
            "Voltage (mV)"
        }
    } else {
        "Current (pA)"
    };
    let mut snap = time_snapshot(app, area, title, s, band_snap);
    snap.title = with_hidden(title.to_string(), &hidden);
    if app.shown(TraceId::Recorded) && !voltage {
        snap.markers = peak_markers(app.response_peaks(), RECORDED, app, w);
    }
    snap.markers
        .extend(peak_markers(&predicted_peaks, PREDICTED_A, app, w));
    snap.markers
        .extend(peak_markers(&b_peaks, PREDICTED_B, app, w));
    if snap.series.is_empty() && hidden.is_empty() {
        snap.note = Some(match &app.model_a.state {
            ModelState::Unavailable(r) => format!("no recorded current; model unavailable: {r}"),
            ModelState::Computing(_) => "computing the prediction…".into(),
            _ => "no current".into(),
        });
    }
    snap
}

fn shifted_peaks(peaks: &[PeakMark], off: f64) -> Vec<PeakMark> {
    peaks
        .iter()
        .map(|p| PeakMark {
            value_pa: p.value_pa + off,
            ..*p
        })
        .collect()
}

/// Depth at the cursor, µm, from the model's drive (else the command).
pub fn depth_at_cursor(app: &App) -> Option<f64> {
    if let Some(p) = app.model_a.shown() {
        let d = &p.result.depth_um;
        let i = (app.cursor_s * p.result.sample_rate_hz).round();
        if i >= 0.0 && (i as usize) < d.len() {
            return Some(d[i as usize]);
        }
    }
    if app.sweep.force_clamp {
        return None;
    }
    if let Some((d, rate)) = &app.sweep.drive_um {
        let i = (app.cursor_s * rate).round();
        if i >= 0.0 && (i as usize) < d.len() {
            return Some(d[i as usize]);
        }
    }
    app.sweep.command_um.as_ref()?.value_at(app.cursor_s)
}

fn xy_snapshot(
    title: String,
    x_label: String,
    cols: Vec<Option<(f64, f64)>>,
    y: (f64, f64),
    color: Color,
    label: &str,
) -> ChartSnapshot {
    ChartSnapshot {
        title,
        x_label,
        y_min: y.0,
        y_max: y.1,
        series: vec![SeriesSnapshot {
            label: label.to_string(),
            color,
            cols,
        }],
        ..Default::default()
    }
}

/// The axial range the profile and recruitment panels show: where the deepest profile is
/// deformed by more than 1 % of its largest displacement, padded by half, at least ±50 µm,
/// within the table.
pub fn profile_range(table: &super::model::ProfileTable) -> Option<(f64, f64)> {
    let (&lo, &hi) = (table.y_um.first()?, table.y_um.last()?);
    let deepest = table.uz_um.last()?;
    let max = deepest.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let reach = table
        .y_um
        .iter()
        .zip(deepest)
        .filter(|(_, u)| u.abs() > 0.01 * max)
        .fold(0.0f64, |m, (y, _)| m.max(y.abs()));
    let half = (1.5 * reach).max(50.0);
    Some(((-half).max(lo), half.min(hi)))
}

/// The profile panel: vertical deformation along the neuron at the cursor's depth (live:
/// at the depth of the stream's snapshot nearest the cursor).
pub fn profile_chart(app: &App, area: Rect) -> ChartSnapshot {
    let title = "Profile u_z (µm)".to_string();
    if let Some(table) = app.source.stream_profile() {
        let depth = app
            .source
            .stream_snapshot(app.cursor_s)
            .map(|s| s.depth_um)
            .or_else(|| depth_at_cursor(app))
            .unwrap_or(0.0);
        return profile_snapshot(table, depth, area, title);
    }
    let Some(pred) = app.model_a.shown() else {
        let mut s = ChartSnapshot {
            title,
            ..Default::default()
        };
        s.y_min = -1.0;
        s.y_max = 1.0;
        s.note = Some(model_note(&app.model_a));
        return s;
    };
    let depth = depth_at_cursor(app).unwrap_or(0.0);
    profile_snapshot(&pred.result.profile, depth, area, title)
}

fn profile_snapshot(
    table: &super::model::ProfileTable,
    depth: f64,
    area: Rect,
    title: String,
) -> ChartSnapshot {
    let w = 2 * plot_area(area).width as usize;
    let uz = table.at_depth(depth);
    let Some((y0, y1)) = profile_range(table) else {
        let mut s = ChartSnapshot {
            title,
            ..Default::default()
        };
        s.note = Some("no profile in this prediction".into());
        return s;
    };
    let at = |y: f64| -> f64 {
        let i = table
            .y_um
            .partition_point(|v| *v <= y)
            .clamp(1, table.y_um.len().max(2) - 1);
        if table.y_um.len() < 2 {
            return uz.first().copied().unwrap_or(0.0);
        }
        let (ya, yb) = (table.y_um[i - 1], table.y_um[i]);
        let f = if yb > ya {
            ((y - ya) / (yb - ya)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        uz[i - 1] + f * (uz[i] - uz[i - 1])
    };
    let cols: Vec<Option<(f64, f64)>> = (0..w)
        .map(|c| {
            let ya = y0 + (y1 - y0) * c as f64 / w as f64;
            let yb = y0 + (y1 - y0) * (c + 1) as f64 / w as f64;
            let (a, b) = (at(ya), at(yb));
            Some((a.min(b), a.max(b)))
        })
        .collect();
    let deepest = table.uz_um.iter().flatten().fold(0.0f64, |m, v| m.min(*v));
    let y = (deepest.min(-1.0) * 1.05, 0.5);
    xy_snapshot(
        format!("{title} at depth {depth:.2} µm"),
        format!("y {y0:.0}…{y1:.0} µm"),
        cols,
        y,
        COMMAND,
        "",
    )
}

fn model_note(slot: &ModelSlot) -> String {
    match &slot.state {
        ModelState::Unavailable(r) => format!("model unavailable: {r}"),
        ModelState::Computing(_) => "computing…".into(),
        ModelState::Failed(e) => format!("model failed: {e}"),
        ModelState::Idle => "not part of the live stream".into(),
        ModelState::Ready(_) => "no prediction".into(),
    }
}

/// The recruitment panel: open probability of the channels along the neuron at the cursor
/// (live: the stream's snapshot nearest the cursor).
pub fn recruitment_chart(app: &App, area: Rect) -> ChartSnapshot {
    let title = "Recruitment P_open".to_string();
    if let Some(snap) = app.source.stream_snapshot(app.cursor_s) {
        return recruitment_snapshot(
            &snap.channel_y_um,
            &snap.open_fraction,
            app.source.stream_profile(),
            snap.t_s,
            area,
            title,
        );
    }
    let frame = app
        .model_a
        .shown()
        .and_then(|p| p.result.recruitment.frame_at(app.cursor_s).map(|f| (p, f)));
    let Some((pred, frame)) = frame else {
        let mut s = ChartSnapshot {
            title,
            y_min: 0.0,
            y_max: 1.0,
            ..Default::default()
        };
        s.note = Some(match app.model_a.shown() {
            Some(_) => "no open probabilities in this prediction".into(),
            None if app.source.stream_profile().is_some() => {
                "waiting for the stream's channel snapshots".into()
            }
            None => model_note(&app.model_a),
        });
        return s;
    };
    recruitment_snapshot(
        &pred.result.recruitment.channel_y_um,
        frame,
        Some(&pred.result.profile),
        app.cursor_s,
        area,
        title,
    )
}

/// Bars of `frame` (one per channel) at `channel_y_um`, over the profile's range.
fn recruitment_snapshot(
    channel_y_um: &[f64],
    frame: &[f32],
    profile: Option<&super::model::ProfileTable>,
    t_s: f64,
    area: Rect,
    title: String,
) -> ChartSnapshot {
    let w = 2 * plot_area(area).width as usize;
    let (y0, y1) = match profile.and_then(profile_range) {
        Some((a, b)) if b > a => (a, b),
        _ => channel_y_um
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), y| {
                (lo.min(*y), hi.max(*y))
            }),
    };
    let mut cols: Vec<Option<(f64, f64)>> = vec![None; w];
    let span = (y1 - y0).max(1e-9);
    let mut open = 0.0;
    for (y, p) in channel_y_um.iter().zip(frame) {
        open += *p as f64;
        let c = ((y - y0) / span * w as f64).floor();
        if c >= 0.0 && (c as usize) < w {
            let e = cols[c as usize].get_or_insert((0.0, 0.0));
            e.1 = e.1.max(*p as f64);
        }
    }
    // A narrow panel gets the short title, so the count of open channels stays whole.
    let title = if area.width >= 48 {
        format!("{title} at t {t_s:.4} s · {open:.1} open")
    } else {
        format!("P_open t {t_s:.4} s · {open:.1} open")
    };
    xy_snapshot(
        title,
        format!("y {y0:.0}…{y1:.0} µm"),
        cols,
        (0.0, 1.0),
        PREDICTED_A,
        "",
    )
}
