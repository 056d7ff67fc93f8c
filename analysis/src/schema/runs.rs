//! The `runs` table: one row per run. What the run is ([`HEAD`]), then one column per swept key
//! (named by the dotted key, typed as swept), then what it produced and how it ran ([`RESULT`]).

use arrow_schema::{DataType, Field};

use super::{Column, columns};

columns! {
    /// The columns before the swept ones: the run's identity and set-up.
    HEAD = [
        RUN_ID: "run_id", Utf8, required =>
            "stable id: the first 16 hex digits of SHA-256 over the canonical resolved scenario and the seed";
        SWEEP: "sweep", Utf8, required =>
            "sweep name (the scenario name for `formation run`)";
        SCENARIO: "scenario", Utf8, required => "scenario name";
        SEED: "seed", UInt64, required => "replicate seed";
        N_UAV: "n_uav", Int64, required => "formation size";
        PSI_B_DEG: "psi_b_deg", Float64, required => "ψ_b bias magnitude, in deg";
        STEERING: "steering", Utf8, required => "`leader_follower` or `virtual_structure`";
        SENSOR: "sensor", Utf8, required => "`ideal`, `ir` or `camera`";
        FOV_CONTROL: "fov_control", Boolean, required =>
            "aperture control (Eqs 5.20–5.21) on";
        COURSE: "course", Utf8, required => "course kind (`empty`, `cluttered`, …)";
    ]
}

