//! Plots for reviewers (plotters, PNG): the paper-style figures of the
//! virtual-steer study and of drives.

use plotters::prelude::*;
use std::path::Path;

/// A plotting failure, naming the output file: `cannot draw plot: ...` or
/// `cannot write: <the OS reason>`.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct PlotError {
    pub path: String,
    pub message: String,
}

fn err(path: &Path, e: impl std::fmt::Display) -> PlotError {
    PlotError {
        path: path.display().to_string(),
        message: format!("cannot draw plot: {e}"),
    }
}

/// DejaVu Sans, shipped with the project (assets/fonts, its licence beside
/// it): plots look the same on every machine, and the binary needs no
/// fontconfig at run time (the head unit has none).
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

fn register_font() -> Result<(), String> {
    static REGISTERED: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, FONT)
                .map_err(|_| "the bundled font does not load".to_owned())
        })
        .clone()
}

/// One series of a panel. A non-finite point is a gap: the line stops
/// before it and starts again after it, so a missing input is never drawn
/// as a straight line across the time it was missing.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub color: RGBColor,
    pub points: Vec<(f64, f64)>,
    /// Dashed (for limits and references).
    pub dashed: bool,
}

/// Intervals of x shaded over the panel's whole height (faults, warning
/// levels), with the legend's label.
#[derive(Debug, Clone)]
pub struct Shade {
    pub label: String,
    pub color: RGBColor,
    pub intervals: Vec<(f64, f64)>,
}

/// One panel of a figure.
#[derive(Debug, Clone)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Drawn under the series, in order.
    pub shading: Vec<Shade>,
    /// Equal axis scales (for trajectories): one metre is as many pixels
    /// on the x axis as on the y axis.
    pub equal_aspect: bool,
}

/// The runs of consecutive `flags` set, as x intervals: each from the x of
/// its first point to the x of the first point after it (its own x at the
/// end), so that a run spans the cycles it covers.
pub fn runs(xs: &[f64], flags: &[bool]) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, (&x, &flag)) in xs.iter().zip(flags).enumerate() {
        match (flag, start) {
            (true, None) => start = Some(x),
            (false, Some(from)) => {
                out.push((from, x));
                start = None;
            }
            _ => {}
        }
        if i + 1 == xs.len().min(flags.len())
            && let Some(from) = start
        {
            out.push((from, x));
        }
    }
    out
}

/// The range an axis shows for data from `lo` to `hi`: 5 % of the span
/// added each side, and at least one unit each side of a constant series
/// (a constant input gets ticks that differ, not ten ticks reading
/// "-20.00178").
pub fn axis_range(lo: f64, hi: f64) -> (f64, f64) {
    let span = hi - lo;
    let magnitude = lo.abs().max(hi.abs());
    // NaN spans too: nothing better to show than one unit about the middle.
    if span.is_nan() || span <= 1e-9 * magnitude.max(1.0) {
        let mid = (lo + hi) / 2.0;
        return (mid - 1.0, mid + 1.0);
    }
    (lo - 0.05 * span, hi + 0.05 * span)
}

/// A tick label for `value` on an axis showing `span` units: as many
/// decimals as a tenth of the span needs (at most 6), and never "-0.0".
pub fn tick_label(value: f64, span: f64) -> String {
    let step = (span.abs() / 10.0).max(1e-6);
    let decimals = (-step.log10()).ceil().clamp(0.0, 6.0) as usize;
    let text = format!("{value:.decimals$}");
    if text.starts_with('-') && text[1..].bytes().all(|b| b == b'0' || b == b'.') {
        text[1..].to_owned()
    } else {
        text
    }
}

