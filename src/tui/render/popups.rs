//! The popups drawn over the panels: the scene editor, the save and yes/no prompts, help.

use super::*;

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

pub(super) fn draw_editor(app: &App, frame: &mut Frame) {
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

pub(super) fn draw_prompt(app: &App, frame: &mut Frame) {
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

/// The help overlay: the keys of the view on screen (and of the scene editor and the
/// help), scrolled by ↑↓ / PgUp PgDn when the terminal is shorter than the list.
pub(super) fn draw_help(app: &App, frame: &mut Frame) {
    let view = app.source.kind();
    let mut lines = vec![Line::from(format!(" Keys of the {} view", view.name())).bold()];
    let row = |(k, h): (&str, String)| Line::from(format!("  {k:<11} {h}"));
    lines.extend(help_rows_in(Context::Main, view).into_iter().map(row));
    lines.push(Line::from(""));
    lines.push(Line::from(" Scene editor (e)").bold());
    lines.extend(help_rows_in(Context::Editor, view).into_iter().map(row));
    lines.push(Line::from(""));
    lines.push(Line::from(" In this help").bold());
    lines.extend(help_rows_in(Context::Help, view).into_iter().map(row));
    let full = frame.area();
    let widest = lines.iter().map(|l| l.width()).max().unwrap_or(0) as u16;
    let area = centered(full, widest + 3, lines.len() as u16 + 2);
    let visible = area.height.saturating_sub(2);
    let max_scroll = (lines.len() as u16).saturating_sub(visible);
    app.help_max_scroll.set(max_scroll);
    let scroll = app.help_scroll.min(max_scroll);
    let mut block = Block::bordered()
        .title(" Help (Esc to close) ")
        .style(Style::new());
    if max_scroll > 0 {
        block = block.title_bottom(
            Line::from(format!(
                " ↑↓ PgUp PgDn scroll · lines {}–{} of {} ",
                scroll + 1,
                scroll + visible,
                lines.len()
            ))
            .right_aligned(),
        );
    }
    frame.render_widget(Clear, area);
    frame.render_widget(Paragraph::new(lines).scroll((scroll, 0)).block(block), area);
}
