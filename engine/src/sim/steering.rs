//! The steering layer at run time (§5.2.2): the driver that produces the formation's motion
//! command — the script's `fgoto`/`vgoto` alone, the external system (Algorithm 2), a scripted
//! teleoperator or the closed-loop random-points teleoperator — and the command link(s) that carry
//! it to the UAVs: one per UAV for the virtual structure's broadcast, the leader's for
//! leader-follower.
//!
//! The drivers stand outside the formation: the external system sees the true formation centre
//! plus its measurement noise (and, for leader-follower, the leader's pose, as a teleoperator
//! watching would). Nothing here reaches a UAV except through its link.

use super::SimEvent;
use super::vehicle::Vehicle;
use crate::control::formation::FormationSpec;
use crate::control::steering::external::course_teleop::{CoursePath, CourseTeleop, observed_pose};
use crate::control::steering::external::estimator::{noisy_centre, watched_heading};
use crate::control::steering::external::link::CommandLink;
use crate::control::steering::external::teleop::{
    PointsEvent, PointsTeleop, Teleop, TeleopSegment,
};
use crate::control::steering::external::{ExternalConfig, ExternalSystem};
use crate::control::steering::virtual_structure::VsCommand;
use crate::control::steering::{Driver, SteeringConfig, SteeringMode};
use crate::dynamics::QuadState;
use crate::math::{rot2, wrap_pi, yaw};
use crate::rng::{ChaCha8Rng, Purpose, WORLD, stream};
use crate::world::CourseConfig;
use nalgebra::Vector3;

/// Who produces the formation's motion command (`steering.driver`).
#[derive(Clone, Debug)]
pub(super) enum SteeringDriver {
    /// `timeline`: only the script's `fgoto` (virtual structure) and `vgoto` commands steer.
    Timeline,
    /// The external system watching the formation (Algorithm 2).
    External(Box<ExternalDriver>),
    /// A scripted teleoperator (`teleop`, or `random_points` open loop).
    Script(Teleop),
    /// The closed-loop random-points teleoperator (leader-follower with `closed_loop`).
    Points(PointsTeleop),
    /// The Scenario 2 teleoperator, closed loop on the course (`teleop_course`).
    Course(Box<CourseTeleop>),
}

/// The external system with what it needs to measure the formation centre.
#[derive(Clone, Debug)]
pub(super) struct ExternalDriver {
    /// Its estimator and switching law.
    system: ExternalSystem,
    /// Its parameters (the centre measurement's noise).
    params: ExternalConfig,
    /// The centre-measurement noise stream.
    rng: ChaCha8Rng,
}

/// The leader-follower command link: the leader's `vgoto` (velocity in its flying frame, yaw
/// rate) with its loss stream.
#[derive(Clone, Debug)]
struct LeaderLink {
    leader: usize,
    link: CommandLink<(Vector3<f64>, f64)>,
    rng: ChaCha8Rng,
}

/// The command link(s) from the driver to the UAVs (`steering.mode`), each with its loss stream.
#[derive(Clone, Debug)]
enum Links {
    /// Virtual structure: the formation command (u_vfx, u_vfy, u_zf, u_wfz) to every UAV.
    Broadcast(Vec<(CommandLink<VsCommand>, ChaCha8Rng)>),
    /// Leader-follower: the leader's `vgoto`.
    Leader(Box<LeaderLink>),
}

/// The steering layer of one run.
#[derive(Clone, Debug)]
pub(super) struct Steering {
    driver: SteeringDriver,
    links: Links,
    /// When the driver started (the `steer` command).
    started_s: Option<f64>,
    /// When the first `steer` command came.
    first_started_s: Option<f64>,
    /// The broadcast formation motion command (u_vfx, u_vfy, u_zf, u_wfz) of `fgoto`.
    fgoto: [f64; 4],
    /// What the last control period commanded the formation, before the link(s): horizontal
    /// speed \[m/s\] and turn rate \[rad/s\] (read by the follow metrics only, never fed back).
    commanded: (f64, f64),
}

