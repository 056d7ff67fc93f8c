//! The tests behind the thesis comparison's verdicts: a paired comparison over the same seeds
//! for ordering and trend claims, and the Wilson interval for proportions.
//!
//! The thesis states Fig 7.20's findings as orderings ("VS below LF", "grows with ψ_b", "worst
//! in curve2"), read off bars whose spread it does not give. A sweep runs the same replicate
//! seeds in every cell, so two set-ups compared on one seed share its noise draws: the per-seed
//! difference removes that shared part, and the claim is tested on the differences alone.
//!
//! The test is Student's paired t: the 95 % interval of the mean difference is
//! `mean ± t₀.₉₇₅(n − 1) · s / √n`. A claim is *resolved* only when that interval excludes zero;
//! which side it lies on says whether the claim holds or the opposite does.

use std::collections::BTreeMap;

use crate::aggregate::{Z95, wilson};

/// The name of the ordering test, as the report prints it.
pub const PAIRED_T: &str = "paired t over seeds";

/// t₀.₉₇₅ for 1–30 degrees of freedom (the two-sided 95 % quantile of Student's t; standard
/// tables, to 7 digits).
const T975: [f64; 30] = [
    12.706_204_7,
    4.302_652_7,
    3.182_446_3,
    2.776_445_1,
    2.570_581_8,
    2.446_911_9,
    2.364_624_3,
    2.306_004_1,
    2.262_157_2,
    2.228_138_9,
    2.200_985_2,
    2.178_812_8,
    2.160_368_7,
    2.144_786_7,
    2.131_449_5,
    2.119_905_3,
    2.109_815_6,
    2.100_922_0,
    2.093_024_1,
    2.085_963_4,
    2.079_613_8,
    2.073_873_1,
    2.068_657_6,
    2.063_898_6,
    2.059_538_6,
    2.055_529_4,
    2.051_830_5,
    2.048_407_1,
    2.045_229_6,
    2.042_272_5,
];

/// The two-sided 95 % quantile t₀.₉₇₅ of Student's t with `dof` degrees of freedom (NaN for 0).
///
/// Up to 30 dof from the table; beyond, the Cornish–Fisher expansion about the normal quantile
/// (Abramowitz & Stegun 26.7.5, four terms), which is within 1e-6 of the exact value from 30 dof
/// on.
pub fn t975(dof: usize) -> f64 {
    match dof {
        0 => f64::NAN,
        1..=30 => T975[dof - 1],
        _ => {
            let (z, v) = (Z95, dof as f64);
            let z2 = z * z;
            let g1 = z * (z2 + 1.0) / 4.0;
            let g2 = z * ((5.0 * z2 + 16.0) * z2 + 3.0) / 96.0;
            let g3 = z * (((3.0 * z2 + 19.0) * z2 + 17.0) * z2 - 15.0) / 384.0;
            let g4 =
                z * ((((79.0 * z2 + 776.0) * z2 + 1482.0) * z2 - 1920.0) * z2 - 945.0) / 92_160.0;
            z + g1 / v + g2 / (v * v) + g3 / (v * v * v) + g4 / (v * v * v * v)
        }
    }
}

/// What a test says about a claim.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Resolution {
    /// The 95 % interval excludes zero on the claim's side (or the claim's value lies inside it).
    Holds,
    /// The 95 % interval excludes zero on the other side (or the claim's value lies outside it).
    Reversed,
    /// The interval holds zero, or there are fewer than two pairs.
    Unresolved,
}

impl Resolution {
    /// A claim made of several tests: reversed if any is reversed, holds if every one holds (and
    /// there is at least one), unresolved otherwise.
    pub fn all(parts: impl IntoIterator<Item = Resolution>) -> Resolution {
        let (mut any, mut all_hold) = (false, true);
        for p in parts {
            any = true;
            match p {
                Resolution::Reversed => return Resolution::Reversed,
                Resolution::Unresolved => all_hold = false,
                Resolution::Holds => {}
            }
        }
        if any && all_hold {
            Resolution::Holds
        } else {
            Resolution::Unresolved
        }
    }
}

