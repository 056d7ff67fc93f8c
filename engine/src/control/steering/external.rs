//! The system external to the formation, thesis §5.2.2.2 (L7621–L7870) and Algorithm 2 of
//! §7.2.3 (L10197); the teleoperator of §7.2.1/§7.2.4 and the command link.
//!
//! **What it sees.** Only a measurement of the formation centre `x_oF` (the thesis measured the
//! exact mean of the UAV positions, L10136, so noise defaults to 0) — never an individual UAV
//! pose. The leader-follower variant also watches the leader's position and heading, as a
//! teleoperator would (MODEL §8).
//!
//! **Estimation.** [`FormationPoseEstimator`]: a constant-velocity KF on the centre position and
//! velocity (5.30, 5.31; white-acceleration process noise), and the formation x-axis heading ψ̂_f
//! from 5.32: the formation executes `v_Fh = R(ψ_f) u_vfh`, so `ψ_f = ∠v̂_Fh − ∠u_vfh` whenever
//! both are large enough; that measurement is low-pass filtered (5.32's "angular changes ...
//! averaged through time") and, between measurements, ψ̂_f is predicted with the issued
//! angular command (`rot_rate_scale · u_wfz`).
//!
//! **Algorithm 2** ([`ExternalSystem::step`]). `angle = wrap(ψ̂_f − ψ_f,d)` (signed, atan2 of the
//! cross and dot products of the two axes: the angle from the goal axis to the estimated one).
//! If `|angle| > th1`: rotate in place, `u_vfh = 0`, `u_wfz = −k_w·angle` — with the
//! counter-clockwise-positive u_wfz of `virtual_structure` this turns the formation towards the
//! goal heading (tested). Else translate: `u_vfh = k_v R(ψ̂_f)ᵀ (x_F,d − x̂_F)` (the world-frame
//! error rotated into the estimated formation frame; the printed line 8 has no rotation, MODEL
//! §8). A hysteresis [chosen] keeps rotating until `|angle| < th0 < th1` so the mode does not
//! chatter at th1 and goals are reached with a heading error ≤ th0 (+ estimation error); at
//! the goal position it also rotates when the error exceeds the goal tolerance (otherwise an
//! error between the tolerance and th1 would leave a zero command for ever).
//! Saturations: |u_vfh| ≤ v_max, |u_wfz| ≤ w_max (1.0 m/s, 0.3 rad/s for §7.2.3; 1.0 m/s,
//! 0.6 rad/s for §7.2.4). A goal is reached when the estimated centre is within `goal_tol_m`
//! and the heading within `goal_tol_deg`; the last goal keeps being regulated.
//!
//! Randomness only from rngs passed in.

use crate::control::steering::virtual_structure::VsCommand;
use crate::estimation::kalman;
use crate::math::{rot2, wrap_pi};
use nalgebra::{SMatrix, SVector, Vector2, Vector3};
use rand::Rng;
use rand::RngExt;
use rand_distr::StandardNormal;

/// A goal pose of the formation frame: centre (x, y) in W and heading ψ_f,d.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Goal {
    /// Centre x [m].
    pub x: f64,
    /// Centre y [m].
    pub y: f64,
    /// Formation heading ψ_f,d [deg].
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
    /// Goal from metres and radians.
    pub fn new(x: f64, y: f64, heading_rad: f64) -> Self {
        Self {
            x,
            y,
            heading_deg: heading_rad.to_degrees(),
        }
    }

    /// Heading [rad].
    pub fn heading(&self) -> f64 {
        self.heading_deg.to_radians()
    }

    /// Centre [m].
    pub fn pos(&self) -> Vector2<f64> {
        Vector2::new(self.x, self.y)
    }
}

