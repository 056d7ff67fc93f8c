//! What one run produces, before it is written: the row of the `runs` table, and optional rows of
//! the `segments`, `measurements`, `series`, `tracks` and `events` tables (CONTRACT.md "Output dataset").
//! `runner` fills these in; `output` writes them.

/// Final status of a run (the `status` column).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunStatus {
    /// Ran to the end.
    Ok,
    /// The state went non-finite.
    Diverged,
    /// The run panicked (caught).
    Panicked,
}

impl RunStatus {
    /// The `status` column's spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            RunStatus::Ok => "ok",
            RunStatus::Diverged => "diverged",
            RunStatus::Panicked => "panicked",
        }
    }
}

/// One row of the `runs` table. Columns named by CONTRACT.md keep their names.
#[derive(Clone, Debug, PartialEq)]
pub struct RunRow {
    /// Stable id (first 16 hex digits of SHA-256 over the canonical config and the seed).
    pub run_id: String,
    /// Sweep name ("" for `formation run`, which uses the scenario name).
    pub sweep: String,
    /// Scenario name.
    pub scenario: String,
    /// Replicate seed.
    pub seed: u64,
    /// Formation size.
    pub n_uav: i64,
    /// ψ_b magnitude \[deg\].
    pub psi_b_deg: f64,
    /// `leader_follower` | `virtual_structure`.
    pub steering: String,
    /// `ideal` | `ir` | `camera`.
    pub sensor: String,
    /// Aperture control on.
    pub fov_control: bool,
    /// Course kind.
    pub course: String,
    /// M1 maximum over the run \[m\].
    pub m1_max_m: f64,
    /// Time mean of the instantaneous M1 \[m\].
    pub m1_mean_m: f64,
    /// Instantaneous M1 averaged over the last 2 s \[m\].
    pub m1_final_m: f64,
    /// Std of the instantaneous M1 over the run \[m\] (for pooling mean ± std across runs).
    pub m1_std_m: f64,
    /// Number of M1 samples that entered the mean (for pooling).
    pub m1_samples: i64,
    /// The formation broke (MODEL §9).
    pub broke: bool,
    /// It broke and was whole again by the end.
    pub recovered: bool,
    /// Broke and did not recover.
    pub m2_fail: bool,
    /// Time of the first break \[s\], if any.
    pub time_to_break_s: Option<f64>,
    /// Time mean of the fraction of designed sensing edges detectable in truth (null without
    /// formation metrics).
    pub edges_in_view_frac: Option<f64>,
    /// Fraction of the time the detectable designed graph was connected (null likewise).
    pub sensing_connected_frac: Option<f64>,
    /// Time-mean achieved / commanded formation speed where the command exceeds 0.05 m/s (null
    /// if it never does).
    pub follow_speed_ratio: Option<f64>,
    /// Time-mean |achieved| / |commanded| turn rate where |u_wfz| exceeds 0.02 rad/s (null if
    /// it never does).
    pub follow_turn_ratio: Option<f64>,
    /// Time mean of |achieved − commanded| formation speed \[m/s\] (null without samples).
    pub follow_speed_err_mps: Option<f64>,
    /// Time mean of |achieved − commanded| turn rate \[deg/s\] (null without samples).
    pub follow_turn_err_dps: Option<f64>,
    /// UAV–UAV and UAV–obstacle contacts (onsets).
    pub collisions: i64,
    /// Simulated seconds.
    pub sim_time_s: f64,
    /// Wall-clock seconds.
    pub wall_time_s: f64,
    /// Mean delivered relative-measurement rate per observed neighbour \[Hz\].
    pub rate_hz: f64,
    /// What the IR channel did (zeros and nulls without IR).
    pub ir: IrChannelCounts,
    /// Crashed UAVs.
    pub crashes: i64,
    /// Impact speeds of the contact onsets \[m/s\], ';'-separated (None without contacts).
    pub contact_speeds_mps: Option<String>,
    /// Thesis-window M1 (from `steer`, intact only): max, mean, std \[m\] and samples.
    pub m1_steer_max_m: Option<f64>,
    /// See `m1_steer_max_m`.
    pub m1_steer_mean_m: Option<f64>,
    /// See `m1_steer_max_m`.
    pub m1_steer_std_m: Option<f64>,
    /// See `m1_steer_max_m`.
    pub m1_steer_samples: i64,
    /// Broke under the edge rule.
    pub broke_edge: bool,
    /// Broke and did not recover under the edge rule.
    pub m2_fail_edge: bool,
    /// Broke under the thesis's (law) rule.
    pub broke_law: bool,
    /// Broke and did not recover under the law rule.
    pub m2_fail_law: bool,
    /// Segment where the first break (chosen rule) began.
    pub break_segment: Option<String>,
    /// `ok` | `diverged` | `panicked`.
    pub status: RunStatus,
    /// What went wrong, when status ≠ ok.
    pub error: Option<String>,
    /// The fully resolved scenario as TOML (enough to re-run this row exactly).
    pub config_toml: String,
    /// Engine version.
    pub engine_version: String,
    /// One (dotted key, value) per swept key, written as extra columns named by the key.
    pub swept: Vec<(String, SweptValue)>,
}

