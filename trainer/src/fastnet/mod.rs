//! The fast training path of the policy/value head: hand-written forward, backward, PPO loss
//! and Adam on one flat `f32` parameter vector, with no autodiff tape and no allocation per
//! minibatch. burn's `nn::Head` and `ppo::update` stay the reference (`--backend burn`); the
//! tests here pin that both compute the same outputs, gradients and Adam steps.
//!
//! Principal types: [`FastEncoder`] (the frozen encoder in the rollout), [`FastHead`]
//! (parameters, Adam state, workspaces; `infer` for the rollout,
//! `update` for PPO), [`HeadLayout`] (where each burn parameter lives in the flat vector).
//!
//! Module map: `gemm` (the one matrix product, single-threaded), `layout`, `workspace`
//! (buffers per chunk), `forward`, `backward`, `loss` (the masked PPO loss in closed form),
//! `adam` (and its checkpoint file), `update` (chunked parallel minibatches, fixed-order sums),
//! `encoder` (the rollout's encoder), `peer` (the figures PyTorch's peer script measures),
//! `ae` (the autoencoder pretraining's own fast path: its passes, batch norm and step).

pub mod adam;
pub mod ae;
mod backward;
// Its depthwise loop is compiled a second time for AVX, picked by run-time detection.
#[allow(unsafe_code)]
pub mod encoder;
mod forward;
// The one call into the gemm crate's raw-pointer API.
#[allow(unsafe_code)]
pub mod gemm;
pub mod layout;
pub mod loss;
pub mod peer;
pub mod update;
mod workspace;

#[cfg(test)]
mod tests;

pub use adam::Adam;
pub use encoder::FastEncoder;
pub use layout::HeadLayout;
pub use update::{FastHead, FastTimes, CHUNK};
