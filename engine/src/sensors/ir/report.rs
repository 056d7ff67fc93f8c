//! The stages of one IR report of one observer (`IrSensor::measure`, MODEL §6), in their
//! order: the markers in range (whether each is heard is the channel's, `mac`), then per
//! neighbour the RSS of its beacons at the observer's receivers (Eqs 5.11–5.12, thesis
//! §5.1.2.2), its neighbour slot, its beacon IDs (Appendix B) and its pose extraction (the
//! Fig 5.15 start-up or the §5.1.2.2 selection (L5805–5850) and the Eq 5.15 updates).

use super::ids::{self, Emission, IdDecoder, normal_cdf};
use super::pose_ekf::PoseEkf;
use super::quarter_turns::start_from_quarter_turns;
use super::rss::RssSample;
use super::rss::lanes::LANES;
use super::{IrSensor, ROTOR_SPINNING_RADS, select_and_update};
use crate::dynamics::QuadState;
use crate::math::fmax;
use crate::rng::ChaCha8Rng;
use crate::sensors::RelMeasurement;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use rand::RngExt;
use rand_distr::{Distribution, StandardNormal};

/// The observer's quantities of one report, shared by all its neighbours.
pub(super) struct Report {
    /// Capture time [s].
    pub(super) t_s: f64,
    /// Emitter bit position of this report in every beacon's 24-bit sequence (global time).
    pub(super) tx_pos: u32,
    /// Bits of each beacon's sequence one report spans (TDMA periods per report).
    pub(super) n_bits: u32,
    /// The observer's roll and pitch: B_i → L_i.
    pub(super) q_lb: UnitQuaternion<f64>,
    /// Whether the observer's rotors spin (propeller interference).
    pub(super) rotor_on: bool,
}

/// One (observer i, neighbour j) pair of a report, as the RSS generation sees it.
pub(super) struct Pair<'a> {
    /// Every UAV's true state.
    pub(super) states: &'a [QuadState],
    /// The observer.
    pub(super) i: usize,
    /// The neighbour.
    pub(super) j: usize,
    /// UAVs other than i, j that could stand between them ([`IrSensor::collect_occluders`]).
    pub(super) occluders: &'a [usize],
    /// The observer's station points in the world frame, per station (empty without line of
    /// sight).
    pub(super) ps_w: &'a [Vector3<f64>],
    /// The same points in B_j.
    pub(super) ps_j: &'a [Vector3<f64>],
}

/// Relabels `samples` by the decoded beacon IDs `map` and drops those of beacons decoded as
/// another marker's or not decoded (Appendix B); `present` is the mask of the `nb` beacons
/// that have samples.
#[inline]
pub(super) fn relabel(
    samples: &mut Vec<RssSample>,
    present: u32,
    map: &[Option<u8>; 8],
    nb: usize,
) {
    // Usually every beacon with samples decoded as itself: nothing to relabel or drop.
    let relabel = (0..nb).any(|m| present >> m & 1 == 1 && map[m] != Some(m as u8));
    if relabel {
        samples.retain_mut(|s| match map[s.beacon as usize] {
            Some(b) => {
                s.beacon = b;
                true
            }
            None => false,
        });
    }
}

impl IrSensor {
    /// The markers among `candidates` within range of observer `i`, sorted (whether each is
    /// heard is the channel's, `mac`).
    #[inline]
    pub(super) fn markers_in_range(
        &mut self,
        states: &[QuadState],
        i: usize,
        candidates: &[usize],
    ) -> Vec<usize> {
        let si = &states[i];
        let r2 = self.max_range_m * self.max_range_m;
        let mut in_range = std::mem::take(&mut self.scratch.in_range);
        in_range.clear();
        in_range.extend(
            candidates
                .iter()
                .copied()
                .filter(|&j| j != i && (states[j].pos_w - si.pos_w).norm_squared() <= r2),
        );
        in_range.sort_unstable();
        in_range
    }

    /// What observer `si`'s report at `t_s` shares among its neighbours.
    #[inline]
    pub(super) fn report_of(&self, si: &QuadState, t_s: f64) -> Report {
        let report_idx = (t_s / self.report_period_s).round() as u64;
        let n_bits = self.channel.periods_per_report;
        let tx_pos = ((report_idx * n_bits as u64) % ids::SEQ_BITS as u64) as u32;
        let (phi, theta, _) = si.q_wb.euler_angles();
        Report {
            t_s,
            tx_pos,
            n_bits,
            q_lb: UnitQuaternion::from_euler_angles(phi, theta, 0.0),
            rotor_on: si.rotor_omega.iter().any(|w| *w > ROTOR_SPINNING_RADS),
        }
    }

