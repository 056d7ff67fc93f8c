//! The IR system's parameters, the `sensor.ir` section of a scenario (thesis §5.1.2, MODEL §6),
//! with their semantic checks: the whole section ([`IrConfig`]), beacon-ID acquisition
//! ([`IdConfig`], Appendix B) and pose extraction ([`EstimatorConfig`], Eqs 5.13–5.15 and the
//! §5.1.2.2 selection (L5805–5850), shared by `pose_ekf` and `selection`). The geometry's and the
//! channel's own parameters live beside their models (`geometry.rs`, `channel.rs`), the RSS curves
//! in `rss`.

use super::channel::ChannelConfig;
use super::geometry::{GeometryConfig, IrGeometry};
use super::rss::RssModel;
use crate::auto::OrAuto;
use crate::issue::ConfigIssue;
use serde::{Deserialize, Serialize};

/// Beacon-ID acquisition parameters (`sensor.ir.ids`, Appendix B).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IdConfig {
    /// Model the ID acquisition bit by bit (fuzzy bits, decoding); `false` = IDs known at once.
    pub enabled: bool,
    /// Fuzzy weight w of Eq B.1. \[thesis\] 0.5 (L12156).
    pub fuzzy_weight: f64,
    /// Probability of a false pulse in an empty slot (external IR, reflections) [-].
    /// \[chosen\] 0: a clean indoor channel; raise it to study ID robustness.
    pub false_pulse_prob: f64,
    /// A beacon undetected for this long loses its ID \[s\]. \[chosen\] 0.25 s (≈ 20 reports).
    pub lost_after_s: f64,
    /// Smallest pairwise Hamming distance of the code book under every rotation [-]. \[thesis\]
    /// 5 (L12190), which admits only 18 of the 32 codes (`ids.rs`); \[chosen\] 4: 32 codes.
    /// Books at 1–2 hold up to 351 codes, at 3–4 up to 169, at 5 18.
    /// `"auto"` (the default): the largest distance up to 4 whose book holds `codes`.
    /// Domain: 1..=`ids::SEQ_BITS`, or `"auto"`.
    pub d_min: OrAuto<u32>,
    /// Codes in the book [-]: the markers share them out in sets of one code per beacon
    /// ("colours", ⌊codes / beacons⌋ of them, at most 64), each set reused only beyond two hops
    /// of interference (`mac.rs`). \[thesis\] 32 (L12190): 8 colours for 4 beacons, so formations
    /// of up to 8 keep the thesis's a-priori one-code-per-beacon book. Dense formations need
    /// more (a receiver can hear ~36 markers in a 1.7 m lattice): at most 169 at d_min 4.
    /// `"auto"` (the default): sized at load for the markers one receiver hears at the desired
    /// shape (`sim::resolve_auto`) — the thesis's 32 while its 8 colours suffice (every
    /// formation of the thesis), else one colour per marker heard (at most 64) — only when
    /// `channel.slots = "auto"` too: a fixed channel keeps the thesis's book, and an undersized
    /// one gets its note. Domain: beacons..=the book's size at `d_min`, or `"auto"`.
    pub codes: OrAuto<usize>,
}

impl IdConfig {
    /// The book's size (the thesis's 32 while `"auto"` is not yet resolved).
    pub fn codes_n(&self) -> usize {
        self.codes.or(super::ids::BOOK_CODES)
    }

    /// The book's distance (the default 4 while `"auto"` is not yet resolved).
    pub fn d_min_n(&self) -> u32 {
        self.d_min.or(super::ids::DEFAULT_D_MIN)
    }

    /// The largest distance up to the default `DEFAULT_D_MIN` whose book holds `codes` codes
    /// (1 when none does; `id_issues` then refuses the size).
    pub fn d_min_for(codes: usize) -> u32 {
        (1..=super::ids::DEFAULT_D_MIN)
            .rev()
            .find(|&d| super::ids::CodeBook::book_of(d, 4096).seqs.len() >= codes)
            .unwrap_or(1)
    }
}

impl Default for IdConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            fuzzy_weight: 0.5,
            false_pulse_prob: 0.0,
            lost_after_s: 0.25,
            d_min: OrAuto::Auto,
            codes: OrAuto::Auto,
        }
    }
}

