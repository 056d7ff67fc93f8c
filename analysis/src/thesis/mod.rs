//! `formation report --compare-thesis` and `formation reproduce`: the thesis's claims set beside
//! what the datasets show, one line per claim with a plain verdict.
//!
//! The claims are the ones the thesis states in words or numbers (§7.2.4, L10466–10539; §7.3,
//! L10750, L10766, L11132; Tables 7.1/7.2 through their own sections, their rates and delays
//! also here, as `modelled` rows: a delay is a configured constant, a rate is fixed by one).
//! Fig 7.20 is printed only as bars in the thesis, so its *orderings* are the claims (VS below
//! LF in every cell and every segment; LF worst in curve2 and the clutter; both bad in the
//! bottleneck) and M2 = 25 % / 41.5 % its only numbers. The §7.3 flight statistics are reference
//! points, not targets: the thesis found its simulation's errors smaller than its flights'
//! (§7.3.3, L11088).
//!
//! The claims themselves — source, words, the thesis's figure, the kind of test, its bound, the
//! metric it reads, the note — are one table, `claims.toml` ([`claims`](mod@claims)), which docs/CLAIMS.md
//! prints; the modules here compute our side of each and [`claims::judge`] gives the verdict.
//! Every figure is computed from the `runs`, `segments`, `series` and `measurements` tables,
//! which hold ground-truth metrics (MODEL §9); nothing is read from the thesis but the figures
//! of that table.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::AnalysisError;
use crate::aggregate::{self, M2Counts};
use crate::load::Run;
use crate::report::Section;
use crate::stats::{PAIRED_T, Proportion, Resolution};
use crate::tables::{Align, Table};

mod ablation;
pub mod claims;
mod fig7_20ab;
mod fig7_20c;
mod gather;
mod reference;
mod s72;
mod sensors;

use fig7_20ab::{s1_cells, s1_claims, s1_table};
use fig7_20c::s2_claims_and_table;
use gather::{Found, gather};
use reference::{ref_claims, ref_stats};

pub use reference::RefStats;

/// Scenario names the comparison recognises (the bundled scenario files' `name`).
pub const SCENARIO1: &str = "s724_scenario1";
/// Scenario 2.
pub const SCENARIO2: &str = "s724_scenario2";
/// §7.3.1 reference set-up.
pub const REF_LF_CAMERA: &str = "s731_lf_camera_2uav";
/// §7.3.3 reference set-up.
pub const REF_VS_IR: &str = "s733_vs_ir_2uav";

/// The CSV columns of an LF-against-VS row (Fig 7.20a/b per cell, Fig 7.20c per segment): each
/// mode's pooled M1, the paired difference, its verdict and each mode's mean M1 maximum.
const MODES_CSV: &[&str] = &[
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
];

const LF: &str = "leader_follower";
const VS: &str = "virtual_structure";
/// How a claim fares, by the test its row names ([`crate::stats`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// An ordering or trend: the 95 % interval of the paired difference excludes zero on the
    /// thesis's side. A proportion: the thesis's value lies inside our Wilson 95 % interval.
    Reproduced,
    /// An ordering or trend: the interval of the difference holds zero (or there are too few
    /// pairs), so our data cannot tell.
    NotResolved,
    /// An ordering or trend: the interval excludes zero on the other side. A proportion: the
    /// thesis's value lies outside our interval.
    Differs,
    /// A reference point, not a target (§7.3 flights).
    Reference,
    /// A constant of the model set from the thesis (a delay, shown as `modelled: …`), or a
    /// figure measured from the data but fixed by such constants (a sensor's rate): it checks
    /// the model, not a reproduction.
    Modelled,
    /// The datasets given hold nothing to test it.
    NoData,
}

impl Verdict {
    fn label(self) -> &'static str {
        match self {
            Verdict::Reproduced => "reproduced",
            Verdict::NotResolved => "not resolved",
            Verdict::Differs => "DIFFERS",
            Verdict::Reference => "reference",
            Verdict::Modelled => "modelled",
            Verdict::NoData => "no data",
        }
    }
}

impl From<Resolution> for Verdict {
    fn from(r: Resolution) -> Self {
        match r {
            Resolution::Holds => Verdict::Reproduced,
            Resolution::Reversed => Verdict::Differs,
            Resolution::Unresolved => Verdict::NotResolved,
        }
    }
}

