//! Fixed workloads of the camera bench for instruction counts (`valgrind --tool=callgrind`),
//! which unlike wall times are not disturbed by other load on the machine:
//! `camera_count frame N` processes N tracked frames with two neighbours in view (after an 8 s
//! warm-up that decodes both IDs), `camera_count formation S` flies S simulated seconds of the
//! bench's 4-UAV camera square (after 10 s). Compare the counts of the measured phase by running
//! with N (or S) and 0 and subtracting.

use engine::config::{CameraConfig, CameraPreset, ScenarioConfig, SensorKind, Shape};
use engine::dynamics::QuadState;
use engine::rng::{Purpose, stream};
use engine::sensors::camera::CameraSystem;
use engine::sim::Simulation;
use nalgebra::Vector3;
use std::hint::black_box;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let what = args.get(1).map(String::as_str).unwrap_or("frame");
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1000);
    match what {
        "frame" => {
            let cfg = CameraConfig {
                preset: CameraPreset::Real,
                ..Default::default()
            };
            let states = vec![
                QuadState::at_rest(Vector3::new(0.0, 0.0, 1.0), 0.0),
                QuadState::at_rest(Vector3::new(2.0, 0.6, 1.0), 3.0),
                QuadState::at_rest(Vector3::new(2.4, -0.7, 1.1), 3.3),
            ];
            let mut cam = CameraSystem::new(&cfg, 10.0, 0.17, 3, 1000);
            let mut rng = stream(1, 0, Purpose::RelativeSensor);
            let mut out = Vec::with_capacity(8);
            let mut t = 0.0;
            while t < 8.0 {
                out.clear();
                cam.process_frame(&states, 0, &[1, 2], t, &mut rng, &mut out);
                t += 0.0588;
            }
            assert_eq!(out.len(), 2, "both neighbours measured");
            let mut calls = 0u64;
            for _ in 0..n {
                out.clear();
                t += 0.0588;
                black_box(cam.process_frame(black_box(&states), 0, &[1, 2], t, &mut rng, &mut out));
                calls += cam.last_p3p_calls(0) as u64;
            }
            println!("{n} frames, {calls} P3P solves");
        }
        _ => {
            let mut sc = ScenarioConfig::default();
            sc.formation.n_uav = 4;
            sc.formation.shape = Shape::Square;
            sc.sensor.kind = SensorKind::Camera;
            sc.sim.duration_s = 1.0e5;
            let mut sim = Simulation::new(&sc, 3).unwrap();
            while sim.t_s() < 10.0 {
                sim.step().unwrap();
            }
            let t0 = std::time::Instant::now();
            for _ in 0..40 * n {
                sim.step().unwrap();
            }
            let wall = t0.elapsed().as_secs_f64();
            if n > 0 {
                println!(
                    "{n} simulated s in {wall:.3} s wall: {:.0}x real time",
                    n as f64 / wall
                );
            }
        }
    }
}
