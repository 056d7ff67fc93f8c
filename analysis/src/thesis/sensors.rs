//! The Table 7.1/7.2 and Fig 7.6 rows of the comparison: the thesis's figures beside ours, every
//! accuracy figure measured from the `measurements` rows and judged by [`Bound`] (the thesis
//! states them as bounds or single approximate values), the rates measured, the delays modelled.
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
use crate::stats::Bound;
use crate::{camera_table, ir_table};

/// One accuracy claim judged by `bound` on `value` (ours), printed as `ours`.
fn bound_claim(
    source: &str,
    claim: &str,
    thesis: &str,
    (value, ours): (f64, String),
    bound: Bound,
    note: &str,
) -> Claim {
    Claim {
        source: source.into(),
        claim: claim.into(),
        thesis: thesis.into(),
        ours,
        verdict: bound.judge(value).into(),
        note: if note.is_empty() {
            bound.describe()
        } else {
            format!("{}; {note}", bound.describe())
        },
    }
}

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

/// The note of every Table 7.1 accuracy row: the simulated real camera's pixel noise is set so
/// that its range errors meet this table, so agreement there is a calibration.
const CAMERA_FITTED: &str = "the real camera's pixel noise is [fitted] to Table 7.1's range \
                             errors (sensor.camera): a calibration, not evidence";

