//! What `formation export` reads of one run: its `runs` row (seed, resolved scenario, length),
//! its `series` rows grouped by time, and its `tracks`, `events` and `segments` rows, from the
//! files the integrity survey trusts (offenders skipped, one copy of a duplicated run).

use crate::AnalysisError;
use crate::integrity::Survey;
use crate::load::read_columns;
use crate::schema::{
    Column, Table, events as ec, runs as rc, segments as sc, series as tc, tracks as kc,
};
use arrow_array::{
    Array, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray, UInt64Array,
};
use std::collections::BTreeMap;
use std::path::Path;

/// The `runs` row's fields the export needs.
#[derive(Clone, Debug, PartialEq)]
pub struct RunHead {
    /// The run.
    pub run_id: String,
    /// Sweep name.
    pub sweep: String,
    /// Scenario name.
    pub scenario: String,
    /// Replicate seed (clutter is drawn from it).
    pub seed: u64,
    /// Simulated seconds.
    pub sim_time_s: f64,
    /// `ok`, `diverged`, `panicked`.
    pub status: String,
    /// Engine version.
    pub engine_version: String,
    /// The resolved scenario.
    pub config_toml: String,
}

/// One `series` row (truth, estimates, commands of one UAV at one time).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UavRow {
    /// `x_m` … `ext_heading_deg` in [`F64_COLUMNS`] order.
    pub v: [f64; N_F64],
    /// `mode`.
    pub mode: String,
    /// `n_tracked`.
    pub n_tracked: i64,
}

/// The float columns of `series` read into [`UavRow::v`], in this order.
pub const F64_COLUMNS: [&Column; N_F64] = [
    &tc::X_M,
    &tc::Y_M,
    &tc::Z_M,
    &tc::YAW_DEG,
    &tc::VX_MPS,
    &tc::VY_MPS,
    &tc::VZ_MPS,
    &tc::EST_Z_M,
    &tc::EST_VX_L_MPS,
    &tc::EST_VY_L_MPS,
    &tc::CMD_AX_L_MPS2,
    &tc::CMD_AY_L_MPS2,
    &tc::CMD_YAW_RATE_DPS,
    &tc::M1_M,
    &tc::APERTURE_DEG,
    &tc::APERTURE_DES_DEG,
    &tc::BEARING_J_DEG,
    &tc::BEARING_K_DEG,
    &tc::EST_FX_DEG,
    &tc::EXT_CX_M,
    &tc::EXT_CY_M,
    &tc::EXT_HEADING_DEG,
];
/// Number of float columns in [`F64_COLUMNS`].
pub const N_F64: usize = 22;

/// Indices into [`UavRow::v`].
#[allow(missing_docs)]
pub mod ix {
    pub const X: usize = 0;
    pub const Y: usize = 1;
    pub const Z: usize = 2;
    pub const YAW_DEG: usize = 3;
    pub const VX: usize = 4;
    pub const VY: usize = 5;
    pub const VZ: usize = 6;
    pub const EST_Z: usize = 7;
    pub const EST_VX_L: usize = 8;
    pub const EST_VY_L: usize = 9;
    pub const CMD_AX_L: usize = 10;
    pub const CMD_AY_L: usize = 11;
    pub const CMD_YAW_RATE_DPS: usize = 12;
    pub const M1: usize = 13;
    pub const APERTURE_DEG: usize = 14;
    pub const APERTURE_DES_DEG: usize = 15;
    pub const BEARING_J_DEG: usize = 16;
    pub const BEARING_K_DEG: usize = 17;
    pub const EST_FX_DEG: usize = 18;
    pub const EXT_CX: usize = 19;
    pub const EXT_CY: usize = 20;
    pub const EXT_HEADING_DEG: usize = 21;
}

/// One `tracks` row.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackRow {
    /// Observer.
    pub uav: usize,
    /// Designed neighbour.
    pub target: usize,
    /// A live track is held.
    pub tracked: bool,
    /// Detectable in truth.
    pub detectable: bool,
    /// Estimated relative position in the observer's L frame \[m\].
    pub est_l: [f64; 3],
}

/// One `events` row.
#[derive(Clone, Debug, PartialEq)]
pub struct EventRow {
    /// Time \[s\].
    pub t_s: f64,
    /// UAV, −1 for the formation.
    pub uav: i64,
    /// `sim` or `metrics`.
    pub source: String,
    /// What happened.
    pub event: String,
}

