//! The teleoperator of §7.2.4 Scenario 2 (L10424–10426, L10448–10457), closed loop on the
//! course: `steering.driver = "teleop_course"`.
//!
//! **What the thesis prints.** "A teleoperator was responsible to move the formation by sending
//! commands (either to the leader UAV or to all the UAVs of the formation)" (L10424–10426), "with
//! an intensity so that the UAVs would move at 1 m/s": linear speed commands (v_Li,h,d for the
//! leader-follower, u_vfh for the virtual structure) of 1.0 m/s, and an angular speed u_wfz of
//! 0.6 rad/s for the virtual structure (L10452–10457). In curve2 "the teleoperator is able to
//! rotate the formation in the virtual structure approach" (L10520); the leader-follower leader
//! could not rotate it (L10512–10516). How the operator chose the direction is not printed.
//!
//! **What the operator observes** \[chosen\]: the arena, as a person watching it (or the
//! offboard unit's display of the motion-capture poses) does — the true UAV positions, hence
//! the formation centre (their mean) and the formation's orientation (the best-fit rotation of
//! the true positions onto the designed ones, [`observed_heading`]), and in leader-follower the
//! leader's true heading, needed to phrase a velocity in its flying frame. Ground truth is
//! legitimate here: the operator is outside the formation, and nothing reaches a UAV but the
//! command through its link (MODEL §8). No UAV's own estimate is read.
//!
//! **The law** \[chosen\]: pure pursuit of the course path by the formation centre. The operator
//! keeps a progress s along the path (the projection of the centre, searched only a little behind
//! and ahead of the last one, so a closed course is never short-cut to its end), aims at the path
//! point a lookahead L further on, and
//! - commands the direction d = (P(s + L) − x_F)/|·| at the speed v (1.0 m/s \[thesis\]; the
//!   clutter speed inside the `clutter` segment; slowing linearly over the last L to a stop at
//!   the end) — for the virtual structure as u_vfh = R(−ψ_f) v d in the observed formation frame,
//!   for the leader-follower as the leader's velocity R(−ψ_l) v d in its flying frame;
//! - for the virtual structure, turns the formation towards the path's heading at the lookahead
//!   point, u_wfz = sat(k_ψ wrap(ψ_path − ψ_f), ±0.6 rad/s \[thesis\]); the printed consensus
//!   makes the structure turn at only a fraction of u_wfz (docs/DEPARTURES.md), and the
//!   operator, steering the velocity by the formation's *observed* heading, still brings the
//!   centre along the path;
//! - for the leader-follower, sends no yaw rate: the thesis gives the angular command for the
//!   virtual structure only (L10455–10457) and its leader could not rotate the formation
//!   (L10512–10516).
//!
//! The path is the course's centreline (`path = "course"`, from the parametric
//! [`crate::world::Scenario2Course`]) or the `[[steering.goals]]` positions as a polyline from
//! where the centre is when steering starts (`path = "goals"`).

use crate::control::formation::FormationSpec;
use crate::control::steering::virtual_structure::VsCommand;
use crate::issue::ConfigIssue;
use crate::math::{rot2, wrap_pi};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// Where the operator's path comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CoursePath {
    /// The parametric course's centreline (`course.kind = "scenario2"`).
    #[default]
    Course,
    /// The `[[steering.goals]]` positions, as a polyline from the centre at steering start.
    Goals,
}

