//! `formation sweep SWEEP.toml [--out DIR] [--jobs N] [--shard K/N|auto [--shards N]] [--resume]
//! [--retry-failed] [--force] [--dry-run] [--finalize] [--quiet] [--set KEY=VALUE]...`
//! (CONTRACT.md "Commands"): flags → a validated plan and shard → the DIR checked → the runs
//! executed → the shard's manifest, and for an unsharded sweep (or `--finalize`) the merged
//! manifest and `_SUCCESS`.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Instant, SystemTime};

use clap::Args;

use super::{CliError, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK};
use crate::manifest::{AxisInfo, PlanInfo, Provenance, SweepCounts, SweepManifest, rfc3339_utc};
use crate::output::{DatasetWriter, SweptType};
use crate::record::SweptValue;
use crate::sweep::dataset;
use crate::sweep::exec::{self, ExecParams};
use crate::sweep::lock::{self, Role};
use crate::sweep::plan::{SweepPlan, describe_cell};
use crate::sweep::progress::{Progress, format_duration};
use crate::sweep::quarantine;
use crate::sweep::recheck::Written;
use crate::sweep::{DirError, Shard};

/// Arguments of `formation sweep`.
#[derive(Debug, Args)]
pub struct SweepArgs {
    /// Sweep file (TOML).
    pub sweep: PathBuf,
    /// Output directory [default: results/<sweep name>].
    // The text above is also the `--help` line; its <…> placeholder is not HTML.
    #[allow(rustdoc::invalid_html_tags)]
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Parallel runs [default: all cores, or SLURM_CPUS_PER_TASK].
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Run only shard K of N (`K/N`, 1-based), or `auto` from the scheduler's environment.
    #[arg(long, value_name = "K/N|auto")]
    pub shard: Option<String>,
    /// Shard count, with `--shard auto` under an indexed job (JOB_COMPLETION_INDEX).
    #[arg(long, value_name = "N")]
    pub shards: Option<u64>,
    /// Skip runs already complete in --out.
    #[arg(long)]
    pub resume: bool,
    /// Re-run runs that ended `status != "ok"` (implies --resume).
    #[arg(long)]
    pub retry_failed: bool,
    /// Write into a non-empty --out (replaces its dataset; with --resume: resume even if
    /// another engine version wrote it).
    #[arg(long)]
    pub force: bool,
    /// Print the plan and write nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// Check that every planned run (all shards) has a row in --out, merge the shards'
    /// manifests into manifest.json and write _SUCCESS; runs nothing.
    #[arg(long)]
    pub finalize: bool,
    /// No progress bar and no summary.
    #[arg(long)]
    pub quiet: bool,
    /// Override a scenario key for every run (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Flush results at least every this many runs.
    #[arg(long, default_value_t = 64)]
    pub batch_runs: usize,
    /// Flush results at least every this many seconds.
    #[arg(long, default_value_t = 5.0)]
    pub batch_seconds: f64,
}

/// Set by the first Ctrl-C: stop scheduling.
static STOP: AtomicBool = AtomicBool::new(false);
/// Ctrl-C presses so far.
static PRESSES: AtomicUsize = AtomicUsize::new(0);

