//! Scenario files (TOML) → [`ScenarioConfig`], with `--set KEY=VALUE` overrides and precise
//! errors: file, line, column, the dotted key, what was expected and the closest valid key
//! (CONTRACT.md "Commands", exit status 2).
//!
//! The machinery is generic over any `T: DeserializeOwned` so the sweep file reuses it. Valid
//! keys are never listed by hand: they come from serde's own "unknown field … expected one of"
//! message and from serialising `T::default()` (the *schema* table), so sections added to the
//! config later are picked up without touching this file.

use std::collections::BTreeMap;
use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

use engine::config::{ConfigIssue, ScenarioConfig};
use serde::Serialize;
use serde::de::DeserializeOwned;
use toml::de::{DeTable, DeValue};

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
    /// The closest valid key or value, as a full dotted key where it is a key.
    pub suggestion: Option<String>,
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
        Ok(())
    }
}

/// A TOML source kept with the span of every key and value, so errors found later (by serde or
/// by semantic validation) can be pointed at.
#[derive(Clone, Debug)]
pub struct SourceFile {
    /// Path as given (used in messages).
    pub path: PathBuf,
    /// The text.
    pub text: String,
    /// The parsed document (plain values).
    pub table: toml::Table,
    entries: Vec<SpanEntry>,
}

#[derive(Clone, Debug)]
struct SpanEntry {
    path: String,
    key: Range<usize>,
    value: Range<usize>,
}

impl SourceFile {
    /// Reads and parses `path`. Syntax errors carry line and column.
    pub fn read(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(path, text)
    }

    /// Parses `text` as if it had been read from `path`.
    pub fn parse(path: &Path, text: String) -> Result<Self, ConfigError> {
        let mut src = SourceFile {
            path: path.to_owned(),
            text,
            table: toml::Table::new(),
            entries: Vec::new(),
        };
        let doc = match DeTable::parse(&src.text) {
            Ok(d) => d,
            Err(e) => {
                let pos = e.span().map(|s| src.position(s));
                // toml's text is "<what>, expected <what>"; keep the two apart.
                let msg = e.message().trim();
                let (what, expected) = match msg.split_once(", expected ") {
                    Some((w, "nothing")) => (w.to_string(), None),
                    Some((w, x)) => (w.to_string(), Some(x.to_string())),
                    None => (msg.to_string(), None),
                };
                return Err(ConfigError::Invalid(vec![Diagnostic {
                    origin: Origin::File {
                        path: src.path.clone(),
                        pos,
                    },
                    key: None,
                    problem: format!("malformed TOML: {what}"),
                    found: None,
                    expected,
                    suggestion: None,
                }]));
            }
        };
        let mut entries = Vec::new();
        collect_spans(doc.get_ref(), "", &mut entries);
        src.entries = entries;
        // A document that parsed as spans also parses as a plain table.
        src.table = src.text.parse::<toml::Table>().map_err(|e| {
            ConfigError::Invalid(vec![src.diag(e.span(), None, "malformed TOML", None, None)])
        })?;
        Ok(src)
    }

    /// Converts a byte span into a 1-based line/column with the line's text.
    pub fn position(&self, span: Range<usize>) -> Position {
        let start = span.start.min(self.text.len());
        let line_start = self.text[..start].rfind('\n').map_or(0, |i| i + 1);
        let line_end = self.text[start..]
            .find('\n')
            .map_or(self.text.len(), |i| start + i);
        let line_text = self.text[line_start..line_end].trim_end_matches('\r');
        let column = self.text[line_start..start].chars().count() + 1;
        let end = span.end.clamp(start, line_end);
        let width = self.text[start..end].chars().count().max(1);
        Position {
            line: self.text[..line_start].matches('\n').count() + 1,
            column,
            width,
            line_text: line_text.to_string(),
        }
    }

    /// Where the dotted key is written: its key text, or, if it is not in the file, its nearest
    /// ancestor section that is.
    pub fn key_position(&self, dotted: &str) -> Option<Position> {
        let mut k = dotted;
        loop {
            if let Some(e) = self.entries.iter().find(|e| e.path == k) {
                return Some(self.position(e.key.clone()));
            }
            k = &k[..k.rfind('.')?];
        }
    }

