//! The infrared (IR) relative positioning system, thesis §5.1.2 (L4980–6627), Appendices B–C,
//! results §7.1.2; MODEL §6. Each UAV carries four beacons at its arm tips and 32 receivers in
//! a top and a bottom station; a report (≈ 83 Hz, Eq 5.19) holds the RSS of every beacon in
//! range at every receiver (Eqs 5.11–5.12, with 2 % noise, line of sight and propeller
//! interference), the beacons' IDs come over the IR channel itself (Appendix B), and one EKF
//! per neighbour turns the selected RSS into the marker's pose (Eqs 5.13–5.15).
//!
//! Two geometries are kept: the *true* one generates the RSS (receiver faults: dead,
//! mis-mounted, mis-calibrated) and the *believed* one is what the EKF models (the design, or
//! the output of the calibration of Algorithm 1, [`IrSensor::set_belief`]).
//!
//! Frames: everything is computed in the observer's body frame B_i, where the receivers are
//! fixed; the EKF's pose is then rotated into the flying frame L_i with the observer's roll and
//! pitch, as the thesis's tracker does with the IMU's φ, θ (§5.1.2.3, L5911–5913). The sensor is
//! handed the true states only, so it uses the true φ, θ: the AHRS bias of the auto-pilot (0.5° by
//! default) is not applied here, which is a small optimism (0.5° ≈ 1.3 cm at 1.5 m) \[chosen\].
//!
//! Where each part lives: the parameters in `config.rs`; the beacon and receiver geometry and
//! the UAV shapes in `geometry.rs`; Eqs 5.11–5.12 in `rss/` (the receiver energy lanes of the
//! RSS generation in `rss/lanes.rs`); line of sight in `occlusion.rs`; the TDMA channel (Eq 5.19)
//! in `channel.rs`; the beacon IDs (Appendix B) in `ids.rs`; the §5.1.2.2 selection (L5805–5850) in
//! `selection.rs`; the EKF (Eqs 5.13–5.15) in `pose_ekf.rs`, started by the Fig 5.15
//! quarter-turn fits of `quarter_turns.rs`; Algorithm 1 in `calibration.rs`. This file holds
//! the sensor and the order of one report ([`IrSensor::measure`]), whose stages are in
//! `report.rs`. No allocation after construction; what a report costs and where the time goes: docs/PERFORMANCE.md, "IR sensor".

pub mod calibration;
pub mod channel;
pub mod config;
pub mod geometry;
pub mod ids;
pub mod mac;
mod occlusion;
pub mod pose_ekf;
mod quarter_turns;
mod report;
pub mod rss;
pub mod selection;

use super::{Capture, RelMeasurement, RelativeSensor};
use crate::dynamics::{QuadState, QuadrotorConfig};
use crate::rng::{ChaCha8Rng, Purpose, seek_pair_report, stream};
use crate::spatial::SpatialGrid;
use crate::world::World;
use channel::ChannelConfig;
use config::{EstimatorConfig, IrConfig};
use geometry::{IrGeometry, QuadShape, ShadowCone, seg_point_dist2};
use ids::{CodeBook, IdChannel, IdDecoder};
use mac::{Assignment, NONE};
use nalgebra::Vector3;
use occlusion::{Occluders, own_clearance, reach_m};
use pose_ekf::PoseEkf;
use rand::Rng;
use report::{Pair, relabel};
use rss::RssSample;
use rss::lanes::RxLanes;
use selection::{SelectionRule, SortKey, Span, select_with};

/// Counters of what the sensor did (for tests, characterisation and diagnostics).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct IrStats {
    /// Observer reports processed.
    pub reports: u64,
    /// (observer, neighbour) pose outputs.
    pub outputs: u64,
    /// RSS samples fused into EKFs.
    pub fused: u64,
    /// Beacons decoded as another marker's (their RSS dropped).
    pub wrong_marker: u64,
    /// Beacons decoded as another beacon of the right marker (their RSS misattributed).
    pub wrong_beacon: u64,
    /// Channel collisions: (receiver, report, super-slot) with two or more markers heard, the
    /// receiver's own included (`mac`).
    pub slot_collisions: u64,
    /// Super-slot changes of the markers (moves, releases, takes).
    pub slot_changes: u64,
    /// Reports in which a used marker within range was not heard: silent (no super-slot) or
    /// in a collided super-slot.
    pub unheard: u64,
    /// Reports in which a used marker within range was heard alone in its super-slot.
    pub heard: u64,
    /// Markers received under another marker's identity (equal codes heard by one receiver,
    /// Appendix B's decoder cannot tell them apart).
    pub code_clashes: u64,
    /// Code-set changes of the markers.
    pub code_changes: u64,
    /// Time of the last super-slot or code change \[s\] (`None`: the a-priori assignment held).
    pub settled_s: Option<f64>,
    /// Beacon-station rays blocked (line of sight).
    pub blocked_rays: u64,
    /// Beacon-station rays through the receiving UAV's rotor discs.
    pub rotor_rays: u64,
    /// RSS samples above the detection threshold (before the ID mapping).
    pub samples: u64,
}

/// One neighbour slot of an observer: the marker's EKF and its beacons' ID decoders.
#[derive(Clone, Debug)]
struct PairState {
    target: usize,
    last_seen_s: f64,
    ekf: PoseEkf,
    ids: Vec<IdDecoder>,
    used: bool,
}

/// One report's pose extraction on `ekf` (MODEL §6, thesis §5.1.2.2, L5805–5850): the selection
/// rules at the current estimate, then the Eq 5.15 updates. Returns (RSS fused, mask of beacons
/// used).
fn select_and_update(
    ekf: &mut PoseEkf,
    belief: &IrGeometry,
    est: &EstimatorConfig,
    rule: &SelectionRule,
    samples: &[RssSample],
    keys: &mut Vec<SortKey>,
    sel: &mut Vec<u16>,
) -> (u32, u32) {
    // Selection and update linearise at the same predicted estimate: one table of beacon
    // positions (one sin_cos) serves both.
    let at = ekf.beacons_at(belief);
    select_with(belief, rule, samples, &at, keys, sel);
    ekf.update_all_at(
        belief,
        samples,
        sel,
        est.rss_noise_frac,
        est.relinearize_reports,
        &at,
    )
}

