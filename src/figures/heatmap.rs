//! A heatmap panel: a grid of values with standard errors, coloured on a diverging scale
//! (blue negative, white zero, red positive, saturating at ± a limit) and written in each
//! cell; values not decided (within the given number of standard errors of zero) are
//! written in grey. Each cell has the decimals that show its error with one significant
//! digit (2 to 4).

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::plot::tick_label_fixed;

/// A grid of estimates to draw as a heatmap.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Heatmap {
    /// Row labels, top to bottom.
    pub rows: Vec<String>,
    /// Column labels, left to right.
    pub columns: Vec<String>,
    /// `cells[row][column]`: (value, standard error), `None` where undefined.
    pub cells: Vec<Vec<Option<(f64, f64)>>>,
    /// |value| at which the colour saturates (> 0).
    pub limit: f64,
    /// Standard errors from zero beyond which a value is decided (written in black).
    pub decided_se: f64,
}

/// Fill colour of `v` on the diverging scale saturating at ±`limit`.
pub fn cell_color(v: f64, limit: f64) -> RGBColor {
    let t = if limit > 0.0 && v.is_finite() {
        (v / limit).clamp(-1.0, 1.0)
    } else {
        0.0
    };
    let (r, g, b) = if t >= 0.0 {
        (214.0, 39.0, 40.0)
    } else {
        (31.0, 119.0, 180.0)
    };
    let a = t.abs() * 0.6;
    let mix = |c: f64| (255.0 + (c - 255.0) * a).round().clamp(0.0, 255.0) as u8;
    RGBColor(mix(r), mix(g), mix(b))
}

const LABEL_PX: f64 = 14.0;
const VALUE_PX: f64 = 14.0;
const SE_PX: f64 = 12.0;
const TITLE_PX: f64 = 18.0;

/// Draws `map` with `title` into `area`.
pub fn draw<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    map: &Heatmap,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let (w, h) = area.dim_in_pixel();
    let (w, h) = (w as i32, h as i32);
    let left = 150;
    let top = 36;
    let bottom = 56;
    let right = 10;
    let ncol = map.columns.len().max(1) as i32;
    let nrow = map.rows.len().max(1) as i32;
    let cw = ((w - left - right) / ncol).max(1);
    let ch = ((h - top - bottom) / nrow).max(1);
    let font = |px: f64, c: RGBColor| ("sans-serif", px).into_font().color(&c);
    let centred = |px: f64, c: RGBColor| font(px, c).pos(Pos::new(HPos::Center, VPos::Center));
    area.draw(&Text::new(
        title.to_string(),
        (w / 2, top / 2),
        centred(TITLE_PX, BLACK),
    ))
    .map_err(e)?;
    for (r, label) in map.rows.iter().enumerate() {
        let y = top + r as i32 * ch + ch / 2;
        area.draw(&Text::new(
            label.clone(),
            (8, y),
            font(LABEL_PX, BLACK).pos(Pos::new(HPos::Left, VPos::Center)),
        ))
        .map_err(e)?;
    }
    for (c, label) in map.columns.iter().enumerate() {
        let x = left + c as i32 * cw + cw / 2;
        area.draw(&Text::new(
            label.clone(),
            (x, top + nrow * ch + 14),
            centred(LABEL_PX, BLACK),
        ))
        .map_err(e)?;
    }
    for (r, row) in map.cells.iter().enumerate() {
        for (c, cell) in row.iter().enumerate() {
            let (x0, y0) = (left + c as i32 * cw, top + r as i32 * ch);
            let fill = cell.map_or(RGBColor(235, 235, 235), |(v, _)| cell_color(v, map.limit));
            area.draw(&Rectangle::new(
                [(x0, y0), (x0 + cw, y0 + ch)],
                fill.filled(),
            ))
            .map_err(e)?;
            area.draw(&Rectangle::new(
                [(x0, y0), (x0 + cw, y0 + ch)],
                RGBColor(255, 255, 255).stroke_width(1),
            ))
            .map_err(e)?;
            let (cx, cy) = (x0 + cw / 2, y0 + ch / 2);
            match cell {
                Some((v, se)) => {
                    let ink = if v.abs() > map.decided_se * se {
                        BLACK
                    } else {
                        RGBColor(120, 120, 120)
                    };
                    let digits = super::elasticity::digits_for(*se);
                    area.draw(&Text::new(
                        tick_label_fixed(*v, digits),
                        (cx, cy - 8),
                        centred(VALUE_PX, ink),
                    ))
                    .map_err(e)?;
                    area.draw(&Text::new(
                        format!("± {}", tick_label_fixed(*se, digits)),
                        (cx, cy + 9),
                        centred(SE_PX, ink),
                    ))
                    .map_err(e)?;
                }
                None => {
                    area.draw(&Text::new("—", (cx, cy), centred(VALUE_PX, BLACK)))
                        .map_err(e)?;
                }
            }
        }
    }
    // The colour key: the scale from −limit to +limit under the grid.
    let ky = top + nrow * ch + 32;
    let kx0 = left;
    let kw = (ncol * cw).max(1);
    let steps = 60;
    for k in 0..steps {
        let v = map.limit * (2.0 * (k as f64 + 0.5) / steps as f64 - 1.0);
        let xa = kx0 + kw * k / steps;
        let xb = kx0 + kw * (k + 1) / steps;
        area.draw(&Rectangle::new(
            [(xa, ky), (xb, ky + 8)],
            cell_color(v, map.limit).filled(),
        ))
        .map_err(e)?;
    }
    for (frac, v) in [(0.0, -map.limit), (0.5, 0.0), (1.0, map.limit)] {
        area.draw(&Text::new(
            tick_label_fixed(v, 1),
            (kx0 + (kw as f64 * frac) as i32, ky + 17),
            centred(SE_PX, BLACK),
        ))
        .map_err(e)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colours_diverge_and_saturate() {
        assert_eq!(cell_color(0.0, 2.0), RGBColor(255, 255, 255));
        let red = cell_color(5.0, 2.0);
        assert_eq!(red, cell_color(2.0, 2.0), "saturates at the limit");
        assert!(red.0 > red.2, "positive is red");
        let blue = cell_color(-2.0, 2.0);
        assert!(blue.2 > blue.0, "negative is blue");
        assert_eq!(cell_color(f64::NAN, 2.0), RGBColor(255, 255, 255));
    }

    #[test]
    fn renders_a_heatmap_panel() {
        let dir = tempfile::tempdir().unwrap();
        let p = super::super::Panel {
            title: "map".into(),
            heatmap: Some(Heatmap {
                rows: vec!["a".into(), "b".into()],
                columns: vec!["x".into(), "y".into(), "z".into()],
                cells: vec![
                    vec![Some((1.0, 0.1)), Some((-0.5, 0.4)), None],
                    vec![Some((0.001, 0.0001)), Some((3.0, 0.2)), Some((0.0, 0.0))],
                ],
                limit: 2.0,
                decided_se: 2.0,
            }),
            ..Default::default()
        };
        let files = super::super::plot::render(&[p], 1, &dir.path().join("h")).unwrap();
        let svg = std::fs::read_to_string(&files[1]).unwrap();
        // Values as written: true minus, three decimals for the small one, the dash for
        // the undefined cell.
        for text in ["1.00", "−0.50", "0.0010", "± 0.0001", "3.00", "—"] {
            assert!(svg.contains(text), "{text} missing");
        }
        assert!(!svg.contains("-0.50"));
    }
}
