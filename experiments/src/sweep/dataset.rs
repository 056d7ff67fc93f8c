//! A sweep's output directory (CONTRACT.md "Output dataset", "Commands"): whether a DIR may be
//! written (empty, `--resume`, `--force`, or shared with other shards of the same plan), what it
//! already holds (`--resume`), dropping failed rows before they are re-run (`--retry-failed`),
//! cleaning up temporary files of dead writers, and the finalize step that checks completeness,
//! merges the shards' manifests into `manifest.json` and writes `_SUCCESS`.
//!
//! File names: every process writes `<table>/s<K>of<N>-<unique>-<batch>.parquet`, where
//! `<unique>` differs per process, so shards and restarts never collide; `s<K>of<N>` tells which
//! shard wrote a file, so a shard can recognise (and `--force` can remove) its own files only.

use std::collections::hash_map::Entry;
use std::collections::{HashMap, HashSet};
use std::fs;
use std::io;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use super::dir::{DirError, Shard};
use super::lock::{self, DirLock, Role};
use super::quarantine::QUARANTINE;
use crate::manifest::{ShardSummary, SweepCounts, SweepManifest};
use crate::output::{self, OutputError, SweptType, Table};

/// The file prefix of this process: `s<K>of<N>-<8 hex digits>` from the pid and the clock, so
/// two processes (or a restart) sharing DIR never pick the same names.
pub fn process_prefix(shard: Shard) -> String {
    let nanos = SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let x = (u64::from(std::process::id()) << 32) ^ nanos;
    // SplitMix64 finaliser: spreads the bits so the prefixes of neighbouring pids differ.
    let mut z = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    format!("{}-{:08x}", shard.tag(), z as u32)
}

fn is_table_dir(name: &str) -> bool {
    Table::ALL.iter().any(|t| t.dir_name() == name)
}

/// The shard tag (`s<K>of<N>`) a data file name starts with.
pub(crate) fn file_shard(name: &str) -> Option<Shard> {
    let rest = name.strip_prefix('s')?;
    let (k, rest) = rest.split_once("of")?;
    let (n, _) = rest.split_once('-')?;
    Some(Shard {
        k: k.parse().ok()?,
        n: n.parse().ok()?,
    })
}

/// `manifest-<K>-of-<N>.json` → the shard.
fn manifest_shard(name: &str) -> Option<Shard> {
    let rest = name.strip_prefix("manifest-")?.strip_suffix(".json")?;
    let (k, n) = rest.split_once("-of-")?;
    Some(Shard {
        k: k.parse().ok()?,
        n: n.parse().ok()?,
    })
}

fn names(dir: &Path) -> io::Result<Vec<(String, PathBuf)>> {
    let mut v: Vec<(String, PathBuf)> = fs::read_dir(dir)?
        .flatten()
        .map(|e| (e.file_name().to_string_lossy().into_owned(), e.path()))
        .collect();
    v.sort();
    Ok(v)
}

fn io(path: &Path) -> impl FnOnce(io::Error) -> DirError + '_ {
    move |source| {
        DirError::Output(OutputError::Io {
            path: path.to_owned(),
            source,
        })
    }
}

