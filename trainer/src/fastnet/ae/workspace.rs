//! Every buffer one chunk of a minibatch needs for the autoencoder's forward and backward
//! passes, allocated once for at most `cap` frames and reused: a training step allocates
//! nothing.

use super::conv::out_side;
use super::convt::ConvT;
use super::layout::{AeLayout, Op};

pub struct ChunkWs {
    /// Frames in the current chunk.
    pub n: usize,
    /// `a[k]`: activation `k` (unit `k`'s input), HWC per frame; `a[0]` stays empty (the
    /// frames are read as bytes).
    pub a: Vec<Vec<f32>>,
    /// `z[u]`: unit `u`'s linear output (before batch norm and activation).
    pub z: Vec<Vec<f32>>,
    /// `g[k]`: the loss's gradient with respect to `a[k]` (`g[0]` stays empty).
    pub g: Vec<Vec<f32>>,
    /// The gradient with respect to the unit's `z` being worked on (the largest `z`).
    pub dz: Vec<f32>,
    /// The stem's input windows, kept for its weight gradient.
    pub cols: Vec<f32>,
    /// The transposed convolutions' per-tap scratch (the largest).
    pub tcols: Vec<f32>,
    /// The gradient of a swapped 3x3 weight (`Unit::swapped_weight`), before it goes back
    /// into burn's order in `grad`.
    pub dsw: Vec<f32>,
    /// This chunk's per-channel sums for the batch norm being worked on, and one frame's.
    pub part: Vec<f64>,
    pub acc: Vec<f32>,
    /// This chunk's loss: the sum over its frames of each frame's weighted mean square.
    pub loss: f64,
    /// This chunk's parameter gradient (layout order; batch-norm entries stay zero).
    pub grad: Vec<f32>,
}

impl ChunkWs {
    pub fn new(l: &AeLayout, cap: usize) -> ChunkWs {
        let z = |n: usize| vec![0.0f32; n * cap];
        let mut a = vec![Vec::new()];
        let mut zs = Vec::new();
        let (mut dz, mut tcols, mut cols, mut dsw, mut part) = (0, 0, 0, 0, 0);
        for u in &l.units {
            a.push(z(u.out_len()));
            zs.push(z(u.out_len()));
            dz = dz.max(u.out_len());
            part = part.max(2 * u.c_out);
            if let Some((_, shape)) = u.swapped_weight() {
                dsw = dsw.max(shape.iter().product());
            }
            match u.op {
                Op::Stem { .. } => cols = out_side(u.hw_in, 2).pow(2) * u.c_in * 9,
                Op::ConvT { .. } => {
                    let t = ConvT {
                        n: cap,
                        h: u.hw_in,
                        cin: u.c_in,
                        cout: u.c_out,
                    };
                    tcols = tcols.max(t.cols_len());
                }
                Op::Depthwise { .. } | Op::Pointwise { .. } | Op::Dense { .. } => {}
            }
        }
        let mut g: Vec<Vec<f32>> = a.iter().map(|v| vec![0.0; v.len()]).collect();
        g[0] = Vec::new();
        ChunkWs {
            n: 0,
            a,
            z: zs,
            g,
            dz: z(dz),
            cols: z(cols),
            tcols: vec![0.0; tcols],
            dsw: vec![0.0; dsw],
            part: vec![0.0; part],
            acc: vec![0.0; part],
            loss: 0.0,
            grad: vec![0.0; l.n_params],
        }
    }
}
