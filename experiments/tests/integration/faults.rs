//! The fault-injection driver (CONTRACT.md "Integrity"): seeded, replayable schedules of combined
//! faults on one sharded sweep — two or three shard processes started together (now and then a
//! duplicate of one), killed with SIGKILL at random moments, for one to three rounds; then a
//! random final file truncated or zeroed, a foreign file dropped into `runs/`, and, where the
//! machine can mount a small tmpfs, the whole thing written onto a file system that fills up
//! (and is then grown, as a user frees space). Every schedule ends with each shard resumed and
//! `--finalize`, and must give exactly the dataset of an uninterrupted `--jobs 1` run: the same
//! run ids, every table bit for bit (wall time aside), nothing missing, nothing twice.
//!
//! `reduced` (CI) runs a few schedules; the full set is
//! `FORMATION_FAULT_SCHEDULES=200 cargo test --release -p experiments -- --ignored faults::full
//! --nocapture`. `FORMATION_FAULT_SEED=S` picks the seed, `FORMATION_FAULT_ONLY=I` replays one
//! schedule; a failing schedule prints both.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use experiments::output::{self, Table};

use crate::common::{bin, formation, s, stderr, tmp};
use crate::datasets::{contents, sweep_file};

/// xorshift64*: the schedule's only randomness, so a seed replays it.
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1)
    }
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
    fn chance(&mut self, percent: u64) -> bool {
        self.below(100) < percent
    }
}

/// What happened in one schedule, for the summary.
#[derive(Debug, Default)]
struct Tally {
    processes: usize,
    kills: usize,
    refused: usize,
    disk_full_exits: usize,
    truncated: usize,
    zeroed: usize,
    foreign: usize,
    full_disk: usize,
    no_locks: usize,
    quarantined_unreadable: usize,
    quarantined_foreign: usize,
    quarantined_torn: usize,
    skipped_as_written_meanwhile: usize,
    deduplicated_runs: usize,
}

impl Tally {
    fn count(&mut self, err: &str) {
        for l in err.lines().filter(|l| l.starts_with("quarantined batch")) {
            if l.contains("torn batch") {
                self.quarantined_torn += 1;
            } else if l.contains("foreign") {
                self.quarantined_foreign += 1;
            } else {
                self.quarantined_unreadable += 1;
            }
        }
        if let Some(n) = err
            .split(" runs had identical extra copies")
            .next()
            .filter(|_| err.contains("identical extra copies"))
            .and_then(|h| h.rsplit('\n').next())
            .and_then(|n| n.trim().parse::<usize>().ok())
        {
            self.deduplicated_runs += n;
        }
        if let Some(n) = err
            .split(" skipped (written by another writer meanwhile)")
            .next()
            .filter(|_| err.contains("written by another writer meanwhile"))
            .and_then(|h| h.rsplit(' ').next())
            .and_then(|n| n.trim().parse::<usize>().ok())
        {
            self.skipped_as_written_meanwhile += n;
        }
    }
}

/// A tmpfs mounted over a directory for the full-disk fault; unmounted on drop.
struct Mount(PathBuf);

impl Mount {
    fn tmpfs(at: &Path, size: &str) -> Option<Mount> {
        std::fs::create_dir_all(at).ok()?;
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs", s(at)])
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|st| st.success());
        ok.then(|| Mount(at.to_owned()))
    }
    fn grow(&self, size: &str) {
        let st = Command::new("mount")
            .args(["-o", &format!("remount,size={size}"), s(&self.0)])
            .status()
            .unwrap();
        assert!(
            st.success(),
            "cannot grow the tmpfs at {}",
            self.0.display()
        );
    }
}

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.0).status();
    }
}

/// Whether this machine lets the test mount a tmpfs (root in a container usually can).
fn can_mount(d: &Path) -> bool {
    Mount::tmpfs(&d.join("probe-mount"), "64k").is_some()
}

/// Every final Parquet file of DIR.
fn final_files(dir: &Path) -> Vec<PathBuf> {
    Table::ALL
        .iter()
        .flat_map(|t| output::table_files(dir, *t).unwrap_or_default())
        .collect()
}

