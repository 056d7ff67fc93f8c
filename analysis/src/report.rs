//! `formation report`: a dataset → a report made of sections, one per table the dataset has.
//! [`SECTIONS`] lists the section builders; each returns `None` when its table is absent, so a
//! dataset with a `measurements` table gets its sections by adding a builder here, without
//! touching the others. [`write`] also draws the dataset's figures ([`crate::plots`]) next to
//! the CSVs and lists them in `report.md`.

use std::path::{Path, PathBuf};

use crate::AnalysisError;
use crate::aggregate::{self, CellStats};
use crate::load;
use crate::plots::PlotSet;
use crate::tables::{Align, Table};

/// One part of a report: a titled table with notes.
#[derive(Clone, Debug, PartialEq)]
pub struct Section {
    /// Title.
    pub title: String,
    /// File stem for the CSV written with `--out` (`m1_m2_by_cell` → `m1_m2_by_cell.csv`).
    pub slug: String,
    /// The table.
    pub table: Table,
    /// Lines printed under the table.
    pub notes: Vec<String>,
}

/// The report of one dataset.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    /// The dataset directory.
    pub dir: PathBuf,
    /// Its sections, in [`SECTIONS`] order.
    pub sections: Vec<Section>,
}

/// A section builder: `Ok(None)` when the dataset lacks what it needs.
pub type SectionFn = fn(&Path) -> Result<Option<Section>, AnalysisError>;

/// Every section builder, in report order. Builders for `measurements` (IR, camera
/// characterisation) and `segments` go here.
pub const SECTIONS: &[SectionFn] = &[
    runs_section,
    segments_section,
    crate::measurements::ir_section,
    crate::measurements::camera_section,
];

/// Builds the report of the dataset in `dir`.
pub fn build(dir: &Path) -> Result<Report, AnalysisError> {
    let mut sections = Vec::new();
    for f in SECTIONS {
        sections.extend(f(dir)?);
    }
    Ok(Report {
        dir: dir.to_owned(),
        sections,
    })
}

/// The report of `dir` as terminal text.
pub fn render(dir: &Path) -> Result<String, AnalysisError> {
    Ok(build(dir)?.to_text())
}

fn num(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "-".into()
    }
}

fn raw(x: f64) -> String {
    if x.is_finite() {
        format!("{x:?}")
    } else {
        String::new()
    }
}

/// M1 and M2 per cell, from `runs`.
pub fn runs_section(dir: &Path) -> Result<Option<Section>, AnalysisError> {
    if load::table_files(dir, "runs")?.is_empty() {
        return Ok(None);
    }
    let runs = load::load_runs(dir)?;
    let stats = aggregate::by_cell(&runs);
    Ok(Some(cells_section(&runs, &stats)))
}

fn cells_section(runs: &load::Runs, stats: &[CellStats]) -> Section {
    let mut headers: Vec<String> = runs.swept.clone();
    let mut align = vec![Align::Right; headers.len()];
    for h in [
        "runs",
        "ok",
        "diverged",
        "panicked",
        "M1 mean ± std [m]",
        "M1 max mean [m]",
        "M2 [%]",
        "M2 95 % CI [%]",
    ] {
        headers.push(h.into());
        align.push(Align::Right);
    }
    let mut csv_headers: Vec<String> = runs.swept.clone();
    csv_headers.extend(
        [
            "runs",
            "ok",
            "diverged",
            "panicked",
            "m1_mean_m",
            "m1_std_m",
            "m1_samples",
            "m1_max_mean_m",
            "m2_pct",
            "m2_ci_low_pct",
            "m2_ci_high_pct",
        ]
        .map(String::from),
    );
    let mut rows = Vec::new();
    let mut csv_rows = Vec::new();
    for s in stats {
        let cell: Vec<String> = s.cell.iter().map(|v| v.to_string()).collect();
        let mut r = cell.clone();
        r.extend([
            s.runs.to_string(),
            s.ok.to_string(),
            s.diverged.to_string(),
            s.panicked.to_string(),
            format!("{} ± {}", num(s.m1_mean_m, 3), num(s.m1_std_m, 3)),
            num(s.m1_max_mean_m, 3),
            num(s.m2_pct, 1),
            format!("[{}, {}]", num(s.m2_ci_pct.0, 1), num(s.m2_ci_pct.1, 1)),
        ]);
        rows.push(r);
        let mut c = cell;
        c.extend([
            s.runs.to_string(),
            s.ok.to_string(),
            s.diverged.to_string(),
            s.panicked.to_string(),
            raw(s.m1_mean_m),
            raw(s.m1_std_m),
            s.m1_samples.to_string(),
            raw(s.m1_max_mean_m),
            raw(s.m2_pct),
            raw(s.m2_ci_pct.0),
            raw(s.m2_ci_pct.1),
        ]);
        csv_rows.push(c);
    }
    let total: u64 = stats.iter().map(|s| s.runs).sum();
    let ok: u64 = stats.iter().map(|s| s.ok).sum();
    let mut notes = vec![format!(
        "{total} runs in {} cells, {ok} ok; M1 pools every instantaneous sample of the ok \
             runs; M2 = broke and did not recover, % of ok runs (Wilson 95 % interval).",
        stats.len()
    )];
    if runs.duplicates > 0 {
        notes.push(format!(
            "warning: {} rows repeat a run_id and were ignored",
            runs.duplicates
        ));
    }
    Section {
        title: format!(
            "M1 and M2 per cell — sweep {}",
            if runs.sweeps.is_empty() {
                "-".to_string()
            } else {
                runs.sweeps.join(", ")
            }
        ),
        slug: "m1_m2_by_cell".into(),
        table: Table {
            headers,
            align,
            rows,
            csv_rows,
            csv_headers,
        },
        notes,
    }
}

