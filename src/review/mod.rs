//! The review folder a replay writes: `advisory.csv`, `summary.json`, the
//! paper-style plots and `report.html`. Everything is a function of the
//! cycles it is given, formatted with fixed precision, so two replays of the
//! same log give byte-identical files.
//!
//! The folder is built under a temporary name beside the target and renamed
//! into place only when complete: a reader never sees a half-written review.

pub mod plots;

/// The review is built as a [`StagedDir`] (in `files`, with the rule of
/// what it may replace).
pub use crate::files::staged::StagedDir;

use crate::core::advisor::{Advisory, Direction};
use crate::core::model::Geometry;
use crate::core::warning::WarningLevel;
use crate::review::plots::{Panel, PlotError, Series, Shade, figure, runs};
use nalgebra::Point2;
use plotters::style::RGBColor;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One cycle as the review records it: the advisory and why inputs are
/// invalid (`hitch_angle: timeout; ...`, empty when all are valid).
#[derive(Debug, Clone, Copy)]
pub struct ReviewCycle<'a> {
    pub advisory: &'a Advisory,
    pub invalid: &'a str,
}

/// What the plots need of a cycle: kept for the whole drive, so small.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlotRow {
    pub time_s: f64,
    pub rear_axle: (f64, f64),
    pub trailer_axle: (f64, f64),
    pub trailer_yaw_deg: f64,
    pub hitch_deg: Option<f64>,
    pub jackknife_deg: Option<f64>,
    pub equilibrium_deg: Option<f64>,
    pub road_wheel_deg: Option<f64>,
    pub speed_mps: Option<f64>,
    pub warning: WarningLevel,
    /// The tracker's learned length and its σ (none without a tracker).
    pub learned_length_m: Option<f64>,
    pub learned_length_sigma_m: Option<f64>,
    /// The length the advisory predicted with this cycle.
    pub in_use_length_m: Option<f64>,
    /// The heading prediction scored this cycle: predicted minus realised.
    pub prediction_error_deg: Option<f64>,
    /// A hitch-sensor fault held this cycle.
    pub sensor_fault: bool,
}

impl PlotRow {
    /// The row of one advisory, its trailer axle placed by `geometry`.
    pub fn of(advisory: &Advisory, geometry: &Geometry) -> Self {
        let p = advisory.pose;
        let axle = geometry.key_points(&p).trailer_axle;
        let prediction = advisory.prediction.as_ref();
        let trailer = advisory.trailer.as_ref();
        Self {
            time_s: advisory.time_ns as f64 * 1e-9,
            rear_axle: (p.rear_axle().x, p.rear_axle().y),
            trailer_axle: (axle.x, axle.y),
            trailer_yaw_deg: p.trailer_yaw_rad().to_degrees(),
            hitch_deg: advisory.inputs.hitch_angle_rad.map(f64::to_degrees),
            jackknife_deg: advisory.jackknife_angle_rad().map(f64::to_degrees),
            equilibrium_deg: prediction
                .and_then(|p| p.equilibrium_hitch_rad)
                .map(f64::to_degrees),
            road_wheel_deg: advisory.road_wheel_rad.map(f64::to_degrees),
            speed_mps: advisory.speed_mps,
            warning: advisory.warning,
            learned_length_m: trailer.map(|t| t.estimate.trailer_length_m),
            learned_length_sigma_m: trailer.map(|t| t.estimate.length_sigma_m()),
            in_use_length_m: trailer.map(|t| t.in_use.trailer_length_m),
            prediction_error_deg: trailer
                .and_then(|t| t.score)
                .map(|s| s.error_rad().to_degrees()),
            sensor_fault: trailer.is_some_and(|t| t.fault.is_some()),
        }
    }
}

/// Collects events as cycles go by.
#[derive(Debug, Clone, Default)]
pub struct EventTracker {
    pub events: Vec<Event>,
    last_warning: Option<WarningLevel>,
    last_invalid: Option<String>,
}

impl EventTracker {
    pub fn observe(&mut self, time_s: f64, warning: WarningLevel, invalid: &str) {
        if self.last_warning != Some(warning) {
            self.events.push(Event {
                time_s,
                what: format!(
                    "warning level {} ({})",
                    warning.code(),
                    warning_name(warning)
                ),
            });
            self.last_warning = Some(warning);
        }
        if self.last_invalid.as_deref() != Some(invalid) {
            self.events.push(Event {
                time_s,
                what: if invalid.is_empty() {
                    "all inputs valid".to_owned()
                } else {
                    format!("invalid inputs: {invalid}")
                },
            });
            self.last_invalid = Some(invalid.to_owned());
        }
    }
}

