//! The `formation` binary as a user meets it: exit statuses, precise configuration errors,
//! nothing written on bad input, and datasets that read back with the contract's schema
//! (CONTRACT.md "Commands", "Output dataset").

use std::path::Path;
use std::process::Output;

use arrow_schema::DataType;
use experiments::output::{self, Table};

use crate::common::{HOVER, formation, refused, s, stderr, stdout, tmp, write};

/// The arguments `run FILE --out OUT EXTRA…`.
fn run_args<'a>(file: &'a str, out: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec!["run", file, "--out", s(out)];
    args.extend_from_slice(extra);
    args
}

/// Runs `formation run HOVER --out OUT EXTRA…`.
fn run_hover(out: &Path, extra: &[&str]) -> Output {
    formation(&run_args(HOVER, out, extra))
}

/// Runs `formation run FILE --out OUT [extra]` on a bad input and checks exit 2, that every
/// needle is in the message and that nothing was written.
fn rejects(file: &Path, extra: &[&str], needles: &[&str]) -> String {
    let out = tmp("rejected-out");
    refused(&run_args(s(file), &out, extra), &out, needles)
}

#[test]
fn unknown_key_names_key_position_and_nearest_valid_key() {
    let d = tmp("unknown");
    let f = write(&d, "typo.toml", "name = \"x\"\n\n[sim]\ndurtion_s = 5.0\n");
    rejects(
        &f,
        &[],
        &[
            "typo.toml:4:1",
            "unknown key `sim.durtion_s`",
            "did you mean `sim.duration_s`",
        ],
    );
}

#[test]
fn wrong_type_points_at_the_value() {
    let d = tmp("type");
    let f = write(&d, "type.toml", "[formation]\nedge_m = \"wide\"\n");
    rejects(
        &f,
        &[],
        &[
            "type.toml:2:10",
            "`formation.edge_m`",
            "string \"wide\"",
            "a number",
        ],
    );
}

#[test]
fn negative_duration_is_out_of_range() {
    let d = tmp("negative");
    let f = write(&d, "neg.toml", "[sim]\nduration_s = -5.0\n");
    rejects(&f, &[], &["neg.toml:2:14", "`sim.duration_s`", "> 0"]);
}

#[test]
fn absurd_formation_size_is_refused() {
    let d = tmp("big");
    let f = write(&d, "big.toml", "[formation]\nn_uav = 100000\n");
    rejects(
        &f,
        &[],
        &["big.toml:2:9", "`formation.n_uav`", "100000", "1..="],
    );
}

#[test]
fn physics_rate_must_be_a_multiple_of_control_rate() {
    let d = tmp("multiple");
    let f = write(
        &d,
        "rates.toml",
        "[sim]\nphysics_hz = 1000\ncontrol_hz = 300\n",
    );
    rejects(
        &f,
        &[],
        &[
            "rates.toml:2:14",
            "`sim.physics_hz`",
            "multiple of sim.control_hz",
        ],
    );
}

#[test]
fn missing_file_is_named() {
    let d = tmp("missing");
    rejects(
        &d.join("nowhere.toml"),
        &[],
        &["nowhere.toml", "cannot read"],
    );
}

#[test]
fn malformed_toml_has_line_and_column() {
    let d = tmp("malformed");
    let f = write(&d, "broken.toml", "[sim]\nduration_s = 5.0\n[formation\n");
    rejects(&f, &[], &["broken.toml:3:", "malformed TOML"]);
}

#[test]
fn bad_set_key_cites_the_override_and_suggests() {
    rejects(
        Path::new(HOVER),
        &["--set", "uncertainty.psi_bdeg=10"],
        &[
            "--set uncertainty.psi_bdeg=10",
            "unknown key `uncertainty.psi_bdeg`",
            "did you mean `uncertainty.psi_b_deg`",
        ],
    );
    rejects(
        Path::new(HOVER),
        &["--set", "sim.duration_s=-1"],
        &["--set sim.duration_s=-1", "`sim.duration_s`"],
    );
}