fn bounds(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    let mut x = (f64::INFINITY, f64::NEG_INFINITY);
    let mut y = (f64::INFINITY, f64::NEG_INFINITY);
    for s in &panel.series {
        for &(px, py) in &s.points {
            if px.is_finite() && py.is_finite() {
                x = (x.0.min(px), x.1.max(px));
                y = (y.0.min(py), y.1.max(py));
            }
        }
    }
    for shade in &panel.shading {
        for &(from, to) in &shade.intervals {
            if from.is_finite() && to.is_finite() {
                x = (x.0.min(from), x.1.max(to));
            }
        }
    }
    if !x.0.is_finite() {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    if !y.0.is_finite() {
        y = (0.0, 0.0);
    }
    (axis_range(x.0, x.1), axis_range(y.0, y.1))
}

/// Draws panels in a grid of `columns` into a PNG of `width` x `height`,
/// written whole or not at all ([`crate::files::write_atomically`]: a full
/// disk leaves no truncated PNG behind).
pub fn figure(
    path: &Path,
    width: u32,
    height: u32,
    columns: usize,
    panels: &[Panel],
) -> Result<(), PlotError> {
    register_font().map_err(|e| err(path, e))?;
    let mut rgb = vec![0u8; width as usize * height as usize * 3];
    let axes = draw(&mut rgb, path, width, height, columns, panels)?;
    let axes = serde_json::to_string(&axes).map_err(|e| err(path, e))?;
    let bytes = crate::sink::png::encode_rgb8_with_text(width, height, &rgb, &[(AXES_KEY, &axes)])
        .map_err(|e| err(path, e))?;
    crate::files::write_atomically(path, &bytes).map_err(|e| PlotError {
        path: path.display().to_string(),
        message: format!("cannot write: {}", e.source),
    })
}

/// An axis range, (from, to).
type Range = (f64, f64);

/// The PNG text chunk (iTXt) in which [`figure`] records every panel's
/// axes as drawn: a JSON array of [`Axes`], so that a reader of the plot
/// (a test, a script) can see its ranges and tick labels without reading
/// pixels.
pub const AXES_KEY: &str = "Axes";

/// One panel's axes as drawn: its title, the ranges and the tick labels
/// plotters drew on each axis, in the order drawn.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Axes {
    pub panel: String,
    pub x_range: Range,
    pub y_range: Range,
    pub x_ticks: Vec<String>,
    pub y_ticks: Vec<String>,
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

fn draw(
    rgb: &mut [u8],
    path: &Path,
    width: u32,
    height: u32,
    columns: usize,
    panels: &[Panel],
) -> Result<Vec<Axes>, PlotError> {
    let root = BitMapBackend::with_buffer(rgb, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(path, e))?;
    let rows = panels.len().div_ceil(columns.max(1));
    let areas = root.split_evenly((rows, columns.max(1)));
    // One legend width for all: panels above each other share their x axis.
    let mut legend_w = 0;
    for panel in panels {
        legend_w = legend_w.max(legend_width(&root, path, panel)?);
    }
    let mut axes = Vec::with_capacity(panels.len());
    for (panel, area) in panels.iter().zip(areas.iter()) {
        axes.push(draw_panel(area, path, panel, legend_w)?);
    }
    root.present().map_err(|e| err(path, e))?;
    Ok(axes)
}

const LEGEND_FONT: u32 = 13;
const LEGEND_ROW_PX: i32 = 18;
const LEGEND_SAMPLE_PX: i32 = 20;

/// Legend entries: a line or a filled box, and the label.
enum Key<'a> {
    Line(&'a Series),
    Box(&'a Shade),
}

fn keys(panel: &Panel) -> Vec<Key<'_>> {
    let mut keys: Vec<Key<'_>> = panel.series.iter().map(Key::Line).collect();
    keys.extend(
        panel
            .shading
            .iter()
            .filter(|s| !s.intervals.is_empty())
            .map(Key::Box),
    );
    keys
}

fn legend_font() -> FontDesc<'static> {
    ("sans-serif", LEGEND_FONT).into_font()
}

