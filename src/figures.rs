//! Figures for papers: scatter plots of `sweep` (SVG and PNG), and the
//! error maps and render sheets of `simulate --report` (PNG), drawn with
//! plotters. Text needs a TrueType font: `BTF_FONT`, else the usual
//! system fonts (DejaVu Sans, Liberation Sans, Arial) or `fc-match`'s
//! sans-serif; without one the figures are skipped with a warning (the
//! numbers are still written).

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{anyhow, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

/// Whether a font for the figures' text is registered (found once).
pub fn font_available() -> bool {
    static FOUND: OnceLock<Option<PathBuf>> = OnceLock::new();
    FOUND
        .get_or_init(|| {
            let found = font_candidates().into_iter().find(|p| {
                let Ok(bytes) = std::fs::read(p) else { return false };
                // Registered for the process's lifetime: plotters keeps a 'static reference.
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
            });
            match &found {
                Some(p) => tracing::info!(font = %p.display(), "font for figures"),
                None => tracing::warn!(
                    "no TrueType font found for the figures' text (set BTF_FONT=<file.ttf>); figures are skipped"
                ),
            }
            found
        })
        .is_some()
}

fn font_candidates() -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = std::env::var_os("BTF_FONT").map(PathBuf::from).into_iter().collect();
    for p in [
        "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
        "/usr/share/fonts/TTF/DejaVuSans.ttf",
        "/usr/share/fonts/dejavu/DejaVuSans.ttf",
        "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
        "/Library/Fonts/Arial.ttf",
        "/System/Library/Fonts/Supplemental/Arial.ttf",
        "C:\\Windows\\Fonts\\arial.ttf",
    ] {
        out.push(PathBuf::from(p));
    }
    if let Ok(o) = std::process::Command::new("fc-match")
        .args(["-f", "%{file}", "sans-serif:fontformat=TrueType"])
        .output()
    {
        if o.status.success() && !o.stdout.is_empty() {
            out.push(PathBuf::from(String::from_utf8_lossy(&o.stdout).into_owned()));
        }
    }
    out
}

fn err(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow!("drawing a figure: {e}")
}

/// One point of a scatter plot: its group (one colour and marker per
/// group), its line (one dash pattern per line kind) and coordinates.
pub struct Point<'a> {
    /// The group, e.g. the strategy: colour and marker.
    pub group: &'a str,
    /// The line kind, e.g. the interpolation: dash pattern.
    pub line: &'a str,
    /// Abscissa.
    pub x: f64,
    /// Ordinate.
    pub y: f64,
}

/// Axis titles (with units) and the figure's title.
pub struct Labels<'a> {
    /// Figure title.
    pub title: &'a str,
    /// Abscissa title, with its unit.
    pub x: &'a str,
    /// Ordinate title, with its unit.
    pub y: &'a str,
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),   // blue
    RGBColor(213, 94, 0),    // vermillion
    RGBColor(0, 158, 115),   // bluish green
    RGBColor(204, 121, 167), // reddish purple
    RGBColor(230, 159, 0),   // orange
    RGBColor(86, 180, 233),  // sky blue
    RGBColor(120, 120, 120), // grey
    RGBColor(0, 0, 0),       // black
];

/// A scatter plot with a line through each (group, line) series, written
/// as `<stem>.svg` and `<stem>.png`; the abscissa is logarithmic when
/// its values span more than a decade. The legend sits right of the plot.
pub fn scatter(stem: &Path, points: &[Point<'_>], labels: &Labels<'_>) -> Result<()> {
    if points.is_empty() || !font_available() {
        return Ok(());
    }
    let size = (1000u32, 600u32);
    {
        let svg = stem.with_extension("svg");
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        draw_scatter(&root, points, labels)?;
        root.present().map_err(err)?;
    }
    bitmap_png(&stem.with_extension("png"), size, |root| {
        draw_scatter(root, points, labels)
    })
}

/// Draws on a white `size` bitmap and writes it as an 8-bit PNG.
fn bitmap_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<()>,
) -> Result<()> {
    let mut buf = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        draw(&root)?;
        root.present().map_err(err)?;
    }
    btfeval::metrics::Rgb8Image {
        width: size.0 as usize,
        height: size.1 as usize,
        data: buf,
    }
    .write_png(path)
}

fn ordered<'a>(items: impl Iterator<Item = &'a str>) -> Vec<&'a str> {
    let mut out: Vec<&str> = Vec::new();
    for i in items {
        if !out.contains(&i) {
            out.push(i);
        }
    }
    out
}