/// Scratch of one report (reused).
#[derive(Clone, Debug, Default)]
struct Scratch {
    in_range: Vec<usize>,
    /// The markers within the interference range of the observer (one report).
    heard: Vec<usize>,
    occluders: Vec<usize>,
    /// The candidates that may occlude a pair of the report: within the range plus the
    /// occlusion margin of the observer, ascending.
    occ_pool: Vec<usize>,
    samples: Vec<RssSample>,
    keys: Vec<SortKey>,
    sel: Vec<u16>,
    /// The observer's station points in the world frame (one report).
    ps_w: Vec<Vector3<f64>>,
    /// The same points in the current neighbour's body frame B_j (one pair).
    ps_j: Vec<Vector3<f64>>,
}

/// The IR sensor of a run (all observers).
#[derive(Clone, Debug)]
pub struct IrSensor {
    truth: IrGeometry,
    belief: IrGeometry,
    shape: QuadShape,
    threshold: f64,
    noise_frac: f64,
    prop_decay: f64,
    aniso: f64,
    los: bool,
    channel: ChannelConfig,
    /// The range at which a marker's beacons can reach the detection threshold at some
    /// receiver (head-on, the strongest beacon, plus the marker and station extents; not capped
    /// by `sensor.max_range_m`): the markers a receiver hears, so the channel's interference
    /// range.
    interference_m: f64,
    /// Every marker's super-slot (`mac`).
    mac_slots: Assignment,
    /// Every marker's code set, its colour (`mac`).
    mac_codes: Assignment,
    /// The capture index of the channel's current round (`u64::MAX`: none yet).
    round_capture: u64,
    period_steps: u64,
    report_period_s: f64,
    /// Time between two captures, `period_steps` physics steps: a capture's index
    /// `t / capture_period_s` numbers its noise window ([`crate::rng::seek_pair_report`]). (The
    /// report period itself can be shorter than the capture period when the physics rate is
    /// coarse, and two captures would then share a window.)
    capture_period_s: f64,
    max_range_m: f64,
    /// `sensor.ir.ids.enabled`: IDs acquired bit by bit (else known at once).
    ids_enabled: bool,
    /// The decoders' shared code book and constants (`sensor.ir.ids`).
    id_channel: IdChannel<'static>,
    est: EstimatorConfig,
    /// `est`'s selection numbers.
    rule: SelectionRule,
    /// Per observer: neighbour slots (super-slots + 1, or used markers + 2, allocated once).
    slots: Vec<Vec<PairState>>,
    world: World,
    /// Indices of the *live* true receivers of each station (a ray's receivers are visited
    /// directly; a dead receiver measures nothing, so it is not visited at all).
    station_rx: Vec<Vec<u8>>,
    /// Per true station: its live receivers' position, heading, f, and the energy below which
    /// their RSS cannot clear the threshold even with +6σ of noise (g is not evaluated below
    /// it), in blocks of [`LANES`](rss::lanes::LANES).
    lanes: Vec<Vec<RxLanes>>,
    /// Per true station: the own-body clearance factor of [`Self::blocked`] (∞ = none).
    own_clear: Vec<f64>,
    /// Per true beacon: the directions in which a ray from it can meet its own UAV's body or
    /// arms ([`Self::blocked`]'s target test).
    target_cone: Vec<ShadowCone>,
    /// [`Self::geometric_detect`]'s incidence cut (cosine) and collinearity tolerance (sine),
    /// fixed by the estimator configuration: two libm calls per metrics query otherwise.
    detect_cos_max: f64,
    detect_sin_tol: f64,
    scratch: Scratch,
    stats: IrStats,
    /// Per observer: the sorted targets whose poses are used ([`Self::with_consumers`]); empty
    /// = every target.
    consumers: Vec<Vec<usize>>,
    /// The run's keyed IR noise stream, moved to each pair's window in turn
    /// ([`crate::rng::seek_pair_report`], [`Self::with_seed`]; `None` only inside `measure`).
    noise: Option<ChaCha8Rng>,
}

/// Spinning rotors below this speed do not interfere [rad/s].
const ROTOR_SPINNING_RADS: f64 = 10.0;

