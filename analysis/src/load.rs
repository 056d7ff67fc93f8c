//! Loading a dataset's tables (CONTRACT.md "Output dataset") into memory, the first stage of
//! every report: the files of a table, their batches, and typed access to the columns defined in
//! [`crate::schema`]; the `runs` rows with the columns the aggregates need, the swept columns that
//! define a cell, and one row per `run_id` (the extra copies of a run are checked to agree bit
//! for bit and dropped, files that cannot be trusted are skipped with a warning:
//! [`crate::integrity`]); the `segments` rows; and the per-run keying of the characterisation
//! poses of `measurements`.

use std::cmp::Ordering;
use std::collections::HashSet;
use std::fmt;
use std::fs::File;
use std::path::{Path, PathBuf};

use arrow_array::{
    Array, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray, UInt64Array,
};
use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

use crate::AnalysisError;
use crate::files::manifest_paths;
pub use crate::files::table_files;
use crate::schema::{Column, Table, runs as rc, segments as sc};

/// A swept value, ordered numerically where it is a number.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// int64 column.
    Int(i64),
    /// float64 column.
    Float(f64),
    /// bool column.
    Bool(bool),
    /// utf8 (or any other) column, as text.
    Str(String),
    /// A null.
    Null,
}

impl Value {
    fn rank(&self) -> u8 {
        match self {
            Value::Null => 0,
            Value::Bool(_) => 1,
            Value::Int(_) | Value::Float(_) => 2,
            Value::Str(_) => 3,
        }
    }
}

impl Eq for Value {}

impl Ord for Value {
    fn cmp(&self, other: &Self) -> Ordering {
        use Value::*;
        match (self, other) {
            (Int(a), Int(b)) => a.cmp(b),
            (Float(a), Float(b)) => a.total_cmp(b),
            (Int(a), Float(b)) => (*a as f64).total_cmp(b),
            (Float(a), Int(b)) => a.total_cmp(&(*b as f64)),
            (Bool(a), Bool(b)) => a.cmp(b),
            (Str(a), Str(b)) => a.cmp(b),
            _ => self.rank().cmp(&other.rank()),
        }
    }
}

impl PartialOrd for Value {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::Int(x) => write!(f, "{x}"),
            Value::Float(x) => write!(f, "{x:?}"),
            Value::Bool(x) => write!(f, "{x}"),
            Value::Str(x) => write!(f, "{x}"),
            Value::Null => write!(f, "null"),
        }
    }
}

/// One `runs` row, reduced to what the aggregates use.
#[derive(Clone, Debug, PartialEq)]
pub struct Run {
    /// Stable id.
    pub run_id: String,
    /// `ok`, `diverged` or `panicked`.
    pub status: String,
    /// The swept values, in [`Runs::swept`] order.
    pub cell: Vec<Value>,
    /// M1 maximum \[m\].
    pub m1_max_m: f64,
    /// Time mean of the instantaneous M1 \[m\].
    pub m1_mean_m: f64,
    /// Sample std of the instantaneous M1 over the run \[m\].
    pub m1_std_m: f64,
    /// Samples in the mean and std.
    pub m1_samples: i64,
    /// Broke and did not recover.
    pub m2_fail: bool,
    /// The formation broke at some point (MODEL §9).
    pub broke: bool,
    /// Scenario name (`scenario` column).
    pub scenario: String,
    /// `leader_follower` or `virtual_structure`.
    pub steering: String,
    /// Formation size.
    pub n_uav: i64,
    /// ψ_b bias magnitude \[deg\].
    pub psi_b_deg: f64,
    /// Replicate seed.
    pub seed: u64,
    /// UAV–UAV and UAV–obstacle contacts.
    pub collisions: i64,
    /// Simulated seconds.
    pub sim_time_s: f64,
    /// Wall-clock seconds.
    pub wall_time_s: f64,
    /// Achieved / commanded formation speed (`follow_speed_ratio`; `None` when null or absent).
    pub follow_speed_ratio: Option<f64>,
    /// Achieved / commanded formation turn rate (`follow_turn_ratio`; `None` likewise).
    pub follow_turn_ratio: Option<f64>,
}

