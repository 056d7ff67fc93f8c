//! The `ideal` relative sensor: truth plus Gaussian noise on range, bearing, elevation and ψ_ij,
//! a maximum range, an optional horizontal field of view centred on the body x axis, and a
//! configurable rate and delay. It stands in for the camera (§5.1.1) and IR (§5.1.2) systems
//! behind the same [`RelativeSensor`] trait, so controllers can be tested before those exist.
//!
//! The measurement is delivered in the observer's flying frame L_i, as the real systems deliver
//! it after rotating by the IMU's φ, θ (§4.2.1); its covariance is the spherical noise mapped to
//! Cartesian coordinates, so the tracker weighs range and angle errors correctly.

use super::{Capture, RelMeasurement, RelativeSensor};
use crate::dynamics::QuadState;
use crate::issue::ConfigIssue;
use crate::math::{world_to_flying, wrap_pi, yaw};
use crate::spatial::SpatialGrid;
use crate::world::World;
use nalgebra::{Matrix3, Vector3};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// The `ideal` relative sensor: truth plus Gaussian noise in spherical coordinates.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IdealSensorConfig {
    /// Measurement rate per neighbour \[Hz\] [chosen: 40 Hz, the stack rate].
    /// Domain: (0, ∞), finite.
    pub rate_hz: f64,
    /// Delivery delay \[s\] [chosen: 0].
    /// Domain: [0, 2].
    pub delay_s: f64,
    /// Range noise σ \[m\] [chosen: 0.03 m, between the IR and camera systems at 1.5 m].
    /// Domain: [0, ∞), finite (as the other σ).
    pub range_std_m: f64,
    /// Bearing noise σ \[deg\] [chosen: 1°].
    pub bearing_std_deg: f64,
    /// Elevation noise σ \[deg\] [chosen: 1°].
    pub elevation_std_deg: f64,
    /// Relative-yaw noise σ \[deg\] [chosen: 3°].
    pub rel_yaw_std_deg: f64,
    /// Horizontal field of view centred on the body x axis \[deg\]; none = 360°.
    /// Domain: (0, 360] when set.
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

impl IdealSensorConfig {
    /// Semantic checks of the section, keys relative to it (`rate_hz`; the composing level
    /// places them under `sensor.ideal`).
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut out = Vec::new();
        let mut bad = |k: &str, e: &str, f: String| out.push(ConfigIssue::new(k, e, f));
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            bad("rate_hz", "a rate > 0 Hz", self.rate_hz.to_string());
        }
        if !(self.delay_s.is_finite() && self.delay_s >= 0.0 && self.delay_s <= 2.0) {
            bad("delay_s", "a delay in 0..=2 s", self.delay_s.to_string());
        }
        for (k, x) in [
            ("range_std_m", self.range_std_m),
            ("bearing_std_deg", self.bearing_std_deg),
            ("elevation_std_deg", self.elevation_std_deg),
            ("rel_yaw_std_deg", self.rel_yaw_std_deg),
        ] {
            if !(x.is_finite() && x >= 0.0) {
                bad(k, "a standard deviation ≥ 0", x.to_string());
            }
        }
        if let Some(h) = self.hfov_deg
            && !(h.is_finite() && h > 0.0 && h <= 360.0)
        {
            bad("hfov_deg", "an angle in (0, 360] degrees", h.to_string());
        }
        out
    }
}

/// Ideal sensor parameters resolved to SI units.
#[derive(Clone, Debug, PartialEq)]
pub struct IdealSensor {
    /// Maximum range \[m\].
    pub max_range_m: f64,
    /// Half of the horizontal FOV \[rad\]; π or more means 360°.
    pub half_fov_rad: f64,
    /// Range σ \[m\].
    pub range_std_m: f64,
    /// Bearing σ \[rad\].
    pub bearing_std_rad: f64,
    /// Elevation σ \[rad\].
    pub elevation_std_rad: f64,
    /// ψ_ij σ \[rad\].
    pub rel_yaw_std_rad: f64,
    /// Delivery delay \[s\].
    pub delay_s: f64,
    /// Measurement period in physics steps (rate rounded to the physics grid).
    pub period_steps: u64,
    /// Obstacles that occlude the line of sight.
    pub world: World,
}

