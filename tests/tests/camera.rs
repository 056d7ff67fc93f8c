//! The camera system in closed loop (issue 5, item 7; MODEL §5): formations fly on camera
//! measurements alone, with the camera's FOV, range, 17–20 Hz rate, 150 ms delay and pulse IDs.
//!
//! Formation shapes put every UAV's heading along the formation's x axis (all ψ_f,d = 0), so a
//! complete graph of four UAVs has neighbours beside and behind each camera, outside its 90°
//! FOV. The formations here are chosen so that the graph the controller can use lies inside the
//! FOV: a pair one behind the other (the follower looks at the leader's back; the leader sees
//! nothing and holds its position), and a triangle whose two rear UAVs look at the front one
//! (the rear–rear edge is outside both FOVs, so only M1 over the visible edges is bounded).

use engine::config::{Command, ScenarioConfig, SensorKind, Shape, StartKind, TimelineEvent};
use engine::sim::{SensorSystem, Simulation};
use experiments::metrics::MetricsAccumulator;

fn camera_pair() -> ScenarioConfig {
    let mut c = ScenarioConfig::default();
    c.name = "test-camera-pair".into();
    c.formation.n_uav = 2;
    // Polygon of two: UAV 0 at +x (front, the leader), UAV 1 behind it at −x, 1.5 m apart.
    c.formation.shape = Shape::Polygon;
    c.formation.edge_m = 1.5;
    c.formation.start = StartKind::Random;
    c.formation.start_spread_m = 0.2;
    c.formation.start_yaw_spread_deg = 10.0;
    c.formation.leader = 0;
    c.sensor.kind = SensorKind::Camera;
    c.sim.duration_s = 40.0;
    c
}

/// Flies `cfg`; returns the per-step (t, |e_01 − e_d|) after OPERATING and the simulation.
fn fly_pair(cfg: &ScenarioConfig, seed: u64) -> (Vec<(f64, f64)>, Simulation) {
    let mut sim = Simulation::new(cfg, seed).expect("valid");
    let mut m = MetricsAccumulator::new(&sim);
    let mut out = Vec::new();
    while !sim.finished() {
        sim.step().expect("no divergence");
        m.sample(&sim);
        if sim.all_operating() {
            out.push((sim.t_s(), m.instantaneous_m1(&sim)));
        }
    }
    (out, sim)
}

#[test]
fn a_camera_pair_holds_its_spacing_with_bounded_m1() {
    let cfg = camera_pair();
    for seed in 0..2 {
        let (m1, sim) = fly_pair(&cfg, seed);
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
        let tail: Vec<f64> = m1.iter().filter(|x| x.0 > 15.0).map(|x| x.1).collect();
        let max = tail.iter().cloned().fold(0.0, f64::max);
        let mean = tail.iter().sum::<f64>() / tail.len() as f64;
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
    let (m1, sim) = fly_pair(&cfg, 4);
    let moved = sim.states()[0].pos_w.x;
    assert!(moved > 2.0, "leader moved only to x = {moved:.2}");
    let max = m1
        .iter()
        .filter(|x| x.0 > 12.0)
        .map(|x| x.1)
        .fold(0.0, f64::max);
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