/// Parameters of the external system (none given by the thesis except the saturations).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExternalParams {
    /// th1 of Algorithm 2 [deg]: rotate in place above it [chosen: 10°, twice the goal heading
    /// tolerance, so a translation never starts far off the goal heading].
    pub th1_deg: f64,
    /// Hysteresis: once rotating, rotate until below this [deg] [chosen: 2°].
    pub th0_deg: f64,
    /// k_w of Algorithm 2 [1/s] [chosen: 0.5, the saturation 0.3 rad/s then holds above 34°].
    pub k_w: f64,
    /// k_v of Algorithm 2 [1/s] [chosen: 0.5: with the formation's own velocity lag
    /// (k_v1 = 0.6 1/s → τ ≈ 1.7 s) the cascade is a damped second order, ζ ≈ 0.55].
    pub k_v: f64,
    /// Horizontal speed saturation [m/s] (1.0 in §7.2.3 and §7.2.4) [thesis].
    pub v_max_mps: f64,
    /// Angular speed saturation [rad/s] (0.3 in §7.2.3, 0.6 in §7.2.4) [thesis].
    pub w_max_radps: f64,
    /// Formation height u_zf [m] (1 m, L10187).
    pub height_m: f64,
    /// σ of the centre measurement the scenario generates [m] (0: the exact mean, L10136).
    pub meas_sigma_m: f64,
    /// σ assumed by the KF for the centre measurement [m] [chosen: 0.02 m, small but not zero
    /// so the filter also weighs the motion model when the measurement is exact].
    pub kf_sigma_m: f64,
    /// White-acceleration spectral density of the KF motion model 5.30 [m²/s³] [chosen: 0.5,
    /// the formation's accelerations between commands are ≈ 0.5 m/s²].
    pub kf_q_accel: f64,
    /// Time constant of the 5.32 heading low-pass [s] [chosen: 1 s: averages the velocity
    /// noise over ~40 samples yet follows the formation within the th1 margin].
    pub heading_tau_s: f64,
    /// Minimum |v̂_Fh| and |u_vfh| for a 5.32 heading measurement [m/s] [chosen: 0.15].
    pub heading_min_speed_mps: f64,
    /// Scale of the issued u_wfz used to predict ψ̂_f while rotating [chosen: 1; N/(N−1) would
    /// match the printed centre estimate of a complete graph].
    pub rot_rate_scale: f64,
    /// Optional time constant of the formation's response to u_wfz used to predict ψ̂_f while
    /// rotating [s] [chosen: 0 = none]. The UAVs track their share of a rotation through the
    /// first-order velocity loop of Eq 4.13 (τ = 1/k_v1), so a larger τ here matches a slower
    /// formation; nothing can correct ψ̂_f while rotating in place.
    pub rot_lag_s: f64,
    /// Initial heading estimate [deg] (the formation is still at the start).
    pub initial_heading_deg: f64,
    /// Goal position tolerance [m] [chosen: 0.1 m].
    pub goal_tol_m: f64,
    /// Goal heading tolerance [deg] [chosen: 5°].
    pub goal_tol_deg: f64,
    /// Leader-follower variant: also rotate the leader in place towards the goal heading. Off by
    /// default: the thesis's LF leader could not rotate the formation (L10506), so LF goals are
    /// positions only.
    pub leader_goal_heading: bool,
    /// Leader-follower variant: the teleoperator waits for the formation [m] (0 = never). When
    /// the leader is further than this from its slot relative to the observed formation centre
    /// (|x_leader − x̂_F − R(ψ̂_f) x_f,leader|), it is flown back towards that slot instead of
    /// on to the goal — what the §7.3.1 operators did ("the leader stopping to let the
    /// follower catch up") and what anyone watching a formation fall apart would do. It uses
    /// only what the external system sees (the centre and the leader's pose).
    pub leader_wait_m: f64,
}

impl Default for ExternalParams {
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

impl ExternalParams {
    /// The §7.2.4 saturations (1.0 m/s, 0.6 rad/s).
    pub fn s724() -> Self {
        Self {
            w_max_radps: 0.6,
            ..Self::default()
        }
    }
}

/// The formation heading ψ_f as a watcher of a leader-follower formation sees it: the direction
/// from the formation centre `centre_w` to the leader against the leader's desired offset
/// `leader_pos_f` in F. Not the leader's yaw: with aperture control (Eq 5.20) the front UAV turns
/// its sensor towards its neighbours, i.e. backwards. `fallback` (the yaw-based reading) when the
/// centre is unknown or the offset / separation is too short (< 0.3 m) to give a direction.
pub fn watched_heading(
    centre_w: Option<Vector2<f64>>,
    leader_w: Vector2<f64>,
    leader_pos_f: Vector2<f64>,
    fallback: f64,
) -> f64 {
    match centre_w {
        Some(c) if leader_pos_f.norm() > 0.3 && (leader_w - c).norm() > 0.3 => {
            let d = leader_w - c;
            wrap_pi(d.y.atan2(d.x) - leader_pos_f.y.atan2(leader_pos_f.x))
        }
        _ => fallback,
    }
}

/// The centre measurement as the scenario would generate it: truth plus isotropic Gaussian noise
/// of σ = `p.meas_sigma_m` from the passed rng (none drawn when σ = 0).
pub fn noisy_centre<R: Rng + ?Sized>(
    p: &ExternalParams,
    truth_w: &Vector3<f64>,
    rng: &mut R,
) -> Vector3<f64> {
    if p.meas_sigma_m <= 0.0 {
        return *truth_w;
    }
    let n: [f64; 3] = std::array::from_fn(|_| rng.sample(StandardNormal));
    truth_w + Vector3::from(n) * p.meas_sigma_m
}

/// Pose estimator of the virtual structure: KF 5.30–5.31 on the centre and the 5.32 heading.
#[derive(Clone, Debug, PartialEq)]
pub struct FormationPoseEstimator {
    x: SVector<f64, 6>,
    p: SMatrix<f64, 6, 6>,
    initialised: bool,
    heading: f64,
    sigma: f64,
    q: f64,
    tau: f64,
    min_speed: f64,
}

impl FormationPoseEstimator {
    /// A fresh estimator (no centre yet; heading `ψ̂_f = initial_heading_deg`).
    pub fn new(p: &ExternalParams) -> Self {
        Self {
            x: SVector::zeros(),
            p: SMatrix::identity(),
            initialised: false,
            heading: p.initial_heading_deg.to_radians(),
            sigma: p.kf_sigma_m.max(1e-4),
            q: p.kf_q_accel,
            tau: p.heading_tau_s.max(1e-3),
            min_speed: p.heading_min_speed_mps,
        }
    }

