//! The result dataset on disk (CONTRACT.md "Output dataset"): Arrow schemas of the `runs`,
//! `segments`, `measurements` and `series` tables, a batching [`DatasetWriter`] that writes each
//! Parquet file atomically (hidden temporary name → fsync → rename → fsync of the directory),
//! atomic JSON files (manifests), and readers for tests, `--resume` and `report`.
//!
//! Schemas are derived from the row-to-batch functions themselves (an empty batch's schema), so
//! what is written and what is declared cannot drift apart, and every file of a dataset has the
//! same schema, nullable columns included.

use std::fs::{self, File};
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{
    Array, ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray, UInt64Array,
};
use arrow_schema::{ArrowError, DataType, Field, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::Compression;
use parquet::errors::ParquetError;
use parquet::file::properties::WriterProperties;

use crate::record::{
    MeasurementRow, RunRecord, RunRow, RunStatus, SegmentRow, SeriesRow, SweptValue,
};

/// The four tables of a dataset, each in its own sub-directory of DIR.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Table {
    /// `DIR/runs/`: one row per run.
    Runs,
    /// `DIR/segments/`: one row per (run, course segment).
    Segments,
    /// `DIR/measurements/`: one row per sensor measurement (characterisation scenarios).
    Measurements,
    /// `DIR/series/`: decimated time series per (run, uav).
    Series,
}

impl Table {
    /// Every table.
    pub const ALL: [Table; 4] = [
        Table::Runs,
        Table::Segments,
        Table::Measurements,
        Table::Series,
    ];

    /// The sub-directory name (also the table's name).
    pub fn dir_name(self) -> &'static str {
        match self {
            Table::Runs => "runs",
            Table::Segments => "segments",
            Table::Measurements => "measurements",
            Table::Series => "series",
        }
    }
}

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

/// Writing or reading a dataset failed. Every variant names the path.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// A file-system operation failed.
    #[error("cannot write {}: {source}{}", path.display(), disk_full_hint(source))]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// Encoding a Parquet file failed.
    #[error("cannot write Parquet file {}: {source}{}", path.display(), parquet_hint(source))]
    Parquet {
        /// The final file name.
        path: PathBuf,
        /// Why.
        source: ParquetError,
    },
    /// Building a record batch failed (a bug: rows and schema disagree).
    #[error("cannot build the {table} table for {}: {source}", path.display())]
    Arrow {
        /// The table's directory.
        path: PathBuf,
        /// Table name.
        table: &'static str,
        /// Why.
        source: ArrowError,
    },
    /// A row does not fit the dataset's schema.
    #[error("row of run {run_id} does not fit the dataset in {}: {message}", path.display())]
    Schema {
        /// The dataset directory.
        path: PathBuf,
        /// The run.
        run_id: String,
        /// What differs.
        message: String,
    },
    /// A file could not be read back.
    #[error("cannot read {}: {message}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
}

fn disk_full_hint(e: &io::Error) -> &'static str {
    if e.kind() == io::ErrorKind::StorageFull || e.raw_os_error() == Some(28) {
        " (the disk is full: free space, then re-run with --resume where available)"
    } else {
        ""
    }
}

/// The Parquet writer sometimes reports an I/O failure as text; recognise a full disk there too.
fn parquet_hint(e: &ParquetError) -> &'static str {
    let t = e.to_string();
    if t.contains("os error 28") || t.contains("No space left") {
        " (the disk is full: free space, then re-run with --resume where available)"
    } else {
        ""
    }
}

fn io_err(path: &Path) -> impl FnOnce(io::Error) -> OutputError + '_ {
    move |source| OutputError::Io {
        path: path.to_owned(),
        source,
    }
}

// ---------------------------------------------------------------------------------------------
// Rows → record batches. Each table's schema is its empty batch's schema.

/// Accumulates (field, array) pairs in column order.
struct Columns {
    fields: Vec<Field>,
    arrays: Vec<ArrayRef>,
}

impl Columns {
    fn new() -> Self {
        Self {
            fields: Vec::new(),
            arrays: Vec::new(),
        }
    }

    fn push(&mut self, name: &str, nullable: bool, a: ArrayRef) {
        self.fields
            .push(Field::new(name, a.data_type().clone(), nullable));
        self.arrays.push(a);
    }

