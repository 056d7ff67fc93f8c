//! The system external to the formation, thesis §5.2.2.2 (L7621–L7870) and Algorithm 2 of
//! §7.2.3 (L10197); the teleoperator of §7.2.1/§7.2.4 and the command link.
//!
//! **What it sees.** Only a measurement of the formation centre `x_oF` (the thesis measured the
//! exact mean of the UAV positions, §7.2.3, L10136, so noise defaults to 0) — never an individual
//! UAV pose. The leader-follower variant also watches the leader's position and heading, as a
//! teleoperator would (MODEL §8).
//!
//! **Where each part lives.** The estimate of the formation (Eqs 5.30–5.32) in `estimator.rs`;
//! Algorithm 2, one core for both variants, in `algorithm2.rs`; the scripted and closed-loop
//! teleoperators in `teleop.rs`, the Scenario 2 course teleoperator in `course_teleop.rs`; the command link in `link.rs`. This file holds the goals, the
//! parameters and [`ExternalSystem`], which runs the estimator and Algorithm 2 over the goal
//! list.
//!
//! Randomness only from rngs passed in.

pub mod algorithm2;
pub mod course_teleop;
pub mod estimator;
pub mod link;
pub mod teleop;

use crate::control::steering::virtual_structure::VsCommand;
use crate::math::{rot2, wrap_pi};
use algorithm2::{Steer, SteerMode, Steered};
use estimator::{FormationPoseEstimator, watched_heading};
use nalgebra::{Vector2, Vector3};

/// A goal pose of the formation frame: centre (x, y) in W and heading ψ_f,d.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Goal {
    /// Centre x \[m\].
    /// Domain: [−1e6, 1e6].
    pub x: f64,
    /// Centre y \[m\].
    /// Domain: [−1e6, 1e6].
    pub y: f64,
    /// Formation heading ψ_f,d \[deg\].
    /// Domain: [−1e4, 1e4].
    pub heading_deg: f64,
}

impl Default for Goal {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            heading_deg: 0.0,
        }
    }
}

impl Goal {
    /// Semantic checks of one goal, keys relative to it (`steering.goals[k]`).
    pub fn issues(&self) -> Vec<crate::issue::ConfigIssue> {
        let mut c = crate::issue::Checks::new();
        c.within("x", self.x, -1.0e6, 1.0e6, "a position in m");
        c.within("y", self.y, -1.0e6, 1.0e6, "a position in m");
        c.within(
            "heading_deg",
            self.heading_deg,
            -1.0e4,
            1.0e4,
            "a heading in degrees",
        );
        c.finish()
    }

    /// Goal from metres and radians.
    pub fn new(x: f64, y: f64, heading_rad: f64) -> Self {
        Self {
            x,
            y,
            heading_deg: heading_rad.to_degrees(),
        }
    }

    /// Heading \[rad\].
    pub fn heading(&self) -> f64 {
        self.heading_deg.to_radians()
    }

    /// Centre \[m\].
    pub fn pos(&self) -> Vector2<f64> {
        Vector2::new(self.x, self.y)
    }
}