impl IdealSensor {
    /// From the scenario's `sensor.ideal` section, the common max range and the physics rate.
    pub fn new(cfg: &IdealSensorConfig, max_range_m: f64, physics_hz: u32) -> Self {
        let period_steps = ((physics_hz as f64 / cfg.rate_hz).round() as u64).max(1);
        Self {
            max_range_m,
            half_fov_rad: cfg
                .hfov_deg
                .map_or(std::f64::consts::PI, |h| (0.5 * h).to_radians()),
            range_std_m: cfg.range_std_m,
            bearing_std_rad: cfg.bearing_std_deg.to_radians(),
            elevation_std_rad: cfg.elevation_std_deg.to_radians(),
            rel_yaw_std_rad: cfg.rel_yaw_std_deg.to_radians(),
            delay_s: cfg.delay_s,
            period_steps,
            world: World::default(),
        }
    }

    /// The same sensor, occluded by the obstacles of `world`.
    pub fn with_world(mut self, world: World) -> Self {
        self.world = world;
        self
    }

    /// True relative position of j in i's flying frame.
    #[inline]
    fn rel_l(states: &[QuadState], i: usize, j: usize) -> Vector3<f64> {
        world_to_flying(yaw(&states[i].q_wb), &(states[j].pos_w - states[i].pos_w))
    }

    #[inline]
    fn visible_rel(&self, x: &Vector3<f64>) -> bool {
        let r2 = x.norm_squared();
        if r2 > self.max_range_m * self.max_range_m || r2 < 1e-12 {
            return false;
        }
        self.half_fov_rad >= std::f64::consts::PI || x.y.atan2(x.x).abs() <= self.half_fov_rad
    }
}

impl RelativeSensor for IdealSensor {
    /// Pairwise only: no other UAV occludes the ideal sensor, so `near` is not needed.
    fn detectable(&self, states: &[QuadState], _near: &SpatialGrid, i: usize, j: usize) -> bool {
        i != j
            && self.visible_rel(&Self::rel_l(states, i, j))
            && (self.world.is_empty() || !self.world.blocked(&states[i].pos_w, &states[j].pos_w))
    }

    fn period_steps(&self) -> u64 {
        self.period_steps
    }

    fn delay_s(&self) -> f64 {
        self.delay_s
    }

    fn max_range_m(&self) -> f64 {
        self.max_range_m
    }

