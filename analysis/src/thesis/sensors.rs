//! The Table 7.1/7.2 and Fig 7.6 rows of the comparison: the thesis's figures beside ours, every
//! accuracy figure measured from the `measurements` rows and judged by its row's [`crate::stats::Bound`] in `claims.toml` (the thesis
//! states them as bounds or single approximate values), the rates measured, the delays modelled.
//!
//! Both kinds are judged `modelled`: the delay is a configured constant the rows only echo (the
//! table has no delivery time), and the rates, though measured, are fixed by modelled constants
//! set from the thesis (the camera's frame-processing time, §7.1.1.2, L8846–8852; the IR
//! channel's slot schedule, designed for 83 Hz, L9468–9470), so agreement checks the model, not a
//! prediction.

use std::path::Path;

use super::claims::{Measured, judge};
use super::{Claim, f};
use crate::AnalysisError;
use crate::report::camera_rows;
use crate::{camera_table, ir_table};

/// The rate and delay claims of the characterisation data in `dir` (none without it).
pub(super) fn sensor_claims(dir: &Path) -> Result<Vec<Claim>, AnalysisError> {
    let mut out = Vec::new();
    if let Some(rows) = camera_rows(dir)? {
        let o = crate::report::sensors::camera_optics(dir);
        if o.preset == "real" {
            out.extend(camera_accuracy_claims(&rows));
        } else {
            out.extend(sim_camera_claims(&rows, &o));
        }
        out.extend(camera_claims(&rows));
    }
    let ir = ir_table::load_rows(dir, "ir")?;
    if !ir.is_empty() {
        out.extend(ir_accuracy_claims(&ir));
        out.push(calibration_claim(CALIBRATION_SEEDS));
        out.extend(ir_claims(&ir));
    }
    Ok(out)
}

/// Table 7.1's frequency (measured) and delay (modelled).
pub(super) fn camera_claims(rows: &[camera_table::CameraMeasurement]) -> Vec<Claim> {
    let t = camera_table::table_7_1(&camera_table::per_position(rows));
    vec![
        judge(
            "camera_rate",
            Measured::new(format!(
                "measured {} Hz (one marker; mean over {} positions of detections per second)",
                f(t.rate_hz, 1),
                t.rate_positions
            )),
        ),
        judge(
            "camera_delay",
            Measured::new(format!("modelled: {} ms", f(1e3 * t.delay_s, 0))),
        ),
    ]
}

/// Table 7.2's frequency (measured) and delay (modelled).
pub(super) fn ir_claims(rows: &[ir_table::MeasRow]) -> Vec<Claim> {
    let t = ir_table::table7_2(rows, 0.1);
    let s = ir_table::summary(&t, 3.0);
    vec![
        judge(
            "ir_rate",
            Measured::new(format!(
                "measured {} Hz mean, {} Hz min (detections per second over {} positions)",
                f(s.rate_mean_hz, 1),
                f(s.rate_min_hz, 1),
                s.poses
            )),
        ),
        judge(
            "ir_delay",
            Measured::new(format!("modelled: {} ms", f(1e3 * t.latency_s, 0))),
        ),
    ]
}

