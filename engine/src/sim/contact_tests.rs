//! Contacts with a consequence (issue 23, docs/MODEL.md §9 "Contacts"): solid UAV–UAV contacts,
//! the impact speed, and crashes. Sign and behaviour tests of each new law.

use super::Simulation;
use crate::config::ScenarioConfig;
use crate::control::formation::StartKind;
use crate::control::steering::{LostLeaderTrigger, SteeringMode};
use crate::sim::timeline::{Command, TimelineEvent};
use crate::world::{ContactModel, Obstacle, UavContact};
use nalgebra::Vector3;

/// Two UAVs (ideal sensor) with nothing scheduled: they sit motors-off, so only the contact
/// laws and gravity act once they are placed.
fn two_uavs(uav_contact: UavContact, contact: ContactModel, v_c: f64) -> Simulation {
    let mut cfg = ScenarioConfig::default();
    cfg.formation.n_uav = 2;
    cfg.formation.start = StartKind::Formation;
    cfg.course.uav_contact = uav_contact;
    cfg.course.contact = contact;
    cfg.course.crash_speed_mps = v_c;
    cfg.timeline.clear();
    Simulation::new(&cfg, 1).unwrap()
}

/// Head-on at 1 m/s each (2 m/s closing), 0.7 m apart at 2 m height; steps 0.5 s (passing
/// UAVs cross at 0.35 s) and returns the closest centre distance seen after each step.
fn head_on(sim: &mut Simulation) -> f64 {
    sim.place_moving(0, Vector3::new(0.0, 0.0, 2.0), Vector3::new(1.0, 0.0, 0.0));
    sim.place_moving(1, Vector3::new(0.7, 0.0, 2.0), Vector3::new(-1.0, 0.0, 0.0));
    let mut dmin = f64::INFINITY;
    for _ in 0..20 {
        sim.step().unwrap();
        dmin = dmin.min((sim.states[1].pos_w - sim.states[0].pos_w).norm());
    }
    dmin
}

#[test]
fn solid_uavs_do_not_pass_through_each_other_and_lose_their_closing_speed() {
    let mut sim = two_uavs(UavContact::Solid, ContactModel::Slide, 1.0);
    let dmin = head_on(&mut sim);
    let r2 = 2.0 * sim.cfg.course.body_radius_m;
    assert!(dmin >= r2 - 1e-9, "closest {dmin} < {r2}");
    // Perfectly inelastic along the line of centres: no closing speed left, and no bounce.
    let v_rel = sim.states[1].vel_w.x - sim.states[0].vel_w.x;
    assert!(v_rel.abs() < 1e-6, "relative normal velocity {v_rel}");
    assert_eq!(sim.uav_contacts(), 1);
    assert_eq!(sim.crashes(), 0, "slide never crashes");
    assert!(!sim.events.iter().any(|e| e.what == "crash"));
}

#[test]
fn the_impact_speed_of_a_uav_uav_onset_is_the_closing_speed() {
    let mut sim = two_uavs(UavContact::Solid, ContactModel::Slide, 1.0);
    sim.place_moving(0, Vector3::new(0.0, 0.0, 2.0), Vector3::new(1.0, 0.0, 0.0));
    sim.place_moving(1, Vector3::new(0.7, 0.0, 2.0), Vector3::new(-1.0, 0.0, 0.0));
    let mut speeds = Vec::new();
    for _ in 0..20 {
        sim.step().unwrap();
        speeds.extend(
            sim.contact_onsets()
                .iter()
                .map(|c| (c.uav, c.other, c.speed_mps)),
        );
    }
    assert_eq!(speeds.len(), 2, "one onset per UAV: {speeds:?}");
    for (u, o, v) in speeds {
        assert_eq!(o, Some(1 - u));
        // 2 m/s closing, less the little the body drag took on the way.
        assert!(v > 1.9 && v <= 2.0, "impact speed {v}");
    }
}

#[test]
fn passing_uavs_go_through_each_other_uncounted_by_the_physics() {
    let mut sim = two_uavs(UavContact::Pass, ContactModel::Crash, 0.1);
    let dmin = head_on(&mut sim);
    assert!(dmin < 0.2, "they pass through: closest {dmin}");
    assert_eq!(sim.uav_contacts(), 0);
    assert_eq!(sim.crashes(), 0, "no physical contact, no crash");
}

#[test]
fn a_uav_uav_impact_faster_than_the_crash_speed_crashes_both_and_slower_crashes_none() {
    let mut fast = two_uavs(UavContact::Solid, ContactModel::Crash, 1.5);
    head_on(&mut fast);
    assert_eq!(fast.crashes(), 2, "2 m/s closing > 1.5 m/s");
    assert!(fast.crashed(0) && fast.crashed(1));
    assert!(!fast.detectable(0, 1) && !fast.detectable(1, 0));
    let mut slow = two_uavs(UavContact::Solid, ContactModel::Crash, 2.5);
    head_on(&mut slow);
    assert_eq!(slow.crashes(), 0, "2 m/s closing < 2.5 m/s");
    assert!(slow.detectable(0, 1));
}

