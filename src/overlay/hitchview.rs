//! The right panel: the hitch-angle view, with the vehicle fixed pointing up
//! and the trailer rotated by the hitch angle over the jackknife zones
//! (green / yellow / red, from the jackknife angle and the warning margins),
//! the equilibrium angle of the current steering as a second line, the
//! steering hint, and the readouts.
//!
//! It is schematic, not to scale: a 1.5 m and a 16 m trailer look the same
//! here, since the angle is what matters; the top view shows sizes.

use super::layout::Fonts;
use super::palette;
use super::scene::{Direction, Scene, SteeringHint};
use super::widgets::{self, Px, ZoneBand};
use embedded_graphics::pixelcolor::Rgb888;
use embedded_graphics::prelude::*;
use embedded_graphics::primitives::Rectangle;
use embedded_graphics::text::Alignment;

/// The hitch view of one scene in `panel`.
#[derive(Debug, Clone, Copy)]
pub struct HitchView<'a> {
    pub scene: &'a Scene,
    pub panel: Rectangle,
    pub fonts: Fonts,
}

const PAD: i32 = 8;

/// Below this, a steering-wheel difference counts as "already there".
const WHEEL_OK_DEG: f64 = 10.0;

/// `12.3° L`, `0.0°`, `4.0° R`: magnitude with the side, left positive.
pub fn side_angle(deg: f64, decimals: usize) -> String {
    let shown = format!("{:.*}", decimals, deg.abs());
    let zero = shown.chars().all(|c| c == '0' || c == '.');
    if zero {
        format!("{shown}\u{b0}")
    } else if deg > 0.0 {
        format!("{shown}\u{b0} L")
    } else {
        format!("{shown}\u{b0} R")
    }
}

/// The two lines of the steering hint and the arrow's direction (-1 right,
/// +1 left, 0 none), with the colour of the first line.
pub fn hint_lines(hint: &SteeringHint) -> (String, String, i32, Rgb888) {
    let hold = hint.hold_wheel_deg.map(|h| {
        format!(
            "HOLD {}{}",
            side_angle(h, 0),
            if hint.hold_at_lock { " LOCK" } else { "" }
        )
    });
    if hint.pull_forward {
        return (
            "PULL FORWARD".into(),
            "PAST JACKKNIFE ANGLE".into(),
            0,
            palette::ZONE_RED,
        );
    }
    let Some(target) = hint.straight_back_wheel_deg else {
        // Hitch on the axle: steering cannot set the trailer's steer angle,
        // only hold the hitch angle.
        return (
            hold.unwrap_or_else(|| "NO STEERING ADVICE".into()),
            "HITCH ON AXLE".into(),
            0,
            palette::TEXT,
        );
    };
    let straight = if hint.straight_back_at_lock {
        "STRAIGHT PAST LOCK".to_owned()
    } else {
        format!("STRAIGHT {}", side_angle(target, 0))
    };
    let second = match &hold {
        Some(h) => format!("{straight}  {h}"),
        None => straight,
    };
    let turn = target - hint.current_wheel_deg;
    if turn.abs() < WHEEL_OK_DEG {
        return ("BACKING STRAIGHT".into(), second, 0, palette::ZONE_GREEN);
    }
    let side = if turn > 0.0 { "LEFT" } else { "RIGHT" };
    let first = if hint.straight_back_at_lock {
        format!("FULL {side} LOCK")
    } else {
        // Rounded to 10 degrees: the driver turns by feel, not by number.
        let amount = ((turn.abs() / 10.0).round() * 10.0).max(10.0);
        format!("TURN {side} {amount:.0}\u{b0}")
    };
    (
        first,
        second,
        if turn > 0.0 { 1 } else { -1 },
        palette::TEXT,
    )
}

/// The steering hint as a scene's frame shows it ([`hint_lines`], or "NO
/// STEERING ADVICE" without a prediction).
pub fn scene_hint_lines(scene: &Scene) -> (String, String, i32, Rgb888) {
    match &scene.steering_hint {
        Some(h) if scene.prediction.is_some() => hint_lines(h),
        _ => (
            "NO STEERING ADVICE".into(),
            String::new(),
            0,
            palette::TEXT_MISSING,
        ),
    }
}

