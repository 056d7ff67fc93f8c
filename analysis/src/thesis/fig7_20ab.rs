//! Fig 7.20a/b, Scenario 1: pooled M1 per N × ψ_b and mode; the claims that VS lies below LF in
//! every cell and that M1 grows with ψ_b in both modes.

use std::collections::BTreeMap;

use super::{Claim, LF, VS, Verdict, f, m2_counts, pm, pooled, slug};
use crate::load::{Run, Value};
use crate::report::Section;
use crate::tables::{Align, Table};

/// One Scenario 1 cell: pooled M1 per mode.
pub(super) struct S1Cell {
    n: i64,
    psi: f64,
    lf: (f64, f64, usize),
    vs: (f64, f64, usize),
    lf_max: f64,
    vs_max: f64,
    lf_m2: (u64, u64),
    vs_m2: (u64, u64),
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
    cells
        .into_iter()
        .map(|((n, psi), (lf, vs))| S1Cell {
            n,
            psi: match psi {
                Value::Float(x) => x,
                _ => f64::NAN,
            },
            lf: pooled(&lf),
            vs: pooled(&vs),
            lf_max: mean_max(&lf),
            vs_max: mean_max(&vs),
            lf_m2: m2_counts(&lf),
            vs_m2: m2_counts(&vs),
        })
        .collect()
}

/// The Fig 7.20a/b claims of one dataset variant.
pub(super) fn s1_claims(label: &str, cells: &[S1Cell], out: &mut Vec<Claim>) {
    let both: Vec<&S1Cell> = cells.iter().filter(|c| c.lf.2 > 0 && c.vs.2 > 0).collect();
    if both.is_empty() {
        return;
    }
    let holds = both.iter().filter(|c| c.vs.0 < c.lf.0).count();
    let worst = both
        .iter()
        .filter(|c| c.vs.0 >= c.lf.0)
        .map(|c| format!("N={} ψ_b={}°", c.n, c.psi))
        .take(6)
        .collect::<Vec<_>>()
        .join(", ");
    out.push(Claim {
        source: "Fig 7.20a/b, L10503".into(),
        claim: format!("Scenario 1 ({label}): VS has lower M1 than LF for every N and ψ_b"),
        thesis: "every cell".into(),
        ours: format!("{holds} of {} cells", both.len()),
        verdict: if holds == both.len() {
            Verdict::Reproduced
        } else if 2 * holds >= both.len() {
            Verdict::Partly
        } else {
            Verdict::Differs
        },
        note: if worst.is_empty() {
            "pooled instantaneous M1 mean per cell".into()
        } else {
            format!("VS ≥ LF in {worst}")
        },
    });
    // ψ_b degrades integrity in both modes (the uncertainty profile of Fig 7.20b): the mean over
    // N of the pooled M1 at the largest ψ_b against ψ_b = 0.
    let psis: Vec<f64> = {
        let mut p: Vec<f64> = both.iter().map(|c| c.psi).collect();
        p.sort_by(f64::total_cmp);
        p.dedup();
        p
    };
    if psis.len() >= 2 {
        let (lo, hi) = (psis[0], psis[psis.len() - 1]);
        let avg = |psi: f64, pick: &dyn Fn(&S1Cell) -> f64| {
            let v: Vec<f64> = both
                .iter()
                .filter(|c| c.psi == psi)
                .map(|c| pick(c))
                .collect();
            v.iter().sum::<f64>() / v.len() as f64
        };
        let (lf0, lf1) = (avg(lo, &|c| c.lf.0), avg(hi, &|c| c.lf.0));
        let (vs0, vs1) = (avg(lo, &|c| c.vs.0), avg(hi, &|c| c.vs.0));
        let ok = lf1 > lf0 && vs1 > vs0;
        out.push(Claim {
            source: "Fig 7.20b".into(),
            claim: format!("Scenario 1 ({label}): M1 grows with ψ_b in both modes"),
            thesis: "grows (bars)".into(),
            ours: format!(
                "LF {} → {} m, VS {} → {} m (ψ_b {lo}° → {hi}°, mean over N)",
                f(lf0, 3),
                f(lf1, 3),
                f(vs0, 3),
                f(vs1, 3)
            ),
            verdict: if ok {
                Verdict::Reproduced
            } else {
                Verdict::Differs
            },
            note: String::new(),
        });
    }
}

/// The table behind them.
pub(super) fn s1_table(label: &str, cells: &[S1Cell]) -> Section {
    let headers = [
        "N",
        "ψ_b [deg]",
        "LF M1 mean ± std [m]",
        "VS M1 mean ± std [m]",
        "VS < LF",
        "LF M1 max [m]",
        "VS M1 max [m]",
        "LF M2",
        "VS M2",
        "runs LF/VS",
    ];
    let csv_headers = [
        "n_uav",
        "psi_b_deg",
        "lf_m1_mean_m",
        "lf_m1_std_m",
        "vs_m1_mean_m",
        "vs_m1_std_m",
        "vs_below_lf",
        "lf_m1_max_mean_m",
        "vs_m1_max_mean_m",
        "lf_m2_fail",
        "lf_ok",
        "vs_m2_fail",
        "vs_ok",
    ];
    let mut t = Table {
        headers: headers.map(String::from).to_vec(),
        align: vec![Align::Right; headers.len()],
        csv_headers: csv_headers.map(String::from).to_vec(),
        ..Default::default()
    };
    for c in cells {
        let below = if c.lf.2 > 0 && c.vs.2 > 0 {
            (c.vs.0 < c.lf.0).to_string()
        } else {
            "-".into()
        };
        t.rows.push(vec![
            c.n.to_string(),
            c.psi.to_string(),
            pm(c.lf.0, c.lf.1),
            pm(c.vs.0, c.vs.1),
            below.clone(),
            f(c.lf_max, 3),
            f(c.vs_max, 3),
            format!("{}/{}", c.lf_m2.0, c.lf_m2.1),
            format!("{}/{}", c.vs_m2.0, c.vs_m2.1),
            format!("{}/{}", c.lf.2, c.vs.2),
        ]);
        t.csv_rows.push(vec![
            c.n.to_string(),
            format!("{:?}", c.psi),
            format!("{:?}", c.lf.0),
            format!("{:?}", c.lf.1),
            format!("{:?}", c.vs.0),
            format!("{:?}", c.vs.1),
            below,
            format!("{:?}", c.lf_max),
            format!("{:?}", c.vs_max),
            c.lf_m2.0.to_string(),
            c.lf_m2.1.to_string(),
            c.vs_m2.0.to_string(),
            c.vs_m2.1.to_string(),
        ]);
    }
    Section {
        title: format!("Fig 7.20a/b analogue — Scenario 1, M1 per N × ψ_b ({label})"),
        slug: format!("fig7_20ab_{}", slug(label)),
        table: t,
        notes: vec![
            "M1 mean ± std pools every instantaneous sample of the ok runs (Fig 7.20's bars as \
             MODEL §9 reads them); M1 max is the mean over runs of the per-run maximum; M2 = \
             broke and did not recover / ok runs."
                .into(),
        ],
    }
}
