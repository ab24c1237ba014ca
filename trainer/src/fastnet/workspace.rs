//! Every buffer one chunk of a batch needs for a forward and a backward pass, allocated once
//! for at most `cap` samples and reused: the update allocates nothing per minibatch.

use super::layout::HeadLayout;

pub struct Workspace {
    pub cap: usize,
    /// Samples in the current chunk.
    pub b: usize,
    /// `x[0]`: the latents `[b, stack, latent]`; `x[i + 1]`: temporal layer i's output.
    pub x: Vec<Vec<f32>>,
    /// Temporal layer i's windows `[b * t_out, k * c_in]`.
    pub col: Vec<Vec<f32>>,
    /// The scalars `[b, 5]`, their MLPs' hidden `[b, 5, hidden]` and outputs `[b, 5, out]`.
    pub s: Vec<f32>,
    pub h: Vec<f32>,
    pub o: Vec<f32>,
    /// `[pooled | scalar fusion]`, `[b, pooled + scalar_fusion]`.
    pub cat: Vec<f32>,
    pub feat: Vec<f32>,
    pub pi: Vec<Vec<f32>>,
    pub vf: Vec<Vec<f32>>,
    pub logits: Vec<f32>,
    pub value: Vec<f32>,
    // Gradients of the activations above (same shapes).
    pub dx: Vec<Vec<f32>>,
    pub dcol: Vec<Vec<f32>>,
    pub dh: Vec<f32>,
    pub d_o: Vec<f32>,
    pub dcat: Vec<f32>,
    pub dfeat: Vec<f32>,
    pub dfeat_vf: Vec<f32>,
    pub dpi: Vec<Vec<f32>>,
    pub dvf: Vec<Vec<f32>>,
    pub dlogits: Vec<f32>,
    pub dvalue: Vec<f32>,
    /// This chunk's parameter gradient (layout order).
    pub grad: Vec<f32>,
}

impl Workspace {
    pub fn new(l: &HeadLayout, cap: usize) -> Workspace {
        let z = |n: usize| vec![0.0f32; n * cap];
        let mut x = vec![z(l.stack * l.latent)];
        let mut col = Vec::new();
        for t in &l.temporal {
            col.push(z(t.t_out * t.dense.inp));
            x.push(z(t.t_out * t.dense.out));
        }
        let acts = |ls: &[super::layout::Dense]| ls.iter().map(|d| z(d.out)).collect::<Vec<_>>();
        let cat_w = l.fusion.inp;
        Workspace {
            cap,
            b: 0,
            dx: x.iter().map(|v| vec![0.0; v.len()]).collect(),
            dcol: col.iter().map(|v| vec![0.0; v.len()]).collect(),
            x,
            col,
            s: z(5),
            h: z(5 * l.s_hidden),
            o: z(5 * l.s_out),
            cat: z(cat_w),
            feat: z(l.fusion.out),
            pi: acts(&l.pi),
            vf: acts(&l.vf),
            logits: z(l.n_actions),
            value: z(1),
            dh: z(5 * l.s_hidden),
            d_o: z(5 * l.s_out),
            dcat: z(cat_w),
            dfeat: z(l.fusion.out),
            dfeat_vf: z(l.fusion.out),
            dpi: acts(&l.pi),
            dvf: acts(&l.vf),
            dlogits: z(l.n_actions),
            dvalue: z(1),
            grad: vec![0.0; l.len],
        }
    }

    /// Copies `b` observations in: latents `[b, stack * latent]` and scalars.
    pub fn load(&mut self, latents: &[f32], scalars: &[[f32; 5]]) {
        let b = scalars.len();
        assert!(
            b <= self.cap,
            "chunk of {b} samples, workspace for {}",
            self.cap
        );
        self.b = b;
        self.x[0][..latents.len()].copy_from_slice(latents);
        for (d, s) in self.s.chunks_exact_mut(5).zip(scalars) {
            d.copy_from_slice(s);
        }
    }
}
