//! Table 7.1 and Fig 7.6 of the thesis (§7.1.1.2, L8740–9070) from the `measurements` table of a
//! camera characterisation run (`experiments/scenarios/s711_camera_characterization.toml`).
//!
//! The thesis's accuracy figures are **maxima**: "the maximum errors … inside the 99.7 % quantile"
//! (§7.1.1.2, L8777, L8943). Per static position (pose index) this module computes the 99.7 %
//! quantile and the mean of the absolute errors (range, ‖Δx‖, bearing, elevation, ψ_ij) and the
//! delivered rate; Table 7.1 then takes, like the thesis, the range errors of the
//! positions at the nominal attitude (marker facing the camera, §7.1.1.2, L8769), the bearing and
//! elevation errors of all positions, and the attitude errors of the positions up to 2.5 m
//! (§7.1.1.2, L8802–8804). Fig 7.6 compares the measured maximum range error per range with Eq 5.6,
//! `δe = e²/(l f) δp`, for this system (f = 220 px, l = 0.28 m) and the literature system of \[29\]
//! (752×480, f ≈ 517 px, l = 0.22 m).
//!
//! **Measured and modelled.** The delivered rate is measured from the rows' capture times, but
//! the camera model fixes it through its frame-processing time (50–60 ms, §7.1.1.2,
//! L8848–8850), so it checks the model, not a prediction. The delay cannot be measured: the
//! `latency_s` column carries the sensor's configured capture-to-delivery delay and the table
//! has no delivery time, so [`Table71::delay_s`] is the modelled constant, rendered as
//! `modelled: …`, never as a measurement.
//!
//! The ψ_ij error stands in for the thesis's axis-angle attitude error: the measurements table
//! carries the relative yaw only (the axis-angle error of the same detections is larger: 16.5°
//! q99.7 over 3,000 frames of the worst pose — 2.5 m, seen from 8° above, marker pitched 20° —
//! where ψ_ij gives 10°, above the thesis's 12° (§7.1.1.2, L8808); the engine test
//! `angle_and_attitude_errors_meet_table_7_1` bounds it on a grid without that pose).
//!
//! **Fig 7.6 cannot match the thesis in both of its statements.** With its own parameters
//! (f = 220 px, l = 0.28 m, δp = 2.5 px) Eq 5.6 predicts 0.365 m at 3 m and 0.497 m at 3.5 m,
//! while Table 7.1 and Fig 7.4a report < 0.20 m and ≈ 0.28 m there (0.55× and 0.56× the
//! prediction); the prose (§7.1.1.2, L8965) says the measured values are *larger* than predicted.
//! The simulation follows the table: with the real preset's 0.25 px pixel-noise σ (\[fitted\]) the measured
//! maxima are 0.155 m and 0.216 m (0.43× Eq 5.6, 0.77× the thesis's figures; growth 3 → 3.5 m
//! 1.39, Eq 5.6's e² gives 1.36). σ = 0.31 px meets 0.28 m at 3.5 m (0.284 m) but breaks the
//! < 0.20 m bound at 3 m (0.210 m): the thesis's two figures grow faster than e².

use arrow_array::{Array, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray};

use crate::load;
use crate::measured::{self, SensorRow};
use crate::schema::{Column, measurements as mc};
use crate::tables::{Align, Table};

/// The columns of one `measurements` row this module reads.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraMeasurement {
    /// Static pose index (−1 when moving).
    pub pose: i64,
    /// Capture time \[s\].
    pub t_s: f64,
    /// Delivered for the right target.
    pub detected: bool,
    /// True range \[m\].
    pub true_range_m: f64,
    /// True relative yaw \[deg\] (180 = facing the camera).
    pub true_rel_yaw_deg: f64,
    /// Target roll \[deg\].
    pub target_roll_deg: f64,
    /// Target pitch \[deg\].
    pub target_pitch_deg: f64,
    /// |Δrange| \[m\].
    pub err_range_m: f64,
    /// ‖Δx‖ \[m\].
    pub err_pos_m: f64,
    /// |Δbearing| \[deg\].
    pub err_bearing_deg: f64,
    /// |Δelevation| \[deg\].
    pub err_elevation_deg: f64,
    /// |Δψ_ij| \[deg\].
    pub err_rel_yaw_deg: Option<f64>,
    /// Tracker ‖Δv‖ [m/s] (moving runs).
    pub err_vel_mps: Option<f64>,
    /// The sensor's modelled capture-to-delivery delay \[s\] (the configured constant the
    /// characterisation harness writes into every row; not measured).
    pub latency_s: f64,
}

