//! Beacon IDs over the IR channel, thesis Appendix B (L11950–12200), MODEL §6: every beacon
//! repeats a 12-bit code, Manchester-encoded to 24 bits (one bit per TDMA period in its slot); the
//! receiver does not know where the sequence starts, so codes must stay apart under every
//! rotation; received bits are smoothed into fuzzy bits (Eq B.1, w = 0.5) and the code is valid
//! only when every fuzzy bit is decided; a valid code is matched to the code book under all
//! rotations with a bounded number of bit errors.
//!
//! **Code-set finding.** The thesis states 32 codes with pairwise Hamming distance ≥ 5 under
//! rotation (L12190). Searching the 12-bit codes (greedy in lexicographic order and 30 random
//! orders), at most 18 Manchester codes keep d ≥ 5 under every rotation of the 24-bit sequence,
//! and at most 20 under rotations by whole Manchester symbols — and a sphere-packing bound
//! (12-word rotation orbits × 13-word radius-1 balls in 2¹² words) caps the latter near 26 — so
//! 32 is not reachable under that reading. \[chosen\] d_min = 4 under every rotation, which gives
//! 169 codes of which the first 32 are used: a single bit error is corrected deterministically
//! and the fuzzy bits absorb errors that are not persistent (the thesis's argument, L12170). The
//! key `sensor.ir.ids.d_min` picks the distance, so `d_min = 5` (18 codes, enough for
//! `n_uav × beacons ≤ 18`) can be studied; a d_min with fewer codes than the beacons need is
//! refused by the scenario's validation.

use rand::{Rng, RngExt};
use std::sync::OnceLock;

/// Bits of the base code. \[thesis\] N_code = 12.
pub const CODE_BITS: u32 = 12;
/// Bits of the Manchester sequence.
pub const SEQ_BITS: u32 = 2 * CODE_BITS;
const SEQ_MASK: u32 = (1 << SEQ_BITS) - 1;
/// The default code distance, `sensor.ir.ids.d_min` \[chosen\] 4 (module comment).
pub const DEFAULT_D_MIN: u32 = 4;
/// Codes a book holds at most: the thesis's 32 (L12190).
pub const BOOK_CODES: usize = 32;

/// Manchester encoding, lowest bit first (Fig B.1b): a '1' emits "pulse, no pulse", a '0'
/// "no pulse, pulse", so every sequence carries exactly 12 pulses.
pub fn manchester(code: u32) -> u32 {
    let mut m = 0;
    for b in 0..CODE_BITS {
        let pair = if (code >> b) & 1 == 1 { 0b01 } else { 0b10 };
        m |= pair << (2 * b);
    }
    m
}

/// Rotation of a 24-bit sequence by `k` positions.
#[inline]
pub fn rotate(x: u32, k: u32) -> u32 {
    let k = k % SEQ_BITS;
    if k == 0 {
        x
    } else {
        ((x >> k) | (x << (SEQ_BITS - k))) & SEQ_MASK
    }
}

/// Smallest Hamming distance between `a` and any rotation of `b`.
#[inline]
pub fn rot_distance(a: u32, b: u32) -> u32 {
    (0..SEQ_BITS)
        .map(|k| (rotate(b, k) ^ a).count_ones())
        .min()
        .unwrap_or(0)
}

/// The beacon code book.
#[derive(Clone, Debug, PartialEq)]
pub struct CodeBook {
    /// Manchester sequences of the codes, index = beacon ID.
    pub seqs: Vec<u32>,
    /// Minimum rotational distance the set was built with.
    pub d_min: u32,
}

impl CodeBook {
    /// Greedy search over the 12-bit codes (lexicographic) for `n` Manchester sequences with
    /// pairwise rotational Hamming distance ≥ `d_min` (fewer if the search runs out).
    pub fn generate(d_min: u32, n: usize) -> Self {
        let mut seqs: Vec<u32> = Vec::with_capacity(n);
        for c in 1..(1u32 << CODE_BITS) {
            if seqs.len() >= n {
                break;
            }
            let m = manchester(c);
            if seqs.iter().all(|&a| rot_distance(a, m) >= d_min) {
                seqs.push(m);
            }
        }
        Self { seqs, d_min }
    }

