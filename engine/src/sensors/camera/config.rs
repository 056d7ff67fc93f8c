//! The `[sensor.camera]` section (§5.1.1; MODEL §5): the camera's preset, image, marker, noise,
//! pruning thresholds, covariance model, timing and ID code, with their checks. The system
//! resolves it into [`CameraParams`](super::CameraParams).

use crate::issue::ConfigIssue;
use serde::{Deserialize, Serialize};

/// Which camera a `sensor.camera` section starts from (MODEL §5). Explicit `focal_px` or
/// `hfov_deg` override the preset's focal length; every other key overrides its own default.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraPreset {
    /// The thesis's real camera (Caspa FS): 320×240 px, calibrated f = 220 px (§7.1.1.2, L8926),
    /// i.e. ≈ 72° × 57° by Eq 5.9. Used by the §7.1.1 characterisation (Table 7.1, Fig 7.6).
    Real,
    /// The simulated camera of the §7.2 formation scenarios: 90° horizontal FOV (§7.2.1, L9844), so
    /// f = 160 px at 320 px by Eq 5.9.
    Sim90,
}

impl CameraPreset {
    /// The preset's focal length \[px\] for an image `width_px` wide.
    pub fn focal_px(self, width_px: u32) -> f64 {
        match self {
            CameraPreset::Real => 220.0 * width_px as f64 / 320.0,
            CameraPreset::Sim90 => focal_from_hfov(width_px, 90.0),
        }
    }

    /// The preset's pixel-noise model (the bound is `pixel_noise_px` for both).
    ///
    /// - `sim90`: uniform on the disc \[thesis: the simulated blobs were perturbed "according to
    ///   a maximum of 2.5 pixels around the ideal blob position", §6.2.1, L8250; uniform on the
    ///   disc is our reading of a perturbation known only by its maximum: every offset within
    ///   the bound equally likely, none beyond it\].
    /// - `real`: a Gaussian of σ = 0.25 px truncated at the bound \[fitted: σ set so that the
    ///   P3P range errors meet Table 7.1 (< 20 cm at 3 m, ≈ 28 cm at 3.5 m, 99.7 % quantile);
    ///   Table 7.1's range rows therefore calibrate this value and are not evidence for the
    ///   camera model. Eq 5.6 with the thesis's δp = 2.5 px predicts 0.365 m at 3 m and 0.497 m
    ///   at 3.5 m for this camera\].
    pub fn pixel_noise(self) -> PixelNoise {
        match self {
            CameraPreset::Real => PixelNoise::Gaussian { std_px: 0.25 },
            CameraPreset::Sim90 => PixelNoise::UniformDisc {},
        }
    }
}

/// How each blob centre is displaced in the image (§6.2.1, L8250). Every model stays within
/// `pixel_noise_px` (δp of Eq 5.6); the draws come from the observer's relative-sensor stream,
/// independently per blob and frame. In TOML: `pixel_noise = { kind = "uniform_disc" }` or
/// `pixel_noise = { kind = "gaussian", std_px = 0.25 }`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PixelNoise {
    /// Uniform on the disc of radius `pixel_noise_px` (σ = radius / 2 per axis).
    UniformDisc {},
    /// Isotropic 2-D Gaussian of σ `std_px` per axis, redrawn until its norm is within
    /// `pixel_noise_px` (a truncated Gaussian).
    Gaussian {
        /// σ per axis before truncation \[px\].
        std_px: f64,
    },
}

/// Eq 5.9: `f = N_ph / (2 tan(θ_h / 2))` \[px\], `hfov_deg` in degrees.
pub fn focal_from_hfov(width_px: u32, hfov_deg: f64) -> f64 {
    width_px as f64 / (2.0 * (0.5 * hfov_deg.to_radians()).tan())
}

/// Which measurement covariance the camera reports (§5.1.1.3, Fig 7.5).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraCovariance {
    /// Longitudinal–transversal ellipse (Eqs 5.5–5.8) with axes linear in range.
    Ellipse,
    /// Spherical (σ_sph)² I, the worse baseline of Fig 7.5.
    Spherical,
}

