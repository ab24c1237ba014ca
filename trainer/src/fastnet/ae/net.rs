//! [`FastAe`]: the autoencoder's parameters, running statistics, Adam state and workspaces,
//! with its training step (SPEC §3's pretraining: route-weighted MSE, batch norm in training
//! mode, Adam), the same mathematics as the burn path of `autoencoder::pretrain`, its
//! reference.
//!
//! A minibatch is cut into chunks of [`CHUNK`] frames whatever the thread count. Each stage of
//! the passes runs on every chunk in parallel; between stages the chunks' batch-norm sums are
//! added in chunk order, and at the end their parameter gradients too, so a run's weights do
//! not depend on how many threads the pool has.

use super::bn::BnState;
use super::conv::swap_last2;
use super::layout::AeLayout;
use super::pass::{self, Weights};
use super::workspace::ChunkWs;
use crate::arch::ArchSpec;
use crate::autoencoder::Autoencoder;
use crate::fastnet::Adam;
use rayon::prelude::*;

/// Frames per chunk (the unit of parallel work and of the fixed summation order).
pub const CHUNK: usize = 8;

/// Parameters per block of the gradient sum on the pool.
const BLOCK: usize = 16 * 1024;

pub struct FastAe {
    pub layout: AeLayout,
    pub params: Vec<f32>,
    /// Batch-norm running means and variances (layout's statistics order).
    pub stats: Vec<f32>,
    pub adam: Adam,
    grad: Vec<f32>,
    /// The 3x3 weights in the order the passes read them (refreshed every step), unit `u`'s
    /// from `sw_at[u]`.
    sw: Vec<f32>,
    sw_at: Vec<usize>,
    work: Vec<ChunkWs>,
    /// Per unit: its batch norm's coefficients for the current minibatch.
    bn: Vec<Option<BnState>>,
    sums: Vec<f64>,
    /// Frames in the last minibatch.
    b: usize,
}

impl FastAe {
    /// Takes `model`'s parameters and running statistics, and a fresh Adam state.
    pub fn from_burn(arch: &ArchSpec, model: &Autoencoder) -> FastAe {
        let layout = AeLayout::new(arch);
        let (params, stats) = layout.flatten(model);
        let bn = layout
            .units
            .iter()
            .map(|u| u.bn.map(|_| BnState::new(u.c_out)))
            .collect();
        let widest = layout.units.iter().map(|u| u.c_out).max().unwrap_or(0);
        let mut sw_at = Vec::new();
        let mut at = 0;
        for u in &layout.units {
            sw_at.push(at);
            at += u.swapped_weight().map_or(0, |(_, s)| s.iter().product());
        }
        FastAe {
            sw: vec![0.0; at],
            sw_at,
            adam: Adam::new(layout.n_params),
            grad: vec![0.0; layout.n_params],
            work: Vec::new(),
            bn,
            sums: vec![0.0; 2 * widest],
            b: 0,
            params,
            stats,
            layout,
        }
    }

    /// `model` carrying these parameters and running statistics.
    pub fn to_burn(&self, model: Autoencoder) -> Autoencoder {
        self.layout.unflatten(&self.params, &self.stats, model)
    }

    /// The parameter gradient of the last [`gradient`](Self::gradient) (layout order).
    pub fn grad(&self) -> &[f32] {
        &self.grad
    }

    /// The last minibatch's reconstructions, HWC per frame, appended to `out`.
    pub fn reconstructions(&self, out: &mut Vec<f32>) {
        let last = self.layout.units.len();
        let len = self.layout.frame_len();
        for cw in self.work.iter().take(self.b.div_ceil(CHUNK)) {
            out.extend_from_slice(&cw.a[last][..cw.n * len]);
        }
    }

    /// One Adam step on the minibatch `frames` (u8 HWC); returns its loss.
    pub fn step(&mut self, frames: &[&[u8]], route_weight: f32, lr: f64) -> f32 {
        let loss = self.gradient(frames, route_weight);
        self.adam.step(&mut self.params, &self.grad, lr as f32);
        loss
    }

    /// Forward and backward on the minibatch `frames`: returns the loss, leaves the
    /// parameter gradient in [`grad`](Self::grad) and moves the running statistics (burn's
    /// training-mode forward moves them too).
    pub fn gradient(&mut self, frames: &[&[u8]], route_weight: f32) -> f32 {
        let b = frames.len();
        assert!(b > 0, "an empty minibatch");
        self.b = b;
        let n_chunks = b.div_ceil(CHUNK);
        while self.work.len() < n_chunks {
            self.work.push(ChunkWs::new(&self.layout, CHUNK));
        }
        for (cw, fr) in self.work.iter_mut().zip(frames.chunks(CHUNK)) {
            cw.n = fr.len();
        }
        for (u, unit) in self.layout.units.iter().enumerate() {
            if let Some((at, shape)) = unit.swapped_weight() {
                let n: usize = shape.iter().product();
                let dst = &mut self.sw[self.sw_at[u]..self.sw_at[u] + n];
                swap_last2(&self.params[at..at + n], shape, dst);
            }
        }
        let mut s = Stages {
            l: &self.layout,
            w: Weights {
                p: &self.params,
                sw: &self.sw,
                sw_at: &self.sw_at,
            },
            work: &mut self.work[..n_chunks],
            bn: &mut self.bn,
            sums: &mut self.sums,
            frames,
        };
        let loss = s.forward(&mut self.stats, route_weight);
        s.backward();
        s.sum_grads(&mut self.grad);
        loss
    }
}

