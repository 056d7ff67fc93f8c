//! The scenario configuration: the resolved form of a scenario TOML file. Each section maps one
//! to one onto a parameter struct of the engine (docs/ARCHITECTURE.md §1, "Names"). Defaults are
//! the thesis's values where it gives them and documented choices where it does not.
//!
//! This module only describes and validates values; reading files is the `experiments` crate's job.

pub use crate::control::config::ControlConfig;
pub use crate::control::formation::{
    FormationConfig, GraphKind, HeadingRule, MAX_UAV, Shape, StartKind,
};
pub use crate::control::steering::{Driver, RandomPointsConfig, SteeringConfig, SteeringMode};
use crate::issue::Checks;
pub use crate::issue::ConfigIssue;
pub use crate::sensors::camera::config::{
    CameraConfig, CameraCovariance, CameraPreset, focal_from_hfov,
};
pub use crate::sensors::config::{SensorConfig, SensorKind};
pub use crate::sensors::ideal::IdealSensorConfig;
pub use crate::sim::script::{Command, Condition, TimelineEvent, default_timeline};
pub use crate::world::CourseConfig;
use serde::{Deserialize, Serialize};

/// A fully resolved scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScenarioConfig {
    /// Scenario name (recorded in the `scenario` column).
    pub name: String,
    /// Free text for humans.
    pub description: String,
    /// Time base.
    pub sim: SimConfig,
    /// Desired geometry and graphs.
    pub formation: FormationConfig,
    /// Relative sensor.
    pub sensor: SensorConfig,
    /// Actuation and calibration uncertainty (thesis §6.2.1).
    pub uncertainty: UncertaintyConfig,
    /// How the formation is steered (§5.2.2).
    pub steering: SteeringConfig,
    /// Formation-control gains and switches (§4.2.2, §5.2.1).
    pub control: ControlConfig,
    /// The arena (empty or a course with obstacles).
    pub course: CourseConfig,
    /// Metric definitions (MODEL §9).
    pub metrics: MetricsConfig,
    /// Test-only fault injection, used to check that sweeps isolate failures.
    pub debug: DebugConfig,
    /// Platform parameters (MODEL §1; Hummingbird-class, chosen).
    pub vehicle: crate::dynamics::QuadrotorConfig,
    /// Auto-pilot parameters (MODEL §2).
    pub autopilot: crate::autopilot::AutopilotConfig,
    /// Self sensors: height, optic flow, IMU, gyro (MODEL §3).
    pub self_sensors: crate::sensors::self_sensors::SelfSensorConfig,
    /// Self-state KF and neighbour tracker (MODEL §3, §4).
    pub estimation: EstimationConfig,
    /// Sensor characterisation (§7.1): when present, the run places a target UAV at fixed poses
    /// (or moves it) in front of a static observer instead of flying a formation.
    pub characterization: Option<CharacterizationConfig>,
    /// The §6.1.1 command set as a timeline (`takeoff`, `operate`, `vgoto`, `stop`, `land`).
    pub timeline: Vec<TimelineEvent>,
}

impl Default for ScenarioConfig {
    fn default() -> Self {
        Self {
            name: "unnamed".into(),
            description: String::new(),
            sim: SimConfig::default(),
            formation: FormationConfig::default(),
            sensor: SensorConfig::default(),
            uncertainty: UncertaintyConfig::default(),
            steering: SteeringConfig::default(),
            control: ControlConfig::default(),
            course: CourseConfig::default(),
            metrics: MetricsConfig::default(),
            debug: DebugConfig::default(),
            vehicle: Default::default(),
            autopilot: Default::default(),
            self_sensors: Default::default(),
            estimation: Default::default(),
            characterization: None,
            timeline: default_timeline(),
        }
    }
}

/// Time base. The physics runs at `physics_hz`, the onboard stack (estimators, controllers) at
/// `control_hz`; the first must be an integer multiple of the second (validated).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Simulated duration \[s\]. Domain: (0, 1e6].
    pub duration_s: f64,
    /// Physics (integration) rate \[Hz\]. 1 kHz \[chosen\]: results change little from 400 Hz up.
    /// Domain: 100..=100000, a multiple of `control_hz`.
    pub physics_hz: u32,
    /// Onboard stack rate \[Hz\]; the thesis's stack ran at 40 Hz (L8878). Domain: 1..=1000.
    pub control_hz: u32,
    /// Decimation rate of the `series` table \[Hz\]. Domain: (0, 1e5] (above the control rate
    /// every control step is traced).
    pub trace_hz: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            duration_s: 60.0,
            physics_hz: 1000,
            control_hz: 40,
            trace_hz: 10.0,
        }
    }
}

