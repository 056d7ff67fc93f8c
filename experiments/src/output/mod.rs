//! The result dataset on disk (CONTRACT.md "Output dataset"): the `runs`, `segments`,
//! `measurements` and `series` tables as Parquet files, written in batches by a
//! [`DatasetWriter`], each file atomically, and read back for tests, `--resume` and
//! `--retry-failed`.
//!
//! - `schema`: the Arrow schema of each table, built from the column
//!   definitions of [`analysis::schema`] (the one place a column is named, typed and documented)
//!   with the sweep's own columns;
//! - `batch`: rows → record batches, column by column in the definition's order;
//! - `atomic`: hidden temporary file → fsync → rename → fsync of the directory;
//! - `writer`: the batching [`DatasetWriter`];
//! - `reader`: table files, schemas, `(run_id, status)` pairs, whole `runs` rows, and the
//!   row-dropping rewrite of `--retry-failed`.

use std::io;
use std::path::{Path, PathBuf};

use arrow_schema::ArrowError;
use parquet::errors::ParquetError;

mod atomic;
mod batch;
mod reader;
mod schema;
mod writer;

pub use analysis::schema::Table;
pub use atomic::{sync_dir, write_atomic, write_bytes_atomic};
pub use batch::{
    events_batch, measurements_batch, runs_batch, segments_batch, series_batch, tracks_batch,
};
pub use reader::{
    file_fingerprint, file_schema, read_run_ids, read_run_ids_in, read_runs, read_table,
    table_files,
};
pub use schema::{SweptType, schema};
pub use writer::{DatasetWriter, FINGERPRINT_KEY, drop_rows, write_parquet, write_parquet_with};

/// Writing or reading a dataset failed. Every variant names the path.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// A file-system operation failed.
    #[error("cannot write {}: {source}{}", path.display(), disk_full_hint(source))]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// Encoding a Parquet file failed.
    #[error("cannot write Parquet file {}: {source}{}", path.display(), parquet_hint(source))]
    Parquet {
        /// The final file name.
        path: PathBuf,
        /// Why.
        source: ParquetError,
    },
    /// Building a record batch failed (a bug: rows and schema disagree).
    #[error("cannot build the {table} table for {}: {source}", path.display())]
    Arrow {
        /// The table's directory.
        path: PathBuf,
        /// Table name.
        table: &'static str,
        /// Why.
        source: ArrowError,
    },
    /// A row does not fit the dataset's schema.
    #[error("row of run {run_id} does not fit the dataset in {}: {message}", path.display())]
    Schema {
        /// The dataset directory.
        path: PathBuf,
        /// The run.
        run_id: String,
        /// What differs.
        message: String,
    },
    /// A file could not be read back.
    #[error("cannot read {}: {message}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
}

fn disk_full_hint(e: &io::Error) -> &'static str {
    if e.kind() == io::ErrorKind::StorageFull || e.raw_os_error() == Some(28) {
        " (the disk is full: free space, then re-run with --resume where available)"
    } else {
        ""
    }
}

/// The Parquet writer sometimes reports an I/O failure as text; recognise a full disk there too.
fn parquet_hint(e: &ParquetError) -> &'static str {
    let t = e.to_string();
    if t.contains("os error 28") || t.contains("No space left") {
        " (the disk is full: free space, then re-run with --resume where available)"
    } else {
        ""
    }
}

fn io_err(path: &Path) -> impl FnOnce(io::Error) -> OutputError + '_ {
    move |source| OutputError::Io {
        path: path.to_owned(),
        source,
    }
}
