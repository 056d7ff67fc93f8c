//! Finding the thesis's scenarios in the datasets given: Scenario 1 and 2 runs per variant of
//! the sweep (with Scenario 2's segments), the §7.3 reference statistics, and the Table 7.1/7.2
//! rate and delay rows of the characterisation datasets.

use std::collections::BTreeMap;
use std::path::PathBuf;

use super::reference::{RefStats, ref_stats};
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

/// Everything the comparison found in the datasets.
#[derive(Default)]
pub(super) struct Found {
    /// Scenario 1 runs per (variant, dataset).
    pub(super) s1: Vec<(String, Vec<Run>)>,
    /// Scenario 2 runs and their segments, per (variant, dataset).
    pub(super) s2: Vec<(String, Vec<Run>, Vec<SegmentRow>)>,
    /// §7.3 reference statistics: (scenario, stats).
    pub(super) refs: Vec<(String, RefStats)>,
    /// The Table 7.1/7.2 rate and delay rows of the characterisation datasets.
    pub(super) sensors: Vec<super::Claim>,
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
            load::load_segments(dir)?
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
