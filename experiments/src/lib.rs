//! `experiments`: scenario configs → runs → metrics, the sweep driver, Parquet output, and the
//! `formation` command line.
#![warn(missing_docs)]

pub mod bench;
pub mod characterize;
pub mod cli;
pub mod departures;
pub mod manifest;
pub mod metrics;
pub mod output;
pub mod record;
pub mod runid;
pub mod runner;
pub mod scenario;
pub mod sweep;
pub mod trace;
