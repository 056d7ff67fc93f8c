//! Auto-pilot parameters (MODEL §2, thesis §3.3 Eq 3.8, §4.1 Eq 4.1, §6.1.1). The thesis treats
//! the auto-pilot as a given commercial unit, so all gains here are chosen.

use serde::{Deserialize, Serialize};

/// Gains, limits and state-machine timings of the low-level controller.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AutopilotConfig {
    /// Largest commanded tilt (magnitude of (φ_d, θ_d)) \[deg\].
    pub tilt_max_deg: f64,
    /// Lowest commanded total thrust in flight, fraction of the maximum total thrust [-].
    pub thrust_min_frac: f64,
    /// Highest commanded total thrust, fraction of the maximum total thrust [-].
    pub thrust_max_frac: f64,
    /// Proportional gains on the (φ, θ) errors → desired angular acceleration [1/s²].
    pub kp_att: [f64; 2],
    /// Derivative gains on the body rates (p, q) [1/s].
    pub kd_att: [f64; 2],
    /// Proportional gain on the yaw-rate error [1/s].
    pub kp_yaw_rate: f64,
    /// Largest commanded yaw rate [deg/s].
    pub yaw_rate_max_dps: f64,
    /// Proportional gain of the height hold ([`super::hold_accel`]) [1/s²].
    pub kp_z: f64,
    /// Vertical-velocity damping of the height hold and descent [1/s].
    pub kd_z: f64,
    /// Horizontal-velocity damping in hold and descent (drives v_h to zero) [1/s].
    pub kv_h: f64,
    /// Height of the HOME hover after take-off \[m\].
    pub takeoff_height_m: f64,
    /// Speed at which the take-off height setpoint rises [m/s].
    pub climb_rate_mps: f64,
    /// Speed at which the `land` height setpoint falls [m/s].
    pub land_rate_mps: f64,
    /// Descent speed of the emergency landing (no height measurement) [m/s].
    pub emergency_land_rate_mps: f64,
    /// Own height / velocity measurements missing this long → emergency landing \[s\].
    pub sensing_timeout_s: f64,
    /// HOME counts as reached within this distance of the take-off height \[m\].
    pub home_tolerance_m: f64,
    /// … held for this long, after which the vehicle enters WAITING \[s\].
    pub home_settle_s: f64,
    /// `land` ends (DOWN, motors off) when the estimated height is below this \[m\].
    pub touchdown_height_m: f64,
    /// Emergency landing: motors go off this long after the expected touchdown time \[s\].
    pub emergency_margin_s: f64,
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
