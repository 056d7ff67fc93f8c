//! The `[sensor]` section: which relative sensor the UAVs carry, the range cap every sensor
//! shares, and each sensor's own subsection. It composes the sensors' sections the way the
//! scenario root composes the top-level ones, so it sits at the top of `sensors`, beside the
//! [`RelativeSensor`](super::RelativeSensor) trait that all three implement.

use super::camera::config::CameraConfig;
use super::ideal::IdealSensorConfig;
use super::ir::IrConfig;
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
    /// Maximum range [m] (MODEL §9: capped at 3 m in the §7.2 experiments, L9760).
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
