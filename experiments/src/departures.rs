//! The departures from the printed thesis that change a printed law or set-up ("beyond the
//! thesis"), each with its switch, the engine default and the value the shipped reproduction
//! uses. `formation list` prints this table; docs/DEPARTURES.md is its long form (with the
//! "filling a gap" choices, which need no switch).

/// One departure from the printed thesis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Departure {
    /// What departs (a short name).
    pub name: &'static str,
    /// The scenario key that switches it (`--set KEY=VALUE`), or `None` when there is no switch
    /// yet.
    pub key: Option<&'static str>,
    /// What the thesis prints, with its section or equation.
    pub thesis: &'static str,
    /// What the engine does instead.
    pub ours: &'static str,
    /// The engine default, as a TOML value when `key` is set.
    pub engine_default: &'static str,
    /// The value the shipped reproduction scenarios use, as a TOML value when `key` is set.
    pub reproduction: &'static str,
    /// The value that turns our addition on, as a TOML value when `key` is set: what
    /// `formation reproduce`'s "beyond the thesis" variant and the ablation sweeps set. Equal to
    /// `reproduction` when the reproduction already uses ours (no thesis value is reachable).
    pub addition: &'static str,
    /// The shipped scenarios (`experiments/scenarios/*.toml` stems) that set `reproduction`.
    pub scenarios: &'static [&'static str],
}

/// The §7.2.4 reproduction scenarios.
const S724: &[&str] = &["s724_scenario1", "s724_scenario2"];

/// Every "beyond the thesis" departure (docs/DEPARTURES.md).
pub const BEYOND_THESIS: &[Departure] = &[
    Departure {
        name: "virtual-structure consensus: commanded rotation",
        key: Some("steering.rotation_compensation"),
        thesis: "k_v consensus drives v_ij to zero (Eqs 4.9–4.10 under 5.25), no ω_f × x_ij term",
        ours: "compares v_ij with ω_f × x_ij (ω_f = u_wfz), so the structure turns at u_wfz",
        engine_default: "true",
        reproduction: "false",
        addition: "true",
        scenarios: S724,
    },
    Departure {
        name: "neighbour tracker: delay compensation",
        key: Some("estimation.tracker.compensate_delay"),
        thesis: "measurements fused as they came, as if current (§5.1.1.2, Eq 5.2)",
        ours: "refers each measurement to the current state (yaw since capture, x_cap ≈ x − d·v)",
        engine_default: "true",
        reproduction: "false",
        addition: "true",
        scenarios: &[
            "s724_scenario1",
            "s724_scenario2",
            "s721_baseline_camera",
            "s722_fov_camera",
            "s723_virtual_structure_ir",
            "s731_lf_camera_2uav",
            "s733_vs_ir_2uav",
        ],
    },
    Departure {
        name: "lost-leader trigger: only when every leader is lost",
        key: Some("steering.lost_leader_trigger"),
        thesis: "a follower hovers when a lost neighbour \"was defined as a formation leader\" \
                 (§6.1.1, L8150–8154): one lost leader",
        ours: "only when every one of its upstream neighbours (its leaders under the hierarchy, \
               MODEL §8) is lost; with one leader the same",
        engine_default: "\"all\"",
        reproduction: "\"any\"",
        addition: "\"all\"",
        scenarios: S724,
    },
    Departure {
        name: "camera: least-squares pose refinement",
        key: Some("sensor.camera.refine"),
        thesis: "P3P on three blobs, the fourth only selects and validates (§5.1.1.1, L4384–4393)",
        ours: "each validated P3P pose refined by Levenberg–Marquardt on every matched beacon; \
               reported on and off beside the camera rows (sweeps/table7_1_camera_sim90.toml, \
               s722_fov_camera_refine.toml), not in the beyond-the-thesis column or the \
               ablation, which fly Scenarios 1–2 on IR (its addition value is the printed one \
               there)",
        engine_default: "false",
        reproduction: "false",
        addition: "false",
        scenarios: &[],
    },
    Departure {
        name: "proximity avoidance",
        key: Some("control.avoidance.enabled"),
        thesis: "no avoidance term (§8.1, L11697–11706)",
        ours: "optional repulsion from the proximity sensors",
        engine_default: "false",
        reproduction: "false",
        addition: "true",
        scenarios: &["s724_scenario2"],
    },
    Departure {
        name: "Eq 5.28 formation axis: unit normalisation",
        key: Some("steering.normalise_axis"),
        thesis: "Î_Fx = mean_j of unit bearings (shorter than 1 under distortion)",
        ours: "the mean normalised to a unit axis",
        engine_default: "true",
        reproduction: "false",
        addition: "true",
        scenarios: S724,
    },
    Departure {
        name: "Scenario 2 driver (Algorithm 2 is the variant s724_scenario2_algorithm2)",
        key: Some("steering.driver"),
        thesis: "a teleoperator commands the leader (LF) or all UAVs (VS), 1.0 m/s, 0.6 rad/s \
                 (L10424–10426, L10448–10457)",
        ours: "the course teleoperator, closed loop on the centreline (teleop_course); \
               Algorithm 2 through waypoints (external) as a variant, not one of our additions: \
               the beyond-the-thesis column and the ablation keep the teleoperator \
               (sweeps/s724_scenario2_algorithm2.toml compares the two)",
        engine_default: "\"timeline\"",
        reproduction: "\"teleop_course\"",
        addition: "\"teleop_course\"",
        scenarios: &["s724_scenario2"],
    },
    Departure {
        name: "virtual-structure centre estimate: known offsets (the large-N runs use it)",
        key: Some("steering.centre_estimate"),
        thesis: "Eq 5.29: x̂_fi = mean of the measured neighbours (a local centroid)",
        ours: "\"exact\": mean of x_ij + R(Î_Fx)(−x_fj), each neighbour plus its designed offset; \
               a large-N option, not yet in the beyond-the-thesis column or the ablation (its \
               addition value is the printed one until they measure it)",
        engine_default: "\"printed\"",
        reproduction: "\"printed\"",
        addition: "\"printed\"",
        scenarios: S724,
    },
    Departure {
        name: "IR code distance (the reproduction keeps 4: 5 gives 18 codes, fewer than 32)",
        key: Some("sensor.ir.ids.d_min"),
        thesis: "32 codes at rotational Hamming distance ≥ 5 (L12190)",
        ours: "d_min = 4 (169 codes, the first 32 used); ≥ 5 gives at most 18 codes; \
               \"auto\" (the default) is 4 whenever that book holds the codes",
        engine_default: "4",
        reproduction: "4",
        addition: "4",
        scenarios: S724,
    },
    Departure {
        name: "IR channel: adaptive TDMA (identical to the a-priori TDMA up to 7 markers)",
        key: Some("sensor.ir.channel.adaptive"),
        thesis: "super-slots selected a priori (§5.1.2.1, L5290–5298; App. C); an adaptive TDMA or CSMA left for future work (L5168–5174)",
        ours: "markers move out of super-slots and code sets reported in collision (engine/src/sensors/ir/mac.rs)",
        engine_default: "true",
        reproduction: "true",
        addition: "true",
        scenarios: S724,
    },
];

