//! Per-cell aggregates of a sweep (thesis §7.2, Fig 7.20 style): M1 pooled over every
//! instantaneous sample of the cell's runs (mean ± std), the mean of the runs' M1 maxima, and M2
//! (the share of runs that broke and did not recover) with a Wilson 95 % interval.
//!
//! M1 is computed over the runs that ended `ok`: a run that diverged or panicked has no
//! meaningful M1, since its metrics stop at the failure. M2 is over every run that has a row: a
//! run that diverged or panicked lost its formation as surely as one that broke, so it counts
//! as a failure of integrity (and is counted by status beside it, [`M2Counts`]).

use std::collections::BTreeMap;

use crate::load::{Runs, Value};

/// z of a two-sided 95 % interval.
pub const Z95: f64 = 1.959_963_984_540_054;

/// The aggregates of one cell.
#[derive(Clone, Debug, PartialEq)]
pub struct CellStats {
    /// The swept values.
    pub cell: Vec<Value>,
    /// Runs in the cell (any status).
    pub runs: u64,
    /// Runs with status `ok`.
    pub ok: u64,
    /// Runs with status `diverged`.
    pub diverged: u64,
    /// Runs with status `panicked` (or another non-ok status).
    pub panicked: u64,
    /// Pooled mean of the instantaneous M1 \[m\] (NaN without samples).
    pub m1_mean_m: f64,
    /// Pooled sample std of the instantaneous M1 \[m\].
    pub m1_std_m: f64,
    /// Instantaneous M1 samples pooled.
    pub m1_samples: i64,
    /// Mean over runs of the M1 maximum \[m\].
    pub m1_max_mean_m: f64,
    /// M2: runs that broke and did not recover, diverged or panicked, in % of all runs.
    pub m2_pct: f64,
    /// Wilson 95 % interval of M2 [%].
    pub m2_ci_pct: (f64, f64),
}

/// Pools per-run (samples, mean, sample std) into the mean and sample std of all samples: the
/// sum of squares of run i is (n_i − 1)·s_i² + n_i·μ_i².
pub fn pool(parts: &[(i64, f64, f64)]) -> (f64, f64, i64) {
    let n: i64 = parts.iter().map(|p| p.0).filter(|&n| n > 0).sum();
    if n == 0 {
        return (f64::NAN, f64::NAN, 0);
    }
    let nf = n as f64;
    let (mut sum, mut sumsq) = (0.0, 0.0);
    for &(ni, mean, std) in parts.iter().filter(|p| p.0 > 0) {
        let k = ni as f64;
        let s = if ni > 1 && std.is_finite() { std } else { 0.0 };
        sum += k * mean;
        sumsq += (k - 1.0) * s * s + k * mean * mean;
    }
    let mean = sum / nf;
    let var = if n > 1 {
        ((sumsq - nf * mean * mean) / (nf - 1.0)).max(0.0)
    } else {
        0.0
    };
    (mean, var.sqrt(), n)
}

/// Mean and sample std of `v` (std over `max(n − 1, 1)`; NaN mean for no values).
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
    (m, sd)
}

/// One course segment over a set of runs' `segments` rows (Fig 7.20c): the mean ± std over the
/// runs that entered it of the segment's time-mean M1, the mean of its maxima, and the breaks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentStats {
    /// Rows (runs), visited or not.
    pub rows: usize,
    /// Runs whose formation centre entered the segment (a finite M1 mean).
    pub visited: usize,
    /// Mean over the visiting runs of the segment's time-mean M1 \[m\].
    pub m1_mean_m: f64,
    /// Its std over those runs \[m\].
    pub m1_std_m: f64,
    /// Mean over the visiting runs of the segment's M1 maximum \[m\].
    pub m1_max_mean_m: f64,
    /// Runs whose formation broke inside the segment.
    pub broke: usize,
}

