//! `reins study`: the paper's comparison of action spaces, with seeds.
pub mod convergence;
pub mod report;
