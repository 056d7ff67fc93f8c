//! The scalability study (beyond the thesis: §7.2.4 stops at 6 UAVs): Scenario 1 flown by
//! formations of 6 to 500 UAVs in both steering modes, on the ideal sensor and on IR, read from
//! the `scalability_*` datasets (`formation scalability`, docs/CONTRACT.md).
//!
//! Per (sensor, steering mode, N): M1 mean ± std (the instantaneous M1 pooled over time and
//! runs, as Fig 7.20a,b), M2 with its Wilson 95 % interval, how many runs broke and when
//! (`time_to_break_s`, from ground truth), contacts, the delivered measurement rate per observed
//! neighbour and, on IR, the channel's counters (slot collisions, designed neighbours unheard,
//! report rate per designed neighbour, when the slot protocol settled). Then the verdicts, with
//! the thesis comparison's rules ([`crate::stats`]): a paired t over seeds for orderings, the
//! Wilson interval for proportions. The claims:
//!
//! - "VS below LF at N" (per sensor): per-seed d = M1_LF − M1_VS of the runs' time-mean M1,
//!   holds when the 95 % interval of the mean d lies above zero.
//! - "ideal (or IR) holds the formation at N" (per sensor and mode): every run ok and the script flown (a
//!   commanded motion was measured), M2 consistent with 0 (the Wilson interval of k/n contains
//!   0, i.e. k = 0; its upper end says how small M2 is shown to be), and the runs' time-mean M1
//!   below 0.5 m (the 95 % interval of 0.5 − M1 above zero).
//! - "IR costs accuracy at N" (per mode): d = M1_IR − M1_ideal, paired on seeds.
//!
//! "Up to N = …" is the largest N of the sweep for which the claim holds at that N and at every
//! smaller one.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use arrow_array::{BooleanArray, Float64Array, Int64Array, StringArray, UInt64Array};

pub mod report;

use crate::AnalysisError;
use crate::aggregate::{M2Counts, mean_std, pool};
use crate::load::{col, nullable, opt, read_columns, table_files};
use crate::report::Section;
use crate::schema::{Column, Table as DataTable, runs as rc};
use crate::stats::{PAIRED_T, Paired, Proportion, Resolution};
use crate::tables::{Align, Table};

/// The M1 threshold of "holds the formation" \[m\] [chosen: the bound the study's brief sets
/// for the 50- and 100-UAV formations, a third of the 1.7 m spacing].
pub const HOLD_M1_M: f64 = 0.5;

/// One `runs` row, reduced to what the study reads.
#[derive(Clone, Debug, PartialEq)]
pub struct ScaleRun {
    /// `ideal`, `ir` or `camera`.
    pub sensor: String,
    /// `leader_follower` or `virtual_structure`.
    pub steering: String,
    /// Formation size.
    pub n_uav: i64,
    /// Replicate seed.
    pub seed: u64,
    /// `ok`, `diverged` or `panicked`.
    pub status: String,
    /// Time mean of the instantaneous M1 \[m\].
    pub m1_mean_m: f64,
    /// Its std over the run \[m\].
    pub m1_std_m: f64,
    /// Samples behind them.
    pub m1_samples: i64,
    /// Broke and did not recover.
    pub m2_fail: bool,
    /// Broke at some point.
    pub broke: bool,
    /// Time of the first break \[s\].
    pub time_to_break_s: Option<f64>,
    /// Contacts.
    pub collisions: i64,
    /// Delivered relative-measurement rate per observed neighbour \[Hz\].
    pub rate_hz: f64,
    /// IR: (receiver, report, super-slot) collisions.
    pub ir_slot_collisions: i64,
    /// IR: reports in which a designed neighbour in range went unheard.
    pub ir_unheard: i64,
    /// IR: markers received under another's identity.
    pub ir_code_clashes: i64,
    /// IR: reports heard per designed neighbour in range per second \[Hz\].
    pub ir_report_rate_hz: Option<f64>,
    /// IR: time of the last slot or code change \[s\].
    pub ir_settled_s: Option<f64>,
    /// Achieved / commanded formation speed; `None` when no motion was commanded (the script
    /// never started).
    pub follow_speed_ratio: Option<f64>,
    /// Simulated seconds.
    pub sim_time_s: f64,
    /// Wall-clock seconds.
    pub wall_time_s: f64,
}