/// Something worth a line in the report.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Event {
    pub time_s: f64,
    pub what: String,
}

/// Errors writing the review, naming the path.
#[derive(Debug, thiserror::Error)]
pub enum ReviewError {
    #[error("{path}: {cause}")]
    Io {
        path: PathBuf,
        // Not named `source`: the message already includes it, and anyhow's
        // `{:#}` would print it twice.
        cause: std::io::Error,
    },
    #[error(transparent)]
    Plot(#[from] PlotError),
}

pub fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> ReviewError + '_ {
    move |cause| ReviewError::Io {
        path: path.to_owned(),
        cause,
    }
}

pub const CSV_HEADER: &str = "time_s,steering_wheel_deg,road_wheel_deg,speed_mps,direction,hitch_deg,\
valid_steering,valid_wheel_speed,valid_direction,valid_hitch,invalid,\
pred_heading_change_deg,hitch_after_deg,equilibrium_hitch_deg,jackknife_deg,jackknife_margin_deg,\
distance_to_jackknife_m,warning_level,advice,advice_road_wheel_deg,advice_steering_wheel_deg,advice_clamped,\
rear_x_m,rear_y_m,vehicle_yaw_deg,trailer_yaw_deg,past_hitch_limit,\
learn_state,learned_length_m,learned_length_sigma_m,learned_hitch_offset_m,learned_sensor_offset_deg,\
learned_sensor_offset_sigma_deg,in_use_length_m,in_use_hitch_offset_m,in_use_sensor_offset_deg,\
sensor_fault,prediction_error_deg\n";

/// Appends `value` with `digits` decimals (rounded half away from zero),
/// or nothing for `None` / non-finite. Integer arithmetic: several times
/// faster than `format!("{:.3}")`, which the replay calls 26 times a cycle.
/// A -0.000 prints as 0.000.
pub fn push_fixed(out: &mut String, value: Option<f64>, digits: u32) {
    let Some(v) = value.filter(|v| v.is_finite()) else {
        return;
    };
    let scale = 10i64.pow(digits);
    let scaled = (v * scale as f64).round();
    if scaled.abs() >= 9.0e15 {
        // Beyond exact integers: rare, let the formatter do it.
        let _ = write!(out, "{v:.prec$}", prec = digits as usize);
        return;
    }
    let n = scaled as i64;
    if n < 0 {
        out.push('-');
    }
    let m = n.unsigned_abs();
    let scale = scale.unsigned_abs();
    let _ = write!(out, "{}", m / scale);
    if digits > 0 {
        out.push('.');
        let frac = m % scale;
        let mut div = scale / 10;
        while div > 0 {
            out.push(char::from(b'0' + ((frac / div) % 10) as u8));
            div /= 10;
        }
    }
}

fn deg(out: &mut String, value: Option<f64>) {
    push_fixed(out, value.map(f64::to_degrees), 3);
    out.push(',');
}

pub fn direction_name(direction: Option<Direction>) -> &'static str {
    match direction {
        Some(Direction::Forward) => "forward",
        Some(Direction::Reverse) => "reverse",
        Some(Direction::Stopped) => "stopped",
        None => "",
    }
}

pub fn warning_name(level: WarningLevel) -> &'static str {
    match level {
        WarningLevel::None => "none",
        WarningLevel::Caution => "caution",
        WarningLevel::JackknifeImminent => "jackknife_imminent",
        WarningLevel::Unavailable => "unavailable",
    }
}

