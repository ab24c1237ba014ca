//! No code: this crate only enables features on shared dependencies so that the deploy build
//! of `trainer` (without burn) and the full build resolve them alike and share compiled
//! artifacts. See its Cargo.toml.
#![no_std]
