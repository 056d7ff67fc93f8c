//! Sensor characterisation runs (§7.1.1 camera, §7.1.2 IR; Tables 7.1 and 7.2): a static observer
//! (UAV 0, level, yaw 0, at `height_m`) measures a target (UAV 1) placed at exact poses — a grid of
//! range × bearing × elevation × attitude held for `dwell_s` each — or moving on a circle while it
//! turns, as on the thesis's test benches. Every frame the sensor processed becomes one row of the
//! `measurements` table: truth vs measurement in the observer's flying frame, or `detected =
//! false` when the sensor delivered nothing for the target (a wrong ID, or an ID not decoded yet,
//! counts as not detected). The camera is offered a capture on its 5 ms schedule grid but
//! processes a frame only every 50–60 ms (its processing time, §7.1.1.2, L8848–8850); the offers it
//! declines are not rows, so a camera run has 17–20 rows per second. The ideal and IR sensors
//! capture at every offer, and every offer is a row.
//!
//! The harness is sensor-agnostic: it drives whatever [`SensorSystem`] the scenario selects
//! through the [`RelativeSensor`] trait, so the ideal, IR and camera systems are measured the same
//! way. In moving mode the observer's neighbour tracker filters the measurements and the row
//! carries the tracker's relative-velocity error (Fig 7.5, Fig 7.11).

use crate::record::MeasurementRow;
use engine::config::ConfigIssue;
use engine::config::{CharacterizationConfig, CharacterizationMode, ScenarioConfig};
use engine::dynamics::QuadState;
use engine::estimation::NeighbourTracker;
use engine::math::{world_to_flying, wrap_pi, yaw};
use engine::rng::{Purpose, stream};
use engine::sensors::{Capture, RelMeasurement, RelativeSensor};
use engine::sim::{SensorSystem, SimError, Simulation};
use nalgebra::{UnitQuaternion, Vector3};

/// Spherical coordinates (range, bearing, elevation) [m, rad, rad] of a flying-frame vector.
fn spherical(x: &Vector3<f64>) -> (f64, f64, f64) {
    let r = x.norm();
    (
        r,
        x.y.atan2(x.x),
        if r > 0.0 { (x.z / r).asin() } else { 0.0 },
    )
}

/// Frames processed so far by the camera's observer 0; `None` for the other sensors (which
/// measure at every capture offer).
fn camera_frames(sensor: &SensorSystem) -> Option<u64> {
    match sensor {
        SensorSystem::Camera(cam) => Some(cam.frames(0)),
        _ => None,
    }
}

/// What a characterisation run produced.
pub struct Characterization {
    /// One row per frame the sensor processed (camera) or capture (ideal, IR).
    pub rows: Vec<MeasurementRow>,
    /// Detections per second of sensing time \[Hz\].
    pub rate_hz: f64,
    /// Simulated seconds.
    pub sim_time_s: f64,
}

/// Places the target for pose `p` = (range, bearing, elevation, yaw, roll, pitch), angles in
/// degrees, relative to an observer at `obs`.
fn place(obs: &QuadState, p: &[f64; 6]) -> QuadState {
    let (r, b, e) = (p[0], p[1].to_radians(), p[2].to_radians());
    let rel = Vector3::new(r * e.cos() * b.cos(), r * e.cos() * b.sin(), r * e.sin());
    let mut t = QuadState::at_rest(obs.pos_w + rel, 0.0);
    t.q_wb =
        UnitQuaternion::from_euler_angles(p[4].to_radians(), p[5].to_radians(), p[3].to_radians());
    t
}