impl SimConfig {
    /// Semantic checks of the section, keys relative to it.
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut out = Vec::new();
        let mut bad = |k: &str, e: &str, f: String| out.push(ConfigIssue::new(k, e, f));
        if !(self.duration_s.is_finite() && self.duration_s > 0.0 && self.duration_s <= 1.0e6) {
            bad(
                "duration_s",
                "a duration in seconds, > 0 and ≤ 1e6",
                self.duration_s.to_string(),
            );
        }
        if self.control_hz == 0 || self.control_hz > 1000 {
            bad(
                "control_hz",
                "an integer rate in 1..=1000 Hz",
                self.control_hz.to_string(),
            );
        }
        if self.physics_hz < 100 || self.physics_hz > 100_000 {
            bad(
                "physics_hz",
                "an integer rate in 100..=100000 Hz",
                self.physics_hz.to_string(),
            );
        } else if self.control_hz != 0 && !self.physics_hz.is_multiple_of(self.control_hz) {
            bad(
                "physics_hz",
                &format!(
                    "an integer multiple of sim.control_hz = {}",
                    self.control_hz
                ),
                self.physics_hz.to_string(),
            );
        }
        if !(self.trace_hz > 0.0 && self.trace_hz <= 1.0e5) {
            bad(
                "trace_hz",
                "a rate > 0 and ≤ 1e5 Hz",
                self.trace_hz.to_string(),
            );
        }
        out
    }
}

/// How the per-UAV ψ_b is drawn from its magnitude (MODEL §1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BiasMode {
    /// ±ψ_b with a random sign per UAV (default; §7.2.4 "±10°").
    RandomSign,
    /// Uniform in [−ψ_b, ψ_b] per UAV.
    Uniform,
}

/// Uncertainty sources of §6.2.1.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UncertaintyConfig {
    /// ψ_b bias magnitude \[deg\] (L8295). Domain: [0, 90].
    pub psi_b_deg: f64,
    /// How each UAV's ψ_b is drawn.
    pub psi_b_mode: BiasMode,
    /// Per-propeller thrust noise σ as a fraction of the thrust (thesis 5 %, L8219). Domain:
    /// [0, 0.5].
    pub thrust_noise: f64,
    /// How long each thrust-noise draw is held \[s\] [chosen: 20 ms], so the disturbance does not
    /// vanish as the physics rate grows. Domain: (0, 3600].
    pub thrust_noise_hold_s: f64,
    /// σ of the auto-pilot AHRS's constant roll/pitch bias \[deg\] [chosen: 0.5°, a calibrated
    /// commercial AHRS]. The inner attitude loop runs at the physics rate on this AHRS; a bias
    /// rather than white noise keeps that loop cheap and is what the disturbance estimate f of the
    /// self-state KF must absorb. Domain: [0, 30].
    pub ahrs_bias_std_deg: f64,
}

impl Default for UncertaintyConfig {
    fn default() -> Self {
        Self {
            psi_b_deg: 0.0,
            psi_b_mode: BiasMode::RandomSign,
            thrust_noise: 0.05,
            thrust_noise_hold_s: 0.02,
            ahrs_bias_std_deg: 0.5,
        }
    }
}

impl UncertaintyConfig {
    /// Semantic checks of the section, keys relative to it.
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut out = Vec::new();
        let mut bad = |k: &str, e: &str, f: String| out.push(ConfigIssue::new(k, e, f));
        if !(self.psi_b_deg.is_finite() && self.psi_b_deg >= 0.0 && self.psi_b_deg <= 90.0) {
            bad(
                "psi_b_deg",
                "a bias magnitude in 0..=90 degrees",
                self.psi_b_deg.to_string(),
            );
        }
        if !(self.thrust_noise.is_finite() && self.thrust_noise >= 0.0 && self.thrust_noise <= 0.5)
        {
            bad(
                "thrust_noise",
                "a fraction of the thrust in 0..=0.5",
                self.thrust_noise.to_string(),
            );
        }
        if !(self.thrust_noise_hold_s > 0.0 && self.thrust_noise_hold_s <= 3600.0) {
            bad(
                "thrust_noise_hold_s",
                "a hold period > 0 and ≤ 3600 s",
                self.thrust_noise_hold_s.to_string(),
            );
        }
        if !(0.0..=30.0).contains(&self.ahrs_bias_std_deg) {
            bad(
                "ahrs_bias_std_deg",
                "a σ in 0..=30 degrees",
                self.ahrs_bias_std_deg.to_string(),
            );
        }
        out
    }
}

