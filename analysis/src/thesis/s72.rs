//! §7.2.1–§7.2.3: the camera experiments with and without aperture control, and the virtual
//! structure against leader-follower with the external system, judged from the traced runs of
//! the `s721_baseline_camera`, `s722_fov_camera` and `s723_virtual_structure_ir` sweeps.
//!
//! The criteria are those of the behaviour tests (`tests/tests/integration/thesis.rs`), computed
//! here from the `series` table's true positions and yaws instead of the engine's event log,
//! which a dataset does not hold:
//! - a *leader move* ends where the engine's operator ends it: the leader's true position within
//!   `steering.random_points.tol_m` (+ [`REACH_SLACK_M`]) of the next random point (rebuilt by
//!   the engine from the run's scenario and seed) starts a pause of `pause_s`; the pause's
//!   figures are taken over its last 2 s, as the test does;
//! - a *lost neighbour* is a sample where a UAV tracks fewer than its designed neighbours while
//!   one of them is outside its true horizontal FOV or range (the camera's view, Fig 7.13);
//! - a *waiting follower* is one in the `waiting` flight mode at the last sample (the
//!   lost-leader trigger's hover, §6.1.1);
//! - the apertures and the bisector (Fig 7.16) are the true geometry's: |α − α_d| of each UAV's
//!   two designed neighbours and the offset of their bisector from the sensor direction β_s = 0.

use std::collections::BTreeMap;
use std::path::Path;

use engine::control::formation::FormationSpec;

use super::claims::{Measured, judge};
use super::{Claim, f};
use crate::AnalysisError;
use crate::plots::data::{self, Sample, Series};
use crate::stats::{Paired, Resolution};

/// §7.2.1 scenario name.
pub const S721: &str = "s721_baseline_camera";
/// §7.2.2 scenario name.
pub const S722: &str = "s722_fov_camera";
/// §7.2.3 scenario name.
pub const S723: &str = "s723_virtual_structure_ir";

/// Slack on the operator's arrival tolerance when placing the pauses from the 10 Hz series
/// \[m\] \[chosen: the leader covers at most 5 cm between samples at 0.5 m/s, and its hover
/// before steering drifts a few cm from the origin taken\].
pub const REACH_SLACK_M: f64 = 0.05;

/// The sample at which the timeline's `when = "converged"` steer command fires, as the engine
/// decides it: from the formation start `k0`, the true M1 below `metrics.converged_m1_m` without
/// a break for `metrics.converged_hold_s` (to the 10 Hz series' resolution).
fn steer_index(s: &Series, k0: usize, cfg: &toml::Table) -> Option<usize> {
    let thr = cfg_f64(cfg, "metrics.converged_m1_m")?;
    let hold = cfg_f64(cfg, "metrics.converged_hold_s")?;
    let mut since: Option<f64> = None;
    for k in k0..s.t.len() {
        if s.samples[0][k].m1 < thr {
            let t0 = *since.get_or_insert(s.t[k]);
            if s.t[k] - t0 >= hold - 1e-9 {
                return Some(k);
            }
        } else {
            since = None;
        }
    }
    None
}

/// The random points the run's operator flew the leader to, rebuilt with the engine's own
/// construction from the run's resolved scenario and seed.
fn leader_points(info: &data::RunInfo) -> Result<Vec<(f64, f64)>, AnalysisError> {
    let err = |message: String| AnalysisError::Config {
        run_id: info.run_id.clone(),
        message,
    };
    let cfg: engine::config::ScenarioConfig =
        toml::from_str(&info.config_toml).map_err(|e| err(e.to_string()))?;
    let sim = engine::sim::Simulation::new(&cfg, info.seed).map_err(|e| err(e.to_string()))?;
    Ok(sim
        .leader_points()
        .map(|p| p.iter().map(|v| (v.x, v.y)).collect())
        .unwrap_or_default())
}