    /// 5.30: constant-velocity prediction over `dt` with white-acceleration noise, and ψ̂_f
    /// advanced by the issued angular rate.
    pub fn predict(&mut self, dt: f64, yaw_rate: f64) {
        self.heading = wrap_pi(self.heading + yaw_rate * dt);
        if !self.initialised || dt <= 0.0 {
            return;
        }
        let mut f = SMatrix::<f64, 6, 6>::identity();
        let mut q = SMatrix::<f64, 6, 6>::zeros();
        let (q11, q12, q22) = (
            self.q * dt * dt * dt / 3.0,
            self.q * dt * dt / 2.0,
            self.q * dt,
        );
        for a in 0..3 {
            f[(a, a + 3)] = dt;
            q[(a, a)] = q11;
            q[(a, a + 3)] = q12;
            q[(a + 3, a)] = q12;
            q[(a + 3, a + 3)] = q22;
        }
        kalman::predict(&mut self.x, &mut self.p, &f, &q);
    }

    /// 5.31: fuses a centre measurement (the first one initialises the filter at rest).
    pub fn update(&mut self, meas_w: &Vector3<f64>) {
        if !self.initialised {
            self.x = SVector::zeros();
            self.x.fixed_rows_mut::<3>(0).copy_from(meas_w);
            self.p = SMatrix::zeros();
            for a in 0..3 {
                self.p[(a, a)] = self.sigma * self.sigma;
                self.p[(a + 3, a + 3)] = 0.25;
            }
            self.initialised = true;
            return;
        }
        let mut h = SMatrix::<f64, 3, 6>::zeros();
        for a in 0..3 {
            h[(a, a)] = 1.0;
        }
        let r = SMatrix::<f64, 3, 3>::identity() * (self.sigma * self.sigma);
        kalman::update(&mut self.x, &mut self.p, &h, meas_w, &r, None);
    }

    /// 5.32 with the low-pass: when both the estimated horizontal velocity and the issued
    /// command `u_vfh` exceed the minimum speed, `ψ_f = ∠v̂_Fh − ∠u_vfh` pulls ψ̂_f with time
    /// constant τ. Returns whether a heading measurement was used.
    pub fn update_heading(&mut self, u_vfh: &Vector2<f64>, dt: f64) -> bool {
        let v = self.vel_w().xy();
        if !self.initialised || v.norm() < self.min_speed || u_vfh.norm() < self.min_speed {
            return false;
        }
        let meas = v.y.atan2(v.x) - u_vfh.y.atan2(u_vfh.x);
        let gain = (dt / self.tau).min(1.0);
        self.heading = wrap_pi(self.heading + gain * wrap_pi(meas - self.heading));
        true
    }

    /// Whether a centre measurement has arrived yet.
    pub fn initialised(&self) -> bool {
        self.initialised
    }

    /// Estimated centre x̂_F in W [m].
    pub fn pos_w(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(0).into_owned()
    }

    /// Estimated centre velocity v̂_F in W [m/s].
    pub fn vel_w(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(3).into_owned()
    }

    /// Estimated formation heading ψ̂_f [rad].
    pub fn heading(&self) -> f64 {
        self.heading
    }

    /// Overrides ψ̂_f (e.g. from a direct observation).
    pub fn set_heading(&mut self, psi: f64) {
        self.heading = wrap_pi(psi);
    }

    /// Position covariance trace [m²] (diagnostics).
    pub fn pos_var(&self) -> f64 {
        self.p[(0, 0)] + self.p[(1, 1)] + self.p[(2, 2)]
    }
}

/// Mode of Algorithm 2 at the last step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SteerMode {
    /// No centre measurement yet: hold.
    #[default]
    Waiting,
    /// Rotating in place (`|angle| > th1`, until `< th0`).
    Rotate,
    /// Translating towards the goal.
    Translate,
}