/// `[steering.teleop_course]`: the Scenario 2 teleoperator's parameters, every one tagged.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TeleopCourseConfig {
    /// Which path the operator follows \[chosen: `course`, the centreline of the course flown\].
    pub path: CoursePath,
    /// Commanded speed [m/s] \[thesis: 1.0 m/s, L10452–10455\].
    pub speed_mps: f64,
    /// Commanded speed inside the course's `clutter` segment [m/s] \[chosen: 1.0, the thesis's
    /// one speed; a swept factor of the course study, docs/SCENARIO2-COURSE.md\].
    pub clutter_speed_mps: f64,
    /// Saturation of the virtual structure's u_wfz [rad/s] \[thesis: 0.6 rad/s, L10456–10457\].
    pub turn_rate_max_radps: f64,
    /// Gain of the heading law, u_wfz = k_ψ wrap(ψ_path − ψ_f) before saturation [1/s]
    /// \[chosen: 1.0: the full 0.6 rad/s above 34° of error, proportional below so the operator
    /// does not chatter about the path heading\].
    pub k_heading: f64,
    /// Lookahead along the path \[m\] \[chosen: 2.0 m, about the formation's extent (edge
    /// 1.7 m): the operator aims a formation-length ahead\].
    pub lookahead_m: f64,
    /// The operator stops commanding within this distance of the path's end \[m\] \[chosen:
    /// 0.3 m\].
    pub end_tol_m: f64,
}

impl Default for TeleopCourseConfig {
    fn default() -> Self {
        Self {
            path: CoursePath::Course,
            speed_mps: 1.0,
            clutter_speed_mps: 1.0,
            turn_rate_max_radps: 0.6,
            k_heading: 1.0,
            lookahead_m: 2.0,
            end_tol_m: 0.3,
        }
    }
}

impl TeleopCourseConfig {
    /// Semantic checks, keys relative to the section.
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut out = Vec::new();
        let mut pos = |k: &str, v: f64, what: &str| {
            if !(v.is_finite() && v > 0.0) {
                out.push(ConfigIssue::new(k, what, v.to_string()));
            }
        };
        pos("speed_mps", self.speed_mps, "a speed > 0 m/s");
        pos(
            "clutter_speed_mps",
            self.clutter_speed_mps,
            "a speed > 0 m/s",
        );
        pos(
            "turn_rate_max_radps",
            self.turn_rate_max_radps,
            "a rate > 0 rad/s",
        );
        pos("lookahead_m", self.lookahead_m, "a distance > 0 m");
        pos("end_tol_m", self.end_tol_m, "a distance > 0 m");
        if !(self.k_heading.is_finite() && self.k_heading >= 0.0) {
            out.push(ConfigIssue::new(
                "k_heading",
                "a gain ≥ 0 1/s",
                self.k_heading.to_string(),
            ));
        }
        out
    }
}

/// The operator's orientation of the formation: the best-fit 2-D rotation of the true positions
/// about their mean onto the designed offsets about theirs (what a person sees as "where the
/// arrowhead points"), and the mean itself.
pub fn observed_pose(
    spec: &FormationSpec,
    pos_w: impl Iterator<Item = Vector2<f64>> + Clone,
) -> (Vector2<f64>, f64) {
    let n = spec.pos_f.len() as f64;
    let c = pos_w.clone().fold(Vector2::zeros(), |a, p| a + p) / n;
    let cf = spec.pos_f.iter().fold(Vector2::zeros(), |a, p| a + p) / n;
    let (mut s, mut k) = (0.0, 0.0);
    for (p, q) in pos_w.zip(&spec.pos_f) {
        let (a, b) = (q - cf, p - c);
        k += a.dot(&b);
        s += a.x * b.y - a.y * b.x;
    }
    (c, s.atan2(k))
}

/// [`observed_pose`]'s heading alone.
pub fn observed_heading(
    spec: &FormationSpec,
    pos_w: impl Iterator<Item = Vector2<f64>> + Clone,
) -> f64 {
    observed_pose(spec, pos_w).1
}

/// A polyline with its cumulative arc length.
#[derive(Clone, Debug, PartialEq)]
struct Path {
    pts: Vec<Vector2<f64>>,
    s: Vec<f64>,
}

impl Path {
    fn new(pts: Vec<Vector2<f64>>) -> Self {
        let mut p = Self {
            s: Vec::with_capacity(pts.len() + 1),
            pts,
        };
        p.measure();
        p
    }

