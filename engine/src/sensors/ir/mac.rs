//! The markers' distributed assignments over the IR channel, beyond the thesis: the super-slot
//! of each marker (an adaptive TDMA) and the beacon-code set ("colour") of each marker (codes
//! reused beyond two hops of interference). The thesis's channel is a TDMA whose super-slots
//! are "selected a priori" (§5.1.2.1, L5290–5298; Appendix C, L12277–12290), which "compromises
//! the scalability" (L11282–11288); it names an adaptive TDMA or the CSMA of its ref \[86\] as
//! the way out (L5168–5174). This is the adaptive TDMA.
//!
//! **Why TDMA and not CSMA** \[chosen\]: the beacon IDs (Appendix B) are one bit per TDMA
//! period in a fixed position of the period, decoded by a receiver that only tracks the
//! rotation of a 24-bit sequence; Eq 5.19's report rate and the Appendix C synchronisation
//! assume a periodic emission. A CSMA emitter defers by random back-offs, so its beacon pulses
//! would fall at random times and the bit clock of the ID decoder would break. An adaptive
//! TDMA keeps all of that and only makes the super-slot (and the code set) a per-marker choice.
//!
//! **The rule** (one round per report period, the frame information riding on the
//! communication bitstream the thesis's beacons already carry, Fig 5.11, L5320–5330):
//! - Every receiver i hears the markers within the interference range (the range at which a
//!   beacon can reach the detection threshold at some receiver, from the RSS model; line of
//!   sight is ignored, which is conservative) and its own marker. Per value (super-slot or
//!   colour) it counts the markers using it: one = clean, two or more = a collision (for slots:
//!   the pulses overlap; for colours: two markers with the same codes). It broadcasts the mask
//!   of values in use and the mask of values in collision with its next emission — which it
//!   only has if it holds a super-slot — so the markers it hears learn, one report period
//!   later, the occupancy two hops away. (The frame information is taken to reach every marker
//!   the receiver hears, even one at which the receiver's own super-slot collides: a lost one
//!   would only slow the convergence.)
//! - A marker in a value reported in collision by any receiver that hears it (or by its own)
//!   keeps it with probability 1/2 \[chosen\] (the ALOHA-style symmetric back-off that breaks
//!   the tie without knowing who else is in it), else moves to a value drawn uniformly from
//!   those no receiver it heard from reported in use. With no such value, a super-slot is
//!   released (the marker goes silent and waits); a colour is kept (the clash is counted).
//! - A silent marker takes a value drawn uniformly from those reported free.
//! - Start: the thesis's a-priori assignment, marker j in value `j mod n_values` (its super-slot
//!   order and code book order, so a formation that fits the a-priori TDMA never collides and
//!   never draws). The protocol converges when no receiver reports a collision.
//!
//! Cost: O(k) per receiver per report (k = markers heard), O(N) per report period for the
//! markers' decisions; no allocation after construction.

use crate::rng::{ChaCha8Rng, Purpose, stream};
use rand::RngExt;

/// A marker without a value (a silent marker without a super-slot).
pub const NONE: u8 = u8::MAX;
/// Largest number of values (the masks are 64-bit words).
pub const MAX_VALUES: u32 = 64;
/// Receiver observation not yet made.
const NEVER: u64 = u64::MAX;

/// Probability that a marker in a collided value keeps it for the next round. \[chosen\] 1/2:
/// with two markers in one value, one of them moves in half the rounds, and the expected time
/// to resolve is two rounds.
const KEEP_PROB: f64 = 0.5;

/// One distributed assignment of a value in `0..n_values` to every marker (module comment).
#[derive(Clone, Debug)]
pub struct Assignment {
    n_values: u32,
    /// Whether a marker with no free value gives its value up (super-slots) or keeps it.
    release: bool,
    /// Per marker: its value (`NONE` = none).
    value: Vec<u8>,
    /// Per marker, this round: values reported in use by the receivers it heard from.
    busy: Vec<u64>,
    /// Per marker, this round: its value reported in collision.
    conflict: Vec<bool>,
    /// Per receiver: values heard with exactly one user, at its last observation.
    clean: Vec<u64>,
    /// Per receiver: values heard with two or more users, at its last observation.
    multi: Vec<u64>,
    /// Per receiver: the round of its last observation (`NEVER`).
    observed: Vec<u64>,
    /// Per marker: its decision stream.
    rng: Vec<ChaCha8Rng>,
    /// The current round.
    round: u64,
    /// Values changed (a move, a release or a take).
    pub changes: u64,
    /// Collisions observed: (receiver, round, value) with two or more users.
    pub collisions: u64,
    /// The last round in which a value changed (`None` = never).
    pub last_change_round: Option<u64>,
}

