//! Geometry of the IR system, thesis §5.1.2.1 and §5.1.2.5 (Figs 5.8, 5.18, 5.20; L5040–5100,
//! L6320–6440), MODEL §6: four beacons at the arm tips with outward beacon headings and
//! per-beacon gains C_b; a top and a bottom receiver station, each a 10 cm half-sphere with
//! 8 sections × (horizontal + 45°) receivers; arbitrary layouts from the scenario; receiver faults
//! (dead, mis-mounted) that make the *true* geometry differ from the *believed* one; and the UAV
//! bodies, arms and rotor discs as simple shapes for line of sight and propeller interference.
//!
//! All poses are in the body (marker) frame B (x front, z up). Receiver `n` of the default
//! layout is `16·station + 2·section + e` with station 0 = top, 1 = bottom, section k at azimuth
//! k·45°, and e = 0 horizontal, 1 at ±45° (up on the top station, down on the bottom one).

use super::rss::RssModel;
use crate::issue::{Checks, ConfigIssue};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// One beacon of a custom layout.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeaconSpec {
    /// Position in the body frame \[m\].
    pub pos_b_m: [f64; 3],
    /// Intensity gain C_b [-].
    #[serde(default = "one")]
    pub gain: f64,
}

fn one() -> f64 {
    1.0
}

/// Beacon layout (§5.1.2.5, Fig 5.18a).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BeaconLayout {
    /// Distance of a beacon beyond the rotor hub along its arm \[m\]. \[chosen\] 0.02 m: the 4 cm
    /// diffuser sphere (§5.1.2.5, L6474) sits on the arm's end, just outside the motor.
    pub arm_tip_offset_m: f64,
    /// Height of the beacons in the body frame \[m\]. \[chosen\] 0: in the arm plane.
    pub z_m: f64,
    /// C_b of the four arm-tip beacons (front, right, rear, left) [-]. \[thesis\] each beacon has
    /// its own gain; \[chosen\] all 1 (the calibrated values of a well-matched set).
    pub gains: [f64; 4],
    /// A custom beacon list; when non-empty it replaces the four arm-tip beacons. Beacon
    /// headings are outward from the body centre in the horizontal plane.
    pub custom: Vec<BeaconSpec>,
}

impl Default for BeaconLayout {
    fn default() -> Self {
        Self {
            arm_tip_offset_m: 0.02,
            z_m: 0.0,
            gains: [1.0; 4],
            custom: Vec::new(),
        }
    }
}

/// Which way a receiver station points.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Facing {
    /// On top of the body, the inclined receivers pointing up.
    Up,
    /// Under the body, the inclined receivers pointing down.
    Down,
}

/// A receiver station: a half-sphere with `sections` azimuth sections and one receiver per entry
/// of `elevations_deg` in each (Fig 5.20b).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StationSpec {
    /// Centre of the half-sphere in the body frame \[m\].
    pub centre_b_m: [f64; 3],
    /// Up (top station) or down (bottom station).
    pub facing: Facing,
    /// Half-sphere radius \[m\]; receivers sit on its border. \[thesis\] 10 cm diameter (§5.1.2.5,
    /// L6391).
    pub radius_m: f64,
    /// Number of azimuth sections. \[thesis\] 8, 45° apart.
    pub sections: u32,
    /// Azimuth of section 0 \[deg\]. \[chosen\] 0 (the body x axis).
    pub azimuth_offset_deg: f64,
    /// Receiver elevations of each section, measured away from the horizontal towards the
    /// facing direction \[deg\]. \[thesis\] 0° and 45°.
    pub elevations_deg: Vec<f64>,
}

impl Default for StationSpec {
    fn default() -> Self {
        Self::top()
    }
}

impl StationSpec {
    /// The top station: \[chosen\] centred 7 cm above the body centre (a 5 cm body half-height
    /// and a 2 cm spacer, Eq 5.18).
    pub fn top() -> Self {
        Self {
            centre_b_m: [0.0, 0.0, 0.07],
            facing: Facing::Up,
            radius_m: 0.05,
            sections: 8,
            azimuth_offset_deg: 0.0,
            elevations_deg: vec![0.0, 45.0],
        }
    }
    /// The bottom station, mirrored (simulated platform, §6.2.1, L8256–8260).
    pub fn bottom() -> Self {
        Self {
            centre_b_m: [0.0, 0.0, -0.07],
            facing: Facing::Down,
            ..Self::top()
        }
    }
}