/// One CSV row (with its newline).
pub fn csv_row(cycle: &ReviewCycle<'_>) -> String {
    let a = cycle.advisory;
    let i = &a.inputs;
    let p = a.prediction.as_ref();
    let bit = |b: bool| if b { "1" } else { "0" };
    let advice = a.advice.as_ref();
    let mut row = String::with_capacity(256);
    let r = &mut row;
    push_fixed(r, Some(a.time_ns as f64 * 1e-9), 3);
    r.push(',');
    deg(r, i.steering_wheel_rad);
    deg(r, a.road_wheel_rad);
    push_fixed(r, a.speed_mps, 3);
    r.push(',');
    r.push_str(direction_name(i.direction));
    r.push(',');
    deg(r, i.hitch_angle_rad);
    for valid in [
        i.steering_wheel_rad.is_some(),
        i.speed_abs_mps.is_some(),
        i.direction.is_some(),
        i.hitch_angle_rad.is_some(),
    ] {
        r.push_str(bit(valid));
        r.push(',');
    }
    if cycle.invalid.contains(',') {
        r.push_str(&cycle.invalid.replace(',', ";"));
    } else {
        r.push_str(cycle.invalid);
    }
    r.push(',');
    deg(r, p.map(|p| p.trailer_heading_change_rad));
    deg(r, p.map(|p| p.hitch_after_rad));
    deg(r, p.and_then(|p| p.equilibrium_hitch_rad));
    deg(r, a.jackknife_angle_rad());
    deg(r, a.jackknife_margin_rad);
    push_fixed(r, p.and_then(|p| p.distance_to_jackknife_m), 3);
    r.push(',');
    r.push(char::from(b'0' + a.warning.code()));
    r.push(',');
    r.push_str(advice.map_or("", |x| match x.kind {
        crate::core::advisor::AdviceKind::StraightBack => "straight_back",
        crate::core::advisor::AdviceKind::Hold => "hold",
        crate::core::advisor::AdviceKind::PullForward => "pull_forward",
    }));
    r.push(',');
    deg(r, advice.map(|x| x.road_wheel_rad));
    deg(r, advice.map(|x| x.steering_wheel_rad));
    r.push_str(advice.map_or("", |x| bit(x.clamped)));
    r.push(',');
    push_fixed(r, Some(a.pose.rear_axle().x), 4);
    r.push(',');
    push_fixed(r, Some(a.pose.rear_axle().y), 4);
    r.push(',');
    push_fixed(r, Some(a.pose.vehicle_yaw_rad().to_degrees()), 3);
    r.push(',');
    push_fixed(r, Some(a.pose.trailer_yaw_rad().to_degrees()), 3);
    r.push(',');
    // What the prediction capped or left out at the mechanical hitch limit.
    if let Some(p) = p {
        match (p.hitch_limit_reached, p.equilibrium_beyond_limit) {
            (true, true) => r.push_str("hitch_after;equilibrium"),
            (true, false) => r.push_str("hitch_after"),
            (false, true) => r.push_str("equilibrium"),
            (false, false) => {}
        }
    }
    trailer_columns(r, a.trailer.as_ref());
    r.push('\n');
    row
}

/// The tracker's columns: the estimate, what the advisory used, the
/// sensor fault and the prediction scored this cycle (empty without a
/// tracker).
fn trailer_columns(r: &mut String, status: Option<&crate::core::trailer::TrailerStatus>) {
    r.push(',');
    let Some(t) = status else {
        r.push_str(",,,,,,,,,,");
        return;
    };
    let e = &t.estimate;
    r.push_str(e.state.name());
    r.push(',');
    push_fixed(r, Some(e.trailer_length_m), 4);
    r.push(',');
    push_fixed(r, Some(e.length_sigma_m()), 4);
    r.push(',');
    push_fixed(r, Some(e.hitch_offset_m), 4);
    r.push(',');
    deg(r, Some(e.sensor_offset_rad));
    deg(r, Some(e.sensor_offset_sigma_rad()));
    push_fixed(r, Some(t.in_use.trailer_length_m), 4);
    r.push(',');
    push_fixed(r, Some(t.in_use.hitch_offset_m), 4);
    r.push(',');
    deg(r, Some(t.in_use.sensor_offset_rad));
    r.push_str(t.fault.as_ref().map_or("", |f| f.name()));
    r.push(',');
    push_fixed(r, t.score.map(|s| s.error_rad().to_degrees()), 4);
}

const VEHICLE: RGBColor = RGBColor(31, 119, 180);
const TRAILER: RGBColor = RGBColor(214, 39, 40);
const TRUTH: RGBColor = RGBColor(120, 120, 120);
const LIMIT: RGBColor = RGBColor(230, 140, 0);
const SLOT: RGBColor = RGBColor(44, 160, 44);
/// Shading of the cycles where a panel's input was invalid (missing,
/// timed out, CRC or counter errors, ...): its line has a gap there.
pub const INVALID_SHADE: RGBColor = RGBColor(222, 222, 230);
/// Shading of the cycles at warning level caution / jackknife imminent.
pub const CAUTION_SHADE: RGBColor = RGBColor(255, 241, 196);
pub const IMMINENT_SHADE: RGBColor = RGBColor(255, 208, 208);

