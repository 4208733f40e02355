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

/// One series of a panel.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub color: RGBColor,
    pub points: Vec<(f64, f64)>,
    /// Dashed (for limits and references).
    pub dashed: bool,
}

/// One panel of a figure.
#[derive(Debug, Clone)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Equal axis scales (for trajectories).
    pub equal_aspect: bool,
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
    if !x.0.is_finite() {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    let pad = |r: (f64, f64)| {
        let span = (r.1 - r.0).max(1e-6);
        (r.0 - 0.05 * span, r.1 + 0.05 * span)
    };
    (pad(x), pad(y))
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
    draw(&mut rgb, path, width, height, columns, panels)?;
    let bytes = crate::sink::png::encode_rgb8(width, height, &rgb).map_err(|e| err(path, e))?;
    crate::files::write_atomically(path, &bytes).map_err(|e| PlotError {
        path: path.display().to_string(),
        message: format!("cannot write: {}", e.source),
    })
}

fn draw(
    rgb: &mut [u8],
    path: &Path,
    width: u32,
    height: u32,
    columns: usize,
    panels: &[Panel],
) -> Result<(), PlotError> {
    let root = BitMapBackend::with_buffer(rgb, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(path, e))?;
    let rows = panels.len().div_ceil(columns.max(1));
    let areas = root.split_evenly((rows, columns.max(1)));
    for (panel, area) in panels.iter().zip(areas.iter()) {
        let ((x0, x1), (mut y0, mut y1)) = bounds(panel);
        let (w, h) = area.dim_in_pixel();
        if panel.equal_aspect {
            // Widen the y range so one metre is as long on both axes.
            let per_px_x = (x1 - x0) / f64::from(w.saturating_sub(80).max(1));
            let want = per_px_x * f64::from(h.saturating_sub(70).max(1));
            if want > y1 - y0 {
                let mid = (y0 + y1) / 2.0;
                (y0, y1) = (mid - want / 2.0, mid + want / 2.0);
            }
        }
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(52)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| err(path, e))?;
        chart
            .configure_mesh()
            .x_desc(&panel.x_label)
            .y_desc(&panel.y_label)
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(|e| err(path, e))?;
        for s in &panel.series {
            let style = ShapeStyle::from(&s.color).stroke_width(2);
            let points = s
                .points
                .iter()
                .copied()
                .filter(|p| p.0.is_finite() && p.1.is_finite());
            let drawn = if s.dashed {
                chart.draw_series(DashedLineSeries::new(points, 6, 4, style))
            } else {
                chart.draw_series(LineSeries::new(points, style))
            }
            .map_err(|e| err(path, e))?;
            let color = s.color;
            drawn.label(&s.label).legend(move |(x, y)| {
                PathElement::new(
                    vec![(x, y), (x + 16, y)],
                    ShapeStyle::from(&color).stroke_width(2),
                )
            });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(|e| err(path, e))?;
    }
    root.present().map_err(|e| err(path, e))?;
    Ok(())
}
