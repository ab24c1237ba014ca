//! The fast training path of the autoencoder pretraining (SPEC §3): hand-written forward and
//! backward of the encoder and decoder with training-mode batch norm, the route-weighted MSE
//! and burn's Adam on one flat `f32` parameter vector, no autodiff tape and no allocation per
//! minibatch. burn's `Autoencoder` in `autoencoder.rs` stays the reference
//! (`reins pretrain --backend burn`); the tests here pin that both compute the same
//! reconstructions, loss, gradients, running statistics and Adam steps.
//!
//! Module map: `layout` (where each burn tensor lives in the flat vectors; the network as a
//! list of units), `conv` (stem, 1x1, dense, depthwise), `convt` (the decoder's transposed
//! convolution), `bn` (batch norm's statistics and backward), `act` (activations),
//! `workspace` (buffers per chunk), `pass` (one chunk's share of each stage), `net`
//! ([`FastAe`]: the stages, the fixed-order reductions between them, the step).

mod act;
mod bn;
mod conv;
mod convt;
pub mod layout;
pub mod net;
mod pass;
mod workspace;

#[cfg(test)]
mod tests;

pub use layout::AeLayout;
pub use net::{FastAe, CHUNK};
