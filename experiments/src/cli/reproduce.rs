//! `formation reproduce [--quick] [--out DIR] [--jobs N]`: every thesis experiment this tool
//! reproduces, as bundled sweeps run one after the other into `DIR/<sweep name>/`, then one
//! report (`DIR/report/report.md`) that opens with the thesis comparison
//! ([`analysis::thesis`]: each claim beside our figure, with a verdict) and goes on with every
//! dataset's own tables and plots.
//!
//! The studies ([`STUDIES`]): Fig 7.20a/b (Scenario 1) and 7.20c (Scenario 2) with the thesis's
//! laws, the same two again with every beyond-the-thesis addition on (written from the bundled
//! sweeps and [`crate::departures::additions`], with [`BEYOND_SEEDS`]), one traced run per mode
//! of each for the Fig 7.19b/c trajectory plots, the traced §7.2.1–§7.2.3 camera and external
//! system experiments, Tables 7.1 (camera) and 7.2 (IR), and the §7.3 two-UAV set-ups as
//! reference points. `--quick` runs the same pipeline on a reduced plan ([`Study::quick`]:
//! fewer seeds and cells, every verdict row kept) — minutes, not the statistics; every sweep
//! definition that is not a bundled file as is gets written to `DIR/sweeps/`, so that what ran
//! is on disk.
//!
//! Each sweep runs with `--resume`, so an interrupted `reproduce` continues where it stopped.
//! The wall time of every study and of the whole is printed and written to the report.

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;

use super::study::{StudyArgs, sweeps_dir};
use super::{CliError, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK};
use analysis::report::Section;
use analysis::tables::Table;

/// Arguments of `formation reproduce`.
#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// Fewer seeds and cells: the pipeline in minutes, not the statistics.
    #[arg(long)]
    pub quick: bool,
    /// Where, how many at once, what to draw.
    #[command(flatten)]
    pub study: StudyArgs,
}

