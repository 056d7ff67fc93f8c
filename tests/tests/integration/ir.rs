//! The IR system in closed loop (MODEL §6: four UAVs with `sensor.kind = "ir"` hold the square
//! about as well as with the ideal sensor): the same scenario and seeds flown with the ideal
//! sensor and with the IR system, M1 compared after convergence.

use engine::config::{ScenarioConfig, SensorKind, Shape};
use engine::sim::Simulation;
use experiments::metrics::MetricsAccumulator;
use formation_tests::load_scenario;

fn square(kind: SensorKind) -> ScenarioConfig {
    let mut c = ScenarioConfig {
        name: format!("test-square-{kind:?}").to_lowercase(),
        ..Default::default()
    };
    c.formation.n_uav = 4;
    c.formation.shape = Shape::Square;
    c.sim.duration_s = 30.0;
    c.sensor.kind = kind;
    c
}

/// (mean, max) of M1 over the last 12 s, the rate of delivered measurements per designed
/// neighbour [Hz], and the wall time [s].
fn fly(cfg: &ScenarioConfig, seed: u64) -> (f64, f64, f64, f64) {
    let mut sim = Simulation::new(cfg, seed).expect("valid");
    let mut m = MetricsAccumulator::new(&sim);
    let (mut sum, mut n, mut max) = (0.0, 0, 0.0f64);
    let wall = std::time::Instant::now();
    let mut delivered0 = 0;
    let t_tail = cfg.sim.duration_s - 12.0;
    while !sim.finished() {
        sim.step().expect("no divergence");
        m.sample(&sim);
        if (sim.t_s() - t_tail).abs() < 1e-9 {
            delivered0 = sim.vehicles().iter().map(|v| v.delivered).sum::<u64>();
        }
        if sim.t_s() > t_tail {
            let x = m.instantaneous_m1(&sim);
            sum += x;
            n += 1;
            max = max.max(x);
        }
    }
    let delivered = sim.vehicles().iter().map(|v| v.delivered).sum::<u64>() - delivered0;
    // Complete graph of 4: 12 directed edges.
    let rate = delivered as f64 / 12.0 / 12.0;
    (sum / n as f64, max, rate, wall.elapsed().as_secs_f64())
}

#[test]
fn four_uavs_hold_the_square_with_ir_about_as_well_as_with_the_ideal_sensor() {
    // Documented bound: over the last 12 s of a 30 s flight (5 % thrust noise), the IR
    // formation's mean M1 is within 3 cm of the ideal sensor's and below 8 cm, its max below
    // 20 cm; and it receives ≈ 83 Hz of measurements per neighbour.
    let (mut ideal_mean, mut ir_mean) = (0.0, 0.0);
    for seed in 0..3 {
        let (mi, xi, _, wi) = fly(&square(SensorKind::Ideal), seed);
        let (mr, xr, rate, wr) = fly(&square(SensorKind::Ir), seed);
        println!(
            "seed {seed}: M1 mean/max ideal {mi:.4}/{xi:.4} m, IR {mr:.4}/{xr:.4} m; IR rate \
             {rate:.1} Hz per neighbour; wall {wi:.2} s vs {wr:.2} s for 30 s"
        );
        assert!(
            mr < 0.08 && xr < 0.20,
            "seed {seed}: IR M1 mean {mr:.3} max {xr:.3}"
        );
        assert!(
            (78.0..=84.0).contains(&rate),
            "seed {seed}: rate {rate:.1} Hz"
        );
        ideal_mean += mi / 3.0;
        ir_mean += mr / 3.0;
    }
    println!("mean M1 over seeds: ideal {ideal_mean:.4} m, IR {ir_mean:.4} m");
    assert!(
        ir_mean < ideal_mean + 0.03,
        "IR {ir_mean:.4} vs ideal {ideal_mean:.4}"
    );
}

/// The bundled Table 7.2 scenario with a reduced grid (every bearing section including the
/// damaged one, ranges 0.8–3 m and 4 m, elevations 0–75°, two marker yaws).
fn table7_2_cfg(mode: &str) -> ScenarioConfig {
    let mut cfg = load_scenario(
        "s712_ir_characterization",
        &[&format!("characterization.mode={mode}")],
    );
    let ch = cfg.characterization.as_mut().unwrap();
    ch.ranges_m = vec![0.8, 1.5, 2.2, 3.0, 4.0];
    ch.bearings_deg = (0..8)
        .map(|k| k as f64 * 45.0 + 10.0)
        .chain([225.0])
        .collect();
    ch.elevations_deg = vec![0.0, 30.0, 60.0, 75.0];
    ch.target_yaw_deg = vec![0.0, 135.0];
    ch.dwell_s = 0.4;
    if mode == "moving" {
        cfg.sim.duration_s = 30.0;
        let ch = cfg.characterization.as_mut().unwrap();
        ch.moving_speed_mps = 0.4;
        ch.moving_turn_dps = 12.0; // a full 360° turn in 30 s
    }
    cfg
}