/// One `segments` row (entry, exit, M1, broke).
#[derive(Clone, Debug, PartialEq)]
pub struct SegmentRow {
    /// Segment name.
    pub segment: String,
    /// Entry time \[s\].
    pub t_enter_s: f64,
    /// Exit time \[s\].
    pub t_exit_s: f64,
    /// M1 max inside \[m\].
    pub m1_max_m: f64,
    /// The formation broke inside.
    pub broke: bool,
}

/// One time of the trace: every UAV's series row and every (UAV, neighbour) track row.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Frame {
    /// Time \[s\].
    pub t_s: f64,
    /// Per UAV index (None where the series has no row).
    pub uavs: Vec<Option<UavRow>>,
    /// The tracks at this time.
    pub tracks: Vec<TrackRow>,
}

/// Everything of one run.
#[derive(Clone, Debug, PartialEq)]
pub struct RunTrace {
    /// The `runs` row.
    pub head: RunHead,
    /// The trace, in time order.
    pub frames: Vec<Frame>,
    /// The events, in time order.
    pub events: Vec<EventRow>,
    /// The segments visited.
    pub segments: Vec<SegmentRow>,
}

fn col<'a, A: Array + 'static>(
    b: &'a RecordBatch,
    c: &Column,
    path: &Path,
) -> Result<&'a A, AnalysisError> {
    b.column_by_name(c.name)
        .and_then(|a| a.as_any().downcast_ref::<A>())
        .ok_or_else(|| AnalysisError::Format {
            path: path.to_owned(),
            message: format!("column `{}` missing or of another type", c.name),
        })
}

/// The trusted batches of `table` holding rows of `run_id`, with only those rows' indices.
fn rows_of(
    dir: &Path,
    survey: &Survey,
    table: Table,
    columns: &[&Column],
    run_id: &str,
    mut each: impl FnMut(&RecordBatch, &Path, usize) -> Result<(), AnalysisError>,
) -> Result<(), AnalysisError> {
    for f in survey.files(dir, table)? {
        if !survey.keeps(&f, run_id) {
            continue;
        }
        let mut cols = vec![&rc::RUN_ID];
        cols.extend_from_slice(columns);
        for b in read_columns(&f, &cols)? {
            let id = col::<StringArray>(&b, &rc::RUN_ID, &f)?;
            for i in 0..b.num_rows() {
                if id.value(i) == run_id {
                    each(&b, &f, i)?;
                }
            }
        }
    }
    Ok(())
}

/// The `runs` rows of DIR (trusted copies), head fields only, in file order.
pub fn run_heads(dir: &Path, survey: &Survey) -> Result<Vec<RunHead>, AnalysisError> {
    let cols = [
        &rc::RUN_ID,
        &rc::SWEEP,
        &rc::SCENARIO,
        &rc::SEED,
        &rc::SIM_TIME_S,
        &rc::STATUS,
        &rc::ENGINE_VERSION,
        &rc::CONFIG_TOML,
    ];
    let mut out: Vec<RunHead> = Vec::new();
    for f in survey.files(dir, Table::Runs)? {
        for b in read_columns(&f, &cols)? {
            let s = |c| col::<StringArray>(&b, c, &f);
            let (id, sweep, scen, status, ev, cfg) = (
                s(&rc::RUN_ID)?,
                s(&rc::SWEEP)?,
                s(&rc::SCENARIO)?,
                s(&rc::STATUS)?,
                s(&rc::ENGINE_VERSION)?,
                s(&rc::CONFIG_TOML)?,
            );
            let seed = col::<UInt64Array>(&b, &rc::SEED, &f)?;
            let sim = col::<Float64Array>(&b, &rc::SIM_TIME_S, &f)?;
            for i in 0..b.num_rows() {
                if !survey.keeps(&f, id.value(i)) || out.iter().any(|h| h.run_id == id.value(i)) {
                    continue;
                }
                out.push(RunHead {
                    run_id: id.value(i).to_string(),
                    sweep: sweep.value(i).to_string(),
                    scenario: scen.value(i).to_string(),
                    seed: seed.value(i),
                    sim_time_s: sim.value(i),
                    status: status.value(i).to_string(),
                    engine_version: ev.value(i).to_string(),
                    config_toml: cfg.value(i).to_string(),
                });
            }
        }
    }
    Ok(out)
}

/// Time key of a trace time (µs), so that the series and tracks rows of one instant meet.
fn key(t: f64) -> i64 {
    (t * 1e6).round() as i64
}

