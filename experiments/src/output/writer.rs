//! Writing a dataset: the batching [`DatasetWriter`], one Snappy-compressed Parquet file per
//! table and batch (each written atomically), and the row-dropping rewrite of `--retry-failed`.

use std::collections::HashSet;
use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use analysis::schema::runs;
use arrow_array::{BooleanArray, RecordBatch, StringArray};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::errors::ParquetError;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;

pub use analysis::integrity::FINGERPRINT_KEY;

use super::atomic::{sync_dir, write_atomic};
use super::batch::{
    events_batch, measurements_batch, runs_batch, segments_batch, series_batch, tracks_batch,
};
use super::reader::column;
use super::{OutputError, SweptType, Table, io_err};
use crate::record::{EventRow, MeasurementRow, RunRecord, RunRow, SegmentRow, SeriesRow, TrackRow};

/// Writes one record batch as a Snappy-compressed Parquet file, atomically.
pub fn write_parquet(path: &Path, batch: &RecordBatch) -> Result<(), OutputError> {
    write_parquet_with(path, batch, None)
}

/// [`write_parquet`], recording the sweep's plan fingerprint (if any) in the file's key-value
/// metadata under [`FINGERPRINT_KEY`], so a file copied in from another sweep is recognised.
pub fn write_parquet_with(
    path: &Path,
    batch: &RecordBatch,
    fingerprint: Option<&str>,
) -> Result<(), OutputError> {
    let kv = fingerprint.map(|f| vec![KeyValue::new(FINGERPRINT_KEY.to_string(), f.to_string())]);
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_key_value_metadata(kv)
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
    tracks: Vec<TrackRow>,
    events: Vec<EventRow>,
    next_batch: u64,
    files: Vec<PathBuf>,
    runs_written: usize,
    fingerprint: Option<String>,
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
            tracks: Vec::new(),
            events: Vec::new(),
            next_batch,
            files: Vec::new(),
            runs_written: 0,
            fingerprint: None,
        })
    }

    /// Records `fingerprint` (the sweep's plan fingerprint) in every file this writer writes.
    pub fn with_fingerprint(mut self, fingerprint: &str) -> Self {
        self.fingerprint = Some(fingerprint.to_string());
        self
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
        self.tracks.extend(record.tracks);
        self.events.extend(record.events);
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
            Table::Tracks,
            Table::Events,
            Table::Runs,
        ] {
            let batch = match table {
                Table::Runs if !self.runs.is_empty() => runs_batch(&self.runs, &self.swept),
                Table::Segments if !self.segments.is_empty() => segments_batch(&self.segments),
                Table::Measurements if !self.measurements.is_empty() => {
                    measurements_batch(&self.measurements)
                }
                Table::Series if !self.series.is_empty() => series_batch(&self.series),
                Table::Tracks if !self.tracks.is_empty() => tracks_batch(&self.tracks),
                Table::Events if !self.events.is_empty() => events_batch(&self.events),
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
            write_parquet_with(&path, &batch, self.fingerprint.as_deref())?;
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
        self.tracks.clear();
        self.events.clear();
        self.files.extend(new.iter().cloned());
        Ok(new)
    }

    /// Flushes what is pending and returns every file written.
    pub fn finish(mut self) -> Result<Vec<PathBuf>, OutputError> {
        self.flush()?;
        Ok(self.files)
    }
}

/// Rewrites a dataset file without the rows whose `run_id` is in `drop` (`--retry-failed`):
/// atomically under the same name, or removes the file when no row is left. Returns how many
/// rows were dropped; a file holding none of them is left untouched.
pub fn drop_rows(path: &Path, drop: &HashSet<String>) -> Result<usize, OutputError> {
    let (batches, fingerprint) =
        analysis::integrity::read_checked(path).map_err(|message| OutputError::Read {
            path: path.to_owned(),
            message,
        })?;
    let Some(first) = batches.first() else {
        return Ok(0);
    };
    let schema = first.schema();
    let mut kept = Vec::with_capacity(batches.len());
    let mut dropped = 0;
    for b in &batches {
        // Every table keys its rows by a `run_id` column of this name and type.
        let ids = column::<StringArray>(b, &runs::RUN_ID, path)?;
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
    write_parquet_with(path, &batch, fingerprint.as_deref())?;
    Ok(dropped)
}

#[cfg(test)]
pub(super) mod tests {
    use super::super::{read_run_ids, read_runs, read_table};
    use super::*;
    use crate::record::{RunStatus, SweptValue};

    pub(in super::super) fn row(id: &str, swept: Vec<(String, SweptValue)>) -> RunRow {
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
            follow_speed_ratio: Some(0.9),
            follow_turn_ratio: None,
            follow_speed_err_mps: Some(0.1),
            follow_turn_err_dps: Some(2.0),
            collisions: 0,
            sim_time_s: 10.0,
            wall_time_s: 0.1,
            rate_hz: 40.0,
            ir: crate::record::IrChannelCounts {
                slot_collisions: 3,
                slot_changes: 2,
                unheard: 5,
                code_clashes: 0,
                report_rate_hz: Some(80.0),
                settled_s: None,
            },
            crashes: 0,
            contact_speeds_mps: Some("0.120;0.950".into()),
            m1_steer_max_m: Some(0.3),
            m1_steer_mean_m: Some(0.1),
            m1_steer_std_m: None,
            m1_steer_samples: 80,
            broke_edge: false,
            m2_fail_edge: false,
            broke_law: false,
            m2_fail_law: false,
            break_segment: None,
            status: RunStatus::Ok,
            error: None,
            config_toml: "name = \"hover\"\n".into(),
            engine_version: "0.1.0".into(),
            swept,
        }
    }

    pub(in super::super) fn tmpdir(name: &str) -> PathBuf {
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
}
