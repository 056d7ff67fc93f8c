//! The receiver selection of thesis §5.1.2.2 (L5805–5850), MODEL §6: which of a report's RSS
//! the pose EKF (`pose_ekf`, Eq 5.15) fuses, decided at the current estimate.
//!
//! In order: RSS below the detection threshold are not measurements at
//! all (the channel drops them); receivers whose incidence under the current estimate exceeds
//! 72° are dropped; the six largest RSS of each beacon are kept; then, when at least two beacons
//! are seen and the kept receivers' headings do not span three dimensions, the largest unused
//! RSS whose receiver heading is not in the span of those already chosen is added, until three
//! linearly independent headings are used. With a single beacon nothing is added (its attitude
//! is then unobservable and diverges; the position is still used).

use super::config::EstimatorConfig;
use super::geometry::IrGeometry;
use super::rss::RssSample;
use nalgebra::Vector3;

/// Up to three orthonormal directions: the span of the receiver headings chosen so far.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Span {
    e: [Vector3<f64>; 3],
    /// Dimension of the span.
    pub(crate) n: usize,
}

impl Span {
    /// Adds `h` if it is farther than `tol` from the span; returns whether it did.
    pub(crate) fn add(&mut self, h: &Vector3<f64>, tol: f64) -> bool {
        if self.n >= 3 {
            return false;
        }
        let mut r = *h;
        for k in 0..self.n {
            r -= self.e[k] * self.e[k].dot(&r);
        }
        let l = r.norm();
        if l > tol {
            self.e[self.n] = r / l;
            self.n += 1;
            true
        } else {
            false
        }
    }
}

/// Largest `per_beacon` honoured (fixed-size scratch).
pub const MAX_PER_BEACON: usize = 16;
/// Largest number of beacons per marker.
pub const MAX_BEACONS: usize = 8;

/// Each beacon's position in B_i, its derivative in ψ at one estimate
/// ([`PoseEkf::beacons_at`](super::pose_ekf::PoseEkf::beacons_at)) and its gain `C_b` (Eq 5.11):
/// the linearisation point of a report, read by the selection's incidence test and the update's
/// lanes as one table indexed by beacon; entries past the marker's beacons are zero.
pub type BeaconsAt = [(Vector3<f64>, Vector3<f64>, f64); MAX_BEACONS];

/// Selection scratch key (`sort_key`).
pub type SortKey = u64;

/// Bits of a [`SortKey`] below the RSS: beacon (3), receiver (8), sample index (11).
const KEY_TIE_BITS: u32 = 22;

/// Sort key of sample `k`: ascending keys are the selection's order — larger RSS first, ties
/// broken by (beacon, receiver), then by index (needed only when a wrong beacon ID gives two
/// samples the same pair). The RSS enters through the IEEE-754 total-order map of its bits
/// (monotonic in the value for every finite RSS), of which the top 42 bits are kept (sign,
/// exponent and 30 bits of mantissa: a relative resolution of 1e-9, where the RSS noise is
/// 2 %), so that the key fits one 64-bit word: the insertions and the final sort of every
/// report compare one integer. RSS closer than that count as tied and fall to (beacon,
/// receiver), so the order still never depends on the input order. At most 2048 samples
/// (8 beacons × 256 receivers).
#[inline]
fn sort_key(s: &RssSample, k: usize) -> SortKey {
    let bits = s.rss.to_bits();
    // The total-order map (negative: all bits flipped; positive: sign bit set) as one XOR with
    // the sign smeared over the word, with no branch on the sign.
    let ordered = bits ^ (((bits as i64 >> 63) as u64) | (1 << 63));
    debug_assert!(k < 1 << 11 && (s.beacon as usize) < MAX_BEACONS);
    (!ordered & !((1 << KEY_TIE_BITS) - 1))
        | ((s.beacon as u64 & 0x7) << 19)
        | ((s.receiver as u64) << 11)
        | (k as u64 & 0x7ff)
}

/// Sample index of a [`sort_key`].
#[inline]
fn key_index(key: SortKey) -> u16 {
    (key & 0x7ff) as u16
}