/// Table 7.1's accuracy rows and Fig 7.6 (Eq 5.6), from the static grid of the real camera.
pub(super) fn camera_accuracy_claims(rows: &[camera_table::CameraMeasurement]) -> Vec<Claim> {
    let st = camera_table::per_position(rows);
    let t = camera_table::table_7_1(&st);
    let worst_mean = |worst: f64, mean: f64, unit: &str, d: usize| {
        format!("{}{unit} (mean {}{unit})", f(worst, d), f(mean, d))
    };
    let mut out = vec![
        judge(
            "camera_range_3m",
            Measured::new(worst_mean(t.range_max_m, t.range_mean_m, " m", 3)).value(t.range_max_m),
        ),
        judge(
            "camera_range_3_5m",
            Measured::new(format!("{} m", f(t.range_max_far_m, 3))).value(t.range_max_far_m),
        ),
        judge(
            "camera_bearing",
            Measured::new(worst_mean(t.bearing_max_deg, t.bearing_mean_deg, "°", 2))
                .value(t.bearing_max_deg),
        ),
        judge(
            "camera_elevation",
            Measured::new(worst_mean(
                t.elevation_max_deg,
                t.elevation_mean_deg,
                "°",
                2,
            ))
            .value(t.elevation_max_deg),
        ),
        judge(
            "camera_attitude",
            Measured::new(worst_mean(t.attitude_max_deg, t.attitude_mean_deg, "°", 2))
                .value(t.attitude_max_deg),
        ),
    ];
    // Fig 7.6: the measured maxima "follow well the behaviour" of Eq 5.6 (L8965), whose range
    // error grows as e²: the log-log slope of ours against range, fitted by least squares.
    let fig = camera_table::fig_7_6(&st, 220.0, 0.28, 2.5);
    let pts: Vec<(f64, f64)> = fig
        .iter()
        .filter(|p| p.measured_m > 0.0 && p.range_m > 0.0)
        .map(|p| (p.range_m.ln(), p.measured_m.ln()))
        .collect();
    let slope = if pts.len() >= 2 {
        let n = pts.len() as f64;
        let (mx, my) = (
            pts.iter().map(|p| p.0).sum::<f64>() / n,
            pts.iter().map(|p| p.1).sum::<f64>() / n,
        );
        let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
        let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
        sxy / sxx
    } else {
        f64::NAN
    };
    let ratio: Vec<f64> = fig
        .iter()
        .filter(|p| p.predicted_m > 0.0 && p.measured_m.is_finite())
        .map(|p| p.measured_m / p.predicted_m)
        .collect();
    let (rmin, rmax) = (
        ratio.iter().copied().fold(f64::INFINITY, f64::min),
        ratio.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    out.push(judge(
        "camera_fig7_6",
        Measured::new(format!(
            "log-log slope {} over {} ranges; measured / Eq 5.6 (δp = 2.5 px) {}–{}",
            f(slope, 2),
            pts.len(),
            f(rmin, 2),
            f(rmax, 2)
        ))
        .value(slope),
    ));
    out
}

/// Share of a range's grid positions that must be detected for the camera to count as
/// measuring "reliably" there \[chosen: 90 %: the thesis gives no figure (L8986); nine in ten
/// positions across bearings, elevations and attitudes leaves room for the grid's edge views\].
pub const RELIABLE_SHARE: f64 = 0.9;

/// The thesis's simulated camera (§6.2.1, L8250–8252: the §7.2 camera, 90° FOV, f = 160 px,
/// blobs within δp) on the characterisation grid, against the thesis's own model: Eq 5.6 as the
/// maximum range error ("this work considers the maximum errors", L4751) and the range it
/// measures reliably (L8986–8987).
pub(super) fn sim_camera_claims(
    rows: &[camera_table::CameraMeasurement],
    o: &camera_table::Optics,
) -> Vec<Claim> {
    let st = camera_table::per_position(rows);
    let rr = camera_table::per_range(rows, &st, o);
    let ratios: Vec<(f64, f64)> = rr
        .iter()
        .filter(|r| r.range_q997_m.is_finite() && r.eq_5_6_m > 0.0)
        .map(|r| (r.range_m, r.range_q997_m / r.eq_5_6_m))
        .collect();
    let worst = ratios
        .iter()
        .map(|x| x.1)
        .fold(f64::NAN, |m, x| if m.is_nan() { x } else { m.max(x) });
    let list = ratios
        .iter()
        .map(|(r, q)| format!("{r:.1} m {q:.2}"))
        .collect::<Vec<_>>()
        .join(", ");
    let mut reliable = f64::NAN;
    for r in &rr {
        if r.positions > 0 && (r.detected_positions as f64) >= RELIABLE_SHARE * r.positions as f64 {
            reliable = r.range_m;
        } else {
            break;
        }
    }
    let shares = rr
        .iter()
        .map(|r| {
            format!(
                "{:.1} m {}/{}",
                r.range_m, r.detected_positions, r.positions
            )
        })
        .collect::<Vec<_>>()
        .join(", ");
    let cam = format!(
        "preset {}, f = {:.0} px, l = {} m, δp = {} px, per-blob bound {} px",
        o.preset, o.f_px, o.l_m, o.dp_px, o.blob_px
    );
    vec![
        judge(
            "sim_camera_eq_5_6",
            Measured::new(format!("worst 99.7 % |Δrange| / Eq 5.6 per range: {list}"))
                .value(worst)
                .var("camera", cam.clone()),
        ),
        judge(
            "sim_camera_reliable_4m",
            Measured::new(format!(
                "reliable to {} m (positions detected: {shares})",
                f(reliable, 1)
            ))
            .value(reliable)
            .var("camera", cam),
        ),
    ]
}

/// Worst 99.7 % quantile over the IR poses up to 3 m that `keep` selects (NaN when none).
fn ir_worst(
    t: &ir_table::IrTable,
    keep: impl Fn(&ir_table::PoseStats) -> bool,
    of: impl Fn(&ir_table::PoseStats) -> f64,
) -> (f64, usize) {
    let ps: Vec<&ir_table::PoseStats> = t
        .poses
        .iter()
        .filter(|p| p.range_m <= 3.0 + 1e-9 && p.n > 0 && keep(p))
        .collect();
    let w = ps
        .iter()
        .map(|p| of(p))
        .filter(|x| x.is_finite())
        .fold(f64::NAN, |m, x| if m.is_nan() { x } else { m.max(x) });
    (w, ps.len())
}

/// Calibration-rig data sets behind the calibration row \[chosen: ten independent rigs, a
/// fraction of a second of Algorithm 1 each\].
pub const CALIBRATION_SEEDS: u64 = 10;

/// §7.1.2.1 (Fig 7.7, L9190–9200): a receiver mounted at 55° instead of the design's 45°,
/// calibrated by Algorithm 1 from `seeds` independent rig data sets (the engine's
/// [`engine::sensors::ir::calibration::mis_mounted_receiver`], run here: the dataset holds no
/// calibration rows). The thesis estimated 59°, "substantially closer" to 55° than 45° is.
pub(super) fn calibration_claim(seeds: u64) -> Claim {
    use engine::sensors::ir::calibration::mis_mounted_receiver;
    let r: Vec<(f64, f64, f64)> = (0..seeds).map(|s| mis_mounted_receiver(s, 55.0)).collect();
    let el: Vec<f64> = r.iter().map(|x| x.0).collect();
    let worst = el.iter().map(|e| (e - 55.0).abs()).fold(f64::NAN, f64::max);
    let (lo, hi) = (
        el.iter().copied().fold(f64::INFINITY, f64::min),
        el.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    let ratio = r.iter().map(|x| x.2 / x.1).fold(f64::NAN, f64::max);
    judge(
        "ir_calibration",
        Measured::new(format!(
            "estimated {}–{}° over {} rigs (worst {}° off); RMS RSS error after / before ≤ {}",
            f(lo, 1),
            f(hi, 1),
            el.len(),
            f(worst, 1),
            f(ratio, 2)
        ))
        .value(worst),
    )
}

/// Table 7.2's accuracy rows, from the IR static grid and the moving marker.
pub(super) fn ir_accuracy_claims(rows: &[ir_table::MeasRow]) -> Vec<Claim> {
    let t = ir_table::table7_2(rows, 0.1);
    let healthy = |p: &ir_table::PoseStats| !ir_table::in_damaged_zone(p.bearing_deg);
    let up_to = |e: f64| move |p: &ir_table::PoseStats| p.elevation_deg <= e + 1e-9;
    let (range, n) = ir_worst(&t, |_| true, |p| p.range.q997);
    let (rel, _) = ir_worst(&t, |_| true, |p| p.range.q997 / p.range_m);
    let (b45, n45) = ir_worst(&t, |p| healthy(p) && up_to(45.0)(p), |p| p.bearing.q997);
    let (b_steep, n_steep) = ir_worst(
        &t,
        |p| healthy(p) && p.elevation_deg >= 60.0 - 1e-9 && p.elevation_deg <= 75.0 + 1e-9,
        |p| p.bearing.q997,
    );
    let (b_dmg, n_dmg) = ir_worst(&t, |p| !healthy(p) && up_to(45.0)(p), |p| p.bearing.q997);
    let (elev, _) = ir_worst(&t, |_| true, |p| p.elevation.q997);
    let att: Vec<f64> = t
        .poses
        .iter()
        .filter(|p| p.range_m <= 3.0 + 1e-9 && p.n > 0 && up_to(45.0)(p))
        .map(|p| p.attitude.mean)
        .filter(|x| x.is_finite())
        .collect();
    let att_mean = if att.is_empty() {
        f64::NAN
    } else {
        att.iter().sum::<f64>() / att.len() as f64
    };
    let (att_q, _) = ir_worst(&t, up_to(45.0), |p| p.attitude.q997);
    let moving = t.moving_velocity.mean;
    let over = |x: f64, n: usize| format!("{}° over {n} positions", f(x, 2));
    let att_max = att_q.max(t.moving_attitude_max_deg);
    vec![
        judge(
            "ir_range",
            Measured::new(format!("{} m over {n} positions", f(range, 3))).value(range),
        ),
        judge(
            "ir_range_relative",
            Measured::new(format!("{} %", f(100.0 * rel, 1))).value(rel),
        ),
        judge("ir_bearing_45", Measured::new(over(b45, n45)).value(b45)),
        judge(
            "ir_bearing_steep",
            Measured::new(over(b_steep, n_steep)).value(b_steep),
        ),
        judge(
            "ir_bearing_damaged",
            Measured::new(over(b_dmg, n_dmg)).value(b_dmg),
        ),
        judge(
            "ir_elevation",
            Measured::new(format!("{}°", f(elev, 2))).value(elev),
        ),
        judge(
            "ir_attitude_mean",
            Measured::new(format!("{}°", f(att_mean, 2))).value(att_mean),
        ),
        judge(
            "ir_attitude_max",
            Measured::new(format!(
                "static {}°, moving max {}°",
                f(att_q, 2),
                f(t.moving_attitude_max_deg, 2)
            ))
            .value(att_max),
        ),
        judge(
            "ir_velocity",
            Measured::new(format!("mean {} m/s", f(moving, 3))).value(moving),
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::thesis::Verdict;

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