    /// The default book: 32 codes at d_min = 4 (see the module comment), computed once.
    pub fn default_book() -> &'static CodeBook {
        Self::book(DEFAULT_D_MIN)
    }

    /// The book of `sensor.ir.ids.d_min`: at most [`BOOK_CODES`] codes at pairwise rotational
    /// distance ≥ `d_min` (fewer where the search runs out: 18 at d_min = 5), computed once per
    /// d_min. `d_min` above [`SEQ_BITS`] is treated as [`SEQ_BITS`] (no two distinct sequences
    /// are further apart).
    pub fn book(d_min: u32) -> &'static CodeBook {
        static BOOKS: [OnceLock<CodeBook>; SEQ_BITS as usize + 1] =
            [const { OnceLock::new() }; SEQ_BITS as usize + 1];
        let d = d_min.min(SEQ_BITS);
        BOOKS[d as usize].get_or_init(|| CodeBook::generate(d, BOOK_CODES))
    }

    /// The first `n` codes of the greedy book at `d_min` (`sensor.ir.ids.codes`; fewer where
    /// the search runs out: 169 at d_min 3–4, 351 at 1–2, 18 at 5), computed once per
    /// (d_min, n). The first 32 are those of [`Self::book`] (the greedy order is fixed), so a
    /// larger book keeps every code a smaller one gives.
    pub fn book_of(d_min: u32, n: usize) -> &'static CodeBook {
        use std::sync::Mutex;
        static BOOKS: Mutex<Vec<(u32, usize, &'static CodeBook)>> = Mutex::new(Vec::new());
        let d = d_min.min(SEQ_BITS);
        if n == BOOK_CODES {
            return Self::book(d);
        }
        let mut books = BOOKS.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(&(_, _, b)) = books.iter().find(|(dd, nn, _)| *dd == d && *nn == n) {
            return b;
        }
        // One leak per distinct (d_min, n) a process asks for: a handful of small books.
        let b: &'static CodeBook = Box::leak(Box::new(CodeBook::generate(d, n)));
        books.push((d, n, b));
        b
    }

    /// Errors corrected deterministically: ⌊(d_min − 1) / 2⌋.
    pub fn max_errors(&self) -> u32 {
        self.d_min.saturating_sub(1) / 2
    }

    /// The ID whose sequence, under some rotation, is within `max_errors` of `word`, if exactly
    /// one is closest.
    // Called only when a decoder's decided word changes: kept out of `IdDecoder::report`, whose
    // per-report path it would otherwise bloat (and where its rotation search compiled worse).
    #[inline(never)]
    pub fn decode(&self, word: u32) -> Option<usize> {
        let mut best = (u32::MAX, usize::MAX);
        let mut tie = false;
        for (id, &s) in self.seqs.iter().enumerate() {
            let d = rot_distance(word, s);
            if d < best.0 {
                best = (d, id);
                tie = false;
            } else if d == best.0 {
                tie = true;
            }
        }
        (best.0 <= self.max_errors() && !tie).then_some(best.1)
    }
}

/// Fuzzy-bit thresholds: a bit is decided '1' above `FUZZY_HI`, '0' below `FUZZY_LO`.
/// [chosen] 0.7 / 0.3: with w = 0.5 one correct reception from the undecided 0.5 decides a bit,
/// a single error makes it undecided again (0.75 → 0.375).
const FUZZY_HI: f32 = 0.7;
const FUZZY_LO: f32 = 0.3;

/// What the ID decoders of a run share (Appendix B): the code book, the channel's false-pulse
/// rate and the decoder's constants. Fixed when the sensor is built.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IdChannel<'a> {
    /// The codes the decoders match against.
    pub book: &'a CodeBook,
    /// Probability of a false pulse in an empty position.
    pub p_false: f64,
    /// Fuzzy weight w of Eq B.1.
    pub w: f32,
    /// A beacon undetected for this long loses its ID \[s\].
    pub lost_after_s: f64,
}

/// One report's worth of a beacon's emission: `n_bits` TDMA periods of its Manchester
/// sequence `seq`, starting at emitter bit `start`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Emission {
    /// The beacon's Manchester sequence.
    pub seq: u32,
    /// Emitter bit of the report's first TDMA period.
    pub start: u32,
    /// TDMA periods in the report.
    pub n_bits: u32,
}

