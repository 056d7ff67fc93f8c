//! One UAV's onboard stack (Fig 4.2 / 6.1): self sensors → self-state KF → neighbour tracker →
//! formation controller → auto-pilot. Everything here sees only measurements and estimates; the
//! true state lives in [`super::Simulation`] and is touched only by the physics and the sensors'
//! measurement process.

use crate::autopilot::{AttitudeCommand, Autopilot, FlightStateMachine};
use crate::control::aperture::ApertureTerm;
use crate::control::formation::{FormationCommand, NeighbourEstimate};
use crate::control::steering::virtual_structure::{VsCommand, VsInterpretation};
use crate::dynamics::PropellerNoise;
use crate::estimation::neighbour_tracker::NeighbourTracker;
use crate::estimation::self_state::SelfStateEstimator;
use crate::rng::ChaCha8Rng;
use crate::sensors::RelMeasurement;
use crate::sensors::self_sensors::SelfMeasurement;
use nalgebra::Vector3;

/// The onboard state of one UAV.
#[derive(Clone, Debug)]
pub struct Vehicle {
    /// Index / ID.
    pub id: usize,
    /// Inner loop: attitude control + mixer.
    pub autopilot: Autopilot,
    /// DOWN/HOME/WAITING/OPERATING state machine (§6.1.1).
    pub fsm: FlightStateMachine,
    /// Self-state KF (Eqs 4.2–4.3).
    pub self_est: SelfStateEstimator,
    /// Neighbour tracker (Eqs 4.4–4.6).
    pub tracker: NeighbourTracker,
    /// The last self measurement (its φ, θ feed the KF input and the tracker).
    pub last_self: Option<SelfMeasurement>,
    /// Attitude/thrust set-point held between control steps.
    pub cmd: AttitudeCommand,
    /// Last formation-layer output (for the `series` table).
    pub formation_cmd: FormationCommand,
    /// `vgoto` velocity in the flying frame [m/s].
    pub vgoto_l: Vector3<f64>,
    /// `vgoto` yaw rate [rad/s].
    pub vgoto_yaw_rate: f64,
    /// ψ_b: rotation applied to the desired horizontal acceleration (MODEL §1) [rad].
    pub psi_b: f64,
    /// AHRS attitude bias (φ, θ) of the commercial auto-pilot [rad], constant per flight.
    pub ahrs_bias: [f64; 2],
    /// Relative measurements waiting out the sensor delay (FIFO by capture time).
    pub inbox: Vec<RelMeasurement>,
    /// Scratch buffer for the controller's neighbour list (reused: no allocation per step).
    pub nbr_buf: Vec<NeighbourEstimate>,
    /// The formation algorithms run (`formation` command); otherwise OPERATING only tracks the
    /// own velocity and height commands (Eqs 4.12–4.13 without consensus terms).
    pub formation_on: bool,
    /// Per designed neighbour (in `spec.neighbours[i]` order): tracked at the last step.
    pub was_tracked: Vec<bool>,
    /// The formation command as received over the link (virtual structure).
    pub vs_cmd: VsCommand,
    /// The last local interpretation of `vs_cmd` (Eq 5.25; for the series table).
    pub vs_interp: VsInterpretation,
    /// The last aperture-term diagnostics (Eq 5.21; for the series table).
    pub aperture: ApertureTerm,
    /// Has been OPERATING at least once.
    pub has_operated: bool,
    /// Height set-point z_d [m] (formation height, or a `vgoto` height).
    pub z_cmd_m: f64,
    /// Whether the lost-leader trigger currently holds this UAV in WAITING.
    pub leader_lost: bool,
    /// Whether some UAV of its upstream group has been tracked (the trigger fires on a loss).
    pub upstream_seen: bool,
    /// Relative measurements delivered to the tracker (for `rate_hz`).
    pub delivered: u64,
    /// Held thrust noise of the four propellers.
    pub prop_noise: PropellerNoise,
    /// Thrust-noise stream.
    pub rng_thrust: ChaCha8Rng,
    /// Self-sensor stream.
    pub rng_self: ChaCha8Rng,
    /// Relative-sensor stream.
    pub rng_rel: ChaCha8Rng,
}
