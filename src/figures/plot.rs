//! Drawing: panels of line and point series, written as PNG and SVG with `plotters`.
//!
//! Text uses the embedded DejaVu Sans (`assets/fonts/`, registered once as "sans-serif"),
//! so no system font library is needed. Log axes are drawn by plotting log₁₀ of the data
//! (the axis label says so), which keeps one code path for every panel.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::FigureError;

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn register_font() {
    REGISTER.call_once(|| {
        // The embedded font is valid; a failure would only leave text undrawn.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mark {
    /// A solid line (the model).
    Line,
    /// A dashed line (analytic references and fits).
    Dashed,
    /// Filled circles.
    Points,
}

/// One curve of a panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend text (empty: not in the legend).
    pub label: String,
    /// Abscissae.
    pub x: Vec<f64>,
    /// Ordinates.
    pub y: Vec<f64>,
    /// Line, dashed line or points.
    pub mark: Mark,
    /// Index into the palette.
    pub color: usize,
}

impl Series {
    /// A series from paired samples.
    pub fn new(
        label: impl Into<String>,
        x: Vec<f64>,
        y: Vec<f64>,
        mark: Mark,
        color: usize,
    ) -> Series {
        Series {
            label: label.into(),
            x,
            y,
            mark,
            color,
        }
    }
}

/// One set of axes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Panel {
    /// Panel title (e.g. "C  force–indentation").
    pub title: String,
    /// Abscissa label, with unit.
    pub x_label: String,
    /// Ordinate label, with unit.
    pub y_label: String,
    /// The curves.
    pub series: Vec<Series>,
    /// Plot log₁₀ x.
    pub log_x: bool,
    /// Plot log₁₀ y.
    pub log_y: bool,
    /// Where the legend goes.
    pub legend: Legend,
}

/// Where a panel's legend goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Legend {
    /// Upper left (upper right on log y axes).
    #[default]
    Auto,
    /// Lower right, for curves that start at the top.
    LowerRight,
    /// Middle right, for curves that dip in the middle.
    MiddleRight,
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 0, 0),
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(140, 86, 75),
    RGBColor(23, 190, 207),
];

fn color(k: usize) -> RGBColor {
    PALETTE[k % PALETTE.len()]
}

/// The points of a series after the log transforms, finite ones only.
fn points(s: &Series, log_x: bool, log_y: bool) -> Vec<(f64, f64)> {
    s.x.iter()
        .zip(&s.y)
        .filter_map(|(&x, &y)| {
            let x = if log_x { x.log10() } else { x };
            let y = if log_y { y.log10() } else { y };
            (x.is_finite() && y.is_finite()).then_some((x, y))
        })
        .collect()
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = if hi > lo {
        0.05 * (hi - lo)
    } else {
        0.5 * lo.abs().max(1.0)
    };
    (lo - pad, hi + pad)
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel) -> Result<(), String> {
    let pts: Vec<Vec<(f64, f64)>> = p
        .series
        .iter()
        .map(|s| points(s, p.log_x, p.log_y))
        .collect();
    let (x0, x1) = range(pts.iter().flatten().map(|q| q.0));
    let (y0, y1) = range(pts.iter().flatten().map(|q| q.1));
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, ("sans-serif", 18))
        .margin(8)
        .x_label_area_size(38)
        .y_label_area_size(58)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e)?;
    let lx = if p.log_x {
        format!("log₁₀ {}", p.x_label)
    } else {
        p.x_label.clone()
    };
    let ly = if p.log_y {
        format!("log₁₀ {}", p.y_label)
    } else {
        p.y_label.clone()
    };
    chart
        .configure_mesh()
        .x_desc(lx)
        .y_desc(ly)
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(e)?;
    let mut any_label = false;
    for (s, q) in p.series.iter().zip(pts) {
        let c = color(s.color);
        let style = ShapeStyle::from(&c).stroke_width(2);
        let anno = match s.mark {
            // Segment by segment: a joined thick polyline draws miter spikes far off the
            // axes at sharp turns (narrow transients), separate segments have no joins.
            Mark::Line => chart
                .draw_series(
                    q.windows(2)
                        .map(|w| PathElement::new(vec![w[0], w[1]], style)),
                )
                .map_err(e)?,
            Mark::Dashed => chart
                .draw_series(DashedLineSeries::new(q, 6, 4, style))
                .map_err(e)?,
            Mark::Points => chart
                .draw_series(q.into_iter().map(|pt| Circle::new(pt, 3, c.filled())))
                .map_err(e)?,
        };
        if !s.label.is_empty() {
            any_label = true;
            let mark = s.mark;
            anno.label(s.label.clone())
                .legend(move |(x, y)| match mark {
                    Mark::Points => Circle::new((x + 8, y), 3, c.filled()).into_dyn(),
                    _ => PathElement::new(vec![(x, y), (x + 16, y)], style).into_dyn(),
                });
        }
    }
    if any_label {
        chart
            .configure_series_labels()
            .label_font(("sans-serif", 12))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(200, 200, 200))
            .position(if p.legend == Legend::LowerRight {
                SeriesLabelPosition::LowerRight
            } else if p.legend == Legend::MiddleRight {
                SeriesLabelPosition::MiddleRight
            } else if p.log_y {
                SeriesLabelPosition::UpperRight
            } else {
                SeriesLabelPosition::UpperLeft
            })
            .draw()
            .map_err(e)?;
    }
    Ok(())
}

