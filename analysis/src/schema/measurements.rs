//! The `measurements` table: one row per relative measurement of a sensor in a characterisation
//! scenario (§7.1). Angles in degrees; errors are absolute values.

use super::columns;

columns! {
    /// Every column, in file order.
    COLUMNS = [
        RUN_ID: "run_id", Utf8, required => "the run";
        SENSOR: "sensor", Utf8, required => "sensor kind (`ir`, `camera`, `ideal`)";
        OBSERVER: "observer", Int64, required => "observing UAV";
        TARGET: "target", Int64, required => "observed UAV";
        T_S: "t_s", Float64, required => "capture time [s]";
        DETECTED: "detected", Boolean, required => "the target was detected";
        TRUE_RANGE_M: "true_range_m", Float64, required => "true range [m]";
        TRUE_BEARING_DEG: "true_bearing_deg", Float64, required => "true bearing [deg]";
        TRUE_ELEVATION_DEG: "true_elevation_deg", Float64, required => "true elevation [deg]";
        TRUE_REL_YAW_DEG: "true_rel_yaw_deg", Float64, required =>
            "true relative yaw ψ_ij [deg] (180 = facing the observer)";
        MEAS_RANGE_M: "meas_range_m", Float64, required => "measured range [m]";
        MEAS_BEARING_DEG: "meas_bearing_deg", Float64, required => "measured bearing [deg]";
        MEAS_ELEVATION_DEG: "meas_elevation_deg", Float64, required =>
            "measured elevation [deg]";
        MEAS_REL_YAW_DEG: "meas_rel_yaw_deg", Float64, nullable =>
            "measured relative yaw [deg], when the sensor gives it";
        ERR_RANGE_M: "err_range_m", Float64, required => "|Δ range| [m]";
        ERR_BEARING_DEG: "err_bearing_deg", Float64, required => "|Δ bearing| [deg]";
        ERR_ELEVATION_DEG: "err_elevation_deg", Float64, required => "|Δ elevation| [deg]";
        ERR_REL_YAW_DEG: "err_rel_yaw_deg", Float64, nullable =>
            "|Δ relative yaw| [deg], when measured";
        ERR_POS_M: "err_pos_m", Float64, required => "‖Δx‖, the 3-D position error [m]";
        ERR_VEL_MPS: "err_vel_mps", Float64, nullable =>
            "tracker relative-velocity error [m/s], when the tracker runs";
        LATENCY_S: "latency_s", Float64, required => "capture-to-delivery latency [s]";
        POSE: "pose", Int64, required =>
            "index of the static pose in the characterisation grid (−1 when moving)";
        TARGET_ROLL_DEG: "target_roll_deg", Float64, required => "the target's roll [deg]";
        TARGET_PITCH_DEG: "target_pitch_deg", Float64, required => "the target's pitch [deg]";
    ]
}
