//! Table 7.2 (thesis §7.1.2, L9660; Fig 7.9–7.11) from the `measurements` table of an IR
//! characterisation (experiments/scenarios/s712_ir_characterization.toml).
//!
//! The thesis's bounds are maxima over its runs (MODEL §6); with simulated noise a maximum grows
//! with the sample size, so each static position is summarised by the 99.7 % quantile of the
//! absolute errors (a "3σ maximum"), with the mean and the 3-D position error ‖Δx‖ beside it.
//! Rows of the first `settle_s` of every pose are left out: the ID acquisition and the EKF's
//! start from the Fig 5.15 initialisation are not the static accuracy the thesis measured.
//!
//! Bearing and relative yaw are ill-conditioned near the vertical (at 75° elevation a 1 cm
//! lateral error at 0.8 m is 3° of bearing, and the four beacons seen from below barely change
//! their RSS with ψ). The thesis measured them with the marker near the observer's horizontal
//! plane — the bearing sweep by rotating the observer on the spot (§7.1.2.2, L9316), the attitude
//! on trajectories up to 40° of elevation (Fig 7.10a, L9511–9513) — so [`Summary`] bounds them over
//! the poses up to `BEARING_MAX_ELEVATION_DEG` and reports the steeper ones separately.
//!
//! The rate is measured from the rows' capture times (the IR channel's slot schedule sets it,
//! L9660's ≈ 80 Hz). The latency is not: the `latency_s` column carries the configured channel
//! latency and the table has no delivery time, so [`IrTable::latency_s`] is rendered as
//! `modelled: …` ([`crate::measured`]).

use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::Path;

use arrow_array::{BooleanArray, Float64Array, Int64Array, StringArray};

use crate::AnalysisError;
use crate::load;
use crate::measured::SensorRow;
use crate::schema::{Table, measurements as mc};

/// The columns of a `measurements` row this table needs (CONTRACT.md names).
#[derive(Clone, Debug, PartialEq)]
pub struct MeasRow {
    /// Static pose index (−1 in moving mode).
    pub pose: i64,
    /// Capture time \[s\].
    pub t_s: f64,
    /// Delivered a measurement.
    pub detected: bool,
    /// Truth \[m\].
    pub true_range_m: f64,
    /// Truth \[deg\].
    pub true_bearing_deg: f64,
    /// Truth \[deg\].
    pub true_elevation_deg: f64,
    /// |Δ range| \[m\].
    pub err_range_m: f64,
    /// |Δ bearing| \[deg\].
    pub err_bearing_deg: f64,
    /// |Δ elevation| \[deg\].
    pub err_elevation_deg: f64,
    /// |Δ ψ_ij| \[deg\], when measured.
    pub err_rel_yaw_deg: Option<f64>,
    /// ‖Δx‖ \[m\].
    pub err_pos_m: f64,
    /// Tracker relative-velocity error [m/s] (moving mode).
    pub err_vel_mps: Option<f64>,
    /// The sensor's modelled capture-to-delivery latency \[s\] (the configured constant the
    /// characterisation harness writes into every row; not measured).
    pub latency_s: f64,
}

