//! The configuration surface under fuzzing (issue 24, CONTRACT.md "Exit status", "Errors"):
//! seeded, structure-aware mutations of every key of every bundled scenario
//! (`experiments/scenarios/`) and sweep file (`sweeps/`) — NaN, ±inf, 0, negative, huge, wrong
//! types, unknown keys, arrays of the wrong length, several keys at once — each loaded exactly as
//! `formation run` / `formation sweep` load it and, when accepted, flown for a short time.
//!
//! Every outcome must be one the contract allows: refused with a message (exit 2, nothing
//! written), or run to the end (exit 0), or a legitimate `diverged` run (an in-domain but absurd
//! value, e.g. a finite gain of 10⁹, exit 1). Never a panic (at load, in the notes or in the run),
//! and never an accepted NaN. A failing case prints the command that replays it.
//!
//! The keys are not listed by hand: they are the bundled files' resolved tables (every key with
//! its default) plus, per section, the fields serde lists when asked for an unknown one (the keys
//! whose default is unset). So keys added later are fuzzed without touching this file.
//!
//! `fuzz_ci` runs a few hundred cases (CI); `fuzz_full` (ignored) runs 10⁴ and prints the counts:
//! `cargo test --release -p formation-tests -- --ignored fuzz_full --nocapture`.
//! `FORMATION_FUZZ_SEED` and `FORMATION_FUZZ_CASES` override the seed and the count.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use experiments::record::RunStatus;
use experiments::runner::{RunOptions, run_scenario};
use experiments::scenario::{load_scenario, lookup, resolved_table};
use experiments::sweep::SweepPlan;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use toml::Value;

/// Simulated seconds a mutated scenario is flown for \[chosen\]: past the first control periods,
/// the motors' spin-up and the first relative measurements (the take-off itself climbs at
/// 0.5 m/s), so a value that breaks the physics, the estimators or a sensor shows; short enough
/// for a few hundred cases in well under a minute on two cores.
const CAP_S: f64 = 1.5;
/// Characterisation dwell per pose \[s\] in the fuzzed runs (their length is poses × dwell, not
/// `sim.duration_s`).
const DWELL_CAP_S: f64 = 0.02;
/// Largest formation a fuzzed run flies \[chosen\]: a valid `n_uav` of thousands would make one
/// case cost minutes; sizes beyond are checked by the scalability tests.
const N_UAV_CAP: i64 = 40;
/// The CI run's case count and the full run's.
const CI_CASES: usize = 300;
const FULL_CASES: usize = 10_000;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A path as a replay command shows it: relative to the repository root.
fn shown(p: &Path) -> String {
    p.strip_prefix(root())
        .map(|r| r.display().to_string())
        .unwrap_or_else(|_| p.display().to_string())
}

fn toml_files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .expect("a bundled directory")
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

/// One fuzzable key of a file: its dotted path and its value (`None`: a field whose default is
/// unset, so its type is unknown here).
#[derive(Clone, Debug)]
struct Key {
    path: String,
    value: Option<Value>,
    /// Fields of one element, for an array of tables (`timeline`, `steering.goals`, …).
    element_fields: Vec<String>,
}

/// A bundled scenario and its keys.
struct Target {
    file: PathBuf,
    keys: Vec<Key>,
    characterization: bool,
}

fn join(prefix: &str, k: &str) -> String {
    if prefix.is_empty() {
        k.to_string()
    } else {
        format!("{prefix}.{k}")
    }
}

/// The field names serde lists for an unknown key at `section` ("" = top level), through the
/// loader's own diagnostic (`one of `a`, `b` in [section]`).
fn fields_of(file: &Path, set: &str) -> Vec<String> {
    let Err(e) = load_scenario(file, &[set.to_string()]) else {
        return Vec::new();
    };
    let d = &e.diagnostics()[0];
    let Some(exp) = &d.expected else {
        return Vec::new();
    };
    exp.split('`')
        .skip(1)
        .step_by(2)
        .filter(|f| *f != "zz_probe")
        .map(str::to_string)
        .collect()
}

/// The `[debug]` section is left out: it is the test-only fault injection whose values make a
/// run panic or diverge on purpose (`debug.panic_at_s`, `debug.nan_at_s`).
const UNFUZZED: &[&str] = &["debug"];

