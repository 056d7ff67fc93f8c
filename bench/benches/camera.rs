//! Camera system (§5.1.1) costs: one frame of an observer with two neighbours in view (tracked
//! markers, the steady state; and acquisition, where every 4-blob set is tried), and a 4-UAV
//! camera formation per simulated second (the ≥ 300× real-time target). Seeded, deterministic.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use engine::config::{CameraConfig, CameraPreset, ScenarioConfig, SensorKind, Shape};
use engine::dynamics::QuadState;
use engine::rng::{Purpose, stream};
use engine::sensors::camera::CameraSystem;
use engine::sim::Simulation;
use nalgebra::Vector3;
use std::hint::black_box;

fn scene() -> Vec<QuadState> {
    vec![
        QuadState::at_rest(Vector3::new(0.0, 0.0, 1.0), 0.0),
        QuadState::at_rest(Vector3::new(2.0, 0.6, 1.0), 3.0),
        QuadState::at_rest(Vector3::new(2.4, -0.7, 1.1), 3.3),
    ]
}

fn benches(c: &mut Criterion) {
    let cfg = CameraConfig {
        preset: CameraPreset::Real,
        ..Default::default()
    };
    let states = scene();
    let mut g = c.benchmark_group("camera_frame");
    g.throughput(Throughput::Elements(1));
    {
        let mut cam = CameraSystem::new(&cfg, 10.0, 0.17, 3, 1000);
        let mut rng = stream(1, 0, Purpose::RelativeSensor);
        let mut out = Vec::with_capacity(8);
        let mut t = 0.0;
        // Warm up: both markers tracked with decoded IDs.
        while t < 8.0 {
            out.clear();
            cam.process_frame(&states, 0, &[1, 2], t, &mut rng, &mut out);
            t += 0.0588;
        }
        assert_eq!(out.len(), 2, "both neighbours measured");
        g.bench_function("two_neighbours_tracked", |b| {
            b.iter(|| {
                out.clear();
                t += 0.0588;
                black_box(cam.process_frame(black_box(&states), 0, &[1, 2], t, &mut rng, &mut out))
            })
        });
    }
    {
        let cam0 = CameraSystem::new(&cfg, 10.0, 0.17, 3, 1000);
        let mut rng = stream(2, 0, Purpose::RelativeSensor);
        let mut out = Vec::with_capacity(8);
        g.bench_function("two_neighbours_acquisition", |b| {
            b.iter_batched_ref(
                || cam0.clone(),
                |cam| {
                    out.clear();
                    black_box(cam.process_frame(
                        black_box(&states),
                        0,
                        &[1, 2],
                        0.0,
                        &mut rng,
                        &mut out,
                    ))
                },
                criterion::BatchSize::SmallInput,
            )
        });
    }
    g.finish();

    // A 4-UAV square on camera measurements (complete graph; neighbours leave and re-enter the
    // FOV), one simulated second per iteration.
    let mut sc = ScenarioConfig::default();
    sc.formation.n_uav = 4;
    sc.formation.shape = Shape::Square;
    sc.sensor.kind = SensorKind::Camera;
    sc.sim.duration_s = 1.0e5;
    let mut sim = Simulation::new(&sc, 3).unwrap();
    while sim.t_s() < 10.0 {
        sim.step().unwrap();
    }
    let mut g = c.benchmark_group("camera_formation4");
    g.throughput(Throughput::Elements(1));
    g.sample_size(20);
    g.bench_function("one_simulated_second", |b| {
        b.iter(|| {
            for _ in 0..40 {
                sim.step().unwrap();
            }
        })
    });
    g.finish();
}

criterion_group!(camera_benches, benches);
criterion_main!(camera_benches);