/// The IR channel's counters of a run (`engine::sensors::ir::mac`; docs/CONTRACT.md, `runs`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct IrChannelCounts {
    /// (receiver, report, super-slot) with two or more markers heard.
    pub slot_collisions: i64,
    /// Super-slot changes (moves, releases, takes).
    pub slot_changes: i64,
    /// Reports in which a designed neighbour in range was silent or in a collided super-slot.
    pub unheard: i64,
    /// Markers received under another's identity (equal codes at one receiver).
    pub code_clashes: i64,
    /// Reports heard per designed neighbour in range per second \[Hz\] (null without IR).
    pub report_rate_hz: Option<f64>,
    /// Time of the last super-slot or code change \[s\] (null: none, or no IR).
    pub settled_s: Option<f64>,
}

/// A swept value, typed as it was swept.
#[derive(Clone, Debug, PartialEq)]
pub enum SweptValue {
    /// Integer axis.
    Int(i64),
    /// Float axis.
    Float(f64),
    /// Boolean axis.
    Bool(bool),
    /// String axis.
    Str(String),
}

/// One row of the `segments` table.
#[derive(Clone, Debug, PartialEq)]
pub struct SegmentRow {
    /// Run id.
    pub run_id: String,
    /// Segment name.
    pub segment: String,
    /// Entry time \[s\].
    pub t_enter_s: f64,
    /// Exit time \[s\].
    pub t_exit_s: f64,
    /// M1 max over the segment \[m\].
    pub m1_max_m: f64,
    /// M1 time mean over the segment \[m\].
    pub m1_mean_m: f64,
    /// The formation broke within the segment.
    pub broke: bool,
    /// M1 max over the intact samples inside \[m\] (None without any).
    pub m1_intact_max_m: Option<f64>,
    /// M1 time mean over the intact samples inside \[m\] (None without any).
    pub m1_intact_mean_m: Option<f64>,
    /// Intact samples inside.
    pub intact_samples: i64,
    /// Breaks that began inside.
    pub break_onsets: i64,
}

/// One row of the `series` table (truth in the world frame, plus estimates and commands).
#[derive(Clone, Debug, PartialEq)]
pub struct SeriesRow {
    /// Run id.
    pub run_id: String,
    /// Time \[s\].
    pub t_s: f64,
    /// UAV index.
    pub uav: i64,
    /// True position \[m\].
    pub x_m: f64,
    /// True position \[m\].
    pub y_m: f64,
    /// True position \[m\].
    pub z_m: f64,
    /// True yaw \[deg\].
    pub yaw_deg: f64,
    /// True world velocity [m/s].
    pub vx_mps: f64,
    /// True world velocity [m/s].
    pub vy_mps: f64,
    /// True world velocity [m/s].
    pub vz_mps: f64,
    /// Estimated height \[m\].
    pub est_z_m: f64,
    /// Estimated velocity in the flying frame [m/s].
    pub est_vx_l_mps: f64,
    /// Estimated velocity in the flying frame [m/s].
    pub est_vy_l_mps: f64,
    /// Commanded horizontal acceleration in the flying frame [m/s²].
    pub cmd_ax_l_mps2: f64,
    /// Commanded horizontal acceleration in the flying frame [m/s²].
    pub cmd_ay_l_mps2: f64,
    /// Commanded yaw rate [deg/s].
    pub cmd_yaw_rate_dps: f64,
    /// Flight mode name.
    pub mode: String,
    /// Number of tracked designed neighbours.
    pub n_tracked: i64,
    /// Instantaneous M1 of the formation at this time \[m\] (same on every UAV's row).
    pub m1_m: f64,
    /// Aperture α_kij of the largest-aperture pair (Eq 5.21) \[deg\]; NaN without FOV control.
    pub aperture_deg: f64,
    /// Its desired value α_kij,d \[deg\].
    pub aperture_des_deg: f64,
    /// Measured bearing of the pair's first (counter-clockwise) neighbour in L_i \[deg\].
    pub bearing_j_deg: f64,
    /// Measured bearing of the pair's second neighbour \[deg\].
    pub bearing_k_deg: f64,
    /// Virtual structure: this UAV's estimate of the formation x axis, as a world angle \[deg\]
    /// (Fig 7.18b; NaN in leader-follower).
    pub est_fx_deg: f64,
    /// External system's estimate of the formation centre \[m\] (NaN when it does not run).
    pub ext_cx_m: f64,
    /// External system's estimate of the formation centre \[m\].
    pub ext_cy_m: f64,
    /// External system's estimate of the formation heading \[deg\].
    pub ext_heading_deg: f64,
}

