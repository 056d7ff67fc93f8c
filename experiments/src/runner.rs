//! One run: build the simulation, step it to the end, sample the metrics every control period,
//! decimate the `series` table, and turn the outcome — including a panic or a divergence — into a
//! [`RunRecord`]. A failing run never takes the process (or a sweep) down with it.

use crate::metrics::MetricsAccumulator;
use crate::record::{MeasurementRow, RunRecord, RunRow, RunStatus, SegmentRow, SeriesRow};
use crate::trace::Tracer;
use engine::config::ScenarioConfig;
use engine::math::yaw;
use engine::sim::{SimError, Simulation};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::Instant;

/// How to run and label one run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunOptions {
    /// Write the `series` table.
    pub trace: bool,
    /// Sweep name ("" for a single run).
    pub sweep_name: String,
    /// The resolved scenario as TOML (the `config_toml` column).
    pub config_toml: String,
    /// The run id.
    pub run_id: String,
}

/// What the simulation loop returns before it is turned into rows.
struct Outcome {
    metrics: crate::metrics::MetricsSummary,
    /// Impact speeds of the contact onsets \[m/s\].
    contact_speeds: Vec<f64>,
    /// Name of the segment where the first break began.
    break_segment: Option<String>,
    sim_time_s: f64,
    rate_hz: f64,
    ir: crate::record::IrChannelCounts,
    series: Vec<SeriesRow>,
    tracer: Option<Tracer>,
    measurements: Vec<MeasurementRow>,
    segments: Vec<SegmentRow>,
    error: Option<SimError>,
}

fn simulate(cfg: &ScenarioConfig, seed: u64, opts: &RunOptions) -> Result<Outcome, SimError> {
    if cfg.characterization.is_some() {
        // Characterisation runs measure a sensor, not a formation: no M1 / M2.
        let c = crate::characterize::characterize(cfg, seed, &opts.run_id)?;
        let nan = crate::metrics::MetricsSummary {
            m1_max_m: f64::NAN,
            m1_mean_m: f64::NAN,
            m1_std_m: f64::NAN,
            m1_final_m: f64::NAN,
            m1_samples: 0,
            broke: false,
            recovered: false,
            time_to_break_s: None,
            collisions: 0,
            edges_in_view_frac: f64::NAN,
            sensing_connected_frac: f64::NAN,
            follow: Default::default(),
            crashes: 0,
            edge: Default::default(),
            law: Default::default(),
            steer: None,
            break_segment: None,
        };
        return Ok(Outcome {
            metrics: nan,
            contact_speeds: Vec::new(),
            break_segment: None,
            sim_time_s: c.sim_time_s,
            rate_hz: c.rate_hz,
            ir: Default::default(),
            series: Vec::new(),
            tracer: None,
            measurements: c.rows,
            segments: Vec::new(),
            error: None,
        });
    }
    let mut sim = Simulation::new(cfg, seed)?;
    let mut metrics = MetricsAccumulator::new(&sim);
    let ctrl_per_trace = ((cfg.sim.control_hz as f64 / cfg.sim.trace_hz).round() as u64).max(1);
    let mut series = Vec::new();
    let mut tracer = opts.trace.then(|| Tracer::new(&opts.run_id));
    let mut k: u64 = 0;
    let mut error = None;
    while !sim.finished() {
        if let Err(e) = sim.step() {
            error = Some(e);
            break;
        }
        metrics.sample(&sim);
        if let Some(tr) = &mut tracer {
            tr.events(&sim, &metrics);
            if k.is_multiple_of(ctrl_per_trace) {
                push_series(&sim, &metrics, &opts.run_id, &mut series);
                tr.tracks(&sim);
            }
        }
        k += 1;
    }
    let t_end = sim.t_s();
    let directed: usize = sim.spec().neighbours.iter().map(Vec::len).sum();
    let delivered: u64 = sim.vehicles().iter().map(|v| v.delivered).sum();
    let rate_hz = if directed > 0 && t_end > 0.0 {
        delivered as f64 / (directed as f64 * t_end)
    } else {
        0.0
    };
    let ir = ir_counts(&sim, directed, t_end);
    let summary = metrics.finish(t_end);
    Ok(Outcome {
        metrics: summary,
        contact_speeds: metrics.contact_speeds().to_vec(),
        break_segment: summary
            .break_segment
            .map(|k| metrics.segments()[k].name.clone()),
        sim_time_s: t_end,
        rate_hz,
        ir,
        series,
        tracer,
        measurements: Vec::new(),
        segments: metrics
            .segments()
            .iter()
            .map(|sg| SegmentRow {
                run_id: opts.run_id.clone(),
                segment: sg.name.clone(),
                t_enter_s: sg.t_enter_s,
                t_exit_s: sg.t_exit_s,
                m1_max_m: if sg.samples > 0 {
                    sg.m1_max_m
                } else {
                    f64::NAN
                },
                m1_mean_m: sg.m1_mean_m(),
                broke: sg.broke,
                m1_intact_max_m: (sg.intact_samples > 0).then_some(sg.m1_intact_max_m),
                m1_intact_mean_m: (sg.intact_samples > 0).then(|| sg.m1_intact_mean_m()),
                intact_samples: sg.intact_samples as i64,
                break_onsets: sg.break_onsets as i64,
            })
            .collect(),
        error,
    })
}

