//! Rows → record batches. Each batch takes its schema from the table's definition
//! ([`analysis::schema`]) and its values column by column, each pushed under the column it fills;
//! a column pushed out of the definition's order, of another type, or with a null where the
//! definition allows none is an error, so the rows written and the schema declared cannot drift
//! apart.

use std::sync::Arc;

use analysis::schema::{
    Column, events as ec, measurements as mc, runs as rc, segments as sc, series as tc,
    tracks as kc,
};
use arrow_array::{
    ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray, UInt64Array,
};
use arrow_schema::{ArrowError, SchemaRef};

use super::Table;
use super::schema::{SweptType, schema};
use crate::record::{
    EventRow, MeasurementRow, RunRow, SegmentRow, SeriesRow, SweptValue, TrackRow,
};

/// Fills a table's columns in schema order.
struct Columns {
    schema: SchemaRef,
    arrays: Vec<ArrayRef>,
    /// The first column pushed out of place.
    misplaced: Option<String>,
}

impl Columns {
    fn new(schema: SchemaRef) -> Self {
        Self {
            schema,
            arrays: Vec::new(),
            misplaced: None,
        }
    }

    fn push(&mut self, name: &str, a: ArrayRef) {
        let i = self.arrays.len();
        let expected = self.schema.fields().get(i).map(|f| f.name().as_str());
        if expected != Some(name) && self.misplaced.is_none() {
            self.misplaced = Some(format!(
                "column {i} is `{name}`, the table's definition has {expected:?} there"
            ));
        }
        self.arrays.push(a);
    }

    fn str<'a>(&mut self, c: &Column, v: impl Iterator<Item = &'a str>) {
        self.push(c.name, Arc::new(StringArray::from_iter_values(v)));
    }

    fn opt_str<'a>(&mut self, c: &Column, v: impl Iterator<Item = Option<&'a str>>) {
        self.push(c.name, Arc::new(v.collect::<StringArray>()));
    }

    fn f64(&mut self, c: &Column, v: impl Iterator<Item = f64>) {
        self.push(c.name, Arc::new(Float64Array::from_iter_values(v)));
    }

    fn opt_f64(&mut self, c: &Column, v: impl Iterator<Item = Option<f64>>) {
        self.push(c.name, Arc::new(v.collect::<Float64Array>()));
    }

    fn i64(&mut self, c: &Column, v: impl Iterator<Item = i64>) {
        self.push(c.name, Arc::new(Int64Array::from_iter_values(v)));
    }

    fn u64(&mut self, c: &Column, v: impl Iterator<Item = u64>) {
        self.push(c.name, Arc::new(UInt64Array::from_iter_values(v)));
    }

    fn bool(&mut self, c: &Column, v: impl Iterator<Item = bool>) {
        self.push(c.name, Arc::new(v.map(Some).collect::<BooleanArray>()));
    }

    /// The batch; [`RecordBatch::try_new`] checks every column's type and nulls against the
    /// schema.
    fn batch(self) -> Result<RecordBatch, ArrowError> {
        if let Some(m) = self.misplaced {
            return Err(ArrowError::SchemaError(m));
        }
        RecordBatch::try_new(self.schema, self.arrays)
    }
}

/// The swept column `key` (of type `ty`, at swept position `i`) of `rows`. Every row must carry
/// the key at that position with a value of that type; an integer in a float column is widened.
fn swept_array(
    rows: &[RunRow],
    i: usize,
    key: &str,
    ty: SweptType,
) -> Result<ArrayRef, ArrowError> {
    let value = |r: &RunRow| -> Result<SweptValue, ArrowError> {
        match r.swept.get(i) {
            Some((k, v)) if k == key => Ok(v.clone()),
            _ => Err(ArrowError::SchemaError(format!(
                "run {} has no value for swept column `{key}` at position {i}",
                r.run_id
            ))),
        }
    };
    let mismatch = |r: &RunRow, v: &SweptValue| {
        ArrowError::SchemaError(format!(
            "run {}: swept column `{key}` is {ty:?}, got {v:?}",
            r.run_id
        ))
    };
    Ok(match ty {
        SweptType::Int => Arc::new(Int64Array::from(
            rows.iter()
                .map(|r| match value(r)? {
                    SweptValue::Int(x) => Ok(x),
                    v => Err(mismatch(r, &v)),
                })
                .collect::<Result<Vec<_>, _>>()?,
        )),
        SweptType::Float => Arc::new(Float64Array::from(
            rows.iter()
                .map(|r| match value(r)? {
                    SweptValue::Float(x) => Ok(x),
                    SweptValue::Int(x) => Ok(x as f64),
                    v => Err(mismatch(r, &v)),
                })
                .collect::<Result<Vec<_>, _>>()?,
        )),
        SweptType::Bool => Arc::new(BooleanArray::from(
            rows.iter()
                .map(|r| match value(r)? {
                    SweptValue::Bool(x) => Ok(x),
                    v => Err(mismatch(r, &v)),
                })
                .collect::<Result<Vec<_>, _>>()?,
        )),
        SweptType::Str => Arc::new(StringArray::from(
            rows.iter()
                .map(|r| match value(r)? {
                    SweptValue::Str(x) => Ok(x),
                    v => Err(mismatch(r, &v)),
                })
                .collect::<Result<Vec<_>, _>>()?,
        )),
    })
}

