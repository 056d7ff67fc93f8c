//! The `--quick` form of the Scenario 2 sensitivity study and the contact sweeps (issue 23,
//! docs/SCENARIO2-CONTACTS.md): every `sweeps/s724_sensitivity_*.toml`, `s724_contact.toml` and
//! `s724_crash_curve.toml` plans (every swept key resolves and validates), asks for the spec's 40
//! seeds (the contact curve's extra speeds 20), and every cell flies the first 15 s of the course
//! on one seed without diverging. No M2 is read from it: the study itself runs outside CI.

use std::path::{Path, PathBuf};

use experiments::record::RunStatus;
use experiments::runner::{RunOptions, run_scenario};
use experiments::sweep::plan::SweepPlan;

fn sweeps() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../sweeps");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy().to_string();
            n.starts_with("s724_sensitivity_")
                || n == "s724_contact.toml"
                || n == "s724_crash_curve.toml"
        })
        .collect();
    v.sort();
    v
}

#[test]
fn every_sensitivity_and_contact_cell_plans_and_flies_quickly() {
    let files = sweeps();
    assert!(files.len() >= 20, "{files:?}");
    let mut cells = 0;
    for f in &files {
        let plan = SweepPlan::load(f, &["sim.duration_s=15".to_string()])
            .unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let want = if plan.name == "s724_crash_curve" {
            20
        } else {
            40
        };
        assert_eq!(plan.seeds.len(), want, "{}", plan.name);
        assert!(
            plan.axes.iter().any(|a| a.key == "steering.mode"),
            "{}: both modes",
            plan.name
        );
        for c in &plan.cells {
            let r = run_scenario(&c.cfg, 0, &RunOptions::default());
            let row = r.run.unwrap();
            assert_eq!(row.status, RunStatus::Ok, "{}: {:?}", plan.name, c.swept);
            assert_eq!(row.sim_time_s, 15.0);
            cells += 1;
        }
    }
    assert!(cells >= 80, "{cells} cells");
}

const S724_2: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/s724_scenario2.toml");

fn s2_run(sets: &[&str], seed: u64) -> experiments::record::RunRecord {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let (cfg, _) = experiments::scenario::load_scenario(Path::new(S724_2), &sets).unwrap();
    run_scenario(&cfg, seed, &RunOptions::default())
}

/// A crash (here forced by a low crash speed) breaks the formation under both rules, for good,
/// and ends the thesis window of M1: no broken-formation distances enter it.
#[test]
fn a_crash_breaks_the_formation_under_both_rules_and_closes_the_thesis_window() {
    let rec = s2_run(
        &[
            "steering.mode=virtual_structure",
            "course.contact=crash",
            "course.crash_speed_mps=0.3",
            "sim.duration_s=90",
        ],
        0,
    );
    let r = rec.run.unwrap();
    assert_eq!(r.status, RunStatus::Ok);
    assert!(r.crashes >= 1, "{} crashes", r.crashes);
    assert!(r.broke_edge && r.broke_law && r.m2_fail_edge && r.m2_fail_law);
    assert!(r.m2_fail && !r.recovered, "a crash is never recovered");
    assert!(r.m1_steer_samples > 0 && r.m1_steer_samples < r.m1_samples);
    // The window stops before the crash: its maximum stays a formation's, not a fallen UAV's.
    assert!(r.m1_steer_max_m.unwrap() < 3.0, "{:?}", r.m1_steer_max_m);
    assert!(r.m1_max_m > r.m1_steer_max_m.unwrap());
    assert!(r.break_segment.is_some());
    // Every onset's impact speed is listed, and at least one exceeded the crash speed.
    let speeds: Vec<f64> = r
        .contact_speeds_mps
        .unwrap()
        .split(';')
        .map(|x| x.parse().unwrap())
        .collect();
    assert!(speeds.iter().any(|&v| v > 0.3), "{speeds:?}");
    // Under slide the same run never crashes and keeps flying.
    let slide = s2_run(
        &[
            "steering.mode=virtual_structure",
            "course.contact=slide",
            "sim.duration_s=90",
        ],
        0,
    )
    .run
    .unwrap();
    assert_eq!(slide.crashes, 0);
}

/// The segments follow the course in order (monotonic progress), and a segment's intact M1
/// never exceeds its whole M1.
#[test]
fn segments_follow_the_course_progress_and_intact_m1_is_a_subset() {
    let rec = s2_run(
        &["steering.mode=virtual_structure", "course.contact=slide"],
        1,
    );
    let mut entered: Vec<(f64, &str)> = rec
        .segments
        .iter()
        .filter(|s| s.t_enter_s.is_finite())
        .map(|s| (s.t_enter_s, s.segment.as_str()))
        .collect();
    entered.sort_by(|a, b| a.0.total_cmp(&b.0));
    let names: Vec<&str> = entered.iter().map(|e| e.1).collect();
    assert_eq!(
        names,
        [
            "start",
            "bottleneck",
            "curve1",
            "curve2",
            "clutter",
            "return"
        ]
    );
    // Monotonic progress: each segment (but `start`, which the closed loop ends in) is left
    // before the next is entered.
    for w in entered.windows(2).filter(|w| w[0].1 != "start") {
        let seg = rec.segments.iter().find(|s| s.segment == w[0].1).unwrap();
        assert!(seg.t_exit_s < w[1].0, "{} after {}", w[0].1, w[1].1);
    }
    for s in &rec.segments {
        if let Some(m) = s.m1_intact_max_m {
            assert!(m <= s.m1_max_m + 1e-12, "{s:?}");
        }
    }
}