/// One §7.2.1/§7.2.2 run, summarised from its series.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FovRun {
    /// Replicate seed.
    pub seed: u64,
    /// Time mean of the whole square's error (every pair, designed or not) from the end of the
    /// first leader move on \[m\] (NaN if the leader never completed a move).
    pub square_err_after_first_move: f64,
    /// Mean over the pauses of the whole square's error in their windows \[m\].
    pub square_err_pauses: f64,
    /// Per pause after a move: (mean M1 \[m\], mean worst |α − α_d| \[deg\], mean worst bisector
    /// offset \[deg\]) over its window.
    pub pauses: Vec<(f64, f64, f64)>,
    /// Samples with a designed neighbour untracked and out of the true view.
    pub lost_out_of_view: usize,
    /// Some follower ends in `waiting`.
    pub waiting_at_end: bool,
}

/// One §7.2.3 run: its mode, M1 after the formation starts moving, and the external system's
/// worst centre-estimate error.
#[derive(Clone, Debug, PartialEq)]
pub struct SteerRun {
    /// Replicate seed.
    pub seed: u64,
    /// `virtual_structure` or `leader_follower`.
    pub steering: String,
    /// Time mean of M1 from the first sample at which the true centroid is 0.3 m from where it
    /// was when the formation law started (the steer command; the convergence from the random
    /// start before it moves the centroid far less) \[m\].
    pub m1_moving_m: f64,
    /// Largest |external centre estimate − true centroid| over the same samples \[m\].
    pub centre_err_max_m: f64,
}

fn wrap_pi(a: f64) -> f64 {
    engine::math::wrap_pi(a)
}

/// Bearings of `j` and `k` from `i` in i's body frame \[rad\].
fn bearing(s: &[Sample], i: usize, j: usize) -> f64 {
    wrap_pi((s[j].y - s[i].y).atan2(s[j].x - s[i].x) - s[i].yaw_deg.to_radians())
}

/// The samples of every UAV at index `k`.
fn at(series: &Series, k: usize) -> Vec<Sample> {
    series.samples.iter().map(|u| u[k]).collect()
}

fn square_err(spec: &FormationSpec, s: &[Sample]) -> f64 {
    let mut m: f64 = 0.0;
    for i in 0..s.len() {
        for j in i + 1..s.len() {
            let d = (s[j].x - s[i].x).hypot(s[j].y - s[i].y);
            m = m.max((d - spec.desired_range(i, j)).abs());
        }
    }
    m
}

/// Worst |α − α_d| and worst bisector offset over the UAVs with two designed neighbours \[deg\].
fn aperture_figures(spec: &FormationSpec, s: &[Sample]) -> (f64, f64) {
    let (mut a, mut b): (f64, f64) = (0.0, 0.0);
    for i in 0..s.len() {
        let nb = &spec.neighbours[i];
        if nb.len() < 2 {
            continue;
        }
        let (j, k) = (nb[0], nb[1]);
        let (bj, bk) = (bearing(s, i, j), bearing(s, i, k));
        let alpha = wrap_pi(bj - bk).abs();
        let alpha_d = engine::control::aperture::desired_aperture(spec, i, j, k);
        a = a.max((alpha - alpha_d).abs().to_degrees());
        b = b.max((0.5 * (bj + bk)).abs().to_degrees());
    }
    (a, b)
}