/// One receiver of a custom list.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReceiverSpec {
    /// Position in the body frame \[m\].
    pub pos_b_m: [f64; 3],
    /// Heading azimuth \[deg\].
    pub azimuth_deg: f64,
    /// Heading elevation (positive up) \[deg\].
    pub elevation_deg: f64,
    /// Index of the station it belongs to for line of sight (its rays are traced to that
    /// station's centre); `None` traces to the receiver itself as a one-receiver station.
    #[serde(default)]
    pub station: Option<usize>,
}

/// A deployment fault of one receiver: it changes the *true* geometry only; the estimator keeps
/// believing the design (or calibrated) values (thesis §7.1.2.2, L9325–9331: one receiver
/// deactivated, one mis-calibrated).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReceiverFault {
    /// Receiver index.
    pub receiver: usize,
    /// Deactivated: it measures nothing.
    pub dead: bool,
    /// True heading azimuth minus the design azimuth \[deg\].
    pub azimuth_error_deg: f64,
    /// True heading elevation minus the design elevation \[deg\] (positive up).
    pub elevation_error_deg: f64,
    /// True amplifier gain relative to the design one (multiplies the RSS) [-].
    pub rss_factor: f64,
}

impl Default for ReceiverFault {
    fn default() -> Self {
        Self {
            receiver: 0,
            dead: false,
            azimuth_error_deg: 0.0,
            elevation_error_deg: 0.0,
            rss_factor: 1.0,
        }
    }
}

/// Shapes of a quadrotor for line of sight (body sphere, arm capsules) and for propeller
/// interference (rotor discs). \[chosen\] values for a Hummingbird-class frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BodyShape {
    /// Radius of the central body sphere \[m\]. \[chosen\] 5 cm.
    pub body_radius_m: f64,
    /// Radius of the arm capsules (centre to rotor hub) \[m\]. \[chosen\] 1.2 cm.
    pub arm_radius_m: f64,
    /// Propeller radius \[m\]. \[chosen\] 0.1 m (8" propellers).
    pub rotor_radius_m: f64,
    /// Height of the rotor discs above the arm plane \[m\]. \[chosen\] 3 cm.
    pub rotor_z_m: f64,
}

impl Default for BodyShape {
    fn default() -> Self {
        Self {
            body_radius_m: 0.05,
            arm_radius_m: 0.012,
            rotor_radius_m: 0.10,
            rotor_z_m: 0.03,
        }
    }
}

/// The receiver and beacon layout of the scenario (`sensor.ir.geometry`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GeometryConfig {
    /// Beacons.
    pub beacons: BeaconLayout,
    /// Receiver stations. \[thesis\] top + bottom for the simulated platform (§6.2.1, L8256–8260);
    /// one station only is `stations = [{ facing = "up" }]`.
    pub stations: Vec<StationSpec>,
    /// Extra receivers appended after the stations' (all of them when `stations = []`).
    pub receivers: Vec<ReceiverSpec>,
    /// Faults of the true receivers.
    pub faults: Vec<ReceiverFault>,
    /// UAV shapes.
    pub body: BodyShape,
}

/// Largest body-frame coordinate of a beacon, station or receiver \[m\] \[chosen\]: a UAV of
/// metres, not kilometres.
const MAX_BODY_M: f64 = 10.0;
/// Most receiver sections on one station \[chosen\]: 255 receivers in all are the most the
/// selection indexes (`IrConfig::issues`).
const MAX_SECTIONS: u32 = 255;

