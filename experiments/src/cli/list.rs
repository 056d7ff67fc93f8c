//! `formation list`: the bundled scenarios (`experiments/scenarios/*.toml`) and sweeps
//! (`sweeps/*.toml`), found next to the sources the binary was built from and under the
//! current directory, each with its description; then the departures from the printed thesis
//! that have (or lack) a switch ([`crate::departures::BEYOND_THESIS`]).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use super::{CliError, EXIT_OK};

/// Directories searched for scenarios and sweeps, build tree first.
fn search_dirs(sub: &[&str]) -> Vec<PathBuf> {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut out = Vec::new();
    for base in [
        manifest.parent().unwrap_or(manifest).to_path_buf(),
        PathBuf::from("."),
    ] {
        let mut d = base;
        for s in sub {
            d = d.join(s);
        }
        out.push(d);
    }
    out
}

/// `(name, path, description)` of every `*.toml` in the directories, deduplicated.
pub fn bundled(sub: &[&str]) -> Vec<(String, PathBuf, String)> {
    let mut seen = BTreeSet::new();
    let mut out = Vec::new();
    for d in search_dirs(sub) {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        let mut files: Vec<PathBuf> = entries
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .collect();
        files.sort();
        for f in files {
            let canon = f.canonicalize().unwrap_or_else(|_| f.clone());
            if !seen.insert(canon) {
                continue;
            }
            let name = f
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            out.push((name, f.clone(), describe(&f)));
        }
    }
    out
}

/// The file's `description` key, else its first comment line.
fn describe(f: &Path) -> String {
    let Ok(text) = std::fs::read_to_string(f) else {
        return String::new();
    };
    if let Ok(t) = text.parse::<toml::Table>()
        && let Some(d) = t.get("description").and_then(|v| v.as_str())
    {
        return d.lines().next().unwrap_or("").trim().to_string();
    }
    text.lines()
        .map(str::trim)
        .find(|l| l.starts_with('#'))
        .map(|l| l.trim_start_matches('#').trim().to_string())
        .unwrap_or_default()
}

fn print(title: &str, items: &[(String, PathBuf, String)]) {
    println!("{title}:");
    if items.is_empty() {
        println!("  (none found)");
    }
    let w = items.iter().map(|(n, ..)| n.len()).max().unwrap_or(0);
    for (name, path, desc) in items {
        println!("  {name:<w$}  {desc}");
        println!("  {:<w$}  {}", "", display(path));
    }
}

fn display(p: &Path) -> String {
    let cwd = std::env::current_dir().ok();
    let canon = p.canonicalize().unwrap_or_else(|_| p.to_owned());
    cwd.and_then(|c| canon.strip_prefix(c).ok().map(Path::to_path_buf))
        .unwrap_or(canon)
        .display()
        .to_string()
}

/// Runs `formation list`.
pub fn run() -> Result<u8, CliError> {
    print("Scenarios", &bundled(&["experiments", "scenarios"]));
    println!();
    print("Sweeps", &bundled(&["sweeps"]));
    println!();
    crate::departures::print_beyond_thesis();
    Ok(EXIT_OK)
}
