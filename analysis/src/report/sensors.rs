//! The sections read from `measurements` (sensor characterisation runs, §7.1): the Table 7.2
//! analogue for the IR system and, when present, the camera's Table 7.1 with Fig 7.6.

use std::path::Path;

use super::{Section, num as cell};
use crate::AnalysisError;
use crate::schema::Table as DataTable;
use crate::tables::{Align, Table};
use crate::{camera_table, ir_table, load};

/// The Table 7.2 analogue (IR), with the thesis's bounds beside the simulated figures.
pub fn ir_section(dir: &Path) -> Result<Option<Section>, AnalysisError> {
    if load::table_files(dir, DataTable::Measurements)?.is_empty() {
        return Ok(None);
    }
    let rows = ir_table::load_rows(dir, "ir")?;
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
    let files = load::table_files(dir, DataTable::Measurements)?;
    if files.is_empty() {
        return Ok(None);
    }
    let mut batches = Vec::new();
    for f in &files {
        batches.extend(load::read_batches(f)?);
    }
    let rows = camera_table::rows_from_batches(&batches).map_err(|e| AnalysisError::Format {
        path: dir.join(DataTable::Measurements.dir_name()),
        message: e.to_string(),
    })?;
    if rows.is_empty() {
        return Ok(None);
    }
    let st = camera_table::per_position(&rows);
    let t = camera_table::table_7_1(&st);
    let text = camera_table::render(&t, &camera_table::fig_7_6(&st, 220.0, 0.28, 2.5));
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