impl Steering {
    /// The driver and links of `st` for `spec`'s `n` UAVs; a random-points script draws its
    /// points from `world` (the world stream, after the start positions); the course
    /// teleoperator takes its path and its `clutter` segment from `course`.
    pub(super) fn new(
        st: &SteeringConfig,
        course: &CourseConfig,
        spec: &FormationSpec,
        n: usize,
        seed: u64,
        world: &mut ChaCha8Rng,
    ) -> Self {
        let lf = st.mode == SteeringMode::LeaderFollower;
        let l = spec.leader;
        let driver = match st.driver {
            Driver::Timeline => SteeringDriver::Timeline,
            Driver::External => SteeringDriver::External(Box::new(ExternalDriver {
                system: if lf {
                    ExternalSystem::new_leader(
                        &st.external,
                        st.goals.clone(),
                        spec.pos_f[l],
                        spec.yaw_f[l],
                    )
                } else {
                    ExternalSystem::new(&st.external, st.goals.clone())
                },
                params: st.external.clone(),
                rng: stream(seed, WORLD, Purpose::Steering),
            })),
            Driver::Teleop => {
                let leader_script = lf && !st.leader_full_script && !st.teleop_leader.is_empty();
                let script = if leader_script {
                    &st.teleop_leader
                } else {
                    &st.teleop
                };
                SteeringDriver::Script(Teleop::new(edge_speed_capped(
                    script,
                    spec,
                    st.max_edge_speed_mps,
                )))
            }
            Driver::RandomPoints => {
                let r = &st.random_points;
                let (tp, pts) =
                    Teleop::random_points(world, r.n, r.half_extent_m, r.speed_mps, 0.0, r.pause_s);
                if lf && r.closed_loop {
                    SteeringDriver::Points(PointsTeleop::new(pts, r.speed_mps, r.pause_s, r.tol_m))
                } else {
                    SteeringDriver::Script(tp)
                }
            }
            Driver::TeleopCourse => {
                let tc = &st.teleop_course;
                let (path, from_start) = match tc.path {
                    CoursePath::Course => (
                        course
                            .scenario2
                            .as_ref()
                            .map(|s2| s2.centreline())
                            .unwrap_or_default(),
                        false,
                    ),
                    CoursePath::Goals => (st.goals.iter().map(|g| g.pos()).collect(), true),
                };
                let clutter = course.segment_polygon("clutter").unwrap_or_default();
                SteeringDriver::Course(Box::new(CourseTeleop::new(tc, path, from_start, clutter)))
            }
        };
        let link_rng = |i: usize| stream(seed, i as u32, Purpose::Steering);
        let links = if lf {
            Links::Leader(Box::new(LeaderLink {
                leader: l,
                link: CommandLink::new(&st.link),
                rng: link_rng(l),
            }))
        } else {
            Links::Broadcast(
                (0..n)
                    .map(|i| (CommandLink::new(&st.link), link_rng(i)))
                    .collect(),
            )
        };
        Self {
            driver,
            links,
            started_s: None,
            first_started_s: None,
            fgoto: [0.0, 0.0, spec.height_m, 0.0],
            commanded: (0.0, 0.0),
        }
    }

    /// The `steer` command: the driver starts at `t`.
    pub(super) fn start(&mut self, t: f64) {
        self.started_s = Some(t);
        self.first_started_s.get_or_insert(t);
    }

    /// When the first `steer` command came.
    pub(super) fn first_started_s(&self) -> Option<f64> {
        self.first_started_s
    }

    /// The course teleoperator's path point at the formation's largest progress, when it drives.
    pub(super) fn course_progress_point(&self) -> Option<nalgebra::Vector2<f64>> {
        match &self.driver {
            SteeringDriver::Course(ct) => Some(ct.progress_point()),
            _ => None,
        }
    }

    /// The `fgoto` command (and `formation_config`'s reset): the broadcast formation motion
    /// command (u_vfx, u_vfy, u_zf, u_wfz).
    pub(super) fn set_fgoto(&mut self, u: [f64; 4]) {
        self.fgoto = u;
    }

