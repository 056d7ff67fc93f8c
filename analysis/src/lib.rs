//! Result datasets: loading, aggregation, tables, plots, reports.
