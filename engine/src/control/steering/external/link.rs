//! The command link between the external system (or teleoperator) and the formation (MODEL §8:
//! perfect in the thesis's simulation, thesis §7.2.3, L10299 for what a failing link does; loss
//! and latency are an extension).

use crate::issue::{Checks, ConfigIssue};
use rand::{Rng, RngExt};

/// Command link model (MODEL §8: perfect in the thesis's simulation; loss and latency as an
/// extension). The receiver holds the last command for `hold_s`, then stops (the thesis's
/// "worst case scenario is the formation stopping in place", §7.2.3, L10299).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Link {
    /// Probability that a packet is lost (Bernoulli per packet). Domain: [0, 1].
    pub loss: f64,
    /// Fixed latency \[s\] (at most [`LINK_CAPACITY`] packets in flight: a longer delay drops
    /// the oldest). Domain: [0, 60].
    pub delay_s: f64,
    /// How long a receiver keeps executing the last command without a new one \[s\]
    /// [chosen: 0.5 s = 20 packets at 40 Hz, far beyond a few isolated losses]. Domain: [0, 3600].
    pub hold_s: f64,
}

impl Link {
    /// Semantic checks of the section, keys relative to it (`steering.link`).
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut c = Checks::new();
        c.within("loss", self.loss, 0.0, 1.0, "a probability");
        c.within("delay_s", self.delay_s, 0.0, 60.0, "a latency in s");
        c.within("hold_s", self.hold_s, 0.0, 3600.0, "a time in s");
        c.finish()
    }
}

impl Default for Link {
    fn default() -> Self {
        Self {
            loss: 0.0,
            delay_s: 0.0,
            hold_s: 0.5,
        }
    }
}

/// Packets in flight a [`CommandLink`] can hold (6.4 s of delay at 40 Hz); older ones are
/// dropped when it is full.
pub const LINK_CAPACITY: usize = 256;

/// A lossy, delayed command channel with a fixed ring buffer, and the receiver's hold logic.
#[derive(Clone, Debug)]
pub struct CommandLink<T: Copy> {
    p: Link,
    buf: [Option<(f64, T)>; LINK_CAPACITY],
    head: usize,
    len: usize,
    last: Option<(f64, T)>,
}

impl<T: Copy> CommandLink<T> {
    /// An empty link.
    pub fn new(p: &Link) -> Self {
        Self {
            p: p.clone(),
            buf: [None; LINK_CAPACITY],
            head: 0,
            len: 0,
            last: None,
        }
    }

    /// Sends `cmd` at `t_s`; lost with probability `loss` (one uniform drawn from `rng` only
    /// when 0 < loss < 1, so a perfect link consumes no randomness). Returns whether it was
    /// queued.
    pub fn send<R: Rng + ?Sized>(&mut self, t_s: f64, cmd: T, rng: &mut R) -> bool {
        let lost = if self.p.loss <= 0.0 {
            false
        } else if self.p.loss >= 1.0 {
            true
        } else {
            rng.random::<f64>() < self.p.loss
        };
        if lost {
            return false;
        }
        if self.len == LINK_CAPACITY {
            // Full: drop the oldest packet in flight.
            self.head = (self.head + 1) % LINK_CAPACITY;
            self.len -= 1;
        }
        let tail = (self.head + self.len) % LINK_CAPACITY;
        self.buf[tail] = Some((t_s + self.p.delay_s.max(0.0), cmd));
        self.len += 1;
        true
    }

    /// Delivers every packet due by `t_s` and returns the command the receiver executes: the
    /// newest delivered one while younger than `hold_s` (by its delivery time), else `None`
    /// (the caller then stops the formation).
    pub fn receive(&mut self, t_s: f64) -> Option<T> {
        while self.len > 0 {
            let Some((due, cmd)) = self.buf[self.head] else {
                break;
            };
            if due > t_s + 1e-9 {
                break;
            }
            self.buf[self.head] = None;
            self.head = (self.head + 1) % LINK_CAPACITY;
            self.len -= 1;
            self.last = Some((due, cmd));
        }
        match self.last {
            Some((due, cmd)) if t_s - due <= self.p.hold_s + 1e-9 => Some(cmd),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::ChaCha8Rng;
    use rand::SeedableRng;

    #[test]
    fn link_delays_in_order_and_holds_then_stops() {
        let link = Link {
            loss: 0.0,
            delay_s: 0.1,
            hold_s: 0.2,
        };
        let mut l = CommandLink::new(&link);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for k in 0..4 {
            l.send(k as f64 * 0.025, k, &mut rng);
        }
        assert_eq!(l.receive(0.05), None);
        assert_eq!(l.receive(0.1), Some(0));
        assert_eq!(l.receive(0.16), Some(2));
        assert_eq!(l.receive(0.3), Some(3));
        assert_eq!(l.receive(0.4), None, "held 0.2 s, then stop");
        // Capacity: never more than LINK_CAPACITY in flight, oldest dropped.
        let mut l = CommandLink::new(&Link {
            delay_s: 1e6,
            ..Default::default()
        });
        for k in 0..(LINK_CAPACITY + 10) {
            l.send(0.0, k, &mut rng);
        }
        assert_eq!(l.receive(1e6), Some(LINK_CAPACITY + 9));
        // Loss rate.
        let mut l = CommandLink::new(&Link {
            loss: 0.3,
            ..Default::default()
        });
        let sent = (0..10000)
            .filter(|&k| l.send(k as f64, k, &mut rng))
            .count();
        assert!((sent as f64 / 10000.0 - 0.7).abs() < 0.02, "{sent}");
    }
}
