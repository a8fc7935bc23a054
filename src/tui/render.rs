//! Render functions: read an [`App`], build decimated chart snapshots, draw.
//!
//! Split by screen region like trippy's `render/`: title bar, the two time-aligned trace
//! panels (indentation, current), the profile and recruitment panels, the status bar, and
//! the popups (scene editor, help). Nothing here changes the app.

use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style, Stylize};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Clear, Paragraph, Wrap};

use super::app::{App, Baseline, ModelSlot, ModelState, ReadyPrediction, ViewKind};
use super::chart::{BandSnapshot, ChartSnapshot, Marker, SeriesSnapshot, auto_range, plot_area};
use super::data::{PeakMark, TraceData};
use super::keymap::{Context, help_rows};
use super::scene_edit::{FIELDS, PRESETS, summary};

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

/// Splits the screen into the main view's regions.
pub fn regions(area: Rect) -> Regions {
    let [title, indentation, current, bottom, status] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Fill(3),
        Constraint::Fill(4),
        Constraint::Fill(3),
        Constraint::Length(3),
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
    let r = regions(frame.area());
    frame.render_widget(title_bar(app), r.title);
    frame.render_widget(&indentation_chart(app, r.indentation), r.indentation);
    frame.render_widget(&current_chart(app, r.current), r.current);
    frame.render_widget(&profile_chart(app, r.profile), r.profile);
    frame.render_widget(&recruitment_chart(app, r.recruitment), r.recruitment);
    frame.render_widget(status_bar(app), r.status);
    if app.editor.is_some() && !app.help {
        draw_editor(app, frame);
    }
    if app.help {
        draw_help(frame);
    }
    if app.prompt.is_some() {
        draw_prompt(app, frame);
    }
}