impl Assignment {
    /// `n_markers` markers at the a-priori values `j mod n_values` (`n_values` in
    /// 1..=[`MAX_VALUES`]), their decision streams `(seed, j, purpose)`.
    pub fn new(
        n_markers: usize,
        n_values: u32,
        release: bool,
        seed: u64,
        purpose: Purpose,
    ) -> Self {
        let n_values = n_values.clamp(1, MAX_VALUES);
        Self {
            n_values,
            release,
            value: (0..n_markers)
                .map(|j| (j as u32 % n_values) as u8)
                .collect(),
            busy: vec![0; n_markers],
            conflict: vec![false; n_markers],
            clean: vec![0; n_markers],
            multi: vec![0; n_markers],
            observed: vec![NEVER; n_markers],
            rng: (0..n_markers)
                .map(|j| stream(seed, j as u32, purpose))
                .collect(),
            round: 0,
            changes: 0,
            collisions: 0,
            last_change_round: None,
        }
    }

    /// Number of values.
    pub fn n_values(&self) -> u32 {
        self.n_values
    }

    /// Marker `j`'s value (`NONE` = none).
    #[inline]
    pub fn value(&self, j: usize) -> u8 {
        self.value[j]
    }

    /// Forces marker `j` into value `v` (tests and fault studies: a forced collision).
    pub fn force(&mut self, j: usize, v: u8) {
        self.value[j] = v;
    }

    /// The mask of all values.
    fn all(&self) -> u64 {
        if self.n_values >= 64 {
            u64::MAX
        } else {
            (1u64 << self.n_values) - 1
        }
    }

    /// Receiver `i`'s observation this round of the markers `heard` (not containing `i`);
    /// `emits` says whether `i` can broadcast its frame information (it holds a super-slot).
    /// Returns the number of values in collision at `i`.
    pub fn observe(&mut self, i: usize, heard: &[usize], emits: bool) -> u32 {
        let (mut once, mut multi) = (0u64, 0u64);
        let mut add = |v: u8| {
            if v != NONE {
                let b = 1u64 << v;
                multi |= once & b;
                once |= b;
            }
        };
        add(self.value[i]);
        for &j in heard {
            add(self.value[j]);
        }
        // A second observation of the same receiver in one round replaces the first.
        let counted = self.observed[i] != self.round;
        self.clean[i] = once & !multi;
        self.multi[i] = multi;
        self.observed[i] = self.round;
        let tell = |j: usize, this: &mut Self| {
            this.busy[j] |= once;
            let v = this.value[j];
            if v != NONE && multi >> v & 1 == 1 {
                this.conflict[j] = true;
            }
        };
        tell(i, self);
        if emits {
            for &j in heard {
                tell(j, self);
            }
        }
        let n = multi.count_ones();
        if counted {
            self.collisions += n as u64;
        }
        n
    }

    /// Whether receiver `i` heard marker `j` alone in its value at its last observation (a
    /// receiver not yet observed assumes the a-priori assignment: `j`'s value differs from its
    /// own).
    #[inline]
    pub fn clean_at(&self, i: usize, j: usize) -> bool {
        let v = self.value[j];
        if v == NONE {
            return false;
        }
        if self.observed[i] == NEVER {
            return v != self.value[i];
        }
        self.clean[i] >> v & 1 == 1 && v != self.value[i]
    }

    /// Closes the round: every marker decides by the rule of the module comment from what it
    /// learned, and the next round starts. Returns the number of markers that changed value.
    pub fn advance(&mut self) -> u32 {
        let all = self.all();
        let mut changed = 0;
        for j in 0..self.value.len() {
            let v = self.value[j];
            let free = all & !self.busy[j];
            let pick = |rng: &mut ChaCha8Rng| -> u8 {
                let k = rng.random_range(0..free.count_ones());
                nth_bit(free, k)
            };
            let next = if v == NONE {
                if free != 0 {
                    pick(&mut self.rng[j])
                } else {
                    NONE
                }
            } else if self.conflict[j] {
                let rng = &mut self.rng[j];
                if rng.random::<f64>() < KEEP_PROB {
                    v
                } else if free != 0 {
                    pick(rng)
                } else if self.release {
                    NONE
                } else {
                    v
                }
            } else {
                v
            };
            if next != v {
                self.value[j] = next;
                changed += 1;
            }
            self.busy[j] = 0;
            self.conflict[j] = false;
        }
        if changed > 0 {
            self.changes += changed as u64;
            self.last_change_round = Some(self.round);
        }
        self.round += 1;
        changed
    }
}

