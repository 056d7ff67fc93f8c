//! The scenario configuration: the resolved form of a scenario TOML file. Each section maps one
//! to one onto a parameter struct of the engine (STYLE.md "Params / State / Spec"). Defaults are
//! the thesis's values where it gives them and documented choices where it does not.
//!
//! This module only describes and validates values; reading files is the `experiments` crate's job.

pub use crate::issue::ConfigIssue;
use serde::{Deserialize, Serialize};

/// A fully resolved scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScenarioConfig {
    /// Scenario name (recorded in the `scenario` column).
    pub name: String,
    /// Free text for humans.
    pub description: String,
    /// Time base.
    pub sim: SimConfig,
    /// Desired geometry and graphs.
    pub formation: FormationConfig,
    /// Relative sensor.
    pub sensor: SensorConfig,
    /// Actuation and calibration uncertainty (thesis §6.2.1).
    pub uncertainty: UncertaintyConfig,
    /// How the formation is steered (§5.2.2).
    pub steering: SteeringConfig,
    /// Formation-control gains and switches (§4.2.2, §5.2.1).
    pub control: ControlConfig,
    /// The arena (empty or a course with obstacles).
    pub course: CourseConfig,
    /// Metric definitions (MODEL §9).
    pub metrics: MetricsConfig,
    /// Test-only fault injection, used to check that sweeps isolate failures.
    pub debug: DebugConfig,
    /// Platform parameters (MODEL §1; Hummingbird-class, chosen).
    pub vehicle: crate::dynamics::QuadrotorParams,
    /// Auto-pilot parameters (MODEL §2).
    pub autopilot: crate::autopilot::AutopilotParams,
    /// Self sensors: height, optic flow, IMU, gyro (MODEL §3).
    pub self_sensors: crate::sensors::self_sensors::SelfSensorParams,
    /// Self-state KF and neighbour tracker (MODEL §3, §4).
    pub estimation: EstimationConfig,
    /// Sensor characterisation (§7.1): when present, the run places a target UAV at fixed poses
    /// (or moves it) in front of a static observer instead of flying a formation.
    pub characterization: Option<CharacterizationConfig>,
    /// The §6.1.1 command set as a timeline (`takeoff`, `operate`, `vgoto`, `stop`, `land`).
    pub timeline: Vec<TimelineEvent>,
}

impl Default for ScenarioConfig {
    fn default() -> Self {
        Self {
            name: "unnamed".into(),
            description: String::new(),
            sim: SimConfig::default(),
            formation: FormationConfig::default(),
            sensor: SensorConfig::default(),
            uncertainty: UncertaintyConfig::default(),
            steering: SteeringConfig::default(),
            control: ControlConfig::default(),
            course: CourseConfig::default(),
            metrics: MetricsConfig::default(),
            debug: DebugConfig::default(),
            vehicle: Default::default(),
            autopilot: Default::default(),
            self_sensors: Default::default(),
            estimation: Default::default(),
            characterization: None,
            timeline: default_timeline(),
        }
    }
}

/// Time base. The physics runs at `physics_hz`, the onboard stack (estimators, controllers) at
/// `control_hz`; the first must be an integer multiple of the second (validated).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Simulated duration [s].
    pub duration_s: f64,
    /// Physics (integration) rate [Hz]. 1 kHz [chosen]: results change little from 400 Hz up.
    pub physics_hz: u32,
    /// Onboard stack rate [Hz]; the thesis's stack ran at 40 Hz (L8878).
    pub control_hz: u32,
    /// Decimation rate of the `series` table [Hz].
    pub trace_hz: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            duration_s: 60.0,
            physics_hz: 1000,
            control_hz: 40,
            trace_hz: 10.0,
        }
    }
}

/// Named formation shapes (desired positions in the formation frame).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    /// UAVs on a line along the formation y axis, `edge_m` apart.
    Line,
    /// Equilateral triangle of side `edge_m` (N = 3 only).
    Triangle,
    /// Square of side `edge_m` (N = 4 only).
    Square,
    /// Regular N-gon of side `edge_m` (any N ≥ 2).
    Polygon,
    /// The §7.2.4 formations (Fig 7.19a, not given numerically; our reading): an arrowhead on a
    /// triangular lattice of spacing `edge_m`, filled row by row from the front (row r has r
    /// places; within a row, centre-out, left before right). Rows are the hop groups L(k); with
    /// `graph = "nearest"` the designed edges are the lattice neighbours, so every N ≥ 3 is
    /// triangulated (rigid) and, beyond 3, not complete. Any N works.
    Lattice,
}

impl Shape {
    /// The only N this shape admits, if it fixes one.
    pub fn fixed_n(self) -> Option<usize> {
        match self {
            Shape::Triangle => Some(3),
            Shape::Square => Some(4),
            Shape::Line | Shape::Polygon | Shape::Lattice => None,
        }
    }
}

/// Which designed sensing/control graph (G_S = G_F) the shape uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GraphKind {
    /// Every pair is an edge.
    Complete,
    /// Each UAV senses its two polygon neighbours (a path for `line`).
    Ring,
    /// Pairs whose desired distance is at most 1.01 × `edge_m` (lattice neighbours; the ring
    /// for a polygon, the path for a line).
    Nearest,
    /// The edges listed in `formation.edges`.
    Custom,
}

/// How the desired headings ψ_fi,d are chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeadingRule {
    /// Every UAV faces the formation's x axis.
    Forward,
    /// Every UAV faces the bisector of its designed neighbours' desired bearings, centring a
    /// limited-FOV sensor on them (§7.2.1: "headings centring the camera").
    CentreNeighbours,
}

/// How the UAVs are placed on the ground at t = 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartKind {
    /// At the desired positions (from the formation frame at the origin).
    Formation,
    /// Desired positions plus a uniform random offset of up to `start_spread_m` per axis and a
    /// random heading offset of up to `start_yaw_spread_deg` (from the world stream).
    Random,
}