fn walk(file: &Path, t: &toml::Table, prefix: &str, out: &mut Vec<Key>) {
    for (k, v) in t {
        let p = join(prefix, k);
        if UNFUZZED.contains(&p.as_str()) {
            continue;
        }
        match v {
            Value::Table(inner) => {
                out.push(Key {
                    path: p.clone(),
                    value: Some(v.clone()),
                    element_fields: Vec::new(),
                });
                walk(file, inner, &p, out);
            }
            Value::Array(a) if a.first().is_some_and(Value::is_table) => {
                let probe = format!("{p}=[{{zz_probe = 1}}]");
                out.push(Key {
                    path: p,
                    value: Some(v.clone()),
                    element_fields: fields_of(file, &probe),
                });
            }
            _ => out.push(Key {
                path: p,
                value: Some(v.clone()),
                element_fields: Vec::new(),
            }),
        }
    }
    // The fields of this section whose default is unset (absent from the resolved table).
    let probe = format!("{}=1", join(prefix, "zz_probe"));
    for f in fields_of(file, &probe) {
        if !t.contains_key(&f) && !UNFUZZED.contains(&join(prefix, &f).as_str()) {
            out.push(Key {
                path: join(prefix, &f),
                value: None,
                element_fields: Vec::new(),
            });
        }
    }
}

fn targets() -> &'static Vec<Target> {
    static T: OnceLock<Vec<Target>> = OnceLock::new();
    T.get_or_init(|| {
        toml_files(&root().join("experiments/scenarios"))
            .into_par_iter()
            .map(|file| {
                let (cfg, resolved) = load_scenario(&file, &[]).expect("a bundled scenario loads");
                let mut keys = Vec::new();
                walk(&file, &resolved, "", &mut keys);
                Target {
                    file,
                    keys,
                    characterization: cfg.characterization.is_some(),
                }
            })
            .collect()
    })
}

fn sweeps() -> &'static Vec<(PathBuf, toml::Table)> {
    static S: OnceLock<Vec<(PathBuf, toml::Table)>> = OnceLock::new();
    S.get_or_init(|| {
        toml_files(&root().join("sweeps"))
            .into_iter()
            .chain(toml_files(&root().join("sweeps/cluster")))
            .map(|f| {
                let t: toml::Table = std::fs::read_to_string(&f)
                    .expect("a bundled sweep reads")
                    .parse()
                    .expect("a bundled sweep parses");
                (f, t)
            })
            .collect()
    })
}

/// A number, mostly out of every domain, sometimes a plausible one near `x`.
fn float_value(rng: &mut ChaCha8Rng, x: f64) -> f64 {
    let x = if x.is_finite() && x != 0.0 { x } else { 1.0 };
    match rng.random_range(0..16) {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => f64::NEG_INFINITY,
        3 => 0.0,
        4 => -x,
        5 => -1.0,
        6 => 1e308,
        7 => -1e308,
        8 => 4_294_967_296.0,
        9 => 9.2e18,
        10 => 1e-300,
        11 => x * 1e6,
        12 => x * 1e-6,
        13 => -0.0,
        _ => x * rng.random_range(0.25..4.0),
    }
}

fn int_value(rng: &mut ChaCha8Rng, n: i64) -> Value {
    match rng.random_range(0..12) {
        0 => Value::Integer(0),
        1 => Value::Integer(-1),
        2 => Value::Integer(1),
        3 => Value::Integer(4_294_967_296),
        4 => Value::Integer(i64::MAX),
        5 => Value::Integer(i64::MIN),
        6 => Value::Integer(n.saturating_add(1)),
        7 => Value::Integer(n.saturating_mul(1000)),
        8 => Value::Float(f64::NAN),
        9 => Value::Float(n as f64 + 0.5),
        _ => Value::Integer(rng.random_range(0..(n.clamp(1, 1000) * 3))),
    }
}

/// A value of another type than `v`'s.
fn wrong_type(rng: &mut ChaCha8Rng) -> Value {
    match rng.random_range(0..5) {
        0 => Value::String("zz_text".into()),
        1 => Value::Boolean(true),
        2 => Value::Array(vec![Value::Integer(1), Value::Integer(2)]),
        3 => Value::Table(toml::Table::from_iter([(
            "zz_key".to_string(),
            Value::Integer(1),
        )])),
        _ => Value::Datetime("1979-05-27T07:32:00Z".parse().expect("a datetime")),
    }
}

