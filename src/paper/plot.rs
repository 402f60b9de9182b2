//! Figures with plotters (SVG and PNG, embedded DejaVu font): lines, point sets, logarithmic
//! axes, vertical markers.

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::error::Error;

pub(crate) fn register_font() {
    static DONE: std::sync::OnceLock<()> = std::sync::OnceLock::new();
    DONE.get_or_init(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            plotters::style::FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

/// One curve of a figure.
pub struct Curve {
    /// Legend label.
    pub label: String,
    /// x values.
    pub xs: Vec<f64>,
    /// y values.
    pub ys: Vec<f64>,
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// A tick label: integers without a decimal part ("1000", not "1000.0"), others with the
/// fewest decimals (up to four) that show them; beyond 1e5 or below 1e-3 in scientific
/// notation ("1e7").
fn tick_label(v: f64) -> String {
    if v != 0.0 && (v.abs() >= 1e5 || v.abs() < 1e-3) {
        // decades of a log axis and very large or small values: 1e7, 2.5e-4
        let s = format!("{v:.3e}");
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        let m = m.trim_end_matches('0').trim_end_matches('.');
        return format!("{m}e{e}");
    }
    if (v - v.round()).abs() <= 1e-9 * v.abs().max(1.0) {
        return format!("{:.0}", v.round());
    }
    for d in 1..=4 {
        let s = format!("{v:.d$}");
        if (s.parse::<f64>().unwrap_or(v) - v).abs() <= 1e-9 * v.abs().max(1.0) {
            return s;
        }
    }
    format!("{v:.4}")
}

/// Writes `<dir>/<stem>.svg` and `<dir>/<stem>.png`.
pub fn line_figure(
    dir: &Path,
    stem: &str,
    title: &str,
    x_label: &str,
    y_label: &str,
    curves: &[Curve],
) -> Result<Vec<PathBuf>, Error> {
    plot_figure(
        dir,
        stem,
        &Plot {
            title,
            x_label,
            y_label,
            lines: curves,
            points: &[],
            log_y: false,
            vertical: &[],
        },
    )
}

/// A figure of lines and point sets, optionally on a logarithmic y axis (for errors and bounds
/// that span decades).
pub struct Plot<'a> {
    /// Title.
    pub title: &'a str,
    /// x axis label (with the unit).
    pub x_label: &'a str,
    /// y axis label (with the unit).
    pub y_label: &'a str,
    /// Lines.
    pub lines: &'a [Curve],
    /// Point sets (markers, no line).
    pub points: &'a [Curve],
    /// Logarithmic y axis (non-positive values are left out).
    pub log_y: bool,
    /// Vertical markers: (x, label), drawn dashed in grey.
    pub vertical: &'a [(f64, String)],
}

fn draw_plot<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    plot: &Plot,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let all = || plot.lines.iter().chain(plot.points.iter());
    let keep = |y: f64| y.is_finite() && (!plot.log_y || y > 0.0);
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for c in all() {
        for (x, y) in c.xs.iter().zip(&c.ys) {
            if x.is_finite() && keep(*y) {
                x0 = x0.min(*x);
                x1 = x1.max(*x);
                y0 = y0.min(*y);
                y1 = y1.max(*y);
            }
        }
    }
    let title = plot.title;
    if !(x0.is_finite() && y0.is_finite()) {
        return Err(format!("{title}: no finite data to plot"));
    }
    let e = |e: &dyn std::fmt::Display| format!("{title}: {e}");
    root.fill(&WHITE).map_err(|x| e(&x))?;
    // room for the markers' labels at the ends; none without markers
    let xpad = if plot.vertical.is_empty() {
        0.0
    } else {
        0.02 * (x1 - x0).abs().max(1e-12)
    };
    let xr = (x0 - xpad)..(x1 + xpad).max(x0 - xpad + 1e-12);
    let mut builder = ChartBuilder::on(&root);
    builder
        .caption(title, ("sans-serif", 24))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(80);
    macro_rules! finish {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc(plot.x_label)
                .y_desc(plot.y_label)
                .label_style(("sans-serif", 15))
                // centred vertically: with the default top anchor the embedded font's '.' is
                // drawn at mid-height in the PNG ("0·2")
                .x_label_style(
                    TextStyle::from(("sans-serif", 15).into_font())
                        .pos(Pos::new(HPos::Center, VPos::Center)),
                )
                .x_label_formatter(&|x| tick_label(*x))
                .y_label_formatter(&|y| tick_label(*y))
                .draw()
                .map_err(|x| e(&x))?;
            let (ylo, yhi) = (chart.y_range().start, chart.y_range().end);
            for (x, label) in plot.vertical {
                let grey = RGBColor(120, 120, 120);
                chart
                    .draw_series(DashedLineSeries::new(
                        vec![(*x, ylo), (*x, yhi)],
                        6,
                        4,
                        ShapeStyle::from(&grey).stroke_width(1),
                    ))
                    .map_err(|x| e(&x))?;
                chart
                    .draw_series(std::iter::once(Text::new(
                        label.clone(),
                        (*x, yhi),
                        ("sans-serif", 14).into_font().color(&grey),
                    )))
                    .map_err(|x| e(&x))?;
            }
            for (k, c) in plot.lines.iter().enumerate() {
                let color = PALETTE[k % PALETTE.len()];
                chart
                    .draw_series(LineSeries::new(
                        c.xs.iter()
                            .zip(&c.ys)
                            .filter(|(x, y)| x.is_finite() && keep(**y))
                            .map(|(x, y)| (*x, *y)),
                        ShapeStyle::from(&color).stroke_width(2),
                    ))
                    .map_err(|x| e(&x))?
                    .label(c.label.clone())
                    .legend(move |(x, y)| {
                        PathElement::new(
                            vec![(x, y), (x + 20, y)],
                            ShapeStyle::from(&color).stroke_width(2),
                        )
                    });
            }
            for (k, c) in plot.points.iter().enumerate() {
                let color = PALETTE[(k + plot.lines.len()) % PALETTE.len()];
                let filled = k % 2 == 0;
                chart
                    .draw_series(
                        c.xs.iter()
                            .zip(&c.ys)
                            .filter(|(x, y)| x.is_finite() && keep(**y))
                            .map(move |(x, y)| {
                                let style = if filled {
                                    ShapeStyle::from(&color).filled()
                                } else {
                                    ShapeStyle::from(&color).stroke_width(2)
                                };
                                Circle::new((*x, *y), 4, style)
                            }),
                    )
                    .map_err(|x| e(&x))?
                    .label(c.label.clone())
                    .legend(move |(x, y)| {
                        Circle::new((x + 10, y), 4, ShapeStyle::from(&color).filled())
                    });
            }
            chart
                .configure_series_labels()
                .label_font(("sans-serif", 15))
                .border_style(BLACK)
                .background_style(WHITE.mix(0.85))
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(|x| e(&x))?;
        }};
    }
    if plot.log_y {
        let (a, b) = (y0 / 1.5, y1 * 3.0);
        finish!(builder
            .build_cartesian_2d(xr, (a..b).log_scale())
            .map_err(|x| e(&x))?);
    } else {
        let pad = 0.05 * (y1 - y0).abs().max(1e-12);
        finish!(builder
            .build_cartesian_2d(xr, (y0 - pad)..(y1 + pad))
            .map_err(|x| e(&x))?);
    }
    root.present().map_err(|x| e(&x))?;
    Ok(())
}

/// Writes `<dir>/<stem>.svg` and `<dir>/<stem>.png` of a [`Plot`].
pub fn plot_figure(dir: &Path, stem: &str, plot: &Plot) -> Result<Vec<PathBuf>, Error> {
    register_font();
    let svg = dir.join(format!("{stem}.svg"));
    let png = dir.join(format!("{stem}.png"));
    draw_plot(SVGBackend::new(&svg, (900, 540)).into_drawing_area(), plot).map_err(Error::Run)?;
    draw_plot(
        BitMapBackend::new(&png, (900, 540)).into_drawing_area(),
        plot,
    )
    .map_err(Error::Run)?;
    Ok(vec![svg, png])
}
