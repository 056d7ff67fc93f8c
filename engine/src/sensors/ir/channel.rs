//! The IR channel, thesis §5.1.2.1 (Fig 5.10, L5130–5200), §5.1.2.5 Eq 5.19 (L6581) and
//! Appendix C (TDMA super-slots): beacons emit in TDMA slots of length T, each followed by a
//! downtime slot, one marker's beacons in consecutive slot pairs; a report is relayed every
//! N_c TDMA periods of N_s slots, so `f = 1 / (N_s N_c T)` ≈ 83 Hz.
//!
//! A faithful-but-cheap model (MODEL §6): the report rate, the slot capacity (a TDMA period of
//! N_s slots holds N_s / 2 beacons, i.e. ⌊N_s / (2 N_b)⌋ markers including the observer's own, so
//! six neighbours with the thesis's values — "six different UAVs can be simultaneously
//! detected", §7.1.2.2, L9607), and a report latency. Slot synchronisation (Appendix C's consensus)
//! is assumed converged: markers within the capacity never collide.

use serde::{Deserialize, Serialize};

/// TDMA and report parameters (`sensor.ir.channel`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ChannelConfig {
    /// Slots per TDMA period N_s. \[thesis\] 60 (§5.1.2.5, L6589).
    pub slots: u32,
    /// TDMA periods per report N_c. \[thesis\] 20.
    pub periods_per_report: u32,
    /// Slot length T \[µs\]. \[thesis\] 10 µs.
    pub slot_us: f64,
    /// Capture-to-delivery latency of a report \[s\]. \[chosen\] 0.02 s: the RSS of a report are
    /// gathered over one report period (12 ms, so they are on average 6 ms old when it closes),
    /// then the board relays them and the driver runs the EKF (≈ 8 ms serial + processing).
    /// The thesis measured "< 50 ms" without resolving it (§7.1.2.2, L9473–9475).
    pub latency_s: f64,
    /// Maximum number of neighbour markers in one TDMA period; `None` = derived from the slots,
    /// ⌊N_s / (2 N_b)⌋ − 1 (the observer's own marker takes one super-slot).
    pub capacity: Option<usize>,
}

impl Default for ChannelConfig {
    fn default() -> Self {
        Self {
            slots: 60,
            periods_per_report: 20,
            slot_us: 10.0,
            latency_s: 0.02,
            capacity: None,
        }
    }
}

impl ChannelConfig {
    /// Report period `N_s N_c T` \[s\] (Eq 5.19).
    pub fn report_period_s(&self) -> f64 {
        self.slots as f64 * self.periods_per_report as f64 * self.slot_us * 1e-6
    }

    /// Report rate \[Hz\] (Eq 5.19): 83.3 Hz for the thesis's values.
    pub fn report_rate_hz(&self) -> f64 {
        1.0 / self.report_period_s()
    }

    /// TDMA period `N_s T` \[s\]: one bit of every beacon's pulse sequence per period (App. B).
    pub fn tdma_period_s(&self) -> f64 {
        self.slots as f64 * self.slot_us * 1e-6
    }

    /// Report period on the physics grid \[steps\] (rounded, at least 1).
    pub fn period_steps(&self, physics_hz: u32) -> u64 {
        ((physics_hz as f64 * self.report_period_s()).round() as u64).max(1)
    }

    /// Neighbour markers one observer can hold in the channel.
    pub fn capacity(&self, beacons_per_marker: usize) -> usize {
        self.capacity.unwrap_or_else(|| {
            (self.slots as usize / (2 * beacons_per_marker.max(1))).saturating_sub(1)
        })
    }
}

/// Capacity rule: of the markers in physical range of observer `i`, the `capacity` with the
/// lowest IDs hold super-slots and are seen; the others are not. Deterministic and
/// order-independent; with the consensus of Appendix C, the super-slots go to whichever markers
/// joined the channel first, which lowest-ID-first stands in for. Returns whether `j` is seen,
/// given a predicate telling which markers are in range.
pub fn within_capacity(
    j: usize,
    capacity: usize,
    candidates_in_range: impl Iterator<Item = usize>,
) -> bool {
    let mut lower = 0;
    for k in candidates_in_range {
        if k < j {
            lower += 1;
            if lower >= capacity {
                return false;
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn report_rate_and_capacity_follow_the_thesis() {
        let c = ChannelConfig::default();
        assert!((c.report_rate_hz() - 83.333).abs() < 0.01);
        assert_eq!(c.period_steps(1000), 12);
        assert_eq!(c.period_steps(400), 5);
        // 60 slots = 30 beacons = 7 markers, one of them the observer's own.
        assert_eq!(c.capacity(4), 6);
        assert!(c.latency_s < 0.05);
    }

    #[test]
    fn markers_beyond_capacity_are_not_seen_lowest_ids_win() {
        let in_range = [1usize, 2, 4, 5, 7, 8, 9, 11];
        let seen: Vec<usize> = in_range
            .iter()
            .copied()
            .filter(|&j| within_capacity(j, 6, in_range.iter().copied().filter(|&k| k != j)))
            .collect();
        assert_eq!(seen, vec![1, 2, 4, 5, 7, 8]);
    }
}
