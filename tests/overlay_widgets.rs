//! The overlay's small widgets on an embedded-graphics `MockDisplay`: the
//! expected pictures are drawn by hand from each widget's definition (pixel
//! centres inside the shape), not copied from the output.

// Helpers outside #[test] functions are test code too: a panic is the report.
#![allow(clippy::unwrap_used)]

use embedded_graphics::mock_display::MockDisplay;
use embedded_graphics::pixelcolor::Rgb888;
use embedded_graphics::prelude::*;
use embedded_graphics::primitives::Rectangle;
use trailer_advisor::overlay::font::Font;
use trailer_advisor::overlay::hitchview::{hint_lines, side_angle};
use trailer_advisor::overlay::scene::SteeringHint;
use trailer_advisor::overlay::widgets::{
    self, Px, ScaleBar, StatusLine, StatusStyle, ZoneBand, fit_text, join_fitting,
};
use trailer_advisor::overlay::{Framebuffer, PixelFormat, Rotation};

#[test]
fn scale_bar_is_a_bar_with_end_ticks() {
    let mut display: MockDisplay<Rgb888> = MockDisplay::new();
    ScaleBar {
        origin: Point::new(1, 4),
        length_px: 8,
        thickness_px: 2,
        tick_px: 2,
        color: Rgb888::WHITE,
        label: None,
    }
    .draw(&mut display)
    .unwrap();
    // Bar: x 1..=9 (length + 1 pixels), rows 3..=4; ticks 2 wide at both
    // ends, 2 high above it.
    display.assert_pattern(&[
        "          ",
        " WW     WW",
        " WW     WW",
        " WWWWWWWWW",
        " WWWWWWWWW",
    ]);
}

#[test]
fn nice_scale_lengths() {
    // 30 px/m and at most 100 px: 2 m (60 px), not 5 m (150 px).
    assert_eq!(ScaleBar::nice_length_m(30.0, 100.0), 2.0);
    assert_eq!(ScaleBar::nice_length_m(12.0, 130.0), 10.0);
    assert_eq!(ScaleBar::nice_length_m(1000.0, 100.0), 0.5);
}

#[test]
fn zone_band_fills_the_pixels_whose_centres_lie_in_the_annulus() {
    // Centre (5, 0), radii 2 and 4, from -90 to 90 degrees: the half annulus
    // below the centre. Pixel (i, j) has its centre at (i + 0.5, j + 0.5);
    // its squared distance (dx^2 + dy^2) is always k + 0.5, never exactly
    // 4 or 16, so no pixel sits on the boundary:
    //   row 0 (dy^2 0.25): dx^2 20.25 12.25 6.25 2.25 0.25 ... -> i = 1, 2, 7, 8
    //   row 1 (2.25): i = 1..=3 and 6..=8
    //   row 2 (6.25): i = 2..=7
    //   row 3 (12.25): i = 3..=6
    let mut display: MockDisplay<Rgb888> = MockDisplay::new();
    ZoneBand {
        centre: Px::new(5.0, 0.0),
        inner_radius: 2.0,
        outer_radius: 4.0,
        from_deg: -90.0,
        to_deg: 90.0,
        color: Rgb888::GREEN,
    }
    .draw(&mut display)
    .unwrap();
    display.assert_pattern(&[" GG    GG", " GGG  GGG", "  GGGGGG ", "   GGGG  "]);
}

#[test]
fn zone_bands_side_by_side_neither_overlap_nor_leave_gaps() {
    // Green 0..30 degrees and red 30..60 on one display that forbids
    // overdraw; together they must cover what one 0..60 band covers.
    let centre = Px::new(30.0, 2.0);
    let band = |from, to, color| ZoneBand {
        centre,
        inner_radius: 12.0,
        outer_radius: 25.0,
        from_deg: from,
        to_deg: to,
        color,
    };
    let mut split: MockDisplay<Rgb888> = MockDisplay::new();
    band(0.0, 30.0, Rgb888::GREEN).draw(&mut split).unwrap();
    band(30.0, 60.0, Rgb888::RED).draw(&mut split).unwrap();
    let mut whole: MockDisplay<Rgb888> = MockDisplay::new();
    band(0.0, 60.0, Rgb888::GREEN).draw(&mut whole).unwrap();
    let area = Rectangle::new(Point::zero(), Size::new(64, 64));
    for p in area.points() {
        assert_eq!(
            split.get_pixel(p).is_some(),
            whole.get_pixel(p).is_some(),
            "pixel {p:?}"
        );
    }
    // Positive angles go to screen left: the red band (30..60) is left of
    // the green one.
    assert_eq!(
        split.get_pixel(Point::new(30 - 17, 2 + 10)),
        Some(Rgb888::RED)
    );
    assert_eq!(
        split.get_pixel(Point::new(30 - 5, 2 + 18)),
        Some(Rgb888::GREEN)
    );
}