impl GeometryConfig {
    /// Domain checks of the geometry's own keys, relative to `sensor.ir.geometry` (the counts of
    /// the designed beacons and receivers are checked by `IrConfig::issues`, which designs the
    /// geometry only once these pass).
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut c = Checks::new();
        let b = &self.beacons;
        c.within(
            "beacons.arm_tip_offset_m",
            b.arm_tip_offset_m,
            -1.0,
            MAX_BODY_M,
            "an offset in m",
        );
        c.within(
            "beacons.z_m",
            b.z_m,
            -MAX_BODY_M,
            MAX_BODY_M,
            "a height in m",
        );
        c.all_positive("beacons.gains", &b.gains, 100.0, "beacon gains");
        for (k, bs) in b.custom.iter().enumerate() {
            c.all_within(
                &format!("beacons.custom[{k}].pos_b_m"),
                &bs.pos_b_m,
                -MAX_BODY_M,
                MAX_BODY_M,
                "body-frame coordinates in m",
            );
            c.positive(
                &format!("beacons.custom[{k}].gain"),
                bs.gain,
                100.0,
                "a gain",
            );
        }
        for (k, st) in self.stations.iter().enumerate() {
            let at = |f: &str| format!("stations[{k}].{f}");
            c.all_within(
                &at("centre_b_m"),
                &st.centre_b_m,
                -MAX_BODY_M,
                MAX_BODY_M,
                "body-frame coordinates in m",
            );
            c.positive(&at("radius_m"), st.radius_m, MAX_BODY_M, "a radius in m");
            c.int_within(
                &at("sections"),
                st.sections as u64,
                1,
                MAX_SECTIONS as u64,
                "a number of sections",
            );
            c.within(
                &at("azimuth_offset_deg"),
                st.azimuth_offset_deg,
                -360.0,
                360.0,
                "an angle in degrees",
            );
            if st.elevations_deg.is_empty() || st.elevations_deg.len() > MAX_SECTIONS as usize {
                c.push(ConfigIssue::new(
                    at("elevations_deg"),
                    format!("1..={MAX_SECTIONS} elevations"),
                    format!("{} elevations", st.elevations_deg.len()),
                ));
            }
            c.all_within(
                &at("elevations_deg"),
                &st.elevations_deg,
                -90.0,
                90.0,
                "elevations in degrees",
            );
        }
        for (k, r) in self.receivers.iter().enumerate() {
            let at = |f: &str| format!("receivers[{k}].{f}");
            c.all_within(
                &at("pos_b_m"),
                &r.pos_b_m,
                -MAX_BODY_M,
                MAX_BODY_M,
                "body-frame coordinates in m",
            );
            c.within(
                &at("azimuth_deg"),
                r.azimuth_deg,
                -360.0,
                360.0,
                "an angle in degrees",
            );
            c.within(
                &at("elevation_deg"),
                r.elevation_deg,
                -90.0,
                90.0,
                "an angle in degrees",
            );
        }
        for (k, f) in self.faults.iter().enumerate() {
            let at = |x: &str| format!("faults[{k}].{x}");
            c.within(
                &at("azimuth_error_deg"),
                f.azimuth_error_deg,
                -180.0,
                180.0,
                "an angle in degrees",
            );
            c.within(
                &at("elevation_error_deg"),
                f.elevation_error_deg,
                -180.0,
                180.0,
                "an angle in degrees",
            );
        }
        let body = &self.body;
        for (k, x) in [
            ("body.body_radius_m", body.body_radius_m),
            ("body.arm_radius_m", body.arm_radius_m),
            ("body.rotor_radius_m", body.rotor_radius_m),
        ] {
            c.within(k, x, 0.0, MAX_BODY_M, "a radius in m");
        }
        c.within(
            "body.rotor_z_m",
            body.rotor_z_m,
            -MAX_BODY_M,
            MAX_BODY_M,
            "a height in m",
        );
        c.finish()
    }
}

impl Default for GeometryConfig {
    fn default() -> Self {
        Self {
            beacons: BeaconLayout::default(),
            stations: vec![StationSpec::top(), StationSpec::bottom()],
            receivers: Vec::new(),
            faults: Vec::new(),
            body: BodyShape::default(),
        }
    }
}

/// A beacon in the marker frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Beacon {
    /// Position \[m\].
    pub pos_b: Vector3<f64>,
    /// Beacon heading: outward, horizontal, unit (Fig 5.18a).
    pub heading_b: Vector3<f64>,
    /// Intensity gain C_b.
    pub gain: f64,
}

/// A receiver in the body frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Receiver {
    /// Position \[m\].
    pub pos_b: Vector3<f64>,
    /// Heading (photosensitive side), unit.
    pub heading_b: Vector3<f64>,
    /// Station index (line-of-sight point).
    pub station: usize,
    /// False for a deactivated receiver.
    pub alive: bool,
    /// RSS model (f, g) of this receiver.
    pub model: RssModel,
    /// Multiplies the RSS (true-geometry gain faults).
    pub rss_factor: f64,
}

