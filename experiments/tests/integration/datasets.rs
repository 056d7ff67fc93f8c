//! Datasets that survive their users (CONTRACT.md "Output dataset", "Locks", "Integrity"): two
//! writers of one shard, duplicate rows that agree or disagree, truncated and foreign files —
//! each as a careless user or a misconfigured cluster would produce it, each ending in exactly
//! the dataset an uninterrupted run writes. The combined, randomised version is `faults`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use analysis::integrity::cell;
use arrow_array::{Float64Array, RecordBatch};
use experiments::output::{self, Table};

use crate::common::{HOVER, bin, formation, s, stderr, stdout, tmp, write};

/// A sweep over the bundled hover scenario; `trace` adds the `series` table (companion files).
pub fn sweep_file(dir: &Path, name: &str, body: &str) -> PathBuf {
    write(
        dir,
        &format!("{name}.toml"),
        &format!("name = \"{name}\"\nscenario = \"{HOVER}\"\n{body}"),
    )
}

/// Every table's rows as text (every column but `wall_time_s`, floats by their bits), sorted: two
/// datasets are the same runs, bit for bit, nothing missing and nothing twice, exactly when these
/// are equal.
pub fn contents(dir: &Path) -> BTreeMap<&'static str, Vec<String>> {
    let mut out = BTreeMap::new();
    for t in Table::ALL {
        let mut rows = Vec::new();
        for b in output::read_table(dir, t).expect("every final file reads") {
            let schema = b.schema();
            for i in 0..b.num_rows() {
                let r: Vec<String> = schema
                    .fields()
                    .iter()
                    .zip(b.columns())
                    .filter(|(f, _)| f.name() != "wall_time_s")
                    .map(|(f, c)| format!("{}={}", f.name(), cell(c.as_ref(), i)))
                    .collect();
                rows.push(r.join(" "));
            }
        }
        rows.sort();
        out.insert(t.dir_name(), rows);
    }
    out
}

/// The run ids of `runs`, with how many rows each has.
fn id_counts(dir: &Path) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    for r in output::read_runs(dir).unwrap() {
        *m.entry(r.run_id).or_default() += 1;
    }
    m
}

/// 40 runs of ≈ 12 ms, in batches of 4.
fn quick(d: &Path) -> PathBuf {
    sweep_file(
        d,
        "quick",
        "seeds = 10\n[axes]\n\"uncertainty.psi_b_deg\" = [0.0, 5.0, 10.0, 15.0]\n[set]\n\"sim.duration_s\" = 16.0\n",
    )
}

fn run_ok(args: &[&str]) -> String {
    let o = formation(args);
    assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
    stderr(&o)
}