/// A paired comparison: the mean of per-seed differences `d = a − b`, oriented so that the
/// claim under test reads `d > 0`, with its Student t 95 % interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Paired {
    /// Pairs (seeds with a finite value on both sides).
    pub n: usize,
    /// Mean difference.
    pub mean: f64,
    /// Lower end of the 95 % interval (NaN below two pairs).
    pub lo: f64,
    /// Upper end of the 95 % interval (NaN below two pairs).
    pub hi: f64,
    /// Seeds present on one side only, or with a non-finite value (left out).
    pub unpaired: usize,
}

impl Paired {
    /// From the differences themselves (non-finite ones are counted as unpaired).
    pub fn of_differences(d: &[f64]) -> Self {
        let v: Vec<f64> = d.iter().copied().filter(|x| x.is_finite()).collect();
        let n = v.len();
        let mean = if n == 0 {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / n as f64
        };
        let (lo, hi) = if n < 2 {
            (f64::NAN, f64::NAN)
        } else {
            let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
            let half = t975(n - 1) * (var / n as f64).sqrt();
            (mean - half, mean + half)
        };
        Self {
            n,
            mean,
            lo,
            hi,
            unpaired: d.len() - n,
        }
    }

    /// `a − b` over the seeds both sides hold.
    pub fn of(a: &BTreeMap<u64, f64>, b: &BTreeMap<u64, f64>) -> Self {
        Self::pooled(&[differences(a, b)])
    }

    /// Several comparisons as one sample: the differences of every part (from [`differences`]),
    /// pooled, e.g. one pair per cell and seed.
    pub fn pooled(parts: &[(Vec<f64>, usize)]) -> Self {
        let d: Vec<f64> = parts.iter().flat_map(|p| p.0.iter().copied()).collect();
        let mut p = Self::of_differences(&d);
        p.unpaired += parts.iter().map(|p| p.1).sum::<usize>();
        p
    }

    /// Whether there are pairs enough for an interval (two or more). A claim made of several
    /// comparisons leaves the untestable ones out, and names them.
    pub fn testable(&self) -> bool {
        self.n >= 2
    }

    /// Holds when the interval lies above zero, reversed when below, unresolved otherwise.
    pub fn resolution(&self) -> Resolution {
        if self.lo > 0.0 {
            Resolution::Holds
        } else if self.hi < 0.0 {
            Resolution::Reversed
        } else {
            Resolution::Unresolved
        }
    }

    /// "Δ +0.190 [0.100, 0.280] m, n = 12", with `digits` decimals and `unit` after the
    /// interval.
    pub fn describe(&self, digits: usize, unit: &str) -> String {
        let num = |x: f64| {
            if x.is_finite() {
                format!("{x:.digits$}")
            } else {
                "-".into()
            }
        };
        let sign = if self.mean > 0.0 { "+" } else { "" };
        let mut s = format!(
            "Δ {sign}{} [{}, {}]{unit}, n = {}",
            num(self.mean),
            num(self.lo),
            num(self.hi),
            self.n
        );
        if self.unpaired > 0 {
            s.push_str(&format!(" ({} unpaired left out)", self.unpaired));
        }
        s
    }
}

/// The per-seed differences `a − b` over the seeds both sides hold, and the number of seeds
/// only one side holds.
pub fn differences(a: &BTreeMap<u64, f64>, b: &BTreeMap<u64, f64>) -> (Vec<f64>, usize) {
    let d = a
        .iter()
        .filter_map(|(seed, x)| b.get(seed).map(|y| x - y))
        .collect();
    let unpaired = a.keys().filter(|s| !b.contains_key(s)).count()
        + b.keys().filter(|s| !a.contains_key(s)).count();
    (d, unpaired)
}

/// A proportion `k / n` with its Wilson 95 % interval, judged against a claimed value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Proportion {
    /// Successes (here: failures of integrity).
    pub k: u64,
    /// Trials.
    pub n: u64,
    /// Wilson 95 % interval, as fractions (NaN for n = 0).
    pub ci: (f64, f64),
}