    fn str<'a>(&mut self, name: &str, v: impl Iterator<Item = &'a str>) {
        self.push(name, false, Arc::new(StringArray::from_iter_values(v)));
    }

    fn opt_str<'a>(&mut self, name: &str, v: impl Iterator<Item = Option<&'a str>>) {
        self.push(name, true, Arc::new(v.collect::<StringArray>()));
    }

    fn f64(&mut self, name: &str, v: impl Iterator<Item = f64>) {
        self.push(name, false, Arc::new(Float64Array::from_iter_values(v)));
    }

    fn opt_f64(&mut self, name: &str, v: impl Iterator<Item = Option<f64>>) {
        self.push(name, true, Arc::new(v.collect::<Float64Array>()));
    }

    fn i64(&mut self, name: &str, v: impl Iterator<Item = i64>) {
        self.push(name, false, Arc::new(Int64Array::from_iter_values(v)));
    }

    fn u64(&mut self, name: &str, v: impl Iterator<Item = u64>) {
        self.push(name, false, Arc::new(UInt64Array::from_iter_values(v)));
    }

    fn bool(&mut self, name: &str, v: impl Iterator<Item = bool>) {
        self.push(name, false, Arc::new(v.map(Some).collect::<BooleanArray>()));
    }

    fn batch(self) -> Result<RecordBatch, ArrowError> {
        RecordBatch::try_new(Arc::new(Schema::new(self.fields)), self.arrays)
    }
}

/// Names of the fixed `runs` columns, in order (swept columns come after `course`).
pub const RUN_COLUMNS: &[&str] = &[
    "run_id",
    "sweep",
    "scenario",
    "seed",
    "n_uav",
    "psi_b_deg",
    "steering",
    "sensor",
    "fov_control",
    "course",
    "m1_max_m",
    "m1_mean_m",
    "m1_final_m",
    "m1_std_m",
    "m1_samples",
    "broke",
    "recovered",
    "m2_fail",
    "time_to_break_s",
    "edges_in_view_frac",
    "sensing_connected_frac",
    "collisions",
    "sim_time_s",
    "wall_time_s",
    "rate_hz",
    "status",
    "error",
    "engine_version",
    "config_toml",
];

/// The `runs` rows as a record batch with one column per swept key (named by the dotted key,
/// typed as swept). Every row must carry exactly these swept keys; an integer in a float
/// column is widened.
pub fn runs_batch(
    rows: &[RunRow],
    swept: &[(String, SweptType)],
) -> Result<RecordBatch, ArrowError> {
    let mut c = Columns::new();
    c.str("run_id", rows.iter().map(|r| r.run_id.as_str()));
    c.str("sweep", rows.iter().map(|r| r.sweep.as_str()));
    c.str("scenario", rows.iter().map(|r| r.scenario.as_str()));
    c.u64("seed", rows.iter().map(|r| r.seed));
    c.i64("n_uav", rows.iter().map(|r| r.n_uav));
    c.f64("psi_b_deg", rows.iter().map(|r| r.psi_b_deg));
    c.str("steering", rows.iter().map(|r| r.steering.as_str()));
    c.str("sensor", rows.iter().map(|r| r.sensor.as_str()));
    c.bool("fov_control", rows.iter().map(|r| r.fov_control));
    c.str("course", rows.iter().map(|r| r.course.as_str()));
    for (i, (key, ty)) in swept.iter().enumerate() {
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
        let array: ArrayRef = match ty {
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
        };
        c.push(key, false, array);
    }
    if let Some(r) = rows.iter().find(|r| r.swept.len() != swept.len()) {
        return Err(ArrowError::SchemaError(format!(
            "run {} has {} swept values, the dataset has {} swept columns",
            r.run_id,
            r.swept.len(),
            swept.len()
        )));
    }
    c.f64("m1_max_m", rows.iter().map(|r| r.m1_max_m));
    c.f64("m1_mean_m", rows.iter().map(|r| r.m1_mean_m));
    c.f64("m1_final_m", rows.iter().map(|r| r.m1_final_m));
    c.f64("m1_std_m", rows.iter().map(|r| r.m1_std_m));
    c.i64("m1_samples", rows.iter().map(|r| r.m1_samples));
    c.bool("broke", rows.iter().map(|r| r.broke));
    c.bool("recovered", rows.iter().map(|r| r.recovered));
    c.bool("m2_fail", rows.iter().map(|r| r.m2_fail));
    c.opt_f64("time_to_break_s", rows.iter().map(|r| r.time_to_break_s));
    c.opt_f64(
        "edges_in_view_frac",
        rows.iter().map(|r| r.edges_in_view_frac),
    );
    c.opt_f64(
        "sensing_connected_frac",
        rows.iter().map(|r| r.sensing_connected_frac),
    );
    c.i64("collisions", rows.iter().map(|r| r.collisions));
    c.f64("sim_time_s", rows.iter().map(|r| r.sim_time_s));
    c.f64("wall_time_s", rows.iter().map(|r| r.wall_time_s));
    c.f64("rate_hz", rows.iter().map(|r| r.rate_hz));
    c.str("status", rows.iter().map(|r| r.status.as_str()));
    c.opt_str("error", rows.iter().map(|r| r.error.as_deref()));
    c.str(
        "engine_version",
        rows.iter().map(|r| r.engine_version.as_str()),
    );
    c.str("config_toml", rows.iter().map(|r| r.config_toml.as_str()));
    c.batch()
}

