//! Fixtures shared by the criterion benches (`benches/`) and the fixed workloads for instruction
//! counts (`examples/`): seeded scenes and warmed-up simulations, built outside the measured
//! loops, so that a bench and its count measure the same workload.

use engine::config::{CameraConfig, CameraPreset, ScenarioConfig, SensorKind, Shape};
use engine::dynamics::QuadState;
use engine::rng::{ChaCha8Rng, Purpose, stream};
use engine::sensors::camera::CameraSystem;
use engine::sensors::{Capture, RelMeasurement};
use engine::sim::Simulation;
use nalgebra::Vector3;
use std::hint::black_box;

/// `cfg` flown from `seed` until `t_s` of simulated time (past take-off and convergence, so a
/// bench measures the steady state).
pub fn warmed_up(cfg: &ScenarioConfig, seed: u64, t_s: f64) -> Simulation {
    let mut sim = Simulation::new(cfg, seed).expect("valid");
    while sim.t_s() < t_s {
        sim.step().expect("no divergence");
    }
    sim
}

/// Frame period of the camera frame benches in seconds: ≈ 17 Hz, the real camera's rate with two
/// markers in view (§5.1.1).
pub const CAMERA_FRAME_S: f64 = 0.0588;

/// Observer 0 at the origin facing +x; neighbours 1 and 2 about 2.1 m and 2.5 m ahead, both
/// inside its FOV and facing it.
pub fn camera_scene() -> Vec<QuadState> {
    vec![
        QuadState::at_rest(Vector3::new(0.0, 0.0, 1.0), 0.0),
        QuadState::at_rest(Vector3::new(2.0, 0.6, 1.0), 3.0),
        QuadState::at_rest(Vector3::new(2.4, -0.7, 1.1), 3.3),
    ]
}

/// The real camera (`CameraPreset::Real`, 10 m range cap, 0.17 m arm) of the three UAVs of
/// [`camera_scene`] at 1 kHz physics, before its first frame.
pub fn camera_system() -> CameraSystem {
    let cfg = CameraConfig {
        preset: CameraPreset::Real,
        ..Default::default()
    };
    CameraSystem::new(&cfg, 10.0, 0.17, 3, 1000)
}

/// Observer 0's camera over [`camera_scene`] in the steady state, with what its next frames
/// need: the scene, its noise stream (seed 1, advanced by the warm-up), the output buffer and
/// the frame time.
pub struct TrackedCamera {
    /// The camera system, both markers tracked with decoded IDs.
    pub cam: CameraSystem,
    states: Vec<QuadState>,
    rng: ChaCha8Rng,
    out: Vec<RelMeasurement>,
    t_s: f64,
}

impl TrackedCamera {
    /// Observer 0's next frame, one [`CAMERA_FRAME_S`] on: the markers extracted (as
    /// [`CameraSystem::process_frame`]), the measurements in `out`.
    #[inline]
    pub fn next_frame(&mut self) -> usize {
        self.out.clear();
        self.t_s += CAMERA_FRAME_S;
        black_box(self.cam.process_frame(
            Capture::new(black_box(&self.states), 0, &[1, 2], self.t_s),
            &mut self.rng,
            &mut self.out,
        ))
    }
}

/// [`camera_system`] after 8 s of frames every [`CAMERA_FRAME_S`]: both neighbours measured.
pub fn tracked_camera() -> TrackedCamera {
    let states = camera_scene();
    let mut cam = camera_system();
    let mut rng = stream(1, 0, Purpose::RelativeSensor);
    let mut out = Vec::with_capacity(8);
    let mut t = 0.0;
    while t < 8.0 {
        out.clear();
        cam.process_frame(Capture::new(&states, 0, &[1, 2], t), &mut rng, &mut out);
        t += CAMERA_FRAME_S;
    }
    assert_eq!(out.len(), 2, "both neighbours measured");
    TrackedCamera {
        cam,
        states,
        rng,
        out,
        t_s: t,
    }
}

/// A 4-UAV square flying on camera measurements (complete graph: neighbours leave and re-enter
/// the 90° FOV), seed 3, after 10 s.
pub fn camera_square() -> Simulation {
    let mut sc = ScenarioConfig::default();
    sc.formation.n_uav = 4;
    sc.formation.shape = Shape::Square;
    sc.sensor.kind = SensorKind::Camera;
    sc.sim.duration_s = 1.0e5;
    warmed_up(&sc, 3, 10.0)
}