/// The numbers of the selection of §5.1.2.2, L5805–5850 (from [`EstimatorConfig`]), with the
/// cut-off's cosine and the collinearity tolerance's sine worked out once: two libm calls per
/// report otherwise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SelectionRule {
    /// RSS kept per beacon (at most [`MAX_PER_BEACON`]).
    pub keep: usize,
    /// Cosine of the largest incidence angle.
    pub cos_max: f64,
    /// Sine of the collinearity tolerance between receiver headings.
    pub sin_tol: f64,
    /// Independent receiver headings to reach (at most 3).
    pub need: usize,
}

impl SelectionRule {
    /// The rule of `cfg`.
    pub fn new(cfg: &EstimatorConfig) -> Self {
        Self {
            keep: cfg.per_beacon.min(MAX_PER_BEACON),
            cos_max: cfg.max_incidence_deg.to_radians().cos(),
            sin_tol: cfg.collinear_tol_deg.to_radians().sin(),
            need: cfg.independent_headings.min(3),
        }
    }
}

/// The selection of §5.1.2.2, L5805–5850 (module comment). `within_incidence(s)` tells whether
/// sample `s`'s incidence under the current estimate is within the cut-off
/// ([`within_incidence`]); `keys` is scratch (reused, no allocation once grown); the
/// chosen sample indices are written to `out` in global order, largest RSS first. Ties in RSS
/// are broken by (beacon, receiver), so the result never depends on the input order.
///
/// Cost: one pass keeps each beacon's `per_beacon` largest within the cut by insertion into a
/// short sorted list of `sort_key`s; the kept keys are then sorted together. Only
/// the rare completion step sorts the remaining samples.
pub fn select(
    samples: &[RssSample],
    geom: &IrGeometry,
    rule: &SelectionRule,
    within_incidence: impl Fn(&RssSample) -> bool,
    keys: &mut Vec<SortKey>,
    out: &mut Vec<u16>,
) {
    out.clear();
    // (Bounded here too, so that the list indices below need no bounds checks.)
    let keep = rule.keep.min(MAX_PER_BEACON);
    // Beacon b's list is lists[b][..n_top[b]], ascending keys (entries past n_top are stale;
    // the scratch is not cleared).
    // The scratch holds the lists, then as much room again for their union.
    if keys.len() < 2 * MAX_BEACONS * MAX_PER_BEACON {
        keys.resize(2 * MAX_BEACONS * MAX_PER_BEACON, 0);
    }
    let lists: &mut [[SortKey; MAX_PER_BEACON]; 2 * MAX_BEACONS] = keys
        [..2 * MAX_BEACONS * MAX_PER_BEACON]
        .as_chunks_mut::<MAX_PER_BEACON>()
        .0
        .try_into()
        .expect("sized above");
    let mut n_top = [0usize; MAX_BEACONS];
    // The key a sample of beacon b must beat: its list's last once the list is full, else
    // `SortKey::MAX` (above every key: the top bit of a finite RSS's key is clear).
    let mut bar = [SortKey::MAX; MAX_BEACONS];
    let mut seen = 0u32;
    for (k, s) in samples.iter().enumerate() {
        let b = s.beacon as usize % MAX_BEACONS;
        seen |= 1 << b;
        if keep == 0 {
            continue;
        }
        let key = sort_key(s, k);
        // A sample enters iff it beats the beacon's bar and is within the cut; the cheap key
        // test goes first (about a quarter of a report's samples fail it).
        if key >= bar[b] || !within_incidence(s) {
            continue;
        }
        let (list, n) = (&mut lists[b], n_top[b]);
        // (keep ≤ MAX_PER_BEACON: the second bound repeats it so that the shifts need no
        // bounds checks.)
        let mut p = n.min(keep - 1).min(MAX_PER_BEACON - 1);
        while p > 0 && key < list[p - 1] {
            list[p] = list[p - 1];
            p -= 1;
        }
        list[p] = key;
        if n + 1 >= keep {
            n_top[b] = keep;
            bar[b] = list[keep - 1];
        } else {
            n_top[b] = n + 1;
        }
    }
    // Fuse in global RSS order, interleaving the beacons (the kept keys sorted together):
    // sequential scalar updates from one beacon only would first pull ψ_ij wherever that beacon
    // alone explains its RSS.
    let (lists, all) = lists.split_at_mut(MAX_BEACONS);
    let all = all.as_flattened_mut();
    // Each list is already ascending, so the union is built by merging the lists one after
    // another into it from the back (the classic in-place merge into a buffer with room at its
    // end): each merge stops once the new list is placed, and the keys are distinct (they hold
    // the sample index), so the result is exactly the sorted union — about half the work of
    // sorting the ~20 keys afresh.
    let mut n_all = 0;
    for (list, &n) in lists.iter().zip(&n_top) {
        // (n ≤ keep ≤ MAX_PER_BEACON, and the union fits: said once, so that the merge's
        // indices need no checks.)
        let n = n.min(MAX_PER_BEACON);
        assert!(n_all + n <= all.len());
        let (mut i, mut j) = (n_all, n);
        while j > 0 {
            let b = list[j - 1];
            if i > 0 && all[i - 1] > b {
                all[i + j - 1] = all[i - 1];
                i -= 1;
            } else {
                all[i + j - 1] = b;
                j -= 1;
            }
        }
        n_all += n;
    }
    let all = &all[..n_all];
    out.extend(all.iter().map(|&key| key_index(key)));
    if seen.count_ones() < 2 {
        return;
    }
    let (tol, need) = (rule.sin_tol, rule.need);
    let mut span = Span::default();
    // The strongest RSS of a report come from few receivers (all beacons light the ones facing
    // the marker), so most headings tested here repeat one the span has just refused: a refused
    // receiver is skipped until the span grows, since the same heading against the same span
    // is the same arithmetic and is refused again (the result is unchanged, bit for bit).
    let mut refused = [0u64; 4];
    for &k in out.iter() {
        if span.n >= need {
            break;
        }
        let n = samples[k as usize].receiver as usize;
        let (word, bit) = (n >> 6, 1u64 << (n & 63));
        if refused[word] & bit != 0 {
            continue;
        }
        if span.add(&geom.receivers[n].heading_b, tol) {
            refused = [0; 4];
        } else {
            refused[word] |= bit;
        }
    }
    if span.n >= need {
        return;
    }
    // Rare: complete the headings with the largest unused RSS, in global order.
    keys.clear();
    keys.extend(
        samples
            .iter()
            .enumerate()
            .filter(|(k, _)| !out.contains(&(*k as u16)))
            .map(|(k, s)| sort_key(s, k)),
    );
    keys.sort_unstable();
    for &key in keys.iter() {
        if span.n >= need {
            break;
        }
        let k = key_index(key);
        let h = &geom.receivers[samples[k as usize].receiver as usize].heading_b;
        if span.add(h, tol) {
            out.push(k);
        }
    }
}