/// The `segments` rows as a record batch.
pub fn segments_batch(rows: &[SegmentRow]) -> Result<RecordBatch, ArrowError> {
    let mut c = Columns::new();
    c.str("run_id", rows.iter().map(|r| r.run_id.as_str()));
    c.str("segment", rows.iter().map(|r| r.segment.as_str()));
    c.f64("t_enter_s", rows.iter().map(|r| r.t_enter_s));
    c.f64("t_exit_s", rows.iter().map(|r| r.t_exit_s));
    c.f64("m1_max_m", rows.iter().map(|r| r.m1_max_m));
    c.f64("m1_mean_m", rows.iter().map(|r| r.m1_mean_m));
    c.bool("broke", rows.iter().map(|r| r.broke));
    c.batch()
}

/// The `measurements` rows as a record batch.
pub fn measurements_batch(rows: &[MeasurementRow]) -> Result<RecordBatch, ArrowError> {
    let mut c = Columns::new();
    c.str("run_id", rows.iter().map(|r| r.run_id.as_str()));
    c.str("sensor", rows.iter().map(|r| r.sensor.as_str()));
    c.i64("observer", rows.iter().map(|r| r.observer));
    c.i64("target", rows.iter().map(|r| r.target));
    c.f64("t_s", rows.iter().map(|r| r.t_s));
    c.bool("detected", rows.iter().map(|r| r.detected));
    c.f64("true_range_m", rows.iter().map(|r| r.true_range_m));
    c.f64("true_bearing_deg", rows.iter().map(|r| r.true_bearing_deg));
    c.f64(
        "true_elevation_deg",
        rows.iter().map(|r| r.true_elevation_deg),
    );
    c.f64("true_rel_yaw_deg", rows.iter().map(|r| r.true_rel_yaw_deg));
    c.f64("meas_range_m", rows.iter().map(|r| r.meas_range_m));
    c.f64("meas_bearing_deg", rows.iter().map(|r| r.meas_bearing_deg));
    c.f64(
        "meas_elevation_deg",
        rows.iter().map(|r| r.meas_elevation_deg),
    );
    c.opt_f64("meas_rel_yaw_deg", rows.iter().map(|r| r.meas_rel_yaw_deg));
    c.f64("err_range_m", rows.iter().map(|r| r.err_range_m));
    c.f64("err_bearing_deg", rows.iter().map(|r| r.err_bearing_deg));
    c.f64(
        "err_elevation_deg",
        rows.iter().map(|r| r.err_elevation_deg),
    );
    c.opt_f64("err_rel_yaw_deg", rows.iter().map(|r| r.err_rel_yaw_deg));
    c.f64("err_pos_m", rows.iter().map(|r| r.err_pos_m));
    c.opt_f64("err_vel_mps", rows.iter().map(|r| r.err_vel_mps));
    c.f64("latency_s", rows.iter().map(|r| r.latency_s));
    c.i64("pose", rows.iter().map(|r| r.pose));
    c.f64("target_roll_deg", rows.iter().map(|r| r.target_roll_deg));
    c.f64("target_pitch_deg", rows.iter().map(|r| r.target_pitch_deg));
    c.batch()
}