/// Desired geometry (MODEL §7) and start placement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FormationConfig {
    /// Number of UAVs.
    pub n_uav: usize,
    /// Shape of the desired geometry.
    pub shape: Shape,
    /// Side length / neighbour distance [m].
    pub edge_m: f64,
    /// Formation height [m] (MODEL §9: 1 m).
    pub height_m: f64,
    /// Designed graph.
    pub graph: GraphKind,
    /// Edges (0-based pairs) for `graph = "custom"`.
    pub edges: Vec<[usize; 2]>,
    /// Desired headings.
    pub heading: HeadingRule,
    /// Index of the leader (leader-follower steering).
    pub leader: usize,
    /// Start placement.
    pub start: StartKind,
    /// Horizontal spread of random starts [m].
    pub start_spread_m: f64,
    /// Heading spread of random starts [deg].
    pub start_yaw_spread_deg: f64,
}

impl Default for FormationConfig {
    fn default() -> Self {
        Self {
            n_uav: 4,
            shape: Shape::Polygon,
            edge_m: 1.5,
            height_m: 1.0,
            graph: GraphKind::Complete,
            edges: Vec::new(),
            heading: HeadingRule::Forward,
            leader: 0,
            start: StartKind::Random,
            start_spread_m: 0.3,
            start_yaw_spread_deg: 20.0,
        }
    }
}

/// Which relative sensor the UAVs carry.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorKind {
    /// Truth plus Gaussian noise, optional horizontal FOV, configurable rate and delay.
    Ideal,
    /// Infrared RSS system (§5.1.2).
    Ir,
    /// Camera with LED markers (§5.1.1).
    Camera,
}

/// Relative sensor configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorConfig {
    /// Sensor kind.
    pub kind: SensorKind,
    /// Maximum range [m] (MODEL §9: capped at 3 m in the §7.2 experiments, L9760).
    pub max_range_m: f64,
    /// Ideal sensor parameters.
    pub ideal: IdealSensorConfig,
    /// Camera parameters (§5.1.1).
    pub camera: CameraConfig,
    /// IR system parameters (§5.1.2).
    pub ir: crate::sensors::ir::config::IrConfig,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            kind: SensorKind::Ideal,
            max_range_m: 3.0,
            ideal: IdealSensorConfig::default(),
            camera: CameraConfig::default(),
            ir: Default::default(),
        }
    }
}

/// The `ideal` relative sensor: truth plus Gaussian noise in spherical coordinates.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IdealSensorConfig {
    /// Measurement rate per neighbour [Hz] [chosen: 40 Hz, the stack rate].
    pub rate_hz: f64,
    /// Delivery delay [s] [chosen: 0].
    pub delay_s: f64,
    /// Range noise σ [m] [chosen: 0.03 m, between the IR and camera systems at 1.5 m].
    pub range_std_m: f64,
    /// Bearing noise σ [deg] [chosen: 1°].
    pub bearing_std_deg: f64,
    /// Elevation noise σ [deg] [chosen: 1°].
    pub elevation_std_deg: f64,
    /// Relative-yaw noise σ [deg] [chosen: 3°].
    pub rel_yaw_std_deg: f64,
    /// Horizontal field of view centred on the body x axis [deg]; none = 360°.
    pub hfov_deg: Option<f64>,
}

impl Default for IdealSensorConfig {
    fn default() -> Self {
        Self {
            rate_hz: 40.0,
            delay_s: 0.0,
            range_std_m: 0.03,
            bearing_std_deg: 1.0,
            elevation_std_deg: 1.0,
            rel_yaw_std_deg: 3.0,
            hfov_deg: None,
        }
    }
}

/// Which camera a `sensor.camera` section starts from (MODEL §5). Explicit `focal_px` or
/// `hfov_deg` override the preset's focal length; every other key overrides its own default.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraPreset {
    /// The thesis's real camera (Caspa FS): 320×240 px, calibrated f = 220 px (L8926), i.e.
    /// ≈ 72° × 57° by Eq 5.9. Used by the §7.1.1 characterisation (Table 7.1, Fig 7.6).
    Real,
    /// The simulated camera of the §7.2 formation scenarios: 90° horizontal FOV (L9844), so
    /// f = 160 px at 320 px by Eq 5.9.
    Sim90,
}

impl CameraPreset {
    /// The preset's focal length [px] for an image `width_px` wide.
    pub fn focal_px(self, width_px: u32) -> f64 {
        match self {
            CameraPreset::Real => 220.0 * width_px as f64 / 320.0,
            CameraPreset::Sim90 => focal_from_hfov(width_px, 90.0),
        }
    }
}