#[test]
fn filled_polygons_share_edges_exactly() {
    // Two triangles splitting a 6x4 rectangle along its diagonal.
    let mut display: MockDisplay<Rgb888> = MockDisplay::new();
    let (a, b, c, d) = (
        Px::new(0.0, 0.0),
        Px::new(6.0, 0.0),
        Px::new(6.0, 4.0),
        Px::new(0.0, 4.0),
    );
    widgets::fill_polygon(&mut display, &[a, b, c], Rgb888::RED).unwrap();
    widgets::fill_polygon(&mut display, &[a, c, d], Rgb888::BLUE).unwrap();
    // Row j at y = j + 0.5 meets the diagonal at x = 1.5 (j + 0.5):
    // 0.75, 2.25, 3.75, 5.25; red from ceil(x - 0.5) = 1, 2, 4, 5, blue
    // before it.
    display.assert_pattern(&["BRRRRR", "BBRRRR", "BBBBRR", "BBBBBR"]);
}

#[test]
fn status_line_block_has_the_warning_colour() {
    let mut display: MockDisplay<Rgb888> = MockDisplay::new();
    // The block is painted over the line's background.
    display.set_allow_overdraw(true);
    StatusLine {
        area: Rectangle::new(Point::new(0, 1), Size::new(8, 3)),
        block_width: 3,
        level: "",
        messages: &[],
        quiet_text: "",
        font: Font::ProFont7,
        small_font: None,
        style: StatusStyle {
            background: Rgb888::BLACK,
            block: Rgb888::YELLOW,
            block_text: Rgb888::BLACK,
            message: Rgb888::RED,
            quiet: Rgb888::WHITE,
        },
        mark: None,
    }
    .draw(&mut display)
    .unwrap();
    display.assert_pattern(&["        ", "YYYKKKKK", "YYYKKKKK", "YYYKKKKK"]);
}

#[test]
fn status_line_text_stays_inside_its_area() {
    let messages = vec![
        "HITCH SENSOR LOST".to_owned(),
        "NO WHEEL SPEED".to_owned(),
        "CRC ERRORS: STEERING".to_owned(),
    ];
    let area = Rectangle::new(Point::new(0, 0), Size::new(64, 14));
    let mut display: MockDisplay<Rgb888> = MockDisplay::new();
    display.set_allow_overdraw(true);
    StatusLine {
        area,
        block_width: 20,
        level: "NO ADVICE",
        messages: &messages,
        quiet_text: "",
        font: Font::ProFont7,
        small_font: None,
        style: StatusStyle::for_level(trailer_advisor::core::warning::WarningLevel::Unavailable),
        mark: None,
    }
    .draw(&mut display)
    .unwrap();
    let affected = display.affected_area();
    assert_eq!(affected.intersection(&area), affected);
}

#[test]
fn messages_that_do_not_fit_are_counted_not_cut() {
    let font = Font::ProFont7; // 5 px per character
    let m = |s: &str| s.to_owned();
    let messages = [m("HITCH SENSOR LOST"), m("NO WHEEL SPEED"), m("CRC")];
    // All three: 17 + 3 + 14 + 3 + 3 = 40 characters.
    assert_eq!(
        join_fitting(&messages, font, 200),
        "HITCH SENSOR LOST \u{b7} NO WHEEL SPEED \u{b7} CRC"
    );
    // 150 px = 30 characters: the first two do not fit with " +1" (37),
    // the first with " +2" does (20).
    assert_eq!(join_fitting(&messages, font, 150), "HITCH SENSOR LOST +2");
    // 50 px = 10 characters: the first message is cut to 7 (5 + ".."),
    // the count kept.
    assert_eq!(join_fitting(&messages, font, 50), "HITCH.. +2");
    assert_eq!(fit_text("NO WHEEL SPEED", font, 50), "NO WHEEL..");
    assert_eq!(fit_text("SHORT", font, 50), "SHORT");
}

