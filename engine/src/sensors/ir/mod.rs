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
//! Obstacles of the course occlude the beacon-to-station rays through the shared
//! [`World`] (`with_world`), as for every relative sensor.
//!
//! Frames: everything is computed in the observer's body frame B_i, where the receivers are
//! fixed; the EKF's pose is then rotated into the flying frame L_i with the observer's roll and
//! pitch, as the thesis's tracker does with the IMU's φ, θ (L5895). The sensor is handed the
//! true states only, so it uses the true φ, θ: the AHRS bias of the auto-pilot (0.5° by default)
//! is not applied here, which is a small optimism (0.5° ≈ 1.3 cm at 1.5 m) [chosen].
//!
//! Cost (one report of one observer): for each neighbour, 4 beacons × 32 receivers incidence
//! tests (receivers facing away are dropped after one dot product), 8 beacon-to-station rays for
//! line of sight and propeller interference (the receivers of a station lie within 5 cm of its
//! centre, ≪ the ≥ 0.5 m ranges, so one ray per station stands for its receivers [chosen]),
//! noise only for RSS near or above the threshold, and ≤ ~24 scalar EKF updates. No allocation
//! after construction. Measured on the 6-UAV `s724_scenario1` run (≈ 41 RSS above the threshold
//! and ≈ 18 fused per observer–neighbour report): what remains is linear in those samples — the
//! receiver loop with its noise draws, the selection's incidence test under the estimate, and the
//! EKF's linearisation — plus the beacon–station rays' shape tests.
//!
//! Where the time goes (callgrind, 20 s of that run, v0.2.0: 834 M instructions for 29 970
//! observer–neighbour reports whose pose is used, i.e. ≈ 27.8 k per report all in): RSS
//! generation with its noise ≈ 8.6 k (RNG ≈ 1.7 k of it), the selection ≈ 4.6 k, the Eq 5.15
//! update ≈ 5.2 k, line of sight ≈ 1.3 k, the ID decoders ≈ 0.4 k, and the rest of the
//! simulation (physics, control, tracker, metrics) ≈ 6.9 k. The 2 GHz reference core already
//! runs this at ≈ 2.9 instructions per cycle (six times those instructions for the 120 s run in
//! 0.87 s; the VM has no hardware counters), so only fewer instructions make it faster: the
//! 200× real-time target for six UAVs (1.2 M vehicle-steps/s) needs ≈ 19 k per report, and no
//! stage alone holds the difference.

pub mod calibration;
pub mod channel;
pub mod geometry;
pub mod ids;
pub mod pose_ekf;
pub mod rss;

use super::{RelMeasurement, RelativeSensor};
use crate::dynamics::{QuadState, QuadrotorParams};
use crate::issue::ConfigIssue;
use crate::math::fmax;
use crate::rng::{ChaCha8Rng, Purpose, seek_pair_report, stream};
use crate::world::World;
use channel::ChannelConfig;
use geometry::{GeometryConfig, IrGeometry, QuadShape, ShadowCone, seg_point_dist2};
use ids::{CodeBook, IdDecoder, normal_cdf};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use pose_ekf::{EstimatorConfig, PoseEkf, RssSample, SelectionRule, Span};
use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};

/// Largest number of Gauss–Newton iterates of the iterated update that fits the first report
/// under each ψ_ij hypothesis at initialisation ([`PoseEkf::iterated_update`]). [chosen] 20:
/// from the Fig 5.15 guess the fit converges in well under that; the cap only bounds the work.
const INIT_MAX_ITERATIONS: usize = 20;
use rss::RssModel;
use serde::{Deserialize, Serialize};

/// Beacon-ID acquisition parameters (`sensor.ir.ids`, Appendix B).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IdConfig {
    /// Model the ID acquisition bit by bit (fuzzy bits, decoding); `false` = IDs known at once.
    pub enabled: bool,
    /// Fuzzy weight w of Eq B.1. [thesis] 0.5 (L12200).
    pub fuzzy_weight: f64,
    /// Probability of a false pulse in an empty slot (external IR, reflections) [-].
    /// [chosen] 0: a clean indoor channel; raise it to study ID robustness.
    pub false_pulse_prob: f64,
    /// A beacon undetected for this long loses its ID [s]. [chosen] 0.25 s (≈ 20 reports).
    pub lost_after_s: f64,
}

impl Default for IdConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            fuzzy_weight: 0.5,
            false_pulse_prob: 0.0,
            lost_after_s: 0.25,
        }
    }
}