/// Runs `formation sweep`.
pub fn run(a: SweepArgs) -> Result<u8, CliError> {
    let started = SystemTime::now();
    let clock = Instant::now();
    // Flags first, then the file, so a typo in a flag is not hidden behind a long validation.
    let shard = resolve_shard(a.shard.as_deref(), a.shards, |k| std::env::var(k).ok())
        .map_err(CliError::Usage)?;
    let jobs = resolve_jobs(a.jobs, |k| std::env::var(k).ok()).map_err(CliError::Usage)?;
    if a.batch_runs == 0 {
        return Err(CliError::Usage("--batch-runs must be ≥ 1".into()));
    }
    if !(a.batch_seconds.is_finite() && a.batch_seconds > 0.0) {
        return Err(CliError::Usage(format!(
            "--batch-seconds must be > 0, found {}",
            a.batch_seconds
        )));
    }
    if a.finalize && a.dry_run {
        return Err(CliError::Usage(
            "--finalize and --dry-run do not go together".into(),
        ));
    }
    let resume = a.resume || a.retry_failed;

    let plan = SweepPlan::load(&a.sweep, &a.sets)?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results").join(&plan.name));
    let mine = plan.shard_runs(shard.k, shard.n);
    let base = manifest_of(&plan, shard, jobs, started);

    if a.finalize {
        return finalize(&plan, &out, base, &a);
    }
    if a.dry_run {
        return dry_run(&plan, &out, shard, &mine, a.retry_failed);
    }

    let checks = Instant::now();
    let resume_cmd = command(&a, &out, " --resume", true);
    let lock = dataset::prepare_dir(
        &out,
        &plan.fingerprint(),
        &plan.swept_columns(),
        shard,
        resume,
        a.force,
        &resume_cmd,
    )
    .map_err(dir_err)?;
    if lock.unsupported {
        eprintln!(
            "warning: {} does not support file locks (a network file system?): another writer \
             of this shard would not be refused; the re-checks before every batch still keep \
             one row per run",
            out.display()
        );
    }
    // Without working locks another writer of this shard may be alive: only day-old
    // temporaries are surely dead.
    dataset::clean_temporaries(&out, shard, !lock.unsupported).map_err(dir_err)?;

    // What DIR already holds, once the files that cannot be trusted are out of the way.
    // Without working locks (or with copies to deduplicate) the final check is not redundant.
    let mut check_at_end = lock.unsupported;
    let existing = if resume {
        let planned: HashSet<String> = plan.runs.iter().map(|r| r.run_id.clone()).collect();
        // A lone companion is torn only if its writer is dead: ours (we hold our shard's lock),
        // or any when unsharded (we hold DIR alone); without working locks, none is known dead.
        let ended = |name: &str| {
            !lock.unsupported && (shard.n == 1 || dataset::file_shard(name) == Some(shard))
        };
        let checked =
            quarantine::check(&out, &plan.fingerprint(), &planned, &ended).map_err(dir_err)?;
        if !a.quiet {
            for l in checked.lines(&out) {
                eprintln!("{l}");
            }
        }
        check_at_end |= checked.survey.duplicated_runs > 0;
        dataset::scan(&out).map_err(dir_err)?
    } else {
        dataset::Existing::default()
    };
    let mut todo = Vec::with_capacity(mine.len());
    let mut kept = SweepCounts::default();
    let mut retry: HashSet<String> = HashSet::new();
    let mut retry_files: Vec<PathBuf> = Vec::new();
    for &i in &mine {
        let id = &plan.runs[i].run_id;
        match existing.rows.get(id) {
            None => todo.push(i),
            Some((status, file)) if *status != "ok" && a.retry_failed => {
                todo.push(i);
                retry.insert(id.clone());
                let file = &existing.files[*file as usize];
                if !retry_files.contains(file) {
                    retry_files.push(file.clone());
                }
            }
            Some((status, _)) => {
                kept.skipped += 1;
                match *status {
                    "ok" => kept.ok += 1,
                    "diverged" => kept.diverged += 1,
                    _ => kept.panicked += 1,
                }
            }
        }
    }
    // Failed rows go before they are re-run: a kill in between leaves them missing, not doubled.
    dataset::drop_runs(&out, &retry, &retry_files).map_err(dir_err)?;

    let _ = ctrlc::set_handler(|| {
        if PRESSES.fetch_add(1, Ordering::SeqCst) == 0 {
            STOP.store(true, Ordering::SeqCst);
            eprintln!(
                "\ninterrupted: finishing the runs in flight and writing them (Ctrl-C again to \
                 abort at once)"
            );
        } else {
            // Files under final names are complete (atomic rename); the rest is resumable.
            eprintln!("\naborted");
            std::process::exit(i32::from(EXIT_INTERRUPTED));
        }
    });

    let manifest_name = shard.manifest_name();
    let mut manifest = base.clone();
    manifest.counts = SweepCounts {
        planned: mine.len() as u64,
        written: kept.skipped,
        ..kept.clone()
    };
    manifest.write(&out, &manifest_name)?;

    let written_ids: HashSet<String> = existing
        .rows
        .keys()
        .filter(|id| !retry.contains(*id))
        .cloned()
        .collect();
    let written = Written::new(&out, existing.files.iter().cloned(), written_ids);
    let checks_s = checks.elapsed().as_secs_f64();

    let prefix = dataset::process_prefix(shard);
    let mut writer = DatasetWriter::create(&out, &prefix, plan.swept_columns())?
        .with_fingerprint(&plan.fingerprint());
    let mut progress = Progress::new(todo.len() as u64, kept.skipped, a.quiet);
    let res = exec::execute(
        &plan,
        &todo,
        &mut writer,
        &ExecParams {
            jobs,
            batch_runs: a.batch_runs,
            batch_seconds: a.batch_seconds,
            trace: plan.trace,
        },
        &STOP,
        &mut progress,
        &written,
    );
    progress.finish();
    drop(written);

    // Runs another writer wrote meanwhile are in DIR too (their statuses are counted by
    // --finalize, which reads them).
    let counts = SweepCounts {
        planned: mine.len() as u64,
        written: kept.skipped + res.ran + res.already_written,
        ok: kept.ok + res.ok,
        diverged: kept.diverged + res.diverged,
        panicked: kept.panicked + res.panicked,
        skipped: kept.skipped + res.already_written,
        ran: res.ran,
    };
    let state = if res.error.is_some() {
        "output-error"
    } else if res.interrupted {
        "interrupted"
    } else {
        "complete"
    };
    manifest.state = state.into();
    manifest.counts = counts.clone();
    manifest.finished_utc = Some(rfc3339_utc(SystemTime::now()));
    manifest.wall_time_s = Some(clock.elapsed().as_secs_f64());
    manifest.files = res
        .files
        .iter()
        .map(|f| f.strip_prefix(&out).unwrap_or(f).to_owned())
        .collect();
    let manifest_written = manifest.write(&out, &manifest_name);

    let wall = clock.elapsed().as_secs_f64();
    let failed = counts.diverged + counts.panicked;
    if !a.quiet {
        let shard_txt = if shard.n > 1 {
            format!(" (shard {}/{})", shard.k, shard.n)
        } else {
            String::new()
        };
        let fail_txt = if failed > 0 {
            format!(
                ", {failed} failed ({} diverged, {} panicked)",
                counts.diverged, counts.panicked
            )
        } else {
            String::new()
        };
        let others = if res.already_written > 0 {
            format!(
                ", {} skipped (written by another writer meanwhile)",
                res.already_written
            )
        } else {
            String::new()
        };
        let check_s = checks_s + res.recheck.seconds;
        eprintln!(
            "{state}: sweep `{}`{shard_txt}: {} of {} runs written ({} run now, {} already \
             done{others}), {} ok{fail_txt}; {} wall, {:.1} runs/s; locks and checks {:.3} s \
             ({} re-checks, {:.2} % of wall) -> {}",
            plan.name,
            counts.written,
            counts.planned,
            res.ran,
            kept.skipped,
            counts.ok,
            format_duration(wall),
            if wall > 0.0 {
                res.ran as f64 / wall
            } else {
                0.0
            },
            check_s,
            res.recheck.looks,
            100.0 * check_s / wall.max(1e-9),
            out.display()
        );
    }
    if let Some(e) = res.error {
        return Err(e.into());
    }
    manifest_written?;
    if res.interrupted {
        if !a.quiet {
            eprintln!(
                "resume with: formation sweep {} --out {} --resume{}",
                a.sweep.display(),
                out.display(),
                shard_flag(&a)
            );
        }
        return Ok(EXIT_INTERRUPTED);
    }
    if shard.n == 1 {
        let ids: Vec<&str> = plan.runs.iter().map(|r| r.run_id.as_str()).collect();
        let mut merged = manifest.clone();
        merged.files.clear();
        // Unsharded, we have held DIR alone since we checked it: every file since is ours.
        let fin =
            dataset::finalize(&out, &ids, merged, &resume_cmd, check_at_end).map_err(dir_err)?;
        drop(lock);
        if !a.quiet {
            report_checks(&fin, &out);
        }
        if !fin.success && !a.quiet {
            eprintln!(
                "warning: {} planned runs have no row in {} (e.g. {}); not writing _SUCCESS; \
                 run: {resume_cmd}",
                fin.n_missing,
                out.display(),
                fin.missing.join(", ")
            );
        }
    } else if !a.quiet {
        eprintln!(
            "when every shard is done: formation sweep {} --out {} --finalize",
            a.sweep.display(),
            out.display()
        );
    }
    Ok(if failed > 0 { EXIT_FAILED } else { EXIT_OK })
}

