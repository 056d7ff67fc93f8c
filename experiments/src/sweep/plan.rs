//! Sweep files (CONTRACT.md "Sweep file") → a validated [`SweepPlan`]: every cell of the grid (or
//! zip) resolved into a [`ScenarioConfig`] and checked by `ScenarioConfig::validate` before the
//! first run, and every run given its `run_id` from the resolved config and the seed
//! (CONTRACT.md "Determinism"), never from its position in the grid.
//!
//! Errors reuse the scenario loader's diagnostics: an axis value that is the wrong type or out
//! of range is pointed at in the sweep file (line and column of the array element), an unknown
//! axis key gets the nearest valid key.

use std::collections::{BTreeMap, HashMap};
use std::ops::Range;
use std::path::{Path, PathBuf};

use engine::config::ScenarioConfig;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use toml::de::{DeTable, DeValue};

use crate::output::SweptType;
use crate::record::SweptValue;
use crate::runid;
use crate::scenario::{
    self, ConfigError, Diagnostic, Origin, SourceFile, apply_overrides, lookup, schema_of,
};

/// How the axes combine into cells.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SweepMode {
    /// The cartesian product of the axes, the first axis varying slowest.
    #[default]
    Grid,
    /// The axes advance together (all of the same length).
    Zip,
}

/// The sweep file as written (CONTRACT.md "Sweep file"). `seeds`, `axes` and `set` are kept as
/// TOML so that their errors can be pointed at precisely.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SweepFile {
    /// Sweep name (the `sweep` column) [default: the file name].
    pub name: Option<String>,
    /// Free text.
    pub description: Option<String>,
    /// The scenario file, relative to the sweep file.
    pub scenario: Option<String>,
    /// `N` (seeds 0..N-1) or an explicit list.
    pub seeds: Option<toml::Value>,
    /// `grid` (default) or `zip`.
    pub mode: SweepMode,
    /// Swept keys: dotted scenario key → list of values.
    pub axes: toml::Table,
    /// Fixed overrides for every run.
    pub set: toml::Table,
    /// Also write the `series` table for every run.
    pub trace: bool,
}

/// One swept key.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// Dotted scenario key (also the column name).
    pub key: String,
    /// Values as written in the sweep file.
    pub values: Vec<toml::Value>,
    /// Column type (from the resolved config, so `[5, 10]` on a float key is float64).
    pub ty: SweptType,
}

/// One combination of axis values, resolved.
#[derive(Clone, Debug)]
pub struct Cell {
    /// The resolved scenario.
    pub cfg: ScenarioConfig,
    /// The resolved scenario as TOML (the `config_toml` column).
    pub config_toml: String,
    /// The swept values, in axis order, typed as the columns.
    pub swept: Vec<(String, SweptValue)>,
}

/// One planned run.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PlannedRun {
    /// Index into [`SweepPlan::cells`].
    pub cell: usize,
    /// Replicate seed.
    pub seed: u64,
    /// Stable id.
    pub run_id: String,
}

/// A validated sweep: what will run, in plan order (cell-major, then seed).
#[derive(Clone, Debug)]
pub struct SweepPlan {
    /// Sweep name.
    pub name: String,
    /// Description, if any.
    pub description: Option<String>,
    /// The sweep file as given.
    pub sweep_file: PathBuf,
    /// The scenario file, resolved against the sweep file's directory.
    pub scenario_file: PathBuf,
    /// The sweep file's table as written.
    pub definition: toml::Table,
    /// `grid` or `zip`.
    pub mode: SweepMode,
    /// The axes, in file order.
    pub axes: Vec<Axis>,
    /// The `[set]` overrides, flattened to dotted keys.
    pub set: Vec<(String, toml::Value)>,
    /// `--set` arguments as given.
    pub cli_sets: Vec<String>,
    /// Seeds, as given or expanded from a count.
    pub seeds: Vec<u64>,
    /// Write `series` for every run.
    pub trace: bool,
    /// The cells.
    pub cells: Vec<Cell>,
    /// The runs.
    pub runs: Vec<PlannedRun>,
}

/// At most this many diagnostics are listed; the rest are counted.
const MAX_DIAGNOSTICS: usize = 12;

/// A larger plan is refused rather than exhausting memory while planning.
const MAX_RUNS: usize = 20_000_000;