/// `value` of each row against its time, NaN (a gap in the line) where
/// there is none.
fn time_series(rows: &[PlotRow], value: impl Fn(&PlotRow) -> Option<f64>) -> Vec<(f64, f64)> {
    rows.iter()
        .map(|r| (r.time_s, value(r).unwrap_or(f64::NAN)))
        .collect()
}

/// The shading of the cycles where `value` is missing.
fn invalid_shade(rows: &[PlotRow], what: &str, value: impl Fn(&PlotRow) -> Option<f64>) -> Shade {
    let times: Vec<f64> = rows.iter().map(|r| r.time_s).collect();
    let missing: Vec<bool> = rows.iter().map(|r| value(r).is_none()).collect();
    Shade {
        label: format!("{what} invalid"),
        color: INVALID_SHADE,
        intervals: runs(&times, &missing),
    }
}

fn warning_shades(rows: &[PlotRow]) -> Vec<Shade> {
    let times: Vec<f64> = rows.iter().map(|r| r.time_s).collect();
    let at =
        |level: WarningLevel| -> Vec<bool> { rows.iter().map(|r| r.warning == level).collect() };
    vec![
        Shade {
            label: "warning: caution".into(),
            color: CAUTION_SHADE,
            intervals: runs(&times, &at(WarningLevel::Caution)),
        },
        Shade {
            label: "warning: jackknife imminent".into(),
            color: IMMINENT_SHADE,
            intervals: runs(&times, &at(WarningLevel::JackknifeImminent)),
        },
    ]
}

/// Optional extras for the plots.
#[derive(Debug, Clone, Default)]
pub struct PlotExtras {
    pub slot: Option<[Point2<f64>; 4]>,
    /// True trailer-axle path (from a simulator's ground truth).
    pub true_trailer_path: Vec<(f64, f64)>,
    /// True trailer length against time (a simulator's ground truth with
    /// a `true_trailer_length_m` column; it steps at a trailer swap).
    pub true_trailer_length: Vec<(f64, f64)>,
}

/// The three paper-style figures (Figs. 11/12 (a), (b), (c)).
pub fn plots(
    dir: &Path,
    rows: &[PlotRow],
    extras: &PlotExtras,
) -> Result<Vec<&'static str>, ReviewError> {
    let mut series = vec![
        Series {
            label: "vehicle rear axle".into(),
            color: VEHICLE,
            points: rows.iter().map(|r| r.rear_axle).collect(),
            dashed: false,
        },
        Series {
            label: "trailer axle (dead-reckoned)".into(),
            color: TRAILER,
            points: rows.iter().map(|r| r.trailer_axle).collect(),
            dashed: false,
        },
    ];
    if !extras.true_trailer_path.is_empty() {
        series.push(Series {
            label: "trailer axle (ground truth)".into(),
            color: TRUTH,
            points: extras.true_trailer_path.clone(),
            dashed: true,
        });
    }
    if let Some(slot) = extras.slot {
        let mut points: Vec<(f64, f64)> = slot.iter().map(|p| (p.x, p.y)).collect();
        points.push((slot[0].x, slot[0].y));
        series.push(Series {
            label: "parking slot".into(),
            color: SLOT,
            points,
            dashed: false,
        });
    }
    figure(
        &dir.join("trajectory.png"),
        900,
        700,
        1,
        &[Panel {
            title: "(a) vehicle and trailer trajectory".into(),
            x_label: "x [m]".into(),
            y_label: "y [m]".into(),
            series,
            shading: Vec::new(),
            equal_aspect: true,
        }],
    )?;

    let hitch = time_series(rows, |r| r.hitch_deg);
    let jk = time_series(rows, |r| r.jackknife_deg);
    let jk_neg: Vec<(f64, f64)> = jk.iter().map(|&(x, y)| (x, -y)).collect();
    let eq = time_series(rows, |r| r.equilibrium_deg.map(|e| e.clamp(-90.0, 90.0)));
    let mut hitch_shading = vec![invalid_shade(rows, "hitch angle", |r| r.hitch_deg)];
    hitch_shading.extend(warning_shades(rows));
    figure(
        &dir.join("hitch.png"),
        900,
        450,
        1,
        &[Panel {
            title: "(b) hitch angle and jackknife limits".into(),
            x_label: "time [s]".into(),
            y_label: "angle [deg]".into(),
            series: vec![
                Series {
                    label: "hitch angle (measured)".into(),
                    color: TRAILER,
                    points: hitch,
                    dashed: false,
                },
                Series {
                    label: "equilibrium for current steering".into(),
                    color: VEHICLE,
                    points: eq,
                    dashed: true,
                },
                Series {
                    label: "+ jackknife angle".into(),
                    color: LIMIT,
                    points: jk,
                    dashed: true,
                },
                Series {
                    label: "- jackknife angle".into(),
                    color: LIMIT,
                    points: jk_neg,
                    dashed: true,
                },
            ],
            shading: hitch_shading,
            equal_aspect: false,
        }],
    )?;

    let steer = time_series(rows, |r| r.road_wheel_deg);
    let speed = time_series(rows, |r| r.speed_mps);
    figure(
        &dir.join("inputs.png"),
        900,
        600,
        1,
        &[
            Panel {
                title: "(c) inputs: road-wheel angle".into(),
                x_label: "time [s]".into(),
                y_label: "road-wheel angle [deg]".into(),
                series: vec![Series {
                    label: "road-wheel angle".into(),
                    color: VEHICLE,
                    points: steer,
                    dashed: false,
                }],
                shading: vec![invalid_shade(rows, "steering", |r| r.road_wheel_deg)],
                equal_aspect: false,
            },
            Panel {
                title: "(c) inputs: speed".into(),
                x_label: "time [s]".into(),
                y_label: "speed [m/s]".into(),
                series: vec![Series {
                    label: "rear-axle speed (signed)".into(),
                    color: TRAILER,
                    points: speed,
                    dashed: false,
                }],
                shading: vec![invalid_shade(rows, "speed or gear", |r| r.speed_mps)],
                equal_aspect: false,
            },
        ],
    )?;
    let mut images = vec!["trajectory.png", "hitch.png", "inputs.png"];
    if rows.iter().any(|r| r.learned_length_m.is_some()) {
        trailer_plot(&dir.join("trailer.png"), rows, extras)?;
        images.push("trailer.png");
    }
    Ok(images)
}