const COLUMNS: &[&Column] = &[
    &rc::SENSOR,
    &rc::STEERING,
    &rc::N_UAV,
    &rc::SEED,
    &rc::STATUS,
    &rc::M1_MEAN_M,
    &rc::M1_STD_M,
    &rc::M1_SAMPLES,
    &rc::M2_FAIL,
    &rc::BROKE,
    &rc::TIME_TO_BREAK_S,
    &rc::COLLISIONS,
    &rc::RATE_HZ,
    &rc::IR_SLOT_COLLISIONS,
    &rc::IR_UNHEARD,
    &rc::IR_CODE_CLASHES,
    &rc::IR_REPORT_RATE_HZ,
    &rc::IR_SETTLED_S,
    &rc::FOLLOW_SPEED_RATIO,
    &rc::SIM_TIME_S,
    &rc::WALL_TIME_S,
];

/// The study's rows of the dataset in `dir` (every `runs` file).
pub fn load(dir: &Path) -> Result<Vec<ScaleRun>, AnalysisError> {
    let files = table_files(dir, DataTable::Runs)?;
    if files.is_empty() {
        return Err(AnalysisError::NotADataset(dir.to_owned()));
    }
    let mut out = Vec::new();
    for f in &files {
        for b in read_columns(f, COLUMNS)? {
            let sensor = col::<StringArray>(&b, &rc::SENSOR, f)?;
            let steering = col::<StringArray>(&b, &rc::STEERING, f)?;
            let n = col::<Int64Array>(&b, &rc::N_UAV, f)?;
            let seed = col::<UInt64Array>(&b, &rc::SEED, f)?;
            let status = col::<StringArray>(&b, &rc::STATUS, f)?;
            let m1 = col::<Float64Array>(&b, &rc::M1_MEAN_M, f)?;
            let m1s = col::<Float64Array>(&b, &rc::M1_STD_M, f)?;
            let m1n = col::<Int64Array>(&b, &rc::M1_SAMPLES, f)?;
            let m2 = col::<BooleanArray>(&b, &rc::M2_FAIL, f)?;
            let broke = col::<BooleanArray>(&b, &rc::BROKE, f)?;
            let ttb = col::<Float64Array>(&b, &rc::TIME_TO_BREAK_S, f)?;
            let coll = col::<Int64Array>(&b, &rc::COLLISIONS, f)?;
            let rate = col::<Float64Array>(&b, &rc::RATE_HZ, f)?;
            let sim = col::<Float64Array>(&b, &rc::SIM_TIME_S, f)?;
            let wall = col::<Float64Array>(&b, &rc::WALL_TIME_S, f)?;
            let follow = col::<Float64Array>(&b, &rc::FOLLOW_SPEED_RATIO, f)?;
            // The channel's counters: absent in a dataset written before them (read as none).
            let slot = opt::<Int64Array>(&b, &rc::IR_SLOT_COLLISIONS);
            let unheard = opt::<Int64Array>(&b, &rc::IR_UNHEARD);
            let clash = opt::<Int64Array>(&b, &rc::IR_CODE_CLASHES);
            let irate = opt::<Float64Array>(&b, &rc::IR_REPORT_RATE_HZ);
            let settled = opt::<Float64Array>(&b, &rc::IR_SETTLED_S);
            let int = |a: Option<&Int64Array>, i: usize| a.map_or(0, |a| a.value(i));
            let flt = |a: Option<&Float64Array>, i: usize| a.and_then(|a| nullable(a, i));
            for i in 0..b.num_rows() {
                out.push(ScaleRun {
                    sensor: sensor.value(i).to_string(),
                    steering: steering.value(i).to_string(),
                    n_uav: n.value(i),
                    seed: seed.value(i),
                    status: status.value(i).to_string(),
                    m1_mean_m: m1.value(i),
                    m1_std_m: m1s.value(i),
                    m1_samples: m1n.value(i),
                    m2_fail: m2.value(i),
                    broke: broke.value(i),
                    time_to_break_s: nullable(ttb, i),
                    collisions: coll.value(i),
                    rate_hz: rate.value(i),
                    ir_slot_collisions: int(slot, i),
                    ir_unheard: int(unheard, i),
                    ir_code_clashes: int(clash, i),
                    ir_report_rate_hz: flt(irate, i),
                    ir_settled_s: flt(settled, i),
                    follow_speed_ratio: nullable(follow, i),
                    sim_time_s: sim.value(i),
                    wall_time_s: wall.value(i),
                });
            }
        }
    }
    Ok(out)
}