    /// Where the *value* of the dotted key is written, if it is.
    pub fn value_position(&self, dotted: &str) -> Option<Position> {
        self.entries
            .iter()
            .find(|e| e.path == dotted)
            .map(|e| self.position(e.value.clone()))
    }

    /// The dotted key whose key text (preferred) or value contains byte `at`: the innermost.
    fn key_at(&self, at: usize) -> Option<&str> {
        let inner = |f: fn(&SpanEntry) -> &Range<usize>| {
            self.entries
                .iter()
                .filter(|e| f(e).start <= at && at < f(e).end.max(f(e).start + 1))
                .min_by_key(|e| f(e).len())
        };
        inner(|e| &e.key)
            .or_else(|| inner(|e| &e.value))
            .map(|e| e.path.as_str())
    }

    fn diag(
        &self,
        span: Option<Range<usize>>,
        key: Option<String>,
        problem: &str,
        expected: Option<String>,
        suggestion: Option<String>,
    ) -> Diagnostic {
        Diagnostic {
            origin: Origin::File {
                path: self.path.clone(),
                pos: span.map(|s| self.position(s)),
            },
            key,
            problem: problem.into(),
            found: None,
            expected,
            suggestion,
        }
    }
}

fn collect_spans(t: &DeTable<'_>, prefix: &str, out: &mut Vec<SpanEntry>) {
    for (k, v) in t.iter() {
        let path = join(prefix, k.get_ref());
        out.push(SpanEntry {
            path: path.clone(),
            key: k.span(),
            value: v.span(),
        });
        match v.get_ref() {
            DeValue::Table(t) => collect_spans(t, &path, out),
            DeValue::Array(a) => {
                for item in a.iter() {
                    if let DeValue::Table(t) = item.get_ref() {
                        collect_spans(t, &path, out);
                    }
                }
            }
            _ => {}
        }
    }
}

fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    }
}

/// The schema of `T`: `T::default()` serialised to a table. Keys whose default is `None` are
/// absent; [`diagnose_serde`] also reads serde's own list of fields, which has them.
pub fn schema_of<T: Serialize + Default>() -> toml::Table {
    toml::Table::try_from(T::default()).unwrap_or_default()
}

/// Deserialises the whole source file into `T`, turning serde's message into a [`Diagnostic`]
/// at the offending key or value.
pub fn deserialize_file<T: DeserializeOwned>(
    src: &SourceFile,
    schema: &toml::Table,
) -> Result<T, ConfigError> {
    toml::from_str::<T>(&src.text).map_err(|e| {
        let span = e.span();
        let key = span.as_ref().and_then(|s| src.key_at(s.start));
        let mut d = diagnose_serde(e.message(), key, schema);
        // serde reads a struct from a sequence positionally, so `[[sim]]` would be reported
        // against the first field; say what is really wrong.
        if let Some(k) = key
            && lookup(schema, k).is_some_and(toml::Value::is_table)
            && lookup(&src.table, k).is_some_and(|v| !v.is_table())
        {
            d.problem = "wrong type for".into();
            d.found = lookup(&src.table, k).map(|v| v.type_str().to_string());
            d.expected = Some(format!("a section, written [{k}]"));
        }
        d.origin = Origin::File {
            path: src.path.clone(),
            pos: span.map(|s| src.position(s)),
        };
        ConfigError::Invalid(vec![d])
    })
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
fn parse_unknown(message: &str, prefix: &str) -> Option<(String, Vec<String>)> {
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

/// The value at a dotted key.
pub fn lookup<'a>(t: &'a toml::Table, dotted: &str) -> Option<&'a toml::Value> {
    let (parent, last) = match dotted.rsplit_once('.') {
        Some((p, l)) => (Some(p), l),
        None => (None, dotted),
    };
    let mut t = t;
    if let Some(p) = parent {
        for seg in p.split('.') {
            t = t.get(seg)?.as_table()?;
        }
    }
    t.get(last)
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

/// Parses one `--set KEY=VALUE` argument. VALUE is read as a TOML value (integer, float, bool,
/// array, inline table, quoted string) and otherwise taken as a bare string, so
/// `--set steering.mode=virtual_structure` needs no quotes.
pub fn parse_set(arg: &str) -> Result<(String, toml::Value), ConfigError> {
    let bad = |problem: &str, expected: &str| {
        ConfigError::Invalid(vec![Diagnostic {
            origin: Origin::Set { arg: arg.into() },
            key: None,
            problem: problem.into(),
            found: None,
            expected: Some(expected.into()),
            suggestion: None,
        }])
    };
    let Some((key, value)) = arg.split_once('=') else {
        return Err(bad(
            "malformed override",
            "KEY=VALUE, e.g. uncertainty.psi_b_deg=10",
        ));
    };
    let key = key.trim();
    let valid_seg = |s: &str| {
        !s.is_empty()
            && s.chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    };
    if !key.split('.').all(valid_seg) {
        return Err(bad(
            "malformed key in override",
            "a dotted key of letters, digits, `_` and `-`, e.g. sim.duration_s",
        ));
    }
    Ok((key.to_string(), parse_value(value.trim())))
}

/// A command-line value as TOML, else as a string.
pub fn parse_value(text: &str) -> toml::Value {
    format!("v = {text}")
        .parse::<toml::Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(text.to_string()))
}