/// One minibatch's passes: the chunks' stages in parallel, the reductions between them.
struct Stages<'a> {
    l: &'a AeLayout,
    w: Weights<'a>,
    work: &'a mut [ChunkWs],
    bn: &'a mut [Option<BnState>],
    sums: &'a mut [f64],
    frames: &'a [&'a [u8]],
}

/// Runs `f` on every chunk (with its frames) on the pool.
fn each(work: &mut [ChunkWs], frames: &[&[u8]], f: impl Fn(&mut ChunkWs, &[&[u8]]) + Sync) {
    work.par_iter_mut()
        .zip(frames.par_chunks(CHUNK))
        .for_each(|(cw, fr)| f(cw, fr));
}

impl Stages<'_> {
    /// Stage u finishes unit u - 1 (batch norm, activation) and starts unit u; between
    /// stages, the batch statistics (which move the running ones). Returns the loss.
    fn forward(&mut self, stats: &mut [f32], route_weight: f32) -> f32 {
        let (l, units, b) = (self.l, self.l.units.len(), self.frames.len());
        for u in 0..=units {
            let bn = &*self.bn;
            let prev = u.checked_sub(1).and_then(|v| bn[v].as_ref());
            let unit = l.units.get(u);
            let k = unit.and_then(|n| n.bn.map(|at| &stats[at.mean..at.mean + n.c_out]));
            let w = &self.w;
            each(self.work, self.frames, |cw, fr| {
                if u > 0 {
                    pass::activate(l, u - 1, prev, cw);
                }
                if u < units {
                    pass::op_forward(w, l, u, k, cw, fr);
                } else {
                    pass::loss(l, cw, fr, route_weight, 1.0 / b as f32);
                }
            });
            let Some(unit) = unit else { break };
            if let (Some(at), Some(st)) = (unit.bn, self.bn[u].as_mut()) {
                let (c, p) = (unit.c_out, self.w.p);
                let (rm, rv) = stats.split_at_mut(at.var);
                st.finish_forward(
                    self.work.iter().map(|cw| &cw.part[..]),
                    b * unit.hw_out * unit.hw_out,
                    &p[at.gamma..at.gamma + c],
                    &p[at.beta..at.beta + c],
                    &mut rm[at.mean..at.mean + c],
                    &mut rv[..c],
                    self.sums,
                );
            }
        }
        (self.work.iter().map(|cw| cw.loss).sum::<f64>() / b as f64) as f32
    }

    /// Stage u finishes unit u + 1 (its input gradient) and starts unit u (its activation's
    /// backward); between stages, the batch norm's gradient sums.
    fn backward(&mut self) {
        let (l, units, b) = (self.l, self.l.units.len(), self.frames.len());
        for u in (0..units).rev() {
            let (bn, w) = (&*self.bn, &self.w);
            let (next, here) = (bn.get(u + 1).and_then(|s| s.as_ref()), bn[u].as_ref());
            each(self.work, self.frames, |cw, _| {
                if u + 1 < units {
                    pass::op_backward(w, l, u + 1, next, cw);
                }
                pass::act_backward(l, u, here, cw);
            });
            let unit = l.units[u];
            if let Some(st) = self.bn[u].as_mut() {
                let count = b * unit.hw_out * unit.hw_out;
                st.finish_backward(self.work.iter().map(|cw| &cw.part[..]), count, self.sums);
            }
        }
        let (first, w) = (self.bn[0].as_ref(), &self.w);
        each(self.work, self.frames, |cw, _| {
            pass::op_backward(w, l, 0, first, cw)
        });
    }

    /// The chunks' gradients, each element summed in chunk order, and the batch norms'.
    fn sum_grads(&self, grad: &mut [f32]) {
        let work = &*self.work;
        grad.par_chunks_mut(BLOCK).enumerate().for_each(|(k, g)| {
            let at = k * BLOCK;
            g.copy_from_slice(&work[0].grad[at..at + g.len()]);
            for cw in &work[1..] {
                g.iter_mut().zip(&cw.grad[at..]).for_each(|(a, v)| *a += v);
            }
        });
        for (unit, st) in self.l.units.iter().zip(self.bn.iter()) {
            if let (Some(at), Some(st)) = (unit.bn, st) {
                let c = unit.c_out;
                grad[at.gamma..at.gamma + c].copy_from_slice(&st.dgamma);
                grad[at.beta..at.beta + c].copy_from_slice(&st.dbeta);
            }
        }
    }
}