/// (sensor, steering, N) → its runs.
pub type Cells<'a> = BTreeMap<(String, String, i64), Vec<&'a ScaleRun>>;

/// The runs grouped by (sensor, steering mode, N).
pub fn cells(runs: &[ScaleRun]) -> Cells<'_> {
    let mut c: Cells = BTreeMap::new();
    for r in runs {
        c.entry((r.sensor.clone(), r.steering.clone(), r.n_uav))
            .or_default()
            .push(r);
    }
    c
}

/// The per-cell summary behind the table and the plots.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellSummary {
    /// Runs (any status).
    pub runs: usize,
    /// Pooled M1 mean and std over the ok runs \[m\].
    pub m1: (f64, f64),
    /// M2 counts.
    pub m2: M2Counts,
    /// M2 failures of `runs`, with the Wilson interval.
    pub m2_prop: Proportion,
    /// Ok runs that broke at some point.
    pub broke: usize,
    /// Median time of the first break over those \[s\] (NaN when none broke).
    pub t_break_median_s: f64,
    /// Earliest first break \[s\].
    pub t_break_min_s: f64,
    /// Ok runs in which the script started (a commanded motion was measured).
    pub script_flown: usize,
    /// Contacts, mean per run.
    pub collisions_mean: f64,
    /// Runs with at least one contact.
    pub runs_with_contact: usize,
    /// Delivered rate per observed neighbour, mean over runs \[Hz\].
    pub rate_hz: f64,
    /// IR report rate per designed neighbour in range, mean over runs \[Hz\] (NaN without IR).
    pub ir_rate_hz: f64,
    /// IR slot collisions, mean per run.
    pub ir_slot_collisions: f64,
    /// IR designed neighbours unheard (reports), mean per run.
    pub ir_unheard: f64,
    /// IR code clashes, mean per run.
    pub ir_code_clashes: f64,
    /// Latest `ir_settled_s` over the runs \[s\] (NaN when none changed).
    pub ir_settled_max_s: f64,
    /// Wall seconds per simulated vehicle-second, mean over runs \[µs\].
    pub us_per_vehicle_s: f64,
    /// Simulated / wall time, mean over runs.
    pub real_time: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

fn mean_of(v: impl IntoIterator<Item = f64>) -> f64 {
    let v: Vec<f64> = v.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        f64::NAN
    } else {
        mean_std(&v).0
    }
}

/// Summarises one cell's runs.
pub fn summarise(runs: &[&ScaleRun]) -> CellSummary {
    let ok: Vec<&&ScaleRun> = runs.iter().filter(|r| r.status == "ok").collect();
    let parts: Vec<(i64, f64, f64)> = ok
        .iter()
        .map(|r| (r.m1_samples, r.m1_mean_m, r.m1_std_m))
        .collect();
    let (m, s, _) = pool(&parts);
    let m2 = M2Counts::of_status(runs.iter().map(|r| (r.status.as_str(), r.m2_fail)));
    let breaks: Vec<f64> = ok.iter().filter_map(|r| r.time_to_break_s).collect();
    let f = |g: fn(&ScaleRun) -> f64| mean_of(runs.iter().map(|r| g(r)));
    CellSummary {
        runs: runs.len(),
        m1: (m, s),
        m2,
        m2_prop: Proportion::new(m2.failures(), m2.runs),
        broke: ok.iter().filter(|r| r.broke).count(),
        t_break_median_s: median(breaks.clone()),
        t_break_min_s: breaks.iter().copied().fold(f64::NAN, f64::min),
        script_flown: ok.iter().filter(|r| r.follow_speed_ratio.is_some()).count(),
        collisions_mean: f(|r| r.collisions as f64),
        runs_with_contact: runs.iter().filter(|r| r.collisions > 0).count(),
        rate_hz: f(|r| r.rate_hz),
        ir_rate_hz: f(|r| r.ir_report_rate_hz.unwrap_or(f64::NAN)),
        ir_slot_collisions: f(|r| r.ir_slot_collisions as f64),
        ir_unheard: f(|r| r.ir_unheard as f64),
        ir_code_clashes: f(|r| r.ir_code_clashes as f64),
        ir_settled_max_s: runs
            .iter()
            .filter_map(|r| r.ir_settled_s)
            .fold(f64::NAN, f64::max),
        us_per_vehicle_s: f(|r| 1e6 * r.wall_time_s / (r.sim_time_s * r.n_uav as f64)),
        real_time: f(|r| r.sim_time_s / r.wall_time_s),
    }
}

