//! Desired acceleration → thrust and attitude, Eq 4.1 (thesis L3122; MODEL §2), i.e. Eq 3.8 with
//! ψ = 0 in the flying frame L and small angles; plus the simple hold / descent outer laws used in
//! the HOME, WAITING, LANDING and EMERGENCY_LANDING modes.
//!
//! With `R = Rψ Rθ Rφ`, the thrust direction in L is `(cosφ sinθ, −sinφ, cosφ cosθ)`: a positive
//! θ tilts the thrust towards +x (nose down), a positive φ towards −y. Hence (MODEL §2)
//! `F_d/m = g + a_z,d − f_z`, `θ_d = (a_x,d − f_x)/(F_d/m)`, `φ_d = −(a_y,d − f_y)/(F_d/m)`.

use super::AutopilotConfig;
use crate::dynamics::QuadrotorConfig;
use nalgebra::{Vector2, Vector3};

/// What the attitude loop tracks: total thrust, roll and pitch, yaw rate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AttitudeCommand {
    /// Desired total thrust F_d \[N\] (before the tilt compensation of the inner loop).
    pub thrust_n: f64,
    /// Desired roll φ_d \[rad\].
    pub phi_d: f64,
    /// Desired pitch θ_d \[rad\].
    pub theta_d: f64,
    /// Desired yaw rate ψ̇_d [rad/s].
    pub yaw_rate_d: f64,
}

/// Eq 4.1: desired acceleration `a_des_l` [m/s²] in the flying frame L, minus the disturbance
/// estimate `f_est_l` [m/s²] of the self-state KF, to thrust and (φ_d, θ_d). The thrust is held in
/// `[thrust_min_frac, thrust_max_frac]` of the maximum; the tilt vector (φ_d, θ_d) is scaled as a
/// whole to `tilt_max_deg` (its direction is kept); the yaw rate is clipped to `yaw_rate_max_dps`.
#[inline]
pub fn accel_to_attitude(
    ap: &AutopilotConfig,
    qp: &QuadrotorConfig,
    a_des_l: &Vector3<f64>,
    f_est_l: &Vector3<f64>,
    yaw_rate_d: f64,
) -> AttitudeCommand {
    let m = qp.mass_kg;
    let f_max = qp.max_total_thrust_n();
    let f_over_m = (qp.gravity_mps2 + a_des_l.z - f_est_l.z).clamp(
        ap.thrust_min_frac * f_max / m,
        ap.thrust_max_frac * f_max / m,
    );
    let inv = f_over_m.recip();
    let mut theta_d = (a_des_l.x - f_est_l.x) * inv;
    let mut phi_d = -(a_des_l.y - f_est_l.y) * inv;
    let tilt_max = ap.tilt_max_deg.to_radians();
    let tilt2 = theta_d * theta_d + phi_d * phi_d;
    if tilt2 > tilt_max * tilt_max {
        let k = tilt_max / tilt2.sqrt();
        theta_d *= k;
        phi_d *= k;
    }
    let r_max = ap.yaw_rate_max_dps.to_radians();
    AttitudeCommand {
        thrust_n: f_over_m * m,
        phi_d,
        theta_d,
        yaw_rate_d: yaw_rate_d.clamp(-r_max, r_max),
    }
}

/// Hover hold (HOME, WAITING, LANDING): PD on height towards `z_d` \[m\] from the estimates
/// `z_est` \[m\], `vz_est` [m/s], and damping of the horizontal velocity `v_h_est_l` [m/s] (flying
/// frame). Returns the desired acceleration in L [m/s²] for [`accel_to_attitude`].
#[inline]
pub fn hold_accel(
    ap: &AutopilotConfig,
    z_d: f64,
    z_est: f64,
    vz_est: f64,
    v_h_est_l: &Vector2<f64>,
) -> Vector3<f64> {
    Vector3::new(
        -ap.kv_h * v_h_est_l.x,
        -ap.kv_h * v_h_est_l.y,
        ap.kp_z * (z_d - z_est) - ap.kd_z * vz_est,
    )
}

