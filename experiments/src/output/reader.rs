//! Reading a dataset back: the final files of a table, a file's schema, `(run_id, status)` pairs
//! (for `--resume`), and whole `runs` rows (for tests and `--retry-failed`), with the columns
//! named by their definitions ([`analysis::schema`]).

use std::fs::{self, File};
use std::io;
use std::path::{Path, PathBuf};

use analysis::schema::{Column, runs as rc};
use arrow_array::{
    Array, ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray, UInt64Array,
};
use arrow_schema::SchemaRef;
use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

use super::{OutputError, Table};
use crate::record::{RunRow, RunStatus, SweptValue};

/// The final (non-hidden) Parquet files of a table, sorted by name.
pub fn table_files(dir: &Path, table: Table) -> Result<Vec<PathBuf>, OutputError> {
    let d = dir.join(table.dir_name());
    let entries = match fs::read_dir(&d) {
        Ok(e) => e,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => {
            return Err(OutputError::Read {
                path: d,
                message: e.to_string(),
            });
        }
    };
    let mut files: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            let name = p
                .file_name()
                .map(|n| n.to_string_lossy())
                .unwrap_or_default();
            !name.starts_with('.') && name.ends_with(".parquet")
        })
        .collect();
    files.sort();
    Ok(files)
}

/// The batches of one file, all columns or only `columns`.
pub(super) fn read_file(
    path: &Path,
    columns: Option<&[&Column]>,
) -> Result<Vec<RecordBatch>, OutputError> {
    let err = |message: String| OutputError::Read {
        path: path.to_owned(),
        message,
    };
    let file = File::open(path).map_err(|e| err(e.to_string()))?;
    let mut builder =
        ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| err(e.to_string()))?;
    if let Some(cols) = columns {
        // By root index, not by name: swept column names contain dots, which
        // `ProjectionMask::columns` would read as nesting.
        let schema = builder.schema().clone();
        let idx = cols
            .iter()
            .map(|c| {
                schema
                    .index_of(c.name)
                    .map_err(|_| err(format!("no column `{}`", c.name)))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mask = ProjectionMask::roots(builder.parquet_schema(), idx);
        builder = builder.with_projection(mask);
    }
    let reader = builder.build().map_err(|e| err(e.to_string()))?;
    reader
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| err(e.to_string()))
}

/// Every record batch of a table, file by file in name order.
pub fn read_table(dir: &Path, table: Table) -> Result<Vec<RecordBatch>, OutputError> {
    let mut out = Vec::new();
    for f in table_files(dir, table)? {
        out.extend(read_file(&f, None)?);
    }
    Ok(out)
}

/// `(run_id, status)` of every row in `DIR/runs/` (for `--resume`). A file that does not read
/// back is an error naming it.
pub fn read_run_ids(dir: &Path) -> Result<Vec<(String, String)>, OutputError> {
    let mut out = Vec::new();
    for f in table_files(dir, Table::Runs)? {
        out.extend(read_run_ids_in(&f)?);
    }
    Ok(out)
}

/// `(run_id, status)` of every row of one `runs` file.
pub fn read_run_ids_in(path: &Path) -> Result<Vec<(String, String)>, OutputError> {
    let mut out = Vec::new();
    for b in read_file(path, Some(&[&rc::RUN_ID, &rc::STATUS]))? {
        let ids = column::<StringArray>(&b, &rc::RUN_ID, path)?;
        let st = column::<StringArray>(&b, &rc::STATUS, path)?;
        for i in 0..b.num_rows() {
            out.push((ids.value(i).to_string(), st.value(i).to_string()));
        }
    }
    Ok(out)
}

/// The sweep fingerprint in a Parquet file's key-value metadata (`None` when the file has none
/// or does not read).
pub fn file_fingerprint(path: &Path) -> Option<String> {
    let file = File::open(path).ok()?;
    let b = ParquetRecordBatchReaderBuilder::try_new(file).ok()?;
    b.metadata()
        .file_metadata()
        .key_value_metadata()?
        .iter()
        .find(|k| k.key == super::FINGERPRINT_KEY)?
        .value
        .clone()
}

/// The Arrow schema of a Parquet file, read from its footer only.
pub fn file_schema(path: &Path) -> Result<SchemaRef, OutputError> {
    let err = |message: String| OutputError::Read {
        path: path.to_owned(),
        message,
    };
    let file = File::open(path).map_err(|e| err(e.to_string()))?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| err(e.to_string()))?;
    Ok(builder.schema().clone())
}

/// Column `c` of `b` as an `A`, or a read error naming `path`.
pub(super) fn column<'a, A: Array + 'static>(
    b: &'a RecordBatch,
    c: &Column,
    path: &Path,
) -> Result<&'a A, OutputError> {
    b.column_by_name(c.name)
        .and_then(|a| a.as_any().downcast_ref::<A>())
        .ok_or_else(|| OutputError::Read {
            path: path.to_owned(),
            message: format!(
                "column `{}` is missing or not {}",
                c.name,
                std::any::type_name::<A>()
            ),
        })
}