/// A mutation of `v` (`None`: a field of unknown type, fuzzed with numbers and wrong types).
fn mutate(rng: &mut ChaCha8Rng, v: Option<&Value>, fields: &[String]) -> Value {
    if rng.random_range(0..8) == 0 {
        return wrong_type(rng);
    }
    match v {
        None => {
            if rng.random_bool(0.7) {
                Value::Float(float_value(rng, 1.0))
            } else {
                int_value(rng, 1)
            }
        }
        Some(Value::Float(x)) => Value::Float(float_value(rng, *x)),
        Some(Value::Integer(n)) => int_value(rng, *n),
        Some(Value::Boolean(b)) => match rng.random_range(0..3) {
            0 => Value::Boolean(!b),
            1 => Value::Integer(1),
            _ => Value::String("yes".into()),
        },
        Some(Value::String(s)) => match rng.random_range(0..6) {
            0 => Value::String(String::new()),
            1 => Value::String("auto".into()),
            2 => Value::String(format!("{s}_zz")),
            3 => Value::String(s.chars().skip(1).collect()),
            4 => Value::Float(f64::NAN),
            _ => Value::Integer(7),
        },
        Some(Value::Array(a)) => {
            let mut a = a.clone();
            match rng.random_range(0..5) {
                0 => {
                    a.pop();
                }
                1 => {
                    let extra = a.last().cloned().unwrap_or(Value::Float(1.0));
                    a.push(extra);
                }
                2 => a.clear(),
                _ if a.is_empty() => a.push(Value::Float(float_value(rng, 1.0))),
                _ => {
                    let k = rng.random_range(0..a.len());
                    a[k] = match &a[k] {
                        Value::Table(t) => Value::Table(mutate_table(rng, t, fields)),
                        e => mutate(rng, Some(&e.clone()), &[]),
                    };
                }
            }
            Value::Array(a)
        }
        Some(Value::Table(_)) => match rng.random_range(0..3) {
            0 => Value::Integer(3),
            1 => Value::String("zz_text".into()),
            _ => Value::Array(Vec::new()),
        },
        Some(Value::Datetime(_)) => Value::Integer(0),
    }
}

/// One field of an element of an array of tables mutated (or an unknown one added).
fn mutate_table(rng: &mut ChaCha8Rng, t: &toml::Table, fields: &[String]) -> toml::Table {
    let mut t = t.clone();
    if rng.random_range(0..10) == 0 || fields.is_empty() {
        t.insert("zz_unknown".into(), Value::Integer(1));
        return t;
    }
    let f = &fields[rng.random_range(0..fields.len())];
    let nv = mutate(rng, t.get(f), &[]);
    t.insert(f.clone(), nv);
    t
}

/// Keeps a valid mutation of a key that sets a run's length or size within the caps, so a case
/// stays short (an invalid value is kept as it is: its refusal is what is tested).
fn within_caps(key: &str, v: Value) -> Value {
    let cap = |x: f64, c: f64| if x.is_finite() && x > c { c } else { x };
    match (key, v) {
        ("sim.duration_s", Value::Float(x)) => Value::Float(cap(x, CAP_S)),
        ("sim.duration_s", Value::Integer(n)) if n > 1 => Value::Integer(1),
        ("characterization.dwell_s", Value::Float(x)) => Value::Float(cap(x, DWELL_CAP_S)),
        ("characterization.dwell_s", Value::Integer(n)) if n > 0 => Value::Float(DWELL_CAP_S),
        ("formation.n_uav", Value::Integer(n)) if n > N_UAV_CAP && n <= 100_000 => {
            Value::Integer(N_UAV_CAP)
        }
        (_, v) => v,
    }
}

/// One `--set KEY=VALUE` argument; a float is written in its shortest exact form (`1e308`, not
/// 309 digits).
fn set_arg(key: &str, v: &Value) -> String {
    match v {
        Value::Float(x) if x.is_nan() => format!("{key}=nan"),
        Value::Float(x) if x.is_infinite() => {
            format!("{key}={}inf", if *x > 0.0 { "" } else { "-" })
        }
        Value::Float(x) if x.fract() == 0.0 && x.abs() < 1e15 => format!("{key}={x:.1}"),
        Value::Float(x) => format!("{key}={x:e}"),
        v => format!("{key}={v}"),
    }
}