/// The IR system's parameters (`sensor.ir`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IrConfig {
    /// Beacons, receivers, faults, UAV shapes.
    pub geometry: GeometryConfig,
    /// True f and g of every receiver. \[thesis\] one calibrated set for all receivers in
    /// simulation (§6.2.1, L8262–8264); values \[chosen\] (rss.rs).
    pub rss: RssModel,
    /// Detection threshold [RSS units]: smaller RSS are "no pulse" (App. B) and never
    /// measurements. \[chosen\] 200 = g(0.04): head-on detection to 5 m, and every receiver within
    /// 45° of a beacon detects it out to 4.2 m — the thesis's "≈ 4 m" (§7.1.2.2, L9593).
    pub detection_threshold: f64,
    /// True RSS noise σ as a fraction of the RSS. \[thesis\] 0.02 (§7.1.2.1, L9242).
    pub rss_noise_frac: f64,
    /// Largest RSS decay when the ray crosses one of the receiving UAV's rotor discs; each
    /// report draws the decay uniformly in [0, this]. \[thesis\] up to 30 % (§5.1.2.5, L6421).
    pub propeller_decay_max: f64,
    /// Beacon anisotropy: intensity decay at 120° from the beacon heading, growing as
    /// (1 − cos φ)/1.5 [-]. \[thesis\] 15–20 % measured (§7.1.2.1, L9228; §5.1.2.5, L6486), ignored
    /// by the thesis's simulation (§6.2.1, L8270); \[chosen\] 0 by default.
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
    /// the design. \[chosen\] false: faults stay unknown, as in the thesis's experiment.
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
    /// The check of `ids.d_min` and `ids.codes` (keys below `sensor.ir`): the code book at that
    /// distance must hold `codes` codes, at least one per beacon (Appendix B: beacon IDs are
    /// the book's indices).
    pub fn id_issues(&self) -> Vec<ConfigIssue> {
        // An "auto" distance takes the largest that holds the book (checked below as resolved);
        // an "auto" book is sized within the book at its distance, so only fixed sizes are
        // checked against it.
        let d = match self.ids.d_min {
            OrAuto::Fixed(d) => d,
            OrAuto::Auto => IdConfig::d_min_for(self.ids.codes_n()),
        };
        if d == 0 || d > super::ids::SEQ_BITS {
            return vec![ConfigIssue::new(
                "ids.d_min",
                format!("a code distance in 1..={}", super::ids::SEQ_BITS),
                d.to_string(),
            )];
        }
        let nb = IrGeometry::design(&self.geometry, 0.17, &self.rss)
            .beacons
            .len()
            .max(1);
        let have = super::ids::CodeBook::book_of(d, 4096).seqs.len();
        // An "auto" book takes at most what the book holds: it must hold one code per beacon.
        let want = self
            .ids
            .codes
            .fixed()
            .unwrap_or(nb.max(have.min(super::ids::BOOK_CODES)));
        if want < nb || want > have {
            return vec![ConfigIssue::new(
                "ids.codes",
                format!(
                    "a book size in {nb}..={have} (one code per beacon at least; d_min {d} admits \
                     {have})"
                ),
                want.to_string(),
            )];
        }
        Vec::new()
    }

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
        let geometry = self.geometry.issues();
        let sound = geometry.is_empty();
        let mut more: Vec<ConfigIssue> =
            geometry.into_iter().map(|i| i.under("geometry")).collect();
        let f = &self.rss.f;
        if !(f.alpha > 0.0 && f.alpha <= 1.0e3) {
            more.push(ConfigIssue::new(
                "rss.f.alpha",
                "an absorption coefficient > 0 and ≤ 1000",
                f.alpha.to_string(),
            ));
        }
        if !(f.beta.abs() <= 1.0e3) {
            more.push(ConfigIssue::new(
                "rss.f.beta",
                "an absorption coefficient in −1000..=1000",
                f.beta.to_string(),
            ));
        }
        if !self.rss.g.is_bounded() {
            more.push(ConfigIssue::new(
                "rss.g",
                "a gain curve with finite knots ≤ 1e6 and finite values",
                format!("{:?}", super::rss::GainCurveSpec::from(self.rss.g)),
            ));
        }
        let e = &self.estimator;
        let mut c = crate::issue::Checks::new();
        c.positive(
            "estimator.max_rel_speed_mps",
            e.max_rel_speed_mps,
            100.0,
            "a speed in m/s",
        );
        c.positive(
            "estimator.max_rel_yaw_rate_dps",
            e.max_rel_yaw_rate_dps,
            3600.0,
            "a rate in deg/s",
        );
        c.positive(
            "estimator.rss_noise_frac",
            e.rss_noise_frac,
            1.0,
            "a fraction",
        );
        c.positive(
            "estimator.reinit_after_s",
            e.reinit_after_s,
            3600.0,
            "a time in s",
        );
        c.positive(
            "estimator.collinear_tol_deg",
            e.collinear_tol_deg,
            89.0,
            "an angle in degrees",
        );
        c.int_within(
            "estimator.per_beacon",
            e.per_beacon as u64,
            1,
            255,
            "an integer",
        );
        c.int_within(
            "estimator.relinearize_reports",
            e.relinearize_reports as u64,
            0,
            1_000_000,
            "a number of reports",
        );
        c.int_within(
            "estimator.reports_before_output",
            e.reports_before_output as u64,
            0,
            1_000_000,
            "a number of reports",
        );
        c.within(
            "estimator.output_floor_m",
            e.output_floor_m,
            0.0,
            10.0,
            "a σ in m",
        );
        c.within(
            "estimator.output_floor_deg",
            e.output_floor_deg,
            0.0,
            180.0,
            "a σ in degrees",
        );
        c.int_within(
            "channel.periods_per_report",
            self.channel.periods_per_report as u64,
            1,
            10_000,
            "an integer",
        );
        c.positive(
            "channel.slot_us",
            self.channel.slot_us,
            1.0e4,
            "a slot length in µs",
        );
        more.extend(c.finish());
        for i in more {
            bad(&i.key, &i.expected, i.found);
        }
        if !sound {
            return v;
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
        if c.slots.is_auto() {
            return v;
        }
        if (c.slots_n() as usize) < 4 * nb.max(1) {
            bad(
                "channel.slots",
                &format!(
                    "at least {} slots (own + one neighbour marker, 2 slots per beacon)",
                    4 * nb.max(1)
                ),
                c.slots.to_string(),
            );
        }
        if c.super_slots(nb.max(1)) > super::mac::MAX_VALUES {
            bad(
                "channel.slots",
                &format!(
                    "at most {} slots ({} super-slots of {} beacons × 2 slots)",
                    super::mac::MAX_VALUES as usize * 2 * nb.max(1),
                    super::mac::MAX_VALUES,
                    nb.max(1)
                ),
                c.slots.to_string(),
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

/// Pose-extraction parameters (`sensor.ir.estimator`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorConfig {
    /// Largest relative speed between two UAVs [m/s]; the random walk's position step σ is this
    /// times the time since the last report (Eq 5.14, "related to the maximum linear … speeds",
    /// §5.1.2.2, L5760). \[chosen\] 2 m/s: two UAVs at the ≈ 1 m/s command saturation, opposite.
    pub max_rel_speed_mps: f64,
    /// Largest relative yaw rate [deg/s] for the ψ_ij step. \[chosen\] 90 °/s.
    pub max_rel_yaw_rate_dps: f64,
    /// Believed RSS noise σ as a fraction of the RSS. \[thesis\] 0.02 (§7.1.2.1, L9242).
    pub rss_noise_frac: f64,
    /// Incidence cut-off \[deg\]. \[thesis\] 72° (§5.1.2.2, L5823).
    pub max_incidence_deg: f64,
    /// Largest RSS kept per beacon. \[thesis\] 6 (§5.1.2.2, L5827).
    pub per_beacon: usize,
    /// Linearly independent receiver headings the selection completes to. \[thesis\] 3 (§5.1.2.2,
    /// L5835–5847).
    pub independent_headings: usize,
    /// A heading adds a dimension when its distance to the span of the chosen ones exceeds
    /// sin of this angle \[deg\]. \[chosen\] 15°: well below the stations' 45° spacing, well above
    /// mounting errors.
    pub collinear_tol_deg: f64,
    /// Re-initialise (Fig 5.15) when the marker has not been updated for this long \[s\].
    /// \[chosen\] 0.25 s (≈ 20 reports): beyond it the random walk has grown past the model's
    /// linear range.
    pub reinit_after_s: f64,
    /// Reports after (re-)initialisation whose RSS are fused one by one, relinearising after
    /// each; later reports are linearised once (see [`PoseEkf::update_all`](super::pose_ekf::PoseEkf::update_all)). \[chosen\] 5.
    pub relinearize_reports: u32,
    /// Reports fused before the pose is output to the tracker. \[chosen\] 2: the first report only
    /// places the marker roughly (Fig 5.15: "converge … with just a couple of additional
    /// measurements").
    pub reports_before_output: u32,
    /// Floor added to the output position σ \[m\] and ψ σ \[deg\] (the EKF ignores marker tilt and
    /// model errors). \[chosen\] 1 cm, 1°.
    pub output_floor_m: f64,
    /// See `output_floor_m`.
    pub output_floor_deg: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            max_rel_speed_mps: 2.0,
            max_rel_yaw_rate_dps: 90.0,
            rss_noise_frac: 0.02,
            max_incidence_deg: 72.0,
            per_beacon: 6,
            independent_headings: 3,
            collinear_tol_deg: 15.0,
            reinit_after_s: 0.25,
            relinearize_reports: 5,
            reports_before_output: 2,
            output_floor_m: 0.01,
            output_floor_deg: 1.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::ir::geometry;

    #[test]
    fn config_issues_name_the_key() {
        let mut c = IrConfig {
            detection_threshold: -1.0,
            ..Default::default()
        };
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

    #[test]
    fn the_book_must_hold_the_codes_asked_for() {
        let mut c = IrConfig::default();
        assert!(c.id_issues().is_empty(), "d_min 4: 32 codes");
        c.ids.d_min = OrAuto::Fixed(4);
        c.ids.codes = OrAuto::Fixed(169);
        assert!(c.id_issues().is_empty(), "d_min 4: 169 codes");
        c.ids.codes = OrAuto::Fixed(170);
        let i = c.id_issues();
        assert_eq!(i.len(), 1);
        assert_eq!(i[0].clone().under("sensor.ir").key, "sensor.ir.ids.codes");
        c.ids.d_min = OrAuto::Fixed(5);
        c.ids.codes = OrAuto::Fixed(18);
        assert!(c.id_issues().is_empty(), "d_min 5: 18 codes");
        c.ids.codes = OrAuto::Fixed(3);
        assert_eq!(c.id_issues().len(), 1, "fewer than one per beacon");
        c.ids.d_min = OrAuto::Fixed(0);
        assert_eq!(c.id_issues().len(), 1);
    }
}
