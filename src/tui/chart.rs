//! A decimated time-series chart: min/max per column drawn in braille dots.
//!
//! The chart never sees samples. Its input is a [`ChartSnapshot`] already reduced to one
//! (min, max) extent per braille sub-column (two per cell), which
//! [`crate::tui::pyramid::MinMaxPyramid::columns`] computes in microseconds, so a frame costs
//! O(cells) whatever the length of the trace. A column is drawn as a vertical run of dots
//! from its min to its max; neighbouring columns share their boundary sample, so steps and
//! spikes stay connected and a one-sample spike is never lost to decimation.
//!
//! Layers, bottom to top: the ±SD band (cell background), the series in order (later ones
//! win a shared cell's colour), the cursor column (background), and markers (on/off peaks).

use ratatui::buffer::Buffer;
use ratatui::layout::Rect;
use ratatui::style::{Color, Style, Stylize};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Widget};

/// Width of the y-axis labels left of the plot, cells.
pub const Y_LABEL_WIDTH: u16 = 8;

/// One series, decimated to an extent per braille sub-column (`2 ×` plot width).
#[derive(Debug, Clone, PartialEq)]
pub struct SeriesSnapshot {
    /// Legend text.
    pub label: String,
    /// Colour of its dots and legend.
    pub color: Color,
    /// (min, max) per sub-column; `None` where the series has no sample.
    pub cols: Vec<Option<(f64, f64)>>,
}

/// A shaded band (mean ± SD), one extent per cell column.
#[derive(Debug, Clone, PartialEq)]
pub struct BandSnapshot {
    /// Legend text.
    pub label: String,
    /// Background colour of the shaded cells.
    pub color: Color,
    /// (low, high) per cell column.
    pub cols: Vec<Option<(f64, f64)>>,
}

/// A symbol drawn over the plot at a cell column and value (e.g. a measured peak).
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    /// Cell column inside the plot.
    pub col: u16,
    /// Value on the y axis.
    pub value: f64,
    /// Symbol (▲ on-peak, ▼ off-peak, ...).
    pub symbol: char,
    /// Colour of the symbol.
    pub color: Color,
}

/// Everything one chart draws, already decimated for its plot width.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ChartSnapshot {
    /// Title, shown in the top border with the legend.
    pub title: String,
    /// Text in the bottom border (the x range).
    pub x_label: String,
    /// Lower end of the y axis.
    pub y_min: f64,
    /// Upper end of the y axis.
    pub y_max: f64,
    /// The series, drawn in order.
    pub series: Vec<SeriesSnapshot>,
    /// Optional band under the series.
    pub band: Option<BandSnapshot>,
    /// Markers over the series.
    pub markers: Vec<Marker>,
    /// Cell column of the cursor, if it is in view.
    pub cursor_col: Option<u16>,
    /// A note drawn in the middle when there is nothing to show (e.g. "no model").
    pub note: Option<String>,
}

/// The plot area of a chart drawn in `area`: inside the border, right of the y labels.
pub fn plot_area(area: Rect) -> Rect {
    let inner = Block::bordered().inner(area);
    let dx = Y_LABEL_WIDTH.min(inner.width);
    Rect {
        x: inner.x + dx,
        y: inner.y,
        width: inner.width - dx,
        height: inner.height,
    }
}

