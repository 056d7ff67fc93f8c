//! Fig 7.20a/b, Scenario 1: pooled M1 per N × ψ_b and mode; the claims that VS lies below LF in
//! every cell and that M1 grows with ψ_b in both modes, each tested on per-seed differences
//! ([`crate::stats`]).

use std::collections::BTreeMap;

use super::claims::{Measured, judge};
use super::{Claim, LF, PAIRED_T, VS, Verdict, by_seed, f, m2_counts, pm, pooled, slug};
use crate::aggregate::M2Counts;
use crate::load::{Run, Value};
use crate::report::Section;
use crate::stats::{self, Paired, Resolution};
use crate::tables::{Align, Table};

/// One Scenario 1 cell: pooled M1 per mode, and each mode's per-run M1 mean by seed.
pub(super) struct S1Cell {
    n: i64,
    psi: f64,
    lf: (f64, f64, usize),
    vs: (f64, f64, usize),
    lf_max: f64,
    vs_max: f64,
    /// Mean over ok runs of (follow_speed_ratio, follow_turn_ratio) per mode (NaN where none).
    lf_follow: (f64, f64),
    vs_follow: (f64, f64),
    lf_m2: M2Counts,
    vs_m2: M2Counts,
    lf_seeds: BTreeMap<u64, f64>,
    vs_seeds: BTreeMap<u64, f64>,
    /// LF − VS per seed (the claim "VS below LF" reads Δ > 0).
    diff: Paired,
}

/// One cell's runs: (leader-follower, virtual structure).
type ByMode<'a> = (Vec<&'a Run>, Vec<&'a Run>);

/// The cells of Scenario 1 runs, by (N, ψ_b).
pub(super) fn s1_cells(runs: &[Run]) -> Vec<S1Cell> {
    let mut cells: BTreeMap<(i64, Value), ByMode> = BTreeMap::new();
    for r in runs {
        let e = cells
            .entry((r.n_uav, Value::Float(r.psi_b_deg)))
            .or_default();
        match r.steering.as_str() {
            LF => e.0.push(r),
            VS => e.1.push(r),
            _ => {}
        }
    }
    let mean_max = |rs: &[&Run]| {
        let ok: Vec<f64> = rs
            .iter()
            .filter(|r| r.status == "ok")
            .map(|r| r.m1_max_m)
            .collect();
        ok.iter().sum::<f64>() / ok.len() as f64
    };
    // How well each mode follows the command: M1 alone rewards a formation that does not move.
    let follow = |rs: &[&Run]| {
        (
            super::mean_ok(rs, |r| r.follow_speed_ratio),
            super::mean_ok(rs, |r| r.follow_turn_ratio),
        )
    };
    cells
        .into_iter()
        .map(|((n, psi), (lf, vs))| {
            let lf_seeds = by_seed(&lf, |r| r.m1_mean_m);
            let vs_seeds = by_seed(&vs, |r| r.m1_mean_m);
            S1Cell {
                n,
                psi: match psi {
                    Value::Float(x) => x,
                    _ => f64::NAN,
                },
                lf: pooled(&lf),
                vs: pooled(&vs),
                lf_max: mean_max(&lf),
                vs_max: mean_max(&vs),
                lf_follow: follow(&lf),
                vs_follow: follow(&vs),
                lf_m2: m2_counts(&lf),
                vs_m2: m2_counts(&vs),
                diff: Paired::of(&lf_seeds, &vs_seeds),
                lf_seeds,
                vs_seeds,
            }
        })
        .collect()
}

fn cell_name(c: &S1Cell) -> String {
    format!("N={} ψ_b={}°", c.n, c.psi)
}