fn draw_scatter<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    points: &[Point<'_>],
    labels: &Labels<'_>,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err)?;
    let (plot_area, legend_area) = root.split_horizontally(root.dim_in_pixel().0 - 230);
    let xs: Vec<f64> = points.iter().map(|p| p.x).collect();
    let (x0, x1) = xs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
    let log = x0 > 0.0 && x1 / x0 > 10.0;
    // A log axis is drawn as log10 on a linear axis, labelled 10^k.
    let tx = |x: f64| if log { x.log10() } else { x };
    let (y0, y1) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.y), b.max(p.y)));
    let (a0, a1) = (tx(x0), tx(x1));
    let (px, py) = ((a1 - a0).abs().max(1e-9) * 0.06, (y1 - y0).abs().max(1e-9) * 0.08);
    let x_title = if log {
        format!("{} (log scale)", labels.x)
    } else {
        labels.x.to_string()
    };
    let mut chart = ChartBuilder::on(&plot_area)
        .caption(labels.title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d((a0 - px)..(a1 + px), (y0 - py)..(y1 + py))
        .map_err(err)?;
    let x_fmt = move |v: &f64| {
        if log {
            let x = 10f64.powf(*v);
            if x >= 1e4 {
                format!("{x:.1e}")
            } else {
                format!("{x:.3}")
            }
        } else {
            format!("{v}")
        }
    };
    chart
        .configure_mesh()
        .x_desc(x_title)
        .y_desc(labels.y)
        .axis_desc_style(("sans-serif", 16))
        .label_style(("sans-serif", 13))
        .x_label_formatter(&x_fmt)
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    let groups = ordered(points.iter().map(|p| p.group));
    let lines = ordered(points.iter().map(|p| p.line));
    for (gi, g) in groups.iter().enumerate() {
        let color = PALETTE[gi % PALETTE.len()];
        for (li, l) in lines.iter().enumerate() {
            let mut series: Vec<(f64, f64)> = points
                .iter()
                .filter(|p| p.group == *g && p.line == *l)
                .map(|p| (tx(p.x), p.y))
                .collect();
            series.sort_by(|a, b| a.0.total_cmp(&b.0));
            draw_line(&mut chart, &series, color, li)?;
            for &pt in &series {
                chart
                    .draw_series(std::iter::once(EmptyElement::at(pt) + marker_shape(gi, color)))
                    .map_err(err)?;
            }
        }
    }
    // The legend, outside the data: groups (colour and marker), then line kinds.
    let text = ("sans-serif", 14).into_font();
    let mut y = 40;
    legend_area
        .draw(&Text::new("strategy", (10, y), text.clone().style(FontStyle::Bold)))
        .map_err(err)?;
    for (gi, g) in groups.iter().enumerate() {
        y += 22;
        let color = PALETTE[gi % PALETTE.len()];
        legend_area
            .draw(&PathElement::new(vec![(10, y + 7), (40, y + 7)], color.stroke_width(2)))
            .map_err(err)?;
        legend_area
            .draw(&(EmptyElement::at((25, y + 7)) + marker_shape(gi, color)))
            .map_err(err)?;
        legend_area
            .draw(&Text::new(g.to_string(), (48, y), text.clone()))
            .map_err(err)?;
    }
    y += 36;
    legend_area
        .draw(&Text::new(
            "interpolation",
            (10, y),
            text.clone().style(FontStyle::Bold),
        ))
        .map_err(err)?;
    for (li, l) in lines.iter().enumerate() {
        y += 22;
        for (s, e) in dash_segments(10, 40, li) {
            legend_area
                .draw(&PathElement::new(vec![(s, y + 7), (e, y + 7)], BLACK.stroke_width(2)))
                .map_err(err)?;
        }
        legend_area
            .draw(&Text::new(l.to_string(), (48, y), text.clone()))
            .map_err(err)?;
    }
    Ok(())
}

/// Dash patterns by line kind: solid, dashed, dotted, long-dashed.
fn dash_pattern(kind: usize) -> Option<(i32, i32)> {
    [None, Some((8, 5)), Some((2, 4)), Some((14, 6))][kind % 4]
}

fn dash_segments(x0: i32, x1: i32, kind: usize) -> Vec<(i32, i32)> {
    match dash_pattern(kind) {
        None => vec![(x0, x1)],
        Some((on, off)) => (x0..x1)
            .step_by((on + off) as usize)
            .map(|s| (s, (s + on).min(x1)))
            .collect(),
    }
}

fn draw_line<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    series: &[(f64, f64)],
    color: RGBColor,
    kind: usize,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let style = color.stroke_width(2);
    match dash_pattern(kind) {
        None => chart
            .draw_series(LineSeries::new(series.iter().copied(), style))
            .map(|_| ())
            .map_err(err),
        Some((on, off)) => chart
            .draw_series(DashedLineSeries::new(series.iter().copied(), on, off, style))
            .map(|_| ())
            .map_err(err),
    }
}

