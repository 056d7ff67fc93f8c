//! The `measurements` table (sensor characterisation runs, §7.1) → report sections: the Table 7.2
//! analogue for the IR system (and, when present, the camera's Table 7.1).

use std::path::Path;

use arrow_array::{Array, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray};

use crate::AnalysisError;
use crate::ir_table::{self, MeasRow};
use crate::load;
use crate::report::Section;
use crate::tables::{Align, Table};

/// Pose key that keeps runs apart: per-position statistics are per run (the same pose in two
/// seeds is two bench measurements). `runs` collects run ids in order of first appearance;
/// static poses map to `run·10⁶ + pose`, the moving marker (pose < 0) to `−1 − run`.
pub(crate) fn run_keyed_pose(runs: &mut Vec<String>, run: &str, pose: i64) -> i64 {
    let r = match runs.iter().position(|x| x == run) {
        Some(k) => k,
        None => {
            runs.push(run.to_string());
            runs.len() - 1
        }
    } as i64;
    if pose < 0 {
        -1 - r
    } else {
        r * 1_000_000 + pose
    }
}

fn f64s<'a>(
    b: &'a RecordBatch,
    name: &str,
    path: &Path,
) -> Result<&'a Float64Array, AnalysisError> {
    b.column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<Float64Array>())
        .ok_or_else(|| AnalysisError::Format {
            path: path.to_owned(),
            message: format!("column `{name}` is missing or not float64"),
        })
}

/// Every measurement row of `dir` whose `sensor` column equals `sensor`.
pub fn load_rows(dir: &Path, sensor: &str) -> Result<Vec<MeasRow>, AnalysisError> {
    let mut out = Vec::new();
    // Poses are keyed per run (see `run_keyed_pose`).
    let mut runs: Vec<String> = Vec::new();
    for path in load::table_files(dir, "measurements")? {
        for b in load::read_batches(&path)? {
            let fmt = |name: &str| AnalysisError::Format {
                path: path.clone(),
                message: format!("column `{name}` is missing or of an unexpected type"),
            };
            let sens = b
                .column_by_name("sensor")
                .and_then(|c| c.as_any().downcast_ref::<StringArray>())
                .ok_or_else(|| fmt("sensor"))?;
            let pose = b
                .column_by_name("pose")
                .and_then(|c| c.as_any().downcast_ref::<Int64Array>())
                .ok_or_else(|| fmt("pose"))?;
            let det = b
                .column_by_name("detected")
                .and_then(|c| c.as_any().downcast_ref::<BooleanArray>())
                .ok_or_else(|| fmt("detected"))?;
            let (t, tr, tb, te) = (
                f64s(&b, "t_s", &path)?,
                f64s(&b, "true_range_m", &path)?,
                f64s(&b, "true_bearing_deg", &path)?,
                f64s(&b, "true_elevation_deg", &path)?,
            );
            let (er, eb, ee) = (
                f64s(&b, "err_range_m", &path)?,
                f64s(&b, "err_bearing_deg", &path)?,
                f64s(&b, "err_elevation_deg", &path)?,
            );
            let (ey, ep, ev, lat) = (
                f64s(&b, "err_rel_yaw_deg", &path)?,
                f64s(&b, "err_pos_m", &path)?,
                f64s(&b, "err_vel_mps", &path)?,
                f64s(&b, "latency_s", &path)?,
            );
            let opt =
                |a: &Float64Array, i: usize| if a.is_null(i) { None } else { Some(a.value(i)) };
            let run = b
                .column_by_name("run_id")
                .and_then(|c| c.as_any().downcast_ref::<StringArray>())
                .ok_or_else(|| fmt("run_id"))?;
            for i in 0..b.num_rows() {
                if sens.value(i) != sensor {
                    continue;
                }
                out.push(MeasRow {
                    pose: run_keyed_pose(&mut runs, run.value(i), pose.value(i)),
                    t_s: t.value(i),
                    detected: det.value(i),
                    true_range_m: tr.value(i),
                    true_bearing_deg: tb.value(i),
                    true_elevation_deg: te.value(i),
                    err_range_m: er.value(i),
                    err_bearing_deg: eb.value(i),
                    err_elevation_deg: ee.value(i),
                    err_rel_yaw_deg: opt(ey, i),
                    err_pos_m: ep.value(i),
                    err_vel_mps: opt(ev, i),
                    latency_s: lat.value(i),
                });
            }
        }
    }
    Ok(out)
}

