//! Behaviour of the whole stack against the thesis's bounds for the engine (MODEL §0–4, §7): convergence, noise, steering, determinism, rate independence, safety.
//! These run full simulations, so they belong in the release-profile test command.

use engine::config::{Command, ScenarioConfig, StartKind, TimelineEvent};
use engine::sim::Simulation;
use experiments::metrics::MetricsAccumulator;
use experiments::runner::{RunOptions, run_scenario};
use formation_tests::{centroid, fly, load_scenario, max_mean_after};

fn hover_cfg() -> ScenarioConfig {
    let mut c = ScenarioConfig {
        name: "test-hover".into(),
        ..Default::default()
    };
    c.formation.n_uav = 4;
    c.sim.duration_s = 30.0;
    c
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
        let (max, mean) = max_mean_after(&m1, t0);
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

/// `cfg` started in formation on a course of `kind` whose only obstacle is a 3 m high wall from
/// `from` to `to` (MODEL §9).
fn one_wall(cfg: &mut ScenarioConfig, kind: &str, from: [f64; 2], to: [f64; 2], thickness_m: f64) {
    cfg.formation.start = StartKind::Formation;
    cfg.course.kind = kind.into();
    cfg.course.obstacles = vec![engine::world::Obstacle::Wall {
        from,
        to,
        thickness_m,
        height_m: 3.0,
    }];
}

#[test]
fn obstacles_occlude_sensing_and_walls_are_solid() {
    use engine::world::SegmentRegion;
    // Two UAVs 1.5 m apart along x with a wall between them: the edge is undetectable, so the
    // formation breaks (MODEL §9) and never recovers.
    let mut cfg = hover_cfg();
    cfg.formation.n_uav = 2;
    cfg.sim.duration_s = 12.0;
    one_wall(&mut cfg, "wall", [0.0, -3.0], [0.0, 3.0], 0.05);
    let r = run_scenario(&cfg, 0, &RunOptions::default()).run.unwrap();
    assert!(r.broke && !r.recovered && r.m2_fail, "{r:?}");
    // A leader flown into a wall stops at it, slides, and the contact is counted.
    let mut cfg = hover_cfg();
    cfg.uncertainty.thrust_noise = 0.0;
    cfg.sim.duration_s = 25.0;
    one_wall(&mut cfg, "box", [2.0, -5.0], [2.0, 5.0], 0.1);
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

// ---- §7.2.1–7.2.3: aperture control and steering ----------------------------------------------

/// Max |e_ij − e_ij,d| over ALL pairs (the whole square, designed or not).
fn all_pairs_error(sim: &Simulation) -> f64 {
    let s = sim.states();
    let spec = sim.spec();
    let mut m: f64 = 0.0;
    for i in 0..s.len() {
        for j in i + 1..s.len() {
            m = m.max(((s[j].pos_w - s[i].pos_w).xy().norm() - spec.desired_range(i, j)).abs());
        }
    }
    m
}

/// True-geometry FOV figures of UAV i with its two designed neighbours (Fig 7.16): |α − α_d| and
/// the offset of the pair's bisector from the sensor direction β_s = 0, both [deg].
fn aperture_figures(sim: &Simulation, i: usize) -> (f64, f64) {
    let s = sim.states();
    let spec = sim.spec();
    let (j, k) = (spec.neighbours[i][0], spec.neighbours[i][1]);
    let psi = engine::math::yaw(&s[i].q_wb);
    let b = |j: usize| {
        let d = s[j].pos_w - s[i].pos_w;
        engine::math::wrap_pi(d.y.atan2(d.x) - psi)
    };
    let (bj, bk) = (b(j), b(k));
    let alpha = engine::math::wrap_pi(bj - bk).abs();
    let alpha_d = engine::control::aperture::desired_aperture(spec, i, j, k);
    (
        (alpha - alpha_d).abs().to_degrees(),
        (0.5 * (bj + bk)).abs().to_degrees(),
    )
}

/// The fitted quiet camera of Table 7.1 (σ 0.25 px, truncated at 2.5 px) in place of the `sim90`
/// preset's thesis noise (uniform on the 2.5 px disc, L8250), for the §7.2.1/§7.2.2 law tests:
/// on the thesis's camera our pipeline loses neighbours before the laws can show anything (see
/// `s722_on_the_thesis_noise_camera_neighbours_are_lost_and_7_2_2_is_not_reproduced`).
const QUIET_CAMERA: &str = "sensor.camera.pixel_noise={kind=\"gaussian\",std_px=0.25}";

/// One §7.2.1/§7.2.2 run (leader to random points, `PointsTeleop`), summarised.
#[derive(Debug, Default)]
struct FovRun {
    /// Time mean of the whole-square error from the end of the first leader move on [m].
    square_err_after_first_move: f64,
    /// Mean over the completed pauses of the whole-square error at their ends [m] (0 if none).
    square_err_pauses: f64,
    /// Max of M1 (designed edges) over the run after `formation` [m].
    m1_max: f64,
    /// `neighbour_lost` events whose neighbour was out of the true FOV/range at that instant.
    lost_out_of_view: usize,
    /// All `neighbour_lost` events.
    lost: usize,
    /// Followers that the lost-leader trigger sent to WAITING and that are in WAITING at the end.
    waiting_at_end: Vec<usize>,
    /// Per completed pause after a leader move: (mean M1 [m], mean worst |α − α_d| [deg], mean
    /// worst bisector offset [deg], mean whole-square error [m]) over the last 2 s of the pause.
    pauses: Vec<(f64, f64, f64, f64)>,
    /// Leader moves completed (`point_reached` events).
    moves: usize,
}

impl FovRun {
    /// The pause figures rounded for the log (M1 and square error in mm, angles in 0.1°).
    fn pauses_text(&self) -> Vec<String> {
        self.pauses
            .iter()
            .map(|p| format!("({:.3}, {:.1}, {:.1}, {:.3})", p.0, p.1, p.2, p.3))
            .collect()
    }
}

fn fov_run(cfg: &ScenarioConfig, seed: u64) -> FovRun {
    use engine::autopilot::FlightMode;
    let pause = cfg.steering.random_points.pause_s;
    let mut sim = Simulation::new(cfg, seed).unwrap();
    let mut r = FovRun::default();
    let (mut sq_sum, mut sq_n) = (0.0, 0usize);
    let mut seen = 0;
    let mut reached_at: Vec<f64> = Vec::new();
    // Accumulators for the window [t_r + pause − 2, t_r + pause) of the current pause.
    let mut acc = (0.0, 0.0, 0.0, 0.0, 0usize);
    while !sim.finished() {
        sim.step().unwrap();
        let t = sim.t_s();
        for e in &sim.events()[seen..] {
            if let Some(j) = e.what.strip_prefix("neighbour_lost ") {
                let j: usize = j.parse().unwrap();
                r.lost += 1;
                if !sim.detectable(e.uav, j) {
                    r.lost_out_of_view += 1;
                }
            }
            if e.what.starts_with("point_reached") {
                reached_at.push(e.t_s);
                acc = (0.0, 0.0, 0.0, 0.0, 0);
            }
        }
        seen = sim.events().len();
        if sim.events().iter().any(|e| e.what == "formation") {
            r.m1_max = r.m1_max.max(sim.true_m1());
        }
        if reached_at.first().is_some_and(|&t0| t > t0) {
            sq_sum += all_pairs_error(&sim);
            sq_n += 1;
        }
        if let Some(&tr) = reached_at.last() {
            let (w0, w1) = (tr + pause - 2.0, tr + pause);
            if t >= w0 && t < w1 {
                let (mut a, mut b): (f64, f64) = (0.0, 0.0);
                for i in 0..sim.states().len() {
                    let (da, db) = aperture_figures(&sim, i);
                    a = a.max(da);
                    b = b.max(db);
                }
                acc = (
                    acc.0 + sim.true_m1(),
                    acc.1 + a,
                    acc.2 + b,
                    acc.3 + all_pairs_error(&sim),
                    acc.4 + 1,
                );
            }
            // The pause is complete once its window is (the last sample is one period before w1).
            if t >= w1 - sim.dt_ctrl() - 1e-9 && acc.4 > 0 {
                let n = acc.4 as f64;
                r.pauses.push((acc.0 / n, acc.1 / n, acc.2 / n, acc.3 / n));
                acc = (0.0, 0.0, 0.0, 0.0, 0);
            }
        }
    }
    r.moves = reached_at.len();
    r.square_err_pauses = r.pauses.iter().map(|p| p.3).sum::<f64>() / r.pauses.len().max(1) as f64;
    r.square_err_after_first_move = sq_sum / sq_n.max(1) as f64;
    r.waiting_at_end = (0..sim.states().len())
        .filter(|&i| {
            sim.vehicles()[i].fsm.mode() == FlightMode::Waiting
                && sim
                    .events()
                    .iter()
                    .any(|e| e.uav == i && e.what == "leader_lost")
        })
        .collect();
    r
}

#[test]
fn s721_baseline_with_the_camera_does_not_reconverge_loses_neighbours_and_followers_wait() {
    // §7.2.1 (L9890–9912): with the baseline law (4.11–4.13), the Fig 7.13a graph (not rigid) and
    // the simulated 90° camera, range errors never converge after the leader first moves, the
    // FOV constraints are broken, neighbours are lost, and the lost-leader trigger (§6.1.1) makes
    // the followers hover. Ten seeds, on the thesis's camera (`sim90`, each blob within 2.5 px)
    // and the thesis's tracker, against s722 on the same camera and seeds (issue 22: with the
    // §5.1.1.1 extraction the aperture-controlled square keeps its neighbours on this camera, so
    // the baseline's failure is the law's, not the pipeline's).
    let cfg = load_scenario("s721_baseline_camera", &[]);
    let fov = load_scenario("s722_fov_camera", &[]);
    let seeds = 0..10u64;
    let (mut lost_seeds, mut wait_seeds, mut all_wait_seeds, mut broke) = (0, 0, 0, 0);
    for seed in seeds.clone() {
        let r = fov_run(&cfg, seed);
        let c = fov_run(&fov, seed);
        eprintln!(
            "s721 seed {seed}: square err after move 1 {:.3} m, at pause ends {:.3} m (s722: \
             {:.3} m), lost {} ({} out of view), waiting at end {:?}, moves {}, M1 max {:.2}",
            r.square_err_after_first_move,
            r.square_err_pauses,
            c.square_err_pauses,
            r.lost,
            r.lost_out_of_view,
            r.waiting_at_end,
            r.moves,
            r.m1_max
        );
        // Bound [documented]: the whole square's error, time-averaged from the end of the first
        // move, stays above 10 cm (6.7 % of the edge): the flex of the designed 4-cycle is never
        // undone; and the same seed with aperture control, at its pause ends, is below half of
        // it, so the bound tests the graph/law and not the camera noise. A seed whose leader
        // never completed a move shows nothing either way.
        if r.moves >= 1
            && r.square_err_after_first_move > 0.10
            && c.square_err_pauses < 0.5 * r.square_err_after_first_move
        {
            broke += 1;
        }
        lost_seeds += usize::from(r.lost_out_of_view > 0);
        wait_seeds += usize::from(!r.waiting_at_end.is_empty());
        all_wait_seeds += usize::from(r.waiting_at_end.len() == 3);
    }
    eprintln!(
        "s721: flexed and worse than s722 on {broke}/10 seeds, neighbours left the view on \
         {lost_seeds}/10, followers WAITING at the end on {wait_seeds}/10, all three on \
         {all_wait_seeds}/10"
    );
    // Bounds [documented; measured by `formation report --compare-thesis` on the sweeps when
    // written: square error > 0.10 m on 9 of 10 seeds (the tenth unpaired), a neighbour out of
    // view on 9, a follower waiting on 9]: at least 8 of 10 for the flex, 8 for the lost view,
    // 7 for the waiting followers. Not every seed breaks within the run: how fast the flex of
    // the non-rigid graph grows depends on the random leader moves.
    assert!(broke >= 8, "the baseline flexed on only {broke}/10 seeds");
    assert!(
        lost_seeds >= 8,
        "neighbours left the FOV on {lost_seeds}/10 seeds"
    );
    assert!(
        wait_seeds >= 7,
        "followers ended in WAITING on {wait_seeds}/10 seeds"
    );
}

#[test]
fn s722_on_the_thesis_camera_keeps_every_neighbour_but_the_pause_m1_is_not_reproduced() {
    // §7.2.2 as shipped: the `sim90` camera with the thesis's pixel noise (each blob within
    // 2.5 px, L8250, the `blob` reading of δp) and the thesis's tracker (no delay compensation).
    // Issue 22 (extraction as §5.1.1.1 describes it, P3P flips resolved with the tracker): on
    // every seed the formation now starts, every leader move is followed by a completed pause,
    // no neighbour leaves the view, no follower waits, and the bisector ends on β_s (Fig 7.16a).
    // Before it, every seed lost neighbours in view and no leader move completed. What is still
    // NOT the thesis's: the square's M1 at the pause ends. When written, `formation report
    // --compare-thesis` on sweeps/s722_fov_camera.toml gave worst pause-end M1 0.210 m and
    // |α − α_d| 6.8°, every pause within M1 < 0.10 m on 3 of 10 seeds (with delay
    // compensation 3 of 10, with the refinement 6 of 10, on the `sim90_pair` reading 8 of 10).
    // The camera's range noise at the 2.1 m diagonal (Eq 5.6 ≈ 0.25 m with δp = 2.5 px; the
    // measured 99.7 % range error is ≈ 1.5–1.8× it) is what the pause M1 carries.
    let cfg = load_scenario("s722_fov_camera", &[]);
    let mut held = 0;
    for seed in 0..10u64 {
        let r = fov_run(&cfg, seed);
        eprintln!(
            "s722 thesis camera seed {seed}: moves {}, M1 max {:.2}, lost {} ({} out of view), \
             waiting {:?}, pauses {:?}",
            r.moves,
            r.m1_max,
            r.lost,
            r.lost_out_of_view,
            r.waiting_at_end,
            r.pauses_text()
        );
        assert!(!r.pauses.is_empty(), "seed {seed}: no completed pause");
        assert_eq!(
            r.lost_out_of_view, 0,
            "seed {seed}: a neighbour left the view"
        );
        assert!(r.waiting_at_end.is_empty(), "seed {seed}: a follower waits");
        for (k, p) in r.pauses.iter().enumerate() {
            assert!(
                p.2 < 4.0,
                "seed {seed} pause {k}: bisector {:.1}° off β_s",
                p.2
            );
        }
        held += usize::from(
            r.lost == 0
                && r.pauses
                    .iter()
                    .all(|p| p.0 < 0.10 && p.1 < 6.0 && p.2 < 4.0),
        );
    }
    eprintln!("s722 on the thesis camera: every pause within the §7.2.2 bounds on {held}/10");
    // Fails when the pipeline one day holds §7.2.2's M1 on the thesis's camera on ≥ 9 of 10
    // seeds (the criterion): then this test becomes the reproduction.
    assert!(
        held < 9,
        "§7.2.2 held on {held} of 10 seeds: update this test"
    );
}

#[test]
fn s722_aperture_control_with_the_quiet_camera_reconverges_after_every_leader_move() {
    // §7.2.2 (L9955–10050): with Eqs 5.20–5.21 the same experiment converges after each leader
    // move, the apertures reach their desired values (Fig 7.16b) and the bearings end symmetric
    // about the sensor direction (Fig 7.16a); no neighbour leaves the FOV. Reproduced only with
    // two departures: the fitted quiet camera (QUIET_CAMERA, 5× less pixel noise than the
    // thesis's simulated camera, see the test above) and the tracker's delay compensation (with
    // it off, as printed, seed 4's fourth pause gives M1 0.115 m and |α − α_d| 6.8°; the other
    // seeds hold).
    let cfg = load_scenario(
        "s722_fov_camera",
        &[QUIET_CAMERA, "estimation.tracker.compensate_delay=true"],
    );
    for seed in 0..6u64 {
        let r = fov_run(&cfg, seed);
        eprintln!(
            "s722 seed {seed}: moves {}, M1 max {:.2}, lost {}, pauses (M1 m, |α−α_d|°, bisector°) {:?}",
            r.moves,
            r.m1_max,
            r.lost,
            r.pauses_text()
        );
        assert!(
            !r.pauses.is_empty(),
            "seed {seed}: no leader move completed with its pause"
        );
        assert_eq!(r.lost, 0, "seed {seed}: a neighbour was lost");
        assert!(r.waiting_at_end.is_empty(), "seed {seed}: a follower waits");
        for (k, &(m1, da, db, _)) in r.pauses.iter().enumerate() {
            // Bounds [documented]: over the last 2 s of each 10 s pause, M1 < 10 cm (6.7 % of the
            // edge; the camera's range noise at 1.5–2.1 m is ≈ 8–11 cm σ longitudinal, filtered),
            // |α − α_d| < 6° and the bisector within 4° of β_s (camera bearing noise ≈ 1°, the
            // remaining error is the tail of the re-convergence), against a FOV half-width of 45°.
            assert!(m1 < 0.10, "seed {seed} pause {k}: M1 {m1:.3} m");
            assert!(da < 6.0, "seed {seed} pause {k}: |α − α_d| {da:.1}°");
            assert!(db < 4.0, "seed {seed} pause {k}: bisector {db:.1}° off β_s");
        }
    }
}

#[test]
fn s722_k_perp_from_the_proof_is_stable_with_the_camera() {
    // K⊥ of Proposition 1 (L7200, k side restored; control::aperture) instead of the thesis's
    // K⊥ = 0. Documented outcome: stable (bounded M1, no neighbour lost, no WAITING), but it
    // moves the UAVs sideways along r_c⊥ as well: the transients during a leader move are
    // larger (M1 max 0.44–0.55 m vs 0.30–0.50 m) and the square does not re-converge within the
    // pauses. In the point-mass analysis of control::aperture (small perturbations, no noise) it
    // does converge, ≈ 4× slower than K⊥ = 0; from the larger post-move distortions with the
    // camera it settles far slower still (not diagnosed further; see the issue report).
    // On the set-up in which §7.2.2 holds (quiet camera, delay compensation; see above).
    let quiet = [QUIET_CAMERA, "estimation.tracker.compensate_delay=true"];
    let cfg = load_scenario(
        "s722_fov_camera",
        &[quiet[0], quiet[1], "control.k_perp=proof"],
    );
    let zero = load_scenario("s722_fov_camera", &quiet);
    for seed in 0..4u64 {
        let r = fov_run(&cfg, seed);
        let z = fov_run(&zero, seed);
        eprintln!(
            "K⊥=proof seed {seed}: moves {}, M1 max {:.2} (K⊥=0: {:.2}), lost {}, pauses {:?}",
            r.moves,
            r.m1_max,
            z.m1_max,
            r.lost,
            r.pauses_text()
        );
        assert_eq!(r.lost, 0, "seed {seed}: a neighbour was lost");
        assert!(r.waiting_at_end.is_empty());
        // Bounded: M1 < 0.8 m (half the edge) throughout.
        assert!(r.m1_max < 0.8, "seed {seed}: M1 max {:.2}", r.m1_max);
        assert!(!r.pauses.is_empty(), "seed {seed}: no completed move");
        // It does not re-converge within the pauses as K⊥ = 0 does (pause-end M1 up to 0.32 m and
        // |α − α_d| up to 13° when written; with 30 s pauses still 0.22 m): the bound here is
        // boundedness, M1 < 0.4 m at every pause end, not convergence.
        for (k, &(m1, _, _, _)) in r.pauses.iter().enumerate() {
            assert!(m1 < 0.4, "seed {seed} pause {k}: M1 {m1:.3} m");
        }
    }
}

/// (M1 time mean after the steer command, goals reached, worst centre-estimate error [m],
/// (worst, mean) |heading-estimate error| while translating [deg]).
fn steer_run(cfg: &ScenarioConfig, seed: u64) -> (f64, usize, f64, (f64, f64)) {
    let mut sim = Simulation::new(cfg, seed).unwrap();
    let (mut sum, mut n, mut est_err) = (0.0, 0, 0.0f64);
    let (mut h_max, mut h_sum, mut h_n) = (0.0f64, 0.0, 0usize);
    while !sim.finished() {
        sim.step().unwrap();
        if sim.events().iter().any(|e| e.what == "steer") {
            sum += sim.true_m1();
            n += 1;
            if cfg.steering.mode == engine::config::SteeringMode::VirtualStructure {
                let c = centroid(&sim);
                let (ce, _, he) = sim.external_estimate().unwrap();
                est_err = est_err.max((ce - c).xy().norm());
                // True formation heading: the rotation that best maps the desired positions (F)
                // onto the true ones about their centroids (2-D Procrustes).
                let spec = sim.spec();
                let (mut sc, mut cc) = (0.0, 0.0);
                for (i, st) in sim.states().iter().enumerate() {
                    let (p, q) = (spec.pos_f[i], (st.pos_w - c).xy());
                    sc += p.x * q.y - p.y * q.x;
                    cc += p.dot(&q);
                }
                let ext = sim.external().unwrap();
                if ext.mode()
                    == engine::control::steering::external::algorithm2::SteerMode::Translate
                {
                    let e = engine::math::wrap_pi(he - sc.atan2(cc)).abs().to_degrees();
                    h_max = h_max.max(e);
                    h_sum += e;
                    h_n += 1;
                }
            }
        }
    }
    (
        sum / n.max(1) as f64,
        sim.external().map_or(0, |e| e.goal_index()),
        est_err,
        (h_max, h_sum / h_n.max(1) as f64),
    )
}

#[test]
fn s723_virtual_structure_at_1_mps_beats_leader_follower_at_half_the_speed() {
    for seed in 0..3 {
        let (vs, goals, est, (h_max, h_mean)) =
            steer_run(&load_scenario("s723_virtual_structure_ir", &[]), seed);
        let (lf, _, _, _) = steer_run(
            &load_scenario(
                "s723_virtual_structure_ir",
                &[
                    "steering.mode=leader_follower",
                    "steering.external.v_max_mps=0.5",
                ],
            ),
            seed,
        );
        eprintln!(
            "s723 seed {seed}: M1 mean VS {vs:.3} m, LF {lf:.3} m; goals {goals}; centre est err \
             max {est:.3} m; heading est err while translating max {h_max:.1}° mean {h_mean:.1}°"
        );
        assert!(
            vs < 0.7 * lf,
            "seed {seed}: VS M1 mean {vs:.3} vs LF {lf:.3}"
        );
        assert!(goals >= 3, "seed {seed}: VS reached {goals} goals");
        // The external system measures the exact mean position (L10136): its KF follows it.
        assert!(est < 0.1, "seed {seed}: centre estimate off by {est:.3} m");
        // Heading (Eq 5.32 + 1 s low-pass) against the true formation heading (Procrustes fit),
        // while translating. Bound [documented, NOT a thesis-level result]: mean < 15°, worst
        // < 30° (measured with the IR system, seeds 0–2: means 3.2–9.7°, worst 14.8–15.3°; earlier
        // versions 4.5–13.4°, worst 8–23°; Fig 7.18
        // shows a closer track). 5.32 attributes any angle between the formation's velocity and
        // the command to the heading, so every transient of the UAVs' velocity response reads
        // as heading error: separated from the other explanation on record (the UAVs' own
        // motion frame) in `eq_5_32_heading_error_comes_from_velocity_transients_not_from_the_
        // uavs_motion_frame` — small in cruise (1.8–4.6°), large at the start of a translation
        // and in the approach to a goal.
        assert!(
            h_mean < 15.0 && h_max < 30.0,
            "seed {seed}: heading estimate error mean {h_mean:.1}°, max {h_max:.1}°"
        );
    }
}

#[test]
fn virtual_structure_with_a_lossy_link_degrades_gracefully() {
    for seed in 0..2 {
        let cfg = load_scenario(
            "s723_virtual_structure_ir",
            &["steering.link.loss=0.3", "steering.link.delay_s=0.1"],
        );
        let r = run_scenario(&cfg, seed, &RunOptions::default())
            .run
            .unwrap();
        assert_eq!(r.status.as_str(), "ok");
        assert!(!r.broke, "seed {seed}: the link alone broke the formation");
        let (_, goals, _, _) = steer_run(&cfg, seed);
        assert!(
            goals >= 1,
            "seed {seed}: the formation stopped following the commands"
        );
        // A dead link holds the formation in place.
        let cfg = load_scenario("s723_virtual_structure_ir", &["steering.link.loss=1.0"]);
        let mut sim = Simulation::new(&cfg, seed).unwrap();
        while !sim.finished() {
            sim.step().unwrap();
        }
        let c = centroid(&sim);
        assert!(
            c.xy().norm() < 1.0,
            "seed {seed}: moved to {c:?} without commands"
        );
    }
}

/// Mean |error| [deg] of the Eq 5.32 heading estimate ψ̂_f and of the raw 5.32 reading with the
/// true velocity, ψ_vel = ∠v − ∠u_vfh (v the UAVs' mean true velocity), against the shape's true
/// orientation ψ_shape (2-D Procrustes of the UAV positions onto F), over one phase of
/// Algorithm 2's translations.
#[derive(Debug, Default, Clone, Copy)]
struct HeadingPhase {
    /// Σ |ψ̂_f − ψ_shape| and its steps.
    est: (f64, usize),
    /// Σ |ψ_vel − ψ_shape| over the steps where 5.32 reads (|v|, |u_vfh| > 0.15 m/s), and steps.
    vel: (f64, usize),
}

impl HeadingPhase {
    fn est(&self) -> f64 {
        self.est.0 / self.est.1.max(1) as f64
    }
    fn vel(&self) -> f64 {
        self.vel.0 / self.vel.1.max(1) as f64
    }
}

/// Eq 5.32 in one virtual-structure run, split by the explanations on record.
#[derive(Debug, Default)]
struct HeadingRun {
    /// The first 1.5 s of each translation (ψ̂_f carried over from the rotation before it, dead
    /// reckoned with the issued u_wfz).
    start: HeadingPhase,
    /// Cruise: later, with |u_vfh| ≥ 0.9 v_max (a steady command).
    cruise: HeadingPhase,
    /// Approach: later, with |u_vfh| < 0.9 v_max (the command shrinking towards the goal; the
    /// velocity lags it).
    approach: HeadingPhase,
    /// Mean |ψ_motion − ψ_shape| while translating, ψ_motion the circular mean of the UAVs' own
    /// F_x estimates (yaw_i + angle of Î_Fx in L_i, Eq 5.28): the frame they execute u_vfh in.
    motion_vs_shape: f64,
    /// (mean, max) |ψ̂_f − ψ_shape| over every translating step [deg].
    all: (f64, f64),
}

fn heading_run(cfg: &ScenarioConfig, seed: u64) -> HeadingRun {
    use engine::control::steering::external::algorithm2::SteerMode;
    let v_max = cfg.steering.external.v_max_mps;
    let mut sim = Simulation::new(cfg, seed).unwrap();
    let mut r = HeadingRun::default();
    let (mut n, mut since_translate) = (0usize, 0.0);
    let deg = |a: f64| engine::math::wrap_pi(a).abs().to_degrees();
    while !sim.finished() {
        sim.step().unwrap();
        let Some(ext) = sim.external() else { break };
        let translating = ext.mode() == SteerMode::Translate;
        since_translate = if translating {
            since_translate + sim.dt_ctrl()
        } else {
            0.0
        };
        if !translating || !sim.events().iter().any(|e| e.what == "steer") {
            continue;
        }
        let s = sim.states();
        let c = centroid(&sim);
        let spec = sim.spec();
        let (mut sc, mut cc, mut ms, mut mc) = (0.0, 0.0, 0.0, 0.0);
        let mut v = nalgebra::Vector2::zeros();
        for (i, st) in s.iter().enumerate() {
            let (p, q) = (spec.pos_f[i], (st.pos_w - c).xy());
            sc += p.x * q.y - p.y * q.x;
            cc += p.dot(&q);
            let m = engine::math::yaw(&st.q_wb) + sim.vehicles()[i].vs_interp.fx_angle_l;
            ms += m.sin();
            mc += m.cos();
            v += st.vel_w.xy() / s.len() as f64;
        }
        let shape = sc.atan2(cc);
        let (_, _, he) = sim.external_estimate().unwrap();
        let u = ext.last_command().u_vfh();
        let e = deg(he - shape);
        let ph = if since_translate < 1.5 {
            &mut r.start
        } else if u.norm() >= 0.9 * v_max {
            &mut r.cruise
        } else {
            &mut r.approach
        };
        ph.est = (ph.est.0 + e, ph.est.1 + 1);
        if v.norm() > 0.15 && u.norm() > 0.15 {
            let ev = deg(v.y.atan2(v.x) - u.y.atan2(u.x) - shape);
            ph.vel = (ph.vel.0 + ev, ph.vel.1 + 1);
        }
        r.motion_vs_shape += deg(ms.atan2(mc) - shape);
        r.all = (r.all.0 + e, r.all.1.max(e));
        n += 1;
    }
    r.motion_vs_shape /= n.max(1) as f64;
    r.all.0 /= n.max(1) as f64;
    r
}

#[test]
fn eq_5_32_heading_error_comes_from_velocity_transients_not_from_the_uavs_motion_frame() {
    // Two explanations on record for the Eq 5.32 heading error against the shape (s723 test):
    // (a) velocity transients — 5.32 reads ψ_f = ∠v − ∠u_vfh, which assumes the formation
    // executes the command at once; (b) ψ̂_f follows the motion frame that the UAVs' own Î_Fx
    // estimates (Eq 5.28) set, not the shape. They are separated by (b)'s own quantity,
    // |ψ_motion − ψ_shape|, and by splitting each translation into its start (first 1.5 s, ψ̂_f
    // carried over from the rotation before it), the cruise (|u_vfh| ≥ 0.9 v_max, a steady
    // command) and the approach (the command shrinking towards the goal, the velocity lagging;
    // below 0.15 m/s 5.32 stops reading and ψ̂_f is held). Measured when written (IR, seeds
    // 0–5): |ψ_motion − ψ_shape| 0.06°; |ψ̂_f − ψ_shape| start 4.5–7.0°, cruise 1.8–4.6°,
    // approach 2.3–11.4° (the raw reading with the true velocity: start 4.6–13.4°, cruise
    // 1.8–4.3°, approach 3.1–5.6°). With the ideal sensor: the same pattern (cruise 2.9–4.3°,
    // motion frame 0.12° off), so it is not the IR noise either. So (b) is refuted and (a)
    // holds: the error is the printed law's during acceleration and deceleration (and the
    // held estimate after them), not a defect (docs/MODEL.md §9 item 3).
    let cfg = load_scenario("s723_virtual_structure_ir", &[]);
    let (mut start, mut cruise, mut approach) = (0.0, 0.0, 0.0);
    let seeds = 0..6u64;
    for seed in seeds.clone() {
        let r = heading_run(&cfg, seed);
        eprintln!(
            "5.32 seed {seed}: |ψ̂ − ψ_shape| start {:.1}° cruise {:.1}° approach {:.1}° (raw \
             reading {:.1}° / {:.1}° / {:.1}°), |ψ_motion − ψ_shape| {:.2}°, all mean {:.1}° max \
             {:.1}°",
            r.start.est(),
            r.cruise.est(),
            r.approach.est(),
            r.start.vel(),
            r.cruise.vel(),
            r.approach.vel(),
            r.motion_vs_shape,
            r.all.0,
            r.all.1
        );
        assert!(r.cruise.est.1 > 50 && r.start.est.1 > 50 && r.approach.est.1 > 50);
        // (b): the UAVs' motion frame is the shape's within 0.5° (the error is ≥ 4° on average).
        assert!(
            r.motion_vs_shape < 0.5,
            "seed {seed}: motion frame {:.2}° off the shape",
            r.motion_vs_shape
        );
        // (a): with a steady command the estimate is within 5° of the shape, and closer than
        // at the start of the translation, after the rotation's transient.
        assert!(
            r.cruise.est() < 5.0 && r.cruise.est() < r.start.est(),
            "seed {seed}: cruise {:.1}° vs start {:.1}°",
            r.cruise.est(),
            r.start.est()
        );
        start += r.start.est();
        cruise += r.cruise.est();
        approach += r.approach.est();
    }
    let k = seeds.count() as f64;
    let (start, cruise, approach) = (start / k, cruise / k, approach / k);
    eprintln!(
        "5.32 mean over seeds: start {start:.1}°, cruise {cruise:.1}°, approach {approach:.1}°"
    );
    // Pooled over the seeds, both transient phases are worse than the cruise by ≥ 1.5×.
    assert!(
        start > 1.5 * cruise && approach > 1.5 * cruise,
        "start {start:.1}°, cruise {cruise:.1}°, approach {approach:.1}°"
    );
}