/// The Fig 7.20a/b claims of one dataset variant.
pub(super) fn s1_claims(label: &str, cells: &[S1Cell], out: &mut Vec<Claim>) {
    let both: Vec<&S1Cell> = cells.iter().filter(|c| c.lf.2 > 0 && c.vs.2 > 0).collect();
    if both.is_empty() {
        return;
    }
    // Per cell: LF − VS over the cell's seeds. Every testable cell must resolve on the thesis's
    // side.
    let tested: Vec<&&S1Cell> = both.iter().filter(|c| c.diff.testable()).collect();
    let res: Vec<Resolution> = tested.iter().map(|c| c.diff.resolution()).collect();
    let count = |r: Resolution| res.iter().filter(|x| **x == r).count();
    let pairs: Vec<usize> = tested.iter().map(|c| c.diff.n).collect();
    let (pmin, pmax) = (
        pairs.iter().copied().min().unwrap_or(0),
        pairs.iter().copied().max().unwrap_or(0),
    );
    let seeds = if pmin == pmax {
        format!("{pmin}")
    } else {
        format!("{pmin}–{pmax}")
    };
    let mut exceptions: Vec<String> = tested
        .iter()
        .filter(|c| c.diff.resolution() != Resolution::Holds)
        .map(|c| format!("{}: {}", cell_name(c), c.diff.describe(3, " m")))
        .collect();
    let more = exceptions.len().saturating_sub(3);
    exceptions.truncate(3);
    if more > 0 {
        exceptions.push(format!("{more} more"));
    }
    let untestable: Vec<String> = both
        .iter()
        .filter(|c| !c.diff.testable())
        .map(|c| format!("{} (n = {})", cell_name(c), c.diff.n))
        .collect();
    let note = super::paired_note("the per-run M1 mean", &exceptions, &untestable);
    out.push(judge(
        "s1_vs_below_lf_every_cell",
        Measured::new(format!(
            "VS below LF resolved in {} of {} testable cells, reversed in {} ({PAIRED_T}, \
             {seeds} seeds per cell)",
            count(Resolution::Holds),
            res.len(),
            count(Resolution::Reversed)
        ))
        .tests(res.iter().copied())
        .var("label", label)
        .var("detail", note),
    ));
    // The same ordering over all cells at once: one pair per (N, ψ_b, seed).
    let parts: Vec<(Vec<f64>, usize)> = both
        .iter()
        .map(|c| stats::differences(&c.lf_seeds, &c.vs_seeds))
        .collect();
    let all = Paired::pooled(&parts);
    out.push(judge(
        "s1_vs_below_lf_pooled",
        Measured::new(all.describe(3, " m"))
            .tests([all.resolution()])
            .var("label", label),
    ));
    // ψ_b degrades integrity in both modes (the uncertainty profile of Fig 7.20b): per mode, the
    // per-seed difference of M1 between the largest ψ_b and ψ_b = 0 at the same N, pooled over N.
    let psis: Vec<f64> = {
        let mut p: Vec<f64> = both.iter().map(|c| c.psi).collect();
        p.sort_by(f64::total_cmp);
        p.dedup();
        p
    };
    if psis.len() >= 2 {
        let (lo, hi) = (psis[0], psis[psis.len() - 1]);
        let trend = |pick: &dyn Fn(&S1Cell) -> &BTreeMap<u64, f64>| {
            let parts: Vec<(Vec<f64>, usize)> = both
                .iter()
                .filter(|c| c.psi == hi)
                .filter_map(|h| {
                    both.iter()
                        .find(|l| l.psi == lo && l.n == h.n)
                        .map(|l| stats::differences(pick(h), pick(l)))
                })
                .collect();
            Paired::pooled(&parts)
        };
        let lf = trend(&|c| &c.lf_seeds);
        let vs = trend(&|c| &c.vs_seeds);
        out.push(judge(
            "s1_m1_grows_with_psi_b",
            Measured::new(format!(
                "LF {}; VS {} (ψ_b {lo}° → {hi}°)",
                lf.describe(3, " m"),
                vs.describe(3, " m")
            ))
            .tests([lf.resolution(), vs.resolution()])
            .var("label", label)
            .var("lo", lo.to_string())
            .var("hi", hi.to_string()),
        ));
    }
}

