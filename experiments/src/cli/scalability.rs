//! `formation scalability [--quick] [--out DIR] [--jobs N]`: the scalability study beyond the
//! thesis's six UAVs ([`analysis::scalability`]), kept out of `formation reproduce` and its time
//! budget. It runs the bundled sweeps [`SWEEPS`] into `DIR/<sweep name>/` (with `--resume`, so
//! an interrupted study continues), then writes `DIR/report/report.md`: the study's sections
//! (results, IR channel, cost and verdicts per N × mode × sensor), its M1 / M2-vs-N figures, the
//! wall time, and each dataset's own tables.
//!
//! `--report-only` runs nothing and reports on what the directories hold (a partial study).
//! `--quick` keeps the pipeline and its verdict rules on a reduced plan: 2 seeds and the cells
//! with N ≤ 50 (the zip columns of each sweep filtered together), written to `DIR/sweeps/`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;

use super::sweep::SweepArgs;
use super::{CliError, EXIT_INTERRUPTED, EXIT_OK};
use analysis::report::Section;
use analysis::tables::{Align, Table};

/// The study's sweeps in `sweeps/`, in run order.
pub const SWEEPS: &[&str] = &["scalability_ideal", "scalability_ir"];

/// `--quick`: replicate seeds per cell [chosen: the fewest a paired interval can use].
pub const QUICK_SEEDS: i64 = 2;
/// `--quick`: the largest formation kept [chosen: the brief's N ≤ 50].
pub const QUICK_MAX_N: i64 = 50;

/// Arguments of `formation scalability`.
#[derive(Debug, Args)]
pub struct ScalabilityArgs {
    /// 2 seeds and N ≤ 50: the pipeline in about a minute, not the statistics.
    #[arg(long)]
    pub quick: bool,
    /// Output root [default: results/scalability, or results/scalability-quick].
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
    /// Run nothing: report on what `DIR/scalability_*/` already holds (a partial study).
    #[arg(long)]
    pub report_only: bool,
}

