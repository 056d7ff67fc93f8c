//! The `formation` binary as a user meets it, one module per command family, linked as the
//! crate's one integration-test binary: `cargo test --release -p experiments -- sweep::` runs a
//! family.

mod cli;
mod common;
mod datasets;
mod departures;
mod export;
mod faults;
mod scalability;
mod sensitivity;
mod sweep;
