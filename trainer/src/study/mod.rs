//! `reins study`: the paper's comparison of action spaces, with seeds.
pub mod claims;
pub mod convergence;
pub mod endings;
pub mod report;
pub mod sections;