/// `formation sweep S --out D [--set ...] [shard flags]EXTRA`, the command a message names.
fn command(a: &SweepArgs, out: &Path, extra: &str, with_shard: bool) -> String {
    let mut c = format!(
        "formation sweep {} --out {}",
        a.sweep.display(),
        out.display()
    );
    for kv in &a.sets {
        c.push_str(&format!(" --set {kv}"));
    }
    if with_shard {
        c.push_str(&shard_flag(a));
    }
    c.push_str(extra);
    c
}

/// What the checks before finalizing did, on stderr.
fn report_checks(fin: &dataset::Finalized, out: &Path) {
    for l in &fin.quarantined {
        eprintln!("{l}");
    }
    if fin.deduplicated_runs > 0 {
        eprintln!(
            "{} runs had identical extra copies in {} (bit for bit but wall_time_s): kept one \
             of each, dropped {} rows",
            fin.deduplicated_runs,
            out.display(),
            fin.dropped
        );
    }
}

fn shard_flag(a: &SweepArgs) -> String {
    let mut s = String::new();
    if let Some(k) = &a.shard {
        s.push_str(&format!(" --shard {k}"));
    }
    if let Some(n) = a.shards {
        s.push_str(&format!(" --shards {n}"));
    }
    s
}

fn dir_err(e: DirError) -> CliError {
    match e {
        DirError::Usage(m) => CliError::Usage(m),
        DirError::Output(o) => CliError::Output(o),
    }
}