/// M1 per course segment and cell, from `segments` (Fig 7.20c): per (cell, segment) the mean ±
/// std over runs of the segment's time-mean M1, the mean of its maxima, and the share of runs
/// whose formation broke inside it.
pub fn segments_section(dir: &Path) -> Result<Option<Section>, AnalysisError> {
    if load::table_files(dir, "segments")?.is_empty() {
        return Ok(None);
    }
    let segs = crate::plots::data::load_segments(dir)?;
    if segs.is_empty() {
        return Ok(None);
    }
    let runs = load::load_runs(dir)?;
    let cell_of: std::collections::HashMap<&str, &Vec<load::Value>> = runs
        .rows
        .iter()
        .filter(|r| r.status == "ok")
        .map(|r| (r.run_id.as_str(), &r.cell))
        .collect();
    // Segment order: by mean entry time over the runs (the course order), then name.
    let mut first: std::collections::BTreeMap<&str, (f64, usize)> = Default::default();
    for s in &segs {
        let e = first.entry(s.segment.as_str()).or_insert((0.0, 0));
        e.0 += s.t_enter_s;
        e.1 += 1;
    }
    let mut order: Vec<(&str, f64)> = first.iter().map(|(k, v)| (*k, v.0 / v.1 as f64)).collect();
    order.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(b.0)));
    let rank: std::collections::HashMap<&str, usize> = order
        .iter()
        .enumerate()
        .map(|(i, (k, _))| (*k, i))
        .collect();
    type Acc<'a> = Vec<&'a crate::plots::data::SegmentRow>;
    let mut acc: std::collections::BTreeMap<(Vec<load::Value>, usize, &str), Acc> =
        Default::default();
    for s in &segs {
        let Some(cell) = cell_of.get(s.run_id.as_str()) else {
            continue;
        };
        acc.entry((
            (*cell).clone(),
            rank[s.segment.as_str()],
            s.segment.as_str(),
        ))
        .or_default()
        .push(s);
    }
    let mut headers: Vec<String> = runs.swept.clone();
    headers.extend(
        [
            "segment",
            "runs",
            "M1 mean ± std [m]",
            "M1 max mean [m]",
            "broke in it [%]",
        ]
        .map(String::from),
    );
    let mut csv_headers: Vec<String> = runs.swept.clone();
    csv_headers.extend(
        [
            "segment",
            "runs",
            "m1_mean_m",
            "m1_std_m",
            "m1_max_mean_m",
            "broke_pct",
        ]
        .map(String::from),
    );
    let mut align = vec![Align::Right; headers.len()];
    align[runs.swept.len()] = Align::Left;
    let mut table = Table {
        headers,
        align,
        csv_headers,
        ..Default::default()
    };
    for ((cell, _, seg), v) in &acc {
        let st = aggregate::SegmentStats::of(v.iter().copied());
        let (m, sd, mx) = (st.m1_mean_m, st.m1_std_m, st.m1_max_mean_m);
        let broke = 100.0 * st.broke as f64 / st.rows as f64;
        let c: Vec<String> = cell.iter().map(|x| x.to_string()).collect();
        let mut r = c.clone();
        r.extend([
            seg.to_string(),
            v.len().to_string(),
            format!("{} ± {}", num(m, 3), num(sd, 3)),
            num(mx, 3),
            num(broke, 1),
        ]);
        table.rows.push(r);
        let mut cr = c;
        cr.extend([
            seg.to_string(),
            v.len().to_string(),
            raw(m),
            raw(sd),
            raw(mx),
            raw(broke),
        ]);
        table.csv_rows.push(cr);
    }
    Ok(Some(Section {
        title: "M1 per course segment (Fig 7.20c)".into(),
        slug: "m1_by_segment".into(),
        table,
        notes: vec![
            "Per cell and segment, in course order: mean ± std over the ok runs of the \
             segment's time-mean M1; 'broke in it' = runs whose formation broke inside the \
             segment (MODEL §9)."
                .into(),
        ],
    }))
}

