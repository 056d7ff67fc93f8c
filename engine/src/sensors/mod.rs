//! Onboard sensors (thesis §3.4, §5.1; MODEL §3, §5, §6): the self sensors (height, optic flow,
//! IMU, gyro) and the relative sensors that measure neighbours. Every relative sensor (ideal,
//! IR, camera) delivers [`RelMeasurement`]s, which the neighbour tracker (Eqs 4.4–4.5) fuses.

use nalgebra::{Matrix3, Vector3};

pub mod self_sensors;

/// `RelMeasurement::target` of a measurement without an ID: the camera extracts a marker's pose
/// from its first frame but needs > 5 pulse intervals (≈ 2–3.5 s) for its ID (§5.1.1.1, L4443).
/// Such measurements never reach the laws directly; the neighbour tracker's lost mode (§5.1.1.2,
/// L4605) accepts them for a track it lost, when they fall close to that track's estimate.
pub const UNIDENTIFIED: usize = usize::MAX;

impl RelMeasurement {
    /// True when the measurement carries a neighbour ID.
    #[inline]
    pub fn is_identified(&self) -> bool {
        self.target != UNIDENTIFIED
    }
}

/// One relative measurement of neighbour `target` taken by an observer, expressed in the
/// observer's flying frame L at capture time (Eq 4.5's `x^{L_i}_{o,ij}`, `ψ_{o,ij}`).
///
/// The measurement may be delivered later than `t_capture_s` (the camera's ≈150 ms delay,
/// thesis §7.1.1.2, L8852); the tracker compensates for the observer's rotation and the neighbour's
/// relative motion since capture.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RelMeasurement {
    /// Neighbour ID (index into the tracker), or [`UNIDENTIFIED`] for a camera marker whose pulse
    /// ID is still being decoded (§5.1.1.2 lost mode, L4605).
    pub target: usize,
    /// Time at which the measurement was captured \[s\].
    pub t_capture_s: f64,
    /// Position of the neighbour in the observer's flying frame at capture \[m\].
    pub rel_pos_l: Vector3<f64>,
    /// Covariance of `rel_pos_l` \[m²\], supplied by the sensor (camera ellipse, IR EKF, ideal σ²).
    pub cov_pos_l: Matrix3<f64>,
    /// Relative yaw `ψ_ij = ψ_j − ψ_i` \[rad\], when the sensor measures it.
    pub rel_yaw: Option<f64>,
    /// Variance of `rel_yaw` \[rad²\] (ignored when `rel_yaw` is `None`).
    pub var_rel_yaw: f64,
}

pub mod camera;
pub mod config;
pub mod ideal;
pub mod ir;

use crate::dynamics::QuadState;
use crate::spatial::SpatialGrid;
use rand::Rng;

/// A relative positioning system: the ideal sensor, the camera (§5.1.1) and the IR system (§5.1.2).
/// Sensors read the frozen true states of the step (docs/ARCHITECTURE.md §2) and take their RNG
/// explicitly, as nyx's sensors do.
pub trait RelativeSensor {
    /// Whether observer `i` can detect `j` in truth (range, field of view, occlusion): the
    /// geometric condition the break metric (MODEL §9) is computed from. `near` is the spatial
    /// index of `states` (cells at least [`Self::candidate_range_m`] wide): the UAVs that could
    /// stand between `i` and `j` are found through it, so a query's work is that of the UAVs
    /// near the pair, never of the formation's size.
    fn detectable(&self, states: &[QuadState], near: &SpatialGrid, i: usize, j: usize) -> bool;
    /// Measurement period in physics steps.
    fn period_steps(&self) -> u64;
    /// Beyond this range nothing is detected \[m\].
    fn max_range_m(&self) -> f64;
    /// The simulation offers the UAVs within this range as candidates \[m\], so neighbour work is
    /// bounded by it: the detection range, or farther where the sensor's process involves more
    /// (the IR channel's markers interfere out to where their beacons reach the detection
    /// threshold, beyond the `sensor.max_range_m` cap on measurements).
    fn candidate_range_m(&self) -> f64 {
        self.max_range_m()
    }
    /// Capture-to-delivery delay \[s\].
    fn delay_s(&self) -> f64;
    /// Appends the measurements of capture `at` (observer `i`'s view of its candidates at
    /// `t_s`) to `out`.
    fn measure<R: Rng>(&mut self, at: Capture<'_>, rng: &mut R, out: &mut Vec<RelMeasurement>);
}

/// One observer's capture instant, what every relative sensor measures from: the frozen true
/// states of the step, the observer, the UAVs near enough to matter and the capture time.
#[derive(Clone, Copy, Debug)]
pub struct Capture<'a> {
    /// The true states of every UAV at capture.
    pub states: &'a [QuadState],
    /// The observer's index `i`.
    pub observer: usize,
    /// The UAVs offered for measurement (within [`RelativeSensor::candidate_range_m`]).
    pub candidates: &'a [usize],
    /// Capture time \[s\].
    pub t_s: f64,
}

impl<'a> Capture<'a> {
    /// Observer `observer`'s capture of `candidates` among `states` at `t_s`.
    #[inline]
    pub const fn new(
        states: &'a [QuadState],
        observer: usize,
        candidates: &'a [usize],
        t_s: f64,
    ) -> Self {
        Self {
            states,
            observer,
            candidates,
            t_s,
        }
    }

    /// `(states, observer, candidates, t_s)`, the names the sensors' measurement code reads.
    #[inline]
    pub const fn parts(self) -> (&'a [QuadState], usize, &'a [usize], f64) {
        (self.states, self.observer, self.candidates, self.t_s)
    }
}
