//! reins trainer: everything offline and everything the `reins` command line does.
//!
//! Modules are added per concern: `export` (float network -> int8 policy file),
//! `ppo`, `autoencoder`, `loop_run` (fixed-rate loop + MCAP), `eval`, `study`.
