//! Formation steering, thesis §5.2.2 (L7244–L7887) and §7.2.3–7.2.4 (L10059, L10486).
//!
//! - [`virtual_structure`]: the broadcast formation command (u_vfx, u_vfy, u_zf, u_wfz) and its
//!   local interpretation by every UAV from its *measured* neighbours (Eqs 5.25, 5.28, 5.29).
//! - [`external`]: the system outside the formation that sees only the formation centre: KF
//!   5.30–5.31, heading 5.32, Algorithm 2 (L10197); the leader-follower variant that steers the
//!   leader with `vgoto`; the scripted teleoperator; the command link (loss, delay).
//! - [`leader_follower`]: hop groups L(k), hierarchical weights and upstream leaders (§7.2.4,
//!   MODEL §8).
//!
//! The `[steering]` section ([`SteeringConfig`]: mode, driver and each driver's parameters) is
//! defined here, above the three modules it configures.
//!
//! Sign convention for rotation: a positive u_wfz (and a positive yaw rate) turns
//! counter-clockwise seen from above, i.e. right-handed about F_z = W_z = up.

pub mod external;
pub mod leader_follower;
pub mod virtual_structure;

pub use virtual_structure::{CentreEstimate, VsCommand, interpret};

use crate::issue::{Checks, ConfigIssue};
use serde::{Deserialize, Serialize};

/// Steering mode (§5.2.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SteeringMode {
    /// A leader receives `vgoto` commands, the followers keep the geometry.
    LeaderFollower,
    /// A broadcast formation-frame command interpreted by every UAV (Eqs 5.25–5.29).
    VirtualStructure,
}

/// Who sends the steering commands (§5.2.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Driver {
    /// Only the timeline's `vgoto` / `fgoto` commands.
    Timeline,
    /// The external system: Algorithm 2 through `steering.goals` (for leader-follower it steers
    /// the leader, observing its position and heading as a teleoperator would).
    External,
    /// A scripted teleoperator: `steering.teleop` segments (times relative to the `steer`
    /// command), velocities in the commanded frame (the leader's flying frame for
    /// leader-follower, the formation frame for the virtual structure).
    Teleop,
    /// The leader (or the formation) to `random_points.n` random points at `speed_mps`, drawn
    /// from the world stream (§7.2.1/7.2.2).
    RandomPoints,
    /// The §7.2.4 Scenario 2 teleoperator, closed loop on the course (L10424–10426,
    /// L10448–10457): `steering.teleop_course` (`external::course_teleop`).
    TeleopCourse,
}

/// "Random points" driver parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RandomPointsConfig {
    /// Number of points.
    /// Domain: 0..=10000.
    pub n: usize,
    /// Points uniform in [−h, h]² around the start \[m\].
    /// Domain: (0, 1e4].
    pub half_extent_m: f64,
    /// Speed [m/s] (0.5 in §7.2.1/7.2.2, L9810).
    /// Domain: (0, 100].
    pub speed_mps: f64,
    /// Hover after each point \[s\] (for the formation to re-converge).
    /// Domain: [0, 3600].
    pub pause_s: f64,
    /// Leader-follower: fly the leader to each point in closed loop, watching it (default), or
    /// send timed constant-velocity segments sized for a free leader (`false`; the formation
    /// then covers ≈ 1/N of each leg, see `PointsTeleop`). The virtual structure always uses the
    /// timed segments.
    pub closed_loop: bool,
    /// Closed loop: a point is reached within this distance of the leader \[m\] [chosen: 0.1 m].
    /// Domain: (0, 1000].
    pub tol_m: f64,
}

impl Default for RandomPointsConfig {
    fn default() -> Self {
        Self {
            n: 4,
            half_extent_m: 2.0,
            speed_mps: 0.5,
            pause_s: 8.0,
            closed_loop: true,
            tol_m: 0.1,
        }
    }
}