impl SweepPlan {
    /// Reads, resolves and validates a sweep file with extra `--set` overrides (applied after
    /// `[set]`, before the axes). Every problem found is reported; nothing is run or written.
    pub fn load(path: &Path, cli_sets: &[String]) -> Result<Self, ConfigError> {
        let src = SourceFile::read(path)?;
        let schema = schema_of::<SweepFile>();
        let loaded = scenario::load_source::<SweepFile>(src, Vec::new(), &schema, |_| {})?;
        let file = loaded.value;
        let src = loaded.source;
        let spans = AxisSpans::parse(&src.text);
        let at_key = |key: &str| Origin::File {
            path: src.path.clone(),
            pos: src.key_position(key),
        };
        let at_value = |key: &str| Origin::File {
            path: src.path.clone(),
            pos: src.value_position(key).or_else(|| src.key_position(key)),
        };
        let diag =
            |origin: Origin, key: &str, problem: &str, found: Option<String>, expected: &str| {
                Diagnostic {
                    origin,
                    key: Some(key.to_string()),
                    problem: problem.to_string(),
                    found,
                    expected: Some(expected.to_string()),
                    suggestion: None,
                    help: None,
                }
            };
        let mut errors = Vec::new();

        // The scenario file, relative to the sweep file.
        let scenario_rel = match &file.scenario {
            Some(s) => s.clone(),
            None => {
                return Err(ConfigError::Invalid(vec![diag(
                    Origin::File {
                        path: src.path.clone(),
                        pos: None,
                    },
                    "scenario",
                    "missing key",
                    None,
                    "the scenario file, relative to this file, e.g. scenario = \
                     \"../experiments/scenarios/hover.toml\"",
                )]));
            }
        };
        let base_dir = path.parent().unwrap_or(Path::new(""));
        let scenario_file = base_dir.join(&scenario_rel);
        let scenario_src = match SourceFile::read(&scenario_file) {
            Ok(s) => s,
            Err(ConfigError::Read { source, .. }) => {
                return Err(ConfigError::Invalid(vec![Diagnostic {
                    origin: at_value("scenario"),
                    key: Some("scenario".into()),
                    problem: "cannot read the scenario file for".into(),
                    found: Some(format!("{} ({source})", scenario_file.display())),
                    expected: Some(
                        "an existing scenario file; the path is relative to the sweep file".into(),
                    ),
                    suggestion: None,
                    help: None,
                }]));
            }
            Err(e) => return Err(e),
        };

        // Seeds.
        let seeds = match &file.seeds {
            None => {
                errors.push(diag(
                    Origin::File {
                        path: src.path.clone(),
                        pos: None,
                    },
                    "seeds",
                    "missing key",
                    None,
                    "a count (seeds = 10 → seeds 0..9) or a list (seeds = [3, 7, 11])",
                ));
                Vec::new()
            }
            Some(v) => match parse_seeds(v) {
                Ok(s) => s,
                Err((found, expected)) => {
                    errors.push(diag(
                        at_value("seeds"),
                        "seeds",
                        "invalid value for",
                        Some(found),
                        &expected,
                    ));
                    Vec::new()
                }
            },
        };

        // Axes and fixed overrides, flattened to dotted keys.
        let mut axes_raw: Vec<(String, toml::Value)> = Vec::new();
        flatten(&file.axes, "", &mut axes_raw);
        let mut set: Vec<(String, toml::Value)> = Vec::new();
        flatten(&file.set, "", &mut set);
        let cli = scenario::set_overrides(cli_sets)?;

        let mut axes: Vec<(String, Vec<toml::Value>)> = Vec::new();
        for (key, v) in axes_raw {
            let full = format!("axes.{key}");
            match v {
                toml::Value::Array(a) if a.is_empty() => errors.push(diag(
                    at_value(&full),
                    &key,
                    "empty axis",
                    Some("[]".into()),
                    "a non-empty list of values",
                )),
                toml::Value::Array(a) => {
                    if axes.iter().any(|(k, _)| *k == key) {
                        errors.push(diag(
                            at_key(&full),
                            &key,
                            "axis written twice:",
                            None,
                            "each key once in [axes]",
                        ));
                    } else {
                        axes.push((key, a));
                    }
                }
                other => errors.push(diag(
                    at_value(&full),
                    &key,
                    "wrong type for axis",
                    Some(other.type_str().to_string()),
                    "a list of values, e.g. [0.0, 5.0, 10.0]",
                )),
            }
        }
        for (key, _) in &axes {
            if set.iter().any(|(k, _)| k == key) {
                errors.push(diag(
                    at_key(&format!("set.{key}")),
                    key,
                    "both swept and fixed:",
                    None,
                    "a key in [axes] or in [set], not both",
                ));
            }
            if cli.iter().any(|(k, _, _)| k == key) {
                errors.push(diag(
                    at_key(&format!("axes.{key}")),
                    key,
                    "swept in [axes] and set with --set:",
                    None,
                    "a swept key cannot also be fixed on the command line",
                ));
            }
        }
        if file.mode == SweepMode::Zip {
            let lens: Vec<usize> = axes.iter().map(|(_, v)| v.len()).collect();
            if lens.windows(2).any(|w| w[0] != w[1]) {
                let found = axes
                    .iter()
                    .map(|(k, v)| format!("`{k}` has {}", v.len()))
                    .collect::<Vec<_>>()
                    .join(", ");
                errors.push(diag(
                    at_key("axes"),
                    "axes",
                    "zip axes of unequal length:",
                    Some(found),
                    "with mode = \"zip\" every axis has the same number of values",
                ));
            }
        }

        // The base table: the scenario file, its default name, the fixed overrides.
        let sc_schema = schema_of::<ScenarioConfig>();
        scenario::deserialize_file::<ScenarioConfig>(&scenario_src, &sc_schema)?;
        let mut base = scenario_src.table.clone();
        let stem = scenario_file
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        if !base.contains_key("name") && !stem.is_empty() {
            base.insert("name".into(), toml::Value::String(stem));
        }
        let mut fixed: Vec<(String, toml::Value, Origin)> = set
            .iter()
            .map(|(k, v)| (k.clone(), v.clone(), at_value(&format!("set.{k}"))))
            .collect();
        fixed.extend(cli);
        let mut fixed_keys = BTreeMap::new();
        match apply_overrides::<ScenarioConfig>(&mut base, fixed.clone(), &sc_schema) {
            Ok(keys) => fixed_keys = keys,
            Err(e) => errors.extend(e.diagnostics().iter().cloned()),
        }

        // Each axis key, then each value on its own: an unknown key is reported once at the
        // key, a bad value at its element.
        let mut element_origins: HashMap<(usize, usize), Origin> = HashMap::new();
        for (ai, (key, values)) in axes.iter().enumerate() {
            let full = format!("axes.{key}");
            let key_origin = at_key(&full);
            let mut t = base.clone();
            if let Err(e) = apply_overrides::<ScenarioConfig>(
                &mut t,
                vec![(key.clone(), values[0].clone(), key_origin.clone())],
                &sc_schema,
            ) && let Some(d) = e.diagnostics().first()
                && (d.problem == "unknown key" || d.problem.starts_with("not a section"))
            {
                errors.push(d.clone());
                continue;
            }
            for (vi, v) in values.iter().enumerate() {
                let origin = match spans.element(&src, key, vi) {
                    Some(pos) => Origin::File {
                        path: src.path.clone(),
                        pos: Some(pos),
                    },
                    None => at_value(&full),
                };
                element_origins.insert((ai, vi), origin.clone());
                let mut t = base.clone();
                if let Err(e) = apply_overrides::<ScenarioConfig>(
                    &mut t,
                    vec![(key.clone(), v.clone(), origin)],
                    &sc_schema,
                ) {
                    errors.extend(e.diagnostics().iter().cloned());
                }
            }
        }
        if !errors.is_empty() {
            return Err(invalid(errors));
        }

        // The cells.
        let combos = combinations(
            file.mode,
            &axes.iter().map(|(_, v)| v.len()).collect::<Vec<_>>(),
        );
        let n_runs = combos.len().saturating_mul(seeds.len());
        if n_runs > MAX_RUNS {
            return Err(invalid(vec![diag(
                at_key("axes"),
                "axes",
                "too many runs:",
                Some(format!("{} cells × {} seeds", combos.len(), seeds.len())),
                &format!("at most {MAX_RUNS} runs in one sweep; split it"),
            )]));
        }
        let mut cells = Vec::with_capacity(combos.len());
        let mut canonical = Vec::with_capacity(combos.len());
        let mut resolved_swept: Vec<Vec<toml::Value>> = Vec::with_capacity(combos.len());
        for combo in &combos {
            let mut t = base.clone();
            let mut origins = fixed_keys.clone();
            let mut overrides = Vec::with_capacity(axes.len());
            for (ai, &vi) in combo.iter().enumerate() {
                let (key, values) = &axes[ai];
                let origin = element_origins[&(ai, vi)].clone();
                origins.insert(key.clone(), origin.clone());
                overrides.push((key.clone(), values[vi].clone(), origin));
            }
            // Each value was checked alone; the combination may still fail (e.g. a key that
            // only exists for one variant of another swept key): blame the override.
            if let Err(e) = apply_overrides::<ScenarioConfig>(&mut t, overrides, &sc_schema) {
                errors.extend(e.diagnostics().iter().cloned());
                continue;
            }
            let cfg: ScenarioConfig = match t.try_into::<ScenarioConfig>() {
                Ok(c) => c,
                Err(e) => {
                    let mut d = scenario::diagnose_serde(e.message(), None, &sc_schema);
                    d.origin = Origin::File {
                        path: scenario_file.clone(),
                        pos: None,
                    };
                    errors.push(d);
                    continue;
                }
            };
            if let Err(issues) = cfg.validate() {
                for i in issues {
                    let origin = origins
                        .get(&i.key)
                        .cloned()
                        .unwrap_or_else(|| Origin::File {
                            path: scenario_file.clone(),
                            pos: scenario_src
                                .value_position(&i.key)
                                .or_else(|| scenario_src.key_position(&i.key)),
                        });
                    let d = Diagnostic::from_issue(origin, &i);
                    if !errors.contains(&d) {
                        errors.push(d);
                    }
                }
                continue;
            }
            // The "auto" keys sized from the cell before its run ids and config_toml.
            let cfg = engine::sim::resolve_auto(&cfg);
            let resolved = scenario::resolved_table(&cfg);
            resolved_swept.push(
                axes.iter()
                    .map(|(k, _)| {
                        lookup(&resolved, k)
                            .cloned()
                            .unwrap_or(toml::Value::Boolean(false))
                    })
                    .collect(),
            );
            canonical.push(runid::canonical_config(&cfg));
            cells.push(Cell {
                config_toml: toml::to_string(&resolved)
                    .expect("a resolved table always serialises"),
                cfg,
                swept: Vec::new(),
            });
        }
        if !errors.is_empty() {
            return Err(invalid(errors));
        }

        // Column types from the resolved values.
        let types: Vec<SweptType> = (0..axes.len())
            .map(|ai| column_type(resolved_swept.iter().map(|r| &r[ai])))
            .collect();
        for (cell, vals) in cells.iter_mut().zip(&resolved_swept) {
            cell.swept = axes
                .iter()
                .zip(&types)
                .zip(vals)
                .map(|(((k, _), ty), v)| (k.clone(), swept_value(v, *ty)))
                .collect();
        }

        // Runs; two cells that resolve to the same config would share run ids.
        let mut runs = Vec::with_capacity(n_runs);
        let mut seen: HashMap<&str, usize> = HashMap::new();
        for (ci, c) in canonical.iter().enumerate() {
            if let Some(&other) = seen.get(c.as_str()) {
                errors.push(diag(
                    at_key("axes"),
                    "axes",
                    "two cells resolve to the same scenario:",
                    Some(format!(
                        "{} and {}",
                        describe_cell(&cells[other]),
                        describe_cell(&cells[ci])
                    )),
                    "distinct values on every axis (a duplicate value, or a value equal to the \
                     scenario's own after normalisation)",
                ));
                continue;
            }
            seen.insert(c, ci);
            for &seed in &seeds {
                runs.push(PlannedRun {
                    cell: ci,
                    seed,
                    run_id: runid::run_id_of_canonical(c, seed),
                });
            }
        }
        if !errors.is_empty() {
            return Err(invalid(errors));
        }

        let name = file.name.clone().unwrap_or_else(|| {
            path.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "sweep".into())
        });
        Ok(SweepPlan {
            name,
            description: file.description.clone(),
            sweep_file: path.to_owned(),
            scenario_file,
            definition: src.table.clone(),
            mode: file.mode,
            axes: axes
                .into_iter()
                .zip(types)
                .map(|((key, values), ty)| Axis { key, values, ty })
                .collect(),
            set,
            cli_sets: cli_sets.to_vec(),
            seeds,
            trace: file.trace,
            cells,
            runs,
        })
    }

    /// The swept columns of the `runs` table.
    pub fn swept_columns(&self) -> Vec<(String, SweptType)> {
        self.axes.iter().map(|a| (a.key.clone(), a.ty)).collect()
    }

    /// A short id of the whole plan (all shards): SHA-256 over the sorted run ids. Shards of one
    /// sweep agree on it, so they may share a DIR.
    pub fn fingerprint(&self) -> String {
        let mut ids: Vec<&str> = self.runs.iter().map(|r| r.run_id.as_str()).collect();
        ids.sort_unstable();
        let mut h = Sha256::new();
        for id in ids {
            h.update(id.as_bytes());
            h.update(b"\n");
        }
        h.finalize()[..8]
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    /// The runs of shard `k` of `n` (1-based): `shard_hash(run_id) % n == k - 1`.
    pub fn shard_runs(&self, k: u64, n: u64) -> Vec<usize> {
        (0..self.runs.len())
            .filter(|&i| runid::shard_hash(&self.runs[i].run_id) % n == k - 1)
            .collect()
    }
}