fn num(x: f64, d: usize) -> String {
    if x.is_finite() {
        format!("{x:.d$}")
    } else {
        "-".into()
    }
}

fn mode_short(m: &str) -> &str {
    match m {
        "leader_follower" => "LF",
        "virtual_structure" => "VS",
        other => other,
    }
}

fn table(headers: &[&str], left: usize) -> Table {
    Table {
        headers: headers.iter().map(|h| h.to_string()).collect(),
        align: (0..headers.len())
            .map(|i| if i < left { Align::Left } else { Align::Right })
            .collect(),
        ..Default::default()
    }
}

/// Every run of the study's datasets in `dirs`.
pub fn load_all(dirs: &[PathBuf]) -> Result<Vec<ScaleRun>, AnalysisError> {
    let mut runs = Vec::new();
    for d in dirs {
        runs.extend(load(d)?);
    }
    Ok(runs)
}

/// The study's report sections: the results per cell, the IR channel, the cost, the verdicts.
pub fn sections(runs: &[ScaleRun]) -> Vec<Section> {
    let c = cells(runs);
    let sums: BTreeMap<_, _> = c.iter().map(|(k, v)| (k.clone(), summarise(v))).collect();
    vec![
        results_section(&sums),
        channel_section(&sums),
        cost_section(&sums),
        verdict_section(&c),
    ]
}

type Sums = BTreeMap<(String, String, i64), CellSummary>;

fn results_section(sums: &Sums) -> Section {
    let mut t = table(
        &[
            "sensor",
            "mode",
            "N",
            "runs",
            "M1 mean ± std [m]",
            "M2 [%] (95 % Wilson)",
            "M2 failures",
            "broke",
            "time to break, median (first) [s]",
            "script flown",
            "contacts / run",
            "runs with contact",
        ],
        2,
    );
    for ((sensor, mode, n), s) in sums {
        t.rows.push(vec![
            sensor.clone(),
            mode_short(mode).into(),
            n.to_string(),
            s.runs.to_string(),
            format!("{} ± {}", num(s.m1.0, 3), num(s.m1.1, 3)),
            format!(
                "{} [{}, {}]",
                num(100.0 * s.m2_prop.k as f64 / s.m2_prop.n.max(1) as f64, 1),
                num(100.0 * s.m2_prop.ci.0, 1),
                num(100.0 * s.m2_prop.ci.1, 1)
            ),
            s.m2.describe(),
            s.broke.to_string(),
            if s.broke > 0 {
                format!(
                    "{} ({})",
                    num(s.t_break_median_s, 1),
                    num(s.t_break_min_s, 1)
                )
            } else {
                "-".into()
            },
            s.script_flown.to_string(),
            num(s.collisions_mean, 2),
            s.runs_with_contact.to_string(),
        ]);
        let full = |x: f64| format!("{x}");
        t.csv_rows.push(vec![
            sensor.clone(),
            mode.clone(),
            n.to_string(),
            s.runs.to_string(),
            full(s.m1.0),
            full(s.m1.1),
            full(100.0 * s.m2_prop.k as f64 / s.m2_prop.n.max(1) as f64),
            full(100.0 * s.m2_prop.ci.0),
            full(100.0 * s.m2_prop.ci.1),
            s.m2.failures().to_string(),
            s.broke.to_string(),
            full(s.t_break_median_s),
            full(s.t_break_min_s),
            s.script_flown.to_string(),
            full(s.collisions_mean),
            s.runs_with_contact.to_string(),
        ]);
    }
    t.csv_headers = [
        "sensor",
        "steering",
        "n_uav",
        "runs",
        "m1_mean_m",
        "m1_std_m",
        "m2_pct",
        "m2_ci_lo_pct",
        "m2_ci_hi_pct",
        "m2_failures",
        "broke",
        "time_to_break_median_s",
        "time_to_break_first_s",
        "script_flown",
        "collisions_per_run",
        "runs_with_contact",
    ]
    .map(String::from)
    .to_vec();
    Section {
        title: "Scalability: M1, M2 and time to break vs N (Scenario 1, full script)".into(),
        slug: "scalability_results".into(),
        table: t,
        notes: vec![
            "M1: the instantaneous M1 pooled over time and the ok runs (as Fig 7.20a,b); M2: \
             failures of integrity (broke and did not recover, diverged or panicked) over every \
             run, with the Wilson 95 % interval; broke: ok runs that broke at some point (MODEL \
             §9), the time of the first break from ground truth (`time_to_break_s`); script \
             flown: ok runs in which a commanded formation motion was measured \
             (`follow_speed_ratio` not null)."
                .into(),
        ],
    }
}