/// A station: the point its receivers' rays are traced to, and which way it faces.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Station {
    /// Centre \[m\].
    pub centre_b: Vector3<f64>,
    /// +1 facing up, −1 facing down, 0 for a single free receiver.
    pub facing: f64,
}

/// A complete IR geometry: what is true, or what the estimator believes.
#[derive(Clone, Debug, PartialEq)]
pub struct IrGeometry {
    /// The marker's beacons.
    pub beacons: Vec<Beacon>,
    /// The receivers.
    pub receivers: Vec<Receiver>,
    /// The stations.
    pub stations: Vec<Station>,
}

/// Unit heading from azimuth and elevation \[rad\].
#[inline]
pub fn heading(az: f64, el: f64) -> Vector3<f64> {
    let (sa, ca) = az.sin_cos();
    let (se, ce) = el.sin_cos();
    Vector3::new(ce * ca, ce * sa, se)
}

/// Azimuth and elevation \[rad\] of a heading.
#[inline]
pub fn az_el(h: &Vector3<f64>) -> (f64, f64) {
    (h.y.atan2(h.x), (h.z / h.norm()).clamp(-1.0, 1.0).asin())
}

impl IrGeometry {
    /// The design geometry (no faults) for a vehicle with arms of `arm_m`.
    pub fn design(cfg: &GeometryConfig, arm_m: f64, rss: &RssModel) -> Self {
        let beacons = if cfg.beacons.custom.is_empty() {
            let r = arm_m + cfg.beacons.arm_tip_offset_m;
            // Front, right, rear, left: the propeller order of QuadrotorConfig.
            [(1.0, 0.0), (0.0, -1.0), (-1.0, 0.0), (0.0, 1.0)]
                .iter()
                .zip(cfg.beacons.gains)
                .map(|(&(x, y), gain)| Beacon {
                    pos_b: Vector3::new(r * x, r * y, cfg.beacons.z_m),
                    heading_b: Vector3::new(x, y, 0.0),
                    gain,
                })
                .collect()
        } else {
            cfg.beacons
                .custom
                .iter()
                .map(|b| {
                    let p = Vector3::from(b.pos_b_m);
                    let h = Vector3::new(p.x, p.y, 0.0);
                    Beacon {
                        pos_b: p,
                        heading_b: if h.norm() > 1e-9 {
                            h.normalize()
                        } else {
                            Vector3::x()
                        },
                        gain: b.gain,
                    }
                })
                .collect()
        };
        let mut stations = Vec::new();
        let mut receivers = Vec::new();
        for st in &cfg.stations {
            let c = Vector3::from(st.centre_b_m);
            let sgn = match st.facing {
                Facing::Up => 1.0,
                Facing::Down => -1.0,
            };
            let sid = stations.len();
            stations.push(Station {
                centre_b: c,
                facing: sgn,
            });
            for k in 0..st.sections {
                let az =
                    (st.azimuth_offset_deg + 360.0 * k as f64 / st.sections as f64).to_radians();
                for el in &st.elevations_deg {
                    let h = heading(az, sgn * el.to_radians());
                    receivers.push(Receiver {
                        pos_b: c + h * st.radius_m,
                        heading_b: h,
                        station: sid,
                        alive: true,
                        model: *rss,
                        rss_factor: 1.0,
                    });
                }
            }
        }
        for r in &cfg.receivers {
            let p = Vector3::from(r.pos_b_m);
            let sid = match r.station {
                Some(s) if s < stations.len() => s,
                _ => {
                    stations.push(Station {
                        centre_b: p,
                        facing: 0.0,
                    });
                    stations.len() - 1
                }
            };
            receivers.push(Receiver {
                pos_b: p,
                heading_b: heading(r.azimuth_deg.to_radians(), r.elevation_deg.to_radians()),
                station: sid,
                alive: true,
                model: *rss,
                rss_factor: 1.0,
            });
        }
        Self {
            beacons,
            receivers,
            stations,
        }
    }

    /// The true geometry: the design with `cfg.faults` applied.
    pub fn truth(cfg: &GeometryConfig, arm_m: f64, rss: &RssModel) -> Self {
        let mut g = Self::design(cfg, arm_m, rss);
        for f in &cfg.faults {
            if let Some(r) = g.receivers.get_mut(f.receiver) {
                r.alive &= !f.dead;
                let (az, el) = az_el(&r.heading_b);
                r.heading_b = heading(
                    az + f.azimuth_error_deg.to_radians(),
                    el + f.elevation_error_deg.to_radians(),
                );
                r.rss_factor *= f.rss_factor;
            }
        }
        g
    }

