//! Executing a sweep's runs on a rayon pool (CONTRACT.md "Commands", "Output dataset"): workers
//! take runs in plan order, each run isolated (the runner turns panics and divergence into a
//! status), results stream to one writer thread that flushes a batch every K runs or T seconds,
//! rows sorted by plan position within a batch. Memory holds at most one batch, whatever the
//! sweep's size. A stop request (Ctrl-C, or a write error) stops scheduling; in-flight runs
//! finish and are written. Before a batch is started and before it is written, what DIR holds
//! is looked at again ([`Written`]), so a run another writer wrote meanwhile is skipped, never
//! written twice.

use std::cell::{Cell, RefCell};
use std::panic::PanicHookInfo;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::time::{Duration, Instant};

use crate::output::{DatasetWriter, OutputError};
use crate::record::{RunRecord, RunStatus};
use crate::runner::{RunOptions, run_scenario};

use super::plan::{SweepPlan, describe_cell};
use super::progress::Progress;
use super::recheck::Written;

/// How to execute.
#[derive(Clone, Debug)]
pub struct ExecParams {
    /// Parallel runs.
    pub jobs: usize,
    /// Flush at least every this many runs.
    pub batch_runs: usize,
    /// Flush at least every this many seconds.
    pub batch_seconds: f64,
    /// Write `series`.
    pub trace: bool,
}

/// The time spent looking at what DIR holds (the re-checks), for the performance budget.
#[derive(Debug, Default, Clone, Copy)]
pub struct RecheckCost {
    /// Looks taken.
    pub looks: u64,
    /// Seconds spent in them.
    pub seconds: f64,
}

/// What an execution did.
#[derive(Debug, Default)]
pub struct ExecResult {
    /// Runs executed and written.
    pub ran: u64,
    /// Of which `ok`.
    pub ok: u64,
    /// Of which `diverged`.
    pub diverged: u64,
    /// Of which `panicked`.
    pub panicked: u64,
    /// Stopped by the caller's stop flag (Ctrl-C) before every run was scheduled.
    pub interrupted: bool,
    /// The first write error; scheduling stopped at it.
    pub error: Option<OutputError>,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Runs not started, or not written, because another writer wrote them meanwhile.
    pub already_written: u64,
    /// What the re-checks cost.
    pub recheck: RecheckCost,
}

/// At most this many failed runs are described while the sweep runs; the rest are counted.
const MAX_NOTES: u64 = 10;

thread_local! {
    /// Set while a worker is inside a run, so the panic hook stays quiet for it.
    static IN_RUN: Cell<bool> = const { Cell::new(false) };
    /// Where the last panic inside a run happened, appended to its `error` text.
    static PANIC_AT: RefCell<Option<String>> = const { RefCell::new(None) };
}