fn cell(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "-".into()
    }
}

/// The Table 7.2 analogue (IR), with the thesis's bounds beside the simulated figures.
pub fn ir_section(dir: &Path) -> Result<Option<Section>, AnalysisError> {
    if load::table_files(dir, "measurements")?.is_empty() {
        return Ok(None);
    }
    let rows = load_rows(dir, "ir")?;
    if rows.is_empty() {
        return Ok(None);
    }
    // The first 0.1 s of each static pose is the EKF's initialisation (Fig 5.15), not a
    // steady-state measurement.
    let t = ir_table::table7_2(&rows, 0.1);
    let s = ir_table::summary(&t, 3.0);
    let mut table = Table {
        headers: vec![
            "quantity".into(),
            "thesis (Table 7.2)".into(),
            "simulated".into(),
        ],
        align: vec![Align::Left, Align::Left, Align::Right],
        ..Default::default()
    };
    let mut row = |q: &str, b: &str, v: String| table.rows.push(vec![q.into(), b.into(), v]);
    row(
        "range error, 99.7 % [m]",
        "< 0.20 and ≤ 10 %",
        format!(
            "{} ({} %)",
            cell(s.range_q997_m, 3),
            cell(100.0 * s.range_q997_rel, 1)
        ),
    );
    row(
        "bearing error, 99.7 % [deg]",
        "< 5",
        cell(s.bearing_q997_deg, 2),
    );
    row(
        "bearing error, damaged 225° zone [deg]",
        "≤ 15",
        cell(s.bearing_damaged_q997_deg, 2),
    );
    row(
        "elevation error, 99.7 % [deg]",
        "< 10",
        cell(s.elevation_q997_deg, 2),
    );
    row(
        "attitude error, mean [deg]",
        "≈ 10",
        cell(s.attitude_mean_deg, 2),
    );
    row(
        "attitude error, 99.7 % [deg]",
        "< 23.5 (table: < 20)",
        cell(s.attitude_q997_deg, 2),
    );
    row(
        "attitude error, moving max [deg]",
        "< 23.5",
        cell(t.moving_attitude_max_deg, 2),
    );
    row(
        "relative velocity error, moving mean [m/s]",
        "< 0.4",
        cell(t.moving_velocity.mean, 3),
    );
    row("‖Δx‖, 99.7 % [m]", "-", cell(s.pos_q997_m, 3));
    row(
        "rate, min / mean [Hz]",
        "≈ 80",
        format!("{} / {}", cell(s.rate_min_hz, 1), cell(s.rate_mean_hz, 1)),
    );
    row("latency [s]", "< 0.05", cell(t.latency_s, 3));
    let notes = ir_table::render(&t).lines().map(str::to_string).collect();
    Ok(Some(Section {
        title: "IR relative positioning — Table 7.2 analogue".into(),
        slug: "table7_2_ir".into(),
        table,
        notes,
    }))
}

/// The Table 7.1 analogue (camera) and the Fig 7.6 comparison (Eq 5.6 predicted vs measured
/// maximum range error; the real camera f = 220 px, l = 0.28 m, δp = 2.5 px).
pub fn camera_section(dir: &Path) -> Result<Option<Section>, AnalysisError> {
    let files = load::table_files(dir, "measurements")?;
    if files.is_empty() {
        return Ok(None);
    }
    let mut batches = Vec::new();
    for f in &files {
        batches.extend(load::read_batches(f)?);
    }
    let rows =
        crate::camera_table::rows_from_batches(&batches).map_err(|e| AnalysisError::Format {
            path: dir.join("measurements"),
            message: e.to_string(),
        })?;
    if rows.is_empty() {
        return Ok(None);
    }
    let st = crate::camera_table::per_position(&rows);
    let t = crate::camera_table::table_7_1(&st);
    let text =
        crate::camera_table::render(&t, &crate::camera_table::fig_7_6(&st, 220.0, 0.28, 2.5));
    let table = Table {
        headers: vec!["camera characterisation".into()],
        align: vec![Align::Left],
        rows: text.lines().map(|l| vec![l.to_string()]).collect(),
        ..Default::default()
    };
    Ok(Some(Section {
        title: "Camera relative positioning — Table 7.1 and Fig 7.6 analogues".into(),
        slug: "table7_1_camera".into(),
        table,
        notes: Vec::new(),
    }))
}
