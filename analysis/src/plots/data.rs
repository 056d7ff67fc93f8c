//! What the plots read: the `runs` rows with their identity columns and resolved scenario
//! (`config_toml`, deserialised into the engine's `ScenarioConfig` so the desired formation
//! geometry, the obstacles — clutter included, placed from the run's seed — and the goals are
//! exactly the engine's), and one run's `series` arranged by time × UAV (the `segments` rows come
//! from [`crate::load`]). Columns that an older dataset lacks read as NaN.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::Path;

use arrow_array::{
    Array, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray, UInt64Array,
};
use engine::config::{CourseConfig, FormationConfig, SensorConfig};
use engine::control::formation::FormationSpec;
use engine::control::steering::external::Goal;
use engine::world::{Footprint, World};

use crate::AnalysisError;
use crate::load::table_files;
use crate::schema::{Column, Table, runs as rc, series as tc};

use crate::load::{col as req, read_columns};

/// A float64 column, or NaN when absent (or null).
fn f64_or_nan<'a>(b: &'a RecordBatch, c: &Column) -> impl Fn(usize) -> f64 + 'a {
    let c = b
        .column_by_name(c.name)
        .and_then(|c| c.as_any().downcast_ref::<Float64Array>());
    move |i| match c {
        Some(a) if !a.is_null(i) => a.value(i),
        _ => f64::NAN,
    }
}

/// One `runs` row with what the plots need.
#[derive(Clone, Debug)]
pub struct RunInfo {
    /// Stable id.
    pub run_id: String,
    /// Scenario name.
    pub scenario: String,
    /// Replicate seed.
    pub seed: u64,
    /// Formation size.
    pub n_uav: i64,
    /// ψ_b bias magnitude \[deg\].
    pub psi_b_deg: f64,
    /// `leader_follower` or `virtual_structure`.
    pub steering: String,
    /// Course name.
    pub course: String,
    /// `ok`, `diverged` or `panicked`.
    pub status: String,
    /// Time mean of the instantaneous M1 \[m\].
    pub m1_mean_m: f64,
    /// Its sample std \[m\].
    pub m1_std_m: f64,
    /// Samples behind them.
    pub m1_samples: i64,
    /// M1 maximum \[m\].
    pub m1_max_m: f64,
    /// Broke and did not recover.
    pub m2_fail: bool,
    /// The resolved scenario (TOML).
    pub config_toml: String,
}

/// Reads every `runs` row (first occurrence of each run id), in file order.
pub fn load_run_infos(dir: &Path) -> Result<Vec<RunInfo>, AnalysisError> {
    let files = table_files(dir, Table::Runs)?;
    if files.is_empty() {
        return Err(AnalysisError::NotADataset(dir.to_owned()));
    }
    let mut out = Vec::new();
    let mut seen = HashSet::new();
    for f in &files {
        for b in crate::load::read_batches(f)? {
            let id = req::<StringArray>(&b, &rc::RUN_ID, f)?;
            let scenario = req::<StringArray>(&b, &rc::SCENARIO, f)?;
            let seed = req::<UInt64Array>(&b, &rc::SEED, f)?;
            let n = req::<Int64Array>(&b, &rc::N_UAV, f)?;
            let psi = req::<Float64Array>(&b, &rc::PSI_B_DEG, f)?;
            let steering = req::<StringArray>(&b, &rc::STEERING, f)?;
            let course = req::<StringArray>(&b, &rc::COURSE, f)?;
            let status = req::<StringArray>(&b, &rc::STATUS, f)?;
            let mean = req::<Float64Array>(&b, &rc::M1_MEAN_M, f)?;
            let std = req::<Float64Array>(&b, &rc::M1_STD_M, f)?;
            let samples = req::<Int64Array>(&b, &rc::M1_SAMPLES, f)?;
            let max = req::<Float64Array>(&b, &rc::M1_MAX_M, f)?;
            let m2 = req::<BooleanArray>(&b, &rc::M2_FAIL, f)?;
            let cfg = req::<StringArray>(&b, &rc::CONFIG_TOML, f)?;
            for i in 0..b.num_rows() {
                if !seen.insert(id.value(i).to_string()) {
                    continue;
                }
                out.push(RunInfo {
                    run_id: id.value(i).to_string(),
                    scenario: scenario.value(i).to_string(),
                    seed: seed.value(i),
                    n_uav: n.value(i),
                    psi_b_deg: psi.value(i),
                    steering: steering.value(i).to_string(),
                    course: course.value(i).to_string(),
                    status: status.value(i).to_string(),
                    m1_mean_m: mean.value(i),
                    m1_std_m: std.value(i),
                    m1_samples: samples.value(i),
                    m1_max_m: max.value(i),
                    m2_fail: m2.value(i),
                    config_toml: cfg.value(i).to_string(),
                });
            }
        }
    }
    Ok(out)
}