impl Report {
    /// Terminal text.
    pub fn to_text(&self) -> String {
        let mut out = format!("# {}\n", self.dir.display());
        for s in &self.sections {
            out.push_str(&format!("\n{}\n\n{}", s.title, s.table.to_text()));
            for n in &s.notes {
                out.push_str(&format!("{n}\n"));
            }
        }
        out
    }

    /// Markdown.
    pub fn to_markdown(&self) -> String {
        self.to_markdown_with(None)
    }

    /// Markdown, with a "Plots" section listing `plots` (file names relative to the report)
    /// when given.
    pub fn to_markdown_with(&self, plots: Option<&PlotSet>) -> String {
        let mut out = format!("# Report: `{}`\n", self.dir.display());
        for s in &self.sections {
            out.push_str(&format!("\n## {}\n\n{}\n", s.title, s.table.to_markdown()));
            for n in &s.notes {
                out.push_str(&format!("{n}\n\n"));
            }
        }
        if let Some(p) = plots {
            out.push_str("\n## Plots\n\n");
            if p.plots.is_empty() {
                out.push_str("The dataset supports no plot.\n\n");
            }
            let name = |f: &Path| {
                f.file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default()
            };
            for f in &p.plots {
                out.push_str(&format!(
                    "### {}\n\n![{}]({})\n\n[SVG]({})\n\n",
                    f.title,
                    f.title,
                    name(&f.png),
                    name(&f.svg)
                ));
            }
            for n in &p.notes {
                out.push_str(&format!("{n}\n\n"));
            }
        }
        out
    }
}

/// The thesis comparison as Markdown ("" when empty).
pub fn comparison_markdown(comparison: &[Section]) -> String {
    if comparison.is_empty() {
        return String::new();
    }
    let mut out = String::from("# Thesis comparison\n");
    for s in comparison {
        out.push_str(&format!("\n## {}\n\n{}\n", s.title, s.table.to_markdown()));
        for n in &s.notes {
            out.push_str(&format!("{n}\n\n"));
        }
    }
    out.push('\n');
    out
}

/// The thesis comparison as terminal text.
pub fn comparison_text(comparison: &[Section]) -> String {
    let mut out = String::new();
    for s in comparison {
        out.push_str(&format!("\n{}\n\n{}", s.title, s.table.to_text()));
        for n in &s.notes {
            out.push_str(&format!("{n}\n"));
        }
    }
    out
}

/// Writes `report.md` with every report, one CSV per section and the figures each dataset
/// supports (PNG + SVG, see [`crate::plots::write_all`]) into `out`. With several datasets the
/// file names start with `<i>-<dataset>-`. Returns the files.
pub fn write(reports: &[Report], out: &Path) -> Result<Vec<PathBuf>, AnalysisError> {
    write_with(reports, out, true)
}

/// [`write`], drawing the figures only when `plots` is true.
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
    let io = |path: &Path| {
        let path = path.to_owned();
        move |source| AnalysisError::Io { path, source }
    };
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
            let set = match crate::plots::write_all(&r.dir, out, &prefix(i, r)) {
                Ok(s) => s,
                Err(e @ (AnalysisError::Format { .. } | AnalysisError::Config { .. })) => {
                    crate::plots::PlotSet {
                        plots: Vec::new(),
                        notes: vec![format!("warning: no plots: {e}")],
                    }
                }
                Err(e) => return Err(e),
            };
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