impl IrSensor {
    /// From the scenario's `sensor.ir`, the common range cap `sensor.max_range_m`, the physics
    /// rate, the platform (arm length, rotor hubs) and the number of UAVs.
    pub fn new(
        cfg: &IrConfig,
        max_range_cap_m: f64,
        physics_hz: u32,
        quad: &QuadrotorConfig,
        n_uav: usize,
    ) -> Self {
        let truth = IrGeometry::truth(&cfg.geometry, quad.arm_m, &cfg.rss);
        let design = IrGeometry::design(&cfg.geometry, quad.arm_m, &cfg.rss);
        let belief = if cfg.estimator_knows_faults {
            truth.clone()
        } else {
            design
        };
        // Physical range: head-on detection of the strongest beacon, plus the marker and
        // station extents.
        let e_thr = cfg.rss.g.inverse(cfg.detection_threshold).max(1e-12);
        let phys = (truth.max_gain() * cfg.rss.f.f(1.0) / e_thr).sqrt() + 2.0 * truth.extent_m();
        let nb = truth.beacons.len();
        let super_slots = cfg.channel.super_slots(nb);
        let ids = vec![IdDecoder::new(0); nb];
        let slot = PairState {
            target: usize::MAX,
            last_seen_s: f64::NEG_INFINITY,
            ekf: PoseEkf::default(),
            ids,
            used: false,
        };
        // A receiver hears at most one marker per super-slot but its own.
        let n_slots = (super_slots as usize)
            .saturating_sub(1)
            .min(n_uav.saturating_sub(1))
            + 2;
        let colours = (cfg.ids.codes_n() / nb.max(1)) as u32;
        let shape = QuadShape::new(&cfg.geometry.body, quad.rotor_positions_b());
        Self {
            own_clear: truth
                .stations
                .iter()
                .map(|st| own_clearance(&shape, st))
                .collect(),
            target_cone: truth
                .beacons
                .iter()
                .map(|b| shape.shadow_cone(&b.pos_b))
                .collect(),
            shape,
            threshold: cfg.detection_threshold,
            noise_frac: cfg.rss_noise_frac,
            prop_decay: cfg.propeller_decay_max,
            aniso: cfg.beacon_anisotropy,
            los: cfg.line_of_sight,
            interference_m: phys,
            mac_slots: Assignment::new(n_uav, super_slots, true, 0, Purpose::IrSlot),
            mac_codes: Assignment::new(n_uav, colours, false, 0, Purpose::IrCode),
            round_capture: u64::MAX,
            period_steps: cfg.channel.period_steps(physics_hz),
            report_period_s: cfg.channel.report_period_s(),
            capture_period_s: cfg.channel.period_steps(physics_hz) as f64 / physics_hz as f64,
            channel: cfg.channel.clone(),
            max_range_m: phys.min(max_range_cap_m),
            ids_enabled: cfg.ids.enabled,
            id_channel: IdChannel {
                book: CodeBook::book_of(cfg.ids.d_min_n(), cfg.ids.codes_n()),
                p_false: cfg.ids.false_pulse_prob,
                w: cfg.ids.fuzzy_weight as f32,
                lost_after_s: cfg.ids.lost_after_s,
            },
            detect_cos_max: cfg.estimator.max_incidence_deg.to_radians().cos(),
            detect_sin_tol: cfg.estimator.collinear_tol_deg.to_radians().sin(),
            est: cfg.estimator.clone(),
            rule: SelectionRule::new(&cfg.estimator),
            slots: vec![vec![slot; n_slots]; n_uav],
            world: World::default(),
            station_rx: (0..truth.stations.len())
                .map(|s| {
                    (0..truth.receivers.len())
                        .filter(|&n| truth.receivers[n].station == s && truth.receivers[n].alive)
                        .map(|n| n as u8)
                        .collect()
                })
                .collect(),
            lanes: {
                let thr = cfg.detection_threshold * (1.0 - 6.0 * cfg.rss_noise_frac).max(0.5);
                (0..truth.stations.len())
                    .map(|s| RxLanes::of_station(&truth, s, thr))
                    .collect()
            },
            scratch: Scratch {
                in_range: Vec::with_capacity(n_uav),
                heard: Vec::with_capacity(n_uav),
                occluders: Vec::with_capacity(n_uav),
                occ_pool: Vec::with_capacity(n_uav),
                samples: Vec::with_capacity(nb * truth.receivers.len()),
                keys: Vec::with_capacity(nb * truth.receivers.len()),
                sel: Vec::with_capacity(nb * truth.receivers.len()),
                ps_w: Vec::with_capacity(truth.stations.len()),
                ps_j: Vec::with_capacity(truth.stations.len()),
            },
            stats: IrStats::default(),
            consumers: Vec::new(),
            noise: Some(stream(0, 0, Purpose::IrPair)),
            truth,
            belief,
        }
    }

    /// Declares that observer `i` uses only the poses of `consumers[i]` (sorted; the simulation
    /// tracks designed neighbours only, MODEL §7). The channel is unchanged: every marker in
    /// range still takes a slot and still occludes; a marker whose pose nobody reads is not
    /// received, decoded or fused at all. Each pair draws its noise from its own stream
    /// ([`Self::with_seed`]), so the outputs that are used do not change at all.
    pub fn with_consumers(mut self, consumers: Vec<Vec<usize>>) -> Self {
        // Only used markers get a neighbour slot: as many as i uses, and two to spare.
        for (slots, c) in self.slots.iter_mut().zip(&consumers) {
            slots.truncate((c.len() + 2).max(2));
            slots.shrink_to_fit();
        }
        self.consumers = consumers;
        self
    }

