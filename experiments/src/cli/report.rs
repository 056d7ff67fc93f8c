//! `formation report DIR... [--out DIR] [--compare-thesis]`: per cell of each dataset, M1 mean ±
//! std, the mean M1 maximum, M2 with its Wilson interval and the runs by status (the aggregation
//! lives in the `analysis` crate); `--out` also writes the tables as Markdown and CSV and draws
//! the figures the datasets support (PNG + SVG: trajectories, range errors, bearings, estimates
//! from `series`; the Fig 7.20 panels from `runs` and `segments`), listed in `report.md`.
//! Nothing is written without `--out` (a dataset directory may be shared or read-only).
//! `--compare-thesis` adds the thesis's claims beside ours ([`analysis::thesis`]): the Fig 7.20
//! orderings and M2 for the §7.2.4 datasets, the §7.3 flight figures for the reference runs.

use std::path::PathBuf;

use clap::Args;

use super::{CliError, EXIT_FAILED, EXIT_OK};

/// Arguments of `formation report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Result datasets to aggregate.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Where to write the report (report.md, CSVs, PNG + SVG plots).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// With --out: write the tables only, no plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Compare the aggregates with the thesis's tables and figures.
    #[arg(long)]
    pub compare_thesis: bool,
}

/// Runs `formation report`.
pub fn run(a: ReportArgs) -> Result<u8, CliError> {
    let mut reports = Vec::new();
    for d in &a.dirs {
        if !d.is_dir() {
            return Err(CliError::Usage(format!(
                "{} is not a dataset directory",
                d.display()
            )));
        }
        match analysis::report::build(d) {
            Ok(r) => reports.push(r),
            Err(analysis::AnalysisError::NotADataset(p)) => {
                return Err(CliError::Usage(format!(
                    "{}: no runs/*.parquet files (is this a dataset directory?)",
                    p.display()
                )));
            }
            // Two copies of a run that differ: refused, as `--finalize` refuses them.
            Err(e @ analysis::AnalysisError::Determinism { .. }) => {
                return Err(CliError::Usage(e.to_string()));
            }
            Err(e) => return Err(CliError::Runner(e.to_string())),
        }
    }
    let comparison = if a.compare_thesis {
        analysis::thesis::sections(&a.dirs).map_err(|e| CliError::Runner(e.to_string()))?
    } else {
        Vec::new()
    };
    let text = reports
        .iter()
        .map(|r| r.to_text())
        .collect::<Vec<_>>()
        .join("\n");
    print!("{text}");
    print!("{}", analysis::report::comparison_text(&comparison));
    if let Some(out) = &a.out {
        match analysis::report::write_report(&reports, &comparison, out, !a.no_plots) {
            Ok(files) => {
                for f in files {
                    eprintln!("wrote {}", f.display());
                }
            }
            Err(e) => {
                eprintln!("error: {e}");
                return Ok(EXIT_FAILED);
            }
        }
    }
    Ok(EXIT_OK)
}
