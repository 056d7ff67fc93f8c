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

/// One swept axis in a sweep manifest: the key, its column type and its resolved values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AxisInfo {
    /// Dotted scenario key (the column name).
    pub key: String,
    /// Column type: `int64`, `float64`, `bool` or `utf8`.
    #[serde(rename = "type")]
    pub ty: String,
    /// The values as resolved into the scenario (e.g. `5` on a float key is `5.0`).
    pub values: Vec<serde_json::Value>,
}

/// Size and identity of a sweep's plan (all shards).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanInfo {
    /// Cells (axis combinations).
    pub cells: u64,
    /// Seeds per cell.
    pub seeds: u64,
    /// Runs in the whole plan.
    pub runs: u64,
    /// SHA-256 over the sorted run ids (16 hex digits): shards of one sweep agree on it.
    pub fingerprint: String,
}

/// Shard `k` of `n` (1-based).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardInfo {
    /// This shard, 1-based.
    pub k: u64,
    /// Shard count.
    pub n: u64,
}

/// Run counts of a sweep (or of one shard).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SweepCounts {
    /// Runs planned (in this shard, or in the whole plan for the merged manifest).
    pub planned: u64,
    /// Planned runs with a row in DIR.
    pub written: u64,
    /// Rows with status `ok`.
    pub ok: u64,
    /// Rows with status `diverged`.
    pub diverged: u64,
    /// Rows with status `panicked`.
    pub panicked: u64,
    /// Runs skipped because DIR already had them (`--resume`).
    pub skipped: u64,
    /// Runs executed by this process.
    pub ran: u64,
}

/// What one shard's process reported, kept in the merged manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShardSummary {
    /// Its manifest file, relative to DIR.
    pub file: PathBuf,
    /// Which shard.
    pub shard: Option<ShardInfo>,
    /// Its final state.
    pub state: String,
    /// Host it ran on.
    pub host: Option<String>,
    /// Engine version it ran.
    pub engine_version: String,
    /// Git revision of its binary.
    pub git_revision: Option<String>,
    /// Start.
    pub started_utc: String,
    /// End, if it ended.
    pub finished_utc: Option<String>,
    /// Its counts.
    pub counts: SweepCounts,
}

/// `DIR/manifest.json` of a sweep, or `DIR/manifest-K-of-N.json` of one shard.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepManifest {
    /// Always `sweep`.
    pub kind: String,
    /// Sweep name.
    pub sweep: String,
    /// Sweep description.
    pub description: Option<String>,
    /// The sweep file as given.
    pub sweep_file: PathBuf,
    /// Scenario name.
    pub scenario: String,
    /// The scenario file, resolved against the sweep file.
    pub scenario_file: PathBuf,
    /// The sweep file as written (its TOML table as JSON).
    pub definition: serde_json::Value,
    /// `grid` or `zip`.
    pub mode: String,
    /// The resolved axes, in order.
    pub axes: Vec<AxisInfo>,
    /// `--set` overrides as given.
    pub overrides: Vec<String>,
    /// The plan.
    pub plan: PlanInfo,
    /// This process's shard (`None` for an unsharded sweep and for the merged manifest).
    pub shard: Option<ShardInfo>,
    /// `running`, `complete`, `interrupted`, `output-error`, or for the merged manifest
    /// `finalized` / `incomplete`.
    pub state: String,
    /// The command line.
    pub command: Vec<String>,
    /// Parallel runs used.
    pub jobs: Option<usize>,
    /// Build and host.
    pub provenance: Provenance,
    /// Start, RFC 3339 UTC (the earliest shard's, when merged).
    pub started_utc: String,
    /// End, RFC 3339 UTC (the latest shard's, when merged).
    pub finished_utc: Option<String>,
    /// Wall-clock seconds of this process (or from the earliest start to the latest end).
    pub wall_time_s: Option<f64>,
    /// Counts.
    pub counts: SweepCounts,
    /// Files written by this process (shard manifest) or present in DIR (merged), relative.
    pub files: Vec<PathBuf>,
    /// The shards merged into this manifest.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub shards: Vec<ShardSummary>,
}

impl SweepManifest {
    /// Writes the manifest atomically as `DIR/<name>`.
    pub fn write(&self, dir: &Path, name: &str) -> Result<PathBuf, OutputError> {
        let path = dir.join(name);
        let mut text = serde_json::to_string_pretty(self).expect("a manifest always serialises");
        text.push('\n');
        write_bytes_atomic(&path, text.as_bytes())?;
        Ok(path)
    }

    /// Reads a sweep manifest file.
    pub fn read(path: &Path) -> Result<Self, OutputError> {
        let err = |message: String| OutputError::Read {
            path: path.to_owned(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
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

/// This machine's host name, or `unknown` (lock files, quarantine notes).
pub fn host_name() -> String {
    hostname().unwrap_or_else(|| "unknown".into())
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