/// Parameters of the external system (none given by the thesis except the saturations).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExternalConfig {
    /// th1 of Algorithm 2 \[deg\]: rotate in place above it [chosen: 10°, twice the goal heading
    /// tolerance, so a translation never starts far off the goal heading].
    /// Domain: (0, 180].
    pub th1_deg: f64,
    /// Hysteresis: once rotating, rotate until below this \[deg\] [chosen: 2°].
    /// Domain: [0, `th1_deg`].
    pub th0_deg: f64,
    /// k_w of Algorithm 2 [1/s] [chosen: 0.5, the saturation 0.3 rad/s then holds above 34°].
    /// Domain: a gain in [0, 1e6].
    pub k_w: f64,
    /// k_v of Algorithm 2 [1/s] [chosen: 0.5: with the formation's own velocity lag
    /// (k_v1 = 0.6 1/s → τ ≈ 1.7 s) the cascade is a damped second order, ζ ≈ 0.55].
    /// Domain: a gain in [0, 1e6].
    pub k_v: f64,
    /// Horizontal speed saturation [m/s] (1.0 in §7.2.3 and §7.2.4) \[thesis\].
    /// Domain: (0, 100].
    pub v_max_mps: f64,
    /// Angular speed saturation [rad/s] (0.3 in §7.2.3, 0.6 in §7.2.4) \[thesis\].
    /// Domain: (0, 100].
    pub w_max_radps: f64,
    /// Formation height u_zf \[m\] (1 m, §7.2.3, L10183).
    /// Domain: (0, 1000].
    pub height_m: f64,
    /// σ of the centre measurement the scenario generates \[m\] (0: the exact mean, §7.2.3,
    /// L10136).
    /// Domain: [0, 100].
    pub meas_sigma_m: f64,
    /// σ assumed by the KF for the centre measurement \[m\] [chosen: 0.02 m, small but not zero
    /// so the filter also weighs the motion model when the measurement is exact].
    /// Domain: (0, 100].
    pub kf_sigma_m: f64,
    /// White-acceleration spectral density of the KF motion model 5.30 [m²/s³] [chosen: 0.5,
    /// the formation's accelerations between commands are ≈ 0.5 m/s²].
    /// Domain: (0, 1e4].
    pub kf_q_accel: f64,
    /// Time constant of the 5.32 heading low-pass \[s\] [chosen: 1 s: averages the velocity
    /// noise over ~40 samples yet follows the formation within the th1 margin].
    /// Domain: (0, 3600].
    pub heading_tau_s: f64,
    /// Minimum |v̂_Fh| and |u_vfh| for a 5.32 heading measurement [m/s] [chosen: 0.15].
    /// Domain: [0, 100].
    pub heading_min_speed_mps: f64,
    /// Scale of the issued u_wfz used to predict ψ̂_f while rotating [chosen: 1; N/(N−1) would
    /// match the printed centre estimate of a complete graph].
    /// Domain: [0, 100].
    pub rot_rate_scale: f64,
    /// Optional time constant of the formation's response to u_wfz used to predict ψ̂_f while
    /// rotating \[s\] [chosen: 0 = none]. The UAVs track their share of a rotation through the
    /// first-order velocity loop of Eq 4.13 (τ = 1/k_v1), so a larger τ here matches a slower
    /// formation; nothing can correct ψ̂_f while rotating in place.
    /// Domain: [0, 3600].
    pub rot_lag_s: f64,
    /// Initial heading estimate \[deg\] (the formation is still at the start).
    /// Domain: [−1e4, 1e4].
    pub initial_heading_deg: f64,
    /// Goal position tolerance \[m\] [chosen: 0.1 m].
    /// Domain: (0, 1000].
    pub goal_tol_m: f64,
    /// Goal heading tolerance \[deg\] [chosen: 5°].
    /// Domain: (0, 180].
    pub goal_tol_deg: f64,
    /// Leader-follower variant: also rotate the leader in place towards the goal heading. Off by
    /// default: the thesis's LF leader could not rotate the formation (§7.2.4, L10506), so LF goals
    /// are positions only.
    pub leader_goal_heading: bool,
    /// Leader-follower variant: the teleoperator waits for the formation \[m\] (0 = never). When
    /// the leader is further than this from its slot relative to the observed formation centre
    /// (|x_leader − x̂_F − R(ψ̂_f) x_f,leader|), it is flown back towards that slot instead of
    /// on to the goal — what the §7.3.1 operators did ("the leader stopping to let the
    /// follower catch up") and what anyone watching a formation fall apart would do. It uses
    /// only what the external system sees (the centre and the leader's pose).
    /// Domain: [0, 1e4].
    pub leader_wait_m: f64,
}

