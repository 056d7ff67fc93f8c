//! `formation report --compare-thesis` and `formation reproduce`: the thesis's claims set beside
//! what the datasets show, one line per claim with a plain verdict.
//!
//! The claims are the ones the thesis states in words or numbers (§7.2.4, L10466–10539; §7.3,
//! L10750, L10766, L11132; Tables 7.1/7.2 through their own sections). Fig 7.20 is printed only
//! as bars in the thesis, so its *orderings* are the claims (VS below LF in every cell and every
//! segment; LF worst in curve2 and the clutter; both bad in the bottleneck) and M2 = 25 % / 41.5 %
//! its only numbers. The §7.3 flight statistics are reference points, not targets: the thesis
//! found its simulation's errors smaller than its flights' (L11088).
//!
//! Every figure is computed here from the `runs`, `segments` and `series` tables, which hold
//! ground-truth metrics (MODEL §9); nothing is read from the thesis but the numbers quoted in
//! [`THESIS`].

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::AnalysisError;
use crate::aggregate::{self, SegmentStats as SegStat, Z95};
use crate::load::{self, Run, Runs, Value};
use crate::plots::data;
use crate::report::Section;
use crate::tables::{Align, Table};

/// The thesis's numbers that the comparison quotes, with where they are written.
pub mod thesis_figures {
    /// Scenario 2 M2, virtual structure [%] (L10536).
    pub const M2_VS_PCT: f64 = 25.0;
    /// Scenario 2 M2, leader-follower [%] (L10536).
    pub const M2_LF_PCT: f64 = 41.5;
    /// §7.3.1, 2-UAV LF with the camera at 1.5 m: horizontal range error mean [m] (L10750).
    pub const LF_CAM_RANGE_MEAN_M: f64 = 0.10;
    /// Same, its standard deviation [m] (L10750).
    pub const LF_CAM_RANGE_STD_M: f64 = 0.162;
    /// Same, elevation error mean [deg] (L10766).
    pub const LF_CAM_ELEV_MEAN_DEG: f64 = 0.0;
    /// Same, elevation error std [deg] (L10766).
    pub const LF_CAM_ELEV_STD_DEG: f64 = 4.7;
    /// §7.3.3, 2-UAV VS with IR at 2.26 m: horizontal range error mean [m] (L11132).
    pub const VS_IR_RANGE_MEAN_M: f64 = 0.0;
    /// Same, std [m] (L11132).
    pub const VS_IR_RANGE_STD_M: f64 = 0.272;
    /// Same, elevation mean [deg] (L11132).
    pub const VS_IR_ELEV_MEAN_DEG: f64 = 2.0;
    /// Same, elevation std [deg] (L11132).
    pub const VS_IR_ELEV_STD_DEG: f64 = 5.0;
}
use thesis_figures as THESIS;

/// Scenario names the comparison recognises (the bundled scenario files' `name`).
pub const SCENARIO1: &str = "s724_scenario1";
/// Scenario 2.
pub const SCENARIO2: &str = "s724_scenario2";
/// §7.3.1 reference set-up.
pub const REF_LF_CAMERA: &str = "s731_lf_camera_2uav";
/// §7.3.3 reference set-up.
pub const REF_VS_IR: &str = "s733_vs_ir_2uav";

const LF: &str = "leader_follower";
const VS: &str = "virtual_structure";

/// How a claim fares.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// The claim holds in our data (and a number lies inside our 95 % interval).
    Reproduced,
    /// The ordering holds, the number does not; or the claim holds in most cells, not all.
    Partly,
    /// The claim does not hold in our data.
    Differs,
    /// A reference point, not a target (§7.3 flights).
    Reference,
    /// The datasets given hold nothing to test it.
    NoData,
}

impl Verdict {
    fn label(self) -> &'static str {
        match self {
            Verdict::Reproduced => "reproduced",
            Verdict::Partly => "partly",
            Verdict::Differs => "DIFFERS",
            Verdict::Reference => "reference",
            Verdict::NoData => "no data",
        }
    }
}

/// One claim of the thesis against our figure.
#[derive(Clone, Debug, PartialEq)]
pub struct Claim {
    /// Where the thesis makes it.
    pub source: String,
    /// The claim in a few words.
    pub claim: String,
    /// The thesis's figure.
    pub thesis: String,
    /// Ours.
    pub ours: String,
    /// The verdict.
    pub verdict: Verdict,
    /// Why ours differs, or what the figure rests on.
    pub note: String,
}