/// Table 7.1's accuracy rows and Fig 7.6 (Eq 5.6), from the static grid of the real camera.
pub(super) fn camera_accuracy_claims(rows: &[camera_table::CameraMeasurement]) -> Vec<Claim> {
    let st = camera_table::per_position(rows);
    let t = camera_table::table_7_1(&st);
    let q = "worst position's 99.7 % quantile of |error|";
    let src = "Table 7.1, §7.1.1.2";
    let mut out = vec![
        bound_claim(
            src,
            "camera range error up to 3 m",
            "< 0.20 m",
            (
                t.range_max_m,
                format!(
                    "{} m (mean {} m)",
                    f(t.range_max_m, 3),
                    f(t.range_mean_m, 3)
                ),
            ),
            Bound::Below(0.20),
            &format!("{q}, nominal attitude; {CAMERA_FITTED}"),
        ),
        bound_claim(
            src,
            "camera range error at 3.5 m",
            "≈ 0.28 m",
            (t.range_max_far_m, format!("{} m", f(t.range_max_far_m, 3))),
            Bound::About(0.28),
            &format!("{q} beyond 3 m, nominal attitude; {CAMERA_FITTED}"),
        ),
        bound_claim(
            src,
            "camera bearing error",
            "< 5°",
            (
                t.bearing_max_deg,
                format!(
                    "{}° (mean {}°)",
                    f(t.bearing_max_deg, 2),
                    f(t.bearing_mean_deg, 2)
                ),
            ),
            Bound::Below(5.0),
            &format!("{q} up to 3 m, every attitude"),
        ),
        bound_claim(
            src,
            "camera elevation error",
            "< 2°",
            (
                t.elevation_max_deg,
                format!(
                    "{}° (mean {}°)",
                    f(t.elevation_max_deg, 2),
                    f(t.elevation_mean_deg, 2)
                ),
            ),
            Bound::Below(2.0),
            &format!("{q} up to 3 m, every attitude"),
        ),
        bound_claim(
            src,
            "camera attitude (relative yaw) error",
            "< 15°",
            (
                t.attitude_max_deg,
                format!(
                    "{}° (mean {}°)",
                    f(t.attitude_max_deg, 2),
                    f(t.attitude_mean_deg, 2)
                ),
            ),
            Bound::Below(15.0),
            &format!("{q} up to 2.5 m"),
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
    out.push(bound_claim(
        "Fig 7.6, Eq 5.6, L8965",
        "camera range error grows as Eq 5.6 predicts (∝ e²)",
        "follows Eq 5.6",
        (
            slope,
            format!(
                "log-log slope {} over {} ranges; measured / Eq 5.6 (δp = 2.5 px) {}–{}",
                f(slope, 2),
                pts.len(),
                f(rmin, 2),
                f(rmax, 2)
            ),
        ),
        Bound::About(2.0),
        &format!(
            "slope of ln(worst 99.7 % |Δrange|) on ln(range), nominal positions; f = 220 px, \
             l = 0.28 m; {CAMERA_FITTED}"
        ),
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
    let grid_max = rr.last().map_or(f64::NAN, |r| r.range_m);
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
        bound_claim(
            "§6.2.1 L8250–8252, Eq 5.6 (L4737, L4751), Fig 7.6 L8965",
            "the thesis's simulated camera follows Eq 5.6",
            "range error within Eq 5.6's maximum with δp = 2.5 px",
            (
                worst,
                format!("worst 99.7 % |Δrange| / Eq 5.6 per range: {list}"),
            ),
            Bound::AtMost(1.0),
            &format!("worst nominal position per range; {cam}"),
        ),
        bound_claim(
            "§7.1.1.2, L8986–8987",
            "the simulated camera measures reliably up to 4 m",
            "reliably up to 4 m (320×240, 90° FOV)",
            (
                reliable,
                format!(
                    "reliable to {} m (positions detected: {shares})",
                    f(reliable, 1)
                ),
            ),
            Bound::AtLeast(grid_max),
            &format!(
                "farthest range up to which at least {:.0} % of the grid's positions are \
                 detected at every range; the grid ends at {} m, so \"holds\" means at least \
                 that far; {cam}",
                100.0 * RELIABLE_SHARE,
                f(grid_max, 1)
            ),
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
    bound_claim(
        "§7.1.2.1, Fig 7.7, L9190–9200",
        "calibration recovers a receiver mounted at 55° (design 45°)",
        "estimated 59° (4° off)",
        (
            worst,
            format!(
                "estimated {}–{}° over {} rigs (worst {}° off); RMS RSS error after / before ≤ {}",
                f(lo, 1),
                f(hi, 1),
                el.len(),
                f(worst, 1),
                f(ratio, 2)
            ),
        ),
        Bound::Below(5.0),
        "on the worst rig's |estimate − 55°|, the engine test's bound (the thesis's 59° is 4° \
         off); Algorithm 1 run at report time on simulated rig data (400 RSS pairs, 2 % noise)",
    )
}

/// Table 7.2's accuracy rows, from the IR static grid and the moving marker.
pub(super) fn ir_accuracy_claims(rows: &[ir_table::MeasRow]) -> Vec<Claim> {
    let t = ir_table::table7_2(rows, 0.1);
    let healthy = |p: &ir_table::PoseStats| !ir_table::in_damaged_zone(p.bearing_deg);
    let up_to = |e: f64| move |p: &ir_table::PoseStats| p.elevation_deg <= e + 1e-9;
    let q = "worst position's 99.7 % quantile of |error| after 0.1 s of settling, ranges ≤ 3 m";
    let src = "Table 7.2, §7.1.2";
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
    vec![
        bound_claim(
            src,
            "IR range error (absolute)",
            "< 0.20 m",
            (range, format!("{} m over {n} positions", f(range, 3))),
            Bound::Below(0.20),
            q,
        ),
        bound_claim(
            src,
            "IR range error (relative to range)",
            "≤ 10 %",
            (rel, format!("{} %", f(100.0 * rel, 1))),
            Bound::AtMost(0.10),
            &format!("{q}; as a fraction"),
        ),
        bound_claim(
            src,
            "IR bearing error, healthy receivers, elevation ≤ 45°",
            "< 5°",
            (b45, format!("{}° over {n45} positions", f(b45, 2))),
            Bound::Below(5.0),
            &format!("{q}; outside the damaged 225° ± 45° zone"),
        ),
        bound_claim(
            src,
            "IR bearing error, healthy receivers, elevation 60–75°",
            "< 5° (no elevation limit printed)",
            (
                b_steep,
                format!("{}° over {n_steep} positions", f(b_steep, 2)),
            ),
            Bound::Below(5.0),
            &format!(
                "{q}; bearing degrades as 1/cos(elevation) and no receiver faces up, so the \
                 thesis's bound is tested where it is hardest"
            ),
        ),
        bound_claim(
            src,
            "IR bearing error, damaged section",
            "≤ 15°",
            (b_dmg, format!("{}° over {n_dmg} positions", f(b_dmg, 2))),
            Bound::AtMost(15.0),
            &format!("{q}; 225° ± 45°, elevation ≤ 45°"),
        ),
        bound_claim(
            src,
            "IR elevation error",
            "< 10°",
            (elev, format!("{}°", f(elev, 2))),
            Bound::Below(10.0),
            q,
        ),
        bound_claim(
            src,
            "IR attitude error, mean",
            "≈ 10°",
            (att_mean, format!("{}°", f(att_mean, 2))),
            Bound::About(10.0),
            "mean over positions ≤ 3 m, elevation ≤ 45°, of the per-position mean |Δψ_ij|",
        ),
        bound_claim(
            src,
            "IR attitude error, static 99.7 % and moving max",
            "< 23.5°",
            (
                att_q.max(t.moving_attitude_max_deg),
                format!(
                    "static {}°, moving max {}°",
                    f(att_q, 2),
                    f(t.moving_attitude_max_deg, 2)
                ),
            ),
            Bound::Below(23.5),
            &format!("{q}, elevation ≤ 45°; the moving marker's largest |Δψ_ij| over a full turn"),
        ),
        bound_claim(
            src,
            "IR relative velocity error (moving marker)",
            "< 0.4 m/s",
            (moving, format!("mean {} m/s", f(moving, 3))),
            Bound::Below(0.4),
            "mean tracker ‖Δv‖ of the moving marker",
        ),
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
