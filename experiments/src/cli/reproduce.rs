//! `formation reproduce [--quick] [--out DIR]`: the flags are final; it needs `sweep` and
//! `report` and comes after them.

use std::path::PathBuf;

use clap::Args;

use super::CliError;

/// Arguments of `formation reproduce`.
#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// Fewer seeds and shorter runs: the pipeline in minutes, not the statistics.
    #[arg(long)]
    pub quick: bool,
    /// Output root.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Runs `formation reproduce` (not implemented yet: exit 2).
pub fn run(_a: ReproduceArgs) -> Result<u8, CliError> {
    Err(CliError::NotImplemented("reproduce"))
}