/// A float at a dotted key of a resolved scenario, if set.
fn cfg_f64(cfg: &toml::Table, key: &str) -> Option<f64> {
    let mut v: &toml::Value = cfg.get(key.split('.').next()?)?;
    for part in key.split('.').skip(1) {
        v = v.get(part)?;
    }
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

/// The traced ok runs of `scenario` in `dir`, with their series, scene and resolved scenario.
fn traced(
    dir: &Path,
    scenario: &str,
) -> Result<Vec<(data::RunInfo, Series, data::Scene, toml::Table)>, AnalysisError> {
    let infos = data::load_run_infos(dir)?;
    let ids_traced = data::series_run_ids(dir)?;
    let picked: Vec<data::RunInfo> = infos
        .into_iter()
        .filter(|r| r.scenario == scenario && r.status == "ok" && ids_traced.contains(&r.run_id))
        .collect();
    let ids: Vec<&str> = picked.iter().map(|r| r.run_id.as_str()).collect();
    let mut series = data::load_series(dir, &ids)?;
    let mut out = Vec::new();
    for r in picked {
        let Some(s) = series.remove(&r.run_id) else {
            continue;
        };
        let scene = data::scene(&r)?;
        let cfg: toml::Table =
            toml::from_str(&r.config_toml).map_err(|e| AnalysisError::Config {
                run_id: r.run_id.clone(),
                message: e.to_string(),
            })?;
        out.push((r, s, scene, cfg));
    }
    Ok(out)
}

/// The §7.2.1/§7.2.2 summaries of `scenario`'s traced runs in `dir`.
pub(super) fn fov_runs(dir: &Path, scenario: &str) -> Result<Vec<FovRun>, AnalysisError> {
    let mut out = Vec::new();
    for (info, s, scene, cfg) in traced(dir, scenario)? {
        let spec = &scene.spec;
        let n = s.samples.len();
        let (t, l) = (&s.t, spec.leader.min(n.saturating_sub(1)));
        let Some(k0) = (0..t.len()).find(|&k| s.samples[l][k].m1.is_finite()) else {
            continue;
        };
        let pause_s = cfg_f64(&cfg, "steering.random_points.pause_s").unwrap_or(10.0);
        let tol_m = cfg_f64(&cfg, "steering.random_points.tol_m").unwrap_or(0.1);
        let max_range = cfg_f64(&cfg, "sensor.max_range_m").unwrap_or(f64::INFINITY);
        let half_fov = scene
            .hfov_deg
            .map_or(f64::INFINITY, |h| 0.5 * h.to_radians());
        let points = leader_points(&info)?;
        let lp = |k: usize| (s.samples[l][k].x, s.samples[l][k].y);
        // The operator's pauses, as the engine places them: the leader within tol_m of the next
        // point (relative to where it was when steering began) starts a pause of pause_s. The slack covers the 10 Hz sampling and the
        // origin's few cm of error.
        let ks = steer_index(&s, k0, &cfg).unwrap_or(k0);
        let o = lp(ks);
        let mut reached = Vec::new();
        let (mut idx, mut k) = (0, ks);
        while idx < points.len() && k < t.len() {
            let (px, py) = (o.0 + points[idx].0, o.1 + points[idx].1);
            let p = lp(k);
            if (p.0 - px).hypot(p.1 - py) < tol_m + REACH_SLACK_M {
                reached.push(t[k]);
                idx += 1;
                let until = t[k] + pause_s;
                while k < t.len() && t[k] < until {
                    k += 1;
                }
            } else {
                k += 1;
            }
        }
        // Each pause's window: its last 2 s, complete within the run.
        let pauses: Vec<(usize, usize)> = reached
            .iter()
            .filter(|&&tr| tr + pause_s <= t[t.len() - 1] + 1e-9)
            .filter_map(|&tr| {
                let ks: Vec<usize> = (0..t.len())
                    .filter(|&k| t[k] >= tr + pause_s - 2.0 - 1e-9 && t[k] < tr + pause_s - 1e-9)
                    .collect();
                Some((*ks.first()?, *ks.last()?))
            })
            .collect();
        let first_reach = reached
            .first()
            .and_then(|&tr| (0..t.len()).find(|&k| t[k] > tr));
        let mut r = FovRun {
            seed: info.seed,
            square_err_after_first_move: f64::NAN,
            square_err_pauses: f64::NAN,
            ..Default::default()
        };
        if let Some(p0) = first_reach {
            let e: Vec<f64> = (p0..t.len())
                .map(|k| square_err(spec, &at(&s, k)))
                .collect();
            r.square_err_after_first_move = e.iter().sum::<f64>() / e.len() as f64;
        }
        let mut sq = Vec::new();
        for &(a, b) in &pauses {
            let ks: Vec<usize> = (a..=b).collect();
            let m = ks.len() as f64;
            let (mut m1, mut da, mut db, mut e) = (0.0, 0.0, 0.0, 0.0);
            for &k in &ks {
                let smp = at(&s, k);
                let (x, y) = aperture_figures(spec, &smp);
                m1 += smp[0].m1;
                da += x;
                db += y;
                e += square_err(spec, &smp);
            }
            r.pauses.push((m1 / m, da / m, db / m));
            sq.push(e / m);
        }
        if !sq.is_empty() {
            r.square_err_pauses = sq.iter().sum::<f64>() / sq.len() as f64;
        }
        for k in k0..t.len() {
            let smp = at(&s, k);
            for i in 0..n {
                let nb = &spec.neighbours[i];
                if !(smp[i].n_tracked < nb.len() as f64) {
                    continue;
                }
                let out_of_view = nb.iter().any(|&j| {
                    let d = (smp[j].x - smp[i].x).hypot(smp[j].y - smp[i].y);
                    d > max_range || bearing(&smp, i, j).abs() > half_fov
                });
                r.lost_out_of_view += usize::from(out_of_view);
            }
        }
        let last = t.len() - 1;
        r.waiting_at_end = (0..n).any(|i| i != spec.leader && s.samples[i][last].waiting);
        out.push(r);
    }
    out.sort_by_key(|r| r.seed);
    Ok(out)
}

/// The §7.2.3 summaries of the traced runs in `dir`.
pub(super) fn steer_runs(dir: &Path) -> Result<Vec<SteerRun>, AnalysisError> {
    let mut out = Vec::new();
    for (info, s, _, _) in traced(dir, S723)? {
        let t = &s.t;
        let n = s.samples.len() as f64;
        let centroid = |k: usize| {
            let (x, y) = s
                .samples
                .iter()
                .fold((0.0, 0.0), |a, u| (a.0 + u[k].x, a.1 + u[k].y));
            (x / n, y / n)
        };
        let Some(k0) = (0..t.len()).find(|&k| s.samples[0][k].m1.is_finite()) else {
            continue;
        };
        let c0 = centroid(k0);
        let Some(k1) = (k0..t.len()).find(|&k| {
            let c = centroid(k);
            (c.0 - c0.0).hypot(c.1 - c0.1) > 0.3
        }) else {
            continue;
        };
        let (mut m1, mut err) = (Vec::new(), 0.0f64);
        for k in k1..t.len() {
            m1.push(s.samples[0][k].m1);
            let c = centroid(k);
            let e = &s.samples[0][k];
            if e.ext_cx.is_finite() {
                err = err.max((e.ext_cx - c.0).hypot(e.ext_cy - c.1));
            }
        }
        out.push(SteerRun {
            seed: info.seed,
            steering: info.steering.clone(),
            m1_moving_m: m1.iter().sum::<f64>() / m1.len().max(1) as f64,
            centre_err_max_m: err,
        });
    }
    Ok(out)
}

fn by_seed<T>(runs: &[T], seed: impl Fn(&T) -> u64, v: impl Fn(&T) -> f64) -> BTreeMap<u64, f64> {
    runs.iter().map(|r| (seed(r), v(r))).collect()
}

fn worst(it: impl Iterator<Item = f64>) -> f64 {
    it.filter(|x| x.is_finite())
        .fold(f64::NAN, |m, x| if m.is_nan() { x } else { m.max(x) })
}

/// The §7.2.1 and §7.2.2 claims (s721 is judged against s722 on the same seeds).
pub(super) fn fov_claims(s721: &[FovRun], s722: &[FovRun], out: &mut Vec<Claim>) {
    if !s721.is_empty() {
        let base = by_seed(s721, |r| r.seed, |r| r.square_err_after_first_move);
        let fov = by_seed(s722, |r| r.seed, |r| r.square_err_pauses);
        let p = Paired::of(&base, &fov);
        let above = s721
            .iter()
            .filter(|r| r.square_err_after_first_move > 0.10)
            .count();
        let min = s721
            .iter()
            .map(|r| r.square_err_after_first_move)
            .fold(f64::INFINITY, f64::min);
        out.push(judge(
            "s721_no_reconvergence",
            Measured::new(format!(
                "square error from the first move on > 0.10 m on {above} of {} seeds; vs §7.2.2 \
                 at its pause ends {}",
                s721.len(),
                p.describe(3, " m")
            ))
            .tests([p.resolution()])
            .value(min),
        ));
        let ind = |rs: &[FovRun], f: fn(&FovRun) -> bool| {
            by_seed(rs, |r| r.seed, |r| if f(r) { 1.0 } else { 0.0 })
        };
        let lost = |r: &FovRun| r.lost_out_of_view > 0;
        let wait = |r: &FovRun| r.waiting_at_end;
        let pl = Paired::of(&ind(s721, lost), &ind(s722, lost));
        let pw = Paired::of(&ind(s721, wait), &ind(s722, wait));
        let count = |rs: &[FovRun], f: fn(&FovRun) -> bool| rs.iter().filter(|r| f(r)).count();
        out.push(judge(
            "s721_neighbours_lost",
            Measured::new(format!(
                "neighbour out of view and untracked on {} of {} seeds (s722: {} of {}); a \
                 follower waiting at the end on {} (s722: {}); lost {}; waiting {}",
                count(s721, lost),
                s721.len(),
                count(s722, lost),
                s722.len(),
                count(s721, wait),
                count(s722, wait),
                pl.describe(2, ""),
                pw.describe(2, "")
            ))
            .tests([pl.resolution(), pw.resolution()]),
        ));
    }
    if !s722.is_empty() {
        let pauses: usize = s722.iter().map(|r| r.pauses.len()).sum();
        let no_pause = s722.iter().filter(|r| r.pauses.is_empty()).count();
        let lost = s722.iter().filter(|r| r.lost_out_of_view > 0).count();
        let wait = s722.iter().filter(|r| r.waiting_at_end).count();
        let all = |i: usize| {
            worst(
                s722.iter()
                    .flat_map(|r| r.pauses.iter().map(move |p| [p.0, p.1, p.2][i])),
            )
        };
        let intact = if no_pause + lost + wait == 0 {
            Resolution::Holds
        } else {
            Resolution::Reversed
        };
        let m1 = all(0);
        let span = format!("{pauses} pauses of {} seeds", s722.len());
        // Seeds on which every pause meets the bound (and nothing was lost), for the reader:
        // the verdict stays on the worst pause.
        let seeds_ok = |i: usize, b: f64| {
            s722.iter()
                .filter(|r| {
                    !r.pauses.is_empty()
                        && r.lost_out_of_view == 0
                        && !r.waiting_at_end
                        && r.pauses.iter().all(|p| [p.0, p.1, p.2][i] < b)
                })
                .count()
        };
        let per_seed = |i: usize, b: f64| {
            format!(
                "; every pause within it on {} of {} seeds",
                seeds_ok(i, b),
                s722.len()
            )
        };
        out.push(judge(
            "s722_reconverges",
            Measured::new(format!(
                "worst pause-end M1 {} m over {span}; seeds without a completed pause {no_pause}, \
                 with a neighbour lost {lost}, with a follower waiting {wait}{}",
                f(m1, 3),
                per_seed(0, 0.10)
            ))
            .value(m1)
            .tests([intact]),
        ));
        let da = all(1);
        out.push(judge(
            "s722_apertures",
            Measured::new(format!(
                "worst pause-end |α − α_d| {}° over {span}{}",
                f(da, 2),
                per_seed(1, 6.0)
            ))
            .value(da),
        ));
        let db = all(2);
        out.push(judge(
            "s722_bisector",
            Measured::new(format!(
                "worst pause-end bisector offset {}° over {span}{}",
                f(db, 2),
                per_seed(2, 4.0)
            ))
            .value(db),
        ));
    }
}

/// The §7.2.3 claims.
pub(super) fn steer_claims(runs: &[SteerRun], out: &mut Vec<Claim>) {
    let mode = |m: &str| -> Vec<&SteerRun> { runs.iter().filter(|r| r.steering == m).collect() };
    let (vs, lf) = (mode(super::VS), mode(super::LF));
    if vs.is_empty() || lf.is_empty() {
        return;
    }
    let m = |rs: &[&SteerRun]| by_seed(rs, |r| r.seed, |r| r.m1_moving_m);
    let p = Paired::of(&m(&lf), &m(&vs));
    let mean = |rs: &[&SteerRun]| rs.iter().map(|r| r.m1_moving_m).sum::<f64>() / rs.len() as f64;
    let ratio = mean(&vs) / mean(&lf);
    out.push(judge(
        "s723_vs_much_less",
        Measured::new(format!(
            "M1 while moving: VS {} m, LF {} m (ratio {}); LF − VS {}",
            f(mean(&vs), 3),
            f(mean(&lf), 3),
            f(ratio, 2),
            p.describe(3, " m")
        ))
        .tests([p.resolution()])
        .value(ratio),
    ));
    let e = worst(vs.iter().map(|r| r.centre_err_max_m));
    out.push(judge(
        "s723_centre_estimate",
        Measured::new(format!(
            "worst |ĉ − c| {} m over {} VS runs",
            f(e, 3),
            vs.len()
        ))
        .value(e),
    ));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::thesis::Verdict;

    fn fov(seed: u64, after_move: f64, pauses: f64, m1: f64, lost: usize, wait: bool) -> FovRun {
        FovRun {
            seed,
            square_err_after_first_move: after_move,
            square_err_pauses: pauses,
            pauses: vec![(m1, 2.0, 1.0); 3],
            lost_out_of_view: lost,
            waiting_at_end: wait,
        }
    }

    fn verdict(claims: &[Claim], words: &str) -> Verdict {
        claims
            .iter()
            .find(|c| c.claim.contains(words))
            .unwrap_or_else(|| panic!("no `{words}` in {claims:?}"))
            .verdict
    }

    #[test]
    fn the_baseline_breaks_and_aperture_control_holds_or_the_rows_say_otherwise() {
        let scatter = [0.01, -0.02, 0.015, 0.0, -0.01];
        let base: Vec<FovRun> = (0..5)
            .map(|s| fov(s, 0.4 + scatter[s as usize], f64::NAN, 0.3, 10, s != 2))
            .collect();
        let good: Vec<FovRun> = (0..5)
            .map(|s| fov(s, 0.1, 0.05 + 0.5 * scatter[s as usize], 0.05, 0, false))
            .collect();
        let mut c = Vec::new();
        fov_claims(&base, &good, &mut c);
        assert_eq!(verdict(&c, "does not re-converge"), Verdict::Reproduced);
        assert_eq!(
            verdict(&c, "neighbours leave the view"),
            Verdict::Reproduced
        );
        assert_eq!(verdict(&c, "after every leader move"), Verdict::Reproduced);
        assert_eq!(verdict(&c, "apertures converge"), Verdict::Reproduced);
        // One pause of one seed 12 cm off: the "every move" claim fails; a lost neighbour too.
        let mut bad = good.clone();
        bad[3].pauses[1].0 = 0.12;
        let mut c = Vec::new();
        fov_claims(&base, &bad, &mut c);
        assert_eq!(verdict(&c, "after every leader move"), Verdict::Differs);
        let mut lost = good.clone();
        lost[0].lost_out_of_view = 1;
        let mut c = Vec::new();
        fov_claims(&base, &lost, &mut c);
        assert_eq!(verdict(&c, "after every leader move"), Verdict::Differs);
        // A baseline as good as aperture control: the paired difference holds zero.
        let mut c = Vec::new();
        let same: Vec<FovRun> = good
            .iter()
            .map(|r| {
                fov(
                    r.seed,
                    r.square_err_pauses + 0.2 * (r.seed as f64 - 2.0) * 0.01,
                    0.0,
                    0.0,
                    0,
                    false,
                )
            })
            .collect();
        fov_claims(&same, &good, &mut c);
        assert_ne!(verdict(&c, "does not re-converge"), Verdict::Reproduced);
        assert_eq!(
            verdict(&c, "neighbours leave the view"),
            Verdict::NotResolved
        );
    }

    #[test]
    fn vs_much_lower_is_reproduced_and_merely_lower_is_not() {
        let run = |seed: u64, steering: &str, m1: f64| SteerRun {
            seed,
            steering: steering.into(),
            m1_moving_m: m1 + 0.002 * seed as f64,
            centre_err_max_m: 0.02,
        };
        let mk = |vs: f64, lf: f64| -> Vec<SteerRun> {
            (0..4)
                .flat_map(|s| {
                    [
                        run(s, super::super::VS, vs),
                        run(s, super::super::LF, lf + 0.001 * (s % 2) as f64),
                    ]
                })
                .collect()
        };
        let mut c = Vec::new();
        steer_claims(&mk(0.07, 0.24), &mut c);
        assert_eq!(verdict(&c, "distorts much less"), Verdict::Reproduced);
        assert_eq!(verdict(&c, "centre estimate"), Verdict::Reproduced);
        // 10 % lower, resolved, but not "much": the ratio bound fails.
        let mut c = Vec::new();
        steer_claims(&mk(0.216, 0.24), &mut c);
        assert_eq!(verdict(&c, "distorts much less"), Verdict::Differs);
    }
}