impl ExternalConfig {
    /// Semantic checks of the section, keys relative to it (`steering.external`): each key's
    /// domain (its doc comment) and Algorithm 2's hysteresis th0 ≤ th1.
    pub fn issues(&self) -> Vec<crate::issue::ConfigIssue> {
        let mut c = crate::issue::Checks::new();
        c.positive("th1_deg", self.th1_deg, 180.0, "an angle in degrees");
        c.within("th0_deg", self.th0_deg, 0.0, 180.0, "an angle in degrees");
        c.gain("k_w", self.k_w);
        c.gain("k_v", self.k_v);
        c.positive("v_max_mps", self.v_max_mps, 100.0, "a speed in m/s");
        c.positive("w_max_radps", self.w_max_radps, 100.0, "a rate in rad/s");
        c.positive("height_m", self.height_m, 1.0e3, "a height in m");
        c.within("meas_sigma_m", self.meas_sigma_m, 0.0, 100.0, "a σ in m");
        c.positive("kf_sigma_m", self.kf_sigma_m, 100.0, "a σ in m");
        c.positive("kf_q_accel", self.kf_q_accel, 1.0e4, "a spectral density");
        c.positive(
            "heading_tau_s",
            self.heading_tau_s,
            3600.0,
            "a time constant in s",
        );
        c.within(
            "heading_min_speed_mps",
            self.heading_min_speed_mps,
            0.0,
            100.0,
            "a speed in m/s",
        );
        c.within("rot_rate_scale", self.rot_rate_scale, 0.0, 100.0, "a scale");
        c.within(
            "rot_lag_s",
            self.rot_lag_s,
            0.0,
            3600.0,
            "a time constant in s",
        );
        c.within(
            "initial_heading_deg",
            self.initial_heading_deg,
            -1.0e4,
            1.0e4,
            "a heading in degrees",
        );
        c.positive("goal_tol_m", self.goal_tol_m, 1.0e3, "a distance in m");
        c.positive(
            "goal_tol_deg",
            self.goal_tol_deg,
            180.0,
            "an angle in degrees",
        );
        c.within(
            "leader_wait_m",
            self.leader_wait_m,
            0.0,
            1.0e4,
            "a distance in m",
        );
        let mut out = c.finish();
        if out.is_empty() && self.th0_deg > self.th1_deg {
            out.push(crate::issue::ConfigIssue::new(
                "th0_deg",
                format!("an angle ≤ steering.external.th1_deg = {}", self.th1_deg),
                self.th0_deg.to_string(),
            ));
        }
        out
    }
}

impl Default for ExternalConfig {
    fn default() -> Self {
        Self {
            th1_deg: 10.0,
            th0_deg: 2.0,
            k_w: 0.5,
            k_v: 0.5,
            v_max_mps: 1.0,
            w_max_radps: 0.3,
            height_m: 1.0,
            meas_sigma_m: 0.0,
            kf_sigma_m: 0.02,
            kf_q_accel: 0.5,
            heading_tau_s: 1.0,
            heading_min_speed_mps: 0.15,
            rot_rate_scale: 1.0,
            rot_lag_s: 0.0,
            initial_heading_deg: 0.0,
            goal_tol_m: 0.1,
            goal_tol_deg: 5.0,
            leader_goal_heading: false,
            leader_wait_m: 0.0,
        }
    }
}

impl ExternalConfig {
    /// The §7.2.4 saturations (1.0 m/s, 0.6 rad/s).
    pub fn s724() -> Self {
        Self {
            w_max_radps: 0.6,
            ..Self::default()
        }
    }
}

/// The external system: pose estimator + Algorithm 2 over a goal list.
#[derive(Clone, Debug, PartialEq)]
pub struct ExternalSystem {
    p: ExternalConfig,
    goals: Vec<Goal>,
    reached: usize,
    est: FormationPoseEstimator,
    last: VsCommand,
    mode: SteerMode,
    leader_pos_f: Vector2<f64>,
    leader_yaw_f: f64,
    /// Predicted angular rate of the formation: the issued u_wfz through the `rot_lag_s` lag.
    w_hat: f64,
}

impl ExternalSystem {
    /// An external system steering through `goals` (in order).
    pub fn new(p: &ExternalConfig, goals: Vec<Goal>) -> Self {
        Self {
            est: FormationPoseEstimator::new(p),
            last: VsCommand::hold(p.height_m),
            p: p.clone(),
            goals,
            reached: 0,
            mode: SteerMode::Waiting,
            leader_pos_f: Vector2::zeros(),
            leader_yaw_f: 0.0,
            w_hat: 0.0,
        }
    }

    /// Leader-follower variant: as [`new`](Self::new), with the leader's desired position and
    /// heading in F (`spec.pos_f[leader]`, `spec.yaw_f[leader]`) so that a centre goal can be
    /// turned into a leader goal.
    pub fn new_leader(
        p: &ExternalConfig,
        goals: Vec<Goal>,
        leader_pos_f: Vector2<f64>,
        leader_yaw_f: f64,
    ) -> Self {
        Self {
            leader_pos_f,
            leader_yaw_f,
            ..Self::new(p, goals)
        }
    }

