//! reins runtime: `no_std`, allocation-free, integer-only inference of a reins policy file.
//!
//! The deployed half of reins. Principal types:
//!
//! - [`Policy`]: loads a file validated by `model_format` onto an arena the caller owns
//!   (`Policy::new(file, arena)`, sized by [`Policy::arena_bytes`]) and steps it:
//!   `step(frame, scalars) -> Decision`. The latents of the last frames stay in the arena,
//!   so each step encodes only the newest frame; and the head's temporal convolutions carry
//!   over all but their last output row from the step before (`carry.rs`).
//! - [`Decision`]: the chosen action, its decoded steer/throttle, the mask, the raw logits
//!   and value.
//! - [`actions`]: the nine action spaces of SPEC §1 and their masks, shared with the trainer.
//! - [`kernels`]: the int8 and int16-activation kernels (TFLite's int8 and 16x8 schemes with
//!   gemmlowp's rounding, [`quant`]):
//!   plain `reference` ones that define the bits and `fast` ones that reproduce them, on
//!   the [`kernels::KernelPath`] the CPU has (AVX-512 VNNI, AVX2 or SSE2 on x86_64,
//!   detected at run time with the `std` feature; chosen at compile time without it).
//! - [`Error`]: every way loading can fail; stepping cannot fail.
//!
//! Guarantees: no allocation, no panic for any file that validated and any input, and no
//! loop bound that depends on the data, so a step costs the same every time (the first of
//! an episode, which fills the history and computes every Conv1d row, a fixed amount more).
//!
//! Memory: the arena (the file says how much, [`Policy::arena_bytes`]; on x86_64 it also
//! holds the weights `Policy::new` repacks for the SIMD kernels, `prepared.rs`) and the
//! stack. The
//! kernels' scratch is fixed-size and on the stack: on the Cortex-M4 a step of the paper
//! preset needs about 20.7 KB of stack and `Policy::new` (the file's validation) about
//! 38 KB (`bash scripts/embedded-check.sh` measures both; docs/ARCHITECTURE.md, "Memory on
//! the device", says where it goes).
#![no_std]
// Every unsafe block says why it is sound; unsafe functions' bodies need blocks of their own.
#![deny(clippy::undocumented_unsafe_blocks, unsafe_op_in_unsafe_fn)]

// Only run-time CPU feature detection (`is_x86_feature_detected!`) uses it.
#[cfg(feature = "std")]
extern crate std;

// int16 tensors live in the arena in native byte order, which the policy file's
// little-endian blobs (and the bit-identity between x86 and the Cortex-M4) assume.
#[cfg(target_endian = "big")]
compile_error!("the reins runtime supports little-endian targets only");

pub mod actions;
mod carry;
mod decision;
mod error;
mod exec;
pub mod kernels;
mod policy;
mod prepared;
pub mod quant;

pub use decision::Decision;
pub use error::Error;
pub use exec::Kernels;
pub use kernels::KernelPath;
pub use policy::{Policy, FRAME_BYTES, FRAME_SHAPE, SCALARS};
