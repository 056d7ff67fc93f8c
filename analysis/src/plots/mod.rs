//! Plots of a dataset, each written as `NAME.png` and `NAME.svg`, mirroring the thesis's §7.2
//! figures:
//! - per run, from `series` ([`run`]): trajectories top view (Fig 7.13b / 7.17 / 7.19b,c),
//!   range errors of the designed pairs with M1 (Fig 7.14 / 7.15 / 7.18a), bearings and
//!   apertures (Fig 7.16), external and on-board estimates vs truth (Fig 7.18b,c);
//! - per sweep, from `runs` and `segments` ([`sweep`]): M1 mean ± std vs N and vs ψ_b (Fig
//!   7.20a,b), M1 per course segment (Fig 7.20c), M2 per steering mode.
//!
//! [`write_all`] draws what a dataset supports: the per-run figures for the first run (lowest
//! seed, then run id) of each (scenario, steering) combination that has `series` rows; the
//! M1-vs-axis panels when `n_uav` or `psi_b_deg` takes two or more values among the ok runs; the
//! segment bars when `segments` has rows; M2 bars when there are ok formation runs. A run whose
//! `config_toml` the engine cannot read (a dataset of another engine version) gets no per-run
//! figures and a note instead.

pub mod canvas;
pub mod data;
pub mod run;
pub mod scalability;
pub mod shapes;
pub mod sweep;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::AnalysisError;
use data::RunInfo;
pub use run::RunData;

/// One written figure.
#[derive(Clone, Debug, PartialEq)]
pub struct Plot {
    /// Title for the report (names the thesis figure it mirrors).
    pub title: String,
    /// The PNG file.
    pub png: PathBuf,
    /// The SVG file.
    pub svg: PathBuf,
}

/// The figures of one dataset, and why some were not drawn.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlotSet {
    /// The figures, in report order.
    pub plots: Vec<Plot>,
    /// Notes (skipped runs, limits).
    pub notes: Vec<String>,
}

impl PlotSet {
    fn push(&mut self, title: String, files: Option<Vec<PathBuf>>) {
        if let Some(f) = files
            && let [png, svg] = &f[..]
        {
            self.plots.push(Plot {
                title,
                png: png.clone(),
                svg: svg.clone(),
            });
        }
    }
}

/// A file-name-safe version of `s`.
fn slug(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// The runs that get per-run figures: among those with series, the first (lowest seed, then run
/// id) of each (scenario, steering) combination.
pub fn representative_runs<'a>(
    runs: &'a [RunInfo],
    with_series: &std::collections::HashSet<String>,
) -> Vec<&'a RunInfo> {
    let mut best: BTreeMap<(&str, &str), &RunInfo> = BTreeMap::new();
    for r in runs.iter().filter(|r| with_series.contains(&r.run_id)) {
        let k = (r.scenario.as_str(), r.steering.as_str());
        let e = best.entry(k).or_insert(r);
        if (r.seed, &r.run_id) < (e.seed, &e.run_id) {
            *e = r;
        }
    }
    best.into_values().collect()
}

/// Draws every figure the dataset in `dir` supports into `out` (created if needed), file names
/// starting with `prefix` (empty for one dataset).
pub fn write_all(dir: &Path, out: &Path, prefix: &str) -> Result<PlotSet, AnalysisError> {
    std::fs::create_dir_all(out).map_err(|source| AnalysisError::Io {
        path: out.to_owned(),
        source,
    })?;
    let runs = data::load_run_infos(dir)?;
    let mut set = PlotSet::default();

    let with_series = data::series_run_ids(dir)?;
    let reps = representative_runs(&runs, &with_series);
    let n_reps = reps.len();
    if !reps.is_empty() {
        let ids: Vec<&str> = reps.iter().map(|r| r.run_id.as_str()).collect();
        let series = data::load_series(dir, &ids)?;
        for r in reps {
            let Some(s) = series.get(&r.run_id) else {
                continue;
            };
            let scene = match data::scene(r) {
                Ok(sc) => sc,
                Err(e) => {
                    set.notes
                        .push(format!("no per-run plots for {}: {e}", r.run_id));
                    continue;
                }
            };
            let d = RunData {
                run: r,
                series: s,
                scene: &scene,
            };
            let stem = format!(
                "{prefix}{}-{}-seed{}",
                slug(&r.scenario),
                slug(&r.steering),
                r.seed
            );
            let what = format!("{}, {}, seed {}", r.scenario, r.steering, r.seed);
            set.push(
                format!("Trajectories, top view (Fig 7.13b / 7.17 / 7.19 analogue): {what}"),
                Some(run::trajectories(&d, out, &format!("{stem}-trajectories"))?),
            );
            set.push(
                format!("Range errors and M1 (Fig 7.14 / 7.15 / 7.18a analogue): {what}"),
                run::range_errors(&d, out, &format!("{stem}-range-errors"))?,
            );
            set.push(
                format!("Bearings and apertures (Fig 7.16 analogue): {what}"),
                run::bearings(&d, out, &format!("{stem}-bearings"))?,
            );
            set.push(
                format!("Estimates vs truth (Fig 7.18b,c analogue): {what}"),
                run::estimates(&d, out, &format!("{stem}-estimates"))?,
            );
        }
        if with_series.len() > n_reps {
            set.notes.push(format!(
                "{} runs have series; per-run plots show the first run (lowest seed) of each \
                 (scenario, steering) combination.",
                with_series.len()
            ));
        }
    }

    set.push(
        "M1 mean ± std vs formation size (Fig 7.20a,b analogue)".into(),
        sweep::m1_vs(
            &runs,
            sweep::Axis::NUav,
            out,
            &format!("{prefix}m1-vs-n-uav"),
        )?,
    );
    set.push(
        "M1 mean ± std vs yaw bias ψ_b (Fig 7.20a,b analogue)".into(),
        sweep::m1_vs(
            &runs,
            sweep::Axis::PsiB,
            out,
            &format!("{prefix}m1-vs-psi-b"),
        )?,
    );
    let segments = crate::load::load_segments(dir)?;
    set.push(
        "M1 per course segment (Fig 7.20c analogue)".into(),
        sweep::segment_bars(&runs, &segments, out, &format!("{prefix}m1-by-segment"))?,
    );
    if sweep::formation_runs(&runs).len() > 1 {
        set.push(
            "M2 per steering mode, Wilson 95 % intervals".into(),
            sweep::m2_bars(&runs, out, &format!("{prefix}m2-by-steering"))?,
        );
    }
    Ok(set)
}
