//! Where each tensor of burn's [`Autoencoder`] lives: trainable parameters in one flat `f32`
//! vector, batch-norm running statistics in another, both in the order burn's module visitor
//! walks the model (so they convert to and from burn exactly, checked by name and shape), and
//! the network of SPEC §3 as a list of [`Unit`]s (one convolution or dense layer, its batch
//! norm, its activation) that the fast passes run in order.

use crate::arch::ArchSpec;
use crate::autoencoder::{decoder_widths, Autoencoder};
use crate::nn::to_vec;
use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::prelude::*;

/// Which flat vector a tensor lives in, and where.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Slot {
    Param(usize),
    Stat(usize),
}

/// One tensor of the model, named by its path in burn's module tree.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Entry {
    pub name: String,
    pub shape: Vec<usize>,
    pub slot: Slot,
}

impl Entry {
    /// Floats in the tensor.
    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }
}

/// A batch norm: `gamma`, `beta` in the parameters, `mean`, `var` in the statistics.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Bn {
    pub gamma: usize,
    pub beta: usize,
    pub mean: usize,
    pub var: usize,
}

/// A unit's linear operation; offsets are into the parameter vector, weights in burn's layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Op {
    /// 3x3 stride-2 convolution, padding 1, no bias, on the u8 frame: `w` `[cout, cin, 3, 3]`.
    Stem { w: usize },
    /// 1x1 convolution, no bias: `w` `[cout, cin, 1, 1]`.
    Pointwise { w: usize },
    /// 3x3 depthwise convolution, padding 1, no bias: `w` `[c, 1, 3, 3]`.
    Depthwise { w: usize, stride: usize },
    /// `y = x @ w + b`, `w` `[inp, out]`.
    Dense { w: usize, b: usize },
    /// 3x3 stride-2 transposed convolution, padding 1, output padding 1 (doubles the side):
    /// `w` `[cin, cout, 3, 3]`.
    ConvT { w: usize, b: usize },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Act {
    Linear,
    Relu,
    HSwish,
    Sigmoid,
}

/// One layer of the autoencoder: `act(bn(op(x))) (+ residual)`. Maps are HWC per frame; a
/// dense layer's input and output are `1 x 1 x features`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Unit {
    pub op: Op,
    pub bn: Option<Bn>,
    pub act: Act,
    pub hw_in: usize,
    pub c_in: usize,
    pub hw_out: usize,
    pub c_out: usize,
    /// The output adds activation `k` (the block input), after the batch norm.
    pub residual: Option<usize>,
    /// A dense output in burn's NCHW order, unflattened into the decoder's HWC map.
    pub unflatten: bool,
}

impl Unit {
    pub fn in_len(&self) -> usize {
        self.hw_in * self.hw_in * self.c_in
    }

    pub fn out_len(&self) -> usize {
        self.hw_out * self.hw_out * self.c_out
    }