/// `key=value, …` of a cell, for messages.
pub fn describe_cell(c: &Cell) -> String {
    if c.swept.is_empty() {
        return "(no axes)".into();
    }
    c.swept
        .iter()
        .map(|(k, v)| format!("{k}={}", render_swept(v)))
        .collect::<Vec<_>>()
        .join(", ")
}

/// A swept value as text.
pub fn render_swept(v: &SweptValue) -> String {
    match v {
        SweptValue::Int(x) => x.to_string(),
        SweptValue::Float(x) => format!("{x:?}"),
        SweptValue::Bool(x) => x.to_string(),
        SweptValue::Str(x) => x.clone(),
    }
}

fn invalid(mut errors: Vec<Diagnostic>) -> ConfigError {
    if errors.len() > MAX_DIAGNOSTICS {
        let more = errors.len() - MAX_DIAGNOSTICS;
        errors.truncate(MAX_DIAGNOSTICS);
        errors.push(Diagnostic {
            origin: Origin::Set {
                arg: "…".to_string(),
            },
            key: None,
            problem: format!("and {more} more problems"),
            found: None,
            expected: None,
            suggestion: None,
            help: None,
        });
    }
    ConfigError::Invalid(errors)
}

/// `seeds = N` → 0..N-1; `seeds = [..]` → as given (distinct, ≥ 0). Err: (found, expected).
fn parse_seeds(v: &toml::Value) -> Result<Vec<u64>, (String, String)> {
    let expected = "a count ≥ 1 (seeds = 10 → seeds 0..9) or a non-empty list of distinct \
                    non-negative integers (seeds = [3, 7, 11])";
    match v {
        toml::Value::Integer(n) if *n >= 1 && *n as u64 <= MAX_RUNS as u64 => {
            Ok((0..*n as u64).collect())
        }
        toml::Value::Integer(n) => Err((n.to_string(), expected.into())),
        toml::Value::Array(a) if a.is_empty() => Err(("[]".into(), expected.into())),
        toml::Value::Array(a) => {
            let mut out = Vec::with_capacity(a.len());
            for x in a {
                match x.as_integer() {
                    Some(s) if s >= 0 => {
                        if out.contains(&(s as u64)) {
                            return Err((format!("seed {s} twice"), expected.into()));
                        }
                        out.push(s as u64)
                    }
                    _ => return Err((x.to_string(), expected.into())),
                }
            }
            Ok(out)
        }
        other => Err((other.type_str().to_string(), expected.into())),
    }
}

