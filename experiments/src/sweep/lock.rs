//! Who may write a sweep's DIR at the same time (CONTRACT.md "Output dataset", "Locks"): advisory
//! OS file locks (`flock`), held for a writer's whole life and released by the kernel when it
//! dies, kill -9 included, so no lock is ever stale.
//!
//! - `DIR/.lock`: an unsharded writer and `--finalize` hold it exclusively, every shard writer
//!   holds it shared, so an unsharded writer excludes every other writer and `--finalize` waits
//!   for none;
//! - `DIR/.lock-s<K>of<N>`: shard K of N holds it exclusively, so two writers of one shard
//!   exclude each other while the other shards of the sharding run beside them; a shard writer
//!   also probes the shard locks of every *other* shard count and refuses while one is held;
//! - `DIR/.lock-gate`: held (blocking, for microseconds) while a writer takes the locks above,
//!   so the probes of different shard counts never race each other;
//! - `DIR/.lock-rewrite`: held (blocking) while rows are dropped from a shared file
//!   (`--retry-failed`, duplicates) or files are moved to `_quarantine/`, so two processes never
//!   lose each other's edits. It replaces a directory lock that was broken after two minutes;
//!   an OS lock needs no such rule.
//!
//! The holder of a writer lock writes its host, pid, start time, shard and file prefix into the
//! lock file, for the refusal message of the next writer. Where the file system does not
//! support locks (some network file systems answer `ENOLCK`), the writer says so and goes on:
//! the re-check of what is written before every batch ([`super::recheck`]) still keeps one row
//! per run.

use std::fs::{self, File, OpenOptions, TryLockError};
use std::io::{self, Read, Seek, Write};
use std::path::{Path, PathBuf};
use std::time::SystemTime;

use super::dir::{DirError, Shard};
use crate::manifest::rfc3339_utc;

/// Set in the environment, every writer behaves as on a file system without locks: a test hook
/// for the re-checks and the deduplication, which must keep one row per run on their own.
pub const NO_LOCKS_ENV: &str = "FORMATION_TEST_NO_LOCKS";

/// What a process is about to do in DIR.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// Run (part of) the sweep as this shard (`1/1`: unsharded).
    Writer(Shard),
    /// `--finalize`: check, deduplicate, quarantine and merge, with no writer alive.
    Finalize,
}

/// The locks a writer or `--finalize` holds; dropping it (or dying) releases them.
#[derive(Debug)]
pub struct DirLock {
    _files: Vec<File>,
    /// Locks are not supported where DIR lives; the re-checks alone keep one row per run.
    pub unsupported: bool,
}

/// One holder of a lock, as its lock file describes it.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Holder {
    /// Host name.
    pub host: String,
    /// Process id.
    pub pid: String,
    /// When it took the lock (RFC 3339 UTC).
    pub since: String,
    /// `shard K/N`, `a writer of the whole sweep` or `a --finalize`.
    pub shard: String,
}

impl std::fmt::Display for Holder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} (host {}, pid {}, since {})",
            self.shard, self.host, self.pid, self.since
        )
    }
}

fn open(path: &Path) -> Result<File, DirError> {
    // No truncation: the file may be held by another process whose description it carries.
    OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(|e| DirError::Usage(format!("cannot open the lock {}: {e}", path.display())))
}

/// The lock is not supported by the file system (rather than held by someone).
fn is_unsupported(e: &io::Error) -> bool {
    matches!(e.raw_os_error(), Some(37) | Some(38) | Some(95)) // ENOLCK, ENOSYS, EOPNOTSUPP
        || e.kind() == io::ErrorKind::Unsupported
}

enum Try {
    Got,
    Held,
    Unsupported,
}

fn try_exclusive(f: &File, path: &Path) -> Result<Try, DirError> {
    match f.try_lock() {
        Ok(()) => Ok(Try::Got),
        Err(TryLockError::WouldBlock) => Ok(Try::Held),
        Err(TryLockError::Error(e)) if is_unsupported(&e) => Ok(Try::Unsupported),
        Err(TryLockError::Error(e)) => Err(lock_io(path, e)),
    }
}

fn try_shared(f: &File, path: &Path) -> Result<Try, DirError> {
    match f.try_lock_shared() {
        Ok(()) => Ok(Try::Got),
        Err(TryLockError::WouldBlock) => Ok(Try::Held),
        Err(TryLockError::Error(e)) if is_unsupported(&e) => Ok(Try::Unsupported),
        Err(TryLockError::Error(e)) => Err(lock_io(path, e)),
    }
}

