//! True quadrotor state integrated by the rigid-body step (thesis §3.2, Eq 3.6).

use nalgebra::{UnitQuaternion, Vector3};

/// The true state of one quadrotor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuadState {
    /// Position of the centre of mass in the world frame \[m\]; z = 0 is the ground.
    pub pos_w: Vector3<f64>,
    /// Velocity in the world frame [m/s].
    pub vel_w: Vector3<f64>,
    /// Attitude: rotation from body to world (`R = Rψ·Rθ·Rφ`).
    pub q_wb: UnitQuaternion<f64>,
    /// Angular velocity in the body frame [rad/s].
    pub omega_b: Vector3<f64>,
    /// Actual rotor speeds (propellers 1–4 = front, right, rear, left) [rad/s].
    pub rotor_omega: [f64; 4],
}

impl QuadState {
    /// Motionless, level, motors stopped, at `pos_w` with heading `yaw` \[rad\].
    pub fn at_rest(pos_w: Vector3<f64>, yaw: f64) -> Self {
        Self {
            pos_w,
            vel_w: Vector3::zeros(),
            q_wb: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            omega_b: Vector3::zeros(),
            rotor_omega: [0.0; 4],
        }
    }

    /// Whether every component is finite (a NaN ends a run as diverged).
    pub fn is_finite(&self) -> bool {
        let q = self.q_wb.quaternion();
        self.pos_w.iter().all(|x| x.is_finite())
            && self.vel_w.iter().all(|x| x.is_finite())
            && q.coords.iter().all(|x| x.is_finite())
            && self.omega_b.iter().all(|x| x.is_finite())
            && self.rotor_omega.iter().all(|x| x.is_finite())
    }
}
