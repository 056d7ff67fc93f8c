//! The receiver energy lanes: Eq 5.11's absorbed energy `E = C_b f(cos θ) / d²` (thesis
//! §5.1.2.2, L5500–5560; MODEL §6) of one beacon at up to four receivers of a station at once,
//! in the layout the RSS generation of `IrSensor::measure` reads. Eq 5.12's `g` is applied
//! afterwards, per receiver, only to the lanes whose energy can clear the detection threshold.

use crate::math::fmax;
use crate::sensors::ir::geometry::IrGeometry;
use nalgebra::Vector3;

/// Lanes of one [`RxLanes`] block.
pub(crate) const LANES: usize = 4;

/// What the RSS generation reads of up to [`LANES`] live true receivers of one station, laid
/// out by component (the full [`Receiver`](crate::sensors::ir::geometry::Receiver) carries its whole gain curve, ~350 bytes,
/// only needed for the receivers that clear the energy cut). The Eq 5.11 energy of a beacon at
/// all lanes is one straight-line block of arithmetic with no branch, which the compiler turns
/// into packed divisions and square roots: the division and the two roots per receiver were
/// the longest dependency chain of a report. Unused lanes have a zero heading (energy 0, never
/// a sample).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct RxLanes {
    px: [f64; LANES],
    py: [f64; LANES],
    pz: [f64; LANES],
    hx: [f64; LANES],
    hy: [f64; LANES],
    hz: [f64; LANES],
    alpha: [f64; LANES],
    beta: [f64; LANES],
    /// The energy below which a lane's RSS cannot clear the threshold even with +6σ of noise
    /// (`IrSensor::lanes`).
    pub(crate) e_skip: [f64; LANES],
    /// True receiver index of each lane.
    pub(crate) rx: [u8; LANES],
}

impl RxLanes {
    /// The blocks of station `s`'s live receivers of `truth`, for thresholds at `thr` (RSS).
    pub(crate) fn of_station(truth: &IrGeometry, s: usize, thr: f64) -> Vec<Self> {
        let live: Vec<usize> = (0..truth.receivers.len())
            .filter(|&n| truth.receivers[n].station == s && truth.receivers[n].alive)
            .collect();
        live.chunks(LANES)
            .map(|chunk| {
                let mut l = Self {
                    e_skip: [f64::INFINITY; LANES],
                    ..Self::default()
                };
                for (k, &n) in chunk.iter().enumerate() {
                    let r = &truth.receivers[n];
                    (l.px[k], l.py[k], l.pz[k]) = (r.pos_b.x, r.pos_b.y, r.pos_b.z);
                    (l.hx[k], l.hy[k], l.hz[k]) = (r.heading_b.x, r.heading_b.y, r.heading_b.z);
                    (l.alpha[k], l.beta[k]) = (r.model.f.alpha, r.model.f.beta);
                    l.e_skip[k] = r.model.g.inverse(thr / r.rss_factor);
                    l.rx[k] = n as u8;
                }
                l
            })
            .collect()
    }

    /// Eq 5.11's energy `C f(cos θ) / d²` of a beacon of gain `gain` at `pb` (B_i) on every
    /// lane, and `h·d` (> 0 when the receiver faces the beacon). `f(c) = max(α c + β √c, 0)`,
    /// zero from behind, as [`Absorption::f`](super::Absorption::f). `None` when no lane faces the beacon (about
    /// a third of the blocks: two sections of the eight), before any division or root.
    #[inline(always)]
    pub(crate) fn energy(
        &self,
        pb: &Vector3<f64>,
        gain: f64,
    ) -> Option<([f64; LANES], [f64; LANES])> {
        let (mut dx, mut dy, mut dz, mut hd) =
            ([0.0; LANES], [0.0; LANES], [0.0; LANES], [0.0; LANES]);
        for k in 0..LANES {
            (dx[k], dy[k], dz[k]) = (pb.x - self.px[k], pb.y - self.py[k], pb.z - self.pz[k]);
            hd[k] = self.hx[k] * dx[k] + self.hy[k] * dy[k] + self.hz[k] * dz[k];
        }
        // "No lane faces the beacon" as one packed comparison, not a max-reduction.
        if !hd.iter().fold(false, |any, &c| any | (c > 0.0)) {
            return None;
        }
        let mut e = [0.0; LANES];
        for k in 0..LANES {
            let inv_d2 = 1.0 / (dx[k] * dx[k] + dy[k] * dy[k] + dz[k] * dz[k]);
            let cn = fmax(hd[k], 0.0) * inv_d2.sqrt();
            let f = fmax(self.alpha[k] * cn + self.beta[k] * cn.sqrt(), 0.0);
            e[k] = gain * f * inv_d2;
        }
        Some((e, hd))
    }
}
