//! Per-vehicle-step cost of the physics (Eq 3.6 step + held thrust noise) and of the inner loop
//! (Eq 4.1 attitude PD + mixer) at a hover with small perturbations. Seeded, deterministic.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use engine::autopilot::{AttitudeCommand, Autopilot, AutopilotConfig};
use engine::dynamics::{self, PropellerNoise, QuadState, QuadrotorConfig};
use engine::rng::{Purpose, stream};
use nalgebra::Vector3;
use std::hint::black_box;

const DT: f64 = 1e-3;

/// Roll and pitch as the simulation's inner-loop AHRS computes them.
#[inline]
fn roll_pitch(s: &QuadState) -> (f64, f64) {
    engine::math::tilt_fast(&s.q_wb)
}

fn hover_state(qp: &QuadrotorConfig, i: usize) -> QuadState {
    let mut s = QuadState::at_rest(Vector3::new(i as f64, 0.0, 1.0), 0.1 * i as f64);
    s.rotor_omega = [qp.hover_omega_rads(); 4];
    s.omega_b = Vector3::new(0.01, -0.02, 0.03);
    s
}

/// Advances the bench clock by one physics step; past 1 s, puts `states` back at their hover
/// start, so that the states stay bounded over millions of iterations.
#[inline]
fn tick(t: &mut f64, states: &mut [QuadState], qp: &QuadrotorConfig) {
    *t += DT;
    if *t > 1.0 {
        states
            .iter_mut()
            .enumerate()
            .for_each(|(i, s)| *s = hover_state(qp, i));
        *t = 0.0;
    }
}

fn benches(c: &mut Criterion) {
    let qp = QuadrotorConfig::default();
    let ap = Autopilot::new(&AutopilotConfig::default(), &qp);
    let f0 = Vector3::zeros();
    // The simulation's own path: the parameters' quotients computed once per run.
    let sc = dynamics::StepConsts::new(&qp, DT);
    let hover = [qp.hover_omega_rads(); 4];
    let cmd = AttitudeCommand {
        thrust_n: qp.hover_thrust_n(),
        phi_d: 0.02,
        theta_d: -0.01,
        yaw_rate_d: 0.1,
    };

    let mut g = c.benchmark_group("vehicle_step");
    g.throughput(Throughput::Elements(1));
    {
        let mut s = hover_state(&qp, 0);
        let mut noise = PropellerNoise::new(0.05, 0.02);
        let mut rng = stream(1, 0, Purpose::ThrustNoise);
        let mut t = 0.0;
        g.bench_function("physics_step", |b| {
            b.iter(|| {
                let f = noise.factors(t, &mut rng);
                dynamics::step_with(&qp, &sc, &mut s, black_box(&hover), &f, &f0);
                tick(&mut t, std::slice::from_mut(&mut s), &qp);
            })
        });
    }
    {
        let mut s = hover_state(&qp, 0);
        let mut noise = PropellerNoise::new(0.05, 0.02);
        let mut rng = stream(1, 0, Purpose::ThrustNoise);
        let mut t = 0.0;
        g.bench_function("attitude_plus_physics", |b| {
            b.iter(|| {
                let (phi, theta) = roll_pitch(&s);
                let w = ap.inner_step(black_box(&cmd), phi, theta, &s.omega_b);
                let f = noise.factors(t, &mut rng);
                dynamics::step_with(&qp, &sc, &mut s, &w, &f, &f0);
                tick(&mut t, std::slice::from_mut(&mut s), &qp);
            })
        });
    }
    g.finish();

    const N: usize = 256;
    let mut g = c.benchmark_group("batch256");
    g.throughput(Throughput::Elements(N as u64));
    {
        let mut states: Vec<QuadState> = (0..N).map(|i| hover_state(&qp, i)).collect();
        let mut noises: Vec<PropellerNoise> =
            (0..N).map(|_| PropellerNoise::new(0.05, 0.02)).collect();
        let mut rngs: Vec<_> = (0..N)
            .map(|i| stream(1, i as u32, Purpose::ThrustNoise))
            .collect();
        let mut t = 0.0;
        g.bench_function("physics_step", |b| {
            b.iter(|| {
                for ((s, n), r) in states.iter_mut().zip(&mut noises).zip(&mut rngs) {
                    let f = n.factors(t, r);
                    dynamics::step_with(&qp, &sc, s, black_box(&hover), &f, &f0);
                }
                tick(&mut t, &mut states, &qp);
            })
        });
        g.bench_function("attitude_plus_physics", |b| {
            b.iter(|| {
                for ((s, n), r) in states.iter_mut().zip(&mut noises).zip(&mut rngs) {
                    let (phi, theta) = roll_pitch(s);
                    let w = ap.inner_step(black_box(&cmd), phi, theta, &s.omega_b);
                    let f = n.factors(t, r);
                    dynamics::step_with(&qp, &sc, s, &w, &f, &f0);
                }
                tick(&mut t, &mut states, &qp);
            })
        });
    }
    g.finish();
}

/// One control step of the whole stack: a 4-UAV hover formation with the ideal sensor, one
/// control period (self sensors, KF, tracker, formation law, auto-pilot) plus its 25 physics
/// sub-steps. Throughput is counted in control steps × vehicles.
fn control_step(c: &mut Criterion) {
    use engine::config::ScenarioConfig;
    let mut cfg = ScenarioConfig::default();
    cfg.sim.duration_s = 1.0e6;
    let mut sim = formation_bench::warmed_up(&cfg, 0, 10.0);
    let mut g = c.benchmark_group("control_step");
    g.throughput(Throughput::Elements(cfg.formation.n_uav as u64));
    g.bench_function("formation4_ideal_40hz_with_physics", |b| {
        b.iter(|| sim.step().expect("no divergence"))
    });
    g.finish();
}

criterion_group!(step_benches, benches, control_step);
criterion_main!(step_benches);