impl HitchView<'_> {
    fn readout_lines(&self) -> [(&'static str, Option<String>); 3] {
        let r = &self.scene.readouts;
        let speed = r.speed_mps.map(|v| {
            let dir = match r.direction {
                Some(Direction::Forward) => " FWD",
                Some(Direction::Reverse) => " REV",
                Some(Direction::Stopped) => " STOP",
                None => "",
            };
            format!("{v:.1} m/s{dir}")
        });
        [
            ("WHEEL", r.steering_wheel_deg.map(|d| side_angle(d, 0))),
            ("ROAD WHEEL", r.road_wheel_deg.map(|d| side_angle(d, 1))),
            ("SPEED", speed),
        ]
    }

    fn line_h(&self) -> i32 {
        self.fonts.value.character_size.height as i32 + 4
    }

    /// Height of the readouts and the hint under the graphic.
    fn lower_height(&self) -> i32 {
        let value_h = self.fonts.value.character_size.height as i32;
        let small_h = self.fonts.small.character_size.height as i32;
        3 * self.line_h() + 10 + value_h + 4 + small_h + PAD
    }

    fn graphic<D: DrawTarget<Color = Rgb888>>(
        &self,
        target: &mut D,
        area: Rectangle,
    ) -> Result<(), D::Error> {
        let s = self.scene;
        let small = self.fonts.small;
        let small_h = f64::from(small.character_size.height);
        let w = f64::from(area.size.width);
        let h = f64::from(area.size.height);
        let x0 = f64::from(area.top_left.x);
        let y0 = f64::from(area.top_left.y);
        let vehicle_h = (h * 0.28).round();
        let hitch = Px::new((x0 + w / 2.0).round(), y0 + vehicle_h);
        // The legends sit in the bottom corners: the band must stay clear of
        // them, and of the panel's sides and bottom.
        let legend_w = f64::from(widgets::text_width("EQ 00.0\u{b0} L", small));
        let corner = Px::new(x0 + legend_w + 4.0, y0 + h - small_h - 4.0);
        // The hitch-after marker reaches 6 px beyond the band.
        let outer = (w / 2.0 - 9.0)
            .min(h - vehicle_h - 2.0)
            .min((corner - hitch).norm() - 3.0)
            .max(20.0);
        let inner = outer * 0.85;
        let trailer_r = outer * 0.80;

        let known = s.readouts.hitch_angle_deg.is_some();
        let z = &s.zones;
        let limit = z.mechanical_limit_deg.min(90.0);
        let jk = z.jackknife_deg().min(limit);
        let caution = z.caution_from_deg().min(jk);
        let imminent = z.imminent_from_deg().min(jk).max(caution);
        let dim = |c: Rgb888| {
            if known {
                c
            } else {
                palette::mix(c, palette::PANEL, 0.65)
            }
        };
        let bands = [
            (-caution, caution, palette::ZONE_GREEN),
            (caution, imminent, palette::ZONE_YELLOW),
            (-imminent, -caution, palette::ZONE_YELLOW),
            (imminent, jk, palette::ZONE_RED),
            (-jk, -imminent, palette::ZONE_RED),
            (jk, limit, palette::ZONE_BEYOND),
            (-limit, -jk, palette::ZONE_BEYOND),
        ];
        for (from, to, color) in bands {
            ZoneBand {
                centre: hitch,
                inner_radius: inner,
                outer_radius: outer,
                from_deg: from,
                to_deg: to,
                color: dim(color),
            }
            .draw(target)?;
        }
        // The jackknife angle as a tick across the band.
        for side in [-1.0, 1.0] {
            let a = widgets::polar_down(hitch, inner - 4.0, side * jk);
            let b = widgets::polar_down(hitch, outer + 1.0, side * jk);
            widgets::segment(target, a, b, dim(palette::TEXT), 2)?;
        }

        // The vehicle, fixed, pointing up; the hitch at its rear (ball) or
        // under it (fifth wheel, gooseneck: hitch ahead of the rear axle).
        let half_w = (outer * 0.26).round();
        let g = &s.rig.geometry;
        let rear_y = if g.hitch_offset_m > 1e-6 {
            hitch.y - (outer * 0.10).round()
        } else {
            hitch.y + (outer * 0.12).round()
        };
        let body = [
            Px::new(hitch.x - half_w, y0 + 2.0),
            Px::new(hitch.x + half_w, y0 + 2.0),
            Px::new(hitch.x + half_w, rear_y),
            Px::new(hitch.x - half_w, rear_y),
        ];
        widgets::fill_convex(target, &body, palette::VEHICLE_FILL)?;
        widgets::outline(target, &body, palette::VEHICLE_EDGE, 2)?;
        if rear_y < hitch.y {
            // The ball's drawbar from the bumper.
            widgets::segment(
                target,
                Px::new(hitch.x, rear_y),
                hitch,
                palette::VEHICLE_EDGE,
                3,
            )?;
        }

        let warn = palette::warning(s.warning);
        if let Some(phi) = s.readouts.hitch_angle_deg {
            // The trailer: its axis and a box over the rear part of it.
            let axis_end = widgets::polar_down(hitch, trailer_r, phi);
            let unit = (axis_end - hitch) / trailer_r;
            let across = nalgebra::Vector2::new(-unit.y, unit.x) * (outer * 0.17);
            let front = hitch + unit * (trailer_r * 0.32);
            let trailer_box = [
                front + across,
                front - across,
                axis_end - across,
                axis_end + across,
            ];
            widgets::fill_convex(target, &trailer_box, palette::TRAILER_FILL)?;
            widgets::segment(target, hitch, axis_end, warn, 5)?;
            widgets::outline(target, &trailer_box, warn, 2)?;
            // The equilibrium for the current steering, over the trailer so
            // it stays visible when the two are close.
            if let Some(eq) = s.prediction.as_ref().and_then(|p| p.equilibrium_hitch_rad) {
                let end = widgets::polar_down(hitch, trailer_r, eq.to_degrees());
                widgets::dashed(target, hitch, end, palette::EQUILIBRIUM, 3, 9.0, 6.0)?;
            }
            // Where the hitch angle will be after the horizon: a marker on
            // the band.
            if let Some(p) = &s.prediction {
                let after = p.hitch_after_rad.to_degrees().clamp(-limit, limit);
                let tip = widgets::polar_down(hitch, inner - 2.0, after);
                let l = widgets::polar_down(hitch, outer + 6.0, after - 4.0);
                let r = widgets::polar_down(hitch, outer + 6.0, after + 4.0);
                widgets::fill_convex(target, &[tip, l, r], palette::HEADING)?;
            }
        } else {
            let text = "NO HITCH ANGLE";
            widgets::label(
                target,
                text,
                Point::new(hitch.x as i32, (hitch.y + inner * 0.45) as i32),
                small,
                palette::MESSAGE,
                Alignment::Center,
            )?;
        }
        widgets::disc(target, hitch, 4.0, palette::HITCH)?;

        // Legends in the bottom corners: the jackknife angle and the
        // equilibrium angle, in the colours of their marks.
        let legend_y = (y0 + h - small_h) as i32;
        let jk_text = format!("JK {:.0}\u{b0}", z.jackknife_deg());
        widgets::label(
            target,
            &jk_text,
            Point::new(x0 as i32, legend_y),
            small,
            palette::TEXT_DIM,
            Alignment::Left,
        )?;
        let eq_text = match (&s.prediction, known) {
            (Some(p), true) => match p.equilibrium_hitch_rad {
                Some(eq) => format!("EQ {}", side_angle(eq.to_degrees(), 1)),
                None => "EQ NONE".to_owned(),
            },
            _ => "EQ --".to_owned(),
        };
        widgets::label(
            target,
            &eq_text,
            Point::new((x0 + w) as i32, legend_y),
            small,
            palette::EQUILIBRIUM,
            Alignment::Right,
        )?;
        Ok(())
    }

    fn readouts<D: DrawTarget<Color = Rgb888>>(
        &self,
        target: &mut D,
        top: i32,
    ) -> Result<i32, D::Error> {
        let p = self.panel;
        let left = p.top_left.x + PAD;
        let right = p.top_left.x + p.size.width as i32 - PAD;
        let value = self.fonts.value;
        let small = self.fonts.small;
        let label_dy =
            (value.character_size.height as i32 - small.character_size.height as i32) / 2;
        let room = (right - left).max(0) as u32;
        let gap = small.character_size.width;
        let mut y = top;
        for (name, reading) in self.readout_lines() {
            widgets::label(
                target,
                name,
                Point::new(left, y + label_dy),
                small,
                palette::TEXT_DIM,
                Alignment::Left,
            )?;
            let (text, color) = match reading {
                Some(t) => (t, palette::TEXT),
                None => ("--".to_owned(), palette::TEXT_MISSING),
            };
            // On a narrow panel the value steps down a font size rather
            // than run into its label.
            let name_w = widgets::text_width(name, small) + gap;
            let (font, dy) = if name_w + widgets::text_width(&text, value) <= room {
                (value, 0)
            } else {
                (small, label_dy)
            };
            let text = widgets::fit_text(&text, font, room.saturating_sub(name_w));
            widgets::label(
                target,
                &text,
                Point::new(right, y + dy),
                font,
                color,
                Alignment::Right,
            )?;
            y += self.line_h();
        }
        Ok(y)
    }

    fn hint<D: DrawTarget<Color = Rgb888>>(
        &self,
        target: &mut D,
        top: i32,
    ) -> Result<(), D::Error> {
        let p = self.panel;
        let left = p.top_left.x + PAD;
        let width = p.size.width.saturating_sub(2 * PAD as u32);
        let value = self.fonts.value;
        let small = self.fonts.small;
        let value_h = value.character_size.height;
        let (first, second, arrow, color) = scene_hint_lines(self.scene);
        let mut x = left;
        if arrow != 0 {
            let arrow_w = value_h * 3 / 2;
            let area = Rectangle::new(Point::new(left, top), Size::new(arrow_w, value_h));
            widgets::block_arrow(target, area, -arrow, palette::TEXT)?;
            x += arrow_w as i32 + 8;
        }
        let room = width.saturating_sub((x - left) as u32);
        let (font, dy) = if widgets::text_width(&first, value) <= room {
            (value, 0)
        } else {
            let dy = (value_h as i32 - small.character_size.height as i32) / 2;
            (small, dy)
        };
        let first = widgets::fit_text(&first, font, room);
        widgets::label(
            target,
            &first,
            Point::new(x, top + dy),
            font,
            color,
            Alignment::Left,
        )?;
        let second = widgets::fit_text(&second, small, width);
        widgets::label(
            target,
            &second,
            Point::new(left, top + value_h as i32 + 4),
            small,
            palette::TEXT_DIM,
            Alignment::Left,
        )?;
        Ok(())
    }
}