    /// The external system, when it drives.
    pub(super) fn external(&self) -> Option<&ExternalSystem> {
        match &self.driver {
            SteeringDriver::External(ext) => Some(&ext.system),
            _ => None,
        }
    }

    /// The closed-loop random-points driver's points (relative to the leader's start), if it
    /// runs.
    pub(super) fn leader_points(&self) -> Option<&[nalgebra::Vector2<f64>]> {
        match &self.driver {
            SteeringDriver::Points(p) => Some(p.points()),
            _ => None,
        }
    }

    /// What the last control period commanded the formation, before the link(s): the virtual
    /// structure's broadcast (|(u_vfx, u_vfy)|, u_wfz) (§5.2.2), or the leader's `vgoto`
    /// (|v_l| horizontal, yaw rate) for leader-follower — \[m/s\], \[rad/s\].
    pub(super) fn commanded(&self) -> (f64, f64) {
        self.commanded
    }

    /// One control period at `t`: the driver's command through the link(s) into the UAVs'
    /// `vs_cmd` (virtual structure) or the leader's `vgoto` (leader-follower, once started).
    pub(super) fn steer(
        &mut self,
        t: f64,
        dt: f64,
        states: &[QuadState],
        spec: &FormationSpec,
        vehicles: &mut [Vehicle],
        events: &mut Vec<SimEvent>,
    ) {
        let rel_t = self.started_s.map(|t0| t - t0);
        let fg = self.fgoto;
        match &mut self.links {
            Links::Broadcast(links) => {
                let cmd = match (rel_t, &mut self.driver) {
                    (Some(_), SteeringDriver::External(ext)) => {
                        let meas = noisy_centre(&ext.params, &true_centre(states), &mut ext.rng);
                        Some(ext.system.step(t, Some(meas), dt))
                    }
                    (Some(tr), SteeringDriver::Script(tp)) => {
                        Some(tp.vs_command(tr, spec.height_m))
                    }
                    (Some(_), SteeringDriver::Course(ct)) => {
                        let (c, psi_f) = observed_pose(spec, states.iter().map(|s| s.pos_w.xy()));
                        let cmd = ct.command(c, psi_f);
                        if cmd.finished_now {
                            events.push(course_done(t, spec.leader));
                        }
                        Some(CourseTeleop::vs_command(&cmd, psi_f, spec.height_m))
                    }
                    _ => None,
                }
                .unwrap_or(VsCommand {
                    u_vfx: fg[0],
                    u_vfy: fg[1],
                    u_zf: fg[2],
                    u_wfz: fg[3],
                });
                self.commanded = (cmd.u_vfh().norm(), cmd.u_wfz);
                for ((link, rng), v) in links.iter_mut().zip(vehicles.iter_mut()) {
                    link.send(t, cmd, rng);
                    // A dead link holds the formation in place (the thesis's worst case, §7.2.3,
                    // L10299).
                    v.vs_cmd = link.receive(t).unwrap_or(VsCommand::hold(fg[2]));
                }
            }
            Links::Leader(ll) => {
                let l = ll.leader;
                // Until the driver starts (and under the timeline driver) the script's `vgoto`
                // is the leader's, hence the formation's, command.
                self.commanded = (vehicles[l].vgoto_l.xy().norm(), vehicles[l].vgoto_yaw_rate);
                let Some(tr) = rel_t else { return };
                let s = &states[l];
                let cmd = match &mut self.driver {
                    SteeringDriver::External(ext) => {
                        let meas = noisy_centre(&ext.params, &true_centre(states), &mut ext.rng);
                        Some(
                            ext.system
                                .step_leader(t, s.pos_w, yaw(&s.q_wb), Some(meas), dt),
                        )
                    }
                    SteeringDriver::Points(pt) => {
                        let (v, ev) = pt.command(t, s.pos_w.xy(), yaw(&s.q_wb));
                        if let Some(e) = ev {
                            events.push(SimEvent {
                                t_s: t,
                                uav: l,
                                what: match e {
                                    PointsEvent::Reached(k) => format!("point_reached {k}"),
                                    PointsEvent::Leaving(k) => format!("point_leaving {k}"),
                                },
                            });
                        }
                        Some((v, 0.0))
                    }
                    // The script is written in the formation frame ("away from the formation",
                    // §7.2.4, L10506); the teleoperator, watching the formation and the leader,
                    // turns it into the leader's flying frame: v_l = R(ψ̂_f − ψ_l) v_F. (Reading it
                    // as the leader's own frame sent the leader *into* the formation: with aperture
                    // control the front UAV faces its neighbours, backwards.)
                    SteeringDriver::Script(tp) => {
                        let (v, w) = tp.command(tr);
                        let psi_l = yaw(&s.q_wb);
                        let psi_f = watched_heading(
                            Some(true_centre(states).xy()),
                            s.pos_w.xy(),
                            spec.pos_f[l],
                            wrap_pi(psi_l - spec.yaw_f[l]),
                        );
                        let v_l = rot2(psi_f - psi_l, &v);
                        Some((Vector3::new(v_l.x, v_l.y, 0.0), w))
                    }
                    SteeringDriver::Course(ct) => {
                        let (c, psi_f) = observed_pose(spec, states.iter().map(|s| s.pos_w.xy()));
                        let cmd = ct.command(c, psi_f);
                        if cmd.finished_now {
                            events.push(course_done(t, l));
                        }
                        let (v, w) = CourseTeleop::leader_command(&cmd, yaw(&s.q_wb));
                        Some((Vector3::new(v.x, v.y, 0.0), w))
                    }
                    SteeringDriver::Timeline => None,
                };
                if let Some(c) = cmd {
                    self.commanded = (c.0.xy().norm(), c.1);
                    ll.link.send(t, c, &mut ll.rng);
                    let (v, w) = ll.link.receive(t).unwrap_or((Vector3::zeros(), 0.0));
                    vehicles[l].vgoto_l = v;
                    vehicles[l].vgoto_yaw_rate = w;
                }
            }
        }
    }
}