/// Eq 5.9: `f = N_ph / (2 tan(θ_h / 2))` [px], `hfov_deg` in degrees.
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
    /// Image width [px] (thesis: 320).
    pub width_px: u32,
    /// Image height [px] (thesis: 240).
    pub height_px: u32,
    /// Horizontal FOV [deg]; none = from the preset (or from `focal_px`).
    pub hfov_deg: Option<f64>,
    /// Focal length [px]; when given it wins, and must agree with `hfov_deg` by Eq 5.9 if that is
    /// given too (within 1 %).
    pub focal_px: Option<f64>,
    /// Radial distortion k1 of `r_d = r (1 + k1 r² + k2 r⁴)` on normalised coordinates
    /// [chosen: 0, the calibrated pinhole of §5.1.1.3]. The extraction undistorts with the same
    /// coefficients (a calibrated camera); blob merging and FOV see the distorted image.
    pub k1: f64,
    /// Radial distortion k2 [chosen: 0].
    pub k2: f64,
    /// Bound of the pixel noise of each blob centre [px] (thesis: at most 2.5 px, L8250).
    pub pixel_noise_px: f64,
    /// σ of the pixel noise before truncation [px]: each blob centre gets an isotropic 2-D
    /// Gaussian offset, redrawn until its norm is ≤ `pixel_noise_px` [chosen: 0.25 px, so that the
    /// P3P range errors meet Table 7.1 (< 20 cm at 3 m, ≈ 28 cm at 3.5 m, 99.7 % quantile); the
    /// bound is what the thesis gives, the spread inside it is not reported].
    pub pixel_noise_std_px: f64,
    /// Marker circumsphere diameter [m] (thesis: 0.28 m, L4948); the §5.1.1.4 layout is scaled
    /// about the body centre to this size.
    pub marker_circumsphere_m: f64,
    /// Beacon diffuser diameter [m] (thesis: 2 cm, L4959).
    pub diffuser_m: f64,
    /// Halo added to a beacon blob's geometric diameter [px] [chosen: 1.5 px: an active LED
    /// saturates the pixels around its diffuser, so far blobs stay a few pixels wide].
    pub blob_halo_px: f64,
    /// Blobs whose centres are closer than this merge into one [px] [chosen: 4.5 px, the
    /// constant merge threshold of L9105; with the real camera the closest beacon pair of the
    /// layout merges at ≈ 3.9 m head-on, ending detection near 3.5–4 m as in L8985].
    pub merge_px: f64,
    /// σc1: blobs with fewer pixels are dropped [px] [chosen: 2.0].
    pub sigma_c1_px: f64,
    /// σc2: maximum of h1 (std of the pairwise blob distances / mean blob pixel count); none =
    /// computed from the marker and camera like Fig 7.2 (the maximum over poses at ranges
    /// ≥ `prune_min_range_m`, plus 25 %).
    pub sigma_c2: Option<f64>,
    /// σc3: maximum of h2 (std of the blob pixel counts) [px]; none = computed like σc2.
    pub sigma_c3: Option<f64>,
    /// Closest range the pruning thresholds must admit [m] [chosen: 0.5 m].
    pub prune_min_range_m: f64,
    /// σc4 = this × `pixel_noise_px` [px]: the maximum reprojection error of the fourth beacon
    /// (L8644: proportional to the Eq 5.8 pixel error with a manual constant) [chosen: 2.0].
    pub sigma_c4_factor: f64,
    /// σc5: minimum pixel count of an ID blob [px] [chosen: 2.0].
    pub sigma_c5_px: f64,
    /// Mean number of false blobs (clutter) per frame and colour [chosen: 0].
    pub false_blobs_per_frame: f64,
    /// Covariance model reported with each measurement.
    pub covariance: CameraCovariance,
    /// Longitudinal σ at `sigma_ref_range_m` [m] (thesis fit: 0.15 m at 3 m, L8835).
    pub sigma_long_m: f64,
    /// Transversal σ at `sigma_ref_range_m` [m] (thesis fit: 0.03 m at 3 m, L8835).
    pub sigma_trans_m: f64,
    /// Range at which the σ's above hold; both axes are linear in range [m] (L8835).
    pub sigma_ref_range_m: f64,
    /// σ of the spherical model [m] (thesis: 0.15 m, L8893).
    pub sigma_spherical_m: f64,
    /// σ reported for ψ_ij [deg] [chosen: 5°, a third of the < 15° maximum of Table 7.1].
    pub rel_yaw_std_deg: f64,
    /// Frame processing time with no marker in view [ms] [chosen with the next key so that one
    /// neighbour gives 20 Hz and two give 17 Hz, L8850: 1/20 s = b + m, 1/17 s = b + 2m].
    pub frame_base_ms: f64,
    /// Extra processing time per extracted marker [ms].
    pub frame_per_marker_ms: f64,
    /// Capture-to-delivery delay [ms] (thesis: ≈ 150 ms, L8850).
    pub delay_ms: f64,
    /// Camera height on its support above the arm plane [m]; none = Eq 5.10 with this camera's
    /// vertical FOV plus a 1 cm margin for the arm thickness.
    pub mount_height_m: Option<f64>,
    /// ID pulse period of UAV 0 [ms]; UAV k pulses every `id_base_period_ms + k·id_period_step_ms`
    /// [chosen: 300 ms and 150 ms steps: intervals are measured in frames of 50–60 ms, so
    /// neighbouring IDs must differ by more than two frame periods].
    pub id_base_period_ms: f64,
    /// Period step between consecutive UAV IDs [ms].
    pub id_period_step_ms: f64,
    /// ID LED on-time per pulse [ms] [chosen: 120 ms, longer than any frame period so that no
    /// pulse is missed].
    pub id_on_ms: f64,
    /// A marker not re-detected for this long is forgotten, ID included [s] [chosen: 1.0 s].
    pub marker_timeout_s: f64,
    /// P3P solutions whose marker is tilted more than this from the vertical (in the observer's
    /// flying frame, known from its IMU) are discarded [deg] [chosen: 45°: quadrotors fly within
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
            pixel_noise_std_px: 0.25,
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
    /// The focal length in force [px]: `focal_px`, else Eq 5.9 from `hfov_deg`, else the preset.
    pub fn resolved_focal_px(&self) -> f64 {
        match (self.focal_px, self.hfov_deg) {
            (Some(f), _) => f,
            (None, Some(h)) => focal_from_hfov(self.width_px, h),
            (None, None) => self.preset.focal_px(self.width_px),
        }
    }

    /// The horizontal FOV in force [deg] (Eq 5.9 from the resolved focal length; undistorted).
    pub fn resolved_hfov_deg(&self) -> f64 {
        2.0 * (0.5 * self.width_px as f64 / self.resolved_focal_px())
            .atan()
            .to_degrees()
    }

    /// Semantic checks of the `sensor.camera` section (reported through `bad(key, expected, found)`).
    fn validate_into(&self, bad: &mut impl FnMut(&str, &str, String)) {
        let k = |s: &str| format!("sensor.camera.{s}");
        for (key, v) in [("width_px", self.width_px), ("height_px", self.height_px)] {
            if !(16..=8192).contains(&v) {
                bad(&k(key), "an image size in 16..=8192 px", v.to_string());
            }
        }
        if let Some(h) = self.hfov_deg {
            if !(h.is_finite() && h > 1.0 && h < 170.0) {
                bad(
                    &k("hfov_deg"),
                    "an angle in (1, 170) degrees",
                    h.to_string(),
                );
            }
        }
        if let Some(f) = self.focal_px {
            if !(f.is_finite() && f > 1.0) {
                bad(&k("focal_px"), "a focal length > 1 px", f.to_string());
            } else if let Some(h) = self.hfov_deg {
                // Eq 5.9 ties the two: a config that gives both must give a consistent pair.
                let f_h = focal_from_hfov(self.width_px, h);
                if h.is_finite() && h > 1.0 && h < 170.0 && ((f - f_h) / f).abs() > 0.01 {
                    bad(
                        &k("focal_px"),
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
                bad(&k(key), "a distortion coefficient in −1..=1", v.to_string());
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
        for (key, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                bad(&k(key), "a value > 0", v.to_string());
            }
        }
        let nonneg = [
            ("pixel_noise_px", self.pixel_noise_px),
            ("pixel_noise_std_px", self.pixel_noise_std_px),
            ("blob_halo_px", self.blob_halo_px),
            ("sigma_c1_px", self.sigma_c1_px),
            ("sigma_c5_px", self.sigma_c5_px),
            ("false_blobs_per_frame", self.false_blobs_per_frame),
            ("delay_ms", self.delay_ms),
        ];
        for (key, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                bad(&k(key), "a value ≥ 0", v.to_string());
            }
        }
        if self.pixel_noise_std_px > 0.0 && self.pixel_noise_px < 0.5 * self.pixel_noise_std_px {
            bad(
                &k("pixel_noise_px"),
                "a bound ≥ half of pixel_noise_std_px (the truncated Gaussian is redrawn until inside)",
                self.pixel_noise_px.to_string(),
            );
        }
        if self.delay_ms > 2000.0 {
            bad(
                &k("delay_ms"),
                "a delay in 0..=2000 ms",
                self.delay_ms.to_string(),
            );
        }
        if self.false_blobs_per_frame > 8.0 {
            bad(
                &k("false_blobs_per_frame"),
                "a mean in 0..=8 blobs per frame",
                self.false_blobs_per_frame.to_string(),
            );
        }
        if self.id_on_ms >= self.id_base_period_ms {
            bad(
                &k("id_on_ms"),
                "an on-time shorter than id_base_period_ms",
                self.id_on_ms.to_string(),
            );
        }
        for (key, v) in [("sigma_c2", self.sigma_c2), ("sigma_c3", self.sigma_c3)] {
            if let Some(x) = v {
                if !(x.is_finite() && x > 0.0) {
                    bad(&k(key), "a threshold > 0", x.to_string());
                }
            }
        }
        if let Some(h) = self.mount_height_m {
            if !(h.is_finite() && (0.0..=0.5).contains(&h)) {
                bad(&k("mount_height_m"), "a height in 0..=0.5 m", h.to_string());
            }
        }
    }
}

/// How the per-UAV ψ_b is drawn from its magnitude (MODEL §1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BiasMode {
    /// ±ψ_b with a random sign per UAV (default; §7.2.4 "±10°").
    RandomSign,
    /// Uniform in [−ψ_b, ψ_b] per UAV.
    Uniform,
}