    /// Seeds the noise: every RSS noise, rotor-decay and beacon-ID draw of observer i's view of
    /// marker j at capture r comes from the window [`crate::rng::seek_pair_report`]`(i, j, r)`
    /// of the run's IR stream, not from the stream passed to `measure` (which the IR sensor
    /// does not use). A pair's noise is then
    /// independent of every other pair's: of which markers are in view or used, of slot
    /// evictions, of the order the pairs are visited in (common random numbers across runs
    /// that differ elsewhere).
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.noise = Some(stream(seed, 0, Purpose::IrPair));
        let n = self.slots.len();
        let (s, c) = (self.mac_slots.n_values(), self.mac_codes.n_values());
        self.mac_slots = Assignment::new(n, s, true, seed, Purpose::IrSlot);
        self.mac_codes = Assignment::new(n, c, false, seed, Purpose::IrCode);
        self
    }

    /// The channel's round at capture `capture`: the first report of a new capture closes the
    /// last round (every marker decides its super-slot and code set, `mac`).
    fn channel_round(&mut self, capture: u64, t_s: f64) {
        if self.round_capture == capture {
            return;
        }
        if self.round_capture != u64::MAX && self.channel.adaptive {
            let changed = self.mac_slots.advance() + self.mac_codes.advance();
            if changed > 0 {
                self.stats.settled_s = Some(t_s);
            }
        }
        self.round_capture = capture;
    }

    /// Receiver `i`'s observation of the channel this round: the markers among `candidates`
    /// within the interference range, their super-slots and code sets (`mac`).
    fn hear(&mut self, states: &[QuadState], i: usize, candidates: &[usize]) {
        let pi = states[i].pos_w;
        let r2 = self.interference_m * self.interference_m;
        let heard = &mut self.scratch.heard;
        heard.clear();
        heard.extend(
            candidates
                .iter()
                .copied()
                .filter(|&j| j != i && (states[j].pos_w - pi).norm_squared() <= r2),
        );
        let emits = self.mac_slots.value(i) != NONE;
        self.mac_slots.observe(i, heard, emits);
        self.mac_codes.observe(i, heard, emits);
    }

    /// Whom observer `i` takes marker `k` (in range, `in_range` sorted) for: the lowest-index
    /// marker it uses whose code set is `k`'s (itself when the codes are unique in range; with
    /// equal codes Appendix B's decoder names both the same), or `None` when `k`'s codes name
    /// no marker `i` uses.
    fn identity(&self, i: usize, k: usize, in_range: &[usize]) -> Option<usize> {
        let c = self.mac_codes.value(k);
        match self.consumers.get(i) {
            None => in_range
                .iter()
                .copied()
                .find(|&x| self.mac_codes.value(x) == c),
            Some(used) => used
                .iter()
                .copied()
                .find(|&x| x != i && self.mac_codes.value(x) == c),
        }
    }

    /// The channel's interference range \[m\] (the markers a receiver hears).
    pub fn interference_range_m(&self) -> f64 {
        self.interference_m
    }

    /// The channel's assignments (super-slots, code sets), for tests and diagnostics.
    pub fn channel_state(&self) -> (&Assignment, &Assignment) {
        (&self.mac_slots, &self.mac_codes)
    }

    /// Forces marker `j` into super-slot `slot` (tests and fault studies: a forced collision).
    pub fn force_slot(&mut self, j: usize, slot: u8) {
        self.mac_slots.force(j, slot);
    }

    /// The index of the capture at `t_s` (captures are `capture_period_s` apart).
    fn capture_index(&self, t_s: f64) -> u64 {
        (t_s / self.capture_period_s).round() as u64
    }

    /// Whether observer `i` uses `j`'s pose.
    fn consumed(&self, i: usize, j: usize) -> bool {
        self.consumers
            .get(i)
            .is_none_or(|c| c.binary_search(&j).is_ok())
    }

    /// The geometry that generates the RSS.
    pub fn truth(&self) -> &IrGeometry {
        &self.truth
    }
    /// The geometry the EKF models.
    pub fn belief(&self) -> &IrGeometry {
        &self.belief
    }
    /// Replaces the believed geometry (e.g. by a calibrated one, Algorithm 1). It must have the
    /// same beacon and receiver counts as the truth.
    pub fn set_belief(&mut self, g: IrGeometry) {
        assert_eq!(g.beacons.len(), self.truth.beacons.len());
        assert_eq!(g.receivers.len(), self.truth.receivers.len());
        self.belief = g;
    }
    /// The same sensor, its rays also occluded by the obstacles of `world` (courses, §7.2.4).
    pub fn with_world(mut self, world: World) -> Self {
        self.world = world;
        self
    }
    /// What the sensor did so far.
    pub fn stats(&self) -> IrStats {
        IrStats {
            slot_collisions: self.mac_slots.collisions,
            slot_changes: self.mac_slots.changes,
            code_changes: self.mac_codes.changes,
            ..self.stats
        }
    }
    /// Report rate \[Hz\] (Eq 5.19).
    pub fn report_rate_hz(&self) -> f64 {
        self.channel.report_rate_hz()
    }
    /// Super-slots per TDMA period (markers one receiver can hear, its own included).
    pub fn super_slots(&self) -> u32 {
        self.mac_slots.n_values()
    }
    /// The EKF of observer `i` for neighbour `j`, if it holds one.
    pub fn ekf(&self, i: usize, j: usize) -> Option<&PoseEkf> {
        self.slots
            .get(i)?
            .iter()
            .find(|s| s.used && s.target == j && s.ekf.initialised)
            .map(|s| &s.ekf)
    }

    /// The beacon-ID (code book index) of beacon `m` of marker `j`.
    #[inline]
    fn beacon_code(&self, j: usize, m: usize) -> usize {
        let c = self.mac_codes.value(j) as usize;
        (c * self.truth.beacons.len() + m) % self.id_channel.book.seqs.len()
    }

    /// Beacon positions and headings of marker j in B_i.
    #[inline]
    fn beacons_in_i(
        &self,
        si: &QuadState,
        sj: &QuadState,
        m: usize,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let b = &self.truth.beacons[m];
        let pw = sj.pos_w + sj.q_wb * b.pos_b;
        (
            si.q_wb.inverse_transform_vector(&(pw - si.pos_w)),
            si.q_wb.inverse_transform_vector(&(sj.q_wb * b.heading_b)),
        )
    }

    /// Beacon intensity factor towards direction `to_rx` (B_i) given its heading (B_i).
    #[inline]
    fn anisotropy(&self, heading: &Vector3<f64>, to_rx: &Vector3<f64>) -> f64 {
        if self.aniso == 0.0 {
            return 1.0;
        }
        let c = heading.dot(to_rx) / to_rx.norm().max(1e-12);
        (1.0 - self.aniso * (1.0 - c) / 1.5).max(0.0)
    }

    /// Noise-free check of the minimal set of §5.1.2.2 (L5701–5712) in truth: at least three
    /// receivers with linearly independent headings see a beacon of j above the threshold, within
    /// 72°, with line of sight.
    fn geometric_detect(
        &self,
        states: &[QuadState],
        i: usize,
        j: usize,
        occluders: &[usize],
    ) -> bool {
        let (si, sj) = (&states[i], &states[j]);
        let (cos_max, tol) = (self.detect_cos_max, self.detect_sin_tol);
        let mut span = Span::default();
        let mut count = 0;
        for (m, b) in self.truth.beacons.iter().enumerate() {
            let (pb, hb) = self.beacons_in_i(si, sj, m);
            for (s, st) in self.truth.stations.iter().enumerate() {
                if self.los {
                    let (ps_w, ps_j) = Self::station_points(si, sj, &st.centre_b);
                    if self.blocked(states, i, occluders, &pb, s, &ps_w, &ps_j, m) {
                        continue;
                    }
                }
                let aniso = self.anisotropy(&hb, &(st.centre_b - pb));
                for &n in &self.station_rx[s] {
                    let r = &self.truth.receivers[n as usize];
                    if !r.alive {
                        continue;
                    }
                    let d = pb - r.pos_b;
                    let c = r.heading_b.dot(&d);
                    if c <= 0.0 {
                        continue;
                    }
                    let d2 = d.norm_squared();
                    let c = c / d2.sqrt();
                    if c < cos_max {
                        continue;
                    }
                    let rss = r.rss_factor * r.model.rss(b.gain * aniso, c, d2);
                    if rss >= self.threshold {
                        count += 1;
                        span.add(&r.heading_b, tol);
                        if count >= 3 && span.n >= 3 {
                            return true;
                        }
                    }
                }
            }
        }
        false
    }
}

