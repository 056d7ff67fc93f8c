//! The camera system in closed loop (MODEL §5): formations fly on camera
//! measurements alone, with the camera's FOV, range, 17–20 Hz rate, 150 ms delay and pulse IDs.
//!
//! Formation shapes put every UAV's heading along the formation's x axis (all ψ_f,d = 0), so a
//! complete graph of four UAVs has neighbours beside and behind each camera, outside its 90°
//! FOV. The formations here are chosen so that the graph the controller can use lies inside the
//! FOV: a pair one behind the other (the follower looks at the leader's back; the leader sees
//! nothing and holds its position), and a triangle whose two rear UAVs look at the front one
//! (the rear–rear edge is outside both FOVs, so only M1 over the visible edges is bounded).
//!
//! The closed-loop bounds below were set for the quiet camera (pixel noise σ 0.25 px, the real
//! preset's Table 7.1 fit), which these tests therefore configure explicitly. With the `sim90`
//! preset's thesis noise (uniform within 2.5 px, L8250) the same runs gave, when written: pair
//! M1 after 15 s max 0.230 m / mean 0.087 m (seed 0), moving leader M1 max 0.406 m, triangle
//! worst |e − 1.5| 0.353 m — outside these bounds (see docs/MODEL.md §5 notes for why).

use analysis::camera_table::{
    CameraMeasurement, fig_7_6, mean_velocity_error, per_position, render, table_7_1,
};
use engine::config::{Command, ScenarioConfig, SensorKind, Shape, StartKind, TimelineEvent};
use engine::sensors::camera::config::PixelNoise;
use engine::sim::{SensorSystem, Simulation};
use formation_tests::{fly, load_scenario, max_mean_after};

fn camera_pair() -> ScenarioConfig {
    let mut c = ScenarioConfig {
        name: "test-camera-pair".into(),
        ..Default::default()
    };
    c.formation.n_uav = 2;
    // Polygon of two: UAV 0 at +x (front, the leader), UAV 1 behind it at −x, 1.5 m apart.
    c.formation.shape = Shape::Polygon;
    c.formation.edge_m = 1.5;
    c.formation.start = StartKind::Random;
    c.formation.start_spread_m = 0.2;
    c.formation.start_yaw_spread_deg = 10.0;
    c.formation.leader = 0;
    c.sensor.kind = SensorKind::Camera;
    // The quiet camera the bounds were set for (module doc).
    c.sensor.camera.pixel_noise = Some(PixelNoise::Gaussian { std_px: 0.25 });
    c.sim.duration_s = 40.0;
    c
}

#[test]
fn a_camera_pair_holds_its_spacing_with_bounded_m1() {
    let cfg = camera_pair();
    for seed in 0..2 {
        let (m1, sim) = fly(&cfg, seed);
        // The follower tracks the leader with a decoded ID (UAV 0 pulses every 300 ms: ≈ 2 s).
        let tr = &sim.vehicles()[1].tracker;
        assert!(
            tr.is_tracked(0),
            "seed {seed}: leader not tracked at the end"
        );
        assert!(
            sim.detectable(1, 0) && !sim.detectable(0, 1),
            "FOV: only the follower sees"
        );
        let (max, mean) = max_mean_after(&m1, 15.0);
        eprintln!("camera pair seed {seed}: M1 after 15 s: max {max:.3} m, mean {mean:.3} m");
        // Documented bound: 15 cm (10 % of the 1.5 m edge) max, 6 cm mean, with 5 % thrust
        // noise and camera errors of ≈ 0.075 m (σ_long at 1.5 m).
        assert!(
            max < 0.15 && mean < 0.06,
            "seed {seed}: max {max:.3} mean {mean:.3}"
        );
        // Camera timing in closed loop: 20 Hz with one marker in view.
        let SensorSystem::Camera(cam) = sim.sensor() else {
            panic!("camera expected")
        };
        let rate = cam.frames(1) as f64 / cfg.sim.duration_s;
        assert!((rate - 20.0).abs() < 1.0, "follower frame rate {rate}");
    }
}

#[test]
fn a_camera_pair_follows_a_moving_leader() {
    // The leader moves forward at 0.3 m/s for 10 s (away from the follower, as the thesis's LF
    // leader had to, L10506); the follower keeps the 1.5 m spacing within 0.35 m.
    let mut cfg = camera_pair();
    cfg.sim.duration_s = 40.0;
    cfg.uncertainty.thrust_noise = 0.0;
    for (t, v) in [(15.0, 0.3), (25.0, 0.0)] {
        cfg.timeline.push(TimelineEvent {
            v_mps: [v, 0.0, 0.0],
            ..TimelineEvent::at(t, Command::Vgoto)
        });
    }
    let (m1, sim) = fly(&cfg, 4);
    let moved = sim.states()[0].pos_w.x;
    assert!(moved > 2.0, "leader moved only to x = {moved:.2}");
    let (max, _) = max_mean_after(&m1, 12.0);
    eprintln!("camera pair, moving leader: M1 max {max:.3} m, leader at x = {moved:.2} m");
    assert!(max < 0.35, "M1 max {max:.3}");
    assert!(sim.vehicles()[1].tracker.is_tracked(0));
}

