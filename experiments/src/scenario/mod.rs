//! Scenario files (TOML) → [`ScenarioConfig`], with `--set KEY=VALUE` overrides and precise
//! errors: file, line, column, the dotted key, what was expected and the closest valid key
//! (CONTRACT.md "Commands", exit status 2).
//!
//! The machinery is generic over any `T: DeserializeOwned` so the sweep file reuses it. Valid
//! keys are never listed by hand: they come from serde's own "unknown field … expected one of"
//! message and from serialising `T::default()` (the *schema* table), so sections added to the
//! config later are picked up without touching this module.
//!
//! This module loads and composes (file, then `prepare`, then overrides, then validation);
//! [`diagnostics`] renders the problems and finds the nearest valid keys, [`source`] keeps the
//! spans they point at, and [`overrides`] parses and applies `--set`.

pub mod diagnostics;
pub mod overrides;
pub mod source;

use std::collections::BTreeMap;
use std::path::Path;

use engine::config::{ConfigIssue, ScenarioConfig};
use serde::Serialize;
use serde::de::DeserializeOwned;

pub use diagnostics::{
    ConfigError, Diagnostic, Origin, Position, diagnose_serde, nearest, osa_distance,
};
pub use overrides::{
    InsertError, apply_overrides, insert_dotted, lookup, parse_set, parse_value, set_overrides,
};
pub use source::SourceFile;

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
    /// Maps semantic issues (dotted key, expected, found, help) to diagnostics: an overridden key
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
                Diagnostic::from_issue(origin, i)
            })
            .collect()
    }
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
    // The "auto" keys sized from the scenario before anything reads it (run id, config_toml).
    let mut loaded = loaded;
    loaded.value = engine::sim::resolve_auto(&loaded.value);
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
    use std::path::PathBuf;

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
}
