//! Frames and rotations (MODEL §0). Conventions: `W` world (z up), `B` body (x front),
//! `L` flying frame (origin at the UAV, z = world z, yaw = ψ), `F` formation frame.
//! Euler angles are extrinsic x-y-z, `R = Rψ·Rθ·Rφ` (thesis L1700), which is nalgebra's
//! `UnitQuaternion::from_euler_angles(φ, θ, ψ)`.

use nalgebra::{UnitQuaternion, Vector2, Vector3};

/// Wraps an angle to (−π, π].
#[inline]
pub fn wrap_pi(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut x = a % two_pi;
    if x > std::f64::consts::PI {
        x -= two_pi;
    } else if x <= -std::f64::consts::PI {
        x += two_pi;
    }
    x
}

/// Rotates a horizontal vector by `angle` about +z (counter-clockwise seen from above).
#[inline]
pub fn rot2(angle: f64, v: &Vector2<f64>) -> Vector2<f64> {
    let (s, c) = angle.sin_cos();
    Vector2::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

/// Expresses a world vector in the flying frame of a vehicle with yaw `psi` (`R_ψᵀ v`).
#[inline]
pub fn world_to_flying(psi: f64, v_w: &Vector3<f64>) -> Vector3<f64> {
    let (s, c) = psi.sin_cos();
    Vector3::new(c * v_w.x + s * v_w.y, -s * v_w.x + c * v_w.y, v_w.z)
}

/// Expresses a flying-frame vector of a vehicle with yaw `psi` in the world frame (`R_ψ v`).
#[inline]
pub fn flying_to_world(psi: f64, v_l: &Vector3<f64>) -> Vector3<f64> {
    let (s, c) = psi.sin_cos();
    Vector3::new(c * v_l.x - s * v_l.y, s * v_l.x + c * v_l.y, v_l.z)
}

/// (φ, θ, ψ) of a body attitude, extrinsic x-y-z.
#[inline]
pub fn euler(q_wb: &UnitQuaternion<f64>) -> (f64, f64, f64) {
    q_wb.euler_angles()
}

/// Yaw ψ of a body attitude, computed without the full Euler decomposition.
#[inline]
pub fn yaw(q_wb: &UnitQuaternion<f64>) -> f64 {
    let q = q_wb.quaternion();
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flying_frame_round_trip_and_sign() {
        // A vehicle yawed +90° sees a point on world +y straight ahead (+x in L).
        let v_l = world_to_flying(std::f64::consts::FRAC_PI_2, &Vector3::new(0.0, 1.0, 0.3));
        assert!((v_l - Vector3::new(1.0, 0.0, 0.3)).norm() < 1e-12);
        let back = flying_to_world(std::f64::consts::FRAC_PI_2, &v_l);
        assert!((back - Vector3::new(0.0, 1.0, 0.3)).norm() < 1e-12);
    }

    #[test]
    fn yaw_matches_euler() {
        let q = UnitQuaternion::from_euler_angles(0.1, -0.2, 2.5);
        assert!((yaw(&q) - 2.5).abs() < 1e-12);
        assert!((wrap_pi(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_pi(-0.5) + 0.5).abs() < 1e-15);
    }
}