/// Makes DIR usable for this sweep, or refuses with a usage error before anything is written.
///
/// - absent: created (a path that cannot be a directory is a usage error);
/// - empty, or `--resume`: used as is (`--resume` checks the engine version unless `force`, and
///   that the swept columns agree, so the dataset stays one table);
/// - `--force` without `--resume`: this shard's dataset files are removed first (all of them
///   when unsharded), other files are left alone;
/// - otherwise a shard may share DIR with *other* shards of the same plan; anything else is
///   refused.
///
/// The writer's locks ([`lock::acquire`]) are taken before DIR's contents are judged and held
/// by the returned guard for the writer's life; `resume_cmd` is the command a refusal names.
pub fn prepare_dir(
    dir: &Path,
    fingerprint: &str,
    swept: &[(String, SweptType)],
    shard: Shard,
    resume: bool,
    force: bool,
    resume_cmd: &str,
) -> Result<DirLock, DirError> {
    match fs::metadata(dir) {
        Ok(m) if m.is_dir() => {}
        Ok(_) => {
            return Err(DirError::Usage(format!(
                "--out {} exists and is not a directory (nothing was written)",
                dir.display()
            )));
        }
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            fs::create_dir_all(dir).map_err(|e| {
                DirError::Usage(format!(
                    "cannot create the output directory {}: {e} (nothing was written)",
                    dir.display()
                ))
            })?;
            return lock::acquire(dir, Role::Writer(shard), resume_cmd);
        }
        Err(e) => {
            return Err(DirError::Usage(format!(
                "cannot use {} as the output directory: {e} (nothing was written)",
                dir.display()
            )));
        }
    }
    probe_writable(dir)?;
    // The lock files and the scheduler's markers are not the dataset.
    let entries: Vec<(String, PathBuf)> = names(dir)
        .map_err(|e| {
            DirError::Usage(format!(
                "cannot read the output directory {}: {e}",
                dir.display()
            ))
        })?
        .into_iter()
        .filter(|(n, _)| !n.starts_with(".lock") && !n.starts_with(".finalize-submitted"))
        .collect();
    // A plain start into a DIR that is not ours is refused before anything (a lock file
    // included) is created there.
    if !entries.is_empty() && !resume && !force {
        if shard.n > 1 {
            shares_with_other_shards(dir, &entries, fingerprint, shard)?;
        } else {
            return Err(not_empty(dir, &entries[0].0));
        }
    }
    let guard = lock::acquire(dir, Role::Writer(shard), resume_cmd)?;
    if entries.is_empty() {
        // Nothing to check.
    } else if resume {
        check_resumable(dir, &entries, fingerprint, swept, force)?;
    } else if force {
        wipe(&entries, shard)?;
    }
    Ok(guard)
}

fn not_empty(dir: &Path, what: &str) -> DirError {
    DirError::Usage(format!(
        "output directory {} is not empty (it holds `{what}`); pass --resume to continue the \
         sweep in it, --force to replace its dataset, or choose another --out (nothing was \
         written)",
        dir.display()
    ))
}

/// A directory that exists but cannot be written (read-only mount, permissions) is found
/// before the first run, not at the first flush.
fn probe_writable(dir: &Path) -> Result<(), DirError> {
    let probe = dir.join(format!(".tmp-probe-{}", std::process::id()));
    match fs::write(&probe, b"") {
        Ok(()) => {
            let _ = fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => Err(DirError::Usage(format!(
            "cannot write in the output directory {}: {e} (nothing was written)",
            dir.display()
        ))),
    }
}

/// `--resume`: the engine version of every manifest in DIR must be ours (unless `force`), and
/// the swept columns of the existing `runs` files must be the plan's.
fn check_resumable(
    dir: &Path,
    entries: &[(String, PathBuf)],
    fingerprint: &str,
    swept: &[(String, SweptType)],
    force: bool,
) -> Result<(), DirError> {
    // A whole other sweep is refused; a stray file of one is quarantined later.
    for (name, path) in entries {
        if !(name.starts_with("manifest") && name.ends_with(".json")) {
            continue;
        }
        let other = fs::read_to_string(path)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| v["plan"]["fingerprint"].as_str().map(str::to_string))
            .filter(|f| f != fingerprint);
        if let Some(other) = other {
            return Err(DirError::Usage(format!(
                "{} belongs to another sweep (plan fingerprint {other}, this plan's is \
                 {fingerprint}: another sweep file, or other --set values); choose another \
                 --out (nothing was written)",
                path.display()
            )));
        }
    }
    if !force {
        for (name, path) in entries {
            if !(name.starts_with("manifest") && name.ends_with(".json")) {
                continue;
            }
            let Ok(text) = fs::read_to_string(path) else {
                continue;
            };
            let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
                continue;
            };
            if let Some(ev) = v["provenance"]["engine_version"].as_str()
                && ev != engine::ENGINE_VERSION
            {
                return Err(DirError::Usage(format!(
                    "{} was written by engine version {ev}, this is {}: resuming would mix \
                     results of two engines in one dataset; choose another --out, or pass \
                     --force to resume anyway (nothing was written)",
                    path.display(),
                    engine::ENGINE_VERSION
                )));
            }
        }
    }
    // The first file of this sweep (or of none recorded); foreign files are quarantined later.
    let first = output::table_files(dir, Table::Runs)?
        .into_iter()
        .find(|f| output::file_fingerprint(f).is_none_or(|fp| fp == fingerprint));
    if let Some(first) = first
        && let Ok(schema) = output::file_schema(&first)
    {
        let theirs: Vec<(String, String)> = schema
            .fields()
            .iter()
            .filter(|f| !analysis::schema::runs::is_fixed(f.name()))
            .map(|f| (f.name().clone(), f.data_type().to_string()))
            .collect();
        let ours: Vec<(String, String)> = swept
            .iter()
            .map(|(k, t)| (k.clone(), t.data_type().to_string()))
            .collect();
        if theirs != ours {
            let show = |v: &[(String, String)]| {
                v.iter()
                    .map(|(k, t)| format!("`{k}` ({t})"))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            return Err(DirError::Usage(format!(
                "{} holds a dataset swept over [{}], this sweep is over [{}]: the files would \
                 not read as one table; choose another --out (nothing was written)",
                dir.display(),
                show(&theirs),
                show(&ours)
            )));
        }
    }
    Ok(())
}