    /// The current goal (the last one once all are reached), if any.
    fn goal(&self) -> Option<Goal> {
        self.goals
            .get(self.reached.min(self.goals.len().saturating_sub(1)))
            .copied()
    }

    /// One step of Algorithm 2 at time `t_s` (for the record; the law is time-invariant) with
    /// an optional centre measurement; returns the command to broadcast.
    pub fn step(&mut self, _t_s: f64, centre_meas_w: Option<Vector3<f64>>, dt: f64) -> VsCommand {
        let scale = self.p.rot_rate_scale;
        let a = if self.p.rot_lag_s > 0.0 {
            (dt / self.p.rot_lag_s).min(1.0)
        } else {
            1.0
        };
        self.w_hat += a * (scale * self.last.u_wfz - self.w_hat);
        self.est.predict(dt, self.w_hat);
        if let Some(m) = centre_meas_w {
            self.est.update(&m);
        }
        self.est.update_heading(&self.last.u_vfh(), dt);
        let hold = VsCommand::hold(self.p.height_m);
        let Some(goal) = self.goal().filter(|_| self.est.initialised()) else {
            self.mode = SteerMode::Waiting;
            self.last = hold;
            return hold;
        };
        let psi = self.est.heading();
        let steered = Steered {
            err_w: goal.pos() - self.est.pos_w().xy(),
            angle: wrap_pi(psi - goal.heading()),
            rotates: true,
            frame_yaw: psi,
        };
        let cmd = match self.algorithm2(steered, |err_w| (err_w, 1.0)) {
            Steer::Rotate(u_wfz) => VsCommand { u_wfz, ..hold },
            Steer::Translate(u) => VsCommand {
                u_vfx: u.x,
                u_vfy: u.y,
                ..hold
            },
        };
        self.last = cmd;
        cmd
    }

    /// Leader-follower variant (MODEL §8): the same estimator and switching law on the leader,
    /// observed directly (position and heading), commanded with `vgoto` in its flying frame.
    /// The centre goal becomes the leader goal `x_F,d + R(ψ) x_f,leader` with ψ the goal heading
    /// (if `leader_goal_heading`) or the current formation heading `ψ_leader − ψ_f,leader,d`.
    /// Returns `(v_l, yaw_rate)`: horizontal velocity in the leader's flying frame (z = 0: the
    /// height stays at the formation height) and a yaw rate (0 unless `leader_goal_heading`).
    pub fn step_leader(
        &mut self,
        _t_s: f64,
        leader_pos_w: Vector3<f64>,
        leader_yaw: f64,
        centre_w: Option<Vector3<f64>>,
        dt: f64,
    ) -> (Vector3<f64>, f64) {
        self.est.predict(dt, 0.0);
        self.est.update(&leader_pos_w);
        // The formation heading as the watcher sees it: the direction from the observed centre to
        // the leader against the leader's desired offset in F. The leader's own yaw is not the
        // formation's: with aperture control (Eq 5.20) the front UAV turns its sensor towards its
        // neighbours, i.e. backwards, and reading its yaw as ψ_f put the whole formation 2|x_f,l|
        // off the course. The yaw is the fallback when the offset or the separation is too short
        // to give a direction (a leader at the centre).
        let psi_f = watched_heading(
            centre_w.map(|c| c.xy()),
            leader_pos_w.xy(),
            self.leader_pos_f,
            wrap_pi(leader_yaw - self.leader_yaw_f),
        );
        self.est.set_heading(psi_f);
        let Some(goal) = self.goal() else {
            self.mode = SteerMode::Waiting;
            return (Vector3::zeros(), 0.0);
        };
        let with_heading = self.p.leader_goal_heading;
        let angle = if with_heading {
            wrap_pi(psi_f - goal.heading())
        } else {
            0.0
        };
        let psi_target = if with_heading { goal.heading() } else { psi_f };
        let target = goal.pos() + rot2(psi_target, &self.leader_pos_f);
        let steered = Steered {
            err_w: target - self.est.pos_w().xy(),
            angle,
            rotates: with_heading,
            frame_yaw: leader_yaw,
        };
        // The waiting teleoperator (`leader_wait_m` = W): with the leader a distance `lag`
        // ahead of its slot relative to the observed centre, the goal command is scaled by
        // 1 − lag/W (the operator slows down as the formation falls behind), and beyond W the
        // leader is flown back towards its slot.
        let (wait, leader_pos_f) = (self.p.leader_wait_m, self.leader_pos_f);
        let retarget = |err_w: Vector2<f64>| match centre_w {
            Some(c) if wait > 0.0 => {
                let slot = c.xy() + rot2(psi_f, &leader_pos_f);
                let lag = slot - leader_pos_w.xy();
                if lag.norm() > wait {
                    (lag, 1.0)
                } else {
                    (err_w, 1.0 - lag.norm() / wait)
                }
            }
            _ => (err_w, 1.0),
        };
        match self.algorithm2(steered, retarget) {
            Steer::Rotate(w) => (Vector3::zeros(), w),
            Steer::Translate(u) => (Vector3::new(u.x, u.y, 0.0), 0.0),
        }
    }