fn title_bar(app: &App) -> Paragraph<'static> {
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
    let line = Line::from(vec![
        Span::raw(" wormtouch ").bold().reversed(),
        Span::raw(format!(" {} │ {} │ ", app.source.kind().name(), src.name())),
        Span::raw(format!(
            "series {}/{} {} │ sweep {}/{} {} │ ",
            app.series + 1,
            src.series_count(),
            src.series_label(app.series),
            app.sweep_index + 1,
            src.sweep_count(app.series).max(1),
            app.sweep.label
        )),
        Span::raw(state).bold(),
        Span::raw("  ? help  q quit").dark_gray(),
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
    if let Some(c) = &app.sweep.command_um {
        s.push(series(c, &c.label, COMMAND, app, w));
    }
    if let Some(p) = &app.sweep.photodiode_um {
        s.push(series(p, &p.label, PHOTODIODE, app, w));
    }
    let title = if app.sweep.force_clamp {
        "Force (µN)"
    } else {
        "Indentation (µm)"
    };
    let mut snap = time_snapshot(app, area, title, s, None);
    if snap.series.is_empty() {
        snap.note = Some("no command or photodiode trace".into());
    } else if let Some(n) = &app.sweep.note {
        snap.title = format!("{title} · {n}");
    }
    snap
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

/// The current panel: recorded, predicted mean ± SD (and scene B), with peaks; the
/// predictions on the recording's baseline where there is one.
pub fn current_chart(app: &App, area: Rect) -> ChartSnapshot {
    let w = plot_area(area).width;
    let mut s = Vec::new();
    if let Some(c) = &app.sweep.current_pa {
        s.push(series(c, "recorded", RECORDED, app, w));
    }
    let mut band_snap = None;
    let mut predicted_peaks: Vec<PeakMark> = Vec::new();
    if let Some([mean, lo, hi]) = app.source.stream_prediction() {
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
    } else if let Some(pred) = app.model_a.shown() {
        let off = offset_of(app, pred);
        let mut m = series(&pred.mean, "predicted A", PREDICTED_A, app, w);
        m.cols = shift(m.cols, off);
        s.push(m);
        band_snap = band(pred, app, w).map(|mut b| {
            b.cols = shift(b.cols, off);
            b
        });
        predicted_peaks = pred
            .peaks
            .iter()
            .map(|p| PeakMark {
                value_pa: p.value_pa + off,
                ..*p
            })
            .collect();
    }
    if app.compare
        && let Some(pred) = app.model_b.shown()
    {
        let mut m = series(&pred.mean, "predicted B", PREDICTED_B, app, w);
        m.cols = shift(m.cols, offset_of(app, pred));
        s.push(m);
    }
    let mut snap = time_snapshot(app, area, "Current (pA)", s, band_snap);
    snap.markers = peak_markers(&app.sweep.recorded_peaks, RECORDED, app, w);
    snap.markers
        .extend(peak_markers(&predicted_peaks, PREDICTED_A, app, w));
    if snap.series.is_empty() {
        snap.note = Some(match &app.model_a.state {
            ModelState::Unavailable(r) => format!("no recorded current; model unavailable: {r}"),
            ModelState::Computing(_) => "computing the prediction…".into(),
            _ => "no current".into(),
        });
    }
    snap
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
    xy_snapshot(
        format!("{title} at t {t_s:.4} s · {open:.1} open"),
        format!("y {y0:.0}…{y1:.0} µm"),
        cols,
        (0.0, 1.0),
        PREDICTED_A,
        "",
    )
}

fn progress_bar(fraction: f64, width: usize) -> String {
    let filled = ((fraction.clamp(0.0, 1.0)) * width as f64).round() as usize;
    format!("[{}{}]", "█".repeat(filled), "░".repeat(width - filled))
}

fn slot_status(name: &str, slot: &ModelSlot) -> Vec<Span<'static>> {
    let label = match &slot.origin {
        Some(origin) => format!("{name} [{origin}]"),
        None => name.to_string(),
    };
    let mut v = vec![Span::raw(format!("{label}: {} ", summary(&slot.scene)))];
    v.push(match &slot.state {
        ModelState::Idle => Span::raw(""),
        ModelState::Unavailable(r) => Span::raw(format!("· model unavailable: {r}")).yellow(),
        ModelState::Computing(p) => {
            let (f, stage) = p
                .as_ref()
                .map(|p| (p.fraction, p.stage.clone()))
                .unwrap_or((0.0, "queued".into()));
            Span::raw(format!(
                "· computing {} {:>3.0}% {stage}",
                progress_bar(f, 20),
                100.0 * f
            ))
            .yellow()
        }
        ModelState::Ready(r) => Span::raw(format!(
            "· {} ({}, {:.0} ms)",
            r.result.provenance,
            if r.cached { "cached" } else { "computed" },
            r.elapsed.as_secs_f64() * 1e3
        ))
        .green(),
        ModelState::Failed(e) => Span::raw(format!("· model failed: {e}")).red(),
    });
    v
}

fn status_bar(app: &App) -> Paragraph<'static> {
    let t = app.cursor_s;
    let fmt = |v: Option<f64>, unit: &str| {
        v.map(|v| format!("{v:.2} {unit}"))
            .unwrap_or_else(|| "—".into())
    };
    let depth = fmt(depth_at_cursor(app), "µm");
    let rec = fmt(
        app.sweep.current_pa.as_ref().and_then(|c| c.value_at(t)),
        "pA",
    );
    let pred = app.model_a.shown().and_then(|p| {
        let mean = p.mean.value_at(t)?;
        let m = mean + offset_of(app, p);
        // The band is the model's own (unshifted) mean − SD.
        let sd = p
            .band
            .as_ref()
            .and_then(|(lo, _)| lo.value_at(t))
            .map(|lo| mean - lo);
        Some(match sd {
            Some(sd) => format!("{m:.2} ± {sd:.2} pA"),
            None => format!("{m:.2} pA"),
        })
    });
    let pred = pred
        .or_else(|| {
            app.source
                .stream_prediction()
                .and_then(|[m, _, _]| m.value_at(t))
                .map(|m| {
                    let off = app.source.stream_baseline().map_or(0.0, |b| b.offset_pa());
                    format!("{:.2} pA", m + off)
                })
        })
        .unwrap_or_else(|| "—".into());
    let baseline = if app.source.stream_prediction().is_some() {
        Some(Baseline::describe(app.source.stream_baseline()))
    } else {
        app.model_a
            .shown()
            .map(|p| Baseline::describe(app.baseline(p)))
    };
    let mut line1 = vec![Span::raw(format!(
        " t {t:.4} s │ depth {depth} │ I rec {rec} │ I pred {pred}"
    ))];
    if let Some(b) = baseline {
        line1.push(Span::raw(format!(" ({b})")).dark_gray());
    }
    let mut line2 = vec![Span::raw(" ")];
    match &app.sweep.qc {
        Some(qc) => {
            line2.push(Span::raw(format!(
                "QC: hold {} Rs {} ",
                fmt(qc.holding_pa, "pA"),
                qc.series_resistance_mohm
                    .map(|r| format!("{r:.0} MΩ"))
                    .unwrap_or_else(|| "—".into())
            )));
            if qc.pass {
                line2.push(Span::raw("PASS").bold().green());
            } else {
                line2.push(
                    Span::raw(format!("FAIL: {}", qc.reasons.join("; ")))
                        .bold()
                        .white()
                        .on_red(),
                );
            }
        }
        None => line2.push(Span::raw("QC: —").dark_gray()),
    }
    line2.push(Span::raw(" │ "));
    // A message (e.g. where a file was saved) is shown until the next key, before the
    // preview's segment line; the live statistics keep their place.
    if let Some(s) = app.source.stats_line() {
        line2.push(Span::raw(s));
    } else if let Some(m) = &app.message {
        line2.push(Span::raw(m.clone()).bold());
    } else if let Some(s) = app.source.edit_status() {
        line2.push(Span::raw(s));
    } else {
        line2.push(
            Span::raw(format!(
                "view {:.3}–{:.3} s of {:.3} s",
                app.view_t0_s,
                app.view_t0_s + app.view_span_s,
                app.duration_s()
            ))
            .dark_gray(),
        );
    }
    let mut line3 = vec![Span::raw(" ")];
    line3.extend(slot_status("A", &app.model_a));
    if app.compare {
        line3.push(Span::raw(" │ "));
        line3.extend(slot_status("B", &app.model_b));
    }
    Paragraph::new(vec![
        Line::from(line1),
        Line::from(line2),
        Line::from(line3),
    ])
}