/// `--force`: removes this shard's dataset files (every dataset file when unsharded), the
/// merged manifest and `_SUCCESS`; leaves other files alone.
fn wipe(entries: &[(String, PathBuf)], shard: Shard) -> Result<(), DirError> {
    let mine = |name: &str| {
        let n = name.strip_prefix(".tmp-").unwrap_or(name);
        shard.n == 1 || file_shard(n) == Some(shard)
    };
    for (name, path) in entries {
        if is_table_dir(name) && path.is_dir() {
            for (f, p) in names(path).map_err(io(path))? {
                if mine(&f) && p.is_file() {
                    fs::remove_file(&p).map_err(io(&p))?;
                }
            }
        } else if path.is_file() {
            let own_manifest = name == "manifest.json"
                || (name.starts_with("manifest-")
                    && name.ends_with(".json")
                    && (shard.n == 1 || manifest_shard(name) == Some(shard)));
            if own_manifest || name == "_SUCCESS" {
                fs::remove_file(path).map_err(io(path))?;
            }
        }
    }
    Ok(())
}

/// Shards of one sweep share DIR: allowed are the table directories holding *other* shards'
/// files (same shard count), other shards' manifests of the same plan, and hidden files.
fn shares_with_other_shards(
    dir: &Path,
    entries: &[(String, PathBuf)],
    fingerprint: &str,
    shard: Shard,
) -> Result<(), DirError> {
    let other = |s: Option<Shard>| s.is_some_and(|s| s.n == shard.n && s.k != shard.k);
    for (name, path) in entries {
        if name.starts_with('.') || name == QUARANTINE {
            continue;
        }
        if is_table_dir(name) && path.is_dir() {
            for (f, _) in names(path).map_err(io(path))? {
                if !f.starts_with('.') && !other(file_shard(&f)) {
                    return Err(shared_refused(dir, &format!("{name}/{f}"), shard));
                }
            }
            continue;
        }
        if other(manifest_shard(name)) {
            let same_plan = fs::read_to_string(path)
                .ok()
                .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
                .is_some_and(|v| v["plan"]["fingerprint"].as_str() == Some(fingerprint));
            if same_plan {
                continue;
            }
            return Err(DirError::Usage(format!(
                "{} belongs to another sweep (its plan differs from this one's); choose \
                 another --out (nothing was written)",
                path.display()
            )));
        }
        return Err(shared_refused(dir, name, shard));
    }
    Ok(())
}

fn shared_refused(dir: &Path, what: &str, shard: Shard) -> DirError {
    DirError::Usage(format!(
        "output directory {} is not empty (it holds `{what}`, which is not another shard's of \
         this sweep); pass --resume to continue shard {}/{} in it, --force to replace this \
         shard's files, or choose another --out (nothing was written)",
        dir.display(),
        shard.k,
        shard.n
    ))
}

/// Removes temporary files of writers that can no longer be alive: this shard's earlier
/// incarnations (every one when unsharded: the DIR is ours alone) when `locked` (this process
/// holds its locks, so no other writer of them lives), and any older than a day. Never touches
/// another live shard's temporaries, which may be renamed any moment.
pub fn clean_temporaries(dir: &Path, shard: Shard, locked: bool) -> Result<usize, DirError> {
    let tag = format!(".tmp-{}-", shard.tag());
    let own_manifest = format!(".tmp-{}-", shard.manifest_name());
    let day = Duration::from_secs(86_400);
    let mut removed = 0;
    let mut dirs = vec![dir.to_owned()];
    dirs.extend(Table::ALL.iter().map(|t| dir.join(t.dir_name())));
    for d in dirs {
        let Ok(entries) = names(&d) else { continue };
        for (name, path) in entries {
            if !name.starts_with(".tmp-") || !path.is_file() {
                continue;
            }
            let old = fs::metadata(&path)
                .and_then(|m| m.modified())
                .ok()
                .and_then(|t| t.elapsed().ok())
                .is_some_and(|age| age > day);
            let ours = shard.n == 1 || name.starts_with(&tag) || name.starts_with(&own_manifest);
            if (locked && ours) || old {
                match fs::remove_file(&path) {
                    Ok(()) => removed += 1,
                    Err(e) if e.kind() == io::ErrorKind::NotFound => {}
                    Err(e) => return Err(io(&path)(e)),
                }
            }
        }
    }
    Ok(removed)
}

