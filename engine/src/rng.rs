//! Random streams. Determinism contract (docs/CONTRACT.md "Determinism", docs/ARCHITECTURE.md §2): every random
//! number of a run comes from a `ChaCha8Rng` derived from the run's **seed** and a
//! (vehicle, purpose) pair, or from the world stream. Streams never depend on thread, shard or
//! grid position, so two runs that differ only in a swept parameter see the same noise (paired
//! comparisons), and adding a new purpose never shifts the numbers of an existing one.

use rand::SeedableRng;
pub use rand_chacha::ChaCha8Rng;

/// What a stream is used for. The discriminant is part of the stream id: never reorder or reuse
/// a value, only append.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum Purpose {
    /// Per-propeller thrust noise (MODEL §1).
    ThrustNoise = 1,
    /// Self sensors: height, optic flow, IMU, gyro (MODEL §3).
    SelfSensors = 2,
    /// Relative sensor measurement noise (ideal / IR / camera).
    RelativeSensor = 3,
    /// ψ_b bias sign / magnitude draw (MODEL §1).
    Bias = 4,
    /// Auto-pilot AHRS errors.
    Ahrs = 5,
    /// Start positions, goals, clutter, link loss: the world stream (vehicle index ignored).
    World = 6,
    /// Steering (external system measurement noise, command link loss).
    Steering = 7,
    /// Clutter placement of the course (world-level; vehicle index ignored).
    Clutter = 8,
    /// IR noise of one (observer, marker) pair at one capture (`sensors::ir`,
    /// [`seek_pair_report`]).
    IrPair = 9,
    /// A marker's super-slot decisions of the IR channel's adaptive TDMA (`sensors::ir::mac`).
    IrSlot = 10,
    /// A marker's beacon-code decisions of the IR channel (`sensors::ir::mac`).
    IrCode = 11,
}

/// Vehicle index used for streams that belong to the world rather than to a UAV.
pub const WORLD: u32 = u32::MAX;

/// The stream for `(seed, vehicle, purpose)`. The 256-bit ChaCha key is the seed, and the
/// 64-bit stream id is `vehicle << 32 | purpose`, so streams are independent by construction.
pub fn stream(seed: u64, vehicle: u32, purpose: Purpose) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    // A fixed tag in the rest of the key keeps our streams apart from `seed_from_u64` users.
    key[8..16].copy_from_slice(b"formatn1");
    let mut rng = ChaCha8Rng::from_seed(key);
    rng.set_stream(((vehicle as u64) << 32) | purpose as u64);
    rng
}

/// Words of a [`seek_pair_report`] window reserved for one capture: 2²⁰ (4 MiB), far more than
/// a pair's report draws (one normal per received RSS, a few uniforms per beacon ID), so
/// consecutive captures never overlap. ChaCha's 2⁶⁸-word period leaves 2⁴⁸ captures (10⁵ years
/// at 83 Hz).
const CAPTURE_WORDS_LOG2: u32 = 20;

/// Moves `rng`, a stream keyed by the run's seed (`stream(seed, _, Purpose::IrPair)`), to the
/// start of the window of observer `i`'s view of marker `j` at capture `capture`. ChaCha's
/// output depends only on the key, the stream id and the position, so the numbers drawn from
/// there are a pure function of (seed, i, j, capture): they do not depend on which other
/// markers are in view, used, or evicted from a slot, nor on what the stream drew before.
/// `i, j < 2¹⁶`.
pub fn seek_pair_report(rng: &mut ChaCha8Rng, i: usize, j: usize, capture: u64) {
    debug_assert!(i < 1 << 16 && j < 1 << 16);
    let vehicle = ((i as u64) << 16) | j as u64;
    // Position first: a window starts on a block boundary, so this only marks the buffer
    // spent, and `set_stream` on a spent buffer only sets the nonce (on a partly used one it
    // would regenerate the block at the old position, to be thrown away).
    rng.set_word_pos(u128::from(capture) << CAPTURE_WORDS_LOG2);
    rng.set_stream((vehicle << 32) | Purpose::IrPair as u64);
}

/// The world stream of a run.
pub fn world_stream(seed: u64) -> ChaCha8Rng {
    stream(seed, WORLD, Purpose::World)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn a_pair_report_window_does_not_depend_on_the_stream_history() {
        let keyed = stream(3, 0, Purpose::IrPair);
        let window = |i, j, r| {
            let mut rng = keyed.clone();
            seek_pair_report(&mut rng, i, j, r);
            rng
        };
        let fresh: Vec<u64> = {
            let mut r = window(2, 5, 77);
            (0..40).map(|_| r.next_u64()).collect()
        };
        // The same window reached from a stream that has drawn elsewhere (another pair, a
        // partly used buffer) gives the same numbers; a neighbouring window does not.
        let mut used = window(1, 4, 9);
        for _ in 0..13 {
            used.next_u64();
        }
        seek_pair_report(&mut used, 2, 5, 77);
        let again: Vec<u64> = (0..40).map(|_| used.next_u64()).collect();
        assert_eq!(fresh, again);
        let mut next = window(2, 5, 78);
        assert_ne!(fresh[0], next.next_u64());
        let mut other = window(5, 2, 77);
        assert_ne!(fresh[0], other.next_u64());
    }

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<u64> = (0..4)
            .map({
                let mut r = stream(7, 0, Purpose::ThrustNoise);
                move |_| r.next_u64()
            })
            .collect();
        let b: Vec<u64> = (0..4)
            .map({
                let mut r = stream(7, 0, Purpose::ThrustNoise);
                move |_| r.next_u64()
            })
            .collect();
        let c: Vec<u64> = (0..4)
            .map({
                let mut r = stream(7, 1, Purpose::ThrustNoise);
                move |_| r.next_u64()
            })
            .collect();
        let d: Vec<u64> = (0..4)
            .map({
                let mut r = stream(8, 0, Purpose::ThrustNoise);
                move |_| r.next_u64()
            })
            .collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }
}