    /// `(x̂_F, v̂_F, ψ̂_f)`: estimated centre and velocity in W and heading (for LF: the leader's).
    pub fn estimate(&self) -> (Vector3<f64>, Vector3<f64>, f64) {
        (self.est.pos_w(), self.est.vel_w(), self.est.heading())
    }

    /// Index of the current goal = number of goals reached (== `goals.len()` when finished).
    pub fn goal_index(&self) -> usize {
        self.reached
    }

    /// Whether every goal has been reached.
    pub fn finished(&self) -> bool {
        self.reached >= self.goals.len()
    }

    /// Mode at the last step.
    pub fn mode(&self) -> SteerMode {
        self.mode
    }

    /// The last command issued.
    pub fn last_command(&self) -> VsCommand {
        self.last
    }

    /// The goals.
    pub fn goals(&self) -> &[Goal] {
        &self.goals
    }
}
#[cfg(test)]
mod tests {
    use super::estimator::noisy_centre;
    use super::link::{CommandLink, Link};
    use super::*;
    use crate::rng::{ChaCha8Rng, world_stream};
    use rand::SeedableRng;
    use std::f64::consts::PI;

    /// The §7.2.3 goal sequence g0…g4 [chosen; Fig 7.17 gives no numbers]: a tour of a 4 m × 3 m
    /// area with heading changes of up to 180°, back to the start.
    fn goals() -> Vec<Goal> {
        use std::f64::consts::FRAC_PI_2;
        vec![
            Goal::new(2.0, 0.0, 0.0),
            Goal::new(2.0, 2.0, FRAC_PI_2),
            Goal::new(-1.0, 2.0, PI),
            Goal::new(-1.0, -1.0, -FRAC_PI_2),
            Goal::new(0.0, 0.0, 0.0),
        ]
    }

    /// Point-mass formation: the centre executes the broadcast command in its true frame
    /// (`v → R(ψ_f) u_vfh` with a first-order lag `tau_v`, `ψ̇_f = rot_scale · u_wfz`), the
    /// external system sees the centre (optionally noisy, optionally through a link). Returns
    /// (goals reached, time, final position error, final heading error, max distance from the
    /// origin).
    fn run_point_mass(
        p: &ExternalConfig,
        link: &Link,
        psi0: f64,
        rot_scale: f64,
        t_max: f64,
        seed: u64,
    ) -> (usize, f64, f64, f64, f64) {
        let mut ext = ExternalSystem::new(p, goals());
        let mut tx = CommandLink::new(link);
        let mut rng = world_stream(seed);
        let mut mrng = ChaCha8Rng::seed_from_u64(seed ^ 0xabc);
        let dt = 0.025;
        let (mut c, mut v, mut psi) = (Vector2::zeros(), Vector2::zeros(), psi0);
        let mut t = 0.0;
        let mut far = 0.0f64;
        while t < t_max && !ext.finished() {
            let meas = noisy_centre(p, &Vector3::new(c.x, c.y, 1.0), &mut mrng);
            let cmd = ext.step(t, Some(meas), dt);
            tx.send(t, cmd, &mut rng);
            let rx = tx.receive(t).unwrap_or(VsCommand::hold(p.height_m));
            v += (rot2(psi, &rx.u_vfh()) - v) * (dt / 0.5);
            c += v * dt;
            psi = wrap_pi(psi + rot_scale * rx.u_wfz * dt);
            t += dt;
            far = far.max(c.norm());
        }
        let g = goals()[ext.goal_index().min(4)];
        (
            ext.goal_index(),
            t,
            (g.pos() - c).norm(),
            wrap_pi(psi - g.heading()).abs(),
            far,
        )
    }

