//! Result datasets: loading, aggregation, tables, plots, reports.
#![warn(missing_docs)]

pub mod camera_table;