fn centered(area: Rect, width: u16, height: u16) -> Rect {
    let w = width.min(area.width);
    let h = height.min(area.height);
    Rect {
        x: area.x + (area.width - w) / 2,
        y: area.y + (area.height - h) / 2,
        width: w,
        height: h,
    }
}

fn draw_editor(app: &App, frame: &mut Frame) {
    let Some(ed) = &app.editor else { return };
    let which = if ed.editing_b { "B (comparison)" } else { "A" };
    let mut lines: Vec<Line> = FIELDS
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let value = match &ed.typing {
                Some(t) if i == ed.selected => format!("{t}▏"),
                _ => f.value(ed.draft()),
            };
            let text = format!(
                " {} {:<26}{:>22} ",
                if i == ed.selected { "▸" } else { " " },
                f.label(),
                value
            );
            if i == ed.selected {
                Line::from(text).add_modifier(Modifier::REVERSED)
            } else {
                Line::from(text)
            }
        })
        .collect();
    lines.push(Line::from(""));
    let presets: Vec<String> = PRESETS
        .iter()
        .zip(["s", "f"])
        .map(|(p, k)| format!("{k} {} {} kPa", p.name, p.pressure_kpa))
        .collect();
    lines.push(Line::from(format!(" presets: {}", presets.join(" · "))));
    lines.push(
        Line::from(format!(
            " ←→ {} · 0-9 . type a value",
            ed.field().step_text()
        ))
        .dark_gray(),
    );
    lines.push(
        Line::from(if ed.typing.is_some() {
            " Enter set value · Backspace · Esc drop it"
        } else {
            " ↑↓ field · Tab A/B · Enter apply · Esc cancel"
        })
        .dark_gray(),
    );
    if let Some(e) = &ed.error {
        lines.push(Line::from(format!(" {e}")).red());
    }
    let extra = if ed.error.is_some() { 2 } else { 0 };
    let area = centered(frame.area(), 56, lines.len() as u16 + 2 + extra);
    frame.render_widget(Clear, area);
    frame.render_widget(
        Paragraph::new(lines)
            .wrap(Wrap { trim: false })
            .block(Block::bordered().title(format!(" Scene {which} "))),
        area,
    );
}

fn draw_prompt(app: &App, frame: &mut Frame) {
    let Some(p) = &app.prompt else { return };
    let mut lines: Vec<Line> = p
        .lines()
        .into_iter()
        .map(|l| Line::from(format!(" {l}")))
        .collect();
    if let Some(e) = p.error() {
        lines.push(Line::from(format!(" {e}")).red());
    }
    let width = frame.area().width.min(76);
    // Room for wrapped lines: each line's length over the inner width.
    let inner = width.saturating_sub(2).max(1) as usize;
    let rows: usize = lines.iter().map(|l| l.width().div_ceil(inner).max(1)).sum();
    let area = centered(frame.area(), width, rows as u16 + 2);
    frame.render_widget(Clear, area);
    frame.render_widget(
        Paragraph::new(lines)
            .wrap(Wrap { trim: false })
            .block(Block::bordered().title(format!(" {} ", p.title())).yellow()),
        area,
    );
}

fn draw_help(frame: &mut Frame) {
    let mut lines = vec![Line::from(" Keys").bold()];
    for b in help_rows(Context::Main) {
        lines.push(Line::from(format!("  {:<10} {}", b.key_text, b.help)));
    }
    lines.push(Line::from(""));
    lines.push(Line::from(" Scene editor").bold());
    for b in help_rows(Context::Editor) {
        lines.push(Line::from(format!("  {:<10} {}", b.key_text, b.help)));
    }
    let area = centered(frame.area(), 52, lines.len() as u16 + 2);
    frame.render_widget(Clear, area);
    frame.render_widget(
        Paragraph::new(lines).block(
            Block::bordered()
                .title(" Help (Esc to close) ")
                .style(Style::new()),
        ),
        area,
    );
}
