//! §7.3 reference flights: horizontal range and elevation errors of the 2-UAV set-ups, set
//! beside the thesis's flight statistics as reference points, not targets (§7.3.3, L11088).

use std::path::Path;

use super::claims::{Measured, judge};
use super::{Claim, REF_LF_CAMERA, f};
use crate::AnalysisError;
use crate::aggregate;
use crate::plots::data;

/// Horizontal range and elevation errors between UAVs 0 and 1, from the truth in `series`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RefStats {
    /// Runs with a series.
    pub runs: usize,
    /// Samples pooled.
    pub samples: usize,
    /// Mean of (horizontal range − desired) \[m\].
    pub range_mean_m: f64,
    /// Its std \[m\].
    pub range_std_m: f64,
    /// Mean elevation of UAV 1 seen from UAV 0 \[deg\] (desired 0).
    pub elev_mean_deg: f64,
    /// Its std \[deg\].
    pub elev_std_deg: f64,
}

/// The §7.3 statistics of the traced runs of `dir` whose scenario is `scenario`. Samples count
/// from the first instant the formation's M1 falls below `converged_m` (the flights started
/// once formed, §7.3.1), both UAVs above 0.5 m.
pub(super) fn ref_stats(
    dir: &Path,
    scenario: &str,
    converged_m: f64,
) -> Result<RefStats, AnalysisError> {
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

/// The §7.3 reference claims (one pair per set-up found).
pub(super) fn ref_claims(refs: &[(String, RefStats)], out: &mut Vec<Claim>) {
    for (scenario, s) in refs {
        let (range, elevation) = if scenario == REF_LF_CAMERA {
            ("s731_range", "s731_elevation")
        } else {
            ("s733_range", "s733_elevation")
        };
        out.push(judge(
            range,
            Measured::new(format!(
                "mean {} m, σ {} m ({} runs)",
                f(s.range_mean_m, 3),
                f(s.range_std_m, 3),
                s.runs
            )),
        ));
        out.push(judge(
            elevation,
            Measured::new(format!(
                "mean {}°, σ {}°",
                f(s.elev_mean_deg, 2),
                f(s.elev_std_deg, 2)
            )),
        ));
    }
}
