//! `formation bench [--n N]... [--seconds S]`: simulation throughput (vehicle steps per second
//! and real-time factor) for the attitude-only and full-stack configurations.

use clap::Args;

use super::{CliError, EXIT_OK, EXIT_USAGE};
use crate::bench;

/// Arguments of `formation bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Formation sizes to measure (repeatable) [default: 1, 4, 256, 1000].
    #[arg(long = "n", value_name = "N")]
    pub n: Vec<usize>,
    /// Simulated seconds per measurement.
    #[arg(long, default_value_t = 5.0)]
    pub seconds: f64,
}

/// Runs `formation bench`.
pub fn run(a: BenchArgs) -> Result<u8, CliError> {
    if !(a.seconds.is_finite() && a.seconds > 0.0) {
        eprintln!("error: --seconds must be > 0, found {}", a.seconds);
        return Ok(EXIT_USAGE);
    }
    if a.n.contains(&0) {
        eprintln!("error: --n must be ≥ 1");
        return Ok(EXIT_USAGE);
    }
    let ns = if a.n.is_empty() {
        vec![1, 4, 256, 1000]
    } else {
        a.n
    };
    let fmt = |x: f64| {
        if x.is_finite() {
            format!("{x:.3e}")
        } else {
            "n/a".into()
        }
    };
    println!(
        "{:<14} {:>5} {:>18} {:>16}",
        "kind", "N", "vehicle steps/s", "real-time factor"
    );
    for (kind, label) in [
        (bench::BenchKind::AttitudeOnly, "attitude-only"),
        (bench::BenchKind::FullStack, "full-stack"),
    ] {
        for &n in &ns {
            let r = bench::run(kind, n, a.seconds);
            println!(
                "{label:<14} {n:>5} {:>18} {:>16}",
                fmt(r.vehicle_steps_per_s),
                fmt(r.real_time_factor)
            );
        }
    }
    Ok(EXIT_OK)
}
