//! The `[sensor]` section: which relative sensor the UAVs carry, the range cap every sensor
//! shares, and each sensor's own subsection. It composes the sensors' sections the way the
//! scenario root composes the top-level ones, so it sits at the top of `sensors`, beside the
//! [`RelativeSensor`](super::RelativeSensor) trait that all three implement.

use super::camera::config::CameraConfig;
use super::ideal::IdealSensorConfig;
use super::ir::config::IrConfig;
use crate::issue::ConfigIssue;
use serde::{Deserialize, Serialize};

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
    /// Maximum range \[m\] (MODEL §9: capped at 3 m in the §7.2 experiments, L9760).
    /// Domain: (0, ∞), finite.
    pub max_range_m: f64,
    /// Ideal sensor parameters.
    pub ideal: IdealSensorConfig,
    /// Camera parameters (§5.1.1).
    pub camera: CameraConfig,
    /// IR system parameters (§5.1.2).
    pub ir: IrConfig,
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

impl SensorConfig {
    /// Semantic checks of the section and its subsections, keys relative to it (`max_range_m`,
    /// `camera.width_px`; the root places them under `sensor`): every subsection, whatever the
    /// kind.
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut out = Vec::new();
        if !(self.max_range_m.is_finite() && self.max_range_m > 0.0) {
            out.push(ConfigIssue::new(
                "max_range_m",
                "a range > 0 m",
                self.max_range_m.to_string(),
            ));
        }
        // Every subsection whatever the kind, so that no value is accepted out of its domain
        // (a NaN under `[sensor.ir]` of a camera scenario is refused too); the code book's
        // size (`IrConfig::id_issues`) is a check of the root, for the IR sensor only.
        out.extend(self.ir.issues().into_iter().map(|i| i.under("ir")));
        out.extend(self.camera.issues().into_iter().map(|i| i.under("camera")));
        out.extend(self.ideal.issues().into_iter().map(|i| i.under("ideal")));
        out
    }
}