#[test]
fn non_empty_out_is_refused_without_force() {
    let out = tmp("nonempty");
    let keep = write(&out, "notes.txt", "mine");
    let o = run_hover(&out, &["--quiet"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
    let entries: Vec<_> = std::fs::read_dir(&out).unwrap().collect();
    assert_eq!(entries.len(), 1, "nothing else may be written");
    assert_eq!(std::fs::read_to_string(&keep).unwrap(), "mine");

    // --force replaces the dataset and leaves the user's file alone.
    let o = run_hover(&out, &["--force", "--quiet", "--set", "sim.duration_s=2"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(out.join("runs").is_dir());
    assert_eq!(std::fs::read_to_string(&keep).unwrap(), "mine");
    std::fs::remove_dir_all(&out).unwrap();
}

/// The summary line never prints NaN: a run past the take-off gives its M1 figures, a
/// characterisation run (no formation) says it has none.
#[test]
fn the_summary_line_gives_m1_or_says_why_not() {
    let out = tmp("summary");
    let o = run_hover(&out, &["--set", "sim.duration_s=6"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let summary = stdout(&o);
    assert!(summary.contains("M1 max "), "{summary}");
    assert!(!summary.contains("NaN"), "{summary}");
    std::fs::remove_dir_all(&out).unwrap();
    let scen = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/s712_ir_characterization.toml"
    );
    let o = formation(&[
        "run",
        scen,
        "--set",
        "characterization.dwell_s=0.02",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let summary = stdout(&o);
    assert!(
        summary.contains("no M1 (a sensor characterisation run"),
        "{summary}"
    );
    assert!(!summary.contains("NaN"), "{summary}");
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn run_writes_a_dataset_with_the_contract_schema() {
    let out = tmp("run");
    let o = run_hover(
        &out,
        &[
            "--seed",
            "3",
            "--set",
            "sim.duration_s=2",
            "--set",
            "uncertainty.psi_b_deg=5",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let summary = stdout(&o);
    assert!(summary.starts_with("ok "), "{summary}");
    // 2 s is shorter than the take-off (OPERATING from t = 3 s): no M1 sample, said in words.
    assert!(summary.contains("no M1 samples"), "{summary}");
    assert!(!summary.contains("NaN"), "{summary}");

    let batches = output::read_table(&out, Table::Runs).unwrap();
    assert_eq!(batches.iter().map(|b| b.num_rows()).sum::<usize>(), 1);
    let schema = batches[0].schema();
    use DataType::*;
    for (col, ty) in [
        ("run_id", Utf8),
        ("sweep", Utf8),
        ("scenario", Utf8),
        ("seed", UInt64),
        ("n_uav", Int64),
        ("psi_b_deg", Float64),
        ("steering", Utf8),
        ("sensor", Utf8),
        ("fov_control", Boolean),
        ("course", Utf8),
        ("m1_max_m", Float64),
        ("m1_mean_m", Float64),
        ("m1_final_m", Float64),
        ("broke", Boolean),
        ("recovered", Boolean),
        ("m2_fail", Boolean),
        ("collisions", Int64),
        ("sim_time_s", Float64),
        ("wall_time_s", Float64),
        ("status", Utf8),
        ("error", Utf8),
        ("config_toml", Utf8),
        ("rate_hz", Float64),
    ] {
        let f = schema
            .field_with_name(col)
            .unwrap_or_else(|_| panic!("column {col} missing"));
        assert_eq!(f.data_type(), &ty, "{col}");
    }
    assert!(schema.field_with_name("error").unwrap().is_nullable());

    let rows = output::read_runs(&out).unwrap();
    let r = &rows[0];
    assert_eq!(r.scenario, "hover");
    assert_eq!(r.seed, 3);
    assert_eq!(r.n_uav, 4);
    assert_eq!(r.psi_b_deg, 5.0);
    assert_eq!(r.sensor, "ideal");
    assert_eq!(r.steering, "leader_follower");
    assert_eq!(r.run_id.len(), 16);
    // config_toml re-runs the row exactly: same run id from the stored config.
    let cfg: engine::config::ScenarioConfig = toml::from_str(&r.config_toml).unwrap();
    assert_eq!(experiments::runid::run_id(&cfg, 3), r.run_id);

    assert!(out.join("manifest.json").is_file());
    assert!(out.join("_SUCCESS").is_file());
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["scenario"], "hover");
    assert_eq!(m["provenance"]["engine_version"], engine::ENGINE_VERSION);
    assert_eq!(m["counts"]["ok"], 1);
    // No series without --trace, no temporaries anywhere.
    assert!(!out.join("series").exists());
    for e in std::fs::read_dir(out.join("runs")).unwrap() {
        assert!(!e.unwrap().file_name().to_string_lossy().starts_with('.'));
    }
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn trace_writes_series() {
    let out = tmp("trace");
    let o = run_hover(&out, &["--trace", "--quiet", "--set", "sim.duration_s=2"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).is_empty(), "--quiet prints nothing");
    let series = output::read_table(&out, Table::Series).unwrap();
    let rows: usize = series.iter().map(|b| b.num_rows()).sum();
    assert!(rows > 0);
    let s = series[0].schema();
    for c in ["run_id", "t_s", "uav", "x_m", "y_m", "z_m", "yaw_deg"] {
        assert!(s.field_with_name(c).is_ok(), "series column {c}");
    }
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_failed_run_is_written_and_exits_1() {
    let out = tmp("diverged");
    let o = run_hover(
        &out,
        &[
            "--quiet",
            "--set",
            "sim.duration_s=2",
            "--set",
            "debug.nan_at_s=1.0",
        ],
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let ids = output::read_run_ids(&out).unwrap();
    assert_eq!(ids.len(), 1);
    assert_eq!(ids[0].1, "diverged");
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn check_reports_ok_and_errors() {
    let o = formation(&["check", HOVER]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).contains("OK"));

    let d = tmp("check");
    let bad = write(&d, "bad.toml", "[sim]\nduration_s = 0.0\n");
    let o = formation(&["check", HOVER, bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stdout(&o).contains("OK"));
    assert!(stderr(&o).contains("bad.toml:2:14"), "{}", stderr(&o));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn list_shows_bundled_scenarios() {
    let o = formation(&["list"]);
    assert_eq!(o.status.code(), Some(0));
    assert!(stdout(&o).contains("hover"), "{}", stdout(&o));
}

#[test]
fn bad_usage_exits_2() {
    assert_eq!(formation(&["run"]).status.code(), Some(2));
    assert_eq!(
        formation(&["run", HOVER, "--sed", "1"]).status.code(),
        Some(2)
    );
    assert_eq!(
        formation(&["run", HOVER, "--seed", "-1"]).status.code(),
        Some(2)
    );
    assert_eq!(formation(&["frobnicate"]).status.code(), Some(2));
    assert_eq!(formation(&["--help"]).status.code(), Some(0));
}

#[test]
fn reproduce_quick_writes_one_report_with_the_thesis_claims_beside_ours() {
    // The whole pipeline on the reduced plan: every bundled study runs, the report opens with
    // the comparison table and carries a verdict for the §7.2.4 claims and the §7.3 references.
    let out = tmp("reproduce");
    let args = [
        "reproduce",
        "--quick",
        "--no-plots",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ];
    let o = formation(&args);
    assert!(
        o.status.code() == Some(0),
        "exit {:?}: {}",
        o.status.code(),
        stderr(&o)
    );
    let md = std::fs::read_to_string(out.join("report/report.md")).unwrap();
    assert!(
        md.starts_with("# Thesis comparison"),
        "{}",
        &md[..200.min(md.len())]
    );
    for needle in [
        "VS has lower M1 than LF for every N and ψ_b",
        "M2 of VS vs LF",
        "VS 25 %, LF 41.5 %",
        "2-UAV LF, camera, 1.5 m (flights)",
        "2-UAV VS, IR, 2.26 m (flights)",
        "Reproduction wall time",
        "Table 7.2 analogue",
    ] {
        assert!(md.contains(needle), "report.md lacks `{needle}`");
    }
    assert!(!md.contains("no data"), "a study produced no data:\n{md}");
    // Every claim of §7.1–7.2 (and §7.3's references) has its own verdict row, computed from
    // the quick run's datasets: none is missing and none lacks data.
    let dirs: Vec<std::path::PathBuf> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("runs").is_dir())
        .collect();
    let claims = analysis::thesis::claims(&dirs).unwrap();
    use analysis::thesis::Verdict;
    let row = |words: &str| {
        claims
            .iter()
            .find(|c| c.claim.contains(words))
            .unwrap_or_else(|| panic!("no verdict row for `{words}`"))
    };
    for words in [
        // Table 7.1 and Fig 7.6 / Eq 5.6.
        "camera range error up to 3 m",
        "camera range error at 3.5 m",
        "camera bearing error",
        "camera elevation error",
        "camera attitude",
        "camera measuring frequency",
        "camera measuring delay",
        "grows as Eq 5.6 predicts",
        // Table 7.2 and the calibration.
        "IR range error (absolute)",
        "IR range error (relative to range)",
        "healthy receivers, elevation ≤ 45°",
        "healthy receivers, elevation 60–75°",
        "IR bearing error, damaged section",
        "IR elevation error",
        "IR attitude error, mean",
        "IR attitude error, static",
        "IR relative velocity error",
        "IR measuring frequency",
        "IR measuring delay",
        "calibration recovers a receiver mounted at 55°",
        // §7.2.1–§7.2.3.
        "does not re-converge after the leader moves",
        "neighbours leave the view",
        "re-converges after every leader move",
        "apertures converge",
        "bisector ends on the sensor direction",
        "distorts much less",
        "centre estimate follows",
        // §7.2.4 and §7.3.
        "VS has lower M1 than LF for every N and ψ_b",
        "M2 of VS vs LF",
        "VS has lower M1 than LF on every segment",
        "2-UAV LF, camera, 1.5 m (flights)",
        "2-UAV VS, IR, 2.26 m (flights)",
    ] {
        assert_ne!(row(words).verdict, Verdict::NoData, "{words}");
    }
    // Delays are configured constants: modelled, never a reproduction.
    for words in ["camera measuring delay", "IR measuring delay"] {
        assert_eq!(row(words).verdict, Verdict::Modelled, "{words}");
    }
    // Fig 7.20 twice: the beyond-the-thesis runs answer the same claims, in their own column.
    let beyond = analysis::thesis::beyond_claims(&dirs).unwrap();
    for words in [
        "VS has lower M1 than LF for every N and ψ_b",
        "M2 of VS vs LF",
    ] {
        let c = row(words);
        assert!(
            beyond
                .iter()
                .any(|b| b.source == c.source && b.claim == c.claim),
            "no beyond-the-thesis figure for `{words}`"
        );
    }
    assert!(md.contains(analysis::thesis::BEYOND_COLUMN));
    // The beyond variant's sweep sets every addition of the departures table.
    let beyond_sweep =
        std::fs::read_to_string(out.join("sweeps/fig7_20_scenario1_beyond.toml")).unwrap();
    for (k, v) in experiments::departures::additions() {
        assert!(
            beyond_sweep.contains(&format!("\"{k}\" = {v}")),
            "{k} = {v} not set in:\n{beyond_sweep}"
        );
    }
    // The reduced sweep definitions that ran are on disk, and a second call resumes (runs
    // nothing new, same report).
    assert!(out.join("sweeps/fig7_20_scenario1.toml").is_file());
    let again = formation(&args);
    assert_eq!(again.status.code(), Some(0), "{}", stderr(&again));
}
