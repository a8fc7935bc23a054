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
    /// Open circles (bounds: values known only to lie above or below the point).
    OpenPoints,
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
    /// A heatmap drawn instead of the axes and series (`None`: a line panel).
    pub heatmap: Option<super::heatmap::Heatmap>,
}

/// Where a panel's legend goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Legend {
    /// Below the axes, off the data (the default: a legend inside the axes hides data
    /// wherever the curves happen to run).
    #[default]
    Auto,
    /// Inside the axes, upper left.
    UpperLeft,
    /// Inside the axes, upper right.
    UpperRight,
    /// Inside the axes, lower right, for curves that start at the top.
    LowerRight,
    /// Inside the axes, middle right, for curves that dip in the middle.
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

/// Rows of the legend drawn below a panel's axes (two entries a row).
fn legend_rows(p: &Panel) -> usize {
    let n = p.series.iter().filter(|s| !s.label.is_empty()).count();
    if p.legend == Legend::Auto {
        n.div_ceil(2)
    } else {
        0
    }
}

/// Text sizes, pixels. All even: plotters places each glyph at `(size / 2 + top) as i32`,
/// which for an odd size truncates digits (whose top lies above the midline) and points
/// (below it) in opposite directions, so a decimal point floats one pixel above the
/// baseline and reads as "·".
const TITLE_PX: f64 = 18.0;
const AXIS_PX: f64 = 14.0;
const TICK_PX: f64 = 14.0;
const LEGEND_PX: f64 = 12.0;

/// Height of one legend row below the axes, pixels.
const LEGEND_ROW_PX: u32 = 16;

/// A tick label: the shortest decimal form with `digits` decimals at most, never "-0".
pub fn tick_label(v: f64, digits: usize) -> String {
    let s = format!("{v:.digits$}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    };
    if s == "-0" {
        "0".into()
    } else {
        s.replace('-', "−")
    }
}

/// `v` with exactly `digits` decimals and a true minus sign, never "−0.00".
pub fn tick_label_fixed(v: f64, digits: usize) -> String {
    let s = format!("{v:.digits$}");
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        s.trim_start_matches('-').to_string()
    } else {
        s.replace('-', "−")
    }
}

/// Decimals that resolve ticks spaced about `(hi − lo)/10` apart.
fn tick_digits(lo: f64, hi: f64) -> usize {
    let step = ((hi - lo).abs() / 10.0).max(1e-12);
    (-step.log10().floor()).clamp(0.0, 6.0) as usize
}

fn draw_legend_below<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let (w, _) = area.dim_in_pixel();
    let col_w = (w as i32 - 70) / 2;
    let font = ("sans-serif", LEGEND_PX).into_font().color(&BLACK);
    for (k, s) in p.series.iter().filter(|s| !s.label.is_empty()).enumerate() {
        let x = 62 + (k % 2) as i32 * col_w;
        let y = (k / 2) as i32 * LEGEND_ROW_PX as i32 + 8;
        let c = color(s.color);
        let style = ShapeStyle::from(&c).stroke_width(2);
        match s.mark {
            Mark::Points => area
                .draw(&Circle::new((x + 8, y), 3, c.filled()))
                .map_err(e)?,
            Mark::OpenPoints => area.draw(&Circle::new((x + 8, y), 3, style)).map_err(e)?,
            Mark::Dashed => {
                area.draw(&PathElement::new(vec![(x, y), (x + 6, y)], style))
                    .map_err(e)?;
                area.draw(&PathElement::new(vec![(x + 10, y), (x + 16, y)], style))
                    .map_err(e)?
            }
            Mark::Line => area
                .draw(&PathElement::new(vec![(x, y), (x + 16, y)], style))
                .map_err(e)?,
        }
        area.draw(&Text::new(s.label.clone(), (x + 22, y - 6), font.clone()))
            .map_err(e)?;
    }
    Ok(())
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel) -> Result<(), String> {
    if let Some(map) = &p.heatmap {
        return super::heatmap::draw(area, &p.title, map);
    }
    let rows = legend_rows(p) as u32;
    if rows > 0 {
        let (_, h) = area.dim_in_pixel();
        let (top, bottom) = area.split_vertically(h.saturating_sub(rows * LEGEND_ROW_PX + 4));
        draw_axes(&top, p)?;
        return draw_legend_below(&bottom, p);
    }
    draw_axes(area, p)
}