#[test]
fn angles_read_with_their_side() {
    assert_eq!(side_angle(12.34, 1), "12.3\u{b0} L");
    assert_eq!(side_angle(-4.0, 0), "4\u{b0} R");
    assert_eq!(side_angle(0.04, 1), "0.0\u{b0}");
    assert_eq!(side_angle(-0.4, 0), "0\u{b0}");
}

#[test]
fn steering_hint_says_which_way_and_how_far() {
    let hint = SteeringHint {
        current_wheel_deg: 30.0,
        straight_back_wheel_deg: Some(-94.0),
        straight_back_at_lock: false,
        hold_wheel_deg: Some(40.0),
        hold_at_lock: false,
        pull_forward: false,
    };
    // From 30 L to 94 R is 124 degrees to the right, shown to 10 degrees.
    let (first, second, arrow, _) = hint_lines(&hint);
    assert_eq!(first, "TURN RIGHT 120\u{b0}");
    assert_eq!(second, "STRAIGHT 94\u{b0} R  HOLD 40\u{b0} L");
    assert_eq!(arrow, -1);

    let there = SteeringHint {
        current_wheel_deg: -90.0,
        ..hint
    };
    assert_eq!(hint_lines(&there).0, "BACKING STRAIGHT");
    let lock = SteeringHint {
        straight_back_wheel_deg: Some(480.0),
        straight_back_at_lock: true,
        ..hint
    };
    let (first, second, arrow, _) = hint_lines(&lock);
    assert_eq!(first, "FULL LEFT LOCK");
    assert!(second.starts_with("STRAIGHT PAST LOCK"), "{second}");
    assert_eq!(arrow, 1);
    let on_axle = SteeringHint {
        straight_back_wheel_deg: None,
        ..hint
    };
    assert_eq!(hint_lines(&on_axle).0, "HOLD 40\u{b0} L");
    let beyond = SteeringHint {
        pull_forward: true,
        ..hint
    };
    assert_eq!(hint_lines(&beyond).0, "PULL FORWARD");
}

#[test]
fn segments_far_off_screen_are_clipped_not_rasterised() {
    let area = Rectangle::new(Point::zero(), Size::new(10, 10));
    let clipped = widgets::clip_segment(Px::new(-1e9, 5.0), Px::new(1e9, 5.0), &area, 0.0);
    let (a, b) = clipped.unwrap();
    assert!(a.x.abs() < 1e-6 && (b.x - 10.0).abs() < 1e-6, "{a} {b}");
    assert!(widgets::clip_segment(Px::new(-5.0, -5.0), Px::new(-1.0, -9.0), &area, 0.0).is_none());
    assert!(widgets::clip_segment(Px::new(f64::NAN, 0.0), Px::new(1.0, 1.0), &area, 0.0).is_none());
}

/// A frame to compare fills on (MockDisplay refuses overdraw and is small).
fn canvas() -> Framebuffer {
    Framebuffer::new(64, 48, PixelFormat::Rgb888, Rotation::Deg0).unwrap()
}

/// A convex polygon: `n` points on an ellipse, in order, from a seed.
fn convex(seed: u64, n: usize) -> Vec<Px> {
    let r = |k: u64| {
        ((seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(k * 1442695040888963407)
            >> 33)
            % 1000) as f64
            / 1000.0
    };
    let (cx, cy) = (10.0 + 44.0 * r(1), 8.0 + 32.0 * r(2));
    let (rx, ry) = (1.0 + 30.0 * r(3), 1.0 + 24.0 * r(4));
    let turn = std::f64::consts::TAU * r(5);
    (0..n)
        .map(|i| {
            let a = turn + std::f64::consts::TAU * i as f64 / n as f64;
            Px::new(cx + rx * a.cos(), cy + ry * a.sin())
        })
        .collect()
}