/// One beacon's ID acquisition at one observer (Eq B.1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IdDecoder {
    fuzzy: [f32; SEQ_BITS as usize],
    /// Receiver-side bit index of the next TDMA period.
    pos: u32,
    /// Last decided word (bit l = 1 when fuzzy bit l is decided '1'); `u32::MAX` = undecided.
    word: u32,
    /// The last valid decoded ID.
    id: Option<u16>,
    /// When the beacon was last detected [s].
    last_seen_s: f64,
    /// Every fuzzy bit within 0.01 of 0 or 1.
    saturated: bool,
}

impl IdDecoder {
    /// A fresh decoder (all fuzzy bits undecided) whose bit clock is `phase` positions away
    /// from the emitter's (the unknown rotation of Fig B.1c).
    pub fn new(phase: u32) -> Self {
        Self {
            fuzzy: [0.5; SEQ_BITS as usize],
            pos: phase % SEQ_BITS,
            word: u32::MAX,
            id: None,
            last_seen_s: f64::NEG_INFINITY,
            saturated: false,
        }
    }

    /// The acquired ID, if any.
    pub fn id(&self) -> Option<usize> {
        self.id.map(|x| x as usize)
    }

    /// Forgets the ID and the fuzzy bits (beacon lost).
    pub fn reset(&mut self) {
        *self = Self::new(self.pos);
    }

    /// One report of emission `tx` over channel `ch`: each pulse missed with probability
    /// `p_miss` (this report's, from the beacon's RSS) and a false pulse in an empty position
    /// with probability `ch.p_false`. Updates the fuzzy bits (Eq B.1 with weight `ch.w`),
    /// decodes when the decided word changed, and returns the ID. `detected` says whether the
    /// beacon was detected at all at `t_s`.
    pub fn report<R: Rng>(
        &mut self,
        ch: &IdChannel,
        tx: Emission,
        p_miss: f64,
        detected: bool,
        t_s: f64,
        rng: &mut R,
    ) -> Option<usize> {
        if detected {
            self.last_seen_s = t_s;
        } else if t_s - self.last_seen_s > ch.lost_after_s {
            if self.id.is_some() || self.word != u32::MAX {
                self.reset();
            }
            // A lost beacon's slot is not tracked: nothing to accumulate.
            return None;
        }
        // Fields read past the early return: unpacking both structs on entry cost every report
        // a few loads (measured with callgrind).
        let (tx_seq, tx_pos, n_bits, p_false) = (tx.seq, tx.start, tx.n_bits, ch.p_false);
        // A decoded code received without errors: every fuzzy bit is already saturated towards
        // what arrives (w^k after k agreeing receptions), so the update changes no decision and
        // is skipped; the bit clock still advances.
        let offset = (tx_pos + SEQ_BITS - self.pos % SEQ_BITS) % SEQ_BITS;
        if p_miss <= 1e-12
            && p_false <= 1e-12
            && self.saturated
            && self.word == rotate(tx_seq, offset)
        {
            self.pos = (self.pos + n_bits) % SEQ_BITS;
            return self.id();
        }
        let bernoulli = |p: f64, rng: &mut R| {
            if p <= 1e-12 {
                false
            } else if p >= 1.0 - 1e-12 {
                true
            } else {
                rng.random::<f64>() < p
            }
        };
        let (mut tx_bit, mut l, w) = (tx_pos % SEQ_BITS, self.pos % SEQ_BITS, ch.w);
        for _ in 0..n_bits {
            let tx = (tx_seq >> tx_bit) & 1 == 1;
            let rx = if tx {
                !bernoulli(p_miss, rng)
            } else {
                bernoulli(p_false, rng)
            };
            let f = &mut self.fuzzy[l as usize];
            *f = *f * w + if rx { 1.0 - w } else { 0.0 };
            tx_bit = if tx_bit + 1 == SEQ_BITS {
                0
            } else {
                tx_bit + 1
            };
            l = if l + 1 == SEQ_BITS { 0 } else { l + 1 };
        }
        self.pos = l;
        self.saturated = self.fuzzy.iter().all(|&f| !(0.01..=0.99).contains(&f));
        let mut word = 0u32;
        for (l, &f) in self.fuzzy.iter().enumerate() {
            if f > FUZZY_HI {
                word |= 1 << l;
            } else if f >= FUZZY_LO {
                word = u32::MAX;
                break;
            }
        }
        if word != self.word {
            self.word = word;
            if word != u32::MAX {
                // A valid deterministic code (L12160): (re-)decode; an invalid one keeps the
                // last ID while the beacon stays detected.
                self.id = ch.book.decode(word).map(|x| x as u16);
            }
        }
        self.id()
    }
}

