//! What is already written, kept current while a sweep runs (CONTRACT.md "Output dataset"):
//! before each batch is started and before it is written, the `runs` files that appeared since
//! the last look are read (their `run_id` column only), so a run another writer has written
//! meanwhile is neither started nor written a second time. This is what keeps one row per run
//! where the DIR locks ([`super::lock`]) do not hold, e.g. on a network file system without
//! working locks.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::RwLock;

use crate::output::{self, Table};

/// The run ids written in DIR, as far as this process has looked.
#[derive(Debug)]
pub struct Written {
    dir: PathBuf,
    files: RwLock<HashSet<PathBuf>>,
    ids: RwLock<HashSet<String>>,
}

impl Written {
    /// Starts from what a scan found: `files` already read, `ids` their runs (minus those about
    /// to be re-run).
    pub fn new(dir: &Path, files: impl IntoIterator<Item = PathBuf>, ids: HashSet<String>) -> Self {
        Self {
            dir: dir.to_owned(),
            files: RwLock::new(files.into_iter().collect()),
            ids: RwLock::new(ids),
        }
    }

    /// Whether `run_id` has a row in DIR.
    pub fn contains(&self, run_id: &str) -> bool {
        self.ids.read().is_ok_and(|s| s.contains(run_id))
    }

    /// Records files this process wrote itself, with their runs.
    pub fn add_own<'a>(&self, files: &[PathBuf], ids: impl IntoIterator<Item = &'a str>) {
        if let Ok(mut f) = self.files.write() {
            f.extend(files.iter().cloned());
        }
        if let Ok(mut s) = self.ids.write() {
            s.extend(ids.into_iter().map(str::to_string));
        }
    }

    /// Reads the `runs` files that appeared since the last look. A file that does not read is
    /// left for the next `--resume` to judge (and quarantine); returns how many files were read.
    pub fn refresh(&self) -> usize {
        let Ok(all) = output::table_files(&self.dir, Table::Runs) else {
            return 0;
        };
        let new: Vec<PathBuf> = match self.files.read() {
            Ok(seen) => all.into_iter().filter(|f| !seen.contains(f)).collect(),
            Err(_) => return 0,
        };
        let mut read = 0;
        for f in new {
            let Ok(rows) = output::read_run_ids_in(&f) else {
                continue;
            };
            read += 1;
            if let Ok(mut s) = self.ids.write() {
                s.extend(rows.into_iter().map(|(id, _)| id));
            }
            if let Ok(mut seen) = self.files.write() {
                seen.insert(f);
            }
        }
        read
    }
}