/// Why a batch could not be read.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    /// A column is missing or has another type.
    #[error("measurements column `{0}` missing or of the wrong type")]
    Column(&'static str),
}

fn get<'a, A: Array + 'static>(b: &'a RecordBatch, c: &Column) -> Result<&'a A, TableError> {
    load::opt::<A>(b, c).ok_or(TableError::Column(c.name))
}

/// Reads the rows of `measurements` batches.
pub fn rows_from_batches(batches: &[RecordBatch]) -> Result<Vec<CameraMeasurement>, TableError> {
    let mut out = Vec::new();
    // Poses are keyed per run (`load::run_keyed_pose`); only the camera's rows count.
    let mut runs: Vec<String> = Vec::new();
    for b in batches {
        let run = get::<StringArray>(b, &mc::RUN_ID)?;
        let sensor = get::<StringArray>(b, &mc::SENSOR)?;
        let pose = get::<Int64Array>(b, &mc::POSE)?;
        let det = get::<BooleanArray>(b, &mc::DETECTED)?;
        let f64_col = |c| get::<Float64Array>(b, c);
        let t = f64_col(&mc::T_S)?;
        let tr = f64_col(&mc::TRUE_RANGE_M)?;
        let ty = f64_col(&mc::TRUE_REL_YAW_DEG)?;
        let ro = f64_col(&mc::TARGET_ROLL_DEG)?;
        let pi = f64_col(&mc::TARGET_PITCH_DEG)?;
        let er = f64_col(&mc::ERR_RANGE_M)?;
        let ep = f64_col(&mc::ERR_POS_M)?;
        let eb = f64_col(&mc::ERR_BEARING_DEG)?;
        let ee = f64_col(&mc::ERR_ELEVATION_DEG)?;
        let ey = f64_col(&mc::ERR_REL_YAW_DEG)?;
        let ev = f64_col(&mc::ERR_VEL_MPS)?;
        let la = f64_col(&mc::LATENCY_S)?;
        for k in load::rows_of(sensor, "camera") {
            out.push(CameraMeasurement {
                pose: load::run_keyed_pose(&mut runs, run.value(k), pose.value(k)),
                t_s: t.value(k),
                detected: det.value(k),
                true_range_m: tr.value(k),
                true_rel_yaw_deg: ty.value(k),
                target_roll_deg: ro.value(k),
                target_pitch_deg: pi.value(k),
                err_range_m: er.value(k),
                err_pos_m: ep.value(k),
                err_bearing_deg: eb.value(k),
                err_elevation_deg: ee.value(k),
                err_rel_yaw_deg: load::nullable(ey, k),
                err_vel_mps: load::nullable(ev, k),
                latency_s: la.value(k),
            });
        }
    }
    Ok(out)
}

/// 99.7 % quantile (nearest rank) and mean of absolute values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuantMean {
    /// 99.7 % quantile.
    pub q997: f64,
    /// Mean.
    pub mean: f64,
}

impl QuantMean {
    /// Of `v` (absolute values taken); NaN for an empty slice.
    pub fn of(v: &mut [f64]) -> Self {
        if v.is_empty() {
            return Self {
                q997: f64::NAN,
                mean: f64::NAN,
            };
        }
        for x in v.iter_mut() {
            *x = x.abs();
        }
        v.sort_by(f64::total_cmp);
        let k = ((v.len() as f64 * 0.997).ceil() as usize).clamp(1, v.len()) - 1;
        Self {
            q997: v[k],
            mean: v.iter().sum::<f64>() / v.len() as f64,
        }
    }
}

/// Statistics of one static position.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PositionStats {
    /// Pose index.
    pub pose: i64,
    /// True range \[m\].
    pub range_m: f64,
    /// Nominal attitude: facing the camera (ψ_ij = 180°), level.
    pub nominal: bool,
    /// Detections.
    pub n_detected: usize,
    /// |Δrange| \[m\].
    pub range: QuantMean,
    /// ‖Δx‖ \[m\].
    pub pos: QuantMean,
    /// |Δbearing| \[deg\].
    pub bearing: QuantMean,
    /// |Δelevation| \[deg\].
    pub elevation: QuantMean,
    /// |Δψ_ij| \[deg\].
    pub rel_yaw: QuantMean,
    /// Median |Δψ_ij| \[deg\] (NaN without detections): a wrong-pose lock-in shows here.
    pub rel_yaw_median_deg: f64,
    /// Processed frames at this position after its first detection (the ID decoded).
    pub n_after_first: usize,
    /// Delivered rate after the first delivery at this position \[Hz\] (the ID is decoded anew at
    /// every position, as the harness starts each with a fresh sensor).
    pub rate_hz: f64,
    /// The modelled delay of the deliveries \[s\] (mean of the `latency_s` column, a configured
    /// constant).
    pub latency_s: f64,
}