impl Proportion {
    /// `k` of `n`.
    pub fn new(k: u64, n: u64) -> Self {
        Self {
            k,
            n,
            ci: wilson(k, n, Z95),
        }
    }

    /// Holds when `p` (a fraction) lies inside the interval, reversed when outside, unresolved
    /// without trials.
    pub fn judge(&self, p: f64) -> Resolution {
        if self.n == 0 {
            Resolution::Unresolved
        } else if (self.ci.0..=self.ci.1).contains(&p) {
            Resolution::Holds
        } else {
            Resolution::Reversed
        }
    }
}

/// The thesis's M2 figures read as counts: "about 10 runs" per mode (L10534) with 25 % and
/// 41.5 % is 3 of 12 and 5 of 12 (41.7 %), the smallest run count near ten that gives both
/// [chosen reading; 41.5 % is no multiple of 1/10 or 1/11].
pub const THESIS_M2_RUNS: u64 = 12;

/// Fisher's exact test of two binomial proportions `k1/n1` and `k2/n2`: the two-sided p-value
/// (the hypergeometric probability of every table, with the margins fixed, no more likely than
/// the one observed; a relative 1e-7 tolerance so ties are not lost to rounding). The exact
/// two-sample test for small samples such as the thesis's ≈ 10 runs per mode (issue 23).
pub fn fisher_exact_two_sided(k1: u64, n1: u64, k2: u64, n2: u64) -> f64 {
    let (k1, n1, k2, n2) = (k1.min(n1), n1, k2.min(n2), n2);
    let (n, k) = (n1 + n2, k1 + k2);
    if n1 == 0 || n2 == 0 {
        return 1.0;
    }
    let ln_choose = |a: u64, b: u64| ln_gamma(a + 1) - ln_gamma(b + 1) - ln_gamma(a - b + 1);
    let p_of = |x: u64| (ln_choose(n1, x) + ln_choose(n2, k - x) - ln_choose(n, k)).exp();
    let lo = k.saturating_sub(n2);
    let hi = k.min(n1);
    let p_obs = p_of(k1);
    (lo..=hi)
        .map(p_of)
        .filter(|&p| p <= p_obs * (1.0 + 1e-7))
        .sum::<f64>()
        .min(1.0)
}

/// One-sided Fisher p-value that the first proportion is the smaller: P(X ≤ k1) under the
/// hypergeometric law of the margins (the ordering test "VS fails less often than LF").
pub fn fisher_exact_less(k1: u64, n1: u64, k2: u64, n2: u64) -> f64 {
    let (n, k) = (n1 + n2, k1 + k2);
    if n1 == 0 || n2 == 0 {
        return 1.0;
    }
    let ln_choose = |a: u64, b: u64| ln_gamma(a + 1) - ln_gamma(b + 1) - ln_gamma(a - b + 1);
    let lo = k.saturating_sub(n2);
    (lo..=k1.min(k))
        .map(|x| (ln_choose(n1, x) + ln_choose(n2, k - x) - ln_choose(n, k)).exp())
        .sum::<f64>()
        .min(1.0)
}

/// ln((m − 1)!) for an integer m ≥ 1, exact summation (the counts here are small).
fn ln_gamma(m: u64) -> f64 {
    (2..m).map(|i| (i as f64).ln()).sum()
}

/// A figure the thesis states as a bound or an approximate value (a sensor's worst error, a
/// convergence tolerance), judged against ours.
///
/// The thesis gives these from one experiment each, without a spread, and ours is itself a
/// worst case (a 99.7 % quantile, a maximum over runs), so the rule compares the two figures:
/// there is no sample of the thesis's side to pair with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Bound {
    /// "< x": holds when ours is below `x`, reversed otherwise.
    Below(f64),
    /// "≤ x": holds when ours is at most `x`, reversed otherwise.
    AtMost(f64),
    /// "> x": holds when ours is above `x`, reversed otherwise.
    Above(f64),
    /// "≥ x": holds when ours is at least `x`, reversed otherwise.
    AtLeast(f64),
    /// "≈ x": holds when ours lies within [`ABOUT_TOLERANCE`] of `x` (relative), reversed
    /// otherwise.
    About(f64),
}

