//! The `formation` command line (CONTRACT.md "Commands"): clap definitions, the typed error
//! every command returns, and its exit code. One file per command; the binary only parses and
//! calls [`run`](fn@run).

use std::path::PathBuf;

use clap::{Parser, Subcommand};

use crate::output::OutputError;
use crate::scenario::ConfigError;

pub mod bench;
pub mod check;
pub mod export;
pub mod list;
pub mod report;
pub mod reproduce;
pub mod run;
pub mod scalability;
pub mod study;
pub mod sweep;

/// Exit status: everything ok.
pub const EXIT_OK: u8 = 0;
/// Exit status: results written but some runs ended `status != "ok"`, or an output could not
/// be written.
pub const EXIT_FAILED: u8 = 1;
/// Exit status: bad usage or invalid configuration; nothing written.
pub const EXIT_USAGE: u8 = 2;
/// Exit status: stopped by Ctrl-C; what was written is valid and resumable.
pub const EXIT_INTERRUPTED: u8 = 130;

/// Fast headless simulator and batch experiment runner for quadrotor formations with onboard
/// relative sensing (Dias 2018).
#[derive(Debug, Parser)]
#[command(name = "formation", version, about, long_about = None)]
pub struct Cli {
    /// The command.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run one scenario with one seed and write its dataset.
    Run(run::RunArgs),
    /// Run a sweep (a grid of scenarios × seeds) in parallel.
    Sweep(sweep::SweepArgs),
    /// Aggregate datasets into tables and plots.
    Report(report::ReportArgs),
    /// Re-run the thesis experiments and compare with the thesis.
    Reproduce(reproduce::ReproduceArgs),
    /// The scalability study beyond the thesis (6 to 500 UAVs), with its own report.
    Scalability(scalability::ScalabilityArgs),
    /// Measure simulation throughput.
    Bench(bench::BenchArgs),
    /// Validate scenario files without running them.
    Check(check::CheckArgs),
    /// Export a traced run as an MCAP file (Rerun, Foxglove).
    Export(export::ExportArgs),
    /// List the bundled scenarios and sweeps.
    List,
}

/// Why a command failed; [`exit_code`](CliError::exit_code) maps it to the contract's status.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// Invalid configuration (exit 2).
    #[error("{0}")]
    Config(#[from] ConfigError),
    /// Bad usage found after parsing, e.g. a non-empty `--out` (exit 2).
    #[error("{0}")]
    Usage(String),
    /// An output could not be written or read (exit 1).
    #[error("{0}")]
    Output(#[from] OutputError),
    /// The runner returned no row (a bug; exit 1).
    #[error("{0}")]
    Runner(String),
    /// A command that is not implemented yet (exit 2).
    #[error("`formation {0}` is not implemented yet")]
    NotImplemented(&'static str),
}

impl CliError {
    /// The process exit status for this error.
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::Config(_) | CliError::Usage(_) | CliError::NotImplemented(_) => EXIT_USAGE,
            CliError::Output(_) | CliError::Runner(_) => EXIT_FAILED,
        }
    }
}

/// Runs a parsed command line; `Ok` carries the exit status (0, or 1 when runs failed).
pub fn run(cli: Cli) -> Result<u8, CliError> {
    match cli.command {
        Command::Run(a) => run::run(a),
        Command::Sweep(a) => sweep::run(a),
        Command::Report(a) => report::run(a),
        Command::Reproduce(a) => reproduce::run(a),
        Command::Scalability(a) => scalability::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Check(a) => check::run(a),
        Command::Export(a) => export::run(a),
        Command::List => list::run(),
    }
}

/// Refuses a non-empty output directory unless `force`; with `force`, removes the dataset
/// files a previous run or sweep wrote there (tables, manifests, `_SUCCESS`) and nothing else.
pub fn prepare_out_dir(dir: &std::path::Path, force: bool) -> Result<(), CliError> {
    let entries: Vec<PathBuf> = match std::fs::read_dir(dir) {
        Ok(e) => e.flatten().map(|e| e.path()).collect(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotADirectory => {
            return Err(CliError::Usage(format!(
                "--out {} exists and is not a directory",
                dir.display()
            )));
        }
        Err(source) => {
            return Err(OutputError::Io {
                path: dir.to_owned(),
                source,
            }
            .into());
        }
    };
    if entries.is_empty() {
        return Ok(());
    }
    if !force {
        return Err(CliError::Usage(format!(
            "output directory {} is not empty; pass --force to replace the dataset in it, or \
             choose another --out (nothing was written)",
            dir.display()
        )));
    }
    let io = |path: &std::path::Path| {
        let path = path.to_owned();
        move |source| CliError::Output(OutputError::Io { path, source })
    };
    for t in crate::output::Table::ALL {
        for f in crate::output::table_files(dir, t)? {
            std::fs::remove_file(&f).map_err(io(&f))?;
        }
    }
    for p in entries {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let is_manifest = name.starts_with("manifest") && name.ends_with(".json");
        if p.is_file() && (is_manifest || name == "_SUCCESS") {
            std::fs::remove_file(&p).map_err(io(&p))?;
        }
    }
    Ok(())
}