/// The `runs` rows as a record batch with one column per swept key (named by the dotted key,
/// typed as swept). Every row must carry exactly these swept keys; an integer in a float
/// column is widened.
pub fn runs_batch(
    rows: &[RunRow],
    swept: &[(String, SweptType)],
) -> Result<RecordBatch, ArrowError> {
    let mut c = Columns::new(schema(Table::Runs, swept));
    c.str(&rc::RUN_ID, rows.iter().map(|r| r.run_id.as_str()));
    c.str(&rc::SWEEP, rows.iter().map(|r| r.sweep.as_str()));
    c.str(&rc::SCENARIO, rows.iter().map(|r| r.scenario.as_str()));
    c.u64(&rc::SEED, rows.iter().map(|r| r.seed));
    c.i64(&rc::N_UAV, rows.iter().map(|r| r.n_uav));
    c.f64(&rc::PSI_B_DEG, rows.iter().map(|r| r.psi_b_deg));
    c.str(&rc::STEERING, rows.iter().map(|r| r.steering.as_str()));
    c.str(&rc::SENSOR, rows.iter().map(|r| r.sensor.as_str()));
    c.bool(&rc::FOV_CONTROL, rows.iter().map(|r| r.fov_control));
    c.str(&rc::COURSE, rows.iter().map(|r| r.course.as_str()));
    for (i, (key, ty)) in swept.iter().enumerate() {
        c.push(key, swept_array(rows, i, key, *ty)?);
    }
    if let Some(r) = rows.iter().find(|r| r.swept.len() != swept.len()) {
        return Err(ArrowError::SchemaError(format!(
            "run {} has {} swept values, the dataset has {} swept columns",
            r.run_id,
            r.swept.len(),
            swept.len()
        )));
    }
    c.f64(&rc::M1_MAX_M, rows.iter().map(|r| r.m1_max_m));
    c.f64(&rc::M1_MEAN_M, rows.iter().map(|r| r.m1_mean_m));
    c.f64(&rc::M1_FINAL_M, rows.iter().map(|r| r.m1_final_m));
    c.f64(&rc::M1_STD_M, rows.iter().map(|r| r.m1_std_m));
    c.i64(&rc::M1_SAMPLES, rows.iter().map(|r| r.m1_samples));
    c.bool(&rc::BROKE, rows.iter().map(|r| r.broke));
    c.bool(&rc::RECOVERED, rows.iter().map(|r| r.recovered));
    c.bool(&rc::M2_FAIL, rows.iter().map(|r| r.m2_fail));
    c.opt_f64(&rc::TIME_TO_BREAK_S, rows.iter().map(|r| r.time_to_break_s));
    c.opt_f64(
        &rc::EDGES_IN_VIEW_FRAC,
        rows.iter().map(|r| r.edges_in_view_frac),
    );
    c.opt_f64(
        &rc::SENSING_CONNECTED_FRAC,
        rows.iter().map(|r| r.sensing_connected_frac),
    );
    c.opt_f64(
        &rc::FOLLOW_SPEED_RATIO,
        rows.iter().map(|r| r.follow_speed_ratio),
    );
    c.opt_f64(
        &rc::FOLLOW_TURN_RATIO,
        rows.iter().map(|r| r.follow_turn_ratio),
    );
    c.opt_f64(
        &rc::FOLLOW_SPEED_ERR_MPS,
        rows.iter().map(|r| r.follow_speed_err_mps),
    );
    c.opt_f64(
        &rc::FOLLOW_TURN_ERR_DPS,
        rows.iter().map(|r| r.follow_turn_err_dps),
    );
    c.i64(&rc::COLLISIONS, rows.iter().map(|r| r.collisions));
    c.f64(&rc::SIM_TIME_S, rows.iter().map(|r| r.sim_time_s));
    c.f64(&rc::WALL_TIME_S, rows.iter().map(|r| r.wall_time_s));
    c.f64(&rc::RATE_HZ, rows.iter().map(|r| r.rate_hz));
    c.i64(
        &rc::IR_SLOT_COLLISIONS,
        rows.iter().map(|r| r.ir.slot_collisions),
    );
    c.i64(&rc::IR_SLOT_CHANGES, rows.iter().map(|r| r.ir.slot_changes));
    c.i64(&rc::IR_UNHEARD, rows.iter().map(|r| r.ir.unheard));
    c.i64(&rc::IR_CODE_CLASHES, rows.iter().map(|r| r.ir.code_clashes));
    c.opt_f64(
        &rc::IR_REPORT_RATE_HZ,
        rows.iter().map(|r| r.ir.report_rate_hz),
    );
    c.opt_f64(&rc::IR_SETTLED_S, rows.iter().map(|r| r.ir.settled_s));
    c.i64(&rc::CRASHES, rows.iter().map(|r| r.crashes));
    c.opt_str(
        &rc::CONTACT_SPEEDS_MPS,
        rows.iter().map(|r| r.contact_speeds_mps.as_deref()),
    );
    c.opt_f64(&rc::M1_STEER_MAX_M, rows.iter().map(|r| r.m1_steer_max_m));
    c.opt_f64(&rc::M1_STEER_MEAN_M, rows.iter().map(|r| r.m1_steer_mean_m));
    c.opt_f64(&rc::M1_STEER_STD_M, rows.iter().map(|r| r.m1_steer_std_m));
    c.i64(
        &rc::M1_STEER_SAMPLES,
        rows.iter().map(|r| r.m1_steer_samples),
    );
    c.bool(&rc::BROKE_EDGE, rows.iter().map(|r| r.broke_edge));
    c.bool(&rc::M2_FAIL_EDGE, rows.iter().map(|r| r.m2_fail_edge));
    c.bool(&rc::BROKE_LAW, rows.iter().map(|r| r.broke_law));
    c.bool(&rc::M2_FAIL_LAW, rows.iter().map(|r| r.m2_fail_law));
    c.opt_str(
        &rc::BREAK_SEGMENT,
        rows.iter().map(|r| r.break_segment.as_deref()),
    );
    c.str(&rc::STATUS, rows.iter().map(|r| r.status.as_str()));
    c.opt_str(&rc::ERROR, rows.iter().map(|r| r.error.as_deref()));
    c.str(
        &rc::ENGINE_VERSION,
        rows.iter().map(|r| r.engine_version.as_str()),
    );
    c.str(
        &rc::CONFIG_TOML,
        rows.iter().map(|r| r.config_toml.as_str()),
    );
    c.batch()
}