/// The relative tolerance of a "≈ x" figure: ± 25 % \[chosen\]. The thesis prints such figures
/// to one or two significant digits from a single experiment (e.g. "≈ 0.28 m at 3.5 m"), so a
/// quarter of the value is about the resolution of what it printed; it is a convention of this
/// report, named in every row that uses it.
pub const ABOUT_TOLERANCE: f64 = 0.25;

impl Bound {
    /// Holds or reversed as above; unresolved when ours is not finite (no data).
    pub fn judge(&self, ours: f64) -> Resolution {
        if !ours.is_finite() {
            return Resolution::Unresolved;
        }
        let holds = match *self {
            Bound::Below(x) => ours < x,
            Bound::AtMost(x) => ours <= x,
            Bound::Above(x) => ours > x,
            Bound::AtLeast(x) => ours >= x,
            Bound::About(x) => (ours - x).abs() <= ABOUT_TOLERANCE * x.abs(),
        };
        if holds {
            Resolution::Holds
        } else {
            Resolution::Reversed
        }
    }

    /// The rule as the report's note prints it.
    pub fn describe(&self) -> String {
        match *self {
            Bound::Below(x) => format!("bound: ours < {x}"),
            Bound::AtMost(x) => format!("bound: ours ≤ {x}"),
            Bound::Above(x) => format!("bound: ours > {x}"),
            Bound::AtLeast(x) => format!("bound: ours ≥ {x}"),
            Bound::About(x) => format!(
                "≈ {x}: ours within ± {:.0} % of it",
                100.0 * ABOUT_TOLERANCE
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_quantiles_match_the_known_values() {
        // Exact t₀.₉₇₅ (to 6 digits) at table entries and beyond them.
        for (dof, t) in [
            (1, 12.706205),
            (2, 4.302653),
            (5, 2.570582),
            (10, 2.228139),
            (30, 2.042272),
            (31, 2.039513),
            (40, 2.021075),
            (60, 2.000298),
            (120, 1.979930),
            (1000, 1.962339),
        ] {
            assert!((t975(dof) - t).abs() < 2e-6, "dof {dof}: {}", t975(dof));
        }
        assert!(t975(0).is_nan());
        assert!((t975(1_000_000) - Z95).abs() < 1e-5);
        // The expansion meets the table: at 30 dof it reproduces the table's last entry.
        let z = Z95;
        let v = 30.0;
        let z2 = z * z;
        let cf = z
            + z * (z2 + 1.0) / 4.0 / v
            + z * ((5.0 * z2 + 16.0) * z2 + 3.0) / 96.0 / (v * v)
            + z * (((3.0 * z2 + 19.0) * z2 + 17.0) * z2 - 15.0) / 384.0 / (v * v * v);
        assert!((cf - t975(30)).abs() < 1e-5, "{cf}");
    }

    fn seeds(v: &[f64]) -> BTreeMap<u64, f64> {
        v.iter().enumerate().map(|(i, x)| (i as u64, *x)).collect()
    }

    #[test]
    fn a_difference_inside_the_noise_is_not_resolved() {
        // 0.285 → 0.286 m with seed-to-seed scatter of a few centimetres.
        let lo = seeds(&[0.25, 0.31, 0.28, 0.30, 0.27, 0.30]);
        let hi = seeds(&[0.27, 0.29, 0.29, 0.31, 0.26, 0.306]);
        let p = Paired::of(&hi, &lo);
        assert_eq!(p.n, 6);
        assert!(p.lo < 0.0 && p.hi > 0.0, "{p:?}");
        assert_eq!(p.resolution(), Resolution::Unresolved);
    }

    #[test]
    fn a_clear_difference_is_resolved_on_its_side() {
        let lf = seeds(&[0.33, 0.31, 0.35, 0.32, 0.30]);
        let vs = seeds(&[0.12, 0.10, 0.13, 0.11, 0.12]);
        let p = Paired::of(&lf, &vs);
        assert_eq!(p.resolution(), Resolution::Holds, "{p:?}");
        assert!((p.mean - 0.206).abs() < 1e-12);
        // The same data with the claim the other way round.
        assert_eq!(Paired::of(&vs, &lf).resolution(), Resolution::Reversed);
        // Hand check: d = (0.21, 0.21, 0.22, 0.21, 0.18), s = 0.01517, t(4) = 2.776.
        let half = 2.776_445_1 * 0.015_165_750_888_103_1 / 5f64.sqrt();
        assert!((p.hi - p.mean - half).abs() < 1e-9, "{p:?}");
    }

    #[test]
    fn one_pair_or_unpaired_seeds_do_not_resolve() {
        let p = Paired::of(&seeds(&[1.0]), &seeds(&[0.0, 0.0]));
        assert_eq!((p.n, p.unpaired), (1, 1));
        assert!(p.lo.is_nan());
        assert_eq!(p.resolution(), Resolution::Unresolved);
        assert!(p.describe(3, " m").contains("1 unpaired"));
    }

    #[test]
    fn a_claim_of_several_tests() {
        use Resolution::*;
        assert_eq!(Resolution::all([Holds, Holds]), Holds);
        assert_eq!(Resolution::all([Holds, Unresolved]), Unresolved);
        assert_eq!(Resolution::all([Unresolved, Reversed, Holds]), Reversed);
        assert_eq!(Resolution::all([]), Unresolved);
    }

    #[test]
    fn fisher_exact_matches_textbook_values() {
        // Fisher's tea-tasting table (3 of 4 vs 1 of 4): two-sided p = 0.4857, one-sided 0.2429.
        assert!((fisher_exact_two_sided(3, 4, 1, 4) - 34.0 / 70.0).abs() < 1e-9);
        assert!((fisher_exact_less(1, 4, 3, 4) - 17.0 / 70.0).abs() < 1e-9);
        // Identical proportions: p = 1; 0/12 vs 12/12: p = 2 / C(24, 12).
        assert!((fisher_exact_two_sided(3, 12, 3, 12) - 1.0).abs() < 1e-9);
        let p = fisher_exact_two_sided(0, 12, 12, 12);
        assert!((p - 2.0 / 2_704_156.0).abs() < 1e-15, "{p}");
        // A sign test: the one-sided p falls as the first proportion falls below the second.
        assert!(fisher_exact_less(0, 40, 3, 12) < fisher_exact_less(10, 40, 3, 12));
    }

    #[test]
    fn wilson_interval_of_3_in_40() {
        let p = Proportion::new(3, 40);
        assert!(
            (p.ci.0 - 0.026).abs() < 5e-4 && (p.ci.1 - 0.199).abs() < 5e-4,
            "{p:?}"
        );
        assert_eq!(p.judge(0.25), Resolution::Reversed);
        assert_eq!(p.judge(0.10), Resolution::Holds);
        assert_eq!(Proportion::new(0, 0).judge(0.1), Resolution::Unresolved);
    }

    #[test]
    fn bounds_hold_on_their_side_only() {
        assert_eq!(Bound::Below(0.2).judge(0.19), Resolution::Holds);
        assert_eq!(Bound::Below(0.2).judge(0.21), Resolution::Reversed);
        assert_eq!(Bound::Above(0.1).judge(0.05), Resolution::Reversed);
        assert_eq!(Bound::AtMost(15.0).judge(15.0), Resolution::Holds);
        assert_eq!(Bound::AtMost(15.0).judge(15.1), Resolution::Reversed);
        assert_eq!(Bound::About(0.28).judge(0.30), Resolution::Holds);
        assert_eq!(Bound::About(0.28).judge(0.10), Resolution::Reversed);
        assert_eq!(Bound::About(0.28).judge(0.40), Resolution::Reversed);
        assert_eq!(Bound::Below(1.0).judge(f64::NAN), Resolution::Unresolved);
    }
}
