//! The `series` table: the decimated time series of a traced run, one row per (time, UAV); truth
//! in the world frame, then the UAV's estimates and commands.

use super::columns;

columns! {
    /// Every column, in file order.
    COLUMNS = [
        RUN_ID: "run_id", Utf8, required => "the run";
        T_S: "t_s", Float64, required => "time, in s";
        UAV: "uav", Int64, required => "UAV index";
        X_M: "x_m", Float64, required => "true position, world x, in m";
        Y_M: "y_m", Float64, required => "true position, world y, in m";
        Z_M: "z_m", Float64, required => "true height, in m";
        YAW_DEG: "yaw_deg", Float64, required => "true yaw, in deg";
        VX_MPS: "vx_mps", Float64, required => "true world velocity, x, in m/s";
        VY_MPS: "vy_mps", Float64, required => "true world velocity, y, in m/s";
        VZ_MPS: "vz_mps", Float64, required => "true world velocity, z, in m/s";
        EST_Z_M: "est_z_m", Float64, required => "estimated height, in m";
        EST_VX_L_MPS: "est_vx_l_mps", Float64, required =>
            "estimated velocity in the flying frame, x, in m/s";
        EST_VY_L_MPS: "est_vy_l_mps", Float64, required =>
            "estimated velocity in the flying frame, y, in m/s";
        CMD_AX_L_MPS2: "cmd_ax_l_mps2", Float64, required =>
            "commanded horizontal acceleration in the flying frame, x, in m/s²";
        CMD_AY_L_MPS2: "cmd_ay_l_mps2", Float64, required =>
            "commanded horizontal acceleration in the flying frame, y, in m/s²";
        CMD_YAW_RATE_DPS: "cmd_yaw_rate_dps", Float64, required => "commanded yaw rate, in deg/s";
        MODE: "mode", Utf8, required => "flight mode name";
        N_TRACKED: "n_tracked", Int64, required => "number of tracked designed neighbours";
        M1_M: "m1_m", Float64, required =>
            "instantaneous M1 of the formation, in m (the same on every UAV's row)";
        APERTURE_DEG: "aperture_deg", Float64, required =>
            "aperture α_kij of the largest-aperture pair (Eq 5.21), in deg; NaN without FOV control";
        APERTURE_DES_DEG: "aperture_des_deg", Float64, required =>
            "its desired value α_kij,d, in deg";
        BEARING_J_DEG: "bearing_j_deg", Float64, required =>
            "measured bearing of the pair's first (counter-clockwise) neighbour, in deg";
        BEARING_K_DEG: "bearing_k_deg", Float64, required =>
            "measured bearing of the pair's second neighbour, in deg";
        EST_FX_DEG: "est_fx_deg", Float64, required =>
            "virtual structure: this UAV's estimate of the formation x axis as a world angle, in deg (Fig 7.18b); NaN in leader-follower";
        EXT_CX_M: "ext_cx_m", Float64, required =>
            "external system's estimate of the formation centre, x, in m; NaN when it does not run";
        EXT_CY_M: "ext_cy_m", Float64, required =>
            "external system's estimate of the formation centre, y, in m";
        EXT_HEADING_DEG: "ext_heading_deg", Float64, required =>
            "external system's estimate of the formation heading, in deg";
    ]
}
