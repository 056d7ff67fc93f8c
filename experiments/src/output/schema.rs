//! The Arrow schema of each table: the fixed columns of [`analysis::schema`], and for `runs` one
//! column per swept key, typed as the sweep fixes it for the whole dataset.

use std::sync::Arc;

use arrow_schema::{DataType, SchemaRef};

use super::Table;
use crate::record::SweptValue;

/// The Arrow type of a swept column, fixed for the whole dataset.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SweptType {
    /// int64.
    Int,
    /// float64.
    Float,
    /// bool.
    Bool,
    /// utf8.
    Str,
}

impl SweptType {
    /// The type a value was swept as.
    pub fn of(v: &SweptValue) -> Self {
        match v {
            SweptValue::Int(_) => SweptType::Int,
            SweptValue::Float(_) => SweptType::Float,
            SweptValue::Bool(_) => SweptType::Bool,
            SweptValue::Str(_) => SweptType::Str,
        }
    }

    /// The Arrow type of the column.
    pub fn data_type(self) -> DataType {
        match self {
            SweptType::Int => DataType::Int64,
            SweptType::Float => DataType::Float64,
            SweptType::Bool => DataType::Boolean,
            SweptType::Str => DataType::Utf8,
        }
    }
}

/// The swept columns as (dotted key, Arrow type), the form [`Table::schema`] takes.
pub(super) fn swept_fields(swept: &[(String, SweptType)]) -> Vec<(String, DataType)> {
    swept
        .iter()
        .map(|(k, t)| (k.clone(), t.data_type()))
        .collect()
}

/// The schema of a table (for `runs`, with the given swept columns; other tables have none).
pub fn schema(table: Table, swept: &[(String, SweptType)]) -> SchemaRef {
    let swept = if table == Table::Runs {
        swept_fields(swept)
    } else {
        Vec::new()
    };
    Arc::new(table.schema(&swept))
}

#[cfg(test)]
mod tests {
    use super::super::writer::tests::{row, tmpdir};
    use super::super::{DatasetWriter, file_schema, table_files};
    use super::*;
    use crate::record::{EventRow, MeasurementRow, RunRecord, SegmentRow, SeriesRow, TrackRow};

    /// docs/CONTRACT.md, the contract the files are held to.
    const CONTRACT: &str =
        include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/CONTRACT.md"));

    fn record(swept: Vec<(String, SweptValue)>) -> RunRecord {
        let run = row("cccccccccccccccc", swept);
        RunRecord {
            segments: vec![SegmentRow {
                run_id: run.run_id.clone(),
                segment: "start".into(),
                t_enter_s: 0.0,
                t_exit_s: 1.0,
                m1_max_m: 0.2,
                m1_mean_m: 0.1,
                broke: false,
                m1_intact_max_m: Some(0.2),
                m1_intact_mean_m: None,
                intact_samples: 10,
                break_onsets: 0,
            }],
            measurements: vec![MeasurementRow {
                run_id: run.run_id.clone(),
                sensor: "ir".into(),
                observer: 0,
                target: 1,
                t_s: 0.5,
                detected: true,
                true_range_m: 1.0,
                true_bearing_deg: 10.0,
                true_elevation_deg: 0.0,
                true_rel_yaw_deg: 180.0,
                meas_range_m: 1.1,
                meas_bearing_deg: 11.0,
                meas_elevation_deg: 0.5,
                meas_rel_yaw_deg: None,
                err_range_m: 0.1,
                err_bearing_deg: 1.0,
                err_elevation_deg: 0.5,
                err_rel_yaw_deg: None,
                err_pos_m: 0.2,
                err_vel_mps: Some(0.1),
                latency_s: 0.01,
                pose: 3,
                target_roll_deg: 0.0,
                target_pitch_deg: 0.0,
            }],
            series: vec![SeriesRow {
                run_id: run.run_id.clone(),
                t_s: 0.0,
                uav: 0,
                x_m: 0.0,
                y_m: 0.0,
                z_m: 1.0,
                yaw_deg: 0.0,
                vx_mps: 0.0,
                vy_mps: 0.0,
                vz_mps: 0.0,
                est_z_m: 1.0,
                est_vx_l_mps: 0.0,
                est_vy_l_mps: 0.0,
                cmd_ax_l_mps2: 0.0,
                cmd_ay_l_mps2: 0.0,
                cmd_yaw_rate_dps: 0.0,
                mode: "formation".into(),
                n_tracked: 1,
                m1_m: 0.1,
                aperture_deg: f64::NAN,
                aperture_des_deg: f64::NAN,
                bearing_j_deg: f64::NAN,
                bearing_k_deg: f64::NAN,
                est_fx_deg: f64::NAN,
                ext_cx_m: f64::NAN,
                ext_cy_m: f64::NAN,
                ext_heading_deg: f64::NAN,
            }],
            tracks: vec![TrackRow {
                run_id: run.run_id.clone(),
                t_s: 0.0,
                uav: 0,
                target: 1,
                tracked: true,
                detectable: true,
                est_rel_pos_l: [1.0, 0.0, 0.0],
                est_rel_yaw_deg: 0.0,
            }],
            events: vec![EventRow {
                run_id: run.run_id.clone(),
                t_s: 0.0,
                uav: -1,
                source: "metrics",
                event: "break".into(),
            }],
            run: Some(run),
        }
    }

    /// The schema of every written file is the table's definition, and the contract's column
    /// table says the same (names, order, types, nullability; no schema metadata).
    #[test]
    fn written_schema_is_the_definition_and_the_contract() {
        let dir = tmpdir("contract");
        let swept = vec![
            ("formation.n_uav".to_string(), SweptType::Int),
            ("uncertainty.psi_b_deg".to_string(), SweptType::Float),
            ("control.fov_constraints".to_string(), SweptType::Bool),
            ("steering.mode".to_string(), SweptType::Str),
        ];
        let values = vec![
            ("formation.n_uav".to_string(), SweptValue::Int(4)),
            ("uncertainty.psi_b_deg".to_string(), SweptValue::Float(5.0)),
            (
                "control.fov_constraints".to_string(),
                SweptValue::Bool(true),
            ),
            (
                "steering.mode".to_string(),
                SweptValue::Str("leader_follower".into()),
            ),
        ];
        let mut w = DatasetWriter::create(&dir, "t", swept.clone()).unwrap();
        w.push(record(values)).unwrap();
        w.finish().unwrap();
        for table in Table::ALL {
            let files = table_files(&dir, table).unwrap();
            assert_eq!(files.len(), 1, "{table:?}");
            let written = file_schema(&files[0]).unwrap();
            let swept_here = if table == Table::Runs {
                swept_fields(&swept)
            } else {
                Vec::new()
            };
            assert_eq!(
                *written,
                table.schema(&swept_here),
                "{table:?} vs definition"
            );
            assert_eq!(
                schema(table, &swept),
                written,
                "{table:?} vs output::schema"
            );
            let contract =
                analysis::schema::contract::schema(CONTRACT, table, &swept_here).unwrap();
            assert_eq!(*written, contract, "{table:?} vs docs/CONTRACT.md");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