/// Per-position statistics of the static rows (pose ≥ 0), in pose order.
pub fn per_position(rows: &[CameraMeasurement]) -> Vec<PositionStats> {
    let mut poses: Vec<i64> = rows
        .iter()
        .filter(|r| r.pose >= 0)
        .map(|r| r.pose)
        .collect();
    poses.sort_unstable();
    poses.dedup();
    poses
        .into_iter()
        .filter_map(|p| {
            let all: Vec<&CameraMeasurement> = rows.iter().filter(|r| r.pose == p).collect();
            let det: Vec<&CameraMeasurement> = all.iter().copied().filter(|r| r.detected).collect();
            let first = all.first()?;
            let t_last = all.iter().map(|r| r.t_s).fold(f64::NEG_INFINITY, f64::max);
            let t_first_det = det.iter().map(|r| r.t_s).fold(f64::INFINITY, f64::min);
            let span = t_last - t_first_det;
            let rate_hz = if det.len() > 1 && span > 0.0 {
                (det.len() - 1) as f64 / span
            } else {
                0.0
            };
            let n_after_first = all.iter().filter(|r| r.t_s >= t_first_det).count();
            let rel_yaw_median_deg = {
                let mut v: Vec<f64> = det.iter().filter_map(|r| r.err_rel_yaw_deg).collect();
                median(&mut v)
            };
            let col = |f: fn(&CameraMeasurement) -> Option<f64>| -> QuantMean {
                let mut v: Vec<f64> = det.iter().filter_map(|r| f(r)).collect();
                QuantMean::of(&mut v)
            };
            Some(PositionStats {
                pose: p,
                range_m: first.true_range_m,
                nominal: (first.true_rel_yaw_deg.abs() - 180.0).abs() < 1.0
                    && first.target_roll_deg.abs() < 1.0
                    && first.target_pitch_deg.abs() < 1.0,
                n_detected: det.len(),
                range: col(|r| Some(r.err_range_m)),
                pos: col(|r| Some(r.err_pos_m)),
                bearing: col(|r| Some(r.err_bearing_deg)),
                elevation: col(|r| Some(r.err_elevation_deg)),
                rel_yaw: col(|r| r.err_rel_yaw_deg),
                rel_yaw_median_deg,
                n_after_first,
                rate_hz,
                latency_s: if det.is_empty() {
                    f64::NAN
                } else {
                    det.iter().map(|r| r.latency_s).sum::<f64>() / det.len() as f64
                },
            })
        })
        .collect()
}

/// Median of `v` (sorted in place); NaN when empty.
pub fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The Table 7.1 analogue (this system's column).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Table71 {
    /// Largest 99.7 % |Δrange| over nominal positions up to 3 m \[m\] (thesis: < 0.20 m).
    pub range_max_m: f64,
    /// Largest 99.7 % |Δrange| at nominal positions beyond 3 m \[m\] (thesis: ≈ 0.28 m at 3.5 m).
    pub range_max_far_m: f64,
    /// Largest 99.7 % ‖Δx‖ over nominal positions up to 3 m \[m\].
    pub pos_max_m: f64,
    /// Largest 99.7 % |Δbearing| over all positions up to 3 m \[deg\] (thesis: < 5°).
    pub bearing_max_deg: f64,
    /// Largest 99.7 % |Δelevation| over all positions up to 3 m \[deg\] (thesis: < 2°).
    pub elevation_max_deg: f64,
    /// Largest 99.7 % |Δψ_ij| over positions up to 2.5 m \[deg\] (thesis: attitude < 15°).
    pub attitude_max_deg: f64,
    /// Mean delivered rate over the positions with more than one detection \[Hz\] (thesis:
    /// 17–20 Hz); measured, per position (detections − 1) / (last row − first detection).
    pub rate_hz: f64,
    /// Positions behind `rate_hz`.
    pub rate_positions: usize,
    /// The modelled capture-to-delivery delay \[s\] (thesis: ≈ 150 ms): the configured constant
    /// the rows carry, not a measurement.
    pub delay_s: f64,
    /// Farthest nominal position with deliveries \[m\] (thesis: 3.5 m, reliably 4 m).
    pub max_range_m: f64,
    /// Farthest nominal position of the grid, detected or not \[m\]: when it equals
    /// `max_range_m` the grid, not the camera, set the figure (a lower bound).
    pub grid_max_range_m: f64,
    /// Mean |Δrange| over the detections of the positions of `range_max_m` \[m\].
    pub range_mean_m: f64,
    /// Mean ‖Δx‖ over the detections of the positions of `pos_max_m` \[m\].
    pub pos_mean_m: f64,
    /// Mean |Δbearing| over the detections of the positions of `bearing_max_deg` \[deg\].
    pub bearing_mean_deg: f64,
    /// Mean |Δelevation| over the detections of the positions of `elevation_max_deg` \[deg\].
    pub elevation_mean_deg: f64,
    /// Mean |Δψ_ij| over the detections of the positions of `attitude_max_deg` \[deg\].
    pub attitude_mean_deg: f64,
}