/// Every `runs` row of a dataset, read back into [`RunRow`]s (columns that are not fixed
/// `runs` columns become the row's swept values, in file order).
pub fn read_runs(dir: &Path) -> Result<Vec<RunRow>, OutputError> {
    let mut out = Vec::new();
    for f in table_files(dir, Table::Runs)? {
        for b in read_file(&f, None)? {
            out.extend(batch_to_runs(&b, &f)?);
        }
    }
    Ok(out)
}

fn batch_to_runs(b: &RecordBatch, f: &Path) -> Result<Vec<RunRow>, OutputError> {
    let s = |c| column::<StringArray>(b, c, f);
    let f64c = |c| column::<Float64Array>(b, c, f);
    let i64c = |c| column::<Int64Array>(b, c, f);
    let boolc = |c| column::<BooleanArray>(b, c, f);
    let (run_id, sweep, scenario) = (s(&rc::RUN_ID)?, s(&rc::SWEEP)?, s(&rc::SCENARIO)?);
    let seed = column::<UInt64Array>(b, &rc::SEED, f)?;
    let (steering, sensor, course) = (s(&rc::STEERING)?, s(&rc::SENSOR)?, s(&rc::COURSE)?);
    let (status, error, ev, cfg) = (
        s(&rc::STATUS)?,
        s(&rc::ERROR)?,
        s(&rc::ENGINE_VERSION)?,
        s(&rc::CONFIG_TOML)?,
    );
    let (n_uav, m1_samples, collisions) = (
        i64c(&rc::N_UAV)?,
        i64c(&rc::M1_SAMPLES)?,
        i64c(&rc::COLLISIONS)?,
    );
    let (psi, m1max, m1mean, m1final, m1std) = (
        f64c(&rc::PSI_B_DEG)?,
        f64c(&rc::M1_MAX_M)?,
        f64c(&rc::M1_MEAN_M)?,
        f64c(&rc::M1_FINAL_M)?,
        f64c(&rc::M1_STD_M)?,
    );
    let (inview, conn) = (
        f64c(&rc::EDGES_IN_VIEW_FRAC)?,
        f64c(&rc::SENSING_CONNECTED_FRAC)?,
    );
    // The follow columns are an addition: an older dataset without them reads them as null.
    let follow = |c| column::<Float64Array>(b, c, f).ok();
    let (fsr, ftr, fse, fte) = (
        follow(&rc::FOLLOW_SPEED_RATIO),
        follow(&rc::FOLLOW_TURN_RATIO),
        follow(&rc::FOLLOW_SPEED_ERR_MPS),
        follow(&rc::FOLLOW_TURN_ERR_DPS),
    );
    // The IR channel columns are an addition: an older dataset without them reads as 0 / null.
    let ir_i = |c| column::<Int64Array>(b, c, f).ok();
    let (isc, isch, iun, icc) = (
        ir_i(&rc::IR_SLOT_COLLISIONS),
        ir_i(&rc::IR_SLOT_CHANGES),
        ir_i(&rc::IR_UNHEARD),
        ir_i(&rc::IR_CODE_CLASHES),
    );
    let (irr, ist) = (follow(&rc::IR_REPORT_RATE_HZ), follow(&rc::IR_SETTLED_S));
    // The contact, thesis-window and break-rule columns are an addition (issue 23): an older
    // dataset reads them as 0 / null / its own `broke` and `m2_fail`.
    let opt_s = |c| column::<StringArray>(b, c, f).ok();
    let opt_b = |c| column::<BooleanArray>(b, c, f).ok();
    let (crashes, speeds, bseg) = (
        ir_i(&rc::CRASHES),
        opt_s(&rc::CONTACT_SPEEDS_MPS),
        opt_s(&rc::BREAK_SEGMENT),
    );
    let (smax, smean, sstd, sn) = (
        follow(&rc::M1_STEER_MAX_M),
        follow(&rc::M1_STEER_MEAN_M),
        follow(&rc::M1_STEER_STD_M),
        ir_i(&rc::M1_STEER_SAMPLES),
    );
    let (be, me, bl, ml) = (
        opt_b(&rc::BROKE_EDGE),
        opt_b(&rc::M2_FAIL_EDGE),
        opt_b(&rc::BROKE_LAW),
        opt_b(&rc::M2_FAIL_LAW),
    );
    let (ttb, sim, wall, rate) = (
        f64c(&rc::TIME_TO_BREAK_S)?,
        f64c(&rc::SIM_TIME_S)?,
        f64c(&rc::WALL_TIME_S)?,
        f64c(&rc::RATE_HZ)?,
    );
    let (fov, broke, rec, m2) = (
        boolc(&rc::FOV_CONTROL)?,
        boolc(&rc::BROKE)?,
        boolc(&rc::RECOVERED)?,
        boolc(&rc::M2_FAIL)?,
    );
    let schema = b.schema();
    let swept_cols: Vec<(String, ArrayRef)> = schema
        .fields()
        .iter()
        .zip(b.columns())
        .filter(|(fld, _)| !rc::is_fixed(fld.name()))
        .map(|(fld, c)| (fld.name().clone(), c.clone()))
        .collect();
    let mut rows = Vec::with_capacity(b.num_rows());
    for i in 0..b.num_rows() {
        let status = match status.value(i) {
            "ok" => RunStatus::Ok,
            "diverged" => RunStatus::Diverged,
            "panicked" => RunStatus::Panicked,
            other => {
                return Err(OutputError::Read {
                    path: f.to_owned(),
                    message: format!("unknown status `{other}`"),
                });
            }
        };
        let mut swept = Vec::with_capacity(swept_cols.len());
        for (name, c) in &swept_cols {
            let any = c.as_any();
            let v = if let Some(a) = any.downcast_ref::<Int64Array>() {
                SweptValue::Int(a.value(i))
            } else if let Some(a) = any.downcast_ref::<Float64Array>() {
                SweptValue::Float(a.value(i))
            } else if let Some(a) = any.downcast_ref::<BooleanArray>() {
                SweptValue::Bool(a.value(i))
            } else if let Some(a) = any.downcast_ref::<StringArray>() {
                SweptValue::Str(a.value(i).to_string())
            } else {
                return Err(OutputError::Read {
                    path: f.to_owned(),
                    message: format!("column `{name}` has an unexpected type {}", c.data_type()),
                });
            };
            swept.push((name.clone(), v));
        }
        let opt_f = |a: &Float64Array| (!a.is_null(i)).then(|| a.value(i));
        rows.push(RunRow {
            run_id: run_id.value(i).into(),
            sweep: sweep.value(i).into(),
            scenario: scenario.value(i).into(),
            seed: seed.value(i),
            n_uav: n_uav.value(i),
            psi_b_deg: psi.value(i),
            steering: steering.value(i).into(),
            sensor: sensor.value(i).into(),
            fov_control: fov.value(i),
            course: course.value(i).into(),
            m1_max_m: m1max.value(i),
            m1_mean_m: m1mean.value(i),
            m1_final_m: m1final.value(i),
            m1_std_m: m1std.value(i),
            m1_samples: m1_samples.value(i),
            broke: broke.value(i),
            recovered: rec.value(i),
            m2_fail: m2.value(i),
            time_to_break_s: opt_f(ttb),
            edges_in_view_frac: opt_f(inview),
            sensing_connected_frac: opt_f(conn),
            follow_speed_ratio: fsr.and_then(opt_f),
            follow_turn_ratio: ftr.and_then(opt_f),
            follow_speed_err_mps: fse.and_then(opt_f),
            follow_turn_err_dps: fte.and_then(opt_f),
            collisions: collisions.value(i),
            sim_time_s: sim.value(i),
            wall_time_s: wall.value(i),
            rate_hz: rate.value(i),
            ir: crate::record::IrChannelCounts {
                slot_collisions: isc.map_or(0, |a| a.value(i)),
                slot_changes: isch.map_or(0, |a| a.value(i)),
                unheard: iun.map_or(0, |a| a.value(i)),
                code_clashes: icc.map_or(0, |a| a.value(i)),
                report_rate_hz: irr.and_then(opt_f),
                settled_s: ist.and_then(opt_f),
            },
            crashes: crashes.map_or(0, |a| a.value(i)),
            contact_speeds_mps: speeds
                .and_then(|a| (!a.is_null(i)).then(|| a.value(i).to_string())),
            m1_steer_max_m: smax.and_then(opt_f),
            m1_steer_mean_m: smean.and_then(opt_f),
            m1_steer_std_m: sstd.and_then(opt_f),
            m1_steer_samples: sn.map_or(0, |a| a.value(i)),
            broke_edge: be.map_or(broke.value(i), |a| a.value(i)),
            m2_fail_edge: me.map_or(m2.value(i), |a| a.value(i)),
            broke_law: bl.map_or(broke.value(i), |a| a.value(i)),
            m2_fail_law: ml.map_or(m2.value(i), |a| a.value(i)),
            break_segment: bseg.and_then(|a| (!a.is_null(i)).then(|| a.value(i).to_string())),
            status,
            error: (!error.is_null(i)).then(|| error.value(i).to_string()),
            config_toml: cfg.value(i).into(),
            engine_version: ev.value(i).into(),
            swept,
        });
    }
    Ok(rows)
}