/// Waits until `path` holds `needle` (a writer has taken its lock and described itself).
fn wait_for(path: &Path, needle: &str, child: &mut Child) {
    let t = Instant::now();
    while !std::fs::read_to_string(path).is_ok_and(|t| t.contains(needle)) {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the writer ended early"
        );
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "no lock in {}",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn a_second_writer_is_refused_until_the_first_dies_then_one_row_per_run() {
    let d = tmp("two-writers");
    // ≈ 40 × 150 ms: long enough to be caught running.
    let sweep = sweep_file(
        &d,
        "slow",
        "seeds = 10\n[axes]\n\"uncertainty.psi_b_deg\" = [0.0, 5.0, 10.0, 15.0]\n[set]\n\"sim.duration_s\" = 200.0\n",
    );
    let reference = d.join("reference");
    run_ok(&[
        "sweep",
        s(&sweep),
        "--out",
        s(&reference),
        "--quiet",
        "--jobs",
        "1",
    ]);
    for shard in [None, Some("2/3")] {
        let out = d.join(format!("two-{}", shard.is_some()));
        let mut args = vec![
            "sweep",
            s(&sweep),
            "--out",
            s(&out),
            "--resume",
            "--jobs",
            "1",
        ];
        args.extend(["--batch-runs", "2"]);
        if let Some(k) = shard {
            args.extend(["--shard", k]);
        }
        let mut first = bin().args(&args).stderr(Stdio::null()).spawn().unwrap();
        let lock = match shard {
            None => out.join(".lock"),
            Some(_) => out.join(".lock-s2of3"),
        };
        wait_for(&lock, &format!("pid={}", first.id()), &mut first);
        let o = formation(&args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{err}");
        let pid = format!("pid {}", first.id());
        assert!(err.contains(&pid) && err.contains("host "), "{err}");
        if shard.is_some() {
            assert!(err.contains("another writer holds shard 2/3"), "{err}");
        }
        assert!(err.contains("--resume (nothing was written)"), "{err}");
        first.kill().unwrap(); // SIGKILL
        first.wait().unwrap();
        // The lock died with its holder: the second writer is not refused and writes every row
        // (no wall-clock bound: tests never assert timings, and a loaded machine is slow).
        let o = formation(&args);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        eprintln!("after kill -9: {}", stderr(&o).lines().last().unwrap_or(""));
        if shard.is_some() {
            for k in ["1/3", "3/3"] {
                let mut a = args.clone();
                *a.last_mut().unwrap() = k;
                run_ok(&a);
            }
            run_ok(&["sweep", s(&sweep), "--out", s(&out), "--finalize"]);
        }
        assert!(out.join("_SUCCESS").is_file());
        assert!(id_counts(&out).values().all(|&n| n == 1));
        assert_eq!(contents(&out), contents(&reference));
    }
    std::fs::remove_dir_all(&d).unwrap();
}

/// A copy of `file` with `m1_max_m` of its first row changed by one ulp, or unchanged.
fn copy_runs_file(file: &Path, to: &Path, bump: bool) {
    let (batches, fp) = analysis::integrity::read_checked(file).unwrap();
    let b = &batches[0];
    let b = if bump {
        let i = b.schema().index_of("m1_max_m").unwrap();
        let a = b.column(i).as_any().downcast_ref::<Float64Array>().unwrap();
        let mut v: Vec<f64> = a.values().to_vec();
        v[0] = f64::from_bits(v[0].to_bits() + 1);
        let mut cols = b.columns().to_vec();
        cols[i] = Arc::new(Float64Array::from(v));
        RecordBatch::try_new(b.schema(), cols).unwrap()
    } else {
        b.clone()
    };
    output::write_parquet_with(to, &b, fp.as_deref()).unwrap();
}

#[test]
fn identical_duplicates_finalize_with_one_kept_disagreeing_ones_are_refused() {
    let d = tmp("dups");
    let sweep = quick(&d);
    let reference = d.join("reference");
    run_ok(&[
        "sweep",
        s(&sweep),
        "--out",
        s(&reference),
        "--quiet",
        "--jobs",
        "1",
    ]);
    for bump in [false, true] {
        let out = d.join(format!("dup-{bump}"));
        run_ok(&[
            "sweep",
            s(&sweep),
            "--out",
            s(&out),
            "--quiet",
            "--batch-runs",
            "8",
        ]);
        let files = output::table_files(&out, Table::Runs).unwrap();
        assert!(files.len() >= 2);
        // Every file carries the sweep's fingerprint.
        let fp = output::file_fingerprint(&files[0]).unwrap();
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap())
                .unwrap();
        assert_eq!(m["plan"]["fingerprint"].as_str(), Some(fp.as_str()));
        // A second writer's copy of the first batch, as two writers of one shard would leave.
        copy_runs_file(
            &files[0],
            &out.join("runs/s1of1-ffffffff-000000.parquet"),
            bump,
        );
        let n = output::read_runs(&out).unwrap().len();
        assert_eq!(n, 48, "40 runs + 8 copies");
        let o = formation(&["sweep", s(&sweep), "--out", s(&out), "--finalize"]);
        let err = stderr(&o);
        eprintln!("{err}");
        if bump {
            assert_eq!(o.status.code(), Some(2), "{err}");
            assert!(err.contains("`m1_max_m`") && err.contains(" vs "), "{err}");
            let id = output::read_runs(&out).unwrap()[0].run_id.clone();
            assert!(err.contains(&format!("run {id}")), "{err}");
            assert!(err.contains("--resume"), "{err}");
            // Nothing was resolved: both copies are still there.
            assert_eq!(id_counts(&out)[&id], 2);
        } else {
            assert_eq!(o.status.code(), Some(0), "{err}");
            assert!(err.contains("8 runs had identical extra copies"), "{err}");
            assert!(err.contains("dropped 8 runs rows"), "{err}");
            assert!(id_counts(&out).values().all(|&n| n == 1));
            assert_eq!(contents(&out), contents(&reference));
        }
    }
    // `report` reads one copy and says so, or refuses the disagreeing copies.
    let out = d.join("dup-false");
    copy_runs_file(
        &output::table_files(&out, Table::Runs).unwrap()[0],
        &out.join("runs/s1of1-eeeeeeee-000000.parquet"),
        false,
    );
    let o = formation(&["report", s(&out)]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let text = stdout(&o);
    assert!(
        text.contains("8 runs have identical extra copies; one kept, dropped 8 runs rows"),
        "{text}"
    );
    let o = formation(&["report", s(&d.join("dup-true"))]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("`m1_max_m`"), "{}", stderr(&o));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_truncated_or_foreign_file_is_quarantined_and_its_runs_run_again() {
    let d = tmp("torn");
    let sweep = quick(&d);
    let reference = d.join("reference");
    run_ok(&[
        "sweep",
        s(&sweep),
        "--out",
        s(&reference),
        "--quiet",
        "--jobs",
        "1",
    ]);
    // Another sweep's file, copied into runs/.
    let other = sweep_file(
        &d,
        "other",
        "seeds = 2\n[axes]\n\"uncertainty.psi_b_deg\" = [0.0, 5.0, 10.0, 15.0]\n[set]\n\"sim.duration_s\" = 5.0\n",
    );
    let foreign = d.join("foreign");
    run_ok(&["sweep", s(&other), "--out", s(&foreign), "--quiet"]);

    let out = d.join("damaged");
    run_ok(&[
        "sweep",
        s(&sweep),
        "--out",
        s(&out),
        "--quiet",
        "--batch-runs",
        "8",
    ]);
    let files = output::table_files(&out, Table::Runs).unwrap();
    let victim = &files[1];
    let bytes = std::fs::read(victim).unwrap();
    std::fs::write(victim, &bytes[..bytes.len() / 2]).unwrap();
    let ff = &output::table_files(&foreign, Table::Runs).unwrap()[0];
    std::fs::copy(ff, out.join("runs/s1of1-0f0f0f0f-000000.parquet")).unwrap();
    std::fs::remove_file(out.join("_SUCCESS")).unwrap();

    let o = formation(&["sweep", s(&sweep), "--out", s(&out), "--resume"]);
    let err = stderr(&o);
    eprintln!("{err}");
    assert_eq!(o.status.code(), Some(0), "{err}");
    let name = victim.file_name().unwrap().to_string_lossy().into_owned();
    assert!(err.contains(&format!("quarantined batch {name}")), "{err}");
    assert!(err.contains("unreadable"), "{err}");
    assert!(
        err.contains("foreign: written by a sweep with plan fingerprint"),
        "{err}"
    );
    assert!(err.contains("(8 run now, 32 already done"), "{err}");
    // The original bytes, untouched, beside a note of why.
    let q = out.join("_quarantine");
    assert_eq!(
        std::fs::read(q.join("runs").join(&name)).unwrap(),
        &bytes[..bytes.len() / 2]
    );
    let note = std::fs::read_to_string(q.join(format!("{name}.txt"))).unwrap();
    assert!(
        note.contains("why: runs/") && note.contains("unreadable"),
        "{note}"
    );
    assert_eq!(
        std::fs::read(q.join("runs/s1of1-0f0f0f0f-000000.parquet")).unwrap(),
        std::fs::read(ff).unwrap()
    );
    assert!(out.join("_SUCCESS").is_file());
    assert_eq!(contents(&out), contents(&reference));
    std::fs::remove_dir_all(&d).unwrap();
}
