//! Fig 7.20c and §7.2.4, Scenario 2: M2 of VS against LF, and M1 per course segment (VS below LF
//! on every segment, LF worst in curve2 and the clutter, both most distorted in the bottleneck),
//! each ordering tested on per-seed differences ([`crate::stats`]).

use std::collections::BTreeMap;

use super::claims::{Measured, judge};
use super::{Claim, LF, VS, Verdict, f, m2_counts, pct, pm, slug};
use crate::aggregate::{M2Counts, SegmentStats as SegStat};
use crate::load::{Run, SegmentRow};
use crate::report::Section;
use crate::stats::{PAIRED_T, Paired, Proportion, Resolution};
use crate::tables::{Align, Table};

/// Per-segment statistics of one mode's ok runs, by segment name (segments no run entered are
/// left out).
fn seg_stats(runs: &[Run], segs: &[SegmentRow], mode: &str) -> BTreeMap<String, SegStat> {
    let ids: std::collections::HashSet<&str> = runs
        .iter()
        .filter(|r| r.steering == mode && r.status == "ok")
        .map(|r| r.run_id.as_str())
        .collect();
    let mut acc: BTreeMap<String, Vec<&SegmentRow>> = BTreeMap::new();
    for s in segs.iter().filter(|s| ids.contains(s.run_id.as_str())) {
        acc.entry(s.segment.clone()).or_default().push(s);
    }
    acc.into_iter()
        .map(|(k, v)| (k, SegStat::of(v)))
        .filter(|(_, st)| st.visited > 0)
        .collect()
}

/// Segment name → seed → the segment's time-mean M1, over one mode's ok runs that entered it.
type SegSeeds = BTreeMap<String, BTreeMap<u64, f64>>;

fn seg_seeds(runs: &[Run], segs: &[SegmentRow], mode: &str) -> SegSeeds {
    let seed: std::collections::HashMap<&str, u64> = runs
        .iter()
        .filter(|r| r.steering == mode && r.status == "ok")
        .map(|r| (r.run_id.as_str(), r.seed))
        .collect();
    let mut out = SegSeeds::new();
    for s in segs.iter().filter(|s| s.m1_mean_m.is_finite()) {
        if let Some(&k) = seed.get(s.run_id.as_str()) {
            out.entry(s.segment.clone())
                .or_default()
                .entry(k)
                .or_insert(s.m1_mean_m);
        }
    }
    out
}

/// "Segment `top` has a larger M1 than each of `others`" within one mode's runs: one paired test
/// per other segment (Δ = M1(top) − M1(other), same seed). Comparisons with fewer than two pairs
/// cannot be tested and are returned apart.
fn worse_than<'a>(
    m: &SegSeeds,
    top: &str,
    others: impl IntoIterator<Item = &'a String>,
) -> (Vec<(String, Paired)>, Vec<String>) {
    let (mut tested, mut untestable) = (Vec::new(), Vec::new());
    for o in others {
        let p = Paired::of(&m[top], &m[o]);
        if !p.testable() {
            untestable.push(format!("{top} vs {o} (n = {})", p.n));
        } else {
            tested.push((format!("{top} − {o}"), p));
        }
    }
    (tested, untestable)
}

/// The verdict of a set of comparisons, and the one that decides it: a reversed one if any,
/// else the one whose interval comes nearest zero.
fn weakest(tests: &[(String, Paired)]) -> (Resolution, Option<&(String, Paired)>) {
    let res = Resolution::all(tests.iter().map(|t| t.1.resolution()));
    let pick = tests
        .iter()
        .find(|t| t.1.resolution() == Resolution::Reversed)
        .or_else(|| tests.iter().min_by(|a, b| a.1.lo.total_cmp(&b.1.lo)));
    (res, pick)
}

/// "; untestable: …", or nothing.
fn untestable_note(untestable: &[String]) -> String {
    if untestable.is_empty() {
        String::new()
    } else {
        format!("; untestable: {}", untestable.join(", "))
    }
}

