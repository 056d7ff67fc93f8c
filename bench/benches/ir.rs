//! Cost of the IR system (§5.1.2): one report of one observer with five neighbours (32 receivers
//! × 4 beacons each: RSS, line of sight, IDs, selection, EKF), and a 6-UAV formation flying with
//! full IR sensing (simulated seconds per wall second). Seeded, deterministic.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use engine::config::{GraphKind, ScenarioConfig, SensorKind, Shape, StartKind};
use engine::dynamics::{QuadState, QuadrotorConfig};
use engine::rng::{Purpose, stream};
use engine::sensors::ir::{IrSensor, config::IrConfig};
use engine::sensors::{Capture, RelativeSensor};
use formation_bench::warmed_up;
use nalgebra::Vector3;
use std::hint::black_box;

fn hexagon() -> Vec<QuadState> {
    let qp = QuadrotorConfig::default();
    (0..6)
        .map(|k| {
            let a = k as f64 * 60f64.to_radians();
            let mut s = QuadState::at_rest(
                Vector3::new(1.5 * a.cos(), 1.5 * a.sin(), 1.0 + 0.05 * k as f64),
                0.3 * k as f64,
            );
            s.rotor_omega = [qp.hover_omega_rads(); 4];
            s
        })
        .collect()
}

fn benches(c: &mut Criterion) {
    let states = hexagon();
    let mut g = c.benchmark_group("ir");
    g.throughput(Throughput::Elements(1));
    {
        let mut s = IrSensor::new(
            &IrConfig::default(),
            4.0,
            1000,
            &QuadrotorConfig::default(),
            6,
        );
        let mut rng = stream(1, 0, Purpose::RelativeSensor);
        let mut out = Vec::with_capacity(8);
        let cand = [1usize, 2, 3, 4, 5];
        let mut t = 0.0;
        // Past ID acquisition and the EKF start: the steady-state report.
        for _ in 0..20 {
            out.clear();
            s.measure(Capture::new(&states, 0, &cand, t), &mut rng, &mut out);
            t += 0.012;
        }
        g.bench_function("report_1_observer_5_neighbours", |b| {
            b.iter(|| {
                out.clear();
                s.measure(
                    Capture::new(black_box(&states), 0, &cand, t),
                    &mut rng,
                    &mut out,
                );
                t += 0.012;
                black_box(out.len())
            })
        });
        g.bench_function("detectable_pair", |b| {
            let near = engine::spatial::SpatialGrid::of_states(&states, 6.0);
            b.iter(|| black_box(s.detectable(black_box(&states), &near, 0, 3)))
        });
    }
    g.finish();

    // Two 6-UAV IR formations: the default complete graph (every UAV uses every other's pose)
    // and the §7.2.4 lattice (`s724_scenario*.toml`: nearest-neighbour edges, so the second
    // neighbours' poses are not extracted).
    let mut complete = ScenarioConfig::default();
    complete.formation.n_uav = 6;
    complete.formation.start = StartKind::Formation;
    complete.sensor.kind = SensorKind::Ir;
    complete.sim.duration_s = 1.0e6;
    let mut lattice = complete.clone();
    lattice.formation.shape = Shape::Lattice;
    lattice.formation.edge_m = 1.7;
    lattice.formation.graph = GraphKind::Nearest;
    lattice.control.fov_constraints = true;
    for (name, cfg) in [
        ("formation_6_ir", complete),
        ("formation_6_ir_lattice", lattice),
    ] {
        let mut g = c.benchmark_group(name);
        g.sample_size(10);
        let mut sim = warmed_up(&cfg, 0, 8.0);
        // One simulated second per iteration: the criterion time is the inverse real-time
        // factor.
        g.throughput(Throughput::Elements(1));
        g.bench_function("one_simulated_second", |b| {
            b.iter(|| {
                let t_end = sim.t_s() + 1.0;
                while sim.t_s() < t_end - 1e-9 {
                    sim.step().expect("no divergence");
                }
            })
        });
        g.finish();
    }
}

criterion_group!(ir, benches);
criterion_main!(ir);