/// The run ids that have rows in `DIR/series/`.
pub fn series_run_ids(dir: &Path) -> Result<HashSet<String>, AnalysisError> {
    let mut ids = HashSet::new();
    for f in table_files(dir, Table::Series)? {
        for b in read_columns(&f, &[&tc::RUN_ID])? {
            let c = req::<StringArray>(&b, &tc::RUN_ID, &f)?;
            for i in 0..b.num_rows() {
                if !ids.contains(c.value(i)) {
                    ids.insert(c.value(i).to_string());
                }
            }
        }
    }
    Ok(ids)
}

/// One UAV at one instant of a run's `series` (NaN where not recorded).
#[derive(Clone, Copy, Debug)]
pub struct Sample {
    /// True position \[m\].
    pub x: f64,
    /// True position \[m\].
    pub y: f64,
    /// True height \[m\].
    pub z: f64,
    /// True yaw \[deg\].
    pub yaw_deg: f64,
    /// Instantaneous M1 \[m\].
    pub m1: f64,
    /// Aperture of the largest-aperture pair \[deg\].
    pub aperture: f64,
    /// Its desired value \[deg\].
    pub aperture_des: f64,
    /// Bearing of the pair's first neighbour \[deg\].
    pub bearing_j: f64,
    /// Bearing of the pair's second neighbour \[deg\].
    pub bearing_k: f64,
    /// The UAV's estimate of the formation x axis, world angle \[deg\].
    pub est_fx: f64,
    /// External estimate of the centre \[m\].
    pub ext_cx: f64,
    /// External estimate of the centre \[m\].
    pub ext_cy: f64,
    /// External estimate of the heading \[deg\].
    pub ext_heading: f64,
    /// Tracked designed neighbours (NaN when not recorded).
    pub n_tracked: f64,
    /// The flight mode is `waiting` (the lost-leader trigger's hover, §6.1.1).
    pub waiting: bool,
}

impl Sample {
    const NAN: Sample = Sample {
        x: f64::NAN,
        y: f64::NAN,
        z: f64::NAN,
        yaw_deg: f64::NAN,
        m1: f64::NAN,
        aperture: f64::NAN,
        aperture_des: f64::NAN,
        bearing_j: f64::NAN,
        bearing_k: f64::NAN,
        est_fx: f64::NAN,
        ext_cx: f64::NAN,
        ext_cy: f64::NAN,
        ext_heading: f64::NAN,
        n_tracked: f64::NAN,
        waiting: false,
    };
}

/// One run's series: `samples[uav][k]` at `t[k]`.
#[derive(Clone, Debug)]
pub struct Series {
    /// Sample times \[s\], increasing.
    pub t: Vec<f64>,
    /// Per UAV, per time.
    pub samples: Vec<Vec<Sample>>,
}

/// The `series` columns the plots read: the keys, then the values of a [`Sample`] in field order.
const SERIES_COLUMNS: &[&Column] = &[
    &tc::RUN_ID,
    &tc::T_S,
    &tc::UAV,
    &tc::X_M,
    &tc::Y_M,
    &tc::Z_M,
    &tc::YAW_DEG,
    &tc::M1_M,
    &tc::APERTURE_DEG,
    &tc::APERTURE_DES_DEG,
    &tc::BEARING_J_DEG,
    &tc::BEARING_K_DEG,
    &tc::EST_FX_DEG,
    &tc::EXT_CX_M,
    &tc::EXT_CY_M,
    &tc::EXT_HEADING_DEG,
    &tc::N_TRACKED,
    &tc::MODE,
];

