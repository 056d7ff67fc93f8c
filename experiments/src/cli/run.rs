//! `formation run SCENARIO.toml [--seed N] [--set KEY=VALUE]... [--out DIR] [--trace] [--force]
//! [--quiet]`: one scenario, one seed → `DIR/runs/*.parquet` (+ `series` with `--trace`),
//! `DIR/manifest.json` and `DIR/_SUCCESS`.

use std::path::PathBuf;
use std::time::{Instant, SystemTime};

use clap::Args;

use super::{CliError, EXIT_FAILED, EXIT_OK, prepare_out_dir};
use crate::manifest::{Counts, Manifest, Provenance, rfc3339_utc};
use crate::output::{DatasetWriter, write_bytes_atomic};
use crate::record::RunStatus;
use crate::runner::{RunOptions, run_scenario};
use crate::{runid, scenario};

/// The M1 part of the summary line: the figures when the run sampled M1, else why it has none,
/// in words (the `runs` row keeps its NaN, CONTRACT.md "runs": a value that does not exist).
pub fn m1_summary(cfg: &engine::config::ScenarioConfig, row: &crate::record::RunRow) -> String {
    if row.m1_samples > 0 {
        format!("M1 max {:.3} m  mean {:.3} m", row.m1_max_m, row.m1_mean_m)
    } else if cfg.characterization.is_some() {
        "no M1 (a sensor characterisation run flies no formation)".into()
    } else {
        format!(
            "no M1 samples (M1 is sampled once every UAV is OPERATING{}; the run ended at {:.1} \
             s before that)",
            if cfg.metrics.settle_s > 0.0 {
                format!(" plus metrics.settle_s = {} s", cfg.metrics.settle_s)
            } else {
                String::new()
            },
            row.sim_time_s
        )
    }
}

/// Arguments of `formation run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Scenario file (TOML).
    pub scenario: PathBuf,
    /// Replicate seed: all randomness of the run derives from it.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Override a scenario key, e.g. `--set uncertainty.psi_b_deg=10` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Output directory [default: results/<scenario name>].
    // The text above is also the `--help` line; its <…> placeholder is not HTML.
    #[allow(rustdoc::invalid_html_tags)]
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write the decimated time series (`DIR/series/`).
    #[arg(long)]
    pub trace: bool,
    /// Replace the dataset in a non-empty --out.
    #[arg(long)]
    pub force: bool,
    /// Print nothing on success.
    #[arg(long)]
    pub quiet: bool,
}

/// Runs `formation run`.
pub fn run(a: RunArgs) -> Result<u8, CliError> {
    let started = SystemTime::now();
    let clock = Instant::now();
    let (cfg, _resolved) = scenario::load_scenario(&a.scenario, &a.sets)?;
    // Valid but likely not what the size suggests (the IR channel, the centre estimate): said
    // before the run, on stderr, so the run's outputs are untouched.
    for note in engine::sim::advisories(&cfg) {
        eprintln!("note: {note}");
    }
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results").join(&cfg.name));
    prepare_out_dir(&out, a.force)?;
    // Ctrl-C: stop at once with the contract's status. Files are renamed into place only when
    // complete, so whatever is already under a final name stays valid.
    let _ = ctrlc::set_handler(|| std::process::exit(i32::from(super::EXIT_INTERRUPTED)));

    let run_id = runid::run_id(&cfg, a.seed);
    let opts = RunOptions {
        trace: a.trace,
        sweep_name: String::new(),
        config_toml: scenario::resolved_toml(&cfg),
        run_id: run_id.clone(),
    };
    let record = run_scenario(&cfg, a.seed, &opts);
    let Some(row) = record.run.clone() else {
        return Err(CliError::Runner(format!(
            "the runner returned no row for run {run_id} (a bug; nothing was written)"
        )));
    };

    let mut writer = DatasetWriter::create(&out, "run", Vec::new())?;
    writer.push(record)?;
    let files = writer.finish()?;
    let status = row.status;
    let manifest = Manifest {
        kind: "run".into(),
        sweep: None,
        scenario: cfg.name.clone(),
        scenario_file: a.scenario.clone(),
        overrides: a.sets.clone(),
        seeds: vec![a.seed],
        command: std::env::args().collect(),
        provenance: Provenance::collect(),
        started_utc: rfc3339_utc(started),
        finished_utc: rfc3339_utc(SystemTime::now()),
        wall_time_s: clock.elapsed().as_secs_f64(),
        counts: Counts {
            planned: 1,
            written: 1,
            ok: u64::from(status == RunStatus::Ok),
            diverged: u64::from(status == RunStatus::Diverged),
            panicked: u64::from(status == RunStatus::Panicked),
        },
        files: files
            .iter()
            .map(|f| f.strip_prefix(&out).unwrap_or(f).to_owned())
            .collect(),
    };
    manifest.write(&out)?;
    // Every planned run has a row.
    write_bytes_atomic(&out.join("_SUCCESS"), b"")?;

    if !a.quiet {
        let rtf = if row.wall_time_s > 0.0 {
            format!("{:.0}x real time", row.sim_time_s / row.wall_time_s)
        } else {
            "-".into()
        };
        println!(
            "{status}  {name} seed {seed} (run {run_id})  {m1}  \
             sim {sim:.1} s  wall {wall:.2} s  {rtf}  -> {out}{err}",
            status = status.as_str(),
            name = cfg.name,
            seed = a.seed,
            m1 = m1_summary(&cfg, &row),
            sim = row.sim_time_s,
            wall = row.wall_time_s,
            out = out.display(),
            err = row
                .error
                .map(|e| format!("\n  error: {e}"))
                .unwrap_or_default(),
        );
    }
    Ok(if status == RunStatus::Ok {
        EXIT_OK
    } else {
        EXIT_FAILED
    })
}