/// The IR system's parameters (`sensor.ir`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IrConfig {
    /// Beacons, receivers, faults, UAV shapes.
    pub geometry: GeometryConfig,
    /// True f and g of every receiver. [thesis] one calibrated set for all receivers in
    /// simulation (L8265); values [chosen] (rss.rs).
    pub rss: RssModel,
    /// Detection threshold [RSS units]: smaller RSS are "no pulse" (App. B) and never
    /// measurements. [chosen] 200 = g(0.04): head-on detection to 5 m, and every receiver within
    /// 45° of a beacon detects it out to 4.2 m — the thesis's "≈ 4 m" (L9676).
    pub detection_threshold: f64,
    /// True RSS noise σ as a fraction of the RSS. [thesis] 0.02 (L9250).
    pub rss_noise_frac: f64,
    /// Largest RSS decay when the ray crosses one of the receiving UAV's rotor discs; each
    /// report draws the decay uniformly in [0, this]. [thesis] up to 30 % (L6421).
    pub propeller_decay_max: f64,
    /// Beacon anisotropy: intensity decay at 120° from the beacon heading, growing as
    /// (1 − cos φ)/1.5 [-]. [thesis] 15–20 % measured (L9228), ignored by the thesis's
    /// simulation (L8268); [chosen] 0 by default.
    pub beacon_anisotropy: f64,
    /// Line of sight: UAV bodies and arms occlude.
    pub line_of_sight: bool,
    /// TDMA channel and report timing.
    pub channel: ChannelConfig,
    /// Beacon-ID acquisition.
    pub ids: IdConfig,
    /// Pose extraction (EKF and selection).
    pub estimator: EstimatorConfig,
    /// Let the EKF believe the *true* geometry (perfect calibration of the faults) instead of
    /// the design. [chosen] false: faults stay unknown, as in the thesis's experiment.
    pub estimator_knows_faults: bool,
}

impl Default for IrConfig {
    fn default() -> Self {
        Self {
            geometry: GeometryConfig::default(),
            rss: RssModel::default(),
            detection_threshold: 200.0,
            rss_noise_frac: 0.02,
            propeller_decay_max: 0.3,
            beacon_anisotropy: 0.0,
            line_of_sight: true,
            channel: ChannelConfig::default(),
            ids: IdConfig::default(),
            estimator: EstimatorConfig::default(),
            estimator_knows_faults: false,
        }
    }
}

