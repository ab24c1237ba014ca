//! reins runtime: `no_std`, allocation-free, integer-only inference of a reins policy file.
//!
//! The deployed half of reins. Principal types:
//!
//! - [`Policy`]: loads a file validated by `model_format` onto an arena the caller owns
//!   (`Policy::new(file, arena)`, sized by [`Policy::arena_bytes`]) and steps it:
//!   `step(frame, scalars) -> Decision`. The latents of the last frames stay in the arena,
//!   so each step encodes only the newest frame.
//! - [`Decision`]: the chosen action, its decoded steer/throttle, the mask, the raw logits
//!   and value.
//! - [`actions`]: the nine action spaces of SPEC §1 and their masks, shared with the trainer.
//! - [`kernels`]: the int8 and int16-activation kernels (TFLite's int8 and 16x8 schemes with
//!   gemmlowp's rounding, [`quant`]):
//!   plain `reference` ones that define the bits and `fast` ones that reproduce them.
//! - [`Error`]: every way loading can fail; stepping cannot fail.
//!
//! Guarantees: no allocation, no panic for any file that validated and any input, and no
//! loop bound that depends on the data, so a step costs the same every time.
#![no_std]

// int16 tensors live in the arena in native byte order, which the policy file's
// little-endian blobs (and the bit-identity between x86 and the Cortex-M4) assume.
#[cfg(target_endian = "big")]
compile_error!("the reins runtime supports little-endian targets only");

// Lets `testgraph` say `runtime::...`, so the same file also compiles inside test crates.
extern crate self as runtime;

pub mod actions;
mod decision;
mod error;
mod exec;
pub mod kernels;
mod policy;
pub mod quant;
#[cfg(feature = "testgraph")]
pub mod testgraph;

pub use decision::Decision;
pub use error::Error;
pub use exec::Kernels;
pub use policy::{Policy, FRAME_BYTES, FRAME_SHAPE, SCALARS};