    #[test]
    fn algorithm2_visits_g0_to_g4() {
        let p = ExternalConfig::default();
        for (psi0, scale, sigma) in [(0.0, 1.0, 0.0), (0.3, 4.0 / 3.0, 0.0), (-0.2, 1.0, 0.03)] {
            let p = ExternalConfig {
                meas_sigma_m: sigma,
                kf_sigma_m: sigma.max(0.02),
                ..p.clone()
            };
            let (n, t, e_pos, e_psi, _) =
                run_point_mass(&p, &Link::default(), psi0, scale, 400.0, 1);
            eprintln!(
                "Algorithm 2, ψ0 = {psi0}, rotation ×{scale:.2}, σ = {sigma}: {n} goals in {t:.1} s, \
                 final |Δx| = {e_pos:.3} m, |Δψ| = {:.2}°",
                e_psi.to_degrees()
            );
            assert_eq!(n, 5, "all goals reached");
            assert!(e_pos < 0.15, "{e_pos}");
            assert!(e_psi < 8f64.to_radians(), "{}", e_psi.to_degrees());
        }
    }

    #[test]
    fn sign_rotation_command_turns_towards_the_goal_heading() {
        // Formation at rest at the goal position, heading 0; goal heading +60°: the command must
        // be a counter-clockwise (positive) u_wfz, and −60° a negative one.
        let p = ExternalConfig::default();
        for (goal_psi, sign) in [(60f64.to_radians(), 1.0), (-60f64.to_radians(), -1.0)] {
            let mut ext = ExternalSystem::new(&p, vec![Goal::new(0.0, 0.0, goal_psi)]);
            let cmd = ext.step(0.0, Some(Vector3::new(0.0, 0.0, 1.0)), 0.025);
            assert_eq!(ext.mode(), SteerMode::Rotate);
            assert!(cmd.u_wfz * sign > 0.0 && (cmd.u_wfz.abs() - 0.3).abs() < 1e-12);
            assert_eq!(cmd.u_vfh(), Vector2::zeros());
        }
        // Translation: a goal ahead-left in W with the formation turned +90° is commanded along
        // the formation's −y… i.e. the world error rotated into F.
        let p = ExternalConfig {
            initial_heading_deg: 90.0,
            ..Default::default()
        };
        let mut ext = ExternalSystem::new(&p, vec![Goal::new(1.0, 0.0, 90f64.to_radians())]);
        let cmd = ext.step(0.0, Some(Vector3::new(0.0, 0.0, 1.0)), 0.025);
        assert_eq!(ext.mode(), SteerMode::Translate);
        assert!(
            cmd.u_vfx.abs() < 1e-12 && (cmd.u_vfy + 0.5).abs() < 1e-12,
            "{cmd:?}"
        );
    }

