//! The IR channel, thesis §5.1.2.1 (Fig 5.10, L5130–5200), §5.1.2.5 Eq 5.19 (L6581) and
//! Appendix C (TDMA super-slots): beacons emit in TDMA slots of length T, each followed by a
//! downtime slot, one marker's beacons in consecutive slot pairs; a report is relayed every
//! N_c TDMA periods of N_s slots, so `f = 1 / (N_s N_c T)` ≈ 83 Hz.
//!
//! A faithful-but-cheap model (MODEL §6): the report rate, the super-slots (a TDMA period of
//! N_s slots holds N_s / 2 beacons, i.e. ⌊N_s / (2 N_b)⌋ markers including the observer's own, so
//! six neighbours with the thesis's values — "six different UAVs can be simultaneously
//! detected", §7.1.2.2, L9607), and a report latency. Slot synchronisation (Appendix C's
//! consensus) is assumed converged; which marker holds which super-slot is the markers'
//! distributed choice (`mac.rs`), and markers sharing one at a receiver collide there.

use crate::auto::OrAuto;
use serde::{Deserialize, Serialize};

/// The thesis's slots per TDMA period N_s (§5.1.2.5, L6589): 7 super-slots of 4 beacons.
pub const THESIS_SLOTS: u32 = 60;

/// TDMA and report parameters (`sensor.ir.channel`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ChannelConfig {
    /// Slots per TDMA period N_s. \[thesis\] 60 (§5.1.2.5, L6589). `"auto"`: sized at load for
    /// the markers one receiver hears at the desired shape (`sim::resolve_auto`): the thesis's
    /// 60 while its 7 super-slots suffice, else 2 × beacons × the markers heard, at most 64
    /// super-slots (the report rate falls as 1 / N_s, Eq 5.19). Domain: an integer of at least
    /// 4 × beacons (the own marker and one neighbour's) and at most 64 super-slots, or `"auto"`.
    pub slots: OrAuto<u32>,
    /// TDMA periods per report N_c. \[thesis\] 20.
    pub periods_per_report: u32,
    /// Slot length T \[µs\]. \[thesis\] 10 µs.
    pub slot_us: f64,
    /// Capture-to-delivery latency of a report \[s\]. \[chosen\] 0.02 s: the RSS of a report are
    /// gathered over one report period (12 ms, so they are on average 6 ms old when it closes),
    /// then the board relays them and the driver runs the EKF (≈ 8 ms serial + processing).
    /// The thesis measured "< 50 ms" without resolving it (§7.1.2.2, L9473–9475).
    pub latency_s: f64,
    /// The markers' adaptive TDMA (`mac.rs`, beyond the thesis): markers move out of a
    /// super-slot (and a code set) reported in collision. `false` = the thesis's a-priori TDMA,
    /// marker j in super-slot j mod the super-slots for good (§5.1.2.1, L5290–5298). Both are
    /// the same, draw for draw, while no two markers a receiver hears share a super-slot: at
    /// the thesis's ≤ 7 markers. \[chosen\] true.
    pub adaptive: bool,
}

impl Default for ChannelConfig {
    fn default() -> Self {
        Self {
            slots: OrAuto::Fixed(THESIS_SLOTS),
            periods_per_report: 20,
            slot_us: 10.0,
            latency_s: 0.02,
            adaptive: true,
        }
    }
}

impl ChannelConfig {
    /// N_s: the number of slots (the thesis's while `"auto"` is not yet resolved).
    pub fn slots_n(&self) -> u32 {
        self.slots.or(THESIS_SLOTS)
    }

    /// Report period `N_s N_c T` \[s\] (Eq 5.19).
    pub fn report_period_s(&self) -> f64 {
        self.slots_n() as f64 * self.periods_per_report as f64 * self.slot_us * 1e-6
    }

    /// Report rate \[Hz\] (Eq 5.19): 83.3 Hz for the thesis's values.
    pub fn report_rate_hz(&self) -> f64 {
        1.0 / self.report_period_s()
    }

    /// TDMA period `N_s T` \[s\]: one bit of every beacon's pulse sequence per period (App. B).
    pub fn tdma_period_s(&self) -> f64 {
        self.slots_n() as f64 * self.slot_us * 1e-6
    }

    /// Report period on the physics grid \[steps\] (rounded, at least 1).
    pub fn period_steps(&self, physics_hz: u32) -> u64 {
        ((physics_hz as f64 * self.report_period_s()).round() as u64).max(1)
    }

    /// Super-slots per TDMA period, ⌊N_s / (2 N_b)⌋ (one per marker, the observer's own
    /// included; 7 with the thesis's values).
    pub fn super_slots(&self, beacons_per_marker: usize) -> u32 {
        self.slots_n() / (2 * beacons_per_marker.max(1) as u32)
    }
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
        assert_eq!(c.super_slots(4), 7);
        assert!(c.latency_s < 0.05);
    }
}