/// Uncertainty sources of §6.2.1.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UncertaintyConfig {
    /// ψ_b bias magnitude [deg] (L8295).
    pub psi_b_deg: f64,
    /// How each UAV's ψ_b is drawn.
    pub psi_b_mode: BiasMode,
    /// Per-propeller thrust noise σ as a fraction of the thrust (thesis 5 %, L8219).
    pub thrust_noise: f64,
    /// How long each thrust-noise draw is held [s] [chosen: 20 ms], so the disturbance does not
    /// vanish as the physics rate grows.
    pub thrust_noise_hold_s: f64,
    /// σ of the auto-pilot AHRS's constant roll/pitch bias [deg] [chosen: 0.5°, a calibrated
    /// commercial AHRS]. The inner attitude loop runs at the physics rate on this AHRS; a bias
    /// rather than white noise keeps that loop cheap and is what the disturbance estimate f of the
    /// self-state KF must absorb.
    pub ahrs_bias_std_deg: f64,
}

impl Default for UncertaintyConfig {
    fn default() -> Self {
        Self {
            psi_b_deg: 0.0,
            psi_b_mode: BiasMode::RandomSign,
            thrust_noise: 0.05,
            thrust_noise_hold_s: 0.02,
            ahrs_bias_std_deg: 0.5,
        }
    }
}

/// Steering mode (§5.2.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SteeringMode {
    /// A leader receives `vgoto` commands, the followers keep the geometry.
    LeaderFollower,
    /// A broadcast formation-frame command interpreted by every UAV (Eqs 5.25–5.29).
    VirtualStructure,
}

/// Who sends the steering commands (§5.2.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Driver {
    /// Only the timeline's `vgoto` / `fgoto` commands.
    Timeline,
    /// The external system: Algorithm 2 through `steering.goals` (for leader-follower it steers
    /// the leader, observing its position and heading as a teleoperator would).
    External,
    /// A scripted teleoperator: `steering.teleop` segments (times relative to the `steer`
    /// command), velocities in the commanded frame (the leader's flying frame for
    /// leader-follower, the formation frame for the virtual structure).
    Teleop,
    /// The leader (or the formation) to `random_points.n` random points at `speed_mps`, drawn
    /// from the world stream (§7.2.1/7.2.2).
    RandomPoints,
}

/// "Random points" driver parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RandomPointsConfig {
    /// Number of points.
    pub n: usize,
    /// Points uniform in [−h, h]² around the start [m].
    pub half_extent_m: f64,
    /// Speed [m/s] (0.5 in §7.2.1/7.2.2, L9810).
    pub speed_mps: f64,
    /// Hover after each point [s] (for the formation to re-converge).
    pub pause_s: f64,
    /// Leader-follower: fly the leader to each point in closed loop, watching it (default), or
    /// send timed constant-velocity segments sized for a free leader (`false`; the formation
    /// then covers ≈ 1/N of each leg, see `PointsTeleop`). The virtual structure always uses the
    /// timed segments.
    pub closed_loop: bool,
    /// Closed loop: a point is reached within this distance of the leader [m] [chosen: 0.1 m].
    pub tol_m: f64,
}

