//! Writing reports to disk: `report.md`, one CSV per section, and the figures of each dataset.

use std::path::{Path, PathBuf};

use super::{Report, Section, comparison_markdown};
use crate::AnalysisError;

/// Writes `report.md` with every report, one CSV per section and the figures each dataset
/// supports (PNG + SVG, see [`crate::plots::write_all`]) into `out`. With several datasets the
/// file names start with `<i>-<dataset>-`. Returns the files.
pub fn write(reports: &[Report], out: &Path) -> Result<Vec<PathBuf>, AnalysisError> {
    write_with(reports, out, true)
}

/// [`write()`], drawing the figures only when `plots` is true.
pub fn write_with(
    reports: &[Report],
    out: &Path,
    plots: bool,
) -> Result<Vec<PathBuf>, AnalysisError> {
    write_report(reports, &[], out, plots)
}

/// [`write_with`], with `comparison` (the thesis comparison, [`crate::thesis::sections`])
/// rendered first in `report.md` and written as `thesis-<slug>.csv`.
pub fn write_report(
    reports: &[Report],
    comparison: &[Section],
    out: &Path,
    plots: bool,
) -> Result<Vec<PathBuf>, AnalysisError> {
    let io = AnalysisError::io_at;
    std::fs::create_dir_all(out).map_err(io(out))?;
    let mut files = Vec::new();
    let prefix = |i: usize, r: &Report| {
        if reports.len() == 1 {
            String::new()
        } else {
            let stem = r
                .dir
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| format!("dataset{i}"));
            format!("{i}-{stem}-")
        }
    };
    let mut sets = Vec::new();
    for (i, r) in reports.iter().enumerate() {
        if plots {
            // A dataset the plots cannot read (an older schema) still gets its tables; a file
            // that cannot be written is an error.
            let mut set = match crate::plots::write_all(&r.dir, out, &prefix(i, r)) {
                Ok(s) => s,
                Err(e @ (AnalysisError::Format { .. } | AnalysisError::Config { .. })) => {
                    crate::plots::PlotSet {
                        plots: Vec::new(),
                        notes: vec![format!("warning: no plots: {e}")],
                    }
                }
                Err(e) => return Err(e),
            };
            if let Some(f) = replay(&r.dir, out, &prefix(i, r), &mut set.notes)? {
                files.push(f);
            }
            for p in &set.plots {
                files.push(p.png.clone());
                files.push(p.svg.clone());
            }
            sets.push(Some(set));
        } else {
            sets.push(None);
        }
    }
    for (i, r) in reports.iter().enumerate() {
        for s in &r.sections {
            let p = out.join(format!("{}{}.csv", prefix(i, r), s.slug));
            std::fs::write(&p, s.table.to_csv()).map_err(io(&p))?;
            files.push(p);
        }
    }
    for s in comparison {
        let p = out.join(format!("thesis-{}.csv", s.slug));
        std::fs::write(&p, s.table.to_csv()).map_err(io(&p))?;
        files.push(p);
    }
    let mut md = comparison_markdown(comparison);
    md.push_str(
        &reports
            .iter()
            .zip(&sets)
            .map(|(r, s)| r.to_markdown_with(s.as_ref()))
            .collect::<Vec<_>>()
            .join("\n"),
    );
    let p = out.join("report.md");
    std::fs::write(&p, md).map_err(io(&p))?;
    files.insert(0, p);
    Ok(files)
}

/// Beside a traced dataset's static plots: its first traced run exported as MCAP
/// (`crate::export`) to `out/<prefix>replay-<run_id>.mcap`, with a note linking it. A dataset
/// without traced runs gets none; one whose run cannot be exported gets a warning note instead
/// (the tables and plots still stand).
fn replay(
    dir: &Path,
    out: &Path,
    prefix: &str,
    notes: &mut Vec<String>,
) -> Result<Option<PathBuf>, AnalysisError> {
    use crate::export::{export_run, traced_runs};
    // Any failure of the replay (including a dataset the exporter's stricter reader refuses) is
    // a warning note: the report's tables and plots do not depend on it.
    let first = match traced_runs(dir) {
        Ok(ids) => ids.into_iter().next(),
        Err(e) => {
            notes.push(format!("warning: no replay: {e}"));
            None
        }
    };
    let Some(id) = first else { return Ok(None) };
    let name = format!("{prefix}replay-{id}.mcap");
    let path = out.join(&name);
    match export_run(dir, &id, &path, true) {
        Ok(s) => {
            notes.push(format!(
                "**Replay** of traced run `{id}` ({:.1} MB, {:.0}–{:.0} s simulated): \
                 [{name}]({name}) — open it with `rerun {name}` (`pip install rerun-sdk`) or in \
                 Foxglove: the UAVs, the neighbours each one tracks where it estimates them, the \
                 designed edges coloured by range error, the sensors' fields of view, M1, \
                 `n_tracked` and the events over time (docs/CONTRACT.md, \"formation export\").",
                s.bytes as f64 / 1e6,
                s.time_range_s.0,
                s.time_range_s.1
            ));
            Ok(Some(path))
        }
        Err(e) => {
            notes.push(format!("warning: no replay of run `{id}`: {e}"));
            Ok(None)
        }
    }
}