type Hook = Box<dyn Fn(&PanicHookInfo<'_>) + Sync + Send + 'static>;

/// Installs a panic hook that is silent inside runs (a panic there is a result, carried in the
/// `error` column, not noise over the progress bar) and unchanged elsewhere; restores the
/// previous hook on drop.
struct QuietRunPanics(Option<Arc<Hook>>);

impl QuietRunPanics {
    fn install() -> Self {
        let prev: Arc<Hook> = Arc::new(std::panic::take_hook());
        let p = prev.clone();
        std::panic::set_hook(Box::new(move |info| {
            if IN_RUN.with(Cell::get) {
                let at = info
                    .location()
                    .map(|l| format!("{}:{}", l.file(), l.line()));
                PANIC_AT.with(|c| *c.borrow_mut() = at);
            } else {
                p(info);
            }
        }));
        QuietRunPanics(Some(prev))
    }
}

impl Drop for QuietRunPanics {
    fn drop(&mut self) {
        if let Some(prev) = self.0.take() {
            let _ = std::panic::take_hook();
            std::panic::set_hook(Box::new(move |info| prev(info)));
        }
    }
}

/// Runs `todo` (indices into `plan.runs`) and writes them through `writer`. Never panics on a
/// run's behalf; returns when every scheduled run is written or `stop` was raised and the
/// in-flight runs are written.
pub fn execute(
    plan: &SweepPlan,
    todo: &[usize],
    writer: &mut DatasetWriter,
    cfg: &ExecParams,
    stop: &AtomicBool,
    progress: &mut Progress,
    written: &Written,
) -> ExecResult {
    let mut res = ExecResult::default();
    if todo.is_empty() {
        return res;
    }
    let jobs = cfg.jobs.clamp(1, todo.len());
    let pool = match rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .thread_name(|i| format!("formation-run-{i}"))
        .build()
    {
        Ok(p) => p,
        Err(e) => {
            res.error = Some(OutputError::Io {
                path: writer.dir().to_owned(),
                source: std::io::Error::other(format!("cannot start {jobs} worker threads: {e}")),
            });
            return res;
        }
    };
    let _hook = QuietRunPanics::install();
    // A write error also stops scheduling.
    let halt = AtomicBool::new(false);
    let next = AtomicUsize::new(0);
    // Room for a batch: workers keep running while the writer fsyncs a flush.
    let (tx, rx) = mpsc::sync_channel::<(usize, RunRecord)>(cfg.batch_runs.max(jobs * 2));
    let batch_time = Duration::from_secs_f64(cfg.batch_seconds);
    let halted = || stop.load(Ordering::SeqCst) || halt.load(Ordering::SeqCst);
    let skipped_by_workers = AtomicU64::new(0);
    let mut cost = RecheckCost::default();
    let look = |cost: &mut RecheckCost| {
        let t = Instant::now();
        written.refresh();
        cost.looks += 1;
        cost.seconds += t.elapsed().as_secs_f64();
    };
    look(&mut cost);

    std::thread::scope(|s| {
        let (next, halted) = (&next, &halted);
        let skipped = &skipped_by_workers;
        let pool = &pool;
        s.spawn(move || {
            pool.scope(|ps| {
                for _ in 0..jobs {
                    let tx = tx.clone();
                    ps.spawn(move |_| {
                        while !halted() {
                            let i = next.fetch_add(1, Ordering::SeqCst);
                            let Some(&ri) = todo.get(i) else { break };
                            if written.contains(&plan.runs[ri].run_id) {
                                skipped.fetch_add(1, Ordering::SeqCst);
                                continue;
                            }
                            let rec = run_one(plan, ri, cfg.trace);
                            if tx.send((ri, rec)).is_err() {
                                break;
                            }
                        }
                    });
                }
                // The original sender goes here, so the channel closes when the workers end.
                drop(tx);
            });
        });

        let mut pending: Vec<(usize, RunRecord)> = Vec::new();
        let mut since: Option<Instant> = None;
        let mut notes = 0u64;
        let flush = |pending: &mut Vec<(usize, RunRecord)>,
                     res: &mut ExecResult,
                     writer: &mut DatasetWriter| {
            if pending.is_empty() || res.error.is_some() {
                pending.clear();
                return;
            }
            // Before writing: what appeared meanwhile is not written again.
            look(&mut res.recheck);
            let before = pending.len();
            pending.retain(|(i, _)| !written.contains(&plan.runs[*i].run_id));
            res.already_written += (before - pending.len()) as u64;
            if pending.is_empty() {
                return;
            }
            // Plan order within a batch: file content does not depend on scheduling.
            pending.sort_by_key(|(i, _)| *i);
            let n = pending.len() as u64;
            let count = |st| {
                pending
                    .iter()
                    .filter(|(_, r)| r.run.as_ref().map(|r| r.status) == Some(st))
                    .count() as u64
            };
            let tally = (
                count(RunStatus::Ok),
                count(RunStatus::Diverged),
                count(RunStatus::Panicked),
            );
            let pending_ids: Vec<usize> = pending.iter().map(|(i, _)| *i).collect();
            let mut result = Ok(Vec::new());
            for (_, rec) in pending.drain(..) {
                if let Err(e) = writer.push(rec) {
                    result = Err(e);
                    break;
                }
            }
            if result.is_ok() {
                result = writer.flush();
            }
            match result {
                Ok(files) => {
                    written.add_own(
                        &files,
                        pending_ids.iter().map(|i| plan.runs[*i].run_id.as_str()),
                    );
                    // Before the next batch: what the others wrote meanwhile is not started.
                    look(&mut res.recheck);
                    res.files.extend(files);
                    res.ran += n;
                    res.ok += tally.0;
                    res.diverged += tally.1;
                    res.panicked += tally.2;
                }
                Err(e) => {
                    res.error = Some(e);
                    halt.store(true, Ordering::SeqCst);
                }
            }
        };
        loop {
            let wait = match since {
                Some(t) => batch_time
                    .saturating_sub(t.elapsed())
                    .min(Duration::from_millis(250)),
                None => Duration::from_millis(250),
            };
            match rx.recv_timeout(wait) {
                Ok((ri, rec)) => {
                    let status = rec.run.as_ref().map_or(RunStatus::Panicked, |r| r.status);
                    progress.run_done(status == RunStatus::Ok);
                    if status != RunStatus::Ok {
                        notes += 1;
                        if notes <= MAX_NOTES {
                            let r = &plan.runs[ri];
                            let err = rec
                                .run
                                .as_ref()
                                .and_then(|r| r.error.clone())
                                .unwrap_or_default();
                            progress.note(&format!(
                                "{}: run {} ({}, seed {}): {err}",
                                status.as_str(),
                                r.run_id,
                                describe_cell(&plan.cells[r.cell]),
                                r.seed
                            ));
                        } else if notes == MAX_NOTES + 1 {
                            progress.note("further failed runs are not shown (see the `status` and `error` columns)");
                        }
                    }
                    pending.push((ri, rec));
                    since.get_or_insert_with(Instant::now);
                    if pending.len() >= cfg.batch_runs {
                        flush(&mut pending, &mut res, writer);
                        since = None;
                    }
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
            if since.is_some_and(|t| t.elapsed() >= batch_time) {
                flush(&mut pending, &mut res, writer);
                since = None;
            }
        }
        // Only what reached the disk is counted; the rest is re-run by --resume.
        flush(&mut pending, &mut res, writer);
    });
    res.interrupted = stop.load(Ordering::SeqCst) && next.load(Ordering::SeqCst) < todo.len();
    res.already_written += skipped_by_workers.load(Ordering::SeqCst);
    res.recheck.looks += cost.looks;
    res.recheck.seconds += cost.seconds;
    res
}

/// One run of the plan, labelled and with the cell's swept values.
fn run_one(plan: &SweepPlan, ri: usize, trace: bool) -> RunRecord {
    let r = &plan.runs[ri];
    let cell = &plan.cells[r.cell];
    let opts = RunOptions {
        trace,
        sweep_name: plan.name.clone(),
        config_toml: cell.config_toml.clone(),
        run_id: r.run_id.clone(),
    };
    IN_RUN.with(|c| c.set(true));
    PANIC_AT.with(|c| *c.borrow_mut() = None);
    let mut rec = run_scenario(&cell.cfg, r.seed, &opts);
    IN_RUN.with(|c| c.set(false));
    let at = PANIC_AT.with(|c| c.borrow_mut().take());
    if let Some(row) = rec.run.as_mut() {
        row.swept = cell.swept.clone();
        if row.status == RunStatus::Panicked
            && let (Some(at), Some(e)) = (at, row.error.as_mut())
        {
            e.push_str(&format!(" (at {at})"));
        }
    }
    rec
}