fn channel_section(sums: &Sums) -> Section {
    let mut t = table(
        &[
            "sensor",
            "mode",
            "N",
            "delivered rate per observed neighbour [Hz]",
            "IR report rate per designed neighbour [Hz]",
            "IR slot collisions / run",
            "IR designed neighbours unheard / run",
            "IR code clashes / run",
            "IR protocol settled by [s]",
        ],
        2,
    );
    for ((sensor, mode, n), s) in sums.iter().filter(|(k, _)| k.0 == "ir") {
        t.rows.push(vec![
            sensor.clone(),
            mode_short(mode).into(),
            n.to_string(),
            num(s.rate_hz, 1),
            num(s.ir_rate_hz, 1),
            num(s.ir_slot_collisions, 1),
            num(s.ir_unheard, 1),
            num(s.ir_code_clashes, 2),
            num(s.ir_settled_max_s, 1),
        ]);
    }
    Section {
        title: "Scalability: the IR channel vs N".into(),
        slug: "scalability_ir_channel".into(),
        table: t,
        notes: vec![
            "Means over the runs of each cell; settled: the latest over the runs of the last \
             super-slot or code change (`ir_settled_s`), '-' when the a-priori assignment held \
             throughout. The thesis's a-priori TDMA gives 83 Hz to every marker up to 7 UAVs \
             (Eq 5.19)."
                .into(),
        ],
    }
}

fn cost_section(sums: &Sums) -> Section {
    let mut t = table(
        &[
            "sensor",
            "mode",
            "N",
            "wall per vehicle-second [µs]",
            "real time factor",
        ],
        2,
    );
    for ((sensor, mode, n), s) in sums {
        t.rows.push(vec![
            sensor.clone(),
            mode_short(mode).into(),
            n.to_string(),
            num(s.us_per_vehicle_s, 0),
            num(s.real_time, 1),
        ]);
    }
    Section {
        title: "Scalability: cost per vehicle vs N".into(),
        slug: "scalability_cost".into(),
        table: t,
        notes: vec![
            "Wall-clock time of each run (its `wall_time_s`), so these depend on the machine's \
             load while the sweep ran; the metrics do not."
                .into(),
        ],
    }
}

/// Per-seed values of one metric in one cell.
fn by_seed(runs: &[&ScaleRun], f: fn(&ScaleRun) -> f64) -> BTreeMap<u64, f64> {
    runs.iter()
        .filter(|r| r.status == "ok")
        .map(|r| (r.seed, f(r)))
        .collect()
}

fn word(r: Resolution) -> &'static str {
    match r {
        Resolution::Holds => "holds",
        Resolution::Reversed => "reversed",
        Resolution::Unresolved => "unresolved",
    }
}

/// The largest N of `per_n` (ascending) up to which every resolution holds; `None` if the
/// first does not.
pub fn holds_up_to(per_n: &[(i64, Resolution)]) -> Option<i64> {
    let mut best = None;
    for &(n, r) in per_n {
        if r != Resolution::Holds {
            break;
        }
        best = Some(n);
    }
    best
}

/// Whether the cell's formation holds: every run ok with its script flown, M2 consistent with
/// 0 (Wilson), and the runs' time-mean M1 below [`HOLD_M1_M`] (paired t on 0.5 − M1).
pub fn formation_holds(runs: &[&ScaleRun]) -> (Resolution, String) {
    let s = summarise(runs);
    let margin: Vec<f64> = runs
        .iter()
        .filter(|r| r.status == "ok")
        .map(|r| HOLD_M1_M - r.m1_mean_m)
        .collect();
    let p = Paired::of_differences(&margin);
    let m2 = s.m2_prop.judge(0.0);
    let flown = if s.script_flown == s.runs {
        Resolution::Holds
    } else {
        Resolution::Reversed
    };
    let r = Resolution::all([m2, p.resolution(), flown]);
    (
        r,
        format!(
            "M2 {} (≤ {:.1} %); 0.5 m − M1 {}; script flown {}/{}",
            s.m2.describe(),
            100.0 * s.m2_prop.ci.1,
            p.describe(3, " m"),
            s.script_flown,
            s.runs
        ),
    )
}

