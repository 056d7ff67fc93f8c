//! `engine`: the fixed-step simulation of quadrotor formations that fly with onboard sensing only
//! (Dias 2018). The folders follow the thesis's block diagram (Fig 4.2 / 6.1):
//! dynamics → sensors → estimation → control → autopilot → dynamics, driven by `sim`.
//!
//! No file I/O happens here: configs come in as values, results go out as values.
#![warn(missing_docs)]

pub mod auto;
pub mod autopilot;
pub mod config;
pub mod control;
pub mod dynamics;
pub mod estimation;
pub mod issue;
pub mod math;
pub mod rng;
pub mod sensors;
pub mod sim;
pub mod spatial;
pub mod world;

/// Engine version recorded in every result row and manifest.
pub const ENGINE_VERSION: &str = env!("CARGO_PKG_VERSION");