/// One row of the `tracks` table: what a UAV's tracker estimates of one designed neighbour.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackRow {
    /// Run id.
    pub run_id: String,
    /// Time \[s\].
    pub t_s: f64,
    /// The observer.
    pub uav: i64,
    /// Its designed neighbour.
    pub target: i64,
    /// A live track is held.
    pub tracked: bool,
    /// Detectable in truth now (the break metric's test).
    pub detectable: bool,
    /// Estimated relative position in the observer's flying frame L \[m\] (NaN untracked).
    pub est_rel_pos_l: [f64; 3],
    /// Estimated relative yaw \[deg\] (NaN untracked).
    pub est_rel_yaw_deg: f64,
}

/// One row of the `events` table.
#[derive(Clone, Debug, PartialEq)]
pub struct EventRow {
    /// Run id.
    pub run_id: String,
    /// Time \[s\].
    pub t_s: f64,
    /// The UAV concerned; −1 for the formation.
    pub uav: i64,
    /// `sim` or `metrics`.
    pub source: &'static str,
    /// What happened.
    pub event: String,
}

/// One row of the `measurements` table (characterisation scenarios), CONTRACT.md columns.
#[derive(Clone, Debug, PartialEq)]
pub struct MeasurementRow {
    /// Run id.
    pub run_id: String,
    /// Sensor kind.
    pub sensor: String,
    /// Observer UAV.
    pub observer: i64,
    /// Observed UAV.
    pub target: i64,
    /// Capture time \[s\].
    pub t_s: f64,
    /// The target was detected.
    pub detected: bool,
    /// Truth \[m\].
    pub true_range_m: f64,
    /// Truth \[deg\].
    pub true_bearing_deg: f64,
    /// Truth \[deg\].
    pub true_elevation_deg: f64,
    /// Truth \[deg\].
    pub true_rel_yaw_deg: f64,
    /// Measured \[m\].
    pub meas_range_m: f64,
    /// Measured \[deg\].
    pub meas_bearing_deg: f64,
    /// Measured \[deg\].
    pub meas_elevation_deg: f64,
    /// Measured \[deg\], when the sensor gives it.
    pub meas_rel_yaw_deg: Option<f64>,
    /// |Δ| \[m\].
    pub err_range_m: f64,
    /// |Δ| \[deg\].
    pub err_bearing_deg: f64,
    /// |Δ| \[deg\].
    pub err_elevation_deg: f64,
    /// |Δ| \[deg\].
    pub err_rel_yaw_deg: Option<f64>,
    /// ‖Δx‖ \[m\].
    pub err_pos_m: f64,
    /// Tracker velocity error [m/s].
    pub err_vel_mps: Option<f64>,
    /// Capture-to-delivery latency \[s\].
    pub latency_s: f64,
    /// Index of the static pose in the characterisation grid (−1 when moving).
    pub pose: i64,
    /// The target's roll \[deg\].
    pub target_roll_deg: f64,
    /// The target's pitch \[deg\].
    pub target_pitch_deg: f64,
}

/// Everything one run produced.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunRecord {
    /// The `runs` row.
    pub run: Option<RunRow>,
    /// `segments` rows.
    pub segments: Vec<SegmentRow>,
    /// `measurements` rows.
    pub measurements: Vec<MeasurementRow>,
    /// `series` rows (empty unless traced).
    pub series: Vec<SeriesRow>,
    /// `tracks` rows (empty unless traced).
    pub tracks: Vec<TrackRow>,
    /// `events` rows (empty unless traced).
    pub events: Vec<EventRow>,
}