/// The index of the `k`-th set bit of `mask` (`k < mask.count_ones()`).
#[inline]
fn nth_bit(mut mask: u64, k: u32) -> u8 {
    for _ in 0..k {
        mask &= mask - 1;
    }
    mask.trailing_zeros() as u8
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    /// A triangular lattice of `n` points at spacing `a`, rows of `w`.
    fn lattice(n: usize, w: usize, a: f64) -> Vec<Vector2<f64>> {
        (0..n)
            .map(|k| {
                let (r, c) = (k / w, k % w);
                Vector2::new(
                    a * (c as f64 + 0.5 * (r % 2) as f64),
                    a * r as f64 * 3f64.sqrt() / 2.0,
                )
            })
            .collect()
    }

    /// One round over every receiver: returns the collisions seen.
    fn round(
        a: &mut Assignment,
        p: &[Vector2<f64>],
        range: f64,
        slots: Option<&Assignment>,
    ) -> u32 {
        let mut heard = Vec::new();
        let mut coll = 0;
        for i in 0..p.len() {
            heard.clear();
            heard.extend((0..p.len()).filter(|&j| j != i && (p[j] - p[i]).norm() <= range));
            let emits = slots.is_none_or(|s| s.value(i) != NONE);
            coll += a.observe(i, &heard, emits);
        }
        coll
    }

    #[test]
    fn slots_converge_on_a_static_lattice_and_stay_collision_free() {
        // 100 markers, 1.7 m lattice, 5.4 m interference: a receiver hears up to ~37 markers;
        // 56 super-slots (48 leave some markers silent: the random packing is not optimal).
        let p = lattice(100, 10, 1.7);
        let mut a = Assignment::new(100, 56, true, 7, Purpose::IrSlot);
        // Start from a crowded schedule (8 values in use), as after neighbourhoods change.
        for j in 0..100 {
            a.force(j, (j % 8) as u8);
        }
        let mut first = None;
        for r in 0..400 {
            let c = round(&mut a, &p, 5.4, None);
            if c == 0 && first.is_none() {
                first = Some(r);
            }
            a.advance();
        }
        let first = first.expect("converged");
        assert!(first > 0, "the crowded start collides");
        println!("converged after {first} rounds, {} changes", a.changes);
        // After convergence: no collision in any later round, and nothing changes.
        let changes = a.changes;
        for _ in 0..50 {
            assert_eq!(round(&mut a, &p, 5.4, None), 0);
            assert_eq!(a.advance(), 0);
        }
        assert_eq!(a.changes, changes);
        // Every pair of markers heard by a common receiver differs (own marker included).
        for i in 0..p.len() {
            let heard: Vec<usize> = (0..p.len())
                .filter(|&j| (p[j] - p[i]).norm() <= 5.4)
                .collect();
            for (x, &j) in heard.iter().enumerate() {
                assert_ne!(a.value(j), NONE, "marker {j} silent");
                for &k in &heard[x + 1..] {
                    assert_ne!(a.value(j), a.value(k), "{j} and {k} share a slot at {i}");
                }
            }
        }
    }

    #[test]
    fn a_forced_collision_is_counted_and_resolved() {
        let p = lattice(6, 3, 1.7);
        let mut a = Assignment::new(6, 7, true, 1, Purpose::IrSlot);
        // The a-priori assignment: no collision, no change, no draw.
        for _ in 0..5 {
            assert_eq!(round(&mut a, &p, 5.4, None), 0);
            assert_eq!(a.advance(), 0);
        }
        assert_eq!((a.collisions, a.changes), (0, 0));
        a.force(4, a.value(1));
        assert!(!a.clean_at(0, 1) || a.observed[0] != NEVER);
        let c = round(&mut a, &p, 5.4, None);
        assert!(c >= 1 && a.collisions >= 1, "{c}");
        assert!(
            !a.clean_at(0, 1) && !a.clean_at(0, 4),
            "both lost at a common receiver"
        );
        a.advance();
        for _ in 0..40 {
            round(&mut a, &p, 5.4, None);
            a.advance();
        }
        assert_eq!(round(&mut a, &p, 5.4, None), 0, "resolved");
        assert!(a.changes >= 1);
    }

    #[test]
    fn too_few_slots_leave_markers_silent_not_colliding_forever() {
        // 12 markers all in range of each other, 7 slots: at most 7 hold one.
        let p = lattice(12, 4, 1.0);
        let mut a = Assignment::new(12, 7, true, 3, Purpose::IrSlot);
        for _ in 0..300 {
            round(&mut a, &p, 10.0, None);
            a.advance();
        }
        let held = (0..12).filter(|&j| a.value(j) != NONE).count();
        assert!(held <= 7, "{held}");
        assert!(held >= 5, "{held}: the free slots are taken");
    }

    #[test]
    fn colours_are_never_equal_within_two_hops_after_convergence() {
        let p = lattice(100, 10, 1.7);
        let range = 5.4;
        let mut slots = Assignment::new(100, 64, true, 2, Purpose::IrSlot);
        let mut codes = Assignment::new(100, 64, false, 2, Purpose::IrCode);
        for _ in 0..400 {
            round(&mut slots, &p, range, None);
            round(&mut codes, &p, range, Some(&slots));
            slots.advance();
            codes.advance();
        }
        for i in 0..p.len() {
            for j in 0..p.len() {
                if i == j {
                    continue;
                }
                let two_hops = (p[i] - p[j]).norm() <= range
                    || (0..p.len())
                        .any(|r| (p[r] - p[i]).norm() <= range && (p[r] - p[j]).norm() <= range);
                if two_hops {
                    assert_ne!(codes.value(i), codes.value(j), "{i} and {j}");
                }
            }
        }
    }

    #[test]
    fn nth_bit_counts_set_bits() {
        assert_eq!(nth_bit(0b1011_0100, 0), 2);
        assert_eq!(nth_bit(0b1011_0100, 2), 5);
        assert_eq!(nth_bit(1 << 63, 0), 63);
    }
}