/// Which rule says the formation broke (`metrics.break_rule`, MODEL §9). Both are always
/// measured (the `m2_fail_edge` / `m2_fail_law` columns); this one decides `broke`, `recovered`,
/// `m2_fail`, `time_to_break_s`, the break's segment and the intact windows of M1.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BreakRule {
    /// Ours, stricter than the thesis: any designed (directed) sensing edge undetectable for
    /// longer than T_rec, or a UAV with no detectable designed neighbour for longer than T_rec.
    #[default]
    Edge,
    /// The thesis's (L10467–10469, L10527–10529): a UAV without, for longer than T_rec, the
    /// detectable neighbours its law needs — in leader-follower a follower its leader(s) (with
    /// `steering.lost_leader_trigger = "any"` every one of its upstream group, with `"all"` at
    /// least one; the leader needs none), in the virtual structure any one designed neighbour.
    Law,
}

/// Metric definitions (MODEL §9).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MetricsConfig {
    /// T_rec \[s\]: an edge undetectable for longer than this breaks the formation [chosen: 2 s].
    /// Domain: (0, 1e6].
    pub t_rec_s: f64,
    /// Distance between two UAV centres below which they are in contact \[m\]
    /// [chosen: two rotor spans, 2·(arm + prop radius) ≈ 0.5 m]. Domain: [0, 100].
    pub collision_distance_m: f64,
    /// Metrics start when every UAV is OPERATING, plus this settling time \[s\]. Domain: [0, 1e6].
    pub settle_s: f64,
    /// The timeline's `converged` condition: true M1 below this \[m\] [chosen: 0.1 m]...
    /// Domain: (0, 1000].
    pub converged_m1_m: f64,
    /// ... for at least this long \[s\] [chosen: 2 s]. Domain: [0, 1e6].
    pub converged_hold_s: f64,
    /// Which break rule decides `broke` / `m2_fail` (`edge` | `law`) [chosen default `edge`,
    /// the rule before the switch existed; both are reported in every run].
    pub break_rule: BreakRule,
}

impl Default for MetricsConfig {
    fn default() -> Self {
        Self {
            t_rec_s: 2.0,
            collision_distance_m: 0.5,
            settle_s: 0.0,
            converged_m1_m: 0.1,
            converged_hold_s: 2.0,
            break_rule: BreakRule::Edge,
        }
    }
}

impl MetricsConfig {
    /// Semantic checks of the section, keys relative to it.
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut c = Checks::new();
        c.positive("t_rec_s", self.t_rec_s, 1.0e6, "a time in s");
        c.within(
            "collision_distance_m",
            self.collision_distance_m,
            0.0,
            100.0,
            "a distance in m",
        );
        c.within("settle_s", self.settle_s, 0.0, 1.0e6, "a time in s");
        c.positive(
            "converged_m1_m",
            self.converged_m1_m,
            1.0e3,
            "a distance in m",
        );
        c.within(
            "converged_hold_s",
            self.converged_hold_s,
            0.0,
            1.0e6,
            "a time in s",
        );
        c.finish()
    }
}

/// Onboard estimators.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimationConfig {
    /// Self-state KF (Eqs 4.2–4.3).
    pub self_state: crate::estimation::self_state::SelfStateConfig,
    /// Neighbour tracker (Eqs 4.4–4.6).
    pub tracker: crate::estimation::neighbour_tracker::TrackerConfig,
}

impl EstimationConfig {
    /// Semantic checks of both filters' sections, keys relative to `estimation`.
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut c = Checks::new();
        c.extend_under("self_state", self.self_state.issues());
        c.extend_under("tracker", self.tracker.issues());
        c.finish()
    }
}

