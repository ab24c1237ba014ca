//! reins runtime: `no_std`, allocation-free, integer-only inference of a reins policy file.
#![no_std]

pub mod actions;