fn rows_of(c: &experiments::characterize::Characterization) -> Vec<analysis::ir_table::MeasRow> {
    c.rows
        .iter()
        .map(|r| analysis::ir_table::MeasRow {
            pose: r.pose,
            t_s: r.t_s,
            detected: r.detected,
            true_range_m: r.true_range_m,
            true_bearing_deg: r.true_bearing_deg,
            true_elevation_deg: r.true_elevation_deg,
            err_range_m: r.err_range_m,
            err_bearing_deg: r.err_bearing_deg,
            err_elevation_deg: r.err_elevation_deg,
            err_rel_yaw_deg: r.err_rel_yaw_deg,
            err_pos_m: r.err_pos_m,
            err_vel_mps: r.err_vel_mps,
            latency_s: r.latency_s,
        })
        .collect()
}

#[test]
fn table_7_2_bounds_hold_on_a_reduced_characterisation() {
    use analysis::ir_table::{render, summary, table7_2};
    let st = experiments::characterize::characterize(&table7_2_cfg("static"), 0, "t72s").unwrap();
    let mv = experiments::characterize::characterize(&table7_2_cfg("moving"), 0, "t72m").unwrap();
    let mut rows = rows_of(&st);
    rows.extend(rows_of(&mv));
    // 0.1 s of each pose (8 reports) are ID acquisition and EKF start-up.
    let t = table7_2(&rows, 0.1);
    println!("{}", render(&t));
    let s = summary(&t, 3.0);
    // Table 7.2 bounds on the 99.7 % quantile per static position, ranges ≤ 3 m;
    // bearing and static attitude at elevations ≤ 30° (analysis::ir_table explains why).
    assert!(
        s.detected_min > 0.99,
        "every pose ≤ 3 m detected: {}",
        s.detected_min
    );
    assert!(s.range_q997_m < 0.20, "range {:.3} m", s.range_q997_m);
    assert!(
        s.range_q997_rel <= 0.10,
        "range {:.1} %",
        100.0 * s.range_q997_rel
    );
    assert!(
        s.bearing_q997_deg < 5.0,
        "bearing {:.2}°",
        s.bearing_q997_deg
    );
    assert!(
        s.bearing_damaged_q997_deg <= 15.0,
        "damaged bearing {:.2}°",
        s.bearing_damaged_q997_deg
    );
    assert!(
        s.elevation_q997_deg < 10.0,
        "elevation {:.2}°",
        s.elevation_q997_deg
    );
    assert!(
        s.attitude_mean_deg <= 10.0 && s.attitude_q997_deg < 23.5,
        "attitude {s:?}"
    );
    assert!(
        t.moving_attitude.mean <= 10.0 && t.moving_attitude_max_deg < 23.5,
        "moving attitude {:?} max {}",
        t.moving_attitude,
        t.moving_attitude_max_deg
    );
    assert!(
        (80.0..=83.5).contains(&s.rate_min_hz),
        "rate {:.1} Hz",
        s.rate_min_hz
    );
    assert!(t.latency_s < 0.05, "latency {} s", t.latency_s);
    assert!(
        t.moving_velocity.q997 < 0.4,
        "velocity {:?}",
        t.moving_velocity
    );
    // Still measured at 4 m ("reliable up to 4 m", L9676).
    let at4: Vec<_> = t.poses.iter().filter(|p| p.range_m > 3.9).collect();
    let det4 = at4.iter().map(|p| p.detected_frac).sum::<f64>() / at4.len() as f64;
    assert!(det4 > 0.9, "detected at 4 m: {det4:.2}");
}

