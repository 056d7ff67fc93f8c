//! The §7.2.4 robustness and scalability study (thesis §7.2.4, L10307–10539; MODEL §9 item 4)
//! on a reduced sweep: the orderings Fig 7.20 shows, so that a change that breaks formation
//! integrity fails CI. The full sweeps (`sweeps/fig7_20_scenario{1,2}.toml`) and the report
//! beside the thesis come from `formation reproduce`; these tests run the same scenarios, fewer
//! seeds and cells.
//!
//! Every bound is stated once, in [`bounds`], with why it is what it is.

use std::sync::OnceLock;

use engine::config::ScenarioConfig;
use experiments::record::RunRow;
use experiments::runner::{RunOptions, run_scenario};
use formation_tests::load_scenario;
use rayon::prelude::*;

/// The bounds of this file.
mod bounds {
    /// Scenario 1 cells: every N of Fig 7.20a, the two ψ_b of the issue (0° and the ±10° of
    /// Scenario 2).
    pub const S1_N: [usize; 5] = [2, 3, 4, 5, 6];
    /// ψ_b values [deg].
    pub const S1_PSI_DEG: [f64; 2] = [0.0, 10.0];
    /// Seeds per Scenario 1 cell and mode. Cells differing only in ψ_b or mode see the same
    /// noise (CONTRACT "Determinism": streams from the seed), so the comparisons are paired and
    /// two seeds already separate orderings that hold by a margin.
    pub const S1_SEEDS: u64 = 2;
    /// VS must beat LF in a cell by at least this factor of LF's M1 (mean over seeds of the
    /// pooled instantaneous M1): the thesis calls VS's advantage clear "regardless of the number
    /// of UAVs or the uncertainty profile" (L10503); 10 % keeps a tie or noise from passing.
    pub const S1_VS_MARGIN: f64 = 0.10;
    /// Scenario 2 seeds per mode: M2 is a proportion, and the assertion is an ordering plus
    /// M2(LF) > 0; the thesis's 41.5 % LF failures make ≥ 1 failure in 6 runs likely
    /// (1 − 0.585⁶ = 96 %) even if our model were as good as the thesis's.
    pub const S2_SEEDS: u64 = 6;
}

fn run(cfg: &ScenarioConfig, seed: u64) -> RunRow {
    let rec = run_scenario(cfg, seed, &RunOptions::default());
    let row = rec.run.expect("a formation run writes a runs row");
    assert_eq!(
        row.status.as_str(),
        "ok",
        "{} seed {seed}: {:?}",
        cfg.name,
        row.error
    );
    row
}

