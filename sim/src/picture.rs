//! Pictures: the map with every route coloured by category and labelled, and
//! BEV frames, as PNG. Files are written to a temporary name and renamed, so
//! a failed write never leaves half a picture.

use std::path::Path;

use plotters::prelude::*;

use crate::bev::{BEV_SIZE, FRAME_BYTES, PALETTE};
use crate::error::SimError;
use crate::map::{Map, RASTER_M_PER_CELL};
use crate::route::{RouteCategory, RouteSet};

/// Map picture scale (pixels per metre).
pub const MAP_PX_PER_M: f64 = 2.0;

/// The colour each category is drawn in.
pub fn category_rgb(c: RouteCategory) -> [u8; 3] {
    match c {
        RouteCategory::FullRoute => [220, 30, 30],
        RouteCategory::TrainingSection => [250, 200, 0],
        RouteCategory::Straight => [30, 110, 255],
        RouteCategory::OneTurn => [255, 130, 0],
        RouteCategory::MultiTurn => [190, 40, 220],
    }
}

fn pic_err(path: &Path, e: impl std::fmt::Display) -> SimError {
    SimError::Picture {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// The map's semantic raster as an RGB image at [`MAP_PX_PER_M`], with `extra_rows` of
/// black below it (for a legend), and the world-to-pixel transform. Pictures that draw on the
/// map (routes, driven trajectories) start from this.
pub struct MapImage {
    pub width: u32,
    /// Height of the map part (without the extra rows).
    pub height: u32,
    pub rgb: Vec<u8>,
    x0: f64,
    y0: f64,
}

impl MapImage {
    pub fn new(map: &Map, extra_rows: u32) -> MapImage {
        let r = map.raster();
        let step = 1.0 / MAP_PX_PER_M;
        let (w, h) = (
            (r.width as f64 * RASTER_M_PER_CELL / step) as u32,
            (r.height as f64 * RASTER_M_PER_CELL / step) as u32,
        );
        let mut rgb = vec![0u8; (w * (h + extra_rows) * 3) as usize];
        // Image row 0 is the north edge.
        for py in 0..h {
            for px in 0..w {
                let x = r.x0 + (f64::from(px) + 0.5) * step;
                let y = r.y0 + (f64::from(h - 1 - py) + 0.5) * step;
                let c = PALETTE[r.class_at(x, y) as usize];
                let i = ((py * w + px) * 3) as usize;
                rgb[i..i + 3].copy_from_slice(&c);
            }
        }
        MapImage {
            width: w,
            height: h,
            rgb,
            x0: r.x0,
            y0: r.y0,
        }
    }

    /// World metres to image pixels.
    pub fn to_px(&self, p: [f64; 2]) -> (i32, i32) {
        let step = 1.0 / MAP_PX_PER_M;
        (
            ((p[0] - self.x0) / step) as i32,
            (f64::from(self.height) - (p[1] - self.y0) / step) as i32,
        )
    }
}

/// Draws `map` (its semantic raster) with every route of `routes` on it:
/// a line per route in its category's colour, a dot at the start, a ring at
/// the goal, and the route's name beside its start. Writes a PNG to `out`.
pub fn draw_map(map: &Map, routes: &RouteSet, out: &Path) -> Result<(), SimError> {
    let legend_h = 28u32;
    let mut img = MapImage::new(map, legend_h);
    let (w, h) = (img.width, img.height);
    let mut buf = std::mem::take(&mut img.rgb);
    let to_px = |p: [f64; 2]| img.to_px(p);
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h + legend_h)).into_drawing_area();
        // Training sections over route A, test routes over both.
        let mut order: Vec<_> = routes.routes().iter().collect();
        order.sort_by_key(|r| match r.category {
            RouteCategory::FullRoute => 0,
            RouteCategory::TrainingSection => 1,
            _ => 2,
        });
        let font = ("sans-serif", 16).into_font();
        for route in &order {
            let [cr, cg, cb] = category_rgb(route.category);
            let colour = RGBColor(cr, cg, cb);
            let width = if route.category == RouteCategory::FullRoute {
                6
            } else {
                2
            };
            let pts: Vec<(i32, i32)> = route.path.points().iter().map(|&p| to_px(p)).collect();
            root.draw(&PathElement::new(pts, colour.stroke_width(width)))
                .map_err(|e| pic_err(out, e))?;
            let s = to_px(route.path.point(0));
            let g = to_px(route.goal);
            root.draw(&Circle::new(s, 4, colour.filled()))
                .map_err(|e| pic_err(out, e))?;
            root.draw(&Circle::new(g, 5, colour.stroke_width(2)))
                .map_err(|e| pic_err(out, e))?;
            // Label just off the start: left of travel, training sections right
            // (B1 starts where A does).
            let t = route.path.tangent(0);
            let side = if route.category == RouteCategory::TrainingSection {
                -8.0
            } else {
                8.0
            };
            let p0 = route.path.point(0);
            let at = to_px([p0[0] - t[1] * side, p0[1] + t[0] * side]);
            let style = TextStyle::from(font.clone()).color(&WHITE);
            root.draw(&Text::new(route.name.clone(), (at.0 - 5, at.1 - 8), style))
                .map_err(|e| pic_err(out, e))?;
        }
        let cats = [
            RouteCategory::FullRoute,
            RouteCategory::TrainingSection,
            RouteCategory::Straight,
            RouteCategory::OneTurn,
            RouteCategory::MultiTurn,
        ];
        let title = format!("{} ({} routes)", map.name(), routes.routes().len());
        let style = TextStyle::from(font.clone()).color(&WHITE);
        root.draw(&Text::new(title, (6, h as i32 + 6), style))
            .map_err(|e| pic_err(out, e))?;
        let mut x = 170;
        for c in cats {
            let [cr, cg, cb] = category_rgb(c);
            root.draw(&Rectangle::new(
                [(x, h as i32 + 8), (x + 14, h as i32 + 20)],
                RGBColor(cr, cg, cb).filled(),
            ))
            .map_err(|e| pic_err(out, e))?;
            let style = TextStyle::from(font.clone()).color(&WHITE);
            root.draw(&Text::new(c.name(), (x + 18, h as i32 + 6), style))
                .map_err(|e| pic_err(out, e))?;
            x += 26 + 8 * c.name().len() as i32;
        }
        root.present().map_err(|e| pic_err(out, e))?;
    }
    write_png(out, w, h + legend_h, &buf)
}

