//! `formation sweep` as a user meets it (CONTRACT.md "Commands", "Output dataset",
//! "Determinism"): results independent of `--jobs` and `--shard`, a dataset that survives
//! SIGKILL and Ctrl-C and resumes, failing runs isolated, bad input refused before anything is
//! written, and one readable table.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use experiments::output::{self, Table};
use experiments::record::RunRow;

use crate::common::{HOVER, bin, formation, refused, s, stderr, tmp, write};

const SMOKE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../sweeps/smoke.toml");

/// A sweep file over the bundled hover scenario.
fn sweep_file(dir: &Path, body: &str) -> PathBuf {
    write(
        dir,
        "s.toml",
        &format!("name = \"t\"\nscenario = \"{HOVER}\"\n{body}"),
    )
}

/// Everything of a row that must not depend on scheduling (all but `wall_time_s`), floats by
/// their bits.
fn key(r: &RunRow) -> String {
    let b = |x: f64| format!("{:016x}", x.to_bits());
    format!(
        "{} seed={} swept={:?} m1={} {} {} {} n={} broke={} rec={} m2={} ttb={:?} col={} sim={} \
         rate={} {} {:?} {} cfg={}",
        r.run_id,
        r.seed,
        r.swept,
        b(r.m1_max_m),
        b(r.m1_mean_m),
        b(r.m1_final_m),
        b(r.m1_std_m),
        r.m1_samples,
        r.broke,
        r.recovered,
        r.m2_fail,
        r.time_to_break_s.map(f64::to_bits),
        r.collisions,
        b(r.sim_time_s),
        b(r.rate_hz),
        r.status.as_str(),
        r.error,
        r.engine_version,
        r.config_toml.len(),
    )
}

/// The dataset as a set of row keys; panics on a duplicate run id.
fn dataset(dir: &Path) -> BTreeSet<String> {
    let rows = output::read_runs(dir).unwrap();
    let ids: BTreeSet<&str> = rows.iter().map(|r| r.run_id.as_str()).collect();
    assert_eq!(
        ids.len(),
        rows.len(),
        "duplicate run_id in {}",
        dir.display()
    );
    rows.iter().map(key).collect()
}

/// Every non-hidden file under DIR is a dataset file that reads; nothing else is there.
fn assert_clean(dir: &Path) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') {
            continue;
        }
        let ok = name == "_SUCCESS"
            || (name.starts_with("manifest") && name.ends_with(".json"))
            || ["runs", "segments", "measurements", "series"].contains(&name.as_str());
        assert!(ok, "stray file {name} in {}", dir.display());
        if name.ends_with(".json") {
            let t = std::fs::read_to_string(e.path()).unwrap();
            serde_json::from_str::<serde_json::Value>(&t).expect("manifest parses");
        }
    }
    for t in Table::ALL {
        let d = dir.join(t.dir_name());
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if !name.starts_with('.') {
                assert!(name.ends_with(".parquet"), "stray {name}");
            }
        }
        output::read_table(dir, t).expect("every final file reads");
    }
}