/// Loads the series of the given runs (one pass over `DIR/series/`).
pub fn load_series(dir: &Path, run_ids: &[&str]) -> Result<HashMap<String, Series>, AnalysisError> {
    // run → (time key → (t, uav → sample))
    type Rows = BTreeMap<i64, (f64, BTreeMap<i64, Sample>)>;
    let mut acc: HashMap<&str, Rows> = run_ids.iter().map(|&r| (r, Rows::new())).collect();
    for f in table_files(dir, Table::Series)? {
        for b in read_columns(&f, SERIES_COLUMNS)? {
            let id = req::<StringArray>(&b, &tc::RUN_ID, &f)?;
            let t = req::<Float64Array>(&b, &tc::T_S, &f)?;
            let uav = req::<Int64Array>(&b, &tc::UAV, &f)?;
            let n_tracked = b
                .column_by_name(tc::N_TRACKED.name)
                .and_then(|c| c.as_any().downcast_ref::<Int64Array>());
            let mode = b
                .column_by_name(tc::MODE.name)
                .and_then(|c| c.as_any().downcast_ref::<StringArray>());
            let cols: Vec<_> = SERIES_COLUMNS[3..SERIES_COLUMNS.len() - 2]
                .iter()
                .map(|c| f64_or_nan(&b, c))
                .collect();
            for i in 0..b.num_rows() {
                let Some(rows) = acc.get_mut(id.value(i)) else {
                    continue;
                };
                let v: Vec<f64> = cols.iter().map(|c| c(i)).collect();
                let s = Sample {
                    x: v[0],
                    y: v[1],
                    z: v[2],
                    yaw_deg: v[3],
                    m1: v[4],
                    aperture: v[5],
                    aperture_des: v[6],
                    bearing_j: v[7],
                    bearing_k: v[8],
                    est_fx: v[9],
                    ext_cx: v[10],
                    ext_cy: v[11],
                    ext_heading: v[12],
                    n_tracked: match n_tracked {
                        Some(a) if !a.is_null(i) => a.value(i) as f64,
                        _ => f64::NAN,
                    },
                    waiting: mode.is_some_and(|a| !a.is_null(i) && a.value(i) == "waiting"),
                };
                let ts = t.value(i);
                let key = (ts * 1e6).round() as i64;
                rows.entry(key)
                    .or_insert_with(|| (ts, BTreeMap::new()))
                    .1
                    .insert(uav.value(i), s);
            }
        }
    }
    let mut out = HashMap::new();
    for (id, rows) in acc {
        if rows.is_empty() {
            continue;
        }
        let n = rows
            .values()
            .flat_map(|(_, m)| m.keys().copied())
            .max()
            .map_or(0, |m| (m + 1).max(0) as usize);
        let mut samples = vec![Vec::with_capacity(rows.len()); n];
        let mut t = Vec::with_capacity(rows.len());
        for (_, (ts, m)) in rows {
            t.push(ts);
            for (u, s) in samples.iter_mut().enumerate() {
                s.push(m.get(&(u as i64)).copied().unwrap_or(Sample::NAN));
            }
        }
        out.insert(id.to_string(), Series { t, samples });
    }
    Ok(out)
}

/// What a run's resolved scenario says about the drawing.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The desired geometry and designed graph (the engine's own construction).
    pub spec: FormationSpec,
    /// Obstacle footprints, clutter placed from the run's seed as the engine does.
    pub footprints: Vec<Footprint>,
    /// Course segment polygons (name, vertices).
    pub segments: Vec<(String, Vec<[f64; 2]>)>,
    /// External-system goals (x, y, heading \[deg\]), virtual structure with Algorithm 2.
    pub goals: Vec<(f64, f64, f64)>,
    /// The relative sensor's horizontal FOV \[deg\], when limited.
    pub hfov_deg: Option<f64>,
}

/// The parts of a resolved scenario (`engine::config::ScenarioConfig`) that the plots draw,
/// read with the engine's own types. Only these are deserialised (the other tables are
/// skipped), which keeps this crate's compile time down and lets a newer engine's extra keys
/// elsewhere pass.
#[derive(Debug, Default, serde::Deserialize)]
#[serde(default)]
struct Drawn {
    formation: FormationConfig,
    course: CourseConfig,
    sensor: SensorConfig,
    steering: DrawnSteering,
}

#[derive(Debug, Default, serde::Deserialize)]
#[serde(default)]
struct DrawnSteering {
    goals: Vec<Goal>,
}

/// Deserialises a run's `config_toml` and derives its [`Scene`].
pub fn scene(run: &RunInfo) -> Result<Scene, AnalysisError> {
    let cfg: Drawn = toml::from_str(&run.config_toml).map_err(|e| AnalysisError::Config {
        run_id: run.run_id.clone(),
        message: e.to_string(),
    })?;
    let spec = FormationSpec::from_config(&cfg.formation);
    let world = World::for_course(&cfg.course, run.seed);
    let hfov_deg = match cfg.sensor.kind {
        engine::config::SensorKind::Ideal => cfg.sensor.ideal.hfov_deg,
        engine::config::SensorKind::Camera => Some(cfg.sensor.camera.resolved_hfov_deg()),
        engine::config::SensorKind::Ir => None,
    };
    Ok(Scene {
        spec,
        footprints: world.footprints(),
        // A generated course (`kind = "scenario2"`) lists its segments only once resolved.
        segments: cfg
            .course
            .resolved()
            .segments
            .iter()
            .map(|s| (s.name.clone(), s.polygon.clone()))
            .collect(),
        goals: cfg
            .steering
            .goals
            .iter()
            .map(|g| (g.x, g.y, g.heading_deg))
            .collect(),
        hfov_deg,
    })
}