/// The IR channel's counters of a finished run; `directed` designed pairs over `t_end` seconds.
fn ir_counts(sim: &Simulation, directed: usize, t_end: f64) -> crate::record::IrChannelCounts {
    let engine::sim::SensorSystem::Ir(s) = sim.sensor() else {
        return Default::default();
    };
    let st = s.stats();
    let pairs_in_range = st.heard + st.unheard;
    crate::record::IrChannelCounts {
        slot_collisions: st.slot_collisions as i64,
        slot_changes: st.slot_changes as i64,
        unheard: st.unheard as i64,
        code_clashes: st.code_clashes as i64,
        // Reports heard per (designed pair in range, report): times the report rate.
        report_rate_hz: (directed > 0 && t_end > 0.0 && pairs_in_range > 0)
            .then(|| st.heard as f64 / pairs_in_range as f64 * s.report_rate_hz()),
        settled_s: st.settled_s,
    }
}

fn push_series(
    sim: &Simulation,
    metrics: &MetricsAccumulator,
    run_id: &str,
    out: &mut Vec<SeriesRow>,
) {
    let t = sim.t_s();
    let vs = sim.config().steering.mode == engine::config::SteeringMode::VirtualStructure;
    let ext = sim.external_estimate();
    for (i, (st, v)) in sim.states().iter().zip(sim.vehicles()).enumerate() {
        let vel = v.self_est.vel_l();
        let ap = if sim.config().control.fov_constraints && v.aperture.pair.is_some() {
            Some(v.aperture)
        } else {
            None
        };
        let pair = ap.and_then(|a| a.pair);
        let bearing = |j: Option<usize>| {
            j.and_then(|j| v.tracker.get(j)).map_or(f64::NAN, |tr| {
                let x = tr.rel_pos_l();
                x.y.atan2(x.x).to_degrees()
            })
        };
        let n_tracked = sim.spec().neighbours[i]
            .iter()
            .filter(|&&j| v.tracker.is_tracked(j))
            .count();
        out.push(SeriesRow {
            run_id: run_id.to_string(),
            t_s: t,
            uav: i as i64,
            x_m: st.pos_w.x,
            y_m: st.pos_w.y,
            z_m: st.pos_w.z,
            yaw_deg: yaw(&st.q_wb).to_degrees(),
            vx_mps: st.vel_w.x,
            vy_mps: st.vel_w.y,
            vz_mps: st.vel_w.z,
            est_z_m: v.self_est.z(),
            est_vx_l_mps: vel.x,
            est_vy_l_mps: vel.y,
            cmd_ax_l_mps2: v.formation_cmd.accel_l.x,
            cmd_ay_l_mps2: v.formation_cmd.accel_l.y,
            cmd_yaw_rate_dps: v.formation_cmd.yaw_rate.to_degrees(),
            mode: format!("{:?}", v.fsm.mode()).to_lowercase(),
            n_tracked: n_tracked as i64,
            m1_m: metrics.last_m1(),
            aperture_deg: ap.map_or(f64::NAN, |a| a.alpha.to_degrees()),
            aperture_des_deg: ap.map_or(f64::NAN, |a| a.alpha_d.to_degrees()),
            bearing_j_deg: bearing(pair.map(|p| p.0)),
            bearing_k_deg: bearing(pair.map(|p| p.1)),
            est_fx_deg: if vs && v.vs_interp.n_used > 0 {
                engine::math::wrap_pi(v.vs_interp.fx_angle_l + yaw(&st.q_wb)).to_degrees()
            } else {
                f64::NAN
            },
            ext_cx_m: ext.map_or(f64::NAN, |e| e.0.x),
            ext_cy_m: ext.map_or(f64::NAN, |e| e.0.y),
            ext_heading_deg: ext.map_or(f64::NAN, |e| e.2.to_degrees()),
        });
    }
}

fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "panic with a non-string payload".to_string()
    }
}