#[test]
fn results_do_not_depend_on_jobs_or_shards() {
    let a = tmp("jobs1");
    let b = tmp("jobs2");
    let c = tmp("shards");
    let o = formation(&[
        "sweep",
        SMOKE,
        "--out",
        s(&a),
        "--jobs",
        "1",
        "--quiet",
        "--batch-runs",
        "3",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let o = formation(&["sweep", SMOKE, "--out", s(&b), "--jobs", "2"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("16 of 16 runs written"),
        "{}",
        stderr(&o)
    );
    // Three shards at once into one DIR.
    let shards: Vec<_> = (1..=3)
        .map(|k| {
            bin()
                .args(["sweep", SMOKE, "--out", s(&c), "--jobs", "1", "--quiet"])
                .args(["--shard", &format!("{k}/3")])
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for sh in shards {
        let o = sh.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    }
    assert!(
        !c.join("_SUCCESS").exists(),
        "only finalize writes _SUCCESS"
    );
    let o = formation(&["sweep", SMOKE, "--out", s(&c), "--finalize"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for d in [&a, &b, &c] {
        assert!(d.join("_SUCCESS").is_file(), "{}", d.display());
        assert_clean(d);
    }
    for k in 1..=3 {
        assert!(c.join(format!("manifest-{k}-of-3.json")).is_file());
    }
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(c.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["counts"]["written"], 16);
    assert_eq!(m["shards"].as_array().unwrap().len(), 3);
    assert_eq!(m["axes"][0]["key"], "formation.n_uav");
    assert_eq!(m["provenance"]["engine_version"], engine::ENGINE_VERSION);

    let (da, db, dc) = (dataset(&a), dataset(&b), dataset(&c));
    assert_eq!(da.len(), 16);
    assert_eq!(da, db, "--jobs 1 vs --jobs 2");
    assert_eq!(da, dc, "--jobs 1 vs 3 shards");

    // One table: batches of 3 runs → several files with one schema, swept columns typed.
    let batches = output::read_table(&a, Table::Runs).unwrap();
    assert!(batches.len() >= 6, "{} files", batches.len());
    assert_eq!(batches.iter().map(|b| b.num_rows()).sum::<usize>(), 16);
    let schema = batches[0].schema();
    assert!(batches.iter().all(|b| b.schema() == schema));
    use arrow_schema::DataType;
    assert_eq!(
        schema
            .field_with_name("formation.n_uav")
            .unwrap()
            .data_type(),
        &DataType::Int64
    );
    assert_eq!(
        schema
            .field_with_name("uncertainty.psi_b_deg")
            .unwrap()
            .data_type(),
        &DataType::Float64
    );
    python_reads(&a, 16);

    // The report: one line per cell.
    let rep = tmp("report");
    let o = formation(&["report", s(&a), "--out", s(&rep)]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("M1 mean ± std"), "{text}");
    let csv = std::fs::read_to_string(rep.join("m1_m2_by_cell.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5, "{csv}");
    assert!(rep.join("report.md").is_file());

    // --dry-run on a finished DIR: everything done, nothing written.
    let o = formation(&["sweep", SMOKE, "--out", s(&a), "--dry-run"]);
    assert_eq!(o.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&o.stdout).contains("16 done ok"));
    for d in [a, b, c, rep] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

/// Reads the dataset with Polars or DuckDB when Python has one; otherwise says so.
fn python_reads(dir: &Path, rows: usize) {
    let glob = format!("{}/runs/*.parquet", dir.display());
    let scripts = [
        (
            "polars",
            format!("import polars as pl; print(pl.scan_parquet('{glob}').collect().height)"),
        ),
        (
            "duckdb",
            format!(
                "import duckdb; print(duckdb.sql(\"select count(*) from read_parquet('{glob}')\").fetchone()[0])"
            ),
        ),
    ];
    for (module, code) in scripts {
        let has = Command::new("python3")
            .args(["-c", &format!("import {module}")])
            .output()
            .is_ok_and(|o| o.status.success());
        if !has {
            continue;
        }
        let o = Command::new("python3")
            .args(["-c", &code])
            .output()
            .unwrap();
        assert!(o.status.success(), "{module}: {}", stderr(&o));
        assert_eq!(String::from_utf8_lossy(&o.stdout).trim(), rows.to_string());
        eprintln!("read back with {module}: {rows} rows");
        return;
    }
    eprintln!("notice: neither polars nor duckdb in python3; skipping the Python read-back");
}

/// A sweep slow enough to be killed mid-way: 48 runs of ≈ 20 ms.
fn slow_sweep(dir: &Path) -> PathBuf {
    sweep_file(
        dir,
        "seeds = 12\n[axes]\n\"uncertainty.psi_b_deg\" = [0.0, 5.0, 10.0, 15.0]\n[set]\n\"sim.duration_s\" = 16.0\n",
    )
}

#[test]
fn sigkill_at_random_moments_then_resume_gives_the_uninterrupted_dataset() {
    let d = tmp("kill");
    let sweep = slow_sweep(&d);
    let reference = d.join("reference");
    let t0 = std::time::Instant::now();
    let o = formation(&["sweep", s(&sweep), "--out", s(&reference), "--quiet"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // Kill moments are fractions of the uninterrupted sweep's own wall time (2–10 % each), so
    // that 8 attempts never finish the work whatever the machine's speed or load.
    let ref_ms = t0.elapsed().as_millis() as u64;

    let out = d.join("killed");
    let mut x = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
        | 1;
    eprintln!("kill schedule seed {x}");
    let mut kills = 0;
    for _ in 0..8 {
        // xorshift: a different schedule every time the test runs.
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let delay = Duration::from_millis(ref_ms * (2 + x % 9) / 100 + 5);
        let mut child = bin()
            .args(["sweep", s(&sweep), "--out", s(&out), "--resume", "--quiet"])
            .args(["--batch-runs", "3", "--jobs", "2"])
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(delay);
        if child.try_wait().unwrap().is_none() {
            child.kill().unwrap(); // SIGKILL on Unix
            kills += 1;
        }
        child.wait().unwrap();
        if out.is_dir() {
            assert_clean(&out);
            let _ = dataset(&out); // no duplicates at any moment
        }
    }
    assert!(kills >= 5, "only {kills} kills landed");
    let o = formation(&["sweep", s(&sweep), "--out", s(&out), "--resume", "--quiet"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(out.join("_SUCCESS").is_file());
    assert_clean(&out);
    assert_eq!(dataset(&out), dataset(&reference));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn ctrl_c_writes_in_flight_runs_and_exits_130() {
    let d = tmp("ctrlc");
    let sweep = slow_sweep(&d);
    let out = d.join("out");
    let child = bin()
        .args(["sweep", s(&sweep), "--out", s(&out), "--jobs", "2"])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(250));
    let k = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
    let o = child.wait_with_output().unwrap();
    if !k.is_ok_and(|s| s.success()) {
        eprintln!("notice: no `kill` command; skipping the Ctrl-C check");
        return;
    }
    if o.status.code() == Some(0) {
        eprintln!("notice: the sweep finished before the signal; nothing to check");
        return;
    }
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert!(stderr(&o).contains("--resume"), "{}", stderr(&o));
    assert!(!out.join("_SUCCESS").exists());
    assert_clean(&out);
    let n = dataset(&out).len();
    assert!(n < 48, "{n}");
    let o = formation(&["sweep", s(&sweep), "--out", s(&out), "--resume", "--quiet"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(dataset(&out).len(), 48);
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_failing_cell_is_isolated_and_retried_without_duplicates() {
    let d = tmp("faults");
    let sweep = sweep_file(
        &d,
        "seeds = 2\n[axes]\n\"debug.panic_at_s\" = [1.0, 100.0]\n\"debug.nan_at_s\" = [1.5, 100.0]\n[set]\n\"sim.duration_s\" = 3.0\n",
    );
    let out = d.join("out");
    let o = formation(&["sweep", s(&sweep), "--out", s(&out), "--jobs", "2"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(!err.contains("panicked at"), "panic spam on stderr:\n{err}");
    assert!(err.contains("4 panicked"), "{err}");
    let rows = output::read_runs(&out).unwrap();
    assert_eq!(rows.len(), 8);
    let count = |st: &str| rows.iter().filter(|r| r.status.as_str() == st).count();
    assert_eq!(
        (count("ok"), count("diverged"), count("panicked")),
        (2, 2, 4)
    );
    for r in &rows {
        match r.status.as_str() {
            "ok" => assert!(r.error.is_none()),
            "panicked" => {
                let e = r.error.as_deref().unwrap();
                assert!(e.contains("panic_at_s") && e.contains("(at "), "{e}");
            }
            _ => assert!(!r.error.as_deref().unwrap().is_empty()),
        }
    }
    assert!(
        out.join("_SUCCESS").is_file(),
        "every planned run has a row"
    );

    // --resume alone skips the failed runs; --retry-failed re-runs them in place.
    let o = formation(&["sweep", s(&sweep), "--out", s(&out), "--resume"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("0 run now, 8 already done"),
        "{}",
        stderr(&o)
    );
    let before = dataset(&out);
    let o = formation(&["sweep", s(&sweep), "--out", s(&out), "--retry-failed"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("6 run now, 2 already done"),
        "{}",
        stderr(&o)
    );
    assert_eq!(dataset(&out), before, "same results, no duplicate rows");
    assert_clean(&out);
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn bad_input_is_refused_before_anything_is_written() {
    let d = tmp("bad");
    let out = d.join("never");
    let cases: &[(&str, &[&str])] = &[
        ("seeds = 2\n[axes\n", &["s.toml:4:", "malformed TOML"]),
        (
            "seeds = 2\n[axes]\n\"uncertainty.psi_bdeg\" = [1.0]\n",
            &[
                "s.toml:5:1",
                "unknown key `uncertainty.psi_bdeg`",
                "did you mean `uncertainty.psi_b_deg`",
            ],
        ),
        (
            "seed = 2\n",
            &["unknown key `seed`", "did you mean `seeds`"],
        ),
        (
            "seeds = 2\n[axes]\n\"formation.n_uav\" = [2, \"three\"]\n",
            &["s.toml:5:25", "wrong type", "`formation.n_uav`"],
        ),
        (
            "seeds = 2\n[axes]\n\"sim.duration_s\" = [5.0, -1.0]\n",
            &["s.toml:5:26", "`sim.duration_s`", "> 0"],
        ),
        (
            "seeds = 2\n[axes]\n\"formation.n_uav\" = []\n",
            &["s.toml:5:", "empty axis `formation.n_uav`"],
        ),
        ("seeds = 0\n", &["s.toml:3:9", "`seeds`", "count ≥ 1"]),
        (
            "seeds = 2\nmode = \"zip\"\n[axes]\n\"formation.n_uav\" = [2, 3]\n\"uncertainty.psi_b_deg\" = [0.0]\n",
            &["unequal length", "`formation.n_uav` has 2"],
        ),
        (
            "seeds = 2\n[axes]\n\"formation.n_uav\" = [3]\n[set]\n\"formation.n_uav\" = 4\n",
            &["both swept and fixed"],
        ),
    ];
    for (body, needles) in cases {
        let f = sweep_file(&d, body);
        refused(&["sweep", s(&f), "--out", s(&out)], &out, needles);
        let o = formation(&["check", s(&f)]);
        assert_eq!(o.status.code(), Some(2), "check {body}");
    }
    // Missing scenario file, relative to the sweep file.
    let f = write(&d, "m.toml", "scenario = \"nowhere.toml\"\nseeds = 1\n");
    refused(
        &["sweep", s(&f), "--out", s(&out)],
        &out,
        &[
            "m.toml:1:12",
            "cannot read the scenario file",
            "nowhere.toml",
        ],
    );
    // A bad --set.
    let good = sweep_file(&d, "seeds = 1\n");
    refused(
        &[
            "sweep",
            s(&good),
            "--out",
            s(&out),
            "--set",
            "sim.durtion_s=3",
        ],
        &out,
        &["--set sim.durtion_s=3", "did you mean `sim.duration_s`"],
    );
    // An unwritable DIR: a path under a regular file.
    let file = write(&d, "plain-file", "x");
    let under = file.join("sub");
    refused(
        &["sweep", s(&good), "--out", s(&under)],
        &under,
        &["cannot", "plain-file"],
    );
    // A non-empty DIR without --resume: refused, left as it was.
    let full = d.join("full");
    write(&full, "notes.txt", "mine");
    let o = formation(&["sweep", s(&good), "--out", s(&full)]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--resume"), "{}", stderr(&o));
    assert_eq!(std::fs::read_dir(&full).unwrap().count(), 1);
    // --shards disagreeing with the scheduler.
    let o = bin()
        .args([
            "sweep",
            s(&good),
            "--out",
            s(&out),
            "--shard",
            "auto",
            "--shards",
            "4",
        ])
        .env("SLURM_ARRAY_TASK_ID", "0")
        .env("SLURM_ARRAY_TASK_MIN", "0")
        .env("SLURM_ARRAY_TASK_COUNT", "3")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("--shards 4 disagrees"),
        "{}",
        stderr(&o)
    );
    let o = bin()
        .args(["sweep", s(&good), "--out", s(&out), "--shard", "auto"])
        .env("JOB_COMPLETION_INDEX", "1")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(!out.exists());
    // A resume into a dataset of another engine version is refused unless --force.
    let old = d.join("old");
    let o = formation(&[
        "sweep",
        s(&good),
        "--out",
        s(&old),
        "--quiet",
        "--set",
        "sim.duration_s=2",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let m = old.join("manifest.json");
    let text = std::fs::read_to_string(&m).unwrap().replace(
        &format!("\"engine_version\": \"{}\"", engine::ENGINE_VERSION),
        "\"engine_version\": \"0.0.0-old\"",
    );
    std::fs::write(&m, text).unwrap();
    let resume_old = |flags: &[&str]| {
        let mut args = vec!["sweep", s(&good), "--out", s(&old), "--resume"];
        args.extend_from_slice(flags);
        args.extend_from_slice(&["--set", "sim.duration_s=2"]);
        formation(&args)
    };
    let o = resume_old(&[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("0.0.0-old"), "{}", stderr(&o));
    let o = resume_old(&["--force", "--quiet"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn plain_progress_lines_when_not_a_terminal() {
    let d = tmp("progress");
    let sweep = sweep_file(&d, "seeds = 3\n[set]\n\"sim.duration_s\" = 2.0\n");
    let out = d.join("out");
    let started = Instant::now();
    let o = formation(&["sweep", s(&sweep), "--out", s(&out)]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("3 of 3 runs (100 %)"), "{err}");
    assert!(
        err.lines().last().unwrap().contains("3 of 3 runs written"),
        "{err}"
    );
    let rows = output::read_runs(&out).unwrap();
    let seeds: BTreeMap<u64, &str> = rows.iter().map(|r| (r.seed, r.sweep.as_str())).collect();
    assert_eq!(seeds.keys().copied().collect::<Vec<_>>(), vec![0, 1, 2]);
    assert_eq!(seeds[&0], "t");
    assert!(started.elapsed() < Duration::from_secs(30));
    let o = formation(&["sweep", s(&sweep), "--out", s(&d.join("q")), "--quiet"]);
    assert!(o.stderr.is_empty() && o.stdout.is_empty());
    std::fs::remove_dir_all(&d).unwrap();
}

/// Used by `sweeps/cluster/test-slurm-local.sh`: the datasets in `FORMATION_COMPARE_A` and
/// `FORMATION_COMPARE_B` hold the same set of (run_id, metric columns).
#[test]
#[ignore = "run by sweeps/cluster/test-slurm-local.sh"]
fn compare_datasets_from_env() {
    let (Ok(a), Ok(b)) = (
        std::env::var("FORMATION_COMPARE_A"),
        std::env::var("FORMATION_COMPARE_B"),
    ) else {
        panic!("set FORMATION_COMPARE_A and FORMATION_COMPARE_B to two dataset directories");
    };
    let (da, db) = (dataset(Path::new(&a)), dataset(Path::new(&b)));
    assert!(!da.is_empty(), "{a} is empty");
    assert_eq!(da, db, "{a} and {b} differ");
    eprintln!("{} runs, identical (run_id and metric columns)", da.len());
}
