//! reins trainer: everything offline and everything the `reins` command line does.
//!
//! Modules are added per concern: `export` (float network -> integer policy file),
//! `ppo`, `autoencoder`, `loop_run` (fixed-rate loop + MCAP), `eval`, `study`.
pub mod arch;
pub mod autoencoder;
pub mod calib;
pub mod checkpoint;
pub mod envs;
pub mod envs_select;
pub mod eval;
pub mod eval_report;
pub mod export;
pub mod fixed_loop;
pub mod golden;
pub mod inspect;
pub mod mcap_log;
pub mod nn;
pub mod ppo;
pub mod rollout;
pub mod sim_env;
pub mod study;
pub mod train_log;
