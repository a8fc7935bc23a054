//! The status bar: the two model slots' state, the readouts at the cursor (depth, recorded
//! and predicted current, the nearest peak), packed into as few lines as the width allows.

use super::*;

fn progress_bar(fraction: f64, width: usize) -> String {
    let filled = ((fraction.clamp(0.0, 1.0)) * width as f64).round() as usize;
    format!("[{}{}]", "█".repeat(filled), "░".repeat(width - filled))
}

fn slot_status(name: &str, slot: &ModelSlot) -> Vec<Span<'static>> {
    let label = match &slot.origin {
        Some(origin) => format!("{name} [{origin}]"),
        None => name.to_string(),
    };
    let mut v = vec![Span::raw(format!("{label}: {}", summary(&slot.scene)))];
    v.push(match &slot.state {
        ModelState::Idle => Span::raw(""),
        ModelState::Unavailable(r) => Span::raw(format!("model unavailable: {r}")).yellow(),
        ModelState::Computing(p) => {
            let (f, stage) = p
                .as_ref()
                .map(|p| (p.fraction, p.stage.clone()))
                .unwrap_or((0.0, "queued".into()));
            Span::raw(format!(
                "computing {} {:>3.0}% {stage}",
                progress_bar(f, 20),
                100.0 * f
            ))
            .yellow()
        }
        ModelState::Ready(r) => Span::raw(format!(
            "{} ({}, {:.0} ms)",
            r.result.provenance,
            if r.cached { "cached" } else { "computed" },
            r.elapsed.as_secs_f64() * 1e3
        ))
        .green(),
        ModelState::Failed(e) => Span::raw(format!("model failed: {e}")).red(),
    });
    v
}

/// One piece of the status bar, kept whole (wrapped at spaces only when it is wider
/// than the terminal); `row` starts a new row.
struct Item {
    spans: Vec<Span<'static>>,
    row: bool,
}

impl Item {
    fn new(spans: Vec<Span<'static>>) -> Self {
        Item { spans, row: false }
    }

    fn text(text: String) -> Self {
        Item::new(vec![Span::raw(text)])
    }

    fn on_new_row(mut self) -> Self {
        self.row = true;
        self
    }

    fn width(&self) -> usize {
        self.spans.iter().map(|s| s.width()).sum()
    }
}

/// Packs items into rows of `width`: items joined by ` │ ` while they fit, an item wider
/// than a row word-wrapped over rows of its own. Nothing is cut.
fn pack(items: Vec<Item>, width: usize) -> Vec<Line<'static>> {
    let width = width.max(8);
    let mut rows: Vec<Vec<Span<'static>>> = Vec::new();
    let mut cur: Vec<Span<'static>> = Vec::new();
    let mut cur_w = 0usize;
    for item in items {
        let w = item.width();
        let sep = if cur.is_empty() { 1 } else { 3 };
        if !cur.is_empty() && (item.row || cur_w + sep + w > width) {
            rows.push(std::mem::take(&mut cur));
            cur_w = 0;
        }
        if cur.is_empty() {
            cur.push(Span::raw(" "));
            cur_w = 1;
        } else {
            cur.push(Span::raw(" │ "));
            cur_w += 3;
        }
        if cur_w + w <= width {
            cur.extend(item.spans);
            cur_w += w;
            continue;
        }
        // Wider than what is left of a fresh row: wrap word by word, each span keeping
        // its style.
        for span in item.spans {
            let style = span.style;
            for (k, word) in span.content.split(' ').enumerate() {
                let piece = if k == 0 {
                    word.to_string()
                } else {
                    format!(" {word}")
                };
                let pw = width_of(&piece);
                if cur_w + pw > width && cur_w > 1 {
                    rows.push(std::mem::take(&mut cur));
                    cur.push(Span::raw("   "));
                    cur_w = 3;
                    let trimmed = piece.trim_start().to_string();
                    cur_w += width_of(&trimmed);
                    cur.push(Span::styled(trimmed, style));
                } else {
                    cur_w += pw;
                    cur.push(Span::styled(piece, style));
                }
            }
        }
    }
    if !cur.is_empty() {
        rows.push(cur);
    }
    rows.into_iter().map(Line::from).collect()
}

