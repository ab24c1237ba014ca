//! `reins inspect FILE`: the header, ops, arena, MACs, provenance and CRC of a policy file.
use std::process::ExitCode;

use anyhow::Context;

/// Print a policy file's header, op list with shapes, arena bytes, MACs per step, provenance
/// and CRC. Exits 1 with the typed error when the file is refused.
#[derive(clap::Args)]
pub struct Args {
    /// The policy file (.rpol).
    pub file: std::path::PathBuf,
}

pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let bytes =
        std::fs::read(&a.file).with_context(|| format!("cannot read {}", a.file.display()))?;
    match trainer::inspect::describe(&bytes) {
        Ok(text) => {
            print!("{text}");
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => {
            eprintln!(
                "error: {} is not a valid policy file: {e}",
                a.file.display()
            );
            Ok(ExitCode::from(1))
        }
    }
}