impl RelativeSensor for IrSensor {
    fn detectable(&self, states: &[QuadState], near: &SpatialGrid, i: usize, j: usize) -> bool {
        if i == j {
            return false;
        }
        let pi = states[i].pos_w;
        let r2 = self.max_range_m * self.max_range_m;
        let d2 = (states[j].pos_w - pi).norm_squared();
        if d2 > r2 {
            return false;
        }
        // Heard alone in its super-slot at i's last observation (`mac`).
        if !self.mac_slots.clean_at(i, j) {
            return false;
        }
        let mut occ = Occluders::default();
        if self.los {
            // Whatever stands within the margin of the segment [i, j] lies within |ij| / 2 +
            // margin of its midpoint: the index's UAVs there are the only ones tested.
            let margin = self.occlusion_margin_m();
            let pj = states[j].pos_w;
            let mid = 0.5 * (pi + pj);
            near.for_each_within(&mid, reach_m(0.5 * d2.sqrt(), margin), i, |k| {
                if k != j && seg_point_dist2(&pi, &pj, &states[k].pos_w) < margin * margin {
                    occ.insert(k);
                }
            });
        }
        self.geometric_detect(states, i, j, occ.ids())
    }

    fn period_steps(&self) -> u64 {
        self.period_steps
    }

    fn max_range_m(&self) -> f64 {
        self.max_range_m
    }

    /// The interference range, and at least the range plus the occlusion margin: whatever can
    /// stand between an observer and a marker it measures is then among its candidates.
    fn candidate_range_m(&self) -> f64 {
        let occ = if self.los {
            self.max_range_m + self.occlusion_margin_m()
        } else {
            self.max_range_m
        };
        self.interference_m.max(occ)
    }

    fn delay_s(&self) -> f64 {
        self.channel.latency_s
    }