fn verdict_section(c: &Cells) -> Section {
    let mut t = table(&["claim", "N", "test", "result", "verdict"], 2);
    let mut notes = Vec::new();
    let sensors: Vec<String> = {
        let mut v: Vec<String> = c.keys().map(|k| k.0.clone()).collect();
        v.dedup();
        v
    };
    let modes = ["leader_follower", "virtual_structure"];
    let ns = |sensor: &str, mode: &str| -> Vec<i64> {
        c.keys()
            .filter(|k| k.0 == sensor && k.1 == mode)
            .map(|k| k.2)
            .collect()
    };
    let get = |s: &str, m: &str, n: i64| c.get(&(s.to_string(), m.to_string(), n));
    for sensor in &sensors {
        // VS below LF, paired on seeds.
        let mut per_n = Vec::new();
        for n in ns(sensor, modes[0]) {
            let (Some(lf), Some(vs)) = (get(sensor, modes[0], n), get(sensor, modes[1], n)) else {
                continue;
            };
            let p = Paired::of(&by_seed(lf, |r| r.m1_mean_m), &by_seed(vs, |r| r.m1_mean_m));
            per_n.push((n, p.resolution()));
            t.rows.push(vec![
                format!("{sensor}: VS below LF (M1)"),
                n.to_string(),
                format!("{PAIRED_T}, M1_LF − M1_VS"),
                p.describe(3, " m"),
                word(p.resolution()).into(),
            ]);
        }
        notes.push(up_to_note(&format!("{sensor}: VS stays below LF"), &per_n));
        for mode in modes {
            let mut per_n = Vec::new();
            for n in ns(sensor, mode) {
                let Some(runs) = get(sensor, mode, n) else {
                    continue;
                };
                let (r, desc) = formation_holds(runs);
                per_n.push((n, r));
                t.rows.push(vec![
                    format!("{sensor} {}: holds the formation", mode_short(mode)),
                    n.to_string(),
                    "Wilson (M2 = 0), paired t (M1 < 0.5 m), script flown".into(),
                    desc,
                    word(r).into(),
                ]);
            }
            notes.push(up_to_note(
                &format!("{sensor} {}: holds the formation", mode_short(mode)),
                &per_n,
            ));
        }
    }
    if sensors.iter().any(|s| s == "ir") && sensors.iter().any(|s| s == "ideal") {
        for mode in modes {
            for n in ns("ir", mode) {
                let (Some(ir), Some(id)) = (get("ir", mode, n), get("ideal", mode, n)) else {
                    continue;
                };
                let p = Paired::of(&by_seed(ir, |r| r.m1_mean_m), &by_seed(id, |r| r.m1_mean_m));
                t.rows.push(vec![
                    format!("{}: IR above ideal (M1)", mode_short(mode)),
                    n.to_string(),
                    format!("{PAIRED_T}, M1_IR − M1_ideal"),
                    p.describe(3, " m"),
                    word(p.resolution()).into(),
                ]);
            }
        }
    }
    notes.push(
        "Ordering claims: paired t over the seeds both cells ran (95 % interval of the mean \
         difference; holds when it excludes zero on the claim's side). Holding the formation: \
         every run ok and its script started, M2 consistent with 0 by its Wilson interval (no \
         failure; the interval's upper end is what n runs can show), and the runs' time-mean M1 \
         below 0.5 m by a t interval. 'Up to N' requires the claim at every smaller N of the \
         sweep too."
            .into(),
    );
    Section {
        title: "Scalability: verdicts".into(),
        slug: "scalability_verdicts".into(),
        table: t,
        notes,
    }
}

