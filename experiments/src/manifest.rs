//! `DIR/manifest.json` (CONTRACT.md "Output dataset"): what produced a dataset — the command,
//! scenario or sweep, engine version, git revision, host, compiler, start/end and counts — so a
//! result can be traced to the code and machine that made it.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use crate::output::{OutputError, write_bytes_atomic};

/// Where and with what the binary was built and is running.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// `engine::ENGINE_VERSION`.
    pub engine_version: String,
    /// The `experiments` crate version.
    pub formation_version: String,
    /// `git rev-parse HEAD` of the source tree, if git and the tree are available.
    pub git_revision: Option<String>,
    /// Uncommitted changes to tracked files (None when unknown).
    pub git_dirty: Option<bool>,
    /// Host name.
    pub host: Option<String>,
    /// `rustc --version` at build time.
    pub rustc: String,
    /// Target triple of the binary.
    pub target: String,
    /// Cargo profile of the binary.
    pub profile: String,
}

impl Provenance {
    /// Gathers provenance now. Never fails: what is unavailable is `None`.
    pub fn collect() -> Self {
        let (git_revision, git_dirty) = git_state();
        Self {
            engine_version: engine::ENGINE_VERSION.into(),
            formation_version: env!("CARGO_PKG_VERSION").into(),
            git_revision,
            git_dirty,
            host: hostname(),
            rustc: env!("FORMATION_RUSTC_VERSION").into(),
            target: env!("FORMATION_TARGET").into(),
            profile: env!("FORMATION_PROFILE").into(),
        }
    }
}

/// Run counts by status.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Counts {
    /// Runs planned.
    pub planned: u64,
    /// Runs with a row written.
    pub written: u64,
    /// Rows with status `ok`.
    pub ok: u64,
    /// Rows with status `diverged`.
    pub diverged: u64,
    /// Rows with status `panicked`.
    pub panicked: u64,
}

/// The manifest of a dataset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// `run` or `sweep`.
    pub kind: String,
    /// Sweep name (`None` for `formation run`).
    pub sweep: Option<String>,
    /// Scenario name.
    pub scenario: String,
    /// The scenario file as given.
    pub scenario_file: PathBuf,
    /// `--set` overrides as given.
    pub overrides: Vec<String>,
    /// Seeds run.
    pub seeds: Vec<u64>,
    /// The command line.
    pub command: Vec<String>,
    /// Build and host.
    pub provenance: Provenance,
    /// Start, RFC 3339 UTC.
    pub started_utc: String,
    /// End, RFC 3339 UTC.
    pub finished_utc: String,
    /// Wall-clock seconds from start to end.
    pub wall_time_s: f64,
    /// Counts.
    pub counts: Counts,
    /// Files written, relative to DIR.
    pub files: Vec<PathBuf>,
}

impl Manifest {
    /// Writes `DIR/manifest.json` atomically.
    pub fn write(&self, dir: &Path) -> Result<PathBuf, OutputError> {
        let path = dir.join("manifest.json");
        let mut text = serde_json::to_string_pretty(self).expect("a manifest always serialises");
        text.push('\n');
        write_bytes_atomic(&path, text.as_bytes())?;
        Ok(path)
    }

    /// Reads `DIR/manifest.json`.
    pub fn read(dir: &Path) -> Result<Self, OutputError> {
        let path = dir.join("manifest.json");
        let err = |message: String| OutputError::Read {
            path: path.clone(),
            message,
        };
        let text = std::fs::read_to_string(&path).map_err(|e| err(e.to_string()))?;
        serde_json::from_str(&text).map_err(|e| err(e.to_string()))
    }
}

fn git_state() -> (Option<String>, Option<bool>) {
    // The source tree the binary was built from; tolerate a missing git or tree.
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let git = |args: &[&str]| {
        Command::new("git")
            .arg("-C")
            .arg(dir)
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    let rev = git(&["rev-parse", "HEAD"]);
    let dirty = rev
        .as_ref()
        .and_then(|_| git(&["status", "--porcelain", "--untracked-files=no"]))
        .map(|s| !s.is_empty());
    (rev, dirty)
}

fn hostname() -> Option<String> {
    let clean = |s: String| Some(s.trim().to_string()).filter(|s| !s.is_empty());
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .and_then(clean)
        .or_else(|| std::env::var("HOSTNAME").ok().and_then(clean))
        .or_else(|| std::env::var("COMPUTERNAME").ok().and_then(clean))
        .or_else(|| {
            Command::new("hostname")
                .output()
                .ok()
                .and_then(|o| clean(String::from_utf8_lossy(&o.stdout).into_owned()))
        })
}

/// A time as RFC 3339 UTC with seconds (`2025-01-31T12:00:00Z`), without a date crate.
pub fn rfc3339_utc(t: SystemTime) -> String {
    let secs = t.duration_since(UNIX_EPOCH).map_or(0, |d| d.as_secs()) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Howard Hinnant's civil_from_days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn rfc3339() {
        assert_eq!(rfc3339_utc(UNIX_EPOCH), "1970-01-01T00:00:00Z");
        let t = UNIX_EPOCH + Duration::from_secs(1_709_210_096);
        assert_eq!(rfc3339_utc(t), "2024-02-29T12:34:56Z");
    }
}