/// `--finalize`: completeness over the whole plan, merged manifest, `_SUCCESS`.
fn finalize(
    plan: &SweepPlan,
    out: &Path,
    mut base: SweepManifest,
    a: &SweepArgs,
) -> Result<u8, CliError> {
    let quiet = a.quiet;
    if !out.is_dir() {
        return Err(CliError::Usage(format!(
            "--finalize: {} is not a directory (no sweep was written there)",
            out.display()
        )));
    }
    base.shard = None;
    base.finished_utc = None;
    let ids: Vec<&str> = plan.runs.iter().map(|r| r.run_id.as_str()).collect();
    let resume_cmd = command(a, out, " --resume", false);
    let finalize_cmd = command(a, out, " --finalize", false);
    let t = Instant::now();
    let _lock = lock::acquire(out, Role::Finalize, &finalize_cmd).map_err(dir_err)?;
    let fin = dataset::finalize(out, &ids, base, &resume_cmd, true).map_err(dir_err)?;
    let took = t.elapsed().as_secs_f64();
    if !quiet {
        report_checks(&fin, out);
    }
    let c = &fin.counts;
    let failed = c.diverged + c.panicked;
    if !quiet {
        eprintln!(
            "{}: sweep `{}`: {} of {} planned runs have a row ({} ok, {failed} failed){}{} -> {}",
            if fin.success {
                "finalized"
            } else {
                "incomplete"
            },
            plan.name,
            c.written,
            c.planned,
            c.ok,
            if fin.extra > 0 {
                format!("; {} rows not in this plan", fin.extra)
            } else {
                String::new()
            },
            if fin.success {
                "; _SUCCESS written"
            } else {
                ""
            },
            out.display()
        );
        eprintln!("checked every file and finalized in {took:.3} s");
    }
    if !fin.duplicates.is_empty() {
        eprintln!(
            "error: {} run ids have more than one row in one file of {} (e.g. {}); _SUCCESS \
             not written; move that file's batch to {}/ and run: {resume_cmd}",
            fin.duplicates.len(),
            out.display(),
            fin.duplicates[0],
            out.join(quarantine::QUARANTINE).display()
        );
        return Ok(EXIT_FAILED);
    }
    if !fin.success {
        eprintln!(
            "error: {} planned runs have no row (e.g. {}); re-run the missing shards with \
             --resume (or all of them at once: {resume_cmd}), then: {finalize_cmd}",
            fin.n_missing,
            fin.missing.join(", ")
        );
        return Ok(EXIT_FAILED);
    }
    Ok(if failed > 0 { EXIT_FAILED } else { EXIT_OK })
}