/// What DIR holds: one entry per `run_id` found in `runs/`. Compact (≈ 100 bytes a row), since
/// `--resume` and finalize hold every id of a sweep.
#[derive(Debug, Default)]
pub struct Existing {
    /// `run_id` → (status, index into [`files`](Self::files) of the `runs` file holding it).
    pub rows: HashMap<String, (&'static str, u32)>,
    /// Ids found in more than one row.
    pub duplicates: Vec<String>,
    /// The `runs` files read.
    pub files: Vec<PathBuf>,
}

fn status_str(s: &str) -> &'static str {
    match s {
        "ok" => "ok",
        "diverged" => "diverged",
        _ => "panicked",
    }
}

/// Reads the `run_id` and `status` of every row in DIR. Only complete files exist under final
/// names (atomic rename), so a file that does not read is reported, not skipped.
pub fn scan(dir: &Path) -> Result<Existing, DirError> {
    let mut ex = Existing::default();
    for f in output::table_files(dir, Table::Runs)? {
        let fi = ex.files.len() as u32;
        for (id, status) in output::read_run_ids_in(&f)? {
            match ex.rows.entry(id) {
                Entry::Occupied(e) => ex.duplicates.push(e.key().clone()),
                Entry::Vacant(e) => {
                    e.insert((status_str(&status), fi));
                }
            }
        }
        ex.files.push(f);
    }
    Ok(ex)
}

/// `--retry-failed`: removes the rows of `ids` from every file that holds them, in every table,
/// *before* they are re-run, so a kill in between leaves them missing (and re-run by the next
/// `--resume`), never duplicated. Companion files (segments, series, …) share the `runs` file's
/// name and are rewritten first. Rewrites hold the rewrite lock ([`lock::rewrite`]), so shards
/// retrying at the same time never lose each other's edits to a shared file.
pub fn drop_runs(
    dir: &Path,
    ids: &HashSet<String>,
    runs_files: &[PathBuf],
) -> Result<usize, DirError> {
    if ids.is_empty() {
        return Ok(0);
    }
    let _lock = lock::rewrite(dir)?;
    let mut dropped = 0;
    for f in runs_files {
        let Some(name) = f.file_name() else { continue };
        for t in [Table::Segments, Table::Measurements, Table::Series] {
            let companion = dir.join(t.dir_name()).join(name);
            if companion.is_file() {
                output::drop_rows(&companion, ids)?;
            }
        }
        if f.is_file() {
            dropped += output::drop_rows(f, ids)?;
        }
    }
    Ok(dropped)
}

/// The outcome of [`finalize`].
#[derive(Debug, Default)]
pub struct Finalized {
    /// Counts over the whole plan.
    pub counts: SweepCounts,
    /// Planned runs without a row (the first few, for the message).
    pub missing: Vec<String>,
    /// How many planned runs have no row.
    pub n_missing: usize,
    /// Ids with more than one row.
    pub duplicates: Vec<String>,
    /// Rows in DIR that are not in the plan.
    pub extra: usize,
    /// `_SUCCESS` was written.
    pub success: bool,
    /// One line per batch moved to `_quarantine/`.
    pub quarantined: Vec<String>,
    /// Runs that had identical extra copies, one kept.
    pub deduplicated_runs: usize,
    /// The extra rows dropped, per table (`3 runs, 12 segments`).
    pub dropped: String,
}