/// A dataset's `runs` table.
#[derive(Clone, Debug)]
pub struct Runs {
    /// The dataset directory.
    pub dir: PathBuf,
    /// Sweep name(s) found in the rows.
    pub sweeps: Vec<String>,
    /// The swept column names (dotted scenario keys), in sweep order.
    pub swept: Vec<String>,
    /// One row per run id.
    pub rows: Vec<Run>,
    /// Rows dropped because their run id was already seen (identical extra copies).
    pub duplicates: usize,
    /// Files skipped and copies dropped, as warnings for the report.
    pub warnings: Vec<String>,
}

/// Every record batch of one Parquet file.
pub fn read_batches(path: &Path) -> Result<Vec<RecordBatch>, AnalysisError> {
    let fmt = |message: String| AnalysisError::Format {
        path: path.to_owned(),
        message,
    };
    let file = File::open(path).map_err(|source| AnalysisError::Io {
        path: path.to_owned(),
        source,
    })?;
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .and_then(|b| b.build())
        .map_err(|e| fmt(e.to_string()))?;
    reader
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| fmt(e.to_string()))
}

fn fmt_err(path: &Path, message: impl Into<String>) -> AnalysisError {
    AnalysisError::Format {
        path: path.to_owned(),
        message: message.into(),
    }
}

/// The batches of one Parquet file, reading only those of `columns` that it has.
pub fn read_columns(path: &Path, columns: &[&Column]) -> Result<Vec<RecordBatch>, AnalysisError> {
    let file = File::open(path).map_err(|source| AnalysisError::Io {
        path: path.to_owned(),
        source,
    })?;
    let b =
        ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| fmt_err(path, e.to_string()))?;
    let idx: Vec<usize> = b
        .schema()
        .fields()
        .iter()
        .enumerate()
        .filter(|(_, f)| columns.iter().any(|c| c.name == f.name()))
        .map(|(i, _)| i)
        .collect();
    let mask = ProjectionMask::roots(b.parquet_schema(), idx);
    let reader = b
        .with_projection(mask)
        .build()
        .map_err(|e| fmt_err(path, e.to_string()))?;
    reader
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| fmt_err(path, e.to_string()))
}

/// The swept keys of a dataset: the `axes` of its manifest (`manifest.json`, else any shard's
/// `manifest-K-of-N.json`), else the columns whose names are dotted keys.
pub fn swept_keys(dir: &Path, columns: &[String]) -> Vec<String> {
    for m in manifest_paths(dir) {
        let Ok(text) = std::fs::read_to_string(&m) else {
            continue;
        };
        let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
            continue;
        };
        if let Some(axes) = v["axes"].as_array() {
            let keys: Vec<String> = axes
                .iter()
                .filter_map(|a| a["key"].as_str().map(str::to_string))
                .filter(|k| columns.contains(k))
                .collect();
            return keys;
        }
    }
    columns
        .iter()
        .filter(|c| c.contains('.'))
        .cloned()
        .collect()
}

/// Column `c` of `b` as `A`, or a format error naming `path`.
pub(crate) fn col<'a, A: Array + 'static>(
    b: &'a RecordBatch,
    c: &Column,
    path: &Path,
) -> Result<&'a A, AnalysisError> {
    opt(b, c).ok_or_else(|| AnalysisError::Format {
        path: path.to_owned(),
        message: format!("column `{}` is missing or of an unexpected type", c.name),
    })
}

/// Column `c` of `b` as `A`, if it is there with that type.
pub(crate) fn opt<'a, A: Array + 'static>(b: &'a RecordBatch, c: &Column) -> Option<&'a A> {
    b.column_by_name(c.name)
        .and_then(|a| a.as_any().downcast_ref::<A>())
}

/// Row `i` of a nullable float column: `None` where it is null (an unmeasured ψ_ij, a tracker
/// velocity error outside the moving runs).
pub(crate) fn nullable(a: &Float64Array, i: usize) -> Option<f64> {
    (!a.is_null(i)).then(|| a.value(i))
}

/// The rows of a `measurements` batch that `sensor` took, from the batch's `sensor` column.
pub(crate) fn rows_of<'a>(
    sensors: &'a StringArray,
    sensor: &'a str,
) -> impl Iterator<Item = usize> + 'a {
    (0..sensors.len()).filter(move |&k| sensors.value(k) == sensor)
}

