//! `formation sweep SWEEP.toml …` (CONTRACT.md "Commands"): the flags are final; the driver
//! comes with the sweep issue.

use std::path::PathBuf;

use clap::Args;

use super::CliError;

/// Arguments of `formation sweep`.
#[derive(Debug, Args)]
pub struct SweepArgs {
    /// Sweep file (TOML).
    pub sweep: PathBuf,
    /// Output directory [default: results/<sweep name>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Parallel runs [default: all cores, or SLURM_CPUS_PER_TASK].
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Run only shard K of N (`K/N`, 1-based), or `auto` from the scheduler's environment.
    #[arg(long, value_name = "K/N|auto")]
    pub shard: Option<String>,
    /// Shard count, with `--shard auto` under an indexed job (JOB_COMPLETION_INDEX).
    #[arg(long, value_name = "N")]
    pub shards: Option<u64>,
    /// Skip runs already complete in --out.
    #[arg(long)]
    pub resume: bool,
    /// With --resume, re-run runs that ended `status != "ok"`.
    #[arg(long)]
    pub retry_failed: bool,
    /// Write into a non-empty --out.
    #[arg(long)]
    pub force: bool,
    /// Print the plan and write nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// No progress bar and no summary.
    #[arg(long)]
    pub quiet: bool,
    /// Override a scenario key for every run (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Flush results at least every this many runs.
    #[arg(long, default_value_t = 64)]
    pub batch_runs: usize,
    /// Flush results at least every this many seconds.
    #[arg(long, default_value_t = 5.0)]
    pub batch_seconds: f64,
}

/// Runs `formation sweep` (not implemented yet: exit 2).
pub fn run(_a: SweepArgs) -> Result<u8, CliError> {
    Err(CliError::NotImplemented("sweep"))
}