/// Camera-based relative positioning system (§5.1.1; MODEL §5). Defaults are the thesis's values
/// where it gives them; the rest are chosen and say why. Angles in degrees, times in ms.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Starting camera: `real` (f = 220 px) or `sim90` (90° horizontal FOV) [default `sim90`,
    /// the camera of the formation scenarios].
    pub preset: CameraPreset,
    /// Image width \[px\] (thesis: 320).
    pub width_px: u32,
    /// Image height \[px\] (thesis: 240).
    pub height_px: u32,
    /// Horizontal FOV \[deg\]; none = from the preset (or from `focal_px`).
    pub hfov_deg: Option<f64>,
    /// Focal length \[px\]; when given it wins, and must agree with `hfov_deg` by Eq 5.9 if that is
    /// given too (within 1 %).
    pub focal_px: Option<f64>,
    /// Radial distortion k1 of `r_d = r (1 + k1 r² + k2 r⁴)` on normalised coordinates
    /// [chosen: 0, the calibrated pinhole of §5.1.1.3]. The extraction undistorts with the same
    /// coefficients (a calibrated camera); blob merging and FOV see the distorted image.
    pub k1: f64,
    /// Radial distortion k2 [chosen: 0].
    pub k2: f64,
    /// Bound of the pixel noise of each blob centre, δp of Eq 5.6 \[px\] (thesis: at most
    /// 2.5 px, §6.2.1, L8250, the value found in §7.1.1.2), for every noise model.
    pub pixel_noise_px: f64,
    /// The distribution inside the bound; none = the preset's ([`CameraPreset::pixel_noise`]:
    /// `sim90` uniform on the disc \[thesis\], `real` a Gaussian of σ 0.25 px \[fitted to Table
    /// 7.1\]).
    pub pixel_noise: Option<PixelNoise>,
    /// Marker circumsphere diameter \[m\] (thesis: 0.28 m, §5.1.1.4, L4947); the §5.1.1.4 layout is
    /// scaled about the body centre to this size.
    pub marker_circumsphere_m: f64,
    /// Beacon diffuser diameter \[m\] (thesis: 2 cm, §5.1.1.4, L4953).
    pub diffuser_m: f64,
    /// Halo added to a beacon blob's geometric diameter \[px\] [chosen: 1.5 px: an active LED
    /// saturates the pixels around its diffuser, so far blobs stay a few pixels wide].
    pub blob_halo_px: f64,
    /// Blobs whose centres are closer than this merge into one \[px\] [chosen: 4.5 px, the
    /// constant merge threshold of §7.1.1.3, L9103–9105; with the real camera the closest beacon
    /// pair of the layout merges at ≈ 3.9 m head-on, ending detection near 3.5–4 m as in
    /// §7.1.1.2, L8985].
    pub merge_px: f64,
    /// σc1: blobs with fewer pixels are dropped \[px\] [chosen: 2.0].
    pub sigma_c1_px: f64,
    /// σc2: maximum of h1 (std of the pairwise blob distances / mean blob pixel count); none =
    /// computed from the marker and camera like Fig 7.2 (the maximum over poses at ranges
    /// ≥ `prune_min_range_m`, plus 25 %).
    pub sigma_c2: Option<f64>,
    /// σc3: maximum of h2 (std of the blob pixel counts) \[px\]; none = computed like σc2.
    pub sigma_c3: Option<f64>,
    /// Closest range the pruning thresholds must admit \[m\] [chosen: 0.5 m].
    pub prune_min_range_m: f64,
    /// σc4 = this × `pixel_noise_px` \[px\]: the maximum reprojection error of the fourth beacon
    /// (§7.1.1.1, L8644: proportional to the Eq 5.8 pixel error with a manual constant)
    /// [chosen: 2.0].
    pub sigma_c4_factor: f64,
    /// σc5: minimum pixel count of an ID blob \[px\] [chosen: 2.0].
    pub sigma_c5_px: f64,
    /// The ID beacon is searched within `max(3 px, 0.15 × the marker's image diameter)` of its
    /// predicted projection (the ROI "computed from the predicted distance", §5.1.1.1,
    /// L4415–4418; the thesis gives no constant) plus this × `pixel_noise_px` \[chosen: 3.0: the
    /// ID blob's own offset (≤ δp) plus the error of its predicted projection, which comes from
    /// a pose solved on blobs displaced by up to δp and reaches ≈ 2 δp at 1.5–2.5 m with the
    /// `sim90` camera. Measured with the thesis's 2.5 px disc (sim90, 1.5–2.5 m, marker facing
    /// or turned 45°): without the allowance a lit ID blob was found in 26–57 % of frames and
    /// the ID took 5–12 s or was never decoded; with 1, 2, 3 × δp in 61–100 %, 83–100 %,
    /// 100 %; at 0.25 px σ it was 100 % in every case\].
    pub id_roi_noise_factor: f64,
    /// Mean number of false blobs (clutter) per frame and colour [chosen: 0].
    pub false_blobs_per_frame: f64,
    /// Covariance model reported with each measurement.
    pub covariance: CameraCovariance,
    /// Longitudinal σ at `sigma_ref_range_m` \[m\] (thesis fit: 0.15 m at 3 m, §7.1.1.2,
    /// L8838–8840).
    pub sigma_long_m: f64,
    /// Transversal σ at `sigma_ref_range_m` \[m\] (thesis fit: 0.03 m at 3 m, §7.1.1.2,
    /// L8838–8840).
    pub sigma_trans_m: f64,
    /// Range at which the σ's above hold; both axes are linear in range \[m\] (§7.1.1.2, L8836).
    pub sigma_ref_range_m: f64,
    /// σ of the spherical model \[m\] (thesis: 0.15 m, §7.1.1.2, L8887).
    pub sigma_spherical_m: f64,
    /// σ reported for ψ_ij \[deg\] [chosen: 5°, a third of the < 15° maximum of Table 7.1].
    pub rel_yaw_std_deg: f64,
    /// Frame processing time with no marker in view \[ms\] [chosen with the next key so that one
    /// neighbour gives 20 Hz and two give 17 Hz, §7.1.1.2, L8848–8850: 1/20 s = b + m,
    /// 1/17 s = b + 2m].
    pub frame_base_ms: f64,
    /// Extra processing time per extracted marker \[ms\].
    pub frame_per_marker_ms: f64,
    /// Capture-to-delivery delay \[ms\] (thesis: ≈ 150 ms, §7.1.1.2, L8852).
    pub delay_ms: f64,
    /// Camera height on its support above the arm plane \[m\]; none = Eq 5.10 with this camera's
    /// vertical FOV plus a 1 cm margin for the arm thickness.
    pub mount_height_m: Option<f64>,
    /// ID pulse period of UAV 0 \[ms\]; UAV k pulses every `id_base_period_ms + k·id_period_step_ms`
    /// [chosen: 300 ms and 150 ms steps: intervals are measured in frames of 50–60 ms, so
    /// neighbouring IDs must differ by more than two frame periods].
    pub id_base_period_ms: f64,
    /// Period step between consecutive UAV IDs \[ms\].
    pub id_period_step_ms: f64,
    /// ID LED on-time per pulse \[ms\] [chosen: 120 ms, longer than any frame period so that no
    /// pulse is missed].
    pub id_on_ms: f64,
    /// A marker not re-detected for this long is forgotten, ID included \[s\] [chosen: 1.0 s].
    pub marker_timeout_s: f64,
    /// P3P solutions whose marker is tilted more than this from the vertical (in the observer's
    /// flying frame, known from its IMU) are discarded \[deg\] [chosen: 45°: quadrotors fly within
    /// the auto-pilot's 25° tilt limit, and the flip ambiguity of a small marker produces strongly
    /// tilted alternatives].
    pub max_marker_tilt_deg: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            preset: CameraPreset::Sim90,
            width_px: 320,
            height_px: 240,
            hfov_deg: None,
            focal_px: None,
            k1: 0.0,
            k2: 0.0,
            pixel_noise_px: 2.5,
            pixel_noise: None,
            marker_circumsphere_m: 0.28,
            diffuser_m: 0.02,
            blob_halo_px: 1.5,
            merge_px: 4.5,
            sigma_c1_px: 2.0,
            sigma_c2: None,
            sigma_c3: None,
            prune_min_range_m: 0.5,
            sigma_c4_factor: 2.0,
            sigma_c5_px: 2.0,
            id_roi_noise_factor: 3.0,
            false_blobs_per_frame: 0.0,
            covariance: CameraCovariance::Ellipse,
            sigma_long_m: 0.15,
            sigma_trans_m: 0.03,
            sigma_ref_range_m: 3.0,
            sigma_spherical_m: 0.15,
            rel_yaw_std_deg: 5.0,
            frame_base_ms: 1000.0 * (2.0 / 20.0 - 1.0 / 17.0),
            frame_per_marker_ms: 1000.0 * (1.0 / 17.0 - 1.0 / 20.0),
            delay_ms: 150.0,
            mount_height_m: None,
            id_base_period_ms: 300.0,
            id_period_step_ms: 150.0,
            id_on_ms: 120.0,
            marker_timeout_s: 1.0,
            max_marker_tilt_deg: 45.0,
        }
    }
}

