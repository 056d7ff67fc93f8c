//! The switches of the departures from the printed thesis (docs/DEPARTURES.md) as a user meets
//! them: the shipped §7.2.4 scenarios resolve the thesis's law, `--set` turns our addition back
//! on and changes the run, and `formation list` prints the table.

use std::path::Path;

use arrow_array::{Array, Float64Array, StringArray};
use experiments::output::{self, Table};
use experiments::scenario::{self, lookup};

use crate::common::{formation, s, stderr, stdout, tmp};

const S724_1: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/s724_scenario1.toml");

/// `(config_toml, m1_mean_m)` of the one run in `out`.
fn run_row(out: &Path) -> (String, f64) {
    let batches = output::read_table(out, Table::Runs).unwrap();
    let b = &batches[0];
    let col = |name: &str| b.column(b.schema().index_of(name).unwrap()).clone();
    let cfg = col("config_toml");
    let cfg = cfg.as_any().downcast_ref::<StringArray>().unwrap();
    let m1 = col("m1_mean_m");
    let m1 = m1.as_any().downcast_ref::<Float64Array>().unwrap();
    assert_eq!(b.num_rows(), 1);
    (cfg.value(0).to_string(), m1.value(0))
}

/// Scenario 1 of §7.2.4, virtual structure, N = 4, seed 1, with `extra` overrides.
fn run_s724(name: &str, extra: &[&str]) -> (String, f64) {
    let out = tmp(name);
    let mut args = vec![
        "run",
        S724_1,
        "--seed",
        "1",
        "--set",
        "formation.n_uav=4",
        "--out",
        s(&out),
        "--quiet",
    ];
    for e in extra {
        args.extend(["--set", e]);
    }
    let o = formation(&args);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let row = run_row(&out);
    std::fs::remove_dir_all(&out).unwrap();
    row
}

#[test]
fn s724_resolves_the_printed_consensus_and_the_override_changes_m1() {
    let o = formation(&["check", S724_1]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for sc in ["s724_scenario1", "s724_scenario2"] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("scenarios")
            .join(format!("{sc}.toml"));
        let (_, resolved) = scenario::load_scenario(&path, &[]).unwrap();
        assert_eq!(
            lookup(&resolved, "steering.rotation_compensation"),
            Some(&toml::Value::Boolean(false)),
            "{sc}"
        );
    }
    let (cfg_off, m1_off) = run_s724("rc-off", &[]);
    let (cfg_on, m1_on) = run_s724("rc-on", &["steering.rotation_compensation=true"]);
    assert!(
        cfg_off.contains("rotation_compensation = false"),
        "{cfg_off}"
    );
    assert!(cfg_on.contains("rotation_compensation = true"), "{cfg_on}");
    // Measured (seed 1, N = 4): M1 mean 0.042 m with the printed consensus, 0.117 m with the
    // ω_f × x_ij term — the structure then actually turns at u_wfz.
    assert!(
        (m1_off - m1_on).abs() > 0.01,
        "M1 {m1_off} (printed) vs {m1_on} (with ω_f × x_ij)"
    );
}

#[test]
fn list_prints_the_beyond_the_thesis_table() {
    let o = formation(&["list"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let out = stdout(&o);
    let at = out.find("Beyond the thesis").expect("the table is printed");
    assert!(out.find("Scenarios:").unwrap() < at, "{out}");
    for d in experiments::departures::BEYOND_THESIS {
        assert!(
            out[at..].contains(d.key.unwrap_or("(no switch yet)")),
            "{out}"
        );
        assert!(out[at..].contains(d.name), "{out}");
    }
}