    /// Recomputes the cumulative arc lengths (within the capacity reserved, so without
    /// allocating once `s` holds one more slot than `pts` needs).
    fn measure(&mut self) {
        self.s.clear();
        let mut acc = 0.0;
        for k in 0..self.pts.len() {
            if k > 0 {
                acc += (self.pts[k] - self.pts[k - 1]).norm();
            }
            self.s.push(acc);
        }
    }

    fn len(&self) -> f64 {
        self.s.last().copied().unwrap_or(0.0)
    }

    /// Segment index containing arc length `s` (clamped).
    fn seg(&self, s: f64) -> usize {
        let k = self.s.partition_point(|&v| v <= s);
        k.clamp(1, self.pts.len().max(2) - 1) - 1
    }

    /// The point at arc length `s` (clamped to the path) and the tangent heading there.
    fn at(&self, s: f64) -> (Vector2<f64>, f64) {
        if self.pts.len() < 2 {
            return (self.pts.first().copied().unwrap_or_default(), 0.0);
        }
        let s = s.clamp(0.0, self.len());
        let k = self.seg(s);
        let (a, b) = (self.pts[k], self.pts[k + 1]);
        let l = self.s[k + 1] - self.s[k];
        let d = b - a;
        let u = if l > 1e-12 { (s - self.s[k]) / l } else { 0.0 };
        (a + d * u, d.y.atan2(d.x))
    }

    /// The arc length of the point nearest `p` with arc length in `[lo, hi]`.
    fn project(&self, p: &Vector2<f64>, lo: f64, hi: f64) -> f64 {
        if self.pts.len() < 2 {
            return 0.0;
        }
        let (k0, k1) = (self.seg(lo.max(0.0)), self.seg(hi.min(self.len())));
        let (mut best, mut best_d) = (lo.max(0.0), f64::INFINITY);
        for k in k0..=k1 {
            let (a, b) = (self.pts[k], self.pts[k + 1]);
            let l = self.s[k + 1] - self.s[k];
            if l < 1e-12 {
                continue;
            }
            let u = ((p - a).dot(&(b - a)) / (l * l)).clamp(0.0, 1.0);
            let s = (self.s[k] + u * l).clamp(lo, hi);
            let (q, _) = self.at(s);
            let d = (p - q).norm_squared();
            if d < best_d {
                best_d = d;
                best = s;
            }
        }
        best
    }
}

/// How far behind / ahead of the last progress the operator looks for the centre on the path
/// \[m\] \[chosen: 1 m back, 4 m ahead: beyond a formation-length, well short of the loop\].
const SEARCH_BACK_M: f64 = 1.0;
/// See [`SEARCH_BACK_M`].
const SEARCH_AHEAD_M: f64 = 4.0;

/// The Scenario 2 teleoperator (see the module doc).
#[derive(Clone, Debug, PartialEq)]
pub struct CourseTeleop {
    p: TeleopCourseConfig,
    /// The path (for `goals`, its first point is the centre at the first step: room for it is
    /// reserved here, so the simulation step never allocates).
    path: Path,
    /// The first point is still to be taken from the centre at the first step.
    prepend_start: bool,
    clutter: Vec<[f64; 2]>,
    progress: f64,
    /// The largest progress so far \[m\]: monotonic, so the metrics' course segments never go
    /// back when the centre falls behind a little.
    progress_max: f64,
    done: bool,
}

/// One step's command, before the link.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CourseCommand {
    /// The commanded direction of the centre in W, times the speed [m/s].
    pub vel_w: Vector2<f64>,
    /// The commanded turn rate [rad/s] (virtual structure; 0 for the leader).
    pub turn: f64,
    /// The path has just been completed this step.
    pub finished_now: bool,
}

