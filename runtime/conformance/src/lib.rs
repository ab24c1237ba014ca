//! The runtime's tests, in `tests/` (no code here). What each file pins:
//!
//! - `kernels_match.rs`: every fast kernel path the CPU has against the reference kernels,
//!   bit for bit (property tests; run under Miri in CI with bounded shapes);
//! - `requant_edges.rs`: the requantization at its edges (every right shift, the clamps) on
//!   every path, through whole layers;
//! - `policy.rs`, `paper_file.rs`: `Policy` on random-weight files and on the exporter's paper
//!   file: every path's decisions equal, bad files refused with typed errors;
//! - `actions.rs`, `quant.rs`: the action masks and the quantization arithmetic;
//! - `embedded_fixture.rs`: the committed embedded inputs and expected decisions;
//! - `no_alloc.rs`: no allocation in `Policy::new` or a step;
//! - `crate_layout.rs`: no unit test in the runtime's `src/` (its lib harness is off).
//!
//! A package of its own, so that these compile at the workspace's opt-level while the runtime
//! is built at 3 (see its Cargo.toml).
#![no_std]