/// Descent at `rate_mps` [m/s] without a height reference (EMERGENCY_LANDING, `Descend`): the
/// vertical velocity is driven to `−rate_mps`, the horizontal one to zero (flying frame L).
#[inline]
pub fn descend_accel(
    ap: &AutopilotConfig,
    rate_mps: f64,
    vz_est: f64,
    v_h_est_l: &Vector2<f64>,
) -> Vector3<f64> {
    Vector3::new(
        -ap.kv_h * v_h_est_l.x,
        -ap.kv_h * v_h_est_l.y,
        ap.kd_z * (-rate_mps - vz_est),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forward_acceleration_pitches_nose_down_and_thrust_towards_x() {
        let (ap, qp) = (AutopilotConfig::default(), QuadrotorConfig::default());
        let c = accel_to_attitude(
            &ap,
            &qp,
            &Vector3::new(1.0, 0.0, 0.0),
            &Vector3::zeros(),
            0.0,
        );
        assert!(c.theta_d > 0.0 && c.phi_d == 0.0);
        assert!((c.theta_d - 1.0 / qp.gravity_mps2).abs() < 1e-12);
        assert!((c.thrust_n - qp.hover_thrust_n()).abs() < 1e-12);
        // R = Rz Ry Rx with θ > 0: thrust axis leans to +x, nose (body x) points down.
        let q = nalgebra::UnitQuaternion::from_euler_angles(c.phi_d, c.theta_d, 0.0);
        assert!((q * Vector3::z()).x > 0.0 && (q * Vector3::x()).z < 0.0);
        // +y acceleration: φ_d < 0, thrust leans to +y.
        let c = accel_to_attitude(
            &ap,
            &qp,
            &Vector3::new(0.0, 1.0, 0.0),
            &Vector3::zeros(),
            0.0,
        );
        assert!(c.phi_d < 0.0 && c.theta_d == 0.0);
        let q = nalgebra::UnitQuaternion::from_euler_angles(c.phi_d, c.theta_d, 0.0);
        assert!((q * Vector3::z()).y > 0.0);
        // The disturbance estimate is compensated.
        let f = Vector3::new(1.0, 1.0, 0.5);
        let c = accel_to_attitude(&ap, &qp, &f, &f, 0.0);
        assert!(c.theta_d == 0.0 && c.phi_d == 0.0);
        assert!((c.thrust_n - qp.hover_thrust_n()).abs() < 1e-12);
    }

    #[test]
    fn tilt_thrust_and_yaw_rate_saturate() {
        let (ap, qp) = (AutopilotConfig::default(), QuadrotorConfig::default());
        let tmax = ap.tilt_max_deg.to_radians();
        let c = accel_to_attitude(
            &ap,
            &qp,
            &Vector3::new(20.0, 0.0, 0.0),
            &Vector3::zeros(),
            0.0,
        );
        assert!((c.theta_d - tmax).abs() < 1e-12);
        // Diagonal: the magnitude saturates, the direction stays 45°.
        let c = accel_to_attitude(
            &ap,
            &qp,
            &Vector3::new(10.0, -10.0, 0.0),
            &Vector3::zeros(),
            9.0,
        );
        assert!((c.theta_d.hypot(c.phi_d) - tmax).abs() < 1e-12);
        assert!((c.theta_d - c.phi_d).abs() < 1e-12);
        assert!((c.yaw_rate_d - ap.yaw_rate_max_dps.to_radians()).abs() < 1e-12);
        let up = accel_to_attitude(
            &ap,
            &qp,
            &Vector3::new(0.0, 0.0, 50.0),
            &Vector3::zeros(),
            0.0,
        );
        assert!((up.thrust_n - ap.thrust_max_frac * qp.max_total_thrust_n()).abs() < 1e-9);
        let down = accel_to_attitude(
            &ap,
            &qp,
            &Vector3::new(0.0, 0.0, -50.0),
            &Vector3::zeros(),
            0.0,
        );
        assert!((down.thrust_n - ap.thrust_min_frac * qp.max_total_thrust_n()).abs() < 1e-9);
    }

    #[test]
    fn hold_and_descend_signs() {
        let ap = AutopilotConfig::default();
        let a = hold_accel(&ap, 1.0, 0.8, 0.0, &Vector2::new(0.5, -0.5));
        assert!(a.z > 0.0 && a.x < 0.0 && a.y > 0.0);
        let a = descend_accel(&ap, 0.3, 0.0, &Vector2::zeros());
        assert!(a.z < 0.0);
        let a = descend_accel(&ap, 0.3, -0.3, &Vector2::zeros());
        assert!(a.z.abs() < 1e-12);
    }
}
