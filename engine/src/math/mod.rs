//! Frames and rotations (MODEL §0). Conventions: `W` world (z up), `B` body (x front),
//! `L` flying frame (origin at the UAV, z = world z, yaw = ψ), `F` formation frame.
//! Euler angles are extrinsic x-y-z, `R = Rψ·Rθ·Rφ` (thesis §3.2, L1706–1761), which is nalgebra's
//! `UnitQuaternion::from_euler_angles(φ, θ, ψ)`.

pub mod geom;

use nalgebra::{Matrix4, UnitQuaternion, Vector2, Vector3};

/// Wraps an angle to (−π, π].
///
/// An angle already inside is returned as it is, without the `fmod` (a libm call): there
/// `a % 2π` is `a` itself (|a| < 2π) and neither correction applies, so the answer is the same
/// bits. Nearly every caller (filters' ψ after one step) wraps an angle that is already inside.
#[inline]
pub fn wrap_pi(a: f64) -> f64 {
    if a > -std::f64::consts::PI && a <= std::f64::consts::PI {
        return a;
    }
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

/// atan(z) for |z| ≤ 1, a fifth-order odd minimax polynomial in z (max error ≈ 1e-5 rad).
#[inline]
fn atan_unit(z: f64) -> f64 {
    let z2 = z * z;
    z * (0.999_866_0
        + z2 * (-0.330_299_5 + z2 * (0.180_141_0 + z2 * (-0.085_133_0 + z2 * 0.020_835_1))))
}

/// atan2 with a polynomial core (max error ≈ 1e-5 rad = 0.0006°). Used where a libm atan2 per
/// physics step would dominate the cost (the AHRS of the inner loop) and the error is far below
/// the sensor's own (the AHRS bias is 0.5°); deterministic, no fast-math.
#[inline]
pub fn atan2_fast(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    if ax == 0.0 && ay == 0.0 {
        return 0.0;
    }
    let a = if ay <= ax {
        atan_unit(ay / ax)
    } else {
        FRAC_PI_2 - atan_unit(ax / ay)
    };
    let a = if x < 0.0 { PI - a } else { a };
    if y < 0.0 { -a } else { a }
}

/// Roll and pitch (φ, θ) of a body attitude (extrinsic x-y-z), from the third row of R:
/// `R_20 = −sin θ`, `R_21 = sin φ cos θ`, `R_22 = cos φ cos θ`, with [`atan2_fast`].
#[inline]
pub fn tilt_fast(q_wb: &UnitQuaternion<f64>) -> (f64, f64) {
    let q = q_wb.quaternion();
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    let r20 = 2.0 * (x * z - w * y);
    let r21 = 2.0 * (y * z + w * x);
    let r22 = 1.0 - 2.0 * (x * x + y * y);
    let phi = atan2_fast(r21, r22);
    let theta = atan2_fast(-r20, (r21 * r21 + r22 * r22).sqrt());
    (phi, theta)
}

/// `max(a, b)` as one compare-and-select (`maxsd` on x86): `a` when `a > b`, else `b`, so
/// `b` when either is NaN — the same as `f64::max` whenever `b` (the bound) is not NaN, but
/// without its NaN fix-up sequence (`f64::max` must return the non-NaN operand whichever it
/// is), which was about 1 k instructions per IR pair-report in the Eq 5.11 energy lanes and
/// the clamps of the RSS model. The two differ only in which zero `max(−0, +0)` returns.
#[inline(always)]
pub fn fmax(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}

/// Inverse of a symmetric positive-definite 4×4 matrix through its Cholesky factor,
/// `M⁻¹ = L⁻ᵀ L⁻¹` — the IR pose EKF's information-form update (`pose_ekf`) needs two per
/// report; this is about a third of the work of a general cofactor inverse, reads only the
/// upper triangle, returns an exactly symmetric result, and fails (`None`) precisely when `M`
/// is not numerically positive definite (a covariance that has lost definiteness).
#[inline]
pub fn inv_spd4(m: &Matrix4<f64>) -> Option<Matrix4<f64>> {
    // L (lower) stored row-major in `l`, with the reciprocal diagonal in `d`.
    let mut l = [[0.0f64; 4]; 4];
    let mut d = [0.0f64; 4];
    for j in 0..4 {
        let mut s = m[(j, j)];
        for k in 0..j {
            s -= l[j][k] * l[j][k];
        }
        // 0 < s < ∞ is "positive and finite" (NaN fails both) in two compares; `is_finite`
        // is an integer classification of the bits, ~20 instructions per pivot here.
        if !(s > 0.0 && s < f64::INFINITY) {
            return None;
        }
        let ljj = s.sqrt();
        l[j][j] = ljj;
        d[j] = 1.0 / ljj;
        for i in j + 1..4 {
            let mut s = m[(j, i)];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            l[i][j] = s * d[j];
        }
    }
    // W = L⁻¹ (lower), by forward substitution column by column.
    let mut w = [[0.0f64; 4]; 4];
    for c in 0..4 {
        w[c][c] = d[c];
        for r in c + 1..4 {
            let mut s = 0.0;
            for k in c..r {
                s -= l[r][k] * w[k][c];
            }
            w[r][c] = s * d[r];
        }
    }
    // M⁻¹ = Wᵀ W: entry (i, j) = Σ_{k ≥ max(i, j)} w[k][i] w[k][j].
    let mut out = Matrix4::zeros();
    for i in 0..4 {
        for j in i..4 {
            let mut s = 0.0;
            for row in w.iter().skip(j) {
                s += row[i] * row[j];
            }
            out[(i, j)] = s;
            out[(j, i)] = s;
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The in-range fast path of `wrap_pi` gives exactly the bits of the fmod form.
    #[test]
    fn wrap_pi_fast_path_matches_the_fmod_form_bitwise() {
        use std::f64::consts::{PI, TAU};
        let slow = |a: f64| {
            let mut x = a % TAU;
            if x > PI {
                x -= TAU;
            } else if x <= -PI {
                x += TAU;
            }
            x
        };
        let mut cases = vec![0.0, -0.0, PI, -PI, 3.2, -3.2, 7.0, -7.0, 1e-300, f64::NAN];
        cases.extend((-400..=400).map(|k| k as f64 * 0.0173));
        cases.extend([
            PI.next_up(),
            (-PI).next_up(),
            PI.next_down(),
            (-PI).next_down(),
        ]);
        for a in cases {
            assert_eq!(wrap_pi(a).to_bits(), slow(a).to_bits(), "{a}");
        }
    }

    #[test]
    fn fmax_is_f64_max_for_a_non_nan_bound() {
        let xs = [
            -3.5,
            -0.0,
            0.0,
            1e-300,
            2.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        for &a in &xs {
            for &b in xs.iter().filter(|b| !b.is_nan()) {
                let (f, m) = (fmax(a, b), a.max(b));
                assert!(f == m || (f == 0.0 && m == 0.0), "{a} {b}: {f} vs {m}");
            }
        }
    }

    #[test]
    fn flying_frame_round_trip_and_sign() {
        // A vehicle yawed +90° sees a point on world +y straight ahead (+x in L).
        let v_l = world_to_flying(std::f64::consts::FRAC_PI_2, &Vector3::new(0.0, 1.0, 0.3));
        assert!((v_l - Vector3::new(1.0, 0.0, 0.3)).norm() < 1e-12);
        let back = flying_to_world(std::f64::consts::FRAC_PI_2, &v_l);
        assert!((back - Vector3::new(0.0, 1.0, 0.3)).norm() < 1e-12);
    }

    #[test]
    fn fast_tilt_matches_euler() {
        for k in 0..2000 {
            let a = k as f64 * 0.37;
            let (phi, theta, psi) = ((a.sin()) * 1.2, (a * 1.7).cos() * 1.2, a * 3.1);
            let q = UnitQuaternion::from_euler_angles(phi, theta, psi);
            let (p, t) = tilt_fast(&q);
            assert!(
                (p - phi).abs() < 2e-5 && (t - theta).abs() < 2e-5,
                "{phi} {theta} -> {p} {t}"
            );
        }
        for &(y, x) in &[
            (0.0, -1.0),
            (-1e-3, -1.0),
            (1.0, 0.0),
            (-1.0, 0.0),
            (0.3, -0.2),
        ] {
            assert!((atan2_fast(y, x) - f64::atan2(y, x)).abs() < 2e-5);
        }
    }

    #[test]
    fn spd4_inverse_matches_the_general_inverse_and_rejects_indefinite() {
        let a = Matrix4::new(
            1.0, 0.2, -0.3, 0.1, //
            0.0, 2.0, 0.5, -0.2, //
            0.3, 0.1, 1.5, 0.4, //
            -0.1, 0.0, 0.2, 0.7,
        );
        let m = a * a.transpose() + Matrix4::identity() * 0.1;
        let inv = inv_spd4(&m).expect("SPD");
        let reference = m.try_inverse().unwrap();
        assert!((inv - reference).norm() < 1e-12 * reference.norm());
        assert_eq!(inv, inv.transpose());
        let mut bad = m;
        bad[(2, 2)] = -1.0;
        assert!(inv_spd4(&bad).is_none());
        assert!(inv_spd4(&Matrix4::zeros()).is_none());
    }

    #[test]
    fn yaw_matches_euler() {
        let q = UnitQuaternion::from_euler_angles(0.1, -0.2, 2.5);
        assert!((yaw(&q) - 2.5).abs() < 1e-12);
        assert!((wrap_pi(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_pi(-0.5) + 0.5).abs() < 1e-15);
    }
}