/// Steering configuration (§5.2.2, MODEL §8).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SteeringConfig {
    /// Steering mode.
    pub mode: SteeringMode,
    /// Hierarchical leader-follower of §7.2.4 (hop groups from the front = `formation.leader`).
    pub hierarchy: bool,
    /// Who sends the commands; it starts at the timeline's `steer` command.
    pub driver: Driver,
    /// Goals of the external system (Algorithm 2).
    pub goals: Vec<external::Goal>,
    /// External system parameters (KF 5.30–5.31, heading 5.32, Algorithm 2).
    pub external: external::ExternalConfig,
    /// Teleoperator script.
    pub teleop: Vec<external::teleop::TeleopSegment>,
    /// Teleoperator script for leader-follower, when it must differ (§7.2.4: the LF leader could
    /// only move away from the formation and not rotate it, §7.2.4, L10506). Empty: `teleop` is
    /// used.
    pub teleop_leader: Vec<external::teleop::TeleopSegment>,
    /// Fly `teleop` (the full script) in leader-follower too, ignoring `teleop_leader`: the
    /// stricter comparison.
    pub leader_full_script: bool,
    /// Random-points driver.
    pub random_points: RandomPointsConfig,
    /// The Scenario 2 course teleoperator (`driver = "teleop_course"`).
    pub teleop_course: external::course_teleop::TeleopCourseConfig,
    /// Command link (perfect by default, as in the thesis).
    pub link: external::link::Link,
    /// Virtual structure: each UAV's estimate of the formation centre (`printed` as Eqs
    /// 5.27/5.29, or `exact`: measured neighbour + its known offset).
    /// Domain: `"printed"`, `"exact"` or `"auto"` (`printed` up to six UAVs, `exact` beyond; resolved at load).
    pub centre_estimate: CentreEstimate,
    /// Virtual structure: compare each relative velocity v_ij of the k_v consensus (Eqs
    /// 4.9–4.10) with the commanded rigid motion ω_f × x_ij (ω_f = u_wfz, x_ij measured) instead
    /// of with zero. Beyond the printed laws (the thesis's consensus has no such term): without
    /// it the consensus damps every commanded rotation and the structure turns at a fraction of
    /// u_wfz. On by default; the §7.2.4 reproduction scenarios set it off (docs/DEPARTURES.md).
    pub rotation_compensation: bool,
    /// Virtual structure: normalise the Eq 5.28 axis estimate Î_Fx (a mean of unit bearings)
    /// to a unit vector. Beyond the printed law (Eq 5.28 is the raw mean, shorter than 1 under
    /// distortion, which shrinks the commanded speed). On by default; the §7.2.4 reproduction
    /// scenarios set it off (docs/DEPARTURES.md).
    pub normalise_axis: bool,
    /// Teleoperator scripts (`teleop`, `teleop_leader`): the fastest the formation's edge may
    /// move under a scripted rotation \[m/s\]. Each segment's rate is capped at this speed over
    /// the formation's extent (the desired shape's largest distance from its centre, or from
    /// the leader in leader-follower), so a script written for 6 UAVs scales to 100. None (the
    /// default): the script as written.
    /// Domain: (0, 100] when set.
    pub max_edge_speed_mps: Option<f64>,
}

impl Default for SteeringConfig {
    fn default() -> Self {
        Self {
            mode: SteeringMode::LeaderFollower,
            hierarchy: false,
            driver: Driver::Timeline,
            goals: Vec::new(),
            external: Default::default(),
            teleop: Vec::new(),
            teleop_leader: Vec::new(),
            leader_full_script: false,
            random_points: RandomPointsConfig::default(),
            teleop_course: Default::default(),
            link: Default::default(),
            centre_estimate: Default::default(),
            rotation_compensation: true,
            normalise_axis: true,
            max_edge_speed_mps: None,
        }
    }
}

impl SteeringConfig {
    /// Semantic checks of the section, keys relative to it (the root places them under
    /// `steering`).
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut c = Checks::new();
        for (k, g) in self.goals.iter().enumerate() {
            c.extend_under(&format!("goals[{k}]"), g.issues());
        }
        c.extend_under("external", self.external.issues());
        for (name, script) in [
            ("teleop", &self.teleop),
            ("teleop_leader", &self.teleop_leader),
        ] {
            for (k, seg) in script.iter().enumerate() {
                c.extend_under(&format!("{name}[{k}]"), seg.issues());
            }
        }
        let rp = &self.random_points;
        c.int_within(
            "random_points.n",
            rp.n as u64,
            0,
            10_000,
            "a number of points",
        );
        c.positive(
            "random_points.half_extent_m",
            rp.half_extent_m,
            1.0e4,
            "a distance in m",
        );
        c.positive(
            "random_points.speed_mps",
            rp.speed_mps,
            100.0,
            "a speed in m/s",
        );
        c.within(
            "random_points.pause_s",
            rp.pause_s,
            0.0,
            3600.0,
            "a time in s",
        );
        c.positive("random_points.tol_m", rp.tol_m, 1.0e3, "a distance in m");
        c.extend_under("teleop_course", self.teleop_course.issues());
        c.extend_under("link", self.link.issues());
        let mut out = c.finish();
        if self.driver == Driver::TeleopCourse
            && self.teleop_course.path == external::course_teleop::CoursePath::Goals
            && self.goals.is_empty()
        {
            out.push(
                ConfigIssue::new(
                    "goals",
                    "at least one [[steering.goals]] for teleop_course.path = \"goals\"",
                    "none",
                )
                .with_help("or set steering.teleop_course.path = \"course\""),
            );
        }
        out
    }
}