/// Every switchable addition whose value differs from the reproduction's, as (key, TOML
/// value): all our additions on, derived from [`BEYOND_THESIS`] alone.
pub fn additions() -> Vec<(&'static str, &'static str)> {
    BEYOND_THESIS
        .iter()
        .filter_map(|d| d.key.map(|k| (k, d.addition)))
        .filter(|(k, v)| {
            BEYOND_THESIS
                .iter()
                .any(|d| d.key == Some(k) && d.reproduction != *v)
        })
        .collect()
}

/// Prints the "beyond the thesis" table: key, engine default, the value that turns our addition
/// on, and the reproduction value.
pub fn print_beyond_thesis() {
    println!("Beyond the thesis (switches; docs/DEPARTURES.md):");
    let key = |d: &Departure| d.key.unwrap_or("(no switch yet)");
    let w = BEYOND_THESIS
        .iter()
        .map(|d| key(d).len())
        .max()
        .unwrap_or(0);
    let wd = BEYOND_THESIS
        .iter()
        .map(|d| d.engine_default.chars().count())
        .max()
        .unwrap_or(0)
        .max("default".len());
    println!(
        "  {:<w$}  {:<wd$}  {:<8}  reproduction",
        "key", "default", "addition"
    );
    for d in BEYOND_THESIS {
        println!(
            "  {:<w$}  {:<wd$}  {:<8}  {}",
            key(d),
            d.engine_default,
            d.addition,
            d.reproduction
        );
        println!("  {:<w$}  {}", "", d.name);
    }
}

#[cfg(test)]
mod tests {
    use std::path::{Path, PathBuf};

    use super::*;
    use crate::scenario::{self, overrides};

    fn scenario_path(stem: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("scenarios")
            .join(format!("{stem}.toml"))
    }

