//! Algorithm 2 of thesis §7.2.3 (L10197), the external system's switching law, in one core
//! shared by the virtual-structure system ([`ExternalSystem::step`], which steers the estimated
//! formation centre) and its leader-follower variant ([`ExternalSystem::step_leader`], which
//! steers the leader's slot, MODEL §8).
//!
//! `angle = wrap(ψ̂_f − ψ_f,d)` (signed, atan2 of the cross and dot products of the two axes: the
//! angle from the goal axis to the estimated one). If `|angle| > th1`: rotate in place,
//! `u_vfh = 0`, `u_wfz = −k_w·angle` — with the counter-clockwise-positive u_wfz of
//! `virtual_structure` this turns the formation towards the goal heading (tested). Else
//! translate: `u_vfh = k_v R(ψ̂_f)ᵀ (x_F,d − x̂_F)` (the world-frame error rotated into the
//! estimated formation frame; the printed line 8 has no rotation, MODEL §8). A hysteresis
//! \[chosen\] keeps rotating until `|angle| < th0 < th1` so the mode does not chatter at th1 and
//! goals are reached with a heading error ≤ th0 (+ estimation error); at the goal position it
//! also rotates when the error exceeds the goal tolerance (otherwise an error between the
//! tolerance and th1 would leave a zero command for ever). Saturations: |u_vfh| ≤ v_max,
//! |u_wfz| ≤ w_max (1.0 m/s, 0.3 rad/s for §7.2.3; 1.0 m/s, 0.6 rad/s for §7.2.4). A goal is
//! reached when the estimated centre is within `goal_tol_m` and the heading within
//! `goal_tol_deg`; the last goal keeps being regulated.

use super::ExternalSystem;
use crate::math::rot2;
use nalgebra::Vector2;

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

/// What the two variants of Algorithm 2 steer, for one step.
#[derive(Clone, Copy, Debug)]
pub(super) struct Steered {
    /// Goal error of the steered point in W, `x_d − x̂` [m]: the formation centre (virtual
    /// structure) or the leader's slot (leader-follower).
    pub(super) err_w: Vector2<f64>,
    /// Heading error `wrap(ψ̂_f − ψ_f,d)` [rad]; 0 when the goal heading is not steered.
    pub(super) angle: f64,
    /// Whether the formation may rotate in place (the leader variant only with
    /// `leader_goal_heading`).
    pub(super) rotates: bool,
    /// Yaw of the frame the translation command is expressed in [rad]: ψ̂_f for the broadcast
    /// formation command, the leader's yaw for its `vgoto`.
    pub(super) frame_yaw: f64,
}

/// Algorithm 2's decision for one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Steer {
    /// Rotate in place at this angular rate u_wfz [rad/s] (saturated).
    Rotate(f64),
    /// Translate at this horizontal velocity in the commanded frame [m/s] (saturated, then
    /// scaled).
    Translate(Vector2<f64>),
}

impl ExternalSystem {
    /// One step of Algorithm 2 on `s`: counts the current goal as reached when within both
    /// tolerances, decides rotate or translate (with the th0/th1 hysteresis and the rotation at
    /// the goal position), records the mode, and returns the saturated command. On translation,
    /// `retarget` turns the goal error into the error actually commanded and a speed scale
    /// applied after the saturation (the leader variant's waiting teleoperator; the identity and
    /// 1 otherwise).
    pub(super) fn algorithm2(
        &mut self,
        s: Steered,
        retarget: impl FnOnce(Vector2<f64>) -> (Vector2<f64>, f64),
    ) -> Steer {
        let angle = s.angle;
        if self.reached < self.goals.len()
            && s.err_w.norm() < self.p.goal_tol_m
            && angle.abs() < self.p.goal_tol_deg.to_radians()
        {
            self.reached += 1;
        }
        let (th1, th0) = (self.p.th1_deg.to_radians(), self.p.th0_deg.to_radians());
        // At the goal position a heading error between the tolerance and th1 would leave a
        // zero translation command forever: rotate there as well.
        let at_pos = s.err_w.norm() < self.p.goal_tol_m;
        let rotate = s.rotates
            && (angle.abs() > th1
                || (self.mode == SteerMode::Rotate && angle.abs() > th0)
                || (at_pos && angle.abs() >= self.p.goal_tol_deg.to_radians()));
        if rotate {
            self.mode = SteerMode::Rotate;
            return Steer::Rotate(
                (-self.p.k_w * angle).clamp(-self.p.w_max_radps, self.p.w_max_radps),
            );
        }
        self.mode = SteerMode::Translate;
        let (err_w, scale) = retarget(s.err_w);
        let mut u = rot2(-s.frame_yaw, &err_w) * self.p.k_v;
        let n = u.norm();
        if n > self.p.v_max_mps {
            u *= self.p.v_max_mps / n;
        }
        u *= scale;
        Steer::Translate(u)
    }
}
