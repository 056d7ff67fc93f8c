//! Mixer, split as PX4 does: the effectiveness matrix E from the geometry of
//! Eqs 3.1, 3.3 and `r_m × F_m` (see `dynamics::propellers`), `(F, τx, τy, τz) = E · ω²`, and an
//! allocation with the inverse E⁻¹ precomputed once.
//!
//! Saturation priority (roll/pitch > thrust > yaw; yaw authority d ω² is weak and yaw errors are
//! harmless to the formation for a moment, a roll/pitch error is not):
//! 1. the roll/pitch differential is scaled down only if its spread exceeds the whole range
//!    `[ω_min², ω_max²]`;
//! 2. the collective (thrust) is shifted just enough to fit that differential in the range;
//! 3. the yaw differential is added scaled by the largest factor in [0, 1] that still fits.
//!
//! The collective direction (1,1,1,1) changes thrust only, because every torque row of E sums
//! to zero.

use crate::dynamics::QuadrotorConfig;
use nalgebra::{Matrix4, Vector3, Vector4};

/// Effectiveness E and allocation E⁻¹ of a quadrotor, with rotor-speed limits.
#[derive(Clone, Debug, PartialEq)]
pub struct Mixer {
    effectiveness: Matrix4<f64>,
    allocation: Matrix4<f64>,
    u_min: f64,
    u_max: f64,
}

impl Mixer {
    /// Builds E from the rotor geometry of `qp` and inverts it.
    pub fn new(qp: &QuadrotorConfig) -> Self {
        let e = qp.effectiveness();
        // `QuadrotorConfig::issues` refuses a vehicle whose E does not invert, so a validated
        // scenario never reaches the panic.
        let allocation = e
            .try_inverse()
            .expect("quadrotor effectiveness is invertible");
        Self {
            effectiveness: e,
            allocation,
            u_min: qp.omega_min_rads * qp.omega_min_rads,
            u_max: qp.omega_max_rads * qp.omega_max_rads,
        }
    }

    /// The effectiveness matrix E: `(F, τx, τy, τz) = E · (ω1², …, ω4²)`.
    pub fn effectiveness(&self) -> &Matrix4<f64> {
        &self.effectiveness
    }

    /// Thrust \[N\] and body torque [N·m] that rotor speeds `omega` [rad/s] produce (no noise).
    #[inline]
    pub fn wrench(&self, omega: &[f64; 4]) -> (f64, Vector3<f64>) {
        let u = Vector4::new(
            omega[0] * omega[0],
            omega[1] * omega[1],
            omega[2] * omega[2],
            omega[3] * omega[3],
        );
        let w = self.effectiveness * u;
        (w[0], Vector3::new(w[1], w[2], w[3]))
    }

    /// Rotor speeds [rad/s] for a total thrust `thrust_n` \[N\] and body torque `torque_b` [N·m],
    /// within the motor limits, with the saturation priority of the module comment.
    #[inline]
    pub fn allocate(&self, thrust_n: f64, torque_b: &Vector3<f64>) -> [f64; 4] {
        let a = &self.allocation;
        let (lo, hi) = (self.u_min, self.u_max);
        let mut rp = [0.0; 4];
        let mut yaw = [0.0; 4];
        for m in 0..4 {
            rp[m] = a[(m, 1)] * torque_b.x + a[(m, 2)] * torque_b.y;
            yaw[m] = a[(m, 3)] * torque_b.z;
        }
        let (mut rp_min, mut rp_max) = (rp[0], rp[0]);
        for &v in &rp[1..] {
            rp_min = rp_min.min(v);
            rp_max = rp_max.max(v);
        }
        let spread = rp_max - rp_min;
        if spread > hi - lo {
            let k = (hi - lo) / spread;
            for v in &mut rp {
                *v *= k;
            }
            rp_min *= k;
            rp_max *= k;
        }
        // Collective ω² = F / (4b); shifted to fit the roll/pitch differential.
        let collective = a[(0, 0)] * thrust_n;
        let collective = collective.max(lo - rp_min).min(hi - rp_max);
        let mut u = [0.0; 4];
        let mut fits = true;
        for m in 0..4 {
            u[m] = collective + rp[m];
            let v = u[m] + yaw[m];
            fits &= v >= lo && v <= hi;
        }
        // Divisions only when the full yaw demand does not fit (rare in flight).
        let k_yaw = if fits {
            1.0
        } else {
            let mut k: f64 = 1.0;
            for m in 0..4 {
                let y = yaw[m];
                if y > 0.0 {
                    k = k.min((hi - u[m]) / y);
                } else if y < 0.0 {
                    k = k.min((lo - u[m]) / y);
                }
            }
            k.max(0.0)
        };
        let mut omega = [0.0; 4];
        for m in 0..4 {
            omega[m] = (u[m] + k_yaw * yaw[m]).clamp(lo, hi).sqrt();
        }
        omega
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn allocation_round_trips_when_unsaturated() {
        let qp = QuadrotorConfig::default();
        let mx = Mixer::new(&qp);
        let torque = Vector3::new(0.05, -0.08, 0.004);
        let w = mx.allocate(qp.hover_thrust_n(), &torque);
        let (f, t) = mx.wrench(&w);
        assert!((f - qp.hover_thrust_n()).abs() < 1e-9);
        assert!((t - torque).norm() < 1e-9, "{t:?}");
        // Hover: equal rotors at the hover speed, zero torque.
        let w = mx.allocate(qp.hover_thrust_n(), &Vector3::zeros());
        for wm in w {
            assert!((wm - qp.hover_omega_rads()).abs() < 1e-9);
        }
        // E agrees with the dynamics' wrench.
        let w = [300.0, 420.0, 380.0, 510.0];
        let (f, t) = mx.wrench(&w);
        let (f2, t2) = crate::dynamics::body_wrench(&qp, &w, &[1.0; 4]);
        assert!((f - f2).abs() < 1e-12 && (t - t2).norm() < 1e-12);
    }

    #[test]
    fn clipping_respects_limits_and_priorities() {
        let qp = QuadrotorConfig {
            omega_min_rads: 100.0,
            ..Default::default()
        };
        let mx = Mixer::new(&qp);
        let in_limits = |w: &[f64; 4]| {
            w.iter()
                .all(|&x| x >= qp.omega_min_rads - 1e-9 && x <= qp.omega_max_rads + 1e-9)
        };
        for (f, t) in [
            (100.0, Vector3::new(0.0, 0.0, 0.0)),
            (0.0, Vector3::new(0.0, 0.0, 0.0)),
            (qp.hover_thrust_n(), Vector3::new(5.0, -5.0, 1.0)),
            (qp.hover_thrust_n(), Vector3::new(0.0, 0.0, -1.0)),
        ] {
            assert!(in_limits(&mx.allocate(f, &t)));
        }
        // A yaw demand beyond authority is cut, thrust and roll torque are kept.
        let torque = Vector3::new(0.1, 0.0, 1.0);
        let w = mx.allocate(qp.hover_thrust_n(), &torque);
        let (f, t) = mx.wrench(&w);
        assert!((f - qp.hover_thrust_n()).abs() < 1e-9 && (t.x - 0.1).abs() < 1e-9);
        assert!(t.z > 0.0 && t.z < 1.0);
        // Near full thrust the collective gives way to the roll/pitch torque.
        let w = mx.allocate(qp.max_total_thrust_n(), &Vector3::new(0.0, 0.2, 0.0));
        let (f, t) = mx.wrench(&w);
        assert!((t.y - 0.2).abs() < 1e-9 && f < qp.max_total_thrust_n());
    }
}
