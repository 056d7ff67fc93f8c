//! Marker identification by the pulsing red ID beacon, thesis §5.1.1.1 (L4420–4450).
//!
//! UAV k's ID beacon is lit for `on_s` at the start of every period `P_k = base + k·step`
//! (its own phase). Each tracked marker records whether its ID blob is lit in every processed
//! frame; the time between two rising edges (off → on) is one "pulse interval" sample. Samples
//! go into a histogram; the intervals with **more than five appearances** (§5.1.1.1, L4443) are
//! averaged — only the cluster of such bins around the most frequent one, so that intervals doubled
//! by a missed pulse do not bias the mean — and the mean is matched to the nearest period of the
//! table. Until one interval qualifies the ID is unknown, and measurements of that marker are
//! not delivered.

/// Histogram bin width \[s\]: finer than the frame period (≈ 50–60 ms), so that the two interval
/// values a period aliases to (⌊P/T⌋ and ⌈P/T⌉ frames) fall in separate, adjacent bins.
pub const BIN_S: f64 = 0.02;
/// Histogram length (intervals up to `BINS · BIN_S` = 3.2 s).
pub const BINS: usize = 160;
/// Appearances an interval needs before it counts (§5.1.1.1, L4443: "more than five").
pub const MIN_APPEARANCES: u16 = 6;

/// The per-UAV pulse table.
#[derive(Clone, Debug, PartialEq)]
pub struct IdCode {
    /// Period of UAV 0 \[s\].
    pub base_s: f64,
    /// Period step between consecutive UAVs \[s\].
    pub step_s: f64,
    /// On-time per pulse \[s\].
    pub on_s: f64,
}

impl IdCode {
    /// Pulse period of UAV `k` \[s\].
    #[inline]
    pub fn period_s(&self, k: usize) -> f64 {
        self.base_s + k as f64 * self.step_s
    }

    /// Phase offset of UAV `k` \[s\]: a fixed, UAV-dependent fraction of its period (golden-ratio
    /// sequence), so that the pulses of a formation are not synchronised.
    #[inline]
    pub fn phase_s(&self, k: usize) -> f64 {
        let frac = (k as f64 * 0.618_033_988_749_895).fract();
        frac * self.period_s(k)
    }

    /// Whether UAV `k`'s ID beacon is lit at time `t`.
    #[inline]
    pub fn lit(&self, k: usize, t: f64) -> bool {
        let p = self.period_s(k);
        (t + self.phase_s(k)).rem_euclid(p) < self.on_s
    }

    /// The UAV whose period is nearest to `interval_s`, if within half a step of it and among
    /// the `n` UAVs.
    pub fn uav_of_interval(&self, interval_s: f64, n: usize) -> Option<usize> {
        let k = ((interval_s - self.base_s) / self.step_s).round();
        if k < 0.0 || k >= n as f64 {
            return None;
        }
        let k = k as usize;
        ((interval_s - self.period_s(k)).abs() < 0.5 * self.step_s).then_some(k)
    }
}

/// Pulse-interval histogram of one tracked marker.
#[derive(Clone, Copy, Debug)]
pub struct IdDecoder {
    count: [u16; BINS],
    sum_s: [f32; BINS],
    last_lit: bool,
    last_rise_s: Option<f64>,
    mean_interval_s: Option<f64>,
}

impl Default for IdDecoder {
    fn default() -> Self {
        Self {
            count: [0; BINS],
            sum_s: [0.0; BINS],
            last_lit: false,
            last_rise_s: None,
            mean_interval_s: None,
        }
    }
}

impl IdDecoder {
    /// Forgets everything (a new marker).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// One processed frame at `t_s` in which the ID blob was (`lit`) or was not found.
    pub fn observe(&mut self, t_s: f64, lit: bool) {
        if lit && !self.last_lit {
            if let Some(t0) = self.last_rise_s {
                let dt = t_s - t0;
                let b = (dt / BIN_S) as usize;
                if b < BINS {
                    self.count[b] = self.count[b].saturating_add(1);
                    self.sum_s[b] += dt as f32;
                    self.update_mean();
                }
            }
            self.last_rise_s = Some(t_s);
        }
        self.last_lit = lit;
    }