    /// Largest beacon gain (sets the physical detection range).
    pub fn max_gain(&self) -> f64 {
        self.beacons.iter().map(|b| b.gain).fold(0.0, f64::max)
    }

    /// Largest distance of a beacon or receiver from the body centre \[m\].
    pub fn extent_m(&self) -> f64 {
        self.beacons
            .iter()
            .map(|b| b.pos_b.norm())
            .chain(self.receivers.iter().map(|r| r.pos_b.norm()))
            .fold(0.0, f64::max)
    }
}

/// Squared distance from point `c` to segment `[a, b]`.
#[inline]
pub fn seg_point_dist2(a: &Vector3<f64>, b: &Vector3<f64>, c: &Vector3<f64>) -> f64 {
    crate::math::geom::point_segment_dist2(c, a, b)
}

/// Squared distance between segments `[p1, q1]` and `[p2, q2]`.
pub use crate::math::geom::segment_segment_dist2 as seg_seg_dist2;

/// The horizontal directions from a fixed point (a beacon at an arm tip) along which a ray
/// can reach a quadrotor's body or arms: a ray whose horizontal direction lies outside it misses
/// them, so [`QuadShape::blocks`] returns false for every segment starting at that point.
///
/// The projection onto the arm plane only shortens distances, so a ray whose projection stays
/// farther than `body_r` from the axis and farther than `arm_r` from every projected arm misses
/// the 3-D shapes. Those projections are the body disc and the arm capsules, each the convex
/// hull of two discs; from a point outside them they subtend the angular hull of the discs'
/// tangent cones, one interval narrower than a half-plane (about 92° from an arm tip of the
/// default frame, against the 180° of the outward-heading test). The radii are inflated by
/// [`Self::MARGIN`] so that rays at the boundary stay on the exact test; `blocks` measures
/// distances between actual points of the two segments, which are never below the true
/// distance by more than rounding. [`Self::ALL`] (never clears) when the point is inside a
/// shape or the shapes fill more than a half-plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadowCone {
    /// Normal of the cone's clockwise edge, pointing into the cone.
    n_lo: [f64; 2],
    /// Normal of the counter-clockwise edge, pointing into the cone.
    n_hi: [f64; 2],
}

impl ShadowCone {
    /// The cone of every direction: never clears a ray.
    pub const ALL: Self = Self {
        n_lo: [0.0; 2],
        n_hi: [0.0; 2],
    };
    /// Relative inflation of the radii.
    pub const MARGIN: f64 = 1e-6;

    /// Whether a ray from the cone's point along `d` certainly misses the shapes (a segment
    /// with a vertical projection is never cleared).
    #[inline]
    pub fn clears(&self, d: &Vector3<f64>) -> bool {
        self.n_lo[0] * d.x + self.n_lo[1] * d.y < 0.0
            || self.n_hi[0] * d.x + self.n_hi[1] * d.y < 0.0
    }
}

/// The shapes of one quadrotor in its body frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuadShape {
    /// Body sphere radius \[m\].
    pub body_r: f64,
    /// Arm capsule radius \[m\].
    pub arm_r: f64,
    /// Rotor hubs (arm ends) \[m\].
    pub hubs: [Vector3<f64>; 4],
    /// Rotor radius \[m\].
    pub rotor_r: f64,
    /// Rotor-disc height \[m\].
    pub rotor_z: f64,
    /// Radius of a sphere around the body centre containing body and arms \[m\].
    pub bound_r: f64,
    /// The slab `z ∈ [lo, hi]` containing the arms \[m\].
    pub arm_slab: (f64, f64),
}

impl QuadShape {
    /// From the scenario's shapes and the rotor positions of the platform.
    pub fn new(b: &BodyShape, hubs: [[f64; 3]; 4]) -> Self {
        let hubs = hubs.map(Vector3::from);
        let arm = hubs.iter().map(|h| h.norm()).fold(0.0, f64::max);
        Self {
            body_r: b.body_radius_m,
            arm_r: b.arm_radius_m,
            hubs,
            rotor_r: b.rotor_radius_m,
            rotor_z: b.rotor_z_m,
            bound_r: (arm + b.arm_radius_m).max(b.body_radius_m),
            arm_slab: (
                hubs.iter().map(|h| h.z).fold(0.0, f64::min) - b.arm_radius_m,
                hubs.iter().map(|h| h.z).fold(0.0, f64::max) + b.arm_radius_m,
            ),
        }
    }