impl Default for RandomPointsConfig {
    fn default() -> Self {
        Self {
            n: 4,
            half_extent_m: 2.0,
            speed_mps: 0.5,
            pause_s: 8.0,
            closed_loop: true,
            tol_m: 0.1,
        }
    }
}

/// Steering configuration (§5.2.2, MODEL §8).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SteeringConfig {
    /// Steering mode.
    pub mode: SteeringMode,
    /// Hierarchical leader-follower of §7.2.4 (hop groups from the front = `formation.leader`).
    pub hierarchy: bool,
    /// Who sends the commands; it starts at the timeline's `steer` command.
    pub driver: Driver,
    /// Goals of the external system (Algorithm 2).
    pub goals: Vec<crate::control::steering::external::Goal>,
    /// External system parameters (KF 5.30–5.31, heading 5.32, Algorithm 2).
    pub external: crate::control::steering::external::ExternalParams,
    /// Teleoperator script.
    pub teleop: Vec<crate::control::steering::external::teleop::TeleopSegment>,
    /// Teleoperator script for leader-follower, when it must differ (§7.2.4: the LF leader could
    /// only move away from the formation and not rotate it, L10506). Empty: `teleop` is used.
    pub teleop_leader: Vec<crate::control::steering::external::teleop::TeleopSegment>,
    /// Fly `teleop` (the full script) in leader-follower too, ignoring `teleop_leader`: the
    /// stricter comparison.
    pub leader_full_script: bool,
    /// Random-points driver.
    pub random_points: RandomPointsConfig,
    /// Command link (perfect by default, as in the thesis).
    pub link: crate::control::steering::external::link::Link,
    /// Virtual structure: each UAV's estimate of the formation centre (`printed` as Eqs
    /// 5.27/5.29, or `exact`: measured neighbour + its known offset).
    pub centre_estimate: crate::control::steering::CentreEstimate,
}

impl Default for SteeringConfig {
    fn default() -> Self {
        Self {
            mode: SteeringMode::LeaderFollower,
            hierarchy: false,
            driver: Driver::Timeline,
            goals: Vec::new(),
            external: Default::default(),
            teleop: Vec::new(),
            teleop_leader: Vec::new(),
            leader_full_script: false,
            random_points: RandomPointsConfig::default(),
            link: Default::default(),
            centre_estimate: Default::default(),
        }
    }
}

/// Formation-control gains (Eqs 4.9–4.13; not given by the thesis, chosen) and switches.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControlConfig {
    /// k_p of Eqs 4.9/4.10 [1/s²].
    pub kp: f64,
    /// k_v of Eqs 4.9/4.10 [1/s].
    pub kv: f64,
    /// k_ψ of Eq 4.11 [1/s].
    pub kpsi: f64,
    /// k_p1 of Eq 4.12 (own height) [1/s²].
    pub kp1: f64,
    /// k_v1 of Eqs 4.12/4.13 (own velocity) [1/s].
    pub kv1: f64,
    /// Saturation of the horizontal acceleration command [m/s²].
    pub a_max_mps2: f64,
    /// Saturation of the yaw-rate command [deg/s].
    pub yaw_rate_max_dps: f64,
    /// Aperture (FOV) control, Eqs 5.20–5.21.
    pub fov_constraints: bool,
    /// k_α of Eq 5.21 (see `control::aperture::ApertureParams`) [chosen: 2.0].
    pub k_alpha: f64,
    /// K⊥ of Eq 5.21: `zero` (the thesis) or `proof`.
    pub k_perp: crate::control::aperture::KPerp,
    /// Obstacle avoidance from a short-range proximity sensor — beyond the thesis, which had
    /// none (L11704); off by default and in the thesis comparison.
    pub avoidance: crate::control::avoidance::AvoidanceParams,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            kp: 1.2,
            kv: 1.6,
            kpsi: 1.0,
            kp1: 2.0,
            kv1: 0.6,
            a_max_mps2: 3.0,
            yaw_rate_max_dps: 60.0,
            fov_constraints: false,
            k_alpha: 2.0,
            k_perp: crate::control::aperture::KPerp::Zero,
            avoidance: Default::default(),
        }
    }
}

/// The arena: a label, static obstacles, and named course segments (MODEL §9 item 4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CourseConfig {
    /// The course's name (`empty`, `cluttered`, …): the `course` column.
    pub kind: String,
    /// Obstacles (`[[course.obstacles]]` with `kind = "cylinder" | "box" | "wall"`).
    pub obstacles: Vec<crate::world::Obstacle>,
    /// Named segments (`[[course.segments]]`, a floor polygon each) for the `segments` table.
    pub segments: Vec<crate::world::SegmentRegion>,
    /// Randomly placed clutter (cylinders drawn from the run's seed), added to `obstacles`.
    pub clutter: Option<crate::world::ClutterConfig>,
    /// Radius of the UAV's body sphere for contacts with obstacles [m] [chosen: 0.25 m, the arm
    /// of 0.17 m plus a propeller radius of ≈ 0.1 m, less a little for the rotor-disc gaps].
    pub body_radius_m: f64,
}

impl Default for CourseConfig {
    fn default() -> Self {
        Self {
            kind: "empty".into(),
            obstacles: Vec::new(),
            segments: Vec::new(),
            clutter: None,
            body_radius_m: 0.25,
        }
    }
}

/// Metric definitions (MODEL §9).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MetricsConfig {
    /// T_rec [s]: an edge undetectable for longer than this breaks the formation [chosen: 2 s].
    pub t_rec_s: f64,
    /// Distance between two UAV centres below which they are in contact [m]
    /// [chosen: two rotor spans, 2·(arm + prop radius) ≈ 0.5 m].
    pub collision_distance_m: f64,
    /// Metrics start when every UAV is OPERATING, plus this settling time [s].
    pub settle_s: f64,
    /// The timeline's `converged` condition: true M1 below this [m] [chosen: 0.1 m]...
    pub converged_m1_m: f64,
    /// ... for at least this long [s] [chosen: 2 s].
    pub converged_hold_s: f64,
}

