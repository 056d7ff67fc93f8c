//! Auto-pilot parameters (MODEL §2, thesis §3.3 Eq 3.8, §4.1 Eq 4.1, §6.1.1). The thesis treats
//! the auto-pilot as a given commercial unit, so all gains here are chosen.

use crate::issue::{Checks, ConfigIssue};
use serde::{Deserialize, Serialize};

/// Gains, limits and state-machine timings of the low-level controller.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AutopilotConfig {
    /// Largest commanded tilt (magnitude of (φ_d, θ_d)) \[deg\].
    /// Domain: (0, 80].
    pub tilt_max_deg: f64,
    /// Lowest commanded total thrust in flight, fraction of the maximum total thrust [-].
    /// Domain: [0, `thrust_max_frac`).
    pub thrust_min_frac: f64,
    /// Highest commanded total thrust, fraction of the maximum total thrust [-].
    /// Domain: (`thrust_min_frac`, 1]; with `thrust_min_frac`, the range must hold the hover thrust m·g of `[vehicle]`.
    pub thrust_max_frac: f64,
    /// Proportional gains on the (φ, θ) errors → desired angular acceleration [1/s²].
    /// Domain: each a gain in [0, 1e6] (as every gain below).
    pub kp_att: [f64; 2],
    /// Derivative gains on the body rates (p, q) [1/s].
    /// Domain: gains.
    pub kd_att: [f64; 2],
    /// Proportional gain on the yaw-rate error [1/s].
    /// Domain: a gain.
    pub kp_yaw_rate: f64,
    /// Largest commanded yaw rate [deg/s].
    /// Domain: (0, 3600].
    pub yaw_rate_max_dps: f64,
    /// Proportional gain of the height hold ([`super::hold_accel`]) [1/s²].
    /// Domain: a gain.
    pub kp_z: f64,
    /// Vertical-velocity damping of the height hold and descent [1/s].
    /// Domain: a gain.
    pub kd_z: f64,
    /// Horizontal-velocity damping in hold and descent (drives v_h to zero) [1/s].
    /// Domain: a gain.
    pub kv_h: f64,
    /// Height of the HOME hover after take-off \[m\].
    /// Domain: (0, 1000].
    pub takeoff_height_m: f64,
    /// Speed at which the take-off height setpoint rises [m/s].
    /// Domain: (0, 100].
    pub climb_rate_mps: f64,
    /// Speed at which the `land` height setpoint falls [m/s].
    /// Domain: (0, 100].
    pub land_rate_mps: f64,
    /// Descent speed of the emergency landing (no height measurement) [m/s].
    /// Domain: (0, 100].
    pub emergency_land_rate_mps: f64,
    /// Own height / velocity measurements missing this long → emergency landing \[s\].
    /// Domain: (0, 3600].
    pub sensing_timeout_s: f64,
    /// HOME counts as reached within this distance of the take-off height \[m\].
    /// Domain: (0, 1000].
    pub home_tolerance_m: f64,
    /// … held for this long, after which the vehicle enters WAITING \[s\].
    /// Domain: [0, 3600].
    pub home_settle_s: f64,
    /// `land` ends (DOWN, motors off) when the estimated height is below this \[m\].
    /// Domain: [0, `takeoff_height_m`).
    pub touchdown_height_m: f64,
    /// Emergency landing: motors go off this long after the expected touchdown time \[s\].
    /// Domain: [0, 3600].
    pub emergency_margin_s: f64,
}