/// How the characterisation target is placed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CharacterizationMode {
    /// Every combination of the pose lists, each held for `dwell_s` (Tables 7.1/7.2 static
    /// positions).
    Static,
    /// The target circles the observer at `moving_range_m` and `moving_speed_mps` while yawing
    /// at `moving_turn_dps` (the moving-marker experiments: velocity and attitude errors).
    Moving,
}

/// Sensor characterisation set-up (§7.1.1, §7.1.2). The observer (UAV 0) hovers level at the
/// origin at `height_m`, yaw 0; the target (UAV 1) is placed in the observer's frame. Poses are
/// exact (no flight dynamics), as on the thesis's test benches.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CharacterizationConfig {
    /// Static grid or moving target.
    pub mode: CharacterizationMode,
    /// Observer height \[m\].
    pub height_m: f64,
    /// Target ranges \[m\] (3-D distance between the centres).
    pub ranges_m: Vec<f64>,
    /// Target bearings in the observer's frame \[deg\].
    pub bearings_deg: Vec<f64>,
    /// Target elevations in the observer's frame \[deg\].
    pub elevations_deg: Vec<f64>,
    /// Target yaw relative to the observer \[deg\].
    pub target_yaw_deg: Vec<f64>,
    /// Target roll \[deg\] (rotation about its x axis).
    pub target_roll_deg: Vec<f64>,
    /// Target pitch \[deg\] (rotation about its y axis).
    pub target_pitch_deg: Vec<f64>,
    /// Time spent at each static pose \[s\].
    pub dwell_s: f64,
    /// Moving mode: circle radius \[m\].
    pub moving_range_m: f64,
    /// Moving mode: tangential speed [m/s].
    pub moving_speed_mps: f64,
    /// Moving mode: the target's own yaw rate [deg/s] (a full 360° turn over the run).
    pub moving_turn_dps: f64,
}

impl Default for CharacterizationConfig {
    fn default() -> Self {
        Self {
            mode: CharacterizationMode::Static,
            height_m: 1.0,
            ranges_m: vec![1.0, 2.0, 3.0],
            bearings_deg: vec![0.0],
            elevations_deg: vec![0.0],
            target_yaw_deg: vec![0.0],
            target_roll_deg: vec![0.0],
            target_pitch_deg: vec![0.0],
            dwell_s: 2.0,
            moving_range_m: 2.0,
            moving_speed_mps: 0.5,
            moving_turn_dps: 12.0,
        }
    }
}

impl CharacterizationConfig {
    /// Semantic checks of the section, keys relative to it. That the formation has the two UAVs
    /// the set-up needs is a check of the root, which sees both sections.
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut out = Vec::new();
        let mut bad = |k: &str, e: &str, f: String| out.push(ConfigIssue::new(k, e, f));
        if self.ranges_m.iter().any(|r| !(r.is_finite() && *r > 0.05)) || self.ranges_m.is_empty() {
            bad(
                "ranges_m",
                "a non-empty list of ranges > 0.05 m",
                format!("{:?}", self.ranges_m),
            );
        }
        for (k, l) in [
            ("bearings_deg", &self.bearings_deg),
            ("elevations_deg", &self.elevations_deg),
            ("target_yaw_deg", &self.target_yaw_deg),
            ("target_roll_deg", &self.target_roll_deg),
            ("target_pitch_deg", &self.target_pitch_deg),
        ] {
            if l.is_empty() || l.iter().any(|x| !x.is_finite()) {
                bad(
                    k,
                    "a non-empty list of finite angles in degrees",
                    format!("{l:?}"),
                );
            }
        }
        if self.elevations_deg.iter().any(|e| e.abs() > 89.0) {
            bad(
                "elevations_deg",
                "elevations within ±89°",
                format!("{:?}", self.elevations_deg),
            );
        }
        if !(self.dwell_s.is_finite() && self.dwell_s > 0.0) {
            bad("dwell_s", "a time > 0 s", self.dwell_s.to_string());
        }
        if !(self.moving_range_m.is_finite() && self.moving_range_m > 0.05) {
            bad(
                "moving_range_m",
                "a radius > 0.05 m",
                self.moving_range_m.to_string(),
            );
        }
        let mut c = Checks::new();
        c.all_within("ranges_m", &self.ranges_m, 0.0, 1.0e3, "ranges in m");
        for (k, l) in [
            ("bearings_deg", &self.bearings_deg),
            ("target_yaw_deg", &self.target_yaw_deg),
            ("target_roll_deg", &self.target_roll_deg),
            ("target_pitch_deg", &self.target_pitch_deg),
        ] {
            c.all_within(k, l, -360.0, 360.0, "angles in degrees");
        }
        c.positive("height_m", self.height_m, 1.0e3, "a height in m");
        c.within("dwell_s", self.dwell_s, 0.0, 3600.0, "a time in s");
        c.within(
            "moving_range_m",
            self.moving_range_m,
            0.0,
            1.0e3,
            "a radius in m",
        );
        c.within(
            "moving_speed_mps",
            self.moving_speed_mps,
            0.0,
            100.0,
            "a speed in m/s",
        );
        c.within(
            "moving_turn_dps",
            self.moving_turn_dps,
            -3600.0,
            3600.0,
            "a rate in deg/s",
        );
        // Each bound once: a value the checks above already refused is not named twice.
        for i in c.finish() {
            if !out.iter().any(|o| o.key == i.key) {
                out.push(i);
            }
        }
        out
    }

    /// The static poses, in a fixed order: (range, bearing, elevation, yaw, roll, pitch) with
    /// angles in degrees.
    pub fn poses(&self) -> Vec<[f64; 6]> {
        let mut v = Vec::new();
        for &r in &self.ranges_m {
            for &b in &self.bearings_deg {
                for &e in &self.elevations_deg {
                    for &y in &self.target_yaw_deg {
                        for &ro in &self.target_roll_deg {
                            for &p in &self.target_pitch_deg {
                                v.push([r, b, e, y, ro, p]);
                            }
                        }
                    }
                }
            }
        }
        v
    }
}

