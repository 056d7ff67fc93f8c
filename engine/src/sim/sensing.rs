//! The sensors' measurement process — with the physics and the metrics, the only readers of the
//! true states: the run's relative sensor ([`SensorSystem`]) and its capture by every observer
//! into the delay queues, and the self and proximity sensors ([`SelfSensing`]) that make each
//! UAV's `OnboardInput`.

use super::Simulation;
use super::vehicle::OnboardInput;
use crate::control::avoidance::{AvoidanceConfig, repulsion};
use crate::dynamics::QuadState;
use crate::math::yaw;
use crate::rng::ChaCha8Rng;
use crate::sensors::camera::CameraSystem;
use crate::sensors::ideal::IdealSensor;
use crate::sensors::ir::IrSensor;
use crate::sensors::self_sensors::{SelfSensorConfig, measure_self};
use crate::sensors::{Capture, RelMeasurement, RelativeSensor};
use crate::spatial::SpatialGrid;
use crate::world::World;

/// The relative sensor of a run, selected by `sensor.kind` (a closed set, so an enum).
#[derive(Clone, Debug)]
pub enum SensorSystem {
    /// Truth + Gaussian noise.
    Ideal(IdealSensor),
    /// The infrared RSS system (§5.1.2).
    Ir(Box<IrSensor>),
    /// Camera and LED markers (§5.1.1).
    Camera(Box<CameraSystem>),
}

/// Dispatch over the closed set of sensors (each new sensor adds one arm per method).
impl RelativeSensor for SensorSystem {
    fn detectable(&self, states: &[QuadState], near: &SpatialGrid, i: usize, j: usize) -> bool {
        match self {
            SensorSystem::Ideal(s) => s.detectable(states, near, i, j),
            SensorSystem::Ir(s) => s.detectable(states, near, i, j),
            SensorSystem::Camera(s) => s.detectable(states, near, i, j),
        }
    }
    fn period_steps(&self) -> u64 {
        match self {
            SensorSystem::Ideal(s) => s.period_steps(),
            SensorSystem::Ir(s) => s.period_steps(),
            SensorSystem::Camera(s) => s.period_steps(),
        }
    }
    fn max_range_m(&self) -> f64 {
        match self {
            SensorSystem::Ideal(s) => s.max_range_m(),
            SensorSystem::Ir(s) => s.max_range_m(),
            SensorSystem::Camera(s) => s.max_range_m(),
        }
    }
    fn candidate_range_m(&self) -> f64 {
        match self {
            SensorSystem::Ideal(s) => s.candidate_range_m(),
            SensorSystem::Ir(s) => s.candidate_range_m(),
            SensorSystem::Camera(s) => s.candidate_range_m(),
        }
    }
    fn delay_s(&self) -> f64 {
        match self {
            SensorSystem::Ideal(s) => s.delay_s(),
            SensorSystem::Ir(s) => s.delay_s(),
            SensorSystem::Camera(s) => s.delay_s(),
        }
    }
    fn measure<R: rand::Rng>(
        &mut self,
        at: Capture<'_>,
        rng: &mut R,
        out: &mut Vec<RelMeasurement>,
    ) {
        match self {
            SensorSystem::Ideal(s) => s.measure(at, rng, out),
            SensorSystem::Ir(s) => s.measure(at, rng, out),
            SensorSystem::Camera(s) => s.measure(at, rng, out),
        }
    }
}

impl SensorSystem {
    /// Offers observer `i`'s neighbour-tracker estimates to the sensor before its capture at
    /// `t_s`: the camera's extraction uses them to choose among P3P solutions
    /// ([`CameraSystem::offer_tracks`]); the other sensors do not read them.
    pub fn offer_tracks(
        &mut self,
        i: usize,
        tracker: &crate::estimation::neighbour_tracker::NeighbourTracker,
        t_s: f64,
    ) {
        if let SensorSystem::Camera(c) = self {
            c.offer_tracks(i, tracker, t_s);
        }
    }
}

/// The self sensors (Eq 4.3; the IMU and gyro of Eq 4.2) and the proximity sensors of the
/// optional avoidance, as configured for a run.
#[derive(Clone, Copy, Debug)]
pub(super) struct SelfSensing<'a> {
    /// Self-sensor noise and dropout.
    pub(super) params: &'a SelfSensorConfig,
    /// Proximity avoidance (`control.avoidance`).
    pub(super) avoidance: &'a AvoidanceConfig,
    /// The obstacles the proximity sensors see.
    pub(super) world: &'a World,
    /// The UAV's body radius for proximity [m].
    pub(super) body_radius_m: f64,
}

impl SelfSensing<'_> {
    /// One UAV's sample at `t` from its true state `st`, with its noise stream and AHRS bias.
    pub(super) fn measure(
        &self,
        st: &QuadState,
        ahrs_bias: [f64; 2],
        rng: &mut ChaCha8Rng,
        t: f64,
    ) -> OnboardInput {
        let mut m = measure_self(
            self.params,
            &st.pos_w,
            &st.vel_w,
            &st.q_wb,
            &st.omega_b,
            t,
            rng,
        );
        // One IMU serves the auto-pilot's AHRS and the KF: both see the same attitude bias, so
        // the KF's disturbance estimate f absorbs the acceleration error it causes.
        m.phi += ahrs_bias[0];
        m.theta += ahrs_bias[1];
        let avoidance_l = self.avoidance.enabled.then(|| {
            repulsion(
                self.avoidance,
                self.world,
                &st.pos_w,
                yaw(&st.q_wb),
                self.body_radius_m,
            )
        });
        OnboardInput {
            self_meas: m,
            avoidance_l,
        }
    }
}

impl Simulation {
    /// Relative-sensor capture by every observer from the current true states (the spatial
    /// index must hold them: `step` keeps it current).
    pub(super) fn capture(&mut self, t: f64) {
        let n = self.states.len();
        let sensor = &mut self.sensor;
        let range = sensor.candidate_range_m();
        for i in 0..n {
            // A crashed UAV neither senses nor is sensed (docs/MODEL.md §9 "Contacts").
            if self.crashed[i] {
                continue;
            }
            // Neighbour work bounded by the sensing range: only UAVs within range are candidates,
            // found through the index, ascending (the order the sensors draw their noise in).
            self.grid
                .within_sorted(&self.states[i].pos_w, range, i, &mut self.cand_buf);
            let crashed = &self.crashed;
            self.cand_buf.retain(|&j| !crashed[j]);
            self.meas_buf.clear();
            let v = &mut self.vehicles[i];
            sensor.offer_tracks(i, &v.tracker, t);
            sensor.measure(
                Capture::new(&self.states, i, &self.cand_buf, t),
                &mut v.rng_rel,
                &mut self.meas_buf,
            );
            for m in &self.meas_buf {
                // Only designed neighbours are tracked: the laws ignore everyone else (MODEL §7).
                // ID-less camera measurements go to the tracker's lost mode, which can only
                // attach them to a (designed) neighbour's lost track.
                if !m.is_identified() || self.spec.is_neighbour(i, m.target) {
                    v.inbox.push(*m);
                }
            }
        }
    }

    /// Rebuilds the spatial index from the current true states.
    pub(super) fn reindex(&mut self) {
        self.grid.rebuild(self.states.iter().map(|s| &s.pos_w));
    }
}