/// One study: a bundled sweep and how `--quick` reduces it.
#[derive(Clone, Copy, Debug)]
pub struct Study {
    /// Sweep file name in `sweeps/` (without `.toml`); for a "beyond the thesis" study, the
    /// name of the sweep written from `beyond_of`.
    pub sweep: &'static str,
    /// What it reproduces.
    pub what: &'static str,
    /// `--quick`: seeds, and axes replaced (dotted key, TOML array).
    pub quick: (u64, &'static [(&'static str, &'static str)]),
    /// A "beyond the thesis" study: the bundled sweep it is written from, with every addition
    /// of [`crate::departures::additions`] set and its seeds replaced by `seeds`.
    pub beyond_of: Option<&'static str>,
    /// The full plan's seeds when they differ from the sweep file's.
    pub seeds: Option<u64>,
}

/// Seeds of the full plan's "beyond the thesis" Fig 7.20 studies \[chosen: a third of the
/// thesis-law sweeps' per-cell seeds in Scenario 1 (enough for a paired t per cell), half in
/// Scenario 2, to keep the full `reproduce` within 10 minutes on two cores\].
pub const BEYOND_SEEDS: (u64, u64) = (4, 20);

/// The quick plan's Scenario 1 cells.
const S1_QUICK_AXES: &[(&str, &str)] = &[
    ("formation.n_uav", "[2, 4, 6]"),
    ("uncertainty.psi_b_deg", "[0.0, 10.0]"),
];

/// The studies, in run order. The quick plan keeps what the regression tests need to be
/// meaningful (both modes; ψ_b 0 and 10°; small, middle and the largest N; enough Scenario 2
/// seeds for the LF failures to show).
pub const STUDIES: &[Study] = &[
    Study {
        sweep: "fig7_20_scenario1",
        what: "Fig 7.20a/b: Scenario 1, M1 per N × ψ_b × mode",
        quick: (2, S1_QUICK_AXES),
        beyond_of: None,
        seeds: None,
    },
    Study {
        sweep: "fig7_20_scenario2",
        what: "Fig 7.20c and M2: Scenario 2, cluttered course",
        quick: (4, &[]),
        beyond_of: None,
        seeds: None,
    },
    Study {
        sweep: "fig7_20_scenario1_beyond",
        what: "Fig 7.20a/b beyond the thesis: Scenario 1 with every addition on",
        quick: (2, S1_QUICK_AXES),
        beyond_of: Some("fig7_20_scenario1"),
        seeds: Some(BEYOND_SEEDS.0),
    },
    Study {
        sweep: "fig7_20_scenario2_beyond",
        what: "Fig 7.20c beyond the thesis: Scenario 2 with every addition on",
        quick: (4, &[]),
        beyond_of: Some("fig7_20_scenario2"),
        seeds: Some(BEYOND_SEEDS.1),
    },
    Study {
        sweep: "fig7_19b_trajectories",
        what: "Fig 7.19b: Scenario 1 trajectories (one traced run per mode)",
        quick: (1, &[]),
        beyond_of: None,
        seeds: None,
    },
    Study {
        sweep: "fig7_19c_trajectories",
        what: "Fig 7.19c: Scenario 2 trajectories (one traced run per mode)",
        quick: (1, &[]),
        beyond_of: None,
        seeds: None,
    },
    Study {
        sweep: "s721_baseline_camera",
        what: "§7.2.1: baseline LF with the camera, leader to random points (traced)",
        quick: (3, &[]),
        beyond_of: None,
        seeds: None,
    },
    Study {
        sweep: "s722_fov_camera",
        what: "§7.2.2, Figs 7.15/7.16: aperture control with the camera (traced)",
        quick: (3, &[]),
        beyond_of: None,
        seeds: None,
    },
    Study {
        sweep: "s723_virtual_structure_ir",
        what: "§7.2.3: VS at 1.0 m/s vs LF at 0.5 m/s, external system, IR (traced)",
        quick: (2, &[]),
        beyond_of: None,
        seeds: None,
    },
    Study {
        sweep: "table7_1_camera",
        what: "Table 7.1, Figs 7.5/7.6: camera characterisation",
        quick: (1, &[]),
        beyond_of: None,
        seeds: None,
    },
    Study {
        sweep: "table7_2_ir",
        what: "Table 7.2: IR characterisation",
        quick: (1, &[]),
        beyond_of: None,
        seeds: None,
    },
    Study {
        sweep: "s73_reference_lf_camera",
        what: "§7.3.1 reference: 2-UAV LF with the camera (flights)",
        quick: (1, &[]),
        beyond_of: None,
        seeds: None,
    },
    Study {
        sweep: "s73_reference_vs_ir",
        what: "§7.3.3 reference: 2-UAV VS with IR (flights)",
        quick: (1, &[]),
        beyond_of: None,
        seeds: None,
    },
];

/// The sweep `study` runs, written under `dir` when it is not the bundled file as is: the
/// quick variant (seeds and axes replaced) and the "beyond the thesis" variant (named
/// `study.sweep`, every addition of [`crate::departures::additions`] set, seeds replaced), the
/// scenario path made absolute. `src` is the bundled sweep file it starts from. Returns its
/// path.
fn study_sweep(src: &Path, study: &Study, dir: &Path, quick: bool) -> Result<PathBuf, CliError> {
    let text = std::fs::read_to_string(src)
        .map_err(|e| CliError::Usage(format!("{}: {e}", src.display())))?;
    let mut t: toml::Table =
        toml::from_str(&text).map_err(|e| CliError::Usage(format!("{}: {e}", src.display())))?;
    let (quick_seeds, axes) = study.quick;
    let seeds = if quick {
        Some(quick_seeds)
    } else {
        study.seeds
    };
    if let Some(n) = seeds {
        t.insert("seeds".into(), toml::Value::Integer(n as i64));
    }
    super::study::absolute_scenario(&mut t, src);
    let table = |t: &mut toml::Table, name: &str| {
        if let toml::Value::Table(x) = t
            .entry(name)
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
        {
            std::mem::take(x)
        } else {
            toml::Table::new()
        }
    };
    let parse = |k: &str, v: &str| -> Result<toml::Value, CliError> {
        let parsed: toml::Table = toml::from_str(&format!("v = {v}"))
            .map_err(|e| CliError::Usage(format!("{k} = {v}: {e}")))?;
        Ok(parsed["v"].clone())
    };
    if quick && !axes.is_empty() {
        let mut ax = table(&mut t, "axes");
        for (k, v) in axes {
            ax.insert((*k).to_string(), parse(k, v)?);
        }
        t.insert("axes".into(), toml::Value::Table(ax));
    }
    let mut what = if quick {
        "seeds and axes replaced".to_string()
    } else {
        "seeds replaced".to_string()
    };
    if study.beyond_of.is_some() {
        t.insert("name".into(), toml::Value::String(study.sweep.into()));
        let mut set = table(&mut t, "set");
        for (k, v) in crate::departures::additions() {
            set.insert(k.to_string(), parse(k, v)?);
        }
        t.insert("set".into(), toml::Value::Table(set));
        what.push_str(", every beyond-the-thesis addition on (experiments::departures)");
    }
    std::fs::create_dir_all(dir).map_err(|e| CliError::Usage(format!("{}: {e}", dir.display())))?;
    let out = dir.join(format!("{}.toml", study.sweep));
    let body = format!(
        "# `formation reproduce{}`: {} written from {} ({what}).\n{}",
        if quick { " --quick" } else { "" },
        study.sweep,
        src.display(),
        toml::to_string(&t).map_err(|e| CliError::Usage(e.to_string()))?
    );
    std::fs::write(&out, body).map_err(|e| CliError::Usage(format!("{}: {e}", out.display())))?;
    Ok(out)
}

/// What one study took.
struct Timing {
    study: Study,
    dir: PathBuf,
    code: u8,
    wall_s: f64,
    runs: usize,
    sim_s: f64,
    run_wall_s: f64,
}

fn timing_section(t: &[Timing], total_s: f64, jobs: usize, quick: bool) -> Section {
    let mut table = Table::new(
        &[
            "study",
            "reproduces",
            "runs",
            "wall [s]",
            "simulated [s]",
            "CPU-side run time [s]",
            "exit",
        ],
        2,
    );
    for x in t {
        table.rows.push(vec![
            x.study.sweep.into(),
            x.study.what.into(),
            x.runs.to_string(),
            format!("{:.1}", x.wall_s),
            format!("{:.0}", x.sim_s),
            format!("{:.1}", x.run_wall_s),
            x.code.to_string(),
        ]);
    }
    let f720: f64 = t
        .iter()
        .filter(|x| x.study.sweep.starts_with("fig7_20"))
        .map(|x| x.wall_s)
        .sum();
    Section {
        title: "Reproduction wall time".into(),
        slug: "reproduce_timing".into(),
        table,
        notes: vec![format!(
            "{} plan, {jobs} parallel runs on {} logical cores; total {:.1} s, of which the Fig \
             7.20 sweeps {:.1} s (only runs not already in the output directory are timed).",
            if quick { "quick" } else { "full" },
            std::thread::available_parallelism().map_or(0, |n| n.get()),
            total_s,
            f720
        )],
    }
}

/// Runs `formation reproduce`.
pub fn run(a: ReproduceArgs) -> Result<u8, CliError> {
    let clock = Instant::now();
    let sweeps = sweeps_dir()?;
    let out = a.study.out_root("reproduce", a.quick);
    let jobs = a.study.jobs()?;
    // Validate every sweep before running any, so a broken definition costs nothing.
    let mut files = Vec::new();
    for s in STUDIES {
        let src = sweeps.join(format!("{}.toml", s.beyond_of.unwrap_or(s.sweep)));
        let file = if a.quick || s.beyond_of.is_some() || s.seeds.is_some() {
            study_sweep(&src, s, &out.join("sweeps"), a.quick)?
        } else {
            src
        };
        crate::sweep::plan::SweepPlan::load(&file, &[])?;
        files.push(file);
    }
    let mut timings = Vec::new();
    let mut worst = EXIT_OK;
    for (s, file) in STUDIES.iter().zip(files) {
        let dir = out.join(s.sweep);
        if !a.study.quiet {
            eprintln!("== {} — {}", s.sweep, s.what);
        }
        let t0 = Instant::now();
        let code = super::sweep::run(a.study.sweep(file, &dir, jobs))?;
        let wall_s = t0.elapsed().as_secs_f64();
        let (runs, sim_s, run_wall_s) = match analysis::load::load_runs(&dir) {
            Ok(r) => (
                r.rows.len(),
                r.rows.iter().map(|x| x.sim_time_s).sum(),
                r.rows.iter().map(|x| x.wall_time_s).sum(),
            ),
            Err(_) => (0, 0.0, 0.0),
        };
        if !a.study.quiet {
            eprintln!("   {runs} runs, {wall_s:.1} s wall");
        }
        timings.push(Timing {
            study: *s,
            dir,
            code,
            wall_s,
            runs,
            sim_s,
            run_wall_s,
        });
        if code == EXIT_INTERRUPTED {
            return Ok(EXIT_INTERRUPTED);
        }
        worst = worst.max(code);
    }
    let total_s = clock.elapsed().as_secs_f64();
    let dirs: Vec<PathBuf> = timings.iter().map(|t| t.dir.clone()).collect();
    let mut comparison =
        analysis::thesis::sections(&dirs).map_err(|e| CliError::Runner(e.to_string()))?;
    comparison.push(timing_section(&timings, total_s, jobs, a.quick));
    let mut reports = Vec::new();
    for d in &dirs {
        match analysis::report::build(d) {
            Ok(r) => reports.push(r),
            Err(e) => eprintln!("warning: no report for {}: {e}", d.display()),
        }
    }
    print!("{}", analysis::report::comparison_text(&comparison));
    let report_dir = out.join("report");
    match analysis::report::write_report(&reports, &comparison, &report_dir, !a.study.no_plots) {
        Ok(_) => eprintln!("wrote {}", report_dir.join("report.md").display()),
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(EXIT_FAILED);
        }
    }
    Ok(worst)
}
