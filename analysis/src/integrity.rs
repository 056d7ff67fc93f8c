//! Which files of a dataset can be trusted, and one copy of every run (CONTRACT.md "Output
//! dataset", "Integrity"). Shared by `formation sweep --resume` / `--finalize` (which move
//! offenders to `_quarantine/` and drop duplicate rows) and by `report` (which skips offenders
//! with a warning and reads one copy of each run).
//!
//! A file under a final name is an *offender* when it does not decode, carries another sweep's
//! fingerprint in its Parquet key-value metadata ([`FINGERPRINT_KEY`]), holds rows of runs
//! outside the plan, or is a companion (`segments`, `measurements`, `series`) whose `runs`
//! sibling of the same batch was never written (a writer killed between the files of one
//! batch). Offenders are judged per batch: the files of one batch share one name across the
//! tables, and all of them go together.
//!
//! A *duplicate* is a run with rows in more than one file of a table. Runs are deterministic,
//! so every copy must agree bit for bit in every column but `wall_time_s`; the copy kept is the
//! one in the first `runs` file (by name) holding the run, and in the other tables the file of
//! that batch. Copies that disagree are a determinism defect and are reported, never resolved.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::fs::File;
use std::path::{Path, PathBuf};

use arrow_array::{
    Array, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray, UInt64Array,
};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

use crate::AnalysisError;
use crate::files::table_files;
use crate::schema::{Table, runs as rc};

/// The Parquet key-value metadata key holding the plan fingerprint of the sweep that wrote a
/// file (`manifest.json` `plan.fingerprint`).
pub const FINGERPRINT_KEY: &str = "formation.sweep_fingerprint";

/// The columns two copies of a run may differ in: measured, not simulated.
pub const NOT_COMPARED: &[&str] = &[rc::WALL_TIME_S.name];

/// What the files are checked against.
pub struct Expect<'a> {
    /// The sweep's plan fingerprint; a file carrying another is foreign. `None`: not checked.
    pub fingerprint: Option<&'a str>,
    /// The planned run ids; a file with a row of another run is foreign. `None`: not checked.
    pub planned: Option<&'a HashSet<String>>,
    /// Whether the writer of a batch (by file name) is known to have ended, so a companion
    /// without its `runs` file is torn rather than in flight.
    pub ended: &'a dyn Fn(&str) -> bool,
    /// The tables whose files are decoded and deduplicated (`runs` always is).
    pub tables: &'a [Table],
}

/// A batch that cannot be trusted.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Offender {
    /// The batch's file name (`<prefix>-<NNNNNN>.parquet`), the same in every table.
    pub name: String,
    /// Every file of the batch, `runs` first.
    pub files: Vec<PathBuf>,
    /// Why, for the note and the summary.
    pub why: String,
}

/// Two copies of one run that differ.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Disagreement {
    /// The run.
    pub run_id: String,
    /// The table.
    pub table: Table,
    /// The kept copy's file and the other's.
    pub files: (PathBuf, PathBuf),
    /// (column, value in the first, value in the second), floats with their bits.
    pub diffs: Vec<(String, String, String)>,
}

impl std::fmt::Display for Disagreement {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "run {} has two different rows in {} ({} and {}): ",
            self.run_id,
            self.table.dir_name(),
            self.files.0.display(),
            self.files.1.display()
        )?;
        let d: Vec<String> = self
            .diffs
            .iter()
            .take(8)
            .map(|(c, a, b)| format!("`{c}` {a} vs {b}"))
            .collect();
        write!(f, "{}", d.join(", "))?;
        if self.diffs.len() > 8 {
            write!(f, " and {} more columns", self.diffs.len() - 8)?;
        }
        Ok(())
    }
}