impl AutopilotConfig {
    /// Semantic checks of the section, keys relative to it (the root places them under
    /// `autopilot`): each key's domain (its doc comment), then the orderings (thrust range,
    /// touchdown below the take-off height). That the thrust range holds the vehicle's hover
    /// thrust is a check of the root, which sees `[vehicle]` too.
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut c = Checks::new();
        c.positive("tilt_max_deg", self.tilt_max_deg, 80.0, "a tilt in degrees");
        c.within(
            "thrust_min_frac",
            self.thrust_min_frac,
            0.0,
            1.0,
            "a fraction",
        );
        c.positive("thrust_max_frac", self.thrust_max_frac, 1.0, "a fraction");
        c.all_gains("kp_att", &self.kp_att);
        c.all_gains("kd_att", &self.kd_att);
        c.gain("kp_yaw_rate", self.kp_yaw_rate);
        c.positive(
            "yaw_rate_max_dps",
            self.yaw_rate_max_dps,
            3600.0,
            "a rate in deg/s",
        );
        c.gain("kp_z", self.kp_z);
        c.gain("kd_z", self.kd_z);
        c.gain("kv_h", self.kv_h);
        c.positive(
            "takeoff_height_m",
            self.takeoff_height_m,
            1.0e3,
            "a height in m",
        );
        c.positive(
            "climb_rate_mps",
            self.climb_rate_mps,
            100.0,
            "a speed in m/s",
        );
        c.positive("land_rate_mps", self.land_rate_mps, 100.0, "a speed in m/s");
        c.positive(
            "emergency_land_rate_mps",
            self.emergency_land_rate_mps,
            100.0,
            "a speed in m/s",
        );
        c.positive(
            "sensing_timeout_s",
            self.sensing_timeout_s,
            3600.0,
            "a time in s",
        );
        c.positive(
            "home_tolerance_m",
            self.home_tolerance_m,
            1.0e3,
            "a distance in m",
        );
        c.within(
            "home_settle_s",
            self.home_settle_s,
            0.0,
            3600.0,
            "a time in s",
        );
        c.within(
            "touchdown_height_m",
            self.touchdown_height_m,
            0.0,
            1.0e3,
            "a height in m",
        );
        c.within(
            "emergency_margin_s",
            self.emergency_margin_s,
            0.0,
            3600.0,
            "a time in s",
        );
        let mut out = c.finish();
        if !out.is_empty() {
            return out;
        }
        if !(self.thrust_min_frac < self.thrust_max_frac) {
            out.push(ConfigIssue::new(
                "thrust_min_frac",
                format!(
                    "a fraction below autopilot.thrust_max_frac = {}",
                    self.thrust_max_frac
                ),
                self.thrust_min_frac.to_string(),
            ));
        }
        if !(self.touchdown_height_m < self.takeoff_height_m) {
            out.push(ConfigIssue::new(
                "touchdown_height_m",
                format!(
                    "a height below autopilot.takeoff_height_m = {} m",
                    self.takeoff_height_m
                ),
                self.touchdown_height_m.to_string(),
            ));
        }
        out
    }
}

impl Default for AutopilotConfig {
    fn default() -> Self {
        Self {
            // [chosen] MODEL §2 suggests 25°; keeps Eq 4.1's small-angle form within ≈ 7 %.
            tilt_max_deg: 25.0,
            // [chosen] ≈ 25 % of hover thrust: descents stay controllable, rotors keep spinning.
            thrust_min_frac: 0.15,
            // [chosen] leaves 5 % of the rotor range for attitude torques at full thrust.
            thrust_max_frac: 0.95,
            // [chosen] ω_n ≈ 12 rad/s, ζ ≈ 0.73 on J θ̈ = τ; ≈ 45° phase margin with the 20 ms
            // motor lag, and well faster than the 40 Hz outer loops.
            kp_att: [150.0, 150.0],
            // [chosen] see `kp_att`.
            kd_att: [18.0, 18.0],
            // [chosen] yaw-rate time constant 0.2 s (yaw authority d ω² is small).
            kp_yaw_rate: 5.0,
            // [chosen] the formation controllers ask for far less.
            yaw_rate_max_dps: 90.0,
            // [chosen] ω_n = 2 rad/s, ζ = 0.75 height hold: < 2 cm RMS with 5 % thrust noise.
            kp_z: 4.0,
            // [chosen] see `kp_z`.
            kd_z: 3.0,
            // [chosen] 0.5 s velocity time constant, slower than the attitude loop.
            kv_h: 2.0,
            // [thesis §6.1.1, L8065] default formation height 1 m.
            takeoff_height_m: 1.0,
            // [chosen] gentle climb.
            climb_rate_mps: 0.5,
            // [thesis §6.1.1, L8085 "gradually decreasing the desired height"; rate chosen].
            land_rate_mps: 0.3,
            // [chosen] "gently turning off the motors" (§6.1.1, L8166): a slow open descent.
            emergency_land_rate_mps: 0.3,
            // [chosen] 20 frames of the 40 Hz stack.
            sensing_timeout_s: 0.5,
            // [chosen] a few height-sensor σ (7 cm) of the filtered estimate.
            home_tolerance_m: 0.1,
            // [chosen] one closed-loop height time constant or so.
            home_settle_s: 1.0,
            // [chosen] the body origin rests at z = 0; 0.1 m ≈ the filtered height noise.
            touchdown_height_m: 0.1,
            // [chosen] covers the descent's transient and the height error at the trigger.
            emergency_margin_s: 1.5,
        }
    }
}
