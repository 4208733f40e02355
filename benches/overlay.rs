//! Overlay costs (the README's targets): a full frame at 800x480 RGB565
//! (<= 1 ms) and 1280x720 XRGB8888 (<= 2 ms), the clear against a plain
//! memset of the same buffer (<= 1.5x), and the PNG encode of an 800x480
//! frame (<= 2 ms). The uncertainty band's cost, and how many fills the
//! frame makes with and without it (where its time goes).

use criterion::{Criterion, criterion_group, criterion_main};
use embedded_graphics::Drawable;
use embedded_graphics::prelude::DrawTarget;
use std::hint::black_box;
use std::path::Path;
use trailer_advisor::config::Config;
use trailer_advisor::overlay::StillState;
use trailer_advisor::{
    overlay::Framebuffer, overlay::Overlay, overlay::PixelFormat, overlay::Rotation,
    overlay::Scene, overlay::palette, sink::png,
};

fn scene(name: &str, hitch_deg: f64, steer_deg: f64) -> Option<Scene> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("firmware-config/{name}.toml"));
    let config = Config::load(&path).inspect_err(|e| eprintln!("{e}")).ok()?;
    config
        .still_scene(StillState::new(Some(hitch_deg), steer_deg, -1.0))
        .inspect_err(|e| eprintln!("{e}"))
        .ok()
}

/// The band's cost: the still scene with a tracker's status at the prior
/// (the widest band: two path predictions, 1.0 m and 4.0 m trailers)
/// against the same scene without one, and the frame drawn with it.
fn band(c: &mut Criterion) {
    use trailer_advisor::core::learn::LearnState;
    use trailer_advisor::overlay::StillTrailer;
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("firmware-config/default.toml");
    let Ok(config) = Config::load(&path) else {
        return;
    };
    let plain = StillState::new(Some(20.0), 5.0, -1.0);
    let prior = plain.with_trailer(StillTrailer {
        state: LearnState::Prior,
        trailer_length_m: None,
        length_sigma_m: 0.75,
        sensor_offset_sigma_rad: 3f64.to_radians(),
        learning: true,
        fault: None,
    });
    c.bench_function("scene/no_tracker", |b| {
        b.iter(|| black_box(config.still_scene(black_box(plain)).ok()))
    });
    c.bench_function("scene/band_prior", |b| {
        b.iter(|| black_box(config.still_scene(black_box(prior)).ok()))
    });
    let (Ok(scene), Some(mut fb)) = (
        config.still_scene(prior),
        buffer(800, 480, PixelFormat::Rgb565),
    ) else {
        return;
    };
    c.bench_function("frame/800x480_rgb565_band_prior", |b| {
        b.iter(|| {
            let Ok(()) = Overlay::new(black_box(&scene)).draw(&mut fb);
        })
    });
    if let Ok(without) = config.still_scene(plain) {
        let (with, without) = (FillCount::of(&scene), FillCount::of(&without));
        println!(
            "fills of the 800x480 frame: {} covering {} pixels with the prior's band, {} covering {} without it",
            with.fills, with.pixels, without.fills, without.pixels
        );
    }
}

/// A target that only counts what is drawn on it: calls to `fill_solid`
/// (and single pixels) and the pixels they cover.
#[derive(Default)]
struct FillCount {
    fills: u64,
    pixels: u64,
}

impl FillCount {
    fn of(scene: &Scene) -> Self {
        let mut count = Self::default();
        let Ok(()) = Overlay::new(scene).draw(&mut count);
        count
    }
}

impl embedded_graphics::prelude::OriginDimensions for FillCount {
    fn size(&self) -> embedded_graphics::prelude::Size {
        embedded_graphics::prelude::Size::new(800, 480)
    }
}

impl DrawTarget for FillCount {
    type Color = embedded_graphics::pixelcolor::Rgb888;
    type Error = std::convert::Infallible;

    fn draw_iter<I>(&mut self, pixels: I) -> Result<(), Self::Error>
    where
        I: IntoIterator<Item = embedded_graphics::Pixel<Self::Color>>,
    {
        for _ in pixels {
            self.fills += 1;
            self.pixels += 1;
        }
        Ok(())
    }

    fn fill_solid(
        &mut self,
        area: &embedded_graphics::primitives::Rectangle,
        _color: Self::Color,
    ) -> Result<(), Self::Error> {
        self.fills += 1;
        self.pixels += u64::from(area.size.width) * u64::from(area.size.height);
        Ok(())
    }
}

fn buffer(w: u32, h: u32, format: PixelFormat) -> Option<Framebuffer> {
    Framebuffer::new(w, h, format, Rotation::Deg0)
        .inspect_err(|e| eprintln!("{e}"))
        .ok()
}

fn bench(c: &mut Criterion) {
    let (Some(car), Some(semi)) = (
        scene("default", 20.0, 5.0),
        scene("semi-tractor", 25.0, -10.0),
    ) else {
        return;
    };
    let frames = [
        ("frame/800x480_rgb565", 800, 480, PixelFormat::Rgb565, &car),
        (
            "frame/800x480_rgb565_semi",
            800,
            480,
            PixelFormat::Rgb565,
            &semi,
        ),
        (
            "frame/1280x720_xrgb8888",
            1280,
            720,
            PixelFormat::Xrgb8888,
            &car,
        ),
    ];
    for (name, w, h, format, scene) in frames {
        let Some(mut fb) = buffer(w, h, format) else {
            return;
        };
        c.bench_function(name, |b| {
            b.iter(|| {
                let Ok(()) = Overlay::new(black_box(scene)).draw(&mut fb);
            })
        });
    }

    for (label, w, h, format) in [
        ("800x480_rgb565", 800, 480, PixelFormat::Rgb565),
        ("1280x720_xrgb8888", 1280, 720, PixelFormat::Xrgb8888),
    ] {
        let Some(mut fb) = buffer(w, h, format) else {
            return;
        };
        c.bench_function(&format!("clear/{label}"), |b| {
            b.iter(|| {
                let Ok(()) = fb.clear(black_box(palette::BACKGROUND));
            })
        });
        let mut plain = vec![0u8; fb.bytes().len()];
        c.bench_function(&format!("memset/{label}"), |b| {
            b.iter(|| plain.fill(black_box(0x5A)))
        });
        black_box(&plain);
    }

    let Some(mut fb) = buffer(800, 480, PixelFormat::Rgb565) else {
        return;
    };
    let Ok(()) = Overlay::new(&car).draw(&mut fb);
    c.bench_function("png/800x480_rgb565", |b| {
        b.iter(|| png::encode(black_box(&fb)))
    });
}

criterion_group!(benches, bench, band);
criterion_main!(benches);
