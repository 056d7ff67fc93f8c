//! The Table 7.1/7.2 rate and delay rows of the comparison: the thesis's figures beside ours,
//! the rates measured from the `measurements` rows, the delays modelled.
//!
//! Both kinds are judged `modelled`: the delay is a configured constant the rows only echo (the
//! table has no delivery time), and the rates, though measured, are fixed by modelled constants
//! set from the thesis (the camera's frame-processing time, §7.1.1.2, L8846–8852; the IR
//! channel's slot schedule, designed for 83 Hz, L9468–9470), so agreement checks the model, not a
//! prediction.

use std::path::Path;

use super::{Claim, Verdict, f};
use crate::AnalysisError;
use crate::report::camera_rows;
use crate::{camera_table, ir_table};

/// The rate and delay claims of the characterisation data in `dir` (none without it).
pub(super) fn sensor_claims(dir: &Path) -> Result<Vec<Claim>, AnalysisError> {
    let mut out = Vec::new();
    if let Some(rows) = camera_rows(dir)? {
        out.extend(camera_claims(&rows));
    }
    let ir = ir_table::load_rows(dir, "ir")?;
    if !ir.is_empty() {
        out.extend(ir_claims(&ir));
    }
    Ok(out)
}

/// Table 7.1's frequency (measured) and delay (modelled).
pub(super) fn camera_claims(rows: &[camera_table::CameraMeasurement]) -> Vec<Claim> {
    let t = camera_table::table_7_1(&camera_table::per_position(rows));
    vec![
        Claim {
            source: "Table 7.1, §7.1.1.2, L8846–8848".into(),
            claim: "camera measuring frequency".into(),
            thesis: "20 Hz (one neighbour), 17 Hz (two)".into(),
            ours: format!(
                "measured {} Hz (one marker; mean over {} positions of detections per second)",
                f(t.rate_hz, 1),
                t.rate_positions
            ),
            verdict: Verdict::Modelled,
            note: "set by the modelled frame-processing time (50–60 ms): checks the model".into(),
        },
        Claim {
            source: "Table 7.1, §7.1.1.2, L8852".into(),
            claim: "camera measuring delay".into(),
            thesis: "≈ 150 ms".into(),
            ours: format!("modelled: {} ms", f(1e3 * t.delay_s, 0)),
            verdict: Verdict::Modelled,
            note: "sensor.camera.delay_ms, configured; not measured (no delivery time in the data)"
                .into(),
        },
    ]
}

/// Table 7.2's frequency (measured) and delay (modelled).
pub(super) fn ir_claims(rows: &[ir_table::MeasRow]) -> Vec<Claim> {
    let t = ir_table::table7_2(rows, 0.1);
    let s = ir_table::summary(&t, 3.0);
    vec![
        Claim {
            source: "Table 7.2, §7.1.2, L9468".into(),
            claim: "IR measuring frequency".into(),
            thesis: "80 Hz (designed 83 Hz)".into(),
            ours: format!(
                "measured {} Hz mean, {} Hz min (detections per second over {} positions)",
                f(s.rate_mean_hz, 1),
                f(s.rate_min_hz, 1),
                s.poses
            ),
            verdict: Verdict::Modelled,
            note: "set by the modelled slot schedule (sensor.ir.channel): checks the model".into(),
        },
        Claim {
            source: "Table 7.2, §7.1.2, L9472–9473".into(),
            claim: "IR measuring delay".into(),
            thesis: "< 50 ms".into(),
            ours: format!("modelled: {} ms", f(1e3 * t.latency_s, 0)),
            verdict: Verdict::Modelled,
            note: "sensor.ir.channel.latency_s, configured; not measured (no delivery time in \
                   the data)"
                .into(),
        },
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delays_are_modelled_rates_measured_and_neither_is_reproduced() {
        let cam: Vec<camera_table::CameraMeasurement> = (0..=120)
            .map(|k| camera_table::test_row_at_2m(k as f64 * 0.05, true, 0.137))
            .collect();
        let c = camera_claims(&cam);
        assert!(c.iter().all(|c| c.verdict == Verdict::Modelled));
        assert_eq!(c[0].claim, "camera measuring frequency");
        assert!(c[0].ours.starts_with("measured 20.0 Hz"), "{}", c[0].ours);
        assert_eq!(c[1].ours, "modelled: 137 ms");
        assert_eq!(Verdict::Modelled.label(), "modelled");
    }
}