/// Runs the characterisation of `cfg` with `seed`. The sensor stream is the observer's
/// relative-sensor stream, as in formation runs.
pub fn characterize(
    cfg: &ScenarioConfig,
    seed: u64,
    run_id: &str,
) -> Result<Characterization, SimError> {
    let ch: &CharacterizationConfig = cfg.characterization.as_ref().ok_or_else(|| {
        SimError::Config(vec![ConfigIssue::new(
            "characterization",
            "a [characterization] section",
            "none",
        )])
    })?;
    // The sensor is built exactly as a formation run builds it.
    let new_sensor = || -> Result<SensorSystem, SimError> {
        Ok(Simulation::new(cfg, seed)?.sensor_mut().clone())
    };
    let mut sensor = new_sensor()?;
    let sensor_name = format!("{:?}", cfg.sensor.kind).to_lowercase();
    let mut rng = stream(seed, 0, Purpose::RelativeSensor);
    let dt = 1.0 / cfg.sim.physics_hz as f64;
    let period = sensor.period_steps();
    let delay = sensor.delay_s();
    let observer = QuadState::at_rest(Vector3::new(0.0, 0.0, ch.height_m), 0.0);
    let mut tracker = NeighbourTracker::new(&cfg.estimation.tracker, 2);
    let mut rows = Vec::new();
    let mut out: Vec<RelMeasurement> = Vec::with_capacity(4);
    let mut pending: Vec<(RelMeasurement, usize)> = Vec::new();
    let mut detections = 0u64;
    // Schedule: (pose index, pose, number of physics steps).
    let schedule: Vec<(i64, [f64; 6], u64)> = match ch.mode {
        CharacterizationMode::Static => ch
            .poses()
            .into_iter()
            .enumerate()
            .map(|(k, p)| (k as i64, p, (ch.dwell_s / dt).round() as u64))
            .collect(),
        CharacterizationMode::Moving => vec![(
            -1,
            [ch.moving_range_m, 0.0, 0.0, 0.0, 0.0, 0.0],
            (cfg.sim.duration_s / dt).round() as u64,
        )],
    };
    let ctrl_every = (cfg.sim.physics_hz / cfg.sim.control_hz) as u64;
    let mut k_global: u64 = 0;
    for (pose_idx, pose, steps) in schedule {
        // Each static pose starts with a fresh sensor and tracker state, as a bench
        // measurement at a new position would (no carried-over tracks or ROIs).
        if ch.mode == CharacterizationMode::Static {
            sensor = new_sensor()?;
            tracker = NeighbourTracker::new(&cfg.estimation.tracker, 2);
            pending.clear();
        }
        for k in 0..steps {
            let t = k_global as f64 * dt;
            let target = match ch.mode {
                CharacterizationMode::Static => place(&observer, &pose),
                CharacterizationMode::Moving => {
                    let w = ch.moving_speed_mps / ch.moving_range_m;
                    let ang = w * t;
                    let mut s = place(
                        &observer,
                        &[
                            ch.moving_range_m,
                            ang.to_degrees(),
                            0.0,
                            (ch.moving_turn_dps * t) % 360.0,
                            0.0,
                            0.0,
                        ],
                    );
                    s.vel_w = Vector3::new(-ang.sin(), ang.cos(), 0.0) * ch.moving_speed_mps;
                    s.omega_b = Vector3::new(0.0, 0.0, ch.moving_turn_dps.to_radians());
                    s
                }
            };
            let states = [observer, target];
            if k_global.is_multiple_of(ctrl_every) {
                tracker.predict(dt * ctrl_every as f64, &Vector3::zeros(), 0.0, t);
            }
            let mut processed = false;
            if k % period == 0 {
                out.clear();
                let frames_before = camera_frames(&sensor);
                sensor.offer_tracks(0, &tracker, t);
                sensor.measure(Capture::new(&states, 0, &[1], t), &mut rng, &mut out);
                // A capture offer the camera declined (still processing the last frame) is no
                // measurement attempt: no row.
                processed = frames_before.is_none() || camera_frames(&sensor) != frames_before;
                debug_assert!(processed || out.is_empty());
            }
            if processed {
                let rel_true =
                    world_to_flying(yaw(&observer.q_wb), &(target.pos_w - observer.pos_w));
                let (tr, tb, te) = spherical(&rel_true);
                let true_rel_yaw = wrap_pi(yaw(&target.q_wb) - yaw(&observer.q_wb));
                let (roll, pitch, _) = target.q_wb.euler_angles();
                let m = out.iter().find(|m| m.target == 1).copied();
                let mut row = MeasurementRow {
                    run_id: run_id.to_string(),
                    sensor: sensor_name.clone(),
                    observer: 0,
                    target: 1,
                    t_s: t,
                    detected: m.is_some(),
                    true_range_m: tr,
                    true_bearing_deg: tb.to_degrees(),
                    true_elevation_deg: te.to_degrees(),
                    true_rel_yaw_deg: true_rel_yaw.to_degrees(),
                    meas_range_m: f64::NAN,
                    meas_bearing_deg: f64::NAN,
                    meas_elevation_deg: f64::NAN,
                    meas_rel_yaw_deg: None,
                    err_range_m: f64::NAN,
                    err_bearing_deg: f64::NAN,
                    err_elevation_deg: f64::NAN,
                    err_rel_yaw_deg: None,
                    err_pos_m: f64::NAN,
                    err_vel_mps: None,
                    latency_s: delay,
                    pose: pose_idx,
                    target_roll_deg: roll.to_degrees(),
                    target_pitch_deg: pitch.to_degrees(),
                };
                if let Some(m) = m {
                    detections += 1;
                    let (mr, mb, me) = spherical(&m.rel_pos_l);
                    row.meas_range_m = mr;
                    row.meas_bearing_deg = mb.to_degrees();
                    row.meas_elevation_deg = me.to_degrees();
                    row.err_range_m = (mr - tr).abs();
                    row.err_bearing_deg = wrap_pi(mb - tb).abs().to_degrees();
                    row.err_elevation_deg = (me - te).abs().to_degrees();
                    row.meas_rel_yaw_deg = m.rel_yaw.map(f64::to_degrees);
                    row.err_rel_yaw_deg = m
                        .rel_yaw
                        .map(|y| wrap_pi(y - true_rel_yaw).abs().to_degrees());
                    row.err_pos_m = (m.rel_pos_l - rel_true).norm();
                    pending.push((m, rows.len()));
                }
                rows.push(row);
            }
            // Deliver measurements whose delay is over to the tracker; the row of the
            // measurement gets the tracker's velocity error right after the update.
            let mut i = 0;
            while i < pending.len() {
                if pending[i].0.t_capture_s + delay <= t + 1e-9 {
                    let (m, row) = pending.remove(i);
                    tracker.update(&m, t);
                    if ch.mode == CharacterizationMode::Moving
                        && let Some(trk) = tracker.get(1)
                    {
                        let v_true =
                            world_to_flying(yaw(&observer.q_wb), &(target.vel_w - observer.vel_w));
                        rows[row].err_vel_mps = Some((trk.rel_vel_l() - v_true).norm());
                    }
                } else {
                    i += 1;
                }
            }
            k_global += 1;
        }
    }
    let sim_time_s = k_global as f64 * dt;
    let rate_hz = if sim_time_s > 0.0 {
        detections as f64 / sim_time_s
    } else {
        0.0
    };
    Ok(Characterization {
        rows,
        rate_hz,
        sim_time_s,
    })
}