/// A shell word.
fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// What one case came to.
#[derive(Clone, Debug, PartialEq)]
enum Outcome {
    /// Refused with a message (exit 2).
    Refused,
    /// Ran to the end (exit 0).
    Ok,
    /// Diverged from an accepted, finite value (exit 1, a legitimate outcome).
    Diverged(String),
    /// A contract violation: a panic, an accepted NaN, a refusal without a message.
    Fail(String),
}

/// A scenario case: the file, the mutations as `--set` arguments and the caps appended.
struct ScenarioCase {
    file: PathBuf,
    sets: Vec<String>,
}

impl ScenarioCase {
    fn replay(&self) -> String {
        let mut s = format!("formation run {}", shown(&self.file));
        for a in &self.sets {
            let _ = write!(s, " --set {}", quote(a));
        }
        s + " --out /tmp/formation-fuzz-replay --force"
    }
}

/// A scenario case from mutations of `t`'s keys; the caps follow, unless a mutation is at (or
/// above) the capped key, in which case its value was kept within the cap.
fn scenario_case(rng: &mut ChaCha8Rng, t: &Target) -> ScenarioCase {
    let n = match rng.random_range(0..20) {
        0..=11 => 1,
        12..=16 => 2,
        _ => rng.random_range(3..=5),
    };
    let mut muts: Vec<(String, Value)> = Vec::new();
    for _ in 0..n {
        let k = &t.keys[rng.random_range(0..t.keys.len())];
        if rng.random_range(0..14) == 0 {
            // An unknown key beside this one.
            let parent = k.path.rsplit_once('.').map_or("", |(p, _)| p);
            muts.push((join(parent, "zz_unknown_key"), Value::Integer(1)));
            continue;
        }
        let v = within_caps(&k.path, mutate(rng, k.value.as_ref(), &k.element_fields));
        muts.push((k.path.clone(), v));
    }
    let mut sets: Vec<String> = muts.iter().map(|(k, v)| set_arg(k, v)).collect();
    let touches = |cap: &str| {
        muts.iter()
            .any(|(k, _)| k.is_empty() || cap == k || cap.starts_with(&format!("{k}.")))
    };
    if !touches("sim.duration_s") {
        sets.push(format!("sim.duration_s={CAP_S}"));
    }
    if t.characterization && !touches("characterization.dwell_s") {
        sets.push(format!("characterization.dwell_s={DWELL_CAP_S}"));
    }
    ScenarioCase {
        file: t.file.clone(),
        sets,
    }
}

/// The first NaN in a resolved table, by key.
fn nan_in(t: &toml::Table, prefix: &str) -> Option<String> {
    fn in_value(v: &Value, at: &str) -> Option<String> {
        match v {
            Value::Float(x) if x.is_nan() => Some(at.to_string()),
            Value::Table(t) => nan_in(t, at),
            Value::Array(a) => a
                .iter()
                .enumerate()
                .find_map(|(i, e)| in_value(e, &format!("{at}[{i}]"))),
            _ => None,
        }
    }
    t.iter().find_map(|(k, v)| in_value(v, &join(prefix, k)))
}

fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic".into())
}

/// Loads the case as `formation run` does (load, notes, run), flying it when accepted.
fn run_case(c: &ScenarioCase) -> Outcome {
    let loaded = catch_unwind(AssertUnwindSafe(|| load_scenario(&c.file, &c.sets)));
    let cfg = match loaded {
        Err(p) => return Outcome::Fail(format!("panic while loading: {}", panic_text(&*p))),
        Ok(Err(e)) => {
            let msg = e.to_string();
            return if msg.trim().is_empty() || e.diagnostics().is_empty() {
                Outcome::Fail(format!("refused without a diagnostic: {msg:?}"))
            } else {
                Outcome::Refused
            };
        }
        Ok(Ok((cfg, resolved))) => {
            if let Some(k) = nan_in(&resolved, "") {
                return Outcome::Fail(format!("NaN accepted at `{k}`"));
            }
            cfg
        }
    };
    if let Err(p) = catch_unwind(AssertUnwindSafe(|| engine::sim::advisories(&cfg))) {
        return Outcome::Fail(format!("panic in the notes: {}", panic_text(&*p)));
    }
    let opts = RunOptions {
        config_toml: experiments::scenario::resolved_toml(&cfg),
        run_id: experiments::runid::run_id(&cfg, 0),
        ..Default::default()
    };
    let rec = run_scenario(&cfg, 0, &opts);
    let Some(row) = rec.run else {
        return Outcome::Fail("no runs row".into());
    };
    match row.status {
        RunStatus::Ok => Outcome::Ok,
        RunStatus::Diverged => Outcome::Diverged(row.error.unwrap_or_default()),
        RunStatus::Panicked => Outcome::Fail(format!(
            "the run panicked: {}",
            row.error.unwrap_or_default()
        )),
    }
}