/// Every measurement row of `dir` whose `sensor` column equals `sensor`.
pub fn load_rows(dir: &Path, sensor: &str) -> Result<Vec<MeasRow>, AnalysisError> {
    let mut out = Vec::new();
    // Poses are keyed per run (see `load::run_keyed_pose`).
    let mut runs: Vec<String> = Vec::new();
    let checked = crate::integrity::checked(dir, &[Table::Measurements])?;
    for path in checked.files(dir, Table::Measurements)? {
        for b in checked.read_kept(&path)? {
            let f64s = |c| load::col::<Float64Array>(&b, c, &path);
            let sens = load::col::<StringArray>(&b, &mc::SENSOR, &path)?;
            let pose = load::col::<Int64Array>(&b, &mc::POSE, &path)?;
            let det = load::col::<BooleanArray>(&b, &mc::DETECTED, &path)?;
            let (t, tr, tb, te) = (
                f64s(&mc::T_S)?,
                f64s(&mc::TRUE_RANGE_M)?,
                f64s(&mc::TRUE_BEARING_DEG)?,
                f64s(&mc::TRUE_ELEVATION_DEG)?,
            );
            let (er, eb, ee) = (
                f64s(&mc::ERR_RANGE_M)?,
                f64s(&mc::ERR_BEARING_DEG)?,
                f64s(&mc::ERR_ELEVATION_DEG)?,
            );
            let (ey, ep, ev, lat) = (
                f64s(&mc::ERR_REL_YAW_DEG)?,
                f64s(&mc::ERR_POS_M)?,
                f64s(&mc::ERR_VEL_MPS)?,
                f64s(&mc::LATENCY_S)?,
            );
            let run = load::col::<StringArray>(&b, &mc::RUN_ID, &path)?;
            for i in load::rows_of(sens, sensor) {
                out.push(MeasRow {
                    pose: load::run_keyed_pose(&mut runs, run.value(i), pose.value(i)),
                    t_s: t.value(i),
                    detected: det.value(i),
                    true_range_m: tr.value(i),
                    true_bearing_deg: tb.value(i),
                    true_elevation_deg: te.value(i),
                    err_range_m: er.value(i),
                    err_bearing_deg: eb.value(i),
                    err_elevation_deg: ee.value(i),
                    err_rel_yaw_deg: load::nullable(ey, i),
                    err_pos_m: ep.value(i),
                    err_vel_mps: load::nullable(ev, i),
                    latency_s: lat.value(i),
                });
            }
        }
    }
    Ok(out)
}

/// Mean and 99.7 % quantile of a set of absolute errors.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ErrStat {
    /// Mean.
    pub mean: f64,
    /// 99.7 % quantile.
    pub q997: f64,
}

impl ErrStat {
    /// From samples (NaN-free); zeros when empty.
    pub fn of(v: &mut [f64]) -> Self {
        if v.is_empty() {
            return Self::default();
        }
        Self {
            mean: v.iter().sum::<f64>() / v.len() as f64,
            q997: quantile(v, 0.997),
        }
    }
}

/// Linear-interpolated quantile `q` ∈ [0, 1] (sorts `v`).
pub fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let x = q.clamp(0.0, 1.0) * (v.len() - 1) as f64;
    let (i, f) = (x.floor() as usize, x - x.floor());
    if i + 1 < v.len() {
        v[i] * (1.0 - f) + v[i + 1] * f
    } else {
        v[i]
    }
}

/// One static position.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseStats {
    /// Pose index.
    pub pose: i64,
    /// True range \[m\].
    pub range_m: f64,
    /// True bearing \[deg\] in [0, 360).
    pub bearing_deg: f64,
    /// True elevation \[deg\].
    pub elevation_deg: f64,
    /// Rows after settling.
    pub n: usize,
    /// Fraction detected.
    pub detected_frac: f64,
    /// Delivered measurements per second after settling \[Hz\].
    pub rate_hz: f64,
    /// Range error \[m\].
    pub range: ErrStat,
    /// Bearing error \[deg\].
    pub bearing: ErrStat,
    /// Elevation error \[deg\].
    pub elevation: ErrStat,
    /// Relative-attitude error \[deg\].
    pub attitude: ErrStat,
    /// ‖Δx‖ \[m\].
    pub pos: ErrStat,
}

/// The Table 7.2 analogue.
#[derive(Clone, Debug, PartialEq)]
pub struct IrTable {
    /// Every static position.
    pub poses: Vec<PoseStats>,
    /// Attitude error of the moving marker (full turn) \[deg\].
    pub moving_attitude: ErrStat,
    /// Largest attitude error of the moving marker \[deg\].
    pub moving_attitude_max_deg: f64,
    /// Tracker relative-velocity error of the moving marker [m/s].
    pub moving_velocity: ErrStat,
    /// The modelled latency of the delivered measurements \[s\]: mean of the `latency_s`
    /// column, a configured constant (NaN without deliveries).
    pub latency_s: f64,
}

/// Bearing in [0, 360).
fn wrap360(b: f64) -> f64 {
    b.rem_euclid(360.0)
}

