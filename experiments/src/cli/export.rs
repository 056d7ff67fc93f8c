//! `formation export DIR (--run RUN_ID | --all) [--out PATH] [--force]`: a traced run as an MCAP
//! file for Rerun (`rerun FILE.mcap`) and Foxglove; the exporter is `analysis::export`. A run
//! that was not traced is refused (exit 2, nothing written) with the command that traces it:
//! `formation run` of its scenario file, seed and overrides (the sweep's fixed `[set]` and the
//! run's swept values for a sweep), which gives it the same run id.

use std::path::{Path, PathBuf};

use analysis::export::{self, ExportError};
use clap::Args;

use super::{CliError, EXIT_OK};
use crate::manifest::{Manifest, SweepManifest};

/// Arguments of `formation export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The dataset directory.
    pub dir: PathBuf,
    /// The run to export (its `run_id`).
    #[arg(long, conflicts_with = "all", required_unless_present = "all")]
    pub run: Option<String>,
    /// Export every traced run of the dataset.
    #[arg(long)]
    pub all: bool,
    /// The file to write (with --run; default DIR/mcap/RUN_ID.mcap), or with --all the
    /// directory to write RUN_ID.mcap files into (default DIR/mcap).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace files that exist.
    #[arg(long)]
    pub force: bool,
}

/// Runs `formation export`.
pub fn run(a: ExportArgs) -> Result<u8, CliError> {
    if !a.dir.join("runs").is_dir() {
        return Err(CliError::Usage(format!(
            "{}: no runs/ directory (is this a dataset directory?)",
            a.dir.display()
        )));
    }
    let ids = match &a.run {
        Some(id) => vec![id.clone()],
        None => {
            let ids = export::traced_runs(&a.dir).map_err(|e| refusal(&a.dir, e))?;
            if ids.is_empty() {
                return Err(CliError::Usage(format!(
                    "{}: no traced runs (no series rows); trace runs with `formation run … \
                     --trace` or a sweep with `trace = true` (nothing was written)",
                    a.dir.display()
                )));
            }
            ids
        }
    };
    let default_dir = a.dir.join("mcap");
    let mut done = Vec::new();
    for id in &ids {
        let out = match (&a.out, a.all) {
            (Some(f), false) => f.clone(),
            (Some(d), true) => d.join(format!("{id}.mcap")),
            (None, _) => default_dir.join(format!("{id}.mcap")),
        };
        let s = export::export_run(&a.dir, id, &out, a.force).map_err(|e| refusal(&a.dir, e))?;
        let total: u64 = s.messages.values().sum();
        eprintln!(
            "wrote {} ({} bytes, {} messages on {} channels, t = {:.3}–{:.3} s)",
            s.path.display(),
            s.bytes,
            total,
            s.messages.len(),
            s.time_range_s.0,
            s.time_range_s.1
        );
        done.push(s.path);
    }
    if !done.is_empty() {
        eprintln!("open with: rerun {}", done[0].display());
    }
    Ok(EXIT_OK)
}

/// The CLI error of an export failure: a refusal (exit 2) for a missing or untraced run or an
/// existing output, ending with the command that fixes it; a read or write failure otherwise.
fn refusal(dir: &Path, e: ExportError) -> CliError {
    match e {
        ExportError::NotTraced {
            ref run_id, seed, ..
        } => {
            let cmd = trace_command(dir, run_id, seed);
            CliError::Usage(format!(
                "{e} (nothing was written); trace it into a dataset of its own and export that:\n  \
                 {cmd}\n  formation export {} --run {run_id}",
                traced_dir(dir, run_id).display()
            ))
        }
        ExportError::NoRun { .. } | ExportError::Exists { .. } => CliError::Usage(format!(
            "{e}{}",
            if matches!(e, ExportError::NoRun { .. }) {
                format!(
                    " (nothing was written); list the traced ones with: formation export {} --all",
                    dir.display()
                )
            } else {
                String::new()
            }
        )),
        ExportError::Analysis(analysis::AnalysisError::Determinism { .. }) => {
            CliError::Usage(e.to_string())
        }
        other => CliError::Runner(other.to_string()),
    }
}

fn traced_dir(dir: &Path, run_id: &str) -> PathBuf {
    dir.join("traced").join(run_id)
}

/// `formation run SCENARIO --seed SEED [--set K=V]... --trace --out DIR/traced/RUN_ID`, from the
/// dataset's manifest: a `run` dataset's scenario file and overrides; a sweep's scenario file,
/// its `--set` overrides, its fixed `[set]` and the run's swept values. When no manifest reads,
/// the scenario is left as a placeholder.
pub fn trace_command(dir: &Path, run_id: &str, seed: u64) -> String {
    let mut parts: Vec<String> = vec!["formation".into(), "run".into()];
    let mut sets: Vec<String> = Vec::new();
    let text = std::fs::read_to_string(dir.join("manifest.json")).unwrap_or_default();
    let kind = serde_json::from_str::<serde_json::Value>(&text)
        .ok()
        .and_then(|v| v["kind"].as_str().map(str::to_string));
    match kind.as_deref() {
        Some("run") => match serde_json::from_str::<Manifest>(&text) {
            Ok(m) => {
                parts.push(quote(&m.scenario_file.display().to_string()));
                sets.extend(m.overrides);
            }
            Err(_) => parts.push("SCENARIO.toml".into()),
        },
        Some("sweep") => match SweepManifest::read(&dir.join("manifest.json")) {
            Ok(m) => {
                parts.push(quote(&m.scenario_file.display().to_string()));
                if let Some(set) = m.definition.get("set").and_then(|s| s.as_object()) {
                    sets.extend(set.iter().map(|(k, v)| format!("{k}={}", json_value(v))));
                }
                sets.extend(m.overrides.iter().cloned());
                sets.extend(swept_values(dir, run_id, &m));
            }
            Err(_) => parts.push("SCENARIO.toml".into()),
        },
        _ => parts.push("SCENARIO.toml".into()),
    }
    parts.push(format!("--seed {seed}"));
    for s in sets {
        parts.push(format!("--set {}", quote(&s)));
    }
    parts.push("--trace".into());
    parts.push(format!(
        "--out {}",
        quote(&traced_dir(dir, run_id).display().to_string())
    ));
    parts.join(" ")
}

/// `key=value` for each swept key of the sweep, from the run's `runs` row.
fn swept_values(dir: &Path, run_id: &str, m: &SweepManifest) -> Vec<String> {
    let Ok(rows) = crate::output::read_runs(dir) else {
        return Vec::new();
    };
    let Some(row) = rows.into_iter().find(|r| r.run_id == run_id) else {
        return Vec::new();
    };
    m.axes
        .iter()
        .filter_map(|ax| {
            row.swept.iter().find(|(k, _)| *k == ax.key).map(|(k, v)| {
                let v = match v {
                    crate::record::SweptValue::Int(x) => x.to_string(),
                    crate::record::SweptValue::Float(x) => format!("{x:?}"),
                    crate::record::SweptValue::Bool(x) => x.to_string(),
                    crate::record::SweptValue::Str(x) => x.clone(),
                };
                format!("{k}={v}")
            })
        })
        .collect()
}

fn json_value(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Shell-quotes `s` when it holds anything but a plain path or key=value.
fn quote(s: &str) -> String {
    if s.chars()
        .all(|c| c.is_ascii_alphanumeric() || "/._-=:+,".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}