#[test]
fn static_dwells_do_not_start_in_the_mirrored_attitude_minimum() {
    // The Fig 5.15 initialisation guesses ψ_ij from "the strongest beacon faces the observer";
    // on the 90°-symmetric marker a wrong guess is a mirrored minimum the EKF keeps for the whole
    // dwell. Each quarter-turn is fitted to the first report by the iterated update and the best
    // fit kept: none of the full bundled grid's 1728 dwells starts flipped (the Fig 5.15 guess
    // alone gave 5 %, 265 of 5184 dwells over 3 seeds; each quarter-turn refined by three
    // sequential passes 5 of 5184; the iterated fit 0 of 5184).
    let cfg = load_scenario(
        "s712_ir_characterization",
        &["characterization.mode=static"],
    );
    let c = experiments::characterize::characterize(&cfg, 0, "mirror").unwrap();
    let mut first: std::collections::BTreeMap<i64, f64> = Default::default();
    for r in c.rows.iter().filter(|r| r.detected) {
        if let Some(e) = r.err_rel_yaw_deg {
            first.entry(r.pose).or_insert(e);
        }
    }
    let flipped: Vec<_> = first.iter().filter(|(_, e)| **e > 45.0).collect();
    eprintln!(
        "dwells {} starting > 45° off: {}",
        first.len(),
        flipped.len()
    );
    let dwells: std::collections::BTreeSet<i64> = c.rows.iter().map(|r| r.pose).collect();
    assert_eq!(first.len(), dwells.len(), "every dwell outputs an attitude");
    assert!(
        flipped.is_empty(),
        "dwells (pose, first |Δψ| [deg]) starting > 45° off: {flipped:?}"
    );
}

/// Scenario 1's lattice with `n` UAVs for `duration_s`, extra `sets`: the IR sensor's counters
/// when all UAVs first operate and at the end, and its report rate [Hz].
fn channel_flight(
    n: usize,
    duration_s: f64,
    sets: &[&str],
) -> (
    engine::sensors::ir::IrStats,
    engine::sensors::ir::IrStats,
    f64,
) {
    let mut all = vec![
        format!("formation.n_uav={n}"),
        format!("sim.duration_s={duration_s}"),
    ];
    all.extend(sets.iter().map(|s| s.to_string()));
    let sets: Vec<&str> = all.iter().map(String::as_str).collect();
    let cfg = load_scenario("s724_scenario1", &sets);
    let mut sim = Simulation::new(&cfg, 0).expect("valid");
    let ir = |sim: &Simulation| match sim.sensor() {
        engine::sim::SensorSystem::Ir(s) => (s.stats(), s.report_rate_hz()),
        _ => panic!("an IR scenario"),
    };
    let mut at_operate = None;
    while !sim.finished() {
        sim.step().expect("no divergence");
        if at_operate.is_none() && sim.all_have_operated() {
            at_operate = Some(ir(&sim).0);
        }
    }
    let (end, rate) = ir(&sim);
    (at_operate.expect("operated"), end, rate)
}

#[test]
fn up_to_six_uavs_the_adaptive_channel_is_the_thesis_a_priori_tdma() {
    // The thesis's 7 super-slots hold every marker of a formation of ≤ 6 (+ spare): the
    // a-priori schedule never collides, nothing changes, every designed neighbour in range is
    // heard in every report, at Eq 5.19's 83.3 Hz.
    for n in [3, 6] {
        let (_, end, rate) = channel_flight(n, 12.0, &[]);
        assert!((rate - 83.333).abs() < 0.01, "{rate}");
        assert_eq!(
            (
                end.slot_collisions,
                end.slot_changes,
                end.code_changes,
                end.unheard,
                end.code_clashes
            ),
            (0, 0, 0, 0, 0),
            "n {n}: {end:?}"
        );
        assert!(end.heard > 0 && end.settled_s.is_none(), "{end:?}");
    }
}

#[test]
fn eight_uavs_overflow_the_thesis_channel_but_fit_a_larger_one() {
    // 8 markers within range of each other, 7 super-slots: some designed neighbour goes unheard.
    let (_, end, _) = channel_flight(8, 8.0, &[]);
    assert!(end.unheard > 0 && end.slot_collisions > 0, "{end:?}");
    // 16 super-slots (N_s = 128) and 16 code sets: nothing lost, at 1/(128·20·10 µs) Hz.
    let (_, end, rate) = channel_flight(
        8,
        8.0,
        &["sensor.ir.channel.slots=128", "sensor.ir.ids.codes=64"],
    );
    assert!((rate - 1.0 / (128.0 * 20.0 * 10e-6)).abs() < 1e-9, "{rate}");
    assert_eq!((end.unheard, end.slot_collisions), (0, 0), "{end:?}");
}