impl IrConfig {
    /// Semantic checks, keyed by the dotted key below `sensor.ir` (the caller places them
    /// under the section with [`ConfigIssue::under`]).
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut v = Vec::new();
        let mut bad = |k: &str, e: &str, f: String| {
            v.push(ConfigIssue::new(k, e, f));
        };
        let pos = |x: f64| x.is_finite() && x > 0.0;
        let frac = |x: f64| x.is_finite() && (0.0..=1.0).contains(&x);
        if !pos(self.detection_threshold) {
            bad(
                "detection_threshold",
                "an RSS > 0",
                self.detection_threshold.to_string(),
            );
        }
        if !(self.rss_noise_frac.is_finite() && (0.0..=0.5).contains(&self.rss_noise_frac)) {
            bad(
                "rss_noise_frac",
                "a fraction in 0..=0.5",
                self.rss_noise_frac.to_string(),
            );
        }
        if !frac(self.propeller_decay_max) {
            bad(
                "propeller_decay_max",
                "a fraction in 0..=1",
                self.propeller_decay_max.to_string(),
            );
        }
        if !frac(self.beacon_anisotropy) {
            bad(
                "beacon_anisotropy",
                "a fraction in 0..=1",
                self.beacon_anisotropy.to_string(),
            );
        }
        let g = IrGeometry::design(&self.geometry, 0.17, &self.rss);
        let nb = g.beacons.len();
        if nb == 0 || nb > 8 {
            bad("geometry.beacons", "1..=8 beacons", nb.to_string());
        }
        if g.receivers.len() < 3 || g.receivers.len() > 255 {
            bad(
                "geometry",
                "3..=255 receivers",
                g.receivers.len().to_string(),
            );
        }
        for (k, f) in self.geometry.faults.iter().enumerate() {
            if f.receiver >= g.receivers.len() {
                bad(
                    &format!("geometry.faults[{k}].receiver"),
                    &format!("a receiver index below {}", g.receivers.len()),
                    f.receiver.to_string(),
                );
            }
            if !(f.rss_factor.is_finite() && f.rss_factor > 0.0) {
                bad(
                    &format!("geometry.faults[{k}].rss_factor"),
                    "a factor > 0",
                    f.rss_factor.to_string(),
                );
            }
        }
        for (k, s) in self.geometry.stations.iter().enumerate() {
            if s.sections == 0 || s.elevations_deg.is_empty() || !pos(s.radius_m) {
                bad(
                    &format!("geometry.stations[{k}]"),
                    "sections ≥ 1, at least one elevation, radius_m > 0",
                    format!(
                        "sections {}, {} elevations, radius {}",
                        s.sections,
                        s.elevations_deg.len(),
                        s.radius_m
                    ),
                );
            }
        }
        let c = &self.channel;
        if (c.slots as usize) < 4 * nb.max(1) {
            bad(
                "channel.slots",
                &format!(
                    "at least {} slots (own + one neighbour marker, 2 slots per beacon)",
                    4 * nb.max(1)
                ),
                c.slots.to_string(),
            );
        }
        if c.periods_per_report == 0 {
            bad("channel.periods_per_report", "an integer ≥ 1", "0".into());
        }
        if !pos(c.slot_us) {
            bad(
                "channel.slot_us",
                "a slot length > 0 µs",
                c.slot_us.to_string(),
            );
        }
        if !(c.latency_s.is_finite() && (0.0..=1.0).contains(&c.latency_s)) {
            bad(
                "channel.latency_s",
                "a latency in 0..=1 s",
                c.latency_s.to_string(),
            );
        }
        if !(self.ids.fuzzy_weight.is_finite() && (0.0..1.0).contains(&self.ids.fuzzy_weight)) {
            bad(
                "ids.fuzzy_weight",
                "a weight in [0, 1)",
                self.ids.fuzzy_weight.to_string(),
            );
        }
        if !frac(self.ids.false_pulse_prob) {
            bad(
                "ids.false_pulse_prob",
                "a probability in 0..=1",
                self.ids.false_pulse_prob.to_string(),
            );
        }
        if !pos(self.ids.lost_after_s) {
            bad(
                "ids.lost_after_s",
                "a time > 0 s",
                self.ids.lost_after_s.to_string(),
            );
        }
        let e = &self.estimator;
        for (k, x) in [
            ("estimator.max_rel_speed_mps", e.max_rel_speed_mps),
            ("estimator.max_rel_yaw_rate_dps", e.max_rel_yaw_rate_dps),
            ("estimator.rss_noise_frac", e.rss_noise_frac),
            ("estimator.reinit_after_s", e.reinit_after_s),
        ] {
            if !pos(x) {
                bad(k, "a value > 0", x.to_string());
            }
        }
        if !(e.max_incidence_deg.is_finite()
            && e.max_incidence_deg > 0.0
            && e.max_incidence_deg <= 90.0)
        {
            bad(
                "estimator.max_incidence_deg",
                "an angle in (0, 90] degrees",
                e.max_incidence_deg.to_string(),
            );
        }
        if e.per_beacon == 0 {
            bad("estimator.per_beacon", "an integer ≥ 1", "0".into());
        }
        if !(1..=3).contains(&e.independent_headings) {
            bad(
                "estimator.independent_headings",
                "1, 2 or 3",
                e.independent_headings.to_string(),
            );
        }
        v
    }
}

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
    /// Markers in range but beyond the slot capacity.
    pub over_capacity: u64,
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

/// One report's pose extraction on `ekf` (MODEL §6, thesis L5805–5850): the selection rules at
/// the current estimate, then the Eq 5.15 updates. Returns (RSS fused, mask of beacons used).
fn select_and_update(
    ekf: &mut PoseEkf,
    belief: &IrGeometry,
    est: &EstimatorConfig,
    rule: &SelectionRule,
    samples: &[RssSample],
    keys: &mut Vec<pose_ekf::SortKey>,
    sel: &mut Vec<u16>,
) -> (u32, u32) {
    // Selection and update linearise at the same predicted estimate: one table of beacon
    // positions (one sin_cos) serves both.
    let at = ekf.beacons_at(belief);
    ekf.select_with(belief, rule, samples, &at, keys, sel);
    ekf.update_all_at(
        belief,
        samples,
        sel,
        est.rss_noise_frac,
        est.relinearize_reports,
        &at,
    )
}