fn fmt_value(v: Option<f64>, unit: &str) -> String {
    v.map(|v| format!("{v:.2} {unit}"))
        .unwrap_or_else(|| "—".into())
}

/// A prediction's mean (± SD) at `t`, as drawn (on the recording's baseline).
fn predicted_at(app: &App, p: &ReadyPrediction, t: f64) -> Option<String> {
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
}

/// The peak of `peaks` nearest to `t` of kind `on` (any kind when `None`).
fn nearest_peak(peaks: &[PeakMark], t: f64, on: Option<bool>) -> Option<&PeakMark> {
    peaks
        .iter()
        .filter(|p| on.is_none_or(|on| p.on == on))
        .min_by(|a, b| (a.t_s - t).abs().total_cmp(&(b.t_s - t).abs()))
}

/// The peak readout for the response nearest the cursor: the recorded peak and, beside
/// it, the predicted one(s) of the same kind, as amplitudes from the current just before
/// the movement (`peak ▲ 0.0512 s: rec -5.93 · A -5.10 · B -0.20 pA`).
pub fn peak_readout(app: &App) -> Option<String> {
    let t = app.cursor_s;
    let rec_peaks = if app.shown(TraceId::Recorded) && !app.sweep.response_is_voltage() {
        app.response_peaks()
    } else {
        &[]
    };
    let a = app
        .model_a
        .shown()
        .filter(|_| app.shown(TraceId::PredictedA));
    let b = app
        .model_b
        .shown()
        .filter(|_| app.compare && app.shown(TraceId::PredictedB));
    let reference = nearest_peak(rec_peaks, t, None)
        .or_else(|| a.and_then(|p| nearest_peak(&p.peaks, t, None)))
        .or_else(|| b.and_then(|p| nearest_peak(&p.peaks, t, None)))?;
    let on = Some(reference.on);
    let mut parts = Vec::new();
    if let Some(r) = nearest_peak(rec_peaks, reference.t_s, on) {
        parts.push(format!("rec {:.2}", r.amplitude_pa));
    }
    for (name, p) in [("A", a), ("B", b)] {
        if let Some(pk) = p.and_then(|p| nearest_peak(&p.peaks, reference.t_s, on)) {
            parts.push(format!("{name} {:.2}", pk.amplitude_pa));
        }
    }
    Some(format!(
        "peak {} {:.4} s: {} pA",
        if reference.on { '▲' } else { '▼' },
        reference.t_s,
        parts.join(" · ")
    ))
}

