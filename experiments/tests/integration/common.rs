//! What the CLI and sweep tests share: the `formation` binary with a clean environment, fresh
//! temporary directories, files written into them, and exit checks of refused input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

/// The bundled hover scenario.
pub const HOVER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/hover.toml");

/// The `formation` binary, without the scheduler variables of an enclosing job (they select a
/// sweep shard, CONTRACT.md "Commands").
pub fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_formation"));
    for v in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_MIN",
        "SLURM_ARRAY_TASK_COUNT",
        "SLURM_ARRAY_TASK_STEP",
        "SLURM_CPUS_PER_TASK",
        "JOB_COMPLETION_INDEX",
    ] {
        c.env_remove(v);
    }
    c
}

/// Runs `formation ARGS` to completion.
pub fn formation(args: &[&str]) -> Output {
    bin()
        .args(args)
        .output()
        .expect("the formation binary runs")
}

/// A fresh, unique directory under the system temp dir (not created).
pub fn tmp(name: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let d = std::env::temp_dir().join(format!(
        "formation-it-{}-{}-{name}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Writes `text` to `dir/name` (creating `dir`) and returns that path.
pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// The process's stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The process's stdout as text.
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A path as a command-line argument.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Runs `formation ARGS` on bad input; checks exit 2, every needle in stderr, and that `out`
/// was not created. Returns stderr.
pub fn refused(args: &[&str], out: &Path, needles: &[&str]) -> String {
    let o = formation(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "`{n}` not in:\n{err}");
    }
    assert!(!out.exists(), "{} was created", out.display());
    err
}
