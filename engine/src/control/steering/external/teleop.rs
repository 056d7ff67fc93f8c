//! The teleoperator drivers (thesis §7.2.1/§7.2.2 leader moves, §7.2.4 scenario 1, L10450):
//! timed constant-speed commands ([`Teleop`]) and the closed-loop "leader to random points"
//! operator of §7.2.1 ([`PointsTeleop`]). They stand in for a person at the controls; the
//! external system of Algorithm 2 is the automatic alternative (`super`).

use crate::control::steering::virtual_structure::VsCommand;
use crate::math::rot2;
use nalgebra::{Vector2, Vector3};
use rand::{Rng, RngExt};

/// One constant-speed teleoperator command: from `t_start_s` for `duration_s`, velocity `v` in
/// the formation frame (VS) or the leader's flying frame (LF), and a yaw / formation rate.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TeleopSegment {
    /// Start \[s\]. Domain: [0, 1e6].
    pub t_start_s: f64,
    /// Duration \[s\]. Domain: [0, 1e6].
    pub duration_s: f64,
    /// Velocity x [m/s]. Domain: [−100, 100].
    pub vx: f64,
    /// Velocity y [m/s]. Domain: [−100, 100].
    pub vy: f64,
    /// Angular rate, counter-clockwise positive [rad/s]. Domain: [−100, 100].
    pub yaw_rate: f64,
}

impl TeleopSegment {
    /// Semantic checks of one segment, keys relative to it (`steering.teleop[k]`).
    pub fn issues(&self) -> Vec<crate::issue::ConfigIssue> {
        let mut c = crate::issue::Checks::new();
        c.within("t_start_s", self.t_start_s, 0.0, 1.0e6, "a time in s");
        c.within("duration_s", self.duration_s, 0.0, 1.0e6, "a duration in s");
        c.within("vx", self.vx, -100.0, 100.0, "a speed in m/s");
        c.within("vy", self.vy, -100.0, 100.0, "a speed in m/s");
        c.within("yaw_rate", self.yaw_rate, -100.0, 100.0, "a rate in rad/s");
        c.finish()
    }
}

/// Scripted teleoperator: timed constant-speed commands (§7.2.1/7.2.2 leader moves, §7.2.4
/// scenario 1, §7.2.4, L10450).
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

    /// End of the last segment \[s\].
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
/// (tested in `tests/tests/integration/thesis.rs`). Timed segments sized for a free leader therefore move it only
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::world_stream;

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
}