/// The `series` rows as a record batch.
pub fn series_batch(rows: &[SeriesRow]) -> Result<RecordBatch, ArrowError> {
    let mut c = Columns::new();
    c.str("run_id", rows.iter().map(|r| r.run_id.as_str()));
    c.f64("t_s", rows.iter().map(|r| r.t_s));
    c.i64("uav", rows.iter().map(|r| r.uav));
    c.f64("x_m", rows.iter().map(|r| r.x_m));
    c.f64("y_m", rows.iter().map(|r| r.y_m));
    c.f64("z_m", rows.iter().map(|r| r.z_m));
    c.f64("yaw_deg", rows.iter().map(|r| r.yaw_deg));
    c.f64("vx_mps", rows.iter().map(|r| r.vx_mps));
    c.f64("vy_mps", rows.iter().map(|r| r.vy_mps));
    c.f64("vz_mps", rows.iter().map(|r| r.vz_mps));
    c.f64("est_z_m", rows.iter().map(|r| r.est_z_m));
    c.f64("est_vx_l_mps", rows.iter().map(|r| r.est_vx_l_mps));
    c.f64("est_vy_l_mps", rows.iter().map(|r| r.est_vy_l_mps));
    c.f64("cmd_ax_l_mps2", rows.iter().map(|r| r.cmd_ax_l_mps2));
    c.f64("cmd_ay_l_mps2", rows.iter().map(|r| r.cmd_ay_l_mps2));
    c.f64("cmd_yaw_rate_dps", rows.iter().map(|r| r.cmd_yaw_rate_dps));
    c.str("mode", rows.iter().map(|r| r.mode.as_str()));
    c.i64("n_tracked", rows.iter().map(|r| r.n_tracked));
    c.f64("m1_m", rows.iter().map(|r| r.m1_m));
    c.f64("aperture_deg", rows.iter().map(|r| r.aperture_deg));
    c.f64("aperture_des_deg", rows.iter().map(|r| r.aperture_des_deg));
    c.f64("bearing_j_deg", rows.iter().map(|r| r.bearing_j_deg));
    c.f64("bearing_k_deg", rows.iter().map(|r| r.bearing_k_deg));
    c.f64("est_fx_deg", rows.iter().map(|r| r.est_fx_deg));
    c.f64("ext_cx_m", rows.iter().map(|r| r.ext_cx_m));
    c.f64("ext_cy_m", rows.iter().map(|r| r.ext_cy_m));
    c.f64("ext_heading_deg", rows.iter().map(|r| r.ext_heading_deg));
    c.batch()
}

/// The schema of a table (for `runs`, with the given swept columns).
pub fn schema(table: Table, swept: &[(String, SweptType)]) -> SchemaRef {
    let b = match table {
        Table::Runs => runs_batch(&[], swept),
        Table::Segments => segments_batch(&[]),
        Table::Measurements => measurements_batch(&[]),
        Table::Series => series_batch(&[]),
    };
    b.expect("an empty batch always matches its schema")
        .schema()
}

// ---------------------------------------------------------------------------------------------
// Atomic files.