    fn measure<R: Rng>(&mut self, at: Capture<'_>, _rng: &mut R, out: &mut Vec<RelMeasurement>) {
        let (states, i, candidates, t_s) = at.parts();
        self.stats.reports += 1;
        let capture_idx = self.capture_index(t_s);
        self.channel_round(capture_idx, t_s);
        self.hear(states, i, candidates);
        let si = &states[i];
        let in_range = self.markers_in_range(states, i, candidates);
        self.occluder_pool(states, i, candidates);
        let report = self.report_of(si, t_s);
        let mut noise = self
            .noise
            .take()
            .expect("the noise stream is back after each report");
        // The station points in the world frame are the same for every neighbour of the report.
        let mut ps_w = std::mem::take(&mut self.scratch.ps_w);
        let mut ps_j = std::mem::take(&mut self.scratch.ps_j);
        ps_w.clear();
        if self.los {
            ps_w.extend(
                self.truth
                    .stations
                    .iter()
                    .map(|st| si.pos_w + si.q_wb * st.centre_b),
            );
        }
        for &k in &in_range {
            // Marker k is received as j: itself, or a used marker with the same codes. A marker
            // whose codes name no one i uses still holds its super-slot (`hear`) and still
            // occludes (`occluder_pool` takes every candidate near enough); nothing else of it
            // matters.
            let Some(j) = self.identity(i, k, &in_range) else {
                continue;
            };
            // A silent marker, or one sharing its super-slot at i: its pulses overlap another's
            // and the Manchester code is violated (two pulses in a symbol), so the report's
            // samples of that super-slot are discarded (`mac`).
            let clean = self.mac_slots.clean_at(i, k);
            if self.consumed(i, k) {
                if clean {
                    self.stats.heard += 1;
                } else {
                    self.stats.unheard += 1;
                }
            }
            if !clean {
                continue;
            }
            if j != k {
                self.stats.code_clashes += 1;
            }
            // The noise of what k emits at i (its own window, whoever it is taken for).
            seek_pair_report(&mut noise, i, k, capture_idx);
            let sj = &states[k];
            self.collect_occluders(states, i, k);
            let occluders = std::mem::take(&mut self.scratch.occluders);
            let mut samples = std::mem::take(&mut self.scratch.samples);
            samples.clear();
            // ... and in B_j they are the same for all of j's beacons.
            ps_j.clear();
            ps_j.extend(ps_w.iter().map(|p| Self::station_in_j(sj, p)));
            let pair = Pair {
                states,
                i,
                j: k,
                occluders: &occluders,
                ps_w: &ps_w,
                ps_j: &ps_j,
            };
            let (strongest, present) =
                self.receive(&pair, report.rotor_on, &mut noise, &mut samples);
            self.stats.samples += samples.len() as u64;
            let k = self.slot_for(i, j);
            let map = self.decode_ids(i, j, k, &strongest, &report, &mut noise);
            relabel(&mut samples, present, &map, self.truth.beacons.len());
            self.fuse(i, j, k, &samples, &report, out);
            self.scratch.samples = samples;
            self.scratch.occluders = occluders;
        }
        self.noise = Some(noise);
        self.scratch.in_range = in_range;
        self.scratch.ps_w = ps_w;
        self.scratch.ps_j = ps_j;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{world_to_flying, wrap_pi, yaw};
    use crate::rng::{Purpose, stream};

    fn hover(p: Vector3<f64>, psi: f64, qp: &QuadrotorConfig) -> QuadState {
        let mut s = QuadState::at_rest(p, psi);
        s.rotor_omega = [qp.hover_omega_rads(); 4];
        s
    }

    /// `detectable` through an index of `states`.
    fn det(s: &IrSensor, states: &[QuadState], i: usize, j: usize) -> bool {
        s.detectable(states, &SpatialGrid::of_states(states, 6.0), i, j)
    }

    fn sensor(cfg: &IrConfig, n: usize, cap_m: f64) -> IrSensor {
        IrSensor::new(cfg, cap_m, 1000, &QuadrotorConfig::default(), n)
    }

    /// Runs `reports` reports of observer 0 and returns every measurement with its report index.
    fn run(s: &mut IrSensor, states: &[QuadState], reports: usize) -> Vec<(usize, RelMeasurement)> {
        let mut rng = stream(5, 0, Purpose::RelativeSensor);
        let cand: Vec<usize> = (1..states.len()).collect();
        let mut out = Vec::new();
        let mut all = Vec::new();
        for k in 0..reports {
            out.clear();
            s.measure(
                Capture::new(states, 0, &cand, k as f64 * s.report_period_s),
                &mut rng,
                &mut out,
            );
            all.extend(out.iter().map(|m| (k, *m)));
        }
        all
    }

    #[test]
    fn static_pair_is_measured_accurately_after_id_acquisition() {
        let qp = QuadrotorConfig::default();
        let (beta, el, r): (f64, f64, f64) = (30f64.to_radians(), 10f64.to_radians(), 2.0);
        let d = Vector3::new(el.cos() * beta.cos(), el.cos() * beta.sin(), el.sin()) * r;
        let states = vec![
            hover(Vector3::new(0.0, 0.0, 1.0), 0.3, &qp),
            hover(
                Vector3::new(0.0, 0.0, 1.0) + crate::math::flying_to_world(0.3, &d),
                1.0,
                &qp,
            ),
        ];
        let mut s = sensor(&IrConfig::default(), 2, 4.0);
        assert!(det(&s, &states, 0, 1));
        let ms = run(&mut s, &states, 100);
        // IDs need two reports, then the EKF two more before it outputs.
        let first = ms.first().expect("measured").0;
        assert!((2..=4).contains(&first), "first output at report {first}");
        let truth = world_to_flying(yaw(&states[0].q_wb), &(states[1].pos_w - states[0].pos_w));
        let tail = &ms[ms.len() - 50..];
        let mut worst: (f64, f64) = (0.0, 0.0);
        for (_, m) in tail {
            worst.0 = worst.0.max((m.rel_pos_l - truth).norm());
            worst.1 = worst
                .1
                .max(wrap_pi(m.rel_yaw.unwrap() - 0.7).abs().to_degrees());
        }
        assert!(
            worst.0 < 0.06 && worst.1 < 5.0,
            "worst |Δx| {:.3} m, |Δψ| {:.2}°",
            worst.0,
            worst.1
        );
        assert!(s.stats().fused > 0 && s.stats().wrong_beacon == 0);
    }

    /// Observer 0 and nine markers on a 2 m circle.
    fn ring(qp: &QuadrotorConfig) -> Vec<QuadState> {
        let mut states = vec![hover(Vector3::new(0.0, 0.0, 1.0), 0.0, qp)];
        for k in 0..9 {
            let a = k as f64 * 40f64.to_radians();
            states.push(hover(
                Vector3::new(2.0 * a.cos(), 2.0 * a.sin(), 1.0),
                0.0,
                qp,
            ));
        }
        states
    }

    /// The distinct targets measured in reports `from..`.
    fn targets(ms: &[(usize, RelMeasurement)], from: usize) -> Vec<usize> {
        let mut seen: Vec<usize> = ms
            .iter()
            .filter(|(k, _)| *k >= from)
            .map(|(_, m)| m.target)
            .collect();
        seen.sort_unstable();
        seen.dedup();
        seen
    }

    #[test]
    fn more_markers_than_super_slots_collide_and_some_go_unheard() {
        let qp = QuadrotorConfig::default();
        let states = ring(&qp);
        // 7 super-slots for 10 markers all within range of each other.
        let mut s = sensor(&IrConfig::default(), states.len(), 4.0);
        assert_eq!(s.super_slots(), 7);
        let ms = run(&mut s, &states, 80);
        let st = s.stats();
        assert!(st.slot_collisions > 0 && st.unheard > 0, "{st:?}");
        let late = targets(&ms, 60);
        assert!(
            late.len() <= 6,
            "at most 6 clean super-slots besides the own: {late:?}"
        );
        // With 10 super-slots (and 10 code sets) every marker is heard, and nothing collides.
        let mut cfg = IrConfig::default();
        cfg.channel.slots = crate::auto::OrAuto::Fixed(80);
        cfg.ids.codes = crate::auto::OrAuto::Fixed(40);
        let mut s = sensor(&cfg, states.len(), 4.0);
        let ms = run(&mut s, &states, 40);
        assert_eq!(targets(&ms, 20), (1..10).collect::<Vec<_>>());
        let st = s.stats();
        assert_eq!(
            (st.slot_collisions, st.unheard, st.slot_changes),
            (0, 0, 0),
            "{st:?}"
        );
        assert!(
            (s.report_rate_hz() - 1.0 / (80.0 * 20.0 * 10e-6)).abs() < 1e-9,
            "Eq 5.19 with N_s = 80: 62.5 Hz"
        );
    }

    #[test]
    fn a_forced_slot_collision_loses_both_markers_until_resolved() {
        let qp = QuadrotorConfig::default();
        let states = ring(&qp)[..4].to_vec();
        let mut s = sensor(&IrConfig::default(), states.len(), 4.0);
        let ms = run(&mut s, &states, 20);
        assert_eq!(targets(&ms, 10), vec![1, 2, 3]);
        assert_eq!(s.stats().slot_collisions, 0);
        let v = s.channel_state().0.value(1);
        s.force_slot(2, v);
        // The next report: both lost at observer 0, the collision counted.
        let mut rng = stream(5, 0, Purpose::RelativeSensor);
        let mut out = Vec::new();
        s.measure(
            Capture::new(&states, 0, &[1, 2, 3], 20.0 * s.report_period_s),
            &mut rng,
            &mut out,
        );
        let got: Vec<usize> = out.iter().map(|m| m.target).collect();
        assert_eq!(got, vec![3], "1 and 2 share a super-slot");
        assert!(s.stats().slot_collisions >= 1 && s.stats().unheard >= 2);
        assert!(!det(&s, &states, 0, 1) && !det(&s, &states, 0, 2));
        // The protocol moves one of them: heard again.
        let mut later = Vec::new();
        for k in 21..80 {
            out.clear();
            s.measure(
                Capture::new(&states, 0, &[1, 2, 3], k as f64 * s.report_period_s),
                &mut rng,
                &mut out,
            );
            later.extend(out.iter().map(|m| (k, *m)));
        }
        assert_eq!(targets(&later, 60), vec![1, 2, 3]);
        assert!(s.stats().slot_changes >= 1 && s.stats().settled_s.is_some());
    }

    #[test]
    fn equal_codes_in_range_are_taken_for_one_marker() {
        let qp = QuadrotorConfig::default();
        let states = ring(&qp)[..4].to_vec();
        // 8 codes = 2 colours for 4 markers: the a-priori colours are 0, 1, 0, 1, so marker 2
        // carries marker 0's codes and marker 3 marker 1's. With enough super-slots all are
        // heard; the colours cannot all differ, so clashes persist and are counted.
        let mut cfg = IrConfig::default();
        cfg.ids.codes = crate::auto::OrAuto::Fixed(8);
        let mut s = sensor(&cfg, states.len(), 4.0);
        let ms = run(&mut s, &states, 40);
        let st = s.stats();
        assert!(st.code_clashes > 0, "{st:?}");
        // Observer 0 takes marker 3 (colour of 1) for 1: it never outputs a pose of 3.
        assert!(ms.iter().all(|(_, m)| m.target != 3), "3 is taken for 1");
    }

    #[test]
    fn unused_markers_are_skipped_without_changing_the_used_ones() {
        let qp = QuadrotorConfig::default();
        let mut states = vec![hover(Vector3::new(0.0, 0.0, 1.0), 0.0, &qp)];
        for k in 0..4 {
            let a = 0.3 + k as f64 * 90f64.to_radians();
            let r = 1.4 + 0.4 * k as f64;
            states.push(hover(
                Vector3::new(r * a.cos(), r * a.sin(), 1.0 + 0.1 * k as f64),
                0.5 * k as f64,
                &qp,
            ));
        }
        let mut all = sensor(&IrConfig::default(), states.len(), 4.0);
        let mut some = sensor(&IrConfig::default(), states.len(), 4.0).with_consumers(vec![
            vec![1, 3],
            vec![],
            vec![],
            vec![],
            vec![],
        ]);
        let (a, b) = (run(&mut all, &states, 30), run(&mut some, &states, 30));
        let used: Vec<_> = a
            .iter()
            .filter(|(_, m)| m.target == 1 || m.target == 3)
            .copied()
            .collect();
        assert!(used.len() > 40, "{}", used.len());
        assert_eq!(
            b, used,
            "the used markers' outputs, bit for bit, and no others"
        );
        // The unused markers are not received at all (each pair has its own noise stream, so
        // skipping them shifts no one else's numbers).
        let (sa, sb) = (all.stats(), some.stats());
        assert!(
            sb.samples < sa.samples && sb.fused < sa.fused,
            "{sa:?} {sb:?}"
        );
    }

    #[test]
    fn every_capture_has_its_own_noise_window_at_any_physics_rate() {
        // At 200 Hz a capture every 2 steps (10 ms) is faster than the 12 ms report period:
        // numbering by the report period would give captures 9 and 10 the same window.
        for hz in [200, 400, 1000] {
            let s = IrSensor::new(
                &IrConfig::default(),
                4.0,
                hz,
                &QuadrotorConfig::default(),
                2,
            );
            let dt = s.period_steps() as f64 / hz as f64;
            let idx: Vec<u64> = (0..2000).map(|k| s.capture_index(k as f64 * dt)).collect();
            assert!(
                idx.iter().enumerate().all(|(k, &c)| c == k as u64),
                "{hz} Hz"
            );
        }
    }

    /// The index-based detectability equals the pass over every UAV it replaced (the 8
    /// lowest-id UAVs within the margin of the segment as occluders), bit for bit, in a
    /// cluttered crowd where many pairs are occluded — some by more than 8 bodies.
    #[test]
    fn detectability_through_the_index_is_the_brute_force_one() {
        use rand::RngExt;
        let qp = QuadrotorConfig::default();
        let mut rng = stream(17, 0, Purpose::RelativeSensor);
        let mut u = || rng.random::<f64>();
        let states: Vec<QuadState> = (0..80)
            .map(|_| {
                let p = Vector3::new(4.0 * u(), 4.0 * u(), 1.0 + 0.2 * u());
                hover(p, 6.3 * u(), &qp)
            })
            .collect();
        let mut cfg = IrConfig::default();
        cfg.channel.slots = crate::auto::OrAuto::Fixed(512);
        let s = sensor(&cfg, states.len(), 10.0);
        let brute = |i: usize, j: usize, with_occ: bool| {
            let pi = states[i].pos_w;
            if i == j
                || (states[j].pos_w - pi).norm() > s.max_range_m
                || !s.mac_slots.clean_at(i, j)
            {
                return false;
            }
            let m = s.occlusion_margin_m();
            let occ: Vec<usize> = (0..states.len())
                .filter(|&k| {
                    k != i
                        && k != j
                        && seg_point_dist2(&pi, &states[j].pos_w, &states[k].pos_w) < m * m
                })
                .take(if with_occ { 8 } else { 0 })
                .collect();
            s.geometric_detect(&states, i, j, &occ)
        };
        let near = SpatialGrid::of_states(&states, s.candidate_range_m());
        let (mut seen, mut occluded) = (0, 0);
        for i in 0..states.len() {
            for j in 0..states.len() {
                let d = s.detectable(&states, &near, i, j);
                assert_eq!(d, brute(i, j, true), "pair ({i}, {j})");
                seen += d as usize;
                occluded += (!d && brute(i, j, false)) as usize;
            }
        }
        assert!(
            seen > 200 && occluded > 100,
            "{seen} seen, {occluded} occluded"
        );
    }

    #[test]
    fn range_obstacles_and_rotor_discs_shape_what_is_seen() {
        let qp = QuadrotorConfig::default();
        let obs = hover(Vector3::new(0.0, 0.0, 1.0), 0.0, &qp);
        let far = vec![obs, hover(Vector3::new(5.5, 0.0, 1.0), 0.0, &qp)];
        let s = sensor(&IrConfig::default(), 2, 10.0);
        assert!(
            s.max_range_m() > 4.0 && s.max_range_m() < 6.0,
            "{}",
            s.max_range_m()
        );
        assert!(!det(&s, &far, 0, 1), "beyond the physical range");
        let mid = vec![obs, hover(Vector3::new(3.5, 0.0, 1.0), 0.0, &qp)];
        assert!(det(&s, &mid, 0, 1), "3.5 m is within range");
        // A wall-like obstacle between them hides the marker.
        let wall = crate::world::Obstacle::Wall {
            from: [1.7, -2.0],
            to: [1.7, 2.0],
            thickness_m: 0.1,
            height_m: 3.0,
        };
        let mut s2 = sensor(&IrConfig::default(), 2, 10.0).with_world(World::new(&[wall], &[]));
        assert!(!det(&s2, &mid, 0, 1));
        assert!(run(&mut s2, &mid, 10).is_empty());
        // A marker 25° below, off an arm: rays into the top station cross the rotor discs.
        let el = -25f64.to_radians();
        let az = 20f64.to_radians();
        let below = vec![
            obs,
            hover(
                Vector3::new(az.cos() * el.cos(), az.sin() * el.cos(), el.sin()) * 1.5
                    + Vector3::new(0.0, 0.0, 1.0),
                0.0,
                &qp,
            ),
        ];
        let mut s3 = sensor(&IrConfig::default(), 2, 10.0);
        let ms = run(&mut s3, &below, 30);
        assert!(s3.stats().rotor_rays > 0, "{:?}", s3.stats());
        assert!(!ms.is_empty(), "still measured through the bottom station");
        // Straight under the body the top station is occluded.
        let under = vec![obs, hover(Vector3::new(0.05, 0.0, -1.0), 0.0, &qp)];
        let mut s4 = sensor(&IrConfig::default(), 2, 10.0);
        run(&mut s4, &under, 3);
        assert!(s4.stats().blocked_rays > 0);
    }

    #[test]
    fn a_dead_receiver_never_measures() {
        let qp = QuadrotorConfig::default();
        let mut cfg = IrConfig::default();
        cfg.geometry.faults.push(geometry::ReceiverFault {
            receiver: 0,
            dead: true,
            ..Default::default()
        });
        let states = vec![
            hover(Vector3::new(0.0, 0.0, 1.0), 0.0, &qp),
            hover(Vector3::new(1.5, 0.0, 1.07), 0.0, &qp),
        ];
        let mut s = sensor(&cfg, 2, 4.0);
        let mut healthy = sensor(&IrConfig::default(), 2, 4.0);
        // After ID acquisition (a few reports) the last report's samples are in the scratch.
        assert!(!run(&mut s, &states, 5).is_empty());
        assert!(!s.scratch.samples.iter().any(|x| x.receiver == 0));
        run(&mut healthy, &states, 5);
        assert!(
            healthy.scratch.samples.iter().any(|x| x.receiver == 0),
            "receiver 0 faces it"
        );
    }
}
#[cfg(test)]
mod timing {
    use super::*;
    use crate::rng::{Purpose, stream};
    #[test]
    #[ignore]
    fn time_reports() {
        let qp = QuadrotorConfig::default();
        let mut states = vec![];
        for k in 0..6 {
            let a = k as f64 * 60f64.to_radians();
            let mut s = QuadState::at_rest(
                Vector3::new(1.5 * a.cos(), 1.5 * a.sin(), 1.0),
                0.2 * k as f64,
            );
            s.rotor_omega = [400.0; 4];
            states.push(s);
        }
        let mut s = IrSensor::new(&IrConfig::default(), 4.0, 1000, &qp, 6);
        let mut rng = stream(1, 0, Purpose::RelativeSensor);
        let mut out = Vec::new();
        let cand = [1, 2, 3, 4, 5];
        let n = 20000;
        let mut nsamp = 0;
        let t0 = std::time::Instant::now();
        for k in 0..n {
            out.clear();
            s.measure(
                Capture::new(&states, 0, &cand, k as f64 * 0.012),
                &mut rng,
                &mut out,
            );
            nsamp += s.scratch.samples.len();
        }
        let dt = t0.elapsed().as_secs_f64();
        println!(
            "{:.2} us per report (5 nbrs); {:?}; last samples {} avg {}",
            dt / n as f64 * 1e6,
            s.stats(),
            s.scratch.samples.len(),
            nsamp / n
        );
    }
}