/// The status bar's rows for a terminal `width` wide: the cursor readouts (both scenes
/// when comparing) and the peak readout; the QC of the sweep with every reason; the
/// message, segment or stream statistics; the state of scene A and scene B; the note on
/// the prediction's baseline. Items are kept whole and wrap rather than being cut.
pub fn status_lines(app: &App, width: u16) -> Vec<Line<'static>> {
    let t = app.cursor_s;
    let mut items = vec![
        Item::text(format!("t {t:.4} s")),
        Item::text(format!("depth {}", fmt_value(depth_at_cursor(app), "µm"))),
    ];
    let voltage = app.sweep.response_is_voltage();
    let rec_value = app.response().and_then(|c| c.value_at(t));
    let filter = match app.filter.window_ms() {
        Some(_) => format!(" ({})", app.filter.label()),
        None => String::new(),
    };
    items.push(Item::text(if voltage {
        format!("V rec {}{filter}", fmt_value(rec_value, "mV"))
    } else {
        format!("I rec {}{filter}", fmt_value(rec_value, "pA"))
    }));
    let pred_a = app.model_a.shown().and_then(|p| predicted_at(app, p, t));
    let pred_a = pred_a.or_else(|| {
        app.source
            .stream_prediction()
            .and_then(|[m, _, _]| m.value_at(t))
            .map(|m| {
                let off = app.source.stream_baseline().map_or(0.0, |b| b.offset_pa());
                format!("{:.2} pA", m + off)
            })
    });
    if !voltage || pred_a.is_some() {
        let name = if app.compare { "I pred A" } else { "I pred" };
        items.push(Item::text(format!(
            "{name} {}",
            pred_a.unwrap_or_else(|| "—".into())
        )));
    }
    if app.compare {
        let pred_b = app
            .model_b
            .shown()
            .and_then(|p| predicted_at(app, p, t))
            .unwrap_or_else(|| "—".into());
        items.push(Item::text(format!("I pred B {pred_b}")));
    }
    if let Some(p) = peak_readout(app) {
        items.push(Item::text(p));
    }

    let mut qc_spans = Vec::new();
    match &app.sweep.qc {
        _ if app.sweep.current_clamp => {
            qc_spans.push(Span::raw(
                "QC: current clamp: the voltage-clamp criteria (holding at −60 mV, leak, Rs) do not apply",
            ));
        }
        Some(qc) => {
            qc_spans.push(Span::raw(format!(
                "QC: hold {} Rs {} ",
                fmt_value(qc.holding_pa, "pA"),
                qc.series_resistance_mohm
                    .map(|r| format!("{r:.0} MΩ"))
                    .unwrap_or_else(|| "—".into())
            )));
            if qc.pass {
                qc_spans.push(Span::raw("PASS").bold().green());
            } else {
                qc_spans.push(
                    Span::raw(format!("FAIL: {}", qc.reasons.join("; ")))
                        .bold()
                        .white()
                        .on_red(),
                );
            }
        }
        None => qc_spans.push(Span::raw("QC: —").dark_gray()),
    }
    items.push(Item::new(qc_spans).on_new_row());
    // A message (e.g. where a file was saved) is shown until the next key, before the
    // preview's segment line; the live statistics keep their place.
    if let Some(s) = app.source.stats_line() {
        items.push(Item::text(s));
    }
    if let Some(m) = &app.message {
        items.push(Item::new(vec![Span::raw(m.clone()).bold()]));
    }
    if let Some(s) = app.source.edit_status() {
        items.push(Item::text(s));
    }
    if app.source.stats_line().is_none() && app.source.edit_status().is_none() {
        items.push(Item::new(vec![
            Span::raw(format!(
                "view {:.3}–{:.3} s of {:.3} s",
                app.view_t0_s,
                app.view_t0_s + app.view_span_s,
                app.duration_s()
            ))
            .dark_gray(),
        ]));
    }
    // A scene's summary and its model state are two items: the state (a progress bar,
    // a provenance) goes whole to the next row rather than being broken.
    let mut slot_items = |name: &str, slot: &ModelSlot, new_row: bool| {
        let mut spans = slot_status(name, slot).into_iter();
        if let Some(summary) = spans.next() {
            let it = Item::new(vec![summary]);
            items.push(if new_row { it.on_new_row() } else { it });
        }
        let rest: Vec<Span<'static>> = spans.filter(|s| s.width() > 0).collect();
        if !rest.is_empty() {
            items.push(Item::new(rest));
        }
    };
    slot_items("A", &app.model_a, true);
    if app.compare {
        slot_items("B", &app.model_b, false);
    }
    let baseline = if app.source.stream_prediction().is_some() {
        Some(Baseline::describe(app.source.stream_baseline()))
    } else {
        app.model_a
            .shown()
            .map(|p| Baseline::describe(app.baseline(p)))
    };
    if let Some(b) = baseline {
        items.push(Item::new(vec![Span::raw(b).dark_gray()]));
    }
    pack(items, width as usize)
}