/// Writes a file atomically: `write` fills a hidden temporary file in the same directory
/// (`.tmp-<name>-<pid>`), which is fsync'd and renamed over `path`, then the directory is
/// fsync'd so the rename survives a crash. On any error the temporary file is removed and
/// nothing appears under `path`.
pub fn write_atomic<E>(
    path: &Path,
    write: impl FnOnce(File) -> Result<File, E>,
    wrap: impl FnOnce(E) -> OutputError,
) -> Result<(), OutputError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".tmp-{name}-{}", std::process::id()));
    let result = (|| {
        let file = File::create(&tmp).map_err(io_err(&tmp))?;
        let file = write(file).map_err(wrap)?;
        file.sync_all().map_err(io_err(&tmp))?;
        drop(file);
        fs::rename(&tmp, path).map_err(io_err(path))?;
        sync_dir(dir)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Writes bytes atomically (manifests, `_SUCCESS`).
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let p = path.to_owned();
    write_atomic(
        path,
        |mut f| f.write_all(bytes).map(|_| f),
        |source| OutputError::Io { path: p, source },
    )
}

fn sync_dir(dir: &Path) -> Result<(), OutputError> {
    // Directories can be opened and fsync'd on Unix; elsewhere this is best effort.
    #[cfg(unix)]
    {
        File::open(dir)
            .and_then(|d| d.sync_all())
            .map_err(io_err(dir))?;
    }
    #[cfg(not(unix))]
    let _ = dir;
    Ok(())
}

/// Writes one record batch as a Snappy-compressed Parquet file, atomically.
pub fn write_parquet(path: &Path, batch: &RecordBatch) -> Result<(), OutputError> {
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .build();
    let p = path.to_owned();
    write_atomic(
        path,
        |file| {
            let mut w = ArrowWriter::try_new(file, batch.schema(), Some(props))?;
            w.write(batch)?;
            w.into_inner()
        },
        |source| match source {
            ParquetError::External(e) => match e.downcast::<io::Error>() {
                Ok(source) => OutputError::Io {
                    path: p,
                    source: *source,
                },
                Err(e) => OutputError::Parquet {
                    path: p,
                    source: ParquetError::External(e),
                },
            },
            source => OutputError::Parquet { path: p, source },
        },
    )
}

// ---------------------------------------------------------------------------------------------
// The batching writer.

/// Writes a dataset in batches: rows are buffered by [`push`](Self::push) and
/// [`flush`](Self::flush) writes one file per table that has pending rows, named
/// `DIR/<table>/<prefix>-<NNNNNN>.parquet` with one batch number shared by the tables. Numbers
/// continue after files already present with the same prefix, so nothing is overwritten.
#[derive(Debug)]
pub struct DatasetWriter {
    dir: PathBuf,
    prefix: String,
    swept: Vec<(String, SweptType)>,
    runs: Vec<RunRow>,
    segments: Vec<SegmentRow>,
    measurements: Vec<MeasurementRow>,
    series: Vec<SeriesRow>,
    next_batch: u64,
    files: Vec<PathBuf>,
    runs_written: usize,
}

impl DatasetWriter {
    /// A writer into `dir` (created if missing). `prefix` distinguishes writers sharing a
    /// directory (e.g. `run`, `shard-3-of-8`); `swept` fixes the swept columns of `runs`.
    pub fn create(
        dir: &Path,
        prefix: &str,
        swept: Vec<(String, SweptType)>,
    ) -> Result<Self, OutputError> {
        fs::create_dir_all(dir).map_err(io_err(dir))?;
        let mut next_batch = 0;
        for t in Table::ALL {
            let d = dir.join(t.dir_name());
            let Ok(entries) = fs::read_dir(&d) else {
                continue;
            };
            for e in entries.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                let n = name
                    .strip_prefix(prefix)
                    .and_then(|r| r.strip_prefix('-'))
                    .and_then(|r| r.strip_suffix(".parquet"))
                    .and_then(|r| r.parse::<u64>().ok());
                if let Some(n) = n {
                    next_batch = next_batch.max(n + 1);
                }
            }
        }
        Ok(Self {
            dir: dir.to_owned(),
            prefix: prefix.to_string(),
            swept,
            runs: Vec::new(),
            segments: Vec::new(),
            measurements: Vec::new(),
            series: Vec::new(),
            next_batch,
            files: Vec::new(),
            runs_written: 0,
        })
    }

    /// The dataset directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Buffers one run's rows. A run row whose swept keys differ from the dataset's is refused
    /// here, not at flush time, so one bad row cannot lose a batch.
    pub fn push(&mut self, record: RunRecord) -> Result<(), OutputError> {
        if let Some(run) = &record.run {
            let keys: Vec<&str> = run.swept.iter().map(|(k, _)| k.as_str()).collect();
            let want: Vec<&str> = self.swept.iter().map(|(k, _)| k.as_str()).collect();
            if keys != want {
                return Err(OutputError::Schema {
                    path: self.dir.clone(),
                    run_id: run.run_id.clone(),
                    message: format!("swept keys {keys:?}, the dataset has {want:?}"),
                });
            }
            if let Err(e) = runs_batch(std::slice::from_ref(run), &self.swept) {
                return Err(OutputError::Schema {
                    path: self.dir.clone(),
                    run_id: run.run_id.clone(),
                    message: e.to_string(),
                });
            }
        }
        self.runs.extend(record.run);
        self.segments.extend(record.segments);
        self.measurements.extend(record.measurements);
        self.series.extend(record.series);
        Ok(())
    }

    /// Runs buffered and not yet written.
    pub fn pending_runs(&self) -> usize {
        self.runs.len()
    }

    /// Runs written so far.
    pub fn runs_written(&self) -> usize {
        self.runs_written
    }

    /// Every file written so far.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    /// Writes every table with pending rows, one file each; returns the new files. On error the
    /// pending rows are kept, so a caller may retry.
    pub fn flush(&mut self) -> Result<Vec<PathBuf>, OutputError> {
        let n = self.next_batch;
        let mut new = Vec::new();
        // `runs` last: a reader that sees a run's row can trust its other tables are there.
        for table in [
            Table::Segments,
            Table::Measurements,
            Table::Series,
            Table::Runs,
        ] {
            let batch = match table {
                Table::Runs if !self.runs.is_empty() => runs_batch(&self.runs, &self.swept),
                Table::Segments if !self.segments.is_empty() => segments_batch(&self.segments),
                Table::Measurements if !self.measurements.is_empty() => {
                    measurements_batch(&self.measurements)
                }
                Table::Series if !self.series.is_empty() => series_batch(&self.series),
                _ => continue,
            };
            let tdir = self.dir.join(table.dir_name());
            let batch = batch.map_err(|source| OutputError::Arrow {
                path: tdir.clone(),
                table: table.dir_name(),
                source,
            })?;
            fs::create_dir_all(&tdir).map_err(io_err(&tdir))?;
            let path = tdir.join(format!("{}-{n:06}.parquet", self.prefix));
            write_parquet(&path, &batch)?;
            new.push(path);
        }
        if !new.is_empty() {
            self.next_batch += 1;
        }
        self.runs_written += self.runs.len();
        self.runs.clear();
        self.segments.clear();
        self.measurements.clear();
        self.series.clear();
        self.files.extend(new.iter().cloned());
        Ok(new)
    }

    /// Flushes what is pending and returns every file written.
    pub fn finish(mut self) -> Result<Vec<PathBuf>, OutputError> {
        self.flush()?;
        Ok(self.files)
    }
}

