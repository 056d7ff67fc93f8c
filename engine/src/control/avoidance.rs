//! Obstacle avoidance from a short-range proximity sensor — beyond the thesis. The thesis's UAVs
//! flew the §7.2.4 course without any (§8.1, L11697–11706, only proposes avoidance from the IR
//! system's reflections as an application), so the §7.2.4 comparison runs with it off; it is
//! offered because a researcher asking "what would an avoidance term buy in the cluttered
//! course?" needs it.
//!
//! Model: a ring of range sensors (sonar / time-of-flight class) on the body reports, for each
//! obstacle closer than `range_m`, its clearance and direction in the body frame. The law is a
//! local repulsive potential (Khatib 1986 in its simplest bounded form):
//! `a = −gain · (1 − c/range)² · n̂` summed over the obstacles in range, with c the clearance
//! and n̂ the direction *to* the obstacle, saturated at `gain`. The quadratic ramp makes the
//! term zero and C¹ at the edge of the range, so it does not kick the formation when an obstacle
//! enters the sensor's view; other UAVs are left to the formation law.

use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::issue::{Checks, ConfigIssue};
use crate::world::World;

/// `[control.avoidance]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AvoidanceConfig {
    /// Use the term (false in the thesis comparison).
    pub enabled: bool,
    /// Proximity-sensor range, measured from the body surface \[m\] [chosen: 0.8 m — about
    /// half the 1.7 m neighbour distance, so the term acts on walls the formation brushes, not
    /// on the whole corridor; typical of small ToF rangers].
    /// Domain: [0, 100] (0: the term is off).
    pub range_m: f64,
    /// Repulsion at contact [m/s²] [chosen: 2.0 — below the 3 m/s² command saturation so the
    /// formation law keeps authority; enough to stop 1 m/s within the range].
    /// Domain: [0, 100].
    pub gain_mps2: f64,
}

impl Default for AvoidanceConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            range_m: 0.8,
            gain_mps2: 2.0,
        }
    }
}

impl AvoidanceConfig {
    /// Semantic checks of the section, keys relative to it (`control.avoidance`).
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut c = Checks::new();
        c.within("range_m", self.range_m, 0.0, 100.0, "a range in m");
        c.within(
            "gain_mps2",
            self.gain_mps2,
            0.0,
            100.0,
            "an acceleration in m/s²",
        );
        c.finish()
    }
}

/// The repulsive acceleration in the flying frame L_i of a UAV at `pos_w` with yaw `yaw`
/// (what its body-mounted sensors see: directions relative to its heading), body radius
/// `radius`. Zero when disabled or nothing is in range.
pub fn repulsion(
    p: &AvoidanceConfig,
    world: &World,
    pos_w: &Vector3<f64>,
    yaw: f64,
    radius: f64,
) -> Vector2<f64> {
    if !p.enabled || world.is_empty() || p.range_m <= 0.0 {
        return Vector2::zeros();
    }
    let mut a_w = Vector2::zeros();
    world.proximity(pos_w, radius, p.range_m, |clearance, n_out| {
        // n_out points from the obstacle to the UAV: push along it.
        let s = (1.0 - clearance.max(0.0) / p.range_m).clamp(0.0, 1.0);
        a_w += n_out * (p.gain_mps2 * s * s);
    });
    let norm = a_w.norm();
    if norm > p.gain_mps2 {
        a_w *= p.gain_mps2 / norm;
    }
    // World → flying frame: rotate by −ψ.
    let (sn, cs) = yaw.sin_cos();
    Vector2::new(cs * a_w.x + sn * a_w.y, -sn * a_w.x + cs * a_w.y)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::Obstacle;

    fn wall_world() -> World {
        // A wall along y = 0 from x = −5 to 5.
        World::new(
            &[Obstacle::Wall {
                from: [-5.0, 0.0],
                to: [5.0, 0.0],
                thickness_m: 0.1,
                height_m: 3.0,
            }],
            &[],
        )
    }

    fn on() -> AvoidanceConfig {
        AvoidanceConfig {
            enabled: true,
            ..Default::default()
        }
    }

    #[test]
    fn pushes_away_from_a_near_wall_and_grows_as_it_nears() {
        let w = wall_world();
        // UAV north of the wall, facing east: the push is +y in W = +y in L (yaw 0).
        let far = repulsion(&on(), &w, &Vector3::new(0.0, 0.9, 1.0), 0.0, 0.25);
        let near = repulsion(&on(), &w, &Vector3::new(0.0, 0.5, 1.0), 0.0, 0.25);
        assert!(far.y > 0.0 && near.y > far.y, "far {far:?} near {near:?}");
        assert!(far.x.abs() < 1e-9 && near.x.abs() < 1e-9);
        // Facing north (yaw +90°), +y in W is +x (forward) in L.
        let turned = repulsion(
            &on(),
            &w,
            &Vector3::new(0.0, 0.5, 1.0),
            std::f64::consts::FRAC_PI_2,
            0.25,
        );
        assert!((turned.x - near.y).abs() < 1e-9 && turned.y.abs() < 1e-9);
    }

    #[test]
    fn is_zero_out_of_range_when_disabled_and_above_the_obstacle() {
        let w = wall_world();
        // 0.05 m half thickness + 0.25 body + 0.8 range = 1.1 m: at 1.2 m nothing.
        assert_eq!(
            repulsion(&on(), &w, &Vector3::new(0.0, 1.2, 1.0), 0.0, 0.25),
            Vector2::zeros()
        );
        assert_eq!(
            repulsion(
                &AvoidanceConfig::default(),
                &w,
                &Vector3::new(0.0, 0.4, 1.0),
                0.0,
                0.25
            ),
            Vector2::zeros()
        );
        assert_eq!(
            repulsion(&on(), &w, &Vector3::new(0.0, 0.4, 3.5), 0.0, 0.25),
            Vector2::zeros()
        );
    }

    #[test]
    fn is_continuous_at_the_edge_of_the_range_and_saturated_in_contact() {
        let w = wall_world();
        let edge = 0.05 + 0.25 + 0.8;
        let just_in = repulsion(&on(), &w, &Vector3::new(0.0, edge - 1e-4, 1.0), 0.0, 0.25);
        assert!(just_in.norm() < 1e-6);
        let touching = repulsion(&on(), &w, &Vector3::new(0.0, 0.1, 1.0), 0.0, 0.25);
        assert!((touching.norm() - on().gain_mps2).abs() < 1e-9);
    }
}