#[test]
fn convex_fill_has_the_pixels_of_the_general_polygon_fill() {
    // Partly off the frame too (centres near the edges, radii to 30 px).
    for seed in 0..400u64 {
        let n = 3 + (seed % 14) as usize;
        let points = convex(seed, n);
        let mut fast = canvas();
        let mut general = canvas();
        widgets::fill_convex(&mut fast, &points, Rgb888::RED).unwrap();
        widgets::fill_polygon(&mut general, &points, Rgb888::RED).unwrap();
        assert!(fast == general, "seed {seed}, {n} points: {points:?}");
    }
}

#[test]
fn union_fill_has_the_pixels_of_its_parts_drawn_one_by_one() {
    for seed in 0..100u64 {
        let shapes: Vec<Vec<Px>> = (0..6)
            .map(|k| convex(seed * 7 + k, 4 + (k % 3) as usize))
            .collect();
        let mut union = canvas();
        let mut each = canvas();
        widgets::fill_convex_union(&mut union, &shapes, Rgb888::GREEN).unwrap();
        for s in &shapes {
            widgets::fill_convex(&mut each, s, Rgb888::GREEN).unwrap();
        }
        assert!(union == each, "seed {seed}");
    }
}

#[test]
fn hull_of_two_boxes_is_their_outer_corners() {
    let a = [
        Px::new(0.0, 0.0),
        Px::new(4.0, 0.0),
        Px::new(4.0, 2.0),
        Px::new(0.0, 2.0),
    ];
    let b = a.map(|p| p + nalgebra::Vector2::new(3.0, 3.0));
    let hull = widgets::convex_hull(&[a, b].concat());
    // (4, 0)-(7, 3) and (0, 2)-(3, 5) are hull edges; (4, 2) and (3, 3)
    // are inside.
    let mut got: Vec<(i64, i64)> = hull.iter().map(|p| (p.x as i64, p.y as i64)).collect();
    got.sort_unstable();
    assert_eq!(got, vec![(0, 0), (0, 2), (3, 5), (4, 0), (7, 3), (7, 5)]);
    // In order around it: every turn the same way.
    let n = hull.len();
    let turns: Vec<f64> = (0..n)
        .map(|i| {
            let (o, p, q) = (hull[i], hull[(i + 1) % n], hull[(i + 2) % n]);
            (p.x - o.x) * (q.y - o.y) - (p.y - o.y) * (q.x - o.x)
        })
        .collect();
    assert!(
        turns.iter().all(|&t| t > 0.0) || turns.iter().all(|&t| t < 0.0),
        "{turns:?}"
    );
}

#[test]
fn a_segment_covers_its_end_pixels_and_has_its_width() {
    let mut display: MockDisplay<Rgb888> = MockDisplay::new();
    display.set_allow_overdraw(true);
    // Horizontal, 3 px wide, pixel centres at integer coordinates: rows
    // 4..=6, columns 2..=9 (both end pixels).
    widgets::segment(
        &mut display,
        Px::new(2.0, 5.0),
        Px::new(9.0, 5.0),
        Rgb888::RED,
        3,
    )
    .unwrap();
    assert_eq!(
        display.affected_area(),
        Rectangle::new(Point::new(2, 4), Size::new(8, 3))
    );
    // A 1 px diagonal has one pixel in each row and each column it spans,
    // with no gaps.
    let mut display: MockDisplay<Rgb888> = MockDisplay::new();
    widgets::segment(
        &mut display,
        Px::new(1.0, 1.0),
        Px::new(20.0, 11.0),
        Rgb888::RED,
        1,
    )
    .unwrap();
    for x in 1..=20 {
        let in_column = (0..64)
            .filter(|&y| display.get_pixel(Point::new(x, y)).is_some())
            .count();
        assert!(in_column >= 1, "column {x} empty");
    }
    for y in 1..=11 {
        let in_row = (0..64)
            .filter(|&x| display.get_pixel(Point::new(x, y)).is_some())
            .count();
        assert!(in_row >= 1, "row {y} empty");
    }
}
