//! `formation scalability --quick`: the scalability study's pipeline on its reduced plan (2
//! seeds, N ≤ 50) — both sweeps run, the report carries every section, the verdicts and the
//! figures, and the thesis-sized formation (N = 6) keeps its integrity on both sensors.

use crate::common::{formation, stderr, tmp};

#[test]
fn scalability_quick_writes_its_report_with_verdicts_figures_and_n_up_to_50() {
    let out = tmp("scalability");
    let args = [
        "scalability",
        "--quick",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ];
    let o = formation(&args);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let report = out.join("report");
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    assert!(
        md.starts_with("# Scalability study"),
        "{}",
        &md[..200.min(md.len())]
    );
    for needle in [
        "Scalability: M1, M2 and time to break vs N",
        "Scalability: the IR channel vs N",
        "Scalability: cost per vehicle vs N",
        "Scalability: verdicts",
        "ideal: VS stays below LF",
        "ir VS: holds the formation",
        "Scalability: wall time of the study",
        "scalability_m1_vs_n.png",
        "scalability_m2_vs_n.png",
    ] {
        assert!(md.contains(needle), "report.md lacks `{needle}`");
    }
    for f in ["scalability_m1_vs_n.png", "scalability_m2_vs_n.svg"] {
        assert!(report.join(f).is_file(), "{f}");
    }
    // The results table: one row per sensor × mode × N, N ≤ 50 only, 2 runs each.
    let csv = std::fs::read_to_string(report.join("scalability_results.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    let ns: std::collections::BTreeSet<i64> = rows.iter().map(|r| r[2].parse().unwrap()).collect();
    assert_eq!(ns.into_iter().collect::<Vec<_>>(), vec![6, 12, 25, 50]);
    assert_eq!(rows.len(), 2 * 2 * 4, "{csv}");
    for r in &rows {
        assert_eq!(r[3], "2", "{r:?}");
        // The thesis's own size (§7.2.4, Fig 7.20a,b): Scenario 1 keeps its integrity.
        if r[2] == "6" {
            assert_eq!(r[9], "0", "M2 failures at N = 6: {r:?}");
        }
    }
    // The reduced sweeps are on disk, and a second call resumes (nothing new to run).
    assert!(out.join("sweeps/scalability_ir.toml").is_file());
    let again = formation(&args);
    assert_eq!(again.status.code(), Some(0), "{}", stderr(&again));
}