fn describe_weakest(w: Option<&(String, Paired)>) -> String {
    w.map(|(k, p)| format!("weakest: {k} {}", p.describe(3, " m")))
        .unwrap_or_else(|| "no testable comparison".into())
}

/// The Scenario 2 claims of one dataset variant, and the per-segment table behind them.
pub(super) fn s2_claims_and_table(
    label: &str,
    runs: &[Run],
    segs: &[SegmentRow],
    out: &mut Vec<Claim>,
) -> Option<Section> {
    let lf: Vec<&Run> = runs.iter().filter(|r| r.steering == LF).collect();
    let vs: Vec<&Run> = runs.iter().filter(|r| r.steering == VS).collect();
    let (ml, mv) = (m2_counts(&lf), m2_counts(&vs));
    if ml.runs > 0 && mv.runs > 0 {
        // The thesis's two numbers, each against our Wilson interval.
        out.push(judge(
            "s2_m2",
            Measured::new(format!("VS {}; LF {}", pct(&mv), pct(&ml)))
                .proportion("VS", Proportion::new(mv.failures(), mv.runs))
                .proportion("LF", Proportion::new(ml.failures(), ml.runs))
                .var("label", label),
        ));
        // The ordering: per seed, LF's failure minus VS's (1, 0 or −1).
        let fails = |rs: &[&Run]| -> BTreeMap<u64, f64> {
            let mut m = BTreeMap::new();
            for r in rs {
                m.entry(r.seed)
                    .or_insert(f64::from(u8::from(M2Counts::is_failure(
                        &r.status, r.m2_fail,
                    ))));
            }
            m
        };
        let d = Paired::of(&fails(&lf), &fails(&vs));
        out.push(judge(
            "s2_vs_fails_less",
            Measured::new(d.describe(2, ""))
                .tests([d.resolution()])
                .var("label", label),
        ));
    }
    let sl = seg_stats(runs, segs, LF);
    let sv = seg_stats(runs, segs, VS);
    if sl.is_empty() || sv.is_empty() {
        return None;
    }
    let (ql, qv) = (seg_seeds(runs, segs, LF), seg_seeds(runs, segs, VS));
    let names: Vec<&String> = sl.keys().filter(|k| sv.contains_key(*k)).collect();
    // Per segment: LF − VS over the seeds both modes' runs entered it.
    let diff: BTreeMap<&String, Paired> = names
        .iter()
        .map(|k| (*k, Paired::of(&ql[*k], &qv[*k])))
        .collect();
    let res: Vec<Resolution> = diff
        .values()
        .filter(|p| p.testable())
        .map(Paired::resolution)
        .collect();
    let count = |r: Resolution| res.iter().filter(|x| **x == r).count();
    let untestable: Vec<String> = diff
        .iter()
        .filter(|(_, p)| !p.testable())
        .map(|(k, p)| format!("{k} (n = {})", p.n))
        .collect();
    let ex: Vec<String> = diff
        .iter()
        .filter(|(_, p)| p.testable() && p.resolution() != Resolution::Holds)
        .map(|(k, p)| format!("{k}: {}", p.describe(3, " m")))
        .collect();
    out.push(judge(
        "s2_vs_below_lf_every_segment",
        Measured::new(format!(
            "VS below LF resolved on {} of {} testable segments, reversed on {} ({PAIRED_T})",
            count(Resolution::Holds),
            res.len(),
            count(Resolution::Reversed)
        ))
        .tests(res.iter().copied())
        .var("label", label)
        .var(
            "detail",
            super::paired_note("the segment's time-mean M1", &ex, &untestable),
        ),
    ));
    // "when passing through curve2 and the clutter, the leader-follower approach performs
    // worst" (Fig 7.20c, L10517): in LF's runs, each of the two above every other segment.
    let tops: Vec<&String> = names
        .iter()
        .copied()
        .filter(|k| k.contains("curve2") || k.contains("clutter"))
        .collect();
    if !tops.is_empty() {
        let rest: Vec<&String> = names
            .iter()
            .copied()
            .filter(|k| !tops.contains(k))
            .collect();
        let (mut tests, mut untestable) = (Vec::new(), Vec::new());
        for t in &tops {
            let (a, b) = worse_than(&ql, t, rest.iter().copied());
            tests.extend(a);
            untestable.extend(b);
        }
        let (res, w) = weakest(&tests);
        let mut ranked: Vec<(&String, f64)> = sl.iter().map(|(k, v)| (k, v.m1_mean_m)).collect();
        ranked.sort_by(|a, b| b.1.total_cmp(&a.1));
        let top2: Vec<&str> = ranked.iter().take(2).map(|x| x.0.as_str()).collect();
        out.push(judge(
            "s2_lf_worst_curve2_clutter",
            Measured::new(format!(
                "LF's two worst by mean: {}; {}",
                top2.join(", "),
                describe_weakest(w)
            ))
            .tests([res])
            .var("label", label)
            .var("comparisons", tests.len().to_string())
            .var("untestable", untestable_note(&untestable)),
        ));
    }
    // "During the bottleneck periods both approaches performed worst since the formation had to
    // be distorted" (Fig 7.20c, L10532): among the segments where the formation is still whole (no
    // run broke inside), the bottleneck is the most distorted, in both modes. Segments with breaks
    // carry the metres-large M1 of broken formations (and `start` also holds the end of the
    // round trip), which is not distortion.
    if let Some(b) = names.iter().find(|k| k.contains("bottleneck")) {
        let intact = |m: &BTreeMap<String, SegStat>| -> Vec<&String> {
            names
                .iter()
                .copied()
                .filter(|k| k != b && m[*k].broke == 0)
                .collect()
        };
        let (il, iv) = (intact(&sl), intact(&sv));
        let (tl, ul) = worse_than(&ql, b, il.iter().copied());
        let (tv, uv) = worse_than(&qv, b, iv.iter().copied());
        let (rl, wl) = weakest(&tl);
        let (rv, wv) = weakest(&tv);
        let untestable: Vec<String> = ul
            .iter()
            .map(|u| format!("LF {u}"))
            .chain(uv.iter().map(|u| format!("VS {u}")))
            .collect();
        // Either mode without a testable comparison leaves the claim unresolved.
        let tests = if tl.is_empty() || tv.is_empty() {
            vec![Resolution::Unresolved]
        } else {
            vec![rl, rv]
        };
        out.push(judge(
            "s2_bottleneck_both",
            Measured::new(format!(
                "LF {}; VS {}",
                describe_weakest(wl),
                describe_weakest(wv)
            ))
            .tests(tests)
            .no_data(il.is_empty() || iv.is_empty())
            .var("label", label)
            .var("untestable", untestable_note(&untestable)),
        ));
    }
    let headers = [
        "segment",
        "LF M1 mean ± std [m]",
        "VS M1 mean ± std [m]",
        "LF − VS [m] (paired t)",
        "VS < LF",
        "LF M1 max [m]",
        "VS M1 max [m]",
        "runs LF/VS",
    ];
    let mut t = Table {
        headers: headers.map(String::from).to_vec(),
        align: {
            let mut a = vec![Align::Right; headers.len()];
            a[0] = Align::Left;
            a
        },
        csv_headers: [
            "segment",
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
            "lf_runs",
            "vs_runs",
        ]
        .map(String::from)
        .to_vec(),
        ..Default::default()
    };
    // Course order: by the earliest mean entry time is not in these stats; the names sort.
    for k in &names {
        let (l, v, d) = (sl[*k], sv[*k], diff[*k]);
        let below = Verdict::from(d.resolution()).label();
        t.rows.push(vec![
            (*k).clone(),
            pm(l.m1_mean_m, l.m1_std_m),
            pm(v.m1_mean_m, v.m1_std_m),
            d.describe(3, ""),
            below.into(),
            f(l.m1_max_mean_m, 3),
            f(v.m1_max_mean_m, 3),
            format!("{}/{}", l.visited, v.visited),
        ]);
        t.csv_rows.push(vec![
            (*k).clone(),
            format!("{:?}", l.m1_mean_m),
            format!("{:?}", l.m1_std_m),
            format!("{:?}", v.m1_mean_m),
            format!("{:?}", v.m1_std_m),
            format!("{:?}", d.mean),
            format!("{:?}", d.lo),
            format!("{:?}", d.hi),
            d.n.to_string(),
            below.into(),
            format!("{:?}", l.m1_max_mean_m),
            format!("{:?}", v.m1_max_mean_m),
            l.visited.to_string(),
            v.visited.to_string(),
        ]);
    }
    Some(Section {
        title: format!("Fig 7.20c analogue — Scenario 2, M1 per segment ({label})"),
        slug: format!("fig7_20c_{}", slug(label)),
        table: t,
        notes: vec![
            format!(
                "Per segment: mean ± std over the ok runs of the segment's time-mean M1 (the \
                 segments table holds one row per run and segment); LF − VS is the mean per-seed \
                 difference with its 95 % interval ({PAIRED_T}) and n pairs, 'VS < LF' its \
                 verdict; M1 max is the mean of the segment maxima."
            ),
            format!(
                "How each mode follows the command over the whole course (mean over ok runs of \
             achieved / commanded formation speed and turn rate, follow_speed_ratio and \
             follow_turn_ratio; M1 alone rewards a formation that does not move): LF {}; VS {}.",
                super::follow_text(&lf),
                super::follow_text(&vs)
            ),
        ],
    })
}

