//! Plots for the experiments, drawn with plotters into PNG and SVG.
//!
//! Text is rendered with `ab_glyph` from a bundled subset of DejaVu Sans
//! (`src/experiment/font/`, Bitstream Vera licence), so plotting needs no system
//! fontconfig or freetype and gives the same pixels on every machine.

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::{Result, TrainError};

static FONT: &[u8] = include_bytes!("experiment/font/DejaVuSans-subset.ttf");
static REGISTER: Once = Once::new();

fn register() {
    REGISTER.call_once(|| {
        // The bundled font is valid; should it ever not be, text is simply not drawn.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// One line of a line chart: `(x, mean, lo, hi)` per point; the band `lo..hi` is shaded.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Legend label.
    pub name: String,
    /// Points in increasing `x`.
    pub points: Vec<(f64, f64, f64, f64)>,
}

/// A line chart with confidence bands.
#[derive(Clone, Debug, PartialEq)]
pub struct LineChart {
    /// Title.
    pub title: String,
    /// X-axis label.
    pub x_label: String,
    /// Y-axis label.
    pub y_label: String,
    /// Logarithmic x axis.
    pub log_x: bool,
    /// Y range; `None` fits the data.
    pub y_range: Option<(f64, f64)>,
    /// The lines.
    pub series: Vec<Series>,
}

/// One panel of a histogram figure.
#[derive(Clone, Debug, PartialEq)]
pub struct HistPanel {
    /// Panel title.
    pub title: String,
    /// `bins + 1` edges.
    pub edges: Vec<f64>,
    /// Count per bin.
    pub counts: Vec<u64>,
}

fn err<E: std::fmt::Debug>(path: &Path) -> impl Fn(E) -> TrainError + '_ {
    move |e| TrainError::Config(format!("plotting {}: {e:?}", path.display()))
}

macro_rules! render {
    ($stem:expr, $size:expr, $f:ident, $($arg:expr),*) => {{
        register();
        let png = $stem.with_extension("png");
        let svg = $stem.with_extension("svg");
        {
            let root = BitMapBackend::new(&png, $size).into_drawing_area();
            $f(&root, $($arg),*).map_err(err(&png))?;
            root.present().map_err(err(&png))?;
        }
        {
            let root = SVGBackend::new(&svg, $size).into_drawing_area();
            $f(&root, $($arg),*).map_err(err(&svg))?;
            root.present().map_err(err(&svg))?;
        }
        Ok(())
    }};
}

fn color(i: usize) -> RGBColor {
    const C: [RGBColor; 10] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(255, 127, 14),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    C[i % C.len()]
}

fn nice_range(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        return (lo - 1.0, hi + 1.0);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

fn draw_lines<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    c: &LineChart,
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let tx = |x: f64| if c.log_x { x.max(1e-12).log10() } else { x };
    let xs: Vec<f64> = c
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| tx(p.0)))
        .collect();
    let (x0, x1) = xs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    let (x0, x1) = if c.log_x {
        (x0 - 0.08, x1 + 0.08)
    } else {
        nice_range(x0, x1)
    };
    let (y0, y1) = c.y_range.unwrap_or_else(|| {
        let (a, b) = c
            .series
            .iter()
            .flat_map(|s| s.points.iter().flat_map(|p| [p.2, p.3, p.1]))
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            });
        nice_range(a, b)
    });
    let mut chart = ChartBuilder::on(root)
        .caption(&c.title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    let fmt_x = |v: &f64| {
        if c.log_x {
            let x = 10f64.powf(*v);
            if x >= 100.0 {
                format!("{:.0}", x)
            } else if x >= 1.0 {
                format!("{:.3}", x)
                    .trim_end_matches('0')
                    .trim_end_matches('.')
                    .to_string()
            } else {
                format!("{:.2}", x)
            }
        } else {
            let s = format!("{:.2}", v);
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        }
    };
    let span = y1 - y0;
    let fmt_y = move |v: &f64| {
        if span >= 50.0 {
            format!("{:.0}", v)
        } else if span >= 5.0 {
            format!("{:.1}", v)
        } else {
            format!("{:.2}", v)
        }
    };
    chart
        .configure_mesh()
        .x_desc(c.x_label.as_str())
        .y_desc(c.y_label.as_str())
        .x_label_formatter(&fmt_x)
        .y_label_formatter(&fmt_y)
        .x_labels(if c.log_x {
            (x1 - x0).round() as usize + 1
        } else {
            10
        })
        .light_line_style(RGBColor(235, 235, 235))
        .label_style(("sans-serif", 14))
        .draw()?;
    for (i, s) in c.series.iter().enumerate() {
        let col = color(i);
        let band: Vec<(f64, f64)> = s
            .points
            .iter()
            .map(|p| (tx(p.0), p.3.min(y1).max(y0)))
            .chain(
                s.points
                    .iter()
                    .rev()
                    .map(|p| (tx(p.0), p.2.min(y1).max(y0))),
            )
            .collect();
        if s.points.iter().any(|p| p.3 > p.2) {
            chart.draw_series(std::iter::once(Polygon::new(band, col.mix(0.18).filled())))?;
        }
        let line: Vec<(f64, f64)> = s.points.iter().map(|p| (tx(p.0), p.1)).collect();
        chart
            .draw_series(LineSeries::new(line.clone(), col.stroke_width(2)))?
            .label(s.name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
        chart.draw_series(
            line.iter()
                .map(|&(x, y)| Circle::new((x, y), 3, col.filled())),
        )?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .label_font(("sans-serif", 14))
        .draw()?;
    Ok(())
}

fn draw_hists<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    panels: &[HistPanel],
    x_label: &str,
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let areas = root.split_evenly((1, panels.len().max(1)));
    for (i, (p, area)) in panels.iter().zip(areas.iter()).enumerate() {
        let total: u64 = p.counts.iter().sum::<u64>().max(1);
        let frac: Vec<f64> = p.counts.iter().map(|&c| c as f64 / total as f64).collect();
        let ymax = frac.iter().copied().fold(0.0, f64::max).max(1e-3) * 1.08;
        let (lo, hi) = (p.edges[0], p.edges[p.edges.len() - 1]);
        let mut chart = ChartBuilder::on(area)
            .caption(&p.title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(lo..hi, 0.0..ymax)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc("fraction of steps")
            .light_line_style(RGBColor(235, 235, 235))
            .label_style(("sans-serif", 13))
            .y_label_formatter(&|v| format!("{:.2}", v))
            .x_label_formatter(&|v| format!("{:.0}", v))
            .draw()?;
        let col = color(i);
        chart.draw_series(frac.iter().enumerate().map(|(b, &f)| {
            Rectangle::new(
                [(p.edges[b], 0.0), (p.edges[b + 1], f)],
                col.mix(0.75).filled(),
            )
        }))?;
    }
    Ok(())
}

/// Draws `chart` to `stem.png` and `stem.svg`.
pub fn line_chart(stem: &Path, chart: &LineChart) -> Result<()> {
    render!(stem, (900, 560), draw_lines, chart)
}

/// Draws side-by-side histograms (fractions of all steps) to `stem.png` and `stem.svg`.
pub fn histograms(stem: &Path, panels: &[HistPanel], x_label: &str) -> Result<()> {
    let w = 460 * panels.len().max(1) as u32;
    render!(stem, (w, 420), draw_hists, panels, x_label)
}
