//! `formation report`: a dataset → a report made of sections, one per table the dataset has.
//! [`SECTIONS`] lists the section builders; each returns `None` when its table is absent, so a
//! dataset with a `measurements` table gets its sections by adding a builder here, without
//! touching the others. [`write()`] also draws the dataset's figures ([`crate::plots`]) next to
//! the CSVs and lists them in `report.md`.

use std::path::{Path, PathBuf};

use crate::AnalysisError;
use crate::plots::PlotSet;
use crate::tables::Table;

mod runs;
pub(crate) mod sensors;
mod write;

pub use runs::{runs_section, segments_section};
pub(crate) use sensors::camera_rows;
pub use sensors::{
    camera_grid_section, camera_section, camera_section_of, fig7_6_section, ir_section,
    ir_section_of,
};
pub use write::{write, write_report, write_with};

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
    ir_section,
    camera_section,
    fig7_6_section,
    camera_grid_section,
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

/// `x` with `digits` decimals, `-` when not finite (the printed tables).
fn num(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "-".into()
    }
}

/// `x` in full (`{x:?}`), empty when not finite (the CSVs).
fn raw(x: f64) -> String {
    if x.is_finite() {
        format!("{x:?}")
    } else {
        String::new()
    }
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