#[cfg(test)]
mod tests {
    use super::super::fake::run;
    use super::*;

    fn s2(mode: &str, seed: u64, status: &str, m2_fail: bool) -> Run {
        let mut r = run(mode, 4, 0.0, seed, 0.3, status);
        r.scenario = super::super::SCENARIO2.into();
        r.m2_fail = m2_fail;
        r
    }

    #[test]
    fn m2_counts_diverged_and_panicked_runs_as_failures() {
        // LF: 1 broke, 1 panicked of 4; VS: 1 diverged of 4 → 50 % and 25 %.
        let runs = vec![
            s2(LF, 0, "ok", true),
            s2(LF, 1, "panicked", false),
            s2(LF, 2, "ok", false),
            s2(LF, 3, "ok", false),
            s2(VS, 0, "ok", false),
            s2(VS, 1, "ok", false),
            s2(VS, 2, "diverged", false),
            s2(VS, 3, "ok", false),
        ];
        let mut claims = Vec::new();
        s2_claims_and_table("t", &runs, &[], &mut claims);
        let m2 = &claims[0];
        assert!(m2.claim.contains("M2 of VS vs LF"));
        assert!(
            m2.ours.contains("VS 25.0 % (1/4 incl. 1 diverged")
                && m2.ours.contains("LF 50.0 % (2/4 incl. 1 panicked"),
            "{}",
            m2.ours
        );
        // Both thesis values lie inside these wide intervals.
        assert_eq!(m2.verdict, Verdict::Reproduced);
        // Four seeds cannot resolve the ordering.
        assert_eq!(claims[1].verdict, Verdict::NotResolved, "{:?}", claims[1]);
    }

    #[test]
    fn an_m2_outside_our_interval_differs() {
        let mut runs = Vec::new();
        for seed in 0..40 {
            runs.push(s2(LF, seed, "ok", seed < 26));
            runs.push(s2(VS, seed, "ok", seed < 3));
        }
        let mut claims = Vec::new();
        s2_claims_and_table("t", &runs, &[], &mut claims);
        // VS 3/40 → [2.6, 19.9] % excludes 25 %.
        assert_eq!(claims[0].verdict, Verdict::Differs, "{:?}", claims[0]);
        assert!(claims[0].note.contains("outside ours for VS"));
        assert_eq!(claims[1].verdict, Verdict::Reproduced, "{:?}", claims[1]);
    }
}
