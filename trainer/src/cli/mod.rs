//! One file per subcommand. Pretrain, train, export and study need the `train` feature (burn);
//! the rest is the deploy side and builds without it.
pub mod bench;
pub mod bench_peak;
pub mod bench_runtime;
pub mod curves;
pub mod drive;
pub mod drive_random;
pub mod eval;
#[cfg(feature = "train")]
pub mod export;
pub mod inspect;
pub mod map;
pub mod pin;
#[cfg(feature = "train")]
pub mod pretrain;
pub mod replay;
pub mod run;
#[cfg(feature = "train")]
pub mod study;
#[cfg(feature = "train")]
pub mod train;
