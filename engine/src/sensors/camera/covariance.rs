//! Measurement noise model of the camera system, thesis §5.1.1.3 Eqs 5.5–5.8 (L4700–4790) and
//! the fit of §7.1.1.2 (L8830–8840).
//!
//! Eq 5.6 `δe = e²/(l f) δp_l` (range error, growing with e²) and Eq 5.8 `δθ = δp_c / f`
//! (bearing error, constant) — both without the cos² factors, i.e. their maxima — motivate a
//! longitudinal–transversal covariance: an ellipsoid with its major axis along the line of sight
//! and the two transversal axes equal. The thesis then fitted both axes as **linear functions of
//! the range** through σ_long = 0.15 m and σ_trans = 0.03 m at 3 m (§7.1.1.2, L8836–8840); that fit
//! is what is implemented (MODEL §5). The spherical (0.15 m)² model is the baseline of Fig 7.5.

use super::config::CameraCovariance;
use nalgebra::{Matrix3, Vector3};

/// Eq 5.6 without the cosine: the maximum range error \[m\] at range `e_m` of a marker of
/// circumsphere `l_m` seen by a camera of focal length `f_px` with pixel error `dp_px`.
#[inline]
pub fn eq_5_6_range_error(e_m: f64, l_m: f64, f_px: f64, dp_px: f64) -> f64 {
    e_m * e_m / (l_m * f_px) * dp_px
}

/// Eq 5.5 without the cosine: the image diameter of the marker's circumsphere \[px\].
#[inline]
pub fn eq_5_5_marker_px(e_m: f64, l_m: f64, f_px: f64) -> f64 {
    l_m * f_px / e_m
}

/// Eq 5.8 without the cosine: the maximum bearing error \[rad\] for a centre error `dp_px`.
#[inline]
pub fn eq_5_8_bearing_error(f_px: f64, dp_px: f64) -> f64 {
    dp_px / f_px
}

/// Parameters of the reported covariance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CovarianceParams {
    /// Which model.
    pub model: CameraCovariance,
    /// σ_long at the reference range \[m\].
    pub sigma_long_m: f64,
    /// σ_trans at the reference range \[m\].
    pub sigma_trans_m: f64,
    /// Reference range \[m\].
    pub ref_range_m: f64,
    /// σ of the spherical model \[m\].
    pub sigma_spherical_m: f64,
}

/// Ranges below this use the σ's of this range [m]: keeps the covariance away from zero for a
/// marker very close to the camera.
const MIN_RANGE_M: f64 = 0.3;

impl CovarianceParams {
    /// (σ_long, σ_trans) at range `e_m` \[m\] (linear in range, §7.1.1.2).
    #[inline]
    pub fn sigmas(&self, e_m: f64) -> (f64, f64) {
        let s = e_m.max(MIN_RANGE_M) / self.ref_range_m;
        (self.sigma_long_m * s, self.sigma_trans_m * s)
    }

    /// Covariance in the camera frame of a measurement at camera-frame position `x_c`.
    #[inline]
    pub fn camera_frame(&self, x_c: &Vector3<f64>) -> Matrix3<f64> {
        match self.model {
            CameraCovariance::Spherical => Matrix3::identity() * self.sigma_spherical_m.powi(2),
            CameraCovariance::Ellipse => {
                let e = x_c.norm();
                let (sl, st) = self.sigmas(e);
                let u = if e > 1e-9 { x_c / e } else { Vector3::x() };
                // σ_t² I + (σ_l² − σ_t²) u uᵀ: σ_l along the line of sight, σ_t across it.
                Matrix3::identity() * (st * st) + u * u.transpose() * (sl * sl - st * st)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(model: CameraCovariance) -> CovarianceParams {
        CovarianceParams {
            model,
            sigma_long_m: 0.15,
            sigma_trans_m: 0.03,
            ref_range_m: 3.0,
            sigma_spherical_m: 0.15,
        }
    }

    #[test]
    fn ellipse_axes_along_and_across_the_line_of_sight() {
        let p = params(CameraCovariance::Ellipse);
        let x = Vector3::new(2.0, 2.0, 1.0); // range 3 m
        let c = p.camera_frame(&x);
        let u = x.normalize();
        let t = Vector3::new(-1.0, 1.0, 0.0).normalize();
        assert!(((u.transpose() * c * u)[0] - 0.15f64.powi(2)).abs() < 1e-12);
        assert!(((t.transpose() * c * t)[0] - 0.03f64.powi(2)).abs() < 1e-12);
        // Linear in range: half the σ's at 1.5 m.
        let c2 = p.camera_frame(&(x * 0.5));
        assert!(((u.transpose() * c2 * u)[0].sqrt() - 0.075).abs() < 1e-12);
        let s = params(CameraCovariance::Spherical).camera_frame(&x);
        assert!((s - Matrix3::identity() * 0.0225).norm() < 1e-12);
    }

    #[test]
    fn eq_5_6_scales_with_range_squared_and_inverse_focal_length() {
        let a = eq_5_6_range_error(3.0, 0.28, 220.0, 2.5);
        assert!((a - 9.0 / (0.28 * 220.0) * 2.5).abs() < 1e-12);
        assert!((eq_5_6_range_error(1.5, 0.28, 220.0, 2.5) - a / 4.0).abs() < 1e-12);
        // The literature camera (752 px, same FOV): f = 2.35 × 220; 2.35× smaller errors.
        let lit = eq_5_6_range_error(3.0, 0.28, 2.35 * 220.0, 2.5);
        assert!((a / lit - 2.35).abs() < 1e-12);
        assert!((eq_5_8_bearing_error(220.0, 2.5).to_degrees() - 0.651).abs() < 1e-3);
        assert!((eq_5_5_marker_px(3.0, 0.28, 220.0) - 20.533).abs() < 1e-3);
    }
}
