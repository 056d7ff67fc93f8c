//! Attitude loop of the auto-pilot (MODEL §2; the thesis assumes a commercial one, §3.3): PD on
//! φ, θ from the AHRS estimate and the gyro body rates, P on the yaw rate; torque = J · (desired
//! angular acceleration). Body rates stand in for Euler-angle rates (small angles).

use super::{AttitudeCommand, AutopilotConfig};
use crate::dynamics::QuadrotorConfig;
use nalgebra::Vector3;

/// Body torque [N·m] that drives (φ, θ) \[rad\] to `cmd` and the yaw rate to `cmd.yaw_rate_d`;
/// `omega_b` are the gyro body rates [rad/s].
#[inline]
pub fn attitude_control(
    ap: &AutopilotConfig,
    qp: &QuadrotorConfig,
    cmd: &AttitudeCommand,
    phi: f64,
    theta: f64,
    omega_b: &Vector3<f64>,
) -> Vector3<f64> {
    let j = &qp.inertia_kgm2;
    Vector3::new(
        j[0] * (ap.kp_att[0] * (cmd.phi_d - phi) - ap.kd_att[0] * omega_b.x),
        j[1] * (ap.kp_att[1] * (cmd.theta_d - theta) - ap.kd_att[1] * omega_b.y),
        j[2] * ap.kp_yaw_rate * (cmd.yaw_rate_d - omega_b.z),
    )
}

/// cos x by its Taylor series to x⁸ (error < 3e-7 for |x| ≤ 0.8 rad), the library cos beyond:
/// the inner loop runs every physics step and tilts are small.
#[inline]
pub fn cos_small(x: f64) -> f64 {
    if x.abs() <= 0.8 {
        let x2 = x * x;
        1.0 - x2 * (0.5 - x2 * (1.0 / 24.0 - x2 * (1.0 / 720.0 - x2 * (1.0 / 40320.0))))
    } else {
        x.cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn torques_have_the_right_signs() {
        let (ap, qp) = (AutopilotConfig::default(), QuadrotorConfig::default());
        let cmd = AttitudeCommand {
            thrust_n: 6.0,
            phi_d: 0.1,
            theta_d: -0.1,
            yaw_rate_d: 0.2,
        };
        let t = attitude_control(&ap, &qp, &cmd, 0.0, 0.0, &Vector3::zeros());
        assert!(t.x > 0.0 && t.y < 0.0 && t.z > 0.0);
        // Rate damping opposes motion.
        let level = AttitudeCommand {
            thrust_n: 6.0,
            phi_d: 0.0,
            theta_d: 0.0,
            yaw_rate_d: 0.0,
        };
        let t = attitude_control(&ap, &qp, &level, 0.0, 0.0, &Vector3::new(1.0, 1.0, 1.0));
        assert!(t.x < 0.0 && t.y < 0.0 && t.z < 0.0);
    }

    #[test]
    fn cos_small_is_accurate() {
        for i in -100..=100 {
            let x = i as f64 * 0.012;
            assert!((cos_small(x) - x.cos()).abs() < 3e-7, "{x}");
        }
    }
}
