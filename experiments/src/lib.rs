//! `experiments`: scenario configs → runs → metrics, the sweep driver, Parquet output, and the
//! `formation` command line.
#![warn(missing_docs)]

pub mod record;
pub mod metrics;
pub mod runner;
