//! What `formation reproduce` and `formation scalability` share: the options of a study (a set
//! of bundled sweeps run into one output root, then reported), where the bundled sweeps are, and
//! the sweep each of its parts runs as.

use std::path::{Path, PathBuf};

use clap::Args;

use super::CliError;
use super::sweep::SweepArgs;

/// The options of a study command, beside its own `--quick`.
#[derive(Debug, Args)]
pub struct StudyArgs {
    /// Output root [default: results/COMMAND, or results/COMMAND-quick].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Parallel runs [default: all cores, or SLURM_CPUS_PER_TASK].
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Tables only, no plots.
    #[arg(long)]
    pub no_plots: bool,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

impl StudyArgs {
    /// `--out`, else `results/<name>` (`results/<name>-quick` with `quick`).
    pub fn out_root(&self, name: &str, quick: bool) -> PathBuf {
        self.out.clone().unwrap_or_else(|| {
            PathBuf::from("results").join(if quick {
                format!("{name}-quick")
            } else {
                name.to_string()
            })
        })
    }

    /// `--jobs`, else the cores (or SLURM_CPUS_PER_TASK).
    pub fn jobs(&self) -> Result<usize, CliError> {
        super::sweep::resolve_jobs(self.jobs, |k| std::env::var(k).ok()).map_err(CliError::Usage)
    }

    /// The arguments of one of the study's sweeps: `sweep` into `dir`, resumed if it is there.
    pub fn sweep(&self, sweep: PathBuf, dir: &Path, jobs: usize) -> SweepArgs {
        SweepArgs {
            sweep,
            out: Some(dir.to_path_buf()),
            jobs: Some(jobs),
            shard: None,
            shards: None,
            resume: true,
            retry_failed: false,
            force: false,
            dry_run: false,
            finalize: false,
            quiet: self.quiet,
            sets: Vec::new(),
            batch_runs: 64,
            batch_seconds: 5.0,
        }
    }
}

/// `sweeps/` next to the sources the binary was built from, else under the current directory.
pub fn sweeps_dir() -> Result<PathBuf, CliError> {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    for d in [
        manifest.parent().unwrap_or(manifest).join("sweeps"),
        PathBuf::from("sweeps"),
    ] {
        if d.join("fig7_20_scenario1.toml").is_file() {
            return Ok(d);
        }
    }
    Err(CliError::Usage(
        "cannot find the bundled sweeps (sweeps/fig7_20_scenario1.toml): run from the \
         repository root"
            .into(),
    ))
}

/// `scenario = "…"` of a sweep table read from `src`, made absolute, so the sweep can be written
/// elsewhere.
pub fn absolute_scenario(t: &mut toml::Table, src: &Path) {
    if let Some(toml::Value::String(s)) = t.get("scenario").cloned() {
        let abs = src.parent().unwrap_or(Path::new(".")).join(s);
        let abs = abs.canonicalize().unwrap_or(abs);
        t.insert(
            "scenario".into(),
            toml::Value::String(abs.to_string_lossy().into_owned()),
        );
    }
}