fn up_to_note(claim: &str, per_n: &[(i64, Resolution)]) -> String {
    let list = per_n
        .iter()
        .map(|(n, r)| format!("N = {n}: {}", word(*r)))
        .collect::<Vec<_>>()
        .join(", ");
    match holds_up_to(per_n) {
        Some(n) => format!("{claim} up to N = {n} ({list})."),
        None => format!("{claim}: not at the smallest N ({list})."),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(sensor: &str, mode: &str, n: i64, seed: u64, m1: f64, m2_fail: bool) -> ScaleRun {
        ScaleRun {
            sensor: sensor.into(),
            steering: mode.into(),
            n_uav: n,
            seed,
            status: "ok".into(),
            m1_mean_m: m1,
            m1_std_m: 0.01,
            m1_samples: 100,
            m2_fail,
            broke: m2_fail,
            time_to_break_s: m2_fail.then_some(40.0 + seed as f64),
            collisions: 0,
            rate_hz: 83.0,
            ir_slot_collisions: 0,
            ir_unheard: 0,
            ir_code_clashes: 0,
            ir_report_rate_hz: None,
            ir_settled_s: None,
            follow_speed_ratio: Some(0.9),
            sim_time_s: 120.0,
            wall_time_s: 1.0,
        }
    }

    #[test]
    fn up_to_stops_at_the_first_n_that_does_not_hold() {
        use Resolution::*;
        assert_eq!(
            holds_up_to(&[(6, Holds), (12, Holds), (25, Unresolved), (50, Holds)]),
            Some(12)
        );
        assert_eq!(holds_up_to(&[(6, Reversed), (12, Holds)]), None);
    }

    #[test]
    fn one_failure_or_a_large_m1_means_the_formation_does_not_hold() {
        let good: Vec<ScaleRun> = (0..5)
            .map(|s| {
                run(
                    "ir",
                    "virtual_structure",
                    50,
                    s,
                    0.2 + 0.01 * s as f64,
                    false,
                )
            })
            .collect();
        let refs: Vec<&ScaleRun> = good.iter().collect();
        assert_eq!(formation_holds(&refs).0, Resolution::Holds);
        let mut one_broke = good.clone();
        one_broke[2].m2_fail = true;
        let refs: Vec<&ScaleRun> = one_broke.iter().collect();
        assert_eq!(formation_holds(&refs).0, Resolution::Reversed);
        let wide: Vec<ScaleRun> = (0..5)
            .map(|s| {
                run(
                    "ir",
                    "virtual_structure",
                    50,
                    s,
                    0.6 + 0.01 * s as f64,
                    false,
                )
            })
            .collect();
        let refs: Vec<&ScaleRun> = wide.iter().collect();
        assert_eq!(formation_holds(&refs).0, Resolution::Reversed);
        let mut unflown = good.clone();
        unflown[0].follow_speed_ratio = None;
        let refs: Vec<&ScaleRun> = unflown.iter().collect();
        assert_eq!(formation_holds(&refs).0, Resolution::Reversed);
    }

    #[test]
    fn the_summary_counts_breaks_and_their_times() {
        let v: Vec<ScaleRun> = (0..4)
            .map(|s| run("ideal", "leader_follower", 12, s, 0.3, s % 2 == 1))
            .collect();
        let refs: Vec<&ScaleRun> = v.iter().collect();
        let s = summarise(&refs);
        assert_eq!((s.runs, s.broke, s.m2.failures()), (4, 2, 2));
        assert_eq!(s.t_break_median_s, 42.0);
        assert_eq!(s.t_break_min_s, 41.0);
        assert!((s.m1.0 - 0.3).abs() < 1e-12);
        assert!((s.us_per_vehicle_s - 1e6 / (120.0 * 12.0)).abs() < 1e-9);
    }

    #[test]
    fn vs_below_lf_is_resolved_from_paired_seeds() {
        let mut v = Vec::new();
        for s in 0..6 {
            v.push(run(
                "ideal",
                "leader_follower",
                25,
                s,
                0.4 + 0.02 * s as f64,
                false,
            ));
            v.push(run(
                "ideal",
                "virtual_structure",
                25,
                s,
                0.2 + 0.02 * s as f64,
                false,
            ));
        }
        let secs = sections(&v);
        let verdicts = &secs[3];
        let row = verdicts
            .table
            .rows
            .iter()
            .find(|r| r[0] == "ideal: VS below LF (M1)")
            .expect("a VS-vs-LF row");
        assert_eq!(row[4], "holds");
        assert!(
            verdicts
                .notes
                .iter()
                .any(|n| n.starts_with("ideal: VS stays below LF up to N = 25"))
        );
    }
}