fn max_of(it: impl Iterator<Item = f64>) -> f64 {
    it.filter(|x| x.is_finite())
        .fold(f64::NAN, |m, x| if m.is_nan() { x } else { m.max(x) })
}

/// Mean over the detections of the positions selected (per-position means weighted by their
/// detections).
fn pooled_mean<'a>(
    it: impl Iterator<Item = &'a PositionStats>,
    f: fn(&PositionStats) -> f64,
) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for s in it.filter(|s| f(s).is_finite()) {
        sum += f(s) * s.n_detected as f64;
        n += s.n_detected;
    }
    if n > 0 { sum / n as f64 } else { f64::NAN }
}

/// Table 7.1 from per-position statistics.
pub fn table_7_1(stats: &[PositionStats]) -> Table71 {
    let det = || stats.iter().filter(|s| s.n_detected > 0);
    let near = 3.0 + 1e-6;
    let nominal_near = || det().filter(move |s| s.nominal && s.range_m <= near);
    let all_near = || det().filter(move |s| s.range_m <= near);
    let rotated = || det().filter(|s| s.range_m <= 2.5 + 1e-6);
    let detected_rates: Vec<f64> = det().map(|s| s.rate_hz).filter(|r| *r > 0.0).collect();
    Table71 {
        range_max_m: max_of(
            det()
                .filter(|s| s.nominal && s.range_m <= near)
                .map(|s| s.range.q997),
        ),
        range_max_far_m: max_of(
            det()
                .filter(|s| s.nominal && s.range_m > near)
                .map(|s| s.range.q997),
        ),
        pos_max_m: max_of(
            det()
                .filter(|s| s.nominal && s.range_m <= near)
                .map(|s| s.pos.q997),
        ),
        bearing_max_deg: max_of(det().filter(|s| s.range_m <= near).map(|s| s.bearing.q997)),
        elevation_max_deg: max_of(
            det()
                .filter(|s| s.range_m <= near)
                .map(|s| s.elevation.q997),
        ),
        attitude_max_deg: max_of(
            det()
                .filter(|s| s.range_m <= 2.5 + 1e-6)
                .map(|s| s.rel_yaw.q997),
        ),
        rate_hz: if detected_rates.is_empty() {
            f64::NAN
        } else {
            detected_rates.iter().sum::<f64>() / detected_rates.len() as f64
        },
        rate_positions: detected_rates.len(),
        delay_s: if det().count() == 0 {
            f64::NAN
        } else {
            det().map(|s| s.latency_s).sum::<f64>() / det().count() as f64
        },
        max_range_m: max_of(det().filter(|s| s.nominal).map(|s| s.range_m)),
        grid_max_range_m: max_of(stats.iter().filter(|s| s.nominal).map(|s| s.range_m)),
        range_mean_m: pooled_mean(nominal_near(), |s| s.range.mean),
        pos_mean_m: pooled_mean(nominal_near(), |s| s.pos.mean),
        bearing_mean_deg: pooled_mean(all_near(), |s| s.bearing.mean),
        elevation_mean_deg: pooled_mean(all_near(), |s| s.elevation.mean),
        attitude_mean_deg: pooled_mean(rotated(), |s| s.rel_yaw.mean),
    }
}