/// The external system: pose estimator + Algorithm 2 over a goal list.
#[derive(Clone, Debug, PartialEq)]
pub struct ExternalSystem {
    p: ExternalParams,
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
    pub fn new(p: &ExternalParams, goals: Vec<Goal>) -> Self {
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
        p: &ExternalParams,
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
        let err_w = goal.pos() - self.est.pos_w().xy();
        let angle = wrap_pi(psi - goal.heading());
        if self.reached < self.goals.len()
            && err_w.norm() < self.p.goal_tol_m
            && angle.abs() < self.p.goal_tol_deg.to_radians()
        {
            self.reached += 1;
        }
        let (th1, th0) = (self.p.th1_deg.to_radians(), self.p.th0_deg.to_radians());
        // At the goal position a heading error between the tolerance and th1 would leave a
        // zero translation command forever: rotate there as well.
        let at_pos = err_w.norm() < self.p.goal_tol_m;
        let rotate = angle.abs() > th1
            || (self.mode == SteerMode::Rotate && angle.abs() > th0)
            || (at_pos && angle.abs() >= self.p.goal_tol_deg.to_radians());
        let cmd = if rotate {
            self.mode = SteerMode::Rotate;
            VsCommand {
                u_wfz: (-self.p.k_w * angle).clamp(-self.p.w_max_radps, self.p.w_max_radps),
                ..hold
            }
        } else {
            self.mode = SteerMode::Translate;
            let mut u = rot2(-psi, &err_w) * self.p.k_v;
            let n = u.norm();
            if n > self.p.v_max_mps {
                u *= self.p.v_max_mps / n;
            }
            VsCommand {
                u_vfx: u.x,
                u_vfy: u.y,
                ..hold
            }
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
        let err_w = target - self.est.pos_w().xy();
        if self.reached < self.goals.len()
            && err_w.norm() < self.p.goal_tol_m
            && angle.abs() < self.p.goal_tol_deg.to_radians()
        {
            self.reached += 1;
        }
        let (th1, th0) = (self.p.th1_deg.to_radians(), self.p.th0_deg.to_radians());
        let at_pos = err_w.norm() < self.p.goal_tol_m;
        let rotate = with_heading
            && (angle.abs() > th1
                || (self.mode == SteerMode::Rotate && angle.abs() > th0)
                || (at_pos && angle.abs() >= self.p.goal_tol_deg.to_radians()));
        if rotate {
            self.mode = SteerMode::Rotate;
            let w = (-self.p.k_w * angle).clamp(-self.p.w_max_radps, self.p.w_max_radps);
            return (Vector3::zeros(), w);
        }
        self.mode = SteerMode::Translate;
        // The waiting teleoperator (`leader_wait_m` = W): with the leader a distance `lag`
        // ahead of its slot relative to the observed centre, the goal command is scaled by
        // 1 − lag/W (the operator slows down as the formation falls behind), and beyond W the
        // leader is flown back towards its slot.
        let (err_w, scale) = match centre_w {
            Some(c) if self.p.leader_wait_m > 0.0 => {
                let slot = c.xy() + rot2(psi_f, &self.leader_pos_f);
                let lag = slot - leader_pos_w.xy();
                let w = self.p.leader_wait_m;
                if lag.norm() > w {
                    (lag, 1.0)
                } else {
                    (err_w, 1.0 - lag.norm() / w)
                }
            }
            _ => (err_w, 1.0),
        };
        let mut u = rot2(-leader_yaw, &err_w) * self.p.k_v;
        let n = u.norm();
        if n > self.p.v_max_mps {
            u *= self.p.v_max_mps / n;
        }
        u *= scale;
        (Vector3::new(u.x, u.y, 0.0), 0.0)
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

/// One constant-speed teleoperator command: from `t_start_s` for `duration_s`, velocity `v` in
/// the formation frame (VS) or the leader's flying frame (LF), and a yaw / formation rate.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TeleopSegment {
    /// Start [s].
    pub t_start_s: f64,
    /// Duration [s].
    pub duration_s: f64,
    /// Velocity x [m/s].
    pub vx: f64,
    /// Velocity y [m/s].
    pub vy: f64,
    /// Angular rate, counter-clockwise positive [rad/s].
    pub yaw_rate: f64,
}

/// Scripted teleoperator: timed constant-speed commands (§7.2.1/7.2.2 leader moves, §7.2.4
/// scenario 1, L10450).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Teleop {
    /// The commands, in time order (the first active one wins on overlap).
    pub segments: Vec<TeleopSegment>,
}

impl Teleop {
    /// From a list of segments.
    pub fn new(segments: Vec<TeleopSegment>) -> Self {
        Self { segments }
    }

