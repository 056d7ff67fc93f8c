//! Finding the thesis's scenarios in the datasets given: Scenario 1 and 2 runs per variant of
//! the sweep (with Scenario 2's segments), the §7.3 reference statistics, and the Table 7.1/7.2
//! rate and delay rows of the characterisation datasets.

use std::collections::BTreeMap;
use std::path::PathBuf;

use super::reference::{RefStats, ref_stats};
use super::s72::{self, FovRun, S721, S722, S723, SteerRun};
use super::sensors::sensor_claims;
use super::{REF_LF_CAMERA, REF_VS_IR, SCENARIO1, SCENARIO2};
use crate::AnalysisError;
use crate::load::{self, Run, Runs, SegmentRow};
use crate::schema::Table;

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

/// A sweep whose name ends so holds the Fig 7.20 scenarios with every addition on (`formation
/// reproduce` writes them as `fig7_20_scenario*_beyond`).
pub const BEYOND_SUFFIX: &str = "_beyond";
/// A sweep whose name starts so switches one addition at a time (`sweeps/ablation_*.toml`).
pub const ABLATION_PREFIX: &str = "ablation_";

/// Everything the comparison found in the datasets.
#[derive(Default)]
pub(super) struct Found {
    /// Scenario 1 runs per (variant, dataset).
    pub(super) s1: Vec<(String, Vec<Run>)>,
    /// Scenario 2 runs and their segments, per (variant, dataset).
    pub(super) s2: Vec<(String, Vec<Run>, Vec<SegmentRow>)>,
    /// §7.3 reference statistics: (scenario, stats).
    pub(super) refs: Vec<(String, RefStats)>,
    /// The Table 7.1/7.2 rows of the characterisation datasets.
    pub(super) sensors: Vec<super::Claim>,
    /// "Beyond the thesis" Scenario 1 runs (every addition on) per (base label, dataset
    /// label): the base label is the thesis-law dataset's, so their claims read alike.
    pub(super) s1_beyond: Vec<(String, String, Vec<Run>)>,
    /// The same for Scenario 2, with the segments.
    pub(super) s2_beyond: Vec<(String, String, Vec<Run>, Vec<SegmentRow>)>,
    /// Ablation datasets (one addition at a time): (dataset name, runs table).
    pub(super) ablation: Vec<(String, Runs)>,
    /// §7.2.1 runs (baseline, camera).
    pub(super) s721: Vec<FovRun>,
    /// §7.2.2 runs (aperture control, camera).
    pub(super) s722: Vec<FovRun>,
    /// §7.2.3 runs (VS and LF with the external system).
    pub(super) s723: Vec<SteerRun>,
    /// Whether any §7.2.1–§7.2.3 dataset was given (by scenario).
    pub(super) s72_seen: [bool; 3],
}

/// Everything the comparison can use in `dirs`.
pub(super) fn gather(dirs: &[PathBuf]) -> Result<Found, AnalysisError> {
    let mut found = Found::default();
    for dir in dirs {
        if load::table_files(dir, Table::Runs)?.is_empty() {
            continue;
        }
        if !load::table_files(dir, Table::Measurements)?.is_empty() {
            found.sensors.extend(sensor_claims(dir)?);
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
        // One addition at a time on the thesis's laws: its own table, no thesis claims.
        if runs.sweeps.iter().any(|s| s.starts_with(ABLATION_PREFIX)) {
            found.ablation.push((name, runs));
            continue;
        }
        // Every addition on: the same claims, shown beside the thesis-law ones.
        let beyond = runs.sweeps.iter().any(|s| s.ends_with(BEYOND_SUFFIX));
        let base = name
            .strip_suffix(BEYOND_SUFFIX)
            .unwrap_or(&name)
            .to_string();
        let mut by_variant: BTreeMap<(String, String), Vec<Run>> = BTreeMap::new();
        for r in &runs.rows {
            by_variant
                .entry((r.scenario.clone(), variant(&runs, r)))
                .or_default()
                .push(r.clone());
        }
        let label_of = |name: &str, v: &str| {
            if v.is_empty() {
                name.to_string()
            } else {
                format!("{name} [{v}]")
            }
        };
        let label = |v: &str| label_of(&name, v);
        let segments = if by_variant.keys().any(|(s, _)| s == SCENARIO2) {
            load::load_segments(dir)?
        } else {
            Vec::new()
        };
        for ((scenario, v), rs) in by_variant {
            match scenario.as_str() {
                SCENARIO1 if beyond => found.s1_beyond.push((label_of(&base, &v), label(&v), rs)),
                SCENARIO1 => found.s1.push((label(&v), rs)),
                SCENARIO2 => {
                    let ids: std::collections::HashSet<&str> =
                        rs.iter().map(|r| r.run_id.as_str()).collect();
                    let segs = segments
                        .iter()
                        .filter(|s| ids.contains(s.run_id.as_str()))
                        .cloned()
                        .collect();
                    if beyond {
                        found
                            .s2_beyond
                            .push((label_of(&base, &v), label(&v), rs, segs));
                    } else {
                        found.s2.push((label(&v), rs, segs));
                    }
                }
                S721 if !found.s72_seen[0] => {
                    found.s72_seen[0] = true;
                    found.s721 = s72::fov_runs(dir, S721)?;
                }
                S722 if !found.s72_seen[1] => {
                    found.s72_seen[1] = true;
                    found.s722 = s72::fov_runs(dir, S722)?;
                }
                S723 if !found.s72_seen[2] => {
                    found.s72_seen[2] = true;
                    found.s723 = s72::steer_runs(dir)?;
                }
                REF_LF_CAMERA | REF_VS_IR if !found.refs.iter().any(|(s, _)| *s == scenario) => {
                    let st = ref_stats(dir, &scenario, 0.1)?;
                    if st.samples > 0 {
                        found.refs.push((scenario.clone(), st));
                    }
                }
                _ => {}
            }
        }
    }
    Ok(found)
}
