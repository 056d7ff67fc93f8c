//! Camera system (§5.1.1) costs: one frame of an observer with two neighbours in view (tracked
//! markers, the steady state; and acquisition, where every 4-blob set is tried), and a 4-UAV
//! camera formation per simulated second (the ≥ 300× real-time target). Seeded, deterministic.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use engine::rng::{Purpose, stream};
use engine::sensors::Capture;
use formation_bench::{camera_scene, camera_square, camera_system, tracked_camera};
use std::hint::black_box;

fn benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("camera_frame");
    g.throughput(Throughput::Elements(1));
    let mut tracked = tracked_camera();
    g.bench_function("two_neighbours_tracked", |b| {
        b.iter(|| tracked.next_frame())
    });
    let states = camera_scene();
    {
        let cam0 = camera_system();
        let mut rng = stream(2, 0, Purpose::RelativeSensor);
        let mut out = Vec::with_capacity(8);
        g.bench_function("two_neighbours_acquisition", |b| {
            b.iter_batched_ref(
                || cam0.clone(),
                |cam| {
                    out.clear();
                    black_box(cam.process_frame(
                        Capture::new(black_box(&states), 0, &[1, 2], 0.0),
                        &mut rng,
                        &mut out,
                    ))
                },
                criterion::BatchSize::SmallInput,
            )
        });
    }
    g.finish();

    // A 4-UAV square on camera measurements, one simulated second per iteration.
    let mut sim = camera_square();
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