/// Test-only fault injection.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DebugConfig {
    /// Panic when the simulated time passes this \[s\].
    pub panic_at_s: Option<f64>,
    /// Inject a NaN into vehicle 0's state when the simulated time passes this \[s\].
    pub nan_at_s: Option<f64>,
}

impl DebugConfig {
    /// Semantic checks of the section, keys relative to it (`debug`): times when set.
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut c = Checks::new();
        c.within_opt("panic_at_s", self.panic_at_s, 0.0, 1.0e6, "a time in s");
        c.within_opt("nan_at_s", self.nan_at_s, 0.0, 1.0e6, "a time in s");
        c.finish()
    }
}

impl ScenarioConfig {
    /// Semantic checks that the type system cannot express. Returns every issue found: each
    /// section's own checks, in the order of the sections, then the checks that need two
    /// sections at once.
    pub fn validate(&self) -> Result<(), Vec<ConfigIssue>> {
        let sections = [
            ("sim", self.sim.issues()),
            ("formation", self.formation.issues()),
            ("sensor", self.sensor.issues()),
            ("uncertainty", self.uncertainty.issues()),
            ("course", self.course.issues()),
            ("steering", self.steering.issues()),
            ("metrics", self.metrics.issues()),
            ("control", self.control.issues()),
            ("vehicle", self.vehicle.issues()),
            ("autopilot", self.autopilot.issues()),
            ("self_sensors", self.self_sensors.issues()),
            ("estimation", self.estimation.issues()),
            ("debug", self.debug.issues()),
            (
                "characterization",
                self.characterization
                    .as_ref()
                    .map_or_else(Vec::new, CharacterizationConfig::issues),
            ),
        ];
        let mut v: Vec<ConfigIssue> = sections
            .into_iter()
            .flat_map(|(prefix, issues)| issues.into_iter().map(move |i| i.under(prefix)))
            .collect();
        // Cross-section: the auto-pilot's thrust range (fractions of `[vehicle]`'s maximum total
        // thrust) must hold the hover thrust m·g, or the vehicle can neither hold a height nor
        // take off (only once both sections are sound on their own).
        if v.iter()
            .all(|i| !i.key.starts_with("vehicle.") && !i.key.starts_with("autopilot."))
        {
            let (hover, max) = (
                self.vehicle.hover_thrust_n(),
                self.vehicle.max_total_thrust_n(),
            );
            let (lo, hi) = (
                self.autopilot.thrust_min_frac,
                self.autopilot.thrust_max_frac,
            );
            if !(lo * max < hover && hover < hi * max) {
                v.push(
                    ConfigIssue::new(
                        "autopilot.thrust_max_frac",
                        format!(
                            "a thrust range [thrust_min_frac, thrust_max_frac] × {max:.3} N (4 b \
                             ω_max², [vehicle]) that holds the hover thrust m·g = {hover:.3} N"
                        ),
                        format!(
                            "[{lo}, {hi}] × {max:.3} N = [{:.3}, {:.3}] N",
                            lo * max,
                            hi * max
                        ),
                    )
                    .with_help(
                        "raise vehicle.omega_max_rads or vehicle.thrust_coeff, lower \
                         vehicle.mass_kg, or widen the autopilot's thrust fractions",
                    ),
                );
            }
        }
        let n_uav = self.formation.n_uav;
        // Cross-section: the characterisation set-up (§7.1) is an observer and a target, so it
        // constrains `formation.n_uav`, which only the root sees together with it.
        if self.characterization.is_some() && n_uav != 2 {
            v.push(ConfigIssue::new(
                "formation.n_uav",
                "2 in a characterisation scenario (an observer and a target)",
                n_uav.to_string(),
            ));
        }
        // The IR code book at `sensor.ir.ids.d_min` must hold `sensor.ir.ids.codes` codes (the
        // markers reuse them beyond two hops, `sensors::ir::mac`, so `formation.n_uav` does not
        // bound it; checked only when the IR sensor is used).
        if self.sensor.kind == SensorKind::Ir {
            v.extend(
                self.sensor
                    .ir
                    .id_issues()
                    .into_iter()
                    .map(|i| i.under("sensor.ir")),
            );
        }
        // Cross-section: the course teleoperator's `course` path is the parametric course's
        // centreline.
        if self.steering.driver == crate::control::steering::Driver::TeleopCourse
            && self.steering.teleop_course.path
                == crate::control::steering::external::course_teleop::CoursePath::Course
            && self.course.scenario2.is_none()
        {
            v.push(
                ConfigIssue::new(
                    "steering.teleop_course.path",
                    "\"goals\" unless course.kind = \"scenario2\" (its centreline)",
                    "\"course\"",
                )
                .with_help("set course.kind = \"scenario2\" with [course.scenario2]"),
            );
        }
        if let Some(v_max) = self.steering.max_edge_speed_mps
            && !(v_max.is_finite() && v_max > 0.0)
        {
            v.push(ConfigIssue::new(
                "steering.max_edge_speed_mps",
                "a speed > 0 m/s (or leave it out: the script as written)",
                v_max.to_string(),
            ));
        }
        // Cross-section: every designed edge must be sensable at the desired shape (G_S = G_F,
        // MODEL §7): an edge longer than `sensor.max_range_m` is never measured, so the law
        // would fly on the others and the metrics would call the formation broken from the
        // start. Refused, naming the edges (only once the formation section itself is sound).
        if v.iter().all(|i| !i.key.starts_with("formation.")) && self.sensor.max_range_m.is_finite()
        {
            v.extend(unsensable_edges(&self.formation, self.sensor.max_range_m));
        }
        for (k, e) in self.timeline.iter().enumerate() {
            let mut issues = e.issues();
            // Cross-section: an event's `uav` is bounded by `formation.n_uav`, which the event
            // does not see. Its issue takes the field's place among the event's own (which
            // come in field order): after `t_s`'s and `delay_s`'s, before `v_mps`'s.
            if let Some(u) = e.uav
                && u >= n_uav
            {
                let at = issues
                    .iter()
                    .take_while(|i| i.key == "t_s" || i.key == "delay_s")
                    .count();
                issues.insert(
                    at,
                    ConfigIssue::new("uav", "a UAV index below formation.n_uav", u.to_string()),
                );
            }
            let prefix = format!("timeline[{k}]");
            v.extend(issues.into_iter().map(|i| i.under(&prefix)));
        }
        if v.is_empty() { Ok(()) } else { Err(v) }
    }
}

