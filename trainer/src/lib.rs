//! reins trainer: everything offline and everything the `reins` command line does.
//!
//! Modules, one concern each: `autoencoder` (pretraining), `nn` (the burn networks), `ppo`
//! (masked PPO), `rollout` and `envs`/`sim_env` (environments), `export` (float network ->
//! integer policy file), `fixed_loop` (the fixed-rate loop) and `mcap_log` (record/replay),
//! `eval`, `eval_report` and `endings` (how episodes end), `study`, `obs_check` (a policy's observation against the
//! simulator's), `inspect`, `golden`.
// Unsafe only where a module opts in (the gemm call and one target-feature kernel), each
// block with its SAFETY argument.
#![deny(unsafe_code)]
#![deny(clippy::undocumented_unsafe_blocks)]
pub mod arch;
#[cfg(feature = "train")]
pub mod autoencoder;
pub mod calib;
pub mod checkpoint;
pub mod endings;
pub mod envs;
pub mod envs_select;
pub mod eval;
pub mod eval_report;
pub mod export;
#[cfg(feature = "train")]
pub mod fastnet;
pub mod fixed_loop;
pub mod golden;
pub mod inspect;
pub use mcap_log;
#[cfg(feature = "train")]
pub mod nn;
pub mod obs_check;
#[cfg(feature = "train")]
pub mod ppo;
pub mod random_env;
#[cfg(feature = "train")]
pub mod rollout;
pub mod sim_env;
pub mod study;
pub mod train_log;