    /// Every key resolves in `ScenarioConfig` through `--set`, with its engine default and its
    /// reproduction value (set on the first scenario named, whose set-up the value may need —
    /// the course teleoperator needs the Scenario 2 course — or on `hover`); the shipped
    /// scenarios named resolve the reproduction value.
    #[test]
    fn every_key_resolves_through_set() {
        let hover = scenario_path("hover");
        for d in BEYOND_THESIS {
            let Some(key) = d.key else {
                assert!(d.reproduction.contains("no switch yet"), "{d:?}");
                continue;
            };
            let base = d
                .scenarios
                .first()
                .map_or(hover.clone(), |s| scenario_path(s));
            for v in [d.engine_default, d.reproduction, d.addition] {
                let (_, resolved) = scenario::load_scenario(&base, &[format!("{key}={v}")])
                    .unwrap_or_else(|e| panic!("{key}={v}: {e}"));
                assert_eq!(
                    overrides::lookup(&resolved, key),
                    Some(&overrides::parse_value(v)),
                    "{key}"
                );
            }
            let (_, plain) = scenario::load_scenario(&hover, &[]).unwrap();
            assert_eq!(
                overrides::lookup(&plain, key),
                Some(&overrides::parse_value(d.engine_default)),
                "{key}: engine default"
            );
            for s in d.scenarios {
                let (_, resolved) = scenario::load_scenario(&scenario_path(s), &[]).unwrap();
                assert_eq!(
                    overrides::lookup(&resolved, key),
                    Some(&overrides::parse_value(d.reproduction)),
                    "{s}: {key}"
                );
            }
        }
    }

    /// The additions are the switches whose value differs from the reproduction's: here every
    /// boolean switch, and not the code distance (the reproduction already uses ours).
    #[test]
    fn additions_are_the_switches_the_reproduction_turns_off() {
        let a = additions();
        assert!(a.contains(&("steering.rotation_compensation", "true")));
        assert!(a.contains(&("control.avoidance.enabled", "true")));
        assert!(!a.iter().any(|(k, _)| *k == "sensor.ir.ids.d_min"));
        for (k, v) in &a {
            let d = BEYOND_THESIS.iter().find(|d| d.key == Some(k)).unwrap();
            assert_ne!(d.reproduction, *v, "{k}");
        }
    }

    /// The ablation sweeps switch exactly the departures table's additions, one at a time on
    /// the thesis's laws (plus the thesis's laws and all of them): one factor at a time.
    #[test]
    fn ablation_sweeps_switch_one_addition_at_a_time() {
        let mut want: Vec<&str> = additions().iter().map(|a| a.0).collect();
        want.sort_unstable();
        for stem in ["ablation_scenario1", "ablation_scenario2"] {
            let path = Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../sweeps")
                .join(format!("{stem}.toml"));
            let t: toml::Table = toml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
            assert_eq!(t["mode"].as_str(), Some("zip"), "{stem}");
            let axes = t["axes"].as_table().unwrap();
            // A switch is an addition's axis; a cell switches it on when it holds the
            // addition's value (a boolean, or a string such as `lost_leader_trigger = "all"`).
            let switches: Vec<(&str, Vec<bool>)> = axes
                .iter()
                .filter_map(|(k, v)| {
                    let (_, on) = additions().into_iter().find(|a| a.0 == k)?;
                    let on = overrides::parse_value(on);
                    let b: Vec<bool> = v.as_array()?.iter().map(|x| *x == on).collect();
                    Some((k.as_str(), b))
                })
                .collect();
            let mut keys: Vec<&str> = switches.iter().map(|s| s.0).collect();
            keys.sort_unstable();
            assert_eq!(keys, want, "{stem}: the switched keys");
            let cells = switches[0].1.len();
            let (mut none, mut all) = (0, 0);
            for c in 0..cells {
                let on = switches.iter().filter(|s| s.1[c]).count();
                assert!(
                    on <= 1 || on == switches.len(),
                    "{stem}: cell {c} switches {on} additions (not one factor at a time)"
                );
                none += usize::from(on == 0);
                all += usize::from(on == switches.len());
            }
            assert!(
                none > 0 && all > 0,
                "{stem}: no thesis's-laws or all-on cell"
            );
            // Every addition has its own cell.
            for s in &switches {
                assert!(
                    (0..cells).any(|c| s.1[c] && switches.iter().filter(|x| x.1[c]).count() == 1),
                    "{stem}: {} never alone",
                    s.0
                );
            }
        }
    }
}