    /// Whether the segment `[a, b]` (body frame) passes through the body or an arm.
    #[inline]
    pub fn blocks(&self, a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
        self.blocks_from_arm(a, b, 0)
    }

    /// [`Self::blocks`], testing the arms from arm `first` on: a ray from the tip of arm `m`
    /// that reaches the arm test is nearly always stopped by that arm, so that one goes first
    /// (the answer does not depend on the order).
    #[inline]
    pub fn blocks_from_arm(&self, a: &Vector3<f64>, b: &Vector3<f64>, first: usize) -> bool {
        let o = Vector3::zeros();
        let d2 = seg_point_dist2(a, b, &o);
        if d2 > self.bound_r * self.bound_r {
            return false;
        }
        if d2 < self.body_r * self.body_r {
            return true;
        }
        // The arms lie in a thin slab around the arm plane: only the part of the ray inside the
        // slab can touch them, and only if it comes within bound_r of the axis there. Most rays
        // (to a station above or below the arm plane) cross the slab far away.
        let (lo, hi) = self.arm_slab;
        let (za, zb) = (a.z, b.z);
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        let dz = zb - za;
        if dz.abs() > 1e-12 {
            let (ta, tb) = ((lo - za) / dz, (hi - za) / dz);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
            if t0 > t1 {
                return false;
            }
        } else if za < lo || za > hi {
            return false;
        }
        // Smallest horizontal distance to the axis over [t0, t1].
        let (px, py) = (a.x + (b.x - a.x) * t0, a.y + (b.y - a.y) * t0);
        let (qx, qy) = (a.x + (b.x - a.x) * t1, a.y + (b.y - a.y) * t1);
        let (ex, ey) = (qx - px, qy - py);
        let l2 = ex * ex + ey * ey;
        let u = if l2 > 0.0 {
            (-(px * ex + py * ey) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (cx, cy) = (px + ex * u, py + ey * u);
        if cx * cx + cy * cy > self.bound_r * self.bound_r {
            return false;
        }
        let r2 = self.arm_r * self.arm_r;
        (0..4).any(|k| seg_seg_dist2(a, b, &o, &self.hubs[(first + k) % 4]) < r2)
    }

    /// The cone of horizontal directions along which a ray from `apex` (body frame, outside
    /// the body and the arms) can reach them; see [`ShadowCone`].
    pub fn shadow_cone(&self, apex: &Vector3<f64>) -> ShadowCone {
        use std::f64::consts::{FRAC_PI_2, PI};
        let (ax, ay) = (apex.x, apex.y);
        if !(ax.hypot(ay) > 0.0) {
            return ShadowCone::ALL;
        }
        let inflate = 1.0 + ShadowCone::MARGIN;
        let (body_r, arm_r) = (self.body_r * inflate, self.arm_r * inflate);
        // The apex must stand outside the projected arm capsules (the body disc is one of the
        // discs below).
        let apex2 = Vector3::new(ax, ay, 0.0);
        for h in &self.hubs {
            let h2 = Vector3::new(h.x, h.y, 0.0);
            if seg_point_dist2(&Vector3::zeros(), &h2, &apex2) <= arm_r * arm_r {
                return ShadowCone::ALL;
            }
        }
        // Angles are measured from the direction to the body axis, which lies inside the body
        // disc: the shapes' projection is connected and contains it, so the discs' intervals
        // join into one without wrapping.
        let theta0 = (-ay).atan2(-ax);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let discs = std::iter::once((0.0, 0.0, body_r.max(arm_r)))
            .chain(self.hubs.iter().map(|h| (h.x, h.y, arm_r)));
        for (cx, cy, r) in discs {
            let (vx, vy) = (cx - ax, cy - ay);
            let l = vx.hypot(vy);
            if !(l > r) {
                return ShadowCone::ALL;
            }
            let mut th = vy.atan2(vx) - theta0;
            th -= 2.0 * PI * (th / (2.0 * PI)).round();
            let g = (r / l).asin();
            lo = lo.min(th - g);
            hi = hi.max(th + g);
        }
        if !(lo > -FRAC_PI_2 && hi < FRAC_PI_2) {
            return ShadowCone::ALL;
        }
        let (s_lo, c_lo) = (theta0 + lo).sin_cos();
        let (s_hi, c_hi) = (theta0 + hi).sin_cos();
        ShadowCone {
            n_lo: [-s_lo, c_lo],
            n_hi: [s_hi, -c_hi],
        }
    }

    /// Whether the segment `[a, b]` (body frame) crosses one of the rotor discs.
    #[inline]
    pub fn crosses_rotor(&self, a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
        let (za, zb) = (a.z - self.rotor_z, b.z - self.rotor_z);
        if za * zb > 0.0 || za == zb {
            return false;
        }
        let t = za / (za - zb);
        let p = a + (b - a) * t;
        let r2 = self.rotor_r * self.rotor_r;
        self.hubs
            .iter()
            .any(|h| (p.x - h.x).powi(2) + (p.y - h.y).powi(2) < r2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn default_geometry() -> IrGeometry {
        IrGeometry::design(&GeometryConfig::default(), 0.17, &RssModel::default())
    }

    #[test]
    fn default_layout_matches_the_thesis_hardware() {
        let g = default_geometry();
        assert_eq!(g.beacons.len(), 4);
        assert_eq!(g.receivers.len(), 32);
        // Beacons at the arm tips with outward headings.
        for b in &g.beacons {
            assert!((b.pos_b.xy().norm() - 0.19).abs() < 1e-12);
            assert!((b.heading_b - b.pos_b.normalize()).norm() < 1e-12);
        }
        // Receiver 10 = top station, 225° section, horizontal; 11 = the 45° one above it;
        // 27 = bottom station, 225°, pointing 45° down.
        let (az, el) = az_el(&g.receivers[10].heading_b);
        assert!((az.to_degrees() + 135.0).abs() < 1e-9 && el.abs() < 1e-12);
        let (_, el) = az_el(&g.receivers[11].heading_b);
        assert!((el.to_degrees() - 45.0).abs() < 1e-9);
        let (_, el) = az_el(&g.receivers[27].heading_b);
        assert!((el.to_degrees() + 45.0).abs() < 1e-9);
        // Receivers on the 5 cm half-sphere around their station's centre.
        for r in &g.receivers {
            let c = g.stations[r.station].centre_b;
            assert!(((r.pos_b - c).norm() - 0.05).abs() < 1e-12);
        }
    }

    #[test]
    fn variants_from_config_one_station_custom_receivers_and_faults() {
        let cfg = GeometryConfig {
            stations: vec![StationSpec::top()],
            receivers: vec![ReceiverSpec {
                pos_b_m: [0.0, 0.0, 0.1],
                azimuth_deg: 0.0,
                elevation_deg: 90.0,
                station: Some(0),
            }],
            faults: vec![ReceiverFault {
                receiver: 3,
                elevation_error_deg: 10.0,
                ..Default::default()
            }],
            ..Default::default()
        };
        let d = IrGeometry::design(&cfg, 0.17, &RssModel::default());
        let t = IrGeometry::truth(&cfg, 0.17, &RssModel::default());
        assert_eq!(d.receivers.len(), 17);
        assert!((d.receivers[16].heading_b - Vector3::z()).norm() < 1e-12);
        let (_, el_d) = az_el(&d.receivers[3].heading_b);
        let (_, el_t) = az_el(&t.receivers[3].heading_b);
        assert!((el_d.to_degrees() - 45.0).abs() < 1e-9);
        assert!(
            (el_t.to_degrees() - 55.0).abs() < 1e-9,
            "mis-mounted at 55°"
        );
    }

    /// The default body on the default "+" platform (arms of 0.17 m along ±x, ±y).
    fn plus_shape() -> QuadShape {
        QuadShape::new(
            &BodyShape::default(),
            [
                [0.17, 0.0, 0.0],
                [0.0, -0.17, 0.0],
                [-0.17, 0.0, 0.0],
                [0.0, 0.17, 0.0],
            ],
        )
    }

    #[test]
    fn shadow_cone_clears_only_rays_that_blocks_lets_through() {
        let shape = plus_shape();
        // A small xorshift keeps the test independent of the rand API.
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut uniform = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let g = default_geometry();
        // Apexes: the arm-tip beacons, and points beside, above and just outside the arms.
        let mut apexes: Vec<Vector3<f64>> = g.beacons.iter().map(|b| b.pos_b).collect();
        apexes.extend([
            Vector3::new(0.12, 0.1, 0.0),
            Vector3::new(0.3, -0.05, 0.02),
            Vector3::new(0.0, 0.183, 0.0),
        ]);
        let (mut cleared, mut inward, mut blocked, mut free) = (0, 0, 0, 0);
        for a in &apexes {
            let cone = shape.shadow_cone(a);
            assert_ne!(cone, ShadowCone::ALL, "apex {a:?} has a cone");
            for _ in 0..20_000 {
                // Far stations (nearly level, as in a formation) and short rays of any slope.
                let (az, el, r) = if uniform() < 0.7 {
                    (
                        2.0 * std::f64::consts::PI * uniform(),
                        0.1 * (uniform() - 0.5),
                        1.5 + 2.0 * uniform(),
                    )
                } else {
                    (
                        2.0 * std::f64::consts::PI * uniform(),
                        std::f64::consts::PI * (uniform() - 0.5),
                        0.4 * uniform(),
                    )
                };
                let b = a + heading(az, el) * r;
                let d = b - a;
                let hit = shape.blocks(a, &b);
                if cone.clears(&d) {
                    assert!(!hit, "cleared ray {a:?} → {b:?} is blocked");
                    cleared += 1;
                    if d.xy().dot(&a.xy()) < 0.0 {
                        inward += 1;
                    }
                } else if hit {
                    blocked += 1;
                } else {
                    free += 1;
                }
                assert_eq!(hit, shape.blocks_from_arm(a, &b, (az * 7.0) as usize % 4));
            }
        }
        assert!(
            cleared > 50_000 && inward > 10_000,
            "{cleared} cleared, {inward} inward"
        );
        assert!(
            blocked > 10_000 && free > 1_000,
            "{blocked} blocked, {free} free"
        );
        // The default beacon's cone: inward ±46°, not the half-plane.
        let cone = shape.shadow_cone(&g.beacons[0].pos_b);
        assert!(cone.clears(&Vector3::new(-1.0, 1.1, 0.0)));
        assert!(!cone.clears(&Vector3::new(-1.0, 0.9, 0.0)));
        assert!(
            !cone.clears(&Vector3::new(0.0, 0.0, -1.0)),
            "vertical rays stay exact"
        );
        // No cone from inside the shapes.
        assert_eq!(
            shape.shadow_cone(&Vector3::new(0.1, 0.005, 0.0)),
            ShadowCone::ALL
        );
        assert_eq!(shape.shadow_cone(&Vector3::zeros()), ShadowCone::ALL);
    }

    #[test]
    fn body_arms_and_rotor_discs_block_and_interfere() {
        let shape = plus_shape();
        let top = Vector3::new(0.0, 0.0, 0.07);
        // Level neighbour: free line of sight, no propeller in the ray.
        let far = Vector3::new(2.0, 0.3, 0.0);
        assert!(!shape.blocks(&far, &top) && !shape.crosses_rotor(&far, &top));
        // A beacon well below, in the direction of an arm: the top station's ray hits the arm.
        let below = Vector3::new(1.0, 0.0, -1.0);
        assert!(shape.blocks(&below, &top));
        // A beacon 20° below, 20° off an arm: no occlusion, but the ray crosses its rotor disc.
        let d = Vector3::new(20f64.to_radians().cos(), 20f64.to_radians().sin(), 0.0);
        let el = -20f64.to_radians();
        let b = top + (d * el.cos() + Vector3::z() * el.sin()) * 2.0;
        assert!(!shape.blocks(&b, &top), "beside the arm");
        assert!(shape.crosses_rotor(&b, &top), "through the rotor disc");
        // Straight below the body: blocked by the body sphere.
        assert!(shape.blocks(&Vector3::new(0.0, 0.01, -2.0), &top));
        // Segment–segment distance sanity.
        let o = Vector3::zeros();
        let x = Vector3::x();
        assert!(
            (seg_seg_dist2(
                &Vector3::new(0.5, -1.0, 0.2),
                &Vector3::new(0.5, 1.0, 0.2),
                &o,
                &x
            ) - 0.04)
                .abs()
                < 1e-12
        );
    }
}
