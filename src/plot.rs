//! One plot helper for every picture the project draws: a title, axes with their units, a
//! legend, and colours that stay apart (the Okabe–Ito palette, readable by colour-blind
//! readers). Text is drawn with DejaVu Sans, embedded in the binary from
//! `assets/fonts/DejaVuSans.ttf` (its licence beside it), so plots need no system fonts.

use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use std::path::Path;
use std::sync::Once;

use crate::error::{Error, Result};

static FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

/// The font family the plots use.
pub const FAMILY: &str = "sans-serif";

/// Registers the embedded font (once per process).
pub fn init_font() -> Result<()> {
    let mut failed = false;
    REGISTER.call_once(|| {
        failed = register_font(FAMILY, FontStyle::Normal, FONT).is_err();
    });
    if failed {
        return Err(Error::invalid(
            "plot font",
            "the embedded DejaVu Sans did not load",
        ));
    }
    Ok(())
}

/// The palette (Okabe–Ito), in the order series take it.
pub const PALETTE: [RGBColor; 7] = [
    RGBColor(0, 114, 178),   // blue
    RGBColor(213, 94, 0),    // vermillion
    RGBColor(0, 158, 115),   // bluish green
    RGBColor(230, 159, 0),   // orange
    RGBColor(204, 121, 167), // reddish purple
    RGBColor(86, 180, 233),  // sky blue
    RGBColor(120, 120, 120), // grey
];

/// One named line of a chart.
#[derive(Clone, Debug)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
}

/// A chart's text: title and the axes' labels (with units).
#[derive(Clone, Debug)]
pub struct Labels<'a> {
    pub title: &'a str,
    pub x: &'a str,
    pub y: &'a str,
}

fn err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Io {
        path: path.into(),
        error: std::io::Error::other(e.to_string()),
    }
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-9 {
        return (lo - 0.5, hi + 0.5);
    }
    (lo, hi)
}

/// An axis label: whole numbers as whole numbers ("3500", "2", not "3500.0", "2.00"), so the
/// labels leave room for the axis' name; others with the decimals the axis' span needs.
fn axis_label(span: f64, v: f64) -> String {
    if (v - v.round()).abs() < 1e-9 * v.abs().max(1.0) {
        return format!("{v:.0}");
    }
    let decimals = if span >= 10.0 {
        0
    } else if span >= 1.0 {
        1
    } else {
        2
    };
    format!("{v:.decimals$}")
}

/// A line chart of `series` (each in its palette colour, named in the legend). `y_range`
/// fixes the y axis (e.g. 0–100 % for rates); otherwise it spans the data.
pub fn lines(
    path: &Path,
    labels: &Labels,
    series: &[Series],
    y_range: Option<(f64, f64)>,
    size: (u32, u32),
) -> Result<()> {
    init_font()?;
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(path, e))?;
    let (x0, x1) = range(series.iter().flat_map(|s| s.points.iter().map(|p| p.0)));
    let (y0, y1) =
        y_range.unwrap_or_else(|| range(series.iter().flat_map(|s| s.points.iter().map(|p| p.1))));
    let mut chart = ChartBuilder::on(&root)
        .caption(labels.title, (FAMILY, 22))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| err(path, e))?;
    let whole = |span: f64| move |v: &f64| axis_label(span, *v);
    let (x_fmt, y_fmt) = (whole(x1 - x0), whole(y1 - y0));
    chart
        .configure_mesh()
        .x_desc(labels.x)
        .y_desc(labels.y)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .label_style((FAMILY, 14))
        .axis_desc_style((FAMILY, 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| err(path, e))?;
    for (k, s) in series.iter().enumerate() {
        let c = PALETTE[k % PALETTE.len()];
        chart
            .draw_series(LineSeries::new(s.points.iter().copied(), c.stroke_width(2)))
            .map_err(|e| err(path, e))?
            .label(s.name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
    }
    if !series.is_empty() {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FAMILY, 14))
            .position(legend_corner(series, (x0, x1), (y0, y1), size))
            .draw()
            .map_err(|e| err(path, e))?;
    }
    root.present().map_err(|e| err(path, e))
}

/// The corner of the plot whose legend box would cover the fewest data points (upper left on
/// a tie), so the legend never hides the curves it names when a corner is free.
fn legend_corner(
    series: &[Series],
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    size: (u32, u32),
) -> SeriesLabelPosition {
    // The legend's box as fractions of the plot: its widest name at ≈ 7 px a character, one
    // 20 px row per series.
    let widest = series.iter().map(|s| s.name.len()).max().unwrap_or(0) as f64;
    let fx = ((widest * 7.0 + 40.0) / size.0 as f64).min(1.0);
    let fy = ((series.len() as f64 * 20.0 + 10.0) / size.1 as f64).min(1.0);
    let (w, h) = ((x1 - x0) * fx, (y1 - y0) * fy);
    let corners = [
        (SeriesLabelPosition::UpperLeft, x0, y1 - h),
        (SeriesLabelPosition::UpperRight, x1 - w, y1 - h),
        (SeriesLabelPosition::LowerLeft, x0, y0),
        (SeriesLabelPosition::LowerRight, x1 - w, y0),
    ];
    let covered = |bx: f64, by: f64| {
        series
            .iter()
            .flat_map(|s| &s.points)
            .filter(|p| p.0 >= bx && p.0 <= bx + w && p.1 >= by && p.1 <= by + h)
            .count()
    };
    corners
        .into_iter()
        .min_by_key(|&(_, bx, by)| covered(bx, by))
        .map(|(c, _, _)| c)
        .unwrap_or(SeriesLabelPosition::UpperLeft)
}