/// The table behind them.
pub(super) fn s1_table(label: &str, cells: &[S1Cell]) -> Section {
    let headers = [
        "N",
        "ψ_b [deg]",
        "LF M1 mean ± std [m]",
        "VS M1 mean ± std [m]",
        "LF − VS [m] (paired t)",
        "VS < LF",
        "LF M1 max [m]",
        "VS M1 max [m]",
        "LF speed / turn follow",
        "VS speed / turn follow",
        "LF M2",
        "VS M2",
        "ok runs LF/VS",
    ];
    let csv_headers = [
        "n_uav",
        "psi_b_deg",
        "lf_m1_mean_m",
        "lf_m1_std_m",
        "vs_m1_mean_m",
        "vs_m1_std_m",
        "lf_minus_vs_mean_m",
        "lf_minus_vs_ci_low_m",
        "lf_minus_vs_ci_high_m",
        "pairs",
        "vs_below_lf",
        "lf_m1_max_mean_m",
        "vs_m1_max_mean_m",
        "lf_follow_speed_ratio",
        "lf_follow_turn_ratio",
        "vs_follow_speed_ratio",
        "vs_follow_turn_ratio",
        "lf_m2_fail",
        "lf_m2_runs",
        "lf_diverged",
        "lf_panicked",
        "vs_m2_fail",
        "vs_m2_runs",
        "vs_diverged",
        "vs_panicked",
    ];
    let mut t = Table {
        headers: headers.map(String::from).to_vec(),
        align: vec![Align::Right; headers.len()],
        csv_headers: csv_headers.map(String::from).to_vec(),
        ..Default::default()
    };
    for c in cells {
        let below = if c.lf.2 > 0 && c.vs.2 > 0 {
            Verdict::from(c.diff.resolution()).label().to_string()
        } else {
            "-".into()
        };
        t.rows.push(vec![
            c.n.to_string(),
            c.psi.to_string(),
            pm(c.lf.0, c.lf.1),
            pm(c.vs.0, c.vs.1),
            c.diff.describe(3, ""),
            below.clone(),
            f(c.lf_max, 3),
            f(c.vs_max, 3),
            format!("{} / {}", f(c.lf_follow.0, 2), f(c.lf_follow.1, 2)),
            format!("{} / {}", f(c.vs_follow.0, 2), f(c.vs_follow.1, 2)),
            c.lf_m2.describe(),
            c.vs_m2.describe(),
            format!("{}/{}", c.lf.2, c.vs.2),
        ]);
        t.csv_rows.push(vec![
            c.n.to_string(),
            format!("{:?}", c.psi),
            format!("{:?}", c.lf.0),
            format!("{:?}", c.lf.1),
            format!("{:?}", c.vs.0),
            format!("{:?}", c.vs.1),
            format!("{:?}", c.diff.mean),
            format!("{:?}", c.diff.lo),
            format!("{:?}", c.diff.hi),
            c.diff.n.to_string(),
            below,
            format!("{:?}", c.lf_max),
            format!("{:?}", c.vs_max),
            format!("{:?}", c.lf_follow.0),
            format!("{:?}", c.lf_follow.1),
            format!("{:?}", c.vs_follow.0),
            format!("{:?}", c.vs_follow.1),
            c.lf_m2.failures().to_string(),
            c.lf_m2.runs.to_string(),
            c.lf_m2.diverged.to_string(),
            c.lf_m2.panicked.to_string(),
            c.vs_m2.failures().to_string(),
            c.vs_m2.runs.to_string(),
            c.vs_m2.diverged.to_string(),
            c.vs_m2.panicked.to_string(),
        ]);
    }
    Section {
        title: format!("Fig 7.20a/b analogue — Scenario 1, M1 per N × ψ_b ({label})"),
        slug: format!("fig7_20ab_{}", slug(label)),
        table: t,
        notes: vec![format!(
            "M1 mean ± std pools every instantaneous sample of the ok runs (Fig 7.20's bars \
                 as MODEL §9 reads them; a diverged or panicked run has no meaningful M1); M1 max \
                 is the mean over ok runs of the per-run maximum; LF − VS is the mean per-seed \
                 difference of the runs' M1 means with its 95 % interval ({PAIRED_T}) and n \
                 pairs, and 'VS < LF' its verdict; M2 = broke and did not recover, diverged or \
                 panicked / every run with a row. Speed / turn follow is the mean over ok runs \
                 of follow_speed_ratio and follow_turn_ratio (achieved over commanded speed of \
                 the true centroid and turn rate of the best-fit rotation of the true positions, \
                 while the command moves or turns the formation; '-' where it never does, as for \
                 the LF leader, which never rotates): a lower M1 with a turn ratio well below 1 \
                 means the formation is not following the command, not that it flies better."
        )],
    }
}

