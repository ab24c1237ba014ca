//! `reins inspect FILE`.
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// The policy file (.rpol).
    pub file: std::path::PathBuf,
}

pub fn run(_a: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("inspect: not yet implemented")
}
