//! reins trainer: everything offline and everything the `reins` command line does.
//!
//! Modules are added per concern: `export` (float network -> int8 policy file),
//! `ppo`, `autoencoder`, `loop_run` (fixed-rate loop + MCAP), `eval`, `study`.
pub mod arch;
pub mod export;
pub mod nn;
pub mod checkpoint;
pub mod envs;
pub mod ppo;
pub mod rollout;
pub mod train_log;
pub mod autoencoder;
pub mod sim_env;
pub mod envs_select;
pub mod calib;
pub mod golden;
pub mod inspect;
pub mod eval;
pub mod eval_report;
pub mod study;
pub mod fixed_loop;
pub mod mcap_log;