// ---------------------------------------------------------------------------------------------
// Readers.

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

fn read_file(path: &Path, columns: Option<&[&str]>) -> Result<Vec<RecordBatch>, OutputError> {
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
                    .index_of(c)
                    .map_err(|_| err(format!("no column `{c}`")))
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
        for b in read_file(&f, Some(&["run_id", "status"]))? {
            let ids = column::<StringArray>(&b, "run_id", &f)?;
            let st = column::<StringArray>(&b, "status", &f)?;
            for i in 0..b.num_rows() {
                out.push((ids.value(i).to_string(), st.value(i).to_string()));
            }
        }
    }
    Ok(out)
}

/// `(run_id, status)` of every row of one `runs` file.
pub fn read_run_ids_in(path: &Path) -> Result<Vec<(String, String)>, OutputError> {
    let mut out = Vec::new();
    for b in read_file(path, Some(&["run_id", "status"]))? {
        let ids = column::<StringArray>(&b, "run_id", path)?;
        let st = column::<StringArray>(&b, "status", path)?;
        for i in 0..b.num_rows() {
            out.push((ids.value(i).to_string(), st.value(i).to_string()));
        }
    }
    Ok(out)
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

/// Rewrites a dataset file without the rows whose `run_id` is in `drop` (`--retry-failed`):
/// atomically under the same name, or removes the file when no row is left. Returns how many
/// rows were dropped; a file holding none of them is left untouched.
pub fn drop_rows(
    path: &Path,
    drop: &std::collections::HashSet<String>,
) -> Result<usize, OutputError> {
    let batches = read_file(path, None)?;
    let Some(first) = batches.first() else {
        return Ok(0);
    };
    let schema = first.schema();
    let mut kept = Vec::with_capacity(batches.len());
    let mut dropped = 0;
    for b in &batches {
        let ids = column::<StringArray>(b, "run_id", path)?;
        let mask: BooleanArray = (0..b.num_rows())
            .map(|i| Some(!drop.contains(ids.value(i))))
            .collect();
        dropped += mask.values().count_set_bits().abs_diff(b.num_rows());
        let arrow = |source| OutputError::Arrow {
            path: path.to_owned(),
            table: "rewritten",
            source,
        };
        kept.push(arrow_select::filter::filter_record_batch(b, &mask).map_err(arrow)?);
    }
    if dropped == 0 {
        return Ok(0);
    }
    let rows: usize = kept.iter().map(RecordBatch::num_rows).sum();
    if rows == 0 {
        fs::remove_file(path).map_err(io_err(path))?;
        sync_dir(path.parent().unwrap_or(Path::new(".")))?;
        return Ok(dropped);
    }
    let batch = arrow_select::concat::concat_batches(&schema, &kept).map_err(|source| {
        OutputError::Arrow {
            path: path.to_owned(),
            table: "rewritten",
            source,
        }
    })?;
    write_parquet(path, &batch)?;
    Ok(dropped)
}

fn column<'a, A: Array + 'static>(
    b: &'a RecordBatch,
    name: &str,
    path: &Path,
) -> Result<&'a A, OutputError> {
    b.column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<A>())
        .ok_or_else(|| OutputError::Read {
            path: path.to_owned(),
            message: format!(
                "column `{name}` is missing or not {}",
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
    let s = |n| column::<StringArray>(b, n, f);
    let f64c = |n| column::<Float64Array>(b, n, f);
    let i64c = |n| column::<Int64Array>(b, n, f);
    let boolc = |n| column::<BooleanArray>(b, n, f);
    let (run_id, sweep, scenario) = (s("run_id")?, s("sweep")?, s("scenario")?);
    let seed = column::<UInt64Array>(b, "seed", f)?;
    let (steering, sensor, course) = (s("steering")?, s("sensor")?, s("course")?);
    let (status, error, ev, cfg) = (
        s("status")?,
        s("error")?,
        s("engine_version")?,
        s("config_toml")?,
    );
    let (n_uav, m1_samples, collisions) =
        (i64c("n_uav")?, i64c("m1_samples")?, i64c("collisions")?);
    let (psi, m1max, m1mean, m1final, m1std) = (
        f64c("psi_b_deg")?,
        f64c("m1_max_m")?,
        f64c("m1_mean_m")?,
        f64c("m1_final_m")?,
        f64c("m1_std_m")?,
    );
    let (inview, conn) = (f64c("edges_in_view_frac")?, f64c("sensing_connected_frac")?);
    let (ttb, sim, wall, rate) = (
        f64c("time_to_break_s")?,
        f64c("sim_time_s")?,
        f64c("wall_time_s")?,
        f64c("rate_hz")?,
    );
    let (fov, broke, rec, m2) = (
        boolc("fov_control")?,
        boolc("broke")?,
        boolc("recovered")?,
        boolc("m2_fail")?,
    );
    let schema = b.schema();
    let swept_cols: Vec<(String, ArrayRef)> = schema
        .fields()
        .iter()
        .zip(b.columns())
        .filter(|(fld, _)| !RUN_COLUMNS.contains(&fld.name().as_str()))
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
            collisions: collisions.value(i),
            sim_time_s: sim.value(i),
            wall_time_s: wall.value(i),
            rate_hz: rate.value(i),
            status,
            error: (!error.is_null(i)).then(|| error.value(i).to_string()),
            config_toml: cfg.value(i).into(),
            engine_version: ev.value(i).into(),
            swept,
        });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(id: &str, swept: Vec<(String, SweptValue)>) -> RunRow {
        RunRow {
            run_id: id.into(),
            sweep: "s".into(),
            scenario: "hover".into(),
            seed: 7,
            n_uav: 4,
            psi_b_deg: 5.0,
            steering: "leader_follower".into(),
            sensor: "ideal".into(),
            fov_control: false,
            course: "empty".into(),
            m1_max_m: 0.3,
            m1_mean_m: 0.1,
            m1_final_m: 0.05,
            m1_std_m: 0.02,
            m1_samples: 100,
            broke: false,
            recovered: false,
            m2_fail: false,
            time_to_break_s: None,
            edges_in_view_frac: Some(0.75),
            sensing_connected_frac: None,
            collisions: 0,
            sim_time_s: 10.0,
            wall_time_s: 0.1,
            rate_hz: 40.0,
            status: RunStatus::Ok,
            error: None,
            config_toml: "name = \"hover\"\n".into(),
            engine_version: "0.1.0".into(),
            swept,
        }
    }

    fn tmpdir(name: &str) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("formation-output-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn runs_round_trip_with_swept_columns() {
        let dir = tmpdir("roundtrip");
        let swept = vec![
            ("formation.n_uav".to_string(), SweptType::Int),
            ("uncertainty.psi_b_deg".to_string(), SweptType::Float),
        ];
        let mut w = DatasetWriter::create(&dir, "t", swept).unwrap();
        let mut a = row(
            "aaaaaaaaaaaaaaaa",
            vec![
                ("formation.n_uav".into(), SweptValue::Int(4)),
                ("uncertainty.psi_b_deg".into(), SweptValue::Float(5.0)),
            ],
        );
        a.error = Some("boom".into());
        a.status = RunStatus::Panicked;
        a.time_to_break_s = Some(3.5);
        w.push(RunRecord {
            run: Some(a.clone()),
            ..Default::default()
        })
        .unwrap();
        w.flush().unwrap();
        let mut b = a.clone();
        b.run_id = "bbbbbbbbbbbbbbbb".into();
        b.status = RunStatus::Ok;
        b.error = None;
        b.time_to_break_s = None;
        // An integer in a float axis is widened.
        b.swept[1].1 = SweptValue::Int(10);
        w.push(RunRecord {
            run: Some(b.clone()),
            ..Default::default()
        })
        .unwrap();
        let files = w.finish().unwrap();
        assert_eq!(files.len(), 2);
        let back = read_runs(&dir).unwrap();
        b.swept[1].1 = SweptValue::Float(10.0);
        assert_eq!(back, vec![a, b]);
        let ids = read_run_ids(&dir).unwrap();
        assert_eq!(ids[0], ("aaaaaaaaaaaaaaaa".into(), "panicked".into()));
        // Same schema in both files, nullable columns included.
        let batches = read_table(&dir, Table::Runs).unwrap();
        assert_eq!(batches[0].schema(), batches[1].schema());
        // No temporary files left behind.
        for f in fs::read_dir(dir.join("runs")).unwrap() {
            assert!(!f.unwrap().file_name().to_string_lossy().starts_with('.'));
        }
        // A second writer with the same prefix continues the numbering.
        let w2 = DatasetWriter::create(&dir, "t", vec![]).unwrap();
        assert_eq!(w2.next_batch, 2);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn wrong_swept_keys_are_refused_at_push() {
        let dir = tmpdir("swept");
        let mut w =
            DatasetWriter::create(&dir, "t", vec![("a.b".into(), SweptType::Bool)]).unwrap();
        let r = row("x", vec![("a.c".into(), SweptValue::Bool(true))]);
        assert!(
            w.push(RunRecord {
                run: Some(r),
                ..Default::default()
            })
            .is_err()
        );
        let r = row("x", vec![("a.b".into(), SweptValue::Int(1))]);
        assert!(
            w.push(RunRecord {
                run: Some(r),
                ..Default::default()
            })
            .is_err()
        );
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn unwritable_directory_names_the_path() {
        let p = Path::new("/proc/formation-cannot-write-here");
        let e = DatasetWriter::create(p, "t", vec![]).unwrap_err();
        assert!(
            e.to_string().contains("/proc/formation-cannot-write-here"),
            "{e}"
        );
    }

    #[test]
    fn contract_columns_are_present() {
        let s = schema(Table::Runs, &[]);
        for c in [
            "run_id",
            "sweep",
            "scenario",
            "seed",
            "n_uav",
            "psi_b_deg",
            "steering",
            "sensor",
            "fov_control",
            "course",
            "m1_max_m",
            "m1_mean_m",
            "m1_final_m",
            "broke",
            "recovered",
            "m2_fail",
            "collisions",
            "sim_time_s",
            "wall_time_s",
            "status",
            "error",
            "config_toml",
            "rate_hz",
        ] {
            assert!(s.field_with_name(c).is_ok(), "{c}");
        }
        assert_eq!(
            s.field_with_name("seed").unwrap().data_type(),
            &DataType::UInt64
        );
        assert!(s.field_with_name("error").unwrap().is_nullable());
        let names: Vec<&str> = s.fields().iter().map(|f| f.name().as_str()).collect();
        assert_eq!(names, RUN_COLUMNS);
        let m = schema(Table::Measurements, &[]);
        assert!(m.field_with_name("err_vel_mps").unwrap().is_nullable());
    }
}
