//! The sweep driver (CONTRACT.md "Sweep file", "Commands", "Output dataset"): a sweep file is
//! planned and validated whole ([`plan`]), its runs executed on a rayon pool and streamed to
//! Parquet in batches ([`exec`], [`progress`]), into a directory that can be resumed, shared by
//! shards and finalized ([`dataset`]).

pub mod dataset;
pub mod dir;
pub mod exec;
pub mod lock;
pub mod plan;
pub mod progress;
pub mod quarantine;
pub mod recheck;

pub use dir::{DirError, Shard};
pub use plan::{SweepMode, SweepPlan};