fn lock_io(path: &Path, e: io::Error) -> DirError {
    DirError::Usage(format!("cannot lock {}: {e}", path.display()))
}

/// Writes this process's description into a lock file it holds exclusively.
fn describe(f: &mut File, shard: &str) {
    let text = format!(
        "host={}\npid={}\nsince={}\nshard={shard}\n",
        crate::manifest::host_name(),
        std::process::id(),
        rfc3339_utc(SystemTime::now())
    );
    let _ = f.set_len(0);
    let _ = f.rewind();
    let _ = f.write_all(text.as_bytes());
    let _ = f.flush();
}

/// The description in a lock file (empty fields where it has none).
fn read_holder(path: &Path) -> Holder {
    let mut text = String::new();
    if let Ok(mut f) = File::open(path) {
        let _ = f.read_to_string(&mut text);
    }
    let mut h = Holder::default();
    for line in text.lines() {
        if let Some((k, v)) = line.split_once('=') {
            let v = v.to_string();
            match k {
                "host" => h.host = v,
                "pid" => h.pid = v,
                "since" => h.since = v,
                "shard" => h.shard = v,
                _ => {}
            }
        }
    }
    if h.shard.is_empty() {
        h.shard = "an unknown writer".into();
    }
    h
}

/// `.lock-s<K>of<N>` → the shard.
fn lock_shard(name: &str) -> Option<Shard> {
    let rest = name.strip_prefix(".lock-s")?;
    let (k, n) = rest.split_once("of")?;
    Some(Shard {
        k: k.parse().ok()?,
        n: n.parse().ok()?,
    })
}

/// The live holders of shard locks of DIR selected by `pick`. Called with the gate held, so a
/// probe never collides with a writer taking its lock.
fn live_shards(dir: &Path, pick: impl Fn(Shard) -> bool) -> Result<Vec<Holder>, DirError> {
    let mut out = Vec::new();
    let mut entries: Vec<(String, PathBuf)> = fs::read_dir(dir)
        .map_err(|e| lock_io(dir, e))?
        .flatten()
        .map(|e| (e.file_name().to_string_lossy().into_owned(), e.path()))
        .collect();
    entries.sort();
    for (name, path) in entries {
        let Some(s) = lock_shard(&name) else { continue };
        if !pick(s) {
            continue;
        }
        let f = open(&path)?;
        match try_shared(&f, &path)? {
            Try::Got => {
                let _ = f.unlock();
            }
            Try::Held => out.push(read_holder(&path)),
            Try::Unsupported => {}
        }
    }
    Ok(out)
}

fn list(h: &[Holder]) -> String {
    h.iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join("; ")
}