/// Builds the table, leaving out the first `settle_s` of every static pose.
pub fn table7_2(rows: &[MeasRow], settle_s: f64) -> IrTable {
    let mut by_pose: BTreeMap<i64, Vec<&MeasRow>> = BTreeMap::new();
    for r in rows.iter().filter(|r| r.pose >= 0) {
        by_pose.entry(r.pose).or_default().push(r);
    }
    let mut poses = Vec::new();
    for (pose, rs) in by_pose {
        let t0 = rs.iter().map(|r| r.t_s).fold(f64::INFINITY, f64::min);
        let t1 = rs.iter().map(|r| r.t_s).fold(f64::NEG_INFINITY, f64::max);
        let kept: Vec<&&MeasRow> = rs.iter().filter(|r| r.t_s >= t0 + settle_s).collect();
        let det: Vec<&&&MeasRow> = kept.iter().filter(|r| r.detected).collect();
        let col = |f: &dyn Fn(&MeasRow) -> Option<f64>| -> ErrStat {
            let mut v: Vec<f64> = det
                .iter()
                .filter_map(|r| f(r))
                .filter(|x| x.is_finite())
                .collect();
            ErrStat::of(&mut v)
        };
        let span = (t1 - (t0 + settle_s)).max(0.0);
        // One report period is missing from the span between the first and last capture.
        let per = if kept.len() > 1 {
            span / (kept.len() - 1) as f64
        } else {
            0.0
        };
        let r0 = rs[0];
        poses.push(PoseStats {
            pose,
            range_m: r0.true_range_m,
            bearing_deg: wrap360(r0.true_bearing_deg),
            elevation_deg: r0.true_elevation_deg,
            n: kept.len(),
            detected_frac: det.len() as f64 / kept.len().max(1) as f64,
            rate_hz: if span + per > 0.0 {
                det.len() as f64 / (span + per)
            } else {
                0.0
            },
            range: col(&|r| Some(r.err_range_m)),
            bearing: col(&|r| Some(r.err_bearing_deg)),
            elevation: col(&|r| Some(r.err_elevation_deg)),
            attitude: col(&|r| r.err_rel_yaw_deg),
            pos: col(&|r| Some(r.err_pos_m)),
        });
    }
    let moving: Vec<&MeasRow> = rows.iter().filter(|r| r.pose < 0 && r.detected).collect();
    let mut att: Vec<f64> = moving.iter().filter_map(|r| r.err_rel_yaw_deg).collect();
    let att_max = att.iter().cloned().fold(0.0, f64::max);
    let mut vel: Vec<f64> = moving.iter().filter_map(|r| r.err_vel_mps).collect();
    let lat: Vec<f64> = rows
        .iter()
        .filter(|r| r.detected)
        .map(|r| r.latency_s)
        .collect();
    IrTable {
        poses,
        moving_attitude: ErrStat::of(&mut att),
        moving_attitude_max_deg: att_max,
        moving_velocity: ErrStat::of(&mut vel),
        latency_s: if lat.is_empty() {
            f64::NAN
        } else {
            lat.iter().sum::<f64>() / lat.len() as f64
        },
    }
}

/// Whether a bearing lies in the damaged 225° section's zone of use (±45°: the section and its
/// two neighbours, where the damaged receivers are among the six largest RSS).
pub fn in_damaged_zone(bearing_deg: f64) -> bool {
    let d = (wrap360(bearing_deg) - 225.0).abs();
    d.min(360.0 - d) <= 45.0
}

/// Highest elevation at which bearing and static attitude enter the headline bounds \[deg\].
pub const BEARING_MAX_ELEVATION_DEG: f64 = 30.0;