impl CameraConfig {
    /// The focal length in force \[px\]: `focal_px`, else Eq 5.9 from `hfov_deg`, else the preset.
    pub fn resolved_focal_px(&self) -> f64 {
        match (self.focal_px, self.hfov_deg) {
            (Some(f), _) => f,
            (None, Some(h)) => focal_from_hfov(self.width_px, h),
            (None, None) => self.preset.focal_px(self.width_px),
        }
    }

    /// The pixel-noise model in force: `pixel_noise`, else the preset's.
    pub fn resolved_pixel_noise(&self) -> PixelNoise {
        self.pixel_noise
            .unwrap_or_else(|| self.preset.pixel_noise())
    }

    /// The horizontal FOV in force \[deg\] (Eq 5.9 from the resolved focal length; undistorted).
    pub fn resolved_hfov_deg(&self) -> f64 {
        2.0 * (0.5 * self.width_px as f64 / self.resolved_focal_px())
            .atan()
            .to_degrees()
    }

    /// Semantic checks of the section, keys relative to it (`width_px`, not
    /// `sensor.camera.width_px`; the composing level places them).
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut out = Vec::new();
        let mut bad = |k: &str, e: &str, f: String| out.push(ConfigIssue::new(k, e, f));
        for (key, v) in [("width_px", self.width_px), ("height_px", self.height_px)] {
            if !(16..=8192).contains(&v) {
                bad(key, "an image size in 16..=8192 px", v.to_string());
            }
        }
        if let Some(h) = self.hfov_deg
            && !(h.is_finite() && h > 1.0 && h < 170.0)
        {
            bad("hfov_deg", "an angle in (1, 170) degrees", h.to_string());
        }
        if let Some(f) = self.focal_px {
            if !(f.is_finite() && f > 1.0) {
                bad("focal_px", "a focal length > 1 px", f.to_string());
            } else if let Some(h) = self.hfov_deg {
                // Eq 5.9 ties the two: a config that gives both must give a consistent pair.
                let f_h = focal_from_hfov(self.width_px, h);
                if h.is_finite() && h > 1.0 && h < 170.0 && ((f - f_h) / f).abs() > 0.01 {
                    bad(
                        "focal_px",
                        &format!(
                            "a focal length consistent with hfov_deg = {h} by Eq 5.9 \
                             (f = width/(2 tan(hfov/2)) = {f_h:.1} px), or only one of the two"
                        ),
                        f.to_string(),
                    );
                }
            }
        }
        for (key, v) in [("k1", self.k1), ("k2", self.k2)] {
            if !(v.is_finite() && v.abs() <= 1.0) {
                bad(key, "a distortion coefficient in −1..=1", v.to_string());
            }
        }
        let pos = [
            ("marker_circumsphere_m", self.marker_circumsphere_m),
            ("diffuser_m", self.diffuser_m),
            ("merge_px", self.merge_px),
            ("sigma_long_m", self.sigma_long_m),
            ("sigma_trans_m", self.sigma_trans_m),
            ("sigma_ref_range_m", self.sigma_ref_range_m),
            ("sigma_spherical_m", self.sigma_spherical_m),
            ("rel_yaw_std_deg", self.rel_yaw_std_deg),
            ("frame_per_marker_ms", self.frame_per_marker_ms),
            ("frame_base_ms", self.frame_base_ms),
            ("id_base_period_ms", self.id_base_period_ms),
            ("id_period_step_ms", self.id_period_step_ms),
            ("id_on_ms", self.id_on_ms),
            ("marker_timeout_s", self.marker_timeout_s),
            ("max_marker_tilt_deg", self.max_marker_tilt_deg),
            ("prune_min_range_m", self.prune_min_range_m),
            ("sigma_c4_factor", self.sigma_c4_factor),
        ];
        // Upper bounds \[chosen\]: 1e6 of each unit (m, px, ms, s, degrees capped below) is
        // beyond any camera, marker or timing, and keeps products with them finite.
        for (key, v) in pos {
            if !(v > 0.0 && v <= 1.0e6) {
                bad(key, "a value > 0 and ≤ 1e6", v.to_string());
            }
        }
        if !(self.max_marker_tilt_deg <= 90.0) {
            bad(
                "max_marker_tilt_deg",
                "an angle in (0, 90] degrees",
                self.max_marker_tilt_deg.to_string(),
            );
        }
        let nonneg = [
            ("pixel_noise_px", self.pixel_noise_px),
            ("blob_halo_px", self.blob_halo_px),
            ("sigma_c1_px", self.sigma_c1_px),
            ("sigma_c5_px", self.sigma_c5_px),
            ("id_roi_noise_factor", self.id_roi_noise_factor),
            ("false_blobs_per_frame", self.false_blobs_per_frame),
            ("delay_ms", self.delay_ms),
        ];
        for (key, v) in nonneg {
            if !(0.0..=1.0e6).contains(&v) {
                bad(key, "a value in 0..=1e6", v.to_string());
            }
        }
        if let Some(PixelNoise::Gaussian { std_px }) = self.pixel_noise {
            if !(std_px.is_finite() && std_px >= 0.0) {
                bad("pixel_noise.std_px", "a σ ≥ 0 px", std_px.to_string());
            } else if std_px > 0.0 && self.pixel_noise_px < 0.5 * std_px {
                bad(
                    "pixel_noise_px",
                    "a bound ≥ half of pixel_noise.std_px (the truncated Gaussian is redrawn \
                     until inside)",
                    self.pixel_noise_px.to_string(),
                );
            }
        }
        if self.pixel_noise_px > 20.0 {
            bad(
                "pixel_noise_px",
                "a bound in 0..=20 px",
                self.pixel_noise_px.to_string(),
            );
        }
        if self.delay_ms > 2000.0 {
            bad(
                "delay_ms",
                "a delay in 0..=2000 ms",
                self.delay_ms.to_string(),
            );
        }
        if self.false_blobs_per_frame > 8.0 {
            bad(
                "false_blobs_per_frame",
                "a mean in 0..=8 blobs per frame",
                self.false_blobs_per_frame.to_string(),
            );
        }
        if self.id_on_ms >= self.id_base_period_ms {
            bad(
                "id_on_ms",
                "an on-time shorter than id_base_period_ms",
                self.id_on_ms.to_string(),
            );
        }
        for (key, v) in [("sigma_c2", self.sigma_c2), ("sigma_c3", self.sigma_c3)] {
            if let Some(x) = v
                && !(x.is_finite() && x > 0.0)
            {
                bad(key, "a threshold > 0", x.to_string());
            }
        }
        if let Some(h) = self.mount_height_m
            && !(h.is_finite() && (0.0..=0.5).contains(&h))
        {
            bad("mount_height_m", "a height in 0..=0.5 m", h.to_string());
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_preset_has_its_noise_model_and_an_explicit_one_wins() {
        let sim = CameraConfig::default();
        assert_eq!(sim.resolved_pixel_noise(), PixelNoise::UniformDisc {});
        let real = CameraConfig {
            preset: CameraPreset::Real,
            ..Default::default()
        };
        assert_eq!(
            real.resolved_pixel_noise(),
            PixelNoise::Gaussian { std_px: 0.25 }
        );
        let set = CameraConfig {
            pixel_noise: Some(PixelNoise::UniformDisc {}),
            ..real
        };
        assert_eq!(set.resolved_pixel_noise(), PixelNoise::UniformDisc {});
    }

    #[test]
    fn bad_noise_keys_are_reported_under_their_names() {
        let keys = |c: &CameraConfig| -> Vec<String> {
            c.issues().iter().map(|i| i.key.clone()).collect::<Vec<_>>()
        };
        let neg = CameraConfig {
            pixel_noise: Some(PixelNoise::Gaussian { std_px: -1.0 }),
            ..Default::default()
        };
        assert_eq!(keys(&neg), ["pixel_noise.std_px"]);
        let wide = CameraConfig {
            pixel_noise: Some(PixelNoise::Gaussian { std_px: 6.0 }),
            ..Default::default()
        };
        assert_eq!(keys(&wide), ["pixel_noise_px"]);
        let huge = CameraConfig {
            pixel_noise_px: 50.0,
            ..Default::default()
        };
        assert_eq!(keys(&huge), ["pixel_noise_px"]);
        assert!(CameraConfig::default().issues().is_empty());
    }
}