    /// The command active at `t_s`: `(v, yaw_rate)`, zero outside every segment.
    pub fn command(&self, t_s: f64) -> (Vector2<f64>, f64) {
        self.segments
            .iter()
            .find(|s| t_s >= s.t_start_s && t_s < s.t_start_s + s.duration_s)
            .map_or((Vector2::zeros(), 0.0), |s| {
                (Vector2::new(s.vx, s.vy), s.yaw_rate)
            })
    }

    /// The active command as a virtual-structure command at height `z_m`.
    pub fn vs_command(&self, t_s: f64, z_m: f64) -> VsCommand {
        let (v, w) = self.command(t_s);
        VsCommand {
            u_vfx: v.x,
            u_vfy: v.y,
            u_zf: z_m,
            u_wfz: w,
        }
    }

    /// End of the last segment [s].
    pub fn end_s(&self) -> f64 {
        self.segments
            .iter()
            .map(|s| s.t_start_s + s.duration_s)
            .fold(0.0, f64::max)
    }

    /// "Leader to random points at 0.5 m/s" (§7.2.1): `n` points uniform in the square
    /// `[−half_extent, half_extent]²` of the commanded frame around the start (the frame is
    /// taken as fixed: the leader's heading is held by its formation yaw law), visited in
    /// straight lines at `speed`, the first leaving at `t0_s`, with `pause_s` of hover after
    /// each (for the formation to re-converge). Draws 2n uniforms from `rng` (the world stream).
    /// Returns the teleoperator and the points (relative to the start).
    pub fn random_points<R: Rng + ?Sized>(
        rng: &mut R,
        n: usize,
        half_extent_m: f64,
        speed_mps: f64,
        t0_s: f64,
        pause_s: f64,
    ) -> (Self, Vec<Vector2<f64>>) {
        let mut pts = Vec::with_capacity(n);
        let mut segs = Vec::with_capacity(n);
        let (mut at, mut t) = (Vector2::zeros(), t0_s);
        for _ in 0..n {
            let p = Vector2::new(
                rng.random_range(-half_extent_m..=half_extent_m),
                rng.random_range(-half_extent_m..=half_extent_m),
            );
            let d = p - at;
            let dist = d.norm();
            if dist > 1e-9 && speed_mps > 0.0 {
                let v = d / dist * speed_mps;
                segs.push(TeleopSegment {
                    t_start_s: t,
                    duration_s: dist / speed_mps,
                    vx: v.x,
                    vy: v.y,
                    yaw_rate: 0.0,
                });
                t += dist / speed_mps;
            }
            t += pause_s;
            at = p;
            pts.push(p);
        }
        (Self::new(segs), pts)
    }
}

/// "Leader to random points at 0.5 m/s" (§7.2.1, L9806–9812) as a teleoperator who watches the
/// leader (as the LF external system does, MODEL §8): it commands `speed` towards the current
/// point, in the leader's flying frame, until the leader is within `tol_m` of it, hovers
/// `pause_s`, and goes on to the next; after the last point it commands zero. The points are
/// relative to the leader's position when steering starts, in the world frame.
///
/// Why closed loop: in leader-follower every follower tracks v_d = 0 and the leader's own
/// consensus terms pull it back, so a commanded 0.5 m/s moves the formation at ≈ 0.5/N m/s
/// (tested in `tests/thesis.rs`). Timed segments sized for a free leader therefore move it only
/// ≈ 1/N of the way: with the Fig 7.13a square the leader drifted ≈ 0.5 m per "move" and never
/// reached its random positions, which the thesis's leader did (Fig 7.13b).
#[derive(Clone, Debug, PartialEq)]
pub struct PointsTeleop {
    points: Vec<Vector2<f64>>,
    speed: f64,
    pause_s: f64,
    tol_m: f64,
    origin: Option<Vector2<f64>>,
    idx: usize,
    pause_until: Option<f64>,
}

/// What [`PointsTeleop::command`] did this step (for the event log).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PointsEvent {
    /// The leader reached point k (0-based) and hovers.
    Reached(usize),
    /// The leader leaves for point k.
    Leaving(usize),
}

impl PointsTeleop {
    /// Points relative to the start (e.g. from [`Teleop::random_points`]).
    pub fn new(points: Vec<Vector2<f64>>, speed_mps: f64, pause_s: f64, tol_m: f64) -> Self {
        Self {
            points,
            speed: speed_mps,
            pause_s,
            tol_m,
            origin: None,
            idx: 0,
            pause_until: None,
        }
    }

