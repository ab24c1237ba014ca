//! The observation frame: a 64x64 RGB bird's-eye view, ego-centred and
//! heading-up, sampled from the map's semantic raster.
//!
//! Layout: row 0 is the far end ahead of the car, column 0 its left; the body
//! centre sits at the image centre (between pixels 31 and 32 on both axes).
//! [`BEV_M_PER_PX`] metres per pixel, so the frame spans 32 m x 32 m.
//!
//! Colours (RGB), in drawing order:
//! - off road `(0, 0, 0)`, sidewalk/curb `(70, 70, 110)`, road `(128, 128, 128)`,
//!   lane marking `(255, 255, 255)` (from the raster);
//! - the route ahead, [`ROUTE_AHEAD_M`] of it, `(0, 220, 0)`: a band along
//!   the route lane's centre, the lane's width less [`ROUTE_EDGE_MARGIN_M`] on
//!   each side (so the lane markings stay visible beside it), at least
//!   [`ROUTE_MIN_WIDTH_M`] wide;
//! - the ego footprint `(230, 30, 30)`.
//!
//! Why a band and not the centreline: a one-pixel line is about 30 of the
//! frame's 12,288 values, so an autoencoder trained with MSE drops it and the
//! policy, on the frozen encoder's latents, never learns which exit a
//! junction turn takes. CARLA's BEV renderers draw the route as wide as the
//! lane for the same reason.

use crate::map::{Raster, LAYERED, RASTER_M_PER_CELL};
use crate::track::RoutePath;

/// Frame side (pixels).
pub const BEV_SIZE: usize = 64;
/// Bytes in one frame (HWC, RGB8).
pub const FRAME_BYTES: usize = BEV_SIZE * BEV_SIZE * 3;
/// Metres per pixel.
pub const BEV_M_PER_PX: f64 = 0.5;
/// How much of the route ahead is drawn (m).
pub const ROUTE_AHEAD_M: f64 = 20.0;
/// The route band leaves this much of the lane free on each side (m).
pub const ROUTE_EDGE_MARGIN_M: f64 = 0.5;
/// The narrowest route band (m), for narrow lanes.
pub const ROUTE_MIN_WIDTH_M: f64 = 1.5;
/// Sample spacing of the band, along and across the route (m): half a
/// pixel, so every pixel whose centre is inside the band gets a sample.
const ROUTE_SAMPLE_M: f64 = BEV_M_PER_PX / 2.0;

/// Colours by raster class byte (0 off road, 1 sidewalk, 2 road, 3 marking).
pub const PALETTE: [[u8; 3]; 4] = [[0, 0, 0], [70, 70, 110], [128, 128, 128], [255, 255, 255]];
/// RGB of four consecutive pixels for every quadruple of classes (2 bits
/// each, first pixel in the low bits): 3 KiB, built at compile time.
const QUADS: [[u8; 12]; 256] = {
    let mut t = [[0u8; 12]; 256];
    let mut key = 0;
    while key < 256 {
        let mut p = 0;
        while p < 4 {
            let c = PALETTE[(key >> (2 * p)) & 3];
            t[key][p * 3] = c[0];
            t[key][p * 3 + 1] = c[1];
            t[key][p * 3 + 2] = c[2];
            p += 1;
        }
        key += 1;
    }
    t
};
/// The route ahead.
pub const ROUTE_RGB: [u8; 3] = [0, 220, 0];
/// The ego car.
pub const EGO_RGB: [u8; 3] = [230, 30, 30];

/// One frame, HWC RGB8.
pub type Frame = Box<[u8; FRAME_BYTES]>;

/// A zeroed frame on the heap.
pub fn blank_frame() -> Frame {
    vec![0u8; FRAME_BYTES]
        .into_boxed_slice()
        .try_into()
        .expect("FRAME_BYTES long")
}

/// World point of pixel (row, col)'s centre for a car at `pos` heading `yaw`.
pub fn pixel_to_world(pos: [f64; 2], yaw: f64, row: usize, col: usize) -> [f64; 2] {
    let half = BEV_SIZE as f64 / 2.0 - 0.5;
    let fwd = (half - row as f64) * BEV_M_PER_PX;
    let right = (col as f64 - half) * BEV_M_PER_PX;
    let (s, c) = crate::math::sin_cos(yaw);
    [pos[0] + fwd * c + right * s, pos[1] + fwd * s - right * c]
}

/// Pixel (row, col) holding world point `p`, if it is in the frame.
pub fn world_to_pixel(pos: [f64; 2], yaw: f64, p: [f64; 2]) -> Option<(usize, usize)> {
    let (s, c) = crate::math::sin_cos(yaw);
    pixel_of(pos, s, c, p)
}

/// [`world_to_pixel`] with the heading's sine and cosine already taken.
#[inline]
fn pixel_of(pos: [f64; 2], s: f64, c: f64, p: [f64; 2]) -> Option<(usize, usize)> {
    let (dx, dy) = (p[0] - pos[0], p[1] - pos[1]);
    let fwd = dx * c + dy * s;
    let right = dx * s - dy * c;
    let half = BEV_SIZE as f64 / 2.0;
    let row = half - fwd / BEV_M_PER_PX;
    let col = half + right / BEV_M_PER_PX;
    // Range test first, so truncation toward zero is the floor.
    if row >= 0.0 && col >= 0.0 && row < BEV_SIZE as f64 && col < BEV_SIZE as f64 {
        Some((row as usize, col as usize))
    } else {
        None
    }
}

