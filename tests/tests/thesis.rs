//! Behaviour of the whole stack against the engine-foundation bounds (issue "engine foundation",
//! MODEL §0–4, §7): convergence, noise, steering, determinism, rate independence, safety.
//! These run full simulations, so they belong in the release-profile test command.

use engine::config::{Command, ScenarioConfig, StartKind, TimelineEvent};
use engine::sim::Simulation;
use experiments::metrics::MetricsAccumulator;
use experiments::runner::{RunOptions, run_scenario};

fn hover_cfg() -> ScenarioConfig {
    let mut c = ScenarioConfig::default();
    c.name = "test-hover".into();
    c.formation.n_uav = 4;
    c.sim.duration_s = 30.0;
    c
}

/// Runs and returns (time series of (t, M1) after OPERATING, the simulation at the end).
fn fly(cfg: &ScenarioConfig, seed: u64) -> (Vec<(f64, f64)>, Simulation) {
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

fn operate_time(cfg: &ScenarioConfig) -> f64 {
    cfg.timeline
        .iter()
        .find(|e| e.command == Command::Operate)
        .map(|e| e.t_s)
        .unwrap()
}

#[test]
fn four_uavs_from_random_starts_converge_to_the_square_within_20_s() {
    let mut cfg = hover_cfg();
    cfg.uncertainty.thrust_noise = 0.0;
    cfg.uncertainty.psi_b_deg = 0.0;
    cfg.formation.start = StartKind::Random;
    cfg.formation.start_spread_m = 0.5;
    for seed in 0..5 {
        let (m1, _) = fly(&cfg, seed);
        let t0 = operate_time(&cfg);
        // Converged: M1 < 10 cm from some time within 20 s of OPERATING until the end.
        let last_bad = m1.iter().rev().find(|x| x.1 >= 0.10).map_or(t0, |x| x.0);
        assert!(
            last_bad - t0 < 20.0,
            "seed {seed}: M1 ≥ 10 cm until {:.1} s after OPERATING; start M1 {:.2} m",
            last_bad - t0,
            m1[0].1
        );
        assert!(
            m1[0].1 > 0.15,
            "seed {seed}: the random start should be visibly off the square (M1 {:.3})",
            m1[0].1
        );
    }
}

#[test]
fn thrust_noise_keeps_m1_under_the_documented_bound() {
    // 5 % held thrust noise (thesis §6.2.1). Documented bound: after convergence M1 stays below
    // 15 cm (10 % of the 1.5 m edge) and its time mean below 5 cm.
    let cfg = hover_cfg();
    for seed in 0..3 {
        let (m1, _) = fly(&cfg, seed);
        let t0 = operate_time(&cfg) + 15.0;
        let tail: Vec<f64> = m1.iter().filter(|x| x.0 > t0).map(|x| x.1).collect();
        let max = tail.iter().cloned().fold(0.0, f64::max);
        let mean = tail.iter().sum::<f64>() / tail.len() as f64;
        assert!(
            max < 0.15 && mean < 0.05,
            "seed {seed}: max {max:.3} mean {mean:.3}"
        );
        // The noise is really there: the formation is not perfectly still.
        assert!(mean > 1e-3, "seed {seed}: mean {mean}");
    }
}

#[test]
fn vgoto_moves_the_leader_and_the_followers_follow() {
    // With Eqs 4.12/4.13 every follower tracks v_d = 0 while the leader tracks the command, and
    // the pairwise range terms cancel over a complete graph with equal weights, so in steady state
    // the whole formation moves at v_cmd / N (the "motion delays" that §5.2.2 sets out to remove).
    let mut cfg = hover_cfg();
    cfg.uncertainty.thrust_noise = 0.0;
    cfg.sim.duration_s = 50.0;
    cfg.timeline.push(TimelineEvent {
        v_mps: [0.5, 0.0, 0.0],
        ..TimelineEvent::at(20.0, Command::Vgoto)
    });
    cfg.timeline.push(TimelineEvent {
        v_mps: [0.0, 0.0, 0.0],
        ..TimelineEvent::at(40.0, Command::Vgoto)
    });
    let mut sim = Simulation::new(&cfg, 3).unwrap();
    let (mut before, mut mid, mut heading) = (Vec::new(), Vec::new(), 0.0);
    let mut m = MetricsAccumulator::new(&sim);
    let mut m1_max_moving: f64 = 0.0;
    while !sim.finished() {
        sim.step().unwrap();
        let t = sim.t_s();
        if (t - 20.0).abs() < 1e-9 {
            before = sim.states().iter().map(|s| s.pos_w).collect();
            heading = engine::math::yaw(&sim.states()[sim.spec().leader].q_wb);
        }
        if (t - 30.0).abs() < 1e-9 {
            mid = sim.states().iter().map(|s| s.pos_w).collect();
        }
        if t > 20.0 && t < 40.0 {
            m1_max_moving = m1_max_moving.max(m.instantaneous_m1(&sim));
        }
        m.sample(&sim);
    }
    let after: Vec<_> = sim.states().iter().map(|s| s.pos_w).collect();
    let dir = nalgebra::Vector3::new(heading.cos(), heading.sin(), 0.0);
    // Every UAV moved along the leader's x axis.
    for i in 0..4 {
        let d = (after[i] - before[i]).dot(&dir);
        assert!(d > 1.5, "UAV {i} moved {d:.2} m along the command in 20 s");
    }
    // Steady-state speed of the centroid between 30 s and 40 s ≈ 0.5 / 4 m/s.
    let c = |p: &[nalgebra::Vector3<f64>]| {
        p.iter().fold(nalgebra::Vector3::zeros(), |a, b| a + b) / p.len() as f64
    };
    let v = (c(&after) - c(&mid)).dot(&dir) / 10.0;
    assert!(
        (v - 0.125).abs() < 0.04,
        "centroid speed {v:.3} m/s, model predicts 0.125"
    );
    assert!(
        m1_max_moving < 0.5,
        "formation kept while moving: M1 max {m1_max_moving:.2} m"
    );
}

#[test]
fn same_seed_same_metrics_other_seed_different() {
    let cfg = hover_cfg();
    let opts = RunOptions::default();
    let a = run_scenario(&cfg, 11, &opts).run.unwrap();
    let b = run_scenario(&cfg, 11, &opts).run.unwrap();
    let c = run_scenario(&cfg, 12, &opts).run.unwrap();
    let bits = |r: &experiments::record::RunRow| {
        (
            r.m1_max_m.to_bits(),
            r.m1_mean_m.to_bits(),
            r.m1_final_m.to_bits(),
            r.m1_std_m.to_bits(),
            r.broke,
            r.recovered,
            r.collisions,
        )
    };
    assert_eq!(a.status.as_str(), "ok");
    assert_eq!(bits(&a), bits(&b));
    assert_ne!(bits(&a), bits(&c));
}

#[test]
fn results_change_little_between_400_hz_and_1_khz_physics() {
    let mut cfg = hover_cfg();
    cfg.sim.duration_s = 25.0;
    let mut hi = cfg.clone();
    hi.sim.physics_hz = 1000;
    let mut lo = cfg.clone();
    lo.sim.physics_hz = 400;
    let (m_hi, s_hi) = fly(&hi, 5);
    let (m_lo, s_lo) = fly(&lo, 5);
    let mean = |m: &[(f64, f64)]| m.iter().map(|x| x.1).sum::<f64>() / m.len() as f64;
    let (a, b) = (mean(&m_hi), mean(&m_lo));
    assert!(
        (a - b).abs() < 0.02,
        "M1 mean {a:.4} at 1 kHz vs {b:.4} at 400 Hz"
    );
    for (p, q) in s_hi.states().iter().zip(s_lo.states()) {
        assert!(
            (p.pos_w - q.pos_w).norm() < 0.25,
            "final positions {:?} vs {:?}",
            p.pos_w,
            q.pos_w
        );
    }
}

#[test]
fn losing_own_height_and_velocity_measurements_lands_the_uav() {
    let mut cfg = hover_cfg();
    cfg.sim.duration_s = 30.0;
    cfg.self_sensors.dropout_after_s = Some(15.0);
    let mut sim = Simulation::new(&cfg, 1).unwrap();
    let mut flew = false;
    while !sim.finished() {
        sim.step().unwrap();
        if sim.t_s() > 12.0 && sim.t_s() < 14.0 {
            flew |= sim.states().iter().all(|s| s.pos_w.z > 0.7);
        }
    }
    assert!(flew, "the UAVs were flying before the dropout");
    for (v, s) in sim.vehicles().iter().zip(sim.states()) {
        assert_eq!(v.fsm.mode(), engine::autopilot::FlightMode::Down);
        assert!(s.pos_w.z < 0.05, "landed: z = {}", s.pos_w.z);
    }
}

#[test]
fn a_nan_in_the_state_is_a_diverged_run_not_a_crash() {
    let mut cfg = hover_cfg();
    cfg.debug.nan_at_s = Some(3.0);
    let r = run_scenario(&cfg, 0, &RunOptions::default()).run.unwrap();
    assert_eq!(r.status.as_str(), "diverged");
    assert!(r.error.unwrap().contains("non-finite"));
    let mut cfg = hover_cfg();
    cfg.debug.panic_at_s = Some(2.0);
    let r = run_scenario(&cfg, 0, &RunOptions::default()).run.unwrap();
    assert_eq!(r.status.as_str(), "panicked");
}

#[test]
fn characterization_harness_measures_the_ideal_sensor_against_truth() {
    use engine::config::{CharacterizationConfig, CharacterizationMode};
    let mut cfg = ScenarioConfig::default();
    cfg.formation.n_uav = 2;
    cfg.sensor.ideal.hfov_deg = Some(90.0);
    cfg.characterization = Some(CharacterizationConfig {
        ranges_m: vec![1.0, 2.5, 3.5],
        bearings_deg: vec![0.0, 30.0, 60.0],
        elevations_deg: vec![0.0, 20.0],
        dwell_s: 1.0,
        ..Default::default()
    });
    let c = experiments::characterize::characterize(&cfg, 1, "x").unwrap();
    assert_eq!(
        c.rows.len(),
        3 * 3 * 2 * 40,
        "one row per capture at 40 Hz for 1 s per pose"
    );
    for r in &c.rows {
        // Beyond the 3 m range or outside ±45° nothing is detected; inside, always.
        let inside = r.true_range_m <= 3.0 && r.true_bearing_deg.abs() <= 45.0;
        assert_eq!(r.detected, inside, "{r:?}");
        if r.detected {
            assert!((r.true_range_m - [1.0, 2.5, 3.5][(r.pose / 6) as usize]).abs() < 1e-9);
        }
    }
    // The measured errors match the configured σ's (range 3 cm, bearing 1°).
    let det: Vec<_> = c.rows.iter().filter(|r| r.detected).collect();
    let rms = |f: &dyn Fn(&&experiments::record::MeasurementRow) -> f64| {
        (det.iter().map(|r| f(r).powi(2)).sum::<f64>() / det.len() as f64).sqrt()
    };
    let (er, eb) = (rms(&|r| r.err_range_m), rms(&|r| r.err_bearing_deg));
    assert!(
        (er - 0.03).abs() < 0.006 && (eb - 1.0).abs() < 0.2,
        "range rms {er}, bearing rms {eb}"
    );
    // Moving target: the tracker's relative-velocity error is reported and bounded.
    cfg.sensor.ideal.hfov_deg = None;
    cfg.sim.duration_s = 20.0;
    cfg.characterization = Some(CharacterizationConfig {
        mode: CharacterizationMode::Moving,
        ..Default::default()
    });
    let c = experiments::characterize::characterize(&cfg, 1, "x").unwrap();
    let ev: Vec<f64> = c
        .rows
        .iter()
        .filter_map(|r| r.err_vel_mps)
        .skip(40)
        .collect();
    assert!(ev.len() > 600);
    let mean = ev.iter().sum::<f64>() / ev.len() as f64;
    assert!(mean < 0.25, "mean velocity error {mean}");
    assert!((c.rate_hz - 40.0).abs() < 0.5);
}

#[test]
fn timeline_waits_for_convergence_and_formation_starts_the_consensus_laws() {
    use engine::config::Condition;
    // Without `formation`, OPERATING only holds velocity and height: a random start stays off
    // the square.
    let mut cfg = hover_cfg();
    cfg.uncertainty.thrust_noise = 0.0;
    cfg.timeline.retain(|e| e.command != Command::Formation);
    let (m1, _) = fly(&cfg, 2);
    assert!(
        m1.last().unwrap().1 > 0.15,
        "no consensus, no convergence: M1 {:.3}",
        m1.last().unwrap().1
    );
    // A `when = converged` event fires only once the true M1 has held below 10 cm for 2 s.
    let mut cfg = hover_cfg();
    cfg.uncertainty.thrust_noise = 0.0;
    cfg.timeline.push(TimelineEvent {
        when: Some(Condition::Converged),
        delay_s: 0.0,
        ..TimelineEvent::at(0.0, Command::Stop)
    });
    let mut sim = Simulation::new(&cfg, 2).unwrap();
    let mut m = MetricsAccumulator::new(&sim);
    let mut below_since: Option<f64> = None;
    while !sim.finished() {
        sim.step().unwrap();
        m.sample(&sim);
        let t = sim.t_s();
        if sim.events().iter().any(|e| e.what == "stop") {
            let since = below_since.expect("stop fired before convergence");
            assert!(
                t - since >= 2.0 - 0.05,
                "stop fired {:.2} s after convergence",
                t - since
            );
            return;
        }
        if sim.all_operating() && sim.true_m1() < 0.1 {
            below_since.get_or_insert(t);
        } else {
            below_since = None;
        }
    }
    panic!("the converged condition never fired");
}

#[test]
fn obstacles_occlude_sensing_and_walls_are_solid() {
    use engine::world::{Obstacle, SegmentRegion};
    // Two UAVs 1.5 m apart along x with a wall between them: the edge is undetectable, so the
    // formation breaks (MODEL §9) and never recovers.
    let mut cfg = hover_cfg();
    cfg.formation.n_uav = 2;
    cfg.formation.start = StartKind::Formation;
    cfg.sim.duration_s = 12.0;
    cfg.course.kind = "wall".into();
    cfg.course.obstacles = vec![Obstacle::Wall {
        from: [0.0, -3.0],
        to: [0.0, 3.0],
        thickness_m: 0.05,
        height_m: 3.0,
    }];
    let r = run_scenario(&cfg, 0, &RunOptions::default()).run.unwrap();
    assert!(r.broke && !r.recovered && r.m2_fail, "{r:?}");
    // A leader flown into a wall stops at it, slides, and the contact is counted.
    let mut cfg = hover_cfg();
    cfg.uncertainty.thrust_noise = 0.0;
    cfg.formation.start = StartKind::Formation;
    cfg.sim.duration_s = 25.0;
    cfg.course.kind = "box".into();
    cfg.course.obstacles = vec![Obstacle::Wall {
        from: [2.0, -5.0],
        to: [2.0, 5.0],
        thickness_m: 0.1,
        height_m: 3.0,
    }];
    cfg.course.segments = vec![SegmentRegion {
        name: "all".into(),
        polygon: vec![[-5.0, -5.0], [5.0, -5.0], [5.0, 5.0], [-5.0, 5.0]],
    }];
    cfg.timeline.push(TimelineEvent {
        v_mps: [1.0, 0.0, 0.0],
        ..TimelineEvent::at(8.0, Command::Vgoto)
    });
    let mut sim = Simulation::new(&cfg, 0).unwrap();
    while !sim.finished() {
        sim.step().unwrap();
        for s in sim.states() {
            assert!(
                s.pos_w.x <= 2.0 - 0.05 - 0.25 + 1e-6,
                "a UAV went through the wall: x = {}",
                s.pos_w.x
            );
        }
    }
    assert!(sim.obstacle_contacts() >= 1);
    let rec = run_scenario(
        &cfg,
        0,
        &RunOptions {
            run_id: "w".into(),
            ..Default::default()
        },
    );
    let r = rec.run.unwrap();
    assert!(r.collisions >= 1, "contacts counted in `collisions`");
    assert_eq!(rec.segments.len(), 1);
    assert!(rec.segments[0].m1_max_m >= r.m1_final_m);
}
