//! Configuration diagnostics: where a problem is ([`Origin`], [`Position`]), what it is
//! ([`Diagnostic`]), their compiler-style `FILE:LINE:COL` rendering, and the translation of
//! serde's messages into them with the nearest valid key or value as a suggestion.

use std::fmt;
use std::path::PathBuf;

use engine::config::ConfigIssue;

/// A 1-based position in a source file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Position {
    /// Line, 1-based.
    pub line: usize,
    /// Column in characters, 1-based.
    pub column: usize,
    /// Width of the highlighted text in characters (at least 1, clipped to the line).
    pub width: usize,
    /// The text of the line, for the caret display.
    pub line_text: String,
}

/// Where a diagnostic points.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Origin {
    /// A place in a file (`pos` is `None` when the key is not written in the file, e.g. a
    /// default value that became invalid because of another key).
    File {
        /// The file.
        path: PathBuf,
        /// Line and column, when known.
        pos: Option<Position>,
    },
    /// A command-line override, cited as written (`--set KEY=VALUE`).
    Set {
        /// The argument after `--set`.
        arg: String,
    },
}

/// One precise configuration problem.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Diagnostic {
    /// Where it is.
    pub origin: Origin,
    /// The dotted key it concerns, when known (`sim.duration_s`).
    pub key: Option<String>,
    /// What is wrong, in a few words (`unknown key`, `wrong type`, `invalid value`).
    pub problem: String,
    /// What was found, rendered.
    pub found: Option<String>,
    /// What a valid value (or key) looks like.
    pub expected: Option<String>,
    /// The closest valid key or value, as a full dotted key where it is a key (rendered
    /// `help: did you mean …?`).
    pub suggestion: Option<String>,
    /// A hint in words, from a check's [`ConfigIssue::help`] (rendered `help: …`).
    pub help: Option<String>,
}

impl Diagnostic {
    /// A semantic issue found by a section's checks, placed at `origin`.
    pub fn from_issue(origin: Origin, issue: &ConfigIssue) -> Self {
        Diagnostic {
            origin,
            key: Some(issue.key.clone()),
            problem: "invalid value for".into(),
            found: Some(issue.found.clone()),
            expected: Some(issue.expected.clone()),
            suggestion: None,
            help: issue.help.clone(),
        }
    }
}

/// Loading or validating a configuration failed.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The content is invalid; every problem found is listed.
    #[error("{}", render_all(.0))]
    Invalid(Vec<Diagnostic>),
}

impl ConfigError {
    /// The diagnostics (empty for read errors).
    pub fn diagnostics(&self) -> &[Diagnostic] {
        match self {
            ConfigError::Invalid(d) => d,
            ConfigError::Read { .. } => &[],
        }
    }
}

fn render_all(d: &[Diagnostic]) -> String {
    d.iter()
        .map(|d| d.to_string())
        .collect::<Vec<_>>()
        .join("\n")
}

impl fmt::Display for Diagnostic {
    /// `FILE:LINE:COL: <problem> `key` …`, then the source line with a caret, then the
    /// expectation and the suggestion: the shape of a compiler message, so editors can jump to it.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let pos = match &self.origin {
            Origin::File { path, pos: Some(p) } => {
                write!(f, "{}:{}:{}: ", path.display(), p.line, p.column)?;
                Some(p)
            }
            Origin::File { path, pos: None } => {
                write!(f, "{}: ", path.display())?;
                None
            }
            Origin::Set { arg } => {
                write!(f, "--set {arg}: ")?;
                None
            }
        };
        write!(f, "{}", self.problem)?;
        if let Some(k) = &self.key {
            write!(f, " `{k}`")?;
        }
        if let Some(found) = &self.found {
            write!(f, ": found {found}")?;
        }
        if let Some(p) = pos {
            let gutter = p.line.to_string().len();
            write!(
                f,
                "\n  {:>gutter$} | {}\n  {:>gutter$} | {}{}",
                p.line,
                p.line_text,
                "",
                " ".repeat(p.column - 1),
                "^".repeat(p.width.max(1)),
            )?;
        }
        if let Some(e) = &self.expected {
            write!(f, "\n  expected: {e}")?;
        }
        if let Some(s) = &self.suggestion {
            write!(f, "\n  help: did you mean `{s}`?")?;
        }
        if let Some(h) = &self.help {
            write!(f, "\n  help: {h}")?;
        }
        Ok(())
    }
}

/// `prefix.key`, or `key` at the top level.
pub(super) fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    }
}

/// Turns serde's error text into a diagnostic (origin left for the caller to fill in). `key` is
/// the dotted key the error is at, when known: for an unknown field it is that field's own path.
pub fn diagnose_serde(message: &str, key: Option<&str>, schema: &toml::Table) -> Diagnostic {
    let message = message.trim();
    let mut d = Diagnostic {
        origin: Origin::Set { arg: String::new() },
        key: key.map(str::to_string),
        problem: "invalid configuration".into(),
        found: None,
        expected: Some(message.to_string()),
        suggestion: None,
        help: None,
    };
    if let Some((name, valid)) = parse_unknown(message, "unknown field") {
        // The unknown key's parent is the key path minus its last segment.
        let full = key
            .filter(|k| k.rsplit('.').next() == Some(name.as_str()))
            .map(str::to_string)
            .unwrap_or_else(|| name.clone());
        let parent = full.rsplit_once('.').map_or("", |(p, _)| p).to_string();
        let mut valid = valid;
        for k in keys_at(schema, &parent) {
            if !valid.contains(&k) {
                valid.push(k);
            }
        }
        d.problem = "unknown key".into();
        d.key = Some(full.clone());
        d.expected = Some(if valid.is_empty() {
            format!("no keys in {}", section_name(&parent))
        } else {
            format!("one of {} in {}", list(&valid), section_name(&parent))
        });
        d.suggestion = nearest(&name, &valid)
            .map(|k| join(&parent, &k))
            .or_else(|| elsewhere(&name, schema, &full));
    } else if let Some((name, valid)) = parse_unknown(message, "unknown variant") {
        d.problem = "invalid value for".into();
        d.found = Some(format!("\"{name}\""));
        d.expected = Some(format!("one of {}", list(&valid)));
        d.suggestion = nearest(&name, &valid).map(|v| format!("\"{v}\""));
    } else if let Some(rest) = message.strip_prefix("invalid type: ") {
        let (found, expected) = split_expected(rest);
        d.problem = "wrong type for".into();
        d.found = Some(found);
        d.expected = expected.map(|e| friendly_type(&e));
    } else if let Some(rest) = message.strip_prefix("invalid value: ") {
        let (found, expected) = split_expected(rest);
        d.problem = "invalid value for".into();
        d.found = Some(found);
        d.expected = expected.map(|e| friendly_type(&e));
    }
    d
}