/// Reference renderer of the raster layer for a car at height `z` (m): one
/// `class_at_height` per pixel, in f64.
pub fn render_raster_reference(
    raster: &Raster,
    pos: [f64; 2],
    z: f64,
    yaw: f64,
    out: &mut [u8; FRAME_BYTES],
) {
    for r in 0..BEV_SIZE {
        for c in 0..BEV_SIZE {
            let w = pixel_to_world(pos, yaw, r, c);
            let rgb = PALETTE[raster.class_at_height(w[0], w[1], z) as usize];
            out[(r * BEV_SIZE + c) * 3..][..3].copy_from_slice(&rgb);
        }
    }
}

/// Fixed-point (32.16) incremental renderer of the raster layer: two adds,
/// two shifts and one table read per pixel. Agrees with
/// [`render_raster_reference`] except where a pixel centre falls within
/// rounding of a cell edge (tested). Where an overpass crosses a street it
/// shows the level nearest the car's height `z` (m), so a car on the street
/// does not see the bridge's kerbs across its lane, nor one on the bridge the
/// street's markings.
pub fn render_raster(
    raster: &Raster,
    pos: [f64; 2],
    z: f64,
    yaw: f64,
    out: &mut [u8; FRAME_BYTES],
) {
    const ONE: f64 = 65536.0;
    let scale = ONE / RASTER_M_PER_CELL;
    let p00 = pixel_to_world(pos, yaw, 0, 0);
    let (s, c) = crate::math::sin_cos(yaw);
    let u00 = ((p00[0] - raster.x0) * scale).round() as i64;
    let v00 = ((p00[1] - raster.y0) * scale).round() as i64;
    // One column right = +right vector; one row down = -forward vector.
    let du_c = (BEV_M_PER_PX * s * scale).round() as i64;
    let dv_c = (-BEV_M_PER_PX * c * scale).round() as i64;
    let du_r = (-BEV_M_PER_PX * c * scale).round() as i64;
    let dv_r = (-BEV_M_PER_PX * s * scale).round() as i64;
    let (w, h) = (raster.width as u64, raster.height as u64);
    let cells = &raster.cells[..];
    let n = BEV_SIZE as i64 - 1;
    // The samples are an affine image of a square: if its four corners are
    // in the raster, every sample is, and the per-pixel test can go.
    let inside = [(0, 0), (0, n), (n, 0), (n, n)].iter().all(|&(r, col)| {
        let u = (u00 + col * du_c + r * du_r) >> 16;
        let v = (v00 + col * dv_c + r * dv_r) >> 16;
        (u as u64) < w && (v as u64) < h
    });
    let (mut ur, mut vr) = (u00, v00);
    for row in out.chunks_exact_mut(BEV_SIZE * 3) {
        let (mut u, mut v) = (ur, vr);
        // Four pixels at a time: their classes (2 bits each) index a table of
        // every class quadruple's 12 RGB bytes, one lookup and one store.
        for quad in row.chunks_exact_mut(12) {
            let mut key = 0usize;
            for p in 0..4 {
                let index = if inside {
                    Some(((v >> 16) as u64 * w + (u >> 16) as u64) as usize)
                } else {
                    // Negative coordinates wrap to huge u64s and fail the bound too.
                    let (iu, iv) = ((u >> 16) as u64, (v >> 16) as u64);
                    (iu < w && iv < h).then(|| (iv * w + iu) as usize)
                };
                let class = match index {
                    Some(i) if cells[i] == LAYERED => raster.resolve(i, Some(z)),
                    Some(i) => cells[i],
                    None => 0,
                };
                key |= usize::from(class & 3) << (2 * p);
                u += du_c;
                v += dv_c;
            }
            quad.copy_from_slice(&QUADS[key]);
        }
        ur += du_r;
        vr += dv_r;
    }
}

/// Pixels covered by a car of `length` x `width` metres at the centre.
pub fn ego_pixels(length: f64, width: f64) -> Vec<usize> {
    let half = BEV_SIZE as f64 / 2.0 - 0.5;
    let mut px = Vec::new();
    for r in 0..BEV_SIZE {
        for c in 0..BEV_SIZE {
            let fwd = (half - r as f64) * BEV_M_PER_PX;
            let right = (c as f64 - half) * BEV_M_PER_PX;
            if fwd.abs() <= length / 2.0 && right.abs() <= width / 2.0 {
                px.push(r * BEV_SIZE + c);
            }
        }
    }
    px
}

/// Draws the route ahead (from arc length `s`, walking from segment `hint`)
/// and the ego pixels over a rendered raster layer.
pub fn draw_overlays(
    out: &mut [u8; FRAME_BYTES],
    path: &RoutePath,
    hint: usize,
    s: f64,
    pos: [f64; 2],
    yaw: f64,
    ego: &[usize],
) {
    let (sn, cs) = crate::math::sin_cos(yaw);
    path.walk_with(hint, s, ROUTE_AHEAD_M, ROUTE_SAMPLE_M, |p, t, width| {
        let half = ((width - 2.0 * ROUTE_EDGE_MARGIN_M).max(ROUTE_MIN_WIDTH_M)) / 2.0;
        // Left normal of the travel direction.
        let n = [-t[1], t[0]];
        let k = (half / ROUTE_SAMPLE_M).floor() as i32;
        for j in -k..=k {
            let d = f64::from(j) * ROUTE_SAMPLE_M;
            let q = [p[0] + n[0] * d, p[1] + n[1] * d];
            if let Some((r, c)) = pixel_of(pos, sn, cs, q) {
                out[(r * BEV_SIZE + c) * 3..][..3].copy_from_slice(&ROUTE_RGB);
            }
        }
    });
    for &i in ego {
        out[i * 3..][..3].copy_from_slice(&EGO_RGB);
    }
}
