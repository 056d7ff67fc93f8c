//! Self sensors, thesis §3.4 / §4.1 (measurement model Eq 4.3, MODEL §3): a downward range
//! sensor for the height, optic flow for the horizontal velocity in the flying frame L, an IMU
//! for roll and pitch, and a gyro for the yaw rate. The yaw ψ itself is not measured (§4.1).

use nalgebra::{UnitQuaternion, Vector2, Vector3};
use rand::RngExt;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::issue::{Checks, ConfigIssue};
use crate::math::{euler, world_to_flying};

/// Noise and rate of the self sensors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SelfSensorConfig {
    /// Height-sensor noise std \[m\]. \[thesis\] 7 cm (§6.2.1, L8227).
    /// Domain: [0, 10].
    pub height_std_m: f64,
    /// Optic-flow horizontal-velocity noise std per axis [m/s]. \[thesis\] 20 cm/s (§6.2.1, L8229).
    /// Domain: [0, 10].
    pub flow_std_mps: f64,
    /// IMU roll/pitch noise std \[deg\]. \[chosen\] 0.5°: a typical complementary-filter attitude
    /// jitter for small quadrotor IMUs; it enters the estimators as ≈ g·0.009 = 0.09 m/s² of
    /// horizontal acceleration error.
    /// Domain: [0, 30] (a σ of tens of degrees is no longer an attitude measurement).
    pub imu_att_std_deg: f64,
    /// Gyro yaw-rate noise std [deg/s]. \[chosen\] 0.5 °/s: MEMS gyro noise after the
    /// autopilot's low-pass filter at 40 Hz.
    /// Domain: [0, 1000].
    pub gyro_std_dps: f64,
    /// Rate at which the stack samples these sensors \[Hz\]. \[chosen\] 40 Hz, the rate of the
    /// thesis's onboard stack (§7.1.1.2, L8878). Scheduling is the caller's job; this is the
    /// setting.
    /// Domain: (0, 1e5].
    pub rate_hz: f64,
    /// Test switch: height and optic flow stop (return `None`) from this time on \[s\], to
    /// exercise the emergency landing (MODEL §2 safety trigger 2). `None` = never.
    /// Domain: [0, 1e6] when set.
    pub dropout_after_s: Option<f64>,
}

impl Default for SelfSensorConfig {
    fn default() -> Self {
        Self {
            height_std_m: 0.07,
            flow_std_mps: 0.20,
            imu_att_std_deg: 0.5,
            gyro_std_dps: 0.5,
            rate_hz: 40.0,
            dropout_after_s: None,
        }
    }
}

impl SelfSensorConfig {
    /// Semantic checks of the section, keys relative to it (the root places them under
    /// `self_sensors`): each key's domain (its doc comment).
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut c = Checks::new();
        c.within("height_std_m", self.height_std_m, 0.0, 10.0, "a σ in m");
        c.within("flow_std_mps", self.flow_std_mps, 0.0, 10.0, "a σ in m/s");
        c.within(
            "imu_att_std_deg",
            self.imu_att_std_deg,
            0.0,
            30.0,
            "a σ in degrees",
        );
        c.within(
            "gyro_std_dps",
            self.gyro_std_dps,
            0.0,
            1.0e3,
            "a σ in deg/s",
        );
        c.positive("rate_hz", self.rate_hz, 1.0e5, "a rate in Hz");
        c.within_opt(
            "dropout_after_s",
            self.dropout_after_s,
            0.0,
            1.0e6,
            "a time in s",
        );
        c.finish()
    }
}

/// One sample of the self sensors (Eq 4.3 plus the IMU/gyro inputs of Eq 4.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SelfMeasurement {
    /// Height above the (flat) ground \[m\]; `None` when unavailable.
    pub height_m: Option<f64>,
    /// Optic flow: horizontal velocity in the flying frame L [m/s]; `None` when unavailable.
    pub vel_h_l: Option<Vector2<f64>>,
    /// Measured roll φ \[rad\].
    pub phi: f64,
    /// Measured pitch θ \[rad\].
    pub theta: f64,
    /// Measured yaw rate ψ̇ [rad/s] (the rate of the flying frame about world z).
    pub yaw_rate: f64,
}

/// Euler yaw rate ψ̇ from body rates for `R = Rz(ψ) Ry(θ) Rx(φ)`:
/// `ψ̇ = (sin φ ω_y + cos φ ω_z) / cos θ`. This is the rotation rate of the flying frame L,
/// which is what the estimators need (not the world-z component of ω, which differs at tilt).
#[inline]
pub fn euler_yaw_rate(phi: f64, theta: f64, omega_b: &Vector3<f64>) -> f64 {
    let (sp, cp) = phi.sin_cos();
    (sp * omega_b.y + cp * omega_b.z) / theta.cos()
}