/// The `segments` rows as a record batch.
pub fn segments_batch(rows: &[SegmentRow]) -> Result<RecordBatch, ArrowError> {
    let mut c = Columns::new(schema(Table::Segments, &[]));
    c.str(&sc::RUN_ID, rows.iter().map(|r| r.run_id.as_str()));
    c.str(&sc::SEGMENT, rows.iter().map(|r| r.segment.as_str()));
    c.f64(&sc::T_ENTER_S, rows.iter().map(|r| r.t_enter_s));
    c.f64(&sc::T_EXIT_S, rows.iter().map(|r| r.t_exit_s));
    c.f64(&sc::M1_MAX_M, rows.iter().map(|r| r.m1_max_m));
    c.f64(&sc::M1_MEAN_M, rows.iter().map(|r| r.m1_mean_m));
    c.bool(&sc::BROKE, rows.iter().map(|r| r.broke));
    c.opt_f64(&sc::M1_INTACT_MAX_M, rows.iter().map(|r| r.m1_intact_max_m));
    c.opt_f64(
        &sc::M1_INTACT_MEAN_M,
        rows.iter().map(|r| r.m1_intact_mean_m),
    );
    c.i64(&sc::INTACT_SAMPLES, rows.iter().map(|r| r.intact_samples));
    c.i64(&sc::BREAK_ONSETS, rows.iter().map(|r| r.break_onsets));
    c.batch()
}