    /// One step at `t_s` from the watched leader position (W) and heading: returns the `vgoto`
    /// velocity in the leader's flying frame (z = 0) and an event when a point is reached or
    /// left.
    pub fn command(
        &mut self,
        t_s: f64,
        leader_pos_w: Vector2<f64>,
        leader_yaw: f64,
    ) -> (Vector3<f64>, Option<PointsEvent>) {
        let first = self.origin.is_none();
        let o = *self.origin.get_or_insert(leader_pos_w);
        let mut ev = (first && !self.points.is_empty()).then_some(PointsEvent::Leaving(0));
        if let Some(tu) = self.pause_until {
            if t_s + 1e-9 < tu {
                return (Vector3::zeros(), None);
            }
            self.pause_until = None;
            self.idx += 1;
            if self.idx < self.points.len() {
                ev = Some(PointsEvent::Leaving(self.idx));
            }
        }
        let Some(p) = self.points.get(self.idx) else {
            return (Vector3::zeros(), ev);
        };
        let d = o + p - leader_pos_w;
        let dist = d.norm();
        if dist < self.tol_m {
            self.pause_until = Some(t_s + self.pause_s);
            return (Vector3::zeros(), Some(PointsEvent::Reached(self.idx)));
        }
        let v = rot2(-leader_yaw, &(d / dist * self.speed));
        (Vector3::new(v.x, v.y, 0.0), ev)
    }

    /// Points reached so far.
    pub fn reached(&self) -> usize {
        self.idx + usize::from(self.pause_until.is_some())
    }

    /// The points (relative to the start).
    pub fn points(&self) -> &[Vector2<f64>] {
        &self.points
    }
}

/// Command link model (MODEL §8: perfect in the thesis's simulation; loss and latency as an
/// extension). The receiver holds the last command for `hold_s`, then stops (the thesis's
/// "worst case scenario is the formation stopping in place", L10280).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Link {
    /// Probability that a packet is lost (Bernoulli per packet) [0, 1].
    pub loss: f64,
    /// Fixed latency [s] (at most [`LINK_CAPACITY`] packets in flight).
    pub delay_s: f64,
    /// How long a receiver keeps executing the last command without a new one [s]
    /// [chosen: 0.5 s = 20 packets at 40 Hz, far beyond a few isolated losses].
    pub hold_s: f64,
}

impl Default for Link {
    fn default() -> Self {
        Self {
            loss: 0.0,
            delay_s: 0.0,
            hold_s: 0.5,
        }
    }
}

/// Packets in flight a [`CommandLink`] can hold (6.4 s of delay at 40 Hz); older ones are
/// dropped when it is full.
pub const LINK_CAPACITY: usize = 256;

/// A lossy, delayed command channel with a fixed ring buffer, and the receiver's hold logic.
#[derive(Clone, Debug)]
pub struct CommandLink<T: Copy> {
    p: Link,
    buf: [Option<(f64, T)>; LINK_CAPACITY],
    head: usize,
    len: usize,
    last: Option<(f64, T)>,
}

impl<T: Copy> CommandLink<T> {
    /// An empty link.
    pub fn new(p: &Link) -> Self {
        Self {
            p: p.clone(),
            buf: [None; LINK_CAPACITY],
            head: 0,
            len: 0,
            last: None,
        }
    }

    /// Sends `cmd` at `t_s`; lost with probability `loss` (one uniform drawn from `rng` only
    /// when 0 < loss < 1, so a perfect link consumes no randomness). Returns whether it was
    /// queued.
    pub fn send<R: Rng + ?Sized>(&mut self, t_s: f64, cmd: T, rng: &mut R) -> bool {
        let lost = if self.p.loss <= 0.0 {
            false
        } else if self.p.loss >= 1.0 {
            true
        } else {
            rng.random::<f64>() < self.p.loss
        };
        if lost {
            return false;
        }
        if self.len == LINK_CAPACITY {
            // Full: drop the oldest packet in flight.
            self.head = (self.head + 1) % LINK_CAPACITY;
            self.len -= 1;
        }
        let tail = (self.head + self.len) % LINK_CAPACITY;
        self.buf[tail] = Some((t_s + self.p.delay_s.max(0.0), cmd));
        self.len += 1;
        true
    }