#[cfg(test)]
mod tests {
    use super::super::fake::run;
    use super::*;

    /// Scenario 1 at N = 4, ψ_b ∈ {0, 10}°, six seeds: LF's M1 = `lf`, VS's = `vs`, plus a
    /// per-seed scatter shared by both modes and a ψ_b step of `psi_step` inside that scatter.
    fn dataset(lf: f64, vs: f64, psi_step: f64) -> Vec<Run> {
        let scatter = [0.03, -0.02, 0.01, -0.03, 0.02, -0.01];
        let wobble = [0.004, -0.006, 0.003, 0.005, -0.004, -0.001];
        let mut out = Vec::new();
        for psi in [0.0, 10.0] {
            for (seed, (s, w)) in scatter.iter().zip(wobble).enumerate() {
                let step = if psi > 0.0 { psi_step + w } else { 0.0 };
                let seed = seed as u64;
                out.push(run(LF, 4, psi, seed, lf + s + step, "ok"));
                out.push(run(VS, 4, psi, seed, vs + s + 0.5 * w + step, "ok"));
            }
        }
        out
    }

    fn verdicts(runs: &[Run]) -> Vec<(String, Verdict)> {
        let mut claims = Vec::new();
        s1_claims("t", &s1_cells(runs), &mut claims);
        claims.into_iter().map(|c| (c.claim, c.verdict)).collect()
    }

    fn verdict_of(v: &[(String, Verdict)], words: &str) -> Verdict {
        v.iter().find(|c| c.0.contains(words)).unwrap().1
    }

    #[test]
    fn a_clear_ordering_is_reproduced_and_a_step_inside_the_noise_is_not_resolved() {
        // VS 0.2 m below LF; ψ_b adds 1 mm against a few mm of per-seed wobble.
        let v = verdicts(&dataset(0.30, 0.10, 0.001));
        assert_eq!(verdict_of(&v, "every N"), Verdict::Reproduced, "{v:?}");
        assert_eq!(verdict_of(&v, "all cells"), Verdict::Reproduced);
        assert_eq!(verdict_of(&v, "grows with ψ_b"), Verdict::NotResolved);
        // A clear ψ_b step is resolved.
        let v = verdicts(&dataset(0.30, 0.10, 0.05));
        assert_eq!(verdict_of(&v, "grows with ψ_b"), Verdict::Reproduced);
    }

    #[test]
    fn the_reversed_ordering_differs_and_a_tie_is_not_resolved() {
        let v = verdicts(&dataset(0.10, 0.30, 0.001));
        assert_eq!(verdict_of(&v, "every N"), Verdict::Differs, "{v:?}");
        assert_eq!(verdict_of(&v, "all cells"), Verdict::Differs);
        // Equal means: the per-seed differences are the wobble alone.
        let v = verdicts(&dataset(0.20, 0.20, 0.001));
        assert_eq!(verdict_of(&v, "every N"), Verdict::NotResolved, "{v:?}");
        assert_eq!(verdict_of(&v, "all cells"), Verdict::NotResolved);
    }

    #[test]
    fn a_panicked_run_counts_in_m2_but_not_in_m1() {
        let mut runs = dataset(0.30, 0.10, 0.0);
        runs.push(run(LF, 4, 0.0, 6, f64::NAN, "panicked"));
        runs.push(run(VS, 4, 0.0, 6, f64::NAN, "diverged"));
        let cells = s1_cells(&runs);
        let c = cells.iter().find(|c| c.psi == 0.0).unwrap();
        assert_eq!((c.lf_m2.failures(), c.lf_m2.runs), (1, 7));
        assert_eq!(c.vs_m2.describe(), "1/7 incl. 1 diverged");
        // M1 stays over the six ok runs, paired on their seeds.
        assert_eq!((c.lf.2, c.vs.2, c.diff.n), (6, 6, 6));
        assert!(c.lf.0.is_finite());
    }
}