/// Fig 5.15's initialisation on the first report after `ekf.initialise` placed the marker from
/// its strongest RSS (of beacon `beacon`). Fig 5.15 guesses ψ_ij from "the strongest beacon
/// faces the observer"; on the 90°-symmetric marker a wrong guess is a mirrored minimum the EKF
/// keeps (whole static dwells 180° off). Each quarter-turn about the strongest beacon is a
/// hypothesis; each is fitted to the whole report by the iterated update from the Fig 5.15 prior
/// P = I, and the one whose fit explains the report best (lowest mean squared relative RSS
/// residual; at the 2.6 m, 15° pose where the guess had failed, the mirrored fit leaves 12 %
/// r.m.s., the right one 1.6 %, as the 2 % noise) becomes the filter, with its IEKF posterior
/// covariance: the report is fused once, not again. Only the sensor's own RSS enter. Falls back
/// to Fig 5.15's guess with one ordinary update if no fit converges. Returns (RSS fused, mask of
/// beacons used).
fn start_from_quarter_turns(
    ekf: &mut PoseEkf,
    belief: &IrGeometry,
    est: &EstimatorConfig,
    samples: &[RssSample],
    beacon: u8,
    keys: &mut Vec<pose_ekf::SortKey>,
    sel: &mut Vec<u16>,
) -> (u32, u32) {
    let base = *ekf;
    let mut best: Option<(f64, PoseEkf, (u32, u32))> = None;
    for q in 0..4 {
        let mut c = base;
        c.x = base.turned_about_beacon(belief, beacon, std::f64::consts::FRAC_PI_2 * q as f64);
        let used = c.iterated_update(belief, est, samples, INIT_MAX_ITERATIONS, keys, sel);
        if used.0 == 0 {
            continue;
        }
        let cost = c.residual(belief, samples, sel) / sel.len().max(1) as f64;
        if best.is_none_or(|b| cost < b.0) {
            best = Some((cost, c, used));
        }
    }
    match best {
        Some((_, c, used)) => {
            ekf.x = c.x;
            ekf.p = c.p;
            used
        }
        None => select_and_update(
            ekf,
            belief,
            est,
            &SelectionRule::new(est),
            samples,
            keys,
            sel,
        ),
    }
}

/// Scratch of one report (reused).
#[derive(Clone, Debug, Default)]
struct Scratch {
    in_range: Vec<usize>,
    occluders: Vec<usize>,
    samples: Vec<RssSample>,
    keys: Vec<pose_ekf::SortKey>,
    sel: Vec<u16>,
    /// The observer's station points in the world frame (one report).
    ps_w: Vec<Vector3<f64>>,
    /// The same points in the current neighbour's body frame B_j (one pair).
    ps_j: Vec<Vector3<f64>>,
}

/// Lanes of one [`RxLanes`] block.
const LANES: usize = 4;

/// What the RSS generation reads of up to [`LANES`] live true receivers of one station, laid
/// out by component (the full [`geometry::Receiver`] carries its whole gain curve, ~350 bytes,
/// only needed for the receivers that clear the energy cut). The Eq 5.11 energy of a beacon at
/// all lanes is one straight-line block of arithmetic with no branch, which the compiler turns
/// into packed divisions and square roots: the division and the two roots per receiver were
/// the longest dependency chain of a report. Unused lanes have a zero heading (energy 0, never
/// a sample).
#[derive(Clone, Copy, Debug, Default)]
struct RxLanes {
    px: [f64; LANES],
    py: [f64; LANES],
    pz: [f64; LANES],
    hx: [f64; LANES],
    hy: [f64; LANES],
    hz: [f64; LANES],
    alpha: [f64; LANES],
    beta: [f64; LANES],
    /// See `IrSensor::lanes`.
    e_skip: [f64; LANES],
    /// True receiver index of each lane.
    rx: [u8; LANES],
}