/// Markers by group: circle, triangle, square, cross, diamond (filled),
/// in pixel offsets around the point.
fn marker_shape(group: usize, color: RGBColor) -> Polygon<(i32, i32)> {
    let r = 5;
    let pts: Vec<(i32, i32)> = match group % 5 {
        0 => (0..16)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 16.0;
                ((r as f64 * a.cos()).round() as i32, (r as f64 * a.sin()).round() as i32)
            })
            .collect(),
        1 => vec![(0, -r - 1), (r + 1, r), (-r - 1, r)],
        2 => vec![(-r, -r), (r, -r), (r, r), (-r, r)],
        3 => vec![
            (-r, -r + 2),
            (-r + 2, -r),
            (0, -2),
            (r - 2, -r),
            (r, -r + 2),
            (2, 0),
            (r, r - 2),
            (r - 2, r),
            (0, 2),
            (-r + 2, r),
            (-r, r - 2),
            (-2, 0),
        ],
        _ => vec![(0, -r - 1), (r + 1, 0), (0, r + 1), (-r - 1, 0)],
    };
    Polygon::new(pts, color.filled())
}

/// Viridis (matplotlib's perceptually uniform map), 9 anchors.
const VIRIDIS: [(u8, u8, u8); 9] = [
    (68, 1, 84),
    (71, 44, 122),
    (59, 81, 139),
    (44, 113, 142),
    (33, 144, 141),
    (39, 173, 129),
    (92, 200, 99),
    (170, 220, 50),
    (253, 231, 37),
];

/// The colour of `t` ∈ [0, 1] on the viridis map.
pub fn viridis(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0) * (VIRIDIS.len() - 1) as f64;
    let i = (t.floor() as usize).min(VIRIDIS.len() - 2);
    let f = t - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    let mix = |x: u8, y: u8| (x as f64 + f * (y as f64 - x as f64)).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// A scalar field to show as a colour-mapped image.
pub struct Field<'a> {
    /// Panel title.
    pub title: String,
    /// Width in cells.
    pub width: usize,
    /// Height in cells.
    pub height: usize,
    /// Row-major values.
    pub values: &'a [f64],
}

