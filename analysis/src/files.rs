//! Where a dataset's files are (CONTRACT.md "Output dataset"): the final Parquet files of a
//! table and the manifests in the order they are consulted. [`crate::load`] and
//! [`crate::integrity`] both list them, and the loader checks integrity first, so the listing
//! sits here, below both, rather than in either.

use std::path::{Path, PathBuf};

use crate::AnalysisError;
use crate::schema::Table;

/// The final (non-hidden) Parquet files of `DIR/<table>/`, sorted; empty when there are none.
pub fn table_files(dir: &Path, table: Table) -> Result<Vec<PathBuf>, AnalysisError> {
    let d = dir.join(table.dir_name());
    let entries = match std::fs::read_dir(&d) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(source) => return Err(AnalysisError::Io { path: d, source }),
    };
    let mut files: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            let n = p
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            !n.starts_with('.') && n.ends_with(".parquet")
        })
        .collect();
    files.sort();
    Ok(files)
}

/// DIR's manifests in the order they are consulted: `manifest.json`, then every shard's
/// `manifest-K-of-N.json` by name.
pub(crate) fn manifest_paths(dir: &Path) -> Vec<PathBuf> {
    let mut manifests = vec![dir.join("manifest.json")];
    if let Ok(entries) = std::fs::read_dir(dir) {
        let mut shard: Vec<PathBuf> = entries
            .flatten()
            .map(|e| e.path())
            .filter(|p| {
                p.file_name()
                    .map(|n| n.to_string_lossy())
                    .is_some_and(|n| n.starts_with("manifest-") && n.ends_with(".json"))
            })
            .collect();
        shard.sort();
        manifests.extend(shard);
    }
    manifests
}