fn value_at(c: &dyn Array, i: usize) -> Value {
    if c.is_null(i) {
        return Value::Null;
    }
    let any = c.as_any();
    if let Some(a) = any.downcast_ref::<Int64Array>() {
        Value::Int(a.value(i))
    } else if let Some(a) = any.downcast_ref::<Float64Array>() {
        Value::Float(a.value(i))
    } else if let Some(a) = any.downcast_ref::<BooleanArray>() {
        Value::Bool(a.value(i))
    } else if let Some(a) = any.downcast_ref::<StringArray>() {
        Value::Str(a.value(i).to_string())
    } else {
        Value::Str(format!("{:?}", c.slice(i, 1)))
    }
}

/// Loads `DIR/runs/*.parquet`.
pub fn load_runs(dir: &Path) -> Result<Runs, AnalysisError> {
    if table_files(dir, Table::Runs)?.is_empty() {
        return Err(AnalysisError::NotADataset(dir.to_owned()));
    }
    // The companions are checked too, so the warnings count their dropped copies.
    let checked = crate::integrity::checked(dir, &[Table::Segments, Table::Measurements])?;
    let files = checked.files(dir, Table::Runs)?;
    let mut swept: Option<Vec<String>> = None;
    let mut rows = Vec::new();
    let mut seen = HashSet::new();
    let mut duplicates = 0;
    let mut sweeps: Vec<String> = Vec::new();
    for f in &files {
        for b in read_batches(f)? {
            let schema = b.schema();
            let kept = |id: &str| checked.keeps(f, id);
            let columns: Vec<String> = schema.fields().iter().map(|x| x.name().clone()).collect();
            let keys = swept
                .get_or_insert_with(|| swept_keys(dir, &columns))
                .clone();
            let ids = col::<StringArray>(&b, &rc::RUN_ID, f)?;
            let status = col::<StringArray>(&b, &rc::STATUS, f)?;
            let sweep = col::<StringArray>(&b, &rc::SWEEP, f)?;
            let m1max = col::<Float64Array>(&b, &rc::M1_MAX_M, f)?;
            let m1mean = col::<Float64Array>(&b, &rc::M1_MEAN_M, f)?;
            let m1std = col::<Float64Array>(&b, &rc::M1_STD_M, f)?;
            let m1n = col::<Int64Array>(&b, &rc::M1_SAMPLES, f)?;
            let m2 = col::<BooleanArray>(&b, &rc::M2_FAIL, f)?;
            // Identity and bookkeeping columns: optional, so a reduced or older table (only the
            // aggregates' columns) still loads; a missing one reads as its neutral value.
            let broke = opt::<BooleanArray>(&b, &rc::BROKE);
            let scenario = opt::<StringArray>(&b, &rc::SCENARIO);
            let steering = opt::<StringArray>(&b, &rc::STEERING);
            let n_uav = opt::<Int64Array>(&b, &rc::N_UAV);
            let psi_b = opt::<Float64Array>(&b, &rc::PSI_B_DEG);
            let seed = opt::<UInt64Array>(&b, &rc::SEED);
            let collisions = opt::<Int64Array>(&b, &rc::COLLISIONS);
            let sim_time = opt::<Float64Array>(&b, &rc::SIM_TIME_S);
            let wall_time = opt::<Float64Array>(&b, &rc::WALL_TIME_S);
            let follow_speed = opt::<Float64Array>(&b, &rc::FOLLOW_SPEED_RATIO);
            let follow_turn = opt::<Float64Array>(&b, &rc::FOLLOW_TURN_RATIO);
            let cells: Vec<Option<&dyn Array>> = keys
                .iter()
                .map(|k| b.column_by_name(k).map(|c| c.as_ref()))
                .collect();
            for i in 0..b.num_rows() {
                let id = ids.value(i).to_string();
                if !kept(&id) || !seen.insert(id.clone()) {
                    duplicates += 1;
                    continue;
                }
                let s = sweep.value(i);
                if !sweeps.iter().any(|x| x == s) {
                    sweeps.push(s.to_string());
                }
                rows.push(Run {
                    run_id: id,
                    status: status.value(i).to_string(),
                    cell: cells
                        .iter()
                        .map(|c| c.map_or(Value::Null, |c| value_at(c, i)))
                        .collect(),
                    m1_max_m: m1max.value(i),
                    m1_mean_m: m1mean.value(i),
                    m1_std_m: m1std.value(i),
                    m1_samples: m1n.value(i),
                    m2_fail: m2.value(i),
                    broke: broke.is_some_and(|c| c.value(i)),
                    scenario: scenario.map_or(String::new(), |c| c.value(i).to_string()),
                    steering: steering.map_or(String::new(), |c| c.value(i).to_string()),
                    n_uav: n_uav.map_or(0, |c| c.value(i)),
                    psi_b_deg: psi_b.map_or(f64::NAN, |c| c.value(i)),
                    seed: seed.map_or(0, |c| c.value(i)),
                    collisions: collisions.map_or(0, |c| c.value(i)),
                    sim_time_s: sim_time.map_or(f64::NAN, |c| c.value(i)),
                    wall_time_s: wall_time.map_or(f64::NAN, |c| c.value(i)),
                    follow_speed_ratio: follow_speed.and_then(|c| nullable(c, i)),
                    follow_turn_ratio: follow_turn.and_then(|c| nullable(c, i)),
                });
            }
        }
    }
    Ok(Runs {
        dir: dir.to_owned(),
        sweeps,
        swept: swept.unwrap_or_default(),
        rows,
        duplicates,
        warnings: checked.warnings(),
    })
}