/// Eq 5.6 without the cosine: the maximum range error \[m\] at range `e_m` for a marker of
/// circumsphere `l_m`, focal length `f_px` and pixel error `dp_px`.
pub fn eq_5_6(e_m: f64, l_m: f64, f_px: f64, dp_px: f64) -> f64 {
    e_m * e_m / (l_m * f_px) * dp_px
}

/// One range of Fig 7.6.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fig76Point {
    /// Range \[m\].
    pub range_m: f64,
    /// Measured maximum (99.7 %) |Δrange| over the nominal positions at this range \[m\].
    pub measured_m: f64,
    /// Eq 5.6 for this system \[m\].
    pub predicted_m: f64,
    /// Eq 5.6 for the literature system of \[29\] (f = 2.35 × 220 px, l = 0.22 m, same δp) \[m\].
    pub predicted_literature_m: f64,
}

/// Fig 7.6: measured maxima per range against Eq 5.6 (`f_px`, `l_m`, `dp_px` of this system).
pub fn fig_7_6(stats: &[PositionStats], f_px: f64, l_m: f64, dp_px: f64) -> Vec<Fig76Point> {
    let mut ranges: Vec<f64> = stats
        .iter()
        .filter(|s| s.nominal && s.n_detected > 0)
        .map(|s| (s.range_m * 100.0).round() / 100.0)
        .collect();
    ranges.sort_by(f64::total_cmp);
    ranges.dedup();
    ranges
        .into_iter()
        .map(|r| Fig76Point {
            range_m: r,
            measured_m: max_of(
                stats
                    .iter()
                    .filter(|s| s.nominal && s.n_detected > 0 && (s.range_m - r).abs() < 0.006)
                    .map(|s| s.range.q997),
            ),
            predicted_m: eq_5_6(r, l_m, f_px, dp_px),
            predicted_literature_m: eq_5_6(r, 0.22, 2.35 * 220.0, dp_px),
        })
        .collect()
}

