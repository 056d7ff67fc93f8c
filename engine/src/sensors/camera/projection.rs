//! Pin-hole camera model, thesis §5.1.1.3 Eq 5.4 (L4690) and Eq 5.9 (L4800), with the optional
//! radial distortion of §7.1.1.1 (L8660, "a simple radial distortion model").
//!
//! Camera frame C (MODEL §0): x along the optical axis (forward), y left, z up. Image frame:
//! u to the right, v down, origin at the top-left pixel corner, principal point (u0, v0) at the
//! image centre. Eq 5.4: `u − u0 = −f y/x`, and likewise `v − v0 = −f z/x`.

use nalgebra::{Vector2, Vector3};

/// Intrinsic parameters of one camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    /// Image width N_ph \[px\].
    pub width_px: f64,
    /// Image height N_pv \[px\].
    pub height_px: f64,
    /// Focal length f \[px\] (square pixels).
    pub f_px: f64,
    /// Principal point u0 \[px\].
    pub u0: f64,
    /// Principal point v0 \[px\].
    pub v0: f64,
    /// Radial distortion k1 on normalised coordinates.
    pub k1: f64,
    /// Radial distortion k2.
    pub k2: f64,
}

/// Depth below which a point is treated as not in front of the camera \[m\] (avoids the
/// singularity of Eq 5.4 at x = 0).
pub const MIN_DEPTH_M: f64 = 0.02;

impl Intrinsics {
    /// A centred, undistorted pin-hole camera.
    pub fn pinhole(width_px: u32, height_px: u32, f_px: f64) -> Self {
        Self {
            width_px: width_px as f64,
            height_px: height_px as f64,
            f_px,
            u0: 0.5 * width_px as f64,
            v0: 0.5 * height_px as f64,
            k1: 0.0,
            k2: 0.0,
        }
    }

    /// Eq 5.9 inverted: horizontal FOV θ_h = 2 atan(N_ph / 2f) \[rad\] (undistorted).
    pub fn hfov_rad(&self) -> f64 {
        2.0 * (0.5 * self.width_px / self.f_px).atan()
    }

    /// Vertical FOV θ_v = 2 atan(N_pv / 2f) \[rad\] (undistorted).
    pub fn vfov_rad(&self) -> f64 {
        2.0 * (0.5 * self.height_px / self.f_px).atan()
    }

    #[inline]
    fn distortion(&self, r2: f64) -> f64 {
        1.0 + r2 * (self.k1 + self.k2 * r2)
    }

    /// Eq 5.4 (+ radial distortion): pixel of a camera-frame point, `None` when it is not in
    /// front of the camera. The pixel may lie outside the image (see [`Self::in_image`]).
    #[inline]
    pub fn project(&self, p_c: &Vector3<f64>) -> Option<Vector2<f64>> {
        if p_c.x < MIN_DEPTH_M {
            return None;
        }
        let a = p_c.y / p_c.x;
        let b = p_c.z / p_c.x;
        let d = self.distortion(a * a + b * b);
        Some(Vector2::new(
            self.u0 - self.f_px * a * d,
            self.v0 - self.f_px * b * d,
        ))
    }

    /// Whether a pixel lies inside the image.
    #[inline]
    pub fn in_image(&self, px: &Vector2<f64>) -> bool {
        px.x >= 0.0 && px.x < self.width_px && px.y >= 0.0 && px.y < self.height_px
    }

    /// Unit bearing (camera frame) of a pixel: the inverse of [`Self::project`], undistorting by
    /// fixed-point iteration (the calibrated camera of §7.1.1.1 knows its own distortion).
    #[inline]
    pub fn bearing(&self, px: &Vector2<f64>) -> Vector3<f64> {
        let ad = (self.u0 - px.x) / self.f_px;
        let bd = (self.v0 - px.y) / self.f_px;
        let (mut a, mut b) = (ad, bd);
        if self.k1 != 0.0 || self.k2 != 0.0 {
            for _ in 0..8 {
                let d = self.distortion(a * a + b * b);
                a = ad / d;
                b = bd / d;
            }
        }
        Vector3::new(1.0, a, b).normalize()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::camera::config::focal_from_hfov;

    #[test]
    fn eq_5_4_signs_and_eq_5_9_round_trip() {
        let c = Intrinsics::pinhole(320, 240, focal_from_hfov(320, 90.0));
        assert!((c.f_px - 160.0).abs() < 1e-9);
        assert!((c.hfov_rad().to_degrees() - 90.0).abs() < 1e-9);
        // A point to the left (+y) and above (+z) lands left of and above the centre.
        let px = c.project(&Vector3::new(2.0, 0.5, 0.25)).unwrap();
        assert!((px.x - (160.0 - 40.0)).abs() < 1e-9 && (px.y - (120.0 - 20.0)).abs() < 1e-9);
        // 45° to the side is the image edge of a 90° camera.
        let edge = c.project(&Vector3::new(1.0, -1.0, 0.0)).unwrap();
        assert!((edge.x - 320.0).abs() < 1e-9 && !c.in_image(&edge));
        assert!(c.project(&Vector3::new(-1.0, 0.0, 0.0)).is_none());
        let real = Intrinsics::pinhole(320, 240, 220.0);
        assert!((real.hfov_rad().to_degrees() - 72.05).abs() < 0.05);
    }

    #[test]
    fn bearing_inverts_projection_with_distortion() {
        let mut c = Intrinsics::pinhole(320, 240, 220.0);
        c.k1 = -0.15;
        c.k2 = 0.02;
        for p in [
            Vector3::new(1.0, 0.3, -0.2),
            Vector3::new(3.0, -1.5, 0.9),
            Vector3::new(2.0, 0.0, 0.0),
        ] {
            let b = c.bearing(&c.project(&p).unwrap());
            assert!((b - p.normalize()).norm() < 1e-7, "{p} -> {b}");
        }
    }
}
