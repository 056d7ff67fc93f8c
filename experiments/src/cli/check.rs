//! `formation check FILE.toml...`: validates each scenario or sweep file (types, ranges,
//! unknown keys; for a sweep, every resolved cell) without running it; prints `OK` or the precise error per file; exit 2 if any is bad.

use std::path::PathBuf;

use clap::Args;

use super::{CliError, EXIT_OK, EXIT_USAGE};
use crate::scenario::{self, SourceFile};
use crate::sweep::SweepPlan;

/// Arguments of `formation check`.
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Files to validate.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
}

/// Top-level keys that only a sweep file has.
const SWEEP_KEYS: &[&str] = &["scenario", "seeds", "axes", "mode"];

/// Runs `formation check`.
pub fn run(a: CheckArgs) -> Result<u8, CliError> {
    let mut bad = 0;
    for f in &a.files {
        let is_sweep = SourceFile::read(f)
            .map(|s| SWEEP_KEYS.iter().any(|k| s.table.contains_key(*k)))
            .unwrap_or(false);
        if is_sweep {
            match SweepPlan::load(f, &[]) {
                Ok(p) => println!(
                    "OK  {} (sweep `{}`: {} cells × {} seeds = {} runs)",
                    f.display(),
                    p.name,
                    p.cells.len(),
                    p.seeds.len(),
                    p.runs.len()
                ),
                Err(e) => {
                    bad += 1;
                    eprintln!("error: {e}");
                }
            }
            continue;
        }
        match scenario::load_scenario(f, &[]) {
            Ok((cfg, _)) => {
                println!("OK  {} (scenario `{}`)", f.display(), cfg.name);
                for note in engine::sim::advisories(&cfg) {
                    eprintln!("note: {note}");
                }
            }
            Err(e) => {
                bad += 1;
                eprintln!("error: {e}");
            }
        }
    }
    if a.files.len() > 1 && bad > 0 {
        eprintln!("{bad} of {} files invalid", a.files.len());
    }
    Ok(if bad == 0 { EXIT_OK } else { EXIT_USAGE })
}