fn draw_all<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    panels: &[Panel],
    cols: usize,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let cols = cols.max(1);
    let rows = panels.len().div_ceil(cols).max(1);
    let areas = root.split_evenly((rows, cols));
    for (area, p) in areas.iter().zip(panels) {
        draw_panel(area, p)?;
    }
    root.present().map_err(|e| e.to_string())
}

/// Size in pixels of a figure of `n` panels in `cols` columns.
fn size(n: usize, cols: usize) -> (u32, u32) {
    if n <= 1 {
        return (760, 500);
    }
    let cols = cols.clamp(1, n.max(1));
    let rows = n.div_ceil(cols).max(1);
    (440 * cols as u32, 340 * rows as u32)
}

/// Draws `panels` (row-major, `cols` per row) to `<stem>.png` and `<stem>.svg`; returns the
/// two paths.
pub fn render(panels: &[Panel], cols: usize, stem: &Path) -> Result<Vec<PathBuf>, FigureError> {
    register_font();
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    let dims = size(panels.len(), cols);
    let fail = |path: &Path, message: String| FigureError::Draw {
        path: path.display().to_string(),
        message,
    };
    draw_all(
        BitMapBackend::new(&png, dims).into_drawing_area(),
        panels,
        cols,
    )
    .map_err(|m| fail(&png, m))?;
    draw_all(
        SVGBackend::new(&svg, dims).into_drawing_area(),
        panels,
        cols,
    )
    .map_err(|m| fail(&svg, m))?;
    Ok(vec![png, svg])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_transform_drops_non_positive_values() {
        let s = Series::new(
            "a",
            vec![1.0, 10.0, 0.0],
            vec![100.0, -1.0, 1.0],
            Mark::Line,
            0,
        );
        assert_eq!(points(&s, true, true), vec![(0.0, 2.0)]);
    }

    #[test]
    fn renders_png_and_svg() {
        let dir = tempfile::tempdir().unwrap();
        let p = Panel {
            title: "t".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            series: vec![Series::new(
                "line",
                vec![0.0, 1.0],
                vec![0.0, 1.0],
                Mark::Dashed,
                1,
            )],
            ..Panel::default()
        };
        let files = render(&[p], 1, &dir.path().join("f")).unwrap();
        let png = std::fs::read(&files[0]).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        let svg = std::fs::read_to_string(&files[1]).unwrap();
        assert!(svg.contains("<svg") && svg.contains("line"));
    }
}