#[test]
fn camera_triangle_rear_uavs_track_the_front_one() {
    // Triangle: UAV 0 in front; UAVs 1 and 2 behind at ±30° bearing of it. The 1–2 edge is beside
    // both cameras, outside the 90° FOV; each rear UAV controls its range to UAV 0 only.
    let mut cfg = camera_pair();
    cfg.formation.n_uav = 3;
    cfg.formation.shape = Shape::Triangle;
    cfg.sim.duration_s = 30.0;
    let mut sim = Simulation::new(&cfg, 1).unwrap();
    let mut worst: f64 = 0.0;
    while !sim.finished() {
        sim.step().unwrap();
        if sim.t_s() > 15.0 {
            for j in [1, 2] {
                let e = (sim.states()[j].pos_w - sim.states()[0].pos_w).norm();
                worst = worst.max((e - 1.5).abs());
            }
        }
    }
    eprintln!("camera triangle: worst |e_j0 − 1.5| after 15 s: {worst:.3} m");
    assert!(worst < 0.2);
    assert!(sim.detectable(1, 0) && sim.detectable(2, 0));
    assert!(!sim.detectable(1, 2) && !sim.detectable(2, 1) && !sim.detectable(0, 1));
    for j in [1, 2] {
        assert!(sim.vehicles()[j].tracker.is_tracked(0));
        assert!(!sim.vehicles()[j].tracker.is_tracked(3 - j));
    }
}

/// The `measurements` rows of a characterisation, in the analysis crate's form.
fn char_rows(cfg: &ScenarioConfig, seed: u64) -> (Vec<CameraMeasurement>, f64) {
    let c = experiments::characterize::characterize(cfg, seed, "t").expect("characterisation");
    let rows = c
        .rows
        .iter()
        .map(|r| CameraMeasurement {
            pose: r.pose,
            t_s: r.t_s,
            detected: r.detected,
            true_range_m: r.true_range_m,
            true_rel_yaw_deg: r.true_rel_yaw_deg,
            target_roll_deg: r.target_roll_deg,
            target_pitch_deg: r.target_pitch_deg,
            err_range_m: r.err_range_m,
            err_pos_m: r.err_pos_m,
            err_bearing_deg: r.err_bearing_deg,
            err_elevation_deg: r.err_elevation_deg,
            err_rel_yaw_deg: r.err_rel_yaw_deg,
            err_vel_mps: r.err_vel_mps,
            latency_s: r.latency_s,
        })
        .collect();
    (rows, c.rate_hz)
}

fn load_s711(sets: &[&str]) -> ScenarioConfig {
    load_scenario("s711_camera_characterization", sets)
}

