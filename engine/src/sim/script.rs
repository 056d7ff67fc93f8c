//! The operator's script (§6.1.1, thesis L8050–8110): the types a scenario's `timeline` is
//! written in — [`Command`], [`Condition`], [`TimelineEvent`], [`default_timeline`] — and their
//! checks. The configuration ([`crate::config`]) reads them and the run-time cursor
//! ([`super::timeline`]) fires them; they sit in a module of their own, below both, so that the
//! configuration does not import the simulation that imports the configuration.

use crate::issue::ConfigIssue;
use serde::{Deserialize, Serialize};

/// A command of the §6.1.1 command set (thesis L8050–8110).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Command {
    /// Load the geometry and reset the motion command: zero velocity, the formation height.
    FormationConfig,
    /// DOWN → HOME: take off to the formation height and hover.
    Takeoff,
    /// HOME/WAITING → OPERATING: the low-level controller takes the formation controller's
    /// outputs (own velocity and height tracking, Eqs 4.12–4.13).
    Operate,
    /// Start the formation control algorithms (the consensus terms of Eqs 4.9–4.11).
    Formation,
    /// Velocity (and optionally height) command in the UAV's flying frame (default: the leader).
    Vgoto,
    /// Formation motion command (u_vfx, u_vfy, u_zf, u_wfz) broadcast to every UAV (§5.2.2):
    /// `v_mps[0..2]` are u_vfx, u_vfy, `z_m` is u_zf, `yaw_rate_dps` is u_wfz.
    Fgoto,
    /// Formation controller off, hover in WAITING.
    Stop,
    /// Land and switch the motors off.
    Land,
    /// Start the steering driver (`steering.driver`).
    Steer,
}

/// A condition a timeline event waits for (the operator's decision, taken from what the
/// experimenter sees — the truth — never fed to the UAVs' controllers).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Condition {
    /// Every UAV OPERATING and the true M1 below `metrics.converged_m1_m` for
    /// `metrics.converged_hold_s`.
    Converged,
    /// Every UAV tracks every one of its designed neighbours (§7.2.1, L9860: the formation
    /// algorithm starts only once every UAV observes all its neighbours). With the camera the
    /// ID of a neighbour takes a few of its pulse periods to decode (up to ≈ 2 s for the 750 ms
    /// period of UAV 3), so a fixed start time can begin with a neighbour still untracked.
    AllTracked,
}

/// One command of the scenario's script. Events fire in file order: each at the first time
/// that is ≥ `t_s`, ≥ the previous event's firing time + `delay_s`, and at which its `when`
/// condition (if any) holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimelineEvent {
    /// Earliest time \[s\].
    #[serde(default)]
    /// Domain: [0, 1e6].
    pub t_s: f64,
    /// Wait after the previous event fired \[s\].
    #[serde(default)]
    /// Domain: [0, 1e6].
    pub delay_s: f64,
    /// Condition to wait for.
    #[serde(default)]
    pub when: Option<Condition>,
    /// What.
    pub command: Command,
    /// Which UAV; none = every UAV (for `vgoto`: the leader).
    #[serde(default)]
    pub uav: Option<usize>,
    /// `vgoto` velocity in the UAV's flying frame, or `fgoto` (u_vfx, u_vfy, ·) [m/s].
    #[serde(default)]
    /// Domain: each in [−10, 10].
    pub v_mps: [f64; 3],
    /// `vgoto` / `fgoto` yaw rate [deg/s].
    #[serde(default)]
    /// Domain: [−3600, 3600].
    pub yaw_rate_dps: f64,
    /// `vgoto` / `fgoto` height \[m\]; none keeps the current one.
    #[serde(default)]
    /// Domain: [0, 1000] when set.
    pub z_m: Option<f64>,
    /// With `when`: the longest the operator waits for the condition once the event's time and
    /// delay have passed \[s\]; the event then fires anyway and a `<command>_timed_out` event is
    /// logged. None waits for ever (the thesis's operator) \[chosen: the gate of a large formation,
    /// whose max edge error (M1) is dominated by the noise of hundreds of edges, may never pass
    /// a bound set for 6 UAVs; an experimenter would start the manoeuvre once the shape has
    /// formed, not wait out the run\].
    #[serde(default)]
    /// Domain: [0, 1e6] when set, only with `when`.
    pub timeout_s: Option<f64>,
}

impl TimelineEvent {
    /// An event at `t_s` with no arguments.
    pub fn at(t_s: f64, command: Command) -> Self {
        Self {
            t_s,
            delay_s: 0.0,
            when: None,
            command,
            uav: None,
            v_mps: [0.0; 3],
            yaw_rate_dps: 0.0,
            z_m: None,
            timeout_s: None,
        }
    }

    /// The event's own checks, keys relative to the event (the scenario root places them under
    /// `timeline[k]`), in the order of its fields. The `uav` bound needs `formation.n_uav` and
    /// is checked by the root.
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut v = Vec::new();
        if !(0.0..=1.0e6).contains(&self.t_s) {
            v.push(ConfigIssue::new(
                "t_s",
                "a time in 0..=1e6 s",
                self.t_s.to_string(),
            ));
        }
        if !(0.0..=1.0e6).contains(&self.delay_s) {
            v.push(ConfigIssue::new(
                "delay_s",
                "a delay in 0..=1e6 s",
                self.delay_s.to_string(),
            ));
        }
        if let Some(to) = self.timeout_s {
            if !(0.0..=1.0e6).contains(&to) {
                v.push(ConfigIssue::new(
                    "timeout_s",
                    "a time in 0..=1e6 s",
                    to.to_string(),
                ));
            } else if self.when.is_none() {
                v.push(ConfigIssue::new(
                    "timeout_s",
                    "a timeout only on an event that waits (`when`)",
                    to.to_string(),
                ));
            }
        }
        if !self.v_mps.iter().all(|x| x.is_finite() && x.abs() <= 10.0) {
            v.push(ConfigIssue::new(
                "v_mps",
                "a velocity with components in −10..=10 m/s",
                format!("{:?}", self.v_mps),
            ));
        }
        if !(self.yaw_rate_dps.abs() <= 3600.0) {
            v.push(ConfigIssue::new(
                "yaw_rate_dps",
                "a yaw rate in −3600..=3600 deg/s",
                self.yaw_rate_dps.to_string(),
            ));
        }
        if let Some(z) = self.z_m
            && !(0.0..=1.0e3).contains(&z)
        {
            v.push(ConfigIssue::new(
                "z_m",
                "a height in 0..=1000 m (or leave it out)",
                z.to_string(),
            ));
        }
        v
    }
}

/// The §6.1.1 start-up: take off at t = 0; at 3 s, as the climb to the 1 m HOME height ends,
/// operate and start the formation algorithms (starting before the hover has drifted keeps
/// random starts inside the 3 m sensing range).
pub fn default_timeline() -> Vec<TimelineEvent> {
    vec![
        TimelineEvent::at(0.0, Command::FormationConfig),
        TimelineEvent::at(0.0, Command::Takeoff),
        TimelineEvent::at(3.0, Command::Operate),
        TimelineEvent::at(3.0, Command::Formation),
    ]
}
