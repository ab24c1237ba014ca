//! Shared test support: the random-weight graphs of `runtime::testgraph`, compiled into
//! the test crate by path (a package cannot enable its own feature for its own tests).
#![allow(dead_code, unused_imports)]

#[path = "../../src/testgraph.rs"]
pub mod testgraph;