/// Shading of the cycles with a hitch-sensor fault (the advice withdrawn).
pub const FAULT_SHADE: RGBColor = RGBColor(236, 214, 245);

/// `trailer.png`: (d) the learned trailer length with its 2σ band, the
/// length the advisory used and the truth where known; (e) each scored
/// heading prediction's error. Both shade the sensor faults.
fn trailer_plot(path: &Path, rows: &[PlotRow], extras: &PlotExtras) -> Result<(), ReviewError> {
    let times: Vec<f64> = rows.iter().map(|r| r.time_s).collect();
    let faults: Vec<bool> = rows.iter().map(|r| r.sensor_fault).collect();
    let fault_shade = || Shade {
        label: "hitch-sensor fault".into(),
        color: FAULT_SHADE,
        intervals: runs(&times, &faults),
    };
    let band = |k: f64| {
        time_series(rows, |r| {
            r.learned_length_m
                .zip(r.learned_length_sigma_m)
                .map(|(l, s)| l + k * s)
        })
    };
    let mut length = vec![
        Series {
            label: "learned length".into(),
            color: TRAILER,
            points: time_series(rows, |r| r.learned_length_m),
            dashed: false,
        },
        Series {
            label: "learned length + 2 sigma".into(),
            color: LIMIT,
            points: band(2.0),
            dashed: true,
        },
        Series {
            label: "learned length - 2 sigma".into(),
            color: LIMIT,
            points: band(-2.0),
            dashed: true,
        },
        Series {
            label: "length the advisory used".into(),
            color: VEHICLE,
            points: time_series(rows, |r| r.in_use_length_m),
            dashed: false,
        },
    ];
    if !extras.true_trailer_length.is_empty() {
        length.push(Series {
            label: "true length (ground truth)".into(),
            color: TRUTH,
            points: extras.true_trailer_length.clone(),
            dashed: true,
        });
    }
    figure(
        path,
        900,
        600,
        1,
        &[
            Panel {
                title: "(d) trailer length: learned, used, true".into(),
                x_label: "time [s]".into(),
                y_label: "L_T [m]".into(),
                series: length,
                shading: vec![fault_shade()],
                equal_aspect: false,
            },
            Panel {
                title: "(e) heading prediction error (predicted - realised)".into(),
                x_label: "time [s]".into(),
                y_label: "error [deg]".into(),
                series: vec![Series {
                    label: "scored prediction".into(),
                    color: TRAILER,
                    points: time_series(rows, |r| r.prediction_error_deg),
                    dashed: false,
                }],
                shading: vec![fault_shade()],
                equal_aspect: false,
            },
        ],
    )?;
    Ok(())
}