impl CourseTeleop {
    /// An operator following `path` (W) with the `clutter` segment's polygon (empty: none).
    /// With `prepend_start` the centre's position at the first step is the path's first point
    /// (the `goals` path).
    pub fn new(
        p: &TeleopCourseConfig,
        path: Vec<Vector2<f64>>,
        prepend_start: bool,
        clutter: Vec<[f64; 2]>,
    ) -> Self {
        let mut pts = Vec::with_capacity(path.len() + 1);
        pts.extend(path);
        Self {
            p: p.clone(),
            path: Path::new(pts),
            prepend_start,
            clutter,
            progress: 0.0,
            progress_max: 0.0,
            done: false,
        }
    }

    /// The path point at the largest progress so far (monotonic course progress, for the
    /// metrics' segments).
    pub fn progress_point(&self) -> Vector2<f64> {
        self.path.at(self.progress_max).0
    }

    /// Progress along the path \[m\] and the path length \[m\].
    pub fn progress(&self) -> (f64, f64) {
        (self.progress, self.path.len())
    }

    /// Whether the end of the path was reached.
    pub fn done(&self) -> bool {
        self.done
    }

    /// One step from the observed centre `c` (W) and the formation's observed heading `psi_f`:
    /// the commanded world velocity of the centre and the turn rate the law asks for.
    pub fn command(&mut self, c: Vector2<f64>, psi_f: f64) -> CourseCommand {
        let stop = CourseCommand {
            vel_w: Vector2::zeros(),
            turn: 0.0,
            finished_now: false,
        };
        if self.prepend_start {
            self.prepend_start = false;
            self.path.pts.insert(0, c);
            self.path.measure();
        }
        let path = &self.path;
        if self.done || path.len() <= 0.0 {
            return stop;
        }
        let end = path.len();
        self.progress = path.project(
            &c,
            (self.progress - SEARCH_BACK_M).max(0.0),
            (self.progress + SEARCH_AHEAD_M).min(end),
        );
        self.progress_max = self.progress_max.max(self.progress);
        let (p_end, _) = path.at(end);
        let d_end = (p_end - c).norm();
        if end - self.progress < self.p.lookahead_m && d_end < self.p.end_tol_m {
            self.done = true;
            return CourseCommand {
                finished_now: true,
                ..stop
            };
        }
        let (target, psi_path) = path.at(self.progress + self.p.lookahead_m);
        let to = target - c;
        let dir = if to.norm() > 1e-9 {
            to / to.norm()
        } else {
            Vector2::zeros()
        };
        let in_clutter =
            self.clutter.len() >= 3 && crate::world::point_in_polygon(&c, &self.clutter);
        let mut v = if in_clutter {
            self.p.clutter_speed_mps
        } else {
            self.p.speed_mps
        };
        // Slowing to a stop over the last lookahead [chosen]: as a person lands a move.
        if end - self.progress < self.p.lookahead_m {
            v *= (d_end / self.p.lookahead_m).min(1.0);
        }
        let w = self.p.turn_rate_max_radps;
        let turn = (self.p.k_heading * wrap_pi(psi_path - psi_f)).clamp(-w, w);
        CourseCommand {
            vel_w: dir * v,
            turn,
            finished_now: false,
        }
    }

    /// The virtual structure's broadcast for a [`CourseCommand`]: u_vfh = R(−ψ_f) v_W in the
    /// observed formation frame, u_wfz the turn, at height `z_m`.
    pub fn vs_command(cmd: &CourseCommand, psi_f: f64, z_m: f64) -> VsCommand {
        let u = rot2(-psi_f, &cmd.vel_w);
        VsCommand {
            u_vfx: u.x,
            u_vfy: u.y,
            u_zf: z_m,
            u_wfz: cmd.turn,
        }
    }

