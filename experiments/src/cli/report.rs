//! `formation report DIR... [--out DIR] [--compare-thesis]`: the flags are final; the report
//! comes with the analysis issue.

use std::path::PathBuf;

use clap::Args;

use super::CliError;

/// Arguments of `formation report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Result datasets to aggregate.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Where to write the report.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Compare the aggregates with the thesis's tables and figures.
    #[arg(long)]
    pub compare_thesis: bool,
}

/// Runs `formation report` (not implemented yet: exit 2).
pub fn run(_a: ReportArgs) -> Result<u8, CliError> {
    Err(CliError::NotImplemented("report"))
}