columns! {
    /// The columns after the swept ones: the run's metrics and bookkeeping.
    RESULT = [
        M1_MAX_M: "m1_max_m", Float64, required =>
            "M1: maximum over time and designed pairs of |e_ij − e_ij,d|, in m";
        M1_MEAN_M: "m1_mean_m", Float64, required => "time mean of the instantaneous M1, in m";
        M1_FINAL_M: "m1_final_m", Float64, required =>
            "instantaneous M1 averaged over the last 2 s of the run, in m";
        M1_STD_M: "m1_std_m", Float64, required =>
            "standard deviation of the instantaneous M1 over the run, in m (for pooling runs)";
        M1_SAMPLES: "m1_samples", Int64, required =>
            "number of M1 samples behind the mean and std (for pooling runs)";
        BROKE: "broke", Boolean, required => "the formation broke (MODEL §9)";
        RECOVERED: "recovered", Boolean, required =>
            "it broke and was whole again by the end";
        M2_FAIL: "m2_fail", Boolean, required =>
            "broke and did not recover (M2 is the share of such runs)";
        TIME_TO_BREAK_S: "time_to_break_s", Float64, nullable =>
            "time of the first break, in s; null when it never broke";
        EDGES_IN_VIEW_FRAC: "edges_in_view_frac", Float64, nullable =>
            "time mean of the fraction of designed sensing edges detectable in truth; null without formation metrics";
        SENSING_CONNECTED_FRAC: "sensing_connected_frac", Float64, nullable =>
            "fraction of the time the detectable designed graph was connected; null without formation metrics";
        FOLLOW_SPEED_RATIO: "follow_speed_ratio", Float64, nullable =>
            "time-mean achieved speed of the true centroid / time-mean commanded formation speed, over OPERATING samples commanding more than 0.05 m/s; null if none";
        FOLLOW_TURN_RATIO: "follow_turn_ratio", Float64, nullable =>
            "time-mean |achieved turn rate| (best-fit rotation of the true positions about their centroid) / time-mean |u_wfz|, over OPERATING samples with |u_wfz| above 0.02 rad/s; null if none";
        FOLLOW_SPEED_ERR_MPS: "follow_speed_err_mps", Float64, nullable =>
            "time mean over OPERATING samples of |achieved − commanded| formation speed, in m/s; null without formation metrics";
        FOLLOW_TURN_ERR_DPS: "follow_turn_err_dps", Float64, nullable =>
            "time mean over OPERATING samples of |achieved − commanded| turn rate, in deg/s; null without formation metrics";
        COLLISIONS: "collisions", Int64, required =>
            "UAV–UAV and UAV–obstacle contacts (onsets)";
        SIM_TIME_S: "sim_time_s", Float64, required => "simulated seconds";
        WALL_TIME_S: "wall_time_s", Float64, required => "wall-clock seconds";
        RATE_HZ: "rate_hz", Float64, required =>
            "mean delivered relative-measurement rate per observed neighbour, in Hz";
        IR_SLOT_COLLISIONS: "ir_slot_collisions", Int64, required =>
            "IR channel: (receiver, report, super-slot) with two or more markers heard; 0 without IR";
        IR_SLOT_CHANGES: "ir_slot_changes", Int64, required =>
            "IR channel: super-slot changes of the markers (moves, releases, takes); 0 without IR";
        IR_UNHEARD: "ir_unheard", Int64, required =>
            "IR channel: reports in which a designed neighbour within range was silent or in a collided super-slot; 0 without IR";
        IR_CODE_CLASHES: "ir_code_clashes", Int64, required =>
            "IR channel: markers received under another's identity (equal beacon codes at one receiver); 0 without IR";
        IR_REPORT_RATE_HZ: "ir_report_rate_hz", Float64, nullable =>
            "IR channel: reports heard per designed neighbour in range per second, in Hz; null without IR";
        IR_SETTLED_S: "ir_settled_s", Float64, nullable =>
            "IR channel: time of the last super-slot or code change, in s; null when the a-priori assignment held (or without IR)";
        CRASHES: "crashes", Int64, required =>
            "UAVs that crashed (course.contact = \"crash\": an impact faster than course.crash_speed_mps); 0 under slide";
        CONTACT_SPEEDS_MPS: "contact_speeds_mps", Utf8, nullable =>
            "impact speed of every contact onset (obstacle: into its surface; UAV–UAV: the pair's approach speed, once per UAV), in m/s, ';'-separated, 3 decimals; null without contacts";
        M1_STEER_MAX_M: "m1_steer_max_m", Float64, nullable =>
            "thesis-window M1 maximum: from the first steer command on, intact samples only (chosen break rule, no crash), in m; null without such samples";
        M1_STEER_MEAN_M: "m1_steer_mean_m", Float64, nullable =>
            "thesis-window M1 time mean (as m1_steer_max_m's window), in m";
        M1_STEER_STD_M: "m1_steer_std_m", Float64, nullable =>
            "thesis-window M1 time std (as m1_steer_max_m's window), in m";
        M1_STEER_SAMPLES: "m1_steer_samples", Int64, required =>
            "samples in the thesis-window M1 (for pooling)";
        BROKE_EDGE: "broke_edge", Boolean, required =>
            "the formation broke under the edge rule (any designed edge, or a UAV's every designed edge, undetectable > T_rec; or a crash)";
        M2_FAIL_EDGE: "m2_fail_edge", Boolean, required =>
            "broke under the edge rule and did not recover";
        BROKE_LAW: "broke_law", Boolean, required =>
            "the formation broke under the thesis's rule (a UAV without the detectable neighbours its law needs > T_rec, L10467–10469; or a crash)";
        M2_FAIL_LAW: "m2_fail_law", Boolean, required =>
            "broke under the thesis's rule and did not recover";
        BREAK_SEGMENT: "break_segment", Utf8, nullable =>
            "course segment (by the monotonic course progress) where the first break under the chosen rule began; null when it never broke or off the segments";
        STATUS: "status", Utf8, required => "`ok`, `diverged` or `panicked`";
        ERROR: "error", Utf8, nullable => "what went wrong when status ≠ ok";
        ENGINE_VERSION: "engine_version", Utf8, required => "version of the engine that ran it";
        CONFIG_TOML: "config_toml", Utf8, required =>
            "the fully resolved scenario as TOML, enough to re-run this row exactly";
    ]
}

/// Every fixed column, in file order (the swept columns go between the two parts).
pub fn fixed() -> impl Iterator<Item = &'static Column> {
    HEAD.iter().chain(RESULT)
}

/// Whether `name` is a fixed column (anything else in a `runs` file is a swept column).
pub fn is_fixed(name: &str) -> bool {
    fixed().any(|c| c.name == name)
}

/// The field of a swept column: named by its dotted key, typed as swept, never null.
pub fn swept_field(key: &str, data_type: DataType) -> Field {
    Field::new(key, data_type, false)
}