/// Pooled instantaneous M1 of the ok runs: (mean, std, runs).
fn pooled(runs: &[&Run]) -> (f64, f64, usize) {
    let ok: Vec<&&Run> = runs.iter().filter(|r| r.status == "ok").collect();
    let parts: Vec<(i64, f64, f64)> = ok
        .iter()
        .map(|r| (r.m1_samples, r.m1_mean_m, r.m1_std_m))
        .collect();
    let (m, s, _) = aggregate::pool(&parts);
    (m, s, ok.len())
}

/// M2 of the ok runs: (failures, ok runs).
fn m2_counts(runs: &[&Run]) -> (u64, u64) {
    let ok: Vec<&&Run> = runs.iter().filter(|r| r.status == "ok").collect();
    (
        ok.iter().filter(|r| r.m2_fail).count() as u64,
        ok.len() as u64,
    )
}

fn f(x: f64, d: usize) -> String {
    if x.is_finite() {
        format!("{x:.d$}")
    } else {
        "-".into()
    }
}

fn pm(m: f64, s: f64) -> String {
    format!("{} ± {}", f(m, 3), f(s, 3))
}

/// The key of a run inside its dataset apart from N, ψ_b and the mode: the other swept values
/// (e.g. `steering.leader_full_script`), so a sweep that adds an axis is compared per variant.
fn variant(runs: &Runs, r: &Run) -> String {
    const CORE: [&str; 3] = ["formation.n_uav", "uncertainty.psi_b_deg", "steering.mode"];
    runs.swept
        .iter()
        .zip(&r.cell)
        .filter(|(k, _)| !CORE.contains(&k.as_str()))
        .map(|(k, v)| format!("{k}={v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Everything the comparison found in the datasets.
#[derive(Default)]
struct Found {
    /// Scenario 1 runs per (variant, dataset).
    s1: Vec<(String, Vec<Run>)>,
    /// Scenario 2 runs and their segments, per (variant, dataset).
    s2: Vec<(String, Vec<Run>, Vec<data::SegmentRow>)>,
    /// §7.3 reference statistics: (scenario, stats).
    refs: Vec<(String, RefStats)>,
}

/// Horizontal range and elevation errors between UAVs 0 and 1, from the truth in `series`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RefStats {
    /// Runs with a series.
    pub runs: usize,
    /// Samples pooled.
    pub samples: usize,
    /// Mean of (horizontal range − desired) [m].
    pub range_mean_m: f64,
    /// Its std [m].
    pub range_std_m: f64,
    /// Mean elevation of UAV 1 seen from UAV 0 [deg] (desired 0).
    pub elev_mean_deg: f64,
    /// Its std [deg].
    pub elev_std_deg: f64,
}

/// The §7.3 statistics of the traced runs of `dir` whose scenario is `scenario`. Samples count
/// from the first instant the formation's M1 falls below `converged_m` (the flights started
/// once formed, §7.3.1), both UAVs above 0.5 m.
fn ref_stats(dir: &Path, scenario: &str, converged_m: f64) -> Result<RefStats, AnalysisError> {
    let infos = data::load_run_infos(dir)?;
    let traced = data::series_run_ids(dir)?;
    let picked: Vec<&data::RunInfo> = infos
        .iter()
        .filter(|r| r.scenario == scenario && r.status == "ok" && traced.contains(&r.run_id))
        .collect();
    let ids: Vec<&str> = picked.iter().map(|r| r.run_id.as_str()).collect();
    let series = data::load_series(dir, &ids)?;
    let (mut dr, mut el) = (Vec::new(), Vec::new());
    let mut runs = 0;
    for r in &picked {
        let Some(s) = series.get(&r.run_id) else {
            continue;
        };
        if s.samples.len() < 2 {
            continue;
        }
        let scene = data::scene(r)?;
        let d_des = (scene.spec.pos_f[1] - scene.spec.pos_f[0]).norm();
        runs += 1;
        let mut formed = false;
        for k in 0..s.t.len() {
            let (a, b) = (s.samples[0][k], s.samples[1][k]);
            if !(a.z > 0.5 && b.z > 0.5) {
                continue;
            }
            formed |= a.m1 < converged_m;
            if !formed {
                continue;
            }
            let h = (b.x - a.x).hypot(b.y - a.y);
            if h.is_finite() {
                dr.push(h - d_des);
                el.push((b.z - a.z).atan2(h).to_degrees());
            }
        }
    }
    let (rm, rs) = aggregate::mean_std(&dr);
    let (em, es) = aggregate::mean_std(&el);
    Ok(RefStats {
        runs,
        samples: dr.len(),
        range_mean_m: rm,
        range_std_m: rs,
        elev_mean_deg: em,
        elev_std_deg: es,
    })
}

fn gather(dirs: &[PathBuf]) -> Result<Found, AnalysisError> {
    let mut found = Found::default();
    for dir in dirs {
        if load::table_files(dir, "runs")?.is_empty() {
            continue;
        }
        let runs = load::load_runs(dir)?;
        // The Fig 7.19 trajectory sweeps hold one traced run per mode for the plots; their
        // runs are not a sample, so they make no claims.
        if runs.sweeps.iter().all(|s| s.ends_with("_trajectories")) {
            continue;
        }
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let mut by_variant: BTreeMap<(String, String), Vec<Run>> = BTreeMap::new();
        for r in &runs.rows {
            by_variant
                .entry((r.scenario.clone(), variant(&runs, r)))
                .or_default()
                .push(r.clone());
        }
        let label = |v: &str| {
            if v.is_empty() {
                name.clone()
            } else {
                format!("{name} [{v}]")
            }
        };
        let segments = if by_variant.keys().any(|(s, _)| s == SCENARIO2) {
            data::load_segments(dir)?
        } else {
            Vec::new()
        };
        for ((scenario, v), rs) in by_variant {
            match scenario.as_str() {
                SCENARIO1 => found.s1.push((label(&v), rs)),
                SCENARIO2 => {
                    let ids: std::collections::HashSet<&str> =
                        rs.iter().map(|r| r.run_id.as_str()).collect();
                    let segs = segments
                        .iter()
                        .filter(|s| ids.contains(s.run_id.as_str()))
                        .cloned()
                        .collect();
                    found.s2.push((label(&v), rs, segs));
                }
                REF_LF_CAMERA | REF_VS_IR => {
                    if !found.refs.iter().any(|(s, _)| *s == scenario) {
                        let st = ref_stats(dir, &scenario, 0.1)?;
                        if st.samples > 0 {
                            found.refs.push((scenario.clone(), st));
                        }
                    }
                }
                _ => {}
            }
        }
    }
    Ok(found)
}

/// One Scenario 1 cell: pooled M1 per mode.
struct S1Cell {
    n: i64,
    psi: f64,
    lf: (f64, f64, usize),
    vs: (f64, f64, usize),
    lf_max: f64,
    vs_max: f64,
    lf_m2: (u64, u64),
    vs_m2: (u64, u64),
}

fn s1_cells(runs: &[Run]) -> Vec<S1Cell> {
    let mut cells: BTreeMap<(i64, Value), (Vec<&Run>, Vec<&Run>)> = BTreeMap::new();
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

fn pct(k: u64, n: u64) -> String {
    if n == 0 {
        return "-".into();
    }
    let (lo, hi) = aggregate::wilson(k, n, Z95);
    format!(
        "{:.1} % ({k}/{n}; 95 % CI {:.1}–{:.1})",
        100.0 * k as f64 / n as f64,
        100.0 * lo,
        100.0 * hi
    )
}

fn s1_claims(label: &str, cells: &[S1Cell], out: &mut Vec<Claim>) {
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

fn s1_table(label: &str, cells: &[S1Cell]) -> Section {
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

/// Per-segment statistics of one mode's ok runs, by segment name (segments no run entered are
/// left out).
fn seg_stats(runs: &[Run], segs: &[data::SegmentRow], mode: &str) -> BTreeMap<String, SegStat> {
    let ids: std::collections::HashSet<&str> = runs
        .iter()
        .filter(|r| r.steering == mode && r.status == "ok")
        .map(|r| r.run_id.as_str())
        .collect();
    let mut acc: BTreeMap<String, Vec<&data::SegmentRow>> = BTreeMap::new();
    for s in segs.iter().filter(|s| ids.contains(s.run_id.as_str())) {
        acc.entry(s.segment.clone()).or_default().push(s);
    }
    acc.into_iter()
        .map(|(k, v)| (k, SegStat::of(v)))
        .filter(|(_, st)| st.visited > 0)
        .collect()
}

fn s2_claims_and_table(
    label: &str,
    runs: &[Run],
    segs: &[data::SegmentRow],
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
    // worst" (L10517): LF's two worst segments.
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
    // be distorted" (L10532): among the segments where the formation is still whole (no run
    // broke inside), the bottleneck is the most distorted, in both modes. Segments with breaks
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

fn ref_claims(refs: &[(String, RefStats)], out: &mut Vec<Claim>) {
    for (scenario, s) in refs {
        let (src, what, tr, ts, te, tes) = if scenario == REF_LF_CAMERA {
            (
                "§7.3.1, L10750/L10766",
                "2-UAV LF, camera, 1.5 m (flights)",
                THESIS::LF_CAM_RANGE_MEAN_M,
                THESIS::LF_CAM_RANGE_STD_M,
                THESIS::LF_CAM_ELEV_MEAN_DEG,
                THESIS::LF_CAM_ELEV_STD_DEG,
            )
        } else {
            (
                "§7.3.3, L11132",
                "2-UAV VS, IR, 2.26 m (flights)",
                THESIS::VS_IR_RANGE_MEAN_M,
                THESIS::VS_IR_RANGE_STD_M,
                THESIS::VS_IR_ELEV_MEAN_DEG,
                THESIS::VS_IR_ELEV_STD_DEG,
            )
        };
        out.push(Claim {
            source: src.into(),
            claim: format!("{what}: horizontal range error"),
            thesis: format!("mean {tr:.2} m, σ {ts:.3} m"),
            ours: format!(
                "mean {} m, σ {} m ({} runs)",
                f(s.range_mean_m, 3),
                f(s.range_std_m, 3),
                s.runs
            ),
            verdict: Verdict::Reference,
            note: "flights, not a target: the thesis's own simulation was tighter (L11088)".into(),
        });
        out.push(Claim {
            source: src.into(),
            claim: format!("{what}: elevation"),
            thesis: format!("mean {te:.1}°, σ {tes:.1}°"),
            ours: format!(
                "mean {}°, σ {}°",
                f(s.elev_mean_deg, 2),
                f(s.elev_std_deg, 2)
            ),
            verdict: Verdict::Reference,
            note: "relative heights are 0 by design (MODEL §9)".into(),
        });
    }
}

fn slug(label: &str) -> String {
    label
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect::<String>()
        .trim_matches('_')
        .to_string()
}

/// The claims table and the per-cell / per-segment tables behind it, for every dataset in
/// `dirs` that holds a recognised scenario. The Table 7.1/7.2 analogues come with the datasets'
/// own reports (their sections print the thesis's bounds beside ours).
pub fn sections(dirs: &[PathBuf]) -> Result<Vec<Section>, AnalysisError> {
    let found = gather(dirs)?;
    let (mut claims, detail) = evaluate(&found);
    if found.s1.is_empty() {
        claims.push(no_data(
            "Fig 7.20a/b",
            "Scenario 1: VS below LF in every cell",
        ));
    }
    if found.s2.is_empty() {
        claims.push(no_data(
            "§7.2.4, L10536",
            "Scenario 2: M2 25 % (VS) vs 41.5 % (LF)",
        ));
    }
    let mut t = Table {
        headers: ["source", "claim", "thesis", "ours", "verdict", "note"]
            .map(String::from)
            .to_vec(),
        align: vec![Align::Left; 6],
        ..Default::default()
    };
    for c in &claims {
        t.rows.push(vec![
            c.source.clone(),
            c.claim.clone(),
            c.thesis.clone(),
            c.ours.clone(),
            c.verdict.label().into(),
            c.note.clone(),
        ]);
    }
    let mut out = vec![Section {
        title: "Thesis comparison — each claim beside our figure".into(),
        slug: "thesis_claims".into(),
        table: t,
        notes: vec![
            "Verdicts: reproduced = holds (numbers inside our 95 % interval); partly = the \
             ordering or most cells hold; DIFFERS = it does not hold here; reference = a §7.3 \
             flight figure, not a target (L11088)."
                .into(),
        ],
    }];
    out.extend(detail);
    Ok(out)
}

/// Every claim the datasets support, and the per-cell / per-segment tables behind them.
fn evaluate(found: &Found) -> (Vec<Claim>, Vec<Section>) {
    let mut claims = Vec::new();
    let mut detail = Vec::new();
    for (label, runs) in &found.s1 {
        let cells = s1_cells(runs);
        s1_claims(label, &cells, &mut claims);
        detail.push(s1_table(label, &cells));
    }
    for (label, runs, segs) in &found.s2 {
        if let Some(s) = s2_claims_and_table(label, runs, segs, &mut claims) {
            detail.push(s);
        }
    }
    ref_claims(&found.refs, &mut claims);
    (claims, detail)
}

fn no_data(source: &str, claim: &str) -> Claim {
    Claim {
        source: source.into(),
        claim: claim.into(),
        thesis: "-".into(),
        ours: "-".into(),
        verdict: Verdict::NoData,
        note: "no dataset of this scenario given".into(),
    }
}

/// The claims only (for tests and scripts): the first section's rows, typed.
pub fn claims(dirs: &[PathBuf]) -> Result<Vec<Claim>, AnalysisError> {
    Ok(evaluate(&gather(dirs)?).0)
}

/// The §7.3 statistics of `dir` for `scenario` (public for tests).
pub fn reference_stats(dir: &Path, scenario: &str) -> Result<RefStats, AnalysisError> {
    ref_stats(dir, scenario, 0.1)
}