/// Standard normal CDF Φ(x) (Abramowitz–Stegun 7.1.26 for erf; |error| < 1.5e-7).
pub fn normal_cdf(x: f64) -> f64 {
    let z = x.abs() / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * z);
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let erf = 1.0 - poly * (-z * z).exp();
    if x >= 0.0 {
        0.5 * (1.0 + erf)
    } else {
        0.5 * (1.0 - erf)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Purpose, stream};

    #[test]
    fn code_book_has_32_codes_distinct_under_every_rotation() {
        let b = CodeBook::default_book();
        assert_eq!(b.seqs.len(), 32);
        for (i, &a) in b.seqs.iter().enumerate() {
            assert_eq!(a.count_ones(), 12, "Manchester: 12 pulses");
            for &c in &b.seqs[i + 1..] {
                assert!(rot_distance(a, c) >= b.d_min);
            }
        }
        // The thesis's d ≥ 5 reading admits far fewer codes (module comment).
        assert!(CodeBook::generate(5, 64).seqs.len() < 32);
        // The books the key `sensor.ir.ids.d_min` selects: 32 codes up to d_min = 4, 18 at 5.
        for d in 1..=4 {
            assert_eq!(CodeBook::book(d).seqs.len(), 32, "d_min {d}");
        }
        assert_eq!(CodeBook::book(5).seqs.len(), 18);
        assert!(std::ptr::eq(CodeBook::book(4), b));
        // Every code decodes from any rotation and with any single bit flipped.
        for (id, &s) in b.seqs.iter().enumerate() {
            for k in 0..SEQ_BITS {
                let r = rotate(s, k);
                assert_eq!(b.decode(r), Some(id));
                assert_eq!(b.decode(r ^ (1 << ((k * 5) % SEQ_BITS))), Some(id));
            }
        }
        assert!((normal_cdf(1.0) - 0.841_344_7).abs() < 1e-6);
        // The sensor skips Φ below −7.5σ as "no miss" (p ≤ 1e-12 to the decoder): Φ is below
        // that bound there and decreasing.
        let mut x = -7.5;
        while x > -40.0 {
            assert!(
                normal_cdf(x) < 1e-13 && normal_cdf(x) >= normal_cdf(x - 0.01),
                "{x}"
            );
            x -= 0.01;
        }
    }

    fn run(p_miss: f64, p_false: f64, reports: usize, seed: u64) -> Vec<Option<usize>> {
        let book = CodeBook::default_book();
        let mut rng = stream(seed, 0, Purpose::RelativeSensor);
        let ch = IdChannel {
            book,
            p_false,
            w: 0.5,
            lost_after_s: 0.25,
        };
        let mut d = IdDecoder::new(7);
        let seq = book.seqs[13];
        (0..reports)
            .map(|k| {
                let tx = Emission {
                    seq,
                    start: (20 * k as u32) % SEQ_BITS,
                    n_bits: 20,
                };
                d.report(&ch, tx, p_miss, true, k as f64 * 0.012, &mut rng)
            })
            .collect()
    }

    #[test]
    fn id_is_known_after_two_reports_on_a_clean_channel() {
        let ids = run(0.0, 0.0, 10, 1);
        // 24 bits need 24 TDMA periods: the first 20-period report cannot decide them all.
        assert_eq!(ids[0], None);
        assert!(ids[1..].iter().all(|&x| x == Some(13)), "{ids:?}");
    }

    #[test]
    fn light_noise_is_absorbed_heavy_noise_gives_none_or_wrong() {
        // 3 % lost pulses (a far beacon): the fuzzy bits keep the right ID most of the time.
        let ids = run(0.03, 0.0, 400, 2);
        let right = ids.iter().filter(|&&x| x == Some(13)).count();
        let wrong = ids
            .iter()
            .filter(|x| matches!(x, Some(v) if *v != 13))
            .count();
        assert!(right > 360 && wrong == 0, "right {right} wrong {wrong}");
        // Heavy interference (30 % false pulses, 30 % missed): the ID is mostly unknown, and
        // whatever is decoded is not reliable.
        let ids = run(0.3, 0.3, 400, 3);
        let right = ids.iter().filter(|&&x| x == Some(13)).count();
        let none_or_wrong = 400 - right;
        assert!(
            none_or_wrong > 200,
            "right {right} of 400 under heavy noise"
        );
    }
}