/// Samples the self sensors from the true state at time `t_s`.
///
/// The height sensor is a downward range sensor over flat ground, so it measures `pos_w.z`;
/// optic flow gives the horizontal velocity in L; the IMU gives φ, θ; the gyro gives ψ̇.
pub fn measure_self(
    p: &SelfSensorConfig,
    pos_w: &Vector3<f64>,
    vel_w: &Vector3<f64>,
    q_wb: &UnitQuaternion<f64>,
    omega_b: &Vector3<f64>,
    t_s: f64,
    rng: &mut impl rand::Rng,
) -> SelfMeasurement {
    let (phi, theta, psi) = euler(q_wb);
    // Draw every noise sample unconditionally so that the stream position never depends on
    // the dropout switch (paired comparisons, docs/ARCHITECTURE.md §2).
    let mut n = || -> f64 { rng.sample(StandardNormal) };
    let (nh, nfx, nfy, nphi, ntheta, ngyro) = (n(), n(), n(), n(), n(), n());
    let alive = p.dropout_after_s.is_none_or(|t| t_s < t);
    let vel_l = world_to_flying(psi, vel_w);
    let att_std = p.imu_att_std_deg.to_radians();
    SelfMeasurement {
        height_m: alive.then(|| pos_w.z + p.height_std_m * nh),
        vel_h_l: alive.then(|| {
            Vector2::new(
                vel_l.x + p.flow_std_mps * nfx,
                vel_l.y + p.flow_std_mps * nfy,
            )
        }),
        phi: phi + att_std * nphi,
        theta: theta + att_std * ntheta,
        yaw_rate: euler_yaw_rate(phi, theta, omega_b) + p.gyro_std_dps.to_radians() * ngyro,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Purpose, stream};

    #[test]
    fn measures_height_flow_in_l_and_euler_yaw_rate() {
        let zero = SelfSensorConfig {
            height_std_m: 0.0,
            flow_std_mps: 0.0,
            imu_att_std_deg: 0.0,
            gyro_std_dps: 0.0,
            ..Default::default()
        };
        let (phi, theta, psi) = (0.1, -0.15, std::f64::consts::FRAC_PI_2);
        let q = UnitQuaternion::from_euler_angles(phi, theta, psi);
        // Body rates of a pure yaw rotation at 0.4 rad/s with φ, θ held.
        let psi_dot = 0.4;
        let omega_b = Vector3::new(
            -theta.sin() * psi_dot,
            phi.sin() * theta.cos() * psi_dot,
            phi.cos() * theta.cos() * psi_dot,
        );
        // Cross-check ω_b: the world angular velocity R ω_b must be (0, 0, ψ̇).
        assert!((q * omega_b - Vector3::new(0.0, 0.0, psi_dot)).norm() < 1e-12);
        let mut rng = stream(3, 0, Purpose::SelfSensors);
        let pos = Vector3::new(1.0, 2.0, 1.3);
        let vel = Vector3::new(0.0, 0.5, 0.1); // world +y = L +x for ψ = 90°
        let m = measure_self(&zero, &pos, &vel, &q, &omega_b, 0.0, &mut rng);
        assert!((m.height_m.unwrap() - 1.3).abs() < 1e-12);
        assert!((m.vel_h_l.unwrap() - Vector2::new(0.5, 0.0)).norm() < 1e-12);
        assert!((m.phi - phi).abs() < 1e-12 && (m.theta - theta).abs() < 1e-12);
        assert!((m.yaw_rate - psi_dot).abs() < 1e-12);
    }

    #[test]
    fn noise_levels_and_dropout() {
        let p = SelfSensorConfig {
            dropout_after_s: Some(10.0),
            ..Default::default()
        };
        let mut rng = stream(4, 0, Purpose::SelfSensors);
        let q = UnitQuaternion::identity();
        let (pos, vel, w) = (
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::zeros(),
            Vector3::zeros(),
        );
        let n = 4000;
        let (mut sh, mut sf) = (0.0, 0.0);
        for _ in 0..n {
            let m = measure_self(&p, &pos, &vel, &q, &w, 1.0, &mut rng);
            sh += (m.height_m.unwrap() - 1.0).powi(2);
            sf += m.vel_h_l.unwrap().norm_squared() / 2.0;
        }
        let (sh, sf) = ((sh / n as f64).sqrt(), (sf / n as f64).sqrt());
        assert!((sh - 0.07).abs() < 0.005, "height std {sh}");
        assert!((sf - 0.20).abs() < 0.01, "flow std {sf}");
        let m = measure_self(&p, &pos, &vel, &q, &w, 10.0, &mut rng);
        assert!(m.height_m.is_none() && m.vel_h_l.is_none());
    }
}
