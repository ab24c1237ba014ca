//! Batch norm in training mode (SPEC §3: every convolution of the encoder and the first three
//! of the decoder are followed by one), as burn's `batch_norm_train` computes it: per-channel
//! mean and biased variance over the batch and the pixels, `y = (x - mean) / sqrt(var + eps)
//! * gamma + beta`, the running statistics moved by `momentum` towards the batch's; and its
//! backward, `dx = gamma / std * (dy - mean(dy) - xhat * mean(dy * xhat))`. The element loops
//! here are fused with the activation that follows (`act`).
//!
//! The batch statistics span every chunk of a minibatch: each chunk sums its own rows (in f32
//! per frame, then f64), and [`BnState`] adds the chunks in chunk order, so the result does
//! not depend on the thread count. The forward sums are of `x - k`, `k` the running mean (a
//! value near the batch mean), so the variance does not lose its digits to a large mean.

use super::act::Activation;

/// burn's `BatchNormConfig` defaults, which `nn::init::Init::batch_norm` keeps.
pub const EPSILON: f64 = 1e-5;
pub const MOMENTUM: f64 = 0.1;

/// One batch norm's per-channel coefficients for the current minibatch.
#[derive(Clone, Debug, Default)]
pub struct BnState {
    pub mean: Vec<f32>,
    pub inv_std: Vec<f32>,
    /// `y = x * scale + shift` (`scale = gamma / std`).
    pub scale: Vec<f32>,
    pub shift: Vec<f32>,
    /// Backward: `dx = scale * (dy - k1 - (x - mean) * k2)`, `k1 = mean(dy)`, `k2 = mean(dy *
    /// xhat) / std`.
    pub k1: Vec<f32>,
    pub k2: Vec<f32>,
    /// The gradients of gamma and beta.
    pub dgamma: Vec<f32>,
    pub dbeta: Vec<f32>,
}

/// Adds a frame's f32 sums `acc[..2c]` into `part[..2c]` and clears them.
fn spill(acc: &mut [f32], part: &mut [f64]) {
    for (p, a) in part.iter_mut().zip(acc.iter_mut()) {
        *p += f64::from(*a);
        *a = 0.0;
    }
}

/// `part[..c]` = per-channel sums of `z - k` over the rows (`c` wide, `frame_rows` a frame),
/// `part[c..2c]` = sums of its squares; `acc` is `2c` of scratch.
pub fn partial_stats(z: &[f32], k: &[f32], frame_rows: usize, part: &mut [f64], acc: &mut [f32]) {
    let c = k.len();
    let (part, acc) = (&mut part[..2 * c], &mut acc[..2 * c]);
    part.fill(0.0);
    acc.fill(0.0);
    for frame in z.chunks(frame_rows * c) {
        let (s, q) = acc.split_at_mut(c);
        for row in frame.chunks_exact(c) {
            for (((s, q), v), k) in s.iter_mut().zip(q.iter_mut()).zip(row).zip(k) {
                let d = v - k;
                *s += d;
                *q += d * d;
            }
        }
        spill(acc, part);
    }
}

/// `out = act(z * scale + shift) (+ residual)`, rows of `c`.
pub fn normalise<A: Activation>(z: &[f32], out: &mut [f32], st: &BnState, res: Option<&[f32]>) {
    let c = st.scale.len();
    let (sc, sh) = (&st.scale[..], &st.shift[..]);
    for (zr, or) in z.chunks_exact(c).zip(out.chunks_exact_mut(c)) {
        for (((o, z), s), b) in or.iter_mut().zip(zr).zip(sc).zip(sh) {
            *o = A::fwd(z * s + b);
        }
    }
    if let Some(r) = res {
        out.iter_mut().zip(r).for_each(|(o, v)| *o += v);
    }
}