/// The note of an "every cell / every segment" ordering claim: what Δ is (LF − VS of `what`, per
/// seed), then the comparisons that did not hold and those with too few pairs to test.
pub(super) fn paired_note(what: &str, exceptions: &[String], untestable: &[String]) -> String {
    let mut note = if exceptions.is_empty() {
        format!("Δ = LF − VS of {what}, per seed")
    } else {
        format!(
            "Δ = LF − VS per seed; not resolved or reversed: {}",
            exceptions.join("; ")
        )
    };
    if !untestable.is_empty() {
        note.push_str(&format!("; untestable: {}", untestable.join(", ")));
    }
    note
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
pub(super) fn pooled(runs: &[&Run]) -> (f64, f64, usize) {
    let ok: Vec<&&Run> = runs.iter().filter(|r| r.status == "ok").collect();
    let parts: Vec<(i64, f64, f64)> = ok
        .iter()
        .map(|r| (r.m1_samples, r.m1_mean_m, r.m1_std_m))
        .collect();
    let (m, s, _) = aggregate::pool(&parts);
    (m, s, ok.len())
}

/// M2 over every run that has a row (diverged and panicked runs are failures).
pub(super) fn m2_counts(runs: &[&Run]) -> M2Counts {
    M2Counts::of(runs.iter().copied())
}

/// Each ok run's `value`, by seed (a diverged or panicked run has no meaningful M1). A seed
/// met twice keeps its first run.
pub(super) fn by_seed(runs: &[&Run], value: impl Fn(&Run) -> f64) -> BTreeMap<u64, f64> {
    let mut m = BTreeMap::new();
    for r in runs.iter().filter(|r| r.status == "ok") {
        m.entry(r.seed).or_insert_with(|| value(r));
    }
    m
}

/// Mean over the ok runs that have it of `value` (NaN when none).
pub(super) fn mean_ok(runs: &[&Run], value: fn(&Run) -> Option<f64>) -> f64 {
    let v: Vec<f64> = runs
        .iter()
        .filter(|r| r.status == "ok")
        .filter_map(|r| value(r))
        .collect();
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// "speed 0.62 / turn 0.30": the mean follow ratios of the ok runs ('-' where never commanded).
pub(super) fn follow_text(runs: &[&Run]) -> String {
    format!(
        "speed {} / turn {}",
        f(mean_ok(runs, |r| r.follow_speed_ratio), 2),
        f(mean_ok(runs, |r| r.follow_turn_ratio), 2)
    )
}

pub(super) fn f(x: f64, d: usize) -> String {
    if x.is_finite() {
        format!("{x:.d$}")
    } else {
        "-".into()
    }
}

pub(super) fn pm(m: f64, s: f64) -> String {
    format!("{} ± {}", f(m, 3), f(s, 3))
}

/// M2 as a percentage with its counts and Wilson 95 % interval.
pub(super) fn pct(m: &M2Counts) -> String {
    if m.runs == 0 {
        return "-".into();
    }
    let p = Proportion::new(m.failures(), m.runs);
    format!(
        "{:.1} % ({}; 95 % CI {:.1}–{:.1})",
        100.0 * m.failures() as f64 / m.runs as f64,
        m.describe(),
        100.0 * p.ci.0,
        100.0 * p.ci.1
    )
}

/// `label` as a file-name stem.
pub(super) fn slug(label: &str) -> String {
    label
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect::<String>()
        .trim_matches('_')
        .to_string()
}

/// The claims table and the per-cell / per-segment tables behind it, for every dataset in
/// `dirs` that holds a recognised scenario. The Table 7.1/7.2 accuracy figures come with the
/// datasets' own reports (their sections print the thesis's bounds beside ours); their rates and
/// delays are rows here too, judged `modelled`.
pub fn sections(dirs: &[PathBuf]) -> Result<Vec<Section>, AnalysisError> {
    let found = gather(dirs)?;
    let (mut claims, mut detail) = evaluate(&found);
    let (beyond, beyond_detail) = beyond(&found);
    detail.extend(beyond_detail);
    detail.extend(
        found
            .ablation
            .iter()
            .map(|(name, runs)| ablation::ablation_section(name, runs)),
    );
    // A scenario without a dataset: its first claim, marked so.
    for (seen, id) in [
        (!found.s1.is_empty(), "s1_vs_below_lf_every_cell"),
        (!found.s2.is_empty(), "s2_m2"),
        (!found.s721.is_empty(), "s721_no_reconvergence"),
        (!found.s722.is_empty(), "s722_reconverges"),
        (!found.s723.is_empty(), "s723_vs_much_less"),
    ] {
        if !seen {
            claims.push(no_data(id));
        }
    }
    let mut t = Table {
        headers: [
            "source",
            "claim",
            "thesis",
            "ours",
            "verdict",
            "note",
            BEYOND_COLUMN,
        ]
        .map(String::from)
        .to_vec(),
        align: vec![Align::Left; 7],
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
            beyond
                .get(&(c.source.clone(), c.claim.clone()))
                .map_or_else(
                    || "-".into(),
                    |b| format!("{} — {}", b.ours, b.verdict.label()),
                ),
        ]);
    }
    let mut out = vec![Section {
        title: "Thesis comparison — each claim beside our figure".into(),
        slug: "thesis_claims".into(),
        table: t,
        notes: vec![
            format!(
                "Verdicts. An ordering or trend claim (VS below LF, M1 grows with ψ_b, worst in \
                 a segment) is tested on the per-seed differences of runs over the same seeds \
                 ({PAIRED_T}: Student t, 95 % interval of the mean difference, n − 1 degrees of \
                 freedom; Δ is oriented so that the thesis's claim reads Δ > 0): reproduced = \
                 the interval excludes zero on the thesis's side; DIFFERS = it excludes zero on \
                 the other side; not resolved = it holds zero, or there are fewer than two \
                 pairs. A claim over several cells or segments is reproduced only when every \
                 test is, DIFFERS when any test is; a comparison with fewer than two pairs \
                 cannot be tested and is named as untestable instead (no testable one: not \
                 resolved). A proportion (M2) is reproduced when the \
                 thesis's value lies inside our Wilson 95 % interval, DIFFERS when outside. M2 \
                 counts every run that has a row: diverged and panicked runs are failures of \
                 integrity, shown separately too; M1 is over ok runs only (a diverged run has \
                 no meaningful M1). reference = a §7.3 flight figure, not a target (L11088). \
                 modelled = not a reproduction either: a constant of the model set from the \
                 thesis (the sensors' delays, shown as \"modelled: …\" and never as measured, \
                 since the measurements table has no delivery time), or a figure measured from \
                 the data but fixed by such constants (the sensors' rates, set by the camera's \
                 frame-processing time and the IR slot schedule)."
            ),
            format!(
                "{BEYOND_COLUMN}: the same claim on the Fig 7.20 runs with every addition beyond the \
             thesis switched on (the switches of docs/DEPARTURES.md whose reproduction value \
             differs from ours; `formation reproduce` runs them with fewer seeds, see the wall \
             time table), judged by the same rule: ours — verdict. '-' where the claim has no \
             such run."
            ),
        ],
    }];
    out.extend(detail);
    Ok(out)
}