/// Table 7.1 bounds on a reduced sample of the s711 grid (nominal attitude at 1–3.5 m, plus
/// bearings ±30°, a height and rotations at 1.5–2.5 m): 99.7 % quantiles per position.
#[test]
fn table_7_1_bounds_from_the_measurements_table() {
    let mut cfg = load_s711(&[]);
    {
        let ch = cfg.characterization.as_mut().unwrap();
        ch.ranges_m = vec![1.0, 2.0, 3.0, 3.5];
        ch.bearings_deg = vec![0.0];
        ch.elevations_deg = vec![0.0];
        ch.target_yaw_deg = vec![180.0];
        ch.target_pitch_deg = vec![0.0];
        ch.dwell_s = 15.0;
    }
    let (mut rows, _) = char_rows(&cfg, 1);
    {
        let ch = cfg.characterization.as_mut().unwrap();
        ch.ranges_m = vec![1.5, 2.5];
        ch.bearings_deg = vec![-30.0, 30.0];
        // Both heights: the camera looking down (−8°) at a pitched marker set the worst
        // attitude error (19° with P3P on one beacon triple only, MODEL §5 / extraction.rs).
        ch.elevations_deg = vec![-8.0, 8.0];
        ch.target_yaw_deg = vec![140.0, 220.0];
        ch.target_pitch_deg = vec![0.0, 20.0];
        ch.dwell_s = 6.0;
    }
    let (rot, _) = char_rows(&cfg, 2);
    rows.extend(rot.into_iter().map(|mut r| {
        r.pose += 1000;
        r
    }));
    let st = per_position(&rows);
    let rotated: Vec<_> = st.iter().filter(|s| s.pose >= 1000).collect();
    let seen = rotated.iter().filter(|s| s.n_detected > 20).count();
    eprintln!(
        "rotated/off-axis positions measured: {seen} of {}",
        rotated.len()
    );
    assert!(
        seen * 4 >= rotated.len() * 3,
        "only {seen} of {} rotated positions",
        rotated.len()
    );
    let t = table_7_1(&st);
    let fig = fig_7_6(&st, 220.0, 0.28, 2.5);
    eprintln!("{}", render(&t, &fig));
    for s in &st {
        eprintln!(
            "pose {:4} r {:.1} nominal {} n {:4}  range q {:.3} mean {:.3}  |dx| q {:.3}  bearing q {:.2}  elev q {:.2}  yaw q {:.2}  {:.1} Hz",
            s.pose,
            s.range_m,
            s.nominal,
            s.n_detected,
            s.range.q997,
            s.range.mean,
            s.pos.q997,
            s.bearing.q997,
            s.elevation.q997,
            s.rel_yaw.q997,
            s.rate_hz
        );
        // Nominal positions must be measured; rotated ones may be outside the marker's
        // visibility (a marker turned 70° away from a camera looking up at it, §7.1.1.3).
        if s.nominal {
            assert!(
                s.n_detected > 100,
                "nominal pose {} barely detected",
                s.pose
            );
        }
    }
    assert!(t.range_max_m < 0.20, "range {:.3}", t.range_max_m);
    assert!(
        (0.12..0.40).contains(&t.range_max_far_m),
        "3.5 m: {:.3}",
        t.range_max_far_m
    );
    assert!(t.bearing_max_deg < 5.0 && t.elevation_max_deg < 2.0 && t.attitude_max_deg < 15.0);
    assert!((17.0..=20.5).contains(&t.rate_hz), "rate {:.2}", t.rate_hz);
    assert!((t.delay_s - 0.15).abs() < 1e-9);
    // Eq 5.6: the measured maxima grow like e² (1 → 3 m: ×9; allow 4–16) and stay within a
    // factor 2 of the prediction with the thesis's δp.
    let m1 = fig.iter().find(|p| p.range_m == 1.0).unwrap();
    let m3 = fig.iter().find(|p| p.range_m == 3.0).unwrap();
    let g = m3.measured_m / m1.measured_m;
    assert!((4.0..16.0).contains(&g), "growth {g:.1}");
    for p in &fig {
        assert!(p.measured_m < p.predicted_m, "{p:?}");
        assert!(p.measured_m > 0.25 * p.predicted_m, "{p:?}");
    }
}

/// The sweep's moving runs (constant speed across the line of sight at 3 m) through the harness:
/// the marker stays tracked with both covariance models and the tracker's velocity error is
/// recorded. On this constant-velocity circle the two models give similar errors (the spherical
/// one smooths more); the accelerating, teleoperated-like motion of Fig 7.5 is the engine test
/// `fig_7_5_ellipse_versus_spherical_velocity_errors`.
#[test]
fn moving_marker_runs_record_velocity_errors() {
    for cov in ["ellipse", "spherical"] {
        let cfg = load_s711(&[
            "characterization.mode=\"moving\"",
            &format!("sensor.camera.covariance=\"{cov}\""),
            "sim.duration_s=16.0",
        ]);
        let (rows, rate) = char_rows(&cfg, 0);
        // One row per processed frame, not per 5 ms capture offer (200/s): with one marker in
        // view the camera processes 20 frames/s (L8850; 41.2 + 8.8 ms per frame), and the first
        // frames before the marker is extracted take 41.2 ms, so 16 s give 320–325 rows.
        let per_s = rows.len() as f64 / 16.0;
        assert!((19.5..20.6).contains(&per_s), "{cov}: {per_s:.2} rows/s");
        let e = mean_velocity_error(&rows);
        eprintln!("moving marker at 3 m, {cov}: {rate:.1} deliveries/s, mean |Δv| {e:.3} m/s");
        assert!(rate > 10.0, "{cov}: rate {rate}");
        assert!(e > 0.0 && e < 0.15, "{cov}: {e}");
    }
}

/// Renders Table 7.1 and Fig 7.6 from a characterisation dataset until `formation report` does:
/// `S711_DIR=results/s711_camera_characterization cargo test --release -p formation-tests
/// --test integration -- --ignored --nocapture camera::render_table_7_1_from_a_dataset`.
#[test]
#[ignore]
fn render_table_7_1_from_a_dataset() {
    let dir = std::env::var("S711_DIR").expect("S711_DIR");
    let batches = experiments::output::read_table(
        std::path::Path::new(&dir),
        experiments::output::Table::Measurements,
    )
    .expect("measurements table");
    let rows = analysis::camera_table::rows_from_batches(&batches).expect("columns");
    let st = per_position(&rows);
    let t = table_7_1(&st);
    println!("{}", render(&t, &fig_7_6(&st, 220.0, 0.28, 2.5)));
    let seen = st.iter().filter(|s| s.n_detected > 0).count();
    println!("positions measured: {seen} of {}", st.len());
}