/// Flattens nested tables into dotted keys: `[axes.formation] n_uav = [..]` and
/// `"formation.n_uav" = [..]` mean the same. Every non-table value is a leaf (under `[set]` an
/// override so merges into a section instead of replacing it; under `[axes]` the caller then
/// requires each leaf to be an array).
fn flatten(t: &toml::Table, prefix: &str, out: &mut Vec<(String, toml::Value)>) {
    for (k, v) in t {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(inner) => flatten(inner, &key, out),
            v => out.push((key, v.clone())),
        }
    }
}

/// Index tuples of the cells: the cartesian product (first axis slowest) or the zip.
fn combinations(mode: SweepMode, lens: &[usize]) -> Vec<Vec<usize>> {
    match mode {
        SweepMode::Zip => {
            let n = lens.first().copied().unwrap_or(1);
            (0..n).map(|i| vec![i; lens.len()]).collect()
        }
        SweepMode::Grid => {
            let mut out = vec![Vec::new()];
            for &len in lens {
                out = out
                    .into_iter()
                    .flat_map(|prefix| {
                        (0..len).map(move |i| {
                            let mut p = prefix.clone();
                            p.push(i);
                            p
                        })
                    })
                    .collect();
            }
            out
        }
    }
}

fn column_type<'a>(vals: impl Iterator<Item = &'a toml::Value>) -> SweptType {
    let mut ty: Option<SweptType> = None;
    for v in vals {
        let t = match v {
            toml::Value::Integer(_) => SweptType::Int,
            toml::Value::Float(_) => SweptType::Float,
            toml::Value::Boolean(_) => SweptType::Bool,
            _ => SweptType::Str,
        };
        ty = Some(match (ty, t) {
            (None, t) => t,
            (Some(a), b) if a == b => a,
            (Some(SweptType::Int), SweptType::Float) | (Some(SweptType::Float), SweptType::Int) => {
                SweptType::Float
            }
            _ => SweptType::Str,
        });
    }
    ty.unwrap_or(SweptType::Str)
}