/// One group of a bar chart: its label on the x axis and one value per bar name.
#[derive(Clone, Debug)]
pub struct Group {
    pub label: String,
    pub values: Vec<f64>,
    /// An optional mark under the group (e.g. ✓ completed), drawn below its label.
    pub mark: Option<String>,
}

/// A grouped bar chart: for each group one bar per `bars` name (palette colours, legend).
pub fn grouped_bars(
    path: &Path,
    labels: &Labels,
    bars: &[&str],
    groups: &[Group],
    size: (u32, u32),
) -> Result<()> {
    init_font()?;
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(path, e))?;
    let nb = bars.len().max(1) as f64;
    let top = groups
        .iter()
        .flat_map(|g| g.values.iter().copied())
        .fold(1.0f64, f64::max)
        * 1.15;
    let n = groups.len().max(1) as f64;
    let mut chart = ChartBuilder::on(&root)
        .caption(labels.title, (FAMILY, 22))
        .margin(12)
        .x_label_area_size(56)
        .y_label_area_size(56)
        .build_cartesian_2d(-0.5..n - 0.5, 0.0..top)
        .map_err(|e| err(path, e))?;
    let names: Vec<String> = groups
        .iter()
        .map(|g| match &g.mark {
            Some(m) => format!("{} {m}", g.label),
            None => g.label.clone(),
        })
        .collect();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_desc(labels.x)
        .y_desc(labels.y)
        .x_labels(groups.len().clamp(1, 40))
        .x_label_formatter(&|x| {
            let k = x.round();
            if (x - k).abs() < 1e-6 && k >= 0.0 {
                names.get(k as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style((FAMILY, 13))
        .axis_desc_style((FAMILY, 16))
        .draw()
        .map_err(|e| err(path, e))?;
    for (b, name) in bars.iter().enumerate() {
        let c = PALETTE[b % PALETTE.len()];
        let w = 0.8 / nb;
        chart
            .draw_series(groups.iter().enumerate().map(|(k, g)| {
                let x = k as f64 - 0.4 + b as f64 * w;
                let v = g.values.get(b).copied().unwrap_or(0.0);
                Rectangle::new([(x, 0.0), (x + w * 0.92, v)], c.filled())
            }))
            .map_err(|e| err(path, e))?
            .label(name.to_string())
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 14, y + 6)], c.filled()));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FAMILY, 14))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| err(path, e))?;
    root.present().map_err(|e| err(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Dark pixels (text, axes) in rows `rows` of a PNG.
    fn dark_in(path: &Path, rows: std::ops::Range<u32>) -> usize {
        let img = image::open(path).unwrap().to_rgb8();
        rows.flat_map(|y| (0..img.width()).map(move |x| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y).0.iter().all(|c| *c < 100))
            .count()
    }

    #[test]
    fn charts_are_written_with_text() {
        init_font().unwrap();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("lines.png");
        let s = Series {
            name: "a rate".into(),
            points: (0..50)
                .map(|i| (i as f64, (i as f64 / 5.0).sin() * 40.0 + 50.0))
                .collect(),
        };
        lines(
            &p,
            &Labels {
                title: "A title",
                x: "actions",
                y: "rate, %",
            },
            &[s],
            Some((0.0, 100.0)),
            (600, 400),
        )
        .unwrap();
        // The title row holds glyphs (dark pixels) and the plot is not blank.
        assert!(dark_in(&p, 0..30) > 50, "no title text");
        let b = dir.path().join("bars.png");
        let groups = vec![
            Group {
                label: "#0".into(),
                values: vec![3.0, 1.0],
                mark: Some("done".into()),
            },
            Group {
                label: "#1".into(),
                values: vec![5.0, 0.0],
                mark: None,
            },
        ];
        grouped_bars(
            &b,
            &Labels {
                title: "Bars",
                x: "trial",
                y: "count",
            },
            &["x", "y"],
            &groups,
            (480, 320),
        )
        .unwrap();
        assert!(dark_in(&b, 0..30) > 30, "no title text");
        assert!(dark_in(&b, 280..320) > 30, "no axis label text");
    }

    #[test]
    fn axis_labels_print_whole_numbers_whole() {
        // Fig. 4's axis of 1…9 objects printed "1.00", "2.00".
        assert_eq!(axis_label(8.0, 2.0), "2");
        assert_eq!(axis_label(8.0, 2.5), "2.5");
        assert_eq!(axis_label(3500.0, 1500.0), "1500");
        assert_eq!(axis_label(0.5, 0.25), "0.25");
        assert_eq!(axis_label(0.5, 0.0), "0");
    }
}