/// The `measurements` rows as a record batch.
pub fn measurements_batch(rows: &[MeasurementRow]) -> Result<RecordBatch, ArrowError> {
    let mut c = Columns::new(schema(Table::Measurements, &[]));
    c.str(&mc::RUN_ID, rows.iter().map(|r| r.run_id.as_str()));
    c.str(&mc::SENSOR, rows.iter().map(|r| r.sensor.as_str()));
    c.i64(&mc::OBSERVER, rows.iter().map(|r| r.observer));
    c.i64(&mc::TARGET, rows.iter().map(|r| r.target));
    c.f64(&mc::T_S, rows.iter().map(|r| r.t_s));
    c.bool(&mc::DETECTED, rows.iter().map(|r| r.detected));
    c.f64(&mc::TRUE_RANGE_M, rows.iter().map(|r| r.true_range_m));
    c.f64(
        &mc::TRUE_BEARING_DEG,
        rows.iter().map(|r| r.true_bearing_deg),
    );
    c.f64(
        &mc::TRUE_ELEVATION_DEG,
        rows.iter().map(|r| r.true_elevation_deg),
    );
    c.f64(
        &mc::TRUE_REL_YAW_DEG,
        rows.iter().map(|r| r.true_rel_yaw_deg),
    );
    c.f64(&mc::MEAS_RANGE_M, rows.iter().map(|r| r.meas_range_m));
    c.f64(
        &mc::MEAS_BEARING_DEG,
        rows.iter().map(|r| r.meas_bearing_deg),
    );
    c.f64(
        &mc::MEAS_ELEVATION_DEG,
        rows.iter().map(|r| r.meas_elevation_deg),
    );
    c.opt_f64(
        &mc::MEAS_REL_YAW_DEG,
        rows.iter().map(|r| r.meas_rel_yaw_deg),
    );
    c.f64(&mc::ERR_RANGE_M, rows.iter().map(|r| r.err_range_m));
    c.f64(&mc::ERR_BEARING_DEG, rows.iter().map(|r| r.err_bearing_deg));
    c.f64(
        &mc::ERR_ELEVATION_DEG,
        rows.iter().map(|r| r.err_elevation_deg),
    );
    c.opt_f64(&mc::ERR_REL_YAW_DEG, rows.iter().map(|r| r.err_rel_yaw_deg));
    c.f64(&mc::ERR_POS_M, rows.iter().map(|r| r.err_pos_m));
    c.opt_f64(&mc::ERR_VEL_MPS, rows.iter().map(|r| r.err_vel_mps));
    c.f64(&mc::LATENCY_S, rows.iter().map(|r| r.latency_s));
    c.i64(&mc::POSE, rows.iter().map(|r| r.pose));
    c.f64(&mc::TARGET_ROLL_DEG, rows.iter().map(|r| r.target_roll_deg));
    c.f64(
        &mc::TARGET_PITCH_DEG,
        rows.iter().map(|r| r.target_pitch_deg),
    );
    c.batch()
}