/// The headline numbers over the static poses with range ≤ `max_range_m`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Summary {
    /// Worst per-pose 99.7 % range error \[m\].
    pub range_q997_m: f64,
    /// Worst per-pose 99.7 % range error relative to the range [-].
    pub range_q997_rel: f64,
    /// Worst per-pose 99.7 % bearing error outside the damaged zone \[deg\].
    pub bearing_q997_deg: f64,
    /// Same inside the damaged zone \[deg\].
    pub bearing_damaged_q997_deg: f64,
    /// Worst per-pose 99.7 % bearing error above `BEARING_MAX_ELEVATION_DEG` \[deg\] (reported).
    pub bearing_steep_q997_deg: f64,
    /// Worst per-pose 99.7 % elevation error \[deg\].
    pub elevation_q997_deg: f64,
    /// Mean static attitude error \[deg\].
    pub attitude_mean_deg: f64,
    /// Worst per-pose 99.7 % static attitude error \[deg\].
    pub attitude_q997_deg: f64,
    /// Same above `BEARING_MAX_ELEVATION_DEG` \[deg\] (reported).
    pub attitude_steep_q997_deg: f64,
    /// Worst per-pose 99.7 % ‖Δx‖ \[m\].
    pub pos_q997_m: f64,
    /// Smallest per-pose rate \[Hz\].
    pub rate_min_hz: f64,
    /// Mean per-pose rate \[Hz\].
    pub rate_mean_hz: f64,
    /// Smallest detected fraction.
    pub detected_min: f64,
    /// Static poses summarised.
    pub poses: usize,
}

/// Summary of `t` over the poses with range ≤ `max_range_m`.
pub fn summary(t: &IrTable, max_range_m: f64) -> Summary {
    let ps: Vec<&PoseStats> = t
        .poses
        .iter()
        .filter(|p| p.range_m <= max_range_m + 1e-9)
        .collect();
    let max =
        |f: &dyn Fn(&PoseStats) -> Option<f64>| ps.iter().filter_map(|p| f(p)).fold(0.0, f64::max);
    let flat = |p: &PoseStats| p.elevation_deg <= BEARING_MAX_ELEVATION_DEG + 1e-9;
    let n_flat = ps.iter().filter(|p| flat(p)).count().max(1) as f64;
    Summary {
        range_q997_m: max(&|p| Some(p.range.q997)),
        range_q997_rel: max(&|p| Some(p.range.q997 / p.range_m)),
        bearing_q997_deg: max(&|p| {
            (flat(p) && !in_damaged_zone(p.bearing_deg)).then_some(p.bearing.q997)
        }),
        bearing_damaged_q997_deg: max(&|p| {
            (flat(p) && in_damaged_zone(p.bearing_deg)).then_some(p.bearing.q997)
        }),
        bearing_steep_q997_deg: max(&|p| (!flat(p)).then_some(p.bearing.q997)),
        elevation_q997_deg: max(&|p| Some(p.elevation.q997)),
        attitude_mean_deg: ps
            .iter()
            .filter(|p| flat(p))
            .map(|p| p.attitude.mean)
            .sum::<f64>()
            / n_flat,
        attitude_q997_deg: max(&|p| flat(p).then_some(p.attitude.q997)),
        attitude_steep_q997_deg: max(&|p| (!flat(p)).then_some(p.attitude.q997)),
        pos_q997_m: max(&|p| Some(p.pos.q997)),
        rate_min_hz: ps.iter().map(|p| p.rate_hz).fold(f64::INFINITY, f64::min),
        rate_mean_hz: ps.iter().map(|p| p.rate_hz).sum::<f64>() / ps.len().max(1) as f64,
        detected_min: ps
            .iter()
            .map(|p| p.detected_frac)
            .fold(f64::INFINITY, f64::min),
        poses: ps.len(),
    }
}

fn fmt(x: f64, d: usize) -> String {
    if x.is_finite() {
        format!("{x:.d$}")
    } else {
        "-".into()
    }
}

