//! The layers GPTQ rounds: [`Layer`] (a weighted layer's float weights and where its input
//! comes from), [`for_each_layer`] over the network's topology, [`LayerMut`].

use crate::export::float_net::{Conv, Dense, FloatNet};
use crate::export::topology::{self, Site, Step};

/// How a layer reads its input.
#[derive(Clone, Copy, Debug)]
pub(super) enum Geometry {
    /// Fully connected over the whole input vector.
    Dense,
    /// A convolution as `float_net::Conv::forward` runs it (1-D when the input is `[T, C]`).
    Conv {
        k: usize,
        stride: usize,
        pad: usize,
        depthwise: bool,
        one_d: bool,
    },
}

/// A weighted layer: the tensor it writes (its key), the tensor it reads, and its float
/// weights (`[cout][K]`, depthwise `[k][k][C]`).
#[derive(Clone, Debug)]
pub struct Layer {
    pub key: Site,
    pub input: Site,
    pub(super) geometry: Geometry,
    pub(super) cin: usize,
    pub(super) cout: usize,
    pub(super) weights: Vec<f32>,
}

impl Layer {
    fn conv(key: Site, input: Site, c: &Conv, one_d: bool) -> Layer {
        Layer {
            key,
            input,
            geometry: Geometry::Conv {
                k: c.k,
                stride: c.stride,
                pad: c.pad,
                depthwise: c.depthwise,
                one_d,
            },
            cin: c.cin,
            cout: c.cout,
            weights: c.w.clone(),
        }
    }
    fn dense(key: Site, input: Site, d: &Dense) -> Layer {
        Layer {
            key,
            input,
            geometry: Geometry::Dense,
            cin: d.inp,
            cout: d.out,
            weights: d.w.clone(),
        }
    }
    pub(super) fn depthwise(&self) -> bool {
        matches!(
            self.geometry,
            Geometry::Conv {
                depthwise: true,
                ..
            }
        )
    }
    /// Inputs per output channel (the Hessian's size).
    pub(super) fn fan_in(&self) -> usize {
        match self.geometry {
            Geometry::Dense => self.cin,
            Geometry::Conv {
                k,
                depthwise,
                one_d,
                ..
            } => {
                let taps = if one_d { k } else { k * k };
                if depthwise {
                    taps
                } else {
                    taps * self.cin
                }
            }
        }
    }
}

/// A weighted layer of the float network, borrowed mutably by [`for_each_layer`].
pub enum LayerMut<'a> {
    /// A convolution; `true` when it runs over time (`[T, C]`, the temporal head).
    Conv(&'a mut Conv, bool),
    Dense(&'a mut Dense),
}

impl LayerMut<'_> {
    /// The float weights, their output channels and whether the layout is channel-minor
    /// (depthwise `[k][k][C]`).
    pub fn weights(&mut self) -> (&mut Vec<f32>, usize, bool) {
        match self {
            LayerMut::Conv(c, _) => (&mut c.w, c.cout, c.depthwise),
            LayerMut::Dense(d) => (&mut d.w, d.out, false),
        }
    }
}

/// Calls `f(site, input, layer)` for every weighted layer of `net` that GPTQ rounds, in
/// graph order ([`topology::steps`]): `site` is the tensor the layer writes (its key in
/// [`super::Rounded`]), `input` the tensor it reads. The block-diagonal per-scalar MLPs are
/// left out (nearest rounding): their blocks have one or a few inputs each (nothing to
/// compensate with), and error moved across blocks would break the block structure the float
/// network has.
pub fn for_each_layer(net: &mut FloatNet, mut f: impl FnMut(Site, Site, LayerMut<'_>)) {
    for step in topology::steps(&net.arch) {
        match step {
            Step::Conv {
                input,
                output,
                one_d,
                ..
            } => f(output, input, LayerMut::Conv(net.conv_mut(output), one_d)),
            Step::Dense { input, output, .. } => {
                f(output, input, LayerMut::Dense(net.dense_mut(output)))
            }
            _ => {}
        }
    }
}

/// Every weighted layer of `net` that GPTQ rounds ([`for_each_layer`]), in graph order.
pub fn layers(net: &FloatNet) -> Vec<Layer> {
    let mut v = Vec::new();
    for_each_layer(&mut net.clone(), |key, input, l| {
        v.push(match l {
            LayerMut::Conv(c, one_d) => Layer::conv(key, input, c, one_d),
            LayerMut::Dense(d) => Layer::dense(key, input, d),
        })
    });
    v
}