/// (N, ψ_b, mode, seed) → the run's row, for the reduced Scenario 1 sweep (computed once for
/// the tests that share it).
fn scenario1() -> &'static Vec<(usize, f64, &'static str, RunRow)> {
    static RUNS: OnceLock<Vec<(usize, f64, &'static str, RunRow)>> = OnceLock::new();
    RUNS.get_or_init(|| {
        let mut plan = Vec::new();
        for n in bounds::S1_N {
            for psi in bounds::S1_PSI_DEG {
                for mode in ["leader_follower", "virtual_structure"] {
                    for seed in 0..bounds::S1_SEEDS {
                        plan.push((n, psi, mode, seed));
                    }
                }
            }
        }
        plan.par_iter()
            .map(|&(n, psi, mode, seed)| {
                let cfg = load_scenario(
                    "s724_scenario1",
                    &[
                        &format!("formation.n_uav={n}"),
                        &format!("uncertainty.psi_b_deg={psi}"),
                        &format!("steering.mode={mode}"),
                    ],
                );
                (n, psi, mode, run(&cfg, seed))
            })
            .collect()
    })
}

fn mean_m1(n: usize, psi: f64, mode: &str) -> f64 {
    let v: Vec<f64> = scenario1()
        .iter()
        .filter(|r| r.0 == n && r.1 == psi && r.2 == mode)
        .map(|r| r.3.m1_mean_m)
        .collect();
    assert!(!v.is_empty());
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn scenario1_virtual_structure_keeps_lower_m1_than_leader_follower_for_every_n() {
    // The thesis's laws (the shipped scenario: no ω_f × x_ij consensus term, docs/DEPARTURES.md).
    // Measured, seeds 0–1: VS 0.015–0.089 m against LF 0.139–0.378 m. With the printed consensus
    // the structure turns at a fraction of u_wfz, which lowers VS's M1 (N = 4, seed 1: 0.117 m
    // with the term, 0.042 m without), so this ordering says nothing about following the
    // command.
    let mut report = Vec::new();
    for n in bounds::S1_N {
        for psi in bounds::S1_PSI_DEG {
            let lf = mean_m1(n, psi, "leader_follower");
            let vs = mean_m1(n, psi, "virtual_structure");
            report.push(format!("N={n} ψ_b={psi}: LF {lf:.3} m, VS {vs:.3} m"));
            assert!(
                vs < (1.0 - bounds::S1_VS_MARGIN) * lf,
                "Fig 7.20a: VS must keep M1 clearly below LF at N={n}, ψ_b={psi}°: \
                 VS {vs:.3} m vs LF {lf:.3} m\n{}",
                report.join("\n")
            );
        }
    }
    eprintln!("{}", report.join("\n"));
}

#[test]
fn scenario1_psi_b_of_10_degrees_degrades_integrity_in_both_modes() {
    // Fig 7.20b: M1 grows with the uncertainty ψ_b. The runs of one seed differ only in ψ_b,
    // so the difference is the bias's own effect; averaged over N per mode.
    for mode in ["leader_follower", "virtual_structure"] {
        let avg = |psi: f64| {
            bounds::S1_N
                .iter()
                .map(|&n| mean_m1(n, psi, mode))
                .sum::<f64>()
                / bounds::S1_N.len() as f64
        };
        let (m0, m10) = (avg(0.0), avg(10.0));
        eprintln!("{mode}: M1 at ψ_b 0° {m0:.4} m, at 10° {m10:.4} m");
        assert!(
            m10 > m0,
            "{mode}: M1 at ψ_b = 10° ({m10:.4} m) must exceed M1 at 0° ({m0:.4} m)"
        );
    }
}

#[test]
fn scenario1_grows_harder_with_formation_size_for_leader_follower() {
    // L10477: LF's disadvantage grows with the number of sensing hops from the leader, so its
    // M1 at N = 6 (three hop groups) exceeds N = 2 (one); averaged over ψ_b.
    let avg = |n: usize| {
        bounds::S1_PSI_DEG
            .iter()
            .map(|&p| mean_m1(n, p, "leader_follower"))
            .sum::<f64>()
            / 2.0
    };
    let (m2, m6) = (avg(2), avg(6));
    assert!(m6 > m2, "LF M1 at N=6 ({m6:.3}) must exceed N=2 ({m2:.3})");
}

#[test]
fn scenario2_virtual_structure_fails_no_more_often_than_leader_follower() {
    let plan: Vec<(&str, u64)> = ["leader_follower", "virtual_structure"]
        .iter()
        .flat_map(|&m| (0..bounds::S2_SEEDS).map(move |s| (m, s)))
        .collect();
    let rows: Vec<(&str, RunRow)> = plan
        .par_iter()
        .map(|&(mode, seed)| {
            // Contacts without consequence (`slide`): the ordering of the sensing and the laws.
            // Under `crash` (the reproduction's default) the ordering is a measured result of
            // docs/SCENARIO2-CONTACTS.md, not a property CI can demand.
            let cfg = load_scenario(
                "s724_scenario2",
                &[&format!("steering.mode={mode}"), "course.contact=slide"],
            );
            (mode, run(&cfg, seed))
        })
        .collect();
    // Under both break rules (issue 23, item 8): ours (edge) and the thesis's (law).
    for (rule, failed) in [
        ("edge", (|r: &RunRow| r.m2_fail_edge) as fn(&RunRow) -> bool),
        ("law", |r: &RunRow| r.m2_fail_law),
    ] {
        let fails = |mode: &str| rows.iter().filter(|r| r.0 == mode && failed(&r.1)).count();
        let (lf, vs) = (fails("leader_follower"), fails("virtual_structure"));
        eprintln!(
            "Scenario 2 M2 ({rule} rule, slide): LF {lf}/{n}, VS {vs}/{n}",
            n = bounds::S2_SEEDS
        );
        // A comparison of two zeros proves nothing: LF must fail at least once.
        assert!(
            lf > 0,
            "Scenario 2 ({rule}): LF never failed in {} runs",
            bounds::S2_SEEDS
        );
        assert!(
            vs <= lf,
            "§7.2.4 ({rule}): M2(VS) = {vs} must not exceed M2(LF) = {lf} (thesis 25 % vs 41.5 %)"
        );
    }
}

#[test]
fn scenario2_avoidance_option_reduces_obstacle_contacts() {
    // Beyond the thesis (no avoidance term; §8.1, L11697–11706): the proximity-sensor term of
    // `control::avoidance` must cut the UAV–obstacle contacts of the virtual structure on the
    // cluttered course; it stays off in the thesis comparison. It is an addition, so it is
    // tested with our other additions on (the ω_f × x_ij consensus term and the tracker's delay
    // compensation, docs/DEPARTURES.md), where it was designed. Measured on seeds 0–1
    // (contacts without → with avoidance): with both additions 24+29 → 7+17; with only
    // rotation compensation 16+21 → 20+12; with only delay compensation 5+4 → 5+3; with the
    // thesis's laws (the shipped scenario) 4+2 → 17+14 — there avoidance *adds* contacts, a
    // result of its own, not asserted here. Those figures, and this test, are for the driver the
    // term was designed with, Algorithm 2 (now the variant s724_scenario2_algorithm2, same
    // course). Under the thesis's teleoperator (s724_scenario2) the claim does not hold: with
    // both additions, seeds 0–1, 49 contacts without avoidance → 58 with (measured, not
    // asserted).
    let plan: Vec<(bool, u64)> = [false, true]
        .iter()
        .flat_map(|&on| (0..2).map(move |s| (on, s)))
        .collect();
    let rows: Vec<(bool, RunRow)> = plan
        .par_iter()
        .map(|&(on, seed)| {
            let cfg = load_scenario(
                "s724_scenario2_algorithm2",
                &[
                    "steering.mode=virtual_structure",
                    "steering.rotation_compensation=true",
                    "estimation.tracker.compensate_delay=true",
                    &format!("control.avoidance.enabled={on}"),
                ],
            );
            (on, run(&cfg, seed))
        })
        .collect();
    let contacts = |on: bool| -> i64 {
        rows.iter()
            .filter(|r| r.0 == on)
            .map(|r| r.1.collisions)
            .sum()
    };
    let (off, on) = (contacts(false), contacts(true));
    eprintln!("Scenario 2 VS contacts: without avoidance {off}, with {on}");
    assert!(off > 0, "the course must bring the formation into contact");
    assert!(on < off, "avoidance: {on} contacts vs {off} without");
}

#[test]
fn scenario2_teleoperator_takes_the_virtual_structure_round_the_whole_course() {
    // §7.2.4 (L10424–10426, L10448–10457): the teleoperator moves the formation round the
    // course. With the thesis's laws the structure turns at only ≈ 25 % of u_wfz, yet the
    // operator, steering the velocity by the formation's observed heading, must bring it
    // through every segment in the course's order and back to the start, near the commanded
    // speed. (Algorithm 2 on the same course and laws, s724_scenario2_algorithm2, seed 1, is
    // still in curve2 at 200 s: it rotates in place until the heading is within th1.)
    // Without crashes (`slide`): a crashed formation stops flying the course.
    let cfg = load_scenario(
        "s724_scenario2",
        &["steering.mode=virtual_structure", "course.contact=slide"],
    );
    let rec = run_scenario(&cfg, 2, &RunOptions::default());
    let row = rec.run.expect("a runs row");
    assert_eq!(row.status.as_str(), "ok", "{:?}", row.error);
    let mut order: Vec<(f64, &str)> = rec
        .segments
        .iter()
        .filter(|s| s.segment != "start" && s.t_enter_s.is_finite())
        .map(|s| (s.t_enter_s, s.segment.as_str()))
        .collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0));
    let names: Vec<&str> = order.iter().map(|o| o.1).collect();
    eprintln!(
        "Scenario 2 VS teleoperated, seed 2: {order:?}, speed ratio {:?}",
        row.follow_speed_ratio
    );
    assert_eq!(
        names,
        ["bottleneck", "curve1", "curve2", "clutter", "return"]
    );
    // Back in `start` after the return leg: its exit is after the return leg's entry.
    let start = rec.segments.iter().find(|s| s.segment == "start").unwrap();
    assert!(start.t_exit_s > order[4].0, "{start:?}");
    // Measured 0.88 on seed 1: the operator commands 1.0 m/s and the structure keeps up to
    // within a quarter.
    let ratio = row.follow_speed_ratio.expect("commanded motion");
    assert!(ratio > 0.75, "achieved / commanded speed {ratio}");
}