    /// The leader's `vgoto` for a [`CourseCommand`]: the velocity in its flying frame
    /// R(−ψ_l) v_W, and no yaw rate (the thesis's leader could not rotate the formation).
    pub fn leader_command(cmd: &CourseCommand, psi_leader: f64) -> (Vector2<f64>, f64) {
        (rot2(-psi_leader, &cmd.vel_w), 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::formation::FormationConfig;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn straight() -> CourseTeleop {
        CourseTeleop::new(
            &TeleopCourseConfig::default(),
            vec![Vector2::new(0.0, 0.0), Vector2::new(20.0, 0.0)],
            false,
            Vec::new(),
        )
    }

    #[test]
    fn sign_a_centre_left_of_the_path_is_steered_right_and_forward() {
        // Path along +x; the centre 1 m to its left (+y): the command points forward and
        // towards the path (−y), at the thesis's 1.0 m/s.
        let mut t = straight();
        let c = t.command(Vector2::new(3.0, 1.0), 0.0);
        assert!(c.vel_w.x > 0.0 && c.vel_w.y < 0.0, "{c:?}");
        assert!((c.vel_w.norm() - 1.0).abs() < 1e-12);
        // Mirror: right of the path → steered left.
        let mut t = straight();
        let c = t.command(Vector2::new(3.0, -1.0), 0.0);
        assert!(c.vel_w.y > 0.0, "{c:?}");
    }

    #[test]
    fn sign_the_turn_rate_turns_the_formation_towards_the_path_heading_and_saturates() {
        // Path heading 0. A formation heading −30° must be turned counter-clockwise (u_wfz > 0),
        // one at +30° clockwise; at 90° off the command is the 0.6 rad/s cap.
        for (psi, sign) in [(-0.5, 1.0), (0.5, -1.0)] {
            let mut t = straight();
            let c = t.command(Vector2::new(3.0, 0.0), psi);
            assert!(
                c.turn * sign > 0.0 && (c.turn.abs() - 0.5).abs() < 1e-12,
                "{c:?}"
            );
        }
        let mut t = straight();
        let c = t.command(Vector2::new(3.0, 0.0), -FRAC_PI_2);
        assert!((c.turn - 0.6).abs() < 1e-12);
    }

    #[test]
    fn sign_commands_are_phrased_in_the_commanded_frame() {
        // A world velocity +x: a formation turned +90° is commanded along its −y axis; a leader
        // facing backwards (yaw π) along its −x, with no yaw rate.
        let cmd = CourseCommand {
            vel_w: Vector2::new(1.0, 0.0),
            turn: 0.2,
            finished_now: false,
        };
        let u = CourseTeleop::vs_command(&cmd, FRAC_PI_2, 1.0);
        assert!(
            u.u_vfx.abs() < 1e-12 && (u.u_vfy + 1.0).abs() < 1e-12,
            "{u:?}"
        );
        assert_eq!((u.u_wfz, u.u_zf), (0.2, 1.0));
        let (v, w) = CourseTeleop::leader_command(&cmd, PI);
        assert!((v.x + 1.0).abs() < 1e-12 && v.y.abs() < 1e-12 && w == 0.0);
    }

    #[test]
    fn the_clutter_segment_sets_the_speed() {
        let p = TeleopCourseConfig {
            clutter_speed_mps: 0.5,
            ..Default::default()
        };
        let poly = vec![[5.0, -2.0], [10.0, -2.0], [10.0, 2.0], [5.0, 2.0]];
        let path = vec![Vector2::new(0.0, 0.0), Vector2::new(20.0, 0.0)];
        let mut t = CourseTeleop::new(&p, path, false, poly);
        assert!((t.command(Vector2::new(1.0, 0.0), 0.0).vel_w.norm() - 1.0).abs() < 1e-12);
        for x in [2.0, 3.0, 4.0, 5.0, 6.0] {
            let _ = t.command(Vector2::new(x, 0.0), 0.0);
        }
        assert!((t.command(Vector2::new(6.5, 0.0), 0.0).vel_w.norm() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn a_closed_course_is_not_short_cut_to_its_end() {
        // A square loop back to its start: at the start the progress stays near 0 (the end,
        // at the same place, is outside the search window), so the command leads along the
        // first leg.
        let sq = vec![
            Vector2::new(0.0, 0.0),
            Vector2::new(10.0, 0.0),
            Vector2::new(10.0, 10.0),
            Vector2::new(0.0, 10.0),
            Vector2::new(0.0, 0.0),
        ];
        let mut t = CourseTeleop::new(&TeleopCourseConfig::default(), sq, false, Vec::new());
        let c = t.command(Vector2::new(0.0, 0.0), 0.0);
        assert!(
            t.progress().0 < 0.1 && c.vel_w.x > 0.9,
            "{:?} {c:?}",
            t.progress()
        );
    }

    #[test]
    fn a_slow_turning_point_mass_formation_completes_a_square_loop() {
        // The centre executes the broadcast in its true frame through a first-order velocity
        // lag, and turns at only a quarter of u_wfz (the printed consensus, docs/DEPARTURES.md):
        // steering the velocity by the observed heading, the operator still brings it round
        // within a lookahead of the path and to the end.
        let sq = vec![
            Vector2::new(0.0, 0.0),
            Vector2::new(10.0, 0.0),
            Vector2::new(10.0, 10.0),
            Vector2::new(0.0, 10.0),
            Vector2::new(0.0, 0.0),
        ];
        let p = TeleopCourseConfig::default();
        let mut t = CourseTeleop::new(&p, sq.clone(), false, Vec::new());
        let (mut c, mut v, mut psi) = (Vector2::zeros(), Vector2::zeros(), 0.0);
        let dt = 0.025;
        let mut worst = 0.0f64;
        let mut time = 0.0;
        while !t.done() && time < 120.0 {
            let cmd = t.command(c, psi);
            let u = CourseTeleop::vs_command(&cmd, psi, 1.0);
            v += (rot2(psi, &u.u_vfh()) - v) * (dt / 0.6);
            c += v * dt;
            psi = wrap_pi(psi + 0.25 * u.u_wfz * dt);
            time += dt;
            let off = Path::new(sq.clone()).project(&c, 0.0, 40.0);
            worst = worst.max((Path::new(sq.clone()).at(off).0 - c).norm());
        }
        eprintln!(
            "square loop: done {} in {time:.1} s, worst offset {worst:.2} m",
            t.done()
        );
        assert!(t.done(), "{:?}", t.progress());
        assert!(time < 60.0, "{time}");
        assert!(worst < p.lookahead_m, "{worst}");
    }

    #[test]
    fn observed_heading_is_the_rotation_of_the_designed_shape() {
        let spec = FormationSpec::from_config(&FormationConfig::default());
        for rot in [0.0, 0.7, -2.5] {
            let pts: Vec<Vector2<f64>> = spec
                .pos_f
                .iter()
                .map(|q| rot2(rot, q) + Vector2::new(3.0, -1.0))
                .collect();
            let (c, psi) = observed_pose(&spec, pts.iter().copied());
            assert!(wrap_pi(psi - rot).abs() < 1e-9, "{psi} vs {rot}");
            let cf = spec.pos_f.iter().fold(Vector2::zeros(), |a, p| a + p) / 4.0;
            assert!((c - (rot2(rot, &cf) + Vector2::new(3.0, -1.0))).norm() < 1e-9);
        }
    }

    #[test]
    fn validation_names_the_key() {
        let p = TeleopCourseConfig {
            speed_mps: 0.0,
            k_heading: -1.0,
            ..Default::default()
        };
        let keys: Vec<String> = p.issues().into_iter().map(|i| i.key).collect();
        assert_eq!(keys, ["speed_mps", "k_heading"]);
        assert!(TeleopCourseConfig::default().issues().is_empty());
    }
}