/// What [`survey`] found.
#[derive(Debug, Default)]
pub struct Survey {
    /// Batches that cannot be trusted.
    pub offenders: Vec<Offender>,
    /// Per file (not an offender's): the run ids whose rows there are extra copies.
    pub drops: BTreeMap<PathBuf, HashSet<String>>,
    /// Extra rows per table (in [`Table::ALL`] order).
    pub dropped_rows: [usize; 4],
    /// Runs with more than one copy in `runs`.
    pub duplicated_runs: usize,
    /// Copies that differ (none resolved).
    pub disagreements: Vec<Disagreement>,
}

impl Survey {
    /// Whether `file` is an offender's.
    pub fn is_offender(&self, file: &Path) -> bool {
        self.offenders
            .iter()
            .any(|o| o.files.iter().any(|f| f == file))
    }

    /// Whether the row of `run_id` in `file` is the copy to read.
    pub fn keeps(&self, file: &Path, run_id: &str) -> bool {
        !self.drops.get(file).is_some_and(|s| s.contains(run_id))
    }

    /// The files of `table` to read (offenders left out).
    pub fn files(&self, dir: &Path, table: Table) -> Result<Vec<PathBuf>, AnalysisError> {
        Ok(table_files(dir, table)?
            .into_iter()
            .filter(|f| !self.is_offender(f))
            .collect())
    }

    /// `N rows of M runs` per table, for messages (empty when nothing was dropped).
    pub fn dropped_text(&self) -> String {
        Table::ALL
            .iter()
            .zip(self.dropped_rows)
            .filter(|(_, n)| *n > 0)
            .map(|(t, n)| format!("{n} {}", t.dir_name()))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// A file's batches and the fingerprint in its metadata, or why it does not read.
pub fn read_checked(path: &Path) -> Result<(Vec<RecordBatch>, Option<String>), String> {
    let file = File::open(path).map_err(|e| e.to_string())?;
    let b = ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| e.to_string())?;
    let fp = b
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .and_then(|kv| kv.iter().find(|k| k.key == FINGERPRINT_KEY))
        .and_then(|k| k.value.clone());
    let reader = b.build().map_err(|e| e.to_string())?;
    let batches = reader
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| e.to_string())?;
    Ok((batches, fp))
}

/// The `run_id` column of a batch.
fn ids(b: &RecordBatch) -> Result<&StringArray, String> {
    b.column_by_name(rc::RUN_ID.name)
        .and_then(|a| a.as_any().downcast_ref::<StringArray>())
        .ok_or_else(|| "no utf8 `run_id` column".to_string())
}

/// One file's run ids (row counts per id), or why it is an offender.
fn inspect(path: &Path, expect: &Expect<'_>) -> Result<HashMap<String, usize>, String> {
    let (batches, fp) = read_checked(path).map_err(|e| format!("unreadable ({e})"))?;
    if let (Some(want), Some(got)) = (expect.fingerprint, fp.as_deref())
        && want != got
    {
        return Err(format!(
            "foreign: written by a sweep with plan fingerprint {got}, this sweep's is {want}"
        ));
    }
    let mut out: HashMap<String, usize> = HashMap::new();
    for b in &batches {
        let a = ids(b)?;
        for i in 0..b.num_rows() {
            *out.entry(a.value(i).to_string()).or_default() += 1;
        }
    }
    if let Some(planned) = expect.planned {
        let foreign: Vec<&String> = out.keys().filter(|k| !planned.contains(*k)).collect();
        if let Some(first) = foreign.iter().min() {
            return Err(format!(
                "foreign: rows of {} runs that are not in this plan (e.g. {first})",
                foreign.len()
            ));
        }
    }
    Ok(out)
}