struct World {
    sweep: PathBuf,
    reference: std::collections::BTreeMap<&'static str, Vec<String>>,
    ref_ms: u64,
    foreign_file: PathBuf,
    mount_ok: bool,
}

fn world(d: &Path) -> World {
    // 24 traced runs of ≈ 20 ms: `runs` and `series` files, so batches have siblings.
    let sweep = sweep_file(
        d,
        "faults",
        "seeds = 6\ntrace = true\n[axes]\n\"uncertainty.psi_b_deg\" = [0.0, 5.0, 10.0, 15.0]\n[set]\n\"sim.duration_s\" = 12.0\n",
    );
    let reference = d.join("reference");
    let t = Instant::now();
    let o = formation(&[
        "sweep",
        s(&sweep),
        "--out",
        s(&reference),
        "--jobs",
        "1",
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let ref_ms = t.elapsed().as_millis() as u64;
    let other = sweep_file(
        d,
        "foreign",
        "seeds = 2\n[axes]\n\"uncertainty.psi_b_deg\" = [20.0]\n[set]\n\"sim.duration_s\" = 3.0\n",
    );
    let foreign = d.join("foreign");
    let o = formation(&["sweep", s(&other), "--out", s(&foreign), "--quiet"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let mount_ok = can_mount(d);
    if !mount_ok {
        eprintln!("notice: cannot mount a tmpfs here (needs root); the full-disk fault is skipped");
    }
    World {
        sweep,
        reference: contents(&reference),
        ref_ms,
        foreign_file: output::table_files(&foreign, Table::Runs).unwrap()[0].clone(),
        mount_ok,
    }
}

/// One schedule; panics (after printing it) when the dataset is not the reference.
fn schedule(w: &World, d: &Path, seed: u64, i: u64, tally: &mut Tally) {
    let mut rng = Rng::new(seed ^ (i << 32) ^ i);
    let mut plan: Vec<String> = Vec::new();
    let out = d.join(format!("schedule-{i}"));
    let n = 2 + rng.below(2);
    let full_disk = w.mount_ok && rng.chance(25);
    let _mount = if full_disk {
        tally.full_disk += 1;
        plan.push("full disk: DIR on a 192 KiB tmpfs, grown to 64 MiB before the resume".into());
        Some(Mount::tmpfs(&out, "192k").expect("tmpfs"))
    } else {
        None
    };
    // Now and then a file system without locks: the re-checks and the deduplication alone must
    // keep one row per run, with duplicate writers really running side by side.
    let no_locks = rng.chance(30);
    if no_locks {
        tally.no_locks += 1;
        plan.push("no locks (as on a network file system without them)".into());
    }
    let rounds = 1 + rng.below(3);
    for round in 0..rounds {
        let mut shards: Vec<u64> = (1..=n).collect();
        if no_locks || rng.chance(35) {
            shards.push(1 + rng.below(n));
        }
        let mut children = Vec::new();
        for &k in &shards {
            let batch = (1 + rng.below(3)).to_string();
            let mut cmd = bin();
            cmd.args(["sweep", s(&w.sweep), "--out", s(&out), "--resume"])
                .args([
                    "--shard",
                    &format!("{k}/{n}"),
                    "--jobs",
                    "1",
                    "--batch-runs",
                    &batch,
                ])
                .stderr(Stdio::piped());
            if no_locks {
                cmd.env(experiments::sweep::lock::NO_LOCKS_ENV, "1");
            }
            let child = cmd.spawn().unwrap();
            // A kill moment within the uninterrupted sweep's wall time, or none.
            let kill = rng.chance(75).then(|| w.ref_ms * rng.below(80) / 100 + 1);
            plan.push(format!(
                "round {round}: shard {k}/{n} batch {batch}, kill at {kill:?} ms"
            ));
            children.push((child, kill));
            tally.processes += 1;
        }
        let t = Instant::now();
        for (mut child, kill) in children {
            if let Some(ms) = kill {
                let at = Duration::from_millis(ms);
                if let Some(left) = at.checked_sub(t.elapsed()) {
                    std::thread::sleep(left);
                }
                if child.try_wait().unwrap().is_none() {
                    child.kill().unwrap();
                    tally.kills += 1;
                }
            }
            let o = child.wait_with_output().unwrap();
            let err = stderr(&o);
            tally.count(&err);
            match o.status.code() {
                Some(2) if err.contains("another writer holds shard") => tally.refused += 1,
                Some(1) if err.contains("disk is full") => tally.disk_full_exits += 1,
                _ => {}
            }
        }
    }
    if let Some(m) = &_mount {
        m.grow("64m");
    }
    // Damage to a final file, as a bad copy or a crashed client would do it.
    let files = final_files(&out);
    if !files.is_empty() && rng.chance(60) {
        let f = &files[rng.below(files.len() as u64) as usize];
        let bytes = std::fs::read(f).unwrap();
        if rng.chance(60) {
            let len = rng.below(bytes.len() as u64) as usize;
            std::fs::write(f, &bytes[..len]).unwrap();
            plan.push(format!("truncated {} to {len} bytes", f.display()));
            tally.truncated += 1;
        } else {
            std::fs::write(f, vec![0u8; bytes.len()]).unwrap();
            plan.push(format!("zeroed {}", f.display()));
            tally.zeroed += 1;
        }
    }
    if rng.chance(40) {
        std::fs::create_dir_all(out.join("runs")).unwrap();
        let to = out.join(format!("runs/s1of{n}-f0f0f0f0-000000.parquet"));
        std::fs::copy(&w.foreign_file, &to).unwrap();
        plan.push(format!("foreign file {}", to.display()));
        tally.foreign += 1;
    }
    // Recovery: every shard resumed, then finalized.
    let show = |plan: &[String], why: &str| -> String {
        format!(
            "schedule {i} (replay: FORMATION_FAULT_SEED={seed} FORMATION_FAULT_ONLY={i}) \
             failed: {why}\n  {}",
            plan.join("\n  ")
        )
    };
    for k in 1..=n {
        let o = formation(&[
            "sweep",
            s(&w.sweep),
            "--out",
            s(&out),
            "--resume",
            "--shard",
            &format!("{k}/{n}"),
            "--jobs",
            "1",
        ]);
        let err = stderr(&o);
        tally.count(&err);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            show(&plan, &format!("resume of shard {k}: {err}"))
        );
    }
    let o = formation(&["sweep", s(&w.sweep), "--out", s(&out), "--finalize"]);
    let err = stderr(&o);
    tally.count(&err);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        show(&plan, &format!("finalize: {err}"))
    );
    assert!(
        out.join("_SUCCESS").is_file(),
        "{}",
        show(&plan, "no _SUCCESS")
    );
    let got = contents(&out);
    if got != w.reference {
        let mut why = String::new();
        for (t, rows) in &w.reference {
            let g = &got[t];
            if g != rows {
                why.push_str(&format!(
                    "{t}: {} rows, the reference has {}; ",
                    g.len(),
                    rows.len()
                ));
            }
        }
        panic!("{}", show(&plan, &format!("the dataset differs: {why}")));
    }
    drop(_mount);
    let _ = std::fs::remove_dir_all(&out);
}

fn drive(default_schedules: u64) {
    let d = tmp("faults");
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<u64>().ok());
    let seed = env("FORMATION_FAULT_SEED").unwrap_or(20_261_219);
    let count = env("FORMATION_FAULT_SCHEDULES").unwrap_or(default_schedules);
    let only = env("FORMATION_FAULT_ONLY");
    let w = world(&d);
    let mut tally = Tally::default();
    let t = Instant::now();
    let list: Vec<u64> = match only {
        Some(i) => vec![i],
        None => (0..count).collect(),
    };
    for &i in &list {
        schedule(&w, &d, seed, i, &mut tally);
    }
    eprintln!(
        "fault injection: seed {seed}, {} schedules passed in {:.0} s (reference sweep {} ms): \
         {tally:?}",
        list.len(),
        t.elapsed().as_secs_f64(),
        w.ref_ms
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// The CI-sized set.
#[test]
fn reduced() {
    drive(24);
}

/// The full set (see the module's documentation for the command).
#[test]
#[ignore = "the full fault-injection set takes several minutes; run it with --ignored"]
fn full() {
    drive(200);
}
