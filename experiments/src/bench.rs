//! Throughput measurement behind `formation bench`: vehicle-steps per second per core for
//! (a) N hovering vehicles under attitude control at 1 kHz with no sensing — the workload other
//! simulators publish — and (b) the full onboard stack with the ideal sensor.
//!
//! The wall-clock timing lives here, outside the engine (which does no I/O and reads no clock).

use engine::autopilot::{AttitudeCommand, Autopilot};
use engine::config::{GraphKind, ScenarioConfig, Shape, StartKind};
use engine::dynamics::{self, PropellerNoise, QuadState};
use engine::math::tilt_fast;
use engine::rng::{Purpose, stream};
use engine::sim::Simulation;
use nalgebra::Vector3;
use std::time::Instant;

/// Which workload.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchKind {
    /// Dynamics + attitude loop + mixer + held thrust noise at 1 kHz; no sensing.
    AttitudeOnly,
    /// The whole stack (self sensors, KF, tracker, formation law, auto-pilot) with the ideal sensor.
    FullStack,
}

/// One measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BenchResult {
    /// Vehicles.
    pub n: usize,
    /// Physics steps × vehicles per wall second.
    pub vehicle_steps_per_s: f64,
    /// Simulated seconds per wall second.
    pub real_time_factor: f64,
    /// Simulated seconds.
    pub sim_s: f64,
    /// Wall seconds.
    pub wall_s: f64,
}

/// Runs `kind` with `n` vehicles for `seconds` of simulated time (single thread), so the work is
/// the same on every machine and only the wall time varies.
pub fn run(kind: BenchKind, n: usize, seconds: f64) -> BenchResult {
    match kind {
        BenchKind::AttitudeOnly => attitude_only(n, seconds),
        BenchKind::FullStack => full_stack(n, seconds),
    }
}

/// Workload (a): dynamics, attitude loop, mixer and held thrust noise only.
fn attitude_only(n: usize, seconds: f64) -> BenchResult {
    let cfg = ScenarioConfig::default();
    let qp = cfg.vehicle.clone();
    let ap = Autopilot::new(&cfg.autopilot, &qp);
    let mut states: Vec<QuadState> = (0..n)
        .map(|i| QuadState::at_rest(Vector3::new(i as f64, 0.0, 1.0), 0.0))
        .collect();
    for s in &mut states {
        s.rotor_omega = [(qp.hover_thrust_n() / (4.0 * qp.thrust_coeff)).sqrt(); 4];
    }
    let mut noise: Vec<PropellerNoise> = (0..n).map(|_| PropellerNoise::new(0.05, 0.02)).collect();
    let mut rngs: Vec<_> = (0..n)
        .map(|i| stream(0, i as u32, Purpose::ThrustNoise))
        .collect();
    let cmd = AttitudeCommand {
        thrust_n: qp.hover_thrust_n(),
        phi_d: 0.0,
        theta_d: 0.0,
        yaw_rate_d: 0.0,
    };
    let dt = 1e-3;
    let consts = dynamics::StepConsts::new(&qp, dt);
    let zero = Vector3::zeros();
    let start = Instant::now();
    let mut steps: u64 = 0;
    let total = (seconds / dt).ceil() as u64;
    while steps < total {
        for _ in 0..1000.min(total - steps) {
            let t = steps as f64 * dt;
            for i in 0..n {
                let st = &mut states[i];
                let (phi, theta) = tilt_fast(&st.q_wb);
                let omega = ap.inner_step(&cmd, phi, theta, &st.omega_b);
                let f = noise[i].factors(t, &mut rngs[i]);
                dynamics::step_with(&qp, &consts, st, &omega, &f, &zero);
            }
            steps += 1;
        }
    }
    std::hint::black_box(&states);
    let wall = start.elapsed().as_secs_f64();
    let sim = steps as f64 * dt;
    BenchResult {
        n,
        vehicle_steps_per_s: (steps * n as u64) as f64 / wall,
        real_time_factor: sim / wall,
        sim_s: sim,
        wall_s: wall,
    }
}

/// Workload (b): [`Simulation::step`] in formation flight, after take-off.
fn full_stack(n: usize, seconds: f64) -> BenchResult {
    let mut cfg = ScenarioConfig::default();
    cfg.formation.n_uav = n;
    cfg.formation.start = StartKind::Formation;
    // Beyond six UAVs a complete graph is neither what the thesis designs nor what a 3 m sensor
    // could keep (it is refused): large benches fly the filled hexagonal patch on its
    // nearest-neighbour lattice (≤ 6 designed neighbours, ≈ 12 UAVs within 3 m), the dense
    // neighbourhood a large formation has.
    if n > 6 {
        cfg.formation.shape = Shape::Hexagon;
        cfg.formation.graph = GraphKind::Nearest;
        cfg.formation.edge_m = 1.7;
    }
    cfg.sim.duration_s = 1.0e6;
    let mut sim = Simulation::new(&cfg, 0).expect("bench config is valid");
    // Skip take-off so the measurement is of formation flight.
    while sim.t_s() < 8.0 {
        sim.step().expect("bench run diverged");
    }
    let s0 = sim.physics_steps();
    let start = Instant::now();
    let t_end = sim.t_s() + seconds;
    while sim.t_s() < t_end - 1e-9 {
        sim.step().expect("bench run diverged");
    }
    let wall = start.elapsed().as_secs_f64();
    let steps = sim.physics_steps() - s0;
    let sim_s = steps as f64 / cfg.sim.physics_hz as f64;
    BenchResult {
        n,
        vehicle_steps_per_s: (steps * n as u64) as f64 / wall,
        real_time_factor: sim_s / wall,
        sim_s,
        wall_s: wall,
    }
}