/// The width of the panel's legend column: the longest label and its key.
fn legend_width(area: &Area<'_>, path: &Path, panel: &Panel) -> Result<u32, PlotError> {
    let keys = keys(panel);
    if keys.is_empty() {
        return Ok(0);
    }
    let style = TextStyle::from(legend_font());
    let mut text_w = 0;
    for key in &keys {
        let label = match key {
            Key::Line(s) => &s.label,
            Key::Box(s) => &s.label,
        };
        let (w, _) = area
            .estimate_text_size(label, &style)
            .map_err(|e| err(path, e))?;
        text_w = text_w.max(w);
    }
    Ok(text_w + LEGEND_SAMPLE_PX as u32 + 24)
}

/// The panel: its title, then the chart, and the legend in a column of
/// its own on the right (`legend_w` pixels), where it covers no data.
/// Returns the axes as drawn.
fn draw_panel(
    area: &Area<'_>,
    path: &Path,
    panel: &Panel,
    legend_w: u32,
) -> Result<Axes, PlotError> {
    let area = area
        .titled(&panel.title, ("sans-serif", 18))
        .map_err(|e| err(path, e))?;
    let keys = keys(panel);
    let font = legend_font();
    let (w, _) = area.dim_in_pixel();
    let (chart_area, legend_area) = area.split_horizontally(w.saturating_sub(legend_w));
    let (x_range, y_range) = ranges(&chart_area, path, panel)?;
    let mut chart = chart_builder(&chart_area)
        .build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)
        .map_err(|e| err(path, e))?;
    let x_span = x_range.1 - x_range.0;
    let y_span = y_range.1 - y_range.0;
    // The labels as plotters asks for them: what the image shows.
    let x_ticks = std::cell::RefCell::new(Vec::new());
    let y_ticks = std::cell::RefCell::new(Vec::new());
    let x_fmt = |v: &f64| record(&x_ticks, tick_label(*v, x_span));
    let y_fmt = |v: &f64| record(&y_ticks, tick_label(*v, y_span));
    chart
        .configure_mesh()
        .x_desc(&panel.x_label)
        .y_desc(&panel.y_label)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| err(path, e))?;
    for shade in &panel.shading {
        chart
            .draw_series(
                shade
                    .intervals
                    .iter()
                    .filter(|(a, b)| a.is_finite() && b.is_finite())
                    .map(|&(a, b)| {
                        Rectangle::new([(a, y_range.0), (b, y_range.1)], shade.color.filled())
                    }),
            )
            .map_err(|e| err(path, e))?;
    }
    let (px, py) = chart.plotting_area().get_pixel_range();
    let px_size = (
        x_span / f64::from((px.end - px.start).max(1)),
        y_span / f64::from((py.end - py.start).max(1)),
    );
    for s in &panel.series {
        let style = ShapeStyle::from(&s.color).stroke_width(2);
        for segment in segments(&s.points) {
            if s.dashed {
                chart.draw_series(DashedLineSeries::new(segment.iter().copied(), 6, 4, style))
            } else if panel.equal_aspect {
                // Paths in the plane: smooth, and without the vertical steps
                // of a time series that trip plotters' thick lines.
                chart.draw_series(LineSeries::new(segment.iter().copied(), style))
            } else {
                chart.draw_series(thick_line(segment, px_size, s.color))
            }
            .map_err(|e| err(path, e))?;
        }
    }
    draw_legend(&legend_area, path, &keys, &font)?;
    Ok(Axes {
        panel: panel.title.clone(),
        x_range,
        y_range,
        x_ticks: x_ticks.into_inner(),
        y_ticks: y_ticks.into_inner(),
    })
}

/// Keeps `label` in `seen` (once: plotters may format a tick more than
/// once) and returns it.
fn record(seen: &std::cell::RefCell<Vec<String>>, label: String) -> String {
    let mut seen = seen.borrow_mut();
    if !seen.contains(&label) {
        seen.push(label.clone());
    }
    label
}

fn chart_builder<'a, 'b>(area: &'a Area<'b>) -> ChartBuilder<'a, 'b, BitMapBackend<'b>> {
    let mut builder = ChartBuilder::on(area);
    builder
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(52);
    builder
}