/// The activation's backward through the normalised `z`: `dy = act'(y) * g` (`out` the
/// activation's output, `g` its gradient), and the partial sums `part[..c]` = sums of `dy`,
/// `part[c..2c]` = sums of `dy * xhat`; `acc` is `2c` of scratch.
#[allow(clippy::too_many_arguments)]
pub fn act_backward<A: Activation>(
    z: &[f32],
    out: &[f32],
    g: &[f32],
    dy: &mut [f32],
    st: &BnState,
    frame_rows: usize,
    part: &mut [f64],
    acc: &mut [f32],
) {
    let c = st.scale.len();
    let (part, acc) = (&mut part[..2 * c], &mut acc[..2 * c]);
    part.fill(0.0);
    acc.fill(0.0);
    let (sc, sh, mean, is) = (&st.scale[..], &st.shift[..], &st.mean[..], &st.inv_std[..]);
    let n = frame_rows * c;
    for (((zf, of), gf), df) in z
        .chunks(n)
        .zip(out.chunks(n))
        .zip(g.chunks(n))
        .zip(dy.chunks_mut(n))
    {
        let (s1, s2) = acc.split_at_mut(c);
        for (((zr, or), gr), dr) in zf
            .chunks_exact(c)
            .zip(of.chunks_exact(c))
            .zip(gf.chunks_exact(c))
            .zip(df.chunks_exact_mut(c))
        {
            let per_channel = sc.iter().zip(sh).zip(mean.iter().zip(is));
            let sums = s1.iter_mut().zip(s2.iter_mut());
            let row = zr.iter().zip(or).zip(gr.iter().zip(dr.iter_mut()));
            for ((((z, o), (g, d)), ((sc, sh), (m, is))), (s1, s2)) in
                row.zip(per_channel).zip(sums)
            {
                let v = A::bwd(z * sc + sh, *o, *g);
                *d = v;
                *s1 += v;
                *s2 += v * ((z - m) * is);
            }
        }
        spill(acc, part);
    }
}

/// `dy` (rows of the batch norm's output gradient) becomes its input gradient.
pub fn input_grad(z: &[f32], dy: &mut [f32], st: &BnState) {
    let c = st.scale.len();
    let (sc, k1, k2, mean) = (&st.scale[..], &st.k1[..], &st.k2[..], &st.mean[..]);
    for (zr, gr) in z.chunks_exact(c).zip(dy.chunks_exact_mut(c)) {
        let per_channel = sc.iter().zip(k1).zip(k2.iter().zip(mean));
        for ((z, g), ((sc, k1), (k2, m))) in zr.iter().zip(gr.iter_mut()).zip(per_channel) {
            *g = sc * (*g - k1 - (z - m) * k2);
        }
    }
}

/// Sums the chunks' `2c` partials in order into `out`.
fn sum_parts<'a>(parts: impl Iterator<Item = &'a [f64]>, c: usize, out: &mut [f64]) {
    out[..2 * c].fill(0.0);
    for p in parts {
        out[..2 * c]
            .iter_mut()
            .zip(&p[..2 * c])
            .for_each(|(a, v)| *a += v);
    }
}

impl BnState {
    pub fn new(c: usize) -> BnState {
        let z = || vec![0.0; c];
        BnState {
            mean: z(),
            inv_std: z(),
            scale: z(),
            shift: z(),
            k1: z(),
            k2: z(),
            dgamma: z(),
            dbeta: z(),
        }
    }

    /// The batch statistics from the chunks' [`partial_stats`] (taken about the running
    /// mean) over `count` values per channel; then moves the running statistics as burn
    /// does: `r = r * (1 - m) + batch * m`.
    #[allow(clippy::too_many_arguments)]
    pub fn finish_forward<'a>(
        &mut self,
        parts: impl Iterator<Item = &'a [f64]>,
        count: usize,
        gamma: &[f32],
        beta: &[f32],
        running_mean: &mut [f32],
        running_var: &mut [f32],
        sums: &mut [f64],
    ) {
        let c = self.mean.len();
        sum_parts(parts, c, sums);
        let inv_n = 1.0 / count as f64;
        let (keep, take) = ((1.0 - MOMENTUM) as f32, MOMENTUM as f32);
        for ch in 0..c {
            let d = sums[ch] * inv_n;
            let mean = f64::from(running_mean[ch]) + d;
            let var = (sums[c + ch] * inv_n - d * d).max(0.0);
            let inv_std = 1.0 / (var + EPSILON).sqrt();
            let scale = f64::from(gamma[ch]) * inv_std;
            self.mean[ch] = mean as f32;
            self.inv_std[ch] = inv_std as f32;
            self.scale[ch] = scale as f32;
            self.shift[ch] = (f64::from(beta[ch]) - mean * scale) as f32;
            running_mean[ch] = running_mean[ch] * keep + mean as f32 * take;
            running_var[ch] = running_var[ch] * keep + var as f32 * take;
        }
    }

    /// The gradients of gamma and beta and the input gradient's coefficients from the
    /// chunks' [`act_backward`] sums.
    pub fn finish_backward<'a>(
        &mut self,
        parts: impl Iterator<Item = &'a [f64]>,
        count: usize,
        sums: &mut [f64],
    ) {
        let c = self.mean.len();
        sum_parts(parts, c, sums);
        let inv_n = 1.0 / count as f64;
        for ch in 0..c {
            self.dbeta[ch] = sums[ch] as f32;
            self.dgamma[ch] = sums[c + ch] as f32;
            self.k1[ch] = (sums[ch] * inv_n) as f32;
            self.k2[ch] = (sums[c + ch] * inv_n * f64::from(self.inv_std[ch])) as f32;
        }
    }
}