/// Writes `value` at the dotted `key` of `table`, creating missing sections. Fails when a
/// segment on the way is a plain value rather than a section.
pub fn insert_dotted(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let mut segs: Vec<&str> = key.split('.').collect();
    let last = segs.pop().expect("split yields at least one segment");
    let mut t = table;
    let mut walked = String::new();
    for seg in segs {
        walked = join(&walked, seg);
        let entry = t
            .entry(seg.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        match entry {
            toml::Value::Table(inner) => t = inner,
            _ => return Err(walked),
        }
    }
    t.insert(last.to_string(), value);
    Ok(())
}

/// Applies overrides to `table` one at a time, checking after each that the table still
/// deserialises into `T`, so an error is blamed on the override that caused it. Each override
/// is `(dotted key, value, origin)`; returns the keys set.
pub fn apply_overrides<T: DeserializeOwned>(
    table: &mut toml::Table,
    overrides: Vec<(String, toml::Value, Origin)>,
    schema: &toml::Table,
) -> Result<BTreeMap<String, Origin>, ConfigError> {
    let mut set = BTreeMap::new();
    for (key, value, origin) in overrides {
        let mut trial = table.clone();
        if let Err(walked) = insert_dotted(&mut trial, &key, value.clone()) {
            return Err(ConfigError::Invalid(vec![Diagnostic {
                origin,
                key: Some(walked.clone()),
                problem: "not a section:".into(),
                found: None,
                expected: Some(format!("`{walked}` is a value, so `{key}` cannot be set")),
                suggestion: None,
            }]));
        }
        if let Err(e) = trial.clone().try_into::<T>() {
            // A bare word that is also valid TOML (`1`, `true`) may have been meant as a
            // string: try that before complaining.
            let retried = match &value {
                toml::Value::String(_) => None,
                v => {
                    let mut t2 = table.clone();
                    let s = toml::Value::String(render_bare(v));
                    insert_dotted(&mut t2, &key, s)
                        .ok()
                        .filter(|_| t2.clone().try_into::<T>().is_ok())
                        .map(|_| t2)
                }
            };
            match retried {
                Some(t2) => trial = t2,
                None => {
                    let at = key_of_error(e.message(), &key);
                    let mut d = diagnose_serde(e.message(), Some(&at), schema);
                    // A typo in a section name: suggest the whole corrected key.
                    if let (Some(s), Some(rest)) = (&d.suggestion, key.strip_prefix(&at))
                        && !rest.is_empty()
                        && d.problem == "unknown key"
                    {
                        d.suggestion = Some(format!("{s}{rest}"));
                    }
                    d.origin = origin;
                    return Err(ConfigError::Invalid(vec![d]));
                }
            }
        }
        *table = trial;
        set.insert(key, origin);
    }
    Ok(set)
}

fn render_bare(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// The dotted key a serde error from a plain table refers to: for an unknown field, the prefix
/// of the override's key up to that field (it may be an intermediate section); else the key.
fn key_of_error(message: &str, key: &str) -> String {
    if let Some((name, _)) = parse_unknown(message, "unknown field") {
        let segs: Vec<&str> = key.split('.').collect();
        if let Some(i) = segs.iter().position(|s| *s == name) {
            return segs[..=i].join(".");
        }
    }
    key.to_string()
}

/// Loads a TOML file into `T` with overrides, generically. `prepare` may add defaults to the
/// file's table before the overrides (e.g. the scenario name from the file stem). Returns the
/// value, the merged table, the source and which keys came from overrides.
pub fn load_generic<T: DeserializeOwned>(
    path: &Path,
    overrides: Vec<(String, toml::Value, Origin)>,
    schema: &toml::Table,
    prepare: impl FnOnce(&mut toml::Table),
) -> Result<Loaded<T>, ConfigError> {
    let src = SourceFile::read(path)?;
    load_source(src, overrides, schema, prepare)
}

/// As [`load_generic`], from an already-parsed source.
pub fn load_source<T: DeserializeOwned>(
    src: SourceFile,
    overrides: Vec<(String, toml::Value, Origin)>,
    schema: &toml::Table,
    prepare: impl FnOnce(&mut toml::Table),
) -> Result<Loaded<T>, ConfigError> {
    // First the file alone, so its errors carry spans.
    deserialize_file::<T>(&src, schema)?;
    let mut table = src.table.clone();
    prepare(&mut table);
    let set_keys = apply_overrides::<T>(&mut table, overrides, schema)?;
    let value = table.clone().try_into::<T>().map_err(|e| {
        // Unreachable in practice (every step was checked); kept as an error, not a panic.
        let mut d = diagnose_serde(e.message(), None, schema);
        d.origin = Origin::File {
            path: src.path.clone(),
            pos: None,
        };
        ConfigError::Invalid(vec![d])
    })?;
    Ok(Loaded {
        value,
        table,
        source: src,
        set_keys,
    })
}

/// The result of [`load_generic`].
#[derive(Debug)]
pub struct Loaded<T> {
    /// The deserialised value.
    pub value: T,
    /// The merged table (file + defaults added by `prepare` + overrides), as written.
    pub table: toml::Table,
    /// The source, for positions of later (semantic) errors.
    pub source: SourceFile,
    /// Keys set by overrides, with where they came from.
    pub set_keys: BTreeMap<String, Origin>,
}

impl<T> Loaded<T> {
    /// Maps semantic issues (dotted key, expected, found) to diagnostics: an overridden key
    /// cites its override, a key in the file its value's position, a default its section.
    pub fn locate_issues(&self, issues: &[ConfigIssue]) -> Vec<Diagnostic> {
        issues
            .iter()
            .map(|i| {
                let origin = match self.set_keys.get(&i.key) {
                    Some(o) => o.clone(),
                    None => Origin::File {
                        path: self.source.path.clone(),
                        pos: self
                            .source
                            .value_position(&i.key)
                            .or_else(|| self.source.key_position(&i.key)),
                    },
                };
                Diagnostic {
                    origin,
                    key: Some(i.key.clone()),
                    problem: "invalid value for".into(),
                    found: Some(i.found.clone()),
                    expected: Some(i.expected.clone()),
                    suggestion: None,
                }
            })
            .collect()
    }
}

/// Parses `--set` arguments into overrides citing themselves.
pub fn set_overrides(sets: &[String]) -> Result<Vec<(String, toml::Value, Origin)>, ConfigError> {
    sets.iter()
        .map(|arg| {
            let (k, v) = parse_set(arg)?;
            Ok((k, v, Origin::Set { arg: arg.clone() }))
        })
        .collect()
}

/// Loads, overrides and validates a scenario. Returns the config and its *resolved* table: the
/// config serialised back, so every key is present and typed canonically (`120` → `120.0`
/// for a float field). `name` defaults to the file stem.
pub fn load_scenario(
    path: &Path,
    sets: &[String],
) -> Result<(ScenarioConfig, toml::Table), ConfigError> {
    let loaded = load_scenario_full(path, set_overrides(sets)?)?;
    let resolved = resolved_table(&loaded.value);
    Ok((loaded.value, resolved))
}

/// As [`load_scenario`] with arbitrary overrides (a sweep's `[set]` and axes), returning the
/// full [`Loaded`] for further positioning of errors.
pub fn load_scenario_full(
    path: &Path,
    overrides: Vec<(String, toml::Value, Origin)>,
) -> Result<Loaded<ScenarioConfig>, ConfigError> {
    let schema = schema_of::<ScenarioConfig>();
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let loaded = load_generic::<ScenarioConfig>(path, overrides, &schema, |t| {
        if !t.contains_key("name") && !stem.is_empty() {
            t.insert("name".into(), toml::Value::String(stem));
        }
    })?;
    if let Err(issues) = loaded.value.validate() {
        return Err(ConfigError::Invalid(loaded.locate_issues(&issues)));
    }
    Ok(loaded)
}

/// The canonical resolved table of a config (every key present, canonical types).
pub fn resolved_table(cfg: &ScenarioConfig) -> toml::Table {
    toml::Table::try_from(cfg).expect("a ScenarioConfig always serialises to TOML")
}

/// The resolved config as TOML text (the `config_toml` column): loading it back with no
/// overrides gives the same config.
pub fn resolved_toml(cfg: &ScenarioConfig) -> String {
    toml::to_string(&resolved_table(cfg)).expect("a ScenarioConfig always serialises to TOML")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str, text: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!(
            "formation-scenario-{}-{}",
            std::process::id(),
            name
        ));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(format!("{name}.toml"));
        std::fs::write(&p, text).unwrap();
        p
    }

    fn one(e: ConfigError) -> Diagnostic {
        let d = e.diagnostics();
        assert_eq!(d.len(), 1, "{d:?}");
        d[0].clone()
    }

    fn pos(d: &Diagnostic) -> (usize, usize) {
        match &d.origin {
            Origin::File { pos: Some(p), .. } => (p.line, p.column),
            o => panic!("no position: {o:?}"),
        }
    }

    #[test]
    fn loads_and_defaults_name_to_stem() {
        let p = tmp("mini", "[sim]\nduration_s = 5\n");
        let (cfg, resolved) = load_scenario(&p, &[]).unwrap();
        assert_eq!(cfg.name, "mini");
        assert_eq!(cfg.sim.duration_s, 5.0);
        assert_eq!(resolved["sim"]["duration_s"].as_float(), Some(5.0));
        assert!(resolved.contains_key("formation"));
    }

    #[test]
    fn unknown_key_has_position_and_suggestion() {
        let p = tmp("unknown", "name = \"x\"\n[sim]\ndurtion_s = 5\n");
        let d = one(load_scenario(&p, &[]).unwrap_err());
        assert_eq!(d.key.as_deref(), Some("sim.durtion_s"));
        assert_eq!(pos(&d), (3, 1));
        assert_eq!(d.suggestion.as_deref(), Some("sim.duration_s"));
        assert!(d.expected.unwrap().contains("physics_hz"));
    }

    #[test]
    fn unknown_key_that_defaults_to_none_is_still_listed() {
        // `hfov_deg` is an Option defaulting to None: absent from the schema, present in serde's list.
        let p = tmp("nonekey", "[sensor.ideal]\nhfovdeg = 90.0\n");
        let d = one(load_scenario(&p, &[]).unwrap_err());
        assert_eq!(d.suggestion.as_deref(), Some("sensor.ideal.hfov_deg"));
    }

    #[test]
    fn key_in_the_wrong_section_is_found_elsewhere() {
        let p = tmp("wrongsec", "duration_s = 5\n");
        let d = one(load_scenario(&p, &[]).unwrap_err());
        assert_eq!(d.suggestion.as_deref(), Some("sim.duration_s"));
    }

    #[test]
    fn wrong_type_points_at_value() {
        let p = tmp("wrongtype", "[sim]\nduration_s = \"long\"\n");
        let d = one(load_scenario(&p, &[]).unwrap_err());
        assert_eq!(d.key.as_deref(), Some("sim.duration_s"));
        assert_eq!(pos(&d), (2, 14));
        assert!(d.expected.unwrap().contains("number"));
    }

    #[test]
    fn bad_enum_value_suggests_variant() {
        let p = tmp("variant", "[steering]\nmode = \"virtual_structur\"\n");
        let d = one(load_scenario(&p, &[]).unwrap_err());
        assert_eq!(d.key.as_deref(), Some("steering.mode"));
        assert_eq!(d.suggestion.as_deref(), Some("\"virtual_structure\""));
    }

    #[test]
    fn semantic_error_gets_position() {
        let p = tmp("negative", "[sim]\nphysics_hz = 1000\nduration_s = -3\n");
        let d = one(load_scenario(&p, &[]).unwrap_err());
        assert_eq!(d.key.as_deref(), Some("sim.duration_s"));
        assert_eq!(pos(&d), (3, 14));
    }

    #[test]
    fn set_coerces_integer_into_float_and_resolves_canonically() {
        let p = tmp("set", "");
        let sets = vec!["sim.duration_s=120".to_string(), "name=1".to_string()];
        let (cfg, resolved) = load_scenario(&p, &sets).unwrap();
        assert_eq!(cfg.sim.duration_s, 120.0);
        assert_eq!(cfg.name, "1");
        assert!(resolved["sim"]["duration_s"].is_float());
    }

    #[test]
    fn set_bare_word_is_a_string() {
        let p = tmp("setstr", "");
        let sets = vec!["steering.mode=virtual_structure".to_string()];
        let (cfg, _) = load_scenario(&p, &sets).unwrap();
        assert_eq!(
            cfg.steering.mode,
            engine::config::SteeringMode::VirtualStructure
        );
    }

    #[test]
    fn set_unknown_key_cites_the_argument() {
        let p = tmp("setbad", "");
        let sets = vec!["uncertanty.psi_b_deg=3".to_string()];
        let d = one(load_scenario(&p, &sets).unwrap_err());
        assert_eq!(
            d.origin,
            Origin::Set {
                arg: sets[0].clone()
            }
        );
        assert_eq!(d.key.as_deref(), Some("uncertanty"));
        assert_eq!(d.suggestion.as_deref(), Some("uncertainty.psi_b_deg"));
    }

    #[test]
    fn set_semantic_error_cites_the_argument() {
        let p = tmp("setneg", "");
        let sets = vec!["sim.duration_s=-1".to_string()];
        let d = one(load_scenario(&p, &sets).unwrap_err());
        assert!(matches!(d.origin, Origin::Set { .. }));
    }

    #[test]
    fn malformed_toml_has_position() {
        let p = tmp("malformed", "[sim\nduration_s = 1\n");
        let d = one(load_scenario(&p, &[]).unwrap_err());
        assert_eq!(pos(&d).0, 1);
        assert!(d.problem.starts_with("malformed TOML"), "{d:?}");
    }

    #[test]
    fn osa() {
        assert_eq!(osa_distance("duration_s", "durtaion_s"), 1);
        assert_eq!(osa_distance("", "abc"), 3);
        assert_eq!(osa_distance("kitten", "sitting"), 3);
    }

    #[test]
    fn values_from_the_command_line() {
        assert_eq!(parse_value("3"), toml::Value::Integer(3));
        assert_eq!(parse_value("true"), toml::Value::Boolean(true));
        assert_eq!(parse_value("ideal"), toml::Value::String("ideal".into()));
        assert_eq!(parse_value("\"a b\""), toml::Value::String("a b".into()));
        assert!(parse_value("[1, 2]").is_array());
        assert!(parse_value("{ a = 1 }").is_table());
    }
}