fn section_name(parent: &str) -> String {
    if parent.is_empty() {
        "the top level".into()
    } else {
        format!("[{parent}]")
    }
}

fn list(v: &[String]) -> String {
    v.iter()
        .map(|k| format!("`{k}`"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Parses serde's "unknown field `x`, expected one of `a`, `b`" (also "expected `a`",
/// "expected `a` or `b`", "there are no fields").
pub(super) fn parse_unknown(message: &str, prefix: &str) -> Option<(String, Vec<String>)> {
    let rest = message.strip_prefix(prefix)?.trim_start();
    let rest = rest.strip_prefix('`')?;
    let end = rest.find('`')?;
    let name = rest[..end].to_string();
    let tail = &rest[end + 1..];
    let valid = tail
        .split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect();
    Some((name, valid))
}

fn split_expected(rest: &str) -> (String, Option<String>) {
    match rest.rsplit_once(", expected ") {
        Some((f, e)) => (f.to_string(), Some(e.to_string())),
        None => (rest.to_string(), None),
    }
}

/// Rust type names in serde messages → words for a scenario author.
fn friendly_type(e: &str) -> String {
    let e = e.trim();
    match e {
        "f64" | "f32" => "a number, e.g. 1.5".into(),
        "u8" | "u16" | "u32" | "u64" | "usize" => format!("a non-negative integer ({e})"),
        "i8" | "i16" | "i32" | "i64" | "isize" => format!("an integer ({e})"),
        "a boolean" | "bool" => "true or false".into(),
        "a string" => "a string in quotes".into(),
        _ => e.to_string(),
    }
}

/// Keys of the schema table at the dotted `parent` ("" = top level).
fn keys_at(schema: &toml::Table, parent: &str) -> Vec<String> {
    let mut t = schema;
    if !parent.is_empty() {
        for seg in parent.split('.') {
            match t.get(seg) {
                Some(toml::Value::Table(inner)) => t = inner,
                _ => return Vec::new(),
            }
        }
    }
    t.keys().cloned().collect()
}

/// A key written in the wrong section: the same name exists elsewhere in the schema.
fn elsewhere(name: &str, schema: &toml::Table, not: &str) -> Option<String> {
    let mut all = Vec::new();
    leaf_paths(schema, "", &mut all);
    all.into_iter()
        .filter(|p| p != not)
        .find(|p| p.rsplit('.').next() == Some(name))
}

fn leaf_paths(t: &toml::Table, prefix: &str, out: &mut Vec<String>) {
    for (k, v) in t {
        let p = join(prefix, k);
        if let toml::Value::Table(inner) = v {
            leaf_paths(inner, &p, out);
        }
        out.push(p);
    }
}

/// The valid name closest to `name` by Damerau–Levenshtein distance, if close enough to be a
/// plausible typo (at most a third of the length, at least 2 edits allowed).
pub fn nearest(name: &str, valid: &[String]) -> Option<String> {
    let limit = (name.chars().count() / 3).max(2);
    valid
        .iter()
        .map(|v| (osa_distance(&name.to_lowercase(), &v.to_lowercase()), v))
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, _)| *d)
        .map(|(_, v)| v.clone())
}

/// Optimal-string-alignment distance (Levenshtein plus adjacent transpositions).
pub fn osa_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let (n, m) = (a.len(), b.len());
    let mut d = vec![vec![0usize; m + 1]; n + 1];
    for (i, row) in d.iter_mut().enumerate() {
        row[0] = i;
    }
    for (j, c) in d[0].iter_mut().enumerate() {
        *c = j;
    }
    for i in 1..=n {
        for j in 1..=m {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            d[i][j] = (d[i - 1][j] + 1)
                .min(d[i][j - 1] + 1)
                .min(d[i - 1][j - 1] + cost);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                d[i][j] = d[i][j].min(d[i - 2][j - 2] + 1);
            }
        }
    }
    d[n][m]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn osa() {
        assert_eq!(osa_distance("duration_s", "durtaion_s"), 1);
        assert_eq!(osa_distance("", "abc"), 3);
        assert_eq!(osa_distance("kitten", "sitting"), 3);
    }

    #[test]
    fn a_check_hint_is_its_own_help_line() {
        let i = ConfigIssue::new("sim.x", "a value > 0", "0").with_help("raise it");
        let d = Diagnostic::from_issue(
            Origin::Set {
                arg: "sim.x=0".into(),
            },
            &i,
        );
        assert_eq!(
            d.to_string(),
            "--set sim.x=0: invalid value for `sim.x`: found 0\n  expected: a value > 0\n  help: raise it"
        );
    }
}