/// One UAV flying at `v` m/s (+x) into a wall at x = 1, the other hovering far off its path.
fn into_wall(v: f64, v_c: f64) -> Simulation {
    let mut cfg = ScenarioConfig::default();
    cfg.formation.n_uav = 2;
    cfg.formation.start = StartKind::Formation;
    cfg.course.contact = ContactModel::Crash;
    cfg.course.crash_speed_mps = v_c;
    cfg.course.obstacles = vec![Obstacle::Wall {
        from: [1.0, -3.0],
        to: [1.0, 3.0],
        thickness_m: 0.1,
        height_m: 3.0,
    }];
    cfg.timeline.clear();
    let mut sim = Simulation::new(&cfg, 1).unwrap();
    sim.place_moving(0, Vector3::new(0.5, 0.0, 2.0), Vector3::new(v, 0.0, 0.0));
    sim.place_moving(1, Vector3::new(-1.0, 0.0, 2.0), Vector3::zeros());
    sim
}

#[test]
fn an_obstacle_impact_faster_than_the_crash_speed_crashes_the_uav_which_falls_and_stays() {
    let mut sim = into_wall(2.0, 1.0);
    for _ in 0..10 {
        sim.step().unwrap();
    }
    assert!(sim.crashed(0) && !sim.crashed(1));
    assert_eq!(sim.crashes(), 1);
    assert_eq!(sim.obstacle_contacts(), 1);
    assert!(sim.vehicles[0].motors_off);
    assert!(
        !sim.detectable(1, 0) && !sim.detectable(0, 1),
        "its neighbour loses it"
    );
    // It falls to the floor and stays where it lands, against the wall.
    for _ in 0..160 {
        sim.step().unwrap();
    }
    let landed = sim.states[0].pos_w;
    assert!(landed.z.abs() < 0.02, "on the floor: {landed}");
    assert!(landed.x <= 1.0 - 0.05 - sim.cfg.course.body_radius_m + 1e-6);
    for _ in 0..40 {
        sim.step().unwrap();
    }
    assert!((sim.states[0].pos_w - landed).norm() < 1e-3, "it stays");
    assert_eq!(sim.crashes(), 1, "crashed once");
    assert!(sim.events.iter().filter(|e| e.what == "crash").count() == 1);
}

#[test]
fn an_obstacle_impact_slower_than_the_crash_speed_slides_on() {
    let mut sim = into_wall(0.5, 1.0);
    for _ in 0..20 {
        sim.step().unwrap();
    }
    assert_eq!(sim.obstacle_contacts(), 1, "it touched the wall");
    assert_eq!(sim.crashes(), 0);
    assert!(!sim.crashed(0));
    assert!(sim.detectable(1, 0));
}

/// Six UAVs, hierarchical leader-follower on the arrowhead, flying (take-off, operate,
/// formation) from their designed positions for `t_fly` s.
fn lf_hierarchy(trigger: LostLeaderTrigger) -> Simulation {
    let mut cfg = ScenarioConfig::default();
    cfg.formation.n_uav = 6;
    cfg.formation.shape = crate::config::Shape::Lattice;
    cfg.formation.edge_m = 1.7;
    cfg.formation.graph = crate::config::GraphKind::Nearest;
    cfg.formation.start = StartKind::Formation;
    cfg.steering.mode = SteeringMode::LeaderFollower;
    cfg.steering.hierarchy = true;
    cfg.steering.lost_leader_trigger = trigger;
    cfg.timeline = vec![
        TimelineEvent::at(0.0, Command::FormationConfig),
        TimelineEvent::at(0.0, Command::Takeoff),
        TimelineEvent::at(3.0, Command::Operate),
        TimelineEvent::at(3.0, Command::Formation),
    ];
    let mut sim = Simulation::new(&cfg, 2).unwrap();
    while sim.t_s() < 10.0 {
        sim.step().unwrap();
    }
    sim
}

#[test]
fn the_printed_trigger_hovers_a_follower_that_lost_one_of_two_leaders_and_ours_does_not() {
    // A follower with two upstream neighbours, and one of them.
    let probe = lf_hierarchy(LostLeaderTrigger::Any);
    let (f, lost) = (0..6)
        .find_map(|i| (probe.upstream[i].len() >= 2).then(|| (i, probe.upstream[i][0])))
        .expect("the 6-UAV arrowhead has a follower with two leaders");
    for (trigger, expect) in [
        (LostLeaderTrigger::Any, true),
        (LostLeaderTrigger::All, false),
    ] {
        let mut sim = lf_hierarchy(trigger);
        assert!(
            !sim.vehicles[f].leader_lost,
            "{trigger:?}: flying normally first"
        );
        // Hold the one leader 100 m away (lost to the follower) for 2 s.
        let far = Vector3::new(100.0, 100.0, 1.0);
        for _ in 0..80 {
            sim.place_moving(lost, far, Vector3::zeros());
            sim.step().unwrap();
        }
        assert_eq!(
            sim.vehicles[f].leader_lost, expect,
            "{trigger:?}: follower {f} lost leader {lost} of {:?}",
            sim.upstream[f]
        );
    }
}