fn draw_axes<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel) -> Result<(), String> {
    let pts: Vec<Vec<(f64, f64)>> = p
        .series
        .iter()
        .map(|s| points(s, p.log_x, p.log_y))
        .collect();
    let (x0, x1) = range(pts.iter().flatten().map(|q| q.0));
    let (y0, y1) = range(pts.iter().flatten().map(|q| q.1));
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, ("sans-serif", TITLE_PX))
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
    let (xd, yd) = (tick_digits(x0, x1), tick_digits(y0, y1));
    let fx = move |v: &f64| tick_label(*v, xd);
    let fy = move |v: &f64| tick_label(*v, yd);
    chart
        .configure_mesh()
        .x_desc(lx)
        .y_desc(ly)
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .label_style(("sans-serif", TICK_PX))
        .axis_desc_style(("sans-serif", AXIS_PX))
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
            Mark::OpenPoints => chart
                .draw_series(q.into_iter().map(|pt| Circle::new(pt, 4, style)))
                .map_err(e)?,
        };
        if !s.label.is_empty() && p.legend != Legend::Auto {
            any_label = true;
            let mark = s.mark;
            anno.label(s.label.clone())
                .legend(move |(x, y)| match mark {
                    Mark::Points => Circle::new((x + 8, y), 3, c.filled()).into_dyn(),
                    Mark::OpenPoints => Circle::new((x + 8, y), 3, style).into_dyn(),
                    _ => PathElement::new(vec![(x, y), (x + 16, y)], style).into_dyn(),
                });
        }
    }
    if any_label {
        chart
            .configure_series_labels()
            .label_font(("sans-serif", LEGEND_PX))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(200, 200, 200))
            .position(match p.legend {
                Legend::LowerRight => SeriesLabelPosition::LowerRight,
                Legend::MiddleRight => SeriesLabelPosition::MiddleRight,
                Legend::UpperRight => SeriesLabelPosition::UpperRight,
                Legend::UpperLeft | Legend::Auto => SeriesLabelPosition::UpperLeft,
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

    /// The lowest dark pixel row of `text` drawn at a fixed position, `size` px.
    fn lowest_row(text: &str, size: f64) -> Option<u32> {
        register_font();
        let (w, h) = (40u32, 40u32);
        let mut buf = vec![255u8; (w * h * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            let font = ("sans-serif", size).into_font().color(&BLACK);
            root.draw(&Text::new(text.to_string(), (5, 5), font))
                .unwrap();
            root.present().unwrap();
        }
        (0..h)
            .rev()
            .find(|&y| (0..w).any(|x| buf[((y * w + x) * 3) as usize] < 160))
    }

    #[test]
    fn decimal_points_sit_on_the_digits_baseline() {
        for size in [TITLE_PX, AXIS_PX, TICK_PX, LEGEND_PX] {
            let (dot, one) = (lowest_row(".", size), lowest_row("1", size));
            assert!(
                dot.is_some() && dot == one,
                "{size} px: '.' ends on row {dot:?}, '1' on {one:?}"
            );
        }
        // The odd size plotters mis-places (why every size above is even).
        assert_ne!(lowest_row(".", 13.0), lowest_row("1", 13.0));
    }

    #[test]
    fn tick_labels_are_short_and_never_negative_zero() {
        assert_eq!(tick_label(-0.0001, 1), "0");
        assert_eq!(tick_label(1.50, 2), "1.5");
        assert_eq!(tick_label(100.0, 0), "100");
        assert_eq!(tick_label(-2.5, 1), "−2.5");
        assert_eq!(tick_digits(0.0, 10.0), 0);
        assert_eq!(tick_digits(0.0, 0.5), 2);
        assert_eq!(tick_label_fixed(-0.001, 2), "0.00");
        assert_eq!(tick_label_fixed(-1.5, 2), "−1.50");
    }
}
