//! TEMPORARY SHIM for `engine::sim::bench` (the lead writes the real one in the engine). It has
//! the agreed shape — `run(kind, n, seconds) -> BenchResult` — and measures nothing: its
//! results are NaN, which `formation bench` prints as `n/a`. When the engine's module lands,
//! delete this file and change the one `use` in `cli/bench.rs`.

/// What is benchmarked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchKind {
    /// Rigid body + attitude loop + mixer only.
    AttitudeOnly,
    /// The whole onboard stack: sensors, estimators, formation control, autopilot.
    FullStack,
}

/// Throughput of one benchmark.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BenchResult {
    /// Vehicle physics steps per wall-clock second.
    pub vehicle_steps_per_s: f64,
    /// Simulated seconds per wall-clock second for the whole formation.
    pub real_time_factor: f64,
}

/// SHIM: simulates nothing.
pub fn run(kind: BenchKind, n: usize, seconds: f64) -> BenchResult {
    let _ = (kind, n, seconds);
    BenchResult {
        vehicle_steps_per_s: f64::NAN,
        real_time_factor: f64::NAN,
    }
}