impl Drawable for HitchView<'_> {
    type Color = Rgb888;
    type Output = ();

    fn draw<D>(&self, target: &mut D) -> Result<(), D::Error>
    where
        D: DrawTarget<Color = Rgb888>,
    {
        let mut target = widgets::Clip::new(target, &self.panel);
        let target = &mut target;
        let p = self.panel;
        target.fill_solid(&p, palette::PANEL)?;
        let (x0, y0) = (p.top_left.x, p.top_left.y);
        let right = x0 + p.size.width as i32 - PAD;
        let big = self.fonts.big;
        let small = self.fonts.small;
        let big_h = big.character_size.height as i32;

        // Header: the hitch angle, the number the driver looks for first;
        // its label only where both fit.
        let (angle, color) = match self.scene.readouts.hitch_angle_deg {
            Some(phi) => (side_angle(phi, 1), palette::TEXT),
            None => ("--".to_owned(), palette::TEXT_MISSING),
        };
        widgets::label(
            target,
            &angle,
            Point::new(right, y0 + PAD),
            big,
            color,
            Alignment::Right,
        )?;
        let room = (right - x0 - PAD).max(0) as u32;
        let used = widgets::text_width(&angle, big) + small.character_size.width;
        for name in ["HITCH ANGLE", "HITCH"] {
            if widgets::text_width(name, small) + used <= room {
                widgets::label(
                    target,
                    name,
                    Point::new(
                        x0 + PAD,
                        y0 + PAD + big_h - small.character_size.height as i32 - 2,
                    ),
                    small,
                    palette::TEXT_DIM,
                    Alignment::Left,
                )?;
                break;
            }
        }

        let graphic_top = y0 + PAD + big_h + 6;
        let lower = self.lower_height();
        let graphic_h = (p.size.height as i32 - (graphic_top - y0) - lower - 6).max(40);
        let graphic = Rectangle::new(
            Point::new(x0 + PAD, graphic_top),
            Size::new(
                p.size.width.saturating_sub(2 * PAD as u32),
                graphic_h as u32,
            ),
        );
        self.graphic(target, graphic)?;

        let readouts_top = graphic_top + graphic_h + 6;
        let after = self.readouts(target, readouts_top)?;
        self.hint(target, after + 6)?;
        Ok(())
    }
}