/// Escapes text for HTML.
pub fn html_escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A self-contained (offline) HTML page tying the review together.
pub fn report_html(
    title: &str,
    summary_json: &str,
    images: &[&str],
    animation: Option<&str>,
    events: &[Event],
    trailer: &[(String, String)],
) -> String {
    let mut html = String::new();
    let _ = write!(
        html,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{t}</title>\n<style>\
body{{font-family:sans-serif;margin:2em;max-width:1000px}} img{{max-width:100%;border:1px solid #ccc;margin:.5em 0}}\
table{{border-collapse:collapse}} td,th{{border:1px solid #ccc;padding:2px 8px;text-align:left}} pre{{background:#f4f4f4;padding:1em;overflow:auto}}\
</style></head><body>\n<h1>{t}</h1>\n",
        t = html_escape(title)
    );
    if let Some(anim) = animation {
        let _ = write!(
            html,
            "<h2>Animation</h2>\n<img id=\"animation\" src=\"{a}\" alt=\"overlay animation of the whole drive\">\n",
            a = html_escape(anim)
        );
    }
    if !trailer.is_empty() {
        html.push_str(
            "<h2>Trailer and prediction</h2>\n<table id=\"trailer\"><tr><th>what</th><th>value</th></tr>\n",
        );
        for (what, value) in trailer {
            let _ = writeln!(
                html,
                "<tr><td>{}</td><td>{}</td></tr>",
                html_escape(what),
                html_escape(value)
            );
        }
        html.push_str("</table>\n");
    }
    html.push_str("<h2>Plots</h2>\n");
    for image in images {
        let _ = writeln!(
            html,
            "<img class=\"plot\" src=\"{i}\" alt=\"{i}\">",
            i = html_escape(image)
        );
    }
    html.push_str(
        "<h2>Events</h2>\n<table id=\"events\"><tr><th>time [s]</th><th>event</th></tr>\n",
    );
    for e in events {
        let _ = writeln!(
            html,
            "<tr><td>{:.2}</td><td>{}</td></tr>",
            e.time_s,
            html_escape(&e.what)
        );
    }
    html.push_str("</table>\n<h2>Summary</h2>\n<pre id=\"summary\">");
    html.push_str(&html_escape(summary_json));
    html.push_str("</pre>\n<p>Files: <a href=\"advisory.csv\">advisory.csv</a>, <a href=\"advisory.log\">advisory.log</a>, <a href=\"summary.json\">summary.json</a>.</p>\n");
    // For reviewers and for the headless-browser test: how many images
    // (plots and the animation) actually loaded.
    html.push_str(
        "<p id=\"image-check\"></p>\n<script>\nwindow.addEventListener('load', () => {\n  const imgs = Array.from(document.images);\n  const ok = imgs.filter(i => i.complete && i.naturalWidth > 0).length;\n  document.body.setAttribute('data-images', ok + '/' + imgs.length);\n  document.getElementById('image-check').textContent = ok + ' of ' + imgs.length + ' images loaded';\n});\n</script>\n</body></html>\n",
    );
    html
}

#[cfg(test)]
mod tests {
    use super::push_fixed;

    #[test]
    fn fixed_point_matches_the_formatter_away_from_ties() {
        for (v, d) in [
            (0.0, 3),
            (-0.0, 3),
            (1.23456, 3),
            (-1.23456, 3),
            (47.975424, 3),
            (-0.0004, 3),
            (12.4, 0),
            (2.51234, 4),
            (-1234.56789, 4),
            (0.999_96, 4),
        ] {
            let mut s = String::new();
            push_fixed(&mut s, Some(v), d);
            let expected = format!("{:.prec$}", v + 0.0, prec = d as usize);
            let expected = if expected.starts_with("-0.")
                && expected.trim_start_matches(['-', '0', '.']).is_empty()
            {
                expected[1..].to_owned()
            } else {
                expected
            };
            assert_eq!(s, expected, "{v} {d}");
        }
        let mut s = String::new();
        push_fixed(&mut s, Some(f64::NAN), 3);
        push_fixed(&mut s, None, 3);
        assert!(s.is_empty());
    }
}
