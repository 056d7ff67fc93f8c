//! A TOML source kept with the span of every key and value, so that problems found after
//! parsing (by serde or by semantic validation) can be pointed at by line and column.

use std::ops::Range;
use std::path::{Path, PathBuf};

use toml::de::{DeTable, DeValue};

use super::diagnostics::{ConfigError, Diagnostic, Origin, Position, join};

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
                    help: None,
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
    pub(super) fn key_at(&self, at: usize) -> Option<&str> {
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
            help: None,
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