/// Reads the trace of `head`'s run; `n_uav` sizes each frame.
pub fn load_trace(
    dir: &Path,
    survey: &Survey,
    head: RunHead,
    n_uav: usize,
) -> Result<RunTrace, AnalysisError> {
    let run_id = head.run_id.clone();
    let mut frames: BTreeMap<i64, Frame> = BTreeMap::new();
    let mut series_cols: Vec<&Column> = vec![&tc::T_S, &tc::UAV, &tc::MODE, &tc::N_TRACKED];
    series_cols.extend(F64_COLUMNS);
    rows_of(
        dir,
        survey,
        Table::Series,
        &series_cols,
        &run_id,
        |b, f, i| {
            let t = col::<Float64Array>(b, &tc::T_S, f)?.value(i);
            let uav = col::<Int64Array>(b, &tc::UAV, f)?.value(i);
            let mut row = UavRow {
                mode: col::<StringArray>(b, &tc::MODE, f)?.value(i).to_string(),
                n_tracked: col::<Int64Array>(b, &tc::N_TRACKED, f)?.value(i),
                ..UavRow::default()
            };
            for (k, c) in F64_COLUMNS.iter().enumerate() {
                row.v[k] = col::<Float64Array>(b, c, f)?.value(i);
            }
            let fr = frames.entry(key(t)).or_insert_with(|| Frame {
                t_s: t,
                uavs: vec![None; n_uav],
                tracks: Vec::new(),
            });
            if let Some(slot) = usize::try_from(uav).ok().and_then(|u| fr.uavs.get_mut(u)) {
                *slot = Some(row);
            }
            Ok(())
        },
    )?;
    let track_cols = [
        &kc::T_S,
        &kc::UAV,
        &kc::TARGET,
        &kc::TRACKED,
        &kc::DETECTABLE,
        &kc::EST_X_L_M,
        &kc::EST_Y_L_M,
        &kc::EST_Z_L_M,
    ];
    rows_of(
        dir,
        survey,
        Table::Tracks,
        &track_cols,
        &run_id,
        |b, f, i| {
            let t = col::<Float64Array>(b, &kc::T_S, f)?.value(i);
            let g = |c| col::<Float64Array>(b, c, f).map(|a| a.value(i));
            let row = TrackRow {
                uav: col::<Int64Array>(b, &kc::UAV, f)?.value(i) as usize,
                target: col::<Int64Array>(b, &kc::TARGET, f)?.value(i) as usize,
                tracked: col::<BooleanArray>(b, &kc::TRACKED, f)?.value(i),
                detectable: col::<BooleanArray>(b, &kc::DETECTABLE, f)?.value(i),
                est_l: [g(&kc::EST_X_L_M)?, g(&kc::EST_Y_L_M)?, g(&kc::EST_Z_L_M)?],
            };
            if let Some(fr) = frames.get_mut(&key(t)) {
                fr.tracks.push(row);
            }
            Ok(())
        },
    )?;
    let mut events = Vec::new();
    let ev_cols = [&ec::T_S, &ec::UAV, &ec::SOURCE, &ec::EVENT];
    rows_of(dir, survey, Table::Events, &ev_cols, &run_id, |b, f, i| {
        events.push(EventRow {
            t_s: col::<Float64Array>(b, &ec::T_S, f)?.value(i),
            uav: col::<Int64Array>(b, &ec::UAV, f)?.value(i),
            source: col::<StringArray>(b, &ec::SOURCE, f)?.value(i).to_string(),
            event: col::<StringArray>(b, &ec::EVENT, f)?.value(i).to_string(),
        });
        Ok(())
    })?;
    events.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    let mut segments = Vec::new();
    let seg_cols = [
        &sc::SEGMENT,
        &sc::T_ENTER_S,
        &sc::T_EXIT_S,
        &sc::M1_MAX_M,
        &sc::BROKE,
    ];
    rows_of(
        dir,
        survey,
        Table::Segments,
        &seg_cols,
        &run_id,
        |b, f, i| {
            segments.push(SegmentRow {
                segment: col::<StringArray>(b, &sc::SEGMENT, f)?.value(i).to_string(),
                t_enter_s: col::<Float64Array>(b, &sc::T_ENTER_S, f)?.value(i),
                t_exit_s: col::<Float64Array>(b, &sc::T_EXIT_S, f)?.value(i),
                m1_max_m: col::<Float64Array>(b, &sc::M1_MAX_M, f)?.value(i),
                broke: col::<BooleanArray>(b, &sc::BROKE, f)?.value(i),
            });
            Ok(())
        },
    )?;
    Ok(RunTrace {
        head,
        frames: frames.into_values().collect(),
        events,
        segments,
    })
}