/// A sweep case: the sweep file's own keys mutated (the file written beside the test's temp
/// directory, its scenario path made absolute), then loaded as `formation sweep` / `check` load
/// it; an accepted plan's first run is flown as the scenario case of its first cell.
fn sweep_case(rng: &mut ChaCha8Rng, file: &Path, t: &toml::Table, id: usize) -> (PathBuf, String) {
    let mut t = t.clone();
    let dir = file.parent().expect("a sweep has a directory");
    if let Some(Value::String(s)) = t.get("scenario") {
        let abs = dir.join(s);
        t.insert("scenario".into(), Value::String(abs.display().to_string()));
    }
    let top = [
        "name",
        "description",
        "scenario",
        "seeds",
        "mode",
        "axes",
        "set",
        "trace",
    ];
    let n = if rng.random_bool(0.75) { 1 } else { 2 };
    for _ in 0..n {
        match rng.random_range(0..4) {
            // An axis or a fixed key: its values mutated, or its key made unknown.
            0 | 1 => {
                let sec = if rng.random_bool(0.6) { "axes" } else { "set" };
                let Some(Value::Table(s)) = t.get(sec).cloned() else {
                    continue;
                };
                let keys: Vec<String> = s.keys().cloned().collect();
                let mut s = s;
                if keys.is_empty() || rng.random_range(0..8) == 0 {
                    s.insert(
                        "zz.unknown_key".into(),
                        Value::Array(vec![Value::Integer(1)]),
                    );
                } else {
                    let k = &keys[rng.random_range(0..keys.len())];
                    let v = s.get(k).cloned();
                    let nv = match (&v, rng.random_range(0..6)) {
                        // An axis's element, or the whole axis.
                        (Some(Value::Array(a)), 0..=2) if !a.is_empty() => {
                            let mut a = a.clone();
                            let i = rng.random_range(0..a.len());
                            a[i] = within_caps(k, mutate(rng, Some(&a[i].clone()), &[]));
                            Value::Array(a)
                        }
                        _ => within_caps(k, mutate(rng, v.as_ref(), &[])),
                    };
                    s.insert(k.clone(), nv);
                }
                t.insert(sec.into(), Value::Table(s));
            }
            2 => {
                let k = top[rng.random_range(0..top.len())];
                let nv = mutate(rng, t.get(k), &[]);
                t.insert(k.into(), nv);
            }
            _ => {
                t.insert("zz_unknown_key".into(), Value::Integer(1));
            }
        }
    }
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("fuzz")
        .join(format!("sweep-{id}.toml"));
    std::fs::create_dir_all(out.parent().expect("a parent")).expect("the temp directory");
    let text = toml::to_string(&t).expect("a sweep table serialises");
    std::fs::write(&out, &text).expect("the mutated sweep is written");
    (out, text)
}