#[test]
fn a_fifty_uav_lattice_channel_converges_before_operate_and_never_collides_after() {
    // 64 super-slots and 64 code sets (256 codes at d_min 2) for a 1.7 m lattice of 50 whose
    // receivers hear up to ~36 markers within the ≈ 5.4 m interference range.
    let sets = [
        "sensor.ir.channel.slots=512",
        "sensor.ir.ids.d_min=2",
        "sensor.ir.ids.codes=256",
    ];
    let (op, end, rate) = channel_flight(50, 10.0, &sets);
    assert!(rate < 10.0, "{rate} Hz: far below 83 Hz");
    assert!(
        op.settled_s.is_none_or(|t| t < 3.0),
        "settled before operate: {op:?}"
    );
    assert_eq!(
        (
            end.slot_collisions,
            end.slot_changes,
            end.unheard,
            end.code_clashes
        ),
        (
            op.slot_collisions,
            op.slot_changes,
            op.unheard,
            op.code_clashes
        ),
        "nothing collides, changes or is lost after operate: {op:?} → {end:?}"
    );
    assert!(end.heard > op.heard);
}

/// Issue 24: one word sizes the IR channel for a large formation. `slots = "auto"` on
/// s724_scenario1 grown to 100 UAVs resolves to the channel the notes ask for (64 super-slots,
/// 64 code sets of 4 at d_min 2, the known-offset centre estimate), and no note is left; the
/// same word at the thesis's sizes resolves to the thesis's channel (the same run id, so the
/// same outputs); an explicit channel too small keeps its note.
#[test]
fn one_word_sizes_the_ir_channel_and_keeps_the_thesis_channel_at_its_sizes() {
    use engine::auto::OrAuto;
    use engine::control::steering::CentreEstimate;
    let big = ["formation.n_uav=100", "sensor.ir.channel.slots=auto"];
    let c = load_scenario("s724_scenario1", &big);
    assert_eq!(c.sensor.ir.channel.slots, OrAuto::Fixed(512));
    assert_eq!(c.sensor.ir.ids.codes, OrAuto::Fixed(256));
    assert_eq!(c.sensor.ir.ids.d_min, OrAuto::Fixed(2));
    assert_eq!(c.steering.centre_estimate, CentreEstimate::Exact);
    assert!(
        engine::sim::advisories(&c).is_empty(),
        "{:?}",
        engine::sim::advisories(&c)
    );
    let without = load_scenario("s724_scenario1", &["formation.n_uav=100"]);
    let notes = engine::sim::advisories(&without);
    assert_eq!(notes.len(), 2, "{notes:?}");
    assert!(notes[0].contains("sensor.ir.channel.slots"), "{}", notes[0]);
    let explicit = load_scenario(
        "s724_scenario1",
        &["formation.n_uav=100", "sensor.ir.channel.slots=120"],
    );
    let notes = engine::sim::advisories(&explicit);
    assert!(
        notes.iter().any(|n| n.contains("15 super-slots")),
        "{notes:?}"
    );
    for n in 2..=6 {
        let set = format!("formation.n_uav={n}");
        let thesis = load_scenario("s724_scenario1", &[&set]);
        let auto = load_scenario("s724_scenario1", &[&set, "sensor.ir.channel.slots=auto"]);
        assert_eq!(thesis, auto, "N = {n}");
        assert_eq!(
            experiments::runid::run_id(&thesis, 3),
            experiments::runid::run_id(&auto, 3)
        );
        assert_eq!(thesis.sensor.ir.channel.slots, OrAuto::Fixed(60));
        assert_eq!(thesis.steering.centre_estimate, CentreEstimate::Printed);
    }
}

/// The one-word 100-UAV IR run flies Scenario 1's whole script without breaking (measured:
/// M1 mean 0.30 m, no contact, seed 0); about a minute of CPU, so not in CI.
#[test]
#[ignore = "100 UAVs on IR for 120 s"]
fn one_word_100_uav_ir_run_flies() {
    let c = load_scenario(
        "s724_scenario1",
        &["formation.n_uav=100", "sensor.ir.channel.slots=auto"],
    );
    let rec = experiments::runner::run_scenario(&c, 0, &Default::default());
    let row = rec.run.expect("a row");
    assert_eq!(row.status.as_str(), "ok", "{:?}", row.error);
    assert!(!row.broke, "broke at {:?}", row.time_to_break_s);
    assert!(row.m1_mean_m < 0.5, "M1 mean {}", row.m1_mean_m);
}