/// A y range covering every extent, padded by 5 % (±1 around a flat trace).
pub fn auto_range<'a>(extents: impl IntoIterator<Item = &'a Option<(f64, f64)>>) -> (f64, f64) {
    let (lo, hi) = extents
        .into_iter()
        .flatten()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &(a, b)| {
            (lo.min(a), hi.max(b))
        });
    if !(lo.is_finite() && hi.is_finite()) {
        return (-1.0, 1.0);
    }
    if hi - lo < 1e-9 * (1.0 + lo.abs()) {
        return (lo - 1.0, hi + 1.0);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// A tick label in at most `Y_LABEL_WIDTH - 1` characters.
pub fn tick(v: f64) -> String {
    let a = v.abs();
    let s = if a >= 1e4 {
        format!("{v:.1e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    };
    if s == "-0.00" { "0.00".into() } else { s }
}

/// `text` cut into rows of at most `width` characters at spaces (a longer word is cut).
pub fn wrap_words(text: &str, width: usize) -> Vec<String> {
    let width = width.max(1);
    let mut rows: Vec<String> = Vec::new();
    let mut row = String::new();
    for word in text.split(' ').filter(|w| !w.is_empty()) {
        let mut word: Vec<char> = word.chars().collect();
        loop {
            let len = row.chars().count();
            let sep = usize::from(len > 0);
            if len + sep + word.len() <= width {
                if sep == 1 {
                    row.push(' ');
                }
                row.extend(word.iter());
                break;
            }
            if len > 0 {
                rows.push(std::mem::take(&mut row));
                continue;
            }
            // A word longer than a row: cut it.
            let rest = word.split_off(width);
            rows.push(word.into_iter().collect());
            word = rest;
        }
    }
    if !row.is_empty() || rows.is_empty() {
        rows.push(row);
    }
    rows
}

/// Braille dot bit for sub-column `sx` (0–1) and sub-row `sy` (0–3) of a cell.
const fn dot(sx: usize, sy: usize) -> u8 {
    match (sx, sy) {
        (0, 0) => 0x01,
        (0, 1) => 0x02,
        (0, 2) => 0x04,
        (0, _) => 0x40,
        (_, 0) => 0x08,
        (_, 1) => 0x10,
        (_, 2) => 0x20,
        _ => 0x80,
    }
}

impl ChartSnapshot {
    /// Sub-row (0 = top) of value `v` in a plot of `rows` sub-rows, clamped.
    fn sub_row(&self, v: f64, rows: usize) -> usize {
        let span = self.y_max - self.y_min;
        let f = if span > 0.0 {
            (self.y_max - v) / span
        } else {
            0.5
        };
        let r = (f * (rows as f64 - 1.0)).round();
        r.clamp(0.0, rows as f64 - 1.0) as usize
    }

    fn legend(&self) -> Line<'_> {
        let mut spans = vec![Span::raw(format!(" {} ", self.title)).bold()];
        for s in self.series.iter().filter(|s| !s.label.is_empty()) {
            spans.push(Span::styled("━ ", Style::new().fg(s.color)));
            spans.push(Span::raw(format!("{} ", s.label)));
        }
        if let Some(b) = &self.band {
            spans.push(Span::styled("░ ", Style::new().fg(b.color)));
            spans.push(Span::raw(format!("{} ", b.label)));
        }
        Line::from(spans)
    }
}

impl Widget for &ChartSnapshot {
    fn render(self, area: Rect, buf: &mut Buffer) {
        if area.width < 3 || area.height < 3 {
            return;
        }
        let mut block = Block::bordered().title(self.legend());
        if !self.x_label.is_empty() {
            block = block.title_bottom(Line::from(format!(" {} ", self.x_label)).right_aligned());
        }
        block.render(area, buf);
        let plot = plot_area(area);
        if plot.width == 0 || plot.height == 0 {
            return;
        }
        let inner = Block::bordered().inner(area);
        // y labels: top, middle, bottom.
        let label_w = (plot.x - inner.x) as usize;
        if label_w > 1 {
            let mid = 0.5 * (self.y_min + self.y_max);
            let mut rows = vec![(plot.y, self.y_max)];
            if plot.height >= 3 {
                rows.push((plot.y + plot.height / 2, mid));
            }
            if plot.height >= 2 {
                rows.push((plot.y + plot.height - 1, self.y_min));
            }
            for (y, v) in rows {
                let t = tick(v);
                let t: String = format!("{t:>w$}", w = label_w - 1);
                buf.set_stringn(inner.x, y, t, label_w - 1, Style::new().dark_gray());
            }
        }
        let (w, h) = (plot.width as usize, plot.height as usize);
        let rows = 4 * h;
        // Band: cell backgrounds.
        if let Some(band) = &self.band {
            for (cx, ext) in band.cols.iter().enumerate().take(w) {
                let Some((lo, hi)) = *ext else { continue };
                let (top, bot) = (self.sub_row(hi, rows) / 4, self.sub_row(lo, rows) / 4);
                for cy in top..=bot {
                    if let Some(cell) = buf.cell_mut((plot.x + cx as u16, plot.y + cy as u16)) {
                        cell.set_bg(band.color);
                    }
                }
            }
        }
        // Series: braille dots, one layer per series.
        let mut bits = vec![0u8; w * h];
        let mut color: Vec<Option<Color>> = vec![None; w * h];
        for s in &self.series {
            for (sc, ext) in s.cols.iter().enumerate().take(2 * w) {
                let Some((lo, hi)) = *ext else { continue };
                let (top, bot) = (self.sub_row(hi, rows), self.sub_row(lo, rows));
                let (cx, sx) = (sc / 2, sc % 2);
                for r in top..=bot {
                    let i = (r / 4) * w + cx;
                    bits[i] |= dot(sx, r % 4);
                    color[i] = Some(s.color);
                }
            }
        }
        for cy in 0..h {
            for cx in 0..w {
                let i = cy * w + cx;
                if bits[i] == 0 {
                    continue;
                }
                let ch = char::from_u32(0x2800 + bits[i] as u32).unwrap_or('⣿');
                if let Some(cell) = buf.cell_mut((plot.x + cx as u16, plot.y + cy as u16)) {
                    cell.set_char(ch);
                    if let Some(c) = color[i] {
                        cell.set_fg(c);
                    }
                }
            }
        }
        // Cursor column.
        if let Some(col) = self.cursor_col.filter(|c| (*c as usize) < w) {
            for cy in 0..h {
                if let Some(cell) = buf.cell_mut((plot.x + col, plot.y + cy as u16)) {
                    if cell.symbol() == " " {
                        cell.set_char('│');
                        cell.set_fg(Color::DarkGray);
                    } else {
                        cell.set_bg(Color::DarkGray);
                    }
                }
            }
        }
        for m in &self.markers {
            if (m.col as usize) < w && m.value.is_finite() {
                let cy = (self.sub_row(m.value, rows) / 4) as u16;
                if let Some(cell) = buf.cell_mut((plot.x + m.col, plot.y + cy)) {
                    cell.set_char(m.symbol);
                    cell.set_fg(m.color);
                }
            }
        }
        if let Some(note) = &self.note {
            // Word-wrapped to the plot's width, centred, as many rows as the plot has.
            let rows = wrap_words(note, w);
            let n_rows = rows.len().min(h);
            let y0 = plot.y + (plot.height - n_rows as u16) / 2;
            for (k, row) in rows.iter().take(n_rows).enumerate() {
                let n = row.chars().count().min(w) as u16;
                let x = plot.x + (plot.width - n) / 2;
                buf.set_stringn(x, y0 + k as u16, row, w, Style::new().yellow());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn snapshot(cols: Vec<Option<(f64, f64)>>) -> ChartSnapshot {
        ChartSnapshot {
            title: "T".into(),
            x_label: "x".into(),
            y_min: 0.0,
            y_max: 1.0,
            series: vec![SeriesSnapshot {
                label: "s".into(),
                color: Color::Cyan,
                cols,
            }],
            ..Default::default()
        }
    }

    fn plot_text(buf: &Buffer, area: Rect) -> Vec<String> {
        let p = plot_area(area);
        (p.y..p.y + p.height)
            .map(|y| {
                (p.x..p.x + p.width)
                    .map(|x| buf[(x, y)].symbol().to_string())
                    .collect()
            })
            .collect()
    }

    #[test]
    fn step_draws_low_then_vertical_then_high() {
        // Plot 2 cells × 2 rows → 4 sub-columns × 8 sub-rows.
        let area = Rect::new(0, 0, Y_LABEL_WIDTH + 4, 4);
        let snap = snapshot(vec![
            Some((0.0, 0.0)),
            Some((0.0, 1.0)),
            Some((1.0, 1.0)),
            Some((1.0, 1.0)),
        ]);
        let mut buf = Buffer::empty(area);
        (&snap).render(area, &mut buf);
        // Top row: sub-col 1 top dots (rows 0–3) + sub-col 2,3 top dot (row 0).
        // ⢸ = right column all four dots (0x08|0x10|0x20|0x80); ⠉ = both top dots.
        // Bottom row: sub-col 0 bottom dot (0x40) + sub-col 1 all four (⣸); empty right cell.
        assert_eq!(plot_text(&buf, area), vec!["⢸⠉", "⣸ "]);
        let label: String = (0..Y_LABEL_WIDTH)
            .map(|x| buf[(x, 1)].symbol().to_string())
            .collect();
        assert!(label.contains("1.00"), "{label:?}");
    }

    #[test]
    fn one_sample_spike_survives() {
        let area = Rect::new(0, 0, Y_LABEL_WIDTH + 3, 5);
        let snap = snapshot(vec![Some((0.0, 0.0)), Some((0.0, 1.0)), None, None]);
        let mut buf = Buffer::empty(area);
        (&snap).render(area, &mut buf);
        let text = plot_text(&buf, area);
        assert!(text[0].starts_with('⢸'), "{text:?}");
    }

    #[test]
    fn tiny_areas_do_not_panic() {
        let snap = snapshot(vec![Some((0.0, 1.0)); 10]);
        for (w, h) in [(0, 0), (1, 1), (2, 2), (3, 3), (9, 3), (10, 4)] {
            let area = Rect::new(0, 0, w, h);
            let mut buf = Buffer::empty(area);
            (&snap).render(area, &mut buf);
        }
    }

    #[test]
    fn notes_wrap_at_spaces() {
        assert_eq!(wrap_words("ab cd ef", 5), vec!["ab cd", "ef"]);
        assert_eq!(wrap_words("abcdefg", 3), vec!["abc", "def", "g"]);
        assert_eq!(wrap_words("", 3), vec![""]);
    }

    #[test]
    fn auto_range_pads_and_handles_flat_and_empty() {
        assert_eq!(auto_range(&[Some((0.0, 10.0))]), (-0.5, 10.5));
        assert_eq!(auto_range(&[Some((2.0, 2.0))]), (1.0, 3.0));
        assert_eq!(auto_range(&[None]), (-1.0, 1.0));
    }
}
