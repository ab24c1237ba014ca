//! Where each parameter of the policy/value head lives in one flat `f32` vector, in the order
//! burn's module visitor walks [`Head`] (so a flat vector converts to and from burn exactly),
//! and the activation sizes of every layer for a batch.

use crate::arch::ArchSpec;
use crate::nn::{to_vec, Head};
use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::prelude::*;

/// A dense layer `y = x @ w + b`: `w` is `[inp, out]` row-major (burn's `Linear` layout).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Dense {
    pub w: usize,
    pub b: usize,
    pub inp: usize,
    pub out: usize,
}

/// A Conv1D layer as a dense layer over windows of `k` consecutive time steps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Temporal {
    pub dense: Dense,
    pub k: usize,
    pub t_in: usize,
    pub c_in: usize,
    pub t_out: usize,
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct HeadLayout {
    pub stack: usize,
    pub latent: usize,
    pub temporal: Vec<Temporal>,
    /// The five scalar MLPs: `w1`/`b1` `[5, hidden]`, `w2` `[5, hidden, out]`, `b2` `[5, out]`.
    pub s_hidden: usize,
    pub s_out: usize,
    pub w1: usize,
    pub b1: usize,
    pub w2: usize,
    pub b2: usize,
    pub scalar_fusion: Dense,
    pub fusion: Dense,
    pub pi: Vec<Dense>,
    pub pi_out: Dense,
    pub vf: Vec<Dense>,
    pub vf_out: Dense,
    pub n_actions: usize,
    /// Floats in the flat vector.
    pub len: usize,
    /// Every tensor's shape in visit order (checked against burn's).
    pub shapes: Vec<Vec<usize>>,
}

struct Alloc {
    at: usize,
    shapes: Vec<Vec<usize>>,
}

impl Alloc {
    fn take(&mut self, shape: &[usize]) -> usize {
        let o = self.at;
        self.at += shape.iter().product::<usize>();
        self.shapes.push(shape.to_vec());
        o
    }

    fn dense(&mut self, inp: usize, out: usize) -> Dense {
        let w = self.take(&[inp, out]);
        let b = self.take(&[out]);
        Dense { w, b, inp, out }
    }
}

impl HeadLayout {
    /// Scalar `k`'s second layer (hidden -> out): the five share one `[5][out][hidden]` block.
    pub fn scalar_out(&self, k: usize) -> Dense {
        Dense {
            w: self.w2 + k * self.s_hidden * self.s_out,
            b: self.b2 + k * self.s_out,
            inp: self.s_hidden,
            out: self.s_out,
        }
    }

    pub fn new(arch: &ArchSpec, n_actions: usize) -> HeadLayout {
        let mut a = Alloc {
            at: 0,
            shapes: Vec::new(),
        };
        let (stack, latent) = (arch.stack as usize, arch.latent as usize);
        let (mut t, mut c) = (stack, latent);
        let mut temporal = Vec::new();
        for &(out, k) in &arch.temporal {
            let k = k as usize;
            let dense = a.dense(k * c, out as usize);
            temporal.push(Temporal {
                dense,
                k,
                t_in: t,
                c_in: c,
                t_out: t + 1 - k,
            });
            t = t + 1 - k;
            c = out as usize;
        }
        let (sh, so) = (arch.scalar_hidden as usize, arch.scalar_out as usize);
        let w1 = a.take(&[5, sh]);
        let b1 = a.take(&[5, sh]);
        let w2 = a.take(&[5, sh, so]);
        let b2 = a.take(&[5, so]);
        let sf = arch.scalar_fusion as usize;
        let scalar_fusion = a.dense(5 * so, sf);
        let feat = arch.features as usize;
        let fusion = a.dense(c + sf, feat);
        let mlp = |a: &mut Alloc, hidden: &[u16]| {
            let mut i = feat;
            let mut layers = Vec::new();
            for &h in hidden {
                layers.push(a.dense(i, h as usize));
                i = h as usize;
            }
            (layers, i)
        };
        let (pi, pi_in) = mlp(&mut a, &arch.pi_hidden);
        let pi_out = a.dense(pi_in, n_actions);
        let (vf, vf_in) = mlp(&mut a, &arch.vf_hidden);
        let vf_out = a.dense(vf_in, 1);
        HeadLayout {
            stack,
            latent,
            temporal,
            s_hidden: sh,
            s_out: so,
            w1,
            b1,
            w2,
            b2,
            scalar_fusion,
            fusion,
            pi,
            pi_out,
            vf,
            vf_out,
            n_actions,
            len: a.at,
            shapes: a.shapes,
        }
    }

    /// Channels after the last temporal layer (the pooled width).
    pub fn pooled(&self) -> usize {
        self.temporal.last().map_or(self.latent, |t| t.dense.out)
    }

    /// Time steps after the last temporal layer.
    pub fn t_final(&self) -> usize {
        self.temporal.last().map_or(self.stack, |t| t.t_out)
    }

    /// Floats of one observation's latents (`stack * latent`).
    pub fn obs_len(&self) -> usize {
        self.stack * self.latent
    }

    /// The head's parameters as one flat vector, in this layout.
    pub fn flatten(&self, head: &Head) -> Vec<f32> {
        struct Collect(Vec<(Vec<usize>, Vec<f32>)>);
        impl ModuleVisitor for Collect {
            fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
                let v = p.val();
                self.0.push((v.dims().to_vec(), to_vec(v)));
            }
        }
        let mut c = Collect(Vec::new());
        head.visit(&mut c);
        let shapes: Vec<Vec<usize>> = c.0.iter().map(|(s, _)| s.clone()).collect();
        assert_eq!(
            shapes, self.shapes,
            "the head's parameters are not in the layout's order"
        );
        c.0.into_iter().flat_map(|(_, v)| v).collect()
    }

    /// `head` with every parameter replaced by its slice of `params`.
    pub fn unflatten(&self, params: &[f32], head: Head) -> Head {
        assert_eq!(params.len(), self.len, "flat parameter count");
        struct Fill<'a> {
            params: &'a [f32],
            at: usize,
        }
        impl ModuleMapper for Fill<'_> {
            fn map_float<const D: usize>(&mut self, p: Param<Tensor<D>>) -> Param<Tensor<D>> {
                let (at, params) = (&mut self.at, self.params);
                p.map(|t| {
                    let dims = t.dims();
                    let n: usize = dims.iter().product();
                    let data = TensorData::new(params[*at..*at + n].to_vec(), dims);
                    *at += n;
                    Tensor::from_data(data, &t.device())
                })
            }
        }
        let mut f = Fill { params, at: 0 };
        let head = head.map(&mut f);
        assert_eq!(
            f.at, self.len,
            "the head has fewer parameters than the layout"
        );
        head
    }
}
