//! `analysis`: reads result datasets (the Parquet tables of CONTRACT.md "Output dataset"),
//! aggregates them per cell of a sweep, and renders tables, plots ([`plots`], PNG + SVG) and
//! reports. It reads the files only, never the `experiments` crate, so notebooks and this crate
//! read the same thing; the plots use the engine's own configuration types to read a run's
//! resolved scenario (`config_toml`: desired geometry, obstacles, goals), not its simulation.
//!
//! Data flows one way: [`schema`] names the columns; [`files`] lists a dataset's files; [`load`] (and [`plots::data`] for what only
//! the figures need) reads the tables into rows; [`aggregate`], [`camera_table`] and
//! [`ir_table`] turn rows into statistics, [`stats`] tests the differences between them,
//! [`measured`] keeps measured figures apart from modelled constants; [`report`], [`plots`],
//! [`thesis`] and [`scalability`] (the study beyond the thesis's six UAVs) present them.
//! No module imports one of a later stage.
#![warn(missing_docs)]

pub mod aggregate;
pub mod camera_table;
pub mod files;
pub mod integrity;
pub mod ir_table;
pub mod load;
pub mod measured;
pub mod plots;
pub mod report;
pub mod scalability;
pub mod schema;
pub mod stats;
pub mod tables;
pub mod thesis;

/// Reading a dataset or writing a report failed. Every variant names the path.
#[derive(Debug, thiserror::Error)]
pub enum AnalysisError {
    /// A file or directory could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The path.
        path: std::path::PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A Parquet file is not a readable table of the expected shape.
    #[error("{}: {message}", path.display())]
    Format {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A figure could not be drawn.
    #[error("{}: cannot draw: {message}", path.display())]
    Plot {
        /// The file being drawn.
        path: std::path::PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A run's `config_toml` is not a scenario this engine reads.
    #[error("run {run_id}: config_toml: {message}")]
    Config {
        /// The run.
        run_id: String,
        /// The parse error.
        message: String,
    },
    /// Two copies of one run differ: a determinism defect (CONTRACT.md "Integrity").
    #[error("{}: {message}; runs are deterministic, so this is a defect of the simulator or of \
             the files: report it, and move one copy with its batch to _quarantine/ to go on", path.display())]
    Determinism {
        /// The dataset.
        path: std::path::PathBuf,
        /// The run, the columns and both values.
        message: String,
    },
    /// The directory holds no `runs` table.
    #[error("{}: no runs/*.parquet files (is this a dataset directory?)", .0.display())]
    NotADataset(std::path::PathBuf),
}