/// Table 7.2's rows: the thesis's figure beside ours, each measured from the rows (with how) or
/// modelled (the latency, a configured constant).
pub fn rows(t: &IrTable, s: &Summary) -> Vec<SensorRow> {
    let q = "per position the 99.7 % quantile of |error| after settling, worst position ≤ 3 m";
    let flat = format!("{q}, elevation ≤ {BEARING_MAX_ELEVATION_DEG:.0}°");
    vec![
        SensorRow::measured(
            "range error, 99.7 % [m]",
            "< 0.20 and ≤ 10 %",
            format!(
                "{} ({} %)",
                fmt(s.range_q997_m, 3),
                fmt(100.0 * s.range_q997_rel, 1)
            ),
            q,
        ),
        SensorRow::measured(
            "bearing error, 99.7 % [deg]",
            "< 5",
            fmt(s.bearing_q997_deg, 2),
            &format!("{flat}, outside the damaged zone"),
        ),
        SensorRow::measured(
            "bearing error, damaged 225° zone [deg]",
            "≤ 15",
            fmt(s.bearing_damaged_q997_deg, 2),
            &format!("{flat}, 225° ± 45°"),
        ),
        SensorRow::measured(
            "elevation error, 99.7 % [deg]",
            "< 10",
            fmt(s.elevation_q997_deg, 2),
            q,
        ),
        SensorRow::measured(
            "attitude error, mean [deg]",
            "≈ 10",
            fmt(s.attitude_mean_deg, 2),
            &format!("mean over positions ≤ 3 m, elevation ≤ {BEARING_MAX_ELEVATION_DEG:.0}°"),
        ),
        SensorRow::measured(
            "attitude error, 99.7 % [deg]",
            "< 23.5 (table: < 20)",
            fmt(s.attitude_q997_deg, 2),
            &flat,
        ),
        SensorRow::measured(
            "attitude error, moving max [deg]",
            "< 23.5",
            fmt(t.moving_attitude_max_deg, 2),
            "largest |Δψ_ij| of the moving marker's detections",
        ),
        SensorRow::measured(
            "relative velocity error, moving mean [m/s]",
            "< 0.4",
            fmt(t.moving_velocity.mean, 3),
            "mean tracker ‖Δv‖ of the moving marker",
        ),
        SensorRow::measured("‖Δx‖, 99.7 % [m]", "-", fmt(s.pos_q997_m, 3), q),
        SensorRow::measured(
            "rate, min / mean [Hz]",
            "≈ 80",
            format!("{} / {}", fmt(s.rate_min_hz, 1), fmt(s.rate_mean_hz, 1)),
            &format!(
                "per position detections / (capture span after settling + one period), over {} \
                 positions ≤ 3 m; set by the modelled slot schedule (sensor.ir.channel)",
                s.poses
            ),
        ),
        SensorRow::modelled(
            "latency [s]",
            "< 0.05",
            fmt(t.latency_s, 3),
            "sensor.ir.channel.latency_s, configured; the measurements table has no delivery time",
        ),
    ]
}

