//! Files that cannot be trusted are moved aside, not fatal (CONTRACT.md "Output dataset",
//! "Integrity"): before `--resume` plans its runs and before `--finalize` counts them, every file
//! under a final name is checked ([`analysis::integrity::survey`]: readable, of this sweep's
//! fingerprint, rows of this plan, not a torn batch); an offender is moved with the sibling files
//! of its batch in the other tables to `DIR/_quarantine/<table>/`, beside a note of why
//! (`DIR/_quarantine/<batch>.txt`), and its runs are planned again. Quarantined bytes are never
//! deleted. `--finalize` also keeps one copy of each duplicated run, after checking that the
//! copies agree bit for bit.

use std::collections::HashSet;
use std::fs;
use std::path::{Path, PathBuf};
use std::time::SystemTime;

use analysis::integrity::{self, Expect, Offender, Survey};

use super::dir::DirError;
use super::lock;
use crate::manifest::{host_name, rfc3339_utc};
use crate::output::{self, OutputError, Table};

/// The quarantine directory of a dataset.
pub const QUARANTINE: &str = "_quarantine";

/// What the check of DIR did.
#[derive(Debug, Default)]
pub struct Checked {
    /// Batches moved to `_quarantine/`.
    pub quarantined: Vec<Offender>,
    /// The survey of the files left.
    pub survey: Survey,
}

impl Checked {
    /// One line per quarantined batch, for the summary.
    pub fn lines(&self, dir: &Path) -> Vec<String> {
        self.quarantined
            .iter()
            .map(|o| {
                format!(
                    "quarantined batch {} ({} file(s)) to {}: {}; its runs are planned again",
                    o.name,
                    o.files.len(),
                    dir.join(QUARANTINE).display(),
                    o.why
                )
            })
            .collect()
    }
}

fn read_err(dir: &Path) -> impl Fn(analysis::AnalysisError) -> DirError + '_ {
    move |e| {
        DirError::Output(OutputError::Read {
            path: dir.to_owned(),
            message: e.to_string(),
        })
    }
}

/// Checks every file of DIR and moves offenders to `_quarantine/`. `ended(name)` tells whether
/// the writer of a batch file is known to be dead (only then is a lone companion torn rather
/// than in flight).
pub fn check(
    dir: &Path,
    fingerprint: &str,
    planned: &HashSet<String>,
    ended: &dyn Fn(&str) -> bool,
) -> Result<Checked, DirError> {
    let expect = Expect {
        fingerprint: Some(fingerprint),
        planned: Some(planned),
        ended,
        tables: &Table::ALL,
    };
    let survey = integrity::survey(dir, &expect).map_err(read_err(dir))?;
    if survey.offenders.is_empty() {
        return Ok(Checked {
            quarantined: Vec::new(),
            survey,
        });
    }
    let _rewrite = lock::rewrite(dir)?;
    for o in &survey.offenders {
        move_batch(dir, o)?;
    }
    // The survey of what is left (the offenders' files are gone from the table directories).
    let after = integrity::survey(dir, &expect).map_err(read_err(dir))?;
    Ok(Checked {
        quarantined: survey.offenders,
        survey: after,
    })
}

/// A name in `dir` not yet taken: `name`, else `name.1`, `name.2`, …
fn free_name(dir: &Path, name: &str) -> PathBuf {
    let p = dir.join(name);
    if !p.exists() {
        return p;
    }
    (1..)
        .map(|i| dir.join(format!("{name}.{i}")))
        .find(|p| !p.exists())
        .unwrap_or(p)
}

/// The note first, then the `runs` file, then its companions: a kill part-way leaves the note,
/// and a companion left behind is a torn batch the next check moves.
fn move_batch(dir: &Path, o: &Offender) -> Result<(), DirError> {
    let q = dir.join(QUARANTINE);
    let io = |p: &Path| {
        let p = p.to_owned();
        move |source| DirError::Output(OutputError::Io { path: p, source })
    };
    fs::create_dir_all(&q).map_err(io(&q))?;
    let note = format!(
        "batch: {}\nwhy: {}\nfiles: {}\nmoved: {} by pid {} on {}\nthe runs of these files \
         were planned again; nothing here is read by formation\n",
        o.name,
        o.why,
        o.files
            .iter()
            .map(|f| f.strip_prefix(dir).unwrap_or(f).display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
        rfc3339_utc(SystemTime::now()),
        std::process::id(),
        host_name()
    );
    let note_path = free_name(&q, &format!("{}.txt", o.name));
    output::write_bytes_atomic(&note_path, note.as_bytes())?;
    for f in &o.files {
        let table = f
            .parent()
            .and_then(|p| p.file_name())
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let tq = q.join(&table);
        fs::create_dir_all(&tq).map_err(io(&tq))?;
        let target = free_name(&tq, &o.name);
        match fs::rename(f, &target) {
            Ok(()) => {}
            // Moved by another process meanwhile.
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(io(f)(e)),
        }
    }
    output::sync_dir(dir)?;
    Ok(())
}

/// `--finalize`: keeps one copy of each duplicated run, dropping the rows of the extra copies
/// from the files holding them (companions first); the caller has checked that they agree.
pub fn drop_extra_copies(dir: &Path, survey: &Survey) -> Result<(), DirError> {
    if survey.drops.is_empty() {
        return Ok(());
    }
    let _rewrite = lock::rewrite(dir)?;
    let runs_dir = dir.join(Table::Runs.dir_name());
    let (runs, companions): (Vec<_>, Vec<_>) = survey
        .drops
        .iter()
        .partition(|(f, _)| f.starts_with(&runs_dir));
    for (f, ids) in companions.into_iter().chain(runs) {
        if f.is_file() {
            output::drop_rows(f, ids)?;
        }
    }
    Ok(())
}