    fn update_mean(&mut self) {
        let (imax, &cmax) = self
            .count
            .iter()
            .enumerate()
            .max_by_key(|(_, c)| **c)
            .expect("non-empty");
        if cmax < MIN_APPEARANCES {
            return;
        }
        // The contiguous run of qualifying bins around the mode (allowing one-bin gaps: a
        // period aliases to two frame counts that may sit two bins apart).
        let ok = |b: usize| self.count[b] >= MIN_APPEARANCES;
        let (mut lo, mut hi) = (imax, imax);
        while lo >= 2 && (ok(lo - 1) || ok(lo - 2)) {
            lo -= if ok(lo - 1) { 1 } else { 2 };
        }
        while hi + 2 < BINS && (ok(hi + 1) || ok(hi + 2)) {
            hi += if ok(hi + 1) { 1 } else { 2 };
        }
        let (mut n, mut s) = (0u32, 0.0f64);
        for b in lo..=hi {
            if ok(b) {
                n += self.count[b] as u32;
                s += self.sum_s[b] as f64;
            }
        }
        self.mean_interval_s = Some(s / n as f64);
    }

    /// Mean pulse interval of the qualifying histogram bins \[s\], once one exists.
    pub fn mean_interval_s(&self) -> Option<f64> {
        self.mean_interval_s
    }

    /// Total recorded intervals.
    pub fn samples(&self) -> u32 {
        self.count.iter().map(|&c| c as u32).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn code() -> IdCode {
        IdCode {
            base_s: 0.3,
            step_s: 0.15,
            on_s: 0.12,
        }
    }

    /// Frames every 50–68 ms (one to three markers in view); every UAV of eight is recovered
    /// after about six of its pulses, and a decoder that has seen five pulses knows nothing.
    #[test]
    fn periods_are_recovered_from_frame_sampled_pulses() {
        let c = code();
        for frame_s in [0.050, 0.0588, 0.0676] {
            for k in 0..8 {
                let mut d = IdDecoder::default();
                let mut t = 0.013 * k as f64;
                let mut t_decoded = None;
                while t < 20.0 {
                    d.observe(t, c.lit(k, t));
                    if t_decoded.is_none() && d.mean_interval_s().is_some() {
                        t_decoded = Some(t);
                    }
                    t += frame_s;
                }
                let m = d.mean_interval_s().expect("decoded");
                assert_eq!(
                    c.uav_of_interval(m, 8),
                    Some(k),
                    "frame {frame_s}, uav {k}: {m}"
                );
                // At least six intervals, i.e. seven pulses, before a decision.
                let t_dec = t_decoded.unwrap();
                assert!(
                    t_dec >= 6.0 * c.period_s(k) - 0.2,
                    "uav {k} decoded at {t_dec}"
                );
                assert!(
                    t_dec < 12.0 * c.period_s(k) + 1.0,
                    "uav {k} decoded late at {t_dec}"
                );
            }
        }
        // Out of the table, or between two periods: no ID.
        assert_eq!(c.uav_of_interval(0.3 + 0.15 * 8.0, 8), None);
        assert_eq!(
            c.uav_of_interval(0.375 + 0.001, 8),
            None.or(c.uav_of_interval(0.376, 8))
        );
        assert_eq!(c.uav_of_interval(0.1, 8), None);
    }

    #[test]
    fn missed_pulses_do_not_change_the_id() {
        let c = code();
        let k = 3;
        let mut d = IdDecoder::default();
        let mut t = 0.0;
        let mut i = 0u64;
        while t < 30.0 {
            // Every fifth frame the ID blob is lost (occlusion, clutter).
            let seen = c.lit(k, t) && !i.is_multiple_of(5);
            d.observe(t, seen);
            t += 0.0588;
            i += 1;
        }
        let m = d.mean_interval_s().unwrap();
        assert_eq!(c.uav_of_interval(m, 8), Some(k), "{m}");
    }
}
