//! The low-level controller ("auto-pilot", MODEL §2; thesis §3.3 Eq 3.8, §4.1 Eq 4.1, §6.1.1):
//! desired acceleration in the flying frame → thrust and attitude (Eq 4.1), an attitude PD loop,
//! a mixer (effectiveness + allocation) to rotor speeds, and the flight-mode state machine.

mod accel;
mod attitude;
mod mixer;
mod params;
mod state_machine;
#[cfg(test)]
mod tests;

pub use accel::{AttitudeCommand, accel_to_attitude, descend_accel, hold_accel};
pub use attitude::{attitude_control, cos_small};
pub use mixer::Mixer;
pub use params::AutopilotConfig;
pub use state_machine::{
    CommandOutcome, Events, FlightCommand, FlightMode, FlightStateMachine, OuterSetpoint,
    Transition, TransitionCause,
};

use crate::dynamics::QuadrotorConfig;
use nalgebra::Vector3;

/// The whole inner loop: attitude command → torques → rotor speeds.
#[derive(Clone, Debug)]
pub struct Autopilot {
    /// Gains and limits.
    pub params: AutopilotConfig,
    mixer: Mixer,
    qp: QuadrotorConfig,
    /// Thrust cap [N] (`thrust_max_frac` of the maximum).
    thrust_cap_n: f64,
    /// Largest tilt compensation 1/(cos φ cos θ), reached at 1.5 × `tilt_max_deg`.
    comp_max: f64,
}

impl Autopilot {
    /// An auto-pilot for the vehicle `qp` (the mixer inverse is computed here, once).
    pub fn new(ap: &AutopilotConfig, qp: &QuadrotorConfig) -> Self {
        let comp_max = 1.0 / (1.5 * ap.tilt_max_deg).to_radians().cos().max(0.1);
        Self {
            params: ap.clone(),
            mixer: Mixer::new(qp),
            qp: qp.clone(),
            thrust_cap_n: ap.thrust_max_frac * qp.max_total_thrust_n(),
            comp_max,
        }
    }

    /// The mixer.
    pub fn mixer(&self) -> &Mixer {
        &self.mixer
    }

    /// The vehicle parameters the auto-pilot was built for.
    pub fn quad_params(&self) -> &QuadrotorConfig {
        &self.qp
    }

    /// Rotor speeds [rad/s] for `cmd`, given the AHRS roll `phi`, pitch `theta` \[rad\] and the gyro
    /// body rates `omega_b` [rad/s]. The thrust is divided by cos φ cos θ (measured angles) so that
    /// its vertical part is the F_d of Eq 4.1 (which assumed level flight); the factor is capped
    /// at 1.5 × the tilt limit and the result at `thrust_max_frac`.
    #[inline]
    pub fn inner_step(
        &self,
        cmd: &AttitudeCommand,
        phi: f64,
        theta: f64,
        omega_b: &Vector3<f64>,
    ) -> [f64; 4] {
        let torque_b = attitude_control(&self.params, &self.qp, cmd, phi, theta, omega_b);
        let comp = (cos_small(phi) * cos_small(theta))
            .recip()
            .min(self.comp_max);
        let thrust = (cmd.thrust_n * comp).min(self.thrust_cap_n);
        self.mixer.allocate(thrust, &torque_b)
    }
}