    /// A 3x3 weight's offset and its shape `[outer, a, 9]`, when the fast passes read it with
    /// the last two axes swapped (`[outer, 9, a]`: taps outside, channels inside, as the HWC
    /// maps hold them).
    pub fn swapped_weight(&self) -> Option<(usize, [usize; 3])> {
        match self.op {
            Op::Stem { w } => Some((w, [self.c_out, self.c_in, 9])),
            Op::Depthwise { w, .. } => Some((w, [1, self.c_out, 9])),
            Op::ConvT { w, .. } => Some((w, [self.c_in, self.c_out, 9])),
            Op::Pointwise { .. } | Op::Dense { .. } => None,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AeLayout {
    pub entries: Vec<Entry>,
    /// Activation `k` is unit `k`'s input (0: the frame); unit `k`'s output is activation
    /// `k + 1`, the last the reconstruction.
    pub units: Vec<Unit>,
    /// For activation `k`: the activation whose output adds it (its block's end).
    pub residual_into: Vec<Option<usize>>,
    pub n_params: usize,
    pub n_stats: usize,
    /// Frame side and channels (64, 3).
    pub hw: usize,
    pub c: usize,
}

struct Alloc {
    entries: Vec<Entry>,
    params: usize,
    stats: usize,
}

impl Alloc {
    fn param(&mut self, name: String, shape: &[usize]) -> usize {
        let at = self.params;
        self.params += shape.iter().product::<usize>();
        self.entries.push(Entry {
            name,
            shape: shape.to_vec(),
            slot: Slot::Param(at),
        });
        at
    }

    fn stat(&mut self, name: String, c: usize) -> usize {
        let at = self.stats;
        self.stats += c;
        self.entries.push(Entry {
            name,
            shape: vec![c],
            slot: Slot::Stat(at),
        });
        at
    }

    /// `BatchNorm`'s tensors in its field order (gamma, beta, running mean, running var).
    fn bn(&mut self, name: &str, c: usize) -> Bn {
        Bn {
            gamma: self.param(format!("{name}.gamma"), &[c]),
            beta: self.param(format!("{name}.beta"), &[c]),
            mean: self.stat(format!("{name}.running_mean"), c),
            var: self.stat(format!("{name}.running_var"), c),
        }
    }
}

impl AeLayout {
    pub fn new(arch: &ArchSpec) -> AeLayout {
        let mut a = Alloc {
            entries: Vec::new(),
            params: 0,
            stats: 0,
        };
        let (hw0, c0) = (arch.frame[0] as usize, arch.frame[2] as usize);
        let mut units = Vec::new();
        let unit = |op, bn, act, (hw_in, c_in), (hw_out, c_out)| Unit {
            op,
            bn,
            act,
            hw_in,
            c_in,
            hw_out,
            c_out,
            residual: None,
            unflatten: false,
        };
        let stem = arch.stem as usize;
        let w = a.param("encoder.stem.conv.weight".into(), &[stem, c0, 3, 3]);
        let bn = a.bn("encoder.stem.bn", stem);
        let mut hw = hw0.div_ceil(2);
        units.push(unit(
            Op::Stem { w },
            Some(bn),
            Act::Relu,
            (hw0, c0),
            (hw, stem),
        ));
        let mut c = stem;
        for (i, bs) in arch.block_shapes().iter().enumerate() {
            let (e, out, s) = (bs.width, bs.out, bs.stride);
            let act = if bs.hswish { Act::HSwish } else { Act::Relu };
            let name = |part: &str| format!("encoder.blocks.{i}.{part}");
            let block_in = units.len();
            if bs.expand.is_some() {
                let w = a.param(format!("{}.conv.weight", name("expand")), &[e, c, 1, 1]);
                let bn = a.bn(&format!("{}.bn", name("expand")), e);
                units.push(unit(Op::Pointwise { w }, Some(bn), act, (hw, c), (hw, e)));
            }
            let w = a.param(format!("{}.conv.weight", name("dw")), &[e, 1, 3, 3]);
            let bn = a.bn(&format!("{}.bn", name("dw")), e);
            let hw_out = hw.div_ceil(s);
            units.push(unit(
                Op::Depthwise { w, stride: s },
                Some(bn),
                act,
                (hw, e),
                (hw_out, e),
            ));
            let w = a.param(format!("{}.conv.weight", name("project")), &[out, e, 1, 1]);
            let bn = a.bn(&format!("{}.bn", name("project")), out);
            let mut p = unit(
                Op::Pointwise { w },
                Some(bn),
                Act::Linear,
                (hw_out, e),
                (hw_out, out),
            );
            if bs.residual {
                p.residual = Some(block_in);
            }
            units.push(p);
            hw = hw_out;
            c = out;
        }
        let (flat, latent) = (hw * hw * c, arch.latent as usize);
        let w = a.param("encoder.latent.weight".into(), &[flat, latent]);
        let b = a.param("encoder.latent.bias".into(), &[latent]);
        units.push(unit(
            Op::Dense { w, b },
            None,
            Act::Relu,
            (1, flat),
            (1, latent),
        ));
        let w = a.param("decoder.dense.weight".into(), &[latent, flat]);
        let b = a.param("decoder.dense.bias".into(), &[flat]);
        let mut d = unit(Op::Dense { w, b }, None, Act::Relu, (1, latent), (hw, c));
        d.unflatten = true;
        units.push(d);
        let wd = decoder_widths(arch);
        let chans = [c, wd[0], wd[1], wd[2], c0];
        for i in 0..4 {
            let (ci, co) = (chans[i], chans[i + 1]);
            let w = a.param(format!("decoder.ups.{i}.conv.weight"), &[ci, co, 3, 3]);
            let b = a.param(format!("decoder.ups.{i}.conv.bias"), &[co]);
            let (bn, act) = if i < 3 {
                (Some(a.bn(&format!("decoder.ups.{i}.bn"), co)), Act::Relu)
            } else {
                (None, Act::Sigmoid)
            };
            units.push(unit(Op::ConvT { w, b }, bn, act, (hw, ci), (2 * hw, co)));
            hw *= 2;
        }
        assert_eq!(hw, hw0, "the decoder must restore the frame size");
        let mut residual_into = vec![None; units.len() + 1];
        for (u, unit) in units.iter().enumerate() {
            if let Some(k) = unit.residual {
                residual_into[k] = Some(u + 1);
            }
        }
        AeLayout {
            entries: a.entries,
            units,
            residual_into,
            n_params: a.params,
            n_stats: a.stats,
            hw: hw0,
            c: c0,
        }
    }

    /// Floats of one frame (`hw * hw * c`).
    pub fn frame_len(&self) -> usize {
        self.hw * self.hw * self.c
    }

    /// The model's parameters and running statistics as two flat vectors. burn keeps a
    /// training-mode forward's update of the running statistics aside until the next sync
    /// (`valid()` syncs), so pass a synced model to read them as trained.
    ///
    /// Panics if the model's tensors are not this layout's (names, shapes or order): the
    /// layout is built from the same [`ArchSpec`], so a mismatch is a bug.
    pub fn flatten(&self, model: &Autoencoder) -> (Vec<f32>, Vec<f32>) {
        struct Collect {
            path: Vec<String>,
            out: Vec<(String, Vec<usize>, Vec<f32>)>,
        }
        impl ModuleVisitor for Collect {
            fn enter_module(&mut self, name: &str, _container: &str) {
                self.path.push(name.to_string());
            }
            fn exit_module(&mut self, _name: &str, _container: &str) {
                self.path.pop();
            }
            fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
                let v = p.val();
                self.out
                    .push((self.path.join("."), v.dims().to_vec(), to_vec(v)));
            }
        }
        let mut c = Collect {
            path: Vec::new(),
            out: Vec::new(),
        };
        model.visit(&mut c);
        let found: Vec<(&str, &[usize])> =
            c.out.iter().map(|(n, s, _)| (n.as_str(), &s[..])).collect();
        let want: Vec<(&str, &[usize])> = self
            .entries
            .iter()
            .map(|e| (e.name.as_str(), &e.shape[..]))
            .collect();
        assert_eq!(
            found, want,
            "the autoencoder's tensors are not the layout's"
        );
        let (mut params, mut stats) = (vec![0.0; self.n_params], vec![0.0; self.n_stats]);
        for (e, (_, _, v)) in self.entries.iter().zip(c.out) {
            match e.slot {
                Slot::Param(at) => params[at..at + v.len()].copy_from_slice(&v),
                Slot::Stat(at) => stats[at..at + v.len()].copy_from_slice(&v),
            }
        }
        (params, stats)
    }

    /// `model` with every parameter and running statistic replaced by its slice of `params`
    /// and `stats`. The model must have no running-statistics update pending (no
    /// training-mode forward since its last sync): a pending one would replace these at the
    /// next sync.
    pub fn unflatten(&self, params: &[f32], stats: &[f32], model: Autoencoder) -> Autoencoder {
        assert_eq!(params.len(), self.n_params, "flat parameter count");
        assert_eq!(stats.len(), self.n_stats, "flat statistics count");
        struct Fill<'a> {
            layout: &'a AeLayout,
            params: &'a [f32],
            stats: &'a [f32],
            at: usize,
        }
        impl ModuleMapper for Fill<'_> {
            fn map_float<const D: usize>(&mut self, p: Param<Tensor<D>>) -> Param<Tensor<D>> {
                let e = &self.layout.entries[self.at];
                self.at += 1;
                let src = match e.slot {
                    Slot::Param(at) => &self.params[at..at + e.numel()],
                    Slot::Stat(at) => &self.stats[at..at + e.numel()],
                };
                p.map(|t| {
                    let dims = t.dims();
                    assert_eq!(&dims[..], &e.shape[..], "{}: shape", e.name);
                    Tensor::from_data(TensorData::new(src.to_vec(), dims), &t.device())
                })
            }
        }
        let mut f = Fill {
            layout: self,
            params,
            stats,
            at: 0,
        };
        let model = model.map(&mut f);
        assert_eq!(
            f.at,
            self.entries.len(),
            "the autoencoder has fewer tensors than the layout"
        );
        model
    }
}