impl Default for MetricsConfig {
    fn default() -> Self {
        Self {
            t_rec_s: 2.0,
            collision_distance_m: 0.5,
            settle_s: 0.0,
            converged_m1_m: 0.1,
            converged_hold_s: 2.0,
        }
    }
}

/// Onboard estimators.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimationConfig {
    /// Self-state KF (Eqs 4.2–4.3).
    pub self_state: crate::estimation::self_state::SelfStateParams,
    /// Neighbour tracker (Eqs 4.4–4.6).
    pub tracker: crate::estimation::neighbour_tracker::TrackerParams,
}

/// How the characterisation target is placed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CharacterizationMode {
    /// Every combination of the pose lists, each held for `dwell_s` (Tables 7.1/7.2 static
    /// positions).
    Static,
    /// The target circles the observer at `moving_range_m` and `moving_speed_mps` while yawing
    /// at `moving_turn_dps` (the moving-marker experiments: velocity and attitude errors).
    Moving,
}

/// Sensor characterisation set-up (§7.1.1, §7.1.2). The observer (UAV 0) hovers level at the
/// origin at `height_m`, yaw 0; the target (UAV 1) is placed in the observer's frame. Poses are
/// exact (no flight dynamics), as on the thesis's test benches.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CharacterizationConfig {
    /// Static grid or moving target.
    pub mode: CharacterizationMode,
    /// Observer height [m].
    pub height_m: f64,
    /// Target ranges [m] (3-D distance between the centres).
    pub ranges_m: Vec<f64>,
    /// Target bearings in the observer's frame [deg].
    pub bearings_deg: Vec<f64>,
    /// Target elevations in the observer's frame [deg].
    pub elevations_deg: Vec<f64>,
    /// Target yaw relative to the observer [deg].
    pub target_yaw_deg: Vec<f64>,
    /// Target roll [deg] (rotation about its x axis).
    pub target_roll_deg: Vec<f64>,
    /// Target pitch [deg] (rotation about its y axis).
    pub target_pitch_deg: Vec<f64>,
    /// Time spent at each static pose [s].
    pub dwell_s: f64,
    /// Moving mode: circle radius [m].
    pub moving_range_m: f64,
    /// Moving mode: tangential speed [m/s].
    pub moving_speed_mps: f64,
    /// Moving mode: the target's own yaw rate [deg/s] (a full 360° turn over the run).
    pub moving_turn_dps: f64,
}

impl Default for CharacterizationConfig {
    fn default() -> Self {
        Self {
            mode: CharacterizationMode::Static,
            height_m: 1.0,
            ranges_m: vec![1.0, 2.0, 3.0],
            bearings_deg: vec![0.0],
            elevations_deg: vec![0.0],
            target_yaw_deg: vec![0.0],
            target_roll_deg: vec![0.0],
            target_pitch_deg: vec![0.0],
            dwell_s: 2.0,
            moving_range_m: 2.0,
            moving_speed_mps: 0.5,
            moving_turn_dps: 12.0,
        }
    }
}

impl CharacterizationConfig {
    /// The static poses, in a fixed order: (range, bearing, elevation, yaw, roll, pitch) with
    /// angles in degrees.
    pub fn poses(&self) -> Vec<[f64; 6]> {
        let mut v = Vec::new();
        for &r in &self.ranges_m {
            for &b in &self.bearings_deg {
                for &e in &self.elevations_deg {
                    for &y in &self.target_yaw_deg {
                        for &ro in &self.target_roll_deg {
                            for &p in &self.target_pitch_deg {
                                v.push([r, b, e, y, ro, p]);
                            }
                        }
                    }
                }
            }
        }
        v
    }
}

/// A command of the §6.1.1 command set (thesis L8050–8110).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Command {
    /// Load the geometry and reset the motion command: zero velocity, the formation height.
    FormationConfig,
    /// DOWN → HOME: take off to the formation height and hover.
    Takeoff,
    /// HOME/WAITING → OPERATING: the low-level controller takes the formation controller's
    /// outputs (own velocity and height tracking, Eqs 4.12–4.13).
    Operate,
    /// Start the formation control algorithms (the consensus terms of Eqs 4.9–4.11).
    Formation,
    /// Velocity (and optionally height) command in the UAV's flying frame (default: the leader).
    Vgoto,
    /// Formation motion command (u_vfx, u_vfy, u_zf, u_wfz) broadcast to every UAV (§5.2.2):
    /// `v_mps[0..2]` are u_vfx, u_vfy, `z_m` is u_zf, `yaw_rate_dps` is u_wfz.
    Fgoto,
    /// Formation controller off, hover in WAITING.
    Stop,
    /// Land and switch the motors off.
    Land,
    /// Start the steering driver (`steering.driver`).
    Steer,
}

/// A condition a timeline event waits for (the operator's decision, taken from what the
/// experimenter sees — the truth — never fed to the UAVs' controllers).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Condition {
    /// Every UAV OPERATING and the true M1 below `metrics.converged_m1_m` for
    /// `metrics.converged_hold_s`.
    Converged,
    /// Every UAV tracks every one of its designed neighbours (§7.2.1, L9860: the formation
    /// algorithm starts only once every UAV observes all its neighbours). With the camera the
    /// ID of a neighbour takes a few of its pulse periods to decode (up to ≈ 2 s for the 750 ms
    /// period of UAV 3), so a fixed start time can begin with a neighbour still untracked.
    AllTracked,
}

/// One command of the scenario's script. Events fire in file order: each at the first time
/// that is ≥ `t_s`, ≥ the previous event's firing time + `delay_s`, and at which its `when`
/// condition (if any) holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimelineEvent {
    /// Earliest time [s].
    #[serde(default)]
    pub t_s: f64,
    /// Wait after the previous event fired [s].
    #[serde(default)]
    pub delay_s: f64,
    /// Condition to wait for.
    #[serde(default)]
    pub when: Option<Condition>,
    /// What.
    pub command: Command,
    /// Which UAV; none = every UAV (for `vgoto`: the leader).
    #[serde(default)]
    pub uav: Option<usize>,
    /// `vgoto` velocity in the UAV's flying frame, or `fgoto` (u_vfx, u_vfy, ·) [m/s].
    #[serde(default)]
    pub v_mps: [f64; 3],
    /// `vgoto` / `fgoto` yaw rate [deg/s].
    #[serde(default)]
    pub yaw_rate_dps: f64,
    /// `vgoto` / `fgoto` height [m]; none keeps the current one.
    #[serde(default)]
    pub z_m: Option<f64>,
}