/// Whether a beacon at `pb` (B_i) reaches receiver `n` within the incidence cut-off whose
/// cosine is `cos_max` (> 0): `h·d ≥ cos_max |d|`, squared to avoid a root and a division.
#[inline]
pub fn within_incidence(geom: &IrGeometry, n: usize, pb: &Vector3<f64>, cos_max: f64) -> bool {
    let r = &geom.receivers[n];
    let d = pb - r.pos_b;
    let hd = r.heading_b.dot(&d);
    hd > 0.0 && hd * hd >= cos_max * cos_max * d.norm_squared()
}

/// The selection ([`select`]) at the estimate whose beacon positions in B_i are `at`
/// ([`PoseEkf::beacons_at`](super::pose_ekf::PoseEkf::beacons_at); the update of the same
/// report linearises there too): the chosen sample indices into `sel` (`keys` is scratch).
pub fn select_with(
    geom: &IrGeometry,
    rule: &SelectionRule,
    samples: &[RssSample],
    at: &BeaconsAt,
    keys: &mut Vec<SortKey>,
    sel: &mut Vec<u16>,
) {
    let cos_max = rule.cos_max;
    select(
        samples,
        geom,
        rule,
        |s| {
            // (Masked like the selection's lists: beacon indices are below MAX_BEACONS.)
            let pb = &at[s.beacon as usize % MAX_BEACONS].0;
            within_incidence(geom, s.receiver as usize, pb, cos_max)
        },
        keys,
        sel,
    );
}

#[cfg(test)]
mod tests {
    use super::super::geometry::GeometryConfig;
    use super::super::rss::RssModel;
    use super::*;

    fn geom() -> IrGeometry {
        IrGeometry::design(&GeometryConfig::default(), 0.17, &RssModel::default())
    }