/// The quick variant of a zip sweep: `seeds` replicates and only the zip positions whose
/// `formation.n_uav` is at most `max_n` (every axis filtered by the same positions), the
/// scenario path made absolute; written to `dir/<file name>`. Returns its path.
pub fn quick_zip(src: &Path, seeds: i64, max_n: i64, dir: &Path) -> Result<PathBuf, CliError> {
    let err = |e: String| CliError::Usage(format!("{}: {e}", src.display()));
    let text = std::fs::read_to_string(src).map_err(|e| err(e.to_string()))?;
    let mut t: toml::Table = toml::from_str(&text).map_err(|e| err(e.to_string()))?;
    t.insert("seeds".into(), toml::Value::Integer(seeds));
    if let Some(toml::Value::String(s)) = t.get("scenario").cloned() {
        let abs = src.parent().unwrap_or(Path::new(".")).join(s);
        let abs = abs.canonicalize().unwrap_or(abs);
        t.insert(
            "scenario".into(),
            toml::Value::String(abs.to_string_lossy().into_owned()),
        );
    }
    let Some(toml::Value::Table(axes)) = t.get_mut("axes") else {
        return Err(err("no [axes] table".into()));
    };
    let Some(toml::Value::Array(ns)) = axes.get("formation.n_uav") else {
        return Err(err("no formation.n_uav axis".into()));
    };
    let keep: Vec<bool> = ns
        .iter()
        .map(|v| v.as_integer().is_some_and(|n| n <= max_n))
        .collect();
    for (_, v) in axes.iter_mut() {
        if let toml::Value::Array(a) = v {
            if a.len() != keep.len() {
                return Err(err("zip axes of unequal length".into()));
            }
            let kept: Vec<toml::Value> = a
                .iter()
                .zip(&keep)
                .filter(|(_, k)| **k)
                .map(|(x, _)| x.clone())
                .collect();
            *a = kept;
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| CliError::Usage(format!("{}: {e}", dir.display())))?;
    let out = dir.join(src.file_name().unwrap_or_default());
    let body = format!(
        "# `formation scalability --quick`: {} reduced to {seeds} seeds and N ≤ {max_n}.\n{}",
        src.display(),
        toml::to_string(&t).map_err(|e| CliError::Usage(e.to_string()))?
    );
    std::fs::write(&out, body).map_err(|e| CliError::Usage(format!("{}: {e}", out.display())))?;
    Ok(out)
}

fn timing_section(
    rows: &[(String, usize, f64, f64)],
    total_s: f64,
    jobs: usize,
    quick: bool,
) -> Section {
    let mut table = Table {
        headers: ["sweep", "runs", "wall [s]", "simulated vehicle-seconds"]
            .map(String::from)
            .to_vec(),
        align: vec![Align::Left, Align::Right, Align::Right, Align::Right],
        ..Default::default()
    };
    for (name, runs, wall, vs) in rows {
        table.rows.push(vec![
            name.clone(),
            runs.to_string(),
            format!("{wall:.1}"),
            format!("{vs:.0}"),
        ]);
    }
    Section {
        title: "Scalability: wall time of the study".into(),
        slug: "scalability_timing".into(),
        table,
        notes: vec![format!(
            "{} plan, {jobs} parallel runs on {} logical cores; total {total_s:.1} s (only runs \
             not already in the output directory are timed).",
            if quick { "quick" } else { "full" },
            std::thread::available_parallelism().map_or(0, |n| n.get()),
        )],
    }
}

/// Runs `formation scalability`.
pub fn run(a: ScalabilityArgs) -> Result<u8, CliError> {
    let clock = Instant::now();
    let sweeps = super::reproduce::sweeps_dir()?;
    let out = a.out.clone().unwrap_or_else(|| {
        PathBuf::from("results").join(if a.quick {
            "scalability-quick"
        } else {
            "scalability"
        })
    });
    let jobs =
        super::sweep::resolve_jobs(a.jobs, |k| std::env::var(k).ok()).map_err(CliError::Usage)?;
    let mut files = Vec::new();
    for s in SWEEPS {
        let src = sweeps.join(format!("{s}.toml"));
        let file = if a.quick {
            quick_zip(&src, QUICK_SEEDS, QUICK_MAX_N, &out.join("sweeps"))?
        } else {
            src
        };
        crate::sweep::plan::SweepPlan::load(&file, &[])?;
        files.push(file);
    }
    let mut worst = EXIT_OK;
    let mut timing = Vec::new();
    let mut dirs = Vec::new();
    for (s, file) in SWEEPS.iter().zip(files) {
        let dir = out.join(s);
        if !a.quiet {
            eprintln!("== {s}");
        }
        let t0 = Instant::now();
        let code = if a.report_only {
            EXIT_OK
        } else {
            super::sweep::run(SweepArgs {
                sweep: file,
                out: Some(dir.clone()),
                jobs: Some(jobs),
                shard: None,
                shards: None,
                resume: true,
                retry_failed: false,
                force: false,
                dry_run: false,
                finalize: false,
                quiet: a.quiet,
                sets: Vec::new(),
                batch_runs: 64,
                batch_seconds: 5.0,
            })?
        };
        let wall = t0.elapsed().as_secs_f64();
        let rows = analysis::scalability::load(&dir).unwrap_or_default();
        let vs: f64 = rows.iter().map(|r| r.sim_time_s * r.n_uav as f64).sum();
        if !a.quiet {
            eprintln!("   {} runs, {wall:.1} s wall", rows.len());
        }
        timing.push((s.to_string(), rows.len(), wall, vs));
        if !rows.is_empty() {
            dirs.push(dir);
        }
        if code == EXIT_INTERRUPTED {
            return Ok(EXIT_INTERRUPTED);
        }
        worst = worst.max(code);
    }
    let total_s = clock.elapsed().as_secs_f64();
    let runs =
        analysis::scalability::load_all(&dirs).map_err(|e| CliError::Runner(e.to_string()))?;
    let mut sections = analysis::scalability::sections(&runs);
    sections.push(timing_section(&timing, total_s, jobs, a.quick));
    print!("{}", analysis::report::comparison_text(&sections));
    let report_dir = out.join("report");
    match analysis::scalability::report::write_report(
        &runs,
        &sections,
        &dirs,
        &report_dir,
        !a.no_plots,
    ) {
        Ok(_) => eprintln!("wrote {}", report_dir.join("report.md").display()),
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(super::EXIT_FAILED);
        }
    }
    Ok(worst)
}
