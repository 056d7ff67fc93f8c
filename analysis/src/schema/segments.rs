//! The `segments` table: one row per (run, course segment) where the course defines segments
//! (Fig 7.20c).

use super::columns;

columns! {
    /// Every column, in file order.
    COLUMNS = [
        RUN_ID: "run_id", Utf8, required => "the run";
        SEGMENT: "segment", Utf8, required => "segment name";
        T_ENTER_S: "t_enter_s", Float64, required => "when the formation centre entered it, in s";
        T_EXIT_S: "t_exit_s", Float64, required => "when it left, in s";
        M1_MAX_M: "m1_max_m", Float64, required => "M1 maximum inside the segment, in m";
        M1_MEAN_M: "m1_mean_m", Float64, required =>
            "time mean of the instantaneous M1 inside the segment, in m";
        BROKE: "broke", Boolean, required => "the formation broke inside the segment";
        M1_INTACT_MAX_M: "m1_intact_max_m", Float64, nullable =>
            "M1 maximum inside the segment over the samples from the first steer on with the formation intact (chosen break rule, no crash), in m; null without such samples";
        M1_INTACT_MEAN_M: "m1_intact_mean_m", Float64, nullable =>
            "time mean of M1 inside the segment over the intact samples, in m; null without such samples";
        INTACT_SAMPLES: "intact_samples", Int64, required =>
            "samples inside the segment from the first steer on with the formation intact";
        BREAK_ONSETS: "break_onsets", Int64, required =>
            "breaks (chosen rule; a crash counts) that began while the formation was in the segment";
    ]
}