impl TimelineEvent {
    /// An event at `t_s` with no arguments.
    pub fn at(t_s: f64, command: Command) -> Self {
        Self {
            t_s,
            delay_s: 0.0,
            when: None,
            command,
            uav: None,
            v_mps: [0.0; 3],
            yaw_rate_dps: 0.0,
            z_m: None,
        }
    }
}

/// The §6.1.1 start-up: take off at t = 0; at 3 s, as the climb to the 1 m HOME height ends,
/// operate and start the formation algorithms (starting before the hover has drifted keeps
/// random starts inside the 3 m sensing range).
pub fn default_timeline() -> Vec<TimelineEvent> {
    vec![
        TimelineEvent::at(0.0, Command::FormationConfig),
        TimelineEvent::at(0.0, Command::Takeoff),
        TimelineEvent::at(3.0, Command::Operate),
        TimelineEvent::at(3.0, Command::Formation),
    ]
}

/// Test-only fault injection.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DebugConfig {
    /// Panic when the simulated time passes this [s].
    pub panic_at_s: Option<f64>,
    /// Inject a NaN into vehicle 0's state when the simulated time passes this [s].
    pub nan_at_s: Option<f64>,
}

/// Largest formation the engine accepts. The tracker keeps one dense slot per UAV id (≈ 0.5 kB),
/// so memory grows as N²: 256 UAVs need ≈ 30 MB of tracks, which is the sensible ceiling until
/// tracks are keyed sparsely.
pub const MAX_UAV: usize = 256;