/// Colour-mapped fields side by side with one shared colour bar (viridis,
/// 0 … the 99.5th percentile of the values, so a few outliers do not
/// flatten the rest; larger values take the top colour and the bar's top
/// label says ≥), axis titles under and beside the panels, as a PNG.
/// `unit` labels the colour bar.
pub fn error_maps(path: &Path, title: &str, fields: &[Field<'_>], unit: &str, axes: (&str, &str)) -> Result<()> {
    if fields.is_empty() || !font_available() {
        return Ok(());
    }
    let cell = fields
        .iter()
        .map(|f| 240usize.div_ceil(f.width.max(f.height).max(1)))
        .min()
        .unwrap_or(1) as i32;
    let panel_w = fields.iter().map(|f| f.width).max().unwrap_or(1) as i32 * cell;
    let panel_h = fields.iter().map(|f| f.height).max().unwrap_or(1) as i32 * cell;
    let (left, top, gap, bar_w) = (50, 60, 40, 130);
    let width =
        (left + fields.len() as i32 * (panel_w + gap) + bar_w).max(2 * left + 11 * title.chars().count() as i32);
    let height = top + panel_h + 60;
    let mut all: Vec<f64> = fields
        .iter()
        .flat_map(|f| f.values.iter().copied())
        .filter(|v| v.is_finite())
        .collect();
    all.sort_by(f64::total_cmp);
    let largest = all.last().copied().unwrap_or(0.0);
    let vmax = all
        .get(((all.len() as f64 * 0.995) as usize).min(all.len().saturating_sub(1)))
        .copied()
        .unwrap_or(0.0)
        .max(1e-12);
    let clipped = largest > vmax * (1.0 + 1e-9);
    bitmap_png(path, (width as u32, height as u32), |root| {
        let font = ("sans-serif", 14).into_font();
        root.draw(&Text::new(
            title.to_string(),
            (left, 12),
            ("sans-serif", 20).into_font(),
        ))
        .map_err(err)?;
        for (k, f) in fields.iter().enumerate() {
            let x0 = left + k as i32 * (panel_w + gap);
            root.draw(&Text::new(f.title.clone(), (x0, top - 22), font.clone()))
                .map_err(err)?;
            for y in 0..f.height {
                for x in 0..f.width {
                    let c = viridis(f.values[y * f.width + x] / vmax);
                    let (px, py) = (x0 + x as i32 * cell, top + y as i32 * cell);
                    root.draw(&Rectangle::new([(px, py), (px + cell, py + cell)], c.filled()))
                        .map_err(err)?;
                }
            }
            root.draw(&Rectangle::new(
                [
                    (x0 - 1, top - 1),
                    (x0 + f.width as i32 * cell, top + f.height as i32 * cell),
                ],
                BLACK.stroke_width(1),
            ))
            .map_err(err)?;
            root.draw(&Text::new(axes.0.to_string(), (x0, top + panel_h + 8), font.clone()))
                .map_err(err)?;
        }
        // The vertical axis title, once, left of the first panel.
        root.draw(&Text::new(
            axes.1.to_string(),
            (12, top + panel_h),
            font.clone().transform(FontTransform::Rotate270),
        ))
        .map_err(err)?;
        // The colour bar: 0 at the bottom, vmax at the top, five ticks.
        let bx = left + fields.len() as i32 * (panel_w + gap) + 10;
        for i in 0..panel_h {
            let c = viridis(1.0 - i as f64 / (panel_h - 1).max(1) as f64);
            root.draw(&Rectangle::new([(bx, top + i), (bx + 18, top + i + 1)], c.filled()))
                .map_err(err)?;
        }
        root.draw(&Rectangle::new(
            [(bx, top), (bx + 18, top + panel_h)],
            BLACK.stroke_width(1),
        ))
        .map_err(err)?;
        for t in 0..=4 {
            let v = vmax * t as f64 / 4.0;
            let y = top + panel_h - (panel_h as f64 * t as f64 / 4.0) as i32;
            root.draw(&PathElement::new(vec![(bx + 18, y), (bx + 23, y)], BLACK))
                .map_err(err)?;
            let label = match (t, clipped) {
                (4, true) => format!("≥ {}", format_tick(v)),
                _ => format_tick(v),
            };
            root.draw(&Text::new(label, (bx + 26, y - 7), font.clone()))
                .map_err(err)?;
        }
        root.draw(&Text::new(unit.to_string(), (bx, top - 22), font.clone()))
            .map_err(err)?;
        Ok(())
    })
}

fn format_tick(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if !(1e-2..1e3).contains(&v.abs()) {
        format!("{v:.1e}")
    } else {
        format!("{v:.3}")
    }
}

/// A sheet of images in a grid with column titles and a label per row
/// (e.g. truth / reconstruction / difference per light), as a PNG.
pub fn image_sheet(
    path: &Path,
    title: &str,
    columns: &[&str],
    rows: &[(String, Vec<&btfeval::metrics::Rgb8Image>)],
) -> Result<()> {
    if rows.is_empty() || !font_available() {
        return Ok(());
    }
    let (iw, ih) = rows
        .iter()
        .flat_map(|(_, r)| r.iter())
        .fold((1, 1), |(w, h), i| (w.max(i.width), h.max(i.height)));
    let scale = (256 / iw.max(ih)).max(1) as i32;
    let (cw, ch) = (iw as i32 * scale, ih as i32 * scale);
    let (left, top, gap, label_h) = (20, 70, 12, 24);
    let width = left + columns.len() as i32 * (cw + gap) + 10;
    let height = top + rows.len() as i32 * (ch + label_h + gap) + 10;
    bitmap_png(path, (width as u32, height as u32), |root| {
        let font = ("sans-serif", 15).into_font();
        root.draw(&Text::new(
            title.to_string(),
            (left, 12),
            ("sans-serif", 20).into_font(),
        ))
        .map_err(err)?;
        for (c, name) in columns.iter().enumerate() {
            root.draw(&Text::new(
                name.to_string(),
                (left + c as i32 * (cw + gap), top - 24),
                font.clone().style(FontStyle::Bold),
            ))
            .map_err(err)?;
        }
        for (r, (label, images)) in rows.iter().enumerate() {
            let y0 = top + r as i32 * (ch + label_h + gap);
            root.draw(&Text::new(label.clone(), (left, y0), font.clone()))
                .map_err(err)?;
            for (c, img) in images.iter().enumerate() {
                let x0 = left + c as i32 * (cw + gap);
                for y in 0..img.height {
                    for x in 0..img.width {
                        let p = &img.data[(y * img.width + x) * 3..][..3];
                        let (px, py) = (x0 + x as i32 * scale, y0 + label_h + y as i32 * scale);
                        root.draw(&Rectangle::new(
                            [(px, py), (px + scale, py + scale)],
                            RGBColor(p[0], p[1], p[2]).filled(),
                        ))
                        .map_err(err)?;
                    }
                }
            }
        }
        Ok(())
    })
}
