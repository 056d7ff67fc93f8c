//! Command-line and sweep overrides: `--set KEY=VALUE` parsing, reading and writing dotted keys
//! of a table, and applying overrides one at a time so an error is blamed on its override.

use std::collections::BTreeMap;

use serde::de::DeserializeOwned;

use super::diagnostics::{ConfigError, Diagnostic, Origin, diagnose_serde, join, parse_unknown};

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
            help: None,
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

/// Why [`insert_dotted`] could not write a key.
///
/// A small enum of its own rather than a [`ConfigIssue`](engine::config::ConfigIssue): the
/// failure is about the shape of the table (a path that runs through a value), not about a value
/// out of its range, so there is no "found" value to report and no section check that produced
/// it; and `insert_dotted` does not know where the override came from. Its caller pairs it with
/// the override's [`Origin`] to make the `not a section:` [`Diagnostic`].
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum InsertError {
    /// A segment on the way to `key` is a plain value, not a section.
    #[error("`{at}` is a value, so `{key}` cannot be set")]
    NotASection {
        /// The dotted prefix of `key` that holds a value.
        at: String,
        /// The key that was to be written.
        key: String,
    },
}

/// Writes `value` at the dotted `key` of `table`, creating missing sections. Fails when a
/// segment on the way is a plain value rather than a section.
pub fn insert_dotted(
    table: &mut toml::Table,
    key: &str,
    value: toml::Value,
) -> Result<(), InsertError> {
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
            _ => {
                return Err(InsertError::NotASection {
                    at: walked,
                    key: key.to_string(),
                });
            }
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
        if let Err(e) = insert_dotted(&mut trial, &key, value.clone()) {
            let InsertError::NotASection { at, .. } = &e;
            return Err(ConfigError::Invalid(vec![Diagnostic {
                origin,
                key: Some(at.clone()),
                problem: "not a section:".into(),
                found: None,
                expected: Some(e.to_string()),
                suggestion: None,
                help: None,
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

/// Parses `--set` arguments into overrides citing themselves.
pub fn set_overrides(sets: &[String]) -> Result<Vec<(String, toml::Value, Origin)>, ConfigError> {
    sets.iter()
        .map(|arg| {
            let (k, v) = parse_set(arg)?;
            Ok((k, v, Origin::Set { arg: arg.clone() }))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_from_the_command_line() {
        assert_eq!(parse_value("3"), toml::Value::Integer(3));
        assert_eq!(parse_value("true"), toml::Value::Boolean(true));
        assert_eq!(parse_value("ideal"), toml::Value::String("ideal".into()));
        assert_eq!(parse_value("\"a b\""), toml::Value::String("a b".into()));
        assert!(parse_value("[1, 2]").is_array());
        assert!(parse_value("{ a = 1 }").is_table());
    }

    #[test]
    fn insert_through_a_value_names_the_value() {
        let mut t: toml::Table = "[sim]\nduration_s = 5.0\n".parse().unwrap();
        let e = insert_dotted(&mut t, "sim.duration_s.x", toml::Value::Integer(1)).unwrap_err();
        assert_eq!(
            e,
            InsertError::NotASection {
                at: "sim.duration_s".into(),
                key: "sim.duration_s.x".into(),
            }
        );
        assert_eq!(
            e.to_string(),
            "`sim.duration_s` is a value, so `sim.duration_s.x` cannot be set"
        );
        insert_dotted(&mut t, "formation.n_uav", toml::Value::Integer(3)).unwrap();
        assert_eq!(
            lookup(&t, "formation.n_uav"),
            Some(&toml::Value::Integer(3))
        );
    }
}
