//! The `tracks` table of a traced run: one row per (time, UAV, designed neighbour), at the
//! `series` times. What the UAV's neighbour tracker (Eqs 4.4–4.6) estimates of each designed
//! neighbour, in its own flying frame L, beside whether the neighbour was detectable in truth;
//! the exporter (`formation export`) draws the estimate beside the neighbour's true position.

use super::columns;

columns! {
    /// Every column, in file order.
    COLUMNS = [
        RUN_ID: "run_id", Utf8, required => "the run";
        T_S: "t_s", Float64, required => "time, in s (the series times)";
        UAV: "uav", Int64, required => "the observing UAV";
        TARGET: "target", Int64, required => "its designed neighbour";
        TRACKED: "tracked", Boolean, required => "the observer's tracker holds a live track of it";
        DETECTABLE: "detectable", Boolean, required =>
            "its sensor could detect it in truth now (range, FOV, occlusion; the break metric's test)";
        EST_X_L_M: "est_x_l_m", Float64, required =>
            "estimated relative position in the observer's flying frame L, x, in m; NaN when not tracked";
        EST_Y_L_M: "est_y_l_m", Float64, required => "the same, y, in m";
        EST_Z_L_M: "est_z_l_m", Float64, required => "the same, z, in m";
        EST_REL_YAW_DEG: "est_rel_yaw_deg", Float64, required =>
            "estimated relative yaw ψ_ij, in deg; NaN when not tracked";
    ]
}
