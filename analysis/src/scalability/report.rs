//! The scalability study's report on disk: its sections as Markdown and CSV, its figures
//! ([`crate::plots::scalability`]) and each dataset's own report. It sits in a module of its own,
//! above both the study ([`super`]) and its figures, because the figures read the study's cells:
//! writing the report from the study's own file would tie the two in a circle.

use std::path::{Path, PathBuf};

use super::ScaleRun;
use crate::AnalysisError;
use crate::report::Section;

/// Writes the study's report into `out`: `report.md` (the study's `sections`, its M1 / M2-vs-N
/// figures when `plots`, then each dataset's own tables) and one CSV per section. Returns the
/// files.
pub fn write_report(
    runs: &[ScaleRun],
    sections: &[Section],
    dirs: &[PathBuf],
    out: &Path,
    plots: bool,
) -> Result<Vec<PathBuf>, AnalysisError> {
    let io = |path: &Path| {
        let path = path.to_owned();
        move |source| AnalysisError::Io { path, source }
    };
    std::fs::create_dir_all(out).map_err(io(out))?;
    let mut files = Vec::new();
    let mut md = String::from(
        "# Scalability study (beyond the thesis: §7.2.4 stops at 6 UAVs)\n\nScenario 1 \
         (s724_scenario1), the teleoperator's full script with its rotations capped at 1.2 m/s \
         edge speed; the set-up per N is in the sweep files (`sweeps/scalability_*.toml`).\n",
    );
    for s in sections {
        md.push_str(&format!("\n## {}\n\n{}\n", s.title, s.table.to_markdown()));
        for n in &s.notes {
            md.push_str(&format!("{n}\n\n"));
        }
        let p = out.join(format!("{}.csv", s.slug));
        std::fs::write(&p, s.table.to_csv()).map_err(io(&p))?;
        files.push(p);
    }
    if plots {
        md.push_str("\n## Figures\n\n");
        let figs = [
            (
                "M1 mean ± std vs N",
                crate::plots::scalability::m1_vs_n(runs, out, "scalability_m1_vs_n")?,
            ),
            (
                "M2 vs N",
                crate::plots::scalability::m2_vs_n(runs, out, "scalability_m2_vs_n")?,
            ),
        ];
        for (title, f) in figs {
            if let Some(f) = f {
                let name = |p: &Path| {
                    p.file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                        .unwrap_or_default()
                };
                md.push_str(&format!(
                    "### {title}\n\n![{title}]({})\n\n[SVG]({})\n\n",
                    name(&f[0]),
                    name(&f[1])
                ));
                files.extend(f);
            }
        }
    }
    for d in dirs {
        match crate::report::build(d) {
            Ok(r) => md.push_str(&format!("\n{}", r.to_markdown())),
            Err(e) => md.push_str(&format!("\nno report for {}: {e}\n", d.display())),
        }
    }
    let p = out.join("report.md");
    std::fs::write(&p, md).map_err(io(&p))?;
    files.insert(0, p);
    Ok(files)
}