/// The Table 7.2 analogue as text: the thesis's row, the simulation's, and per-range /
/// per-bearing / per-elevation worst quantiles (the Fig 7.9 panels).
pub fn render(t: &IrTable) -> String {
    let s = summary(t, 3.0);
    let mut o = String::new();
    let _ = writeln!(
        o,
        "Table 7.2 — IR relative positioning (ranges ≤ 3 m; 99.7 % quantile of |error| per static position, worst position;"
    );
    let _ = writeln!(
        o,
        "bearing and static attitude at elevations ≤ 30°, see analysis::ir_table)"
    );
    let _ = writeln!(o, "{:<28} {:>14} {:>14}", "", "thesis", "simulated");
    let _ = writeln!(
        o,
        "{:<28} {:>14} {:>11.3} m",
        "range", "< 20 cm", s.range_q997_m
    );
    let _ = writeln!(
        o,
        "{:<28} {:>14} {:>12.1} %",
        "range / range",
        "≤ 10 %",
        100.0 * s.range_q997_rel
    );
    let _ = writeln!(
        o,
        "{:<28} {:>14} {:>12.2} °",
        "bearing", "< 5°", s.bearing_q997_deg
    );
    let _ = writeln!(
        o,
        "{:<28} {:>14} {:>12.2} °",
        "bearing (damaged 225° zone)", "≤ 15°", s.bearing_damaged_q997_deg
    );
    let _ = writeln!(
        o,
        "{:<28} {:>14} {:>12.2} °",
        "bearing (elevation > 30°)", "", s.bearing_steep_q997_deg
    );
    let _ = writeln!(
        o,
        "{:<28} {:>14} {:>12.2} °",
        "elevation", "< 10°", s.elevation_q997_deg
    );
    let _ = writeln!(
        o,
        "{:<28} {:>14} {:>5.2} / {:>5.2} °",
        "attitude static mean / q99.7", "≈10 / 23.5°", s.attitude_mean_deg, s.attitude_q997_deg
    );
    let _ = writeln!(
        o,
        "{:<28} {:>14} {:>12.2} °",
        "attitude (elevation > 30°)", "", s.attitude_steep_q997_deg
    );
    let _ = writeln!(
        o,
        "{:<28} {:>14} {:>5.2} / {:>5.2} °",
        "attitude moving mean / max",
        "≈10 / 23.5°",
        t.moving_attitude.mean,
        t.moving_attitude_max_deg
    );
    let _ = writeln!(o, "{:<28} {:>14} {:>11.3} m", "‖Δx‖", "", s.pos_q997_m);
    let _ = writeln!(
        o,
        "{:<28} {:>14} {:>8.3} m/s",
        "relative velocity q99.7", "< 0.4 m/s", t.moving_velocity.q997
    );
    let _ = writeln!(
        o,
        "{:<28} {:>14} {:>5.1}–{:>4.1} Hz",
        "rate (min–mean)", "80 Hz", s.rate_min_hz, s.rate_mean_hz
    );
    let _ = writeln!(
        o,
        "{:<28} {:>14} modelled: {} ms (configured, not measured)",
        "latency",
        "< 50 ms",
        fmt(1000.0 * t.latency_s, 0)
    );
    let _ = writeln!(
        o,
        "{:<28} {:>14} {:>12.1} %",
        "detected (worst pose)",
        "",
        100.0 * s.detected_min
    );
    let group = |o: &mut String, name: &str, key: &dyn Fn(&PoseStats) -> f64| {
        let mut g: BTreeMap<i64, (f64, f64, f64, f64)> = BTreeMap::new();
        for p in &t.poses {
            let e = g
                .entry((key(p) * 10.0).round() as i64)
                .or_insert((0.0, 0.0, 0.0, 1.0));
            e.0 = e.0.max(p.range.q997);
            e.1 = e.1.max(p.bearing.q997);
            e.2 = e.2.max(p.elevation.q997);
            e.3 = e.3.min(p.detected_frac);
        }
        let _ = writeln!(
            o,
            "\nby {name}: worst q99.7 range [m] / bearing [°] / elevation [°] / detected"
        );
        for (k, (r, b, e, d)) in g {
            let _ = writeln!(
                o,
                "  {:>7.1}  {:>6.3}  {:>6.2}  {:>6.2}  {:>5.1} %",
                k as f64 / 10.0,
                r,
                b,
                e,
                100.0 * d
            );
        }
    };
    group(&mut o, "range [m]", &|p| p.range_m);
    group(&mut o, "bearing [°]", &|p| p.bearing_deg);
    group(&mut o, "elevation [°]", &|p| p.elevation_deg);
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(pose: i64, t: f64, e: f64) -> MeasRow {
        MeasRow {
            pose,
            t_s: t,
            detected: true,
            true_range_m: 2.0,
            true_bearing_deg: -135.0,
            true_elevation_deg: 10.0,
            err_range_m: e,
            err_bearing_deg: e,
            err_elevation_deg: e,
            err_rel_yaw_deg: Some(e),
            err_pos_m: e,
            err_vel_mps: None,
            latency_s: 0.02,
        }
    }

    #[test]
    fn per_pose_quantiles_skip_the_settling_rows() {
        let mut rows: Vec<MeasRow> = (0..100).map(|k| row(0, k as f64 * 0.012, 0.01)).collect();
        rows[0].err_range_m = 5.0; // acquisition transient, inside the settling time
        rows[50].err_range_m = 0.5; // one outlier after it
        let t = table7_2(&rows, 0.05);
        let p = &t.poses[0];
        assert!((p.bearing_deg - 225.0).abs() < 1e-9 && in_damaged_zone(p.bearing_deg));
        assert!(
            p.range.q997 > 0.01 && p.range.q997 < 0.5,
            "{}",
            p.range.q997
        );
        assert!((p.rate_hz - 83.3).abs() < 1.0, "{}", p.rate_hz);
        let s = summary(&t, 3.0);
        assert_eq!(s.bearing_q997_deg, 0.0, "no pose outside the damaged zone");
        assert!(render(&t).contains("Table 7.2"));
        assert!((quantile(&mut [3.0, 1.0, 2.0], 0.5) - 2.0).abs() < 1e-12);
    }
}