/// One `segments` row, with the columns the report and the plots use.
#[derive(Clone, Debug)]
pub struct SegmentRow {
    /// Run id.
    pub run_id: String,
    /// Segment name.
    pub segment: String,
    /// Entry time \[s\].
    pub t_enter_s: f64,
    /// M1 maximum inside the segment \[m\].
    pub m1_max_m: f64,
    /// Time mean of the instantaneous M1 inside the segment \[m\].
    pub m1_mean_m: f64,
    /// The formation broke inside the segment.
    pub broke: bool,
}

/// Reads `DIR/segments/` (empty when the table is absent).
pub fn load_segments(dir: &Path) -> Result<Vec<SegmentRow>, AnalysisError> {
    let mut out = Vec::new();
    let checked = crate::integrity::checked(dir, &[Table::Segments])?;
    for f in checked.files(dir, Table::Segments)? {
        for b in checked.read_kept(&f)? {
            let id = col::<StringArray>(&b, &sc::RUN_ID, &f)?;
            let seg = col::<StringArray>(&b, &sc::SEGMENT, &f)?;
            let t = col::<Float64Array>(&b, &sc::T_ENTER_S, &f)?;
            let max = col::<Float64Array>(&b, &sc::M1_MAX_M, &f)?;
            let mean = col::<Float64Array>(&b, &sc::M1_MEAN_M, &f)?;
            let broke = col::<BooleanArray>(&b, &sc::BROKE, &f)?;
            for i in 0..b.num_rows() {
                out.push(SegmentRow {
                    run_id: id.value(i).to_string(),
                    segment: seg.value(i).to_string(),
                    t_enter_s: t.value(i),
                    m1_max_m: max.value(i),
                    m1_mean_m: mean.value(i),
                    broke: broke.value(i),
                });
            }
        }
    }
    Ok(out)
}

/// Pose key that keeps runs apart in `measurements`: per-position statistics are per run (the
/// same pose in two seeds is two bench measurements). `runs` collects run ids in order of first
/// appearance; static poses map to `run·10⁶ + pose`, the moving marker (pose < 0) to `−1 − run`.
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