/// Runs one scenario with one seed. Never panics: a panic inside the engine becomes
/// `status = panicked`, a non-finite state `status = diverged`, each with its error text.
pub fn run_scenario(cfg: &ScenarioConfig, seed: u64, opts: &RunOptions) -> RunRecord {
    let wall = Instant::now();
    let result = catch_unwind(AssertUnwindSafe(|| simulate(cfg, seed, opts)));
    let wall_time_s = wall.elapsed().as_secs_f64();
    let mut row = RunRow {
        run_id: opts.run_id.clone(),
        sweep: opts.sweep_name.clone(),
        scenario: cfg.name.clone(),
        seed,
        n_uav: cfg.formation.n_uav as i64,
        psi_b_deg: cfg.uncertainty.psi_b_deg,
        steering: enum_name(&cfg.steering.mode),
        sensor: enum_name(&cfg.sensor.kind),
        fov_control: cfg.control.fov_constraints,
        course: cfg.course.kind.clone(),
        m1_max_m: f64::NAN,
        m1_mean_m: f64::NAN,
        m1_final_m: f64::NAN,
        m1_std_m: f64::NAN,
        m1_samples: 0,
        broke: false,
        recovered: false,
        m2_fail: false,
        time_to_break_s: None,
        edges_in_view_frac: None,
        sensing_connected_frac: None,
        follow_speed_ratio: None,
        follow_turn_ratio: None,
        follow_speed_err_mps: None,
        follow_turn_err_dps: None,
        collisions: 0,
        sim_time_s: 0.0,
        wall_time_s,
        rate_hz: 0.0,
        ir: Default::default(),
        crashes: 0,
        contact_speeds_mps: None,
        m1_steer_max_m: None,
        m1_steer_mean_m: None,
        m1_steer_std_m: None,
        m1_steer_samples: 0,
        broke_edge: false,
        m2_fail_edge: false,
        broke_law: false,
        m2_fail_law: false,
        break_segment: None,
        status: RunStatus::Ok,
        error: None,
        config_toml: opts.config_toml.clone(),
        engine_version: engine::ENGINE_VERSION.to_string(),
        swept: Vec::new(),
    };
    let mut series = Vec::new();
    let mut tracer = None;
    let mut measurements = Vec::new();
    let mut segments = Vec::new();
    match result {
        Ok(Ok(o)) => {
            let m = o.metrics;
            row.m1_max_m = m.m1_max_m;
            row.m1_mean_m = m.m1_mean_m;
            row.m1_final_m = m.m1_final_m;
            row.m1_std_m = m.m1_std_m;
            row.m1_samples = m.m1_samples as i64;
            row.broke = m.broke;
            row.recovered = m.recovered;
            row.m2_fail = m.broke && !m.recovered;
            row.time_to_break_s = m.time_to_break_s;
            row.edges_in_view_frac = m
                .edges_in_view_frac
                .is_finite()
                .then_some(m.edges_in_view_frac);
            row.sensing_connected_frac = m
                .sensing_connected_frac
                .is_finite()
                .then_some(m.sensing_connected_frac);
            row.follow_speed_ratio = m.follow.speed_ratio;
            row.follow_turn_ratio = m.follow.turn_ratio;
            row.follow_speed_err_mps = m.follow.speed_err_mps;
            row.follow_turn_err_dps = m.follow.turn_err_dps;
            row.collisions = m.collisions as i64;
            row.sim_time_s = o.sim_time_s;
            row.rate_hz = o.rate_hz;
            row.ir = o.ir;
            row.crashes = m.crashes as i64;
            row.contact_speeds_mps = (!o.contact_speeds.is_empty()).then(|| {
                o.contact_speeds
                    .iter()
                    .map(|v| format!("{v:.3}"))
                    .collect::<Vec<_>>()
                    .join(";")
            });
            if let Some(w) = m.steer {
                row.m1_steer_max_m = Some(w.max_m);
                row.m1_steer_mean_m = Some(w.mean_m);
                row.m1_steer_std_m = Some(w.std_m);
                row.m1_steer_samples = w.samples as i64;
            }
            row.broke_edge = m.edge.broke;
            row.m2_fail_edge = m.edge.m2_fail();
            row.broke_law = m.law.broke;
            row.m2_fail_law = m.law.m2_fail();
            row.break_segment = o.break_segment;
            series = o.series;
            tracer = o.tracer;
            measurements = o.measurements;
            segments = o.segments;
            if let Some(e) = o.error {
                row.status = RunStatus::Diverged;
                row.error = Some(e.to_string());
            }
        }
        Ok(Err(e)) => {
            row.status = if matches!(e, SimError::Diverged { .. }) {
                RunStatus::Diverged
            } else {
                RunStatus::Panicked
            };
            row.error = Some(e.to_string());
        }
        Err(p) => {
            row.status = RunStatus::Panicked;
            row.error = Some(panic_text(p.as_ref()));
        }
    }
    let (tracks, events) = tracer.map_or_else(Default::default, |t| (t.tracks, t.events));
    RunRecord {
        run: Some(row),
        segments,
        measurements,
        series,
        tracks,
        events,
    }
}

/// The snake_case serde name of a config enum value.
fn enum_name<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|x| x.as_str().map(str::to_string))
        .unwrap_or_default()
}