/// The axis ranges; with `equal_aspect`, the shorter one (in metres per
/// pixel) widened about its middle so that both axes have the same scale
/// in the chart's actual plotting area.
fn ranges(area: &Area<'_>, path: &Path, panel: &Panel) -> Result<(Range, Range), PlotError> {
    let (x, y) = bounds(panel);
    if !panel.equal_aspect {
        return Ok((x, y));
    }
    // Built only to measure the plotting area: nothing is drawn.
    let probe = chart_builder(area)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)
        .map_err(|e| err(path, e))?;
    let (px, py) = probe.plotting_area().get_pixel_range();
    let w_px = f64::from((px.end - px.start).max(1));
    let h_px = f64::from((py.end - py.start).max(1));
    let per_px = ((x.1 - x.0) / w_px).max((y.1 - y.0) / h_px);
    let widen = |r: (f64, f64), px: f64| {
        let mid = (r.0 + r.1) / 2.0;
        (mid - per_px * px / 2.0, mid + per_px * px / 2.0)
    };
    Ok((widen(x, w_px), widen(y, h_px)))
}

/// A 2 px line through `points` as pairs of 1 px lines, the second one
/// pixel (`px_size`, in data units) beside the first. Plotters' polygon
/// fill of its own thick lines spikes to the image's edge on some nearly
/// vertical steps of a time series (the speed at a stop in faults.log).
fn thick_line(
    points: &[(f64, f64)],
    px_size: (f64, f64),
    color: RGBColor,
) -> impl Iterator<Item = PathElement<(f64, f64)>> + '_ {
    let style = ShapeStyle::from(&color).stroke_width(1);
    points.windows(2).flat_map(move |pair| {
        let (a, b) = (pair[0], pair[1]);
        let steep = ((b.1 - a.1) / px_size.1).abs() > ((b.0 - a.0) / px_size.0).abs();
        let (dx, dy) = if steep {
            (px_size.0, 0.0)
        } else {
            (0.0, px_size.1)
        };
        [
            PathElement::new(vec![a, b], style),
            PathElement::new(vec![(a.0 + dx, a.1 + dy), (b.0 + dx, b.1 + dy)], style),
        ]
    })
}

/// The runs of finite points, each drawn as its own line.
fn segments(points: &[(f64, f64)]) -> Vec<&[(f64, f64)]> {
    points
        .split(|p| !(p.0.is_finite() && p.1.is_finite()))
        .filter(|s| !s.is_empty())
        .collect()
}

fn draw_legend(
    area: &Area<'_>,
    path: &Path,
    keys: &[Key<'_>],
    font: &FontDesc<'_>,
) -> Result<(), PlotError> {
    let x0 = 8;
    let x1 = x0 + LEGEND_SAMPLE_PX;
    for (row, key) in keys.iter().enumerate() {
        let y = 40 + LEGEND_ROW_PX * row as i32;
        let label = match key {
            Key::Line(s) => {
                let style = ShapeStyle::from(&s.color).stroke_width(2);
                let pieces = if s.dashed {
                    vec![(x0, x0 + 7), (x0 + 12, x1)]
                } else {
                    vec![(x0, x1)]
                };
                for (a, b) in pieces {
                    area.draw(&PathElement::new(vec![(a, y), (b, y)], style))
                        .map_err(|e| err(path, e))?;
                }
                &s.label
            }
            Key::Box(s) => {
                area.draw(&Rectangle::new(
                    [(x0, y - 6), (x1, y + 6)],
                    s.color.filled(),
                ))
                .map_err(|e| err(path, e))?;
                &s.label
            }
        };
        area.draw(&Text::new(
            label.clone(),
            (x1 + 6, y - LEGEND_FONT as i32 / 2 - 1),
            font.clone(),
        ))
        .map_err(|e| err(path, e))?;
    }
    Ok(())
}
