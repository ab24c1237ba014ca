//! Masked PPO with SB3 MaskablePPO semantics (SPEC §4) on the frozen encoder's latents.
//!
//! [`Trainer`] owns a run: the head being trained, Adam, the parallel environments, the RNG
//! streams and the log; [`Trainer::checkpoint`] / [`Trainer::resume`] continue it exactly.

pub mod bench;
pub mod buffer;
pub mod config;
pub mod spec;
pub mod trainer;
pub mod update;

pub use config::PpoConfig;
pub use spec::{load_encoder, Backend, RunSpec, TrainError};
pub use trainer::Trainer;