    /// The RSS of marker j's beacons at observer i's live receivers (Eqs 5.11–5.12 with the
    /// beacon anisotropy, line of sight, propeller interference when `rotor_on`, and the
    /// relative noise): every measurement at or above the detection threshold is pushed to
    /// `samples`. Returns each beacon's strongest noise-free RSS (its ID decoding's detection)
    /// and the mask of the beacons that have samples.
    #[inline]
    pub(super) fn receive(
        &mut self,
        pair: &Pair,
        rotor_on: bool,
        rng: &mut ChaCha8Rng,
        samples: &mut Vec<RssSample>,
    ) -> ([f64; 8], u32) {
        let (si, sj) = (&pair.states[pair.i], &pair.states[pair.j]);
        let nb = self.truth.beacons.len();
        let mut strongest = [0.0f64; 8];
        // Beacons with at least one sample (bit m), noted as each beacon's receivers are
        // done rather than by a pass over the samples.
        let mut present = 0u32;
        // Marker j's frame in B_i, once per pair: p_i = R_ij p_j + t_ij.
        let r_ij = (si.q_wb.inverse() * sj.q_wb).to_rotation_matrix();
        let t_ij = si.q_wb.inverse_transform_vector(&(sj.pos_w - si.pos_w));
        for m in 0..nb {
            let b = &self.truth.beacons[m];
            let (pb, hb) = (r_ij * b.pos_b + t_ij, r_ij * b.heading_b);
            let n_before = samples.len();
            for (s, st) in self.truth.stations.iter().enumerate() {
                if self.los
                    && self.blocked(
                        pair.states,
                        pair.i,
                        pair.occluders,
                        &pb,
                        s,
                        &pair.ps_w[s],
                        &pair.ps_j[s],
                        m,
                    )
                {
                    self.stats.blocked_rays += 1;
                    continue;
                }
                let mut gain = b.gain * self.anisotropy(&hb, &(st.centre_b - pb));
                if rotor_on && self.prop_decay > 0.0 && self.shape.crosses_rotor(&pb, &st.centre_b)
                {
                    self.stats.rotor_rays += 1;
                    gain *= 1.0 - self.prop_decay * rng.random::<f64>();
                }
                for lanes in &self.lanes[s] {
                    let Some((es, hds)) = lanes.energy(&pb, gain) else {
                        continue;
                    };
                    for k in 0..LANES {
                        // Facing away, or cannot clear the threshold even with +6σ of noise.
                        if hds[k] <= 0.0 || es[k] < lanes.e_skip[k] {
                            continue;
                        }
                        let (e, n) = (es[k], lanes.rx[k]);
                        let r = &self.truth.receivers[n as usize];
                        let rss = r.rss_factor * r.model.g.g(e);
                        strongest[m] = fmax(rss, strongest[m]);
                        let n0: f64 = StandardNormal.sample(rng);
                        let meas = rss * (1.0 + self.noise_frac * n0);
                        if meas >= self.threshold {
                            samples.push(RssSample {
                                beacon: m as u8,
                                receiver: n,
                                rss: meas,
                            });
                        }
                    }
                }
            }
            present |= ((samples.len() > n_before) as u32) << m;
        }
        (strongest, present)
    }

    /// Observer `i`'s slot for marker `j`: the existing one, else a free one, else the
    /// stalest, which then starts afresh (a new EKF; ID decoders at the pair's own phase).
    #[inline]
    pub(super) fn slot_for(&mut self, i: usize, j: usize) -> usize {
        let slots = &mut self.slots[i];
        match slots.iter().position(|s| s.used && s.target == j) {
            Some(k) => k,
            None => {
                let k = slots
                    .iter()
                    .enumerate()
                    .min_by(|a, b| {
                        (a.1.used, a.1.last_seen_s)
                            .partial_cmp(&(b.1.used, b.1.last_seen_s))
                            .unwrap_or(std::cmp::Ordering::Equal)
                    })
                    .map(|(k, _)| k)
                    .unwrap_or(0);
                let sl = &mut slots[k];
                sl.target = j;
                sl.used = true;
                sl.ekf = PoseEkf::default();
                for (m, d) in sl.ids.iter_mut().enumerate() {
                    *d = IdDecoder::new(
                        (7 * i as u32 + 11 * j as u32 + 5 * m as u32) % ids::SEQ_BITS,
                    );
                }
                k
            }
        }
    }