/// Loads a mutated sweep file; an accepted plan's first cell is flown as a scenario case.
fn run_sweep_case(path: &Path) -> (Outcome, Option<ScenarioCase>) {
    let loaded = catch_unwind(AssertUnwindSafe(|| SweepPlan::load(path, &[])));
    let plan = match loaded {
        Err(p) => {
            return (
                Outcome::Fail(format!("panic while planning: {}", panic_text(&*p))),
                None,
            );
        }
        Ok(Err(e)) => {
            let msg = e.to_string();
            let o = if msg.trim().is_empty() {
                Outcome::Fail("refused without a diagnostic".into())
            } else {
                Outcome::Refused
            };
            return (o, None);
        }
        Ok(Ok(p)) => p,
    };
    for c in &plan.cells {
        if let Some(k) = nan_in(&resolved_table(&c.cfg), "") {
            return (Outcome::Fail(format!("NaN accepted at `{k}`")), None);
        }
    }
    // The first cell as `formation run` would fly it: the [set] keys, then the axes' values.
    let cell = &plan.cells[plan.runs[0].cell];
    let resolved = resolved_table(&cell.cfg);
    let mut sets: Vec<String> = plan
        .set
        .iter()
        .map(|(k, _)| k.clone())
        .chain(plan.axes.iter().map(|a| a.key.clone()))
        .filter_map(|k| lookup(&resolved, &k).map(|v| set_arg(&k, v)))
        .collect();
    sets.push(format!("sim.duration_s={CAP_S}"));
    if cell.cfg.characterization.is_some() {
        sets.push(format!("characterization.dwell_s={DWELL_CAP_S}"));
    }
    let case = ScenarioCase {
        file: plan.scenario_file.clone(),
        sets,
    };
    (run_case(&case), Some(case))
}

/// Runs `cases` cases from `seed` (one in eight a sweep file) and fails listing each violation
/// with its replay command; returns the outcome counts.
fn fuzz(seed: u64, cases: usize) -> BTreeMap<String, usize> {
    let seed = std::env::var("FORMATION_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(seed);
    let cases = std::env::var("FORMATION_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(cases);
    let targets = targets();
    let sweeps = sweeps();
    let results: Vec<(String, Outcome, String)> = (0..cases)
        .into_par_iter()
        .map(|i| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(i as u64);
            if rng.random_range(0..8) == 0 {
                let (file, table) = &sweeps[rng.random_range(0..sweeps.len())];
                let (path, text) = sweep_case(&mut rng, file, table, i);
                let (o, run) = run_sweep_case(&path);
                let replay = match run {
                    Some(c) => format!(
                        "formation check {} (the mutated {}, below), then its first run: {}\n{text}",
                        path.display(),
                        shown(file),
                        c.replay()
                    ),
                    None => format!(
                        "formation check {} (the mutated {}):\n{text}",
                        path.display(),
                        shown(file)
                    ),
                };
                ("sweep".to_string(), o, replay)
            } else {
                let t = &targets[rng.random_range(0..targets.len())];
                let c = scenario_case(&mut rng, t);
                ("scenario".to_string(), run_case(&c), c.replay())
            }
        })
        .collect();
    let mut counts = BTreeMap::new();
    let mut diverged = BTreeMap::new();
    let mut failures = Vec::new();
    for (kind, o, replay) in &results {
        let name = match o {
            Outcome::Refused => "refused (exit 2)",
            Outcome::Ok => "ran ok (exit 0)",
            Outcome::Diverged(_) => "diverged (exit 1)",
            Outcome::Fail(_) => "VIOLATION",
        };
        *counts.entry(format!("{kind}: {name}")).or_insert(0) += 1;
        match o {
            Outcome::Fail(why) => failures.push(format!("{why}\n  replay: {replay}")),
            Outcome::Diverged(e) => {
                diverged.insert(replay.clone(), e.clone());
            }
            _ => {}
        }
    }
    println!("fuzz: seed {seed}, {cases} cases");
    for (k, n) in &counts {
        println!("  {k:<32} {n:>6}");
    }
    for (replay, e) in &diverged {
        println!("  diverged: {replay}\n    {e}");
    }
    assert!(
        failures.is_empty(),
        "{} of {cases} fuzz cases broke the contract:\n{}",
        failures.len(),
        failures.join("\n")
    );
    counts
}

/// A few hundred cases in CI.
#[test]
fn fuzz_ci() {
    let counts = fuzz(24, CI_CASES);
    // The mutations reach both sides of the contract (not everything refused, not everything run).
    let refused: usize = counts
        .iter()
        .filter(|(k, _)| k.contains("refused"))
        .map(|(_, n)| n)
        .sum();
    assert!(refused > 0 && refused < CI_CASES, "{counts:?}");
}

/// 10⁴ cases: `cargo test --release -p formation-tests -- --ignored fuzz_full --nocapture`.
#[test]
#[ignore = "10⁴ cases, minutes"]
fn fuzz_full() {
    fuzz(2024, FULL_CASES);
}