/// Checks DIR against the whole plan, merges the shard manifests into `manifest.json` (based on
/// `base`, this process's view of the sweep) and writes `_SUCCESS` when every planned run has
/// exactly one row. First moves the files that cannot be trusted to `_quarantine/` and keeps one
/// copy of each duplicated run (refusing, exit 2, when copies disagree: `fix` is the command
/// the refusal names). The caller holds DIR exclusively (no writer is alive). `check: false`
/// skips the file checks, for an unsharded writer that has held DIR alone since it checked it
/// (every file since is its own). Idempotent: running it twice gives the same dataset.
pub fn finalize(
    dir: &Path,
    planned_ids: &[&str],
    mut base: SweepManifest,
    fix: &str,
    check: bool,
) -> Result<Finalized, DirError> {
    let planned_set: HashSet<String> = planned_ids.iter().map(|s| s.to_string()).collect();
    let checked = if check {
        super::quarantine::check(dir, &base.plan.fingerprint, &planned_set, &|_| true)?
    } else {
        super::quarantine::Checked::default()
    };
    if let Some(d) = checked.survey.disagreements.first() {
        let more = checked.survey.disagreements.len() - 1;
        return Err(DirError::Usage(format!(
            "{d}{}; runs are deterministic, so this is a defect (of the simulator, or of files \
             copied in): report it; _SUCCESS not written. To go on, move one copy's batch \
             (every table's file of that name) to {}/ and run: {fix}",
            if more > 0 {
                format!(" ({more} more runs disagree)")
            } else {
                String::new()
            },
            dir.join(QUARANTINE).display()
        )));
    }
    super::quarantine::drop_extra_copies(dir, &checked.survey)?;
    let ex = scan(dir)?;
    let mut out = Finalized {
        duplicates: ex.duplicates.clone(),
        quarantined: checked.lines(dir),
        deduplicated_runs: checked.survey.duplicated_runs,
        dropped: checked.survey.dropped_text(),
        ..Default::default()
    };
    let planned: HashSet<&str> = planned_ids.iter().copied().collect();
    out.counts.planned = planned.len() as u64;
    for id in planned_ids {
        match ex.rows.get(*id) {
            Some((status, _)) => {
                out.counts.written += 1;
                match *status {
                    "ok" => out.counts.ok += 1,
                    "diverged" => out.counts.diverged += 1,
                    _ => out.counts.panicked += 1,
                }
            }
            None => {
                out.n_missing += 1;
                if out.missing.len() < 5 {
                    out.missing.push((*id).to_string());
                }
            }
        }
    }
    out.extra = ex
        .rows
        .keys()
        .filter(|k| !planned.contains(k.as_str()))
        .count();

    // The shards' own manifests.
    let mut shards = Vec::new();
    for (name, path) in names(dir).map_err(io(dir))? {
        if manifest_shard(&name).is_none() {
            continue;
        }
        let Ok(m) = SweepManifest::read(&path) else {
            continue;
        };
        if m.plan.fingerprint != base.plan.fingerprint {
            continue;
        }
        shards.push(ShardSummary {
            file: PathBuf::from(&name),
            shard: m.shard,
            state: m.state.clone(),
            host: m.provenance.host.clone(),
            engine_version: m.provenance.engine_version.clone(),
            git_revision: m.provenance.git_revision.clone(),
            started_utc: m.started_utc.clone(),
            finished_utc: m.finished_utc.clone(),
            counts: m.counts.clone(),
        });
    }
    // RFC 3339 UTC strings of one format sort as times.
    if let Some(first) = shards.iter().map(|s| s.started_utc.clone()).min() {
        base.started_utc = base.started_utc.min(first);
    }
    if let Some(last) = shards.iter().filter_map(|s| s.finished_utc.clone()).max() {
        base.finished_utc = Some(match base.finished_utc.take() {
            Some(f) => f.max(last),
            None => last,
        });
    }
    out.success = out.n_missing == 0 && out.duplicates.is_empty();
    base.shard = None;
    base.state = if out.success {
        "finalized"
    } else {
        "incomplete"
    }
    .into();
    base.counts = SweepCounts {
        skipped: base.counts.skipped,
        ran: base.counts.ran,
        ..out.counts.clone()
    };
    let mut files = Vec::new();
    for t in Table::ALL {
        for f in output::table_files(dir, t)? {
            files.push(f.strip_prefix(dir).unwrap_or(&f).to_owned());
        }
    }
    base.files = files;
    base.shards = shards;
    base.write(dir, "manifest.json")?;
    if out.success {
        output::write_bytes_atomic(&dir.join("_SUCCESS"), b"")?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse() {
        assert_eq!(
            file_shard("s2of3-0abc1234-000001.parquet"),
            Some(Shard { k: 2, n: 3 })
        );
        assert_eq!(file_shard("run-000000.parquet"), None);
        assert_eq!(
            manifest_shard("manifest-2-of-3.json"),
            Some(Shard { k: 2, n: 3 })
        );
        assert_eq!(manifest_shard("manifest.json"), None);
        let p = process_prefix(Shard { k: 1, n: 4 });
        assert!(
            p.starts_with("s1of4-") && p.len() == "s1of4-".len() + 8,
            "{p}"
        );
    }
}