    /// Delivers every packet due by `t_s` and returns the command the receiver executes: the
    /// newest delivered one while younger than `hold_s` (by its delivery time), else `None`
    /// (the caller then stops the formation).
    pub fn receive(&mut self, t_s: f64) -> Option<T> {
        while self.len > 0 {
            let Some((due, cmd)) = self.buf[self.head] else {
                break;
            };
            if due > t_s + 1e-9 {
                break;
            }
            self.buf[self.head] = None;
            self.head = (self.head + 1) % LINK_CAPACITY;
            self.len -= 1;
            self.last = Some((due, cmd));
        }
        match self.last {
            Some((due, cmd)) if t_s - due <= self.p.hold_s + 1e-9 => Some(cmd),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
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

    #[test]
    fn kf_converges_on_a_noisy_constant_velocity_centre() {
        // σ = 5 cm: the KF is told so, and its motion noise is lowered to suit a formation in
        // steady motion (the default q = 0.5 m²/s³ gives a 0.23 m/s RMS velocity error here).
        let p = ExternalParams {
            kf_sigma_m: 0.05,
            meas_sigma_m: 0.05,
            kf_q_accel: 0.05,
            ..Default::default()
        };
        let mut est = FormationPoseEstimator::new(&p);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (v, dt) = (Vector3::new(0.5, -0.3, 0.0), 0.025);
        let mut x = Vector3::new(1.0, 2.0, 1.0);
        let (mut ss_pos, mut ss_vel, mut ss_meas) = (0.0f64, 0.0f64, 0.0f64);
        for k in 0..1600 {
            x += v * dt;
            est.predict(dt, 0.0);
            let m = noisy_centre(&p, &x, &mut rng);
            est.update(&m);
            if k >= 800 {
                ss_pos += (est.pos_w() - x).norm_squared();
                ss_vel += (est.vel_w() - v).norm_squared();
                ss_meas += (m - x).norm_squared();
            }
        }
        let (rp, rv, rm) = (
            (ss_pos / 800.0).sqrt(),
            (ss_vel / 800.0).sqrt(),
            (ss_meas / 800.0).sqrt(),
        );
        eprintln!(
            "KF, σ = 5 cm: last 20 s RMS |x̂ − x| = {rp:.3} m (raw {rm:.3}), |v̂ − v| = {rv:.3} m/s"
        );
        assert!(rp < 0.5 * rm && rv < 0.1, "{rp} {rv}");
    }

    #[test]
    fn heading_estimate_follows_a_turning_formation() {
        // The formation executes u = (0.6, 0) in its own frame while that frame turns at
        // 0.1 rad/s without any command (a slow distortion): the 5.32 estimate must follow with
        // a small lag (≈ rate · (τ + velocity lag)).
        let p = ExternalParams::default();
        let mut est = FormationPoseEstimator::new(&p);
        let (dt, u) = (0.025, Vector2::new(0.6, 0.0));
        let (mut psi, mut c, mut v) = (0.5f64, Vector2::zeros(), Vector2::zeros());
        let mut worst = 0.0f64;
        for k in 0..2400 {
            psi += 0.1 * dt;
            v += (rot2(psi, &u) - v) * (dt / 0.5); // first-order velocity lag of the formation
            c += v * dt;
            est.predict(dt, 0.0);
            est.update(&Vector3::new(c.x, c.y, 1.0));
            est.update_heading(&u, dt);
            if k > 400 {
                worst = worst.max(wrap_pi(est.heading() - psi).abs());
            }
        }
        eprintln!(
            "heading follows a 0.1 rad/s turn within {:.2}°",
            worst.to_degrees()
        );
        assert!(worst < 12f64.to_radians(), "{}", worst.to_degrees());
        // A formation at rest gives no heading information: the estimate is kept.
        let h = est.heading();
        assert!(!est.update_heading(&Vector2::zeros(), dt));
        assert_eq!(est.heading(), h);
    }

    /// Point-mass formation: the centre executes the broadcast command in its true frame
    /// (`v → R(ψ_f) u_vfh` with a first-order lag `tau_v`, `ψ̇_f = rot_scale · u_wfz`), the
    /// external system sees the centre (optionally noisy, optionally through a link). Returns
    /// (goals reached, time, final position error, final heading error, max distance from the
    /// origin).
    fn run_point_mass(
        p: &ExternalParams,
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
        let p = ExternalParams::default();
        for (psi0, scale, sigma) in [(0.0, 1.0, 0.0), (0.3, 4.0 / 3.0, 0.0), (-0.2, 1.0, 0.03)] {
            let p = ExternalParams {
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
        let p = ExternalParams::default();
        for (goal_psi, sign) in [(60f64.to_radians(), 1.0), (-60f64.to_radians(), -1.0)] {
            let mut ext = ExternalSystem::new(&p, vec![Goal::new(0.0, 0.0, goal_psi)]);
            let cmd = ext.step(0.0, Some(Vector3::new(0.0, 0.0, 1.0)), 0.025);
            assert_eq!(ext.mode(), SteerMode::Rotate);
            assert!(cmd.u_wfz * sign > 0.0 && (cmd.u_wfz.abs() - 0.3).abs() < 1e-12);
            assert_eq!(cmd.u_vfh(), Vector2::zeros());
        }
        // Translation: a goal ahead-left in W with the formation turned +90° is commanded along
        // the formation's −y… i.e. the world error rotated into F.
        let p = ExternalParams {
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
            let p = ExternalParams {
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
        let p = ExternalParams::default();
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
    fn link_delays_in_order_and_holds_then_stops() {
        let link = Link {
            loss: 0.0,
            delay_s: 0.1,
            hold_s: 0.2,
        };
        let mut l = CommandLink::new(&link);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for k in 0..4 {
            l.send(k as f64 * 0.025, k, &mut rng);
        }
        assert_eq!(l.receive(0.05), None);
        assert_eq!(l.receive(0.1), Some(0));
        assert_eq!(l.receive(0.16), Some(2));
        assert_eq!(l.receive(0.3), Some(3));
        assert_eq!(l.receive(0.4), None, "held 0.2 s, then stop");
        // Capacity: never more than LINK_CAPACITY in flight, oldest dropped.
        let mut l = CommandLink::new(&Link {
            delay_s: 1e6,
            ..Default::default()
        });
        for k in 0..(LINK_CAPACITY + 10) {
            l.send(0.0, k, &mut rng);
        }
        assert_eq!(l.receive(1e6), Some(LINK_CAPACITY + 9));
        // Loss rate.
        let mut l = CommandLink::new(&Link {
            loss: 0.3,
            ..Default::default()
        });
        let sent = (0..10000)
            .filter(|&k| l.send(k as f64, k, &mut rng))
            .count();
        assert!((sent as f64 / 10000.0 - 0.7).abs() < 0.02, "{sent}");
    }

    #[test]
    fn teleop_segments_and_random_points() {
        let tel = Teleop::new(vec![
            TeleopSegment {
                t_start_s: 1.0,
                duration_s: 2.0,
                vx: 0.5,
                vy: 0.0,
                yaw_rate: 0.0,
            },
            TeleopSegment {
                t_start_s: 4.0,
                duration_s: 1.0,
                vx: 0.0,
                vy: 0.0,
                yaw_rate: 0.6,
            },
        ]);
        assert_eq!(tel.command(0.5), (Vector2::zeros(), 0.0));
        assert_eq!(tel.command(2.0), (Vector2::new(0.5, 0.0), 0.0));
        assert_eq!(tel.vs_command(4.5, 1.0).u_wfz, 0.6);
        assert_eq!(tel.end_s(), 5.0);
        let mut rng = world_stream(9);
        let (tel, pts) = Teleop::random_points(&mut rng, 5, 2.0, 0.5, 10.0, 8.0);
        assert_eq!(pts.len(), 5);
        // Integrating the commands visits every point at 0.5 m/s.
        let (mut x, dt) = (Vector2::zeros(), 0.001);
        let mut k = 0;
        let mut t = 0.0;
        while t < tel.end_s() + 1.0 {
            let (v, _) = tel.command(t);
            assert!(v.norm() < 0.5 + 1e-12);
            x += v * dt;
            t += dt;
            if k < 5 && t > tel.segments[k].t_start_s + tel.segments[k].duration_s + 0.5 {
                assert!((x - pts[k]).norm() < 0.01, "{k}: {x} vs {}", pts[k]);
                k += 1;
            }
        }
        assert!(pts.iter().all(|p| p.x.abs() <= 2.0 && p.y.abs() <= 2.0));
        // Reproducible from the world stream.
        let (_, again) = Teleop::random_points(&mut world_stream(9), 5, 2.0, 0.5, 10.0, 8.0);
        assert_eq!(pts, again);
    }

    #[test]
    fn leader_variant_reads_the_formation_heading_from_the_centre_not_the_leaders_yaw() {
        // A leader facing backwards (yaw π, as aperture control turns the front UAV towards its
        // neighbours) at offset (1, 0) in F from a centre at the origin: the formation heading
        // is 0, so the leader goal for the centre goal (5, 0) is (6, 0) and the command points
        // +x in W, i.e. −x in the backwards-facing leader's flying frame.
        let p = ExternalParams::default();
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
        let p = ExternalParams {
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
        let p = ExternalParams {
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
        let p = ExternalParams {
            leader_goal_heading: true,
            ..Default::default()
        };
        let mut ext = ExternalSystem::new_leader(&p, vec![Goal::new(0.0, 0.0, 1.0)], off, 0.0);
        let (v, w) = ext.step_leader(0.0, Vector3::new(0.75, 0.0, 1.0), 0.0, None, dt);
        assert!(w > 0.0 && v.norm() == 0.0);
    }
}