/// Mean of the tracker's velocity error over the rows of a moving run (Fig 7.5) [m/s].
pub fn mean_velocity_error(rows: &[CameraMeasurement]) -> f64 {
    let v: Vec<f64> = rows.iter().filter_map(|r| r.err_vel_mps).collect();
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Table 7.1's rows: the thesis's figure beside ours, each measured from the rows (with how) or
/// modelled (the delay, a configured constant).
pub fn rows(t: &Table71) -> Vec<SensorRow> {
    let q = "per position the 99.7 % quantile of |error| over its detections, worst position";
    let both = |q997: f64, mean: f64, unit: &str, d: usize| {
        format!("{} {unit} (mean {})", fmt(q997, d), fmt(mean, d))
    };
    // The grid's farthest nominal range bounds the figure from above: detected there means
    // "at least".
    let at_grid_edge = t.max_range_m.is_finite() && t.max_range_m >= t.grid_max_range_m - 1e-9;
    vec![
        SensorRow::measured(
            "max. range (nominal, detected)",
            "3.5 m (reliably 4 m)",
            format!(
                "{}{} m",
                if at_grid_edge { "≥ " } else { "" },
                fmt(t.max_range_m, 1)
            ),
            if at_grid_edge {
                "farthest nominal position with detections; it is the grid's farthest range"
            } else {
                "farthest nominal position with detections"
            },
        ),
        SensorRow::measured(
            "range error (≤ 3 m)",
            "< 0.20 m",
            both(t.range_max_m, t.range_mean_m, "m", 3),
            &format!("{q}; nominal attitude"),
        ),
        SensorRow::measured(
            "range error (> 3 m)",
            "≈ 0.28 m at 3.5 m",
            format!("{} m", fmt(t.range_max_far_m, 3)),
            &format!("{q}; nominal attitude"),
        ),
        SensorRow::measured(
            "‖Δx‖ (≤ 3 m)",
            "-",
            both(t.pos_max_m, t.pos_mean_m, "m", 3),
            &format!("{q}; nominal attitude"),
        ),
        SensorRow::measured(
            "bearing error (≤ 3 m)",
            "< 5°",
            both(t.bearing_max_deg, t.bearing_mean_deg, "°", 2),
            &format!("{q}; every attitude"),
        ),
        SensorRow::measured(
            "elevation error (≤ 3 m)",
            "< 2°",
            both(t.elevation_max_deg, t.elevation_mean_deg, "°", 2),
            &format!("{q}; every attitude"),
        ),
        SensorRow::measured(
            "attitude error (ψ_ij, ≤ 2.5 m)",
            "< 15°",
            both(t.attitude_max_deg, t.attitude_mean_deg, "°", 2),
            q,
        ),
        SensorRow::measured(
            "frequency",
            "17–20 Hz",
            format!("{} Hz", fmt(t.rate_hz, 1)),
            &format!(
                "mean over {} positions of (detections − 1) / (last row − first detection); \
                 set by the modelled frame-processing time (50–60 ms, L8848–8850)",
                t.rate_positions
            ),
        ),
        SensorRow::modelled(
            "delay",
            "≈ 150 ms",
            format!("{} ms", fmt(1e3 * t.delay_s, 0)),
            "sensor.camera.delay_ms, configured; the measurements table has no delivery time",
        ),
    ]
}

fn fmt(x: f64, d: usize) -> String {
    if x.is_finite() {
        format!("{x:.d$}")
    } else {
        "-".into()
    }
}

/// Fig 7.6 as a table: measured maximum range error per range beside Eq 5.6.
pub fn fig_7_6_table(fig: &[Fig76Point]) -> Table {
    Table {
        headers: [
            "range [m]",
            "measured q99.7 [m]",
            "Eq 5.6, this system [m]",
            "Eq 5.6, [29] [m]",
        ]
        .map(String::from)
        .to_vec(),
        align: vec![Align::Right; 4],
        rows: fig
            .iter()
            .map(|p| {
                vec![
                    fmt(p.range_m, 2),
                    fmt(p.measured_m, 3),
                    fmt(p.predicted_m, 3),
                    fmt(p.predicted_literature_m, 3),
                ]
            })
            .collect(),
        ..Default::default()
    }
}

/// Text rendering of Table 7.1 beside the thesis's column, and of Fig 7.6.
pub fn render(t: &Table71, fig: &[Fig76Point]) -> String {
    format!(
        "Table 7.1 (camera, 320x240)\n{}Fig 7.6\n{}",
        measured::table("thesis (Table 7.1)", &rows(t)).to_text(),
        fig_7_6_table(fig).to_text()
    )
}

/// A hand-made row for the report's tests: pose 0, a marker 2 m ahead at nominal attitude, small
/// errors, capture at `t_s`, carrying the configured delay `latency_s`.
#[cfg(test)]
pub(crate) fn test_row_at_2m(t_s: f64, detected: bool, latency_s: f64) -> CameraMeasurement {
    CameraMeasurement {
        pose: 0,
        t_s,
        detected,
        true_range_m: 2.0,
        true_rel_yaw_deg: 180.0,
        target_roll_deg: 0.0,
        target_pitch_deg: 0.0,
        err_range_m: 0.01,
        err_pos_m: 0.01,
        err_bearing_deg: 0.2,
        err_elevation_deg: 0.1,
        err_rel_yaw_deg: Some(1.0),
        err_vel_mps: None,
        latency_s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(pose: i64, t: f64, det: bool, range: f64, err: f64) -> CameraMeasurement {
        CameraMeasurement {
            pose,
            t_s: t,
            detected: det,
            true_range_m: range,
            true_rel_yaw_deg: 180.0,
            target_roll_deg: 0.0,
            target_pitch_deg: 0.0,
            err_range_m: err,
            err_pos_m: err,
            err_bearing_deg: 1.0,
            err_elevation_deg: 0.5,
            err_rel_yaw_deg: Some(3.0),
            err_vel_mps: None,
            latency_s: 0.15,
        }
    }

    #[test]
    fn quantile_mean_and_rate() {
        let mut v: Vec<f64> = (1..=1000).map(|k| -(k as f64)).collect();
        let q = QuantMean::of(&mut v);
        assert_eq!(q.q997, 997.0);
        assert!((q.mean - 500.5).abs() < 1e-9);
        // Position 0: undetected for 3 s (ID), then 20 Hz for 2 s.
        let mut rows: Vec<CameraMeasurement> = (0..1000)
            .map(|k| {
                let t = k as f64 * 0.005;
                row(0, t, t >= 3.0 && k % 10 == 0, 2.0, 0.01 * (k % 7) as f64)
            })
            .collect();
        rows.extend((0..1000).map(|k| row(1, 5.0 + k as f64 * 0.005, k % 10 == 0, 3.5, 0.2)));
        let st = per_position(&rows);
        assert_eq!(st.len(), 2);
        assert!((st[0].rate_hz - 20.0).abs() < 0.5, "{}", st[0].rate_hz);
        assert!(st[0].nominal && st[0].range.q997 <= 0.06 + 1e-12);
        let t = table_7_1(&st);
        assert!((t.range_max_far_m - 0.2).abs() < 1e-12 && t.range_max_m <= 0.06 + 1e-12);
        assert!((t.delay_s - 0.15).abs() < 1e-12 && t.max_range_m == 3.5);
        // Means pooled over the detections of the positions ≤ 3 m (position 0).
        assert!((t.range_mean_m - st[0].range.mean).abs() < 1e-12);
        assert!(
            (t.bearing_mean_deg - 1.0).abs() < 1e-12 && (t.attitude_mean_deg - 3.0).abs() < 1e-12
        );
        let fig = fig_7_6(&st, 220.0, 0.28, 2.5);
        assert_eq!(fig.len(), 2);
        assert!(
            (fig[1].predicted_m / fig[1].predicted_literature_m - 2.35 * 0.22 / 0.28).abs() < 1e-9
        );
        assert!(render(&t, &fig).contains("Table 7.1"));
    }
}

/// The optics of the camera a characterisation run simulated, read from its resolved scenario
/// (the `runs` table's `config_toml`): what Eqs 5.6 and 5.8 are evaluated with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Optics {
    /// Focal length \[px\].
    pub f_px: f64,
    /// Marker circumsphere diameter \[m\].
    pub l_m: f64,
    /// δp of Eq 5.6 \[px\] (`sensor.camera.pixel_noise_px`).
    pub dp_px: f64,
    /// The per-blob bound of the pixel noise \[px\] (δp or δp/2 by the noise reading).
    pub blob_px: f64,
    /// The camera preset's name (`real`, `sim90`, `sim90_pair`).
    pub preset: &'static str,
}

impl Optics {
    /// The thesis's real camera (f = 220 px, l = 0.28 m, δp = 2.5 px), when a dataset does not
    /// say.
    pub const REAL: Optics = Optics {
        f_px: 220.0,
        l_m: 0.28,
        dp_px: 2.5,
        blob_px: 2.5,
        preset: "real",
    };

    /// From a run's resolved scenario; `None` if it is not a camera scenario this engine reads.
    pub fn of_config_toml(text: &str) -> Option<Optics> {
        #[derive(serde::Deserialize)]
        struct Sensor {
            camera: engine::sensors::camera::config::CameraConfig,
        }
        #[derive(serde::Deserialize)]
        struct Cfg {
            sensor: Sensor,
        }
        let c: Cfg = toml::from_str(text).ok()?;
        let cam = c.sensor.camera;
        Some(Optics {
            f_px: cam.resolved_focal_px(),
            l_m: cam.marker_circumsphere_m,
            dp_px: cam.pixel_noise_px,
            blob_px: cam.resolved_blob_noise_px(),
            preset: cam.preset.name(),
        })
    }

    /// Eq 5.8 without the cosine, in degrees: the bearing error of a δp pixel error.
    pub fn eq_5_8_deg(&self) -> f64 {
        (self.dp_px / self.f_px).to_degrees()
    }
}

/// The characterisation grid summarised per range, against the thesis's own model: Eq 5.6 for
/// the range error, Eq 5.8 for the bearing error, the ψ_ij error distribution and how reliably
/// the marker is measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RangeRow {
    /// Range \[m\].
    pub range_m: f64,
    /// Positions of the grid at this range.
    pub positions: usize,
    /// Positions with at least one detection.
    pub detected_positions: usize,
    /// Frames with a detection over the frames after the first one, pooled over the positions
    /// with detections (after the ID was decoded).
    pub frame_rate: f64,
    /// Worst 99.7 % |Δrange| over the nominal positions \[m\].
    pub range_q997_m: f64,
    /// Eq 5.6 at this range \[m\].
    pub eq_5_6_m: f64,
    /// Worst 99.7 % |Δbearing| over every position \[deg\].
    pub bearing_q997_deg: f64,
    /// Median over the positions of their median |Δψ_ij| \[deg\].
    pub yaw_median_deg: f64,
    /// Worst position's median |Δψ_ij| \[deg\] (a lock-in on a wrong pose).
    pub yaw_worst_median_deg: f64,
    /// Worst position's 99.7 % |Δψ_ij| \[deg\].
    pub yaw_q997_deg: f64,
    /// Share of the detections with |Δψ_ij| above 15° (Table 7.1's bound).
    pub yaw_over_15: f64,
}