impl ScenarioConfig {
    /// Semantic checks that the type system cannot express. Returns every issue found.
    pub fn validate(&self) -> Result<(), Vec<ConfigIssue>> {
        let mut v = Vec::new();
        let mut bad = |key: &str, expected: &str, found: String| {
            v.push(ConfigIssue::new(key, expected, found))
        };
        let s = &self.sim;
        if !(s.duration_s.is_finite() && s.duration_s > 0.0 && s.duration_s <= 1.0e6) {
            bad(
                "sim.duration_s",
                "a duration in seconds, > 0 and ≤ 1e6",
                s.duration_s.to_string(),
            );
        }
        if s.control_hz == 0 || s.control_hz > 1000 {
            bad(
                "sim.control_hz",
                "an integer rate in 1..=1000 Hz",
                s.control_hz.to_string(),
            );
        }
        if s.physics_hz < 100 || s.physics_hz > 100_000 {
            bad(
                "sim.physics_hz",
                "an integer rate in 100..=100000 Hz",
                s.physics_hz.to_string(),
            );
        } else if s.control_hz != 0 && s.physics_hz % s.control_hz != 0 {
            bad(
                "sim.physics_hz",
                &format!("an integer multiple of sim.control_hz = {}", s.control_hz),
                s.physics_hz.to_string(),
            );
        }
        if !(s.trace_hz.is_finite() && s.trace_hz > 0.0) {
            bad("sim.trace_hz", "a rate > 0 Hz", s.trace_hz.to_string());
        }
        let f = &self.formation;
        if f.n_uav < 1 || f.n_uav > MAX_UAV {
            bad(
                "formation.n_uav",
                &format!("an integer in 1..={MAX_UAV}"),
                f.n_uav.to_string(),
            );
        } else if let Some(n) = f.shape.fixed_n() {
            if n != f.n_uav {
                bad(
                    "formation.n_uav",
                    &format!("{n}, the only size of formation.shape = \"{:?}\" (use \"polygon\" for other sizes)", f.shape)
                        .to_lowercase(),
                    f.n_uav.to_string(),
                );
            }
        }
        for e in &f.edges {
            if e[0] >= f.n_uav || e[1] >= f.n_uav || e[0] == e[1] {
                bad(
                    "formation.edges",
                    "pairs of distinct UAV indices below formation.n_uav",
                    format!("{e:?}"),
                );
            }
        }
        if f.graph == GraphKind::Custom && f.edges.is_empty() {
            bad(
                "formation.edges",
                "a non-empty list of pairs when formation.graph = \"custom\"",
                "[]".into(),
            );
        }
        if f.leader >= f.n_uav.max(1) {
            bad(
                "formation.leader",
                "an index below formation.n_uav",
                f.leader.to_string(),
            );
        }
        if !(f.edge_m.is_finite() && f.edge_m > 0.2 && f.edge_m < 100.0) {
            bad(
                "formation.edge_m",
                "a distance in metres, 0.2 < edge < 100",
                f.edge_m.to_string(),
            );
        }
        if !(f.height_m.is_finite() && f.height_m > 0.2 && f.height_m < 50.0) {
            bad(
                "formation.height_m",
                "a height in metres, 0.2 < h < 50",
                f.height_m.to_string(),
            );
        }
        if !(f.start_spread_m.is_finite() && f.start_spread_m >= 0.0) {
            bad(
                "formation.start_spread_m",
                "a distance ≥ 0",
                f.start_spread_m.to_string(),
            );
        }
        let se = &self.sensor;
        if !(se.max_range_m.is_finite() && se.max_range_m > 0.0) {
            bad(
                "sensor.max_range_m",
                "a range > 0 m",
                se.max_range_m.to_string(),
            );
        }
        match se.kind {
            SensorKind::Ideal | SensorKind::Camera => {}
            SensorKind::Ir => {
                for i in se.ir.issues() {
                    let i = i.under("sensor.ir");
                    bad(&i.key, &i.expected, i.found);
                }
            }
        }
        se.camera.validate_into(&mut bad);
        let id = &se.ideal;
        if !(id.rate_hz.is_finite() && id.rate_hz > 0.0) {
            bad(
                "sensor.ideal.rate_hz",
                "a rate > 0 Hz",
                id.rate_hz.to_string(),
            );
        }
        if !(id.delay_s.is_finite() && id.delay_s >= 0.0 && id.delay_s <= 2.0) {
            bad(
                "sensor.ideal.delay_s",
                "a delay in 0..=2 s",
                id.delay_s.to_string(),
            );
        }
        for (k, x) in [
            ("sensor.ideal.range_std_m", id.range_std_m),
            ("sensor.ideal.bearing_std_deg", id.bearing_std_deg),
            ("sensor.ideal.elevation_std_deg", id.elevation_std_deg),
            ("sensor.ideal.rel_yaw_std_deg", id.rel_yaw_std_deg),
        ] {
            if !(x.is_finite() && x >= 0.0) {
                bad(k, "a standard deviation ≥ 0", x.to_string());
            }
        }
        if let Some(h) = id.hfov_deg {
            if !(h.is_finite() && h > 0.0 && h <= 360.0) {
                bad(
                    "sensor.ideal.hfov_deg",
                    "an angle in (0, 360] degrees",
                    h.to_string(),
                );
            }
        }
        let u = &self.uncertainty;
        if !(u.psi_b_deg.is_finite() && u.psi_b_deg >= 0.0 && u.psi_b_deg <= 90.0) {
            bad(
                "uncertainty.psi_b_deg",
                "a bias magnitude in 0..=90 degrees",
                u.psi_b_deg.to_string(),
            );
        }
        if !(u.thrust_noise.is_finite() && u.thrust_noise >= 0.0 && u.thrust_noise <= 0.5) {
            bad(
                "uncertainty.thrust_noise",
                "a fraction of the thrust in 0..=0.5",
                u.thrust_noise.to_string(),
            );
        }
        if !(u.thrust_noise_hold_s.is_finite() && u.thrust_noise_hold_s > 0.0) {
            bad(
                "uncertainty.thrust_noise_hold_s",
                "a hold period > 0 s",
                u.thrust_noise_hold_s.to_string(),
            );
        }
        for (k, seg) in self.course.segments.iter().enumerate() {
            if seg.polygon.len() < 3 {
                bad(
                    &format!("course.segments[{k}].polygon"),
                    "at least 3 vertices",
                    format!("{:?}", seg.polygon),
                );
            }
        }
        if let Some(c) = &self.course.clutter {
            if !(c.region[2] > c.region[0] && c.region[3] > c.region[1]) {
                bad(
                    "course.clutter.region",
                    "[x_min, y_min, x_max, y_max] with max > min",
                    format!("{:?}", c.region),
                );
            }
            if !(c.radius_m > 0.0 && c.radius_m.is_finite()) || c.count > 10_000 {
                bad(
                    "course.clutter",
                    "radius_m > 0 and count ≤ 10000",
                    format!("radius {} count {}", c.radius_m, c.count),
                );
            }
        }
        if !(self.course.body_radius_m.is_finite() && self.course.body_radius_m > 0.0) {
            bad(
                "course.body_radius_m",
                "a radius > 0 m",
                self.course.body_radius_m.to_string(),
            );
        }
        if !(self.metrics.t_rec_s.is_finite() && self.metrics.t_rec_s > 0.0) {
            bad(
                "metrics.t_rec_s",
                "a time > 0 s",
                self.metrics.t_rec_s.to_string(),
            );
        }
        if let Some(c) = &self.characterization {
            if c.ranges_m.iter().any(|r| !(r.is_finite() && *r > 0.05)) || c.ranges_m.is_empty() {
                bad(
                    "characterization.ranges_m",
                    "a non-empty list of ranges > 0.05 m",
                    format!("{:?}", c.ranges_m),
                );
            }
            for (k, l) in [
                ("characterization.bearings_deg", &c.bearings_deg),
                ("characterization.elevations_deg", &c.elevations_deg),
                ("characterization.target_yaw_deg", &c.target_yaw_deg),
                ("characterization.target_roll_deg", &c.target_roll_deg),
                ("characterization.target_pitch_deg", &c.target_pitch_deg),
            ] {
                if l.is_empty() || l.iter().any(|x| !x.is_finite()) {
                    bad(
                        k,
                        "a non-empty list of finite angles in degrees",
                        format!("{l:?}"),
                    );
                }
            }
            if c.elevations_deg.iter().any(|e| e.abs() > 89.0) {
                bad(
                    "characterization.elevations_deg",
                    "elevations within ±89°",
                    format!("{:?}", c.elevations_deg),
                );
            }
            if !(c.dwell_s.is_finite() && c.dwell_s > 0.0) {
                bad(
                    "characterization.dwell_s",
                    "a time > 0 s",
                    c.dwell_s.to_string(),
                );
            }
            if !(c.moving_range_m.is_finite() && c.moving_range_m > 0.05) {
                bad(
                    "characterization.moving_range_m",
                    "a radius > 0.05 m",
                    c.moving_range_m.to_string(),
                );
            }
            if f.n_uav != 2 {
                bad(
                    "formation.n_uav",
                    "2 in a characterisation scenario (an observer and a target)",
                    f.n_uav.to_string(),
                );
            }
        }
        for (k, e) in self.timeline.iter().enumerate() {
            if !(e.t_s.is_finite() && e.t_s >= 0.0) {
                bad(
                    &format!("timeline[{k}].t_s"),
                    "a time ≥ 0 s",
                    e.t_s.to_string(),
                );
            }
            if let Some(u) = e.uav {
                if u >= f.n_uav {
                    bad(
                        &format!("timeline[{k}].uav"),
                        "a UAV index below formation.n_uav",
                        u.to_string(),
                    );
                }
            }
            if !e.v_mps.iter().all(|x| x.is_finite() && x.abs() <= 10.0) {
                bad(
                    &format!("timeline[{k}].v_mps"),
                    "a velocity with components in −10..=10 m/s",
                    format!("{:?}", e.v_mps),
                );
            }
        }
        if v.is_empty() { Ok(()) } else { Err(v) }
    }
}