    #[test]
    fn end_to_end_with_interpreted_uav_velocities() {
        // Four UAVs of a complete square move kinematically with their own interpretation of the
        // broadcast command (exact neighbour measurements); the external system sees only their
        // mean. Printed (rotation ×4/3) and Exact centres both reach g0…g4: the rotation sign of
        // `virtual_structure` and Algorithm 2 agree.
        use crate::control::formation::FormationConfig;
        use crate::control::formation::{FormationSpec, NeighbourEstimate};
        use crate::control::steering::virtual_structure::{CentreEstimate, interpret};
        use crate::math::world_to_flying;
        let s = FormationSpec::from_config(&FormationConfig::default());
        for (ce, scale) in [
            (CentreEstimate::Printed, 1.0),
            (CentreEstimate::Printed, 4.0 / 3.0),
            (CentreEstimate::Exact, 1.0),
        ] {
            let p = ExternalConfig {
                rot_rate_scale: scale,
                ..Default::default()
            };
            let mut ext = ExternalSystem::new(&p, goals());
            let psi_f0 = 0.15f64;
            let mut x: Vec<Vector2<f64>> = s.pos_f.iter().map(|q| rot2(psi_f0, q)).collect();
            let psi: Vec<f64> = (0..4).map(|i| 0.4 * i as f64).collect();
            let (dt, mut t) = (0.025, 0.0);
            let mut worst_heading_err = 0.0f64;
            while t < 400.0 && !ext.finished() {
                let c = x.iter().fold(Vector2::zeros(), |a, q| a + q) / 4.0;
                let cmd = ext.step(t, Some(Vector3::new(c.x, c.y, 1.0)), dt);
                let v: Vec<Vector2<f64>> = (0..4)
                    .map(|i| {
                        let nbrs: Vec<NeighbourEstimate> = s.neighbours[i]
                            .iter()
                            .map(|&j| {
                                let d = x[j] - x[i];
                                NeighbourEstimate {
                                    id: j,
                                    rel_pos_l: world_to_flying(
                                        psi[i],
                                        &Vector3::new(d.x, d.y, 0.0),
                                    ),
                                    rel_vel_l: Vector3::zeros(),
                                    rel_yaw: 0.0,
                                    weight: 1.0 / 3.0,
                                }
                            })
                            .collect();
                        rot2(psi[i], &interpret(&s, i, &nbrs, &cmd, ce).0)
                    })
                    .collect();
                for (q, vi) in x.iter_mut().zip(&v) {
                    *q += vi * dt;
                }
                t += dt;
                let d0 = x[0] - c;
                let truth = d0.y.atan2(d0.x) - s.pos_f[0].y.atan2(s.pos_f[0].x);
                if t > 10.0 {
                    worst_heading_err =
                        worst_heading_err.max(wrap_pi(ext.estimate().2 - truth).abs());
                }
            }
            eprintln!(
                "{ce:?}, predicted rotation ×{scale:.2}: {} goals in {t:.1} s, worst ψ̂_f error \
                 after 10 s {:.1}°",
                ext.goal_index(),
                worst_heading_err.to_degrees()
            );
            assert!(ext.finished(), "{ce:?}");
            // Rotating ×4/3 faster than predicted leaves a heading error the next translation
            // corrects; predicted right, the estimate stays within a few degrees.
            if ce == CentreEstimate::Exact || scale > 1.0 {
                assert!(worst_heading_err < 5f64.to_radians());
            } else {
                assert!(worst_heading_err < 35f64.to_radians());
            }
        }
    }

    #[test]
    fn lossy_link_reaches_goals_or_stops_never_diverges() {
        let p = ExternalConfig::default();
        let (n0, t0, ..) = run_point_mass(&p, &Link::default(), 0.0, 1.0, 400.0, 5);
        let lossy = Link {
            loss: 0.3,
            delay_s: 0.1,
            ..Default::default()
        };
        for seed in 0..4 {
            let (n, t, e, _, far) = run_point_mass(&p, &lossy, 0.0, 1.0, 400.0, seed);
            eprintln!(
                "loss 0.3, delay 0.1 s, seed {seed}: {n} goals in {t:.1} s (perfect {t0:.1}), err {e:.3}, max |c| {far:.2}"
            );
            assert_eq!(n, 5);
            assert!(far < 4.0, "bounded: {far}");
            assert!(t < 2.0 * t0);
        }
        assert_eq!(n0, 5);
        // A dead link: nothing arrives, the formation never moves.
        let dead = Link {
            loss: 1.0,
            ..Default::default()
        };
        let (n, _, _, _, far) = run_point_mass(&p, &dead, 0.0, 1.0, 60.0, 1);
        assert_eq!(n, 0);
        assert!(far < 1e-12);
        // Heavy loss: progress or stop, never beyond the tour's extent.
        let heavy = Link {
            loss: 0.95,
            delay_s: 0.5,
            ..Default::default()
        };
        let (_, _, _, _, far) = run_point_mass(&p, &heavy, 0.0, 1.0, 200.0, 2);
        assert!(far < 4.0, "{far}");
    }