/// `--dry-run`: the plan, what DIR already holds, one line per run of this shard.
fn dry_run(
    plan: &SweepPlan,
    out: &Path,
    shard: Shard,
    mine: &[usize],
    retry_failed: bool,
) -> Result<u8, CliError> {
    let existing: HashMap<String, String> = if out.is_dir() {
        dataset::scan(out)
            .map_err(dir_err)?
            .rows
            .into_iter()
            .map(|(k, (s, _))| (k, s.to_string()))
            .collect()
    } else {
        HashMap::new()
    };
    // A closed pipe (`| head`) ends the listing quietly.
    let _ = print_plan(plan, out, shard, mine, retry_failed, &existing);
    Ok(EXIT_OK)
}

fn print_plan(
    plan: &SweepPlan,
    out: &Path,
    shard: Shard,
    mine: &[usize],
    retry_failed: bool,
    existing: &HashMap<String, String>,
) -> std::io::Result<()> {
    use std::io::Write;
    let mut o = std::io::stdout().lock();
    writeln!(
        o,
        "sweep `{}`: scenario `{}` ({}), {} of {} cells × {} seeds = {} runs",
        plan.name,
        plan.cells.first().map_or("", |c| c.cfg.name.as_str()),
        plan.scenario_file.display(),
        format!("{:?}", plan.mode).to_lowercase(),
        plan.cells.len(),
        plan.seeds.len(),
        plan.runs.len()
    )?;
    for ax in &plan.axes {
        let vals: Vec<String> = ax.values.iter().map(|v| v.to_string()).collect();
        writeln!(o, "  axis {} = [{}]", ax.key, vals.join(", "))?;
    }
    let (mut ok, mut failed) = (0, 0);
    for &i in mine {
        match existing.get(&plan.runs[i].run_id).map(String::as_str) {
            Some("ok") => ok += 1,
            Some(_) => failed += 1,
            None => {}
        }
    }
    let to_run = mine.len() - ok - if retry_failed { 0 } else { failed };
    writeln!(
        o,
        "shard {}/{}: {} runs; in {}: {ok} done ok, {failed} failed; {to_run} to run{}",
        shard.k,
        shard.n,
        mine.len(),
        out.display(),
        if retry_failed {
            " (with --retry-failed)"
        } else {
            ""
        }
    )?;
    writeln!(o, "{:<16}  {:>6}  {:<8}  cell", "run_id", "seed", "state")?;
    for &i in mine {
        let r = &plan.runs[i];
        let state = match existing.get(&r.run_id).map(String::as_str) {
            Some("ok") => "done",
            Some(_) if retry_failed => "retry",
            Some(s) => s,
            None => "todo",
        };
        writeln!(
            o,
            "{:<16}  {:>6}  {:<8}  {}",
            r.run_id,
            r.seed,
            state,
            describe_cell(&plan.cells[r.cell])
        )?;
    }
    Ok(())
}

