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
        T_S: "t_s", Float64, required => "capture time, in s";
        DETECTED: "detected", Boolean, required => "the target was detected";
        TRUE_RANGE_M: "true_range_m", Float64, required => "true range, in m";
        TRUE_BEARING_DEG: "true_bearing_deg", Float64, required => "true bearing, in deg";
        TRUE_ELEVATION_DEG: "true_elevation_deg", Float64, required => "true elevation, in deg";
        TRUE_REL_YAW_DEG: "true_rel_yaw_deg", Float64, required =>
            "true relative yaw ψ_ij, in deg (180 = facing the observer)";
        MEAS_RANGE_M: "meas_range_m", Float64, required => "measured range, in m";
        MEAS_BEARING_DEG: "meas_bearing_deg", Float64, required => "measured bearing, in deg";
        MEAS_ELEVATION_DEG: "meas_elevation_deg", Float64, required =>
            "measured elevation, in deg";
        MEAS_REL_YAW_DEG: "meas_rel_yaw_deg", Float64, nullable =>
            "measured relative yaw, in deg, when the sensor gives it";
        ERR_RANGE_M: "err_range_m", Float64, required => "|Δ range|, in m";
        ERR_BEARING_DEG: "err_bearing_deg", Float64, required => "|Δ bearing|, in deg";
        ERR_ELEVATION_DEG: "err_elevation_deg", Float64, required => "|Δ elevation|, in deg";
        ERR_REL_YAW_DEG: "err_rel_yaw_deg", Float64, nullable =>
            "|Δ relative yaw|, in deg, when measured";
        ERR_POS_M: "err_pos_m", Float64, required => "‖Δx‖, the 3-D position error, in m";
        ERR_VEL_MPS: "err_vel_mps", Float64, nullable =>
            "tracker relative-velocity error, in m/s, when the tracker runs";
        LATENCY_S: "latency_s", Float64, required => "capture-to-delivery latency, in s";
        POSE: "pose", Int64, required =>
            "index of the static pose in the characterisation grid (−1 when moving)";
        TARGET_ROLL_DEG: "target_roll_deg", Float64, required => "the target's roll, in deg";
        TARGET_PITCH_DEG: "target_pitch_deg", Float64, required => "the target's pitch, in deg";
    ]
}