/// The true formation centre: what the external system measures (plus its noise) and what a
/// teleoperator watching sees.
fn true_centre(states: &[QuadState]) -> Vector3<f64> {
    states.iter().fold(Vector3::zeros(), |a, s| a + s.pos_w) / states.len() as f64
}

/// The event of the course teleoperator reaching the end of its path.
fn course_done(t: f64, uav: usize) -> SimEvent {
    SimEvent {
        t_s: t,
        uav,
        what: "course_done".into(),
    }
}

/// `script` with every rotation capped so the formation's edge moves at most `max_edge_mps`
/// (`steering.max_edge_speed_mps`): |ω| ≤ v_max / R, R the desired shape's extent (largest
/// distance from its centre, about which Eq 5.24 turns the virtual structure; the same R in
/// leader-follower, so one cap means one script whatever the mode). Translations are
/// unchanged; None leaves the script as written.
fn edge_speed_capped(
    script: &[TeleopSegment],
    spec: &FormationSpec,
    max_edge_mps: Option<f64>,
) -> Vec<TeleopSegment> {
    let Some(v_max) = max_edge_mps else {
        return script.to_vec();
    };
    let extent = spec.pos_f.iter().map(|p| p.norm()).fold(0.0, f64::max);
    let w_max = if extent > 1e-9 {
        v_max / extent
    } else {
        f64::INFINITY
    };
    script
        .iter()
        .map(|s| TeleopSegment {
            yaw_rate: s.yaw_rate.clamp(-w_max, w_max),
            ..*s
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::formation::{FormationConfig, GraphKind, Shape};

    fn lattice(n: usize) -> FormationSpec {
        FormationSpec::from_config(&FormationConfig {
            n_uav: n,
            shape: Shape::Lattice,
            graph: GraphKind::Nearest,
            edge_m: 1.7,
            ..Default::default()
        })
    }

    fn turn(w: f64) -> Vec<TeleopSegment> {
        vec![TeleopSegment {
            t_start_s: 0.0,
            duration_s: 5.0,
            vx: 1.0,
            vy: 0.0,
            yaw_rate: w,
        }]
    }

    /// Scenario 1's 0.6 rad/s is kept at the thesis's sizes under a 1.2 m/s edge cap and cut on
    /// a 100-UAV arrowhead so its edge moves at the cap; signs and translations kept.
    #[test]
    fn the_edge_speed_cap_scales_rotations_with_the_formation() {
        for n in 2..=6 {
            let s = edge_speed_capped(&turn(-0.6), &lattice(n), Some(1.2));
            assert_eq!(s, turn(-0.6), "N = {n}");
        }
        let big = lattice(100);
        let extent = big.pos_f.iter().map(|p| p.norm()).fold(0.0, f64::max);
        for w in [0.6, -0.6] {
            let s = edge_speed_capped(&turn(w), &big, Some(1.0));
            assert!((s[0].yaw_rate.abs() * extent - 1.0).abs() < 1e-9);
            assert_eq!(s[0].yaw_rate.signum(), w.signum());
            assert_eq!(s[0].vx, 1.0);
        }
        assert_eq!(edge_speed_capped(&turn(0.6), &big, None), turn(0.6));
    }

    /// Why the large-N runs use `centre_estimate = "exact"`: on a 100-UAV hexagonal patch at its
    /// desired shape, Eq 5.29's mean of the measured neighbours is a local centroid (zero for an
    /// interior UAV, so a commanded rotation would not move it), while the known-offset estimate
    /// is the true offset to the formation centre for every UAV.
    #[test]
    fn at_large_n_only_the_known_offset_centre_estimate_finds_the_centre() {
        use crate::control::formation::NeighbourEstimate;
        use crate::control::steering::CentreEstimate;
        use crate::control::steering::virtual_structure::interpret_full;
        let s = FormationSpec::from_config(&FormationConfig {
            n_uav: 100,
            shape: Shape::Hexagon,
            graph: GraphKind::Nearest,
            edge_m: 1.7,
            ..Default::default()
        });
        let cmd = VsCommand {
            u_wfz: 0.1,
            ..VsCommand::hold(1.0)
        };
        let (mut worst_exact, mut interior_printed) = (0.0f64, 0.0f64);
        for i in 0..s.n() {
            // Exact measurements at the desired shape, UAV i facing the formation's x axis.
            let nbrs: Vec<NeighbourEstimate> = s.neighbours[i]
                .iter()
                .map(|&j| {
                    let d = s.pos_f[j] - s.pos_f[i];
                    NeighbourEstimate {
                        id: j,
                        rel_pos_l: Vector3::new(d.x, d.y, 0.0),
                        rel_vel_l: Vector3::zeros(),
                        rel_yaw: 0.0,
                        weight: 1.0,
                    }
                })
                .collect();
            let truth = -s.pos_f[i];
            let ex = interpret_full(&s, i, &nbrs, &cmd, CentreEstimate::Exact, true);
            worst_exact = worst_exact.max((ex.centre_l - truth).norm());
            if nbrs.len() == 6 && truth.norm() > 5.0 {
                let pr = interpret_full(&s, i, &nbrs, &cmd, CentreEstimate::Printed, true);
                interior_printed = interior_printed.max(pr.centre_l.norm());
                // The rotation term u_wfz I_z × (x_i − c) vanishes with the printed estimate.
                assert!(pr.v_h_d_l.norm() < 1e-9, "UAV {i}: {:?}", pr.v_h_d_l);
                assert!((ex.v_h_d_l.norm() - 0.1 * truth.norm()).abs() < 1e-9);
            }
        }
        assert!(worst_exact < 1e-9, "{worst_exact}");
        assert!(interior_printed < 1e-9, "{interior_printed}");
    }
}