/// The manifest fields that describe the sweep itself.
fn manifest_of(plan: &SweepPlan, shard: Shard, jobs: usize, started: SystemTime) -> SweepManifest {
    let axes = plan
        .axes
        .iter()
        .enumerate()
        .map(|(ai, ax)| {
            let mut values: Vec<serde_json::Value> = Vec::new();
            for c in &plan.cells {
                let v = match &c.swept[ai].1 {
                    SweptValue::Int(x) => serde_json::json!(x),
                    SweptValue::Float(x) => serde_json::json!(x),
                    SweptValue::Bool(x) => serde_json::json!(x),
                    SweptValue::Str(x) => serde_json::json!(x),
                };
                if !values.contains(&v) {
                    values.push(v);
                }
            }
            AxisInfo {
                key: ax.key.clone(),
                ty: match ax.ty {
                    SweptType::Int => "int64",
                    SweptType::Float => "float64",
                    SweptType::Bool => "bool",
                    SweptType::Str => "utf8",
                }
                .into(),
                values,
            }
        })
        .collect();
    SweepManifest {
        kind: "sweep".into(),
        sweep: plan.name.clone(),
        description: plan.description.clone(),
        sweep_file: plan.sweep_file.clone(),
        scenario: plan
            .cells
            .first()
            .map(|c| c.cfg.name.clone())
            .unwrap_or_default(),
        scenario_file: plan.scenario_file.clone(),
        definition: serde_json::to_value(&plan.definition).unwrap_or_default(),
        mode: format!("{:?}", plan.mode).to_lowercase(),
        axes,
        overrides: plan.cli_sets.clone(),
        plan: PlanInfo {
            cells: plan.cells.len() as u64,
            seeds: plan.seeds.len() as u64,
            runs: plan.runs.len() as u64,
            fingerprint: plan.fingerprint(),
        },
        shard: shard.info(),
        state: "running".into(),
        command: std::env::args().collect(),
        jobs: Some(jobs),
        provenance: Provenance::collect(),
        started_utc: rfc3339_utc(started),
        finished_utc: None,
        wall_time_s: None,
        counts: SweepCounts::default(),
        files: Vec::new(),
        shards: Vec::new(),
    }
}

/// `--jobs`, else `SLURM_CPUS_PER_TASK`, else every core.
pub fn resolve_jobs(
    jobs: Option<usize>,
    env: impl Fn(&str) -> Option<String>,
) -> Result<usize, String> {
    match jobs {
        Some(0) => Err("--jobs must be ≥ 1".into()),
        Some(j) => Ok(j),
        None => match env("SLURM_CPUS_PER_TASK") {
            Some(v) => v
                .trim()
                .parse::<usize>()
                .ok()
                .filter(|&j| j >= 1)
                .ok_or_else(|| format!("SLURM_CPUS_PER_TASK={v} is not a count ≥ 1")),
            None => Ok(std::thread::available_parallelism().map_or(1, |n| n.get())),
        },
    }
}