impl RxLanes {
    /// The blocks of station `s`'s live receivers of `truth`, for thresholds at `thr` (RSS).
    fn of_station(truth: &IrGeometry, s: usize, thr: f64) -> Vec<Self> {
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
    /// zero from behind, as [`rss::Absorption::f`]. `None` when no lane faces the beacon (about
    /// a third of the blocks: two sections of the eight), before any division or root.
    #[inline(always)]
    fn energy(&self, pb: &Vector3<f64>, gain: f64) -> Option<([f64; LANES], [f64; LANES])> {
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
    capacity: usize,
    period_steps: u64,
    report_period_s: f64,
    /// Time between two captures, `period_steps` physics steps: a capture's index
    /// `t / capture_period_s` numbers its noise window ([`crate::rng::seek_pair_report`]). (The
    /// report period itself can be shorter than the capture period when the physics rate is
    /// coarse, and two captures would then share a window.)
    capture_period_s: f64,
    max_range_m: f64,
    ids: IdConfig,
    book: &'static CodeBook,
    est: EstimatorConfig,
    /// `est`'s selection numbers.
    rule: SelectionRule,
    /// Per observer: neighbour slots (capacity + 2, allocated once).
    slots: Vec<Vec<PairState>>,
    world: World,
    /// Indices of the *live* true receivers of each station (a ray's receivers are visited
    /// directly; a dead receiver measures nothing, so it is not visited at all).
    station_rx: Vec<Vec<u8>>,
    /// Per true station: its live receivers' position, heading, f, and the energy below which
    /// their RSS cannot clear the threshold even with +6σ of noise (g is not evaluated below
    /// it), in blocks of [`LANES`].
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

/// Own-body clearance of station `st`: a ray from the station centre `c` that leaves towards
/// the body's side (down from a station facing up) with horizontal run `h` and drop `|v_z|`
/// cannot touch the body or the arms when `h² > k v_z²`, with
/// `k = max(((bound_r + ρ) / (z_c − z_hi))², ((body_r + ρ) / (z_c − body_r))²)` (ρ = |c_xy|, z
/// measured towards the facing side, z_hi the top of the arm slab): such a ray reaches the
/// arm slab more than `bound_r` and the height `body_r` more than `body_r` horizontally from
/// the body axis, so it stays outside both the arms' bounding cylinder and the body sphere —
/// exactly the cases where [`QuadShape::blocks`] returns false. It only skips that test (the
/// answer is the same); a 1e-6 relative margin keeps rays at the boundary on the exact test.
/// ∞ (never shallow) when the station does not stand clear of the body on its facing side.
fn own_clearance(shape: &QuadShape, st: &geometry::Station) -> f64 {
    let (z, top) = if st.facing > 0.0 {
        (st.centre_b.z, shape.arm_slab.1)
    } else if st.facing < 0.0 {
        (-st.centre_b.z, -shape.arm_slab.0)
    } else {
        return f64::INFINITY;
    };
    let rho = st.centre_b.xy().norm();
    if !(z > top && z > shape.body_r) {
        return f64::INFINITY;
    }
    let k_arms = ((shape.bound_r + rho) / (z - top)).powi(2);
    let k_body = ((shape.body_r + rho) / (z - shape.body_r)).powi(2);
    k_arms.max(k_body) * (1.0 + 1e-6)
}

impl IrSensor {
    /// From the scenario's `sensor.ir`, the common range cap `sensor.max_range_m`, the physics
    /// rate, the platform (arm length, rotor hubs) and the number of UAVs.
    pub fn new(
        cfg: &IrConfig,
        max_range_cap_m: f64,
        physics_hz: u32,
        quad: &QuadrotorParams,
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
        let capacity = cfg.channel.capacity(nb);
        let ids = vec![IdDecoder::new(0); nb];
        let slot = PairState {
            target: usize::MAX,
            last_seen_s: f64::NEG_INFINITY,
            ekf: PoseEkf::default(),
            ids,
            used: false,
        };
        let n_slots = capacity.min(n_uav.saturating_sub(1)) + 2;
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
            capacity,
            period_steps: cfg.channel.period_steps(physics_hz),
            report_period_s: cfg.channel.report_period_s(),
            capture_period_s: cfg.channel.period_steps(physics_hz) as f64 / physics_hz as f64,
            channel: cfg.channel.clone(),
            max_range_m: phys.min(max_range_cap_m),
            ids: cfg.ids.clone(),
            book: CodeBook::default_book(),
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
                occluders: Vec::with_capacity(n_uav),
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
        self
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
        self.stats
    }
    /// Report rate [Hz] (Eq 5.19).
    pub fn report_rate_hz(&self) -> f64 {
        self.channel.report_rate_hz()
    }
    /// Slot capacity (neighbour markers per observer).
    pub fn capacity(&self) -> usize {
        self.capacity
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
        (j * self.truth.beacons.len() + m) % self.book.seqs.len()
    }

    /// Whether the ray from beacon position `pb` (B_i) of marker j to station point `ps` (B_i)
    /// is blocked by i's or j's body, another UAV or an obstacle. `m` is the beacon (of the truth);
    /// `ps_w` and `ps_j` are the station point in the world frame and in B_j
    /// ([`Self::station_points`]), which depend on the station only, not on the beacon.
    #[allow(clippy::too_many_arguments)]
    fn blocked(
        &self,
        states: &[QuadState],
        i: usize,
        occluders: &[usize],
        pb: &Vector3<f64>,
        station: usize,
        ps_w: &Vector3<f64>,
        ps_j: &Vector3<f64>,
        m: usize,
    ) -> bool {
        let st = &self.truth.stations[station];
        let ps = &st.centre_b;
        // Own body: all of it lies on the other side of a station from where it faces, so a
        // ray arriving from the facing side cannot touch it; nor can a ray arriving from the
        // other side at a shallow slope (`own_clearance`: one comparison, no division).
        if (pb.z - ps.z) * st.facing < 0.0 || st.facing == 0.0 {
            let v = pb - ps;
            let shallow = v.x * v.x + v.y * v.y > self.own_clear[station] * (v.z * v.z);
            if !shallow && self.shape.blocks(pb, ps) {
                return true;
            }
        }
        let si = &states[i];
        // Target's body, in B_j: a ray leaving outward from the arm tip cannot re-enter it,
        // nor can one leaving outside the beacon's shadow cone (about half of the inward ones);
        // the rest meet the beacon's own arm first when they meet an arm.
        let beacon = &self.truth.beacons[m];
        let dir = ps_j - beacon.pos_b;
        if dir.x * beacon.heading_b.x + dir.y * beacon.heading_b.y < 0.0
            && !self.target_cone[m].clears(&dir)
            && self.shape.blocks_from_arm(&beacon.pos_b, ps_j, m % 4)
        {
            return true;
        }
        if occluders.is_empty() && self.world.is_empty() {
            return false;
        }
        let pb_w = si.pos_w + si.q_wb * pb;
        for &k in occluders {
            if self.occluder_blocks(&states[k], &pb_w, ps_w) {
                return true;
            }
        }
        !self.world.is_empty() && self.world.blocked(&pb_w, ps_w)
    }

    /// Whether UAV `sk`'s body or arms block the ray `[pb_w, ps_w]` (world frame).
    ///
    /// Its shapes lie within `bound_r` of its centre, and a distance does not change with the
    /// frame: a ray passing farther than that in the world frame is rejected by
    /// [`QuadShape::blocks`]' first test in B_k, so neither point is rotated into B_k (most
    /// rays pass an occluder candidate at a distance). The 1e-6 relative margin covers the
    /// rounding of the two frames.
    #[inline]
    fn occluder_blocks(&self, sk: &QuadState, pb_w: &Vector3<f64>, ps_w: &Vector3<f64>) -> bool {
        let reach2 = self.shape.bound_r * self.shape.bound_r * (1.0 + 1e-6);
        if seg_point_dist2(pb_w, ps_w, &sk.pos_w) > reach2 {
            return false;
        }
        let a = sk.q_wb.inverse_transform_vector(&(pb_w - sk.pos_w));
        let b = sk.q_wb.inverse_transform_vector(&(ps_w - sk.pos_w));
        self.shape.blocks(&a, &b)
    }

    /// Station point `ps` (B_i) in the world frame and in B_j, for [`Self::blocked`].
    #[inline]
    fn station_points(
        si: &QuadState,
        sj: &QuadState,
        ps: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let ps_w = si.pos_w + si.q_wb * ps;
        (ps_w, Self::station_in_j(sj, &ps_w))
    }

    /// World point `ps_w` in B_j.
    #[inline]
    fn station_in_j(sj: &QuadState, ps_w: &Vector3<f64>) -> Vector3<f64> {
        sj.q_wb.inverse_transform_vector(&(ps_w - sj.pos_w))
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

    /// UAVs other than i, j that could stand between them.
    fn collect_occluders(&mut self, states: &[QuadState], i: usize, j: usize) {
        self.scratch.occluders.clear();
        if !self.los {
            return;
        }
        let margin = self.shape.bound_r + 0.15;
        for (k, sk) in states.iter().enumerate() {
            if k != i
                && k != j
                && seg_point_dist2(&states[i].pos_w, &states[j].pos_w, &sk.pos_w) < margin * margin
            {
                self.scratch.occluders.push(k);
            }
        }
    }

    /// Noise-free check of L5790's minimal set in truth: at least three receivers with
    /// linearly independent headings see a beacon of j above the threshold, within 72°, with
    /// line of sight.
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
    fn detectable(&self, states: &[QuadState], i: usize, j: usize) -> bool {
        if i == j {
            return false;
        }
        let pi = states[i].pos_w;
        let r2 = self.max_range_m * self.max_range_m;
        if (states[j].pos_w - pi).norm_squared() > r2 {
            return false;
        }
        let in_range = (0..states.len())
            .filter(|&k| k != i && k != j && (states[k].pos_w - pi).norm_squared() <= r2);
        if !channel::within_capacity(j, self.capacity, in_range) {
            return false;
        }
        let margin = self.shape.bound_r + 0.15;
        // At most a handful of UAVs can stand between two others; a fixed array avoids allocating.
        let mut occ = [0usize; 8];
        let mut n_occ = 0;
        if self.los {
            for (k, sk) in states.iter().enumerate() {
                if k != i
                    && k != j
                    && n_occ < occ.len()
                    && seg_point_dist2(&pi, &states[j].pos_w, &sk.pos_w) < margin * margin
                {
                    occ[n_occ] = k;
                    n_occ += 1;
                }
            }
        }
        self.geometric_detect(states, i, j, &occ[..n_occ])
    }

    fn period_steps(&self) -> u64 {
        self.period_steps
    }

    fn max_range_m(&self) -> f64 {
        self.max_range_m
    }

    fn delay_s(&self) -> f64 {
        self.channel.latency_s
    }

    fn measure<R: Rng>(
        &mut self,
        states: &[QuadState],
        i: usize,
        candidates: &[usize],
        t_s: f64,
        _rng: &mut R,
        out: &mut Vec<RelMeasurement>,
    ) {
        self.stats.reports += 1;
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
        if in_range.len() > self.capacity {
            self.stats.over_capacity += (in_range.len() - self.capacity) as u64;
            in_range.truncate(self.capacity);
        }
        // Emitter bit position of this report in every beacon's 24-bit sequence (global time).
        let report_idx = (t_s / self.report_period_s).round() as u64;
        let capture_idx = self.capture_index(t_s);
        let mut noise = self
            .noise
            .take()
            .expect("the noise stream is back after each report");
        let n_bits = self.channel.periods_per_report;
        let tx_pos = ((report_idx * n_bits as u64) % ids::SEQ_BITS as u64) as u32;
        let (phi, theta, _) = si.q_wb.euler_angles();
        let q_lb = UnitQuaternion::from_euler_angles(phi, theta, 0.0);
        let rotor_on = si.rotor_omega.iter().any(|w| *w > ROTOR_SPINNING_RADS);
        let nb = self.truth.beacons.len();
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
        for &j in &in_range {
            // A marker whose pose nobody uses still holds its slot (`in_range`) and still
            // occludes (`collect_occluders` looks at every UAV); nothing else of it matters.
            if !self.consumed(i, j) {
                continue;
            }
            seek_pair_report(&mut noise, i, j, capture_idx);
            let rng = &mut noise;
            let sj = &states[j];
            self.collect_occluders(states, i, j);
            let occluders = std::mem::take(&mut self.scratch.occluders);
            let mut samples = std::mem::take(&mut self.scratch.samples);
            samples.clear();
            // ... and in B_j they are the same for all of j's beacons.
            ps_j.clear();
            ps_j.extend(ps_w.iter().map(|p| Self::station_in_j(&sj, p)));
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
                        && self.blocked(states, i, &occluders, &pb, s, &ps_w[s], &ps_j[s], m)
                    {
                        self.stats.blocked_rays += 1;
                        continue;
                    }
                    let mut gain = b.gain * self.anisotropy(&hb, &(st.centre_b - pb));
                    if rotor_on
                        && self.prop_decay > 0.0
                        && self.shape.crosses_rotor(&pb, &st.centre_b)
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
            self.stats.samples += samples.len() as u64;
            // Neighbour slot: the existing one, else a free one, else the stalest.
            let slots = &mut self.slots[i];
            let k = match slots.iter().position(|s| s.used && s.target == j) {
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
            };
            // Beacon IDs (Appendix B): which beacon each slot's RSS belong to.
            let mut map = [None::<u8>; 8];
            let mut codes = [0usize; 8];
            for (m, c) in codes.iter_mut().enumerate().take(nb) {
                *c = self.beacon_code(j, m);
            }
            {
                let sl = &mut self.slots[i][k];
                for m in 0..nb {
                    let s = strongest[m];
                    let detected = s >= self.threshold;
                    if !self.ids.enabled {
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
                    let id = sl.ids[m].report(
                        self.book,
                        self.book.seqs[codes[m]],
                        tx_pos,
                        n_bits,
                        p_miss,
                        self.ids.false_pulse_prob,
                        self.ids.fuzzy_weight as f32,
                        detected,
                        t_s,
                        self.ids.lost_after_s,
                        rng,
                    );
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
            }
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
            let sl = &mut self.slots[i][k];
            if !samples.is_empty() {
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
                            &samples,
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
                            &samples,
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
                    let cov_l =
                        rot.matrix() * cov_b * rot.matrix().transpose() + Matrix3::identity() * fl;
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

    fn hover(p: Vector3<f64>, psi: f64, qp: &QuadrotorParams) -> QuadState {
        let mut s = QuadState::at_rest(p, psi);
        s.rotor_omega = [qp.hover_omega_rads(); 4];
        s
    }

    fn sensor(cfg: &IrConfig, n: usize, cap_m: f64) -> IrSensor {
        IrSensor::new(cfg, cap_m, 1000, &QuadrotorParams::default(), n)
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
                states,
                0,
                &cand,
                k as f64 * s.report_period_s,
                &mut rng,
                &mut out,
            );
            all.extend(out.iter().map(|m| (k, *m)));
        }
        all
    }

    #[test]
    fn occluder_prefilter_agrees_with_the_body_frame_test() {
        let s = sensor(&IrConfig::default(), 3, 10.0);
        let mut rng = stream(11, 0, Purpose::RelativeSensor);
        let (mut near, mut hit, mut far) = (0, 0, 0);
        for _ in 0..50_000 {
            // An occluder tilted up to ~20° at a random place of a course, and a ray from a
            // point about 1.5 m away passing it at up to 0.4 m.
            let mut u = || rng.random::<f64>() - 0.5;
            let pos = Vector3::new(40.0 * u(), 40.0 * u(), 5.0 + 4.0 * u());
            let q = UnitQuaternion::from_euler_angles(0.7 * u(), 0.7 * u(), 7.0 * u());
            let mut sk = QuadState::at_rest(pos, 0.0);
            sk.q_wb = q;
            let dir = Vector3::new(u(), u(), 0.3 * u()).normalize();
            let side = Vector3::new(u(), u(), u()) * 0.8;
            let pb_w = pos - dir * (0.3 + 1.5 * (u() + 0.5)) + side;
            let ps_w = pos + dir * (0.3 + 1.5 * (u() + 0.5)) + side * (u() + 0.5);
            let a = q.inverse_transform_vector(&(pb_w - pos));
            let b = q.inverse_transform_vector(&(ps_w - pos));
            let exact = s.shape.blocks(&a, &b);
            assert_eq!(s.occluder_blocks(&sk, &pb_w, &ps_w), exact);
            let d2 = seg_point_dist2(&pb_w, &ps_w, &pos);
            if d2 > s.shape.bound_r * s.shape.bound_r * (1.0 + 1e-6) {
                far += 1;
            } else if exact {
                hit += 1;
            } else {
                near += 1;
            }
        }
        assert!(
            far > 10_000 && hit > 1_000 && near > 1_000,
            "{far} far, {hit} hit, {near} near"
        );
    }

    #[test]
    fn static_pair_is_measured_accurately_after_id_acquisition() {
        let qp = QuadrotorParams::default();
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
        assert!(s.detectable(&states, 0, 1));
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

    #[test]
    fn markers_beyond_the_slot_capacity_are_not_measured() {
        let qp = QuadrotorParams::default();
        let mut states = vec![hover(Vector3::new(0.0, 0.0, 1.0), 0.0, &qp)];
        for k in 0..9 {
            let a = k as f64 * 40f64.to_radians();
            states.push(hover(
                Vector3::new(2.0 * a.cos(), 2.0 * a.sin(), 1.0),
                0.0,
                &qp,
            ));
        }
        let mut s = sensor(&IrConfig::default(), states.len(), 4.0);
        let ms = run(&mut s, &states, 20);
        let mut seen: Vec<usize> = ms.iter().map(|(_, m)| m.target).collect();
        seen.sort_unstable();
        seen.dedup();
        assert_eq!(seen, vec![1, 2, 3, 4, 5, 6], "six neighbours, lowest IDs");
        assert!(!s.detectable(&states, 0, 8) && s.detectable(&states, 0, 6));
        assert!(s.stats().over_capacity > 0);
    }

    #[test]
    fn unused_markers_are_skipped_without_changing_the_used_ones() {
        let qp = QuadrotorParams::default();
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
                &QuadrotorParams::default(),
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

    #[test]
    fn range_obstacles_and_rotor_discs_shape_what_is_seen() {
        let qp = QuadrotorParams::default();
        let obs = hover(Vector3::new(0.0, 0.0, 1.0), 0.0, &qp);
        let far = vec![obs, hover(Vector3::new(5.5, 0.0, 1.0), 0.0, &qp)];
        let s = sensor(&IrConfig::default(), 2, 10.0);
        assert!(
            s.max_range_m() > 4.0 && s.max_range_m() < 6.0,
            "{}",
            s.max_range_m()
        );
        assert!(!s.detectable(&far, 0, 1), "beyond the physical range");
        let mid = vec![obs, hover(Vector3::new(3.5, 0.0, 1.0), 0.0, &qp)];
        assert!(s.detectable(&mid, 0, 1), "3.5 m is within range");
        // A wall-like obstacle between them hides the marker.
        let wall = crate::world::Obstacle::Wall {
            from: [1.7, -2.0],
            to: [1.7, 2.0],
            thickness_m: 0.1,
            height_m: 3.0,
        };
        let mut s2 = sensor(&IrConfig::default(), 2, 10.0).with_world(World::new(&[wall], &[]));
        assert!(!s2.detectable(&mid, 0, 1));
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
        let qp = QuadrotorParams::default();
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

    #[test]
    fn config_issues_name_the_key() {
        let mut c = IrConfig::default();
        c.detection_threshold = -1.0;
        c.geometry.faults.push(geometry::ReceiverFault {
            receiver: 99,
            ..Default::default()
        });
        let keys: Vec<String> = c
            .issues()
            .into_iter()
            .map(|x| x.under("sensor.ir").key)
            .collect();
        assert!(keys.contains(&"sensor.ir.detection_threshold".to_string()));
        assert!(keys.contains(&"sensor.ir.geometry.faults[0].receiver".to_string()));
        assert!(IrConfig::default().issues().is_empty());
    }
}
#[cfg(test)]
mod timing {
    use super::*;
    use crate::rng::{Purpose, stream};
    #[test]
    #[ignore]
    fn time_reports() {
        let qp = QuadrotorParams::default();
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
            s.measure(&states, 0, &cand, k as f64 * 0.012, &mut rng, &mut out);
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