    /// Beacon IDs (Appendix B): this report's bits of marker j's beacons, detected from each
    /// beacon's `strongest` RSS, into the decoders of observer i's slot `k`. Returns which
    /// beacon of j each beacon's RSS belong to (`None`: not decoded, or decoded as another
    /// marker's).
    #[inline]
    pub(super) fn decode_ids(
        &mut self,
        i: usize,
        j: usize,
        k: usize,
        strongest: &[f64; 8],
        report: &Report,
        rng: &mut ChaCha8Rng,
    ) -> [Option<u8>; 8] {
        let nb = self.truth.beacons.len();
        let mut map = [None::<u8>; 8];
        let mut codes = [0usize; 8];
        for (m, c) in codes.iter_mut().enumerate().take(nb) {
            *c = self.beacon_code(j, m);
        }
        let sl = &mut self.slots[i][k];
        for m in 0..nb {
            let s = strongest[m];
            let detected = s >= self.threshold;
            if !self.ids_enabled {
                map[m] = detected.then_some(m as u8);
                continue;
            }
            let z = (self.threshold - s) / (self.noise_frac * s).max(1e-12);
            // Below −7.5σ, Φ < 1e-13: the decoder treats every p ≤ 1e-12 as 0 (no miss
            // drawn), so the exponential is not evaluated for the usual strong beacon.
            let p_miss = if s <= 0.0 {
                1.0
            } else if z < -7.5 {
                0.0
            } else {
                normal_cdf(z)
            };
            let tx = Emission {
                seq: self.id_channel.book.seqs[codes[m]],
                start: report.tx_pos,
                n_bits: report.n_bits,
            };
            let id = sl.ids[m].report(&self.id_channel, tx, p_miss, detected, report.t_s, rng);
            if let Some(id) = id {
                // The decoded ID names beacon m' of marker j, or another marker.
                match codes[..nb].iter().position(|&c| c == id) {
                    Some(m2) => {
                        if m2 != m {
                            self.stats.wrong_beacon += 1;
                        }
                        map[m] = Some(m2 as u8);
                    }
                    None => self.stats.wrong_marker += 1,
                }
            }
        }
        map
    }

    /// Marker j's pose from this report's `samples` in observer i's slot `k` (MODEL §6): the
    /// Fig 5.15 start-up when the filter is new or stale, else the Eq 5.14 prediction, the
    /// selection and the Eq 5.15 updates; once the filter has fused enough reports, its
    /// position and heading are output in the flying frame L_i.
    #[inline]
    pub(super) fn fuse(
        &mut self,
        i: usize,
        j: usize,
        k: usize,
        samples: &[RssSample],
        report: &Report,
        out: &mut Vec<RelMeasurement>,
    ) {
        let (t_s, q_lb) = (report.t_s, report.q_lb);
        let sl = &mut self.slots[i][k];
        if samples.is_empty() {
            return;
        }
        sl.last_seen_s = t_s;
        let ekf = &mut sl.ekf;
        let (fused, beacons_used) =
            if !ekf.initialised || t_s - ekf.last_update_s > self.est.reinit_after_s {
                let best = samples
                    .iter()
                    .max_by(|a, b| a.rss.total_cmp(&b.rss))
                    .copied()
                    .expect("non-empty");
                ekf.initialise(&self.belief, &best, t_s);
                start_from_quarter_turns(
                    ekf,
                    &self.belief,
                    &self.est,
                    samples,
                    best.beacon,
                    &mut self.scratch.keys,
                    &mut self.scratch.sel,
                )
            } else {
                ekf.predict(&self.est, t_s);
                select_and_update(
                    ekf,
                    &self.belief,
                    &self.est,
                    &self.rule,
                    samples,
                    &mut self.scratch.keys,
                    &mut self.scratch.sel,
                )
            };
        self.stats.fused += fused as u64;
        ekf.last_update_s = t_s;
        ekf.reports += 1;
        let sane = ekf.x.iter().all(|v| v.is_finite())
            && ekf.x.fixed_rows::<3>(0).norm() < 2.0 * self.max_range_m + 1.0;
        if !sane {
            ekf.initialised = false;
        } else if ekf.reports >= self.est.reports_before_output && beacons_used != 0 {
            let x_b = Vector3::new(ekf.x[0], ekf.x[1], ekf.x[2]);
            let rot = q_lb.to_rotation_matrix();
            let fl = self.est.output_floor_m.powi(2);
            let cov_b: Matrix3<f64> = ekf.p.fixed_view::<3, 3>(0, 0).into_owned();
            let cov_l = rot.matrix() * cov_b * rot.matrix().transpose() + Matrix3::identity() * fl;
            let two_beacons = beacons_used.count_ones() >= 2;
            out.push(RelMeasurement {
                target: j,
                t_capture_s: t_s,
                rel_pos_l: q_lb * x_b,
                cov_pos_l: 0.5 * (cov_l + cov_l.transpose()),
                rel_yaw: two_beacons.then_some(ekf.x[3]),
                var_rel_yaw: ekf.p[(3, 3)] + self.est.output_floor_deg.to_radians().powi(2),
            });
            self.stats.outputs += 1;
        }
    }
}
