//! The IR system in closed loop (issue 4, "four UAVs with `sensor.kind = "ir"` hold the square
//! about as well as with the ideal sensor"): the same scenario and seeds flown with the ideal
//! sensor and with the IR system, M1 compared after convergence.

use engine::config::{ScenarioConfig, SensorKind, Shape};
use engine::sim::Simulation;
use experiments::metrics::MetricsAccumulator;

fn square(kind: SensorKind) -> ScenarioConfig {
    let mut c = ScenarioConfig::default();
    c.name = format!("test-square-{kind:?}").to_lowercase();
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