/// [`RangeRow`]s of the per-position statistics `stats` and their rows.
pub fn per_range(rows: &[CameraMeasurement], stats: &[PositionStats], o: &Optics) -> Vec<RangeRow> {
    let key = |r: f64| (r * 100.0).round() / 100.0;
    let mut ranges: Vec<f64> = stats.iter().map(|s| key(s.range_m)).collect();
    ranges.sort_by(f64::total_cmp);
    ranges.dedup();
    ranges
        .into_iter()
        .map(|r| {
            let at: Vec<&PositionStats> = stats
                .iter()
                .filter(|s| (key(s.range_m) - r).abs() < 1e-9)
                .collect();
            let det: Vec<&&PositionStats> = at.iter().filter(|s| s.n_detected > 0).collect();
            let (nd, na) = det
                .iter()
                .fold((0, 0), |a, s| (a.0 + s.n_detected, a.1 + s.n_after_first));
            let mut meds: Vec<f64> = det
                .iter()
                .map(|s| s.rel_yaw_median_deg)
                .filter(|x| x.is_finite())
                .collect();
            let poses: Vec<i64> = at.iter().map(|s| s.pose).collect();
            let yaws: Vec<f64> = rows
                .iter()
                .filter(|x| x.detected && poses.contains(&x.pose))
                .filter_map(|x| x.err_rel_yaw_deg)
                .collect();
            RangeRow {
                range_m: r,
                positions: at.len(),
                detected_positions: det.len(),
                frame_rate: if na > 0 {
                    nd as f64 / na as f64
                } else {
                    f64::NAN
                },
                range_q997_m: max_of(det.iter().filter(|s| s.nominal).map(|s| s.range.q997)),
                eq_5_6_m: eq_5_6(r, o.l_m, o.f_px, o.dp_px),
                bearing_q997_deg: max_of(det.iter().map(|s| s.bearing.q997)),
                yaw_median_deg: median(&mut meds.clone()),
                yaw_worst_median_deg: max_of(meds.iter_mut().map(|x| *x)),
                yaw_q997_deg: max_of(det.iter().map(|s| s.rel_yaw.q997)),
                yaw_over_15: if yaws.is_empty() {
                    f64::NAN
                } else {
                    yaws.iter().filter(|&&y| y > 15.0).count() as f64 / yaws.len() as f64
                },
            }
        })
        .collect()
}