/// The `series` rows as a record batch.
pub fn series_batch(rows: &[SeriesRow]) -> Result<RecordBatch, ArrowError> {
    let mut c = Columns::new(schema(Table::Series, &[]));
    c.str(&tc::RUN_ID, rows.iter().map(|r| r.run_id.as_str()));
    c.f64(&tc::T_S, rows.iter().map(|r| r.t_s));
    c.i64(&tc::UAV, rows.iter().map(|r| r.uav));
    c.f64(&tc::X_M, rows.iter().map(|r| r.x_m));
    c.f64(&tc::Y_M, rows.iter().map(|r| r.y_m));
    c.f64(&tc::Z_M, rows.iter().map(|r| r.z_m));
    c.f64(&tc::YAW_DEG, rows.iter().map(|r| r.yaw_deg));
    c.f64(&tc::VX_MPS, rows.iter().map(|r| r.vx_mps));
    c.f64(&tc::VY_MPS, rows.iter().map(|r| r.vy_mps));
    c.f64(&tc::VZ_MPS, rows.iter().map(|r| r.vz_mps));
    c.f64(&tc::EST_Z_M, rows.iter().map(|r| r.est_z_m));
    c.f64(&tc::EST_VX_L_MPS, rows.iter().map(|r| r.est_vx_l_mps));
    c.f64(&tc::EST_VY_L_MPS, rows.iter().map(|r| r.est_vy_l_mps));
    c.f64(&tc::CMD_AX_L_MPS2, rows.iter().map(|r| r.cmd_ax_l_mps2));
    c.f64(&tc::CMD_AY_L_MPS2, rows.iter().map(|r| r.cmd_ay_l_mps2));
    c.f64(
        &tc::CMD_YAW_RATE_DPS,
        rows.iter().map(|r| r.cmd_yaw_rate_dps),
    );
    c.str(&tc::MODE, rows.iter().map(|r| r.mode.as_str()));
    c.i64(&tc::N_TRACKED, rows.iter().map(|r| r.n_tracked));
    c.f64(&tc::M1_M, rows.iter().map(|r| r.m1_m));
    c.f64(&tc::APERTURE_DEG, rows.iter().map(|r| r.aperture_deg));
    c.f64(
        &tc::APERTURE_DES_DEG,
        rows.iter().map(|r| r.aperture_des_deg),
    );
    c.f64(&tc::BEARING_J_DEG, rows.iter().map(|r| r.bearing_j_deg));
    c.f64(&tc::BEARING_K_DEG, rows.iter().map(|r| r.bearing_k_deg));
    c.f64(&tc::EST_FX_DEG, rows.iter().map(|r| r.est_fx_deg));
    c.f64(&tc::EXT_CX_M, rows.iter().map(|r| r.ext_cx_m));
    c.f64(&tc::EXT_CY_M, rows.iter().map(|r| r.ext_cy_m));
    c.f64(&tc::EXT_HEADING_DEG, rows.iter().map(|r| r.ext_heading_deg));
    c.batch()
}

/// The `tracks` rows as a record batch.
pub fn tracks_batch(rows: &[TrackRow]) -> Result<RecordBatch, ArrowError> {
    let mut c = Columns::new(schema(Table::Tracks, &[]));
    c.str(&kc::RUN_ID, rows.iter().map(|r| r.run_id.as_str()));
    c.f64(&kc::T_S, rows.iter().map(|r| r.t_s));
    c.i64(&kc::UAV, rows.iter().map(|r| r.uav));
    c.i64(&kc::TARGET, rows.iter().map(|r| r.target));
    c.bool(&kc::TRACKED, rows.iter().map(|r| r.tracked));
    c.bool(&kc::DETECTABLE, rows.iter().map(|r| r.detectable));
    c.f64(&kc::EST_X_L_M, rows.iter().map(|r| r.est_rel_pos_l[0]));
    c.f64(&kc::EST_Y_L_M, rows.iter().map(|r| r.est_rel_pos_l[1]));
    c.f64(&kc::EST_Z_L_M, rows.iter().map(|r| r.est_rel_pos_l[2]));
    c.f64(&kc::EST_REL_YAW_DEG, rows.iter().map(|r| r.est_rel_yaw_deg));
    c.batch()
}

/// The `events` rows as a record batch.
pub fn events_batch(rows: &[EventRow]) -> Result<RecordBatch, ArrowError> {
    let mut c = Columns::new(schema(Table::Events, &[]));
    c.str(&ec::RUN_ID, rows.iter().map(|r| r.run_id.as_str()));
    c.f64(&ec::T_S, rows.iter().map(|r| r.t_s));
    c.i64(&ec::UAV, rows.iter().map(|r| r.uav));
    c.str(&ec::SOURCE, rows.iter().map(|r| r.source));
    c.str(&ec::EVENT, rows.iter().map(|r| r.event.as_str()));
    c.batch()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_column_out_of_the_definitions_order_is_refused() {
        let mut c = Columns::new(schema(Table::Segments, &[]));
        c.str(&sc::RUN_ID, ["a"].into_iter());
        c.f64(&sc::T_ENTER_S, [0.0].into_iter());
        let e = c.batch().unwrap_err().to_string();
        assert!(e.contains("column 1 is `t_enter_s`"), "{e}");
    }
}
