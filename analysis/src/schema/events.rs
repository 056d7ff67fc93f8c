//! The `events` table of a traced run: one row per event, in time order. The simulation's own
//! log (flight-mode changes with their cause, lost neighbours, lost and regained leaders, the
//! operator's timeline commands, course and waypoint progress) and the metrics' events from
//! ground truth (`break`, `recover`, contacts), which a controller never sees.

use super::columns;

columns! {
    /// Every column, in file order.
    COLUMNS = [
        RUN_ID: "run_id", Utf8, required => "the run";
        T_S: "t_s", Float64, required => "time, in s";
        UAV: "uav", Int64, required => "the UAV it concerns; −1 for the whole formation";
        SOURCE: "source", Utf8, required =>
            "`sim` (the simulation's log: what the UAVs and the operator did) or `metrics` (from ground truth)";
        EVENT: "event", Utf8, required =>
            "what happened, e.g. `mode operating -> waiting (leaderlost)`, `neighbour_lost 2`, `leader_lost`, `break`, `recover`, `contact 1 4`";
    ]
}