fn swept_value(v: &toml::Value, ty: SweptType) -> SweptValue {
    match (ty, v) {
        (SweptType::Int, toml::Value::Integer(x)) => SweptValue::Int(*x),
        (SweptType::Float, toml::Value::Float(x)) => SweptValue::Float(*x),
        (SweptType::Float, toml::Value::Integer(x)) => SweptValue::Float(*x as f64),
        (SweptType::Bool, toml::Value::Boolean(x)) => SweptValue::Bool(*x),
        (_, toml::Value::String(s)) => SweptValue::Str(s.clone()),
        (_, other) => SweptValue::Str(other.to_string()),
    }
}

/// Spans of the array elements under `[axes]`, by flattened dotted key, for error positions.
struct AxisSpans(HashMap<String, Vec<Range<usize>>>);

impl AxisSpans {
    fn parse(text: &str) -> Self {
        let mut out = HashMap::new();
        if let Ok(doc) = DeTable::parse(text)
            && let Some(axes) = doc.get_ref().get("axes")
            && let DeValue::Table(t) = axes.get_ref()
        {
            walk(t, "", &mut out);
        }
        return AxisSpans(out);

        fn walk(t: &DeTable<'_>, prefix: &str, out: &mut HashMap<String, Vec<Range<usize>>>) {
            for (k, v) in t.iter() {
                let key = if prefix.is_empty() {
                    k.get_ref().to_string()
                } else {
                    format!("{prefix}.{}", k.get_ref())
                };
                match v.get_ref() {
                    DeValue::Table(inner) => walk(inner, &key, out),
                    DeValue::Array(a) => {
                        out.insert(key, a.iter().map(|x| x.span()).collect());
                    }
                    _ => {}
                }
            }
        }
    }

