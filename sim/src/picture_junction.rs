//! The picture of one junction an episode failed: the map around the junction with the route
//! (green) and the driven trajectory (red, its entry into the junction ringed), beside the BEV
//! frames the policy saw as it entered. Diagnosis is by eye: was the route visible in time,
//! did the car turn late, the wrong way, or not at all.

use std::path::Path;

use plotters::prelude::*;

use crate::bev::{FRAME_BYTES, PALETTE};
use crate::error::SimError;
use crate::map::Map;
use crate::picture::{frame_strip, write_png};

/// Side of the map crop (m) and its scale (pixels per metre).
const CROP_M: f64 = 60.0;
const CROP_PX_PER_M: f64 = 4.0;
/// Scale of the BEV frames beside it.
const FRAME_SCALE: usize = 3;
/// Height of the caption band (pixels).
const CAPTION_H: usize = 24;

/// What one junction picture shows.
pub struct JunctionPicture<'a> {
    /// The junction's centre (the crop's centre).
    pub centre: [f64; 2],
    /// The route's centreline.
    pub route: &'a [[f64; 2]],
    /// The driven trajectory.
    pub trajectory: &'a [[f64; 2]],
    /// The car's position as it entered.
    pub entry: [f64; 2],
    /// What the policy saw then, oldest first.
    pub frames: &'a [&'a [u8; FRAME_BYTES]],
    /// A line of text under the picture.
    pub caption: &'a str,
}

/// Writes the picture (PNG) of `pic` on `map` to `out`.
pub fn write_junction_picture(
    map: &Map,
    pic: &JunctionPicture<'_>,
    out: &Path,
) -> Result<(), SimError> {
    let JunctionPicture {
        centre,
        route,
        trajectory,
        entry,
        frames,
        caption,
    } = *pic;
    let fail = |e: &dyn std::fmt::Display| SimError::Picture {
        path: out.to_path_buf(),
        message: e.to_string(),
    };
    let side = (CROP_M * CROP_PX_PER_M) as usize;
    let (fw, fh, strip) = frame_strip(frames, FRAME_SCALE);
    let (fw, fh) = (fw as usize, fh as usize);
    let w = side + 4 + fw;
    let h = side.max(fh) + CAPTION_H;
    let mut buf = vec![255u8; w * h * 3];
    let raster = map.raster();
    let x0 = centre[0] - CROP_M / 2.0;
    let y1 = centre[1] + CROP_M / 2.0;
    for py in 0..side {
        for px in 0..side {
            let x = x0 + (px as f64 + 0.5) / CROP_PX_PER_M;
            let y = y1 - (py as f64 + 0.5) / CROP_PX_PER_M;
            let c = PALETTE[raster.class_at(x, y) as usize];
            buf[(py * w + px) * 3..][..3].copy_from_slice(&c);
        }
    }
    for y in 0..fh {
        let dst = (y * w + side + 4) * 3;
        buf[dst..dst + fw * 3].copy_from_slice(&strip[y * fw * 3..(y + 1) * fw * 3]);
    }
    let to_px = |p: [f64; 2]| -> (i32, i32) {
        (
            ((p[0] - x0) * CROP_PX_PER_M) as i32,
            ((y1 - p[1]) * CROP_PX_PER_M) as i32,
        )
    };
    let near =
        |p: &&[f64; 2]| (p[0] - centre[0]).abs() < CROP_M && (p[1] - centre[1]).abs() < CROP_M;
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w as u32, h as u32)).into_drawing_area();
        let (map_area, _) = root.split_horizontally(side as u32);
        let (map_area, _) = map_area.split_vertically(side as u32);
        let pts: Vec<(i32, i32)> = route.iter().filter(near).map(|&p| to_px(p)).collect();
        map_area
            .draw(&PathElement::new(pts, RGBColor(0, 200, 0).stroke_width(3)))
            .map_err(|e| fail(&e))?;
        let pts: Vec<(i32, i32)> = trajectory.iter().filter(near).map(|&p| to_px(p)).collect();
        map_area
            .draw(&PathElement::new(
                pts,
                RGBColor(235, 40, 40).stroke_width(2),
            ))
            .map_err(|e| fail(&e))?;
        map_area
            .draw(&Circle::new(
                to_px(entry),
                6,
                RGBColor(255, 220, 0).stroke_width(2),
            ))
            .map_err(|e| fail(&e))?;
        let style = TextStyle::from(("sans-serif", 15).into_font()).color(&BLACK);
        root.draw(&Text::new(
            caption.to_string(),
            (4, (side.max(fh) + 4) as i32),
            style,
        ))
        .map_err(|e| fail(&e))?;
        root.present().map_err(|e| fail(&e))?;
    }
    write_png(out, w as u32, h as u32, &buf)
}