/// Takes the locks of `role` in DIR (which exists), or refuses (exit 2) naming the holders and
/// ending with the command that fixes it: `resume` is the command line that continues this
/// writer's work (or, for `--finalize`, runs it again).
pub fn acquire(dir: &Path, role: Role, resume: &str) -> Result<DirLock, DirError> {
    // The fault-injection tests' stand-in for a file system without locks (never set in use).
    if std::env::var_os(NO_LOCKS_ENV).is_some() {
        return Ok(DirLock {
            _files: Vec::new(),
            unsupported: true,
        });
    }
    let gate_path = dir.join(".lock-gate");
    let gate = open(&gate_path)?;
    let mut unsupported = false;
    match gate.lock() {
        Ok(()) => {}
        Err(e) if is_unsupported(&e) => unsupported = true,
        Err(e) => return Err(lock_io(&gate_path, e)),
    }
    let refuse = |what: String| -> Result<DirLock, DirError> {
        Err(DirError::Usage(format!(
            "{what}: wait for it to end, or stop it and run: {resume} (nothing was written)"
        )))
    };
    let main_path = dir.join(".lock");
    let mut main = open(&main_path)?;
    let mut files = Vec::new();
    match role {
        Role::Writer(Shard { n: 1, .. }) | Role::Finalize => {
            let label = if role == Role::Finalize {
                "a --finalize"
            } else {
                "a writer of the whole sweep"
            };
            match try_exclusive(&main, &main_path)? {
                Try::Got => describe(&mut main, label),
                Try::Unsupported => unsupported = true,
                Try::Held => {
                    let shards = live_shards(dir, |_| true)?;
                    let who = if shards.is_empty() {
                        format!("{} is in use by {}", dir.display(), read_holder(&main_path))
                    } else {
                        format!("{} is in use by {}", dir.display(), list(&shards))
                    };
                    return refuse(if role == Role::Finalize {
                        format!("{who}; --finalize needs every writer to have ended")
                    } else {
                        format!("{who}; an unsharded writer would run the same runs a second time")
                    });
                }
            }
            files.push(main);
        }
        Role::Writer(shard) => {
            match try_shared(&main, &main_path)? {
                Try::Got => {}
                Try::Unsupported => unsupported = true,
                Try::Held => {
                    return refuse(format!(
                        "{} is in use by {}",
                        dir.display(),
                        read_holder(&main_path)
                    ));
                }
            }
            files.push(main);
            let others = live_shards(dir, |s| s.n != shard.n)?;
            if !others.is_empty() {
                return refuse(format!(
                    "{} is being written with another shard count, by {}; this writer is shard \
                     {}/{} and its runs would overlap theirs",
                    dir.display(),
                    list(&others),
                    shard.k,
                    shard.n
                ));
            }
            let path = dir.join(format!(".lock-{}", shard.tag()));
            let mut f = open(&path)?;
            match try_exclusive(&f, &path)? {
                Try::Got => describe(&mut f, &format!("shard {}/{}", shard.k, shard.n)),
                Try::Unsupported => unsupported = true,
                Try::Held => {
                    return refuse(format!("another writer holds {}", read_holder(&path)));
                }
            }
            files.push(f);
        }
    }
    let _ = gate.unlock();
    Ok(DirLock {
        _files: files,
        unsupported,
    })
}

/// The lock of a rewrite (rows dropped from shared files, files moved to `_quarantine/`):
/// blocks until no other process rewrites; released on drop or death.
pub fn rewrite(dir: &Path) -> Result<File, DirError> {
    let path = dir.join(".lock-rewrite");
    let f = open(&path)?;
    match f.lock() {
        Ok(()) => Ok(f),
        Err(e) if is_unsupported(&e) => Ok(f),
        Err(e) => Err(lock_io(&path, e)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("formation-lock-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        fs::create_dir_all(&d).unwrap();
        d
    }

    fn refused(r: Result<DirLock, DirError>) -> String {
        match r {
            Err(DirError::Usage(m)) => m,
            Err(e) => panic!("not a refusal: {e}"),
            Ok(_) => panic!("not refused"),
        }
    }

    const S: fn(u64, u64) -> Role = |k, n| Role::Writer(Shard { k, n });

    /// flock locks belong to an open file description, so two acquisitions in one process
    /// behave as two processes would.
    #[test]
    fn shards_of_one_sharding_coexist_everything_else_is_refused() {
        let d = dir("rules");
        let a = acquire(&d, S(1, 2), "fix").unwrap();
        let b = acquire(&d, S(2, 2), "fix").unwrap();
        let e = refused(acquire(&d, S(2, 2), "RESUME-CMD"));
        assert!(e.contains("another writer holds shard 2/2"), "{e}");
        assert!(e.contains(&format!("pid {}", std::process::id())), "{e}");
        assert!(e.ends_with("run: RESUME-CMD (nothing was written)"), "{e}");
        let e = refused(acquire(&d, S(1, 1), "fix"));
        assert!(e.contains("in use by shard 1/2 (host"), "{e}");
        let e = refused(acquire(&d, S(1, 3), "fix"));
        assert!(e.contains("another shard count"), "{e}");
        let e = refused(acquire(&d, Role::Finalize, "fix"));
        assert!(e.contains("--finalize needs every writer"), "{e}");
        drop(a);
        // Shard 1/2 has ended; 2/2 still runs.
        assert!(acquire(&d, S(1, 2), "fix").is_ok());
        drop(b);
        let whole = acquire(&d, S(1, 1), "fix").unwrap();
        let e = refused(acquire(&d, S(1, 2), "fix"));
        assert!(e.contains("in use by a writer of the whole sweep"), "{e}");
        assert!(refused(acquire(&d, Role::Finalize, "fix")).contains("whole sweep"));
        drop(whole);
        assert!(acquire(&d, Role::Finalize, "fix").is_ok());
        fs::remove_dir_all(&d).unwrap();
    }
}