    fn element(&self, src: &SourceFile, key: &str, i: usize) -> Option<scenario::Position> {
        self.0
            .get(key)
            .and_then(|v| v.get(i))
            .map(|s| src.position(s.clone()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_and_zip() {
        assert_eq!(combinations(SweepMode::Grid, &[2, 2]).len(), 4);
        assert_eq!(
            combinations(SweepMode::Grid, &[2, 3])[1],
            vec![0, 1],
            "first axis slowest"
        );
        assert_eq!(
            combinations(SweepMode::Zip, &[3, 3]),
            vec![vec![0, 0], vec![1, 1], vec![2, 2]]
        );
        assert_eq!(
            combinations(SweepMode::Grid, &[]),
            vec![Vec::<usize>::new()]
        );
    }

    #[test]
    fn seeds_forms() {
        assert_eq!(
            parse_seeds(&toml::Value::Integer(3)).unwrap(),
            vec![0, 1, 2]
        );
        assert!(parse_seeds(&toml::Value::Integer(0)).is_err());
        let l: toml::Value = toml::Value::Array(vec![7.into(), 3.into()]);
        assert_eq!(parse_seeds(&l).unwrap(), vec![7, 3]);
        let d: toml::Value = toml::Value::Array(vec![7.into(), 7.into()]);
        assert!(parse_seeds(&d).is_err());
    }
}