impl SegmentStats {
    /// From the rows of one segment (one per run).
    pub fn of<'a>(rows: impl IntoIterator<Item = &'a crate::load::SegmentRow>) -> Self {
        let (mut means, mut max_sum, mut n_rows, mut broke) = (Vec::new(), 0.0, 0, 0);
        for r in rows {
            n_rows += 1;
            broke += usize::from(r.broke);
            if r.m1_mean_m.is_finite() {
                means.push(r.m1_mean_m);
                max_sum += r.m1_max_m;
            }
        }
        let (m, sd) = mean_std(&means);
        Self {
            rows: n_rows,
            visited: means.len(),
            m1_mean_m: m,
            m1_std_m: sd,
            m1_max_mean_m: max_sum / means.len() as f64,
            broke,
        }
    }
}

/// M2 of a set of runs (MODEL §9, thesis §7.2.4): failures of integrity over every run that has
/// a row. A failure is an ok run that broke and did not recover, or a run that diverged or
/// panicked.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct M2Counts {
    /// Runs (any status).
    pub runs: u64,
    /// Ok runs that broke and did not recover.
    pub broke: u64,
    /// Runs with status `diverged`.
    pub diverged: u64,
    /// Runs with another non-ok status (`panicked`).
    pub panicked: u64,
}

impl M2Counts {
    /// Counts `runs`.
    pub fn of<'a>(runs: impl IntoIterator<Item = &'a crate::load::Run>) -> Self {
        Self::of_status(runs.into_iter().map(|r| (r.status.as_str(), r.m2_fail)))
    }

    /// Counts runs given as (status, broke and did not recover) — the same rule for every
    /// reader of the `runs` table (the tables, the comparison, the M2 plot).
    pub fn of_status<'a>(runs: impl IntoIterator<Item = (&'a str, bool)>) -> Self {
        let mut c = Self::default();
        for (status, m2_fail) in runs {
            c.runs += 1;
            match status {
                "ok" => c.broke += u64::from(m2_fail),
                "diverged" => c.diverged += 1,
                _ => c.panicked += 1,
            }
        }
        c
    }

    /// Failures of integrity: broke, diverged or panicked.
    pub fn failures(&self) -> u64 {
        self.broke + self.diverged + self.panicked
    }

    /// Whether the run of this status and M2 flag is a failure of integrity.
    pub fn is_failure(status: &str, m2_fail: bool) -> bool {
        status != "ok" || m2_fail
    }

    /// "7/40" or "7/40 incl. 1 diverged, 1 panicked".
    pub fn describe(&self) -> String {
        let mut s = format!("{}/{}", self.failures(), self.runs);
        let mut extra = Vec::new();
        if self.diverged > 0 {
            extra.push(format!("{} diverged", self.diverged));
        }
        if self.panicked > 0 {
            extra.push(format!("{} panicked", self.panicked));
        }
        if !extra.is_empty() {
            s.push_str(&format!(" incl. {}", extra.join(", ")));
        }
        s
    }
}