    #[test]
    fn leader_variant_reads_the_formation_heading_from_the_centre_not_the_leaders_yaw() {
        // A leader facing backwards (yaw π, as aperture control turns the front UAV towards its
        // neighbours) at offset (1, 0) in F from a centre at the origin: the formation heading
        // is 0, so the leader goal for the centre goal (5, 0) is (6, 0) and the command points
        // +x in W, i.e. −x in the backwards-facing leader's flying frame.
        let p = ExternalConfig::default();
        let goals = vec![Goal {
            x: 5.0,
            y: 0.0,
            heading_deg: 0.0,
        }];
        let mut ext = ExternalSystem::new_leader(&p, goals.clone(), Vector2::new(1.0, 0.0), 0.0);
        let (v, _) = ext.step_leader(
            0.0,
            Vector3::new(1.0, 0.0, 1.0),
            PI,
            Some(Vector3::new(0.0, 0.0, 1.0)),
            0.025,
        );
        assert!(v.x < -0.1 && v.y.abs() < 1e-6, "{v:?}");
        assert!(ext.estimate().2.abs() < 1e-9);
        // Without the centre the yaw is all it has: ψ̂_f = π and the goal lies behind the leader.
        let mut blind = ExternalSystem::new_leader(&p, goals, Vector2::new(1.0, 0.0), 0.0);
        let _ = blind.step_leader(0.0, Vector3::new(1.0, 0.0, 1.0), PI, None, 0.025);
        assert!((blind.estimate().2.abs() - PI).abs() < 1e-9);
    }

    #[test]
    fn waiting_teleoperator_slows_then_returns_the_leader_to_its_slot() {
        let p = ExternalConfig {
            leader_wait_m: 1.0,
            ..Default::default()
        };
        let goals = vec![Goal {
            x: 20.0,
            y: 0.0,
            heading_deg: 0.0,
        }];
        let off = Vector2::new(1.0, 0.0);
        let centre = Some(Vector3::new(0.0, 0.0, 1.0));
        let speed = |leader_x: f64| {
            let mut e = ExternalSystem::new_leader(&p, goals.clone(), off, 0.0);
            e.step_leader(0.0, Vector3::new(leader_x, 0.0, 1.0), 0.0, centre, 0.025)
                .0
        };
        // In its slot: full speed on to the goal; 0.5 m ahead: half; 1.5 m ahead: back.
        let (v0, v1, v2) = (speed(1.0), speed(1.5), speed(2.5));
        assert!((v0.x - p.v_max_mps).abs() < 1e-9, "{v0:?}");
        assert!((v1.x - 0.5 * p.v_max_mps).abs() < 1e-9, "{v1:?}");
        assert!(v2.x < 0.0, "{v2:?}");
    }

    #[test]
    fn leader_variant_drives_the_leader_to_the_centre_goal() {
        // The leader (desired offset (0.75, 0) in F, heading 0 in F) is an integrator of its
        // vgoto velocity; with a fixed formation heading 0.3 rad it must bring the implied centre
        // to each goal position (LF goals are positions only by default).
        let p = ExternalConfig {
            v_max_mps: 0.5,
            ..Default::default()
        };
        let off = Vector2::new(0.75, 0.0);
        let mut ext = ExternalSystem::new_leader(&p, goals(), off, 0.0);
        let yaw = 0.3;
        let mut x = rot2(yaw, &off);
        let (dt, mut t) = (0.025, 0.0);
        while t < 300.0 && !ext.finished() {
            let (v_l, w) = ext.step_leader(t, Vector3::new(x.x, x.y, 1.0), yaw, None, dt);
            assert_eq!(w, 0.0);
            assert!(v_l.xy().norm() <= 0.5 + 1e-12);
            x += rot2(yaw, &v_l.xy()) * dt;
            t += dt;
        }
        assert!(ext.finished(), "{}", ext.goal_index());
        let centre = x - rot2(yaw, &off);
        assert!((centre - goals()[4].pos()).norm() < 0.15);
        // With goal headings on, a leader facing away from the goal heading rotates first.
        let p = ExternalConfig {
            leader_goal_heading: true,
            ..Default::default()
        };
        let mut ext = ExternalSystem::new_leader(&p, vec![Goal::new(0.0, 0.0, 1.0)], off, 0.0);
        let (v, w) = ext.step_leader(0.0, Vector3::new(0.75, 0.0, 1.0), 0.0, None, dt);
        assert!(w > 0.0 && v.norm() == 0.0);
    }
}