/// Writes one BEV frame (64x64 HWC RGB8) as a PNG.
pub fn write_frame_png(frame: &[u8; FRAME_BYTES], path: &Path) -> Result<(), SimError> {
    write_png(path, BEV_SIZE as u32, BEV_SIZE as u32, &frame[..])
}

/// Writes RGB8 pixels as a PNG through a temporary file and a rename.
pub fn write_png(path: &Path, w: u32, h: u32, rgb: &[u8]) -> Result<(), SimError> {
    let tmp = path.with_extension("png.tmp");
    let result = (|| -> Result<(), Box<dyn std::error::Error>> {
        let file = std::fs::File::create(&tmp)?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header()?;
        wr.write_image_data(rgb)?;
        wr.finish()?;
        std::fs::rename(&tmp, path)?;
        Ok(())
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        pic_err(path, e)
    })
}

/// BEV frames side by side, each scaled up `scale` times with a 2-pixel
/// white gutter: `(width, height, rgb)`. What a policy saw, made big enough
/// to look at.
pub fn frame_strip(frames: &[&[u8; FRAME_BYTES]], scale: usize) -> (u32, u32, Vec<u8>) {
    let side = BEV_SIZE * scale;
    let gap = 2;
    let w = frames.len() * (side + gap) + gap;
    let h = side + 2 * gap;
    let mut rgb = vec![255u8; w * h * 3];
    for (i, f) in frames.iter().enumerate() {
        let x0 = gap + i * (side + gap);
        for y in 0..side {
            for x in 0..side {
                let src = ((y / scale) * BEV_SIZE + x / scale) * 3;
                let dst = ((gap + y) * w + x0 + x) * 3;
                rgb[dst..dst + 3].copy_from_slice(&f[src..src + 3]);
            }
        }
    }
    (w as u32, h as u32, rgb)
}