    fn measure<R: Rng>(&mut self, at: Capture<'_>, rng: &mut R, out: &mut Vec<RelMeasurement>) {
        let (states, i, candidates, t_s) = at.parts();
        let psi_i = yaw(&states[i].q_wb);
        for &j in candidates {
            if j == i {
                continue;
            }
            let x = world_to_flying(psi_i, &(states[j].pos_w - states[i].pos_w));
            if !self.visible_rel(&x)
                || (!self.world.is_empty()
                    && self.world.blocked(&states[i].pos_w, &states[j].pos_w))
            {
                continue;
            }
            let r = x.norm();
            let beta = x.y.atan2(x.x);
            let eps = (x.z / r).asin();
            let n: [f64; 4] = std::array::from_fn(|_| StandardNormal.sample(rng));
            let rm = (r + self.range_std_m * n[0]).max(0.0);
            let bm = beta + self.bearing_std_rad * n[1];
            let em = eps + self.elevation_std_rad * n[2];
            let (sb, cb) = bm.sin_cos();
            let (se, ce) = em.sin_cos();
            let rel_pos_l = Vector3::new(rm * ce * cb, rm * ce * sb, rm * se);
            // Spherical σ's mapped through the local (radial, azimuth, elevation) basis.
            let u_r = Vector3::new(ce * cb, ce * sb, se);
            let u_b = Vector3::new(-sb, cb, 0.0);
            let u_e = Vector3::new(-se * cb, -se * sb, ce);
            let s_b = rm.max(0.05) * ce * self.bearing_std_rad;
            let s_e = rm.max(0.05) * self.elevation_std_rad;
            let floor = 1e-6; // keeps the covariance invertible when a σ is configured as 0
            let cov_pos_l: Matrix3<f64> =
                u_r * u_r.transpose() * (self.range_std_m.powi(2) + floor)
                    + u_b * u_b.transpose() * (s_b * s_b + floor)
                    + u_e * u_e.transpose() * (s_e * s_e + floor);
            let psi_ij = wrap_pi(yaw(&states[j].q_wb) - psi_i + self.rel_yaw_std_rad * n[3]);
            out.push(RelMeasurement {
                target: j,
                t_capture_s: t_s,
                rel_pos_l,
                cov_pos_l,
                rel_yaw: Some(psi_ij),
                var_rel_yaw: self.rel_yaw_std_rad.powi(2) + floor,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Purpose, stream};
    use nalgebra::UnitQuaternion;

    fn pair(d: Vector3<f64>, yaw_i: f64) -> Vec<QuadState> {
        let mut a = QuadState::at_rest(Vector3::new(0.0, 0.0, 1.0), yaw_i);
        a.q_wb = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_i);
        let b = QuadState::at_rest(Vector3::new(0.0, 0.0, 1.0) + d, 0.3);
        vec![a, b]
    }

    /// `detectable` through an index of `states`.
    fn det(s: &IdealSensor, states: &[QuadState], i: usize, j: usize) -> bool {
        s.detectable(states, &SpatialGrid::of_states(states, 3.0), i, j)
    }

    #[test]
    fn range_and_fov_limits() {
        let cfg = IdealSensorConfig {
            hfov_deg: Some(90.0),
            ..Default::default()
        };
        let s = IdealSensor::new(&cfg, 3.0, 1000);
        assert!(det(&s, &pair(Vector3::new(2.0, 0.0, 0.0), 0.0), 0, 1));
        assert!(!det(&s, &pair(Vector3::new(3.1, 0.0, 0.0), 0.0), 0, 1));
        // 50° off the nose is outside a 90° FOV; yawing the observer towards it brings it in.
        let d = Vector3::new(50f64.to_radians().cos(), 50f64.to_radians().sin(), 0.0) * 2.0;
        assert!(!det(&s, &pair(d, 0.0), 0, 1));
        assert!(det(&s, &pair(d, 30f64.to_radians()), 0, 1));
    }

    #[test]
    fn measurement_is_unbiased_in_the_flying_frame_and_covariance_is_consistent() {
        let cfg = IdealSensorConfig::default();
        let mut s = IdealSensor::new(&cfg, 3.0, 1000);
        let yaw_i = 1.0;
        let states = pair(Vector3::new(-1.0, 2.0, 0.2), yaw_i);
        let truth = world_to_flying(yaw_i, &Vector3::new(-1.0, 2.0, 0.2));
        let mut rng = stream(1, 0, Purpose::RelativeSensor);
        let mut out = Vec::new();
        let n = 20_000;
        let mut nees = 0.0;
        let mut mean = Vector3::zeros();
        for _ in 0..n {
            out.clear();
            s.measure(Capture::new(&states, 0, &[1], 0.0), &mut rng, &mut out);
            let m = out[0];
            let e = m.rel_pos_l - truth;
            mean += e / n as f64;
            nees += (e.transpose() * m.cov_pos_l.try_inverse().unwrap() * e)[0] / n as f64;
        }
        assert!(mean.norm() < 0.005, "bias {mean}");
        // Linearised covariance: the mean NEES of a 3-D Gaussian is 3.
        assert!((nees - 3.0).abs() < 0.15, "NEES {nees}");
    }
}
