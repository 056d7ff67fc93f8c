//! TEMPORARY SHIM — the lead's simulation loop replaces this whole file when merging. It exists
//! only so the I/O path (`formation run` → Parquet + manifest) can be tested end to end: it
//! flies nothing and reports a hover exactly at the desired positions (M1 = 0).
//!
//! Kept exactly: `RunOptions` and the signature of [`run_scenario`], which `cli::run` calls.

use std::time::Instant;

use engine::config::ScenarioConfig;
use serde::Serialize;

use crate::record::{RunRecord, RunRow, RunStatus, SeriesRow};

/// What the caller decides about one run, beyond the config and the seed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunOptions {
    /// Record the decimated `series` table.
    pub trace: bool,
    /// The `sweep` column ("" for `formation run`).
    pub sweep_name: String,
    /// The resolved scenario as TOML (the `config_toml` column).
    pub config_toml: String,
    /// The run id (see `runid`).
    pub run_id: String,
}

/// SHIM: returns a plausible record without simulating.
pub fn run_scenario(cfg: &ScenarioConfig, seed: u64, opts: &RunOptions) -> RunRecord {
    let start = Instant::now();
    let (status, error, sim_time_s) = match (cfg.debug.panic_at_s, cfg.debug.nan_at_s) {
        (Some(t), _) => (
            RunStatus::Panicked,
            Some(format!("panic injected at t = {t} s (debug.panic_at_s)")),
            t.min(cfg.sim.duration_s),
        ),
        (None, Some(t)) => (
            RunStatus::Diverged,
            Some(format!("NaN injected at t = {t} s (debug.nan_at_s)")),
            t.min(cfg.sim.duration_s),
        ),
        (None, None) => (RunStatus::Ok, None, cfg.sim.duration_s),
    };
    let n = cfg.formation.n_uav;
    let mut series = Vec::new();
    if opts.trace {
        let steps = (sim_time_s * cfg.sim.trace_hz).floor() as usize;
        // Vertices of a regular n-gon of side edge_m (circumradius r = a / (2 sin(π/n))).
        let r = cfg.formation.edge_m / (2.0 * (std::f64::consts::PI / n as f64).sin());
        for k in 0..=steps {
            let t_s = k as f64 / cfg.sim.trace_hz;
            for i in 0..n {
                let a = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
                series.push(SeriesRow {
                    run_id: opts.run_id.clone(),
                    t_s,
                    uav: i as i64,
                    x_m: r * a.cos(),
                    y_m: r * a.sin(),
                    z_m: cfg.formation.height_m,
                    yaw_deg: 0.0,
                    vx_mps: 0.0,
                    vy_mps: 0.0,
                    vz_mps: 0.0,
                    est_z_m: cfg.formation.height_m,
                    est_vx_l_mps: 0.0,
                    est_vy_l_mps: 0.0,
                    cmd_ax_l_mps2: 0.0,
                    cmd_ay_l_mps2: 0.0,
                    cmd_yaw_rate_dps: 0.0,
                    mode: "operating".into(),
                    n_tracked: n as i64 - 1,
                    m1_m: 0.0,
                });
            }
        }
    }
    RunRecord {
        run: Some(RunRow {
            run_id: opts.run_id.clone(),
            sweep: opts.sweep_name.clone(),
            scenario: cfg.name.clone(),
            seed,
            n_uav: n as i64,
            psi_b_deg: cfg.uncertainty.psi_b_deg,
            steering: snake(&cfg.steering.mode),
            sensor: snake(&cfg.sensor.kind),
            fov_control: cfg.control.fov_constraints,
            course: cfg.course.kind.clone(),
            m1_max_m: 0.0,
            m1_mean_m: 0.0,
            m1_final_m: 0.0,
            m1_std_m: 0.0,
            m1_samples: 0,
            broke: false,
            recovered: false,
            m2_fail: false,
            time_to_break_s: None,
            collisions: 0,
            sim_time_s,
            wall_time_s: start.elapsed().as_secs_f64(),
            rate_hz: cfg.sensor.ideal.rate_hz,
            status,
            error,
            config_toml: opts.config_toml.clone(),
            engine_version: engine::ENGINE_VERSION.into(),
            swept: Vec::new(),
        }),
        series,
        ..Default::default()
    }
}

/// An enum's serde name (`leader_follower`).
fn snake<T: Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}