/// The issue for the designed edges of `f` longer than the sensing range `range_m` at the
/// desired shape (at most one issue, naming the first few edges and the count).
fn unsensable_edges(f: &FormationConfig, range_m: f64) -> Option<ConfigIssue> {
    let spec = crate::control::formation::FormationSpec::from_config(f);
    let far: Vec<(usize, usize, f64)> = spec
        .edges()
        .map(|(i, j)| (i, j, spec.desired_range(i, j)))
        // 1 mm of slack \[chosen\]: a 6-gon of 1.5 m sides is 3 m across up to rounding, and
        // an edge *at* the range is marginal, not unsensable by design.
        .filter(|e| e.2 > range_m + 1e-3)
        .collect();
    let longest = far.iter().map(|e| e.2).fold(0.0, f64::max);
    let named: Vec<String> = far
        .iter()
        .take(6)
        .map(|(i, j, d)| format!("{i}–{j} ({d:.2} m)"))
        .collect();
    (!far.is_empty()).then(|| {
        let more = if far.len() > named.len() {
            format!(" and {} more", far.len() - named.len())
        } else {
            String::new()
        };
        ConfigIssue::new(
            "formation.graph",
            format!(
                "designed edges no longer than sensor.max_range_m = {range_m} m at the desired shape"
            ),
            format!(
                "{} edge(s) up to {longest:.2} m: {}{more}",
                far.len(),
                named.join(", ")
            ),
        )
        .with_help(
            "use graph = \"nearest\" (with shape = \"lattice\", \"hexagon\" or \"grid\"), a \
             shorter formation.edge_m, or a longer sensor.max_range_m",
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        assert_eq!(ScenarioConfig::default().validate(), Ok(()));
    }

    #[test]
    fn designed_edges_beyond_the_sensing_range_are_refused_and_named() {
        // A complete graph on a 12-gon of 1.5 m sides: diagonals up to 5.8 m for a 3 m sensor.
        let mut c = ScenarioConfig::default();
        c.formation.n_uav = 12;
        c.formation.graph = GraphKind::Complete;
        let e = c.validate().unwrap_err();
        assert_eq!(e.len(), 1, "{e:?}");
        assert_eq!(e[0].key, "formation.graph");
        assert!(e[0].found.contains("0–6 (5.80 m)"), "{}", e[0].found);
        // The same 12 UAVs on a ring, or the complete graph with a long enough sensor, pass.
        c.formation.graph = GraphKind::Ring;
        assert_eq!(c.validate(), Ok(()));
        c.formation.graph = GraphKind::Complete;
        c.sensor.max_range_m = 6.0;
        assert_eq!(c.validate(), Ok(()));
        // At the thesis's sizes nothing changes: 6 on a complete hexagon of 1.5 m is sensable.
        let mut c = ScenarioConfig::default();
        c.formation.n_uav = 6;
        assert_eq!(c.validate(), Ok(()));
    }

    #[test]
    fn section_issues_are_placed_under_their_section_in_section_order() {
        let mut c = ScenarioConfig::default();
        c.sim.trace_hz = 0.0;
        c.formation.edge_m = 0.0;
        c.sensor.camera.k1 = 5.0;
        c.sensor.ideal.rate_hz = 0.0;
        c.course.body_radius_m = 0.0;
        c.characterization = Some(CharacterizationConfig {
            dwell_s: 0.0,
            ..Default::default()
        });
        c.timeline[0].t_s = -1.0;
        let keys: Vec<String> = c
            .validate()
            .unwrap_err()
            .into_iter()
            .map(|i| i.key)
            .collect();
        assert_eq!(
            keys,
            [
                "sim.trace_hz",
                "formation.edge_m",
                "sensor.camera.k1",
                "sensor.ideal.rate_hz",
                "course.body_radius_m",
                "characterization.dwell_s",
                "formation.n_uav",
                "timeline[0].t_s",
            ]
        );
    }

    #[test]
    fn a_timeline_events_uav_bound_takes_its_fields_place_among_the_events_issues() {
        let mut c = ScenarioConfig::default();
        c.timeline[1] = TimelineEvent {
            uav: Some(c.formation.n_uav),
            v_mps: [11.0, 0.0, 0.0],
            ..TimelineEvent::at(f64::NAN, Command::Vgoto)
        };
        c.timeline[2].uav = Some(99);
        c.timeline[3].v_mps[2] = -10.5;
        let keys: Vec<String> = c
            .validate()
            .unwrap_err()
            .into_iter()
            .map(|i| i.key)
            .collect();
        assert_eq!(
            keys,
            [
                "timeline[1].t_s",
                "timeline[1].uav",
                "timeline[1].v_mps",
                "timeline[2].uav",
                "timeline[3].v_mps",
            ]
        );
    }
}