/// Wilson score interval of `k` successes in `n` trials, as fractions.
pub fn wilson(k: u64, n: u64, z: f64) -> (f64, f64) {
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let z2 = z * z;
    let den = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / den;
    let half = z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / den;
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// The aggregates of every cell, ordered by the swept values.
pub fn by_cell(runs: &Runs) -> Vec<CellStats> {
    let mut cells: BTreeMap<Vec<Value>, Vec<&crate::load::Run>> = BTreeMap::new();
    for r in &runs.rows {
        cells.entry(r.cell.clone()).or_default().push(r);
    }
    cells
        .into_iter()
        .map(|(cell, rs)| {
            let ok: Vec<_> = rs.iter().filter(|r| r.status == "ok").collect();
            let diverged = rs.iter().filter(|r| r.status == "diverged").count() as u64;
            let parts: Vec<(i64, f64, f64)> = ok
                .iter()
                .map(|r| (r.m1_samples, r.m1_mean_m, r.m1_std_m))
                .collect();
            let (m1_mean_m, m1_std_m, m1_samples) = pool(&parts);
            let m1_max_mean_m = if ok.is_empty() {
                f64::NAN
            } else {
                ok.iter().map(|r| r.m1_max_m).sum::<f64>() / ok.len() as f64
            };
            let m2 = M2Counts::of(rs.iter().copied());
            let n_ok = ok.len() as u64;
            let (lo, hi) = wilson(m2.failures(), m2.runs, Z95);
            CellStats {
                cell,
                runs: rs.len() as u64,
                ok: n_ok,
                diverged,
                panicked: rs.len() as u64 - n_ok - diverged,
                m1_mean_m,
                m1_std_m,
                m1_samples,
                m1_max_mean_m,
                m2_pct: if m2.runs > 0 {
                    100.0 * m2.failures() as f64 / m2.runs as f64
                } else {
                    f64::NAN
                },
                m2_ci_pct: (100.0 * lo, 100.0 * hi),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pooling_equals_the_direct_computation() {
        let a = [1.0, 2.0, 3.0];
        let b = [10.0, 12.0];
        let stats = |x: &[f64]| {
            let n = x.len() as f64;
            let m = x.iter().sum::<f64>() / n;
            let v = x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1.0);
            (x.len() as i64, m, v.sqrt())
        };
        let (m, s, n) = pool(&[stats(&a), stats(&b)]);
        let all: Vec<f64> = a.iter().chain(&b).copied().collect();
        let (_, m2, s2) = stats(&all);
        assert_eq!(n, 5);
        assert!(
            (m - m2).abs() < 1e-12 && (s - s2).abs() < 1e-12,
            "{m} {s} vs {m2} {s2}"
        );
        assert!(pool(&[]).0.is_nan());
    }

    fn run(id: &str, status: &str, m2_fail: bool) -> crate::load::Run {
        crate::load::Run {
            run_id: id.into(),
            status: status.into(),
            cell: Vec::new(),
            m1_max_m: 0.5,
            m1_mean_m: 0.2,
            m1_std_m: 0.1,
            m1_samples: 10,
            m2_fail,
            broke: m2_fail,
            scenario: String::new(),
            steering: String::new(),
            n_uav: 4,
            psi_b_deg: 0.0,
            seed: 0,
            collisions: 0,
            sim_time_s: 1.0,
            wall_time_s: 1.0,
            follow_speed_ratio: None,
            follow_turn_ratio: None,
            m1_steer: None,
        }
    }

    #[test]
    fn m2_counts_diverged_and_panicked_runs_as_failures() {
        let rs = [
            run("a", "ok", false),
            run("b", "ok", true),
            run("c", "diverged", false),
            run("d", "panicked", false),
            run("e", "ok", false),
        ];
        let c = M2Counts::of(&rs);
        assert_eq!((c.runs, c.broke, c.diverged, c.panicked), (5, 1, 1, 1));
        assert_eq!(c.failures(), 3);
        assert_eq!(c.describe(), "3/5 incl. 1 diverged, 1 panicked");
        assert!(M2Counts::is_failure("panicked", false));
        // The per-cell aggregate: M2 over all 5 rows, M1 over the 3 ok ones.
        let runs = crate::load::Runs {
            dir: Default::default(),
            sweeps: Vec::new(),
            swept: Vec::new(),
            rows: rs.to_vec(),
            duplicates: 0,
            warnings: Vec::new(),
        };
        let cell = &by_cell(&runs)[0];
        assert_eq!(
            (cell.runs, cell.ok, cell.diverged, cell.panicked),
            (5, 3, 1, 1)
        );
        assert!((cell.m2_pct - 60.0).abs() < 1e-12, "{}", cell.m2_pct);
        assert_eq!(cell.m1_samples, 30);
    }

    #[test]
    fn wilson_interval() {
        let (lo, hi) = wilson(0, 10, Z95);
        assert_eq!(lo, 0.0);
        assert!((hi - 0.2775).abs() < 1e-3, "{hi}");
        let (lo, hi) = wilson(5, 10, Z95);
        assert!((lo - 0.2366).abs() < 1e-3 && (hi - 0.7634).abs() < 1e-3);
    }
}