/// `--shard K/N` or `--shard auto` (+ `--shards N`) → the shard, checked against the scheduler.
/// `auto`: a Slurm array task gives K = (SLURM_ARRAY_TASK_ID − SLURM_ARRAY_TASK_MIN) /
/// SLURM_ARRAY_TASK_STEP + 1 and N = SLURM_ARRAY_TASK_COUNT; an indexed job gives
/// K = JOB_COMPLETION_INDEX + 1 with N from `--shards`.
pub fn resolve_shard(
    shard: Option<&str>,
    shards: Option<u64>,
    env: impl Fn(&str) -> Option<String>,
) -> Result<Shard, String> {
    let num = |name: &str| -> Result<Option<u64>, String> {
        match env(name) {
            None => Ok(None),
            Some(v) => v
                .trim()
                .parse::<u64>()
                .map(Some)
                .map_err(|_| format!("{name}={v} is not a non-negative integer")),
        }
    };
    let agree = |n: u64, source: &str| match shards {
        Some(s) if s != n => Err(format!(
            "--shards {s} disagrees with {source}: the scheduler runs {n} shards"
        )),
        _ => Ok(()),
    };
    let Some(spec) = shard else {
        return match shards {
            Some(_) => Err("--shards needs --shard auto (or give --shard K/N)".into()),
            None => Ok(Shard::WHOLE),
        };
    };
    if spec == "auto" {
        if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let step = num("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
            let Some(n) = num("SLURM_ARRAY_TASK_COUNT")? else {
                return Err(
                    "--shard auto: SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not"
                        .into(),
                );
            };
            agree(n, &format!("SLURM_ARRAY_TASK_COUNT={n}"))?;
            if id < min || (id - min) % step != 0 || (id - min) / step >= n {
                return Err(format!(
                    "--shard auto: SLURM_ARRAY_TASK_ID={id} is not one of the {n} tasks from \
                     SLURM_ARRAY_TASK_MIN={min} in steps of {step}"
                ));
            }
            return Ok(Shard {
                k: (id - min) / step + 1,
                n,
            });
        }
        if let Some(idx) = num("JOB_COMPLETION_INDEX")? {
            let Some(n) = shards else {
                return Err(format!(
                    "--shard auto under an indexed job (JOB_COMPLETION_INDEX={idx}) needs \
                     --shards N, the job's completions"
                ));
            };
            if n == 0 || idx >= n {
                return Err(format!(
                    "--shards {n} disagrees with JOB_COMPLETION_INDEX={idx}: the index must be \
                     below the shard count"
                ));
            }
            return Ok(Shard { k: idx + 1, n });
        }
        return Err(
            "--shard auto needs SLURM_ARRAY_TASK_ID (a Slurm array task) or \
                    JOB_COMPLETION_INDEX (a Kubernetes Indexed Job) in the environment; \
                    otherwise give --shard K/N"
                .into(),
        );
    }
    let parsed = spec
        .split_once('/')
        .and_then(|(k, n)| Some((k.trim().parse::<u64>().ok()?, n.trim().parse::<u64>().ok()?)));
    match parsed {
        Some((k, n)) if k >= 1 && k <= n => {
            agree(n, &format!("--shard {spec}"))?;
            Ok(Shard { k, n })
        }
        _ => Err(format!(
            "--shard {spec}: expected K/N with 1 ≤ K ≤ N (e.g. 2/8), or auto"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| {
            vars.iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    }

    #[test]
    fn shards() {
        let none = env(&[]);
        assert_eq!(resolve_shard(None, None, &none).unwrap(), Shard::WHOLE);
        assert_eq!(
            resolve_shard(Some("2/3"), None, &none).unwrap(),
            Shard { k: 2, n: 3 }
        );
        assert!(resolve_shard(Some("0/3"), None, &none).is_err());
        assert!(resolve_shard(Some("4/3"), None, &none).is_err());
        assert!(resolve_shard(Some("2/3"), Some(4), &none).is_err());
        assert!(resolve_shard(Some("auto"), None, &none).is_err());
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "12"),
            ("SLURM_ARRAY_TASK_MIN", "10"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]);
        assert_eq!(
            resolve_shard(Some("auto"), None, &slurm).unwrap(),
            Shard { k: 3, n: 4 }
        );
        assert!(resolve_shard(Some("auto"), Some(5), &slurm).is_err());
        assert!(resolve_shard(Some("auto"), Some(4), &slurm).is_ok());
        let k8s = env(&[("JOB_COMPLETION_INDEX", "0")]);
        assert!(resolve_shard(Some("auto"), None, &k8s).is_err());
        assert_eq!(
            resolve_shard(Some("auto"), Some(2), &k8s).unwrap(),
            Shard { k: 1, n: 2 }
        );
        assert!(resolve_shard(None, Some(2), &none).is_err());
    }

    #[test]
    fn jobs() {
        assert!(resolve_jobs(Some(0), env(&[])).is_err());
        assert_eq!(
            resolve_jobs(None, env(&[("SLURM_CPUS_PER_TASK", "3")])).unwrap(),
            3
        );
        assert!(resolve_jobs(None, env(&[])).unwrap() >= 1);
    }
}
