//! What the reconstructions keep: route pixels (their loss weight and their recall) and the
//! pictures of frames beside their reconstructions.

use super::*;
pub(super) fn is_route(px: &[u8]) -> bool {
    px == sim::bev::ROUTE_RGB
}

/// The loss weight of an RGB pixel: `route_weight` on the route, 1 elsewhere.
pub(crate) fn pixel_weight(px: &[u8], route_weight: f32) -> f32 {
    if is_route(px) {
        route_weight
    } else {
        1.0
    }
}

/// Loss weights `[B, 3, 64, 64]`: `route_weight` on route pixels, 1 elsewhere.
pub(super) fn route_weights(frames: &[&[u8]], route_weight: f32, dev: &Device) -> Tensor<4> {
    let mut v = Vec::with_capacity(frames.len() * FRAME_LEN);
    for f in frames {
        for px in f.chunks_exact(3) {
            v.extend([pixel_weight(px, route_weight); 3]);
        }
    }
    Tensor::<4>::from_data(TensorData::new(v, [frames.len(), 64, 64, 3]), dev).permute([0, 3, 1, 2])
}

/// The colours a BEV frame is drawn in (`sim::bev`): raster classes, route, ego.
const FRAME_COLOURS: [[u8; 3]; 6] = [
    sim::bev::PALETTE[0],
    sim::bev::PALETTE[1],
    sim::bev::PALETTE[2],
    sim::bev::PALETTE[3],
    sim::bev::ROUTE_RGB,
    sim::bev::EGO_RGB,
];

/// Index into [`FRAME_COLOURS`] of the colour nearest `rgb` (values in [0, 1]).
pub(super) fn nearest_colour(rgb: [f32; 3]) -> usize {
    let d = |c: &[u8; 3]| -> f32 {
        (0..3)
            .map(|k| (rgb[k] * 255.0 - f32::from(c[k])).powi(2))
            .sum()
    };
    (0..FRAME_COLOURS.len())
        .min_by(|&a, &b| d(&FRAME_COLOURS[a]).total_cmp(&d(&FRAME_COLOURS[b])))
        .expect("non-empty palette")
}

/// How many route pixels the reconstructions keep.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RouteRecall {
    /// Route pixels in the input frames.
    pub route_px: u64,
    /// Of those, reconstructed nearest the route colour.
    pub kept: u64,
}

impl RouteRecall {
    /// `kept / route_px` (1 when there is no route pixel).
    pub fn recall(&self) -> f64 {
        if self.route_px == 0 {
            1.0
        } else {
            self.kept as f64 / self.route_px as f64
        }
    }

    pub(super) fn add(&mut self, frame: &[u8], recon_hwc: &[f32]) {
        for (px, r) in frame.chunks_exact(3).zip(recon_hwc.chunks_exact(3)) {
            if is_route(px) {
                self.route_px += 1;
                if nearest_colour([r[0], r[1], r[2]]) == 4 {
                    self.kept += 1;
                }
            }
        }
    }
}

/// Reconstructions of `frames` as HWC floats, one `FRAME_LEN` block per frame.
fn reconstruct(model: &Autoencoder, frames: &[&[u8]]) -> Vec<f32> {
    let m = model.valid();
    let dev = crate::nn::infer_device();
    let mut out = Vec::with_capacity(frames.len() * FRAME_LEN);
    for chunk in frames.chunks(64) {
        let x = frames_to_tensor(chunk, [64, 64, 3], &dev);
        out.extend(to_vec(
            m.decoder
                .forward(m.encoder.forward(x))
                .permute([0, 2, 3, 1]),
        ));
    }
    out
}

/// Route recall of `model` on `frames`.
pub fn route_recall(model: &Autoencoder, frames: &[&[u8; FRAME_LEN]]) -> RouteRecall {
    let refs: Vec<&[u8]> = frames.iter().map(|f| f.as_slice()).collect();
    let recon = reconstruct(model, &refs);
    let mut rr = RouteRecall::default();
    for (f, r) in refs.iter().zip(recon.chunks_exact(FRAME_LEN)) {
        rr.add(f, r);
    }
    rr
}

/// Writes `frames` (top row) above their reconstructions (middle row) and what became of the
/// route (bottom row: green where the reconstruction keeps a route pixel, magenta where it loses
/// it, the frame dimmed elsewhere) as a PNG.
pub fn write_reconstructions(
    path: &Path,
    model: &Autoencoder,
    frames: &[&[u8]],
) -> std::io::Result<()> {
    let r = reconstruct(model, frames);
    let n = frames.len();
    let (w, h) = (n * 66, 3 * 66);
    let mut img = vec![255u8; w * h * 3];
    for (i, f) in frames.iter().enumerate() {
        let rec = &r[i * FRAME_LEN..(i + 1) * FRAME_LEN];
        for y in 0..64 {
            for xx in 0..64 {
                let src = (y * 64 + xx) * 3;
                let at = |row: usize| ((row * 66 + 1 + y) * w + i * 66 + 1 + xx) * 3;
                let rgb = [rec[src], rec[src + 1], rec[src + 2]];
                let route = is_route(&f[src..src + 3]);
                let kept = nearest_colour(rgb) == 4;
                let fate = match (route, kept) {
                    (true, true) => [0, 220, 0],
                    (true, false) => [230, 0, 230],
                    _ => [f[src] / 3, f[src + 1] / 3, f[src + 2] / 3],
                };
                for c in 0..3 {
                    img[at(0) + c] = f[src + c];
                    img[at(1) + c] = (rgb[c].clamp(0.0, 1.0) * 255.0).round() as u8;
                    img[at(2) + c] = fate[c];
                }
            }
        }
    }
    write_png(path, w as u32, h as u32, &img)
}

/// An RGB8 PNG through a temp file and rename.
pub fn write_png(path: &Path, w: u32, h: u32, rgb: &[u8]) -> std::io::Result<()> {
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header().map_err(std::io::Error::other)?;
        wr.write_image_data(rgb).map_err(std::io::Error::other)?;
    }
    crate::checkpoint::write_atomic(path, &bytes)
}