/// The claims table's column of the "beyond the thesis" runs.
pub const BEYOND_COLUMN: &str = "beyond the thesis (all additions on)";

/// The Fig 7.20 claims of the "beyond the thesis" datasets, keyed by (source, claim) as the
/// thesis-law runs' claims read, and their per-cell / per-segment tables.
fn beyond(found: &Found) -> (BTreeMap<(String, String), Claim>, Vec<Section>) {
    let mut claims = Vec::new();
    let mut detail = Vec::new();
    for (base, label, runs) in &found.s1_beyond {
        let cells = s1_cells(runs);
        s1_claims(base, &cells, &mut claims);
        detail.push(s1_table(&format!("{label}, beyond the thesis"), &cells));
    }
    for (base, label, runs, segs) in &found.s2_beyond {
        if let Some(mut s) = s2_claims_and_table(base, runs, segs, &mut claims) {
            s.title = format!(
                "Fig 7.20c analogue — Scenario 2, M1 per segment ({label}, beyond the thesis)"
            );
            s.slug = format!("fig7_20c_{}", slug(label));
            detail.push(s);
        }
    }
    let map = claims
        .into_iter()
        .map(|c| ((c.source.clone(), c.claim.clone()), c))
        .collect();
    (map, detail)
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
    s72::fov_claims(&found.s721, &found.s722, &mut claims);
    s72::steer_claims(&found.s723, &mut claims);
    ref_claims(&found.refs, &mut claims);
    claims.extend(found.sensors.iter().cloned());
    (claims, detail)
}

/// The row `id` where no dataset of its scenario was given.
fn no_data(id: &str) -> Claim {
    let row = claims::spec(id);
    Claim {
        source: row.source.clone(),
        claim: row.claim.replace("{label}", "no dataset"),
        thesis: row.thesis.clone(),
        ours: "-".into(),
        verdict: Verdict::NoData,
        note: "no dataset of this scenario given".into(),
    }
}

/// The "beyond the thesis" claims (for tests and scripts), as the thesis-law claims they sit
/// beside read them.
pub fn beyond_claims(dirs: &[PathBuf]) -> Result<Vec<Claim>, AnalysisError> {
    Ok(beyond(&gather(dirs)?).0.into_values().collect())
}

/// The claims only (for tests and scripts): the first section's rows, typed.
pub fn claims(dirs: &[PathBuf]) -> Result<Vec<Claim>, AnalysisError> {
    Ok(evaluate(&gather(dirs)?).0)
}

/// The §7.3 statistics of `dir` for `scenario` (public for tests).
pub fn reference_stats(dir: &Path, scenario: &str) -> Result<RefStats, AnalysisError> {
    ref_stats(dir, scenario, 0.1)
}

/// Made-up runs for the verdict tests.
#[cfg(test)]
pub(super) mod fake {
    use crate::load::Run;

    /// One run of `mode` at (N, ψ_b, seed) with per-run M1 mean `m1` \[m\].
    pub fn run(mode: &str, n: i64, psi: f64, seed: u64, m1: f64, status: &str) -> Run {
        Run {
            run_id: format!("{mode}-{n}-{psi}-{seed}"),
            status: status.into(),
            cell: Vec::new(),
            m1_max_m: 2.0 * m1,
            m1_mean_m: m1,
            m1_std_m: 0.1,
            m1_samples: 100,
            m2_fail: false,
            broke: false,
            scenario: super::SCENARIO1.into(),
            steering: mode.into(),
            n_uav: n,
            psi_b_deg: psi,
            seed,
            collisions: 0,
            sim_time_s: 10.0,
            wall_time_s: 0.1,
            follow_speed_ratio: None,
            follow_turn_ratio: None,
        }
    }
}