/// The per-range characterisation as a table.
pub fn per_range_table(rr: &[RangeRow], o: &Optics) -> Table {
    Table {
        headers: [
            "range [m]".to_string(),
            "positions detected".into(),
            "frames detected [%]".into(),
            "range q99.7 [m]".into(),
            format!("Eq 5.6 (f {:.0} px, δp {} px) [m]", o.f_px, o.dp_px),
            "q99.7 / Eq 5.6".into(),
            "bearing q99.7 [°]".into(),
            format!("/ Eq 5.8 ({:.2}°)", o.eq_5_8_deg()),
            "ψ_ij median [°]".into(),
            "ψ_ij worst median [°]".into(),
            "ψ_ij q99.7 [°]".into(),
            "ψ_ij > 15° [%]".into(),
        ]
        .to_vec(),
        align: vec![Align::Right; 12],
        rows: rr
            .iter()
            .map(|r| {
                vec![
                    fmt(r.range_m, 2),
                    format!("{}/{}", r.detected_positions, r.positions),
                    fmt(100.0 * r.frame_rate, 1),
                    fmt(r.range_q997_m, 3),
                    fmt(r.eq_5_6_m, 3),
                    fmt(r.range_q997_m / r.eq_5_6_m, 2),
                    fmt(r.bearing_q997_deg, 2),
                    fmt(r.bearing_q997_deg / o.eq_5_8_deg(), 2),
                    fmt(r.yaw_median_deg, 1),
                    fmt(r.yaw_worst_median_deg, 1),
                    fmt(r.yaw_q997_deg, 1),
                    fmt(100.0 * r.yaw_over_15, 1),
                ]
            })
            .collect(),
        ..Default::default()
    }
}