/// Checks every file of DIR against `expect`: offenders, duplicates and whether the copies of
/// each duplicate agree.
pub fn survey(dir: &Path, expect: &Expect<'_>) -> Result<Survey, AnalysisError> {
    let mut out = Survey::default();
    let mut files: Vec<Vec<PathBuf>> = Vec::new();
    for t in Table::ALL {
        files.push(table_files(dir, t)?);
    }
    let name_of = |p: &Path| {
        p.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    let runs_names: HashSet<String> = files[0].iter().map(|p| name_of(p)).collect();
    // Offenders, by batch name.
    let mut why: BTreeMap<String, String> = BTreeMap::new();
    let mut found: Vec<Vec<(PathBuf, HashMap<String, usize>)>> = vec![Vec::new(); 4];
    for (ti, t) in Table::ALL.into_iter().enumerate() {
        let decode = t == Table::Runs || expect.tables.contains(&t);
        for f in &files[ti] {
            let name = name_of(f);
            if t != Table::Runs && !runs_names.contains(&name) && (expect.ended)(&name) {
                why.entry(name.clone()).or_insert_with(|| {
                    format!(
                        "torn batch: {}/{name} has no runs/{name} (its writer was stopped \
                         between the files of one batch)",
                        t.dir_name()
                    )
                });
                continue;
            }
            if !decode {
                continue;
            }
            match inspect(f, expect) {
                Ok(ids) => found[ti].push((f.clone(), ids)),
                Err(e) => {
                    why.entry(name.clone())
                        .or_insert_with(|| format!("{}/{name}: {e}", t.dir_name()));
                }
            }
        }
    }
    for (name, w) in &why {
        let siblings: Vec<PathBuf> = Table::ALL
            .iter()
            .map(|t| dir.join(t.dir_name()).join(name))
            .filter(|p| p.is_file())
            .collect();
        out.offenders.push(Offender {
            name: name.clone(),
            files: siblings,
            why: w.clone(),
        });
    }
    // Duplicates among the rest: the kept copy's batch is named by `runs`.
    let mut keep_name: HashMap<String, String> = HashMap::new();
    for (ti, t) in Table::ALL.into_iter().enumerate() {
        let mut holders: HashMap<&str, Vec<usize>> = HashMap::new();
        let good: Vec<&(PathBuf, HashMap<String, usize>)> = found[ti]
            .iter()
            .filter(|(f, _)| !why.contains_key(&name_of(f)))
            .collect();
        for (fi, (_, ids)) in good.iter().enumerate() {
            for id in ids.keys() {
                holders.entry(id.as_str()).or_default().push(fi);
            }
        }
        let mut dup_ids: Vec<&str> = holders
            .iter()
            .filter(|(_, v)| v.len() > 1)
            .map(|(k, _)| *k)
            .collect();
        dup_ids.sort_unstable();
        if t == Table::Runs {
            out.duplicated_runs = dup_ids.len();
        }
        // Per pair of files, the ids to compare.
        let mut pairs: BTreeMap<(usize, usize), Vec<&str>> = BTreeMap::new();
        for id in dup_ids {
            let h = &holders[id];
            let keep = match keep_name.get(id) {
                Some(n) => h
                    .iter()
                    .copied()
                    .find(|&fi| name_of(&good[fi].0) == *n)
                    .unwrap_or(h[0]),
                None => h[0],
            };
            if t == Table::Runs {
                keep_name.insert(id.to_string(), name_of(&good[keep].0));
            }
            for &fi in h.iter().filter(|&&fi| fi != keep) {
                pairs.entry((keep, fi)).or_default().push(id);
                out.drops
                    .entry(good[fi].0.clone())
                    .or_default()
                    .insert(id.to_string());
                out.dropped_rows[ti] += good[fi].1[id];
            }
        }
        for ((a, b), ids) in pairs {
            compare(t, &good[a].0, &good[b].0, &ids, &mut out.disagreements)?;
        }
    }
    Ok(out)
}

/// A cell as text that tells bits apart (floats with their bit pattern): two cells are the
/// same value bit for bit exactly when their texts are equal.
pub fn cell(c: &dyn Array, i: usize) -> String {
    if c.is_null(i) {
        return "null".into();
    }
    let any = c.as_any();
    if let Some(a) = any.downcast_ref::<Float64Array>() {
        let x = a.value(i);
        format!("{x:?} (0x{:016x})", x.to_bits())
    } else if let Some(a) = any.downcast_ref::<Int64Array>() {
        a.value(i).to_string()
    } else if let Some(a) = any.downcast_ref::<UInt64Array>() {
        a.value(i).to_string()
    } else if let Some(a) = any.downcast_ref::<BooleanArray>() {
        a.value(i).to_string()
    } else if let Some(a) = any.downcast_ref::<StringArray>() {
        format!("{:?}", a.value(i))
    } else {
        format!("{:?}", c.slice(i, 1))
    }
}

/// Each run's rows of a file: (column names, per id the rows as cells), in file order.
type Rows = (Vec<String>, HashMap<String, Vec<Vec<String>>>);

fn rows_of(path: &Path, want: &HashSet<&str>) -> Result<Rows, AnalysisError> {
    let fmt = |message: String| AnalysisError::Format {
        path: path.to_owned(),
        message,
    };
    let (batches, _) = read_checked(path).map_err(fmt)?;
    let mut names = Vec::new();
    let mut out: HashMap<String, Vec<Vec<String>>> = HashMap::new();
    for b in &batches {
        let schema = b.schema();
        names = schema.fields().iter().map(|f| f.name().clone()).collect();
        let a = ids(b).map_err(fmt)?;
        for i in 0..b.num_rows() {
            if !want.contains(a.value(i)) {
                continue;
            }
            let row = b.columns().iter().map(|c| cell(c.as_ref(), i)).collect();
            out.entry(a.value(i).to_string()).or_default().push(row);
        }
    }
    Ok((names, out))
}

fn compare(
    table: Table,
    a: &Path,
    b: &Path,
    ids: &[&str],
    out: &mut Vec<Disagreement>,
) -> Result<(), AnalysisError> {
    let want: HashSet<&str> = ids.iter().copied().collect();
    let (na, ra) = rows_of(a, &want)?;
    let (nb, rb) = rows_of(b, &want)?;
    for id in ids {
        let (x, y) = (&ra[*id], &rb[*id]);
        let mut diffs = Vec::new();
        if na != nb {
            diffs.push(("(columns)".into(), na.join(","), nb.join(",")));
        } else if x.len() != y.len() {
            diffs.push(("(rows)".into(), x.len().to_string(), y.len().to_string()));
        } else {
            for (rx, ry) in x.iter().zip(y) {
                for (ci, name) in na.iter().enumerate() {
                    if NOT_COMPARED.contains(&name.as_str()) || rx[ci] == ry[ci] {
                        continue;
                    }
                    if !diffs.iter().any(|(c, _, _)| c == name) {
                        diffs.push((name.clone(), rx[ci].clone(), ry[ci].clone()));
                    }
                }
            }
        }
        if !diffs.is_empty() {
            out.push(Disagreement {
                run_id: id.to_string(),
                table,
                files: (a.to_owned(), b.to_owned()),
                diffs,
            });
        }
    }
    Ok(())
}

/// The plan fingerprint in DIR's `manifest.json` (or any shard manifest), if any.
pub fn manifest_fingerprint(dir: &Path) -> Option<String> {
    crate::files::manifest_paths(dir).iter().find_map(|m| {
        let text = std::fs::read_to_string(m).ok()?;
        let v: serde_json::Value = serde_json::from_str(&text).ok()?;
        v["plan"]["fingerprint"].as_str().map(str::to_string)
    })
}

/// The survey a reader (`report`) works from: offenders judged against the dataset's own
/// manifest, every writer taken to have ended; copies that disagree are an error.
pub fn checked(dir: &Path, tables: &[Table]) -> Result<Survey, AnalysisError> {
    let fp = manifest_fingerprint(dir);
    let s = survey(
        dir,
        &Expect {
            fingerprint: fp.as_deref(),
            planned: None,
            ended: &|_| true,
            tables,
        },
    )?;
    if let Some(d) = s.disagreements.first() {
        return Err(AnalysisError::Determinism {
            path: dir.to_owned(),
            message: format!(
                "{d}{}",
                if s.disagreements.len() > 1 {
                    format!(" ({} runs disagree in all)", s.disagreements.len())
                } else {
                    String::new()
                }
            ),
        });
    }
    Ok(s)
}

impl Survey {
    /// The batches of `path` without the rows that are extra copies.
    pub fn read_kept(&self, path: &Path) -> Result<Vec<RecordBatch>, AnalysisError> {
        let fmt = |message: String| AnalysisError::Format {
            path: path.to_owned(),
            message,
        };
        let (batches, _) = read_checked(path).map_err(fmt)?;
        let Some(drop) = self.drops.get(path) else {
            return Ok(batches);
        };
        batches
            .iter()
            .map(|b| {
                let a = ids(b).map_err(fmt)?;
                let mask: BooleanArray = (0..b.num_rows())
                    .map(|i| Some(!drop.contains(a.value(i))))
                    .collect();
                arrow_select::filter::filter_record_batch(b, &mask).map_err(|e| fmt(e.to_string()))
            })
            .collect()
    }

    /// Warnings for a reader: the files skipped and why, the copies dropped.
    pub fn warnings(&self) -> Vec<String> {
        let mut w: Vec<String> = self
            .offenders
            .iter()
            .map(|o| {
                format!(
                    "warning: skipped {} file(s) of batch {}: {}",
                    o.files.len(),
                    o.name,
                    o.why
                )
            })
            .collect();
        if self.dropped_rows.iter().any(|&n| n > 0) {
            w.push(format!(
                "warning: {} runs have identical extra copies; one kept, dropped {} rows",
                self.duplicated_runs,
                self.dropped_text()
            ));
        }
        w
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use arrow_schema::{DataType, Field, Schema};
    use parquet::arrow::ArrowWriter;
    use parquet::file::metadata::KeyValue;
    use parquet::file::properties::WriterProperties;

    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("formation-integrity-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        for t in Table::ALL {
            std::fs::create_dir_all(d.join(t.dir_name())).unwrap();
        }
        d
    }

    /// A file of `table` with one row per (id, m1, wall), carrying fingerprint `fp`.
    fn put(d: &Path, table: Table, name: &str, rows: &[(&str, f64, f64)], fp: &str) -> PathBuf {
        let schema = Arc::new(Schema::new(vec![
            Field::new("run_id", DataType::Utf8, false),
            Field::new("m1_max_m", DataType::Float64, false),
            Field::new("wall_time_s", DataType::Float64, false),
        ]));
        let b = RecordBatch::try_new(
            schema.clone(),
            vec![
                Arc::new(StringArray::from_iter_values(rows.iter().map(|r| r.0))),
                Arc::new(Float64Array::from_iter_values(rows.iter().map(|r| r.1))),
                Arc::new(Float64Array::from_iter_values(rows.iter().map(|r| r.2))),
            ],
        )
        .unwrap();
        let props = WriterProperties::builder()
            .set_key_value_metadata(Some(vec![KeyValue::new(
                FINGERPRINT_KEY.to_string(),
                fp.to_string(),
            )]))
            .build();
        let p = d.join(table.dir_name()).join(name);
        let mut w = ArrowWriter::try_new(File::create(&p).unwrap(), schema, Some(props)).unwrap();
        w.write(&b).unwrap();
        w.close().unwrap();
        p
    }

    fn expect<'a>(fp: &'a str, ended: &'a dyn Fn(&str) -> bool) -> Expect<'a> {
        Expect {
            fingerprint: Some(fp),
            planned: None,
            ended,
            tables: &Table::ALL,
        }
    }

    #[test]
    fn identical_copies_are_dropped_but_the_first_disagreeing_ones_are_named() {
        let d = dir("dups");
        put(
            &d,
            Table::Runs,
            "a.parquet",
            &[("r1", 0.5, 1.0), ("r2", 0.25, 1.0)],
            "f",
        );
        put(
            &d,
            Table::Series,
            "a.parquet",
            &[("r1", 1.0, 0.0), ("r1", 2.0, 0.0)],
            "f",
        );
        // A second writer's copy of r1 (another wall time, the same metrics) in batch b.
        let b = put(&d, Table::Runs, "b.parquet", &[("r1", 0.5, 9.0)], "f");
        let bs = put(
            &d,
            Table::Series,
            "b.parquet",
            &[("r1", 1.0, 0.0), ("r1", 2.0, 0.0)],
            "f",
        );
        let s = survey(&d, &expect("f", &|_| true)).unwrap();
        assert!(
            s.offenders.is_empty() && s.disagreements.is_empty(),
            "{s:?}"
        );
        assert_eq!((s.duplicated_runs, s.dropped_rows), (1, [1, 0, 0, 2]));
        assert!(!s.keeps(&b, "r1") && !s.keeps(&bs, "r1"));
        assert!(s.keeps(&d.join("runs/a.parquet"), "r1"));
        // One ulp apart in a metric: a disagreement with both values.
        put(
            &d,
            Table::Runs,
            "b.parquet",
            &[("r1", f64::from_bits(0.5f64.to_bits() + 1), 1.0)],
            "f",
        );
        let s = survey(&d, &expect("f", &|_| true)).unwrap();
        assert_eq!(s.disagreements.len(), 1);
        let text = s.disagreements[0].to_string();
        assert!(
            text.contains("run r1") && text.contains("`m1_max_m` 0.5 (0x3fe0000000000000) vs"),
            "{text}"
        );
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn unreadable_foreign_and_torn_batches_are_offenders_with_their_siblings() {
        let d = dir("offenders");
        put(&d, Table::Runs, "good.parquet", &[("r1", 0.5, 1.0)], "f");
        let bad = put(&d, Table::Runs, "bad.parquet", &[("r2", 0.5, 1.0)], "f");
        put(&d, Table::Series, "bad.parquet", &[("r2", 0.5, 1.0)], "f");
        let bytes = std::fs::read(&bad).unwrap();
        std::fs::write(&bad, &bytes[..bytes.len() - 9]).unwrap();
        put(&d, Table::Runs, "other.parquet", &[("r3", 0.5, 1.0)], "g");
        put(&d, Table::Series, "lone.parquet", &[("r4", 0.5, 1.0)], "f");
        let s = survey(&d, &expect("f", &|_| true)).unwrap();
        let found: Vec<(&str, usize, &str)> = s
            .offenders
            .iter()
            .map(|o| {
                (
                    o.name.as_str(),
                    o.files.len(),
                    o.why.split(':').next().unwrap(),
                )
            })
            .collect();
        assert_eq!(
            found,
            vec![
                ("bad.parquet", 2, "runs/bad.parquet"),
                ("lone.parquet", 1, "torn batch"),
                ("other.parquet", 1, "runs/other.parquet"),
            ]
        );
        assert!(s.offenders[2].why.contains("foreign"));
        // A lone companion of a writer that may still be alive is in flight, not torn.
        let s = survey(&d, &expect("f", &|n| n != "lone.parquet")).unwrap();
        assert!(s.offenders.iter().all(|o| o.name != "lone.parquet"));
        // Rows outside the plan are foreign too.
        put(&d, Table::Runs, "extra.parquet", &[("r5", 0.5, 1.0)], "f");
        let planned: HashSet<String> = ["r1".to_string()].into();
        let e = Expect {
            planned: Some(&planned),
            ..expect("f", &|_| true)
        };
        let s = survey(&d, &e).unwrap();
        assert!(
            s.offenders
                .iter()
                .any(|o| o.why.contains("not in this plan (e.g. r5)")),
            "{s:?}"
        );
        std::fs::remove_dir_all(&d).unwrap();
    }
}
