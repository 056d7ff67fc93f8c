//! Fig 7.20c and §7.2.4, Scenario 2: M2 of VS against LF, and M1 per course segment (VS below LF
//! on every segment, LF worst in curve2 and the clutter, both most distorted in the bottleneck).

use std::collections::BTreeMap;

use super::{Claim, LF, THESIS, VS, Verdict, f, m2_counts, pct, pm, slug};
use crate::aggregate::{self, SegmentStats as SegStat, Z95};
use crate::load::{Run, SegmentRow};
use crate::report::Section;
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

/// The Scenario 2 claims of one dataset variant, and the per-segment table behind them.
pub(super) fn s2_claims_and_table(
    label: &str,
    runs: &[Run],
    segs: &[SegmentRow],
    out: &mut Vec<Claim>,
) -> Option<Section> {
    let lf: Vec<&Run> = runs.iter().filter(|r| r.steering == LF).collect();
    let vs: Vec<&Run> = runs.iter().filter(|r| r.steering == VS).collect();
    let (kl, nl) = m2_counts(&lf);
    let (kv, nv) = m2_counts(&vs);
    if nl > 0 && nv > 0 {
        let inside = |k: u64, n: u64, p: f64| {
            let (lo, hi) = aggregate::wilson(k, n, Z95);
            (100.0 * lo..=100.0 * hi).contains(&p)
        };
        let both_in = inside(kv, nv, THESIS::M2_VS_PCT) && inside(kl, nl, THESIS::M2_LF_PCT);
        let order = (kv as f64 / nv as f64) < (kl as f64 / nl as f64);
        out.push(Claim {
            source: "§7.2.4, L10536".into(),
            claim: format!("Scenario 2 ({label}): M2 of VS vs LF"),
            thesis: format!("VS {} %, LF {} %", THESIS::M2_VS_PCT, THESIS::M2_LF_PCT),
            ours: format!("VS {}; LF {}", pct(kv, nv), pct(kl, nl)),
            verdict: if both_in {
                Verdict::Reproduced
            } else if order {
                Verdict::Partly
            } else {
                Verdict::Differs
            },
            note: "Wilson 95 % intervals; the thesis ran about 10 runs per mode".into(),
        });
    }
    let sl = seg_stats(runs, segs, LF);
    let sv = seg_stats(runs, segs, VS);
    if sl.is_empty() || sv.is_empty() {
        return None;
    }
    let names: Vec<&String> = sl.keys().filter(|k| sv.contains_key(*k)).collect();
    let holds = names
        .iter()
        .filter(|k| sv[**k].m1_mean_m < sl[**k].m1_mean_m)
        .count();
    out.push(Claim {
        source: "Fig 7.20c, L10515".into(),
        claim: format!("Scenario 2 ({label}): VS has lower M1 than LF on every segment"),
        thesis: "every segment".into(),
        ours: format!("{holds} of {} segments", names.len()),
        verdict: if holds == names.len() {
            Verdict::Reproduced
        } else if 2 * holds >= names.len() {
            Verdict::Partly
        } else {
            Verdict::Differs
        },
        note: names
            .iter()
            .filter(|k| sv[**k].m1_mean_m >= sl[**k].m1_mean_m)
            .map(|k| format!("VS ≥ LF in {k}"))
            .collect::<Vec<_>>()
            .join(", "),
    });
    // "when passing through curve2 and the clutter, the leader-follower approach performs
    // worst" (Fig 7.20c, L10517): LF's two worst segments.
    let mut ranked: Vec<(&String, f64)> = sl.iter().map(|(k, v)| (k, v.m1_mean_m)).collect();
    ranked.sort_by(|a, b| b.1.total_cmp(&a.1));
    let top2: Vec<&str> = ranked.iter().take(2).map(|x| x.0.as_str()).collect();
    let has = |n: &str| top2.iter().any(|t| t.contains(n));
    let hits = usize::from(has("curve2")) + usize::from(has("clutter"));
    out.push(Claim {
        source: "Fig 7.20c, L10517".into(),
        claim: format!("Scenario 2 ({label}): LF is worst in curve2 and the clutter"),
        thesis: "curve2, clutter".into(),
        ours: format!("LF's two worst: {}", top2.join(", ")),
        verdict: match hits {
            2 => Verdict::Reproduced,
            1 => Verdict::Partly,
            _ => Verdict::Differs,
        },
        note: "segment M1 = mean over runs of the time mean inside the segment".into(),
    });
    // "During the bottleneck periods both approaches performed worst since the formation had to
    // be distorted" (Fig 7.20c, L10532): among the segments where the formation is still whole (no
    // run broke inside), the bottleneck is the most distorted, in both modes. Segments with breaks
    // carry the metres-large M1 of broken formations (and `start` also holds the end of the
    // round trip), which is not distortion.
    if let Some(b) = names.iter().find(|k| k.contains("bottleneck")) {
        let whole_max = |m: &BTreeMap<String, SegStat>| {
            names
                .iter()
                .filter(|k| *k != b && m[**k].broke == 0)
                .map(|k| m[*k].m1_mean_m)
                .fold(f64::NAN, f64::max)
        };
        let (wl, wv) = (whole_max(&sl), whole_max(&sv));
        let ok = sl[*b].m1_mean_m > wl && sv[*b].m1_mean_m > wv;
        out.push(Claim {
            source: "Fig 7.20c, L10532".into(),
            claim: format!("Scenario 2 ({label}): both modes are most distorted in the bottleneck"),
            thesis: "both bad".into(),
            ours: format!(
                "bottleneck vs worst intact segment: LF {} vs {}, VS {} vs {} m",
                f(sl[*b].m1_mean_m, 3),
                f(wl, 3),
                f(sv[*b].m1_mean_m, 3),
                f(wv, 3)
            ),
            verdict: if ok {
                Verdict::Reproduced
            } else if wl.is_nan() || wv.is_nan() {
                Verdict::NoData
            } else {
                Verdict::Differs
            },
            note: "intact = no run broke inside the segment".into(),
        });
    }
    let headers = [
        "segment",
        "LF M1 mean ± std [m]",
        "VS M1 mean ± std [m]",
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
        let (l, v) = (sl[*k], sv[*k]);
        t.rows.push(vec![
            (*k).clone(),
            pm(l.m1_mean_m, l.m1_std_m),
            pm(v.m1_mean_m, v.m1_std_m),
            (v.m1_mean_m < l.m1_mean_m).to_string(),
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
            "Per segment: mean ± std over runs of the segment's time-mean M1 (the segments \
             table holds one row per run and segment); M1 max is the mean of the segment maxima."
                .into(),
        ],
    })
}