    /// The selection of `s` under `cfg`'s rule, with `within` standing in for the incidence test.
    fn selected(
        s: &[RssSample],
        g: &IrGeometry,
        cfg: &EstimatorConfig,
        within: impl Fn(&RssSample) -> bool,
    ) -> Vec<u16> {
        let (mut keys, mut out) = (Vec::new(), Vec::new());
        select(s, g, &SelectionRule::new(cfg), within, &mut keys, &mut out);
        out
    }

    fn sample(beacon: u8, receiver: u8, rss: f64) -> RssSample {
        RssSample {
            beacon,
            receiver,
            rss,
        }
    }

    #[test]
    fn selection_drops_receivers_beyond_72_degrees_of_incidence() {
        let g = geom();
        let cfg = EstimatorConfig::default();
        let s = [
            sample(0, 0, 900.0),
            sample(0, 2, 800.0),
            sample(1, 4, 700.0),
        ];
        // Receiver 2's incidence is 75°: dropped even though its RSS is large.
        let out = selected(&s, &g, &cfg, |x| x.receiver != 2);
        assert!(!out.contains(&1));
        assert!(out.contains(&0) && out.contains(&2));
        // At 70° it is kept.
        let out = selected(&s, &g, &cfg, |_| true);
        assert!(out.contains(&1));
    }

    #[test]
    fn selection_keeps_the_six_largest_rss_per_beacon() {
        let g = geom();
        let cfg = EstimatorConfig::default();
        // Beacon 0 at 9 receivers spanning 3-D (horizontal and 45° of the top and bottom
        // stations); beacon 1 at two.
        let rx = [0u8, 1, 2, 3, 16, 17, 18, 19, 15];
        let mut s: Vec<RssSample> = rx
            .iter()
            .enumerate()
            .map(|(k, &r)| sample(0, r, 1000.0 - 10.0 * k as f64))
            .collect();
        s.push(sample(1, 4, 300.0));
        s.push(sample(1, 5, 250.0));
        let out = selected(&s, &g, &cfg, |_| true);
        let b0: Vec<u16> = out
            .iter()
            .copied()
            .filter(|&k| s[k as usize].beacon == 0)
            .collect();
        assert_eq!(b0.len(), 6, "six per beacon");
        assert!(b0.iter().all(|&k| k < 6), "the six largest: {b0:?}");
        assert_eq!(out.len(), 8, "and both of beacon 1's");
    }

    #[test]
    fn selection_adds_non_collinear_receivers_until_three_headings_span_3d() {
        let g = geom();
        let cfg = EstimatorConfig::default();
        // The kept samples all come from horizontal receivers (0, 2, 4: headings in a plane);
        // receiver 1 (45° up) and 17 (45° down) are beyond 72° under the estimate but have RSS.
        let s = [
            sample(0, 0, 900.0),
            sample(0, 2, 800.0),
            sample(1, 4, 700.0),
            sample(1, 1, 400.0),
            sample(1, 17, 300.0),
            sample(0, 6, 200.0),
        ];
        let horizontal = |x: &RssSample| x.receiver.is_multiple_of(2);
        let out = selected(&s, &g, &cfg, horizontal);
        // The largest non-coplanar one (receiver 1) is added, and only it.
        assert!(out.contains(&3), "{out:?}");
        assert!(
            !out.contains(&4),
            "one is enough for three dimensions: {out:?}"
        );
        // Receiver 6 (horizontal, coplanar with the others) is never what completes the set.
        let mut no_up = s.to_vec();
        no_up.remove(3);
        no_up.remove(3);
        let out = selected(&no_up, &g, &cfg, |x| x.receiver != 6 && horizontal(x));
        assert!(!out.contains(&3), "coplanar heading not added: {out:?}");
    }

    #[test]
    fn selection_adds_nothing_when_a_single_beacon_is_seen() {
        let g = geom();
        let cfg = EstimatorConfig::default();
        let s = [
            sample(2, 0, 900.0),
            sample(2, 2, 800.0),
            sample(2, 1, 500.0),
        ];
        let horizontal = |x: &RssSample| x.receiver.is_multiple_of(2);
        let out = selected(&s, &g, &cfg, horizontal);
        assert_eq!(out, vec![0, 1], "no extra selection with one beacon");
        // With a second beacon seen, the same receiver 1 would be added.
        let s2 = [s[0], s[1], s[2], sample(3, 4, 450.0)];
        let out = selected(&s2, &g, &cfg, horizontal);
        assert!(out.contains(&2));
    }
}
